//! The planar closed-form SVDs against faer's SVD, on random, near-singular and robot Jacobians, and
//! `dlasv2` against its defining identity.

use crate::common;

use nalgebra::{DMatrix, Matrix2};
use proptest::prelude::*;
use rand::RngExt;
use rand::rngs::StdRng;
use spacebot_dyn::GeneralizedJacobian;
use spacebot_dyn::math::{Matrix2xN, MatrixN};
use spacebot_dyn::svd::{PlanarSvd, ThinSvd, dlasv2};

/// The agreement asked of the two paths, relative to the largest singular value.
const TOL: f64 = 1e-12;
const CUTOFF: f64 = 1e-10;

/// A random orthonormal pair of n-vectors (as the columns of an n x 2 matrix) and a random rotation.
fn random_svd_matrix(n: usize, sigma: [f64; 2], rng: &mut StdRng) -> Matrix2xN {
    let gaussian = |rng: &mut StdRng| -> f64 { rng.random_range(-1.0..1.0) };
    let mut v = DMatrix::<f64>::from_fn(n, 2, |_, _| gaussian(rng));
    // Gram-Schmidt twice on two columns.
    for _ in 0..2 {
        let c0 = v.column(0).normalize();
        v.set_column(0, &c0);
        if n > 1 {
            let c1 = v.column(1) - &c0 * c0.dot(&v.column(1));
            v.set_column(1, &c1.normalize());
        }
    }
    let angle = rng.random_range(-3.2..3.2f64);
    let u = Matrix2::new(angle.cos(), -angle.sin(), angle.sin(), angle.cos());
    let k = n.min(2);
    Matrix2xN::from_fn(n, |r, c| (0..k).map(|i| u[(r, i)] * sigma[i] * v[(c, i)]).sum())
}

/// The kinds of matrices swept: uniform entries, a given singular-value ratio down to below rounding,
/// exactly parallel rows, one zero row, and zero.
fn sample(n: usize, kind: usize, rng: &mut StdRng) -> Matrix2xN {
    let scale = 10f64.powf(rng.random_range(-3.0..2.0));
    match kind {
        0 => Matrix2xN::from_fn(n, |_, _| scale * rng.random_range(-1.0..1.0)),
        1 => {
            let ratio = 10f64.powf(-rng.random_range(0.0..17.0));
            random_svd_matrix(n, [scale, scale * ratio], rng)
        }
        2 => {
            // sigma2 / sigma1 within a factor of ten of the rank cut-off.
            let ratio = CUTOFF * 10f64.powf(rng.random_range(-1.0..1.0));
            random_svd_matrix(n, [scale, scale * ratio], rng)
        }
        3 => {
            let row = Matrix2xN::from_fn(n, |_, _| scale * rng.random_range(-1.0..1.0));
            let alpha = rng.random_range(-2.0..2.0);
            Matrix2xN::from_fn(n, |r, c| if r == 0 { row[(0, c)] } else { alpha * row[(0, c)] })
        }
        4 => Matrix2xN::from_fn(n, |r, _| if r == 0 { scale * rng.random_range(-1.0..1.0) } else { 0.0 }),
        _ => Matrix2xN::zeros(n),
    }
}

struct Decomposition {
    sigma: [f64; 2],
    u: Matrix2<f64>,
    v: DMatrix<f64>,
}

fn planar(a: &Matrix2xN, qr: bool) -> Decomposition {
    let mut svd = PlanarSvd::new(a.ncols());
    if qr { svd.compute_qr(a) } else { svd.compute(a) }.expect("finite matrix");
    let v = DMatrix::from_fn(a.ncols(), 2, |r, c| svd.v[(r, c)]);
    Decomposition { sigma: svd.sigma, u: svd.u, v }
}

fn faer(a: &Matrix2xN) -> Decomposition {
    let n = a.ncols();
    let mut svd = ThinSvd::general(2, n);
    svd.compute(&DMatrix::from_fn(2, n, |r, c| a[(r, c)])).expect("faer converges");
    let k = n.min(2);
    let s = svd.singular_values();
    let sigma = [s[0], if k > 1 { s[1] } else { 0.0 }];
    let u = Matrix2::from_fn(|r, i| if i < k { svd.u(r, i) } else { [-svd.u(1, 0), svd.u(0, 0)][r] });
    let v = DMatrix::from_fn(n, 2, |r, i| if i < k { svd.v(r, i) } else { 0.0 });
    Decomposition { sigma, u, v }
}

fn rank(sigma: [f64; 2], k: usize) -> usize {
    (0..k).filter(|&i| sigma[i] > CUTOFF * sigma[0] && sigma[i] > 0.0).count()
}

/// `I - V_r V_r^T` over the first `r` right singular vectors.
fn projector(d: &Decomposition, r: usize) -> MatrixN {
    let n = d.v.nrows();
    MatrixN::from_fn(n, n, |i, j| {
        let id = if i == j { 1.0 } else { 0.0 };
        id - (0..r).map(|k| d.v[(i, k)] * d.v[(j, k)]).sum::<f64>()
    })
}

/// Checks one decomposition on its own: ordered non-negative values, orthonormal vectors, and
/// `U S V^T = A`, all to `TOL` relative to the largest singular value.
fn check_alone(a: &Matrix2xN, d: &Decomposition, what: &str) {
    let n = a.ncols();
    let k = n.min(2);
    let s1 = d.sigma[0];
    assert!(d.sigma[0] >= d.sigma[1] && d.sigma[1] >= 0.0, "{what}: {:?}", d.sigma);
    let utu = d.u.transpose() * d.u;
    assert!((utu - Matrix2::identity()).abs().max() < TOL, "{what}: U^T U = {utu}");
    let vtv = d.v.columns(0, k).transpose() * d.v.columns(0, k);
    assert!((&vtv - DMatrix::identity(k, k)).abs().max() < TOL, "{what}: V^T V = {vtv}");
    let back = Matrix2xN::from_fn(n, |r, c| (0..k).map(|i| d.u[(r, i)] * d.sigma[i] * d.v[(c, i)]).sum());
    let err = (back - a).abs().max();
    assert!(err <= TOL * s1, "{what}: |U S V^T - A| = {err:e}, sigma1 = {s1:e}");
}

/// Compares a planar path with faer; returns whether they took different rank branches (allowed only
/// within `TOL` of the cut-off).
fn compare(a: &Matrix2xN, d: &Decomposition, reference: &Decomposition, what: &str) -> bool {
    let k = a.ncols().min(2);
    let s1 = reference.sigma[0];
    for i in 0..k {
        let err = (d.sigma[i] - reference.sigma[i]).abs();
        assert!(err <= TOL * s1, "{what}: sigma{} {:e} vs faer {:e}", i + 1, d.sigma[i], reference.sigma[i]);
    }
    let (r, r_ref) = (rank(d.sigma, k), rank(reference.sigma, k));
    if r != r_ref {
        let gap = (reference.sigma[1] - CUTOFF * s1).abs();
        assert!(gap <= TOL * s1, "{what}: rank {r} vs faer {r_ref}, sigma2 {:e} from the cut-off", gap / s1);
        return true;
    }
    // The projectors agree to rounding over the gap that separates the kept singular values from the
    // dropped ones (the conditioning of the subspace, Wedin's theorem).
    if r > 0 {
        let next = if r < k { d.sigma[r].max(reference.sigma[r]) } else { 0.0 };
        let gap = reference.sigma[r - 1] - next;
        let err = (projector(d, r) - projector(reference, r)).abs().max();
        assert!(err <= TOL * s1 / gap.max(TOL * s1), "{what}: projectors differ by {err:e} (gap {:e})", gap / s1);
    }
    false
}

#[test]
fn planar_paths_match_faer_on_random_and_near_singular_matrices() {
    let mut rng = common::rng(22);
    let mut branch_differences = 0;
    let mut cases = 0;
    for n in [1, 2, 3, 4, 5, 7] {
        for kind in 0..6 {
            for _ in 0..if kind == 5 { 1 } else { 2_000 } {
                let a = sample(n, kind, &mut rng);
                let reference = faer(&a);
                for qr in [false, true] {
                    let what = format!("n = {n}, kind {kind}, qr {qr}, A = {a}");
                    let d = planar(&a, qr);
                    check_alone(&a, &d, &what);
                    branch_differences += usize::from(compare(&a, &d, &reference, &what));
                    cases += 1;
                }
            }
        }
    }
    // Printed for the record (cargo test -- --nocapture); each was within TOL of the cut-off.
    println!("{branch_differences} of {cases} comparisons took another rank branch than faer");
    assert!(branch_differences * 1000 <= cases, "{branch_differences} rank-branch differences in {cases}");
}

#[test]
fn generalized_jacobian_matches_the_faer_path_on_robot_configurations() {
    // Random states of every swept robot, and stretched arms (q = 0 sits on the singular boundary).
    let mut rng = common::rng(5);
    let mut differences = 0;
    for robot in common::robots() {
        let n = robot.joints();
        let mut jac = GeneralizedJacobian::new(&robot);
        for i in 0..2_000 {
            let mut state = common::random_state(&robot, &mut rng);
            if i % 4 == 0 {
                for j in 0..n {
                    let q: f64 = 10f64.powf(-rng.random_range(0.0..12.0)) * rng.random_range(-1.0..1.0);
                    state.q[j] = q.clamp(robot.q_min()[j], robot.q_max()[j]);
                }
            }
            jac.update(&robot, &state).expect("valid state");
            let a = jac.j_f().clone();
            let reference = faer(&a);
            let d = Decomposition { sigma: jac.singular_values(), u: Matrix2::identity(), v: DMatrix::zeros(n, 2) };
            let k = n.min(2);
            for s in 0..k {
                let err = (d.sigma[s] - reference.sigma[s]).abs();
                assert!(err <= TOL * reference.sigma[0], "sigma{} off by {err:e}", s + 1);
            }
            let r_ref = rank(reference.sigma, k);
            if jac.rank() != r_ref {
                differences += 1;
                continue;
            }
            let next = if r_ref < k { reference.sigma[r_ref] } else { 0.0 };
            let gap = reference.sigma[r_ref.max(1) - 1] - next;
            let err = (jac.null_projector() - projector(&reference, r_ref)).abs().max();
            assert!(err <= TOL * reference.sigma[0] / gap.max(1e-300), "N_f differs by {err:e}");
        }
    }
    println!("{differences} robot configurations took another rank branch than faer");
    assert_eq!(differences, 0);
}

proptest! {
    #[test]
    fn dlasv2_diagonalises_the_triangle(
        f in -1e3f64..1e3, g in -1e3f64..1e3, h in -1e3f64..1e3,
        ef in -12i32..12, eg in -12i32..12, eh in -12i32..12, zero in 0usize..4,
    ) {
        let (mut f, mut g, mut h) = (f * 10f64.powi(ef), g * 10f64.powi(eg), h * 10f64.powi(eh));
        match zero { 1 => f = 0.0, 2 => g = 0.0, 3 => h = 0.0, _ => {} }
        let (ssmin, ssmax, snr, csr, snl, csl) = dlasv2(f, g, h);
        let l = Matrix2::new(csl, snl, -snl, csl);
        let r = Matrix2::new(csr, -snr, snr, csr);
        let d = l * Matrix2::new(f, g, 0.0, h) * r;
        let size = f.abs().max(g.abs()).max(h.abs());
        prop_assert!((csl * csl + snl * snl - 1.0).abs() < 1e-14);
        prop_assert!((csr * csr + snr * snr - 1.0).abs() < 1e-14);
        prop_assert!(ssmax.abs() >= ssmin.abs());
        let want = Matrix2::new(ssmax, 0.0, 0.0, ssmin);
        prop_assert!((d - want).abs().max() <= 1e-14 * size, "{d} vs {want}");
        // The product of the singular values is |det| = |f h|.
        prop_assert!((ssmax * ssmin - f * h).abs() <= 1e-14 * (f * h).abs() + f64::MIN_POSITIVE);
    }
}

#[test]
fn the_planar_svd_rejects_a_non_finite_matrix_and_a_wrong_width() {
    let mut svd = PlanarSvd::new(3);
    let mut a = Matrix2xN::zeros(3);
    a[(1, 2)] = f64::NAN;
    assert!(svd.compute(&a).is_err());
    assert!(svd.compute(&Matrix2xN::zeros(4)).is_err());
}
