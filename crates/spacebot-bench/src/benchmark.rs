//! The benchmark (`cargo xtask benchmark`): every policy on the same episodes of a family, next to the
//! oracle, with intervals and paired tests.
//!
//! Two families of episode sets (SPEC section 8, docs/decisions.md "Two families of episodes"): set `k`
//! of a family is SPEC's generator at seed `base + k`, 500 episodes each. The development family (base
//! 0, seeds 0-99; E4 is its set 0) serves every choice of formulation, constant, rule or ensemble; the
//! test family (base 1,000,000) gives final figures only, and each evaluation of it is logged in
//! docs/journal with its purpose.
//!
//! Per policy: the success rate and the share of the oracle's ceiling, each with a Wilson 95%
//! interval, the outcome counts, and the median and 99th-percentile decision latency from a pass on one
//! thread. Between policies: the exact McNemar test on per-episode success, Holm-corrected over the
//! comparisons made, with the paired difference and its Agresti-Min interval. Over training runs of one
//! formulation: each run's share of the ceiling, their mean with a t-interval, and from 10 runs a
//! bootstrap that resamples runs, then episodes. Episodes run on several threads; no figure but the
//! latencies depends on the thread count.

use serde::Serialize;
use spacebot_dyn::RobotDescription;
use spacebot_dyn::math::Real;
use spacebot_planner::episodes::{Distribution, EpisodeSet, Rejections};
use spacebot_planner::kind::{Planar, RobotKind};
use spacebot_planner::{NullSpacePolicy, median};

use crate::error::{Error, Result};
use crate::evaluate::{Evaluation, evaluate_parallel_in, feasibility_threads};
use crate::perturb::PerturbConfig;
use crate::policies::{self, BenchKind};
use crate::stats::{self, Interval, Z95};

/// How far below `d_s` E5's goal lets a clearance go, m.
pub const CLEARANCE_MARGIN: Real = 0.002;

/// A family of episode sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Family {
    /// Base seed 0, seeds 0-99: for every choice.
    Development,
    /// Base seed 1,000,000: for final figures only.
    Test,
}

impl Family {
    /// The development family's base seed.
    pub const DEVELOPMENT_BASE: u64 = 0;
    /// The test family's base seed.
    pub const TEST_BASE: u64 = 1_000_000;
    /// The development family's sets: seeds 0-99.
    pub const DEVELOPMENT_SETS: usize = 100;
    /// Episodes in one set.
    pub const SET_EPISODES: usize = 500;

    /// `dev` or `test`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Development => "dev",
            Self::Test => "test",
        }
    }

    /// The family of a name (`dev`, `development`, `test`).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the known families.
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "dev" | "development" => Ok(Self::Development),
            "test" => Ok(Self::Test),
            other => Err(Error::InvalidConfig { message: format!("unknown family `{other}` (dev or test)") }),
        }
    }

    /// The base seed.
    pub fn base(self) -> u64 {
        match self {
            Self::Development => Self::DEVELOPMENT_BASE,
            Self::Test => Self::TEST_BASE,
        }
    }

    /// The seed of set `k`.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a development set beyond seed 99 (it would overlap nothing, but the
    /// rule keeps the development family finite and named).
    pub fn seed(self, set: usize) -> Result<u64> {
        if self == Self::Development && set >= Self::DEVELOPMENT_SETS {
            return Err(Error::InvalidConfig {
                message: format!(
                    "the development family has sets 0-{} (seeds 0-99), not {set}",
                    Self::DEVELOPMENT_SETS - 1
                ),
            });
        }
        Ok(self.base() + set as u64)
    }
}

/// Settings of a benchmark.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchmarkConfig {
    /// `free` or `near-start`.
    pub distribution: Distribution,
    /// The family.
    pub family: Family,
    /// Sets `0..sets` of the family.
    pub sets: usize,
    /// Episodes per set (500 in the family's definition; fewer only for quick checks).
    pub episodes_per_set: usize,
    /// Obstacles per episode.
    pub obstacles: usize,
    /// Control steps per episode.
    pub steps: usize,
    /// Threads for episodes and verdicts.
    pub threads: usize,
    /// Episodes of the single-threaded latency pass (the first of set 0).
    pub latency_episodes: usize,
    /// Compare every policy with this one only (otherwise every pair).
    pub baseline: Option<String>,
    /// Bootstrap replicates for 10 runs or more.
    pub bootstrap_resamples: usize,
    /// Seed of the bootstrap.
    pub bootstrap_seed: u64,
    /// Evaluate every group of runs also inside the safety shield (as a group `shield:LABEL`).
    pub shield_runs: bool,
    /// Noise on what every policy measures and a delay of its commands ([`crate::perturb`]).
    pub perturb: Option<PerturbConfig>,
    /// The tube's radius `delta`, m (SPEC section 11; 0: the null-space regime).
    pub delta: Real,
}

impl Default for BenchmarkConfig {
    fn default() -> Self {
        Self {
            distribution: Distribution::Free,
            family: Family::Development,
            sets: 4,
            episodes_per_set: Family::SET_EPISODES,
            obstacles: 1,
            steps: crate::experiments::EPISODE_STEPS,
            threads: crate::parallel::default_threads(),
            latency_episodes: crate::experiments::TIMING_EPISODES,
            baseline: None,
            bootstrap_resamples: 10_000,
            bootstrap_seed: 0,
            shield_runs: false,
            perturb: None,
            delta: 0.0,
        }
    }
}

/// Decision latency from a single-threaded pass.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Latency {
    /// Decisions timed.
    pub decisions: usize,
    /// Mean time per control step, microseconds: the cost of a policy that decides only every few
    /// steps (a held action is nearly free) spread over the steps.
    pub mean_us: Real,
    /// Median time to produce `phi_dot`, microseconds.
    pub median_us: Real,
    /// 99th percentile, microseconds.
    pub p99_us: Real,
    /// Median over episodes of the first decision's time, microseconds (a planner's planning time).
    pub first_median_us: Real,
}

/// One policy's figures in the relaxed regime (SPEC section 11): over all episodes unless said.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RelaxedRow {
    /// Episodes "cleared" (every clearance above `d_s` inside the tube, returned or not).
    pub cleared: usize,
    /// Episodes whose end-effector left the tube.
    pub tube_exits: usize,
    /// Over the successes: the mean of the largest deviation, of the RMS deviation and of the time off
    /// the path (m, m, s), and the mean time to return (s, over those that left the path).
    pub max_deviation_mean: Real,
    /// See `max_deviation_mean`.
    pub rms_deviation_mean: Real,
    /// See `max_deviation_mean`.
    pub time_off_path_mean: Real,
    /// See `max_deviation_mean`.
    pub time_to_return_mean: Option<Real>,
    /// The smallest clearance over all episodes, m.
    pub min_clearance: Real,
    /// A safety filter's periods over all episodes, and those solved only with slacks.
    pub filter_periods: usize,
    /// See `filter_periods`.
    pub slackened_periods: usize,
    /// The episodes with a slackened period.
    pub slackened_episodes: usize,
    /// The largest change of the base's attitude, rad.
    pub attitude_change_max: Real,
    /// Each episode's largest deviation, m, in episode order (for comparisons over shared successes).
    #[serde(skip)]
    pub max_deviation: Vec<Real>,
}

impl RelaxedRow {
    fn of(evaluation: &Evaluation) -> Self {
        let solved: Vec<_> = evaluation.outcomes.iter().filter(|o| o.success).collect();
        let mean = |f: &dyn Fn(&crate::evaluate::EpisodeOutcome) -> Real| {
            if solved.is_empty() { 0.0 } else { solved.iter().map(|o| f(o)).sum::<Real>() / solved.len() as Real }
        };
        let returns: Vec<Real> = solved.iter().filter_map(|o| o.time_to_return).collect();
        let o = &evaluation.outcomes;
        Self {
            cleared: evaluation.cleared,
            tube_exits: evaluation.tube_exits,
            max_deviation_mean: mean(&|o| o.max_deviation),
            rms_deviation_mean: mean(&|o| o.rms_deviation),
            time_off_path_mean: mean(&|o| o.time_off_path),
            time_to_return_mean: (!returns.is_empty()).then(|| returns.iter().sum::<Real>() / returns.len() as Real),
            min_clearance: o.iter().map(|o| o.min_clearance).fold(Real::INFINITY, Real::min),
            filter_periods: evaluation.filter_periods,
            slackened_periods: evaluation.slackened_periods,
            slackened_episodes: o.iter().filter(|o| o.filter.slackened > 0).count(),
            attitude_change_max: o.iter().map(|o| o.attitude_change).fold(0.0, Real::max),
            max_deviation: o.iter().map(|o| o.max_deviation).collect(),
        }
    }
}

/// One policy's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PolicyRow {
    /// The policy's name as given.
    pub policy: String,
    /// Whether it learns from (or is) the oracle; `None` when unknown (a distilled model).
    pub uses_oracle: Option<bool>,
    /// Gradient updates that trained it (summed over an ensemble's members); `None` for a classical
    /// method.
    pub training_updates: Option<u64>,
    /// Episodes.
    pub episodes: usize,
    /// Successes.
    pub successes: usize,
    /// Collisions.
    pub collisions: usize,
    /// Neither within the step budget.
    pub timeouts: usize,
    /// Successes in episodes the oracle calls infeasible.
    pub successes_beyond_oracle: usize,
    /// Feasible episodes it did not solve.
    pub feasible_missed: usize,
    /// Episodes whose smallest clearance stayed at or above `d_s - 2 mm` (E5's goal).
    pub clearance_kept: usize,
    /// Mean time per episode with some clearance below `d_s`, s.
    pub time_below_safe_mean: Real,
    /// Success rate over all episodes with its Wilson interval.
    pub success_rate: Interval,
    /// Successes over the oracle-feasible episodes, with the Wilson interval of the successes among
    /// them.
    pub share_of_ceiling: Interval,
    /// Successes per set, in set order.
    pub set_successes: Vec<usize>,
    /// The relaxed regime's figures (with `delta > 0`).
    pub relaxed: Option<RelaxedRow>,
    /// Latency on one thread.
    pub latency: Latency,
    /// Per-episode success, in episode order (sets concatenated).
    #[serde(skip)]
    pub success: Vec<bool>,
}

/// A paired comparison of two policies on the same episodes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// The first policy.
    pub a: String,
    /// The second policy.
    pub b: String,
    /// Episodes only `a` solved.
    pub only_a: usize,
    /// Episodes only `b` solved.
    pub only_b: usize,
    /// Success rate of `a` minus that of `b`, with the Agresti-Min interval.
    pub difference: Interval,
    /// The exact McNemar p-value.
    pub p: Real,
    /// The p-value after Holm's adjustment over every comparison of the benchmark.
    pub p_holm: Real,
    /// In the relaxed regime: the episodes both solve, and over them each policy's mean largest
    /// deviation from the path, m (`a`, then `b`); `None` in the null-space regime or when they share
    /// no success.
    pub shared_deviation: Option<SharedDeviation>,
}

/// Two policies' mean largest deviation over the episodes both solve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SharedDeviation {
    /// Episodes both solve.
    pub episodes: usize,
    /// `a`'s mean largest deviation over them, m.
    pub a: Real,
    /// `b`'s, m.
    pub b: Real,
}

impl SharedDeviation {
    /// Over the episodes both rows solve; `None` without relaxed figures or without a shared success.
    fn of(a: &PolicyRow, b: &PolicyRow) -> Option<Self> {
        let (ra, rb) = (a.relaxed.as_ref()?, b.relaxed.as_ref()?);
        let both: Vec<usize> = (0..a.success.len()).filter(|&i| a.success[i] && b.success[i]).collect();
        if both.is_empty() {
            return None;
        }
        let mean = |d: &[Real]| both.iter().map(|&i| d[i]).sum::<Real>() / both.len() as Real;
        Some(Self { episodes: both.len(), a: mean(&ra.max_deviation), b: mean(&rb.max_deviation) })
    }

    /// `a`'s mean largest deviation relative to `b`'s, minus one (-0.3: 30% less); `None` when `b`'s is
    /// below 1 um (a method that keeps to its path, where a ratio says nothing).
    pub fn relative_change(&self) -> Option<Real> {
        (self.b >= 1e-6).then(|| self.a / self.b - 1.0)
    }
}

/// One training run of a group.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunFigure {
    /// The model folder.
    pub dir: String,
    /// Successes.
    pub successes: usize,
    /// Collisions.
    pub collisions: usize,
    /// Share of the ceiling.
    pub share_of_ceiling: Real,
    /// Gradient updates that trained it.
    pub training_updates: Option<u64>,
}

/// Several training runs of one formulation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunGroup {
    /// The group's label.
    pub label: String,
    /// Whether its runs learned from the oracle (`None` if unknown or mixed).
    pub uses_oracle: Option<bool>,
    /// Each run.
    pub runs: Vec<RunFigure>,
    /// The mean share of the ceiling over runs with its t-interval (two runs or more).
    pub mean: Interval,
    /// The two-level bootstrap interval (10 runs or more).
    pub bootstrap: Option<Interval>,
    /// Mean collisions per run.
    pub collisions_mean: Real,
    /// Mean gradient updates per run.
    pub training_updates_mean: Option<Real>,
}

/// Everything a benchmark measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchmarkReport {
    /// `free` or `near-start`.
    pub distribution: Distribution,
    /// The family.
    pub family: Family,
    /// The seed of each set.
    pub seeds: Vec<u64>,
    /// Episodes in all.
    pub episodes: usize,
    /// Obstacles per episode.
    pub obstacles: usize,
    /// Episodes the oracle calls feasible.
    pub oracle_feasible: usize,
    /// The ceiling with its Wilson interval.
    pub ceiling: Interval,
    /// What the generator rejected, summed over sets.
    pub rejections: Rejections,
    /// Threads the episodes ran on.
    pub threads: usize,
    /// The perturbation every policy ran behind, if any.
    pub perturbation: Option<String>,
    /// The tube's radius `delta`, m (0: the null-space regime).
    pub delta: Real,
    /// One row per policy, in the order given.
    pub policies: Vec<PolicyRow>,
    /// The paired comparisons.
    pub comparisons: Vec<Comparison>,
    /// The groups of training runs.
    pub runs: Vec<RunGroup>,
}

/// The episodes of sets `0..config.sets` of the family, concatenated, with the seed of each set.
///
/// # Errors
/// [`Error::InvalidConfig`] for no sets or episodes; the generator's errors.
pub fn family_episodes(description: &RobotDescription, config: &BenchmarkConfig) -> Result<(EpisodeSet, Vec<u64>)> {
    family_episodes_for::<Planar>(description, config)
}

/// [`family_episodes`] for a robot of any kind (its geometry from its own settings).
///
/// # Errors
/// As [`family_episodes`].
pub fn family_episodes_for<K: BenchKind>(
    description: &K::Description,
    config: &BenchmarkConfig,
) -> Result<(EpisodeSet<K>, Vec<u64>)> {
    if config.sets == 0 || config.episodes_per_set == 0 {
        return Err(Error::InvalidConfig { message: "a benchmark needs at least one set of one episode".into() });
    }
    let robot = K::robot(description)?;
    let geometry = K::geometry(&robot, &K::geometry_config(description))?;
    let seeds = (0..config.sets).map(|k| config.family.seed(k)).collect::<Result<Vec<_>>>()?;
    let mut all: Option<EpisodeSet<K>> = None;
    for &seed in &seeds {
        let set = K::generate(&robot, &geometry, config.distribution, config.episodes_per_set, config.obstacles, seed)?;
        match &mut all {
            None => all = Some(set),
            Some(all) => {
                all.episodes.extend(set.episodes);
                let (r, s) = (&mut all.rejections, set.rejections);
                r.self_intersection += s.self_intersection;
                r.no_link_within_safe_distance += s.no_link_within_safe_distance;
                r.collision += s.collision;
                r.near_end_effector += s.near_end_effector;
            }
        }
    }
    Ok((all.expect("at least one set"), seeds))
}

/// The decision latency of `policy` over the first `episodes` episodes of `set`, on this thread.
///
/// # Errors
/// Errors of the simulator or the policy.
pub fn latency<K: RobotKind>(
    description: &K::Description,
    set: &EpisodeSet<K>,
    policy: &mut dyn NullSpacePolicy<K>,
    steps: usize,
    episodes: usize,
    delta: Real,
) -> Result<Latency> {
    let mut times = Vec::new();
    let mut firsts = Vec::new();
    let mut runner = crate::evaluate::Runner::in_tube(delta);
    for episode in set.episodes.iter().take(episodes) {
        let sim = runner.simulator(description, episode, steps)?;
        let (outcome, _) = sim.run(policy)?;
        times.extend_from_slice(sim.policy_times());
        if outcome.steps > 0 {
            firsts.push(outcome.policy_time_first);
        }
    }
    let decisions = times.len();
    let mean_us = times.iter().sum::<Real>() / decisions.max(1) as Real * 1e6;
    let median_us = median(&mut times) * 1e6;
    Ok(Latency {
        decisions,
        mean_us,
        median_us,
        p99_us: stats::quantile(&mut times, 0.99) * 1e6,
        first_median_us: median(&mut firsts) * 1e6,
    })
}

fn row(
    name: &str,
    evaluation: &Evaluation,
    (sets, per_set): (usize, usize),
    safe: Real,
    latency: Latency,
) -> PolicyRow {
    let feasible = evaluation.oracle_feasible;
    let within = evaluation.outcomes.iter().filter(|o| o.success && o.feasible == Some(true)).count();
    let mut share = stats::wilson(within, feasible, Z95);
    share.estimate = if feasible == 0 { 0.0 } else { evaluation.successes as Real / feasible as Real };
    PolicyRow {
        policy: name.to_owned(),
        uses_oracle: policies::uses_oracle(name),
        training_updates: policies::training_updates(name),
        episodes: evaluation.episodes,
        successes: evaluation.successes,
        collisions: evaluation.collisions,
        timeouts: evaluation.timeouts,
        successes_beyond_oracle: evaluation.successes_beyond_oracle,
        feasible_missed: feasible - within,
        clearance_kept: evaluation.outcomes.iter().filter(|o| o.min_clearance >= safe - CLEARANCE_MARGIN).count(),
        time_below_safe_mean: evaluation.outcomes.iter().map(|o| o.time_below_safe).sum::<Real>()
            / evaluation.outcomes.len().max(1) as Real,
        success_rate: stats::wilson(evaluation.successes, evaluation.episodes, Z95),
        share_of_ceiling: share,
        set_successes: (0..sets)
            .map(|k| evaluation.outcomes[k * per_set..(k + 1) * per_set].iter().filter(|o| o.success).count())
            .collect(),
        relaxed: (evaluation.delta > 0.0).then(|| RelaxedRow::of(evaluation)),
        latency,
        success: evaluation.outcomes.iter().map(|o| o.success).collect(),
    }
}

/// The policy called `name`, behind the benchmark's perturbation if it has one.
fn named<K: BenchKind>(
    name: &str,
    joints: usize,
    config: &BenchmarkConfig,
) -> Result<Box<dyn NullSpacePolicy<K> + Send>> {
    K::policy(name, joints, config.perturb)
}

/// Evaluates the policy called `name` on `set` with one copy per thread.
fn evaluate_named<K: BenchKind>(
    description: &K::Description,
    set: &EpisodeSet<K>,
    feasible: &[bool],
    name: &str,
    config: &BenchmarkConfig,
) -> Result<Evaluation> {
    let joints = K::joints(&K::robot(description)?);
    let copies = (0..config.threads.max(1)).map(|_| named::<K>(name, joints, config)).collect::<Result<Vec<_>>>()?;
    evaluate_parallel_in(description, set, feasible, copies, config.steps, config.delta, |_, _| {})
}

/// Compares two rows on their shared episodes.
fn compare(a: &PolicyRow, b: &PolicyRow) -> Comparison {
    let only_a = a.success.iter().zip(&b.success).filter(|(x, y)| **x && !**y).count();
    let only_b = a.success.iter().zip(&b.success).filter(|(x, y)| !**x && **y).count();
    Comparison {
        a: a.policy.clone(),
        b: b.policy.clone(),
        only_a,
        only_b,
        difference: stats::paired_difference(only_a, only_b, a.success.len()),
        p: stats::mcnemar_exact(only_a, only_b),
        p_holm: 1.0,
        shared_deviation: SharedDeviation::of(a, b),
    }
}

/// Runs the benchmark: `policies` (names as [`policies::by_name`] takes them) and the groups of training
/// runs (`(label, model folders)`) on the family's sets; `progress` hears what starts.
///
/// # Errors
/// [`Error::InvalidConfig`] for no policy and no run, a duplicate policy, a baseline not among the
/// policies; errors of the generator, the oracle, the policies and the simulator.
pub fn benchmark(
    description: &RobotDescription,
    config: &BenchmarkConfig,
    policy_names: &[String],
    run_groups: &[(String, Vec<String>)],
    progress: impl FnMut(&str),
) -> Result<BenchmarkReport> {
    benchmark_for::<Planar>(description, config, policy_names, run_groups, progress)
}

/// [`benchmark`] for a robot of any kind: its episodes, its oracle and its policies by name
/// ([`BenchKind`]), with the same tables and tests.
///
/// # Errors
/// As [`benchmark`].
pub fn benchmark_for<K: BenchKind>(
    description: &K::Description,
    config: &BenchmarkConfig,
    policy_names: &[String],
    run_groups: &[(String, Vec<String>)],
    mut progress: impl FnMut(&str),
) -> Result<BenchmarkReport> {
    if policy_names.is_empty() && run_groups.is_empty() {
        return Err(Error::InvalidConfig { message: "name at least one policy or one group of runs".into() });
    }
    for (i, name) in policy_names.iter().enumerate() {
        if policy_names[..i].contains(name) {
            return Err(Error::InvalidConfig { message: format!("policy `{name}` is named twice") });
        }
    }
    if let Some(base) = &config.baseline
        && !policy_names.contains(base)
    {
        return Err(Error::InvalidConfig { message: format!("the baseline `{base}` is not among the policies") });
    }
    if let Some(p) = &config.perturb {
        p.validate()?;
    }
    spacebot_planner::relaxed::check_delta(config.delta)?;
    if run_groups.iter().any(|(_, dirs)| dirs.is_empty()) {
        return Err(Error::InvalidConfig { message: "a group of runs needs at least one model folder".into() });
    }
    // Every name is checked before any work.
    let joints = K::joints(&K::robot(description)?);
    for name in
        policy_names.iter().cloned().chain(run_groups.iter().flat_map(|(_, d)| d.iter().map(|d| format!("model:{d}"))))
    {
        K::policy(&name, joints, None)?;
    }
    let safe = K::geometry_config(description).safe_distance;
    progress("episodes");
    let (set, seeds) = family_episodes_for::<K>(description, config)?;
    progress("oracle");
    let feasible = feasibility_threads(description, &set, config.steps, config.threads.max(1))?;
    let oracle_feasible = feasible.iter().filter(|f| **f).count();
    let mut rows = Vec::with_capacity(policy_names.len());
    for name in policy_names {
        progress(name);
        let evaluation = evaluate_named(description, &set, &feasible, name, config)?;
        let mut timed = named::<K>(name, joints, config)?;
        let latency = latency(description, &set, &mut *timed, config.steps, config.latency_episodes, config.delta)?;
        rows.push(row(name, &evaluation, (config.sets, config.episodes_per_set), safe, latency));
    }
    let mut comparisons = Vec::new();
    match &config.baseline {
        Some(base) => {
            let b = rows.iter().find(|r| &r.policy == base).expect("checked above");
            comparisons.extend(rows.iter().filter(|r| &r.policy != base).map(|a| compare(a, b)));
        }
        None => {
            for i in 0..rows.len() {
                for j in i + 1..rows.len() {
                    comparisons.push(compare(&rows[i], &rows[j]));
                }
            }
        }
    }
    let adjusted = stats::holm(&comparisons.iter().map(|c| c.p).collect::<Vec<_>>());
    for (c, p) in comparisons.iter_mut().zip(adjusted) {
        c.p_holm = p;
    }
    let mut runs = Vec::with_capacity(run_groups.len());
    let shielded: Vec<(String, Vec<String>, &str)> = run_groups
        .iter()
        .flat_map(|(label, dirs)| {
            let plain = (label.clone(), dirs.clone(), "");
            let shielded = config.shield_runs.then(|| (format!("shield:{label}"), dirs.clone(), "shield:"));
            std::iter::once(plain).chain(shielded)
        })
        .collect();
    for (label, dirs, prefix) in &shielded {
        let mut figures = Vec::with_capacity(dirs.len());
        let mut successes = Vec::with_capacity(dirs.len());
        let mut oracle = Vec::with_capacity(dirs.len());
        for dir in dirs {
            let name = format!("{prefix}model:{dir}");
            progress(&name);
            let evaluation = evaluate_named(description, &set, &feasible, &name, config)?;
            figures.push(RunFigure {
                dir: dir.clone(),
                successes: evaluation.successes,
                collisions: evaluation.collisions,
                // A moving episode has no ceiling (the oracle decides none): the share is the success
                // rate, as the report labels it.
                share_of_ceiling: if config.distribution.is_moving() {
                    evaluation.successes as Real / evaluation.episodes.max(1) as Real
                } else {
                    evaluation.fraction_of_ceiling()
                },
                training_updates: policies::training_updates(&name),
            });
            successes.push(evaluation.outcomes.iter().map(|o| o.success).collect::<Vec<_>>());
            oracle.push(policies::uses_oracle(&name));
        }
        let shares: Vec<Real> = figures.iter().map(|f| f.share_of_ceiling).collect();
        let mean = stats::t_interval(&shares).unwrap_or(Interval { estimate: shares[0], lo: shares[0], hi: shares[0] });
        // With few runs the t interval may reach past 0 or 1; a share cannot.
        let mean = Interval { lo: mean.lo.max(0.0), hi: mean.hi.min(1.0), ..mean };
        let updates: Option<Vec<u64>> = figures.iter().map(|f| f.training_updates).collect();
        let bootstrap = (dirs.len() >= 10)
            .then(|| {
                stats::bootstrap_runs_episodes(&successes, &feasible, config.bootstrap_resamples, config.bootstrap_seed)
            })
            .flatten();
        let uses_oracle = if oracle.iter().all(|o| *o == oracle[0]) { oracle[0] } else { None };
        runs.push(RunGroup {
            label: label.clone(),
            uses_oracle,
            collisions_mean: figures.iter().map(|f| f.collisions as Real).sum::<Real>() / figures.len() as Real,
            training_updates_mean: updates.map(|u| u.iter().sum::<u64>() as Real / u.len() as Real),
            runs: figures,
            mean,
            bootstrap,
        });
    }
    Ok(BenchmarkReport {
        distribution: config.distribution,
        family: config.family,
        seeds,
        episodes: set.episodes.len(),
        obstacles: config.obstacles,
        oracle_feasible,
        ceiling: stats::wilson(oracle_feasible, set.episodes.len(), Z95),
        rejections: set.rejections,
        threads: config.threads.max(1),
        perturbation: config.perturb.filter(|p| !p.is_identity()).map(|p| p.describe()),
        delta: config.delta,
        policies: rows,
        comparisons,
        runs,
    })
}

fn pct(x: Real) -> String {
    format!("{:.1}%", 100.0 * x)
}

fn pct_interval(i: &Interval) -> String {
    format!("{} ({}-{})", pct(i.estimate), pct(i.lo), pct(i.hi))
}

fn updates(n: Option<u64>) -> String {
    n.map_or_else(|| "-".to_string(), |n| n.to_string())
}

fn oracle_label(uses: Option<bool>) -> &'static str {
    match uses {
        Some(true) => "yes",
        Some(false) => "no",
        None => "?",
    }
}

impl BenchmarkReport {
    /// The report as markdown tables: policies, comparisons, groups of runs.
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let seeds = match (self.seeds.first(), self.seeds.last()) {
            (Some(a), Some(b)) if a != b => format!("seeds {a}-{b}"),
            (Some(a), _) => format!("seed {a}"),
            _ => String::new(),
        };
        let moving = self.distribution.is_moving();
        let verdict = if moving {
            "the oracle decides no moving episode".to_string()
        } else {
            format!("the oracle calls {} feasible: ceiling {}", self.oracle_feasible, pct_interval(&self.ceiling))
        };
        s.push_str(&format!(
            "{} episodes of `{}` ({} obstacle(s)), the {} family ({}, {} set(s)); {verdict}.\n\n",
            self.episodes,
            self.distribution.name(),
            self.obstacles,
            if self.family == Family::Test { "test" } else { "development" },
            seeds,
            self.seeds.len(),
        ));
        if let Some(p) = &self.perturbation {
            s.push_str(&format!("Every policy measured with noise and acted late: {p}.\n\n"));
        }
        let relaxed = self.delta > 0.0;
        if relaxed {
            s.push_str(&format!(
                "The relaxed regime (SPEC section 11): a tube of {:.1} mm around the end-effector's path. Success is \
                 relaxed success: nothing collides, the deviation stays within the tube at every sub-step, and the \
                 end-effector is back within 1 mm of its reference once every clearance exceeds d_s (a held \
                 end-effector) or within 5 s of the line's end (a moving one). It is not a share of the null-space \
                 oracle's ceiling.\n\n",
                self.delta * 1e3
            ));
        }
        if moving {
            s.push_str(
                "The oracle walks static scenes only, so there is no ceiling here: each episode was accepted only \
                 when its run without avoidance collides and no obstacle nears the end-effector's line, and \
                 `clairvoyant` is the yardstick. An episode succeeds when nothing collides until the line ends.\n\n",
            );
        }
        let outcome: &[&str] = if moving || relaxed {
            &["success (95% Wilson)", "collisions", "timeouts"]
        } else {
            &["success", "share of ceiling (95% Wilson)", "collisions", "timeouts", "feasible missed", "beyond oracle"]
        };
        let columns: Vec<&str> = ["policy", "learns from the oracle"]
            .into_iter()
            .chain(outcome.iter().copied())
            .chain([
                "min clearance >= d_s - 2 mm",
                "mean time below d_s",
                "latency mean / median / p99",
                "first decision",
                "training updates",
            ])
            .collect();
        s.push_str(&format!("| {} |\n|{}\n", columns.join(" | "), "---|".repeat(columns.len())));
        for r in &self.policies {
            let outcome = if moving || relaxed {
                format!("{} | {} | {}", pct_interval(&r.success_rate), r.collisions, r.timeouts)
            } else {
                format!(
                    "{} | {} | {} | {} | {} | {}",
                    pct(r.success_rate.estimate),
                    pct_interval(&r.share_of_ceiling),
                    r.collisions,
                    r.timeouts,
                    r.feasible_missed,
                    r.successes_beyond_oracle
                )
            };
            s.push_str(&format!(
                "| `{}` | {} | {outcome} | {} | {:.1} s | {:.1} / {:.1} / {:.1} us | {:.1} us | {} |\n",
                r.policy,
                oracle_label(r.uses_oracle),
                pct(r.clearance_kept as Real / r.episodes.max(1) as Real),
                r.time_below_safe_mean,
                r.latency.mean_us,
                r.latency.median_us,
                r.latency.p99_us,
                r.latency.first_median_us,
                updates(r.training_updates),
            ));
        }
        if relaxed {
            s.push_str(&format!(
                "\nIn the tube ({:.1} mm): deviations over each method's own successes; the filters' slackened periods \
                 are those whose hard barriers could be met only with slacks.\n\n",
                self.delta * 1e3
            ));
            s.push_str(
                "| policy | success (95% Wilson) | cleared | collisions | tube exits | max deviation | RMS deviation | time \
                 off path | time to return | min clearance | slackened periods (episodes) | base attitude change |\n\
                 |---|---|---|---|---|---|---|---|---|---|---|---|\n",
            );
            for r in &self.policies {
                let Some(x) = &r.relaxed else { continue };
                s.push_str(&format!(
                    "| `{}` | {} | {} | {} | {} | {:.2} mm | {:.2} mm | {:.2} s | {} | {:.2} mm | {} ({}) | {:.3} deg |\n",
                    r.policy,
                    pct_interval(&r.success_rate),
                    pct(x.cleared as Real / r.episodes.max(1) as Real),
                    r.collisions,
                    x.tube_exits,
                    x.max_deviation_mean * 1e3,
                    x.rms_deviation_mean * 1e3,
                    x.time_off_path_mean,
                    x.time_to_return_mean.map_or_else(|| "-".into(), |t| format!("{t:.2} s")),
                    x.min_clearance * 1e3,
                    x.slackened_periods,
                    x.slackened_episodes,
                    x.attitude_change_max.to_degrees(),
                ));
            }
        }
        if !self.comparisons.is_empty() {
            s.push_str("\nPaired comparisons on the same episodes (exact McNemar, Holm-adjusted over the table; difference of success rates with the Agresti-Min 95% interval):\n\n");
            let relaxed = self.comparisons.iter().any(|c| c.shared_deviation.is_some());
            s.push_str("| a | b | only a | only b | a - b (95%) | p | p (Holm) |");
            s.push_str(if relaxed { " both solve | max deviation a / b |\n" } else { "\n" });
            s.push_str(if relaxed {
                "|---|---|---|---|---|---|---|---|---|\n"
            } else {
                "|---|---|---|---|---|---|---|\n"
            });
            for c in &self.comparisons {
                s.push_str(&format!(
                    "| `{}` | `{}` | {} | {} | {:+.2} ({:+.2} to {:+.2}) points | {:.3e} | {:.3e} |",
                    c.a,
                    c.b,
                    c.only_a,
                    c.only_b,
                    100.0 * c.difference.estimate,
                    100.0 * c.difference.lo,
                    100.0 * c.difference.hi,
                    c.p,
                    c.p_holm,
                ));
                match (relaxed, c.shared_deviation) {
                    (false, _) => s.push('\n'),
                    (true, None) => s.push_str(" 0 | - |\n"),
                    (true, Some(d)) => s.push_str(&format!(
                        " {} | {:.2} / {:.2} mm ({}) |\n",
                        d.episodes,
                        d.a * 1e3,
                        d.b * 1e3,
                        d.relative_change().map_or_else(|| "-".to_string(), |r| format!("{:+.0}%", 100.0 * r)),
                    )),
                }
            }
        }
        for g in &self.runs {
            s.push_str(&format!(
                "\nTraining runs `{}` (learns from the oracle: {}): {} run(s), mean {} {}{}; mean collisions {:.1}; {} training updates per run.\n\n",
                g.label,
                oracle_label(g.uses_oracle),
                g.runs.len(),
                if moving { "success" } else { "share of the ceiling" },
                if g.runs.len() >= 2 { format!("{} (t 95%)", pct_interval(&g.mean)) } else { pct(g.mean.estimate) },
                g.bootstrap.map(|b| format!(", bootstrap (runs, then episodes) {}-{}", pct(b.lo), pct(b.hi))).unwrap_or_default(),
                g.collisions_mean,
                g.training_updates_mean.map_or_else(|| "-".to_string(), |u| format!("{u:.0}")),
            ));
            s.push_str(&format!(
                "| run | successes | {} | collisions | training updates |\n|---|---|---|---|---|\n",
                if moving { "success" } else { "share of ceiling" }
            ));
            for r in &g.runs {
                s.push_str(&format!(
                    "| `{}` | {} | {} | {} | {} |\n",
                    r.dir,
                    r.successes,
                    pct(r.share_of_ceiling),
                    r.collisions,
                    updates(r.training_updates)
                ));
            }
        }
        s
    }
}
