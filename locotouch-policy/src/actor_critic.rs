//! The PPO teacher: actor and critic MLPs and a Gaussian head.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::distributions::GaussianHead;
use crate::error::{PolicyError, Result, check_len};
use crate::layers::Activation;
use crate::mlp::{Mlp, MlpCache};
use crate::param::{Module, Param};
use crate::tensor::Par;

/// Shape of an actor-critic. The default is the LocoTouch teacher.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActorCriticConfig {
    /// Actor input width. Default 348 (proprioception 270 + object state 78).
    pub obs_dim: usize,
    /// Critic input width. Default 348 (the same terms without noise).
    pub critic_obs_dim: usize,
    /// Action width. Default 12.
    pub actions: usize,
    /// Actor hidden widths. Default [512, 256, 128].
    pub actor_hidden: Vec<usize>,
    /// Critic hidden widths. Default [512, 256, 128].
    pub critic_hidden: Vec<usize>,
    /// Hidden activation. Default ELU.
    pub activation: Activation,
    /// Initial action standard deviation. Default 1.0.
    pub initial_std: f32,
    /// Seed of the initial weights. Default 0.
    pub seed: u64,
}

impl Default for ActorCriticConfig {
    fn default() -> Self {
        Self {
            obs_dim: 348,
            critic_obs_dim: 348,
            actions: 12,
            actor_hidden: vec![512, 256, 128],
            critic_hidden: vec![512, 256, 128],
            activation: Activation::Elu,
            initial_std: 1.0,
            seed: 0,
        }
    }
}

impl ActorCriticConfig {
    /// The Pendulum-v1 recipe: 3 inputs, [64, 64] ELU, 1 action, initial std 1.
    pub fn pendulum(seed: u64) -> Self {
        Self {
            obs_dim: 3,
            critic_obs_dim: 3,
            actions: 1,
            actor_hidden: vec![64, 64],
            critic_hidden: vec![64, 64],
            activation: Activation::Elu,
            initial_std: 1.0,
            seed,
        }
    }

    /// Checks widths and the initial standard deviation.
    pub fn validated(self) -> Result<Self> {
        for (name, v) in [
            ("obs_dim", self.obs_dim),
            ("critic_obs_dim", self.critic_obs_dim),
            ("actions", self.actions),
        ] {
            if v == 0 {
                return Err(PolicyError::InvalidConfig {
                    name,
                    value: 0.0,
                    reason: "must be >= 1",
                });
            }
        }
        if self.actor_hidden.contains(&0) || self.critic_hidden.contains(&0) {
            return Err(PolicyError::InvalidConfig {
                name: "hidden",
                value: 0.0,
                reason: "widths must be >= 1",
            });
        }
        if !(self.initial_std.is_finite() && self.initial_std > 0.0) {
            return Err(PolicyError::InvalidConfig {
                name: "initial_std",
                value: f64::from(self.initial_std),
                reason: "must be > 0",
            });
        }
        Ok(self)
    }
}

/// Actor (`actor.*`), critic (`critic.*`) and Gaussian head (`log_std`).
#[derive(Debug, Clone)]
pub struct ActorCritic {
    /// The configuration it was built from.
    pub config: ActorCriticConfig,
    /// Mean of the action distribution.
    pub actor: Mlp,
    /// State value.
    pub critic: Mlp,
    /// State-independent log standard deviation.
    pub head: GaussianHead,
    actor_cache: MlpCache,
    critic_cache: MlpCache,
}

impl ActorCritic {
    /// Floating-point operations of the matrix products one PPO pass over one sample costs:
    /// the actor's and the critic's [`Mlp::training_flops_per_row`]. An update costs this
    /// times the samples times the epochs.
    pub fn update_flops_per_sample(&self) -> f64 {
        self.actor.training_flops_per_row() + self.critic.training_flops_per_row()
    }

    /// Builds and initialises the networks from `config.seed`.
    pub fn new(config: ActorCriticConfig) -> Result<Self> {
        let config = config.validated()?;
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let dims = |input: usize, hidden: &[usize], out: usize| {
            let mut d = vec![input];
            d.extend_from_slice(hidden);
            d.push(out);
            d
        };
        let actor = Mlp::new(
            "actor",
            &dims(config.obs_dim, &config.actor_hidden, config.actions),
            config.activation,
            Activation::Identity,
            &mut rng,
        );
        let critic = Mlp::new(
            "critic",
            &dims(config.critic_obs_dim, &config.critic_hidden, 1),
            config.activation,
            Activation::Identity,
            &mut rng,
        );
        let head = GaussianHead::new(config.actions, config.initial_std);
        Ok(Self {
            config,
            actor,
            critic,
            head,
            actor_cache: MlpCache::default(),
            critic_cache: MlpCache::default(),
        })
    }

    /// Deterministic action (the mean) for `batch` observations, into `out`. Allocates
    /// nothing once a batch size has been seen.
    pub fn act_inference(
        &mut self,
        obs: &[f32],
        batch: usize,
        out: &mut [f32],
        par: Par,
    ) -> Result<()> {
        check_len("actor observations", batch * self.config.obs_dim, obs.len())?;
        check_len("actions", batch * self.config.actions, out.len())?;
        out.copy_from_slice(
            self.actor
                .forward_inference(obs, batch, &mut self.actor_cache, par),
        );
        Ok(())
    }

    /// State values for `batch` critic observations, into `out`.
    pub fn evaluate(
        &mut self,
        critic_obs: &[f32],
        batch: usize,
        out: &mut [f32],
        par: Par,
    ) -> Result<()> {
        check_len(
            "critic observations",
            batch * self.config.critic_obs_dim,
            critic_obs.len(),
        )?;
        check_len("values", batch, out.len())?;
        out.copy_from_slice(self.critic.forward_inference(
            critic_obs,
            batch,
            &mut self.critic_cache,
            par,
        ));
        Ok(())
    }

    /// The actor, its cache and the head; and the critic and its cache (disjoint borrows, so
    /// that the two sides of an update can run side by side).
    #[allow(clippy::type_complexity)]
    pub(crate) fn parts(
        &mut self,
    ) -> (
        (&mut Mlp, &mut MlpCache, &mut GaussianHead),
        (&mut Mlp, &mut MlpCache),
    ) {
        (
            (&mut self.actor, &mut self.actor_cache, &mut self.head),
            (&mut self.critic, &mut self.critic_cache),
        )
    }
}

impl Module for ActorCritic {
    fn visit(&self, f: &mut dyn FnMut(&Param)) {
        self.actor.visit(f);
        self.critic.visit(f);
        self.head.visit(f);
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        self.actor.visit_mut(f);
        self.critic.visit_mut(f);
        self.head.visit_mut(f);
    }
}
