//! Running a null-space policy over a set of test episodes, next to the feasibility oracle.

use serde::Serialize;
use spacebot_dyn::math::Real;
use spacebot_planner::kind::{Coords, RobotKind};
use spacebot_planner::{NullSpacePolicy, Scenario, Simulator, median};

use crate::error::Result;
use crate::oracle::{Oracle, OracleConfig};
use crate::parallel::{default_threads, map_indexed};
use spacebot_planner::episodes::{Distribution, Episode, EpisodeSet};

/// The outcome of one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeOutcome {
    /// The episode's success: every clearance exceeded `d_s` within the step budget (a static
    /// episode), nothing collided until its line ended (a moving one); in the relaxed regime
    /// (`delta > 0`), relaxed success ([`spacebot_planner::relaxed`]).
    pub success: bool,
    /// A component collided.
    pub collision: bool,
    /// Control steps taken.
    pub steps: usize,
    /// Whether the oracle calls the episode feasible; `None` for a moving episode, which the oracle
    /// does not decide.
    pub feasible: Option<bool>,
    /// Median time of the policy to produce `phi_dot` in this episode, s.
    pub step_time_median: Real,
    /// The 99th percentile of that time, s.
    pub step_time_p99: Real,
    /// The smallest clearance of the episode, m.
    pub min_clearance: Real,
    /// Time with some clearance below the safe distance, s (control steps times the period).
    pub time_below_safe: Real,
    /// Relaxed regime: "cleared" ([`spacebot_planner::Outcome::cleared`]).
    pub cleared: bool,
    /// Relaxed regime: the end-effector left the tube.
    pub tube_exit: bool,
    /// The largest deviation from the reference at any sub-step, m.
    pub max_deviation: Real,
    /// The RMS deviation over the control steps, m.
    pub rms_deviation: Real,
    /// Time off the path (deviation above 1 mm), s.
    pub time_off_path: Real,
    /// From the first time off the path to relaxed success, s.
    pub time_to_return: Option<Real>,
    /// The largest change of the base's attitude, rad.
    pub attitude_change: Real,
    /// What a safety filter did (zero for other methods).
    pub filter: spacebot_planner::FilterCounts,
}

/// The summary of an evaluation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    /// The policy's name.
    pub policy: String,
    /// Episodes run.
    pub episodes: usize,
    /// Successes.
    pub successes: usize,
    /// Collisions.
    pub collisions: usize,
    /// Neither success nor collision within the step budget.
    pub timeouts: usize,
    /// Episodes the oracle calls feasible.
    pub oracle_feasible: usize,
    /// Successes in episodes the oracle calls infeasible (SPEC section 9: should be rare).
    pub successes_beyond_oracle: usize,
    /// Median over all steps of the time to produce `phi_dot`, microseconds.
    pub step_us_median: Real,
    /// The 99th percentile over the episodes of each episode's 99th percentile of that time,
    /// microseconds.
    pub step_us_p99: Real,
    /// The tube's radius `delta` the episodes ran with, m (0: the null-space regime).
    pub delta: Real,
    /// Relaxed regime: episodes "cleared" (every clearance above `d_s` inside the tube, returned or not).
    pub cleared: usize,
    /// Relaxed regime: episodes whose end-effector left the tube.
    pub tube_exits: usize,
    /// A safety filter's periods, over all episodes: filtered, and solved only with slacks.
    pub filter_periods: usize,
    /// See `filter_periods`.
    pub slackened_periods: usize,
    /// Per-episode outcomes.
    pub outcomes: Vec<EpisodeOutcome>,
}

impl Evaluation {
    /// Success rate.
    pub fn success_rate(&self) -> Real {
        self.successes as Real / self.episodes.max(1) as Real
    }

    /// The oracle ceiling: the fraction of feasible episodes.
    pub fn ceiling(&self) -> Real {
        self.oracle_feasible as Real / self.episodes.max(1) as Real
    }

    /// Success as a fraction of the ceiling.
    pub fn fraction_of_ceiling(&self) -> Real {
        if self.oracle_feasible == 0 { 0.0 } else { self.successes as Real / self.oracle_feasible as Real }
    }

    /// The ceiling and the share of it as a report claims them for episodes of `distribution`: none
    /// for a moving one, whose episodes the oracle does not decide (they count feasible only so that
    /// the share reads as the success rate).
    pub fn claimed_ceiling(&self, distribution: Distribution) -> Option<(Real, Real)> {
        (!distribution.is_moving()).then(|| (self.ceiling(), self.fraction_of_ceiling()))
    }
}

/// The oracle's verdict on every episode of `set` (600 steps by default in `steps`), on one thread per
/// core ([`feasibility_threads`]). A moving episode is not decided (the oracle walks static scenes) and
/// reads feasible.
///
/// # Errors
/// Errors of the oracle.
pub fn feasibility<K: RobotKind>(description: &K::Description, set: &EpisodeSet<K>, steps: usize) -> Result<Vec<bool>> {
    feasibility_threads(description, set, steps, default_threads())
}

/// As [`feasibility`] on `threads` threads (one oracle each; the verdicts do not depend on the count).
/// The oracle clears the robot's safe distance at its rate bound and control period
/// ([`OracleConfig::for_robot`]; the plane's: the paper's scene, 10 deg/s, 0.1 s).
///
/// # Errors
/// Errors of the oracle.
pub fn feasibility_threads<K: RobotKind>(
    description: &K::Description,
    set: &EpisodeSet<K>,
    steps: usize,
    threads: usize,
) -> Result<Vec<bool>> {
    let robot = K::robot(description)?;
    let settings = K::geometry_config(description);
    let geometry = K::geometry(&robot, &settings)?;
    let config = OracleConfig::for_robot::<K>(description, steps);
    let mut oracles = (0..threads.max(1))
        .map(|_| Oracle::<K>::for_robot(&robot, geometry, settings.safe_distance, config))
        .collect::<Result<Vec<_>>>()?;
    map_indexed(&mut oracles, set.episodes.len(), |oracle, i| {
        let e = &set.episodes[i];
        // The oracle walks a static scene; a moving episode is not decided here (it was accepted only
        // when avoidance is possible in principle) and counts as feasible.
        if e.is_moving() {
            return Ok(true);
        }
        Ok(oracle.decide(&robot, &e.state(), &e.obstacles_at_start(description))?.is_feasible())
    })
}

/// Evaluates `policy` on every episode of `set` (600 steps, stop on collision or when clear), calling
/// `progress` after each episode.
///
/// # Errors
/// Errors of the simulator, the oracle or the policy.
pub fn evaluate<K: RobotKind>(
    description: &K::Description,
    set: &EpisodeSet<K>,
    policy: &mut dyn NullSpacePolicy<K>,
    steps: usize,
    progress: impl FnMut(usize, &EpisodeOutcome),
) -> Result<Evaluation> {
    let feasible = feasibility(description, set, steps)?;
    evaluate_known(description, set, &feasible, policy, steps, progress)
}

/// One thread's runs: the simulator is made for the first static episode and reset for the next; a
/// moving episode (its own line and obstacle motions) gets a simulator of its own. Every episode runs
/// with the tube `delta` (m).
pub(crate) struct Runner<K: RobotKind = spacebot_planner::kind::Planar> {
    simulator: Option<Simulator<K>>,
    moving: Option<Simulator<K>>,
    delta: Real,
}

impl<K: RobotKind> Default for Runner<K> {
    fn default() -> Self {
        Self { simulator: None, moving: None, delta: 0.0 }
    }
}

impl<K: RobotKind> Runner<K> {
    /// A runner of episodes in the tube `delta` (m).
    pub(crate) fn in_tube(delta: Real) -> Self {
        Self { delta, ..Self::default() }
    }

    /// The simulator of `episode`, at its start.
    pub(crate) fn simulator(
        &mut self,
        description: &K::Description,
        episode: &Episode<K>,
        steps: usize,
    ) -> Result<&mut Simulator<K>> {
        if episode.is_moving() {
            let scenario = episode.scenario(description, steps).with_delta(self.delta)?;
            return Ok(self.moving.insert(Simulator::new(scenario)?));
        }
        let state = episode.state();
        let centres: Vec<K::Point> = episode.obstacles.iter().map(Coords::point).collect();
        if self.simulator.is_none() {
            let scenario =
                Scenario::<K>::episode(description.clone(), state, &centres, steps).with_delta(self.delta)?;
            let fresh = Simulator::new(scenario)?;
            return Ok(self.simulator.insert(fresh));
        }
        let sim = self.simulator.as_mut().expect("made above");
        sim.reset_episode(state, &centres)?;
        Ok(sim)
    }

    fn run(
        &mut self,
        policy: &mut dyn NullSpacePolicy<K>,
        description: &K::Description,
        set: &EpisodeSet<K>,
        feasible: &[bool],
        steps: usize,
        i: usize,
    ) -> Result<EpisodeOutcome> {
        let episode = &set.episodes[i];
        let sim = self.simulator(description, episode, steps)?;
        let (summary, _) = sim.run(policy)?;
        // A static episode succeeds when every clearance exceeds d_s; a moving one when nothing collides
        // until its line ends (the scenario's one rule).
        let success = sim.scenario().success(summary.termination, summary.collision.is_some() || summary.collided());
        Ok(EpisodeOutcome {
            success,
            collision: summary.collided() || summary.collision.is_some(),
            steps: summary.steps,
            feasible: (!episode.is_moving()).then_some(feasible[i]),
            step_time_median: summary.policy_time_median,
            step_time_p99: summary.policy_time_p99,
            min_clearance: summary.min_clearance,
            time_below_safe: summary.below_safe_steps as Real * sim.scenario().dt,
            cleared: summary.cleared.is_some(),
            tube_exit: summary.tube_exit.is_some(),
            max_deviation: summary.max_deviation,
            rms_deviation: summary.rms_deviation,
            time_off_path: summary.time_off_path,
            time_to_return: summary.time_to_return,
            attitude_change: summary.attitude_change,
            filter: summary.filter,
        })
    }
}

fn check_verdicts<K: RobotKind>(set: &EpisodeSet<K>, feasible: &[bool]) -> Result<()> {
    if feasible.len() != set.episodes.len() {
        return Err(crate::Error::InvalidConfig { message: "one feasibility verdict per episode".into() });
    }
    Ok(())
}

/// As [`evaluate`], with the oracle's verdicts already known (one oracle pass for several policies).
///
/// # Errors
/// [`crate::Error::InvalidConfig`] if `feasible` does not have one entry per episode; errors of the
/// simulator or the policy.
pub fn evaluate_known<K: RobotKind>(
    description: &K::Description,
    set: &EpisodeSet<K>,
    feasible: &[bool],
    policy: &mut dyn NullSpacePolicy<K>,
    steps: usize,
    mut progress: impl FnMut(usize, &EpisodeOutcome),
) -> Result<Evaluation> {
    check_verdicts(set, feasible)?;
    let name = policy.name().to_owned();
    let mut runner = Runner::<K>::default();
    let mut outcomes = Vec::with_capacity(set.episodes.len());
    for i in 0..set.episodes.len() {
        let outcome = runner.run(policy, description, set, feasible, steps, i)?;
        progress(i, &outcome);
        outcomes.push(outcome);
    }
    Ok(summarize(name, outcomes))
}

/// As [`evaluate_known`] with one thread per policy in `policies` (copies of one policy: each episode
/// runs on one of them after a reset, so the outcomes are those of a run on one thread). `progress` is
/// called as episodes finish, in no fixed order. The step times are measured in whichever thread ran
/// the episode; time on one thread (a single policy) for latencies free of a neighbour's load.
///
/// # Errors
/// As [`evaluate_known`]; [`crate::Error::InvalidConfig`] for an empty `policies`.
pub fn evaluate_parallel<K: RobotKind, P: NullSpacePolicy<K> + Send>(
    description: &K::Description,
    set: &EpisodeSet<K>,
    feasible: &[bool],
    policies: Vec<P>,
    steps: usize,
    progress: impl Fn(usize, &EpisodeOutcome) + Sync,
) -> Result<Evaluation> {
    evaluate_parallel_in(description, set, feasible, policies, steps, 0.0, progress)
}

/// As [`evaluate_parallel`] with every episode run in the tube `delta` (m; 0 is
/// [`evaluate_parallel`]), and success the relaxed one ([`spacebot_planner::relaxed`]).
///
/// # Errors
/// As [`evaluate_parallel`]; [`crate::Error::Planner`] for a bad `delta`.
pub fn evaluate_parallel_in<K: RobotKind, P: NullSpacePolicy<K> + Send>(
    description: &K::Description,
    set: &EpisodeSet<K>,
    feasible: &[bool],
    policies: Vec<P>,
    steps: usize,
    delta: Real,
    progress: impl Fn(usize, &EpisodeOutcome) + Sync,
) -> Result<Evaluation> {
    check_verdicts(set, feasible)?;
    spacebot_planner::relaxed::check_delta(delta)?;
    let Some(first) = policies.first() else {
        return Err(crate::Error::InvalidConfig { message: "evaluate_parallel needs at least one policy".into() });
    };
    let name = first.name().to_owned();
    let mut workers: Vec<(P, Runner<K>)> =
        policies.into_iter().map(|policy| (policy, Runner::in_tube(delta))).collect();
    let outcomes = map_indexed(&mut workers, set.episodes.len(), |(policy, runner), i| {
        let outcome = runner.run(policy, description, set, feasible, steps, i)?;
        progress(i, &outcome);
        Ok::<_, crate::Error>(outcome)
    })?;
    let mut evaluation = summarize(name, outcomes);
    evaluation.delta = delta;
    Ok(evaluation)
}

fn summarize(policy: String, outcomes: Vec<EpisodeOutcome>) -> Evaluation {
    let successes = outcomes.iter().filter(|o| o.success).count();
    let collisions = outcomes.iter().filter(|o| o.collision).count();
    let mut step_times: Vec<Real> = outcomes.iter().map(|o| o.step_time_median).collect();
    let mut tails: Vec<Real> = outcomes.iter().map(|o| o.step_time_p99).collect();
    tails.sort_by(|a, b| a.total_cmp(b));
    Evaluation {
        policy,
        episodes: outcomes.len(),
        successes,
        collisions,
        // A failure that is neither: out of steps, or (relaxed) out of the tube.
        timeouts: outcomes.iter().filter(|o| !o.success && !o.collision).count(),
        oracle_feasible: outcomes.iter().filter(|o| o.feasible == Some(true)).count(),
        successes_beyond_oracle: outcomes.iter().filter(|o| o.success && o.feasible == Some(false)).count(),
        step_us_median: median(&mut step_times) * 1e6,
        step_us_p99: spacebot_planner::percentile_sorted(&tails, 0.99) * 1e6,
        delta: 0.0,
        cleared: outcomes.iter().filter(|o| o.cleared).count(),
        tube_exits: outcomes.iter().filter(|o| o.tube_exit).count(),
        filter_periods: outcomes.iter().map(|o| o.filter.periods).sum(),
        slackened_periods: outcomes.iter().map(|o| o.filter.slackened).sum(),
        outcomes,
    }
}
