//! The feasibility oracle, the episode distributions, and GPM judged against the oracle.

use nalgebra::{Vector2, Vector3};
use spacebot_bench::{
    Distribution, EpisodeSet, Error, Feasibility, Gpm, GpmConfig, Oracle, OracleConfig, evaluate, generate,
};
use spacebot_dyn::{FreeFloatingRobot, ParameterSet, RobotState};
use spacebot_geom::{Clearances, GeometryConfig, Obstacle, RobotGeometry};
use spacebot_planner::{Scenario, Simulator, Termination};

fn paper() -> (FreeFloatingRobot, RobotGeometry) {
    (
        FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap(),
        RobotGeometry::new(GeometryConfig::default()).unwrap(),
    )
}

#[test]
fn an_obstacle_near_the_end_effector_is_infeasible_and_a_clear_start_needs_no_steps() {
    let (robot, geometry) = paper();
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig::default()).unwrap();
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let ee = robot.frames(&state).unwrap().end_effector;
    // 0.012 m from the end-effector point: within d_s of a point no null-space motion can move.
    let near = [Obstacle::new(ee + Vector2::new(0.012, 0.0), 0.005).unwrap()];
    assert_eq!(oracle.decide(&robot, &state, &near).unwrap(), Feasibility::Infeasible);
    let far = [Obstacle::new(Vector2::new(0.5, 0.5), 0.005).unwrap()];
    assert_eq!(oracle.decide(&robot, &state, &far).unwrap(), Feasibility::Feasible { steps: 0, direction: 0 });
    assert_eq!(oracle.decide(&robot, &state, &[]).unwrap(), Feasibility::Feasible { steps: 0, direction: 0 });
}

/// The oracle's walk at the control rate through the planner: full speed along `direction` times `n`.
struct Walk(f64);

impl spacebot_planner::NullSpacePolicy for Walk {
    fn name(&self) -> &str {
        "walk"
    }
    fn act(
        &mut self,
        o: &spacebot_planner::Observation<'_>,
        phi: &mut spacebot_dyn::math::JointVector,
    ) -> spacebot_planner::Result<()> {
        let n = o.jacobian.null_vector()?;
        for j in 0..3 {
            phi[j] = self.0 * o.phi_max * n[j].signum();
        }
        Ok(())
    }
}

/// `e` walked one way in the simulator for up to 600 control steps.
fn replay(e: &spacebot_bench::Episode, direction: i8) -> (spacebot_planner::Outcome, spacebot_planner::Trace) {
    let centres: Vec<_> = e.discs().iter().map(|d| d.center).collect();
    let mut sim = Simulator::new(Scenario::hold(ParameterSet::Paper.description(), e.state(), &centres, 600)).unwrap();
    sim.run(&mut Walk(f64::from(direction))).unwrap()
}

#[test]
fn each_way_along_the_curve_ends_as_the_verdict_and_the_simulator_say() {
    use spacebot_bench::WayEnd;
    let (robot, geometry) = paper();
    let set = generate(&robot, &geometry, Distribution::Free, 40, 1, 7).unwrap();
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig::default()).unwrap();
    let (mut collisions, mut replayed) = (0, 0);
    for e in &set.episodes {
        let (state, discs) = (e.state(), e.discs());
        let ways = [1, -1].map(|d| oracle.walk_way(&robot, &state, &discs, d).unwrap());
        match oracle.decide(&robot, &state, &discs).unwrap() {
            Feasibility::Infeasible => assert!(ways.iter().all(|w| !matches!(w, WayEnd::Clear(_))), "{ways:?}"),
            Feasibility::Feasible { steps: 0, .. } => assert_eq!(ways, [WayEnd::Clear(0); 2]),
            Feasibility::Feasible { steps, direction } => {
                let chosen = ways[usize::from(direction == -1)];
                assert_eq!(chosen, WayEnd::Clear(steps), "the verdict's way");
                let other = ways[usize::from(direction == 1)];
                assert!(!matches!(other, WayEnd::Clear(s) if s < steps), "the verdict takes the shorter way");
            }
        }
        // A way the oracle's walk sees collide collides when replayed at the control rate too.
        for (way, d) in ways.iter().zip([1i8, -1]) {
            if *way == WayEnd::Collision {
                replayed += 1;
                collisions += usize::from(replay(e, d).0.termination == Termination::Collision);
            }
        }
    }
    assert!(replayed >= 10, "only {replayed} colliding ways");
    assert!(collisions * 10 >= replayed * 9, "{collisions} of {replayed} colliding ways collide in the simulator");
    let state = set.episodes[0].state();
    assert!(matches!(oracle.walk_way(&robot, &state, &set.episodes[0].discs(), 0), Err(Error::InvalidConfig { .. })));
}

#[test]
fn a_feasible_verdict_is_reproduced_by_walking_the_curve_in_the_simulator() {
    // The oracle's walk, replayed at the control rate through the planner: full speed along +-n.
    let (robot, geometry) = paper();
    let set = generate(&robot, &geometry, Distribution::Free, 40, 1, 7).unwrap();
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig::default()).unwrap();
    let mut confirmed = 0;
    let to_clear = oracle.episodes_to_clear(&robot, &set.episodes).unwrap();
    let mut needs_motion = |e: &spacebot_bench::Episode| matches!(oracle.decide(&robot, &e.state(), &e.discs()).unwrap(), Feasibility::Feasible { steps, .. } if steps > 0);
    assert_eq!(to_clear.len(), set.episodes.iter().filter(|e| needs_motion(e)).count());
    for t in &to_clear {
        let (e, steps, direction) = (t.episode, t.steps, t.direction);
        assert!(steps > 0 && direction.abs() == 1 && std::ptr::eq(e, &set.episodes[t.index]));
        let (summary, _) = replay(e, direction);
        assert_eq!(summary.termination, Termination::Clear, "oracle said {steps} steps");
        // Stepping at 0.1 s the walk takes about as long as the oracle's finer walk.
        assert!(summary.steps.abs_diff(steps) <= 2 + steps / 10, "{} vs {steps}", summary.steps);
        confirmed += 1;
    }
    assert!(confirmed >= 10, "only {confirmed} feasible episodes to confirm");
}

#[test]
fn generated_episodes_obey_the_obstacle_rule_and_round_trip_through_json() {
    let (robot, geometry) = paper();
    for distribution in [Distribution::Free, Distribution::NearStart] {
        let set = generate(&robot, &geometry, distribution, 50, 2, 3).unwrap();
        assert_eq!(set.episodes.len(), 50);
        assert_eq!(generate(&robot, &geometry, distribution, 50, 2, 3).unwrap(), set, "same seed, same episodes");
        let mut clearances = Clearances::new(&robot);
        for e in &set.episodes {
            let state = e.state();
            assert!(robot.within_limits(&state.q));
            if distribution == Distribution::NearStart {
                for (j, q0) in [-45.0f64, -90.0, 45.0].iter().enumerate() {
                    assert!((state.q[j] - q0.to_radians()).abs() <= 45f64.to_radians() + 1e-12);
                }
            }
            let frames = robot.frames(&state).unwrap();
            assert!(!spacebot_bench::episodes::self_intersects(&frames, 0.05));
            for o in e.discs() {
                geometry.compute(&frames, std::slice::from_ref(&o), &mut clearances).unwrap();
                assert!(!clearances.collision());
                assert!(
                    (1..=3)
                        .any(|i| clearances.component(i).clearance > 0.0 && clearances.component(i).clearance < 0.02)
                );
                assert!((o.center - frames.end_effector).norm() - o.radius > 0.02);
            }
        }
        let path =
            std::env::temp_dir().join(format!("spacebot-episodes-{}-{}.json", distribution.name(), std::process::id()));
        set.save(&path).unwrap();
        assert_eq!(EpisodeSet::load(&path).unwrap(), set);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("\"distribution\": \"") && text.contains("\"units\": \"m, rad\""));
        std::fs::write(&path, &text[..text.len() / 2]).unwrap();
        assert!(matches!(EpisodeSet::load(&path), Err(spacebot_planner::Error::Parse { .. })));
        std::fs::remove_file(&path).unwrap();
    }
}

#[test]
fn gpm_rarely_solves_what_the_oracle_calls_infeasible() {
    let (robot, geometry) = paper();
    let description = ParameterSet::Paper.description();
    let set = generate(&robot, &geometry, Distribution::Free, 300, 1, 11).unwrap();
    let mut gpm = Gpm::new(GpmConfig::default(), 3);
    let result = evaluate(&description, &set, &mut gpm, 600, |_, _| {}).unwrap();
    let infeasible = result.episodes - result.oracle_feasible;
    assert!(infeasible > 30, "the set must contain infeasible episodes ({infeasible})");
    // SPEC section 9: a policy stepping at 0.1 s may leave the curve by a hair, at most 1%.
    assert!(
        result.successes_beyond_oracle as f64 <= 0.01 * infeasible as f64,
        "{} of {infeasible}",
        result.successes_beyond_oracle
    );
    assert!(result.successes > 0 && result.successes <= result.oracle_feasible + result.successes_beyond_oracle);
}

#[test]
fn robots_with_more_redundancy_get_a_clear_error() {
    let five = FreeFloatingRobot::new(ParameterSet::Paper.chain(5)).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    assert!(matches!(
        Oracle::new(&five, geometry, OracleConfig::default()),
        Err(Error::TooManyRedundantDofs { joints: 5, redundancy: 3 })
    ));
}

#[test]
fn e5_with_gpm_avoids_the_moving_obstacle_and_keeps_the_end_effector_on_its_line() {
    let mut sim = Simulator::new(Scenario::paper_dynamic()).unwrap();
    let mut gpm = Gpm::new(GpmConfig::default(), 3);
    let (summary, _) = sim.run(&mut gpm).unwrap();
    assert!(summary.collision.is_none(), "{:?}", summary.collision);
    assert!(summary.max_ee_error < 1e-4, "{}", summary.max_ee_error);
}

/// A null-speed action held for a whole run (the models' action: `s phi_max n / max|n|`).
struct Hold(f64);

impl spacebot_planner::NullSpacePolicy for Hold {
    fn name(&self) -> &str {
        "hold"
    }
    fn act(
        &mut self,
        o: &spacebot_planner::Observation<'_>,
        phi: &mut spacebot_dyn::math::JointVector,
    ) -> spacebot_planner::Result<()> {
        spacebot_planner::ActionKind::NullSpeed.phi_dot(o.jacobian, &[self.0], o.phi_max, phi)
    }
}

#[test]
fn the_oracle_relabel_replaces_standing_and_failing_labels_by_a_way_the_simulator_clears() {
    use spacebot_rl::Relabel;
    let (robot, geometry) = paper();
    let set = generate(&robot, &geometry, Distribution::Free, 40, 1, 7).unwrap();
    let mut relabel = spacebot_bench::OracleRelabel::new(0.25, 600);
    // A new simulator observes its start: the observation a teacher labels there.
    let start = |e: &spacebot_bench::Episode| {
        let centres: Vec<_> = e.discs().iter().map(|d| d.center).collect();
        Simulator::new(Scenario::hold(ParameterSet::Paper.description(), e.state(), &centres, 600)).unwrap()
    };
    let (mut standing, mut flipped, mut kept, mut confirmed, mut replays) = (0, 0, 0, 0, 0);
    for e in &set.episodes {
        let sim = start(e);
        let replay = |s: f64| start(e).run(&mut Hold(s)).unwrap().0.termination;
        let clear = sim.clearances().all_clear(0.02);
        for teacher in [0.1f32, 1.0, -1.0] {
            let mut label = [teacher];
            let changed = relabel.relabel(&sim.observation(), &mut label).unwrap();
            if clear {
                assert!(!changed && label == [teacher], "a clear start keeps its label");
                continue;
            }
            if changed {
                // Full speed, and where the teacher moved, the other way.
                assert!(
                    label[0].abs() == 1.0 && (teacher.abs() < 0.25 || label[0] == -teacher),
                    "{teacher} -> {label:?}"
                );
                standing += usize::from(teacher.abs() < 0.25);
                flipped += usize::from(teacher.abs() >= 0.25);
            } else {
                assert_eq!(label, [teacher], "an unchanged label is the teacher's");
                kept += usize::from(teacher.abs() >= 0.25);
            }
            // The simulator at the control rate, holding the (corrected) label: a change leads to a
            // clear run; a full-speed label kept clears too, or neither way does.
            if changed || teacher.abs() == 1.0 {
                replays += 1;
                let mine = replay(f64::from(label[0]));
                let ok = if changed || mine == Termination::Clear {
                    mine == Termination::Clear
                } else {
                    replay(-f64::from(label[0])) != Termination::Clear
                };
                confirmed += usize::from(ok);
            }
        }
    }
    assert!(standing >= 10 && flipped >= 5 && kept >= 10, "standing {standing}, flipped {flipped}, kept {kept}");
    // The null-speed action is a little slower than the oracle's walk on the box corner, and the
    // control rate leaves the curve by a hair: allow a few long episodes to end otherwise.
    assert!(confirmed * 10 >= replays * 9, "{confirmed} of {replays} replays as the correction says");
    let mut joint = [0.0f32; 3];
    let e = relabel.relabel(&start(&set.episodes[0]).observation(), &mut joint).unwrap_err();
    assert!(e.to_string().contains("null-speed"), "{e}");
}
