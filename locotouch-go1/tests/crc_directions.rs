//! The CRC's two directions on both sides of our stack, as the SDK has them: a LowCmd carries
//! the plain or the encrypted CRC, a LowState always the plain one. Every combination of the
//! link's form and the simulated robot's form, counted.

#![allow(clippy::unwrap_used)]

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use locotouch_go1::{CrcMode, LowCmd, SimGo1, SimGo1Config, UdpConfig, UdpLink};

/// Sends 50 commands from a link in `link_crc` to a robot in `robot_crc`; returns
/// (commands the robot accepted, commands it rejected for their CRC, states the link accepted,
/// datagrams the link rejected).
fn exchange(link_crc: CrcMode, robot_crc: CrcMode) -> (u64, u64, u64, u64) {
    let (sim, mut link) = rig(link_crc, robot_crc, true);
    let cmd = LowCmd::default();
    for _ in 0..50 {
        link.send(&cmd).unwrap();
        // A robot stepping as fast as it can sends states faster than they are read: take a
        // few per command, not all.
        for _ in 0..4 {
            if link.recv().unwrap().is_none() {
                break;
            }
        }
    }
    // Let the robot read the last datagrams, then drain the states still in flight.
    let until = Instant::now() + Duration::from_millis(200);
    while Instant::now() < until {
        let _ = link.recv().unwrap();
    }
    let report = sim.stop().unwrap();
    let stats = link.stats();
    (
        report.commands,
        report.rejected_crc,
        stats.received,
        stats.rejected,
    )
}

/// A simulated robot stepping as fast as it can, and a link to it.
fn rig(link_crc: CrcMode, robot_crc: CrcMode, reject_stale_ticks: bool) -> (SimGo1, UdpLink) {
    let sim = SimGo1::start(SimGo1Config {
        crc: robot_crc,
        realtime: false,
        ..SimGo1Config::default()
    })
    .unwrap();
    let link = UdpLink::open(UdpConfig {
        robot: sim.addr(),
        local: SocketAddr::from(([127, 0, 0, 1], 0)),
        recv_timeout: Duration::from_millis(5),
        crc: link_crc,
        reject_stale_ticks,
    })
    .unwrap();
    (sim, link)
}

#[test]
fn commands_in_either_form_get_plain_states_that_the_link_accepts() {
    for mode in [CrcMode::Plain, CrcMode::Encrypted] {
        let (accepted, bad_crc, states, link_rejected) = exchange(mode, mode);
        eprintln!(
            "link {} -> robot {}: robot accepted {accepted}, rejected {bad_crc} (CRC); link \
             accepted {states} states, rejected {link_rejected}",
            mode.name(),
            mode.name()
        );
        assert_eq!((accepted, bad_crc), (50, 0), "{mode:?}");
        assert!(states > 0, "{mode:?}: no state accepted");
        assert_eq!(
            link_rejected, 0,
            "{mode:?}: states must carry the plain CRC"
        );
    }
}

#[test]
fn a_robot_rejects_every_command_in_the_other_form_and_sends_nothing() {
    for (link, robot) in [
        (CrcMode::Plain, CrcMode::Encrypted),
        (CrcMode::Encrypted, CrcMode::Plain),
    ] {
        let (accepted, bad_crc, states, link_rejected) = exchange(link, robot);
        eprintln!(
            "link {} -> robot {}: robot accepted {accepted}, rejected {bad_crc} (CRC); link \
             accepted {states} states, rejected {link_rejected}",
            link.name(),
            robot.name()
        );
        assert_eq!((accepted, bad_crc), (0, 50), "{link:?} -> {robot:?}");
        assert_eq!(states, 0);
    }
}

#[test]
fn ticks_grow_by_whole_periods_of_simulated_time() {
    // Stale ticks are kept: the test sees every state the robot sent.
    let (sim, mut link) = rig(CrcMode::Plain, CrcMode::Plain, false);
    let mut ticks = Vec::new();
    while ticks.len() < 300 {
        link.send(&LowCmd::default()).unwrap();
        if let Some(s) = link.recv().unwrap() {
            ticks.push(s.tick);
        }
    }
    for w in ticks.windows(2) {
        assert!(w[1] > w[0], "tick {} after {}", w[1], w[0]);
        assert_eq!(
            (w[1] - w[0]) % 2,
            0,
            "a 2 ms period: {} after {}",
            w[1],
            w[0]
        );
    }
    drop(sim);
}

#[test]
fn a_state_period_below_the_tick_unit_is_refused() {
    let e = SimGo1::start(SimGo1Config {
        dt_s: 0.0005,
        ..SimGo1Config::default()
    })
    .unwrap_err();
    assert!(e.to_string().contains("1 ms"), "{e}");
}
