//! probe
#![allow(missing_docs)]
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use std::time::Instant;
fn t(name: &str, f: &mut dyn FnMut()) {
    for _ in 0..50 { f(); }
    let n = 2000;
    let s = Instant::now();
    for _ in 0..n { f(); }
    println!("{name}: {:.2} us", s.elapsed().as_secs_f64() / n as f64 * 1e6);
}
fn main() {
    let (r, i, o) = (100usize, 256usize, 256usize);
    let x = vec![0.01f32; r * i];
    let w = vec![0.02f32; o * i];
    let mut y = vec![0f32; r * o];
    let mut dw = vec![0f32; o * i];
    let mut dx = vec![0f32; r * i];
    t("fwd x W^T", &mut || matmul(MatMut::from_row_major_slice_mut(&mut y, r, o), Accum::Replace, MatRef::from_row_major_slice(&x, r, i), MatRef::from_row_major_slice(&w, o, i).transpose(), 1.0f32, Par::Seq));
    t("dW = dy^T x", &mut || matmul(MatMut::from_row_major_slice_mut(&mut dw, o, i), Accum::Replace, MatRef::from_row_major_slice(&y, r, o).transpose(), MatRef::from_row_major_slice(&x, r, i), 1.0f32, Par::Seq));
    t("dx = dy W", &mut || matmul(MatMut::from_row_major_slice_mut(&mut dx, r, i), Accum::Replace, MatRef::from_row_major_slice(&y, r, o), MatRef::from_row_major_slice(&w, o, i), 1.0f32, Par::Seq));
    // column-major equivalents: treat row-major (r x o) as col-major (o x r)
    t("fwd colmajor: y^T(o x r) = W(o x i) x^T(i x r)", &mut || matmul(MatMut::from_column_major_slice_mut(&mut y, o, r), Accum::Replace, MatRef::from_row_major_slice(&w, o, i), MatRef::from_column_major_slice(&x, i, r), 1.0f32, Par::Seq));
    let (r, i, o) = (100usize, 256usize, 6usize);
    let mut y6 = vec![0f32; r * o];
    let w6 = vec![0.02f32; o * i];
    t("fwd 100x256x6", &mut || matmul(MatMut::from_row_major_slice_mut(&mut y6, r, o), Accum::Replace, MatRef::from_row_major_slice(&x, r, i), MatRef::from_row_major_slice(&w6, o, i).transpose(), 1.0f32, Par::Seq));
    let mut dw6 = vec![0f32; o * i];
    t("dW 6x100x256", &mut || matmul(MatMut::from_row_major_slice_mut(&mut dw6, o, i), Accum::Replace, MatRef::from_row_major_slice(&y6, r, o).transpose(), MatRef::from_row_major_slice(&x, r, i), 1.0f32, Par::Seq));
    let x17 = vec![0.01f32; 100 * 17];
    let w17 = vec![0.01f32; 256 * 17];
    t("fwd 100x17x256", &mut || matmul(MatMut::from_row_major_slice_mut(&mut y, 100, 256), Accum::Replace, MatRef::from_row_major_slice(&x17, 100, 17), MatRef::from_row_major_slice(&w17, 256, 17).transpose(), 1.0f32, Par::Seq));
}
