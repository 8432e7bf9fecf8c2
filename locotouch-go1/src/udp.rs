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
}

impl Default for UdpConfig {
    fn default() -> Self {
        Self {
            robot: SocketAddr::from(([192, 168, 123, 10], 8007)),
            local: SocketAddr::from(([0, 0, 0, 0], 8080)),
            recv_timeout: Duration::from_millis(2),
            crc: CrcMode::Plain,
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
}

/// A UDP link to the Go1's low-level controller.
#[derive(Debug)]
pub struct UdpLink {
    socket: UdpSocket,
    config: UdpConfig,
    stats: LinkStats,
    buf: Vec<u8>,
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
                        match LowState::decode(&self.buf[..n], self.config.crc) {
                            Ok(s) => {
                                self.stats.received += 1;
                                return Ok(Some(s));
                            }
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

    /// What the link has seen.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }
}
