//! The Go1's leg kinematics: foot positions from joint angles and back, in the base frame.
//!
//! The dimensions are the model file's (`locotouch-env/assets/go1_locotouch.xml`, as Unitree's
//! URDF): hip (abduction) joints at (±0.1881, ±0.04675, 0) m from the trunk's origin, the thigh
//! joint 0.08 m outboard of the hip, thigh and calf 0.213 m each, the foot sphere's centre at
//! the calf's end. Angles follow the environment's convention (hip about x, thigh and calf about
//! y; a knee bent backward has a negative calf angle); legs in the workspace order FR, FL, RR,
//! RL. The supervisor's level lie-down uses these to move the feet in the base frame.

use locotouch_gait::Leg;
use std::f32::consts::{PI, TAU};

/// Hip (abduction) joint x offset from the trunk's origin, m (front legs +, rear legs -).
pub const HIP_OFFSET_X_M: f32 = 0.1881;
/// Hip (abduction) joint y offset from the trunk's origin, m (left legs +, right legs -).
pub const HIP_OFFSET_Y_M: f32 = 0.04675;
/// Thigh joint's lateral offset from the hip joint, m (outboard).
pub const THIGH_OFFSET_M: f32 = 0.08;
/// Thigh length (thigh joint to knee), m.
pub const THIGH_LENGTH_M: f32 = 0.213;
/// Calf length (knee to the foot sphere's centre), m.
pub const CALF_LENGTH_M: f32 = 0.213;

/// The hip joint's position in the base frame, m.
pub fn hip_in_base(leg: Leg) -> [f32; 3] {
    let x = if matches!(leg, Leg::FR | Leg::FL) {
        HIP_OFFSET_X_M
    } else {
        -HIP_OFFSET_X_M
    };
    let y = if leg.is_right() {
        -HIP_OFFSET_Y_M
    } else {
        HIP_OFFSET_Y_M
    };
    [x, y, 0.0]
}

fn side_offset_m(leg: Leg) -> f32 {
    if leg.is_right() {
        -THIGH_OFFSET_M
    } else {
        THIGH_OFFSET_M
    }
}

/// The foot's centre in the base frame, m, for joint angles `q` (hip, thigh, calf), rad.
pub fn foot_in_base(leg: Leg, q: [f32; 3]) -> [f32; 3] {
    let [q0, q1, q2] = q;
    // In the thigh's plane (hip rotation undone): forward and down.
    let x = -THIGH_LENGTH_M * q1.sin() - CALF_LENGTH_M * (q1 + q2).sin();
    let z = -THIGH_LENGTH_M * q1.cos() - CALF_LENGTH_M * (q1 + q2).cos();
    let d = side_offset_m(leg);
    let (s, c) = q0.sin_cos();
    let h = hip_in_base(leg);
    [h[0] + x, h[1] + c * d - s * z, h[2] + s * d + c * z]
}

/// Joint angles (hip, thigh, calf), rad, that put the foot's centre at `foot_in_base`, m, with
/// the knee bent backward (calf angle negative) and the foot below the hip. A point out of reach
/// is brought back along the line from the thigh joint to the reachable shell (the leg stretched
/// to 99.9 % of its length, or folded to its shortest 2 cm).
pub fn joints_for_foot(leg: Leg, foot_in_base: [f32; 3]) -> [f32; 3] {
    let h = hip_in_base(leg);
    let (x, y, z) = (
        foot_in_base[0] - h[0],
        foot_in_base[1] - h[1],
        foot_in_base[2] - h[2],
    );
    let d = side_offset_m(leg);
    // In the y-z plane the foot is at distance d sideways and -zp downward in the hip's frame.
    let r2 = (y * y + z * z).max(d * d + 1e-8);
    let zp0 = -(r2 - d * d).sqrt();
    // A difference of two angles: brought into (-pi, pi] (the hip's range is about +-0.86).
    let q0 = (z.atan2(y) - zp0.atan2(d) + PI).rem_euclid(TAU) - PI;
    // The planar two-link problem in the thigh's plane, reach clamped.
    let reach = (x * x + zp0 * zp0).sqrt().max(1e-6);
    let max_reach = 0.999 * (THIGH_LENGTH_M + CALF_LENGTH_M);
    let min_reach = 0.02 + (THIGH_LENGTH_M - CALF_LENGTH_M).abs();
    let scale = reach.clamp(min_reach, max_reach) / reach;
    let (xp, zp) = (x * scale, zp0 * scale);
    let l2 = xp * xp + zp * zp;
    let cos_knee = ((l2 - THIGH_LENGTH_M * THIGH_LENGTH_M - CALF_LENGTH_M * CALF_LENGTH_M)
        / (2.0 * THIGH_LENGTH_M * CALF_LENGTH_M))
        .clamp(-1.0, 1.0);
    let q2 = -cos_knee.acos();
    let q1 = (-xp).atan2(-zp)
        - (CALF_LENGTH_M * q2.sin()).atan2(THIGH_LENGTH_M + CALF_LENGTH_M * q2.cos());
    [q0, q1, q2]
}

/// Every foot's centre in the base frame, m, for the 12 joint angles (leg-major, FR FL RR RL).
pub fn feet_in_base(q: &[f32; 12]) -> [[f32; 3]; 4] {
    Leg::ALL.map(|leg| {
        let i = 3 * leg.index();
        foot_in_base(leg, [q[i], q[i + 1], q[i + 2]])
    })
}

/// The 12 joint angles that put each foot at `feet`, m (see [`joints_for_foot`]).
pub fn joints_for_feet(feet: &[[f32; 3]; 4]) -> [f32; 12] {
    let mut q = [0.0; 12];
    for leg in Leg::ALL {
        let j = joints_for_foot(leg, feet[leg.index()]);
        q[3 * leg.index()..3 * leg.index() + 3].copy_from_slice(&j);
    }
    q
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_default_stance_puts_the_feet_under_the_hips_at_standing_height() {
        let q = locotouch_env::default_joint_pos();
        let feet = feet_in_base(&q);
        for (leg, p) in Leg::ALL.iter().zip(feet) {
            let h = hip_in_base(*leg);
            assert!((p[0] - h[0]).abs() < 0.06, "{leg}: {p:?}");
            assert!(p[2] < -0.25 && p[2] > -0.35, "{leg}: {p:?}");
            // Outboard of the hip by about the thigh offset.
            assert!((p[1] - h[1]).abs() > 0.04, "{leg}: {p:?}");
        }
    }

    proptest! {
        #[test]
        fn inverse_kinematics_undoes_forward_kinematics(
            leg in 0usize..4,
            q0 in -0.6f32..0.6,
            q1 in -0.5f32..2.0,
            q2 in -2.7f32..-0.3,
        ) {
            let leg = Leg::ALL[leg];
            // The foot at least 5 cm below the hip in the thigh's plane (the branch the inverse
            // takes; closer, the hip angle is ill-conditioned).
            prop_assume!(THIGH_LENGTH_M * q1.cos() + CALF_LENGTH_M * (q1 + q2).cos() > 0.05);
            let p = foot_in_base(leg, [q0, q1, q2]);
            let q = joints_for_foot(leg, p);
            let back = foot_in_base(leg, q);
            for k in 0..3 {
                prop_assert!((back[k] - p[k]).abs() < 1e-4, "{leg}: {p:?} -> {q:?} -> {back:?}");
            }
            prop_assert!((q[0] - q0).abs() < 1e-3 && (q[1] - q1).abs() < 1e-3 && (q[2] - q2).abs() < 1e-3);
        }
    }

    #[test]
    fn a_point_out_of_reach_gives_the_stretched_leg_toward_it() {
        let q = joints_for_foot(Leg::FR, [0.1881, -0.127, -1.0]);
        assert!(q.iter().all(|v| v.is_finite()));
        let p = foot_in_base(Leg::FR, q);
        assert!(p[2] < -0.40, "{p:?}");
    }
}
