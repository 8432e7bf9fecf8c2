//! The supervisor's leg kinematics agree with the simulated Go1's model file.

use locotouch_env::world::{PhysicsConfig, World};
use locotouch_gait::Leg;
use locotouch_go1::kinematics::{CALF_LENGTH_M, THIGH_LENGTH_M, feet_in_base, joints_for_feet};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]
    #[test]
    fn forward_kinematics_match_the_model_files_feet(
        hips in prop::array::uniform4(-0.5f32..0.5),
        thighs in prop::array::uniform4(-0.3f32..1.8),
        calves in prop::array::uniform4(-2.6f32..-0.9),
    ) {
        let mut world = World::go1(PhysicsConfig::default()).expect("the model loads");
        let mut q = [0.0f32; 12];
        for leg in 0..4 {
            q[3 * leg] = hips[leg];
            q[3 * leg + 1] = thighs[leg];
            q[3 * leg + 2] = calves[leg];
        }
        world.place_robot([0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0], &q, [0.0; 3]).expect("placed");
        let ours = feet_in_base(&q);
        for leg in Leg::ALL {
            let (p_w, _) = world.feet()[leg.index()];
            let p_b = [p_w[0], p_w[1], p_w[2] - 1.0];
            for k in 0..3 {
                prop_assert!((ours[leg.index()][k] - p_b[k]).abs() < 1e-4,
                    "{leg}: ours {:?}, the world's {p_b:?}", ours[leg.index()]);
            }
        }
        // The inverse is defined for a foot below the hip (`joints_for_foot`); within 5 cm of
        // the hip's level in the thigh's plane the hip angle is ill-conditioned (as in the
        // inverse's own test), so the round trip is checked on the legs below that.
        let back = joints_for_feet(&ours);
        for leg in 0..4 {
            let below_hip_m = THIGH_LENGTH_M * thighs[leg].cos()
                + CALF_LENGTH_M * (thighs[leg] + calves[leg]).cos();
            if below_hip_m <= 0.05 {
                continue;
            }
            for k in 3 * leg..3 * leg + 3 {
                prop_assert!((back[k] - q[k]).abs() < 1e-3, "joint {k}: {} -> {}", q[k], back[k]);
            }
        }
    }
}

#[test]
fn the_inverse_gives_the_hip_angle_in_its_range_not_a_turn_away() {
    // Found by the property above: the hip came back as 5.830 (-0.4527 + 2 pi).
    let q = [
        -0.452_698_47,
        -0.284_302_95,
        -2.315_077_5,
        0.0,
        0.0,
        -0.9,
        0.0,
        0.0,
        -0.9,
        0.0,
        0.0,
        -0.9,
    ];
    let back = joints_for_feet(&feet_in_base(&q));
    for k in 0..12 {
        assert!(
            (back[k] - q[k]).abs() < 1e-3,
            "joint {k}: {} -> {}",
            q[k],
            back[k]
        );
    }
}
