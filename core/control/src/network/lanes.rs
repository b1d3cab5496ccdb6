//! A few-operation vector abstraction for the network's passes (inference here, training in
//! `handeye-train`): one implementation per [`super::Simd`] path, so that the same generic code
//! is compiled to AVX-512 (`__m512d`, 8 lanes), AVX2 + FMA (`__m256d`, 4 lanes) or plain
//! two-lane Rust ([`Pair`], which the compiler maps to SSE2 or NEON registers), and the
//! `tanh` of [`super::fast_tanh`] is the same approximation on every path.
//!
//! Every method is `unsafe`: the caller must run on a CPU with the implementation's features
//! (the x86-64 ones are compiled with `#[target_feature]` and must be called from code that
//! either checked the CPU or is itself compiled for those features), and pointers must be
//! valid for [`Lanes::N`] reads or writes.
#![allow(clippy::missing_safety_doc)]

/// A vector of [`Lanes::N`] `f64`.
pub trait Lanes: Copy {
    /// Lanes.
    const N: usize;
    /// Every lane `x`.
    unsafe fn splat(x: f64) -> Self;
    /// N values from `p` (no alignment needed).
    unsafe fn load(p: *const f64) -> Self;
    /// N values to `p` (no alignment needed).
    unsafe fn store(self, p: *mut f64);
    /// Lane-wise `self + b`.
    unsafe fn add(self, b: Self) -> Self;
    /// Lane-wise `self − b`.
    unsafe fn sub(self, b: Self) -> Self;
    /// Lane-wise `self · b`.
    unsafe fn mul(self, b: Self) -> Self;
    /// Lane-wise `self / b`.
    unsafe fn div(self, b: Self) -> Self;
    /// Lane-wise `self · b + c`, fused where the path has FMA.
    unsafe fn madd(self, b: Self, c: Self) -> Self;
    /// Lane-wise `max(self, b)`; a NaN in `b` is returned as is.
    unsafe fn max(self, b: Self) -> Self;
    /// Lane-wise |self|.
    unsafe fn abs(self) -> Self;
    /// Lane-wise magnitude of `self` with the sign of `sign`.
    unsafe fn copysign(self, sign: Self) -> Self;
    /// Lane-wise 2^k where `self` holds k in the low bits of its mantissa (the `SHIFT` trick
    /// of [`tanh`]): the bits of `self` plus 1023, shifted into the exponent field.
    unsafe fn exp2_bits(self) -> Self;
    /// The lanes summed, in lane order as a pairwise tree.
    unsafe fn sum(self) -> f64;
}

/// [`super::fast_tanh`] on every lane (same constants and scheme; with FMA on the fused paths).
#[inline(always)]
pub unsafe fn tanh<V: Lanes>(x: V) -> V {
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    const LOG2_E: f64 = std::f64::consts::LOG2_E;
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    let s = V::splat;
    let y = V::splat(-2.0).mul(x.abs());
    let y = s(-40.0).max(y);
    let kd = y.madd(s(LOG2_E), s(SHIFT));
    let k = kd.sub(s(SHIFT));
    let nk = s(0.0).sub(k);
    let r = nk.madd(s(LN2_LO), nk.madd(s(LN2_HI), y));
    let r2 = r.mul(r);
    let r4 = r2.mul(r2);
    let r8 = r4.mul(r4);
    let q0 = s(1.0).add(r);
    let q1 = r.madd(s(1.0 / 6.0), s(1.0 / 2.0));
    let q2 = r.madd(s(1.0 / 120.0), s(1.0 / 24.0));
    let q3 = r.madd(s(1.0 / 5_040.0), s(1.0 / 720.0));
    let q4 = r.madd(s(1.0 / 362_880.0), s(1.0 / 40_320.0));
    let q5 = r.madd(s(1.0 / 39_916_800.0), s(1.0 / 3_628_800.0));
    let q6 = r.madd(s(1.0 / 6_227_020_800.0), s(1.0 / 479_001_600.0));
    let t0 = q3.madd(r2, q2).madd(r4, q1.madd(r2, q0));
    let t1 = q6.madd(r4, q5.madd(r2, q4));
    let p = t1.madd(r8, t0);
    let e = p.mul(kd.exp2_bits());
    s(1.0).sub(e).div(s(1.0).add(e)).copysign(x)
}

/// Two plain `f64` lanes; `FMA` selects `f64::mul_add` (only fast where the target has FMA:
/// aarch64) or a separate multiply and add (the portable path, bit-reproducible everywhere).
#[derive(Clone, Copy)]
pub struct Pair<const FMA: bool>([f64; 2]);

impl<const FMA: bool> Pair<FMA> {
    #[inline(always)]
    fn map2(self, b: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        Pair([f(self.0[0], b.0[0]), f(self.0[1], b.0[1])])
    }
}

impl<const FMA: bool> Lanes for Pair<FMA> {
    const N: usize = 2;
    #[inline(always)]
    unsafe fn splat(x: f64) -> Self {
        Pair([x; 2])
    }
    #[inline(always)]
    unsafe fn load(p: *const f64) -> Self {
        Pair(unsafe { [*p, *p.add(1)] })
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f64) {
        unsafe {
            *p = self.0[0];
            *p.add(1) = self.0[1];
        }
    }
    #[inline(always)]
    unsafe fn add(self, b: Self) -> Self {
        self.map2(b, |a, b| a + b)
    }
    #[inline(always)]
    unsafe fn sub(self, b: Self) -> Self {
        self.map2(b, |a, b| a - b)
    }
    #[inline(always)]
    unsafe fn mul(self, b: Self) -> Self {
        self.map2(b, |a, b| a * b)
    }
    #[inline(always)]
    unsafe fn div(self, b: Self) -> Self {
        self.map2(b, |a, b| a / b)
    }
    #[inline(always)]
    unsafe fn madd(self, b: Self, c: Self) -> Self {
        let f = |a: f64, b: f64, c: f64| super::madd::<FMA>(a, b, c);
        Pair([f(self.0[0], b.0[0], c.0[0]), f(self.0[1], b.0[1], c.0[1])])
    }
    #[inline(always)]
    unsafe fn max(self, b: Self) -> Self {
        self.map2(b, |a, b| if b < a { a } else { b })
    }
    #[inline(always)]
    unsafe fn abs(self) -> Self {
        Pair(self.0.map(f64::abs))
    }
    #[inline(always)]
    unsafe fn copysign(self, sign: Self) -> Self {
        self.map2(sign, f64::copysign)
    }
    #[inline(always)]
    unsafe fn exp2_bits(self) -> Self {
        Pair(
            self.0
                .map(|v| f64::from_bits(v.to_bits().wrapping_add(1023) << 52)),
        )
    }
    #[inline(always)]
    unsafe fn sum(self) -> f64 {
        self.0[0] + self.0[1]
    }
}

#[cfg(target_arch = "x86_64")]
pub use x86::{Avx2, Avx512};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::Lanes;
    use std::arch::x86_64::*;

    /// Four lanes of AVX2 with FMA.
    #[derive(Clone, Copy)]
    pub struct Avx2(__m256d);

    impl Lanes for Avx2 {
        const N: usize = 4;
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn splat(x: f64) -> Self {
            Avx2(_mm256_set1_pd(x))
        }
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn load(p: *const f64) -> Self {
            Avx2(unsafe { _mm256_loadu_pd(p) })
        }
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn store(self, p: *mut f64) {
            unsafe { _mm256_storeu_pd(p, self.0) }
        }
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn add(self, b: Self) -> Self {
            Avx2(_mm256_add_pd(self.0, b.0))
        }
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn sub(self, b: Self) -> Self {
            Avx2(_mm256_sub_pd(self.0, b.0))
        }
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn mul(self, b: Self) -> Self {
            Avx2(_mm256_mul_pd(self.0, b.0))
        }
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn div(self, b: Self) -> Self {
            Avx2(_mm256_div_pd(self.0, b.0))
        }
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn madd(self, b: Self, c: Self) -> Self {
            Avx2(_mm256_fmadd_pd(self.0, b.0, c.0))
        }
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn max(self, b: Self) -> Self {
            // maxpd returns its second operand when either is NaN.
            Avx2(_mm256_max_pd(self.0, b.0))
        }
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn abs(self) -> Self {
            Avx2(_mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0))
        }
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn copysign(self, sign: Self) -> Self {
            let m = _mm256_set1_pd(-0.0);
            Avx2(_mm256_or_pd(
                _mm256_andnot_pd(m, self.0),
                _mm256_and_pd(m, sign.0),
            ))
        }
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn exp2_bits(self) -> Self {
            let b = _mm256_castpd_si256(self.0);
            let b = _mm256_slli_epi64::<52>(_mm256_add_epi64(b, _mm256_set1_epi64x(1023)));
            Avx2(_mm256_castsi256_pd(b))
        }
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn sum(self) -> f64 {
            let lo = _mm256_castpd256_pd128(self.0);
            let hi = _mm256_extractf128_pd::<1>(self.0);
            // (l0 + l2) + (l1 + l3)
            let s = _mm_add_pd(lo, hi);
            _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)))
        }
    }

    /// Eight lanes of AVX-512F.
    #[derive(Clone, Copy)]
    pub struct Avx512(__m512d);

    impl Lanes for Avx512 {
        const N: usize = 8;
        #[inline]
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn splat(x: f64) -> Self {
            Avx512(_mm512_set1_pd(x))
        }
        #[inline]
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn load(p: *const f64) -> Self {
            Avx512(unsafe { _mm512_loadu_pd(p) })
        }
        #[inline]
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn store(self, p: *mut f64) {
            unsafe { _mm512_storeu_pd(p, self.0) }
        }
        #[inline]
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn add(self, b: Self) -> Self {
            Avx512(_mm512_add_pd(self.0, b.0))
        }
        #[inline]
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn sub(self, b: Self) -> Self {
            Avx512(_mm512_sub_pd(self.0, b.0))
        }
        #[inline]
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn mul(self, b: Self) -> Self {
            Avx512(_mm512_mul_pd(self.0, b.0))
        }
        #[inline]
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn div(self, b: Self) -> Self {
            Avx512(_mm512_div_pd(self.0, b.0))
        }
        #[inline]
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn madd(self, b: Self, c: Self) -> Self {
            Avx512(_mm512_fmadd_pd(self.0, b.0, c.0))
        }
        #[inline]
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn max(self, b: Self) -> Self {
            Avx512(_mm512_max_pd(self.0, b.0))
        }
        #[inline]
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn abs(self) -> Self {
            Avx512(_mm512_abs_pd(self.0))
        }
        #[inline]
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn copysign(self, sign: Self) -> Self {
            let m = _mm512_set1_epi64(i64::MIN);
            let a = _mm512_castpd_si512(self.0);
            let s = _mm512_castpd_si512(sign.0);
            let r = _mm512_or_si512(_mm512_andnot_si512(m, a), _mm512_and_si512(m, s));
            Avx512(_mm512_castsi512_pd(r))
        }
        #[inline]
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn exp2_bits(self) -> Self {
            let b = _mm512_castpd_si512(self.0);
            let b = _mm512_slli_epi64::<52>(_mm512_add_epi64(b, _mm512_set1_epi64(1023)));
            Avx512(_mm512_castsi512_pd(b))
        }
        #[inline]
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn sum(self) -> f64 {
            let lo = _mm512_castpd512_pd256(self.0);
            let hi = _mm512_extractf64x4_pd::<1>(self.0);
            Avx2(_mm256_add_pd(lo, hi)).sum()
        }
    }
}
