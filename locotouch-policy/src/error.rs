//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong in `locotouch-policy`.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PolicyError {
    /// A buffer does not have the size the network or algorithm needs.
    #[error("shape mismatch for {what}: expected {expected}, got {got}")]
    Shape {
        /// Which buffer.
        what: String,
        /// Expected number of elements.
        expected: usize,
        /// Number given.
        got: usize,
    },
    /// A configuration value out of range.
    #[error("invalid config {name} = {value}: {reason}")]
    InvalidConfig {
        /// Which field.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must satisfy.
        reason: &'static str,
    },
    /// A checkpoint could not be read or does not match the network.
    #[error("checkpoint {path}: {reason}")]
    Checkpoint {
        /// The file.
        path: String,
        /// What is wrong with it.
        reason: String,
    },
    /// File-system error, with the path.
    #[error("{path}: {source}")]
    Io {
        /// The path being read or written.
        path: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A non-finite value appeared in training (loss or gradient).
    #[error("non-finite {what} at iteration {iteration}")]
    NonFinite {
        /// What went non-finite.
        what: &'static str,
        /// Training iteration.
        iteration: usize,
    },
    /// An environment reported an error.
    #[error("environment: {0}")]
    Env(String),
    /// A thread could not be started.
    #[error("could not start {what}: {source}")]
    Thread {
        /// Which thread.
        what: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

/// Shorthand for results in this crate.
pub type Result<T, E = PolicyError> = std::result::Result<T, E>;

pub(crate) fn check_len(what: &str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(PolicyError::Shape {
            what: what.to_string(),
            expected,
            got,
        })
    }
}
