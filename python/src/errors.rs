//! Python exceptions for the crates' errors.

use pyo3::PyErr;
use pyo3::create_exception;
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};

create_exception!(
    _locotouch,
    ConfigError,
    PyValueError,
    "A configuration that the Rust side refused: an unknown field, a wrong type or a value out \
     of range (the message names the field)."
);
create_exception!(
    _locotouch,
    ClosedError,
    PyRuntimeError,
    "The environment was closed (`close()`); build a new one."
);

/// An environment error as the Python exception a user expects: bad sizes and values are
/// `ValueError`s, configurations `ConfigError`, files `OSError`, the rest `RuntimeError`.
pub fn env_err(e: locotouch_env::EnvError) -> PyErr {
    use locotouch_env::EnvError as E;
    let text = e.to_string();
    match e {
        E::InvalidConfig { .. } => ConfigError::new_err(text),
        E::Size { .. } | E::Recording { .. } => PyValueError::new_err(text),
        E::Io(_) => PyOSError::new_err(text),
        _ => PyRuntimeError::new_err(text),
    }
}

/// A discrepancy-workflow error.
pub fn discrepancy_err(e: locotouch_discrepancy::DiscrepancyError) -> PyErr {
    use locotouch_discrepancy::DiscrepancyError as E;
    match e {
        E::Env(e) => env_err(e),
        E::InvalidConfig { .. } => ConfigError::new_err(e.to_string()),
        other => PyValueError::new_err(other.to_string()),
    }
}

/// A tactile-model error (a bad shape, pose or parameter).
pub fn tactile_err(e: locotouch_tactile::TactileError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A gait-reward error (a bad parameter or input).
pub fn gait_err(e: locotouch_gait::GaitError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A JSON (de)serialization error of the package's own messages.
pub fn json_err(e: serde_json::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A policy-crate error (the trainer's halves): configurations `ConfigError`, bad sizes
/// `ValueError`, files and checkpoints `OSError`, the rest `RuntimeError`.
pub fn policy_err(e: locotouch_policy::PolicyError) -> PyErr {
    use locotouch_policy::PolicyError as E;
    let text = e.to_string();
    match e {
        E::InvalidConfig { .. } => ConfigError::new_err(text),
        E::Shape { .. } => PyValueError::new_err(text),
        E::Io { .. } | E::Checkpoint { .. } => PyOSError::new_err(text),
        _ => PyRuntimeError::new_err(text),
    }
}
