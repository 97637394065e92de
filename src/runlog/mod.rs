//! Run logs in JSON Lines (docs/FORMATS.md): a header line, then one line per stop.

pub mod log;

pub use log::{LogHeader, LogStop, PoseUnits, RunLog, METRE_LIKE_MM};
