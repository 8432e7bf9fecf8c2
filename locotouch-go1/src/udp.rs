//! The low-level UDP link: LowCmd out, LowState in, with counted errors.

use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::protocol::{CrcMode, LOW_STATE_LEN, LowCmd, LowState, ProtocolError};

/// Where the robot is and how to talk to it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UdpConfig {
    /// The motion controller's address. Default `192.168.123.10:8007`.
    pub robot: SocketAddr,
    /// Local address to bind. Default `0.0.0.0:8080` (the SDK's client port).
    pub local: SocketAddr,
    /// How long one receive waits for a LowState. Default 2 ms (one 500 Hz period).
    pub recv_timeout: Duration,
    /// CRC form. Default [`CrcMode::Plain`].
    pub crc: CrcMode,
    /// Drop states whose `tick` is not newer than the last accepted one (duplicated or
    /// reordered datagrams, a frozen stream). After [`STALE_RESYNC`] older states in a row the
    /// link accepts the new sequence (a restarted controller) and counts a resync; a repeated
    /// tick is never followed. Default true.
    pub reject_stale_ticks: bool,
}

/// Consecutive stale states after which the link follows a tick sequence that went backwards.
pub const STALE_RESYNC: u32 = 50;

impl Default for UdpConfig {
    fn default() -> Self {
        Self {
            robot: SocketAddr::from(([192, 168, 123, 10], 8007)),
            local: SocketAddr::from(([0, 0, 0, 0], 8080)),
            recv_timeout: Duration::from_millis(2),
            crc: CrcMode::Plain,
            reject_stale_ticks: true,
        }
    }
}

/// Errors of the UDP link.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum LinkError {
    /// Socket set-up or I/O, with what was being done.
    #[error("{context}: {source}")]
    Io {
        /// What the link was doing.
        context: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A command could not be encoded (nothing was sent).
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
}

/// Counts of what the link has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkStats {
    /// Commands sent.
    pub sent: u64,
    /// States decoded.
    pub received: u64,
    /// Receives that timed out.
    pub timeouts: u64,
    /// Datagrams dropped for a wrong length, header or CRC.
    pub rejected: u64,
    /// Datagrams from another address than the robot's.
    pub foreign: u64,
    /// Valid states dropped because their tick was not newer (duplicated or reordered).
    pub stale: u64,
    /// Times the link followed a tick sequence that went backwards (see [`STALE_RESYNC`]).
    pub resyncs: u64,
}

/// A UDP link to the Go1's low-level controller.
#[derive(Debug)]
pub struct UdpLink {
    socket: UdpSocket,
    config: UdpConfig,
    stats: LinkStats,
    buf: Vec<u8>,
    last_tick: Option<u32>,
    stale_run: u32,
}

impl UdpLink {
    /// Binds the local address.
    pub fn open(config: UdpConfig) -> Result<Self, LinkError> {
        let socket = UdpSocket::bind(config.local).map_err(|source| LinkError::Io {
            context: "binding the local port",
            source,
        })?;
        socket
            .set_read_timeout(Some(config.recv_timeout.max(Duration::from_micros(1))))
            .map_err(|source| LinkError::Io {
                context: "setting the receive timeout",
                source,
            })?;
        Ok(Self {
            socket,
            config,
            stats: LinkStats::default(),
            buf: vec![0; 2048],
            last_tick: None,
            stale_run: 0,
        })
    }

    /// The bound local address.
    pub fn local_addr(&self) -> Result<SocketAddr, LinkError> {
        self.socket.local_addr().map_err(|source| LinkError::Io {
            context: "reading the local address",
            source,
        })
    }

    /// Encodes and sends a command; an unsendable command is refused before anything is sent.
    pub fn send(&mut self, cmd: &LowCmd) -> Result<(), LinkError> {
        let bytes = cmd.encode(self.config.crc)?;
        self.socket
            .send_to(&bytes, self.config.robot)
            .map_err(|source| LinkError::Io {
                context: "sending a LowCmd",
                source,
            })?;
        self.stats.sent += 1;
        Ok(())
    }

    /// Waits up to the receive timeout for a valid LowState from the robot. Invalid or foreign
    /// datagrams are counted and skipped; `Ok(None)` means nothing valid arrived in time.
    pub fn recv(&mut self) -> Result<Option<LowState>, LinkError> {
        let deadline = std::time::Instant::now() + self.config.recv_timeout;
        loop {
            match self.socket.recv_from(&mut self.buf) {
                Ok((n, from)) => {
                    if from != self.config.robot {
                        self.stats.foreign += 1;
                    } else if n == LOW_STATE_LEN {
                        match LowState::decode(&self.buf[..n]) {
                            Ok(s) if self.accept_tick(s.tick) => {
                                self.stats.received += 1;
                                return Ok(Some(s));
                            }
                            Ok(_) => self.stats.stale += 1,
                            Err(_) => self.stats.rejected += 1,
                        }
                    } else {
                        self.stats.rejected += 1;
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    self.stats.timeouts += 1;
                    return Ok(None);
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(LinkError::Io {
                        context: "receiving a LowState",
                        source,
                    });
                }
            }
            if std::time::Instant::now() >= deadline {
                self.stats.timeouts += 1;
                return Ok(None);
            }
        }
    }

    /// Whether a state with `tick` is newer than the last one accepted (wrapping u32 order).
    fn accept_tick(&mut self, tick: u32) -> bool {
        let (newer, repeated) = match self.last_tick {
            None => (true, false),
            Some(last) => ((tick.wrapping_sub(last) as i32) > 0, tick == last),
        };
        if !self.config.reject_stale_ticks || newer {
            self.last_tick = Some(tick);
            self.stale_run = 0;
            return true;
        }
        // A repeated tick is a frozen or replayed stream: never followed.
        if repeated {
            return false;
        }
        self.stale_run += 1;
        if self.stale_run > STALE_RESYNC {
            self.stats.resyncs += 1;
            self.last_tick = Some(tick);
            self.stale_run = 0;
            return true;
        }
        false
    }

    /// Waits up to the receive timeout for a valid state like [`UdpLink::recv`], then takes
    /// whatever else is already queued without waiting, and returns the newest: a loop that
    /// fell behind catches up in one tick instead of acting on old states.
    pub fn recv_latest(&mut self) -> Result<Option<LowState>, LinkError> {
        let Some(mut newest) = self.recv()? else {
            return Ok(None);
        };
        let io = |context| move |source| LinkError::Io { context, source };
        self.socket
            .set_nonblocking(true)
            .map_err(io("switching to non-blocking reads"))?;
        let timeouts = self.stats.timeouts;
        let drained = loop {
            match self.recv() {
                Ok(Some(s)) => newest = s,
                Ok(None) => break Ok(()),
                Err(e) => break Err(e),
            }
        };
        // The empty queue is not a timeout.
        self.stats.timeouts = timeouts;
        self.socket
            .set_nonblocking(false)
            .map_err(io("switching back to blocking reads"))?;
        drained?;
        Ok(Some(newest))
    }

    /// What the link has seen.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }
}
