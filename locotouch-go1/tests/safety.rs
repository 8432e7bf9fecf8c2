//! The deployment state machine: modes, interpolation, and every fault ends in a safe state.

use locotouch_env::default_joint_pos;
use locotouch_go1::{Button, Fault, MODE_DAMPING, Mode, SafetyConfig, Supervisor, TickInput};

fn at(now_s: f64, q: [f32; 12]) -> TickInput {
    TickInput {
        now_s,
        q,
        tactile_age_s: Some(0.01),
        ..TickInput::default()
    }
}

fn standing(sup: &mut Supervisor) {
    let lying = SafetyConfig::default().lie_pose;
    let mut i = at(0.0, lying);
    i.button = Some(Button::Up);
    sup.tick(&i);
    sup.tick(&at(2.5, default_joint_pos()));
    assert_eq!(sup.mode(), Mode::Stand);
}

#[test]
fn it_starts_damped_and_stands_up_over_two_seconds() {
    let mut sup = Supervisor::new(SafetyConfig::default());
    let lying = SafetyConfig::default().lie_pose;
    let out = sup.tick(&at(0.0, lying));
    assert_eq!(out.mode, Mode::Damping);
    assert!(
        out.cmd
            .motors
            .iter()
            .all(|m| m.mode == MODE_DAMPING && m.kp == 0.0)
    );
    let mut i = at(10.0, lying);
    i.button = Some(Button::Up);
    let out = sup.tick(&i);
    assert_eq!(out.mode, Mode::StandUp);
    assert_eq!(out.cmd.motors[1].q, lying[1]);
    let half = sup.tick(&at(11.0, lying));
    let stand = default_joint_pos();
    assert!((half.cmd.motors[2].q - 0.5 * (lying[2] + stand[2])).abs() < 1e-6);
    assert_eq!(half.cmd.motors[2].kp, 200.0);
    let done = sup.tick(&at(12.0, lying));
    assert_eq!(done.mode, Mode::Stand);
    assert_eq!(done.cmd.motors[2].q, stand[2]);
}

#[test]
fn the_policy_drives_targets_with_the_action_map_and_sdk_clamps() {
    let mut sup = Supervisor::new(SafetyConfig::default());
    standing(&mut sup);
    let mut i = at(3.0, default_joint_pos());
    i.button = Some(Button::Left);
    let mut a = [0.0f32; 12];
    a[1] = 4.0; // thigh +1.0 rad
    a[0] = -7.0; // hip -1.75 rad: clamped to the SDK's -0.853
    i.action = Some(a);
    let out = sup.tick(&i);
    assert_eq!(out.mode, Mode::Policy);
    assert!(out.fault.is_none());
    assert!((out.cmd.motors[1].q - (0.9 + 1.0)).abs() < 1e-6);
    assert!((out.cmd.motors[0].q + 0.853).abs() < 1e-6);
    assert_eq!((out.cmd.motors[0].kp, out.cmd.motors[0].kd), (25.0, 0.5));
    // Policy mode cannot start from lying down.
    let mut lying = Supervisor::new(SafetyConfig::default());
    let mut i = at(0.0, default_joint_pos());
    i.button = Some(Button::Left);
    assert_eq!(lying.tick(&i).mode, Mode::Damping);
}

fn in_policy() -> Supervisor {
    let mut sup = Supervisor::new(SafetyConfig::default());
    standing(&mut sup);
    let mut i = at(3.0, default_joint_pos());
    i.button = Some(Button::Right);
    assert_eq!(sup.tick(&i).mode, Mode::ZeroCommandPolicy);
    sup
}

#[test]
fn a_too_large_or_nan_action_returns_to_standing_and_says_why() {
    let mut sup = in_policy();
    let mut i = at(3.1, default_joint_pos());
    let mut a = [0.0f32; 12];
    a[7] = 7.3; // 0.25 * 7.3 = 1.825 > 1.8
    i.action = Some(a);
    let out = sup.tick(&i);
    assert_eq!(out.mode, Mode::StandUp);
    assert!(matches!(
        out.fault,
        Some(Fault::ActionTooLarge { joint: 7, .. })
    ));
    let mut sup = in_policy();
    let mut i = at(3.1, default_joint_pos());
    let mut a = [0.0f32; 12];
    a[0] = f32::NAN;
    i.action = Some(a);
    let out = sup.tick(&i);
    assert_eq!(out.fault, Some(Fault::NonFiniteAction));
    assert_eq!(out.mode, Mode::StandUp);
    assert!(out.cmd.motors.iter().all(|m| m.q.is_finite()));
}

#[test]
fn a_stale_tactile_stream_returns_to_standing() {
    let mut sup = in_policy();
    let mut i = at(3.1, default_joint_pos());
    i.tactile_age_s = Some(0.3);
    let out = sup.tick(&i);
    assert!(matches!(out.fault, Some(Fault::TactileStale { .. })));
    assert_eq!(out.mode, Mode::StandUp);
}

#[test]
fn a_missed_state_or_too_much_power_damps_the_motors() {
    let mut sup = in_policy();
    let mut i = at(3.1, default_joint_pos());
    i.state_age_s = 0.06;
    let out = sup.tick(&i);
    assert!(matches!(out.fault, Some(Fault::StateTimeout { .. })));
    assert_eq!(out.mode, Mode::Damping);
    assert!(out.cmd.motors.iter().all(|m| m.mode == MODE_DAMPING));

    let mut sup = in_policy();
    let mut tripped = None;
    for k in 0..20 {
        let mut i = at(3.1 + 0.002 * f64::from(k), default_joint_pos());
        i.tau_est = [20.0; 12];
        i.dq = [5.0; 12]; // 12 x 100 W = 1200 W > 1000 W
        let out = sup.tick(&i);
        if out.fault.is_some() {
            tripped = Some((k, out));
            break;
        }
    }
    let (k, out) = tripped.expect("power protection must trip");
    assert_eq!(k, 10, "trips once the counter passes 10");
    assert!(matches!(out.fault, Some(Fault::PowerProtect { .. })));
    assert_eq!(out.mode, Mode::Damping);
}

#[test]
fn a_policy_that_stops_acting_returns_to_standing_after_the_action_timeout() {
    let mut sup = in_policy();
    // The newest action is fresh, then ages past 0.1 s.
    let mut i = at(3.1, default_joint_pos());
    i.action_age_s = Some(0.02);
    assert_eq!(sup.tick(&i).fault, None);
    let mut i = at(3.3, default_joint_pos());
    i.action_age_s = Some(0.15);
    let out = sup.tick(&i);
    assert!(
        matches!(out.fault, Some(Fault::PolicyStale { age_s }) if (age_s - 0.15).abs() < 1e-9),
        "{:?}",
        out.fault
    );
    assert_eq!(out.mode, Mode::StandUp);
    assert_eq!(sup.last_fault(), out.fault);
}

#[test]
fn entering_the_policy_grants_the_first_action_its_timeout() {
    let mut sup = Supervisor::new(SafetyConfig::default());
    standing(&mut sup);
    // An action from an earlier policy session, seconds old: not a fault right at entry.
    let mut i = at(2.6, default_joint_pos());
    i.button = Some(Button::Left);
    i.action_age_s = Some(5.0);
    assert_eq!(sup.tick(&i).fault, None);
    let mut i = at(2.65, default_joint_pos());
    i.action_age_s = Some(5.05);
    assert_eq!(sup.tick(&i).fault, None, "0.05 s into the policy");
    let mut i = at(2.75, default_joint_pos());
    i.action_age_s = Some(5.15);
    assert!(matches!(
        sup.tick(&i).fault,
        Some(Fault::PolicyStale { .. })
    ));
}

#[test]
fn a_lasting_state_loss_is_one_fault_and_the_operator_cannot_stand_up_blind() {
    let mut sup = in_policy();
    let mut faults = 0;
    for k in 0..50 {
        let mut i = at(3.1 + 0.002 * f64::from(k), default_joint_pos());
        i.state_age_s = 0.06 + 0.002 * f64::from(k);
        if k == 25 {
            i.button = Some(Button::Up);
        }
        let out = sup.tick(&i);
        faults += usize::from(out.fault.is_some());
        assert_eq!(out.mode, Mode::Damping);
    }
    assert_eq!(faults, 1);
    // States again: the operator stands it up.
    let mut i = at(3.3, default_joint_pos());
    i.button = Some(Button::Up);
    assert_eq!(sup.tick(&i).mode, Mode::StandUp);
}
