//! The recorders and the live view as sinks of a deployment's policy thread.

use locotouch_go1::{RunEvent, RunSink, RuntimeError, StepRecord, recorded_frame};

use crate::channels::{Sample, StepTiming};
use crate::mcap_file::McapRecorder;
use crate::scene::LegOdometry;

/// What a step gives a view: its recording frame, the base's pose (motion capture's, or the
/// leg odometry's estimate from the IMU and the joints), the motors' torques, mode and timing.
pub(crate) fn with_sample<R>(
    step: &StepRecord,
    odometry: &mut LegOdometry,
    f: impl FnOnce(&Sample) -> R,
) -> R {
    let frame = recorded_frame(step);
    let base = step.base_in_world.unwrap_or_else(|| {
        odometry.update(
            &frame.q.unwrap_or([0.0; 12]),
            frame.foot_contact.unwrap_or([true; 4]),
            step.state.imu.quaternion.map(f64::from),
        )
    });
    let sample = Sample {
        frame: &frame,
        base_in_world: Some(base),
        joint_torques_nm: Some(step.state.joint_torques().map(f64::from)),
        mode: Some(step.mode),
        timing: StepTiming {
            policy_compute_s: Some(step.compute_s),
            low_level: step.low_level,
        },
    };
    f(&sample)
}

impl RunSink for McapRecorder {
    fn record(&mut self, step: &StepRecord) -> Result<(), RuntimeError> {
        let mut odometry = std::mem::take(&mut self.odometry);
        with_sample(step, &mut odometry, |s| self.write(s));
        self.odometry = odometry;
        Ok(())
    }

    fn event(&mut self, t_s: f64, event: &RunEvent) -> Result<(), RuntimeError> {
        match *event {
            RunEvent::Mode { mode, fault } => self.mode(t_s, mode, fault),
        }
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<(), RuntimeError> {
        McapRecorder::finish(*self)?;
        Ok(())
    }
}
