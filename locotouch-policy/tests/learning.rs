//! The algorithms learn, checkpoints hold, and bad checkpoints are refused.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;

use locotouch_policy::checkpoint;
use locotouch_policy::{
    ActorCritic, ActorCriticConfig, CueMemoryTask, CueOracle, Dagger, DaggerConfig, Memory, Module,
    Par, Pendulum, PolicyError, Ppo, PpoConfig, PpoRunner, Rollout, RolloutCollector, RunnerConfig,
    StepBuffers, Student, StudentConfig, StudentRuntime, Threads, VecEnv, iteration_seed,
    update_rng, worker_seed,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn cue_student(memory: Memory) -> StudentConfig {
    StudentConfig {
        proprio_dim: 1,
        tactile_channels: 2,
        tactile_rows: 17,
        tactile_cols: 13,
        conv_channels: 4,
        tactile_embedding: 16,
        memory,
        memory_hidden: 32,
        encoder_hidden: vec![32],
        encoder_out: 16,
        backbone_hidden: vec![32],
        actions: 1,
        seed: 3,
    }
}

fn distil(memory: Memory) -> (f32, f32) {
    let cfg = DaggerConfig {
        bc_steps: 2000,
        dagger_iterations: 2,
        steps_per_iteration: 1000,
        epochs_base: 40,
        bc_epochs: None,
        epochs_per_iteration: 10,
        batch_steps: 400,
        max_episode_steps: 10,
        learning_rate: 3e-3,
        weight_decay: 0.0,
        seed: 1,
    };
    let mut dagger =
        Dagger::new(cfg, Student::new(cue_student(memory)).unwrap(), Par::Seq).unwrap();
    let mut env = CueMemoryTask::new(20, 10, 17, 13, 7);
    let stats = dagger.run(&mut env, &mut CueOracle, |_| {}).unwrap();
    assert_eq!(stats.len(), 3);
    assert_eq!(stats[0].buffer_steps, 2000);
    assert_eq!(stats[2].buffer_steps, 4000);
    // Fresh evaluation with the student acting from a reset memory.
    let mut eval = CueMemoryTask::new(50, 10, 17, 13, 99);
    let got = dagger
        .collect(&mut eval, &mut CueOracle, 1000, true)
        .unwrap();
    assert_eq!((got.completed_steps, got.episodes), (1000, 100));
    (stats.last().unwrap().train_loss, got.mse)
}

#[test]
fn dagger_trains_a_gru_student_on_a_task_that_needs_memory() {
    let (loss, mse) = distil(Memory::Gru);
    assert!(loss < 0.05, "GRU student training loss {loss}");
    assert!(mse < 0.1, "GRU student acting MSE {mse}");
}

#[test]
fn a_memoryless_student_provably_fails_the_memory_task() {
    // After the first step the observation is the same for both cues, so no memoryless
    // policy beats predicting 0 there: MSE >= (len - 1) / len = 0.9.
    let (loss, mse) = distil(Memory::None);
    assert!(loss > 0.8, "memoryless training loss {loss}");
    assert!(mse > 0.8, "memoryless acting MSE {mse}");
}

fn pendulum_setup(seed: u64) -> (ActorCriticConfig, PpoConfig) {
    // The example's recipe with shorter rollouts, so that the test stays quick.
    let ppo = PpoConfig {
        steps_per_env: 64,
        minibatches: 8,
        ..PpoConfig::pendulum()
    };
    (ActorCriticConfig::pendulum(seed), ppo)
}

fn evaluate(policy: &mut ActorCritic) -> f64 {
    let mut env = Pendulum::new(50, 4242);
    let mut b = StepBuffers::for_env(&env);
    env.reset(&mut b).unwrap();
    let mut a = vec![0.0f32; 50];
    let mut total = 0.0;
    for _ in 0..Pendulum::MAX_STEPS {
        let obs = b.obs.clone();
        policy.act_inference(&obs, 50, &mut a, Par::Seq).unwrap();
        env.step(&a, &mut b).unwrap();
        total += b.rewards.iter().map(|&r| f64::from(r)).sum::<f64>();
    }
    total / 50.0
}

#[test]
fn ppo_improves_the_pendulum_policy() {
    let (policy, ppo) = pendulum_setup(2);
    let env = Pendulum::new(16, 2).with_reward_scale(0.1);
    let cfg = RunnerConfig {
        progress: false,
        ..RunnerConfig::default()
    };
    let mut runner = PpoRunner::ppo(env, policy, ppo, cfg).unwrap();
    let before = evaluate(&mut runner.algorithm.ppo.policy);
    runner.learn(60).unwrap();
    let after = evaluate(&mut runner.algorithm.ppo.policy);
    assert!(
        before < -900.0,
        "an untrained policy should not hold the pendulum up ({before})"
    );
    assert!(
        after > before + 300.0,
        "PPO did not learn: {before} -> {after}"
    );
}

#[test]
fn training_is_deterministic_and_resumes_without_losing_progress() {
    let dir = std::env::temp_dir().join(format!("locotouch-resume-{}", std::process::id()));
    let make = || {
        let (policy, ppo) = pendulum_setup(5);
        let cfg = RunnerConfig {
            progress: false,
            seed: 5,
            ..RunnerConfig::default()
        };
        PpoRunner::ppo(Pendulum::new(4, 5).with_reward_scale(0.1), policy, ppo, cfg).unwrap()
    };
    let mut a = make();
    a.learn(3).unwrap();
    let mut b = make();
    b.learn(3).unwrap();
    let (mut pa, mut pb) = (Vec::new(), Vec::new());
    a.algorithm
        .ppo
        .policy
        .visit(&mut |p| pa.extend_from_slice(&p.value));
    b.algorithm
        .ppo
        .policy
        .visit(&mut |p| pb.extend_from_slice(&p.value));
    assert_eq!(pa, pb, "same seed, same result");
    let path = dir.join("ck.safetensors");
    a.save(&path).unwrap();
    let mut c = make();
    c.resume(&path).unwrap();
    assert_eq!(c.iteration, 3);
    assert_eq!(c.total_steps, a.total_steps);
    assert_eq!(
        c.algorithm.ppo.optimizer.step,
        a.algorithm.ppo.optimizer.step
    );
    assert_eq!(
        c.algorithm.ppo.optimizer.config.learning_rate,
        a.algorithm.ppo.optimizer.config.learning_rate
    );
    assert_eq!(c.algorithm.ppo.optimizer.m, a.algorithm.ppo.optimizer.m);
    let mut pc = Vec::new();
    c.algorithm
        .ppo
        .policy
        .visit(&mut |p| pc.extend_from_slice(&p.value));
    assert_eq!(pa, pc);
    assert!(
        checkpoint::config_path(&path).is_file(),
        "the config is saved beside the checkpoint"
    );
    c.learn(1).unwrap();
    assert_eq!(c.iteration, 4);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_trainers_halves_apart_are_the_trainer_and_workers_concatenate() {
    let (policy, ppo) = pendulum_setup(7);
    let cfg = RunnerConfig {
        progress: false,
        seed: 7,
        ..RunnerConfig::default()
    };
    let mut runner = PpoRunner::ppo(Pendulum::new(4, 7), policy.clone(), ppo.clone(), cfg).unwrap();
    runner.learn(3).unwrap();

    // The halves as a distributed run holds them: a worker (environments, collector, a copy
    // of the networks that takes the learner's weights) and the learner.
    let split = |workers: usize| {
        let mut learner = Ppo::new(ppo.clone(), ActorCritic::new(policy.clone()).unwrap()).unwrap();
        let mut envs: Vec<Pendulum> = (0..workers)
            .map(|k| Pendulum::new(4, worker_seed(7, k)))
            .collect();
        let mut collectors: Vec<RolloutCollector> =
            envs.iter().map(|e| RolloutCollector::new(e)).collect();
        let mut copy = ActorCritic::new(policy.clone()).unwrap();
        for it in 0..3 {
            let seed = iteration_seed(7, it);
            let mut parts = Vec::new();
            for (k, (env, c)) in envs.iter_mut().zip(&mut collectors).enumerate() {
                copy.set_flat_values(&learner.policy.flat_values()).unwrap();
                let mut r = Rollout::default();
                let mut rng = ChaCha8Rng::seed_from_u64(worker_seed(seed, k));
                c.collect(
                    env,
                    &mut copy,
                    ppo.steps_per_env,
                    &mut rng,
                    Par::Seq,
                    &mut r,
                )
                .unwrap();
                parts.push(r);
            }
            let mut merged = Rollout::concat_envs(&parts).unwrap();
            assert_eq!(merged.envs, 4 * workers);
            learner
                .learn(&mut merged, &mut update_rng(seed), Par::Seq)
                .unwrap();
        }
        learner.policy.flat_values()
    };
    assert_eq!(
        split(1),
        runner.algorithm.ppo.policy.flat_values(),
        "one worker is the in-process trainer, to the bit"
    );
    let two = split(2);
    assert_eq!(
        two,
        split(2),
        "a fixed seed and worker count give the same run"
    );
    assert_ne!(two, split(1));
    assert!(two.iter().all(|v| v.is_finite()));
}

#[test]
fn rollouts_concatenate_step_by_step_and_refuse_a_mismatch() {
    let part = |envs: usize, tag: f32| Rollout {
        steps: 2,
        envs,
        obs: (0..2 * envs * 3).map(|i| tag + i as f32).collect(),
        critic_obs: (0..2 * envs).map(|i| tag + i as f32).collect(),
        actions: vec![tag; 2 * envs],
        means: vec![tag; 2 * envs],
        rewards: (0..2 * envs).map(|i| tag + i as f32).collect(),
        values: vec![tag; 2 * envs],
        log_probs: vec![tag; 2 * envs],
        dones: (0..2 * envs).map(|i| i % 2 == 0).collect(),
        time_outs: vec![false; 2 * envs],
        last_values: vec![tag; envs],
        log_std: vec![0.5],
        ..Rollout::default()
    };
    let (a, b) = (part(1, 100.0), part(2, 200.0));
    let m = Rollout::concat_envs(&[a.clone(), b.clone()]).unwrap();
    assert_eq!((m.steps, m.envs), (2, 3));
    // Step 0: a's env, then b's two; step 1 likewise.
    assert_eq!(m.rewards, vec![100.0, 200.0, 201.0, 101.0, 202.0, 203.0]);
    assert_eq!(&m.obs[..3], &[100.0, 101.0, 102.0]);
    assert_eq!(&m.obs[3..9], &[200.0, 201.0, 202.0, 203.0, 204.0, 205.0]);
    assert_eq!(m.last_values, vec![100.0, 200.0, 200.0]);
    assert_eq!(m.dones, vec![true, true, false, false, true, false]);
    let mut stale = b.clone();
    stale.log_std = vec![0.4];
    assert!(
        Rollout::concat_envs(&[a.clone(), stale]).is_err(),
        "another policy's noise"
    );
    let mut short = b;
    short.rewards.pop();
    assert!(Rollout::concat_envs(&[a, short]).is_err());
    assert!(Rollout::concat_envs(&[]).is_err());
    let mut net = ActorCritic::new(ActorCriticConfig::pendulum(1)).unwrap();
    let flat = net.flat_values();
    assert!(net.set_flat_values(&flat[1..]).is_err());
    assert_eq!(net.flat_values(), flat, "a wrong length changes nothing");
}

#[test]
fn bad_checkpoints_get_clear_errors_and_change_nothing() {
    let dir = std::env::temp_dir().join(format!("locotouch-ck-{}", std::process::id()));
    let small = ActorCriticConfig {
        obs_dim: 4,
        critic_obs_dim: 4,
        actions: 2,
        actor_hidden: vec![8],
        critic_hidden: vec![8],
        ..ActorCriticConfig::default()
    };
    let net = ActorCritic::new(small.clone()).unwrap();
    let path = dir.join("net.safetensors");
    let mut meta = BTreeMap::new();
    meta.insert("config".to_string(), serde_json::to_string(&small).unwrap());
    checkpoint::save(&path, &net, &[], &meta).unwrap();
    // Round trip.
    let mut other = ActorCritic::new(ActorCriticConfig {
        seed: 9,
        ..small.clone()
    })
    .unwrap();
    checkpoint::read(&path)
        .unwrap()
        .load_into(&mut other)
        .unwrap();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    net.visit(&mut |p| a.extend_from_slice(&p.value));
    other.visit(&mut |p| b.extend_from_slice(&p.value));
    assert_eq!(a, b);
    // Wrong shape: a wider network refuses the file and keeps its weights.
    let mut wide = ActorCritic::new(ActorCriticConfig {
        actor_hidden: vec![16],
        ..small.clone()
    })
    .unwrap();
    let mut before = Vec::new();
    wide.visit(&mut |p| before.extend_from_slice(&p.value));
    let e = checkpoint::read(&path)
        .unwrap()
        .load_into(&mut wide)
        .unwrap_err();
    assert!(
        matches!(e, PolicyError::Checkpoint { .. }) && e.to_string().contains("shape"),
        "{e}"
    );
    let mut after = Vec::new();
    wide.visit(&mut |p| after.extend_from_slice(&p.value));
    assert_eq!(before, after);
    // Another kind of network.
    let student = Student::new(StudentConfig {
        proprio_dim: 1,
        conv_channels: 2,
        tactile_embedding: 4,
        memory_hidden: 4,
        encoder_hidden: vec![],
        encoder_out: 2,
        backbone_hidden: vec![],
        actions: 1,
        ..StudentConfig::default()
    })
    .unwrap();
    let mut student2 = student.clone();
    assert!(
        checkpoint::read(&path)
            .unwrap()
            .load_into(&mut student2)
            .is_err()
    );
    // Truncated and corrupt files.
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert!(matches!(
        checkpoint::read(&cut),
        Err(PolicyError::Checkpoint { .. })
    ));
    let garbage = dir.join("garbage.safetensors");
    std::fs::write(&garbage, b"\xff\xff\xff\xff\xff\xff\xff\x7fnot a header").unwrap();
    assert!(matches!(
        checkpoint::read(&garbage),
        Err(PolicyError::Checkpoint { .. })
    ));
    let mut flipped = bytes.clone();
    let n = flipped.len();
    // Make the last float a NaN.
    flipped[n - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
    let nan = dir.join("nan.safetensors");
    std::fs::write(&nan, &flipped).unwrap();
    let e = checkpoint::read(&nan).unwrap_err();
    assert!(e.to_string().contains("non-finite"), "{e}");
    assert!(matches!(
        checkpoint::read(&dir.join("missing.safetensors")),
        Err(PolicyError::Io { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_single_sample_student_carries_its_memory_and_resets() {
    let cfg = cue_student(Memory::Gru);
    let student = Student::new(cfg.clone()).unwrap();
    let mut rt = StudentRuntime::new(student.clone(), 1, Threads::Single.par()).unwrap();
    let p = vec![0.5f32];
    let mut cue = vec![0.0f32; cfg.tactile_dim()];
    cue[..10].fill(1.0);
    let blank = vec![0.0f32; cfg.tactile_dim()];
    let mut a1 = [0.0f32];
    let mut a2 = [0.0f32];
    rt.step(&p, &cue, &mut a1).unwrap();
    rt.step(&p, &blank, &mut a2).unwrap();
    // The same blank input right after a reset gives another action: the memory mattered.
    rt.reset();
    let mut a3 = [0.0f32];
    rt.step(&p, &blank, &mut a3).unwrap();
    assert_ne!(a2, a3);
    // The runtime agrees with the sequence forward pass.
    let mut cache = locotouch_policy::StudentCache::default();
    let mut tact = cue.clone();
    tact.extend_from_slice(&blank);
    student
        .forward(&[0.5, 0.5], &tact, 2, 1, None, &mut cache, Par::Seq)
        .unwrap();
    assert!((cache.actions()[1] - a2[0]).abs() < 1e-6);
    assert!(rt.step(&p, &blank[..5], &mut a1).is_err());
}

#[test]
fn a_two_thread_student_runtime_acts_as_the_one_thread_runtime_to_the_bit() {
    use rand::Rng;
    // The paper's student at batch 1: with two threads a helper thread computes half of each
    // large product (the GRU's, the MLPs' wide layers).
    let student = Student::new(StudentConfig::default()).unwrap();
    let cfg = student.config.clone();
    let mut one = StudentRuntime::new(student.clone(), 1, Threads::Single.par()).unwrap();
    let mut two = StudentRuntime::new(student.clone(), 1, Threads::Count(2).par()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut a1, mut a2) = (vec![0.0f32; cfg.actions], vec![0.0f32; cfg.actions]);
    let mut trained = student.clone();
    trained.visit_mut(&mut |p| p.value.iter_mut().for_each(|v| *v *= 1.5));
    for step in 0..120 {
        let prop: Vec<f32> = (0..cfg.proprio_dim)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let tac: Vec<f32> = (0..cfg.tactile_dim())
            .map(|_| if rng.random::<f32>() < 0.1 { 1.0 } else { 0.0 })
            .collect();
        one.step(&prop, &tac, &mut a1).unwrap();
        two.step(&prop, &tac, &mut a2).unwrap();
        assert_eq!(a1, a2, "step {step}");
        match step {
            // The memory reset on both, new weights on both, and a clone.
            40 => {
                one.reset();
                two.reset();
            }
            60 => {
                one.replace_student(trained.clone()).unwrap();
                two.replace_student(trained.clone()).unwrap();
            }
            80 => two = two.clone(),
            // A bad input is refused and loses nothing: the next step agrees again.
            100 => {
                assert!(two.step(&prop[..3], &tac, &mut a2).is_err());
                assert!(two.step(&prop, &tac[..5], &mut a2).is_err());
            }
            // A helper that parked between steps (a 50 Hz loop) is woken by the next.
            110 => std::thread::sleep(std::time::Duration::from_millis(5)),
            _ => {}
        }
    }
}

#[test]
fn results_are_bit_identical_whatever_the_thread_count() {
    let mut net = ActorCritic::new(ActorCriticConfig::default()).unwrap();
    // Batches split into row blocks per thread (odd sizes too) and one too small to split.
    for batch in [300, 512, 1001, 4096] {
        let obs: Vec<f32> = (0..batch * 348)
            .map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0)
            .collect();
        let mut one = vec![0.0f32; batch * 12];
        let mut two = vec![0.0f32; batch * 12];
        net.act_inference(&obs, batch, &mut one, Threads::Single.par())
            .unwrap();
        net.act_inference(&obs, batch, &mut two, Threads::Count(2).par())
            .unwrap();
        assert_eq!(one, two, "batch {batch}");
    }
    // A training run: same seed, one or two threads, same weights.
    let run = |threads| {
        let (policy, ppo) = pendulum_setup(11);
        let cfg = RunnerConfig {
            progress: false,
            seed: 11,
            threads,
            ..RunnerConfig::default()
        };
        let mut r = PpoRunner::ppo(
            Pendulum::new(8, 11).with_reward_scale(0.1),
            policy,
            ppo,
            cfg,
        )
        .unwrap();
        r.learn(2).unwrap();
        let mut p = Vec::new();
        r.algorithm
            .ppo
            .policy
            .visit(&mut |x| p.extend_from_slice(&x.value));
        p
    };
    assert_eq!(run(Threads::Single), run(Threads::Count(2)));
}

#[test]
fn a_ppo_update_of_large_mini_batches_is_bit_identical_whatever_the_thread_count() {
    use locotouch_policy::{Ppo, Rollout};
    use rand::SeedableRng;
    // Two mini-batches of 2,050 rows (past the backward pass's row blocks, with a short last
    // block): the actor's and the critic's sides run one after the other on one thread, side
    // by side on two, and side by side each on two threads on four.
    let n = 4100;
    let wave = |len: usize, k: usize| -> Vec<f32> {
        (0..len)
            .map(|i| (((i * k) % 1009) as f32 / 504.5 - 1.0) * 0.8)
            .collect()
    };
    let run = |threads: Threads| {
        let config = ActorCriticConfig {
            obs_dim: 40,
            critic_obs_dim: 44,
            actor_hidden: vec![64, 32],
            critic_hidden: vec![48, 32],
            ..ActorCriticConfig::default()
        };
        let mut ppo = Ppo::new(
            PpoConfig {
                epochs: 2,
                minibatches: 2,
                steps_per_env: 1,
                ..PpoConfig::default()
            },
            ActorCritic::new(config).unwrap(),
        )
        .unwrap();
        let mut r = Rollout {
            steps: 1,
            envs: n,
            obs: wave(n * 40, 7919),
            critic_obs: wave(n * 44, 104_729),
            actions: wave(n * 12, 31),
            values: wave(n, 17),
            returns: wave(n, 23),
            advantages: wave(n, 29),
            rewards: vec![0.0; n],
            dones: vec![false; n],
            time_outs: vec![false; n],
            ..Rollout::default()
        };
        r.means = vec![0.0; n * 12];
        ppo.policy
            .act_inference(&r.obs, n, &mut r.means, threads.par())
            .unwrap();
        r.log_std = ppo.policy.head.log_std.value.clone();
        r.log_probs = vec![0.0; n];
        ppo.policy
            .head
            .log_prob(&r.means, &r.actions, &mut r.log_probs);
        let mut shuffle = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let stats = ppo.update(&r, &mut shuffle, threads.par()).unwrap();
        let mut p = Vec::new();
        ppo.policy.visit(&mut |x| p.extend_from_slice(&x.value));
        (p, stats)
    };
    let (one, stats) = run(Threads::Single);
    assert!(stats.value_loss > 0.0 && stats.kl > 0.0, "{stats:?}");
    let fresh = ActorCritic::new(ActorCriticConfig {
        obs_dim: 40,
        critic_obs_dim: 44,
        actor_hidden: vec![64, 32],
        critic_hidden: vec![48, 32],
        ..ActorCriticConfig::default()
    })
    .unwrap();
    let mut initial = Vec::new();
    fresh.visit(&mut |x| initial.extend_from_slice(&x.value));
    assert_ne!(one, initial, "the update moved no weight");
    for threads in [Threads::Count(2), Threads::Count(4)] {
        let (other, other_stats) = run(threads);
        assert_eq!(one, other, "{threads:?}");
        assert_eq!(stats, other_stats, "{threads:?}");
    }
}

/// Behaviour cloning on 400 steps, one DAgger iteration of 200, a few passes: a run in seconds.
fn small_dagger() -> DaggerConfig {
    DaggerConfig {
        bc_steps: 400,
        dagger_iterations: 1,
        steps_per_iteration: 200,
        epochs_base: 2,
        epochs_per_iteration: 1,
        batch_steps: 200,
        ..DaggerConfig::default()
    }
}

#[test]
fn the_same_runner_drives_dagger_logs_it_and_resumes_it() {
    use locotouch_policy::{DaggerTrainer, Runner};
    let dir = std::env::temp_dir().join(format!("locotouch-dagger-{}", std::process::id()));
    let make = || {
        let cfg = small_dagger();
        let dagger = Dagger::new(
            cfg,
            Student::new(cue_student(Memory::Gru)).unwrap(),
            Par::Seq,
        )
        .unwrap();
        let trainer = DaggerTrainer {
            dagger,
            env: CueMemoryTask::new(10, 10, 17, 13, 3),
            teacher: CueOracle,
        };
        Runner::new(
            trainer,
            RunnerConfig {
                progress: false,
                log_dir: Some(dir.clone()),
                ..RunnerConfig::default()
            },
        )
    };
    let mut runner = make();
    runner.learn(2).unwrap();
    assert_eq!(runner.total_steps, 600);
    assert_eq!(runner.history[1].get("buffer_steps"), Some(600.0));
    let csv = std::fs::read_to_string(dir.join("training.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.contains("train_loss") && header.contains("collection_mse"),
        "{header}"
    );
    assert_eq!(csv.lines().count(), 3);
    let mut resumed = make();
    resumed
        .resume(&dir.join("dagger_last.safetensors"))
        .unwrap();
    assert_eq!((resumed.iteration, resumed.total_steps), (2, 600));
    let (mut a, mut b) = (Vec::new(), Vec::new());
    runner
        .algorithm
        .dagger
        .student
        .visit(&mut |p| a.extend_from_slice(&p.value));
    resumed
        .algorithm
        .dagger
        .student
        .visit(&mut |p| b.extend_from_slice(&p.value));
    assert_eq!(a, b);
    assert_eq!(
        resumed.algorithm.dagger.optimizer.step,
        runner.algorithm.dagger.optimizer.step
    );
    // A PPO checkpoint is not a DAgger checkpoint.
    let (policy, ppo) = pendulum_setup(1);
    let mut p = PpoRunner::ppo(
        Pendulum::new(2, 1),
        policy,
        ppo,
        RunnerConfig {
            progress: false,
            ..RunnerConfig::default()
        },
    )
    .unwrap();
    assert!(p.resume(&dir.join("dagger_last.safetensors")).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A point mass that must move at a commanded speed, rewarded as the transport task rewards its
/// tracking (`0.02 exp(-|v - c| / 0.25)`) beside a larger constant alive term; the command is
/// redrawn every 50 steps and is part of the observation, the speed is observed with noise.
/// A policy that ignores its command scores about 0.42 of the tracking reward.
struct CommandedMass {
    v: Vec<f32>,
    c: Vec<f32>,
    t: Vec<u32>,
    rng: rand_chacha::ChaCha8Rng,
}

impl CommandedMass {
    const EPISODE: u32 = 200;

    fn new(n: usize, seed: u64) -> Self {
        use rand::SeedableRng;
        Self {
            v: vec![0.0; n],
            c: vec![0.0; n],
            t: vec![0; n],
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed),
        }
    }

    fn observe(&mut self, out: &mut StepBuffers) {
        use rand::Rng;
        for e in 0..self.v.len() {
            let noisy = self.v[e] + self.rng.random_range(-0.1..0.1);
            out.obs[2 * e..2 * e + 2].copy_from_slice(&[self.c[e], noisy]);
            out.critic_obs[2 * e..2 * e + 2].copy_from_slice(&[self.c[e], self.v[e]]);
        }
    }
}

impl VecEnv for CommandedMass {
    fn num_envs(&self) -> usize {
        self.v.len()
    }
    fn obs_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn reset(&mut self, out: &mut StepBuffers) -> locotouch_policy::Result<()> {
        use rand::Rng;
        for e in 0..self.v.len() {
            self.v[e] = 0.0;
            self.c[e] = self.rng.random_range(-0.5..0.5);
            self.t[e] = self.rng.random_range(0..Self::EPISODE);
        }
        self.observe(out);
        Ok(())
    }
    fn step(&mut self, actions: &[f32], out: &mut StepBuffers) -> locotouch_policy::Result<()> {
        use rand::Rng;
        for (e, &action) in actions.iter().enumerate().take(self.v.len()) {
            let a = action.clamp(-4.0, 4.0);
            self.v[e] = 0.8 * self.v[e] + 0.05 * a;
            out.rewards[e] = 0.2 + 0.02 * (-(self.v[e] - self.c[e]).abs() / 0.25).exp();
            self.t[e] += 1;
            out.terminated[e] = false;
            out.truncated[e] = self.t[e] >= Self::EPISODE;
            if out.truncated[e] {
                self.t[e] = 0;
                self.v[e] = 0.0;
            }
            if self.t[e].is_multiple_of(50) {
                self.c[e] = self.rng.random_range(-0.5..0.5);
            }
        }
        self.observe(out);
        Ok(())
    }
}

/// The tracking signal of the transport task is small beside its alive term; PPO with the
/// authors' hyper-parameters must still learn to follow the command.
#[test]
fn ppo_learns_to_follow_a_commanded_speed_next_to_a_large_alive_reward() {
    let env = CommandedMass::new(64, 5);
    let policy = ActorCriticConfig {
        obs_dim: 2,
        critic_obs_dim: 2,
        actions: 1,
        actor_hidden: vec![32, 32],
        critic_hidden: vec![32, 32],
        seed: 5,
        ..ActorCriticConfig::default()
    };
    let cfg = RunnerConfig {
        progress: false,
        ..RunnerConfig::default()
    };
    let mut runner = PpoRunner::ppo(env, policy, PpoConfig::default(), cfg).unwrap();
    let error = |net: &mut ActorCritic| {
        // Mean |v - c| over commands across the range, acting on the mean action.
        let mut total = 0.0;
        for k in 0..11 {
            let c = -0.5 + 0.1 * k as f32;
            let mut v = 0.0f32;
            let mut a = [0.0f32];
            for step in 0..60 {
                net.act_inference(&[c, v], 1, &mut a, Par::Seq).unwrap();
                v = 0.8 * v + 0.05 * a[0].clamp(-4.0, 4.0);
                if step >= 30 {
                    total += (v - c).abs() / 30.0;
                }
            }
        }
        total / 11.0
    };
    let before = error(&mut runner.algorithm.ppo.policy);
    runner.learn(150).unwrap();
    let after = error(&mut runner.algorithm.ppo.policy);
    // Standing still errs by 0.27 on average over these commands.
    assert!(
        before > 0.15,
        "an untrained policy should not track ({before:.3})"
    );
    assert!(after < 0.1, "tracking error {before:.3} -> {after:.3}");
}

#[test]
fn the_dagger_halves_apart_are_the_runner_and_packed_episodes_come_back_whole() {
    use locotouch_policy::{
        Collection, DaggerCollector, DaggerTrainer, DistillEnv, EpisodeBatch, Runner,
        dagger_figures,
    };
    let cfg = small_dagger();
    let student = || Student::new(cue_student(Memory::Gru)).unwrap();
    let env = || CueMemoryTask::new(10, 10, 17, 13, 3);
    let mut runner = Runner::new(
        DaggerTrainer {
            dagger: Dagger::new(cfg.clone(), student(), Par::Seq).unwrap(),
            env: env(),
            teacher: CueOracle,
        },
        RunnerConfig {
            progress: false,
            seed: 5,
            ..RunnerConfig::default()
        },
    );
    runner.learn(2).unwrap();

    // The same run in halves: a worker collects with the weights it is sent, the learner
    // trains on the packed episodes.
    let mut learner = Dagger::new(cfg.clone(), student(), Par::Seq).unwrap();
    let mut worker_env = env();
    let (p, t, a) = (
        worker_env.proprio_dim(),
        worker_env.tactile_dim(),
        worker_env.action_dim(),
    );
    let mut collector = DaggerCollector::new(cfg.max_episode_steps, Par::Seq);
    let mut worker_student = student();
    for it in 0..2 {
        worker_student
            .set_flat_values(&learner.student.flat_values())
            .unwrap();
        let mut episodes = Vec::new();
        let got = collector
            .collect(
                &mut worker_env,
                &mut CueOracle,
                &worker_student,
                cfg.iteration_steps(it),
                it > 0,
                &mut episodes,
            )
            .unwrap();
        let packed = EpisodeBatch::pack(&episodes, p, t, a).unwrap();
        assert!(matches!(
            packed.tactile,
            locotouch_policy::PackedTactile::Bits(_)
        ));
        assert_eq!(packed.steps(), got.completed_steps);
        let back = packed.unpack().unwrap();
        assert_eq!(back, episodes);
        learner.buffer.extend(back);
        let loss = learner.train_iteration(it, iteration_seed(5, it)).unwrap();
        let figures = dagger_figures(&learner, it, &Collection::merge(&[got]), loss, 0.0, 0.0);
        let timed = ["collect_s", "train_s", "train_us_per_step"];
        let ours: Vec<_> = figures
            .iter()
            .filter(|f| !timed.contains(&f.0.as_str()))
            .collect();
        let theirs: Vec<_> = runner.history[it]
            .figures
            .iter()
            .filter(|f| !timed.contains(&f.0.as_str()))
            .collect();
        assert_eq!(ours, theirs, "iteration {it}");
    }
    assert_eq!(
        learner.student.flat_values(),
        runner.algorithm.dagger.student.flat_values()
    );

    // Collections merge as one: counts summed, the MSE weighted by the steps.
    let merged = Collection::merge(&[
        Collection {
            completed_steps: 10,
            episodes: 1,
            terminated: 1,
            env_steps: 30,
            mse: 1.0,
        },
        Collection {
            completed_steps: 20,
            episodes: 2,
            terminated: 0,
            env_steps: 10,
            mse: 3.0,
        },
    ]);
    assert_eq!(
        (merged.completed_steps, merged.episodes, merged.terminated),
        (30, 3, 1)
    );
    assert_eq!((merged.env_steps, merged.mse), (40, 1.5));
}

#[test]
fn packed_episodes_keep_dense_maps_and_refuse_wrong_sizes() {
    use locotouch_policy::{Episode, EpisodeBatch, PackedTactile};
    let episode = |len: usize, value: f32| {
        let mut e = Episode::new(10);
        for s in 0..len {
            e.proprio.extend([s as f32, 1.0]);
            e.labels.push(-(s as f32));
            let mut frame = [0.0f32; 10];
            frame[s % 10] = if s == 1 { value } else { 1.0 };
            e.tactile.push(&frame).unwrap();
            e.len += 1;
        }
        e
    };
    let (bits, dense) = (episode(3, 1.0), episode(4, 0.25));
    assert!(matches!(
        dense.tactile,
        locotouch_policy::TactileFrames::Dense { .. }
    ));
    let all_bits = EpisodeBatch::pack(&[bits.clone(), bits.clone()], 2, 10, 1).unwrap();
    assert_eq!(
        all_bits.tactile,
        PackedTactile::Bits(vec![1, 0, 2, 0, 4, 0, 1, 0, 2, 0, 4, 0])
    );
    let mixed = [bits.clone(), dense.clone(), bits.clone()];
    let packed = EpisodeBatch::pack(&mixed, 2, 10, 1).unwrap();
    assert!(matches!(&packed.tactile, PackedTactile::Dense(v) if v.len() == 100));
    assert_eq!(packed.lengths, vec![3, 4, 3]);
    // Each episode comes back stored as it was (the binary ones as bits).
    assert_eq!(packed.unpack().unwrap(), mixed.to_vec());
    // Wrong widths and truncated arrays are errors.
    assert!(EpisodeBatch::pack(&mixed, 3, 10, 1).is_err());
    assert!(EpisodeBatch::pack(&mixed, 2, 9, 1).is_err());
    let mut short = packed.clone();
    short.labels.pop();
    assert!(short.unpack().is_err());
    let mut short = all_bits.clone();
    if let PackedTactile::Bits(b) = &mut short.tactile {
        b.pop();
    }
    assert!(short.unpack().is_err());
}
