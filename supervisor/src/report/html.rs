//! `report.html`: one self-contained page per run (plots embedded as base64 data URIs, no
//! external resources), to open in a browser or attach to a review: the result, the
//! criteria with value and limit, the metrics, the timing table, the faults, every plot and
//! the scenario as run.
//!
//! A small inline script marks each figure with its decoded width (`data-width`) and writes
//! the number of figures shown into `#figures-status`, so a headless browser (`chromium
//! --dump-dom`) can check that the page really shows its figures.

use crate::analysis::{CriterionResult, Metrics};
use crate::report::labels::{self, LateralReference};
use crate::rows::{FaultEvent, RunMeta, SignalRow};
use anyhow::Context;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What the page shows.
pub struct ReportInput<'a> {
    /// The run.
    pub meta: &'a RunMeta,
    /// summary.json.
    pub summary: &'a Value,
    /// Criteria verdicts.
    pub criteria: &'a [CriterionResult],
    /// Fault events.
    pub events: &'a [FaultEvent],
    /// PNG files to embed.
    pub plots: &'a [PathBuf],
    /// The base64 of each of `plots`, when the caller has it (the figure threads encode
    /// their own figures); else the files are read and encoded here.
    pub plots_base64: Option<&'a [String]>,
    /// Problems to show.
    pub warnings: &'a [String],
    /// The entries of the run directory as the run leaves it ([`files_on_disk`]); only
    /// these are listed under "Files of this run directory".
    pub files: &'a [String],
    /// The figures overlay the fault-free run (a fault run; see `plots::draw_run_with`).
    pub fault_free_overlay: bool,
}

/// The files of a run directory and what they hold.
pub const RUN_FILES: [(&str, &str); 8] = [
    ("scenario.toml", "the scenario exactly as run (mode, overrides and seed applied); run it again with <code>sbw run</code>"),
    ("signals.csv", "one row per cycle, SI units, header row; columns below"),
    ("timing.csv", "one row per cycle: wake latency, execution time and deadline flag per participant, end-to-end latency, host baseline [us]"),
    ("summary.json", "result, timing percentiles, faults, metrics and criteria"),
    ("recording.mcap", "every bus sample with publish and receive stamps, timing records and fault events (open in Foxglove)"),
    ("plots/", "the figures on this page as PNG files; <code>sbw plot RUN_DIR</code> redraws them"),
    ("reference_path.csv", "the driver's desired path (x, y) [m], when the driver follows one"),
    ("report.html", "this page"),
];

/// The names of the run directory's entries as the run leaves it (directories with a
/// trailing `/`), sorted; `plots/` only when `plots_kept` (the recorder deletes the figures
/// it drew only for this page), and always `report.html` (being written).
pub fn files_on_disk(dir: &Path, plots_kept: bool) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(Result::ok)
                .map(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    if e.file_type().is_ok_and(|t| t.is_dir()) {
                        format!("{name}/")
                    } else {
                        name
                    }
                })
                .filter(|n| plots_kept || n != "plots/")
                .collect()
        })
        .unwrap_or_default();
    if !names.iter().any(|n| n == "report.html") {
        names.push("report.html".into());
    }
    names.sort();
    names
}

/// The rows of the file table: the known files in [`RUN_FILES`] order, then any other entry
/// with no description; only what `present` names.
fn file_rows(present: &[String]) -> Vec<(&str, &str)> {
    let mut rows: Vec<(&str, &str)> = RUN_FILES
        .iter()
        .filter(|(f, _)| present.iter().any(|p| p == f))
        .map(|(f, w)| (*f, *w))
        .collect();
    for p in present {
        if !RUN_FILES.iter().any(|(f, _)| f == p) {
            rows.push((p.as_str(), ""));
        }
    }
    rows
}

/// HTML-escapes text.
pub fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

/// Standard base64 (RFC 4648, with padding), for figures embedded as data URLs.
pub fn base64(data: &[u8]) -> String {
    use base64::Engine as _;
    base64::engine::general_purpose::STANDARD.encode(data)
}

/// Significant digits of the numbers in the tables: enough to compare runs, few enough to
/// read (summary.json has them all).
const TABLE_DIGITS: usize = 4;

/// A number for a table cell: a float to [`TABLE_DIGITS`] significant digits, an integer
/// (cycle counts, misses) exact.
fn num(v: &Value) -> String {
    match v {
        Value::Null => "n/a".into(),
        Value::Number(n) => match n.as_f64() {
            Some(f) if n.is_f64() => crate::report::numbers::sig_text(f, TABLE_DIGITS),
            _ => n.to_string(),
        },
        Value::String(t) => escape(t),
        other => escape(&other.to_string()),
    }
}

/// An instant [s] (a fault's onset, its detection): to the microsecond, not to 4 digits, so
/// that 12.345 s and 12.35 s stay one cycle apart on the page.
fn instant(v: &Value) -> String {
    match v.as_f64() {
        Some(t) if t.is_finite() => {
            let s = format!("{:.6}", crate::report::numbers::round_sig(t, 15));
            let s = s.trim_end_matches('0').trim_end_matches('.');
            if s == "-0" {
                "0".into()
            } else {
                s.to_string()
            }
        }
        _ => num(v),
    }
}

fn fnum(v: f64) -> String {
    num(&serde_json::json!(v))
}

pub(crate) const STYLE: &str = "body{font-family:system-ui,sans-serif;margin:2em;max-width:1200px;color:#222}\
table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}\
th{background:#f0f0f0}.pass{color:#080;font-weight:bold}.fail{color:#b00;font-weight:bold}\
.badge{display:inline-block;padding:2px 10px;border-radius:4px;color:#fff}.ok{background:#2a2}.aborted{background:#c22}.failed{background:#c60}\
td.key code{font-size:80%;color:#666}.side-by-side{display:flex;flex-wrap:wrap;gap:0 1.5em;align-items:flex-start}\
#run-facts th,#run-facts td:not(.host){white-space:nowrap}table{font-size:90%}#faults td{white-space:nowrap}nav#contents{margin:0.5em 0 1em;line-height:1.6}nav#contents ul{display:inline;margin:0;padding:0}\
nav#contents li{display:inline}nav#contents>ul>li:not(:last-child)::after{content:\" · \"}\
nav#contents li ul::before{content:\" (\"}nav#contents li ul::after{content:\")\"}nav#contents li li:not(:last-child)::after{content:\", \"}figure{margin:1em 0}figure img{max-width:100%;border:1px solid #ddd}pre{background:#f7f7f7;padding:1em;overflow:auto}";

/// The badge: the result word and, for a realtime run, its late cycles (the count of cycles in
/// which any participant missed its deadline, as the one-line result prints it).
fn badge_text(s: &serde_json::Value, mode: crate::mode::Mode) -> String {
    let result = s["result"].as_str().unwrap_or("?");
    if mode != crate::mode::Mode::Realtime {
        return result.to_string();
    }
    match s["late_cycles"].as_u64() {
        Some(0) => format!("{result}, no late cycle"),
        Some(1) => format!("{result}, 1 late cycle (not bit-identical to lockstep)"),
        Some(n) => format!("{result}, {n} late cycles (not bit-identical to lockstep)"),
        None => result.to_string(),
    }
}

/// Renders the page.
pub fn render(r: &ReportInput<'_>) -> anyhow::Result<String> {
    let s = r.summary;
    let mut h = String::new();
    let result = s["result"].as_str().unwrap_or("?");
    let name = escape(&r.meta.scenario_name);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>sbw run: {name}</title>\
         <style>{STYLE}</style></head><body>\n<h1>{name} <span class=\"badge {cls}\" id=\"result\">{res}</span></h1>\n",
        cls = match result {
            "ok" => "ok",
            "failed" => "failed",
            _ => "aborted",
        },
        res = escape(&badge_text(s, r.meta.mode)),
    );
    let _ = writeln!(
        h,
        "<table><tr><th>mode</th><td>{}</td><th>seed</th><td>{}</td><th>cycles</th><td>{}</td><th>period</th><td>{} µs</td></tr></table>",
        escape(r.meta.mode.name()),
        r.meta.seed,
        s["cycles"],
        r.meta.period_us
    );
    let description = toml::from_str::<toml::Table>(&r.meta.scenario_toml)
        .ok()
        .and_then(|t| {
            t.get("description")
                .and_then(|d| d.as_str())
                .map(str::to_string)
        });
    if let Some(d) = description {
        let _ = writeln!(h, "<p id=\"description\">{}</p>", escape(&d));
    }
    let p = &s["provenance"];
    let built = match (p["git_commit"].as_str(), p["git_dirty"].as_bool()) {
        (Some(c), Some(true)) => format!(" ({}, uncommitted changes)", &c[..c.len().min(12)]),
        (Some(c), _) => format!(" ({})", &c[..c.len().min(12)]),
        _ => String::new(),
    };
    let _ = writeln!(
        h,
        "<table id=\"run-facts\"><tr><th>date</th><td>{}</td><th>sbw</th><td>{}{}</td><th>host</th><td class=\"host\">{}</td><th>wall time</th><td>{} s</td><th>deadline misses</th><td>{}</td></tr></table>",
        escape(&s["started_utc"].as_str().unwrap_or("-").replace('T', " ").replace('Z', " UTC")),
        escape(s["sbw_version"].as_str().unwrap_or("?")),
        escape(&built),
        escape(p["cpu_model"].as_str().unwrap_or("")),
        crate::report::numbers::round_sig(s["wall_time_s"].as_f64().unwrap_or(f64::NAN), 3),
        if r.meta.mode == crate::mode::Mode::Realtime {
            format!(
                "{} in {} late cycles",
                s["deadline_misses"].as_u64().unwrap_or(0),
                s["late_cycles"].as_u64().unwrap_or(0)
            )
        } else {
            "not measured in this mode".to_string()
        },
    );
    if let Some(reason) = s["abort_reason"].as_str() {
        let _ = writeln!(
            h,
            "<p class=\"fail\" id=\"abort-reason\">{}: {}</p>",
            if result == "failed" {
                "Failed"
            } else {
                "Aborted"
            },
            escape(reason)
        );
    }
    if let Some(l) = s["timing_label"].as_str() {
        let _ = writeln!(h, "<p>Timing set-up: {}</p>", escape(l));
    }
    // Criteria: one row per stated limit, the quantity in words (the key in a tooltip).
    let lateral =
        LateralReference::from_summary(s["metrics"]["lateral_deviation_reference"].as_str());
    // Criteria and key figures side by side: the verdict and the numbers on the first screen.
    h.push_str(CONTENTS_MARK);
    h.push_str("<div class=\"side-by-side\"><div>\n<h2>Criteria</h2>\n");
    if r.criteria.is_empty() {
        h.push_str("<p>The scenario states no criteria.</p>\n");
    } else {
        h.push_str("<table id=\"criteria\"><tr><th>criterion [unit]</th><th>value</th><th>limit</th><th>pass</th></tr>\n");
        for c in r.criteria {
            let _ = writeln!(
                h,
                "<tr><td title=\"criteria.{key}\">{}</td><td>{}</td><td>{} {}</td><td class=\"{}\">{}</td></tr>",
                escape(&labels::text(&c.name, lateral)),
                fnum(c.value),
                if c.bound == "max" { "&le;" } else { "&ge;" },
                fnum(c.limit),
                if c.passed { "pass" } else { "fail" },
                match (c.measured, c.passed) {
                    (false, _) => "not measured in this mode",
                    (true, true) => "pass",
                    (true, false) => "FAIL",
                },
                key = escape(&c.name),
            );
        }
        h.push_str("</table>\n");
    }
    // Key figures: the quantities the paper quotes, in its units, and for a fault run with a
    // fault-free reference the largest difference from it.
    let m = &s["metrics"];
    let deg = |v: &Value| {
        v.as_f64()
            .map_or(Value::Null, |x| serde_json::json!(x.to_degrees()))
    };
    let g = |v: &Value| {
        v.as_f64()
            .map_or(Value::Null, |x| serde_json::json!(x / 9.80665))
    };
    let mut key: Vec<(String, String, Value)> = vec![
        (
            "peak yaw rate [deg/s]".into(),
            "metrics.max_abs_yaw_rate_rad_s in deg/s".into(),
            deg(&m["max_abs_yaw_rate_rad_s"]),
        ),
        (
            "yaw rate at 3 s [deg/s]".into(),
            "metrics.yaw_rate_at_3s_rad_s in deg/s".into(),
            deg(&m["yaw_rate_at_3s_rad_s"]),
        ),
        (
            "peak lateral acceleration [g]".into(),
            "metrics.max_abs_ay in g (9.80665 m/s²)".into(),
            g(&m["max_abs_ay"]),
        ),
        (
            "distance covered at 3 s [m]".into(),
            "metrics.distance_at_3s_m".into(),
            m["distance_at_3s_m"].clone(),
        ),
        (
            format!("{} [m]", lateral.peak_phrase()),
            "metrics.max_lateral_deviation_m".into(),
            m["max_lateral_deviation_m"].clone(),
        ),
        (
            "peak steering-wheel motor torque [N m]".into(),
            "metrics.max_sw_motor_torque_nm".into(),
            m["max_sw_motor_torque_nm"].clone(),
        ),
        (
            "peak front-wheel motor torque [N m]".into(),
            "metrics.max_fw_motor_torque_nm".into(),
            m["max_fw_motor_torque_nm"].clone(),
        ),
        (
            "RMS yaw-rate error [deg/s]".into(),
            "metrics.rms_yaw_rate_error in deg/s".into(),
            deg(&m["rms_yaw_rate_error"]),
        ),
    ];
    let worst = |k: &str| {
        s["faults"]
            .as_array()
            .and_then(|f| f.iter().filter_map(|x| x[k].as_f64()).reduce(f64::max))
    };
    if let Some(d) = worst("peak_lateral_deviation_m") {
        key.push((
            "peak lateral deviation from the fault-free run [m]".into(),
            "the largest faults[].peak_lateral_deviation_m".into(),
            serde_json::json!(d),
        ));
    }
    if let Some(d) = worst("peak_yaw_rate_error_rad_s") {
        key.push((
            "peak yaw-rate difference from the fault-free run [deg/s]".into(),
            "the largest faults[].peak_yaw_rate_error_rad_s in deg/s".into(),
            serde_json::json!(d.to_degrees()),
        ));
    }
    h.push_str("</div><div>\n<h2>Key figures</h2>\n<table id=\"key-figures\"><tr><th>quantity [unit]</th><th>value</th></tr>\n");
    for (label, from, v) in &key {
        let _ = writeln!(
            h,
            "<tr><td title=\"summary.json: {}\">{}</td><td>{}</td></tr>",
            escape(from),
            escape(label),
            num(v)
        );
    }
    h.push_str("</table>\n</div></div>\n");
    // Every metric, in the order of the `Metrics` struct (the contract's first), with its
    // summary.json key for scripts.
    let mut all_metrics = String::new();
    all_metrics.push_str("<h2>All metrics</h2>\n<table id=\"metrics\"><tr><th>quantity [unit]</th><th>value</th><th>summary.json key</th></tr>\n");
    if let Some(obj) = m.as_object() {
        let order = Metrics::KEYS;
        let rest = obj
            .keys()
            .filter(|k| !order.contains(&k.as_str()))
            .map(String::as_str);
        for k in order.iter().copied().chain(rest) {
            if let Some(v) = obj.get(k) {
                let value = if k == "lateral_deviation_reference" {
                    escape(lateral.what())
                } else {
                    num(v)
                };
                let _ = writeln!(
                    all_metrics,
                    "<tr><td title=\"metrics.{key}\">{}</td><td>{value}</td><td class=\"key\"><code>{key}</code></td></tr>",
                    escape(&labels::text(k, lateral)),
                    key = escape(k),
                );
            }
        }
    }
    all_metrics.push_str("</table>\n");
    // Timing.
    h.push_str("<h2>Timing</h2>\n");
    if let Some(t) = s["timing"].as_object() {
        let mut rows_html = String::new();
        let mut any = false;
        // The participants first (as summary.json has them), then the loop's end-to-end
        // latency, then the host probes before and during the run.
        let mut whos: Vec<(&String, &Value)> = t.iter().collect();
        whos.sort_by_key(|(who, _)| match who.as_str() {
            "e2e_latency_us" => 1,
            w if w.starts_with("host_baseline_pre") => 2,
            w if w.starts_with("host_baseline") => 3,
            _ => 0,
        });
        for (who, v) in whos {
            let rows: Vec<(&str, &Value)> = if who == "e2e_latency_us" {
                vec![("end-to-end latency", v)]
            } else if who.starts_with("host_baseline") {
                vec![("timer wake latency", &v["wake_latency_us"])]
            } else {
                vec![
                    ("timer wake latency", &v["wake_latency_us"]),
                    ("input wait", &v["input_wait_us"]),
                    ("start latency", &v["start_latency_us"]),
                    ("execution", &v["exec_us"]),
                ]
            };
            for (q, p) in rows {
                // Not measured: absent, or all zero (no clock in this mode; the host probe
                // has no execution time).
                if p.is_null() || p["max"].as_f64() == Some(0.0) {
                    continue;
                }
                any = true;
                let misses = if q == "execution" {
                    num(&v["deadline_misses"])
                } else {
                    String::new()
                };
                let _ = writeln!(
                    rows_html,
                    "<tr><td title=\"timing.{}\">{}</td><td>{q}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{misses}</td></tr>",
                    escape(who),
                    escape(&labels::timing_who(who)),
                    num(&p["p50"]),
                    num(&p["p99"]),
                    num(&p["p999"]),
                    num(&p["max"])
                );
            }
        }
        if any {
            h.push_str(
                "<table id=\"timing\"><tr><th>who</th><th>quantity</th><th>p50 [µs]</th><th>p99 [µs]</th>\
                 <th>p99.9 [µs]</th><th>max [µs]</th><th>deadline misses</th></tr>\n",
            );
            h.push_str(&rows_html);
            h.push_str("</table>\n");
        } else {
            h.push_str("<p>No wall-clock timing in this mode.</p>\n");
        }
    }
    // Faults: the reaction columns a run has values for (the comparison with the fault-free
    // run needs one; the switch-over and corridor only a redundant system has).
    h.push_str("<h2>Faults</h2>\n");
    match s["faults"].as_array() {
        Some(f) if !f.is_empty() => {
            const OPTIONAL: [(&str, &str); 5] = [
                ("switch_over_cycles", "switch-over [cycles]"),
                (
                    "peak_lateral_deviation_m",
                    "peak lateral deviation from the fault-free run [m]",
                ),
                (
                    "integral_lateral_deviation_m_s",
                    "integral of the lateral deviation from the fault-free run [m s]",
                ),
                (
                    "peak_yaw_rate_error_rad_s",
                    "peak yaw-rate difference from the fault-free run [rad/s]",
                ),
                ("within_corridor", "within 0.3 m of the fault-free run"),
            ];
            let shown: Vec<(&str, &str)> = OPTIONAL
                .into_iter()
                .filter(|(k, _)| f.iter().any(|x| !x[*k].is_null()))
                .collect();
            h.push_str("<table id=\"faults\"><tr><th>kind</th><th>target</th><th>start [s]</th><th>end [s]</th><th>detected [s]</th><th>detected by</th><th>reaction</th>");
            for (k, head) in &shown {
                let _ = write!(h, "<th title=\"faults[].{k}\">{head}</th>");
            }
            h.push_str("</tr>\n");
            for x in f {
                let _ = write!(
                    h,
                    "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>",
                    escape(x["kind"].as_str().unwrap_or("")),
                    escape(x["target"].as_str().unwrap_or("")),
                    instant(&x["start_s"]),
                    instant(&x["end_s"]),
                    instant(&x["detected_s"]),
                    escape(x["detected_by"].as_str().unwrap_or("")),
                    escape(x["reaction"].as_str().unwrap_or(""))
                );
                for (k, _) in &shown {
                    let cell = match &x[*k] {
                        Value::Bool(true) => "yes".to_string(),
                        Value::Bool(false) => "no".to_string(),
                        v => num(v),
                    };
                    let _ = write!(h, "<td>{cell}</td>");
                }
                h.push_str("</tr>\n");
            }
            h.push_str("</table>\n");
        }
        _ => h.push_str("<p>No faults injected.</p>\n"),
    }
    if !r.events.is_empty() {
        h.push_str("<table id=\"fault-events\"><tr><th>t [s]</th><th>cycle</th><th>event</th><th>kind</th><th>target</th><th>detail</th></tr>\n");
        // In time order (the schedule's edges and the analysis's detections and reactions
        // come in separately); equal cycles keep their order.
        let mut events: Vec<&FaultEvent> = r.events.iter().collect();
        events.sort_by_key(|e| e.cycle);
        for e in events {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                instant(&serde_json::json!(e.time_s)),
                e.cycle,
                escape(&e.event),
                escape(&e.kind),
                escape(&e.target),
                escape(&e.detail)
            );
        }
        h.push_str("</table>\n");
    }
    if !r.warnings.is_empty() {
        h.push_str("<h2>Warnings</h2>\n<ul>\n");
        for w in r.warnings {
            let _ = writeln!(h, "<li>{}</li>", escape(w));
        }
        h.push_str("</ul>\n");
    }
    // Plots.
    let _ = writeln!(
        h,
        "<h2>Plots</h2>\n<p id=\"figures-status\" data-expected=\"{}\">loading figures</p>",
        r.plots.len()
    );
    if r.fault_free_overlay {
        let _ = writeln!(
            h,
            "<p id=\"fault-free-note\">Grey dashed lines labelled &ldquo;{}&rdquo;: the same scenario run without its faults (in process, same seed), for comparison; the path figure also shows the lateral deviation from it.</p>",
            crate::report::plots::FAULT_FREE_LABEL
        );
    }
    let embedded = r.plots_base64.filter(|b| b.len() == r.plots.len());
    for (k, p) in r.plots.iter().enumerate() {
        let encoded = match embedded {
            Some(b) => std::borrow::Cow::Borrowed(b[k].as_str()),
            None => {
                let bytes =
                    std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?;
                std::borrow::Cow::Owned(base64(&bytes))
            }
        };
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let overlaid = r.fault_free_overlay
            && crate::report::plots::FAULT_FREE_FIGURES.contains(&name.as_str());
        let _ = writeln!(
            h,
            "<figure id=\"fig-{n}\"><img class=\"plot\" alt=\"{n}\" src=\"data:image/png;base64,{}\"><figcaption>plots/{n}{}</figcaption></figure>",
            encoded,
            if overlaid {
                " &ndash; with the fault-free run (grey, dashed)"
            } else {
                ""
            },
            n = escape(&name)
        );
    }
    // The full list after the figures: the key figures above are what a reviewer reads.
    h.push_str(&all_metrics);
    // What the run directory holds, and what every column means.
    h.push_str("<h2>Files of this run directory</h2>\n<table id=\"files\">\n");
    for (f, what) in file_rows(r.files) {
        let _ = writeln!(
            h,
            "<tr><td><code>{}</code></td><td>{what}</td></tr>",
            escape(f)
        );
    }
    h.push_str("</table>\n");
    let own = |cols: &[&str],
               units: &[&'static str],
               docs: &[&str]|
     -> Vec<(String, &'static str, String)> {
        cols.iter()
            .zip(units)
            .zip(docs)
            .map(|((c, u), d)| (c.to_string(), *u, d.to_string()))
            .collect()
    };
    let mut signal_cols = own(
        SignalRow::COLUMNS,
        SignalRow::UNITS,
        SignalRow::DESCRIPTIONS,
    );
    signal_cols.extend(r.meta.signal_layout.shadow_columns());
    for (file, cols) in [
        ("signals.csv", signal_cols),
        ("timing.csv", r.meta.timing_layout.columns()),
    ] {
        let _ = writeln!(
            h,
            "<details><summary>Columns of <code>{file}</code></summary>\n<table><tr><th>column</th><th>unit</th><th>meaning</th></tr>"
        );
        for (c, u, d) in &cols {
            let _ = writeln!(
                h,
                "<tr><td><code>{c}</code></td><td>{}</td><td>{}</td></tr>",
                escape(u),
                escape(d)
            );
        }
        h.push_str("</table></details>\n");
    }
    // Scenario.
    let _ = writeln!(
        h,
        "<h2>Scenario as run</h2>\n<pre id=\"scenario\">{}</pre>",
        escape(&r.meta.scenario_toml)
    );
    // Collapsed: the same numbers as the tables above, for whoever wants the raw file.
    let _ = writeln!(
        h,
        "<h2>summary.json</h2>\n<details id=\"summary-json\"><summary>the file as written (every digit)</summary><pre>{}</pre></details>",
        escape(&serde_json::to_string_pretty(s)?)
    );
    h.push_str(
        "<script>window.addEventListener('load',function(){var im=document.querySelectorAll('img.plot');var n=0;\
         im.forEach(function(i){i.setAttribute('data-width',i.naturalWidth);if(i.complete&&i.naturalWidth>0)n++;});\
         var s=document.getElementById('figures-status');s.textContent=n+' of '+im.length+' figures shown';\
         s.setAttribute('data-shown',n);});</script>\n</body></html>\n",
    );
    Ok(with_contents(h))
}

/// Gives every section heading an id and puts a list of contents before the first one: the
/// sections, and under "Plots" a link to each figure (`<figure id="fig-...">`).
fn with_contents(page: String) -> String {
    let slug = |t: &str| {
        let s: String = t
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() {
                    c.to_ascii_lowercase()
                } else {
                    '-'
                }
            })
            .collect();
        format!("sec-{}", s.trim_matches('-'))
    };
    let figures: Vec<&str> = page
        .match_indices("<figure id=\"fig-")
        .filter_map(|(i, m)| {
            let rest = &page[i + m.len()..];
            rest.find('"').map(|end| &rest[..end])
        })
        .collect();
    let mut out = String::with_capacity(page.len() + 2048);
    let mut nav = String::from("<nav id=\"contents\"><b>Contents:</b> <ul>");
    let mut rest = page.as_str();
    let mut first = None;
    while let Some(i) = rest.find("<h2>") {
        let Some(end) = rest[i..].find("</h2>") else {
            break;
        };
        let title = &rest[i + 4..i + end];
        let id = slug(title);
        out.push_str(&rest[..i]);
        first.get_or_insert(out.len());
        let _ = write!(out, "<h2 id=\"{id}\">{title}</h2>");
        let _ = write!(nav, "<li><a href=\"#{id}\">{title}</a>");
        if title == "Plots" && !figures.is_empty() {
            nav.push_str("<ul>");
            for f in &figures {
                let _ = write!(nav, "<li><a href=\"#fig-{f}\">{f}</a></li>");
            }
            nav.push_str("</ul>");
        }
        nav.push_str("</li>");
        rest = &rest[i + end + 5..];
    }
    out.push_str(rest);
    nav.push_str("</ul></nav>\n");
    // Where the page marks the place (before a layout wrapper that holds the first heading),
    // else before the first heading.
    if let Some(at) = out.find(CONTENTS_MARK) {
        out.replace_range(at..at + CONTENTS_MARK.len(), &nav);
    } else if let Some(at) = first {
        out.insert_str(at, &nav);
    }
    out
}

/// Where [`with_contents`] puts the list of contents.
const CONTENTS_MARK: &str = "<!--contents-->";

/// Renders and writes the page.
pub fn write(path: &Path, r: &ReportInput<'_>) -> anyhow::Result<()> {
    let page = render(r)?;
    std::fs::write(path, page).with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::badge_text;
    use crate::mode::Mode;
    use serde_json::json;

    #[test]
    fn the_contents_link_every_section_and_figure() {
        let page = "<h1>x</h1>\n<h2>Criteria</h2>\n<p>a</p><h2>Plots</h2>\n\
                    <figure id=\"fig-yaw_rate.png\"><img></figure><h2>summary.json</h2>"
            .to_string();
        let out = super::with_contents(page);
        assert!(
            out.starts_with("<h1>x</h1>\n<nav id=\"contents\">"),
            "{out}"
        );
        for link in [
            "#sec-criteria",
            "#sec-plots",
            "#fig-yaw_rate.png",
            "#sec-summary-json",
        ] {
            let target = link.trim_start_matches('#');
            assert!(out.contains(&format!("href=\"{link}\"")), "{link}: {out}");
            assert!(out.contains(&format!("id=\"{target}\"")), "{target}: {out}");
        }
        assert_eq!(out.matches("<h2 id=").count(), 3);
        // A marked place wins: outside the wrapper that holds the first heading.
        let page = "<h1>x</h1>\n<!--contents--><div><h2>Criteria</h2></div>".to_string();
        let out = super::with_contents(page);
        assert!(
            out.contains("</nav>\n<div><h2 id=\"sec-criteria\">"),
            "{out}"
        );
        assert!(!out.contains("<!--contents-->"));
    }

    #[test]
    fn the_badge_says_what_happened_and_counts_late_cycles_in_realtime() {
        let rt = json!({"result": "ok", "late_cycles": 51, "deadline_misses": 137});
        assert_eq!(
            badge_text(&rt, Mode::Realtime),
            "ok, 51 late cycles (not bit-identical to lockstep)"
        );
        let clean = json!({"result": "ok", "late_cycles": 0});
        assert_eq!(badge_text(&clean, Mode::Realtime), "ok, no late cycle");
        let failed = json!({"result": "failed", "late_cycles": 0});
        assert_eq!(badge_text(&failed, Mode::Lockstep), "failed");
    }
}
