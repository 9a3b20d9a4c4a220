//! One control step (propagation in both modes plus all distances), one closed-loop step of the planner
//! with GPM, and one RL environment step do not allocate.

use std::ops::ControlFlow;

use nalgebra::{Vector2, Vector3};
use spacebot_dyn::math::JointVector;
use spacebot_dyn::{
    Command, FreeFloatingRobot, GeneralizedJacobian, ParameterSet, PropagationConfig, Propagator, RobotState,
};
use spacebot_geom::{Clearances, GeometryConfig, Obstacle, RobotGeometry};
use spacebot_tests::alloc::{Counting, thread_allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

/// This thread's allocations so far.
fn allocations() -> usize {
    thread_allocations()
}

#[test]
fn a_control_step_with_distances_does_not_allocate() {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let obstacles: Vec<Obstacle> =
        (0..10).map(|i| Obstacle::new(Vector2::new(-0.1 + 0.02 * i as f64, 0.05), 0.005).unwrap()).collect();
    let mut prop = Propagator::new(&robot, PropagationConfig::default());
    let mut jac = GeneralizedJacobian::new(&robot);
    let mut clearances = Clearances::new(&robot);
    let mut state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let phi = JointVector::from_vec(vec![0.1, -0.1, 0.05]);
    let qdot = JointVector::from_vec(vec![0.05, 0.02, -0.03]);
    jac.update(&robot, &state).unwrap();
    let x0 = jac.frames().end_effector;
    let mut collided = false;
    // Five joints take the planar QR-and-dlasv2 path of the SVD, three the cross product; a 3 x 5 matrix
    // faer's general SVD.
    let five = FreeFloatingRobot::new(ParameterSet::Paper.chain(5)).unwrap();
    let mut jac5 = GeneralizedJacobian::new(&five);
    let state5 = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-30.0, -60.0, 45.0, 20.0, -10.0]);
    let mut general = spacebot_dyn::ThinSvd::new(3, 5);
    let a = nalgebra::DMatrix::from_fn(3, 5, |i, j| ((i * 5 + j) as f64).sin());
    jac5.update(&five, &state5).unwrap();
    general.compute(&a).unwrap();
    let before = allocations();
    for _ in 0..50 {
        jac5.update(&five, &state5).unwrap();
        general.compute(&a).unwrap();
        prop.step(
            &robot,
            &mut state,
            Command::NullSpace { x_des: x0, xdot_des: Vector2::zeros(), phi_dot: &phi },
            0.1,
            |sub| {
                collided |= geometry.any_collision(sub.frames, &obstacles);
                ControlFlow::Continue(())
            },
        )
        .unwrap();
        prop.step(&robot, &mut state, Command::JointVelocity(&qdot), 0.1, |_| ControlFlow::Continue(())).unwrap();
        jac.update(&robot, &state).unwrap();
        geometry.compute(jac.frames(), &obstacles, &mut clearances).unwrap();
    }
    let after = allocations();
    assert_eq!(after - before, 0, "the hot loop allocated {} times", after - before);
    // The loop did real work.
    assert!(clearances.min_clearance().is_finite());
    let _ = collided;
}

#[test]
fn a_relaxed_environment_step_inside_the_filter_does_not_allocate() {
    use spacebot_planner::episodes::Distribution;
    use spacebot_rl::{ActionKind, DistributionSource, EnvConfig, Environment, NullSpaceEnv, StateKind};
    // The relaxed agent's environment: the 15 decisions, the relaxed state, the CBF filter around the
    // command, a moving episode in a 10 mm tube. After the first step (the filter's buffers), none.
    let config = EnvConfig {
        state: StateKind::RelaxedMotion,
        action: ActionKind::RelaxedDiscrete,
        action_repeat: 5,
        delta: 0.01,
        filter: true,
        ..EnvConfig::default()
    };
    let source = DistributionSource { distribution: Distribution::Moving, obstacles: 2 };
    let mut env = NullSpaceEnv::new(config, source).unwrap();
    let mut obs = vec![0.0; env.observation_len()];
    env.reset(3, &mut obs).unwrap();
    let still = [ActionKind::relaxed_index(0, 0) as f64];
    env.step(&still, &mut obs).unwrap();
    let (before, mut interventions) = (allocations(), 0);
    for _ in 0..60 {
        let t = env.step(&still, &mut obs).unwrap();
        interventions += t.info.interventions;
        if t.terminated || t.truncated {
            break;
        }
    }
    let after = allocations();
    assert!(interventions > 0, "the filter acted");
    assert_eq!(after - before, 0, "the relaxed environment allocated {} times", after - before);
}

#[test]
fn a_closed_loop_step_with_gpm_and_an_environment_step_do_not_allocate() {
    use spacebot_bench::{Gpm, GpmConfig};
    use spacebot_planner::{NullSpacePolicy, Scenario, Simulator};
    use spacebot_rl::{EnvConfig, Environment, FixedEpisode, NullSpaceEnv};

    let mut sim = Simulator::new(Scenario::paper_dynamic()).unwrap();
    let mut gpm = Gpm::new(GpmConfig::default(), 3);
    let mut phi = JointVector::zeros(3);
    sim.reset().unwrap();
    // Warm up into the part of E5 where GPM is active.
    for _ in 0..150 {
        gpm.act(&sim.observation(), &mut phi).unwrap();
        sim.advance(&phi).unwrap();
    }
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let source = FixedEpisode::hold(state, vec![Vector2::new(-0.12, -0.09)]);
    // Each environment step holds its action for 3 periods (the inner loop of the action repeat).
    let mut env = NullSpaceEnv::new(EnvConfig { action_repeat: 3, ..EnvConfig::default() }, source).unwrap();
    let mut obs = [0.0; 14];
    env.reset(0, &mut obs).unwrap();
    let before = allocations();
    for _ in 0..50 {
        gpm.act(&sim.observation(), &mut phi).unwrap();
        sim.advance(&phi).unwrap();
        let t = env.step(&[0.1, -0.2, 0.3], &mut obs).unwrap();
        assert!(!t.terminated || t.info.success || t.info.collision);
        if t.terminated || t.truncated {
            break;
        }
    }
    let after = allocations();
    assert!(gpm.gradient().norm() > 0.0, "GPM was active");
    assert_eq!(after - before, 0, "the closed loop allocated {} times", after - before);
}

#[test]
fn a_trained_actor_policy_step_and_a_learner_action_do_not_allocate() {
    use spacebot_planner::{NullSpacePolicy, Scenario, Simulator};
    use spacebot_rl::{ActionKind, ActorModel, Interface, ModelPolicy, StateKind, observation_scale};

    let kinds = StateKind::ALL.into_iter().flat_map(|s| ActionKind::ALL.map(|a| (s, a)));
    // Decisions every period and, held, every third.
    for ((state, action), action_repeat) in kinds.flat_map(|k| [(k, 1), (k, 3)]) {
        let interface = Interface { joints: 3, state, action, action_repeat };
        let width = interface.obs_dim();
        let mut sac = learner(interface, 1);
        let model = ActorModel::new(
            sac.actor().unwrap(),
            interface,
            observation_scale(3, 10f64.to_radians(), 0.1, state),
            10f64.to_radians(),
            Default::default(),
        )
        .unwrap();
        // A single actor and a median ensemble of three (the same interface, other weights).
        let others: Vec<_> = (2..4)
            .map(|seed| {
                let net = learner(interface, seed);
                ActorModel::new(
                    net.actor().unwrap(),
                    interface,
                    model.info().observation_scale.clone(),
                    model.info().phi_max,
                    Default::default(),
                )
                .unwrap()
            })
            .collect();
        let members = [vec![model.clone()], others].concat();
        // (The relaxed decisions are indices: they form no median ensemble.)
        let ensemble =
            (action != ActionKind::RelaxedDiscrete).then(|| ModelPolicy::from_members(&members, "ensemble").unwrap());
        for mut policy in std::iter::once(ModelPolicy::new(&model, "model:test")).chain(ensemble) {
            let mut sim = Simulator::new(Scenario::paper_dynamic()).unwrap();
            let mut phi = JointVector::zeros(3);
            sim.reset().unwrap();
            let mut act = vec![0.0f32; interface.act_dim()];
            let input = vec![0.1; width];
            policy.act(&sim.observation(), &mut phi).unwrap();
            let before = allocations();
            for _ in 0..50 {
                policy.act(&sim.observation(), &mut phi).unwrap();
                sim.advance(&phi).unwrap();
                sac.act(&input, false, &mut act).unwrap();
                sac.act(&input, true, &mut act).unwrap();
            }
            let after = allocations();
            // (An untrained discrete actor may choose to stand still throughout.)
            assert!(phi.norm() > 0.0 || action.is_discrete(), "the policy produced a command");
            assert_eq!(
                after - before,
                0,
                "{state:?} {action:?} x{action_repeat}, {} member(s): policy inference allocated {} times",
                policy.members(),
                after - before
            );
        }
    }
}

/// An untrained learner for `interface`: discrete SAC for the discrete action, the hand-written SAC
/// otherwise.
fn learner(interface: spacebot_rl::Interface, seed: u64) -> Box<dyn spacebot_rl::Learner> {
    let (od, ad) = (interface.obs_dim(), interface.act_dim());
    let (kind, config) = if interface.action.is_discrete() {
        (spacebot_rl::LearnerKind::DiscreteSac, spacebot_rl::SacConfig { target_entropy: 0.4, ..Default::default() })
    } else {
        (spacebot_rl::LearnerKind::HandWritten, spacebot_rl::SacConfig::default())
    };
    let state = spacebot_rl::SacState::initial_for(kind, od, (ad, interface.action.decisions()), &config, seed);
    spacebot_rl::backend::build(kind, od, ad, config, state).unwrap()
}

#[test]
fn the_classical_baselines_the_shield_and_the_perturbation_do_not_allocate_per_step() {
    use spacebot_planner::{NullSpacePolicy, Scenario, Simulator};
    // After its first step (which builds buffers, or plans), every step of these is allocation-free.
    let names =
        ["gpm-steepest", "gpm-steepest-min", "sweep", "oracle-planner", "shield:gpm", "shield:sweep", "clairvoyant"];
    let perturbation =
        spacebot_bench::perturb::PerturbConfig { position_sigma: 0.001, q_sigma: 0.002, latency: 2, seed: 3 };
    for name in names {
        for perturbed in [false, true] {
            let inner = spacebot_bench::policies::by_name(name, 3).unwrap();
            let mut policy: Box<dyn NullSpacePolicy> = if perturbed {
                Box::new(spacebot_bench::perturb::Perturbed::new(inner, perturbation).unwrap())
            } else {
                inner
            };
            let mut sim = Simulator::new(Scenario::paper_dynamic()).unwrap();
            let mut phi = JointVector::zeros(3);
            policy.act(&sim.observation(), &mut phi).unwrap();
            sim.advance(&phi).unwrap();
            let before = allocations();
            for _ in 0..30 {
                policy.act(&sim.observation(), &mut phi).unwrap();
                sim.advance(&phi).unwrap();
            }
            let after = allocations();
            assert_eq!(after - before, 0, "{name} (perturbed: {perturbed}) allocated {} times", after - before);
        }
    }
}

#[test]
fn a_spatial_control_step_with_distances_does_not_allocate() {
    use spacebot_dyn::math::Vec3;
    use spacebot_dyn::spatial::{
        SpatialCommand, SpatialDynamics, SpatialJacobian, SpatialPropagator, SpatialRobot, SpatialState,
    };
    use spacebot_geom::spatial::{SpatialClearances, SpatialGeometry, SphereObstacle};

    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../robots/spacebot7.urdf");
    let robot = SpatialRobot::from_urdf(&path, None).unwrap();
    let geometry = SpatialGeometry::new(&robot).unwrap();
    let obstacles = [SphereObstacle::new(Vec3::new(0.9, 0.2, 0.9), 0.005).unwrap()];
    let mut prop = SpatialPropagator::new(&robot, PropagationConfig::default());
    let mut jac = SpatialJacobian::new(&robot);
    let mut dynamics = SpatialDynamics::new(&robot);
    let mut clearances = SpatialClearances::new(&robot);
    let mut state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[20.0, 50.0, -30.0, 70.0, 20.0, -40.0, 10.0]);
    let singular = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[0.0; 7]);
    jac.update(&robot, &state).unwrap();
    let pose_des = jac.frames().end_effector;
    let phi = JointVector::from_vec(vec![0.05, -0.02, 0.03, 0.01, -0.04, 0.02, 0.01]);
    let qdot = phi.clone();
    let nu = JointVector::from_element(13, 0.01);
    let mut acc = JointVector::zeros(13);
    let mut collided = false;
    let before = allocations();
    for _ in 0..20 {
        let command =
            SpatialCommand::NullSpace { pose_des, v_des: Vec3::zeros(), omega_des: Vec3::zeros(), phi_dot: &phi };
        prop.step(&robot, &mut state, command, 0.1, |sub| {
            collided |= geometry.min_signed_distance(&robot, sub.frames, &obstacles).unwrap() <= 0.0;
            ControlFlow::Continue(())
        })
        .unwrap();
        prop.step(&robot, &mut state, SpatialCommand::JointVelocity(&qdot), 0.1, |_| ControlFlow::Continue(()))
            .unwrap();
        jac.update(&robot, &state).unwrap();
        geometry.compute(&robot, jac.frames(), &obstacles, &mut clearances).unwrap();
        // The SVD path (a singular arm) and the singular values on demand.
        jac.update(&robot, &singular).unwrap();
        jac.singular_values().unwrap();
        dynamics.forward_dynamics(&robot, &state, &nu, &phi, &mut acc).unwrap();
    }
    let after = allocations();
    assert_eq!(after - before, 0, "the spatial hot loop allocated {} times", after - before);
    assert!(clearances.min_clearance().is_finite());
    let _ = collided;
}

#[test]
fn a_spatial_closed_loop_step_with_gpm_does_not_allocate() {
    use spacebot_bench::{Gpm, GpmConfig};
    use spacebot_planner::kind::Spatial;
    use spacebot_planner::{NullSpacePolicy, Scenario, Simulator};

    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("scenarios/spacebot7-moving.toml")).unwrap();
    let urdf = root.join("robots/spacebot7.urdf").display().to_string();
    let mut sim = Simulator::new(Scenario::<Spatial>::parse_toml_with_robot(&text, &urdf).unwrap()).unwrap();
    let mut gpm = Gpm::<Spatial>::analytic(GpmConfig::default(), 7);
    let mut phi = JointVector::zeros(7);
    // Warm up to where the sphere is within GPM's influence distance of the upper arm.
    for _ in 0..150 {
        gpm.act(&sim.observation(), &mut phi).unwrap();
        sim.advance(&phi).unwrap();
    }
    let before = allocations();
    for _ in 0..20 {
        gpm.act(&sim.observation(), &mut phi).unwrap();
        sim.advance(&phi).unwrap();
    }
    let after = allocations();
    assert!(gpm.gradient().norm() > 0.0, "GPM was active");
    assert_eq!(after - before, 0, "the spatial closed loop allocated {} times", after - before);
}

#[test]
fn a_spatial_environment_step_does_not_allocate() {
    use spacebot_dyn::math::Vec3;
    use spacebot_dyn::spatial::{SpatialState, urdf};
    use spacebot_planner::kind::Spatial;
    use spacebot_rl::{ActionKind, EnvConfig, Environment, NullSpaceEnv, Start, StateKind};

    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../robots/spacebot7.urdf");
    let description = urdf::load_urdf(&path, None).unwrap();
    let state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[10.0, 40.0, -20.0, 60.0, 15.0, 30.0, 5.0]);
    // A sphere 12 mm from the upper arm (within d_s; spacebot-rl's spatial environment test).
    let start = Start::<Spatial>::Hold { state, obstacles: vec![Vec3::new(0.769, 0.0474, 0.9994)] };
    let config = EnvConfig::<Spatial> {
        state: StateKind::NullSpaceMargins,
        action: ActionKind::NullSpeedDiscrete,
        max_steps: 100_000,
        ..EnvConfig::with_robot(description)
    };
    let mut env = NullSpaceEnv::new(config, start).unwrap();
    let mut obs = vec![0.0; env.observation_len()];
    env.reset(0, &mut obs).unwrap();
    env.step(&[1.0], &mut obs).unwrap();
    let before = allocations();
    let mut steps = 0;
    for k in 0..30 {
        let t = env.step(&[if k % 10 < 5 { 1.0 } else { -1.0 }], &mut obs).unwrap();
        steps += 1;
        if t.terminated || t.truncated {
            break;
        }
    }
    let after = allocations();
    assert_eq!(steps, 30, "the episode ended after {steps} steps");
    assert_eq!(after - before, 0, "the spatial environment step allocated {} times", after - before);
}

#[test]
fn a_qp_solve_does_not_allocate_feasible_or_not() {
    use spacebot_qp::{Kind, Problem, Solver, Status};
    let mut feasible = Problem::new(3, 8);
    feasible.gradient[0] = -2.0;
    feasible.push(&[1.0, 1.0, 0.0], 2.0, Kind::Inequality).unwrap();
    feasible.push(&[0.0, 1.0, 1.0], 1.0, Kind::Inequality).unwrap();
    feasible.push(&[1.0, 0.0, 0.0], 3.0, Kind::Inequality).unwrap();
    feasible.push(&[1.0, 1.0, 1.0], 5.0, Kind::Equality).unwrap();
    let mut infeasible = Problem::new(3, 8);
    infeasible.push(&[1.0, 0.0, 0.0], 1.0, Kind::Inequality).unwrap();
    infeasible.push(&[-1.0, 0.0, 0.0], 0.0, Kind::Inequality).unwrap();
    let mut solver = Solver::new(3, 8);
    assert_eq!(solver.solve(&feasible).unwrap(), Status::Optimal);
    let before = allocations();
    for _ in 0..100 {
        assert_eq!(solver.solve(&feasible).unwrap(), Status::Optimal);
        assert_eq!(solver.solve(&infeasible).unwrap(), Status::Infeasible);
        feasible.clear_rows();
        feasible.push(&[1.0, 1.0, 0.0], 2.0, Kind::Inequality).unwrap();
        feasible.push(&[0.0, 1.0, 1.0], 1.0, Kind::Inequality).unwrap();
    }
    let after = allocations();
    assert_eq!(after - before, 0, "the QP solves allocated {} times", after - before);
}

#[test]
fn a_safety_filter_period_does_not_allocate_in_the_tube_or_out_of_it() {
    use spacebot_planner::{NullSpacePolicy, Scenario, Simulator};
    // Test episodes start with a link within d_s of an obstacle: the filters' QPs are solved at once.
    let description = spacebot_dyn::ParameterSet::Paper.description();
    let robot = spacebot_dyn::FreeFloatingRobot::new(description.clone()).unwrap();
    let geometry = spacebot_geom::RobotGeometry::new(spacebot_geom::GeometryConfig::default()).unwrap();
    let set = spacebot_bench::generate(&robot, &geometry, spacebot_bench::Distribution::Free, 4, 2, 11).unwrap();
    for name in ["cbf", "cbf:gpm-steepest", "priority"] {
        for delta in [0.0, 0.01] {
            let mut policy = spacebot_bench::policies::by_name(name, 3).unwrap();
            let mut solved = 0;
            for episode in &set.episodes {
                let centres: Vec<_> = episode.discs().iter().map(|d| d.center).collect();
                let scenario =
                    Scenario::hold(description.clone(), episode.state(), &centres, 600).with_delta(delta).unwrap();
                let allocated = relaxed_periods_allocations(policy.as_mut(), Simulator::new(scenario).unwrap(), 30);
                assert_eq!(allocated, 0, "{name} at delta {delta} allocated {allocated} times");
                solved += policy.filter_counts().interventions;
            }
            assert!(solved > 0, "{name} at delta {delta}: no QP was solved, so the test proves nothing");
        }
    }
}

#[test]
fn an_mpc_period_does_not_allocate_after_the_first() {
    use spacebot_planner::{Scenario, Simulator};
    // E5 in a 10 mm tube: a moving obstacle, so the model's motions change every period; and a static
    // episode. The first period builds the model and the search's buffers; none after it allocates.
    let description = spacebot_dyn::ParameterSet::Paper.description();
    let robot = spacebot_dyn::FreeFloatingRobot::new(description.clone()).unwrap();
    let geometry = spacebot_geom::RobotGeometry::new(spacebot_geom::GeometryConfig::default()).unwrap();
    let set = spacebot_bench::generate(&robot, &geometry, spacebot_bench::Distribution::Free, 1, 1, 11).unwrap();
    let centres: Vec<_> = set.episodes[0].discs().iter().map(|d| d.center).collect();
    let scenarios = [
        Scenario::paper_dynamic().with_delta(0.01).unwrap(),
        Scenario::hold(description.clone(), set.episodes[0].state(), &centres, 600).with_delta(0.01).unwrap(),
    ];
    for scenario in scenarios {
        let mut policy = spacebot_bench::policies::by_name("mpc", 3).unwrap();
        let allocated = relaxed_periods_allocations(policy.as_mut(), Simulator::new(scenario).unwrap(), 20);
        assert_eq!(allocated, 0, "mpc allocated {allocated} times in 20 periods");
    }
}

/// The allocations of `periods` relaxed control periods of `policy` on `sim`, after one period that
/// may allocate (a planner builds its buffers there).
fn relaxed_periods_allocations<K: spacebot_planner::kind::RobotKind>(
    policy: &mut dyn spacebot_planner::NullSpacePolicy<K>,
    mut sim: spacebot_planner::Simulator<K>,
    periods: usize,
) -> usize {
    use spacebot_planner::kind::Point;
    let joints = K::joints(sim.observation().robot);
    let (mut phi, mut v) = (JointVector::zeros(joints), K::Point::origin());
    policy.act_relaxed(&sim.observation(), &mut phi, &mut v).unwrap();
    sim.advance_relaxed(&phi, v).unwrap();
    let before = allocations();
    for _ in 0..periods {
        policy.act_relaxed(&sim.observation(), &mut phi, &mut v).unwrap();
        sim.advance_relaxed(&phi, v).unwrap();
    }
    allocations() - before
}

#[test]
fn a_spatial_safety_filter_period_does_not_allocate_in_the_tube_or_out_of_it() {
    use spacebot_planner::kind::Spatial;
    use spacebot_planner::{Scenario, Simulator};
    // The moving sphere of the spatial example, from 12 s on: it is near the arm, so the filters'
    // QPs are solved.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("scenarios/spacebot7-moving.toml")).unwrap();
    let urdf = root.join("robots/spacebot7.urdf").display().to_string();
    for name in ["cbf", "priority"] {
        for delta in [0.0, 0.01] {
            let scenario = Scenario::<Spatial>::parse_toml_with_robot(&text, &urdf).unwrap();
            let scenario = if delta > 0.0 { scenario.with_delta(delta).unwrap() } else { scenario };
            let mut sim = Simulator::new(scenario).unwrap();
            let mut policy = spacebot_bench::policies::by_name_spatial(name, 7).unwrap();
            let (mut phi, mut v) = (JointVector::zeros(7), spacebot_dyn::math::Vec3::zeros());
            for _ in 0..120 {
                policy.act_relaxed(&sim.observation(), &mut phi, &mut v).unwrap();
                sim.advance_relaxed(&phi, v).unwrap();
            }
            let before = policy.filter_counts().interventions;
            let allocated = relaxed_periods_allocations(policy.as_mut(), sim, 30);
            assert_eq!(allocated, 0, "{name} at delta {delta} allocated {allocated} times");
            let solved = policy.filter_counts().interventions - before;
            assert!(solved > 0, "{name} at delta {delta}: no QP was solved, so the test proves nothing");
        }
    }
}

#[test]
fn a_spatial_mpc_period_in_a_tube_does_not_allocate_after_the_first() {
    use spacebot_planner::kind::Spatial;
    use spacebot_planner::{Scenario, Simulator};
    // The spatial example's moving sphere in a 10 mm tube: the search with the six axis directions.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("scenarios/spacebot7-moving.toml")).unwrap();
    let urdf = root.join("robots/spacebot7.urdf").display().to_string();
    let scenario = Scenario::<Spatial>::parse_toml_with_robot(&text, &urdf).unwrap().with_delta(0.01).unwrap();
    let mut policy = spacebot_bench::policies::by_name_spatial("mpc", 7).unwrap();
    let allocated = relaxed_periods_allocations(policy.as_mut(), Simulator::new(scenario).unwrap(), 10);
    assert_eq!(allocated, 0, "the spatial mpc allocated {allocated} times in 10 periods");
}
