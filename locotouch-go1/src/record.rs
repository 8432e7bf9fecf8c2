//! Recording a robot run: the policy thread hands every step to a [`RunSink`]. The recording
//! format (v1) of `locotouch_env::recording` ([`RunRecorder`]) is the discrepancy workflow's
//! input; other sinks (an MCAP file, a live view: the `locotouch-foxglove` crate) take the same
//! steps and the supervisor's mode changes.

use std::io::Write;

use locotouch_env::NUM_JOINTS;
use locotouch_env::recording::{RecordedFrame, RecordingHeader, RecordingWriter};
use locotouch_tactile::TaxelMap;

use crate::error::RuntimeError;
use crate::protocol::LowState;
use crate::runtime::LoopTiming;
use crate::safety::{Fault, Mode};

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
    /// The supervisor's mode the step ran in (a policy mode).
    pub mode: Mode,
    /// The base's pose in the world `[x, y, z, qw, qx, qy, qz]` from motion capture (or the
    /// simulator's truth), if there is one; a viewer estimates it otherwise.
    pub base_in_world: Option<[f64; 7]>,
    /// Time the step took from its tick to the action (observation + network), s.
    pub compute_s: f64,
    /// The 500 Hz loop's newest timing figures, if it has published any.
    pub low_level: Option<LoopTiming>,
}

/// Something that happened between policy steps, seen by the policy thread (at its rate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RunEvent {
    /// The supervisor's mode changed, or it raised a fault (the newest one, if any).
    Mode {
        /// The mode now.
        mode: Mode,
        /// The fault the supervisor reports last, if any.
        fault: Option<Fault>,
    },
}

/// Where the policy thread sends each step and event of a run. Implementations must not wait
/// for long (the thread has a 20 ms deadline): write to a buffer, or hand the data to a thread
/// of their own. A sink's error is counted in the policy's report and the run goes on.
pub trait RunSink: Send {
    /// One policy step (in a policy mode).
    fn record(&mut self, step: &StepRecord) -> Result<(), RuntimeError>;
    /// The robot at a policy tick outside the policy modes (standing up, standing, lying
    /// down, damped), for views that draw the whole run (default: ignored; the recording
    /// format holds policy steps only). Its `q_target` is the measured positions (the
    /// supervisor's targets are not the policy thread's to know), its command zero.
    fn idle(&mut self, step: &StepRecord) -> Result<(), RuntimeError> {
        let _ = step;
        Ok(())
    }
    /// An event at `t_s` since the run started, s (default: ignored).
    fn event(&mut self, t_s: f64, event: &RunEvent) -> Result<(), RuntimeError> {
        let _ = (t_s, event);
        Ok(())
    }
    /// Flushes and closes the sink at the end of the run.
    fn finish(self: Box<Self>) -> Result<(), RuntimeError>;
}

/// Several sinks fed the same steps (a JSON Lines recording, an MCAP file and a live view at
/// once). Every sink gets every call; the first error is returned.
#[derive(Default)]
pub struct RunSinks(pub Vec<Box<dyn RunSink>>);

impl RunSink for RunSinks {
    fn record(&mut self, step: &StepRecord) -> Result<(), RuntimeError> {
        first_error(self.0.iter_mut().map(|s| s.record(step)))
    }

    fn idle(&mut self, step: &StepRecord) -> Result<(), RuntimeError> {
        first_error(self.0.iter_mut().map(|s| s.idle(step)))
    }

    fn event(&mut self, t_s: f64, event: &RunEvent) -> Result<(), RuntimeError> {
        first_error(self.0.iter_mut().map(|s| s.event(t_s, event)))
    }

    fn finish(self: Box<Self>) -> Result<(), RuntimeError> {
        first_error(self.0.into_iter().map(RunSink::finish))
    }
}

fn first_error(
    results: impl Iterator<Item = Result<(), RuntimeError>>,
) -> Result<(), RuntimeError> {
    let mut first = Ok(());
    for r in results {
        if first.is_ok() {
            first = r;
        }
    }
    first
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

impl<W: Write + Send> RunSink for RunRecorder<W> {
    fn record(&mut self, step: &StepRecord) -> Result<(), RuntimeError> {
        Ok(RunRecorder::record(self, step)?)
    }

    fn finish(self: Box<Self>) -> Result<(), RuntimeError> {
        RunRecorder::finish(*self)?;
        Ok(())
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
            mode: Mode::Policy,
            base_in_world: None,
            compute_s: 0.001,
            low_level: None,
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
