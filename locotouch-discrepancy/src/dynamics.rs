//! Dynamics tier: short rollouts of the rapier world from recorded states with the recorded
//! joint targets, compared with the recorded joints and foot contacts (multiple shooting).
//!
//! Every `segment_steps` control steps the world is reset to the recorded state (joint angles
//! and rates; base roll and pitch from the recorded gravity, its height from the feet in
//! contact, which rest on the ground on average; its velocities; the object at its recorded
//! pose), primed with the recorded targets for the actuator delay line, and rolled out over
//! the segment. The gap is the mean over segments of the normalised squared joint error
//! (0.05 rad, 1 rad/s) plus the share of foot contacts that disagree. Candidates
//! (`actuator_latency`, `foot_compliance`, `foot_friction`, `base_mass`, `rotor_inertia`) are
//! fitted on alternating segments and accepted on the others.

use serde::{Deserialize, Serialize};

use super::diagnose::mean;

use crate::error::{DiscrepancyError, Result};
use locotouch_env::recording::{RecordedFrame, RecordingHeader};
use locotouch_env::world::{
    ContactReadout, MaterialCombine, ObjectShape, ObjectSpec, PhysicsConfig, World,
};
use locotouch_env::world::{mul_wxyz as quat_mul, rotate_wxyz as rotate};
use locotouch_env::{NUM_JOINTS, default_joint_pos};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The dynamics model a rollout runs: the Go1 world with these changes. Defaults are the
/// model file's robot (no actuator delay, its feet, foot friction 0.8, no added mass, its
/// rotor inertia 0.01 kg m^2 on every joint, as a real Go1 has rotors).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DynamicsModel {
    /// Actuator latency, s (whole physics steps of 5 ms). Default 0.
    pub actuator_latency_s: f64,
    /// How much further a compliant foot reaches, m (added to the foot spheres). Default 0.
    pub foot_radius_offset_m: f64,
    /// Foot friction coefficient (times the ground's 1.0). Default 0.8.
    pub foot_friction: f64,
    /// Mass added to the trunk, kg. Default 0.
    pub base_mass_delta_kg: f64,
    /// Reflected rotor inertia of every joint, kg m^2 (`PhysicsConfig::armature_kg_m2`).
    /// Default 0.01, the model file's.
    pub armature_kg_m2: f64,
    /// The object on the back. Default a lying cylinder, r 0.05 m, 0.3 m long, 1 kg;
    /// [`DynamicsModel::with_recorded_object`] takes a recording's.
    pub object: ObjectSpec,
}

impl Default for DynamicsModel {
    fn default() -> Self {
        Self {
            actuator_latency_s: 0.0,
            foot_radius_offset_m: 0.0,
            foot_friction: 0.8,
            base_mass_delta_kg: 0.0,
            armature_kg_m2: 0.01,
            object: object_spec(),
        }
    }
}

/// One candidate dynamics effect, in the report's form
/// `{"name": "actuator_latency", "parameters": {"seconds": 0.015}}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(
    tag = "name",
    content = "parameters",
    rename_all = "snake_case",
    deny_unknown_fields
)]
pub enum DynamicsEffect {
    /// The motors act on targets `seconds` late.
    ActuatorLatency {
        /// Delay, s.
        seconds: f64,
    },
    /// Compliant feet touch down early.
    FootCompliance {
        /// Extra reach of the foot, m.
        early_touchdown_m: f64,
    },
    /// The feet grip differently.
    FootFriction {
        /// Friction coefficient.
        coefficient: f64,
    },
    /// The robot is heavier or lighter.
    BaseMass {
        /// Mass added to the trunk, kg.
        delta_kg: f64,
    },
    /// The motors' rotors are heavier or lighter (the reflected inertia of every joint).
    RotorInertia {
        /// Reflected rotor inertia, kg m^2.
        kg_m2: f64,
    },
}

impl DynamicsEffect {
    /// The effect's name in reports.
    pub fn name(&self) -> &'static str {
        match self {
            Self::ActuatorLatency { .. } => "actuator_latency",
            Self::FootCompliance { .. } => "foot_compliance",
            Self::FootFriction { .. } => "foot_friction",
            Self::BaseMass { .. } => "base_mass",
            Self::RotorInertia { .. } => "rotor_inertia",
        }
    }

    /// The effect's one parameter, in its unit (s, m, the coefficient, kg or kg m^2).
    pub fn parameter(&self) -> f64 {
        match *self {
            Self::ActuatorLatency { seconds } => seconds,
            Self::FootCompliance { early_touchdown_m } => early_touchdown_m,
            Self::FootFriction { coefficient } => coefficient,
            Self::BaseMass { delta_kg } => delta_kg,
            Self::RotorInertia { kg_m2 } => kg_m2,
        }
    }
}

impl DynamicsModel {
    /// This model carrying the object a recording's header names (its shape and mass; the
    /// surface stays this model's).
    pub fn with_recorded_object(&self, header: &RecordingHeader) -> Self {
        let shape = locotouch_env::env::world_shape(header.object);
        let mut m = self.clone();
        m.object.shape = shape;
        m.object.mass_kg = header.mass_kg as f32;
        m
    }

    /// This model with `effect` in place (each effect sets its parameter).
    pub fn with(&self, effect: &DynamicsEffect) -> Self {
        let mut m = self.clone();
        match *effect {
            DynamicsEffect::ActuatorLatency { seconds } => m.actuator_latency_s = seconds,
            DynamicsEffect::FootCompliance { early_touchdown_m } => {
                m.foot_radius_offset_m = early_touchdown_m;
            }
            DynamicsEffect::FootFriction { coefficient } => m.foot_friction = coefficient,
            DynamicsEffect::BaseMass { delta_kg } => m.base_mass_delta_kg = delta_kg,
            DynamicsEffect::RotorInertia { kg_m2 } => m.armature_kg_m2 = kg_m2,
        }
        m
    }

    /// The Go1 world under this model: the robot's own actuator limits (the model file's
    /// torques, 23.7 / 23.7 / 35.55 N m, and unitree_ros' velocities), since the tier models
    /// a real Go1, not the authors' training actuator; without self-collisions and with
    /// [`MaterialCombine::MultiplyMax`], as the tier was built and tested (with PhysX's rules
    /// its foot-compliance fit halves: 4 mm for a hidden 8 mm).
    pub fn world(&self) -> Result<World> {
        let mut w = World::go1(PhysicsConfig {
            actuator_latency_s: self.actuator_latency_s as f32,
            torque_limit_nm: None,
            velocity_limit_rad_s: [30.1, 30.1, 20.06],
            self_collisions: false,
            materials: MaterialCombine::MultiplyMax,
            armature_kg_m2: [self.armature_kg_m2 as f32; 3],
            ..PhysicsConfig::default()
        })?;
        w.set_foot_material(self.foot_friction as f32, 0.0);
        w.set_base_added_mass(self.base_mass_delta_kg as f32)?;
        w.set_foot_radius_offset(self.foot_radius_offset_m as f32)?;
        Ok(w)
    }
}

/// Physics steps per control step (50 Hz policy, 5 ms physics).
const DECIMATION: usize = 4;
/// Normalisers of the joint error: 0.05 rad, 1 rad/s.
const Q_SCALE: f64 = 0.05;
const DQ_SCALE: f64 = 1.0;
/// A foot is in contact above this force, N.
const CONTACT_N: f32 = 1.0;

fn object_spec() -> ObjectSpec {
    ObjectSpec {
        shape: ObjectShape::Cylinder {
            radius_m: 0.05,
            length_m: 0.3,
        },
        mass_kg: 1.0,
        friction: 0.9,
        restitution: 0.0,
    }
}

/// The fields a dynamics frame needs.
#[derive(Clone)]
struct DynFrame {
    q: [f32; NUM_JOINTS],
    dq: [f32; NUM_JOINTS],
    q_target: [f32; NUM_JOINTS],
    gravity: [f32; 3],
    base_lin_vel: [f32; 3],
    base_ang_vel: [f32; 3],
    foot_contact: [bool; 4],
    object_in_base: [f32; 7],
}

fn missing(frame: usize, field: &str) -> DiscrepancyError {
    DiscrepancyError::Recording {
        line: frame + 2,
        field: field.to_string(),
        message: "the dynamics tier needs this field in every frame".into(),
    }
}

/// Where the tier's base velocities came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaseVelocitySource {
    /// The recording's `base_lin_vel` (a simulator's, or a motion-capture system's).
    Recorded,
    /// Estimated by leg odometry ([`super::leg_odometry`]): the recording has no
    /// `base_lin_vel`, as a real Go1's has not.
    LegOdometry,
}

/// The frames the tier needs, with the base velocity estimated by leg odometry where the
/// recording has none.
fn dyn_frames_estimated(frames: &[RecordedFrame]) -> Result<(Vec<DynFrame>, BaseVelocitySource)> {
    if frames.iter().all(|f| f.base_lin_vel.is_some()) {
        return Ok((dyn_frames(frames)?, BaseVelocitySource::Recorded));
    }
    let v = super::leg_odometry(
        frames,
        1.0 / (DECIMATION as f64 * 0.005),
        &super::LegOdometryConfig::default(),
    )?;
    let mut out = dyn_frames_with(frames, true)?;
    for (f, v) in out.iter_mut().zip(v) {
        f.base_lin_vel = v.map(|x| x as f32);
    }
    Ok((out, BaseVelocitySource::LegOdometry))
}

fn dyn_frames(frames: &[RecordedFrame]) -> Result<Vec<DynFrame>> {
    dyn_frames_with(frames, false)
}

/// The frames' dynamics fields; with `estimated_velocity`, `base_lin_vel` may be missing (it
/// is left zero for the caller to fill).
fn dyn_frames_with(frames: &[RecordedFrame], estimated_velocity: bool) -> Result<Vec<DynFrame>> {
    let f32s = |v: &[f64]| -> Vec<f32> { v.iter().map(|x| *x as f32).collect() };
    frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let arr12 = |v: Option<[f64; 12]>, name| -> Result<[f32; 12]> {
                let v = v.ok_or_else(|| missing(i, name))?;
                Ok(std::array::from_fn(|k| v[k] as f32))
            };
            let arr3 = |v: Option<[f64; 3]>, name| -> Result<[f32; 3]> {
                let v = v.ok_or_else(|| missing(i, name))?;
                Ok(std::array::from_fn(|k| v[k] as f32))
            };
            let o = f32s(&f.object_in_base);
            Ok(DynFrame {
                q: arr12(f.q, "q")?,
                dq: arr12(f.dq, "dq")?,
                q_target: arr12(f.q_target, "q_target")?,
                gravity: arr3(f.gravity, "gravity")?,
                base_lin_vel: if estimated_velocity {
                    [0.0; 3]
                } else {
                    arr3(f.base_lin_vel, "base_lin_vel")?
                },
                base_ang_vel: arr3(f.base_ang_vel, "base_ang_vel")?,
                foot_contact: f.foot_contact.ok_or_else(|| missing(i, "foot_contact"))?,
                object_in_base: std::array::from_fn(|k| o[k]),
            })
        })
        .collect()
}

/// The height, in the frame the robot was placed in, at which the ground goes under the feet
/// centred at `feet_w` with `radii`: the mean lowest point of the feet in contact, or the
/// lowest foot's when none is. The mean, not the lowest of them: each foot's height
/// carries the recorded joints' measurement noise, and the lowest foot in contact is the one
/// whose noise points down, so resting it on the ground lifts the robot by that noise (with
/// the generator's 0.002 rad, about as much as a few millimetres of foot compliance: over 15
/// recordings of a hidden 8 mm, the diagnosis named it within 2 mm in 8 with the lowest foot,
/// in 11 with the mean).
fn ground_level(feet_w: &[[f32; 3]; 4], radii: &[f32; 4], contact: &[bool; 4]) -> f32 {
    let bottoms = feet_w.iter().zip(radii).map(|(p, r)| p[2] - r);
    let (sum, n) = bottoms
        .clone()
        .zip(contact)
        .filter(|(_, c)| **c)
        .fold((0.0f32, 0u32), |(s, n), (b, _)| (s + b, n + 1));
    if n > 0 {
        sum / n as f32
    } else {
        bottoms.fold(f32::INFINITY, f32::min)
    }
}

/// Resets `world` into recorded frame `f` (see the module docs).
fn reset_to(world: &mut World, object: &ObjectSpec, f: &DynFrame) -> Result<()> {
    let g = f.gravity;
    let pitch = g[0].clamp(-1.0, 1.0).asin();
    let roll = (-g[1]).atan2(-g[2]);
    let quat = locotouch_env::world::wxyz_from_roll_pitch(roll, pitch);
    world.place_robot([0.0, 0.0, 1.0], quat, &f.q, [0.0; 3])?;
    let feet_w = world.feet().map(|(p, _)| p);
    let z = 1.0 - ground_level(&feet_w, &world.foot_radii_m(), &f.foot_contact);
    let v_w = rotate(quat, f.base_lin_vel);
    world.place_robot([0.0, 0.0, z], quat, &f.q, v_w)?;
    world.set_robot_velocities(&f.dq, v_w, rotate(quat, f.base_ang_vel))?;
    let o = f.object_in_base;
    let p = rotate(quat, [o[0], o[1], o[2]]);
    world.set_object(
        object,
        [p[0], p[1], p[2] + z],
        quat_mul(quat, [o[3], o[4], o[5], o[6]]),
        v_w,
    )?;
    Ok(())
}

/// Resets `world` into `frames[k]` and primes its actuator delay line with the targets of the
/// frames before (up to four), each held over its physics steps.
fn reset_and_prime(
    world: &mut World,
    object: &ObjectSpec,
    frames: &[DynFrame],
    k: usize,
) -> Result<()> {
    reset_to(world, object, &frames[k])?;
    let past: Vec<[f32; NUM_JOINTS]> = frames[k.saturating_sub(4)..=k]
        .iter()
        .flat_map(|f| std::iter::repeat_n(f.q_target, DECIMATION))
        .collect();
    world.prime_targets(&past);
    Ok(())
}

/// One control step (its physics steps) towards `target`; returns each foot's peak contact
/// force over it, N.
fn control_step(
    world: &mut World,
    target: &[f32; NUM_JOINTS],
    readout: &mut ContactReadout,
) -> Result<[f32; 4]> {
    let mut foot_max = [0.0f32; 4];
    for _ in 0..DECIMATION {
        world.step(target)?;
        world.contacts_into(readout);
        for (m, x) in foot_max.iter_mut().zip(readout.foot_force_n) {
            *m = m.max(x);
        }
    }
    Ok(foot_max)
}

/// The error of one segment: rollout from `frames[k]` over `steps` control steps.
fn segment_error(
    world: &mut World,
    object: &ObjectSpec,
    frames: &[DynFrame],
    k: usize,
    steps: usize,
) -> Result<f64> {
    reset_and_prime(world, object, frames, k)?;
    let mut readout = ContactReadout::default();
    let mut err = 0.0;
    for f in &frames[k + 1..=k + steps] {
        let foot_max = control_step(world, &f.q_target, &mut readout)?;
        let s = world.robot_state();
        let mut e = 0.0;
        for j in 0..NUM_JOINTS {
            let dq = f64::from(s.q[j] - f.q[j]) / Q_SCALE;
            let dv = f64::from(s.dq[j] - f.dq[j]) / DQ_SCALE;
            e += dq * dq + dv * dv;
        }
        let contacts = foot_max
            .iter()
            .zip(f.foot_contact)
            .filter(|(m, c)| (**m > CONTACT_N) != *c)
            .count();
        err += e / (2 * NUM_JOINTS) as f64 + contacts as f64 / 4.0;
    }
    Ok(err / steps as f64)
}

/// Settings of the dynamics diagnosis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DynamicsDiagnosisConfig {
    /// Control steps per rollout segment. Default 10 (0.2 s at 50 Hz).
    pub segment_steps: usize,
    /// Most effects added. Default 3.
    pub max_effects: usize,
    /// Seed of the noise-floor recording.
    pub seed: u64,
    /// Calibrate the feet's friction (default true): engines and real feet grip differently
    /// from the model file's coefficient (MuJoCo's soft cone at 0.8 acts as about 0.6 here),
    /// so the friction is fitted on the final model and reported apart as the calibration,
    /// never as an effect. Set false when `baseline` already carries a calibration (fitted on
    /// a healthy recording of the same robot): a friction that differs from it is then an
    /// effect.
    pub calibrate: bool,
    /// What a healthy recording of the same robot gave ([`dynamics_reference`]): its model
    /// (calibration and effects) becomes the baseline, so what differs from it is an effect
    /// (a friction included), and its model-form floor is set apart from the effects. Default
    /// none: the model-form floor is then unknown, and any difference of engine counts as
    /// unexplained.
    pub reference: Option<DynamicsReference>,
}

/// What the dynamics tier measures on a healthy recording of a robot, to diagnose its other
/// recordings against: the robot's fitted model and the model-form floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsReference {
    /// The healthy robot's model: the baseline with the calibrated foot friction and the
    /// effects the healthy recording itself showed (a deployment stack's own latency, say).
    pub model: DynamicsModel,
    /// The effects named on the healthy recording, in the order added.
    pub effects: Vec<DynamicsEffect>,
    /// Held-out gap of that model on the healthy recording.
    pub gap: f64,
    /// Its noise floor there.
    pub noise_floor: f64,
    /// The gap above the noise floor: what the model's form (another engine's or the real
    /// robot's contacts and joints) leaves that no effect explains.
    pub model_form_floor: f64,
}

/// Measures the model and the model-form floor of a robot on `frames`, a recording of it in
/// good order (before a change, or a known-good run), for
/// [`DynamicsDiagnosisConfig::reference`]: the other recordings are then diagnosed for what
/// differs from it. The recording should move as the ones it will be compared with (the
/// floor is in the gap's units, which depend on the motion).
pub fn dynamics_reference(
    frames: &[RecordedFrame],
    baseline: &DynamicsModel,
    config: &DynamicsDiagnosisConfig,
) -> Result<DynamicsReference> {
    let d = diagnose_dynamics(
        frames,
        baseline,
        &DynamicsDiagnosisConfig {
            calibrate: true,
            reference: None,
            ..config.clone()
        },
    )?;
    Ok(DynamicsReference {
        model: d.model,
        effects: d.effects,
        gap: d.gap_after,
        noise_floor: d.noise_floor,
        model_form_floor: (d.gap_after - d.noise_floor).max(0.0),
    })
}

impl Default for DynamicsDiagnosisConfig {
    fn default() -> Self {
        Self {
            segment_steps: 10,
            max_effects: 3,
            seed: 0,
            calibrate: true,
            reference: None,
        }
    }
}

/// The engine-level parameters the dynamics tier fitted before diagnosing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DynamicsCalibration {
    /// The fitted foot friction coefficient: the grid's best on the fit segments when it lowers
    /// the held-out gap significantly (as an effect must), else the final model's own.
    pub foot_friction: f64,
    /// The baseline's.
    pub nominal_foot_friction: f64,
    /// Held-out gap of the calibrated baseline.
    pub gap_calibrated: f64,
    /// True when the fit is more than 1.5 times off the nominal either way: the feet (or the
    /// floor) grip very differently from the model, a finding in itself.
    pub far_from_nominal: bool,
}

/// What the dynamics diagnosis found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DynamicsDiagnosis {
    /// Held-out gap of the baseline (mean normalised segment error), before calibration.
    pub gap_before: f64,
    /// Where the base velocities of the resets came from.
    pub base_velocity: BaseVelocitySource,
    /// The calibration, when [`DynamicsDiagnosisConfig::calibrate`] asked for one; effects are
    /// judged against the calibrated baseline.
    pub calibration: Option<DynamicsCalibration>,
    /// Held-out gap of the final model.
    pub gap_after: f64,
    /// The gap the final model has against a recording it made itself with the same targets
    /// and measurement noise: what resets and noise alone leave.
    pub noise_floor: f64,
    /// The engine-difference (model-form) floor: what the model's form leaves on a healthy
    /// recording of the same robot above this recording's noise floor (the contacts and
    /// joints of another engine or of the real robot), from
    /// [`DynamicsDiagnosisConfig::reference`]; 0 (unknown) without one. Reported apart from
    /// the effects.
    pub model_form_floor: f64,
    /// The effects added, in order.
    pub effects: Vec<DynamicsEffect>,
    /// Held-out gap after each effect.
    pub gaps: Vec<f64>,
    /// True when the final gap stays well above the floor: beyond 1.25 times the reference's
    /// gap plus 0.02 with a [`DynamicsDiagnosisConfig::reference`], else beyond 1.5 times the
    /// noise floor plus 0.02.
    pub unexplained: bool,
    /// The final model.
    pub model: DynamicsModel,
    /// How large an effect of each kind (not in the final model) this recording could have
    /// shown: the smallest of the kind's candidates that, put into the final model's own
    /// recordings of the held-out segments (its measurement noise), passes the held-out gate
    /// against the final model. Against noise alone: another engine's or the real robot's
    /// model-form misfit makes the true limit larger. `None` in a limit: not even the
    /// largest candidate would show.
    #[serde(default)]
    pub detection_limits: Vec<DetectionLimit>,
    /// One paragraph for people.
    pub verdict: String,
}

/// The smallest effect of one kind a recording could have shown.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectionLimit {
    /// The kind (`actuator_latency`, `base_mass`, ...).
    pub kind: String,
    /// The smallest detectable effect of the kind, or `None` beyond the candidates.
    pub effect: Option<DynamicsEffect>,
}

/// `model`'s own value of the parameter `effect` sets.
fn model_parameter(model: &DynamicsModel, effect: &DynamicsEffect) -> f64 {
    match effect {
        DynamicsEffect::ActuatorLatency { .. } => model.actuator_latency_s,
        DynamicsEffect::FootCompliance { .. } => model.foot_radius_offset_m,
        DynamicsEffect::FootFriction { .. } => model.foot_friction,
        DynamicsEffect::BaseMass { .. } => model.base_mass_delta_kg,
        DynamicsEffect::RotorInertia { .. } => model.armature_kg_m2,
    }
}

/// `effect` with its parameter set to `x`.
fn with_parameter(effect: &DynamicsEffect, x: f64) -> DynamicsEffect {
    match effect {
        DynamicsEffect::ActuatorLatency { .. } => DynamicsEffect::ActuatorLatency { seconds: x },
        DynamicsEffect::FootCompliance { .. } => DynamicsEffect::FootCompliance {
            early_touchdown_m: x,
        },
        DynamicsEffect::FootFriction { .. } => DynamicsEffect::FootFriction { coefficient: x },
        DynamicsEffect::BaseMass { .. } => DynamicsEffect::BaseMass { delta_kg: x },
        DynamicsEffect::RotorInertia { .. } => DynamicsEffect::RotorInertia { kg_m2: x },
    }
}

/// Refits every accepted effect's parameter with the others in place (0.8, 0.9, 1.1 and 1.2
/// times its value, on the fit segments), so that the first effect's parameter does not keep
/// what it had absorbed of the next: returns the refitted effects and their fit error.
fn refit_jointly(
    baseline: &DynamicsModel,
    effects: &[DynamicsEffect],
    frames: &[DynFrame],
    fit: &[usize],
    steps: usize,
    current_fit: f64,
) -> Result<(Vec<DynamicsEffect>, f64)> {
    use rayon::prelude::*;
    let mut effects = effects.to_vec();
    let mut best_fit = current_fit;
    let model_of = |e: &[DynamicsEffect]| e.iter().fold(baseline.clone(), |m, x| m.with(x));
    for i in 0..effects.len() {
        let p = effects[i].parameter();
        if p == 0.0 {
            continue;
        }
        let tried = [0.8, 0.9, 1.1, 1.2]
            .par_iter()
            .map(|s| {
                let mut trial = effects.clone();
                trial[i] = with_parameter(&effects[i], p * s);
                Ok((mean(&errors(&model_of(&trial), frames, fit, steps)?), trial))
            })
            .collect::<Result<Vec<_>>>()?;
        for (e, trial) in tried {
            if e < best_fit {
                best_fit = e;
                effects = trial;
            }
        }
    }
    Ok((effects, best_fit))
}

/// The detection limit of each candidate kind absent from `model` (see
/// [`DynamicsDiagnosis::detection_limits`]); the kinds' candidates tried from the smallest
/// magnitude up, the first that passes is the limit.
fn detection_limits(
    model: &DynamicsModel,
    present: &[DynamicsEffect],
    frames: &[DynFrame],
    hold: &[usize],
    steps: usize,
    seed: u64,
    skip: &[&str],
) -> Result<Vec<DetectionLimit>> {
    use rayon::prelude::*;
    let mut kinds: Vec<&'static str> = Vec::new();
    for e in candidates(model) {
        if !kinds.contains(&e.name())
            && !skip.contains(&e.name())
            && !present.iter().any(|p| p.name() == e.name())
        {
            kinds.push(e.name());
        }
    }
    kinds
        .par_iter()
        .map(|kind| {
            let mut of_kind: Vec<DynamicsEffect> = candidates(model)
                .into_iter()
                .filter(|e| e.name() == *kind)
                .collect();
            // Smallest change from the model's own value first.
            let change = |e: &DynamicsEffect| (e.parameter() - model_parameter(model, e)).abs();
            of_kind.sort_by(|a, b| change(a).total_cmp(&change(b)));
            for e in of_kind {
                let truth = model.with(&e);
                let mut world = truth.world()?;
                let mut fit_world = model.world()?;
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xde7e_c7ed);
                let (mut without, mut with) = (Vec::new(), Vec::new());
                for &k in hold {
                    let (own_frames, at) =
                        record_segment(&truth, &mut world, frames, k, steps, &mut rng)?;
                    without.push(segment_error(
                        &mut fit_world,
                        &model.object,
                        &own_frames,
                        at,
                        steps,
                    )?);
                    with.push(segment_error(
                        &mut world,
                        &truth.object,
                        &own_frames,
                        at,
                        steps,
                    )?);
                }
                if significant_gain(&without, &with) {
                    return Ok(DetectionLimit {
                        kind: (*kind).to_string(),
                        effect: Some(e),
                    });
                }
            }
            Ok(DetectionLimit {
                kind: (*kind).to_string(),
                effect: None,
            })
        })
        .collect()
}

fn candidates(model: &DynamicsModel) -> Vec<DynamicsEffect> {
    let mut c = Vec::new();
    for k in 1..=8 {
        c.push(DynamicsEffect::ActuatorLatency {
            seconds: 0.005 * f64::from(k),
        });
    }
    for k in 1..=6 {
        c.push(DynamicsEffect::FootCompliance {
            early_touchdown_m: 0.002 * f64::from(k),
        });
    }
    for mu in [0.2, 0.3, 0.4, 0.5, 0.6, 1.0, 1.2, 1.5] {
        c.push(DynamicsEffect::FootFriction { coefficient: mu });
    }
    for d in [-1.5, -1.0, -0.5, 0.5, 1.0, 1.5, 2.0, 3.0] {
        c.push(DynamicsEffect::BaseMass { delta_kg: d });
    }
    for a in [0.0, 0.005, 0.015, 0.02, 0.03] {
        c.push(DynamicsEffect::RotorInertia { kg_m2: a });
    }
    c.retain(|e| model.with(e) != *model);
    c
}

/// Per-segment errors of `model` over the segments starting at `starts`.
fn errors(
    model: &DynamicsModel,
    frames: &[DynFrame],
    starts: &[usize],
    steps: usize,
) -> Result<Vec<f64>> {
    let mut world = model.world()?;
    starts
        .iter()
        .map(|&k| segment_error(&mut world, &model.object, frames, k, steps))
        .collect()
}

/// True when the per-segment errors `after` are lower than `before` by more than twice the
/// standard error of their paired differences.
fn significant_gain(before: &[f64], after: &[f64]) -> bool {
    let diffs: Vec<f64> = before.iter().zip(after).map(|(a, b)| a - b).collect();
    let gain = mean(&diffs);
    let sd = (diffs.iter().map(|d| (d - gain) * (d - gain)).sum::<f64>()
        / (diffs.len().max(2) - 1) as f64)
        .sqrt();
    gain > 2.0 * sd / (diffs.len() as f64).sqrt()
}

/// Diagnoses a recording with the dynamics fields against `baseline`.
pub fn diagnose_dynamics(
    frames: &[RecordedFrame],
    baseline: &DynamicsModel,
    config: &DynamicsDiagnosisConfig,
) -> Result<DynamicsDiagnosis> {
    use rayon::prelude::*;
    let h = config.segment_steps.max(1);
    let (dyn_f, base_velocity) = dyn_frames_estimated(frames)?;
    // Against a reference: its model (the recording's own object kept) is the baseline.
    let baseline = &config.reference.as_ref().map_or_else(
        || baseline.clone(),
        |r| DynamicsModel {
            object: baseline.object,
            ..r.model.clone()
        },
    );
    let calibrate = config.calibrate && config.reference.is_none();
    // Segments start where the robot is upright (tilt below 30 degrees) with two feet or more
    // down: a reset cannot place a fallen robot from the recorded fields.
    let upright =
        |f: &DynFrame| f.gravity[2] < -0.866 && f.foot_contact.iter().filter(|c| **c).count() >= 2;
    let starts: Vec<usize> = (0..dyn_f.len().saturating_sub(h + 1))
        .step_by(h)
        .filter(|&k| upright(&dyn_f[k]))
        .collect();
    if starts.len() < 4 {
        return Err(DiscrepancyError::InvalidConfig {
            name: "recording length",
            value: dyn_f.len() as f64,
            reason: "needs at least four rollout segments",
        });
    }
    let fit: Vec<usize> = starts.iter().copied().step_by(2).collect();
    let hold: Vec<usize> = starts.iter().copied().skip(1).step_by(2).collect();
    let mut model = baseline.clone();
    let mut effects = Vec::new();
    let mut gaps = Vec::new();
    let base_hold = errors(&model, &dyn_f, &hold, h)?;
    let gap_before = mean(&base_hold);
    let mut cur_fit = mean(&errors(&model, &dyn_f, &fit, h)?);
    let mut cur_hold = base_hold;
    // What another engine's or the real robot's contacts leave (a reference's), known up
    // front: each step's fit gain is judged against the excess over the floor, re-estimated
    // under the current model, so that the search for a second effect is as keen as for the
    // first (a 10 % gain of the whole gap was out of reach of a small effect beside a large
    // one's remainder).
    let form_floor = config
        .reference
        .as_ref()
        .map_or(0.0, |r| (r.gap - r.noise_floor).max(0.0));
    for step in 0..config.max_effects {
        let cands = candidates(&model)
            .into_iter()
            .filter(|e| {
                !effects
                    .iter()
                    .any(|a: &DynamicsEffect| a.name() == e.name())
            })
            .collect::<Vec<_>>();
        let scored: Vec<(DynamicsEffect, f64)> = cands
            .par_iter()
            .map(|e| Ok((*e, mean(&errors(&model.with(e), &dyn_f, &fit, h)?))))
            .collect::<Result<Vec<_>>>()?;
        let Some((best, best_fit)) = scored.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1))
        else {
            break;
        };
        let floor_fit = if step == 0 {
            0.0
        } else {
            noise_floor(&model, &dyn_f, &fit, h, config.seed ^ step as u64)? + form_floor
        };
        if cur_fit - best_fit < 0.1 * (cur_fit - floor_fit).max(0.0) {
            break;
        }
        let new_hold = errors(&model.with(&best), &dyn_f, &hold, h)?;
        if !significant_gain(&cur_hold, &new_hold) {
            break;
        }
        effects.push(best);
        // Every accepted parameter again with the others in place.
        let (refitted, refit_fit) = refit_jointly(baseline, &effects, &dyn_f, &fit, h, best_fit)?;
        let refit_model = refitted.iter().fold(baseline.clone(), |m, e| m.with(e));
        let refit_hold = if refitted == effects {
            new_hold
        } else {
            errors(&refit_model, &dyn_f, &hold, h)?
        };
        effects = refitted;
        model = refit_model;
        cur_fit = refit_fit;
        cur_hold = refit_hold;
        gaps.push(mean(&cur_hold));
    }
    // Leave one out: an effect whose removal from the final model does not lower the held-out
    // fit significantly was a stand-in for the others (a greedy search picks first what
    // explains part of several effects) and goes.
    let mut k = 0;
    while k < effects.len() && effects.len() > 1 {
        let without = effects
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != k)
            .fold(baseline.clone(), |m, (_, e)| m.with(e));
        let hold_without = errors(&without, &dyn_f, &hold, h)?;
        if significant_gain(&hold_without, &cur_hold) {
            k += 1;
        } else {
            effects.remove(k);
            gaps.remove(k);
            model = without;
            cur_hold = hold_without;
        }
    }
    // Calibration: the feet's friction is an engine-level parameter (engines and real feet
    // grip differently from the model file's coefficient): refitted on the final model and
    // reported apart, not as an effect.
    let calibration = if calibrate {
        if let Some(i) = effects.iter().position(|e| e.name() == "foot_friction") {
            effects.remove(i);
            gaps.remove(i);
        }
        let nominal = baseline.foot_friction;
        let grid: Vec<f64> = (2..=15).map(|k| 0.1 * f64::from(k)).collect();
        let scored: Vec<(f64, f64)> = grid
            .par_iter()
            .map(|&mu| {
                let m = model.with(&DynamicsEffect::FootFriction { coefficient: mu });
                Ok((mu, mean(&errors(&m, &dyn_f, &fit, h)?)))
            })
            .collect::<Result<Vec<_>>>()?;
        let best = scored
            .iter()
            .copied()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(nominal, |(mu, _)| mu);
        // Accepted like an effect: fitted on the fit segments, kept only when it lowers the
        // held-out gap significantly (a friction that merely fits the fit segments' noise
        // would otherwise be reported, and could raise the held-out gap).
        let mut mu = model.foot_friction;
        if best != mu {
            let calibrated = model.with(&DynamicsEffect::FootFriction { coefficient: best });
            let calibrated_hold = errors(&calibrated, &dyn_f, &hold, h)?;
            if significant_gain(&cur_hold, &calibrated_hold) {
                model = calibrated;
                cur_hold = calibrated_hold;
                mu = best;
            }
        }
        let calibrated_only = baseline.with(&DynamicsEffect::FootFriction { coefficient: mu });
        Some(DynamicsCalibration {
            foot_friction: mu,
            nominal_foot_friction: nominal,
            gap_calibrated: mean(&errors(&calibrated_only, &dyn_f, &hold, h)?),
            far_from_nominal: (mu / nominal).ln().abs() > 1.5f64.ln(),
        })
    } else {
        None
    };
    let gap_after = mean(&cur_hold);
    // The noise floor: the final model against its own recordings of the held-out segments,
    // from the recorded states with the recorded targets and the same measurement noise
    // (three noise seeds, averaged: one is too noisy a yardstick).
    let floor = noise_floor(&model, &dyn_f, &hold, h, config.seed)?;
    let limits = detection_limits(
        &model,
        &effects,
        &dyn_f,
        &hold,
        h,
        config.seed,
        if calibrate { &["foot_friction"] } else { &[] },
    )?;
    // The model-form floor: with a reference, the healthy recording's gap (noise and what the
    // model's form leaves: another engine's or the real robot's contacts and joints) above
    // this recording's noise floor; the gap is unexplained beyond 1.25 times the reference's
    // gap plus 0.02 (healthy recordings of one robot differ by some 15 % in gap). Without a
    // reference the model-form floor is unknown (0) and the gap is unexplained beyond 1.5
    // times the noise floor plus 0.02.
    let (model_form_floor, unexplained) = match &config.reference {
        Some(r) => (
            (r.gap - floor).max(0.0),
            gap_after > 1.25 * floor.max(r.gap) + 0.02,
        ),
        None => (0.0, gap_after > 1.5 * floor + 0.02),
    };
    let pct = |x: f64| format!("{x:.4}");
    let calibrated = calibration.as_ref().map_or(String::new(), |c| {
        format!(
            "Calibration: foot friction {:.1} (nominal {:.1}{}), held-out gap {} -> {}. ",
            c.foot_friction,
            c.nominal_foot_friction,
            if c.far_from_nominal {
                ", far from it"
            } else {
                ""
            },
            pct(gap_before),
            pct(c.gap_calibrated)
        )
    });
    let verdict = calibrated
        + &if effects.is_empty() && !unexplained {
            format!(
                "No missing dynamics effect: held-out gap {} against a floor of {} (noise {} + model form {}).",
                pct(gap_before),
                pct(floor + model_form_floor),
                pct(floor),
                pct(model_form_floor)
            )
        } else {
            let names: Vec<String> = effects
                .iter()
                .map(|e| serde_json::to_string(e).unwrap_or_default())
                .collect();
            let mut s = format!(
                "Dynamics effect(s), in the order added: [{}]. Held-out gap {} -> {} (floor {}: noise {} + model form {}).",
                names.join(", "),
                pct(gap_before),
                pct(gap_after),
                pct(floor + model_form_floor),
                pct(floor),
                pct(model_form_floor)
            );
            if unexplained {
                s.push_str(" A gap remains that no dynamics candidate explains.");
            }
            s
        };
    let limits_text: Vec<String> = limits
        .iter()
        .map(|l| match &l.effect {
            Some(e) => serde_json::to_string(e).unwrap_or_else(|_| l.kind.clone()),
            None => format!("no {} of the candidates", l.kind),
        })
        .collect();
    let verdict = if limits_text.is_empty() {
        verdict
    } else {
        format!(
            "{verdict} Detectable here (against noise alone): {}.",
            limits_text.join(", ")
        )
    };
    Ok(DynamicsDiagnosis {
        detection_limits: limits,
        gap_before,
        base_velocity,
        calibration,
        gap_after,
        noise_floor: floor,
        model_form_floor,
        effects,
        gaps,
        unexplained,
        model,
        verdict,
    })
}

/// Measurement noise of the generated recordings: joint angles 0.002 rad, rates 0.05 rad/s.
const Q_NOISE: f32 = 0.002;
const DQ_NOISE: f32 = 0.05;

fn gaussian(rng: &mut ChaCha8Rng) -> f32 {
    let (u1, u2): (f32, f32) = (rng.random::<f32>().max(1e-12), rng.random());
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// One recorded frame of `world` now (with measurement noise).
fn frame_of(
    world: &World,
    t_s: f64,
    q_target: &[f32; NUM_JOINTS],
    foot_max: [f32; 4],
    rng: &mut ChaCha8Rng,
) -> RecordedFrame {
    let s = world.robot_state();
    let [w, x, y, z] = s.base_quat_wxyz;
    let inv = [w, -x, -y, -z];
    let to64 = |v: [f32; 3]| v.map(f64::from);
    let (pos, quat) = world
        .object_state()
        .map_or(([0.0; 3], [1.0, 0.0, 0.0, 0.0]), |o| {
            let d = [
                o.pos_w[0] - s.base_pos_w[0],
                o.pos_w[1] - s.base_pos_w[1],
                o.pos_w[2] - s.base_pos_w[2],
            ];
            (rotate(inv, d), quat_mul(inv, o.quat_wxyz))
        });
    RecordedFrame {
        t_s,
        object_in_base: [pos[0], pos[1], pos[2], quat[0], quat[1], quat[2], quat[3]].map(f64::from),
        taxels: locotouch_tactile::TaxelMap::zeros(17, 13),
        q: Some(std::array::from_fn(|k| {
            f64::from(s.q[k] + Q_NOISE * gaussian(rng))
        })),
        dq: Some(std::array::from_fn(|k| {
            f64::from(s.dq[k] + DQ_NOISE * gaussian(rng))
        })),
        q_target: Some(q_target.map(f64::from)),
        base_ang_vel: Some(to64(rotate(inv, s.base_ang_vel_w))),
        gravity: Some(to64(rotate(inv, [0.0, 0.0, -1.0]))),
        base_lin_vel: Some(to64(rotate(inv, s.base_lin_vel_w))),
        foot_contact: Some(foot_max.map(|f| f > CONTACT_N)),
        cmd: Some([0.0; 3]),
    }
}

/// Control steps the model's own recording of a segment runs before the segment, so that
/// what a reset cannot set from the recorded fields (the object's motion, the contacts'
/// state, the rotors' memory) has evolved as in a real recording: 0.1 s.
const LEAD_IN_STEPS: usize = 5;

/// The segment from `frames[k]` as `model` itself would record it: reset to the recorded
/// state [`LEAD_IN_STEPS`] before it, rolled out with the recorded targets through the
/// segment's `steps` control steps, recorded with measurement noise; the recorded frames
/// before the reset (their targets prime the delay line) lead. Returns the frames and the
/// index of the segment's start in them.
fn record_segment(
    model: &DynamicsModel,
    world: &mut World,
    frames: &[DynFrame],
    k: usize,
    steps: usize,
    rng: &mut ChaCha8Rng,
) -> Result<(Vec<DynFrame>, usize)> {
    let k0 = k.saturating_sub(LEAD_IN_STEPS);
    let start = &frames[k0];
    reset_and_prime(world, &model.object, frames, k0)?;
    let lead = k0.min(4);
    let mut readout = ContactReadout::default();
    let start_contact = start
        .foot_contact
        .map(|c| if c { 2.0 * CONTACT_N } else { 0.0 });
    let mut out = vec![frame_of(world, 0.0, &start.q_target, start_contact, rng)];
    for (i, f) in frames[k0 + 1..=k + steps].iter().enumerate() {
        let foot_max = control_step(world, &f.q_target, &mut readout)?;
        out.push(frame_of(
            world,
            (i + 1) as f64 * 0.02,
            &f.q_target,
            foot_max,
            rng,
        ));
    }
    let mut own = Vec::with_capacity(lead + out.len());
    own.extend(frames[k0 - lead..k0].iter().map(DynFrame::clone));
    own.extend(dyn_frames(&out)?);
    Ok((own, lead + (k - k0)))
}

/// The noise floor of `model` on the segments starting at `starts`: its error against its
/// own recordings of them (three noise seeds), what resets and measurement noise alone leave.
fn noise_floor(
    model: &DynamicsModel,
    frames: &[DynFrame],
    starts: &[usize],
    steps: usize,
    seed: u64,
) -> Result<f64> {
    use rayon::prelude::*;
    let per_seed: Vec<f64> = (0..3u64)
        .into_par_iter()
        .map(|i| {
            let mut world = model.world()?;
            let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(i));
            let mut errs = Vec::with_capacity(starts.len());
            for &k in starts {
                let (own, at) = record_segment(model, &mut world, frames, k, steps, &mut rng)?;
                errs.push(segment_error(&mut world, &model.object, &own, at, steps)?);
            }
            Ok(mean(&errs))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(mean(&per_seed))
}

/// A "measured" recording of the Go1 under a `truth` model with hidden effects: it stands for
/// a second, then steps in place (diagonal pairs lifting in turn every 0.6 s) with smooth
/// random offsets on every joint (new every 0.24 s: +-0.05 rad on the hips, +-0.15 on thighs
/// and calves), for `seconds`, recorded at 50 Hz with measurement noise (0.002 rad,
/// 0.05 rad/s); the taxel maps are the baseline sensor model's on the recorded object poses.
pub fn generate_dynamics(
    truth: &DynamicsModel,
    seconds: f64,
    seed: u64,
) -> Result<(RecordingHeader, Vec<RecordedFrame>)> {
    let mut world = truth.world()?;
    let default = default_joint_pos();
    world.place_robot([0.0, 0.0, 0.28], [1.0, 0.0, 0.0, 0.0], &default, [0.0; 3])?;
    world.set_object(
        &truth.object,
        [
            0.0,
            0.0,
            0.28 + 0.093 + 0.001 + truth.object.shape.rest_height_m(),
        ],
        [1.0, 0.0, 0.0, 0.0],
        [0.0; 3],
    )?;
    for _ in 0..200 {
        world.step(&default)?;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = (seconds * 50.0).round() as usize;
    let amp = |k: usize| if k.is_multiple_of(3) { 0.05 } else { 0.15 };
    let mut knot_a: [f32; NUM_JOINTS] = [0.0; NUM_JOINTS];
    let mut knot_b: [f32; NUM_JOINTS] =
        std::array::from_fn(|k| amp(k) * (2.0 * rng.random::<f32>() - 1.0));
    let mut readout = ContactReadout::default();
    let mut frames = Vec::with_capacity(n);
    for i in 0..n {
        if i % 12 == 0 && i > 0 {
            knot_a = knot_b;
            knot_b = std::array::from_fn(|k| amp(k) * (2.0 * rng.random::<f32>() - 1.0));
        }
        let s = (i % 12) as f32 / 12.0;
        // Stepping in place: the diagonal pairs (FR+RL, FL+RR) lift their feet in turn every
        // 0.6 s (calf folded 0.45 rad, thigh 0.2), so touchdowns happen throughout.
        let phase = std::f32::consts::TAU * (i as f32 * 0.02) / 0.6;
        let lift = |leg: usize| {
            let p = if leg == 0 || leg == 3 {
                phase
            } else {
                phase + std::f32::consts::PI
            };
            p.sin().max(0.0)
        };
        let target: [f32; NUM_JOINTS] = std::array::from_fn(|k| {
            let step = match k % 3 {
                1 => 0.2 * lift(k / 3),
                2 => -0.45 * lift(k / 3),
                _ => 0.0,
            };
            default[k] + step + knot_a[k] + s * (knot_b[k] - knot_a[k])
        });
        let foot_max = control_step(&mut world, &target, &mut readout)?;
        frames.push(frame_of(
            &world,
            (i + 1) as f64 * 0.02,
            &target,
            foot_max,
            &mut rng,
        ));
    }
    let object = locotouch_env::env::tactile_shape(truth.object.shape);
    let header = RecordingHeader {
        sensor: "go1_back_17x13".into(),
        object,
        mass_kg: f64::from(truth.object.mass_kg),
        rate_hz: 50.0,
    };
    // The taxel maps: the baseline sensor model (with its flips) on the recorded object poses,
    // so that the sensor tier finds nothing to add on a dynamics recording.
    let trace = super::sensor::WorldTrace::from_frames(&header, &frames)?;
    let maps = super::sensor::SensorRenderer::new(super::sensor::SensorModel::baseline())?
        .render(&trace, seed ^ 0x7ac7)?;
    for (f, m) in frames.iter_mut().zip(maps) {
        f.taxels = m;
    }
    Ok((header, frames))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reset_reproduces_the_recorded_joints_and_the_rollout_stays_close() {
        let m = DynamicsModel::default();
        let (_, frames) = generate_dynamics(&m, 2.0, 1).unwrap();
        let f = dyn_frames(&frames).unwrap();
        let mut w = m.world().unwrap();
        for k in [10usize, 40, 70] {
            reset_to(&mut w, &m.object, &f[k]).unwrap();
            let s = w.robot_state();
            for j in 0..NUM_JOINTS {
                assert!((s.q[j] - f[k].q[j]).abs() < 1e-4);
                assert!((s.dq[j] - f[k].dq[j]).abs() < 1e-3);
            }
            // Same model, recorded targets: after 0.1 s the joints are within measurement
            // noise plus what the reset cannot know (the object's and feet's exact state).
            let err = segment_error(&mut w, &m.object, &f, k, 5).unwrap();
            assert!(err < 0.5, "segment {k}: normalised error {err}");
        }
    }

    #[test]
    fn the_ground_goes_under_the_mean_of_the_feet_in_contact_or_the_lowest_foot() {
        let feet = [
            [0.2, -0.1, 0.03],
            [0.2, 0.1, 0.01],
            [-0.2, -0.1, 0.05],
            [-0.2, 0.1, 0.5],
        ];
        let radii = [0.02; 4];
        // Feet 0 and 1 in contact: bottoms 0.01 and -0.01, mean 0.
        let z = ground_level(&feet, &radii, &[true, true, false, false]);
        assert!(z.abs() < 1e-7, "{z}");
        // Three in contact (bottoms 0.01, -0.01, 0.03): their mean; the foot in the air is
        // left out.
        let z = ground_level(&feet, &radii, &[true, true, true, false]);
        assert!((z - 0.01).abs() < 1e-7, "{z}");
        // None in contact: the lowest foot's bottom.
        let z = ground_level(&feet, &radii, &[false; 4]);
        assert!((z + 0.01).abs() < 1e-7, "{z}");
    }

    #[test]
    fn recordings_without_the_dynamics_fields_are_refused_naming_the_field() {
        let m = DynamicsModel::default();
        let (_, mut frames) = generate_dynamics(&m, 0.5, 1).unwrap();
        frames[3].dq = None;
        let e = diagnose_dynamics(&frames, &m, &DynamicsDiagnosisConfig::default()).unwrap_err();
        assert!(e.to_string().contains("dq"), "{e}");
    }
}
