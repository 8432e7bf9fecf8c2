//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong in `locotouch-discrepancy`.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum DiscrepancyError {
    /// A buffer or a series has the wrong size.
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
    /// A recording lacks what a tier needs: the line number (1-based), the field and why.
    #[error("recording line {line}, field `{field}`: {message}")]
    Recording {
        /// 1-based line number.
        line: usize,
        /// The field at fault (`-` for the line as a whole).
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The tactile model refused a configuration or an input.
    #[error("tactile: {0}")]
    Tactile(#[from] locotouch_tactile::TactileError),
    /// The environment (a recording's format, the simulated world) refused.
    #[error(transparent)]
    Env(#[from] locotouch_env::EnvError),
}

/// Shorthand for results in this crate.
pub type Result<T, E = DiscrepancyError> = std::result::Result<T, E>;
