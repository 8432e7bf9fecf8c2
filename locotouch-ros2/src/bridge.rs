//! The deployment's state on ROS 2 topics: a `RunSink` of the policy thread that hands each
//! step to a thread of its own, which publishes.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{SystemTime, UNIX_EPOCH};

use locotouch_go1::frames::{BASE_FRAME, JOINT_NAMES, LegOdometry, TACTILE_FRAME, rotate};
use locotouch_go1::{FOOT_CONTACT_RAW, Mode, RunEvent, RunSink, RuntimeError, StepRecord};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{Publisher, QosProfile};
use serde::{Deserialize, Serialize};

use crate::error::{Result, Ros2Error};
use crate::msg::{
    Header, Image, Imu, JointState, MultiArrayDimension, MultiArrayLayout, Odometry, Point, Pose,
    PoseWithCovariance, Quaternion, StringMsg, Time, Twist, TwistWithCovariance, UInt8MultiArray,
    Vector3,
};
use crate::node::Ros2Node;

/// The bridge's topics, relative to the node's namespace, and their types.
pub mod topics {
    /// `sensor_msgs/msg/JointState`: the 12 joints (URDF names), positions, velocities, torques.
    pub const JOINT_STATES: &str = "joint_states";
    /// `sensor_msgs/msg/Imu` in `base`: orientation, gyroscope, accelerometer.
    pub const IMU: &str = "imu/data";
    /// `sensor_msgs/msg/Image`, `mono8`, 17 x 13 in `tactile`: the taxel map.
    pub const TACTILE_IMAGE: &str = "tactile/image";
    /// `std_msgs/msg/UInt8MultiArray`: foot contacts FR, FL, RR, RL (1 in contact).
    pub const FOOT_CONTACTS: &str = "foot_contacts";
    /// `std_msgs/msg/String`: the supervisor's mode (`Policy`, `Stand`, ...), on each change
    /// and once a second; reliable and transient-local (a late subscriber gets the current one).
    pub const MODE: &str = "supervisor/mode";
    /// `nav_msgs/msg/Odometry`: the base in `odom` (motion capture's or the leg odometry's),
    /// its velocity in `base`.
    pub const ODOM: &str = "odom";
    /// `geometry_msgs/msg/Twist`, subscribed: the velocity command.
    pub const CMD_VEL: &str = "cmd_vel";
}

/// The odometry's frame id (REP 105): the run's start, z up (the views' `world`).
pub const ODOM_FRAME: &str = "odom";

/// What the bridge publishes, and how often.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BridgeConfig {
    /// Samples per second on the sensor topics (joint states, IMU, taxels, contacts,
    /// odometry), at most the policy's 50. Default 50.
    pub rate_hz: f64,
    /// Steps waiting for the bridge's thread; beyond, a step is dropped (and counted), the
    /// policy thread never waits. Default 64.
    pub queue: usize,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            rate_hz: 50.0,
            queue: 64,
        }
    }
}

/// What the bridge has done so far (counts since it started).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct BridgeCounts {
    /// Steps handed to the publishing thread.
    pub steps: u64,
    /// Steps dropped because the thread was behind (queue full; a mode change that does not
    /// fit is offered again with the next step).
    pub dropped: u64,
    /// Messages published, all topics.
    pub published: u64,
    /// Mode messages published.
    pub modes: u64,
    /// Publications that failed.
    pub errors: u64,
}

#[derive(Debug, Default)]
struct Counters {
    steps: AtomicU64,
    dropped: AtomicU64,
    published: AtomicU64,
    modes: AtomicU64,
    errors: AtomicU64,
}

impl Counters {
    fn snapshot(&self) -> BridgeCounts {
        BridgeCounts {
            steps: self.steps.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            published: self.published.load(Ordering::Relaxed),
            modes: self.modes.load(Ordering::Relaxed),
            errors: self.errors.load(Ordering::Relaxed),
        }
    }
}

/// A handle on a bridge's counts that outlives the bridge (kept by whoever hands the bridge
/// to the deployment).
#[derive(Debug, Clone)]
pub struct CountsHandle(Arc<Counters>);

impl CountsHandle {
    /// The counts now.
    pub fn get(&self) -> BridgeCounts {
        self.0.snapshot()
    }
}

/// One step as the publishing thread needs it (built on the policy thread: a few hundred
/// bytes, no DDS).
#[derive(Debug, Clone)]
struct Outgoing {
    stamp: Time,
    q: [f64; 12],
    dq: [f64; 12],
    tau: [f64; 12],
    orientation: [f64; 4],
    gyro: [f64; 3],
    accel: [f64; 3],
    contacts: [bool; 4],
    rows: u32,
    cols: u32,
    taxels: Vec<u8>,
    base_in_odom: [f64; 7],
    lin_vel_in_base: [f64; 3],
}

enum Message {
    Step(Box<Outgoing>),
    Mode(Time, Mode),
}

struct Publishers {
    joint_states: Publisher<JointState>,
    imu: Publisher<Imu>,
    image: Publisher<Image>,
    contacts: Publisher<UInt8MultiArray>,
    mode: Publisher<StringMsg>,
    odom: Publisher<Odometry>,
}

/// The deployment on ROS 2: joint states, IMU, taxel image, foot contacts, odometry and the
/// supervisor's mode, published best effort (the mode reliably) from a thread of its own.
///
/// Hand it to `DeployParts::recorder` (alone or in `RunSinks`): it takes every policy step and
/// every idle tick (standing up, lying down), thins them to [`BridgeConfig::rate_hz`], and
/// queues them; DDS never runs on the policy thread, and a full queue drops the step.
pub struct Ros2Bridge {
    tx: Option<SyncSender<Message>>,
    thread: Option<JoinHandle<()>>,
    counters: Arc<Counters>,
    odometry: LegOdometry,
    last_base: Option<(f64, [f64; 7])>,
    last_sent_s: Option<f64>,
    period_s: f64,
    start_unix_ns: Option<i128>,
    mode: Option<Mode>,
}

impl std::fmt::Debug for Ros2Bridge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2Bridge")
            .field("counts", &self.counters.snapshot())
            .finish_non_exhaustive()
    }
}

fn unix_ns_now() -> i128 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i128)
}

impl Ros2Bridge {
    /// Creates the publishers on `node` and starts the publishing thread.
    pub fn start(node: &Ros2Node, config: &BridgeConfig) -> Result<Self> {
        if !(config.rate_hz > 0.0 && config.rate_hz.is_finite()) {
            return Err(Ros2Error::Config {
                what: "ros2 bridge rate_hz",
                reason: format!("{} must be positive", config.rate_hz),
            });
        }
        if config.queue == 0 {
            return Err(Ros2Error::Config {
                what: "ros2 bridge queue",
                reason: "must hold at least one step".into(),
            });
        }
        // Sensor data: best effort, the newest sample only (ROS 2's sensor-data profile); a
        // reliable subscriber (ROS 2's default) does not match it: `ros2 topic echo` adapts.
        let sensor = QosProfile::publisher_default()
            .reliability_best_effort()
            .history(History::KeepLast { depth: 5 });
        // The mode: reliable but never waiting (a full window fails the publication, counted),
        // the last one kept for late subscribers.
        let latched = QosProfile::publisher_default()
            .reliability_reliable(WhenFull::Fail)
            .durability(Durability::TransientLocal)
            .history(History::KeepLast { depth: 1 });
        let publishers = Publishers {
            joint_states: node.publisher(topics::JOINT_STATES, &sensor)?,
            imu: node.publisher(topics::IMU, &sensor)?,
            image: node.publisher(topics::TACTILE_IMAGE, &sensor)?,
            contacts: node.publisher(topics::FOOT_CONTACTS, &sensor)?,
            mode: node.publisher(topics::MODE, &latched)?,
            odom: node.publisher(topics::ODOM, &sensor)?,
        };
        let (tx, rx) = sync_channel(config.queue);
        let counters = Arc::new(Counters::default());
        let frames = Frames::new(node);
        let thread_counters = Arc::clone(&counters);
        let thread = std::thread::Builder::new()
            .name("ros2-bridge".into())
            .spawn(move || publish_loop(&rx, &publishers, &frames, &thread_counters))
            .map_err(|e| Ros2Error::dds("starting the bridge's thread", e))?;
        Ok(Self {
            tx: Some(tx),
            thread: Some(thread),
            counters,
            odometry: LegOdometry::new(),
            last_base: None,
            last_sent_s: None,
            period_s: 1.0 / config.rate_hz.min(1e6),
            start_unix_ns: None,
            mode: None,
        })
    }

    /// The counts now.
    pub fn counts(&self) -> BridgeCounts {
        self.counters.snapshot()
    }

    /// A handle on the counts that stays valid after the bridge is handed over (and finished).
    pub fn counts_handle(&self) -> CountsHandle {
        CountsHandle(Arc::clone(&self.counters))
    }

    fn stamp(&mut self, t_s: f64) -> Time {
        let t_ns = (t_s * 1e9) as i128;
        let start = *self
            .start_unix_ns
            .get_or_insert_with(|| unix_ns_now() - t_ns);
        Time::from_unix_ns(u64::try_from(start + t_ns).unwrap_or(0))
    }

    /// Queues `m`; false if the queue is full or the thread has gone (counted as an error).
    fn send(&mut self, m: Message) -> bool {
        let Some(tx) = &self.tx else { return false };
        match tx.try_send(m) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => false,
            Err(TrySendError::Disconnected(_)) => {
                self.counters.errors.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Takes one step (policy or idle).
    pub fn take(&mut self, step: &StepRecord) {
        let state = step.state;
        let q = state.joint_positions().map(f64::from);
        let contacts = state.foot_force.map(|f| f > FOOT_CONTACT_RAW);
        let orientation = state.imu.quaternion.map(f64::from);
        // The odometry integrates every step, whatever is published.
        let estimate = self.odometry.update(&q, contacts, orientation);
        let base = step.base_in_world.unwrap_or(estimate);
        let lin_vel_in_base = match self.last_base {
            Some((t0, b0)) if step.t_s > t0 => {
                let dt = step.t_s - t0;
                let v = [
                    (base[0] - b0[0]) / dt,
                    (base[1] - b0[1]) / dt,
                    (base[2] - b0[2]) / dt,
                ];
                let inv = [base[3], -base[4], -base[5], -base[6]];
                rotate(inv, v)
            }
            _ => [0.0; 3],
        };
        self.last_base = Some((step.t_s, base));
        self.mode(step.t_s, step.mode);
        // Thinned to the rate with a quarter period of slack: ticks at the rate itself, a
        // little early or late, all pass (a strict period would drop every early one).
        if let Some(last) = self.last_sent_s
            && step.t_s - last < 0.75 * self.period_s
        {
            return;
        }
        self.last_sent_s = Some(step.t_s);
        let out = Outgoing {
            stamp: self.stamp(step.t_s),
            q,
            dq: state.joint_velocities().map(f64::from),
            tau: state.joint_torques().map(f64::from),
            orientation,
            gyro: state.imu.gyroscope.map(f64::from),
            accel: state.imu.accelerometer.map(f64::from),
            contacts,
            rows: step.taxels.rows() as u32,
            cols: step.taxels.cols() as u32,
            taxels: step
                .taxels
                .bits()
                .iter()
                .map(|&b| if b { 255 } else { 0 })
                .collect(),
            base_in_odom: base,
            lin_vel_in_base,
        };
        let counter = if self.send(Message::Step(Box::new(out))) {
            &self.counters.steps
        } else {
            &self.counters.dropped
        };
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// Publishes the mode if it changed (at `t_s` of the run).
    pub fn mode(&mut self, t_s: f64, mode: Mode) {
        if self.mode == Some(mode) {
            return;
        }
        let stamp = self.stamp(t_s);
        // A mode that did not fit in the queue is offered again with the next step.
        if self.send(Message::Mode(stamp, mode)) {
            self.mode = Some(mode);
        }
    }

    /// Stops the thread once it has published what is queued; returns the counts.
    pub fn finish(mut self) -> BridgeCounts {
        self.shutdown();
        self.counters.snapshot()
    }

    fn shutdown(&mut self) {
        drop(self.tx.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Ros2Bridge {
    fn drop(&mut self) {
        self.shutdown();
    }
}

impl RunSink for Ros2Bridge {
    fn record(&mut self, step: &StepRecord) -> Result<(), RuntimeError> {
        self.take(step);
        Ok(())
    }

    fn idle(&mut self, step: &StepRecord) -> Result<(), RuntimeError> {
        self.take(step);
        Ok(())
    }

    fn event(&mut self, t_s: f64, event: &RunEvent) -> Result<(), RuntimeError> {
        match *event {
            RunEvent::Mode { mode, .. } => self.mode(t_s, mode),
        }
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<(), RuntimeError> {
        let counts = (*self).finish();
        if counts.errors > 0 {
            return Err(Ros2Error::Dds {
                context: "publishing".into(),
                message: format!("{} publications failed", counts.errors),
            }
            .into());
        }
        Ok(())
    }
}

/// The frame ids with the node's prefix, made once.
struct Frames {
    base: String,
    tactile: String,
    odom: String,
    joint_names: Vec<String>,
}

impl Frames {
    fn new(node: &Ros2Node) -> Self {
        let c = node.config();
        Self {
            base: c.frame(BASE_FRAME),
            tactile: c.frame(TACTILE_FRAME),
            odom: c.frame(ODOM_FRAME),
            joint_names: JOINT_NAMES.iter().map(|&n| n.to_owned()).collect(),
        }
    }
}

fn header(stamp: Time, frame: &str) -> Header {
    Header {
        stamp,
        frame_id: frame.to_owned(),
    }
}

/// The messages of one step.
fn step_messages(s: &Outgoing, f: &Frames) -> (JointState, Imu, Image, UInt8MultiArray, Odometry) {
    let js = JointState {
        header: header(s.stamp, ""),
        name: f.joint_names.clone(),
        position: s.q.to_vec(),
        velocity: s.dq.to_vec(),
        effort: s.tau.to_vec(),
    };
    let imu = Imu {
        header: header(s.stamp, &f.base),
        orientation: Quaternion::from_wxyz(s.orientation),
        orientation_covariance: [0.0; 9],
        angular_velocity: s.gyro.into(),
        angular_velocity_covariance: [0.0; 9],
        linear_acceleration: s.accel.into(),
        linear_acceleration_covariance: [0.0; 9],
    };
    let image = Image {
        header: header(s.stamp, &f.tactile),
        height: s.rows,
        width: s.cols,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: s.cols,
        data: s.taxels.clone(),
    };
    let contacts = UInt8MultiArray {
        layout: MultiArrayLayout {
            dim: vec![MultiArrayDimension {
                label: "FR,FL,RR,RL".into(),
                size: 4,
                stride: 4,
            }],
            data_offset: 0,
        },
        data: s.contacts.iter().map(|&c| u8::from(c)).collect(),
    };
    let b = s.base_in_odom;
    let odom = Odometry {
        header: header(s.stamp, &f.odom),
        child_frame_id: f.base.clone(),
        pose: PoseWithCovariance {
            pose: Pose {
                position: Point {
                    x: b[0],
                    y: b[1],
                    z: b[2],
                },
                orientation: Quaternion::from_wxyz([b[3], b[4], b[5], b[6]]),
            },
            covariance: [0.0; 36],
        },
        twist: TwistWithCovariance {
            twist: Twist {
                linear: s.lin_vel_in_base.into(),
                angular: Vector3::from(s.gyro),
            },
            covariance: [0.0; 36],
        },
    };
    (js, imu, image, contacts, odom)
}

fn publish_loop(rx: &Receiver<Message>, p: &Publishers, f: &Frames, c: &Counters) {
    let count = |ok: bool| {
        if ok {
            c.published.fetch_add(1, Ordering::Relaxed);
        } else {
            c.errors.fetch_add(1, Ordering::Relaxed);
        }
    };
    let mut mode: Option<Mode> = None;
    let mut mode_sent_ns: u64 = 0;
    let publish_mode = |stamp: Time, m: Mode, sent_ns: &mut u64| {
        let ok = p
            .mode
            .publish(StringMsg {
                data: format!("{m:?}"),
            })
            .is_ok();
        if ok {
            c.modes.fetch_add(1, Ordering::Relaxed);
        }
        count(ok);
        *sent_ns = stamp.unix_ns();
    };
    while let Ok(m) = rx.recv() {
        match m {
            Message::Mode(stamp, m) => {
                mode = Some(m);
                publish_mode(stamp, m, &mut mode_sent_ns);
            }
            Message::Step(s) => {
                let (js, imu, image, contacts, odom) = step_messages(&s, f);
                count(p.joint_states.publish(js).is_ok());
                count(p.imu.publish(imu).is_ok());
                count(p.image.publish(image).is_ok());
                count(p.contacts.publish(contacts).is_ok());
                count(p.odom.publish(odom).is_ok());
                // The mode again each second.
                if let Some(m) = mode
                    && s.stamp.unix_ns().saturating_sub(mode_sent_ns) >= 1_000_000_000
                {
                    publish_mode(s.stamp, m, &mut mode_sent_ns);
                }
            }
        }
    }
}
