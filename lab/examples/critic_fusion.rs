//! What fusing the twin critics' first layers could save: the products one SAC update makes with the
//! critics' 17-wide first layer, as two 256-wide products and as one 512-wide one, on faer's
//! single-thread kernels (the learner's), batch 100. Layers 2 and 3 differ between the critics, so
//! only the first layer's forward (three uses per update) and its input gradient (the actor step)
//! can share a product; the weight gradients land in each critic's own parameters.
//!
//! Run: `cargo run --release -p spacebot-lab --example critic_fusion`.
use std::hint::black_box;
use std::time::Instant;

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};

fn time(reps: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..reps / 10 {
        f();
    }
    let start = Instant::now();
    for _ in 0..reps {
        f();
    }
    start.elapsed().as_secs_f64() / reps as f64 * 1e6
}

fn main() {
    let (b, i, h) = (100, 17, 256);
    let fill = |r: usize, c: usize| Mat::<f32>::from_fn(r, c, |p, q| ((p * 7 + q * 3) % 11) as f32 * 0.01);
    let x = fill(b, i);
    let (w_a, w_b, w_ab) = (fill(i, h), fill(i, h), fill(i, 2 * h));
    let (mut y_a, mut y_b, mut y_ab) = (Mat::<f32>::zeros(b, h), Mat::<f32>::zeros(b, h), Mat::<f32>::zeros(b, 2 * h));
    let reps = 20_000;
    let two = time(reps, || {
        matmul(y_a.as_mut(), Accum::Replace, x.as_ref(), w_a.as_ref(), 1.0, Par::Seq);
        matmul(y_b.as_mut(), Accum::Replace, x.as_ref(), w_b.as_ref(), 1.0, Par::Seq);
        black_box(y_b[(0, 0)]);
    });
    let one = time(reps, || {
        matmul(y_ab.as_mut(), Accum::Replace, x.as_ref(), w_ab.as_ref(), 1.0, Par::Seq);
        black_box(y_ab[(0, 0)]);
    });
    // Input gradient: dX = dH1_a W1_a + dH1_b W1_b, or one product over the stacked 512.
    let (d_a, d_b, d_ab) = (fill(b, h), fill(b, h), fill(b, 2 * h));
    let (v_a, v_b, v_ab) = (fill(h, i), fill(h, i), fill(2 * h, i));
    let mut dx = Mat::<f32>::zeros(b, i);
    let two_back = time(reps, || {
        matmul(dx.as_mut(), Accum::Replace, d_a.as_ref(), v_a.as_ref(), 1.0, Par::Seq);
        matmul(dx.as_mut(), Accum::Add, d_b.as_ref(), v_b.as_ref(), 1.0, Par::Seq);
        black_box(dx[(0, 0)]);
    });
    let one_back = time(reps, || {
        matmul(dx.as_mut(), Accum::Replace, d_ab.as_ref(), v_ab.as_ref(), 1.0, Par::Seq);
        black_box(dx[(0, 0)]);
    });
    let flop = 2.0 * (b * i * 2 * h) as f64;
    println!("first-layer forward, both critics: two products {two:.2} us, one fused {one:.2} us");
    println!("first-layer input gradient, both critics: two products {two_back:.2} us, one fused {one_back:.2} us");
    println!("({:.1} / {:.1} GFLOP/s forward)", flop / two / 1e3, flop / one / 1e3);
    let saved = 3.0 * (two - one) + (two_back - one_back);
    println!("at most {saved:.1} us saved per update (three forwards, one input gradient), before packing the weights");
}
