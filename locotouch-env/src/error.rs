//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong in `locotouch-env`.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum EnvError {
    /// A buffer has the wrong size.
    #[error("size mismatch for {what}: expected {expected}, got {got}")]
    Size {
        /// Which buffer.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A configuration value is out of range.
    #[error("invalid config {name} = {value}: {reason}")]
    InvalidConfig {
        /// Which field.
        name: &'static str,
        /// The value.
        value: f64,
        /// What it must satisfy.
        reason: &'static str,
    },
    /// A recording line could not be read: the line number (1-based), the field and why.
    #[error("recording line {line}, field `{field}`: {message}")]
    Recording {
        /// 1-based line number.
        line: usize,
        /// The field at fault (`-` for the line as a whole).
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A robot model file could not be used.
    #[error("robot model: {0}")]
    Model(String),
    /// I/O on a recording or a model file.
    #[error("recording I/O: {0}")]
    Io(#[from] std::io::Error),
}

/// Shorthand for results in this crate.
pub type Result<T, E = EnvError> = std::result::Result<T, E>;
