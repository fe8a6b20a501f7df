//! Branch-light `atan` and `sin` for the tyre formulas (the step's hot path: 20 `atan` and 8 `sin`
//! per vehicle derivative, four derivatives per step).
//!
//! `atan` is an odd degree-33 polynomial on [-1, 1] (no division; `pi/2 - atan(1/x)` outside);
//! `sin` reduces [-pi, pi] to [-pi/2, pi/2] and uses the Taylor polynomial to x^19 (truncation
//! 2.5e-16), falling back to `f64::sin` outside. Polynomials are evaluated by Estrin's scheme:
//! the step is latency-bound, and short dependency chains shorten it. Both are exactly odd, so
//! mirrored tyres stay exact mirror images. Accuracy against the standard library is checked by
//! the tests below (absolute error < 1e-14 for atan, < 1e-15 for sin). [`atan4`], [`sin4`] and
//! [`cos4`] do the same on the four tyre lanes ([`F4`]), and [`atan_lanes`], [`sin_lanes`],
//! [`cos_lanes`] on the lanes of any instruction set ([`Isa`]); all give the same bits per lane.

use crate::lanes::{Base, Isa, Lanes, Mask, F4};

/// Odd polynomial `atan(x) = x A(x^2)` on [-1, 1]: Chebyshev interpolation (degree 16 in x^2)
/// of `atan(sqrt z)/sqrt z`, converted to monomials; max error 6e-15.
const A: [f64; 17] = [
    0.999_999_999_999_990_6,
    -0.333_333_333_328_677,
    0.199_999_999_568_362,
    -0.142_857_126_486_580_25,
    0.111_110_778_613_830_6,
    -0.090_904_941_482_292_26,
    0.076_888_512_101_798_85,
    -0.066_463_695_543_568_65,
    0.057_950_654_637_191_77,
    -0.049_804_257_345_813_85,
    0.040_566_705_119_357_824,
    -0.029_660_483_890_706_125,
    0.018_273_576_655_808_615,
    -0.008_847_511_099_541_89,
    0.003_092_847_326_222_588,
    -0.000_685_216_749_415_678_2,
    7.165_530_148_674_46e-5,
];

/// `x A(x^2)` by Estrin's scheme (short dependency chains: the tyre formulas are latency-bound).
#[inline(always)]
fn atan_unit(x: f64) -> f64 {
    let z = x * x;
    let z2 = z * z;
    let z4 = z2 * z2;
    let z8 = z4 * z4;
    let p = |i: usize| A[i] + A[i + 1] * z;
    let q0 = p(0) + p(2) * z2;
    let q1 = p(4) + p(6) * z2;
    let q2 = p(8) + p(10) * z2;
    let q3 = p(12) + p(14) * z2;
    let r0 = q0 + q1 * z4;
    let r1 = q2 + q3 * z4;
    x * (r0 + r1 * z8 + A[16] * (z8 * z8))
}

/// Arc tangent \[rad\], |error| < 1e-14; no division for |x| <= 1 (the usual tyre arguments).
#[inline(always)]
pub fn atan(x: f64) -> f64 {
    let a = x.abs();
    let r = if a <= 1.0 {
        atan_unit(a)
    } else {
        core::f64::consts::FRAC_PI_2 - atan_unit(1.0 / a)
    };
    if x.is_nan() {
        x
    } else if x < 0.0 {
        -r
    } else {
        r
    }
}

/// Taylor coefficients (-1)^k/(2k+1)! of sin, k = 0..9.
const S: [f64; 10] = [
    1.0,
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
    1.0 / 355_687_428_096_000.0,
    -1.0 / 121_645_100_408_832_000.0,
];

/// Sine [-], |error| < 1e-15 on [-pi, pi] (reduced to [-pi/2, pi/2] by sin(pi - x) = sin x,
/// then Taylor to x^19, truncation 2.5e-16); the standard library outside.
#[inline(always)]
pub fn sin(x: f64) -> f64 {
    use core::f64::consts::{FRAC_PI_2, PI};
    let a = x.abs();
    if a.is_nan() || a > PI {
        return x.sin();
    }
    let r = if a > FRAC_PI_2 { PI - a } else { a };
    let z = r * r;
    let z2 = z * z;
    let z4 = z2 * z2;
    let p = |i: usize| S[i] + S[i + 1] * z;
    let q0 = p(0) + p(2) * z2;
    let q1 = p(4) + p(6) * z2;
    let v = r * (q0 + q1 * z4 + p(8) * (z4 * z4));
    if x < 0.0 {
        -v
    } else {
        v
    }
}

/// Cosine [-] as `sin(pi/2 - |x|)`, same accuracy, for |x| <= 3 pi/2; the standard library outside.
#[inline(always)]
pub fn cos(x: f64) -> f64 {
    let a = x.abs();
    if a.is_nan() || a > 1.5 * core::f64::consts::PI {
        return x.cos();
    }
    sin(core::f64::consts::FRAC_PI_2 - a)
}

/// [`atan`] on four lanes, bit for bit the scalar result in each lane (both ranges are computed
/// and selected when a lane is outside [-1, 1], the division `1/|x|` as one packed instruction).
#[inline(always)]
pub fn atan4(x: F4) -> F4 {
    atan_lanes(Base, x)
}

/// [`sin`] on four lanes, bit for bit the scalar result in each lane.
#[inline(always)]
pub fn sin4(x: F4) -> F4 {
    sin_lanes(Base, x)
}

/// [`cos`] on four lanes, bit for bit the scalar result in each lane.
#[inline(always)]
pub fn cos4(x: F4) -> F4 {
    cos_lanes(Base, x)
}

/// [`atan4`] for any lane instruction set (`isa` makes the constants).
#[inline(always)]
pub fn atan_lanes<I: Isa>(isa: I, x: I::F) -> I::F {
    let k = |v: f64| isa.splat(v);
    let a = x.abs();
    let inside = a.le(k(1.0));
    // The division only when a lane needs it (it is on the critical path).
    let t = if inside.all() {
        a
    } else {
        inside.select(a, k(1.0) / a)
    };
    let z = t * t;
    let z2 = z * z;
    let z4 = z2 * z2;
    let z8 = z4 * z4;
    let p = |i: usize| k(A[i]) + k(A[i + 1]) * z;
    let q0 = p(0) + p(2) * z2;
    let q1 = p(4) + p(6) * z2;
    let q2 = p(8) + p(10) * z2;
    let q3 = p(12) + p(14) * z2;
    let r0 = q0 + q1 * z4;
    let r1 = q2 + q3 * z4;
    let u = t * (r0 + r1 * z8 + k(A[16]) * (z8 * z8));
    let r = inside.select(u, k(core::f64::consts::FRAC_PI_2) - u);
    let r = x.lt(k(0.0)).negate(r);
    let nan = x.is_nan();
    if nan.any() {
        nan.select(x, r)
    } else {
        r
    }
}

/// [`sin4`] for any lane instruction set (a lane outside [-pi, pi] takes the standard library's
/// value, as the scalar version does).
#[inline(always)]
pub fn sin_lanes<I: Isa>(isa: I, x: I::F) -> I::F {
    use core::f64::consts::{FRAC_PI_2, PI};
    let k = |v: f64| isa.splat(v);
    let a = x.abs();
    let r = a.gt(k(FRAC_PI_2)).select(k(PI) - a, a);
    let z = r * r;
    let z2 = z * z;
    let z4 = z2 * z2;
    let p = |i: usize| k(S[i]) + k(S[i + 1]) * z;
    let q0 = p(0) + p(2) * z2;
    let q1 = p(4) + p(6) * z2;
    let v = r * (q0 + q1 * z4 + p(8) * (z4 * z4));
    let mut v = x.lt(k(0.0)).negate(v);
    // Rare (the tyre arguments stay within +-C pi/2 < pi): fix such lanes one by one.
    let outside = a.is_nan().or(a.gt(k(PI)));
    if outside.any() {
        v = outside.select(x.fix_lanes(outside, f64::sin), v);
    }
    v
}

/// [`cos4`] for any lane instruction set.
#[inline(always)]
pub fn cos_lanes<I: Isa>(isa: I, x: I::F) -> I::F {
    let a = x.abs();
    let mut v = sin_lanes(isa, isa.splat(core::f64::consts::FRAC_PI_2) - a);
    let outside = a.is_nan().or(a.gt(isa.splat(1.5 * core::f64::consts::PI)));
    if outside.any() {
        v = outside.select(x.fix_lanes(outside, f64::cos), v);
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atan_matches_std() {
        let mut worst = 0.0_f64;
        for i in -200_000..=200_000 {
            let x = i as f64 * 1e-4; // -20 .. 20
            worst = worst.max((atan(x) - x.atan()).abs());
            let big = x * 1e3;
            worst = worst.max((atan(big) - big.atan()).abs());
        }
        assert!(worst < 1e-14, "atan error {worst}");
        assert_eq!(atan(0.0), 0.0);
        assert!(atan(f64::NAN).is_nan());
        assert_eq!(atan(f64::INFINITY), core::f64::consts::FRAC_PI_2);
        for x in [0.3, 1.7, 55.0] {
            assert_eq!(atan(-x), -atan(x));
        }
    }

    #[test]
    fn sin_matches_std() {
        let mut worst = 0.0_f64;
        for i in -400_000..=400_000 {
            let x = i as f64 * 1e-5; // -4 .. 4, beyond pi uses the fallback
            worst = worst.max((sin(x) - x.sin()).abs());
        }
        assert!(worst < 1e-15, "sin error {worst}");
        assert!(sin(f64::NAN).is_nan());
        let mut worst_cos = 0.0_f64;
        for i in -600_000..=600_000 {
            let x = i as f64 * 1e-5; // -6 .. 6
            worst_cos = worst_cos.max((cos(x) - x.cos()).abs());
        }
        assert!(worst_cos < 1e-15, "cos error {worst_cos}");
        assert_eq!(sin(-1.25), -sin(1.25));
    }

    #[test]
    fn four_lane_versions_give_the_scalar_bits() {
        let specials = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            core::f64::consts::PI,
            -core::f64::consts::FRAC_PI_2,
            1e-300,
            7.0,
            -1e6,
        ];
        let mut xs: Vec<f64> = (-40_000..=40_000).map(|i| i as f64 * 1e-4).collect();
        xs.extend(specials);
        xs.extend((-2000..2000).map(|i| (i as f64 * 0.37).exp2().copysign(i as f64 - 0.5)));
        for c in xs.chunks(4) {
            let mut l = [0.3; 4];
            l[..c.len()].copy_from_slice(c);
            let (a, s, co) = (atan4(F4::new(l)), sin4(F4::new(l)), cos4(F4::new(l)));
            for (i, &x) in l.iter().enumerate() {
                assert_eq!(co.lane(i).to_bits(), cos(x).to_bits(), "cos({x})");
                assert_eq!(a.lane(i).to_bits(), atan(x).to_bits(), "atan({x})");
                assert_eq!(s.lane(i).to_bits(), sin(x).to_bits(), "sin({x})");
            }
        }
        #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
        match crate::lanes::Avx::detect() {
            // SAFETY: `avx` exists only if the CPU has AVX and AVX2.
            Some(avx) => unsafe { avx_lanes_give_the_scalar_bits(avx, &xs) },
            None => eprintln!("CPU without AVX2: AVX lanes not tested"),
        }
    }

    /// The AVX versions, run in a function compiled for AVX (as the vehicle step runs them).
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    #[target_feature(enable = "avx,avx2")]
    fn avx_lanes_give_the_scalar_bits(avx: crate::lanes::Avx, xs: &[f64]) {
        for c in xs.chunks(4) {
            let mut l = [0.3; 4];
            l[..c.len()].copy_from_slice(c);
            let a = atan_lanes(avx, avx.lanes(l)).to_array();
            let s = sin_lanes(avx, avx.lanes(l)).to_array();
            let co = cos_lanes(avx, avx.lanes(l)).to_array();
            for (i, &x) in l.iter().enumerate() {
                assert_eq!(co[i].to_bits(), cos(x).to_bits(), "cos({x})");
                assert_eq!(a[i].to_bits(), atan(x).to_bits(), "atan({x})");
                assert_eq!(s[i].to_bits(), sin(x).to_bits(), "sin({x})");
            }
        }
    }
}
