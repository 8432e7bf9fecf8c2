//! Foot air-time bookkeeping and the adaptive trotting gait reward.
//!
//! Two forms ([`RewardForm`]), both with the authors' timing windows below:
//!
//! - [`RewardForm::Code`] (default: the form of the authors' code, which trained the published
//!   policies, LocoTouch `locotouch/mdp/rewards.py`, `AdaptiveSymmetricGaitReward`): a diagonal
//!   pair in swing scores `1 + bonus` (bonus = f_sym, a positive one scaled by alpha_task), a
//!   pair in stance scores 1; `r_gait = (mean of the two diagonal terms + mean of the four
//!   lateral terms) / 2`. A swing therefore scores above stance when f_sym > 0.
//! - [`RewardForm::Paper`] (the paper's equation):
//!   `r_gait = 1/2 sum_{(i,j) in diag} gamma_sym 1{c_i = c_j} + 1/4 sum_{(i,j) in lat} 1{c_i != c_j}`,
//!   where a pair in swing scores gamma_sym alone, so a swing never scores above stance.
//!
//! Timing windows:
//!
//! - a diagonal pair counts in **stance** when both feet have been in contact for (tau, 0.5 s),
//!   with `gamma_sym = 1`; in **swing** when both have been in the air for (tau, 0.5 s), with
//!   `gamma_sym = alpha_task f_sym(t_curr | t_prev, t'_prev)` where only a positive f_sym is
//!   scaled by `alpha_task` (negative values pass unscaled);
//! - a lateral pair counts when one foot has been in the air and the other in contact, each for
//!   (tau, 0.5 s), or when both touched down within 0.05 s of each other;
//! - with a zero command the reward is the stance reward: `stance_reward` when all four feet
//!   are in contact, else 0.
//!
//! `t_prev` of a pair is the mean of its feet's memories; a foot's memory is the air time of
//! its last recorded swing. A pair's memory is valid once both feet hold a value above
//! `memory_min_s` (two policy steps, 0.04 s). The first landing after a reset is not recorded;
//! all memories are cleared on reset, on every step with a zero command, and when any command
//! component changes by more than 1e-3 (the swing then in progress is not recorded).
//!
//! ## Without a valid reference
//! - This pair valid, the other not (the same pair swings twice before the other lands):
//!   `f_sym = f_lb`, as in the authors' code: it punishes a pair that swings twice in a row.
//! - This pair not valid, the other valid: `t_prev` is unknown, so the pair is given the
//!   benefit of the doubt, `f_sym = r(t)` (the `d <= 0` branch; the authors' code does the same
//!   since its cleared memory reads 0).
//! - Neither valid (after a reset or a command change): in the code form the bonus is 0, as in
//!   the authors' code (the swing scores 1, as stance does); in the paper form `f_sym = r(t)`,
//!   the ramp towards a low stepping frequency (with gamma alone, a 0 would make every swing
//!   after a command change worth nothing).

use serde::{Deserialize, Serialize};

use crate::error::{GaitError, Result};
use crate::fsym::FsymParams;
use crate::legs::Leg;

/// How gamma_sym is set for a diagonal pair in swing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Symmetry {
    /// `gamma_sym = alpha_task f_sym` (the paper's method).
    #[default]
    Adaptive,
    /// `gamma_sym = 1` (the paper's symmetry ablation baseline).
    Constant,
}

/// How the gait terms are combined (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardForm {
    /// The authors' code: swing `1 + bonus`, stance 1, `(diagonal mean + lateral mean) / 2`;
    /// no bonus without a valid memory.
    #[default]
    Code,
    /// The paper's equation: swing `gamma_sym`, stance 1, `diagonal sum / 2 + lateral sum / 4`.
    Paper,
}

/// How the task-performance score alpha_task is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskScore {
    /// Velocity tracking only: `1/2 [exp(-|v_err| / sigma) + exp(-|w_err| / sigma)]`.
    Locomotion,
    /// `clip((2 vel_score + obj_score) / 3, 0, 1)` with
    /// `obj_score = 1/2 [clip(1 - |x_o| / x_max) + clip(1 - |y_o| / y_max)]`.
    #[default]
    Transport,
}

/// Parameters of the gait reward. Times in seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GaitConfig {
    /// The symmetricity function. Defaults: alpha_1 4.0 1/s, alpha_tol 0.2, f_ub 1, f_lb -5.
    pub fsym: FsymParams,
    /// Adaptive (f_sym) or constant gamma_sym. Default [`Symmetry::Adaptive`].
    pub symmetry: Symmetry,
    /// How the terms combine. Default [`RewardForm::Code`] (the authors' code).
    pub form: RewardForm,
    /// How alpha_task is computed. Default [`TaskScore::Transport`].
    pub task_score: TaskScore,
    /// Timer threshold tau: a timer above it counts as running, s. Default 1e-6.
    pub judge_time_s: f64,
    /// Air-time window of the diagonal and lateral terms, s. Default 0.5.
    pub air_time_bound_s: f64,
    /// Contact-time window of the diagonal and lateral terms, s. Default 0.5.
    pub contact_time_bound_s: f64,
    /// Two lateral feet that touch down within this time of each other still count, s.
    /// Default 0.05.
    pub async_tolerance_s: f64,
    /// Smallest foot memory that makes a pair's memory valid, s. Default 0.04 (two policy steps).
    pub memory_min_s: f64,
    /// A command component change larger than this clears the memories. Default 1e-3.
    pub command_change_tolerance: f64,
    /// A command whose components are all at most this in magnitude is zero. Default 1e-6.
    pub zero_command_tolerance: f64,
    /// Velocity-tracking sigma inside alpha_task, m/s and rad/s. Default 0.25.
    pub velocity_sigma: f64,
    /// Object x limit of the object score (the dangerous-state bound), m. Default 0.125.
    pub object_x_max_m: f64,
    /// Object y limit of the object score, m. Default 0.097.
    pub object_y_max_m: f64,
    /// How strongly alpha_task scales positive f_sym: the factor is `1 - r + r alpha_task`.
    /// Default 1.0 (the factor is alpha_task).
    pub task_ratio: f64,
    /// Reward under a zero command when all four feet are in contact. Default 1.0.
    pub stance_reward: f64,
}

impl Default for GaitConfig {
    fn default() -> Self {
        Self {
            fsym: FsymParams::default(),
            symmetry: Symmetry::Adaptive,
            form: RewardForm::Code,
            task_score: TaskScore::Transport,
            judge_time_s: 1e-6,
            air_time_bound_s: 0.5,
            contact_time_bound_s: 0.5,
            async_tolerance_s: 0.05,
            memory_min_s: 0.04,
            command_change_tolerance: 1e-3,
            zero_command_tolerance: 1e-6,
            velocity_sigma: 0.25,
            object_x_max_m: 0.125,
            object_y_max_m: 0.097,
            task_ratio: 1.0,
            stance_reward: 1.0,
        }
    }
}

impl GaitConfig {
    /// Checks every field.
    pub fn validated(self) -> Result<Self> {
        self.fsym.validated()?;
        let positive = |name, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(GaitError::InvalidConfig {
                    name,
                    value,
                    reason: "must be finite and > 0",
                })
            }
        };
        let non_negative = |name, value: f64| {
            if value.is_finite() && value >= 0.0 {
                Ok(())
            } else {
                Err(GaitError::InvalidConfig {
                    name,
                    value,
                    reason: "must be finite and >= 0",
                })
            }
        };
        non_negative("judge_time_s", self.judge_time_s)?;
        positive("air_time_bound_s", self.air_time_bound_s)?;
        positive("contact_time_bound_s", self.contact_time_bound_s)?;
        non_negative("async_tolerance_s", self.async_tolerance_s)?;
        non_negative("memory_min_s", self.memory_min_s)?;
        non_negative("command_change_tolerance", self.command_change_tolerance)?;
        non_negative("zero_command_tolerance", self.zero_command_tolerance)?;
        positive("velocity_sigma", self.velocity_sigma)?;
        positive("object_x_max_m", self.object_x_max_m)?;
        positive("object_y_max_m", self.object_y_max_m)?;
        non_negative("stance_reward", self.stance_reward)?;
        if !(self.task_ratio.is_finite() && (0.0..=1.0).contains(&self.task_ratio)) {
            return Err(GaitError::InvalidConfig {
                name: "task_ratio",
                value: self.task_ratio,
                reason: "must be in [0, 1]",
            });
        }
        Ok(self)
    }
}

/// Per-foot timers from contact flags, in the leg order of [`Leg`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FootTimers {
    in_contact: [bool; 4],
    air_s: [f64; 4],
    contact_s: [f64; 4],
    last_air_s: [f64; 4],
    last_contact_s: [f64; 4],
    touched_down: [bool; 4],
    landed: [bool; 4],
    landing_recordable: [bool; 4],
    lifted: [bool; 4],
}

impl FootTimers {
    /// Timers of a robot that starts in the air (as after a reset, before it drops).
    pub fn new() -> Self {
        Self::default()
    }

    /// Advances by `dt_s` with the contact flags of this step (FR, FL, RR, RL). Call it at the
    /// physics rate for 5 ms timer resolution, or at the policy rate.
    #[allow(clippy::needless_range_loop)] // nine per-foot arrays are indexed together
    pub fn advance(&mut self, contacts: [bool; 4], dt_s: f64) {
        for f in 0..4 {
            if contacts[f] {
                if !self.in_contact[f] {
                    self.landed[f] = true;
                    // The first touchdown after a reset ends the drop-in, not a swing.
                    self.landing_recordable[f] = self.touched_down[f];
                    self.last_air_s[f] = self.air_s[f];
                    self.air_s[f] = 0.0;
                }
                self.contact_s[f] += dt_s;
                self.touched_down[f] = true;
            } else {
                if self.in_contact[f] {
                    self.lifted[f] = true;
                    self.last_contact_s[f] = self.contact_s[f];
                    self.contact_s[f] = 0.0;
                }
                self.air_s[f] += dt_s;
            }
            self.in_contact[f] = contacts[f];
        }
    }

    /// Contact state per foot.
    pub fn in_contact(&self) -> [bool; 4] {
        self.in_contact
    }

    /// Time since the foot left the ground (0 in contact), s.
    pub fn air_s(&self) -> [f64; 4] {
        self.air_s
    }

    /// Time since the foot touched down (0 in the air), s.
    pub fn contact_s(&self) -> [f64; 4] {
        self.contact_s
    }

    /// Duration of the last finished swing, s.
    pub fn last_air_s(&self) -> [f64; 4] {
        self.last_air_s
    }

    /// Duration of the last finished stance, s.
    pub fn last_contact_s(&self) -> [f64; 4] {
        self.last_contact_s
    }

    fn clear_events(&mut self) {
        self.landed = [false; 4];
        self.lifted = [false; 4];
        self.landing_recordable = [false; 4];
    }
}

/// Everything the gait reward remembers about one environment.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GaitState {
    /// The foot timers; advance them with [`GaitState::advance`].
    timers: FootTimers,
    memory_s: [f64; 4],
    invalid: [bool; 4],
    last_command: Option<[f64; 3]>,
}

impl GaitState {
    /// A fresh state (as after an episode reset).
    pub fn new() -> Self {
        Self::default()
    }

    /// Clears everything: timers, memories, command history.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Advances the foot timers (see [`FootTimers::advance`]).
    pub fn advance(&mut self, contacts: [bool; 4], dt_s: f64) {
        self.timers.advance(contacts, dt_s);
    }

    /// The foot timers.
    pub fn timers(&self) -> &FootTimers {
        &self.timers
    }

    /// Each foot's memory of its last recorded swing, s (0 when cleared).
    pub fn memory_s(&self) -> [f64; 4] {
        self.memory_s
    }

    /// Stepping frequency `1 / (2 mean memory)` over the feet with a memory, Hz.
    pub fn step_frequency_hz(&self, config: &GaitConfig) -> Option<f64> {
        let valid: Vec<f64> = self
            .memory_s
            .iter()
            .copied()
            .filter(|&m| m > config.memory_min_s)
            .collect();
        (!valid.is_empty()).then(|| {
            let mean = valid.iter().sum::<f64>() / valid.len() as f64;
            1.0 / (2.0 * mean)
        })
    }
}

/// What alpha_task is computed from, for one environment at one policy step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TaskState {
    /// |v_cmd,xy - v_xy| of the base, m/s.
    pub lin_vel_error_xy_m_s: f64,
    /// |w_cmd,z - w_z| of the base, rad/s.
    pub ang_vel_error_z_rad_s: f64,
    /// Object position relative to the robot in its yaw-only frame, m (x forward, y left);
    /// `None` without an object (the object score is then 1).
    pub object_xy_in_yaw_frame_m: Option<[f64; 2]>,
}

/// The gait reward of one step, with its parts for logging.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct GaitTerms {
    /// The total gait reward r_gait (unweighted).
    pub gait: f64,
    /// The diagonal part: the mean of the two pairs' terms (code form: swing `1 + bonus`,
    /// stance 1; paper form: swing gamma_sym, stance 1).
    pub diagonal: f64,
    /// The lateral part: the mean of the four lateral pairs' terms.
    pub lateral: f64,
    /// The stance reward under a zero command (0 otherwise).
    pub stance: f64,
    /// The task-performance score alpha_task in [0, 1].
    pub alpha_task: f64,
    /// f_sym of each diagonal pair (FR-RL, FL-RR) while it swings; `None` otherwise.
    pub f_sym: [Option<f64>; 2],
}

/// The gait reward: a validated [`GaitConfig`] applied to [`GaitState`]s.
#[derive(Debug, Clone)]
pub struct GaitReward {
    config: GaitConfig,
}

impl GaitReward {
    /// Checks `config` and builds the reward.
    pub fn new(config: GaitConfig) -> Result<Self> {
        Ok(Self {
            config: config.validated()?,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &GaitConfig {
        &self.config
    }

    /// alpha_task for a task state under `command` (vx, vy, wz).
    pub fn task_score(&self, command: [f64; 3], task: &TaskState) -> f64 {
        let c = &self.config;
        let (mut e_lin, mut e_ang) = (
            task.lin_vel_error_xy_m_s.abs(),
            task.ang_vel_error_z_rad_s.abs(),
        );
        if self.is_zero(command) {
            (e_lin, e_ang) = (0.0, 0.0);
        }
        let vel = 0.5 * ((-e_lin / c.velocity_sigma).exp() + (-e_ang / c.velocity_sigma).exp());
        let score = match (c.task_score, task.object_xy_in_yaw_frame_m) {
            (TaskScore::Locomotion, _) => vel,
            (TaskScore::Transport, None) => (2.0 * vel + 1.0) / 3.0,
            (TaskScore::Transport, Some([x, y])) => {
                let obj = 0.5
                    * ((1.0 - x.abs() / c.object_x_max_m).clamp(0.0, 1.0)
                        + (1.0 - y.abs() / c.object_y_max_m).clamp(0.0, 1.0));
                (2.0 * vel + obj) / 3.0
            }
        };
        if score.is_finite() {
            score.clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    fn is_zero(&self, command: [f64; 3]) -> bool {
        command
            .iter()
            .all(|v| v.abs() <= self.config.zero_command_tolerance)
    }

    /// One policy step: updates the memories of `state` from the foot events since the last
    /// call and `command` (vx m/s, vy m/s, wz rad/s), and returns the reward.
    #[allow(clippy::needless_range_loop)] // per-foot arrays of the state and the timers together
    pub fn evaluate(
        &self,
        state: &mut GaitState,
        command: [f64; 3],
        task: &TaskState,
    ) -> GaitTerms {
        let c = &self.config;
        let zero = self.is_zero(command);
        let changed = state.last_command.is_some_and(|last| {
            last.iter()
                .zip(&command)
                .any(|(a, b)| (a - b).abs() > c.command_change_tolerance)
        });
        state.last_command = Some(command);
        let t = &state.timers;
        // 1. Swings that ended since the last step.
        for f in 0..4 {
            if t.landed[f] && t.landing_recordable[f] && !state.invalid[f] && !zero {
                state.memory_s[f] = t.last_air_s[f];
            }
        }
        // 2. A lift-off under a non-zero command starts a swing that may be recorded.
        for f in 0..4 {
            if t.lifted[f] && !zero {
                state.invalid[f] = false;
            }
        }
        // 3. A changed command voids the memories and every swing in progress.
        if changed {
            state.memory_s = [0.0; 4];
            state.invalid = [true; 4];
        }
        // 4. A zero command voids the memories; feet that swing now are not recorded.
        if zero {
            state.memory_s = [0.0; 4];
            for f in 0..4 {
                if !t.in_contact[f] || t.lifted[f] {
                    state.invalid[f] = true;
                }
            }
        }
        state.timers.clear_events();

        let alpha_task = self.task_score(command, task);
        let t = &state.timers;
        let tau = c.judge_time_s;
        let in_air =
            |f: usize| !t.in_contact[f] && t.air_s[f] > tau && t.air_s[f] < c.air_time_bound_s;
        let in_stance = |f: usize| {
            t.in_contact[f] && t.contact_s[f] > tau && t.contact_s[f] < c.contact_time_bound_s
        };

        if zero {
            let all_down = t.in_contact.iter().all(|&b| b);
            let stance = if all_down { c.stance_reward } else { 0.0 };
            return GaitTerms {
                gait: stance,
                stance,
                alpha_task,
                ..GaitTerms::default()
            };
        }

        let pair_memory = |(a, b): (Leg, Leg)| {
            let (ma, mb) = (state.memory_s[a.index()], state.memory_s[b.index()]);
            let min = c.memory_min_s.max(tau);
            (ma > min && mb > min).then_some(0.5 * (ma + mb))
        };
        let code = c.form == RewardForm::Code;
        let mut diagonal = 0.0;
        let mut f_sym = [None; 2];
        for (p, &(a, b)) in Leg::DIAGONAL_PAIRS.iter().enumerate() {
            let (i, j) = (a.index(), b.index());
            if in_air(i) && in_air(j) {
                // The code form tests swing first (a pair cannot be in both).
                let gamma = match c.symmetry {
                    Symmetry::Constant => 1.0,
                    Symmetry::Adaptive => {
                        let t_curr = 0.5 * (t.air_s[i] + t.air_s[j]);
                        let mine = pair_memory((a, b));
                        let other = pair_memory(Leg::DIAGONAL_PAIRS[1 - p]);
                        let f = match (mine, other) {
                            (Some(t_prev), Some(t_ref)) => c.fsym.f_sym(t_curr, t_prev, t_ref),
                            (Some(_), None) => c.fsym.f_lb,
                            (None, Some(_)) => c.fsym.ramp(t_curr),
                            (None, None) if code => 0.0,
                            (None, None) => c.fsym.ramp(t_curr),
                        };
                        f_sym[p] = Some(f);
                        let scaled = if f > 0.0 {
                            (1.0 - c.task_ratio + c.task_ratio * alpha_task) * f
                        } else {
                            f
                        };
                        if code { 1.0 + scaled } else { scaled }
                    }
                };
                diagonal += gamma;
            } else if in_stance(i) && in_stance(j) {
                diagonal += 1.0;
            }
        }
        let mut lateral = 0.0;
        for &(a, b) in &Leg::LATERAL_PAIRS {
            let (i, j) = (a.index(), b.index());
            let landed_together = |f: usize| {
                t.in_contact[f]
                    && t.contact_s[f] > tau
                    && t.contact_s[f] <= tau + c.async_tolerance_s
            };
            let alternating = (in_air(i) && in_stance(j)) || (in_stance(i) && in_air(j));
            if alternating || (landed_together(i) && landed_together(j)) {
                lateral += 1.0;
            }
        }
        let (diagonal, lateral) = (0.5 * diagonal, 0.25 * lateral);
        let gait = if code {
            0.5 * (diagonal + lateral)
        } else {
            diagonal + lateral
        };
        GaitTerms {
            gait,
            diagonal,
            lateral,
            stance: 0.0,
            alpha_task,
            f_sym,
        }
    }
}

/// The gait reward over a batch of environments, without allocation per step.
#[derive(Debug, Clone)]
pub struct GaitBatch {
    reward: GaitReward,
    states: Vec<GaitState>,
}

impl GaitBatch {
    /// `n` environments with fresh states.
    pub fn new(config: GaitConfig, n: usize) -> Result<Self> {
        Ok(Self {
            reward: GaitReward::new(config)?,
            states: vec![GaitState::new(); n],
        })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// True without environments.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The state of environment `i`.
    pub fn state(&self, i: usize) -> Option<&GaitState> {
        self.states.get(i)
    }

    /// The reward definition.
    pub fn reward(&self) -> &GaitReward {
        &self.reward
    }

    /// Resets environment `i` (episode end).
    pub fn reset(&mut self, i: usize) {
        if let Some(s) = self.states.get_mut(i) {
            s.reset();
        }
    }

    /// Advances every environment's timers by `dt_s` with its contact flags.
    pub fn advance(&mut self, contacts: &[[bool; 4]], dt_s: f64) -> Result<()> {
        self.check("contacts", contacts.len())?;
        for (s, &c) in self.states.iter_mut().zip(contacts) {
            s.advance(c, dt_s);
        }
        Ok(())
    }

    /// Evaluates one policy step for every environment into `out`.
    pub fn evaluate(
        &mut self,
        commands: &[[f64; 3]],
        tasks: &[TaskState],
        out: &mut [GaitTerms],
    ) -> Result<()> {
        self.check("commands", commands.len())?;
        self.check("tasks", tasks.len())?;
        self.check("out", out.len())?;
        for (((s, &cmd), task), o) in self
            .states
            .iter_mut()
            .zip(commands)
            .zip(tasks)
            .zip(out.iter_mut())
        {
            *o = self.reward.evaluate(s, cmd, task);
        }
        Ok(())
    }

    fn check(&self, what: &'static str, got: usize) -> Result<()> {
        if got == self.states.len() {
            Ok(())
        } else {
            Err(GaitError::BatchSize {
                what,
                expected: self.states.len(),
                got,
            })
        }
    }
}
