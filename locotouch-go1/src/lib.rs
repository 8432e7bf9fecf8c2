//! # locotouch-go1
//!
//! The LocoTouch deployment stack for a Unitree Go1, as the authors ran it on the robot, in
//! Rust and without ROS:
//!
//! - **Protocol**: [`LowCmd`] (614 bytes) and [`LowState`] (807 bytes) encoded and decoded
//!   exactly as on the wire, with the SDK's CRC in its plain and "encrypted" forms
//!   ([`CrcMode`]). Decoding never panics; values the wire cannot carry are refused before
//!   sending. Motor order FR, FL, RR, RL x hip, thigh, calf, mapped to the environment's order
//!   in one place ([`to_wire_order`], [`from_wire_order`]).
//! - **Link**: [`UdpLink`] sends commands to the motion controller (192.168.123.10:8007 by
//!   default) and receives states, dropping corrupt, duplicated and reordered ones and counting
//!   everything ([`LinkStats`]).
//! - **Safety**: [`Supervisor`], the state machine (lie down, stand up over 2 s, policy,
//!   zero-command policy, damping) with the SDK's target clamps and power protection, the
//!   action bound, NaN actions and state, tactile and action timeouts, each ending in a safe
//!   state with its [`Fault`].
//! - **Runtime**: [`Deployment`] runs four threads joined by latest-value slots
//!   ([`LoopSlots`], [`Latest`]): the 500 Hz low-level loop ([`spawn_low_level`]), the 50 Hz
//!   policy on `locotouch-env`'s own [`locotouch_env::ObservationBuilder`] with deadline
//!   monitoring and a GRU reset when a policy mode starts ([`spawn_policy`], [`Controller`],
//!   [`load_controller`]), tactile acquisition ([`spawn_tactile`]: the real board through
//!   [`SerialSensor`]) and the operator ([`spawn_operator`]: the Go1's [`UnitreeRemote`], a
//!   [`LinuxJoystick`], the [`Keyboard`] or a [`ScriptedOperator`]). Every run can be recorded
//!   in the discrepancy workflow's format ([`recorder`], [`RunRecorder`]).
//! - **Without a robot**: with feature `sim`, `SimGo1` speaks LowCmd / LowState on 127.0.0.1,
//!   backed by the rapier world of `locotouch-env` (object on the back, simulated skin);
//!   [`FaultProxy`] drops, delays, duplicates, corrupts and reorders datagrams between the two.
//!   [`EchoRobot`] is a stand-in that only echoes targets.
//!
//! ## Quick start
//!
//! A command on the wire, and the low-level loop standing up a loopback robot:
//!
//! ```
//! use std::time::Duration;
//! use locotouch_go1::{
//!     Button, CrcMode, EchoRobot, LOW_CMD_LEN, LoopSlots, LowCmd, Mode, SafetyConfig, Supervisor,
//!     UdpConfig, UdpLink, spawn_low_level,
//! };
//! use locotouch_env::default_joint_pos;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let cmd = LowCmd::position(&default_joint_pos(), 25.0, 0.5);
//! let bytes = cmd.encode(CrcMode::Plain)?;
//! assert_eq!(bytes.len(), LOW_CMD_LEN);
//! assert_eq!(LowCmd::decode(&bytes, CrcMode::Plain)?, cmd);
//!
//! let robot = EchoRobot::start(CrcMode::Plain)?;
//! let link = UdpLink::open(UdpConfig {
//!     robot: robot.addr(),
//!     local: ([127, 0, 0, 1], 0).into(),
//!     recv_timeout: Duration::from_micros(500),
//!     ..UdpConfig::default()
//! })?;
//! let safety = SafetyConfig { interpolation_s: 0.05, state_timeout_s: 0.3, ..SafetyConfig::default() };
//! let slots = LoopSlots::default();
//! let handle = spawn_low_level(link, Supervisor::new(safety), slots.clone(), Duration::from_millis(2));
//! slots.buttons.publish(Button::Up);
//! std::thread::sleep(Duration::from_millis(300));
//! let report = handle.stop();
//! assert!(matches!(report.final_mode, Some(Mode::Stand | Mode::StandUp)));
//! # Ok(())
//! # }
//! ```
//!
//! The whole stack on a simulated robot is the workspace's `deploy` example
//! (`cargo run --release --example deploy -- --robot sim`).

#![cfg_attr(docsrs, feature(doc_cfg))]

mod deploy;
mod echo_robot;
mod error;
mod fault_proxy;
pub mod frames;
pub mod kinematics;
mod operator;
mod policy_loop;
mod protocol;
mod record;
mod runtime;
mod safety;
#[cfg(feature = "sim")]
mod sim_robot;
mod tactile_loop;
mod udp;

pub use deploy::{DeployConfig, DeployParts, DeployReport, Deployment};
pub use echo_robot::EchoRobot;
pub use error::RuntimeError;
pub use fault_proxy::{FaultPlan, FaultProxy, ProxyStats};
pub use operator::{
    JoystickMapping, JsEvent, Keyboard, LinuxJoystick, OperatorConfig, OperatorHandle,
    OperatorInput, OperatorReport, OperatorSource, RemoteState, ScriptedOperator, UnitreeRemote,
    spawn_operator,
};
pub use policy_loop::{
    Controller, PolicyConfig, PolicyHandle, PolicyReport, ProprioController, Recorder,
    StudentController, load_controller, proprio_frame, recorder, spawn_policy,
};
pub use protocol::{
    CrcMode, HEAD, Imu, LOW_CMD_LEN, LOW_LEVEL, LOW_STATE_LEN, LowCmd, LowState, MODE_DAMPING,
    MODE_SERVO, MotorCmd, MotorState, POS_STOP_F, ProtocolError, VEL_STOP_F, crc32_words,
    from_wire_order, position_loop_off, rotate_into_body, to_wire_order, velocity_loop_off,
};
pub use record::{
    FOOT_CONTACT_RAW, RunEvent, RunRecorder, RunSink, RunSinks, StepRecord, recorded_frame,
};
pub use runtime::{
    Latest, LoopHandle, LoopReport, LoopSlots, LoopTiming, Read, StateClock, Worker,
    spawn_low_level,
};
pub use safety::{
    Button, Fault, LevelLieDown, LieDown, Mode, ObjectBalance, SafetyConfig, Supervisor, TickInput,
    TickOutput,
};
#[cfg(feature = "sim")]
pub use sim_robot::{SimGo1, SimGo1Config, SimReport, SimStatus, SimTactile};
pub use tactile_loop::{
    SerialSensor, TactileConfig, TactileHandle, TactileReport, TactileSource, spawn_tactile,
};
pub use udp::{LinkError, LinkStats, STALE_RESYNC, UdpConfig, UdpLink};

/// The README's examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
