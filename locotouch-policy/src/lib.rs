//! # locotouch-policy
//!
//! Learning without Python: MLP and Conv-GRU networks in pure Rust with hand-written backward
//! passes (faer for the matrix products), Adam / AdamW, PPO as rsl_rl runs it, BC + DAgger for
//! the tactile student, safetensors checkpoints, and a runner that logs every iteration.
//! It knows nothing of physics: environments plug in through the small [`VecEnv`] trait.
//!
//! ## Quick start
//!
//! ```
//! use locotouch_policy::{ActorCritic, ActorCriticConfig, Threads};
//!
//! # fn main() -> Result<(), locotouch_policy::PolicyError> {
//! // The LocoTouch teacher: 348 inputs, [512, 256, 128] ELU, 12 actions.
//! let mut teacher = ActorCritic::new(ActorCriticConfig::default())?;
//! let obs = vec![0.1f32; 348];
//! let mut action = vec![0.0f32; 12];
//! teacher.act_inference(&obs, 1, &mut action, Threads::Single.par())?;
//! assert!(action.iter().all(|a| a.is_finite()));
//! # Ok(())
//! # }
//! ```

#![cfg_attr(docsrs, feature(doc_cfg))]

mod actor_critic;
pub mod checkpoint;
mod dagger;
mod data_parallel;
mod distributions;
mod env;
mod error;
mod layers;
mod mlp;
mod optim;
mod pair;
mod param;
#[cfg(feature = "plot")]
pub mod plot;
pub mod ppo;
mod runner;
mod student;
mod symmetry;
mod tensor;

pub use actor_critic::{ActorCritic, ActorCriticConfig};
pub use dagger::{
    Collection, CueMemoryTask, CueOracle, Dagger, DaggerCollector, DaggerConfig, DaggerStats,
    DistillEnv, DistillObs, Episode, EpisodeBatch, PackedTactile, TactileFrames, Teacher,
    masked_mse,
};
pub use data_parallel::{SEQUENCES_PER_BLOCK, SequenceBlocks};
pub use distributions::{GaussianHead, kl_divergence, standard_normal};
pub use env::{Pendulum, StepBuffers, VecEnv};
pub use error::{PolicyError, Result};
pub use layers::{
    Activation, Conv2d, Gru, GruScratch, GruSequenceScratch, GruStepCache, Linear, MaxPool2d,
};
pub use mlp::{Mlp, MlpCache};
pub use optim::{Adam, AdamConfig};
pub use param::{Module, Param};
pub use ppo::{LrSchedule, Ppo, PpoConfig, Rollout, UpdateStats, update_rng};
pub use runner::{
    Algorithm, DaggerTrainer, EpisodeWindow, Iteration, IterationLog, PpoRunner, PpoTrainer,
    RolloutCollector, Runner, RunnerConfig, check_widths, dagger_figures, iteration_seed,
    ppo_figures, read_csv, worker_seed, write_csv,
};
pub use student::{Memory, Student, StudentCache, StudentConfig, StudentRuntime};
pub use symmetry::{Mirror, SignedPermutation, SymmetryConfig};
pub use tensor::{Par, Threads, gemm};

/// The README's examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
