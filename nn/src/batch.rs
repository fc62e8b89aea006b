//! Minibatch forward and backward passes of the flat-parameter MLP (docs/algorithms/stream-ac.md (S1)–(S3)), for batch
//! PPO (docs/algorithms/ppo.md). Same layout, LayerNorm and tanh as the single-sample kernels
//! ([`super::mlp`]), so a network trained here runs unchanged in the stream.
//!
//! Rows are samples: the input is `B × in` row-major, every layer's output `B × out` row-major.
//! `Y = X·Wᵀ + b` with `W` the row-major `[out, in]` weight; backward `∂W = Gᵀ·X`, `∂b = Σ_rows G`,
//! `∂X = G·W`. The products run on our kernels of the run's [`Isa`], not as a general matrix product:
//! faer's picks its kernels (AVX-512 or not) and blocking by the host's CPU and caches, so its bits
//! would depend on the host (docs/determinism.md). `Y` is a [`matvec`] per row of `X`; `∂W` and `∂X`
//! are sums of rows ([`axpy_k`]) in a fixed order: row `o` of `∂W` is `Σ_r G[r, o]·X[r, :]` over the
//! samples `r` in order, row `r` of `∂X` is `Σ_o G[r, o]·W[o, :]` over the units `o` in order. With
//! `Par::rayon(n)` whole output rows are split over threads, so results depend neither on the thread
//! count nor on timing.

use faer::Par;
use rayon::prelude::*;

use super::arch::LN_EPS;
use super::kernels::{axpy_k, layer_norm_backward, layer_norm_forward, matvec, tanh_backward, tanh_inplace};
use super::mlp::Layout;
use super::simd::Isa;

/// Activations of one minibatch, kept for the backward pass.
#[derive(Debug, Clone, Default)]
pub struct BatchActs {
    /// Samples in the batch.
    pub rows: usize,
    /// The input, `rows × obs`.
    pub input: Vec<f32>,
    /// Post-tanh output of each hidden layer, `rows × H`.
    pub hidden: Vec<Vec<f32>>,
    /// LayerNorm-normalised pre-activations of each hidden layer (LN networks only).
    pub normed: Vec<Vec<f32>>,
    /// LayerNorm `1/sqrt(var + eps)` per hidden layer and row (LN networks only).
    pub rstd: Vec<Vec<f32>>,
    /// Head output, `rows × out`.
    pub out: Vec<f32>,
}

/// Scratch of the backward pass (reused between calls).
#[derive(Debug, Clone, Default)]
pub struct BatchGrads {
    g: Vec<f32>,
    gx: Vec<f32>,
    gy: Vec<f32>,
}

/// `ys[r] = W·xs[r] + b` for every row `r` of the row-major `xs` (rows of length `n`) into `ys` (rows
/// of `b.len()`), four rows per pass over `W`.
fn rows_matvec(isa: Isa, w: &[f32], xs: &[f32], n: usize, b: &[f32], ys: &mut [f32], par: Par) {
    let m = b.len();
    let block = |xs: &[f32], ys: &mut [f32]| {
        let (mut xc, mut yc) = (xs.chunks_exact(4 * n), ys.chunks_exact_mut(4 * m));
        for (x4, y4) in (&mut xc).zip(&mut yc) {
            // A large batch takes long: count progress as it goes ([`crate::progress`]).
            crate::progress::beat();
            let mut x = x4.chunks_exact(n);
            let mut y = y4.chunks_exact_mut(m);
            let mut next = || (x.next().expect("4 rows"), y.next().expect("4 rows"));
            let ((x0, y0), (x1, y1), (x2, y2), (x3, y3)) = (next(), next(), next(), next());
            matvec(isa, w, [x0, x1, x2, x3], b, [y0, y1, y2, y3]);
        }
        for (x, y) in xc.remainder().chunks_exact(n).zip(yc.into_remainder().chunks_exact_mut(m)) {
            matvec(isa, w, [x], b, [y]);
        }
    };
    match par {
        Par::Rayon(threads) if xs.len() > 4 * n => {
            let per = (xs.len() / n).div_ceil(threads.get()).next_multiple_of(4);
            xs.par_chunks(per * n).zip(ys.par_chunks_mut(per * m)).for_each(|(x, y)| block(x, y));
        }
        _ => block(xs, ys),
    }
}

/// `out[i, :] = Σ_j coef[j·stride + i]·vecs[j, :]` for every row `i` of the row-major `out` (rows of
/// `n`), the terms `j` added in order, four at a time; `vecs` is row-major with rows of `n`.
fn sum_rows(isa: Isa, coef: &[f32], stride: usize, vecs: &[f32], n: usize, out: &mut [f32], par: Par) {
    let terms = vecs.len() / n;
    let row = |i: usize, y: &mut [f32]| {
        y.fill(0.0);
        let c = |j: usize| coef[j * stride + i];
        let v = |j: usize| &vecs[j * n..(j + 1) * n];
        let mut j = 0;
        while j + 4 <= terms {
            crate::progress::beat();
            axpy_k(isa, y, [c(j), c(j + 1), c(j + 2), c(j + 3)], [v(j), v(j + 1), v(j + 2), v(j + 3)]);
            j += 4;
        }
        for j in j..terms {
            axpy_k(isa, y, [c(j)], [v(j)]);
        }
    };
    match par {
        Par::Rayon(_) => out.par_chunks_mut(n).enumerate().for_each(|(i, y)| row(i, y)),
        Par::Seq => out.chunks_mut(n).enumerate().for_each(|(i, y)| row(i, y)),
    }
}

/// `Y = X·Wᵀ + b` (`W` is `b.len() × fan_in`, row-major).
fn linear(isa: Isa, x: &[f32], w: &[f32], b: &[f32], fan_in: usize, y: &mut [f32], par: Par) {
    rows_matvec(isa, w, x, fan_in, b, y, par);
}

/// Forward pass of a minibatch `x` (`rows × obs`); returns the head output (`rows × out`).
pub fn forward_batch<'a>(
    isa: Isa,
    layout: &Layout,
    params: &[f32],
    x: &[f32],
    acts: &'a mut BatchActs,
    par: Par,
) -> &'a [f32] {
    assert_eq!(params.len(), layout.len, "parameter vector length");
    let arch = &layout.arch;
    let rows = x.len() / arch.obs_dim;
    assert_eq!(rows * arch.obs_dim, x.len(), "input is not rows × obs");
    let hl = layout.hidden_layers();
    acts.rows = rows;
    acts.input.clear();
    acts.input.extend_from_slice(x);
    acts.hidden.resize_with(hl, Vec::new);
    // Batch PPO runs the paper's networks only (config validation refuses the other shapes).
    assert!(
        arch.is_paper_shape(),
        "batched passes are for tanh networks with affine or no LayerNorm and the log-std head"
    );
    let ln = arch.layer_norm.is_on();
    acts.normed.resize_with(if ln { hl } else { 0 }, Vec::new);
    acts.rstd.resize_with(if ln { hl } else { 0 }, Vec::new);
    for (l, layer) in layout.layers.iter().enumerate() {
        let (fi, fo) = (layer.fan_in, layer.fan_out);
        let w = &params[layer.weight.clone()];
        let b = &params[layer.bias.clone()];
        if l == hl {
            acts.out.resize(rows * fo, 0.0);
            let input = if l == 0 { &acts.input } else { &acts.hidden[l - 1] };
            linear(isa, input, w, b, fi, &mut acts.out, par);
            break;
        }
        let mut y = std::mem::take(&mut acts.hidden[l]);
        y.resize(rows * fo, 0.0);
        {
            let input = if l == 0 { &acts.input } else { &acts.hidden[l - 1] };
            linear(isa, input, w, b, fi, &mut y, par);
        }
        if let Some((g, beta)) = &layer.ln {
            let (g, beta) = (&params[g.clone()], &params[beta.clone()]);
            let normed = &mut acts.normed[l];
            normed.resize(rows * fo, 0.0);
            let rstd = &mut acts.rstd[l];
            rstd.resize(rows, 0.0);
            for ((row, n), r) in y.chunks_exact_mut(fo).zip(normed.chunks_exact_mut(fo)).zip(rstd.iter_mut()) {
                *r = layer_norm_forward(row, g, beta, n, LN_EPS);
            }
        }
        tanh_inplace(isa, &mut y);
        acts.hidden[l] = y;
    }
    &acts.out
}

/// Backward pass: `grad` (parameter layout) receives `∂(Σ g_out ⊙ out)/∂θ` for every MLP parameter of
/// the batch in `acts` (`g_out` is `rows × out`); log-std entries are left untouched.
#[allow(clippy::too_many_arguments)]
pub fn backward_batch(
    isa: Isa,
    layout: &Layout,
    params: &[f32],
    acts: &BatchActs,
    g_out: &[f32],
    grad: &mut [f32],
    scratch: &mut BatchGrads,
    par: Par,
) {
    assert_eq!(grad.len(), layout.len);
    let rows = acts.rows;
    let BatchGrads { g, gx, gy } = scratch;
    g.clear();
    g.extend_from_slice(g_out);
    for l in (0..layout.layers.len()).rev() {
        let layer = &layout.layers[l];
        let (fi, fo) = (layer.fan_in, layer.fan_out);
        let x = if l == 0 { &acts.input[..] } else { &acts.hidden[l - 1][..] };
        // ∂W = Gᵀ·X: row o is Σ_r G[r, o]·X[r, :]. ∂b = column sums of G.
        sum_rows(isa, g, fo, x, fi, &mut grad[layer.weight.clone()], par);
        let gb = &mut grad[layer.bias.clone()];
        gb.fill(0.0);
        for row in g.chunks_exact(fo) {
            for (s, v) in gb.iter_mut().zip(row) {
                *s += v;
            }
        }
        if l == 0 {
            break;
        }
        // ∂X = G·W, then back through tanh (and LayerNorm) of hidden layer l − 1.
        // ∂X = G·W: row r is Σ_o G[r, o]·W[o, :] (coefficients along G's row: stride 1, offset r·fo).
        gx.resize(rows * fi, 0.0);
        let w = &params[layer.weight.clone()];
        match par {
            Par::Rayon(_) => {
                gx.par_chunks_mut(fi).zip(g.par_chunks(fo)).for_each(|(y, gr)| sum_rows(isa, gr, 1, w, fi, y, Par::Seq))
            }
            Par::Seq => {
                for (y, gr) in gx.chunks_mut(fi).zip(g.chunks(fo)) {
                    sum_rows(isa, gr, 1, w, fi, y, Par::Seq);
                }
            }
        }
        let h = &acts.hidden[l - 1];
        gy.resize(rows * fi, 0.0);
        tanh_backward(gx, h, gy);
        let below = &layout.layers[l - 1];
        g.resize(rows * fi, 0.0);
        if let Some((gr, br)) = &below.ln {
            let normed = &acts.normed[l - 1];
            let rstd = &acts.rstd[l - 1];
            let gamma = &params[gr.clone()];
            let (ggam, gbeta) = {
                let (lo, hi) = grad.split_at_mut(br.start);
                (&mut lo[gr.clone()], &mut hi[..br.len()])
            };
            ggam.fill(0.0);
            gbeta.fill(0.0);
            for (((gyr, nr), gr_out), &r) in
                gy.chunks_exact(fi).zip(normed.chunks_exact(fi)).zip(g.chunks_exact_mut(fi)).zip(rstd)
            {
                for i in 0..fi {
                    ggam[i] += gyr[i] * nr[i];
                    gbeta[i] += gyr[i];
                }
                layer_norm_backward(gyr, nr, gamma, r, gr_out);
            }
        } else {
            g.copy_from_slice(gy);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mlp::{Activations, backward_reference, forward};
    use crate::rng::{Role, rng_for};
    use crate::{Arch, LayerNorm, Net, init_actor};

    /// The batch passes equal the single-sample reference, row by row (forward) and summed (backward).
    #[test]
    fn batch_matches_single_sample_reference() {
        for ln in [false, true] {
            let arch = Arch::mlp(7, 3, 16, 3, if ln { LayerNorm::Affine } else { LayerNorm::None });
            let layout = Layout::new(&arch, Net::Actor);
            let mut rng = rng_for(1, Role::Init, 0);
            let mut params = init_actor(&arch, 0.0, -0.5, &mut rng);
            // Non-trivial LayerNorm affine parameters.
            if let Some((g, b)) = &layout.layers[1].ln {
                for (i, p) in params[g.clone()].iter_mut().enumerate() {
                    *p = 1.0 + 0.1 * i as f32;
                }
                for (i, p) in params[b.clone()].iter_mut().enumerate() {
                    *p = 0.05 * i as f32 - 0.2;
                }
            }
            let rows = 5;
            let x: Vec<f32> = (0..rows * 7).map(|i| ((i * 37 % 11) as f32 - 5.0) / 4.0).collect();
            let g_out: Vec<f32> = (0..rows * 3).map(|i| ((i * 13 % 7) as f32 - 3.0) / 3.0).collect();
            let mut acts = BatchActs::default();
            let out = forward_batch(Isa::Portable, &layout, &params, &x, &mut acts, Par::Seq).to_vec();
            let mut grad = vec![0.0; layout.len];
            backward_batch(
                Isa::Portable,
                &layout,
                &params,
                &acts,
                &g_out,
                &mut grad,
                &mut BatchGrads::default(),
                Par::Seq,
            );

            let mut sum = vec![0.0f32; layout.len];
            for r in 0..rows {
                let mut a = Activations::new(&layout);
                let o = forward(Isa::Portable, &layout, &params, &x[r * 7..(r + 1) * 7], &mut a).to_vec();
                for (p, q) in o.iter().zip(&out[r * 3..(r + 1) * 3]) {
                    assert!((p - q).abs() < 1e-5, "ln={ln} row {r}: {p} vs {q}");
                }
                let mut g = vec![0.0; layout.len];
                backward_reference(&layout, &params, &a, &g_out[r * 3..(r + 1) * 3], &mut g);
                for (s, v) in sum.iter_mut().zip(&g) {
                    *s += v;
                }
            }
            let ls = layout.log_std.clone().unwrap();
            for (i, (s, v)) in sum.iter().zip(&grad).enumerate() {
                if ls.contains(&i) {
                    continue;
                }
                assert!((s - v).abs() < 1e-4 * (1.0 + s.abs()), "ln={ln} grad[{i}]: {s} vs {v}");
            }
        }
    }

    /// The bits depend neither on the thread count nor on how rows fall into blocks of four.
    #[test]
    fn threads_do_not_change_the_bits() {
        let arch = Arch::mlp(7, 3, 24, 2, LayerNorm::Affine);
        let layout = Layout::new(&arch, Net::Actor);
        let params = init_actor(&arch, 0.0, -0.5, &mut rng_for(2, Role::Init, 0));
        let rows = 13;
        let x: Vec<f32> = (0..rows * 7).map(|i| ((i * 37 % 11) as f32 - 5.0) / 4.0).collect();
        let g_out: Vec<f32> = (0..rows * 3).map(|i| ((i * 13 % 7) as f32 - 3.0) / 3.0).collect();
        for isa in crate::kernels::supported_isas() {
            let pass = |par: Par| {
                let mut acts = BatchActs::default();
                let out = forward_batch(isa, &layout, &params, &x, &mut acts, par).to_vec();
                let mut grad = vec![0.0; layout.len];
                backward_batch(isa, &layout, &params, &acts, &g_out, &mut grad, &mut BatchGrads::default(), par);
                (out, grad)
            };
            let seq = pass(Par::Seq);
            for t in [2, 3] {
                assert_eq!(seq, pass(Par::rayon(t)), "{isa:?}, {t} threads");
            }
        }
    }
}
