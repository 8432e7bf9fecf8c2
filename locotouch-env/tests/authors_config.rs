//! The training environment as the authors' code trains it (LocoTouch, IsaacLab configs).

#![allow(clippy::unwrap_used)]

use locotouch_env::commands::CurriculumGate;
use locotouch_env::world::{MotorModel, PhysicsConfig};
use locotouch_env::{EnvConfig, Task, TransportEnv};
use locotouch_gait::RewardForm;

#[test]
fn the_actuators_are_the_authors_dc_motors_with_self_collisions() {
    let p = PhysicsConfig::default();
    assert_eq!(p.motor, MotorModel::DcMotor);
    assert_eq!(p.velocity_limit_rad_s, [30.0; 3]);
    assert!(p.self_collisions);
    let env = TransportEnv::new(EnvConfig::teacher(), 0).unwrap();
    assert!(env.world().torque_limits().iter().all(|t| *t == 23.5));
    // The model file's limits on request (the Go1's calf: 35.55 N m).
    let cfg = EnvConfig {
        physics: PhysicsConfig {
            torque_limit_nm: None,
            ..PhysicsConfig::default()
        },
        ..EnvConfig::teacher()
    };
    let env = TransportEnv::new(cfg, 0).unwrap();
    assert!((env.world().torque_limits()[2] - 35.55).abs() < 1e-3);
}

#[test]
fn the_training_defaults_are_the_codes_gait_form_and_curriculum_gate() {
    let c = EnvConfig::teacher();
    assert_eq!(c.gait.form, RewardForm::Code);
    assert_eq!(c.commands.gate, CurriculumGate::LatestEpisode);
    assert!(c.observations.object_state && !c.observations.tactile);
    assert!(
        !EnvConfig::teacher_without_object_state()
            .observations
            .object_state
    );
}

#[test]
fn foot_timers_run_at_the_physics_rate() {
    let mut env = TransportEnv::new(EnvConfig::teacher(), 5).unwrap();
    let mut off_grid = false;
    for _ in 0..60 {
        env.step(&[0.0; 12]).unwrap();
        let t = env.gait_state().timers();
        for f in 0..4 {
            for v in [t.contact_s()[f], t.air_s()[f], t.last_air_s()[f]] {
                let k = v / 0.005;
                assert!(
                    (k - k.round()).abs() < 1e-4,
                    "{v} s is not a whole 5 ms step"
                );
                let policy_steps = v / 0.02;
                off_grid |= (policy_steps - policy_steps.round()).abs() > 1e-3;
            }
        }
    }
    assert!(off_grid, "every timer on the 20 ms policy grid");
}

#[test]
fn the_locomotion_task_is_the_authors_locomotion_configuration() {
    let c = EnvConfig::locomotion_only();
    assert_eq!(c.task, Task::LocomotionOnly);
    assert_eq!(
        c.commands.max_range,
        [1.0, 0.6, std::f32::consts::FRAC_PI_2]
    );
    assert_eq!(c.commands.error_threshold, [0.056, 0.089]);
    assert_eq!(c.commands.zero_command_steps, [0, 0]);
    assert_eq!(c.randomization.foot_friction, [0.4, 2.0]);
    assert_eq!(c.randomization.foot_restitution, [0.0, 0.5]);
    assert_eq!(c.pushes.robot_interval_s, [4.0, 8.0]);
    assert_eq!(c.pushes.robot_m_s, [1.0, 0.6, 0.2]);
    // The authors' degenerate reset ranges: every spawn rolled and pitched by -30 degrees.
    let env = TransportEnv::new(c, 2).unwrap();
    let q = env.world().robot_state().base_quat_wxyz;
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    let up_z = 1.0 - 2.0 * (x * x + y * y);
    let tilt = up_z.clamp(-1.0, 1.0).acos();
    let expected = ((std::f32::consts::PI / 6.0).cos().powi(2)).acos();
    assert!(
        (tilt - expected).abs() < 1e-3,
        "tilt {tilt}, expected {expected}"
    );
    assert!(w.is_finite() && z.is_finite());
    assert!(!env.world().has_object());
}
