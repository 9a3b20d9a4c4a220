//! Benchmarks of spacebot-bench: one GPM step (analytic and finite-difference gradient).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Vector2, Vector3};
use spacebot_bench::{Gpm, GpmConfig, GradientMethod};
use spacebot_dyn::math::JointVector;
use spacebot_dyn::{FreeFloatingRobot, GeneralizedJacobian, ParameterSet, RobotState};
use spacebot_geom::{Clearances, GeometryConfig, Obstacle, RobotGeometry};
use spacebot_planner::{NullSpacePolicy, Observation};

fn gpm(c: &mut Criterion) {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).expect("built-in set is valid");
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let mut jac = GeneralizedJacobian::new(&robot);
    jac.update(&robot, &state).expect("valid state");
    let (a, b) = jac.frames().link_segment(2);
    let mid = (a + b) / 2.0;
    let obstacles = [Obstacle::new(mid + Vector2::new(0.0, 0.012), 0.005).expect("valid obstacle")];
    let geometry = RobotGeometry::new(GeometryConfig::default()).expect("valid geometry");
    let mut clearances = Clearances::new(&robot);
    geometry.compute(jac.frames(), &obstacles, &mut clearances).expect("valid obstacles");
    let qdot = JointVector::zeros(3);
    let observation = Observation {
        time: 0.0,
        robot: &robot,
        state: &state,
        qdot: &qdot,
        clearances: &clearances,
        obstacles: &obstacles,
        jacobian: &jac,
        phi_max: 10f64.to_radians(),
        safe_distance: 0.02,
        step: spacebot_planner::StepModel::hold(jac.frames().end_effector),
        scenario: &spacebot_planner::Scenario::paper_dynamic(),
        tube: 0.0,
        shift: spacebot_dyn::math::Vec2::zeros(),
        v_dev: spacebot_dyn::math::Vec2::zeros(),
    };
    let mut phi = JointVector::zeros(3);
    for method in [GradientMethod::Analytic, GradientMethod::FiniteDifference] {
        let mut policy = Gpm::with_method(GpmConfig::default(), 3, method);
        c.bench_function(&format!("bench/{} step", policy.name()), |bench| {
            bench.iter(|| {
                policy.act(black_box(&observation), &mut phi).expect("gpm succeeds");
                black_box(phi[0])
            })
        });
    }
}

/// One oracle query (both walks along the self-motion curve, up to 600 steps each), cycling through the
/// first 20 E4 `free` episodes (seed 0) so that the figure is a mean over typical verdicts.
fn oracle(c: &mut Criterion) {
    use spacebot_bench::{Distribution, Oracle, OracleConfig, generate};
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).expect("built-in set is valid");
    let geometry = RobotGeometry::new(GeometryConfig::default()).expect("valid geometry");
    let set = generate(&robot, &geometry, Distribution::Free, 20, 1, 0).expect("episodes");
    let cases: Vec<_> = set.episodes.iter().map(|e| (e.state(), e.discs())).collect();
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig::default()).expect("valid oracle");
    let mut k = 0;
    c.bench_function("bench/oracle query (both walks), E4 free episodes 0-19", |bench| {
        bench.iter(|| {
            let (state, discs) = &cases[k % cases.len()];
            k += 1;
            black_box(oracle.decide(&robot, state, discs).expect("valid episode"))
        })
    });
}

/// One control period of the CBF filter (its decision, a QP with the barriers active, then the
/// simulator's period in the 10 mm tube) beside one plain RL environment step, in the same run, on the
/// same start: the paper's robot at `q_m0` with an obstacle 0.01 m below the base, inside `d_s`. The
/// filter's run is restarted every 50 periods, before the arm clears.
fn cbf_period(c: &mut Criterion) {
    use spacebot_planner::{Scenario, Simulator};
    use spacebot_rl::{EnvConfig, Environment, FixedEpisode, NullSpaceEnv};
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let near = Vector2::new(-0.2, -0.065);
    let mut env = NullSpaceEnv::new(EnvConfig::default(), FixedEpisode::hold(state.clone(), vec![near]))
        .expect("valid environment");
    let mut obs = vec![0.0; env.observation_len()];
    env.reset(0, &mut obs).expect("valid episode");
    let mut k = 0usize;
    c.bench_function("bench/env step (paper, mode (b), 4 sub-steps, 1 obstacle)", |b| {
        b.iter(|| {
            let sign = if (k / 10) & 1 == 0 { 1.0 } else { -1.0 };
            k += 1;
            let t = env.step(black_box(&[0.3 * sign, -0.2 * sign, 0.1 * sign]), &mut obs).expect("valid step");
            if t.terminated || t.truncated {
                env.reset(0, &mut obs).expect("valid episode");
            }
            black_box(obs[0])
        })
    });
    for name in ["cbf", "priority"] {
        let scenario = Scenario::hold(ParameterSet::Paper.description(), state.clone(), &[near], 600)
            .with_delta(0.01)
            .expect("valid tube");
        let mut sim = Simulator::new(scenario).expect("valid scenario");
        let mut policy = spacebot_bench::policies::by_name(name, 3).expect("known policy");
        let (mut phi, mut v) = (JointVector::zeros(3), spacebot_dyn::math::Vec2::zeros());
        let mut k = 0usize;
        c.bench_function(&format!("bench/{name} control period (decision + period, 10 mm tube, 1 obstacle)"), |b| {
            b.iter(|| {
                if k.is_multiple_of(50) {
                    sim.reset().expect("valid start");
                    policy.reset();
                }
                k += 1;
                policy.act_relaxed(&sim.observation(), &mut phi, &mut v).expect("filter succeeds");
                black_box(sim.advance_relaxed(&phi, v).expect("valid period"))
            })
        });
        // A run that filters this bench out never steps it (`k` stays 0): nothing to check.
        let counts = policy.filter_counts();
        assert!(k == 0 || counts.interventions > 0, "{name}: the barriers never bound, so this timed no QP");
    }
}

/// One closed-loop period of the simulator (GPM's decision, then the period with its distances at
/// every sub-step) on the planar paper robot and on spacebot7 (7 joints), each with one obstacle near
/// an arm held at its point: the same code for both kinds, side by side.
fn simulator_period(c: &mut Criterion) {
    use spacebot_planner::kind::Spatial;
    use spacebot_planner::{NullSpacePolicy, Scenario, Simulator};
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let scenario = Scenario::hold(ParameterSet::Paper.description(), state, &[Vector2::new(-0.2, -0.065)], 600);
    let mut sim = Simulator::new(scenario).expect("valid scenario");
    let mut gpm = Gpm::new(GpmConfig::default(), 3);
    let mut phi = JointVector::zeros(3);
    let mut k = 0usize;
    c.bench_function("bench/simulator period with gpm, planar (3 joints, 1 disc)", |b| {
        b.iter(|| {
            if k.is_multiple_of(50) {
                sim.reset().expect("valid start");
            }
            k += 1;
            gpm.act(&sim.observation(), &mut phi).expect("gpm acts");
            black_box(sim.advance(&phi).expect("valid period"))
        })
    });
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    spatial_env_step(c, &root);
    let text = std::fs::read_to_string(root.join("scenarios/spacebot7-moving.toml")).expect("the example");
    let urdf = root.join("robots/spacebot7.urdf").display().to_string();
    let scenario = Scenario::<Spatial>::parse_toml_with_robot(&text, &urdf).expect("valid scenario");
    let mut sim = Simulator::new(scenario).expect("valid scenario");
    let mut gpm = Gpm::<Spatial>::analytic(GpmConfig::default(), 7);
    let mut phi = JointVector::zeros(7);
    // From 14 s in, where the sphere is within GPM's influence of the upper arm; restarted there.
    for _ in 0..140 {
        gpm.act(&sim.observation(), &mut phi).expect("gpm acts");
        sim.advance(&phi).expect("valid period");
    }
    let start = sim.snapshot();
    let mut k = 0usize;
    c.bench_function("bench/simulator period with gpm, spatial (spacebot7, 7 joints, 1 sphere)", |b| {
        b.iter(|| {
            if k.is_multiple_of(20) {
                sim.restore(&start).expect("valid snapshot");
            }
            k += 1;
            gpm.act(&sim.observation(), &mut phi).expect("gpm acts");
            black_box(sim.advance(&phi).expect("valid period"))
        })
    });
}

/// One RL environment step of spacebot7 (7 joints, Eq. (13) with the null-space rates and margins,
/// a full-speed null decision, mode (b) with 4 sub-steps, one sphere 12 mm from the upper arm): the
/// spatial counterpart of `env step (paper, ...)` above.
fn spatial_env_step(c: &mut Criterion, root: &std::path::Path) {
    use spacebot_dyn::spatial::{SpatialState, urdf};
    use spacebot_planner::kind::Spatial;
    use spacebot_rl::{ActionKind, EnvConfig, Environment, NullSpaceEnv, Start, StateKind};
    let description = urdf::load_urdf(&root.join("robots/spacebot7.urdf"), None).expect("the robot");
    let state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[10.0, 40.0, -20.0, 60.0, 15.0, 30.0, 5.0]);
    let start = Start::<Spatial>::Hold { state, obstacles: vec![spacebot_dyn::math::Vec3::new(0.769, 0.0474, 0.9994)] };
    let config = EnvConfig::<Spatial> {
        state: StateKind::NullSpaceMargins,
        action: ActionKind::NullSpeedDiscrete,
        ..EnvConfig::with_robot(description)
    };
    let mut env = NullSpaceEnv::new(config, start).expect("valid environment");
    let mut obs = vec![0.0; env.observation_len()];
    env.reset(0, &mut obs).expect("valid episode");
    let mut k = 0usize;
    c.bench_function("bench/env step (spacebot7, 7 joints, mode (b), 4 sub-steps, 1 sphere)", |b| {
        b.iter(|| {
            let sign = if (k / 10) & 1 == 0 { 1.0 } else { -1.0 };
            k += 1;
            let t = env.step(black_box(&[sign]), &mut obs).expect("valid step");
            if t.terminated || t.truncated {
                env.reset(0, &mut obs).expect("valid episode");
            }
            black_box(obs[0])
        })
    });
}

/// One control period of `mpc` (its replanning, then the simulator's period) in E5 with a 10 mm tube,
/// from 15 s in, as the obstacle nears; restarted there every 20 periods.
fn mpc_period(c: &mut Criterion) {
    use spacebot_planner::{NullSpacePolicy, Scenario, Simulator};
    let scenario = Scenario::paper_dynamic().with_delta(0.01).expect("valid tube");
    let mut sim = Simulator::new(scenario).expect("valid scenario");
    let mut policy = spacebot_bench::policies::by_name("mpc", 3).expect("known policy");
    let (mut phi, mut v) = (JointVector::zeros(3), spacebot_dyn::math::Vec2::zeros());
    for _ in 0..150 {
        policy.act_relaxed(&sim.observation(), &mut phi, &mut v).expect("mpc plans");
        sim.advance_relaxed(&phi, v).expect("valid period");
    }
    let start = sim.snapshot();
    let mut k = 0usize;
    let mut group = c.benchmark_group("bench");
    group.sample_size(20);
    group.bench_function("mpc control period (replanning + period, E5 at 15 s, 10 mm tube)", |b| {
        b.iter(|| {
            if k.is_multiple_of(20) {
                sim.restore(&start).expect("valid snapshot");
                policy.reset();
            }
            k += 1;
            policy.act_relaxed(&sim.observation(), &mut phi, &mut v).expect("mpc plans");
            black_box(sim.advance_relaxed(&phi, v).expect("valid period"))
        })
    });
    group.finish();
}

criterion_group!(benches, gpm, oracle, cbf_period, simulator_period, mpc_period);
criterion_main!(benches);
