//! Behaviours of f_sym (properties) and of every branch of the gait reward.

#![allow(clippy::unwrap_used)]

use locotouch_gait::{
    FsymParams, GaitBatch, GaitConfig, GaitError, GaitReward, GaitState, GaitTerms, Leg,
    RewardForm, Symmetry, TaskState,
};
use proptest::prelude::*;

const P: FsymParams = FsymParams {
    alpha_1_per_s: 4.0,
    alpha_tol: 0.2,
    f_ub: 1.0,
    f_lb: -5.0,
};

fn times() -> impl Strategy<Value = (f64, f64, f64)> {
    (0.0f64..1.0, 0.0f64..0.8, 0.02f64..0.6)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn f_sym_stays_within_its_bounds((t, tp, tr) in times()) {
        let f = P.f_sym_checked(t, tp, tr).unwrap();
        prop_assert!((P.f_lb..=P.f_ub).contains(&f), "f = {f}");
    }

    #[test]
    fn f_sym_is_the_ramp_when_this_pair_swung_shorter(t in 0.0f64..1.0, tr in 0.02f64..0.6, frac in 0.0f64..=1.0) {
        let tp = frac * tr; // d = tp - tr <= 0, ties included
        prop_assert_eq!(P.f_sym(t, tp, tr), (4.0 * t).min(1.0));
    }

    #[test]
    fn f_sym_rises_to_t_ext_and_falls_after((t1, tp, tr) in times(), dt in 0.0f64..0.3) {
        let t2 = t1 + dt;
        let b = P.breakpoints(tp, tr);
        let (f1, f2) = (P.f_sym(t1, tp, tr), P.f_sym(t2, tp, tr));
        if t2 <= b.t_ext_s {
            prop_assert!(f2 >= f1 - 1e-12, "not rising: f({t1}) = {f1}, f({t2}) = {f2}");
        }
        if t1 >= b.t_ext_s {
            prop_assert!(f2 <= f1 + 1e-12, "not falling: f({t1}) = {f1}, f({t2}) = {f2}");
        }
    }

    #[test]
    fn f_sym_is_zero_at_t_tol_when_this_pair_swung_longer(tr in 0.02f64..0.6, d in 1e-6f64..0.5) {
        let t_tol = 1.2 * tr;
        prop_assert!(P.f_sym(t_tol, tr + d, tr).abs() < 1e-9);
    }

    #[test]
    fn f_sym_is_continuous_in_t_for_small_differences(tr in 0.02f64..0.6, frac in 0.01f64..0.99, t in 0.0f64..1.0) {
        let d = frac * 0.2 * tr; // 0 < d < alpha_tol t'
        let tp = tr + d;
        let h = 1e-7;
        let jump = (P.f_sym(t + h, tp, tr) - P.f_sym(t, tp, tr)).abs();
        // The steepest slope is the third segment's, f_ext / (t_ext - t') <= 1 / (alpha_tol t' - d).
        let slope = 4.0f64.max(1.0 / (0.2 * tr - d)).max(1.0 / d);
        prop_assert!(jump <= slope * h * 1.0001 + 1e-12, "jump {jump} at t = {t}");
    }

    #[test]
    fn f_sym_is_never_larger_for_a_larger_t_prev((t, tp, tr) in times(), more in 0.0f64..0.5) {
        prop_assert!(P.f_sym(t, tp + more, tr) <= P.f_sym(t, tp, tr) + 1e-12);
    }
}

const DT: f64 = 0.005;

/// Drives `state` for `policy_steps` with the same contacts, evaluating at each policy step.
fn hold(
    reward: &GaitReward,
    state: &mut GaitState,
    contacts: [bool; 4],
    policy_steps: usize,
    cmd: [f64; 3],
    task: &TaskState,
) -> GaitTerms {
    let mut last = GaitTerms::default();
    for _ in 0..policy_steps {
        for _ in 0..4 {
            state.advance(contacts, DT);
        }
        last = reward.evaluate(state, cmd, task);
    }
    last
}

const ALL: [bool; 4] = [true; 4];
/// FR and RL down, FL and RR up.
const A_DOWN: [bool; 4] = [true, false, false, true];
/// FL and RR down, FR and RL up.
const B_DOWN: [bool; 4] = [false, true, true, false];
const CMD: [f64; 3] = [0.3, 0.0, 0.0];

/// The paper's form (most branch tests below check gamma_sym as the paper writes it).
fn reward() -> GaitReward {
    GaitReward::new(GaitConfig {
        form: RewardForm::Paper,
        ..GaitConfig::default()
    })
    .unwrap()
}

/// The authors' code form (the default).
fn code_reward() -> GaitReward {
    GaitReward::new(GaitConfig::default()).unwrap()
}

/// Lands, then trots with 0.2 s swings so that both pairs hold valid 0.2 s memories; ends with
/// pair A (FR, RL) in stance for 0.2 s and pair B (FL, RR) in the air for 0.2 s.
fn trotting(reward: &GaitReward, task: &TaskState) -> GaitState {
    let mut s = GaitState::new();
    hold(reward, &mut s, ALL, 10, CMD, task);
    for _ in 0..3 {
        hold(reward, &mut s, A_DOWN, 10, CMD, task);
        hold(reward, &mut s, B_DOWN, 10, CMD, task);
    }
    hold(reward, &mut s, A_DOWN, 10, CMD, task);
    s
}

#[test]
fn stance_of_both_diagonal_pairs_gives_the_diagonal_term() {
    let r = reward();
    let mut s = GaitState::new();
    let terms = hold(&r, &mut s, ALL, 5, CMD, &TaskState::default());
    assert_eq!(terms.diagonal, 1.0);
    assert_eq!(terms.lateral, 0.0);
    assert_eq!(terms.gait, 1.0);
    // Past the 0.5 s contact window the stance no longer counts.
    let terms = hold(&r, &mut s, ALL, 30, CMD, &TaskState::default());
    assert_eq!(terms.diagonal, 0.0);
}

#[test]
fn a_trot_alternates_every_lateral_pair() {
    let r = reward();
    let task = TaskState::default();
    let mut s = trotting(&r, &task);
    let terms = hold(&r, &mut s, A_DOWN, 5, CMD, &task);
    assert_eq!(terms.lateral, 1.0);
    // A pronk (all four together in the air) gets nothing from the lateral pairs.
    let mut p = GaitState::new();
    hold(&r, &mut p, ALL, 10, CMD, &task);
    let terms = hold(&r, &mut p, [false; 4], 5, CMD, &task);
    assert_eq!(terms.lateral, 0.0);
}

#[test]
fn a_symmetric_swing_is_scored_by_f_sym_scaled_by_alpha_task() {
    let r = reward();
    let task = TaskState {
        lin_vel_error_xy_m_s: 0.1,
        ang_vel_error_z_rad_s: 0.0,
        object_xy_in_yaw_frame_m: Some([0.02, 0.0]),
    };
    let mut s = trotting(&r, &task);
    let m = s.memory_s();
    for f in Leg::ALL {
        assert!(
            (m[f.index()] - 0.2).abs() < 1e-9,
            "{f}: memory {}",
            m[f.index()]
        );
    }
    // Pair A swings for 0.1 s: equal memories (d = 0) -> the ramp, 4 * 0.1 = 0.4.
    let terms = hold(&r, &mut s, B_DOWN, 5, CMD, &task);
    let alpha = r.task_score(CMD, &task);
    let f = terms.f_sym[0].unwrap();
    assert!((f - 0.4).abs() < 1e-9, "f_sym {f}");
    assert!(terms.f_sym[1].is_none());
    assert!(
        (alpha - (2.0 * 0.5 * ((-0.4f64).exp() + 1.0) + 0.5 * ((1.0 - 0.02 / 0.125) + 1.0)) / 3.0)
            .abs()
            < 1e-12
    );
    // Pair B (in stance for 0.1 s) gives 1, pair A alpha * 0.4.
    assert!((terms.diagonal - 0.5 * (1.0 + alpha * 0.4)).abs() < 1e-9);
    assert!((terms.alpha_task - alpha).abs() < 1e-12);
}

#[test]
fn a_too_long_swing_is_penalised_without_alpha_task_scaling() {
    let r = reward();
    let good = TaskState::default();
    let bad = TaskState {
        lin_vel_error_xy_m_s: 5.0,
        ang_vel_error_z_rad_s: 5.0,
        object_xy_in_yaw_frame_m: Some([0.2, 0.2]),
    };
    let mut s = trotting(&r, &good);
    // Pair A swings 0.3 s once: it now remembers 0.3 s against B's 0.2 s.
    hold(&r, &mut s, B_DOWN, 15, CMD, &good);
    hold(&r, &mut s, A_DOWN, 10, CMD, &good);
    let m = s.memory_s();
    assert!((m[Leg::FR.index()] - 0.3).abs() < 1e-9);
    // Pair A swings again, for 0.3 s: d = 0.1 >= alpha_tol t' = 0.04, so past t_tol = 0.24 s
    // the score is f_lb = -5, whatever alpha_task.
    let terms = hold(&r, &mut s, B_DOWN, 14, CMD, &bad);
    assert!((terms.f_sym[0].unwrap() + 5.0).abs() < 1e-12);
    assert!(r.task_score(CMD, &bad) < 0.1);
    assert!(
        (terms.diagonal - 0.5 * (1.0 - 5.0)).abs() < 1e-9,
        "diagonal {}",
        terms.diagonal
    );
}

#[test]
fn a_changed_command_clears_the_memories_and_voids_the_swing_in_progress() {
    let r = reward();
    let task = TaskState::default();
    let mut s = trotting(&r, &task);
    // Pair A lifts off; midway through its swing the command changes.
    hold(&r, &mut s, B_DOWN, 5, CMD, &task);
    hold(&r, &mut s, B_DOWN, 1, [0.4, 0.0, 0.0], &task);
    assert_eq!(s.memory_s(), [0.0; 4]);
    hold(&r, &mut s, B_DOWN, 4, [0.4, 0.0, 0.0], &task);
    // A lands: its swing was in progress at the change, so it is not recorded.
    hold(&r, &mut s, A_DOWN, 10, [0.4, 0.0, 0.0], &task);
    assert_eq!(s.memory_s(), [0.0; 4]);
    // B lifted off after the change: its swing is recorded when it lands. A tiny change
    // (below 1e-3) is not a change.
    hold(&r, &mut s, B_DOWN, 10, [0.4005, 0.0, 0.0], &task);
    assert!((s.memory_s()[Leg::FL.index()] - 0.2).abs() < 1e-9);
    assert_eq!(s.memory_s()[Leg::FR.index()], 0.0);
    hold(&r, &mut s, A_DOWN, 10, [0.4005, 0.0, 0.0], &task);
    assert!((s.memory_s()[Leg::FR.index()] - 0.2).abs() < 1e-9);
    assert!((s.memory_s()[Leg::FL.index()] - 0.2).abs() < 1e-9);
}

#[test]
fn a_zero_command_rewards_standing_on_four_feet_and_clears_the_memories() {
    let r = reward();
    let task = TaskState::default();
    let mut s = trotting(&r, &task);
    let terms = hold(&r, &mut s, ALL, 3, [0.0; 3], &task);
    assert_eq!(s.memory_s(), [0.0; 4]);
    assert_eq!(terms.gait, 1.0);
    assert_eq!(terms.stance, 1.0);
    assert_eq!(terms.diagonal + terms.lateral, 0.0);
    let terms = hold(&r, &mut s, A_DOWN, 3, [0.0; 3], &task);
    assert_eq!(terms.gait, 0.0);
    // The swing under the zero command is not recorded once the command resumes.
    hold(&r, &mut s, ALL, 2, CMD, &task);
    assert_eq!(s.memory_s(), [0.0; 4]);
    // alpha_task ignores velocity errors under a zero command.
    let lost = TaskState {
        lin_vel_error_xy_m_s: 1.0,
        ..TaskState::default()
    };
    assert!((r.task_score([0.0; 3], &lost) - 1.0).abs() < 1e-12);
}

#[test]
fn without_a_valid_reference_the_pair_gets_the_ramp_or_f_lb() {
    let r = reward();
    let task = TaskState::default();
    // Fresh start: land, then pair A swings for 0.1 s: neither pair has a memory -> ramp.
    let mut s = GaitState::new();
    hold(&r, &mut s, ALL, 10, CMD, &task);
    let terms = hold(&r, &mut s, B_DOWN, 5, CMD, &task);
    assert!((terms.f_sym[0].unwrap() - 0.4).abs() < 1e-9);
    // A lands (now A is valid), then swings again before B ever swung: f_lb.
    hold(&r, &mut s, B_DOWN, 5, CMD, &task);
    hold(&r, &mut s, ALL, 3, CMD, &task);
    assert!((s.memory_s()[Leg::FR.index()] - 0.2).abs() < 1e-9);
    let terms = hold(&r, &mut s, B_DOWN, 3, CMD, &task);
    assert_eq!(terms.f_sym[0], Some(-5.0));
    // B swinging with A valid and B not: the ramp.
    hold(&r, &mut s, ALL, 3, CMD, &task);
    let terms = hold(&r, &mut s, A_DOWN, 5, CMD, &task);
    assert!((terms.f_sym[1].unwrap() - 0.4).abs() < 1e-9);
}

#[test]
fn the_first_landing_after_reset_is_not_recorded() {
    let r = reward();
    let task = TaskState::default();
    let mut s = GaitState::new();
    // The drop-in: 0.1 s in the air, then the feet touch down.
    hold(&r, &mut s, [false; 4], 5, CMD, &task);
    hold(&r, &mut s, ALL, 5, CMD, &task);
    assert_eq!(s.memory_s(), [0.0; 4]);
    s.reset();
    assert_eq!(s, GaitState::new());
}

#[test]
fn the_code_form_scores_a_swing_one_plus_its_bonus_and_halves_the_sum() {
    let r = code_reward();
    assert_eq!(r.config().form, RewardForm::Code);
    let task = TaskState {
        lin_vel_error_xy_m_s: 0.1,
        ang_vel_error_z_rad_s: 0.0,
        object_xy_in_yaw_frame_m: Some([0.02, 0.0]),
    };
    let mut s = trotting(&r, &task);
    // Pair A swings 0.1 s with equal memories: bonus = alpha * 0.4; pair B in stance: 1.
    let terms = hold(&r, &mut s, B_DOWN, 5, CMD, &task);
    let alpha = r.task_score(CMD, &task);
    assert!((terms.f_sym[0].unwrap() - 0.4).abs() < 1e-9);
    let diagonal = 0.5 * ((1.0 + alpha * 0.4) + 1.0);
    assert!(
        (terms.diagonal - diagonal).abs() < 1e-9,
        "{}",
        terms.diagonal
    );
    // A trot alternates every lateral pair: lateral mean 1.
    assert_eq!(terms.lateral, 1.0);
    assert!((terms.gait - 0.5 * (diagonal + 1.0)).abs() < 1e-9);
    // A swing scores above stance in this form (the paper's form never does).
    let paper = reward();
    let mut sp = trotting(&paper, &task);
    let tp = hold(&paper, &mut sp, B_DOWN, 5, CMD, &task);
    assert!(terms.diagonal > 1.0 - 1e-12 && tp.diagonal < 1.0);
}

#[test]
fn the_code_form_penalises_unscaled_and_gives_no_bonus_without_memories() {
    let r = code_reward();
    let good = TaskState::default();
    let mut s = trotting(&r, &good);
    hold(&r, &mut s, B_DOWN, 15, CMD, &good);
    hold(&r, &mut s, A_DOWN, 10, CMD, &good);
    let terms = hold(&r, &mut s, B_DOWN, 14, CMD, &good);
    assert!((terms.f_sym[0].unwrap() + 5.0).abs() < 1e-12);
    // Pair A: 1 - 5; pair B in stance for 0.28 s: 1.
    assert!((terms.diagonal - 0.5 * ((1.0 - 5.0) + 1.0)).abs() < 1e-9);
    // Fresh start: neither pair has a memory, so the swing gets no bonus (scores 1).
    let mut s = GaitState::new();
    hold(&r, &mut s, ALL, 10, CMD, &good);
    let terms = hold(&r, &mut s, B_DOWN, 5, CMD, &good);
    assert_eq!(terms.f_sym[0], Some(0.0));
    assert!((terms.diagonal - 1.0).abs() < 1e-12);
    // Zero command: the stance reward alone.
    let terms = hold(&r, &mut s, ALL, 3, [0.0; 3], &good);
    assert_eq!(terms.gait, 1.0);
}

#[test]
fn the_constant_baseline_ignores_f_sym() {
    let cfg = GaitConfig {
        symmetry: Symmetry::Constant,
        form: RewardForm::Paper,
        ..GaitConfig::default()
    };
    let r = GaitReward::new(cfg).unwrap();
    let task = TaskState::default();
    let mut s = trotting(&r, &task);
    hold(&r, &mut s, B_DOWN, 15, CMD, &task);
    hold(&r, &mut s, A_DOWN, 10, CMD, &task);
    let terms = hold(&r, &mut s, B_DOWN, 14, CMD, &task);
    assert_eq!(terms.f_sym, [None, None]);
    assert_eq!(terms.diagonal, 1.0);
}

#[test]
fn the_batch_matches_single_environments_and_checks_sizes() {
    let cfg = GaitConfig::default();
    let r = GaitReward::new(cfg.clone()).unwrap();
    let mut batch = GaitBatch::new(cfg, 3).unwrap();
    let mut singles = vec![GaitState::new(); 3];
    let task = [TaskState::default(); 3];
    let cmds = [CMD, [0.0; 3], [0.1, 0.1, 0.2]];
    let mut out = [GaitTerms::default(); 3];
    for k in 0..200usize {
        let contacts: Vec<[bool; 4]> = (0..3)
            .map(|e| {
                let phase = ((k + 7 * e) / 40) % 2 == 0;
                [phase, !phase, !phase, phase]
            })
            .collect();
        batch.advance(&contacts, DT).unwrap();
        for (s, c) in singles.iter_mut().zip(&contacts) {
            s.advance(*c, DT);
        }
        if k % 4 == 3 {
            batch.evaluate(&cmds, &task, &mut out).unwrap();
            for e in 0..3 {
                assert_eq!(out[e], r.evaluate(&mut singles[e], cmds[e], &task[e]));
            }
        }
    }
    assert!(matches!(
        batch.advance(&[[true; 4]], DT),
        Err(GaitError::BatchSize { .. })
    ));
    let mut short = [GaitTerms::default(); 2];
    assert!(batch.evaluate(&cmds, &task, &mut short).is_err());
}

#[test]
fn bad_configs_are_rejected() {
    assert!(
        GaitReward::new(GaitConfig {
            air_time_bound_s: 0.0,
            ..GaitConfig::default()
        })
        .is_err()
    );
    assert!(
        GaitReward::new(GaitConfig {
            task_ratio: 1.5,
            ..GaitConfig::default()
        })
        .is_err()
    );
    let cfg = GaitConfig {
        fsym: FsymParams {
            f_ub: -1.0,
            ..FsymParams::default()
        },
        ..GaitConfig::default()
    };
    assert!(GaitReward::new(cfg).is_err());
    let json = r#"{"symmetry":"constant","unknown_field":1}"#;
    assert!(serde_json::from_str::<GaitConfig>(json).is_err());
    let json = r#"{"symmetry":"constant"}"#;
    assert_eq!(
        serde_json::from_str::<GaitConfig>(json).unwrap().symmetry,
        Symmetry::Constant
    );
}
