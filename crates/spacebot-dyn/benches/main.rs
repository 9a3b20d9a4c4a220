//! Benchmarks of spacebot-dyn: the generalized Jacobian with its projector, one propagation step, and the
//! thin SVD of a 2 x n matrix by faer and by the planar closed forms.

use std::hint::black_box;
use std::ops::ControlFlow;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Vector2, Vector3};
use spacebot_dyn::math::JointVector;
use spacebot_dyn::{
    Command, FreeFloatingRobot, GeneralizedJacobian, ParameterSet, PropagationConfig, Propagator, RobotState,
};

fn paper() -> (FreeFloatingRobot, RobotState) {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).expect("built-in set is valid");
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    (robot, state)
}

/// spacebot7's `J*` with its projector (one full evaluation: frames, momentum map, `J_bm`, QR, `N_f`) and
/// one mode-(b) period with 4 sub-steps (17 full evaluations): where a spatial control period's time goes.
fn spatial(c: &mut Criterion) {
    use spacebot_dyn::math::Vec3;
    use spacebot_dyn::spatial::{SpatialCommand, SpatialJacobian, SpatialPropagator, SpatialRobot, SpatialState};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/spacebot7.urdf");
    let robot = SpatialRobot::from_urdf(&path, None).expect("the committed robot");
    let state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[10.0, 40.0, -20.0, 60.0, 15.0, 30.0, 5.0]);
    let mut jac = SpatialJacobian::new(&robot);
    c.bench_function("dyn/spatial J*+N_f (spacebot7, frames + momentum map + J_bm + QR + N_f)", |b| {
        b.iter(|| {
            jac.update(&robot, black_box(&state)).expect("valid state");
            black_box(jac.null_projector()[(0, 0)])
        })
    });
    jac.update(&robot, &state).expect("valid state");
    let pose_des = jac.frames().end_effector;
    let phi = JointVector::from_element(7, 0.05);
    let mut prop = SpatialPropagator::new(&robot, PropagationConfig::default());
    c.bench_function("dyn/spatial step mode (b), 4 RK4 sub-steps (spacebot7)", |b| {
        b.iter(|| {
            let mut s = state.clone();
            let command =
                SpatialCommand::NullSpace { pose_des, v_des: Vec3::zeros(), omega_des: Vec3::zeros(), phi_dot: &phi };
            prop.step(&robot, &mut s, command, 0.1, |_| ControlFlow::Continue(())).expect("valid step");
            black_box(s.q[0])
        })
    });
}

fn jacobian(c: &mut Criterion) {
    let (robot, state) = paper();
    let mut jac = GeneralizedJacobian::new(&robot);
    c.bench_function("dyn/J_f+N_f (paper, frames + J_bm + SVD + pinv + N_f)", |b| {
        b.iter(|| {
            jac.update(&robot, black_box(&state)).expect("valid state");
            black_box(jac.null_projector()[(0, 0)])
        })
    });
}

fn propagation(c: &mut Criterion) {
    let (robot, state) = paper();
    let mut jac = GeneralizedJacobian::new(&robot);
    jac.update(&robot, &state).expect("valid state");
    let x0 = jac.frames().end_effector;
    let phi = JointVector::from_vec(vec![0.1, -0.1, 0.05]);
    for substeps in [10, 4] {
        let mut prop = Propagator::new(&robot, PropagationConfig { substeps, k_e: 2.0 });
        c.bench_function(&format!("dyn/step mode (b), {substeps} RK4 sub-steps"), |b| {
            b.iter(|| {
                let mut s = state.clone();
                prop.step(
                    &robot,
                    &mut s,
                    Command::NullSpace { x_des: x0, xdot_des: Vector2::zeros(), phi_dot: &phi },
                    0.1,
                    |_| ControlFlow::Continue(()),
                )
                .expect("valid step");
                black_box(s.q[0])
            })
        });
    }
    let mut prop = Propagator::new(&robot, PropagationConfig::default());
    let qdot = JointVector::from_vec(vec![0.1, -0.1, 0.05]);
    c.bench_function("dyn/step mode (a), 10 RK4 sub-steps", |b| {
        b.iter(|| {
            let mut s = state.clone();
            prop.step(&robot, &mut s, Command::JointVelocity(&qdot), 0.1, |_| ControlFlow::Continue(()))
                .expect("valid step");
            black_box(s.q[0])
        })
    });
}

criterion_group!(benches, jacobian, propagation, spatial);
criterion_main!(benches, svd_only);

fn faer_svd_alone(c: &mut Criterion) {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::svd::{self, ComputeSvdVectors};
    let a = faer::Mat::<f64>::from_fn(2, 3, |i, j| [[0.008, 0.039, -0.046], [0.086, 0.016, 0.053]][i][j]);
    let mut u = faer::Mat::<f64>::zeros(2, 2);
    let mut v = faer::Mat::<f64>::zeros(3, 2);
    let mut s = faer::Col::<f64>::zeros(2);
    let req = svd::svd_scratch::<f64>(
        2,
        3,
        ComputeSvdVectors::Thin,
        ComputeSvdVectors::Thin,
        faer::Par::Seq,
        Default::default(),
    );
    let mut buf = MemBuffer::new(req);
    c.bench_function("dyn/faer thin SVD 2x3 alone", |b| {
        b.iter(|| {
            svd::svd(
                black_box(a.as_ref()),
                s.as_mut().as_diagonal_mut(),
                Some(u.as_mut()),
                Some(v.as_mut()),
                faer::Par::Seq,
                MemStack::new(&mut buf),
                Default::default(),
            )
            .expect("converges");
            black_box(s[1])
        })
    });
}
/// The planar closed forms on the same 2 x 3 matrix, and the QR-and-dlasv2 path on a 2 x 5 one.
fn planar_svd_alone(c: &mut Criterion) {
    use spacebot_dyn::math::Matrix2xN;
    let a = Matrix2xN::from_row_slice(&[0.008, 0.039, -0.046, 0.086, 0.016, 0.053]);
    let mut svd = spacebot_dyn::PlanarSvd::new(3);
    c.bench_function("dyn/planar SVD 2x3 alone (cross product)", |b| {
        b.iter(|| {
            svd.compute(black_box(&a)).expect("finite");
            black_box(svd.sigma[1])
        })
    });
    let a5 = Matrix2xN::from_row_slice(&[0.008, 0.039, -0.046, 0.02, -0.01, 0.086, 0.016, 0.053, -0.03, 0.04]);
    let mut svd5 = spacebot_dyn::PlanarSvd::new(5);
    c.bench_function("dyn/planar SVD 2x5 alone (QR + dlasv2)", |b| {
        b.iter(|| {
            svd5.compute(black_box(&a5)).expect("finite");
            black_box(svd5.sigma[1])
        })
    });
}
criterion_group!(svd_only, faer_svd_alone, planar_svd_alone);
