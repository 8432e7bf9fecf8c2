//! The joint order and the action map: `target = default + scale * clip(action, +-clip)`.

use locotouch_gait::Leg;
use serde::{Deserialize, Serialize};

use crate::error::{EnvError, Result};

/// Number of actuated joints.
pub const NUM_JOINTS: usize = 12;

/// A joint of a leg, in the per-leg order hip, thigh, calf.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Joint {
    /// Hip abduction / adduction.
    Hip = 0,
    /// Hip flexion (thigh).
    Thigh = 1,
    /// Knee (calf).
    Calf = 2,
}

/// Index of (leg, joint) in every 12-wide joint array: legs FR, FL, RR, RL, each hip, thigh, calf.
#[inline]
pub const fn joint_index(leg: Leg, joint: Joint) -> usize {
    leg.index() * 3 + joint as usize
}

/// The default standing pose, rad: hips -0.1 (right) / +0.1 (left), thighs 0.9, calves -1.8.
pub fn default_joint_pos() -> [f32; NUM_JOINTS] {
    let mut q = [0.0; NUM_JOINTS];
    for leg in Leg::ALL {
        q[joint_index(leg, Joint::Hip)] = if leg.is_right() { -0.1 } else { 0.1 };
        q[joint_index(leg, Joint::Thigh)] = 0.9;
        q[joint_index(leg, Joint::Calf)] = -1.8;
    }
    q
}

/// Turns policy actions into joint position targets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActionMap {
    /// Default joint positions, rad, in the joint order. Default [`default_joint_pos`].
    pub default_joint_pos: [f32; NUM_JOINTS],
    /// Action scale, rad per unit. Default 0.25.
    pub scale: f32,
    /// Raw actions are clipped to +-clip first. Default 100.
    pub clip: f32,
}

impl Default for ActionMap {
    fn default() -> Self {
        Self {
            default_joint_pos: default_joint_pos(),
            scale: 0.25,
            clip: 100.0,
        }
    }
}

impl ActionMap {
    /// The clipped, scaled action (what the last-action observation and the action-rate
    /// penalty see) and the joint targets, rad. A NaN action is an error.
    pub fn apply(
        &self,
        action: &[f32],
        scaled: &mut [f32; NUM_JOINTS],
        targets: &mut [f32; NUM_JOINTS],
    ) -> Result<()> {
        if action.len() != NUM_JOINTS {
            return Err(EnvError::Size {
                what: "action",
                expected: NUM_JOINTS,
                got: action.len(),
            });
        }
        if let Some(i) = action.iter().position(|a| a.is_nan()) {
            return Err(EnvError::InvalidConfig {
                name: "action",
                value: i as f64,
                reason: "NaN in the action (index given)",
            });
        }
        for i in 0..NUM_JOINTS {
            scaled[i] = self.scale * action[i].clamp(-self.clip, self.clip);
            targets[i] = self.default_joint_pos[i] + scaled[i];
        }
        Ok(())
    }
}

/// Joint-target limits of the Go1 low-level SDK, rad: hip +-0.853, thigh [-0.676, 4.491],
/// calf [-2.808, -0.878].
pub fn sdk_target_limits() -> [(f32, f32); NUM_JOINTS] {
    let mut l = [(0.0, 0.0); NUM_JOINTS];
    for leg in Leg::ALL {
        l[joint_index(leg, Joint::Hip)] = (-0.853, 0.853);
        l[joint_index(leg, Joint::Thigh)] = (-0.676, 4.491);
        l[joint_index(leg, Joint::Calf)] = (-2.808, -0.878);
    }
    l
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_pose_and_the_map_follow_the_paper() {
        let q = default_joint_pos();
        assert_eq!(&q[0..3], &[-0.1, 0.9, -1.8]); // FR
        assert_eq!(&q[3..6], &[0.1, 0.9, -1.8]); // FL
        assert_eq!(&q[6..9], &[-0.1, 0.9, -1.8]); // RR
        assert_eq!(&q[9..12], &[0.1, 0.9, -1.8]); // RL
        let m = ActionMap::default();
        let (mut s, mut t) = ([0.0; 12], [0.0; 12]);
        let mut a = [0.0f32; 12];
        a[0] = 1.0;
        a[1] = 1000.0;
        m.apply(&a, &mut s, &mut t).unwrap();
        assert!((t[0] - (-0.1 + 0.25)).abs() < 1e-6);
        assert!((s[1] - 25.0).abs() < 1e-6, "clipped at 100 before scaling");
        a[2] = f32::NAN;
        assert!(m.apply(&a, &mut s, &mut t).is_err());
        assert!(m.apply(&a[..5], &mut s, &mut t).is_err());
        assert_eq!(joint_index(Leg::RL, Joint::Calf), 11);
    }
}
