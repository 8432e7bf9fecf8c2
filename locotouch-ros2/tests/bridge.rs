//! The bridge and the cmd_vel operator against a second, independent ROS 2 node in this
//! process (its own DDS participant), all on 127.0.0.1. The interoperability with another DDS
//! implementation (Cyclone DDS) is python/tests/test_ros2.py.

use std::time::{Duration, Instant};

use locotouch_go1::{LowState, Mode, OperatorSource, RunSink, StepRecord};
use locotouch_ros2::msg::{Image, Imu, JointState, Odometry, StringMsg, Twist, Vector3};
use locotouch_ros2::{
    BridgeConfig, CmdVelConfig, Ros2Bridge, Ros2Config, Ros2Error, Ros2Node, Ros2Operator, topics,
};
use locotouch_tactile::TaxelMap;
use ros2_client::QosProfile;
use ros2_client::qos::{Durability, History, WhenFull};

/// A state with every joint, the IMU and the feet set to recognisable values.
fn state(k: usize) -> LowState {
    let mut s = LowState::default();
    for (j, m) in s.motors.iter_mut().enumerate() {
        m.q = 0.1 * j as f32 + 0.001 * k as f32;
        m.dq = -0.2 * j as f32;
        m.tau_est = 0.5 + j as f32;
    }
    s.imu.quaternion = [1.0, 0.0, 0.0, 0.0];
    s.imu.gyroscope = [0.01, -0.02, 0.03 * k as f32];
    s.imu.accelerometer = [0.0, 0.0, 9.81];
    s.foot_force = [200, 10, 200, 10];
    s
}

fn taxels() -> TaxelMap {
    let mut t = TaxelMap::zeros(17, 13);
    t.bits_mut()[0] = true;
    t.bits_mut()[17 * 13 - 1] = true;
    t
}

/// Polls `f` until it gives something or `timeout` passes.
fn wait_for<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if let Some(v) = f() {
            return Some(v);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    None
}

#[test]
fn a_second_node_receives_every_topic_with_the_steps_values() {
    let bridge_node = Ros2Node::open(&Ros2Config::loopback(61)).unwrap();
    let peer = Ros2Node::open(&Ros2Config {
        node_name: "peer".into(),
        ..Ros2Config::loopback(61)
    })
    .unwrap();
    let sensor = QosProfile::subscription_default().history(History::KeepLast { depth: 50 });
    let js = peer
        .subscription::<JointState>(topics::JOINT_STATES, &sensor)
        .unwrap();
    let imu = peer.subscription::<Imu>(topics::IMU, &sensor).unwrap();
    let image = peer
        .subscription::<Image>(topics::TACTILE_IMAGE, &sensor)
        .unwrap();
    let odom = peer
        .subscription::<Odometry>(topics::ODOM, &sensor)
        .unwrap();
    let latched = QosProfile::subscription_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::TransientLocal);
    let mode = peer
        .subscription::<StringMsg>(topics::MODE, &latched)
        .unwrap();

    let mut bridge = Box::new(Ros2Bridge::start(&bridge_node, &BridgeConfig::default()).unwrap());
    let counts = bridge.counts_handle();
    let map = taxels();
    let target = [0.0f32; 12];
    // Publish until the peer has matched and received (discovery takes a moment).
    let mut k = 0;
    let got = wait_for(Duration::from_secs(20), || {
        let s = state(k);
        let step = StepRecord {
            t_s: 0.02 * k as f64,
            state: &s,
            q_target: &target,
            taxels: &map,
            object_in_base: None,
            cmd: [0.0; 3],
            mode: Mode::Policy,
            base_in_world: Some([1.0, 2.0, 0.3, 1.0, 0.0, 0.0, 0.0]),
            compute_s: 0.001,
            low_level: None,
        };
        bridge.record(&step).unwrap();
        k += 1;
        std::thread::sleep(Duration::from_millis(20));
        js.take().ok().flatten()
    });
    let (msg, _) = got.expect("the peer never received a JointState");
    assert_eq!(msg.name[0], "FR_hip_joint");
    assert_eq!(msg.name.len(), 12);
    // Some step k: position j = 0.1 j + 0.001 k exactly as the f32 state held it.
    let k_seen = ((msg.position[0] as f32) / 0.001).round() as usize;
    let s = state(k_seen);
    for j in 0..12 {
        assert_eq!(msg.position[j], f64::from(s.motors[j].q), "joint {j}");
        assert_eq!(msg.velocity[j], f64::from(s.motors[j].dq));
        assert_eq!(msg.effort[j], f64::from(s.motors[j].tau_est));
    }
    let (m, _) = wait_for(Duration::from_secs(5), || imu.take().ok().flatten()).unwrap();
    assert_eq!(m.header.frame_id, "base");
    assert_eq!(m.linear_acceleration.z, f64::from(9.81f32));
    assert_eq!(m.orientation.w, 1.0);
    let (m, _) = wait_for(Duration::from_secs(5), || image.take().ok().flatten()).unwrap();
    assert_eq!((m.height, m.width, m.step), (17, 13, 13));
    assert_eq!(m.encoding, "mono8");
    assert_eq!(m.header.frame_id, "tactile");
    assert_eq!(m.data.len(), 221);
    assert_eq!((m.data[0], m.data[1], m.data[220]), (255, 0, 255));
    let (m, _) = wait_for(Duration::from_secs(5), || odom.take().ok().flatten()).unwrap();
    assert_eq!(
        (m.header.frame_id.as_str(), m.child_frame_id.as_str()),
        ("odom", "base")
    );
    assert_eq!(m.pose.pose.position.x, 1.0);
    assert_eq!(m.pose.pose.position.y, 2.0);
    let (m, _) = wait_for(Duration::from_secs(5), || mode.take().ok().flatten()).unwrap();
    assert_eq!(m.data, "Policy");
    RunSink::finish(bridge).unwrap();
    let c = counts.get();
    assert_eq!(c.steps, k as u64);
    assert_eq!(c.dropped, 0);
    assert_eq!(c.errors, 0);
    // Five sensor topics a step, and the mode.
    assert!(c.modes >= 1, "{c:?}");
    assert_eq!(c.published, 5 * c.steps + c.modes, "{c:?}");
}

#[test]
fn cmd_vel_drives_the_operator_and_a_stale_command_is_zero() {
    let robot = Ros2Node::open(&Ros2Config::loopback(62)).unwrap();
    let teleop = Ros2Node::open(&Ros2Config {
        node_name: "teleop".into(),
        ..Ros2Config::loopback(62)
    })
    .unwrap();
    let config = CmdVelConfig {
        timeout_s: 0.3,
        ..CmdVelConfig::default()
    };
    let mut op = Ros2Operator::new(&robot, config.clone()).unwrap();
    let counts = op.counts_handle();
    let publisher = teleop
        .publisher::<Twist>(
            topics::CMD_VEL,
            &QosProfile::publisher_default().reliability_best_effort(),
        )
        .unwrap();
    let twist = Twist {
        linear: Vector3 {
            x: 0.3,
            y: 0.1,
            z: 0.0,
        },
        angular: Vector3 {
            x: 0.0,
            y: 0.0,
            z: -0.2,
        },
    };
    let input = wait_for(Duration::from_secs(20), || {
        publisher.publish(twist).unwrap();
        op.poll().unwrap().filter(|i| i.left != [0.0; 2])
    })
    .expect("no cmd_vel reached the operator");
    let cmd = config.operator.command(&input);
    for (got, want) in cmd.iter().zip([0.3f32, 0.1, -0.2]) {
        assert!((got - want).abs() < 1e-5, "{cmd:?}");
    }
    assert_eq!(input.dpad, None);
    // A NaN twist is refused: the command stays the last good one.
    let mut bad = twist;
    bad.linear.x = f64::NAN;
    publisher.publish(bad).unwrap();
    wait_for(Duration::from_secs(5), || {
        let _ = op.poll().unwrap();
        (counts.get().non_finite > 0).then_some(())
    })
    .expect("the NaN twist never arrived");
    // Silence: after the timeout the operator gives a zero command.
    std::thread::sleep(Duration::from_millis(400));
    let input = op.poll().unwrap().unwrap();
    assert_eq!(config.operator.command(&input), [0.0; 3]);
    let c = counts.get();
    assert!(c.received >= 1 && c.stale_polls >= 1, "{c:?}");
    assert_eq!(c.malformed, 0);
}

#[test]
fn a_full_queue_drops_steps_instead_of_waiting() {
    let node = Ros2Node::open(&Ros2Config::loopback(63)).unwrap();
    let mut bridge = Ros2Bridge::start(
        &node,
        &BridgeConfig {
            rate_hz: 1e6,
            queue: 1,
        },
    )
    .unwrap();
    let map = taxels();
    let target = [0.0f32; 12];
    let s = state(0);
    for k in 0..2000 {
        let step = StepRecord {
            t_s: 1e-3 * k as f64,
            state: &s,
            q_target: &target,
            taxels: &map,
            object_in_base: None,
            cmd: [0.0; 3],
            mode: Mode::Stand,
            base_in_world: None,
            compute_s: 0.0,
            low_level: None,
        };
        bridge.idle(&step).unwrap();
    }
    let c = bridge.finish();
    // Every step was queued or dropped, none waited for; what was queued was published.
    assert_eq!(c.steps + c.dropped, 2000, "{c:?}");
    assert_eq!(c.published, 5 * c.steps + c.modes, "{c:?}");
    assert_eq!(c.errors, 0);
}

#[test]
fn bad_settings_are_refused_with_their_name() {
    let node = Ros2Node::open(&Ros2Config::loopback(64)).unwrap();
    let e = Ros2Bridge::start(
        &node,
        &BridgeConfig {
            rate_hz: 0.0,
            ..BridgeConfig::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(e, Ros2Error::Config { what, .. } if what.contains("rate_hz")),
        "{e}"
    );
    let e = Ros2Operator::new(
        &node,
        CmdVelConfig {
            timeout_s: f64::NAN,
            ..CmdVelConfig::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("timeout_s"), "{e}");
    let e = Ros2Node::open(&Ros2Config {
        namespace: "/bad ns".into(),
        ..Ros2Config::loopback(64)
    })
    .unwrap_err();
    assert!(matches!(e, Ros2Error::Name { .. }), "{e}");
    // Config files refuse unknown fields.
    let e = serde_json::from_str::<Ros2Config>(r#"{"domain": 3}"#).unwrap_err();
    assert!(e.to_string().contains("unknown field"), "{e}");
}
