//! # locotouch-discrepancy
//!
//! The discrepancy workflow of the LocoTouch stack: compare simulated with measured data,
//! name the missing effect, add it to the model and show the gap shrink.
//!
//! Two tiers, priced by what they need:
//! - **the sensor tier** (always; no physics engine): a tactile skin's recording (the object's
//!   pose in the base frame and the measured binary maps) replayed through the sensor model of
//!   `locotouch-tactile`;
//! - **the dynamics tier** (feature `dynamics`; pulls the rapier world of `locotouch-env`):
//!   short rollouts of the simulated Go1 from a robot recording's states.
//!
//! Both read the recording format of `locotouch-env` (`locotouch_env::recording`, JSON lines,
//! version 1), which `locotouch-go1`'s deployment writes on the real and the simulated robot.
//!
//! ## Quick start
//!
//! A "measured" recording whose row 9 is dead; the diagnosis sees only the maps:
//!
//! ```
//! use locotouch_discrepancy::{
//!     diagnose, generate_measured, scripted_trace, DiagnosisConfig, SensorEffect, SensorModel,
//! };
//! use locotouch_tactile::ObjectShape;
//!
//! let shape = ObjectShape::Cylinder { radius_m: 0.05, length_m: 0.3 };
//! let trace = scripted_trace(shape, 1.0, 4.0, 100.0, 1)?;
//! let truth = SensorModel::baseline().with(&SensorEffect::DeadRow { row: 9 });
//! let maps: Vec<_> = generate_measured(&truth, &trace, 2)?
//!     .into_iter()
//!     .map(|f| f.taxels)
//!     .collect();
//! // The recording is the renderer's own skin, so the baseline is its calibration already
//! // (on a real skin, leave `calibrate` on, or calibrate on a healthy recording first).
//! let config = DiagnosisConfig { bootstrap: 10, calibrate: false, ..DiagnosisConfig::default() };
//! let d = diagnose(&trace, &maps, 100.0, &SensorModel::baseline(), &config)?;
//! assert_eq!(d.effects, [SensorEffect::DeadRow { row: 9 }]);
//! assert!(!d.unexplained);
//! # Ok::<(), locotouch_discrepancy::DiscrepancyError>(())
//! ```
//!
//! A recording on disk (for example one `locotouch-go1` wrote) is read with
//! `locotouch_env::recording::RecordingReader`; [`WorldTrace::from_frames`] turns its frames
//! into the trace the sensor tier replays.
//!
//! ## The sensor tier
//! - [`SensorModel`]: the sensor model a replay renders with (the paper's baseline plus
//!   effects), a serde configuration the simulator loads;
//! - [`SensorEffect`]: the library of candidate effects, each a parametric change that composes
//!   into a [`SensorModel`], in the report's form `{"name": ..., "parameters": {...}}`;
//! - [`SensorRenderer`]: replays a recorded world trace (the object's pose in the base frame
//!   over time) through a model, noise-free or with its seeded flips;
//! - [`generate_measured`]: the test generator that writes "measured" recordings from a truth
//!   model with hidden effects;
//! - [`gap`]: the per-frame disagreement figure of the report;
//! - [`calibrate`]: the baseline's free parameters (footprint per axis, threshold) fitted to a
//!   skin, reported apart from the effects ([`Calibration`], with what is far from nominal);
//! - [`diagnose`]: calibration first (unless the baseline is already a calibration), then
//!   model selection over the library (two-rate flip likelihood, bootstrap critical value,
//!   held-out gate, flip-rate and residual-structure checks), returning a [`Diagnosis`] with
//!   `gap_before`, `gap_after`, `noise_floor`, `model_form_floor`, `calibration`, `effects`
//!   and `unexplained`.
//!
//! Real skins are not the model: after calibration a structured misfit remains at the
//! contact's edge (the contact mechanics differ), static and independent of the object's
//! speed. The diagnosis reports it as the model-form floor and judges structure away from the
//! edge, so "nothing missing" and "unexplained" keep their meaning on data the renderer did not
//! make. Every effect whose held-out gain holds in the final model stays in it (each is
//! removed in turn, the others refitted, and kept when the held-out gap rises beyond two
//! standard errors); "partial" describes an explanation, it never drops a component. The
//! repository's `tests` crate holds two independent skin generators with contact mechanics of
//! their own and the confusion table on them.
//!
//! ## The dynamics tier (feature `dynamics`)
//! `DynamicsModel` (the real Go1's rotor inertia included) and `DynamicsEffect`
//! (`actuator_latency`, `foot_compliance`, `foot_friction`, `base_mass`, `rotor_inertia`),
//! `generate_dynamics` and `diagnose_dynamics` (short rollouts of the rapier world from
//! recorded states; the feet's friction calibrated apart; stand-in effects left out one at a
//! time). `dynamics_reference` measures a healthy recording of the same robot (its fitted
//! model, its model-form floor: what another engine's or the real robot's contacts leave) to
//! diagnose the others against. `leg_odometry` estimates the base velocity a real Go1 does not
//! measure; the tier uses it when a recording has none. The repository's `tests` crate holds a
//! MuJoCo Go1 generator and the confusion table on it.

#![cfg_attr(docsrs, feature(doc_cfg))]

mod calibrate;
mod diagnose;
#[cfg(feature = "dynamics")]
mod dynamics;
mod error;
mod fit;
#[cfg(feature = "dynamics")]
mod odometry;
mod sensor;
mod timing;

pub use calibrate::{Calibration, CalibrationConfig, calibrate};
pub use diagnose::{
    Alternative, Confounded, Diagnosis, DiagnosisConfig, Dropped, EffectKind, Progress, Rejected,
    Residual, SensorDetectionLimit, Step, diagnose, diagnose_with_progress,
};
#[cfg(feature = "dynamics")]
pub use dynamics::{
    BaseVelocitySource, DetectionLimit, DynamicsCalibration, DynamicsDiagnosis,
    DynamicsDiagnosisConfig, DynamicsEffect, DynamicsModel, DynamicsReference, diagnose_dynamics,
    dynamics_reference, generate_dynamics,
};
pub use error::{DiscrepancyError, Result};
pub use fit::Agreement;
#[cfg(feature = "dynamics")]
pub use odometry::{LegOdometryConfig, leg_odometry};

pub use timing::{GainInterval, RowDelayProfile};

pub use sensor::{
    SensorEffect, SensorModel, SensorRenderer, WorldTrace, gap, generate_measured, scripted_trace,
};

/// The README's examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
