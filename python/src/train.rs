//! Our PPO split in two for a distributed run: workers that collect rollouts with the weights
//! they are sent (`NativePpoWorker`) and the learner that trains on them (`NativePpoLearner`).
//! Both are the Rust trainer's own parts (`RolloutCollector`, `Rollout::concat_envs`,
//! `Ppo::learn`), so one worker is the in-process trainer, bit for bit; `locotouch.distributed`
//! runs them on Ray.

use std::collections::BTreeMap;
use std::path::PathBuf;

use locotouch_env::NUM_JOINTS;
use locotouch_env::training::{TaskPreset, TrainEnv, TrainEnvConfig, TrainRecipe, input_blocks};
use locotouch_policy::{
    ActorCritic, ActorCriticConfig, EpisodeWindow, IterationLog, Module, Par, PolicyError, Ppo,
    PpoConfig, Rollout, RolloutCollector, Threads, VecEnv, ppo_figures, read_csv, update_rng,
    write_csv,
};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::config;
use crate::errors::{ConfigError, json_err, policy_err};
use crate::policy::threads_of;
use crate::pool::{install, thread_pool};

/// A thread pool of `threads` threads (`None`: rayon's global pool), and the matrix products'
/// parallelism on it.
pub(crate) fn pool_of(threads: Option<usize>) -> PyResult<(Option<rayon::ThreadPool>, Threads)> {
    let pool = thread_pool(threads)?;
    Ok((pool, threads_of(threads.unwrap_or(1))))
}

/// The training recipe of `examples/train.rs` for `task` (the CPU networks 256-128-64, 256
/// worlds, 24 steps a world, seed 0) with the JSON object `overrides` merged over it, its
/// network widths filled in from the environment: a full `TrainRecipe` as JSON.
#[pyfunction]
#[pyo3(signature = (task="teacher", overrides=None))]
pub fn train_recipe_json(task: &str, overrides: Option<&str>) -> PyResult<String> {
    let task: TaskPreset = task.parse().map_err(ConfigError::new_err)?;
    let hidden = vec![256, 128, 64];
    let base = TrainRecipe {
        task,
        env: task.env(),
        train_env: TrainEnvConfig {
            envs: 256,
            seed: 0,
            random_initial_lengths: true,
        },
        policy: ActorCriticConfig {
            actor_hidden: hidden.clone(),
            critic_hidden: hidden,
            ..ActorCriticConfig::default()
        },
        ppo: PpoConfig::default(),
        warm_start_from: None,
    };
    let mut value = serde_json::to_value(&base).map_err(json_err)?;
    config::merge(&mut value, config::parse("training recipe", overrides)?);
    let mut recipe: TrainRecipe = config::from_value("training recipe", value)?;
    fill_widths(&mut recipe);
    serde_json::to_string(&recipe).map_err(json_err)
}

/// The networks' widths from the recipe's environment.
fn fill_widths(recipe: &mut TrainRecipe) {
    let width = |critic| {
        input_blocks(&recipe.env, critic)
            .iter()
            .map(|b| b.1)
            .sum::<usize>()
    };
    recipe.policy.obs_dim = width(false);
    recipe.policy.critic_obs_dim = width(true);
    recipe.policy.actions = NUM_JOINTS;
}

fn read_recipe(recipe_json: &str) -> PyResult<TrainRecipe> {
    let mut recipe: TrainRecipe = config::from_value(
        "training recipe",
        config::parse("training recipe", Some(recipe_json))?,
    )?;
    fill_widths(&mut recipe);
    Ok(recipe)
}

/// The seed of iteration `iteration` of a run seeded `seed` (the Rust runner's formula).
#[pyfunction]
pub fn iteration_seed(seed: u64, iteration: usize) -> u64 {
    locotouch_policy::iteration_seed(seed, iteration)
}

/// Worker `worker`'s seed for the run's `seed` (worker 0: `seed` itself).
#[pyfunction]
pub fn worker_seed(seed: u64, worker: usize) -> u64 {
    locotouch_policy::worker_seed(seed, worker)
}

/// One environment worker of a distributed PPO run: a batch of the recipe's worlds, stepped
/// with the actions of the weights it is sent.
#[pyclass(module = "locotouch._locotouch")]
pub struct NativePpoWorker {
    env: TrainEnv,
    policy: ActorCritic,
    collector: RolloutCollector,
    rollout: Rollout,
    steps: usize,
    pool: Option<rayon::ThreadPool>,
    threads: Threads,
}

pub(crate) fn array2<'py>(
    py: Python<'py>,
    v: &[f32],
    rows: usize,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let cols = v.len() / rows.max(1);
    PyArray1::from_slice(py, v)
        .reshape([rows, cols])
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

#[pymethods]
impl NativePpoWorker {
    /// Worker `worker` of a run of `recipe_json` (a `TrainRecipe`): `envs` worlds seeded
    /// `worker_seed(recipe.train_env.seed, worker)`, stepped on `num_threads` threads of its
    /// own (None: rayon's global pool).
    #[new]
    #[pyo3(signature = (recipe_json, worker=0, envs=None, num_threads=None))]
    fn new(
        py: Python<'_>,
        recipe_json: &str,
        worker: usize,
        envs: Option<usize>,
        num_threads: Option<usize>,
    ) -> PyResult<Self> {
        let recipe = read_recipe(recipe_json)?;
        let (pool, threads) = pool_of(num_threads)?;
        let train_env = TrainEnvConfig {
            envs: envs.unwrap_or(recipe.train_env.envs),
            seed: locotouch_policy::worker_seed(recipe.train_env.seed, worker),
            ..recipe.train_env.clone()
        };
        let env = py
            .detach(|| install(&pool, || TrainEnv::new(recipe.env.clone(), train_env)))
            .map_err(crate::errors::env_err)?;
        locotouch_policy::check_widths(&recipe.policy, &env).map_err(policy_err)?;
        let policy = ActorCritic::new(recipe.policy.clone()).map_err(policy_err)?;
        let collector = RolloutCollector::new(&env);
        Ok(Self {
            env,
            policy,
            collector,
            rollout: Rollout::default(),
            steps: recipe.ppo.steps_per_env,
            pool,
            threads,
        })
    }

    /// Worlds of this worker.
    #[getter]
    fn num_envs(&self) -> usize {
        self.env.num_envs()
    }

    /// Steps a world per collection.
    #[getter]
    fn steps_per_env(&self) -> usize {
        self.steps
    }

    /// Collects one iteration with `weights` (the learner's flat parameters) and the action
    /// noise of `seed`; returns the rollout as NumPy arrays (`obs` `[steps * envs, obs_dim]`,
    /// `critic_obs`, `actions`, `means`, `rewards`, `values`, `log_probs`, `dones`,
    /// `time_outs`, `last_values` `[envs]`, `log_std`), `steps`, `envs`, the episodes that
    /// ended (`episodes` `[k, 2]`: return, length), the environment's figures (`figures`: a
    /// list of (name, value)), its state (`env_state`, the command curriculum) and the
    /// seconds spent (`env_s`, `inference_s`). Runs without the GIL.
    fn collect<'py>(
        &mut self,
        py: Python<'py>,
        weights: PyReadonlyArray1<'py, f32>,
        seed: u64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let flat = weights
            .as_slice()
            .map_err(|e| PyValueError::new_err(format!("weights: {e}")))?;
        self.policy.set_flat_values(flat).map_err(policy_err)?;
        let Self {
            env,
            policy,
            collector,
            rollout,
            steps,
            pool,
            threads,
        } = self;
        let par = threads.par();
        let steps = *steps;
        let mut figures: Vec<(String, f64)> = Vec::new();
        py.detach(|| {
            install(pool, || {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                collector.collect(env, policy, steps, &mut rng, par, rollout)?;
                let mut terms = Vec::new();
                env.drain_reward_terms(&mut terms);
                figures.extend(terms.into_iter().map(|(k, v)| (format!("reward/{k}"), v)));
                env.drain_metrics(&mut figures);
                Ok::<_, PolicyError>(())
            })
        })
        .map_err(policy_err)?;
        let r = &self.rollout;
        let rows = r.steps * r.envs;
        let out = PyDict::new(py);
        out.set_item("steps", r.steps)?;
        out.set_item("envs", r.envs)?;
        for (name, v) in [
            ("obs", &r.obs),
            ("critic_obs", &r.critic_obs),
            ("actions", &r.actions),
            ("means", &r.means),
        ] {
            out.set_item(name, array2(py, v, rows)?)?;
        }
        for (name, v) in [
            ("rewards", &r.rewards),
            ("values", &r.values),
            ("log_probs", &r.log_probs),
            ("last_values", &r.last_values),
            ("log_std", &r.log_std),
        ] {
            out.set_item(name, PyArray1::from_slice(py, v))?;
        }
        out.set_item("dones", PyArray1::from_slice(py, &r.dones))?;
        out.set_item("time_outs", PyArray1::from_slice(py, &r.time_outs))?;
        let eps: Vec<f64> = self
            .collector
            .finished_episodes()
            .iter()
            .flat_map(|&(ret, len)| [ret, len as f64])
            .collect();
        let k = eps.len() / 2;
        out.set_item(
            "episodes",
            PyArray1::from_vec(py, eps)
                .reshape([k, 2])
                .map_err(|e| PyRuntimeError::new_err(e.to_string()))?,
        )?;
        out.set_item("figures", figures)?;
        out.set_item("env_state", self.env.state_json())?;
        let (env_s, inference_s) = self.collector.timings_s();
        out.set_item("env_s", env_s)?;
        out.set_item("inference_s", inference_s)?;
        Ok(out)
    }

    /// The environment's state (the command curriculum) as JSON.
    fn env_state(&self) -> Option<String> {
        self.env.state_json()
    }

    /// Restores what `env_state` returned (a resumed run's, or a replaced worker's).
    fn restore_env_state(&mut self, state: &str) -> PyResult<()> {
        self.env.restore_state_json(state).map_err(policy_err)
    }

    /// The next collection starts from fresh episodes (the worlds are reset).
    fn restart(&mut self) {
        self.collector.restart();
    }
}

/// The learner of a distributed PPO run: the recipe's networks, Adam and the episode window;
/// trains on the workers' rollouts and hands out its weights.
#[pyclass(module = "locotouch._locotouch")]
pub struct NativePpoLearner {
    ppo: Ppo,
    episodes: EpisodeWindow,
    pool: Option<rayon::ThreadPool>,
    threads: Threads,
}

/// Item `name` of `d`, part `k` of what the workers sent.
pub(crate) fn item<'py>(
    d: &Bound<'py, PyDict>,
    k: usize,
    name: &str,
) -> PyResult<Bound<'py, PyAny>> {
    d.get_item(name)?
        .ok_or_else(|| PyValueError::new_err(format!("part {k}: no `{name}`")))
}

/// Item `name` of `d`, a NumPy array of `T` of any shape, copied out flat (C order).
pub(crate) fn flat_vec<T: numpy::Element + Copy>(
    d: &Bound<'_, PyDict>,
    k: usize,
    name: &str,
    dtype: &str,
) -> PyResult<Vec<T>> {
    let any = item(d, k, name)?;
    let a = any.cast::<numpy::PyArrayDyn<T>>().map_err(|_| {
        PyValueError::new_err(format!("part {k}: `{name}` must be a {dtype} array"))
    })?;
    let ro = a
        .try_readonly()
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(match ro.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => ro.as_array().iter().copied().collect(),
    })
}

/// A rollout part from the dict a worker's `collect` returned.
fn rollout_of(d: &Bound<'_, PyDict>, k: usize) -> PyResult<Rollout> {
    let floats = |name: &str| flat_vec::<f32>(d, k, name, "float32");
    let bools = |name: &str| flat_vec::<bool>(d, k, name, "bool");
    Ok(Rollout {
        steps: item(d, k, "steps")?.extract()?,
        envs: item(d, k, "envs")?.extract()?,
        obs: floats("obs")?,
        critic_obs: floats("critic_obs")?,
        actions: floats("actions")?,
        means: floats("means")?,
        rewards: floats("rewards")?,
        values: floats("values")?,
        log_probs: floats("log_probs")?,
        last_values: floats("last_values")?,
        log_std: floats("log_std")?,
        dones: bools("dones")?,
        time_outs: bools("time_outs")?,
        ..Rollout::default()
    })
}

#[pymethods]
impl NativePpoLearner {
    /// The learner of `recipe_json` (a `TrainRecipe`): fresh networks of `recipe.policy`,
    /// PPO of `recipe.ppo`, returns averaged over the last `window` episodes, the update on
    /// `num_threads` threads of its own.
    #[new]
    #[pyo3(signature = (recipe_json, window=200, num_threads=None))]
    fn new(recipe_json: &str, window: usize, num_threads: Option<usize>) -> PyResult<Self> {
        let recipe = read_recipe(recipe_json)?;
        let (pool, threads) = pool_of(num_threads)?;
        let policy = ActorCritic::new(recipe.policy.clone()).map_err(policy_err)?;
        let mut ppo = Ppo::new(recipe.ppo.clone(), policy).map_err(policy_err)?;
        locotouch_env::training::set_mirror_if_used(&mut ppo, &recipe.env)
            .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?;
        Ok(Self {
            ppo,
            episodes: EpisodeWindow::new(window),
            pool,
            threads,
        })
    }

    /// The networks' parameters, flat (what the workers act with).
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_vec(py, self.ppo.policy.flat_values())
    }

    /// Number of parameters.
    #[getter]
    fn num_params(&self) -> usize {
        self.ppo.policy.num_params()
    }

    /// One iteration's learning on the workers' rollouts `parts` (their `collect` dicts, in
    /// worker order: concatenated over the environments) with the update's shuffling from
    /// iteration `seed`: returns the PPO figures (`mean_return`, `value_loss`, ...,
    /// `time/update_s`). Runs without the GIL.
    fn learn<'py>(
        &mut self,
        py: Python<'py>,
        parts: &Bound<'py, PyList>,
        seed: u64,
    ) -> PyResult<Vec<(String, f64)>> {
        let mut rollouts = Vec::with_capacity(parts.len());
        for (k, item) in parts.iter().enumerate() {
            let d = item
                .cast::<PyDict>()
                .map_err(|_| PyValueError::new_err(format!("rollout part {k}: expected a dict")))?;
            rollouts.push(rollout_of(d, k)?);
            if let Some(eps) = d.get_item("episodes")? {
                let a = eps.cast::<PyArray2<f64>>().map_err(|_| {
                    PyValueError::new_err(format!(
                        "rollout part {k}: `episodes` must be a float64 [k, 2] array"
                    ))
                })?;
                let ro = a.readonly();
                if ro.shape()[1] != 2 {
                    return Err(PyValueError::new_err(format!(
                        "rollout part {k}: `episodes` must be [k, 2]"
                    )));
                }
                let v = ro.as_array();
                let list: Vec<(f64, usize)> = v
                    .rows()
                    .into_iter()
                    .map(|r| (r[0], r[1] as usize))
                    .collect();
                self.episodes.extend(&list);
            }
        }
        let Self {
            ppo, pool, threads, ..
        } = self;
        let par: Par = threads.par();
        let (u, update_s) = py
            .detach(|| {
                install(pool, || {
                    let mut merged = Rollout::concat_envs(&rollouts)?;
                    let t0 = std::time::Instant::now();
                    let u = ppo.learn(&mut merged, &mut update_rng(seed), par)?;
                    Ok::<_, PolicyError>((u, t0.elapsed().as_secs_f64()))
                })
            })
            .map_err(policy_err)?;
        let mut figures = ppo_figures(&self.episodes, &u, &self.ppo.config.symmetry);
        figures.push(("time/update_s".into(), update_s));
        Ok(figures)
    }

    /// Writes the checkpoint (networks, Adam state, both configs) with `metadata` and the
    /// environment state `env_state`: the file `examples/train.rs` writes and resumes.
    #[pyo3(signature = (path, metadata, env_state=None))]
    fn save(
        &self,
        path: PathBuf,
        metadata: BTreeMap<String, String>,
        env_state: Option<String>,
    ) -> PyResult<()> {
        self.ppo
            .save_checkpoint(&path, metadata, env_state)
            .map_err(policy_err)
    }

    /// Restores networks and Adam state from a checkpoint; returns its metadata.
    fn restore(&mut self, path: PathBuf) -> PyResult<BTreeMap<String, String>> {
        self.ppo.restore_checkpoint(&path).map_err(policy_err)
    }
}

/// Writes `training.csv` (and `training.png`) in `dir` from the iterations' logs: dicts with
/// `iteration`, `total_steps`, `steps_per_s` and `figures` (a list of (name, value)).
#[pyfunction]
pub fn write_training_logs(dir: PathBuf, logs: &Bound<'_, PyList>) -> PyResult<()> {
    let mut out = Vec::with_capacity(logs.len());
    for item in logs.iter() {
        let d = item
            .cast::<PyDict>()
            .map_err(|_| PyValueError::new_err("each log must be a dict"))?;
        let get = |k: &str| -> PyResult<Bound<'_, PyAny>> {
            d.get_item(k)?
                .ok_or_else(|| PyValueError::new_err(format!("a log without `{k}`")))
        };
        out.push(IterationLog {
            iteration: get("iteration")?.extract()?,
            total_steps: get("total_steps")?.extract()?,
            steps_per_s: get("steps_per_s")?.extract()?,
            figures: get("figures")?.extract()?,
        });
    }
    std::fs::create_dir_all(&dir)
        .map_err(|e| PyOSError::new_err(format!("{}: {e}", dir.display())))?;
    write_csv(&dir.join("training.csv"), &out).map_err(policy_err)?;
    locotouch_policy::plot::training_curve(&dir.join("training.png"), &out).map_err(policy_err)
}

/// Reads a `training.csv` back: the logs as `write_training_logs` takes them.
#[pyfunction]
pub fn read_training_logs<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyList>> {
    let logs = read_csv(&path).map_err(policy_err)?;
    let out = PyList::empty(py);
    for l in logs {
        let d = PyDict::new(py);
        d.set_item("iteration", l.iteration)?;
        d.set_item("total_steps", l.total_steps)?;
        d.set_item("steps_per_s", l.steps_per_s)?;
        d.set_item("figures", l.figures)?;
        out.append(d)?;
    }
    Ok(out)
}
