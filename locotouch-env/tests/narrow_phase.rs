//! The narrow phase of the patched rapier (third_party/PATCHES.md, change 9): a pair of convex
//! shapes that its last update left without contact points is skipped while a cached axis
//! separates the shapes by more than the prediction distance. Checked against parry's own
//! distance query: skipping must never cost a contact.
#![allow(clippy::unwrap_used)]

use rapier3d::parry::query;
use rapier3d::prelude::*;

const PREDICTION_M: f32 = 0.01;

/// The shapes of the Go1's links and of the objects it carries.
fn shapes() -> Vec<(&'static str, SharedShape)> {
    vec![
        ("capsule", SharedShape::capsule_z(0.1, 0.02)),
        ("cuboid", SharedShape::cuboid(0.12, 0.05, 0.01)),
        ("cylinder", SharedShape::cylinder(0.03, 0.04)),
        ("ball", SharedShape::ball(0.02)),
    ]
}

/// Steps a dynamic `moving` shape (no gravity) past a fixed `still` one, tumbling, and returns
/// per step the distance parry measures between them before the step and the contact points
/// the narrow phase held for those poses.
fn sweep(still: &SharedShape, moving: &SharedShape, offset_m: f32) -> Vec<(f32, usize)> {
    let mut bodies = RigidBodySet::new();
    let mut colliders = ColliderSet::new();
    let fixed = bodies.insert(RigidBodyBuilder::fixed());
    let c1 = colliders.insert_with_parent(
        ColliderBuilder::new(still.clone()).density(1.0),
        fixed,
        &mut bodies,
    );
    let body = bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(Vector::new(-0.4, offset_m, 0.02))
            .linvel(Vector::new(0.5, 0.0, 0.0))
            .angvel(Vector::new(2.0, 3.0, 1.0))
            .gravity_scale(0.0),
    );
    let c2 = colliders.insert_with_parent(
        ColliderBuilder::new(moving.clone()).density(1.0),
        body,
        &mut bodies,
    );
    let params = IntegrationParameters {
        dt: 0.005,
        normalized_prediction_distance: PREDICTION_M,
        length_unit: 1.0,
        contact_recycling: false,
        ..IntegrationParameters::default()
    };
    let mut pipeline = PhysicsPipeline::new();
    let mut islands = IslandManager::new();
    let mut broad_phase = DefaultBroadPhase::default();
    let mut narrow_phase = NarrowPhase::new();
    let mut impulse_joints = ImpulseJointSet::new();
    let mut multibody_joints = MultibodyJointSet::new();
    let mut soft_bodies = SoftBodySet::new();
    let mut ccd = CCDSolver::new();
    let mut out = Vec::new();
    for _ in 0..320 {
        let distance = query::distance(
            colliders[c1].position(),
            colliders[c1].shape(),
            colliders[c2].position(),
            colliders[c2].shape(),
        )
        .unwrap()
        .distance;
        pipeline.step(
            Vector::ZERO,
            &params,
            &mut islands,
            &mut broad_phase,
            &mut narrow_phase,
            &mut bodies,
            &mut colliders,
            &mut impulse_joints,
            &mut multibody_joints,
            &mut soft_bodies,
            &mut ccd,
            &(),
            &(),
        );
        let points = narrow_phase.contact_pair(c1, c2).map_or(0usize, |p| {
            p.manifolds().iter().map(|m| m.points.len()).sum()
        });
        out.push((distance, points));
    }
    out
}

#[test]
fn separated_pairs_skipped_by_the_narrow_phase_still_find_every_contact_in_reach() {
    let mut near_steps = 0;
    let mut far_steps = 0;
    for (name1, s1) in shapes() {
        for (name2, s2) in shapes() {
            for offset_m in [0.0, 0.03, 0.06] {
                for (step, (distance, points)) in sweep(&s1, &s2, offset_m).into_iter().enumerate()
                {
                    // Within the prediction distance (less a rounding margin) the pair must
                    // hold points; far beyond it, none.
                    if distance < PREDICTION_M - 1e-4 {
                        near_steps += 1;
                        assert!(
                            points > 0,
                            "{name1} / {name2} (offset {offset_m} m), step {step}: \
                             {distance} m apart and no contact point"
                        );
                    } else if distance > 2.0 * PREDICTION_M {
                        far_steps += 1;
                        assert_eq!(points, 0, "{name1} / {name2}, step {step}: {distance} m");
                    }
                }
            }
        }
    }
    // The sweeps pass through both regimes, many times.
    assert!(
        near_steps > 200 && far_steps > 2000,
        "{near_steps} near, {far_steps} far"
    );
}

#[test]
fn a_cylinders_broad_phase_box_is_parrys_support_map_box_to_rounding() {
    // The patched rapier bounds a cylinder in closed form (`shape_aabb`) instead of parry's six
    // support queries: the same box, whatever the pose.
    let shape = SharedShape::cylinder(0.11, 0.035);
    for i in 0..200u32 {
        let t = i as f32 * 0.37;
        let collider = ColliderBuilder::new(shape.clone())
            .position(Pose::from_parts(
                Vector::new(0.3 * t.sin(), -0.2 + 0.01 * t, 0.1 * t.cos()),
                Rotation::from_scaled_axis(Vector::new(
                    1.3 * (0.7 * t).sin(),
                    2.1 * (0.3 * t).cos(),
                    0.9 * (1.1 * t).sin(),
                )),
            ))
            .build();
        let ours = collider.compute_aabb();
        let parry = collider.shape().compute_aabb(collider.position());
        let err = (ours.mins - parry.mins)
            .abs()
            .max((ours.maxs - parry.maxs).abs())
            .max_element();
        assert!(err < 1e-6, "pose {i}: {ours:?} against {parry:?}");
    }
}
