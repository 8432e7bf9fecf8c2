//! Distillation on the batch: what the teacher and the student read, collection of whole
//! episodes, the student in the success protocol, and loading a trained student.

#![allow(clippy::unwrap_used)]

use locotouch_env::distill::{
    DistillBatch, DistillEnvConfig, DistillRecipe, StudentPolicy, TactileInput, load_student,
    student_env,
};
use locotouch_env::training::{EvalConfig, evaluate};
use locotouch_env::{EnvConfig, PROPRIO_FRAME};
use locotouch_policy::{
    ActorCritic, ActorCriticConfig, Dagger, DaggerConfig, DistillEnv, DistillObs, Module, Par,
    Student, StudentConfig, Threads, checkpoint,
};

fn obs_for(env: &DistillBatch) -> DistillObs {
    let n = env.num_envs();
    DistillObs {
        proprio: vec![0.0; n * env.proprio_dim()],
        tactile: vec![0.0; n * env.tactile_dim()],
        teacher: vec![0.0; n * env.teacher_obs_dim()],
    }
}

/// A small student of the environment's input widths.
fn small_student() -> StudentConfig {
    StudentConfig {
        conv_channels: 4,
        tactile_embedding: 8,
        memory_hidden: 16,
        encoder_hidden: vec![16],
        encoder_out: 8,
        backbone_hidden: vec![32],
        ..StudentConfig::default()
    }
}

#[test]
fn the_distillation_environment_is_the_authors_final_curriculum_with_the_skin_on() {
    let teacher = EnvConfig::teacher();
    let env = student_env(&teacher);
    assert!(env.observations.tactile && env.observations.object_state);
    assert_eq!(env.episode_length_s, 10.0);
    assert_eq!(
        (
            env.signal_chain.latency_min_s,
            env.signal_chain.latency_max_s
        ),
        (0.02, 0.04)
    );
    let batch = DistillBatch::new(
        env,
        &DistillEnvConfig {
            envs: 2,
            ..Default::default()
        },
    )
    .unwrap();
    let c = batch.batch().curriculum();
    assert!(c.finished());
    assert_eq!(c.zero_command_steps(), 50);
    assert_eq!(c.standing_share(), 0.05);
    assert_eq!(batch.batch().envs()[0].max_episode_steps(), 500);
    // The teacher's own environment (no skin) is refused with a reason.
    let err = DistillBatch::new(teacher, &DistillEnvConfig::default())
        .err()
        .unwrap();
    assert!(err.to_string().contains("tactile"), "{err}");
}

#[test]
fn the_student_reads_the_teachers_proprioception_and_the_binary_skin() {
    let env = student_env(&EnvConfig::teacher());
    let mut batch = DistillBatch::new(
        env.clone(),
        &DistillEnvConfig {
            envs: 3,
            seed: 5,
            ..Default::default()
        },
    )
    .unwrap();
    let mut obs = obs_for(&batch);
    assert_eq!(batch.proprio_dim(), PROPRIO_FRAME * 6);
    assert_eq!((batch.teacher_obs_dim(), batch.tactile_dim()), (348, 442));
    batch.reset(&mut obs).unwrap();
    let mut dones = vec![false; 3];
    let mut terminated = vec![false; 3];
    let mut felt = 0.0;
    for _ in 0..40 {
        batch
            .step(&[0.0; 36], &mut obs, &mut dones, &mut terminated)
            .unwrap();
        for e in 0..3 {
            assert_eq!(
                obs.proprio[e * 270..(e + 1) * 270],
                obs.teacher[e * 348..e * 348 + 270]
            );
        }
        assert!(obs.tactile.iter().all(|&v| v == 0.0 || v == 1.0));
        felt += obs.tactile.iter().sum::<f32>();
    }
    assert!(
        felt > 0.0,
        "the cylinder lies on the skin: some taxels read 1"
    );
    // The ablation: the same environment, the student feels nothing.
    let mut blind = DistillBatch::new(
        env,
        &DistillEnvConfig {
            envs: 3,
            seed: 5,
            tactile: TactileInput::Zeros,
        },
    )
    .unwrap();
    blind.reset(&mut obs).unwrap();
    for _ in 0..40 {
        blind
            .step(&[0.0; 36], &mut obs, &mut dones, &mut terminated)
            .unwrap();
        assert!(obs.tactile.iter().all(|&v| v == 0.0));
    }
}

#[test]
fn dagger_on_the_batch_stores_whole_episodes_and_the_skin_as_bits() {
    let mut env = student_env(&EnvConfig::teacher());
    env.episode_length_s = 0.5;
    let mut batch = DistillBatch::new(
        env,
        &DistillEnvConfig {
            envs: 4,
            seed: 1,
            ..Default::default()
        },
    )
    .unwrap();
    let mut teacher = ActorCritic::new(ActorCriticConfig {
        obs_dim: 348,
        critic_obs_dim: 348,
        actor_hidden: vec![16],
        critic_hidden: vec![16],
        ..ActorCriticConfig::default()
    })
    .unwrap();
    let config = DaggerConfig {
        bc_steps: 100,
        dagger_iterations: 1,
        steps_per_iteration: 60,
        epochs_base: 1,
        epochs_per_iteration: 1,
        batch_steps: 200,
        ..DaggerConfig::default()
    };
    let mut dagger = Dagger::new(config, Student::new(small_student()).unwrap(), Par::Seq).unwrap();
    let stats = dagger.run(&mut batch, &mut teacher, |_| {}).unwrap();
    assert_eq!(stats.len(), 2);
    assert!(stats[0].collected_steps >= 100 && stats[1].collected_steps >= 60);
    assert_eq!(
        dagger.buffer_steps(),
        stats[0].collected_steps + stats[1].collected_steps
    );
    assert!(stats.iter().all(|s| s.train_loss.is_finite()));
    for ep in &dagger.buffer {
        assert!(
            ep.len >= 1 && ep.len <= 25,
            "episodes of at most 0.5 s: {}",
            ep.len
        );
        assert_eq!(ep.tactile.bytes(), ep.len * 56, "442 bits a step");
    }
}

#[test]
fn a_trained_student_loads_runs_the_protocol_and_a_teacher_file_is_refused() {
    let dir = std::env::temp_dir().join(format!("locotouch-student-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let recipe = DistillRecipe {
        teacher: "models/teacher_warm".into(),
        env: student_env(&EnvConfig::teacher()),
        distill_env: DistillEnvConfig::default(),
        student: small_student(),
        dagger: DaggerConfig::default(),
    };
    recipe.save(&dir).unwrap();
    assert_eq!(DistillRecipe::load(&dir).unwrap(), recipe);
    let student = Student::new(small_student()).unwrap();
    let mut meta = std::collections::BTreeMap::new();
    meta.insert("kind".to_string(), "student".to_string());
    meta.insert(
        "config".to_string(),
        serde_json::to_string(&student.config).unwrap(),
    );
    let path = dir.join("dagger_last.safetensors");
    checkpoint::save(&path, &student, &[], &meta).unwrap();
    let loaded = load_student(&recipe, &path).unwrap();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    student.visit(&mut |p| a.extend_from_slice(&p.value));
    loaded.visit(&mut |p| b.extend_from_slice(&p.value));
    assert_eq!(a, b);
    // A recipe with another student shape refuses the file, saying what differs.
    let other = DistillRecipe {
        student: StudentConfig {
            memory_hidden: 32,
            ..small_student()
        },
        ..recipe.clone()
    };
    let err = load_student(&other, &path).unwrap_err().to_string();
    assert!(err.contains("memory"), "{err}");
    // A teacher checkpoint is not a student.
    let teacher = ActorCritic::new(ActorCriticConfig::default()).unwrap();
    let mut tmeta = std::collections::BTreeMap::new();
    tmeta.insert("kind".to_string(), "actor_critic".to_string());
    let tpath = dir.join("ppo_last.safetensors");
    checkpoint::save(&tpath, &teacher, &[], &tmeta).unwrap();
    let err = load_student(&recipe, &tpath).unwrap_err().to_string();
    assert!(err.contains("not a student"), "{err}");
    // The untrained student in the protocol: it runs, on the skin, and fails.
    let mut policy = StudentPolicy::new(loaded, TactileInput::Skin, Threads::Single);
    let eval = EvalConfig {
        trajectories: 4,
        worlds: 4,
        seed: 3,
        horizons_s: [0.5, 1.0],
    };
    let table = evaluate(&recipe.env, &mut policy, &eval).unwrap();
    assert_eq!(table.balance.trajectories, 4);
    // On an environment without the skin the student says what it is missing.
    let mut policy = StudentPolicy::new(student, TactileInput::Skin, Threads::Single);
    let err = evaluate(&EnvConfig::teacher(), &mut policy, &eval)
        .unwrap_err()
        .to_string();
    assert!(err.contains("tactile"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
