//! The policies shipped in `models/` still work in the environment as it is now: an
//! environment change that breaks the trained teacher fails here.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use locotouch_env::training::{EvalConfig, MeanAction, TrainRecipe, evaluate, load_actor_critic};
use locotouch_policy::Threads;

fn model_dir(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("models")
        .join(name)
}

/// Success floors for 24 trajectories per task, a margin below what the shipped checkpoint
/// measured on 1,000 each (100 / 100 / 83.6 / 74.4 %, models/teacher/eval_teacher.json).
const TEACHER_FLOOR_PCT: [f64; 4] = [90.0, 90.0, 55.0, 45.0];

#[test]
fn the_shipped_teacher_keeps_the_cylinder_on_its_back() {
    let dir = model_dir("teacher");
    let recipe = TrainRecipe::load(&dir).unwrap();
    let mut net = load_actor_critic(&recipe, &dir.join("ppo_last.safetensors")).unwrap();
    let eval = EvalConfig {
        trajectories: 24,
        worlds: 24,
        seed: 777,
        ..EvalConfig::default()
    };
    let mut policy = MeanAction {
        net: &mut net,
        threads: Threads::Single,
    };
    let table = evaluate(&recipe.env, &mut policy, &eval).unwrap();
    let row = table.row();
    for (k, name) in ["B-5s", "B-10s", "T-5s", "T-10s"].iter().enumerate() {
        assert!(
            row[k] >= TEACHER_FLOOR_PCT[k],
            "{name}: {:.1} % < floor {:.1} % (table {row:?}, failures B {:?} T {:?})",
            row[k],
            TEACHER_FLOOR_PCT[k],
            table.balance.failures,
            table.transport.failures
        );
    }
}

/// Drives a shipped policy with one fixed command for 6 s (the first 2 s ignored) and returns
/// the mean base velocity in the yaw frame (vx, vy, wz) and whether it survived.
fn response(name: &str, command: [f32; 3]) -> ([f32; 3], bool) {
    let dir = model_dir(name);
    let recipe = TrainRecipe::load(&dir).unwrap();
    let mut net = load_actor_critic(&recipe, &dir.join("ppo_last.safetensors")).unwrap();
    let mut env = locotouch_env::TransportEnv::new(recipe.env.clone(), 5).unwrap();
    env.reset(None).unwrap();
    let (mut obs, mut action) = (vec![0.0; env.actor_dim()], [0.0f32; 12]);
    let (mut sum, mut n) = ([0.0f32; 3], 0.0f32);
    for k in 0..300 {
        env.set_command(command);
        env.write_actor(&mut obs).unwrap();
        net.act_inference(&obs, 1, &mut action, Threads::Single.par())
            .unwrap();
        if env.step(&action).unwrap().terminated {
            return (sum, false);
        }
        if k >= 100 {
            let s = env.world().robot_state();
            let q = s.base_quat_wxyz;
            let yaw =
                (2.0 * (q[0] * q[3] + q[1] * q[2])).atan2(1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
            let (sy, cy) = yaw.sin_cos();
            let v = s.base_lin_vel_w;
            sum[0] += cy * v[0] + sy * v[1];
            sum[1] += -sy * v[0] + cy * v[1];
            sum[2] += s.base_ang_vel_w[2];
            n += 1.0;
        }
    }
    (sum.map(|s| s / n), true)
}

/// The warm-started teacher walks where it is told with the cylinder on its back (measured at
/// 6.7 M samples: 0.17 / -0.19 / 0.40 m/s for 0.2 / -0.2 / 0.4 forward, 0.18 m/s for 0.15
/// lateral, +-0.28 rad/s for +-0.3); and the locomotion policy follows its commands too.
#[test]
fn the_shipped_walking_policies_follow_their_commands() {
    for (name, command, axis, low, high) in [
        ("teacher_warm", [0.3, 0.0, 0.0], 0, 0.15, 0.45),
        ("teacher_warm", [-0.2, 0.0, 0.0], 0, -0.3, -0.1),
        ("teacher_warm", [0.0, 0.0, 0.3], 2, 0.15, 0.45),
        ("locomotion", [0.3, 0.0, 0.0], 0, 0.15, 0.45),
        ("locomotion", [0.0, 0.0, -0.3], 2, -0.45, -0.15),
    ] {
        let (v, survived) = response(name, command);
        assert!(survived, "{name} fell under {command:?}");
        assert!(
            v[axis] > low && v[axis] < high,
            "{name} under {command:?} moved at {v:?}"
        );
    }
}
