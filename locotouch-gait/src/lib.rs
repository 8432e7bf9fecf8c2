//! # locotouch-gait
//!
//! The adaptive trotting gait reward of LocoTouch (CoRL 2025), as a pure library: the
//! symmetricity function [`FsymParams::f_sym`], per-foot air-time bookkeeping
//! ([`FootTimers`]), and the reward `r_gait` ([`GaitReward`], [`GaitBatch`]) with its parts
//! for logging. No physics engine: it takes foot contact flags, commands and task errors.
//!
//! ## Quick start
//!
//! ```
//! use locotouch_gait::{FsymParams, GaitConfig, GaitReward, GaitState, TaskState};
//!
//! # fn main() -> Result<(), locotouch_gait::GaitError> {
//! // f_sym: this pair swung 0.21 s last time, the other pair 0.2 s.
//! let p = FsymParams::default();
//! assert!((p.f_sym_checked(0.1, 0.21, 0.2)? - 0.4).abs() < 1e-12); // still on the ramp
//! assert!(p.f_sym_checked(0.24, 0.21, 0.2)?.abs() < 1e-12);         // zero at t_tol
//!
//! // The reward over a trot: FR+RL and FL+RR alternate every 0.2 s, physics at 200 Hz.
//! let reward = GaitReward::new(GaitConfig::default())?;
//! let mut state = GaitState::new();
//! let mut last = None;
//! for step in 0..150 {
//!     for sub in 0..4 {
//!         let t = (step * 4 + sub) as f64 * 0.005;
//!         let phase = ((t / 0.2) as usize) % 2 == 0;
//!         state.advance([phase, !phase, !phase, phase], 0.005);
//!     }
//!     last = Some(reward.evaluate(&mut state, [0.3, 0.0, 0.0], &TaskState::default()));
//! }
//! // Every foot remembers its last 0.2 s swing (to one 5 ms physics step).
//! assert!(state.memory_s().iter().all(|m| (m - 0.2).abs() <= 0.0051));
//! // Mid-trot, all four lateral pairs alternate.
//! assert_eq!(last.map(|t| t.lateral), Some(1.0));
//! # Ok(())
//! # }
//! ```
//!
//! Leg order everywhere: FR, FL, RR, RL ([`Leg`]). Times in seconds.

#![cfg_attr(docsrs, feature(doc_cfg))]

mod error;
mod fsym;
mod legs;
mod reward;
mod stats;

pub use error::{GaitError, Result};
pub use fsym::{Breakpoints, FsymParams};
pub use legs::Leg;
pub use reward::{
    FootTimers, GaitBatch, GaitConfig, GaitReward, GaitState, GaitTerms, RewardForm, Symmetry,
    TaskScore, TaskState,
};
pub use stats::{GaitRecorder, GaitStatistics, GaitSummary, PAIR_TOLERANCE_S};

/// The README's examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
