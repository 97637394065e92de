//! The crate's one error type at its boundary.

use std::path::PathBuf;

/// Everything that can go wrong in gridfuse, with enough context to find the place.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A malformed input file: names the file, the line (1-based) and the field.
    #[error("{}:{line}: {field}: {message}", path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        field: String,
        message: String,
    },
    /// A file that parsed but whose content is not valid (no line to point at).
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    /// An I/O failure on a named file.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// No GPU adapter could be found (or the one asked for is missing).
    #[error("no GPU adapter: {0}")]
    NoAdapter(String),
    /// A GPU-side failure after an adapter was found.
    #[error("GPU: {0}")]
    Gpu(String),
    /// A bad command-line value or combination of options.
    #[error("{0}")]
    Usage(String),
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Helper for I/O errors on a path.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// Helper for a parse error at a line and field.
    pub fn parse(
        path: impl Into<PathBuf>,
        line: usize,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Error::Parse {
            path: path.into(),
            line,
            field: field.into(),
            message: message.into(),
        }
    }

    /// Helper for an invalid-content error.
    pub fn invalid(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Invalid {
            path: path.into(),
            message: message.into(),
        }
    }
}
