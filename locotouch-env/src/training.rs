//! Training and evaluation on [`BatchEnv`] with locotouch-policy (feature `policy`).
//!
//! [`TrainEnv`] is a [`BatchEnv`] as locotouch-policy's [`VecEnv`]: PPO's runner drives it
//! directly (`Runner::ppo(TrainEnv::new(..)?, ..)`), its observations are written straight
//! into the trainer's buffers, every reward term, episode length, curriculum level and
//! termination cause is logged, and the curriculum travels in the checkpoints.
//!
//! [`evaluate`] is the paper's success protocol: balancing (B, zero commands) and transport
//! (T, non-zero commands from the final ranges), success = no termination for 5 s and for
//! 10 s, in the training environment.
//!
//! ```no_run
//! use locotouch_env::EnvConfig;
//! use locotouch_env::training::{TrainEnv, TrainEnvConfig};
//! use locotouch_policy::{ActorCriticConfig, PpoConfig, Runner, RunnerConfig, VecEnv};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let env = TrainEnv::new(EnvConfig::teacher(), TrainEnvConfig { envs: 64, seed: 1, ..Default::default() })?;
//! let policy = ActorCriticConfig {
//!     obs_dim: env.obs_dim(),
//!     critic_obs_dim: env.critic_obs_dim(),
//!     ..ActorCriticConfig::default()
//! };
//! let mut runner = Runner::ppo(env, policy, PpoConfig::default(), RunnerConfig::default())?;
//! runner.learn(2)?;
//! # Ok(())
//! # }
//! ```

use locotouch_policy::{ActorCritic, PolicyError, StepBuffers, Threads, VecEnv};
use serde::{Deserialize, Serialize};

use crate::action::NUM_JOINTS;
use crate::batch::{BatchEnv, BatchStep, EpisodeEnd, StepOut};
use crate::commands::Curriculum;
use crate::env::{EnvConfig, NUM_REWARD_TERMS, Termination};
use crate::error::{EnvError, Result};
use locotouch_gait::Leg;

/// How the batch is built for training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainEnvConfig {
    /// Worlds. Default 1024.
    pub envs: usize,
    /// Seed of the worlds' random streams. Default 0.
    pub seed: u64,
    /// Start each episode of a batch reset at a random step of its length (the authors'
    /// `init_at_random_ep_len`). Default true.
    pub random_initial_lengths: bool,
}

impl Default for TrainEnvConfig {
    fn default() -> Self {
        Self {
            envs: 1024,
            seed: 0,
            random_initial_lengths: true,
        }
    }
}

fn policy_err(e: EnvError) -> PolicyError {
    PolicyError::Env(e.to_string())
}

/// A [`BatchEnv`] as a [`VecEnv`] for PPO.
pub struct TrainEnv {
    batch: BatchEnv,
    config: TrainEnvConfig,
    terms: Vec<f32>,
    tactile: Vec<f32>,
    term_sums: [f64; NUM_REWARD_TERMS],
    term_count: u64,
    ends: Vec<EpisodeEnd>,
    non_finite_logged: u64,
}

impl TrainEnv {
    /// `config.envs` worlds of the task `env`.
    pub fn new(env: EnvConfig, config: TrainEnvConfig) -> Result<Self> {
        let batch = BatchEnv::new(env, config.envs, config.seed)?;
        let n = batch.len();
        Ok(Self {
            terms: vec![0.0; n * NUM_REWARD_TERMS],
            tactile: vec![0.0; n * batch.tactile_dim()],
            batch,
            config,
            term_sums: [0.0; NUM_REWARD_TERMS],
            term_count: 0,
            ends: Vec::new(),
            non_finite_logged: 0,
        })
    }

    /// The batch.
    pub fn batch(&self) -> &BatchEnv {
        &self.batch
    }

    /// Mutable access to the batch.
    pub fn batch_mut(&mut self) -> &mut BatchEnv {
        &mut self.batch
    }
}

impl VecEnv for TrainEnv {
    fn num_envs(&self) -> usize {
        self.batch.len()
    }
    fn obs_dim(&self) -> usize {
        self.batch.actor_dim()
    }
    fn critic_obs_dim(&self) -> usize {
        self.batch.critic_dim()
    }
    fn action_dim(&self) -> usize {
        crate::action::NUM_JOINTS
    }
    fn reset(&mut self, out: &mut StepBuffers) -> locotouch_policy::Result<()> {
        self.batch
            .reset_all(self.config.random_initial_lengths)
            .map_err(policy_err)?;
        self.batch
            .observe_into(&mut out.obs, &mut out.critic_obs, &mut self.tactile)
            .map_err(policy_err)
    }
    fn step(&mut self, actions: &[f32], out: &mut StepBuffers) -> locotouch_policy::Result<()> {
        self.batch
            .step_into(
                actions,
                StepOut {
                    actor: &mut out.obs,
                    critic: &mut out.critic_obs,
                    tactile: &mut self.tactile,
                    reward: &mut out.rewards,
                    terms: &mut self.terms,
                    terminated: &mut out.terminated,
                    truncated: &mut out.truncated,
                },
            )
            .map_err(policy_err)?;
        for row in self.terms.chunks_exact(NUM_REWARD_TERMS) {
            for (s, v) in self.term_sums.iter_mut().zip(row) {
                *s += f64::from(*v);
            }
        }
        self.term_count += self.batch.len() as u64;
        Ok(())
    }
    fn drain_reward_terms(&mut self, out: &mut Vec<(String, f64)>) {
        let names = self.batch.envs()[0].config().rewards.named();
        let k = self.term_count.max(1) as f64;
        for (i, (name, _)) in names.iter().enumerate() {
            out.push(((*name).to_string(), self.term_sums[i] / k));
        }
        self.term_sums = [0.0; NUM_REWARD_TERMS];
        self.term_count = 0;
    }
    fn drain_metrics(&mut self, out: &mut Vec<(String, f64)>) {
        self.ends.clear();
        self.batch.drain_episode_ends(&mut self.ends);
        let dt = f64::from(self.batch.envs()[0].policy_dt_s());
        let k = self.ends.len();
        let mean = |f: &dyn Fn(&EpisodeEnd) -> f64| {
            if k == 0 {
                f64::NAN
            } else {
                self.ends.iter().map(f).sum::<f64>() / k as f64
            }
        };
        out.push(("episode/count".into(), k as f64));
        out.push((
            "episode/length_s".into(),
            mean(&|e| f64::from(e.steps) * dt),
        ));
        out.push((
            "episode/timeout_share".into(),
            mean(&|e| f64::from(u8::from(e.termination.is_none()))),
        ));
        for cause in Termination::ALL {
            out.push((
                format!("termination/{}", cause.name()),
                mean(&|e| f64::from(u8::from(e.termination == Some(cause)))),
            ));
        }
        let c = self.batch.curriculum();
        let r = c.ranges();
        out.push(("curriculum/lin_bins".into(), f64::from(c.lin_bins)));
        out.push(("curriculum/ang_bins".into(), f64::from(c.ang_bins)));
        out.push(("curriculum/vx_max_m_s".into(), f64::from(r[0])));
        out.push(("curriculum/wz_max_rad_s".into(), f64::from(r[2])));
        let nf = self.batch.non_finite_resets();
        out.push((
            "env/non_finite_resets".into(),
            (nf - self.non_finite_logged) as f64,
        ));
        self.non_finite_logged = nf;
    }
    fn state_json(&self) -> Option<String> {
        serde_json::to_string(self.batch.curriculum()).ok()
    }
    fn restore_state_json(&mut self, json: &str) -> locotouch_policy::Result<()> {
        let mut c: Curriculum = serde_json::from_str(json)
            .map_err(|e| PolicyError::Env(format!("curriculum state: {e}")))?;
        // The task's own parameters stay; only the level travels.
        c.config = self.batch.curriculum().config.clone();
        self.batch.set_curriculum(c);
        Ok(())
    }
}

/// The evaluation protocol's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// Trajectories per task (B and T). Default 8000.
    pub trajectories: usize,
    /// Worlds stepped together (each runs `trajectories / worlds` trajectories, rounded up).
    /// Default 1000.
    pub worlds: usize,
    /// Seed of the worlds. Default 12345 (not a training seed).
    pub seed: u64,
    /// The success horizons, s. Default [5, 10].
    pub horizons_s: [f32; 2],
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            trajectories: 8000,
            worlds: 1000,
            seed: 12345,
            horizons_s: [5.0, 10.0],
        }
    }
}

/// One task's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskOutcome {
    /// Trajectories run.
    pub trajectories: usize,
    /// Successes at each horizon.
    pub successes: [usize; 2],
    /// Success rates at each horizon, %.
    pub success_pct: [f64; 2],
    /// Failures before the last horizon, by cause (`tilt`, `object_below`, ...).
    pub failures: Vec<(String, usize)>,
    /// Mean planar velocity tracking error while commanded, m/s.
    pub lin_vel_error_m_s: f64,
    /// Mean yaw-rate tracking error while commanded, rad/s.
    pub ang_vel_error_rad_s: f64,
    /// The planar error a robot standing still would have for the same commands (the mean
    /// commanded planar speed), m/s: a policy that does not follow its commands scores about
    /// this, whatever its success rate.
    #[serde(default)]
    pub standing_lin_vel_error_m_s: f64,
    /// The yaw-rate error of a robot standing still (the mean commanded yaw rate), rad/s.
    #[serde(default)]
    pub standing_ang_vel_error_rad_s: f64,
}

/// The paper's success table for one policy: B (zero command) and T (non-zero commands).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuccessTable {
    /// The protocol.
    pub config: EvalConfig,
    /// Balancing, zero commands.
    pub balance: TaskOutcome,
    /// Transport, non-zero commands from the final ranges.
    pub transport: TaskOutcome,
}

impl SuccessTable {
    /// `B-5s B-10s T-5s T-10s`, %.
    pub fn row(&self) -> [f64; 4] {
        [
            self.balance.success_pct[0],
            self.balance.success_pct[1],
            self.transport.success_pct[0],
            self.transport.success_pct[1],
        ]
    }
}

/// What a policy reads at one step of the protocol, for `n` worlds.
#[derive(Debug, Clone, Copy)]
pub struct PolicyInput<'a> {
    /// Worlds.
    pub n: usize,
    /// Actor inputs `[n, actor_dim]`.
    pub actor: &'a [f32],
    /// Tactile maps `[n, tactile_dim]` (empty when the environment's tactile group is off).
    pub tactile: &'a [f32],
    /// `[n]`: the world's observation is the first of a new episode (a recurrent policy
    /// zeroes its memory there).
    pub episode_start: &'a [bool],
}

/// A deterministic policy as the protocol runs it: `actions` is `[n, 12]`.
pub trait EvalPolicy {
    /// Writes the actions for `input`.
    fn act(&mut self, input: &PolicyInput<'_>, actions: &mut [f32]) -> Result<()>;
}

/// An actor-critic's mean action.
pub struct MeanAction<'a> {
    /// The network.
    pub net: &'a mut ActorCritic,
    /// Threads of its matrix products.
    pub threads: Threads,
}

impl EvalPolicy for MeanAction<'_> {
    fn act(&mut self, input: &PolicyInput<'_>, actions: &mut [f32]) -> Result<()> {
        self.net
            .act_inference(input.actor, input.n, actions, self.threads.par())
            .map_err(|e| EnvError::Model(format!("policy: {e}")))
    }
}

/// Runs the paper's protocol on the training environment `env` (its curriculum at its end:
/// the final ranges, 50 zero-command steps, pushes, noise): B with every command zero, T with
/// commands drawn uniformly from the final ranges (no standing worlds). A trajectory succeeds
/// at a horizon when it has not terminated by then.
pub fn evaluate(
    env: &EnvConfig,
    policy: &mut dyn EvalPolicy,
    eval: &EvalConfig,
) -> Result<SuccessTable> {
    evaluate_observed(env, policy, eval, &mut |_| {})
}

/// Which task of the protocol a step belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EvalTask {
    /// B: zero commands.
    Balance,
    /// T: commands from the final ranges.
    Transport,
}

/// One step of the protocol as an observer sees it (after the step, before the ended worlds'
/// bookkeeping).
#[derive(Clone, Copy)]
pub struct EvalStep<'a> {
    /// The task.
    pub task: EvalTask,
    /// The worlds (those that ended this step are already reset).
    pub batch: &'a BatchEnv,
    /// The step's outputs (`terminated`, `truncated` per world).
    pub out: &'a BatchStep,
    /// `[n]`: the world's trajectory counts towards the table (a world that has run its
    /// share keeps stepping but no longer counts).
    pub counted: &'a [bool],
}

/// [`evaluate`] with `observer` called after every step: gait statistics, recordings, any
/// figure of the rollouts (it cannot change them).
pub fn evaluate_observed(
    env: &EnvConfig,
    policy: &mut dyn EvalPolicy,
    eval: &EvalConfig,
    observer: &mut dyn FnMut(&EvalStep<'_>),
) -> Result<SuccessTable> {
    if eval.trajectories == 0 || eval.worlds == 0 {
        return Err(EnvError::InvalidConfig {
            name: "trajectories / worlds",
            value: 0.0,
            reason: "must be >= 1",
        });
    }
    let balance = run_task(env, policy, eval, EvalTask::Balance, observer)?;
    let transport = run_task(env, policy, eval, EvalTask::Transport, observer)?;
    Ok(SuccessTable {
        config: eval.clone(),
        balance,
        transport,
    })
}

fn run_task(
    env: &EnvConfig,
    policy: &mut dyn EvalPolicy,
    eval: &EvalConfig,
    task: EvalTask,
    observer: &mut dyn FnMut(&EvalStep<'_>),
) -> Result<TaskOutcome> {
    let balance = task == EvalTask::Balance;
    let mut cfg = env.clone();
    let horizon = eval.horizons_s[1].max(eval.horizons_s[0]);
    cfg.episode_length_s = horizon;
    cfg.commands.standing_share = if balance { [1.0, 1.0] } else { [0.0, 0.0] };
    let worlds = eval.worlds.min(eval.trajectories);
    let per_world = eval.trajectories.div_ceil(worlds);
    let seed = eval.seed ^ if balance { 0xB } else { 0x7 };
    let mut batch = BatchEnv::new(cfg, worlds, seed)?;
    let mut done = batch.curriculum().clone();
    done.lin_bins = done.config.bins;
    done.ang_bins = done.config.bins;
    batch.set_curriculum(done);
    batch.reset_all(false)?;
    let mut out = batch.new_step();
    batch.observe(&mut out)?;
    let dt = batch.envs()[0].policy_dt_s();
    let h_steps = eval.horizons_s.map(|h| (h / dt).round() as u32);
    let mut actions = vec![0.0f32; worlds * crate::action::NUM_JOINTS];
    let mut runs = vec![0usize; worlds];
    let mut steps = vec![0u32; worlds];
    let mut successes = [0usize; 2];
    let mut failures: Vec<(String, usize)> = Termination::ALL
        .iter()
        .map(|t| (t.name().to_string(), 0))
        .collect();
    let (mut lin_err, mut ang_err, mut err_n) = (0.0f64, 0.0f64, 0u64);
    let (mut lin_still, mut ang_still) = (0.0f64, 0.0f64);
    let mut episode_start = vec![true; worlds];
    let mut counted = vec![true; worlds];
    while runs.iter().any(|r| *r < per_world) {
        let input = PolicyInput {
            n: worlds,
            actor: &out.actor,
            tactile: &out.tactile,
            episode_start: &episode_start,
        };
        policy.act(&input, &mut actions)?;
        batch.step(&actions, &mut out)?;
        for (c, r) in counted.iter_mut().zip(&runs) {
            *c = *r < per_world;
        }
        observer(&EvalStep {
            task,
            batch: &batch,
            out: &out,
            counted: &counted,
        });
        for (s, (&te, &tr)) in episode_start
            .iter_mut()
            .zip(out.terminated.iter().zip(&out.truncated))
        {
            *s = te || tr;
        }
        for w in 0..worlds {
            if runs[w] >= per_world {
                continue;
            }
            steps[w] += 1;
            let (l, a, commanded) = batch.envs()[w].tracking_errors();
            if commanded && !(out.terminated[w] || out.truncated[w]) {
                lin_err += f64::from(l);
                ang_err += f64::from(a);
                err_n += 1;
                let c = batch.envs()[w].command();
                lin_still += f64::from(c[0].hypot(c[1]));
                ang_still += f64::from(c[2].abs());
            }
            if out.terminated[w] || out.truncated[w] {
                let survived = if out.terminated[w] {
                    steps[w].saturating_sub(1)
                } else {
                    steps[w]
                };
                for (k, h) in h_steps.iter().enumerate() {
                    if survived >= *h {
                        successes[k] += 1;
                    }
                }
                if out.terminated[w] {
                    let cause = batch.envs()[w]
                        .last_termination()
                        .unwrap_or(Termination::NonFinite);
                    if let Some(f) = failures.iter_mut().find(|f| f.0 == cause.name()) {
                        f.1 += 1;
                    }
                }
                runs[w] += 1;
                steps[w] = 0;
            }
        }
    }
    let n = worlds * per_world;
    failures.retain(|f| f.1 > 0);
    let k = err_n.max(1) as f64;
    Ok(TaskOutcome {
        trajectories: n,
        successes,
        success_pct: successes.map(|s| 100.0 * s as f64 / n as f64),
        failures,
        lin_vel_error_m_s: lin_err / k,
        ang_vel_error_rad_s: ang_err / k,
        standing_lin_vel_error_m_s: lin_still / k,
        standing_ang_vel_error_rad_s: ang_still / k,
    })
}

/// Everything a training run was started with, as `config.json` beside its checkpoints: a
/// resumed run and an evaluation rebuild the same environment and networks from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainRecipe {
    /// The task preset the run started from.
    pub task: TaskPreset,
    /// The environment.
    pub env: EnvConfig,
    /// The batch.
    pub train_env: TrainEnvConfig,
    /// The networks.
    pub policy: locotouch_policy::ActorCriticConfig,
    /// The algorithm.
    pub ppo: locotouch_policy::PpoConfig,
    /// The run whose networks this one started from ([`warm_start`]), if any: its directory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start_from: Option<String>,
}

impl TrainRecipe {
    /// The file name in a model directory.
    pub const FILE: &'static str = "config.json";

    /// Reads `dir/config.json`.
    pub fn load(dir: &std::path::Path) -> Result<Self> {
        load_json(&dir.join(Self::FILE))
    }

    /// Writes `dir/config.json`.
    pub fn save(&self, dir: &std::path::Path) -> Result<()> {
        save_json(self, dir, Self::FILE)
    }
}

/// Reads a JSON file (a recipe), saying which file a parse error is in.
pub(crate) fn load_json<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Result<T> {
    let text = std::fs::read_to_string(path)?;
    serde_json::from_str(&text).map_err(|e| EnvError::Model(format!("{}: {e}", path.display())))
}

/// Writes `value` as pretty JSON to `dir/file`, creating `dir`.
pub(crate) fn save_json<T: Serialize>(value: &T, dir: &std::path::Path, file: &str) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let text =
        serde_json::to_string_pretty(value).map_err(|e| EnvError::Model(format!("{file}: {e}")))?;
    std::fs::write(dir.join(file), text)?;
    Ok(())
}

/// Loads a trained actor-critic from `checkpoint`, checking that it has the recipe's shape.
pub fn load_actor_critic(
    recipe: &TrainRecipe,
    checkpoint: &std::path::Path,
) -> Result<ActorCritic> {
    let ck = locotouch_policy::checkpoint::read(checkpoint)
        .map_err(|e| EnvError::Model(format!("{}: {e}", checkpoint.display())))?;
    let bad = |reason: String| EnvError::Model(format!("{}: {reason}", checkpoint.display()));
    if ck.metadata.get("kind").map(String::as_str) != Some("actor_critic") {
        return Err(bad("not an actor-critic checkpoint".into()));
    }
    let config: locotouch_policy::ActorCriticConfig = serde_json::from_str(
        ck.metadata
            .get("config")
            .ok_or_else(|| bad("metadata `config` missing".into()))?,
    )
    .map_err(|e| bad(format!("config: {e}")))?;
    if config != recipe.policy {
        return Err(bad(format!(
            "the checkpoint's networks ({:?} / {:?}, {} inputs) are not the recipe's ({:?} / {:?}, {} inputs)",
            config.actor_hidden,
            config.critic_hidden,
            config.obs_dim,
            recipe.policy.actor_hidden,
            recipe.policy.critic_hidden,
            recipe.policy.obs_dim
        )));
    }
    let mut net = ActorCritic::new(config).map_err(|e| bad(e.to_string()))?;
    ck.load_into(&mut net).map_err(|e| bad(e.to_string()))?;
    Ok(net)
}

/// The task presets the recipes train and evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskPreset {
    /// The transport teacher: object state in the actor's input, no tactile pipeline
    /// ([`EnvConfig::teacher`]).
    Teacher,
    /// The paper's ablation: the teacher's task, proprioception only in the actor
    /// ([`EnvConfig::teacher_without_object_state`]).
    TeacherNoObject,
    /// Locomotion only, the authors' locomotion configuration ([`EnvConfig::locomotion_only`]).
    Locomotion,
}

impl TaskPreset {
    /// The short name (`teacher`, `teacher_no_object`, `locomotion`).
    pub fn name(self) -> &'static str {
        match self {
            TaskPreset::Teacher => "teacher",
            TaskPreset::TeacherNoObject => "teacher_no_object",
            TaskPreset::Locomotion => "locomotion",
        }
    }

    /// The environment.
    pub fn env(self) -> EnvConfig {
        match self {
            TaskPreset::Teacher => EnvConfig::teacher(),
            TaskPreset::TeacherNoObject => EnvConfig::teacher_without_object_state(),
            TaskPreset::Locomotion => EnvConfig::locomotion_only(),
        }
    }
}

impl std::str::FromStr for TaskPreset {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s.replace('-', "_").as_str() {
            "teacher" => Ok(TaskPreset::Teacher),
            "teacher_no_object" => Ok(TaskPreset::TeacherNoObject),
            "locomotion" => Ok(TaskPreset::Locomotion),
            other => Err(format!(
                "unknown task `{other}`: teacher, teacher-no-object or locomotion"
            )),
        }
    }
}

/// The named input blocks of a network on `env`, in order: `proprio` (45 x history), then
/// `object` (13 x history) where that network sees the object state, then `privileged`
/// ([`crate::PRIVILEGED_CRITIC_DIM`]) for a critic with
/// [`crate::env::ObservationSet::critic_privileged`].
pub fn input_blocks(env: &EnvConfig, critic: bool) -> Vec<(&'static str, usize)> {
    let h = env.observation.history;
    let mut blocks = vec![("proprio", crate::PROPRIO_FRAME * h)];
    let object = if critic {
        env.task == crate::env::Task::Transport
    } else {
        env.observations.object_state
    };
    if object {
        blocks.push(("object", crate::OBJECT_FRAME * h));
    }
    if critic && env.observations.critic_privileged {
        blocks.push(("privileged", crate::PRIVILEGED_CRITIC_DIM));
    }
    blocks
}

/// The left-right mirror of `env`'s actor and critic observations and of its actions, for
/// PPO's symmetry (`locotouch_policy::PpoConfig::symmetry`, given with
/// `locotouch_policy::Ppo::set_mirror`): the robot mirrored about its sagittal (x-z) plane.
///
/// Legs swap sides (FR and FL, RR and RL: [`locotouch_gait::Leg::mirrored`]) and a hip
/// (abduction) angle changes sign, thigh and calf do not (the default pose is mirror-symmetric,
/// so positions relative to it mirror alike); a polar vector (position, linear velocity,
/// gravity) loses its y sign, an axial one (angular velocity) its x and z signs; a quaternion
/// (w, x, y, z) becomes (w, -x, y, -z); the command's lateral speed and yaw rate change sign;
/// the privileged block's feet swap. Every reward of the task is the same for a world and its
/// mirror image, so a transition's mirror is a transition of the same task (up to the
/// solver's fixed order over the legs: about 1e-3 after a step, see the tests).
pub fn mirror(env: &EnvConfig) -> Result<locotouch_policy::Mirror> {
    use locotouch_policy::SignedPermutation as Sp;
    let h = env.observation.history;
    let signs = |negate: &[bool]| Sp::new((0..negate.len()).collect(), negate.to_vec());
    let (polar, axial) = ([false, true, false], [true, false, true]);
    // Joints: out[leg, j] = in[mirrored leg, j], the hip negated.
    let joints = {
        let mut source = Vec::with_capacity(NUM_JOINTS);
        let mut negate = Vec::with_capacity(NUM_JOINTS);
        for leg in Leg::ALL {
            for j in 0..3 {
                source.push(3 * leg.mirrored().index() + j);
                negate.push(j == 0);
            }
        }
        Sp::new(source, negate)
    };
    let joints = joints.map_err(mirror_err)?;
    let per_leg = |x: usize| -> Result<Sp> {
        // Per-leg values (one each, FR FL RR RL), `x` groups of them.
        let mut source = Vec::new();
        for g in 0..x {
            source.extend(Leg::ALL.iter().map(|l| 4 * g + l.mirrored().index()));
        }
        Sp::new(source, vec![false; 4 * x]).map_err(mirror_err)
    };
    let repeat = |m: Sp| Sp::concat(&vec![m; h]);
    let mut proprio = Vec::new();
    for (name, _) in crate::observation::PROPRIO_TERMS {
        let frame = match name {
            "command" => signs(&[false, true, true]),
            "base_ang_vel" => signs(&axial),
            "projected_gravity" => signs(&polar),
            "joint_pos" | "joint_vel" | "last_action" => Ok(joints.clone()),
            other => {
                return Err(EnvError::Model(format!(
                    "mirror: no rule for the proprioceptive term `{other}`"
                )));
            }
        }
        .map_err(mirror_err)?;
        proprio.push(repeat(frame));
    }
    let proprio = Sp::concat(&proprio);
    let object_frame = Sp::concat(&[
        signs(&polar).map_err(mirror_err)?,
        signs(&polar).map_err(mirror_err)?,
        signs(&[false, true, false, true]).map_err(mirror_err)?,
        signs(&axial).map_err(mirror_err)?,
    ]);
    let object = repeat(object_frame);
    let privileged = Sp::concat(&[
        signs(&polar).map_err(mirror_err)?,
        Sp::identity(1),
        per_leg(3)?,
    ]);
    let of = |critic: bool| -> Result<Sp> {
        let mut parts = Vec::new();
        for (name, width) in input_blocks(env, critic) {
            let m = match name {
                "proprio" => proprio.clone(),
                "object" => object.clone(),
                "privileged" => privileged.clone(),
                other => {
                    return Err(EnvError::Model(format!(
                        "mirror: no rule for the input block `{other}`"
                    )));
                }
            };
            if m.len() != width {
                return Err(EnvError::Model(format!(
                    "mirror: block `{name}` is {width} wide, its mirror {}",
                    m.len()
                )));
            }
            parts.push(m);
        }
        Ok(Sp::concat(&parts))
    };
    Ok(locotouch_policy::Mirror {
        actor_obs: of(false)?,
        critic_obs: of(true)?,
        actions: joints,
    })
}

/// Gives `ppo` the mirror of `env`'s task ([`mirror`]) where its configuration uses
/// symmetry (`locotouch_policy::PpoConfig::symmetry`); leaves it alone otherwise.
pub fn set_mirror_if_used(ppo: &mut locotouch_policy::Ppo, env: &EnvConfig) -> Result<()> {
    if ppo.config.symmetry.enabled() {
        ppo.set_mirror(mirror(env)?).map_err(mirror_err)?;
    }
    Ok(())
}

fn mirror_err(e: locotouch_policy::PolicyError) -> EnvError {
    EnvError::Model(format!("mirror: {e}"))
}

/// What [`warm_start`] carried over.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct WarmStart {
    /// Actor input blocks copied from the source.
    pub actor_copied: Vec<String>,
    /// Actor input blocks the source lacks: their first-layer weights start at zero, so the
    /// warm-started actor acts as the source did until training gives them weight.
    pub actor_zeroed: Vec<String>,
    /// The same for the critic (empty when the critic was not carried over).
    pub critic_copied: Vec<String>,
    /// Critic input blocks started at zero.
    pub critic_zeroed: Vec<String>,
}

/// Starts `to` (a network for `to_env`) from `from` (trained on `from_env`), such as a transport
/// teacher from a locomotion policy: every layer is copied, and the first layer's input columns
/// are matched by block ([`input_blocks`]); a block `to` has and `from` lacks (the object state)
/// gets zero weights. The action noise is copied too. The critic is carried over the same way
/// when `critic` is true (its values then start on the source task's returns). Layer widths
/// must agree; an error names the first that does not, and `to` is left unchanged.
pub fn warm_start(
    from: &ActorCritic,
    from_env: &EnvConfig,
    to: &mut ActorCritic,
    to_env: &EnvConfig,
    critic: bool,
) -> Result<WarmStart> {
    let mut out = WarmStart::default();
    let mut next = to.clone();
    let (copied, zeroed) = copy_mlp(
        "actor",
        &from.actor,
        &input_blocks(from_env, false),
        &mut next.actor,
        &input_blocks(to_env, false),
    )?;
    (out.actor_copied, out.actor_zeroed) = (copied, zeroed);
    if next.head.log_std.value.len() != from.head.log_std.value.len() {
        return Err(EnvError::Model(format!(
            "warm start: {} actions in the source, {} here",
            from.head.log_std.value.len(),
            next.head.log_std.value.len()
        )));
    }
    next.head.log_std.value.clone_from(&from.head.log_std.value);
    if critic {
        let (copied, zeroed) = copy_mlp(
            "critic",
            &from.critic,
            &input_blocks(from_env, true),
            &mut next.critic,
            &input_blocks(to_env, true),
        )?;
        (out.critic_copied, out.critic_zeroed) = (copied, zeroed);
    }
    *to = next;
    Ok(out)
}

type BlockNames = (Vec<String>, Vec<String>);

fn copy_mlp(
    what: &str,
    from: &locotouch_policy::Mlp,
    from_blocks: &[(&'static str, usize)],
    to: &mut locotouch_policy::Mlp,
    to_blocks: &[(&'static str, usize)],
) -> Result<BlockNames> {
    let bad = |m: String| EnvError::Model(format!("warm start ({what}): {m}"));
    if from.layers.len() != to.layers.len() {
        return Err(bad(format!(
            "{} layers in the source, {} here",
            from.layers.len(),
            to.layers.len()
        )));
    }
    let width = |b: &[(&str, usize)]| b.iter().map(|(_, w)| w).sum::<usize>();
    if from.inputs() != width(from_blocks) || to.inputs() != width(to_blocks) {
        return Err(bad(format!(
            "inputs {} / {} do not match the environments' blocks {} / {}",
            from.inputs(),
            to.inputs(),
            width(from_blocks),
            width(to_blocks)
        )));
    }
    for (k, (a, b)) in from.layers.iter().zip(&to.layers).enumerate() {
        if a.outputs() != b.outputs() || (k > 0 && a.inputs() != b.inputs()) {
            return Err(bad(format!(
                "layer {k} is {} x {} in the source, {} x {} here",
                a.outputs(),
                a.inputs(),
                b.outputs(),
                b.inputs()
            )));
        }
    }
    let offsets = |blocks: &[(&'static str, usize)]| {
        let mut at = 0;
        blocks
            .iter()
            .map(|&(name, w)| {
                at += w;
                (name, at - w, w)
            })
            .collect::<Vec<_>>()
    };
    let (src, dst) = (offsets(from_blocks), offsets(to_blocks));
    let (mut copied, mut zeroed) = (Vec::new(), Vec::new());
    let (first_from, first_to) = (&from.layers[0], &mut to.layers[0]);
    let (fi, ti) = (first_from.inputs(), first_to.inputs());
    for &(name, at, w) in &dst {
        let source = src.iter().find(|(n, _, sw)| *n == name && *sw == w);
        for row in 0..first_to.outputs() {
            let d = &mut first_to.weight.value[row * ti + at..row * ti + at + w];
            match source {
                Some(&(_, s_at, _)) => d.copy_from_slice(
                    &first_from.weight.value[row * fi + s_at..row * fi + s_at + w],
                ),
                None => d.fill(0.0),
            }
        }
        match source {
            Some(_) => copied.push(name.to_string()),
            None => zeroed.push(name.to_string()),
        }
    }
    first_to.bias.value.clone_from(&first_from.bias.value);
    for (a, b) in from.layers.iter().zip(to.layers.iter_mut()).skip(1) {
        b.weight.value.clone_from(&a.weight.value);
        b.bias.value.clone_from(&a.bias.value);
    }
    Ok((copied, zeroed))
}
