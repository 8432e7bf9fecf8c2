//! One runner for every training algorithm: iterate, log each iteration to CSV and a PNG
//! curve, show progress, checkpoint, resume.

use std::collections::{BTreeMap, VecDeque};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::actor_critic::{ActorCritic, ActorCriticConfig};
use crate::checkpoint;
use crate::dagger::{Collection, Dagger, DistillEnv, Teacher};
use crate::env::{StepBuffers, VecEnv};
use crate::error::{PolicyError, Result};
use crate::optim::Adam;
use crate::param::Module;
use crate::ppo::{Ppo, PpoConfig, Rollout, UpdateStats, update_rng};
use crate::symmetry::SymmetryConfig;
use crate::tensor::{Par, Threads};

/// Runner settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunnerConfig {
    /// Seed of action sampling and mini-batch shuffling. Default 0.
    pub seed: u64,
    /// Threads for the matrix products. Default one.
    pub threads: Threads,
    /// Where the CSV log, the PNG curve and checkpoints go; none: nothing is written.
    pub log_dir: Option<PathBuf>,
    /// Save a checkpoint every this many iterations (0: only at the end). Default 50.
    pub save_every: usize,
    /// Completed episodes averaged for the reported return and length. Default 100.
    pub episode_window: usize,
    /// Show progress on standard error (a bar on a terminal, one line per iteration
    /// otherwise). Default true.
    pub progress: bool,
}

impl Default for RunnerConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            threads: Threads::Single,
            log_dir: None,
            save_every: 50,
            episode_window: 100,
            progress: true,
        }
    }
}

/// Figures of one iteration: one CSV row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationLog {
    /// Iteration index, from 0.
    pub iteration: usize,
    /// Environment steps so far.
    pub total_steps: u64,
    /// Environment steps per second of this iteration (collection and update).
    pub steps_per_s: f64,
    /// Named figures (losses, returns, learning rate, reward terms as `reward/<name>`).
    pub figures: Vec<(String, f64)>,
}

impl IterationLog {
    /// The figure `name`, if logged.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.figures.iter().find(|f| f.0 == name).map(|f| f.1)
    }
}

/// What one iteration of an algorithm returns to the runner.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Iteration {
    /// Environment steps taken in the iteration.
    pub steps: u64,
    /// Named figures.
    pub figures: Vec<(String, f64)>,
}

/// A training algorithm as the [`Runner`] drives it.
pub trait Algorithm {
    /// A short name for logs and checkpoints (`ppo`, `dagger`).
    fn name(&self) -> &'static str;
    /// Runs iteration `iteration` (collection and update) with randomness from `seed`.
    fn iterate(&mut self, iteration: usize, seed: u64, par: Par) -> Result<Iteration>;
    /// Writes everything needed to continue to `path`, with the runner's `metadata`.
    fn save(&self, path: &Path, metadata: BTreeMap<String, String>) -> Result<()>;
    /// Restores a [`Algorithm::save`]d state; returns the checkpoint's metadata.
    fn resume(&mut self, path: &Path) -> Result<BTreeMap<String, String>>;
}

/// The seed of iteration `iteration` of a run seeded `seed` (what [`Runner`] passes to
/// [`Algorithm::iterate`]): streams derived from the pair, so a resumed run draws what the
/// original would have.
pub fn iteration_seed(seed: u64, iteration: usize) -> u64 {
    seed ^ (iteration as u64).wrapping_mul(0x2545_F491_4F6C_DD1D)
}

/// The seed of worker `worker` of a distributed run for the run's `seed` (of its worlds, or
/// of an iteration's action noise): worker 0 takes `seed` itself, so a run of one worker is
/// the in-process run; the others are spread over the seed space by the golden-ratio step.
pub fn worker_seed(seed: u64, worker: usize) -> u64 {
    seed.wrapping_add((worker as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// Drives an [`Algorithm`].
pub struct Runner<A: Algorithm> {
    /// The algorithm, its networks and environments.
    pub algorithm: A,
    /// Settings.
    pub config: RunnerConfig,
    /// Iterations completed (continues after a resume).
    pub iteration: usize,
    /// Environment steps taken.
    pub total_steps: u64,
    /// Every iteration's figures.
    pub history: Vec<IterationLog>,
}

impl<A: Algorithm> Runner<A> {
    /// A runner around `algorithm`.
    pub fn new(algorithm: A, config: RunnerConfig) -> Self {
        Self {
            algorithm,
            config,
            iteration: 0,
            total_steps: 0,
            history: Vec::new(),
        }
    }

    /// Runs `iterations` more iterations, logging and checkpointing as configured.
    pub fn learn(&mut self, iterations: usize) -> Result<&[IterationLog]> {
        self.learn_until(iterations, None)
    }

    /// Runs up to `iterations` more iterations, and none after `deadline` has passed (the
    /// iteration in progress then is finished); logs and checkpoints as [`Runner::learn`],
    /// so a time-budgeted run always ends on a saved checkpoint.
    pub fn learn_until(
        &mut self,
        iterations: usize,
        deadline: Option<Instant>,
    ) -> Result<&[IterationLog]> {
        let par = self.config.threads.par();
        let start_len = self.history.len();
        let bar = self.progress_bar(iterations);
        for _ in 0..iterations {
            if deadline.is_some_and(|d| Instant::now() >= d) {
                break;
            }
            // Streams derived from (seed, iteration): a resumed run draws what the original would have.
            let seed = iteration_seed(self.config.seed, self.iteration);
            let t0 = Instant::now();
            let it = self.algorithm.iterate(self.iteration, seed, par)?;
            let dt = t0.elapsed().as_secs_f64();
            self.total_steps += it.steps;
            let log = IterationLog {
                iteration: self.iteration,
                total_steps: self.total_steps,
                steps_per_s: it.steps as f64 / dt.max(1e-9),
                figures: it.figures,
            };
            self.report(&log, bar.as_ref());
            self.history.push(log);
            self.iteration += 1;
            if let Some(dir) = self.config.log_dir.clone()
                && self.config.save_every > 0
                && self.iteration.is_multiple_of(self.config.save_every)
            {
                self.save(&dir.join(format!(
                    "{}_{}.safetensors",
                    self.algorithm.name(),
                    self.iteration
                )))?;
                self.write_logs(&dir)?;
            }
        }
        if let Some(b) = bar {
            b.finish_and_clear();
        }
        if let Some(dir) = self.config.log_dir.clone() {
            self.save(&dir.join(format!("{}_last.safetensors", self.algorithm.name())))?;
            self.write_logs(&dir)?;
        }
        Ok(&self.history[start_len..])
    }

    fn progress_bar(&self, iterations: usize) -> Option<indicatif::ProgressBar> {
        use std::io::IsTerminal;
        (self.config.progress && std::io::stderr().is_terminal()).then(|| {
            let bar = indicatif::ProgressBar::new(iterations as u64);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{bar:30} {pos}/{len} iterations  {msg}  [{elapsed} < {eta}]",
            ) {
                bar.set_style(style);
            }
            bar
        })
    }

    fn report(&self, log: &IterationLog, bar: Option<&indicatif::ProgressBar>) {
        if !self.config.progress {
            return;
        }
        let mut line = format!(
            "iter {:>5}  steps {:>9}  {:>8.0} steps/s",
            log.iteration, log.total_steps, log.steps_per_s
        );
        for (name, v) in log
            .figures
            .iter()
            .filter(|f| !f.0.starts_with("reward/"))
            .take(6)
        {
            line.push_str(&format!("  {name} {v:.4}"));
        }
        match bar {
            Some(b) => {
                b.set_message(line);
                b.inc(1);
            }
            None => eprintln!("{line}"),
        }
    }

    /// Saves the algorithm's state with the runner's iteration and step count.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut meta = BTreeMap::new();
        meta.insert("algorithm".into(), self.algorithm.name().to_string());
        meta.insert("iteration".into(), self.iteration.to_string());
        meta.insert("total_steps".into(), self.total_steps.to_string());
        self.algorithm.save(path, meta)
    }

    /// Restores a [`Runner::save`]d state and continues counting from it.
    pub fn resume(&mut self, path: &Path) -> Result<()> {
        let meta = self.algorithm.resume(path)?;
        let bad = |reason: String| PolicyError::Checkpoint {
            path: path.display().to_string(),
            reason,
        };
        if meta.get("algorithm").map(String::as_str) != Some(self.algorithm.name()) {
            return Err(bad(format!("not a {} checkpoint", self.algorithm.name())));
        }
        let get = |k: &str| {
            meta.get(k)
                .ok_or_else(|| bad(format!("metadata `{k}` missing")))
        };
        self.iteration = get("iteration")?
            .parse()
            .map_err(|e| bad(format!("iteration: {e}")))?;
        self.total_steps = get("total_steps")?
            .parse()
            .map_err(|e| bad(format!("total_steps: {e}")))?;
        Ok(())
    }

    /// Writes `training.csv` (and `training.png` with the `plot` feature) into `dir`.
    pub fn write_logs(&self, dir: &Path) -> Result<()> {
        write_csv(&dir.join("training.csv"), &self.history)?;
        #[cfg(feature = "plot")]
        crate::plot::training_curve(&dir.join("training.png"), &self.history)?;
        Ok(())
    }
}

/// Reads a log written by [`write_csv`] back (to continue a resumed run's history); NaN
/// cells are left out of the row's figures.
pub fn read_csv(path: &Path) -> Result<Vec<IterationLog>> {
    let text = std::fs::read_to_string(path).map_err(|source| PolicyError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let bad = |reason: String| PolicyError::Checkpoint {
        path: path.display().to_string(),
        reason,
    };
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| bad("empty log".into()))?
        .split(',')
        .collect();
    if header.len() < 3 || header[..3] != ["iteration", "total_steps", "steps_per_s"] {
        return Err(bad("not a training log (header)".into()));
    }
    let mut out = Vec::new();
    for (n, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != header.len() {
            return Err(bad(format!(
                "line {}: {} cells for {} columns",
                n + 2,
                cells.len(),
                header.len()
            )));
        }
        let num = |k: usize| -> Result<f64> {
            cells[k]
                .parse::<f64>()
                .map_err(|e| bad(format!("line {}, column {}: {e}", n + 2, header[k])))
        };
        out.push(IterationLog {
            iteration: num(0)? as usize,
            total_steps: num(1)? as u64,
            steps_per_s: num(2)?,
            figures: (3..header.len())
                .map(|k| Ok((header[k].to_string(), num(k)?)))
                .collect::<Result<Vec<_>>>()?
                .into_iter()
                .filter(|f| !f.1.is_nan())
                .collect(),
        });
    }
    Ok(out)
}

/// Writes iteration logs as CSV: iteration, total steps, steps/s, then one column per figure
/// (the columns of the first row; a figure missing from a row is written as NaN).
pub fn write_csv(path: &Path, logs: &[IterationLog]) -> Result<()> {
    let io = |source| PolicyError::Io {
        path: path.display().to_string(),
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| PolicyError::Io {
            path: dir.display().to_string(),
            source,
        })?;
    }
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
    let names: Vec<String> = logs
        .first()
        .map(|l| l.figures.iter().map(|t| t.0.clone()).collect())
        .unwrap_or_default();
    write!(f, "iteration,total_steps,steps_per_s").map_err(io)?;
    for n in &names {
        write!(f, ",{n}").map_err(io)?;
    }
    writeln!(f).map_err(io)?;
    for l in logs {
        write!(f, "{},{},{}", l.iteration, l.total_steps, l.steps_per_s).map_err(io)?;
        for n in &names {
            write!(f, ",{}", l.get(n).unwrap_or(f64::NAN)).map_err(io)?;
        }
        writeln!(f).map_err(io)?;
    }
    f.flush().map_err(io)
}

fn to_json<T: Serialize>(v: &T) -> String {
    serde_json::to_string_pretty(v).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

/// Optimiser moments as extra checkpoint tensors `optimizer.m.<param>` / `optimizer.v.<param>`.
fn optimizer_tensors(module: &impl Module, opt: &Adam) -> Vec<(String, Vec<usize>, Vec<f32>)> {
    let mut extra = Vec::new();
    let mut k = 0;
    module.visit(&mut |p| {
        extra.push((
            format!("optimizer.m.{}", p.name),
            p.shape.clone(),
            opt.m[k].clone(),
        ));
        extra.push((
            format!("optimizer.v.{}", p.name),
            p.shape.clone(),
            opt.v[k].clone(),
        ));
        k += 1;
    });
    extra
}

/// Restores weights and Adam state of `module` from `path`; checks the metadata `kind`.
fn restore(
    path: &Path,
    kind: &str,
    module: &mut impl Module,
    opt: &mut Adam,
) -> Result<BTreeMap<String, String>> {
    let ck = checkpoint::read(path)?;
    let bad = |reason: String| PolicyError::Checkpoint {
        path: path.display().to_string(),
        reason,
    };
    if ck.metadata.get("kind").map(String::as_str) != Some(kind) {
        return Err(bad(format!("not a {kind} checkpoint")));
    }
    let adam_step: u64 = ck
        .metadata
        .get("adam_step")
        .ok_or_else(|| bad("metadata `adam_step` missing".into()))?
        .parse()
        .map_err(|e| bad(format!("adam_step: {e}")))?;
    let lr: f32 = ck
        .metadata
        .get("learning_rate")
        .ok_or_else(|| bad("metadata `learning_rate` missing".into()))?
        .parse()
        .map_err(|e| bad(format!("learning_rate: {e}")))?;
    let (mut m, mut v, mut missing) = (Vec::new(), Vec::new(), None);
    module.visit(&mut |p| match (
        ck.tensor(&format!("optimizer.m.{}", p.name)),
        ck.tensor(&format!("optimizer.v.{}", p.name)),
    ) {
        (Some(a), Some(b)) if a.len() == p.len() && b.len() == p.len() => {
            m.push(a.to_vec());
            v.push(b.to_vec());
        }
        _ => missing = Some(p.name.clone()),
    });
    if let Some(name) = missing {
        return Err(bad(format!(
            "optimizer state for {name} missing or of the wrong size"
        )));
    }
    ck.load_into(module)?;
    opt.m = m;
    opt.v = v;
    opt.step = adam_step;
    opt.config.learning_rate = lr;
    Ok(ck.metadata)
}

/// The sampling half of PPO: steps a [`VecEnv`] with a policy's actions and records the
/// rollout, the episodes that ended and where the time went. [`PpoTrainer`] collects with one;
/// a distributed run's environment workers each hold one, acting with the weights the learner
/// sent them, and their rollouts go to the learner ([`Rollout::concat_envs`], [`Ppo::learn`]).
#[derive(Debug, Clone)]
pub struct RolloutCollector {
    buffers: StepBuffers,
    running_return: Vec<f64>,
    running_length: Vec<usize>,
    finished: Vec<(f64, usize)>,
    started: bool,
    env_s: f64,
    inference_s: f64,
}

impl RolloutCollector {
    /// A collector for `env` (its buffers sized to it); its first collection resets `env`.
    pub fn new(env: &dyn VecEnv) -> Self {
        let n = env.num_envs();
        Self {
            buffers: StepBuffers::for_env(env),
            running_return: vec![0.0; n],
            running_length: vec![0; n],
            finished: Vec::new(),
            started: false,
            env_s: 0.0,
            inference_s: 0.0,
        }
    }

    /// The next collection starts from fresh episodes (it resets the environment first), as
    /// after a resume.
    pub fn restart(&mut self) {
        self.started = false;
    }

    /// The episodes that ended during the last collection: (return, length in steps).
    pub fn finished_episodes(&self) -> &[(f64, usize)] {
        &self.finished
    }

    /// Seconds of the last collection in the environment's steps and in the networks.
    pub fn timings_s(&self) -> (f64, f64) {
        (self.env_s, self.inference_s)
    }

    /// Collects `steps` steps of every environment of `env` into `r`, acting with `policy`'s
    /// actions sampled from `rng`: observations, actions, rewards, episode ends, values,
    /// log-probabilities, means, the log standard deviation and [`Rollout::last_values`].
    /// Advantages and returns are the learner's ([`Ppo::learn`]). `env` must be the one
    /// the collector was made for.
    pub fn collect<E: VecEnv + ?Sized>(
        &mut self,
        env: &mut E,
        policy: &mut ActorCritic,
        steps: usize,
        rng: &mut impl rand::Rng,
        par: Par,
        r: &mut Rollout,
    ) -> Result<()> {
        let (n, od, cd, ad) = (
            env.num_envs(),
            env.obs_dim(),
            env.critic_obs_dim(),
            env.action_dim(),
        );
        crate::error::check_len("collector's environments", self.running_return.len(), n)?;
        if !self.started {
            env.reset(&mut self.buffers)?;
            self.running_return.fill(0.0);
            self.running_length.fill(0);
            self.started = true;
        }
        self.finished.clear();
        r.steps = steps;
        r.envs = n;
        for (v, w) in [
            (&mut r.obs, od),
            (&mut r.critic_obs, cd),
            (&mut r.actions, ad),
            (&mut r.means, ad),
        ] {
            v.resize(steps * n * w, 0.0);
        }
        for v in [&mut r.rewards, &mut r.values, &mut r.log_probs] {
            v.resize(steps * n, 0.0);
        }
        r.dones.resize(steps * n, false);
        r.time_outs.resize(steps * n, false);
        r.advantages.clear();
        r.returns.clear();
        r.log_std = policy.head.log_std.value.clone();
        let mut actions = vec![0.0f32; n * ad];
        let (mut env_s, mut inference_s) = (0.0, 0.0);
        for t in 0..steps {
            let t0 = Instant::now();
            let (obs_t, cobs_t) = (
                &mut r.obs[t * n * od..(t + 1) * n * od],
                &mut r.critic_obs[t * n * cd..(t + 1) * n * cd],
            );
            obs_t.copy_from_slice(&self.buffers.obs);
            cobs_t.copy_from_slice(&self.buffers.critic_obs);
            let means = &mut r.means[t * n * ad..(t + 1) * n * ad];
            policy.act_inference(obs_t, n, means, par)?;
            policy.head.sample(means, rng, &mut actions);
            policy
                .head
                .log_prob(means, &actions, &mut r.log_probs[t * n..(t + 1) * n]);
            policy.evaluate(cobs_t, n, &mut r.values[t * n..(t + 1) * n], par)?;
            r.actions[t * n * ad..(t + 1) * n * ad].copy_from_slice(&actions);
            let t1 = Instant::now();
            env.step(&actions, &mut self.buffers)?;
            inference_s += (t1 - t0).as_secs_f64();
            env_s += t1.elapsed().as_secs_f64();
            for e in 0..n {
                let i = t * n + e;
                let reward = self.buffers.rewards[e];
                if !reward.is_finite() {
                    return Err(PolicyError::Env(format!("non-finite reward from env {e}")));
                }
                r.rewards[i] = reward;
                r.time_outs[i] = self.buffers.truncated[e] && !self.buffers.terminated[e];
                r.dones[i] = self.buffers.truncated[e] || self.buffers.terminated[e];
                self.running_return[e] += f64::from(reward);
                self.running_length[e] += 1;
                if r.dones[i] {
                    self.finished
                        .push((self.running_return[e], self.running_length[e]));
                    self.running_return[e] = 0.0;
                    self.running_length[e] = 0;
                }
            }
        }
        r.last_values.resize(n, 0.0);
        let t0 = Instant::now();
        policy.evaluate(&self.buffers.critic_obs, n, &mut r.last_values, par)?;
        inference_s += t0.elapsed().as_secs_f64();
        (self.env_s, self.inference_s) = (env_s, inference_s);
        Ok(())
    }
}

/// The last completed episodes (return, length), averaged for the logged `mean_return` and
/// `mean_episode_length`.
#[derive(Debug, Clone, Default)]
pub struct EpisodeWindow {
    completed: VecDeque<(f64, usize)>,
    window: usize,
}

impl EpisodeWindow {
    /// A window of the last `window` episodes (at least one).
    pub fn new(window: usize) -> Self {
        Self {
            completed: VecDeque::new(),
            window: window.max(1),
        }
    }

    /// Adds ended episodes (return, length), the oldest dropping out past the window.
    pub fn extend(&mut self, episodes: &[(f64, usize)]) {
        for &e in episodes {
            self.completed.push_back(e);
            while self.completed.len() > self.window {
                self.completed.pop_front();
            }
        }
    }

    /// Mean return and mean length of the window's episodes (NaN before the first ends).
    pub fn means(&self) -> (f64, f64) {
        if self.completed.is_empty() {
            return (f64::NAN, f64::NAN);
        }
        let k = self.completed.len() as f64;
        (
            self.completed.iter().map(|c| c.0).sum::<f64>() / k,
            self.completed.iter().map(|c| c.1 as f64).sum::<f64>() / k,
        )
    }
}

/// An iteration's PPO figures as [`PpoTrainer`] logs them: the window's returns, the update's
/// losses, KL, learning rate and gradient norm, and the mirror loss where `symmetry` is on.
pub fn ppo_figures(
    episodes: &EpisodeWindow,
    u: &UpdateStats,
    symmetry: &SymmetryConfig,
) -> Vec<(String, f64)> {
    let (ret, len) = episodes.means();
    let mut figures = vec![
        ("mean_return".to_string(), ret),
        ("mean_episode_length".to_string(), len),
        ("value_loss".to_string(), f64::from(u.value_loss)),
        ("surrogate_loss".to_string(), f64::from(u.surrogate_loss)),
        ("entropy".to_string(), f64::from(u.entropy)),
        ("kl".to_string(), f64::from(u.kl)),
        ("learning_rate".to_string(), f64::from(u.learning_rate)),
        ("grad_norm".to_string(), f64::from(u.grad_norm)),
    ];
    if symmetry.enabled() {
        figures.push(("mirror_loss".to_string(), f64::from(u.mirror_loss)));
    }
    figures
}

impl Ppo {
    /// Writes the networks, the Adam state and `meta` (plus the kind, both configs, the Adam
    /// step and learning rate, and `env_state` when given) to `path`: the checkpoint
    /// [`PpoTrainer`] writes, which [`Ppo::restore_checkpoint`], a [`PpoTrainer`]'s resume and
    /// the evaluation tools read.
    pub fn save_checkpoint(
        &self,
        path: &Path,
        mut meta: BTreeMap<String, String>,
        env_state: Option<String>,
    ) -> Result<()> {
        let opt = &self.optimizer;
        meta.insert("kind".into(), "actor_critic".into());
        meta.insert("config".into(), to_json(&self.policy.config));
        meta.insert("ppo".into(), to_json(&self.config));
        meta.insert("adam_step".into(), opt.step.to_string());
        meta.insert("learning_rate".into(), opt.config.learning_rate.to_string());
        if let Some(state) = env_state {
            meta.insert("env_state".into(), state);
        }
        checkpoint::save(
            path,
            &self.policy,
            &optimizer_tensors(&self.policy, opt),
            &meta,
        )
    }

    /// Restores the networks and the Adam state a [`Ppo::save_checkpoint`] wrote; returns its
    /// metadata. The networks must have the checkpoint's shapes; on error nothing is changed.
    pub fn restore_checkpoint(&mut self, path: &Path) -> Result<BTreeMap<String, String>> {
        restore(path, "actor_critic", &mut self.policy, &mut self.optimizer)
    }
}

/// PPO on a [`VecEnv`], as an [`Algorithm`]: a [`RolloutCollector`] on the environment, then
/// [`Ppo::learn`] on its rollout. Iteration `seed` samples the actions from
/// `ChaCha8Rng::seed_from_u64(seed)` and shuffles the update from [`update_rng`]`(seed)`.
pub struct PpoTrainer<E: VecEnv> {
    /// The environments.
    pub env: E,
    /// The algorithm and its networks.
    pub ppo: Ppo,
    rollout: Rollout,
    collector: RolloutCollector,
    episodes: EpisodeWindow,
}

/// The runner for PPO.
pub type PpoRunner<E> = Runner<PpoTrainer<E>>;

impl<E: VecEnv> Runner<PpoTrainer<E>> {
    /// A PPO runner for `env` with a fresh actor-critic of `policy` shape.
    pub fn ppo(
        env: E,
        policy: ActorCriticConfig,
        ppo: PpoConfig,
        config: RunnerConfig,
    ) -> Result<Self> {
        let trainer = PpoTrainer::new(env, policy, ppo, config.episode_window)?;
        Ok(Runner::new(trainer, config))
    }
}

impl<E: VecEnv> PpoTrainer<E> {
    /// The last iteration's rollout.
    pub fn rollout(&self) -> &Rollout {
        &self.rollout
    }

    /// PPO for `env` with a fresh actor-critic; returns averaged over the last `window` episodes.
    pub fn new(env: E, policy: ActorCriticConfig, ppo: PpoConfig, window: usize) -> Result<Self> {
        check_widths(&policy, &env)?;
        let ppo = Ppo::new(ppo, ActorCritic::new(policy)?)?;
        let collector = RolloutCollector::new(&env);
        Ok(Self {
            env,
            ppo,
            rollout: Rollout::default(),
            collector,
            episodes: EpisodeWindow::new(window),
        })
    }
}

/// A policy's widths against an environment's: obs, critic obs and actions must match.
pub fn check_widths(policy: &ActorCriticConfig, env: &dyn VecEnv) -> Result<()> {
    if policy.obs_dim != env.obs_dim()
        || policy.critic_obs_dim != env.critic_obs_dim()
        || policy.actions != env.action_dim()
    {
        return Err(PolicyError::InvalidConfig {
            name: "policy widths (obs, critic obs, actions)",
            value: policy.obs_dim as f64,
            reason: "must match the environment's obs_dim, critic_obs_dim and action_dim",
        });
    }
    Ok(())
}

impl<E: VecEnv> Algorithm for PpoTrainer<E> {
    fn name(&self) -> &'static str {
        "ppo"
    }

    fn iterate(&mut self, _iteration: usize, seed: u64, par: Par) -> Result<Iteration> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let steps = self.ppo.config.steps_per_env;
        self.collector.collect(
            &mut self.env,
            &mut self.ppo.policy,
            steps,
            &mut rng,
            par,
            &mut self.rollout,
        )?;
        self.episodes.extend(self.collector.finished_episodes());
        let t0 = Instant::now();
        let u = self
            .ppo
            .learn(&mut self.rollout, &mut update_rng(seed), par)?;
        let update_s = t0.elapsed().as_secs_f64();
        let (env_s, inference_s) = self.collector.timings_s();
        let mut figures = ppo_figures(&self.episodes, &u, &self.ppo.config.symmetry);
        // Where the iteration's time went (the rest: returns, bookkeeping, logging).
        figures.extend([
            ("time/env_s".to_string(), env_s),
            ("time/inference_s".to_string(), inference_s),
            ("time/update_s".to_string(), update_s),
        ]);
        let mut terms = Vec::new();
        self.env.drain_reward_terms(&mut terms);
        figures.extend(terms.into_iter().map(|(k, v)| (format!("reward/{k}"), v)));
        let mut metrics = Vec::new();
        self.env.drain_metrics(&mut metrics);
        figures.extend(metrics);
        Ok(Iteration {
            steps: (self.rollout.steps * self.rollout.envs) as u64,
            figures,
        })
    }

    fn save(&self, path: &Path, meta: BTreeMap<String, String>) -> Result<()> {
        self.ppo.save_checkpoint(path, meta, self.env.state_json())
    }

    fn resume(&mut self, path: &Path) -> Result<BTreeMap<String, String>> {
        let meta = self.ppo.restore_checkpoint(path)?;
        if let Some(state) = meta.get("env_state") {
            self.env.restore_state_json(state)?;
        }
        // The first iteration after a resume starts from fresh episodes.
        self.collector.restart();
        Ok(meta)
    }
}

/// The figures of one DAgger iteration as the runner logs them: the training loss of its
/// last pass, the collection's figures (`collection_mse`, `collected_steps`, `episodes`,
/// `terminated_share`, `mean_episode_steps`), the buffer's size, the passes, and the seconds
/// spent collecting and training. A distributed run's learner logs the same.
pub fn dagger_figures(
    dagger: &Dagger,
    iteration: usize,
    got: &Collection,
    loss: f32,
    collect_s: f64,
    train_s: f64,
) -> Vec<(String, f64)> {
    let epochs = dagger.epochs(iteration);
    let buffer = dagger.buffer_steps();
    vec![
        ("train_loss".into(), f64::from(loss)),
        ("collection_mse".into(), f64::from(got.mse)),
        ("collected_steps".into(), got.completed_steps as f64),
        ("episodes".into(), got.episodes as f64),
        (
            "terminated_share".into(),
            got.terminated as f64 / got.episodes.max(1) as f64,
        ),
        (
            "mean_episode_steps".into(),
            got.completed_steps as f64 / got.episodes.max(1) as f64,
        ),
        ("buffer_steps".into(), buffer as f64),
        ("buffer_mb".into(), dagger.buffer_bytes() as f64 / 1e6),
        ("epochs".into(), epochs as f64),
        ("collect_s".into(), collect_s),
        ("train_s".into(), train_s),
        (
            "train_us_per_step".into(),
            1e6 * train_s / (epochs * buffer).max(1) as f64,
        ),
    ]
}

impl Dagger {
    /// Writes the student, the AdamW state and `meta` (plus the kind, the student's and
    /// DAgger's configs, the AdamW step and learning rate) to `path`: the checkpoint
    /// [`DaggerTrainer`] writes and [`Dagger::restore_checkpoint`] reads. The buffer is not
    /// stored.
    pub fn save_checkpoint(&self, path: &Path, mut meta: BTreeMap<String, String>) -> Result<()> {
        let opt = &self.optimizer;
        meta.insert("kind".into(), "student".into());
        meta.insert("config".into(), to_json(&self.student.config));
        meta.insert("dagger".into(), to_json(&self.config));
        meta.insert("adam_step".into(), opt.step.to_string());
        meta.insert("learning_rate".into(), opt.config.learning_rate.to_string());
        checkpoint::save(
            path,
            &self.student,
            &optimizer_tensors(&self.student, opt),
            &meta,
        )
    }

    /// Restores the student and the AdamW state a [`Dagger::save_checkpoint`] wrote; returns
    /// its metadata. On error nothing is changed.
    pub fn restore_checkpoint(&mut self, path: &Path) -> Result<BTreeMap<String, String>> {
        restore(path, "student", &mut self.student, &mut self.optimizer)
    }
}

/// BC + DAgger as an [`Algorithm`]: iteration 0 is behaviour cloning, every later one a
/// DAgger iteration. A checkpoint holds the student and its optimiser; the aggregated
/// buffer is not stored (it would be gigabytes), so after a resume it refills from the
/// resumed student's own rollouts.
pub struct DaggerTrainer<Env: DistillEnv, T: Teacher> {
    /// The distillation state (student, optimiser, buffer).
    pub dagger: Dagger,
    /// The environments.
    pub env: Env,
    /// The teacher that labels.
    pub teacher: T,
}

impl<Env: DistillEnv, T: Teacher> Algorithm for DaggerTrainer<Env, T> {
    fn name(&self) -> &'static str {
        "dagger"
    }

    fn iterate(&mut self, iteration: usize, seed: u64, _par: Par) -> Result<Iteration> {
        let steps = self.dagger.config.iteration_steps(iteration);
        let started = Instant::now();
        let got = self.dagger.collect_continuing(
            &mut self.env,
            &mut self.teacher,
            steps,
            iteration > 0,
        )?;
        let collect_s = started.elapsed().as_secs_f64();
        let started = Instant::now();
        let loss = self.dagger.train_iteration(iteration, seed)?;
        let train_s = started.elapsed().as_secs_f64();
        Ok(Iteration {
            steps: got.env_steps as u64,
            figures: dagger_figures(&self.dagger, iteration, &got, loss, collect_s, train_s),
        })
    }

    fn save(&self, path: &Path, meta: BTreeMap<String, String>) -> Result<()> {
        self.dagger.save_checkpoint(path, meta)
    }

    fn resume(&mut self, path: &Path) -> Result<BTreeMap<String, String>> {
        self.dagger.restore_checkpoint(path)
    }
}
