//! The sensor-tier discrepancy workflow on data in which the effect is hidden: a generator
//! renders "measured" recordings from a truth model; the diagnosis sees only the recording
//! (world trace + maps) and the baseline model.
//!
//! Here the skin is the project's own renderer, so the baseline is already its calibration:
//! most cases diagnose with `calibrate: false` (every effect of the library a candidate,
//! `contact_spread` included); the calibration itself is tested on a skin with another
//! footprint. Skins with other contact mechanics are `tests/tests/discrepancy_independent.rs`.
#![allow(clippy::unwrap_used)]

use locotouch_discrepancy::{
    Diagnosis, DiagnosisConfig, EffectKind, SensorEffect, SensorModel, diagnose, generate_measured,
    scripted_trace,
};
use locotouch_tactile::ObjectShape;

const RATE_HZ: f64 = 100.0;

/// Diagnoses a recording made by `truth` (seeded), with `library`, against the nominal model
/// as this skin's calibration.
fn run(truth: &SensorModel, seed: u64, library: &[EffectKind]) -> Diagnosis {
    run_with(truth, seed, library, false)
}

fn run_with(truth: &SensorModel, seed: u64, library: &[EffectKind], calibrate: bool) -> Diagnosis {
    let shape = ObjectShape::Cylinder {
        radius_m: 0.05,
        length_m: 0.3,
    };
    let trace = scripted_trace(shape, 1.0, 6.0, RATE_HZ, seed).unwrap();
    let frames = generate_measured(truth, &trace, seed ^ 0xa5a5).unwrap();
    let maps: Vec<_> = frames.into_iter().map(|f| f.taxels).collect();
    let config = DiagnosisConfig {
        library: library.to_vec(),
        bootstrap: 40,
        seed,
        calibrate,
        ..DiagnosisConfig::default()
    };
    diagnose(&trace, &maps, RATE_HZ, &SensorModel::baseline(), &config).unwrap()
}

fn names(d: &Diagnosis) -> Vec<&'static str> {
    d.effects.iter().map(SensorEffect::name).collect()
}

/// The held-out gap came down to within noise of the floor.
fn at_floor(d: &Diagnosis) -> bool {
    d.gap_after <= d.noise_floor * 1.15 + 4.0 * d.noise_floor_sd
}

fn one(hidden: SensorEffect, seed: u64) -> Diagnosis {
    let d = run(
        &SensorModel::baseline().with(&hidden),
        seed,
        &EffectKind::ALL,
    );
    println!("hidden {hidden:?}:\n{}", d.verdict);
    d
}

#[test]
fn no_effect_is_named_when_none_is_hidden() {
    for seed in [1, 2, 3] {
        let d = run(&SensorModel::baseline(), seed, &EffectKind::ALL);
        assert!(d.effects.is_empty(), "seed {seed}: {}", d.verdict);
        assert!(!d.unexplained, "seed {seed}: {}", d.verdict);
        assert!(at_floor(&d), "seed {seed}: {}", d.verdict);
    }
}

#[test]
fn calibration_fits_the_skins_footprint_and_names_nothing_on_a_healthy_recording() {
    // The renderer's own skin: calibration stays near the nominal and nothing is named.
    let d = run_with(&SensorModel::baseline(), 21, &EffectKind::ALL, true);
    let cal = d.calibration.as_ref().unwrap();
    assert!(d.effects.is_empty() && !d.unexplained, "{}", d.verdict);
    for s in cal.footprint_scale {
        assert!((s - 1.0).abs() < 0.15, "{cal:?}");
    }
    // A skin whose footprint is 1.4 times the nominal: calibration, reported far from the
    // nominal, not an effect.
    let base = SensorModel::baseline();
    let wide = base.with(&SensorEffect::ContactSpread {
        footprint_x_m: base.footprint_x_m * 1.4,
        footprint_y_m: base.footprint_y_m * 1.4,
    });
    let d = run_with(&wide, 22, &EffectKind::ALL, true);
    println!("{}", d.verdict);
    assert!(d.effects.is_empty() && !d.unexplained, "{}", d.verdict);
    let cal = d.calibration.as_ref().unwrap();
    assert!(!cal.far_from_nominal.is_empty(), "{cal:?}");
    assert!(cal.gap_calibrated < 0.5 * cal.gap_nominal, "{cal:?}");
    assert!(at_floor(&d), "{}", d.verdict);
}

#[test]
fn a_hidden_latency_is_named_with_its_value_and_the_gap_falls_to_the_floor() {
    let d = one(SensorEffect::Latency { seconds: 0.03 }, 4);
    assert_eq!(names(&d), ["latency"], "{}", d.verdict);
    let SensorEffect::Latency { seconds } = d.effects[0] else {
        unreachable!()
    };
    assert!((seconds - 0.03).abs() < 0.0025, "fitted {seconds} s");
    assert!(d.gap_before > 2.0 * d.gap_after);
    assert!(at_floor(&d), "{}", d.verdict);
    assert!(!d.unexplained);
}

#[test]
fn hidden_dead_lines_are_named_by_row_and_column() {
    let d = one(SensorEffect::DeadRow { row: 7 }, 5);
    assert_eq!(
        d.effects,
        [SensorEffect::DeadRow { row: 7 }],
        "{}",
        d.verdict
    );
    assert!(at_floor(&d), "{}", d.verdict);
    let d = one(SensorEffect::DeadColumn { column: 3 }, 6);
    assert_eq!(
        d.effects,
        [SensorEffect::DeadColumn { column: 3 }],
        "{}",
        d.verdict
    );
    assert!(at_floor(&d), "{}", d.verdict);
}

#[test]
fn a_wider_contact_spread_is_named_with_its_footprint() {
    let base = SensorModel::baseline();
    let d = one(
        SensorEffect::ContactSpread {
            footprint_x_m: base.footprint_x_m * 1.4,
            footprint_y_m: base.footprint_y_m * 1.4,
        },
        7,
    );
    assert_eq!(names(&d), ["contact_spread"], "{}", d.verdict);
    let SensorEffect::ContactSpread { footprint_x_m, .. } = d.effects[0] else {
        unreachable!()
    };
    assert!(
        (footprint_x_m / base.footprint_x_m - 1.4).abs() < 0.08,
        "fitted {footprint_x_m} m"
    );
    assert!(at_floor(&d), "{}", d.verdict);
}

#[test]
fn a_row_scan_skew_is_told_apart_from_a_latency() {
    let d = one(
        SensorEffect::RowScanSkew {
            seconds_per_row: 0.002,
        },
        8,
    );
    assert_eq!(names(&d), ["row_scan_skew"], "{}", d.verdict);
    // What told it apart: the rows' own delays rise with the row.
    let p = d.row_delay_profile.as_ref().unwrap();
    assert!(p.rises(3.0), "{p:?}");
    assert!((p.slope_s_per_row - 0.002).abs() < 0.0006, "{p:?}");
    let SensorEffect::RowScanSkew { seconds_per_row } = d.effects[0] else {
        unreachable!()
    };
    assert!(
        (seconds_per_row - 0.002).abs() < 0.0004,
        "fitted {seconds_per_row}"
    );
    assert!(at_floor(&d), "{}", d.verdict);
}

#[test]
fn a_higher_flip_rate_is_named_as_random_flips() {
    let d = one(SensorEffect::RandomFlips { rate: 0.02 }, 9);
    assert_eq!(names(&d), ["random_flips"], "{}", d.verdict);
    let SensorEffect::RandomFlips { rate } = d.effects[0] else {
        unreachable!()
    };
    assert!((rate - 0.02).abs() < 0.003, "fitted rate {rate}");
    assert!(at_floor(&d), "{}", d.verdict);
}

#[test]
fn two_hidden_effects_are_both_named() {
    let truth = SensorModel::baseline()
        .with(&SensorEffect::Latency { seconds: 0.02 })
        .with(&SensorEffect::DeadRow { row: 7 });
    let d = run(&truth, 10, &EffectKind::ALL);
    println!("{}", d.verdict);
    let mut n = names(&d);
    n.sort_unstable();
    assert_eq!(n, ["dead_row", "latency"], "{}", d.verdict);
    assert!(d.effects.contains(&SensorEffect::DeadRow { row: 7 }));
    assert!(at_floor(&d), "{}", d.verdict);
}

#[test]
fn random_flips_beside_a_dead_line_are_named_not_taken_for_structure() {
    // A dead line never disagrees; counted among live taxels that flip at 3 % it would read as
    // per-taxel structure and leave the flips unexplained.
    let truth = SensorModel::baseline()
        .with(&SensorEffect::DeadColumn { column: 7 })
        .with(&SensorEffect::RandomFlips { rate: 0.03 });
    let d = run(&truth, 12, &EffectKind::ALL);
    println!("{}", d.verdict);
    let mut n = names(&d);
    n.sort_unstable();
    assert_eq!(n, ["dead_column", "random_flips"], "{}", d.verdict);
    assert!(!d.unexplained, "{}", d.verdict);
    assert!(d.residual_after.taxel_dispersion_z < 5.0, "{}", d.verdict);
}

#[test]
fn an_effect_near_the_limit_is_named_right_or_not_at_all() {
    let d = one(SensorEffect::Latency { seconds: 0.0025 }, 11);
    assert!(
        d.effects.is_empty() || names(&d) == ["latency"],
        "{}",
        d.verdict
    );
    assert!(!d.unexplained || d.effects.is_empty(), "{}", d.verdict);
}

#[test]
fn an_effect_missing_from_the_library_is_reported_unexplained() {
    let library: Vec<EffectKind> = EffectKind::ALL
        .into_iter()
        .filter(|k| *k != EffectKind::Crosstalk)
        .collect();
    let truth = SensorModel::baseline().with(&SensorEffect::Crosstalk { fraction: 0.08 });
    let d = run(&truth, 12, &library);
    println!("{}", d.verdict);
    assert!(d.unexplained, "{}", d.verdict);
    // An effect that lowers the held-out gap stays in the model, but only as a partial
    // explanation: nothing is claimed as the cause.
    assert!(
        d.effects
            .iter()
            .all(|e| d.partial.iter().any(|p| p.effect == *e)),
        "an effect claimed as the cause: {}",
        d.verdict
    );
    // With crosstalk in the library the same data is explained.
    let d = run(&truth, 12, &EffectKind::ALL);
    assert_eq!(names(&d), ["crosstalk"], "{}", d.verdict);
    assert!(!d.unexplained, "{}", d.verdict);
}

/// The fuller run (not in CI): negative controls over 20 seeds and every effect at half and
/// one and a half times its magnitude. `cargo test --release -p locotouch-env --test
/// discrepancy -- --ignored --nocapture` prints one line per case.
#[test]
#[ignore = "several minutes; the fuller run behind the closing-note figures"]
fn fuller_run_negative_controls_and_magnitudes() {
    let mut false_positives = 0;
    for seed in 100..120 {
        let d = run(&SensorModel::baseline(), seed, &EffectKind::ALL);
        if !d.effects.is_empty() || d.unexplained {
            false_positives += 1;
            println!("negative control seed {seed}: {}", d.verdict);
        }
    }
    println!("negative controls: {false_positives} of 20 named something");
    let base = SensorModel::baseline();
    let mut wrong = 0;
    for scale in [0.5, 1.5] {
        let cases = [
            SensorEffect::Latency {
                seconds: 0.03 * scale,
            },
            SensorEffect::ContactSpread {
                footprint_x_m: base.footprint_x_m * (1.0 + 0.4 * scale),
                footprint_y_m: base.footprint_y_m * (1.0 + 0.4 * scale),
            },
            SensorEffect::RowScanSkew {
                seconds_per_row: 0.002 * scale,
            },
            SensorEffect::RandomFlips {
                rate: 0.005 + 0.015 * scale,
            },
            SensorEffect::Hysteresis {
                fraction: 0.4 * scale,
            },
            SensorEffect::ThresholdScale {
                factor: 1.0 + 0.6 * scale,
            },
            SensorEffect::Crosstalk {
                fraction: 0.05 * scale,
            },
        ];
        for (i, hidden) in cases.into_iter().enumerate() {
            let d = run(&base.with(&hidden), 200 + i as u64, &EffectKind::ALL);
            let ok = names(&d) == [hidden.name()] && !d.unexplained;
            let none = d.effects.is_empty() && !d.unexplained;
            if !ok && !none {
                wrong += 1;
            }
            println!(
                "{} x{scale}: {} | found {:?} | gap {:.3}% -> {:.3}% (floor {:.3}%)",
                hidden.name(),
                if ok {
                    "right"
                } else if none {
                    "none"
                } else {
                    "WRONG"
                },
                d.effects,
                100.0 * d.gap_before,
                100.0 * d.gap_after,
                100.0 * d.noise_floor
            );
        }
    }
    println!("wrong names: {wrong}");
    assert!(
        false_positives <= 1,
        "{false_positives} false positives in 20"
    );
    assert_eq!(wrong, 0);
}

#[test]
fn a_pure_latency_is_not_read_as_a_scan_skew_and_the_skew_is_reported_beside_it() {
    let d = one(SensorEffect::Latency { seconds: 0.035 }, 12);
    assert_eq!(names(&d), ["latency"], "{}", d.verdict);
    let p = d.row_delay_profile.as_ref().unwrap();
    // Flat: every informative row's delay near the latency, the slope within noise of 0.
    assert!(p.rows_used >= 3, "{p:?}");
    assert!(!p.rises(3.0), "{p:?}");
    assert!((p.common_delay_s - 0.035).abs() < 0.003, "{p:?}");
    // The richer explanation is reported with its held-out gap and why it was not taken.
    let alt = &d.alternatives[0];
    assert!(
        alt.effects
            .iter()
            .any(|e| matches!(e, SensorEffect::RowScanSkew { .. })),
        "{alt:?}"
    );
    assert!(alt.reason.contains("do not rise"), "{}", alt.reason);
    assert!(at_floor(&d), "{}", d.verdict);
}

#[test]
fn a_healthy_recording_states_its_detection_limits_and_an_effect_above_them_is_named() {
    let d = run(&SensorModel::baseline(), 31, &EffectKind::ALL);
    assert!(d.effects.is_empty(), "{}", d.verdict);
    println!("{}", d.verdict);
    assert!(d.verdict.contains("Detectable here"), "{}", d.verdict);
    let limit = |k: EffectKind| d.detection_limits.iter().find(|l| l.kind == k).unwrap();
    // A latency of a few frames shows on a 6 s recording at 100 Hz.
    let Some(SensorEffect::Latency { seconds }) = limit(EffectKind::Latency).smallest else {
        panic!("no latency limit: {}", d.verdict);
    };
    assert!(seconds > 0.0 && seconds <= 0.03, "{seconds}");
    // The cylinder rolls over the middle of the skin: a dead line there shows; some lines
    // stay detectable and the list is sorted, 1-based, within the grid.
    for kind in [EffectKind::DeadRow, EffectKind::DeadColumn] {
        let lines = &limit(kind).lines;
        assert!(!lines.is_empty(), "{kind:?}: {}", d.verdict);
        assert!(lines.windows(2).all(|w| w[0] < w[1]) && lines[0] >= 1);
    }
    assert!(limit(EffectKind::DeadRow).lines.iter().all(|r| *r <= 17));
    assert!(limit(EffectKind::DeadColumn).lines.iter().all(|c| *c <= 13));
    // Twice the stated latency limit, hidden in a recording of the same motion, is named.
    let hidden = SensorEffect::Latency {
        seconds: 2.0 * seconds,
    };
    let found = run(&SensorModel::baseline().with(&hidden), 31, &EffectKind::ALL);
    println!(
        "REJ {:?} steps {:?} dropped {:?}",
        found.rejected, found.steps, found.dropped
    );
    assert_eq!(names(&found), ["latency"], "{}", found.verdict);
    // Well below it, nothing is named.
    let faint = SensorEffect::Latency {
        seconds: 0.4 * seconds,
    };
    let missed = run(&SensorModel::baseline().with(&faint), 31, &EffectKind::ALL);
    assert!(missed.effects.is_empty(), "{}", missed.verdict);
    // A named kind states no limit of its own.
    assert!(
        found
            .detection_limits
            .iter()
            .all(|l| l.kind != EffectKind::Latency),
        "{:?}",
        found.detection_limits
    );
}
