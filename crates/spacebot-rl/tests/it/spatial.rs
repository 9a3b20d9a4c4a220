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
    start_at(0.012)
}

/// spacebot7 at the configuration of its examples, a sphere `gap` m from the upper arm above its
/// middle.
fn start_at(gap: f64) -> Start<Spatial> {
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
        height += gap - clearance(height);
    }
    assert!((clearance(height) - gap).abs() < 1e-7, "{}", clearance(height));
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

/// The smallest clearance over `steps` steps of a full-speed null decision `action` from a sphere
/// 1.5 mm from the upper arm, the collisions and the filter's interventions, with or without the
/// safety filter.
fn drive(action: f64, filter: bool, steps: usize) -> (f64, bool, usize) {
    let config =
        EnvConfig::<Spatial> { action: ActionKind::NullSpeedDiscrete, filter, ..EnvConfig::with_robot(spacebot7()) };
    let mut env: NullSpaceEnv<Start<Spatial>, Spatial> = NullSpaceEnv::new(config, start_at(0.0015)).unwrap();
    let mut obs = vec![0.0; env.observation_len()];
    env.reset(0, &mut obs).unwrap();
    let (mut min, mut collided, mut interventions) = (f64::INFINITY, false, 0);
    for _ in 0..steps {
        let t = env.step(&[action], &mut obs).unwrap();
        min = min.min(t.info.min_clearance);
        collided |= t.info.collision;
        interventions += t.info.interventions;
        if t.terminated || t.truncated {
            break;
        }
    }
    (min, collided, interventions)
}

#[test]
fn the_spatial_environments_safety_filter_keeps_the_barriers_floor_where_the_bare_command_collides() {
    // Of the two full-speed null directions, the one that drives the upper arm into the sphere.
    let (into, bare) =
        [-1.0f64, 1.0].into_iter().map(|a| (a, drive(a, false, 60))).min_by(|a, b| a.1.0.total_cmp(&b.1.0)).unwrap();
    assert!(bare.1 && bare.0 == 0.0, "the bare command does not collide: {bare:?}");
    assert_eq!(bare.2, 0);
    // The same command inside the filter: a clearance below the barriers' floor d_min = 2 mm may not
    // fall (to the linearization's hair), and the filter says it intervened.
    let (min, collided, interventions) = drive(into, true, 60);
    assert!(!collided && min > 0.0015 - 1e-4, "{min} {collided}");
    assert!(interventions > 0);
}

#[test]
fn what_the_spatial_environment_lacks_is_refused_by_name() {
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
    // `moving`: the end-effector on a line, the sphere crossing the arm.
    let moving = DistributionSource { distribution: Distribution::Moving, obstacles: 1 };
    let mut env: NullSpaceEnv<DistributionSource, Spatial> =
        NullSpaceEnv::new(EnvConfig::<Spatial>::with_robot(spacebot7()), moving).unwrap();
    env.reset(0, &mut observation).unwrap();
    assert!(matches!(env.simulator().scenario().task, spacebot_planner::TaskSpec::Line { .. }));
    assert!(env.simulator().scenario().obstacles[0].motion.velocity(0.0).norm() > 0.0);
    // E5's neighbourhood is the planar scene's: the reset says so.
    let e5 = DistributionSource { distribution: Distribution::E5Family, obstacles: 1 };
    let mut env: NullSpaceEnv<DistributionSource, Spatial> =
        NullSpaceEnv::new(EnvConfig::<Spatial>::with_robot(spacebot7()), e5).unwrap();
    let refused = env.reset(0, &mut observation).unwrap_err().to_string();
    assert!(refused.contains("e5-family"), "{refused}");
}

/// A tiny discrete run (the best planar formulation's interface) on spacebot7.
fn tiny_spatial() -> spacebot_rl::TrainConfig {
    let base = super::common::tiny(spacebot_rl::Strategy::RandomInit);
    let robot = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/spacebot7.urdf");
    spacebot_rl::TrainConfig {
        seed: 5,
        state: StateKind::NullSpaceMargins,
        action: ActionKind::NullSpeedDiscrete,
        action_repeat: 5,
        learner: spacebot_rl::LearnerKind::DiscreteSac,
        sac: spacebot_rl::SacConfig { target_entropy: 0.4, ..base.sac },
        robot: Some(robot.display().to_string()),
        ..base
    }
}

#[test]
fn a_spatial_run_trains_resumes_bit_for_bit_and_deploys_on_the_spatial_robot_only() {
    use spacebot_rl::{Checkpoint, ModelPolicy, Trainer};
    let mut straight = Trainer::<Spatial>::new_for(tiny_spatial()).unwrap();
    super::common::run(&mut straight, 4);
    assert!(straight.progress().gradient_steps > 0);
    // Eq. (13) in space with the margins: 7 + 7 joint numbers, 3 per component (base and 7 links),
    // then the 8 clearance rates and 8 margins.
    let actor = straight.learner().actor().unwrap();
    assert_eq!((actor.shape().input, actor.shape().output), (14 + 24 + 16, 3));
    let dir = std::env::temp_dir().join(format!("spacebot-spatial-train-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut first = Trainer::<Spatial>::new_for(tiny_spatial()).unwrap();
    super::common::run(&mut first, 2);
    first.save(&dir, "test").unwrap();
    drop(first);
    assert_eq!(Checkpoint::robot(&dir).unwrap(), tiny_spatial().robot);
    // The planar trainer refuses the spatial checkpoint by name.
    let planar = Trainer::resume(&dir).err().expect("a planar resume of a spatial run");
    assert!(planar.to_string().contains("spatial robot"), "{planar}");
    let mut resumed = Trainer::<Spatial>::resume_for(&dir).unwrap();
    super::common::run(&mut resumed, 2);
    assert_eq!(straight.learner().state().unwrap(), resumed.learner().state().unwrap());
    assert_eq!(straight.rows().len(), resumed.rows().len());
    for (a, b) in straight.rows().iter().zip(resumed.rows()) {
        assert_eq!(
            (a.env_steps, a.test_success, a.test_return_mean),
            (b.env_steps, b.test_success, b.test_return_mean)
        );
    }
    resumed.save(&dir, "test").unwrap();
    // The model names its robot, drives the spatial robot, and is refused on the plane.
    let policy = ModelPolicy::<Spatial>::load_for(&dir).unwrap();
    assert_eq!(policy.info().robot(), tiny_spatial().robot.as_deref());
    assert_eq!(policy.info().point_dim(), 3);
    let refused = ModelPolicy::load(&dir).expect_err("a spatial model on the plane");
    assert!(refused.to_string().contains("cannot drive a planar robot"), "{refused}");
    // Run it in the environment: decisions of the discrete set, one per five periods.
    let config = EnvConfig::<Spatial> {
        state: StateKind::NullSpaceMargins,
        action: ActionKind::NullSpeedDiscrete,
        ..EnvConfig::with_robot(spacebot7())
    };
    let mut env = NullSpaceEnv::new(config, start()).unwrap();
    let mut obs = vec![0.0; env.observation_len()];
    env.reset(0, &mut obs).unwrap();
    let mut policy = policy;
    let mut action = [0.0f32];
    policy.action(&obs, &mut action).unwrap();
    assert!([-1.0, 0.0, 1.0].contains(&action[0]), "{action:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_spatial_run_refuses_what_space_does_not_have_by_name() {
    use spacebot_rl::{Strategy, TrainConfig, Trainer};
    let refused = |config: TrainConfig| Trainer::<Spatial>::new_for(config).err().expect("accepted").to_string();
    let e = refused(TrainConfig { strategy: Strategy::Curriculum, ..tiny_spatial() });
    assert!(e.contains("curriculum"), "{e}");
    let e = refused(TrainConfig { robot: None, ..tiny_spatial() });
    assert!(e.contains("robot"), "{e}");
    let e = refused(TrainConfig { robot: Some("/nowhere/robot.urdf".into()), ..tiny_spatial() });
    assert!(e.contains("/nowhere/robot.urdf"), "{e}");
    // The planar trainer refuses a robot file.
    let e = Trainer::new(tiny_spatial()).err().expect("accepted").to_string();
    assert!(e.contains("spatial robot"), "{e}");
}
