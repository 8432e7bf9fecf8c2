//! The 50 Hz policy thread: observations from the newest LowState and tactile map through the
//! environment's own [`ObservationBuilder`], the network, the action into the loop's slot.
//!
//! The thread follows the supervisor's mode. When a policy mode starts, the observation
//! history is filled with the current frame, the last action is zeroed and the controller is
//! reset (the student's GRU state goes to zero). Outside the policy modes it computes nothing.
//! Each step is timed against its deadline; a late or slow step is counted, and the
//! supervisor, which watches the age of the newest action, stands the robot up if the
//! actions stop coming.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use locotouch_env::recording::RecordingHeader;
use locotouch_env::{
    ActionMap, NUM_JOINTS, ObservationBuilder, ObservationConfig, ProprioFrame, sdk_target_limits,
};
use locotouch_policy::{
    ActorCritic, ActorCriticConfig, Par, Student, StudentConfig, StudentRuntime,
};
use locotouch_tactile::TaxelMap;

use crate::error::RuntimeError;
use crate::protocol::LowState;
use crate::record::{RunEvent, RunRecorder, RunSink, StepRecord};
use crate::runtime::{Jitter, Latest, LoopSlots, Read, wait_for};
use crate::safety::Mode;

/// A policy the runtime can run: one robot, one step at a time.
pub trait Controller: Send {
    /// A short name for reports.
    fn name(&self) -> &str;
    /// Width of the proprioception input (270 for six frames).
    fn proprio_dim(&self) -> usize;
    /// Width of the tactile input (2 x 17 x 13 = 442 for the student; 0 without touch).
    fn tactile_dim(&self) -> usize;
    /// Forgets any memory (called when a policy mode starts).
    fn reset(&mut self);
    /// Raw actions (before the 0.25 scale) for one observation.
    fn act(
        &mut self,
        proprio: &[f32],
        tactile: &[f32],
        actions: &mut [f32; NUM_JOINTS],
    ) -> Result<(), RuntimeError>;
}

/// The tactile student (CNN + GRU) for one robot.
#[derive(Debug, Clone)]
pub struct StudentController {
    runtime: StudentRuntime,
    out: Vec<f32>,
}

impl StudentController {
    /// Wraps a trained student (12 actions) for one robot, single-threaded.
    pub fn new(student: Student) -> Result<Self, RuntimeError> {
        if student.config.actions != NUM_JOINTS {
            return Err(RuntimeError::config(
                "student",
                format!("has {} actions, the Go1 needs 12", student.config.actions),
            ));
        }
        Ok(Self {
            runtime: StudentRuntime::new(student, 1, Par::Seq)?,
            out: vec![0.0; NUM_JOINTS],
        })
    }
}

impl Controller for StudentController {
    fn name(&self) -> &str {
        "student"
    }
    fn proprio_dim(&self) -> usize {
        self.runtime.student().config.proprio_dim
    }
    fn tactile_dim(&self) -> usize {
        self.runtime.student().config.tactile_dim()
    }
    fn reset(&mut self) {
        self.runtime.reset();
    }
    fn act(
        &mut self,
        proprio: &[f32],
        tactile: &[f32],
        actions: &mut [f32; NUM_JOINTS],
    ) -> Result<(), RuntimeError> {
        self.runtime.step(proprio, tactile, &mut self.out)?;
        actions.copy_from_slice(&self.out);
        Ok(())
    }
}

/// A proprioceptive actor (a locomotion teacher whose input is proprioception only): the
/// robot cannot measure the object state, so a transport teacher does not deploy this way.
#[derive(Debug, Clone)]
pub struct ProprioController {
    net: ActorCritic,
}

impl ProprioController {
    /// Wraps an actor-critic whose actor input is proprioception and whose output is 12 wide.
    pub fn new(net: ActorCritic, proprio_dim: usize) -> Result<Self, RuntimeError> {
        if net.config.obs_dim != proprio_dim || net.config.actions != NUM_JOINTS {
            return Err(RuntimeError::config(
                "actor",
                format!(
                    "takes {} inputs and gives {} actions; the robot provides {proprio_dim} \
                     (proprioception only: a teacher that needs the object state cannot deploy) \
                     and needs 12",
                    net.config.obs_dim, net.config.actions
                ),
            ));
        }
        Ok(Self { net })
    }
}

impl Controller for ProprioController {
    fn name(&self) -> &str {
        "proprioceptive actor"
    }
    fn proprio_dim(&self) -> usize {
        self.net.config.obs_dim
    }
    fn tactile_dim(&self) -> usize {
        0
    }
    fn reset(&mut self) {}
    fn act(
        &mut self,
        proprio: &[f32],
        _tactile: &[f32],
        actions: &mut [f32; NUM_JOINTS],
    ) -> Result<(), RuntimeError> {
        self.net
            .act_inference(proprio, 1, actions.as_mut_slice(), Par::Seq)?;
        Ok(())
    }
}

/// Loads a checkpoint written by `locotouch-policy`'s runners: a student (`kind = student`)
/// or a proprioceptive actor-critic (`kind = actor_critic` with a 270-wide actor input).
pub fn load_controller(
    path: &Path,
    proprio_dim: usize,
) -> Result<Box<dyn Controller>, RuntimeError> {
    let ck = locotouch_policy::checkpoint::read(path)?;
    let bad = |reason: String| RuntimeError::config(path.display().to_string(), reason);
    let config = ck
        .metadata
        .get("config")
        .ok_or_else(|| bad("metadata `config` missing".into()))?;
    match ck.metadata.get("kind").map(String::as_str) {
        Some("student") => {
            let config: StudentConfig =
                serde_json::from_str(config).map_err(|e| bad(format!("student config: {e}")))?;
            let mut student = Student::new(config)?;
            ck.load_into(&mut student)?;
            Ok(Box::new(StudentController::new(student)?))
        }
        Some("actor_critic") => {
            let config: ActorCriticConfig = serde_json::from_str(config)
                .map_err(|e| bad(format!("actor-critic config: {e}")))?;
            let mut net = ActorCritic::new(config)?;
            ck.load_into(&mut net)?;
            Ok(Box::new(ProprioController::new(net, proprio_dim)?))
        }
        other => Err(bad(format!(
            "kind {other:?}: expected \"student\" or \"actor_critic\""
        ))),
    }
}

impl<C: Controller + ?Sized> Controller for Box<C> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn proprio_dim(&self) -> usize {
        (**self).proprio_dim()
    }
    fn tactile_dim(&self) -> usize {
        (**self).tactile_dim()
    }
    fn reset(&mut self) {
        (**self).reset();
    }
    fn act(
        &mut self,
        proprio: &[f32],
        tactile: &[f32],
        actions: &mut [f32; NUM_JOINTS],
    ) -> Result<(), RuntimeError> {
        (**self).act(proprio, tactile, actions)
    }
}

/// Policy-loop parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyConfig {
    /// Policy period, s. Default 0.02 (50 Hz).
    pub period_s: f64,
    /// Observation history and scales (the environment's own). Default: the environment's
    /// defaults without noise (nothing is added on the robot).
    pub observations: ObservationConfig,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            period_s: 0.02,
            observations: ObservationConfig {
                add_noise: false,
                ..ObservationConfig::default()
            },
        }
    }
}

/// What the policy thread did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PolicyReport {
    /// Loop periods run (in any mode).
    pub ticks: u64,
    /// Policy steps computed.
    pub steps: u64,
    /// Times a policy mode started (history filled, memory reset).
    pub resets: u64,
    /// Steps that finished after their deadline (the next period's start).
    pub deadline_misses: u64,
    /// Periods that started more than one period late.
    pub overruns: u64,
    /// Mean absolute deviation of the period, s.
    pub mean_jitter_s: f64,
    /// Largest deviation, s.
    pub max_jitter_s: f64,
    /// Median deviation, s (10 us resolution).
    pub p50_jitter_s: f64,
    /// 99th percentile of the deviation, s (10 us resolution).
    pub p99_jitter_s: f64,
    /// Mean compute time of a step (observation + network), s.
    pub mean_compute_s: f64,
    /// Largest compute time, s.
    pub max_compute_s: f64,
    /// Steps skipped because no state or tactile map had arrived yet.
    pub waiting: u64,
    /// Controller or recorder errors.
    pub errors: u64,
    /// The last error, as text.
    pub last_error: Option<String>,
    /// Frames written to the recording.
    pub recorded_frames: u64,
}

/// A running policy thread: [`crate::Worker::stop`] ends it (finishing the recording) and returns its report.
pub type PolicyHandle = crate::runtime::Worker<PolicyReport>;

/// The proprioceptive frame of a LowState, in the environment's order and units: the
/// command, the gyroscope (base frame), gravity from the IMU, joint positions relative to the
/// default pose, joint velocities and the last scaled action.
pub fn proprio_frame(
    state: &LowState,
    action_map: &ActionMap,
    last_scaled_action: &[f32; NUM_JOINTS],
    command: [f32; 3],
) -> ProprioFrame {
    let (q, dq) = (state.joint_positions(), state.joint_velocities());
    ProprioFrame {
        command,
        base_ang_vel_in_base: state.imu.gyroscope,
        projected_gravity_in_base: state.imu.projected_gravity(),
        joint_pos_rel: std::array::from_fn(|k| q[k] - action_map.default_joint_pos[k]),
        joint_vel: dq,
        last_action: *last_scaled_action,
    }
}

/// What records a run: any [`RunSink`] (the recording format's [`RunRecorder`], an MCAP file,
/// several at once with [`crate::RunSinks`]).
pub type Recorder = Box<dyn RunSink>;

/// Starts a recorder writing the recording format to `out` (the header names sensor, object
/// and rate).
pub fn recorder(
    out: Box<dyn Write + Send>,
    header: &RecordingHeader,
) -> Result<Recorder, RuntimeError> {
    Ok(Box::new(RunRecorder::new(out, header)?))
}

/// The step's record from the slots: the object's and the base's motion-capture poses, the
/// loop's timing.
#[allow(clippy::too_many_arguments)]
fn step_record<'a>(
    slots: &LoopSlots,
    t_s: f64,
    state: &'a LowState,
    q_target: &'a [f32; NUM_JOINTS],
    taxels: &'a TaxelMap,
    cmd: [f32; 3],
    mode: Mode,
    compute_s: f64,
) -> StepRecord<'a> {
    let pose = |slot: &Option<Latest<[f64; 7]>>| {
        slot.as_ref()
            .and_then(|m| m.read())
            .map(|(pose, _, _)| pose)
    };
    StepRecord {
        t_s,
        state,
        q_target,
        taxels,
        object_in_base: pose(&slots.object_in_base),
        cmd,
        mode,
        base_in_world: pose(&slots.base_in_world),
        compute_s,
        low_level: slots.timing.read().map(|(t, _, _)| t),
    }
}

/// The newest tactile map, if the runtime has a stream and a map is there (a busy slot: none).
fn newest_map(slots: &LoopSlots) -> Option<TaxelMap> {
    slots.tactile.as_ref().and_then(|t| match t.try_read() {
        Read::Value { value, .. } => Some(value),
        _ => None,
    })
}

/// Starts the policy thread. `command` holds the operator's velocity command (vx m/s, vy m/s,
/// wz rad/s); `tactile` the newest map (required when the controller takes touch).
pub fn spawn_policy<C: Controller + 'static>(
    mut controller: C,
    config: PolicyConfig,
    action_map: ActionMap,
    slots: LoopSlots,
    command: Latest<[f32; 3]>,
    mut recorder: Option<Recorder>,
) -> Result<PolicyHandle, RuntimeError> {
    if !(config.period_s > 0.0 && config.period_s.is_finite()) {
        return Err(RuntimeError::config(
            "policy period_s",
            format!("{} must be positive", config.period_s),
        ));
    }
    let mut obs = ObservationBuilder::new(config.observations.clone(), 0)?;
    if obs.proprio_dim() != controller.proprio_dim() {
        return Err(RuntimeError::config(
            controller.name().to_string(),
            format!(
                "takes {} proprioceptive inputs; the observation history gives {}",
                controller.proprio_dim(),
                obs.proprio_dim()
            ),
        ));
    }
    let tactile_dim = controller.tactile_dim();
    if tactile_dim > 0 && slots.tactile.is_none() {
        return Err(RuntimeError::config(
            controller.name().to_string(),
            "takes touch, but the runtime has no tactile stream",
        ));
    }
    let period = Duration::from_secs_f64(config.period_s);
    let worker = crate::runtime::Worker::spawn(move |flag| {
        let mut report = PolicyReport::default();
        let mut jitter = Jitter::new();
        let start = Instant::now();
        let mut next = start + period;
        let mut proprio = vec![0.0f32; obs.proprio_dim()];
        let mut tactile = vec![0.0f32; tactile_dim];
        let mut raw = [0.0f32; NUM_JOINTS];
        let mut scaled = [0.0f32; NUM_JOINTS];
        let mut targets = action_map.default_joint_pos;
        let mut in_policy = false;
        let mut compute_sum = 0.0;
        let fail = |report: &mut PolicyReport, e: String| {
            report.errors += 1;
            report.last_error = Some(e);
        };
        let mut last_mode = None;
        // No tactile stream: the recording holds an empty map of its 17 x 13 sensor.
        let no_map = TaxelMap::zeros(17, 13);
        while !flag.load(Ordering::Relaxed) {
            let at = wait_for(&mut next, period);
            jitter.tick(at, period);
            let mode_now = slots.mode.read().map(|(v, _, _)| v);
            if mode_now != last_mode {
                last_mode = mode_now;
                if let (Some(rec), Some((mode, fault))) = (recorder.as_mut(), mode_now)
                    && let Err(e) =
                        rec.event((at - start).as_secs_f64(), &RunEvent::Mode { mode, fault })
                {
                    fail(&mut report, format!("recording: {e}"));
                }
            }
            let mode = mode_now.map(|v| v.0);
            let policy_mode = matches!(mode, Some(Mode::Policy | Mode::ZeroCommandPolicy));
            if !policy_mode {
                in_policy = false;
                // The robot outside the policy (standing up, lying down) for the views.
                if let (Some(rec), Some(mode)) = (recorder.as_mut(), mode)
                    && let Some((state, _, _)) = slots.state.read()
                {
                    let map = newest_map(&slots);
                    let q = state.joint_positions();
                    let step = step_record(
                        &slots,
                        (at - start).as_secs_f64(),
                        &state,
                        &q,
                        map.as_ref().unwrap_or(&no_map),
                        [0.0; 3],
                        mode,
                        0.0,
                    );
                    if let Err(e) = rec.idle(&step) {
                        fail(&mut report, format!("recording: {e}"));
                    }
                }
                continue;
            }
            let Some((state, _, _)) = slots.state.read() else {
                report.waiting += 1;
                continue;
            };
            let map = newest_map(&slots);
            if tactile_dim > 0 && map.is_none() {
                report.waiting += 1;
                continue;
            }
            let cmd = if mode == Some(Mode::Policy) {
                command.read().map_or([0.0; 3], |(c, _, _)| c)
            } else {
                [0.0; 3]
            };
            if !in_policy {
                // Entering policy mode: history from the current frame, last action zero.
                scaled = [0.0; NUM_JOINTS];
                targets = action_map.default_joint_pos;
                controller.reset();
                let frame = proprio_frame(&state, &action_map, &scaled, cmd);
                obs.reset(&frame, None);
                report.resets += 1;
                in_policy = true;
            } else {
                obs.push(&proprio_frame(&state, &action_map, &scaled, cmd), None);
            }
            let result = obs
                .write_proprio(&mut proprio)
                .map_err(RuntimeError::from)
                .and_then(|()| match &map {
                    Some(m) if tactile_dim > 0 => m
                        .write_f32(tactile_dim / m.bits().len().max(1), &mut tactile)
                        .map_err(RuntimeError::from),
                    _ => Ok(()),
                })
                .and_then(|()| controller.act(&proprio, &tactile, &mut raw));
            if let Err(e) = result {
                fail(&mut report, e.to_string());
                continue;
            }
            slots.actions.publish(raw);
            // The frame's last action is what the supervisor will apply: clipped and scaled.
            // A non-finite action is the supervisor's to refuse; the history keeps zeros.
            if action_map.apply(&raw, &mut scaled, &mut targets).is_err() {
                scaled = [0.0; NUM_JOINTS];
            }
            // The recording holds the targets as sent: within the SDK's limits.
            for (t, (lo, hi)) in targets.iter_mut().zip(sdk_target_limits()) {
                *t = t.clamp(lo, hi);
            }
            let done = Instant::now();
            let compute = (done - at).as_secs_f64();
            compute_sum += compute;
            report.max_compute_s = report.max_compute_s.max(compute);
            report.steps += 1;
            if done > next {
                report.deadline_misses += 1;
            }
            if let Some(rec) = recorder.as_mut() {
                let step = step_record(
                    &slots,
                    (at - start).as_secs_f64(),
                    &state,
                    &targets,
                    map.as_ref().unwrap_or(&no_map),
                    cmd,
                    mode.unwrap_or(Mode::Policy),
                    compute,
                );
                match rec.record(&step) {
                    Ok(()) => report.recorded_frames += 1,
                    Err(e) => fail(&mut report, format!("recording: {e}")),
                }
            }
        }
        if let Some(rec) = recorder
            && let Err(e) = rec.finish()
        {
            fail(&mut report, format!("finishing the recording: {e}"));
        }
        report.ticks = jitter.ticks;
        report.overruns = jitter.overruns;
        report.mean_jitter_s = jitter.mean_s();
        report.max_jitter_s = jitter.max_s;
        report.p50_jitter_s = jitter.quantile_s(0.5);
        report.p99_jitter_s = jitter.quantile_s(0.99);
        report.mean_compute_s = if report.steps > 0 {
            compute_sum / report.steps as f64
        } else {
            0.0
        };
        report
    });
    Ok(worker)
}
