//! The runtime's pieces one by one: the operator's sources and command thread, the tactile
//! thread over the board's serial protocol, the policy thread's observation and controllers.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::io::Write;
use std::sync::mpsc;
use std::time::Duration;

use locotouch_env::{ActionMap, NUM_JOINTS, default_joint_pos};
use locotouch_go1::{
    Button, Controller, JsEvent, Keyboard, Latest, LinuxJoystick, LoopSlots, LowState, Mode,
    OperatorConfig, OperatorInput, OperatorSource, PolicyConfig, Read, RemoteState, RuntimeError,
    ScriptedOperator, SerialSensor, StudentController, TactileConfig, TactileSource,
    load_controller, proprio_frame, spawn_operator, spawn_policy, spawn_tactile,
};
use locotouch_policy::{Student, StudentConfig};
use locotouch_tactile::{CalibrationConfig, MemoryTransport, RawFrame, TaxelMap};

#[test]
fn sticks_pass_the_dead_zone_and_scale_to_the_transport_ranges() {
    let c = OperatorConfig::default();
    let cmd = |lx: f32, ly: f32, rx: f32| {
        c.command(&OperatorInput {
            dpad: None,
            left: [lx, ly],
            right: [rx, 0.0],
        })
    };
    assert_eq!(cmd(0.05, -0.09, 0.1), [0.0, 0.0, 0.0]);
    let full = cmd(-1.0, 1.0, 1.0);
    assert!((full[0] - 0.5).abs() < 1e-6);
    assert!((full[1] - 0.25).abs() < 1e-6, "stick left is +y");
    assert!(
        (full[2] + std::f32::consts::FRAC_PI_4).abs() < 1e-6,
        "stick right turns right"
    );
    // Just past the dead zone starts from zero, not from 10 %.
    assert!(cmd(0.0, 0.11, 0.0)[0] < 0.01);
    assert_eq!(cmd(0.0, f32::NAN, 0.0), [0.0, 0.0, 0.0]);
}

#[test]
fn the_unitree_remote_is_decoded_from_its_bytes() {
    let mut b = [0u8; 40];
    // Byte 3 bit 7: left; byte 3 bit 4: up wins when both are held.
    b[3] = 1 << 7;
    b[4..8].copy_from_slice(&0.5f32.to_le_bytes());
    b[20..24].copy_from_slice(&(-0.25f32).to_le_bytes());
    let r = RemoteState::decode(&b).unwrap();
    assert_eq!(r.dpad(), Some(Button::Left));
    assert_eq!((r.lx, r.ly), (0.5, -0.25));
    b[3] |= 1 << 4;
    assert_eq!(RemoteState::decode(&b).unwrap().dpad(), Some(Button::Up));
    b[8..12].copy_from_slice(&f32::NAN.to_le_bytes());
    assert!(RemoteState::decode(&b).is_none(), "a NaN stick is refused");
    assert!(RemoteState::decode(&b[..10]).is_none());
    // Through the state slot the low-level loop publishes.
    let slot = Latest::new();
    let mut remote = locotouch_go1::UnitreeRemote::new(slot.clone());
    assert_eq!(remote.poll().unwrap(), None);
    let mut ok = [0u8; 40];
    ok[3] = 1 << 6; // down
    slot.publish(LowState {
        wireless_remote: ok.to_vec(),
        ..LowState::default()
    });
    assert_eq!(remote.poll().unwrap().unwrap().dpad, Some(Button::Down));
}

fn js(value: i16, kind: u8, number: u8) -> [u8; 8] {
    let mut b = [0u8; 8];
    b[4..6].copy_from_slice(&value.to_le_bytes());
    b[6] = kind;
    b[7] = number;
    b
}

#[test]
fn a_linux_gamepad_folds_its_events_into_sticks_and_the_dpad() {
    assert_eq!(
        JsEvent::decode(&js(-5, 2, 3)),
        JsEvent {
            time_ms: 0,
            value: -5,
            kind: 2,
            number: 3
        }
    );
    let (reader, mut writer) = std::io::pipe().unwrap();
    let mut pad = LinuxJoystick::from_reader(reader, Default::default());
    // Left stick pushed up (y axis negative), hat pressed left, a button (ignored).
    for e in [js(-32767, 2, 1), js(-32767, 2 | 0x80, 6), js(1, 1, 0)] {
        writer.write_all(&e).unwrap();
    }
    std::thread::sleep(Duration::from_millis(200));
    let i = pad.poll().unwrap().unwrap();
    assert_eq!(i.dpad, Some(Button::Left));
    assert!((i.left[1] - 1.0).abs() < 1e-4, "{i:?}");
    // Unplugged: polls fail.
    drop(writer);
    std::thread::sleep(Duration::from_millis(200));
    assert!(pad.poll().is_err());
}

#[test]
fn keys_steer_and_press() {
    let (tx, rx) = mpsc::channel();
    let mut k = Keyboard::from_lines(rx);
    tx.send("ww".into()).unwrap();
    tx.send("j".into()).unwrap();
    let i = k.poll().unwrap().unwrap();
    assert_eq!(i.dpad, Some(Button::Left));
    assert!((i.left[1] - 0.5).abs() < 1e-6);
    let i = k.poll().unwrap().unwrap();
    assert_eq!(i.dpad, None, "a press is one edge");
    tx.send("x".into()).unwrap();
    assert_eq!(k.poll().unwrap().unwrap().left, [0.0, 0.0]);
}

#[test]
fn the_command_thread_hands_on_each_press_once_and_the_sticks_as_a_command() {
    // Each press held 0.3 s: longer than a stall of this shared machine.
    let stick = OperatorInput {
        dpad: None,
        left: [0.0, 1.0],
        right: [0.0, 0.0],
    };
    let up = OperatorInput {
        dpad: Some(Button::Up),
        ..stick
    };
    let script = ScriptedOperator::new(vec![(0.0, up), (0.3, stick), (0.5, up), (0.8, stick)]);
    let (buttons, command) = (Latest::new(), Latest::new());
    let h = spawn_operator(
        script,
        OperatorConfig::default(),
        buttons.clone(),
        command.clone(),
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    let r = h.stop();
    assert_eq!(r.presses, 2, "{r:?}");
    match buttons.try_read() {
        Read::Value { value, seq, .. } => assert_eq!((value, seq), (Button::Up, 1)),
        other => panic!("{other:?}"),
    }
    let (c, _, _) = command.read().unwrap();
    assert!((c[0] - 0.5).abs() < 1e-6, "{c:?}");
    assert!(
        spawn_operator(
            ScriptedOperator::new(vec![]),
            OperatorConfig {
                rate_hz: 0.0,
                ..OperatorConfig::default()
            },
            Latest::new(),
            Latest::new()
        )
        .is_err()
    );
}

fn frame(pressed: &[usize]) -> RawFrame {
    let mut counts = vec![300u16; 17 * 13];
    for &k in pressed {
        counts[k] = 400;
    }
    RawFrame::from_counts(17, 13, counts).unwrap()
}

#[test]
fn the_tactile_thread_calibrates_then_publishes_and_goes_stale_when_unplugged() {
    let mut board = MemoryTransport::new();
    let calibration = CalibrationConfig {
        baseline_frames: 5,
        ..CalibrationConfig::default()
    };
    for _ in 0..5 {
        board.push_frame(&frame(&[]));
    }
    for _ in 0..3 {
        board.push_frame(&frame(&[0, 100]));
    }
    // After the last frame the board stops answering: unplugged.
    let sensor = SerialSensor::new(board, 17, 13, Duration::from_millis(5), calibration).unwrap();
    assert_eq!(sensor.shape(), (17, 13));
    let slot = Latest::new();
    let h = spawn_tactile(sensor, TactileConfig::default(), slot.clone());
    std::thread::sleep(Duration::from_millis(200));
    let r = h.stop();
    assert_eq!((r.maps, r.empty), (3, 5), "{r:?}");
    assert!(r.errors > 3, "the silent board is counted: {r:?}");
    let (map, at, _): (TaxelMap, _, _) = slot.read().unwrap();
    assert_eq!(map.count_active(), 2);
    assert!(map.bits()[0] && map.bits()[100]);
    assert!(
        at.elapsed() > Duration::from_millis(100),
        "no new map since"
    );
}

#[test]
fn the_observation_is_the_environments_frame_of_the_robots_state() {
    let map = ActionMap {
        default_joint_pos: default_joint_pos(),
        ..ActionMap::default()
    };
    let mut s = LowState::default();
    for (k, m) in s.motors.iter_mut().enumerate() {
        m.q = default_joint_pos()[k] + 0.01 * k as f32;
        m.dq = -(k as f32);
    }
    let (sn, cs) = (0.1f32.sin(), 0.1f32.cos());
    s.imu.quaternion = [cs, sn, 0.0, 0.0]; // rolled 0.2 rad
    s.imu.gyroscope = [0.5, 0.0, -0.5];
    let last = [0.1; NUM_JOINTS];
    let f = proprio_frame(&s, &map, &last, [0.3, 0.0, 0.1]);
    assert_eq!(f.command, [0.3, 0.0, 0.1]);
    assert_eq!(f.base_ang_vel_in_base, [0.5, 0.0, -0.5]);
    assert!(
        (f.projected_gravity_in_base[1] + 0.2f32.sin()).abs() < 1e-5,
        "{f:?}"
    );
    for k in 0..NUM_JOINTS {
        assert!((f.joint_pos_rel[k] - 0.01 * k as f32).abs() < 1e-6);
        assert_eq!(f.joint_vel[k], -(k as f32));
    }
    assert_eq!(f.last_action, last);
}

#[test]
fn a_saved_student_loads_and_acts_like_the_original() {
    let student = Student::new(StudentConfig {
        seed: 9,
        ..StudentConfig::default()
    })
    .unwrap();
    let dir = std::env::temp_dir().join(format!("locotouch_go1_ck_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("student.safetensors");
    let mut meta = BTreeMap::new();
    meta.insert("kind".to_string(), "student".to_string());
    meta.insert(
        "config".to_string(),
        serde_json::to_string(&student.config).unwrap(),
    );
    locotouch_policy::checkpoint::save(&path, &student, &[], &meta).unwrap();
    let mut loaded = load_controller(&path, 270).unwrap();
    let mut original = StudentController::new(student).unwrap();
    assert_eq!((loaded.proprio_dim(), loaded.tactile_dim()), (270, 442));
    let proprio: Vec<f32> = (0..270).map(|k| (k as f32 * 0.37).sin()).collect();
    let tactile: Vec<f32> = (0..442).map(|k| f32::from(k % 7 == 0)).collect();
    let (mut a, mut b) = ([0.0; 12], [0.0; 12]);
    for _ in 0..3 {
        loaded.act(&proprio, &tactile, &mut a).unwrap();
        original.act(&proprio, &tactile, &mut b).unwrap();
        assert_eq!(a, b);
    }
    // The GRU carries memory; a reset forgets it.
    let mut fresh = load_controller(&path, 270).unwrap();
    let mut c = [0.0; 12];
    fresh.act(&proprio, &tactile, &mut c).unwrap();
    assert_ne!(a, c, "three steps of memory change the action");
    loaded.reset();
    loaded.act(&proprio, &tactile, &mut a).unwrap();
    assert_eq!(a, c);
    // Something else is refused with a reason.
    meta.insert("kind".to_string(), "pendulum".to_string());
    locotouch_policy::checkpoint::save(&path, &original_student(), &[], &meta).unwrap();
    let e = load_controller(&path, 270).err().unwrap();
    assert!(e.to_string().contains("kind"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

fn original_student() -> Student {
    Student::new(StudentConfig::default()).unwrap()
}

struct Wide;

impl Controller for Wide {
    fn name(&self) -> &str {
        "wide"
    }
    fn proprio_dim(&self) -> usize {
        300
    }
    fn tactile_dim(&self) -> usize {
        0
    }
    fn reset(&mut self) {}
    fn act(&mut self, _: &[f32], _: &[f32], _: &mut [f32; 12]) -> Result<(), RuntimeError> {
        Ok(())
    }
}

#[test]
fn a_policy_that_does_not_fit_the_observation_is_refused_before_it_runs() {
    let e = spawn_policy(
        Wide,
        PolicyConfig::default(),
        ActionMap::default(),
        LoopSlots::default(),
        Latest::new(),
        None,
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("300"), "{e}");
    // A tactile student without a tactile stream.
    let student = StudentController::new(original_student()).unwrap();
    let e = spawn_policy(
        student,
        PolicyConfig::default(),
        ActionMap::default(),
        LoopSlots::default(),
        Latest::new(),
        None,
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("touch"), "{e}");
}

#[test]
fn the_policy_thread_runs_only_in_policy_mode_and_resets_on_entry() {
    let slots = LoopSlots {
        tactile: Some(Latest::new()),
        ..LoopSlots::default()
    };
    slots
        .tactile
        .as_ref()
        .unwrap()
        .publish(TaxelMap::zeros(17, 13));
    slots.state.publish(LowState::default());
    slots.mode.publish((Mode::Stand, None));
    let student = StudentController::new(original_student()).unwrap();
    let h = spawn_policy(
        student,
        PolicyConfig::default(),
        ActionMap::default(),
        slots.clone(),
        Latest::new(),
        None,
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(
        slots.actions.try_read(),
        Read::Empty,
        "standing: no actions"
    );
    slots.mode.publish((Mode::Policy, None));
    std::thread::sleep(Duration::from_millis(150));
    slots.mode.publish((Mode::Stand, None));
    std::thread::sleep(Duration::from_millis(250));
    slots.mode.publish((Mode::ZeroCommandPolicy, None));
    std::thread::sleep(Duration::from_millis(150));
    let r = h.stop();
    assert_eq!(r.resets, 2, "{r:?}");
    assert!(r.steps >= 6, "{r:?}");
    assert!(matches!(slots.actions.try_read(), Read::Value { .. }));
}
