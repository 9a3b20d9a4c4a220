//! The spatial generalized Jacobian against independent truths: finite differences of the
//! forward-kinematics pose through the zero-momentum base motion, the momentum of every body by
//! differences, the planar code on the paper robot written as a URDF, the projector identities, and
//! the QR path against faer's SVD.

use crate::spatial_common;

use nalgebra::{DMatrix, Matrix6};
use spacebot_dyn::math::{Iso3, JointVector, Matrix6xN, Quat, Vec3};
use spacebot_dyn::spatial::{Factorisation, SpatialJacobian, SpatialRobot, SpatialState, urdf};
use spacebot_dyn::{FreeFloatingRobot, GeneralizedJacobian, ParameterSet, PseudoinverseConfig, RobotState};
use spatial_common as common;

/// The state moved along `t (base twist, qdot)`: the base translated by `t v_b`, rotated by `exp(t omega_b)`
/// in world axes, the joints by `t qdot`.
fn moved(state: &SpatialState, twist: &[f64; 6], qdot: &JointVector, t: f64) -> SpatialState {
    let v = Vec3::new(twist[0], twist[1], twist[2]);
    let w = Vec3::new(twist[3], twist[4], twist[5]);
    let base = Iso3::from_parts(
        (state.base.translation.vector + v * t).into(),
        Quat::from_scaled_axis(w * t) * state.base.rotation,
    );
    SpatialState::new(base, &state.q + qdot * t)
}

/// The linear and angular velocity of a pose along a path, by central differences (fourth order).
fn pose_rate(pose: impl Fn(f64) -> Iso3, eps: f64) -> (Vec3, Vec3) {
    let p = |t: f64| pose(t).translation.vector;
    let r = |t: f64| pose(t).rotation.to_rotation_matrix().into_inner();
    let v = (p(-2.0 * eps) - p(-eps) * 8.0 + p(eps) * 8.0 - p(2.0 * eps)) / (12.0 * eps);
    let r_dot = (r(-2.0 * eps) - r(-eps) * 8.0 + r(eps) * 8.0 - r(2.0 * eps)) / (12.0 * eps);
    // R_dot R^T = [omega]x.
    let w = r_dot * r(0.0).transpose();
    (v, Vec3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]) * 0.5)
}

fn twist_of(j_bm: &Matrix6xN, qdot: &JointVector) -> [f64; 6] {
    let t = j_bm * qdot;
    [t[0], t[1], t[2], t[3], t[4], t[5]]
}

#[test]
fn j_star_matches_finite_differences_of_the_pose_through_the_zero_momentum_base() {
    let mut rng = common::rng(1);
    for robot in common::robots() {
        let mut jac = SpatialJacobian::new(&robot);
        for _ in 0..100 {
            let state = common::random_state(&robot, 0.1, &mut rng);
            let qdot = common::random_vector(robot.joints(), 1.0, &mut rng);
            jac.update(&robot, &state).unwrap();
            let twist = twist_of(jac.j_bm(), &qdot);
            let (v, w) = pose_rate(|t| robot.frames(&moved(&state, &twist, &qdot, t)).unwrap().end_effector, 1e-4);
            let predicted = jac.j_f() * &qdot;
            let scale = 1.0 + predicted.norm();
            assert!((predicted.fixed_rows::<3>(0) - v).norm() < 1e-8 * scale, "{predicted} vs {v}");
            assert!((predicted.fixed_rows::<3>(3) - w).norm() < 1e-8 * scale, "{predicted} vs {w}");
            // J* of any point: a point rigid on body 3, through the same differences.
            let local = Vec3::new(0.03, -0.02, 0.05);
            let point = jac.frames().point_on(3, &local);
            let mut out = Matrix6xN::zeros(robot.joints());
            jac.point_jacobian(3, &point, &mut out).unwrap();
            let (v, w) = pose_rate(
                |t| {
                    let f = robot.frames(&moved(&state, &twist, &qdot, t)).unwrap();
                    Iso3::from_parts(f.point_on(3, &local).into(), f.body[3].rotation)
                },
                1e-4,
            );
            let predicted = out * &qdot;
            assert!((predicted.fixed_rows::<3>(0) - v).norm() < 1e-8 * scale);
            assert!((predicted.fixed_rows::<3>(3) - w).norm() < 1e-8 * scale);
        }
    }
}

/// Linear momentum and angular momentum about the centre of mass from every body's velocity by
/// differences of its forward-kinematics pose: independent of `H_b`, `H_bm` and `J_bm`.
fn momentum_by_differences(robot: &SpatialRobot, path: impl Fn(f64) -> SpatialState) -> (Vec3, Vec3) {
    let here = robot.frames(&path(0.0)).unwrap();
    let (mut p, mut l) = (Vec3::zeros(), Vec3::zeros());
    for k in 0..robot.bodies() {
        let inertial = robot.inertial(k);
        let centroid = |t: f64| {
            let f = robot.frames(&path(t)).unwrap();
            Iso3::from_parts(f.centroid[k].into(), f.body[k].rotation)
        };
        let (v, w) = pose_rate(centroid, 1e-4);
        p += v * inertial.mass;
        l += (here.centroid[k] - here.center_of_mass).cross(&(v * inertial.mass)) + here.inertia[k] * w;
    }
    (p, l)
}

#[test]
fn momentum_map_matches_differences_and_j_bm_annihilates_the_momentum() {
    let mut rng = common::rng(2);
    for robot in common::robots() {
        let mut jac = SpatialJacobian::new(&robot);
        for _ in 0..40 {
            let state = common::random_state(&robot, 0.1, &mut rng);
            let qdot = common::random_vector(robot.joints(), 1.0, &mut rng);
            let twist = [0.3, -0.2, 0.1, 0.2, -0.4, 0.5];
            jac.update(&robot, &state).unwrap();
            // H_b and H_bm give the momentum about the base origin; shift to the centre of mass.
            let nu = nalgebra::Vector6::from_row_slice(&twist);
            let h = jac.h_b() * nu + jac.h_bm() * &qdot;
            let (p, l_b) = (h.fixed_rows::<3>(0).into_owned(), h.fixed_rows::<3>(3).into_owned());
            let f = jac.frames();
            let l_g = l_b - (f.center_of_mass - f.base_position()).cross(&p);
            let (p_fd, l_fd) = momentum_by_differences(&robot, |t| moved(&state, &twist, &qdot, t));
            let scale = 1.0 + p_fd.norm() + l_fd.norm();
            assert!((p - p_fd).norm() < 1e-7 * scale, "{p} vs {p_fd}");
            assert!((l_g - l_fd).norm() < 1e-7 * scale, "{l_g} vs {l_fd}");
            // The model's own point-velocity formulation agrees too.
            let (v, w) = (Vec3::new(twist[0], twist[1], twist[2]), Vec3::new(twist[3], twist[4], twist[5]));
            let (p2, l2) = robot.momentum(f, &v, &w, &qdot).unwrap();
            assert!((p2 - p_fd).norm() < 1e-7 * scale && (l2 - l_fd).norm() < 1e-7 * scale);
            // With the base twist J_bm q_dot the momentum vanishes, by differences.
            let twist = twist_of(jac.j_bm(), &qdot);
            let (p0, l0) = momentum_by_differences(&robot, |t| moved(&state, &twist, &qdot, t));
            assert!(p0.norm() < 1e-7 * scale && l0.norm() < 1e-7 * scale, "{p0} {l0}");
        }
    }
}

#[test]
fn the_paper_robot_as_a_urdf_gives_the_planar_j_bm_and_j_f() {
    let mut rng = common::rng(3);
    for set in ParameterSet::ALL {
        let description = set.description();
        let text = common::planar_as_urdf(&description);
        let spatial = SpatialRobot::new(urdf::from_urdf_str(&text, None, Default::default()).unwrap()).unwrap();
        let planar = FreeFloatingRobot::new(description).unwrap();
        assert_eq!(spatial.joints(), 3);
        let (mut sj, mut pj) = (SpatialJacobian::new(&spatial), GeneralizedJacobian::new(&planar));
        for _ in 0..200 {
            let q = common::random_vector(3, 2.0, &mut rng);
            let (x, y, theta) = (0.3 * q[0], -0.2 * q[1], q[2]);
            pj.update(&planar, &RobotState::new(nalgebra::Vector3::new(x, y, theta), q.clone())).unwrap();
            let base = Iso3::from_parts(Vec3::new(x, y, 0.0).into(), Quat::from_euler_angles(0.0, 0.0, theta));
            sj.update(&spatial, &SpatialState::new(base, q)).unwrap();
            // The plane's rows: x, y and the rotation about z.
            for c in 0..3 {
                for (pr, sr) in [(0, 0), (1, 1), (2, 5)] {
                    assert!((pj.j_bm()[(pr, c)] - sj.j_bm()[(sr, c)]).abs() < 1e-12, "J_bm {pr},{c}");
                }
                for r in 0..2 {
                    assert!((pj.j_f()[(r, c)] - sj.j_f()[(r, c)]).abs() < 1e-12, "J_f {r},{c}");
                }
                // Out of the plane nothing moves.
                for sr in [2, 3, 4] {
                    assert!(sj.j_bm()[(sr, c)].abs() < 1e-12 && sj.j_f()[(sr, c)].abs() < 1e-12);
                }
            }
            let pe = pj.frames().end_effector;
            let se = sj.frames().end_effector_position();
            assert!((pe.x - se.x).abs() < 1e-12 && (pe.y - se.y).abs() < 1e-12 && se.z.abs() < 1e-12);
        }
    }
}

fn identities(jac: &SpatialJacobian, tol: f64) {
    let n = jac.j_f().ncols();
    let j = jac.j_f();
    let nf = jac.null_projector();
    let scale = j.norm();
    assert!((j * nf).norm() < tol * scale, "J N = {}", (j * nf).norm());
    assert!((nf * nf - nf).norm() < tol, "N N - N");
    assert!((nf - nf.transpose()).norm() < tol, "N symmetric");
    if jac.rank() == 6 {
        assert!((j * jac.pinv() - Matrix6::identity()).norm() < tol * 1e3, "J J^+ = I");
    }
    assert!((nf.trace() - (n - jac.rank()) as f64).abs() < tol * 10.0);
}

#[test]
fn projector_identities_and_the_null_vector_sign() {
    let mut rng = common::rng(4);
    for robot in common::robots() {
        let mut jac = SpatialJacobian::new(&robot);
        let mut qr = 0;
        for _ in 0..300 {
            let state = common::random_state(&robot, 0.0, &mut rng);
            jac.update(&robot, &state).unwrap();
            identities(&jac, 1e-10);
            qr += usize::from(jac.factorisation() == Factorisation::Qr);
            if jac.rank() == 6 {
                let n = jac.null_vector().unwrap().clone();
                assert!((n.norm() - 1.0).abs() < 1e-12);
                assert!((jac.j_f() * &n).norm() < 1e-10 * jac.j_f().norm());
                // det([J*; n^T]) > 0, by nalgebra's LU.
                let mut m = DMatrix::zeros(7, 7);
                m.rows_mut(0, 6).copy_from(jac.j_f());
                m.row_mut(6).copy_from(&n.transpose());
                assert!(m.determinant() > 0.0);
            }
        }
        // Random configurations are almost never near a singularity: the QR path is the common one.
        assert!(qr > 250, "QR path taken {qr} of 300 times");
    }
}

#[test]
fn the_qr_path_equals_faer_svd() {
    let mut rng = common::rng(5);
    // A damping threshold no QR bound can meet sends every update to faer's SVD; with no damping the
    // task pseudoinverse is the exact one there as well.
    let svd_only = PseudoinverseConfig { damping_threshold: 1e9, max_damping: 0.0, ..Default::default() };
    for robot in common::robots() {
        let (mut a, mut b) = (SpatialJacobian::new(&robot), SpatialJacobian::with_config(&robot, svd_only));
        let mut compared = 0;
        for _ in 0..300 {
            let state = common::random_state(&robot, 0.0, &mut rng);
            a.update(&robot, &state).unwrap();
            b.update(&robot, &state).unwrap();
            assert_eq!(b.factorisation(), Factorisation::Svd);
            if a.factorisation() != Factorisation::Qr {
                continue;
            }
            compared += 1;
            assert_eq!(a.rank(), b.rank());
            let scale = 1.0 + a.pinv().norm();
            assert!((a.pinv() - b.pinv()).norm() < 1e-10 * scale);
            assert!((a.task_pinv() - b.task_pinv()).norm() < 1e-10 * scale);
            assert!((a.null_projector() - b.null_projector()).norm() < 1e-10);
            assert!((a.null_vector().unwrap() - b.null_vector().unwrap()).norm() < 1e-10);
            // The QR's Frobenius bounds hold against the true singular values.
            let (lower, upper) = a.singular_value_bounds();
            let sigma = b.singular_values().unwrap();
            assert!(lower <= sigma[5] * (1.0 + 1e-12) && upper >= sigma[0] * (1.0 - 1e-12));
        }
        assert!(compared > 250);
    }
}

#[test]
fn a_singular_arm_takes_the_svd_path_and_keeps_the_identities() {
    let robot = &common::robots()[0];
    let mut jac = SpatialJacobian::new(robot);
    // spacebot7 stretched straight (every joint at zero) is singular: axes z, y, z, ... repeat.
    let state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[0.0; 7]);
    jac.update(robot, &state).unwrap();
    assert_eq!(jac.factorisation(), Factorisation::Svd);
    assert!(jac.rank() < 6);
    identities(&jac, 1e-10);
    assert!(matches!(jac.null_vector(), Err(spacebot_dyn::Error::Singular { .. })));
    // The damped task pseudoinverse stays bounded.
    assert!(jac.task_pinv().norm() < 1e4);
}
