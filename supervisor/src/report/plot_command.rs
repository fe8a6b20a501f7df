//! `sbw plot`: the figures of a run directory drawn again from its files, and overlays of
//! several runs with their metrics side by side (`compare-A-vs-B/metrics.csv`); also the
//! driver's desired path (`reference_path.csv`) that the recorder writes beside the signals
//! so that `sbw plot` can draw it again.

use super::plots::{draw_overlay, draw_run};
use crate::analysis::Metrics;
use crate::rows::{read_signals_csv, read_timing_csv, SignalRow, TimingTable};
use anyhow::{bail, Context};
use std::path::{Path, PathBuf};

/// Writes the driver's desired path next to the signals, so `sbw plot` can redraw it.
pub fn write_reference_path(run_dir: &Path, path: &[[f64; 2]]) -> anyhow::Result<()> {
    let mut s = String::from("x,y\n");
    for p in path {
        let mut b = Vec::new();
        crate::rows::write_f64(&mut b, p[0]);
        b.push(b',');
        crate::rows::write_f64(&mut b, p[1]);
        s.push_str(&String::from_utf8_lossy(&b));
        s.push('\n');
    }
    let f = run_dir.join(REFERENCE_PATH_FILE);
    std::fs::write(&f, s).with_context(|| format!("cannot write {}", f.display()))
}

/// File name of the driver's desired path in a run directory.
pub const REFERENCE_PATH_FILE: &str = "reference_path.csv";

fn read_reference_path(run_dir: &Path) -> anyhow::Result<Option<Vec<[f64; 2]>>> {
    let f = run_dir.join(REFERENCE_PATH_FILE);
    if !f.exists() {
        return Ok(None);
    }
    let text =
        std::fs::read_to_string(&f).with_context(|| format!("cannot read {}", f.display()))?;
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate().skip(1) {
        let mut it = l.split(',').map(|v| v.trim().parse::<f64>());
        match (it.next(), it.next()) {
            (Some(Ok(x)), Some(Ok(y))) => out.push([x, y]),
            _ => bail!("{}: line {}: expected two numbers x,y", f.display(), i + 1),
        }
    }
    Ok(Some(out))
}

/// Checks that `dir` is a run directory and reads its signals.
fn open_run(dir: &Path) -> anyhow::Result<Vec<SignalRow>> {
    if !dir.is_dir() {
        bail!("{}: no such run directory", dir.display());
    }
    let s = dir.join("signals.csv");
    if !s.is_file() {
        bail!(
            "{}: not a run directory of `sbw run` (it has no signals.csv)",
            dir.display()
        );
    }
    let rows = read_signals_csv(&s)?;
    if rows.is_empty() {
        bail!(
            "{}: signals.csv has no rows: nothing to plot",
            dir.display()
        );
    }
    Ok(rows)
}

/// `sbw plot RUN_DIR... [--out DIR]`: one run redraws its `plots/`; several write their
/// comparison into a directory of its own (`--out`, else a new one named after the runs next
/// to the first). Prints the directory written.
pub fn plot_command(runs: &[PathBuf], out: Option<&Path>) -> anyhow::Result<()> {
    let dir = plot_command_to(runs, out)?;
    println!("{}", dir.display());
    Ok(())
}

/// The most run names a default comparison directory's name spells out.
const NAMED_RUNS: usize = 3;

/// Where the comparison of `runs` goes by default: `compare-A-vs-B` beside the first run, with
/// `-2`, `-3`, ... appended when that exists, so an earlier comparison is never overwritten.
pub fn default_compare_dir(runs: &[PathBuf]) -> PathBuf {
    let parent = runs
        .first()
        .and_then(|r| r.parent())
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut name = String::from("compare-");
    name.push_str(
        &runs
            .iter()
            .take(NAMED_RUNS)
            .map(|r| run_label(r))
            .collect::<Vec<_>>()
            .join("-vs-"),
    );
    if runs.len() > NAMED_RUNS {
        name.push_str(&format!("-and-{}-more", runs.len() - NAMED_RUNS));
    }
    let first = parent.join(&name);
    if !first.exists() {
        return first;
    }
    (2..)
        .map(|i| parent.join(format!("{name}-{i}")))
        .find(|p| !p.exists())
        .unwrap_or(first)
}

/// A comparison is written only into a directory that is new or empty: never over files.
fn check_fresh(dir: &Path) -> anyhow::Result<()> {
    if dir.exists() {
        let empty = dir.is_dir() && std::fs::read_dir(dir).is_ok_and(|mut r| r.next().is_none());
        if !empty {
            bail!(
                "{}: exists and is not empty; a comparison is written into a new directory (give another --out, or leave it out for a new one)",
                dir.display()
            );
        }
    }
    Ok(())
}

/// As [`plot_command`], writing into `out` when given. Returns the directory written.
pub fn plot_command_to(runs: &[PathBuf], out: Option<&Path>) -> anyhow::Result<PathBuf> {
    match runs {
        [] => bail!("sbw plot: name at least one run directory"),
        [one] => {
            let signals = open_run(one)?;
            let tp = one.join("timing.csv");
            let timing = if tp.is_file() {
                read_timing_csv(&tp)?
            } else {
                TimingTable::default()
            };
            let refp = read_reference_path(one)?;
            let dir = out.map_or_else(|| one.join("plots"), Path::to_path_buf);
            let (_, warnings) = draw_run(&dir, &signals, &timing, refp.as_deref())?;
            for w in warnings {
                eprintln!("warning: {w}");
            }
            Ok(dir)
        }
        many => {
            let mut data = Vec::new();
            for d in many {
                let rows = open_run(d)?;
                data.push((run_label(d), rows));
            }
            // Legends name the scenario and mode when that tells the runs apart.
            let summaries: Vec<Option<serde_json::Value>> =
                many.iter().map(|d| read_summary(d)).collect();
            let names: Vec<Option<String>> = summaries
                .iter()
                .map(|s| {
                    let s = s.as_ref()?;
                    Some(format!(
                        "{} ({})",
                        s["scenario"].as_str()?,
                        s["mode"].as_str()?
                    ))
                })
                .collect();
            let unique = names.iter().all(Option::is_some)
                && names
                    .iter()
                    .collect::<std::collections::BTreeSet<_>>()
                    .len()
                    == names.len();
            if unique {
                for (d, n) in data.iter_mut().zip(&names) {
                    d.0 = n.clone().unwrap_or_default();
                }
            }
            let dir = out.map_or_else(|| default_compare_dir(many), Path::to_path_buf);
            check_fresh(&dir)?;
            let refp = read_reference_path(&many[0])?;
            let runs: Vec<(String, &[SignalRow])> = data
                .iter()
                .map(|(n, r)| (n.clone(), r.as_slice()))
                .collect();
            let (figures, warnings) = draw_overlay(&dir, &runs, refp.as_deref())?;
            for w in warnings {
                eprintln!("warning: {w}");
            }
            let metrics: Vec<serde_json::Value> = data
                .iter()
                .zip(&summaries)
                .map(|((_, rows), s)| run_metrics(s.as_ref(), rows))
                .collect();
            write_compare_metrics(&dir.join("metrics.csv"), many, &data, &summaries, &metrics)?;
            let page: Vec<super::compare_page::CompareRun> = many
                .iter()
                .zip(&data)
                .zip(&summaries)
                .zip(&metrics)
                .map(
                    |(((d, (legend, _)), s), m)| super::compare_page::CompareRun {
                        dir: d,
                        legend,
                        summary: s.as_ref(),
                        metrics: m,
                    },
                )
                .collect();
            super::compare_page::write(&dir, &page, &figures)?;
            Ok(dir)
        }
    }
}

fn read_summary(dir: &Path) -> Option<serde_json::Value> {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).ok()?).ok()
}

/// A run's metrics: its summary's when it has them, else recomputed from the signals.
fn run_metrics(summary: Option<&serde_json::Value>, rows: &[SignalRow]) -> serde_json::Value {
    match summary.map(|s| &s["metrics"]) {
        Some(m) if m.is_object() => m.clone(),
        _ => Metrics::compute(rows, None).to_json(),
    }
}

/// `compare/metrics.csv`: one row per run, the summary's metrics side by side (what the
/// paper's laden / unladen / conventional comparison quotes).
fn write_compare_metrics(
    path: &Path,
    dirs: &[PathBuf],
    data: &[(String, Vec<SignalRow>)],
    summaries: &[Option<serde_json::Value>],
    metrics: &[serde_json::Value],
) -> anyhow::Result<()> {
    let keys = Metrics::KEYS;
    let mut out = String::from("run,label,scenario,mode,result");
    for k in keys {
        out.push(',');
        out.push_str(k);
    }
    out.push('\n');
    for (((dir, (label, _)), summary), metrics) in dirs.iter().zip(data).zip(summaries).zip(metrics)
    {
        let field = |v: &serde_json::Value| match v {
            serde_json::Value::String(s) => s.replace(',', ";"),
            serde_json::Value::Null => String::new(),
            other => other.to_string(),
        };
        let sv = |k: &str| summary.as_ref().map_or(String::new(), |s| field(&s[k]));
        out.push_str(&format!(
            "{},{},{},{},{}",
            dir.display().to_string().replace(',', ";"),
            label.replace(',', ";"),
            sv("scenario"),
            sv("mode"),
            sv("result")
        ));
        for k in keys {
            out.push(',');
            out.push_str(&field(&metrics[*k]));
        }
        out.push('\n');
    }
    std::fs::write(path, out).with_context(|| format!("cannot write {}", path.display()))
}

/// Legend label of a run: its directory name.
fn run_label(dir: &Path) -> String {
    dir.file_name().map_or_else(
        || dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}
