//! Run logs in JSON Lines (DESIGN §9): a header line, then one line per stop.

pub mod log;

pub use log::{LogHeader, LogStop, RunLog};
