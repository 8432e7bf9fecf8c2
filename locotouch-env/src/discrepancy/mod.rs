//! The discrepancy workflow: compare simulated with measured data, name the missing effect,
//! add it to the model and show the gap shrink.
//!
//! This module holds the sensor tier's model side, for now:
//! - [`SensorModel`]: the sensor model a replay renders with (the paper's baseline plus
//!   effects), a serde configuration the simulator loads;
//! - [`SensorEffect`]: the library of candidate effects, each a parametric change that composes
//!   into a [`SensorModel`], in the report's form `{"name": ..., "parameters": {...}}`;
//! - [`SensorRenderer`]: replays a recorded world trace (the object's pose in the base frame
//!   over time) through a model, noise-free or with its seeded flips;
//! - [`generate_measured`]: the test generator that writes "measured" recordings from a truth
//!   model with hidden effects;
//! - [`gap`]: the per-frame disagreement figure of the report.

mod fit;
mod sensor;

pub use fit::{Agreement, CandidateFit, fit_candidates, render, sensor_candidates};

pub use sensor::{
    SensorEffect, SensorModel, SensorRenderer, WorldTrace, gap, generate_measured, scripted_trace,
};
