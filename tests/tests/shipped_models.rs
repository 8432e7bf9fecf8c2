//! The policies shipped in `models/` still work in the environment as it is now: an
//! environment change that breaks the trained teacher fails here.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use locotouch_env::distill::{DistillRecipe, StudentPolicy, load_student};
use locotouch_env::training::{
    EvalConfig, MeanAction, SuccessTable, TrainRecipe, evaluate, load_actor_critic,
};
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

/// The same for the warm-started teacher (100 / 100 / 99.9 / 99.3 % on 1,000 each,
/// models/teacher_warm/eval_teacher_1000.json): two failures in 24 still pass.
const TEACHER_WARM_FLOOR_PCT: [f64; 4] = [90.0, 90.0, 90.0, 90.0];

/// The protocol on 24 trajectories per task (seed 777), the policy's own environment.
fn eval_config(trajectories: usize) -> EvalConfig {
    EvalConfig {
        trajectories,
        worlds: trajectories,
        seed: 777,
        ..EvalConfig::default()
    }
}

fn assert_floor(name: &str, table: &SuccessTable, floor: [f64; 4]) {
    let row = table.row();
    for (k, column) in ["B-5s", "B-10s", "T-5s", "T-10s"].iter().enumerate() {
        assert!(
            row[k] >= floor[k],
            "{name} {column}: {:.1} % < floor {:.1} % (table {row:?}, failures B {:?} T {:?})",
            row[k],
            floor[k],
            table.balance.failures,
            table.transport.failures
        );
    }
}

fn assert_success_floor(name: &str, floor: [f64; 4]) {
    let dir = model_dir(name);
    let recipe = TrainRecipe::load(&dir).unwrap();
    let mut net = load_actor_critic(&recipe, &dir.join("ppo_last.safetensors")).unwrap();
    let mut policy = MeanAction {
        net: &mut net,
        threads: Threads::Single,
    };
    let table = evaluate(&recipe.env, &mut policy, &eval_config(24)).unwrap();
    assert_floor(name, &table, floor);
}

#[test]
fn the_shipped_teacher_keeps_the_cylinder_on_its_back() {
    assert_success_floor("teacher", TEACHER_FLOOR_PCT);
}

#[test]
fn the_warm_started_teacher_carries_the_cylinder_under_its_commands() {
    assert_success_floor("teacher_warm", TEACHER_WARM_FLOOR_PCT);
}

/// The table teacher (`scripts/train_table.sh` from nothing, 40 min; 100 % on every column
/// over 1,000 trajectories, models/table_teacher/eval_teacher.json): two failures in 24 pass.
#[test]
fn the_table_teacher_carries_the_cylinder_under_its_commands() {
    assert_success_floor("table_teacher", TEACHER_WARM_FLOOR_PCT);
}

/// Success floors of the shipped student for 24 trajectories per task, a margin below what it
/// measured on 500 each (100 / 99.8 / 98.2 / 96.6 %, models/student/eval_student.json).
const STUDENT_FLOOR_PCT: [f64; 4] = [90.0, 90.0, 85.0, 85.0];

/// The table student (99.99 / 100 / 99.97 % over 8,000 trajectories a task,
/// models/table_student/eval_student_8000.json): two failures in 24 pass.
const TABLE_STUDENT_FLOOR_PCT: [f64; 4] = [90.0, 90.0, 90.0, 90.0];

fn assert_student_floor(name: &str, floor: [f64; 4]) {
    let dir = model_dir(name);
    let recipe = DistillRecipe::load(&dir).unwrap();
    let student = load_student(&recipe, &dir.join("student.safetensors")).unwrap();
    let mut policy = StudentPolicy::new(student, recipe.distill_env.tactile, Threads::Single);
    let table = evaluate(&recipe.env, &mut policy, &eval_config(24)).unwrap();
    assert_floor(name, &table, floor);
}

#[test]
fn the_shipped_student_carries_the_cylinder_by_touch() {
    assert_student_floor("student", STUDENT_FLOOR_PCT);
}

#[test]
fn the_table_student_carries_the_cylinder_by_touch() {
    assert_student_floor("table_student", TABLE_STUDENT_FLOOR_PCT);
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

/// The models crate ships the repository's table models (`scripts/train_table.sh`'s run,
/// `models/table_teacher` and `models/table_student`): the student's files to the byte, the
/// teacher's recipe and evaluation to the byte and its checkpoint with every tensor of the
/// policy equal to the full checkpoint's (only the optimizer's state left out).
#[test]
fn the_models_crate_ships_the_repositorys_policies() {
    let student = model_dir("table_student");
    for f in locotouch_models::STUDENT.files() {
        assert_eq!(
            std::fs::read(student.join(f.name)).unwrap(),
            f.bytes,
            "student {}",
            f.name
        );
    }
    let teacher = model_dir("table_teacher");
    for name in ["config.json", "eval_teacher_8000.json"] {
        assert_eq!(
            std::fs::read(teacher.join(name)).unwrap(),
            locotouch_models::TEACHER.file(name).unwrap(),
            "teacher {name}"
        );
    }
    let dir = std::env::temp_dir().join(format!("locotouch-shipped-{}", std::process::id()));
    let unpacked = locotouch_models::TEACHER.unpack(&dir).unwrap();
    let shipped =
        locotouch_policy::checkpoint::read(&unpacked.join("ppo_last.safetensors")).unwrap();
    let full = locotouch_policy::checkpoint::read(&teacher.join("ppo_last.safetensors")).unwrap();
    assert_eq!(shipped.metadata, full.metadata);
    let recipe = TrainRecipe::load(&unpacked).unwrap();
    let net = load_actor_critic(&recipe, &unpacked.join("ppo_last.safetensors")).unwrap();
    let mut names = Vec::new();
    locotouch_policy::Module::visit(&net, &mut |p| {
        names.push(p.name.clone());
        assert_eq!(
            full.tensor(&p.name),
            Some(p.value.as_slice()),
            "tensor {}",
            p.name
        );
        assert_eq!(
            shipped.tensor(&p.name),
            Some(p.value.as_slice()),
            "tensor {}",
            p.name
        );
    });
    assert!(names.len() >= 8, "{names:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}
