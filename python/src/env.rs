//! The batched environment, stepped with the GIL released into NumPy arrays it owns.

use locotouch_env::env::{NUM_REWARD_TERMS, Termination};
use locotouch_env::{BatchEnv, EnvConfig, NUM_JOINTS, PRIVILEGED_CRITIC_DIM, StepOut};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::config;
use crate::errors::{ClosedError, env_err, json_err};

/// The environment's state (gone once closed).
struct Inner {
    batch: BatchEnv,
    /// A pool of its own when the caller asked for a thread count (a Ray worker that should
    /// use one core); otherwise rayon's global pool.
    pool: Option<rayon::ThreadPool>,
}

impl Inner {
    fn run<T: Send>(&mut self, f: impl FnOnce(&mut BatchEnv) -> T + Send) -> T {
        let batch = &mut self.batch;
        crate::pool::install(&self.pool, || f(batch))
    }
}

/// `n` transport environments (`locotouch_env::BatchEnv`) whose step writes the observations,
/// rewards and flags into arrays this object owns: the same arrays every step, overwritten in
/// place (copy what you keep). Same-step autoreset: an environment whose episode ended is
/// reset within the step, its row holds the new episode's first observation, and the ended
/// episode's last observation is in the `final_*` arrays (when `keep_final_observations`).
#[pyclass(module = "locotouch._locotouch")]
pub struct NativeBatchEnv {
    inner: Option<Inner>,
    config: EnvConfig,
    num_envs: usize,
    seed: u64,
    threads: Option<usize>,
    keep_final: bool,
    /// Actor inputs `(n, actor_dim)`.
    #[pyo3(get)]
    actor: Py<PyArray2<f32>>,
    /// Critic inputs `(n, critic_dim)`.
    #[pyo3(get)]
    critic: Py<PyArray2<f32>>,
    /// Tactile maps `(n, tactile_dim)` (`tactile_dim` 0 when the group is off).
    #[pyo3(get)]
    tactile: Py<PyArray2<f32>>,
    /// Total rewards `(n,)`.
    #[pyo3(get)]
    reward: Py<PyArray1<f32>>,
    /// Per-term rewards `(n, 23)`, columns in `reward_term_names` order.
    #[pyo3(get)]
    terms: Py<PyArray2<f32>>,
    /// The episode failed `(n,)`.
    #[pyo3(get)]
    terminated: Py<PyArray1<bool>>,
    /// The episode hit its time limit `(n,)`.
    #[pyo3(get)]
    truncated: Py<PyArray1<bool>>,
    /// Last actor inputs of the episodes that ended in the last step, before their reset.
    #[pyo3(get)]
    final_actor: Py<PyArray2<f32>>,
    /// Last critic inputs of the episodes that ended.
    #[pyo3(get)]
    final_critic: Py<PyArray2<f32>>,
    /// Last tactile maps of the episodes that ended.
    #[pyo3(get)]
    final_tactile: Py<PyArray2<f32>>,
    /// Why each episode that ended in the last step failed: the index into
    /// `termination_names`, -1 where it did not fail (it goes on, or it timed out).
    #[pyo3(get)]
    termination: Py<PyArray1<i8>>,
    /// The length in policy steps of each episode that ended in the last step, 0 elsewhere.
    #[pyo3(get)]
    episode_steps: Py<PyArray1<u32>>,
}

fn zeros2<T: numpy::Element>(py: Python<'_>, r: usize, c: usize) -> Py<PyArray2<T>> {
    PyArray2::<T>::zeros(py, [r, c], false).unbind()
}

fn zeros1<T: numpy::Element>(py: Python<'_>, n: usize) -> Py<PyArray1<T>> {
    PyArray1::<T>::zeros(py, [n], false).unbind()
}

/// A mutable view of one of the env's own arrays (always C-contiguous: it made them).
macro_rules! view_mut {
    ($py:expr, $arr:expr, $guard:ident) => {
        let mut $guard = $arr.bind($py).try_readwrite().map_err(|e| {
            PyRuntimeError::new_err(format!("an output array is borrowed elsewhere: {e}"))
        })?;
    };
}

fn slice_mut<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    guard: &'a mut numpy::PyReadwriteArray<'_, T, D>,
) -> PyResult<&'a mut [T]> {
    guard
        .as_slice_mut()
        .map_err(|e| PyRuntimeError::new_err(format!("an output array: {e}")))
}

fn closed() -> PyErr {
    ClosedError::new_err("the environment is closed")
}

impl NativeBatchEnv {
    fn inner(&mut self) -> PyResult<&mut Inner> {
        self.inner.as_mut().ok_or_else(closed)
    }

    fn build(
        config: &EnvConfig,
        n: usize,
        seed: u64,
        threads: Option<usize>,
        keep_final: bool,
    ) -> PyResult<Inner> {
        let pool = crate::pool::thread_pool(threads)?;
        let mut batch = crate::pool::install(&pool, || BatchEnv::new(config.clone(), n, seed))
            .map_err(env_err)?;
        batch.set_keep_final_observations(keep_final);
        Ok(Inner { batch, pool })
    }

    /// Writes the current observations (after a reset) into the arrays.
    fn write_observations(&mut self, py: Python<'_>) -> PyResult<()> {
        view_mut!(py, self.actor, a);
        view_mut!(py, self.critic, c);
        view_mut!(py, self.tactile, t);
        let (a, c, t) = (slice_mut(&mut a)?, slice_mut(&mut c)?, slice_mut(&mut t)?);
        let inner = self.inner.as_mut().ok_or_else(closed)?;
        inner.batch.observe_into(a, c, t).map_err(env_err)
    }
}

#[pymethods]
impl NativeBatchEnv {
    /// `num_envs` environments of the configuration `config_json` (a full `EnvConfig` as
    /// JSON: see `resolve_config_json`), seeded with `seed`; their observations are written.
    #[new]
    #[pyo3(signature = (config_json, num_envs, seed=0, num_threads=None, keep_final_observations=true))]
    fn new(
        py: Python<'_>,
        config_json: &str,
        num_envs: usize,
        seed: u64,
        num_threads: Option<usize>,
        keep_final_observations: bool,
    ) -> PyResult<Self> {
        let config: EnvConfig = config::from_value(
            "environment config",
            config::parse("environment config", Some(config_json))?,
        )?;
        let inner = py.detach(|| {
            Self::build(
                &config,
                num_envs,
                seed,
                num_threads,
                keep_final_observations,
            )
        })?;
        let b = &inner.batch;
        let (a, c, t) = (b.actor_dim(), b.critic_dim(), b.tactile_dim());
        let n = num_envs;
        let mut me = Self {
            inner: Some(inner),
            config,
            num_envs: n,
            seed,
            threads: num_threads,
            keep_final: keep_final_observations,
            actor: zeros2(py, n, a),
            critic: zeros2(py, n, c),
            tactile: zeros2(py, n, t),
            reward: zeros1(py, n),
            terms: zeros2(py, n, NUM_REWARD_TERMS),
            terminated: zeros1(py, n),
            truncated: zeros1(py, n),
            final_actor: zeros2(py, n, a),
            final_critic: zeros2(py, n, c),
            final_tactile: zeros2(py, n, t),
            termination: zeros1(py, n),
            episode_steps: zeros1(py, n),
        };
        me.write_observations(py)?;
        Ok(me)
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// The seed the worlds were built from.
    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }

    /// The configuration, as JSON.
    #[getter]
    fn config_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.config).map_err(json_err)
    }

    /// `(actor_dim, critic_dim, tactile_dim, proprio_dim, privileged_dim)`: the widths of the
    /// groups (`proprio_dim`: the first columns of the actor input; `privileged_dim`: the last
    /// columns of the critic input, 0 without `critic_privileged`).
    #[getter]
    fn dims(&mut self) -> PyResult<(usize, usize, usize, usize, usize)> {
        let config = self.config.clone();
        let b = &self.inner()?.batch;
        let proprio = locotouch_env::PROPRIO_FRAME * config.observation.history;
        let privileged = if config.observations.critic_privileged {
            PRIVILEGED_CRITIC_DIM
        } else {
            0
        };
        Ok((
            b.actor_dim(),
            b.critic_dim(),
            b.tactile_dim(),
            proprio,
            privileged,
        ))
    }

    /// `(channels, rows, cols)` of a tactile map: `(2, 17, 13)` on the Go1's back.
    #[getter]
    fn tactile_shape(&mut self) -> PyResult<(usize, usize, usize)> {
        let b = &self.inner()?.batch;
        let map = b.envs()[0].tactile_map();
        Ok((2, map.rows(), map.cols()))
    }

    /// Policy steps of a full episode.
    #[getter]
    fn max_episode_steps(&mut self) -> PyResult<u32> {
        Ok(self.inner()?.batch.envs()[0].max_episode_steps())
    }

    /// The policy step, s (0.02: 50 Hz).
    #[getter]
    fn policy_dt_s(&mut self) -> PyResult<f32> {
        Ok(self.inner()?.batch.envs()[0].policy_dt_s())
    }

    /// Raw actions are clipped to `+-action_clip` before scaling.
    #[getter]
    fn action_clip(&self) -> f32 {
        self.config.action.clip
    }

    /// The names of the reward terms, in the columns' order of `terms`.
    #[getter]
    fn reward_term_names(&self) -> Vec<&'static str> {
        self.config
            .rewards
            .named()
            .iter()
            .map(|(n, _)| *n)
            .collect()
    }

    /// The termination causes, in the order of the codes of `termination`.
    #[staticmethod]
    fn termination_names() -> Vec<&'static str> {
        Termination::ALL.iter().map(|t| t.name()).collect()
    }

    /// Worlds reset because their simulation went non-finite, since construction.
    #[getter]
    fn non_finite_resets(&mut self) -> PyResult<u64> {
        Ok(self.inner()?.batch.non_finite_resets())
    }

    /// Each environment's velocity command `(n, 3)`: vx, vy (m/s), wz (rad/s).
    fn commands<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let b = &self.inner()?.batch;
        let rows: Vec<Vec<f32>> = b.envs().iter().map(|e| e.command().to_vec()).collect();
        PyArray2::from_vec2(py, &rows).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Sets every environment's command (`(n, 3)`: vx, vy m/s, wz rad/s) until its next
    /// resample (a scripted run; the curriculum draws a new one at a reset).
    fn set_commands(&mut self, commands: PyReadonlyArray2<'_, f32>) -> PyResult<()> {
        let n = self.num_envs;
        if commands.shape() != [n, 3] {
            return Err(PyValueError::new_err(format!(
                "commands: expected shape ({n}, 3), got {:?}",
                commands.shape()
            )));
        }
        let c = commands.as_array();
        if c.iter().any(|v| !v.is_finite()) {
            return Err(PyValueError::new_err("commands: not finite"));
        }
        let b = &mut self.inner()?.batch;
        for (i, env) in b.envs_mut().iter_mut().enumerate() {
            env.set_command([c[[i, 0]], c[[i, 1]], c[[i, 2]]]);
        }
        Ok(())
    }

    /// Each environment's current episode length, in policy steps `(n,)`.
    fn episode_lengths<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<u32>>> {
        let b = &self.inner()?.batch;
        let steps: Vec<u32> = b.envs().iter().map(|e| e.episode_stats().steps).collect();
        Ok(PyArray1::from_vec(py, steps))
    }

    /// Moves each environment's episode to step `steps[i]` of its length (rsl_rl's
    /// `init_at_random_ep_len` sets them so): the time limit then comes earlier.
    fn set_episode_lengths(&mut self, steps: PyReadonlyArray1<'_, u32>) -> PyResult<()> {
        let n = self.num_envs;
        let s = steps.as_array();
        if s.len() != n {
            return Err(PyValueError::new_err(format!(
                "episode lengths: {} values for {n} environments",
                s.len()
            )));
        }
        let b = &mut self.inner()?.batch;
        for (env, &k) in b.envs_mut().iter_mut().zip(s.iter()) {
            env.set_episode_step(k);
        }
        Ok(())
    }

    /// Resets every world (`random_lengths`: episodes start at random steps of their length,
    /// as rsl_rl's `init_at_random_ep_len`) and writes the observations.
    #[pyo3(signature = (random_lengths=false))]
    fn reset(&mut self, py: Python<'_>, random_lengths: bool) -> PyResult<()> {
        let inner = self.inner()?;
        py.detach(|| inner.run(|b| b.reset_all(random_lengths)))
            .map_err(env_err)?;
        self.write_observations(py)
    }

    /// Rebuilds the worlds from `seed` (the same seed gives the same run; the curriculum
    /// starts over) and writes the observations.
    fn reseed(&mut self, py: Python<'_>, seed: u64) -> PyResult<()> {
        self.inner()?;
        let (config, n, threads, keep) =
            (&self.config, self.num_envs, self.threads, self.keep_final);
        let inner = py.detach(|| Self::build(config, n, seed, threads, keep))?;
        self.inner = Some(inner);
        self.seed = seed;
        self.write_observations(py)
    }

    /// One policy step of every environment with `actions` (`(n, 12)` float32, C-contiguous,
    /// finite; checked before anything moves, so a refused call leaves every world as it
    /// was). Runs without the GIL.
    fn step(&mut self, py: Python<'_>, actions: PyReadonlyArray2<'_, f32>) -> PyResult<()> {
        let n = self.num_envs;
        if actions.shape() != [n, NUM_JOINTS] {
            return Err(PyValueError::new_err(format!(
                "actions: expected shape ({n}, {NUM_JOINTS}), got {:?}",
                actions.shape()
            )));
        }
        let act = actions
            .as_slice()
            .map_err(|_| PyValueError::new_err("actions: not C-contiguous"))?;
        if let Some(k) = act.iter().position(|v| !v.is_finite()) {
            let (i, j) = (k / NUM_JOINTS, k % NUM_JOINTS);
            return Err(PyValueError::new_err(format!(
                "actions: element ({i}, {j}) is {} (environment {i} of {n}, joint {j}); nothing was stepped",
                act[k]
            )));
        }
        view_mut!(py, self.actor, actor);
        view_mut!(py, self.critic, critic);
        view_mut!(py, self.tactile, tactile);
        view_mut!(py, self.reward, reward);
        view_mut!(py, self.terms, terms);
        view_mut!(py, self.terminated, terminated);
        view_mut!(py, self.truncated, truncated);
        let out = StepOut {
            actor: slice_mut(&mut actor)?,
            critic: slice_mut(&mut critic)?,
            tactile: slice_mut(&mut tactile)?,
            reward: slice_mut(&mut reward)?,
            terms: slice_mut(&mut terms)?,
            terminated: slice_mut(&mut terminated)?,
            truncated: slice_mut(&mut truncated)?,
        };
        let inner = self.inner.as_mut().ok_or_else(closed)?;
        py.detach(|| inner.run(|b| b.step_into(act, out)))
            .map_err(env_err)?;
        // The episodes that ended: their cause, length and last observation.
        view_mut!(py, self.termination, code);
        view_mut!(py, self.episode_steps, steps);
        view_mut!(py, self.final_actor, fa);
        view_mut!(py, self.final_critic, fc);
        view_mut!(py, self.final_tactile, ft);
        let (code, steps) = (slice_mut(&mut code)?, slice_mut(&mut steps)?);
        let (fa, fc, ft) = (
            slice_mut(&mut fa)?,
            slice_mut(&mut fc)?,
            slice_mut(&mut ft)?,
        );
        let b = &inner.batch;
        let (a, c, t) = (b.actor_dim(), b.critic_dim(), b.tactile_dim());
        let finals = b.final_observations();
        for (i, end) in b.step_ends().iter().enumerate() {
            code[i] = -1;
            steps[i] = 0;
            let Some(end) = end else { continue };
            steps[i] = end.steps;
            if let Some(cause) = end.termination {
                code[i] = Termination::ALL
                    .iter()
                    .position(|x| *x == cause)
                    .map_or(-1, |k| k as i8);
            }
            if let Some(f) = &finals {
                fa[i * a..(i + 1) * a].copy_from_slice(&f.actor[i * a..(i + 1) * a]);
                fc[i * c..(i + 1) * c].copy_from_slice(&f.critic[i * c..(i + 1) * c]);
                ft[i * t..(i + 1) * t].copy_from_slice(&f.tactile[i * t..(i + 1) * t]);
            }
        }
        Ok(())
    }

    /// Frees the worlds; any later call but `close` raises `ClosedError`.
    fn close(&mut self) {
        self.inner = None;
    }

    /// The environment was closed.
    #[getter]
    fn closed(&self) -> bool {
        self.inner.is_none()
    }
}
