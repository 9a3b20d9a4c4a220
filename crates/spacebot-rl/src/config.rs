//! The settings of a training run, `config.toml`, version 2: the schedule and the interface at the top
//! level, then one table per part of the trainer that uses them: `[reward]` (the environment),
//! `[sac]` (the learner), `[explore]` (the behaviour policy) and `[guide]` (the oracle's guidance).
//!
//! Version 1 files (no `version` key; every model committed before issue 20) are migrated on load:
//! their keys move to the tables above, and a key of an option that was removed is accepted only at its
//! no-op value. Any other value is an error naming the key and the revision that still had the option.

use std::path::Path;

use serde::{Deserialize, Serialize};
use spacebot_dyn::math::Real;
use spacebot_planner::{ActionKind, StateKind};

use crate::env::RewardConfig;
use crate::error::{Error, Result};
pub use crate::learner::LearnerKind;
use crate::learner::SacConfig;

/// The version [`TrainConfig`] writes.
pub const CONFIG_VERSION: u32 = 2;

/// Most epochs of a run, and most episodes of an epoch.
pub const MAX_EPOCHS: usize = 1_000_000;

/// The last revision that had the options version 2 removed.
pub const REMOVED_AFTER: &str = "5293678";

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

/// The behaviour policy's settings: which action a training step takes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExploreConfig {
    /// Environment steps with uniform actions before the first gradient step.
    pub warmup_steps: usize,
    /// Beyond the paper (0 by default): after the warm-up, the probability with which a training step
    /// takes a uniform action in `[-1, 1]^m` instead of the actor's sample. No random number is drawn at 0.
    pub epsilon: f64,
    /// Beyond the paper (1 by default): the longest run of decisions one exploration step holds its
    /// uniform action for, with `P(k) ~ k^-2` ([`crate::sac::exploration_duration`]; temporally extended
    /// epsilon-greedy, Dabney, Ostrovski and Barreto 2021). With 1 no duration is drawn.
    pub hold: usize,
}

impl Default for ExploreConfig {
    fn default() -> Self {
        Self { warmup_steps: 1000, epsilon: 0.0, hold: 1 }
    }
}

/// The oracle's guidance inside SAC (beyond the paper; off at `fraction = 0`): at a share of the
/// training decisions after the warm-up the guide ([`crate::Trainer::set_guide`]; `cargo xtask train`
/// attaches the feasibility oracle's, `spacebot_bench::OracleRelabel`) may replace the actor's
/// deterministic action; the state and the replacement go into the [`crate::GuideBuffer`], and every
/// actor step regresses towards them (DAgger inside SAC). A method that learns from the oracle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuideConfig {
    /// The share of training decisions at which the guide is asked (no random number is drawn at 0).
    pub fraction: Real,
    /// The most guided states kept (the oldest leaves first).
    pub capacity: usize,
    /// Below this speed (action units) the oracle's correction treats the actor as standing still.
    pub min_speed: Real,
    /// The weight of the regression towards the guided actions in the actor's loss.
    pub weight: f64,
    /// Guided states drawn for each actor step.
    pub batch: usize,
}

impl Default for GuideConfig {
    fn default() -> Self {
        Self { fraction: 0.0, capacity: 20_000, min_speed: 0.25, weight: 10.0, batch: 32 }
    }
}

impl GuideConfig {
    /// Whether guidance is on.
    pub fn on(&self) -> bool {
        self.fraction > 0.0
    }
}

/// Every setting of a training run; the defaults are the paper's schedule (SPEC section 7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// The file format version ([`CONFIG_VERSION`]).
    pub version: u32,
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
    /// Beyond the paper (0 by default): the share of random-init training episodes drawn from the
    /// `moving` distribution (the end-effector on a line, obstacles crossing the arm) instead of `free`,
    /// chosen per episode from its seed. The test episodes and the fixed set stay `free`.
    pub moving_fraction: Real,
    /// Draw each episode's obstacle count uniformly from `1..=obstacles` (from its seed) instead of
    /// always `obstacles` (false by default).
    pub mixed_obstacles: bool,
    /// The tube's radius `delta`, mm (0, the default: the null-space regime): every training, test and
    /// evaluation episode runs in the relaxed regime of SPEC section 11 ([`crate::EnvConfig::delta`]).
    pub tube_mm: Real,
    /// Run every command through the CBF safety filter ([`crate::EnvConfig::filter`]; false by
    /// default).
    pub filter: bool,
    /// The robot's URDF file for a spatial run (its settings from the TOML file beside it); absent,
    /// the default: the planar paper robot. A relative path is read from the working directory.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robot: Option<String>,
    /// Evaluate on the fixed `free` set every this many epochs (0: never).
    pub free_eval_every: usize,
    /// Episodes of the fixed `free` set.
    pub free_eval_episodes: usize,
    /// Seed of the fixed `free` set (the same for both strategies, so their curves compare).
    pub free_eval_seed: u64,
    /// Write a checkpoint every this many epochs (and at the end).
    pub checkpoint_every: usize,
    /// Keep the actor of every this many epochs as `snapshots/epochNNNN/actor.*` beside the checkpoint
    /// (0, none, by default).
    pub snapshot_every: usize,
    /// The state the policy sees: `paper` (Eq. (13), the default), `null-space-rates` or
    /// `null-space-margins`.
    pub state: StateKind,
    /// What an action means: `joint` (Eq. (7), the default) or `null-speed`.
    pub action: ActionKind,
    /// Control periods each action is held for (1, the paper's, by default).
    pub action_repeat: usize,
    /// Which learner trains (`hand-written` by default, or `candle`).
    pub learner: LearnerKind,
    /// The reward (the paper's constants by default).
    pub reward: RewardConfig,
    /// The learner's hyperparameters.
    pub sac: SacConfig,
    /// The behaviour policy.
    pub explore: ExploreConfig,
    /// The oracle's guidance (off by default).
    pub guide: GuideConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            version: CONFIG_VERSION,
            strategy: Strategy::Curriculum,
            seed: 0,
            epochs: 600,
            episodes_per_epoch: 20,
            test_episodes: 20,
            obstacles: 1,
            max_steps: 600,
            return_threshold: -50.0,
            curriculum_step_deg: 15.0,
            moving_fraction: 0.0,
            mixed_obstacles: false,
            tube_mm: 0.0,
            filter: false,
            robot: None,
            free_eval_every: 10,
            free_eval_episodes: 100,
            free_eval_seed: 7,
            checkpoint_every: 10,
            snapshot_every: 0,
            state: StateKind::Paper,
            action: ActionKind::Joint,
            action_repeat: 1,
            learner: LearnerKind::HandWritten,
            reward: RewardConfig::default(),
            sac: SacConfig::default(),
            explore: ExploreConfig::default(),
            guide: GuideConfig::default(),
        }
    }
}

/// Where a version-1 key went in version 2.
const MOVED: [(&str, &str, &str); 8] = [
    ("", "guide_fraction", "guide.fraction"),
    ("", "guide_capacity", "guide.capacity"),
    ("", "guide_min_speed", "guide.min_speed"),
    ("sac", "guide_weight", "guide.weight"),
    ("sac", "guide_batch", "guide.batch"),
    ("sac", "warmup_steps", "explore.warmup_steps"),
    ("sac", "exploration_epsilon", "explore.epsilon"),
    ("sac", "exploration_hold", "explore.hold"),
];

/// A version-1 key of a removed option: its table, its name, what it was, and its no-op value (`None`:
/// every value is a no-op, the key only tuned an option that its switch turned off).
const RETIRED: [(&str, &str, &str, Option<f64>); 7] = [
    ("", "restart_fraction", "restarts from stall states", Some(0.0)),
    ("", "restart_pool", "restarts from stall states", None),
    ("reward", "progress_shaping", "the oracle's potential-based shaping", Some(0.0)),
    ("reward", "shaping_horizon", "the oracle's potential-based shaping", None),
    ("sac", "action_search", "the actor's action search", Some(0.0)),
    ("sac", "action_search_weight", "the actor's action search", None),
    ("sac", "action_search_margin", "the actor's action search", None),
];

/// State kinds a version-1 file may name that version 2 does not have.
const RETIRED_STATES: [&str; 2] = ["null-space-gradients", "null-space-margins-task"];

/// `table` (a version-1 file, `origin` naming it) in version 2's layout.
fn migrate_v1(mut table: toml::Table, origin: &str) -> Result<toml::Table> {
    let bad = |message: String| Error::InvalidConfig { message: format!("{origin}: {message}") };
    for (section, key, what, no_op) in RETIRED {
        let holder =
            if section.is_empty() { Some(&mut table) } else { table.get_mut(section).and_then(|v| v.as_table_mut()) };
        let Some(holder) = holder else { continue };
        let Some(value) = holder.remove(key) else { continue };
        let number = value.as_float().or_else(|| value.as_integer().map(|i| i as f64));
        if let Some(expected) = no_op
            && number != Some(expected)
        {
            let name = if section.is_empty() { key.to_string() } else { format!("{section}.{key}") };
            return Err(bad(format!(
                "`{name}` = {value}: {what} was removed after revision {REMOVED_AFTER} (docs/decisions.md, \"Removed \
                 options\"); a version-1 file may name it only at its no-op value {expected}"
            )));
        }
    }
    if let Some(state) = table.get("state").and_then(|v| v.as_str())
        && RETIRED_STATES.contains(&state)
    {
        return Err(bad(format!(
            "`state` = \"{state}\" was removed after revision {REMOVED_AFTER} (docs/decisions.md, \"Removed options\")"
        )));
    }
    for (section, key, to) in MOVED {
        let holder =
            if section.is_empty() { Some(&mut table) } else { table.get_mut(section).and_then(|v| v.as_table_mut()) };
        let Some(value) = holder.and_then(|h| h.remove(key)) else { continue };
        let (to_section, to_key) = to.split_once('.').expect("a table and a key");
        let target = table.entry(to_section).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let Some(target) = target.as_table_mut() else {
            return Err(bad(format!("`{to_section}` must be a table")));
        };
        target.insert(to_key.into(), value);
    }
    table.insert("version".into(), toml::Value::Integer(i64::from(CONFIG_VERSION)));
    Ok(table)
}

impl TrainConfig {
    /// Reads a TOML file (unknown keys are errors; missing keys take the defaults), migrating a
    /// version-1 file.
    ///
    /// # Errors
    /// [`Error::Io`], or [`Error::InvalidConfig`] naming the file and the key.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::io::read(path)?;
        Self::from_toml(&String::from_utf8_lossy(&text), &path.display().to_string())
    }

    /// Parses TOML text of either version (`origin` names it in errors) and validates the result.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming `origin` and the key.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self> {
        let bad = |message: String| Error::InvalidConfig { message: format!("{origin}: {message}") };
        let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| bad(e.to_string()))?;
        let version = match table.get("version") {
            None => 1,
            Some(v) => v.as_integer().ok_or_else(|| bad(format!("`version` = {v} is not an integer")))?,
        };
        table = match version {
            1 => migrate_v1(table, origin)?,
            2 => table,
            other => return Err(bad(format!("`version` = {other}: this build reads versions 1 and 2"))),
        };
        let config: Self = toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| bad(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// The configuration as TOML (version 2).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] if serialisation fails.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| Error::InvalidConfig { message: e.to_string() })
    }

    /// The strategy, seed and interface in words, as reports name a run: `random-init, seed 0, state
    /// \`paper\`, action \`joint\` held 1 period(s)` (then the tube and the filter, when set).
    pub fn describe(&self) -> String {
        let mut text = format!(
            "{}, seed {}, state `{}`, action `{}` held {} period(s)",
            self.strategy.name(),
            self.seed,
            self.state.name(),
            self.action.name(),
            self.action_repeat
        );
        if self.tube_mm > 0.0 {
            text.push_str(&format!(", tube {} mm", self.tube_mm));
        }
        if self.filter {
            text.push_str(", inside the CBF filter");
        }
        if let Some(robot) = &self.robot {
            text.push_str(&format!(", robot {robot}"));
        }
        text
    }

    /// Whether the run takes the oracle's guidance.
    pub fn guided(&self) -> bool {
        self.guide.on()
    }

    /// The guided states a run keeps: [`GuideConfig::capacity`] with guidance, else 0.
    pub fn guide_slots(&self) -> usize {
        if self.guided() { self.guide.capacity } else { 0 }
    }

    /// Whether the end of `epoch` (from 1) is one whose actor [`TrainConfig::snapshot_every`] keeps.
    pub fn snapshot_due(&self, epoch: usize) -> bool {
        self.snapshot_every > 0 && epoch > 0 && epoch.is_multiple_of(self.snapshot_every)
    }

    /// Checks the domains.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the setting.
    pub fn validate(&self) -> Result<()> {
        let bad = |message: &str| Err(Error::InvalidConfig { message: message.into() });
        if self.version != CONFIG_VERSION {
            return bad("version must be 2 (a version-1 file is migrated by TrainConfig::load)");
        }
        self.sac.validate()?;
        self.reward.validate()?;
        if self.epochs == 0 {
            return bad("epochs must be >= 1");
        }
        let counts = [
            ("epochs", self.epochs, MAX_EPOCHS),
            ("episodes_per_epoch", self.episodes_per_epoch, MAX_EPOCHS),
            ("test_episodes", self.test_episodes, spacebot_planner::MAX_EPISODES),
            ("free_eval_episodes", self.free_eval_episodes, spacebot_planner::MAX_EPISODES),
            ("max_steps", self.max_steps, spacebot_planner::MAX_STEPS),
            ("obstacles", self.obstacles, spacebot_planner::MAX_OBSTACLES),
            ("action_repeat", self.action_repeat, spacebot_planner::MAX_STEPS),
            ("guide.capacity", self.guide.capacity, crate::learner::MAX_BUFFER),
            ("guide.batch", self.guide.batch, crate::learner::MAX_BATCH),
        ];
        for (what, value, max) in counts {
            if value > max {
                return Err(Error::InvalidConfig { message: format!("{what} = {value} is above the maximum {max}") });
            }
        }
        if self.episodes_per_epoch == 0 || self.max_steps == 0 || self.obstacles == 0 || self.action_repeat == 0 {
            return bad("episodes_per_epoch, max_steps, obstacles and action_repeat must be >= 1");
        }
        let g = &self.guide;
        if !(0.0..=1.0).contains(&g.fraction)
            || (g.on() && (g.capacity == 0 || g.batch == 0))
            || !(0.0..=1.0).contains(&g.min_speed)
            || !(g.weight.is_finite() && g.weight >= 0.0)
        {
            return bad("guide.fraction and guide.min_speed must lie in [0, 1], guide.weight be finite and >= 0, and \
                 guide.capacity and guide.batch be >= 1 when guide.fraction is above 0");
        }
        let discrete_action = self.action.is_discrete();
        if discrete_action != (self.learner == LearnerKind::DiscreteSac) {
            return bad(
                "learner = \"discrete-sac\" and a discrete action (\"null-speed-discrete\", \"relaxed-discrete\") \
                 go together",
            );
        }
        if discrete_action && g.on() {
            return bad("the oracle's guidance regresses a continuous action; it does not apply to discrete-sac");
        }
        if !(0.0..=1.0).contains(&self.explore.epsilon) || self.explore.hold == 0 {
            return bad("explore.epsilon must lie in [0, 1] and explore.hold be >= 1");
        }
        spacebot_planner::relaxed::delta_from_mm(self.tube_mm)
            .map_err(|e| Error::InvalidConfig { message: format!("tube_mm: {e}") })?;
        if self.action == spacebot_planner::ActionKind::RelaxedDiscrete && self.tube_mm == 0.0 {
            return bad("action = \"relaxed-discrete\" moves the tube's shift: it needs tube_mm > 0");
        }
        if !(0.0..=1.0).contains(&self.moving_fraction) {
            return bad("moving_fraction must lie in [0, 1]");
        }
        if self.moving_fraction > 0.0 && self.strategy != Strategy::RandomInit {
            return bad("moving_fraction applies to the random-init strategy only");
        }
        if !self.return_threshold.is_finite() || self.curriculum_step_deg.is_nan() || self.curriculum_step_deg < 0.0 {
            return bad("return_threshold must be finite and curriculum_step_deg >= 0");
        }
        Ok(())
    }
}
