//! The inverse sensor model: the 12-10-1 perceptron (docs/FORMATS.md, inverse sensor model), its training, and
//! the analytic baseline it is compared with.

pub mod analytic;
pub mod evaluate;
pub mod features;
pub mod local_maps;
pub mod model_file;
pub mod network;
pub mod sensor_model;
pub mod trainer;
pub mod training_curve;
pub mod training_set;

pub use model_file::Model;
pub use network::Network;
pub use sensor_model::{IsmKind, LocalModel, SensorModel};
