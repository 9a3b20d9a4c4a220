//! The states a learned policy can see: the null-space clearance rates against finite differences of
//! the clearances along the null vector (base following the momentum map), and the margins.

use nalgebra::Vector3;
use spacebot_dyn::math::{JointVector, Real};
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
        scenario: &spacebot_planner::Scenario::paper_dynamic(),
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
