//! The student's BC + DAgger split in two for a distributed run: workers that step the
//! distillation environment with the teacher or the student they are sent and hand back the
//! completed, teacher-labelled episodes (`NativeDaggerWorker`), and the learner that keeps
//! the aggregated buffer and trains the student on it (`NativeDaggerLearner`). Both are the
//! Rust trainer's own parts (`DaggerCollector`, `EpisodeBatch`, `Dagger::train_iteration`,
//! `dagger_figures`), so one worker is `examples/distill.rs`, bit for bit;
//! `locotouch.distributed.DistributedDagger` runs them on Ray.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use locotouch_env::EnvConfig;
use locotouch_env::distill::{DistillBatch, DistillEnvConfig, DistillRecipe};
use locotouch_env::training::{TrainRecipe, load_actor_critic};
use locotouch_policy::{
    ActorCritic, ActorCriticConfig, Collection, Dagger, DaggerCollector, DistillEnv, EpisodeBatch,
    Module, PackedTactile, Student, dagger_figures,
};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::config;
use crate::errors::{ConfigError, env_err, json_err, policy_err};
use crate::pool::install;
use crate::train::{array2, flat_vec, item, pool_of};

/// The distillation recipe `examples/distill.rs` starts from for the teacher in
/// `teacher_dir` (`DistillRecipe::for_teacher`, everything seeded `seed`), with the JSON
/// object `overrides` merged over it: a full `DistillRecipe` as JSON.
#[pyfunction]
#[pyo3(signature = (teacher_dir, seed=0, overrides=None))]
pub fn distill_recipe_json(
    teacher_dir: &str,
    seed: u64,
    overrides: Option<&str>,
) -> PyResult<String> {
    let teacher = TrainRecipe::load(Path::new(teacher_dir)).map_err(env_err)?;
    let base = DistillRecipe::for_teacher(teacher_dir, &teacher, seed);
    let mut value = serde_json::to_value(&base).map_err(json_err)?;
    config::merge(&mut value, config::parse("distillation recipe", overrides)?);
    let recipe: DistillRecipe = config::from_value("distillation recipe", value)?;
    serde_json::to_string(&recipe).map_err(json_err)
}

fn read_recipe(recipe_json: &str) -> PyResult<DistillRecipe> {
    config::from_value(
        "distillation recipe",
        config::parse("distillation recipe", Some(recipe_json))?,
    )
}

/// The teacher of a model directory (its `config.json` and `ppo_last.safetensors`): its
/// networks' configuration as JSON and its parameters, flat (what the workers are sent).
#[pyfunction]
pub fn load_teacher<'py>(
    py: Python<'py>,
    teacher_dir: PathBuf,
) -> PyResult<(String, Bound<'py, PyArray1<f32>>)> {
    let recipe = TrainRecipe::load(&teacher_dir).map_err(env_err)?;
    let net =
        load_actor_critic(&recipe, &teacher_dir.join("ppo_last.safetensors")).map_err(env_err)?;
    let config = serde_json::to_string(&net.config).map_err(json_err)?;
    Ok((config, PyArray1::from_vec(py, net.flat_values())))
}

fn float_slice<'a>(a: &'a PyReadonlyArray1<'_, f32>, what: &str) -> PyResult<&'a [f32]> {
    a.as_slice()
        .map_err(|e| PyValueError::new_err(format!("{what}: {e}")))
}

/// One environment worker of a distributed DAgger run: a batch of the recipe's distillation
/// worlds, the teacher that labels every step, and the student it is sent.
#[pyclass(module = "locotouch._locotouch")]
pub struct NativeDaggerWorker {
    recipe: DistillRecipe,
    batch_config: DistillEnvConfig,
    env: DistillBatch,
    teacher: ActorCritic,
    student: Student,
    collector: DaggerCollector,
    pool: Option<rayon::ThreadPool>,
}

/// The distillation worlds of `env` as `config` says, built on `pool` without the GIL.
fn build_env(
    py: Python<'_>,
    pool: &Option<rayon::ThreadPool>,
    env: &EnvConfig,
    config: &DistillEnvConfig,
) -> PyResult<DistillBatch> {
    let env = env.clone();
    py.detach(|| install(pool, || DistillBatch::new(env, config)))
        .map_err(env_err)
}

#[pymethods]
impl NativeDaggerWorker {
    /// Worker `worker` of a run of `recipe_json` (a `DistillRecipe`): `envs` worlds seeded
    /// `worker_seed(recipe.distill_env.seed, worker)`, labelled by the teacher of
    /// `teacher_config_json` (an `ActorCriticConfig`) and `teacher_weights` (its flat
    /// parameters, `load_teacher`), stepped on `num_threads` threads of its own (None:
    /// rayon's global pool).
    #[new]
    #[pyo3(signature = (recipe_json, teacher_config_json, teacher_weights, worker=0, envs=None, num_threads=None))]
    fn new(
        py: Python<'_>,
        recipe_json: &str,
        teacher_config_json: &str,
        teacher_weights: PyReadonlyArray1<'_, f32>,
        worker: usize,
        envs: Option<usize>,
        num_threads: Option<usize>,
    ) -> PyResult<Self> {
        let recipe = read_recipe(recipe_json)?;
        let teacher_config: ActorCriticConfig = config::from_value(
            "teacher configuration",
            config::parse("teacher configuration", Some(teacher_config_json))?,
        )?;
        let mut teacher = ActorCritic::new(teacher_config).map_err(policy_err)?;
        teacher
            .set_flat_values(float_slice(&teacher_weights, "teacher_weights")?)
            .map_err(policy_err)?;
        let (pool, threads) = pool_of(num_threads)?;
        let batch_config = DistillEnvConfig {
            envs: envs.unwrap_or(recipe.distill_env.envs),
            seed: locotouch_policy::worker_seed(recipe.distill_env.seed, worker),
            ..recipe.distill_env.clone()
        };
        let env = build_env(py, &pool, &recipe.env, &batch_config)?;
        if env.teacher_obs_dim() != teacher.config.obs_dim {
            return Err(ConfigError::new_err(format!(
                "the teacher reads {} values; the distillation environment gives {}",
                teacher.config.obs_dim,
                env.teacher_obs_dim()
            )));
        }
        let student = Student::new(recipe.student.clone()).map_err(policy_err)?;
        let collector = DaggerCollector::new(recipe.dagger.max_episode_steps, threads.par());
        Ok(Self {
            recipe,
            batch_config,
            env,
            teacher,
            student,
            collector,
            pool,
        })
    }

    /// Worlds of this worker.
    #[getter]
    fn num_envs(&self) -> usize {
        self.env.num_envs()
    }

    /// Collects until the episodes completed in this call hold at least `steps` steps, the
    /// student of `weights` (the learner's flat parameters) acting when `student_acts`, else
    /// the teacher; the episodes still running stay in flight for the next call. Returns the
    /// episodes packed (`lengths` `[k]`, `proprio` `[steps, proprio_dim]`, `labels`
    /// `[steps, 12]`, `tactile`: `uint8` `[steps, ceil(tactile_dim / 8)]` bits when
    /// `tactile_bits`, else `float32` `[steps, tactile_dim]`, `tactile_dim`), the
    /// collection's figures (`completed_steps`, `episodes`, `terminated`, `env_steps`, `mse`)
    /// and its seconds (`collect_s`). Runs without the GIL.
    fn collect<'py>(
        &mut self,
        py: Python<'py>,
        weights: PyReadonlyArray1<'py, f32>,
        steps: usize,
        student_acts: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        self.student
            .set_flat_values(float_slice(&weights, "weights")?)
            .map_err(policy_err)?;
        let Self {
            env,
            teacher,
            student,
            collector,
            pool,
            ..
        } = self;
        let (p, t, a) = (env.proprio_dim(), env.tactile_dim(), env.action_dim());
        let t0 = std::time::Instant::now();
        let (got, packed) = py
            .detach(|| {
                install(pool, || {
                    let mut episodes = Vec::new();
                    let got = collector.collect(
                        env,
                        teacher,
                        student,
                        steps,
                        student_acts,
                        &mut episodes,
                    )?;
                    Ok::<_, locotouch_policy::PolicyError>((
                        got,
                        EpisodeBatch::pack(&episodes, p, t, a)?,
                    ))
                })
            })
            .map_err(policy_err)?;
        let collect_s = t0.elapsed().as_secs_f64();
        let rows = packed.steps();
        let out = PyDict::new(py);
        let lengths: Vec<i64> = packed.lengths.iter().map(|&l| l as i64).collect();
        out.set_item("lengths", PyArray1::from_vec(py, lengths))?;
        out.set_item("proprio", array2(py, &packed.proprio, rows)?)?;
        out.set_item("labels", array2(py, &packed.labels, rows)?)?;
        out.set_item("tactile_dim", t)?;
        match &packed.tactile {
            PackedTactile::Bits(bytes) => {
                out.set_item("tactile_bits", true)?;
                let tactile = PyArray1::from_slice(py, bytes)
                    .reshape([rows, t.div_ceil(8)])
                    .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
                out.set_item("tactile", tactile)?;
            }
            PackedTactile::Dense(values) => {
                out.set_item("tactile_bits", false)?;
                out.set_item("tactile", array2(py, values, rows)?)?;
            }
        }
        out.set_item("completed_steps", got.completed_steps)?;
        out.set_item("episodes", got.episodes)?;
        out.set_item("terminated", got.terminated)?;
        out.set_item("env_steps", got.env_steps)?;
        out.set_item("mse", got.mse)?;
        out.set_item("collect_s", collect_s)?;
        Ok(out)
    }

    /// Rebuilds the worlds with `seed` (a replaced or resumed worker's, so that it does not
    /// replay the episodes its first run drew); the next collection starts from fresh
    /// episodes.
    fn reseed(&mut self, py: Python<'_>, seed: u64) -> PyResult<()> {
        self.batch_config.seed = seed;
        self.env = build_env(py, &self.pool, &self.recipe.env, &self.batch_config)?;
        self.collector.restart();
        Ok(())
    }
}

/// Worker part `k` as the episodes it packed and its collection figures.
fn part_of(
    d: &Bound<'_, PyDict>,
    k: usize,
    recipe: &DistillRecipe,
) -> PyResult<(EpisodeBatch, Collection)> {
    let sc = &recipe.student;
    let lengths: Vec<i64> = flat_vec(d, k, "lengths", "int64")?;
    let lengths = lengths
        .into_iter()
        .map(|l| {
            usize::try_from(l)
                .map_err(|_| PyValueError::new_err(format!("part {k}: a negative episode length")))
        })
        .collect::<PyResult<Vec<usize>>>()?;
    let bits: bool = item(d, k, "tactile_bits")?.extract()?;
    let tactile = if bits {
        PackedTactile::Bits(flat_vec(d, k, "tactile", "uint8")?)
    } else {
        PackedTactile::Dense(flat_vec(d, k, "tactile", "float32")?)
    };
    let batch = EpisodeBatch {
        proprio_dim: sc.proprio_dim,
        tactile_dim: sc.tactile_dim(),
        actions: sc.actions,
        lengths,
        proprio: flat_vec(d, k, "proprio", "float32")?,
        labels: flat_vec(d, k, "labels", "float32")?,
        tactile,
    };
    let got = Collection {
        completed_steps: item(d, k, "completed_steps")?.extract()?,
        episodes: item(d, k, "episodes")?.extract()?,
        terminated: item(d, k, "terminated")?.extract()?,
        env_steps: item(d, k, "env_steps")?.extract()?,
        mse: item(d, k, "mse")?.extract()?,
    };
    Ok((batch, got))
}

/// The learner of a distributed DAgger run: the recipe's student, AdamW and the aggregated
/// buffer of every episode the workers sent.
#[pyclass(module = "locotouch._locotouch")]
pub struct NativeDaggerLearner {
    recipe: DistillRecipe,
    dagger: Dagger,
    pool: Option<rayon::ThreadPool>,
}

#[pymethods]
impl NativeDaggerLearner {
    /// The learner of `recipe_json` (a `DistillRecipe`): a fresh student of
    /// `recipe.student`, BC + DAgger of `recipe.dagger`, trained on `num_threads` threads of
    /// its own.
    #[new]
    #[pyo3(signature = (recipe_json, num_threads=None))]
    fn new(recipe_json: &str, num_threads: Option<usize>) -> PyResult<Self> {
        let recipe = read_recipe(recipe_json)?;
        let (pool, threads) = pool_of(num_threads)?;
        let student = Student::new(recipe.student.clone()).map_err(policy_err)?;
        let dagger =
            Dagger::new(recipe.dagger.clone(), student, threads.par()).map_err(policy_err)?;
        Ok(Self {
            recipe,
            dagger,
            pool,
        })
    }

    /// The student's parameters, flat (what the workers act with).
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_vec(py, self.dagger.student.flat_values())
    }

    /// Number of parameters.
    #[getter]
    fn num_params(&self) -> usize {
        self.dagger.student.num_params()
    }

    /// Steps in the buffer.
    #[getter]
    fn buffer_steps(&self) -> usize {
        self.dagger.buffer_steps()
    }

    /// Steps of completed episodes iteration `iteration` collects (all workers together).
    fn iteration_steps(&self, iteration: usize) -> usize {
        self.dagger.config.iteration_steps(iteration)
    }

    /// Iteration `iteration` on the workers' collections `parts` (their `collect` dicts, in
    /// worker order): their episodes join the buffer, then the iteration's passes over it,
    /// shuffled from iteration `seed`; `collect_s` is the collection's wall time. Returns
    /// the runner's figures for the iteration (`train_loss`, `collection_mse`, ...,
    /// `train_s`). Runs without the GIL.
    fn learn(
        &mut self,
        py: Python<'_>,
        parts: &Bound<'_, PyList>,
        iteration: usize,
        seed: u64,
        collect_s: f64,
    ) -> PyResult<Vec<(String, f64)>> {
        let mut batches = Vec::with_capacity(parts.len());
        let mut collections = Vec::with_capacity(parts.len());
        for (k, part) in parts.iter().enumerate() {
            let d = part
                .cast::<PyDict>()
                .map_err(|_| PyValueError::new_err(format!("part {k}: expected a dict")))?;
            let (b, c) = part_of(d, k, &self.recipe)?;
            batches.push(b);
            collections.push(c);
        }
        let Self { dagger, pool, .. } = self;
        py.detach(|| {
            install(pool, || {
                // Every part is checked before any joins the buffer.
                let mut episodes = Vec::new();
                for b in &batches {
                    episodes.extend(b.unpack()?);
                }
                dagger.buffer.extend(episodes);
                let got = Collection::merge(&collections);
                let t0 = std::time::Instant::now();
                let loss = dagger.train_iteration(iteration, seed)?;
                let train_s = t0.elapsed().as_secs_f64();
                Ok(dagger_figures(
                    dagger, iteration, &got, loss, collect_s, train_s,
                ))
            })
        })
        .map_err(policy_err)
    }

    /// Writes the checkpoint (student, AdamW state, both configs) with `metadata`: the file
    /// `examples/distill.rs` writes and resumes (`dagger_last.safetensors`).
    fn save(&self, path: PathBuf, metadata: BTreeMap<String, String>) -> PyResult<()> {
        self.dagger
            .save_checkpoint(&path, metadata)
            .map_err(policy_err)
    }

    /// Writes the student's weights alone with `metadata` (plus its kind and configuration):
    /// what a model directory ships (`student.safetensors`) and the evaluation loads.
    fn export(&self, path: PathBuf, mut metadata: BTreeMap<String, String>) -> PyResult<()> {
        let student = &self.dagger.student;
        metadata.insert("kind".into(), "student".into());
        metadata.insert(
            "config".into(),
            serde_json::to_string(&student.config).map_err(json_err)?,
        );
        locotouch_policy::checkpoint::save(&path, student, &[], &metadata).map_err(policy_err)
    }

    /// Restores the student and the AdamW state from a checkpoint; returns its metadata (the
    /// buffer is not stored: it refills from the resumed student's rollouts).
    fn restore(&mut self, path: PathBuf) -> PyResult<BTreeMap<String, String>> {
        self.dagger.restore_checkpoint(&path).map_err(policy_err)
    }
}
