//! `locotouch._locotouch`: the native half of the `locotouch` Python package.
//!
//! The Python package (`python/locotouch`) wraps these classes and functions in Gymnasium's
//! interfaces; this module holds what runs in Rust: the batched environment stepped with the
//! GIL released into NumPy arrays it owns, the shipped and trained policies, the tactile model,
//! the gait reward, the recording format and the discrepancy diagnosis, and the worker and learner halves of
//! our PPO and of the student's DAgger for a distributed run.
//!
//! Every configuration crosses the boundary as JSON (a Python dict is `json.dumps`ed by the
//! package) and is read by the same serde structs as the Rust crates, so an unknown field or a
//! wrong type is refused with its path (`observation.history: invalid type ...`).

mod config;
mod distill;
mod env;
mod errors;
mod policy;
mod pool;
mod tools;
mod train;

use pyo3::prelude::*;

/// The native module.
#[pymodule]
fn _locotouch(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("ConfigError", py.get_type::<errors::ConfigError>())?;
    m.add("ClosedError", py.get_type::<errors::ClosedError>())?;
    m.add(
        "RAPIER_BUILD",
        format!("{:?}", locotouch_env::world::RAPIER_BUILD).to_lowercase(),
    )?;
    m.add_function(wrap_pyfunction!(config::preset_config_json, m)?)?;
    m.add_function(wrap_pyfunction!(config::resolve_config_json, m)?)?;
    m.add_function(wrap_pyfunction!(config::preset_names, m)?)?;
    m.add_class::<env::NativeBatchEnv>()?;
    m.add_class::<policy::NativePolicy>()?;
    m.add_function(wrap_pyfunction!(policy::unpack_shipped, m)?)?;
    m.add_function(wrap_pyfunction!(tools::tactile_map, m)?)?;
    m.add_function(wrap_pyfunction!(tools::f_sym, m)?)?;
    m.add_class::<tools::NativeGaitReward>()?;
    m.add_function(wrap_pyfunction!(tools::read_recording, m)?)?;
    m.add_function(wrap_pyfunction!(tools::write_recording, m)?)?;
    m.add_function(wrap_pyfunction!(tools::diagnose_recording, m)?)?;
    m.add_class::<train::NativePpoWorker>()?;
    m.add_class::<train::NativePpoLearner>()?;
    m.add_function(wrap_pyfunction!(train::train_recipe_json, m)?)?;
    m.add_function(wrap_pyfunction!(train::iteration_seed, m)?)?;
    m.add_function(wrap_pyfunction!(train::worker_seed, m)?)?;
    m.add_function(wrap_pyfunction!(train::write_training_logs, m)?)?;
    m.add_function(wrap_pyfunction!(train::read_training_logs, m)?)?;
    m.add_class::<distill::NativeDaggerWorker>()?;
    m.add_class::<distill::NativeDaggerLearner>()?;
    m.add_function(wrap_pyfunction!(distill::distill_recipe_json, m)?)?;
    m.add_function(wrap_pyfunction!(distill::load_teacher, m)?)?;
    Ok(())
}
