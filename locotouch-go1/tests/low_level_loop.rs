//! The low-level loop against the loopback echo robot: it runs, hands values over, and a dead
//! state stream ends in damping. (Timing figures come from the `loop_jitter` example.)

#![allow(clippy::unwrap_used)]

use std::net::SocketAddr;
use std::time::Duration;

use locotouch_go1::{
    Button, CrcMode, EchoRobot, Fault, LoopSlots, Mode, SafetyConfig, Supervisor, UdpConfig,
    UdpLink, spawn_low_level,
};

fn link_to(robot: &EchoRobot) -> UdpLink {
    UdpLink::open(UdpConfig {
        robot: robot.addr(),
        local: SocketAddr::from(([127, 0, 0, 1], 0)),
        recv_timeout: Duration::from_micros(300),
        crc: CrcMode::Plain,
        ..UdpConfig::default()
    })
    .unwrap()
}

#[test]
fn the_loop_stands_the_robot_up_and_runs_the_policy() {
    let robot = EchoRobot::start(CrcMode::Plain).unwrap();
    let inputs = LoopSlots::default();
    let handle = spawn_low_level(
        link_to(&robot),
        Supervisor::new(SafetyConfig {
            interpolation_s: 0.1,
            // This shared machine stalls for up to ~100 ms now and then.
            state_timeout_s: 0.3,
            action_timeout_s: 0.3,
            ..SafetyConfig::default()
        }),
        inputs.clone(),
        Duration::from_millis(2),
    );
    std::thread::sleep(Duration::from_millis(50));
    inputs.buttons.publish(Button::Up);
    std::thread::sleep(Duration::from_millis(200));
    inputs.buttons.publish(Button::Left);
    for _ in 0..10 {
        inputs.actions.publish([0.1; 12]);
        std::thread::sleep(Duration::from_millis(20));
    }
    let report = handle.stop();
    // The loop ran and talked to the robot (its rate is loop_jitter's to report: this shared
    // machine stalls whole processes for up to ~100 ms).
    assert!(report.ticks > 20, "ticks {}", report.ticks);
    assert!(robot.commands() > 20);
    assert!(report.link.received > 10, "{:?}", report.link);
    assert_eq!(
        report.final_mode,
        Some(Mode::Policy),
        "faults: {:?}",
        report.faults
    );
}

#[test]
fn a_dead_state_stream_ends_in_damping_with_the_reason() {
    let robot = EchoRobot::start(CrcMode::Plain).unwrap();
    let inputs = LoopSlots::default();
    let handle = spawn_low_level(
        link_to(&robot),
        Supervisor::new(SafetyConfig {
            interpolation_s: 0.05,
            ..SafetyConfig::default()
        }),
        inputs.clone(),
        Duration::from_millis(2),
    );
    std::thread::sleep(Duration::from_millis(30));
    inputs.buttons.publish(Button::Up);
    std::thread::sleep(Duration::from_millis(100));
    robot.set_mute(true);
    std::thread::sleep(Duration::from_millis(150));
    let report = handle.stop();
    assert_eq!(report.final_mode, Some(Mode::Damping));
    assert!(
        report
            .faults
            .iter()
            .any(|(_, _, f)| matches!(f, Fault::StateTimeout { .. })),
        "{:?}",
        report.faults
    );
}
