//! The dynamics tier on recordings of another engine: MuJoCo's Go1 (soft contacts,
//! generalised coordinates, the model file's rotor inertia, a 2 ms step, its own motion and
//! measurement noise), made by `tests/scripts/mujoco_go1_dynamics.py`; the diagnosis sees the
//! recording alone.
//!
//! CI runs the two committed 10 s recordings of `tests/data/mujoco/` (a negative control and
//! a hidden latency with a heavier trunk). The confusion table of the closing note is the
//! ignored test `mujoco_confusion_table`: `tests/scripts/make_mujoco_set.sh DIR` writes the set
//! (20 s each: two negative controls, every effect, a pair, an effect outside the library),
//! then `MUJOCO_SET=DIR cargo test --release -p locotouch-tests --test dynamics_independent
//! -- --ignored --nocapture`.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use locotouch_env::discrepancy::{
    DynamicsDiagnosis, DynamicsDiagnosisConfig, DynamicsEffect, DynamicsModel, diagnose_dynamics,
};
use locotouch_env::recording::{RecordedFrame, RecordingReader};

fn read(path: &Path) -> Vec<RecordedFrame> {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let reader = RecordingReader::new(std::io::BufReader::new(file)).unwrap();
    reader.collect::<Result<Vec<_>, _>>().unwrap()
}

fn diagnose(path: &Path) -> DynamicsDiagnosis {
    let d = diagnose_dynamics(
        &read(path),
        &DynamicsModel::default(),
        &DynamicsDiagnosisConfig::default(),
    )
    .unwrap();
    println!("{}: {}", path.display(), d.verdict);
    d
}

fn committed(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data/mujoco")
        .join(name)
}

#[test]
fn on_mujocos_go1_at_rest_of_effects_nothing_is_named_and_the_engine_gap_is_floor() {
    let d = diagnose(&committed("neg_10s.jsonl"));
    assert!(d.effects.is_empty(), "{}", d.verdict);
    assert!(!d.unexplained, "{}", d.verdict);
    // MuJoCo's rotors are the model's: no rotor inertia, no latency stands in for them. Its
    // soft friction cone grips less than rapier's at the same coefficient: calibrated apart.
    let c = d.calibration.as_ref().unwrap();
    assert!(
        c.foot_friction < 0.8 && c.foot_friction >= 0.4,
        "{}",
        d.verdict
    );
    assert!(!c.far_from_nominal, "{}", d.verdict);
    assert!(d.model_form_floor > 0.0, "{}", d.verdict);
}

#[test]
fn on_mujocos_go1_a_hidden_latency_and_a_heavier_trunk_are_both_named_with_their_values() {
    let d = diagnose(&committed("latency25_mass15_10s.jsonl"));
    let latency = d
        .effects
        .iter()
        .find_map(|e| match e {
            DynamicsEffect::ActuatorLatency { seconds } => Some(*seconds),
            _ => None,
        })
        .unwrap_or_else(|| panic!("no latency: {}", d.verdict));
    assert!((latency - 0.025).abs() <= 0.0051, "{}", d.verdict);
    let mass = d
        .effects
        .iter()
        .find_map(|e| match e {
            DynamicsEffect::BaseMass { delta_kg } => Some(*delta_kg),
            _ => None,
        })
        .unwrap_or_else(|| panic!("no base mass: {}", d.verdict));
    assert!((mass - 1.5).abs() <= 0.5, "{}", d.verdict);
    assert!(d.gap_after < 0.3 * d.gap_before, "{}", d.verdict);
}

#[test]
#[ignore = "needs MUJOCO_SET=DIR from tests/scripts/make_mujoco_set.sh; minutes"]
fn mujoco_confusion_table() {
    let dir = PathBuf::from(std::env::var("MUJOCO_SET").expect("MUJOCO_SET=DIR"));
    let cases = [
        ("neg", "nothing"),
        ("neg2", "nothing"),
        ("latency25", "actuator_latency 0.025 s"),
        ("mass15", "base_mass +1.5 kg"),
        ("friction04", "foot friction 0.4 (MuJoCo's)"),
        ("rotor02", "rotor_inertia 0.02 kg m^2"),
        (
            "latency20_mass1",
            "actuator_latency 0.02 s + base_mass +1.0 kg",
        ),
        (
            "damping05",
            "joint damping 0.5 N m s/rad (outside the library)",
        ),
    ];
    println!(
        "| recording | hidden | named | calibration: foot friction | gap before | after | noise floor | model-form floor | unexplained |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (name, hidden) in cases {
        let d = diagnose(&dir.join(format!("{name}.jsonl")));
        let named: Vec<String> = d
            .effects
            .iter()
            .map(|e| serde_json::to_string(e).unwrap())
            .collect();
        let c = d.calibration.as_ref().unwrap();
        println!(
            "| {name} | {hidden} | {} | {:.1}{} | {:.3} | {:.3} | {:.3} | {:.3} | {} |",
            if named.is_empty() {
                "nothing".to_string()
            } else {
                named.join(", ")
            },
            c.foot_friction,
            if c.far_from_nominal { " (far)" } else { "" },
            d.gap_before,
            d.gap_after,
            d.noise_floor,
            d.model_form_floor,
            d.unexplained
        );
    }
}
