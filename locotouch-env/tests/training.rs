//! Training on the batch: resets, blow-ups, the PPO adapter and the success protocol.

#![allow(clippy::unwrap_used)]

use locotouch_env::training::{
    EvalConfig, EvalPolicy, PolicyInput, TrainEnv, TrainEnvConfig, evaluate,
};
use locotouch_env::{BatchEnv, EnvConfig, Result, Termination};
use locotouch_policy::{
    ActorCriticConfig, PpoConfig, Runner, RunnerConfig, StepBuffers, Threads, VecEnv,
};

fn short(episode_length_s: f32) -> EnvConfig {
    EnvConfig {
        episode_length_s,
        ..EnvConfig::teacher()
    }
}

#[test]
fn a_world_that_goes_non_finite_is_reset_reported_and_counted() {
    let mut b = BatchEnv::new(short(5.0), 3, 4).unwrap();
    let mut out = b.new_step();
    b.step(&[0.0; 36], &mut out).unwrap();
    // (rapier itself repairs non-finite velocities; a non-finite pose stays.)
    b.envs_mut()[1]
        .world_mut()
        .place_object([f32::NAN, 0.0, 0.5], [1.0, 0.0, 0.0, 0.0], [0.0; 3]);
    b.step(&[0.0; 36], &mut out).unwrap();
    assert!(out.terminated[1] && !out.truncated[1]);
    assert_eq!(out.reward[1], 0.0);
    assert_eq!(b.non_finite_resets(), 1);
    assert_eq!(b.envs()[1].last_termination(), Some(Termination::NonFinite));
    assert!(out.actor.iter().all(|v| v.is_finite()));
    // The recovered world steps on, from the start of a new episode.
    b.step(&[0.0; 36], &mut out).unwrap();
    assert!(b.envs()[1].world().is_finite());
    assert_eq!(b.envs()[1].episode_stats().steps, 1);
    let mut ends = Vec::new();
    b.drain_episode_ends(&mut ends);
    assert!(
        ends.iter()
            .any(|e| e.termination == Some(Termination::NonFinite))
    );
}

#[test]
fn random_initial_lengths_spread_the_episodes_over_their_length() {
    let mut b = BatchEnv::new(short(20.0), 16, 2).unwrap();
    b.reset_all(true).unwrap();
    let steps: Vec<u32> = b.envs().iter().map(|e| e.episode_stats().steps).collect();
    let max = b.envs()[0].max_episode_steps();
    assert!(steps.iter().all(|s| *s < max));
    let mut distinct = steps.clone();
    distinct.sort_unstable();
    distinct.dedup();
    assert!(distinct.len() >= 12, "start steps {steps:?}");
    // Without random lengths every episode starts at 0.
    b.reset_all(false).unwrap();
    assert!(b.envs().iter().all(|e| e.episode_stats().steps == 0));
    // An episode placed near its end times out there.
    b.envs_mut()[0].set_episode_step(max - 2);
    let mut out = b.new_step();
    b.step(&[0.0; 16 * 12], &mut out).unwrap();
    b.step(&[0.0; 16 * 12], &mut out).unwrap();
    assert!(out.truncated[0] || out.terminated[0]);
    assert_eq!(b.envs()[0].episode_stats().steps, 0);
}

#[test]
fn ppo_drives_the_batch_and_logs_every_term_cause_and_the_curriculum() {
    let env = TrainEnv::new(
        short(1.0),
        TrainEnvConfig {
            envs: 4,
            seed: 3,
            random_initial_lengths: true,
        },
    )
    .unwrap();
    let policy = ActorCriticConfig {
        obs_dim: env.obs_dim(),
        critic_obs_dim: env.critic_obs_dim(),
        actor_hidden: vec![16],
        critic_hidden: vec![16],
        ..ActorCriticConfig::default()
    };
    assert_eq!(env.obs_dim(), 348);
    let ppo = PpoConfig {
        steps_per_env: 30,
        epochs: 1,
        minibatches: 2,
        ..PpoConfig::default()
    };
    let dir = std::env::temp_dir().join(format!("locotouch-train-{}", std::process::id()));
    let config = RunnerConfig {
        log_dir: Some(dir.clone()),
        save_every: 0,
        progress: false,
        threads: Threads::Single,
        ..RunnerConfig::default()
    };
    let mut runner = Runner::ppo(env, policy.clone(), ppo.clone(), config.clone()).unwrap();
    let logs = runner.learn(2).unwrap().to_vec();
    let last = logs.last().unwrap();
    for name in [
        "reward/gait",
        "reward/object_dangerous_state",
        "termination/object_below",
        "termination/non_finite",
        "episode/length_s",
        "curriculum/lin_bins",
    ] {
        assert!(last.get(name).is_some(), "{name} not logged");
    }
    // 1 s episodes over 60 steps: some time out.
    assert!(logs.iter().any(|l| l.get("episode/count").unwrap() > 0.0));
    // The curriculum level travels in the checkpoint.
    let mut c = runner.algorithm.env.batch().curriculum().clone();
    c.lin_bins = 5;
    c.ang_bins = 3;
    runner.algorithm.env.batch_mut().set_curriculum(c);
    let path = dir.join("ck.safetensors");
    runner.save(&path).unwrap();
    let env2 = TrainEnv::new(
        short(1.0),
        TrainEnvConfig {
            envs: 4,
            seed: 3,
            random_initial_lengths: true,
        },
    )
    .unwrap();
    let mut resumed = Runner::ppo(env2, policy, ppo, config).unwrap();
    resumed.resume(&path).unwrap();
    let c2 = resumed.algorithm.env.batch().curriculum();
    assert_eq!((c2.lin_bins, c2.ang_bins), (5, 3));
    assert_eq!(resumed.iteration, 2);
    // The log reads back.
    let history = locotouch_policy::read_csv(&dir.join("training.csv")).unwrap();
    assert_eq!(history.len(), 2);
    assert_eq!(history[1].total_steps, logs[1].total_steps);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_adapter_writes_observations_into_the_trainers_buffers() {
    let mut env = TrainEnv::new(
        short(2.0),
        TrainEnvConfig {
            envs: 2,
            seed: 9,
            random_initial_lengths: false,
        },
    )
    .unwrap();
    let mut buf = StepBuffers::for_env(&env);
    env.reset(&mut buf).unwrap();
    let mut direct = env.batch().new_step();
    env.batch().observe(&mut direct).unwrap();
    assert_eq!(buf.obs, direct.actor);
    assert_eq!(buf.critic_obs, direct.critic);
    env.step(&[0.0; 24], &mut buf).unwrap();
    assert!(buf.obs.iter().all(|v| v.is_finite()));
    assert!(buf.rewards.iter().all(|r| r.is_finite() && *r != 0.0));
}

/// Holds the default pose (a zero action).
struct Stand;

impl EvalPolicy for Stand {
    fn act(&mut self, _input: &PolicyInput<'_>, actions: &mut [f32]) -> Result<()> {
        actions.fill(0.0);
        Ok(())
    }
}

/// Kicks every joint to its limit.
struct Flail;

impl EvalPolicy for Flail {
    fn act(&mut self, _input: &PolicyInput<'_>, actions: &mut [f32]) -> Result<()> {
        for (i, a) in actions.iter_mut().enumerate() {
            *a = if (i / 3) % 2 == 0 { 8.0 } else { -8.0 };
        }
        Ok(())
    }
}

#[test]
fn the_success_protocol_counts_trajectories_at_both_horizons() {
    let eval = EvalConfig {
        trajectories: 4,
        worlds: 2,
        seed: 1,
        horizons_s: [0.5, 1.0],
    };
    let table = evaluate(&EnvConfig::teacher(), &mut Flail, &eval).unwrap();
    for t in [&table.balance, &table.transport] {
        assert_eq!(t.trajectories, 4);
        assert!(t.successes[1] <= t.successes[0]);
        let failed: usize = t.failures.iter().map(|f| f.1).sum();
        assert_eq!(failed + t.successes[1], 4, "{t:?}");
    }
    // Flailing drops the cylinder or the robot within a second.
    assert!(table.row()[3] < 100.0, "{:?}", table.row());
    let stand = evaluate(&EnvConfig::teacher(), &mut Stand, &eval).unwrap();
    assert!(stand.balance.success_pct[0] >= table.balance.success_pct[0]);
    assert!(
        evaluate(
            &EnvConfig::teacher(),
            &mut Stand,
            &EvalConfig {
                trajectories: 0,
                ..eval
            }
        )
        .is_err()
    );
}

#[test]
fn the_privileged_critic_sees_the_base_velocity_and_the_foot_timers_and_the_actor_does_not_change()
{
    use locotouch_env::{PRIVILEGED_CRITIC_DIM, TransportEnv};
    let plain_cfg = short(5.0);
    let mut cfg = plain_cfg.clone();
    cfg.observations.critic_privileged = true;
    let (mut plain, mut env) = (
        TransportEnv::new(plain_cfg, 9).unwrap(),
        TransportEnv::new(cfg, 9).unwrap(),
    );
    plain.reset(None).unwrap();
    env.reset(None).unwrap();
    assert_eq!(env.critic_dim(), plain.critic_dim() + PRIVILEGED_CRITIC_DIM);
    assert_eq!(env.actor_dim(), plain.actor_dim());
    for _ in 0..40 {
        plain.step(&[0.0; 12]).unwrap();
        env.step(&[0.0; 12]).unwrap();
    }
    let (mut a, mut b) = (vec![0.0; plain.actor_dim()], vec![0.0; env.actor_dim()]);
    plain.write_actor(&mut a).unwrap();
    env.write_actor(&mut b).unwrap();
    assert_eq!(
        a, b,
        "the actor's input is the same with and without the block"
    );
    let (mut c0, mut c) = (vec![0.0; plain.critic_dim()], vec![0.0; env.critic_dim()]);
    plain.write_critic(&mut c0).unwrap();
    env.write_critic(&mut c).unwrap();
    assert_eq!(&c[..c0.len()], &c0[..]);
    let p = &c[c0.len()..];
    // Base velocity (x 2) in the base frame and the height above its 0.27 m target.
    let s = env.world().robot_state();
    let speed = (s.base_lin_vel_w.iter().map(|v| v * v).sum::<f32>()).sqrt();
    let block = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() / 2.0;
    assert!((block - speed).abs() < 1e-4, "{block} vs {speed}");
    assert!((p[3] - (s.base_pos_w[2] - 0.27)).abs() < 1e-5);
    // Standing still after 0.8 s: every foot down, no air time, contact time running.
    let timers = env.gait_state().timers();
    for f in 0..4 {
        assert_eq!(p[4 + f], if timers.in_contact()[f] { 1.0 } else { 0.0 });
        assert!((p[8 + f] as f64 - timers.air_s()[f].min(1.0)).abs() < 1e-6);
        assert!((p[12 + f] as f64 - timers.contact_s()[f].min(1.0)).abs() < 1e-6);
    }
    assert!(p[4..8].iter().all(|&c| c == 1.0), "{p:?}");
    assert!(p[12..16].iter().all(|&t| t > 0.1), "{p:?}");
    // A wrong buffer is an error, not a panic.
    assert!(env.write_critic(&mut c0).is_err());
}

#[test]
fn a_teacher_warm_started_from_a_locomotion_policy_acts_as_it_did_until_trained() {
    use locotouch_env::training::{input_blocks, warm_start};
    use locotouch_policy::ActorCritic;
    let (loco_env, teacher_env) = (EnvConfig::locomotion_only(), EnvConfig::teacher());
    let dims = |env: &EnvConfig| {
        let w = |c: bool| input_blocks(env, c).iter().map(|b| b.1).sum::<usize>();
        (w(false), w(true))
    };
    let ((la, lc), (ta, tc)) = (dims(&loco_env), dims(&teacher_env));
    assert_eq!((la, lc, ta, tc), (270, 270, 348, 348));
    let net = |obs_dim, critic_obs_dim, seed| {
        ActorCritic::new(ActorCriticConfig {
            obs_dim,
            critic_obs_dim,
            actions: 12,
            actor_hidden: vec![32, 16],
            critic_hidden: vec![32, 16],
            initial_std: 0.5,
            seed,
            ..ActorCriticConfig::default()
        })
        .unwrap()
    };
    let mut loco = net(la, lc, 1);
    loco.head.log_std.value.iter_mut().for_each(|v| *v = -1.0);
    let mut teacher = net(ta, tc, 2);
    let report = warm_start(&loco, &loco_env, &mut teacher, &teacher_env, true).unwrap();
    assert_eq!(report.actor_copied, ["proprio"]);
    assert_eq!(report.actor_zeroed, ["object"]);
    assert_eq!(report.critic_zeroed, ["object"]);
    assert_eq!(teacher.head.log_std.value, loco.head.log_std.value);
    // Same actions and values from the proprioception, whatever the object state says.
    let proprio: Vec<f32> = (0..la)
        .map(|k| ((k * 37 % 101) as f32 / 50.0) - 1.0)
        .collect();
    let mut full = proprio.clone();
    full.extend((0..ta - la).map(|k| k as f32 * 0.1 - 3.0));
    let par = Threads::Count(1).par();
    let (mut a, mut b) = (vec![0.0; 12], vec![0.0; 12]);
    loco.act_inference(&proprio, 1, &mut a, par).unwrap();
    teacher.act_inference(&full, 1, &mut b, par).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-5, "{a:?} vs {b:?}");
    }
    // Networks of other widths are refused and the target is left as it was.
    let mut narrow = ActorCritic::new(ActorCriticConfig {
        actor_hidden: vec![64, 16],
        ..teacher.config.clone()
    })
    .unwrap();
    let before = narrow.clone();
    let e = warm_start(&loco, &loco_env, &mut narrow, &teacher_env, true).unwrap_err();
    assert!(e.to_string().contains("layer 0"), "{e}");
    assert_eq!(
        narrow.actor.layers[0].weight.value,
        before.actor.layers[0].weight.value
    );
}

/// Two worlds, each the other's mirror image (the object's lateral offset and yaw, the
/// command's lateral speed and yaw rate negated), noise and pushes off.
fn mirrored_pair(base: EnvConfig) -> (locotouch_env::TransportEnv, locotouch_env::TransportEnv) {
    let mut a = base;
    a.observation.add_noise = false;
    a.randomization.joint_offset_rad = 0.0;
    a.randomization.spawn_speed_m_s = 0.0;
    a.randomization.spawn_rpy_rad = [[0.0; 2]; 3];
    a.randomization.spawn_ang_vel_rad_s = [[0.0; 2]; 3];
    a.pushes.robot_interval_s = [1e6, 1e6];
    a.pushes.object_interval_s = [1e6, 1e6];
    a.observations.critic_privileged = true;
    a.objects.y_m = [0.03, 0.03];
    a.objects.yaw_rad = [0.3, 0.3];
    let mut b = a.clone();
    b.objects.y_m = [-0.03, -0.03];
    b.objects.yaw_rad = [-0.3, -0.3];
    let mut ea = locotouch_env::TransportEnv::new(a, 7).unwrap();
    let mut eb = locotouch_env::TransportEnv::new(b, 7).unwrap();
    ea.reset(None).unwrap();
    eb.reset(None).unwrap();
    (ea, eb)
}

/// The largest difference between the mirror of `a`'s observations and `b`'s (actor,
/// critic) after `steps` steps of `a` under smooth random actions and of `b` under their
/// image by `action_map`, and the largest relative difference of their rewards.
fn mirror_gap(
    base: &EnvConfig,
    mirror: &locotouch_policy::Mirror,
    action_map: &locotouch_policy::SignedPermutation,
    steps: usize,
) -> (f32, f32, f32) {
    use rand::{Rng, SeedableRng};
    let (mut a, mut b) = mirrored_pair(base.clone());
    let command = [0.4f32, 0.2, 0.5];
    let mirrored_command = [0.4f32, -0.2, -0.5];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut act = [0.0f32; 12];
    let mut act_b = [0.0f32; 12];
    let mut reward_gap = 0.0f32;
    for t in 0..steps {
        a.set_command(command);
        b.set_command(mirrored_command);
        for (j, x) in act.iter_mut().enumerate() {
            let k = 0.15 * (t as f32 * 0.3).sin() * if j % 3 == 1 { 1.0 } else { 0.5 };
            *x = k + rng.random_range(-0.25..0.25);
        }
        action_map.apply(&act, &mut act_b);
        let ra = a.step(&act).unwrap();
        let rb = b.step(&act_b).unwrap();
        reward_gap = reward_gap.max((ra.reward - rb.reward).abs() / ra.reward.abs().max(1.0));
    }
    a.set_command(command);
    b.set_command(mirrored_command);
    let gap = |write: &dyn Fn(&locotouch_env::TransportEnv, &mut Vec<f32>),
               map: &locotouch_policy::SignedPermutation| {
        let (mut xa, mut xb) = (Vec::new(), Vec::new());
        write(&a, &mut xa);
        write(&b, &mut xb);
        let mut m = vec![0.0; xa.len()];
        map.apply(&xa, &mut m);
        m.iter()
            .zip(&xb)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    };
    let actor = gap(
        &|e, v| {
            v.resize(e.actor_dim(), 0.0);
            e.write_actor(v).unwrap();
        },
        &mirror.actor_obs,
    );
    let critic = gap(
        &|e, v| {
            v.resize(e.critic_dim(), 0.0);
            e.write_critic(v).unwrap();
        },
        &mirror.critic_obs,
    );
    (actor, critic, reward_gap)
}

#[test]
fn the_mirror_maps_a_world_onto_its_mirror_image() {
    for base in [EnvConfig::teacher(), EnvConfig::locomotion_only()] {
        let mut cfg = base.clone();
        cfg.observations.critic_privileged = true;
        let mirror = locotouch_env::training::mirror(&cfg).unwrap();
        let (a, _) = mirrored_pair(cfg.clone());
        let mirror = mirror.validated(a.actor_dim(), a.critic_dim(), 12).unwrap();
        // Once the history holds only the commands set (the reset's own command, drawn alike
        // in both, leaves it after `history` steps), the two worlds are each other's image
        // up to the solver's fixed order over the legs.
        let steps = cfg.observation.history + 1;
        let (actor, critic, reward) = mirror_gap(&cfg, &mirror, &mirror.actions, steps);
        assert!(actor < 0.03 && critic < 0.03, "{actor} {critic}");
        // Every reward of the task is the same for a world and its image.
        assert!(reward < 5e-3, "{reward}");
        // The same worlds with the hips' signs left out of the action's image part at once.
        let no_hip_sign = locotouch_policy::SignedPermutation::new(
            mirror.actions.source().to_vec(),
            vec![false; 12],
        )
        .unwrap();
        let (wrong, _, _) = mirror_gap(&cfg, &mirror, &no_hip_sign, steps);
        assert!(wrong > 5.0 * actor.max(1e-3), "{wrong} against {actor}");
    }
}
