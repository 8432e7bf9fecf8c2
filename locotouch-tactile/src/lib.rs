//! # locotouch-tactile
//!
//! The LocoTouch back skin as a library: the 17 x 13 taxel layout of the Go1's back, the three
//! taxel models of the paper's fidelity experiment (`Intersect`, `Filtered`, `Expanded`),
//! physics-free replay of objects resting on the skin, the seeded signal chain (threshold
//! offsets, random flips, 40 Hz sample-and-hold, latency), the real board's serial protocol
//! with its baseline calibration, and the footprint calibration from a sliding-ball trace.
//!
//! Pure: no physics engine. The simulator (`locotouch-env`) hands contact points to
//! [`TactileModel`]; the replay here generates them from a shape, a pose and a load.
//!
//! ## Quick start
//!
//! ```
//! use locotouch_tactile::{pose_xyz_yaw, ObjectShape, ReplayConfig, Replayer, TactileModel, TaxelModel};
//!
//! # fn main() -> Result<(), locotouch_tactile::TactileError> {
//! // A 1 kg cylinder (r = 5 cm, 30 cm long) lying across the back, 1 cm ahead of centre.
//! let model = TactileModel::go1(TaxelModel::Expanded);
//! let mut replayer = Replayer::new(model, ReplayConfig::default())?;
//! let mut forces = replayer.model().zero_forces();
//! let mut map = replayer.model().zero_map();
//! let cylinder = ObjectShape::Cylinder { radius_m: 0.05, length_m: 0.30 };
//! let pose = pose_xyz_yaw(0.01, 0.0, 0.143, 0.0);
//! let info = replayer.replay_map(&cylinder, &pose, 1.0, &mut forces, &mut map)?;
//! assert!((info.load_n - 9.81).abs() < 1e-6);
//! // The contact line runs across all 13 columns, over rows 8 and 9.
//! assert_eq!(map.count_active(), 26);
//! print!("{map}"); // 17 lines of 13 characters
//! # Ok(())
//! # }
//! ```
//!
//! ## Conventions
//! Positions are in the robot base (trunk) frame, metres; forces in newtons; times in seconds.
//! Taxel (r, c) is 1-based in the public API, row 1 at the front (+x), column 1 on the robot's
//! left (+y); buffers are row-major.

#![cfg_attr(docsrs, feature(doc_cfg))]

mod calibration;
mod error;
mod layout;
mod model;
mod replay;
mod serial;
mod signal;

pub use calibration::{FootprintEstimate, SlideSample, estimate_footprint};
pub use error::{Result, TactileError};
pub use layout::{SensorLayout, TaxelForces, TaxelMap, add_crosstalk};
pub use model::{ContactPoint, ModelConfig, TactileModel, TaxelModel};
pub use nalgebra;
pub use replay::{ObjectShape, Placement, ReplayConfig, ReplayInfo, Replayer, pose_xyz_yaw};
#[cfg(feature = "serial")]
pub use serial::SerialPortTransport;
pub use serial::{
    BAUD_RATE, CalibrationConfig, Calibrator, FrameError, MemoryTransport, REQUEST_BYTE, RawFrame,
    ReaderStats, SensorReader, SerialTransport, decode_frame,
};
pub use signal::{SignalChain, SignalChainConfig};

/// The README's examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
