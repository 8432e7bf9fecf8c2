//! The dynamics tier on recordings of another engine: MuJoCo's Go1 (soft contacts,
//! generalised coordinates, the model file's rotor inertia, a 2 ms step, its own motion and
//! measurement noise), made by `tests/scripts/mujoco_go1_dynamics.py`; the diagnosis sees the
//! recording alone.
//!
//! The tier is given a healthy recording of the same robot as its reference
//! ([`dynamics_reference`]: the calibration of the feet and the model-form floor, what the
//! other engine's contacts leave), as a user gives a known-good run of their Go1.
//!
//! CI runs the committed 10 s recordings of `tests/data/mujoco/` (the reference, a second
//! negative control, a hidden latency with a heavier trunk). The confusion table of the
//! closing note is the ignored test `mujoco_confusion_table`: `tests/scripts/make_mujoco_set.sh
//! DIR` writes the set (20 s each: two negative controls, every effect, a pair, an effect
//! outside the library), then `MUJOCO_SET=DIR cargo test --release -p locotouch-tests --test
//! dynamics_independent -- --ignored --nocapture` (`neg` is the reference of the others;
//! `ODOMETRY=1` strips the base velocities, which the tier then estimates by leg odometry).
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use locotouch_discrepancy::{
    DynamicsDiagnosis, DynamicsDiagnosisConfig, DynamicsEffect, DynamicsModel, DynamicsReference,
    diagnose_dynamics, dynamics_reference,
};
use locotouch_env::recording::{RecordedFrame, RecordingReader};

fn read(path: &Path) -> Vec<RecordedFrame> {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let reader = RecordingReader::new(std::io::BufReader::new(file)).unwrap();
    reader.collect::<Result<Vec<_>, _>>().unwrap()
}

fn reference(path: &Path) -> DynamicsReference {
    let r = dynamics_reference(
        &read_case(path),
        &DynamicsModel::default(),
        &DynamicsDiagnosisConfig::default(),
    )
    .unwrap();
    println!("reference {}: {r:?}", path.display());
    r
}

/// The recording, without its base velocities when `ODOMETRY` is set (the confusion table's
/// leg-odometry variant).
fn read_case(path: &Path) -> Vec<RecordedFrame> {
    let frames = read(path);
    if std::env::var("ODOMETRY").is_ok() {
        frames
            .into_iter()
            .map(|f| RecordedFrame {
                base_lin_vel: None,
                ..f
            })
            .collect()
    } else {
        frames
    }
}

fn diagnose(path: &Path, reference: Option<&DynamicsReference>) -> DynamicsDiagnosis {
    let d = diagnose_dynamics(
        &read_case(path),
        &DynamicsModel::default(),
        &DynamicsDiagnosisConfig {
            reference: reference.cloned(),
            ..DynamicsDiagnosisConfig::default()
        },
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
fn against_a_healthy_reference_nothing_is_named_on_another_healthy_run_and_its_gap_is_floor() {
    let r = reference(&committed("neg_10s.jsonl"));
    // MuJoCo's soft friction cone grips less than rapier's at the same coefficient: the
    // reference's calibration says so, and the other engine leaves a model-form floor.
    assert!(
        r.model.foot_friction < 0.8 && r.model.foot_friction >= 0.4,
        "{r:?}"
    );
    assert!(r.model_form_floor > 0.0, "{r:?}");
    let d = diagnose(&committed("neg2_10s.jsonl"), Some(&r));
    assert!(d.effects.is_empty(), "{}", d.verdict);
    assert!(!d.unexplained, "{}", d.verdict);
    // MuJoCo's rotors are the model's: without them in the model a latency stood in for them.
    assert_eq!(d.model.armature_kg_m2, 0.01, "{}", d.verdict);
    assert_eq!(d.model.actuator_latency_s, 0.0, "{}", d.verdict);
}

#[test]
fn without_a_reference_the_healthy_run_names_nothing_and_calibrates_the_feet() {
    let d = diagnose(&committed("neg2_10s.jsonl"), None);
    assert!(d.effects.is_empty(), "{}", d.verdict);
    let c = d.calibration.as_ref().unwrap();
    assert!(
        c.foot_friction < 0.8 && !c.far_from_nominal,
        "{}",
        d.verdict
    );
    assert_eq!(d.model_form_floor, 0.0, "{}", d.verdict);
}

#[test]
fn on_mujocos_go1_a_hidden_latency_and_a_heavier_trunk_are_both_named_with_their_values() {
    let r = reference(&committed("neg_10s.jsonl"));
    let d = diagnose(&committed("latency25_mass15_10s.jsonl"), Some(&r));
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
    assert!(!d.unexplained, "{}", d.verdict);
}

#[test]
#[ignore = "needs MUJOCO_SET=DIR from tests/scripts/make_mujoco_set.sh; minutes"]
fn mujoco_confusion_table() {
    let dir = PathBuf::from(std::env::var("MUJOCO_SET").expect("MUJOCO_SET=DIR"));
    let r = reference(&dir.join("neg.jsonl"));
    let cases = [
        ("neg2", "nothing"),
        ("latency25", "actuator_latency 0.025 s"),
        ("mass15", "base_mass +1.5 kg"),
        (
            "friction04",
            "foot friction 0.4 (MuJoCo's; the reference's 0.8)",
        ),
        ("rotor02", "rotor_inertia 0.02 kg m^2"),
        (
            "latency20_mass1",
            "actuator_latency 0.02 s + base_mass +1.0 kg",
        ),
        (
            "damping05",
            "joint damping 0.5 N m s/rad (outside the library)",
        ),
        (
            "latency15_mass1",
            "actuator_latency 0.015 s + base_mass +1.0 kg (small beside large)",
        ),
        ("latency15", "actuator_latency 0.015 s"),
        ("mass1", "base_mass +1.0 kg"),
    ];
    // `CASE=<name>[|<name>...]` runs a part of the table; recordings missing from the set
    // are skipped.
    let only = std::env::var("CASE").ok();
    let cases: Vec<(&str, &str)> = cases
        .into_iter()
        .filter(|(n, _)| only.as_ref().is_none_or(|o| o.split('|').any(|o| o == *n)))
        .filter(|(n, _)| dir.join(format!("{n}.jsonl")).exists())
        .collect();
    println!(
        "| recording | hidden | named | gap before | after | floor (noise + model form) | unexplained |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (name, hidden) in cases {
        let d = diagnose(&dir.join(format!("{name}.jsonl")), Some(&r));
        let named: Vec<String> = d
            .effects
            .iter()
            .map(|e| serde_json::to_string(e).unwrap())
            .collect();
        println!(
            "| {name} | {hidden} | {} | {:.3} | {:.3} | {:.3} ({:.3} + {:.3}) | {} |",
            if named.is_empty() {
                "nothing".to_string()
            } else {
                named.join(", ")
            },
            d.gap_before,
            d.gap_after,
            d.noise_floor + d.model_form_floor,
            d.noise_floor,
            d.model_form_floor,
            d.unexplained
        );
    }
}

#[test]
fn leg_odometry_follows_mujocos_base_velocity() {
    use locotouch_discrepancy::{LegOdometryConfig, leg_odometry};
    let frames = read(&committed("neg2_10s.jsonl"));
    let v = leg_odometry(&frames, 50.0, &LegOdometryConfig::default()).unwrap();
    let n = (frames.len() - 25) as f64;
    for a in 0..3 {
        let (mut se, mut size) = (0.0, 0.0);
        for (f, e) in frames.iter().zip(&v).skip(25) {
            let t = f.base_lin_vel.unwrap()[a];
            se += (e[a] - t).powi(2);
            size += t * t;
        }
        let (rms, size) = ((se / n).sqrt(), (size / n).sqrt());
        println!("axis {a}: rms error {rms:.3} m/s, rms velocity {size:.3} m/s");
        // Measured: 0.11 / 0.20 forward (the soft feet creep: a 0.08 m/s bias), 0.03 / 0.10
        // sideways, 0.05 / 0.16 vertical; a stalled or sign-flipped estimate is near 1.
        assert!(rms < 0.6 * size, "axis {a}: rms error {rms} against {size}");
    }
}

#[test]
fn without_a_recorded_base_velocity_leg_odometry_still_names_the_latency_and_the_heavier_trunk() {
    let strip = |name: &str| -> Vec<locotouch_env::recording::RecordedFrame> {
        read(&committed(name))
            .into_iter()
            .map(|f| locotouch_env::recording::RecordedFrame {
                base_lin_vel: None,
                ..f
            })
            .collect()
    };
    let config = DynamicsDiagnosisConfig::default();
    let r =
        dynamics_reference(&strip("neg_10s.jsonl"), &DynamicsModel::default(), &config).unwrap();
    let d = diagnose_dynamics(
        &strip("latency25_mass15_10s.jsonl"),
        &DynamicsModel::default(),
        &DynamicsDiagnosisConfig {
            reference: Some(r),
            ..config
        },
    )
    .unwrap();
    println!("{}", d.verdict);
    assert_eq!(
        d.base_velocity,
        locotouch_discrepancy::BaseVelocitySource::LegOdometry
    );
    assert!(
        (d.model.actuator_latency_s - 0.025).abs() <= 0.0051,
        "{}",
        d.verdict
    );
    assert!(d.model.base_mass_delta_kg > 0.4, "{}", d.verdict);
    assert!(!d.unexplained, "{}", d.verdict);
}
