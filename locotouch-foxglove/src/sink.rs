//! The recorders and the live view as sinks of a deployment's policy thread.

use locotouch_go1::{StepRecord, recorded_frame};

use crate::channels::{Sample, StepTiming};
use crate::mcap_file::McapRecorder;
use crate::scene::LegOdometry;

/// What a step gives a view: its recording frame, the base's pose (motion capture's, or the
/// leg odometry's estimate from the IMU and the joints), the motors' torques, mode and timing.
pub(crate) fn with_sample<R>(
    step: &StepRecord,
    recording_frame: bool,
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
            policy_compute_s: recording_frame.then_some(step.compute_s),
            low_level: step.low_level,
        },
        recording_frame,
    };
    f(&sample)
}

/// `RunSink` for a view with `$take(&mut self, &Sample)`, `mode(t_s, mode, fault)` and an
/// `odometry` field; `$finish` ends it.
macro_rules! run_sink {
    ($view:ty, $take:ident, $finish:expr) => {
        impl $view {
            fn take_step(&mut self, step: &locotouch_go1::StepRecord, recording_frame: bool) {
                // The odometry sees every step (it integrates), whatever the view keeps.
                let mut odometry = std::mem::take(&mut self.odometry);
                crate::sink::with_sample(step, recording_frame, &mut odometry, |s| {
                    self.$take(s);
                });
                self.odometry = odometry;
            }
        }

        impl locotouch_go1::RunSink for $view {
            fn record(
                &mut self,
                step: &locotouch_go1::StepRecord,
            ) -> Result<(), locotouch_go1::RuntimeError> {
                self.take_step(step, true);
                Ok(())
            }

            fn idle(
                &mut self,
                step: &locotouch_go1::StepRecord,
            ) -> Result<(), locotouch_go1::RuntimeError> {
                self.take_step(step, false);
                Ok(())
            }

            fn event(
                &mut self,
                t_s: f64,
                event: &locotouch_go1::RunEvent,
            ) -> Result<(), locotouch_go1::RuntimeError> {
                match *event {
                    locotouch_go1::RunEvent::Mode { mode, fault } => self.mode(t_s, mode, fault),
                }
                Ok(())
            }

            fn finish(self: Box<Self>) -> Result<(), locotouch_go1::RuntimeError> {
                let finish: fn($view) -> Result<(), crate::VizError> = $finish;
                Ok(finish(*self)?)
            }
        }
    };
}
#[cfg(feature = "live")]
pub(crate) use run_sink;

run_sink!(McapRecorder, write, |rec: McapRecorder| rec
    .finish()
    .map(drop));
