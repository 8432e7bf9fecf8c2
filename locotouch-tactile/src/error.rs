//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong in `locotouch-tactile`.
///
/// Every variant names the offending parameter or input so that a caller can
/// report it without guessing.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum TactileError {
    /// A configuration or input parameter is out of its valid range (negative size, NaN, ...).
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's name, as in the config or the call.
        name: &'static str,
        /// The value that was given.
        value: f64,
        /// What the value must satisfy.
        reason: &'static str,
    },
    /// A pose contains NaN or infinite numbers.
    #[error("invalid pose: {what} is not finite")]
    NonFinitePose {
        /// Which part of the pose (translation or rotation).
        what: &'static str,
    },
    /// A model name that is not one of `intersect`, `filtered`, `expanded`.
    #[error("unknown taxel model `{0}` (expected one of: intersect, filtered, expanded)")]
    UnknownModel(String),
    /// A taxel index outside the layout.
    #[error("taxel (row {row}, column {col}) is outside the {rows} x {cols} layout (1-based)")]
    TaxelOutOfRange {
        /// 1-based row that was asked for.
        row: usize,
        /// 1-based column that was asked for.
        col: usize,
        /// Rows in the layout.
        rows: usize,
        /// Columns in the layout.
        cols: usize,
    },
    /// Two buffers that must describe the same layout do not.
    #[error("size mismatch for {what}: expected {expected}, got {got}")]
    SizeMismatch {
        /// What was being matched.
        what: &'static str,
        /// The size the layout requires.
        expected: usize,
        /// The size that was given.
        got: usize,
    },
    /// A resting object finds no support under it (it lies entirely off the back).
    #[error("the object has no support under it: it lies off the supporting region")]
    NoSupport,
    /// A calibration trace cannot give an answer (too few samples, no overlap seen, ...).
    #[error("calibration trace unusable: {0}")]
    Calibration(&'static str),
    /// A frame from the real sensor was rejected.
    #[error(transparent)]
    Frame(#[from] crate::serial::FrameError),
    /// An I/O error on the sensor link, with what was being done.
    #[error("sensor link: {context}: {message}")]
    Io {
        /// What the driver was doing.
        context: &'static str,
        /// The operating system's message.
        message: String,
    },
}

/// Shorthand for results in this crate.
pub type Result<T, E = TactileError> = std::result::Result<T, E>;

/// Checks that `value` is finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(TactileError::InvalidParameter {
            name,
            value,
            reason: "must be finite and > 0",
        })
    }
}

/// Checks that `value` is finite and not negative.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(TactileError::InvalidParameter {
            name,
            value,
            reason: "must be finite and >= 0",
        })
    }
}

/// Checks that `value` is a probability.
pub(crate) fn probability(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && (0.0..=1.0).contains(&value) {
        Ok(value)
    } else {
        Err(TactileError::InvalidParameter {
            name,
            value,
            reason: "must be in [0, 1]",
        })
    }
}

/// Checks that `value` is finite.
pub(crate) fn finite(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(TactileError::InvalidParameter {
            name,
            value,
            reason: "must be finite",
        })
    }
}
