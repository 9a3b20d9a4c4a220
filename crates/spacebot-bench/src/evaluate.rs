//! Running a null-space policy over a set of test episodes, next to the feasibility oracle.

use serde::Serialize;
use spacebot_dyn::math::{Real, Vec2};
use spacebot_dyn::{FreeFloatingRobot, RobotDescription};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::{NullSpacePolicy, Scenario, Simulator, median};

use crate::error::Result;
use crate::oracle::{Oracle, OracleConfig};
use spacebot_planner::episodes::EpisodeSet;

/// The outcome of one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeOutcome {
    /// Every clearance exceeded `d_s` within the step budget.
    pub success: bool,
    /// A component collided.
    pub collision: bool,
    /// Control steps taken.
    pub steps: usize,
    /// Whether the oracle calls the episode feasible.
    pub feasible: bool,
    /// Median time of the policy to produce `phi_dot` in this episode, s.
    pub step_time_median: Real,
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
}

/// The oracle's verdict on every episode of `set` (600 steps by default in `steps`).
///
/// # Errors
/// Errors of the oracle.
pub fn feasibility(description: &RobotDescription, set: &EpisodeSet, steps: usize) -> Result<Vec<bool>> {
    let robot = FreeFloatingRobot::new(description.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig { steps, ..OracleConfig::default() })?;
    set.episodes.iter().map(|e| Ok(oracle.decide(&robot, &e.state(), &e.discs())?.is_feasible())).collect()
}

/// Evaluates `policy` on every episode of `set` (600 steps, stop on collision or when clear), calling
/// `progress` after each episode.
///
/// # Errors
/// Errors of the simulator, the oracle or the policy.
pub fn evaluate(
    description: &RobotDescription,
    set: &EpisodeSet,
    policy: &mut dyn NullSpacePolicy,
    steps: usize,
    progress: impl FnMut(usize, &EpisodeOutcome),
) -> Result<Evaluation> {
    let feasible = feasibility(description, set, steps)?;
    evaluate_known(description, set, &feasible, policy, steps, progress)
}

/// As [`evaluate`], with the oracle's verdicts already known (one oracle pass for several policies).
///
/// # Errors
/// [`crate::Error::InvalidConfig`] if `feasible` does not have one entry per episode; errors of the
/// simulator or the policy.
pub fn evaluate_known(
    description: &RobotDescription,
    set: &EpisodeSet,
    feasible: &[bool],
    policy: &mut dyn NullSpacePolicy,
    steps: usize,
    mut progress: impl FnMut(usize, &EpisodeOutcome),
) -> Result<Evaluation> {
    if feasible.len() != set.episodes.len() {
        return Err(crate::Error::InvalidConfig { message: "one feasibility verdict per episode".into() });
    }
    let mut outcomes = Vec::with_capacity(set.episodes.len());
    let mut step_times = Vec::new();
    // One simulator for every episode: each run starts from `reset_episode`.
    let mut simulator: Option<Simulator> = None;
    for (i, episode) in set.episodes.iter().enumerate() {
        let state = episode.state();
        let discs = episode.discs();
        let feasible = feasible[i];
        let centres: Vec<Vec2> = discs.iter().map(|d| d.center).collect();
        let sim = match &mut simulator {
            Some(sim) => {
                sim.reset_episode(state, &centres)?;
                sim
            }
            None => simulator.insert(Simulator::new(Scenario::hold(description.clone(), state, &centres, steps))?),
        };
        let (summary, _) = sim.run(policy)?;
        step_times.push(summary.policy_time_median);
        let outcome = EpisodeOutcome {
            success: summary.success(),
            collision: summary.collided(),
            steps: summary.steps,
            feasible,
            step_time_median: summary.policy_time_median,
        };
        progress(i, &outcome);
        outcomes.push(outcome);
    }
    let successes = outcomes.iter().filter(|o| o.success).count();
    let collisions = outcomes.iter().filter(|o| o.collision).count();
    Ok(Evaluation {
        policy: policy.name().to_owned(),
        episodes: outcomes.len(),
        successes,
        collisions,
        timeouts: outcomes.len() - successes - collisions,
        oracle_feasible: outcomes.iter().filter(|o| o.feasible).count(),
        successes_beyond_oracle: outcomes.iter().filter(|o| o.success && !o.feasible).count(),
        step_us_median: median(&mut step_times) * 1e6,
        outcomes,
    })
}
