//! Observation groups, built the same way in simulation and on the robot.
//!
//! Per frame, proprioception is 45 values in this order (official table): command (3), base
//! angular velocity (3, scale 0.25, noise +-0.2), projected gravity (3, noise +-0.05), joint
//! positions minus default (12, noise +-0.01), joint velocities (12, scale 0.05, noise +-1.5),
//! last action (12, clipped and scaled by 0.25). The object state is 13 values: position (3,
//! noise +-0.01/0.01/0.005), linear velocity (3, scale 0.5, noise +-0.2), quaternion wxyz (4,
//! a +-0.05 rad Euler perturbation), angular velocity (3, scale 0.25, noise +-0.2), all in the
//! robot frame. Noise is uniform and added before scaling. Until the object's first contact
//! the object state is `[0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0]` plus noise.
//!
//! Six frames are kept and flattened **term-major**: all frames of one term, oldest first, then
//! the next term. The teacher's actor input is proprioception (270) then object state (78):
//! 348 values. (The paper's "340" is this same input.) The critic sees the same terms without
//! noise; the student sees proprioception (270) and the tactile map (2 x 17 x 13).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::action::NUM_JOINTS;
use crate::error::{EnvError, Result};

/// Proprioceptive terms in order, with their widths.
pub const PROPRIO_TERMS: [(&str, usize); 6] = [
    ("command", 3),
    ("base_ang_vel", 3),
    ("projected_gravity", 3),
    ("joint_pos", 12),
    ("joint_vel", 12),
    ("last_action", 12),
];
/// The widths of [`PROPRIO_TERMS`], for the term-major writer.
const PROPRIO_WIDTHS: [usize; 6] = [3, 3, 3, 12, 12, 12];
/// Values per proprioceptive frame.
pub const PROPRIO_FRAME: usize = 45;
/// Values per object-state frame.
pub const OBJECT_FRAME: usize = 13;

/// One frame of proprioception, unscaled, in the robot base frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ProprioFrame {
    /// Velocity command (vx m/s, vy m/s, wz rad/s).
    pub command: [f32; 3],
    /// Base angular velocity in the base frame, rad/s.
    pub base_ang_vel_in_base: [f32; 3],
    /// Gravity direction in the base frame (unit vector).
    pub projected_gravity_in_base: [f32; 3],
    /// Joint positions minus the default pose, rad (FR, FL, RR, RL x hip, thigh, calf).
    pub joint_pos_rel: [f32; NUM_JOINTS],
    /// Joint velocities, rad/s.
    pub joint_vel: [f32; NUM_JOINTS],
    /// The last action, clipped and scaled (rad).
    pub last_action: [f32; NUM_JOINTS],
}

/// One frame of object state in the robot frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObjectFrame {
    /// Position, m.
    pub pos_in_base: [f32; 3],
    /// Linear velocity, m/s.
    pub lin_vel_in_base: [f32; 3],
    /// Orientation quaternion, w x y z.
    pub quat_wxyz_in_base: [f32; 4],
    /// Angular velocity, rad/s.
    pub ang_vel_in_base: [f32; 3],
}

impl Default for ObjectFrame {
    /// The masked state used before the first contact.
    fn default() -> Self {
        Self {
            pos_in_base: [0.0; 3],
            lin_vel_in_base: [0.0; 3],
            quat_wxyz_in_base: [1.0, 0.0, 0.0, 0.0],
            ang_vel_in_base: [0.0; 3],
        }
    }
}

/// Noise half-widths (uniform, before scaling) and scales; defaults from the official table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObservationConfig {
    /// Frames of history. Default 6.
    pub history: usize,
    /// Add noise to the policy group. Default true.
    pub add_noise: bool,
    /// Base angular velocity noise, rad/s. Default 0.2.
    pub ang_vel_noise: f32,
    /// Projected gravity noise. Default 0.05.
    pub gravity_noise: f32,
    /// Joint position noise, rad. Default 0.01.
    pub joint_pos_noise: f32,
    /// Joint velocity noise, rad/s. Default 1.5.
    pub joint_vel_noise: f32,
    /// Object position noise per axis, m. Default [0.01, 0.01, 0.005].
    pub object_pos_noise: [f32; 3],
    /// Object linear velocity noise, m/s. Default 0.2.
    pub object_lin_vel_noise: f32,
    /// Object orientation noise (Euler angles, each), rad. Default 0.05.
    pub object_orientation_noise: f32,
    /// Object angular velocity noise, rad/s. Default 0.2.
    pub object_ang_vel_noise: f32,
    /// Scale of the base angular velocity. Default 0.25.
    pub ang_vel_scale: f32,
    /// Scale of the joint velocities. Default 0.05.
    pub joint_vel_scale: f32,
    /// Scale of the object linear velocity. Default 0.5.
    pub object_lin_vel_scale: f32,
    /// Scale of the object angular velocity. Default 0.25.
    pub object_ang_vel_scale: f32,
}

impl Default for ObservationConfig {
    fn default() -> Self {
        Self {
            history: 6,
            add_noise: true,
            ang_vel_noise: 0.2,
            gravity_noise: 0.05,
            joint_pos_noise: 0.01,
            joint_vel_noise: 1.5,
            object_pos_noise: [0.01, 0.01, 0.005],
            object_lin_vel_noise: 0.2,
            object_orientation_noise: 0.05,
            object_ang_vel_noise: 0.2,
            ang_vel_scale: 0.25,
            joint_vel_scale: 0.05,
            object_lin_vel_scale: 0.5,
            object_ang_vel_scale: 0.25,
        }
    }
}

/// Keeps the observation history of one robot and writes the observation groups.
#[derive(Debug, Clone)]
pub struct ObservationBuilder {
    config: ObservationConfig,
    rng: ChaCha8Rng,
    /// Ring buffers of frames, `[history][frame]`: policy (noisy) and critic (clean).
    policy_proprio: Vec<[f32; PROPRIO_FRAME]>,
    critic_proprio: Vec<[f32; PROPRIO_FRAME]>,
    policy_object: Vec<[f32; OBJECT_FRAME]>,
    critic_object: Vec<[f32; OBJECT_FRAME]>,
    /// Index of the oldest frame.
    head: usize,
}

impl ObservationBuilder {
    /// A builder whose noise is drawn from `seed`.
    pub fn new(config: ObservationConfig, seed: u64) -> Result<Self> {
        if config.history == 0 {
            return Err(EnvError::InvalidConfig {
                name: "history",
                value: 0.0,
                reason: "must be >= 1",
            });
        }
        let h = config.history;
        Ok(Self {
            config,
            rng: ChaCha8Rng::seed_from_u64(seed),
            policy_proprio: vec![[0.0; PROPRIO_FRAME]; h],
            critic_proprio: vec![[0.0; PROPRIO_FRAME]; h],
            policy_object: vec![[0.0; OBJECT_FRAME]; h],
            critic_object: vec![[0.0; OBJECT_FRAME]; h],
            head: 0,
        })
    }

    /// Width of the proprioception group (270 by default).
    pub fn proprio_dim(&self) -> usize {
        PROPRIO_FRAME * self.config.history
    }

    /// Width of the object-state group (78 by default).
    pub fn object_dim(&self) -> usize {
        OBJECT_FRAME * self.config.history
    }

    /// Width of the teacher's actor input and of the critic input (348 by default).
    pub fn teacher_dim(&self) -> usize {
        self.proprio_dim() + self.object_dim()
    }

    fn noise(&mut self, half: f32) -> f32 {
        if self.config.add_noise && half > 0.0 {
            self.rng.random_range(-half..=half)
        } else {
            0.0
        }
    }

    fn proprio(&mut self, f: &ProprioFrame, noisy: bool) -> [f32; PROPRIO_FRAME] {
        let c = self.config.clone();
        let mut out = [0.0; PROPRIO_FRAME];
        let mut k = 0;
        let mut put = |v: f32| {
            out[k] = v;
            k += 1;
        };
        let n = |s: &mut Self, half: f32| if noisy { s.noise(half) } else { 0.0 };
        for &v in &f.command {
            put(v);
        }
        for &v in &f.base_ang_vel_in_base {
            put((v + n(self, c.ang_vel_noise)) * c.ang_vel_scale);
        }
        for &v in &f.projected_gravity_in_base {
            put(v + n(self, c.gravity_noise));
        }
        for &v in &f.joint_pos_rel {
            put(v + n(self, c.joint_pos_noise));
        }
        for &v in &f.joint_vel {
            put((v + n(self, c.joint_vel_noise)) * c.joint_vel_scale);
        }
        for &v in &f.last_action {
            put(v);
        }
        out
    }

    #[allow(clippy::needless_range_loop)] // four 3-vectors laid into one 13-wide frame
    fn object(&mut self, f: &ObjectFrame, noisy: bool) -> [f32; OBJECT_FRAME] {
        let c = self.config.clone();
        let mut out = [0.0; OBJECT_FRAME];
        for i in 0..3 {
            let n = if noisy {
                self.noise(c.object_pos_noise[i])
            } else {
                0.0
            };
            out[i] = f.pos_in_base[i] + n;
        }
        for i in 0..3 {
            let n = if noisy {
                self.noise(c.object_lin_vel_noise)
            } else {
                0.0
            };
            out[3 + i] = (f.lin_vel_in_base[i] + n) * c.object_lin_vel_scale;
        }
        let q = if noisy {
            let e = [
                self.noise(c.object_orientation_noise),
                self.noise(c.object_orientation_noise),
                self.noise(c.object_orientation_noise),
            ];
            quat_mul(f.quat_wxyz_in_base, quat_from_euler(e))
        } else {
            f.quat_wxyz_in_base
        };
        out[6..10].copy_from_slice(&q);
        for i in 0..3 {
            let n = if noisy {
                self.noise(c.object_ang_vel_noise)
            } else {
                0.0
            };
            out[10 + i] = (f.ang_vel_in_base[i] + n) * c.object_ang_vel_scale;
        }
        out
    }

    /// Adds a frame; `object` is `None` before the object's first contact (the masked default
    /// is used, with noise).
    pub fn push(&mut self, proprio: &ProprioFrame, object: Option<&ObjectFrame>) {
        let object = object.copied().unwrap_or_default();
        let (pp, cp) = (self.proprio(proprio, true), self.proprio(proprio, false));
        let (po, co) = (self.object(&object, true), self.object(&object, false));
        let slot = self.head;
        self.policy_proprio[slot] = pp;
        self.critic_proprio[slot] = cp;
        self.policy_object[slot] = po;
        self.critic_object[slot] = co;
        self.head = (self.head + 1) % self.config.history;
    }

    /// Fills the whole history with this frame (episode reset, entering policy mode).
    pub fn reset(&mut self, proprio: &ProprioFrame, object: Option<&ObjectFrame>) {
        for _ in 0..self.config.history {
            self.push(proprio, object);
        }
    }

    fn write_term_major<const W: usize>(
        frames: &[[f32; W]],
        head: usize,
        widths: &[usize],
        out: &mut [f32],
    ) {
        let h = frames.len();
        let mut k = 0;
        let mut offset = 0;
        for &w in widths {
            for age in 0..h {
                let f = &frames[(head + age) % h];
                out[k..k + w].copy_from_slice(&f[offset..offset + w]);
                k += w;
            }
            offset += w;
        }
    }

    fn check(what: &'static str, expected: usize, got: usize) -> Result<()> {
        crate::error::check_size(what, expected, got)
    }

    /// The noisy proprioception group (270): what teacher and student both see first.
    pub fn write_proprio(&self, out: &mut [f32]) -> Result<()> {
        Self::check("proprioception group", self.proprio_dim(), out.len())?;
        Self::write_term_major(&self.policy_proprio, self.head, &PROPRIO_WIDTHS, out);
        Ok(())
    }

    /// The teacher's actor input (348): noisy proprioception then noisy object state.
    pub fn write_teacher(&self, out: &mut [f32]) -> Result<()> {
        Self::check("teacher observation", self.teacher_dim(), out.len())?;
        let (p, o) = out.split_at_mut(self.proprio_dim());
        self.write_proprio(p)?;
        Self::write_term_major(&self.policy_object, self.head, &[OBJECT_FRAME], o);
        Ok(())
    }

    /// The critic input (348): the same terms without noise.
    pub fn write_critic(&self, out: &mut [f32]) -> Result<()> {
        Self::check("critic observation", self.teacher_dim(), out.len())?;
        let (p, o) = out.split_at_mut(self.proprio_dim());
        self.write_critic_proprio(p)?;
        Self::write_term_major(&self.critic_object, self.head, &[OBJECT_FRAME], o);
        Ok(())
    }

    /// The noise-free proprioception group (270): the critic input of a task without an object.
    pub fn write_critic_proprio(&self, out: &mut [f32]) -> Result<()> {
        Self::check("critic proprioception group", self.proprio_dim(), out.len())?;
        Self::write_term_major(&self.critic_proprio, self.head, &PROPRIO_WIDTHS, out);
        Ok(())
    }
}

fn quat_mul(a: [f32; 4], b: [f32; 4]) -> [f32; 4] {
    let [aw, ax, ay, az] = a;
    let [bw, bx, by, bz] = b;
    [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]
}

/// Quaternion (wxyz) of roll, pitch, yaw (intrinsic Z-Y-X), rad.
fn quat_from_euler([roll, pitch, yaw]: [f32; 3]) -> [f32; 4] {
    let (sr, cr) = (0.5 * roll).sin_cos();
    let (sp, cp) = (0.5 * pitch).sin_cos();
    let (sy, cy) = (0.5 * yaw).sin_cos();
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(k: f32) -> ProprioFrame {
        ProprioFrame {
            command: [k, 0.0, 0.0],
            base_ang_vel_in_base: [4.0 * k, 0.0, 0.0],
            projected_gravity_in_base: [0.0, 0.0, -1.0],
            joint_pos_rel: [k; 12],
            joint_vel: [20.0 * k; 12],
            last_action: [k; 12],
        }
    }

    #[test]
    fn the_width_table_matches_the_terms() {
        let widths: Vec<usize> = PROPRIO_TERMS.iter().map(|t| t.1).collect();
        assert_eq!(widths, PROPRIO_WIDTHS);
        assert_eq!(PROPRIO_WIDTHS.iter().sum::<usize>(), PROPRIO_FRAME);
    }

    #[test]
    fn groups_are_term_major_oldest_first_with_scales() {
        let cfg = ObservationConfig {
            add_noise: false,
            ..ObservationConfig::default()
        };
        let mut b = ObservationBuilder::new(cfg, 0).unwrap();
        b.reset(&frame(0.0), None);
        for k in 1..=6 {
            b.push(&frame(k as f32), None);
        }
        let mut out = vec![0.0; 348];
        b.write_teacher(&mut out).unwrap();
        // Command term: frames 1..6 oldest first.
        assert_eq!(&out[0..3], &[1.0, 0.0, 0.0]);
        assert_eq!(&out[15..18], &[6.0, 0.0, 0.0]);
        // Angular velocity term starts at 18, scaled by 0.25: 4k * 0.25 = k.
        assert_eq!(out[18], 1.0);
        assert_eq!(out[18 + 15], 6.0);
        // Joint velocities (offset 18 + 18 + 18 + 72 = 126), scaled by 0.05: 20k * 0.05 = k.
        assert!((out[126] - 1.0).abs() < 1e-6);
        // Object group at 270: masked default, quaternion w = 1.
        assert_eq!(
            &out[270..283],
            &[
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            ]
        );
        let mut critic = vec![0.0; 348];
        b.write_critic(&mut critic).unwrap();
        assert_eq!(out, critic, "no noise: policy and critic agree");
        let mut critic_proprio = vec![0.0; 270];
        b.write_critic_proprio(&mut critic_proprio).unwrap();
        assert_eq!(&critic_proprio[..], &critic[..270]);
        assert!(b.write_proprio(&mut out[..100]).is_err());
        assert!(b.write_critic_proprio(&mut out[..100]).is_err());
    }

    #[test]
    fn noise_stays_within_its_bounds_and_is_seeded() {
        let mut a = ObservationBuilder::new(ObservationConfig::default(), 7).unwrap();
        let mut b = ObservationBuilder::new(ObservationConfig::default(), 7).unwrap();
        let f = frame(0.0);
        let obj = ObjectFrame::default();
        let (mut oa, mut ob, mut clean) = (vec![0.0; 348], vec![0.0; 348], vec![0.0; 348]);
        for _ in 0..50 {
            a.push(&f, Some(&obj));
            b.push(&f, Some(&obj));
            a.write_teacher(&mut oa).unwrap();
            b.write_teacher(&mut ob).unwrap();
            assert_eq!(oa, ob);
            a.write_critic(&mut clean).unwrap();
            // Joint positions: +-0.01; joint velocities: +-1.5 * 0.05.
            for i in 0..72 {
                assert!((oa[54 + i] - clean[54 + i]).abs() <= 0.01 + 1e-7);
                assert!((oa[126 + i] - clean[126 + i]).abs() <= 0.075 + 1e-7);
            }
            // Quaternion stays unit length.
            let q = &oa[270 + 6 * 13 - 13 + 6..270 + 6 * 13 - 13 + 10];
            let n: f32 = q.iter().map(|v| v * v).sum();
            assert!((n - 1.0).abs() < 1e-5);
        }
    }
}
