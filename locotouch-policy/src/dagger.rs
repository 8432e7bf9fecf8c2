//! Behaviour cloning followed by DAgger, for a recurrent student distilled from a teacher.
//!
//! Iteration 0 lets the teacher act and records `bc_steps` steps; every later iteration lets
//! the student act for `steps_per_iteration` steps. Every step is labelled with the teacher's
//! action for the same state and appended to one buffer that is never cleared. The student is
//! trained on whole episodes (padded, masked MSE) so that its GRU sees each episode from the
//! start, exactly as it does when acting. The observation stored is exactly the one the
//! student acted on (or would have acted on): any sensor delay the environment applies is in
//! both, unlike the authors' collection code, which acts on undelayed maps.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::actor_critic::ActorCritic;
use crate::error::{PolicyError, Result, check_len};
use crate::optim::{Adam, AdamConfig};
use crate::param::Module;
use crate::student::{Student, StudentCache, StudentRuntime};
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
    /// Applies `actions`, writes the next observations and which environments finished.
    fn step(&mut self, actions: &[f32], obs: &mut DistillObs, dones: &mut [bool]) -> Result<()>;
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
    /// Teacher-driven steps of iteration 0 (behaviour cloning). Default 400,000.
    pub bc_steps: usize,
    /// DAgger iterations after it. Default 7.
    pub dagger_iterations: usize,
    /// Student-driven steps per DAgger iteration. Default 200,000.
    pub steps_per_iteration: usize,
    /// Passes over the whole buffer in iteration `i`: `epochs_base + epochs_per_iteration * i`.
    /// Default 20 + 5 i (the authors run 2000 + 500 i on a GPU).
    pub epochs_base: usize,
    /// See `epochs_base`. Default 5.
    pub epochs_per_iteration: usize,
    /// Padded steps per training batch (episodes x longest length). Default 4000 (the authors
    /// use about 20,000 on a GPU).
    pub batch_steps: usize,
    /// Episodes longer than this are cut into pieces of this length. Default 500.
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
            epochs_per_iteration: 5,
            batch_steps: 4000,
            max_episode_steps: 500,
            learning_rate: 5e-4,
            weight_decay: 0.01,
            seed: 0,
        }
    }
}

/// One recorded episode: student inputs and teacher labels, time-major.
#[derive(Debug, Clone, Default)]
pub struct Episode {
    /// Steps.
    pub len: usize,
    /// `[len, proprio_dim]`.
    pub proprio: Vec<f32>,
    /// `[len, tactile_dim]`.
    pub tactile: Vec<f32>,
    /// `[len, actions]` teacher actions.
    pub labels: Vec<f32>,
}

/// Figures of one DAgger iteration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct DaggerStats {
    /// Iteration (0 = behaviour cloning).
    pub iteration: usize,
    /// Steps collected in this iteration.
    pub collected_steps: usize,
    /// Steps in the buffer.
    pub buffer_steps: usize,
    /// Mean squared difference between acting and teacher actions during collection.
    pub collection_mse: f32,
    /// Training loss of the last epoch (masked MSE).
    pub train_loss: f32,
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
    cache: StudentCache,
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
        Ok(Self {
            config,
            student,
            optimizer,
            buffer: Vec::new(),
            cache: StudentCache::default(),
            par,
        })
    }

    /// Steps in the buffer.
    pub fn buffer_steps(&self) -> usize {
        self.buffer.iter().map(|e| e.len).sum()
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
            let mse = self.collect(env, teacher, steps, it > 0)?;
            let epochs = self.config.epochs_base + self.config.epochs_per_iteration * it;
            let mut loss = f32::NAN;
            for e in 0..epochs {
                loss = self.train_epoch((it * 1_000_003 + e) as u64)?;
            }
            let stats = DaggerStats {
                iteration: it,
                collected_steps: steps,
                buffer_steps: self.buffer_steps(),
                collection_mse: mse,
                train_loss: loss,
            };
            on_iteration(&stats);
            all.push(stats);
        }
        Ok(all)
    }

    /// Collects `steps` steps; the student acts when `student_acts`, else the teacher. Returns
    /// the mean squared difference between the acting and the teacher actions.
    pub fn collect(
        &mut self,
        env: &mut dyn DistillEnv,
        teacher: &mut dyn Teacher,
        steps: usize,
        student_acts: bool,
    ) -> Result<f32> {
        let n = env.num_envs();
        let (p, t, to, a) = (
            env.proprio_dim(),
            env.tactile_dim(),
            env.teacher_obs_dim(),
            env.action_dim(),
        );
        let sc = &self.student.config;
        check_len("student proprio width vs env", sc.proprio_dim, p)?;
        check_len("student tactile width vs env", sc.tactile_dim(), t)?;
        check_len("student actions vs env", sc.actions, a)?;
        let mut obs = DistillObs {
            proprio: vec![0.0; n * p],
            tactile: vec![0.0; n * t],
            teacher: vec![0.0; n * to],
        };
        env.reset(&mut obs)?;
        let mut runtime = StudentRuntime::new(self.student.clone(), n, self.par)?;
        let mut current: Vec<Episode> = vec![Episode::default(); n];
        let mut labels = vec![0.0f32; n * a];
        let mut student_actions = vec![0.0f32; n * a];
        let mut dones = vec![false; n];
        let (mut sq, mut count) = (0.0f64, 0usize);
        let rounds = steps.div_ceil(n.max(1));
        for _ in 0..rounds {
            teacher.act(&obs.teacher, n, &mut labels)?;
            if student_acts {
                runtime.step(&obs.proprio, &obs.tactile, &mut student_actions)?;
            }
            for e in 0..n {
                let ep = &mut current[e];
                ep.proprio
                    .extend_from_slice(&obs.proprio[e * p..(e + 1) * p]);
                ep.tactile
                    .extend_from_slice(&obs.tactile[e * t..(e + 1) * t]);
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
            env.step(acting, &mut obs, &mut dones)?;
            for e in 0..n {
                if dones[e] || current[e].len >= self.config.max_episode_steps {
                    self.buffer.push(std::mem::take(&mut current[e]));
                    if dones[e] {
                        runtime.reset_one(e);
                    }
                }
            }
        }
        for ep in current.into_iter().filter(|e| e.len > 0) {
            self.buffer.push(ep);
        }
        Ok((sq / count.max(1) as f64) as f32)
    }

    /// One pass over the buffer in shuffled batches of whole episodes; returns the mean loss.
    pub fn train_epoch(&mut self, shuffle_seed: u64) -> Result<f32> {
        let mut order: Vec<usize> = (0..self.buffer.len()).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(
            self.config.seed ^ shuffle_seed,
        ));
        let (mut total, mut batches) = (0.0f64, 0usize);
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
            total += f64::from(self.train_batch(&order[start..end], longest)?);
            batches += 1;
            start = end;
        }
        Ok((total / batches.max(1) as f64) as f32)
    }

    fn train_batch(&mut self, episodes: &[usize], steps: usize) -> Result<f32> {
        let sc = self.student.config.clone();
        let (p, t, a) = (sc.proprio_dim, sc.tactile_dim(), sc.actions);
        let b = episodes.len();
        let rows = steps * b;
        let mut proprio = vec![0.0f32; rows * p];
        let mut tactile = vec![0.0f32; rows * t];
        let mut labels = vec![0.0f32; rows * a];
        let mut mask = vec![0.0f32; rows];
        for (j, &ei) in episodes.iter().enumerate() {
            let ep = &self.buffer[ei];
            for s in 0..ep.len {
                let r = s * b + j;
                proprio[r * p..(r + 1) * p].copy_from_slice(&ep.proprio[s * p..(s + 1) * p]);
                tactile[r * t..(r + 1) * t].copy_from_slice(&ep.tactile[s * t..(s + 1) * t]);
                labels[r * a..(r + 1) * a].copy_from_slice(&ep.labels[s * a..(s + 1) * a]);
                mask[r] = 1.0;
            }
        }
        self.student.zero_grad();
        self.student.forward(
            &proprio,
            &tactile,
            steps,
            b,
            None,
            &mut self.cache,
            self.par,
        )?;
        let (loss, grad) = masked_mse(self.cache.actions(), &labels, &mask, a);
        if !loss.is_finite() {
            return Err(PolicyError::NonFinite {
                what: "distillation loss",
                iteration: self.optimizer.step as usize,
            });
        }
        self.student.backward(&mut self.cache, &grad, self.par)?;
        self.optimizer.step(&mut self.student);
        Ok(loss)
    }
}

/// Masked mean squared error over `[rows, width]` predictions: the mean over the unmasked
/// elements, and its gradient.
pub fn masked_mse(pred: &[f32], target: &[f32], mask: &[f32], width: usize) -> (f32, Vec<f32>) {
    let valid: f32 = mask.iter().sum::<f32>() * width as f32;
    let mut grad = vec![0.0f32; pred.len()];
    if valid == 0.0 {
        return (0.0, grad);
    }
    let mut loss = 0.0f64;
    for (r, &m) in mask.iter().enumerate() {
        if m == 0.0 {
            continue;
        }
        for k in r * width..(r + 1) * width {
            let d = pred[k] - target[k];
            loss += f64::from(d * d);
            grad[k] = 2.0 * d / valid;
        }
    }
    ((loss / f64::from(valid)) as f32, grad)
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
    fn step(&mut self, _actions: &[f32], obs: &mut DistillObs, dones: &mut [bool]) -> Result<()> {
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
