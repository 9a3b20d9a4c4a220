//! Distillation of a deployed policy (typically a median ensemble, [`ModelPolicy::from_members`]) into
//! one actor network by DAgger (Ross, Gordon and Bagnell 2011), beyond the paper.
//!
//! The teacher is any model or ensemble directory. Round 0 runs the teacher itself on seeded `free`
//! episodes; every later round runs the current student. At each decision (every `action_repeat`
//! control periods, as the models decide) the state the student would read and the teacher's action
//! there are added to one growing data set, and the student is fitted to all of it: Adam on the mean
//! squared error between the student's deterministic action `tanh(mean)` and the teacher's. So the
//! student learns the teacher's answer on the states its own mistakes lead to, not only on the
//! teacher's.
//!
//! The student has the first member's widths, input normalisation, interface and `phi_max`; it starts
//! from the first member's weights ([`StudentInit::FirstMember`]) or fresh ones. Only the mean outputs
//! are fitted: the log standard deviation outputs are left to drift, so a distilled actor is for
//! deterministic deployment, not for resuming SAC.
//!
//! The episodes of round `r` are `generate(free, episodes_per_round, 1 obstacle, seed)` with
//! `seed = 1_000_000 + 1000 * config.seed + r`, and the validation set uses `+ 999`: disjoint from the
//! evaluation sets of the experiments (seeds 0-2) and the trainer's fixed set (seed 7).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use rand::RngExt;
use serde::{Deserialize, Serialize};
use spacebot_dyn::math::{JointVector, Real, Vec2};
use spacebot_dyn::{FreeFloatingRobot, ParameterSet, RobotDescription};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::episodes::{self, Distribution, Episode};
use spacebot_planner::{NullSpacePolicy, Scenario, Simulator, StateWriter, Termination, scale_into};

use crate::config::LearnerKind;
use crate::error::{Error, Result};
use crate::learner::{Learner, SacState};
use crate::mlp::Mlp;
use crate::model::{ActorModel, EnsembleInfo, ModelInfo, ModelPolicy};
use crate::rng::TrainRng;
use crate::sac::SacConfig;

/// Where the student's weights start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StudentInit {
    /// The first member's weights (a single model's own): the student starts as one of the teacher's
    /// actors.
    FirstMember,
    /// PyTorch's default initialisation, drawn from the run's seed.
    Random,
}

/// Every setting of a distillation run (TOML: `cargo xtask distil --config FILE`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DistilConfig {
    /// Seed of the episodes, the minibatches and a random initialisation.
    pub seed: u64,
    /// Rounds driven by the student after round 0 (driven by the teacher).
    pub rounds: usize,
    /// Episodes run in each round.
    pub episodes_per_round: usize,
    /// Adam steps on the aggregated data after each round.
    pub gradient_steps: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Where the student starts.
    pub init: StudentInit,
    /// Episodes of the validation set on which each round's student (and once the teacher) is run.
    pub validation_episodes: usize,
    /// Control periods per episode (the experiments' 600).
    pub max_steps: usize,
    /// Which learner fits the student (`hand-written`, or `candle` with the feature).
    pub learner: LearnerKind,
}

impl Default for DistilConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            rounds: 8,
            episodes_per_round: 250,
            gradient_steps: 3000,
            batch_size: 256,
            learning_rate: 3e-4,
            init: StudentInit::FirstMember,
            validation_episodes: 200,
            max_steps: 600,
            learner: LearnerKind::HandWritten,
        }
    }
}

impl DistilConfig {
    /// Reads a TOML file (absent keys take the defaults) and validates it.
    ///
    /// # Errors
    /// [`Error::Io`] for an unreadable file, [`Error::InvalidConfig`] naming the file for bad TOML or
    /// an unknown key, and [`DistilConfig::validate`]'s errors.
    pub fn load(path: &Path) -> Result<Self> {
        let config: Self = crate::io::read_toml(path)?;
        config.validate()?;
        Ok(config)
    }

    /// The settings as TOML.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] if serialisation fails.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| Error::InvalidConfig { message: e.to_string() })
    }

    /// Checks the domains.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first setting out of its domain.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str| Err(Error::InvalidConfig { message: format!("distil: {what}") });
        if self.episodes_per_round == 0 {
            return bad("episodes_per_round must be >= 1");
        }
        if self.batch_size == 0 {
            return bad("batch_size must be >= 1");
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad("learning_rate must be finite and > 0");
        }
        if self.max_steps == 0 {
            return bad("max_steps must be >= 1");
        }
        if self.episodes_per_round > spacebot_planner::MAX_EPISODES
            || self.batch_size > crate::sac::MAX_BATCH
            || self.max_steps > spacebot_planner::MAX_STEPS
        {
            return bad(&format!(
                "episodes_per_round, batch_size and max_steps must be at most {}, {} and {}",
                spacebot_planner::MAX_EPISODES,
                crate::sac::MAX_BATCH,
                spacebot_planner::MAX_STEPS
            ));
        }
        if self.rounds > 999 {
            return bad("rounds must be at most 999 (the episode seeds of a run stay apart)");
        }
        Ok(())
    }

    /// The seed of the episodes of `round` (`round = 999`: the validation set).
    pub fn episode_seed(&self, round: usize) -> u64 {
        1_000_000 + 1000 * self.seed + round as u64
    }
}

/// One round of a distillation run: one row of `distil.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoundRow {
    /// 0 for the teacher's round, then 1..=rounds.
    pub round: usize,
    /// Whether the teacher drove the round's episodes.
    pub teacher_drove: bool,
    /// Decisions added this round.
    pub added: usize,
    /// Decisions in the aggregated data set.
    pub samples: usize,
    /// Mean squared action error over the last 100 minibatches of the round's fit.
    pub loss: f32,
    /// Success of the student after the fit on the validation set.
    pub validation_success: Real,
    /// Success of the teacher on the validation set.
    pub teacher_success: Real,
    /// Seconds since the run began.
    pub wall_s: f64,
}

impl RoundRow {
    /// The CSV header of [`RoundRow::csv_line`].
    pub const CSV_HEADER: &str = "round,driver,added,samples,loss,validation_success,teacher_validation_success,wall_s";

    /// The row as CSV.
    pub fn csv_line(&self) -> String {
        format!(
            "{},{},{},{},{:.6e},{:.4},{:.4},{:.1}",
            self.round,
            if self.teacher_drove { "teacher" } else { "student" },
            self.added,
            self.samples,
            self.loss,
            self.validation_success,
            self.teacher_success,
            self.wall_s
        )
    }
}

/// The result of [`distil`]: the student and one row per round.
#[derive(Debug, Clone)]
pub struct Distilled {
    /// The student after the last round.
    pub model: ActorModel,
    /// One row per round, round 0 first.
    pub rows: Vec<RoundRow>,
}

impl Distilled {
    /// The rows as `distil.csv`.
    pub fn csv(&self) -> String {
        let mut text = String::from(RoundRow::CSV_HEADER);
        text.push('\n');
        for row in &self.rows {
            text.push_str(&row.csv_line());
            text.push('\n');
        }
        text
    }
}

/// The teacher's members: the model in `dir`, or every member of the ensemble there.
///
/// # Errors
/// As [`ActorModel::load`] and [`EnsembleInfo::load_members`].
pub fn load_members(dir: &Path) -> Result<Vec<ActorModel>> {
    if EnsembleInfo::is_ensemble(dir) {
        EnsembleInfo::load(dir)?.load_members(dir)
    } else {
        Ok(vec![ActorModel::load(dir)?])
    }
}

/// The pairs the student is fitted to: scaled states and the teacher's actions.
#[derive(Debug, Default)]
struct Data {
    x: Vec<f32>,
    y: Vec<f32>,
    obs_dim: usize,
    act_dim: usize,
}

impl Data {
    fn len(&self) -> usize {
        self.y.len() / self.act_dim.max(1)
    }
}

/// The closed loop the rounds and the validation run: the paper robot holding its end-effector while a
/// policy moves it along the self-motion curve, ended by a collision, success, or the step budget.
struct Rollouts {
    description: RobotDescription,
    robot: FreeFloatingRobot,
    geometry: RobotGeometry,
    /// Built at the first episode.
    sim: Option<Simulator>,
    writer: StateWriter,
    raw: Vec<Real>,
    label: Vec<f32>,
    phi: JointVector,
    scale: Vec<f32>,
    repeat: usize,
    max_steps: usize,
}

impl Rollouts {
    fn new(info: &ModelInfo, max_steps: usize) -> Result<Self> {
        let description = ParameterSet::Paper.description();
        let robot = FreeFloatingRobot::new(description.clone())?;
        let geometry = RobotGeometry::new(GeometryConfig::default())?;
        let interface = info.interface();
        Ok(Self {
            description,
            robot,
            geometry,
            sim: None,
            writer: interface.writer(),
            raw: vec![0.0; info.obs_dim],
            label: vec![0.0; info.act_dim],
            phi: JointVector::zeros(interface.joints),
            scale: info.observation_scale.clone(),
            repeat: interface.action_repeat,
            max_steps,
        })
    }

    fn episodes(&self, count: usize, seed: u64) -> Result<Vec<Episode>> {
        Ok(episodes::generate(&self.robot, &self.geometry, Distribution::Free, count, 1, seed)?.episodes)
    }

    /// Runs `driver` on `episode`; with `record`, adds every decision's scaled state and `teacher`'s
    /// action there to `data`. Returns whether the episode ended in success.
    fn run(
        &mut self,
        episode: &Episode,
        driver: &mut ModelPolicy,
        mut record: Option<(&mut ModelPolicy, &mut Data)>,
    ) -> Result<bool> {
        let centres: Vec<Vec2> = episode.obstacles.iter().map(|o| Vec2::new(o[0], o[1])).collect();
        let sim = match &mut self.sim {
            Some(sim) => {
                sim.reset_episode(episode.state(), &centres)?;
                sim
            }
            none => {
                let scenario = Scenario::hold(self.description.clone(), episode.state(), &centres, self.max_steps);
                none.insert(Simulator::new(scenario)?)
            }
        };
        driver.reset();
        let mut period = None;
        loop {
            if let Some(end) = sim.termination(period.as_ref()) {
                return Ok(end == Termination::Clear);
            }
            let observation = sim.observation();
            if let Some((teacher, data)) = record.as_mut()
                && sim.steps() % self.repeat == 0
            {
                self.writer.write(&observation, &mut self.raw)?;
                teacher.action(&self.raw, &mut self.label)?;
                let start = data.x.len();
                data.x.resize(start + self.raw.len(), 0.0);
                scale_into(&self.raw, &self.scale, &mut data.x[start..]);
                data.y.extend_from_slice(&self.label);
            }
            driver.act(&observation, &mut self.phi)?;
            period = Some(sim.advance(&self.phi)?);
        }
    }

    /// The fraction of `episodes` on which `policy` succeeds.
    fn success(&mut self, episodes: &[Episode], policy: &mut ModelPolicy) -> Result<Real> {
        let mut wins = 0usize;
        for e in episodes {
            wins += usize::from(self.run(e, policy, None)?);
        }
        Ok(wins as Real / episodes.len().max(1) as Real)
    }
}

/// Fits the student's actor to `data` with `steps` imitation steps ([`Learner::imitate`]) on uniform
/// minibatches; the mean loss of the last 100.
fn fit(student: &mut dyn Learner, data: &Data, config: &DistilConfig, rng: &mut TrainRng) -> Result<f32> {
    let (od, ad) = (data.obs_dim, data.act_dim);
    let rows = config.batch_size;
    let (mut bx, mut by) = (vec![0.0; rows * od], vec![0.0; rows * ad]);
    let mut recent = std::collections::VecDeque::with_capacity(100);
    for _ in 0..config.gradient_steps {
        for r in 0..rows {
            let i = rng.random_range(0..data.len());
            bx[r * od..(r + 1) * od].copy_from_slice(&data.x[i * od..(i + 1) * od]);
            by[r * ad..(r + 1) * ad].copy_from_slice(&data.y[i * ad..(i + 1) * ad]);
        }
        let loss = student.imitate(&bx, &by, config.learning_rate)?;
        if recent.len() == 100 {
            recent.pop_front();
        }
        recent.push_back(loss);
    }
    Ok(if recent.is_empty() { f32::NAN } else { recent.iter().sum::<f32>() / recent.len() as f32 })
}

/// Distils the policy in `teacher_dir` (a model or an ensemble) into one actor by DAgger (see the
/// module documentation), calling `on_round` after each round. `provenance` goes into the student's
/// `actor.json` together with the teacher's path and the run's settings.
///
/// # Errors
/// [`DistilConfig::validate`]'s errors; the teacher's loading errors; numerical errors of the
/// simulation below.
pub fn distil(
    teacher_dir: &Path,
    config: &DistilConfig,
    mut provenance: BTreeMap<String, String>,
    mut on_round: impl FnMut(&RoundRow),
) -> Result<Distilled> {
    config.validate()?;
    let start = Instant::now();
    let members = load_members(teacher_dir)?;
    let mut teacher = ModelPolicy::from_members(&members, format!("model:{}", teacher_dir.display()))?;
    let first = &members[0];
    let info = first.info().clone();
    if info.action.is_discrete() {
        return Err(Error::InvalidConfig {
            message: format!(
                "{}: the student regresses a continuous action; a discrete actor's decisions are not distilled",
                teacher_dir.display()
            ),
        });
    }
    let mut rng = TrainRng::seed_from_u64(config.seed);
    let net = match config.init {
        StudentInit::FirstMember => first.mlp().clone(),
        StudentInit::Random => Mlp::init(first.mlp().shape(), &mut rng),
    };
    // The student is a learner whose actor starts at `net` (its critics are drawn and never used).
    let sac = SacConfig { hidden: info.hidden, ..SacConfig::default() };
    let state = SacState { actor: net, ..SacState::initial(info.obs_dim, info.act_dim, &sac, config.seed) };
    let mut learner = crate::backend::build(config.learner, info.obs_dim, info.act_dim, sac, state)?;
    let mut rollouts = Rollouts::new(&info, config.max_steps)?;
    let validation = rollouts.episodes(config.validation_episodes, config.episode_seed(999))?;
    let teacher_success = rollouts.success(&validation, &mut teacher)?;
    let mut data = Data { obs_dim: info.obs_dim, act_dim: info.act_dim, ..Data::default() };
    provenance.insert("distilled_from".into(), teacher_dir.display().to_string());
    provenance.insert("teacher_members".into(), members.len().to_string());
    provenance.insert("method".into(), "DAgger on the teacher's deterministic actions (mean squared error)".into());
    provenance.insert("distil_seed".into(), config.seed.to_string());
    provenance.insert("distil_rounds".into(), config.rounds.to_string());
    let student = |net: &Mlp| {
        ActorModel::new(net.clone(), info.interface(), info.observation_scale.clone(), info.phi_max, provenance.clone())
    };
    let mut rows = Vec::with_capacity(config.rounds + 1);
    // In round 0 the teacher drives through `act` (which holds its decisions) and labels through a
    // copy's `action`, so that labelling leaves the driving untouched.
    let mut labeller = teacher.clone();
    for round in 0..=config.rounds {
        let before = data.len();
        let mut driver = ModelPolicy::new(&student(&learner.actor()?)?, "student");
        for episode in rollouts.episodes(config.episodes_per_round, config.episode_seed(round))? {
            if round == 0 {
                rollouts.run(&episode, &mut teacher, Some((&mut labeller, &mut data)))?;
            } else {
                rollouts.run(&episode, &mut driver, Some((&mut teacher, &mut data)))?;
            }
        }
        let loss = if data.len() == 0 { f32::NAN } else { fit(learner.as_mut(), &data, config, &mut rng)? };
        let mut fitted = ModelPolicy::new(&student(&learner.actor()?)?, "student");
        let row = RoundRow {
            round,
            teacher_drove: round == 0,
            added: data.len() - before,
            samples: data.len(),
            loss,
            validation_success: rollouts.success(&validation, &mut fitted)?,
            teacher_success,
            wall_s: start.elapsed().as_secs_f64(),
        };
        on_round(&row);
        rows.push(row);
    }
    Ok(Distilled { model: student(&learner.actor()?)?, rows })
}
