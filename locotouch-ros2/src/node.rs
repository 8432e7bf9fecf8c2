//! The bridge's ROS 2 node: a DDS participant (RustDDS) in a domain, optionally held to given
//! networks, and the topic names under its namespace.

use std::net::IpAddr;
use std::sync::{Arc, Mutex};

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile};
use serde::{Deserialize, Serialize};

use crate::error::{Result, Ros2Error};
use crate::msg::RosMessage;

/// Where the bridge's node lives and what it is called.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2Config {
    /// The DDS domain, as `ROS_DOMAIN_ID` sets it for ROS 2 nodes (0-232). Default 0.
    pub domain_id: u16,
    /// The node's namespace; the topics are under it (`/go1` puts `joint_states` at
    /// `/go1/joint_states`). Default `/`.
    pub namespace: String,
    /// The node's name. Default `locotouch_go1`.
    pub node_name: String,
    /// The networks the participant may use, by their interface's address: empty (the
    /// default) is ROS 2's normal discovery (multicast on every interface); `[127.0.0.1]`
    /// keeps every packet on this host (unicast discovery on loopback, what the tests use;
    /// peers must be configured for unicast on 127.0.0.1, as Cyclone DDS's
    /// `ROS_LOCALHOST_ONLY`-style XML of `docs/ros2.md`).
    pub only_networks: Vec<IpAddr>,
    /// Prepended to every `frame_id` (`go1/` gives `go1/base`, for several robots on one tf
    /// tree). Default empty.
    pub frame_prefix: String,
}

impl Default for Ros2Config {
    fn default() -> Self {
        Self {
            domain_id: 0,
            namespace: "/".into(),
            node_name: "locotouch_go1".into(),
            only_networks: Vec::new(),
            frame_prefix: String::new(),
        }
    }
}

impl Ros2Config {
    /// The default node held to 127.0.0.1 in `domain_id` (tests, a robot alone on a desk).
    pub fn loopback(domain_id: u16) -> Self {
        Self {
            domain_id,
            only_networks: vec![IpAddr::V4(std::net::Ipv4Addr::LOCALHOST)],
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<()> {
        // The RTPS port mapping (7400 + 250 domain + ...) leaves u16 beyond domain 232.
        if self.domain_id > 232 {
            return Err(Ros2Error::Config {
                what: "ros2 domain_id",
                reason: format!(
                    "{} is above 232 (the RTPS ports would overflow)",
                    self.domain_id
                ),
            });
        }
        Ok(())
    }

    /// The absolute name of `topic` (relative, `a/b` allowed) under the namespace.
    pub fn topic_name(&self, topic: &str) -> Result<Name> {
        let ns = self.namespace.trim_end_matches('/');
        let full = format!("{ns}/{topic}");
        let full = if full.starts_with('/') {
            full
        } else {
            format!("/{full}")
        };
        Name::parse(&full).map_err(|e| Ros2Error::Name {
            name: full.clone(),
            message: format!("{e:?}"),
        })
    }

    /// `frame` with the configured prefix.
    pub fn frame(&self, frame: &str) -> String {
        format!("{}{frame}", self.frame_prefix)
    }
}

/// A ROS 2 node on RustDDS: the bridge's publishers and the `cmd_vel` operator's subscription
/// are made from it (clones share the node).
#[derive(Clone)]
pub struct Ros2Node {
    node: Arc<Mutex<Node>>,
    config: Ros2Config,
}

impl std::fmt::Debug for Ros2Node {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2Node")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl Ros2Node {
    /// Joins the domain and creates the node (no ROS installation needed).
    pub fn open(config: &Ros2Config) -> Result<Self> {
        config.validate()?;
        let mut builder = DomainParticipantBuilder::new(config.domain_id);
        if !config.only_networks.is_empty() {
            builder = builder.with_only_networks(config.only_networks.iter().copied());
        }
        let participant = builder.build().map_err(|e| {
            Ros2Error::dds(
                format!("joining DDS domain {}", config.domain_id),
                format!("{e:?}"),
            )
        })?;
        let context = Context::from_domain_participant(participant)
            .map_err(|e| Ros2Error::dds("creating the ROS 2 context", format!("{e:?}")))?;
        let ns = if config.namespace.is_empty() {
            "/"
        } else {
            config.namespace.as_str()
        };
        let name = NodeName::new(ns, &config.node_name).map_err(|e| Ros2Error::Name {
            name: format!("{ns} {}", config.node_name),
            message: format!("{e:?}"),
        })?;
        let node = context
            .new_node(name, NodeOptions::new().enable_rosout(false))
            .map_err(|e| Ros2Error::dds("creating the node", e))?;
        Ok(Self {
            node: Arc::new(Mutex::new(node)),
            config: config.clone(),
        })
    }

    /// The node's configuration.
    pub fn config(&self) -> &Ros2Config {
        &self.config
    }

    fn with_node<T>(&self, f: impl FnOnce(&mut Node) -> Result<T>) -> Result<T> {
        let mut node = self
            .node
            .lock()
            .map_err(|_| Ros2Error::dds("the node", "a thread panicked holding it"))?;
        f(&mut node)
    }

    fn topic<M: RosMessage>(
        &self,
        node: &mut Node,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic> {
        let name = self.config.topic_name(topic)?;
        node.create_topic(&name, MessageTypeName::new(M::PACKAGE, M::NAME), qos)
            .map_err(|e| Ros2Error::dds(format!("creating topic {topic}"), format!("{e:?}")))
    }

    /// A publisher of `M` on `topic` (relative to the namespace) with `qos`.
    pub fn publisher<M: RosMessage>(
        &self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::Publisher<M>> {
        self.with_node(|node| {
            let t = self.topic::<M>(node, topic, qos)?;
            node.create_publisher::<M>(&t, None).map_err(|e| {
                Ros2Error::dds(
                    format!("creating the publisher of {topic}"),
                    format!("{e:?}"),
                )
            })
        })
    }

    /// A subscription to `M` on `topic` (relative to the namespace) with `qos`.
    pub fn subscription<M: RosMessage>(
        &self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::Subscription<M>> {
        self.with_node(|node| {
            let t = self.topic::<M>(node, topic, qos)?;
            node.create_subscription::<M>(&t, None)
                .map_err(|e| Ros2Error::dds(format!("subscribing to {topic}"), format!("{e:?}")))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_are_absolute_under_the_namespace() {
        let mut c = Ros2Config::default();
        assert_eq!(
            c.topic_name("joint_states").unwrap().to_dds_name(
                "rt",
                &NodeName::new("/", "n").unwrap(),
                ""
            ),
            "rt/joint_states"
        );
        c.namespace = "/go1/".into();
        assert_eq!(
            c.topic_name("imu/data").unwrap().to_dds_name(
                "rt",
                &NodeName::new("/", "n").unwrap(),
                ""
            ),
            "rt/go1/imu/data"
        );
        c.namespace = "go1".into();
        assert!(c.topic_name("cmd_vel").is_ok());
        assert!(c.topic_name("bad name").is_err());
    }

    #[test]
    fn a_domain_beyond_the_port_mapping_is_refused() {
        let c = Ros2Config {
            domain_id: 233,
            ..Ros2Config::default()
        };
        let e = Ros2Node::open(&c).unwrap_err();
        assert!(e.to_string().contains("233"), "{e}");
    }
}
