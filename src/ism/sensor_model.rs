//! The inverse sensor models a map can be built with: the learned 12-10-1 network
//! (the paper's, and the GPU kernel's) or the analytic baseline (CPU only).

use std::fmt;
use std::str::FromStr;

use crate::constants::{ISM_HIDDEN, N_SENSORS};
use crate::ism::analytic::AnalyticIsm;
use crate::ism::model_file::Model;
use crate::ism::network::Network;

/// A local model: the occupancy probability of a robot-frame point given a stop's
/// averaged readings, with the per-stop work done once in [`LocalModel::prepare`].
/// The CPU mapper is generic over it.
pub trait LocalModel: Sync {
    /// What a stop's readings turn into before the per-cell evaluations.
    type Stop;
    /// The per-stop part, from averaged readings (counts).
    fn prepare(&self, sensors: &[f32; N_SENSORS]) -> Self::Stop;
    /// P(occupied) at robot-frame point (x, y) mm; `r_mm` is the local-map radius.
    fn eval(&self, stop: &Self::Stop, x: f32, y: f32, r_mm: f32) -> f32;
}

impl LocalModel for Network {
    type Stop = [f32; ISM_HIDDEN];
    #[inline]
    fn prepare(&self, sensors: &[f32; N_SENSORS]) -> Self::Stop {
        self.stop_pre(sensors)
    }
    #[inline]
    fn eval(&self, pre: &Self::Stop, x: f32, y: f32, r_mm: f32) -> f32 {
        self.eval_cell(pre, x, y, r_mm)
    }
}

/// `--ism`: which inverse sensor model maps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IsmKind {
    /// The learned 12-10-1 network (`--model`, else the shipped default). The default.
    #[default]
    Network,
    /// The analytic baseline built from the calibration curve ([`AnalyticIsm`]).
    Analytic,
}

impl IsmKind {
    /// The command-line name.
    pub fn as_str(self) -> &'static str {
        match self {
            IsmKind::Network => "network",
            IsmKind::Analytic => "analytic",
        }
    }
}

impl fmt::Display for IsmKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for IsmKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "network" => Ok(IsmKind::Network),
            "analytic" => Ok(IsmKind::Analytic),
            o => Err(format!(
                "unknown inverse sensor model {o:?} (network, analytic)"
            )),
        }
    }
}

/// An inverse sensor model ready to map with.
// One model per job, passed by reference: boxing the larger variant would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum SensorModel {
    /// A learned network and its file's prior and radius.
    Learned(Model),
    /// The analytic baseline.
    Analytic(AnalyticIsm),
}

impl SensorModel {
    /// The reference an update is measured against with `--prior model` (an output
    /// equal to it changes nothing): a network's fusion reference, else its prior.
    pub fn prior(&self) -> f32 {
        match self {
            SensorModel::Learned(m) => m.reference(),
            SensorModel::Analytic(a) => a.params.prior,
        }
    }

    /// The local-map radius R, mm.
    pub fn radius_mm(&self) -> f32 {
        match self {
            SensorModel::Learned(m) => m.radius_mm,
            SensorModel::Analytic(a) => a.radius_mm,
        }
    }

    /// The robot it maps for.
    pub fn robot(&self) -> &crate::robot_description::RobotDescription {
        match self {
            SensorModel::Learned(m) => &m.robot,
            SensorModel::Analytic(a) => &a.robot,
        }
    }

    /// Which kind it is.
    pub fn kind(&self) -> IsmKind {
        match self {
            SensorModel::Learned(_) => IsmKind::Network,
            SensorModel::Analytic(_) => IsmKind::Analytic,
        }
    }
}

impl From<Model> for SensorModel {
    fn from(m: Model) -> Self {
        SensorModel::Learned(m)
    }
}
