//! A simulated Unitree Go1 that any low-level Go1 program can drive over UDP.
//!
//! ```text
//! cargo run --release -p locotouch-examples --bin sim_go1 -- --addr 127.0.0.1:8007
//! cargo run --release -p locotouch-examples --bin sim_go1 -- --crc encrypted --no-object
//! cargo run --release -p locotouch-examples --bin sim_go1 -- --record run.jsonl --duration-s 30
//! # MCAP for Foxglove as well, and the scene live on ws://127.0.0.1:8765:
//! cargo run --release -p locotouch-examples --bin sim_go1 -- --record run.jsonl \
//!     --record run.mcap --foxglove 8765
//! ```
//!
//! It listens where the robot's motion controller listens (default `127.0.0.1:8007`, the
//! low-level port), speaks the SDK's LowCmd / LowState (unitree_legged_sdk 3.8 wire format),
//! answers whichever client sent the newest valid command and runs in real time at 500 Hz, on
//! `locotouch-env`'s rapier scene (with a cylinder on the back unless `--no-object`).
//!
//! **Pointing an SDK program at it**: only the IP and port change. In C++,
//! `UDP udp(LOWLEVEL, 8090, "127.0.0.1", 8007);` instead of `UDP udp(LOWLEVEL, 8090,
//! "192.168.123.10", 8007);` (the Python binding takes the same arguments); our own
//! `deploy --robot udp://127.0.0.1:8007` likewise (with its tactile source and operator). `--crc` is the form the LowCmds
//! must carry: `plain` (the SDK's default) or `encrypted` (the SDK's `[encryptCRC]`,
//! free-dog-sdk's default); states always carry the plain CRC, which is what the SDK checks.
//! The SDK's all-zero datagrams before its first `SetSend` are counted as rejected (header) and
//! not answered, as a bad packet is on the robot.
//!
//! The first line on stdout is `sim_go1 listening on <addr> ...` (with `--addr ...:0`, the port
//! the system chose). Then a status line a second: the motor mode, base height, commands
//! received, states sent, rejected datagrams by cause (length, header, CRC) and the last tick.
//! On exit (`--duration-s`, Ctrl-C or SIGTERM) it prints `report: {json}` with the final counts
//! and closes the recordings (`--record`: the recording format of `locotouch_env::recording`,
//! or MCAP for a `.mcap` path, both sampled at `--record-hz`; the MCAP adds the simulator's
//! base pose, so the scene walks in Foxglove's 3D panel). `--foxglove PORT` serves the same
//! channels live (thinned to 25 samples a second) on 127.0.0.1.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use clap::Parser;
use locotouch_env::Task;
use locotouch_env::recording::RecordingWriter;
use locotouch_foxglove::{LiveConfig, LiveView, McapConfig, McapRecorder, Sample};
use locotouch_go1::{CrcMode, MODE_DAMPING, MODE_SERVO, SimGo1, SimGo1Config, SimReport};

type Error = Box<dyn std::error::Error>;

#[derive(Parser, Debug)]
#[command(about = "A simulated Go1 on the SDK's low-level UDP protocol")]
struct Args {
    /// Address and port to listen on (port 0: any free port; the first line says which).
    #[arg(long, default_value = "127.0.0.1:8007")]
    addr: SocketAddr,
    /// CRC form the LowCmds carry: plain or encrypted (states are always plain).
    #[arg(long, default_value = "plain")]
    crc: CrcMode,
    /// No object on the robot's back.
    #[arg(long)]
    no_object: bool,
    /// Seed of the scene (object size, mass, friction; robot masses).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Raw foot-force counts per newton of vertical ground force.
    #[arg(long, default_value_t = 4.0)]
    foot_force_scale: f32,
    /// Write the run to this file (needs the object): MCAP for `.mcap`, the recording format
    /// (JSON Lines) otherwise. Repeat it to write both.
    #[arg(long)]
    record: Vec<PathBuf>,
    /// Serve the run live over the Foxglove WebSocket protocol on 127.0.0.1 at this port.
    #[arg(long)]
    foxglove: Option<u16>,
    /// Frames per second of the recording.
    #[arg(long, default_value_t = 50.0)]
    record_hz: f64,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    duration_s: Option<f64>,
}

fn mode_name(mode: u8, commands: u64) -> &'static str {
    match mode {
        _ if commands == 0 => "no command",
        MODE_SERVO => "servo",
        MODE_DAMPING => "damping",
        _ => "other",
    }
}

fn main() -> Result<(), Error> {
    let args = Args::parse();
    if !(args.record_hz > 0.0 && args.record_hz.is_finite()) {
        return Err(format!("--record-hz {}: must be positive", args.record_hz).into());
    }
    let mut config = SimGo1Config {
        crc: args.crc,
        seed: args.seed,
        foot_force_counts_per_n: args.foot_force_scale,
        ..SimGo1Config::default()
    };
    if args.no_object {
        config.env.task = Task::LocomotionOnly;
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = Arc::clone(&stop);
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))?;
    }
    let sim = SimGo1::start_at(config, args.addr)?;
    let header = || {
        sim.recording_header(args.record_hz).ok_or(
            "--record and --foxglove need the object on the back (the recording describes it)",
        )
    };
    let (mut jsonl, mut mcap) = (Vec::new(), Vec::new());
    for path in &args.record {
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
        {
            mcap.push(McapRecorder::create(
                path,
                &header()?,
                &McapConfig::default(),
            )?);
        } else {
            let file = File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
            jsonl.push(RecordingWriter::new(BufWriter::new(file), &header()?)?);
        }
    }
    let mut live = match args.foxglove {
        Some(port) => Some(LiveView::start(
            &header()?,
            &LiveConfig {
                port,
                ..LiveConfig::default()
            },
        )?),
        None => None,
    };
    // Frames are published from the first call to `frames()` on: only when something takes them.
    let sources =
        (!args.record.is_empty() || live.is_some()).then(|| (sim.frames(), sim.base_mocap()));
    let mut out = std::io::stdout();
    writeln!(
        out,
        "sim_go1 listening on {} (LowCmd CRC {}, LowState CRC plain; {})",
        sim.addr(),
        args.crc.name(),
        if args.no_object {
            "no object"
        } else {
            "a cylinder on the back"
        }
    )?;
    if let Some(l) = &live {
        writeln!(
            out,
            "live view: ws://127.0.0.1:{} (Foxglove: Open connection)",
            l.port()
        )?;
    }
    out.flush()?;
    let start = Instant::now();
    let end = args
        .duration_s
        .map(|s| start + Duration::from_secs_f64(s.max(0.0)));
    let frame_period = Duration::from_secs_f64(1.0 / args.record_hz);
    let (mut next_status, mut next_frame) = (start + Duration::from_secs(1), start);
    let mut frames_written = 0u64;
    let mut last_frame_seq = None;
    while !stop.load(Ordering::Relaxed) && end.is_none_or(|e| Instant::now() < e) {
        let now = Instant::now();
        if let Some((frames, base)) = &sources
            && now >= next_frame
        {
            next_frame += frame_period;
            if let Some((frame, _, seq)) = frames.read()
                && last_frame_seq != Some(seq)
            {
                last_frame_seq = Some(seq);
                for w in &mut jsonl {
                    w.write(&frame)?;
                }
                let sample = Sample {
                    base_in_world: base.read().map(|(p, _, _)| p),
                    ..Sample::frame(&frame)
                };
                for m in &mut mcap {
                    m.write(&sample);
                }
                if let Some(l) = live.as_mut() {
                    l.offer(&sample);
                }
                frames_written += 1;
            }
        }
        if now >= next_status {
            next_status += Duration::from_secs(1);
            let c = sim.counts();
            let status = sim.status().unwrap_or_default();
            writeln!(
                out,
                "t {:6.1} s | {:10} | base {:.3} m | commands {} | states {} | rejected \
                 length {} header {} crc {} | tick {}",
                status.time_s,
                mode_name(status.last_mode, c.commands),
                status.base_height_m,
                c.commands,
                c.states,
                c.rejected_length,
                c.rejected_header,
                c.rejected_crc,
                c.last_tick
            )?;
            out.flush()?;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let report: SimReport = sim.stop()?;
    for w in jsonl {
        w.finish()?.flush()?;
    }
    for m in mcap {
        m.finish()?;
    }
    if let Some(l) = live.take() {
        let (sent, skipped) = l.counts();
        writeln!(
            out,
            "live view: {sent} samples sent, {skipped} thinned or unwatched"
        )?;
        l.stop();
    }
    writeln!(
        out,
        "stopped after {:.1} s: {} commands, {} states, rejected {} (length {}, header {}, \
         crc {}), {} overruns{}",
        start.elapsed().as_secs_f64(),
        report.commands,
        report.states,
        report.rejected,
        report.rejected_length,
        report.rejected_header,
        report.rejected_crc,
        report.overruns,
        if args.record.is_empty() {
            String::new()
        } else {
            let names: Vec<_> = args
                .record
                .iter()
                .map(|p| p.display().to_string())
                .collect();
            format!(", {frames_written} frames in {}", names.join(" and "))
        }
    )?;
    writeln!(out, "report: {}", serde_json::to_string(&report)?)?;
    out.flush()?;
    Ok(())
}
