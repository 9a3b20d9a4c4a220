//! The states a learned policy can see: the null-space clearance rates against finite differences of
//! the clearances along the null vector (base following the momentum map), and the margins.

use nalgebra::Vector3;
use spacebot_dyn::math::{JointVector, Real, Vec2};
use spacebot_dyn::{FreeFloatingRobot, GeneralizedJacobian, ParameterSet, RobotState};
use spacebot_geom::{Clearances, GeometryConfig, Obstacle, RobotGeometry};
use spacebot_planner::{ActionKind, Observation, StateKind, StateWriter};

/// The state of `kind` at `state` with `obstacles`.
fn write(robot: &FreeFloatingRobot, state: &RobotState, obstacles: &[Obstacle], kind: StateKind) -> Vec<Real> {
    let mut jac = GeneralizedJacobian::new(robot);
    jac.update(robot, state).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let mut clearances = Clearances::new(robot);
    geometry.compute(jac.frames(), obstacles, &mut clearances).unwrap();
    let qdot = JointVector::from_column_slice(&[0.01, -0.02, 0.03]);
    let centres: Vec<_> = obstacles.iter().map(|o| o.center).collect();
    let scenario = spacebot_planner::Scenario::hold(robot.description().clone(), state.clone(), &centres, 600);
    let observation = Observation {
        time: 0.0,
        robot,
        state,
        qdot: &qdot,
        clearances: &clearances,
        obstacles,
        jacobian: &jac,
        phi_max: 10f64.to_radians(),
        safe_distance: 0.02,
        step: spacebot_planner::StepModel::hold(jac.frames().end_effector),
        scenario: &scenario,
        tube: 0.0,
        shift: spacebot_dyn::math::Vec2::zeros(),
        v_dev: spacebot_dyn::math::Vec2::zeros(),
    };
    let mut writer = StateWriter::new(kind, robot.joints());
    let mut out = vec![f64::NAN; writer.len()];
    writer.write(&observation, &mut out).unwrap();
    assert_eq!(out.len(), kind.len(robot.joints()));
    out
}

/// Every component's clearance at `state`.
fn clearances(robot: &FreeFloatingRobot, state: &RobotState, obstacles: &[Obstacle]) -> Vec<Real> {
    let frames = robot.frames(state).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let mut c = Clearances::new(robot);
    geometry.compute(&frames, obstacles, &mut c).unwrap();
    c.components().iter().map(|c| c.clearance).collect()
}

#[test]
fn null_space_rates_are_the_rates_of_the_clearances_along_the_null_vector() {
    let (mut checked, mut checked_components) = (0, 0);
    for set in ParameterSet::ALL {
        let robot = FreeFloatingRobot::new(set.description()).unwrap();
        let n = robot.joints();
        for q in [[-45.0, -90.0, 45.0], [20.0, -130.0, 140.0], [36.5, 122.5, 25.6]] {
            let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.3), &q);
            let frames = robot.frames(&state).unwrap();
            for link in 1..=3 {
                let (a, b) = frames.link_segment(link);
                let normal = spacebot_dyn::math::perp((b - a).normalize());
                let obstacles = [Obstacle::new((a * 0.3 + b * 0.7) + normal * 0.02, 0.005).unwrap()];
                let paper = write(&robot, &state, &obstacles, StateKind::Paper);
                let mut jac = GeneralizedJacobian::new(&robot);
                jac.update(&robot, &state).unwrap();
                let h = 1e-6;
                let here = clearances(&robot, &state, &obstacles);
                // The rates: the same derivative along the unit null vector itself.
                let rates = write(&robot, &state, &obstacles, StateKind::NullSpaceRates);
                assert_eq!(&rates[..paper.len()], &paper[..]);
                let null = jac.null_vector().unwrap();
                let along = |sign: Real| {
                    let mut s = state.clone();
                    s.q += null * (sign * h);
                    s.base += jac.j_bm() * null * (sign * h);
                    clearances(&robot, &s, &obstacles)
                };
                let (plus, minus) = (along(1.0), along(-1.0));
                for i in (0..=n).filter(|i| here[*i] > 1e-4) {
                    let fd = (plus[i] - minus[i]) / (2.0 * h);
                    let rate = rates[paper.len() + i];
                    assert!(
                        (rate - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                        "{set:?} q {q:?} component {i}: {rate} vs {fd}"
                    );
                }
                // The margins: the rates first, unchanged, then (min(clearance, range) - d_s) / d_s, the
                // obstacle's own link at the closed-form clearance 0.02 - 0.005 = 0.015 m.
                let margins = write(&robot, &state, &obstacles, StateKind::NullSpaceMargins);
                assert_eq!(&margins[..rates.len()], &rates[..]);
                for i in 0..=n {
                    let expected = (here[i].min(0.1) - 0.02) / 0.02;
                    let got = margins[rates.len() + i];
                    assert!((got - expected).abs() < 1e-9, "component {i}: margin {got} vs {expected}");
                }
                let own = margins[rates.len() + link];
                assert!((own + 0.25).abs() < 1e-9, "link {link}: margin {own}, expected -0.25");
                checked += 1;
                checked_components += (0..=n).filter(|i| here[*i] > 1e-4).count();
            }
        }
    }
    assert_eq!(checked, 18);
    assert!(checked_components >= 60, "only {checked_components} components checked");
}

#[test]
fn without_obstacles_the_rates_are_zero_and_unknown_names_are_errors() {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let full = write(&robot, &state, &[], StateKind::NullSpaceRates);
    assert_eq!(full.len(), 18);
    assert!(full[14..].iter().all(|x| *x == 0.0));
    assert!(full.iter().all(|x| x.is_finite()));
    assert_eq!(StateKind::from_name("null-space-rates").unwrap(), StateKind::NullSpaceRates);
    assert!(StateKind::from_name("pixels").unwrap_err().to_string().contains("pixels"));
    assert_eq!(StateKind::Paper.len(3), 14);
    // No obstacle: every p_i is saturated at the sensing range, the margin (0.1 - 0.02) / 0.02 = 4.
    let margins = write(&robot, &state, &[], StateKind::NullSpaceMargins);
    assert!(margins[18..].iter().all(|m| (m - 4.0).abs() < 1e-12), "{:?}", &margins[18..]);
}

#[test]
fn a_null_speed_action_moves_along_the_null_vector_at_the_bound() {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let phi_max = 10f64.to_radians();
    let mut phi = JointVector::zeros(3);
    for q in [[-45.0, -90.0, 45.0], [20.0, -130.0, 140.0], [36.5, 122.5, 25.6]] {
        let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.3), &q);
        let mut jac = GeneralizedJacobian::new(&robot);
        jac.update(&robot, &state).unwrap();
        for s in [1.0, -0.4, 0.0, 3.0] {
            ActionKind::NullSpeed.phi_dot(&jac, &[s], phi_max, &mut phi).unwrap();
            // In the null space of J_f: the end-effector does not move.
            assert!((jac.j_f() * &phi).norm() < 1e-12, "{q:?} {s}: J_f phi = {}", jac.j_f() * &phi);
            // The largest component is phi_max |s| (s clipped to [-1, 1]), the sign that of s along n.
            let s_clipped = f64::clamp(s, -1.0, 1.0);
            assert!((phi.amax() - phi_max * s_clipped.abs()).abs() < 1e-15);
            let n = jac.null_vector().unwrap();
            assert!(n.dot(&phi) * s_clipped >= 0.0);
        }
        ActionKind::Joint.phi_dot(&jac, &[2.0, -0.5, 0.1], phi_max, &mut phi).unwrap();
        assert_eq!(phi.as_slice(), &[phi_max, -0.5 * phi_max, 0.1 * phi_max]);
    }
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let mut jac = GeneralizedJacobian::new(&robot);
    jac.update(&robot, &state).unwrap();
    assert!(ActionKind::NullSpeed.phi_dot(&jac, &[0.1, 0.2], phi_max, &mut phi).is_err());
    assert!(ActionKind::Joint.phi_dot(&jac, &[0.1], phi_max, &mut phi).is_err());
    assert_eq!(ActionKind::from_name("null-speed").unwrap(), ActionKind::NullSpeed);
    assert!(ActionKind::from_name("torque").unwrap_err().to_string().contains("torque"));
    assert_eq!((ActionKind::Joint.len(3), ActionKind::NullSpeed.len(3)), (3, 1));
    assert_eq!(StateKind::NullSpaceRates.len(3), 18);
    assert_eq!(StateKind::NullSpaceMargins.len(3), 22);
    assert_eq!(StateKind::from_name("null-space-margins").unwrap(), StateKind::NullSpaceMargins);
}

#[test]
fn the_motion_state_reads_the_obstacles_clearance_rates_and_the_tasks_progress() {
    use spacebot_planner::{Scenario, Simulator};
    let mut sim = Simulator::new(Scenario::paper_dynamic()).unwrap();
    let zero = JointVector::zeros(3);
    let (mut motion, mut margins) =
        (StateWriter::new(StateKind::NullSpaceMotion, 3), StateWriter::new(StateKind::NullSpaceMargins, 3));
    assert_eq!(motion.len(), 27);
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let mut checked = 0;
    for step in 0..300 {
        if step % 25 == 0 && step > 0 {
            let o = sim.observation();
            let mut a = vec![f64::NAN; 27];
            let mut b = vec![f64::NAN; 22];
            motion.write(&o, &mut a).unwrap();
            margins.write(&o, &mut b).unwrap();
            assert_eq!(&a[..22], &b[..], "the margins state first");
            let t = o.time;
            assert!((a[26] - t / spacebot_planner::PAPER_DYNAMIC_DURATION).abs() < 1e-12, "progress");
            // The rate of each clearance with the robot held and the obstacle moving on: a central
            // difference over +-10 ms of the obstacle's motion.
            let spec = o.scenario.obstacles[0];
            let h = 0.01;
            let at = |dt: f64| {
                let disc = Obstacle::new(spec.motion.position(t + dt), spec.radius).unwrap();
                let mut c = Clearances::new(o.robot);
                geometry.compute(o.jacobian.frames(), &[disc], &mut c).unwrap();
                c.components().iter().map(|c| c.clearance).collect::<Vec<_>>()
            };
            let (plus, minus) = (at(h), at(-h));
            for i in 0..4 {
                let fd = (plus[i] - minus[i]) / (2.0 * h);
                assert!((a[22 + i] - fd).abs() < 1e-6, "component {i} at {t}: {} vs {fd}", a[22 + i]);
            }
            checked += 1;
        }
        sim.advance(&zero).unwrap();
    }
    assert_eq!(checked, 11);
    // Held end-effector and static obstacles: no rate, no progress.
    let (robot, state, obstacles) = (
        FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap(),
        RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]),
        [Obstacle::new(Vec2::new(-0.05, -0.05), 0.005).unwrap()],
    );
    let s = write(&robot, &state, &obstacles, StateKind::NullSpaceMotion);
    assert!(s[22..].iter().all(|v| *v == 0.0), "{:?}", &s[22..]);
}

#[test]
fn the_relaxed_state_carries_the_tube_and_each_components_closest_approach() {
    use spacebot_planner::episodes::{Distribution, generate};
    use spacebot_planner::{CLOSEST_APPROACH_HORIZON, Simulator};
    let description = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(description.clone()).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let set = generate(&robot, &geometry, Distribution::Moving, 3, 2, 17).unwrap();
    let mut checked = 0;
    for episode in &set.episodes {
        let scenario = episode.scenario(&description, 600).with_delta(0.01).unwrap();
        let mut sim = Simulator::new(scenario).unwrap();
        let v_dev = spacebot_dyn::math::Vec2::new(0.01, -0.005);
        // The shift moves for the last 5 of 30 periods: 5 mm along x, -2.5 mm along y, inside the tube.
        for k in 0..30 {
            let rate = if k < 25 { spacebot_dyn::math::Vec2::zeros() } else { v_dev };
            sim.advance_relaxed(&JointVector::zeros(3), rate).unwrap();
        }
        let o = sim.observation();
        let (mut motion, mut relaxed) =
            (StateWriter::new(StateKind::NullSpaceMotion, 3), StateWriter::new(StateKind::RelaxedMotion, 3));
        let (mut a, mut b) = (vec![0.0; motion.len()], vec![0.0; relaxed.len()]);
        motion.write(&o, &mut a).unwrap();
        relaxed.write(&o, &mut b).unwrap();
        assert_eq!(b.len(), 40);
        assert_eq!(&b[..a.len()], &a[..], "the relaxed state extends the motion state");
        let tube = a.len();
        assert_eq!(b[tube], 0.01);
        assert!((b[tube + 1] - 0.005).abs() < 1e-12 && (b[tube + 2] + 0.0025).abs() < 1e-12, "{:?}", &b[tube..]);
        assert_eq!(&b[tube + 3..tube + 5], &[0.01, -0.005]);
        let (low, high) =
            StateKind::RelaxedMotion.bounds(robot.q_min().as_slice(), robot.q_max().as_slice(), 0.1, 0.02);
        assert!(b.iter().zip(low.iter().zip(&high)).all(|(x, (l, h))| l <= x && x <= h));
        // Each component's closest approach against a brute-force search of the obstacle's straight
        // path at its present velocity, 0.1 ms apart over the horizon.
        for (i, c) in o.clearances.components().iter().enumerate() {
            let Some(j) = c.nearest else { continue };
            let (center, radius) = (o.obstacles[j].center, o.obstacles[j].radius);
            let velocity = o.scenario.obstacles[j].motion.velocity(o.time);
            let (mut best_t, mut best_d) = (0.0, Real::INFINITY);
            let steps = (CLOSEST_APPROACH_HORIZON / 1e-4) as usize;
            for k in 0..=steps {
                let t = k as Real * 1e-4;
                let d = (center + velocity * t - c.robot_point).norm() - radius;
                if d < best_d {
                    (best_t, best_d) = (t, d);
                }
            }
            let (time, margin) = (b[tube + 5 + 2 * i], b[tube + 6 + 2 * i]);
            assert!((time - best_t).abs() < 2e-4, "component {i}: t* {time} vs {best_t}");
            let expected = (best_d.clamp(0.0, 0.1) - 0.02) / 0.02;
            assert!((margin - expected).abs() < 1e-6, "component {i}: margin {margin} vs {expected}");
            checked += 1;
        }
    }
    assert!(checked >= 6, "only {checked} components had an obstacle in range");
}
