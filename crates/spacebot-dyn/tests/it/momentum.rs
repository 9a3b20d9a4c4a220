//! The momentum map against finite differences of the kinematics, and the inertia matrix against both.

use crate::common;

use spacebot_dyn::math::{BasePose, JointVector, Vec2, cross};
use spacebot_dyn::{Dynamics, FreeFloatingRobot, GeneralizedJacobian, RobotState};

/// Linear momentum and angular momentum about the centre of mass from centroid velocities obtained by
/// central differences of forward kinematics along the straight path `s + t nu` (independent of every
/// Jacobian in the crate).
fn momentum_by_differences(
    robot: &FreeFloatingRobot,
    state: &RobotState,
    base_velocity: &BasePose,
    qdot: &JointVector,
) -> (Vec2, f64) {
    let eps = 1e-6;
    let at = |t: f64| {
        let s = RobotState::new(state.base + base_velocity * t, &state.q + qdot * t);
        robot.frames(&s).unwrap()
    };
    let (plus, minus, here) = (at(eps), at(-eps), at(0.0));
    let description = robot.description();
    let n = robot.joints();
    let mut bodies: Vec<(f64, f64, f64)> = vec![(description.base.mass, description.base.inertia, base_velocity.z)];
    let mut omega = base_velocity.z;
    for j in 0..n {
        omega += qdot[j];
        bodies.push((description.joints[j].link.mass, description.joints[j].link.inertia, omega));
    }
    if let Some(p) = &description.payload {
        bodies.push((p.mass, p.inertia, omega));
    }
    let mut p = Vec2::zeros();
    let mut l = 0.0;
    for (k, (m, inertia, w)) in bodies.iter().enumerate() {
        let v = (plus.centroid[k] - minus.centroid[k]) / (2.0 * eps);
        p += *m * v;
        l += m * cross(here.centroid[k] - here.center_of_mass, v) + inertia * w;
    }
    (p, l)
}

#[test]
fn momentum_map_matches_differences_and_j_bm_annihilates_momentum() {
    let mut rng = common::rng(10);
    for robot in common::robots() {
        let n = robot.joints();
        let mut jac = GeneralizedJacobian::new(&robot);
        for _ in 0..300 {
            let state = common::random_state(&robot, &mut rng);
            let qdot = common::random_vector(n, 1.0, &mut rng);
            let base_velocity = BasePose::new(0.3, -0.2, 0.5);
            let frames = robot.frames(&state).unwrap();
            let (p, l) = robot.momentum(&frames, &base_velocity, &qdot).unwrap();
            let (p_fd, l_fd) = momentum_by_differences(&robot, &state, &base_velocity, &qdot);
            assert!((p - p_fd).norm() < 1e-6 * (1.0 + p.norm()), "{p:?} vs {p_fd:?}");
            assert!((l - l_fd).abs() < 1e-6 * (1.0 + l.abs()), "{l} vs {l_fd}");
            // With x_b_dot = J_bm q_dot the momentum vanishes, also by differences.
            jac.update(&robot, &state).unwrap();
            let xb_dot = jac.j_bm() * &qdot;
            let (p0, l0) = momentum_by_differences(&robot, &state, &xb_dot, &qdot);
            let scale = robot.total_mass() * qdot.norm();
            assert!(p0.norm() < 1e-7 * scale && l0.abs() < 1e-7 * scale, "P = {p0:?}, L = {l0}");
        }
    }
}

#[test]
fn inertia_matrix_momentum_and_energy_agree_with_the_momentum_map() {
    let mut rng = common::rng(11);
    for robot in common::robots() {
        let n = robot.joints();
        let mut jac = GeneralizedJacobian::new(&robot);
        let mut dynamics = Dynamics::new(&robot);
        for _ in 0..300 {
            let state = common::random_state(&robot, &mut rng);
            let m = dynamics.mass_matrix(&robot, &state).unwrap().clone();
            jac.update(&robot, &state).unwrap();
            // Blocks of M are H_b and H_bm, computed by separate code.
            let h = m.rows(0, 3);
            assert!((h.columns(0, 3) - jac.h_b()).norm() <= 1e-10 * m.norm());
            assert!((h.columns(3, n) - jac.h_bm()).norm() <= 1e-10 * m.norm());
            assert!((&m - m.transpose()).norm() == 0.0);
            assert!(m.clone().cholesky().is_some(), "M must be positive definite");
            let base_velocity = BasePose::new(0.1, 0.4, -0.3);
            let qdot = common::random_vector(n, 1.0, &mut rng);
            let nu = JointVector::from_iterator(n + 3, base_velocity.iter().copied().chain(qdot.iter().copied()));
            let mnu = &m * &nu;
            let frames = jac.frames();
            let (p, l_com) = robot.momentum(frames, &base_velocity, &qdot).unwrap();
            // Row 2 of M nu is the angular momentum about the base origin: L_b = L_g + (r_g - r_b) x P.
            let l_b = l_com + cross(frames.center_of_mass - frames.base_position(), p);
            let tol = 1e-10 * (1.0 + mnu.norm());
            assert!((mnu[0] - p.x).abs() < tol && (mnu[1] - p.y).abs() < tol && (mnu[2] - l_b).abs() < tol);
            let energy = robot.kinetic_energy(frames, &base_velocity, &qdot).unwrap();
            assert!((0.5 * nu.dot(&mnu) - energy).abs() < 1e-10 * (1.0 + energy));
        }
    }
}
