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
