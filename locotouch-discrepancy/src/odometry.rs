//! Leg odometry: the base's linear velocity from the joints, the gyro and the foot contacts,
//! as a real Go1 deployment estimates it (the robot measures no linear velocity).
//!
//! Each foot in contact is taken not to slip: the point of its sphere that touches the
//! ground (below its centre along the measured gravity) is at rest, so the base moves with
//! minus that point's velocity relative to the base, from the joint angles and rates
//! (forward kinematics of the model file) and the gyro. The estimate is the mean over the feet
//! in contact, low-passed with a first-order filter; without a foot down it follows gravity
//! (ballistic). What a real estimator adds (an accelerometer in a Kalman filter) refines the
//! same information; the recording format has no accelerometer.

use serde::{Deserialize, Serialize};

use crate::error::{DiscrepancyError, Result};
use locotouch_env::NUM_JOINTS;
use locotouch_env::recording::RecordedFrame;
use locotouch_env::world::{PhysicsConfig, World};

/// Settings of the leg odometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LegOdometryConfig {
    /// Time constant of the low-pass filter, s. Default 0.03 (the joint-rate noise of a Go1's
    /// encoders through 0.3 m legs is some 0.02 m/s per foot).
    pub time_constant_s: f64,
    /// Gravity, m/s^2, for the ballistic phases. Default 9.81.
    pub gravity_m_s2: f64,
    /// Filter forwards and then backwards (zero phase lag), as an offline diagnosis can;
    /// false: the causal filter alone, as a running estimator. Default true.
    pub zero_phase: bool,
}

impl Default for LegOdometryConfig {
    fn default() -> Self {
        Self {
            time_constant_s: 0.02,
            gravity_m_s2: 9.81,
            zero_phase: true,
        }
    }
}

fn need<T: Copy>(v: Option<T>, frame: usize, field: &str) -> Result<T> {
    v.ok_or_else(|| DiscrepancyError::Recording {
        line: frame + 2,
        field: field.to_string(),
        message: "leg odometry needs this field in every frame".into(),
    })
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The base's linear velocity in the base frame, m/s, one per frame of `frames` (recorded at
/// `rate_hz`), from `q`, `dq`, `base_ang_vel`, `gravity` and `foot_contact`.
pub fn leg_odometry(
    frames: &[RecordedFrame],
    rate_hz: f64,
    config: &LegOdometryConfig,
) -> Result<Vec<[f64; 3]>> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(DiscrepancyError::InvalidConfig {
            name: "rate_hz",
            value: rate_hz,
            reason: "must be finite and > 0",
        });
    }
    if !(config.time_constant_s.is_finite() && config.time_constant_s >= 0.0) {
        return Err(DiscrepancyError::InvalidConfig {
            name: "time_constant_s",
            value: config.time_constant_s,
            reason: "must be finite and >= 0",
        });
    }
    let dt = 1.0 / rate_hz;
    let alpha = dt / (config.time_constant_s + dt);
    // The world is used for its kinematics only: the base at the origin, unrotated, so world
    // and base frames coincide.
    let mut world = World::go1(PhysicsConfig {
        self_collisions: false,
        ..PhysicsConfig::default()
    })?;
    let radii = world.foot_radii_m();
    let mut out = Vec::with_capacity(frames.len());
    let mut v = [0.0f64; 3];
    for (i, f) in frames.iter().enumerate() {
        let q = need(f.q, i, "q")?;
        let dq = need(f.dq, i, "dq")?;
        let w = need(f.base_ang_vel, i, "base_ang_vel")?;
        let g = need(f.gravity, i, "gravity")?;
        let contact = need(f.foot_contact, i, "foot_contact")?;
        let q32: [f32; NUM_JOINTS] = std::array::from_fn(|k| q[k] as f32);
        let dq32: [f32; NUM_JOINTS] = std::array::from_fn(|k| dq[k] as f32);
        world.place_robot([0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0], &q32, [0.0; 3])?;
        world.set_robot_velocities(&dq32, [0.0; 3], w.map(|x| x as f32))?;
        let feet = world.feet();
        let spin = world.foot_body_ang_vel_w();
        // Each foot in contact gives an estimate; with three or more, their median per axis
        // (a foot that starts to lift or slips while still flagged is an outlier).
        let mut est: Vec<[f64; 3]> = Vec::with_capacity(4);
        for leg in 0..4 {
            if !contact[leg] {
                continue;
            }
            let r = f64::from(radii[leg]);
            // The touching point: the sphere's centre plus r along gravity; its velocity
            // relative to the base adds the foot's spin about the centre.
            let arm = [r * g[0], r * g[1], r * g[2]];
            let roll = cross(spin[leg].map(f64::from), arm);
            est.push(std::array::from_fn(|a| {
                -(f64::from(feet[leg].1[a]) + roll[a])
            }));
        }
        let n = est.len() as f64;
        let mut sum = [0.0f64; 3];
        for a in 0..3 {
            let mut xs: Vec<f64> = est.iter().map(|e| e[a]).collect();
            xs.sort_by(f64::total_cmp);
            sum[a] = match xs.len() {
                0 => 0.0,
                3 => xs[1],
                4 => 0.5 * (xs[1] + xs[2]),
                _ => xs.iter().sum::<f64>() / n,
            } * n;
        }
        if n > 0.0 {
            for a in 0..3 {
                v[a] += alpha * (sum[a] / n - v[a]);
            }
        } else {
            // Ballistic: gravity in the base frame less the frame's rotation.
            let wv = cross(w, v);
            for a in 0..3 {
                v[a] += dt * (config.gravity_m_s2 * g[a] - wv[a]);
            }
        }
        out.push(v);
    }
    if config.zero_phase {
        // The backward pass over the forward one: the lag of each cancels.
        for i in (0..out.len().saturating_sub(1)).rev() {
            let next = out[i + 1];
            for (x, n) in out[i].iter_mut().zip(next) {
                *x = n + alpha * (*x - n);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DynamicsModel, generate_dynamics};

    #[test]
    fn on_the_rapier_go1_stepping_in_place_leg_odometry_follows_the_true_velocity() {
        let (_, frames) = generate_dynamics(&DynamicsModel::default(), 6.0, 3).unwrap();
        let v = leg_odometry(&frames, 50.0, &LegOdometryConfig::default()).unwrap();
        let n = (frames.len() - 25) as f64;
        for a in 0..3 {
            let (mut se, mut bias, mut size) = (0.0, 0.0, 0.0);
            for (f, e) in frames.iter().zip(&v).skip(25) {
                let t = f.base_lin_vel.unwrap()[a];
                se += (e[a] - t).powi(2);
                bias += e[a] - t;
                size += t * t;
            }
            let (rms, size) = ((se / n).sqrt(), (size / n).sqrt());
            eprintln!(
                "axis {a}: rms error {rms:.3}, bias {:.3}, rms velocity {size:.3} m/s",
                bias / n
            );
            // Measured 0.43, 0.58, 0.22 of the velocity (the feet slip some while stepping);
            // a stalled or sign-flipped estimate is near 1 or above.
            assert!(rms < 0.75 * size, "axis {a}: {rms} against {size}");
        }
    }
}
