//! The sensor-tier diagnosis on recordings of skins it did not make: `locotouch_tests::skins`
//! (their own contact mechanics, motion, noise and effects; only the recording format and the
//! layout are shared) hide effects, and the diagnosis sees the recording alone.
//!
//! CI runs a few short cases; the confusion table of the closing note is the ignored test
//! `confusion_table` (`cargo test --release -p locotouch-tests --test discrepancy_independent
//! -- --ignored --nocapture`, `CASE=latency SKIN=gauss` for a part: 20 s recordings, both
//! skins, every effect and pairs, negative controls, out-of-library effects).
#![allow(clippy::unwrap_used)]

use locotouch_discrepancy::{
    CalibrationConfig, Diagnosis, DiagnosisConfig, SensorEffect, SensorModel, WorldTrace,
    calibrate, diagnose,
};
use locotouch_env::recording::RecordedFrame;
use locotouch_tactile::TaxelMap;
use locotouch_tests::outsider_skins::{OutsiderSkin, record_outsider};
use locotouch_tests::skins::{Cylinder, Hidden, Motion, Skin, record};

const RATE_HZ: f64 = 100.0;

fn cylinder(seed: u64) -> Cylinder {
    // The training distribution's range of radii and masses, varied by seed.
    let k = (seed % 5) as f64;
    Cylinder {
        radius_m: 0.035 + 0.007 * k,
        length_m: 0.3,
        mass_kg: 0.8 + 0.2 * k,
    }
}

fn recording(skin: &Skin, hidden: &Hidden, seed: u64, seconds: f64) -> (WorldTrace, Vec<TaxelMap>) {
    let motion = Motion::new(seed, seed % 2 == 1);
    let (header, frames) = record(
        skin,
        hidden,
        cylinder(seed),
        &motion,
        seconds,
        RATE_HZ,
        seed,
    );
    let trace = WorldTrace::from_frames(&header, &frames).unwrap();
    (
        trace,
        frames
            .into_iter()
            .map(|f: RecordedFrame| f.taxels)
            .collect(),
    )
}

fn config(seed: u64) -> DiagnosisConfig {
    DiagnosisConfig {
        bootstrap: 30,
        seed,
        ..DiagnosisConfig::default()
    }
}

/// Self-calibrated diagnosis of one recording.
fn run(skin: &Skin, hidden: &Hidden, seed: u64, seconds: f64) -> Diagnosis {
    let (trace, maps) = recording(skin, hidden, seed, seconds);
    diagnose(
        &trace,
        &maps,
        RATE_HZ,
        &SensorModel::baseline(),
        &config(seed),
    )
    .unwrap()
}

fn names(d: &Diagnosis) -> Vec<&'static str> {
    let mut n: Vec<_> = d.effects.iter().map(SensorEffect::name).collect();
    n.sort_unstable();
    n
}

#[test]
fn a_negative_control_is_calibrated_and_nothing_is_named() {
    let d = run(&Skin::hertz(), &Hidden::none(), 1, 8.0);
    println!("{}", d.verdict);
    assert!(d.effects.is_empty(), "{}", d.verdict);
    assert!(!d.unexplained, "{}", d.verdict);
    let cal = d.calibration.as_ref().unwrap();
    // This skin's contact is narrower than the nominal model's: reported as calibration.
    assert!(cal.footprint_scale[0] < 0.8, "{cal:?}");
    assert!(!cal.far_from_nominal.is_empty());
    assert!(cal.gap_calibrated < 0.5 * cal.gap_nominal, "{cal:?}");
    assert!(
        d.gap_after <= d.noise_floor + d.model_form_floor + 0.002,
        "{}",
        d.verdict
    );
}

#[test]
fn a_latency_is_found_on_a_skin_with_other_mechanics() {
    let hidden = Hidden {
        latency_s: 0.035,
        ..Hidden::none()
    };
    let d = run(&Skin::gauss(), &hidden, 2, 8.0);
    println!("{}", d.verdict);
    assert_eq!(names(&d), ["latency"], "{}", d.verdict);
    let SensorEffect::Latency { seconds } = d.effects[0] else {
        unreachable!()
    };
    assert!((seconds - 0.035).abs() < 0.006, "fitted {seconds}");
    assert!(!d.unexplained, "{}", d.verdict);
}

#[test]
fn taxels_stuck_on_are_reported_unexplained_not_misnamed() {
    let hidden = Hidden {
        stuck_on: vec![(2, 3), (15, 11), (4, 12)],
        ..Hidden::none()
    };
    let d = run(&Skin::hertz(), &hidden, 3, 8.0);
    println!("{}", d.verdict);
    assert!(d.unexplained, "{}", d.verdict);
    assert!(
        d.effects
            .iter()
            .all(|e| d.partial.iter().any(|p| p.effect == *e)),
        "an effect claimed as the cause: {}",
        d.verdict
    );
}

#[test]
fn a_wider_contact_against_a_reference_is_named_not_hidden_in_the_threshold() {
    // The Hertzian skin's electrodes 1.4 times larger, diagnosed against a healthy recording:
    // the threshold refitted alone reaches the bottom of its range (0.05 x the reference's)
    // and still falls short of a wider footprint with a threshold beside it.
    let c = Case {
        reference: true,
        ..case_of(
            "contact spread x1.4 (vs reference)",
            Hidden {
                spread: 1.4,
                ..Hidden::none()
            },
            &["contact_spread"],
        )
    };
    let (d, _) = run_case("hertz", &c, 116, 20.0);
    println!("{}", d.verdict);
    assert_eq!(names(&d), ["contact_spread"], "{}", d.verdict);
    assert!(!d.unexplained, "{}", d.verdict);
    assert!(d.gap_after < 0.9 * d.gap_before, "{}", d.verdict);
}

fn case_of(name: &'static str, hidden: Hidden, expect: &[&'static str]) -> Case {
    Case {
        name,
        hidden,
        expect: expect.to_vec(),
        expect_unexplained: false,
        reference: false,
    }
}

/// One case of the confusion table.
struct Case {
    name: &'static str,
    hidden: Hidden,
    /// The names a right answer gives (sorted).
    expect: Vec<&'static str>,
    /// A right answer says "unexplained".
    expect_unexplained: bool,
    /// Diagnosed against a calibration on a healthy recording of the skin.
    reference: bool,
}

fn cases() -> Vec<Case> {
    let h = Hidden::none;
    let case = case_of;
    vec![
        case("negative control", h(), &[]),
        case("negative control (2)", h(), &[]),
        case(
            "latency 35 ms",
            Hidden {
                latency_s: 0.035,
                ..h()
            },
            &["latency"],
        ),
        case(
            "latency 15 ms",
            Hidden {
                latency_s: 0.015,
                ..h()
            },
            &["latency"],
        ),
        case(
            "flips +2.5 %",
            Hidden {
                extra_flips: 0.025,
                ..h()
            },
            &["random_flips"],
        ),
        case(
            "dead row 8",
            Hidden {
                dead_rows: vec![8],
                ..h()
            },
            &["dead_row"],
        ),
        case(
            "dead column 4",
            Hidden {
                dead_columns: vec![4],
                ..h()
            },
            &["dead_column"],
        ),
        case(
            "scan skew 1.5 ms/row",
            Hidden {
                skew_s_per_row: 0.0015,
                ..h()
            },
            &["row_scan_skew"],
        ),
        case(
            "latency 25 ms + dead column 10",
            Hidden {
                latency_s: 0.025,
                dead_columns: vec![10],
                ..h()
            },
            &["dead_column", "latency"],
        ),
        case(
            "dead row 10 + flips +2 %",
            Hidden {
                dead_rows: vec![10],
                extra_flips: 0.02,
                ..h()
            },
            &["dead_row", "random_flips"],
        ),
        case(
            "latency 25 ms",
            Hidden {
                latency_s: 0.025,
                ..h()
            },
            &["latency"],
        ),
        case(
            "latency 40 ms",
            Hidden {
                latency_s: 0.04,
                ..h()
            },
            &["latency"],
        ),
        case(
            "scan skew 2.5 ms/row",
            Hidden {
                skew_s_per_row: 0.0025,
                ..h()
            },
            &["row_scan_skew"],
        ),
        case(
            "latency 20 ms + scan skew 1.5 ms/row",
            Hidden {
                latency_s: 0.02,
                skew_s_per_row: 0.0015,
                ..h()
            },
            &["latency", "row_scan_skew"],
        ),
        case(
            "latency 35 ms + flips +0.5 % (small beside large)",
            Hidden {
                latency_s: 0.035,
                extra_flips: 0.005,
                ..h()
            },
            &["latency", "random_flips"],
        ),
        Case {
            expect_unexplained: true,
            ..case(
                "stuck-on taxels (not in the library)",
                Hidden {
                    stuck_on: vec![(2, 3), (15, 11), (4, 12)],
                    ..h()
                },
                &[],
            )
        },
        Case {
            reference: true,
            ..case(
                "contact spread x1.4 (vs reference)",
                Hidden { spread: 1.4, ..h() },
                &["contact_spread"],
            )
        },
        Case {
            reference: true,
            ..case("negative control (vs reference)", h(), &[])
        },
    ]
}

/// The skins of the confusion table: the two of `skins` at 100 Hz, and the two outsider
/// skins of `outsider_skins` (their own mechanics, clocks and noise: foam at 60 Hz, membrane
/// switches at 125 Hz with jittered time stamps).
const SKINS: [&str; 4] = ["hertz", "gauss", "foam", "punch"];

/// A recording of `skin` (one of [`SKINS`]) with `hidden`: the trace, the maps, the rate.
fn recording_of(
    skin: &str,
    hidden: &Hidden,
    seed: u64,
    seconds: f64,
) -> (WorldTrace, Vec<TaxelMap>, f64) {
    let outsider = match skin {
        "hertz" => None,
        "gauss" => None,
        "foam" => Some(OutsiderSkin::Foam),
        _ => Some(OutsiderSkin::Punch),
    };
    match outsider {
        None => {
            let s = if skin == "hertz" {
                Skin::hertz()
            } else {
                Skin::gauss()
            };
            let (trace, maps) = recording(&s, hidden, seed, seconds);
            (trace, maps, RATE_HZ)
        }
        Some(o) => {
            let (header, frames) = record_outsider(o, hidden, cylinder(seed), seconds, seed);
            let trace = WorldTrace::from_frames(&header, &frames).unwrap();
            (
                trace,
                frames.into_iter().map(|f| f.taxels).collect(),
                header.rate_hz,
            )
        }
    }
}

/// One case of the table on `skin`: (diagnosis, seconds it took).
fn run_case(skin: &str, c: &Case, seed: u64, seconds: f64) -> (Diagnosis, f64) {
    let config = config(seed);
    let (trace, maps, rate) = recording_of(skin, &c.hidden, seed, seconds);
    let started = std::time::Instant::now();
    let d = if c.reference {
        let (rt, rm, _) = recording_of(skin, &Hidden::none(), seed + 1000, seconds);
        let cal = calibrate(
            &rt,
            &rm,
            1.0,
            &SensorModel::baseline(),
            &CalibrationConfig::default(),
        )
        .unwrap();
        let config = DiagnosisConfig {
            calibrate: false,
            refit_threshold: true,
            ..config
        };
        diagnose(&trace, &maps, rate, &cal.model, &config).unwrap()
    } else {
        diagnose(&trace, &maps, rate, &SensorModel::baseline(), &config).unwrap()
    };
    (d, started.elapsed().as_secs_f64())
}

#[test]
#[ignore = "about an hour on 2 cores; the closing note's confusion table"]
fn confusion_table() {
    let mut right = 0;
    let mut total = 0;
    println!(
        "| skin | hidden | named (parameters) | close alternatives | detectable beside it (noise alone) | unexplained | calibration (footprint x, y; threshold) | held-out gap: nominal -> calibrated -> final (noise + model-form floor) | s | right |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    // `CASE=<part of a case's name>[|<another>...]` and `SKIN=hertz|gauss|foam|punch` run a
    // part of the table.
    let only = std::env::var("CASE").ok();
    let only_skin = std::env::var("SKIN").ok();
    for (skin_index, skin_name) in SKINS.iter().enumerate() {
        if only_skin
            .as_ref()
            .is_some_and(|s| !s.split('|').any(|s| s == *skin_name))
        {
            continue;
        }
        for (i, c) in cases().into_iter().enumerate() {
            if only
                .as_ref()
                .is_some_and(|o| !o.split('|').any(|o| c.name.contains(o)))
            {
                continue;
            }
            let seed = 100 + i as u64 + 50 * skin_index as u64;
            let (d, secs) = run_case(skin_name, &c, seed, 20.0);
            // Out of the library: unexplained, and whatever stays in the model only a partial
            // explanation (never claimed as the cause).
            let ok = if c.expect_unexplained {
                d.unexplained
                    && d.effects
                        .iter()
                        .all(|e| d.partial.iter().any(|p| p.effect == *e))
            } else {
                names(&d) == c.expect && !d.unexplained
            };
            total += 1;
            right += usize::from(ok);
            let params: Vec<String> = d.effects.iter().map(SensorEffect::to_string).collect();
            let alternatives: Vec<String> = d
                .alternatives
                .iter()
                .map(|a| {
                    format!(
                        "{} ({:.2} %)",
                        a.effects
                            .iter()
                            .map(SensorEffect::to_string)
                            .collect::<Vec<_>>()
                            .join(" + "),
                        100.0 * a.holdout_gap
                    )
                })
                .collect();
            let limits: Vec<String> = d.detection_limits.iter().map(|l| l.to_string()).collect();
            let cal = d.calibration.as_ref().map_or("reference".to_string(), |c| {
                format!(
                    "{:.2}, {:.2}; {:.2}{}",
                    c.footprint_scale[0],
                    c.footprint_scale[1],
                    c.threshold_scale,
                    if c.rejected_gap.is_some() {
                        " (first fit rejected)"
                    } else {
                        ""
                    }
                )
            });
            let gap_cal = d
                .calibration
                .as_ref()
                .map_or(f64::NAN, |c| c.gap_calibrated);
            println!(
                "| {skin_name} | {} | {} | {} | {} | {} | {cal} | {:.2} -> {:.2} -> {:.2} % ({:.2} + {:.2}) | {secs:.0} | {} |",
                c.name,
                if params.is_empty() {
                    "-".to_string()
                } else {
                    params.join(", ")
                },
                if alternatives.is_empty() {
                    "-".to_string()
                } else {
                    alternatives.join("; ")
                },
                limits.join("; "),
                d.unexplained,
                100.0 * d.gap_before,
                100.0 * gap_cal,
                100.0 * d.gap_after,
                100.0 * d.noise_floor,
                100.0 * d.model_form_floor,
                if ok { "yes" } else { "NO" }
            );
            if !ok || std::env::var("VERBOSE").is_ok() {
                println!("    {}", d.verdict);
                let r = &d.residual_after;
                println!(
                    "    residual: off-edge {:.4} over {:.0} readings (flip rate {:.4}), dispersion z {:.1}, persistence z {:.1}, edge slow {:.4} fast {:.4}",
                    r.off_edge_rate,
                    r.off_edge_readings,
                    d.model.flip_rate,
                    r.taxel_dispersion_z,
                    r.persistence_z,
                    r.edge_rate_slow,
                    r.edge_rate_fast
                );
                for s in &d.steps {
                    println!(
                        "    step {}: LR {:.1} (critical {:.1}), held-out {:.3} -> {:.3} %",
                        serde_json::to_string(&s.effect).unwrap_or_default(),
                        s.lr,
                        s.critical_lr,
                        100.0 * s.holdout_gap_before,
                        100.0 * s.holdout_gap_after
                    );
                }
            }
        }
    }
    println!("right: {right} of {total}");
    assert_eq!(right, total);
}
