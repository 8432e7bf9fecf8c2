//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong in `locotouch-gait`.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum GaitError {
    /// An input outside the function's domain (negative time, non-positive reference, NaN).
    #[error("invalid input {name} = {value}: {reason}")]
    InvalidInput {
        /// Which input.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must satisfy.
        reason: &'static str,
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
    /// Batched buffers of different lengths.
    #[error("batch size mismatch for {what}: expected {expected}, got {got}")]
    BatchSize {
        /// Which buffer.
        what: &'static str,
        /// Number of environments.
        expected: usize,
        /// Length given.
        got: usize,
    },
}

/// Shorthand for results in this crate.
pub type Result<T, E = GaitError> = std::result::Result<T, E>;
