//! Many environments stepped in parallel with rayon.
//!
//! Each environment owns its world and its random stream (seeded from the batch seed and its
//! index), and each is stepped by exactly one thread at a time, so the results are bit-identical
//! whatever the thread count. Finished environments are reset in place; the observation written
//! for them is the first one of the new episode (as IsaacLab and rsl_rl expect), and
//! `terminated` / `truncated` say why the old one ended.
//!
//! A world that goes non-finite (a blown-up simulation) is reset, reported as terminated with
//! [`Termination::NonFinite`] and counted ([`BatchEnv::non_finite_resets`]); it never aborts
//! a run of thousands of worlds. Stepping allocates nothing: results go straight into the
//! caller's buffers ([`BatchEnv::step_into`]).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::iter::Either;
use rayon::prelude::*;

use crate::action::NUM_JOINTS;
use crate::commands::{Curriculum, CurriculumGate, CurriculumStats};
use crate::env::{EnvConfig, NUM_REWARD_TERMS, Termination, TransportEnv};
use crate::error::{EnvError, Result, check_size as size};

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

impl BatchStep {
    /// The buffers as the borrowed form [`BatchEnv::step_into`] writes.
    pub fn as_out(&mut self) -> StepOut<'_> {
        StepOut {
            actor: &mut self.actor,
            critic: &mut self.critic,
            tactile: &mut self.tactile,
            reward: &mut self.reward,
            terms: &mut self.terms,
            terminated: &mut self.terminated,
            truncated: &mut self.truncated,
        }
    }
}

/// Borrowed output buffers of one batched step (a trainer's own buffers, row-major).
#[derive(Debug)]
pub struct StepOut<'a> {
    /// Actor inputs, `n * actor_dim`.
    pub actor: &'a mut [f32],
    /// Critic inputs, `n * critic_dim`.
    pub critic: &'a mut [f32],
    /// Tactile maps, `n * tactile_dim` (empty when the tactile group is off).
    pub tactile: &'a mut [f32],
    /// Total rewards, `n`.
    pub reward: &'a mut [f32],
    /// Per-term rewards, `n * NUM_REWARD_TERMS`.
    pub terms: &'a mut [f32],
    /// The episode failed, `n`.
    pub terminated: &'a mut [bool],
    /// The episode hit its time limit, `n`.
    pub truncated: &'a mut [bool],
}

/// How an episode that just ended went (one per finished episode, for logs and the curriculum).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EpisodeEnd {
    /// Policy steps the episode counted (from its start step: see
    /// [`BatchEnv::reset_all`] with random lengths).
    pub steps: u32,
    /// Episode sum of the weighted linear tracking reward.
    pub lin_tracking_sum: f32,
    /// Episode sum of the weighted angular tracking reward.
    pub ang_tracking_sum: f32,
    /// Why it failed; `None`: it timed out.
    pub termination: Option<Termination>,
}

/// `n` transport environments and the shared command curriculum.
pub struct BatchEnv {
    envs: Vec<TransportEnv>,
    curriculum: Curriculum,
    /// Per environment: the episode that ended in the last step (scratch, reused).
    ended: Vec<Option<EpisodeEnd>>,
    /// Per environment: its latest finished episode since the last curriculum check.
    latest: Vec<Option<EpisodeEnd>>,
    /// Every episode finished since the last curriculum check (the strict gate).
    finished: Vec<EpisodeEnd>,
    /// Episodes finished since the last [`BatchEnv::drain_episode_ends`].
    log: Vec<EpisodeEnd>,
    non_finite: u64,
    seed: u64,
    /// The last observations of the episodes that ended in the last step, before their reset
    /// (`n * actor_dim`, ...; empty unless [`BatchEnv::set_keep_final_observations`]).
    final_obs: FinalBuffers,
}

/// The buffers of [`BatchEnv::final_observations`].
#[derive(Debug, Clone, Default)]
struct FinalBuffers {
    actor: Vec<f32>,
    critic: Vec<f32>,
    tactile: Vec<f32>,
}

/// The last observations of the episodes that ended in the last step, written before their
/// worlds were reset (row-major, one row per environment; rows of environments whose episode
/// did not end hold an older episode's values, see [`BatchEnv::step_ends`]).
#[derive(Debug, Clone, Copy)]
pub struct FinalObservations<'a> {
    /// Actor inputs, `n * actor_dim`.
    pub actor: &'a [f32],
    /// Critic inputs, `n * critic_dim`.
    pub critic: &'a [f32],
    /// Tactile maps, `n * tactile_dim` (empty when the tactile group is off).
    pub tactile: &'a [f32],
}

fn env_seed(seed: u64, i: usize) -> u64 {
    seed ^ (i as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(1)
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
            .map(|i| TransportEnv::new(config.clone(), env_seed(seed, i)))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            envs,
            curriculum,
            ended: vec![None; n],
            latest: vec![None; n],
            finished: Vec::with_capacity(4 * n),
            log: Vec::with_capacity(4 * n),
            non_finite: 0,
            seed,
            final_obs: FinalBuffers::default(),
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

    /// Mutable access to the environments (scripted scenes, evaluation protocols).
    pub fn envs_mut(&mut self) -> &mut [TransportEnv] {
        &mut self.envs
    }

    /// The command curriculum.
    pub fn curriculum(&self) -> &Curriculum {
        &self.curriculum
    }

    /// Replaces the curriculum's state (a resumed run) and hands it to every environment
    /// for its next command draw.
    pub fn set_curriculum(&mut self, curriculum: Curriculum) {
        self.curriculum = curriculum;
        let c = &self.curriculum;
        self.envs.par_iter_mut().for_each(|e| e.apply_curriculum(c));
    }

    /// Keeps (or stops keeping) the last observation of every episode that ends, written
    /// before its world is reset: what an off-policy learner stores as the next observation of
    /// a transition that ended, and what Gymnasium's same-step autoreset reports as
    /// `final_obs`. Off by default (it costs a second observation write for each ended
    /// episode); turning it on allocates the buffers once.
    pub fn set_keep_final_observations(&mut self, keep: bool) {
        let n = self.len();
        let (a, c, t) = if keep {
            (self.actor_dim(), self.critic_dim(), self.tactile_dim())
        } else {
            (0, 0, 0)
        };
        self.final_obs.actor.resize(n * a, 0.0);
        self.final_obs.critic.resize(n * c, 0.0);
        self.final_obs.tactile.resize(n * t, 0.0);
    }

    /// The last observations of the episodes that ended in the last step (valid in the rows
    /// where [`BatchEnv::step_ends`] is `Some`); `None` unless
    /// [`BatchEnv::set_keep_final_observations`] is on.
    pub fn final_observations(&self) -> Option<FinalObservations<'_>> {
        // `set_keep_final_observations` sizes the buffers to the batch or empties them.
        (!self.final_obs.actor.is_empty()).then_some(FinalObservations {
            actor: &self.final_obs.actor,
            critic: &self.final_obs.critic,
            tactile: &self.final_obs.tactile,
        })
    }

    /// Per environment, the episode that ended in the last step (its length, tracking sums
    /// and cause), `None` where the episode goes on.
    pub fn step_ends(&self) -> &[Option<EpisodeEnd>] {
        &self.ended
    }

    /// Worlds reset because they went non-finite, since construction.
    pub fn non_finite_resets(&self) -> u64 {
        self.non_finite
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
        self.observe_into(&mut out.actor, &mut out.critic, &mut out.tactile)
    }

    /// Writes the current observations into the given buffers (`n * actor_dim`,
    /// `n * critic_dim`, `n * tactile_dim`).
    pub fn observe_into(
        &self,
        actor: &mut [f32],
        critic: &mut [f32],
        tactile: &mut [f32],
    ) -> Result<()> {
        let n = self.len();
        let (a, c, t) = (self.actor_dim(), self.critic_dim(), self.tactile_dim());
        size("actor buffer", n * a, actor.len())?;
        size("critic buffer", n * c, critic.len())?;
        size("tactile buffer", n * t, tactile.len())?;
        for (i, env) in self.envs.iter().enumerate() {
            env.write_actor(&mut actor[i * a..(i + 1) * a])?;
            env.write_critic(&mut critic[i * c..(i + 1) * c])?;
            if t > 0 {
                env.write_tactile(&mut tactile[i * t..(i + 1) * t])?;
            }
        }
        Ok(())
    }

    /// Resets every world (a new training run or evaluation). With `random_lengths`, each
    /// episode then starts at a random step of its length (drawn from a stream of the batch
    /// seed and the environment's index), as the authors' `init_at_random_ep_len`.
    pub fn reset_all(&mut self, random_lengths: bool) -> Result<()> {
        let c = &self.curriculum;
        let seed = self.seed;
        self.envs
            .par_iter_mut()
            .enumerate()
            .try_for_each(|(i, env)| -> Result<()> {
                env.reset(Some(c))?;
                if random_lengths {
                    let max = env.max_episode_steps().max(1);
                    let mut rng = ChaCha8Rng::seed_from_u64(env_seed(seed ^ 0x5EED_1E57, i));
                    env.set_episode_step(rng.random_range(0..max));
                }
                Ok(())
            })?;
        self.latest.iter_mut().for_each(|l| *l = None);
        self.finished.clear();
        Ok(())
    }

    /// One policy step of every environment with `actions` (`n * 12`, row-major); finished
    /// environments are reset in place. Runs on the current rayon pool.
    pub fn step(&mut self, actions: &[f32], out: &mut BatchStep) -> Result<()> {
        self.step_into(actions, out.as_out())
    }

    /// [`BatchEnv::step`] into borrowed buffers (a trainer's rollout storage); allocates
    /// nothing.
    pub fn step_into(&mut self, actions: &[f32], out: StepOut<'_>) -> Result<()> {
        let n = self.len();
        size("actions", n * NUM_JOINTS, actions.len())?;
        let (a, c, t) = (self.actor_dim(), self.critic_dim(), self.tactile_dim());
        size("actor buffer", n * a, out.actor.len())?;
        size("critic buffer", n * c, out.critic.len())?;
        size("tactile buffer", n * t, out.tactile.len())?;
        size("reward buffer", n, out.reward.len())?;
        size("terms buffer", n * NUM_REWARD_TERMS, out.terms.len())?;
        size("terminated buffer", n, out.terminated.len())?;
        size("truncated buffer", n, out.truncated.len())?;
        let curriculum = &self.curriculum;
        // Without the tactile group every world gets an empty tactile slice.
        let tactile = par_rows_or_empty(out.tactile, t, n);
        // The final observations, when kept, go into three more row-chunked buffers.
        let keep = !self.final_obs.actor.is_empty();
        let fin = &mut self.final_obs;
        let finals = if keep {
            Either::Left(
                fin.actor
                    .par_chunks_mut(a)
                    .zip(fin.critic.par_chunks_mut(c))
                    .zip(par_rows_or_empty(&mut fin.tactile, t, n))
                    .map(|((a, c), t)| Some((a, c, t))),
            )
        } else {
            Either::Right((0..n).into_par_iter().map(|_| None))
        };
        self.envs
            .par_iter_mut()
            .zip(actions.par_chunks(NUM_JOINTS))
            .zip(out.actor.par_chunks_mut(a))
            .zip(out.critic.par_chunks_mut(c))
            .zip(tactile)
            .zip(out.terms.par_chunks_mut(NUM_REWARD_TERMS))
            .zip(out.reward.par_iter_mut())
            .zip(out.terminated.par_iter_mut())
            .zip(out.truncated.par_iter_mut())
            .zip(self.ended.par_iter_mut())
            .zip(finals)
            .try_for_each(
                |(
                    (
                        (
                            (((((((env, act), actor), critic), tactile), terms), reward), term),
                            trunc,
                        ),
                        ended,
                    ),
                    last,
                )| {
                    let o = OneOut {
                        actor,
                        critic,
                        tactile,
                        terms,
                        reward,
                        terminated: term,
                        truncated: trunc,
                        ended,
                        last,
                    };
                    step_one(env, act, curriculum, o)
                },
            )?;
        for (i, e) in self.ended.iter().enumerate() {
            if let Some(end) = *e {
                if end.termination == Some(Termination::NonFinite) {
                    self.non_finite += 1;
                }
                self.latest[i] = Some(end);
                if self.curriculum.config.gate == CurriculumGate::AllEpisodes {
                    self.finished.push(end);
                }
                self.log.push(end);
            }
        }
        self.update_curriculum();
        Ok(())
    }

    /// Moves the episodes finished since the last call into `out` (appended), for logging.
    pub fn drain_episode_ends(&mut self, out: &mut Vec<EpisodeEnd>) {
        out.append(&mut self.log);
    }

    /// The curriculum check: once every environment has finished an episode since the last
    /// check (the gate decides which episodes are averaged).
    fn update_curriculum(&mut self) {
        if !self.latest.iter().all(Option::is_some) {
            return;
        }
        let (k, steps, lin, ang) = match self.curriculum.config.gate {
            CurriculumGate::LatestEpisode => sums(self.latest.iter().flatten()),
            CurriculumGate::AllEpisodes => sums(self.finished.iter()),
        };
        let cfg = self.envs[0].config();
        let stats = CurriculumStats {
            all_reset: true,
            mean_episode_steps: steps / k,
            max_episode_steps: self.envs[0].max_episode_steps() as f32,
            episode_length_s: cfg.episode_length_s,
            lin_tracking_sum: lin / k,
            ang_tracking_sum: ang / k,
            weights: [cfg.rewards.track_lin_vel_xy, cfg.rewards.track_ang_vel_z],
        };
        self.curriculum.update(&stats);
        self.latest.iter_mut().for_each(|l| *l = None);
        self.finished.clear();
    }
}

/// Count, and sums of length (steps) and of the two tracking sums, over `ends`.
fn sums<'a>(ends: impl Iterator<Item = &'a EpisodeEnd>) -> (f32, f32, f32, f32) {
    ends.fold((0.0, 0.0, 0.0, 0.0), |acc, e| {
        (
            acc.0 + 1.0,
            acc.1 + e.steps as f32,
            acc.2 + e.lin_tracking_sum,
            acc.3 + e.ang_tracking_sum,
        )
    })
}

/// One environment's slices of a batched step.
struct OneOut<'a> {
    actor: &'a mut [f32],
    critic: &'a mut [f32],
    tactile: &'a mut [f32],
    terms: &'a mut [f32],
    reward: &'a mut f32,
    terminated: &'a mut bool,
    truncated: &'a mut bool,
    ended: &'a mut Option<EpisodeEnd>,
    /// Where the ended episode's last observation goes (actor, critic, tactile), when kept.
    last: Option<FinalRow<'a>>,
}

/// One environment's rows of the final-observation buffers.
type FinalRow<'a> = (&'a mut [f32], &'a mut [f32], &'a mut [f32]);

/// `buf` in rows of `width`, or `n` empty rows when `width` is 0 (a group that is off).
fn par_rows_or_empty(
    buf: &mut [f32],
    width: usize,
    n: usize,
) -> impl IndexedParallelIterator<Item = &mut [f32]> {
    if width > 0 {
        Either::Left(buf.par_chunks_mut(width))
    } else {
        Either::Right((0..n).into_par_iter().map(|_| &mut [][..]))
    }
}

/// Steps one environment, resets it when its episode ended (or its world blew up), and writes
/// its next observation.
fn step_one(
    env: &mut TransportEnv,
    action: &[f32],
    curriculum: &Curriculum,
    o: OneOut<'_>,
) -> Result<()> {
    match env.step(action) {
        Ok(info) => {
            *o.reward = info.reward;
            o.terms.copy_from_slice(&info.terms);
            *o.terminated = info.terminated;
            *o.truncated = info.truncated;
            *o.ended = (info.terminated || info.truncated).then(|| {
                let s = env.episode_stats();
                EpisodeEnd {
                    steps: s.steps,
                    lin_tracking_sum: s.lin_tracking_sum,
                    ang_tracking_sum: s.ang_tracking_sum,
                    termination: info.termination,
                }
            });
        }
        Err(EnvError::NonFinite { .. }) => {
            let s = env.episode_stats();
            *o.reward = 0.0;
            o.terms.fill(0.0);
            *o.terminated = true;
            *o.truncated = false;
            *o.ended = Some(EpisodeEnd {
                steps: s.steps,
                lin_tracking_sum: s.lin_tracking_sum,
                ang_tracking_sum: s.ang_tracking_sum,
                termination: Some(Termination::NonFinite),
            });
        }
        Err(e) => return Err(e),
    }
    if let (Some(_), Some((actor, critic, tactile))) = (o.ended.as_ref(), o.last) {
        // (A world that went non-finite writes what its observation history holds.)
        env.write_actor(actor)?;
        env.write_critic(critic)?;
        if !tactile.is_empty() {
            env.write_tactile(tactile)?;
        }
    }
    match o.ended {
        Some(EpisodeEnd {
            termination: Some(Termination::NonFinite),
            ..
        }) => env.recover(Some(curriculum))?,
        Some(_) => env.reset(Some(curriculum))?,
        None => {}
    }
    env.write_actor(o.actor)?;
    env.write_critic(o.critic)?;
    if !o.tactile.is_empty() {
        env.write_tactile(o.tactile)?;
    }
    Ok(())
}
