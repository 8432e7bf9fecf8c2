//! A simulated Go1 on loopback (feature `sim`): a thread that speaks LowCmd / LowState over UDP
//! on 127.0.0.1, backed by a `locotouch-env` transport scene (the rapier world with the object
//! on the back and the simulated skin). The deployment stack cannot tell it from the robot's
//! motion controller, so `deploy --robot sim` runs every thread of the real deployment.
//!
//! Each step (500 Hz, in real time by default) takes the newest valid LowCmd, runs each motor's
//! servo law (`tau + kp (q - q_meas) + kd (dq - dq_meas)`; a `q` or `dq` at the SDK's stop
//! values switches that term off, see [`position_loop_off`]; mode 0x00 is a passive damper),
//! steps the world, and answers the client that sent the command with a LowState: joints in
//! wire order, the IMU (orientation, base-frame gyroscope, accelerometer, roll-pitch-yaw), foot
//! forces and a millisecond tick of the simulated time, strictly increasing from state to state.
//! Commands carry the CRC form of [`SimGo1Config::crc`]; states always carry the plain CRC, as
//! the SDK expects (see [`CrcMode`]). The skin's binary map is offered as a tactile stream
//! ([`SimGo1::tactile_source`]), which can be unplugged.
//!
//! [`SimGo1::start_at`] binds any address, such as the robot's own `192.168.123.10:8007` or
//! `127.0.0.1:8007`: an SDK program drives it with only its IP and port changed (the
//! `sim_go1` binary of the examples crate runs it alone).

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use locotouch_env::recording::{RecordedFrame, RecordingHeader};
use locotouch_env::world::MotorCommand;
use locotouch_env::{EnvConfig, NUM_JOINTS, TransportEnv};
use locotouch_tactile::TaxelMap;

use crate::error::RuntimeError;
use crate::protocol::{
    CrcMode, LowCmd, LowState, MODE_SERVO, MotorState, ProtocolError, from_wire_order,
    position_loop_off, rotate_into_body, to_wire_order, velocity_loop_off,
};
use crate::runtime::{Latest, Read, wait_for};
use crate::tactile_loop::TactileSource;

/// Parameters of the simulated robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimGo1Config {
    /// The scene: robot, object distribution, skin (its physics step is replaced by `dt_s`).
    /// Default: the environment's transport task with tactile observations, on the Go1's own
    /// actuator limits (the model file's torques, unitree_ros' velocities).
    pub env: EnvConfig,
    /// State period, s (at least 0.001: the tick counts milliseconds). Default 0.002 (the
    /// Go1's 500 Hz).
    pub dt_s: f32,
    /// Physics steps per state period, each running the motors' servo law again (the motors'
    /// own loop is far faster than 500 Hz). Default 2: explicit damping at Kd 2 (the stand-up
    /// gains) on an unloaded calf, whose rotor inertia is not modelled, is unstable at 2 ms and
    /// stable at 1 ms.
    pub substeps: usize,
    /// Run in real time (false: as fast as possible, for tests that do not time). Default true.
    pub realtime: bool,
    /// CRC form the LowCmds must carry (states always carry the plain CRC, as the SDK
    /// expects). Default plain.
    pub crc: CrcMode,
    /// Damping of a motor in mode 0x00, N m s / rad (assumed; the Go1's is not published).
    /// Default 1.
    pub damping_kd: f32,
    /// Raw foot-force counts per newton of vertical ground force (assumed). Default 4.
    pub foot_force_counts_per_n: f32,
    /// Seed of the scene's randomisation.
    pub seed: u64,
}

impl Default for SimGo1Config {
    fn default() -> Self {
        Self {
            env: EnvConfig {
                // The robot's own actuators (the model file's torques, 23.7 / 23.7 / 35.55 N m,
                // and unitree_ros' velocity limits), not the authors' training actuator.
                physics: locotouch_env::world::PhysicsConfig {
                    torque_limit_nm: None,
                    velocity_limit_rad_s: [30.1, 30.1, 20.06],
                    ..locotouch_env::world::PhysicsConfig::default()
                },
                ..EnvConfig::default()
            },
            dt_s: 0.002,
            substeps: 2,
            realtime: true,
            crc: CrcMode::Plain,
            damping_kd: 1.0,
            foot_force_counts_per_n: 4.0,
            seed: 0,
        }
    }
}

/// What the simulated robot is doing, published every step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SimStatus {
    /// Simulated time, s.
    pub time_s: f64,
    /// Base height above the ground, m.
    pub base_height_m: f32,
    /// Base position on the ground plane (world x, y), m: where the robot has walked to.
    pub base_xy_m: [f32; 2],
    /// Tilt of the base from upright, rad.
    pub tilt_rad: f32,
    /// Whether the object touches the robot.
    pub object_on_robot: bool,
    /// The object's height, m (0 without an object).
    pub object_height_m: f32,
    /// Mode byte of motor 0 in the last command applied.
    pub last_mode: u8,
}

/// Counts of the simulated robot.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SimReport {
    /// Physics steps run.
    pub steps: u64,
    /// Valid commands received.
    pub commands: u64,
    /// Datagrams rejected, all causes (`rejected_length + rejected_header + rejected_crc`).
    pub rejected: u64,
    /// Datagrams of another length than a LowCmd's 614 bytes.
    pub rejected_length: u64,
    /// LowCmd-sized datagrams without the `FE EF FF` header (the SDK's all-zero datagrams
    /// before its first command are these).
    pub rejected_header: u64,
    /// LowCmds whose CRC is not in the configured form.
    pub rejected_crc: u64,
    /// States sent.
    pub states: u64,
    /// Tick of the last state sent, ms of simulated time.
    pub last_tick: u32,
    /// Steps that started more than one period late (real-time mode).
    pub overruns: u64,
    /// Whether the simulation stopped on an error.
    pub failed: bool,
}

struct Shared {
    stop: AtomicBool,
    mute: AtomicBool,
    sensor_connected: AtomicBool,
    place_object: AtomicBool,
    commands: AtomicU64,
    counts: Latest<SimReport>,
    want_frames: AtomicBool,
}

/// A running simulated Go1.
pub struct SimGo1 {
    addr: SocketAddr,
    shared: Arc<Shared>,
    tactile: Latest<TaxelMap>,
    status: Latest<SimStatus>,
    thread: Option<JoinHandle<SimReport>>,
    error: Arc<std::sync::Mutex<Option<String>>>,
    shape: (usize, usize),
    mocap: Latest<[f64; 7]>,
    base_mocap: Latest<[f64; 7]>,
    header: Option<RecordingHeader>,
    frames: Latest<RecordedFrame>,
}

impl std::fmt::Debug for SimGo1 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimGo1").field("addr", &self.addr).finish()
    }
}

/// The servo law of one motor for a command (wire fields), as [`MotorCommand`].
fn motor_command(m: &crate::protocol::MotorCmd, damping_kd: f32) -> MotorCommand {
    if m.mode != MODE_SERVO {
        return MotorCommand {
            kd: damping_kd,
            ..MotorCommand::default()
        };
    }
    let mut c = MotorCommand {
        q_rad: m.q,
        dq_rad_s: m.dq,
        kp: m.kp,
        kd: m.kd,
        tau_ff_nm: m.tau,
    };
    if position_loop_off(m.q) {
        c.q_rad = 0.0;
        c.kp = 0.0;
    }
    if velocity_loop_off(m.dq) {
        c.dq_rad_s = 0.0;
        c.kd = 0.0;
    }
    c
}

impl SimGo1 {
    /// Builds the scene, binds 127.0.0.1 on a free port and starts stepping.
    pub fn start(config: SimGo1Config) -> Result<Self, RuntimeError> {
        Self::start_at(config, SocketAddr::from(([127, 0, 0, 1], 0)))
    }

    /// Builds the scene, binds `addr` (port 0: a free one; see [`SimGo1::addr`]) and starts
    /// stepping. States go to whichever client sent the newest valid command.
    pub fn start_at(config: SimGo1Config, addr: SocketAddr) -> Result<Self, RuntimeError> {
        if !(config.dt_s > 0.0 && config.dt_s.is_finite()) || config.substeps == 0 {
            return Err(RuntimeError::config(
                "sim dt_s / substeps",
                format!("{} s / {} must be positive", config.dt_s, config.substeps),
            ));
        }
        if config.dt_s < 0.001 {
            return Err(RuntimeError::config(
                "sim dt_s",
                format!(
                    "{} s: the state period must be at least 1 ms, the tick's unit, for ticks \
                     to increase from state to state",
                    config.dt_s
                ),
            ));
        }
        let mut env_cfg = config.env.clone();
        env_cfg.physics.dt_s = config.dt_s / config.substeps as f32;
        env_cfg.observations.tactile = true;
        let mut env = TransportEnv::new(env_cfg, config.seed)?;
        env.reset(None)?;
        let shape = (env.tactile_map().rows(), env.tactile_map().cols());
        let header = env.recording_header();
        let socket = UdpSocket::bind(addr)
            .map_err(|e| RuntimeError::io("binding the simulated robot", e))?;
        socket
            .set_nonblocking(true)
            .map_err(|e| RuntimeError::io("setting up the simulated robot's socket", e))?;
        let addr = socket
            .local_addr()
            .map_err(|e| RuntimeError::io("reading the simulated robot's address", e))?;
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            mute: AtomicBool::new(false),
            sensor_connected: AtomicBool::new(true),
            place_object: AtomicBool::new(false),
            commands: AtomicU64::new(0),
            counts: Latest::new(),
            want_frames: AtomicBool::new(false),
        });
        let tactile = Latest::new();
        let status = Latest::new();
        let mocap = Latest::new();
        let base_mocap = Latest::new();
        let error = Arc::new(std::sync::Mutex::new(None));
        let (sh, err) = (Arc::clone(&shared), Arc::clone(&error));
        let frames = Latest::new();
        let out = Outputs {
            tactile: tactile.clone(),
            status: status.clone(),
            mocap: mocap.clone(),
            base_mocap: base_mocap.clone(),
            frames: frames.clone(),
        };
        let thread = std::thread::spawn(move || {
            let mut report = SimReport::default();
            if let Err(e) = run(env, socket, &config, &sh, &out, &mut report) {
                report.failed = true;
                *err.lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner) = Some(e.to_string());
            }
            report
        });
        Ok(Self {
            addr,
            shared,
            tactile,
            status,
            thread: Some(thread),
            error,
            shape,
            mocap,
            base_mocap,
            header,
            frames,
        })
    }

    /// Where to send LowCmds.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stops sending states (the simulation goes on): a dead state stream.
    pub fn set_mute(&self, mute: bool) {
        self.shared.mute.store(mute, Ordering::Relaxed);
    }

    /// Plugs or unplugs the simulated tactile sensor.
    pub fn set_sensor_connected(&self, connected: bool) {
        self.shared
            .sensor_connected
            .store(connected, Ordering::Relaxed);
    }

    /// Puts the object back on the robot's back, centred and at rest (an operator loading the
    /// standing robot), at the next step.
    pub fn place_object_on_back(&self) {
        self.shared.place_object.store(true, Ordering::Relaxed);
    }

    /// Valid commands received so far.
    pub fn commands(&self) -> u64 {
        self.shared.commands.load(Ordering::Relaxed)
    }

    /// The counts so far (published every step; the final ones come from [`SimGo1::stop`]).
    pub fn counts(&self) -> SimReport {
        self.shared
            .counts
            .read()
            .map(|(r, _, _)| r)
            .unwrap_or_default()
    }

    /// The newest status (`None` before the first step).
    pub fn status(&self) -> Option<SimStatus> {
        self.status.read().map(|(s, _, _)| s)
    }

    /// The object's pose in the base frame `[x, y, z, qw, qx, qy, qz]`, published every step:
    /// what a motion-capture system gives on the real robot.
    pub fn mocap(&self) -> Latest<[f64; 7]> {
        self.mocap.clone()
    }

    /// The base's pose in the world `[x, y, z, qw, qx, qy, qz]` (m; the z axis up), published
    /// every step: the simulator's truth, as motion capture of the base gives on a real robot.
    pub fn base_mocap(&self) -> Latest<[f64; 7]> {
        self.base_mocap.clone()
    }

    /// The simulated robot's full state as a frame of the recording format, published every
    /// step from the first call on: time since the start (s), the object's pose in the base
    /// frame, the skin's map, joints, the commanded joint targets (absent while a motor's
    /// position loop is off or it is not in servo mode), base rates, gravity, the base's
    /// velocity and foot contacts; no velocity command. Sample it at the rate of a recording
    /// and write it with [`locotouch_env::recording::RecordingWriter`] under
    /// [`SimGo1::recording_header`].
    pub fn frames(&self) -> Latest<RecordedFrame> {
        self.shared.want_frames.store(true, Ordering::Relaxed);
        self.frames.clone()
    }

    /// The header for a recording of this scene's object at `rate_hz` (`None` without one).
    pub fn recording_header(&self, rate_hz: f64) -> Option<RecordingHeader> {
        self.header
            .clone()
            .map(|h| RecordingHeader { rate_hz, ..h })
    }

    /// The skin as a tactile stream for the runtime's tactile thread.
    pub fn tactile_source(&self) -> SimTactile {
        SimTactile {
            maps: self.tactile.clone(),
            shared: Arc::clone(&self.shared),
            last_seq: None,
            shape: self.shape,
        }
    }

    /// Stops the simulation and returns its counts, or the error that stopped it.
    pub fn stop(mut self) -> Result<SimReport, RuntimeError> {
        self.shared.stop.store(true, Ordering::Relaxed);
        let report = self
            .thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        let e = self
            .error
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        match e {
            Some(e) => Err(RuntimeError::config("simulated robot", e)),
            None => Ok(report),
        }
    }
}

impl Drop for SimGo1 {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// What the simulation thread publishes.
struct Outputs {
    tactile: Latest<TaxelMap>,
    status: Latest<SimStatus>,
    mocap: Latest<[f64; 7]>,
    base_mocap: Latest<[f64; 7]>,
    frames: Latest<RecordedFrame>,
}

fn run(
    mut env: TransportEnv,
    socket: UdpSocket,
    config: &SimGo1Config,
    shared: &Shared,
    out: &Outputs,
    report: &mut SimReport,
) -> Result<(), RuntimeError> {
    let period = Duration::from_secs_f64(f64::from(config.dt_s));
    let started = Instant::now();
    let mut next = started + period;
    let mut buf = [0u8; 2048];
    let mut peer: Option<SocketAddr> = None;
    let mut cmd: Option<LowCmd> = None;
    let mut last_vel_w = env.world().robot_state().base_lin_vel_w;
    let sim_t0 = env.world().time_s();
    let tactile_period = 1.0 / 40.0;
    // The state period in whole microseconds (the tick's unit is 1 ms; at least 1 us).
    let period_us = ((f64::from(config.dt_s) * 1e6).round() as u64).max(1);
    let mut sim_us: u64 = 0;
    let mut next_tactile = 0.0;
    while !shared.stop.load(Ordering::Relaxed) {
        if config.realtime {
            let at = wait_for(&mut next, period);
            if at > next {
                report.overruns += 1;
            }
        }
        // Newest valid command.
        loop {
            match socket.recv_from(&mut buf) {
                Ok((n, from)) => match LowCmd::decode(&buf[..n], config.crc) {
                    Ok(c) => {
                        cmd = Some(c);
                        peer = Some(from);
                        report.commands += 1;
                        shared.commands.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(e) => {
                        report.rejected += 1;
                        match e {
                            ProtocolError::Length { .. } => report.rejected_length += 1,
                            ProtocolError::Header { .. } => report.rejected_header += 1,
                            _ => report.rejected_crc += 1,
                        }
                    }
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                // ICMP "port unreachable" from a client that went away: keep going.
                Err(_) => break,
            }
        }
        let wire: [MotorCommand; NUM_JOINTS] = match &cmd {
            Some(c) => std::array::from_fn(|k| motor_command(&c.motors[k], config.damping_kd)),
            None => {
                [MotorCommand {
                    kd: config.damping_kd,
                    ..MotorCommand::default()
                }; NUM_JOINTS]
            }
        };
        // Wire order to the environment's order, per field.
        let field = |f: fn(&MotorCommand) -> f32| from_wire_order(&wire.map(|c| f(&c)));
        let (q, dq, kp, kd, tau) = (
            field(|c| c.q_rad),
            field(|c| c.dq_rad_s),
            field(|c| c.kp),
            field(|c| c.kd),
            field(|c| c.tau_ff_nm),
        );
        let motors: [MotorCommand; NUM_JOINTS] = std::array::from_fn(|k| MotorCommand {
            q_rad: q[k],
            dq_rad_s: dq[k],
            kp: kp[k],
            kd: kd[k],
            tau_ff_nm: tau[k],
        });
        // Physics does not pause: after a stall of this process, catch up (at most 25 steps).
        let periods = if config.realtime {
            let behind = started.elapsed().as_secs_f64() - (env.world().time_s() - sim_t0);
            ((behind / f64::from(config.dt_s)).floor() as usize).clamp(1, 25)
        } else {
            1
        };
        let steps = periods * config.substeps;
        if shared.place_object.swap(false, Ordering::Relaxed)
            && let Err(e) = env.place_object_on_back()
        {
            return Err(e.into());
        }
        for _ in 0..steps {
            env.step_motors(&motors)?;
            report.steps += 1;
        }
        let s = env.world().robot_state();
        let time_s = env.world().time_s();
        // The state.
        let quat = s.base_quat_wxyz;
        let gyro = rotate_into_body(quat, s.base_ang_vel_w);
        let dt = config.dt_s * periods as f32;
        let acc_w: [f32; 3] = std::array::from_fn(|i| (s.base_lin_vel_w[i] - last_vel_w[i]) / dt);
        last_vel_w = s.base_lin_vel_w;
        // An accelerometer reads specific force: acceleration minus gravity.
        let g = env.world().config().gravity_m_s2;
        let accel = rotate_into_body(quat, [acc_w[0], acc_w[1], acc_w[2] + g]);
        let [w, x, y, z] = quat;
        let rpy = [
            (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y)),
            (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin(),
            (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)),
        ];
        let (wq, wdq, wtau) = (
            to_wire_order(&s.q),
            to_wire_order(&s.dq),
            to_wire_order(&s.tau),
        );
        // The controller's tick: milliseconds of simulated time, counted in whole periods so
        // that it grows by at least one period (2 ms) from one state to the next, whatever the
        // wall clock does (a rounded wall clock repeats ticks on a loaded machine).
        sim_us += period_us * periods as u64;
        let tick = (sim_us / 1000) as u32;
        let mut state = LowState {
            tick,
            ..LowState::default()
        };
        state.imu.quaternion = quat;
        state.imu.gyroscope = gyro;
        state.imu.accelerometer = accel;
        state.imu.rpy = rpy;
        for k in 0..NUM_JOINTS {
            state.motors[k] = MotorState {
                mode: cmd.as_ref().map_or(0, |c| c.motors[k].mode),
                q: wq[k],
                dq: wdq[k],
                tau_est: wtau[k],
                ..MotorState::default()
            };
        }
        let contacts = env.contacts();
        state.foot_force = contacts.foot_force_z_n.map(|f| {
            (f.max(0.0) * config.foot_force_counts_per_n)
                .round()
                .min(f32::from(i16::MAX)) as i16
        });
        if let Some(to) = peer
            && !shared.mute.load(Ordering::Relaxed)
            && socket.send_to(&state.encode(), to).is_ok()
        {
            report.states += 1;
            report.last_tick = tick;
        }
        shared.counts.publish(*report);
        if time_s >= next_tactile {
            next_tactile += tactile_period;
            if shared.sensor_connected.load(Ordering::Relaxed) {
                out.tactile.publish(env.tactile_map().clone());
            }
        }
        let (p, [qw, qx, qy, qz]) = (s.base_pos_w.map(f64::from), quat.map(f64::from));
        out.base_mocap.publish([p[0], p[1], p[2], qw, qx, qy, qz]);
        if let Some(iso) = env.object_in_base() {
            let (t, q) = (iso.translation.vector, iso.rotation.quaternion());
            out.mocap.publish([t.x, t.y, t.z, q.w, q.i, q.j, q.k]);
        }
        if shared.want_frames.load(Ordering::Relaxed) {
            let servo = cmd.as_ref().is_some_and(|c| {
                c.motors
                    .iter()
                    .all(|m| m.mode == MODE_SERVO && !position_loop_off(m.q))
            });
            out.frames.publish(RecordedFrame {
                t_s: time_s - sim_t0,
                q_target: servo.then(|| q.map(f64::from)),
                cmd: None,
                ..env.recorded_frame()
            });
        }
        let object = env.world().object_state();
        out.status.publish(SimStatus {
            time_s,
            base_height_m: s.base_pos_w[2],
            base_xy_m: [s.base_pos_w[0], s.base_pos_w[1]],
            tilt_rad: (-rotate_into_body(quat, [0.0, 0.0, -1.0])[2])
                .clamp(-1.0, 1.0)
                .acos(),
            object_on_robot: contacts.object_on_robot,
            object_height_m: object.map_or(0.0, |o| o.pos_w[2]),
            last_mode: cmd.as_ref().map_or(0, |c| c.motors[0].mode),
        });
    }
    Ok(())
}

/// The simulated skin as a [`TactileSource`]: each new map the simulator publishes (40 Hz of
/// simulated time); an error while the sensor is unplugged.
#[derive(Clone)]
pub struct SimTactile {
    maps: Latest<TaxelMap>,
    shared: Arc<Shared>,
    last_seq: Option<u64>,
    shape: (usize, usize),
}

impl std::fmt::Debug for SimTactile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimTactile")
            .field("shape", &self.shape)
            .finish()
    }
}

impl TactileSource for SimTactile {
    fn shape(&self) -> (usize, usize) {
        self.shape
    }

    fn next_map(&mut self, map: &mut TaxelMap) -> Result<bool, RuntimeError> {
        // Wait up to 50 ms for a new map, as a serial read waits for the board.
        let deadline = Instant::now() + Duration::from_millis(50);
        loop {
            if !self.shared.sensor_connected.load(Ordering::Relaxed) {
                return Err(RuntimeError::io(
                    "reading the simulated sensor",
                    std::io::Error::new(std::io::ErrorKind::NotConnected, "sensor unplugged"),
                ));
            }
            if let Read::Value { value, seq, .. } = self.maps.try_read()
                && self.last_seq != Some(seq)
            {
                self.last_seq = Some(seq);
                *map = value;
                return Ok(true);
            }
            if Instant::now() >= deadline {
                return Ok(false);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}
