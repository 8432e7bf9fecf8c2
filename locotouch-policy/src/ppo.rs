//! PPO as rsl_rl does it: GAE with bootstrapping on time-outs, clipped surrogate, clipped value
//! loss, entropy bonus, epochs of shuffled mini-batches, a learning rate adapted to a KL target
//! and global gradient-norm clipping. The pieces are pure functions on slices.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::actor_critic::ActorCritic;
use crate::distributions::{GaussianHead, kl_divergence};
use crate::error::{PolicyError, Result, check_len};
use crate::mlp::{Mlp, MlpCache};
use crate::optim::{Adam, AdamConfig};
use crate::param::Module;
use crate::symmetry::{Mirror, SymmetryConfig};
use crate::tensor::Par;

/// How the learning rate moves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LrSchedule {
    /// Constant.
    Fixed,
    /// rsl_rl's rule: divide by 1.5 when KL > 2 target, multiply by 1.5 when KL < target / 2,
    /// within [1e-5, 1e-2].
    Adaptive {
        /// The KL target. Default 0.01.
        kl_target: f32,
    },
}

/// PPO hyper-parameters; defaults are the LocoTouch teacher's (rsl_rl).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Ratio clip epsilon (also the value clip). Default 0.2.
    pub clip: f32,
    /// Value-loss coefficient. Default 1.0.
    pub value_coef: f32,
    /// Clip the value loss around the old values. Default true.
    pub clipped_value_loss: bool,
    /// Entropy coefficient. Default 0.01.
    pub entropy_coef: f32,
    /// Passes over each rollout. Default 5.
    pub epochs: usize,
    /// Mini-batches per pass. Default 4.
    pub minibatches: usize,
    /// Steps per environment per iteration. Default 24.
    pub steps_per_env: usize,
    /// Initial learning rate. Default 1e-3.
    pub learning_rate: f32,
    /// Learning-rate schedule. Default adaptive, KL target 0.01.
    pub schedule: LrSchedule,
    /// Discount. Default 0.99.
    pub gamma: f32,
    /// GAE lambda. Default 0.95.
    pub lambda: f32,
    /// Global gradient-norm bound. Default 1.0.
    pub max_grad_norm: f32,
    /// Normalise advantages over the whole rollout. Default true.
    pub normalize_advantages: bool,
    /// Left-right symmetry (augmentation, mirror loss): off by default. Either needs the task's
    /// [`Mirror`], given with [`Ppo::set_mirror`].
    pub symmetry: SymmetryConfig,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            clip: 0.2,
            value_coef: 1.0,
            clipped_value_loss: true,
            entropy_coef: 0.01,
            epochs: 5,
            minibatches: 4,
            steps_per_env: 24,
            learning_rate: 1e-3,
            schedule: LrSchedule::Adaptive { kl_target: 0.01 },
            gamma: 0.99,
            lambda: 0.95,
            max_grad_norm: 1.0,
            normalize_advantages: true,
            symmetry: SymmetryConfig::default(),
        }
    }
}

impl PpoConfig {
    /// The Pendulum-v1 recipe (with rewards scaled by 0.1 in training): 128 steps per env,
    /// 10 epochs of 4 mini-batches, gamma 0.95, no entropy bonus, unclipped value loss with
    /// coefficient 0.5, adaptive learning rate from 1e-3 (KL target 0.01).
    pub fn pendulum() -> Self {
        Self {
            steps_per_env: 128,
            epochs: 10,
            minibatches: 4,
            gamma: 0.95,
            lambda: 0.95,
            entropy_coef: 0.0,
            value_coef: 0.5,
            clipped_value_loss: false,
            learning_rate: 1e-3,
            schedule: LrSchedule::Adaptive { kl_target: 0.01 },
            max_grad_norm: 1.0,
            ..Self::default()
        }
    }

    /// Checks the ranges.
    pub fn validated(self) -> Result<Self> {
        let bad = |name, value: f64, reason| {
            Err(PolicyError::InvalidConfig {
                name,
                value,
                reason,
            })
        };
        if self.clip.is_nan() || self.clip <= 0.0 {
            return bad("clip", f64::from(self.clip), "must be > 0");
        }
        if self.epochs == 0 || self.minibatches == 0 || self.steps_per_env == 0 {
            return bad("epochs/minibatches/steps_per_env", 0.0, "must be >= 1");
        }
        if self.learning_rate.is_nan() || self.learning_rate <= 0.0 {
            return bad(
                "learning_rate",
                f64::from(self.learning_rate),
                "must be > 0",
            );
        }
        if !(0.0..=1.0).contains(&self.gamma) || !(0.0..=1.0).contains(&self.lambda) {
            return bad(
                "gamma/lambda",
                f64::from(self.gamma.min(self.lambda)),
                "must be in [0, 1]",
            );
        }
        if self.max_grad_norm.is_nan() || self.max_grad_norm <= 0.0 {
            return bad(
                "max_grad_norm",
                f64::from(self.max_grad_norm),
                "must be > 0",
            );
        }
        self.symmetry.validated()?;
        Ok(self)
    }
}

/// Generalised advantage estimation over a `[steps, envs]` rollout (row-major, step-major).
///
/// Follows rsl_rl: a time-out bootstraps by adding `gamma * value` to that step's reward, and
/// every episode end (terminal or time-out) stops the recursion. `last_values` are the values
/// of the observations after the last step. Writes advantages and returns (`A + V`).
#[allow(clippy::too_many_arguments)]
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    dones: &[bool],
    time_outs: &[bool],
    last_values: &[f32],
    gamma: f32,
    lambda: f32,
    advantages: &mut [f32],
    returns: &mut [f32],
) {
    let envs = last_values.len();
    let steps = rewards.len() / envs.max(1);
    let mut next_adv = vec![0.0f32; envs];
    for t in (0..steps).rev() {
        for e in 0..envs {
            let i = t * envs + e;
            let next_value = if t + 1 == steps {
                last_values[e]
            } else {
                values[i + envs]
            };
            let not_done = if dones[i] { 0.0 } else { 1.0 };
            let reward = rewards[i] + if time_outs[i] { gamma * values[i] } else { 0.0 };
            let delta = reward + gamma * next_value * not_done - values[i];
            next_adv[e] = delta + gamma * lambda * not_done * next_adv[e];
            advantages[i] = next_adv[e];
            returns[i] = next_adv[e] + values[i];
        }
    }
}

/// Normalises `x` to zero mean and unit standard deviation (population std + 1e-8).
pub fn normalize(x: &mut [f32]) {
    let n = x.len().max(1) as f64;
    let mean = x.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let var = x
        .iter()
        .map(|&v| (f64::from(v) - mean).powi(2))
        .sum::<f64>()
        / n;
    let std = var.sqrt() + 1e-8;
    x.iter_mut()
        .for_each(|v| *v = ((f64::from(*v) - mean) / std) as f32);
}

/// The clipped surrogate loss `mean(max(-A r, -A clip(r, 1 - eps, 1 + eps)))` with
/// `r = exp(logp - logp_old)`, and its gradient with respect to each `logp` (written to
/// `dlogp`, already divided by the batch size).
pub fn surrogate_loss(
    logp: &[f32],
    logp_old: &[f32],
    advantages: &[f32],
    clip: f32,
    dlogp: &mut [f32],
) -> f32 {
    let n = logp.len() as f32;
    let mut loss = 0.0f64;
    for i in 0..logp.len() {
        let r = (logp[i] - logp_old[i]).exp();
        let a = advantages[i];
        let unclipped = -a * r;
        let clipped = -a * r.clamp(1.0 - clip, 1.0 + clip);
        if unclipped >= clipped {
            loss += f64::from(unclipped);
            dlogp[i] = -a * r / n;
        } else {
            loss += f64::from(clipped);
            dlogp[i] = 0.0;
        }
    }
    (loss / f64::from(n)) as f32
}

/// The value loss: `mean(max((v - R)^2, (v_clip - R)^2))` with
/// `v_clip = v_old + clip(v - v_old, -eps, eps)` when `clipped`, else `mean((v - R)^2)`; its
/// gradient with respect to each `v` goes to `dv` (divided by the batch size).
pub fn value_loss(
    values: &[f32],
    values_old: &[f32],
    returns: &[f32],
    clip: f32,
    clipped: bool,
    dv: &mut [f32],
) -> f32 {
    let n = values.len() as f32;
    let mut loss = 0.0f64;
    for i in 0..values.len() {
        let (v, r) = (values[i], returns[i]);
        let plain = (v - r) * (v - r);
        if !clipped {
            loss += f64::from(plain);
            dv[i] = 2.0 * (v - r) / n;
            continue;
        }
        let delta = v - values_old[i];
        let vc = values_old[i] + delta.clamp(-clip, clip);
        let cl = (vc - r) * (vc - r);
        if plain >= cl {
            loss += f64::from(plain);
            dv[i] = 2.0 * (v - r) / n;
        } else {
            loss += f64::from(cl);
            dv[i] = if delta.abs() < clip {
                2.0 * (vc - r) / n
            } else {
                0.0
            };
        }
    }
    (loss / f64::from(n)) as f32
}

/// rsl_rl's adaptive learning-rate rule.
pub fn adapt_learning_rate(lr: f32, kl: f32, kl_target: f32) -> f32 {
    if kl > 2.0 * kl_target {
        (lr / 1.5).max(1e-5)
    } else if kl < 0.5 * kl_target && kl > 0.0 {
        (lr * 1.5).min(1e-2)
    } else {
        lr
    }
}

/// One iteration's rollout, `[steps, envs, ...]`.
#[derive(Debug, Clone, Default)]
pub struct Rollout {
    /// Steps per environment.
    pub steps: usize,
    /// Environments.
    pub envs: usize,
    /// Actor observations.
    pub obs: Vec<f32>,
    /// Critic observations.
    pub critic_obs: Vec<f32>,
    /// Sampled actions.
    pub actions: Vec<f32>,
    /// Rewards.
    pub rewards: Vec<f32>,
    /// Episode ends (terminal or time-out).
    pub dones: Vec<bool>,
    /// Time-outs.
    pub time_outs: Vec<bool>,
    /// Critic values at collection.
    pub values: Vec<f32>,
    /// Log-probabilities of the actions at collection.
    pub log_probs: Vec<f32>,
    /// Action means at collection.
    pub means: Vec<f32>,
    /// Log standard deviation at collection.
    pub log_std: Vec<f32>,
    /// Advantages (after [`Ppo::compute_returns`]).
    pub advantages: Vec<f32>,
    /// Returns.
    pub returns: Vec<f32>,
    /// Critic values of the observations after the last step `[envs]`: what GAE bootstraps
    /// from ([`Ppo::learn`] reads them here).
    pub last_values: Vec<f32>,
}

impl Rollout {
    /// Bytes its buffers hold (each vector's length times its element's size).
    pub fn bytes(&self) -> usize {
        let floats = [
            &self.obs,
            &self.critic_obs,
            &self.actions,
            &self.rewards,
            &self.values,
            &self.log_probs,
            &self.means,
            &self.log_std,
            &self.advantages,
            &self.returns,
            &self.last_values,
        ]
        .iter()
        .map(|v| v.len())
        .sum::<usize>();
        floats * std::mem::size_of::<f32>() + self.dones.len() + self.time_outs.len()
    }

    /// The rollouts of several batches of environments collected over the same steps with the
    /// same policy, as one rollout of all their environments (in `parts`' order): what a
    /// distributed run's learner trains on, the same data an in-process run of that many
    /// environments would hold. Advantages and returns are left empty ([`Ppo::learn`] computes
    /// them over the whole batch). Parts of different lengths or widths, or collected with
    /// another action noise (another policy), are an error.
    pub fn concat_envs(parts: &[Rollout]) -> Result<Rollout> {
        let Some(first) = parts.first() else {
            return Err(PolicyError::InvalidConfig {
                name: "rollout parts",
                value: 0.0,
                reason: "at least one rollout is needed",
            });
        };
        let steps = first.steps;
        let per_env = |v: &Vec<f32>, r: &Rollout| v.len() / (r.steps * r.envs).max(1);
        let (od, cd, ad) = (
            per_env(&first.obs, first),
            per_env(&first.critic_obs, first),
            per_env(&first.actions, first),
        );
        for (k, r) in parts.iter().enumerate() {
            let n = r.steps * r.envs;
            let what = |field: &str| format!("rollout part {k}: {field}");
            if r.steps != steps {
                return Err(PolicyError::Shape {
                    what: what("steps"),
                    expected: steps,
                    got: r.steps,
                });
            }
            check_len(&what("obs"), n * od, r.obs.len())?;
            check_len(&what("critic_obs"), n * cd, r.critic_obs.len())?;
            check_len(&what("actions"), n * ad, r.actions.len())?;
            check_len(&what("means"), n * ad, r.means.len())?;
            for (name, v) in [
                ("rewards", &r.rewards),
                ("values", &r.values),
                ("log_probs", &r.log_probs),
            ] {
                check_len(&what(name), n, v.len())?;
            }
            check_len(&what("dones"), n, r.dones.len())?;
            check_len(&what("time_outs"), n, r.time_outs.len())?;
            check_len(&what("last_values"), r.envs, r.last_values.len())?;
            if r.log_std != first.log_std {
                return Err(PolicyError::InvalidConfig {
                    name: "rollout parts' log_std",
                    value: k as f64,
                    reason: "every part must be collected with the same policy",
                });
            }
        }
        let envs: usize = parts.iter().map(|r| r.envs).sum();
        let mut out = Rollout {
            steps,
            envs,
            log_std: first.log_std.clone(),
            ..Rollout::default()
        };
        fn gather<T: Copy>(parts: &[Rollout], field: fn(&Rollout) -> &[T], width: usize) -> Vec<T> {
            let steps = parts[0].steps;
            let mut out = Vec::with_capacity(parts.iter().map(|r| field(r).len()).sum());
            for t in 0..steps {
                for r in parts {
                    let row = r.envs * width;
                    out.extend_from_slice(&field(r)[t * row..(t + 1) * row]);
                }
            }
            out
        }
        out.obs = gather(parts, |r| &r.obs, od);
        out.critic_obs = gather(parts, |r| &r.critic_obs, cd);
        out.actions = gather(parts, |r| &r.actions, ad);
        out.means = gather(parts, |r| &r.means, ad);
        out.rewards = gather(parts, |r| &r.rewards, 1);
        out.values = gather(parts, |r| &r.values, 1);
        out.log_probs = gather(parts, |r| &r.log_probs, 1);
        out.dones = gather(parts, |r| &r.dones, 1);
        out.time_outs = gather(parts, |r| &r.time_outs, 1);
        out.last_values = parts
            .iter()
            .flat_map(|r| r.last_values.iter().copied())
            .collect();
        Ok(out)
    }
}

/// The random stream of an iteration's update (mini-batch shuffling) for the iteration's
/// `seed`: stream 1 of the seed, where the collection samples its actions from stream 0
/// (`ChaCha8Rng::seed_from_u64(seed)`). Apart, a learner shuffles what an in-process run
/// would, wherever the rollout was collected.
pub fn update_rng(seed: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(1);
    rng
}

/// Figures of one PPO update.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateStats {
    /// Mean value loss.
    pub value_loss: f32,
    /// Mean surrogate loss.
    pub surrogate_loss: f32,
    /// Mean entropy.
    pub entropy: f32,
    /// Mean KL between the collecting and the updated policy (per mini-batch, before its step).
    pub kl: f32,
    /// Learning rate after the update.
    pub learning_rate: f32,
    /// Mean gradient norm before clipping.
    pub grad_norm: f32,
    /// Mean squared mirror error of the actor's mean actions (its mean on the mirrored
    /// observations against the mirror of its mean on the originals), per action entry; 0
    /// without symmetry.
    pub mirror_loss: f32,
}

/// The PPO algorithm around an [`ActorCritic`].
#[derive(Debug, Clone)]
pub struct Ppo {
    /// Hyper-parameters.
    pub config: PpoConfig,
    /// The networks.
    pub policy: ActorCritic,
    /// The optimiser (its learning rate is the current one).
    pub optimizer: Adam,
    mirror: Option<Mirror>,
    scratch: Scratch,
}

/// Buffers of the update, reused across mini-batches so that a steady size allocates nothing.
#[derive(Debug, Clone, Default)]
struct Scratch {
    idx: Vec<usize>,
    actor: ActorScratch,
    critic: CriticScratch,
}

/// The actor's side of a mini-batch: its gathered rows and gradients.
#[derive(Debug, Clone, Default)]
struct ActorScratch {
    obs: Vec<f32>,
    actions: Vec<f32>,
    logp_old: Vec<f32>,
    adv: Vec<f32>,
    mu_old: Vec<f32>,
    logp: Vec<f32>,
    dlogp: Vec<f32>,
    dmean: Vec<f32>,
    /// The mirror of the original rows' means (the mirror loss's target).
    mirror_target: Vec<f32>,
}

/// The critic's side of a mini-batch.
#[derive(Debug, Clone, Default)]
struct CriticScratch {
    obs: Vec<f32>,
    ret: Vec<f32>,
    v_old: Vec<f32>,
    dv: Vec<f32>,
}

/// What the actor's side of a mini-batch reports.
struct ActorStats {
    surrogate_loss: f32,
    entropy: f32,
    kl: f32,
    mirror_loss: f32,
}

/// The threads each network gets when the actor's and the critic's sides of a mini-batch run
/// side by side (`None`: one after the other, on `par`). They share no state, so either way
/// gives the same bits; side by side, each runs on its own thread, the batch-level
/// parallelism whole networks have rather than the row blocks of one.
fn side_by_side(par: Par) -> Option<Par> {
    match par.degree() {
        0 | 1 => None,
        2 | 3 => Some(Par::Seq),
        n => Some(Par::rayon(n / 2)),
    }
}

impl Ppo {
    /// PPO over `policy` with Adam at the configured learning rate.
    pub fn new(config: PpoConfig, policy: ActorCritic) -> Result<Self> {
        let config = config.validated()?;
        let optimizer = Adam::new(
            AdamConfig {
                learning_rate: config.learning_rate,
                ..AdamConfig::default()
            },
            &policy,
        );
        Ok(Self {
            config,
            policy,
            optimizer,
            mirror: None,
            scratch: Scratch::default(),
        })
    }

    /// Gives the update the task's left-right mirror, which [`PpoConfig::symmetry`] uses;
    /// its widths must be the networks' (actor inputs, critic inputs, actions).
    pub fn set_mirror(&mut self, mirror: Mirror) -> Result<()> {
        let mirror = mirror.validated(
            self.policy.actor.inputs(),
            self.policy.critic.inputs(),
            self.policy.head.actions(),
        )?;
        self.mirror = Some(mirror);
        Ok(())
    }

    /// The mirror given with [`Ppo::set_mirror`].
    pub fn mirror(&self) -> Option<&Mirror> {
        self.mirror.as_ref()
    }

    /// Fills advantages and returns of `rollout` from `last_values`.
    pub fn compute_returns(&self, rollout: &mut Rollout, last_values: &[f32]) {
        let n = rollout.rewards.len();
        rollout.advantages.resize(n, 0.0);
        rollout.returns.resize(n, 0.0);
        gae(
            &rollout.rewards,
            &rollout.values,
            &rollout.dones,
            &rollout.time_outs,
            last_values,
            self.config.gamma,
            self.config.lambda,
            &mut rollout.advantages,
            &mut rollout.returns,
        );
        if self.config.normalize_advantages {
            normalize(&mut rollout.advantages);
        }
    }

    /// The iteration's learning: advantages and returns over the whole `rollout` (from its
    /// [`Rollout::last_values`]), then [`Ppo::update`] shuffled by `rng`.
    pub fn learn(
        &mut self,
        rollout: &mut Rollout,
        rng: &mut impl Rng,
        par: Par,
    ) -> Result<UpdateStats> {
        check_len(
            "rollout last_values",
            rollout.envs,
            rollout.last_values.len(),
        )?;
        let last_values = std::mem::take(&mut rollout.last_values);
        self.compute_returns(rollout, &last_values);
        rollout.last_values = last_values;
        self.update(rollout, rng, par)
    }

    /// Epochs of shuffled mini-batch updates over `rollout`.
    pub fn update(
        &mut self,
        rollout: &Rollout,
        rng: &mut impl Rng,
        par: Par,
    ) -> Result<UpdateStats> {
        if self.config.symmetry.enabled() && self.mirror.is_none() {
            return Err(PolicyError::InvalidConfig {
                name: "symmetry",
                value: f64::from(self.config.symmetry.mirror_loss_coef),
                reason: "augmentation or a mirror loss needs the task's mirror (Ppo::set_mirror)",
            });
        }
        let total = rollout.steps * rollout.envs;
        let mb = (total / self.config.minibatches).max(1);
        let mut stats = UpdateStats::default();
        let mut count = 0usize;
        let mut s = std::mem::take(&mut self.scratch);
        let mut idx = std::mem::take(&mut s.idx);
        idx.clear();
        idx.extend(0..total);
        for _ in 0..self.config.epochs {
            idx.shuffle(rng);
            for chunk in idx.chunks(mb).take(self.config.minibatches) {
                let st = self.minibatch(&mut s, rollout, chunk, par)?;
                stats.value_loss += st.value_loss;
                stats.surrogate_loss += st.surrogate_loss;
                stats.entropy += st.entropy;
                stats.kl += st.kl;
                stats.grad_norm += st.grad_norm;
                stats.mirror_loss += st.mirror_loss;
                count += 1;
            }
        }
        s.idx = idx;
        self.scratch = s;
        let k = count.max(1) as f32;
        stats.value_loss /= k;
        stats.surrogate_loss /= k;
        stats.entropy /= k;
        stats.kl /= k;
        stats.grad_norm /= k;
        stats.mirror_loss /= k;
        stats.learning_rate = self.optimizer.config.learning_rate;
        Ok(stats)
    }

    /// One mini-batch (the rows `chunk` of `rollout`): both losses and their gradients, the
    /// learning rate adapted to the KL, the gradient norm clipped, and one Adam step.
    fn minibatch(
        &mut self,
        s: &mut Scratch,
        rollout: &Rollout,
        chunk: &[usize],
        par: Par,
    ) -> Result<UpdateStats> {
        let cfg = &self.config;
        // The mirror, where the configuration uses it.
        let mirror = self.mirror.as_ref().filter(|_| cfg.symmetry.enabled());
        self.policy.zero_grad();
        let ((actor, actor_cache, head), (critic, critic_cache)) = self.policy.parts();
        let Scratch {
            actor: sa,
            critic: sc,
            ..
        } = s;
        let mut actor_side = |par| {
            actor_minibatch(
                actor,
                actor_cache,
                head,
                sa,
                rollout,
                chunk,
                cfg,
                mirror,
                par,
            )
        };
        let mut critic_side = |par| {
            critic_minibatch(
                critic,
                critic_cache,
                sc,
                rollout,
                chunk,
                cfg,
                mirror.filter(|_| cfg.symmetry.augment),
                par,
            )
        };
        let (a, vloss) = match side_by_side(par) {
            Some(inner) => rayon::join(|| actor_side(inner), || critic_side(inner)),
            None => (actor_side(par), critic_side(par)),
        };
        if let LrSchedule::Adaptive { kl_target } = cfg.schedule {
            self.optimizer.config.learning_rate =
                adapt_learning_rate(self.optimizer.config.learning_rate, a.kl, kl_target);
        }
        if !(a.surrogate_loss.is_finite() && vloss.is_finite()) {
            return Err(PolicyError::NonFinite {
                what: "PPO loss",
                iteration: self.optimizer.step as usize,
            });
        }
        let grad_norm = self.policy.clip_grad_norm(cfg.max_grad_norm);
        self.optimizer.step(&mut self.policy);
        Ok(UpdateStats {
            value_loss: vloss,
            surrogate_loss: a.surrogate_loss,
            entropy: a.entropy,
            kl: a.kl,
            learning_rate: 0.0,
            grad_norm,
            mirror_loss: a.mirror_loss,
        })
    }
}

/// The actor's side of a mini-batch: gathers its rows, runs the actor, and accumulates the
/// gradients of the clipped surrogate and the entropy bonus into the actor and the head.
///
/// With a `mirror` (symmetry on), the mirrored rows follow the originals in one forward pass:
/// with augmentation they enter the surrogate (their old log-probs and advantages the
/// originals'), with a mirror loss their mean actions are pulled towards the mirror of the
/// originals' (held fixed). The KL is the original rows' either way.
#[allow(clippy::too_many_arguments)]
fn actor_minibatch(
    actor: &mut Mlp,
    cache: &mut MlpCache,
    head: &mut GaussianHead,
    s: &mut ActorScratch,
    rollout: &Rollout,
    chunk: &[usize],
    cfg: &PpoConfig,
    mirror: Option<&Mirror>,
    par: Par,
) -> ActorStats {
    let (b, od, ad) = (chunk.len(), actor.inputs(), head.actions());
    gather(&rollout.obs, od, chunk, &mut s.obs);
    gather(&rollout.actions, ad, chunk, &mut s.actions);
    gather(&rollout.means, ad, chunk, &mut s.mu_old);
    gather(&rollout.log_probs, 1, chunk, &mut s.logp_old);
    gather(&rollout.advantages, 1, chunk, &mut s.adv);
    let augment = mirror.is_some() && cfg.symmetry.augment;
    if let Some(m) = mirror {
        m.actor_obs.extend_with_mirror(&mut s.obs);
        if augment {
            m.actions.extend_with_mirror(&mut s.actions);
            s.logp_old.extend_from_within(..b);
            s.adv.extend_from_within(..b);
        }
    }
    // Rows of the forward pass; of them, those in the surrogate.
    let rows = if mirror.is_some() { 2 * b } else { b };
    let scored = if augment { 2 * b } else { b };
    // The gathered rows become the cache's input (swapped in, not copied).
    let mean = actor.forward_swapping_input(&mut s.obs, rows, cache, par);
    // `mu_old` holds the original rows: the KL is theirs.
    let kl = kl_divergence(&s.mu_old, &rollout.log_std, mean, &head.log_std.value);
    s.logp.resize(scored, 0.0);
    s.dlogp.resize(scored, 0.0);
    head.log_prob(&mean[..scored * ad], &s.actions, &mut s.logp);
    let surrogate = surrogate_loss(&s.logp, &s.logp_old, &s.adv, cfg.clip, &mut s.dlogp);
    // d loss / d logp is dlogp; log p depends on the mean and log_std.
    s.dmean.clear();
    s.dmean.resize(rows * ad, 0.0);
    head.backward_log_prob(
        &mean[..scored * ad],
        &s.actions,
        &s.dlogp,
        &mut s.dmean[..scored * ad],
    );
    let mut mirror_loss = 0.0;
    if let Some(m) = mirror {
        // The mirror of the originals' means, the target (held fixed).
        let target = &mut s.mirror_target;
        target.clear();
        m.actions.append_rows(&mean[..b * ad], target);
        let n = (b * ad).max(1) as f32;
        let coef = cfg.symmetry.mirror_loss_coef;
        let mut sum = 0.0f64;
        for ((g, &y), &t) in s.dmean[b * ad..]
            .iter_mut()
            .zip(&mean[b * ad..rows * ad])
            .zip(target.iter())
        {
            let d = y - t;
            sum += f64::from(d * d);
            *g += coef * 2.0 * d / n;
        }
        mirror_loss = (sum / f64::from(n)) as f32;
    }
    let entropy = head.entropy();
    head.backward_entropy(-cfg.entropy_coef);
    actor.backward(cache, &s.dmean, None, par);
    ActorStats {
        surrogate_loss: surrogate,
        entropy,
        kl,
        mirror_loss,
    }
}

/// The critic's side of a mini-batch: gathers its rows, runs the critic, and accumulates the
/// (weighted) value loss's gradients into it; returns the value loss.
#[allow(clippy::too_many_arguments)]
fn critic_minibatch(
    critic: &mut Mlp,
    cache: &mut MlpCache,
    s: &mut CriticScratch,
    rollout: &Rollout,
    chunk: &[usize],
    cfg: &PpoConfig,
    augment: Option<&Mirror>,
    par: Par,
) -> f32 {
    let (b, cd) = (chunk.len(), critic.inputs());
    gather(&rollout.critic_obs, cd, chunk, &mut s.obs);
    gather(&rollout.returns, 1, chunk, &mut s.ret);
    gather(&rollout.values, 1, chunk, &mut s.v_old);
    // Augmented: the mirrored rows with the originals' returns and old values.
    if let Some(m) = augment {
        m.critic_obs.extend_with_mirror(&mut s.obs);
        s.ret.extend_from_within(..b);
        s.v_old.extend_from_within(..b);
    }
    let rows = s.ret.len();
    let values = critic.forward_swapping_input(&mut s.obs, rows, cache, par);
    s.dv.resize(rows, 0.0);
    let vloss = value_loss(
        values,
        &s.v_old,
        &s.ret,
        cfg.clip,
        cfg.clipped_value_loss,
        &mut s.dv,
    );
    s.dv.iter_mut().for_each(|g| *g *= cfg.value_coef);
    critic.backward(cache, &s.dv, None, par);
    vloss
}

fn gather(src: &[f32], width: usize, idx: &[usize], dst: &mut Vec<f32>) {
    dst.clear();
    for &i in idx {
        dst.extend_from_slice(&src[i * width..(i + 1) * width]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_matches_hand_computed_numbers() {
        // One env, 3 steps, gamma 0.9, lambda 0.5, no episode end.
        let (r, v) = ([1.0, 0.0, 2.0], [0.5, 0.4, 0.3]);
        let mut a = [0.0; 3];
        let mut ret = [0.0; 3];
        gae(
            &r,
            &v,
            &[false; 3],
            &[false; 3],
            &[1.0],
            0.9,
            0.5,
            &mut a,
            &mut ret,
        );
        let d2 = 2.0 + 0.9 * 1.0 - 0.3; // 2.6
        let d1 = 0.0 + 0.9 * 0.3 - 0.4; // -0.13
        let d0 = 1.0 + 0.9 * 0.4 - 0.5; // 0.86
        let a2 = d2;
        let a1 = d1 + 0.45 * a2;
        let a0 = d0 + 0.45 * a1;
        for (x, y) in a.iter().zip([a0, a1, a2]) {
            assert!((x - y).abs() < 1e-6);
        }
        assert!((ret[0] - (a0 + 0.5)).abs() < 1e-6);
        // A terminal at step 1 cuts the recursion; a time-out also bootstraps.
        gae(
            &r,
            &v,
            &[false, true, false],
            &[false; 3],
            &[1.0],
            0.9,
            0.5,
            &mut a,
            &mut ret,
        );
        assert!((a[1] - (0.0 - 0.4)).abs() < 1e-6);
        gae(
            &r,
            &v,
            &[false, true, false],
            &[false, true, false],
            &[1.0],
            0.9,
            0.5,
            &mut a,
            &mut ret,
        );
        assert!((a[1] - (0.0 + 0.9 * 0.4 - 0.4)).abs() < 1e-6);
    }

    #[test]
    fn the_surrogate_clips_in_the_direction_of_the_advantage() {
        let mut g = [0.0; 4];
        // ratios e^0.5 = 1.65 (above 1.2) and e^-0.5 = 0.61 (below 0.8).
        let logp = [0.5, 0.5, -0.5, -0.5];
        let old = [0.0; 4];
        let adv = [1.0, -1.0, 1.0, -1.0];
        let loss = surrogate_loss(&logp, &old, &adv, 0.2, &mut g);
        let r_hi = 0.5f32.exp();
        let r_lo = (-0.5f32).exp();
        // A > 0, r high: clipped (-1.2), no gradient. A < 0, r high: unclipped (+r), gradient.
        // A > 0, r low: unclipped (-r), gradient. A < 0, r low: clipped (+0.8), no gradient.
        let expected = (-1.2 + r_hi - r_lo + 0.8) / 4.0;
        assert!((loss - expected).abs() < 1e-6);
        assert_eq!(g[0], 0.0);
        assert!((g[1] - r_hi / 4.0).abs() < 1e-6);
        assert!((g[2] + r_lo / 4.0).abs() < 1e-6);
        assert_eq!(g[3], 0.0);
    }

    #[test]
    fn the_value_loss_clips_around_the_old_value() {
        let mut g = [0.0; 2];
        // v moved from 0 to 1 towards R = 2: clipped v = 0.2 -> (0.2-2)^2 = 3.24 > (1-2)^2 = 1.
        let l = value_loss(&[1.0, 0.1], &[0.0, 0.0], &[2.0, 0.0], 0.2, true, &mut g);
        assert!((l - (3.24 + 0.01) / 2.0).abs() < 1e-6);
        assert_eq!(g[0], 0.0);
        assert!((g[1] - 2.0 * 0.1 / 2.0).abs() < 1e-6);
    }

    #[test]
    fn the_kl_rule_moves_the_learning_rate() {
        assert!((adapt_learning_rate(1e-3, 0.05, 0.01) - 1e-3 / 1.5).abs() < 1e-9);
        assert!((adapt_learning_rate(1e-3, 0.001, 0.01) - 1.5e-3).abs() < 1e-9);
        assert_eq!(adapt_learning_rate(1e-3, 0.01, 0.01), 1e-3);
        assert_eq!(adapt_learning_rate(1e-5, 1.0, 0.01), 1e-5);
        assert_eq!(adapt_learning_rate(1e-2, 0.0001, 0.01), 1e-2);
    }
}
