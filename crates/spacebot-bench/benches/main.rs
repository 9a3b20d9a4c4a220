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

criterion_group!(benches, gpm);
criterion_main!(benches);
