//! PPO's left-right symmetry: augmentation with a mirror that changes nothing is the plain
//! update, a mirror given but unused changes no bit, the mirror loss pulls the actor towards
//! its mirror image, and symmetry without a mirror is refused.
#![allow(clippy::unwrap_used)]

use locotouch_policy::{
    ActorCritic, ActorCriticConfig, Mirror, Ppo, PpoConfig, Rollout, SignedPermutation,
    SymmetryConfig, Threads, UpdateStats,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const OBS: usize = 6;
const ACTIONS: usize = 4;

fn ppo(symmetry: SymmetryConfig) -> Ppo {
    let policy = ActorCritic::new(ActorCriticConfig {
        obs_dim: OBS,
        critic_obs_dim: OBS,
        actions: ACTIONS,
        actor_hidden: vec![16, 16],
        critic_hidden: vec![16, 16],
        seed: 3,
        ..ActorCriticConfig::default()
    })
    .unwrap();
    Ppo::new(
        PpoConfig {
            symmetry,
            minibatches: 2,
            epochs: 2,
            ..PpoConfig::default()
        },
        policy,
    )
    .unwrap()
}

/// A mirror of the test's spaces: inputs 0 and 1 swap, 2 changes sign, 3 and 4 swap and
/// change sign, 5 stays; actions 0 and 1 swap, 2 and 3 swap, 3 changes sign with 2.
fn swap_mirror() -> Mirror {
    let obs = SignedPermutation::new(
        vec![1, 0, 2, 4, 3, 5],
        vec![false, false, true, true, true, false],
    )
    .unwrap();
    Mirror {
        actor_obs: obs.clone(),
        critic_obs: obs,
        actions: SignedPermutation::new(vec![1, 0, 3, 2], vec![false, false, true, true]).unwrap(),
    }
}

fn identity_mirror() -> Mirror {
    Mirror {
        actor_obs: SignedPermutation::identity(OBS),
        critic_obs: SignedPermutation::identity(OBS),
        actions: SignedPermutation::identity(ACTIONS),
    }
}

/// A random rollout of 8 steps in 16 environments, with the actor's own means and the
/// log-probabilities of the sampled actions under a unit Gaussian around them.
fn rollout(p: &mut Ppo, zero_advantages: bool) -> Rollout {
    let (steps, envs) = (8, 16);
    let n = steps * envs;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let obs: Vec<f32> = (0..n * OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut means = vec![0.0; n * ACTIONS];
    p.policy
        .act_inference(&obs, n, &mut means, Threads::Single.par())
        .unwrap();
    let actions: Vec<f32> = means
        .iter()
        .map(|m| m + rng.random_range(-0.5f32..0.5))
        .collect();
    let log_probs = actions
        .chunks(ACTIONS)
        .zip(means.chunks(ACTIONS))
        .map(|(a, m)| {
            a.iter()
                .zip(m)
                .map(|(a, m)| -0.5 * (a - m) * (a - m) - 0.918_938_5)
                .sum()
        })
        .collect();
    Rollout {
        steps,
        envs,
        critic_obs: obs.clone(),
        obs,
        actions,
        rewards: vec![0.0; n],
        dones: vec![false; n],
        time_outs: vec![false; n],
        values: (0..n).map(|_| rng.random_range(-1.0..1.0)).collect(),
        log_probs,
        means,
        log_std: vec![0.0; ACTIONS],
        advantages: (0..n)
            .map(|_| {
                if zero_advantages {
                    0.0
                } else {
                    rng.random_range(-1.0..1.0)
                }
            })
            .collect(),
        returns: (0..n).map(|_| rng.random_range(-1.0..1.0)).collect(),
        last_values: vec![0.0; envs],
    }
}

/// The actor's mean actions on fixed probe observations.
fn means_on_probes(p: &mut Ppo) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let probes: Vec<f32> = (0..32 * OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut out = vec![0.0; 32 * ACTIONS];
    p.policy
        .act_inference(&probes, 32, &mut out, Threads::Single.par())
        .unwrap();
    out
}

/// Mean squared difference between the actor's means on mirrored probes and the mirror of
/// its means on the probes.
fn mirror_error(p: &mut Ppo, m: &Mirror) -> f32 {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let probes: Vec<f32> = (0..64 * OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut mirrored = Vec::new();
    m.actor_obs.append_rows(&probes, &mut mirrored);
    let (mut a, mut b) = (vec![0.0; 64 * ACTIONS], vec![0.0; 64 * ACTIONS]);
    let par = Threads::Single.par();
    p.policy.act_inference(&probes, 64, &mut a, par).unwrap();
    p.policy.act_inference(&mirrored, 64, &mut b, par).unwrap();
    let mut target = Vec::new();
    m.actions.append_rows(&a, &mut target);
    target
        .iter()
        .zip(&b)
        .map(|(t, y)| (t - y) * (t - y))
        .sum::<f32>()
        / target.len() as f32
}

/// One update of each on the same rollout, with the same mini-batch shuffle (`seed`).
fn update_both(a: &mut Ppo, b: &mut Ppo, r: &Rollout, seed: u64) -> (UpdateStats, UpdateStats) {
    let par = Threads::Single.par();
    let update = |p: &mut Ppo| {
        p.update(r, &mut ChaCha8Rng::seed_from_u64(seed), par)
            .unwrap()
    };
    (update(a), update(b))
}

#[test]
fn augmenting_with_a_mirror_that_changes_nothing_is_the_plain_update() {
    let mut plain = ppo(SymmetryConfig::default());
    let mut augmented = ppo(SymmetryConfig {
        augment: true,
        ..SymmetryConfig::default()
    });
    augmented.set_mirror(identity_mirror()).unwrap();
    let r = rollout(&mut plain, false);
    let (a, b) = update_both(&mut plain, &mut augmented, &r, 1);
    // Every mini-batch row twice: the same means, the same gradients.
    assert!(
        (a.surrogate_loss - b.surrogate_loss).abs() < 1e-5,
        "{a:?} {b:?}"
    );
    assert!((a.value_loss - b.value_loss).abs() < 1e-5, "{a:?} {b:?}");
    assert!((a.kl - b.kl).abs() < 1e-6, "{a:?} {b:?}");
    assert_eq!(b.mirror_loss, 0.0);
    let (ma, mb) = (means_on_probes(&mut plain), means_on_probes(&mut augmented));
    let worst = ma
        .iter()
        .zip(&mb)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max);
    assert!(worst < 1e-4, "{worst}");
    // And the update did move the actor.
    let before = means_on_probes(&mut ppo(SymmetryConfig::default()));
    assert!(before.iter().zip(&ma).any(|(x, y)| (x - y).abs() > 1e-3));
}

#[test]
fn a_mirror_given_but_unused_changes_no_bit() {
    let mut plain = ppo(SymmetryConfig::default());
    let mut with = ppo(SymmetryConfig::default());
    with.set_mirror(swap_mirror()).unwrap();
    let r = rollout(&mut plain, false);
    let (a, b) = update_both(&mut plain, &mut with, &r, 2);
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
    assert_eq!(means_on_probes(&mut plain), means_on_probes(&mut with));
}

#[test]
fn the_mirror_loss_pulls_the_actor_towards_its_mirror_image() {
    let mut p = ppo(SymmetryConfig {
        mirror_loss_coef: 5.0,
        ..SymmetryConfig::default()
    });
    let m = swap_mirror();
    p.set_mirror(m.clone()).unwrap();
    let before = mirror_error(&mut p, &m);
    // No advantage: the surrogate gives no gradient, only the mirror loss moves the actor.
    let r = rollout(&mut p, true);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut reported = Vec::new();
    for _ in 0..30 {
        reported.push(
            p.update(&r, &mut rng, Threads::Single.par())
                .unwrap()
                .mirror_loss,
        );
    }
    let after = mirror_error(&mut p, &m);
    assert!(before > 1e-4, "{before}");
    assert!(after < 0.2 * before, "{before} -> {after}");
    assert!(
        reported[0] > 0.0 && reported[29] < reported[0],
        "{reported:?}"
    );
}

#[test]
fn augmentation_keeps_the_updated_actor_closer_to_its_mirror_image() {
    // The same data seen with its mirror image teaches the actor both: its mirror error
    // after the update is smaller than the plain update's.
    let m = swap_mirror();
    let mut plain = ppo(SymmetryConfig::default());
    let mut augmented = ppo(SymmetryConfig {
        augment: true,
        ..SymmetryConfig::default()
    });
    augmented.set_mirror(m.clone()).unwrap();
    let r = rollout(&mut plain, false);
    let (mut ra, mut rb) = (ChaCha8Rng::seed_from_u64(8), ChaCha8Rng::seed_from_u64(8));
    for _ in 0..20 {
        plain.update(&r, &mut ra, Threads::Single.par()).unwrap();
        augmented
            .update(&r, &mut rb, Threads::Single.par())
            .unwrap();
    }
    let (ep, ea) = (
        mirror_error(&mut plain, &m),
        mirror_error(&mut augmented, &m),
    );
    assert!(ea < 0.5 * ep, "plain {ep}, augmented {ea}");
}

#[test]
fn symmetry_without_a_mirror_is_refused_and_a_wrong_mirror_too() {
    let mut p = ppo(SymmetryConfig {
        augment: true,
        ..SymmetryConfig::default()
    });
    let r = rollout(&mut p, false);
    let e = p
        .update(&r, &mut ChaCha8Rng::seed_from_u64(1), Threads::Single.par())
        .unwrap_err()
        .to_string();
    assert!(e.contains("mirror"), "{e}");
    let wrong = Mirror {
        actions: SignedPermutation::identity(ACTIONS + 1),
        ..identity_mirror()
    };
    assert!(p.set_mirror(wrong).is_err());
    assert!(p.mirror().is_none());
}
