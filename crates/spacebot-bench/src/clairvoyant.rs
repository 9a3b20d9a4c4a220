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
//! `directions` directions evenly spaced from +x (in space the six axis directions,
//! [`shift_rate_in`]). Nodes merge on the same bins (the shift is not
//! binned: the beam keeps the null-space search's variety), and among nodes of equal capped
//! clearance the one nearer its path is kept and goes first. With no directions it is the
//! null-space search judged by the relaxed rule (the shift stays zero). [`plan_horizon`] searches a
//! given number of decisions ahead from a snapshot, and [`first_command`] does so in kept buffers
//! ([`SearchWork`]) without allocating: `mpc`'s replanning ([`crate::mpc`]).
//!
//! The search is deterministic (children merged in the order of their bins, survivors ranked with
//! ties broken by bin), so a
//! scenario always gets the same plan. Every plan is the simulator's own run (the search steps the same simulator the evaluation runs),
//! so its reported outcome is what replaying it gives (tested). Its success is achievable, but not a
//! bound: a policy deciding every period may solve what a coarser plan misses.

use spacebot_dyn::math::{JointVector, Real};
use spacebot_planner::kind::{Planar, Point, RobotKind};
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

/// The shift-rate grid of the searches (in the planner, where a learned relaxed action can use it).
pub use spacebot_planner::relaxed::{shift_rate, shift_rate_in};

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

/// The entries of a merge key: the joint angles' bins and the attitude's.
const KEY_LEN: usize = spacebot_dyn::MAX_JOINTS + 1;

/// A node of the beam.
struct Node<K: RobotKind> {
    snapshot: Snapshot<K>,
    decisions: Vec<i8>,
    rates: Vec<u8>,
    clearance: Real,
    min_clearance: Real,
    /// The merge bins (unused entries zero).
    key: [i64; KEY_LEN],
}

impl<K: RobotKind> Node<K> {
    /// A node at `start` with room for `depth` decisions.
    fn new(start: &Snapshot<K>, depth: usize) -> Self {
        Self {
            snapshot: start.clone(),
            decisions: Vec::with_capacity(depth),
            rates: Vec::with_capacity(depth),
            clearance: 0.0,
            min_clearance: 0.0,
            key: [0; KEY_LEN],
        }
    }

    /// Takes `parent`'s plan followed by (`decision`, `rate`), in its own buffers.
    fn extend(&mut self, parent: &Self, decision: i8, rate: u8) {
        self.decisions.clear();
        self.decisions.extend_from_slice(&parent.decisions);
        self.decisions.push(decision);
        self.rates.clear();
        self.rates.extend_from_slice(&parent.rates);
        self.rates.push(rate);
    }

    /// Becomes a copy of `src`, without allocating when its buffers are large enough.
    fn copy_from(&mut self, src: &Self) {
        let (to, from) = (&mut self.snapshot, &src.snapshot);
        K::copy_state(&from.state, &mut to.state);
        to.qdot.copy_from(&from.qdot);
        (to.time, to.steps, to.shift, to.track) = (from.time, from.steps, from.shift, from.track);
        self.decisions.clear();
        self.decisions.extend_from_slice(&src.decisions);
        self.rates.clear();
        self.rates.extend_from_slice(&src.rates);
        (self.clearance, self.min_clearance, self.key) = (src.clearance, src.min_clearance, src.key);
    }
}

/// The buffers of the search, kept between searches: once they have grown to a search's size (or
/// were reserved for it, [`SearchWork::reserve`]), searching again allocates nothing. `mpc` keeps
/// one.
#[derive(Default)]
pub struct SearchWork<K: RobotKind = Planar> {
    /// The beam, its first `live` nodes in play.
    beam: Vec<Node<K>>,
    live: usize,
    /// The children of a level, the first `born` in play.
    children: Vec<Node<K>>,
    born: usize,
    /// Children's indices: sorted by bin, then the survivors of each bin.
    order: Vec<usize>,
    kept: Vec<usize>,
    /// The best node that reached success, and the failed plan kept when none does (`failed_safe`:
    /// it ends without a collision).
    finished: Option<Node<K>>,
    has_finished: bool,
    failed: Option<Node<K>>,
    has_failed: bool,
    failed_safe: bool,
    phi: JointVector,
    expanded: usize,
}

impl<K: RobotKind> SearchWork<K> {
    /// Buffers for searches from states like `start` with `config` and at most `levels` decisions:
    /// every node the search can hold, so that it allocates nothing.
    pub fn reserve(&mut self, start: &Snapshot<K>, config: &ClairvoyantConfig, levels: usize) {
        let children = config.beam * 3 * (1 + config.directions);
        let grow = |nodes: &mut Vec<Node<K>>, count: usize| {
            for node in nodes.iter_mut() {
                at_least(&mut node.decisions, levels);
                at_least(&mut node.rates, levels);
            }
            while nodes.len() < count {
                nodes.push(Node::new(start, levels));
            }
        };
        grow(&mut self.beam, config.beam.max(1));
        grow(&mut self.children, children);
        at_least(&mut self.order, children);
        at_least(&mut self.kept, children);
        for slot in [&mut self.finished, &mut self.failed] {
            match slot {
                Some(node) => {
                    at_least(&mut node.decisions, levels);
                    at_least(&mut node.rates, levels);
                }
                None => *slot = Some(Node::new(start, levels)),
            }
        }
        if self.phi.len() != start.qdot.len() {
            self.phi = JointVector::zeros(start.qdot.len());
        }
    }

    /// The node a finished search chose: the success, else the best surviving node of a search with a
    /// horizon, else the failed plan kept (none: no plan at all); and whether it succeeded.
    fn chosen(&self, horizon: bool) -> (Option<&Node<K>>, bool) {
        if self.has_finished {
            (self.finished.as_ref(), true)
        } else if horizon && self.live > 0 {
            (self.beam.first(), true)
        } else if self.has_failed {
            (self.failed.as_ref(), false)
        } else {
            (None, false)
        }
    }
}

/// Grows `v`'s capacity to at least `capacity` (nothing when it has that already).
fn at_least<T>(v: &mut Vec<T>, capacity: usize) {
    if v.capacity() < capacity {
        v.reserve(capacity - v.len());
    }
}

/// The nodes' order in the beam: larger current clearance saturated at `cap`, then nearer the path,
/// then larger smallest clearance so far.
fn rank<K: RobotKind>(a: &Node<K>, b: &Node<K>, cap: Real) -> std::cmp::Ordering {
    b.clearance
        .min(cap)
        .total_cmp(&a.clearance.min(cap))
        .then(a.snapshot.shift.length().total_cmp(&b.snapshot.shift.length()))
        .then(b.min_clearance.total_cmp(&a.min_clearance))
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
fn segment<K: RobotKind>(
    sim: &mut Simulator<K>,
    decision: i8,
    rate: u8,
    config: &ClairvoyantConfig,
    phi: &mut JointVector,
) -> Result<Segment> {
    let mut min = Real::INFINITY;
    let dt = sim.scenario().dt;
    for _ in 0..config.interval {
        let phi_max = sim.scenario().phi_max;
        ActionKind::NullSpeedDiscrete.phi_dot_in::<K>(sim.jacobian(), &[Real::from(decision)], phi_max, phi)?;
        let v_dev = shift_rate_in::<K>(rate, config.directions, sim.shift(), dt)?;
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
pub fn plan<K: RobotKind>(scenario: &Scenario<K>, config: &ClairvoyantConfig) -> Result<Plan> {
    config.validate()?;
    let mut sim = Simulator::new(scenario.clone())?;
    let start = sim.snapshot();
    let mut work = SearchWork::<K>::default();
    search(&mut work, &mut sim, &start, config, None)?;
    Ok(plan_of(&work, config, start.steps, false))
}

/// Plans at most `levels` decisions ahead from `start` (a snapshot of `sim`'s scenario): the plan of
/// the node that reached success soonest found, else of the best node after `levels` decisions (its
/// `success` says it survived them), else of the one that failed latest, in the relaxed regime
/// preferring a failure without a collision (leaving the tube) to any collision.
///
/// # Errors
/// The configuration's and the simulator's errors.
pub fn plan_horizon<K: RobotKind>(
    sim: &mut Simulator<K>,
    start: &Snapshot<K>,
    config: &ClairvoyantConfig,
    levels: usize,
) -> Result<Plan> {
    let mut work = SearchWork::<K>::default();
    first_command(&mut work, sim, start, config, levels)?;
    Ok(plan_of(&work, config, start.steps, true))
}

/// [`plan_horizon`] into `work`, returning only the plan's first decision, its rate index and whether
/// the plan survives: `mpc`'s replanning, which allocates nothing once `work` is reserved
/// ([`SearchWork::reserve`]).
///
/// # Errors
/// The configuration's and the simulator's errors.
pub fn first_command<K: RobotKind>(
    work: &mut SearchWork<K>,
    sim: &mut Simulator<K>,
    start: &Snapshot<K>,
    config: &ClairvoyantConfig,
    levels: usize,
) -> Result<(i8, u8, bool)> {
    config.validate()?;
    search(work, sim, start, config, Some(levels.max(1)))?;
    let (node, success) = work.chosen(true);
    let first =
        node.map_or((0, 0), |n| (n.decisions.first().copied().unwrap_or(0), n.rates.first().copied().unwrap_or(0)));
    Ok((first.0, first.1, success))
}

/// The plan a search in `work` chose.
fn plan_of<K: RobotKind>(work: &SearchWork<K>, config: &ClairvoyantConfig, start_steps: usize, horizon: bool) -> Plan {
    let (node, success) = work.chosen(horizon);
    let base = Plan {
        interval: config.interval,
        decisions: Vec::new(),
        rates: Vec::new(),
        directions: config.directions,
        success,
        safe: success || (work.has_failed && work.failed_safe),
        min_clearance: 0.0,
        steps: start_steps,
        expanded: work.expanded,
    };
    match node {
        Some(n) => Plan {
            decisions: n.decisions.clone(),
            rates: n.rates.clone(),
            min_clearance: if success { n.min_clearance } else { 0.0 },
            steps: n.snapshot.steps,
            ..base
        },
        None => base,
    }
}

/// The beam search from `start`, to the scenario's end (`levels` none) or `levels` decisions ahead,
/// in `work`'s buffers.
fn search<K: RobotKind>(
    work: &mut SearchWork<K>,
    sim: &mut Simulator<K>,
    start: &Snapshot<K>,
    config: &ClairvoyantConfig,
    levels: Option<usize>,
) -> Result<()> {
    sim.restore(start)?;
    work.reserve(start, config, levels.unwrap_or(0));
    let scenario = sim.scenario();
    let safe = scenario.geometry.safe_distance;
    let relaxed = scenario.delta > 0.0;
    let cap = 2.0 * safe;
    // At delta = 0 the shift rate is ignored: one rate index.
    let rates = if relaxed { 1 + config.directions } else { 1 };
    let joints = K::joints(sim.robot());
    let SearchWork {
        beam,
        live,
        children,
        born,
        order,
        kept,
        finished,
        has_finished,
        failed,
        has_failed,
        failed_safe,
        phi,
        expanded,
    } = work;
    let (finished, failed) = (finished.as_mut().expect("reserved"), failed.as_mut().expect("reserved"));
    let clearance = K::min_clearance(sim.clearances());
    {
        let root = &mut beam[0];
        sim.snapshot_into(&mut root.snapshot);
        root.decisions.clear();
        root.rates.clear();
        (root.clearance, root.min_clearance) = (clearance, clearance);
    }
    (*live, *has_finished, *has_failed, *failed_safe, *expanded) = (1, false, false, false, 0);
    let mut level = 0;
    while *live > 0 && levels.is_none_or(|l| level < l) {
        level += 1;
        *born = 0;
        for p in 0..*live {
            let parent = &beam[p];
            for decision in [-1i8, 0, 1] {
                for rate in 0..rates as u8 {
                    sim.restore(&parent.snapshot)?;
                    *expanded += 1;
                    let (min, ended) = match segment(sim, decision, rate, config, phi)? {
                        Segment::Alive(min, ended) => (min, ended),
                        outcome => {
                            let safe_end =
                                relaxed && matches!(outcome, Segment::Failed) && !sim.relaxed_track().collided;
                            if !*has_failed || (safe_end, sim.steps()) > (*failed_safe, failed.snapshot.steps) {
                                failed.extend(parent, decision, rate);
                                failed.snapshot.steps = sim.steps();
                                (*has_failed, *failed_safe) = (true, safe_end);
                            }
                            continue;
                        }
                    };
                    if *born == children.len() {
                        children.push(Node::new(start, level));
                    }
                    let child = &mut children[*born];
                    sim.snapshot_into(&mut child.snapshot);
                    child.extend(parent, decision, rate);
                    child.clearance = K::min_clearance(sim.clearances());
                    child.min_clearance = parent.min_clearance.min(min);
                    if ended {
                        if !*has_finished || child.min_clearance > finished.min_clearance {
                            finished.copy_from(child);
                            *has_finished = true;
                        }
                        continue;
                    }
                    let state = &child.snapshot.state;
                    child.key = [0; KEY_LEN];
                    for (k, q) in child.key.iter_mut().zip(K::q(state).iter()) {
                        *k = (q / config.q_bin).floor() as i64;
                    }
                    child.key[joints] = (K::attitude_key(state) / config.attitude_bin).floor() as i64;
                    *born += 1;
                }
            }
        }
        // Merge the children of equal bins (in the order they were made, as a map of bins would),
        // then rank the survivors; their bins are distinct, so ordering ties by bin is the stable order.
        order.clear();
        order.extend(0..*born);
        order.sort_unstable_by(|&a, &b| children[a].key.cmp(&children[b].key).then(a.cmp(&b)));
        kept.clear();
        for &i in order.iter() {
            let child = &children[i];
            match kept.last_mut() {
                Some(last) if children[*last].key == child.key => {
                    let held = &children[*last];
                    // Both clear by the cap in the relaxed regime: the one nearer its path.
                    let keep = if relaxed && held.clearance.min(cap) == child.clearance.min(cap) {
                        held.snapshot.shift.length() <= child.snapshot.shift.length()
                    } else {
                        held.clearance >= child.clearance
                    };
                    if !keep {
                        *last = i;
                    }
                }
                _ => kept.push(i),
            }
        }
        kept.sort_unstable_by(|&a, &b| {
            rank(&children[a], &children[b], cap).then_with(|| children[a].key.cmp(&children[b].key))
        });
        kept.truncate(config.beam);
        for (slot, &i) in kept.iter().enumerate() {
            if slot == beam.len() {
                beam.push(Node::new(start, level));
            }
            std::mem::swap(&mut beam[slot], &mut children[i]);
        }
        *live = kept.len();
        if *has_finished && (*live == 0 || levels.is_some()) {
            break;
        }
    }
    Ok(())
}

/// Writes the relaxed command of a search's decision at `observation`: full speed along the null
/// vector by `decision` (`-1`, `0`, `+1`), and the shift rate of index `rate` among `1 + directions`
/// ([`shift_rate`]).
///
/// # Errors
/// As [`ActionKind::phi_dot`].
pub fn relaxed_command<K: RobotKind>(
    observation: &Observation<'_, K>,
    decision: i8,
    rate: u8,
    directions: usize,
    phi_dot: &mut JointVector,
    v_dev: &mut K::Point,
) -> spacebot_planner::Result<()> {
    *v_dev = shift_rate_in::<K>(rate, directions, observation.shift, observation.step.dt)?;
    let phi_max = observation.phi_max;
    ActionKind::NullSpeedDiscrete.phi_dot_in::<K>(observation.jacobian, &[Real::from(decision)], phi_max, phi_dot)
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
pub fn plan_any<K: RobotKind>(scenario: &Scenario<K>, settings: &[ClairvoyantConfig]) -> Result<Plan> {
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
    relaxed_yardstick_settings_for::<Planar>()
}

/// [`relaxed_yardstick_settings`] for a kind of robot: in space the last search takes the six axis
/// directions ([`spacebot_planner::relaxed::directions_for`]).
pub fn relaxed_yardstick_settings_for<K: RobotKind>() -> Vec<ClairvoyantConfig> {
    let mut settings = yardstick_settings();
    let directions = spacebot_planner::relaxed::directions_for::<K>(4);
    settings.push(ClairvoyantConfig { directions, ..ClairvoyantConfig::default() });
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
        Self::relaxed_for::<Planar>()
    }

    /// `relaxed-clairvoyant` for a robot of kind `K`: [`relaxed_yardstick_settings_for`].
    pub fn relaxed_for<K: RobotKind>() -> Self {
        Self { name: "relaxed-clairvoyant", ..Self::with_settings(relaxed_yardstick_settings_for::<K>()) }
    }

    /// The plan of the current episode, once made.
    pub fn plan(&self) -> Option<&Plan> {
        self.plan.as_ref()
    }
}

impl<K: RobotKind> NullSpacePolicy<K> for Clairvoyant {
    fn name(&self) -> &str {
        self.name
    }

    fn act(&mut self, observation: &Observation<'_, K>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        let mut v_dev = K::Point::origin();
        self.act_relaxed(observation, phi_dot, &mut v_dev)
    }

    fn act_relaxed(
        &mut self,
        observation: &Observation<'_, K>,
        phi_dot: &mut JointVector,
        v_dev: &mut K::Point,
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
