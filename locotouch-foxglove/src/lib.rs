//! MCAP recordings and live Foxglove views of LocoTouch runs.
//!
//! A run of the deployment, of the simulated Go1 or of an evaluation becomes a file that
//! [Foxglove](https://foxglove.dev), PlotJuggler and the `mcap` tools open: the Go1's links and
//! the carried object as 3D primitives moved by frame transforms (no URDF needed), the taxel
//! map as an image and as a grid on the robot's back, joint positions, velocities, targets and
//! torques, foot contacts, the command, the supervisor's mode and the loops' timing as
//! plottable messages, mode changes and faults as log lines ([`topics`] lists every channel
//! and its schema). The same channels can be served live over the Foxglove WebSocket protocol
//! ([`LiveView`], feature `live`).
//!
//! The file also carries the recording format of `locotouch_env::recording` (its header and
//! each frame's line, on `/locotouch/header` and `/locotouch/frame`), so the discrepancy
//! workflow reads it as it reads the JSON Lines form: [`read_mcap_recording`] gives the same
//! frames back, to the bit.
//!
//! Messages are encoded by the Foxglove SDK (protobuf, its well-known schemas) and the MCAP
//! container by its writer; the plottable extras are JSON with a JSON schema.
//!
//! ## Quick start
//!
//! ```
//! use locotouch_env::recording::{RecordedFrame, RecordingHeader};
//! use locotouch_foxglove::{McapConfig, McapRecorder, Sample, read_mcap_recording};
//! use locotouch_tactile::{ObjectShape, TaxelMap};
//!
//! let header = RecordingHeader {
//!     sensor: "go1_back_17x13".into(),
//!     object: ObjectShape::Cylinder { radius_m: 0.05, length_m: 0.3 },
//!     mass_kg: 1.0,
//!     rate_hz: 50.0,
//! };
//! let path = std::env::temp_dir().join(format!("quickstart-{}.mcap", std::process::id()));
//! # let _ = std::fs::remove_file(&path);
//! let mut rec = McapRecorder::create(&path, &header, &McapConfig::default())?;
//! for k in 0..3 {
//!     let frame = RecordedFrame {
//!         t_s: 0.02 * k as f64,
//!         object_in_base: [0.0, 0.0, 0.15, 1.0, 0.0, 0.0, 0.0],
//!         taxels: TaxelMap::zeros(17, 13),
//!         q: Some([0.1, 0.8, -1.5, -0.1, 0.8, -1.5, 0.1, 1.0, -1.5, -0.1, 1.0, -1.5]),
//!         dq: None, q_target: None, base_ang_vel: None, gravity: None,
//!         base_lin_vel: None, foot_contact: Some([true; 4]), cmd: Some([0.3, 0.0, 0.0]),
//!     };
//!     rec.write(&Sample { base_in_world: Some([0.0, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0]),
//!                         ..Sample::frame(&frame) });
//! }
//! rec.finish()?;
//! let (back, frames) = read_mcap_recording(&path)?;
//! assert_eq!(back, header);
//! assert_eq!(frames.len(), 3);
//! assert_eq!(frames[2].cmd, Some([0.3, 0.0, 0.0]));
//! # std::fs::remove_file(&path).ok();
//! # Ok::<(), locotouch_foxglove::VizError>(())
//! ```
//!
//! In the deployment, [`McapRecorder`] and [`LiveView`] are [`locotouch_go1::RunSink`]s: hand
//! one (or several, [`locotouch_go1::RunSinks`]) to `DeployParts::recorder`.
#![cfg_attr(docsrs, feature(doc_cfg))]

mod channels;
mod error;
#[cfg(feature = "live")]
mod live;
mod mcap_file;
pub mod scene;
mod sink;

pub use channels::{EventLevel, Sample, StepTiming, mode_code, topics};
pub use error::{Result, VizError};
#[cfg(feature = "live")]
pub use live::{LiveConfig, LiveView};
pub use mcap_file::{Compression, McapConfig, McapRecorder, read_mcap_recording};
