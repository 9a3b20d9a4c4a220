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

criterion_group!(benches, gpm, oracle);
criterion_main!(benches);
