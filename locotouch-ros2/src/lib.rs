//! A ROS 2 bridge for LocoTouch deployments, in pure Rust (ros2-client on RustDDS: no ROS
//! installation to build or run).
//!
//! [`Ros2Bridge`] publishes the deployment's state; [`Ros2Operator`] drives it from `cmd_vel`.
//! Topics (relative to the node's namespace, [`topics`]):
//!
//! | topic | type | QoS | frame |
//! |---|---|---|---|
//! | `joint_states` | `sensor_msgs/msg/JointState` | best effort | (none) |
//! | `imu/data` | `sensor_msgs/msg/Imu` | best effort | `base` |
//! | `tactile/image` | `sensor_msgs/msg/Image` (`mono8`, 17 x 13) | best effort | `tactile` |
//! | `foot_contacts` | `std_msgs/msg/UInt8MultiArray` (FR, FL, RR, RL) | best effort | |
//! | `odom` | `nav_msgs/msg/Odometry` | best effort | `odom` -> `base` |
//! | `supervisor/mode` | `std_msgs/msg/String` | reliable, transient local | |
//! | `cmd_vel` (subscribed) | `geometry_msgs/msg/Twist` | best effort | `base` |
//!
//! Frames follow `locotouch_go1::frames` (the Go1 URDF's `base`, the skin's `tactile`), with
//! `odom` for the odometry's origin (REP 105), all behind [`Ros2Config::frame_prefix`].
//! Joints carry the URDF's names (`FR_hip_joint`, ...).
//!
//! The bridge never runs DDS on the deployment's threads: the policy thread hands each step
//! to a bounded queue (a full queue drops the step, counted) and a thread of the bridge
//! publishes. A `cmd_vel` older than [`CmdVelConfig::timeout_s`] is a zero command, a twist
//! with a NaN is refused, a sample that does not decode is counted and skipped.
//!
//! ## Quick start
//!
//! ```
//! use locotouch_ros2::{
//!     BridgeConfig, CmdVelConfig, Ros2Bridge, Ros2Config, Ros2Node, Ros2Operator,
//! };
//! use locotouch_go1::OperatorSource;
//!
//! // A node held to 127.0.0.1 (a robot on a network: `Ros2Config::default()`).
//! let node = Ros2Node::open(&Ros2Config::loopback(77))?;
//! let bridge = Ros2Bridge::start(&node, &BridgeConfig::default())?;
//! let mut cmd_vel = Ros2Operator::new(&node, CmdVelConfig::default())?;
//! // Nothing on cmd_vel yet: the operator knows nothing, the command stays zero.
//! assert_eq!(cmd_vel.poll()?, None);
//! // Hand `bridge` to `DeployParts::recorder` and `cmd_vel` to the deployment's operator;
//! // here it only stops.
//! let counts = bridge.finish();
//! assert_eq!(counts.steps, 0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![cfg_attr(docsrs, feature(doc_cfg))]

mod bridge;
mod error;
pub mod msg;
mod node;
mod operator;

pub use bridge::{BridgeConfig, BridgeCounts, CountsHandle, ODOM_FRAME, Ros2Bridge, topics};
pub use error::{Result, Ros2Error};
pub use node::{Ros2Config, Ros2Node};
pub use operator::{CmdVelConfig, CmdVelCounts, CmdVelCountsHandle, Ros2Operator, sticks_for};
/// The ROS 2 client library the node is built on (QoS profiles for [`Ros2Node::publisher`]
/// and [`Ros2Node::subscription`], the DDS layer underneath).
pub use ros2_client;

/// The README's example, compiled as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
