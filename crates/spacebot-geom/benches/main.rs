//! Benchmarks of spacebot-geom: all distance vectors, and one environment step's physics.

use std::hint::black_box;
use std::ops::ControlFlow;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Vector2, Vector3};
use spacebot_dyn::math::JointVector;
use spacebot_dyn::{
    Command, FreeFloatingRobot, GeneralizedJacobian, ParameterSet, PropagationConfig, Propagator, RobotState,
};
use spacebot_geom::{Clearances, GeometryConfig, Obstacle, RobotGeometry};

fn obstacles(k: usize) -> Vec<Obstacle> {
    (0..k)
        .map(|i| Obstacle::new(Vector2::new(-0.15 + 0.015 * i as f64, 0.06), 0.005).expect("valid obstacle"))
        .collect()
}

fn distances(c: &mut Criterion) {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).expect("built-in set is valid");
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let frames = robot.frames(&state).expect("valid state");
    let geometry = RobotGeometry::new(GeometryConfig::default()).expect("default geometry is valid");
    let mut out = Clearances::new(&robot);
    for k in [1, 10] {
        let obstacles = obstacles(k);
        c.bench_function(&format!("geom/all p_i, {k} obstacle(s)"), |b| {
            b.iter(|| {
                geometry.compute(black_box(&frames), &obstacles, &mut out).expect("valid obstacles");
                black_box(out.min_clearance())
            })
        });
    }
    // One environment step's physics: mode (b) propagation with a collision check at every sub-step, then
    // the distance vectors of the new state.
    let obstacles = obstacles(1);
    let mut jac = GeneralizedJacobian::new(&robot);
    jac.update(&robot, &state).expect("valid state");
    let x0 = jac.frames().end_effector;
    let phi = JointVector::from_vec(vec![0.1, -0.1, 0.05]);
    let mut end = spacebot_dyn::Frames::new(&robot);
    for substeps in [10, 4] {
        let mut prop = Propagator::new(&robot, PropagationConfig { substeps, k_e: 2.0 });
        c.bench_function(&format!("geom/env step physics, {substeps} sub-steps, 1 obstacle"), |b| {
            b.iter(|| {
                let mut s = state.clone();
                prop.step(
                    &robot,
                    &mut s,
                    Command::NullSpace { x_des: x0, xdot_des: Vector2::zeros(), phi_dot: &phi },
                    0.1,
                    |sub| {
                        if geometry.any_collision(sub.frames, &obstacles) {
                            ControlFlow::Break(())
                        } else {
                            ControlFlow::Continue(())
                        }
                    },
                )
                .expect("valid step");
                robot.update_frames(&s, &mut end).expect("valid state");
                geometry.compute(&end, &obstacles, &mut out).expect("valid obstacles");
                black_box(out.min_clearance())
            })
        });
    }
}

criterion_group!(benches, distances);
criterion_main!(benches);
