//! `report.html`: one self-contained page per run (plots embedded as base64 data URIs, no
//! external resources), to open in a browser or attach to a review: the result, the
//! criteria with value and limit, the metrics, the timing table, the faults, every plot and
//! the scenario as run.
//!
//! A small inline script marks each figure with its decoded width (`data-width`) and writes
//! the number of figures shown into `#figures-status`, so a headless browser (`chromium
//! --dump-dom`) can check that the page really shows its figures.

use crate::analysis::{CriterionResult, Metrics};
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

/// Standard base64 (RFC 4648, with padding).
pub fn base64(data: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    // Bytes first (pushing chars into a String was most of the report's cost).
    let mut o = Vec::with_capacity(data.len().div_ceil(3) * 4);
    let chunks = data.chunks_exact(3);
    let rest = chunks.remainder();
    for c in chunks {
        let n = (c[0] as u32) << 16 | (c[1] as u32) << 8 | c[2] as u32;
        o.extend_from_slice(&[
            T[(n >> 18) as usize & 63],
            T[(n >> 12) as usize & 63],
            T[(n >> 6) as usize & 63],
            T[n as usize & 63],
        ]);
    }
    if !rest.is_empty() {
        let b = [rest[0], *rest.get(1).unwrap_or(&0)];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8;
        o.push(T[(n >> 18) as usize & 63]);
        o.push(T[(n >> 12) as usize & 63]);
        o.push(if rest.len() > 1 {
            T[(n >> 6) as usize & 63]
        } else {
            b'='
        });
        o.push(b'=');
    }
    String::from_utf8(o).expect("base64 is ASCII")
}

/// A number for a table cell.
fn num(v: &Value) -> String {
    match v {
        Value::Null => "n/a".into(),
        Value::Number(n) => match n.as_f64() {
            Some(f) if n.is_f64() => {
                if f != 0.0 && (f.abs() < 1e-3 || f.abs() >= 1e6) {
                    format!("{f:.4e}")
                } else {
                    format!("{}", (f * 1e6).round() / 1e6)
                }
            }
            _ => n.to_string(),
        },
        Value::String(t) => escape(t),
        other => escape(&other.to_string()),
    }
}

fn fnum(v: f64) -> String {
    num(&serde_json::json!(v))
}

pub(crate) const STYLE: &str = "body{font-family:system-ui,sans-serif;margin:2em;max-width:1200px;color:#222}\
table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}\
th{background:#f0f0f0}.pass{color:#080;font-weight:bold}.fail{color:#b00;font-weight:bold}\
.badge{display:inline-block;padding:2px 10px;border-radius:4px;color:#fff}.ok{background:#2a2}.aborted{background:#c22}.failed{background:#c60}\
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #ddd}pre{background:#f7f7f7;padding:1em;overflow:auto}";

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
        "<table><tr><th>mode</th><td>{}</td><th>seed</th><td>{}</td><th>cycles</th><td>{}</td><th>period</th><td>{} us</td></tr></table>",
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
        "<table id=\"run-facts\"><tr><th>sbw</th><td>{}{}</td><th>host</th><td>{}</td><th>wall time</th><td>{} s</td><th>deadline misses</th><td>{}</td></tr></table>",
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
            "not measured (no wall-clock deadlines in this mode)".to_string()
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
    // Criteria.
    h.push_str("<h2>Criteria</h2>\n");
    if r.criteria.is_empty() {
        h.push_str("<p>The scenario states no criteria.</p>\n");
    } else {
        h.push_str("<table id=\"criteria\"><tr><th>criterion</th><th>value</th><th>limit</th><th>verdict</th></tr>\n");
        for c in r.criteria {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{} {}</td><td class=\"{}\">{}</td></tr>",
                escape(&c.name),
                fnum(c.value),
                if c.bound == "max" { "&le;" } else { "&ge;" },
                fnum(c.limit),
                if c.passed { "pass" } else { "fail" },
                match (c.measured, c.passed) {
                    (false, _) => "not measured in this mode",
                    (true, true) => "pass",
                    (true, false) => "FAIL",
                }
            );
        }
        h.push_str("</table>\n");
    }
    // Key figures: the quantities the paper quotes, in its units.
    let m = &s["metrics"];
    let deg = |v: &Value| {
        v.as_f64()
            .map_or(Value::Null, |x| serde_json::json!(x.to_degrees()))
    };
    let g = |v: &Value| {
        v.as_f64()
            .map_or(Value::Null, |x| serde_json::json!(x / 9.80665))
    };
    let key: [(&str, Value); 8] = [
        ("max |yaw rate| [deg/s]", deg(&m["max_abs_yaw_rate_rad_s"])),
        ("yaw rate at 3 s [deg/s]", deg(&m["yaw_rate_at_3s_rad_s"])),
        ("max |ay| [g]", g(&m["max_abs_ay"])),
        ("distance covered at 3 s [m]", m["distance_at_3s_m"].clone()),
        (
            "max lateral deviation [m]",
            m["max_lateral_deviation_m"].clone(),
        ),
        (
            "max |steering-wheel motor torque| [N m]",
            m["max_sw_motor_torque_nm"].clone(),
        ),
        (
            "max |front-wheel motor torque| [N m]",
            m["max_fw_motor_torque_nm"].clone(),
        ),
        ("RMS yaw-rate error [deg/s]", deg(&m["rms_yaw_rate_error"])),
    ];
    h.push_str("<h2>Key figures</h2>\n<table id=\"key-figures\">\n");
    for (k, v) in &key {
        let _ = writeln!(h, "<tr><th>{}</th><td>{}</td></tr>", escape(k), num(v));
    }
    h.push_str("</table>\n");
    // Metrics, in the order of the `Metrics` struct (the contract's first).
    h.push_str("<h2>Metrics</h2>\n<table id=\"metrics\"><tr><th>metric</th><th>value</th></tr>\n");
    if let Some(obj) = m.as_object() {
        let order = Metrics::KEYS;
        let rest = obj
            .keys()
            .filter(|k| !order.contains(&k.as_str()))
            .map(String::as_str);
        for k in order.iter().copied().chain(rest) {
            if let Some(v) = obj.get(k) {
                let _ = writeln!(h, "<tr><td>{}</td><td>{}</td></tr>", escape(k), num(v));
            }
        }
    }
    h.push_str("</table>\n");
    // Timing.
    h.push_str("<h2>Timing</h2>\n");
    if let Some(t) = s["timing"].as_object() {
        let mut rows_html = String::new();
        let mut any = false;
        for (who, v) in t {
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
                    "<tr><td>{}</td><td>{q}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{misses}</td></tr>",
                    escape(who),
                    num(&p["p50"]),
                    num(&p["p99"]),
                    num(&p["p999"]),
                    num(&p["max"])
                );
            }
        }
        if any {
            h.push_str(
                "<table id=\"timing\"><tr><th>who</th><th>quantity</th><th>p50 [us]</th><th>p99 [us]</th>\
                 <th>p99.9 [us]</th><th>max [us]</th><th>deadline misses</th></tr>\n",
            );
            h.push_str(&rows_html);
            h.push_str("</table>\n");
        } else {
            h.push_str("<p>No wall-clock timing in this mode.</p>\n");
        }
    }
    // Faults.
    h.push_str("<h2>Faults</h2>\n");
    match s["faults"].as_array() {
        Some(f) if !f.is_empty() => {
            // The redundant system's reaction figures, when the run has them.
            let redundant = f.iter().any(|x| x.get("within_corridor").is_some());
            h.push_str("<table id=\"faults\"><tr><th>kind</th><th>target</th><th>start [s]</th><th>end [s]</th><th>detected [s]</th><th>detected by</th><th>reaction</th>");
            if redundant {
                h.push_str("<th>switch-over [cycles]</th><th>peak deviation from the fault-free run [m]</th><th>integral deviation [m s]</th><th>peak yaw-rate error [rad/s]</th><th>in the 0.3 m corridor</th>");
            }
            h.push_str("</tr>\n");
            for x in f {
                let _ = write!(
                    h,
                    "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>",
                    escape(x["kind"].as_str().unwrap_or("")),
                    escape(x["target"].as_str().unwrap_or("")),
                    num(&x["start_s"]),
                    num(&x["end_s"]),
                    num(&x["detected_s"]),
                    escape(x["detected_by"].as_str().unwrap_or("")),
                    escape(x["reaction"].as_str().unwrap_or(""))
                );
                if redundant {
                    let corridor = match x["within_corridor"].as_bool() {
                        Some(true) => "yes",
                        Some(false) => "no",
                        None => "",
                    };
                    let _ = write!(
                        h,
                        "<td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{corridor}</td>",
                        num(&x["switch_over_cycles"]),
                        num(&x["peak_lateral_deviation_m"]),
                        num(&x["integral_lateral_deviation_m_s"]),
                        num(&x["peak_yaw_rate_error_rad_s"]),
                    );
                }
                h.push_str("</tr>\n");
            }
            h.push_str("</table>\n");
        }
        _ => h.push_str("<p>No faults injected.</p>\n"),
    }
    if !r.events.is_empty() {
        h.push_str("<table id=\"fault-events\"><tr><th>t [s]</th><th>cycle</th><th>event</th><th>kind</th><th>target</th><th>detail</th></tr>\n");
        for e in r.events {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                fnum(e.time_s),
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
        let _ = writeln!(
            h,
            "<figure id=\"fig-{n}\"><img class=\"plot\" alt=\"{n}\" src=\"data:image/png;base64,{}\"><figcaption>{n}</figcaption></figure>",
            encoded,
            n = escape(&name)
        );
    }
    // What the run directory holds, and what every column means.
    h.push_str("<h2>Files of this run directory</h2>\n<table id=\"files\">\n");
    for (f, what) in RUN_FILES {
        let _ = writeln!(h, "<tr><td><code>{f}</code></td><td>{what}</td></tr>");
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
    let _ = writeln!(
        h,
        "<h2>summary.json</h2>\n<pre>{}</pre>",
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
    let mut nav = String::from("<nav id=\"contents\"><b>Contents</b><ul>");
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
    if let Some(at) = first {
        out.insert_str(at, &nav);
    }
    out
}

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
