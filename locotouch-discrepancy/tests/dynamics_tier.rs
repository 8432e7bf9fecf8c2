//! The dynamics tier of the discrepancy workflow on recordings with hidden dynamics effects:
//! the generator runs the rapier Go1 under a truth model; the diagnosis sees only the frames.
#![allow(clippy::unwrap_used)]

use locotouch_discrepancy::{
    DynamicsDiagnosis, DynamicsDiagnosisConfig, DynamicsEffect, DynamicsModel, diagnose_dynamics,
    generate_dynamics,
};

fn run(truth: &DynamicsModel, seed: u64) -> DynamicsDiagnosis {
    run_for(truth, seed, 6.0)
}

fn run_for(truth: &DynamicsModel, seed: u64, seconds: f64) -> DynamicsDiagnosis {
    let (_, frames) = generate_dynamics(truth, seconds, seed).unwrap();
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

/// The diagnoses of `truth`'s recordings of `seconds` with each of `seeds`, run side by side.
fn run_seeds(truth: &DynamicsModel, seeds: &[u64], seconds: f64) -> Vec<DynamicsDiagnosis> {
    std::thread::scope(|scope| {
        let runs: Vec<_> = seeds
            .iter()
            .map(|&seed| scope.spawn(move || run_for(truth, seed, seconds)))
            .collect();
        runs.into_iter().map(|r| r.join().unwrap()).collect()
    })
}

// The detection of a hidden effect is statistical: the recording's noise and its trajectory
// (which the last bits of the physics change, as any change to the solver does) decide the
// marginal cases. The two tests below check it over five recordings each; measured over
// recordings 1-10: the 20 ms latency named first every time, as 20 ms in 9 of them (25 ms,
// one physics step long, in recording 4); the 8 mm compliance named first in all 10, within
// 2 mm in 8 (over recordings 1-15: first in 13, within 2 mm in 11, mostly as 6 mm; 4 of the
// test's 5). `examples/dynamics_detection.rs` measures these rates.

#[test]
fn a_hidden_actuator_latency_is_named_with_its_value() {
    let truth = DynamicsModel::default().with(&DynamicsEffect::ActuatorLatency { seconds: 0.02 });
    let runs = run_seeds(&truth, &[1, 2, 3, 4, 5], 6.0);
    for d in &runs {
        assert_eq!(names(d).first(), Some(&"actuator_latency"), "{}", d.verdict);
        assert!(d.gap_after < 0.5 * d.gap_before, "{}", d.verdict);
    }
    let exact = runs
        .iter()
        .filter(|d| d.model.actuator_latency_s == 0.02)
        .count();
    let verdicts: Vec<&str> = runs.iter().map(|d| d.verdict.as_str()).collect();
    assert!(exact >= 4, "20 ms in {exact} of 5: {verdicts:#?}");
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
    // 12 s: with the rotors' inertia in the model, 8 mm of compliance is within the floor of
    // 6 s of stepping (the rotor model's first step after each reset is an equilibrium guess).
    let runs = run_seeds(&truth, &[1, 2, 3, 4, 5], 12.0);
    for d in &runs {
        let first = names(d).first().copied();
        assert!(
            first.is_none() || first == Some("foot_compliance"),
            "{}",
            d.verdict
        );
    }
    let found = runs
        .iter()
        .filter(|d| {
            names(d).first() == Some(&"foot_compliance")
                && (d.model.foot_radius_offset_m - 0.008).abs() <= 0.0021
        })
        .count();
    let verdicts: Vec<&str> = runs.iter().map(|d| d.verdict.as_str()).collect();
    assert!(
        found >= 3,
        "named within 2 mm in {found} of 5: {verdicts:#?}"
    );
}

#[test]
fn slippery_feet_are_calibrated_apart_and_named_against_a_given_calibration() {
    let truth = DynamicsModel::default().with(&DynamicsEffect::FootFriction { coefficient: 0.3 });
    // Calibrating on the recording itself: the friction is the calibration, far from nominal.
    let d = run(&truth, 6);
    let c = d.calibration.as_ref().unwrap();
    assert!((c.foot_friction - 0.3).abs() <= 0.11, "{}", d.verdict);
    assert!(c.far_from_nominal, "{}", d.verdict);
    assert!(!names(&d).contains(&"foot_friction"), "{}", d.verdict);
    // Against a baseline calibrated elsewhere (here: the nominal robot), it is an effect.
    let (_, frames) = generate_dynamics(&truth, 6.0, 6).unwrap();
    let d = diagnose_dynamics(
        &frames,
        &DynamicsModel::default(),
        &DynamicsDiagnosisConfig {
            calibrate: false,
            ..DynamicsDiagnosisConfig::default()
        },
    )
    .unwrap();
    assert!(d.calibration.is_none());
    assert_eq!(names(&d).first(), Some(&"foot_friction"), "{}", d.verdict);
    assert!((d.model.foot_friction - 0.3).abs() <= 0.11, "{}", d.verdict);
}

#[test]
fn lighter_rotors_are_named_as_rotor_inertia() {
    let truth = DynamicsModel::default().with(&DynamicsEffect::RotorInertia { kg_m2: 0.0 });
    let d = run(&truth, 7);
    assert_eq!(names(&d).first(), Some(&"rotor_inertia"), "{}", d.verdict);
    assert!(d.model.armature_kg_m2 <= 0.005, "{}", d.verdict);
    assert!(!names(&d).contains(&"actuator_latency"), "{}", d.verdict);
}

#[test]
fn a_fitted_sensor_model_loads_into_the_environment() {
    use locotouch_discrepancy::{SensorEffect, SensorModel};
    use locotouch_env::SensorDefects;
    let objects = locotouch_env::ObjectDistribution {
        radius_m: [0.05, 0.05],
        length_m: [0.3, 0.3],
        x_m: [0.0, 0.0],
        y_m: [0.0, 0.0],
        yaw_rad: [0.0, 0.0],
        ..locotouch_env::ObjectDistribution::default()
    };
    let fitted = SensorModel::baseline()
        .with(&SensorEffect::DeadRow { row: 9 })
        .with(&SensorEffect::Latency { seconds: 0.03 });
    let mut config = locotouch_env::EnvConfig {
        objects,
        ..locotouch_env::EnvConfig::default()
    };
    fitted.apply_to(&mut config).unwrap();
    assert_eq!(config.signal_chain.latency_min_s, 0.03);
    assert_eq!(
        config.sensor_defects,
        SensorDefects {
            dead_rows: vec![9],
            ..SensorDefects::default()
        }
    );
    let mut env = locotouch_env::TransportEnv::new(config, 21).unwrap();
    let mut lit_row_8 = 0;
    for _ in 0..15 {
        env.step(&[0.0; 12]).unwrap();
        let map = env.tactile_map();
        assert!((0..13).all(|c| !map.get0(8, c)), "dead row 9 reads contact");
        lit_row_8 += (0..13).filter(|c| map.get0(7, *c)).count();
    }
    // The cylinder presses rows 8 and 9 (locotouch-env's patch test); row 8 still reads it.
    assert!(lit_row_8 > 20, "row 8 lit {lit_row_8} times");
    // What the environment's chain cannot carry is refused, not dropped.
    let skewed = SensorModel::baseline().with(&SensorEffect::RowScanSkew {
        seconds_per_row: 0.001,
    });
    assert!(
        skewed
            .apply_to(&mut locotouch_env::EnvConfig::default())
            .is_err()
    );
}
