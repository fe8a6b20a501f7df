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
            id: r.id,
            pass: r.pass,
            detection_latency_cycles: r.detection_latency_cycles,
            peak_lateral_deviation_m: r.peak_lateral_deviation_m,
        })
        .collect();
    if let Err(e) = crate::report::draw_campaign_summary(&dir.join("summary.png"), &fault_runs) {
        eprintln!("warning: summary.png: {e:#}");
    }
    let links: Vec<Option<String>> = rows.iter().map(|r| run_link(dir, r)).collect();
    let html = report_html(manifest, rows, &cov, &links);
    std::fs::write(dir.join("report.html"), html)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", dir.join("report.html").display()))?;
    Ok(())
}

/// The relative link from report.html to a variant's kept run directory (`--keep-runs`):
/// its report.html when it has one, else the directory itself; None when it was not kept.
fn run_link(dir: &Path, r: &ResultRow) -> Option<String> {
    let run = dir.join("runs").join(&r.variant);
    if r.variant.is_empty() || !run.is_dir() {
        return None;
    }
    let rel = format!(
        "{}/",
        crate::report::compare_page::href(&Path::new("runs").join(&r.variant))
    );
    Some(if run.join("report.html").is_file() {
        format!("{rel}report.html")
    } else {
        rel
    })
}

/// A word for a POSIX shell: as it is when it needs no quoting, else in single quotes.
fn shell_word(s: &str) -> String {
    let plain = !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"-._/=:+,@%".contains(&b));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The command that runs this one variant again (with its reference), keeping its run
/// directory to look at; None for a row without a stable id (written by an older `sbw`).
fn rerun_line(campaign_file: &Path, r: &ResultRow) -> Option<String> {
    if r.variant_id.is_empty() {
        return None;
    }
    let file = if campaign_file.as_os_str().is_empty() {
        "CAMPAIGN.toml".to_string()
    } else {
        shell_word(&campaign_file.to_string_lossy())
    };
    Some(format!(
        "sbw campaign {file} --only {} --keep-runs all",
        shell_word(&r.variant_id)
    ))
}

fn esc(s: &str) -> String {
    crate::report::html::escape(s)
}

/// A number for people: 4 significant digits, no binary noise, no -0.
fn human(x: f64) -> String {
    let r = crate::report::numbers::round_sig(x, 4);
    if r != 0.0 && r.is_finite() && (r.abs() >= 1e6 || r.abs() < 1e-3) {
        format!("{r:.3e}")
    } else {
        r.to_string()
    }
}

fn num(x: Option<f64>) -> String {
    x.map_or("-".into(), human)
}

/// The sort key of a numeric cell: empty (sorted last) when there is no finite value.
fn key(x: Option<f64>) -> String {
    x.filter(|v| v.is_finite())
        .map_or(String::new(), |v| v.to_string())
}

/// Sorts every `table.sortable` by the column whose header is clicked (again: the other
/// way). Cells sort by their `data-v`; empty keys ("not detected", "-") stay last either way.
const SORT_SCRIPT: &str = "<script>document.querySelectorAll('table.sortable').forEach(function(t){\
var hs=t.tHead.rows[0].cells;Array.prototype.forEach.call(hs,function(th,i){\
th.addEventListener('click',function(){var asc=th.getAttribute('data-dir')!=='asc';\
Array.prototype.forEach.call(hs,function(o){o.removeAttribute('data-dir')});th.setAttribute('data-dir',asc?'asc':'desc');\
var n=th.getAttribute('data-type')==='num';var b=t.tBodies[0];var rs=Array.prototype.slice.call(b.rows);\
rs.sort(function(p,q){var x=p.cells[i].getAttribute('data-v'),y=q.cells[i].getAttribute('data-v');\
var ex=!x,ey=!y;if(ex||ey){return ex===ey?0:(ex?1:-1);}\
var c=n?parseFloat(x)-parseFloat(y):x.localeCompare(y);return asc?c:-c;});\
rs.forEach(function(r){b.appendChild(r)});});});});</script>";

/// The campaign's report.html: counts, the figure, the table of every variant (failed
/// first, sortable by any column), the coverage matrix per fault kind, the worst variants
/// and the kinds never injected. `links[i]`: the relative link to row i's kept run.
pub fn report_html(
    m: &Manifest,
    rows: &[ResultRow],
    cov: &Coverage,
    links: &[Option<String>],
) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>campaign {name}</title>\
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse;margin:0.5em 0 1.5em}}\
td,th{{border:1px solid #bbb;padding:2px 6px;font-size:13px}}.pass{{background:#bfe8c8}}\
.fail{{background:#f3b4b4}}.nc{{background:#eee;color:#888}}\
table.sortable th{{cursor:pointer;background:#f0f0f0}}th[data-dir=asc]::after{{content:\" \\25B2\"}}\
th[data-dir=desc]::after{{content:\" \\25BC\"}}code{{font-size:12px}}</style></head><body>\
<h1>campaign {name}</h1><p>{desc}</p><p>{runs} variants ({refs} reference runs), \
<b>{failed} failed</b>; {sim} s simulated; shard {shard}; campaign file fingerprint {fp}</p>\
<figure><img src=\"summary.png\" width=\"900\" alt=\"summary.png\"><figcaption>summary.png: \
one point per fault run (reference runs left out), at its variant's id (the id column of the \
table below), green passed, red failed. Top: detection latency plus one, in control cycles, \
on a log scale (1 = detected in the onset cycle); a cross in the grey strip above it, marked \"not detected\", \
is a fault that was never detected. Bottom: peak lateral deviation from the fault-free \
reference run, in metres.</figcaption></figure>",
        name = esc(&m.campaign),
        desc = esc(&m.description),
        runs = m.runs,
        refs = m.reference_runs,
        failed = m.failed,
        sim = human(m.simulated_s),
        shard = if m.shard.is_empty() { "merged" } else { &m.shard },
        fp = esc(&m.fingerprint),
    );
    variants_html(&mut h, m, rows, links);
    coverage_html(&mut h, rows, cov);
    h.push_str("<p>The table: <a href=\"results.csv\">results.csv</a>; the coverage: <a href=\"coverage.csv\">coverage.csv</a>.</p>");
    h.push_str(SORT_SCRIPT);
    h.push_str("</body></html>\n");
    h
}

/// The table of every variant: failed first (then by id), each with its reason, the numbers
/// the verdict rests on, a link to its kept run and the line that runs it again.
fn variants_html(h: &mut String, m: &Manifest, rows: &[ResultRow], links: &[Option<String>]) {
    let _ = write!(
        h,
        "<h2 id=\"variants\">Variants</h2><p>Every variant, failed first. Click a column header to \
sort by it (again: the other way); \"not detected\" and \"-\" (not applicable) sort last. The \
rerun line runs the one variant again with its reference run and keeps their run directories{note}. \
A kept run directory holds its signals.csv, summary.json, figures and report.html (linked in the run directory column).</p>\
<table id=\"variants\" class=\"sortable\"><thead><tr>\
<th data-type=\"num\">id</th><th data-type=\"text\">variant</th><th data-type=\"text\">kind</th>\
<th data-type=\"text\">target</th><th data-type=\"num\">onset (seconds)</th>\
<th data-type=\"num\">verdict</th><th data-type=\"text\">reason</th>\
<th data-type=\"num\">detection latency (control cycles)</th>\
<th data-type=\"num\">peak lateral deviation (metres)</th>\
<th data-type=\"text\">run directory</th><th data-type=\"text\">rerun</th></tr></thead><tbody>",
        note = if m.campaign_file.as_os_str().is_empty() {
            " (this directory does not record its campaign file: put it for CAMPAIGN.toml)"
        } else {
            ""
        }
    );
    let mut order: Vec<usize> = (0..rows.len()).collect();
    order.sort_by_key(|&i| (rows[i].pass, rows[i].id));
    for i in order {
        let r = &rows[i];
        let reference = r.kind == "none";
        let text = |s: &str| {
            if s.is_empty() {
                "<td data-v=\"\">-</td>".to_string()
            } else {
                format!("<td data-v=\"{0}\">{0}</td>", esc(s))
            }
        };
        let latency = match (reference, r.detection_latency_cycles) {
            (true, _) => "<td data-v=\"\">-</td>".to_string(),
            (false, Some(c)) => format!("<td data-v=\"{c}\">{c}</td>"),
            (false, None) => "<td data-v=\"\">not detected</td>".to_string(),
        };
        let link = match links.get(i).and_then(Option::as_ref) {
            Some(l) => format!(
                "<td data-v=\"{v}\"><a href=\"{l}\">{v}</a></td>",
                l = esc(l),
                v = esc(&r.variant)
            ),
            None => "<td data-v=\"\">-</td>".to_string(),
        };
        let rerun = match rerun_line(&m.campaign_file, r) {
            Some(c) => format!("<td data-v=\"{0}\"><code>{0}</code></td>", esc(&c)),
            None => "<td data-v=\"\">-</td>".to_string(),
        };
        let _ = write!(
            h,
            "<tr class=\"{cls}\" data-variant-id=\"{vid}\"><td data-v=\"{id}\">{id}</td>{variant}{kind}{target}\
<td data-v=\"{onset_k}\">{onset}</td><td data-v=\"{pass_k}\">{verdict}</td>{reason}{latency}\
<td data-v=\"{dev_k}\">{dev}</td>{link}{rerun}</tr>",
            cls = if r.pass { "pass" } else { "fail" },
            vid = esc(&r.variant_id),
            id = r.id,
            variant = text(&r.variant),
            kind = text(&r.kind),
            target = text(&r.target),
            onset_k = key(r.start_s),
            onset = num(r.start_s),
            pass_k = u8::from(r.pass),
            verdict = if r.pass { "pass" } else { "FAIL" },
            reason = text(&r.fail_reason),
            dev_k = key(r.peak_lateral_deviation_m),
            dev = num(r.peak_lateral_deviation_m),
        );
    }
    h.push_str("</tbody></table>");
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
            let _ = write!(h, "<th>{} s</th>", human(*t));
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
    h.push_str("<h2>Worst variant per element</h2><table id=\"worst\"><tr><th>kind</th><th>target</th><th>onset [s]</th>\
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
            human(e.start_s),
            e.status().name(),
            esc(&r.variant),
            num(r.peak_lateral_deviation_m),
            match (r.kind.as_str(), r.detection_latency_cycles) {
                (_, Some(c)) => c.to_string(),
                ("none", None) => "-".into(),
                (_, None) => "not detected".into(),
            },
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The rows of the table with `id` as (row tag, cells): each cell its opening tag and its
    /// text with the tags taken out, read with a tokenizer of its own, not the writer's code.
    /// A cell: its opening tag and its text.
    type Cell = (String, String);
    /// A body row: its `<tr ...` tag and its cells.
    type Row = (String, Vec<Cell>);

    fn table(html: &str, id: &str) -> (Vec<String>, Vec<Row>) {
        let start = html
            .find(&format!("<table id=\"{id}\""))
            .expect("the table");
        let end = start + html[start..].find("</table>").expect("its end");
        let t = &html[start..end];
        let strip = |s: &str| {
            let mut o = String::new();
            let mut inside = false;
            for c in s.chars() {
                match c {
                    '<' => inside = true,
                    '>' => inside = false,
                    c if !inside => o.push(c),
                    _ => {}
                }
            }
            o.replace("&quot;", "\"")
                .replace("&lt;", "<")
                .replace("&gt;", ">")
                .replace("&#39;", "'")
                .replace("&amp;", "&")
        };
        let cells = |row: &str, tag: &str| -> Vec<Cell> {
            let open = format!("<{tag}");
            let close = format!("</{tag}>");
            row.match_indices(&open)
                .map(|(i, _)| {
                    let tag_end = i + row[i..].find('>').unwrap() + 1;
                    let body_end = tag_end + row[tag_end..].find(&close).unwrap();
                    (row[i..tag_end].to_string(), strip(&row[tag_end..body_end]))
                })
                .collect()
        };
        let mut headers = Vec::new();
        let mut rows = Vec::new();
        for part in t.split("<tr").skip(1) {
            let row_tag = part[..part.find('>').unwrap()].to_string();
            let th = cells(part, "th");
            if !th.is_empty() {
                headers = th.into_iter().map(|(tag, text)| tag + &text).collect();
            } else {
                rows.push((row_tag, cells(part, "td")));
            }
        }
        (headers, rows)
    }

    fn rows() -> Vec<ResultRow> {
        let fault =
            |id: usize, label: &str, pass: bool, latency: Option<u64>, reason: &str| ResultRow {
                id,
                variant: label.into(),
                variant_id: format!("v{id:04x}"),
                kind: "sensor-dropout".into(),
                target: "yaw-rate".into(),
                start_s: Some(1.0 + 1e-12 * id as f64),
                pass,
                fail_reason: reason.into(),
                detection_latency_cycles: latency,
                peak_lateral_deviation_m: Some(0.123456789 * id as f64),
                ..Default::default()
            };
        vec![
            ResultRow {
                id: 0,
                variant: "reference".into(),
                variant_id: "v0000".into(),
                kind: "none".into(),
                pass: true,
                ..Default::default()
            },
            fault(1, "dropout-a", true, Some(2), ""),
            fault(2, "dropout b&c", false, None, "not detected"),
            fault(
                3,
                "dropout-d",
                false,
                Some(7),
                "detected after 7 cycles (limit 3)",
            ),
            fault(4, "dropout-e", true, Some(0), ""),
        ]
    }

    fn written(keep: &[&str]) -> (tempfile::TempDir, String) {
        let dir = tempfile::tempdir().unwrap();
        for k in keep {
            std::fs::create_dir_all(dir.path().join("runs").join(k)).unwrap();
        }
        let mut m = Manifest {
            campaign: "demo".into(),
            campaign_file: "/data/my files/demo-campaign.toml".into(),
            ..Default::default()
        };
        write_outputs(dir.path(), &mut m, &rows(), |_| "sensor-dropout").unwrap();
        let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
        (dir, html)
    }

    fn col(headers: &[String], name: &str) -> usize {
        headers
            .iter()
            .position(|h| h.ends_with(&format!(">{name}")) || h.contains(&format!(">{name} (")))
            .unwrap_or_else(|| panic!("no column {name} in {headers:?}"))
    }

    #[test]
    fn every_variant_is_in_the_table_failed_first_with_its_reason() {
        let (dir, html) = written(&["dropout b&c"]);
        let (headers, body) = table(&html, "variants");
        let all = rows();
        assert_eq!(body.len(), all.len());
        let ids: Vec<usize> = body
            .iter()
            .map(|(_, c)| c[col(&headers, "id")].1.parse().unwrap())
            .collect();
        let failed = |id: usize| !all[id].pass;
        let first_pass = ids.iter().position(|&i| !failed(i)).unwrap();
        assert!(ids[..first_pass].iter().all(|&i| failed(i)), "{ids:?}");
        assert!(ids[first_pass..].iter().all(|&i| !failed(i)), "{ids:?}");
        for (_, c) in &body {
            let id: usize = c[col(&headers, "id")].1.parse().unwrap();
            let r = &all[id];
            assert_eq!(c[col(&headers, "variant")].1, r.variant);
            assert_eq!(
                c[col(&headers, "verdict")].1,
                if r.pass { "pass" } else { "FAIL" }
            );
            if !r.pass {
                assert_eq!(c[col(&headers, "reason")].1, r.fail_reason);
            }
            // The exact line: the recorded campaign file (quoted: it has a space) and the id.
            let rerun = &c[col(&headers, "rerun")].1;
            let expected = format!(
                "sbw campaign '/data/my files/demo-campaign.toml' --only {} --keep-runs all",
                r.variant_id
            );
            assert_eq!(rerun, &expected);
            // A link only to the kept run, relative and to a directory that exists.
            let link = &c[col(&headers, "run directory")].1;
            if r.variant == "dropout b&c" {
                assert_eq!(link, &r.variant);
            } else {
                assert_eq!(link, "-");
            }
        }
        let hrefs: Vec<&str> = html
            .split("<a href=\"")
            .skip(1)
            .filter_map(|s| s.split('"').next())
            .filter(|h| h.starts_with("runs/"))
            .collect();
        assert_eq!(hrefs, ["runs/dropout%20b%26c/"]);
        assert!(dir.path().join("runs/dropout b&c").is_dir());
        assert!(dir.path().join("summary.png").is_file());
    }

    #[test]
    fn an_undetected_fault_says_not_detected_and_no_number() {
        let (_dir, html) = written(&[]);
        let (headers, body) = table(&html, "variants");
        let lat = col(&headers, "detection latency");
        for (_, c) in &body {
            let id: usize = c[0].1.parse().unwrap();
            let r = &rows()[id];
            let (tag, text) = &c[lat];
            match (r.kind.as_str(), r.detection_latency_cycles) {
                ("none", _) => assert_eq!(text, "-"),
                (_, None) => {
                    assert_eq!(text, "not detected");
                    // It sorts last: no key, not a ceiling such as 1000.
                    assert!(tag.contains("data-v=\"\""), "{tag}");
                }
                (_, Some(l)) => assert_eq!(text, &l.to_string()),
            }
        }
        assert!(!html.contains("1000"), "no latency ceiling anywhere");
        // The worst-variant table says it in words too.
        let (wh, wb) = table(&html, "worst");
        let wl = wh
            .iter()
            .position(|h| h.contains("detection latency"))
            .unwrap();
        assert!(wb.iter().any(|(_, c)| c[wl].1 == "not detected"));
    }

    #[test]
    fn every_header_sorts_and_numbers_are_rounded_for_people() {
        let (_dir, html) = written(&[]);
        let (headers, body) = table(&html, "variants");
        assert!(html.contains("<table id=\"variants\" class=\"sortable\"><thead>"));
        assert!(html.contains("<script>") && html.contains("querySelectorAll('table.sortable')"));
        assert!(html.contains("addEventListener('click'"));
        for h in &headers {
            assert!(
                h.contains("data-type=\"num\"") || h.contains("data-type=\"text\""),
                "{h}"
            );
        }
        // Every cell carries the key the script sorts by; numeric keys parse as numbers.
        for (_, c) in &body {
            assert_eq!(c.len(), headers.len());
            for (h, (tag, _)) in headers.iter().zip(c) {
                let v = tag.split("data-v=\"").nth(1).expect("a sort key");
                let v = &v[..v.find('"').unwrap()];
                if h.contains("data-type=\"num\"") && !v.is_empty() {
                    v.parse::<f64>().unwrap();
                }
            }
        }
        let dev = col(&headers, "peak lateral deviation");
        let onset = col(&headers, "onset");
        let shown: Vec<&str> = body.iter().map(|(_, c)| c[dev].1.as_str()).collect();
        assert!(shown.contains(&"0.1235"), "{shown:?}");
        assert!(shown.contains(&"0.3704"), "{shown:?}");
        for (_, c) in &body {
            let o = &c[onset].1;
            assert!(o == "1" || o == "-", "onset {o}");
        }
        // What the page had stays.
        for s in [
            "Coverage: fault kind",
            "Worst variant per element",
            "Fault kinds never injected",
        ] {
            assert!(html.contains(s), "{s}");
        }
    }

    #[test]
    fn a_directory_without_its_campaign_file_says_so() {
        let mut m = Manifest::default();
        let r = rows();
        let cov = coverage(&r, &BTreeSet::new());
        m.campaign = "x".into();
        let html = report_html(&m, &r, &cov, &[]);
        assert!(html.contains("sbw campaign CAMPAIGN.toml --only v0002 --keep-runs all"));
        assert!(html.contains("does not record its campaign file"));
        assert_eq!(shell_word("a'b"), "'a'\\''b'");
    }
}
