//! Benchmarks of spacebot-qp: one solve of a random feasible problem of the CBF filter's sizes (3
//! variables and 20 rows, the planar arm; 8 variables and 30 rows, seven joints and a slack).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use spacebot_qp::{Kind, Problem, Solver};

fn problem(n: usize, m: usize, seed: u64) -> Problem {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut p = Problem::new(n, m);
    for i in 0..n {
        p.hessian[(i, i)] = rng.random_range(0.5..2.0);
        p.gradient[i] = rng.random_range(-3.0..3.0);
    }
    let x0: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    for _ in 0..m {
        let a: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let b = a.iter().zip(&x0).map(|(a, x)| a * x).sum::<f64>() - rng.random_range(0.0..0.5);
        p.push(&a, b, Kind::Inequality).expect("within capacity");
    }
    p
}

fn solves(c: &mut Criterion) {
    for (n, m) in [(3, 20), (8, 30)] {
        let p = problem(n, m, 7);
        let mut solver = Solver::new(n, m);
        solver.solve(&p).expect("valid problem");
        let active = solver.active().len();
        c.bench_function(&format!("qp/solve {n} variables, {m} rows ({active} active)"), |b| {
            b.iter(|| black_box(solver.solve(black_box(&p)).expect("valid problem")))
        });
    }
}

criterion_group!(benches, solves);
criterion_main!(benches);
