//! Numbers printed for people: no binary noise (`-14.999999999999998`), no `-0`.

/// `v` rounded to `sig` significant digits (1..=17), with -0 made 0; non-finite values as
/// they are. A value computed as `min + i * step` comes back as the decimal meant.
pub fn round_sig(v: f64, sig: usize) -> f64 {
    if !v.is_finite() || v == 0.0 {
        return if v == 0.0 { 0.0 } else { v };
    }
    let sig = sig.clamp(1, 17);
    // Decimal rounding through the formatter: exact where arithmetic on powers of ten is not.
    let r: f64 = format!("{v:.*e}", sig - 1).parse().unwrap_or(v);
    r + 0.0
}

/// The label of tick `v` on an axis drawn over `lo..hi`: as many decimals as the tick spacing
/// needs (the plot library's: the first of 1, 2, 5 x 10^k giving at most ten ticks; one more
/// decimal where a tick falls between), and `0`, never `-0.0`, for values that round to zero.
pub fn tick_label(v: f64, lo: f64, hi: f64) -> String {
    let raw = ((hi - lo).abs() / 10.0).max(1e-300);
    let decade = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * decade)
        .find(|s| *s >= raw * (1.0 - 1e-9))
        .unwrap_or(10.0 * decade);
    let mut d = (-step.log10() - 1e-9).ceil().clamp(0.0, 9.0) as usize;
    let close = |d: usize| {
        let s = format!("{v:.d$}");
        let back: f64 = s.parse().unwrap_or(v);
        ((back - v).abs() <= step * 1e-6, s)
    };
    let (exact, mut s) = close(d);
    if !exact && d < 9 {
        d += 1;
        s = close(d).1;
    }
    if s.parse::<f64>().is_ok_and(|x| x == 0.0) {
        return if d == 0 {
            "0".into()
        } else {
            format!("{:.d$}", 0.0)
        };
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweep_points_come_back_as_the_decimals_meant() {
        // -15 deg to 15 deg through radians and back: the noise `sbw tyre-curve` printed.
        let k = std::f64::consts::PI / 180.0;
        let noisy = (-15.0 * k) / k;
        assert_ne!(noisy, -15.0);
        assert_eq!(round_sig(noisy, 12), -15.0);
        assert_eq!(round_sig(0.1 + 0.2, 12), 0.3);
        assert_eq!(round_sig(-0.0, 12).to_string(), "0");
        assert_eq!(round_sig(-1e-300, 12), -1e-300);
        assert_eq!(round_sig(1234.5678, 6), 1234.57);
    }

    #[test]
    fn tick_labels_have_no_negative_zero_and_the_decimals_of_the_spacing() {
        assert_eq!(tick_label(-1e-17, -1.0, 1.0), "0.0");
        assert_eq!(tick_label(-0.0, 0.0, 100.0), "0");
        assert_eq!(tick_label(0.5, 0.0, 5.0), "0.5");
        assert_eq!(tick_label(2.0, 0.0, 5.0), "2.0");
        // Ticks 1 apart over -2.5..3.5, 0.1 apart over -0.35..0.4.
        assert_eq!(tick_label(3.0, -2.5, 3.5), "3");
        assert_eq!(tick_label(-0.3, -0.35, 0.4), "-0.3");
        assert_eq!(tick_label(-0.25, -1.0, 1.0), "-0.25");
        assert_eq!(tick_label(300.0, 0.0, 1000.0), "300");
        assert_eq!(tick_label(0.003, 0.0, 0.02), "0.003");
        for l in [-2.0e-16, -1e-9, -0.0001] {
            assert!(!tick_label(l, -5.0, 5.0).starts_with('-'), "{l}");
        }
    }
}
