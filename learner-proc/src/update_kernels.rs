//! The learner's fused hot loops: free functions over slices, written over explicit vectors
//! ([`Simd`]) and compiled per [`Isa`](nn::Isa) by [`multiversion!`].
//!
//! One stream step touches each network's weights in two passes (docs/architecture.md, "Kernels":
//! single passes over memory):
//! * **pass A** (forward, [`nn::mlp::forward_k`]): the previous step's deferred update is
//!   applied to a weight row ([`ObGdRows`], [`AdaptiveRows`], [`AdamRows`]) right before the row's dot
//!   products read it;
//! * **pass B** (backward): the gradient row `ga_i·x` is folded straight into the eligibility trace (and
//!   AdaptiveObGD's second moment), the step-size norm is accumulated, and `Wᵀga` for the layer below
//!   is formed from the same rows ([`trace_rows_obgd`], [`trace_rows_adaptive`]). The gradient itself is
//!   never stored.
//!
//! Element-wise results never depend on where an element sits (a tail is a zero-padded vector), so
//! applying a deferred update row by row, tensor by tensor or in one flush gives the same bits.

use nn::kernels::RowApply;
use nn::multiversion;
use nn::simd::Simd;

/// Rows between two reductions of the vector norm accumulators into the f64 total.
const ROWS_PER_REDUCE: usize = 8;

/// Load `s[j..j+LANES]`, or the zero-padded rest if shorter.
#[inline(always)]
fn ld<S: Simd>(s: &[f32], j: usize) -> S::V {
    if j + S::LANES <= s.len() { S::load(&s[j..]) } else { S::load_partial(&s[j..]) }
}

/// Store into `s[j..j+LANES]`, or only the rest if shorter.
#[inline(always)]
fn st<S: Simd>(v: S::V, s: &mut [f32], j: usize) {
    if j + S::LANES <= s.len() { S::store(v, &mut s[j..]) } else { S::store_partial(v, &mut s[j..]) }
}

// ------------------------------------------------------------------------------------------------
// ObGD (docs/algorithms/obgd.md (O1)–(O5)): z ← γλ·z + g, Σ|z|; deferred w ← w + c·z (c = α_eff·δ), z ← 0 on reset.
// ------------------------------------------------------------------------------------------------

/// Load at `j`: a whole vector if `FULL`, else the zero-padded rest.
#[inline(always)]
fn ldc<S: Simd, const FULL: bool>(s: &[f32], j: usize) -> S::V {
    if FULL { S::load(&s[j..]) } else { S::load_partial(&s[j..]) }
}

/// Store at `j`: a whole vector if `FULL`, else only the rest.
#[inline(always)]
fn stc<S: Simd, const FULL: bool>(v: S::V, s: &mut [f32], j: usize) {
    if FULL { S::store(v, &mut s[j..]) } else { S::store_partial(v, &mut s[j..]) }
}

/// One vector column `j` of a four-row block of the ObGD pass B.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn block4_obgd<S: Simd, const FULL: bool, const GX: bool>(
    z: &mut [&mut [f32]; 4],
    w: &[&[f32]; 4],
    g: &[S::V; 4],
    x: &[f32],
    gx: &mut [f32],
    j: usize,
    decay_v: S::V,
    acc: &mut S::V,
) {
    let xv = ldc::<S, FULL>(x, j);
    let z0 = S::fma(decay_v, ldc::<S, FULL>(z[0], j), S::mul(g[0], xv));
    let z1 = S::fma(decay_v, ldc::<S, FULL>(z[1], j), S::mul(g[1], xv));
    let z2 = S::fma(decay_v, ldc::<S, FULL>(z[2], j), S::mul(g[2], xv));
    let z3 = S::fma(decay_v, ldc::<S, FULL>(z[3], j), S::mul(g[3], xv));
    stc::<S, FULL>(z0, z[0], j);
    stc::<S, FULL>(z1, z[1], j);
    stc::<S, FULL>(z2, z[2], j);
    stc::<S, FULL>(z3, z[3], j);
    *acc = S::add(*acc, S::add(S::add(S::abs(z0), S::abs(z1)), S::add(S::abs(z2), S::abs(z3))));
    if GX {
        let mut t = ldc::<S, FULL>(gx, j);
        t = S::fma(g[0], ldc::<S, FULL>(w[0], j), t);
        t = S::fma(g[1], ldc::<S, FULL>(w[1], j), t);
        t = S::fma(g[2], ldc::<S, FULL>(w[2], j), t);
        t = S::fma(g[3], ldc::<S, FULL>(w[3], j), t);
        stc::<S, FULL>(t, gx, j);
    }
}

/// Split `v[i*n .. (i+4)*n]` into its four rows.
#[inline(always)]
fn rows4(v: &mut [f32], i: usize, n: usize) -> [&mut [f32]; 4] {
    let (r0, rest) = v[i * n..(i + 4) * n].split_at_mut(n);
    let (r1, rest) = rest.split_at_mut(n);
    let (r2, r3) = rest.split_at_mut(n);
    [r0, r1, r2, r3]
}

#[inline(always)]
fn trace_rows_obgd_gx<S: Simd, const GX: bool>(
    w: &[f32],
    z: &mut [f32],
    ga: &[f32],
    x: &[f32],
    trace_decay: f32,
    gx: &mut [f32],
) -> f64 {
    let n = x.len();
    let rows = ga.len();
    let decay_v = S::splat(trace_decay);
    let zero = S::splat(0.0);
    let mut total = 0.0f64;
    let mut acc = zero;
    let mut i = 0;
    // Four rows at a time, so that x and Wᵀga are loaded and stored once per four rows.
    while i + 4 <= rows {
        let mut zr = rows4(z, i, n);
        let wr: [&[f32]; 4] = [&w[i * n..], &w[(i + 1) * n..], &w[(i + 2) * n..], &w[(i + 3) * n..]];
        let wr = wr.map(|r| &r[..n]);
        let g = [S::splat(ga[i]), S::splat(ga[i + 1]), S::splat(ga[i + 2]), S::splat(ga[i + 3])];
        let mut j = 0;
        while j + S::LANES <= n {
            block4_obgd::<S, true, GX>(&mut zr, &wr, &g, x, gx, j, decay_v, &mut acc);
            j += S::LANES;
        }
        if j < n {
            block4_obgd::<S, false, GX>(&mut zr, &wr, &g, x, gx, j, decay_v, &mut acc);
        }
        i += 4;
        if i % ROWS_PER_REDUCE == 0 {
            total += S::reduce(acc) as f64;
            acc = zero;
        }
    }
    while i < rows {
        let (zr, wr) = (&mut z[i * n..(i + 1) * n], &w[i * n..(i + 1) * n]);
        let gv = S::splat(ga[i]);
        let mut j = 0;
        while j < n {
            let zn = S::fma(decay_v, ld::<S>(zr, j), S::mul(gv, ld::<S>(x, j)));
            st::<S>(zn, zr, j);
            acc = S::add(acc, S::abs(zn));
            if GX {
                let t = S::fma(gv, ld::<S>(wr, j), ld::<S>(gx, j));
                st::<S>(t, gx, j);
            }
            j += S::LANES;
        }
        i += 1;
    }
    total + S::reduce(acc) as f64
}

#[inline(always)]
fn trace_rows_obgd_impl<S: Simd>(
    w: &[f32],
    z: &mut [f32],
    ga: &[f32],
    x: &[f32],
    trace_decay: f32,
    gx: &mut [f32],
) -> f64 {
    let n = x.len();
    let with_gx = !gx.is_empty();
    assert!(w.len() == ga.len() * n && z.len() == w.len() && (!with_gx || gx.len() == n), "trace_rows: shapes");
    gx.fill(0.0);
    if with_gx {
        trace_rows_obgd_gx::<S, true>(w, z, ga, x, trace_decay, gx)
    } else {
        trace_rows_obgd_gx::<S, false>(w, z, ga, x, trace_decay, gx)
    }
}

multiversion!(
    /// Pass B of one linear layer for ObGD: `z[i,:] ← γλ·z[i,:] + ga_i·x` (the gradient row is never
    /// stored), returns `Σ|z|` over the layer's weight; if `gx` is not empty it receives `Wᵀga`.
    pub fn trace_rows_obgd[](w: &[f32], z: &mut [f32], ga: &[f32], x: &[f32], trace_decay: f32, gx: &mut [f32]) -> f64
        = trace_rows_obgd_impl[]
);

#[inline(always)]
fn trace_vec_obgd_impl<S: Simd>(z: &mut [f32], g: &[f32], trace_decay: f32) -> f64 {
    assert_eq!(z.len(), g.len());
    let decay_v = S::splat(trace_decay);
    let mut acc = S::splat(0.0);
    let mut j = 0;
    while j < g.len() {
        let zn = S::fma(decay_v, ld::<S>(z, j), ld::<S>(g, j));
        st::<S>(zn, z, j);
        acc = S::add(acc, S::abs(zn));
        j += S::LANES;
    }
    S::reduce(acc) as f64
}

multiversion!(
    /// ObGD trace of a vector tensor (bias, LayerNorm, log-std) with an explicit gradient; returns `Σ|z|`.
    pub fn trace_vec_obgd[](z: &mut [f32], g: &[f32], trace_decay: f32) -> f64 = trace_vec_obgd_impl[]
);

#[inline(always)]
fn apply_obgd_impl<S: Simd>(w: &mut [f32], z: &mut [f32], c: f32, reset: bool) {
    assert_eq!(w.len(), z.len());
    let n = w.len();
    let cv = S::splat(c);
    let mut j = 0;
    while j < n {
        let v = S::fma(cv, ld::<S>(z, j), ld::<S>(w, j));
        st::<S>(v, w, j);
        j += S::LANES;
    }
    if reset {
        z.fill(0.0);
    }
}

multiversion!(
    /// Apply a deferred ObGD step element-wise: `w ← w + c·z`, then `z ← 0` if `reset` (docs/algorithms/obgd.md
    /// (O1)–(O5): the trace is reset after the update).
    pub fn apply_obgd[](w: &mut [f32], z: &mut [f32], c: f32, reset: bool) -> () = apply_obgd_impl[]
);

/// [`RowApply`] of a deferred ObGD step on one weight matrix (its trace slice `z`).
pub struct ObGdRows<'a> {
    /// The layer's trace, same shape as the weight.
    pub z: &'a mut [f32],
    /// Row length (fan-in).
    pub n: usize,
    /// `α_eff·δ`.
    pub c: f32,
    /// Zero the trace after applying.
    pub reset: bool,
}

impl RowApply for ObGdRows<'_> {
    const ACTIVE: bool = true;
    #[inline(always)]
    fn apply<S: Simd>(&mut self, row: usize, j: usize, w: S::V) -> S::V {
        let z = &mut self.z[row * self.n..(row + 1) * self.n];
        let zv = ld::<S>(z, j);
        if self.reset {
            st::<S>(S::splat(0.0), z, j);
        }
        S::fma(S::splat(self.c), zv, w)
    }
}

// ------------------------------------------------------------------------------------------------
// AdaptiveObGD (docs/algorithms/obgd.md (O6)–(O10)): z ← γλ·z + g; v ← β2·v + (1−β2)·(δz)²; v̂ = v/(1−β2^t);
// norm Σ|z/√(v̂+ε)|; deferred w ← w + c·z/√(v̂+ε), z ← 0 on reset (v kept).
// ------------------------------------------------------------------------------------------------

/// Per-step coefficients of AdaptiveObGD.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdaptiveCoeffs {
    /// γλ.
    pub trace_decay: f32,
    /// The step's TD error δ.
    pub delta: f32,
    /// β2.
    pub beta2: f32,
    /// 1 − β2.
    pub one_minus_beta2: f32,
    /// 1 / (1 − β2^t), the bias correction as a factor.
    pub inv_bias_correction: f32,
    /// ε (inside the square root).
    pub eps: f32,
}

/// Broadcast coefficients.
#[derive(Clone, Copy)]
struct AdaptiveV<S: Simd> {
    trace_decay: S::V,
    delta: S::V,
    beta2: S::V,
    one_minus_beta2: S::V,
    inv_bias_correction: S::V,
    eps: S::V,
}

impl<S: Simd> AdaptiveV<S> {
    #[inline(always)]
    fn new(p: &AdaptiveCoeffs) -> Self {
        Self {
            trace_decay: S::splat(p.trace_decay),
            delta: S::splat(p.delta),
            beta2: S::splat(p.beta2),
            one_minus_beta2: S::splat(p.one_minus_beta2),
            inv_bias_correction: S::splat(p.inv_bias_correction),
            eps: S::splat(p.eps),
        }
    }

    /// One vector of the trace/moment update: returns (z', v', |z'|/√(v̂'+ε)).
    #[inline(always)]
    fn step(&self, z: S::V, v: S::V, g: S::V) -> (S::V, S::V, S::V) {
        let zn = S::fma(self.trace_decay, z, g);
        let d = S::mul(self.delta, zn);
        let vn = S::fma(S::mul(self.one_minus_beta2, d), d, S::mul(self.beta2, v));
        let r = S::rsqrt(S::fma(vn, self.inv_bias_correction, self.eps));
        (zn, vn, S::mul(S::abs(zn), r))
    }
}

/// One vector column `j` of a four-row block of the AdaptiveObGD pass B.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn block4_adaptive<S: Simd, const FULL: bool, const GX: bool>(
    z: &mut [&mut [f32]; 4],
    v: &mut [&mut [f32]; 4],
    w: &[&[f32]; 4],
    g: &[S::V; 4],
    x: &[f32],
    gx: &mut [f32],
    j: usize,
    c: &AdaptiveV<S>,
    acc: &mut S::V,
) {
    let xv = ldc::<S, FULL>(x, j);
    let (z0, v0, u0) = c.step(ldc::<S, FULL>(z[0], j), ldc::<S, FULL>(v[0], j), S::mul(g[0], xv));
    let (z1, v1, u1) = c.step(ldc::<S, FULL>(z[1], j), ldc::<S, FULL>(v[1], j), S::mul(g[1], xv));
    let (z2, v2, u2) = c.step(ldc::<S, FULL>(z[2], j), ldc::<S, FULL>(v[2], j), S::mul(g[2], xv));
    let (z3, v3, u3) = c.step(ldc::<S, FULL>(z[3], j), ldc::<S, FULL>(v[3], j), S::mul(g[3], xv));
    stc::<S, FULL>(z0, z[0], j);
    stc::<S, FULL>(z1, z[1], j);
    stc::<S, FULL>(z2, z[2], j);
    stc::<S, FULL>(z3, z[3], j);
    stc::<S, FULL>(v0, v[0], j);
    stc::<S, FULL>(v1, v[1], j);
    stc::<S, FULL>(v2, v[2], j);
    stc::<S, FULL>(v3, v[3], j);
    *acc = S::add(*acc, S::add(S::add(u0, u1), S::add(u2, u3)));
    if GX {
        let mut t = ldc::<S, FULL>(gx, j);
        t = S::fma(g[0], ldc::<S, FULL>(w[0], j), t);
        t = S::fma(g[1], ldc::<S, FULL>(w[1], j), t);
        t = S::fma(g[2], ldc::<S, FULL>(w[2], j), t);
        t = S::fma(g[3], ldc::<S, FULL>(w[3], j), t);
        stc::<S, FULL>(t, gx, j);
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn trace_rows_adaptive_impl<S: Simd>(
    w: &[f32],
    z: &mut [f32],
    v: &mut [f32],
    ga: &[f32],
    x: &[f32],
    p: AdaptiveCoeffs,
    gx: &mut [f32],
) -> f64 {
    let n = x.len();
    let rows = ga.len();
    let with_gx = !gx.is_empty();
    assert!(
        w.len() == rows * n && z.len() == w.len() && v.len() == w.len() && (!with_gx || gx.len() == n),
        "trace_rows_adaptive: shapes"
    );
    gx.fill(0.0);
    if with_gx {
        trace_rows_adaptive_gx::<S, true>(w, z, v, ga, x, p, gx)
    } else {
        trace_rows_adaptive_gx::<S, false>(w, z, v, ga, x, p, gx)
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn trace_rows_adaptive_gx<S: Simd, const GX: bool>(
    w: &[f32],
    z: &mut [f32],
    v: &mut [f32],
    ga: &[f32],
    x: &[f32],
    p: AdaptiveCoeffs,
    gx: &mut [f32],
) -> f64 {
    let n = x.len();
    let rows = ga.len();
    let c = AdaptiveV::<S>::new(&p);
    let zero = S::splat(0.0);
    let mut total = 0.0f64;
    let mut acc = zero;
    let mut i = 0;
    while i + 4 <= rows {
        let mut zr = rows4(z, i, n);
        let mut vr = rows4(v, i, n);
        let wr: [&[f32]; 4] = [&w[i * n..], &w[(i + 1) * n..], &w[(i + 2) * n..], &w[(i + 3) * n..]];
        let wr = wr.map(|r| &r[..n]);
        let g = [S::splat(ga[i]), S::splat(ga[i + 1]), S::splat(ga[i + 2]), S::splat(ga[i + 3])];
        let mut j = 0;
        while j + S::LANES <= n {
            block4_adaptive::<S, true, GX>(&mut zr, &mut vr, &wr, &g, x, gx, j, &c, &mut acc);
            j += S::LANES;
        }
        if j < n {
            block4_adaptive::<S, false, GX>(&mut zr, &mut vr, &wr, &g, x, gx, j, &c, &mut acc);
        }
        i += 4;
        if i % ROWS_PER_REDUCE == 0 {
            total += S::reduce(acc) as f64;
            acc = zero;
        }
    }
    while i < rows {
        let r = i * n..(i + 1) * n;
        let (zr, vr, wr) = (&mut z[r.clone()], &mut v[r.clone()], &w[r]);
        let gv = S::splat(ga[i]);
        let mut j = 0;
        while j < n {
            let (zn, vn, u) = c.step(ld::<S>(zr, j), ld::<S>(vr, j), S::mul(gv, ld::<S>(x, j)));
            st::<S>(zn, zr, j);
            st::<S>(vn, vr, j);
            acc = S::add(acc, u);
            if GX {
                let t = S::fma(gv, ld::<S>(wr, j), ld::<S>(gx, j));
                st::<S>(t, gx, j);
            }
            j += S::LANES;
        }
        i += 1;
    }
    total + S::reduce(acc) as f64
}

multiversion!(
    /// Pass B of one linear layer for AdaptiveObGD: trace and second moment of the gradient row
    /// `ga_i·x`, returns `Σ|z/√(v̂+ε)|` over the layer's weight; `gx` (if not empty) receives `Wᵀga`.
    pub fn trace_rows_adaptive[](
        w: &[f32], z: &mut [f32], v: &mut [f32], ga: &[f32], x: &[f32], p: AdaptiveCoeffs, gx: &mut [f32]
    ) -> f64 = trace_rows_adaptive_impl[]
);

#[inline(always)]
fn trace_vec_adaptive_impl<S: Simd>(z: &mut [f32], v: &mut [f32], g: &[f32], p: AdaptiveCoeffs) -> f64 {
    assert!(z.len() == v.len() && z.len() == g.len());
    let c = AdaptiveV::<S>::new(&p);
    let mut acc = S::splat(0.0);
    let mut j = 0;
    while j < g.len() {
        let (zn, vn, u) = c.step(ld::<S>(z, j), ld::<S>(v, j), ld::<S>(g, j));
        st::<S>(zn, z, j);
        st::<S>(vn, v, j);
        acc = S::add(acc, u);
        j += S::LANES;
    }
    S::reduce(acc) as f64
}

multiversion!(
    /// AdaptiveObGD trace and second moment of a vector tensor with an explicit gradient; returns
    /// `Σ|z/√(v̂+ε)|`.
    pub fn trace_vec_adaptive[](z: &mut [f32], v: &mut [f32], g: &[f32], p: AdaptiveCoeffs) -> f64
        = trace_vec_adaptive_impl[]
);

#[inline(always)]
fn apply_adaptive_impl<S: Simd>(
    w: &mut [f32],
    z: &mut [f32],
    v: &[f32],
    c: f32,
    inv_bias_correction: f32,
    eps: f32,
    reset: bool,
) {
    assert!(w.len() == z.len() && w.len() == v.len());
    let n = w.len();
    let (cv, inv_bias_correction_v, epsv) = (S::splat(c), S::splat(inv_bias_correction), S::splat(eps));
    let mut j = 0;
    while j < n {
        let r = S::rsqrt(S::fma(ld::<S>(v, j), inv_bias_correction_v, epsv));
        let t = S::fma(cv, S::mul(ld::<S>(z, j), r), ld::<S>(w, j));
        st::<S>(t, w, j);
        j += S::LANES;
    }
    if reset {
        z.fill(0.0);
    }
}

multiversion!(
    /// Apply a deferred AdaptiveObGD step element-wise: `w ← w + c·z/√(v·inv_bias_correction + ε)`, then `z ← 0` if
    /// `reset` (the second moment is kept, docs/algorithms/obgd.md (O6)–(O10)).
    pub fn apply_adaptive[](w: &mut [f32], z: &mut [f32], v: &[f32], c: f32, inv_bias_correction: f32, eps: f32, reset: bool) -> ()
        = apply_adaptive_impl[]
);

/// [`RowApply`] of a deferred AdaptiveObGD step on one weight matrix.
pub struct AdaptiveRows<'a> {
    /// The layer's trace.
    pub z: &'a mut [f32],
    /// The layer's second moment.
    pub v: &'a [f32],
    /// Row length (fan-in).
    pub n: usize,
    /// `α_eff·δ`.
    pub c: f32,
    /// `1/(1 − β2^t)` of the step that is applied.
    pub inv_bias_correction: f32,
    /// ε.
    pub eps: f32,
    /// Zero the trace after applying.
    pub reset: bool,
}

impl RowApply for AdaptiveRows<'_> {
    const ACTIVE: bool = true;
    #[inline(always)]
    fn apply<S: Simd>(&mut self, row: usize, j: usize, w: S::V) -> S::V {
        let r = row * self.n..(row + 1) * self.n;
        let (z, v) = (&mut self.z[r.clone()], &self.v[r]);
        let rs = S::rsqrt(S::fma(ld::<S>(v, j), S::splat(self.inv_bias_correction), S::splat(self.eps)));
        let zv = ld::<S>(z, j);
        if self.reset {
            st::<S>(S::splat(0.0), z, j);
        }
        S::fma(S::splat(self.c), S::mul(zv, rs), w)
    }
}

// ------------------------------------------------------------------------------------------------
// Adam (docs/algorithms/adam.md, PyTorch's single-tensor Adam): m ← m + (1−β1)(g − m); v ← β2·v + (1−β2)·g²;
// w ← w − (lr/bc1)·m/(√v/√bc2 + ε). The weight gradient of one sample is rank K (K = 1, or 2 for the
// as-coded residual critic), g[i,j] = Σ_k u_k[i]·x_k[j], so it is recomputed in pass A instead of stored.
// ------------------------------------------------------------------------------------------------

/// Per-step Adam coefficients.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdamCoeffs {
    /// 1 − β1.
    pub one_minus_beta1: f32,
    /// β2.
    pub beta2: f32,
    /// 1 − β2.
    pub one_minus_beta2: f32,
    /// lr / (1 − β1^t).
    pub step_size: f32,
    /// 1 / √(1 − β2^t).
    pub inv_sqrt_bc2: f32,
    /// ε (outside the square root, as in PyTorch).
    pub eps: f32,
}

/// One vector of Adam: returns (w', m', v').
#[inline(always)]
fn adam_v<S: Simd>(w: S::V, m: S::V, v: S::V, g: S::V, p: &AdamCoeffs) -> (S::V, S::V, S::V) {
    let mn = S::fma(S::splat(p.one_minus_beta1), S::sub(g, m), m);
    let vn = S::fma(S::mul(S::splat(p.one_minus_beta2), g), g, S::mul(S::splat(p.beta2), v));
    // √v = v·(1/√v), with v = 0 kept at 0 (1/√ of the smallest normal is finite).
    let sq = S::mul(vn, S::rsqrt(S::max(vn, S::splat(f32::MIN_POSITIVE))));
    let den = S::fma(sq, S::splat(p.inv_sqrt_bc2), S::splat(p.eps));
    let wn = S::fma(S::mul(S::splat(-p.step_size), mn), S::recip(den), w);
    (wn, mn, vn)
}

#[inline(always)]
fn apply_adam_vec_impl<S: Simd>(w: &mut [f32], m: &mut [f32], v: &mut [f32], g: &[f32], p: AdamCoeffs) {
    assert!(w.len() == m.len() && w.len() == v.len() && w.len() == g.len());
    let mut j = 0;
    while j < g.len() {
        let (wn, mn, vn) = adam_v::<S>(ld::<S>(w, j), ld::<S>(m, j), ld::<S>(v, j), ld::<S>(g, j), &p);
        st::<S>(wn, w, j);
        st::<S>(mn, m, j);
        st::<S>(vn, v, j);
        j += S::LANES;
    }
}

multiversion!(
    /// One Adam step of a tensor with an explicit gradient `g`.
    pub fn apply_adam_vec[](w: &mut [f32], m: &mut [f32], v: &mut [f32], g: &[f32], p: AdamCoeffs) -> ()
        = apply_adam_vec_impl[]
);

/// [`RowApply`] of a deferred Adam step on one weight matrix whose gradient is
/// `Σ_k u[k][i]·x[k][j]` (`k < terms`).
pub struct AdamRows<'a> {
    /// First moment of the layer.
    pub m: &'a mut [f32],
    /// Second moment of the layer.
    pub v: &'a mut [f32],
    /// Output-side factors (already scaled by the gradient clip).
    pub u: [&'a [f32]; 2],
    /// Input-side factors (layer inputs).
    pub x: [&'a [f32]; 2],
    /// Number of rank-1 terms (1 or 2).
    pub terms: usize,
    /// Step coefficients.
    pub p: AdamCoeffs,
}

impl RowApply for AdamRows<'_> {
    const ACTIVE: bool = true;
    #[inline(always)]
    fn apply<S: Simd>(&mut self, row: usize, j: usize, w: S::V) -> S::V {
        let n = self.x[0].len();
        let r = row * n..(row + 1) * n;
        let (m, v) = (&mut self.m[r.clone()], &mut self.v[r]);
        let a = S::mul(S::splat(self.u[0][row]), ld::<S>(self.x[0], j));
        let g = if self.terms > 1 { S::fma(S::splat(self.u[1][row]), ld::<S>(self.x[1], j), a) } else { a };
        let (wn, mn, vn) = adam_v::<S>(w, ld::<S>(m, j), ld::<S>(v, j), g, &self.p);
        st::<S>(mn, m, j);
        st::<S>(vn, v, j);
        wn
    }
}

#[inline(always)]
fn backprop_rows_impl<S: Simd, const K: usize>(w: &[f32], ga: [&[f32]; K], gx: [&mut [f32]; K]) {
    let n = gx[0].len();
    for k in 0..K {
        assert!(gx[k].len() == n && w.len() == ga[k].len() * n, "backprop_rows: shapes");
        gx[k].fill(0.0);
    }
    for i in 0..ga[0].len() {
        let wr = &w[i * n..(i + 1) * n];
        for k in 0..K {
            let g = S::splat(ga[k][i]);
            let out = &mut *gx[k];
            let mut j = 0;
            while j < n {
                let t = S::fma(g, ld::<S>(wr, j), ld::<S>(out, j));
                st::<S>(t, out, j);
                j += S::LANES;
            }
        }
    }
}

multiversion!(
    /// `gx[k] = Wᵀ·ga[k]` for `K` samples in one pass over `W` (Adam's backward pass).
    pub fn backprop_rows[const K: usize](w: &[f32], ga: [&[f32]; K], gx: [&mut [f32]; K]) -> ()
        = backprop_rows_impl[K]
);

#[inline(always)]
fn apply_rows_impl<S: Simd, A: RowApply>(w: &mut [f32], rows: usize, apply: &mut A) {
    if rows == 0 {
        return;
    }
    let n = w.len() / rows;
    for (i, row) in w.chunks_exact_mut(n).enumerate() {
        let mut j = 0;
        while j < n {
            let v = apply.apply::<S>(i, j, ld::<S>(row, j));
            st::<S>(v, row, j);
            j += S::LANES;
        }
    }
}

multiversion!(
    /// Apply a [`RowApply`] to every row of a `rows × n` weight (a flush of a deferred step without a
    /// forward pass); identical to what the forward pass does to each row.
    pub fn apply_rows[A: RowApply](w: &mut [f32], rows: usize, apply: &mut A) -> () = apply_rows_impl[A]
);

// ------------------------------------------------------------------------------------------------
// The memory floor of the benchmark: one read-modify-write pass over the arrays a step must touch.
// ------------------------------------------------------------------------------------------------

#[inline(always)]
fn floor_rmw_impl<S: Simd>(a: &mut [f32], b: &mut [f32], c: &mut [f32], s: f32) {
    let three = !c.is_empty();
    assert!(a.len() == b.len() && (!three || c.len() == a.len()));
    let n = a.len();
    let sv = S::splat(s);
    let mut j = 0;
    while j < n {
        let nb = S::mul(ld::<S>(b, j), sv);
        st::<S>(nb, b, j);
        if three {
            let t = S::fma(nb, nb, S::mul(ld::<S>(c, j), sv));
            st::<S>(t, c, j);
        }
        let t = S::fma(sv, nb, ld::<S>(a, j));
        st::<S>(t, a, j);
        j += S::LANES;
    }
}

multiversion!(
    /// Benchmark baseline: read and write every element of `a`, `b` (and `c` unless empty) once, with
    /// about the arithmetic of a trace update — the least work any step over these bytes can do.
    pub fn floor_rmw[](a: &mut [f32], b: &mut [f32], c: &mut [f32], s: f32) -> () = floor_rmw_impl[]
);
