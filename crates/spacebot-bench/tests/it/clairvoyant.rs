//! The clairvoyant planner: its plans replay to what it reported, it finds the known escape of static
//! episodes the oracle solves, it beats standing still on moving episodes, and its fallback settings
//! keep the first success, replayed at that plan's own decision interval.

use spacebot_bench::clairvoyant::{Clairvoyant, ClairvoyantConfig, plan, plan_any};
use spacebot_bench::{Distribution, Feasibility, Oracle, OracleConfig, generate};
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::{NullSpacePolicy, Simulator};

fn paper() -> (FreeFloatingRobot, RobotGeometry) {
    (
        FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap(),
        RobotGeometry::new(GeometryConfig::default()).unwrap(),
    )
}

#[test]
fn a_plan_replays_to_what_the_search_reported() {
    let (robot, geometry) = paper();
    let description = ParameterSet::Paper.description();
    let set = generate(&robot, &geometry, Distribution::Moving, 6, 2, 51).unwrap();
    let config = ClairvoyantConfig { beam: 16, ..ClairvoyantConfig::default() };
    let mut successes = 0;
    for e in &set.episodes {
        let scenario = e.scenario(&description, 600);
        let planned = plan(&scenario, &config).unwrap();
        let mut policy = Clairvoyant::new(config);
        let mut sim = Simulator::new(scenario).unwrap();
        let (outcome, _) = sim.run(&mut policy).unwrap();
        assert_eq!(policy.plan(), Some(&planned), "the policy plans what plan() plans");
        assert_eq!(outcome.steps, planned.steps);
        assert_eq!(!outcome.collided(), planned.success);
        if planned.success {
            assert_eq!(outcome.min_clearance, planned.min_clearance, "bit for bit");
            successes += 1;
        }
        assert!(planned.expanded > 0);
    }
    assert!(successes > 0, "some moving episode is solved");
}

#[test]
fn the_planner_finds_the_oracles_escape_in_static_episodes() {
    // A static episode the oracle solves has a known escape: full speed one way along the curve. The
    // search (decisions every 0.5 s) finds a clearing plan for nearly every one.
    let (robot, geometry) = paper();
    let description = ParameterSet::Paper.description();
    let set = generate(&robot, &geometry, Distribution::Free, 60, 1, 52).unwrap();
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig::default()).unwrap();
    let config = ClairvoyantConfig { beam: 8, ..ClairvoyantConfig::default() };
    let (mut feasible, mut found) = (0, 0);
    for e in &set.episodes {
        let Feasibility::Feasible { steps, direction } = oracle.decide(&robot, &e.state(), &e.discs()).unwrap() else {
            continue;
        };
        if direction == 0 {
            continue;
        }
        feasible += 1;
        let planned = plan(&e.scenario(&description, 600), &config).unwrap();
        if planned.success {
            found += 1;
            // Standing still never clears a static episode, so the plan moves; it needs about the
            // oracle's time at full speed (its own decisions come every 5 steps).
            assert!(planned.decisions.iter().any(|d| *d != 0));
            assert!(planned.steps <= steps + 2 * config.interval + 5, "{} vs oracle {steps}", planned.steps);
        }
    }
    assert!(feasible >= 20, "{feasible}");
    assert!(found * 100 >= feasible * 95, "found {found} of {feasible}");
}

#[test]
fn bad_settings_are_refused() {
    let scenario = spacebot_planner::Scenario::paper_dynamic();
    for config in [
        ClairvoyantConfig { interval: 0, ..ClairvoyantConfig::default() },
        ClairvoyantConfig { beam: 0, ..ClairvoyantConfig::default() },
        ClairvoyantConfig { q_bin: f64::NAN, ..ClairvoyantConfig::default() },
        ClairvoyantConfig { attitude_bin: -1.0, ..ClairvoyantConfig::default() },
    ] {
        assert!(plan(&scenario, &config).is_err());
    }
    assert_eq!(
        NullSpacePolicy::<spacebot_planner::kind::Planar>::name(&Clairvoyant::new(ClairvoyantConfig::default())),
        "clairvoyant"
    );
}

#[test]
fn the_fallback_keeps_the_first_success_and_replays_it_at_its_own_interval() {
    let (robot, geometry) = paper();
    let description = ParameterSet::Paper.description();
    let set = generate(&robot, &geometry, Distribution::Moving, 12, 1, 53).unwrap();
    // A greedy search first (one node, a decision every period), then a beam with another interval.
    let narrow = ClairvoyantConfig { beam: 1, interval: 1, ..ClairvoyantConfig::default() };
    let wide = ClairvoyantConfig { beam: 16, interval: 4, ..ClairvoyantConfig::default() };
    let mut rescued = 0;
    for e in &set.episodes {
        let scenario = e.scenario(&description, 600);
        let (first, second) = (plan(&scenario, &narrow).unwrap(), plan(&scenario, &wide).unwrap());
        let any = plan_any(&scenario, &[narrow, wide]).unwrap();
        if first.success {
            assert_eq!(any, first, "a success of the first settings is kept as it is");
        } else {
            assert_eq!(any.success, second.success);
            assert_eq!(any.expanded, first.expanded + second.expanded, "every search counted");
            if second.success {
                assert_eq!((any.interval, &any.decisions), (4, &second.decisions));
                rescued += 1;
            } else {
                assert_eq!(any.decisions, first.decisions, "with no success, the first failed plan");
            }
        }
        // The policy replays the kept plan at its interval to what the search reported.
        let mut policy = Clairvoyant::with_settings(vec![narrow, wide]);
        let (outcome, _) = Simulator::new(scenario).unwrap().run(&mut policy).unwrap();
        assert_eq!(!outcome.collided(), any.success);
        if any.success {
            assert_eq!(outcome.min_clearance, any.min_clearance, "bit for bit");
        }
    }
    assert!(rescued > 0, "the wider search solves some episode the one-node beam misses");
    let scenario = spacebot_planner::Scenario::paper_dynamic();
    assert!(plan_any(&scenario, &[]).is_err(), "no settings: an error, not a panic");
}
