//! Trained policies (the shipped ones and a user's own model directories), run from Python.

use std::path::{Path, PathBuf};

use locotouch_env::distill::{DistillRecipe, StudentPolicy, load_student};
use locotouch_env::training::{
    EvalConfig, EvalPolicy, MeanAction, PolicyInput, TrainRecipe, evaluate, load_actor_critic,
};
use locotouch_env::{EnvConfig, NUM_JOINTS};
use locotouch_policy::{ActorCritic, Threads};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;

use crate::config;
use crate::errors::{env_err, json_err};

/// What a model directory holds.
enum Net {
    /// A PPO actor-critic (its mean action).
    Teacher {
        net: Box<ActorCritic>,
        recipe: Box<TrainRecipe>,
    },
    /// A BC + DAgger student (Conv-GRU memory carried between calls).
    Student {
        policy: Box<StudentPolicy>,
        recipe: Box<DistillRecipe>,
    },
}

/// A trained policy loaded from a model directory (`config.json` and a checkpoint).
#[pyclass(module = "locotouch._locotouch")]
pub struct NativePolicy {
    net: Net,
    dir: PathBuf,
    checkpoint: PathBuf,
    threads: Threads,
}

fn default_checkpoint(dir: &Path, student: bool) -> PyResult<PathBuf> {
    let name = if student {
        "student.safetensors"
    } else {
        "ppo_last.safetensors"
    };
    let path = dir.join(name);
    if path.is_file() {
        return Ok(path);
    }
    let found: Vec<String> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.flatten()
                .filter_map(|e| e.file_name().into_string().ok())
                .filter(|n| n.ends_with(".safetensors"))
                .collect()
        })
        .unwrap_or_default();
    Err(PyOSError::new_err(format!(
        "{}: no {name}; pass checkpoint= (the directory has {found:?})",
        dir.display()
    )))
}

/// The matrix products' threads for a thread count (1 or fewer: one thread).
pub fn threads_of(n: usize) -> Threads {
    if n <= 1 {
        Threads::Single
    } else {
        Threads::Count(n)
    }
}

impl NativePolicy {
    fn env(&self) -> &EnvConfig {
        match &self.net {
            Net::Teacher { recipe, .. } => &recipe.env,
            Net::Student { recipe, .. } => &recipe.env,
        }
    }

    fn eval_policy(&mut self) -> Box<dyn EvalPolicy + Send + '_> {
        let threads = self.threads;
        match &mut self.net {
            Net::Teacher { net, .. } => Box::new(MeanAction {
                net: net.as_mut(),
                threads,
            }),
            Net::Student { policy, .. } => Box::new(StudentRef(policy)),
        }
    }
}

/// The student through a borrow (the protocol takes `&mut dyn EvalPolicy`).
struct StudentRef<'a>(&'a mut StudentPolicy);

impl EvalPolicy for StudentRef<'_> {
    fn act(&mut self, input: &PolicyInput<'_>, actions: &mut [f32]) -> locotouch_env::Result<()> {
        self.0.act(input, actions)
    }
}

#[pymethods]
impl NativePolicy {
    /// Loads the model in `dir`: a teacher (`config.json` a training recipe, checkpoint
    /// `ppo_last.safetensors` by default) or a student (a distillation recipe,
    /// `student.safetensors`). `num_threads`: threads of its matrix products.
    #[new]
    #[pyo3(signature = (dir, checkpoint=None, num_threads=1))]
    fn new(dir: PathBuf, checkpoint: Option<PathBuf>, num_threads: usize) -> PyResult<Self> {
        let text = std::fs::read_to_string(dir.join("config.json")).map_err(|e| {
            PyOSError::new_err(format!("{}: {e}", dir.join("config.json").display()))
        })?;
        let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
            PyValueError::new_err(format!("{}: {e}", dir.join("config.json").display()))
        })?;
        let threads = threads_of(num_threads);
        let is_student = value.get("dagger").is_some();
        let ck = match checkpoint {
            Some(c) if c.is_relative() => dir.join(c),
            Some(c) => c,
            None => default_checkpoint(&dir, is_student)?,
        };
        let net = if is_student {
            let recipe: DistillRecipe = config::from_value("distillation recipe", value)?;
            let student = load_student(&recipe, &ck).map_err(env_err)?;
            let policy = StudentPolicy::new(student, recipe.distill_env.tactile, threads);
            Net::Student {
                policy: Box::new(policy),
                recipe: Box::new(recipe),
            }
        } else {
            let recipe: TrainRecipe = config::from_value("training recipe", value)?;
            let net = load_actor_critic(&recipe, &ck).map_err(env_err)?;
            Net::Teacher {
                net: Box::new(net),
                recipe: Box::new(recipe),
            }
        };
        Ok(Self {
            net,
            dir,
            checkpoint: ck,
            threads,
        })
    }

    /// `teacher` or `student`.
    #[getter]
    fn kind(&self) -> &'static str {
        match self.net {
            Net::Teacher { .. } => "teacher",
            Net::Student { .. } => "student",
        }
    }

    /// The model directory.
    #[getter]
    fn dir(&self) -> PathBuf {
        self.dir.clone()
    }

    /// The checkpoint file.
    #[getter]
    fn checkpoint(&self) -> PathBuf {
        self.checkpoint.clone()
    }

    /// The environment the policy was trained (or distilled) on, as JSON: build a
    /// `VectorEnv` from it to run the policy on its own task.
    #[getter]
    fn env_config_json(&self) -> PyResult<String> {
        serde_json::to_string(self.env()).map_err(json_err)
    }

    /// The whole recipe (`config.json`) as JSON.
    #[getter]
    fn recipe_json(&self) -> PyResult<String> {
        match &self.net {
            Net::Teacher { recipe, .. } => serde_json::to_string(recipe),
            Net::Student { recipe, .. } => serde_json::to_string(recipe),
        }
        .map_err(json_err)
    }

    /// Deterministic actions `(n, 12)` for an observation batch: `actor` `(n, actor_dim)`
    /// float32 (a student reads its first `proprio_dim` columns), `tactile` `(n, tactile_dim)`
    /// for a student, `episode_start` `(n,)` bool where a world's observation is the first of
    /// its episode (a student zeroes its memory there; pass the last step's
    /// `terminated | truncated`). Runs without the GIL.
    #[pyo3(signature = (actor, tactile=None, episode_start=None))]
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        actor: PyReadonlyArray2<'py, f32>,
        tactile: Option<PyReadonlyArray2<'py, f32>>,
        episode_start: Option<PyReadonlyArray1<'py, bool>>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = actor.shape()[0];
        let a = actor
            .as_slice()
            .map_err(|_| PyValueError::new_err("actor: not C-contiguous"))?;
        let t: &[f32] = match &tactile {
            Some(t) => {
                if t.shape()[0] != n {
                    return Err(PyValueError::new_err(format!(
                        "tactile: {} rows for {n} actor rows",
                        t.shape()[0]
                    )));
                }
                t.as_slice()
                    .map_err(|_| PyValueError::new_err("tactile: not C-contiguous"))?
            }
            None => &[],
        };
        let starts: Vec<bool> = match &episode_start {
            Some(s) => {
                let s = s
                    .as_slice()
                    .map_err(|_| PyValueError::new_err("episode_start: not C-contiguous"))?;
                if s.len() != n {
                    return Err(PyValueError::new_err(format!(
                        "episode_start: {} values for {n} rows",
                        s.len()
                    )));
                }
                s.to_vec()
            }
            None => vec![false; n],
        };
        let mut out = vec![0.0f32; n * NUM_JOINTS];
        let input = PolicyInput {
            n,
            actor: a,
            tactile: t,
            episode_start: &starts,
        };
        let mut policy = self.eval_policy();
        py.detach(|| policy.act(&input, &mut out))
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        drop(policy);
        PyArray1::from_vec(py, out).reshape([n, NUM_JOINTS])
    }

    /// Runs the paper's success protocol on the policy's own environment (B: zero commands,
    /// T: commands from the final ranges; a trajectory succeeds at a horizon when it has not
    /// failed by then) and returns the table as JSON (`eval_json`: an `EvalConfig`, its
    /// fields over the defaults: trajectories 8000, worlds 1000, seed 12345, horizons
    /// [5, 10] s). Runs without the GIL.
    #[pyo3(signature = (eval_json=None))]
    fn evaluate(&mut self, py: Python<'_>, eval_json: Option<&str>) -> PyResult<String> {
        let eval: EvalConfig = config::defaults_with("evaluation config", eval_json)?;
        let env = self.env().clone();
        let mut policy = self.eval_policy();
        let table = py
            .detach(|| evaluate(&env, policy.as_mut(), &eval))
            .map_err(env_err)?;
        serde_json::to_string(&table).map_err(json_err)
    }
}

/// Writes a shipped model (`teacher` or `student`, from the `locotouch-models` crate) into
/// `dir` and returns its directory.
#[pyfunction]
pub fn unpack_shipped(name: &str, dir: PathBuf) -> PyResult<PathBuf> {
    let model = match name {
        "teacher" => &locotouch_models::TEACHER,
        "student" => &locotouch_models::STUDENT,
        other => {
            return Err(PyValueError::new_err(format!(
                "unknown shipped model `{other}`: teacher or student"
            )));
        }
    };
    model
        .unpack(&dir.join(name))
        .map_err(|e| PyOSError::new_err(e.to_string()))
}
