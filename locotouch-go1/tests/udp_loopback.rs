//! The UDP link against a fake motion controller on 127.0.0.1 (no robot, no other host).

#![allow(clippy::unwrap_used)]

use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use locotouch_go1::{CrcMode, LowCmd, LowState, UdpConfig, UdpLink};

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
    let good = state.encode(CrcMode::Plain);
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
