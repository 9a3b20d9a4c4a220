//! The relaxed regime's safety filters (issue 35): `cbf`, `cbf:P` and `priority`.

use spacebot_bench::cbf::{CbfConfig, Filter, Method};
use spacebot_bench::policies::by_name;
use spacebot_dyn::math::{JointVector, Real, Vec2};
use spacebot_dyn::{BodyId, ParameterSet, RobotState};
use spacebot_geom::{GeometryConfig, Obstacle, RobotGeometry};
use spacebot_planner::{NullSpacePolicy, Observation, Result, Scenario, Simulator, Termination};

fn start() -> RobotState {
    RobotState::from_degrees(nalgebra::Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0])
}

fn hold(obstacles: &[Vec2], delta: Real) -> Scenario {
    Scenario::hold(ParameterSet::Paper.description(), start(), obstacles, 600).with_delta(delta).unwrap()
}

/// A nominal that asks to leave the path at full rate in a fixed direction, with some null motion.
#[derive(Clone)]
struct Away(Vec2);

impl NullSpacePolicy for Away {
    fn name(&self) -> &str {
        "away"
    }

    fn act(&mut self, o: &Observation<'_>, phi_dot: &mut JointVector) -> Result<()> {
        phi_dot.fill(0.3 * o.phi_max);
        Ok(())
    }

    fn act_relaxed(&mut self, o: &Observation<'_>, phi_dot: &mut JointVector, v_dev: &mut Vec2) -> Result<()> {
        self.act(o, phi_dot)?;
        *v_dev = self.0;
        Ok(())
    }
}

#[test]
fn with_no_barrier_active_the_filter_returns_the_nominal_command_exactly() {
    // An obstacle far beyond the sensing range: no barrier row at all.
    for delta in [0.0, 0.01] {
        let sim = Simulator::new(hold(&[Vec2::new(0.5, 0.5)], delta)).unwrap();
        for nominal in ["gpm-steepest", "sweep", "none"] {
            let mut plain = by_name(nominal, 3).unwrap();
            let mut filtered = by_name(&format!("cbf:{nominal}"), 3).unwrap();
            let (mut a, mut b) = (JointVector::zeros(3), JointVector::zeros(3));
            let (mut va, mut vb) = (Vec2::zeros(), Vec2::zeros());
            plain.act_relaxed(&sim.observation(), &mut a, &mut va).unwrap();
            filtered.act_relaxed(&sim.observation(), &mut b, &mut vb).unwrap();
            assert_eq!(a, b, "{nominal} at delta {delta}");
            assert_eq!(va, vb);
            assert_eq!(filtered.filter_counts().interventions, 0);
            assert_eq!(filtered.name(), format!("cbf:{nominal}"));
        }
    }
    // A nominal that stays within its bounds passes too, deviation included, while inside the tube.
    let sim = Simulator::new(hold(&[Vec2::new(0.5, 0.5)], 0.01)).unwrap();
    let v = Vec2::new(0.003, 0.001);
    let mut filter = Filter::new(Some(Away(v)), Method::Cbf, CbfConfig::default()).unwrap();
    let (mut phi, mut v_dev) = (JointVector::zeros(3), Vec2::zeros());
    filter.act_relaxed(&sim.observation(), &mut phi, &mut v_dev).unwrap();
    assert_eq!(v_dev, v);
    assert_eq!(phi, JointVector::from_element(3, 0.3 * 10f64.to_radians()));
}

#[test]
fn the_filter_keeps_a_nominal_that_pushes_out_inside_the_tube() {
    // No obstacle near: only the tube and the rate bound bind. The nominal leaves at 20 mm/s.
    for (delta, method) in [(0.005, Method::Cbf), (0.01, Method::Cbf), (0.01, Method::Priority)] {
        let mut scenario = hold(&[Vec2::new(0.5, 0.5)], delta);
        scenario.stop_when_clear = false;
        scenario.steps = 100;
        let mut filter = Filter::new(Some(Away(Vec2::new(0.02, 0.0))), method, CbfConfig::default()).unwrap();
        let (outcome, _) = Simulator::new(scenario).unwrap().run(&mut filter).unwrap();
        assert_eq!(outcome.tube_exit, None, "{method:?} at {delta}: {outcome:?}");
        assert_eq!(outcome.termination, Termination::Timeout);
        // It goes to the polygon's boundary (the nominal's pull), not beyond.
        assert!(outcome.max_deviation > 0.8 * delta && outcome.max_deviation <= delta, "{}", outcome.max_deviation);
    }
}

#[test]
fn a_barrier_row_is_the_clearances_derivative() {
    // -p_hat^T J_c q_dot against a central difference of the clearance along the free-floating motion.
    let description = ParameterSet::Paper.description();
    let robot = spacebot_dyn::FreeFloatingRobot::new(description).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let mut jac = spacebot_dyn::GeneralizedJacobian::new(&robot);
    let state = start();
    jac.update(&robot, &state).unwrap();
    let obstacle = Obstacle { center: jac.frames().joint_origin[1] + Vec2::new(0.02, 0.03), radius: 0.005 };
    let qdot = JointVector::from_column_slice(&[0.1, -0.2, 0.15]);
    let mut pj = spacebot_dyn::math::Matrix2xN::zeros(3);
    for component in 0..=3 {
        let c = geometry.pair_distance(jac.frames(), component, &obstacle, 0);
        jac.point_jacobian(BodyId::from_component(component), c.robot_point, &mut pj).unwrap();
        let rate = -(c.direction.transpose() * &pj * &qdot)[0];
        // The base moves with the joints (zero momentum): propagate in mode (a) both ways.
        let distance_at = |h: Real| {
            let mut s = state.clone();
            let mut p =
                spacebot_dyn::Propagator::new(&robot, spacebot_dyn::PropagationConfig { substeps: 8, k_e: 0.0 });
            let sign_qdot = qdot.clone() * h.signum();
            p.step(&robot, &mut s, spacebot_dyn::Command::JointVelocity(&sign_qdot), h.abs(), |_| {
                std::ops::ControlFlow::Continue(())
            })
            .unwrap();
            let mut j = spacebot_dyn::GeneralizedJacobian::new(&robot);
            j.update(&robot, &s).unwrap();
            geometry.pair_distance(j.frames(), component, &obstacle, 0).signed_distance
        };
        let h = 1e-4;
        let numeric = (distance_at(h) - distance_at(-h)) / (2.0 * h);
        assert!((numeric - rate).abs() < 1e-6 * (1.0 + rate.abs()), "component {component}: {numeric} vs {rate}");
    }
}

#[test]
fn conflicting_hard_barriers_are_slackened_and_counted_never_a_panic() {
    // A floor far above the clearance with gamma = 1: the hard rows ask every clearance to jump to
    // 15 cm in one period, which no command meets.
    let config = CbfConfig { d_min: 0.15, gamma: 1.0, ..CbfConfig::default() };
    let sim = Simulator::new(hold(&[Vec2::new(-0.05, -0.05), Vec2::new(0.0, 0.05)], 0.01)).unwrap();
    for method in [Method::Cbf, Method::Priority] {
        let mut filter = Filter::<Box<dyn NullSpacePolicy + Send>>::new(None, method, config).unwrap();
        let (mut phi, mut v) = (JointVector::zeros(3), Vec2::zeros());
        filter.act_relaxed(&sim.observation(), &mut phi, &mut v).unwrap();
        let counts = filter.filter_counts();
        assert_eq!(counts.slackened, 1, "{method:?}: {counts:?}");
        assert_eq!(counts.failed, 0);
        assert!(phi.iter().all(|p| p.is_finite() && p.abs() <= 10f64.to_radians() * (1.0 + 1e-9)));
        assert!(v.x.is_finite() && v.norm() <= spacebot_planner::relaxed::V_DEV_MAX * (1.0 + 1e-9));
    }
    // A bad setting is refused, naming it.
    let bad = CbfConfig { gamma: 1.5, ..CbfConfig::default() };
    let message = Filter::<Box<dyn NullSpacePolicy + Send>>::new(None, Method::Cbf, bad).err().unwrap().to_string();
    assert!(message.contains("gamma") && message.contains("1.5"), "{message}");
    assert!(by_name("cbf:cbf", 3).is_err() && by_name("cbf:priority", 3).is_err());
}
