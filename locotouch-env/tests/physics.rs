//! Physics checks of the Go1 world (issue 4): standing, weight, resting objects, limits,
//! robustness, snapshots, determinism.
#![allow(clippy::unwrap_used, clippy::needless_range_loop)]

use locotouch_env::world::{
    JointRowUpdate, ObjectShape, ObjectSpec, PhysicsConfig, RelaxPass, World,
};
use locotouch_env::{BatchEnv, EnvConfig, TransportEnv, default_joint_pos};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn tilt_rad(q: [f32; 4]) -> f32 {
    // Angle between the base z axis and world z: cos = 1 - 2 (x^2 + y^2).
    (1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]))
        .clamp(-1.0, 1.0)
        .acos()
}

#[test]
fn robot_holds_its_default_pose_for_10_s_without_falling_or_drifting() {
    let mut w = World::go1(PhysicsConfig::default()).unwrap();
    let t = default_joint_pos();
    let mut at_2s = [0.0f32; 3];
    for i in 0..2000 {
        w.step(&t).unwrap();
        if i == 399 {
            at_2s = w.robot_state().base_pos_w;
        }
    }
    let s = w.robot_state();
    assert!(w.is_finite());
    assert!(s.base_pos_w[2] > 0.18, "base sank to {}", s.base_pos_w[2]);
    assert!(
        tilt_rad(s.base_quat_wxyz) < 0.3,
        "tilted {}",
        tilt_rad(s.base_quat_wxyz)
    );
    let drift =
        ((s.base_pos_w[0] - at_2s[0]).powi(2) + (s.base_pos_w[1] - at_2s[1]).powi(2)).sqrt();
    assert!(drift < 0.005, "drifted {drift} m between 2 s and 10 s");
    for k in 0..12 {
        assert!(
            (s.q[k] - t[k]).abs() < 0.45,
            "joint {k} at {} for target {}",
            s.q[k],
            t[k]
        );
        assert!(
            s.dq[k].abs() < 0.05,
            "joint {k} still moving at {}",
            s.dq[k]
        );
    }
    assert!(
        w.max_joint_gap_m() < 0.002,
        "joint gap {} m",
        w.max_joint_gap_m()
    );
}

/// 2 s of the Go1 swinging every joint by 0.1 rad about its default angle at 1.5 Hz: the
/// worst joint gap over the run (m), the final joint angles and the final base position.
fn swing_for_2_s(physics: PhysicsConfig) -> (f32, [f32; 12], [f32; 3]) {
    let mut w = World::go1(physics).unwrap();
    let d = default_joint_pos();
    let mut worst_gap = 0.0f32;
    for i in 0..400 {
        let phase = std::f32::consts::TAU * 1.5 * i as f32 * 0.005;
        let targets: [f32; 12] = std::array::from_fn(|k| d[k] + 0.1 * (phase + k as f32).sin());
        w.step(&targets).unwrap();
        worst_gap = worst_gap.max(w.max_joint_gap_m());
    }
    let s = w.robot_state();
    (worst_gap, s.q, s.base_pos_w)
}

/// Swings the Go1 under `scheme` and under `reference` (`swing_for_2_s`) and asserts that
/// `scheme` holds the joints as tightly (worst gap within 1.2x + 0.2 mm of the reference's)
/// and ends where the reference does: every joint within `joint_tol_rad`, the base within 5 mm.
/// The names describe the two in the messages.
fn assert_swings_as(
    (scheme, scheme_name): (PhysicsConfig, &str),
    (reference, reference_name): (PhysicsConfig, &str),
    joint_tol_rad: f32,
) {
    let (gap, q, base) = swing_for_2_s(scheme);
    let (gap_ref, q_ref, base_ref) = swing_for_2_s(reference);
    assert!(
        gap < 1.2 * gap_ref + 2e-4,
        "worst joint gap {gap} m {scheme_name}, {gap_ref} m {reference_name}"
    );
    for k in 0..12 {
        assert!(
            (q[k] - q_ref[k]).abs() < joint_tol_rad,
            "joint {k}: {} rad {scheme_name}, {} rad {reference_name}",
            q[k],
            q_ref[k]
        );
    }
    for k in 0..3 {
        assert!(
            (base[k] - base_ref[k]).abs() < 0.005,
            "base {base:?} {scheme_name}, {base_ref:?} {reference_name}"
        );
    }
}

#[test]
fn joint_rows_built_once_per_step_hold_the_joints_as_rows_rebuilt_every_substep_do() {
    // Measured (relaxing at the last substep, the default): worst gaps 2.98 mm (once per step)
    // and 2.86 mm (every substep); with a relax pass at every substep 3.43 and 3.03 mm. A bias
    // measured from the wrong poses or orthogonalized wrongly lets the joints drift apart step
    // after step.
    let with = |joint_rows| PhysicsConfig {
        joint_rows,
        ..PhysicsConfig::default()
    };
    assert_swings_as(
        (with(JointRowUpdate::OncePerStep), "once per step"),
        (with(JointRowUpdate::EverySubstep), "every substep"),
        0.02,
    );
}

#[test]
fn relaxing_at_the_last_substep_only_holds_the_joints_as_relaxing_after_every_substep_does() {
    // Measured: worst gaps 2.98 mm (the last substep) and 3.43 mm (every substep); after 2 s
    // the joints differ by at most 0.0155 rad and the base by 1.1 mm. Position corrections left
    // in the momentum would show here as a larger gap or a joint swinging off.
    let with = |relax_pass| PhysicsConfig {
        relax_pass,
        ..PhysicsConfig::default()
    };
    assert_swings_as(
        (with(RelaxPass::LastSubstep), "relaxing at the last substep"),
        (with(RelaxPass::EverySubstep), "every substep"),
        0.03,
    );
}

#[test]
fn contact_forces_at_rest_sum_to_the_weight_within_2_percent() {
    let mut w = World::go1(PhysicsConfig::default()).unwrap();
    let t = default_joint_pos();
    for _ in 0..600 {
        w.step(&t).unwrap();
    }
    let weight = w.robot_mass_kg() * 9.81;
    let ground = w.ground_force_z_n();
    assert!(
        (ground - weight).abs() < 0.02 * weight,
        "ground {ground} N vs weight {weight} N"
    );
    // The explicit PD law is exactly the one asked for (before saturation).
    let s = w.robot_state();
    w.step(&t).unwrap();
    let tau = w.robot_state().tau;
    for k in 0..12 {
        let want = 25.0 * (t[k] - s.q[k]) - 0.5 * s.dq[k];
        assert!(
            (tau[k] - want).abs() < 1e-3,
            "joint {k}: {} vs {want}",
            tau[k]
        );
    }
}

#[test]
fn a_box_resting_on_the_back_stays_put() {
    let mut w = World::go1(PhysicsConfig::default()).unwrap();
    let t = default_joint_pos();
    for _ in 0..400 {
        w.step(&t).unwrap();
    }
    // Level the robot's back by placing the box in the base frame on the skin.
    let s = w.robot_state();
    let spec = ObjectSpec {
        shape: ObjectShape::Box {
            size_m: [0.1, 0.1, 0.04],
        },
        mass_kg: 0.5,
        friction: 0.8,
        restitution: 0.0,
    };
    let p = s.base_pos_w;
    // Box centre 0.093 + 0.02 above the base origin along the base z axis.
    let q = s.base_quat_wxyz;
    let (x, y, z, wq) = (q[1], q[2], q[3], q[0]);
    let up = [
        2.0 * (x * z + wq * y),
        2.0 * (y * z - wq * x),
        1.0 - 2.0 * (x * x + y * y),
    ];
    let h = 0.093 + 0.0201;
    w.set_object(
        &spec,
        [p[0] + h * up[0], p[1] + h * up[1], p[2] + h * up[2]],
        q,
        [0.0; 3],
    )
    .unwrap();
    for _ in 0..100 {
        w.step(&t).unwrap();
    }
    let rel = |w: &World| {
        let o = w.object_state().unwrap().pos_w;
        let b = w.robot_state().base_pos_w;
        [o[0] - b[0], o[1] - b[1], o[2] - b[2]]
    };
    let before = rel(&w);
    for _ in 0..600 {
        w.step(&t).unwrap();
    }
    let after = rel(&w);
    let moved = ((after[0] - before[0]).powi(2)
        + (after[1] - before[1]).powi(2)
        + (after[2] - before[2]).powi(2))
    .sqrt();
    assert!(moved < 0.003, "the box moved {moved} m on the back in 3 s");
}

/// The worst joint-range overshoot (rad) of 100,000 physics steps of uniformly random actions in
/// [-4, 4] (targets up to 1 rad past the range; falls, impacts and resets), checking the torque
/// limits and finiteness at every control step.
fn worst_overshoot_under_random_actions(action_seed: u64) -> f32 {
    let mut env = TransportEnv::new(EnvConfig::default(), 3).unwrap();
    let limits = env.world().torque_limits();
    let ranges = env.world().joint_ranges();
    let mut rng = ChaCha8Rng::seed_from_u64(action_seed);
    let mut worst_range = 0.0f32;
    let policy_steps = 100_000 / 4;
    for _ in 0..policy_steps {
        let a: Vec<f32> = (0..12).map(|_| rng.random_range(-4.0..4.0)).collect();
        let info = env.step(&a).unwrap();
        assert!(info.reward.is_finite());
        let s = env.world().robot_state();
        for k in 0..12 {
            assert!(
                s.tau[k].abs() <= limits[k] + 1e-4,
                "torque {} over {}",
                s.tau[k],
                limits[k]
            );
            let (lo, hi) = ranges[k];
            worst_range = worst_range.max(lo - s.q[k]).max(s.q[k] - hi);
        }
        if info.terminated || info.truncated {
            env.reset(None).unwrap();
        }
    }
    assert!(env.world().is_finite());
    worst_range
}

#[test]
fn joint_and_torque_limits_hold_and_no_nan_after_1e5_random_action_steps() {
    // Limits are constraints solved with the rest, so under these extreme actions a joint
    // overshoots its range at impacts, by an amount that depends on the order in which the
    // solver visits the joints and on the trajectory, which is chaotic: over action seeds 1-9
    // the worst overshoot measured 0.16-0.25 rad (median 0.18), with the joints solved in
    // rapier's first-fit color order. A solve order that let the hips overshoot by 0.32-0.50
    // (a recoloring tried for speed) fails both bounds on every seed.
    let mut worst: Vec<f32> = std::thread::scope(|scope| {
        let runs: Vec<_> = (1..=5u64)
            .map(|seed| scope.spawn(move || worst_overshoot_under_random_actions(seed)))
            .collect();
        runs.into_iter().map(|r| r.join().unwrap()).collect()
    });
    worst.sort_by(f32::total_cmp);
    assert!(
        worst[2] < 0.22,
        "median worst overshoot {} rad ({worst:?})",
        worst[2]
    );
    assert!(
        worst[4] < 0.3,
        "a joint left its range by {} rad ({worst:?})",
        worst[4]
    );
}

#[test]
fn snapshot_and_restore_replay_identically() {
    let mut w = World::go1(PhysicsConfig::default()).unwrap();
    let spec = ObjectSpec::default();
    w.set_object(
        &spec,
        [0.0, 0.0, 0.28 + 0.093 + 0.052],
        [1.0, 0.0, 0.0, 0.0],
        [0.0; 3],
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let targets: Vec<[f32; 12]> = (0..300)
        .map(|_| std::array::from_fn(|k| default_joint_pos()[k] + rng.random_range(-0.2..0.2)))
        .collect();
    for t in &targets[..100] {
        w.step(t).unwrap();
    }
    let snap = w.snapshot();
    let run = |w: &mut World| {
        let mut out = Vec::new();
        for t in &targets[100..] {
            w.step(t).unwrap();
            let s = w.robot_state();
            out.push((s.base_pos_w, s.q, w.object_state().unwrap().pos_w));
        }
        out
    };
    let first = run(&mut w);
    w.restore(&snap);
    let second = run(&mut w);
    assert_eq!(first, second);
}

#[test]
fn batched_steps_are_bit_identical_whatever_the_thread_count() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let cfg = EnvConfig {
                episode_length_s: 0.5,
                ..EnvConfig::default()
            };
            let mut b = BatchEnv::new(cfg, 4, 11).unwrap();
            let mut out = b.new_step();
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            let mut log = Vec::new();
            for _ in 0..40 {
                let a: Vec<f32> = (0..4 * 12).map(|_| rng.random_range(-1.0..1.0)).collect();
                b.step(&a, &mut out).unwrap();
                log.push((
                    out.reward.clone(),
                    out.actor.clone(),
                    out.tactile.clone(),
                    out.terminated.clone(),
                    out.truncated.clone(),
                ));
            }
            log
        })
    };
    let one = run(1);
    let two = run(2);
    assert!(
        one.iter().any(|s| s.4.iter().any(|t| *t)),
        "no episode reached its time limit"
    );
    assert_eq!(one, two);
}

#[test]
fn a_cylinder_on_the_back_presses_the_skin_with_its_weight() {
    let mut env = TransportEnv::new(EnvConfig::default(), 21).unwrap();
    // The object lands within 0.1 s; a passive robot loses it after about a second.
    for _ in 0..12 {
        let info = env.step(&[0.0; 12]).unwrap();
        assert!(!info.terminated);
    }
    let mass = env.world().object_mass_kg();
    let skin: f32 = env.contacts().skin_contacts.iter().map(|c| c.1).sum();
    assert!(
        skin > 0.5 * mass * 9.81 && skin < 1.5 * mass * 9.81,
        "skin carries {skin} N of {} N",
        mass * 9.81
    );
    assert!(
        env.tactile_map().count_active() > 0,
        "no taxel reads contact"
    );
}

/// A 0.05 m x 0.3 m cylinder spawned centred across the back, no yaw.
fn centred_cylinder() -> locotouch_env::ObjectDistribution {
    locotouch_env::ObjectDistribution {
        radius_m: [0.05, 0.05],
        length_m: [0.3, 0.3],
        x_m: [0.0, 0.0],
        y_m: [0.0, 0.0],
        yaw_rad: [0.0, 0.0],
        ..locotouch_env::ObjectDistribution::default()
    }
}

/// Taxels pressed above `threshold_n` per sensor row (noise-free forces).
fn pressed_per_row(env: &TransportEnv, threshold_n: f64) -> Vec<usize> {
    let f = env.taxel_forces().force_n();
    f.chunks(13)
        .map(|row| row.iter().filter(|x| **x > threshold_n).count())
        .collect()
}

#[test]
fn a_cylinder_across_the_back_presses_a_row_of_taxels_along_its_length() {
    use locotouch_env::SkinContact;
    let objects = centred_cylinder();
    let run = |skin_contact| {
        let config = EnvConfig {
            objects: objects.clone(),
            skin_contact,
            ..EnvConfig::default()
        };
        let mut env = TransportEnv::new(config, 21).unwrap();
        for _ in 0..8 {
            env.step(&[0.0; 12]).unwrap();
        }
        pressed_per_row(&env, 0.05)
    };
    // A 0.3 m cylinder lying across the 0.174 m wide skin touches it along the whole width:
    // all 13 columns of one or two rows.
    let patch = run(SkinContact::Patch);
    let widest = patch.iter().copied().max().unwrap_or(0);
    assert!(widest >= 12, "pressed taxels per row: {patch:?}");
    assert!(
        patch.iter().filter(|n| **n > 0).count() <= 3,
        "a line contact spread over too many rows: {patch:?}"
    );
    // The engine's manifold alone holds the ends of that line.
    let points = run(SkinContact::ManifoldPoints);
    let widest_points = points.iter().copied().max().unwrap_or(0);
    assert!(
        widest_points < widest,
        "manifold points {points:?} vs patch {patch:?}"
    );
}

#[test]
fn commands_resampled_mid_episode_come_from_the_curriculum_in_force() {
    use locotouch_env::commands::{CommandConfig, Curriculum};
    let commands = CommandConfig {
        resample_s: 0.02, // a new command every policy step
        standing_share: [0.0, 0.0],
        ..CommandConfig::default()
    };
    let cfg = EnvConfig {
        commands: commands.clone(),
        episode_length_s: 100.0,
        ..EnvConfig::default()
    };
    let start = commands.start_range[0];
    let mut done = Curriculum::new(commands);
    done.lin_bins = done.config.bins;
    done.ang_bins = done.config.bins;
    let mut env = TransportEnv::new(cfg, 4).unwrap();
    env.reset(Some(&done)).unwrap();
    let mut widest = 0.0f32;
    for _ in 0..100 {
        env.step(&[0.0; 12]).unwrap();
        widest = widest.max(env.command()[0].abs());
        assert!(env.command()[0].abs() <= done.ranges()[0] + 1e-6);
    }
    assert!(
        widest > start,
        "vx stayed within the start range ({widest} <= {start})"
    );
}

#[test]
fn a_simulated_episode_records_in_the_recording_format_and_reads_back() {
    use locotouch_env::recording::{RecordingReader, RecordingWriter};
    let mut env = TransportEnv::new(EnvConfig::default(), 21).unwrap();
    let header = env.recording_header().unwrap();
    assert_eq!(header.rate_hz, 50.0);
    let mut w = RecordingWriter::new(Vec::new(), &header).unwrap();
    let mut frames = Vec::new();
    for _ in 0..10 {
        env.step(&[0.0; 12]).unwrap();
        let f = env.recorded_frame();
        w.write(&f).unwrap();
        frames.push(f);
    }
    let bytes = w.finish().unwrap();
    let reader = RecordingReader::new(std::io::Cursor::new(bytes)).unwrap();
    assert_eq!(reader.header(), &header);
    let back: Vec<_> = reader.map(|f| f.unwrap()).collect();
    assert_eq!(back.len(), frames.len());
    let last = &back[back.len() - 1];
    // Standing: gravity points down in the base frame, all four feet on the ground, and the
    // cylinder lies on the skin (its centre one radius above the plate's top, 0.093 m).
    let g = last.gravity.unwrap();
    assert!(g[2] < -0.95, "gravity in base {g:?}");
    assert_eq!(last.foot_contact, Some([true; 4]));
    let radius = match header.object {
        locotouch_tactile::ObjectShape::Cylinder { radius_m, .. } => radius_m,
        _ => unreachable!("the default object is a cylinder"),
    };
    let z = last.object_in_base[2];
    assert!(
        (z - 0.093 - radius).abs() < 0.01,
        "object z {z}, radius {radius}"
    );
    for (a, b) in frames.iter().zip(&back) {
        assert_eq!(a.taxels, b.taxels);
        assert_eq!(
            a.q_target.map(|q| q.map(|x| x as f32)),
            b.q_target.map(|q| q.map(|x| x as f32))
        );
    }
}

#[test]
fn motor_commands_with_the_configured_gains_step_exactly_like_position_targets() {
    use locotouch_env::world::MotorCommand;
    let cfg = PhysicsConfig::default();
    let (mut a, mut b) = (
        World::go1(cfg.clone()).unwrap(),
        World::go1(cfg.clone()).unwrap(),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..200 {
        let t: [f32; 12] =
            std::array::from_fn(|k| default_joint_pos()[k] + rng.random_range(-0.3..0.3));
        a.step(&t).unwrap();
        b.step_motors(&t.map(|q_rad| MotorCommand {
            q_rad,
            kp: cfg.kp,
            kd: cfg.kd,
            ..MotorCommand::default()
        }))
        .unwrap();
    }
    assert_eq!(a.robot_state(), b.robot_state());
    // A feed-forward torque alone turns the joint its way; gains come from the command.
    // (Against the same limp robot without it: the collapsing legs touch each other.)
    let (mut c, mut limp) = (
        World::go1(cfg.clone()).unwrap(),
        World::go1(cfg.clone()).unwrap(),
    );
    let mut cmds = [MotorCommand::default(); 12];
    cmds[0].tau_ff_nm = 2.0; // FR hip
    for _ in 0..20 {
        c.step_motors(&cmds).unwrap();
        limp.step_motors(&[MotorCommand::default(); 12]).unwrap();
    }
    let s = c.robot_state();
    let r = limp.robot_state();
    assert!(
        s.dq[0] > r.dq[0] + 0.02 && (s.tau[0] - 2.0).abs() < 1e-6,
        "{:?} against {:?}",
        s.dq,
        r.dq
    );
    cmds[3].kd = f32::NAN;
    assert!(c.step_motors(&cmds).is_err(), "a NaN gain is refused");
}

#[test]
fn a_hardware_in_the_loop_step_runs_the_skin() {
    use locotouch_env::world::MotorCommand;
    let mut env = TransportEnv::new(
        EnvConfig {
            objects: centred_cylinder(),
            ..EnvConfig::default()
        },
        0,
    )
    .unwrap();
    env.reset(None).unwrap();
    let hold = default_joint_pos().map(|q_rad| MotorCommand {
        q_rad,
        kp: 40.0,
        kd: 1.0,
        ..MotorCommand::default()
    });
    for _ in 0..200 {
        env.step_motors(&hold).unwrap();
    }
    assert!(env.contacts().object_on_robot);
    assert!(
        env.tactile_map().count_active() > 0,
        "the skin reads the cylinder"
    );
}

/// Time of the first peak of joint `joint` released from home towards home + 0.1 rad under kp
/// 25, kd 0, every other joint held by kp 300, kd 3, no gravity, the trunk free at 1 m.
fn first_peak_s(armature_kg_m2: f32, joint: usize) -> f32 {
    use locotouch_env::world::MotorCommand;
    let dt = 0.0005;
    let mut w = World::go1(PhysicsConfig {
        dt_s: dt,
        gravity_m_s2: 0.0,
        torque_limit_nm: None,
        armature_kg_m2: [armature_kg_m2; 3],
        ..PhysicsConfig::default()
    })
    .unwrap();
    let home = default_joint_pos();
    w.place_robot([0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0], &home, [0.0; 3])
        .unwrap();
    let commands: [MotorCommand; 12] = std::array::from_fn(|k| MotorCommand {
        q_rad: home[k] + if k == joint { 0.1 } else { 0.0 },
        kp: if k == joint { 25.0 } else { 300.0 },
        kd: if k == joint { 0.0 } else { 3.0 },
        ..MotorCommand::default()
    });
    let mut last = 0.0;
    for i in 0..4000 {
        w.step_motors(&commands).unwrap();
        let x = w.robot_state().q[joint] - home[joint];
        if x < last && i > 10 {
            return i as f32 * dt;
        }
        last = x;
    }
    f32::NAN
}

#[test]
fn rotor_inertia_slows_a_released_leg_as_mujocos_armature_does() {
    // Golden values: `locotouch-env/scripts/armature_golden.py` (MuJoCo 4.0.1, the same model
    // file and experiment; MuJoCo's armature is exact in its generalised mass matrix).
    for (joint, name, golden_0, golden_1) in [
        (2, "calf", 0.0455, 0.0775),
        (1, "thigh", 0.0800, 0.1015),
        (0, "hip", 0.0730, 0.0965),
    ] {
        let (t0, t1) = (first_peak_s(0.0, joint), first_peak_s(0.01, joint));
        eprintln!(
            "{name}: no armature {t0:.4} s (MuJoCo {golden_0}), 0.01: {t1:.4} s (MuJoCo {golden_1})"
        );
        assert!(
            (t0 / golden_0 - 1.0).abs() < 0.03,
            "{name} without rotor: {t0}"
        );
        assert!(
            (t1 / golden_1 - 1.0).abs() < 0.03,
            "{name} with rotor: {t1}"
        );
    }
}

#[test]
fn with_rotor_inertia_the_robot_stands_and_survives_random_actions() {
    let config = PhysicsConfig {
        armature_kg_m2: [0.01; 3],
        ..PhysicsConfig::default()
    };
    let mut w = World::go1(config.clone()).unwrap();
    let t = default_joint_pos();
    for _ in 0..1000 {
        w.step(&t).unwrap();
    }
    let s = w.robot_state();
    assert!(s.base_pos_w[2] > 0.18, "base sank to {}", s.base_pos_w[2]);
    assert!(tilt_rad(s.base_quat_wxyz) < 0.3);
    assert!(
        s.dq.iter().all(|v| v.abs() < 0.05),
        "still moving: {:?}",
        s.dq
    );
    // Without rotors it settles to a stance of nearly the same height (the rotors change the
    // motion, not the statics; the feet's final places depend on how it settled).
    let mut w0 = World::go1(PhysicsConfig::default()).unwrap();
    for _ in 0..1000 {
        w0.step(&t).unwrap();
    }
    let s0 = w0.robot_state();
    assert!(
        (s.base_pos_w[2] - s0.base_pos_w[2]).abs() < 0.02,
        "height {} against {}",
        s.base_pos_w[2],
        s0.base_pos_w[2]
    );
    // Random targets every 20 ms for 20 s: finite, within the limits.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let ranges = w.joint_ranges();
    let mut targets = t;
    for i in 0..4000 {
        if i % 4 == 0 {
            targets = std::array::from_fn(|k| t[k] + rng.random_range(-1.0..1.0));
        }
        w.step(&targets).unwrap();
        assert!(w.is_finite(), "step {i}");
        let s = w.robot_state();
        for k in 0..12 {
            assert!(s.q[k] > ranges[k].0 - 0.3 && s.q[k] < ranges[k].1 + 0.3);
        }
    }
}

#[test]
fn an_ended_episodes_last_observation_is_kept_before_its_reset() {
    // Two batches of the same seed and actions: one whose 0.1 s episodes end at step 5, one
    // whose episodes run on. The first's final observation at step 5 is the second's
    // observation at step 5; its returned observation is a new episode's.
    let short = EnvConfig {
        episode_length_s: 0.1,
        ..EnvConfig::teacher()
    };
    let long = EnvConfig {
        episode_length_s: 1.0,
        ..EnvConfig::teacher()
    };
    let mut a = BatchEnv::new(short, 2, 17).unwrap();
    let mut b = BatchEnv::new(long, 2, 17).unwrap();
    assert!(a.final_observations().is_none(), "off by default");
    a.set_keep_final_observations(true);
    let (mut oa, mut ob) = (a.new_step(), b.new_step());
    let actions: Vec<f32> = (0..24).map(|k| 0.05 * (k % 5) as f32).collect();
    for step in 1..=5 {
        a.step(&actions, &mut oa).unwrap();
        b.step(&actions, &mut ob).unwrap();
        let ended = a.step_ends().iter().filter(|e| e.is_some()).count();
        if step < 5 {
            assert_eq!(ended, 0, "step {step}");
            assert_eq!(oa.actor, ob.actor, "step {step}: the same worlds so far");
        }
    }
    assert!(oa.truncated.iter().all(|&t| t) && !oa.terminated.iter().any(|&t| t));
    for end in a.step_ends() {
        let end = end.expect("both episodes ended");
        assert_eq!((end.steps, end.termination), (5, None));
    }
    let fin = a.final_observations().unwrap();
    assert_eq!(fin.actor, &ob.actor[..]);
    assert_eq!(fin.critic, &ob.critic[..]);
    assert_ne!(
        oa.actor, ob.actor,
        "the returned rows are the new episodes'"
    );
    assert!(b.step_ends().iter().all(Option::is_none));
    a.set_keep_final_observations(false);
    assert!(a.final_observations().is_none());
}
