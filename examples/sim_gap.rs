//! Finds where simulation and measurement disagree on a recording, names the missing sensor
//! effects, adds them to the model and shows the gap shrink on held-out data.
//!
//! ```sh
//! # Make a "measured" recording with a hidden effect (or bring a real one):
//! cargo run --release --example sim_gap -- --generate rec.jsonl \
//!     --hide '{"name":"latency","parameters":{"seconds":0.03}}'
//! # Diagnose it:
//! cargo run --release --example sim_gap -- --measured rec.jsonl --report out.json
//! ```
//!
//! The diagnosis first calibrates the skin (footprint and threshold fitted to the recording,
//! reported apart from the effects; `--calibrate-on HEALTHY.jsonl` calibrates on another
//! recording of the same skin instead, so that a changed footprint is an effect; the threshold,
//! a readout gain that drifts between sessions, is still refitted to the recording and
//! reported).
//!
//! Prints the diagnosis, writes `OUT.json` (`gap_before`, `gap_after`, `noise_floor`,
//! `model_form_floor`, `calibration`, `effects`, `dropped`,
//! `unexplained`, the fitted `model`, every step, rejected and partial candidates, the
//! residuals; and, when every frame carries the dynamics fields `q`, `dq`, `q_target`,
//! `gravity`, `base_lin_vel`, `base_ang_vel`, `foot_contact`, a `dynamics` section from short
//! rollouts of the rapier world), `<stem>_env_config.json` (the fitted sensor model loaded into a
//! `TransportEnv` configuration) and two figures beside it: `<stem>_residuals.png` (per-taxel disagreement before
//! and after) and `<stem>_gap.png` (the held-out gap after each added effect, with the noise
//! floor).

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::{Path, PathBuf};

use clap::Parser;
use locotouch_discrepancy::{
    DiagnosisConfig, DynamicsDiagnosisConfig, DynamicsEffect, DynamicsModel, EffectKind, Progress,
    SensorEffect, SensorModel, WorldTrace, calibrate, diagnose_dynamics, diagnose_with_progress,
    dynamics_reference, generate_dynamics, generate_measured, scripted_trace,
};
use locotouch_env::recording::{RecordedFrame, RecordingHeader, RecordingReader, RecordingWriter};
use locotouch_tactile::ObjectShape;

#[derive(Parser, Debug)]
#[command(about = "Diagnose the gap between simulated and measured tactile maps")]
struct Args {
    /// The measured recording (recording format v1: JSON Lines, or MCAP for a `.mcap` path).
    #[arg(long)]
    measured: Option<PathBuf>,
    /// Where to write the JSON report (figures go beside it).
    #[arg(long, default_value = "sim_gap_report.json")]
    report: PathBuf,
    /// Instead of diagnosing: write a synthetic "measured" recording here.
    #[arg(long)]
    generate: Option<PathBuf>,
    /// Effects hidden in the generated recording, each as JSON
    /// (`{"name":"dead_row","parameters":{"row":7}}`); repeatable.
    #[arg(long)]
    hide: Vec<String>,
    /// Dynamics effects hidden in a generated recording of the simulated Go1 stepping in place
    /// (`{"name":"actuator_latency","parameters":{"seconds":0.02}}`); repeatable. With any, the
    /// recording comes from the rapier world and carries the dynamics fields.
    #[arg(long)]
    hide_dynamics: Vec<String>,
    /// Length of the generated recording, s.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Seed of the generator and of the diagnosis' bootstrap.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Bootstrap replicates of the critical value.
    #[arg(long, default_value_t = 60)]
    bootstrap: usize,
    /// Leave these effect kinds out of the library (snake_case names); repeatable.
    #[arg(long)]
    exclude: Vec<String>,
    /// Calibrate the skin on this healthy recording of it first, then diagnose `--measured`
    /// against that calibration: a footprint that differs is then an effect
    /// (`contact_spread`); the threshold is refitted to `--measured` and reported with the
    /// calibration. Without it, the diagnosis calibrates on the measured recording itself and
    /// reports the calibration apart.
    #[arg(long)]
    calibrate_on: Option<PathBuf>,
    /// A healthy recording of the same robot with the dynamics fields, moving as `--measured`
    /// does: the dynamics tier calibrates the feet on it and measures its model-form floor
    /// (what another engine's or the real robot's contacts leave), then diagnoses `--measured`
    /// against both. Without it the model-form floor is unknown and an engine difference
    /// counts as unexplained.
    #[arg(long)]
    dynamics_reference: Option<PathBuf>,
}

/// A recording in either container: MCAP (`.mcap`, as `deploy` and `sim_go1` write it) or
/// the JSON Lines form.
fn read(path: &Path) -> Result<(RecordingHeader, Vec<RecordedFrame>), Box<dyn std::error::Error>> {
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
    {
        return Ok(locotouch_foxglove::read_mcap_recording(path)?);
    }
    let reader = RecordingReader::new(BufReader::new(
        File::open(path).map_err(|e| format!("{}: {e}", path.display()))?,
    ))?;
    let head = reader.header().clone();
    let mut frames = Vec::new();
    for f in reader {
        frames.push(f?);
    }
    Ok((head, frames))
}

fn header(shape: ObjectShape, mass_kg: f64, rate_hz: f64) -> RecordingHeader {
    RecordingHeader {
        sensor: "go1_back_17x13".into(),
        object: shape,
        mass_kg,
        rate_hz,
    }
}

fn generate(args: &Args, path: &Path) -> Result<(), Box<dyn std::error::Error>> {
    if !args.hide_dynamics.is_empty() {
        let mut truth = DynamicsModel::default();
        for h in &args.hide_dynamics {
            let e: DynamicsEffect =
                serde_json::from_str(h).map_err(|e| format!("--hide-dynamics {h}: {e}"))?;
            truth = truth.with(&e);
        }
        let (head, frames) = generate_dynamics(&truth, args.seconds, args.seed)?;
        let mut w = RecordingWriter::new(BufWriter::new(File::create(path)?), &head)?;
        for f in &frames {
            w.write(f)?;
        }
        w.finish()?;
        println!(
            "wrote {} frames of the simulated Go1 to {} with {} hidden dynamics effect(s)",
            frames.len(),
            path.display(),
            args.hide_dynamics.len()
        );
        return Ok(());
    }
    let mut truth = SensorModel::baseline();
    for h in &args.hide {
        let e: SensorEffect = serde_json::from_str(h).map_err(|e| format!("--hide {h}: {e}"))?;
        truth = truth.with(&e);
    }
    let shape = ObjectShape::Cylinder {
        radius_m: 0.05,
        length_m: 0.30,
    };
    let rate_hz = 100.0;
    let trace = scripted_trace(shape, 1.0, args.seconds, rate_hz, args.seed)?;
    let frames = generate_measured(&truth, &trace, args.seed ^ 0x5eed)?;
    let mut w = RecordingWriter::new(
        BufWriter::new(File::create(path)?),
        &header(shape, 1.0, rate_hz),
    )?;
    for f in &frames {
        w.write(f)?;
    }
    w.finish()?;
    println!(
        "wrote {} frames ({:.1} s) to {} with {} hidden effect(s)",
        frames.len(),
        args.seconds,
        path.display(),
        args.hide.len()
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    if let Some(path) = &args.generate {
        return generate(&args, path);
    }
    let measured = args
        .measured
        .as_ref()
        .ok_or("give --measured REC.jsonl (or --generate PATH to make one)")?;
    let (head, frames) = read(measured)?;
    let has_dynamics = frames.iter().all(|f| {
        f.q.is_some()
            && f.dq.is_some()
            && f.q_target.is_some()
            && f.gravity.is_some()
            && f.base_ang_vel.is_some()
            && f.foot_contact.is_some()
    });
    let dynamics = if has_dynamics {
        let mut config = DynamicsDiagnosisConfig {
            seed: args.seed,
            ..DynamicsDiagnosisConfig::default()
        };
        if let Some(path) = &args.dynamics_reference {
            let (h, f) = read(path)?;
            let model = DynamicsModel::default().with_recorded_object(&h);
            let r = dynamics_reference(&f, &model, &config)?;
            let named: Vec<String> = r
                .effects
                .iter()
                .map(|e| serde_json::to_string(e).unwrap_or_default())
                .collect();
            println!(
                "dynamics reference {}: foot friction {:.1}, effects [{}], held-out gap {:.4} = \
                 noise floor {:.4} + model-form floor {:.4}",
                path.display(),
                r.model.foot_friction,
                named.join(", "),
                r.gap,
                r.noise_floor,
                r.model_form_floor
            );
            config.reference = Some(r);
        }
        let model = DynamicsModel::default().with_recorded_object(&head);
        let d = diagnose_dynamics(&frames, &model, &config)?;
        Some(d)
    } else {
        None
    };
    let trace = WorldTrace::from_frames(&head, &frames)?;
    let maps: Vec<_> = frames.into_iter().map(|f| f.taxels).collect();
    let library: Vec<EffectKind> = EffectKind::ALL
        .into_iter()
        .filter(|k| {
            let name = serde_json::to_string(k).unwrap_or_default();
            !args.exclude.iter().any(|x| name.trim_matches('"') == x)
        })
        .collect();
    let mut config = DiagnosisConfig {
        library,
        bootstrap: args.bootstrap,
        seed: args.seed,
        ..DiagnosisConfig::default()
    };
    let baseline = match &args.calibrate_on {
        Some(path) => {
            let (h, f) = read(path)?;
            let ref_trace = WorldTrace::from_frames(&h, &f)?;
            let ref_maps: Vec<_> = f.into_iter().map(|f| f.taxels).collect();
            let cal = calibrate(
                &ref_trace,
                &ref_maps,
                config.block_s,
                &SensorModel::baseline(),
                &config.calibration,
            )?;
            println!(
                "calibrated on {}: footprint {:.2} x {:.2} of the nominal, threshold {:.2} x, \
                 the skin's own delay {:.1} ms (held-out {:.2} % -> {:.2} %)",
                path.display(),
                cal.footprint_scale[0],
                cal.footprint_scale[1],
                cal.threshold_scale,
                1e3 * cal.model.latency_s,
                100.0 * cal.gap_nominal,
                100.0 * cal.gap_calibrated
            );
            // The reference pins the footprint; the threshold (a readout gain that drifts
            // between sessions) is refitted to this recording and reported.
            config.calibrate = false;
            config.refit_threshold = true;
            cal.model
        }
        None => SensorModel::baseline(),
    };
    // A progress bar over the diagnosis's stages (calibration, each step of the search, the
    // timing effects, the final model, the residual).
    let started = std::time::Instant::now();
    let bar = indicatif::ProgressBar::new(1);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed:>4} [{bar:30}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let d = diagnose_with_progress(
        &trace,
        &maps,
        head.rate_hz,
        &baseline,
        &config,
        &|p: Progress| {
            bar.set_length(p.total as u64);
            bar.set_position(p.done as u64);
            bar.set_message(p.stage);
        },
    )?;
    bar.finish_and_clear();
    println!(
        "diagnosed {} frames in {:.1} s",
        maps.len(),
        started.elapsed().as_secs_f64()
    );

    println!("{}\n", d.verdict);
    println!(
        "{:<16} {:>10} {:>10} {:>12} {:>12}",
        "step", "LR", "critical", "gap before", "gap after"
    );
    for s in &d.steps {
        println!(
            "{:<16} {:>10.1} {:>10.1} {:>11.3}% {:>11.3}%",
            s.effect.name(),
            s.lr,
            s.critical_lr,
            100.0 * s.holdout_gap_before,
            100.0 * s.holdout_gap_after
        );
    }
    for r in d.rejected.iter().take(3) {
        println!(
            "  not added: {} (LR {:.1}): {}",
            r.effect.name(),
            r.lr,
            r.reason
        );
    }
    let rows = d.residual_after.per_row.len();
    let cols = d.residual_after.per_column.len();
    println!("\nresidual by row (final model, % disagreeing):");
    for (i, r) in d.residual_after.per_row.iter().enumerate() {
        println!(
            "  row {:>2} {:>6.2} {}",
            i + 1,
            100.0 * r,
            "#".repeat((r * 2000.0).round().min(60.0) as usize)
        );
    }
    println!(
        "\ngap_before {:.4}  gap_after {:.4}  noise_floor {:.4}  model_form_floor {:.4}  \
         unexplained {}",
        d.gap_before, d.gap_after, d.noise_floor, d.model_form_floor, d.unexplained
    );

    if let Some(dy) = &dynamics {
        println!("\ndynamics tier: {}", dy.verdict);
    }
    let mut report = serde_json::to_value(&d)?;
    if let (Some(dy), Some(obj)) = (&dynamics, report.as_object_mut()) {
        obj.insert("dynamics".into(), serde_json::to_value(dy)?);
    }
    serde_json::to_writer_pretty(BufWriter::new(File::create(&args.report)?), &report)?;
    let stem = args.report.with_extension("");
    // The fitted sensor model as an environment configuration the simulator loads.
    let mut env_config = locotouch_env::EnvConfig::default();
    match d.model.apply_to(&mut env_config) {
        Ok(()) => {
            let path = PathBuf::from(format!("{}_env_config.json", stem.display()));
            serde_json::to_writer_pretty(BufWriter::new(File::create(&path)?), &env_config)?;
            println!(
                "the fitted sensor model as a TransportEnv config: {}",
                path.display()
            );
        }
        Err(e) => println!("the fitted sensor model does not fit TransportEnv's chain: {e}"),
    }
    let residuals = PathBuf::from(format!("{}_residuals.png", stem.display()));
    let shrink = PathBuf::from(format!("{}_gap.png", stem.display()));
    locotouch_examples::residual_maps(&residuals, &d, rows, cols)?;
    locotouch_examples::gap_shrink(&shrink, &d)?;
    println!(
        "wrote {}, {} and {}",
        args.report.display(),
        residuals.display(),
        shrink.display()
    );
    Ok(())
}
