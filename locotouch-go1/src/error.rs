//! Errors of the deployment runtime (the protocol and the link have their own).

use thiserror::Error;

use crate::protocol::ProtocolError;
use crate::udp::LinkError;

/// Errors of the runtime threads, the policy loaders and the simulated robot.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RuntimeError {
    /// The policy network refused its input or could not be built or loaded.
    #[error("policy: {0}")]
    Policy(#[from] locotouch_policy::PolicyError),
    /// The environment (observation builder, simulated world) refused its input.
    #[error("environment: {0}")]
    Env(#[from] locotouch_env::EnvError),
    /// The tactile sensor or its calibration failed.
    #[error("tactile sensor: {0}")]
    Tactile(#[from] locotouch_tactile::TactileError),
    /// The UDP link failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// A packet could not be encoded.
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
    /// A device or file could not be used, with what was being done.
    #[error("{context}: {source}")]
    Io {
        /// What the runtime was doing.
        context: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A recorder or a viewer ([`crate::RunSink`]) failed.
    #[error("{sink}: {message}")]
    Sink {
        /// Which sink.
        sink: String,
        /// What went wrong.
        message: String,
    },
    /// A configuration value, a checkpoint or a network does not fit the deployment.
    #[error("{what}: {reason}")]
    Config {
        /// The value or file.
        what: String,
        /// Why it does not fit.
        reason: String,
    },
}

impl RuntimeError {
    pub(crate) fn config(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Config {
            what: what.into(),
            reason: reason.into(),
        }
    }

    pub(crate) fn io(context: impl Into<String>, source: std::io::Error) -> Self {
        Self::Io {
            context: context.into(),
            source,
        }
    }
}
