//! The neural inverse sensor model: a 12-10-1 perceptron (DESIGN §6).

pub mod features;
pub mod network;

pub use network::Network;
