//! The live view: the recording's channels over the Foxglove WebSocket protocol.
//!
//! The server runs on a tokio runtime of its own (one worker thread by default); the run's
//! thread only encodes a message and offers it to each subscribed client's bounded queue
//! (the SDK drops a slow client's oldest message rather than wait). Samples are throttled to
//! [`LiveConfig::rate_hz`] and skipped entirely while no viewer is subscribed.

use std::sync::Arc;

use foxglove::{Context, WebSocketServer, WebSocketServerHandle};
use locotouch_env::recording::RecordingHeader;
use locotouch_go1::{Fault, Mode};
use serde::{Deserialize, Serialize};

use crate::channels::{EventLevel, RunChannels, Sample};
use crate::error::{Result, VizError};
use crate::mcap_file::now_unix_ns;
use crate::scene::LegOdometry;

/// Settings of the live server.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LiveConfig {
    /// Address to listen on. Default `127.0.0.1` (this machine only; `0.0.0.0` to let another
    /// machine's Foxglove connect).
    pub host: String,
    /// TCP port. Default 8765 (Foxglove's default); 0 picks a free one ([`LiveView::port`]).
    pub port: u16,
    /// Samples sent per second at most, Hz (a 50 Hz policy's steps are thinned to this).
    /// Default 25.
    pub rate_hz: f64,
    /// Messages queued per client before the oldest is dropped. Default 1024.
    pub client_queue: usize,
    /// Worker threads of the server's runtime. Default 1.
    pub threads: usize,
    /// The scene's primitives are sent again this often, s (a viewer that connects later finds
    /// them). Default 1.
    pub scene_period_s: f64,
}

impl Default for LiveConfig {
    fn default() -> Self {
        Self {
            host: "127.0.0.1".into(),
            port: 8765,
            rate_hz: 25.0,
            client_queue: 1024,
            threads: 1,
            scene_period_s: 1.0,
        }
    }
}

/// A running live server with the run's channels.
pub struct LiveView {
    channels: RunChannels,
    server: Option<WebSocketServerHandle>,
    runtime: Option<tokio::runtime::Runtime>,
    _ctx: Arc<Context>,
    min_gap_ns: u64,
    last_sent_ns: Option<u64>,
    sent: u64,
    skipped: u64,
    odometry: LegOdometry,
}

impl LiveView {
    /// Starts the server for a run with `header` (the object and the sensor's grid).
    pub fn start(header: &RecordingHeader, config: &LiveConfig) -> Result<Self> {
        if !(config.rate_hz > 0.0 && config.rate_hz.is_finite()) {
            return Err(VizError::Config {
                what: "rate_hz",
                reason: format!("{} must be positive", config.rate_hz),
            });
        }
        if config.threads == 0 || config.client_queue == 0 {
            return Err(VizError::Config {
                what: "threads / client_queue",
                reason: "must be positive".into(),
            });
        }
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(config.threads)
            .thread_name("foxglove-live")
            .enable_all()
            .build()
            .map_err(|e| VizError::Foxglove {
                context: "starting the live server's runtime".into(),
                message: e.to_string(),
            })?;
        let ctx = Context::new();
        let server = WebSocketServer::new()
            .name("locotouch")
            .context(&ctx)
            .bind(config.host.clone(), config.port)
            .message_backlog_size(config.client_queue)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|e| VizError::Foxglove {
                context: format!("serving on {}:{}", config.host, config.port),
                message: e.to_string(),
            })?;
        let mut channels = RunChannels::new(&ctx, header, now_unix_ns(), config.scene_period_s)?;
        channels.repeat_header = true;
        Ok(Self {
            channels,
            server: Some(server),
            runtime: Some(runtime),
            _ctx: ctx,
            min_gap_ns: (1e9 / config.rate_hz) as u64,
            last_sent_ns: None,
            sent: 0,
            skipped: 0,
            odometry: LegOdometry::new(),
        })
    }

    /// The port the server listens on.
    pub fn port(&self) -> u16 {
        self.server.as_ref().map_or(0, WebSocketServerHandle::port)
    }

    /// Viewers connected now.
    pub fn clients(&self) -> usize {
        self.server
            .as_ref()
            .map_or(0, WebSocketServerHandle::client_count)
    }

    /// Samples sent to viewers so far, and samples thinned out or unseen (no viewer).
    pub fn counts(&self) -> (u64, u64) {
        (self.sent, self.skipped)
    }

    /// Offers one instant of the run: sent if a viewer is subscribed and the last one sent is
    /// at least `1 / rate_hz` older; returns whether it was sent.
    pub fn offer(&mut self, sample: &Sample) -> bool {
        let t = self.channels.at(sample.frame.t_s);
        let due = self
            .last_sent_ns
            .is_none_or(|l| t >= l.saturating_add(self.min_gap_ns) || t < l);
        if !due || !self.channels.has_sinks() {
            self.skipped += 1;
            return false;
        }
        self.channels.log(sample);
        self.last_sent_ns = Some(t);
        self.sent += 1;
        true
    }

    /// A mode change (always sent: events are not thinned).
    pub fn mode(&mut self, t_s: f64, mode: Mode, fault: Option<Fault>) {
        self.channels.log_mode(t_s, mode, fault);
    }

    /// A line on `/events`.
    pub fn log_event(&mut self, t_s: f64, level: EventLevel, message: &str) {
        self.channels.log_event(t_s, level, message);
    }

    /// Stops the server (the connected viewers see it close).
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_background();
        }
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.shutdown();
    }
}

crate::sink::run_sink!(LiveView, offer, |view: LiveView| {
    view.stop();
    Ok(())
});
