//! Instruction-set selection for the hot kernels, and the denormal guard.
//!
//! The crate is built for the baseline `x86-64` target (SSE2), so the kernels of [`super::kernels`]
//! and of the learner are written once over explicit vectors ([`Simd`]) and compiled once per [`Isa`]
//! with `#[target_feature]`; one version is picked at run time ([`multiversion!`](crate::multiversion)).
//! (Left to the auto-vectoriser, lane-array loops came out as 64-bit pieces under function-level
//! target features.)
//! Within one [`Isa`] every element-wise operation gives the same bits wherever an element sits in a
//! slice (tails are padded, never computed differently), so applying an update in one pass or in
//! pieces gives identical weights. Across ISAs results differ in the last bits: the AVX paths use
//! fused multiply-add and a refined hardware reciprocal square root, the portable path neither.

use serde::{Deserialize, Serialize};

/// Which compiled version of the kernels runs. A run names it in its config (`learner.isa`), so that
/// its numbers do not depend on the host's CPU: the versions differ in the last bits by design.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Isa {
    /// Baseline code (SSE2 on x86-64, whatever the target has elsewhere); exact `1/sqrt`, no FMA.
    Portable,
    /// AVX2 + FMA, 256-bit vectors.
    Avx2,
    /// AVX-512 (F, VL, BW, DQ) + FMA, 512-bit vectors.
    Avx512,
}

/// Environment variable capping [`Isa::detect`]: the process acts as if the CPU supported nothing
/// above the ISA it names (`portable`, `avx2`), so what a lesser CPU does can be tested on any host.
pub const ISA_CAP_VAR: &str = "STREAMRL_ISA_CAP";

/// Rank of [`Isa::Portable`] in [`Isa::level`].
pub const PORTABLE: u8 = 0;
/// Rank of [`Isa::Avx2`].
pub const AVX2: u8 = 1;
/// Rank of [`Isa::Avx512`].
pub const AVX512: u8 = 2;

/// A run asked for an ISA this CPU lacks.
#[derive(Debug, Clone, thiserror::Error)]
#[error(
    "the kernels' instruction set {} (learner.isa) is not supported by this CPU ({}); it supports {} at best: \
     set learner.isa to that or lower (results then differ in the last bits from runs made with {})",
    .wanted.name(), .cpu, .best.name(), .wanted.name()
)]
pub struct IsaUnsupported {
    /// What the run asked for.
    pub wanted: Isa,
    /// The best this CPU can run.
    pub best: Isa,
    /// The CPU's model name.
    pub cpu: String,
}

impl Isa {
    /// What runs use unless their config says otherwise: the best level every host of this project
    /// has (x86-64 hosts with AVX2 and FMA); the portable code elsewhere.
    pub const fn default_for_runs() -> Isa {
        if cfg!(target_arch = "x86_64") { Isa::Avx2 } else { Isa::Portable }
    }

    /// The config name (`portable`, `avx2`, `avx512`).
    pub const fn name(self) -> &'static str {
        match self {
            Isa::Portable => "portable",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }

    /// `self` if this CPU can run it, else an error naming the config key and the CPU.
    pub fn checked(self) -> Result<Isa, IsaUnsupported> {
        if self.is_supported() {
            Ok(self)
        } else {
            let mut cpu = cpu_model();
            if let Ok(cap) = std::env::var(ISA_CAP_VAR) {
                cpu.push_str(&format!(", capped at {cap} by {ISA_CAP_VAR}"));
            }
            Err(IsaUnsupported { wanted: self, best: Self::detect(), cpu })
        }
    }

    /// The best ISA this CPU supports (no higher than [`ISA_CAP_VAR`] says, when set): for benchmarks
    /// and kernel tests, never for a run's numbers.
    pub fn detect() -> Isa {
        static DETECTED: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *DETECTED.get_or_init(|| {
            let best = Self::best_supported();
            match std::env::var(ISA_CAP_VAR) {
                Err(_) => best,
                Ok(cap) => {
                    let cap = [Isa::Portable, Isa::Avx2, Isa::Avx512]
                        .into_iter()
                        .find(|i| i.name() == cap)
                        .unwrap_or_else(|| panic!("{ISA_CAP_VAR}={cap:?}: expected portable, avx2 or avx512"));
                    if cap.level() < best.level() { cap } else { best }
                }
            }
        })
    }

    /// The best ISA the CPU supports.
    pub fn best_supported() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx512bw")
                && std::arch::is_x86_feature_detected!("avx512dq")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                return Isa::Avx2;
            }
        }
        Isa::Portable
    }

    /// Whether this CPU can run `self` (detected once per process).
    pub fn is_supported(self) -> bool {
        self.level() <= Self::detect().level()
    }

    /// Rank: [`PORTABLE`] < [`AVX2`] < [`AVX512`].
    pub const fn level(self) -> u8 {
        match self {
            Isa::Portable => PORTABLE,
            Isa::Avx2 => AVX2,
            Isa::Avx512 => AVX512,
        }
    }
}

/// The CPU's model name with its family and model numbers (`/proc/cpuinfo`), e.g. `AMD EPYC (family
/// 25, model 1)`; `unknown` where that file is missing.
pub fn cpu_model() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |key: &str| {
        info.lines()
            .find(|l| l.split(':').next().is_some_and(|k| k.trim() == key))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
    };
    match (field("model name"), field("cpu family"), field("model")) {
        (Some(name), Some(family), Some(model)) => format!("{name} (family {family}, model {model})"),
        (Some(name), _, _) => name,
        _ => "unknown".to_string(),
    }
}

/// What a [`multiversion!`](crate::multiversion) function does when asked for an ISA this CPU lacks:
/// a programming error (a run's ISA is checked when its config is loaded, [`Isa::checked`]), so it
/// stops instead of executing instructions the CPU does not have.
#[cold]
#[inline(never)]
pub fn unsupported(isa: Isa) -> ! {
    panic!(
        "kernels asked to run {} code, which this CPU ({}) does not support (best: {})",
        isa.name(),
        cpu_model(),
        Isa::detect().name()
    )
}

/// Define `fn $name(isa: Isa, args..)` that runs `$imp::<S, generics..>(args..)` with `S` the
/// [`Simd`] implementation of the requested ISA, inside a function compiled with that ISA's target
/// features. `$imp` (and everything it calls) must be `#[inline(always)]`. The function checks `isa`
/// against the CPU's (cached) detection itself, so it is sound whatever `Isa` a caller builds; an
/// unsupported one panics ([`unsupported`]).
///
/// ```ignore
/// multiversion!(pub fn axpy[](y: &mut [f32], a: f32, x: &[f32]) -> () = axpy_impl[]);
/// ```
/// Generic parameters go in the first brackets (`[A: RowApply, const K: usize]`), the matching
/// arguments in the second (`[A, K]`).
#[macro_export]
macro_rules! multiversion {
    ($(#[$meta:meta])* $vis:vis fn $name:ident [$($gp:tt)*] ($($arg:ident : $ty:ty),* $(,)?) -> $ret:ty
        = $imp:ident [$($ga:tt)*]) => {
        $(#[$meta])*
        #[allow(clippy::too_many_arguments)]
        $vis fn $name<$($gp)*>(isa: $crate::simd::Isa, $($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq,avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
                #[allow(clippy::too_many_arguments)]
                fn avx512<$($gp)*>($($arg: $ty),*) -> $ret {
                    $imp::<$crate::simd::Avx512, $($ga)*>($($arg),*)
                }
                #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
                #[allow(clippy::too_many_arguments)]
                fn avx2<$($gp)*>($($arg: $ty),*) -> $ret {
                    $imp::<$crate::simd::Avx2, $($ga)*>($($arg),*)
                }
                match isa {
                    $crate::simd::Isa::Portable => {}
                    _ if !isa.is_supported() => $crate::simd::unsupported(isa),
                    // SAFETY: the CPU has AVX-512 F/VL/BW/DQ and FMA (checked just above).
                    $crate::simd::Isa::Avx512 => return unsafe { avx512::<$($ga)*>($($arg),*) },
                    // SAFETY: the CPU has AVX2 and FMA (checked just above).
                    $crate::simd::Isa::Avx2 => return unsafe { avx2::<$($ga)*>($($arg),*) },
                }
            }
            #[cfg(not(target_arch = "x86_64"))]
            let _ = isa;
            $imp::<$crate::simd::Portable, $($ga)*>($($arg),*)
        }
    };
}

/// Explicit f32 vectors for the kernels: one generic kernel body, instantiated per ISA by
/// [`multiversion!`](crate::multiversion). Methods are `#[inline(always)]` so that they land inside
/// the target-feature function; `S` is only ever instantiated there (or is [`Portable`]).
///
/// Loads and stores take slices and check their length; `*_partial` handle a tail shorter than a
/// vector by zero-padding (masked loads), so a tail element gets exactly the arithmetic of a full one.
pub trait Simd: Copy + 'static {
    /// The vector type.
    type V: Copy;
    /// Lanes per vector.
    const LANES: usize;
    /// Whether [`Self::fma`] is fused (one rounding).
    const FUSED: bool;
    /// All lanes `x`.
    fn splat(x: f32) -> Self::V;
    /// The first `LANES` elements of `s`.
    fn load(s: &[f32]) -> Self::V;
    /// `s` (shorter than a vector) padded with zeros.
    fn load_partial(s: &[f32]) -> Self::V;
    /// Store into the first `LANES` elements of `s`.
    fn store(v: Self::V, s: &mut [f32]);
    /// Store the first `s.len()` (< `LANES`) lanes.
    fn store_partial(v: Self::V, s: &mut [f32]);
    /// a + b.
    fn add(a: Self::V, b: Self::V) -> Self::V;
    /// a − b.
    fn sub(a: Self::V, b: Self::V) -> Self::V;
    /// a · b.
    fn mul(a: Self::V, b: Self::V) -> Self::V;
    /// a / b.
    fn div(a: Self::V, b: Self::V) -> Self::V;
    /// a · b + c (fused on the AVX levels).
    fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// |a|.
    fn abs(a: Self::V) -> Self::V;
    /// max(a, b); `b` if either is NaN (x86 `maxps`).
    fn max(a: Self::V, b: Self::V) -> Self::V;
    /// min(a, b); `b` if either is NaN (x86 `minps`).
    fn min(a: Self::V, b: Self::V) -> Self::V;
    /// `1/√a` for positive normal lanes: AVX-512 `vrsqrt14ps` + one Newton step (≤ 2 ulp), AVX2
    /// `vrsqrtps` + one Newton step (≈ 2–3 ulp), portable `1/sqrt` (exact). Used where an exact square
    /// root and division per parameter would make the divider the bottleneck (docs/algorithms/obgd.md (O6)–(O10);
    /// docs/algorithms/adam.md).
    fn rsqrt(a: Self::V) -> Self::V;
    /// `1/a` for positive normal lanes (hardware estimate + one Newton step on AVX, exact portable).
    fn recip(a: Self::V) -> Self::V;
    /// Sum of the lanes in a fixed pairwise order.
    fn reduce(a: Self::V) -> f32;
    /// Scalar multiply-add with this ISA's rounding.
    #[inline(always)]
    fn fma1(a: f32, b: f32, c: f32) -> f32 {
        if Self::FUSED { a.mul_add(b, c) } else { a * b + c }
    }
}

/// Baseline code: 8 lanes of plain arithmetic (whatever the compiler makes of it), exact `1/sqrt`.
#[derive(Debug, Clone, Copy)]
pub struct Portable;

/// Portable "vector".
type P8 = [f32; 8];

#[inline(always)]
fn map2(a: P8, b: P8, f: impl Fn(f32, f32) -> f32) -> P8 {
    core::array::from_fn(|i| f(a[i], b[i]))
}

impl Simd for Portable {
    type V = P8;
    const LANES: usize = 8;
    const FUSED: bool = false;
    #[inline(always)]
    fn splat(x: f32) -> P8 {
        [x; 8]
    }
    #[inline(always)]
    fn load(s: &[f32]) -> P8 {
        s[..8].try_into().expect("8 lanes")
    }
    #[inline(always)]
    fn load_partial(s: &[f32]) -> P8 {
        let mut v = [0.0; 8];
        v[..s.len()].copy_from_slice(s);
        v
    }
    #[inline(always)]
    fn store(v: P8, s: &mut [f32]) {
        s[..8].copy_from_slice(&v);
    }
    #[inline(always)]
    fn store_partial(v: P8, s: &mut [f32]) {
        let n = s.len();
        s.copy_from_slice(&v[..n]);
    }
    #[inline(always)]
    fn add(a: P8, b: P8) -> P8 {
        map2(a, b, |x, y| x + y)
    }
    #[inline(always)]
    fn sub(a: P8, b: P8) -> P8 {
        map2(a, b, |x, y| x - y)
    }
    #[inline(always)]
    fn mul(a: P8, b: P8) -> P8 {
        map2(a, b, |x, y| x * y)
    }
    #[inline(always)]
    fn div(a: P8, b: P8) -> P8 {
        map2(a, b, |x, y| x / y)
    }
    #[inline(always)]
    fn fma(a: P8, b: P8, c: P8) -> P8 {
        core::array::from_fn(|i| a[i] * b[i] + c[i])
    }
    #[inline(always)]
    fn abs(a: P8) -> P8 {
        a.map(f32::abs)
    }
    #[inline(always)]
    fn max(a: P8, b: P8) -> P8 {
        // As `maxps`: the second operand unless a > b (so b when either is NaN, and for ±0).
        map2(a, b, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    fn min(a: P8, b: P8) -> P8 {
        // As `minps`.
        map2(a, b, |a, b| if a < b { a } else { b })
    }
    #[inline(always)]
    fn rsqrt(a: P8) -> P8 {
        a.map(|x| 1.0 / x.sqrt())
    }
    #[inline(always)]
    fn recip(a: P8) -> P8 {
        a.map(|x| 1.0 / x)
    }
    #[inline(always)]
    fn reduce(a: P8) -> f32 {
        ((a[0] + a[4]) + (a[2] + a[6])) + ((a[1] + a[5]) + (a[3] + a[7]))
    }
}

#[cfg(target_arch = "x86_64")]
pub use x86::{Avx2, Avx512};

/// AVX-512 (placeholder off x86-64; never selected there).
#[cfg(not(target_arch = "x86_64"))]
pub type Avx512 = Portable;
/// AVX2 (placeholder off x86-64; never selected there).
#[cfg(not(target_arch = "x86_64"))]
pub type Avx2 = Portable;

#[cfg(target_arch = "x86_64")]
mod x86 {
    use core::arch::x86_64::*;

    use super::Simd;

    /// AVX-512F: 16 lanes. Only instantiated inside functions compiled with AVX-512 enabled.
    #[derive(Debug, Clone, Copy)]
    pub struct Avx512;

    // SAFETY (for every `unsafe` below): `Avx512` methods run only inside `multiversion!`'s
    // `avx512f` function (or tests that checked support); loads/stores stay within the slice — full
    // ones after a length check, partial ones under a mask of `len` lanes (masked lanes never fault).
    impl Simd for Avx512 {
        type V = __m512;
        const LANES: usize = 16;
        const FUSED: bool = true;
        #[inline(always)]
        fn splat(x: f32) -> __m512 {
            unsafe { _mm512_set1_ps(x) }
        }
        #[inline(always)]
        fn load(s: &[f32]) -> __m512 {
            assert!(s.len() >= 16);
            unsafe { _mm512_loadu_ps(s.as_ptr()) }
        }
        #[inline(always)]
        fn load_partial(s: &[f32]) -> __m512 {
            assert!(s.len() < 16);
            unsafe { _mm512_maskz_loadu_ps(((1u32 << s.len()) - 1) as __mmask16, s.as_ptr()) }
        }
        #[inline(always)]
        fn store(v: __m512, s: &mut [f32]) {
            assert!(s.len() >= 16);
            unsafe { _mm512_storeu_ps(s.as_mut_ptr(), v) }
        }
        #[inline(always)]
        fn store_partial(v: __m512, s: &mut [f32]) {
            assert!(s.len() < 16);
            unsafe { _mm512_mask_storeu_ps(s.as_mut_ptr(), ((1u32 << s.len()) - 1) as __mmask16, v) }
        }
        #[inline(always)]
        fn add(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_add_ps(a, b) }
        }
        #[inline(always)]
        fn sub(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_sub_ps(a, b) }
        }
        #[inline(always)]
        fn mul(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_mul_ps(a, b) }
        }
        #[inline(always)]
        fn div(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_div_ps(a, b) }
        }
        #[inline(always)]
        fn fma(a: __m512, b: __m512, c: __m512) -> __m512 {
            unsafe { _mm512_fmadd_ps(a, b, c) }
        }
        #[inline(always)]
        fn abs(a: __m512) -> __m512 {
            unsafe { _mm512_abs_ps(a) }
        }
        #[inline(always)]
        fn max(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_max_ps(a, b) }
        }
        #[inline(always)]
        fn min(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_min_ps(a, b) }
        }
        #[inline(always)]
        fn rsqrt(a: __m512) -> __m512 {
            unsafe {
                let r = _mm512_rsqrt14_ps(a);
                // Newton: r' = r·(1.5 − (a/2)·r²)
                let t =
                    _mm512_fnmadd_ps(_mm512_mul_ps(a, _mm512_set1_ps(0.5)), _mm512_mul_ps(r, r), _mm512_set1_ps(1.5));
                _mm512_mul_ps(r, t)
            }
        }
        #[inline(always)]
        fn recip(a: __m512) -> __m512 {
            unsafe {
                let r = _mm512_rcp14_ps(a);
                // Newton: r' = r·(2 − a·r)
                _mm512_mul_ps(r, _mm512_fnmadd_ps(a, r, _mm512_set1_ps(2.0)))
            }
        }
        #[inline(always)]
        fn reduce(a: __m512) -> f32 {
            unsafe {
                let h = _mm256_add_ps(_mm512_castps512_ps256(a), _mm512_extractf32x8_ps::<1>(a));
                let q = _mm_add_ps(_mm256_castps256_ps128(h), _mm256_extractf128_ps::<1>(h));
                let d = _mm_add_ps(q, _mm_movehl_ps(q, q));
                _mm_cvtss_f32(_mm_add_ss(d, _mm_movehdup_ps(d)))
            }
        }
    }

    /// AVX2 + FMA: 8 lanes. Only instantiated inside functions compiled with AVX2 and FMA enabled.
    #[derive(Debug, Clone, Copy)]
    pub struct Avx2;

    #[inline(always)]
    fn mask8(n: usize) -> __m256i {
        // SAFETY: plain register arithmetic (AVX2 context, see below).
        unsafe { _mm256_cmpgt_epi32(_mm256_set1_epi32(n as i32), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7)) }
    }

    // SAFETY (for every `unsafe` below): as for `Avx512`, with the `avx2,fma` function.
    impl Simd for Avx2 {
        type V = __m256;
        const LANES: usize = 8;
        const FUSED: bool = true;
        #[inline(always)]
        fn splat(x: f32) -> __m256 {
            unsafe { _mm256_set1_ps(x) }
        }
        #[inline(always)]
        fn load(s: &[f32]) -> __m256 {
            assert!(s.len() >= 8);
            unsafe { _mm256_loadu_ps(s.as_ptr()) }
        }
        #[inline(always)]
        fn load_partial(s: &[f32]) -> __m256 {
            assert!(s.len() < 8);
            unsafe { _mm256_maskload_ps(s.as_ptr(), mask8(s.len())) }
        }
        #[inline(always)]
        fn store(v: __m256, s: &mut [f32]) {
            assert!(s.len() >= 8);
            unsafe { _mm256_storeu_ps(s.as_mut_ptr(), v) }
        }
        #[inline(always)]
        fn store_partial(v: __m256, s: &mut [f32]) {
            assert!(s.len() < 8);
            unsafe { _mm256_maskstore_ps(s.as_mut_ptr(), mask8(s.len()), v) }
        }
        #[inline(always)]
        fn add(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_add_ps(a, b) }
        }
        #[inline(always)]
        fn sub(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_sub_ps(a, b) }
        }
        #[inline(always)]
        fn mul(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_mul_ps(a, b) }
        }
        #[inline(always)]
        fn div(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_div_ps(a, b) }
        }
        #[inline(always)]
        fn fma(a: __m256, b: __m256, c: __m256) -> __m256 {
            unsafe { _mm256_fmadd_ps(a, b, c) }
        }
        #[inline(always)]
        fn abs(a: __m256) -> __m256 {
            unsafe { _mm256_andnot_ps(_mm256_set1_ps(-0.0), a) }
        }
        #[inline(always)]
        fn max(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_max_ps(a, b) }
        }
        #[inline(always)]
        fn min(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_min_ps(a, b) }
        }
        #[inline(always)]
        fn rsqrt(a: __m256) -> __m256 {
            unsafe {
                let r = _mm256_rsqrt_ps(a);
                let t =
                    _mm256_fnmadd_ps(_mm256_mul_ps(a, _mm256_set1_ps(0.5)), _mm256_mul_ps(r, r), _mm256_set1_ps(1.5));
                _mm256_mul_ps(r, t)
            }
        }
        #[inline(always)]
        fn recip(a: __m256) -> __m256 {
            unsafe {
                let r = _mm256_rcp_ps(a);
                _mm256_mul_ps(r, _mm256_fnmadd_ps(a, r, _mm256_set1_ps(2.0)))
            }
        }
        #[inline(always)]
        fn reduce(a: __m256) -> f32 {
            unsafe {
                let q = _mm_add_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps::<1>(a));
                let d = _mm_add_ps(q, _mm_movehl_ps(q, q));
                _mm_cvtss_f32(_mm_add_ss(d, _mm_movehdup_ps(d)))
            }
        }
    }
}

/// While alive, the current thread treats denormal inputs as zero and flushes denormal results to
/// zero (x86 MXCSR DAZ|FTZ); the previous mode is restored on drop. Eligibility traces decay
/// geometrically (`z ← γλ z`) through the denormal range, where every operation costs ~100 cycles
/// (docs/architecture.md, "Kernels"), and a trace that is flushed to zero instead changes no result that matters.
/// A no-op on other architectures.
pub struct FlushDenormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

#[cfg(target_arch = "x86_64")]
const MXCSR_FTZ_DAZ: u32 = 0x8040;

impl FlushDenormals {
    /// Switch the current thread to flush-to-zero / denormals-are-zero.
    #[allow(clippy::new_without_default)]
    pub fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let saved = read_mxcsr();
            if saved & MXCSR_FTZ_DAZ != MXCSR_FTZ_DAZ {
                write_mxcsr(saved | MXCSR_FTZ_DAZ);
            }
            Self { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Self {}
    }

    /// Switch the current thread for good (for threads the learner owns).
    pub fn set_for_this_thread() {
        #[cfg(target_arch = "x86_64")]
        write_mxcsr(read_mxcsr() | MXCSR_FTZ_DAZ);
    }

    /// Whether the current thread flushes denormals.
    pub fn active() -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            read_mxcsr() & MXCSR_FTZ_DAZ == MXCSR_FTZ_DAZ
        }
        #[cfg(not(target_arch = "x86_64"))]
        false
    }
}

impl Drop for FlushDenormals {
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        if read_mxcsr() != self.saved {
            write_mxcsr(self.saved);
        }
    }
}

#[cfg(target_arch = "x86_64")]
fn read_mxcsr() -> u32 {
    let mut v: u32 = 0;
    // SAFETY: `stmxcsr` stores the 32-bit MXCSR register to the given address, nothing else.
    unsafe { core::arch::asm!("stmxcsr [{}]", in(reg) &mut v, options(nostack, preserves_flags)) };
    v
}

#[cfg(target_arch = "x86_64")]
fn write_mxcsr(v: u32) {
    // SAFETY: `ldmxcsr` loads MXCSR from the given address; only rounding/flush/exception-mask bits
    // are changed by our callers (DAZ|FTZ), which affect floating-point results only.
    unsafe { core::arch::asm!("ldmxcsr [{}]", in(reg) &v, options(nostack, preserves_flags)) };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guard_sets_and_restores() {
        let before = FlushDenormals::active();
        {
            let _g = FlushDenormals::new();
            if cfg!(target_arch = "x86_64") {
                assert!(FlushDenormals::active());
                let tiny = std::hint::black_box(f32::MIN_POSITIVE);
                assert_eq!(std::hint::black_box(tiny * 0.5), 0.0, "denormal result must flush to zero");
            }
        }
        assert_eq!(FlushDenormals::active(), before);
    }

    fn rel_err(a: f32, b: f64) -> f64 {
        ((a as f64 - b) / b).abs()
    }

    crate::multiversion!(
        fn approx[](x: &[f32], r: &mut [f32], q: &mut [f32]) -> () = approx_impl[]
    );

    #[inline(always)]
    fn approx_impl<S: Simd>(x: &[f32], r: &mut [f32], q: &mut [f32]) {
        let l = S::LANES;
        for i in (0..x.len()).step_by(l) {
            let v = S::load(&x[i..]);
            S::store(S::rsqrt(v), &mut r[i..]);
            S::store(S::recip(v), &mut q[i..]);
        }
    }

    /// Asked for code this CPU cannot run, a kernel panics instead of executing it. Checked in a
    /// process of its own whose detection is capped at the portable code ([`ISA_CAP_VAR`]), so that
    /// it holds on any host.
    #[test]
    fn an_unsupported_isa_panics_instead_of_running() {
        let name = "simd::tests::an_unsupported_isa_panics_instead_of_running";
        if std::env::var_os(ISA_CAP_VAR).is_none() {
            let out = std::process::Command::new(std::env::current_exe().unwrap())
                .args(["--exact", name, "--nocapture", "--test-threads", "1"])
                .env(ISA_CAP_VAR, "portable")
                .output()
                .unwrap();
            let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
            assert!(out.status.success() && text.contains("1 passed"), "{text}");
            return;
        }
        assert_eq!(Isa::detect(), Isa::Portable, "{ISA_CAP_VAR} caps detection");
        let err = Isa::Avx2.checked().expect_err("avx2 is beyond the cap");
        assert!(err.to_string().contains(ISA_CAP_VAR), "{err}");
        let isa = Isa::Avx2;
        let xs = vec![1.0f32; 64];
        let (mut r, mut q) = (vec![0.0; 64], vec![0.0; 64]);
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| approx(isa, &xs, &mut r, &mut q)));
        let message = outcome.expect_err("an unsupported ISA ran");
        let message = message.downcast_ref::<String>().expect("a formatted panic message");
        assert!(message.contains(isa.name()) && message.contains("does not support"), "{message}");
    }

    #[test]
    fn approximations_are_close_on_every_isa() {
        let xs: Vec<f32> = (0..2400).map(|i| 1e-12f32 * 1.03f32.powi(i)).collect();
        for isa in [Isa::Portable, Isa::Avx2, Isa::Avx512] {
            if !isa.is_supported() {
                continue;
            }
            let (mut r, mut q) = (vec![0.0; xs.len()], vec![0.0; xs.len()]);
            approx(isa, &xs, &mut r, &mut q);
            for i in 0..xs.len() {
                let exact = 1.0 / (xs[i] as f64).sqrt();
                assert!(rel_err(r[i], exact) < 4e-7, "{isa:?} rsqrt({}) = {} vs {exact}", xs[i], r[i]);
                assert!(rel_err(q[i], 1.0 / xs[i] as f64) < 4e-7, "{isa:?} recip({})", xs[i]);
            }
        }
    }
}
