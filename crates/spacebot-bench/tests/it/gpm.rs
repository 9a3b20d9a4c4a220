//! GPM's analytic gradient against finite differences of its objective.

use nalgebra::{Vector2, Vector3};
use spacebot_bench::{Gpm, GpmConfig, GradientMethod};
use spacebot_dyn::math::JointVector;
use spacebot_dyn::{FreeFloatingRobot, GeneralizedJacobian, ParameterSet, RobotState};
use spacebot_geom::{Clearances, GeometryConfig, Obstacle, RobotGeometry};
use spacebot_planner::{NullSpacePolicy, Observation};

fn gradients(robot: &FreeFloatingRobot, state: &RobotState, obstacles: &[Obstacle]) -> (JointVector, JointVector) {
    let mut jac = GeneralizedJacobian::new(robot);
    jac.update(robot, state).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let mut clearances = Clearances::new(robot);
    geometry.compute(jac.frames(), obstacles, &mut clearances).unwrap();
    let qdot = JointVector::zeros(robot.joints());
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
        tube: 0.0,
        shift: spacebot_dyn::math::Vec2::zeros(),
        v_dev: spacebot_dyn::math::Vec2::zeros(),
    };
    let mut phi = JointVector::zeros(robot.joints());
    let mut analytic = Gpm::with_method(GpmConfig::default(), robot.joints(), GradientMethod::Analytic);
    analytic.act(&observation, &mut phi).unwrap();
    let mut fd = Gpm::with_method(GpmConfig::default(), robot.joints(), GradientMethod::FiniteDifference);
    fd.act(&observation, &mut phi).unwrap();
    (analytic.gradient().clone(), fd.gradient().clone())
}

#[test]
fn analytic_gradient_equals_finite_differences() {
    let mut checked = 0;
    for set in ParameterSet::ALL {
        let robot = FreeFloatingRobot::new(set.description()).unwrap();
        for (q, offset) in [([-45.0, -90.0, 45.0], 0.012), ([20.0, -130.0, 140.0], 0.008), ([36.5, 122.5, 25.6], 0.004)]
        {
            let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.3), &q);
            let frames = robot.frames(&state).unwrap();
            for link in 1..=3 {
                // An obstacle `offset` m off the middle of the link, on either side.
                let (a, b) = frames.link_segment(link);
                let normal = spacebot_dyn::math::perp((b - a).normalize());
                for side in [1.0, -1.0] {
                    let c = (a + b) / 2.0 + normal * side * (offset + 0.005);
                    let obstacles = [Obstacle::new(c, 0.005).unwrap()];
                    let (g, g_fd) = gradients(&robot, &state, &obstacles);
                    // Both are zero only when no component is within the influence distance.
                    assert!(g.norm() > 0.0);
                    let err = (&g - &g_fd).norm() / g.norm();
                    assert!(err < 1e-5, "{set:?} q {q:?} link {link}: analytic {g:?} fd {g_fd:?}");
                    checked += 1;
                }
            }
        }
    }
    assert_eq!(checked, 36);
    let _ = Vector2::<f64>::zeros();
}
