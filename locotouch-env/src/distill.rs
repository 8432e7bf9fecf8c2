//! Distilling the tactile student on [`BatchEnv`] with locotouch-policy's BC + DAgger
//! (feature `policy`).
//!
//! [`DistillBatch`] is a [`BatchEnv`] as locotouch-policy's [`DistillEnv`]: the teacher reads
//! the actor input of the teacher's task (proprioception and the object state), the student
//! reads the same proprioception (its first [`crate::PROPRIO_FRAME`] x history values) and the
//! delayed binary tactile map. The environment is the authors' distillation environment
//! ([`student_env`]): the teacher's task with the tactile pipeline on, 10 s episodes, the
//! curriculum at its end (the final command ranges, 50 zero-command steps, 5 % standing
//! worlds) and the measured sensor latency. [`StudentPolicy`] runs a trained student in the
//! paper's success protocol ([`crate::training::evaluate`]); [`DistillRecipe`] is what a
//! distillation run was started with, as `config.json` beside its checkpoint.
//!
//! ```no_run
//! use locotouch_env::distill::{DistillBatch, DistillEnvConfig, student_env};
//! use locotouch_env::training::{TrainRecipe, load_actor_critic};
//! use locotouch_policy::{Dagger, DaggerConfig, Par, Student, StudentConfig};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let dir = std::path::Path::new("models/teacher_warm");
//! let teacher_recipe = TrainRecipe::load(dir)?;
//! let mut teacher = load_actor_critic(&teacher_recipe, &dir.join("ppo_last.safetensors"))?;
//! let env = student_env(&teacher_recipe.env);
//! let mut batch = DistillBatch::new(env, &DistillEnvConfig { envs: 64, ..Default::default() })?;
//! let student = Student::new(StudentConfig::default())?;
//! let config = DaggerConfig { bc_steps: 20_000, dagger_iterations: 1, ..Default::default() };
//! let mut dagger = Dagger::new(config, student, Par::Seq)?;
//! dagger.run(&mut batch, &mut teacher, |s| println!("{s:?}"))?;
//! # Ok(())
//! # }
//! ```

use locotouch_policy::{
    DaggerConfig, DistillEnv, DistillObs, PolicyError, Student, StudentConfig, StudentRuntime,
    Threads,
};
use serde::{Deserialize, Serialize};

use crate::batch::{BatchEnv, BatchStep};
use crate::env::EnvConfig;
use crate::error::{EnvError, Result};
use crate::training::{EvalPolicy, PolicyInput};

/// What the student's tactile input is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TactileInput {
    /// The skin's delayed binary map (the paper's student).
    #[default]
    Skin,
    /// Zeros: the paper's "student without tactile input" ablation, the same network and
    /// recipe with nothing to feel.
    Zeros,
}

/// How the distillation batch is built.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DistillEnvConfig {
    /// Worlds. Default 256 (the authors use 405 on a GPU).
    pub envs: usize,
    /// Seed of the worlds' random streams. Default 0.
    pub seed: u64,
    /// The student's tactile input. Default the skin.
    pub tactile: TactileInput,
}

impl Default for DistillEnvConfig {
    fn default() -> Self {
        Self {
            envs: 256,
            seed: 0,
            tactile: TactileInput::Skin,
        }
    }
}

/// The authors' distillation environment around the teacher's training environment
/// `teacher`: the same task, randomisation and observation noise, the tactile pipeline on,
/// 10 s episodes, and the sensor latency the paper measured on the real skin (20-40 ms on top
/// of the 40 Hz hold). The curriculum's end state is applied by [`DistillBatch::new`].
pub fn student_env(teacher: &EnvConfig) -> EnvConfig {
    EnvConfig::student_of(teacher)
}

fn model_err(e: impl std::fmt::Display) -> PolicyError {
    PolicyError::Env(e.to_string())
}

/// A [`BatchEnv`] as a [`DistillEnv`].
pub struct DistillBatch {
    batch: BatchEnv,
    step: BatchStep,
    proprio_dim: usize,
    tactile: TactileInput,
}

impl DistillBatch {
    /// `config.envs` worlds of `env`, whose curriculum is set to its end (the final command
    /// ranges, the zero-command steps and standing share of a finished curriculum). `env` must
    /// give the actor the object state (the teacher reads it) and run the tactile pipeline.
    pub fn new(env: EnvConfig, config: &DistillEnvConfig) -> Result<Self> {
        if !env.observations.object_state || !env.observations.tactile {
            return Err(EnvError::InvalidConfig {
                name: "observations",
                value: 0.0,
                reason: "distillation needs the object state (the teacher's input) and the \
                         tactile group (the student's): see distill::student_env",
            });
        }
        let proprio_dim = crate::PROPRIO_FRAME * env.observation.history;
        let mut batch = BatchEnv::new(env, config.envs, config.seed)?;
        let mut done = batch.curriculum().clone();
        done.lin_bins = done.config.bins;
        done.ang_bins = done.config.bins;
        batch.set_curriculum(done);
        let step = batch.new_step();
        Ok(Self {
            batch,
            step,
            proprio_dim,
            tactile: config.tactile,
        })
    }

    /// The batch.
    pub fn batch(&self) -> &BatchEnv {
        &self.batch
    }

    fn write(&self, obs: &mut DistillObs) {
        let (a, p) = (self.batch.actor_dim(), self.proprio_dim);
        for (row, out) in self
            .step
            .actor
            .chunks_exact(a)
            .zip(obs.proprio.chunks_exact_mut(p))
        {
            out.copy_from_slice(&row[..p]);
        }
        obs.teacher.copy_from_slice(&self.step.actor);
        match self.tactile {
            TactileInput::Skin => obs.tactile.copy_from_slice(&self.step.tactile),
            TactileInput::Zeros => obs.tactile.fill(0.0),
        }
    }
}

impl DistillEnv for DistillBatch {
    fn num_envs(&self) -> usize {
        self.batch.len()
    }
    fn proprio_dim(&self) -> usize {
        self.proprio_dim
    }
    fn tactile_dim(&self) -> usize {
        self.batch.tactile_dim()
    }
    fn teacher_obs_dim(&self) -> usize {
        self.batch.actor_dim()
    }
    fn action_dim(&self) -> usize {
        crate::action::NUM_JOINTS
    }
    fn reset(&mut self, obs: &mut DistillObs) -> locotouch_policy::Result<()> {
        self.batch.reset_all(false).map_err(model_err)?;
        self.batch.observe(&mut self.step).map_err(model_err)?;
        self.write(obs);
        Ok(())
    }
    fn step(
        &mut self,
        actions: &[f32],
        obs: &mut DistillObs,
        dones: &mut [bool],
        terminated: &mut [bool],
    ) -> locotouch_policy::Result<()> {
        self.batch
            .step(actions, &mut self.step)
            .map_err(model_err)?;
        for (i, (d, t)) in dones.iter_mut().zip(terminated.iter_mut()).enumerate() {
            *t = self.step.terminated[i];
            *d = *t || self.step.truncated[i];
        }
        self.write(obs);
        Ok(())
    }
}

/// Everything a distillation run was started with, as `config.json` beside its checkpoint:
/// a resumed run and an evaluation rebuild the same environment and student from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistillRecipe {
    /// The teacher's model directory (its `config.json` and checkpoint).
    pub teacher: String,
    /// The distillation environment ([`student_env`] of the teacher's).
    pub env: EnvConfig,
    /// The batch.
    pub distill_env: DistillEnvConfig,
    /// The student network.
    pub student: StudentConfig,
    /// BC + DAgger.
    pub dagger: DaggerConfig,
}

impl DistillRecipe {
    /// The recipe `examples/distill.rs` starts from for the teacher in `teacher_dir` (whose
    /// recipe is `teacher`), sized for a 2-core CPU: the authors' distillation environment
    /// ([`student_env`]), 256 worlds, the paper's student ([`StudentConfig::default`]), and
    /// behaviour cloning on 200,000 teacher steps, then 6 DAgger iterations of 100,000 student
    /// steps; 8 passes
    /// over the buffer after behaviour cloning, 3 after each DAgger iteration; batches of
    /// 4,000 padded steps; AdamW at 1e-3 (the authors' 5e-4 with some 100 times more
    /// updates). Everything seeded `seed` (worlds, student initialisation, batch order).
    pub fn for_teacher(
        teacher_dir: &str,
        teacher: &crate::training::TrainRecipe,
        seed: u64,
    ) -> Self {
        DistillRecipe {
            teacher: teacher_dir.to_string(),
            env: student_env(&teacher.env),
            distill_env: DistillEnvConfig {
                envs: 256,
                seed,
                tactile: TactileInput::Skin,
            },
            student: StudentConfig {
                seed,
                ..StudentConfig::default()
            },
            dagger: DaggerConfig {
                bc_steps: 200_000,
                dagger_iterations: 6,
                steps_per_iteration: 100_000,
                epochs_base: 3,
                bc_epochs: Some(8),
                epochs_per_iteration: 0,
                batch_steps: 4000,
                learning_rate: 1e-3,
                seed,
                ..DaggerConfig::default()
            },
        }
    }

    /// The file name in a model directory (the same as a [`crate::training::TrainRecipe`]'s:
    /// the two are told apart by their fields).
    pub const FILE: &'static str = "config.json";

    /// Reads `dir/config.json`.
    pub fn load(dir: &std::path::Path) -> Result<Self> {
        crate::training::load_json(&dir.join(Self::FILE))
    }

    /// Writes `dir/config.json`.
    pub fn save(&self, dir: &std::path::Path) -> Result<()> {
        crate::training::save_json(self, dir, Self::FILE)
    }
}

/// Loads a trained student from `checkpoint`, checking that it is a student of the recipe's
/// shape (a mismatched file is refused with what differs).
pub fn load_student(recipe: &DistillRecipe, checkpoint: &std::path::Path) -> Result<Student> {
    let bad = |reason: String| EnvError::Model(format!("{}: {reason}", checkpoint.display()));
    let ck = locotouch_policy::checkpoint::read(checkpoint).map_err(|e| bad(e.to_string()))?;
    match ck.metadata.get("kind").map(String::as_str) {
        Some("student") => {}
        other => {
            return Err(bad(format!(
                "not a student checkpoint (kind {other:?}; a teacher is evaluated with its \
                 own recipe)"
            )));
        }
    }
    let config: StudentConfig = ck
        .metadata
        .get("config")
        .ok_or_else(|| bad("no `config` in the metadata".into()))
        .and_then(|c| serde_json::from_str(c).map_err(|e| bad(format!("config: {e}"))))?;
    if config != recipe.student {
        return Err(bad(format!(
            "the checkpoint's student ({} proprio, {} tactile, memory {:?} x {}) is not the \
             recipe's ({} proprio, {} tactile, memory {:?} x {})",
            config.proprio_dim,
            config.tactile_dim(),
            config.memory,
            config.memory_hidden,
            recipe.student.proprio_dim,
            recipe.student.tactile_dim(),
            recipe.student.memory,
            recipe.student.memory_hidden
        )));
    }
    let mut student = Student::new(config).map_err(|e| bad(e.to_string()))?;
    ck.load_into(&mut student).map_err(|e| bad(e.to_string()))?;
    Ok(student)
}

/// A student as the success protocol runs it: its memory carried between steps and zeroed at
/// each world's episode start, its proprioception the first `proprio_dim` values of each
/// actor row, its tactile input as in training.
pub struct StudentPolicy {
    runtime: Option<(usize, StudentRuntime)>,
    student: Student,
    threads: Threads,
    tactile: TactileInput,
    proprio: Vec<f32>,
    zeros: Vec<f32>,
}

impl StudentPolicy {
    /// The policy of `student`, reading `tactile` as it was trained to.
    pub fn new(student: Student, tactile: TactileInput, threads: Threads) -> Self {
        Self {
            runtime: None,
            student,
            threads,
            tactile,
            proprio: Vec::new(),
            zeros: Vec::new(),
        }
    }
}

impl EvalPolicy for StudentPolicy {
    fn act(&mut self, input: &PolicyInput<'_>, actions: &mut [f32]) -> Result<()> {
        let n = input.n;
        let c = &self.student.config;
        let (p, t) = (c.proprio_dim, c.tactile_dim());
        let a = input.actor.len().checked_div(n).unwrap_or(0);
        if a < p || input.tactile.len() != n * t {
            return Err(EnvError::Model(format!(
                "the student reads {p} proprioception and {t} tactile values a world; the \
                 environment gives {a} actor and {} tactile values (is its tactile group on?)",
                input.tactile.len().checked_div(n).unwrap_or(0)
            )));
        }
        if self.runtime.as_ref().is_none_or(|(m, _)| *m != n) {
            let rt = StudentRuntime::new(self.student.clone(), n, self.threads.par())
                .map_err(model_err_env)?;
            self.runtime = Some((n, rt));
        }
        let Some((_, rt)) = self.runtime.as_mut() else {
            return Err(EnvError::Model("student runtime".into()));
        };
        for (w, &start) in input.episode_start.iter().enumerate() {
            if start {
                rt.reset_one(w);
            }
        }
        self.proprio.resize(n * p, 0.0);
        for (row, out) in input
            .actor
            .chunks_exact(a)
            .zip(self.proprio.chunks_exact_mut(p))
        {
            out.copy_from_slice(&row[..p]);
        }
        let tactile = match self.tactile {
            TactileInput::Skin => input.tactile,
            TactileInput::Zeros => {
                self.zeros.resize(n * t, 0.0);
                &self.zeros
            }
        };
        rt.step(&self.proprio, tactile, actions)
            .map_err(model_err_env)
    }
}

fn model_err_env(e: PolicyError) -> EnvError {
    EnvError::Model(format!("student: {e}"))
}
