//! Forward dynamics: conservation laws and the power balance.

use crate::common;

use spacebot_dyn::math::{BasePose, JointVector};
use spacebot_dyn::{Dynamics, FreeFloatingRobot, GeneralizedJacobian, RobotState};

/// The system state of the dynamics: configuration and generalized velocity.
#[derive(Clone)]
struct Motion {
    state: RobotState,
    base_velocity: BasePose,
    qdot: JointVector,
}

/// One RK4 step of the forward dynamics with constant torques.
fn rk4(robot: &FreeFloatingRobot, dynamics: &mut Dynamics, m: &Motion, tau: &JointVector, h: f64) -> Motion {
    let n = robot.joints();
    let mut derivative = |x: &Motion| {
        let mut base_acc = BasePose::zeros();
        let mut qddot = JointVector::zeros(n);
        dynamics.forward_dynamics(robot, &x.state, &x.base_velocity, &x.qdot, tau, &mut base_acc, &mut qddot).unwrap();
        (x.base_velocity, x.qdot.clone(), base_acc, qddot)
    };
    let advance = |x: &Motion, k: &(BasePose, JointVector, BasePose, JointVector), s: f64| Motion {
        state: RobotState::new(x.state.base + k.0 * s, &x.state.q + &k.1 * s),
        base_velocity: x.base_velocity + k.2 * s,
        qdot: &x.qdot + &k.3 * s,
    };
    let k1 = derivative(m);
    let k2 = derivative(&advance(m, &k1, h / 2.0));
    let k3 = derivative(&advance(m, &k2, h / 2.0));
    let k4 = derivative(&advance(m, &k3, h));
    let combine = |a: &BasePose, b: &BasePose, c: &BasePose, d: &BasePose| (a + b * 2.0 + c * 2.0 + d) * (h / 6.0);
    let combine_q =
        |a: &JointVector, b: &JointVector, c: &JointVector, d: &JointVector| (a + b * 2.0 + c * 2.0 + d) * (h / 6.0);
    Motion {
        state: RobotState::new(
            m.state.base + combine(&k1.0, &k2.0, &k3.0, &k4.0),
            &m.state.q + combine_q(&k1.1, &k2.1, &k3.1, &k4.1),
        ),
        base_velocity: m.base_velocity + combine(&k1.2, &k2.2, &k3.2, &k4.2),
        qdot: &m.qdot + combine_q(&k1.3, &k2.3, &k3.3, &k4.3),
    }
}

/// A random motion with zero momentum: random joint rates, base velocity from the momentum map.
fn zero_momentum_motion(robot: &FreeFloatingRobot, rng: &mut rand::rngs::StdRng) -> Motion {
    let state = common::random_state(robot, rng);
    let qdot = common::random_vector(robot.joints(), 1.0, rng);
    let mut jac = GeneralizedJacobian::new(robot);
    jac.update(robot, &state).unwrap();
    Motion { base_velocity: jac.j_bm() * &qdot, state, qdot }
}

#[test]
fn torque_free_motion_conserves_energy_and_momentum_and_follows_the_momentum_map() {
    let mut rng = common::rng(30);
    for robot in common::robots() {
        let mut dynamics = Dynamics::new(&robot);
        let mut jac = GeneralizedJacobian::new(&robot);
        let tau = JointVector::zeros(robot.joints());
        let mut m = zero_momentum_motion(&robot, &mut rng);
        let frames = robot.frames(&m.state).unwrap();
        let e0 = robot.kinetic_energy(&frames, &m.base_velocity, &m.qdot).unwrap();
        let com0 = frames.center_of_mass;
        // 5 s of free motion at 1 ms.
        for _ in 0..5000 {
            m = rk4(&robot, &mut dynamics, &m, &tau, 1e-3);
        }
        let frames = robot.frames(&m.state).unwrap();
        let e = robot.kinetic_energy(&frames, &m.base_velocity, &m.qdot).unwrap();
        let (p, l) = robot.momentum(&frames, &m.base_velocity, &m.qdot).unwrap();
        let scale = robot.total_mass() * (1.0 + m.qdot.norm());
        assert!((e - e0).abs() < 1e-8 * e0, "{}: energy {e0} -> {e}", robot.description().name);
        assert!(p.norm() < 1e-9 * scale && l.abs() < 1e-9 * scale, "P = {p:?}, L = {l}");
        assert!((frames.center_of_mass - com0).norm() < 1e-9);
        // Zero momentum is preserved, so the base still moves as Eq. (2) says.
        jac.update(&robot, &m.state).unwrap();
        let predicted = jac.j_bm() * &m.qdot;
        assert!((predicted - m.base_velocity).norm() < 1e-8 * (1.0 + m.base_velocity.norm()));
    }
}

#[test]
fn joint_torques_do_work_at_the_rate_tau_dot_qdot_and_keep_momentum_zero() {
    let mut rng = common::rng(31);
    for robot in common::robots() {
        let n = robot.joints();
        let mut dynamics = Dynamics::new(&robot);
        for _ in 0..20 {
            let m = zero_momentum_motion(&robot, &mut rng);
            let tau = common::random_vector(n, 2.0, &mut rng);
            let h = 1e-5;
            let energy =
                |x: &Motion| robot.kinetic_energy(&robot.frames(&x.state).unwrap(), &x.base_velocity, &x.qdot).unwrap();
            let forward = rk4(&robot, &mut dynamics, &m, &tau, h);
            let backward = rk4(&robot, &mut dynamics, &m, &tau, -h);
            // dT/dt by central differences equals the power of the joint torques (the base is unactuated).
            let power = (energy(&forward) - energy(&backward)) / (2.0 * h);
            let expected = tau.dot(&m.qdot);
            assert!((power - expected).abs() < 1e-7 * (1.0 + expected.abs()), "{power} vs {expected}");
            let (p, l) =
                robot.momentum(&robot.frames(&forward.state).unwrap(), &forward.base_velocity, &forward.qdot).unwrap();
            assert!(p.norm() < 1e-9 && l.abs() < 1e-9, "internal torques changed the momentum: {p:?} {l}");
        }
    }
}
