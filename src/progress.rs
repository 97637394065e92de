//! How long library work reports how far it got. The `gridfuse` binary shows an
//! indicatif progress bar; a library user passes [`NoProgress`] or their own type.

/// Receives progress reports from long work (training, evaluation suites).
pub trait Progress {
    /// The work has reached `done` units (of the length the caller set up).
    fn set_position(&self, done: u64);
    /// A short status line, e.g. `block MSE 0.0412`.
    fn set_message(&self, message: String);
}

/// Reports nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn set_position(&self, _done: u64) {}
    fn set_message(&self, _message: String) {}
}

#[cfg(feature = "cli")]
impl Progress for indicatif::ProgressBar {
    fn set_position(&self, done: u64) {
        indicatif::ProgressBar::set_position(self, done);
    }
    fn set_message(&self, message: String) {
        indicatif::ProgressBar::set_message(self, message);
    }
}
