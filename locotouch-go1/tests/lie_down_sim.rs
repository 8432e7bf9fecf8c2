//! The supervisor's lie-down on the simulated Go1 (simulated time, no threads): a cylinder on
//! the back of a robot that stops on a diagonal pair (the trot's other pair lifted for 0.2 s
//! under the policy gains) stays on through the level, balancing lie-down and is brought back to
//! the centre; the authors' joint interpolation rolls it off.

use locotouch_env::world::{MotorCommand, PhysicsConfig};
use locotouch_env::{EnvConfig, NUM_JOINTS, TransportEnv};
use locotouch_go1::{
    Button, LieDown, MODE_SERVO, Mode, SafetyConfig, Supervisor, TickInput, from_wire_order,
    rotate_into_body,
};

/// What happened to the object.
struct Outcome {
    on_back: bool,
    /// Largest |x| of the object on the back over the last 2 s (lying), m.
    settled_offset_m: f64,
}

fn run(lie_down: LieDown, seed: u64) -> Outcome {
    let mut config = EnvConfig {
        physics: PhysicsConfig {
            torque_limit_nm: None,
            velocity_limit_rad_s: [30.1, 30.1, 20.06],
            dt_s: 0.001,
            ..PhysicsConfig::default()
        },
        ..EnvConfig::default()
    };
    config.observations.tactile = true;
    let mut env = TransportEnv::new(config, seed).expect("the scene builds");
    env.reset(None).expect("reset");
    let mut sup = Supervisor::new(SafetyConfig {
        lie_down,
        ..SafetyConfig::default()
    });
    // The trot's other diagonal (FL, RR) lifted: knees bent by 0.3 rad under the policy gains.
    let mut lift = [0.0f32; NUM_JOINTS];
    for leg in [1, 2] {
        lift[3 * leg + 1] = 0.15 / 0.25;
        lift[3 * leg + 2] = -0.3 / 0.25;
    }
    let mut settled_offset_m = 0.0f64;
    let mut last_map_s = f64::NEG_INFINITY;
    let (dt, end_s) = (0.002, 9.0);
    for k in 0..(end_s / dt) as usize {
        let t = k as f64 * dt;
        let s = env.world().robot_state();
        let mut input = TickInput {
            now_s: t,
            q: s.q,
            dq: s.dq,
            tau_est: s.tau,
            tactile_age_s: Some(0.01),
            projected_gravity_in_base: Some(rotate_into_body(s.base_quat_wxyz, [0.0, 0.0, -1.0])),
            ..TickInput::default()
        };
        // Stand up, load the cylinder, stand on one diagonal, lie down.
        input.button = match k {
            0 => Some(Button::Up),
            1250 => Some(Button::Left),
            1350 => Some(Button::Down),
            _ => None,
        };
        if k == 1000 {
            env.place_object_on_back().expect("placed");
        }
        if (1250..1350).contains(&k) {
            input.action = Some(lift);
        }
        if sup.mode() == Mode::LieDown && t - last_map_s >= 0.025 {
            last_map_s = t;
            input.contact_centroid_in_base = sup.contact_centroid(env.tactile_map());
        }
        let out = sup.tick(&input);
        let field = |f: fn(&locotouch_go1::MotorCmd) -> f32| {
            from_wire_order(&out.cmd.motors.map(|m| f(&m)))
        };
        let (q, kp, kd) = (field(|m| m.q), field(|m| m.kp), field(|m| m.kd));
        assert!(out.cmd.motors.iter().all(|m| m.mode == MODE_SERVO) || k == 0);
        let motors: [MotorCommand; NUM_JOINTS] = std::array::from_fn(|j| MotorCommand {
            q_rad: q[j],
            kp: kp[j],
            kd: kd[j],
            ..MotorCommand::default()
        });
        for _ in 0..2 {
            env.step_motors(&motors).expect("stepped");
        }
        if k >= 1350 {
            if !env.contacts().object_on_robot {
                return Outcome {
                    on_back: false,
                    settled_offset_m,
                };
            }
            if let Some(p) = env.object_in_base()
                && t >= end_s - 2.0
            {
                settled_offset_m = settled_offset_m.max(p.translation.vector.x.abs());
            }
        }
    }
    assert_eq!(sup.mode(), Mode::LieDown);
    Outcome {
        on_back: true,
        settled_offset_m,
    }
}

#[test]
fn a_cylinder_stays_on_the_back_through_the_level_lie_down() {
    for seed in [1, 2] {
        let level = run(LieDown::default(), seed);
        assert!(level.on_back, "seed {seed}: rolled off the level lie-down");
        // Brought back near the skin's centre and held there (the taxel pitch is 14 mm).
        assert!(
            level.settled_offset_m < 0.03,
            "seed {seed}: {} m",
            level.settled_offset_m
        );
    }
}

#[test]
fn the_authors_lie_down_rolls_it_off() {
    let joints = run(LieDown::Joints, 1);
    assert!(
        !joints.on_back,
        "still on, {} m off the centre",
        joints.settled_offset_m
    );
}
