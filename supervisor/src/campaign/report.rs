//! The files of a finished campaign directory, written alike by a campaign, a shard and a
//! merge: `results.csv`, `coverage.csv`, `campaign.json`, `summary.png` and `report.html`.

use super::coverage::{coverage, write_csv, Coverage, Status, COVERAGE_CSV};
use super::plan::{Manifest, PlanError};
use super::results::{write_results, ResultRow};
use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::Path;

/// Writes every output of a finished directory. `kinds_of` gives a row's injected kinds
/// (`;`-separated, from the plan) for the coverage's "never injected". Fills the manifest's
/// counts; its times and rate are the caller's.
pub fn write_outputs<'a>(
    dir: &Path,
    manifest: &mut Manifest,
    rows: &[ResultRow],
    kinds_of: impl Fn(&str) -> &'a str,
) -> anyhow::Result<()> {
    write_results(&dir.join("results.csv"), rows)?;
    let injected: BTreeSet<String> = rows
        .iter()
        .flat_map(|r| kinds_of(&r.variant_id).split(';'))
        .filter(|k| !k.is_empty())
        .map(str::to_string)
        .collect();
    let cov = coverage(rows, &injected);
    write_csv(&dir.join(COVERAGE_CSV), &cov, rows)?;
    manifest.runs = rows.len();
    manifest.reference_runs = rows.iter().filter(|r| r.kind == "none").count();
    manifest.passed = rows.iter().filter(|r| r.pass).count();
    manifest.failed = rows.len() - manifest.passed;
    manifest.simulated_s = rows.iter().map(|r| r.duration_s).sum();
    manifest
        .write(dir)
        .map_err(|e: PlanError| anyhow::anyhow!(e))?;
    let fault_runs: Vec<crate::report::FaultRun> = rows
        .iter()
        .filter(|r| r.kind != "none")
        .map(|r| crate::report::FaultRun {
            pass: r.pass,
            detection_latency_cycles: r.detection_latency_cycles,
            peak_lateral_deviation_m: r.peak_lateral_deviation_m,
        })
        .collect();
    if let Err(e) = crate::report::draw_campaign_summary(&dir.join("summary.png"), &fault_runs) {
        eprintln!("warning: summary.png: {e:#}");
    }
    let html = report_html(manifest, rows, &cov);
    std::fs::write(dir.join("report.html"), html)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", dir.join("report.html").display()))?;
    Ok(())
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn num(x: Option<f64>, digits: usize) -> String {
    x.map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// The campaign's report.html: counts, the figure, the coverage matrix per fault kind, the
/// worst variants, the kinds never injected and the failures.
pub fn report_html(m: &Manifest, rows: &[ResultRow], cov: &Coverage) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>campaign {name}</title>\
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse;margin:0.5em 0 1.5em}}\
td,th{{border:1px solid #bbb;padding:2px 6px;font-size:13px}}.pass{{background:#bfe8c8}}\
.fail{{background:#f3b4b4}}.nc{{background:#eee;color:#888}}</style></head><body>\
<h1>campaign {name}</h1><p>{desc}</p><p>{runs} variants ({refs} reference runs), \
<b>{failed} failed</b>; {sim:.1} s simulated; shard {shard}; campaign file fingerprint {fp}</p>\
<img src=\"summary.png\" width=\"900\">",
        name = esc(&m.campaign),
        desc = esc(&m.description),
        runs = m.runs,
        refs = m.reference_runs,
        failed = m.failed,
        sim = m.simulated_s,
        shard = if m.shard.is_empty() { "merged" } else { &m.shard },
        fp = m.fingerprint,
    );
    coverage_html(&mut h, rows, cov);
    let _ = write!(h, "<h2>Failures</h2>");
    let failures: Vec<&ResultRow> = rows.iter().filter(|r| !r.pass).collect();
    if failures.is_empty() {
        h.push_str("<p>none</p>");
    } else {
        h.push_str("<table><tr><th>id</th><th>variant</th><th>why</th></tr>");
        for r in failures {
            let _ = write!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{}</td></tr>",
                r.id,
                esc(&r.variant),
                esc(&r.fail_reason)
            );
        }
        h.push_str("</table>");
    }
    h.push_str("<p>The table: <a href=\"results.csv\">results.csv</a>; the coverage: <a href=\"coverage.csv\">coverage.csv</a>.</p></body></html>\n");
    h
}

/// The coverage section: per kind a target x onset table, then the worst variants and the
/// kinds never injected.
fn coverage_html(h: &mut String, rows: &[ResultRow], cov: &Coverage) {
    h.push_str(
        "<h2>Coverage: fault kind x target x onset</h2><p>Each cell: variants passed/injected \
(green all passed, red some failed, grey not covered: a target docs/faults.md lists for the kind, \
or an onset of the campaign, that no variant injected).</p>",
    );
    let kinds: Vec<&str> = {
        let mut k: Vec<&str> = cov.elements.iter().map(|e| e.kind.as_str()).collect();
        k.dedup();
        k
    };
    for kind in kinds {
        let _ = write!(h, "<h3>{}</h3><table><tr><th>target</th>", esc(kind));
        for t in &cov.instants_s {
            let _ = write!(h, "<th>{t} s</th>");
        }
        h.push_str("</tr>");
        let mut targets: Vec<&str> = cov
            .elements
            .iter()
            .filter(|e| e.kind == kind)
            .map(|e| e.target.as_str())
            .collect();
        targets.dedup();
        for target in targets {
            let _ = write!(h, "<tr><td>{}</td>", esc(target));
            for e in cov
                .elements
                .iter()
                .filter(|e| e.kind == kind && e.target == target)
            {
                let (class, text) = match e.status() {
                    Status::NotCovered => ("nc", "-".to_string()),
                    Status::Pass => ("pass", format!("{}/{}", e.variants, e.variants)),
                    Status::Fail => ("fail", format!("{}/{}", e.variants - e.failed, e.variants)),
                };
                let title = e.worst.map_or(String::new(), |i| {
                    format!(" title=\"worst: {}\"", esc(&rows[i].variant))
                });
                let _ = write!(h, "<td class=\"{class}\"{title}>{text}</td>");
            }
            h.push_str("</tr>");
        }
        h.push_str("</table>");
    }
    h.push_str("<h2>Worst variant per element</h2><table><tr><th>kind</th><th>target</th><th>onset [s]</th>\
<th>status</th><th>worst variant</th><th>peak lateral deviation [m]</th><th>detection latency [cycles]</th><th>why it failed</th></tr>");
    let mut covered: Vec<_> = cov.elements.iter().filter(|e| e.worst.is_some()).collect();
    // Failed elements first, then by the worst variant's deviation.
    covered.sort_by(|a, b| {
        let dev = |e: &super::coverage::Element| {
            e.worst
                .and_then(|i| rows[i].peak_lateral_deviation_m)
                .unwrap_or(f64::NEG_INFINITY)
        };
        a.status().cmp(&b.status()).then(dev(b).total_cmp(&dev(a)))
    });
    for e in covered {
        let r = &rows[e.worst.expect("covered")];
        let class = if e.status() == Status::Fail {
            "fail"
        } else {
            "pass"
        };
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td class=\"{class}\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&e.kind),
            esc(&e.target),
            e.start_s,
            e.status().name(),
            esc(&r.variant),
            num(r.peak_lateral_deviation_m, 3),
            r.detection_latency_cycles.map_or("-".into(), |c| c.to_string()),
            esc(&r.fail_reason)
        );
    }
    h.push_str("</table><h2>Fault kinds never injected</h2>");
    if cov.never_injected.is_empty() {
        h.push_str("<p>none: every kind of docs/faults.md was injected</p>");
    } else {
        let _ = write!(
            h,
            "<p>{} of the kinds of docs/faults.md: {}</p>",
            cov.never_injected.len(),
            cov.never_injected
                .iter()
                .map(|k| format!("<code>{}</code>", esc(k)))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
}
