//! MCAP recordings of a run, and reading them back as the recording format.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use foxglove::{Context, McapCompression, McapWriteOptions, McapWriterHandle};
use locotouch_env::recording::{RecordedFrame, RecordingHeader, RecordingReader};
use locotouch_go1::{Fault, Mode};
use serde::{Deserialize, Serialize};

use crate::channels::{EventLevel, RunChannels, Sample, topics};
use crate::error::{Result, VizError};

/// How an MCAP recording is written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct McapConfig {
    /// Chunk compression. Default [`Compression::Lz4`].
    pub compression: Compression,
    /// Uncompressed size of a chunk, bytes (a chunk is compressed when it fills, on the
    /// writing thread). Default 256 KiB: some 15 ms of LZ4 on a slow core.
    pub chunk_size_bytes: u64,
    /// The scene's primitives are sent again this often, s, so that a reader that seeks finds
    /// them near. Default 1.
    pub scene_period_s: f64,
    /// Nanoseconds since the Unix epoch of the run's t = 0 (`None`: when the file is created).
    pub start_unix_ns: Option<u64>,
}

impl Default for McapConfig {
    fn default() -> Self {
        Self {
            compression: Compression::Lz4,
            chunk_size_bytes: 256 * 1024,
            scene_period_s: 1.0,
            start_unix_ns: None,
        }
    }
}

/// The MCAP chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Compression {
    /// None: the largest files, no compression work on the writing thread.
    None,
    /// LZ4 frames (what Foxglove, PlotJuggler and the mcap readers decode).
    Lz4,
}

pub(crate) fn now_unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Writes a run as MCAP: the recording format's header and frames (channels
/// `/locotouch/header`, `/locotouch/frame`, so [`read_mcap_recording`] gives the same frames
/// back), and the same data under Foxglove's well-known schemas for the app's panels (see
/// [`crate::topics`]).
pub struct McapRecorder {
    _ctx: Arc<Context>,
    writer: Option<McapWriterHandle<BufWriter<File>>>,
    channels: RunChannels,
    path: PathBuf,
    frames: u64,
    pub(crate) odometry: crate::scene::LegOdometry,
}

impl McapRecorder {
    /// Creates `path` (an existing file is an error: nothing is overwritten) for a recording
    /// with `header`.
    pub fn create(path: &Path, header: &RecordingHeader, config: &McapConfig) -> Result<Self> {
        if !(config.scene_period_s > 0.0 && config.scene_period_s.is_finite()) {
            return Err(VizError::Config {
                what: "scene_period_s",
                reason: format!("{} must be positive", config.scene_period_s),
            });
        }
        if config.chunk_size_bytes == 0 {
            return Err(VizError::Config {
                what: "chunk_size_bytes",
                reason: "must be positive".into(),
            });
        }
        let ctx = Context::new();
        let options = McapWriteOptions::new()
            .compression(match config.compression {
                Compression::None => None,
                Compression::Lz4 => Some(McapCompression::Lz4),
            })
            .chunk_size(Some(config.chunk_size_bytes))
            .library(format!("locotouch-foxglove {}", env!("CARGO_PKG_VERSION")));
        let writer = ctx
            .mcap_writer_with_options(options)
            .create_new_buffered_file(path)
            .map_err(|e| VizError::Foxglove {
                context: format!("creating {}", path.display()),
                message: e.to_string(),
            })?;
        let t0 = config.start_unix_ns.unwrap_or_else(now_unix_ns);
        let channels = RunChannels::new(&ctx, header, t0, config.scene_period_s)?;
        Ok(Self {
            _ctx: ctx,
            writer: Some(writer),
            channels,
            path: path.to_path_buf(),
            frames: 0,
            odometry: crate::scene::LegOdometry::new(),
        })
    }

    /// Writes one instant of the run.
    pub fn write(&mut self, sample: &Sample) {
        self.channels.log(sample);
        if sample.recording_frame {
            self.frames += 1;
        }
    }

    /// Writes a frame with nothing else (a recording converted from JSON Lines).
    pub fn write_frame(&mut self, frame: &RecordedFrame) {
        self.write(&Sample::frame(frame));
    }

    /// A mode change at `t_s` (on `/supervisor/mode` and `/events`).
    pub fn mode(&mut self, t_s: f64, mode: Mode, fault: Option<Fault>) {
        self.channels.log_mode(t_s, mode, fault);
    }

    /// A line on `/events` at `t_s`.
    pub fn log_event(&mut self, t_s: f64, level: EventLevel, message: &str) {
        self.channels.log_event(t_s, level, message);
    }

    /// Recording frames written so far (instants outside the policy not counted).
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Finishes the file (its summary and index) and returns its path.
    pub fn finish(mut self) -> Result<PathBuf> {
        self.close()?;
        Ok(self.path.clone())
    }

    fn close(&mut self) -> Result<()> {
        if let Some(w) = self.writer.take() {
            w.close().map_err(|e| VizError::Foxglove {
                context: format!("finishing {}", self.path.display()),
                message: e.to_string(),
            })?;
        }
        Ok(())
    }
}

impl Drop for McapRecorder {
    fn drop(&mut self) {
        // A recorder dropped without `finish` (a panic unwinding) still ends a valid file.
        let _ = self.close();
    }
}

/// Reads the recording held in an MCAP file written by [`McapRecorder`]: its header and every
/// frame, exactly as the JSON Lines container of the same run holds them (the same parser,
/// the same checks: a malformed frame is an error naming its message number and field).
pub fn read_mcap_recording(path: &Path) -> Result<(RecordingHeader, Vec<RecordedFrame>)> {
    let bytes = std::fs::read(path).map_err(|source| VizError::Io {
        context: "reading",
        path: path.to_path_buf(),
        source,
    })?;
    let mcap_err = |message: String| VizError::Mcap {
        path: path.to_path_buf(),
        message,
    };
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| mcap_err(e.to_string()))?;
    let mut header: Option<String> = None;
    let mut text = String::new();
    for message in stream {
        let message = message.map_err(|e| mcap_err(e.to_string()))?;
        let topic = message.channel.topic.as_str();
        if topic != topics::RECORDING_HEADER && topic != topics::RECORDING_FRAME {
            continue;
        }
        let line = std::str::from_utf8(&message.data)
            .map_err(|e| mcap_err(format!("a message on {topic} is not UTF-8: {e}")))?;
        if line.contains('\n') {
            return Err(mcap_err(format!("a message on {topic} spans lines")));
        }
        if topic == topics::RECORDING_HEADER {
            if header.is_none() {
                header = Some(line.to_string());
            }
        } else {
            text.push_str(line);
            text.push('\n');
        }
    }
    let header = header.ok_or_else(|| {
        mcap_err(format!(
            "no {} channel: not a locotouch recording (write one with McapRecorder)",
            topics::RECORDING_HEADER
        ))
    })?;
    let all = format!("{header}\n{text}");
    let reader = RecordingReader::new(std::io::Cursor::new(all.as_bytes()))?;
    let head = reader.header().clone();
    let frames = reader.collect::<std::result::Result<Vec<_>, _>>()?;
    Ok((head, frames))
}
