//! The transport task on one [`World`]: commands, observations, tactile readout, every reward
//! term, terminations, resets with domain randomisation, and pushes.
//!
//! One [`TransportEnv`] is one robot; [`crate::BatchEnv`] steps many in parallel.

use locotouch_gait::{GaitConfig, GaitReward, GaitState, TaskScore, TaskState};
use locotouch_tactile::{
    ContactPoint, ReplayConfig, Replayer, SignalChain, SignalChainConfig, TactileModel,
    TaxelForces, TaxelMap, TaxelModel,
};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::math::{Rotation, Vector};
use serde::{Deserialize, Serialize};

use crate::action::{ActionMap, NUM_JOINTS};
use crate::commands::{CommandConfig, Curriculum};
use crate::error::{EnvError, Result};
use crate::observation::{ObjectFrame, ObservationBuilder, ObservationConfig, ProprioFrame};
use crate::rewards::{self, DangerLimits, RewardWeights};
use crate::world::{
    ContactReadout, MotorCommand, ObjectShape, ObjectSpec, PhysicsConfig, RobotState, World,
    rotation_from_wxyz, wxyz,
};

/// Number of logged reward terms (the rows of [`RewardWeights::named`]).
pub const NUM_REWARD_TERMS: usize = 23;

/// How the engine's contact between the object and the skin becomes taxel forces.
///
/// A rigid-body engine reports a contact as a few manifold points: a cylinder lying across the
/// back touches the plate along a line, but its manifold holds the two ends of that line (and a
/// box face its corners), so spreading those points over the taxel footprints lights two taxels
/// where the real sensor shows a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum SkinContact {
    /// The solver's total normal force on the skin, spread over the object's contact patch by
    /// locotouch-tactile's Winkler-bed [`Replayer`] at the object's pose: a line for a lying
    /// cylinder, a face for a box, a disc for a sphere. Falls back to
    /// [`SkinContact::ManifoldPoints`] when the pose leaves no supported patch.
    #[default]
    Patch,
    /// The manifold points as they are, each spread over its taxel footprint.
    ManifoldPoints,
}

/// Defects of a real skin the simulated one can carry (what the discrepancy workflow fits:
/// `locotouch_discrepancy::SensorModel::apply_to` in the `locotouch-discrepancy` crate).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct SensorDefects {
    /// Rows (1-based, 1 = front) that always read 0.
    pub dead_rows: Vec<usize>,
    /// Columns (1-based, 1 = robot's left) that always read 0.
    pub dead_columns: Vec<usize>,
    /// Fraction of the largest force in a taxel's row and column that leaks into it.
    pub crosstalk: f64,
}

impl SensorDefects {
    fn is_empty(&self) -> bool {
        self.dead_rows.is_empty() && self.dead_columns.is_empty() && self.crosstalk == 0.0
    }
}

/// Which task the world poses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Task {
    /// Carry an unsecured object (the paper's task).
    #[default]
    Transport,
    /// Walk without an object (the locomotion-only baseline; object terms weigh 0 and a trunk
    /// contact terminates).
    LocomotionOnly,
}

/// Which observation groups exist (the paper's ablations are subsets).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObservationSet {
    /// The privileged object state in the teacher's input (78 values). Default true.
    pub object_state: bool,
    /// The tactile map (2 x 17 x 13 binary, delayed). Default true.
    pub tactile: bool,
    /// Appends [`PRIVILEGED_CRITIC_DIM`] noise-free values of the current step that the
    /// authors' critic does not see to the critic's input (an asymmetric actor-critic; the
    /// actor, and so the deployed policy, is unchanged): the base linear velocity in the base
    /// frame (3, m/s, times 2), the base height above its target (1, m), each foot's contact
    /// (4, 0 or 1) and its current air and contact times (4 + 4, s, clipped to 1 s), in leg
    /// order. The tracking and gait rewards depend on exactly these, which the authors' critic
    /// must infer from the joint history. Default false (the authors' symmetric critic).
    pub critic_privileged: bool,
}

/// Width of the privileged block that [`ObservationSet::critic_privileged`] appends.
pub const PRIVILEGED_CRITIC_DIM: usize = 16;

impl Default for ObservationSet {
    fn default() -> Self {
        Self {
            object_state: true,
            tactile: true,
            critic_privileged: false,
        }
    }
}

/// The object distribution: one shape kind with uniform ranges, resampled at every reset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObjectDistribution {
    /// Shape kind. Default [`ObjectKind::Cylinder`].
    pub kind: ObjectKind,
    /// Radius range (cylinder, sphere), m. Default [0.03, 0.07].
    pub radius_m: [f32; 2],
    /// Length range (cylinder; box x/y edges), m. Default [0.1, 0.4].
    pub length_m: [f32; 2],
    /// Box height range, m. Default [0.04, 0.1].
    pub box_height_m: [f32; 2],
    /// Base mass, kg. Default 1.0.
    pub base_mass_kg: f32,
    /// Added mass range, kg. Default [-0.5, 1.5].
    pub added_mass_kg: [f32; 2],
    /// Friction range. Default [0.3, 1.0].
    pub friction: [f32; 2],
    /// Restitution range. Default [0.0, 0.2].
    pub restitution: [f32; 2],
    /// Spawn x range in the robot frame, m. Default [-0.05, 0.05].
    pub x_m: [f32; 2],
    /// Spawn y range, m. Default [-0.04, 0.04].
    pub y_m: [f32; 2],
    /// Spawn yaw range, rad. Default [-pi/6, pi/6].
    pub yaw_rad: [f32; 2],
    /// Gap between the object and the skin at spawn, m. Default [0.0015, 0.0065].
    pub drop_m: [f32; 2],
}

/// Object shape families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum ObjectKind {
    /// Cylinders lying across the back.
    #[default]
    Cylinder,
    /// Boxes.
    Box,
    /// Spheres.
    Sphere,
}

impl Default for ObjectDistribution {
    fn default() -> Self {
        Self {
            kind: ObjectKind::Cylinder,
            radius_m: [0.03, 0.07],
            length_m: [0.1, 0.4],
            box_height_m: [0.04, 0.1],
            base_mass_kg: 1.0,
            added_mass_kg: [-0.5, 1.5],
            friction: [0.3, 1.0],
            restitution: [0.0, 0.2],
            x_m: [-0.05, 0.05],
            y_m: [-0.04, 0.04],
            yaw_rad: [-std::f32::consts::FRAC_PI_6, std::f32::consts::FRAC_PI_6],
            drop_m: [0.0015, 0.0065],
        }
    }
}

/// Domain randomisation at reset (the authors' ranges).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Randomization {
    /// Added trunk mass, kg. Default [-1, 2].
    pub base_added_mass_kg: [f32; 2],
    /// Foot friction. Default [0.6, 1.5].
    pub foot_friction: [f32; 2],
    /// Foot restitution. Default [0, 0.3].
    pub foot_restitution: [f32; 2],
    /// Trunk (and skin) friction. Default [0.3, 1.0].
    pub base_friction: [f32; 2],
    /// Trunk restitution. Default [0, 0.2].
    pub base_restitution: [f32; 2],
    /// Robot spawn offset in x and y, m. Default 0.3 (uniform +-).
    pub spawn_xy_m: f32,
    /// Spawn height of the base, m. Default 0.28.
    pub spawn_z_m: f32,
    /// Spawn height offset, m (uniform +-). Default 0.
    pub spawn_z_offset_m: f32,
    /// Joint offsets at spawn, rad (uniform +-). Default 0.03.
    pub joint_offset_rad: f32,
    /// Planar base speed at spawn, m/s (uniform +-). Default 0.01.
    pub spawn_speed_m_s: f32,
    /// Base orientation at spawn: roll, pitch, yaw ranges `[lo, hi]`, rad (applied as
    /// yaw * pitch * roll). Default all `[0, 0]` (the transport configs).
    pub spawn_rpy_rad: [[f32; 2]; 3],
    /// Base angular velocity at spawn: roll, pitch, yaw rate ranges `[lo, hi]`, rad/s, world
    /// frame. Default all `[0, 0]`.
    pub spawn_ang_vel_rad_s: [[f32; 2]; 3],
}

impl Default for Randomization {
    fn default() -> Self {
        Self {
            base_added_mass_kg: [-1.0, 2.0],
            foot_friction: [0.6, 1.5],
            foot_restitution: [0.0, 0.3],
            base_friction: [0.3, 1.0],
            base_restitution: [0.0, 0.2],
            spawn_xy_m: 0.3,
            spawn_z_m: 0.28,
            spawn_z_offset_m: 0.0,
            joint_offset_rad: 0.03,
            spawn_speed_m_s: 0.01,
            spawn_rpy_rad: [[0.0; 2]; 3],
            spawn_ang_vel_rad_s: [[0.0; 2]; 3],
        }
    }
}

/// Random pushes (the authors' transport settings).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Pushes {
    /// Interval between robot pushes, s. Default [6, 10].
    pub robot_interval_s: [f32; 2],
    /// Robot push velocity half-ranges (x, y, z), m/s. Default [0.4, 0.3, 0.1].
    pub robot_m_s: [f32; 3],
    /// Robot push angular velocity ranges `[lo, hi]` (roll, pitch, yaw rates), rad/s, world
    /// frame. Default all `[0, 0]` (the transport configs push without spin).
    pub robot_rad_s: [[f32; 2]; 3],
    /// Interval between object pushes, s. Default [6, 8].
    pub object_interval_s: [f32; 2],
    /// Object push linear half-ranges, m/s. Default [0.3, 0.3, 0.2].
    pub object_m_s: [f32; 3],
    /// Object push angular half-ranges (roll, pitch, yaw rates), rad/s. Default [pi/20, pi/20, pi/5].
    pub object_rad_s: [f32; 3],
}

impl Default for Pushes {
    fn default() -> Self {
        use std::f32::consts::PI;
        Self {
            robot_interval_s: [6.0, 10.0],
            robot_m_s: [0.4, 0.3, 0.1],
            robot_rad_s: [[0.0; 2]; 3],
            object_interval_s: [6.0, 8.0],
            object_m_s: [0.3, 0.3, 0.2],
            object_rad_s: [PI / 20.0, PI / 20.0, PI / 5.0],
        }
    }
}

/// Termination thresholds (the authors' values).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Terminations {
    /// Base tilt (angle between base z and world z) above this ends the episode, rad. Default pi/2.
    pub max_tilt_rad: f32,
    /// Base height below this ends the episode, m. Default 0.15.
    pub min_base_height_m: f32,
    /// A hip contact above this ends the episode, N. Default 1.
    pub hip_force_n: f32,
    /// (Locomotion only) a trunk contact above this ends the episode, N. Default 1.
    pub trunk_force_n: f32,
    /// The cylinder's roll (asin of its axis' height component) above this ends, rad. Default pi/3.
    pub object_roll_rad: f32,
}

impl Default for Terminations {
    fn default() -> Self {
        Self {
            max_tilt_rad: std::f32::consts::FRAC_PI_2,
            min_base_height_m: 0.15,
            hip_force_n: 1.0,
            trunk_force_n: 1.0,
            object_roll_rad: std::f32::consts::FRAC_PI_3,
        }
    }
}

/// Everything that defines the task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvConfig {
    /// Transport or locomotion only. Default transport.
    pub task: Task,
    /// Observation groups. Default: all.
    pub observations: ObservationSet,
    /// Episode length, s. Default 20 (the distillation environments use 10).
    pub episode_length_s: f32,
    /// Physics steps per policy step. Default 4 (50 Hz policy at dt 0.005 s).
    pub decimation: usize,
    /// Physics and actuation.
    pub physics: PhysicsConfig,
    /// Observation noise and scales.
    pub observation: ObservationConfig,
    /// Action scaling.
    pub action: ActionMap,
    /// Commands and curriculum.
    pub commands: CommandConfig,
    /// Reward weights.
    pub rewards: RewardWeights,
    /// Gait reward parameters.
    pub gait: GaitConfig,
    /// Object distribution.
    pub objects: ObjectDistribution,
    /// Domain randomisation.
    pub randomization: Randomization,
    /// Pushes.
    pub pushes: Pushes,
    /// Terminations.
    pub terminations: Terminations,
    /// Object danger bounds (reward term).
    pub danger: DangerLimits,
    /// Taxel model for the tactile map. Default [`TaxelModel::Expanded`].
    pub taxel_model: TaxelModel,
    /// How the engine's skin contact becomes taxel forces. Default [`SkinContact::Patch`].
    pub skin_contact: SkinContact,
    /// Expanded taxel footprint (x, y), m. Default (0.0183, 0.0175), the authors' box.
    pub expanded_footprint_m: [f64; 2],
    /// Defects of the skin (dead lines, crosstalk). Default none.
    pub sensor_defects: SensorDefects,
    /// Sensor signal chain (noise, 40 Hz hold, latency).
    pub signal_chain: SignalChainConfig,
    /// Base-height target of the reward, m. Default 0.27.
    pub base_height_target_m: f32,
    /// A foot is in contact above this force, N. Default 1.
    pub foot_contact_n: f32,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            task: Task::Transport,
            observations: ObservationSet::default(),
            episode_length_s: 20.0,
            decimation: 4,
            physics: PhysicsConfig::default(),
            observation: ObservationConfig::default(),
            action: ActionMap::default(),
            commands: CommandConfig::default(),
            rewards: RewardWeights::default(),
            gait: GaitConfig::default(),
            objects: ObjectDistribution::default(),
            randomization: Randomization::default(),
            pushes: Pushes::default(),
            terminations: Terminations::default(),
            danger: DangerLimits::default(),
            taxel_model: TaxelModel::Expanded,
            skin_contact: SkinContact::Patch,
            expanded_footprint_m: [0.0183, 0.0175],
            sensor_defects: SensorDefects::default(),
            signal_chain: SignalChainConfig::default(),
            base_height_target_m: 0.27,
            foot_contact_n: 1.0,
        }
    }
}

impl EnvConfig {
    /// The transport teacher's training environment: the default task with the privileged
    /// object state and no tactile pipeline (the teacher does not read the skin).
    pub fn teacher() -> Self {
        Self {
            observations: ObservationSet {
                object_state: true,
                tactile: false,
                critic_privileged: false,
            },
            ..Self::default()
        }
    }

    /// The authors' distillation environment around the teacher's training environment
    /// `teacher`: the same task, randomisation and observation noise, the tactile pipeline on
    /// (the teacher that labels still reads the object state), 10 s episodes, and the sensor
    /// latency the paper measured on the real skin (20-40 ms on top of the 40 Hz hold).
    pub fn student_of(teacher: &EnvConfig) -> Self {
        let mut env = teacher.clone();
        env.observations.object_state = true;
        env.observations.tactile = true;
        env.episode_length_s = 10.0;
        env.signal_chain.latency_min_s = 0.02;
        env.signal_chain.latency_max_s = 0.04;
        env
    }

    /// The paper's "teacher without object state" ablation: the teacher's environment whose
    /// actor sees proprioception only (the critic still sees the object).
    pub fn teacher_without_object_state() -> Self {
        Self {
            observations: ObservationSet {
                object_state: false,
                tactile: false,
                critic_privileged: false,
            },
            ..Self::default()
        }
    }

    /// The locomotion-only baseline as the authors' locomotion configuration
    /// (LocoTouch `config/base/locomotion_base_env_cfg.py`, `locomotion_vel_cur_base_env_cfg.py`):
    /// no object, the object terms weigh 0, a trunk contact terminates; commands up to
    /// +-1.0 m/s, +-0.6 m/s, +-pi/2 rad/s through the curriculum (error thresholds 0.056 /
    /// 0.089, 10 % standing throughout, no zero-command steps); foot friction U(0.4, 2.0),
    /// restitution U(0, 0.5); spawn offsets +-0.3 m in x and y, +-0.05 m in z; pushes every
    /// 4-8 s of +-1.0 / +-0.6 / +-0.2 m/s with angular rates. The authors' reset and push
    /// angle ranges are partly degenerate (roll `(-pi/6, -pi/6)`, pitch `(-pi/6, -pi/6)`, yaw
    /// `(-pi/2, -pi/2)` at spawn; spawn rates `(-pi/4, -pi/4)`, `(-pi/4, -pi/4)`,
    /// `(-pi/2, -pi/2)`; push roll rate `(-pi/4, -pi/4)`): that is what trained their baseline,
    /// so it is kept as written (a fixed 30 degree roll and pitch at every spawn).
    pub fn locomotion_only() -> Self {
        use std::f32::consts::PI;
        let gait = GaitConfig {
            task_score: TaskScore::Locomotion,
            ..GaitConfig::default()
        };
        let commands = CommandConfig {
            max_range: [1.0, 0.6, PI / 2.0],
            error_threshold: [0.056, 0.089],
            standing_share: [0.1, 0.1],
            zero_command_steps: [0, 0],
            ..CommandConfig::default()
        };
        let base = Self::default();
        Self {
            task: Task::LocomotionOnly,
            observations: ObservationSet {
                object_state: false,
                tactile: false,
                critic_privileged: false,
            },
            rewards: RewardWeights::locomotion_only(),
            gait,
            commands,
            randomization: Randomization {
                foot_friction: [0.4, 2.0],
                foot_restitution: [0.0, 0.5],
                spawn_z_offset_m: 0.05,
                spawn_rpy_rad: [[-PI / 6.0; 2], [-PI / 6.0; 2], [-PI / 2.0; 2]],
                spawn_ang_vel_rad_s: [[-PI / 4.0; 2], [-PI / 4.0; 2], [-PI / 2.0; 2]],
                ..base.randomization.clone()
            },
            pushes: Pushes {
                robot_interval_s: [4.0, 8.0],
                robot_m_s: [1.0, 0.6, 0.2],
                robot_rad_s: [[-PI / 4.0; 2], [-PI / 4.0, PI / 4.0], [-PI / 2.0, PI / 2.0]],
                ..base.pushes.clone()
            },
            ..base
        }
    }
}

/// What one policy step returns for one environment.
#[derive(Debug, Clone, PartialEq)]
pub struct StepInfo {
    /// Total reward (weighted, times the policy step).
    pub reward: f32,
    /// Each term's weighted contribution, in [`RewardWeights::named`] order.
    pub terms: [f32; NUM_REWARD_TERMS],
    /// The episode ended by failure.
    pub terminated: bool,
    /// The episode ended by its time limit.
    pub truncated: bool,
    /// Why it failed (`Some` exactly when `terminated`).
    pub termination: Option<Termination>,
}

/// Why an episode failed (the first condition that held, in this order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The base tilted past `max_tilt_rad`.
    Tilt,
    /// The base fell below `min_base_height_m`.
    BaseHeight,
    /// A hip touched something harder than `hip_force_n`.
    HipContact,
    /// (Locomotion only) the trunk touched something harder than `trunk_force_n`.
    TrunkContact,
    /// (Transport) the object's centre fell below the base's.
    ObjectBelow,
    /// (Transport, cylinders) the object rolled past `object_roll_rad`.
    ObjectRolled,
    /// The simulation went non-finite; the environment was reset ([`crate::BatchEnv`]).
    NonFinite,
}

impl Termination {
    /// Every cause, in the order of the checks.
    pub const ALL: [Termination; 7] = [
        Termination::Tilt,
        Termination::BaseHeight,
        Termination::HipContact,
        Termination::TrunkContact,
        Termination::ObjectBelow,
        Termination::ObjectRolled,
        Termination::NonFinite,
    ];

    /// A short name for logs (`tilt`, `base_height`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Termination::Tilt => "tilt",
            Termination::BaseHeight => "base_height",
            Termination::HipContact => "hip_contact",
            Termination::TrunkContact => "trunk_contact",
            Termination::ObjectBelow => "object_below",
            Termination::ObjectRolled => "object_rolled",
            Termination::NonFinite => "non_finite",
        }
    }
}

/// Episode-level bookkeeping, for logging and the curriculum.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EpisodeStats {
    /// Policy steps so far.
    pub steps: u32,
    /// Sum of the weighted linear-tracking reward.
    pub lin_tracking_sum: f32,
    /// Sum of the weighted angular-tracking reward.
    pub ang_tracking_sum: f32,
}

/// One robot in its world with the task around it. `clone()` copies everything: world,
/// histories and random state.
#[derive(Clone)]
pub struct TransportEnv {
    config: EnvConfig,
    world: World,
    /// The world to restart from after a blow-up (`None`: rebuild the Go1 model).
    pristine: Option<Box<World>>,
    rng: ChaCha8Rng,
    obs: ObservationBuilder,
    gait_reward: GaitReward,
    gait: GaitState,
    tactile_model: TactileModel,
    replayer: Replayer,
    chain: SignalChain,
    forces: TaxelForces,
    /// The chain's output with the dead lines cleared (used only with defects).
    masked: TaxelMap,
    contacts: ContactReadout,
    skin_points: Vec<ContactPoint>,
    command: [f32; 3],
    scaled_action: [f32; NUM_JOINTS],
    targets: [f32; NUM_JOINTS],
    ddq: [f32; NUM_JOINTS],
    foot_max_force: [f32; 4],
    /// Largest force on each limb over the policy step (reused, no allocation per step).
    limb_max: Vec<f32>,
    object_touched: bool,
    object_spec: Option<ObjectSpec>,
    episode: EpisodeStats,
    last_episode: Option<EpisodeStats>,
    last_termination: Option<Termination>,
    /// The last step's tracking errors (linear m/s, yaw rad/s, commanded).
    tracking: (f32, f32, bool),
    next_command_s: f32,
    next_robot_push_s: f32,
    next_object_push_s: f32,
    /// The command ranges, standing share and zero-command steps in force.
    curriculum: Curriculum,
}

/// A tactile-crate object shape (a recording's) in the world's terms, the inverse of
/// [`tactile_shape`].
pub fn world_shape(shape: locotouch_tactile::ObjectShape) -> ObjectShape {
    match shape {
        locotouch_tactile::ObjectShape::Cylinder { radius_m, length_m } => ObjectShape::Cylinder {
            radius_m: radius_m as f32,
            length_m: length_m as f32,
        },
        locotouch_tactile::ObjectShape::Box { size_m } => ObjectShape::Box {
            size_m: size_m.map(|x| x as f32),
        },
        locotouch_tactile::ObjectShape::Sphere { radius_m } => ObjectShape::Sphere {
            radius_m: radius_m as f32,
        },
    }
}

/// The world's object shape in the tactile crate's terms (both put a cylinder's axis on local y).
pub fn tactile_shape(shape: ObjectShape) -> locotouch_tactile::ObjectShape {
    match shape {
        ObjectShape::Cylinder { radius_m, length_m } => locotouch_tactile::ObjectShape::Cylinder {
            radius_m: f64::from(radius_m),
            length_m: f64::from(length_m),
        },
        ObjectShape::Box { size_m } => locotouch_tactile::ObjectShape::Box {
            size_m: size_m.map(f64::from),
        },
        ObjectShape::Sphere { radius_m } => locotouch_tactile::ObjectShape::Sphere {
            radius_m: f64::from(radius_m),
        },
    }
}

fn uniform(rng: &mut ChaCha8Rng, r: [f32; 2]) -> f32 {
    if r[1] > r[0] {
        rng.random_range(r[0]..r[1])
    } else {
        r[0]
    }
}

fn sym(rng: &mut ChaCha8Rng, half: f32) -> f32 {
    if half > 0.0 {
        rng.random_range(-half..half)
    } else {
        0.0
    }
}

impl TransportEnv {
    /// Builds the environment on the Go1 model; every random draw comes from `seed`.
    pub fn new(config: EnvConfig, seed: u64) -> Result<Self> {
        let world = World::go1(config.physics.clone())?;
        Self::build(config, world, seed, None)
    }

    /// Builds the environment on a given world (another robot model).
    pub fn with_world(config: EnvConfig, world: World, seed: u64) -> Result<Self> {
        let pristine = Box::new(world.clone());
        Self::build(config, world, seed, Some(pristine))
    }

    /// Replaces a world that went non-finite by a fresh one (the Go1 model, or the world given
    /// to [`TransportEnv::with_world`]) and starts a new episode.
    pub fn recover(&mut self, curriculum: Option<&Curriculum>) -> Result<()> {
        self.world = match &self.pristine {
            Some(w) => (**w).clone(),
            None => World::go1(self.config.physics.clone())?,
        };
        self.last_episode = Some(self.episode);
        self.last_termination = Some(Termination::NonFinite);
        self.reset(curriculum)
    }

    fn build(
        config: EnvConfig,
        world: World,
        seed: u64,
        pristine: Option<Box<World>>,
    ) -> Result<Self> {
        if config.decimation == 0 {
            return Err(EnvError::InvalidConfig {
                name: "decimation",
                value: 0.0,
                reason: "must be >= 1",
            });
        }
        if config.episode_length_s.is_nan() || config.episode_length_s <= 0.0 {
            return Err(EnvError::InvalidConfig {
                name: "episode_length_s",
                value: f64::from(config.episode_length_s),
                reason: "must be > 0",
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let obs = ObservationBuilder::new(config.observation.clone(), rng.random())?;
        let gait_reward = GaitReward::new(config.gait.clone())
            .map_err(|e| EnvError::Model(format!("gait config: {e}")))?;
        let layout = locotouch_tactile::SensorLayout::go1_back();
        let d = &config.sensor_defects;
        if let Some(r) = d.dead_rows.iter().find(|r| **r == 0 || **r > layout.rows) {
            return Err(EnvError::InvalidConfig {
                name: "sensor_defects.dead_rows",
                value: *r as f64,
                reason: "rows are 1-based, within the grid",
            });
        }
        if let Some(c) = d
            .dead_columns
            .iter()
            .find(|c| **c == 0 || **c > layout.cols)
        {
            return Err(EnvError::InvalidConfig {
                name: "sensor_defects.dead_columns",
                value: *c as f64,
                reason: "columns are 1-based, within the grid",
            });
        }
        if !(0.0..=1.0).contains(&d.crosstalk) {
            return Err(EnvError::InvalidConfig {
                name: "sensor_defects.crosstalk",
                value: d.crosstalk,
                reason: "must be in [0, 1]",
            });
        }
        let tactile_model = TactileModel::new(
            layout,
            locotouch_tactile::ModelConfig {
                model: config.taxel_model,
                expanded_size_x_m: config.expanded_footprint_m[0],
                expanded_size_y_m: config.expanded_footprint_m[1],
                threshold_n: config.signal_chain.threshold_n,
                ..locotouch_tactile::ModelConfig::default()
            },
        )
        .map_err(|e| EnvError::Model(format!("taxel model: {e}")))?;
        let layout = tactile_model.layout().clone();
        let chain = SignalChain::new(
            config.signal_chain.clone(),
            layout.rows,
            layout.cols,
            rng.random(),
        )
        .map_err(|e| EnvError::Model(format!("signal chain: {e}")))?;
        let forces = tactile_model.zero_forces();
        let replayer = Replayer::new(tactile_model.clone(), ReplayConfig::default())
            .map_err(|e| EnvError::Model(format!("tactile replay: {e}")))?;
        let mut env = Self {
            pristine,
            replayer,
            curriculum: Curriculum::new(config.commands.clone()),
            config,
            world,
            rng,
            obs,
            gait_reward,
            gait: GaitState::new(),
            tactile_model,
            chain,
            forces,
            masked: TaxelMap::zeros(17, 13),
            contacts: ContactReadout::default(),
            skin_points: Vec::new(),
            command: [0.0; 3],
            scaled_action: [0.0; NUM_JOINTS],
            targets: [0.0; NUM_JOINTS],
            ddq: [0.0; NUM_JOINTS],
            foot_max_force: [0.0; 4],
            limb_max: Vec::new(),
            object_touched: false,
            object_spec: None,
            episode: EpisodeStats::default(),
            last_episode: None,
            last_termination: None,
            tracking: (0.0, 0.0, false),
            next_command_s: 0.0,
            next_robot_push_s: 0.0,
            next_object_push_s: 0.0,
        };
        env.reset(None)?;
        Ok(env)
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// The physical world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Mutable access to the world (for scripted scenes and tests).
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// The current command (vx m/s, vy m/s, wz rad/s).
    pub fn command(&self) -> [f32; 3] {
        self.command
    }

    /// Replaces the current command until the next resample.
    pub fn set_command(&mut self, command: [f32; 3]) {
        self.command = command;
    }

    /// Seconds into the episode.
    pub fn episode_time_s(&self) -> f32 {
        self.episode.steps as f32 * self.policy_dt_s()
    }

    /// Policy step, s.
    pub fn policy_dt_s(&self) -> f32 {
        self.config.physics.dt_s * self.config.decimation as f32
    }

    /// Moves the episode in progress to policy step `step` (the authors'
    /// `init_at_random_ep_len`: after a batch reset, episodes start at random points of their
    /// length, so that time-outs and the zero-command steps do not fall on every world at
    /// once). The command and push clocks move with it; the world is not touched.
    pub fn set_episode_step(&mut self, step: u32) {
        let shift = (step as f32 - self.episode.steps as f32) * self.policy_dt_s();
        self.episode.steps = step;
        self.next_command_s += shift;
        self.next_robot_push_s += shift;
        self.next_object_push_s += shift;
    }

    /// Policy steps of a whole episode (`episode_length_s / policy step`, rounded).
    pub fn max_episode_steps(&self) -> u32 {
        (self.config.episode_length_s / self.policy_dt_s()).round() as u32
    }

    /// The statistics of the episode in progress.
    pub fn episode_stats(&self) -> EpisodeStats {
        self.episode
    }

    /// The gait reward's state (foot timers at the physics rate, swing memories).
    pub fn gait_state(&self) -> &GaitState {
        &self.gait
    }

    /// Why the last finished episode failed (`None`: it timed out, or none finished yet).
    pub fn last_termination(&self) -> Option<Termination> {
        self.last_termination
    }

    /// The velocity tracking errors of the last policy step, as its rewards saw them: planar
    /// `|v_cmd - v|` in the base frame, m/s, `|w_cmd - w_z|`, rad/s, and whether a non-zero
    /// command was in force.
    pub fn tracking_errors(&self) -> (f32, f32, bool) {
        self.tracking
    }

    /// The statistics of the last finished episode.
    pub fn last_episode_stats(&self) -> Option<EpisodeStats> {
        self.last_episode
    }

    /// Adopts the curriculum's stage: command ranges, standing share and zero-command steps,
    /// used from the next command draw on.
    pub fn apply_curriculum(&mut self, curriculum: &Curriculum) {
        self.curriculum.clone_from(curriculum);
    }

    /// Leaks the configured crosstalk fraction of each row's and column's largest force.
    fn apply_crosstalk(&mut self) {
        self.forces
            .add_crosstalk(self.config.sensor_defects.crosstalk);
    }

    /// The chain's output with the dead lines cleared, into `self.masked`.
    fn mask_dead_lines(&mut self) {
        self.masked.copy_from(self.chain.output());
        let cols = self.masked.cols();
        let d = &self.config.sensor_defects;
        let bits = self.masked.bits_mut();
        for &r in &d.dead_rows {
            bits[(r - 1) * cols..r * cols].fill(false);
        }
        for &c in &d.dead_columns {
            for row in bits.chunks_mut(cols) {
                row[c - 1] = false;
            }
        }
    }

    /// Taxel forces of the skin contact now, from the last physics step.
    fn update_taxel_forces(&mut self) -> Result<()> {
        let load_n: f32 = self.contacts.skin_contacts.iter().map(|c| c.1).sum();
        if self.config.skin_contact == SkinContact::Patch
            && load_n > 0.0
            && let (Some(spec), Some(pose)) = (self.object_spec, self.object_in_base())
        {
            let shape = tactile_shape(spec.shape);
            let g = self.replayer.config().gravity_m_s2;
            match self
                .replayer
                .replay(&shape, &pose, f64::from(load_n) / g, &mut self.forces)
            {
                Ok(_) => return Ok(()),
                Err(locotouch_tactile::TactileError::NoSupport) => {}
                Err(e) => return Err(EnvError::Model(format!("tactile replay: {e}"))),
            }
        }
        self.skin_points.clear();
        self.skin_points.extend(
            self.contacts
                .skin_contacts
                .iter()
                .map(|(p, f)| ContactPoint {
                    x_in_base_m: f64::from(p[0]),
                    y_in_base_m: f64::from(p[1]),
                    normal_force_n: f64::from(*f),
                }),
        );
        self.tactile_model
            .forces_from_contacts(&self.skin_points, &mut self.forces)
            .map_err(|e| EnvError::Model(format!("tactile: {e}")))
    }

    /// The state now as one frame of the recording format (v1), with every optional field:
    /// the object pose in the base frame (zeros and identity without an object), the tactile map
    /// the policy sees, joints and their targets, base rates and gravity in the base frame, the
    /// feet in contact during the last control step, the command. Time is the episode time.
    pub fn recorded_frame(&self) -> crate::recording::RecordedFrame {
        let s = self.world.robot_state();
        let inv = rotation_from_wxyz(s.base_quat_wxyz).inverse();
        let to3 = |v: Vector| [f64::from(v.x), f64::from(v.y), f64::from(v.z)];
        let pose = self
            .object_in_base()
            .map_or([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], |p| {
                let q = p.rotation.quaternion();
                let t = p.translation.vector;
                [t.x, t.y, t.z, q.w, q.i, q.j, q.k]
            });
        crate::recording::RecordedFrame {
            t_s: f64::from(self.episode_time_s()),
            object_in_base: pose,
            taxels: self.tactile_map().clone(),
            q: Some(s.q.map(f64::from)),
            dq: Some(s.dq.map(f64::from)),
            q_target: Some(self.targets.map(f64::from)),
            base_ang_vel: Some(to3(inv * Vector::from(s.base_ang_vel_w))),
            gravity: Some(to3(inv * Vector::new(0.0, 0.0, -1.0))),
            base_lin_vel: Some(to3(inv * Vector::from(s.base_lin_vel_w))),
            foot_contact: Some(std::array::from_fn(|f| {
                self.foot_max_force[f] > self.config.foot_contact_n
            })),
            cmd: Some(self.effective_command().map(f64::from)),
        }
    }

    /// The header of a recording of this environment's object (`None` without one).
    pub fn recording_header(&self) -> Option<crate::recording::RecordingHeader> {
        let spec = self.object_spec?;
        // In f32, as the world steps: 4 x 0.005 s gives exactly 50 Hz.
        let control_dt = self.config.decimation as f32 * self.world.config().dt_s;
        Some(crate::recording::RecordingHeader {
            sensor: "go1_back_17x13".into(),
            object: tactile_shape(spec.shape),
            mass_kg: f64::from(spec.mass_kg),
            rate_hz: f64::from(1.0 / control_dt),
        })
    }

    /// The object's pose in the robot's base frame, if there is an object.
    pub fn object_in_base(&self) -> Option<Isometry3<f64>> {
        let o = self.world.object_state()?;
        let r = self.world.robot_state();
        let base_rot = rotation_from_wxyz(r.base_quat_wxyz);
        let d = Vector::from(o.pos_w) - Vector::from(r.base_pos_w);
        let p = base_rot.inverse() * d;
        let q = wxyz(base_rot.inverse() * rotation_from_wxyz(o.quat_wxyz));
        Some(Isometry3::from_parts(
            Translation3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z)),
            UnitQuaternion::from_quaternion(Quaternion::new(
                f64::from(q[0]),
                f64::from(q[1]),
                f64::from(q[2]),
                f64::from(q[3]),
            )),
        ))
    }

    /// The latest tactile map the policy sees (after the signal chain).
    pub fn tactile_map(&self) -> &TaxelMap {
        if self.config.sensor_defects.dead_rows.is_empty()
            && self.config.sensor_defects.dead_columns.is_empty()
        {
            self.chain.output()
        } else {
            &self.masked
        }
    }

    /// The noise-free per-taxel forces of the latest sensor reading (40 Hz), N.
    pub fn taxel_forces(&self) -> &TaxelForces {
        &self.forces
    }

    /// The contact forces of the last physics step.
    pub fn contacts(&self) -> &ContactReadout {
        &self.contacts
    }

    /// Starts a new episode; `Some(curriculum)` adopts that stage first (as
    /// [`TransportEnv::apply_curriculum`]), `None` keeps the one in force (at first the start).
    pub fn reset(&mut self, curriculum: Option<&Curriculum>) -> Result<()> {
        if let Some(c) = curriculum {
            self.apply_curriculum(c);
        }
        let r = self.config.randomization.clone();
        let rng = &mut self.rng;
        let x = sym(rng, r.spawn_xy_m);
        let y = sym(rng, r.spawn_xy_m);
        let mut q = self.config.action.default_joint_pos;
        for v in &mut q {
            *v += sym(rng, r.joint_offset_rad);
        }
        let v = [
            sym(rng, r.spawn_speed_m_s),
            sym(rng, r.spawn_speed_m_s),
            0.0,
        ];
        let added = uniform(rng, r.base_added_mass_kg);
        let (ff, fr) = (
            uniform(rng, r.foot_friction),
            uniform(rng, r.foot_restitution),
        );
        let (bf, br) = (
            uniform(rng, r.base_friction),
            uniform(rng, r.base_restitution),
        );
        self.world.set_base_added_mass(added)?;
        self.world.set_foot_material(ff, fr);
        self.world.set_base_material(bf, br);
        // Degenerate ranges draw nothing (the transport defaults keep their random streams).
        let z0 = r.spawn_z_m + sym(&mut self.rng, r.spawn_z_offset_m);
        let rpy = r.spawn_rpy_rad.map(|range| uniform(&mut self.rng, range));
        let spin = r
            .spawn_ang_vel_rad_s
            .map(|range| uniform(&mut self.rng, range));
        let base_rot = Rotation::from_rotation_z(rpy[2])
            * Rotation::from_rotation_y(rpy[1])
            * Rotation::from_rotation_x(rpy[0]);
        self.world.place_robot([x, y, z0], wxyz(base_rot), &q, v)?;
        if spin.iter().any(|w| *w != 0.0) {
            self.world.push_robot_with_spin([0.0; 3], spin);
        }
        if self.config.task == Task::Transport {
            let spec = self.sample_object();
            let o = &self.config.objects;
            let rng = &mut self.rng;
            let ox = uniform(rng, o.x_m);
            let oy = uniform(rng, o.y_m);
            let yaw = uniform(rng, o.yaw_rad);
            let gap = uniform(rng, o.drop_m);
            // Cylinders also spin about their own axis (the authors' pitch U(-pi, pi)).
            let spin = if o.kind == ObjectKind::Cylinder {
                rng.random_range(-std::f32::consts::PI..std::f32::consts::PI)
            } else {
                0.0
            };
            let z = z0 + self.world.spec().skin_top_z_m + gap + spec.shape.rest_height_m();
            let rot = Rotation::from_rotation_z(yaw) * Rotation::from_rotation_y(spin);
            if self.object_spec.is_some_and(|s| s.shape == spec.shape) && self.world.has_object() {
                self.world.place_object([x + ox, y + oy, z], wxyz(rot), v);
                self.world
                    .set_object_material(spec.friction, spec.restitution, spec.mass_kg)?;
            } else {
                self.world
                    .set_object(&spec, [x + ox, y + oy, z], wxyz(rot), v)?;
            }
            self.object_spec = Some(spec);
        } else {
            self.world.remove_object();
        }
        self.resample_command();
        self.next_command_s = self.config.commands.resample_s;
        let (ri, oi) = (
            self.config.pushes.robot_interval_s,
            self.config.pushes.object_interval_s,
        );
        self.next_robot_push_s = uniform(&mut self.rng, ri);
        self.next_object_push_s = uniform(&mut self.rng, oi);
        self.scaled_action = [0.0; NUM_JOINTS];
        self.targets = q;
        self.ddq = [0.0; NUM_JOINTS];
        self.object_touched = false;
        self.gait.reset();
        self.episode = EpisodeStats::default();
        self.chain.reset(self.world.time_s());
        self.world.contacts_into(&mut self.contacts);
        let (p, o) = self.frames(&self.world.robot_state());
        self.obs.reset(&p, o.as_ref());
        Ok(())
    }

    fn sample_object(&mut self) -> ObjectSpec {
        let o = self.config.objects.clone();
        let rng = &mut self.rng;
        let shape = match o.kind {
            ObjectKind::Cylinder => ObjectShape::Cylinder {
                radius_m: uniform(rng, o.radius_m),
                length_m: uniform(rng, o.length_m),
            },
            ObjectKind::Sphere => ObjectShape::Sphere {
                radius_m: uniform(rng, o.radius_m),
            },
            ObjectKind::Box => ObjectShape::Box {
                size_m: [
                    uniform(rng, o.length_m).min(0.25),
                    uniform(rng, o.length_m),
                    uniform(rng, o.box_height_m),
                ],
            },
        };
        ObjectSpec {
            shape,
            mass_kg: (o.base_mass_kg + uniform(rng, o.added_mass_kg)).max(0.05),
            friction: uniform(rng, o.friction),
            restitution: uniform(rng, o.restitution),
        }
    }

    /// A new command from the curriculum in force (zero with its standing share).
    fn resample_command(&mut self) {
        self.command = self.curriculum.sample(&mut self.rng);
    }

    fn effective_command(&self) -> [f32; 3] {
        if self.episode.steps < self.curriculum.zero_command_steps() {
            [0.0; 3]
        } else {
            self.command
        }
    }

    /// Proprioceptive and (if touched) object frames from the current state.
    fn frames(&self, s: &RobotState) -> (ProprioFrame, Option<ObjectFrame>) {
        let rot = rotation_from_wxyz(s.base_quat_wxyz);
        let inv = rot.inverse();
        let ang = inv * Vector::from(s.base_ang_vel_w);
        let g = inv * Vector::new(0.0, 0.0, -1.0);
        let mut p = ProprioFrame {
            command: self.effective_command(),
            base_ang_vel_in_base: ang.into(),
            projected_gravity_in_base: g.into(),
            last_action: self.scaled_action,
            ..ProprioFrame::default()
        };
        for k in 0..NUM_JOINTS {
            p.joint_pos_rel[k] = s.q[k] - self.config.action.default_joint_pos[k];
            p.joint_vel[k] = s.dq[k];
        }
        let object = if self.config.observations.object_state && self.object_touched {
            self.world.object_state().map(|o| {
                let rel = inv * (Vector::from(o.pos_w) - Vector::from(s.base_pos_w));
                let vel = inv * (Vector::from(o.lin_vel_w) - Vector::from(s.base_lin_vel_w));
                let q = inv * rotation_from_wxyz(o.quat_wxyz);
                let w = inv * (Vector::from(o.ang_vel_w) - Vector::from(s.base_ang_vel_w));
                ObjectFrame {
                    pos_in_base: rel.into(),
                    lin_vel_in_base: vel.into(),
                    quat_wxyz_in_base: wxyz(q),
                    ang_vel_in_base: w.into(),
                }
            })
        } else {
            None
        };
        (p, object)
    }

    /// Width of the actor's input: proprioception plus the object state when enabled.
    pub fn actor_dim(&self) -> usize {
        if self.config.observations.object_state {
            self.obs.teacher_dim()
        } else {
            self.obs.proprio_dim()
        }
    }

    /// Width of the critic's input (always with the object state in transport; plus
    /// [`PRIVILEGED_CRITIC_DIM`] with [`ObservationSet::critic_privileged`]).
    pub fn critic_dim(&self) -> usize {
        let base = if self.config.task == Task::Transport {
            self.obs.teacher_dim()
        } else {
            self.obs.proprio_dim()
        };
        base + self.privileged_dim()
    }

    fn privileged_dim(&self) -> usize {
        if self.config.observations.critic_privileged {
            PRIVILEGED_CRITIC_DIM
        } else {
            0
        }
    }

    /// Width of the tactile group (2 x rows x cols, 0 when disabled).
    pub fn tactile_dim(&self) -> usize {
        if self.config.observations.tactile {
            2 * self.tactile_model.layout().len()
        } else {
            0
        }
    }

    /// Writes the actor input (proprioception, then object state if enabled).
    pub fn write_actor(&self, out: &mut [f32]) -> Result<()> {
        if self.config.observations.object_state {
            self.obs.write_teacher(out)
        } else {
            self.obs.write_proprio(out)
        }
    }

    /// Writes the noise-free critic input (`critic_dim` values).
    pub fn write_critic(&self, out: &mut [f32]) -> Result<()> {
        let extra = self.privileged_dim();
        crate::error::check_size("critic observation", self.critic_dim(), out.len())?;
        let (base, privileged) = out.split_at_mut(out.len() - extra);
        if self.config.task == Task::Transport {
            self.obs.write_critic(base)?;
        } else {
            self.obs.write_critic_proprio(base)?;
        }
        if extra > 0 {
            self.write_privileged(privileged);
        }
        Ok(())
    }

    /// The privileged block of [`ObservationSet::critic_privileged`].
    fn write_privileged(&self, out: &mut [f32]) {
        let s = self.world.robot_state();
        let v_b = rotation_from_wxyz(s.base_quat_wxyz).inverse() * Vector::from(s.base_lin_vel_w);
        let timers = self.gait.timers();
        let (contact, air_s, contact_s) = (timers.in_contact(), timers.air_s(), timers.contact_s());
        let mut k = 0;
        let mut put = |v: f32| {
            out[k] = v;
            k += 1;
        };
        for v in [v_b.x, v_b.y, v_b.z] {
            put(2.0 * v);
        }
        put(s.base_pos_w[2] - self.config.base_height_target_m);
        for c in contact {
            put(if c { 1.0 } else { 0.0 });
        }
        for t in air_s.into_iter().chain(contact_s) {
            put(t.clamp(0.0, 1.0) as f32);
        }
    }

    /// Writes the tactile group: the delayed binary map, twice (the authors' two channels).
    pub fn write_tactile(&self, out: &mut [f32]) -> Result<()> {
        self.tactile_map()
            .write_f32(2, out)
            .map_err(|e| EnvError::Model(format!("tactile: {e}")))
    }

    /// One policy step: applies `action` (12 raw values) for `decimation` physics steps, then
    /// evaluates rewards and terminations. Does not reset; see [`TransportEnv::reset`].
    pub fn step(&mut self, action: &[f32]) -> Result<StepInfo> {
        let last = self.scaled_action;
        self.config
            .action
            .apply(action, &mut self.scaled_action, &mut self.targets)?;
        let dt = self.config.physics.dt_s;
        self.foot_max_force = [0.0; 4];
        let mut limb_max = std::mem::take(&mut self.limb_max);
        limb_max.clear();
        let mut hip_max = 0.0f32;
        let mut trunk_max = 0.0f32;
        let mut dq_before = self.world.joint_velocities();
        for _ in 0..self.config.decimation {
            self.world.step(&self.targets)?;
            self.read_contacts_and_skin()?;
            let dq = self.world.joint_velocities();
            for ((a, now), before) in self.ddq.iter_mut().zip(&dq).zip(&dq_before) {
                *a = (now - before) / dt;
            }
            dq_before = dq;
            // The foot timers run at the physics rate (the authors' contact sensor, 5 ms):
            // f_sym's tolerance band is only 2-3 policy steps wide.
            let down: [bool; 4] =
                std::array::from_fn(|f| self.contacts.foot_force_n[f] > self.config.foot_contact_n);
            self.gait.advance(down, f64::from(dt));
            for f in 0..4 {
                self.foot_max_force[f] = self.foot_max_force[f].max(self.contacts.foot_force_n[f]);
            }
            limb_max.resize(self.contacts.limb_force_n.len(), 0.0);
            for (m, f) in limb_max.iter_mut().zip(&self.contacts.limb_force_n) {
                *m = m.max(*f);
            }
            hip_max = hip_max.max(self.contacts.hip_max_force_n);
            trunk_max = trunk_max.max(self.contacts.trunk_force_n);
        }
        self.check_finite()?;
        self.episode.steps += 1;
        let t = self.episode_time_s();
        // Commands and pushes on their own clocks.
        if t >= self.next_command_s {
            self.resample_command();
            self.next_command_s += self.config.commands.resample_s;
        }
        if t >= self.next_robot_push_s {
            let p = self.config.pushes.robot_m_s;
            let rng = &mut self.rng;
            let d = [sym(rng, p[0]), sym(rng, p[1]), sym(rng, p[2])];
            let w = self
                .config
                .pushes
                .robot_rad_s
                .map(|range| uniform(rng, range));
            self.world.push_robot_with_spin(d, w);
            self.next_robot_push_s += uniform(&mut self.rng, self.config.pushes.robot_interval_s);
        }
        if t >= self.next_object_push_s && self.world.has_object() {
            let (l, a) = (
                self.config.pushes.object_m_s,
                self.config.pushes.object_rad_s,
            );
            let rng = &mut self.rng;
            let lin = [sym(rng, l[0]), sym(rng, l[1]), sym(rng, l[2])];
            let ang = [sym(rng, a[0]), sym(rng, a[1]), sym(rng, a[2])];
            self.world.push_object(lin, ang);
            self.next_object_push_s += uniform(&mut self.rng, self.config.pushes.object_interval_s);
        }
        // After the pushes: rewards and observations see the pushed velocities.
        let state = self.world.robot_state();
        let info = self.evaluate(&state, &last, &limb_max, hip_max, trunk_max);
        self.limb_max = limb_max;
        let (p, o) = self.frames(&state);
        self.obs.push(&p, o.as_ref());
        if info.terminated || info.truncated {
            self.last_episode = Some(self.episode);
            self.last_termination = info.termination;
        }
        Ok(info)
    }

    /// Runs the tactile chain after a physics step (when tactile observations are on).
    fn sense_skin(&mut self) -> Result<()> {
        if self.config.observations.tactile {
            if self.chain.reading_due(self.world.time_s()) {
                self.update_taxel_forces()?;
                if !self.config.sensor_defects.is_empty() {
                    self.apply_crosstalk();
                }
            }
            self.chain
                .step(self.world.time_s(), &self.forces)
                .map_err(|e| EnvError::Model(format!("tactile: {e}")))?;
            if !self.config.sensor_defects.is_empty() {
                self.mask_dead_lines();
            }
        }
        Ok(())
    }

    /// Puts the episode's object back on the skin, centred and square to the base, 1 cm above
    /// it and at rest, wherever the robot stands now (an operator loading the robot). Does
    /// nothing without an object (locomotion task).
    pub fn place_object_on_back(&mut self) -> Result<()> {
        let Some(spec) = self.object_spec else {
            return Ok(());
        };
        let s = self.world.robot_state();
        let rot = rotation_from_wxyz(s.base_quat_wxyz);
        let up = self.world.spec().skin_top_z_m + spec.shape.rest_height_m() + 0.01;
        let pos = Vector::from(s.base_pos_w) + rot * Vector::new(0.0, 0.0, up);
        self.world
            .place_object(pos.into(), wxyz(rot), s.base_lin_vel_w);
        Ok(())
    }

    /// One physics step driven by a low-level motor command per joint (gains included), as a
    /// hardware-in-the-loop simulator needs: the world steps, the contacts are read and the
    /// skin's signal chain runs; no rewards, commands, pushes or terminations. Read the
    /// results with [`TransportEnv::world`], [`TransportEnv::contacts`] and
    /// [`TransportEnv::tactile_map`].
    pub fn step_motors(&mut self, commands: &[MotorCommand; NUM_JOINTS]) -> Result<()> {
        self.world.step_motors(commands)?;
        self.read_contacts_and_skin()?;
        self.check_finite()
    }

    /// After a physics step: the contacts, the object's first touch, the skin.
    fn read_contacts_and_skin(&mut self) -> Result<()> {
        self.world.contacts_into(&mut self.contacts);
        if self.contacts.object_on_robot {
            self.object_touched = true;
        }
        self.sense_skin()
    }

    fn check_finite(&self) -> Result<()> {
        if self.world.is_finite() {
            Ok(())
        } else {
            Err(EnvError::NonFinite {
                time_s: self.world.time_s(),
            })
        }
    }

    fn evaluate(
        &mut self,
        s: &RobotState,
        last: &[f32; NUM_JOINTS],
        limb_max: &[f32],
        hip_max: f32,
        trunk_max: f32,
    ) -> StepInfo {
        let c = &self.config;
        let rot = rotation_from_wxyz(s.base_quat_wxyz);
        let inv = rot.inverse();
        let v_b = inv * Vector::from(s.base_lin_vel_w);
        let w_b = inv * Vector::from(s.base_ang_vel_w);
        let g_b = inv * Vector::new(0.0, 0.0, -1.0);
        let cmd = self.effective_command();
        let zero = cmd.iter().all(|v| v.abs() < 1e-6);
        let sigma = c.commands.tracking_sigma;
        let feet = self.world.feet();
        let foot_speed: [f32; 4] = feet.map(|(_, v)| (v[0] * v[0] + v[1] * v[1]).sqrt());
        let foot_z: [f32; 4] = feet.map(|(p, _)| p[2]);
        let planar_speed = (v_b.x * v_b.x + v_b.y * v_b.y).sqrt();
        let dt_policy = self.policy_dt_s();
        // Object quantities.
        let object = self.world.object_state();
        let (mut obj_terms, mut object_xy_yaw) = ([0.0f32; 6], None);
        let mut object_below = false;
        let mut object_rolled = false;
        if let Some(o) = object {
            let rel_w = Vector::from(o.pos_w) - Vector::from(s.base_pos_w);
            let rel = inv * rel_w;
            let vel = inv * (Vector::from(o.lin_vel_w) - Vector::from(s.base_lin_vel_w));
            let wrel = inv * (Vector::from(o.ang_vel_w) - Vector::from(s.base_ang_vel_w));
            let q_rel = inv * rotation_from_wxyz(o.quat_wxyz);
            // Gravity seen in the object's frame: its y component is the cylinder axis' tilt.
            let g_o = rotation_from_wxyz(o.quat_wxyz).inverse() * Vector::new(0.0, 0.0, -1.0);
            let axis_w = rotation_from_wxyz(o.quat_wxyz) * Vector::Y;
            let yaw_rel = {
                let a = q_rel * Vector::Y;
                -a.x.atan2(a.y)
            };
            obj_terms = [
                rewards::object_xy_position((rel_w.x * rel_w.x + rel_w.y * rel_w.y).sqrt(), zero),
                vel.z * vel.z,
                g_o.y * g_o.y,
                wrel.x * wrel.x,
                rewards::object_yaw_alignment(yaw_rel, zero),
                rewards::object_dangerous_state(
                    rel.into(),
                    (vel.x * vel.x + vel.y * vel.y).sqrt(),
                    &c.danger,
                ),
            ];
            let yaw = rot.to_euler(rapier3d::glamx::EulerRot::ZYX).0;
            let (sy, cy) = yaw.sin_cos();
            object_xy_yaw = Some([
                f64::from(cy * rel_w.x + sy * rel_w.y),
                f64::from(-sy * rel_w.x + cy * rel_w.y),
            ]);
            object_below = o.pos_w[2] < s.base_pos_w[2];
            object_rolled = matches!(
                self.object_spec.map(|s| s.shape),
                Some(ObjectShape::Cylinder { .. })
            ) && axis_w.z.abs().clamp(0.0, 1.0).asin()
                > c.terminations.object_roll_rad;
        }
        let lin_error = ((cmd[0] - v_b.x).powi(2) + (cmd[1] - v_b.y).powi(2)).sqrt();
        let ang_error = (cmd[2] - w_b.z).abs();
        self.tracking = (lin_error, ang_error, !zero);
        let task = TaskState {
            lin_vel_error_xy_m_s: f64::from(lin_error),
            ang_vel_error_z_rad_s: f64::from(ang_error),
            object_xy_in_yaw_frame_m: object_xy_yaw,
        };
        let gait = self
            .gait_reward
            .evaluate(&mut self.gait, cmd.map(f64::from), &task)
            .gait as f32;
        // Terminations, the first that holds named.
        let tilt = (-g_b.z).clamp(-1.0, 1.0).acos();
        let termination = if tilt > c.terminations.max_tilt_rad {
            Some(Termination::Tilt)
        } else if s.base_pos_w[2] < c.terminations.min_base_height_m {
            Some(Termination::BaseHeight)
        } else if hip_max > c.terminations.hip_force_n {
            Some(Termination::HipContact)
        } else if c.task == Task::LocomotionOnly && trunk_max > c.terminations.trunk_force_n {
            Some(Termination::TrunkContact)
        } else if c.task == Task::Transport && object_below {
            Some(Termination::ObjectBelow)
        } else if c.task == Task::Transport && object_rolled {
            Some(Termination::ObjectRolled)
        } else {
            None
        };
        let terminated = termination.is_some();
        let truncated = !terminated && self.episode_time_s() >= c.episode_length_s - 1e-6;
        let ranges = self.world.joint_ranges();
        let raw = [
            if terminated { 0.0 } else { 1.0 },
            rewards::track_lin_vel_xy([cmd[0], cmd[1]], [v_b.x, v_b.y], sigma),
            rewards::track_ang_vel_z(cmd[2], w_b.z, sigma),
            rewards::foot_slip(self.foot_max_force, foot_speed, 0.5),
            rewards::foot_dragging(foot_z, foot_speed, 0.03, 0.1),
            gait,
            rewards::base_height(s.base_pos_w[2], c.base_height_target_m),
            rewards::base_z_velocity(s.base_lin_vel_w[2]),
            rewards::base_roll_pitch_angle(g_b.into()),
            rewards::base_roll_pitch_velocity(w_b.into()),
            rewards::joint_position_limit(&s.q, &ranges, 0.95),
            rewards::joint_position(
                &s.q,
                &c.action.default_joint_pos,
                zero,
                planar_speed,
                5.0,
                0.3,
            ),
            rewards::l2(self.ddq),
            rewards::l2(s.dq),
            rewards::l2(s.tau),
            rewards::action_rate(&self.scaled_action, last),
            rewards::body_collisions(limb_max, 0.1),
            obj_terms[0],
            obj_terms[1],
            obj_terms[2],
            obj_terms[3],
            obj_terms[4],
            obj_terms[5],
        ];
        let named = c.rewards.named();
        let mut terms = [0.0f32; NUM_REWARD_TERMS];
        for i in 0..NUM_REWARD_TERMS {
            let v = named[i].1 * raw[i] * dt_policy;
            terms[i] = if v.is_finite() { v } else { 0.0 };
        }
        self.episode.lin_tracking_sum += terms[1];
        self.episode.ang_tracking_sum += terms[2];
        StepInfo {
            reward: terms.iter().sum(),
            terms,
            terminated,
            truncated,
            termination,
        }
    }
}
