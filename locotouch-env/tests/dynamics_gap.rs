//! The dynamics tier of the discrepancy workflow on recordings with hidden dynamics effects:
//! the generator runs the rapier Go1 under a truth model; the diagnosis sees only the frames.
#![allow(clippy::unwrap_used)]

use locotouch_env::discrepancy::{
    DynamicsDiagnosis, DynamicsDiagnosisConfig, DynamicsEffect, DynamicsModel, diagnose_dynamics,
    generate_dynamics,
};

fn run(truth: &DynamicsModel, seed: u64) -> DynamicsDiagnosis {
    let (_, frames) = generate_dynamics(truth, 6.0, seed).unwrap();
    let d = diagnose_dynamics(
        &frames,
        &DynamicsModel::default(),
        &DynamicsDiagnosisConfig::default(),
    )
    .unwrap();
    println!("{}", d.verdict);
    d
}

fn names(d: &DynamicsDiagnosis) -> Vec<&'static str> {
    d.effects.iter().map(DynamicsEffect::name).collect()
}

#[test]
fn no_dynamics_effect_is_named_when_none_is_hidden() {
    for seed in [1, 2] {
        let d = run(&DynamicsModel::default(), seed);
        assert!(d.effects.is_empty(), "seed {seed}: {}", d.verdict);
        assert!(!d.unexplained, "seed {seed}: {}", d.verdict);
    }
}

#[test]
fn a_hidden_actuator_latency_is_named_with_its_value() {
    let truth = DynamicsModel::default().with(&DynamicsEffect::ActuatorLatency { seconds: 0.02 });
    let d = run(&truth, 3);
    assert_eq!(
        names(&d).first(),
        Some(&"actuator_latency"),
        "{}",
        d.verdict
    );
    assert_eq!(d.model.actuator_latency_s, 0.02, "{}", d.verdict);
    assert!(d.gap_after < 0.5 * d.gap_before, "{}", d.verdict);
}

#[test]
fn a_heavier_robot_is_named_as_base_mass() {
    let truth = DynamicsModel::default().with(&DynamicsEffect::BaseMass { delta_kg: 2.0 });
    let d = run(&truth, 4);
    assert_eq!(names(&d).first(), Some(&"base_mass"), "{}", d.verdict);
    assert!(
        (d.model.base_mass_delta_kg - 2.0).abs() <= 0.5,
        "{}",
        d.verdict
    );
}

#[test]
fn compliant_feet_are_named_as_foot_compliance() {
    let truth = DynamicsModel::default().with(&DynamicsEffect::FootCompliance {
        early_touchdown_m: 0.008,
    });
    let d = run(&truth, 5);
    assert_eq!(names(&d).first(), Some(&"foot_compliance"), "{}", d.verdict);
    assert!(
        (d.model.foot_radius_offset_m - 0.008).abs() <= 0.0021,
        "{}",
        d.verdict
    );
}

#[test]
fn slippery_feet_are_named_as_foot_friction() {
    let truth = DynamicsModel::default().with(&DynamicsEffect::FootFriction { coefficient: 0.3 });
    let d = run(&truth, 6);
    assert_eq!(names(&d).first(), Some(&"foot_friction"), "{}", d.verdict);
    assert!((d.model.foot_friction - 0.3).abs() <= 0.11, "{}", d.verdict);
}
