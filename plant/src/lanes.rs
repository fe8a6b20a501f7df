//! Four `f64` lanes, one per tyre (FL, FR, RL, RR), for the vehicle derivative.
//!
//! The four tyre evaluations of a derivative do the same arithmetic on different data, so they
//! are written once on [`F4`] (structure of arrays). On x86-64, `F4` is two SSE2 registers
//! (SSE2 is part of the base x86-64 target, so the intrinsics are safe to call and no target
//! flag is needed; in a function compiled for AVX2 they become 3-operand VEX instructions);
//! elsewhere it is a plain array ([`portable`]), which the tests also check against.
//! Every operation is the IEEE operation of the scalar code applied per lane (no fused
//! multiply-add, no reassociation; branches become selects that compute both sides and keep
//! one), so a lane gives exactly the bits the scalar formula gives.

use core::ops::{Add, Div, Mul, Neg, Sub};

#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
pub use sse2::{F4, M4};

#[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
pub use portable::{F4, M4};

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
}
