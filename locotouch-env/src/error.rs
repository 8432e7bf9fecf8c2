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
    /// The simulation produced a non-finite state (a world that blew up); `BatchEnv` resets
    /// such a world and reports it as terminated.
    #[error("the simulation produced a non-finite state at t = {time_s} s")]
    NonFinite {
        /// The world's time, s.
        time_s: f64,
    },
    /// A robot model file could not be used.
    #[error("robot model: {0}")]
    Model(String),
    /// I/O on a recording or a model file.
    #[error("recording I/O: {0}")]
    Io(#[from] std::io::Error),
}

/// A buffer of `got` values where `expected` are needed is a [`EnvError::Size`].
pub(crate) fn check_size(what: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(EnvError::Size {
            what,
            expected,
            got,
        })
    }
}

/// Shorthand for results in this crate.
pub type Result<T, E = EnvError> = std::result::Result<T, E>;
