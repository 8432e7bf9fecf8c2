//! Many environments stepped in parallel with rayon.
//!
//! Each environment owns its world and its random stream (seeded from the batch seed and its
//! index), and each is stepped by exactly one thread at a time, so the results are bit-identical
//! whatever the thread count. Finished environments are reset in place; the observation written
//! for them is the first one of the new episode (as IsaacLab and rsl_rl expect), and
//! `terminated` / `truncated` say why the old one ended.

use rayon::prelude::*;

use crate::action::NUM_JOINTS;
use crate::commands::{Curriculum, CurriculumStats};
use crate::env::{EnvConfig, NUM_REWARD_TERMS, TransportEnv};
use crate::error::{EnvError, Result};

/// What one batched step returns, one entry per environment (row-major buffers).
#[derive(Debug, Clone, Default)]
pub struct BatchStep {
    /// Actor inputs, `n * actor_dim`.
    pub actor: Vec<f32>,
    /// Critic inputs, `n * critic_dim`.
    pub critic: Vec<f32>,
    /// Tactile maps, `n * tactile_dim` (empty when the tactile group is off).
    pub tactile: Vec<f32>,
    /// Total rewards.
    pub reward: Vec<f32>,
    /// Per-term rewards, `n * NUM_REWARD_TERMS` (the order of `RewardWeights::named`).
    pub terms: Vec<f32>,
    /// The episode failed.
    pub terminated: Vec<bool>,
    /// The episode hit its time limit.
    pub truncated: Vec<bool>,
}

/// `n` transport environments and the shared command curriculum.
pub struct BatchEnv {
    envs: Vec<TransportEnv>,
    curriculum: Curriculum,
    since_check: Vec<bool>,
    finished: Vec<(u32, f32, f32)>,
}

impl BatchEnv {
    /// `n` environments on the Go1; environment `i` is seeded with `seed` and `i`.
    pub fn new(config: EnvConfig, n: usize, seed: u64) -> Result<Self> {
        if n == 0 {
            return Err(EnvError::InvalidConfig {
                name: "n",
                value: 0.0,
                reason: "a batch needs at least one environment",
            });
        }
        let curriculum = Curriculum::new(config.commands.clone());
        let envs = (0..n)
            .into_par_iter()
            .map(|i| {
                let s = seed
                    ^ (i as u64)
                        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                        .wrapping_add(1);
                TransportEnv::new(config.clone(), s)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            envs,
            curriculum,
            since_check: vec![false; n],
            finished: Vec::new(),
        })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Always false (a batch holds at least one environment).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The environments.
    pub fn envs(&self) -> &[TransportEnv] {
        &self.envs
    }

    /// The command curriculum.
    pub fn curriculum(&self) -> &Curriculum {
        &self.curriculum
    }

    /// Actor input width.
    pub fn actor_dim(&self) -> usize {
        self.envs[0].actor_dim()
    }

    /// Critic input width.
    pub fn critic_dim(&self) -> usize {
        self.envs[0].critic_dim()
    }

    /// Tactile group width.
    pub fn tactile_dim(&self) -> usize {
        self.envs[0].tactile_dim()
    }

    /// A fresh output buffer of the right sizes.
    pub fn new_step(&self) -> BatchStep {
        let n = self.len();
        BatchStep {
            actor: vec![0.0; n * self.actor_dim()],
            critic: vec![0.0; n * self.critic_dim()],
            tactile: vec![0.0; n * self.tactile_dim()],
            reward: vec![0.0; n],
            terms: vec![0.0; n * NUM_REWARD_TERMS],
            terminated: vec![false; n],
            truncated: vec![false; n],
        }
    }

    /// Writes the current observations (after construction or a reset) into `out`.
    pub fn observe(&self, out: &mut BatchStep) -> Result<()> {
        self.check(out)?;
        let (a, c, t) = (self.actor_dim(), self.critic_dim(), self.tactile_dim());
        for (i, env) in self.envs.iter().enumerate() {
            env.write_actor(&mut out.actor[i * a..(i + 1) * a])?;
            env.write_critic(&mut out.critic[i * c..(i + 1) * c])?;
            if t > 0 {
                env.write_tactile(&mut out.tactile[i * t..(i + 1) * t])?;
            }
        }
        Ok(())
    }

    fn check(&self, out: &BatchStep) -> Result<()> {
        let n = self.len();
        let want = [
            ("actor buffer", out.actor.len(), n * self.actor_dim()),
            ("critic buffer", out.critic.len(), n * self.critic_dim()),
            ("tactile buffer", out.tactile.len(), n * self.tactile_dim()),
            ("reward buffer", out.reward.len(), n),
            ("terms buffer", out.terms.len(), n * NUM_REWARD_TERMS),
            ("terminated buffer", out.terminated.len(), n),
            ("truncated buffer", out.truncated.len(), n),
        ];
        for (what, got, expected) in want {
            if got != expected {
                return Err(EnvError::Size {
                    what,
                    expected,
                    got,
                });
            }
        }
        Ok(())
    }

    /// One policy step of every environment with `actions` (`n * 12`, row-major); finished
    /// environments are reset in place. Runs on the current rayon pool.
    pub fn step(&mut self, actions: &[f32], out: &mut BatchStep) -> Result<()> {
        let n = self.len();
        if actions.len() != n * NUM_JOINTS {
            return Err(EnvError::Size {
                what: "actions",
                expected: n * NUM_JOINTS,
                got: actions.len(),
            });
        }
        self.check(out)?;
        let (a, c, t) = (self.actor_dim(), self.critic_dim(), self.tactile_dim());
        let curriculum = &self.curriculum;
        let tactile_chunks: Vec<&mut [f32]> = if t > 0 {
            out.tactile.chunks_mut(t).collect()
        } else {
            (0..n).map(|_| &mut [][..]).collect()
        };
        let results: Vec<Result<Option<(u32, f32, f32)>>> = self
            .envs
            .par_iter_mut()
            .zip(actions.par_chunks(NUM_JOINTS))
            .zip(out.actor.par_chunks_mut(a))
            .zip(out.critic.par_chunks_mut(c))
            .zip(tactile_chunks.into_par_iter())
            .zip(out.terms.par_chunks_mut(NUM_REWARD_TERMS))
            .zip(out.reward.par_iter_mut())
            .zip(out.terminated.par_iter_mut())
            .zip(out.truncated.par_iter_mut())
            .map(
                |((((((((env, act), actor), critic), tactile), terms), reward), term), trunc)| {
                    let info = env.step(act)?;
                    *reward = info.reward;
                    terms.copy_from_slice(&info.terms);
                    *term = info.terminated;
                    *trunc = info.truncated;
                    let mut done = None;
                    if info.terminated || info.truncated {
                        let s = env.episode_stats();
                        done = Some((s.steps, s.lin_tracking_sum, s.ang_tracking_sum));
                        env.reset(Some(curriculum))?;
                    }
                    env.write_actor(actor)?;
                    env.write_critic(critic)?;
                    if !tactile.is_empty() {
                        env.write_tactile(tactile)?;
                    }
                    Ok(done)
                },
            )
            .collect();
        for (i, r) in results.into_iter().enumerate() {
            if let Some(stats) = r? {
                self.since_check[i] = true;
                self.finished.push(stats);
            }
        }
        self.update_curriculum();
        Ok(())
    }

    /// The curriculum check: once every environment has reset since the last check.
    fn update_curriculum(&mut self) {
        if !self.since_check.iter().all(|b| *b) || self.finished.is_empty() {
            return;
        }
        let k = self.finished.len() as f32;
        let cfg = self.envs[0].config();
        let max_steps = (cfg.episode_length_s / self.envs[0].policy_dt_s()).round();
        let stats = CurriculumStats {
            all_reset: true,
            mean_episode_steps: self.finished.iter().map(|f| f.0 as f32).sum::<f32>() / k,
            max_episode_steps: max_steps,
            episode_length_s: cfg.episode_length_s,
            lin_tracking_sum: self.finished.iter().map(|f| f.1).sum::<f32>() / k,
            ang_tracking_sum: self.finished.iter().map(|f| f.2).sum::<f32>() / k,
            weights: [cfg.rewards.track_lin_vel_xy, cfg.rewards.track_ang_vel_z],
        };
        self.curriculum.update(&stats);
        self.since_check.iter_mut().for_each(|b| *b = false);
        self.finished.clear();
    }
}
