//! A multilayer perceptron with two hidden ReLU layers, stored as one flat `f32` parameter vector, and
//! its allocation-free single-input forward pass (the deployment path; no tensor library).
//!
//! Layout, PyTorch's and candle's `Linear`: for each layer the weight `W` (`out x in`, row-major), then
//! the bias `b` (`out`); `y = W x + b`. The three layers follow one another in [`Mlp::params`].

use rand::{Rng, RngExt};

use crate::error::{Error, Result};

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
