//! The crate's one error type at its boundary.

use std::path::PathBuf;

/// Everything that can go wrong in gridfuse, with enough context to find the place.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A malformed input file: names the file, the line (1-based) and the field.
    #[error("{}:{line}: {field}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The line, 1-based.
        line: usize,
        /// The field (key) that is wrong, or `(line)` / `(document)`.
        field: String,
        /// What was wrong.
        message: String,
    },
    /// A file that parsed but whose content is not valid (no line to point at).
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// An I/O failure on a named file.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        #[source]
        /// The underlying error.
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

/// The crate's result type.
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

/// 1-based line of a byte offset in `text` (for messages that name the line).
pub fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// The 1-based line where `"key":` appears as a key of the top-level object, if it does
/// (a small scanner that skips strings and nested objects/arrays).
pub fn top_level_key_line(text: &str, key: &str) -> Option<usize> {
    let bytes = text.as_bytes();
    let mut depth = 0usize;
    let mut line = 1usize;
    let mut i = 0usize;
    while i < bytes.len() {
        match bytes[i] {
            b'\n' => line += 1,
            b'{' | b'[' => depth += 1,
            b'}' | b']' => depth = depth.saturating_sub(1),
            b'"' => {
                let start = i + 1;
                let mut j = start;
                while j < bytes.len() && bytes[j] != b'"' {
                    if bytes[j] == b'\\' {
                        j += 1;
                    }
                    j += 1;
                }
                let end = j.min(bytes.len());
                let s = &text[start..end];
                let start_line = line;
                line += s.matches('\n').count();
                let mut k = end + 1;
                while k < bytes.len() && bytes[k].is_ascii_whitespace() {
                    k += 1;
                }
                if depth == 1 && s == key && bytes.get(k) == Some(&b':') {
                    return Some(start_line);
                }
                i = end;
            }
            _ => {}
        }
        i += 1;
    }
    None
}
