//! Tests of the report's pieces: base64 and HTML escaping, the PNG encoder, and what
//! `sbw plot` refuses. (A whole run's figures and report.html are checked end to end in the
//! recorder's tests, which drive a `Recorder` to produce them.)

use super::*;

#[test]
fn base64_matches_rfc4648_vectors() {
    let v = [
        ("", ""),
        ("f", "Zg=="),
        ("fo", "Zm8="),
        ("foo", "Zm9v"),
        ("foob", "Zm9vYg=="),
        ("fooba", "Zm9vYmE="),
        ("foobar", "Zm9vYmFy"),
    ];
    for (i, o) in v {
        assert_eq!(html::base64(i.as_bytes()), o);
    }
    assert_eq!(
        html::escape("<a href=\"x\">&'"),
        "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
    );
}

#[test]
fn plot_command_rejects_what_is_not_a_run_directory() {
    let dir = tempfile::tempdir().unwrap();
    let e = plot_command_to(&[dir.path().to_path_buf()], None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a run directory"), "{e}");
    let e = plot_command_to(&[dir.path().join("nope")], None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no such run directory"), "{e}");
    assert!(plot_command_to(&[], None).is_err());
}

#[test]
fn figure_png_decodes_to_the_same_pixels() {
    //! The figures are encoded with a fixed filter and fast deflate: decode them again and
    //! compare every pixel, for a plot-like and a noisy image.
    for (w, h) in [(1u32, 1u32), (7, 5), (300, 200)] {
        let mut rgb = vec![255u8; (w * h * 3) as usize];
        let mut x = 0x2545_f491u32;
        for (i, p) in rgb.iter_mut().enumerate() {
            if i % 11 < 4 {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                *p = x as u8;
            }
        }
        let bytes = plots::encode_png(&rgb, (w, h)).unwrap();
        let dec = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (w, h));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        assert_eq!(&buf[..info.buffer_size()], &rgb[..]);
    }
}
