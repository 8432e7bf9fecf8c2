//! What a user of the published crates does first, outside the locotouch workspace and on the
//! crates.io releases of every dependency: steps a `BatchEnv`, evaluates the shipped teacher
//! on a few trajectories of the paper's protocol, drives the simulated Go1 over its UDP
//! protocol, records a run in the recording format (and through the MCAP container) and
//! diagnoses it with the discrepancy workflow's sensor tier. Exits non-zero (with what failed) if anything does not hold.
//!
//! `cargo run --manifest-path tests/consumer/Cargo.toml [-- trajectories]` (default 8).

use std::error::Error;
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use locotouch_discrepancy::{
    DiagnosisConfig, SensorEffect, SensorModel, WorldTrace, diagnose, generate_measured,
    scripted_trace,
};
use locotouch_env::recording::{RecordingHeader, RecordingReader, RecordingWriter};
use locotouch_env::training::{EvalConfig, MeanAction, TrainRecipe, evaluate, load_actor_critic};
use locotouch_env::world::{RAPIER_BUILD, RapierBuild};
use locotouch_env::{BatchEnv, EnvConfig};
use locotouch_foxglove::{McapConfig, McapRecorder, read_mcap_recording};
use locotouch_go1::{CrcMode, LowCmd, LowState, SimGo1, SimGo1Config};
use locotouch_policy::Threads;
use locotouch_tactile::ObjectShape;

type Result<T> = std::result::Result<T, Box<dyn Error>>;

fn check(ok: bool, what: String) -> Result<()> {
    if ok { Ok(()) } else { Err(what.into()) }
}

/// A batch of the default transport task stepped with zero actions.
fn batch_env() -> Result<()> {
    let mut batch = BatchEnv::new(EnvConfig::default(), 8, 42)?;
    let mut out = batch.new_step();
    let actions = vec![0.0; 8 * 12];
    let mut reward = 0.0;
    for _ in 0..50 {
        batch.step(&actions, &mut out)?;
        reward += out.reward.iter().sum::<f32>();
    }
    check(reward.is_finite(), format!("batch rewards {reward}"))?;
    check(
        batch.actor_dim() == 348,
        format!("actor dim {}", batch.actor_dim()),
    )?;
    println!(
        "batch_env: 8 worlds x 50 steps, actor {} inputs, reward sum {reward:.3}",
        batch.actor_dim()
    );
    Ok(())
}

/// The shipped teacher from locotouch-models, in the paper's protocol.
fn shipped_teacher(trajectories: usize) -> Result<()> {
    let dir = std::env::temp_dir().join(format!("locotouch-consumer-{}", std::process::id()));
    let teacher = locotouch_models::TEACHER.unpack(&dir.join("teacher"))?;
    let recipe = TrainRecipe::load(&teacher)?;
    let mut net = load_actor_critic(
        &recipe,
        &teacher.join(locotouch_models::TEACHER.checkpoint_file()),
    )?;
    let mut policy = MeanAction {
        net: &mut net,
        threads: Threads::Single,
    };
    let eval = EvalConfig {
        trajectories,
        worlds: trajectories,
        seed: 777,
        ..EvalConfig::default()
    };
    let table = evaluate(&recipe.env, &mut policy, &eval)?;
    let row = table.row();
    println!(
        "shipped_teacher: {trajectories} trajectories a task: B-5s {:.1} %, B-10s {:.1} %, T-5s {:.1} %, T-10s {:.1} % (failures B {:?}, T {:?})",
        row[0], row[1], row[2], row[3], table.balance.failures, table.transport.failures
    );
    // 99-100 % measured on 8,000; a floor that two failures in eight still pass.
    for (k, v) in row.iter().enumerate() {
        check(*v >= 75.0, format!("column {k}: {v:.1} % (table {row:?})"))?;
    }
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}

/// The simulated Go1 on loopback, driven over the SDK's LowCmd / LowState.
fn sim_go1() -> Result<()> {
    let config = SimGo1Config {
        realtime: false,
        ..SimGo1Config::default()
    };
    let addr: SocketAddr = "127.0.0.1:0".parse()?;
    let robot = SimGo1::start_at(config, addr)?;
    let socket = UdpSocket::bind("127.0.0.1:0")?;
    socket.set_read_timeout(Some(Duration::from_secs(5)))?;
    let stand = locotouch_env::default_joint_pos();
    let cmd = LowCmd::position(&locotouch_go1::to_wire_order(&stand), 25.0, 0.5)
        .encode(CrcMode::Plain)?;
    let mut buf = [0u8; 2048];
    let mut ticks = Vec::new();
    for _ in 0..20 {
        socket.send_to(&cmd, robot.addr())?;
        let (n, _) = socket.recv_from(&mut buf)?;
        ticks.push(LowState::decode(&buf[..n])?.tick);
    }
    // The simulation streams a state every step, so the replies can run ahead of the
    // commands it has read: let it read the last ones before it stops (on a loaded machine
    // they wait in its socket for a step or more).
    let waited = std::time::Instant::now();
    while robot.commands() < 20 && waited.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(2));
    }
    let report = robot.stop()?;
    check(
        ticks.windows(2).all(|w| w[1] > w[0]),
        format!("ticks {ticks:?}"),
    )?;
    check(
        report.commands >= 20 && !report.failed,
        format!("{report:?}"),
    )?;
    println!(
        "sim_go1: {} commands, {} states, last tick {} ms",
        report.commands, report.states, report.last_tick
    );
    Ok(())
}

/// A recording with a dead row, written and read back in the recording format, diagnosed.
fn diagnosed_recording() -> Result<()> {
    let shape = ObjectShape::Cylinder {
        radius_m: 0.05,
        length_m: 0.3,
    };
    let rate_hz = 100.0;
    let trace = scripted_trace(shape, 1.0, 4.0, rate_hz, 1)?;
    let truth = SensorModel::baseline().with(&SensorEffect::DeadRow { row: 9 });
    let frames = generate_measured(&truth, &trace, 2)?;
    let header = RecordingHeader {
        sensor: "go1_back_17x13".into(),
        object: shape,
        mass_kg: 1.0,
        rate_hz,
    };
    let mut writer = RecordingWriter::new(Vec::new(), &header)?;
    for f in &frames {
        writer.write(f)?;
    }
    let reader = RecordingReader::new(std::io::Cursor::new(writer.finish()?))?;
    let header = reader.header().clone();
    let back = reader.collect::<std::result::Result<Vec<_>, _>>()?;
    // The same recording through the MCAP container (as Foxglove opens it) and back.
    let path = std::env::temp_dir().join(format!("locotouch-consumer-{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let mut mcap = McapRecorder::create(&path, &header, &McapConfig::default())?;
    for f in &back {
        mcap.write_frame(f);
    }
    mcap.finish()?;
    let (via_header, via_mcap) = read_mcap_recording(&path)?;
    let mcap_bytes = std::fs::metadata(&path)?.len();
    std::fs::remove_file(&path).ok();
    check(
        via_header == header && via_mcap == back,
        "the MCAP container gave other frames back".into(),
    )?;
    let back = via_mcap;
    let trace = WorldTrace::from_frames(&header, &back)?;
    let maps: Vec<_> = back.into_iter().map(|f| f.taxels).collect();
    let config = DiagnosisConfig {
        bootstrap: 10,
        calibrate: false,
        ..DiagnosisConfig::default()
    };
    let d = diagnose(&trace, &maps, rate_hz, &SensorModel::baseline(), &config)?;
    check(
        d.effects == [SensorEffect::DeadRow { row: 9 }],
        format!("named {:?}", d.effects),
    )?;
    println!(
        "diagnosed_recording: {} frames (through MCAP, {mcap_bytes} bytes), named {:?}, gap {:.2} % -> {:.2} %",
        maps.len(),
        d.effects,
        100.0 * d.gap_before,
        100.0 * d.gap_after
    );
    Ok(())
}

fn main() -> Result<()> {
    let trajectories: usize = std::env::args().nth(1).map_or(Ok(8), |a| a.parse())?;
    println!("rapier3d: {RAPIER_BUILD:?}");
    // This program has no [patch]: it must get the crates.io release.
    check(
        RAPIER_BUILD == RapierBuild::Released,
        "expected the released rapier3d".into(),
    )?;
    batch_env()?;
    shipped_teacher(trajectories)?;
    sim_go1()?;
    diagnosed_recording()?;
    println!("consumer: every check held");
    Ok(())
}
