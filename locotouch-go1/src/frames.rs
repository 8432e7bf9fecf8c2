//! The frames of the Go1 and its load, the joints' names, and the base's pose from the robot's
//! own sensors: the convention the views (`locotouch-foxglove`) and the ROS 2 bridge
//! (`locotouch-ros2`) share.
//!
//! Frames (`frame_id`s):
//! - `world`: z up, the run's start under the robot (motion capture's origin when there is one);
//! - `base`: the trunk (x forward, y left, z up), child of `world` (the Go1 URDF's `base`);
//! - `<LEG>_hip`, `<LEG>_thigh`, `<LEG>_calf`, `<LEG>_foot` for `LEG` in FR, FL, RR, RL: each
//!   joint's frame after its rotation (hip about x, thigh and calf about y), the foot at the
//!   calf's end; children in that order of `base`;
//! - `object`: the carried object's frame, child of `base`;
//! - `tactile`: the skin, child of `base`, at the sensing plane (the taxel grid lies in it).

use locotouch_env::NUM_JOINTS;
use locotouch_gait::Leg;

/// The world frame's id.
pub const WORLD_FRAME: &str = "world";
/// The trunk's frame id.
pub const BASE_FRAME: &str = "base";
/// The carried object's frame id.
pub const OBJECT_FRAME: &str = "object";
/// The skin's frame id.
pub const TACTILE_FRAME: &str = "tactile";

/// Radius of the foot sphere, m.
pub const FOOT_RADIUS_M: f64 = 0.02;

/// The joint names, in the environment's order (FR, FL, RR, RL x hip, thigh, calf), as the
/// Go1's URDF and `sensor_msgs/JointState` name them.
pub const JOINT_NAMES: [&str; NUM_JOINTS] = [
    "FR_hip_joint",
    "FR_thigh_joint",
    "FR_calf_joint",
    "FL_hip_joint",
    "FL_thigh_joint",
    "FL_calf_joint",
    "RR_hip_joint",
    "RR_thigh_joint",
    "RR_calf_joint",
    "RL_hip_joint",
    "RL_thigh_joint",
    "RL_calf_joint",
];

/// `<leg>_<link>`, the frame id of a leg's link.
pub fn link_frame(leg: Leg, link: &str) -> String {
    format!("{}_{link}", leg.name())
}

/// The base's pose in the world from the robot's own sensors, for a run without motion
/// capture: the IMU's orientation, and a position from the feet in contact (each taken not to
/// slip: the base moves by minus its stance feet's displacement, seen in the world-aligned
/// frame; its height puts the lowest stance foot on the ground). Yaw and position drift as
/// any leg odometry does; good for a view, not for a measurement.
#[derive(Debug, Clone, Default)]
pub struct LegOdometry {
    position_m: [f64; 3],
    last_feet: Option<[[f64; 3]; 4]>,
}

/// `R(q) v` for a unit quaternion `[w, x, y, z]`.
pub fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = q;
    let t = [
        2.0 * (y * v[2] - z * v[1]),
        2.0 * (z * v[0] - x * v[2]),
        2.0 * (x * v[1] - y * v[0]),
    ];
    [
        v[0] + w * t[0] + (y * t[2] - z * t[1]),
        v[1] + w * t[1] + (z * t[0] - x * t[2]),
        v[2] + w * t[2] + (x * t[1] - y * t[0]),
    ]
}

impl LegOdometry {
    /// An estimator at the world's origin.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feeds one instant: joint angles (environment order, rad), foot contacts (FR, FL, RR, RL)
    /// and the base's orientation `[w, x, y, z]`; returns the base's pose
    /// `[x, y, z, qw, qx, qy, qz]`.
    pub fn update(
        &mut self,
        q: &[f64; NUM_JOINTS],
        contacts: [bool; 4],
        orientation: [f64; 4],
    ) -> [f64; 7] {
        let n = orientation.iter().map(|c| c * c).sum::<f64>().sqrt();
        let o = if n > 0.5 {
            orientation.map(|c| c / n)
        } else {
            [1.0, 0.0, 0.0, 0.0]
        };
        let feet: [[f64; 3]; 4] = std::array::from_fn(|l| {
            let leg_q = [q[3 * l] as f32, q[3 * l + 1] as f32, q[3 * l + 2] as f32];
            let f = crate::kinematics::foot_in_base(Leg::ALL[l], leg_q).map(f64::from);
            rotate(o, f)
        });
        if let Some(last) = self.last_feet {
            let (mut d, mut k) = ([0.0; 2], 0.0);
            for l in 0..4 {
                if contacts[l] {
                    d[0] += last[l][0] - feet[l][0];
                    d[1] += last[l][1] - feet[l][1];
                    k += 1.0;
                }
            }
            if k > 0.0 {
                self.position_m[0] += d[0] / k;
                self.position_m[1] += d[1] / k;
            }
        }
        let lowest = (0..4)
            .filter(|&l| contacts[l])
            .map(|l| feet[l][2])
            .fold(f64::INFINITY, f64::min);
        if lowest.is_finite() {
            self.position_m[2] = FOOT_RADIUS_M - lowest;
        }
        self.last_feet = Some(feet);
        let p = self.position_m;
        [p[0], p[1], p[2], o[0], o[1], o[2], o[3]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leg_odometry_follows_a_base_that_slides_over_planted_feet() {
        let mut odo = LegOdometry::new();
        let stand = [
            -0.1, 0.8, -1.5, 0.1, 0.8, -1.5, -0.1, 0.8, -1.5, 0.1, 0.8, -1.5,
        ];
        let p0 = odo.update(&stand, [true; 4], [1.0, 0.0, 0.0, 0.0]);
        assert!(p0[2] > 0.2 && p0[2] < 0.4, "{p0:?}");
        // Thighs swing back by 0.05 rad: the feet move back relative to the base, so the
        // base moved forward.
        let mut moved = stand;
        for l in 0..4 {
            moved[3 * l + 1] += 0.05;
        }
        let p1 = odo.update(&moved, [true; 4], [1.0, 0.0, 0.0, 0.0]);
        assert!(p1[0] > 0.005, "{p1:?}");
        // In the air nothing moves the estimate.
        let p2 = odo.update(&stand, [false; 4], [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(p2[0], p1[0]);
    }
}
