//! Two vectors as one of twice the lanes, for the trainer's forward pass on the paths with
//! fewer than its 8 logical lanes (`batch::LANES`): every operation is applied to both halves,
//! so each lane computes exactly what it computes in one vector of the wider path, and
//! [`Lanes::sum`] adds the halves lane-wise before the half's own pairwise sum, the tree of the
//! 8-lane AVX-512 vector.

use handeye_control::network::lanes::Lanes;

/// Lanes 0..N in `.0`, N..2N in `.1` (N = `V::N`).
#[derive(Clone, Copy)]
pub(crate) struct Twice<V>(V, V);

impl<V: Lanes> Lanes for Twice<V> {
    const N: usize = 2 * V::N;
    #[inline(always)]
    unsafe fn splat(x: f64) -> Self {
        unsafe { Twice(V::splat(x), V::splat(x)) }
    }
    #[inline(always)]
    unsafe fn load(p: *const f64) -> Self {
        unsafe { Twice(V::load(p), V::load(p.add(V::N))) }
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f64) {
        unsafe {
            self.0.store(p);
            self.1.store(p.add(V::N));
        }
    }
    #[inline(always)]
    unsafe fn add(self, b: Self) -> Self {
        unsafe { Twice(self.0.add(b.0), self.1.add(b.1)) }
    }
    #[inline(always)]
    unsafe fn sub(self, b: Self) -> Self {
        unsafe { Twice(self.0.sub(b.0), self.1.sub(b.1)) }
    }
    #[inline(always)]
    unsafe fn mul(self, b: Self) -> Self {
        unsafe { Twice(self.0.mul(b.0), self.1.mul(b.1)) }
    }
    #[inline(always)]
    unsafe fn div(self, b: Self) -> Self {
        unsafe { Twice(self.0.div(b.0), self.1.div(b.1)) }
    }
    #[inline(always)]
    unsafe fn madd(self, b: Self, c: Self) -> Self {
        unsafe { Twice(self.0.madd(b.0, c.0), self.1.madd(b.1, c.1)) }
    }
    #[inline(always)]
    unsafe fn max(self, b: Self) -> Self {
        unsafe { Twice(self.0.max(b.0), self.1.max(b.1)) }
    }
    #[inline(always)]
    unsafe fn abs(self) -> Self {
        unsafe { Twice(self.0.abs(), self.1.abs()) }
    }
    #[inline(always)]
    unsafe fn copysign(self, sign: Self) -> Self {
        unsafe { Twice(self.0.copysign(sign.0), self.1.copysign(sign.1)) }
    }
    #[inline(always)]
    unsafe fn exp2_bits(self) -> Self {
        unsafe { Twice(self.0.exp2_bits(), self.1.exp2_bits()) }
    }
    #[inline(always)]
    unsafe fn sum(self) -> f64 {
        unsafe { self.0.add(self.1).sum() }
    }
}
