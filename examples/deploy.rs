//! Deploys a policy on a Go1: the 500 Hz low-level loop, the 50 Hz policy, tactile acquisition
//! and the operator, as on the authors' robot, without ROS or Python.
//!
//! ```sh
//! # The whole stack against the simulated Go1 on 127.0.0.1 (rapier world, object on the back,
//! # simulated skin), driven by a script: stand up, policy, walk forward, lie down.
//! cargo run --release --example deploy -- --robot sim
//! # Record the run for the discrepancy workflow, with a trained student:
//! cargo run --release --example deploy -- --robot sim --checkpoint student.safetensors \
//!     --record run.jsonl
//! # The same run as MCAP for Foxglove too, and served live on ws://127.0.0.1:8765:
//! cargo run --release --example deploy -- --robot sim --checkpoint student.safetensors \
//!     --record run.jsonl --record run.mcap --foxglove 8765
//! # On ROS 2 too (topics joint_states, imu/data, tactile/image, odom, ...; cmd_vel steers):
//! cargo run --release --example deploy -- --robot sim --checkpoint student.safetensors \
//!     --ros2 --operator ros2
//! # A real Go1 (low-level mode entered on the remote; the robot hung up for the first try):
//! cargo run --release --example deploy -- --robot udp://192.168.123.10:8007 \
//!     --checkpoint student.safetensors --tactile /dev/ttyUSB0 --operator remote
//! ```
//!
//! Operators: `script` (the simulated robot's default), `script:transport` (the paper's
//! real-world test: 6 m forward at 0.3 m/s, a 90 degree turn, stop, lie down; with
//! `--seconds 0`), `script:transport-steered` (the same with the heading held on the IMU's yaw
//! during the walk, as the paper's operator steers by eye), `remote` (the Unitree remote, read from
//! the robot's state), `joystick:/dev/input/js0` (a DualSense or Xbox pad), `keyboard` (keys on
//! standard input: `i` stand up, `k` lie down, `j` policy, `l` zero-command policy, `w a s d
//! q e` to steer, `x` to stop), `ros2` (the sticks from ROS 2's `cmd_vel`, stale after 0.5 s;
//! the D-pad from the script on the simulated robot, from the remote on a real one;
//! `ros2:SOURCE` names it). With `--seconds 0` the run ends once the operator has laid
//! the robot down. Without `--checkpoint` the simulated robot runs a freshly
//! initialised (untrained) student: the stack runs end to end, the robot does not walk; a real
//! robot refuses to run without a checkpoint.
//!
//! Prints each thread's timing (rate, jitter, deadline misses), the link's counters, every
//! fault with its time, and the final mode; `--report` writes the same as JSON, `--figure` a
//! PNG of the run (modes, foot contacts, taxels in contact, the front-right leg).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Parser;
use locotouch_env::recording::RecordingReader;
use locotouch_foxglove::{LiveConfig, LiveView, McapConfig, McapRecorder, read_mcap_recording};
use locotouch_go1::{
    Button, Controller, CrcMode, DeployConfig, DeployParts, DeployReport, Deployment, Keyboard,
    Latest, LinuxJoystick, LowState, Mode, OperatorInput, OperatorSource, Recorder, RunSink,
    RunSinks, ScriptedOperator, SerialSensor, SimGo1, SimGo1Config, StudentController,
    TactileSource, UdpLink, UnitreeRemote, load_controller, recorder,
};
use locotouch_policy::{Student, StudentConfig};
use locotouch_ros2::{BridgeConfig, CmdVelConfig, Ros2Bridge, Ros2Config, Ros2Node, Ros2Operator};
use locotouch_tactile::ObjectShape;

#[derive(Parser, Debug)]
#[command(about = "Run the LocoTouch deployment stack on a simulated or a real Go1")]
struct Args {
    /// `sim` (the simulated Go1 on loopback) or `udp://HOST:PORT` (a real one).
    #[arg(long, default_value = "sim")]
    robot: String,
    /// The policy checkpoint (a student, or a proprioceptive actor-critic).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Tactile source: `sim`, a serial device (`/dev/ttyUSB0`), or `none`. Default: `sim` on
    /// the simulated robot, `/dev/ttyUSB0` on a real one (when the policy takes touch).
    #[arg(long)]
    tactile: Option<String>,
    /// Operator: `script`, `remote`, `keyboard`, `joystick:PATH`, or `ros2` (the sticks from
    /// ROS 2's cmd_vel, the D-pad from the script on the simulated robot and the remote on a
    /// real one; `ros2:SOURCE` takes it from SOURCE). Default: `script` on the simulated
    /// robot, `remote` on a real one.
    #[arg(long)]
    operator: Option<String>,
    /// How long to run, s (0: until the operator has laid the robot down: lie-down done and
    /// one more second, so that the run ends cleanly with its report and recording).
    #[arg(long, default_value_t = 12.0)]
    seconds: f64,
    /// Record every policy step here: `.mcap` as MCAP (Foxglove's panels and the recording
    /// format's frames), anything else as the recording format v1 (JSON Lines). Repeat it to
    /// write both.
    #[arg(long)]
    record: Vec<PathBuf>,
    /// Serve the run live over the Foxglove WebSocket protocol on 127.0.0.1 at this port
    /// (Foxglove: "Open connection", ws://127.0.0.1:PORT), thinned to 25 samples a second.
    #[arg(long)]
    foxglove: Option<u16>,
    /// Bridge the run to ROS 2 (joint_states, imu/data, tactile/image, foot_contacts, odom,
    /// supervisor/mode; `--operator ros2` listens on cmd_vel): a node in `--ros2-domain`.
    #[arg(long)]
    ros2: bool,
    /// The ROS 2 domain (ROS_DOMAIN_ID). Default: $ROS_DOMAIN_ID, else 0.
    #[arg(long)]
    ros2_domain: Option<u16>,
    /// The ROS 2 node's namespace (topics under it).
    #[arg(long, default_value = "/")]
    ros2_namespace: String,
    /// Keep the ROS 2 node's traffic on 127.0.0.1 (unicast discovery on loopback; peers need
    /// the same, docs/ros2.md). Without it, ROS 2's normal multicast discovery.
    #[arg(long)]
    ros2_loopback: bool,
    /// Write the reports as JSON here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Draw the run (modes, foot contacts, taxels, FR leg) as a PNG here (needs --record).
    #[arg(long)]
    figure: Option<PathBuf>,
    /// Deployment configuration (JSON of `DeployConfig`; unknown fields are refused).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The CRC form of the LowCmds the robot's firmware expects: `plain` or `encrypted` (states
    /// are always plain).
    #[arg(long, default_value = "plain")]
    crc: String,
    /// Seed of the simulated scene and of the untrained student.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The simulated robot's settings (`SimGo1Config` as JSON, fields left out keep their
    /// defaults; `seed` and `crc` come from the flags): a fixed mass, friction or rotor
    /// inertia to hide from the discrepancy workflow, say
    /// `{"env": {"randomization": {"base_added_mass_kg": [1.5, 1.5]}}}`.
    #[arg(long)]
    sim_config: Option<PathBuf>,
}

fn main() {
    if let Err(e) = run(Args::parse()) {
        eprintln!("deploy: {e}");
        std::process::exit(1);
    }
}

type BoxError = Box<dyn std::error::Error>;

fn operator(
    name: &str,
    seconds: f64,
    stand_s: f64,
    state: &Latest<LowState>,
) -> Result<Box<dyn OperatorSource>, BoxError> {
    Ok(match name {
        "script" => Box::new(sim_script(seconds, stand_s)),
        "script:transport" => Box::new(transport_script(stand_s)),
        "script:transport-steered" => Box::new(SteeredTransport::new(stand_s, state.clone())),
        "remote" => Box::new(UnitreeRemote::new(state.clone())),
        "keyboard" => {
            eprintln!(
                "keys (then Enter): i stand up, k lie down, j policy, l zero-command policy, \
                 w/s a/d q/e steer, x stop"
            );
            Box::new(Keyboard::stdin())
        }
        other => match other.strip_prefix("joystick:") {
            Some(path) => Box::new(LinuxJoystick::open(
                std::path::Path::new(path),
                Default::default(),
            )?),
            None => {
                return Err(format!(
                    "unknown operator {other:?}: script, script:transport, \
                     script:transport-steered, remote, keyboard or joystick:PATH"
                )
                .into());
            }
        },
    })
}

/// The operator holding the D-pad button `b`, sticks released.
fn press(b: Button) -> OperatorInput {
    OperatorInput {
        dpad: Some(b),
        ..OperatorInput::default()
    }
}

/// The simulated robot's operator: stand up at 0.5 s, zero-command policy once standing, the
/// policy a second later, the left stick half forward, released, then lie down before the end.
fn sim_script(seconds: f64, stand_s: f64) -> ScriptedOperator {
    // Without a length the script lies the robot down at 12 s (and the run then ends).
    let end = if seconds > 0.0 { seconds } else { 12.0 };
    let idle = OperatorInput::default();
    let zero_policy_at = 0.5 + stand_s + 0.5;
    let walk_from = zero_policy_at + 1.5;
    let lie_at = (end - stand_s - 0.5).max(walk_from + 0.5);
    let walk_to = lie_at - 0.5;
    ScriptedOperator::new(vec![
        (0.0, idle),
        (0.5, press(Button::Up)),
        (0.6, idle),
        (zero_policy_at, press(Button::Right)),
        (zero_policy_at + 0.1, idle),
        (zero_policy_at + 1.0, press(Button::Left)),
        (zero_policy_at + 1.1, idle),
        (
            walk_from,
            OperatorInput {
                left: [0.0, 0.5],
                ..idle
            },
        ),
        (walk_to, idle),
        (lie_at, press(Button::Down)),
        (lie_at + 0.1, idle),
    ])
}

/// The stick travel that commands `value` of a `max` range through the operator's dead zone
/// (the default 0.1).
fn stick_for(value: f32, max: f32) -> f32 {
    locotouch_go1::OperatorConfig::default().stick_for(value, max)
}

/// The paper's real-world transport test as a script: stand up, load the cylinder (the
/// simulated operator puts it on the standing robot), zero-command policy, then the policy
/// walking forward at 0.3 m/s for 20 s (6 m), turning left in place at 0.4 rad/s for 3.9 s
/// (90 degrees), standing still for 2 s, and lying down. Ends with the lie-down (`--seconds 0`).
fn transport_script(stand_s: f64) -> ScriptedOperator {
    let max = locotouch_go1::OperatorConfig::default().max_command;
    let idle = OperatorInput::default();
    let zero_policy_at = 0.5 + stand_s + 0.5;
    let policy_at = zero_policy_at + 1.0;
    let (walk_from, turn_from) = transport_walk(stand_s);
    debug_assert!((walk_from - (policy_at + 1.0)).abs() < 1e-9);
    let stop_at = turn_from + 3.9;
    let lie_at = stop_at + 2.0;
    ScriptedOperator::new(vec![
        (0.0, idle),
        (0.5, press(Button::Up)),
        (0.6, idle),
        (zero_policy_at, press(Button::Right)),
        (zero_policy_at + 0.1, idle),
        (policy_at, press(Button::Left)),
        (policy_at + 0.1, idle),
        (
            walk_from,
            OperatorInput {
                left: [0.0, stick_for(0.3, max[0])],
                ..idle
            },
        ),
        (
            turn_from,
            OperatorInput {
                // Right stick left = turn left (positive yaw rate).
                right: [-stick_for(0.4, max[2]), 0.0],
                ..idle
            },
        ),
        (stop_at, idle),
        (lie_at, press(Button::Down)),
        (lie_at + 0.1, idle),
    ])
}

/// When the walk of [`transport_script`] starts and ends, s after the first poll.
fn transport_walk(stand_s: f64) -> (f64, f64) {
    let walk_from = 0.5 + stand_s + 0.5 + 2.0;
    (walk_from, walk_from + 20.0)
}

/// [`transport_script`] with the heading held during the walk, as the paper's operator does
/// by eye with the right stick: the IMU's yaw at the start of the walk is the target, and the
/// yaw-rate command is `1.5 (target - yaw)` rad/s, within +-0.4 (a trained policy drifts in
/// heading: the shipped student turns at about -0.07 rad/s under a straight command in its
/// own training environment).
struct SteeredTransport {
    script: ScriptedOperator,
    state: Latest<LowState>,
    walk: (f64, f64),
    started: Option<std::time::Instant>,
    target_yaw: Option<f32>,
}

impl SteeredTransport {
    fn new(stand_s: f64, state: Latest<LowState>) -> Self {
        Self {
            script: transport_script(stand_s),
            state,
            walk: transport_walk(stand_s),
            started: None,
            target_yaw: None,
        }
    }
}

impl OperatorSource for SteeredTransport {
    fn poll(&mut self) -> Result<Option<OperatorInput>, locotouch_go1::RuntimeError> {
        let t = self
            .started
            .get_or_insert_with(std::time::Instant::now)
            .elapsed()
            .as_secs_f64();
        let Some(mut input) = self.script.poll()? else {
            return Ok(None);
        };
        if t >= self.walk.0
            && t < self.walk.1
            && let Some((state, _, _)) = self.state.read()
        {
            let q = state.imu.quaternion; // w, x, y, z
            let yaw =
                (2.0 * (q[0] * q[3] + q[1] * q[2])).atan2(1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
            let target = *self.target_yaw.get_or_insert(yaw);
            let mut err = target - yaw;
            if err > std::f32::consts::PI {
                err -= std::f32::consts::TAU;
            } else if err < -std::f32::consts::PI {
                err += std::f32::consts::TAU;
            }
            let wz = (1.5 * err).clamp(-0.4, 0.4);
            let max = locotouch_go1::OperatorConfig::default().max_command[2];
            // Right stick left = turn left (positive yaw rate).
            input.right[0] = if wz.abs() < 0.01 {
                0.0
            } else {
                -stick_for(wz, max)
            };
        }
        Ok(Some(input))
    }
}

fn run(args: Args) -> Result<(), BoxError> {
    if args.figure.is_some() && args.record.is_empty() {
        return Err("--figure draws from the recording: pass --record too".into());
    }
    let mut config: DeployConfig = match &args.config {
        Some(p) => serde_json::from_str(&std::fs::read_to_string(p)?)
            .map_err(|e| format!("{}: {e}", p.display()))?,
        None => DeployConfig::default(),
    };
    config.udp.crc = args.crc.parse::<CrcMode>()?;
    let sim = args.robot == "sim";
    if sim && args.config.is_none() {
        // The simulated robot shares this machine with the deployment: when the machine stalls
        // (shared virtual machines do, for 40-100 ms), the states stop because the simulation
        // stopped, not because a link failed. The robot's limits stay the default elsewhere.
        let s = &mut config.safety;
        (s.state_timeout_s, s.tactile_timeout_s, s.action_timeout_s) = (0.3, 0.3, 0.3);
        eprintln!(
            "simulated robot: state, tactile and action timeouts relaxed to 0.3 s \
             (the robot's: 0.05 / 0.1 / 0.1; --config to set them)"
        );
    }
    let sim_robot = if sim {
        let base: SimGo1Config = match &args.sim_config {
            Some(p) => serde_json::from_str(&std::fs::read_to_string(p)?)
                .map_err(|e| format!("{}: {e}", p.display()))?,
            None => SimGo1Config::default(),
        };
        let robot = SimGo1::start(SimGo1Config {
            seed: args.seed,
            crc: config.udp.crc,
            ..base
        })?;
        config.udp.robot = robot.addr();
        config.udp.local = SocketAddr::from(([127, 0, 0, 1], 0));
        Some(robot)
    } else {
        let addr = args
            .robot
            .strip_prefix("udp://")
            .ok_or_else(|| format!("--robot {:?}: sim or udp://HOST:PORT", args.robot))?;
        config.udp.robot = addr.parse().map_err(|e| format!("--robot {addr:?}: {e}"))?;
        None
    };
    let proprio_dim = 6 * locotouch_env::PROPRIO_FRAME;
    let controller: Box<dyn Controller> = match &args.checkpoint {
        Some(p) => load_controller(p, proprio_dim)?,
        None if sim => {
            eprintln!(
                "no --checkpoint: an untrained student (seed {}) drives the simulated robot",
                args.seed
            );
            Box::new(StudentController::new(Student::new(StudentConfig {
                seed: args.seed,
                ..StudentConfig::default()
            })?)?)
        }
        None => return Err("a real robot needs a trained policy: pass --checkpoint".into()),
    };
    let tactile_name = args.tactile.clone().unwrap_or_else(|| {
        if controller.tactile_dim() == 0 {
            "none".into()
        } else if sim {
            "sim".into()
        } else {
            "/dev/ttyUSB0".into()
        }
    });
    let tactile: Option<Box<dyn TactileSource>> = match (tactile_name.as_str(), &sim_robot) {
        ("none", _) => None,
        ("sim", Some(robot)) => Some(Box::new(robot.tactile_source())),
        ("sim", None) => return Err("--tactile sim needs --robot sim".into()),
        (path, _) => Some(Box::new(SerialSensor::open(path)?)),
    };
    let link = UdpLink::open(config.udp.clone())?;
    let rate_hz = 1.0 / config.policy.period_s;
    let header = sim_robot
        .as_ref()
        .and_then(|r| r.recording_header(rate_hz))
        .unwrap_or(locotouch_env::recording::RecordingHeader {
            sensor: "go1_back_17x13".into(),
            object: ObjectShape::Cylinder {
                radius_m: 0.05,
                length_m: 0.3,
            },
            mass_kg: 1.0,
            rate_hz,
        });
    let mut sinks: Vec<Box<dyn RunSink>> = Vec::new();
    for path in &args.record {
        if is_mcap(path) {
            sinks.push(Box::new(McapRecorder::create(
                path,
                &header,
                &McapConfig::default(),
            )?));
        } else {
            let file = std::fs::File::create(path)
                .map_err(|e| format!("creating {}: {e}", path.display()))?;
            sinks.push(recorder(Box::new(std::io::BufWriter::new(file)), &header)?);
        }
    }
    if let Some(port) = args.foxglove {
        let live = LiveView::start(
            &header,
            &LiveConfig {
                port,
                ..LiveConfig::default()
            },
        )?;
        println!(
            "live view: ws://127.0.0.1:{} (Foxglove: Open connection)",
            live.port()
        );
        sinks.push(Box::new(live));
    }
    // The remote's bytes come inside the states the low-level loop publishes.
    let state = Latest::new();
    let operator_name = args
        .operator
        .clone()
        .unwrap_or_else(|| if sim { "script" } else { "remote" }.into());
    let ros2_node = if args.ros2 || operator_name.starts_with("ros2") {
        let domain_id = match args.ros2_domain {
            Some(d) => d,
            None => match std::env::var("ROS_DOMAIN_ID") {
                Ok(v) if !v.trim().is_empty() => v
                    .trim()
                    .parse()
                    .map_err(|e| format!("ROS_DOMAIN_ID {v:?}: {e}"))?,
                _ => 0,
            },
        };
        let ros2 = Ros2Config {
            domain_id,
            namespace: args.ros2_namespace.clone(),
            only_networks: if args.ros2_loopback {
                vec![std::net::Ipv4Addr::LOCALHOST.into()]
            } else {
                Vec::new()
            },
            ..Ros2Config::default()
        };
        let node = Ros2Node::open(&ros2)?;
        println!(
            "ROS 2: node {}/{} in domain {domain_id}{}",
            ros2.namespace.trim_end_matches('/'),
            ros2.node_name,
            if args.ros2_loopback {
                " (127.0.0.1 only)"
            } else {
                ""
            }
        );
        Some(node)
    } else {
        None
    };
    let mut bridge_counts = None;
    if args.ros2
        && let Some(node) = &ros2_node
    {
        let bridge = Ros2Bridge::start(node, &BridgeConfig::default())?;
        bridge_counts = Some(bridge.counts_handle());
        sinks.push(Box::new(bridge));
    }
    let recorder: Option<Recorder> =
        (!sinks.is_empty()).then(|| Box::new(RunSinks(sinks)) as Recorder);
    let mut cmd_vel_counts = None;
    let operator = match (operator_name.strip_prefix("ros2"), &ros2_node) {
        (Some(rest), Some(node)) => {
            let buttons = match rest.strip_prefix(':') {
                Some(source) => source.to_string(),
                None if rest.is_empty() => if sim { "script" } else { "remote" }.into(),
                None => return Err(format!("unknown operator {operator_name:?}").into()),
            };
            let cmd_vel = Ros2Operator::new(node, CmdVelConfig::default())?.with_buttons(operator(
                &buttons,
                args.seconds,
                config.safety.interpolation_s,
                &state,
            )?);
            cmd_vel_counts = Some(cmd_vel.counts_handle());
            Box::new(cmd_vel)
        }
        _ => operator(
            &operator_name,
            args.seconds,
            config.safety.interpolation_s,
            &state,
        )?,
    };
    let parts = DeployParts {
        recorder,
        mocap: sim_robot.as_ref().map(SimGo1::mocap),
        base_mocap: sim_robot.as_ref().map(SimGo1::base_mocap),
        state: Some(state),
        ..DeployParts::new(controller, tactile, operator)
    };
    let interpolation_s = config.safety.interpolation_s;
    let deployment = Deployment::start_on(link, config, parts)?;
    println!(
        "deploying on {} (operator {operator_name}, tactile {tactile_name})",
        args.robot
    );
    let start = Instant::now();
    let mut last_mode = None;
    let mut modes: Vec<(f64, String)> = Vec::new();
    let mut loaded = false;
    let mut lying_since: Option<Instant> = None;
    let lie_done = Duration::from_secs_f64(interpolation_s + 1.0);
    if args.seconds <= 0.0 {
        println!("running until the robot has been laid down (D-pad down)");
    }
    // When the loaded object first stopped touching the robot for 0.5 s, and in which mode.
    let mut off_since: Option<f64> = None;
    let mut fell: Option<(f64, String)> = None;
    while args.seconds <= 0.0 || start.elapsed().as_secs_f64() < args.seconds {
        std::thread::sleep(Duration::from_millis(5));
        if args.seconds <= 0.0 && lying_since.is_some_and(|t| t.elapsed() > lie_done) {
            break;
        }
        if loaded
            && fell.is_none()
            && let Some(s) = sim_robot.as_ref().and_then(SimGo1::status)
        {
            let t = start.elapsed().as_secs_f64();
            if s.object_on_robot {
                off_since = None;
            } else if t - *off_since.get_or_insert(t) > 0.5 {
                let mode = modes.last().map_or("-".to_string(), |m| m.1.clone());
                println!(
                    "{t:7.3} s  the object is off the robot (since {:.3} s, in {mode})",
                    off_since.unwrap_or(t)
                );
                fell = Some((off_since.unwrap_or(t), mode));
            }
        }
        if let Some(((mode, fault), _, _)) = deployment.slots().mode.read()
            && last_mode != Some(mode)
        {
            if mode == Mode::Stand
                && let Some(robot) = sim_robot.as_ref().filter(|_| !loaded)
            {
                // The operator loads the standing robot (the object fell while it lay damped).
                robot.place_object_on_back();
                loaded = true;
            }
            last_mode = Some(mode);
            lying_since = (mode == Mode::LieDown).then(Instant::now);
            let t = start.elapsed().as_secs_f64();
            modes.push((t, format!("{mode:?}")));
            match fault {
                Some(f) => println!("{t:7.3} s  {mode:?} ({f:?})"),
                None => println!("{t:7.3} s  {mode:?}"),
            }
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    let report = deployment.stop();
    let status = sim_robot.as_ref().and_then(SimGo1::status);
    print_report(&report, elapsed);
    if let Some(s) = status {
        println!(
            "simulated robot: base height {:.3} m, tilt {:.2} rad, walked to ({:.2}, {:.2}) m \
             ({:.2} m from the start), object on the robot: {} (height {:.3} m){}",
            s.base_height_m,
            s.tilt_rad,
            s.base_xy_m[0],
            s.base_xy_m[1],
            s.base_xy_m[0].hypot(s.base_xy_m[1]),
            s.object_on_robot,
            s.object_height_m,
            match &fell {
                Some((t, mode)) => format!("; off it from {t:.1} s ({mode})"),
                None if loaded => "; on it throughout".to_string(),
                None => String::new(),
            }
        );
    }
    if let Some(robot) = sim_robot {
        let r = robot.stop()?;
        println!(
            "simulated robot: {} steps, {} commands, {} states, {} overruns",
            r.steps, r.commands, r.states, r.overruns
        );
    }
    if let Some(c) = &bridge_counts {
        let c = c.get();
        println!(
            "ROS 2 bridge: {} steps queued, {} dropped, {} messages published ({} modes), {} errors",
            c.steps, c.dropped, c.published, c.modes, c.errors
        );
    }
    if let Some(c) = &cmd_vel_counts {
        let c = c.get();
        println!(
            "cmd_vel: {} twists, {} non-finite refused, {} malformed, {} stale polls",
            c.received, c.non_finite, c.malformed, c.stale_polls
        );
    }
    for path in &args.record {
        println!(
            "recorded {} frames to {}",
            report.policy.recorded_frames,
            path.display()
        );
    }
    if let (Some(figure), Some(record)) = (&args.figure, args.record.first()) {
        let frames = if is_mcap(record) {
            read_mcap_recording(record)?.1
        } else {
            let reader =
                RecordingReader::new(std::io::BufReader::new(std::fs::File::open(record)?))?;
            reader.collect::<Result<Vec<_>, _>>()?
        };
        locotouch_examples::deploy_run(figure, &frames, &modes, elapsed)?;
        println!("figure: {}", figure.display());
    }
    if let Some(path) = &args.report {
        let json = serde_json::json!({
            "seconds": elapsed,
            "low_level": {
                "ticks": report.low_level.ticks,
                "rate_hz": report.low_level.ticks as f64 / elapsed,
                "mean_jitter_s": report.low_level.mean_jitter_s,
                "p50_jitter_s": report.low_level.p50_jitter_s,
                "p99_jitter_s": report.low_level.p99_jitter_s,
                "max_jitter_s": report.low_level.max_jitter_s,
                "overruns": report.low_level.overruns,
                "max_state_latency_s": report.low_level.max_state_latency_s,
                "link": report.low_level.link,
                "faults": report.low_level.faults.iter().map(|(tick, t, f)| serde_json::json!({"tick": tick, "t_s": t, "fault": f})).collect::<Vec<_>>(),
                "final_mode": report.low_level.final_mode,
            },
            "policy": report.policy,
            "tactile": report.tactile,
            "operator": report.operator,
            "ros2": {
                "bridge": bridge_counts.as_ref().map(|c| c.get()),
                "cmd_vel": cmd_vel_counts.as_ref().map(|c| c.get()),
            },
        });
        std::fs::write(path, serde_json::to_string_pretty(&json)?)?;
        println!("report: {}", path.display());
    }
    Ok(())
}

fn is_mcap(path: &std::path::Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

fn print_report(r: &DeployReport, elapsed: f64) {
    let l = &r.low_level;
    println!("--- {elapsed:.1} s");
    println!(
        "low-level loop: {:.1} Hz ({} ticks), jitter mean {:.0} us, max {:.1} ms, {} overruns, state latency max {:.1} ms",
        l.ticks as f64 / elapsed,
        l.ticks,
        l.mean_jitter_s * 1e6,
        l.max_jitter_s * 1e3,
        l.overruns,
        l.max_state_latency_s * 1e3
    );
    println!(
        "link: sent {}, received {}, timeouts {}, rejected {}, stale {}, foreign {}",
        l.link.sent,
        l.link.received,
        l.link.timeouts,
        l.link.rejected,
        l.link.stale,
        l.link.foreign
    );
    let p = &r.policy;
    println!(
        "policy: {:.1} Hz ({} periods), {} steps, jitter mean {:.0} us, max {:.1} ms, compute mean {:.2} ms, max {:.2} ms, {} deadline misses, {} resets, {} errors",
        p.ticks as f64 / elapsed,
        p.ticks,
        p.steps,
        p.mean_jitter_s * 1e6,
        p.max_jitter_s * 1e3,
        p.mean_compute_s * 1e3,
        p.max_compute_s * 1e3,
        p.deadline_misses,
        p.resets,
        p.errors
    );
    if let Some(e) = &p.last_error {
        println!("policy error: {e}");
    }
    if let Some(t) = &r.tactile {
        println!(
            "tactile: {:.1} maps/s ({} maps), longest gap {:.1} ms, {} errors{}",
            t.rate_hz,
            t.maps,
            t.max_gap_s * 1e3,
            t.errors,
            t.last_error
                .as_ref()
                .map(|e| format!(" (last: {e})"))
                .unwrap_or_default()
        );
    }
    println!(
        "operator: {} polls, {} presses, {} errors",
        r.operator.polls, r.operator.presses, r.operator.errors
    );
    for (tick, t, f) in &l.faults {
        println!("fault at {t:.3} s (tick {tick}): {f:?}");
    }
    println!("final mode: {:?}", l.final_mode);
}
