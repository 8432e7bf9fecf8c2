//! The channels of a run, on one foxglove context (an MCAP file's or a live server's).

use std::sync::Arc;

use foxglove::messages::{
    FrameTransforms, Grid, JointState, JointStates, Log, RawImage, SceneUpdate,
};
use foxglove::{Channel, Context, PartialMetadata, RawChannel, Schema};
use locotouch_env::NUM_JOINTS;
use locotouch_env::recording::{RecordedFrame, RecordingHeader, frame_line, header_line};
use locotouch_go1::{Fault, LoopTiming, Mode};
use locotouch_tactile::SensorLayout;
use serde_json::{Value, json};

use crate::error::{Result, VizError};
use crate::scene::{
    JOINT_NAMES, frame_transforms, layout_for, scene_update, taxel_grid, taxel_image, timestamp,
};

/// The topics, one place for all of them (the docs list them with their schemas).
pub mod topics {
    /// `foxglove.FrameTransforms`: world -> base, the legs' joints, base -> object, base -> tactile.
    pub const TF: &str = "/tf";
    /// `foxglove.SceneUpdate`: the links and the object as primitives locked to their frames.
    pub const SCENE: &str = "/scene";
    /// `foxglove.RawImage` (mono8, columns x rows): the taxel map.
    pub const TACTILE_IMAGE: &str = "/tactile/image";
    /// `foxglove.Grid` (uint8 `contact`): the taxel map on the skin in 3D.
    pub const TACTILE_GRID: &str = "/tactile/grid";
    /// `foxglove.JointStates`: positions (rad), velocities (rad/s), torques (N m).
    pub const JOINT_STATES: &str = "/joint_states";
    /// `foxglove.JointStates`: the position targets sent (rad).
    pub const JOINT_TARGETS: &str = "/joint_targets";
    /// JSON `locotouch.FootContacts`: FR, FL, RR, RL in contact.
    pub const FOOT_CONTACTS: &str = "/foot_contacts";
    /// JSON `locotouch.Command`: the velocity command.
    pub const COMMAND: &str = "/cmd";
    /// JSON `locotouch.Base`: the IMU's gyro and gravity, the measured base velocity.
    pub const BASE: &str = "/base";
    /// JSON `locotouch.SupervisorMode`: the mode (name and number) and the last fault.
    pub const MODE: &str = "/supervisor/mode";
    /// JSON `locotouch.Timing`: the policy step's compute time, the 500 Hz loop's figures.
    pub const TIMING: &str = "/timing";
    /// `foxglove.Log`: mode changes, faults and other events.
    pub const EVENTS: &str = "/events";
    /// JSON `locotouch.RecordingHeader`: the recording format's header line (once).
    pub const RECORDING_HEADER: &str = "/locotouch/header";
    /// JSON `locotouch.RecordingFrame`: each frame as its line of the recording format.
    pub const RECORDING_FRAME: &str = "/locotouch/frame";
}

/// The supervisor's mode as a number for plots (the order of [`Mode`]'s variants).
pub fn mode_code(mode: Mode) -> u8 {
    match mode {
        Mode::LieDown => 0,
        Mode::StandUp => 1,
        Mode::Stand => 2,
        Mode::Policy => 3,
        Mode::ZeroCommandPolicy => 4,
        Mode::Damping => 5,
    }
}

/// Timing figures that go with a step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTiming {
    /// The policy step's time from its tick to the action, s.
    pub policy_compute_s: Option<f64>,
    /// The 500 Hz loop's figures at the step.
    pub low_level: Option<LoopTiming>,
}

/// One instant of a run: the recording format's frame and what the format leaves out.
#[derive(Debug, Clone, Copy)]
pub struct Sample<'a> {
    /// The frame (time, object pose, taxels, joints, ...).
    pub frame: &'a RecordedFrame,
    /// The base's pose in the world `[x, y, z, qw, qx, qy, qz]`, if known.
    pub base_in_world: Option<[f64; 7]>,
    /// Joint torques (estimated by the motors, or the simulator's), N m, environment order.
    pub joint_torques_nm: Option<[f64; NUM_JOINTS]>,
    /// The supervisor's mode.
    pub mode: Option<Mode>,
    /// Timing figures.
    pub timing: StepTiming,
    /// Whether the instant is a frame of the recording format (a policy step); `false` for
    /// the robot outside the policy (standing up, lying down): then only the views' channels
    /// get it, not `/locotouch/frame`, `/joint_targets` or `/cmd`.
    pub recording_frame: bool,
}

impl<'a> Sample<'a> {
    /// A frame with nothing else.
    pub fn frame(frame: &'a RecordedFrame) -> Self {
        Self {
            frame,
            base_in_world: None,
            joint_torques_nm: None,
            mode: None,
            timing: StepTiming::default(),
            recording_frame: true,
        }
    }
}

/// The level of an event in the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventLevel {
    /// Information (a mode change).
    Info,
    /// Something went wrong but the run goes on (a fault the supervisor handled).
    Warning,
    /// The run could not go on as planned.
    Error,
}

fn json_schema(title: &str, properties: Value) -> Schema {
    let schema = json!({"title": title, "type": "object", "properties": properties});
    Schema::new(title, "jsonschema", schema.to_string().into_bytes())
}

fn numbers(n: usize, unit: &str) -> Value {
    json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n, "description": unit})
}

/// Every channel of a run on one context.
pub(crate) struct RunChannels {
    tf: Channel<FrameTransforms>,
    scene: Channel<SceneUpdate>,
    image: Channel<RawImage>,
    grid: Channel<Grid>,
    joints: Channel<JointStates>,
    targets: Channel<JointStates>,
    events: Channel<Log>,
    contacts: Arc<RawChannel>,
    command: Arc<RawChannel>,
    base: Arc<RawChannel>,
    mode: Arc<RawChannel>,
    timing: Arc<RawChannel>,
    header: Arc<RawChannel>,
    frame: Arc<RawChannel>,
    header_json: String,
    object: locotouch_tactile::ObjectShape,
    layout: SensorLayout,
    /// Nanoseconds since the Unix epoch of the run's t = 0.
    t0_ns: u64,
    last_scene_ns: Option<u64>,
    scene_period_ns: u64,
    /// Send the header again with each scene (a live viewer may connect at any time).
    pub(crate) repeat_header: bool,
}

fn raw(ctx: &Arc<Context>, topic: &str, schema: Schema) -> Result<Arc<RawChannel>> {
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(schema)
        .build_raw()
        .map_err(|e| VizError::Foxglove {
            context: format!("creating the channel {topic}"),
            message: e.to_string(),
        })
}

impl RunChannels {
    pub(crate) fn new(
        ctx: &Arc<Context>,
        header: &RecordingHeader,
        t0_ns: u64,
        scene_period_s: f64,
    ) -> Result<Self> {
        use topics::*;
        let (rows, cols) = header.grid();
        let vec3 = |unit: &str| numbers(3, unit);
        let channels = Self {
            tf: ctx.channel_builder(TF).build(),
            scene: ctx.channel_builder(SCENE).build(),
            image: ctx.channel_builder(TACTILE_IMAGE).build(),
            grid: ctx.channel_builder(TACTILE_GRID).build(),
            joints: ctx.channel_builder(JOINT_STATES).build(),
            targets: ctx.channel_builder(JOINT_TARGETS).build(),
            events: ctx.channel_builder(EVENTS).build(),
            contacts: raw(
                ctx,
                FOOT_CONTACTS,
                json_schema(
                    "locotouch.FootContacts",
                    json!({"FR": {"type": "boolean"}, "FL": {"type": "boolean"},
                           "RR": {"type": "boolean"}, "RL": {"type": "boolean"}}),
                ),
            )?,
            command: raw(
                ctx,
                COMMAND,
                json_schema(
                    "locotouch.Command",
                    json!({"vx_m_s": {"type": "number"}, "vy_m_s": {"type": "number"},
                           "wz_rad_s": {"type": "number"}}),
                ),
            )?,
            base: raw(
                ctx,
                BASE,
                json_schema(
                    "locotouch.Base",
                    json!({"ang_vel_rad_s": vec3("rad/s, base frame"),
                           "gravity": vec3("unit vector, base frame"),
                           "lin_vel_m_s": vec3("m/s, base frame")}),
                ),
            )?,
            mode: raw(
                ctx,
                MODE,
                json_schema(
                    "locotouch.SupervisorMode",
                    json!({"mode": {"type": "string"}, "code": {"type": "integer",
                           "description": "0 LieDown, 1 StandUp, 2 Stand, 3 Policy, 4 ZeroCommandPolicy, 5 Damping"},
                           "fault": {"type": ["string", "null"]}}),
                ),
            )?,
            timing: raw(
                ctx,
                TIMING,
                json_schema(
                    "locotouch.Timing",
                    json!({"policy_compute_s": {"type": "number"},
                           "loop_ticks": {"type": "integer"},
                           "loop_period_s": {"type": "number"},
                           "loop_max_jitter_s": {"type": "number"},
                           "loop_overruns": {"type": "integer"},
                           "state_age_s": {"type": "number"}}),
                ),
            )?,
            header: raw(
                ctx,
                RECORDING_HEADER,
                Schema::new(
                    "locotouch.RecordingHeader",
                    "jsonschema",
                    json!({"title": "locotouch.RecordingHeader", "type": "object",
                           "description": "the header line of the locotouch recording format, version 1"})
                    .to_string()
                    .into_bytes(),
                ),
            )?,
            frame: raw(
                ctx,
                RECORDING_FRAME,
                json_schema(
                    "locotouch.RecordingFrame",
                    json!({"t": {"type": "number"}, "object_in_base": numbers(7, "x y z m, qw qx qy qz"),
                           "taxels": {"type": "string"}, "q": numbers(12, "rad"), "dq": numbers(12, "rad/s"),
                           "q_target": numbers(12, "rad"), "base_ang_vel": vec3("rad/s"),
                           "gravity": vec3("unit"), "base_lin_vel": vec3("m/s"),
                           "foot_contact": {"type": "array", "items": {"type": "boolean"}},
                           "cmd": vec3("vx m/s, vy m/s, wz rad/s")}),
                ),
            )?,
            header_json: header_line(header)?,
            object: header.object,
            layout: layout_for(rows, cols),
            t0_ns,
            last_scene_ns: None,
            scene_period_ns: (scene_period_s.max(0.01) * 1e9) as u64,
            repeat_header: false,
        };
        // The header at t = 0, before any frame (a run with no frame still reads back).
        channels.header.log_with_meta(
            channels.header_json.as_bytes(),
            PartialMetadata::with_log_time(t0_ns),
        );
        Ok(channels)
    }

    /// Nanoseconds since the epoch of run time `t_s`.
    pub(crate) fn at(&self, t_s: f64) -> u64 {
        self.t0_ns
            .saturating_add((t_s.max(0.0) * 1e9).round() as u64)
    }

    fn log_json(channel: &RawChannel, value: &Value, t_ns: u64) {
        channel.log_with_meta(
            value.to_string().as_bytes(),
            PartialMetadata::with_log_time(t_ns),
        );
    }

    /// Whether any sink (a file, a subscribed viewer) takes these channels now.
    #[cfg(feature = "live")]
    pub(crate) fn has_sinks(&self) -> bool {
        self.tf.has_sinks()
            || self.joints.has_sinks()
            || self.image.has_sinks()
            || self.frame.has_sinks()
            || self.mode.has_sinks()
            || self.timing.has_sinks()
            || self.scene.has_sinks()
            || self.grid.has_sinks()
    }

    pub(crate) fn log(&mut self, s: &Sample) {
        let f = s.frame;
        let t = self.at(f.t_s);
        let meta = || PartialMetadata::with_log_time(t);
        let scene_due = self.scene.has_sinks()
            && self
                .last_scene_ns
                .is_none_or(|l| t >= l.saturating_add(self.scene_period_ns));
        if self.repeat_header && scene_due {
            self.header
                .log_with_meta(self.header_json.as_bytes(), meta());
        }
        if scene_due {
            self.scene
                .log_with_time(&scene_update(t, Some(&self.object)), t);
            self.last_scene_ns = Some(t);
        }
        if s.recording_frame {
            self.frame.log_with_meta(frame_line(f).as_bytes(), meta());
        }
        let zero = [0.0; NUM_JOINTS];
        let q = f.q.unwrap_or(zero);
        self.tf.log_with_time(
            &frame_transforms(t, s.base_in_world, &q, f.object_in_base, &self.layout),
            t,
        );
        self.image.log_with_time(&taxel_image(t, &f.taxels), t);
        self.grid
            .log_with_time(&taxel_grid(t, &f.taxels, &self.layout), t);
        if f.q.is_some() || f.dq.is_some() || s.joint_torques_nm.is_some() {
            self.joints.log_with_time(
                &JointStates {
                    timestamp: Some(timestamp(t)),
                    joints: (0..NUM_JOINTS)
                        .map(|k| JointState {
                            name: JOINT_NAMES[k].into(),
                            position: f.q.map(|v| v[k]),
                            velocity: f.dq.map(|v| v[k]),
                            effort: s.joint_torques_nm.map(|v| v[k]),
                            acceleration: None,
                        })
                        .collect(),
                },
                t,
            );
        }
        if let Some(target) = f.q_target.filter(|_| s.recording_frame) {
            self.targets.log_with_time(
                &JointStates {
                    timestamp: Some(timestamp(t)),
                    joints: (0..NUM_JOINTS)
                        .map(|k| JointState {
                            name: JOINT_NAMES[k].into(),
                            position: Some(target[k]),
                            ..Default::default()
                        })
                        .collect(),
                },
                t,
            );
        }
        if let Some(c) = f.foot_contact {
            Self::log_json(
                &self.contacts,
                &json!({"FR": c[0], "FL": c[1], "RR": c[2], "RL": c[3]}),
                t,
            );
        }
        if let Some(c) = f.cmd.filter(|_| s.recording_frame) {
            Self::log_json(
                &self.command,
                &json!({"vx_m_s": c[0], "vy_m_s": c[1], "wz_rad_s": c[2]}),
                t,
            );
        }
        if f.base_ang_vel.is_some() || f.gravity.is_some() || f.base_lin_vel.is_some() {
            Self::log_json(
                &self.base,
                &json!({"ang_vel_rad_s": f.base_ang_vel, "gravity": f.gravity,
                        "lin_vel_m_s": f.base_lin_vel}),
                t,
            );
        }
        if let Some(mode) = s.mode {
            Self::log_json(
                &self.mode,
                &json!({"mode": format!("{mode:?}"), "code": mode_code(mode), "fault": Value::Null}),
                t,
            );
        }
        let timing = s.timing;
        if timing.policy_compute_s.is_some() || timing.low_level.is_some() {
            let mut v = json!({});
            if let Some(c) = timing.policy_compute_s {
                v["policy_compute_s"] = json!(c);
            }
            if let Some(l) = timing.low_level {
                v["loop_ticks"] = json!(l.ticks);
                v["loop_period_s"] = json!(l.period_s);
                v["loop_max_jitter_s"] = json!(l.max_jitter_s);
                v["loop_overruns"] = json!(l.overruns);
                v["state_age_s"] = json!(l.state_age_s);
            }
            Self::log_json(&self.timing, &v, t);
        }
    }

    /// A mode change (and the fault that caused it, if any) on the mode channel and the log.
    pub(crate) fn log_mode(&mut self, t_s: f64, mode: Mode, fault: Option<Fault>) {
        let t = self.at(t_s);
        let fault_text = fault.map(|f| format!("{f:?}"));
        Self::log_json(
            &self.mode,
            &json!({"mode": format!("{mode:?}"), "code": mode_code(mode), "fault": fault_text}),
            t,
        );
        let (level, message) = match (&fault_text, mode) {
            (Some(f), Mode::Damping) => {
                (EventLevel::Error, format!("mode {mode:?} after fault {f}"))
            }
            (Some(f), _) => (
                EventLevel::Warning,
                format!("mode {mode:?} (last fault {f})"),
            ),
            (None, _) => (EventLevel::Info, format!("mode {mode:?}")),
        };
        self.log_event(t_s, level, &message);
    }

    /// A line in the event log.
    pub(crate) fn log_event(&mut self, t_s: f64, level: EventLevel, message: &str) {
        use foxglove::messages::log::Level;
        let t = self.at(t_s);
        let level = match level {
            EventLevel::Info => Level::Info,
            EventLevel::Warning => Level::Warning,
            EventLevel::Error => Level::Error,
        };
        self.events.log_with_time(
            &Log {
                timestamp: Some(timestamp(t)),
                level: level as i32,
                message: message.into(),
                name: "locotouch".into(),
                ..Default::default()
            },
            t,
        );
    }
}
