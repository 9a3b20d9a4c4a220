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
use spacebot_dyn::math::{JointVector, Real, Vec2};
use spacebot_dyn::{Frames, FreeFloatingRobot, ParameterSet, RobotState};
use spacebot_geom::Clearances;
use spacebot_planner::episodes::{self, BASE, Distribution, Episode, EpisodeSet, Q_M0_DEG, Rejections};
use spacebot_planner::{ActionKind, StateKind};

use crate::distil::Relabel;
use crate::env::{EnvConfig, Environment, FixedEpisode, NullSpaceEnv, RewardConfig};
use crate::error::{Error, Result};
use crate::io::{TensorFile, TensorWriter, write_atomic};
use crate::mlp::{Mlp, MlpShape};
use crate::model::{ActorModel, Interface, observation_scale};
use crate::rng::TrainRng;
use crate::sac::{Adam, GuideBuffer, ReplayBuffer, Sac, SacConfig, SacState, exploration_duration};

/// How training episodes start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// The paper's curriculum (Algorithm 1).
    Curriculum,
    /// `q_m0` uniform within the joint limits for every episode (the paper's comparison).
    RandomInit,
}

impl Strategy {
    /// `curriculum` or `random-init`.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Curriculum => "curriculum",
            Strategy::RandomInit => "random-init",
        }
    }

    /// Parses `curriculum` or `random-init`.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for any other name.
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "curriculum" => Ok(Strategy::Curriculum),
            "random-init" => Ok(Strategy::RandomInit),
            _ => Err(Error::InvalidConfig { message: format!("unknown strategy `{name}` (curriculum, random-init)") }),
        }
    }
}

/// Every setting of a training run; the defaults are the paper's schedule (SPEC section 7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// The strategy.
    pub strategy: Strategy,
    /// The seed of everything.
    pub seed: u64,
    /// Epochs.
    pub epochs: usize,
    /// Training episodes per epoch.
    pub episodes_per_epoch: usize,
    /// Deterministic test episodes after each epoch.
    pub test_episodes: usize,
    /// Obstacles per episode.
    pub obstacles: usize,
    /// Steps before truncation.
    pub max_steps: usize,
    /// `R_s`: an episode whose return exceeds it moves the curriculum's `q_m0`.
    pub return_threshold: Real,
    /// Half-width of the curriculum's uniform step per joint, degrees.
    pub curriculum_step_deg: Real,
    /// Evaluate on the fixed `free` set every this many epochs (0: never).
    pub free_eval_every: usize,
    /// Episodes of the fixed `free` set.
    pub free_eval_episodes: usize,
    /// Seed of the fixed `free` set (the same for both strategies, so their curves compare).
    pub free_eval_seed: u64,
    /// Write a checkpoint every this many epochs (and at the end).
    pub checkpoint_every: usize,
    /// Keep the actor of every this many epochs as `snapshots/epochNNNN/actor.*` beside the checkpoint
    /// (0, none, by default): the checkpoints of one run, to measure how much a deployed actor's figures
    /// move between them. [`Trainer::save`] writes the one due.
    pub snapshot_every: usize,
    /// The reward (the paper's constants by default).
    pub reward: RewardConfig,
    /// The state the policy sees: `paper` (Eq. (13), the default) or `null-space-gradients`.
    pub state: StateKind,
    /// What an action means: `joint` (Eq. (7), the default) or `null-speed`.
    pub action: ActionKind,
    /// Control periods each action is held for (1, the paper's, by default).
    pub action_repeat: usize,
    /// The learner.
    pub sac: SacConfig,
    /// Beyond the paper (0, none, by default): the probability with which a training episode starts,
    /// instead of from a fresh draw, from a state where a deterministic test episode of an earlier
    /// epoch timed out (a stall), with that episode's obstacles; see [`Progress::restarts`].
    pub restart_fraction: Real,
    /// The most stall states kept for restarts (the oldest leaves first).
    pub restart_pool: usize,
    /// Beyond the paper (0, none, by default): the probability with which a training decision after the
    /// warm-up asks the guide ([`Trainer::set_guide`]; `cargo xtask train` attaches the feasibility
    /// oracle's correction, `spacebot_bench::OracleRelabel`) about the actor's deterministic action in
    /// the current state. Where the guide replaces it (the actor stands still, or heads a way that does
    /// not clear, while a way clears), the state and the guide's action go into the [`GuideBuffer`], and
    /// every actor step then regresses towards them ([`SacConfig::guide_weight`], DAgger inside SAC).
    /// No random number is drawn at 0.
    pub guide_fraction: Real,
    /// The most guided states kept (the oldest leaves first).
    pub guide_capacity: usize,
    /// Below this speed (in action units) the oracle's correction treats the actor as standing still.
    pub guide_min_speed: Real,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            strategy: Strategy::Curriculum,
            seed: 0,
            epochs: 600,
            episodes_per_epoch: 20,
            test_episodes: 20,
            obstacles: 1,
            max_steps: 600,
            return_threshold: -50.0,
            curriculum_step_deg: 15.0,
            free_eval_every: 10,
            free_eval_episodes: 100,
            free_eval_seed: 7,
            checkpoint_every: 10,
            snapshot_every: 0,
            reward: RewardConfig::default(),
            state: StateKind::Paper,
            action: ActionKind::Joint,
            action_repeat: 1,
            sac: SacConfig::default(),
            restart_fraction: 0.0,
            restart_pool: 64,
            guide_fraction: 0.0,
            guide_capacity: 20_000,
            guide_min_speed: 0.25,
        }
    }
}

impl TrainConfig {
    /// Reads a TOML file (unknown keys are errors; missing keys take the defaults).
    ///
    /// # Errors
    /// [`Error::Io`], or [`Error::InvalidConfig`] naming the key.
    pub fn load(path: &Path) -> Result<Self> {
        let config: Self = crate::io::read_toml(path)?;
        config.validate()?;
        Ok(config)
    }

    /// Whether the run takes the oracle's guidance (`guide_fraction > 0`).
    pub fn guided(&self) -> bool {
        self.guide_fraction > 0.0
    }

    /// The guided states a run keeps: [`TrainConfig::guide_capacity`] with guidance, else 0.
    pub fn guide_slots(&self) -> usize {
        if self.guided() { self.guide_capacity } else { 0 }
    }

    /// Whether the end of `epoch` (from 1) is one whose actor [`TrainConfig::snapshot_every`] keeps.
    pub fn snapshot_due(&self, epoch: usize) -> bool {
        self.snapshot_every > 0 && epoch > 0 && epoch.is_multiple_of(self.snapshot_every)
    }

    /// Checks the domains.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`].
    pub fn validate(&self) -> Result<()> {
        self.sac.validate()?;
        if self.episodes_per_epoch == 0 || self.max_steps == 0 || self.obstacles == 0 || self.action_repeat == 0 {
            return Err(Error::InvalidConfig {
                message: "episodes_per_epoch, max_steps, obstacles and action_repeat must be >= 1".into(),
            });
        }
        if !self.reward.progress_shaping.is_finite() || self.reward.shaping_horizon == 0 {
            return Err(Error::InvalidConfig {
                message: "reward.progress_shaping must be finite and reward.shaping_horizon >= 1".into(),
            });
        }
        if !(0.0..=1.0).contains(&self.restart_fraction) || (self.restart_fraction > 0.0 && self.restart_pool == 0) {
            return Err(Error::InvalidConfig {
                message: "restart_fraction must lie in [0, 1] and restart_pool be >= 1 when it is above 0".into(),
            });
        }
        if !(0.0..=1.0).contains(&self.guide_fraction)
            || (self.guided() && self.guide_capacity == 0)
            || !(0.0..=1.0).contains(&self.guide_min_speed)
        {
            return Err(Error::InvalidConfig {
                message: "guide_fraction and guide_min_speed must lie in [0, 1] and guide_capacity be >= 1 when \
                          guide_fraction is above 0"
                    .into(),
            });
        }
        if !self.return_threshold.is_finite() || self.curriculum_step_deg.is_nan() || self.curriculum_step_deg < 0.0 {
            return Err(Error::InvalidConfig {
                message: "return_threshold must be finite and curriculum_step_deg >= 0".into(),
            });
        }
        Ok(())
    }
}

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
        h.push_str(",free_success,free_ceiling");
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
        line.push_str(&format!(",{},{}", opt(self.free_success), opt(self.free_ceiling)));
        line
    }
}

/// Counts how many of a set of episodes the feasibility oracle can solve (filled in by the caller:
/// the oracle lives in `spacebot-bench`, a layer above this crate).
pub trait CeilingOracle {
    /// Feasible episodes among `episodes`.
    ///
    /// # Errors
    /// Whatever the oracle fails with, as [`Error::InvalidConfig`] or a layer error.
    fn feasible(&mut self, robot: &FreeFloatingRobot, episodes: &[Episode]) -> Result<usize>;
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
    /// Sums over the current epoch: critic loss, actor loss, gradient steps, training return, successes.
    pub epoch_sums: [f64; 5],
    /// Wall time of completed work, s.
    pub wall_s: Real,
    /// The oracle ceiling of the fixed `free` set, once computed.
    pub free_ceiling: Option<Real>,
    /// The evaluation of the fixed `free` set with the highest success so far (the later one of equals),
    /// whose actor the trainer keeps (see [`Trainer::best`]).
    #[serde(default)]
    pub best_free: Option<BestFree>,
    /// The stall states training episodes may restart from ([`TrainConfig::restart_fraction`]): the
    /// last state of each deterministic test episode that timed out, with its obstacles, kept when the
    /// oracle (if the run has one) calls the episode still feasible from there; oldest first, at most
    /// [`TrainConfig::restart_pool`].
    #[serde(default)]
    pub restarts: Vec<Episode>,
    /// Decisions at which the guide was asked ([`TrainConfig::guide_fraction`]).
    #[serde(default)]
    pub guide_queries: u64,
    /// Of those, the ones where it replaced the actor's action (each stored in the [`GuideBuffer`]).
    #[serde(default)]
    pub guide_corrections: u64,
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

/// The steps of the current episode not yet stored: the n-step transitions of [`SacConfig::n_step`],
/// built without allocating (a ring of `n_step` steps).
#[derive(Debug, Clone)]
struct Pending {
    n: usize,
    gamma: Real,
    obs_dim: usize,
    act_dim: usize,
    obs: Vec<f32>,
    act: Vec<f32>,
    rewards: Vec<Real>,
    /// Held steps, the oldest at `head`.
    count: usize,
    head: usize,
}

impl Pending {
    fn new(n: usize, gamma: Real, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            n,
            gamma,
            obs_dim,
            act_dim,
            obs: vec![0.0; n * obs_dim],
            act: vec![0.0; n * act_dim],
            rewards: vec![0.0; n],
            count: 0,
            head: 0,
        }
    }

    /// Takes one step `(obs, act, reward) -> next_obs` and stores what it completes: on termination
    /// every held step with its sum to the end (no bootstrapping); otherwise the oldest once `n` are
    /// held; on truncation the rest is dropped. With `n = 1` every step is stored as it is.
    fn store(
        &mut self,
        (obs, act, reward): (&[f32], &[f32], Real),
        next_obs: &[f32],
        (terminated, truncated): (bool, bool),
        buffer: &mut ReplayBuffer,
    ) -> Result<()> {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let slot = (self.head + self.count) % self.n;
        self.obs[slot * od..(slot + 1) * od].copy_from_slice(obs);
        self.act[slot * ad..(slot + 1) * ad].copy_from_slice(act);
        self.rewards[slot] = reward;
        self.count += 1;
        if terminated {
            while self.count > 0 {
                self.emit(next_obs, true, buffer)?;
            }
            return Ok(());
        }
        if self.count == self.n {
            self.emit(next_obs, false, buffer)?;
        }
        if truncated {
            self.clear();
        }
        Ok(())
    }

    /// Forgets every held step (the start of an episode).
    fn clear(&mut self) {
        (self.count, self.head) = (0, 0);
    }

    /// Stores the oldest held step with the discounted sum of the held rewards.
    fn emit(&mut self, next_obs: &[f32], terminated: bool, buffer: &mut ReplayBuffer) -> Result<()> {
        let (od, ad, h) = (self.obs_dim, self.act_dim, self.head);
        let (mut sum, mut discount) = (self.rewards[h], self.gamma);
        for k in 1..self.count {
            sum += discount * self.rewards[(h + k) % self.n];
            discount *= self.gamma;
        }
        buffer.push(
            &self.obs[h * od..(h + 1) * od],
            &self.act[h * ad..(h + 1) * ad],
            sum as f32,
            next_obs,
            terminated,
        )?;
        self.head = (h + 1) % self.n;
        self.count -= 1;
        Ok(())
    }
}

/// A training run.
pub struct Trainer {
    config: TrainConfig,
    env: NullSpaceEnv<FixedEpisode>,
    sac: Sac,
    buffer: ReplayBuffer,
    progress: Progress,
    rows: Vec<EpochRow>,
    scale: Vec<f32>,
    free_set: Option<EpisodeSet>,
    obs: Vec<Real>,
    next_obs: Vec<Real>,
    obs_f: Vec<f32>,
    next_obs_f: Vec<f32>,
    action: Vec<f32>,
    action_f64: Vec<Real>,
    pending: Pending,
    /// Decisions the current exploration step still holds its action for ([`SacConfig::exploration_hold`]).
    explore_left: usize,
    /// The actor of [`Progress::best_free`].
    best_actor: Option<Mlp>,
    frames: Frames,
    clearances: Clearances,
    /// The guide of [`TrainConfig::guide_fraction`], its labelled states, and the label scratch.
    guide: Option<Box<dyn Relabel>>,
    guide_buffer: GuideBuffer,
    guide_label: Vec<f32>,
}

/// The purposes episode seeds are derived for.
#[derive(Clone, Copy)]
enum Purpose {
    Train = 1,
    Test = 2,
    Step = 3,
    Restart = 4,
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

impl Trainer {
    /// A fresh run with the paper's robot.
    ///
    /// # Errors
    /// Bad configuration; the environment's errors.
    pub fn new(config: TrainConfig) -> Result<Self> {
        config.validate()?;
        let env = Self::environment(&config)?;
        let obs_dim = env.observation_len();
        let act_dim = env.action_len();
        let sac = Sac::new(obs_dim, act_dim, config.sac.clone(), config.seed)?;
        let buffer = ReplayBuffer::new(obs_dim, act_dim, config.sac.buffer_size);
        let joints = env.simulator().robot().joints();
        let q_m0 = Q_M0_DEG.iter().take(joints).map(|d| d.to_radians()).collect();
        let progress = Progress {
            epochs_done: 0,
            episode_in_epoch: 0,
            env_steps: 0,
            gradient_steps: 0,
            q_m0,
            epoch_sums: [0.0; 5],
            wall_s: 0.0,
            free_ceiling: None,
            best_free: None,
            restarts: Vec::new(),
            guide_queries: 0,
            guide_corrections: 0,
        };
        Self::assemble(config, env, sac, buffer, progress, Vec::new())
    }

    fn environment(config: &TrainConfig) -> Result<NullSpaceEnv<FixedEpisode>> {
        let robot = ParameterSet::Paper.description();
        let n = robot.joints.len();
        let start = RobotState::new(nalgebra::Vector3::new(BASE[0], BASE[1], BASE[2]), JointVector::zeros(n));
        let env_config = EnvConfig {
            robot,
            max_steps: config.max_steps,
            reward: config.reward,
            state: config.state,
            action: config.action,
            action_repeat: config.action_repeat,
        };
        NullSpaceEnv::new(env_config, FixedEpisode { state: start, obstacles: Vec::new() })
    }

    fn assemble(
        config: TrainConfig,
        env: NullSpaceEnv<FixedEpisode>,
        sac: Sac,
        buffer: ReplayBuffer,
        progress: Progress,
        rows: Vec<EpochRow>,
    ) -> Result<Self> {
        let (obs_dim, act_dim) = (env.observation_len(), env.action_len());
        let phi_max = env.simulator().scenario().phi_max;
        let joints = env.simulator().robot().joints();
        let scale = observation_scale(joints, phi_max, env.geometry().config().sensing_range, config.state);
        let robot = env.simulator().robot().clone();
        let pending = Pending::new(config.sac.n_step, config.sac.gamma, obs_dim, act_dim);
        let guide_buffer = GuideBuffer::new(obs_dim, act_dim, config.guide_slots());
        Ok(Self {
            guide: None,
            guide_buffer,
            guide_label: vec![0.0; act_dim],
            frames: Frames::new(&robot),
            clearances: Clearances::new(&robot),
            config,
            sac,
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
            pending,
            explore_left: 0,
            best_actor: None,
            env,
        })
    }

    /// Attaches the potential of `reward.progress_shaping` to the environment (see
    /// [`crate::Potential`]); a run with shaping fails at its first episode without one. Not saved in
    /// checkpoints: attach it again after [`Trainer::resume`].
    pub fn set_potential(&mut self, potential: Box<dyn crate::Potential>) {
        self.env.set_potential(Some(potential));
    }

    /// Attaches the guide of [`TrainConfig::guide_fraction`] (see there); a run with guidance fails at
    /// its first guided decision without one. Not saved in checkpoints (the labelled states are):
    /// attach it again after [`Trainer::resume`].
    pub fn set_guide(&mut self, guide: Box<dyn Relabel>) {
        self.guide = Some(guide);
    }

    /// The guided states so far ([`TrainConfig::guide_fraction`]).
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
    pub fn sac(&self) -> &Sac {
        &self.sac
    }

    /// The learner and its replay buffer (benchmarks on a real run's data).
    pub fn learner_and_buffer(&mut self) -> (&mut Sac, &ReplayBuffer) {
        (&mut self.sac, &self.buffer)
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
    pub fn robot(&self) -> &FreeFloatingRobot {
        self.env.simulator().robot()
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
        self.model_of(self.sac.actor(), None, revision)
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
                    "{} of {} queried decisions corrected by the guide (guide_fraction {}, guide_weight {})",
                    self.progress.guide_corrections,
                    self.progress.guide_queries,
                    self.config.guide_fraction,
                    self.config.sac.guide_weight
                ),
            );
        }
        let phi_max = self.env.simulator().scenario().phi_max;
        provenance.insert("state".into(), self.config.state.name().into());
        provenance.insert("action".into(), self.config.action.name().into());
        provenance.insert("action_repeat".into(), self.config.action_repeat.to_string());
        let joints = self.env.simulator().robot().joints();
        let interface = Interface {
            joints,
            state: self.config.state,
            action: self.config.action,
            action_repeat: self.config.action_repeat,
        };
        ActorModel::new(actor.clone(), interface, self.scale.clone(), phi_max, provenance)
    }

    /// Draws one episode the way the strategy draws (`q_m0` is the curriculum's start configuration).
    fn draw(&mut self, seed: u64, q_m0: &[Real]) -> Result<Episode> {
        let robot = self.env.simulator().robot().clone();
        let geometry = *self.env.geometry();
        let k = self.config.obstacles;
        match self.config.strategy {
            Strategy::RandomInit => {
                let set = episodes::generate(&robot, &geometry, Distribution::Free, 1, k, seed)?;
                Ok(set.episodes[0].clone())
            }
            Strategy::Curriculum => {
                let mut rng = StdRng::seed_from_u64(seed);
                let mut rejections = Rejections::default();
                let mut q = q_m0.to_vec();
                // The obstacle rule may admit no obstacle around a configuration (rare); then the start
                // configuration takes a curriculum step and placement is tried again.
                for _ in 0..100 {
                    let state = RobotState::new(
                        nalgebra::Vector3::new(BASE[0], BASE[1], BASE[2]),
                        JointVector::from_column_slice(&q),
                    );
                    robot.update_frames(&state, &mut self.frames)?;
                    if let Some(placed) = episodes::place_obstacles(
                        &self.frames,
                        &geometry,
                        k,
                        &mut rng,
                        &mut self.clearances,
                        &mut rejections,
                    )? {
                        return Ok(Episode {
                            base: BASE,
                            q,
                            obstacles: placed.iter().map(|o| [o.center.x, o.center.y]).collect(),
                        });
                    }
                    q = self.curriculum_step(&q, &mut rng)?;
                }
                Err(Error::InvalidConfig { message: format!("no obstacle can be placed near q_m0 = {q_m0:?}") })
            }
        }
    }

    /// `q + uniform(-step, step)` per joint, reflected at the joint limits; `q` itself if that
    /// self-intersects.
    fn curriculum_step(&mut self, q: &[Real], rng: &mut StdRng) -> Result<Vec<Real>> {
        let robot = self.env.simulator().robot().clone();
        let step = self.config.curriculum_step_deg.to_radians();
        let next: Vec<Real> = q
            .iter()
            .enumerate()
            .map(|(j, v)| {
                let d = if step > 0.0 { rng.random_range(-step..step) } else { 0.0 };
                reflect_into(v + d, robot.q_min()[j], robot.q_max()[j])
            })
            .collect();
        let state =
            RobotState::new(nalgebra::Vector3::new(BASE[0], BASE[1], BASE[2]), JointVector::from_column_slice(&next));
        robot.update_frames(&state, &mut self.frames)?;
        let half = self.env.geometry().config().base_half_size;
        Ok(if episodes::self_intersects(&self.frames, half) { q.to_vec() } else { next })
    }

    fn start(&mut self, episode: &Episode) -> Result<()> {
        let source = self.env.source_mut();
        source.state = episode.state();
        source.obstacles = episode.obstacles.iter().map(|o| Vec2::new(o[0], o[1])).collect();
        let mut obs = std::mem::take(&mut self.obs);
        let result = self.env.reset(0, &mut obs);
        self.obs = obs;
        result?;
        scale_into(&self.obs, &self.scale, &mut self.obs_f);
        Ok(())
    }

    /// Runs one training episode: explore, store, learn. Returns `(return, success)`.
    fn train_episode(&mut self, episode: &Episode) -> Result<(Real, bool)> {
        self.start(episode)?;
        self.pending.clear();
        self.explore_left = 0;
        let warmup = self.config.sac.warmup_steps as u64;
        let (epsilon, hold) = (self.config.sac.exploration_epsilon, self.config.sac.exploration_hold);
        let mut total = 0.0;
        loop {
            if self.explore_left > 0 {
                // An exploration step's action, held (only drawn after the warm-up): `self.action` still has it.
                self.explore_left -= 1;
            } else if self.progress.env_steps < warmup
                || (epsilon > 0.0 && self.sac.rng_mut().random_range(0.0..1.0) < epsilon)
            {
                let rng: &mut TrainRng = self.sac.rng_mut();
                for a in &mut self.action {
                    *a = rng.random_range(-1.0f32..1.0);
                }
                if hold > 1 && self.progress.env_steps >= warmup {
                    self.explore_left = exploration_duration(rng.random_range(0.0..1.0), hold) - 1;
                }
            } else {
                self.sac.act(&self.obs_f, false, &mut self.action)?;
            }
            let guided = self.config.guided() && self.progress.env_steps >= warmup;
            if guided && self.sac.rng_mut().random_range(0.0..1.0) < self.config.guide_fraction {
                self.ask_guide()?;
            }
            for (d, s) in self.action_f64.iter_mut().zip(&self.action) {
                *d = Real::from(*s);
            }
            let t = self.env.step(&self.action_f64, &mut self.next_obs)?;
            scale_into(&self.next_obs, &self.scale, &mut self.next_obs_f);
            let step = (self.obs_f.as_slice(), self.action.as_slice(), t.reward);
            self.pending.store(step, &self.next_obs_f, (t.terminated, t.truncated), &mut self.buffer)?;
            self.progress.env_steps += 1;
            // Returns are Eq. (14)'s: the shaping term is the learner's, not the task's.
            total += t.reward - t.info.shaping;
            if self.progress.env_steps >= warmup && self.buffer.len() >= self.config.sac.batch_size {
                for _ in 0..self.config.sac.gradient_steps {
                    let stats = if guided {
                        self.sac.update_guided(&self.buffer, &self.guide_buffer)?
                    } else {
                        self.sac.update(&self.buffer)?
                    };
                    self.progress.gradient_steps += 1;
                    self.progress.epoch_sums[0] += f64::from(stats.critic_loss);
                    self.progress.epoch_sums[1] += f64::from(stats.actor_loss);
                    self.progress.epoch_sums[2] += 1.0;
                }
            }
            std::mem::swap(&mut self.obs_f, &mut self.next_obs_f);
            if t.terminated || t.truncated {
                return Ok((total, t.info.success));
            }
        }
    }

    /// Asks the guide about the actor's deterministic action in the current state and stores the state
    /// with the guide's action where it replaces it ([`TrainConfig::guide_fraction`]).
    fn ask_guide(&mut self) -> Result<()> {
        let Some(guide) = self.guide.as_mut() else {
            return Err(Error::InvalidConfig {
                message: "guide_fraction is set but no guide is attached (cargo xtask train attaches the oracle's)"
                    .into(),
            });
        };
        self.sac.act(&self.obs_f, true, &mut self.guide_label)?;
        self.progress.guide_queries += 1;
        if guide.relabel(&self.env.simulator().observation(), &mut self.guide_label)? {
            self.progress.guide_corrections += 1;
            self.guide_buffer.push(&self.obs_f, &self.guide_label)?;
        }
        Ok(())
    }

    /// A stall state to start training episode `index` of `epoch` from, with probability
    /// [`TrainConfig::restart_fraction`] while there is one (drawn from a generator of its own, so that
    /// runs without restarts draw nothing and a resumed run draws the same).
    fn restart(&self, epoch: usize, index: usize) -> Option<Episode> {
        let pool = &self.progress.restarts;
        if self.config.restart_fraction <= 0.0 || pool.is_empty() {
            return None;
        }
        let mut rng = StdRng::seed_from_u64(derive_seed(self.config.seed, Purpose::Restart, epoch, index));
        (rng.random_range(0.0..1.0) < self.config.restart_fraction)
            .then(|| pool[rng.random_range(0..pool.len())].clone())
    }

    /// Runs one deterministic episode of the current actor, without shaping (its rewards teach nothing).
    /// Returns `(return, success, truncated)`.
    fn test_episode(&mut self, episode: &Episode) -> Result<(Real, bool, bool)> {
        self.env.set_shaping(false);
        let result = self.unshaped_test_episode(episode);
        self.env.set_shaping(true);
        result
    }

    fn unshaped_test_episode(&mut self, episode: &Episode) -> Result<(Real, bool, bool)> {
        self.start(episode)?;
        let mut total = 0.0;
        loop {
            self.sac.act(&self.obs_f, true, &mut self.action)?;
            for (d, s) in self.action_f64.iter_mut().zip(&self.action) {
                *d = Real::from(*s);
            }
            let t = self.env.step(&self.action_f64, &mut self.obs)?;
            scale_into(&self.obs, &self.scale, &mut self.obs_f);
            total += t.reward - t.info.shaping;
            if t.terminated || t.truncated {
                return Ok((total, t.info.success, t.truncated));
            }
        }
    }

    /// The success rate of the current actor on `episodes`.
    ///
    /// # Errors
    /// The environment's errors.
    pub fn success_rate(&mut self, episodes: &[Episode]) -> Result<Real> {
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
    pub fn run_epoch(&mut self, mut oracle: Option<&mut dyn CeilingOracle>, stop: &AtomicBool) -> Result<EpochOutcome> {
        let started = Instant::now();
        let epoch = self.progress.epochs_done + 1;
        self.sac.set_learning_rate(self.config.sac.learning_rate_at(epoch, self.config.epochs))?;
        while self.progress.episode_in_epoch < self.config.episodes_per_epoch {
            if stop.load(Ordering::Relaxed) {
                self.progress.wall_s += started.elapsed().as_secs_f64();
                return Ok(EpochOutcome::Interrupted);
            }
            let index = self.progress.episode_in_epoch;
            let q_m0 = self.progress.q_m0.clone();
            let restart = self.restart(epoch, index);
            let restarted = restart.is_some();
            let episode = match restart {
                Some(e) => e,
                None => self.draw(derive_seed(self.config.seed, Purpose::Train, epoch, index), &q_m0)?,
            };
            let (ret, success) = self.train_episode(&episode)?;
            self.progress.epoch_sums[3] += ret;
            self.progress.epoch_sums[4] += f64::from(u8::from(success));
            // Only the curriculum's own episodes move its start configuration.
            if self.config.strategy == Strategy::Curriculum && !restarted && ret > self.config.return_threshold {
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
        let mut stalls = Vec::new();
        for e in &tests {
            let (r, s, truncated) = self.test_episode(e)?;
            returns.push(r);
            successes += usize::from(s);
            if truncated && self.config.restart_fraction > 0.0 {
                let state = self.env.simulator().state();
                let b = state.base;
                stalls.push(Episode {
                    base: [b.x, b.y, b.z],
                    q: state.q.iter().copied().collect(),
                    obstacles: e.obstacles.clone(),
                });
            }
        }
        let robot = self.robot().clone();
        for stall in stalls {
            let feasible = match oracle.as_deref_mut() {
                Some(o) => o.feasible(&robot, std::slice::from_ref(&stall))? == 1,
                None => true,
            };
            if feasible {
                if self.progress.restarts.len() >= self.config.restart_pool {
                    self.progress.restarts.remove(0);
                }
                self.progress.restarts.push(stall);
            }
        }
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
                self.best_actor = Some(self.sac.actor().clone());
            }
            if self.progress.free_ceiling.is_none()
                && let Some(o) = oracle
            {
                self.progress.free_ceiling = Some(o.feasible(&robot, &set)? as Real / set.len().max(1) as Real);
            }
            free_ceiling = self.progress.free_ceiling;
        }

        let sums = self.progress.epoch_sums;
        let n_tests = returns.len().max(1) as Real;
        let per_update = |s: f64| if sums[2] > 0.0 { s / sums[2] } else { 0.0 };
        self.progress.wall_s += started.elapsed().as_secs_f64();
        let row = EpochRow {
            epoch,
            env_steps: self.progress.env_steps,
            gradient_steps: self.progress.gradient_steps,
            train_return_mean: sums[3] / self.config.episodes_per_epoch as Real,
            train_success: sums[4] / self.config.episodes_per_epoch as Real,
            test_return_mean: returns.iter().sum::<Real>() / n_tests,
            test_return_min: returns.iter().copied().fold(Real::INFINITY, Real::min),
            test_return_max: returns.iter().copied().fold(Real::NEG_INFINITY, Real::max),
            test_success: successes as Real / n_tests,
            test_ceiling,
            alpha: Real::from(self.sac.alpha()),
            critic_loss: per_update(sums[0]),
            actor_loss: per_update(sums[1]),
            wall_s: self.progress.wall_s,
            q_m0_deg: self.progress.q_m0.iter().map(|q| q.to_degrees()).collect(),
            free_success,
            free_ceiling,
        };
        self.progress.epochs_done = epoch;
        self.progress.episode_in_epoch = 0;
        self.progress.epoch_sums = [0.0; 5];
        self.rows.push(row.clone());
        Ok(EpochOutcome::Finished(row))
    }

    /// The fixed `free` evaluation set of SPEC section 7.
    ///
    /// # Errors
    /// The generator's errors.
    pub fn free_set(&mut self) -> Result<&EpisodeSet> {
        if self.free_set.is_none() {
            let robot = self.robot().clone();
            let geometry = *self.env.geometry();
            let set = episodes::generate(
                &robot,
                &geometry,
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
        let mut text = EpochRow::csv_header(self.env.simulator().robot().joints());
        text.push('\n');
        for row in &self.rows {
            text.push_str(&row.csv_line());
            text.push('\n');
        }
        text
    }

    /// Writes `dir/checkpoint.safetensors`, `dir/checkpoint.json` (with the replay buffer and the best
    /// actor: exact resume), the training CSV `dir/train.csv`, the configuration `dir/config.toml`, the
    /// current actor (`dir/actor.safetensors`, `dir/actor.json`) and, once the fixed `free` set has been
    /// evaluated, the actor of [`Trainer::best`] (`dir/best/actor.*`), each file atomically; at the end
    /// of an epoch that [`TrainConfig::snapshot_every`] divides, also that epoch's actor in
    /// [`Trainer::snapshot_dir`].
    ///
    /// # Errors
    /// [`Error::Io`].
    pub fn save(&self, dir: &Path, revision: &str) -> Result<()> {
        let create =
            |d: &Path| std::fs::create_dir_all(d).map_err(|source| Error::Io { path: d.to_path_buf(), source });
        if let Some(best) = self.best_model(revision)? {
            let best_dir = dir.join("best");
            create(&best_dir)?;
            best.save(&best_dir)?;
        }
        let model = self.model(revision)?;
        let epoch = self.progress.epochs_done;
        if self.progress.episode_in_epoch == 0 && self.config.snapshot_due(epoch) {
            let snapshot = Self::snapshot_dir(dir, epoch);
            create(&snapshot)?;
            model.save(&snapshot)?;
        }
        Checkpoint::write(self, dir)?;
        write_atomic(&dir.join("train.csv"), self.csv().as_bytes())?;
        let toml = toml::to_string(&self.config).map_err(|e| Error::InvalidConfig { message: e.to_string() })?;
        write_atomic(&dir.join("config.toml"), toml.as_bytes())?;
        model.save(dir)
    }

    /// Where [`Trainer::save`] keeps the actor of `epoch` of the run saved in `dir`
    /// (`dir/snapshots/epochNNNN`).
    pub fn snapshot_dir(dir: &Path, epoch: usize) -> PathBuf {
        dir.join("snapshots").join(format!("epoch{epoch:04}"))
    }

    /// Continues the run saved in `dir`.
    ///
    /// # Errors
    /// [`Error::Io`] for missing files, [`Error::Checkpoint`] for truncated, foreign or mismatched ones.
    pub fn resume(dir: &Path) -> Result<Self> {
        Checkpoint::read(dir)
    }
}

/// `x` folded back into `[lo, hi]` by reflection at the bounds (clamped if it overshoots by more than
/// the width). The curriculum's walk uses it to stay within the joint limits: clipping instead would
/// park `q_m0` exactly at a limit, where the joint cannot move and most obstacles cannot be cleared.
pub fn reflect_into(x: Real, lo: Real, hi: Real) -> Real {
    let folded = if x > hi {
        2.0 * hi - x
    } else if x < lo {
        2.0 * lo - x
    } else {
        x
    };
    folded.clamp(lo, hi)
}

/// Multiplies the raw state by the fixed normalisation, into f32.
fn scale_into(raw: &[Real], scale: &[f32], out: &mut [f32]) {
    for ((o, r), s) in out.iter_mut().zip(raw).zip(scale) {
        *o = (*r as f32) * s;
    }
}

/// The JSON half of a checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CheckpointJson {
    format: String,
    version: u32,
    /// Matches the safetensors header's `token`: the two files belong together.
    token: String,
    config: TrainConfig,
    progress: Progress,
    rows: Vec<EpochRow>,
    obs_dim: usize,
    act_dim: usize,
    /// The fixed input normalisation the learner saw (checked on resume).
    #[serde(default)]
    observation_scale: Vec<f32>,
    log_alpha: f32,
    adam_steps: [u64; 4],
    rng: TrainRng,
    updates: u64,
    buffer_len: usize,
    buffer_cursor: usize,
    /// The [`GuideBuffer`]'s length and cursor (0 without guidance).
    #[serde(default)]
    guide_len: usize,
    #[serde(default)]
    guide_cursor: usize,
}

/// The checkpoint files of a training run.
pub struct Checkpoint;

impl Checkpoint {
    /// `format` of `checkpoint.json`.
    pub const FORMAT: &'static str = "spacebot-checkpoint";

    /// The two files in `dir`.
    pub fn files(dir: &Path) -> (PathBuf, PathBuf) {
        (dir.join("checkpoint.safetensors"), dir.join("checkpoint.json"))
    }

    fn write(trainer: &Trainer, dir: &Path) -> Result<()> {
        let (tensors, json) = Self::files(dir);
        let state = trainer.sac.state();
        let p = &trainer.progress;
        let token = format!("{}-{}-{}-{}", p.epochs_done, p.episode_in_epoch, p.env_steps, state.updates);
        let mut w = TensorWriter::new();
        let nets = [
            ("actor", &state.actor),
            ("critic1", &state.critics[0]),
            ("critic2", &state.critics[1]),
            ("target1", &state.targets[0]),
            ("target2", &state.targets[1]),
        ];
        for (name, net) in nets {
            w.add(name, &[net.params().len()], net.params());
        }
        if let Some(best) = &trainer.best_actor {
            w.add("best_actor", &[best.params().len()], best.params());
        }
        for (k, adam) in state.adam.iter().enumerate() {
            w.add(format!("adam{k}.m"), &[adam.m.len()], &adam.m);
            w.add(format!("adam{k}.v"), &[adam.v.len()], &adam.v);
        }
        let (od, ad) = trainer.buffer.dims();
        let cap = trainer.buffer.capacity();
        let shapes = [[cap, od], [cap, ad], [cap, 1], [cap, od], [cap, 1]];
        for ((name, column), shape) in
            ["buffer.obs", "buffer.act", "buffer.reward", "buffer.next_obs", "buffer.terminated"]
                .into_iter()
                .zip(trainer.buffer.columns())
                .zip(shapes)
        {
            w.add(name, &shape, column);
        }
        let slots = trainer.guide_buffer.capacity();
        if slots > 0 {
            let [obs, label] = trainer.guide_buffer.columns();
            w.add("guide.obs", &[slots, od], obs);
            w.add("guide.label", &[slots, ad], label);
        }
        w.meta("format", Self::FORMAT);
        w.meta("token", token.clone());
        let body = CheckpointJson {
            format: Self::FORMAT.into(),
            version: 1,
            token,
            config: trainer.config.clone(),
            progress: trainer.progress.clone(),
            rows: trainer.rows.clone(),
            obs_dim: od,
            act_dim: ad,
            observation_scale: trainer.scale.clone(),
            log_alpha: state.log_alpha,
            adam_steps: [state.adam[0].t, state.adam[1].t, state.adam[2].t, state.adam[3].t],
            rng: state.rng.clone(),
            updates: state.updates,
            buffer_len: trainer.buffer.len(),
            buffer_cursor: trainer.buffer.cursor(),
            guide_len: trainer.guide_buffer.len(),
            guide_cursor: trainer.guide_buffer.cursor(),
        };
        let text = serde_json::to_string(&body).map_err(|e| Error::Checkpoint { message: e.to_string() })?;
        w.write(&tensors)?;
        write_atomic(&json, text.as_bytes())
    }

    fn read(dir: &Path) -> Result<Trainer> {
        let (tensors, json) = Self::files(dir);
        let bad = |message: String| Error::Checkpoint { message };
        let text = crate::io::read(&json)?;
        let body: CheckpointJson = serde_json::from_slice(&text)
            .map_err(|e| bad(format!("{} is not a spacebot checkpoint: {e}", json.display())))?;
        if body.format != Self::FORMAT || body.version != 1 {
            return Err(bad(format!("{}: format {:?} version {}", json.display(), body.format, body.version)));
        }
        let file = TensorFile::open(&tensors)?;
        if file.meta("token")? != body.token {
            return Err(bad(format!(
                "{} and {} are from different moments of the run",
                tensors.display(),
                json.display()
            )));
        }
        let config = body.config;
        config.validate()?;
        let (od, ad, h) = (body.obs_dim, body.act_dim, config.sac.hidden);
        let actor_shape = MlpShape { input: od, hidden: h, output: 2 * ad };
        let q_shape = MlpShape { input: od + ad, hidden: h, output: 1 };
        let net = |name: &str, shape: MlpShape| -> Result<Mlp> {
            Mlp::from_params(shape, file.get(name, &[shape.len()])?)
                .map_err(|e| bad(format!("{}: {name}: {e}", tensors.display())))
        };
        let lens = [actor_shape.len(), q_shape.len(), q_shape.len(), 1];
        let mut adam = Vec::with_capacity(4);
        for (k, len) in lens.into_iter().enumerate() {
            adam.push(Adam {
                t: body.adam_steps[k],
                m: file.get(&format!("adam{k}.m"), &[len])?,
                v: file.get(&format!("adam{k}.v"), &[len])?,
            });
        }
        let adam: [Adam; 4] = adam.try_into().map_err(|_| bad("optimiser count".into()))?;
        let state = SacState {
            actor: net("actor", actor_shape)?,
            critics: [net("critic1", q_shape)?, net("critic2", q_shape)?],
            targets: [net("target1", q_shape)?, net("target2", q_shape)?],
            log_alpha: body.log_alpha,
            adam,
            rng: body.rng,
            updates: body.updates,
        };
        let cap = config.sac.buffer_size;
        let columns = [
            file.get("buffer.obs", &[cap, od])?,
            file.get("buffer.act", &[cap, ad])?,
            file.get("buffer.reward", &[cap, 1])?,
            file.get("buffer.next_obs", &[cap, od])?,
            file.get("buffer.terminated", &[cap, 1])?,
        ];
        let buffer = ReplayBuffer::from_columns(od, ad, cap, body.buffer_len, body.buffer_cursor, columns)?;
        let env = Trainer::environment(&config)?;
        if env.observation_len() != od || env.action_len() != ad {
            return Err(bad(format!("{}: the checkpoint is for another robot", json.display())));
        }
        let sac = Sac::from_state(od, ad, config.sac.clone(), state)?;
        let best_actor = match body.progress.best_free {
            Some(_) => Some(net("best_actor", actor_shape)?),
            None => None,
        };
        let slots = config.guide_slots();
        let guide_buffer = if slots > 0 {
            let columns = [file.get("guide.obs", &[slots, od])?, file.get("guide.label", &[slots, ad])?];
            GuideBuffer::from_columns((od, ad, slots), body.guide_len, body.guide_cursor, columns)?
        } else {
            GuideBuffer::new(od, ad, 0)
        };
        let mut trainer = Trainer::assemble(config, env, sac, buffer, body.progress, body.rows)?;
        trainer.best_actor = best_actor;
        trainer.guide_buffer = guide_buffer;
        if !body.observation_scale.is_empty() && body.observation_scale != trainer.scale {
            return Err(bad(format!(
                "{}: the checkpoint was trained with another input normalisation",
                json.display()
            )));
        }
        Ok(trainer)
    }
}

#[cfg(test)]
mod tests {
    use super::reflect_into;

    #[test]
    fn reflection_folds_overshoot_back_inside() {
        assert_eq!(reflect_into(0.5, 0.0, 1.0), 0.5);
        assert!((reflect_into(1.2, 0.0, 1.0) - 0.8).abs() < 1e-15);
        assert!((reflect_into(-0.3, 0.0, 1.0) - 0.3).abs() < 1e-15);
        assert_eq!(reflect_into(5.0, 0.0, 1.0), 0.0);
        // A walk from the limit leaves it: never parked at the bound.
        let mut x = 1.0;
        let mut at_bound = 0;
        for k in 0..1000 {
            x = reflect_into(x + 0.2 * ((k as f64 * 0.7).sin()), 0.0, 1.0);
            at_bound += usize::from(x == 0.0 || x == 1.0);
        }
        assert!(at_bound < 5, "{at_bound} steps at a bound");
    }
}
