//! Lane types of the physics kernels (issue #16): each kernel — the Glauert
//! induced-velocity solve and rotor speed/torque (`sortie_dynamics::rotor`), the flatness map
//! (`sortie_dynamics::flatness`), the trajectory's Taylor expansion (`sortie_trajectory`) — is
//! written once, generic over [`Lanes`]: `f64` is one lane (the scalar functions), [`F4`]
//! four lanes (`wide::f64x4`, packed SSE2 pairs or one AVX register).
//!
//! The four-lane entry points are compiled twice by run-time dispatch: a
//! `#[target_feature(enable = "avx")]` wrapper around the same `#[inline(always)]`
//! generic code where the CPU has AVX ([`avx`]), and the portable build otherwise.
//!
//! # Bit-identity by construction
//! Every lane operation is an IEEE operation per lane — `+ − × ÷ √`, comparisons,
//! selects, sign-bit negation and absolute value — with no FMA and no reassociation, so a
//! lane of [`F4`] gives the bits of the same code on `f64`. `max`/`min` are written with
//! comparisons and a select ([`Lanes::max`]), one definition for both lane types: the
//! result of `x.max(lo)` as `f64::max` compiles on x86-64 (`maxsd(lo, x)`, `lo` where `x`
//! is NaN). `wide`'s own `Neg` (`0 − x`, +0 for x = +0) and `max`/`min` are not used.
#![warn(missing_docs)]

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};
#[cfg(target_arch = "x86_64")]
use std::sync::atomic::{AtomicBool, Ordering};
use wide::{f64x4, CmpEq, CmpGe, CmpGt, CmpLe, CmpLt};

/// A lane type of the kernels: `f64` (one lane) or [`F4`] (four).
pub trait Lanes:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// Per-lane booleans.
    type Mask: Copy
        + BitAnd<Output = Self::Mask>
        + BitOr<Output = Self::Mask>
        + Not<Output = Self::Mask>;
    /// Number of lanes.
    const N: usize;
    /// `x` in every lane.
    fn splat(x: f64) -> Self;
    /// Lane `i`'s value from `f(i)`.
    fn from_fn(f: impl FnMut(usize) -> f64) -> Self;
    /// Lane `i`.
    fn lane(self, i: usize) -> f64;
    /// Mask lane `i` from `f(i)`.
    fn mask_from_fn(f: impl FnMut(usize) -> bool) -> Self::Mask;
    /// Mask lane `i`.
    fn mask_lane(m: Self::Mask, i: usize) -> bool;
    /// Whether every lane of `m` is set.
    fn all(m: Self::Mask) -> bool;
    /// IEEE square root.
    fn sqrt(self) -> Self;
    /// |x| (sign bit cleared).
    fn abs(self) -> Self;
    /// `self < o` (false where either is NaN).
    fn lt(self, o: Self) -> Self::Mask;
    /// `self > o`.
    fn gt(self, o: Self) -> Self::Mask;
    /// `self ≤ o`.
    fn le(self, o: Self) -> Self::Mask;
    /// `self ≥ o`.
    fn ge(self, o: Self) -> Self::Mask;
    /// `self == o`.
    fn eq(self, o: Self) -> Self::Mask;
    /// Whether the lane is NaN.
    fn is_nan(self) -> Self::Mask;
    /// Per lane: `if m { a } else { b }`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;

    /// `x.max(lo)` as `f64::max`: `lo` where `lo > x` or `x` is NaN, else `x`.
    #[inline(always)]
    fn max(self, lo: Self) -> Self {
        Self::select(lo.gt(self) | self.is_nan(), lo, self)
    }
    /// `x.min(hi)` as `f64::min`: `hi` where `hi < x` or `x` is NaN, else `x`.
    #[inline(always)]
    fn min(self, hi: Self) -> Self {
        Self::select(hi.lt(self) | self.is_nan(), hi, self)
    }
    /// `x.clamp(lo, hi)` as `f64::clamp` (lo ≤ hi): `lo` if `x < lo`, then `hi` if
    /// above `hi`.
    #[inline(always)]
    fn clamp(self, lo: Self, hi: Self) -> Self {
        let x = Self::select(self.lt(lo), lo, self);
        Self::select(x.gt(hi), hi, x)
    }
}

impl Lanes for f64 {
    type Mask = bool;
    const N: usize = 1;
    #[inline(always)]
    fn splat(x: f64) -> f64 {
        x
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> f64 {
        f(0)
    }
    #[inline(always)]
    fn lane(self, _: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn mask_from_fn(mut f: impl FnMut(usize) -> bool) -> bool {
        f(0)
    }
    #[inline(always)]
    fn mask_lane(m: bool, _: usize) -> bool {
        m
    }
    #[inline(always)]
    fn all(m: bool) -> bool {
        m
    }
    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> f64 {
        f64::abs(self)
    }
    #[inline(always)]
    fn lt(self, o: f64) -> bool {
        self < o
    }
    #[inline(always)]
    fn gt(self, o: f64) -> bool {
        self > o
    }
    #[inline(always)]
    fn le(self, o: f64) -> bool {
        self <= o
    }
    #[inline(always)]
    fn ge(self, o: f64) -> bool {
        self >= o
    }
    #[inline(always)]
    fn eq(self, o: f64) -> bool {
        self == o
    }
    #[inline(always)]
    fn is_nan(self) -> bool {
        f64::is_nan(self)
    }
    #[inline(always)]
    fn select(m: bool, a: f64, b: f64) -> f64 {
        if m {
            a
        } else {
            b
        }
    }
}

/// Four `f64` lanes (`wide::f64x4`) with IEEE negation.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(transparent)]
pub struct F4(f64x4);

/// Per-lane booleans of [`F4`]: all bits set or clear.
#[derive(Clone, Copy, Debug)]
#[repr(transparent)]
pub struct M4(f64x4);

impl F4 {
    /// The four lanes.
    #[inline(always)]
    pub fn new(a: [f64; 4]) -> F4 {
        F4(f64x4::new(a))
    }
    /// The four lanes as an array.
    #[inline(always)]
    pub fn to_array(self) -> [f64; 4] {
        self.0.to_array()
    }
}

macro_rules! f4_op {
    ($tr:ident, $f:ident) => {
        impl $tr for F4 {
            type Output = F4;
            #[inline(always)]
            fn $f(self, o: F4) -> F4 {
                F4($tr::$f(self.0, o.0))
            }
        }
    };
}
f4_op!(Add, add);
f4_op!(Sub, sub);
f4_op!(Mul, mul);
f4_op!(Div, div);

impl Neg for F4 {
    type Output = F4;
    /// The sign bit flipped, as `f64`'s `-x` (`wide`'s `-x` is `0 − x`).
    #[inline(always)]
    fn neg(self) -> F4 {
        F4(self.0 ^ f64x4::splat(-0.0))
    }
}

impl BitAnd for M4 {
    type Output = M4;
    #[inline(always)]
    fn bitand(self, o: M4) -> M4 {
        M4(self.0 & o.0)
    }
}
impl BitOr for M4 {
    type Output = M4;
    #[inline(always)]
    fn bitor(self, o: M4) -> M4 {
        M4(self.0 | o.0)
    }
}
impl Not for M4 {
    type Output = M4;
    #[inline(always)]
    fn not(self) -> M4 {
        M4(!self.0)
    }
}

impl Lanes for F4 {
    type Mask = M4;
    const N: usize = 4;
    #[inline(always)]
    fn splat(x: f64) -> F4 {
        F4(f64x4::splat(x))
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> F4 {
        F4::new([f(0), f(1), f(2), f(3)])
    }
    #[inline(always)]
    fn lane(self, i: usize) -> f64 {
        self.0.as_array_ref()[i]
    }
    #[inline(always)]
    fn mask_from_fn(mut f: impl FnMut(usize) -> bool) -> M4 {
        let b = |x: bool| f64::from_bits(if x { u64::MAX } else { 0 });
        M4(f64x4::new([b(f(0)), b(f(1)), b(f(2)), b(f(3))]))
    }
    #[inline(always)]
    fn mask_lane(m: M4, i: usize) -> bool {
        m.0.move_mask() & (1 << i) != 0
    }
    #[inline(always)]
    fn all(m: M4) -> bool {
        m.0.move_mask() == 0b1111
    }
    #[inline(always)]
    fn sqrt(self) -> F4 {
        F4(self.0.sqrt())
    }
    #[inline(always)]
    fn abs(self) -> F4 {
        F4(self.0 & f64x4::splat(f64::from_bits(!(1u64 << 63))))
    }
    #[inline(always)]
    fn lt(self, o: F4) -> M4 {
        M4(self.0.cmp_lt(o.0))
    }
    #[inline(always)]
    fn gt(self, o: F4) -> M4 {
        M4(self.0.cmp_gt(o.0))
    }
    #[inline(always)]
    fn le(self, o: F4) -> M4 {
        M4(self.0.cmp_le(o.0))
    }
    #[inline(always)]
    fn ge(self, o: F4) -> M4 {
        M4(self.0.cmp_ge(o.0))
    }
    #[inline(always)]
    fn eq(self, o: F4) -> M4 {
        M4(self.0.cmp_eq(o.0))
    }
    #[inline(always)]
    fn is_nan(self) -> M4 {
        M4(self.0.is_nan())
    }
    #[inline(always)]
    fn select(m: M4, a: F4, b: F4) -> F4 {
        F4(m.0.blend(a.0, b.0))
    }
}

/// Vectors of three lanes: the `v3` operations of `sortie_dynamics::flatness` on any lane type.
pub mod vec3 {
    use super::Lanes;

    /// a + b
    #[inline(always)]
    pub fn add<F: Lanes>(a: [F; 3], b: [F; 3]) -> [F; 3] {
        [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
    }
    /// a − b
    #[inline(always)]
    pub fn sub<F: Lanes>(a: [F; 3], b: [F; 3]) -> [F; 3] {
        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
    }
    /// k·a
    #[inline(always)]
    pub fn scale<F: Lanes>(a: [F; 3], k: F) -> [F; 3] {
        [k * a[0], k * a[1], k * a[2]]
    }
    /// a·b
    #[inline(always)]
    pub fn dot<F: Lanes>(a: [F; 3], b: [F; 3]) -> F {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }
    /// a × b
    #[inline(always)]
    pub fn cross<F: Lanes>(a: [F; 3], b: [F; 3]) -> [F; 3] {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    }
    /// ‖a‖
    #[inline(always)]
    pub fn norm<F: Lanes>(a: [F; 3]) -> F {
        dot(a, a).sqrt()
    }
    /// Elementwise product (diagonal matrix times vector).
    #[inline(always)]
    pub fn mul_elem<F: Lanes>(a: [F; 3], b: [F; 3]) -> [F; 3] {
        [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
    }
}

#[cfg(target_arch = "x86_64")]
static FORCE_PORTABLE: AtomicBool = AtomicBool::new(false);

/// **Test only**: makes the kernels' run-time dispatch ([`avx`]) take the portable
/// (non-AVX) build even on a CPU with AVX, so that tests on an AVX machine run that path
/// too and compare its bits with the AVX build. Both builds give the same bits, so a
/// test flipping this cannot change another test's results, only the path taken.
#[doc(hidden)]
pub fn force_portable_path_for_tests(portable: bool) {
    #[cfg(target_arch = "x86_64")]
    FORCE_PORTABLE.store(portable, Ordering::Relaxed);
    #[cfg(not(target_arch = "x86_64"))]
    let _ = portable;
}

/// Whether the kernels take their AVX build: the CPU has AVX (and
/// [`force_portable_path_for_tests`] is off).
#[inline(always)]
pub fn avx() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        !FORCE_PORTABLE.load(Ordering::Relaxed) && std::is_x86_feature_detected!("avx")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
