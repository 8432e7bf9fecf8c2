//! The whole deployment: the 500 Hz low-level loop, the 50 Hz policy, the tactile acquisition
//! and the command threads, wired through latest-value slots.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use locotouch_tactile::TaxelMap;

use crate::error::RuntimeError;
use crate::operator::{
    OperatorConfig, OperatorHandle, OperatorReport, OperatorSource, spawn_operator,
};
use crate::policy_loop::{
    Controller, PolicyConfig, PolicyHandle, PolicyReport, Recorder, spawn_policy,
};
use crate::protocol::LowState;
use crate::runtime::{Latest, LoopHandle, LoopReport, LoopSlots, spawn_low_level};
use crate::safety::{Mode, SafetyConfig, Supervisor};
use crate::tactile_loop::{
    TactileConfig, TactileHandle, TactileReport, TactileSource, spawn_tactile,
};
use crate::udp::{UdpConfig, UdpLink};

/// Everything a deployment is configured by. Defaults are the authors' robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct DeployConfig {
    /// The link to the robot.
    pub udp: UdpConfig,
    /// Safety rules and the state machine.
    pub safety: SafetyConfig,
    /// The policy loop.
    pub policy: PolicyConfig,
    /// The command thread.
    pub operator: OperatorConfig,
    /// The tactile thread.
    pub tactile: TactileConfig,
    /// Low-level loop period, s. Default 0.002 (500 Hz) when zero or unset.
    pub low_level_period_s: f64,
}

/// The reports of every thread.
#[derive(Debug, Clone, PartialEq)]
pub struct DeployReport {
    /// The low-level loop (timing, link counters, faults, final mode).
    pub low_level: LoopReport,
    /// The policy thread.
    pub policy: PolicyReport,
    /// The tactile thread, if there was one.
    pub tactile: Option<TactileReport>,
    /// The command thread.
    pub operator: OperatorReport,
}

/// A running deployment.
#[derive(Debug)]
pub struct Deployment {
    slots: LoopSlots,
    command: Latest<[f32; 3]>,
    low: LoopHandle,
    policy: PolicyHandle,
    tactile: Option<TactileHandle>,
    operator: OperatorHandle,
}

/// What a deployment runs: the policy, the tactile source (required when the policy takes
/// touch), the operator, and optionally a recorder and a motion-capture slot.
pub struct DeployParts<C, S, O> {
    /// The policy.
    pub controller: C,
    /// The tactile stream.
    pub tactile: Option<S>,
    /// The operator's gamepad, keyboard or script.
    pub operator: O,
    /// Records every policy step in the recording format.
    pub recorder: Option<Recorder>,
    /// The object's pose from motion capture, for the recording.
    pub mocap: Option<Latest<[f64; 7]>>,
    /// The base's pose in the world from motion capture (or a simulator's truth), for the
    /// recorders and live views that draw the scene.
    pub base_mocap: Option<Latest<[f64; 7]>>,
    /// The slot the low-level loop publishes each LowState into (share it with a
    /// [`crate::UnitreeRemote`], which reads the remote's bytes from it); a fresh one if `None`.
    pub state: Option<Latest<LowState>>,
}

impl<C, S, O> DeployParts<C, S, O> {
    /// A policy with its tactile source and operator; no recorder, no motion capture.
    pub fn new(controller: C, tactile: Option<S>, operator: O) -> Self {
        Self {
            controller,
            tactile,
            operator,
            recorder: None,
            mocap: None,
            base_mocap: None,
            state: None,
        }
    }
}

impl Deployment {
    /// Opens the link and starts the four threads. The robot starts in damping; the operator
    /// stands it up.
    pub fn start<C, S, O>(
        config: DeployConfig,
        parts: DeployParts<C, S, O>,
    ) -> Result<Self, RuntimeError>
    where
        C: Controller + 'static,
        S: TactileSource + 'static,
        O: OperatorSource + 'static,
    {
        let link = UdpLink::open(config.udp.clone())?;
        Self::start_on(link, config, parts)
    }

    /// As [`Deployment::start`], on an open link.
    pub fn start_on<C, S, O>(
        link: UdpLink,
        config: DeployConfig,
        parts: DeployParts<C, S, O>,
    ) -> Result<Self, RuntimeError>
    where
        C: Controller + 'static,
        S: TactileSource + 'static,
        O: OperatorSource + 'static,
    {
        let DeployParts {
            controller,
            tactile,
            operator,
            recorder,
            mocap,
            base_mocap,
            state,
        } = parts;
        if controller.tactile_dim() > 0 && tactile.is_none() {
            return Err(RuntimeError::config(
                controller.name().to_string(),
                "takes touch: give the deployment a tactile source",
            ));
        }
        let slots = LoopSlots {
            tactile: tactile.as_ref().map(|_| Latest::<TaxelMap>::new()),
            object_in_base: mocap,
            base_in_world: base_mocap,
            state: state.unwrap_or_default(),
            ..LoopSlots::default()
        };
        let command = Latest::new();
        let period = if config.low_level_period_s > 0.0 {
            Duration::from_secs_f64(config.low_level_period_s)
        } else {
            Duration::from_millis(2)
        };
        let action_map = config.safety.action_map.clone();
        let policy = spawn_policy(
            controller,
            config.policy.clone(),
            action_map,
            slots.clone(),
            command.clone(),
            recorder,
        )?;
        let operator = spawn_operator(
            operator,
            config.operator.clone(),
            slots.buttons.clone(),
            command.clone(),
        )?;
        let tactile = match (tactile, &slots.tactile) {
            (Some(source), Some(slot)) => {
                Some(spawn_tactile(source, config.tactile.clone(), slot.clone()))
            }
            _ => None,
        };
        let low = spawn_low_level(
            link,
            Supervisor::new(config.safety.clone()),
            slots.clone(),
            period,
        );
        Ok(Self {
            slots,
            command,
            low,
            policy,
            tactile,
            operator,
        })
    }

    /// The slots between the threads (to watch the state and mode, or to inject inputs).
    pub fn slots(&self) -> &LoopSlots {
        &self.slots
    }

    /// The velocity command slot.
    pub fn command(&self) -> &Latest<[f32; 3]> {
        &self.command
    }

    /// The supervisor's mode now.
    pub fn mode(&self) -> Option<Mode> {
        self.slots.mode.read().map(|(m, _, _)| m.0)
    }

    /// Stops every thread (the low-level loop last) and collects their reports.
    pub fn stop(self) -> DeployReport {
        let operator = self.operator.stop();
        let policy = self.policy.stop();
        let tactile = self.tactile.map(TactileHandle::stop);
        let low_level = self.low.stop();
        DeployReport {
            low_level,
            policy,
            tactile,
            operator,
        }
    }
}
