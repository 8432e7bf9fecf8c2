//! The ROS 2 messages the bridge speaks, as serde structs whose field order and types are the
//! `.msg` definitions' (the CDR encoding follows the declaration order): a ROS 2 node, a
//! `ros2 topic echo` or any DDS peer with the ROS 2 type names decodes them.
//!
//! Each type's DDS name is the ROS 2 mapping of its package and name
//! (`sensor_msgs::msg::dds_::JointState_` for `sensor_msgs/msg/JointState`): see
//! [`RosMessage::PACKAGE`] and [`RosMessage::NAME`].

use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

/// A message type of a ROS 2 package.
pub trait RosMessage: Serialize + for<'de> Deserialize<'de> + 'static {
    /// The ROS 2 package (`sensor_msgs`).
    const PACKAGE: &'static str;
    /// The type's name in the package (`JointState`).
    const NAME: &'static str;
}

macro_rules! ros_message {
    ($ty:ty, $package:literal, $name:literal) => {
        impl RosMessage for $ty {
            const PACKAGE: &'static str = $package;
            const NAME: &'static str = $name;
        }
    };
}

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the Unix epoch (ROS time).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second, `0..1e9`.
    pub nanosec: u32,
}

impl Time {
    /// The time `t_ns` nanoseconds after the Unix epoch (saturating at `i32::MAX` seconds).
    pub fn from_unix_ns(t_ns: u64) -> Self {
        Self {
            sec: i32::try_from(t_ns / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (t_ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the Unix epoch (negative seconds count as zero).
    pub fn unix_ns(&self) -> u64 {
        u64::try_from(self.sec).unwrap_or(0) * 1_000_000_000 + u64::from(self.nanosec)
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    /// When the data was measured.
    pub stamp: Time,
    /// The frame the data is in (see `locotouch_go1::frames`).
    pub frame_id: String,
}

/// `sensor_msgs/msg/JointState`: the Go1's 12 joints by their URDF names.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp; `frame_id` empty, as joint states have none.
    pub header: Header,
    /// Joint names (`FR_hip_joint`, ...).
    pub name: Vec<String>,
    /// Positions, rad.
    pub position: Vec<f64>,
    /// Velocities, rad/s.
    pub velocity: Vec<f64>,
    /// The motors' torque estimates, N m.
    pub effort: Vec<f64>,
}
ros_message!(JointState, "sensor_msgs", "JointState");

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl From<[f64; 3]> for Vector3 {
    fn from(v: [f64; 3]) -> Self {
        Self {
            x: v[0],
            y: v[1],
            z: v[2],
        }
    }
}

/// `geometry_msgs/msg/Quaternion` (x, y, z, w on the wire: mind the order; this project's
/// arrays are `[w, x, y, z]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self::from_wxyz([1.0, 0.0, 0.0, 0.0])
    }
}

impl Quaternion {
    /// From `[w, x, y, z]`.
    pub fn from_wxyz(q: [f64; 4]) -> Self {
        Self {
            x: q[1],
            y: q[2],
            z: q[3],
            w: q[0],
        }
    }

    /// As `[w, x, y, z]`.
    pub fn wxyz(&self) -> [f64; 4] {
        [self.w, self.x, self.y, self.z]
    }
}

/// `sensor_msgs/msg/Imu`, in the `base` frame.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Imu {
    /// Stamp and frame (`base`).
    pub header: Header,
    /// The base's orientation in the world (the IMU's estimate).
    pub orientation: Quaternion,
    /// Row-major 3 x 3; all zeros: unknown.
    pub orientation_covariance: [f64; 9],
    /// The gyroscope, rad/s.
    pub angular_velocity: Vector3,
    /// Row-major 3 x 3; all zeros: unknown.
    pub angular_velocity_covariance: [f64; 9],
    /// The accelerometer, m/s^2.
    pub linear_acceleration: Vector3,
    /// Row-major 3 x 3; all zeros: unknown.
    pub linear_acceleration_covariance: [f64; 9],
}
ros_message!(Imu, "sensor_msgs", "Imu");

/// `sensor_msgs/msg/Image`: the taxel map, `mono8`, one row of taxels per image row (17 rows of
/// 13, front row first), 255 where a taxel is in contact.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Image {
    /// Stamp and frame (`tactile`).
    pub header: Header,
    /// Rows (17).
    pub height: u32,
    /// Columns (13).
    pub width: u32,
    /// `mono8`.
    pub encoding: String,
    /// 0: little-endian (irrelevant for 8-bit data).
    pub is_bigendian: u8,
    /// Bytes per row (= width).
    pub step: u32,
    /// `height * step` bytes, row-major.
    pub data: Vec<u8>,
}
ros_message!(Image, "sensor_msgs", "Image");

/// `std_msgs/msg/MultiArrayDimension`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    /// The dimension's name.
    pub label: String,
    /// Its length.
    pub size: u32,
    /// Its stride.
    pub stride: u32,
}

/// `std_msgs/msg/MultiArrayLayout`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    /// The dimensions.
    pub dim: Vec<MultiArrayDimension>,
    /// Padding before the data.
    pub data_offset: u32,
}

/// `std_msgs/msg/UInt8MultiArray`: the foot contacts, FR, FL, RR, RL, 1 in contact.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct UInt8MultiArray {
    /// One dimension labelled `FR,FL,RR,RL`, size 4.
    pub layout: MultiArrayLayout,
    /// The values.
    pub data: Vec<u8>,
}
ros_message!(UInt8MultiArray, "std_msgs", "UInt8MultiArray");

/// `std_msgs/msg/String`: the supervisor's mode by name.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}
ros_message!(StringMsg, "std_msgs", "String");

/// `geometry_msgs/msg/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// z, m.
    pub z: f64,
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// Position, m.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/Twist`: on `cmd_vel`, the base's velocity command (linear.x forward m/s,
/// linear.y left m/s, angular.z yaw rate rad/s; the other three are ignored).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}
ros_message!(Twist, "geometry_msgs", "Twist");

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6 x 6 over (x, y, z, rot x, rot y, rot z).
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Row-major 6 x 6 over (x, y, z, rot x, rot y, rot z).
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `nav_msgs/msg/Odometry`: the base's pose in `odom` and its velocity in `base` (REP 105).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    /// Stamp and the pose's frame (`odom`).
    pub header: Header,
    /// The twist's frame (`base`).
    pub child_frame_id: String,
    /// The base's pose in `odom`.
    pub pose: PoseWithCovariance,
    /// The base's velocity in `base`.
    pub twist: TwistWithCovariance,
}
ros_message!(Odometry, "nav_msgs", "Odometry");
