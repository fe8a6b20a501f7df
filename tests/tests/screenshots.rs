//! Screenshots of the two pages a newcomer opens first (issue 15): the report.html of
//! `sbw run lane-change` and of a small campaign, rendered by headless Chromium, and checked to
//! be real renders (the PNG decodes at the window size, is not blank, has the figures'
//! colours). A fault run's page is rendered too: its figures overlay the fault-free run, a
//! fault-free run's do not, and the overlay comes by default (without `compare_fault_free`,
//! which alone decides what summary.json compares).
//!
//! Without `chromium` on PATH the test is skipped with a note, except under CI (`CI=true`),
//! where `.ci/run` installs it and a missing browser fails. With `SBW_WRITE_SCREENSHOTS=1` the
//! screenshots are also copied to `docs/img/report.png` and `docs/img/campaign-report.png`
//! (the README shows the first); with `SBW_SCREENSHOT_DIR=DIR` all three go to DIR as well.
//!
//! `cargo test -p tests --test screenshots`

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const SBW: &str = env!("CARGO_BIN_EXE_sbw-test");
/// The browser window [px]: the top of a page, what a reader sees first.
const WINDOW: (u32, u32) = (1280, 1600);

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the workspace")
        .to_path_buf()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `chromium` on PATH, as `.ci/run` installs it (Debian's package).
fn find_chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join("chromium"))
        .find(|p| p.is_file())
}

/// `sbw run` of the bundled scenario `name` with `--mode inprocess --out DIR` and `extra`,
/// which must pass. (Given by its file in this checkout, not by name: a name resolves beside
/// the binary, and with a `CARGO_TARGET_DIR` elsewhere that may be another checkout's.)
fn sbw_run(name: &str, out: &Path, extra: &[&str]) {
    let file = root().join("scenarios").join(format!("{name}.toml"));
    let o = Command::new(SBW)
        .arg("run")
        .arg(&file)
        .args(["--mode", "inprocess", "-q", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .expect("start sbw-test");
    assert_eq!(o.status.code(), Some(0), "sbw run {name}: {}", text(&o));
}

/// A campaign of the bundled lane change shortened to 2 s: two dropouts of the yaw-rate
/// sensor, a babbling sensor frame that is never detected (the failed variant the page shows
/// first) and the fault-free reference, in process.
fn small_campaign(dir: &Path) -> PathBuf {
    let file = dir.join("small.toml");
    let body = format!(
        r#"name = "screenshot-campaign"
description = "two yaw-rate sensor dropouts and a babbling sensor frame during a 2 s lane change"
base = "{}"
set = ["duration_s=2.0", "timing.mode=inprocess"]
[[matrix.faults]]
kind = "sensor-dropout"
target = "yaw-rate"
start_s = [0.8, 1.2]
duration_s = 0.1
detect_within_cycles = 3
[[matrix.faults]]
kind = "babbling"
target = "sensors"
start_s = 1.0
duration_s = 0.01
detect_within_cycles = 3
"#,
        root().join("scenarios/lane-change.toml").display()
    );
    std::fs::write(&file, body).expect("write the campaign");
    file
}

/// Headless Chromium's screenshot of `page` at [`WINDOW`] into `png`.
fn screenshot(chromium: &Path, page: &Path, png: &Path) {
    let profile = tempfile::tempdir().expect("a profile directory");
    let o = Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--virtual-time-budget=10000",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(format!("--window-size={},{}", WINDOW.0, WINDOW.1))
        .arg(format!("--screenshot={}", png.display()))
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("start chromium");
    assert!(
        png.is_file(),
        "chromium wrote no screenshot of {}: {}",
        page.display(),
        text(&o)
    );
}

/// What a screenshot shows, measured on its pixels.
#[derive(Debug)]
struct Render {
    size: (u32, u32),
    /// Share of pixels that are not (near) white.
    inked: f64,
    /// Distinct colours (quantised to 4 bits per channel).
    colours: usize,
}

fn measure(png: &Path) -> Render {
    let file = std::fs::File::open(png).expect("open the screenshot");
    let mut dec = png::Decoder::new(std::io::BufReader::new(file));
    dec.set_transformations(png::Transformations::normalize_to_color8());
    let mut r = dec.read_info().expect("the screenshot is a PNG");
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).expect("the screenshot decodes");
    let channels = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Indexed => panic!("indexed colour after normalize_to_color8"),
    };
    let px = &buf[..info.buffer_size()];
    let mut seen = std::collections::HashSet::new();
    let mut inked = 0usize;
    let n = px.len() / channels;
    for p in px.chunks_exact(channels) {
        let rgb = if channels >= 3 {
            [p[0], p[1], p[2]]
        } else {
            [p[0]; 3]
        };
        if rgb.iter().any(|&c| c < 235) {
            inked += 1;
        }
        seen.insert([rgb[0] >> 4, rgb[1] >> 4, rgb[2] >> 4]);
    }
    Render {
        size: (info.width, info.height),
        inked: inked as f64 / n.max(1) as f64,
        colours: seen.len(),
    }
}

/// The checks of a real render: the window's size, ink on a fair share of it, and more
/// colours than text alone has (the badge, the figures' lines).
fn assert_rendered(png: &Path, what: &str) -> Render {
    let r = measure(png);
    assert_eq!(r.size, WINDOW, "{what}: {r:?}");
    assert!(r.inked > 0.03, "{what}: nearly blank: {r:?}");
    assert!(
        r.colours >= 24,
        "{what}: too few colours for a page with figures: {r:?}"
    );
    r
}

#[test]
fn report_pages_render_in_a_browser_with_their_figures() {
    let Some(chromium) = find_chromium() else {
        let ci = std::env::var("CI").is_ok_and(|v| v == "true" || v == "1");
        assert!(
            !ci,
            "CI=true but no `chromium` on PATH: the screenshot test cannot run (.ci/run installs Debian's chromium)"
        );
        eprintln!("note: no `chromium` on PATH; screenshot test skipped (it fails under CI=true)");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("lane-change");
    sbw_run("lane-change", &run, &[]);
    let faulted = tmp.path().join("sensor-dropout");
    sbw_run("sensor-dropout", &faulted, &[]);
    // Without `compare_fault_free` the figures still get the fault-free run, by default, and
    // summary.json stays without the comparison.
    let unasked = tmp.path().join("sensor-dropout-unasked");
    sbw_run(
        "sensor-dropout",
        &unasked,
        &["--set", "compare_fault_free=false", "--no-plots"],
    );
    assert!(!unasked.join("report.html").exists(), "--no-plots");
    let unasked_fig = tmp.path().join("sensor-dropout-unasked-fig");
    sbw_run(
        "sensor-dropout",
        &unasked_fig,
        &["--set", "compare_fault_free=false"],
    );
    let campaign = tmp.path().join("campaign");
    let o = Command::new(SBW)
        .arg("campaign")
        .arg(small_campaign(tmp.path()))
        .args(["--jobs", "2", "--keep-runs", "failed", "--out"])
        .arg(&campaign)
        .output()
        .expect("start sbw-test");
    assert_eq!(
        o.status.code(),
        Some(1),
        "sbw campaign: the babbling variant fails: {}",
        text(&o)
    );
    let campaign_page = std::fs::read_to_string(campaign.join("report.html")).unwrap();
    let first_row = campaign_page
        .split("<tbody")
        .nth(1)
        .and_then(|t| t.split("</tr>").next())
        .unwrap_or("");
    assert!(
        first_row.contains("babbling") && first_row.contains("not detected"),
        "the failed variant first, 'not detected' in words: {first_row}"
    );

    // The fault-free overlay: on the fault run's figures, not on the fault-free run's.
    let page = |d: &Path| std::fs::read_to_string(d.join("report.html")).expect("report.html");
    let (clean, fault) = (page(&run), page(&faulted));
    // The fault events in time order: injected, detected, reaction, cleared, recovered.
    let events = fault
        .split("<table id=\"fault-events\">")
        .nth(1)
        .and_then(|t| t.split("</table>").next())
        .expect("the fault events table");
    let cycles: Vec<u64> = events
        .split("<tr><td>")
        .skip(1)
        .map(|row| row.split("</td><td>").nth(1).unwrap().parse().unwrap())
        .collect();
    assert!(
        cycles.len() >= 3 && cycles.windows(2).all(|w| w[0] <= w[1]),
        "{cycles:?}"
    );
    // The header dates the run as summary.json does.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let started = summary["started_utc"].as_str().expect("started_utc");
    assert!(
        clean.contains(&format!(
            "<th>date</th><td>{}</td>",
            started.replace('T', " ").replace('Z', " UTC")
        )),
        "the report's header has the date"
    );
    assert!(!clean.contains("fault-free-note") && !clean.contains("with the fault-free run"));
    for fault in [&fault, &page(&unasked_fig)] {
        assert!(fault.contains("id=\"fault-free-note\""));
        for f in ["yaw_rate.png", "path.png", "steer_wheel_angle.png"] {
            let at = fault
                .find(&format!("<figure id=\"fig-{f}\""))
                .unwrap_or_else(|| panic!("{f} missing"));
            let figure = &fault[at..at + fault[at..].find("</figure>").unwrap()];
            assert!(figure.contains("with the fault-free run"), "{f}");
        }
    }
    let summary = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
    };
    let deviation = |d: &Path| summary(d)["faults"][0]["peak_lateral_deviation_m"].clone();
    assert!(deviation(&faulted).is_number(), "compare_fault_free = true");
    assert!(
        deviation(&unasked_fig).is_null(),
        "the figures' run stays out of summary.json"
    );
    assert_eq!(summary(&unasked)["faults"], summary(&unasked_fig)["faults"]);

    let shots = tmp.path().join("shots");
    std::fs::create_dir_all(&shots).unwrap();
    let pages = [
        (run.join("report.html"), "report.png"),
        (faulted.join("report.html"), "fault-report.png"),
        (campaign.join("report.html"), "campaign-report.png"),
    ];
    for (page, name) in &pages {
        let png = shots.join(name);
        screenshot(&chromium, page, &png);
        let r = assert_rendered(&png, name);
        eprintln!("{name}: {r:?}");
    }
    if std::env::var("SBW_WRITE_SCREENSHOTS").is_ok_and(|v| v == "1") {
        let img = root().join("docs/img");
        for name in ["report.png", "campaign-report.png"] {
            std::fs::copy(shots.join(name), img.join(name)).expect("copy to docs/img");
            eprintln!("wrote {}", img.join(name).display());
        }
    }
    // To look at all three (the fault run's page too): SBW_SCREENSHOT_DIR=DIR.
    if let Some(dir) = std::env::var_os("SBW_SCREENSHOT_DIR") {
        for (_, name) in &pages {
            std::fs::copy(shots.join(name), Path::new(&dir).join(name))
                .expect("copy to SBW_SCREENSHOT_DIR");
        }
    }
}
