//! The deployment state machine: modes, interpolation, and every fault ends in a safe state.

use locotouch_env::default_joint_pos;
use locotouch_gait::Leg;
use locotouch_go1::kinematics;
use locotouch_go1::{
    Button, Fault, LevelLieDown, LieDown, MODE_DAMPING, Mode, SafetyConfig, Supervisor, TickInput,
};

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

/// The commanded joint targets in the environment's order.
fn targets(out: &locotouch_go1::TickOutput) -> [f32; 12] {
    let wire: [f32; 12] = std::array::from_fn(|k| out.cmd.motors[k].q);
    locotouch_go1::from_wire_order(&wire)
}

/// A standing supervisor that has just been told to lie down at t = 3 s, from `q`.
fn lying_down_from(config: SafetyConfig, q: [f32; 12], gravity: [f32; 3]) -> Supervisor {
    let mut sup = Supervisor::new(config);
    standing(&mut sup);
    let mut i = at(3.0, q);
    i.button = Some(Button::Down);
    i.projected_gravity_in_base = Some(gravity);
    assert_eq!(sup.tick(&i).mode, Mode::LieDown);
    sup
}

#[test]
fn the_authors_lie_down_interpolates_each_joint() {
    let config = SafetyConfig {
        lie_down: LieDown::Joints,
        ..SafetyConfig::default()
    };
    let lie = config.lie_pose;
    let stand = default_joint_pos();
    let mut sup = lying_down_from(config, stand, [0.0, 0.0, -1.0]);
    let half = targets(&sup.tick(&at(4.0, stand)));
    for k in 0..12 {
        assert!(
            (half[k] - 0.5 * (stand[k] + lie[k])).abs() < 1e-5,
            "joint {k}"
        );
    }
}

#[test]
fn the_level_lie_down_ends_in_the_lying_pose_and_puts_a_lifted_foot_down() {
    let stand = default_joint_pos();
    // The front-left foot lifted by a bent knee (a trot stopped on its other diagonal).
    let mut q = stand;
    q[4] += 0.3;
    q[5] -= 0.5;
    let lifted = kinematics::feet_in_base(&q)[Leg::FL.index()][2];
    let ground = kinematics::feet_in_base(&stand)[Leg::FR.index()][2];
    assert!(lifted > ground + 0.03, "{lifted} vs {ground}");
    let mut sup = lying_down_from(SafetyConfig::default(), q, [0.0, 0.0, -1.0]);
    let first = kinematics::feet_in_base(&targets(&sup.tick(&at(3.002, q))));
    let fl = first[Leg::FL.index()][2];
    assert!(
        (fl - ground).abs() < 2e-3,
        "lifted foot sent to {fl}, ground {ground}"
    );
    // Level throughout: the end is the lying pose.
    let mut out = None;
    for k in 1..=1100 {
        let mut i = at(3.002 + 0.002 * k as f64, q);
        i.projected_gravity_in_base = Some([0.0, 0.0, -1.0]);
        out = Some(sup.tick(&i));
    }
    let end = targets(&out.expect("ticked"));
    let lie = SafetyConfig::default().lie_pose;
    for k in 0..12 {
        assert!(
            (end[k] - lie[k]).abs() < 1e-3,
            "joint {k}: {} vs {}",
            end[k],
            lie[k]
        );
    }
}

/// Front feet minus rear feet height (base frame) of the targets after `ticks` of 2 ms.
fn pitch_of_targets(config: SafetyConfig, gravity: [f32; 3], contact: Option<[f32; 2]>) -> f32 {
    let stand = default_joint_pos();
    let mut sup = lying_down_from(config, stand, gravity);
    let mut out = None;
    for k in 1..=50 {
        let mut i = at(3.0 + 0.002 * k as f64, stand);
        i.projected_gravity_in_base = Some(gravity);
        i.contact_centroid_in_base = contact;
        out = Some(sup.tick(&i));
    }
    let feet = kinematics::feet_in_base(&targets(&out.expect("ticked")));
    let z = |l: Leg| feet[l.index()][2];
    (z(Leg::FR) + z(Leg::FL) - z(Leg::RR) - z(Leg::RL)) / 2.0
}

#[test]
fn a_pitched_base_is_levelled_by_the_legs() {
    let level = pitch_of_targets(SafetyConfig::default(), [0.0, 0.0, -1.0], None);
    // Nose down by 0.05 rad: gravity leans forward in the base frame; the front legs extend.
    let nose_down = pitch_of_targets(
        SafetyConfig::default(),
        [0.05f32.sin(), 0.0, -0.05f32.cos()],
        None,
    );
    assert!(nose_down < level - 0.005, "{nose_down} vs {level}");
    // The authors' lie-down does not react.
    let joints = SafetyConfig {
        lie_down: LieDown::Joints,
        ..SafetyConfig::default()
    };
    let a = pitch_of_targets(joints.clone(), [0.0, 0.0, -1.0], None);
    let b = pitch_of_targets(joints, [0.05f32.sin(), 0.0, -0.05f32.cos()], None);
    assert_eq!(a, b);
}

#[test]
fn an_object_forward_of_the_centre_tilts_the_back_nose_up() {
    let level = pitch_of_targets(SafetyConfig::default(), [0.0, 0.0, -1.0], None);
    let ahead = pitch_of_targets(SafetyConfig::default(), [0.0, 0.0, -1.0], Some([0.05, 0.0]));
    let behind = pitch_of_targets(
        SafetyConfig::default(),
        [0.0, 0.0, -1.0],
        Some([-0.05, 0.0]),
    );
    // Nose up: the front feet further down than the rear.
    assert!(ahead < level - 1e-3, "{ahead} vs {level}");
    assert!(behind > level + 1e-3, "{behind} vs {level}");
    // Without the balance, the contact is ignored.
    let no_balance = SafetyConfig {
        lie_down: LieDown::Level(LevelLieDown {
            balance: None,
            ..LevelLieDown::default()
        }),
        ..SafetyConfig::default()
    };
    let ignored = pitch_of_targets(no_balance, [0.0, 0.0, -1.0], Some([0.05, 0.0]));
    assert!((ignored - level).abs() < 1e-6);
}

#[test]
fn the_supervisor_finds_the_object_on_the_skin() {
    let sup = Supervisor::new(SafetyConfig::default());
    let layout = locotouch_tactile::SensorLayout::go1_back();
    let mut map = locotouch_tactile::TaxelMap::for_layout(&layout);
    assert_eq!(sup.contact_centroid(&map), None);
    map.bits_mut()[layout.cols * 16 + 6] = true; // the last row's middle: the rear
    let c = sup.contact_centroid(&map).expect("contact");
    assert!((c[0] + 0.1144).abs() < 1e-5 && c[1].abs() < 1e-5, "{c:?}");
}

#[test]
fn the_balance_forgets_an_object_that_left_the_skin() {
    let stand = default_joint_pos();
    let level = [0.0, 0.0, -1.0];
    let mut sup = lying_down_from(SafetyConfig::default(), stand, level);
    let mut at_tick = Vec::new();
    for k in 1..=400 {
        let mut i = at(3.0 + 0.002 * k as f64, stand);
        i.projected_gravity_in_base = Some(level);
        // The object seen ahead of the centre for 0.1 s, then no contact.
        i.contact_centroid_in_base = (k <= 50).then_some([0.05, 0.0]);
        at_tick.push(targets(&sup.tick(&i)));
    }
    // While remembered (up to 0.25 s after the last map) the correction keeps growing; once
    // forgotten it holds (the measured tilt is level here), moved only by the lie-down itself.
    let pitch = |q: &[f32; 12]| {
        let f = kinematics::feet_in_base(q);
        (f[0][2] + f[1][2] - f[2][2] - f[3][2]) / 2.0
    };
    let (a, b) = (pitch(&at_tick[100]), pitch(&at_tick[150]));
    assert!(
        b < a - 1e-4,
        "still tilting nose up while remembered: {a} -> {b}"
    );
    let (c, d) = (pitch(&at_tick[320]), pitch(&at_tick[399]));
    assert!(
        (c - d).abs() < 1e-4,
        "forgotten: no more tilting, {c} -> {d}"
    );
}
