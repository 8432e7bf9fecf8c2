//! The on-policy runner: collect, update, log, checkpoint, resume.

use std::collections::{BTreeMap, VecDeque};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::actor_critic::ActorCriticConfig;
use crate::checkpoint;
use crate::env::{StepBuffers, VecEnv};
use crate::error::{PolicyError, Result};
use crate::param::Module;
use crate::ppo::{Ppo, PpoConfig, Rollout, UpdateStats};
use crate::tensor::Threads;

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
    /// Print one line per iteration to standard error. Default true.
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

/// Figures of one iteration, one CSV row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationLog {
    /// Iteration index, from 0.
    pub iteration: usize,
    /// Environment steps so far (all environments).
    pub total_steps: u64,
    /// Mean return over the last completed episodes (NaN before the first).
    pub mean_return: f64,
    /// Mean length of the last completed episodes, steps.
    pub mean_episode_length: f64,
    /// The update's losses, KL, learning rate.
    pub update: UpdateStats,
    /// Collection and update throughput, environment steps per second.
    pub steps_per_s: f64,
    /// The environment's reward terms, averaged over the iteration.
    pub reward_terms: Vec<(String, f64)>,
}

/// Drives PPO on a [`VecEnv`].
pub struct PpoRunner<E: VecEnv> {
    /// The environments.
    pub env: E,
    /// The algorithm and networks.
    pub ppo: Ppo,
    /// Settings.
    pub config: RunnerConfig,
    /// Iterations completed (continues after a resume).
    pub iteration: usize,
    /// Environment steps taken.
    pub total_steps: u64,
    /// Every iteration's figures.
    pub history: Vec<IterationLog>,
    rollout: Rollout,
    buffers: StepBuffers,
    running_return: Vec<f64>,
    running_length: Vec<usize>,
    completed: VecDeque<(f64, usize)>,
    started: bool,
}

impl<E: VecEnv> PpoRunner<E> {
    /// A runner for `env` with a fresh actor-critic of `policy` shape.
    pub fn new(
        env: E,
        policy: ActorCriticConfig,
        ppo: PpoConfig,
        config: RunnerConfig,
    ) -> Result<Self> {
        if policy.obs_dim != env.obs_dim()
            || policy.critic_obs_dim != env.critic_obs_dim()
            || policy.actions != env.action_dim()
        {
            return Err(PolicyError::Shape {
                what: "policy widths (obs, critic obs, actions) against the environment".into(),
                expected: env.obs_dim() * 1_000_000
                    + env.critic_obs_dim() * 1000
                    + env.action_dim(),
                got: policy.obs_dim * 1_000_000 + policy.critic_obs_dim * 1000 + policy.actions,
            });
        }
        let ppo = Ppo::new(ppo, crate::actor_critic::ActorCritic::new(policy)?)?;
        let buffers = StepBuffers::for_env(&env);
        let n = env.num_envs();
        Ok(Self {
            env,
            ppo,
            config,
            iteration: 0,
            total_steps: 0,
            history: Vec::new(),
            rollout: Rollout::default(),
            buffers,
            running_return: vec![0.0; n],
            running_length: vec![0; n],
            completed: VecDeque::new(),
            started: false,
        })
    }

    /// Runs `iterations` more iterations, logging each.
    pub fn learn(&mut self, iterations: usize) -> Result<&[IterationLog]> {
        let par = self.config.threads.par();
        if !self.started {
            self.env.reset(&mut self.buffers)?;
            self.started = true;
        }
        let start_len = self.history.len();
        for _ in 0..iterations {
            // Streams derived from (seed, iteration): a resumed run draws what the original would have.
            let mut rng = ChaCha8Rng::seed_from_u64(
                self.config.seed ^ (self.iteration as u64).wrapping_mul(0x2545_F491_4F6C_DD1D),
            );
            let t0 = Instant::now();
            self.collect(&mut rng, par)?;
            let stats = self.ppo.update(&self.rollout, &mut rng, par)?;
            let dt = t0.elapsed().as_secs_f64();
            let steps = (self.rollout.steps * self.rollout.envs) as u64;
            self.total_steps += steps;
            let mut reward_terms = Vec::new();
            self.env.drain_reward_terms(&mut reward_terms);
            let (mean_return, mean_episode_length) = if self.completed.is_empty() {
                (f64::NAN, f64::NAN)
            } else {
                let k = self.completed.len() as f64;
                (
                    self.completed.iter().map(|c| c.0).sum::<f64>() / k,
                    self.completed.iter().map(|c| c.1 as f64).sum::<f64>() / k,
                )
            };
            let log = IterationLog {
                iteration: self.iteration,
                total_steps: self.total_steps,
                mean_return,
                mean_episode_length,
                update: stats,
                steps_per_s: steps as f64 / dt.max(1e-9),
                reward_terms,
            };
            if self.config.progress {
                eprintln!(
                    "iter {:>5}  steps {:>9}  return {:>9.2}  len {:>6.1}  vloss {:>8.4}  kl {:>7.4}  lr {:.2e}  {:>8.0} steps/s",
                    log.iteration,
                    log.total_steps,
                    log.mean_return,
                    log.mean_episode_length,
                    stats.value_loss,
                    stats.kl,
                    stats.learning_rate,
                    log.steps_per_s
                );
            }
            self.history.push(log);
            self.iteration += 1;
            if let Some(dir) = self.config.log_dir.clone()
                && self.config.save_every > 0
                && self.iteration.is_multiple_of(self.config.save_every)
            {
                self.save(&dir.join(format!("model_{}.safetensors", self.iteration)))?;
            }
        }
        if let Some(dir) = self.config.log_dir.clone() {
            self.save(&dir.join("model_last.safetensors"))?;
            self.write_logs(&dir)?;
        }
        Ok(&self.history[start_len..])
    }

    fn collect(&mut self, rng: &mut ChaCha8Rng, par: crate::tensor::Par) -> Result<()> {
        let (n, od, cd, ad) = (
            self.env.num_envs(),
            self.env.obs_dim(),
            self.env.critic_obs_dim(),
            self.env.action_dim(),
        );
        let steps = self.ppo.config.steps_per_env;
        let r = &mut self.rollout;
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
        r.log_std = self.ppo.policy.head.log_std.value.clone();
        let mut actions = vec![0.0f32; n * ad];
        for t in 0..steps {
            let (obs_t, cobs_t) = (
                &mut r.obs[t * n * od..(t + 1) * n * od],
                &mut r.critic_obs[t * n * cd..(t + 1) * n * cd],
            );
            obs_t.copy_from_slice(&self.buffers.obs);
            cobs_t.copy_from_slice(&self.buffers.critic_obs);
            let means = &mut r.means[t * n * ad..(t + 1) * n * ad];
            self.ppo.policy.act_inference(obs_t, n, means, par)?;
            self.ppo.policy.head.sample(means, rng, &mut actions);
            self.ppo
                .policy
                .head
                .log_prob(means, &actions, &mut r.log_probs[t * n..(t + 1) * n]);
            self.ppo
                .policy
                .evaluate(cobs_t, n, &mut r.values[t * n..(t + 1) * n], par)?;
            r.actions[t * n * ad..(t + 1) * n * ad].copy_from_slice(&actions);
            self.env.step(&actions, &mut self.buffers)?;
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
                    self.completed
                        .push_back((self.running_return[e], self.running_length[e]));
                    while self.completed.len() > self.config.episode_window.max(1) {
                        self.completed.pop_front();
                    }
                    self.running_return[e] = 0.0;
                    self.running_length[e] = 0;
                }
            }
        }
        let mut last_values = vec![0.0f32; n];
        self.ppo
            .policy
            .evaluate(&self.buffers.critic_obs, n, &mut last_values, par)?;
        let mut rollout = std::mem::take(&mut self.rollout);
        self.ppo.compute_returns(&mut rollout, &last_values);
        self.rollout = rollout;
        Ok(())
    }

    /// Saves networks, optimiser state, iteration, step count and learning rate.
    pub fn save(&self, path: &Path) -> Result<()> {
        let opt = &self.ppo.optimizer;
        let mut extra = Vec::new();
        let mut k = 0;
        self.ppo.policy.visit(&mut |p| {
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
        let json = |v: &dyn erased::Json| v.to_json();
        let mut meta = BTreeMap::new();
        meta.insert("kind".into(), "actor_critic".into());
        meta.insert("config".into(), json(&self.ppo.policy.config));
        meta.insert("ppo".into(), json(&self.ppo.config));
        meta.insert("iteration".into(), self.iteration.to_string());
        meta.insert("total_steps".into(), self.total_steps.to_string());
        meta.insert("adam_step".into(), opt.step.to_string());
        meta.insert("learning_rate".into(), opt.config.learning_rate.to_string());
        checkpoint::save(path, &self.ppo.policy, &extra, &meta)
    }

    /// Restores a [`PpoRunner::save`]d state: networks, optimiser moments, iteration, steps and
    /// learning rate. The environments start fresh episodes.
    pub fn resume(&mut self, path: &Path) -> Result<()> {
        let ck = checkpoint::read(path)?;
        let bad = |reason: String| PolicyError::Checkpoint {
            path: path.display().to_string(),
            reason,
        };
        if ck.metadata.get("kind").map(String::as_str) != Some("actor_critic") {
            return Err(bad("not an actor-critic checkpoint".into()));
        }
        let parse = |key: &str| -> Result<String> {
            ck.metadata
                .get(key)
                .cloned()
                .ok_or_else(|| bad(format!("metadata `{key}` missing")))
        };
        let iteration: usize = parse("iteration")?
            .parse()
            .map_err(|e| bad(format!("iteration: {e}")))?;
        let total_steps: u64 = parse("total_steps")?
            .parse()
            .map_err(|e| bad(format!("total_steps: {e}")))?;
        let adam_step: u64 = parse("adam_step")?
            .parse()
            .map_err(|e| bad(format!("adam_step: {e}")))?;
        let lr: f32 = parse("learning_rate")?
            .parse()
            .map_err(|e| bad(format!("learning_rate: {e}")))?;
        let mut m = Vec::new();
        let mut v = Vec::new();
        let mut missing = None;
        self.ppo.policy.visit(&mut |p| match (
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
        ck.load_into(&mut self.ppo.policy)?;
        self.ppo.optimizer.m = m;
        self.ppo.optimizer.v = v;
        self.ppo.optimizer.step = adam_step;
        self.ppo.optimizer.config.learning_rate = lr;
        self.iteration = iteration;
        self.total_steps = total_steps;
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

/// Writes iteration logs as CSV (one column per figure and per reward term).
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
    let terms: Vec<String> = logs
        .first()
        .map(|l| l.reward_terms.iter().map(|t| t.0.clone()).collect())
        .unwrap_or_default();
    write!(f, "iteration,total_steps,mean_return,mean_episode_length,value_loss,surrogate_loss,entropy,kl,learning_rate,grad_norm,steps_per_s").map_err(io)?;
    for t in &terms {
        write!(f, ",reward/{t}").map_err(io)?;
    }
    writeln!(f).map_err(io)?;
    for l in logs {
        let u = &l.update;
        write!(
            f,
            "{},{},{},{},{},{},{},{},{},{},{}",
            l.iteration,
            l.total_steps,
            l.mean_return,
            l.mean_episode_length,
            u.value_loss,
            u.surrogate_loss,
            u.entropy,
            u.kl,
            u.learning_rate,
            u.grad_norm,
            l.steps_per_s
        )
        .map_err(io)?;
        for t in &terms {
            let v = l
                .reward_terms
                .iter()
                .find(|x| &x.0 == t)
                .map_or(f64::NAN, |x| x.1);
            write!(f, ",{v}").map_err(io)?;
        }
        writeln!(f).map_err(io)?;
    }
    f.flush().map_err(io)
}

mod erased {
    /// Serialises a config to JSON text (configs are plain data; this cannot fail for them).
    pub trait Json {
        fn to_json(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn to_json(&self) -> String {
            serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
        }
    }
}
