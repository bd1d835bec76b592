//! The library's error type. Every error that comes from what a user handed us (a file, a flag, a
//! field) is `BadInput` and names where the problem is; the binary maps it to exit code 2.

use std::path::{Path, PathBuf};

/// Errors of the mrmap library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The input (a file, a field of a file, a command-line value) is wrong.
    #[error("{}: {message}", .path.display())]
    BadInput {
        /// The file (or flag) at fault.
        path: PathBuf,
        /// What is wrong with it, naming the field where there is one.
        message: String,
    },
    /// Writing an output failed (disk full, permissions, ...).
    #[error("cannot write {}", .path.display())]
    Output {
        /// The output path.
        path: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// The middleware (DDS) failed: a participant, a topic or a write.
    #[error("{0}")]
    Middleware(String),
}

impl Error {
    /// A bad-input error about `path`.
    pub fn bad_input(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Error::BadInput {
            path: path.as_ref().to_path_buf(),
            message: message.into(),
        }
    }

    /// An output error about `path`.
    pub fn output(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Output {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    /// True when the user's input is at fault (exit code 2).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, Error::BadInput { .. })
    }
}

/// Result with the library's error.
pub type Result<T, E = Error> = std::result::Result<T, E>;
