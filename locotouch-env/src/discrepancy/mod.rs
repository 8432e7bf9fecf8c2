//! The discrepancy workflow: compare simulated with measured data, name the missing effect,
//! add it to the model and show the gap shrink.
//!
//! The sensor tier (pure, no `sim` feature):
//! - [`SensorModel`]: the sensor model a replay renders with (the paper's baseline plus
//!   effects), a serde configuration the simulator loads;
//! - [`SensorEffect`]: the library of candidate effects, each a parametric change that composes
//!   into a [`SensorModel`], in the report's form `{"name": ..., "parameters": {...}}`;
//! - [`SensorRenderer`]: replays a recorded world trace (the object's pose in the base frame
//!   over time) through a model, noise-free or with its seeded flips;
//! - [`generate_measured`]: the test generator that writes "measured" recordings from a truth
//!   model with hidden effects;
//! - [`gap`]: the per-frame disagreement figure of the report;
//! - [`diagnose`]: model selection over the library (two-rate flip likelihood, bootstrap
//!   critical value, held-out gate, flip-rate and residual-structure checks), returning a
//!   [`Diagnosis`] with `gap_before`, `gap_after`, `noise_floor`, `effects` and `unexplained`.
//!
//!
//! The dynamics tier (feature `sim`): [`DynamicsModel`] and [`DynamicsEffect`]
//! (`actuator_latency`, `foot_compliance`, `foot_friction`, `base_mass`), [`generate_dynamics`]
//! and [`diagnose_dynamics`] (short rollouts of the rapier world from recorded states).
//!
//! ```
//! use locotouch_env::discrepancy::{
//!     diagnose, generate_measured, scripted_trace, DiagnosisConfig, SensorEffect, SensorModel,
//! };
//! use locotouch_tactile::ObjectShape;
//!
//! let shape = ObjectShape::Cylinder { radius_m: 0.05, length_m: 0.3 };
//! let trace = scripted_trace(shape, 1.0, 4.0, 100.0, 1)?;
//! // A "measured" recording whose row 9 is dead; the diagnosis sees only the maps.
//! let truth = SensorModel::baseline().with(&SensorEffect::DeadRow { row: 9 });
//! let maps: Vec<_> = generate_measured(&truth, &trace, 2)?
//!     .into_iter()
//!     .map(|f| f.taxels)
//!     .collect();
//! let config = DiagnosisConfig { bootstrap: 10, ..DiagnosisConfig::default() };
//! let d = diagnose(&trace, &maps, 100.0, &SensorModel::baseline(), &config)?;
//! assert_eq!(d.effects, [SensorEffect::DeadRow { row: 9 }]);
//! assert!(!d.unexplained);
//! # Ok::<(), locotouch_env::EnvError>(())
//! ```

mod diagnose;
#[cfg(feature = "sim")]
mod dynamics;
mod fit;
mod sensor;

pub use diagnose::{Diagnosis, DiagnosisConfig, EffectKind, Rejected, Residual, Step, diagnose};
#[cfg(feature = "sim")]
pub use dynamics::{
    DynamicsDiagnosis, DynamicsDiagnosisConfig, DynamicsEffect, DynamicsModel, diagnose_dynamics,
    generate_dynamics,
};
pub use fit::Agreement;

pub(crate) use sensor::add_crosstalk;
pub use sensor::{
    SensorEffect, SensorModel, SensorRenderer, WorldTrace, gap, generate_measured, scripted_trace,
};
