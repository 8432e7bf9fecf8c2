//! The crate's errors.

use std::path::PathBuf;

use thiserror::Error;

/// Errors of the recorders, the reader and the live server.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum VizError {
    /// The Foxglove SDK refused something (a channel, the writer, the server).
    #[error("foxglove, {context}: {message}")]
    Foxglove {
        /// What was being done.
        context: String,
        /// The SDK's message.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{context} {path}: {source}")]
    Io {
        /// What was being done.
        context: &'static str,
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// An MCAP file could not be read, or is not a recording of ours.
    #[error("{path}: {message}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// The recording format refused a header or a frame.
    #[error("recording: {0}")]
    Recording(#[from] locotouch_env::EnvError),
    /// A setting is out of its range.
    #[error("{what}: {reason}")]
    Config {
        /// The setting.
        what: &'static str,
        /// Why it does not fit.
        reason: String,
    },
}

/// The crate's result type.
pub type Result<T, E = VizError> = std::result::Result<T, E>;

impl From<VizError> for locotouch_go1::RuntimeError {
    fn from(e: VizError) -> Self {
        locotouch_go1::RuntimeError::Sink {
            sink: "locotouch-foxglove".into(),
            message: e.to_string(),
        }
    }
}
