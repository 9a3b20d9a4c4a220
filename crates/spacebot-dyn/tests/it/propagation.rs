//! Momentum-conserving propagation in both modes of SPEC section 3, and the joint-limit rule.

use crate::common;

use std::ops::ControlFlow;

use nalgebra::Vector3;
use spacebot_dyn::math::{JointVector, Vec2};
use spacebot_dyn::{
    Command, FreeFloatingRobot, GeneralizedJacobian, ParameterSet, PropagationConfig, Propagator, RobotState,
};

const DT: f64 = 0.1;

fn go(_: &spacebot_dyn::SubStep<'_>) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

#[test]
fn random_joint_commands_keep_momentum_zero_and_the_centre_of_mass_fixed() {
    let mut rng = common::rng(20);
    for robot in common::robots() {
        let n = robot.joints();
        let mut prop = Propagator::new(&robot, PropagationConfig::default());
        let mut jac = GeneralizedJacobian::new(&robot);
        let mut state = common::random_state_inside(&robot, 0.5, &mut rng);
        let com0 = robot.frames(&state).unwrap().center_of_mass;
        let mut worst_com: f64 = 0.0;
        let mut worst_momentum: f64 = 0.0;
        for _ in 0..600 {
            // Random rates up to 0.5 rad/s: joints may meet their limits, which the rule handles.
            let qdot = common::random_vector(n, 0.5, &mut rng);
            prop.step(&robot, &mut state, Command::JointVelocity(&qdot), DT, |sub| {
                // Momentum at every sub-step, from the state and the rate actually applied.
                worst_com = worst_com.max((sub.frames.center_of_mass - com0).norm());
                ControlFlow::Continue(())
            })
            .unwrap();
            assert!(robot.within_limits(&state.q));
            jac.update(&robot, &state).unwrap();
            let applied = prop.command_at_start();
            let xb_dot = jac.j_bm() * applied;
            let (p, l) = robot.momentum(jac.frames(), &xb_dot, applied).unwrap();
            worst_momentum = worst_momentum.max(p.norm()).max(l.abs());
        }
        assert!(worst_com < 1e-9, "{}: centre of mass moved {worst_com:e} m", robot.description().name);
        assert!(worst_momentum < 1e-9, "momentum {worst_momentum:e}");
    }
}

/// `phi_dot` at full speed along the self-motion curve: `+-phi_max sign(n)`.
fn full_speed(jac: &GeneralizedJacobian, sign: f64, phi_max: f64) -> JointVector {
    let v = jac.null_vector().unwrap();
    JointVector::from_iterator(3, v.iter().map(|c| sign * phi_max * c.signum()))
}

/// Runs 600 steps of full-speed null-space motion (direction reversed every 100 steps) and returns the
/// largest end-effector excursion from its start.
fn null_space_excursion(mode_b: bool, k_e: f64, set: ParameterSet) -> f64 {
    let robot = FreeFloatingRobot::new(set.description()).unwrap();
    let mut state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let mut prop = Propagator::new(&robot, PropagationConfig { k_e, ..PropagationConfig::default() });
    let mut jac = GeneralizedJacobian::new(&robot);
    jac.update(&robot, &state).unwrap();
    let x0 = jac.frames().end_effector;
    let phi_max = 10f64.to_radians();
    let mut worst: f64 = 0.0;
    for step in 0..600 {
        jac.update(&robot, &state).unwrap();
        let sign = if (step / 100) % 2 == 0 { 1.0 } else { -1.0 };
        let phi = full_speed(&jac, sign, phi_max);
        if mode_b {
            prop.step(
                &robot,
                &mut state,
                Command::NullSpace { x_des: x0, xdot_des: Vec2::zeros(), phi_dot: &phi },
                DT,
                go,
            )
            .unwrap();
        } else {
            // Mode (a): Eq. (4) evaluated once and held for the period.
            let correction = (x0 - jac.frames().end_effector) * k_e;
            let qdot = jac.task_pinv() * correction + jac.null_projector() * &phi;
            prop.step(&robot, &mut state, Command::JointVelocity(&qdot), DT, go).unwrap();
        }
        worst = worst.max((robot.frames(&state).unwrap().end_effector - x0).norm());
    }
    worst
}

#[test]
fn closed_loop_null_space_motion_keeps_the_end_effector_still() {
    for set in ParameterSet::ALL {
        let b = null_space_excursion(true, 2.0, set);
        let a = null_space_excursion(false, 2.0, set);
        let b_without_k_e = null_space_excursion(true, 0.0, set);
        let a_without_k_e = null_space_excursion(false, 0.0, set);
        eprintln!(
            "{set:?}: mode (b) {b:e}, mode (a) {a:e}, (b) without K_e {b_without_k_e:e}, (a) without K_e {a_without_k_e:e}"
        );
        assert!(b < 1e-6, "mode (b) moved the end-effector {b:e} m");
        assert!(a > 10.0 * b && a > 1e-6, "mode (a) drift {a:e} should be measurably larger than (b) {b:e}");
        assert!(a_without_k_e > a, "without K_e mode (a) should drift further: {a_without_k_e:e} vs {a:e}");
        // Mode (b) integrates Eq. (4) so closely that without K_e there is next to nothing to correct:
        // it stays within the same bound.
        assert!(b_without_k_e < 1e-6, "mode (b) without K_e moved {b_without_k_e:e} m");
    }
}

#[test]
fn null_part_is_scaled_at_limits_and_a_task_crossing_stops_the_joint_with_an_event() {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let mut prop = Propagator::new(&robot, PropagationConfig::default());
    let mut jac = GeneralizedJacobian::new(&robot);
    // Joint 3 half a degree below its upper limit, at the configuration of a grid where the self-motion
    // curve raises it fastest; phi_dot follows the curve at full speed in the direction that raises q3.
    let mut best = (0.0, RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[0.0, 0.0, 159.5]));
    for a in (-110..=110).step_by(10) {
        for b in (-150..=150).step_by(10) {
            let candidate = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[a as f64, b as f64, 159.5]);
            jac.update(&robot, &candidate).unwrap();
            let rate = jac.null_vector().map(|v| v[2].abs()).unwrap_or(0.0);
            if rate > best.0 {
                best = (rate, candidate);
            }
        }
    }
    let mut state = best.1;
    jac.update(&robot, &state).unwrap();
    let x0 = jac.frames().end_effector;
    let mut scaled = false;
    for _ in 0..20 {
        jac.update(&robot, &state).unwrap();
        let v = jac.null_vector().unwrap();
        let sign = v[2].signum();
        let phi = JointVector::from_iterator(3, v.iter().map(|c| sign * 10f64.to_radians() * c.signum()));
        let report = prop
            .step(&robot, &mut state, Command::NullSpace { x_des: x0, xdot_des: Vec2::zeros(), phi_dot: &phi }, DT, go)
            .unwrap();
        assert!(robot.within_limits(&state.q), "{:?}", state.q);
        scaled |= report.null_scale < 1.0;
        assert!(report.limit.is_none(), "the task part alone never crosses here");
        assert!(report.end_effector_error.unwrap() < 1e-6);
    }
    assert!(scaled, "the null part must have been scaled down near the limit");
    assert!(robot.q_max()[2] - state.q[2] < 0.01, "joint 3 approached its limit: {}", state.q[2]);

    // A task motion that needs joint 1 beyond its limit: the joint stops and an event names it.
    let mut state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[119.5, -60.0, 40.0]);
    let qdot = JointVector::from_vec(vec![0.5, 0.0, 0.0]);
    let report = prop.step(&robot, &mut state, Command::JointVelocity(&qdot), DT, go).unwrap();
    let event = report.limit.expect("a limit event");
    assert_eq!(event.joint, 1);
    assert_eq!(report.limited_joints, 1);
    assert!(state.q[0] <= robot.q_max()[0]);
}

#[test]
fn observer_sees_every_substep_and_can_stop_the_period() {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let mut prop = Propagator::new(&robot, PropagationConfig { substeps: 8, k_e: 2.0 });
    let mut state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[20.0, -130.0, 140.0]);
    let qdot = JointVector::from_vec(vec![0.1, -0.1, 0.2]);
    let mut seen = Vec::new();
    let report = prop
        .step(&robot, &mut state, Command::JointVelocity(&qdot), DT, |sub| {
            seen.push(sub.time);
            if sub.index == 4 { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
        })
        .unwrap();
    assert!(report.stopped);
    assert_eq!(report.substeps, 5);
    assert_eq!(seen.len(), 5);
    assert!((seen[4] - 5.0 * DT / 8.0).abs() < 1e-15);
    // The state is that of the last sub-step: joint 1 moved 0.1 rad/s for 5/8 of the period.
    assert!((state.q[0] - (20f64.to_radians() + 0.1 * 5.0 * DT / 8.0)).abs() < 1e-12);
}

#[test]
fn bad_commands_are_typed_errors_and_leave_the_state_unchanged() {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let mut prop = Propagator::new(&robot, PropagationConfig::default());
    let mut state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[20.0, -130.0, 140.0]);
    let before = state.clone();
    let short = JointVector::from_vec(vec![0.1, 0.2]);
    let err = prop.step(&robot, &mut state, Command::JointVelocity(&short), DT, go).unwrap_err();
    assert!(matches!(err, spacebot_dyn::Error::DimensionMismatch { expected: 3, got: 2, .. }), "{err}");
    let nan = JointVector::from_vec(vec![0.1, f64::NAN, 0.2]);
    let err = prop
        .step(
            &robot,
            &mut state,
            Command::NullSpace { x_des: Vec2::zeros(), xdot_des: Vec2::zeros(), phi_dot: &nan },
            DT,
            go,
        )
        .unwrap_err();
    assert!(matches!(err, spacebot_dyn::Error::NonFinite { index: 1, .. }), "{err}");
    let ok = JointVector::zeros(3);
    let err = prop.step(&robot, &mut state, Command::JointVelocity(&ok), -0.1, go).unwrap_err();
    assert!(matches!(err, spacebot_dyn::Error::InvalidParameter { .. }), "{err}");
    let mut bad_state = state.clone();
    bad_state.base.z = f64::INFINITY;
    assert!(matches!(
        prop.step(&robot, &mut bad_state, Command::JointVelocity(&ok), DT, go),
        Err(spacebot_dyn::Error::NonFinite { .. })
    ));
    assert_eq!(state, before);
}

#[test]
fn a_kept_jacobian_is_reused_only_for_its_own_robot_and_state() {
    // Two robots of the same shape with other masses, so their Jacobians differ at the same state.
    let light = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let heavy = FreeFloatingRobot::new(ParameterSet::Paper.description().with_base_mass(10.0)).unwrap();
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let phi = JointVector::from_vec(vec![0.1, -0.1, 0.05]);
    let x_des = light.frames(&state).unwrap().end_effector;
    let command = Command::NullSpace { x_des, xdot_des: Vec2::zeros(), phi_dot: &phi };
    let fresh = |robot: &FreeFloatingRobot| {
        let mut s = state.clone();
        Propagator::new(robot, PropagationConfig::default()).step(robot, &mut s, command, DT, go).unwrap();
        s
    };
    let mut shared = Propagator::new(&light, PropagationConfig::default());
    for (first, second) in [(&light, &heavy), (&heavy, &light), (&light, &light)] {
        shared.evaluate(first, &state).unwrap();
        let mut s = state.clone();
        shared.step(second, &mut s, command, DT, go).unwrap();
        let want = fresh(second);
        assert_eq!(s.q, want.q, "a step after evaluating another robot (or the same) is a fresh step");
        assert_eq!(s.base, want.base);
    }
    // After a step the kept Jacobian is that of the end state.
    let mut s = state.clone();
    shared.step(&heavy, &mut s, command, DT, go).unwrap();
    let mut reference = GeneralizedJacobian::new(&heavy);
    reference.update(&heavy, &s).unwrap();
    assert_eq!(shared.jacobian().null_projector(), reference.null_projector());
    assert_ne!(fresh(&light).q, fresh(&heavy).q, "the two robots move differently");
}
