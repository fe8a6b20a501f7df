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

/// The cells of table `id` of a page: per row, each cell's visible text (tags dropped,
/// entities of the page decoded) and its attributes' text.
pub(crate) fn table_cells(page: &str, id: &str) -> Option<Vec<Vec<(String, String)>>> {
    let start = page.find(&format!("<table id=\"{id}\""))?;
    let end = start + page[start..].find("</table>")?;
    let table = &page[start..end];
    let mut rows = Vec::new();
    for tr in table.split("<tr>").skip(1) {
        let mut cells = Vec::new();
        let mut rest = tr;
        while let Some(i) = rest.find("<t") {
            let after = &rest[i + 2..];
            if !(after.starts_with('d') || after.starts_with('h')) {
                rest = after;
                continue;
            }
            let Some(open_end) = after.find('>') else {
                break;
            };
            let attrs = after[1..open_end].to_string();
            let body = &after[open_end + 1..];
            let close = body.find("</t").unwrap_or(body.len());
            cells.push((visible_text(&body[..close]), attrs));
            rest = &body[close..];
        }
        rows.push(cells);
    }
    Some(rows)
}

/// Text without tags, with the entities the page writes decoded.
pub(crate) fn visible_text(html: &str) -> String {
    let mut out = String::new();
    let mut in_tag = false;
    for c in html.chars() {
        match c {
            '<' => in_tag = true,
            '>' => in_tag = false,
            c if !in_tag => out.push(c),
            _ => {}
        }
    }
    out.replace("&le;", "≤")
        .replace("&ge;", "≥")
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&amp;", "&")
}

/// Snake_case as a summary.json key has it: two or more words joined by underscores.
pub(crate) fn has_snake_case(text: &str) -> bool {
    text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .any(|w| w.split('_').filter(|p| !p.is_empty()).count() >= 2)
}

/// Significant digits of every number in `text` (a cell may hold `≤ 0.035`); integers'
/// trailing zeros are not counted.
pub(crate) fn max_significant_digits(text: &str) -> usize {
    text.split(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
        .filter(|w| w.chars().any(|c| c.is_ascii_digit()))
        .map(|w| {
            let mantissa = w.split('e').next().unwrap_or(w);
            let digits: String = mantissa.chars().filter(char::is_ascii_digit).collect();
            digits.trim_start_matches('0').trim_end_matches('0').len()
        })
        .max()
        .unwrap_or(0)
}

/// The checks a reviewer's page must pass: in the tables of quantities, the first column
/// reads as words (no key as visible text, the key in a tooltip or a code column) and every
/// number has at most 4 significant digits, except the integers `exact` lists.
pub(crate) fn check_tables_for_a_reader(page: &str, exact: &[&str]) {
    for id in ["criteria", "key-figures", "metrics", "timing"] {
        let Some(rows) = table_cells(page, id) else {
            continue;
        };
        for row in rows.iter().skip(1) {
            let Some((label, _)) = row.first() else {
                continue;
            };
            assert!(
                !has_snake_case(label),
                "table {id}: label {label:?} is a key"
            );
            for (text, attrs) in &row[1..] {
                if attrs.contains("class=\"key\"") || exact.iter().any(|e| text == e) {
                    continue;
                }
                assert!(
                    max_significant_digits(text) <= 4,
                    "table {id}, row {label:?}: {text:?} has more than 4 significant digits"
                );
            }
        }
    }
}

#[test]
fn the_page_names_quantities_in_words_rounds_numbers_and_lists_only_files_present() {
    use crate::analysis::CriterionResult;
    use crate::rows::RunMeta;
    let summary = serde_json::json!({
        "result": "ok",
        "cycles": 5001,
        "sbw_version": "0.0.0",
        "wall_time_s": 0.512345,
        "metrics": {
            "rms_yaw_rate_error": 0.0123456789,
            "max_abs_ay": 6.666666666666667,
            "max_lateral_deviation_m": 3.5000000000000004,
            "lateral_deviation_reference": "y=0",
            "max_abs_yaw_rate_rad_s": 0.30000000000000004,
            "max_abs_driver_torque_nm": 1e-300,
            "distance_m": 138.88888888888889,
            "yaw_rate_at_3s_rad_s": null,
            "nonfinite_rows": 0,
            "some_new_metric_m": 12345.6789
        },
        "timing": {
            "ecu": {"wake_latency_us": {"p50": 12.345678, "p99": 40.1, "p999": 77.77777, "max": 123.456},
                    "exec_us": {"p50": 1.0, "p99": 2.0, "p999": 3.0, "max": 4.0}, "deadline_misses": 3},
            "e2e_latency_us": {"p50": 200.123456, "p99": 300.0, "p999": 400.0, "max": 987.654321},
            "host_baseline": {"wake_latency_us": {"p50": 5.55555, "p99": 6.0, "p999": 7.0, "max": 8.0}}
        },
        "faults": [{"kind": "sensor-dropout", "target": "yaw-rate", "start_s": 1.0, "end_s": 1.5,
                    "detected_s": 10008.0 * 0.001, "detected_by": "ecu-monitor", "reaction": "degraded",
                    "peak_lateral_deviation_m": 0.012345678, "peak_yaw_rate_error_rad_s": 0.0456789}]
    });
    let criteria = [CriterionResult {
        name: "max_abs_ay_m_s2".into(),
        value: 6.666666666666667,
        limit: 8.5,
        bound: "max",
        passed: true,
        measured: true,
    }];
    let meta = RunMeta {
        scenario_name: "t".into(),
        mode: crate::mode::Mode::Realtime,
        period_us: 1000,
        ..Default::default()
    };
    let files = [
        "scenario.toml",
        "signals.csv",
        "summary.json",
        "report.html",
        "notes.txt",
    ]
    .map(String::from);
    let input = html::ReportInput {
        meta: &meta,
        summary: &summary,
        criteria: &criteria,
        events: &[],
        plots: &[],
        plots_base64: None,
        warnings: &[],
        files: &files,
        fault_free_overlay: false,
    };
    let page = html::render(&input).unwrap();
    check_tables_for_a_reader(&page, &["5001"]);
    // The keys stay for scripts: as tooltips and in the code column.
    assert!(page.contains("title=\"criteria.max_abs_ay_m_s2\""));
    assert!(page.contains("<code>max_abs_ay</code>"));
    // The one lateral deviation of this run is an offset from the start line; the faults'
    // is from the fault-free run.
    let key = table_cells(&page, "key-figures").unwrap();
    let labels: Vec<&str> = key.iter().skip(1).map(|r| r[0].0.as_str()).collect();
    assert!(
        labels.contains(&"peak lateral offset from the start line (y = 0) [m]"),
        "{labels:?}"
    );
    assert!(
        labels.contains(&"peak lateral deviation from the fault-free run [m]"),
        "{labels:?}"
    );
    let head = &table_cells(&page, "faults").unwrap()[0];
    assert!(head
        .iter()
        .any(|(t, _)| t == "peak lateral deviation from the fault-free run [m]"));
    // Values as a reader wants them: 4 digits, units converted where the label says so.
    let value = |label: &str| {
        key.iter()
            .find(|r| r[0].0 == label)
            .map(|r| r[1].0.clone())
            .unwrap_or_default()
    };
    assert_eq!(value("peak yaw rate [deg/s]"), "17.19");
    assert_eq!(value("peak lateral acceleration [g]"), "0.6798");
    assert_eq!(value("yaw rate at 3 s [deg/s]"), "n/a");
    // Only what is on disk, the unknown entry too.
    let listed: Vec<String> = table_cells(&page, "files")
        .unwrap()
        .into_iter()
        .map(|r| r[0].0.clone())
        .collect();
    assert_eq!(
        listed,
        [
            "scenario.toml",
            "signals.csv",
            "summary.json",
            "report.html",
            "notes.txt"
        ]
    );
    assert!(!page.contains("fault-free-note"));
    // Instants keep the cycle: cycle 10008 of 1 ms (10.008000000000001 s) is 10.008 s, not
    // 10.01 s.
    let faults = table_cells(&page, "faults").unwrap();
    assert_eq!(faults[1][4].0, "10.008");
}

#[test]
fn the_checks_of_the_page_can_fail() {
    //! The checks above must catch what they look for.
    assert!(has_snake_case("max_abs_ay"));
    assert!(!has_snake_case("peak lateral acceleration [m/s²]"));
    assert_eq!(max_significant_digits("≤ 0.035"), 2);
    assert_eq!(max_significant_digits("0.30000000000000004"), 17);
    assert_eq!(max_significant_digits("1.235e-4"), 4);
    assert_eq!(max_significant_digits("12350"), 4);
    let bad = "<table id=\"metrics\"><tr><th>q</th><th>v</th></tr>\n<tr><td>max_abs_ay</td><td>1</td></tr></table>";
    assert!(std::panic::catch_unwind(|| check_tables_for_a_reader(bad, &[])).is_err());
    let long = "<table id=\"metrics\"><tr><th>q</th><th>v</th></tr>\n<tr><td>peak</td><td>0.123456</td></tr></table>";
    assert!(std::panic::catch_unwind(|| check_tables_for_a_reader(long, &[])).is_err());
}
