//! Behaviour cloning followed by DAgger, for a recurrent student distilled from a teacher.
//!
//! Iteration 0 lets the teacher act until `bc_steps` steps of completed episodes are
//! recorded; every later iteration lets the student act until `steps_per_iteration` more are.
//! Every step is labelled with the teacher's action for the same state and appended to one
//! buffer that is never cleared. As in the authors' collection, only completed episodes
//! (ended by a termination or a time-out) enter the buffer, each from its first step, so the
//! student is trained on every episode with its memory started from zero exactly as it is
//! when acting; an episode is never cut in two. Unlike the authors' (who reset every world at
//! each iteration and lose the episodes in flight), the episodes still running when an
//! iteration's budget is met go on into the next iteration, acted on from then by the newer
//! student with its memory carried over ([`Dagger::collect_continuing`]): with 10 s episodes
//! a reset would throw away about `worlds x 250` steps per iteration.
//!
//! The observation stored is exactly the one the student acted on (or would have acted on):
//! any sensor delay the environment applies is in both, unlike the authors' collection code,
//! which acts on undelayed maps. A binary tactile map (every value 0 or 1, as the paper's
//! student sees it) is stored as bits, 1/32 of its `f32` size; any other map is stored as it
//! is. A stored step then costs `4 * proprio_dim + tactile_dim / 8 + 4 * actions` bytes:
//! 1,183 bytes at the paper's widths, 2.1 GB for the authors' 1.8 million steps.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::actor_critic::ActorCritic;
use crate::data_parallel::{SequenceBlocks, masked_squared_error, mean_squared_error};
use crate::error::{PolicyError, Result, check_len};
use crate::optim::{Adam, AdamConfig};
use crate::param::Module;
use crate::student::{Student, StudentRuntime};
use crate::tensor::Par;

/// Observations of a distillation environment, `[envs, ...]`.
#[derive(Debug, Clone, Default)]
pub struct DistillObs {
    /// Student proprioception `[envs, proprio_dim]`.
    pub proprio: Vec<f32>,
    /// Student tactile input `[envs, tactile_dim]` (already delayed as the robot sees it).
    pub tactile: Vec<f32>,
    /// Teacher input `[envs, teacher_obs_dim]`.
    pub teacher: Vec<f32>,
}

/// A batch of environments for distillation. After a step, finished environments are reset
/// and their observations are the new episodes' first ones.
pub trait DistillEnv {
    /// Number of environments.
    fn num_envs(&self) -> usize;
    /// Student proprioception width.
    fn proprio_dim(&self) -> usize;
    /// Student tactile width.
    fn tactile_dim(&self) -> usize;
    /// Teacher observation width.
    fn teacher_obs_dim(&self) -> usize;
    /// Action width.
    fn action_dim(&self) -> usize;
    /// Resets everything and writes the first observations.
    fn reset(&mut self, obs: &mut DistillObs) -> Result<()>;
    /// Applies `actions`, writes the next observations, which environments finished
    /// (`dones`) and which of those ended in a termination rather than a time limit
    /// (`terminated`, a subset of `dones`).
    fn step(
        &mut self,
        actions: &[f32],
        obs: &mut DistillObs,
        dones: &mut [bool],
        terminated: &mut [bool],
    ) -> Result<()>;
}

/// The expert that labels states.
pub trait Teacher {
    /// Actions for `batch` teacher observations.
    fn act(&mut self, teacher_obs: &[f32], batch: usize, actions: &mut [f32]) -> Result<()>;
}

impl Teacher for ActorCritic {
    fn act(&mut self, teacher_obs: &[f32], batch: usize, actions: &mut [f32]) -> Result<()> {
        self.act_inference(teacher_obs, batch, actions, Par::Seq)
    }
}

/// DAgger settings. Collection defaults are the paper's; training defaults are sized for a CPU.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaggerConfig {
    /// Steps of completed teacher-driven episodes collected in iteration 0 (behaviour
    /// cloning). Default 400,000.
    pub bc_steps: usize,
    /// DAgger iterations after it. Default 7.
    pub dagger_iterations: usize,
    /// Steps of completed student-driven episodes collected per DAgger iteration.
    /// Default 200,000.
    pub steps_per_iteration: usize,
    /// Passes over the whole buffer in iteration `i`: `epochs_base + epochs_per_iteration * i`.
    /// Default 20 + 5 i (the authors run 2000 + 500 i on a GPU).
    pub epochs_base: usize,
    /// Passes in iteration 0 (behaviour cloning), where it differs from `epochs_base`.
    /// Default none (`epochs_base`).
    pub bc_epochs: Option<usize>,
    /// See `epochs_base`. Default 5.
    pub epochs_per_iteration: usize,
    /// Padded steps per training batch (episodes x longest length). Default 4000 (the authors
    /// use about 20,000 on a GPU).
    pub batch_steps: usize,
    /// The longest episode collection accepts, steps: an environment whose episode runs longer
    /// is an error (its episodes must end, by a termination or a time limit). Default 1000
    /// (20 s at 50 Hz; the distillation episodes last 500).
    pub max_episode_steps: usize,
    /// AdamW learning rate (constant). Default 5e-4.
    pub learning_rate: f32,
    /// AdamW weight decay. Default 0.01 (PyTorch's default).
    pub weight_decay: f32,
    /// Seed of the batch shuffling. Default 0.
    pub seed: u64,
}

impl Default for DaggerConfig {
    fn default() -> Self {
        Self {
            bc_steps: 400_000,
            dagger_iterations: 7,
            steps_per_iteration: 200_000,
            epochs_base: 20,
            bc_epochs: None,
            epochs_per_iteration: 5,
            batch_steps: 4000,
            max_episode_steps: 1000,
            learning_rate: 5e-4,
            weight_decay: 0.01,
            seed: 0,
        }
    }
}

impl DaggerConfig {
    /// Steps of completed episodes iteration `iteration` collects: `bc_steps` in iteration 0,
    /// `steps_per_iteration` after.
    pub fn iteration_steps(&self, iteration: usize) -> usize {
        if iteration == 0 {
            self.bc_steps
        } else {
            self.steps_per_iteration
        }
    }
}

/// The tactile inputs of one episode, time-major.
#[derive(Debug, Clone, PartialEq)]
pub enum TactileFrames {
    /// Every value so far 0 or 1: `bytes_per_step` bytes a step, bit `k % 8` of byte `k / 8`
    /// is value `k`.
    Bits {
        /// Values per step.
        width: usize,
        /// The packed bits, `len * width.div_ceil(8)` bytes.
        bytes: Vec<u8>,
    },
    /// Any other values, `[len, width]`.
    Dense {
        /// Values per step.
        width: usize,
        /// The values.
        values: Vec<f32>,
    },
}

impl Default for TactileFrames {
    fn default() -> Self {
        TactileFrames::Bits {
            width: 0,
            bytes: Vec::new(),
        }
    }
}

impl TactileFrames {
    /// Empty frames of `width` values a step.
    pub fn new(width: usize) -> Self {
        TactileFrames::Bits {
            width,
            bytes: Vec::new(),
        }
    }

    /// Values per step.
    pub fn width(&self) -> usize {
        match self {
            TactileFrames::Bits { width, .. } | TactileFrames::Dense { width, .. } => *width,
        }
    }

    /// Steps stored.
    pub fn len(&self) -> usize {
        match self {
            TactileFrames::Bits { width, bytes } => {
                bytes.len().checked_div(width.div_ceil(8)).unwrap_or(0)
            }
            TactileFrames::Dense { width, values } => values.len().checked_div(*width).unwrap_or(0),
        }
    }

    /// No step stored.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes of storage.
    pub fn bytes(&self) -> usize {
        match self {
            TactileFrames::Bits { bytes, .. } => bytes.len(),
            TactileFrames::Dense { values, .. } => 4 * values.len(),
        }
    }

    /// Appends one step (`width` values); the first value other than 0 or 1 turns the
    /// episode's storage dense.
    pub fn push(&mut self, frame: &[f32]) -> Result<()> {
        check_len("tactile frame", self.width(), frame.len())?;
        if let TactileFrames::Bits { width, bytes } = self {
            if frame.iter().all(|&v| v == 0.0 || v == 1.0) {
                let start = bytes.len();
                bytes.resize(start + width.div_ceil(8), 0);
                for (k, &v) in frame.iter().enumerate() {
                    if v == 1.0 {
                        bytes[start + k / 8] |= 1 << (k % 8);
                    }
                }
                return Ok(());
            }
            let steps = bytes.len().checked_div(width.div_ceil(8)).unwrap_or(0);
            let mut values = vec![0.0f32; steps * *width];
            for s in 0..steps {
                Self::unpack(bytes, *width, s, &mut values[s * *width..(s + 1) * *width]);
            }
            *self = TactileFrames::Dense {
                width: *width,
                values,
            };
        }
        if let TactileFrames::Dense { values, .. } = self {
            values.extend_from_slice(frame);
        }
        Ok(())
    }

    fn unpack(bytes: &[u8], width: usize, step: usize, out: &mut [f32]) {
        let row = &bytes[step * width.div_ceil(8)..(step + 1) * width.div_ceil(8)];
        for (k, o) in out.iter_mut().enumerate() {
            *o = f32::from((row[k / 8] >> (k % 8)) & 1);
        }
    }

    /// Writes step `step` into `out` (`width` values).
    pub fn write(&self, step: usize, out: &mut [f32]) {
        match self {
            TactileFrames::Bits { width, bytes } => Self::unpack(bytes, *width, step, out),
            TactileFrames::Dense { width, values } => {
                out.copy_from_slice(&values[step * width..(step + 1) * width]);
            }
        }
    }
}

/// One recorded episode: student inputs and teacher labels, time-major.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Episode {
    /// Steps.
    pub len: usize,
    /// `[len, proprio_dim]`.
    pub proprio: Vec<f32>,
    /// `len` tactile frames.
    pub tactile: TactileFrames,
    /// `[len, actions]` teacher actions.
    pub labels: Vec<f32>,
}

impl Episode {
    /// An empty episode for tactile frames of `tactile_dim` values.
    pub fn new(tactile_dim: usize) -> Self {
        Self {
            tactile: TactileFrames::new(tactile_dim),
            ..Self::default()
        }
    }

    /// Bytes of storage.
    pub fn bytes(&self) -> usize {
        4 * (self.proprio.len() + self.labels.len()) + self.tactile.bytes()
    }
}

/// Figures of one DAgger iteration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct DaggerStats {
    /// Iteration (0 = behaviour cloning).
    pub iteration: usize,
    /// Steps of completed episodes collected in this iteration (what entered the buffer).
    pub collected_steps: usize,
    /// Environment steps taken in this iteration, the dropped unfinished episodes included.
    pub env_steps: usize,
    /// Steps in the buffer.
    pub buffer_steps: usize,
    /// Mean squared difference between acting and teacher actions during collection.
    pub collection_mse: f32,
    /// Training loss of the last epoch (masked MSE).
    pub train_loss: f32,
}

/// What one collection gathered.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Collection {
    /// Steps of the completed episodes added to the buffer.
    pub completed_steps: usize,
    /// Completed episodes added.
    pub episodes: usize,
    /// Of those, episodes that ended in a termination (not a time-out): the acting policy's
    /// failures.
    pub terminated: usize,
    /// Environment steps taken, the dropped unfinished episodes included.
    pub env_steps: usize,
    /// Mean squared difference between the acting and the teacher actions over every step.
    pub mse: f32,
}

impl Collection {
    /// The collections of several workers as one: counts summed, the action MSE averaged
    /// over every environment step.
    pub fn merge(parts: &[Collection]) -> Collection {
        let env_steps: usize = parts.iter().map(|c| c.env_steps).sum();
        let weighted: f64 = parts
            .iter()
            .map(|c| f64::from(c.mse) * c.env_steps as f64)
            .sum();
        Collection {
            completed_steps: parts.iter().map(|c| c.completed_steps).sum(),
            episodes: parts.iter().map(|c| c.episodes).sum(),
            terminated: parts.iter().map(|c| c.terminated).sum(),
            env_steps,
            mse: (weighted / env_steps.max(1) as f64) as f32,
        }
    }
}

/// Episodes in flight between collections: the environments' observations, each one's
/// episode so far and the acting student's memory.
struct InFlight {
    obs: DistillObs,
    current: Vec<Episode>,
    runtime: StudentRuntime,
}

/// The collecting half of [`Dagger`], usable apart from its buffer and optimiser (a
/// distributed run's workers): it steps a [`DistillEnv`] with the teacher or a student,
/// labels every step with the teacher's action and hands out the completed episodes. Between
/// calls the episodes still running stay in flight (see [`Dagger::collect_continuing`]).
pub struct DaggerCollector {
    in_flight: Option<InFlight>,
    max_episode_steps: usize,
    par: Par,
}

impl DaggerCollector {
    /// A collector that refuses episodes longer than `max_episode_steps` (see
    /// [`DaggerConfig::max_episode_steps`]), its student stepped with `par`.
    pub fn new(max_episode_steps: usize, par: Par) -> Self {
        Self {
            in_flight: None,
            max_episode_steps,
            par,
        }
    }

    /// Forgets the episodes in flight: the next collection resets every environment.
    pub fn restart(&mut self) {
        self.in_flight = None;
    }

    /// Steps of the episodes in flight (taken, not yet handed out).
    pub fn in_flight_steps(&self) -> usize {
        self.in_flight
            .as_ref()
            .map_or(0, |f| f.current.iter().map(|e| e.len).sum())
    }

    /// Collects until the episodes completed in this call hold at least `steps` steps and
    /// appends them to `out` in the order they ended; `student` acts when `student_acts`
    /// (its memory carried over for the episodes in flight), else the teacher. The first
    /// call, and the first after [`DaggerCollector::restart`] or with an `env` of another
    /// size, resets every environment.
    pub fn collect(
        &mut self,
        env: &mut dyn DistillEnv,
        teacher: &mut dyn Teacher,
        student: &Student,
        steps: usize,
        student_acts: bool,
        out: &mut Vec<Episode>,
    ) -> Result<Collection> {
        let mut state = match self.in_flight.take() {
            Some(mut s) if s.current.len() == env.num_envs() => {
                s.runtime.replace_student(student.clone())?;
                s
            }
            _ => fresh_collection(env, student, self.par)?,
        };
        let got = collect_into(
            env,
            teacher,
            steps,
            student_acts,
            self.max_episode_steps,
            &mut state,
            out,
        )?;
        self.in_flight = Some(state);
        Ok(got)
    }
}

fn fresh_collection(env: &mut dyn DistillEnv, student: &Student, par: Par) -> Result<InFlight> {
    let n = env.num_envs();
    let (p, t, to, a) = (
        env.proprio_dim(),
        env.tactile_dim(),
        env.teacher_obs_dim(),
        env.action_dim(),
    );
    let sc = &student.config;
    check_len("student proprio width vs env", sc.proprio_dim, p)?;
    check_len("student tactile width vs env", sc.tactile_dim(), t)?;
    check_len("student actions vs env", sc.actions, a)?;
    let mut obs = DistillObs {
        proprio: vec![0.0; n * p],
        tactile: vec![0.0; n * t],
        teacher: vec![0.0; n * to],
    };
    env.reset(&mut obs)?;
    Ok(InFlight {
        obs,
        current: vec![Episode::new(t); n],
        runtime: StudentRuntime::new(student.clone(), n, par)?,
    })
}

fn collect_into(
    env: &mut dyn DistillEnv,
    teacher: &mut dyn Teacher,
    steps: usize,
    student_acts: bool,
    max_episode_steps: usize,
    state: &mut InFlight,
    out: &mut Vec<Episode>,
) -> Result<Collection> {
    let n = env.num_envs();
    let (p, t, a) = (env.proprio_dim(), env.tactile_dim(), env.action_dim());
    let InFlight {
        obs,
        current,
        runtime,
    } = state;
    let mut labels = vec![0.0f32; n * a];
    let mut student_actions = vec![0.0f32; n * a];
    let mut dones = vec![false; n];
    let mut terminated = vec![false; n];
    let (mut sq, mut count) = (0.0f64, 0usize);
    let mut got = Collection::default();
    while got.completed_steps < steps {
        teacher.act(&obs.teacher, n, &mut labels)?;
        // The memory is advanced whoever acts, so that it is right when the student
        // takes over an episode in flight.
        runtime.step(&obs.proprio, &obs.tactile, &mut student_actions)?;
        for (e, ep) in current.iter_mut().enumerate() {
            ep.proprio
                .extend_from_slice(&obs.proprio[e * p..(e + 1) * p]);
            ep.tactile.push(&obs.tactile[e * t..(e + 1) * t])?;
            ep.labels.extend_from_slice(&labels[e * a..(e + 1) * a]);
            ep.len += 1;
        }
        let acting = if student_acts {
            &student_actions
        } else {
            &labels
        };
        for (x, y) in acting.iter().zip(&labels) {
            sq += f64::from((x - y) * (x - y));
        }
        count += labels.len();
        env.step(acting, obs, &mut dones, &mut terminated)?;
        got.env_steps += n;
        for e in 0..n {
            if dones[e] {
                got.completed_steps += current[e].len;
                got.episodes += 1;
                got.terminated += usize::from(terminated[e]);
                out.push(std::mem::replace(&mut current[e], Episode::new(t)));
                runtime.reset_one(e);
            } else if current[e].len >= max_episode_steps {
                return Err(PolicyError::InvalidConfig {
                    name: "max_episode_steps",
                    value: max_episode_steps as f64,
                    reason: "an environment's episode ran longer: its episodes must end",
                });
            }
        }
    }
    got.mse = (sq / count.max(1) as f64) as f32;
    Ok(got)
}

/// The tactile frames of an [`EpisodeBatch`], every episode's one after the other.
#[derive(Debug, Clone, PartialEq)]
pub enum PackedTactile {
    /// Every episode's frames were bits: `width.div_ceil(8)` bytes a step (as
    /// [`TactileFrames::Bits`]).
    Bits(Vec<u8>),
    /// Some episode's were not: `width` values a step.
    Dense(Vec<f32>),
}

impl Default for PackedTactile {
    fn default() -> Self {
        PackedTactile::Bits(Vec::new())
    }
}

/// Episodes packed into flat arrays, time-major within each episode and one episode after
/// the other: what a distributed run's workers send the learner (a few arrays instead of
/// thousands of small ones). [`EpisodeBatch::unpack`] gives back the very episodes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EpisodeBatch {
    /// Proprioception values a step.
    pub proprio_dim: usize,
    /// Tactile values a step.
    pub tactile_dim: usize,
    /// Action values a step.
    pub actions: usize,
    /// Each episode's steps.
    pub lengths: Vec<usize>,
    /// `[steps, proprio_dim]`.
    pub proprio: Vec<f32>,
    /// `[steps, actions]`, the teacher's actions.
    pub labels: Vec<f32>,
    /// The tactile frames.
    pub tactile: PackedTactile,
}

impl EpisodeBatch {
    /// Packs `episodes` (each `proprio_dim`, `tactile_dim` and `actions` wide); an episode of
    /// other widths is an error.
    pub fn pack(
        episodes: &[Episode],
        proprio_dim: usize,
        tactile_dim: usize,
        actions: usize,
    ) -> Result<Self> {
        let steps: usize = episodes.iter().map(|e| e.len).sum();
        let bits = episodes
            .iter()
            .all(|e| matches!(e.tactile, TactileFrames::Bits { .. }));
        let mut out = EpisodeBatch {
            proprio_dim,
            tactile_dim,
            actions,
            lengths: Vec::with_capacity(episodes.len()),
            proprio: Vec::with_capacity(steps * proprio_dim),
            labels: Vec::with_capacity(steps * actions),
            tactile: if bits {
                PackedTactile::Bits(Vec::with_capacity(steps * tactile_dim.div_ceil(8)))
            } else {
                PackedTactile::Dense(Vec::with_capacity(steps * tactile_dim))
            },
        };
        let mut frame = vec![0.0f32; tactile_dim];
        for ep in episodes {
            check_len(
                "episode proprioception",
                ep.len * proprio_dim,
                ep.proprio.len(),
            )?;
            check_len("episode labels", ep.len * actions, ep.labels.len())?;
            check_len("episode tactile width", tactile_dim, ep.tactile.width())?;
            check_len("episode tactile frames", ep.len, ep.tactile.len())?;
            out.lengths.push(ep.len);
            out.proprio.extend_from_slice(&ep.proprio);
            out.labels.extend_from_slice(&ep.labels);
            match &mut out.tactile {
                // (every episode's frames are bits here)
                PackedTactile::Bits(b) => {
                    if let TactileFrames::Bits { bytes, .. } = &ep.tactile {
                        b.extend_from_slice(bytes);
                    }
                }
                PackedTactile::Dense(v) => {
                    for s in 0..ep.len {
                        ep.tactile.write(s, &mut frame);
                        v.extend_from_slice(&frame);
                    }
                }
            }
        }
        Ok(out)
    }

    /// Steps of every episode.
    pub fn steps(&self) -> usize {
        self.lengths.iter().sum()
    }

    /// The episodes back, each stored as [`TactileFrames::push`] stores it (bits where every
    /// value is 0 or 1): the packed ones exactly. Arrays of lengths that do not match
    /// `lengths` and the widths are an error.
    pub fn unpack(&self) -> Result<Vec<Episode>> {
        let steps = self.steps();
        let (p, t, a) = (self.proprio_dim, self.tactile_dim, self.actions);
        check_len("packed proprioception", steps * p, self.proprio.len())?;
        check_len("packed labels", steps * a, self.labels.len())?;
        let row_bytes = t.div_ceil(8);
        match &self.tactile {
            PackedTactile::Bits(b) => check_len("packed tactile bits", steps * row_bytes, b.len())?,
            PackedTactile::Dense(v) => check_len("packed tactile values", steps * t, v.len())?,
        }
        let mut out = Vec::with_capacity(self.lengths.len());
        let mut at = 0;
        for &len in &self.lengths {
            let tactile = match &self.tactile {
                PackedTactile::Bits(b) => TactileFrames::Bits {
                    width: t,
                    bytes: b[at * row_bytes..(at + len) * row_bytes].to_vec(),
                },
                PackedTactile::Dense(v) => {
                    let mut frames = TactileFrames::new(t);
                    for frame in v[at * t..(at + len) * t].chunks_exact(t.max(1)) {
                        frames.push(frame)?;
                    }
                    frames
                }
            };
            out.push(Episode {
                len,
                proprio: self.proprio[at * p..(at + len) * p].to_vec(),
                tactile,
                labels: self.labels[at * a..(at + len) * a].to_vec(),
            });
            at += len;
        }
        Ok(out)
    }
}

/// The trainer: the student, its optimiser and the aggregated buffer.
pub struct Dagger {
    /// Settings.
    pub config: DaggerConfig,
    /// The student being trained.
    pub student: Student,
    /// AdamW state.
    pub optimizer: Adam,
    /// Every episode recorded so far.
    pub buffer: Vec<Episode>,
    /// The training step's blocks of sequences (one thread a block).
    blocks: SequenceBlocks,
    /// A training batch's proprioception, tactile maps, labels and mask (reused).
    batch: [Vec<f32>; 4],
    /// The episodes [`Dagger::collect_continuing`] left running.
    collector: DaggerCollector,
    par: Par,
}

impl Dagger {
    /// A trainer for `student`.
    pub fn new(config: DaggerConfig, student: Student, par: Par) -> Result<Self> {
        if config.batch_steps == 0 || config.max_episode_steps == 0 {
            return Err(PolicyError::InvalidConfig {
                name: "batch_steps/max_episode_steps",
                value: 0.0,
                reason: "must be >= 1",
            });
        }
        let optimizer = Adam::new(
            AdamConfig {
                learning_rate: config.learning_rate,
                weight_decay: config.weight_decay,
                decoupled: true,
                ..AdamConfig::default()
            },
            &student,
        );
        let collector = DaggerCollector::new(config.max_episode_steps, par);
        Ok(Self {
            config,
            student,
            optimizer,
            buffer: Vec::new(),
            blocks: SequenceBlocks::default(),
            batch: Default::default(),
            collector,
            par,
        })
    }

    /// Steps in the buffer.
    pub fn buffer_steps(&self) -> usize {
        self.buffer.iter().map(|e| e.len).sum()
    }

    /// Bytes the buffer holds.
    pub fn buffer_bytes(&self) -> usize {
        self.buffer.iter().map(Episode::bytes).sum()
    }

    /// Epochs of iteration `iteration`.
    pub fn epochs(&self, iteration: usize) -> usize {
        match (iteration, self.config.bc_epochs) {
            (0, Some(e)) => e,
            _ => self.config.epochs_base + self.config.epochs_per_iteration * iteration,
        }
    }

    /// Runs behaviour cloning and every DAgger iteration; returns each iteration's figures.
    pub fn run(
        &mut self,
        env: &mut dyn DistillEnv,
        teacher: &mut dyn Teacher,
        mut on_iteration: impl FnMut(&DaggerStats),
    ) -> Result<Vec<DaggerStats>> {
        let mut all = Vec::new();
        for it in 0..=self.config.dagger_iterations {
            let steps = if it == 0 {
                self.config.bc_steps
            } else {
                self.config.steps_per_iteration
            };
            let got = self.collect_continuing(env, teacher, steps, it > 0)?;
            let mut loss = f32::NAN;
            for e in 0..self.epochs(it) {
                loss = self.train_epoch((it * 1_000_003 + e) as u64)?;
            }
            let stats = DaggerStats {
                iteration: it,
                collected_steps: got.completed_steps,
                env_steps: got.env_steps,
                buffer_steps: self.buffer_steps(),
                collection_mse: got.mse,
                train_loss: loss,
            };
            on_iteration(&stats);
            all.push(stats);
        }
        Ok(all)
    }

    /// Resets every environment and collects until the completed episodes hold at least
    /// `steps` steps; the student acts when `student_acts`, else the teacher. The episodes
    /// still running at the end are dropped (an evaluation-style collection; see
    /// [`Dagger::collect_continuing`]).
    pub fn collect(
        &mut self,
        env: &mut dyn DistillEnv,
        teacher: &mut dyn Teacher,
        steps: usize,
        student_acts: bool,
    ) -> Result<Collection> {
        let mut once = DaggerCollector::new(self.config.max_episode_steps, self.par);
        once.collect(
            env,
            teacher,
            &self.student,
            steps,
            student_acts,
            &mut self.buffer,
        )
    }

    /// [`Dagger::collect`] that goes on where the last `collect_continuing` on the same `env`
    /// stopped: the episodes still running then continue (acted on by the current student or
    /// the teacher, the student's memory carried over) and enter the buffer whole when they
    /// end, so that no environment step is thrown away between iterations. The first call
    /// resets every environment. [`Dagger::run`] and the runner's DAgger use it.
    pub fn collect_continuing(
        &mut self,
        env: &mut dyn DistillEnv,
        teacher: &mut dyn Teacher,
        steps: usize,
        student_acts: bool,
    ) -> Result<Collection> {
        // (the limit as the configuration says now)
        self.collector.max_episode_steps = self.config.max_episode_steps;
        self.collector.collect(
            env,
            teacher,
            &self.student,
            steps,
            student_acts,
            &mut self.buffer,
        )
    }

    /// Forgets the episodes [`Dagger::collect_continuing`] left running (the next call resets
    /// every environment).
    pub fn drop_in_flight(&mut self) {
        self.collector.restart();
    }

    /// The training of iteration `iteration` on the whole buffer: [`Dagger::epochs`] passes,
    /// pass `e` shuffled by `seed ^ e`; returns the last pass's loss (NaN for no pass). The
    /// runner's DAgger calls it with the iteration's seed.
    pub fn train_iteration(&mut self, iteration: usize, seed: u64) -> Result<f32> {
        let mut loss = f32::NAN;
        for e in 0..self.epochs(iteration) {
            loss = self.train_epoch(seed ^ e as u64)?;
        }
        Ok(loss)
    }

    /// One pass over the buffer in batches of whole episodes; returns the mean loss. The
    /// episodes are shuffled, then bucketed by length (a stable sort, so equal lengths stay in
    /// shuffled order) and packed into batches of similar lengths, which are visited in a
    /// shuffled order: padding a 90-step episode to a 500-step one's length would otherwise
    /// cost up to half the training time once the student's early failures are in the buffer.
    pub fn train_epoch(&mut self, shuffle_seed: u64) -> Result<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.config.seed ^ shuffle_seed);
        let mut order: Vec<usize> = (0..self.buffer.len()).collect();
        order.shuffle(&mut rng);
        order.sort_by_key(|&i| self.buffer[i].len);
        let mut batches: Vec<(usize, usize, usize)> = Vec::new();
        let mut start = 0;
        while start < order.len() {
            // Greedy packing: episodes while episodes x longest <= batch_steps (at least one).
            let mut end = start + 1;
            let mut longest = self.buffer[order[start]].len;
            while end < order.len() {
                let l = longest.max(self.buffer[order[end]].len);
                if l * (end - start + 1) > self.config.batch_steps {
                    break;
                }
                longest = l;
                end += 1;
            }
            batches.push((start, end, longest));
            start = end;
        }
        batches.shuffle(&mut rng);
        let mut total = 0.0f64;
        for &(start, end, longest) in &batches {
            total += f64::from(self.train_batch(&order[start..end], longest)?);
        }
        Ok((total / batches.len().max(1) as f64) as f32)
    }

    fn train_batch(&mut self, episodes: &[usize], steps: usize) -> Result<f32> {
        let sc = self.student.config.clone();
        let (p, t, a) = (sc.proprio_dim, sc.tactile_dim(), sc.actions);
        let b = episodes.len();
        let rows = steps * b;
        // Reused between batches (a fresh allocation per batch costs page faults).
        let [mut proprio, mut tactile, mut labels, mut mask] = std::mem::take(&mut self.batch);
        for (v, len) in [
            (&mut proprio, rows * p),
            (&mut tactile, rows * t),
            (&mut labels, rows * a),
            (&mut mask, rows),
        ] {
            v.clear();
            v.resize(len, 0.0);
        }
        for (j, &ei) in episodes.iter().enumerate() {
            let ep = &self.buffer[ei];
            for s in 0..ep.len {
                let r = s * b + j;
                proprio[r * p..(r + 1) * p].copy_from_slice(&ep.proprio[s * p..(s + 1) * p]);
                ep.tactile.write(s, &mut tactile[r * t..(r + 1) * t]);
                labels[r * a..(r + 1) * a].copy_from_slice(&ep.labels[s * a..(s + 1) * a]);
                mask[r] = 1.0;
            }
        }
        self.student.zero_grad();
        let loss = self.blocks.accumulate_masked_mse(
            &mut self.student,
            &proprio,
            &tactile,
            &labels,
            &mask,
            steps,
            b,
            self.par,
        );
        self.batch = [proprio, tactile, labels, mask];
        let loss = loss?;
        if !loss.is_finite() {
            return Err(PolicyError::NonFinite {
                what: "distillation loss",
                iteration: self.optimizer.step as usize,
            });
        }
        self.optimizer.step(&mut self.student);
        Ok(loss)
    }
}

/// Masked mean squared error over `[rows, width]` predictions: the mean over the unmasked
/// elements, and its gradient.
pub fn masked_mse(pred: &[f32], target: &[f32], mask: &[f32], width: usize) -> (f32, Vec<f32>) {
    let valid: f32 = mask.iter().sum::<f32>() * width as f32;
    let mut grad = Vec::new();
    let sum = masked_squared_error(pred, target, mask, width, valid, &mut grad);
    (mean_squared_error(sum, valid), grad)
}

/// A task that needs memory: a cue (+1 or -1) appears in the tactile map at the first step of
/// each episode only (left or right half of the map active), and the teacher's action is the
/// cue at every step. Proprioception is the episode phase `t / len`. A student without memory
/// cannot beat predicting 0 after the first step (MSE (len - 1) / len); one with memory can
/// reach zero.
#[derive(Debug, Clone)]
pub struct CueMemoryTask {
    envs: usize,
    episode_len: usize,
    rows: usize,
    cols: usize,
    t: Vec<usize>,
    cue: Vec<f32>,
    rng: ChaCha8Rng,
}

impl CueMemoryTask {
    /// `envs` environments with episodes of `episode_len` steps over a `2 x rows x cols` map.
    pub fn new(envs: usize, episode_len: usize, rows: usize, cols: usize, seed: u64) -> Self {
        Self {
            envs,
            episode_len,
            rows,
            cols,
            t: vec![0; envs],
            cue: vec![0.0; envs],
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    fn new_cue(&mut self, e: usize) {
        self.cue[e] = if rand::Rng::random::<bool>(&mut self.rng) {
            1.0
        } else {
            -1.0
        };
        self.t[e] = 0;
    }

    fn write(&self, e: usize, obs: &mut DistillObs) {
        obs.proprio[e] = self.t[e] as f32 / self.episode_len as f32;
        obs.teacher[e] = self.cue[e];
        let td = 2 * self.rows * self.cols;
        let map = &mut obs.tactile[e * td..(e + 1) * td];
        map.fill(0.0);
        if self.t[e] == 0 {
            for ch in 0..2 {
                for r in 0..self.rows {
                    for c in 0..self.cols {
                        let left = c < self.cols / 2;
                        if (self.cue[e] > 0.0) == left {
                            map[(ch * self.rows + r) * self.cols + c] = 1.0;
                        }
                    }
                }
            }
        }
    }
}

impl DistillEnv for CueMemoryTask {
    fn num_envs(&self) -> usize {
        self.envs
    }
    fn proprio_dim(&self) -> usize {
        1
    }
    fn tactile_dim(&self) -> usize {
        2 * self.rows * self.cols
    }
    fn teacher_obs_dim(&self) -> usize {
        1
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn reset(&mut self, obs: &mut DistillObs) -> Result<()> {
        for e in 0..self.envs {
            self.new_cue(e);
            self.write(e, obs);
        }
        Ok(())
    }
    fn step(
        &mut self,
        _actions: &[f32],
        obs: &mut DistillObs,
        dones: &mut [bool],
        terminated: &mut [bool],
    ) -> Result<()> {
        terminated.fill(false);
        for (e, done) in dones.iter_mut().enumerate().take(self.envs) {
            self.t[e] += 1;
            *done = self.t[e] >= self.episode_len;
            if *done {
                self.new_cue(e);
            }
            self.write(e, obs);
        }
        Ok(())
    }
}

/// The oracle teacher of [`CueMemoryTask`]: its action is its observation (the cue).
#[derive(Debug, Clone, Copy, Default)]
pub struct CueOracle;

impl Teacher for CueOracle {
    fn act(&mut self, teacher_obs: &[f32], _batch: usize, actions: &mut [f32]) -> Result<()> {
        actions.copy_from_slice(teacher_obs);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::student::StudentConfig;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn tactile_frames_give_back_what_was_pushed(
            width in 1usize..40,
            frames in proptest::collection::vec(proptest::collection::vec(0u8..3, 40), 1..12),
            dense_at in proptest::option::of(0usize..12),
        ) {
            let mut store = TactileFrames::new(width);
            let mut pushed = Vec::new();
            for (s, f) in frames.iter().enumerate() {
                let mut frame: Vec<f32> = f[..width].iter().map(|&v| f32::from(v.min(1))).collect();
                if dense_at == Some(s) {
                    frame[0] = 0.25;
                }
                store.push(&frame).unwrap();
                pushed.push(frame);
            }
            prop_assert_eq!(store.len(), pushed.len());
            let dense = dense_at.is_some_and(|s| s < frames.len());
            prop_assert_eq!(matches!(store, TactileFrames::Dense { .. }), dense);
            let mut out = vec![0.0; width];
            for (s, frame) in pushed.iter().enumerate() {
                store.write(s, &mut out);
                prop_assert_eq!(&out, frame);
            }
        }
    }

    #[test]
    fn a_binary_map_is_stored_in_one_bit_per_value() {
        let mut store = TactileFrames::new(442);
        for s in 0..10 {
            let frame: Vec<f32> = (0..442).map(|k| f32::from((k + s) % 3 == 0)).collect();
            store.push(&frame).unwrap();
        }
        assert_eq!(store.bytes(), 10 * 56);
        assert!(store.push(&[0.0; 10]).is_err());
    }

    /// Episodes of different lengths (environment `e` runs `3 + e` steps, the last one
    /// terminated) that never end at the same time.
    struct Staggered {
        t: Vec<usize>,
    }

    impl DistillEnv for Staggered {
        fn num_envs(&self) -> usize {
            self.t.len()
        }
        fn proprio_dim(&self) -> usize {
            1
        }
        fn tactile_dim(&self) -> usize {
            2 * 11 * 11
        }
        fn teacher_obs_dim(&self) -> usize {
            1
        }
        fn action_dim(&self) -> usize {
            1
        }
        fn reset(&mut self, obs: &mut DistillObs) -> Result<()> {
            self.t.fill(0);
            obs.proprio.fill(0.0);
            Ok(())
        }
        fn step(
            &mut self,
            _actions: &[f32],
            obs: &mut DistillObs,
            dones: &mut [bool],
            terminated: &mut [bool],
        ) -> Result<()> {
            for e in 0..self.t.len() {
                self.t[e] += 1;
                dones[e] = self.t[e] >= 3 + e;
                terminated[e] = dones[e] && e == self.t.len() - 1;
                if dones[e] {
                    self.t[e] = 0;
                }
                obs.proprio[e] = self.t[e] as f32;
            }
            Ok(())
        }
    }

    #[test]
    fn only_whole_episodes_from_their_first_step_enter_the_buffer() {
        let student = Student::new(StudentConfig {
            proprio_dim: 1,
            tactile_rows: 11,
            tactile_cols: 11,
            conv_channels: 2,
            tactile_embedding: 4,
            memory_hidden: 4,
            encoder_hidden: vec![4],
            encoder_out: 4,
            backbone_hidden: vec![4],
            actions: 1,
            ..StudentConfig::default()
        })
        .unwrap();
        let config = DaggerConfig {
            max_episode_steps: 8,
            ..DaggerConfig::default()
        };
        let mut dagger = Dagger::new(config, student, Par::Seq).unwrap();
        let mut env = Staggered { t: vec![0; 3] };
        let got = dagger.collect(&mut env, &mut CueOracle, 20, false).unwrap();
        assert!(got.completed_steps >= 20);
        assert_eq!(got.completed_steps, dagger.buffer_steps());
        assert_eq!(got.episodes, dagger.buffer.len());
        assert!(got.env_steps > got.completed_steps, "{got:?}");
        for ep in &dagger.buffer {
            // Every stored episode is one of the environment's whole episodes: it starts at
            // the environment's step 0 and counts up to its length.
            assert!((3..=5).contains(&ep.len), "{}", ep.len);
            let steps: Vec<f32> = (0..ep.len).map(|s| s as f32).collect();
            assert_eq!(ep.proprio, steps);
        }
        assert_eq!(
            got.terminated,
            dagger.buffer.iter().filter(|e| e.len == 5).count()
        );
        // Continuing collections lose no step: what the environments did is in the buffer or
        // still in flight, and every stored episode is still whole.
        dagger.buffer.clear();
        let first = dagger
            .collect_continuing(&mut env, &mut CueOracle, 7, false)
            .unwrap();
        let second = dagger
            .collect_continuing(&mut env, &mut CueOracle, 7, true)
            .unwrap();
        let in_flight = dagger.collector.in_flight_steps();
        assert_eq!(
            first.env_steps + second.env_steps,
            dagger.buffer_steps() + in_flight
        );
        for ep in &dagger.buffer {
            let steps: Vec<f32> = (0..ep.len).map(|s| s as f32).collect();
            assert_eq!(ep.proprio, steps);
        }
        dagger.drop_in_flight();
        // An environment whose episodes outlast `max_episode_steps` is refused.
        dagger.config.max_episode_steps = 4;
        let err = dagger.collect(&mut env, &mut CueOracle, 20, false);
        assert!(err.is_err());
    }
}
