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
//! longest (its plan fails; in the relaxed regime a failure without a collision, such as leaving the
//! tube, is kept before any that collides: a plan that cannot succeed at least stays safe).
//!
//! In the relaxed regime (issue 37, `relaxed-clairvoyant`) a decision is a relaxed command: the null
//! decision with one of `1 + directions` shift rates `v_dev` ([`shift_rate`]): the return drive (the
//! shift back toward the path at the bound's rate, without overshoot) or the bound's rate in one of
//! `directions` directions evenly spaced from +x. Nodes merge on the same bins (the shift is not
//! binned: the beam keeps the null-space search's variety), and among nodes of equal capped
//! clearance the one nearer its path is kept and goes first. With no directions it is the
//! null-space search judged by the relaxed rule (the shift stays zero). [`plan_horizon`] searches a
//! given number of decisions ahead from a snapshot: `mpc`'s replanning ([`crate::mpc`]).
//!
//! The search is deterministic (merged nodes kept in the order of their bins, a stable sort), so a
//! scenario always gets the same plan. Every plan is the simulator's own run (the search steps the same simulator the evaluation runs),
//! so its reported outcome is what replaying it gives (tested). Its success is achievable, but not a
//! bound: a policy deciding every period may solve what a coarser plan misses.

use std::collections::BTreeMap;

use spacebot_dyn::math::{JointVector, Real, Vec2};
use spacebot_planner::relaxed::V_DEV_MAX;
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
    /// Directions of the shift rate besides the return drive (relaxed regime only; 0: the shift is
    /// only driven back, so it stays zero).
    pub directions: usize,
}

impl Default for ClairvoyantConfig {
    /// Decisions every 0.5 s (5 periods), a beam of 64, bins of 1 deg and 0.5 deg; no shift
    /// directions (the null-space `clairvoyant`).
    fn default() -> Self {
        Self { interval: 5, beam: 64, q_bin: 1f64.to_radians(), attitude_bin: 0.5f64.to_radians(), directions: 0 }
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
        let positive = |v: Real| v.is_finite() && v > 0.0;
        if !(positive(self.q_bin) && positive(self.attitude_bin)) {
            return Err(Error::InvalidConfig { message: "clairvoyant bins must be finite and > 0".into() });
        }
        if self.directions > MAX_DIRECTIONS {
            return Err(Error::InvalidConfig {
                message: format!("clairvoyant directions must be at most {MAX_DIRECTIONS}, not {}", self.directions),
            });
        }
        Ok(())
    }
}

/// The most shift directions a search takes (a decision's rate index is a byte).
pub const MAX_DIRECTIONS: usize = 64;

/// The shift rate `v_dev` of rate index `choice` (m/s) at the shift `shift` (m) for a control period
/// of `dt` s: 0 is the return drive, `-shift / dt` scaled down to [`V_DEV_MAX`] (at the bound's rate,
/// never past the path); `j` in `1..=directions` is the bound's rate at the angle `2 pi (j - 1) /
/// directions` from +x.
pub fn shift_rate(choice: u8, directions: usize, shift: Vec2, dt: Real) -> Vec2 {
    if choice == 0 || directions == 0 {
        return spacebot_planner::relaxed::clamp_rate(-shift / dt);
    }
    let angle = std::f64::consts::TAU * Real::from(choice - 1) / directions as Real;
    Vec2::new(angle.cos(), angle.sin()) * V_DEV_MAX
}

/// What the search found.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Control steps each decision is held for (the `interval` of the settings that made it).
    pub interval: usize,
    /// One decision per `interval` control steps, from the start.
    pub decisions: Vec<i8>,
    /// The shift rate's index of each decision ([`shift_rate`]; all 0 in the null-space regime).
    pub rates: Vec<u8>,
    /// The shift directions of the settings that made it (what a rate index means).
    pub directions: usize,
    /// Whether the plan runs to the scenario's end without a collision.
    pub success: bool,
    /// Whether its run ends without a collision (a success, or a failure by leaving the tube or
    /// running out of steps).
    pub safe: bool,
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
    rates: Vec<u8>,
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

/// Simulates `decision` with the shift rate `rate` for up to `config.interval` steps from the
/// simulator's state. A static episode (it stops when clear) succeeds when every clearance exceeds
/// `d_s`, a moving one when its steps run out without a collision; in the relaxed regime, by relaxed
/// success ([`Simulator::termination`]), and leaving the tube fails.
fn segment(
    sim: &mut Simulator,
    decision: i8,
    rate: u8,
    config: &ClairvoyantConfig,
    phi: &mut JointVector,
) -> Result<Segment> {
    let mut min = Real::INFINITY;
    let dt = sim.scenario().dt;
    for _ in 0..config.interval {
        ActionKind::NullSpeedDiscrete.phi_dot(sim.jacobian(), &[Real::from(decision)], sim.scenario().phi_max, phi)?;
        let v_dev = shift_rate(rate, config.directions, sim.shift(), dt);
        let period = sim.advance_relaxed(phi, v_dev)?;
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
    let start = sim.snapshot();
    search(&mut sim, &start, config, None)
}

/// Plans at most `levels` decisions ahead from `start` (a snapshot of `sim`'s scenario): the plan of
/// the node that reached success soonest found, else of the best node after `levels` decisions (its
/// `success` says it survived them), else of the one that failed latest, in the relaxed regime
/// preferring a failure without a collision (leaving the tube) to any collision. `mpc` replans by it.
///
/// # Errors
/// The configuration's and the simulator's errors.
pub fn plan_horizon(sim: &mut Simulator, start: &Snapshot, config: &ClairvoyantConfig, levels: usize) -> Result<Plan> {
    config.validate()?;
    search(sim, start, config, Some(levels.max(1)))
}

/// The beam search from `start`, to the scenario's end (`levels` none) or `levels` decisions ahead.
fn search(sim: &mut Simulator, start: &Snapshot, config: &ClairvoyantConfig, levels: Option<usize>) -> Result<Plan> {
    sim.restore(start)?;
    let scenario = sim.scenario();
    let safe = scenario.geometry.safe_distance;
    let relaxed = scenario.delta > 0.0;
    let cap = 2.0 * safe;
    // At delta = 0 the shift rate is ignored: one rate index.
    let rates = if relaxed { 1 + config.directions } else { 1 };
    let n = sim.robot().joints();
    let mut phi = JointVector::zeros(n);
    let clearance = sim.clearances().min_clearance();
    let mut beam = vec![Node {
        snapshot: start.clone(),
        decisions: Vec::new(),
        rates: Vec::new(),
        clearance,
        min_clearance: clearance,
    }];
    let mut finished: Option<Node> = None;
    // The failed plan kept when nothing succeeds: the one that ran longest; in the relaxed regime one
    // that ends without a collision (out of the tube, or out of steps) before any that collides.
    let mut longest: Option<(bool, usize, Vec<i8>, Vec<u8>)> = None;
    let mut expanded = 0;
    let mut level = 0;
    while !beam.is_empty() && levels.is_none_or(|l| level < l) {
        level += 1;
        let mut next: BTreeMap<Vec<i64>, Node> = BTreeMap::new();
        for node in &beam {
            for decision in [-1i8, 0, 1] {
                for rate in 0..rates as u8 {
                    sim.restore(&node.snapshot)?;
                    expanded += 1;
                    let mut decisions = node.decisions.clone();
                    decisions.push(decision);
                    let mut chosen = node.rates.clone();
                    chosen.push(rate);
                    let (min, ended) = match segment(sim, decision, rate, config, &mut phi)? {
                        Segment::Alive(min, ended) => (min, ended),
                        failed => {
                            let safe_end =
                                relaxed && matches!(failed, Segment::Failed) && !sim.relaxed_track().collided;
                            let better = longest
                                .as_ref()
                                .is_none_or(|(kept_safe, steps, _, _)| (safe_end, sim.steps()) > (*kept_safe, *steps));
                            if better {
                                longest = Some((safe_end, sim.steps(), decisions, chosen));
                            }
                            continue;
                        }
                    };
                    let child = Node {
                        snapshot: sim.snapshot(),
                        clearance: sim.clearances().min_clearance(),
                        min_clearance: node.min_clearance.min(min),
                        decisions,
                        rates: chosen,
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
                    let keep = match next.get(&key) {
                        // Both clear by the cap in the relaxed regime: the one nearer its path.
                        Some(kept) if relaxed && kept.clearance.min(cap) == child.clearance.min(cap) => {
                            kept.snapshot.shift.norm() <= child.snapshot.shift.norm()
                        }
                        Some(kept) => kept.clearance >= child.clearance,
                        None => false,
                    };
                    if !keep {
                        next.insert(key, child);
                    }
                }
            }
        }
        let mut nodes: Vec<Node> = next.into_values().collect();
        nodes.sort_by(|a, b| {
            b.clearance
                .min(cap)
                .total_cmp(&a.clearance.min(cap))
                .then(a.snapshot.shift.norm().total_cmp(&b.snapshot.shift.norm()))
                .then(b.min_clearance.total_cmp(&a.min_clearance))
        });
        nodes.truncate(config.beam);
        beam = nodes;
        if finished.is_some() && (beam.is_empty() || levels.is_some()) {
            break;
        }
    }
    let done = |f: Node, success: bool| Plan {
        interval: config.interval,
        decisions: f.decisions,
        rates: f.rates,
        directions: config.directions,
        success,
        safe: true,
        min_clearance: f.min_clearance,
        steps: f.snapshot.steps,
        expanded,
    };
    if let Some(f) = finished {
        return Ok(done(f, true));
    }
    if levels.is_some()
        && let Some(best) = beam.into_iter().next()
    {
        return Ok(done(best, true));
    }
    let (safe, steps, decisions, rates) = longest.unwrap_or((false, start.steps, Vec::new(), Vec::new()));
    Ok(Plan {
        interval: config.interval,
        decisions,
        rates,
        directions: config.directions,
        success: false,
        safe,
        min_clearance: 0.0,
        steps,
        expanded,
    })
}

/// Writes the relaxed command of a search's decision at `observation`: full speed along the null
/// vector by `decision` (`-1`, `0`, `+1`), and the shift rate of index `rate` among `1 + directions`
/// ([`shift_rate`]).
///
/// # Errors
/// As [`ActionKind::phi_dot`].
pub fn relaxed_command(
    observation: &Observation<'_>,
    decision: i8,
    rate: u8,
    directions: usize,
    phi_dot: &mut JointVector,
    v_dev: &mut Vec2,
) -> spacebot_planner::Result<()> {
    *v_dev = shift_rate(rate, directions, observation.shift, observation.step.dt);
    ActionKind::NullSpeedDiscrete.phi_dot(observation.jacobian, &[Real::from(decision)], observation.phi_max, phi_dot)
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
/// first settings' failed plan, in the relaxed regime the first that fails without a collision if
/// any does (its `expanded` counts every search).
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
        // In the relaxed regime, with no success, a failure that touches nothing before one that does.
        if next.success || (scenario.delta > 0.0 && next.safe && !best.safe) {
            best = next;
        }
        best.expanded = expanded;
    }
    Ok(best)
}

/// The settings the `relaxed-clairvoyant` policy tries in turn: `clairvoyant`'s two null-space
/// searches judged by the relaxed rule (any success is achievable), then four shift directions, whose
/// failed plan leaves the tube rather than collide where it can (docs/decisions.md, "The relaxed
/// planners": the directions solved nothing more on development episodes).
pub fn relaxed_yardstick_settings() -> Vec<ClairvoyantConfig> {
    let mut settings = yardstick_settings();
    settings.push(ClairvoyantConfig { directions: 4, ..ClairvoyantConfig::default() });
    settings
}

/// The clairvoyant planner as a policy (`clairvoyant`, `relaxed-clairvoyant`): at the first step it
/// plans the observed scenario from its start (with each of its settings in turn until one succeeds,
/// [`plan_any`]), then replays the plan's relaxed commands. Its first step carries the whole planning
/// time.
#[derive(Debug, Clone)]
pub struct Clairvoyant {
    name: &'static str,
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
        Self { name: "clairvoyant", settings, plan: None, step: 0 }
    }

    /// `relaxed-clairvoyant`: [`relaxed_yardstick_settings`].
    pub fn relaxed() -> Self {
        Self { name: "relaxed-clairvoyant", ..Self::with_settings(relaxed_yardstick_settings()) }
    }

    /// The plan of the current episode, once made.
    pub fn plan(&self) -> Option<&Plan> {
        self.plan.as_ref()
    }
}

impl NullSpacePolicy for Clairvoyant {
    fn name(&self) -> &str {
        self.name
    }

    fn act(&mut self, observation: &Observation<'_>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        let mut v_dev = Vec2::zeros();
        self.act_relaxed(observation, phi_dot, &mut v_dev)
    }

    fn act_relaxed(
        &mut self,
        observation: &Observation<'_>,
        phi_dot: &mut JointVector,
        v_dev: &mut Vec2,
    ) -> spacebot_planner::Result<()> {
        if self.plan.is_none() {
            let made = plan_any(observation.scenario, &self.settings)
                .map_err(|e| spacebot_planner::Error::Policy { policy: self.name.into(), message: e.to_string() })?;
            self.plan = Some(made);
            self.step = 0;
        }
        let plan = self.plan.as_ref().expect("made above");
        let index = self.step / plan.interval;
        let decision = plan.decisions.get(index).copied().unwrap_or(0);
        let rate = plan.rates.get(index).copied().unwrap_or(0);
        self.step += 1;
        relaxed_command(observation, decision, rate, plan.directions, phi_dot, v_dev)
    }

    fn reset(&mut self) {
        self.plan = None;
        self.step = 0;
    }
}
