//! A multilayer perceptron with two hidden ReLU layers, stored as one flat `f32` parameter vector, and
//! its allocation-free single-input forward pass (the deployment path; no tensor library).
//!
//! Layout, PyTorch's and candle's `Linear`: for each layer the weight `W` (`out x in`, row-major), then
//! the bias `b` (`out`); `y = W x + b`. The three layers follow one another in [`Mlp::params`].
//!
//! Also what every learner here trains perceptrons with: [`Adam`] over a flat parameter vector, the
//! batched forward and backward passes over preallocated buffers ([`MlpWork`], products through faer on
//! one thread), and the imitation loss ([`fit_gradient`]) that the distillation and SAC's guidance term
//! share.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use rand::{Rng, RngExt};

use crate::error::{Error, Result};

/// Widest hidden layer a configuration or a model file may ask for.
pub const MAX_HIDDEN: usize = 4096;

/// Most inputs or outputs of a network a model file may declare.
pub const MAX_IO: usize = 1024;

/// Input, hidden and output widths of an [`Mlp`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct MlpShape {
    /// Input width.
    pub input: usize,
    /// Width of each of the two hidden layers.
    pub hidden: usize,
    /// Output width.
    pub output: usize,
}

impl MlpShape {
    /// `(in, out)` of the three layers.
    pub fn layers(&self) -> [(usize, usize); 3] {
        [(self.input, self.hidden), (self.hidden, self.hidden), (self.hidden, self.output)]
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.layers().iter().map(|(i, o)| (i + 1) * o).sum()
    }

    /// Whether the network has no parameters (never, for a valid shape).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Offsets of `(W, b)` of layer `l` in the flat vector.
    pub fn offsets(&self, l: usize) -> (usize, usize) {
        let mut at = 0;
        for (k, (i, o)) in self.layers().iter().enumerate() {
            if k == l {
                return (at, at + i * o);
            }
            at += (i + 1) * o;
        }
        (at, at)
    }
}

/// The parameters of a 3-layer perceptron.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    shape: MlpShape,
    params: Vec<f32>,
}

impl Mlp {
    /// PyTorch's default initialisation: every weight and bias uniform in `+-1/sqrt(fan_in)`, drawn layer
    /// by layer, weights (row-major) before biases.
    pub fn init(shape: MlpShape, rng: &mut impl Rng) -> Self {
        let mut params = Vec::with_capacity(shape.len());
        for (i, o) in shape.layers() {
            let bound = 1.0 / (i as f32).sqrt();
            params.extend((0..(i + 1) * o).map(|_| rng.random_range(-bound..bound)));
        }
        Self { shape, params }
    }

    /// A network from a flat parameter vector.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] when `params` does not fit `shape`; [`Error::NonFinite`] for a NaN or
    /// infinite parameter.
    pub fn from_params(shape: MlpShape, params: Vec<f32>) -> Result<Self> {
        if params.len() != shape.len() {
            return Err(Error::DimensionMismatch {
                what: "network parameters",
                expected: shape.len(),
                got: params.len(),
            });
        }
        if let Some(index) = params.iter().position(|p| !p.is_finite()) {
            return Err(Error::NonFinite { what: "network parameters", index });
        }
        Ok(Self { shape, params })
    }

    /// The widths.
    pub fn shape(&self) -> MlpShape {
        self.shape
    }

    /// The flat parameters.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// The flat parameters, mutable (optimisers).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// `W` and `b` of layer `l`.
    pub fn layer(&self, l: usize) -> (&[f32], &[f32]) {
        let (w, b) = self.shape.offsets(l);
        let (_, o) = self.shape.layers()[l];
        (&self.params[w..b], &self.params[b..b + o])
    }

    /// The forward pass of one input; `scratch` holds `2 * hidden` numbers. Allocation-free.
    ///
    /// # Panics
    /// If the slices do not fit the shape (callers check once, at construction).
    pub fn forward_one(&self, x: &[f32], scratch: &mut [f32], out: &mut [f32]) {
        // Compiled for AVX-512 or AVX2 where available (pulp checks at run time); same arithmetic.
        struct Op<'a>(&'a Mlp, &'a [f32], &'a mut [f32], &'a mut [f32]);
        impl pulp::WithSimd for Op<'_> {
            type Output = ();
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _: S) {
                self.0.forward_one_inner(self.1, self.2, self.3);
            }
        }
        pulp::Arch::new().dispatch(Op(self, x, scratch, out));
    }

    #[inline(always)]
    fn forward_one_inner(&self, x: &[f32], scratch: &mut [f32], out: &mut [f32]) {
        let h = self.shape.hidden;
        let (h1, h2) = scratch[..2 * h].split_at_mut(h);
        let (w, b) = self.layer(0);
        dense(w, b, x, h1, true);
        let (w, b) = self.layer(1);
        dense(w, b, h1, h2, true);
        let (w, b) = self.layer(2);
        dense(w, b, h2, out, false);
    }
}

#[inline(always)]
/// `y = W x + b` (optionally ReLU), `W` row-major `y.len() x x.len()`.
fn dense(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32], relu: bool) {
    let n = x.len();
    for (o, yo) in y.iter_mut().enumerate() {
        let v = b[o] + dot(&w[o * n..(o + 1) * n], x);
        *yo = if relu { v.max(0.0) } else { v };
    }
}

#[inline(always)]
/// A dot product with eight independent accumulators, so that the compiler vectorises it.
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    acc.iter().sum::<f32>() + tail
}

/// Adam (Kingma and Ba 2015) over one flat parameter vector, the arithmetic of candle's `AdamW` with
/// weight decay 0: bias-corrected moments, `theta -= lr m_hat / (sqrt(v_hat) + eps)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// Step count `t`.
    pub t: u64,
    /// First moments.
    pub m: Vec<f32>,
    /// Second moments.
    pub v: Vec<f32>,
}

impl Adam {
    const BETA1: f64 = 0.9;
    const BETA2: f64 = 0.999;
    const EPS: f64 = 1e-8;

    /// Zero moments for `len` parameters.
    pub fn new(len: usize) -> Self {
        Self { t: 0, m: vec![0.0; len], v: vec![0.0; len] }
    }

    /// One step on `params` with gradient `grad`.
    #[inline(always)]
    pub fn step(&mut self, lr: f64, params: &mut [f32], grad: &[f32]) {
        self.t += 1;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        let scale_m = (1.0 / (1.0 - Self::BETA1.powi(t))) as f32;
        let scale_v = (1.0 / (1.0 - Self::BETA2.powi(t))) as f32;
        let (b1, b2) = (Self::BETA1 as f32, Self::BETA2 as f32);
        let (c1, c2) = ((1.0 - Self::BETA1) as f32, (1.0 - Self::BETA2) as f32);
        let (lr, eps) = (lr as f32, Self::EPS as f32);
        // Subnormal floats cost about a hundred cycles per operation on x86: a parameter whose gradient
        // stays zero (a dead ReLU unit) would see its moments decay into them and slow every step
        // tenfold. Flushing values below 1e-30 (gradients below 1e-15) to zero keeps every operand and
        // product normal; the change to the update is below 1e-30 relative.
        for (((p, g), m), v) in params.iter_mut().zip(grad).zip(&mut self.m).zip(&mut self.v) {
            let g = if g.abs() < 1e-15 { 0.0 } else { *g };
            let next_m = *m * b1 + g * c1;
            let next_v = *v * b2 + (g * g) * c2;
            *m = if next_m.abs() < 1e-30 { 0.0 } else { next_m };
            *v = if next_v < 1e-30 { 0.0 } else { next_v };
            *p -= (*m * scale_m) / ((*v * scale_v).sqrt() + eps) * lr;
        }
    }
}

/// `y (rows x o) = x (rows x i) W^T` with `W` row-major `o x i`.
#[inline(always)]
fn mm_forward(x: &[f32], w: &[f32], y: &mut [f32], rows: usize, i: usize, o: usize) {
    let lhs = MatRef::from_row_major_slice(x, rows, i);
    let rhs = MatRef::from_row_major_slice(w, o, i).transpose();
    matmul(MatMut::from_row_major_slice_mut(y, rows, o), Accum::Replace, lhs, rhs, 1.0f32, Par::Seq);
}

/// `dW (o x i) = dy^T (o x rows) x (rows x i)`.
#[inline(always)]
fn mm_weight_grad(dy: &[f32], x: &[f32], dw: &mut [f32], rows: usize, i: usize, o: usize) {
    let lhs = MatRef::from_row_major_slice(dy, rows, o).transpose();
    let rhs = MatRef::from_row_major_slice(x, rows, i);
    matmul(MatMut::from_row_major_slice_mut(dw, o, i), Accum::Replace, lhs, rhs, 1.0f32, Par::Seq);
}

/// `dx (rows x i) = dy (rows x o) W (o x i)`.
#[inline(always)]
fn mm_input_grad(dy: &[f32], w: &[f32], dx: &mut [f32], rows: usize, i: usize, o: usize) {
    let lhs = MatRef::from_row_major_slice(dy, rows, o);
    let rhs = MatRef::from_row_major_slice(w, o, i);
    matmul(MatMut::from_row_major_slice_mut(dx, rows, i), Accum::Replace, lhs, rhs, 1.0f32, Par::Seq);
}

/// The activations of one perceptron over a batch, kept for its backward pass, and the gradient buffers.
#[derive(Debug, Clone)]
pub struct MlpWork {
    shape: MlpShape,
    rows: usize,
    /// Input, `rows x input`.
    pub x: Vec<f32>,
    /// Hidden activations after ReLU.
    h1: Vec<f32>,
    h2: Vec<f32>,
    /// Output, `rows x output`.
    pub y: Vec<f32>,
    /// Gradient scratch: `d h2`, `d h1`.
    dh2: Vec<f32>,
    dh1: Vec<f32>,
    /// Input gradient, `rows x input`.
    pub dx: Vec<f32>,
    /// Parameter gradient, the layout of [`Mlp::params`].
    pub grad: Vec<f32>,
}

impl MlpWork {
    /// Buffers for batches of `rows` through a perceptron of `shape`.
    pub fn new(shape: MlpShape, rows: usize) -> Self {
        let h = shape.hidden;
        Self {
            shape,
            rows,
            x: vec![0.0; rows * shape.input],
            h1: vec![0.0; rows * h],
            h2: vec![0.0; rows * h],
            y: vec![0.0; rows * shape.output],
            dh2: vec![0.0; rows * h],
            dh1: vec![0.0; rows * h],
            dx: vec![0.0; rows * shape.input],
            grad: vec![0.0; shape.len()],
        }
    }

    /// Forward pass of `net` over `self.x`.
    #[inline(always)]
    pub fn forward(&mut self, net: &Mlp) {
        let (r, s) = (self.rows, self.shape);
        let (w, b) = net.layer(0);
        mm_forward(&self.x, w, &mut self.h1, r, s.input, s.hidden);
        add_bias(&mut self.h1, b, true);
        let (w, b) = net.layer(1);
        mm_forward(&self.h1, w, &mut self.h2, r, s.hidden, s.hidden);
        add_bias(&mut self.h2, b, true);
        let (w, b) = net.layer(2);
        mm_forward(&self.h2, w, &mut self.y, r, s.hidden, s.output);
        add_bias(&mut self.y, b, false);
    }

    /// Backward pass from `dy` (`rows x output`, the loss gradient of the output). Writes the parameter
    /// gradient when `param_grad`, the input gradient into `self.dx` when `input_grad`.
    #[inline(always)]
    pub fn backward(&mut self, net: &Mlp, dy: &[f32], param_grad: bool, input_grad: bool) {
        let (r, s) = (self.rows, self.shape);
        let h = s.hidden;
        let offsets = [s.offsets(0), s.offsets(1), s.offsets(2)];
        if param_grad {
            let (w, b) = offsets[2];
            mm_weight_grad(dy, &self.h2, &mut self.grad[w..b], r, h, s.output);
            column_sums(dy, &mut self.grad[b..b + s.output]);
        }
        mm_input_grad(dy, net.layer(2).0, &mut self.dh2, r, h, s.output);
        relu_mask(&mut self.dh2, &self.h2);
        if param_grad {
            let (w, b) = offsets[1];
            mm_weight_grad(&self.dh2, &self.h1, &mut self.grad[w..b], r, h, h);
            column_sums(&self.dh2, &mut self.grad[b..b + h]);
        }
        mm_input_grad(&self.dh2, net.layer(1).0, &mut self.dh1, r, h, h);
        relu_mask(&mut self.dh1, &self.h1);
        if param_grad {
            let (w, b) = offsets[0];
            mm_weight_grad(&self.dh1, &self.x, &mut self.grad[w..b], r, s.input, h);
            column_sums(&self.dh1, &mut self.grad[b..b + h]);
        }
        if input_grad {
            mm_input_grad(&self.dh1, net.layer(0).0, &mut self.dx, r, s.input, h);
        }
    }
}

/// Adds the bias to every row, optionally followed by ReLU.
#[inline(always)]
fn add_bias(y: &mut [f32], b: &[f32], relu: bool) {
    for row in y.chunks_exact_mut(b.len()) {
        for (v, bias) in row.iter_mut().zip(b) {
            let z = *v + bias;
            *v = if relu { z.max(0.0) } else { z };
        }
    }
}

/// Zeroes the gradient where the ReLU was inactive.
#[inline(always)]
fn relu_mask(d: &mut [f32], activation: &[f32]) {
    for (g, a) in d.iter_mut().zip(activation) {
        // A select, not a conditional store, so that it vectorises.
        *g = if *a > 0.0 { *g } else { 0.0 };
    }
}

/// Sums the rows of `d` (`rows x out.len()`) into `out`.
#[inline(always)]
fn column_sums(d: &[f32], out: &mut [f32]) {
    out.fill(0.0);
    for row in d.chunks_exact(out.len()) {
        for (o, v) in out.iter_mut().zip(row) {
            *o += v;
        }
    }
}

/// The mean squared error between `tanh(mean)` of `net` and `labels` over the rows of `x`, and its
/// gradient with respect to the parameters (the layout of [`Mlp::params`]): the loss the student
/// is fitted with. Allocates (tests and tools; the fit reuses its buffers).
pub fn imitation_loss(net: &Mlp, x: &[f32], labels: &[f32]) -> (f32, Vec<f32>) {
    let shape = net.shape();
    let rows = x.len() / shape.input;
    let mut work = MlpWork::new(shape, rows);
    let mut dy = vec![0.0; rows * shape.output];
    let loss = fit_gradient(net, &mut work, x, labels, &mut dy);
    (loss, work.grad)
}

/// Forward and backward pass of the imitation loss over one minibatch `x` (rows of `work`); the
/// gradient is left in `work.grad`. Also the guidance term of [`crate::Sac::update_guided`].
pub fn fit_gradient(net: &Mlp, work: &mut MlpWork, x: &[f32], labels: &[f32], dy: &mut [f32]) -> f32 {
    let shape = net.shape();
    let act = shape.output / 2;
    let rows = x.len() / shape.input;
    work.x.copy_from_slice(x);
    work.forward(net);
    let norm = 1.0 / (rows * act) as f32;
    let mut loss = 0.0f32;
    for ((y, d), l) in
        work.y.chunks_exact(shape.output).zip(dy.chunks_exact_mut(shape.output)).zip(labels.chunks_exact(act))
    {
        for j in 0..act {
            let t = y[j].tanh();
            let e = t - l[j];
            loss += e * e * norm;
            d[j] = 2.0 * e * (1.0 - t * t) * norm;
        }
        d[act..].fill(0.0);
    }
    work.backward(net, dy, true, false);
    loss
}
