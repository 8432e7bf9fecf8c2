//! # locotouch-go1
//!
//! The Unitree Go1 low-level protocol for the LocoTouch deployment: [`LowCmd`] (614 bytes) and
//! [`LowState`] (807 bytes) encoded and decoded exactly as on the wire, with the SDK's CRC in
//! its plain and "encrypted" forms ([`CrcMode`]). Decoding never panics; values the wire
//! cannot carry are refused before sending. [`UdpLink`] sends commands to the motion
//! controller (192.168.123.10:8007 by default) and receives states, counting timeouts and
//! rejected datagrams. [`Supervisor`] is the deployment state machine (lie down, stand up,
//! policy, zero-command policy, damping) with the safety rules: SDK target clamps, the action
//! bound, NaN actions, missed states, stale tactile frames and power protection, each ending in
//! a safe state with its reason. [`spawn_low_level`] runs the 500 Hz loop on its own thread,
//! fed through non-blocking latest-value slots ([`Latest`]); [`EchoRobot`] stands in for the
//! robot on loopback. The full 50 Hz runtime (policy, tactile and gamepad threads) follows.
//!
//! ## Quick start
//!
//! ```
//! use locotouch_go1::{CrcMode, LowCmd, LOW_CMD_LEN};
//! use locotouch_env::default_joint_pos;
//!
//! # fn main() -> Result<(), locotouch_go1::ProtocolError> {
//! let cmd = LowCmd::position(&default_joint_pos(), 25.0, 0.5);
//! let bytes = cmd.encode(CrcMode::Plain)?;
//! assert_eq!(bytes.len(), LOW_CMD_LEN);
//! assert_eq!(LowCmd::decode(&bytes, CrcMode::Plain)?, cmd);
//! # Ok(())
//! # }
//! ```

mod echo_robot;
mod protocol;
mod record;
mod runtime;
mod safety;
mod udp;

pub use echo_robot::EchoRobot;
pub use protocol::{
    CrcMode, HEAD, Imu, LOW_CMD_LEN, LOW_LEVEL, LOW_STATE_LEN, LowCmd, LowState, MODE_DAMPING,
    MODE_SERVO, MotorCmd, MotorState, POS_STOP_F, ProtocolError, VEL_STOP_F, crc32_words,
    from_wire_order, to_wire_order,
};
pub use record::{FOOT_CONTACT_RAW, RunRecorder, StepRecord, recorded_frame};
pub use runtime::{Latest, LoopHandle, LoopInputs, LoopReport, Read, spawn_low_level};
pub use safety::{Button, Fault, Mode, SafetyConfig, Supervisor, TickInput, TickOutput};
pub use udp::{LinkError, LinkStats, UdpConfig, UdpLink};
