//! The UDP link against a fake motion controller on 127.0.0.1 (no robot, no other host).

#![allow(clippy::unwrap_used)]

use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use locotouch_go1::{CrcMode, LowCmd, LowState, STALE_RESYNC, UdpConfig, UdpLink};

#[test]
fn commands_reach_the_robot_and_states_come_back_and_garbage_is_counted() {
    let robot = UdpSocket::bind("127.0.0.1:0").unwrap();
    robot
        .set_read_timeout(Some(Duration::from_secs(2)))
        .unwrap();
    let robot_addr = robot.local_addr().unwrap();
    let cfg = UdpConfig {
        robot: robot_addr,
        local: SocketAddr::from(([127, 0, 0, 1], 0)),
        recv_timeout: Duration::from_millis(200),
        crc: CrcMode::Plain,
        ..UdpConfig::default()
    };
    let mut link = UdpLink::open(cfg).unwrap();
    let me = link.local_addr().unwrap();
    let cmd = LowCmd::position(&[0.2; 12], 25.0, 0.5);
    link.send(&cmd).unwrap();
    let mut buf = [0u8; 1024];
    let (n, from) = robot.recv_from(&mut buf).unwrap();
    assert_eq!(from, me);
    assert_eq!(LowCmd::decode(&buf[..n], CrcMode::Plain).unwrap(), cmd);
    // The robot answers with garbage, a corrupted state, then a good one.
    let state = LowState {
        tick: 77,
        ..LowState::default()
    };
    let good = state.encode();
    let mut bad = good;
    bad[300] ^= 0xFF;
    robot.send_to(b"not a packet", me).unwrap();
    robot.send_to(&bad, me).unwrap();
    robot.send_to(&good, me).unwrap();
    let got = link.recv().unwrap().unwrap();
    assert_eq!(got.tick, 77);
    // Nothing more: a timeout, not an error.
    assert!(link.recv().unwrap().is_none());
    let s = link.stats();
    assert_eq!((s.sent, s.received, s.rejected, s.timeouts), (1, 1, 2, 1));
    // A NaN target is refused before sending.
    let mut q = [0.0; 12];
    q[3] = f32::NAN;
    assert!(link.send(&LowCmd::position(&q, 25.0, 0.5)).is_err());
    assert_eq!(link.stats().sent, 1);
}

#[test]
fn duplicated_reordered_and_frozen_states_are_dropped_and_a_restart_is_followed() {
    let robot = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut link = UdpLink::open(UdpConfig {
        robot: robot.local_addr().unwrap(),
        local: SocketAddr::from(([127, 0, 0, 1], 0)),
        recv_timeout: Duration::from_millis(100),
        ..UdpConfig::default()
    })
    .unwrap();
    let me = link.local_addr().unwrap();
    let send = |tick: u32| {
        let s = LowState {
            tick,
            ..LowState::default()
        };
        robot.send_to(&s.encode(), me).unwrap();
    };
    // 10, 12, 12 (duplicate), 11 (late), 14: the link yields 10, 12, 14.
    for t in [10, 12, 12, 11, 14] {
        send(t);
    }
    let mut got = Vec::new();
    while let Some(s) = link.recv().unwrap() {
        got.push(s.tick);
    }
    assert_eq!(got, vec![10, 12, 14]);
    assert_eq!(link.stats().stale, 2);
    // A frozen stream (the same state again and again) is never followed.
    for _ in 0..(STALE_RESYNC + 10) {
        send(14);
    }
    assert!(link.recv().unwrap().is_none());
    // A restarted controller (ticks from 0 again) is followed after STALE_RESYNC states.
    send(1000);
    assert_eq!(link.recv().unwrap().map(|s| s.tick), Some(1000));
    for t in 0..(STALE_RESYNC + 5) {
        send(2 * t);
    }
    let mut after = Vec::new();
    while let Some(s) = link.recv().unwrap() {
        after.push(s.tick);
    }
    assert_eq!(link.stats().resyncs, 1);
    assert_eq!(after.first(), Some(&(2 * STALE_RESYNC)));
    assert_eq!(after.len(), 5);
    // recv_latest takes the newest of what is queued.
    for t in [200, 202, 204] {
        send(t);
    }
    std::thread::sleep(Duration::from_millis(20));
    assert_eq!(link.recv_latest().unwrap().map(|s| s.tick), Some(204));
}
