//! The solver against clarabel (an interior-point solver run at tolerance 1e-10) on thousands of random
//! problems: feasible by construction (a known interior point, equalities through it, degenerate rows:
//! duplicates, scaled copies, rows tight at the point, zero rows) and infeasible by construction (a
//! known Farkas certificate with a margin). Our KKT residuals are checked directly.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT};
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use spacebot_qp::{Kind, Problem, Solver, Status};

fn normal(rng: &mut StdRng) -> f64 {
    // Box-Muller, enough for test data.
    let (u, v): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

fn random_vector(n: usize, rng: &mut StdRng) -> DVector<f64> {
    DVector::from_fn(n, |_, _| normal(rng))
}

/// A random SPD Hessian with condition number up to about 1e3.
fn hessian(n: usize, rng: &mut StdRng) -> DMatrix<f64> {
    let m = DMatrix::from_fn(n, n, |_, _| normal(rng));
    &m.transpose() * &m + DMatrix::identity(n, n) * rng.random_range(1e-2..1.0)
}

fn clarabel(problem: &Problem, tolerance: f64) -> (SolverStatus, Vec<f64>) {
    let n = problem.variables();
    let (mut i, mut j, mut v) = (vec![], vec![], vec![]);
    for c in 0..n {
        for r in 0..=c {
            i.push(r);
            j.push(c);
            v.push(problem.hessian[(c, r)]);
        }
    }
    let p = CscMatrix::new_from_triplets(n, n, i, j, v);
    let rows: Vec<usize> = (0..problem.rows()).filter(|&k| problem.row(k).2 == Kind::Equality).collect();
    let ineq: Vec<usize> = (0..problem.rows()).filter(|&k| problem.row(k).2 == Kind::Inequality).collect();
    let (mut ai, mut aj, mut av, mut b) = (vec![], vec![], vec![], vec![]);
    // Clarabel: A x + s = b with s in the cones. Equality a x = b: s = 0. Inequality a x >= b:
    // -a x + s = -b, s >= 0.
    for (out, &k) in rows.iter().chain(ineq.iter()).enumerate() {
        let (row, bound, kind) = problem.row(k);
        let sign = if kind == Kind::Equality { 1.0 } else { -1.0 };
        for c in 0..n {
            if row[c] != 0.0 {
                ai.push(out);
                aj.push(c);
                av.push(sign * row[c]);
            }
        }
        b.push(sign * bound);
    }
    let a = CscMatrix::new_from_triplets(problem.rows(), n, ai, aj, av);
    let cones = [ZeroConeT(rows.len()), NonnegativeConeT(ineq.len())];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(tolerance)
        .tol_gap_rel(tolerance)
        .tol_feas(tolerance)
        .tol_ktratio(tolerance)
        .max_iter(400)
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(&p, problem.gradient.as_slice(), &a, &b, &cones, settings).unwrap();
    solver.solve();
    (solver.solution.status, solver.solution.x.clone())
}

/// The largest of the KKT residuals of our solution: stationarity, primal feasibility, the sign of the
/// inequality multipliers and complementarity, each relative to the data's scale.
fn kkt_residual(problem: &Problem, solver: &Solver) -> f64 {
    let x = solver.x();
    let u = solver.multipliers();
    let h = DMatrix::from_fn(problem.variables(), problem.variables(), |r, c| problem.hessian[(r.max(c), r.min(c))]);
    let mut stationarity = &h * x + &problem.gradient;
    let mut worst: f64 = 0.0;
    for k in 0..problem.rows() {
        let (row, bound, kind) = problem.row(k);
        let a = row.transpose();
        stationarity -= &a * u[k];
        let s = a.dot(x) - bound;
        let scale = 1.0 + bound.abs() + a.norm() * x.norm();
        match kind {
            Kind::Equality => worst = worst.max(s.abs() / scale),
            Kind::Inequality => {
                worst = worst.max((-s).max(0.0) / scale).max((-u[k]).max(0.0)).max((u[k] * s).abs() / scale);
            }
        }
    }
    let scale = 1.0 + problem.gradient.norm() + h.norm() * x.norm();
    worst.max(stationarity.norm() / scale)
}

#[test]
fn feasible_problems_match_clarabel_and_satisfy_kkt_to_1e_10() {
    let mut rng = StdRng::seed_from_u64(1);
    let (mut worst_kkt, mut worst_x, mut with_active, mut retried) = (0.0_f64, 0.0_f64, 0, 0);
    let cases = 3000;
    for case in 0..cases {
        let n = [2, 3, 5, 7, 10][case % 5];
        let m = rng.random_range(1..40);
        let mut problem = Problem::new(n, m + 8);
        problem.hessian = hessian(n, &mut rng);
        problem.gradient = random_vector(n, &mut rng) * 3.0;
        let x0 = random_vector(n, &mut rng);
        let equalities = rng.random_range(0..n.min(3));
        for _ in 0..equalities {
            let a = random_vector(n, &mut rng);
            problem.push(a.as_slice(), a.dot(&x0), Kind::Equality).unwrap();
        }
        for _ in 0..m {
            let a = random_vector(n, &mut rng);
            let slack = rng.random_range(0.01..1.0);
            problem.push(a.as_slice(), a.dot(&x0) - slack, Kind::Inequality).unwrap();
        }
        // Degenerate rows: a duplicate, a scaled copy, a row tight at x0, a zero row, a redundant
        // equality (a copy of the first), each in some cases.
        let last = problem.rows() - 1;
        let (row, bound, _) = problem.row(last);
        let row: Vec<f64> = row.iter().copied().collect();
        if case % 3 == 0 {
            problem.push(&row, bound, Kind::Inequality).unwrap();
        }
        if case % 4 == 0 {
            let scaled: Vec<f64> = row.iter().map(|v| v * 3.0).collect();
            problem.push(&scaled, bound * 3.0, Kind::Inequality).unwrap();
        }
        if case % 5 == 1 {
            let a = random_vector(n, &mut rng);
            problem.push(a.as_slice(), a.dot(&x0), Kind::Inequality).unwrap();
        }
        if case % 7 == 0 {
            problem.push(&vec![0.0; n], -1.0, Kind::Inequality).unwrap();
        }
        if case % 11 == 0 && equalities > 0 {
            let (first, bound, _) = problem.row(0);
            let first: Vec<f64> = first.iter().copied().collect();
            problem.push(&first, bound, Kind::Equality).unwrap();
        }
        let mut solver = Solver::new(n, m + 8);
        let status = solver.solve(&problem).unwrap();
        assert_eq!(status, Status::Optimal, "case {case}");
        worst_kkt = worst_kkt.max(kkt_residual(&problem, &solver));
        with_active += usize::from(!solver.active().is_empty());
        let (theirs, x) = clarabel(&problem, 1e-10);
        assert!(matches!(theirs, SolverStatus::Solved), "clarabel: {theirs:?} in case {case}");
        let mut dist = (solver.x() - DVector::from_vec(x)).norm() / (1.0 + solver.x().norm());
        if dist > 1e-7 {
            // An interior-point solution at gap tolerance 1e-10 can sit 1e-6 from the vertex (2 of these
            // 3,000 problems; ours has the lower objective and is feasible there): ask clarabel for 1e-13.
            retried += 1;
            let (theirs, x) = clarabel(&problem, 1e-13);
            assert!(
                matches!(theirs, SolverStatus::Solved | SolverStatus::AlmostSolved),
                "clarabel: {theirs:?} in case {case}"
            );
            dist = (solver.x() - DVector::from_vec(x)).norm() / (1.0 + solver.x().norm());
        }
        worst_x = worst_x.max(dist);
    }
    assert!(worst_kkt <= 1e-10, "largest KKT residual {worst_kkt:e}");
    assert!(worst_x <= 1e-7, "largest relative distance to clarabel {worst_x:e}");
    // Most problems have active rows: the active-set machinery is exercised.
    assert!(with_active > cases / 2, "{with_active} of {cases} with an active row");
    assert!(retried <= cases / 100, "{retried} problems needed clarabel at 1e-13");
    eprintln!(
        "feasible: {cases} problems, largest KKT residual {worst_kkt:e}, largest distance to clarabel {worst_x:e}, {retried} retried at 1e-13"
    );
}

#[test]
fn infeasible_problems_are_detected_with_a_valid_certificate() {
    let mut rng = StdRng::seed_from_u64(2);
    let cases = 2000;
    for case in 0..cases {
        let n = [2, 3, 5, 7, 10][case % 5];
        let k = rng.random_range(2..(n + 3));
        let extra = rng.random_range(0..20);
        let mut problem = Problem::new(n, k + extra + 1);
        problem.hessian = hessian(n, &mut rng);
        problem.gradient = random_vector(n, &mut rng);
        // k rows with a positive combination that vanishes, and bounds whose combination is positive:
        // y^T A = 0, y^T b = margin > 0, y >= 0.
        let y: Vec<f64> = (0..k).map(|_| rng.random_range(0.1..2.0)).collect();
        let mut rows: Vec<DVector<f64>> = (0..k - 1).map(|_| random_vector(n, &mut rng)).collect();
        let sum = rows.iter().zip(&y).fold(DVector::zeros(n), |acc, (a, w)| acc + a * *w);
        rows.push(-sum / y[k - 1]);
        let mut bounds: Vec<f64> = (0..k - 1).map(|_| normal(&mut rng)).collect();
        let margin = rng.random_range(1e-3..1.0);
        let partial: f64 = bounds.iter().zip(&y).map(|(b, w)| b * w).sum();
        bounds.push((margin - partial) / y[k - 1]);
        let x0 = random_vector(n, &mut rng);
        for i in 0..k {
            problem.push(rows[i].as_slice(), bounds[i], Kind::Inequality).unwrap();
            // Feasible rows mixed in between.
            if i < extra {
                let a = random_vector(n, &mut rng);
                problem.push(a.as_slice(), a.dot(&x0) - 0.5, Kind::Inequality).unwrap();
            }
        }
        if case % 13 == 0 {
            // A zero row with a positive bound is infeasible on its own.
            problem.clear_rows();
            problem.push(&vec![0.0; n], 0.5, Kind::Inequality).unwrap();
        }
        if case % 17 == 0 {
            // Two parallel equalities with different bounds.
            problem.clear_rows();
            let a = random_vector(n, &mut rng);
            problem.push(a.as_slice(), 1.0, Kind::Equality).unwrap();
            problem.push((&a * 2.0).as_slice(), 2.5, Kind::Equality).unwrap();
        }
        let mut solver = Solver::new(n, problem.rows());
        let status = solver.solve(&problem).unwrap();
        assert_eq!(status, Status::Infeasible, "case {case}");
        // Our certificate: y >= 0 on inequalities, A^T y = 0, b^T y > 0.
        let y = solver.certificate();
        let (mut combination, mut value, mut scale) = (DVector::zeros(n), 0.0, 0.0_f64);
        for i in 0..problem.rows() {
            let (row, bound, kind) = problem.row(i);
            if kind == Kind::Inequality {
                assert!(y[i] >= -1e-12, "case {case}: y[{i}] = {}", y[i]);
            }
            combination += row.transpose() * y[i];
            value += bound * y[i];
            scale = scale.max(row.norm() * y[i].abs());
        }
        assert!(combination.norm() <= 1e-9 * scale.max(1.0), "case {case}: |A^T y| = {:e}", combination.norm());
        assert!(value > 0.0, "case {case}: b^T y = {value}");
        let (theirs, _) = clarabel(&problem, 1e-10);
        assert!(
            matches!(theirs, SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible),
            "clarabel says {theirs:?} in case {case}"
        );
    }
}

#[test]
fn bad_input_is_an_error_naming_it() {
    let mut problem = Problem::new(2, 2);
    problem.hessian[(1, 1)] = -1.0;
    let mut solver = Solver::new(2, 2);
    assert!(matches!(solver.solve(&problem), Err(spacebot_qp::Error::NotPositiveDefinite { pivot: 1, .. })));
    problem.hessian[(1, 1)] = 1.0;
    problem.gradient[0] = f64::NAN;
    assert!(matches!(solver.solve(&problem), Err(spacebot_qp::Error::NonFinite { what: "gradient", index: 0, .. })));
    problem.gradient[0] = 0.0;
    assert!(problem.push(&[1.0], 0.0, Kind::Inequality).is_err());
    problem.push(&[1.0, 0.0], 1.0, Kind::Inequality).unwrap();
    problem.push(&[0.0, 1.0], 1.0, Kind::Inequality).unwrap();
    assert!(matches!(
        problem.push(&[1.0, 1.0], 0.0, Kind::Inequality),
        Err(spacebot_qp::Error::CapacityExceeded { capacity: 2 })
    ));
    let mut small = Solver::new(3, 2);
    assert!(matches!(small.solve(&problem), Err(spacebot_qp::Error::DimensionMismatch { .. })));
    assert_eq!(solver.solve(&problem).unwrap(), Status::Optimal);
    assert_eq!(solver.x().as_slice(), &[1.0, 1.0]);
}
