//! # locotouch-env
//!
//! The LocoTouch transport task. The task definition is what simulation and the robot share, so
//! that they cannot drift apart: the joint order and [`ActionMap`], the observation groups
//! ([`ObservationBuilder`]: term-major history, noise, scales, the masked object state), the
//! recording format ([`recording`], version 1), the reward terms with the authors' weight table
//! ([`rewards`]) and the command curriculum ([`commands`]).
//!
//! With the default feature `sim`: the rapier world ([`world`]: the Go1 loaded from an MJCF
//! file through `rapier3d-mjcf`, its back cover and 221-taxel skin fed by the engine's contact
//! forces, explicit PD torques), the task around one robot (`TransportEnv`: commands,
//! observations, tactile signal chain, every reward term, terminations, domain randomisation,
//! pushes) and `BatchEnv`, which steps many with rayon, bit-identically for any thread count.
//!
//! With the feature `policy`: training with locotouch-policy ([`training`]: PPO's `TrainEnv`,
//! the paper's success protocol `evaluate`, warm starts) and distillation of the tactile student
//! ([`distill`]: DAgger's `DistillBatch` on the authors' distillation environment, the student
//! in the protocol).
//!
//! ```no_run
//! # #[cfg(feature = "sim")]
//! # fn main() -> Result<(), locotouch_env::EnvError> {
//! use locotouch_env::{BatchEnv, EnvConfig};
//! let mut batch = BatchEnv::new(EnvConfig::default(), 8, 42)?;
//! let mut out = batch.new_step();
//! batch.step(&vec![0.0; 8 * 12], &mut out)?; // rewards, terms, terminated / truncated, obs
//! assert_eq!(batch.actor_dim(), 348); // the paper's "340": 270 proprio + 78 object state
//! # Ok(())
//! # }
//! # #[cfg(not(feature = "sim"))]
//! # fn main() {}
//! ```
//!
//! ## Quick start
//!
//! ```
//! use locotouch_env::{ActionMap, ObservationBuilder, ObservationConfig, ProprioFrame};
//!
//! # fn main() -> Result<(), locotouch_env::EnvError> {
//! let mut obs = ObservationBuilder::new(ObservationConfig::default(), 42)?;
//! let frame = ProprioFrame { projected_gravity_in_base: [0.0, 0.0, -1.0], ..Default::default() };
//! obs.reset(&frame, None); // before the object's first contact: masked object state
//! let mut teacher_input = vec![0.0f32; obs.teacher_dim()];
//! obs.write_teacher(&mut teacher_input)?;
//! assert_eq!(teacher_input.len(), 348);
//!
//! let (mut scaled, mut targets) = ([0.0f32; 12], [0.0f32; 12]);
//! ActionMap::default().apply(&[0.0; 12], &mut scaled, &mut targets)?;
//! assert_eq!(&targets[0..3], &[-0.1, 0.9, -1.8]); // FR hip, thigh, calf: the default pose
//! # Ok(())
//! # }
//! ```

#![cfg_attr(docsrs, feature(doc_cfg))]

mod action;
#[cfg(feature = "sim")]
mod batch;
pub mod commands;
#[cfg(feature = "policy")]
pub mod distill;
#[cfg(feature = "sim")]
pub mod env;
mod error;
mod observation;
pub mod recording;
pub mod rewards;
#[cfg(feature = "policy")]
pub mod training;
#[cfg(feature = "sim")]
pub mod world;

pub use action::{ActionMap, Joint, NUM_JOINTS, default_joint_pos, joint_index, sdk_target_limits};
#[cfg(feature = "sim")]
pub use batch::{BatchEnv, BatchStep, EpisodeEnd, StepOut};
#[cfg(feature = "sim")]
pub use env::{
    EnvConfig, ObjectDistribution, ObjectKind, ObservationSet, PRIVILEGED_CRITIC_DIM,
    SensorDefects, SkinContact, StepInfo, Task, Termination, TransportEnv,
};
pub use error::{EnvError, Result};
pub use observation::{
    OBJECT_FRAME, ObjectFrame, ObservationBuilder, ObservationConfig, PROPRIO_FRAME, PROPRIO_TERMS,
    ProprioFrame,
};

/// The README's examples, compiled and run as doctests (they use every feature).
#[cfg(all(doctest, feature = "policy"))]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
