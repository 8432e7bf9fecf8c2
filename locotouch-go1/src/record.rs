//! Recording a robot run in the recording format (v1) of `locotouch_env::recording`, so the
//! discrepancy workflow can compare it with simulation.

use std::io::Write;

use locotouch_env::NUM_JOINTS;
use locotouch_env::recording::{RecordedFrame, RecordingHeader, RecordingWriter};
use locotouch_tactile::TaxelMap;

use crate::protocol::LowState;

/// What the robot side knows at one policy step besides its LowState.
#[derive(Debug, Clone)]
pub struct StepRecord<'a> {
    /// Time since the run started, s.
    pub t_s: f64,
    /// The robot's state (motors in wire order).
    pub state: &'a LowState,
    /// The joint targets sent, in the environment's order (FR, FL, RR, RL x hip, thigh, calf).
    pub q_target: &'a [f32; NUM_JOINTS],
    /// The tactile map the policy saw.
    pub taxels: &'a TaxelMap,
    /// The object's pose in the base frame `[x, y, z, qw, qx, qy, qz]` from motion capture, if
    /// there is one (the robot cannot measure it; without it the frame holds the identity at
    /// the origin, and only the dynamics tier can use the recording).
    pub object_in_base: Option<[f64; 7]>,
    /// The velocity command (vx m/s, vy m/s, wz rad/s).
    pub cmd: [f32; 3],
}

/// Raw foot-force reading above which a foot counts as in contact (the Go1's sensors read
/// roughly 0-1000 with an offset of a few tens in the air).
pub const FOOT_CONTACT_RAW: i16 = 60;

/// One frame of the recording format from a policy step: joints mapped to the environment's
/// order, gravity from the IMU's orientation, the gyroscope as the base rate, foot contacts from
/// the foot-force sensors. The base's linear velocity is not measured and stays absent.
pub fn recorded_frame(r: &StepRecord) -> RecordedFrame {
    let (q, dq) = (r.state.joint_positions(), r.state.joint_velocities());
    let gravity = r.state.imu.projected_gravity();
    RecordedFrame {
        t_s: r.t_s,
        object_in_base: r
            .object_in_base
            .unwrap_or([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
        taxels: r.taxels.clone(),
        q: Some(q.map(f64::from)),
        dq: Some(dq.map(f64::from)),
        q_target: Some(r.q_target.map(f64::from)),
        base_ang_vel: Some(r.state.imu.gyroscope.map(f64::from)),
        gravity: Some(gravity.map(f64::from)),
        base_lin_vel: None,
        foot_contact: Some(r.state.foot_force.map(|f| f > FOOT_CONTACT_RAW)),
        cmd: Some(r.cmd.map(f64::from)),
    }
}

/// Writes a run, frame by frame, in the recording format.
pub struct RunRecorder<W: Write> {
    writer: RecordingWriter<W>,
    frames: u64,
}

impl<W: Write> RunRecorder<W> {
    /// Starts a recording with `header` into `out`.
    pub fn new(out: W, header: &RecordingHeader) -> locotouch_env::Result<Self> {
        Ok(Self {
            writer: RecordingWriter::new(out, header)?,
            frames: 0,
        })
    }

    /// Records one policy step.
    pub fn record(&mut self, step: &StepRecord) -> locotouch_env::Result<()> {
        self.writer.write(&recorded_frame(step))?;
        self.frames += 1;
        Ok(())
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Flushes and returns the output.
    pub fn finish(self) -> locotouch_env::Result<W> {
        self.writer.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::to_wire_order;
    use locotouch_env::recording::RecordingReader;

    #[test]
    fn a_robot_step_records_in_env_order_and_reads_back() {
        let env_q: [f32; NUM_JOINTS] = std::array::from_fn(|k| 0.1 * k as f32);
        let wire = to_wire_order(&env_q);
        let mut state = LowState::default();
        for (m, q) in state.motors.iter_mut().zip(wire) {
            m.q = q;
            m.dq = -q;
        }
        // Pitched 0.2 rad nose down: gravity in the base frame has a +x part.
        let (s, c) = (0.1f32.sin(), 0.1f32.cos());
        state.imu.quaternion = [c, 0.0, s, 0.0];
        state.imu.gyroscope = [0.1, 0.2, 0.3];
        state.foot_force = [200, 10, 300, 0];
        let taxels = TaxelMap::zeros(17, 13);
        let target = [0.5; NUM_JOINTS];
        let step = StepRecord {
            t_s: 0.02,
            state: &state,
            q_target: &target,
            taxels: &taxels,
            object_in_base: None,
            cmd: [0.3, 0.0, 0.0],
        };
        let f = recorded_frame(&step);
        let q = f.q.unwrap();
        for k in 0..NUM_JOINTS {
            assert!((q[k] - f64::from(env_q[k])).abs() < 1e-6);
        }
        let g = f.gravity.unwrap();
        assert!((g[0] - f64::from(0.2f32.sin())).abs() < 1e-5, "{g:?}");
        assert_eq!(f.foot_contact, Some([true, false, true, false]));
        let header = RecordingHeader {
            sensor: "go1_back_17x13".into(),
            object: locotouch_tactile::ObjectShape::Sphere { radius_m: 0.05 },
            mass_kg: 1.0,
            rate_hz: 50.0,
        };
        let mut rec = RunRecorder::new(Vec::new(), &header).unwrap();
        rec.record(&step).unwrap();
        rec.record(&StepRecord { t_s: 0.04, ..step }).unwrap();
        assert_eq!(rec.frames(), 2);
        let bytes = rec.finish().unwrap();
        let back: Vec<_> = RecordingReader::new(std::io::Cursor::new(bytes))
            .unwrap()
            .map(|f| f.unwrap())
            .collect();
        assert_eq!(back.len(), 2);
        assert_eq!(back[0].q, f.q);
    }
}
