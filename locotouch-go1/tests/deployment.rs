//! The full deployment (500 Hz loop, 50 Hz policy, tactile and command threads) against the
//! simulated Go1 on loopback, through the fault-injecting proxy: the robot stands up and runs
//! the policy, and each fault ends in the safe state, with its reason, within the stated time.
//!
//! The tests share the machine's two cores, so they run one at a time (a lock). This machine
//! is a shared virtual machine whose processes stall now and then for 40-100 ms (a plain
//! sleeping Python loop sees it too), so the tests run with the safety timeouts at
//! [`timeout_s`] (0.3 s) instead of the robot's 50 / 100 ms, and check each reaction against
//! the configured timeout plus a margin; the defaults are checked by the supervisor's unit
//! tests. On a quiet real-time machine (the robot's own computer) set
//! `LOCOTOUCH_DEPLOY_TIMEOUT_S=0.05` to run the suite at the robot's state timeout.

#![allow(clippy::unwrap_used)]

use std::net::SocketAddr;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use locotouch_env::recording::RecordingReader;
use locotouch_go1::recorder;
use locotouch_go1::{
    Button, Controller, CrcMode, DeployConfig, DeployParts, DeployReport, Deployment, Fault,
    FaultPlan, FaultProxy, Mode, RuntimeError, SafetyConfig, ScriptedOperator, SimGo1,
    SimGo1Config, StudentController, UdpConfig, UdpLink,
};
use locotouch_policy::{Student, StudentConfig};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn serial() -> MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

/// Stand-up time in these tests, s (2 on the robot).
const STAND_S: f64 = 0.4;
/// State, tactile and action timeouts in these tests, s (0.05 / 0.1 / 0.1 on the robot):
/// 0.3, or `LOCOTOUCH_DEPLOY_TIMEOUT_S`.
fn timeout_s() -> f64 {
    std::env::var("LOCOTOUCH_DEPLOY_TIMEOUT_S")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|t: &f64| *t > 0.0)
        .unwrap_or(0.3)
}
/// Margin on a reaction time: two low-level ticks plus one stall of this machine, s.
const MARGIN_S: f64 = 0.15;

fn bound() -> Duration {
    Duration::from_secs_f64(timeout_s() + MARGIN_S)
}

/// A controller that holds the default pose (action zero), or misbehaves on request.
#[derive(Clone)]
struct Scripted {
    steps: Arc<Mutex<u64>>,
    nan_after: Option<u64>,
    huge_after: Option<u64>,
    stall_after: Option<u64>,
}

impl Scripted {
    fn hold() -> Self {
        Self {
            steps: Arc::new(Mutex::new(0)),
            nan_after: None,
            huge_after: None,
            stall_after: None,
        }
    }
}

impl Controller for Scripted {
    fn name(&self) -> &str {
        "scripted"
    }
    fn proprio_dim(&self) -> usize {
        270
    }
    fn tactile_dim(&self) -> usize {
        442
    }
    fn reset(&mut self) {}
    fn act(
        &mut self,
        proprio: &[f32],
        tactile: &[f32],
        actions: &mut [f32; 12],
    ) -> Result<(), RuntimeError> {
        assert_eq!((proprio.len(), tactile.len()), (270, 442));
        let n = {
            let mut s = self.steps.lock().unwrap();
            *s += 1;
            *s
        };
        *actions = [0.0; 12];
        if self.nan_after.is_some_and(|k| n > k) {
            actions[4] = f32::NAN;
        }
        if self.huge_after.is_some_and(|k| n > k) {
            actions[7] = 9.0; // 0.25 * 9 = 2.25 rad > 1.8
        }
        if self.stall_after.is_some_and(|k| n > k) {
            std::thread::sleep(Duration::from_secs_f64(2.0 * timeout_s()));
        }
        Ok(())
    }
}

struct Rig {
    sim: SimGo1,
    proxy: FaultProxy,
    deployment: Deployment,
}

fn sim_config() -> SimGo1Config {
    SimGo1Config {
        seed: 3,
        ..SimGo1Config::default()
    }
}

/// Simulated robot, proxy, deployment; the operator stands the robot up at 0.05 s and starts
/// the policy after the stand-up.
fn rig<C: Controller + 'static>(controller: C) -> Rig {
    rig_with(controller, None)
}

/// As [`rig`], recording the run to `record` with the object's pose from the simulator.
fn rig_with<C: Controller + 'static>(controller: C, record: Option<&std::path::Path>) -> Rig {
    let sim = SimGo1::start(sim_config()).unwrap();
    let proxy = FaultProxy::start(sim.addr(), 7).unwrap();
    let link = UdpLink::open(UdpConfig {
        robot: proxy.addr(),
        local: SocketAddr::from(([127, 0, 0, 1], 0)),
        recv_timeout: Duration::from_micros(500),
        crc: CrcMode::Plain,
        ..UdpConfig::default()
    })
    .unwrap();
    let config = DeployConfig {
        safety: SafetyConfig {
            interpolation_s: STAND_S,
            state_timeout_s: timeout_s(),
            tactile_timeout_s: timeout_s(),
            action_timeout_s: timeout_s(),
            ..SafetyConfig::default()
        },
        ..DeployConfig::default()
    };
    let operator = ScriptedOperator::presses(
        &[(0.05, Button::Up), (STAND_S + 0.3, Button::Left)],
        [0.0; 4],
    );
    let deployment = Deployment::start_on(
        link,
        config,
        DeployParts {
            recorder: record.map(|p| {
                let file = std::fs::File::create(p).unwrap();
                recorder(Box::new(file), &sim.recording_header(50.0).unwrap()).unwrap()
            }),
            mocap: Some(sim.mocap()),
            ..DeployParts::new(controller, Some(sim.tactile_source()), operator)
        },
    )
    .unwrap();
    Rig {
        sim,
        proxy,
        deployment,
    }
}

impl Rig {
    fn wait_for_mode(&self, mode: Mode, within: Duration) -> Option<Duration> {
        let t0 = Instant::now();
        while t0.elapsed() < within {
            if self.deployment.mode() == Some(mode) {
                return Some(t0.elapsed());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        None
    }

    fn into_policy(self) -> Self {
        if self
            .wait_for_mode(Mode::Policy, Duration::from_secs(5))
            .is_none()
        {
            let status = self.sim.status();
            panic!(
                "never reached the policy: sim {status:?}, {:#?}",
                self.stop()
            );
        }
        // Let it run a few policy steps.
        std::thread::sleep(Duration::from_millis(200));
        assert_eq!(self.deployment.mode(), Some(Mode::Policy));
        self
    }

    fn stop(self) -> DeployReport {
        let r = self.deployment.stop();
        drop(self.proxy);
        self.sim.stop().unwrap();
        r
    }
}

fn faults(r: &DeployReport) -> Vec<Fault> {
    r.low_level.faults.iter().map(|(_, _, f)| *f).collect()
}

#[test]
fn the_stack_stands_the_simulated_go1_up_and_runs_the_tactile_student() {
    let _g = serial();
    let student = Student::new(StudentConfig {
        seed: 5,
        ..StudentConfig::default()
    })
    .unwrap();
    let path = std::env::temp_dir().join(format!("locotouch_deploy_{}.jsonl", std::process::id()));
    let rig = rig_with(StudentController::new(student).unwrap(), Some(&path));
    // Standing: the base rises from its sag under damping.
    if rig
        .wait_for_mode(Mode::Stand, Duration::from_secs(5))
        .is_none()
    {
        let status = rig.sim.status();
        panic!("never stood: {status:?} {:#?}", rig.stop());
    }
    let standing = rig.sim.status().unwrap();
    assert!(standing.base_height_m > 0.22, "stood up to {:?}", standing);
    let rig = rig.into_policy();
    std::thread::sleep(Duration::from_millis(800));
    let tactile_seen = rig.sim.status().unwrap().object_on_robot;
    let r = rig.stop();
    println!("{r:#?}");
    assert_eq!(
        r.low_level.final_mode,
        Some(Mode::Policy),
        "{:?}",
        faults(&r)
    );
    assert!(faults(&r).is_empty(), "{:?}", faults(&r));
    // One policy start and its steps (the rates are loop_jitter's to report, not a test's:
    // this shared machine stalls whole processes now and then).
    assert_eq!(r.policy.resets, 1);
    assert!(r.policy.steps >= 10, "{:?}", r.policy);
    assert!(r.low_level.ticks > r.policy.ticks, "{:?}", r.low_level);
    let t = r.tactile.unwrap();
    assert!(t.maps > 5 && t.errors == 0, "{t:?}");
    assert!(tactile_seen, "the object should be on the back");
    assert!(r.low_level.link.received > 100, "{:?}", r.low_level.link);
    // Every policy step is in the recording, with the object's pose from the simulator.
    let frames: Vec<_> =
        RecordingReader::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()))
            .unwrap()
            .map(|f| f.unwrap())
            .collect();
    std::fs::remove_file(&path).ok();
    assert_eq!(frames.len() as u64, r.policy.recorded_frames);
    assert_eq!(r.policy.recorded_frames, r.policy.steps);
    let last = frames.last().unwrap();
    assert!(last.q.is_some() && last.gravity.is_some() && last.foot_contact.is_some());
    assert!(last.object_in_base[2] > 0.0, "{:?}", last.object_in_base);
    assert!(
        frames.iter().any(|f| f.taxels.count_active() > 0),
        "the skin saw the object"
    );
}

#[test]
fn the_operator_stands_the_robot_up_and_lays_it_down() {
    let _g = serial();
    let sim = SimGo1::start(sim_config()).unwrap();
    let link = UdpLink::open(UdpConfig {
        robot: sim.addr(),
        local: SocketAddr::from(([127, 0, 0, 1], 0)),
        recv_timeout: Duration::from_micros(500),
        ..UdpConfig::default()
    })
    .unwrap();
    let config = DeployConfig {
        safety: SafetyConfig {
            state_timeout_s: timeout_s(),
            ..SafetyConfig::default()
        },
        ..DeployConfig::default()
    };
    // The robot's own 2 s stand-up and lie-down.
    let operator = ScriptedOperator::presses(&[(0.05, Button::Up), (2.8, Button::Down)], [0.0; 4]);
    let d = Deployment::start_on(
        link,
        config,
        DeployParts::new(Scripted::hold(), Some(sim.tactile_source()), operator),
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(2500));
    let standing = sim.status().unwrap();
    assert_eq!(d.mode(), Some(Mode::Stand));
    std::thread::sleep(Duration::from_millis(2800));
    let lying = sim.status().unwrap();
    let r = d.stop();
    sim.stop().unwrap();
    println!("standing {standing:?}\nlying {lying:?}");
    assert!(faults(&r).is_empty(), "{:?}", faults(&r));
    assert_eq!(r.low_level.final_mode, Some(Mode::LieDown));
    assert!(standing.base_height_m > 0.25, "{standing:?}");
    assert!(lying.base_height_m < 0.15, "{lying:?}");
    assert!(lying.tilt_rad < 0.3, "lay down level: {lying:?}");
}

#[test]
fn sparse_drops_duplicates_reorders_and_corruption_are_absorbed() {
    let _g = serial();
    let rig = rig(Scripted::hold());
    let rig = rig.into_policy();
    rig.proxy.set_plan(FaultPlan {
        drop: 0.2,
        duplicate: 0.3,
        corrupt: 0.2,
        reorder: 0.2,
        ..FaultPlan::default()
    });
    std::thread::sleep(Duration::from_millis(1000));
    let p = rig.proxy.stats();
    let r = rig.stop();
    assert_eq!(
        r.low_level.final_mode,
        Some(Mode::Policy),
        "{:?}",
        faults(&r)
    );
    assert!(faults(&r).is_empty(), "{:?}", faults(&r));
    assert!(
        p.dropped > 20 && p.duplicated > 20 && p.corrupted > 20 && p.reordered > 20,
        "{p:?}"
    );
    let l = r.low_level.link;
    assert!(
        l.rejected > 20,
        "corrupt states are rejected by the CRC: {l:?}"
    );
    assert!(
        l.stale > 20,
        "duplicated and reordered states are dropped: {l:?}"
    );
}

/// Injects `plan` in policy mode and expects damping with a state timeout within `bound`.
fn expect_damping_after(plan: FaultPlan, bound: Duration) {
    let rig = rig(Scripted::hold());
    let rig = rig.into_policy();
    let injected = Instant::now();
    rig.proxy.set_plan(plan);
    let took = rig.wait_for_mode(Mode::Damping, Duration::from_secs(2));
    let r = rig.stop();
    let took = took.unwrap_or_else(|| panic!("{plan:?} never damped: {:?}", faults(&r)));
    println!("{plan:?}: damping after {:.1} ms", took.as_secs_f64() * 1e3);
    assert!(took < bound, "{plan:?}: {took:?}");
    assert!(injected.elapsed() > took);
    assert!(
        matches!(faults(&r).as_slice(), [Fault::StateTimeout { .. }]),
        "{:?}",
        faults(&r)
    );
    assert_eq!(r.low_level.final_mode, Some(Mode::Damping));
}

#[test]
fn a_lost_state_stream_damps_the_motors_within_the_state_timeout() {
    let _g = serial();
    expect_damping_after(
        FaultPlan {
            blackout: true,
            ..FaultPlan::default()
        },
        bound(),
    );
}

#[test]
fn delayed_states_damp_the_motors() {
    let _g = serial();
    expect_damping_after(
        FaultPlan {
            delay_s: 2.0 * timeout_s(),
            ..FaultPlan::default()
        },
        bound(),
    );
}

#[test]
fn a_stream_of_corrupt_states_damps_the_motors() {
    let _g = serial();
    expect_damping_after(
        FaultPlan {
            corrupt: 1.0,
            ..FaultPlan::default()
        },
        bound(),
    );
}

#[test]
fn duplicated_and_reordered_states_are_dropped_and_the_policy_goes_on() {
    let _g = serial();
    // Every state sent twice, and every other one held back behind its successor: the older
    // copies are dropped by their tick; the newer ones keep the state fresh.
    let rig = rig(Scripted::hold());
    let rig = rig.into_policy();
    rig.proxy.set_plan(FaultPlan {
        duplicate: 1.0,
        reorder: 1.0,
        ..FaultPlan::default()
    });
    std::thread::sleep(Duration::from_millis(500));
    let r = rig.stop();
    assert_eq!(
        r.low_level.final_mode,
        Some(Mode::Policy),
        "{:?}",
        faults(&r)
    );
    assert!(faults(&r).is_empty(), "{:?}", faults(&r));
    assert!(r.low_level.link.stale > 50, "{:?}", r.low_level.link);
}

/// Runs to the policy, applies `inject`, expects standing (stand-up or stand) with `reason`.
fn expect_standing(
    controller: Scripted,
    inject: impl FnOnce(&Rig),
    bound: Duration,
    reason: impl Fn(&Fault) -> bool,
) {
    let rig = rig(controller);
    let rig = rig.into_policy();
    inject(&rig);
    let t0 = Instant::now();
    let mut took = None;
    while t0.elapsed() < Duration::from_secs(2) {
        if matches!(rig.deployment.mode(), Some(Mode::StandUp | Mode::Stand)) {
            took = Some(t0.elapsed());
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    // The stand-up completes (the policy's pose at kp 25 squats lower than standing).
    std::thread::sleep(Duration::from_secs_f64(STAND_S + 0.3));
    let height = rig.sim.status().unwrap().base_height_m;
    let r = rig.stop();
    let took = took.unwrap_or_else(|| panic!("never stood: {:?}", faults(&r)));
    println!(
        "standing after {:.1} ms: {:?}",
        took.as_secs_f64() * 1e3,
        faults(&r)
    );
    assert!(took < bound, "{took:?}");
    assert!(faults(&r).iter().any(&reason), "{:?}", faults(&r));
    assert_eq!(r.low_level.final_mode, Some(Mode::Stand));
    assert!(height > 0.22, "the robot stands: {height}");
}

#[test]
fn an_unplugged_sensor_returns_the_robot_to_standing() {
    let _g = serial();
    expect_standing(
        Scripted::hold(),
        |rig| rig.sim.set_sensor_connected(false),
        bound(),
        |f| matches!(f, Fault::TactileStale { .. }),
    );
}

#[test]
fn a_nan_action_returns_the_robot_to_standing() {
    let _g = serial();
    // NaN from the 16th policy step on (0.3 s into the policy).
    expect_standing(
        Scripted {
            nan_after: Some(15),
            ..Scripted::hold()
        },
        |_| {},
        Duration::from_millis(1500),
        |f| matches!(f, Fault::NonFiniteAction),
    );
}

#[test]
fn a_too_large_action_returns_the_robot_to_standing() {
    let _g = serial();
    expect_standing(
        Scripted {
            huge_after: Some(15),
            ..Scripted::hold()
        },
        |_| {},
        Duration::from_millis(1500),
        |f| matches!(f, Fault::ActionTooLarge { joint: 7, .. }),
    );
}

#[test]
fn a_stalled_policy_returns_the_robot_to_standing() {
    let _g = serial();
    expect_standing(
        Scripted {
            stall_after: Some(15),
            ..Scripted::hold()
        },
        |_| {},
        Duration::from_millis(1500),
        |f| matches!(f, Fault::PolicyStale { .. }),
    );
}
