//! The strong classical baselines and the safety shield, each against what it is specified to do.

use spacebot_bench::baselines::{full_speed, min_clearance_rate};
use spacebot_bench::{
    Distribution, Episode, Feasibility, GpmSteepest, Oracle, OracleConfig, OraclePlanner, Potential, Reversal, Shield,
    Sweep, SweepConfig, WayEnd, evaluate, generate,
};
use spacebot_dyn::math::{JointVector, Matrix2xN, Real};
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::{NullSpacePolicy, Observation, Outcome, Scenario, Simulator, ZeroPolicy};

fn paper() -> (FreeFloatingRobot, RobotGeometry) {
    (
        FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap(),
        RobotGeometry::new(GeometryConfig::default()).unwrap(),
    )
}

fn simulator(e: &Episode) -> Simulator {
    let centres: Vec<_> = e.discs().iter().map(|d| d.center).collect();
    Simulator::new(Scenario::hold(ParameterSet::Paper.description(), e.state(), &centres, 600)).unwrap()
}

fn run(e: &Episode, policy: &mut dyn NullSpacePolicy) -> Outcome {
    simulator(e).run(policy).unwrap().0
}

/// Full speed the way that lowers the smallest clearance: the worst a policy can do.
#[derive(Clone)]
struct Dive {
    point_jacobian: Matrix2xN,
    gradient: JointVector,
}

impl Dive {
    fn new() -> Self {
        Self { point_jacobian: Matrix2xN::zeros(3), gradient: JointVector::zeros(3) }
    }
}

impl NullSpacePolicy for Dive {
    fn name(&self) -> &str {
        "dive"
    }
    fn act(&mut self, o: &Observation<'_>, phi: &mut JointVector) -> spacebot_planner::Result<()> {
        let rate = min_clearance_rate(o, &mut self.point_jacobian, &mut self.gradient)?;
        full_speed(o.jacobian, if rate > 0.0 { -1 } else { 1 }, o.phi_max, phi)
    }
}

#[test]
fn full_speed_is_the_box_corner_along_the_null_vector() {
    let (robot, geometry) = paper();
    let set = generate(&robot, &geometry, Distribution::Free, 5, 1, 11).unwrap();
    for e in &set.episodes {
        let sim = simulator(e);
        let o = sim.observation();
        let n = o.jacobian.null_vector().unwrap();
        let mut phi = JointVector::zeros(3);
        for direction in [1i8, -1] {
            full_speed(o.jacobian, direction, o.phi_max, &mut phi).unwrap();
            for j in 0..3 {
                assert_eq!(phi[j], Real::from(direction) * o.phi_max * n[j].signum());
            }
            // Its projection moves along +-n at phi_max ||n||_1.
            let moved = o.jacobian.null_projector() * &phi;
            let along = moved.dot(&n);
            assert!((along - Real::from(direction) * o.phi_max * n.lp_norm(1)).abs() < 1e-12);
        }
        full_speed(o.jacobian, 0, o.phi_max, &mut phi).unwrap();
        assert_eq!(phi.amax(), 0.0);
    }
}

#[test]
fn gpm_steepest_moves_the_way_its_objective_rises() {
    let (robot, geometry) = paper();
    let set = generate(&robot, &geometry, Distribution::Free, 40, 1, 12).unwrap();
    let mut checked = 0;
    for e in &set.episodes {
        // One control period each way: the steepest-ascent way must raise the smallest clearance more
        // than the other (the minimum's gradient, away from ties between components).
        let mut sim = simulator(e);
        let mut policy = GpmSteepest::new(Potential::MinClearance, 3);
        let mut phi = JointVector::zeros(3);
        policy.act(&sim.observation(), &mut phi).unwrap();
        if phi.amax() == 0.0 {
            continue;
        }
        let before = sim.clearances().min_clearance();
        sim.advance(&phi).unwrap();
        let chosen = sim.clearances().min_clearance();
        let mut other = simulator(e);
        other.advance(&(-&phi)).unwrap();
        let opposite = other.clearances().min_clearance();
        let gap = (chosen - before).abs().max((opposite - before).abs());
        if gap > 1e-4 {
            assert!(chosen > opposite, "episode {:?}: chosen {chosen} opposite {opposite}", e.q);
            checked += 1;
        }
    }
    assert!(checked >= 20, "only {checked} episodes checked");
    assert_eq!(GpmSteepest::new(Potential::Barrier, 3).name(), "gpm-steepest");
    assert_eq!(GpmSteepest::new(Potential::MinClearance, 3).name(), "gpm-steepest-min");
}

/// Episodes where the way the smallest clearance first rises ends at a joint limit and the other way
/// clears: where `sweep` must turn at the limit.
fn limit_then_clear(count: usize) -> Vec<(Episode, i8)> {
    let (robot, geometry) = paper();
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig::default()).unwrap();
    let mut found = Vec::new();
    for seed in 100..140 {
        let set = generate(&robot, &geometry, Distribution::Free, 100, 1, seed).unwrap();
        for e in set.episodes {
            let mut sweep = Sweep::new(SweepConfig::default(), 3);
            let sim = simulator(&e);
            let mut phi = JointVector::zeros(3);
            sweep.act(&sim.observation(), &mut phi).unwrap();
            let greedy = sweep.direction();
            let (state, discs) = (e.state(), e.discs());
            if oracle.walk_way(&robot, &state, &discs, greedy).unwrap() == WayEnd::JointLimit
                && matches!(oracle.walk_way(&robot, &state, &discs, -greedy).unwrap(), WayEnd::Clear(_))
            {
                found.push((e, greedy));
                if found.len() == count {
                    return found;
                }
            }
        }
    }
    found
}

#[test]
fn sweep_reverses_once_at_a_joint_limit_and_then_clears() {
    let episodes = limit_then_clear(5);
    assert!(episodes.len() >= 3, "only {} episodes found", episodes.len());
    for (e, greedy) in &episodes {
        let mut sweep = Sweep::new(SweepConfig { patience: 10_000, fall_fraction: 0.0, ..SweepConfig::default() }, 3);
        let outcome = run(e, &mut sweep);
        assert_eq!(sweep.reversal(), Some(Reversal::JointLimit), "episode {:?}", e.q);
        assert_eq!(sweep.direction(), -greedy);
        assert!(outcome.success(), "episode {:?}: {:?}", e.q, outcome.termination);
    }
}

#[test]
fn sweep_reverses_when_the_clearance_falls_below_the_fraction_or_stalls() {
    let (robot, geometry) = paper();
    let set = generate(&robot, &geometry, Distribution::Free, 200, 1, 13).unwrap();
    let (mut falling, mut stalled) = (0, 0);
    for e in &set.episodes {
        // A sweep that starts the wrong way (it dives first): only the falling rule can save it.
        let mut sweep = Sweep::new(SweepConfig { patience: 10_000, ..SweepConfig::default() }, 3);
        let mut sim = simulator(e);
        let mut phi = JointVector::zeros(3);
        let start = sim.clearances().min_clearance();
        let mut dive = Dive::new();
        let mut mins = vec![start];
        for _ in 0..600 {
            if sim.termination(None).is_some() {
                break;
            }
            let o = sim.observation();
            sweep.act(&o, &mut phi).unwrap();
            if sweep.reversal().is_some() {
                break;
            }
            dive.act(&o, &mut phi).unwrap();
            sim.advance(&phi).unwrap();
            mins.push(sim.clearances().min_clearance());
        }
        if sweep.reversal() == Some(Reversal::Falling) {
            let (last, before) = (mins[mins.len() - 1], mins[mins.len() - 2]);
            assert!(last < before && last < 0.5 * start, "{last} {before} {start}");
            // It did not fire earlier: at every earlier step the rule was false.
            for w in mins[..mins.len() - 1].windows(2) {
                assert!(!(w[1] < w[0] && w[1] < 0.5 * start));
            }
            falling += 1;
        }
        // Patience: shown the same observation again and again (the summed clearance flat, the stall
        // and falling rules off), it reverses after exactly `patience` steps.
        let mut patient = Sweep::new(SweepConfig { patience: 7, fall_fraction: 0.0, stall_fraction: 0.0 }, 3);
        let still = simulator(e);
        let o = still.observation();
        for step in 0..8 {
            patient.act(&o, &mut phi).unwrap();
            assert_eq!(patient.reversal().is_some(), step >= 7, "step {step}");
        }
        if patient.reversal() == Some(Reversal::Stalled) {
            stalled += 1;
        }
    }
    assert!(falling >= 10, "only {falling} episodes reversed by the falling rule");
    assert_eq!(stalled, set.episodes.len());
}

#[test]
fn oracle_planner_solves_what_the_oracle_calls_feasible() {
    let (robot, geometry) = paper();
    let set = generate(&robot, &geometry, Distribution::Free, 500, 1, 14).unwrap();
    let mut planner = OraclePlanner::new(OracleConfig::default());
    let result = evaluate(&ParameterSet::Paper.description(), &set, &mut planner, 600, |_, _| {}).unwrap();
    let missed = result.outcomes.iter().filter(|o| o.feasible == Some(true) && !o.success).count();
    assert!(
        missed as Real <= 0.005 * result.oracle_feasible as Real,
        "missed {missed} of {} feasible",
        result.oracle_feasible
    );
    assert_eq!(result.collisions, 0, "it stands still where no way clears");
    // The plan is the oracle's way.
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig::default()).unwrap();
    for e in set.episodes.iter().take(30) {
        let sim = simulator(e);
        let mut phi = JointVector::zeros(3);
        planner.reset();
        planner.act(&sim.observation(), &mut phi).unwrap();
        let want = match oracle.decide(&robot, &e.state(), &e.discs()).unwrap() {
            Feasibility::Feasible { direction, .. } => direction,
            Feasibility::Infeasible => 0,
        };
        assert_eq!(planner.plan(), Some(want));
    }
}

#[test]
fn the_shield_never_lets_a_clearance_fall_below_its_floor() {
    let (robot, geometry) = paper();
    let set = generate(&robot, &geometry, Distribution::Free, 150, 1, 15).unwrap();
    let floor = 0.002;
    let (mut dove_in, mut held) = (0, 0);
    for e in &set.episodes {
        let start = simulator(e).clearances().min_clearance();
        let bare = run(e, &mut Dive::new());
        let mut shield = Shield::new(Dive::new(), floor).unwrap();
        let shielded = run(e, &mut shield);
        assert!(!shielded.collided(), "episode {:?} collided behind the shield", e.q);
        assert!(
            shielded.min_clearance >= floor.min(start) - 1e-9,
            "episode {:?}: min clearance {} (start {start})",
            e.q,
            shielded.min_clearance
        );
        dove_in += usize::from(bare.collided());
        held += usize::from(bare.collided() && shield.interventions().0 > 0);
    }
    // The test could fail: unshielded, the same policy collides.
    assert!(dove_in >= 50, "the dive collided in only {dove_in} episodes");
    assert_eq!(held, dove_in);
}

#[test]
fn the_shield_passes_a_safe_command_through_and_rejects_a_bad_floor() {
    let (robot, geometry) = paper();
    let set = generate(&robot, &geometry, Distribution::Free, 20, 1, 16).unwrap();
    for e in &set.episodes {
        let mut shield = Shield::new(ZeroPolicy, 0.002).unwrap();
        let mut plain = ZeroPolicy;
        let (a, b) = (run(e, &mut shield), run(e, &mut plain));
        assert_eq!((a.termination, a.steps, a.min_clearance), (b.termination, b.steps, b.min_clearance));
        assert_eq!(shield.interventions().0, 0);
        assert_eq!(shield.name(), "shield:none");
    }
    assert!(Shield::new(ZeroPolicy, Real::NAN).is_err());
    assert!(Shield::new(ZeroPolicy, -1.0).is_err());
}
