//! The thread pools a native object steps or trains on.

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

use crate::errors::ConfigError;

/// A rayon pool of `threads` threads of its own (a Ray worker that should use its reserved
/// cores), or none for rayon's global pool; 0 threads is a `ConfigError`.
pub fn thread_pool(threads: Option<usize>) -> PyResult<Option<rayon::ThreadPool>> {
    match threads {
        None => Ok(None),
        Some(0) => Err(ConfigError::new_err(
            "num_threads: 0 threads (None uses rayon's global pool)",
        )),
        Some(k) => rayon::ThreadPoolBuilder::new()
            .num_threads(k)
            .build()
            .map(Some)
            .map_err(|e| PyRuntimeError::new_err(format!("thread pool: {e}"))),
    }
}

/// Runs `f` on `pool`, or on the caller's thread (rayon's global pool) without one.
pub fn install<T: Send>(pool: &Option<rayon::ThreadPool>, f: impl FnOnce() -> T + Send) -> T {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}
