//! The relaxed regime (SPEC section 11): the tube, relaxed commands tracking a shifted reference,
//! relaxed success, and the checks of `delta`.

use spacebot_dyn::math::{JointVector, Real, Vec2};
use spacebot_planner::relaxed::{MAX_DELTA, RETURN_TOLERANCE, SETTLING_TIME, V_DEV_MAX, delta_from_mm};
use spacebot_planner::{NullSpacePolicy, Observation, Result, Scenario, Simulator, TaskSpec, Termination, ZeroPolicy};

/// A hold episode of the paper's robot with one static obstacle far away (clear from the start) or
/// near a link.
fn hold(obstacle: [Real; 2]) -> Scenario {
    let state = spacebot_dyn::RobotState::from_degrees(nalgebra::Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    Scenario::hold(spacebot_dyn::ParameterSet::Paper.description(), state, &[Vec2::new(obstacle[0], obstacle[1])], 600)
}

/// A constant relaxed command: no null motion, the reference's shift moving at `v`, until `until` s,
/// then back at `-v` as long again.
struct Deviate {
    v: Vec2,
    until: Real,
}

impl NullSpacePolicy for Deviate {
    fn name(&self) -> &str {
        "deviate"
    }

    fn act(&mut self, _: &Observation<'_>, phi_dot: &mut JointVector) -> Result<()> {
        phi_dot.fill(0.0);
        Ok(())
    }

    fn act_relaxed(&mut self, o: &Observation<'_>, phi_dot: &mut JointVector, v_dev: &mut Vec2) -> Result<()> {
        phi_dot.fill(0.0);
        *v_dev = if o.time < self.until - 1e-9 {
            self.v
        } else if o.time < 2.0 * self.until - 1e-9 {
            -self.v
        } else {
            Vec2::zeros()
        };
        Ok(())
    }
}

#[test]
fn at_a_tube_with_no_deviation_commanded_every_state_is_the_null_space_regimes_bit_for_bit() {
    for scenario in [Scenario::paper_dynamic(), hold([0.3, 0.3])] {
        let (base, trace_0) = Simulator::new(scenario.clone()).unwrap().run(&mut ZeroPolicy).unwrap();
        let relaxed = scenario.clone().with_delta(0.01).unwrap();
        let (outcome, trace) = Simulator::new(relaxed).unwrap().run(&mut ZeroPolicy).unwrap();
        // The rows agree as far as the shorter run goes (a line's run is 5 s longer in the tube).
        let rows = trace_0.rows().min(trace.rows());
        for i in 0..rows {
            assert_eq!(trace_0.row(i), trace.row(i), "row {i}");
        }
        assert_eq!(outcome.tube_exit, None);
        assert_eq!(outcome.max_deviation, base.max_deviation);
    }
}

#[test]
fn a_deviation_follows_the_commanded_rate_leaves_the_tube_when_it_should_and_comes_back() {
    let v = Vec2::new(0.004, -0.003); // 5 mm/s
    // Inside a 10 mm tube: 1 s out (5 mm) and 1 s back.
    let far = hold([0.3, 0.3]).with_delta(0.01).unwrap();
    let mut sim = Simulator::new(far).unwrap();
    let mut policy = Deviate { v, until: 1.0 };
    let mut phi = JointVector::zeros(3);
    let mut v_dev = Vec2::zeros();
    let mut largest: Real = 0.0;
    for step in 0..20 {
        policy.act_relaxed(&sim.observation(), &mut phi, &mut v_dev).unwrap();
        sim.advance_relaxed(&phi, v_dev).unwrap();
        let expected = if step < 10 { v * (0.1 * (step + 1) as Real) } else { v * (0.1 * (19 - step) as Real) };
        assert!((sim.shift() - expected).norm() < 1e-12, "step {step}: shift {:?}", sim.shift());
        // The closed loop tracks the shifted reference, so the deviation is the shift to the servo's lag.
        let lag = (sim.deviation() - sim.shift().norm()).abs();
        assert!(lag < 2e-4, "step {step}: deviation {} against shift {}", sim.deviation(), sim.shift().norm());
        largest = largest.max(sim.deviation());
    }
    assert!(largest > 0.0045 && largest < 0.0052, "{largest}");
    assert_eq!(sim.relaxed_track().tube_exit, None);

    // A 3 mm tube is left after about 0.6 s of 5 mm/s.
    // (A run that goes on when clear: this one is clear from the start.)
    let mut narrow = hold([0.3, 0.3]).with_delta(0.003).unwrap();
    narrow.stop_when_clear = false;
    let (outcome, _) = Simulator::new(narrow).unwrap().run(&mut Deviate { v, until: 1.0 }).unwrap();
    assert_eq!(outcome.termination, Termination::TubeExit);
    let exit = outcome.tube_exit.unwrap();
    assert!((0.5..0.75).contains(&exit), "left the tube at {exit} s");
    assert!(!outcome.success());
}

#[test]
fn relaxed_success_of_a_hold_task_needs_the_clearances_and_the_return() {
    // An obstacle within d_s of link 3 that moving the end-effector away clears; with no null motion
    // the arm stays where it is: no success at delta = 0, and none in the tube without the return.
    let sim0 = Simulator::new(hold([0.3, 0.3])).unwrap();
    let frames = sim0.jacobian().frames().clone();
    let (a, b) = (frames.joint_origin[2], frames.end_effector);
    let mid = (a + b) * 0.5;
    let normal = Vec2::new(-(b - a).y, (b - a).x).normalize();
    // 5 mm radius, 12 mm from the link's surface: inside d_s = 20 mm.
    let obstacle = mid + normal * 0.017;
    let scenario = hold([obstacle.x, obstacle.y]);
    let (still, _) = Simulator::new(scenario.clone()).unwrap().run(&mut ZeroPolicy).unwrap();
    assert_eq!(still.termination, Termination::Timeout);
    let tube = scenario.with_delta(0.02).unwrap();
    // Away from the obstacle by 15 mm and never back: "cleared" but not a success.
    let away = -normal * 0.015;
    let (pushed, _) = Simulator::new(tube.clone()).unwrap().run(&mut Deviate { v: away, until: 600.0 }).unwrap();
    assert!(pushed.cleared.is_some(), "{pushed:?}");
    assert!(!pushed.success(), "{:?}", pushed.termination);
    assert!(pushed.max_deviation > 0.005);
}

#[test]
fn a_line_in_the_tube_gets_the_settling_time_and_must_end_on_the_path() {
    let e5 = Scenario::paper_dynamic();
    let TaskSpec::Line { duration, .. } = e5.task else { panic!("E5 moves") };
    let relaxed = e5.clone().with_delta(0.01).unwrap();
    assert_eq!(relaxed.steps, ((duration + SETTLING_TIME) / relaxed.dt).ceil() as usize);
    assert!(relaxed.steps > e5.steps);
    // Without avoidance E5 collides (link 2 at 27.5 s) in the tube as out of it.
    let (outcome, _) = Simulator::new(relaxed).unwrap().run(&mut ZeroPolicy).unwrap();
    assert!(!outcome.success());
    // With no obstacle the line is followed and ends within 1 mm of its end: relaxed success right
    // after the profile's end.
    let mut free = Scenario::paper_dynamic().with_delta(0.01).unwrap();
    free.obstacles.clear();
    let (outcome, _) = Simulator::new(free).unwrap().run(&mut ZeroPolicy).unwrap();
    assert_eq!(outcome.termination, Termination::Clear);
    let t = outcome.success_time.unwrap();
    assert!(t >= duration - 1e-9 && t < duration + 0.2, "{t}");
    assert!(outcome.max_deviation < RETURN_TOLERANCE);
}

#[test]
fn a_bad_tube_is_refused_naming_the_value() {
    for bad in [-0.001, Real::NAN, Real::INFINITY, MAX_DELTA * 1.01] {
        let message = Scenario::paper_dynamic().with_delta(bad).unwrap_err().to_string();
        assert!(message.contains(&format!("{bad}")), "{message}");
    }
    for bad in [-1.0, Real::NAN, 51.0] {
        let message = delta_from_mm(bad).unwrap_err().to_string();
        assert!(message.contains("--tube-mm") && message.contains(&format!("{bad}")), "{message}");
    }
    assert_eq!(delta_from_mm(10.0).unwrap(), 0.01);
    // A scenario file's `delta` key, in m.
    let text = "name = \"t\"\nrobot = \"paper\"\nsteps = 5\ndelta = 0.1\n[initial]\nbase = [-0.2, 0.0]\nq_deg = [-45.0, -90.0, 45.0]\n[task]\nkind = \"hold\"\n";
    assert!(Scenario::from_toml_str(text).unwrap_err().to_string().contains("0.1"));
    let ok = Scenario::from_toml_str(&text.replace("delta = 0.1", "delta = 0.005")).unwrap();
    assert_eq!(ok.delta, 0.005);
    // A non-finite deviation rate is refused by the simulator; a fast one is bounded.
    let mut sim = Simulator::new(hold([0.3, 0.3]).with_delta(0.01).unwrap()).unwrap();
    let phi = JointVector::zeros(3);
    assert!(sim.advance_relaxed(&phi, Vec2::new(Real::NAN, 0.0)).is_err());
    sim.advance_relaxed(&phi, Vec2::new(1.0, 0.0)).unwrap();
    assert!((sim.shift().norm() - V_DEV_MAX * 0.1).abs() < 1e-15);
}

/// The polytope that stands for a ball of radius 1 in the filters' rows lies inside the ball and
/// touches it: along every direction `u` the ray leaves `{x : m^T x <= c}` at `c / max_m m^T u`,
/// which is at most 1, and 1 where a vertex lies.
fn polytope_is_inscribed<P: spacebot_planner::kind::Point>(directions: usize) -> Real {
    use rand::SeedableRng;
    let (normals, face) = (P::ball_normals(), P::ball_face());
    assert!(normals.iter().all(|m| (m.length() - 1.0).abs() < 1e-12));
    assert!(face > 0.0 && face < 1.0);
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let mut farthest: Real = 0.0;
    for _ in 0..directions {
        let u = P::random_unit(&mut rng);
        let support = normals.iter().map(|m| m.dot(&u)).fold(Real::NEG_INFINITY, Real::max);
        let exit = face / support;
        assert!(exit <= 1.0 + 1e-12, "the polytope reaches {exit} along {u:?}");
        farthest = farthest.max(exit);
    }
    farthest
}

#[test]
fn the_filters_polytopes_are_inscribed_in_the_ball_and_touch_it() {
    // The circle's 16-gon: cos(pi / 16), its vertices on the circle.
    assert_eq!(<Vec2 as spacebot_planner::kind::Point>::ball_face(), (std::f64::consts::PI / 16.0).cos());
    assert_eq!(<Vec2 as spacebot_planner::kind::Point>::ball_normals().len(), 16);
    assert!(polytope_is_inscribed::<Vec2>(20_000) > 0.9999);
    // The sphere's: 42 normals, no two alike; sampled directions come within 1e-3 of a vertex.
    let normals = <spacebot_dyn::math::Vec3 as spacebot_planner::kind::Point>::ball_normals();
    assert_eq!(normals.len(), 42);
    for (i, a) in normals.iter().enumerate() {
        assert!(normals[i + 1..].iter().all(|b| (a - b).norm() > 0.1));
    }
    let farthest = polytope_is_inscribed::<spacebot_dyn::math::Vec3>(200_000);
    assert!(farthest > 0.999, "{farthest}");
    let face = <spacebot_dyn::math::Vec3 as spacebot_planner::kind::Point>::ball_face();
    assert!(face > 0.9 && face < 0.99, "{face}");
    eprintln!("sphere polytope face {face}");
}
