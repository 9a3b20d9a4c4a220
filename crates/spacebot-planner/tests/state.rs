//! The states a learned policy can see: the null-space clearance gradients against finite differences of
//! the clearances along null-space motions (base following the momentum map).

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
fn null_space_gradients_are_the_rates_of_the_clearances_along_null_space_motion() {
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
                let full = write(&robot, &state, &obstacles, StateKind::NullSpaceGradients);
                assert_eq!(&full[..paper.len()], &paper[..], "the paper's state comes first, unchanged");
                let mut jac = GeneralizedJacobian::new(&robot);
                jac.update(&robot, &state).unwrap();
                // A null-space motion v = N_f w for an arbitrary w.
                let w = JointVector::from_column_slice(&[0.3, -0.7, 0.5]);
                let v = jac.null_projector() * &w;
                let h = 1e-6;
                let moved = |sign: Real| {
                    let mut s = state.clone();
                    s.q += &v * (sign * h);
                    s.base += jac.j_bm() * &v * (sign * h);
                    clearances(&robot, &s, &obstacles)
                };
                let (plus, minus) = (moved(1.0), moved(-1.0));
                let here = clearances(&robot, &state, &obstacles);
                // Components in contact (clearance 0, e.g. link 3 folded onto link 2) have no rate to check.
                for i in (0..=n).filter(|i| here[*i] > 1e-4) {
                    let slot = &full[paper.len() + i * n..paper.len() + (i + 1) * n];
                    let predicted: Real = slot.iter().zip(w.iter()).map(|(f, w)| f * w).sum();
                    let fd = (plus[i] - minus[i]) / (2.0 * h);
                    assert!(
                        (predicted - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                        "{set:?} q {q:?} obstacle at link {link}, component {i}: {predicted} vs {fd}"
                    );
                    // The gradient lies in the null space: N_f f = f.
                    let f = JointVector::from_column_slice(slot);
                    assert!((jac.null_projector() * &f - &f).norm() < 1e-9 * (1.0 + f.norm()));
                }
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
fn without_obstacles_the_gradients_are_zero_and_bad_lengths_are_errors() {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let full = write(&robot, &state, &[], StateKind::NullSpaceGradients);
    assert_eq!(full.len(), 26);
    assert!(full[14..].iter().all(|x| *x == 0.0));
    assert!(full.iter().all(|x| x.is_finite()));
    assert_eq!(StateKind::from_name("null-space-gradients").unwrap(), StateKind::NullSpaceGradients);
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
fn the_task_margins_state_keeps_only_the_task_part_of_the_last_command() {
    let qdot = JointVector::from_column_slice(&[0.01, -0.02, 0.03]); // the command `write` observes
    let mut checked = 0;
    for set in ParameterSet::ALL {
        let robot = FreeFloatingRobot::new(set.description()).unwrap();
        for q in [[-45.0, -90.0, 45.0], [20.0, -130.0, 140.0], [36.5, 122.5, 25.6]] {
            let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.3), &q);
            let frames = robot.frames(&state).unwrap();
            let (a, b) = frames.link_segment(2);
            let obstacles =
                [Obstacle::new((a + b) * 0.5 + spacebot_dyn::math::perp((b - a).normalize()) * 0.03, 0.005).unwrap()];
            let margins = write(&robot, &state, &obstacles, StateKind::NullSpaceMargins);
            let task = write(&robot, &state, &obstacles, StateKind::NullSpaceMarginsTask);
            assert_eq!(task.len(), 22);
            // Everything but the q_m_dot slot is the margins state's.
            assert_eq!(&task[..3], &margins[..3]);
            assert_eq!(&task[6..], &margins[6..]);
            // The slot: the same end-effector velocity as the command (J_f x = J_f q_m_dot), and nothing
            // in the null space of J_f, by the projector N_f = I - J_f^+ J_f (an SVD pseudoinverse, not
            // the cross product the writer uses).
            let mut jac = GeneralizedJacobian::new(&robot);
            jac.update(&robot, &state).unwrap();
            let slot = JointVector::from_column_slice(&task[3..6]);
            let ee = jac.j_f() * &slot - jac.j_f() * &qdot;
            assert!(ee.norm() < 1e-15, "{set:?} {q:?}: end-effector velocity changed by {ee}");
            let null_part = jac.null_projector() * &slot;
            assert!(null_part.norm() < 1e-12, "{set:?} {q:?}: {null_part} left in the null space");
            // What was taken away is the command's own null part, which is not small here.
            let removed = &qdot - &slot;
            let expected = jac.null_projector() * &qdot;
            assert!(expected.norm() > 1e-3 && (&removed - &expected).norm() < 1e-12, "{removed} vs {expected}");
            checked += 1;
        }
    }
    assert_eq!(checked, 6);
    assert_eq!(StateKind::from_name("null-space-margins-task").unwrap(), StateKind::NullSpaceMarginsTask);
    assert!(StateKind::from_name("null-space").unwrap_err().to_string().contains("null-space-margins-task"));
}
