//! The two training strategies of SPEC section 7 (paper section 3.3, Algorithm 1): the curriculum, whose
//! episodes start at a start configuration `q_m0` that moves by a random step whenever an episode's
//! return exceeds `R_s`, and the random initial configuration, whose episodes start anywhere within
//! the joint limits. After each epoch of training episodes come deterministic test episodes drawn the
//! same way, and every few epochs an evaluation on a fixed set of `free` episodes; each epoch is one
//! [`EpochRow`] of the training CSV. A [`Checkpoint`] restores a run exactly.
//!
//! Every random choice is reproducible from the run's seed: episodes are drawn from seeds derived from
//! `(seed, purpose, epoch, index)`, and the learner's [`crate::rng::TrainRng`] (minibatches, exploration
//! noise, warm-up actions) is saved with every checkpoint.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use spacebot_dyn::math::Real;
use spacebot_planner::episodes::{Distribution, Episode, EpisodeSet};
use spacebot_planner::kind::{Planar, RobotKind};
use spacebot_planner::{Observation, scale_into};

use crate::config::{CONFIG_VERSION, ExploreConfig, Strategy, TrainConfig};
use crate::env::{EnvConfig, Environment, NullSpaceEnv, Start};
use crate::error::{Error, Result};
use crate::io::{CURRENT_FILE, SAVE_PREFIX, write_atomic};
use crate::learner::{GuideTerm, Learner, SacState};
use crate::manifest::{MANIFEST_FILE, Manifest, ManifestKind};
use crate::mlp::Mlp;
use crate::model::ActorModel;
use crate::replay::{GuideBuffer, NStepWriter, ReplayBuffer};
use spacebot_dyn::files::{self, DirWriter};

mod checkpoint;
mod kind;
pub use checkpoint::Checkpoint;
pub use kind::TrainKind;

/// One row of the training CSV: one epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRow {
    /// Epoch, from 1.
    pub epoch: usize,
    /// Environment steps so far.
    pub env_steps: u64,
    /// Gradient steps so far.
    pub gradient_steps: u64,
    /// Mean return of the epoch's training episodes.
    pub train_return_mean: Real,
    /// Success rate of the epoch's training episodes.
    pub train_success: Real,
    /// Mean, minimum and maximum return of the deterministic test episodes.
    pub test_return_mean: Real,
    /// Minimum test return.
    pub test_return_min: Real,
    /// Maximum test return.
    pub test_return_max: Real,
    /// Test success rate.
    pub test_success: Real,
    /// Fraction of the test episodes the oracle calls feasible (`None` without an oracle).
    pub test_ceiling: Option<Real>,
    /// Temperature at the end of the epoch.
    pub alpha: Real,
    /// Mean critic loss of the epoch's gradient steps.
    pub critic_loss: Real,
    /// Mean actor loss.
    pub actor_loss: Real,
    /// Training wall time so far, s (not reproducible; everything else is).
    pub wall_s: Real,
    /// The curriculum's `q_m0` at the end of the epoch, degrees.
    pub q_m0_deg: Vec<Real>,
    /// Success on the fixed `free` set, every `free_eval_every` epochs.
    pub free_success: Option<Real>,
    /// Oracle ceiling of the fixed `free` set.
    pub free_ceiling: Option<Real>,
    /// The share of the epoch's training control periods in which the safety filter changed the
    /// agent's command (0 without [`TrainConfig::filter`]).
    #[serde(default)]
    pub train_interventions: Real,
}

impl EpochRow {
    /// The CSV header for `joints` joints.
    pub fn csv_header(joints: usize) -> String {
        let mut h = String::from(
            "epoch,env_steps,gradient_steps,train_return_mean,train_success,test_return_mean,test_return_min,\
             test_return_max,test_success,test_ceiling,alpha,critic_loss,actor_loss,wall_s",
        );
        for j in 1..=joints {
            h.push_str(&format!(",q_m0_{j}_deg"));
        }
        h.push_str(",free_success,free_ceiling,train_interventions");
        h
    }

    /// The row as CSV (empty fields for values not measured this epoch).
    pub fn csv_line(&self) -> String {
        let opt = |v: Option<Real>| v.map(|x| x.to_string()).unwrap_or_default();
        let mut line = format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.epoch,
            self.env_steps,
            self.gradient_steps,
            self.train_return_mean,
            self.train_success,
            self.test_return_mean,
            self.test_return_min,
            self.test_return_max,
            self.test_success,
            opt(self.test_ceiling),
            self.alpha,
            self.critic_loss,
            self.actor_loss,
            self.wall_s
        );
        for q in &self.q_m0_deg {
            line.push_str(&format!(",{q}"));
        }
        line.push_str(&format!(",{},{},{}", opt(self.free_success), opt(self.free_ceiling), self.train_interventions));
        line
    }
}

/// Counts how many of a set of episodes the feasibility oracle can solve (filled in by the caller:
/// the oracle lives in `spacebot-bench`, a layer above this crate).
pub trait CeilingOracle<K: RobotKind = Planar> {
    /// Feasible episodes among `episodes` of `robot`.
    ///
    /// # Errors
    /// Whatever the oracle fails with, as [`Error::InvalidConfig`] or a layer error.
    fn feasible(&mut self, robot: &K::Robot, episodes: &[Episode<K>]) -> Result<usize>;
}

/// A correction of the actor's action at a training decision (the guide of
/// [`TrainConfig::guide`]; the feasibility oracle's is `spacebot_bench::OracleRelabel`, a layer
/// above this crate).
pub trait Relabel<K: RobotKind = Planar> {
    /// May replace `label`, the actor's deterministic action (action units, each in `[-1, 1]`) at
    /// `observation`; returns whether it did.
    ///
    /// # Errors
    /// Whatever the correction fails with.
    fn relabel(&mut self, observation: &Observation<'_, K>, label: &mut [f32]) -> Result<bool>;
}

/// Where a run stands between episodes: everything beside the learner and the buffer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// Completed epochs.
    pub epochs_done: usize,
    /// Training episodes done in the current epoch.
    pub episode_in_epoch: usize,
    /// Environment steps so far.
    pub env_steps: u64,
    /// Gradient steps so far.
    pub gradient_steps: u64,
    /// The curriculum's start configuration, rad.
    pub q_m0: Vec<Real>,
    /// Sums over the current epoch.
    pub epoch_sums: EpochSums,
    /// Wall time of completed work, s.
    pub wall_s: Real,
    /// The oracle ceiling of the fixed `free` set, once computed.
    pub free_ceiling: Option<Real>,
    /// The evaluation of the fixed `free` set with the highest success so far (the later one of equals),
    /// whose actor the trainer keeps (see [`Trainer::best`]).
    #[serde(default)]
    pub best_free: Option<BestFree>,
    /// Decisions at which the guide was asked ([`TrainConfig::guide`]).
    #[serde(default)]
    pub guide_queries: u64,
    /// Of those, the ones where it replaced the actor's action (each stored in the [`GuideBuffer`]).
    #[serde(default)]
    pub guide_corrections: u64,
}

/// Sums over the training episodes of the current epoch: the named per-epoch statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EpochSums {
    /// Critic losses of the gradient steps.
    pub critic_loss: f64,
    /// Actor losses of the gradient steps.
    pub actor_loss: f64,
    /// Gradient steps.
    pub updates: u64,
    /// Returns of the training episodes.
    pub train_return: f64,
    /// Training episodes that ended in success.
    pub successes: u64,
    /// Control periods of the training episodes.
    #[serde(default)]
    pub periods: u64,
    /// Of those, the ones in which the safety filter changed the agent's command.
    #[serde(default)]
    pub interventions: u64,
}

impl EpochSums {
    /// `sum / updates` (0 before the first gradient step).
    fn per_update(&self, sum: f64) -> f64 {
        if self.updates > 0 { sum / self.updates as f64 } else { 0.0 }
    }
}

/// The behaviour policy of the training episodes: uniform actions through the warm-up, then the
/// actor's samples, with optional uniform exploration steps each held for several decisions
/// ([`ExploreConfig`]). Every draw comes from the learner's RNG, so one checkpointed state covers both.
#[derive(Debug, Clone)]
pub struct BehaviourPolicy {
    config: ExploreConfig,
    /// Decisions the current exploration step still holds its action for.
    left: usize,
    /// Uniform actions are uniform over the decisions of this discrete action kind.
    discrete: Option<crate::ActionKind>,
}

impl BehaviourPolicy {
    /// The behaviour of `config`.
    pub fn new(config: ExploreConfig) -> Self {
        Self { config, left: 0, discrete: None }
    }

    /// The same behaviour for the discrete action `action`: a uniform action is one of its decisions,
    /// each with probability `1 / K` (a uniform number in `[-1, 1]` would round to standing still half
    /// the time).
    pub fn discrete(self, action: crate::ActionKind) -> Self {
        Self { discrete: action.is_discrete().then_some(action), ..self }
    }

    /// Forgets a held exploration action (the start of an episode).
    pub fn start_episode(&mut self) {
        self.left = 0;
    }

    /// Whether `env_steps` steps are past the warm-up.
    pub fn warmed_up(&self, env_steps: u64) -> bool {
        env_steps >= self.config.warmup_steps as u64
    }

    /// The action of the training step after `env_steps` steps, into `action` (which still holds the
    /// last action: a held exploration step leaves it). Allocation-free.
    ///
    /// # Errors
    /// The learner's.
    pub fn act(&mut self, learner: &mut dyn Learner, obs: &[f32], env_steps: u64, action: &mut [f32]) -> Result<()> {
        let (epsilon, hold, warm) = (self.config.epsilon, self.config.hold, self.warmed_up(env_steps));
        if self.left > 0 {
            self.left -= 1;
        } else if !warm || (epsilon > 0.0 && learner.rng_mut().random_range(0.0..1.0) < epsilon) {
            let rng = learner.rng_mut();
            for a in action.iter_mut() {
                *a = if let Some(kind) = self.discrete {
                    kind.decision_value(rng.random_range(0..kind.decisions())) as f32
                } else {
                    rng.random_range(-1.0f32..1.0)
                };
            }
            if hold > 1 && warm {
                self.left = exploration_duration(rng.random_range(0.0..1.0), hold) - 1;
            }
        } else {
            learner.act(obs, false, action)?;
        }
        Ok(())
    }
}

/// The duration of an exploration step (see [`ExploreConfig::hold`]) for a uniform draw `u` in
/// `[0, 1)`: the `k` in `1..=max` with `sum_{j<k} j^-2 <= u Z < sum_{j<=k} j^-2`, `Z = sum_{j<=max} j^-2`,
/// so `k` has probability `k^-2 / Z` (the zeta distribution with `mu = 2` cut at `max`). `max = 0` and a
/// `u` outside `[0, 1)` (clamped) give a valid duration too; nothing is allocated.
pub fn exploration_duration(u: f64, max: usize) -> usize {
    let max = max.max(1);
    let weight = |k: usize| 1.0 / (k as f64 * k as f64);
    let total: f64 = (1..=max).map(weight).sum();
    let target = u.clamp(0.0, 1.0) * total;
    let mut below = 0.0;
    for k in 1..max {
        below += weight(k);
        if target < below {
            return k;
        }
    }
    max
}

/// The best evaluation of the fixed `free` set so far.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BestFree {
    /// The epoch after which it was evaluated.
    pub epoch: usize,
    /// Its success rate on the fixed set.
    pub success: Real,
}

/// The outcome of [`Trainer::run_epoch`].
#[derive(Debug, Clone, PartialEq)]
pub enum EpochOutcome {
    /// The epoch finished.
    Finished(EpochRow),
    /// The stop flag was raised between episodes; a checkpoint taken now resumes exactly.
    Interrupted,
}

/// A training run, for any kind of robot ([`TrainKind`]; the planar paper robot by default).
pub struct Trainer<K: TrainKind = Planar> {
    config: TrainConfig,
    env: NullSpaceEnv<Start<K>, K>,
    learner: Box<dyn Learner>,
    buffer: ReplayBuffer,
    progress: Progress,
    rows: Vec<EpochRow>,
    scale: Vec<f32>,
    free_set: Option<EpisodeSet<K>>,
    obs: Vec<Real>,
    next_obs: Vec<Real>,
    obs_f: Vec<f32>,
    next_obs_f: Vec<f32>,
    action: Vec<f32>,
    action_f64: Vec<Real>,
    writer: NStepWriter,
    behaviour: BehaviourPolicy,
    /// The actor of [`Progress::best_free`].
    best_actor: Option<Mlp>,
    /// The curriculum's scratch buffers.
    scratch: K::Scratch,
    /// The guide of [`TrainConfig::guide`], its labelled states, and the label scratch.
    guide: Option<Box<dyn Relabel<K>>>,
    guide_buffer: GuideBuffer,
    guide_label: Vec<f32>,
}

/// The purposes episode seeds are derived for.
#[derive(Clone, Copy)]
enum Purpose {
    Train = 1,
    Test = 2,
    Step = 3,
}

/// A seed for `(seed, purpose, epoch, index)` (SplitMix64 finaliser over the combination).
fn derive_seed(seed: u64, purpose: Purpose, epoch: usize, index: usize) -> u64 {
    let mut z = seed
        ^ (purpose as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (epoch as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (index as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Mixed into an episode's seed to decide whether a random-init episode is a moving one.
const MOVING_SALT: u64 = 0x6d6f_7669_6e67_0001;

/// Mixed into an episode's seed to draw its obstacle count ([`TrainConfig::mixed_obstacles`]).
const OBSTACLES_SALT: u64 = 0x6f62_7374_6163_6c65;

impl Trainer<Planar> {
    /// A fresh run with the paper's robot.
    ///
    /// # Errors
    /// Bad configuration; the environment's errors.
    pub fn new(config: TrainConfig) -> Result<Self> {
        Self::new_for(config)
    }

    /// Removes from the run folder `dir` (of a run of any kind) what a killed [`Trainer::save`] left: temporaries, and save
    /// folders that `CURRENT` does not name (a new one renamed before the pointer switched, an old one
    /// not yet removed after). Returns the current save folder, if any.
    ///
    /// # Errors
    /// [`Error::Io`]; [`Error::Checkpoint`] for a `CURRENT` that names no save folder.
    pub fn clean_leftovers(dir: &Path) -> Result<Option<PathBuf>> {
        let io = |source| Error::Io { path: dir.to_path_buf(), source };
        files::remove_temporaries(dir).map_err(io)?;
        files::remove_temporaries(&dir.join("snapshots")).map_err(io)?;
        let current = crate::io::current_save(dir)?;
        let Ok(entries) = std::fs::read_dir(dir) else { return Ok(current) };
        for entry in entries {
            let path = entry.map_err(io)?.path();
            if save_number(&path).is_some() && Some(&path) != current.as_ref() && path.is_dir() {
                files::remove(&path).map_err(io)?;
            }
        }
        Ok(current)
    }

    /// Where [`Trainer::save`] keeps the actor of `epoch` of the run saved in `dir`
    /// (`dir/snapshots/epochNNNN`).
    pub fn snapshot_dir(dir: &Path, epoch: usize) -> PathBuf {
        dir.join("snapshots").join(format!("epoch{epoch:04}"))
    }

    /// Continues the planar run saved in `dir` ([`Trainer::resume_for`]).
    ///
    /// # Errors
    /// As [`Trainer::resume_for`].
    pub fn resume(dir: &Path) -> Result<Self> {
        Self::resume_for(dir)
    }
}

impl<K: TrainKind> Trainer<K> {
    /// A fresh run on the robot of this kind that `config` names ([`TrainKind::robot_of`]).
    ///
    /// # Errors
    /// Bad configuration, or one this kind refuses ([`TrainKind::check`]); the robot file's and the
    /// environment's errors.
    pub fn new_for(config: TrainConfig) -> Result<Self> {
        config.validate()?;
        let env = Self::environment(&config)?;
        let obs_dim = env.observation_len();
        let act_dim = env.action_len();
        let action = (act_dim, config.action.decisions());
        let state = SacState::initial_for(config.learner, obs_dim, action, &config.sac, config.seed);
        let learner = crate::backend::build(config.learner, obs_dim, act_dim, config.sac.clone(), state)?;
        let buffer = ReplayBuffer::new(obs_dim, act_dim, config.sac.buffer_size);
        let joints = K::joints(env.simulator().robot());
        let q_m0 = K::near_start_centre(&env.config().robot, joints)?;
        let progress = Progress {
            epochs_done: 0,
            episode_in_epoch: 0,
            env_steps: 0,
            gradient_steps: 0,
            q_m0,
            epoch_sums: EpochSums::default(),
            wall_s: 0.0,
            free_ceiling: None,
            best_free: None,
            guide_queries: 0,
            guide_corrections: 0,
        };
        Self::assemble(config, env, learner, buffer, progress, Vec::new())
    }

    fn environment(config: &TrainConfig) -> Result<NullSpaceEnv<Start<K>, K>> {
        K::check(config)?;
        let robot = K::robot_of(config)?;
        let start = Start::Hold { state: K::placeholder(&robot), obstacles: Vec::new() };
        let env_config = EnvConfig {
            robot,
            max_steps: config.max_steps,
            reward: config.reward,
            state: config.state,
            action: config.action,
            action_repeat: config.action_repeat,
            delta: spacebot_planner::relaxed::delta_from_mm(config.tube_mm)?,
            filter: config.filter,
        };
        NullSpaceEnv::new(env_config, start)
    }

    fn assemble(
        config: TrainConfig,
        env: NullSpaceEnv<Start<K>, K>,
        mut learner: Box<dyn Learner>,
        buffer: ReplayBuffer,
        progress: Progress,
        rows: Vec<EpochRow>,
    ) -> Result<Self> {
        let (obs_dim, act_dim) = (env.observation_len(), env.action_len());
        let scale = env.observation_scale();
        let robot = env.simulator().robot().clone();
        let writer = NStepWriter::new(config.sac.n_step, config.sac.gamma, obs_dim, act_dim);
        let guide_buffer = GuideBuffer::new(obs_dim, act_dim, config.guide_slots());
        if config.guided() {
            learner.set_guide_term(GuideTerm { weight: config.guide.weight, batch: config.guide.batch });
        }
        let behaviour = if config.action.is_discrete() {
            BehaviourPolicy::new(config.explore.clone()).discrete(config.action)
        } else {
            BehaviourPolicy::new(config.explore.clone())
        };
        Ok(Self {
            guide: None,
            guide_buffer,
            guide_label: vec![0.0; act_dim],
            scratch: K::scratch(&robot),
            config,
            learner,
            buffer,
            progress,
            rows,
            scale,
            free_set: None,
            obs: vec![0.0; obs_dim],
            next_obs: vec![0.0; obs_dim],
            obs_f: vec![0.0; obs_dim],
            next_obs_f: vec![0.0; obs_dim],
            action: vec![0.0; act_dim],
            action_f64: vec![0.0; act_dim],
            writer,
            behaviour,
            best_actor: None,
            env,
        })
    }

    /// Attaches the guide of [`TrainConfig::guide`] (see there); a run with guidance fails at
    /// its first guided decision without one. Not saved in checkpoints (the labelled states are):
    /// attach it again after [`Trainer::resume`].
    pub fn set_guide(&mut self, guide: Box<dyn Relabel<K>>) {
        self.guide = Some(guide);
    }

    /// The guided states so far ([`TrainConfig::guide`]).
    pub fn guide_buffer(&self) -> &GuideBuffer {
        &self.guide_buffer
    }

    /// The configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// Where the run stands.
    pub fn progress(&self) -> &Progress {
        &self.progress
    }

    /// The rows of the finished epochs.
    pub fn rows(&self) -> &[EpochRow] {
        &self.rows
    }

    /// The learner.
    pub fn learner(&self) -> &dyn Learner {
        self.learner.as_ref()
    }

    /// The learner and its replay buffer (benchmarks on a real run's data).
    pub fn learner_and_buffer(&mut self) -> (&mut dyn Learner, &ReplayBuffer) {
        (self.learner.as_mut(), &self.buffer)
    }

    /// Changes the number of epochs (to extend a resumed run).
    pub fn set_epochs(&mut self, epochs: usize) {
        self.config.epochs = epochs;
    }

    /// Whether every epoch is done.
    pub fn finished(&self) -> bool {
        self.progress.epochs_done >= self.config.epochs
    }

    /// The robot.
    pub fn robot(&self) -> &K::Robot {
        self.env.simulator().robot()
    }

    /// The robot's description (the one the configuration names).
    pub fn description(&self) -> &K::Description {
        &self.env.config().robot
    }

    /// The epoch, success rate and actor of the best evaluation of the fixed `free` set so far (the
    /// later one of equal rates): the model selection of SB3's `EvalCallback`, on a set that the
    /// evaluations of `cargo xtask evaluate` (another seed) do not share. `None` before the first
    /// evaluation.
    pub fn best(&self) -> Option<(BestFree, &Mlp)> {
        self.progress.best_free.zip(self.best_actor.as_ref())
    }

    /// The current actor as a deployable model, with its provenance.
    ///
    /// # Errors
    /// As [`ActorModel::new`].
    pub fn model(&self, revision: &str) -> Result<ActorModel> {
        self.model_of(&self.learner.actor()?, None, revision)
    }

    /// The actor of [`Trainer::best`] as a deployable model; its provenance names the epoch and the
    /// fixed set's success rate (`selected`).
    ///
    /// # Errors
    /// As [`ActorModel::new`].
    pub fn best_model(&self, revision: &str) -> Result<Option<ActorModel>> {
        self.best().map(|(best, mlp)| self.model_of(mlp, Some(best), revision)).transpose()
    }

    fn model_of(&self, actor: &Mlp, best: Option<BestFree>, revision: &str) -> Result<ActorModel> {
        let mut provenance = std::collections::BTreeMap::new();
        provenance.insert("strategy".into(), self.config.strategy.name().into());
        provenance.insert("seed".into(), self.config.seed.to_string());
        match best {
            Some(b) => {
                provenance.insert("epochs".into(), b.epoch.to_string());
                if let Some(row) = self.rows.iter().find(|r| r.epoch == b.epoch) {
                    provenance.insert("env_steps".into(), row.env_steps.to_string());
                    provenance.insert("gradient_steps".into(), row.gradient_steps.to_string());
                }
                provenance.insert(
                    "selected".into(),
                    format!(
                        "best success {} on the fixed free set ({} episodes, seed {}) after epoch {} of {} done",
                        b.success,
                        self.config.free_eval_episodes,
                        self.config.free_eval_seed,
                        b.epoch,
                        self.progress.epochs_done
                    ),
                );
            }
            None => {
                provenance.insert("epochs".into(), self.progress.epochs_done.to_string());
                provenance.insert("env_steps".into(), self.progress.env_steps.to_string());
                provenance.insert("gradient_steps".into(), self.progress.gradient_steps.to_string());
            }
        }
        provenance.insert("revision".into(), revision.into());
        if self.config.guided() {
            provenance.insert(
                "guided".into(),
                format!(
                    "{} of {} queried decisions corrected by the guide (guide.fraction {}, guide.weight {})",
                    self.progress.guide_corrections,
                    self.progress.guide_queries,
                    self.config.guide.fraction,
                    self.config.guide.weight
                ),
            );
        }
        let phi_max = self.env.simulator().scenario().phi_max;
        provenance.insert("state".into(), self.config.state.name().into());
        provenance.insert("action".into(), self.config.action.name().into());
        provenance.insert("action_repeat".into(), self.config.action_repeat.to_string());
        if self.config.tube_mm > 0.0 {
            provenance.insert("tube_mm".into(), self.config.tube_mm.to_string());
        }
        if self.config.filter {
            provenance.insert(crate::model::FILTER_KEY.into(), crate::model::FILTER_CBF.into());
        }
        if let Some(robot) = &self.config.robot {
            provenance.insert(crate::model::ROBOT_KEY.into(), robot.clone());
        }
        ActorModel::new(actor.clone(), self.env.interface(), self.scale.clone(), phi_max, provenance)
    }

    /// Draws one episode the way the strategy draws (`q_m0` is the curriculum's start configuration).
    fn draw(&mut self, seed: u64, q_m0: &[Real]) -> Result<Episode<K>> {
        let (robot, geometry) = (self.env.simulator().robot(), self.env.geometry());
        let k = if self.config.mixed_obstacles {
            1 + StdRng::seed_from_u64(seed ^ OBSTACLES_SALT).random_range(0..self.config.obstacles)
        } else {
            self.config.obstacles
        };
        match self.config.strategy {
            Strategy::RandomInit => {
                // The share of moving episodes is drawn from the episode's own seed (no draw at 0).
                let fraction = self.config.moving_fraction;
                let moving =
                    fraction > 0.0 && StdRng::seed_from_u64(seed ^ MOVING_SALT).random_range(0.0..1.0) < fraction;
                let distribution = if moving { Distribution::Moving } else { Distribution::Free };
                let set = K::generate(robot, geometry, distribution, 1, k, seed)?;
                Ok(set.episodes[0].clone())
            }
            Strategy::Curriculum => {
                let walk = (q_m0, k, self.config.curriculum_step_deg);
                K::curriculum_episode(robot, geometry, walk, seed, &mut self.scratch)?.ok_or_else(|| {
                    Error::InvalidConfig { message: format!("no obstacle can be placed near q_m0 = {q_m0:?}") }
                })
            }
        }
    }

    /// One step of the curriculum's walk of `q` ([`episodes::curriculum_step`]).
    fn curriculum_step(&mut self, q: &[Real], rng: &mut StdRng) -> Result<Vec<Real>> {
        let (robot, geometry) = (self.env.simulator().robot(), self.env.geometry());
        K::curriculum_step(robot, geometry, q, self.config.curriculum_step_deg, rng, &mut self.scratch)
    }

    fn start(&mut self, episode: &Episode<K>) -> Result<()> {
        *self.env.source_mut() = Start::of_episode(episode, &self.env.config().robot, self.config.max_steps);
        let mut obs = std::mem::take(&mut self.obs);
        let result = self.env.reset(0, &mut obs);
        self.obs = obs;
        result?;
        scale_into(&self.obs, &self.scale, &mut self.obs_f);
        Ok(())
    }

    /// Runs one training episode: explore, store, learn. Returns `(return, success)`.
    fn train_episode(&mut self, episode: &Episode<K>) -> Result<(Real, bool)> {
        self.start(episode)?;
        self.writer.clear();
        self.behaviour.start_episode();
        let mut total = 0.0;
        loop {
            let steps = self.progress.env_steps;
            self.behaviour.act(self.learner.as_mut(), &self.obs_f, steps, &mut self.action)?;
            let guided = self.config.guided() && self.behaviour.warmed_up(steps);
            if guided && self.learner.rng_mut().random_range(0.0..1.0) < self.config.guide.fraction {
                self.ask_guide()?;
            }
            for (d, s) in self.action_f64.iter_mut().zip(&self.action) {
                *d = Real::from(*s);
            }
            let t = self.env.step(&self.action_f64, &mut self.next_obs)?;
            scale_into(&self.next_obs, &self.scale, &mut self.next_obs_f);
            let step = (self.obs_f.as_slice(), self.action.as_slice(), t.reward);
            self.writer.store(step, &self.next_obs_f, (t.terminated, t.truncated), &mut self.buffer)?;
            self.progress.env_steps += 1;
            self.progress.epoch_sums.interventions += t.info.interventions as u64;
            total += t.reward;
            if self.behaviour.warmed_up(self.progress.env_steps) && self.buffer.len() >= self.config.sac.batch_size {
                for _ in 0..self.config.sac.gradient_steps {
                    let stats = self.learner.update(&self.buffer, guided.then_some(&self.guide_buffer))?;
                    self.progress.gradient_steps += 1;
                    let sums = &mut self.progress.epoch_sums;
                    sums.critic_loss += f64::from(stats.critic_loss);
                    sums.actor_loss += f64::from(stats.actor_loss);
                    sums.updates += 1;
                }
            }
            std::mem::swap(&mut self.obs_f, &mut self.next_obs_f);
            if t.terminated || t.truncated {
                self.progress.epoch_sums.periods += t.info.steps as u64;
                return Ok((total, t.info.success));
            }
        }
    }

    /// Asks the guide about the actor's deterministic action in the current state and stores the state
    /// with the guide's action where it replaces it ([`TrainConfig::guide`]).
    fn ask_guide(&mut self) -> Result<()> {
        let Some(guide) = self.guide.as_mut() else {
            return Err(Error::InvalidConfig {
                message: "guide.fraction is set but no guide is attached (cargo xtask train attaches the oracle's)"
                    .into(),
            });
        };
        self.learner.act(&self.obs_f, true, &mut self.guide_label)?;
        self.progress.guide_queries += 1;
        if guide.relabel(&self.env.simulator().observation(), &mut self.guide_label)? {
            self.progress.guide_corrections += 1;
            self.guide_buffer.push(&self.obs_f, &self.guide_label)?;
        }
        Ok(())
    }

    /// Runs one deterministic episode of the current actor. Returns `(return, success, truncated)`.
    fn test_episode(&mut self, episode: &Episode<K>) -> Result<(Real, bool, bool)> {
        self.start(episode)?;
        let mut total = 0.0;
        loop {
            self.learner.act(&self.obs_f, true, &mut self.action)?;
            for (d, s) in self.action_f64.iter_mut().zip(&self.action) {
                *d = Real::from(*s);
            }
            let t = self.env.step(&self.action_f64, &mut self.obs)?;
            scale_into(&self.obs, &self.scale, &mut self.obs_f);
            total += t.reward;
            if t.terminated || t.truncated {
                return Ok((total, t.info.success, t.truncated));
            }
        }
    }

    /// The success rate of the current actor on `episodes`.
    ///
    /// # Errors
    /// The environment's errors.
    pub fn success_rate(&mut self, episodes: &[Episode<K>]) -> Result<Real> {
        let mut ok = 0usize;
        for e in episodes {
            ok += usize::from(self.test_episode(e)?.1);
        }
        Ok(ok as Real / episodes.len().max(1) as Real)
    }

    /// Runs the rest of the current epoch: its training episodes (checking `stop` between them), then
    /// the test episodes and, when due, the `free` evaluation.
    ///
    /// # Errors
    /// Numerical or drawing errors; the oracle's errors.
    pub fn run_epoch(
        &mut self,
        mut oracle: Option<&mut dyn CeilingOracle<K>>,
        stop: &AtomicBool,
    ) -> Result<EpochOutcome> {
        let started = Instant::now();
        let epoch = self.progress.epochs_done + 1;
        self.learner.set_learning_rate(self.config.sac.learning_rate_at(epoch, self.config.epochs))?;
        while self.progress.episode_in_epoch < self.config.episodes_per_epoch {
            if stop.load(Ordering::Relaxed) {
                self.progress.wall_s += started.elapsed().as_secs_f64();
                return Ok(EpochOutcome::Interrupted);
            }
            let index = self.progress.episode_in_epoch;
            let q_m0 = self.progress.q_m0.clone();
            let episode = self.draw(derive_seed(self.config.seed, Purpose::Train, epoch, index), &q_m0)?;
            let (ret, success) = self.train_episode(&episode)?;
            self.progress.epoch_sums.train_return += ret;
            self.progress.epoch_sums.successes += u64::from(success);
            if self.config.strategy == Strategy::Curriculum && ret > self.config.return_threshold {
                let mut rng = StdRng::seed_from_u64(derive_seed(self.config.seed, Purpose::Step, epoch, index));
                self.progress.q_m0 = self.curriculum_step(&q_m0, &mut rng)?;
            }
            self.progress.episode_in_epoch += 1;
        }

        // Deterministic test episodes drawn the way this strategy draws.
        let q_m0 = self.progress.q_m0.clone();
        let mut tests = Vec::with_capacity(self.config.test_episodes);
        for i in 0..self.config.test_episodes {
            tests.push(self.draw(derive_seed(self.config.seed, Purpose::Test, epoch, i), &q_m0)?);
        }
        let mut returns = Vec::with_capacity(tests.len());
        let mut successes = 0usize;
        for e in &tests {
            let (r, s, _) = self.test_episode(e)?;
            returns.push(r);
            successes += usize::from(s);
        }
        let robot = self.robot().clone();
        let test_ceiling = match oracle.as_deref_mut() {
            Some(o) => Some(o.feasible(&robot, &tests)? as Real / tests.len().max(1) as Real),
            None => None,
        };
        let (mut free_success, mut free_ceiling) = (None, None);
        if self.config.free_eval_every > 0 && epoch.is_multiple_of(self.config.free_eval_every) {
            let set = self.free_set()?.episodes.clone();
            let success = self.success_rate(&set)?;
            free_success = Some(success);
            if self.progress.best_free.is_none_or(|b| success >= b.success) {
                self.progress.best_free = Some(BestFree { epoch, success });
                self.best_actor = Some(self.learner.actor()?);
            }
            if self.progress.free_ceiling.is_none()
                && let Some(o) = oracle
            {
                self.progress.free_ceiling = Some(o.feasible(&robot, &set)? as Real / set.len().max(1) as Real);
            }
            free_ceiling = self.progress.free_ceiling;
        }

        let sums = self.progress.epoch_sums;
        self.check_finite(epoch)?;
        let n_tests = returns.len().max(1) as Real;
        self.progress.wall_s += started.elapsed().as_secs_f64();
        let row = EpochRow {
            epoch,
            env_steps: self.progress.env_steps,
            gradient_steps: self.progress.gradient_steps,
            train_return_mean: sums.train_return / self.config.episodes_per_epoch as Real,
            train_success: sums.successes as Real / self.config.episodes_per_epoch as Real,
            test_return_mean: returns.iter().sum::<Real>() / n_tests,
            test_return_min: returns.iter().copied().fold(Real::INFINITY, Real::min),
            test_return_max: returns.iter().copied().fold(Real::NEG_INFINITY, Real::max),
            test_success: successes as Real / n_tests,
            test_ceiling,
            alpha: Real::from(self.learner.alpha()),
            critic_loss: sums.per_update(sums.critic_loss),
            actor_loss: sums.per_update(sums.actor_loss),
            wall_s: self.progress.wall_s,
            q_m0_deg: self.progress.q_m0.iter().map(|q| q.to_degrees()).collect(),
            free_success,
            free_ceiling,
            train_interventions: sums.interventions as Real / sums.periods.max(1) as Real,
        };
        self.progress.epochs_done = epoch;
        self.progress.episode_in_epoch = 0;
        self.progress.epoch_sums = EpochSums::default();
        self.rows.push(row.clone());
        Ok(EpochOutcome::Finished(row))
    }

    /// The fixed `free` evaluation set of SPEC section 7.
    ///
    /// # Errors
    /// The generator's errors.
    pub fn free_set(&mut self) -> Result<&EpisodeSet<K>> {
        if self.free_set.is_none() {
            let (robot, geometry) = (self.env.simulator().robot(), self.env.geometry());
            let set = K::generate(
                robot,
                geometry,
                Distribution::Free,
                self.config.free_eval_episodes,
                self.config.obstacles,
                self.config.free_eval_seed,
            )?;
            self.free_set = Some(set);
        }
        Ok(self.free_set.as_ref().expect("set above"))
    }

    /// The training CSV of the finished epochs.
    pub fn csv(&self) -> String {
        let mut text = EpochRow::csv_header(K::joints(self.env.simulator().robot()));
        text.push('\n');
        for row in &self.rows {
            text.push_str(&row.csv_line());
            text.push('\n');
        }
        text
    }

    /// Saves the run into `dir` as one unit: a new save folder `dir/save-NNNNNN` holding the checkpoint
    /// (`checkpoint.safetensors`, `checkpoint.json`: networks, optimiser, replay buffer, progress; exact
    /// resume), the current actor (`actor.safetensors`, `actor.json`), `train.csv`, `config.toml`, the
    /// actor of [`Trainer::best`] once the fixed `free` set has been evaluated (`best/`), and a manifest
    /// of their hashes, is written under a temporary name, synced, renamed, and verified; then the
    /// pointer `dir/CURRENT` is switched to it with one atomic rename, and only then is the previous save
    /// removed. At every instant either the old or the new save loads whole. Leftovers of a write that
    /// was killed are removed first. At the end of an epoch that [`TrainConfig::snapshot_every`]
    /// divides, also that epoch's actor in [`Trainer::snapshot_dir`]. Loaders follow `CURRENT`
    /// ([`crate::io::resolve_saved`]): `model:dir`, `--resume dir`, `dir/best`.
    ///
    /// # Errors
    /// [`Error::Diverged`] (nothing is written) when a parameter, an optimiser moment, `ln alpha` or the
    /// epoch's summed losses are not finite; [`Error::Io`].
    pub fn save(&self, dir: &Path, revision: &str) -> Result<()> {
        let state = self.learner.state()?;
        if let Some(what) = self.first_non_finite(&state) {
            return Err(Error::Diverged { what, epoch: self.progress.epochs_done });
        }
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| Error::Io { path, source }
        };
        let previous = Trainer::clean_leftovers(dir)?;
        let model = self.model(revision)?;
        let epoch = self.progress.epochs_done;
        if self.progress.episode_in_epoch == 0 && self.config.snapshot_due(epoch) {
            let snapshot = Trainer::snapshot_dir(dir, epoch);
            files::remove(&snapshot).map_err(io(&snapshot))?;
            let unit = DirWriter::new(&snapshot).map_err(io(&snapshot))?;
            write_model(&unit, "", &model, None)?;
            unit.commit(&[]).map_err(io(&snapshot))?;
        }
        let number = previous.as_ref().map_or(0, |p| save_number(p).unwrap_or(0)) + 1;
        let target = dir.join(format!("{SAVE_PREFIX}{number:06}"));
        let unit = DirWriter::new(&target).map_err(io(&target))?;
        let [tensors, json] = Checkpoint::encode(self, &state)?;
        let [weights, info] = model.encode()?;
        let (csv, toml) = (self.csv(), self.config.to_toml()?);
        let (tensor_path, json_path) = Checkpoint::files(Path::new(""));
        let contents: [(&str, &[u8]); 6] = [
            (file_name(&tensor_path), &tensors),
            (file_name(&json_path), &json),
            (ActorModel::FILES[0], &weights),
            (ActorModel::FILES[1], &info),
            (ActorModel::FILES[2], toml.as_bytes()),
            (ActorModel::FILES[3], csv.as_bytes()),
        ];
        let put = |name: &str, bytes: &[u8]| unit.write(name, bytes).map_err(io(&unit.path().join(name)));
        for (name, bytes) in contents {
            put(name, bytes)?;
        }
        let mut subfolders = Vec::new();
        if let Some(best) = self.best_model(revision)? {
            write_model(&unit, "best", &best, None)?;
            subfolders.push("best");
        }
        let manifest = Manifest::of_contents(ManifestKind::Checkpoint, Some(CONFIG_VERSION), &contents);
        put(MANIFEST_FILE, &manifest.to_bytes()?)?;
        let written = unit.commit(&subfolders).map_err(io(&target))?;
        // Read back before the pointer moves: the previous save stays current until this one verifies.
        Manifest::load(&written)?
            .ok_or_else(|| Error::Checkpoint { message: format!("{} lost its manifest", written.display()) })?
            .verify_all(&written)?;
        let name = file_name(&written).to_string();
        write_atomic(&dir.join(CURRENT_FILE), format!("{name}\n").as_bytes())?;
        if let Some(previous) = previous {
            files::remove(&previous).map_err(io(&previous))?;
        }
        Ok(())
    }

    /// The finiteness guard, run at the end of each epoch and before each save: every network
    /// parameter, optimiser moment, `ln alpha` and the epoch's summed losses.
    ///
    /// # Errors
    /// [`Error::Diverged`] naming the first value that is not finite.
    fn check_finite(&self, epoch: usize) -> Result<()> {
        match self.first_non_finite(&self.learner.state()?) {
            Some(what) => Err(Error::Diverged { what, epoch }),
            None => Ok(()),
        }
    }

    /// The first value of the epoch's summed losses or of the learner's `state` that is not finite,
    /// named.
    fn first_non_finite(&self, state: &SacState) -> Option<String> {
        let sums = &self.progress.epoch_sums;
        if !sums.critic_loss.is_finite() {
            Some(format!("critic loss summed over the epoch = {}", sums.critic_loss))
        } else if !sums.actor_loss.is_finite() {
            Some(format!("actor loss summed over the epoch = {}", sums.actor_loss))
        } else {
            state.first_non_finite()
        }
    }

    /// Replaces the learner (a warm start from another run's state; a test's planted fault). Its
    /// observation and action widths must be the environment's.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for other widths.
    pub fn set_learner(&mut self, learner: Box<dyn Learner>) -> Result<()> {
        let state = learner.state()?;
        state
            .check(self.env.observation_len(), self.env.action_len(), self.config.sac.hidden)
            .map_err(|e| Error::InvalidConfig { message: format!("the learner does not fit this run: {e}") })?;
        self.learner = learner;
        Ok(())
    }

    /// Continues the run saved in `dir` (a run of this kind: [`Checkpoint::robot`] says which).
    ///
    /// # Errors
    /// [`Error::Io`] for missing files, [`Error::Checkpoint`] for truncated, foreign or mismatched ones.
    pub fn resume_for(dir: &Path) -> Result<Self> {
        Checkpoint::read(dir)
    }
}

/// The file name of `path` (the checkpoint's are fixed ASCII names).
fn file_name(path: &Path) -> &str {
    path.file_name().and_then(|n| n.to_str()).unwrap_or_default()
}

/// `N` of a save folder `save-N`.
fn save_number(path: &Path) -> Option<u64> {
    file_name(path).strip_prefix(SAVE_PREFIX)?.parse().ok()
}

/// Writes `model` (its two files and a manifest) into `sub` of `unit` (`""`: the unit itself).
fn write_model(unit: &DirWriter, sub: &str, model: &ActorModel, config_version: Option<u32>) -> Result<()> {
    let folder = unit.path().join(sub);
    let put = |name: &str, bytes: &[u8]| {
        let path = Path::new(sub).join(name);
        unit.write(&path.to_string_lossy(), bytes).map_err(|source| Error::Io { path: folder.join(name), source })
    };
    let [weights, info] = model.encode()?;
    let contents: [(&str, &[u8]); 2] = [(ActorModel::FILES[0], &weights), (ActorModel::FILES[1], &info)];
    for (name, bytes) in contents {
        put(name, bytes)?;
    }
    put(MANIFEST_FILE, &Manifest::of_contents(ManifestKind::Model, config_version, &contents).to_bytes()?)
}
