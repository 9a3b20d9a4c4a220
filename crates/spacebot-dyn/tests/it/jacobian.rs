//! The generalized Jacobian against finite differences, and the projector identities.

use crate::common;

use std::ops::ControlFlow;

use nalgebra::Vector3;
use spacebot_dyn::math::{JointVector, Matrix2xN, Vec2};
use spacebot_dyn::{
    BodyId, Command, FreeFloatingRobot, GeneralizedJacobian, ParameterSet, PropagationConfig, Propagator, RobotState,
};

/// The end-effector position after following the momentum-conserving flow with constant joint rates `qdot`
/// for time `t` (the base moves as the momentum map says).
fn flow_end_effector(
    robot: &FreeFloatingRobot,
    prop: &mut Propagator,
    state: &RobotState,
    qdot: &JointVector,
    t: f64,
) -> Vec2 {
    let mut s = state.clone();
    prop.step(robot, &mut s, Command::JointVelocity(qdot), t, |_| ControlFlow::Continue(())).unwrap();
    robot.frames(&s).unwrap().end_effector
}

#[test]
fn generalized_jacobian_equals_central_differences_along_the_free_floating_flow() {
    let mut rng = common::rng(1);
    for robot in common::robots() {
        let n = robot.joints();
        let mut jac = GeneralizedJacobian::new(&robot);
        let mut prop = Propagator::new(&robot, PropagationConfig { substeps: 2, k_e: 0.0 });
        let eps = 1e-4;
        for _ in 0..1000 {
            let state = common::random_state_inside(&robot, 0.01, &mut rng);
            jac.update(&robot, &state).unwrap();
            let mut fd = Matrix2xN::zeros(n);
            for j in 0..n {
                let mut e = JointVector::zeros(n);
                e[j] = 1.0;
                let plus = flow_end_effector(&robot, &mut prop, &state, &e, eps);
                let minus = flow_end_effector(&robot, &mut prop, &state, &(-&e), eps);
                fd.set_column(j, &((plus - minus) / (2.0 * eps)));
            }
            let rel = (jac.j_f() - &fd).norm() / jac.j_f().norm();
            assert!(rel < 1e-6, "{} n={n}: relative error {rel:e} at {state:?}", robot.description().name);
        }
    }
}

#[test]
fn point_jacobian_of_the_end_effector_is_j_f_and_matches_differences_for_every_body() {
    let mut rng = common::rng(2);
    for robot in common::robots() {
        let n = robot.joints();
        let mut jac = GeneralizedJacobian::new(&robot);
        let mut prop = Propagator::new(&robot, PropagationConfig { substeps: 2, k_e: 0.0 });
        let mut jp = Matrix2xN::zeros(n);
        for _ in 0..100 {
            let state = common::random_state_inside(&robot, 0.01, &mut rng);
            jac.update(&robot, &state).unwrap();
            jac.point_jacobian(BodyId::Link(n), jac.frames().end_effector, &mut jp).unwrap();
            assert!((&jp - jac.j_f()).norm() <= 1e-15 * jac.j_f().norm().max(1.0));
            // A point fixed at local [0.03, 0.01] on each body, differenced along the flow.
            for i in 0..=n {
                let body = BodyId::from_component(i);
                let local = Vec2::new(0.03, 0.01);
                let point = jac.frames().point_on(body, local);
                jac.point_jacobian(body, point, &mut jp).unwrap();
                let eps = 1e-4;
                for j in 0..n {
                    let mut e = JointVector::zeros(n);
                    e[j] = 1.0;
                    let mut position = |sign: f64| {
                        let mut s = state.clone();
                        let qdot = &e * sign;
                        prop.step(&robot, &mut s, Command::JointVelocity(&qdot), eps, |_| ControlFlow::Continue(()))
                            .unwrap();
                        robot.frames(&s).unwrap().point_on(body, local)
                    };
                    let fd = (position(1.0) - position(-1.0)) / (2.0 * eps);
                    let err = (fd - jp.column(j)).norm();
                    assert!(err < 1e-7 * (1.0 + fd.norm()), "body {i} joint {j}: {err:e}");
                }
            }
        }
    }
}

/// Configurations the projector test sweeps: uniform ones plus stretched and folded ones, near which
/// `J_f` loses rank, and tiny perturbations of them.
fn projector_configurations(robot: &FreeFloatingRobot, rng: &mut rand::rngs::StdRng, count: usize) -> Vec<RobotState> {
    use rand::RngExt;
    let n = robot.joints();
    let mut out = Vec::with_capacity(count);
    while out.len() < count {
        let mut s = common::random_state(robot, rng);
        match out.len() % 4 {
            0 => {}
            1 => {
                // Stretched: every joint after the first straight.
                for j in 1..n {
                    s.q[j] = rng.random_range(-1e-9..1e-9);
                }
            }
            2 => {
                // Folded as far as the limits allow.
                for j in 1..n {
                    s.q[j] = if rng.random_range(0.0..1.0) < 0.5 { robot.q_min()[j] } else { robot.q_max()[j] };
                }
            }
            _ => {
                // Exactly stretched.
                for j in 1..n {
                    s.q[j] = 0.0;
                }
            }
        }
        out.push(s);
    }
    out
}

#[test]
fn projector_identities_hold_everywhere_and_commands_stay_bounded() {
    let mut rng = common::rng(3);
    let mut smallest_sigma = f64::INFINITY;
    for robot in common::robots() {
        let n = robot.joints();
        let mut jac = GeneralizedJacobian::new(&robot);
        let config = *jac.config();
        let gain_bound = (1.0 / config.damping_threshold).max(0.5 / config.max_damping);
        for state in projector_configurations(&robot, &mut rng, 10_000) {
            jac.update(&robot, &state).unwrap();
            let j = jac.j_f();
            let nf = jac.null_projector();
            let tol = (1e-12 * j.norm()).max(jac.cutoff()).max(1e-15);
            assert!(nf.iter().all(|v| v.is_finite()) && jac.pinv().iter().all(|v| v.is_finite()));
            assert!((j * nf).norm() <= tol, "J N = {:e} > {tol:e}", (j * nf).norm());
            assert!((nf * nf - nf).norm() <= 1e-12 * n as f64, "N N - N = {:e}", (nf * nf - nf).norm());
            assert!((nf - nf.transpose()).norm() <= 1e-14);
            // Moore-Penrose conditions of the exact pseudoinverse where J_f has full rank.
            if jac.rank() == 2 {
                let p = jac.pinv();
                let jpj = j * p * j;
                assert!((&jpj - j).norm() <= 1e-9 * j.norm(), "J J+ J - J = {:e}", (&jpj - j).norm());
            }
            smallest_sigma = smallest_sigma.min(jac.singular_values()[1]);
            // Eq. (4) with a unit task velocity and unit phi_dot: the damped task gain is bounded.
            let xdot = Vec2::new(0.6, -0.8);
            let phi = JointVector::from_element(n, 1.0 / (n as f64).sqrt());
            let qdot = jac.task_pinv() * xdot + nf * &phi;
            assert!(qdot.norm() <= gain_bound + 1.0 + 1e-9, "command {} at {state:?}", qdot.norm());
        }
    }
    // The sweep did reach the singular neighbourhood.
    assert!(smallest_sigma < 1e-3, "smallest singular value met: {smallest_sigma:e}");
}

#[test]
fn null_vector_spans_the_null_space_with_positive_orientation() {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let mut jac = GeneralizedJacobian::new(&robot);
    let mut rng = common::rng(4);
    for _ in 0..1000 {
        let state = common::random_state(&robot, &mut rng);
        jac.update(&robot, &state).unwrap();
        let Ok(v) = jac.null_vector() else { continue };
        assert!((v.norm() - 1.0).abs() < 1e-14);
        assert!((jac.j_f() * v).norm() < 1e-14);
        // N_f = n n^T for one redundant degree of freedom.
        assert!((jac.null_projector() - v * v.transpose()).norm() < 1e-12);
        let j = jac.j_f();
        let m = nalgebra::Matrix3::new(j[(0, 0)], j[(0, 1)], j[(0, 2)], j[(1, 0)], j[(1, 1)], j[(1, 2)], v.x, v.y, v.z);
        assert!(m.determinant() > 0.0);
    }
    let five = FreeFloatingRobot::new(ParameterSet::Paper.chain(5)).unwrap();
    let mut jac5 = GeneralizedJacobian::new(&five);
    jac5.update(&five, &RobotState::new(Vector3::zeros(), JointVector::from_element(5, 0.3))).unwrap();
    assert!(matches!(jac5.null_vector(), Err(spacebot_dyn::Error::NotOneRedundantDof { joints: 5, .. })));
}
