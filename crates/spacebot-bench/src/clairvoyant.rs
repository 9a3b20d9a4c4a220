//! The clairvoyant planner (issue 24): a yardstick for scenes that move. Built from the whole
//! scenario, so it knows the end-effector's line and every obstacle's future motion, it searches the
//! null-space decision over time and returns a plan that the simulator runs exactly.
//!
//! The search is a beam search over decisions `s` in `{-1, 0, +1}` (full speed along the null vector,
//! standing still, full speed against it: the `null-speed-discrete` action), each held for
//! `interval` control steps. From every node of the beam each decision is simulated through the
//! scenario's own simulator (restored from the node's [`Snapshot`]); a node whose segment collides
//! dies. Nodes whose joint angles and base attitude fall in the same bins are merged, keeping the one
//! of larger current clearance: the base pose of a free-floating robot depends on the path, so merging
//! on `q` and the attitude is a heuristic, not an equivalence. The `beam` nodes of largest current
//! clearance (saturated at twice `d_s`, ties broken by the smallest clearance so far) go on. The plan
//! of the surviving node of largest smallest clearance is returned; with none, the node that survived
//! longest (its plan collides).
//!
//! The search is deterministic (merged nodes kept in the order of their bins, a stable sort), so a
//! scenario always gets the same plan. Every plan is the simulator's own run (the search steps the same simulator the evaluation runs),
//! so its reported outcome is what replaying it gives (tested). Its success is achievable, but not a
//! bound: a policy deciding every period may solve what a coarser plan misses.

use std::collections::BTreeMap;

use spacebot_dyn::math::{JointVector, Real};
use spacebot_planner::{ActionKind, NullSpacePolicy, Observation, Scenario, Simulator, Snapshot, Termination};

use crate::error::{Error, Result};

/// Settings of the search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClairvoyantConfig {
    /// Control steps each decision is held for.
    pub interval: usize,
    /// Nodes kept after each decision.
    pub beam: usize,
    /// Bin width of each joint angle for merging, rad.
    pub q_bin: Real,
    /// Bin width of the base attitude for merging, rad.
    pub attitude_bin: Real,
}

impl Default for ClairvoyantConfig {
    /// Decisions every 0.5 s (5 periods), a beam of 64, bins of 1 deg and 0.5 deg.
    fn default() -> Self {
        Self { interval: 5, beam: 64, q_bin: 1f64.to_radians(), attitude_bin: 0.5f64.to_radians() }
    }
}

impl ClairvoyantConfig {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a zero interval or beam, or a bin that is not finite and positive.
    pub fn validate(&self) -> Result<()> {
        if self.interval == 0 || self.beam == 0 {
            return Err(Error::InvalidConfig { message: "clairvoyant interval and beam must be >= 1".into() });
        }
        if !(self.q_bin.is_finite() && self.q_bin > 0.0 && self.attitude_bin.is_finite() && self.attitude_bin > 0.0) {
            return Err(Error::InvalidConfig { message: "clairvoyant bins must be finite and > 0".into() });
        }
        Ok(())
    }
}

/// What the search found.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Control steps each decision is held for (the `interval` of the settings that made it).
    pub interval: usize,
    /// One decision per `interval` control steps, from the start.
    pub decisions: Vec<i8>,
    /// Whether the plan runs to the scenario's end without a collision.
    pub success: bool,
    /// The smallest clearance of the plan's run, m.
    pub min_clearance: Real,
    /// Control steps the plan's run took.
    pub steps: usize,
    /// Nodes simulated.
    pub expanded: usize,
}

/// A node of the beam.
struct Node {
    snapshot: Snapshot,
    decisions: Vec<i8>,
    clearance: Real,
    min_clearance: Real,
}

/// How a segment of a plan ends.
enum Segment {
    /// A collision: the node dies.
    Collision,
    /// The scenario ended in failure (a static episode out of steps before clearing).
    Failed,
    /// It goes on (`false`) or the scenario ended in success (`true`), with the segment's smallest
    /// clearance.
    Alive(Real, bool),
}

/// Simulates `decision` for up to `interval` steps from the simulator's state. A static episode (it
/// stops when clear) succeeds when every clearance exceeds `d_s`, a moving one when its steps run out
/// without a collision.
fn segment(sim: &mut Simulator, decision: i8, interval: usize, phi: &mut JointVector) -> Result<Segment> {
    let mut min = Real::INFINITY;
    for _ in 0..interval {
        ActionKind::NullSpeedDiscrete.phi_dot(sim.jacobian(), &[Real::from(decision)], sim.scenario().phi_max, phi)?;
        let period = sim.advance(phi)?;
        min = min.min(period.min_clearance);
        match sim.termination(Some(&period)) {
            Some(Termination::Collision) => return Ok(Segment::Collision),
            Some(Termination::Clear) => return Ok(Segment::Alive(min, true)),
            Some(Termination::Timeout) if sim.scenario().succeeds_at_end() => return Ok(Segment::Alive(min, true)),
            Some(Termination::Timeout) => return Ok(Segment::Failed),
            Some(_) => return Ok(Segment::Failed),
            None => {}
        }
    }
    Ok(Segment::Alive(min, false))
}

/// Plans `scenario` from its start.
///
/// # Errors
/// The configuration's and the simulator's errors.
pub fn plan(scenario: &Scenario, config: &ClairvoyantConfig) -> Result<Plan> {
    config.validate()?;
    let mut sim = Simulator::new(scenario.clone())?;
    let safe = scenario.geometry.safe_distance;
    let n = sim.robot().joints();
    let mut phi = JointVector::zeros(n);
    let start = sim.clearances().min_clearance();
    let mut beam =
        vec![Node { snapshot: sim.snapshot(), decisions: Vec::new(), clearance: start, min_clearance: start }];
    let mut finished: Option<Node> = None;
    let mut longest: Option<(usize, Vec<i8>)> = None;
    let mut expanded = 0;
    while !beam.is_empty() {
        let mut next: BTreeMap<Vec<i64>, Node> = BTreeMap::new();
        for node in &beam {
            for decision in [-1i8, 0, 1] {
                sim.restore(&node.snapshot)?;
                expanded += 1;
                let mut decisions = node.decisions.clone();
                decisions.push(decision);
                let (min, ended) = match segment(&mut sim, decision, config.interval, &mut phi)? {
                    Segment::Alive(min, ended) => (min, ended),
                    Segment::Collision | Segment::Failed => {
                        if longest.as_ref().is_none_or(|(s, _)| sim.steps() > *s) {
                            longest = Some((sim.steps(), decisions));
                        }
                        continue;
                    }
                };
                let child = Node {
                    snapshot: sim.snapshot(),
                    clearance: sim.clearances().min_clearance(),
                    min_clearance: node.min_clearance.min(min),
                    decisions,
                };
                if ended {
                    if finished.as_ref().is_none_or(|f| child.min_clearance > f.min_clearance) {
                        finished = Some(child);
                    }
                    continue;
                }
                let state = &child.snapshot.state;
                let mut key: Vec<i64> = state.q.iter().map(|q| (q / config.q_bin).floor() as i64).collect();
                key.push((state.base.z / config.attitude_bin).floor() as i64);
                match next.get(&key) {
                    Some(kept) if kept.clearance >= child.clearance => {}
                    _ => {
                        next.insert(key, child);
                    }
                }
            }
        }
        let mut nodes: Vec<Node> = next.into_values().collect();
        let cap = 2.0 * safe;
        nodes.sort_by(|a, b| {
            b.clearance.min(cap).total_cmp(&a.clearance.min(cap)).then(b.min_clearance.total_cmp(&a.min_clearance))
        });
        nodes.truncate(config.beam);
        beam = nodes;
        if finished.is_some() && beam.is_empty() {
            break;
        }
    }
    match finished {
        Some(f) => Ok(Plan {
            interval: config.interval,
            decisions: f.decisions,
            success: true,
            min_clearance: f.min_clearance,
            steps: f.snapshot.steps,
            expanded,
        }),
        None => {
            let (steps, decisions) = longest.unwrap_or((0, Vec::new()));
            Ok(Plan { interval: config.interval, decisions, success: false, min_clearance: 0.0, steps, expanded })
        }
    }
}

/// The settings the `clairvoyant` policy tries in turn: the default, then a beam four times as wide.
/// On 30 development episodes the wider beam solved 19 where the default solved 17 (docs/decisions.md,
/// "The clairvoyant planner"); any success is achievable, so keeping the first is still a run the
/// simulator gives.
pub fn yardstick_settings() -> Vec<ClairvoyantConfig> {
    let default = ClairvoyantConfig::default();
    vec![default, ClairvoyantConfig { beam: 4 * default.beam, ..default }]
}

/// Plans `scenario` with each of `settings` in turn until one succeeds: that plan, or with none the
/// first settings' failed plan (its `expanded` counts every search).
///
/// # Errors
/// [`Error::InvalidConfig`] for no settings; [`plan`]'s errors.
pub fn plan_any(scenario: &Scenario, settings: &[ClairvoyantConfig]) -> Result<Plan> {
    let Some((first, rest)) = settings.split_first() else {
        return Err(Error::InvalidConfig { message: "the clairvoyant planner needs at least one setting".into() });
    };
    let mut best = plan(scenario, first)?;
    for config in rest {
        if best.success {
            break;
        }
        let next = plan(scenario, config)?;
        let expanded = best.expanded + next.expanded;
        if next.success {
            best = next;
        }
        best.expanded = expanded;
    }
    Ok(best)
}

/// The clairvoyant planner as a policy (`clairvoyant`): at the first step it plans the observed
/// scenario from its start (with each of its settings in turn until one succeeds, [`plan_any`]), then
/// replays the plan's decisions. Its first step carries the whole planning time.
#[derive(Debug, Clone)]
pub struct Clairvoyant {
    settings: Vec<ClairvoyantConfig>,
    plan: Option<Plan>,
    step: usize,
}

impl Clairvoyant {
    /// A planner with `config`.
    pub fn new(config: ClairvoyantConfig) -> Self {
        Self::with_settings(vec![config])
    }

    /// A planner that tries each of `settings` in turn ([`plan_any`]; none: planning fails).
    pub fn with_settings(settings: Vec<ClairvoyantConfig>) -> Self {
        Self { settings, plan: None, step: 0 }
    }

    /// The plan of the current episode, once made.
    pub fn plan(&self) -> Option<&Plan> {
        self.plan.as_ref()
    }
}

impl NullSpacePolicy for Clairvoyant {
    fn name(&self) -> &str {
        "clairvoyant"
    }

    fn act(&mut self, observation: &Observation<'_>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        if self.plan.is_none() {
            let made = plan_any(observation.scenario, &self.settings).map_err(|e| spacebot_planner::Error::Policy {
                policy: "clairvoyant".into(),
                message: e.to_string(),
            })?;
            self.plan = Some(made);
            self.step = 0;
        }
        let plan = self.plan.as_ref().expect("made above");
        let decision = plan.decisions.get(self.step / plan.interval).copied().unwrap_or(0);
        self.step += 1;
        ActionKind::NullSpeedDiscrete.phi_dot(
            observation.jacobian,
            &[Real::from(decision)],
            observation.phi_max,
            phi_dot,
        )
    }

    fn reset(&mut self) {
        self.plan = None;
        self.step = 0;
    }
}
