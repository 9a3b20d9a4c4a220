//! Spatial propagation and dynamics against conservation laws: momentum and the centre of mass over a
//! 600-step run, from differences of every body's pose (the momentum map is not used); the end-effector
//! under pure null motion; the joint-limit rule; the inertia matrix against the momentum map and the
//! kinetic energy; energy and momentum under forward dynamics.

use crate::spatial_common;

use std::ops::ControlFlow;

use nalgebra::Quaternion;
use spacebot_dyn::PropagationConfig;
use spacebot_dyn::math::{Iso3, JointVector, Quat, Vec3};
use spacebot_dyn::spatial::{
    SpatialCommand, SpatialDynamics, SpatialJacobian, SpatialPropagator, SpatialRobot, SpatialState,
};
use spatial_common as common;

/// Momentum of the motion through `state` under the held command, from differences of every body's
/// pose along a fine propagation: four sub-steps of `eps` give the poses at 0, eps, .., 4 eps, and the
/// fourth-order central difference at 2 eps.
fn momentum_along(
    robot: &SpatialRobot,
    state: &SpatialState,
    command: SpatialCommand<'_>,
) -> (Vec3, Vec3, SpatialState) {
    let eps = 1e-3;
    let mut probe = SpatialPropagator::new(robot, PropagationConfig { substeps: 4, ..Default::default() });
    let mut poses = vec![robot.frames(state).unwrap()];
    let mut s = state.clone();
    probe
        .step(robot, &mut s, command, 4.0 * eps, |sub| {
            poses.push(sub.frames.clone());
            ControlFlow::Continue(())
        })
        .unwrap();
    let mid = &poses[2];
    let (mut p, mut l) = (Vec3::zeros(), Vec3::zeros());
    for k in 0..robot.bodies() {
        let c = |i: usize| poses[i].centroid[k];
        let r = |i: usize| poses[i].body[k].rotation.to_rotation_matrix().into_inner();
        let v = (c(0) - c(1) * 8.0 + c(3) * 8.0 - c(4)) / (12.0 * eps);
        let r_dot = (r(0) - r(1) * 8.0 + r(3) * 8.0 - r(4)) / (12.0 * eps);
        let w = r_dot * r(2).transpose();
        let w = Vec3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]) * 0.5;
        let m = robot.inertial(k).mass;
        p += v * m;
        l += (mid.centroid[k] - mid.center_of_mass).cross(&(v * m)) + mid.inertia[k] * w;
    }
    (p, l, s)
}

#[test]
fn momentum_and_centre_of_mass_stay_put_over_600_steps_by_differences_of_the_poses() {
    for robot in common::robots() {
        let dt = robot.description().settings.control_period;
        let rate = robot.description().settings.max_joint_rate_deg.to_radians();
        let mut state = SpatialState::from_degrees(
            [0.2, -0.1, 0.3],
            [10.0, -20.0, 30.0],
            &[20.0, 50.0, -30.0, 70.0, 20.0, -40.0, 10.0],
        );
        let mut propagator = SpatialPropagator::new(&robot, PropagationConfig::default());
        let mut jac = SpatialJacobian::new(&robot);
        jac.update(&robot, &state).unwrap();
        let start_pose = jac.frames().end_effector;
        let com0 = jac.frames().center_of_mass;
        let mut rng = common::rng(7);
        let (mut worst_p, mut worst_l, mut worst_com): (f64, f64, f64) = (0.0, 0.0, 0.0);
        for step in 0..600 {
            // The hold task with a random null rate within the bound, and the pose path moving slowly.
            let phi_dot = common::random_vector(robot.joints(), rate, &mut rng);
            let v_des = Vec3::new(0.001, -0.0005, 0.0008);
            let t = step as f64 * dt;
            let pose_des = Iso3::from_parts((start_pose.translation.vector + v_des * t).into(), start_pose.rotation);
            let command = SpatialCommand::NullSpace { pose_des, v_des, omega_des: Vec3::zeros(), phi_dot: &phi_dot };
            if step % 20 == 0 {
                let (p, l, _) = momentum_along(&robot, &state, command);
                worst_p = worst_p.max(p.norm());
                worst_l = worst_l.max(l.norm());
            }
            propagator.step(&robot, &mut state, command, dt, |_| ControlFlow::Continue(())).unwrap();
            let com = robot.frames(&state).unwrap().center_of_mass;
            worst_com = worst_com.max((com - com0).norm());
        }
        assert!(worst_p < 1e-9, "{}: linear momentum {worst_p:e}", robot.description().name);
        assert!(worst_l < 1e-9, "{}: angular momentum {worst_l:e}", robot.description().name);
        assert!(worst_com < 1e-9, "{}: the centre of mass moved {worst_com:e} m", robot.description().name);
        // The base did move: the check is not vacuous.
        assert!(state.base.rotation.angle() > 1e-4);
    }
}

#[test]
fn pure_null_motion_at_full_speed_keeps_the_end_effector_pose() {
    for robot in common::robots() {
        let dt = robot.description().settings.control_period;
        let rate = robot.description().settings.max_joint_rate_deg.to_radians();
        let mut state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[20.0, 50.0, -30.0, 70.0, 20.0, -40.0, 10.0]);
        let mut propagator = SpatialPropagator::new(&robot, PropagationConfig::default());
        let mut jac = SpatialJacobian::new(&robot);
        jac.update(&robot, &state).unwrap();
        let pose_des = jac.frames().end_effector;
        let (mut worst_p, mut worst_r, mut travelled) = (0.0_f64, 0.0_f64, 0.0);
        for _ in 0..600 {
            jac.update(&robot, &state).unwrap();
            // Full speed along the self-motion curve: phi_dot = rate sign(n).
            let Ok(n) = jac.null_vector() else { break };
            let phi_dot = n.map(|x| rate * x.signum());
            let command = SpatialCommand::NullSpace {
                pose_des,
                v_des: Vec3::zeros(),
                omega_des: Vec3::zeros(),
                phi_dot: &phi_dot,
            };
            let q0 = state.q.clone();
            let report = propagator.step(&robot, &mut state, command, dt, |_| ControlFlow::Continue(())).unwrap();
            travelled += (&state.q - q0).norm();
            if report.step.limit.is_some() {
                break;
            }
            worst_p = worst_p.max(report.step.end_effector_error.unwrap());
            worst_r = worst_r.max(report.orientation_error.unwrap());
        }
        assert!(travelled > 0.5, "the arm moved {travelled} rad");
        assert!(worst_p < 1e-6, "position error {worst_p:e} m");
        assert!(worst_r < 1e-6, "orientation error {worst_r:e} rad");
    }
}

#[test]
fn no_joint_crosses_its_limit_under_null_motion_pushed_against_it() {
    let robot = &common::robots()[0];
    let mut propagator = SpatialPropagator::new(robot, PropagationConfig::default());
    let mut state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[20.0, 50.0, -30.0, 70.0, 20.0, -40.0, 10.0]);
    let mut jac = SpatialJacobian::new(robot);
    jac.update(robot, &state).unwrap();
    let pose_des = jac.frames().end_effector;
    let mut limited = false;
    for _ in 0..3000 {
        jac.update(robot, &state).unwrap();
        let Ok(n) = jac.null_vector() else { break };
        let phi_dot = n * 2.0;
        let command =
            SpatialCommand::NullSpace { pose_des, v_des: Vec3::zeros(), omega_des: Vec3::zeros(), phi_dot: &phi_dot };
        let report = propagator.step(robot, &mut state, command, 0.1, |_| ControlFlow::Continue(())).unwrap();
        assert!(robot.within_limits(&state.q), "{:?}", state.q.as_slice());
        limited |= report.step.null_scale < 1.0 || report.step.limit.is_some();
        if limited {
            break;
        }
    }
    assert!(limited, "the run never came near a limit");
}

#[test]
fn mode_a_conserves_momentum_and_rejects_bad_input() {
    let robot = &common::robots()[1];
    let mut propagator = SpatialPropagator::new(robot, PropagationConfig::default());
    let state0 =
        SpatialState::from_degrees([1.0, 2.0, 3.0], [5.0, 10.0, 15.0], &[10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0]);
    let qdot = JointVector::from_row_slice(&[0.02, -0.01, 0.03, 0.01, -0.02, 0.01, 0.02]);
    let (p, l, _) = momentum_along(robot, &state0, SpatialCommand::JointVelocity(&qdot));
    assert!(p.norm() < 1e-9 && l.norm() < 1e-9, "{p} {l}");
    let mut state = state0.clone();
    let bad = JointVector::from_element(7, f64::NAN);
    let err =
        propagator.step(robot, &mut state, SpatialCommand::JointVelocity(&bad), 0.1, |_| ControlFlow::Continue(()));
    assert!(matches!(err, Err(spacebot_dyn::Error::NonFinite { .. })));
    let short = JointVector::zeros(3);
    let err =
        propagator.step(robot, &mut state, SpatialCommand::JointVelocity(&short), 0.1, |_| ControlFlow::Continue(()));
    assert!(matches!(err, Err(spacebot_dyn::Error::DimensionMismatch { .. })));
    let err =
        propagator.step(robot, &mut state, SpatialCommand::JointVelocity(&qdot), -0.1, |_| ControlFlow::Continue(()));
    assert!(matches!(err, Err(spacebot_dyn::Error::InvalidParameter { .. })));
    assert_eq!(state, state0);
    // A quaternion that is not of unit norm is refused.
    let mut skewed = state0.clone();
    skewed.base.rotation = Quat::new_unchecked(Quaternion::new(2.0, 0.0, 0.0, 0.0));
    assert!(robot.check_state(&skewed).is_err());
}

#[test]
fn the_inertia_matrix_holds_the_momentum_map_and_the_kinetic_energy() {
    let mut rng = common::rng(8);
    for robot in common::robots() {
        let n = robot.joints();
        let mut dynamics = SpatialDynamics::new(&robot);
        let mut jac = SpatialJacobian::new(&robot);
        for _ in 0..50 {
            let state = common::random_state(&robot, 0.0, &mut rng);
            jac.update(&robot, &state).unwrap();
            let m = dynamics.mass_matrix(&robot, &state).unwrap().clone();
            let scale = m.norm();
            // Rows 0-5 of M are [H_b, H_bm], formed here from body Jacobians and there by composite bodies.
            assert!((m.view((0, 0), (6, 6)) - jac.h_b()).norm() < 1e-11 * scale);
            assert!((m.view((0, 6), (6, n)) - jac.h_bm()).norm() < 1e-11 * scale);
            let nu = common::random_vector(n + 6, 1.0, &mut rng);
            let (v, w) = (Vec3::new(nu[0], nu[1], nu[2]), Vec3::new(nu[3], nu[4], nu[5]));
            let qdot = JointVector::from_iterator(n, nu.iter().skip(6).copied());
            let t = robot.kinetic_energy(jac.frames(), &v, &w, &qdot).unwrap();
            assert!((0.5 * nu.dot(&(&m * &nu)) - t).abs() < 1e-11 * (1.0 + t));
            assert!(m.clone().cholesky().is_some(), "M is positive definite");
        }
    }
}

/// One RK4 step of the free-floating dynamics: state and generalized velocity together.
fn dynamics_step(
    robot: &SpatialRobot,
    dynamics: &mut SpatialDynamics,
    state: &mut SpatialState,
    nu: &mut JointVector,
    tau: &JointVector,
    h: f64,
) {
    let n = robot.joints();
    let derivative = |dynamics: &mut SpatialDynamics, s: &SpatialState, nu: &JointVector| {
        let mut acc = JointVector::zeros(n + 6);
        dynamics.forward_dynamics(robot, s, nu, tau, &mut acc).unwrap();
        acc
    };
    let advance = |s: &SpatialState, nu: &JointVector, h: f64| {
        let v = Vec3::new(nu[0], nu[1], nu[2]);
        let w = Vec3::new(nu[3], nu[4], nu[5]);
        let quat = s.base.rotation.quaternion().coords
            + (Quaternion::from_imag(w) * s.base.rotation.quaternion()).coords * (0.5 * h);
        let base =
            Iso3::from_parts((s.base.translation.vector + v * h).into(), Quat::new_normalize(Quaternion::from(quat)));
        let q = &s.q + JointVector::from_iterator(n, nu.iter().skip(6).copied()) * h;
        SpatialState::new(base, q)
    };
    // RK4 over (pose, nu) with the pose advanced along each stage's velocity (first order in the stage,
    // fourth order overall through the weights on nu).
    let k1 = derivative(dynamics, state, nu);
    let s2 = advance(state, nu, 0.5 * h);
    let nu2 = &*nu + &k1 * (0.5 * h);
    let k2 = derivative(dynamics, &s2, &nu2);
    let s3 = advance(state, &nu2, 0.5 * h);
    let nu3 = &*nu + &k2 * (0.5 * h);
    let k3 = derivative(dynamics, &s3, &nu3);
    let s4 = advance(state, &nu3, h);
    let nu4 = &*nu + &k3 * h;
    let k4 = derivative(dynamics, &s4, &nu4);
    let mean_nu = (&*nu + &nu2 * 2.0 + &nu3 * 2.0 + &nu4) / 6.0;
    *state = advance(state, &mean_nu, h);
    *nu += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
}

#[test]
fn forward_dynamics_conserves_energy_without_torque_and_momentum_with_it() {
    let robot = &common::robots()[0];
    let n = robot.joints();
    let mut dynamics = SpatialDynamics::new(robot);
    let mut jac = SpatialJacobian::new(robot);
    let mut state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[20.0, 50.0, -30.0, 70.0, 20.0, -40.0, 10.0]);
    // Start with zero momentum: joint rates and the base twist J_bm q_dot.
    let qdot = JointVector::from_row_slice(&[0.3, -0.2, 0.4, 0.1, -0.3, 0.2, 0.5]);
    jac.update(robot, &state).unwrap();
    let twist = jac.j_bm() * &qdot;
    let mut nu = JointVector::from_iterator(n + 6, twist.iter().copied().chain(qdot.iter().copied()));
    let energy = |state: &SpatialState, nu: &JointVector| {
        let f = robot.frames(state).unwrap();
        let q = JointVector::from_iterator(n, nu.iter().skip(6).copied());
        robot.kinetic_energy(&f, &Vec3::new(nu[0], nu[1], nu[2]), &Vec3::new(nu[3], nu[4], nu[5]), &q).unwrap()
    };
    let momentum = |state: &SpatialState, nu: &JointVector| {
        let f = robot.frames(state).unwrap();
        let q = JointVector::from_iterator(n, nu.iter().skip(6).copied());
        robot.momentum(&f, &Vec3::new(nu[0], nu[1], nu[2]), &Vec3::new(nu[3], nu[4], nu[5]), &q).unwrap()
    };
    let t0 = energy(&state, &nu);
    let zero = JointVector::zeros(n);
    for _ in 0..200 {
        dynamics_step(robot, &mut dynamics, &mut state, &mut nu, &zero, 1e-3);
    }
    let drift = (energy(&state, &nu) - t0).abs() / t0;
    assert!(drift < 1e-9, "energy drift {drift:e}");
    let (p, l) = momentum(&state, &nu);
    assert!(p.norm() < 1e-9 && l.norm() < 1e-9, "{p} {l}");
    // Joint torques are internal: the momentum stays zero, and the energy changes by the torques' work.
    let tau = JointVector::from_row_slice(&[1.0, -2.0, 0.5, 1.5, -0.5, 0.3, 0.2]);
    let mut work = 0.0;
    let t1 = energy(&state, &nu);
    for _ in 0..200 {
        let before: f64 = (0..n).map(|j| tau[j] * nu[j + 6]).sum();
        dynamics_step(robot, &mut dynamics, &mut state, &mut nu, &tau, 1e-3);
        let after: f64 = (0..n).map(|j| tau[j] * nu[j + 6]).sum();
        work += 0.5 * (before + after) * 1e-3;
    }
    let (p, l) = momentum(&state, &nu);
    assert!(p.norm() < 1e-9 && l.norm() < 1e-9, "{p} {l}");
    let change = energy(&state, &nu) - t1;
    assert!((change - work).abs() < 1e-5 * work.abs().max(1e-3), "energy change {change} vs work {work}");
}
