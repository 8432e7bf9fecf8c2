//! The small batched-environment contract the trainers use, and Pendulum-v1.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Result, check_len};

/// What one step of a batched environment returns. Buffers are owned by the caller and
/// reused; after a step, envs that finished are already reset and `obs` holds their first
/// observation of the new episode.
#[derive(Debug, Clone, Default)]
pub struct StepBuffers {
    /// Actor observations `[envs, obs_dim]`.
    pub obs: Vec<f32>,
    /// Critic observations `[envs, critic_obs_dim]`.
    pub critic_obs: Vec<f32>,
    /// Rewards of the step `[envs]`.
    pub rewards: Vec<f32>,
    /// The episode ended in a terminal state `[envs]`.
    pub terminated: Vec<bool>,
    /// The episode was cut off by a time limit `[envs]` (not terminal: values bootstrap).
    pub truncated: Vec<bool>,
}

impl StepBuffers {
    /// Buffers sized for `env`.
    pub fn for_env(env: &dyn VecEnv) -> Self {
        let n = env.num_envs();
        Self {
            obs: vec![0.0; n * env.obs_dim()],
            critic_obs: vec![0.0; n * env.critic_obs_dim()],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
        }
    }
}

/// A batch of environments stepped together.
pub trait VecEnv {
    /// Number of environments.
    fn num_envs(&self) -> usize;
    /// Actor observation width.
    fn obs_dim(&self) -> usize;
    /// Critic observation width (defaults to the actor's).
    fn critic_obs_dim(&self) -> usize {
        self.obs_dim()
    }
    /// Action width.
    fn action_dim(&self) -> usize;
    /// Resets every environment and writes the first observations into `out.obs` and `out.critic_obs`.
    fn reset(&mut self, out: &mut StepBuffers) -> Result<()>;
    /// Applies `actions` `[envs, action_dim]` and fills `out`.
    fn step(&mut self, actions: &[f32], out: &mut StepBuffers) -> Result<()>;
    /// Named per-step reward terms averaged since the last call, for logging (optional).
    fn drain_reward_terms(&mut self, _out: &mut Vec<(String, f64)>) {}
    /// Other named figures since the last call (episode lengths, curriculum level,
    /// termination causes), logged under their own names (optional).
    fn drain_metrics(&mut self, _out: &mut Vec<(String, f64)>) {}
    /// State that a resumed run needs besides the networks (a command curriculum), as JSON;
    /// stored in checkpoints (optional).
    fn state_json(&self) -> Option<String> {
        None
    }
    /// Restores what [`VecEnv::state_json`] wrote.
    fn restore_state_json(&mut self, _json: &str) -> Result<()> {
        Ok(())
    }
}

/// Gymnasium's Pendulum-v1: swing a pendulum up and hold it, torque in [-2, 2] N m.
///
/// Dynamics and reward as Gymnasium: g = 10, m = 1, l = 1, dt = 0.05 s, speed clipped to 8,
/// reward `-(theta^2 + 0.1 theta_dot^2 + 0.001 u^2)` with theta normalised to [-pi, pi],
/// observation `[cos theta, sin theta, theta_dot]`, start theta ~ U(-pi, pi),
/// theta_dot ~ U(-1, 1), 200 steps per episode (truncation).
#[derive(Debug, Clone)]
pub struct Pendulum {
    theta: Vec<f32>,
    theta_dot: Vec<f32>,
    steps: Vec<u32>,
    rngs: Vec<ChaCha8Rng>,
    reward_scale: f32,
}

impl Pendulum {
    /// Episode length, steps.
    pub const MAX_STEPS: u32 = 200;
    const MAX_SPEED: f32 = 8.0;
    const MAX_TORQUE: f32 = 2.0;
    const DT: f32 = 0.05;
    const G: f32 = 10.0;

    /// `num_envs` pendulums; environment `i` draws from its own stream seeded by `(seed, i)`.
    pub fn new(num_envs: usize, seed: u64) -> Self {
        let rngs = (0..num_envs)
            .map(|i| ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ i as u64))
            .collect();
        Self {
            theta: vec![0.0; num_envs],
            theta_dot: vec![0.0; num_envs],
            steps: vec![0; num_envs],
            rngs,
            reward_scale: 1.0,
        }
    }

    /// The same environments with every reward multiplied by `scale` (a training aid: value
    /// targets of order one learn faster). Evaluate on an unscaled instance.
    #[must_use]
    pub fn with_reward_scale(mut self, scale: f32) -> Self {
        self.reward_scale = scale;
        self
    }

    fn reset_one(&mut self, i: usize) {
        self.theta[i] = self.rngs[i].random_range(-std::f32::consts::PI..std::f32::consts::PI);
        self.theta_dot[i] = self.rngs[i].random_range(-1.0..1.0);
        self.steps[i] = 0;
    }

    fn write_obs(&self, i: usize, obs: &mut [f32]) {
        obs[3 * i] = self.theta[i].cos();
        obs[3 * i + 1] = self.theta[i].sin();
        obs[3 * i + 2] = self.theta_dot[i];
    }
}

fn angle_normalize(x: f32) -> f32 {
    (x + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI
}

impl VecEnv for Pendulum {
    fn num_envs(&self) -> usize {
        self.theta.len()
    }
    fn obs_dim(&self) -> usize {
        3
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn reset(&mut self, out: &mut StepBuffers) -> Result<()> {
        let n = self.num_envs();
        check_len("pendulum obs", 3 * n, out.obs.len())?;
        for i in 0..n {
            self.reset_one(i);
            self.write_obs(i, &mut out.obs);
        }
        out.critic_obs.copy_from_slice(&out.obs);
        Ok(())
    }
    #[allow(clippy::needless_range_loop)] // state, actions and outputs are indexed together
    fn step(&mut self, actions: &[f32], out: &mut StepBuffers) -> Result<()> {
        let n = self.num_envs();
        check_len("pendulum actions", n, actions.len())?;
        check_len("pendulum obs", 3 * n, out.obs.len())?;
        for i in 0..n {
            let u = if actions[i].is_finite() {
                actions[i].clamp(-Self::MAX_TORQUE, Self::MAX_TORQUE)
            } else {
                0.0
            };
            let th = self.theta[i];
            let thd = self.theta_dot[i];
            let cost = angle_normalize(th).powi(2) + 0.1 * thd * thd + 0.001 * u * u;
            let new_thd = (thd + (3.0 * Self::G / 2.0 * th.sin() + 3.0 * u) * Self::DT)
                .clamp(-Self::MAX_SPEED, Self::MAX_SPEED);
            self.theta[i] = th + new_thd * Self::DT;
            self.theta_dot[i] = new_thd;
            self.steps[i] += 1;
            out.rewards[i] = -cost * self.reward_scale;
            out.terminated[i] = false;
            out.truncated[i] = self.steps[i] >= Self::MAX_STEPS;
            if out.truncated[i] {
                self.reset_one(i);
            }
            self.write_obs(i, &mut out.obs);
        }
        out.critic_obs.copy_from_slice(&out.obs);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pendulum_follows_the_gymnasium_equations() {
        let mut p = Pendulum::new(1, 0);
        let mut b = StepBuffers::for_env(&p);
        p.reset(&mut b).unwrap();
        p.theta[0] = 0.5;
        p.theta_dot[0] = -0.2;
        p.step(&[1.0], &mut b).unwrap();
        let thd = -0.2 + (15.0 * 0.5f32.sin() + 3.0) * 0.05;
        assert!((p.theta_dot[0] - thd).abs() < 1e-6);
        assert!((p.theta[0] - (0.5 + thd * 0.05)).abs() < 1e-6);
        assert!((b.rewards[0] + (0.25 + 0.1 * 0.04 + 0.001)).abs() < 1e-6);
        for _ in 0..199 {
            p.step(&[0.0], &mut b).unwrap();
        }
        assert!(b.truncated[0] && !b.terminated[0]);
    }
}
