//! The neural inverse sensor model: a 12-10-1 perceptron (DESIGN §6).

pub mod evaluate;
pub mod features;
pub mod local_maps;
pub mod model_file;
pub mod network;
pub mod trainer;
pub mod training_curve;
pub mod training_set;

pub use model_file::Model;
pub use network::Network;
