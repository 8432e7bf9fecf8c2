//! The crate's errors.

use thiserror::Error;

/// Errors of the bridge and the `cmd_vel` operator.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum Ros2Error {
    /// The DDS layer (RustDDS, through ros2-client) refused something: the participant (no
    /// free port, no network of the ones asked for), a node, a topic, a publisher or a
    /// subscription.
    #[error("ROS 2, {context}: {message}")]
    Dds {
        /// What was being done.
        context: String,
        /// The layer's message.
        message: String,
    },
    /// A node, namespace or topic name breaks the ROS 2 naming rules.
    #[error("ROS 2 name {name:?}: {message}")]
    Name {
        /// The name as given.
        name: String,
        /// Why it is refused.
        message: String,
    },
    /// A setting is out of its range.
    #[error("{what}: {reason}")]
    Config {
        /// The setting.
        what: &'static str,
        /// Why it does not fit.
        reason: String,
    },
}

impl Ros2Error {
    pub(crate) fn dds(context: impl Into<String>, e: impl std::fmt::Display) -> Self {
        Self::Dds {
            context: context.into(),
            message: e.to_string(),
        }
    }
}

/// The crate's result type.
pub type Result<T, E = Ros2Error> = std::result::Result<T, E>;

impl From<Ros2Error> for locotouch_go1::RuntimeError {
    fn from(e: Ros2Error) -> Self {
        locotouch_go1::RuntimeError::Sink {
            sink: "locotouch-ros2".into(),
            message: e.to_string(),
        }
    }
}
