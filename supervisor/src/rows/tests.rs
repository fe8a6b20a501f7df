//! Tests of the rows' text: every number reads back bit for bit and prints as `{:?}` does,
//! and the writer thread's formatter writes exactly those bytes.

use super::*;

#[test]
fn write_f64_parses_back_to_the_same_bits() {
    let specials = [
        0.0,
        -0.0,
        1.0,
        -3.0,
        0.1,
        1e-7,
        1e300,
        -1e-300,
        f64::MIN_POSITIVE / 7.0,
        1e15,
        123456789012345.0,
        f64::MAX,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    for v in specials {
        let mut b = Vec::new();
        write_f64(&mut b, v);
        let s = String::from_utf8(b).unwrap();
        assert_eq!(s.parse::<f64>().unwrap().to_bits(), v.to_bits(), "{s}");
    }
    let mut b = Vec::new();
    write_f64(&mut b, f64::NAN);
    assert!(std::str::from_utf8(&b)
        .unwrap()
        .parse::<f64>()
        .unwrap()
        .is_nan());
    let mut b = Vec::new();
    write_f64(&mut b, 4.0);
    assert_eq!(b, b"4"); // codes read as integers
}

#[test]
fn csv_numbers_parse_back_to_the_same_bits() {
    //! The CSV contract: every value reads back bit for bit (zmij/itoa fast path), and the
    //! text of non-integers is as short as `{:?}`'s and in the same notation.
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let mut vals = vec![
        0.0,
        -0.0,
        1.0,
        -3.0,
        0.1,
        1e-7,
        123456.789,
        1e15,
        -1e15,
        9.999e14,
        f64::MIN_POSITIVE,
        5e-324,
        f64::MAX,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
    ];
    for _ in 0..50_000 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        vals.push(f64::from_bits(x));
        vals.push((x >> 11) as f64 * 1e-6);
        // Every decade the signals cover, around both ends of the fast path.
        let m = (x >> 12) as f64 / (1u64 << 52) as f64;
        vals.push((m + 1.0) * 10f64.powi((x % 40) as i32 - 20));
        vals.push(-(m * 1e13));
        vals.push(m * 2e-4);
    }
    let mut buf = Vec::new();
    for v in vals {
        buf.clear();
        write_f64(&mut buf, v);
        let text = std::str::from_utf8(&buf).unwrap();
        let back: f64 = text.parse().unwrap();
        if v.is_nan() {
            assert!(back.is_nan(), "{text}");
        } else {
            assert_eq!(back.to_bits(), v.to_bits(), "{v:?} -> {text}");
        }
        // As short as the std formatter's shortest round-trip text, same notation.
        let std_text = format!("{v:?}");
        if v.fract() != 0.0 || v.abs() >= 1e15 {
            assert_eq!(text.len(), std_text.len(), "{std_text} -> {text}");
            assert_eq!(
                text.contains('e'),
                std_text.contains('e'),
                "{std_text} -> {text}"
            );
        }
    }
}

#[test]
fn write_f64_prints_what_debug_prints() {
    //! Not just round-trip: the very text of `{:?}` (what the CSV files held before zmij),
    //! for every non-integer, on random bit patterns and on every decade around the notation
    //! switches at 1e-5, 1e-4, 1e15 and 1e16.
    let mut x = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut vals = vec![
        1e-5,
        -1e-5,
        1e-4,
        1.5e-5,
        9.999999999999999e-5,
        1.2345678901234567e-5,
        1e15 + 0.5,
        1e16,
        1.5e16,
        4503599627370496.5,
        // Exactly halfway between two shortest candidates (zmij and `{:?}` round differently).
        f64::from_bits(0x431c_8e23_30e3_9f35), // 2009395285780429.25
        8.0 + 1.0 / 65536.0,
        0.5,
        12.125,
        f64::from_bits(1e-4f64.to_bits() - 1),
        f64::from_bits(1e-5f64.to_bits() - 1),
        5e-324,
        f64::MAX,
        -0.0,
    ];
    for _ in 0..250_000 {
        let r = next();
        vals.push(f64::from_bits(r));
        let m = (r >> 12) as f64 / (1u64 << 52) as f64;
        vals.push(-(m + 1.0) * 10f64.powi((r % 44) as i32 - 22));
        vals.push((m + 1.0) * 1e-5);
        vals.push((r >> 11) as f64 * 0.25);
        // Short binary fractions: where ties live.
        vals.push((r >> 40) as f64 / (1u64 << (r % 30)) as f64);
    }
    let mut buf = Vec::new();
    for v in vals {
        buf.clear();
        write_f64(&mut buf, v);
        let text = std::str::from_utf8(&buf).unwrap();
        let is_int = v.fract() == 0.0 && v.abs() < 1e15 && !(v == 0.0 && v.is_sign_negative());
        if is_int {
            assert_eq!(text, format!("{}", v as i64));
        } else {
            assert_eq!(text, format!("{v:?}"), "bits {:#x}", v.to_bits());
        }
    }
}

#[test]
fn row_formatter_writes_the_bytes_of_write_f64_per_field() {
    //! The writer thread's formatter remembers each column's last text: rows with repeated,
    //! changed and awkward values (signed zeros, NaN, the 1e-5 notation switch, ties, huge
    //! and integer values) must come out byte for byte as `write_f64` of every field, in
    //! the order written.
    let specials = [
        0.0,
        -0.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        1.5e-5,
        -9.999999999999999e-5,
        1e16,
        f64::from_bits(0x431c_8e23_30e3_9f35),
        2047.0,
        -3.0,
        0.1,
        1e15 + 0.5,
        f64::MAX,
        5e-324,
    ];
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut f = RowFormatter::<5>::new();
    let mut got = Vec::new();
    let mut want = Vec::new();
    let mut row = [0.0f64; 5];
    for k in 0..50_000 {
        for (c, v) in row.iter_mut().enumerate() {
            let r = next();
            // Column c changes with probability about 1 - c/5: column 0 every row, 4 rarely.
            if (r % 5) as usize >= c || k == 0 {
                *v = match r % 7 {
                    0 => specials[(r >> 8) as usize % specials.len()],
                    1 => (r >> 40) as f64,
                    2 => f64::from_bits(r),
                    _ => {
                        ((r >> 12) as f64 / (1u64 << 52) as f64 - 0.5)
                            * 10f64.powi((r % 40) as i32 - 25)
                    }
                };
            }
        }
        f.write(&row, &mut got);
        for (c, v) in row.iter().enumerate() {
            if c > 0 {
                want.push(b',');
            }
            write_f64(&mut want, *v);
        }
        want.push(b'\n');
    }
    assert!(got == want, "formatted rows differ from write_f64");
}
