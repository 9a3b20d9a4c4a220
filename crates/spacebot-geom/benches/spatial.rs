//! Benchmarks of the spatial robot (`spacebot7`, 7 joints) with the planar paper robot beside it in the
//! same run: the generalized Jacobian with its factorisation, projector and null vector; one mode-(b)
//! control period with one obstacle (propagation, a collision check at every sub-step, then every
//! distance vector of the new state).

use std::hint::black_box;
use std::ops::ControlFlow;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Vector2, Vector3};
use spacebot_dyn::math::{JointVector, Vec3};
use spacebot_dyn::spatial::{
    SpatialCommand, SpatialFrames, SpatialJacobian, SpatialPropagator, SpatialRobot, SpatialState,
};
use spacebot_dyn::{
    Command, FreeFloatingRobot, GeneralizedJacobian, ParameterSet, PropagationConfig, Propagator, RobotState,
};
use spacebot_geom::spatial::{SpatialClearances, SpatialGeometry, SphereObstacle};
use spacebot_geom::{Clearances, GeometryConfig, Obstacle, RobotGeometry};

fn spacebot7() -> (SpatialRobot, SpatialState) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/spacebot7.urdf");
    let robot = SpatialRobot::from_urdf(&path, None).expect("committed robot loads");
    let state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[20.0, 50.0, -30.0, 70.0, 20.0, -40.0, 10.0]);
    (robot, state)
}

fn jacobians(c: &mut Criterion) {
    let (robot, state) = spacebot7();
    let mut jac = SpatialJacobian::new(&robot);
    c.bench_function("spatial/J* + QR + pinv + N_f + null vector (spacebot7)", |b| {
        b.iter(|| {
            jac.update(&robot, black_box(&state)).expect("valid state");
            black_box(jac.null_vector().expect("regular configuration")[0])
        })
    });
    let singular = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[0.0; 7]);
    c.bench_function("spatial/J* + faer SVD path (spacebot7, singular)", |b| {
        b.iter(|| {
            jac.update(&robot, black_box(&singular)).expect("valid state");
            black_box(jac.null_projector()[(0, 0)])
        })
    });
    let planar = FreeFloatingRobot::new(ParameterSet::Paper.description()).expect("built-in set is valid");
    let planar_state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let mut pj = GeneralizedJacobian::new(&planar);
    c.bench_function("spatial/planar J_f + N_f + null vector beside (paper)", |b| {
        b.iter(|| {
            pj.update(&planar, black_box(&planar_state)).expect("valid state");
            black_box(pj.null_vector().expect("regular configuration")[0])
        })
    });
}

fn control_periods(c: &mut Criterion) {
    let (robot, state) = spacebot7();
    let geometry = SpatialGeometry::new(&robot).expect("valid settings");
    let obstacles = [SphereObstacle::new(Vec3::new(0.9, 0.2, 0.9), 0.005).expect("valid obstacle")];
    let mut jac = SpatialJacobian::new(&robot);
    jac.update(&robot, &state).expect("valid state");
    let pose_des = jac.frames().end_effector;
    let phi = JointVector::from_vec(vec![0.05, -0.02, 0.03, 0.01, -0.04, 0.02, 0.01]);
    let mut prop = SpatialPropagator::new(&robot, PropagationConfig::default());
    let mut end = SpatialFrames::new(&robot);
    let mut out = SpatialClearances::new(&robot);
    c.bench_function("spatial/control period mode (b), 4 sub-steps, 1 obstacle (spacebot7)", |b| {
        b.iter(|| {
            let mut s = state.clone();
            let command =
                SpatialCommand::NullSpace { pose_des, v_des: Vec3::zeros(), omega_des: Vec3::zeros(), phi_dot: &phi };
            prop.step(&robot, &mut s, command, 0.1, |sub| {
                match geometry.min_signed_distance(&robot, sub.frames, &obstacles) {
                    Ok(d) if d > 0.0 => ControlFlow::Continue(()),
                    _ => ControlFlow::Break(()),
                }
            })
            .expect("valid step");
            robot.update_frames(&s, &mut end).expect("valid state");
            geometry.compute(&robot, &end, &obstacles, &mut out).expect("valid obstacles");
            black_box(out.min_clearance())
        })
    });
    let planar = FreeFloatingRobot::new(ParameterSet::Paper.description()).expect("built-in set is valid");
    let planar_state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let pgeometry = RobotGeometry::new(GeometryConfig::default()).expect("default geometry is valid");
    let pobstacles = [Obstacle::new(Vector2::new(-0.15, 0.06), 0.005).expect("valid obstacle")];
    let mut pj = GeneralizedJacobian::new(&planar);
    pj.update(&planar, &planar_state).expect("valid state");
    let x0 = pj.frames().end_effector;
    let pphi = JointVector::from_vec(vec![0.1, -0.1, 0.05]);
    let mut pprop = Propagator::new(&planar, PropagationConfig::default());
    let mut pend = spacebot_dyn::Frames::new(&planar);
    let mut pout = Clearances::new(&planar);
    c.bench_function("spatial/planar control period mode (b) beside, 4 sub-steps, 1 obstacle (paper)", |b| {
        b.iter(|| {
            let mut s = planar_state.clone();
            let command = Command::NullSpace { x_des: x0, xdot_des: Vector2::zeros(), phi_dot: &pphi };
            pprop
                .step(&planar, &mut s, command, 0.1, |sub| {
                    if pgeometry.any_collision(sub.frames, &pobstacles) {
                        ControlFlow::Break(())
                    } else {
                        ControlFlow::Continue(())
                    }
                })
                .expect("valid step");
            planar.update_frames(&s, &mut pend).expect("valid state");
            pgeometry.compute(&pend, &pobstacles, &mut pout).expect("valid obstacles");
            black_box(pout.min_clearance())
        })
    });
}

criterion_group!(benches, jacobians, control_periods);
criterion_main!(benches);
