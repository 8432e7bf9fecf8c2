//! The reward terms of the transport task as small pure functions, and the weight table.
//!
//! Each function returns the **unweighted** term; [`RewardWeights`] holds the weights of the
//! paper's reward table (the authors' values), and the environment multiplies by weight and by
//! the policy step (0.02 s, as IsaacLab does) and logs every term under its name.

use serde::{Deserialize, Serialize};

/// `exp(-|v_cmd,xy - v_xy| / sigma)` (the L2 norm, not its square). sigma 0.25 m/s.
pub fn track_lin_vel_xy(cmd_xy: [f32; 2], vel_xy_in_base: [f32; 2], sigma: f32) -> f32 {
    let (dx, dy) = (cmd_xy[0] - vel_xy_in_base[0], cmd_xy[1] - vel_xy_in_base[1]);
    (-(dx * dx + dy * dy).sqrt() / sigma).exp()
}

/// `exp(-|w_cmd - w_z| / sigma)`. sigma 0.25 rad/s.
pub fn track_ang_vel_z(cmd_wz: f32, wz: f32, sigma: f32) -> f32 {
    (-(cmd_wz - wz).abs() / sigma).exp()
}

/// Sum over feet of `[max contact force over the recent history > threshold] * planar speed`.
/// Threshold 0.5 N.
pub fn foot_slip(max_force_n: [f32; 4], foot_speed_xy_m_s: [f32; 4], threshold_n: f32) -> f32 {
    max_force_n
        .iter()
        .zip(&foot_speed_xy_m_s)
        .filter(|(f, _)| **f > threshold_n)
        .map(|(_, v)| *v)
        .sum()
}

/// Number of feet lower than `height_m` (0.03 m) moving faster than `speed_m_s` (0.1 m/s) in the plane.
pub fn foot_dragging(
    foot_height_m: [f32; 4],
    foot_speed_xy_m_s: [f32; 4],
    height_m: f32,
    speed_m_s: f32,
) -> f32 {
    foot_height_m
        .iter()
        .zip(&foot_speed_xy_m_s)
        .filter(|(h, v)| **h <= height_m && **v > speed_m_s)
        .count() as f32
}

/// `(z - target)^2`, target 0.27 m.
pub fn base_height(z_m: f32, target_m: f32) -> f32 {
    (z_m - target_m).powi(2)
}

/// `v_z^2` of the base.
pub fn base_z_velocity(vz_m_s: f32) -> f32 {
    vz_m_s * vz_m_s
}

/// `g_x^2 + g_y^2` of the projected gravity.
pub fn base_roll_pitch_angle(projected_gravity: [f32; 3]) -> f32 {
    projected_gravity[0].powi(2) + projected_gravity[1].powi(2)
}

/// `|w_x| + |w_y|` of the base.
pub fn base_roll_pitch_velocity(ang_vel_in_base: [f32; 3]) -> f32 {
    ang_vel_in_base[0].abs() + ang_vel_in_base[1].abs()
}

/// How far joints exceed their soft limits (the range shrunk about its middle by `factor`,
/// 0.95), summed, rad.
pub fn joint_position_limit(q: &[f32; 12], limits: &[(f32, f32); 12], factor: f32) -> f32 {
    q.iter()
        .zip(limits)
        .map(|(&q, &(lo, hi))| {
            let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo) * factor);
            (mid - half - q).max(0.0) + (q - (mid + half)).max(0.0)
        })
        .sum()
}

/// `|q - q_default|` (L2), multiplied by `stance_factor` (5) when the command is zero and the
/// body's planar speed is at most `still_speed` (0.3 m/s).
pub fn joint_position(
    q: &[f32; 12],
    q_default: &[f32; 12],
    command_is_zero: bool,
    planar_speed_m_s: f32,
    stance_factor: f32,
    still_speed: f32,
) -> f32 {
    let d = l2(q.iter().zip(q_default).map(|(a, b)| a - b));
    if command_is_zero && planar_speed_m_s <= still_speed {
        stance_factor * d
    } else {
        d
    }
}

/// The L2 norm of a vector (joint accelerations, velocities or torques).
pub fn l2(v: impl IntoIterator<Item = f32>) -> f32 {
    v.into_iter().map(|x| x * x).sum::<f32>().sqrt()
}

/// `sum (a_t - a_{t-1})^2` on the clipped, scaled actions.
pub fn action_rate(action: &[f32; 12], last_action: &[f32; 12]) -> f32 {
    action
        .iter()
        .zip(last_action)
        .map(|(a, b)| (a - b).powi(2))
        .sum()
}

/// Number of thigh and calf bodies touching with more than `threshold_n` (0.1 N).
pub fn body_collisions(max_force_n: &[f32], threshold_n: f32) -> f32 {
    max_force_n.iter().filter(|f| **f > threshold_n).count() as f32
}

/// Planar world distance between object and robot root, counted only with a non-zero command.
pub fn object_xy_position(distance_xy_m: f32, command_is_zero: bool) -> f32 {
    if command_is_zero { 0.0 } else { distance_xy_m }
}

/// Relative yaw wrapped to (-pi/2, pi/2] (a cylinder is symmetric end to end), squared, counted
/// only with a non-zero command.
pub fn object_yaw_alignment(relative_yaw_rad: f32, command_is_zero: bool) -> f32 {
    if command_is_zero {
        return 0.0;
    }
    let half = std::f32::consts::FRAC_PI_2;
    let mut y = (relative_yaw_rad + half).rem_euclid(std::f32::consts::PI) - half;
    if y <= -half {
        y += std::f32::consts::PI;
    }
    y * y
}

/// 1 when the object is in danger: `|x| > 0.125` or `|y| > 0.097` or `z < 0.095` (robot frame,
/// m) or its planar speed relative to the robot exceeds 2.5 m/s.
pub fn object_dangerous_state(
    pos_in_base: [f32; 3],
    rel_speed_xy_m_s: f32,
    limits: &DangerLimits,
) -> f32 {
    let danger = pos_in_base[0].abs() > limits.x_max_m
        || pos_in_base[1].abs() > limits.y_max_m
        || pos_in_base[2] < limits.z_min_m
        || rel_speed_xy_m_s > limits.speed_max_m_s;
    if danger { 1.0 } else { 0.0 }
}

/// Bounds of [`object_dangerous_state`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DangerLimits {
    /// |x| bound, m. Default 0.125.
    pub x_max_m: f32,
    /// |y| bound, m. Default 0.097.
    pub y_max_m: f32,
    /// Lowest z, m. Default 0.095.
    pub z_min_m: f32,
    /// Highest relative planar speed, m/s. Default 2.5.
    pub speed_max_m_s: f32,
}

impl Default for DangerLimits {
    fn default() -> Self {
        Self {
            x_max_m: 0.125,
            y_max_m: 0.097,
            z_min_m: 0.095,
            speed_max_m_s: 2.5,
        }
    }
}

/// The weight of every term, by name (the authors' values; negative weights are costs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardWeights {
    /// Alive bonus. +10.
    pub alive: f32,
    /// Linear velocity tracking. +1.
    pub track_lin_vel_xy: f32,
    /// Yaw-rate tracking. +0.5.
    pub track_ang_vel_z: f32,
    /// Foot slip. -1.
    pub foot_slip: f32,
    /// Foot dragging. -0.1.
    pub foot_dragging: f32,
    /// The adaptive gait reward (`locotouch-gait`). +0.5.
    pub gait: f32,
    /// Base height. -0.5.
    pub track_base_height: f32,
    /// Base vertical velocity. -1.
    pub base_z_velocity: f32,
    /// Base roll and pitch. -1.
    pub base_roll_pitch_angle: f32,
    /// Base roll and pitch rates. -0.2.
    pub base_roll_pitch_velocity: f32,
    /// Soft joint limits. -10.
    pub joint_position_limit: f32,
    /// Distance from the default pose. -0.5.
    pub joint_position: f32,
    /// Joint accelerations. -5e-6.
    pub joint_acceleration: f32,
    /// Joint velocities. -5e-3.
    pub joint_velocity: f32,
    /// Joint torques. -2.5e-4.
    pub joint_torque: f32,
    /// Action rate. -0.75.
    pub action_rate: f32,
    /// Thigh and calf collisions. -5.
    pub thigh_calf_collision: f32,
    /// Object planar distance. -50.
    pub object_xy_position: f32,
    /// Object vertical velocity. -0.5.
    pub object_z_velocity: f32,
    /// Object roll angle (cylinder). -0.05.
    pub object_roll_angle: f32,
    /// Object roll velocity (cylinder). -0.05.
    pub object_roll_velocity: f32,
    /// Object yaw alignment (cylinder). -0.1.
    pub object_yaw_alignment: f32,
    /// Object in danger. -50.
    pub object_dangerous_state: f32,
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self {
            alive: 10.0,
            track_lin_vel_xy: 1.0,
            track_ang_vel_z: 0.5,
            foot_slip: -1.0,
            foot_dragging: -0.1,
            gait: 0.5,
            track_base_height: -0.5,
            base_z_velocity: -1.0,
            base_roll_pitch_angle: -1.0,
            base_roll_pitch_velocity: -0.2,
            joint_position_limit: -10.0,
            joint_position: -0.5,
            joint_acceleration: -5e-6,
            joint_velocity: -5e-3,
            joint_torque: -2.5e-4,
            action_rate: -0.75,
            thigh_calf_collision: -5.0,
            object_xy_position: -50.0,
            object_z_velocity: -0.5,
            object_roll_angle: -0.05,
            object_roll_velocity: -0.05,
            object_yaw_alignment: -0.1,
            object_dangerous_state: -50.0,
        }
    }
}

impl RewardWeights {
    /// The locomotion-only baseline: the same table without the object terms.
    pub fn locomotion_only() -> Self {
        Self {
            object_xy_position: 0.0,
            object_z_velocity: 0.0,
            object_roll_angle: 0.0,
            object_roll_velocity: 0.0,
            object_yaw_alignment: 0.0,
            object_dangerous_state: 0.0,
            ..Self::default()
        }
    }

    /// Every `(name, weight)` pair, in the table's order (the names the environment logs).
    pub fn named(&self) -> [(&'static str, f32); 23] {
        [
            ("alive", self.alive),
            ("track_lin_vel_xy", self.track_lin_vel_xy),
            ("track_ang_vel_z", self.track_ang_vel_z),
            ("foot_slip", self.foot_slip),
            ("foot_dragging", self.foot_dragging),
            ("gait", self.gait),
            ("track_base_height", self.track_base_height),
            ("base_z_velocity", self.base_z_velocity),
            ("base_roll_pitch_angle", self.base_roll_pitch_angle),
            ("base_roll_pitch_velocity", self.base_roll_pitch_velocity),
            ("joint_position_limit", self.joint_position_limit),
            ("joint_position", self.joint_position),
            ("joint_acceleration", self.joint_acceleration),
            ("joint_velocity", self.joint_velocity),
            ("joint_torque", self.joint_torque),
            ("action_rate", self.action_rate),
            ("thigh_calf_collision", self.thigh_calf_collision),
            ("object_xy_position", self.object_xy_position),
            ("object_z_velocity", self.object_z_velocity),
            ("object_roll_angle", self.object_roll_angle),
            ("object_roll_velocity", self.object_roll_velocity),
            ("object_yaw_alignment", self.object_yaw_alignment),
            ("object_dangerous_state", self.object_dangerous_state),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn terms_match_hand_computed_values() {
        assert!(
            (track_lin_vel_xy([0.3, 0.0], [0.0, 0.4], 0.25) - (-0.5f32 / 0.25).exp()).abs() < 1e-6
        );
        assert!((track_ang_vel_z(0.5, 0.25, 0.25) - (-1.0f32).exp()).abs() < 1e-6);
        assert_eq!(
            foot_slip([0.6, 0.4, 1.0, 0.0], [0.2, 5.0, 0.1, 9.0], 0.5),
            0.3
        );
        assert_eq!(
            foot_dragging([0.02, 0.05, 0.03, 0.0], [0.2, 0.2, 0.2, 0.05], 0.03, 0.1),
            2.0
        );
        assert!((base_height(0.3, 0.27) - 0.0009).abs() < 1e-7);
        assert_eq!(
            base_roll_pitch_angle([0.1, 0.2, -0.97]),
            0.1f32 * 0.1 + 0.2 * 0.2
        );
        assert_eq!(base_roll_pitch_velocity([-0.5, 0.25, 3.0]), 0.75);
        let limits = [(-1.0f32, 1.0f32); 12];
        let mut q = [0.0f32; 12];
        q[0] = 0.97; // soft bound 0.95: 0.02 over
        q[1] = -1.0; // 0.05 under
        assert!((joint_position_limit(&q, &limits, 0.95) - 0.07).abs() < 1e-6);
        let q0 = [0.0f32; 12];
        let mut q = [0.0f32; 12];
        q[0] = 0.3;
        q[1] = 0.4;
        assert!((joint_position(&q, &q0, false, 0.0, 5.0, 0.3) - 0.5).abs() < 1e-6);
        assert!((joint_position(&q, &q0, true, 0.2, 5.0, 0.3) - 2.5).abs() < 1e-6);
        assert!((joint_position(&q, &q0, true, 0.5, 5.0, 0.3) - 0.5).abs() < 1e-6);
        assert_eq!(body_collisions(&[0.05, 0.2, 3.0, 0.1], 0.1), 2.0);
        assert_eq!(object_xy_position(0.2, true), 0.0);
        assert!(
            (object_yaw_alignment(std::f32::consts::PI - 0.1, false) - 0.01).abs() < 1e-5,
            "a cylinder turned end to end is aligned"
        );
        assert!((object_yaw_alignment(0.3, false) - 0.09).abs() < 1e-6);
        let d = DangerLimits::default();
        assert_eq!(object_dangerous_state([0.0, 0.0, 0.14], 0.1, &d), 0.0);
        assert_eq!(object_dangerous_state([0.13, 0.0, 0.14], 0.1, &d), 1.0);
        assert_eq!(object_dangerous_state([0.0, 0.0, 0.09], 0.1, &d), 1.0);
        assert_eq!(object_dangerous_state([0.0, 0.0, 0.14], 3.0, &d), 1.0);
    }

    #[test]
    fn the_weight_table_is_the_authors() {
        let w = RewardWeights::default();
        let named = w.named();
        assert_eq!(named.len(), 23);
        assert_eq!(
            named.iter().filter(|(_, v)| *v > 0.0).count(),
            4,
            "alive, two tracking terms and gait are bonuses"
        );
        assert_eq!(
            RewardWeights::locomotion_only()
                .named()
                .iter()
                .filter(|(n, v)| n.starts_with("object") && *v != 0.0)
                .count(),
            0
        );
        let names: std::collections::HashSet<_> = named.iter().map(|(n, _)| *n).collect();
        assert_eq!(names.len(), 23, "names are unique");
    }
}
