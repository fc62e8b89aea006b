//! Single-sample network kernels: free functions over slices, written over explicit vectors
//! ([`Simd`]) and compiled per [`Isa`] by [`multiversion!`](crate::multiversion).
//!
//! A row's dot product always has the same structure (one skeleton, `dot_row`): four vector
//! accumulators over the row in order, a zero-padded tail, then a fixed reduction. Every forward pass — the eval-side
//! [`super::PolicyEval`], the learner's fused passes, one column or two — therefore gives the same
//! bits for the same weights and input on the same ISA.

use super::arch::{Activation, LEAKY_RELU_SLOPE};
use super::simd::{Isa, Simd};
use crate::multiversion;

/// Work done on each weight vector just before the forward pass reads it: the learner folds its
/// pending optimizer step in here, so the weights are read and written once for both (docs/algorithms/obgd.md,
/// "How the code computes it"). Element-wise: the result for an element never depends on its neighbours.
pub trait RowApply {
    /// Whether rows are modified at all ([`NoApply`] is not, and its forward pass stores nothing).
    const ACTIVE: bool;
    /// The new value of the weight vector at row `row`, columns `j..j+S::LANES` (a tail vector is
    /// zero-padded), given its current value `w`.
    fn apply<S: Simd>(&mut self, row: usize, j: usize, w: S::V) -> S::V;
}

/// The identity [`RowApply`]: a plain forward pass.
pub struct NoApply;

impl RowApply for NoApply {
    const ACTIVE: bool = false;
    #[inline(always)]
    fn apply<S: Simd>(&mut self, _row: usize, _j: usize, w: S::V) -> S::V {
        w
    }
}

/// Where the dot-product skeleton gets a row's weight vectors from.
trait RowSource {
    fn len(&self) -> usize;
    /// The weight vector at `j` (zero-padded at the tail).
    fn vec<S: Simd>(&mut self, j: usize) -> S::V;
}

/// A read-only row.
struct ReadRow<'a>(&'a [f32]);

impl RowSource for ReadRow<'_> {
    #[inline(always)]
    fn len(&self) -> usize {
        self.0.len()
    }
    #[inline(always)]
    fn vec<S: Simd>(&mut self, j: usize) -> S::V {
        if j + S::LANES <= self.0.len() { S::load(&self.0[j..]) } else { S::load_partial(&self.0[j..]) }
    }
}

/// A row updated by a [`RowApply`] as it is read.
struct ApplyRow<'a, A> {
    w: &'a mut [f32],
    row: usize,
    apply: &'a mut A,
}

impl<A: RowApply> RowSource for ApplyRow<'_, A> {
    #[inline(always)]
    fn len(&self) -> usize {
        self.w.len()
    }
    #[inline(always)]
    fn vec<S: Simd>(&mut self, j: usize) -> S::V {
        let full = j + S::LANES <= self.w.len();
        let v = if full { S::load(&self.w[j..]) } else { S::load_partial(&self.w[j..]) };
        if !A::ACTIVE {
            return v;
        }
        let v = self.apply.apply::<S>(self.row, j, v);
        if full {
            S::store(v, &mut self.w[j..])
        } else {
            S::store_partial(v, &mut self.w[j..])
        }
        v
    }
}

/// The one dot-product skeleton: four vector accumulators over the row in order, the rest cycling
/// through them, a zero-padded tail, then a fixed reduction.
#[inline(always)]
fn dot_row<S: Simd, R: RowSource, const K: usize>(mut w: R, xs: &[&[f32]; K]) -> [f32; K] {
    let n = w.len();
    let l = S::LANES;
    let z = S::splat(0.0);
    let mut acc = [[z; 4]; K];
    let mut j = 0;
    while j + 4 * l <= n {
        let w0 = w.vec::<S>(j);
        let w1 = w.vec::<S>(j + l);
        let w2 = w.vec::<S>(j + 2 * l);
        let w3 = w.vec::<S>(j + 3 * l);
        for k in 0..K {
            let x = xs[k];
            acc[k][0] = S::fma(w0, S::load(&x[j..]), acc[k][0]);
            acc[k][1] = S::fma(w1, S::load(&x[j + l..]), acc[k][1]);
            acc[k][2] = S::fma(w2, S::load(&x[j + 2 * l..]), acc[k][2]);
            acc[k][3] = S::fma(w3, S::load(&x[j + 3 * l..]), acc[k][3]);
        }
        j += 4 * l;
    }
    let mut a = 0;
    while j < n {
        let wv = w.vec::<S>(j);
        for k in 0..K {
            let x = if j + l <= n { S::load(&xs[k][j..]) } else { S::load_partial(&xs[k][j..n]) };
            acc[k][a] = S::fma(wv, x, acc[k][a]);
        }
        a += 1;
        j += l;
    }
    let mut out = [0.0f32; K];
    for k in 0..K {
        out[k] = S::reduce(S::add(S::add(acc[k][0], acc[k][1]), S::add(acc[k][2], acc[k][3])));
    }
    out
}

fn check_shapes<const K: usize>(w: usize, xs: &[&[f32]; K], b: usize, ys: &[&mut [f32]; K]) -> usize {
    let n = xs[0].len();
    assert_eq!(w, b * n, "weight is not rows × fan_in");
    for k in 0..K {
        assert!(xs[k].len() == n && ys[k].len() == b, "matvec: input/output length");
    }
    n
}

#[inline(always)]
fn matvec_impl<S: Simd, const K: usize>(w: &[f32], xs: [&[f32]; K], b: &[f32], ys: [&mut [f32]; K]) {
    let n = check_shapes(w.len(), &xs, b.len(), &ys);
    for i in 0..b.len() {
        let d = dot_row::<S, _, K>(ReadRow(&w[i * n..(i + 1) * n]), &xs);
        for k in 0..K {
            ys[k][i] = d[k] + b[i];
        }
    }
}

#[inline(always)]
fn matvec_apply_impl<S: Simd, A: RowApply, const K: usize>(
    w: &mut [f32],
    apply: &mut A,
    xs: [&[f32]; K],
    b: &[f32],
    ys: [&mut [f32]; K],
) {
    let n = check_shapes(w.len(), &xs, b.len(), &ys);
    for i in 0..b.len() {
        let d = dot_row::<S, _, K>(ApplyRow { w: &mut w[i * n..(i + 1) * n], row: i, apply }, &xs);
        for k in 0..K {
            ys[k][i] = d[k] + b[i];
        }
    }
}

#[inline(always)]
fn axpy_k_impl<S: Simd, const K: usize>(y: &mut [f32], a: [f32; K], xs: [&[f32]; K]) {
    let (n, l) = (y.len(), S::LANES);
    for x in &xs {
        assert_eq!(x.len(), n, "axpy_k: lengths");
    }
    let av: [S::V; K] = core::array::from_fn(|k| S::splat(a[k]));
    let mut j = 0;
    while j + l <= n {
        let mut acc = S::load(&y[j..]);
        for k in 0..K {
            acc = S::fma(av[k], S::load(&xs[k][j..]), acc);
        }
        S::store(acc, &mut y[j..]);
        j += l;
    }
    if j < n {
        let mut acc = S::load_partial(&y[j..]);
        for k in 0..K {
            acc = S::fma(av[k], S::load_partial(&xs[k][j..]), acc);
        }
        S::store_partial(acc, &mut y[j..]);
    }
}

multiversion!(
    /// `y += a[0]·xs[0] + a[1]·xs[1] + …`, one multiply-add per term in order `k = 0, 1, …`, the same
    /// bits for an element wherever it sits in the slice.
    pub fn axpy_k[const K: usize](y: &mut [f32], a: [f32; K], xs: [&[f32]; K]) -> () = axpy_k_impl[K]
);

multiversion!(
    /// `ys[k] = W·xs[k] + b` for a row-major `W` (`b.len()` rows × `xs[k].len()` columns).
    pub fn matvec[const K: usize](w: &[f32], xs: [&[f32]; K], b: &[f32], ys: [&mut [f32]; K]) -> ()
        = matvec_impl[K]
);

multiversion!(
    /// Like [`matvec`], but each weight vector is first updated in place by `apply` (one pass over `W`
    /// for both); the products are those of [`matvec`] on the updated weights, bit for bit.
    pub fn matvec_apply[A: RowApply, const K: usize](
        w: &mut [f32], apply: &mut A, xs: [&[f32]; K], b: &[f32], ys: [&mut [f32]; K]
    ) -> () = matvec_apply_impl[A, K]
);

/// Largest |x| for which the rational approximation is evaluated; it reaches ±1 there.
const TANH_CLAMP: f32 = 7.905_311;

/// tanh by the [13/6] rational minimax approximation Eigen uses for `float` (max abs error ≈ 3e-7).
#[inline(always)]
fn tanh_v<S: Simd>(x: S::V) -> S::V {
    // x second: min/max return their second operand when one is NaN (x86 semantics, which
    // `Portable` copies), so NaN passes through as in torch.tanh and the divergence guard sees it.
    let c = S::min(S::splat(TANH_CLAMP), S::max(S::splat(-TANH_CLAMP), x));
    let x2 = S::mul(c, c);
    let k = S::splat;
    let mut p = S::fma(x2, k(-2.760_768_5e-16), k(2.000_188e-13));
    p = S::fma(x2, p, k(-8.604_672e-11));
    p = S::fma(x2, p, k(5.122_297e-8));
    p = S::fma(x2, p, k(1.485_722_4e-5));
    p = S::fma(x2, p, k(6.372_619_3e-4));
    p = S::fma(x2, p, k(4.893_524_6e-3));
    let mut q = S::fma(x2, k(1.198_258_4e-6), k(1.185_347_1e-4));
    q = S::fma(x2, q, k(2.268_434_6e-3));
    q = S::fma(x2, q, k(4.893_525e-3));
    S::div(S::mul(c, p), q)
}

#[inline(always)]
fn tanh_impl<S: Simd>(x: &mut [f32]) {
    let l = S::LANES;
    let mut j = 0;
    while j + l <= x.len() {
        let v = tanh_v::<S>(S::load(&x[j..]));
        S::store(v, &mut x[j..]);
        j += l;
    }
    if j < x.len() {
        let v = tanh_v::<S>(S::load_partial(&x[j..]));
        S::store_partial(v, &mut x[j..]);
    }
}

multiversion!(
    /// `x ← tanh(x)` element-wise (Eigen's rational approximation, |error| < 4e-7).
    pub fn tanh_inplace[](x: &mut [f32]) -> () = tanh_impl[]
);

/// `x ← leaky_relu(x)` element-wise as PyTorch computes it (docs/algorithms/stream-ac.md (S11)):
/// `x` where `x > 0`, else `0.01·x` (NaN stays NaN). One multiply, so every ISA gives the same bits.
pub fn leaky_relu_inplace(x: &mut [f32]) {
    for v in x.iter_mut() {
        // NaN fails the test and stays NaN, as in PyTorch.
        if *v <= 0.0 {
            *v *= LEAKY_RELU_SLOPE;
        }
    }
}

/// `x ← f(x)` for the hidden activation `f` (docs/algorithms/stream-ac.md (S1), (S11)).
pub fn activation_inplace(isa: Isa, f: Activation, x: &mut [f32]) {
    match f {
        Activation::Tanh => tanh_inplace(isa, x),
        Activation::LeakyRelu => leaky_relu_inplace(x),
    }
}

/// `gy = gh·f′` given the activation's output `h` (docs/algorithms/stream-ac.md (S11)): tanh's
/// `1 − h²`; leaky ReLU's `1` where `h > 0`, else the slope (`h > 0` exactly where its input is, and
/// PyTorch's backward takes the slope at 0).
pub fn activation_backward(f: Activation, gh: &[f32], h: &[f32], gy: &mut [f32]) {
    match f {
        Activation::Tanh => tanh_backward(gh, h, gy),
        Activation::LeakyRelu => {
            for i in 0..gh.len() {
                gy[i] = if h[i] > 0.0 { gh[i] } else { gh[i] * LEAKY_RELU_SLOPE };
            }
        }
    }
}

/// LayerNorm's normalisation (docs/algorithms/layernorm.md (L1)): `n = (a − mean)/sqrt(var + eps)`
/// into `normed`, biased variance, moments accumulated in f64. Returns `1/sqrt(var + eps)`.
fn normalize(a: &[f32], normed: &mut [f32], eps: f32) -> f32 {
    let h = a.len() as f64;
    let mean = a.iter().map(|&v| v as f64).sum::<f64>() / h;
    let var = a.iter().map(|&v| (v as f64 - mean) * (v as f64 - mean)).sum::<f64>() / h;
    let rstd = 1.0 / (var + eps as f64).sqrt();
    for (n, &v) in normed.iter_mut().zip(a.iter()) {
        *n = ((v as f64 - mean) * rstd) as f32;
    }
    rstd as f32
}

/// Back through [`normalize`] given the gradient `gn(i)` at its output `n` (docs/algorithms/layernorm.md
/// (L4)): `ga = rstd·(gn − mean(gn) − n·mean(gn·n))`.
fn normalize_backward(gn: impl Fn(usize) -> f32, normed: &[f32], rstd: f32, ga: &mut [f32]) {
    let h = normed.len() as f64;
    let (mut s1, mut s2) = (0.0f64, 0.0f64);
    for (i, &n) in normed.iter().enumerate() {
        let g = gn(i) as f64;
        s1 += g;
        s2 += g * n as f64;
    }
    let (m1, m2) = ((s1 / h) as f32, (s2 / h) as f32);
    for (i, (g, &n)) in ga.iter_mut().zip(normed.iter()).enumerate() {
        *g = rstd * (gn(i) - m1 - n * m2);
    }
}

/// LayerNorm without gain and shift in place (`F.layer_norm(x, x.size())`, docs/algorithms/stream-ac.md
/// (S12)): `n` replaces `a` and goes to `normed` too. Returns `1/sqrt(var + eps)`.
pub fn layer_norm_plain_forward(a: &mut [f32], normed: &mut [f32], eps: f32) -> f32 {
    let rstd = normalize(a, normed, eps);
    a.copy_from_slice(normed);
    rstd
}

/// Backward of [`layer_norm_plain_forward`] (docs/algorithms/stream-ac.md (S12)): (L4) with `γ = 1`.
pub fn layer_norm_plain_backward(gy: &[f32], normed: &[f32], rstd: f32, ga: &mut [f32]) {
    normalize_backward(|i| gy[i], normed, rstd, ga);
}

/// LayerNorm forward in place (PyTorch `nn.LayerNorm(H)`: biased variance, eps inside the sqrt,
/// affine; docs/algorithms/layernorm.md (L1), (L2)): `n = (a − mean)/sqrt(var + eps)` goes to `normed`,
/// `y = n·γ + β` replaces `a`. Returns `1/sqrt(var + eps)`.
pub fn layer_norm_forward(a: &mut [f32], gamma: &[f32], beta: &[f32], normed: &mut [f32], eps: f32) -> f32 {
    let rstd = normalize(a, normed, eps);
    for i in 0..a.len() {
        a[i] = normed[i] * gamma[i] + beta[i];
    }
    rstd
}

/// LayerNorm backward to its input (docs/algorithms/layernorm.md (L3), (L4)): with `gn = gy·γ`,
/// `ga = rstd·(gn − mean(gn) − n·mean(gn·n))`. (The affine gradients are `gy·n` and `gy`.)
pub fn layer_norm_backward(gy: &[f32], normed: &[f32], gamma: &[f32], rstd: f32, ga: &mut [f32]) {
    normalize_backward(|i| gy[i] * gamma[i], normed, rstd, ga);
}

/// `gy = gh·(1 − h²)`: back through tanh given its output `h`.
pub fn tanh_backward(gh: &[f32], h: &[f32], gy: &mut [f32]) {
    for i in 0..gh.len() {
        gy[i] = gh[i] * (1.0 - h[i] * h[i]);
    }
}

/// All ISAs this CPU can run, portable first (for tests and benchmarks that compare them).
pub fn supported_isas() -> Vec<Isa> {
    [Isa::Portable, Isa::Avx2, Isa::Avx512].into_iter().filter(|i| i.is_supported()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tanh_matches_libm() {
        for isa in supported_isas() {
            let mut xs: Vec<f32> = (-20000..=20000).map(|i| i as f32 * 5e-4).collect();
            xs.extend([1e-5, -3e-4, 9.0, -12.0, 40.0]);
            let mut y = xs.clone();
            tanh_inplace(isa, &mut y);
            for (x, y) in xs.iter().zip(&y) {
                let e = ((*x as f64).tanh() - *y as f64).abs();
                assert!(e < 4e-7, "{isa:?}: tanh({x}) = {y}, err {e}");
            }
            // NaN stays NaN (a diverged weight must reach the outputs, where the guard sees it).
            let mut y = vec![0.5, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1.0, f32::NAN, 0.0, 2.0, f32::NAN];
            tanh_inplace(isa, &mut y);
            assert!(y[1].is_nan() && y[5].is_nan() && y[8].is_nan(), "{isa:?}: {y:?}");
            assert!(y[2] > 0.9999 && y[3] < -0.9999, "{isa:?}: {y:?}");
        }
    }

    #[test]
    fn matvec_two_columns_equal_one_column_and_naive() {
        for (rows, n) in [(37, 259), (5, 35), (3, 256), (2, 7)] {
            let w: Vec<f32> = (0..rows * n).map(|i| ((i * 7919 % 1000) as f32 - 500.0) * 1e-3).collect();
            let b: Vec<f32> = (0..rows).map(|i| i as f32 * 0.01).collect();
            let x1: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
            let x2: Vec<f32> = (0..n).map(|i| (i as f32 * 0.11).cos()).collect();
            for isa in supported_isas() {
                let (mut y1, mut y2, mut z1) = (vec![0.0; rows], vec![0.0; rows], vec![0.0; rows]);
                matvec(isa, &w, [&x1, &x2], &b, [&mut y1, &mut y2]);
                matvec(isa, &w, [&x1], &b, [&mut z1]);
                assert_eq!(y1, z1, "{isa:?}: two-column pass must equal the one-column pass bit for bit");
                let mut wa = w.clone();
                let mut a1 = vec![0.0; rows];
                matvec_apply(isa, &mut wa, &mut NoApply, [&x1], &b, [&mut a1]);
                assert_eq!(a1, z1);
                for i in 0..rows {
                    let naive: f64 = (0..n).map(|j| w[i * n + j] as f64 * x2[j] as f64).sum::<f64>() + b[i] as f64;
                    assert!((naive - y2[i] as f64).abs() < 1e-4, "{isa:?} row {i}");
                }
            }
        }
    }

    #[test]
    fn leaky_relu_is_pytorchs() {
        let mut x = vec![2.0, -3.0, 0.0, -0.0, 1e-3, -1e-3, f32::NAN, f32::NEG_INFINITY];
        leaky_relu_inplace(&mut x);
        assert_eq!(&x[..6], &[2.0, -3.0 * 0.01, 0.0, 0.0, 1e-3, -1e-3 * 0.01]);
        assert!(x[6].is_nan() && x[7] == f32::NEG_INFINITY, "{x:?}");
        let (h, gh) = ([2.0, -3.0 * 0.01, 0.0], [1.0, 1.0, 2.0]);
        let mut gy = [0.0; 3];
        activation_backward(Activation::LeakyRelu, &gh, &h, &mut gy);
        assert_eq!(gy, [1.0, 0.01, 2.0 * 0.01]);
    }

    #[test]
    fn plain_layer_norm_is_affine_with_unit_gain() {
        let h = 13;
        let a0: Vec<f32> = (0..h).map(|i| (i as f32 * 0.9).cos() * 3.0 - 0.2).collect();
        let gy: Vec<f32> = (0..h).map(|i| (i as f32 * 0.4).sin()).collect();
        let (ones, zeros) = (vec![1.0; h], vec![0.0; h]);
        let (mut a, mut b) = (a0.clone(), a0.clone());
        let (mut na, mut nb) = (vec![0.0; h], vec![0.0; h]);
        let ra = layer_norm_forward(&mut a, &ones, &zeros, &mut na, 1e-5);
        let rb = layer_norm_plain_forward(&mut b, &mut nb, 1e-5);
        assert_eq!((a.clone(), na.clone(), ra), (b.clone(), nb.clone(), rb));
        let (mut ga, mut gb) = (vec![0.0; h], vec![0.0; h]);
        layer_norm_backward(&gy, &na, &ones, ra, &mut ga);
        layer_norm_plain_backward(&gy, &nb, rb, &mut gb);
        assert_eq!(ga, gb);
    }

    #[test]
    fn layer_norm_backward_matches_finite_differences() {
        let h = 16;
        let a0: Vec<f32> = (0..h).map(|i| (i as f32 * 1.3).sin() * 2.0 + 0.3).collect();
        let gamma: Vec<f32> = (0..h).map(|i| 1.0 + 0.1 * i as f32).collect();
        let beta: Vec<f32> = (0..h).map(|i| -0.05 * i as f32).collect();
        let gy: Vec<f32> = (0..h).map(|i| (i as f32 * 0.7).cos()).collect();
        let loss = |a: &[f32]| -> f64 {
            let mut a = a.to_vec();
            let mut n = vec![0.0; h];
            layer_norm_forward(&mut a, &gamma, &beta, &mut n, 1e-5);
            a.iter().zip(&gy).map(|(y, g)| *y as f64 * *g as f64).sum()
        };
        let mut a = a0.clone();
        let mut n = vec![0.0; h];
        let rstd = layer_norm_forward(&mut a, &gamma, &beta, &mut n, 1e-5);
        let mut ga = vec![0.0; h];
        layer_norm_backward(&gy, &n, &gamma, rstd, &mut ga);
        for i in 0..h {
            let (mut p, mut m) = (a0.clone(), a0.clone());
            p[i] += 1e-2;
            m[i] -= 1e-2;
            let fd = (loss(&p) - loss(&m)) / 2e-2;
            assert!((fd - ga[i] as f64).abs() < 2e-3, "ga[{i}] = {} vs fd {fd}", ga[i]);
        }
    }
}
