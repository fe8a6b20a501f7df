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

/// `v` for a table cell: at most `sig` significant digits (1..=17), no trailing zeros, `0`
/// never `-0`; plain decimals from 0.001 up to a million, else `1.235e-4` / `2.5e7`;
/// non-finite values as `NaN`, `inf`, `-inf`. Exact integers (cycle counts) are not floats
/// and do not come here: the caller prints them as they are.
pub fn sig_text(v: f64, sig: usize) -> String {
    if v.is_nan() {
        return "NaN".into();
    }
    if v.is_infinite() {
        return if v > 0.0 { "inf" } else { "-inf" }.into();
    }
    let sig = sig.clamp(1, 17);
    let r = round_sig(v, sig);
    if r == 0.0 {
        return "0".into();
    }
    // The decade after rounding (9999.7 rounds to 1.000e4).
    let e = r.abs().log10().floor() as i32;
    if !(-3..6).contains(&e) {
        let s = format!("{r:.*e}", sig - 1);
        return match s.split_once('e') {
            Some((m, x)) => format!("{}e{x}", trim_zeros(m)),
            None => s,
        };
    }
    let decimals = (sig as i32 - 1 - e).max(0) as usize;
    trim_zeros(&format!("{r:.decimals$}")).to_string()
}

/// `1.2500` -> `1.25`, `3.000` -> `3`; integers untouched.
fn trim_zeros(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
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

    /// Significant digits of a printed number: from its first non-zero digit to its last
    /// non-zero digit of the mantissa (an integer's trailing zeros are not counted).
    fn significant_digits(s: &str) -> usize {
        let mantissa = s.split('e').next().unwrap_or(s);
        let digits: String = mantissa.chars().filter(char::is_ascii_digit).collect();
        digits.trim_start_matches('0').trim_end_matches('0').len()
    }

    #[test]
    fn table_numbers_have_at_most_the_digits_asked_and_keep_their_value() {
        assert_eq!(sig_text(0.123456, 4), "0.1235");
        assert_eq!(sig_text(-14.999999999999998, 4), "-15");
        assert_eq!(sig_text(9999.7, 4), "10000");
        assert_eq!(sig_text(1234.5678, 4), "1235");
        assert_eq!(sig_text(0.5, 4), "0.5");
        assert_eq!(sig_text(0.000123456, 4), "1.235e-4");
        assert_eq!(sig_text(2.5e7, 4), "2.5e7");
        assert_eq!(sig_text(-0.0, 4), "0");
        assert_eq!(sig_text(f64::NAN, 4), "NaN");
        assert_eq!(sig_text(f64::NEG_INFINITY, 4), "-inf");
        // Over many magnitudes and signs: never more than 4 digits, and the text reads back
        // to the value within the rounding of 4 digits.
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..20_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let mant = (x % 1_000_000_007) as f64 / 1e9 + 0.01;
            let exp = ((x >> 40) % 24) as i32 - 12;
            let v = if x & 1 == 0 { mant } else { -mant } * 10f64.powi(exp);
            let s = sig_text(v, 4);
            assert!(significant_digits(&s) <= 4, "{v} -> {s}");
            let back: f64 = s.parse().unwrap();
            assert!((back - v).abs() <= v.abs() * 5.001e-4, "{v} -> {s}");
        }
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
