//! The `sim_go1` binary driven from this second process exactly as an SDK program drives a Go1:
//! LowCmd datagrams at 500 Hz built byte by byte from the SDK's layout (not with our encoder),
//! the SDK's all-zero datagrams before its first command, then `InitCmdData` (every motor in
//! servo mode with both loops at the stop values), then position targets. The joints must
//! follow, every state's tick must be newer than the last, and each CRC combination must be
//! accepted or rejected as the SDK's directions say.

#![allow(clippy::unwrap_used)]
#![cfg(unix)]

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const LOW_CMD_LEN: usize = 614;
const LOW_STATE_LEN: usize = 807;
const POS_STOP_F: f32 = 2.146e9;
const VEL_STOP_F: f32 = 16000.0;

/// The SDK's CRC: CRC-32/MPEG-2 over the first `words` little-endian words, each fed MSB first.
fn sdk_crc(bytes: &[u8], words: usize) -> u32 {
    let mut crc: u32 = 0xFFFF_FFFF;
    for w in bytes.chunks_exact(4).take(words) {
        for &byte in [w[3], w[2], w[1], w[0]].iter() {
            crc ^= u32::from(byte) << 24;
            for _ in 0..8 {
                crc = if crc & 0x8000_0000 != 0 {
                    (crc << 1) ^ 0x04C1_1DB7
                } else {
                    crc << 1
                };
            }
        }
    }
    crc
}

/// One SDK motor command: (mode, q, dq, tau, kp, kd).
type Motor = (u8, f32, f32, f32, f32, f32);

/// A LowCmd as `UDP::SetSend` + `Send` put it on the wire (comm.h layout, refineCmd scaling),
/// with the plain CRC or the `[encryptCRC]` form.
fn sdk_low_cmd(motors: &[Motor; 12], encrypt: bool) -> [u8; LOW_CMD_LEN] {
    let mut b = [0u8; LOW_CMD_LEN];
    b[0] = 0xFE;
    b[1] = 0xEF;
    b[2] = 0xFF; // LOWLEVEL
    for slot in 0..20 {
        let o = 22 + 27 * slot;
        // InitCmdData: every one of the 20 slots in servo mode at the stop values.
        let (mode, q, dq, tau, kp, kd) = motors
            .get(slot)
            .copied()
            .unwrap_or((0x0A, POS_STOP_F, VEL_STOP_F, 0.0, 0.0, 0.0));
        b[o] = mode;
        b[o + 1..o + 5].copy_from_slice(&q.to_le_bytes());
        b[o + 5..o + 9].copy_from_slice(&dq.to_le_bytes());
        b[o + 9..o + 11].copy_from_slice(&((tau * 256.0) as i16).to_le_bytes());
        b[o + 11..o + 13].copy_from_slice(&((kp * 32.0) as i16).to_le_bytes());
        b[o + 13..o + 15].copy_from_slice(&((kd * 16.0) as i16).to_le_bytes());
    }
    let mut crc = sdk_crc(&b, 152);
    if encrypt {
        crc = (crc ^ 0xEDCA_B9DE).rotate_right(8);
    }
    b[610..614].copy_from_slice(&crc.to_le_bytes());
    b
}

/// What the client reads from a LowState: joint positions (wire order) and the tick.
fn parse_state(b: &[u8]) -> Option<([f32; 12], u32)> {
    if b.len() != LOW_STATE_LEN || b[0..3] != [0xFE, 0xEF, 0xFF] {
        return None;
    }
    let stored = u32::from_le_bytes(b[803..807].try_into().unwrap());
    // The SDK checks a low-level state with the plain CRC.
    if stored != sdk_crc(b, 200) {
        return None;
    }
    let q = std::array::from_fn(|k| {
        let o = 75 + 32 * k + 1;
        f32::from_le_bytes(b[o..o + 4].try_into().unwrap())
    });
    Some((q, u32::from_le_bytes(b[755..759].try_into().unwrap())))
}

struct Sim {
    child: Child,
    addr: SocketAddr,
    stdout: BufReader<std::process::ChildStdout>,
}

fn start_sim(crc: &str) -> Sim {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sim_go1"))
        .args([
            "--addr",
            "127.0.0.1:0",
            "--crc",
            crc,
            "--no-object",
            "--duration-s",
            "60",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut first = String::new();
    stdout.read_line(&mut first).unwrap();
    let addr = first
        .split_whitespace()
        .nth(3)
        .and_then(|a| a.parse().ok())
        .unwrap_or_else(|| panic!("no address in {first:?}"));
    Sim {
        child,
        addr,
        stdout,
    }
}

/// Interrupts the binary as Ctrl-C does and returns its final report line's JSON.
fn interrupt(mut sim: Sim) -> serde_json::Value {
    let pid = sim.child.id().to_string();
    let status = Command::new("kill").args(["-INT", &pid]).status().unwrap();
    assert!(status.success());
    let mut report = None;
    for line in (&mut sim.stdout).lines() {
        let line = line.unwrap();
        if let Some(json) = line.strip_prefix("report: ") {
            report = Some(serde_json::from_str(json).unwrap());
        }
    }
    assert!(sim.child.wait().unwrap().success());
    report.expect("the binary prints its report when interrupted")
}

/// A 500 Hz client loop: sends `cmd(t)` every 2 ms for `seconds` and collects the states.
fn drive(
    socket: &UdpSocket,
    to: SocketAddr,
    seconds: f64,
    mut cmd: impl FnMut(f64) -> [u8; LOW_CMD_LEN],
    states: &mut Vec<([f32; 12], u32)>,
) {
    let start = Instant::now();
    let mut next = start;
    let mut buf = [0u8; 2048];
    while start.elapsed().as_secs_f64() < seconds {
        socket
            .send_to(&cmd(start.elapsed().as_secs_f64()), to)
            .unwrap();
        next += Duration::from_millis(2);
        while let Ok((n, _)) = socket.recv_from(&mut buf) {
            if let Some(s) = parse_state(&buf[..n]) {
                states.push(s);
            }
        }
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
}

fn client() -> UdpSocket {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.set_nonblocking(true).unwrap();
    s
}

const STAND: [f32; 3] = [0.0, 0.75, -1.5];
const CROUCH: [f32; 3] = [0.0, 1.1, -2.2];

fn targets(alpha: f32) -> [f32; 12] {
    std::array::from_fn(|k| CROUCH[k % 3] + alpha * (STAND[k % 3] - CROUCH[k % 3]))
}

fn servo(q: &[f32; 12]) -> [Motor; 12] {
    std::array::from_fn(|k| (0x0A, q[k], 0.0, 0.0, 60.0, 1.5))
}

#[test]
fn an_sdk_client_drives_the_simulated_go1_and_its_joints_follow() {
    for (sim_crc, encrypt) in [("plain", false), ("encrypted", true)] {
        let sim = start_sim(sim_crc);
        let socket = client();
        let mut states = Vec::new();
        // Before the program's first SetSend, the SDK sends its zeroed buffer.
        drive(&socket, sim.addr, 0.1, |_| [0u8; LOW_CMD_LEN], &mut states);
        assert!(
            states.is_empty(),
            "the robot does not answer zeroed datagrams"
        );
        // InitCmdData: servo mode, stop values, zero gains (the motors are limp).
        let init = [(0x0A, POS_STOP_F, VEL_STOP_F, 0.0, 0.0, 0.0); 12];
        drive(
            &socket,
            sim.addr,
            0.3,
            |_| sdk_low_cmd(&init, encrypt),
            &mut states,
        );
        assert!(
            !states.is_empty(),
            "{sim_crc}: the robot answers valid commands"
        );
        // Crouch, then rise to the standing targets over 1 s and hold them for 1.5 s.
        drive(
            &socket,
            sim.addr,
            1.0,
            |_| sdk_low_cmd(&servo(&targets(0.0)), encrypt),
            &mut states,
        );
        let crouched = states.last().unwrap().0;
        drive(
            &socket,
            sim.addr,
            2.5,
            |t| sdk_low_cmd(&servo(&targets((t as f32).min(1.0))), encrypt),
            &mut states,
        );
        let (q, _) = *states.last().unwrap();
        let stand = targets(1.0);
        for k in 0..12 {
            let err = (q[k] - stand[k]).abs();
            assert!(
                err < 0.15,
                "{sim_crc}: joint {k} at {:.3} rad, target {:.3}",
                q[k],
                stand[k]
            );
        }
        // The rise moved the thighs and calves the commanded way (by about 0.35 / 0.7 rad).
        for leg in 0..4 {
            assert!(
                q[3 * leg + 1] < crouched[3 * leg + 1] - 0.2,
                "{sim_crc}: thigh {leg}"
            );
            assert!(
                q[3 * leg + 2] > crouched[3 * leg + 2] + 0.4,
                "{sim_crc}: calf {leg}"
            );
        }
        // Every state's tick is newer than the last one's.
        for w in states.windows(2) {
            assert!(
                w[1].1 > w[0].1,
                "{sim_crc}: tick {} after {}",
                w[1].1,
                w[0].1
            );
        }
        let report = interrupt(sim);
        let count = |k: &str| report[k].as_u64().unwrap();
        assert!(count("rejected_header") >= 40, "{report}");
        assert_eq!(count("rejected_crc"), 0, "{report}");
        assert!(count("commands") >= 1000, "{report}");
        eprintln!(
            "LowCmd {sim_crc} / LowState plain: {} accepted, {} rejected (header {}), {} states",
            count("commands"),
            count("rejected"),
            count("rejected_header"),
            states.len()
        );
    }
}

#[test]
fn a_command_in_the_other_crc_form_is_rejected_and_never_answered() {
    for (sim_crc, encrypt) in [("plain", true), ("encrypted", false)] {
        let sim = start_sim(sim_crc);
        let socket = client();
        let mut states = Vec::new();
        let init = [(0x0A, POS_STOP_F, VEL_STOP_F, 0.0, 0.0, 0.0); 12];
        drive(
            &socket,
            sim.addr,
            0.4,
            |_| sdk_low_cmd(&init, encrypt),
            &mut states,
        );
        assert!(states.is_empty(), "{sim_crc}: no state for a wrong CRC");
        let report = interrupt(sim);
        let (commands, crc) = (
            report["commands"].as_u64().unwrap(),
            report["rejected_crc"].as_u64().unwrap(),
        );
        assert_eq!(commands, 0, "{report}");
        assert!(crc >= 100, "{report}");
        eprintln!(
            "LowCmd {} sent to a {sim_crc} robot: {commands} accepted, {crc} rejected (CRC)",
            if encrypt { "encrypted" } else { "plain" }
        );
    }
}
