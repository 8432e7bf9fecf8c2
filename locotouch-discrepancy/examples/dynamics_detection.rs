//! How often the dynamics tier names a hidden effect: the detection rate over many recordings.
//!
//! The diagnosis of one recording is statistical (its noise and trajectory decide the marginal
//! cases), so a claim that an effect "is named" is a rate. This generates recordings `1..=N`
//! of the simulated Go1 stepping in place with `EFFECT` hidden (`generate_dynamics`, the
//! healthy model otherwise), diagnoses each against the healthy model with the default
//! configuration, and prints one line per recording: the effect named first and the fitted
//! parameter of the hidden effect's kind.
//!
//! `cargo run --release -p locotouch-discrepancy --features dynamics --example
//! dynamics_detection -- EFFECT [seconds] [recordings] [threads] [tolerance]` with `EFFECT` in the report's form, for example
//! `'{"name":"foot_compliance","parameters":{"early_touchdown_m":0.008}}'`; defaults 12 s,
//! 15 recordings, 2 threads, tolerance 0 (in the parameter's unit: a recording counts as
//! "within" when the hidden effect is named first and its parameter is within the tolerance).
//! The same numbers whatever the thread count (each recording is diagnosed on its own). The
//! last line is `named_first <k> of <n>, within <tolerance> <m> of <n>`.

use locotouch_discrepancy::{
    DynamicsDiagnosisConfig, DynamicsEffect, DynamicsModel, diagnose_dynamics, generate_dynamics,
};
use rayon::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let hidden: DynamicsEffect = serde_json::from_str(
        args.first()
            .ok_or("the hidden effect is missing (its JSON, as the report writes it)")?,
    )?;
    let seconds: f64 = args.get(1).map_or(Ok(12.0), |a| a.parse())?;
    let recordings: usize = args.get(2).map_or(Ok(15), |a| a.parse())?;
    let threads: usize = args.get(3).map_or(Ok(2), |a| a.parse())?;
    let tolerance: f64 = args.get(4).map_or(Ok(0.0), |a| a.parse())?;
    let truth = DynamicsModel::default().with(&hidden);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let runs = pool.install(|| {
        (1..=recordings as u64)
            .into_par_iter()
            .map(|seed| {
                let (_, frames) = generate_dynamics(&truth, seconds, seed)?;
                diagnose_dynamics(
                    &frames,
                    &DynamicsModel::default(),
                    &DynamicsDiagnosisConfig::default(),
                )
            })
            .collect::<Result<Vec<_>, _>>()
    })?;
    let (mut first, mut within) = (0, 0);
    for (i, d) in runs.iter().enumerate() {
        let named_first = d.effects.first().map(|e| e.name());
        let fitted = d.effects.iter().find(|e| e.name() == hidden.name());
        let is_first = named_first == Some(hidden.name());
        let close = fitted.is_some_and(|e| (e.parameter() - hidden.parameter()).abs() <= tolerance);
        first += usize::from(is_first);
        within += usize::from(is_first && close);
        println!(
            "recording {}: first {}, {} {}, held-out gap {:.3} -> {:.3}",
            i + 1,
            named_first.unwrap_or("nothing"),
            hidden.name(),
            fitted.map_or("not named".to_string(), |e| e.parameter().to_string()),
            d.gap_before,
            d.gap_after,
        );
    }
    println!("named_first {first} of {recordings}, within {tolerance} {within} of {recordings}");
    Ok(())
}
