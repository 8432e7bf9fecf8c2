//! MCAP recordings: the recording format inside comes back exactly; bad files are refused
//! with their name; the deployment's sink writes frames, torques, modes and events.

use std::path::PathBuf;

use locotouch_env::recording::{RecordedFrame, RecordingHeader};
use locotouch_foxglove::{
    Compression, McapConfig, McapRecorder, VizError, read_mcap_recording, topics,
};
use locotouch_go1::{Fault, LowState, Mode, RunEvent, RunSink, StepRecord, recorded_frame};
use locotouch_tactile::{ObjectShape, TaxelMap};
use proptest::prelude::*;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("locotouch-foxglove-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

fn header() -> RecordingHeader {
    RecordingHeader {
        sensor: "go1_back_17x13".into(),
        object: ObjectShape::Cylinder {
            radius_m: 0.05,
            length_m: 0.3,
        },
        mass_kg: 1.2,
        rate_hz: 50.0,
    }
}

fn messages(path: &PathBuf) -> Vec<(String, u64, Vec<u8>)> {
    let bytes = std::fs::read(path).expect("read");
    mcap::MessageStream::new(&bytes)
        .expect("mcap")
        .map(|m| {
            let m = m.expect("message");
            (m.channel.topic.clone(), m.log_time, m.data.into_owned())
        })
        .collect()
}

fn arb_frame() -> impl Strategy<Value = RecordedFrame> {
    let f = || -1e3..1e3f64;
    (
        0.0..1e4f64,
        proptest::array::uniform7(f()),
        proptest::collection::vec(any::<bool>(), 221),
        proptest::option::of(proptest::array::uniform12(f())),
        proptest::option::of(proptest::array::uniform12(f())),
        proptest::option::of(proptest::array::uniform3(f())),
        proptest::option::of(proptest::array::uniform4(any::<bool>())),
        proptest::option::of(proptest::array::uniform3(f())),
    )
        .prop_map(|(t_s, pose, bits, q, dq, g, contact, cmd)| RecordedFrame {
            t_s,
            object_in_base: pose,
            taxels: TaxelMap::from_bits(17, 13, bits).expect("17 x 13"),
            q,
            dq,
            q_target: q.map(|q| q.map(|v| 0.5 * v)),
            base_ang_vel: g,
            gravity: g.map(|g| g.map(|v| -v)),
            base_lin_vel: None,
            foot_contact: contact,
            cmd,
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]
    #[test]
    fn an_mcap_recording_gives_back_every_frame_to_the_bit(
        frames in proptest::collection::vec(arb_frame(), 0..40),
        lz4 in any::<bool>(),
    ) {
        let path = scratch(&format!("roundtrip-{}-{lz4}.mcap", frames.len()));
        let config = McapConfig {
            compression: if lz4 { Compression::Lz4 } else { Compression::None },
            // Small chunks: several of them, and frames that straddle none.
            chunk_size_bytes: 8 * 1024,
            ..McapConfig::default()
        };
        let mut rec = McapRecorder::create(&path, &header(), &config).expect("create");
        for f in &frames {
            rec.write_frame(f);
        }
        prop_assert_eq!(rec.frames(), frames.len() as u64);
        rec.finish().expect("finish");
        let (h, back) = read_mcap_recording(&path).expect("read");
        prop_assert_eq!(h, header());
        prop_assert_eq!(back, frames);
        std::fs::remove_file(&path).ok();
    }
}

#[test]
fn an_existing_file_is_not_overwritten() {
    let path = scratch("existing.mcap");
    std::fs::write(&path, b"keep me").expect("write");
    let err = McapRecorder::create(&path, &header(), &McapConfig::default())
        .err()
        .expect("refused");
    assert!(matches!(err, VizError::Foxglove { .. }), "{err}");
    assert!(err.to_string().contains("existing.mcap"), "{err}");
    assert_eq!(std::fs::read(&path).expect("read"), b"keep me");
}

#[test]
fn a_file_that_is_not_a_recording_is_refused_with_its_name() {
    // JSON Lines under an .mcap name: not MCAP.
    let path = scratch("not-mcap.mcap");
    std::fs::write(&path, b"{\"format\":\"locotouch-recording\"}\n").expect("write");
    let err = read_mcap_recording(&path).expect_err("refused");
    assert!(matches!(err, VizError::Mcap { .. }), "{err}");
    assert!(err.to_string().contains("not-mcap.mcap"), "{err}");
    // A missing file: the OS error with the path.
    let err = read_mcap_recording(&scratch("absent.mcap")).expect_err("refused");
    assert!(matches!(err, VizError::Io { .. }), "{err}");
    // A config out of range.
    let bad = McapConfig {
        scene_period_s: 0.0,
        ..McapConfig::default()
    };
    let err = McapRecorder::create(&scratch("bad.mcap"), &header(), &bad)
        .err()
        .expect("refused");
    assert!(err.to_string().contains("scene_period_s"), "{err}");
    // An unknown config field is refused too.
    assert!(serde_json::from_str::<McapConfig>(r#"{"compresion":"lz4"}"#).is_err());
}

#[test]
fn a_run_without_frames_reads_back_as_its_header() {
    let path = scratch("empty.mcap");
    McapRecorder::create(&path, &header(), &McapConfig::default())
        .expect("create")
        .finish()
        .expect("finish");
    let (h, frames) = read_mcap_recording(&path).expect("read");
    assert_eq!(h, header());
    assert!(frames.is_empty());
}

#[test]
fn the_deployments_sink_writes_frames_torques_modes_and_events() {
    let path = scratch("sink.mcap");
    let config = McapConfig {
        start_unix_ns: Some(1_700_000_000_000_000_000),
        ..McapConfig::default()
    };
    let mut sink: Box<dyn RunSink> =
        Box::new(McapRecorder::create(&path, &header(), &config).expect("create"));
    let mut state = LowState::default();
    for (k, m) in state.motors.iter_mut().enumerate() {
        m.q = 0.1 * k as f32;
        m.tau_est = -(k as f32);
    }
    state.imu.quaternion = [1.0, 0.0, 0.0, 0.0];
    state.foot_force = [200; 4];
    let taxels = TaxelMap::zeros(17, 13);
    let targets = [0.3; 12];
    sink.event(
        0.5,
        &RunEvent::Mode {
            mode: Mode::Policy,
            fault: None,
        },
    )
    .expect("event");
    let mut want = Vec::new();
    for k in 0..3 {
        let step = StepRecord {
            t_s: 1.0 + 0.02 * f64::from(k),
            state: &state,
            q_target: &targets,
            taxels: &taxels,
            object_in_base: Some([0.0, 0.0, 0.15, 1.0, 0.0, 0.0, 0.0]),
            cmd: [0.3, 0.0, 0.1],
            mode: Mode::Policy,
            base_in_world: None,
            compute_s: 0.0012,
            low_level: None,
        };
        want.push(recorded_frame(&step));
        sink.record(&step).expect("record");
    }
    sink.event(
        1.2,
        &RunEvent::Mode {
            mode: Mode::Damping,
            fault: Some(Fault::StateTimeout { age_s: 0.2 }),
        },
    )
    .expect("event");
    sink.finish().expect("finish");
    let (_, frames) = read_mcap_recording(&path).expect("read");
    assert_eq!(frames, want);
    let all = messages(&path);
    let on = |topic: &str| all.iter().filter(|m| m.0 == topic).collect::<Vec<_>>();
    // The mode channel: the two changes and each step's mode; the log: two lines, the
    // fault's as an error.
    let modes: Vec<serde_json::Value> = on(topics::MODE)
        .iter()
        .map(|m| serde_json::from_slice(&m.2).expect("json"))
        .collect();
    assert_eq!(modes.len(), 5);
    assert_eq!(modes[0]["mode"], "Policy");
    assert_eq!(modes[4]["mode"], "Damping");
    assert!(
        modes[4]["fault"]
            .as_str()
            .is_some_and(|f| f.contains("StateTimeout"))
    );
    assert_eq!(on(topics::EVENTS).len(), 2);
    // Log times: the configured start plus the run's time.
    let t: Vec<u64> = on(topics::JOINT_STATES).iter().map(|m| m.1).collect();
    assert_eq!(t[0], 1_700_000_001_000_000_000);
    assert_eq!(t[2], 1_700_000_001_040_000_000);
    let timing: serde_json::Value = serde_json::from_slice(&on(topics::TIMING)[0].2).expect("json");
    assert_eq!(timing["policy_compute_s"], 0.0012);
    // Without motion capture the base's pose is estimated: world -> base is present, its
    // height from the stance feet.
    assert_eq!(on(topics::TF).len(), 3);
}
