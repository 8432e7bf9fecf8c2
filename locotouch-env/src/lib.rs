//! # locotouch-env
//!
//! The LocoTouch transport task. This part is what simulation and the robot share, so that
//! they cannot drift apart: the joint order and [`ActionMap`], the observation groups
//! ([`ObservationBuilder`]: term-major history, noise, scales, the masked object state) and
//! the recording format ([`recording`], version 1), the reward terms with the authors' weight
//! table ([`rewards`]) and the command curriculum ([`commands`]). The rapier world follows (issue 4).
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

mod action;
pub mod commands;
mod error;
mod observation;
pub mod recording;
pub mod rewards;

pub use action::{ActionMap, Joint, NUM_JOINTS, default_joint_pos, joint_index, sdk_target_limits};
pub use error::{EnvError, Result};
pub use observation::{
    OBJECT_FRAME, ObjectFrame, ObservationBuilder, ObservationConfig, PROPRIO_FRAME, PROPRIO_TERMS,
    ProprioFrame,
};
