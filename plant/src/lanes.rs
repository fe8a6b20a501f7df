//! Four `f64` lanes, one per tyre (FL, FR, RL, RR), for the vehicle derivative.
//!
//! The four tyre evaluations of a derivative do the same arithmetic on different data, so they
//! are written once (structure of arrays), generic over the lane type ([`Lanes`], [`Mask`]) and
//! an instruction-set value ([`Isa`]) that makes the lanes:
//! * [`Base`] with [`F4`]: on x86-64 two SSE2 registers (SSE2 is part of the base target, so no
//!   target flag is needed), elsewhere a plain array ([`portable`]);
//! * [`Avx`] with [`F4x`] (x86-64): one 256-bit AVX register, half the instructions. The CPU is
//!   asked at run time ([`Avx::detect`]); the vehicle step then runs in a function compiled with
//!   `#[target_feature(enable = "avx,avx2")]`, so the binary still runs on any x86-64.
//!
//! [`F4`] is also the storage type of lane data (tyre coefficients), loaded into the lane type
//! of the instruction set in use. Every operation is the IEEE operation of the scalar code
//! applied per lane (no fused multiply-add, no reassociation; branches become selects that
//! compute both sides and keep one), so every lane type gives exactly the bits the scalar
//! formula gives; the tests check each against the portable lanes bit for bit.

use core::ops::{Add, Div, Mul, Neg, Sub};

#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
pub use sse2::{F4, M4};

#[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
pub use portable::{F4, M4};

#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
pub use avx::{Avx, F4x, M4x};

/// The per-lane operations the lane code (tyres, `atan`/`sin`, the vehicle derivative) is
/// written with, so that it can be compiled for several instruction sets: [`F4`] (SSE2 or the
/// plain array) and, on x86-64, [`F4x`] (one AVX register). Every implementation does the
/// same IEEE operation per lane, so all of them give the same bits.
pub trait Lanes:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    /// The per-lane condition type.
    type M: Mask<Self>;
    /// |x| per lane.
    fn abs(self) -> Self;
    /// Square root per lane.
    fn sqrt(self) -> Self;
    /// `if self > o { self } else { o }` per lane.
    fn max(self, o: Self) -> Self;
    /// `if self < o { self } else { o }` per lane.
    fn min(self, o: Self) -> Self;
    /// `self < o` per lane.
    fn lt(self, o: Self) -> Self::M;
    /// `self <= o` per lane.
    fn le(self, o: Self) -> Self::M;
    /// `self > o` per lane.
    fn gt(self, o: Self) -> Self::M;
    /// `self >= o` per lane.
    fn ge(self, o: Self) -> Self::M;
    /// NaN lanes.
    fn is_nan(self) -> Self::M;
    /// `f64::signum` per lane.
    fn signum(self) -> Self;
    /// `f64::exp` per lane.
    fn exp(self) -> Self;
    /// Replaces the lanes in `m` by `f(lane)`.
    fn fix_lanes(self, m: Self::M, f: impl Fn(f64) -> f64) -> Self;
    /// The lanes.
    fn to_array(self) -> [f64; 4];
    /// As the storage type [`F4`] (same lanes).
    fn store(self) -> F4;
}

/// Per-lane conditions of a [`Lanes`] type `F`.
pub trait Mask<F>: Copy {
    /// `if self { a } else { b }` per lane.
    fn select(self, a: F, b: F) -> F;
    /// `if self { -x } else { x }` per lane.
    fn negate(self, x: F) -> F;
    /// Whether any lane is set.
    fn any(self) -> bool;
    /// Whether every lane is set.
    fn all(self) -> bool;
    /// Lane-wise or.
    fn or(self, o: Self) -> Self;
    /// As the storage type [`M4`].
    fn store(self) -> M4;
}

/// An instruction set for the lane code, as a value: the only way to make its lanes (constants,
/// arrays, loads of stored [`F4`]). For an optional instruction set the value is the proof that
/// the CPU has it (see [`Avx::detect`]), so holding lanes of that type is proof too.
pub trait Isa: Copy {
    /// The lane type.
    type F: Lanes;
    /// All lanes `v`.
    fn splat(self, v: f64) -> Self::F;
    /// From lanes.
    fn lanes(self, a: [f64; 4]) -> Self::F;
    /// From the storage type.
    fn load(self, v: F4) -> Self::F;
    /// A stored condition.
    fn load_mask(self, m: M4) -> <Self::F as Lanes>::M;
}

/// The baseline instruction set of the target: lanes are [`F4`] (SSE2 on x86-64).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Base;

impl Isa for Base {
    type F = F4;
    #[inline(always)]
    fn splat(self, v: f64) -> F4 {
        F4::splat(v)
    }
    #[inline(always)]
    fn lanes(self, a: [f64; 4]) -> F4 {
        F4::new(a)
    }
    #[inline(always)]
    fn load(self, v: F4) -> F4 {
        v
    }
    #[inline(always)]
    fn load_mask(self, m: M4) -> M4 {
        m
    }
}

impl Lanes for F4 {
    type M = M4;
    #[inline(always)]
    fn abs(self) -> F4 {
        F4::abs(self)
    }
    #[inline(always)]
    fn sqrt(self) -> F4 {
        F4::sqrt(self)
    }
    #[inline(always)]
    fn max(self, o: F4) -> F4 {
        F4::max(self, o)
    }
    #[inline(always)]
    fn min(self, o: F4) -> F4 {
        F4::min(self, o)
    }
    #[inline(always)]
    fn lt(self, o: F4) -> M4 {
        F4::lt(self, o)
    }
    #[inline(always)]
    fn le(self, o: F4) -> M4 {
        F4::le(self, o)
    }
    #[inline(always)]
    fn gt(self, o: F4) -> M4 {
        F4::gt(self, o)
    }
    #[inline(always)]
    fn ge(self, o: F4) -> M4 {
        F4::ge(self, o)
    }
    #[inline(always)]
    fn is_nan(self) -> M4 {
        F4::is_nan(self)
    }
    #[inline(always)]
    fn signum(self) -> F4 {
        F4::signum(self)
    }
    #[inline(always)]
    fn exp(self) -> F4 {
        F4::exp(self)
    }
    #[inline(always)]
    fn fix_lanes(self, m: M4, f: impl Fn(f64) -> f64) -> F4 {
        F4::fix_lanes(self, m, f)
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 4] {
        F4::to_array(self)
    }
    #[inline(always)]
    fn store(self) -> F4 {
        self
    }
}

impl Mask<F4> for M4 {
    #[inline(always)]
    fn select(self, a: F4, b: F4) -> F4 {
        M4::select(self, a, b)
    }
    #[inline(always)]
    fn negate(self, x: F4) -> F4 {
        M4::negate(self, x)
    }
    #[inline(always)]
    fn any(self) -> bool {
        M4::any(self)
    }
    #[inline(always)]
    fn all(self) -> bool {
        M4::all(self)
    }
    #[inline(always)]
    fn or(self, o: M4) -> M4 {
        M4::or(self, o)
    }
    #[inline(always)]
    fn store(self) -> M4 {
        self
    }
}

macro_rules! common_impls {
    () => {
        impl Default for F4 {
            #[inline(always)]
            fn default() -> F4 {
                F4::splat(0.0)
            }
        }
        impl PartialEq for F4 {
            fn eq(&self, o: &F4) -> bool {
                self.to_array() == o.to_array()
            }
        }
        impl core::fmt::Debug for F4 {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                write!(f, "F4({:?})", self.to_array())
            }
        }
        impl Default for M4 {
            #[inline(always)]
            fn default() -> M4 {
                M4::from_bools([false; 4])
            }
        }
        impl PartialEq for M4 {
            fn eq(&self, o: &M4) -> bool {
                (0..4).all(|i| self.get(i) == o.get(i))
            }
        }
        impl core::fmt::Debug for M4 {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                write!(f, "M4({:?})", [0, 1, 2, 3].map(|i| self.get(i)))
            }
        }
        impl F4 {
            /// Lane `i`.
            #[inline(always)]
            pub fn lane(self, i: usize) -> f64 {
                self.to_array()[i]
            }

            /// `f64::exp` per lane (the standard library's, lane by lane).
            #[inline(always)]
            pub fn exp(self) -> F4 {
                F4::new(self.to_array().map(f64::exp))
            }

            /// Replaces the lanes in `m` by `f(lane)` (for rare fallbacks).
            #[inline(always)]
            pub fn fix_lanes(self, m: M4, f: impl Fn(f64) -> f64) -> F4 {
                let mut a = self.to_array();
                for (i, v) in a.iter_mut().enumerate() {
                    if m.get(i) {
                        *v = f(*v);
                    }
                }
                F4::new(a)
            }
        }
        impl Add<F4> for f64 {
            type Output = F4;
            #[inline(always)]
            fn add(self, o: F4) -> F4 {
                F4::splat(self) + o
            }
        }
        impl Sub<F4> for f64 {
            type Output = F4;
            #[inline(always)]
            fn sub(self, o: F4) -> F4 {
                F4::splat(self) - o
            }
        }
        impl Mul<F4> for f64 {
            type Output = F4;
            #[inline(always)]
            fn mul(self, o: F4) -> F4 {
                F4::splat(self) * o
            }
        }
        impl Div<F4> for f64 {
            type Output = F4;
            #[inline(always)]
            fn div(self, o: F4) -> F4 {
                F4::splat(self) / o
            }
        }
        impl Add<f64> for F4 {
            type Output = F4;
            #[inline(always)]
            fn add(self, o: f64) -> F4 {
                self + F4::splat(o)
            }
        }
        impl Sub<f64> for F4 {
            type Output = F4;
            #[inline(always)]
            fn sub(self, o: f64) -> F4 {
                self - F4::splat(o)
            }
        }
        impl Mul<f64> for F4 {
            type Output = F4;
            #[inline(always)]
            fn mul(self, o: f64) -> F4 {
                self * F4::splat(o)
            }
        }
        impl Div<f64> for F4 {
            type Output = F4;
            #[inline(always)]
            fn div(self, o: f64) -> F4 {
                self / F4::splat(o)
            }
        }
    };
}

/// SSE2 implementation: two `__m128d` per quantity.
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
pub mod sse2 {
    use super::*;
    use core::arch::x86_64::*;

    /// Four `f64` lanes.
    #[derive(Clone, Copy)]
    pub struct F4(__m128d, __m128d);

    /// A per-lane condition (all-ones bit mask = true), as packed compares produce it.
    #[derive(Clone, Copy)]
    pub struct M4(__m128d, __m128d);

    common_impls!();

    macro_rules! op2 {
        ($a:expr, $b:expr, $f:ident) => {
            // SAFETY: SSE2 is enabled (cfg), the intrinsic only computes.
            unsafe { F4($f($a.0, $b.0), $f($a.1, $b.1)) }
        };
    }
    macro_rules! cmp2 {
        ($a:expr, $b:expr, $f:ident) => {
            // SAFETY: SSE2 is enabled (cfg), the intrinsic only computes.
            unsafe { M4($f($a.0, $b.0), $f($a.1, $b.1)) }
        };
    }

    impl F4 {
        /// From lanes.
        #[inline(always)]
        pub fn new(a: [f64; 4]) -> F4 {
            // SAFETY: SSE2 is enabled (cfg); the intrinsics only compute on registers.
            unsafe { F4(_mm_set_pd(a[1], a[0]), _mm_set_pd(a[3], a[2])) }
        }

        /// Lanes 0-1 and 2-3 (for the AVX lanes).
        #[inline(always)]
        pub(crate) fn halves(self) -> (__m128d, __m128d) {
            (self.0, self.1)
        }

        /// From lanes 0-1 and 2-3.
        #[inline(always)]
        pub(crate) fn from_halves(lo: __m128d, hi: __m128d) -> F4 {
            F4(lo, hi)
        }

        /// All lanes `v`.
        #[inline(always)]
        pub fn splat(v: f64) -> F4 {
            // SAFETY: SSE2 is enabled (cfg); the intrinsics only compute on registers.
            unsafe { F4(_mm_set1_pd(v), _mm_set1_pd(v)) }
        }

        /// The lanes.
        #[inline(always)]
        pub fn to_array(self) -> [f64; 4] {
            // SAFETY: SSE2 is enabled (cfg); the intrinsics only compute on registers.
            unsafe {
                [
                    _mm_cvtsd_f64(self.0),
                    _mm_cvtsd_f64(_mm_unpackhi_pd(self.0, self.0)),
                    _mm_cvtsd_f64(self.1),
                    _mm_cvtsd_f64(_mm_unpackhi_pd(self.1, self.1)),
                ]
            }
        }

        /// |x| per lane (sign bit cleared, as `f64::abs`).
        #[inline(always)]
        pub fn abs(self) -> F4 {
            // SAFETY: SSE2 is enabled (cfg); the intrinsics only compute on registers.
            unsafe {
                let m = _mm_set1_pd(-0.0);
                F4(_mm_andnot_pd(m, self.0), _mm_andnot_pd(m, self.1))
            }
        }

        /// Square root per lane (correctly rounded, as `f64::sqrt`).
        #[inline(always)]
        pub fn sqrt(self) -> F4 {
            // SAFETY: SSE2 is enabled (cfg); the intrinsics only compute on registers.
            unsafe { F4(_mm_sqrt_pd(self.0), _mm_sqrt_pd(self.1)) }
        }

        /// `if self > o { self } else { o }` per lane: `f64::max` when `o` is not NaN.
        #[inline(always)]
        pub fn max(self, o: F4) -> F4 {
            op2!(self, o, _mm_max_pd)
        }

        /// `if self < o { self } else { o }` per lane: `f64::min` when `o` is not NaN.
        #[inline(always)]
        pub fn min(self, o: F4) -> F4 {
            op2!(self, o, _mm_min_pd)
        }

        /// `self < o` per lane.
        #[inline(always)]
        pub fn lt(self, o: F4) -> M4 {
            cmp2!(self, o, _mm_cmplt_pd)
        }

        /// `self <= o` per lane.
        #[inline(always)]
        pub fn le(self, o: F4) -> M4 {
            cmp2!(self, o, _mm_cmple_pd)
        }

        /// `self > o` per lane.
        #[inline(always)]
        pub fn gt(self, o: F4) -> M4 {
            cmp2!(self, o, _mm_cmpgt_pd)
        }

        /// `self >= o` per lane.
        #[inline(always)]
        pub fn ge(self, o: F4) -> M4 {
            cmp2!(self, o, _mm_cmpge_pd)
        }

        /// NaN lanes.
        #[inline(always)]
        pub fn is_nan(self) -> M4 {
            cmp2!(self, self, _mm_cmpunord_pd)
        }

        /// `f64::signum` per lane (1 with the sign of x; NaN for NaN).
        #[inline(always)]
        pub fn signum(self) -> F4 {
            // SAFETY: SSE2 is enabled (cfg); the intrinsics only compute on registers.
            unsafe {
                let sign = _mm_set1_pd(-0.0);
                let one = _mm_set1_pd(1.0);
                let s = F4(
                    _mm_or_pd(_mm_and_pd(sign, self.0), one),
                    _mm_or_pd(_mm_and_pd(sign, self.1), one),
                );
                self.is_nan().select(F4::splat(f64::NAN), s)
            }
        }
    }

    impl M4 {
        /// Lanes 0-1 and 2-3 (for the AVX lanes).
        #[inline(always)]
        pub(crate) fn halves(self) -> (__m128d, __m128d) {
            (self.0, self.1)
        }

        /// From lanes 0-1 and 2-3.
        #[inline(always)]
        pub(crate) fn from_halves(lo: __m128d, hi: __m128d) -> M4 {
            M4(lo, hi)
        }

        /// From one flag per lane.
        #[inline(always)]
        pub fn from_bools(b: [bool; 4]) -> M4 {
            // SAFETY: SSE2 is enabled (cfg); the intrinsics only compute on registers.
            unsafe {
                let m = |c: bool| if c { f64::from_bits(u64::MAX) } else { 0.0 };
                M4(_mm_set_pd(m(b[1]), m(b[0])), _mm_set_pd(m(b[3]), m(b[2])))
            }
        }

        #[inline(always)]
        fn bits(self) -> i32 {
            // SAFETY: SSE2 is enabled (cfg); the intrinsics only compute on registers.
            unsafe { _mm_movemask_pd(self.0) | (_mm_movemask_pd(self.1) << 2) }
        }

        /// Lane `i` set.
        #[inline(always)]
        pub fn get(self, i: usize) -> bool {
            self.bits() & (1 << i) != 0
        }

        /// Whether any lane is set.
        #[inline(always)]
        pub fn any(self) -> bool {
            self.bits() != 0
        }

        /// Whether every lane is set.
        #[inline(always)]
        pub fn all(self) -> bool {
            self.bits() == 0b1111
        }

        /// Lane-wise or.
        #[inline(always)]
        pub fn or(self, o: M4) -> M4 {
            // SAFETY: SSE2 is enabled (cfg); the intrinsics only compute on registers.
            unsafe { M4(_mm_or_pd(self.0, o.0), _mm_or_pd(self.1, o.1)) }
        }

        /// `if self { -x } else { x }` per lane (the sign bit flipped where set).
        #[inline(always)]
        pub fn negate(self, x: F4) -> F4 {
            // SAFETY: SSE2 is enabled (cfg); the intrinsics only compute on registers.
            unsafe {
                let s = _mm_set1_pd(-0.0);
                F4(
                    _mm_xor_pd(x.0, _mm_and_pd(self.0, s)),
                    _mm_xor_pd(x.1, _mm_and_pd(self.1, s)),
                )
            }
        }

        /// `if self { a } else { b }` per lane (bitwise: exactly the bits of `a` or `b`).
        #[inline(always)]
        pub fn select(self, a: F4, b: F4) -> F4 {
            // SAFETY: SSE2 is enabled (cfg); the intrinsics only compute on registers.
            unsafe {
                F4(
                    _mm_or_pd(_mm_and_pd(self.0, a.0), _mm_andnot_pd(self.0, b.0)),
                    _mm_or_pd(_mm_and_pd(self.1, a.1), _mm_andnot_pd(self.1, b.1)),
                )
            }
        }
    }

    macro_rules! binop {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl $tr for F4 {
                type Output = F4;
                #[inline(always)]
                fn $f(self, o: F4) -> F4 {
                    op2!(self, o, $intr)
                }
            }
        };
    }
    binop!(Add, add, _mm_add_pd);
    binop!(Sub, sub, _mm_sub_pd);
    binop!(Mul, mul, _mm_mul_pd);
    binop!(Div, div, _mm_div_pd);

    impl Neg for F4 {
        type Output = F4;
        #[inline(always)]
        fn neg(self) -> F4 {
            // SAFETY: SSE2 is enabled (cfg); the intrinsics only compute on registers.
            unsafe {
                let m = _mm_set1_pd(-0.0);
                F4(_mm_xor_pd(m, self.0), _mm_xor_pd(m, self.1))
            }
        }
    }
}

/// AVX implementation: one `__m256d` per quantity, for code compiled with
/// `#[target_feature(enable = "avx,avx2")]` and run only after [`Avx::detect`].
///
/// Soundness: AVX instructions may run only on a CPU that has them. An [`Avx`] value exists only
/// if detection found AVX and AVX2, and every [`F4x`]/[`M4x`] is made either from an `Avx` or from
/// another `F4x`/`M4x`, so any value of these types proves the CPU supports their instructions.
/// No fused multiply-add: `avx2` does not enable `fma`, and LLVM does not contract on its own.
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
pub mod avx {
    use super::*;
    use core::arch::x86_64::*;

    /// Proof that the CPU has AVX and AVX2 (only [`Avx::detect`] makes one).
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct Avx(());

    impl Avx {
        /// `Some` if the CPU has AVX and AVX2 (runtime detection; the standard library caches it).
        pub fn detect() -> Option<Avx> {
            (std::is_x86_feature_detected!("avx") && std::is_x86_feature_detected!("avx2"))
                .then_some(Avx(()))
        }
    }

    /// Four `f64` lanes in one AVX register.
    #[derive(Clone, Copy)]
    pub struct F4x(__m256d);

    /// A per-lane condition (all-ones bit mask = true), as packed compares produce it.
    #[derive(Clone, Copy)]
    pub struct M4x(__m256d);

    /// Runs AVX intrinsics.
    macro_rules! avx {
        ($e:expr) => {
            // SAFETY: a value of `Avx`, `F4x` or `M4x` is at hand, which exists only after
            // `Avx::detect` found AVX and AVX2 (module doc), so the CPU supports the
            // instructions; the intrinsics only compute on registers.
            unsafe { $e }
        };
    }

    impl F4x {
        #[inline(always)]
        fn with_lanes(self, a: [f64; 4]) -> F4x {
            F4x(avx!(_mm256_set_pd(a[3], a[2], a[1], a[0])))
        }

        #[inline(always)]
        fn splat_like(self, v: f64) -> F4x {
            F4x(avx!(_mm256_set1_pd(v)))
        }

        /// Lane `i`.
        #[inline(always)]
        pub fn lane(self, i: usize) -> f64 {
            Lanes::to_array(self)[i]
        }
    }

    impl Isa for Avx {
        type F = F4x;
        #[inline(always)]
        fn splat(self, v: f64) -> F4x {
            F4x(avx!(_mm256_set1_pd(v)))
        }
        #[inline(always)]
        fn lanes(self, a: [f64; 4]) -> F4x {
            F4x(avx!(_mm256_set_pd(a[3], a[2], a[1], a[0])))
        }
        #[inline(always)]
        fn load(self, v: F4) -> F4x {
            let (lo, hi) = v.halves();
            F4x(avx!(_mm256_set_m128d(hi, lo)))
        }
        #[inline(always)]
        fn load_mask(self, m: M4) -> M4x {
            let (lo, hi) = m.halves();
            M4x(avx!(_mm256_set_m128d(hi, lo)))
        }
    }

    macro_rules! op {
        ($a:expr, $b:expr, $f:ident) => {
            F4x(avx!($f($a.0, $b.0)))
        };
    }
    macro_rules! cmp {
        ($a:expr, $b:expr, $p:ident) => {
            // The ordered, signalling predicates are those of SSE2's cmplt/cmple/...
            M4x(avx!(_mm256_cmp_pd::<$p>($a.0, $b.0)))
        };
    }

    impl Lanes for F4x {
        type M = M4x;
        #[inline(always)]
        fn abs(self) -> F4x {
            F4x(avx!(_mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0)))
        }
        #[inline(always)]
        fn sqrt(self) -> F4x {
            F4x(avx!(_mm256_sqrt_pd(self.0)))
        }
        #[inline(always)]
        fn max(self, o: F4x) -> F4x {
            op!(self, o, _mm256_max_pd)
        }
        #[inline(always)]
        fn min(self, o: F4x) -> F4x {
            op!(self, o, _mm256_min_pd)
        }
        #[inline(always)]
        fn lt(self, o: F4x) -> M4x {
            cmp!(self, o, _CMP_LT_OS)
        }
        #[inline(always)]
        fn le(self, o: F4x) -> M4x {
            cmp!(self, o, _CMP_LE_OS)
        }
        #[inline(always)]
        fn gt(self, o: F4x) -> M4x {
            cmp!(self, o, _CMP_GT_OS)
        }
        #[inline(always)]
        fn ge(self, o: F4x) -> M4x {
            cmp!(self, o, _CMP_GE_OS)
        }
        #[inline(always)]
        fn is_nan(self) -> M4x {
            cmp!(self, self, _CMP_UNORD_Q)
        }
        #[inline(always)]
        fn signum(self) -> F4x {
            let s = F4x(avx!(_mm256_or_pd(
                _mm256_and_pd(_mm256_set1_pd(-0.0), self.0),
                _mm256_set1_pd(1.0)
            )));
            self.is_nan().select(self.splat_like(f64::NAN), s)
        }
        #[inline(always)]
        fn exp(self) -> F4x {
            self.with_lanes(Lanes::to_array(self).map(f64::exp))
        }
        #[inline(always)]
        fn fix_lanes(self, m: M4x, f: impl Fn(f64) -> f64) -> F4x {
            let mut a = Lanes::to_array(self);
            let bits = m.bits();
            for (i, v) in a.iter_mut().enumerate() {
                if bits & (1 << i) != 0 {
                    *v = f(*v);
                }
            }
            self.with_lanes(a)
        }
        #[inline(always)]
        fn to_array(self) -> [f64; 4] {
            // SAFETY: both types are 32 bytes of plain data, any bit pattern valid for either.
            unsafe { core::mem::transmute::<__m256d, [f64; 4]>(self.0) }
        }
        #[inline(always)]
        fn store(self) -> F4 {
            avx!(F4::from_halves(
                _mm256_castpd256_pd128(self.0),
                _mm256_extractf128_pd::<1>(self.0)
            ))
        }
    }

    impl M4x {
        #[inline(always)]
        fn bits(self) -> i32 {
            avx!(_mm256_movemask_pd(self.0))
        }

        /// Lane `i` set.
        #[inline(always)]
        pub fn get(self, i: usize) -> bool {
            self.bits() & (1 << i) != 0
        }
    }

    impl Mask<F4x> for M4x {
        #[inline(always)]
        fn select(self, a: F4x, b: F4x) -> F4x {
            // Every lane of a mask is all ones or all zeros, so the sign-bit blend takes
            // exactly the bits of `a` or of `b`, as SSE2's and/andnot/or does.
            F4x(avx!(_mm256_blendv_pd(b.0, a.0, self.0)))
        }
        #[inline(always)]
        fn negate(self, x: F4x) -> F4x {
            F4x(avx!(_mm256_xor_pd(
                x.0,
                _mm256_and_pd(self.0, _mm256_set1_pd(-0.0))
            )))
        }
        #[inline(always)]
        fn any(self) -> bool {
            self.bits() != 0
        }
        #[inline(always)]
        fn all(self) -> bool {
            self.bits() == 0b1111
        }
        #[inline(always)]
        fn or(self, o: M4x) -> M4x {
            M4x(avx!(_mm256_or_pd(self.0, o.0)))
        }
        #[inline(always)]
        fn store(self) -> M4 {
            avx!(M4::from_halves(
                _mm256_castpd256_pd128(self.0),
                _mm256_extractf128_pd::<1>(self.0)
            ))
        }
    }

    macro_rules! binop {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl $tr for F4x {
                type Output = F4x;
                #[inline(always)]
                fn $f(self, o: F4x) -> F4x {
                    op!(self, o, $intr)
                }
            }
            impl $tr<f64> for F4x {
                type Output = F4x;
                #[inline(always)]
                fn $f(self, o: f64) -> F4x {
                    op!(self, self.splat_like(o), $intr)
                }
            }
        };
    }
    binop!(Add, add, _mm256_add_pd);
    binop!(Sub, sub, _mm256_sub_pd);
    binop!(Mul, mul, _mm256_mul_pd);
    binop!(Div, div, _mm256_div_pd);

    impl Neg for F4x {
        type Output = F4x;
        #[inline(always)]
        fn neg(self) -> F4x {
            F4x(avx!(_mm256_xor_pd(_mm256_set1_pd(-0.0), self.0)))
        }
    }

    impl core::fmt::Debug for F4x {
        fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
            write!(f, "F4x({:?})", Lanes::to_array(*self))
        }
    }
}

/// Plain-array implementation (any target), lane by lane with the scalar operators.
pub mod portable {
    use super::*;

    /// Four `f64` lanes.
    #[derive(Clone, Copy)]
    pub struct F4([f64; 4]);

    /// A per-lane condition.
    #[derive(Clone, Copy)]
    pub struct M4([bool; 4]);

    common_impls!();

    #[inline(always)]
    fn zip(a: F4, b: F4, f: impl Fn(f64, f64) -> f64) -> F4 {
        F4([0, 1, 2, 3].map(|i| f(a.0[i], b.0[i])))
    }

    #[inline(always)]
    fn test(a: F4, b: F4, f: impl Fn(f64, f64) -> bool) -> M4 {
        M4([0, 1, 2, 3].map(|i| f(a.0[i], b.0[i])))
    }

    impl F4 {
        /// From lanes.
        #[inline(always)]
        pub fn new(a: [f64; 4]) -> F4 {
            F4(a)
        }

        /// All lanes `v`.
        #[inline(always)]
        pub fn splat(v: f64) -> F4 {
            F4([v; 4])
        }

        /// The lanes.
        #[inline(always)]
        pub fn to_array(self) -> [f64; 4] {
            self.0
        }

        /// |x| per lane.
        #[inline(always)]
        pub fn abs(self) -> F4 {
            F4(self.0.map(f64::abs))
        }

        /// Square root per lane.
        #[inline(always)]
        pub fn sqrt(self) -> F4 {
            F4(self.0.map(f64::sqrt))
        }

        /// `if self > o { self } else { o }` per lane: `f64::max` when `o` is not NaN.
        #[inline(always)]
        pub fn max(self, o: F4) -> F4 {
            zip(self, o, |a, b| if a > b { a } else { b })
        }

        /// `if self < o { self } else { o }` per lane: `f64::min` when `o` is not NaN.
        #[inline(always)]
        pub fn min(self, o: F4) -> F4 {
            zip(self, o, |a, b| if a < b { a } else { b })
        }

        /// `self < o` per lane.
        #[inline(always)]
        pub fn lt(self, o: F4) -> M4 {
            test(self, o, |a, b| a < b)
        }

        /// `self <= o` per lane.
        #[inline(always)]
        pub fn le(self, o: F4) -> M4 {
            test(self, o, |a, b| a <= b)
        }

        /// `self > o` per lane.
        #[inline(always)]
        pub fn gt(self, o: F4) -> M4 {
            test(self, o, |a, b| a > b)
        }

        /// `self >= o` per lane.
        #[inline(always)]
        pub fn ge(self, o: F4) -> M4 {
            test(self, o, |a, b| a >= b)
        }

        /// NaN lanes.
        #[inline(always)]
        pub fn is_nan(self) -> M4 {
            M4(self.0.map(f64::is_nan))
        }

        /// `f64::signum` per lane.
        #[inline(always)]
        pub fn signum(self) -> F4 {
            F4(self.0.map(f64::signum))
        }
    }

    impl M4 {
        /// From one flag per lane.
        #[inline(always)]
        pub fn from_bools(b: [bool; 4]) -> M4 {
            M4(b)
        }

        /// Lane `i` set.
        #[inline(always)]
        pub fn get(self, i: usize) -> bool {
            self.0[i]
        }

        /// Whether any lane is set.
        #[inline(always)]
        pub fn any(self) -> bool {
            self.0.iter().any(|&b| b)
        }

        /// Whether every lane is set.
        #[inline(always)]
        pub fn all(self) -> bool {
            self.0.iter().all(|&b| b)
        }

        /// Lane-wise or.
        #[inline(always)]
        pub fn or(self, o: M4) -> M4 {
            M4([0, 1, 2, 3].map(|i| self.0[i] | o.0[i]))
        }

        /// `if self { a } else { b }` per lane.
        #[inline(always)]
        pub fn select(self, a: F4, b: F4) -> F4 {
            F4([0, 1, 2, 3].map(|i| if self.0[i] { a.0[i] } else { b.0[i] }))
        }

        /// `if self { -x } else { x }` per lane.
        #[inline(always)]
        pub fn negate(self, x: F4) -> F4 {
            F4([0, 1, 2, 3].map(|i| if self.0[i] { -x.0[i] } else { x.0[i] }))
        }
    }

    macro_rules! binop {
        ($tr:ident, $f:ident, $op:tt) => {
            impl $tr for F4 {
                type Output = F4;
                #[inline(always)]
                fn $f(self, o: F4) -> F4 {
                    zip(self, o, |a, b| a $op b)
                }
            }
        };
    }
    binop!(Add, add, +);
    binop!(Sub, sub, -);
    binop!(Mul, mul, *);
    binop!(Div, div, /);

    impl Neg for F4 {
        type Output = F4;
        #[inline(always)]
        fn neg(self) -> F4 {
            F4(self.0.map(|a| -a))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::portable as p;
    use super::{F4, M4};

    /// Values that exercise signs, zeros, NaN, infinities and subnormals.
    const V: [f64; 12] = [
        0.0,
        -0.0,
        1.0,
        -2.5,
        1e-310,
        -1e-310,
        3.0e300,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
        0.1,
        -7.25,
    ];

    fn same(a: F4, b: p::F4) -> bool {
        let (a, b) = (a.to_array(), b.to_array());
        (0..4).all(|i| a[i].to_bits() == b[i].to_bits())
    }

    #[test]
    fn packed_lanes_match_the_portable_ones_bit_for_bit() {
        for i in 0..V.len() {
            for j in 0..V.len() {
                let x = [V[i], V[j], V[(i + 3) % 12], V[(j + 5) % 12]];
                let y = [V[j], V[i], V[(i + 7) % 12], V[(j + 1) % 12]];
                let (a, b) = (F4::new(x), F4::new(y));
                let (pa, pb) = (p::F4::new(x), p::F4::new(y));
                assert!(same(a + b, pa + pb));
                assert!(same(a - b, pa - pb));
                assert!(same(a * b, pa * pb));
                assert!(same(a / b, pa / pb));
                assert!(same(-a, -pa));
                assert!(same(a.abs(), pa.abs()));
                assert!(same(a.sqrt(), pa.sqrt()));
                assert!(same(a.max(b), pa.max(pb)));
                assert!(same(a.min(b), pa.min(pb)));
                assert!(same(a.signum(), pa.signum()));
                assert!(same(a.exp(), pa.exp()));
                for (m, pm) in [
                    (a.lt(b), pa.lt(pb)),
                    (a.le(b), pa.le(pb)),
                    (a.gt(b), pa.gt(pb)),
                    (a.ge(b), pa.ge(pb)),
                    (a.is_nan(), pa.is_nan()),
                ] {
                    assert!(same(m.select(a, b), pm.select(pa, pb)));
                    assert!(same(m.negate(a), pm.negate(pa)));
                    assert!(same(m.negate(a), pm.select(-pa, pa)));
                    assert_eq!(m.any(), pm.any());
                    assert_eq!(m.all(), pm.all());
                    for k in 0..4 {
                        assert_eq!(m.get(k), pm.get(k));
                    }
                }
                let m = M4::from_bools([true, false, false, true]);
                assert!(same(
                    m.select(a, b),
                    p::M4::from_bools([true, false, false, true]).select(pa, pb)
                ));
            }
        }
        // The scalar forms the lanes stand for.
        for x in V {
            assert_eq!(
                F4::splat(x).signum().lane(2).to_bits(),
                x.signum().to_bits()
            );
            if !x.is_nan() {
                assert_eq!(F4::splat(x).max(F4::splat(1e-9)).lane(0), x.max(1e-9));
                assert_eq!(F4::splat(x).min(F4::splat(1.0)).lane(3), x.min(1.0));
            }
            assert_eq!(F4::splat(x).max(F4::splat(1e-9)).lane(0), x.max(1e-9));
        }
    }

    /// Every operation of the generic lanes of `isa` against the portable lanes, bit for bit.
    fn generic_lanes_match_the_portable_ones<I: super::Isa>(isa: I) {
        use super::{Lanes, Mask};
        let same = |a: I::F, b: p::F4| {
            let (a, b) = (a.to_array(), b.to_array());
            (0..4).all(|i| a[i].to_bits() == b[i].to_bits())
        };
        for i in 0..V.len() {
            for j in 0..V.len() {
                let x = [V[i], V[j], V[(i + 3) % 12], V[(j + 5) % 12]];
                let y = [V[j], V[i], V[(i + 7) % 12], V[(j + 1) % 12]];
                let (a, b) = (isa.lanes(x), isa.lanes(y));
                let (pa, pb) = (p::F4::new(x), p::F4::new(y));
                assert!(same(a + b, pa + pb));
                assert!(same(a - b, pa - pb));
                assert!(same(a * b, pa * pb));
                assert!(same(a / b, pa / pb));
                assert!(same(a + y[1], pa + y[1]));
                assert!(same(a - y[1], pa - y[1]));
                assert!(same(a * y[1], pa * y[1]));
                assert!(same(a / y[1], pa / y[1]));
                assert!(same(isa.splat(x[2]) / b, x[2] / pb));
                assert!(same(-a, -pa));
                assert!(same(a.abs(), pa.abs()));
                assert!(same(a.sqrt(), pa.sqrt()));
                assert!(same(a.max(b), pa.max(pb)));
                assert!(same(a.min(b), pa.min(pb)));
                assert!(same(a.signum(), pa.signum()));
                assert!(same(a.exp(), pa.exp()));
                assert!(same(isa.load(F4::new(x)), pa));
                assert!(same(isa.load(a.store()), pa));
                for (m, pm) in [
                    (a.lt(b), pa.lt(pb)),
                    (a.le(b), pa.le(pb)),
                    (a.gt(b), pa.gt(pb)),
                    (a.ge(b), pa.ge(pb)),
                    (a.is_nan(), pa.is_nan()),
                    (a.lt(b).or(a.is_nan()), pa.lt(pb).or(pa.is_nan())),
                ] {
                    assert!(same(m.select(a, b), pm.select(pa, pb)));
                    assert!(same(m.negate(a), pm.negate(pa)));
                    assert!(same(
                        a.fix_lanes(m, |v| v * 3.0 + 1.0),
                        pa.fix_lanes(pm, |v| v * 3.0 + 1.0)
                    ));
                    assert_eq!(m.any(), pm.any());
                    assert_eq!(m.all(), pm.all());
                    let stored = m.store();
                    let reloaded = isa.load_mask(stored);
                    for k in 0..4 {
                        assert_eq!(stored.get(k), pm.get(k));
                    }
                    assert!(same(reloaded.select(a, b), pm.select(pa, pb)));
                }
            }
        }
    }

    #[test]
    fn baseline_lanes_through_the_traits_match_the_portable_ones() {
        generic_lanes_match_the_portable_ones(super::Base);
    }

    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    #[test]
    fn avx_lanes_match_the_portable_ones_bit_for_bit() {
        match super::Avx::detect() {
            Some(avx) => generic_lanes_match_the_portable_ones(avx),
            None => eprintln!("CPU without AVX2: AVX lanes not tested"),
        }
    }
}
