//! `cmd_vel` as the deployment's operator: the newest `geometry_msgs/Twist` becomes the sticks
//! the command thread reads, under the gamepad's rules (a stale command is a zero command).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use locotouch_go1::{OperatorConfig, OperatorInput, OperatorSource, RuntimeError};
use ros2_client::qos::History;
use ros2_client::{QosProfile, Subscription};
use serde::{Deserialize, Serialize};

use crate::bridge::topics;
use crate::error::{Result, Ros2Error};
use crate::msg::Twist;
use crate::node::Ros2Node;

/// How `cmd_vel` drives the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CmdVelConfig {
    /// A command older than this is stale and the robot gets a zero command (as when the
    /// gamepad goes away), s. Default 0.5 (teleop nodes publish at 10 Hz and more).
    pub timeout_s: f64,
    /// Samples read per poll at most (the rest wait for the next poll; the subscription keeps
    /// the newest only, so a flood cannot back up). Default 64.
    pub max_per_poll: usize,
    /// The command thread's stick mapping (dead zone, ranges), to turn a twist into the stick
    /// travel that commands it. Default: the deployment's ([`OperatorConfig::default`]).
    pub operator: OperatorConfig,
}

impl Default for CmdVelConfig {
    fn default() -> Self {
        Self {
            timeout_s: 0.5,
            max_per_poll: 64,
            operator: OperatorConfig::default(),
        }
    }
}

/// What the operator has read.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CmdVelCounts {
    /// Twists taken.
    pub received: u64,
    /// Twists refused for a NaN or an infinite component.
    pub non_finite: u64,
    /// Samples that were not a Twist (bad CDR).
    pub malformed: u64,
    /// Polls that found the newest command stale and gave a zero command.
    pub stale_polls: u64,
}

#[derive(Debug, Default)]
struct Counters {
    received: AtomicU64,
    non_finite: AtomicU64,
    malformed: AtomicU64,
    stale_polls: AtomicU64,
}

/// A handle on an operator's counts that stays valid after the operator is handed over.
#[derive(Debug, Clone)]
pub struct CmdVelCountsHandle(Arc<Counters>);

impl CmdVelCountsHandle {
    /// The counts now.
    pub fn get(&self) -> CmdVelCounts {
        let c = &self.0;
        CmdVelCounts {
            received: c.received.load(Ordering::Relaxed),
            non_finite: c.non_finite.load(Ordering::Relaxed),
            malformed: c.malformed.load(Ordering::Relaxed),
            stale_polls: c.stale_polls.load(Ordering::Relaxed),
        }
    }
}

/// The sticks that command `twist` (linear.x forward, linear.y left, angular.z yaw rate).
pub fn sticks_for(twist: &Twist, config: &OperatorConfig) -> ([f32; 2], [f32; 2]) {
    let m = config.max_command;
    let stick = |v: f64, max: f32| config.stick_for(v as f32, max);
    // The command thread: vx = left y, vy = -left x, wz = -right x.
    (
        [-stick(twist.linear.y, m[1]), stick(twist.linear.x, m[0])],
        [-stick(twist.angular.z, m[2]), 0.0],
    )
}

/// `cmd_vel` as an [`OperatorSource`]. The D-pad (stand up, policy, lie down) comes from
/// another source, the robot's remote or a script ([`Ros2Operator::with_buttons`]); without
/// one, only the sticks are driven.
pub struct Ros2Operator {
    subscription: Subscription<Twist>,
    config: CmdVelConfig,
    buttons: Option<Box<dyn OperatorSource>>,
    latest: Option<(Twist, Instant)>,
    counters: Arc<Counters>,
}

impl std::fmt::Debug for Ros2Operator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2Operator")
            .field("config", &self.config)
            .field("latest", &self.latest)
            .finish_non_exhaustive()
    }
}

impl Ros2Operator {
    /// Subscribes to `cmd_vel` on `node` (best effort, the newest sample: a reliable ROS 2
    /// publisher matches it too).
    pub fn new(node: &Ros2Node, config: CmdVelConfig) -> Result<Self> {
        if !(config.timeout_s > 0.0 && config.timeout_s.is_finite()) {
            return Err(Ros2Error::Config {
                what: "cmd_vel timeout_s",
                reason: format!("{} must be positive", config.timeout_s),
            });
        }
        if config.max_per_poll == 0 {
            return Err(Ros2Error::Config {
                what: "cmd_vel max_per_poll",
                reason: "must read at least one sample".into(),
            });
        }
        let qos = QosProfile::subscription_default().history(History::KeepLast { depth: 1 });
        let subscription = node.subscription(topics::CMD_VEL, &qos)?;
        Ok(Self {
            subscription,
            config,
            buttons: None,
            latest: None,
            counters: Arc::default(),
        })
    }

    /// Takes the D-pad from `source` (its sticks are ignored).
    #[must_use]
    pub fn with_buttons(mut self, source: Box<dyn OperatorSource>) -> Self {
        self.buttons = Some(source);
        self
    }

    /// A handle on the counts.
    pub fn counts_handle(&self) -> CmdVelCountsHandle {
        CmdVelCountsHandle(Arc::clone(&self.counters))
    }

    /// Reads what has arrived (at most `max_per_poll` samples).
    fn drain(&mut self) {
        for _ in 0..self.config.max_per_poll {
            match self.subscription.take() {
                Ok(Some((twist, _info))) => {
                    let values = [
                        twist.linear.x,
                        twist.linear.y,
                        twist.linear.z,
                        twist.angular.x,
                        twist.angular.y,
                        twist.angular.z,
                    ];
                    if values.iter().all(|v| v.is_finite()) {
                        self.latest = Some((twist, Instant::now()));
                        self.counters.received.fetch_add(1, Ordering::Relaxed);
                    } else {
                        self.counters.non_finite.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Ok(None) => break,
                // A sample that does not decode is consumed and counted; the next one is read.
                Err(_) => {
                    self.counters.malformed.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }
}

impl OperatorSource for Ros2Operator {
    fn poll(&mut self) -> Result<Option<OperatorInput>, RuntimeError> {
        self.drain();
        let dpad_input = match &mut self.buttons {
            Some(b) => b.poll()?,
            None => None,
        };
        let Some((twist, at)) = self.latest else {
            return Ok(dpad_input.map(|i| OperatorInput {
                dpad: i.dpad,
                ..OperatorInput::default()
            }));
        };
        let (left, right) = if at.elapsed() <= Duration::from_secs_f64(self.config.timeout_s) {
            sticks_for(&twist, &self.config.operator)
        } else {
            self.counters.stale_polls.fetch_add(1, Ordering::Relaxed);
            ([0.0; 2], [0.0; 2])
        };
        Ok(Some(OperatorInput {
            dpad: dpad_input.and_then(|i| i.dpad),
            left,
            right,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::Vector3;

    #[test]
    fn a_twist_becomes_the_sticks_that_command_it() {
        let c = OperatorConfig::default();
        let twist = Twist {
            linear: Vector3 {
                x: 0.3,
                y: -0.1,
                z: 0.0,
            },
            angular: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.4,
            },
        };
        let (left, right) = sticks_for(&twist, &c);
        let cmd = c.command(&OperatorInput {
            dpad: None,
            left,
            right,
        });
        for (got, want) in cmd.iter().zip([0.3f32, -0.1, 0.4]) {
            assert!((got - want).abs() < 1e-5, "{cmd:?}");
        }
        // Beyond the ranges the command saturates at them.
        let fast = Twist {
            linear: Vector3 {
                x: 5.0,
                y: 0.0,
                z: 0.0,
            },
            ..Twist::default()
        };
        let (left, right) = sticks_for(&fast, &c);
        let cmd = c.command(&OperatorInput {
            dpad: None,
            left,
            right,
        });
        assert!((cmd[0] - c.max_command[0]).abs() < 1e-6, "{cmd:?}");
        assert_eq!(c.stick_for(f32::NAN, 0.5), 0.0);
    }
}
