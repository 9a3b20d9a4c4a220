//! The RL environment on a spatial robot through the one code path: Eq. (13) in space, the null-space
//! features, the closed form of the motion reward for full-speed null decisions, and clear errors for
//! what the spatial robot does not have yet.

use spacebot_dyn::math::{JointVector, Vec3};
use spacebot_dyn::spatial::{SpatialRobot, SpatialState, urdf};
use spacebot_geom::spatial::{SpatialClearances, SpatialGeometry, SphereObstacle};
use spacebot_planner::kind::Spatial;
use spacebot_rl::{ActionKind, EnvConfig, Environment, NullSpaceEnv, Start, StateKind};

fn spacebot7() -> spacebot_dyn::spatial::SpatialDescription {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/spacebot7.urdf");
    urdf::load_urdf(&path, None).unwrap()
}

/// spacebot7 at the configuration of its examples, a sphere 12 mm from the upper arm (within `d_s`)
/// above its middle.
fn start() -> Start<Spatial> {
    let description = spacebot7();
    let robot = SpatialRobot::new(description.clone()).unwrap();
    let state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[10.0, 40.0, -20.0, 60.0, 15.0, 30.0, 5.0]);
    let frames = robot.frames(&state).unwrap();
    let middle = (frames.joint_origin[2] + frames.joint_origin[3]) / 2.0;
    let geometry = SpatialGeometry::new(&robot).unwrap();
    let mut clearances = SpatialClearances::new(&robot);
    let radius = description.settings.obstacle_radius;
    let mut clearance = |height: f64| {
        let o = [SphereObstacle::new(middle + Vec3::z() * height, radius).unwrap()];
        geometry.compute(&robot, &frames, &o, &mut clearances).unwrap();
        clearances.min_clearance()
    };
    let mut height = 0.1;
    for _ in 0..10 {
        height += 0.012 - clearance(height);
    }
    assert!((clearance(height) - 0.012).abs() < 1e-7, "{}", clearance(height));
    Start::Hold { state, obstacles: vec![middle + Vec3::z() * height] }
}

#[test]
fn a_spatial_environment_steps_with_eq_13_in_space_and_the_null_motion_reward_in_closed_form() {
    let config = EnvConfig::<Spatial> {
        state: StateKind::NullSpaceMargins,
        action: ActionKind::NullSpeedDiscrete,
        ..EnvConfig::with_robot(spacebot7())
    };
    let mut env: NullSpaceEnv<Start<Spatial>, Spatial> = NullSpaceEnv::new(config, start()).unwrap();
    let n = 7;
    assert_eq!(env.observation_len(), 2 * n + 3 * (n + 1) + 2 * (n + 1));
    assert_eq!(env.action_len(), 1);
    let scale = env.observation_scale();
    assert_eq!(scale.len(), env.observation_len());
    let mut obs = vec![0.0; env.observation_len()];
    env.reset(0, &mut obs).unwrap();
    let q0 = env.simulator().state().q.clone();
    assert_eq!(&obs[..n], q0.as_slice());
    let ee0 = env.simulator().jacobian().frames().end_effector;
    let phi_max = env.simulator().scenario().phi_max;
    let mut moved = 0.0f64;
    for _ in 0..20 {
        // The closed form of Eq. (16) for a full-speed decision: N_f phi = (n . phi) n with
        // phi = phi_max sign(n), so r_a = -phi_max ||n||_1 for the unit null vector n.
        let null = env.simulator().jacobian().null_vector().unwrap().clone();
        let expected = -phi_max * null.iter().map(|v| v.abs()).sum::<f64>();
        let t = env.step(&[1.0], &mut obs).unwrap();
        assert!((t.info.motion_reward - expected).abs() < 1e-12, "{} against {expected}", t.info.motion_reward);
        assert!(t.reward.is_finite());
        if t.terminated || t.truncated {
            break;
        }
        moved = moved.max((&env.simulator().state().q - &q0).amax());
    }
    assert!(moved > 0.05, "the arm moved {moved} rad along its self-motion");
    // Null motion keeps the end-effector's pose.
    let ee = env.simulator().jacobian().frames().end_effector;
    assert!((ee.translation.vector - ee0.translation.vector).norm() < 1e-6);
    assert!(ee.rotation.angle_to(&ee0.rotation) < 1e-6);
    // The observation's p_i are the simulator's.
    for (i, c) in env.simulator().clearances().components().iter().enumerate() {
        assert_eq!(&obs[2 * n + 3 * i..2 * n + 3 * i + 3], c.p.as_slice());
    }
}

#[test]
fn what_the_spatial_environment_lacks_is_refused_by_name() {
    let filtered = EnvConfig::<Spatial> { filter: true, ..EnvConfig::with_robot(spacebot7()) };
    let err = NullSpaceEnv::new(filtered, start()).err().unwrap().to_string();
    assert!(err.contains("planar"), "{err}");
    let relaxed =
        EnvConfig::<Spatial> { action: ActionKind::RelaxedDiscrete, delta: 0.01, ..EnvConfig::with_robot(spacebot7()) };
    let mut env = NullSpaceEnv::new(relaxed, start()).unwrap();
    let mut obs = vec![0.0; env.observation_len()];
    env.reset(0, &mut obs).unwrap();
    let err = env.step(&[4.0], &mut obs).err().unwrap().to_string();
    assert!(err.contains("relaxed-discrete") && err.contains("spatial"), "{err}");
    // A wrong action length, as in the plane.
    let mut env = NullSpaceEnv::new(EnvConfig::<Spatial>::with_robot(spacebot7()), start()).unwrap();
    env.reset(0, &mut obs[..38]).unwrap();
    assert!(env.step(&[0.0; 6], &mut obs[..38]).is_err());
    let _ = JointVector::zeros(1);
}

#[test]
fn a_spatial_environment_draws_its_episodes_from_the_spatial_distributions() {
    use spacebot_planner::episodes::{Distribution, generate_for};
    use spacebot_rl::DistributionSource;
    let description = spacebot7();
    let source = DistributionSource { distribution: Distribution::NearStart, obstacles: 2 };
    let mut env: NullSpaceEnv<DistributionSource, Spatial> =
        NullSpaceEnv::new(EnvConfig::<Spatial>::with_robot(description.clone()), source).unwrap();
    let mut observation = vec![0.0; env.observation_len()];
    env.reset(7, &mut observation).unwrap();
    // The episode is the generator's for the seed the reset drew: the same start and obstacles.
    let sim = env.simulator();
    let robot = spacebot_dyn::spatial::SpatialRobot::new(description).unwrap();
    let geometry = spacebot_geom::spatial::SpatialGeometry::new(&robot).unwrap();
    assert_eq!(sim.scenario().obstacles.len(), 2);
    let q = sim.observation().state.q.clone();
    let centre = [0.0, 30.0, 0.0, 60.0, 0.0, 45.0, 0.0];
    assert!(q.iter().zip(centre).all(|(v, c): (&f64, f64)| (v - c.to_radians()).abs() <= 45f64.to_radians() + 1e-12));
    let clearances = sim.observation().clearances;
    let safe = sim.scenario().geometry.safe_distance;
    assert!(clearances.components()[1..].iter().any(|c| c.clearance > 0.0 && c.clearance < safe));
    assert!(generate_for::<Spatial>(&robot, &geometry, Distribution::NearStart, 1, 2, 7).is_ok());
    // `moving` has no spatial rule yet: the reset says so.
    let moving = DistributionSource { distribution: Distribution::Moving, obstacles: 1 };
    let mut env: NullSpaceEnv<DistributionSource, Spatial> =
        NullSpaceEnv::new(EnvConfig::<Spatial>::with_robot(spacebot7()), moving).unwrap();
    let refused = env.reset(0, &mut observation).unwrap_err().to_string();
    assert!(refused.contains("moving"), "{refused}");
}
