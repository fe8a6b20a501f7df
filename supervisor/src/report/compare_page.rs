//! `compare-A-vs-B/report.html`: the page of an `sbw plot A B ...` comparison, self-contained
//! like a run's report (figures embedded as base64, no external resources): the runs with
//! their scenario, mode, seed and line style, their metrics side by side (4 significant
//! digits, units in words), every overlay figure, and links to each run's own report.html.

use super::html::{base64, escape, STYLE};
use crate::analysis::Metrics;
use anyhow::Context;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Component, Path, PathBuf};

/// One run of the comparison, as the page shows it.
pub(crate) struct CompareRun<'a> {
    /// Its run directory (as given on the command line).
    pub dir: &'a Path,
    /// Its name in the figures' legends.
    pub legend: &'a str,
    /// Its summary.json, when it has one.
    pub summary: Option<&'a Value>,
    /// Its metrics object (the summary's, or recomputed from the signals).
    pub metrics: &'a Value,
}

/// A number for people: 4 significant digits, no binary noise, no -0; very large or small
/// ones in exponent form (as in a run's report).
fn human(x: f64) -> String {
    super::numbers::sig_text(x, 4)
}

/// A metric's cell: numbers rounded, words as they are, null (not computed) as "n/a".
fn cell(v: Option<&Value>) -> String {
    match v {
        None => "-".into(),
        Some(Value::Null) => "n/a".into(),
        Some(Value::Number(n)) => n.as_f64().map_or_else(|| n.to_string(), human),
        Some(Value::String(s)) => escape(s),
        Some(other) => escape(&other.to_string()),
    }
}

/// `p` relative to the directory `from` (both made absolute first), so a page's link still
/// works when the directories move together; `p` absolute when they share no root.
pub(crate) fn relative_to(from: &Path, p: &Path) -> PathBuf {
    let (Ok(from), Ok(to)) = (std::path::absolute(from), std::path::absolute(p)) else {
        return p.to_path_buf();
    };
    // `absolute` keeps `..`; drop `.` and fold `..` so the common prefix is found.
    fn norm(q: &Path) -> Vec<Component<'_>> {
        let mut out: Vec<Component<'_>> = Vec::new();
        for c in q.components() {
            match c {
                Component::CurDir => {}
                Component::ParentDir if matches!(out.last(), Some(Component::Normal(_))) => {
                    out.pop();
                }
                c => out.push(c),
            }
        }
        out
    }
    let (f, t) = (norm(&from), norm(&to));
    if f.first() != t.first() {
        return to;
    }
    let common = f.iter().zip(&t).take_while(|(a, b)| a == b).count();
    let mut rel = PathBuf::new();
    for _ in common..f.len() {
        rel.push("..");
    }
    for c in &t[common..] {
        rel.push(c.as_os_str());
    }
    rel
}

/// A relative path as a URL: each segment percent-encoded, `/` between them.
pub(crate) fn href(p: &Path) -> String {
    let mut o = String::new();
    for (i, c) in p.components().enumerate() {
        if i > 0 && !o.ends_with('/') {
            o.push('/');
        }
        match c {
            Component::RootDir => o.push('/'),
            c => {
                for b in c.as_os_str().to_string_lossy().bytes() {
                    if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
                        o.push(b as char);
                    } else {
                        let _ = write!(o, "%{b:02X}");
                    }
                }
            }
        }
    }
    o
}

/// A run's description: summary.json's when it has one, else its scenario.toml's.
fn description(run: &CompareRun<'_>) -> Option<String> {
    if let Some(d) = run
        .summary
        .and_then(|s| s["description"].as_str())
        .filter(|d| !d.is_empty())
    {
        return Some(d.to_string());
    }
    let text = std::fs::read_to_string(run.dir.join("scenario.toml")).ok()?;
    let t: toml::Table = toml::from_str(&text).ok()?;
    t.get("description")?
        .as_str()
        .filter(|d| !d.is_empty())
        .map(str::to_string)
}

/// The directory name of a run, as the page's title names it.
fn dir_name(dir: &Path) -> String {
    dir.file_name().map_or_else(
        || dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// The page of a comparison written into `out` (its links are relative to `out`); `figures`
/// are the overlay PNGs drawn (those that are not files are left out).
pub(crate) fn render(
    out: &Path,
    runs: &[CompareRun<'_>],
    figures: &[PathBuf],
) -> anyhow::Result<String> {
    let names: Vec<String> = runs.iter().map(|r| dir_name(r.dir)).collect();
    let title = escape(&names.join(" vs "));
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>sbw plot: {title}</title>\
         <style>{STYLE}</style></head><body>\n<h1>Comparison: {title}</h1>\n\
         <p>Written by <code>sbw plot</code> with <a href=\"metrics.csv\">metrics.csv</a> (the same metrics, \
         full precision) and the figures below as PNG files.</p>\n"
    );
    // The runs.
    h.push_str(
        "<h2 id=\"sec-runs\">Runs</h2>\n<table id=\"runs\"><tr><th>run</th><th>line in the figures</th>\
         <th>scenario</th><th>mode</th><th>seed</th><th>result</th><th>description</th><th>directory</th>\
         <th>its report</th></tr>\n",
    );
    for (i, r) in runs.iter().enumerate() {
        let (colour, dashed) = super::plots::overlay_style(i);
        let s = |k: &str| {
            r.summary
                .map(|s| match &s[k] {
                    Value::Null => "-".to_string(),
                    Value::String(t) => escape(t),
                    v => escape(&v.to_string()),
                })
                .unwrap_or_else(|| "-".into())
        };
        let report = r.dir.join("report.html");
        let link = if report.is_file() {
            format!(
                "<a href=\"{}\">report.html</a>",
                escape(&href(&relative_to(out, &report)))
            )
        } else {
            "none (the run was recorded without it)".into()
        };
        let _ = writeln!(
            h,
            "<tr><td>{name}</td><td>{colour}, {style} in the time plots (solid in the path and \
             steering-feel plots); legend: {legend}</td><td>{sc}</td><td>{mode}</td><td>{seed}</td>\
             <td>{res}</td><td>{desc}</td><td><code>{dir}</code></td><td>{link}</td></tr>",
            name = escape(&names[i]),
            style = if dashed { "dashed" } else { "solid" },
            legend = escape(r.legend),
            sc = s("scenario"),
            mode = s("mode"),
            seed = s("seed"),
            res = s("result"),
            desc = description(r).map_or_else(|| "-".into(), |d| escape(&d)),
            dir = escape(&r.dir.display().to_string()),
        );
    }
    h.push_str("</table>\n");
    metrics_table(&mut h, runs, &names);
    // The figures: embedded, each also linked as its file.
    let shown: Vec<&PathBuf> = figures.iter().filter(|p| p.is_file()).collect();
    let _ = writeln!(
        h,
        "<h2 id=\"sec-figures\">Figures</h2>\n<p id=\"figures-status\" data-expected=\"{}\">loading figures</p>",
        shown.len()
    );
    for p in shown {
        let bytes = std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?;
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let _ = writeln!(
            h,
            "<figure id=\"fig-{n}\"><img class=\"plot\" alt=\"{n}\" src=\"data:image/png;base64,{}\">\
             <figcaption><a href=\"{}\">{n}</a></figcaption></figure>",
            base64(&bytes),
            escape(&href(&relative_to(out, p))),
            n = escape(&name)
        );
    }
    // Marks each figure with its decoded width and counts those that decoded, so a headless browser can check the page shows them.
    h.push_str(
        "<script>window.addEventListener('load',function(){var im=document.querySelectorAll('img.plot');var n=0;\
         im.forEach(function(i){i.setAttribute('data-width',i.naturalWidth);if(i.complete&&i.naturalWidth>0)n++;});\
         var s=document.getElementById('figures-status');s.textContent=n+' of '+im.length+' figures shown';\
         s.setAttribute('data-shown',n);});</script>\n</body></html>\n",
    );
    Ok(h)
}

/// The metrics side by side: the summary's keys in their order, then any others a run has;
/// with two runs, the second minus the first.
fn metrics_table(h: &mut String, runs: &[CompareRun<'_>], names: &[String]) {
    let mut keys: Vec<String> = Metrics::KEYS.iter().map(|k| k.to_string()).collect();
    for r in runs {
        if let Some(o) = r.metrics.as_object() {
            for k in o.keys() {
                if !keys.contains(k) {
                    keys.push(k.clone());
                }
            }
        }
    }
    let two = runs.len() == 2;
    h.push_str("<h2 id=\"sec-metrics\">Metrics</h2>\n<table id=\"metrics\"><tr><th>metric</th><th>unit</th>");
    for n in names {
        let _ = write!(h, "<th>{}</th>", escape(n));
    }
    if two {
        let _ = write!(
            h,
            "<th>{} minus {}</th>",
            escape(&names[1]),
            escape(&names[0])
        );
    }
    h.push_str("</tr>\n");
    // The words of a run's own report; the lateral deviation is named for what the first
    // run measures it against (its row shows each run's reference).
    let lateral = super::labels::LateralReference::from_summary(
        runs.first()
            .and_then(|r| r.metrics.get("lateral_deviation_reference"))
            .and_then(Value::as_str),
    );
    for k in &keys {
        let (what, unit) = super::labels::quantity(k, lateral).map_or_else(
            || (super::labels::fallback(k), ""),
            |q| (q.phrase.to_string(), q.unit),
        );
        let _ = write!(
            h,
            "<tr><td title=\"{key}\">{what} (<code>{key}</code>)</td><td>{unit}</td>",
            key = escape(k),
            what = escape(&what),
        );
        for r in runs {
            let _ = write!(h, "<td>{}</td>", cell(r.metrics.get(k)));
        }
        if two {
            let v = |r: &CompareRun<'_>| r.metrics.get(k).and_then(Value::as_f64);
            let d = match (v(&runs[0]), v(&runs[1])) {
                (Some(a), Some(b)) => human(b - a),
                _ => "-".into(),
            };
            let _ = write!(h, "<td>{d}</td>");
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");
}

/// Writes `out/report.html`.
pub(crate) fn write(
    out: &Path,
    runs: &[CompareRun<'_>],
    figures: &[PathBuf],
) -> anyhow::Result<()> {
    let page = render(out, runs, figures)?;
    let f = out.join("report.html");
    std::fs::write(&f, page).with_context(|| format!("cannot write {}", f.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_metric_of_the_summary_is_said_in_words() {
        for k in Metrics::KEYS {
            let q = super::super::labels::quantity(
                k,
                super::super::labels::LateralReference::StartLine,
            );
            assert!(q.is_some_and(|q| !q.phrase.is_empty()), "{k} has no words");
        }
    }

    #[test]
    fn links_are_relative_to_the_page_and_encoded() {
        assert_eq!(
            relative_to(
                Path::new("/a/b/compare-x"),
                Path::new("/a/b/run 1/report.html")
            ),
            PathBuf::from("../run 1/report.html")
        );
        assert_eq!(
            relative_to(Path::new("/a/./b/c/../d"), Path::new("/a/b/d/e.png")),
            PathBuf::from("e.png")
        );
        assert_eq!(
            href(Path::new("../run 1/r&d.html")),
            "../run%201/r%26d.html"
        );
    }

    #[test]
    fn metrics_are_rounded_and_differenced() {
        assert_eq!(human(0.123456789), "0.1235");
        assert_eq!(human(-0.0), "0");
        assert_eq!(human(1234567.0), "1.235e6");
        assert_eq!(cell(Some(&Value::Null)), "n/a");
        assert_eq!(cell(Some(&serde_json::json!("y=0"))), "y=0");
        let a = serde_json::json!({"max_abs_ay": 6.875, "final_t_s": 1.0});
        let b = serde_json::json!({"max_abs_ay": 7.0000001});
        let runs = [
            CompareRun {
                dir: Path::new("/nowhere/a"),
                legend: "a",
                summary: None,
                metrics: &a,
            },
            CompareRun {
                dir: Path::new("/nowhere/b"),
                legend: "b",
                summary: None,
                metrics: &b,
            },
        ];
        let mut h = String::new();
        metrics_table(&mut h, &runs, &["a".into(), "b".into()]);
        let row = h
            .lines()
            .find(|l| l.contains("<code>max_abs_ay</code>"))
            .unwrap();
        assert!(row.contains("m/s²"), "{row}");
        assert!(
            row.ends_with("<td>6.875</td><td>7</td><td>0.125</td></tr>"),
            "{row}"
        );
        let row = h
            .lines()
            .find(|l| l.contains("<code>final_t_s</code>"))
            .unwrap();
        assert!(
            row.ends_with("<td>1</td><td>-</td><td>-</td></tr>"),
            "{row}"
        );
    }
}
