//! The deployment state machine and its safety rules.
//!
//! Modes, driven by the gamepad as on the authors' robot: down -> lie down, up -> stand up
//! (both over 2 s), left -> policy, right -> zero-command policy. The stand-up interpolates each
//! joint as the authors'; the lie-down by default keeps the back level and the carried object
//! centred ([`LieDown::Level`]; the authors' joint interpolation is [`LieDown::Joints`]). In the policy
//! modes any `|0.25 a|` above 1.8 rad, a NaN action or a stale tactile stream moves the robot
//! to standing; a missed state for more than 50 ms, or the SDK's power protection, moves it to
//! damping. Every fault is reported with its reason. Joint targets are always clamped to the
//! SDK limits before they leave.

use serde::{Deserialize, Serialize};

use locotouch_env::{ActionMap, NUM_JOINTS, default_joint_pos, sdk_target_limits};
use locotouch_tactile::{SensorLayout, TaxelMap};

use crate::kinematics;
use crate::protocol::{LowCmd, MODE_DAMPING, MotorCmd, to_wire_order};

/// The robot's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// Moving to (or holding) the lying pose.
    LieDown,
    /// Moving to the standing pose.
    StandUp,
    /// Holding the standing pose.
    Stand,
    /// The policy drives the joints with the operator's command.
    Policy,
    /// The policy drives the joints with a zero command.
    ZeroCommandPolicy,
    /// All motors damped (after a fault that makes position control unsafe).
    Damping,
}

/// Why the supervisor left the policy (or gave up control).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Fault {
    /// `|scale * a|` of a joint exceeded the limit, rad.
    ActionTooLarge {
        /// Joint index (FR, FL, RR, RL x hip, thigh, calf).
        joint: usize,
        /// `|scale * a|`, rad.
        value: f32,
    },
    /// The action held NaN or infinity.
    NonFiniteAction,
    /// No LowState for this long, s.
    StateTimeout {
        /// Age of the last state, s.
        age_s: f64,
    },
    /// The tactile stream is stale, s.
    TactileStale {
        /// Age of the last tactile frame, s.
        age_s: f64,
    },
    /// No new policy action for this long in a policy mode, s (the policy thread stalled or
    /// failed).
    PolicyStale {
        /// Age of the newest action (or time since the policy mode started), s.
        age_s: f64,
    },
    /// The SDK-style power protection tripped, W.
    PowerProtect {
        /// Estimated mechanical power, W.
        watts: f32,
    },
}

/// Gamepad buttons the state machine listens to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Button {
    /// D-pad up: stand up.
    Up,
    /// D-pad down: lie down.
    Down,
    /// D-pad left: policy.
    Left,
    /// D-pad right: zero-command policy.
    Right,
}

/// Safety parameters. Defaults are the authors' deployment values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetyConfig {
    /// Largest `|0.25 a|` allowed, rad. Default 1.8 (student / locomotion; the teacher used 2.5).
    pub max_action_rad: f32,
    /// Longest gap between LowStates, s. Default 0.05.
    pub state_timeout_s: f64,
    /// Oldest tactile frame the policy may act on, s. Default 0.1.
    pub tactile_timeout_s: f64,
    /// Longest wait for a new policy action in a policy mode, s. Default 0.1 (five 50 Hz
    /// periods).
    pub action_timeout_s: f64,
    /// Stand-up and lie-down interpolation time, s. Default 2.
    pub interpolation_s: f64,
    /// Gains while standing up, lying down and standing. Default 200 / 2 (the authors' stand-up).
    pub stand_kp: f32,
    /// See `stand_kp`. Default 2.
    pub stand_kd: f32,
    /// Gains under the policy. Default 25 / 0.5.
    pub policy_kp: f32,
    /// See `policy_kp`. Default 0.5.
    pub policy_kd: f32,
    /// The lying pose, rad. Default hips 0, thighs 1.2, calves -2.7 (folded, inside the SDK limits).
    pub lie_pose: [f32; NUM_JOINTS],
    /// How the robot moves to the lying pose. Default [`LieDown::Level`] (the authors' joint-space
    /// interpolation rolls a carried cylinder off the back).
    pub lie_down: LieDown,
    /// The action map (default pose, 0.25 scale). The standing pose is its default pose.
    pub action_map: ActionMap,
    /// Power-protection level 1..=10: the limit is `level / 10 * 1000 W`. Default 10.
    pub power_level: u8,
    /// Consecutive-excess counter that trips the power protection. Default 10.
    pub power_trip_count: u32,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        let mut lie = [0.0; NUM_JOINTS];
        for leg in 0..4 {
            lie[3 * leg + 1] = 1.2;
            lie[3 * leg + 2] = -2.7;
        }
        Self {
            max_action_rad: 1.8,
            state_timeout_s: 0.05,
            tactile_timeout_s: 0.1,
            action_timeout_s: 0.1,
            interpolation_s: 2.0,
            stand_kp: 200.0,
            stand_kd: 2.0,
            policy_kp: 25.0,
            policy_kd: 0.5,
            lie_pose: lie,
            lie_down: LieDown::default(),
            action_map: ActionMap {
                default_joint_pos: default_joint_pos(),
                ..ActionMap::default()
            },
            power_level: 10,
            power_trip_count: 10,
        }
    }
}

/// How the supervisor moves the robot from its stance to the lying pose, over
/// [`SafetyConfig::interpolation_s`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum LieDown {
    /// The authors' deployment: each joint interpolated linearly from where it was to the lying
    /// pose. The back tilts with the stance it starts from (a trotting policy stops on a
    /// diagonal pair, pitched and rolled by about 0.05 rad), and a cylinder on it rolls off.
    Joints,
    /// The feet move in the base frame (see [`LevelLieDown`]); the back is kept level, or tilted
    /// to keep the carried object centred on the skin.
    Level(LevelLieDown),
}

impl Default for LieDown {
    fn default() -> Self {
        LieDown::Level(LevelLieDown::default())
    }
}

/// The level lie-down: a lifted foot is first put down to the ground (the lowest foot along
/// gravity), then the feet move in the base frame from there to the lying pose's on a smooth
/// profile (still at both ends), every foot target turned by a roll and pitch correction that
/// integrates the IMU's tilt error (`TickInput::projected_gravity_in_base`). The tilt it drives
/// to is zero, or, with [`ObjectBalance`], the tilt that rolls the object on the back toward the
/// skin's centre (a cylinder on a level back keeps whatever speed it had: nothing else stops it);
/// after 0.25 s without contact it goes back to level. Without an IMU reading the motion is
/// uncorrected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LevelLieDown {
    /// Integral gain on the tilt error (roll and pitch), 1/s: the tilt's time constant is its
    /// inverse. Default 15 (on the simulated Go1, 30 oscillates at the stand gains).
    pub gain_per_s: f32,
    /// Largest correction, rad, on roll and on pitch. Default 0.3.
    pub max_correction_rad: f32,
    /// Keep the carried object centred from the skin's contact map (`None`: keep level).
    /// Default on.
    pub balance: Option<ObjectBalance>,
}

impl Default for LevelLieDown {
    fn default() -> Self {
        Self {
            gain_per_s: 15.0,
            max_correction_rad: 0.3,
            balance: Some(ObjectBalance::default()),
        }
    }
}

/// Balancing the carried object during the level lie-down: the back is tilted by
/// `-(kp x + kd v)` in pitch (and `+(kp y + kd v)` in roll), `x, y` the skin's contact centroid
/// in the base frame and `v` its filtered rate, so that the object rolls back to the centre, as a
/// ball on a tilting plate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObjectBalance {
    /// Tilt per metre of offset from the skin's centre, rad/m. Default 0.5 (with a rolling
    /// solid cylinder's `2/3 g` of acceleration per rad of tilt, a 1.8 rad/s loop).
    pub kp_rad_per_m: f32,
    /// Tilt per m/s of the contact's velocity, rad s/m. Default 0.45 (damping ratio about 0.8).
    pub kd_rad_s_per_m: f32,
    /// Largest commanded tilt, rad. Default 0.08.
    pub max_tilt_rad: f32,
    /// Time constant of the contact velocity's low-pass filter, s. Default 0.1 (the centroid
    /// moves in steps of half a taxel pitch, 7 mm, at the skin's 40 Hz).
    pub velocity_time_constant_s: f32,
    /// Where the taxels are (the skin the maps come from). Default the Go1 back skin.
    pub layout: SensorLayout,
}

impl Default for ObjectBalance {
    fn default() -> Self {
        Self {
            kp_rad_per_m: 0.5,
            kd_rad_s_per_m: 0.45,
            max_tilt_rad: 0.08,
            velocity_time_constant_s: 0.1,
            layout: SensorLayout::go1_back(),
        }
    }
}

/// After this long without a contact centroid the level lie-down forgets the object, s.
const CONTACT_STALE_S: f64 = 0.25;

/// A foot's position in the base frame, m.
type Foot = [f32; 3];

/// The level lie-down's memory.
#[derive(Debug, Clone, Copy, Default)]
struct LevelState {
    /// Where the feet start (lifted feet put down) and where the lying pose puts them, m
    /// (base frame).
    feet: Option<([Foot; 4], [Foot; 4])>,
    /// The roll and pitch correction, rad.
    correction_rad: [f32; 2],
    /// The last contact centroid (x, y), m, and when it came, s.
    contact: Option<([f32; 2], f64)>,
    /// The contact's filtered velocity, m/s.
    contact_vel: [f32; 2],
}

/// What the supervisor reads at each low-level tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickInput {
    /// Now, s (monotonic).
    pub now_s: f64,
    /// Measured joint positions in the environment's order, rad (from the last LowState).
    pub q: [f32; NUM_JOINTS],
    /// Measured joint velocities, rad/s.
    pub dq: [f32; NUM_JOINTS],
    /// Estimated joint torques, N m.
    pub tau_est: [f32; NUM_JOINTS],
    /// Gravity's direction in the base frame from the IMU (unit vector; `None` without one).
    pub projected_gravity_in_base: Option<[f32; 3]>,
    /// The skin's contact centroid (x, y) in the base frame, m, when a new tactile map came
    /// since the last tick and has contact ([`Supervisor::contact_centroid`]).
    pub contact_centroid_in_base: Option<[f32; 2]>,
    /// Age of the last LowState, s.
    pub state_age_s: f64,
    /// Age of the last tactile frame, s (`None` without a tactile policy).
    pub tactile_age_s: Option<f64>,
    /// A button pressed since the last tick.
    pub button: Option<Button>,
    /// The newest policy action (raw, before the 0.25 scale), if one arrived.
    pub action: Option<[f32; NUM_JOINTS]>,
    /// Age of the newest policy action, s (`None`: never checked, as in unit tests that feed
    /// actions by hand; `Some(INFINITY)`: none yet).
    pub action_age_s: Option<f64>,
}

/// What the supervisor decided.
#[derive(Debug, Clone, PartialEq)]
pub struct TickOutput {
    /// The command to send.
    pub cmd: LowCmd,
    /// The mode after this tick.
    pub mode: Mode,
    /// A fault raised at this tick.
    pub fault: Option<Fault>,
}

/// The deployment state machine.
#[derive(Debug, Clone)]
pub struct Supervisor {
    config: SafetyConfig,
    mode: Mode,
    from: [f32; NUM_JOINTS],
    started_s: f64,
    targets: [f32; NUM_JOINTS],
    power_counter: u32,
    last_fault: Option<Fault>,
    policy_since_s: f64,
    level: LevelState,
    last_tick_s: Option<f64>,
}

impl Supervisor {
    /// Starts in damping: nothing moves until the operator asks.
    pub fn new(config: SafetyConfig) -> Self {
        Self {
            config,
            mode: Mode::Damping,
            from: [0.0; NUM_JOINTS],
            started_s: 0.0,
            targets: default_joint_pos(),
            power_counter: 0,
            last_fault: None,
            policy_since_s: 0.0,
            level: LevelState::default(),
            last_tick_s: None,
        }
    }

    /// The fault that moved the robot to its current safe state (cleared when the operator
    /// starts the policy again).
    pub fn last_fault(&self) -> Option<Fault> {
        self.last_fault
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    fn begin(&mut self, mode: Mode, input: &TickInput) {
        self.mode = mode;
        self.from = input.q;
        self.started_s = input.now_s;
        self.level = LevelState::default();
    }

    fn clamp(targets: &mut [f32; NUM_JOINTS]) {
        for (t, (lo, hi)) in targets.iter_mut().zip(sdk_target_limits()) {
            *t = t.clamp(lo, hi);
        }
    }

    /// How far the current interpolation has come, 0 to 1.
    fn progress(&self, now_s: f64) -> f32 {
        ((now_s - self.started_s) / self.config.interpolation_s).clamp(0.0, 1.0) as f32
    }

    fn interpolate(&self, to: &[f32; NUM_JOINTS], now_s: f64) -> ([f32; NUM_JOINTS], bool) {
        let s = self.progress(now_s);
        let mut out = [0.0; NUM_JOINTS];
        for i in 0..NUM_JOINTS {
            out[i] = self.from[i] + s * (to[i] - self.from[i]);
        }
        (out, s >= 1.0)
    }

    /// Where a carried object rests on the skin, from a tactile map (the centroid of its active
    /// taxels in the base frame, m), for [`TickInput::contact_centroid_in_base`]. `None` without
    /// contact, without a balancing lie-down, or for a map of another size than its layout.
    pub fn contact_centroid(&self, map: &TaxelMap) -> Option<[f32; 2]> {
        let LieDown::Level(LevelLieDown {
            balance: Some(b), ..
        }) = &self.config.lie_down
        else {
            return None;
        };
        map.contact_centroid_in_base(&b.layout)
            .map(|c| c.map(|v| v as f32))
    }

    /// The level lie-down's targets at `input` (see [`LevelLieDown`]).
    fn level_lie_down(
        &mut self,
        level: &LevelLieDown,
        input: &TickInput,
        dt_s: f32,
    ) -> [f32; NUM_JOINTS] {
        let gravity = input.projected_gravity_in_base.filter(|g| {
            g.iter().all(|v| v.is_finite()) && g.iter().map(|v| v * v).sum::<f32>() > 0.25
        });
        let lie_pose = &self.config.lie_pose;
        let (from, to) = *self.level.feet.get_or_insert_with(|| {
            let mut feet = kinematics::feet_in_base(&self.from);
            // Every foot as low along gravity as the lowest (the ground): a lifted foot goes down.
            let g = gravity.unwrap_or([0.0, 0.0, -1.0]);
            let depth = |p: &[f32; 3]| p[0] * g[0] + p[1] * g[1] + p[2] * g[2];
            let ground = feet.iter().map(depth).fold(f32::MIN, f32::max);
            for p in &mut feet {
                let d = ground - depth(p);
                for k in 0..3 {
                    p[k] += d * g[k];
                }
            }
            (feet, kinematics::feet_in_base(lie_pose))
        });
        // The tilt to hold: level, or rolling the object back to the centre.
        let mut want = [0.0f32; 2];
        if let Some(b) = &level.balance {
            if let Some(c) = input.contact_centroid_in_base {
                if let Some((last, at)) = self.level.contact {
                    let dt = (input.now_s - at) as f32;
                    if dt > 1e-4 {
                        let a = (dt / (b.velocity_time_constant_s.max(1e-3) + dt)).min(1.0);
                        for k in 0..2 {
                            let v = (c[k] - last[k]) / dt;
                            self.level.contact_vel[k] += a * (v - self.level.contact_vel[k]);
                        }
                    }
                }
                self.level.contact = Some((c, input.now_s));
            }
            // No contact for a quarter of a second (ten of the skin's maps): the object is gone
            // (or lifted off by hand): keep the back level rather than chase where it was.
            if self
                .level
                .contact
                .is_some_and(|(_, at)| input.now_s - at > CONTACT_STALE_S)
            {
                self.level.contact = None;
                self.level.contact_vel = [0.0; 2];
            }
            if let Some((c, _)) = self.level.contact {
                let v = self.level.contact_vel;
                let m = b.max_tilt_rad.abs();
                // Roll (left side up) moves the object right; pitch (nose down) moves it forward.
                want = [
                    (b.kp_rad_per_m * c[1] + b.kd_rad_s_per_m * v[1]).clamp(-m, m),
                    (-(b.kp_rad_per_m * c[0] + b.kd_rad_s_per_m * v[0])).clamp(-m, m),
                ];
            }
        }
        if let Some(g) = gravity {
            let tilt = [
                (-g[1]).clamp(-1.0, 1.0).asin(),
                g[0].clamp(-1.0, 1.0).asin(),
            ];
            let max = level.max_correction_rad.abs();
            for k in 0..2 {
                let c = &mut self.level.correction_rad[k];
                *c = (*c + level.gain_per_s * dt_s * (tilt[k] - want[k])).clamp(-max, max);
            }
        }
        let u = self.progress(input.now_s);
        let s = u * u * (3.0 - 2.0 * u);
        let [roll, pitch] = self.level.correction_rad;
        let (sr, cr) = roll.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let feet: [[f32; 3]; 4] = std::array::from_fn(|i| {
            let p: [f32; 3] = std::array::from_fn(|k| from[i][k] + s * (to[i][k] - from[i][k]));
            // R_x(roll) R_y(pitch) p: where the feet are for a base turned back by the correction.
            let (x, y, z) = (cp * p[0] + sp * p[2], p[1], -sp * p[0] + cp * p[2]);
            [x, cr * y - sr * z, sr * y + cr * z]
        });
        kinematics::joints_for_feet(&feet)
    }

    /// One low-level tick.
    pub fn tick(&mut self, input: &TickInput) -> TickOutput {
        let c = self.config.clone();
        let dt_s = self
            .last_tick_s
            .map_or(0.0, |t| (input.now_s - t).clamp(0.0, 0.05) as f32);
        self.last_tick_s = Some(input.now_s);
        let mut fault = None;
        // State freshness and power protection apply in every mode.
        // A fault that keeps the robot in damping is raised once, when it first moves there.
        let damped = self.mode == Mode::Damping;
        if input.state_age_s > c.state_timeout_s {
            if !damped {
                fault = Some(Fault::StateTimeout {
                    age_s: input.state_age_s,
                });
            }
            self.mode = Mode::Damping;
        }
        let watts: f32 = input
            .tau_est
            .iter()
            .zip(&input.dq)
            .map(|(t, v)| (t * v).abs())
            .sum();
        let limit = f32::from(c.power_level.clamp(1, 10)) / 10.0 * 1000.0;
        if watts > limit {
            self.power_counter += 1;
        } else {
            self.power_counter = self.power_counter.saturating_sub(1);
        }
        if self.power_counter > c.power_trip_count && self.mode != Mode::Damping {
            fault = Some(Fault::PowerProtect { watts });
            self.mode = Mode::Damping;
        }
        // Operator (not while the state is missing).
        if fault.is_none() && input.state_age_s <= c.state_timeout_s {
            match (input.button, self.mode) {
                (Some(Button::Down), _) => self.begin(Mode::LieDown, input),
                (Some(Button::Up), _) => self.begin(Mode::StandUp, input),
                (
                    Some(b @ (Button::Left | Button::Right)),
                    Mode::Stand | Mode::Policy | Mode::ZeroCommandPolicy,
                ) => {
                    if self.mode == Mode::Stand {
                        // Entering policy mode: hold the standing pose until the first action.
                        self.targets = c.action_map.default_joint_pos;
                        self.last_fault = None;
                        self.policy_since_s = input.now_s;
                    }
                    self.mode = if b == Button::Left {
                        Mode::Policy
                    } else {
                        Mode::ZeroCommandPolicy
                    };
                }
                _ => {}
            }
        }
        // Policy checks.
        if fault.is_none() && matches!(self.mode, Mode::Policy | Mode::ZeroCommandPolicy) {
            let action_age = input
                .action_age_s
                .map(|a| a.min(input.now_s - self.policy_since_s));
            if let Some(age) = input.tactile_age_s.filter(|&a| a > c.tactile_timeout_s) {
                fault = Some(Fault::TactileStale { age_s: age });
            } else if let Some(age) = action_age.filter(|&a| a > c.action_timeout_s) {
                fault = Some(Fault::PolicyStale { age_s: age });
            } else if let Some(a) = input.action {
                if a.iter().any(|v| !v.is_finite()) {
                    fault = Some(Fault::NonFiniteAction);
                } else if let Some((joint, value)) = a
                    .iter()
                    .map(|v| (c.action_map.scale * v).abs())
                    .enumerate()
                    .find(|(_, v)| *v > c.max_action_rad)
                {
                    fault = Some(Fault::ActionTooLarge { joint, value });
                } else {
                    let mut scaled = [0.0; NUM_JOINTS];
                    // Checked above: finite and 12 wide, so the map cannot fail.
                    if c.action_map
                        .apply(&a, &mut scaled, &mut self.targets)
                        .is_err()
                    {
                        fault = Some(Fault::NonFiniteAction);
                    }
                }
            }
            if fault.is_some() {
                self.begin(Mode::StandUp, input);
            }
        }
        if fault.is_some() {
            self.last_fault = fault;
        }
        let stand = c.action_map.default_joint_pos;
        let cmd = match self.mode {
            Mode::Damping => {
                let mut cmd = LowCmd::default();
                for m in &mut cmd.motors {
                    *m = MotorCmd {
                        mode: MODE_DAMPING,
                        q: 0.0,
                        dq: 0.0,
                        tau: 0.0,
                        kp: 0.0,
                        kd: 0.0,
                    };
                }
                cmd
            }
            Mode::LieDown => {
                let mut t = match &c.lie_down {
                    LieDown::Joints => self.interpolate(&c.lie_pose, input.now_s).0,
                    LieDown::Level(level) => self.level_lie_down(level, input, dt_s),
                };
                Self::clamp(&mut t);
                LowCmd::position(&to_wire_order(&t), c.stand_kp, c.stand_kd)
            }
            Mode::StandUp | Mode::Stand => {
                let (mut t, done) = self.interpolate(&stand, input.now_s);
                if done {
                    self.mode = Mode::Stand;
                }
                Self::clamp(&mut t);
                LowCmd::position(&to_wire_order(&t), c.stand_kp, c.stand_kd)
            }
            Mode::Policy | Mode::ZeroCommandPolicy => {
                let mut t = self.targets;
                Self::clamp(&mut t);
                LowCmd::position(&to_wire_order(&t), c.policy_kp, c.policy_kd)
            }
        };
        TickOutput {
            cmd,
            mode: self.mode,
            fault,
        }
    }
}
