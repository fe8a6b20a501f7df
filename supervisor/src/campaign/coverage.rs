//! The coverage report: which fault kind x target x instant the campaign injected, with what
//! verdict, and which fault kinds it never injected (`coverage.csv`, and a section of
//! `report.html`).
//!
//! An element is one (kind, target, onset) of a variant's first fault (the one its row
//! names); its status is `fail` when any of its variants failed, `pass` when all passed, and
//! `not-covered` for the targets of an injected kind (docs/faults.md, "Kinds and parameters")
//! and the campaign's onsets that no variant reached. Kinds never injected at all, as first or
//! further fault, are rows of their own (`never-injected`).

use super::results::ResultRow;
use crate::faults::{kind_names, parse_kind, takes_channel, targets_of};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The coverage file's name in the campaign directory.
pub const COVERAGE_CSV: &str = "coverage.csv";

/// Verdict of one element.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Status {
    /// Some variant of the element failed.
    Fail,
    /// Every variant of the element passed.
    Pass,
    /// No variant injected it.
    NotCovered,
}

impl Status {
    /// The word in coverage.csv.
    pub fn name(self) -> &'static str {
        match self {
            Status::Fail => "fail",
            Status::Pass => "pass",
            Status::NotCovered => "not-covered",
        }
    }
}

/// One element: a fault kind at a target and an onset.
#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    /// Fault kind.
    pub kind: String,
    /// Target.
    pub target: String,
    /// Onset \[s\].
    pub start_s: f64,
    /// Variants injecting it first.
    pub variants: usize,
    /// Of which failed.
    pub failed: usize,
    /// The worst of them: a failed one before a passed one, then the largest peak lateral
    /// deviation (index into the rows).
    pub worst: Option<usize>,
}

impl Element {
    /// Its verdict.
    pub fn status(&self) -> Status {
        match (self.variants, self.failed) {
            (0, _) => Status::NotCovered,
            (_, 0) => Status::Pass,
            _ => Status::Fail,
        }
    }
}

/// The coverage of a campaign's table.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    /// Every element, by kind, target and onset.
    pub elements: Vec<Element>,
    /// The onsets of the campaign \[s\], ascending.
    pub instants_s: Vec<f64>,
    /// Fault kinds (docs/faults.md) no variant injected.
    pub never_injected: Vec<String>,
}

/// Orders rows worst first: failed before passed, then larger peak lateral deviation (NaN and
/// none last among equals... NaN counts as the largest: a diverged run is the worst).
fn worse(a: &ResultRow, b: &ResultRow) -> bool {
    let dev = |r: &ResultRow| match r.peak_lateral_deviation_m {
        Some(x) if x.is_nan() => f64::INFINITY,
        Some(x) => x,
        None => f64::NEG_INFINITY,
    };
    match (a.pass, b.pass) {
        (false, true) => true,
        (true, false) => false,
        _ => dev(a) > dev(b),
    }
}

/// The candidate targets of a kind: those docs/faults.md lists for it, per channel when the
/// campaign names channels, and any it used.
fn targets_for(kind: &str, used: &BTreeSet<String>) -> BTreeSet<String> {
    let mut out = used.clone();
    if let Some(k) = parse_kind(kind) {
        let channels = takes_channel(k) && used.iter().any(|t| t.contains('.'));
        for (name, _) in targets_of(k) {
            if channels {
                out.insert(format!("{name}.a"));
                out.insert(format!("{name}.b"));
            } else {
                out.insert(name);
            }
        }
    }
    out
}

/// The coverage of `rows` (reference rows are ignored); `injected_kinds` are every kind any
/// variant injected, further faults included.
pub fn coverage(rows: &[ResultRow], injected_kinds: &BTreeSet<String>) -> Coverage {
    let faults: Vec<(usize, &ResultRow)> = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| r.kind != "none" && r.start_s.is_some())
        .collect();
    let mut instants_s: Vec<f64> = faults.iter().filter_map(|(_, r)| r.start_s).collect();
    instants_s.sort_by(f64::total_cmp);
    instants_s.dedup();
    let mut used: BTreeMap<&str, BTreeSet<String>> = BTreeMap::new();
    for (_, r) in &faults {
        used.entry(r.kind.as_str())
            .or_default()
            .insert(r.target.clone());
    }
    let mut elements = Vec::new();
    for (kind, targets) in &used {
        for target in targets_for(kind, targets) {
            for &t in &instants_s {
                let mut e = Element {
                    kind: kind.to_string(),
                    target: target.clone(),
                    start_s: t,
                    variants: 0,
                    failed: 0,
                    worst: None,
                };
                for (i, r) in &faults {
                    if r.kind == *kind && r.target == target && r.start_s == Some(t) {
                        e.variants += 1;
                        e.failed += usize::from(!r.pass);
                        if e.worst.is_none_or(|w| worse(r, &rows[w])) {
                            e.worst = Some(*i);
                        }
                    }
                }
                elements.push(e);
            }
        }
    }
    let never_injected = kind_names()
        .into_iter()
        .filter(|k| !injected_kinds.contains(k))
        .collect();
    Coverage {
        elements,
        instants_s,
        never_injected,
    }
}

/// One row of coverage.csv.
#[derive(Debug, serde::Serialize)]
struct CoverageRow<'a> {
    kind: &'a str,
    target: &'a str,
    start_s: Option<f64>,
    status: &'a str,
    variants: usize,
    failed: usize,
    worst_variant: &'a str,
    worst_variant_id: &'a str,
    worst_peak_lateral_deviation_m: Option<f64>,
    worst_fail_reason: &'a str,
}

/// Writes coverage.csv: one row per element, then one per kind never injected.
pub fn write_csv(path: &Path, c: &Coverage, rows: &[ResultRow]) -> anyhow::Result<()> {
    use anyhow::Context;
    let tmp = path.with_extension("csv.tmp");
    let mut w =
        csv::Writer::from_path(&tmp).with_context(|| format!("cannot write {}", tmp.display()))?;
    for e in &c.elements {
        let worst = e.worst.map(|i| &rows[i]);
        w.serialize(CoverageRow {
            kind: &e.kind,
            target: &e.target,
            start_s: Some(e.start_s),
            status: e.status().name(),
            variants: e.variants,
            failed: e.failed,
            worst_variant: worst.map_or("", |r| &r.variant),
            worst_variant_id: worst.map_or("", |r| &r.variant_id),
            worst_peak_lateral_deviation_m: worst.and_then(|r| r.peak_lateral_deviation_m),
            worst_fail_reason: worst.map_or("", |r| &r.fail_reason),
        })?;
    }
    for k in &c.never_injected {
        w.serialize(CoverageRow {
            kind: k,
            target: "",
            start_s: None,
            status: "never-injected",
            variants: 0,
            failed: 0,
            worst_variant: "",
            worst_variant_id: "",
            worst_peak_lateral_deviation_m: None,
            worst_fail_reason: "",
        })?;
    }
    w.flush()?;
    drop(w);
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(kind: &str, target: &str, start_s: f64, pass: bool, dev: f64) -> ResultRow {
        ResultRow {
            variant: format!("{kind}-{target}-{start_s}-{dev}"),
            kind: kind.into(),
            target: target.into(),
            start_s: Some(start_s),
            pass,
            peak_lateral_deviation_m: Some(dev),
            ..Default::default()
        }
    }

    #[test]
    fn elements_are_pass_fail_or_not_covered_and_the_worst_is_named() {
        let rows = vec![
            ResultRow {
                kind: "none".into(),
                ..Default::default()
            },
            row("sensor-dropout", "yaw-rate", 1.0, true, 0.1),
            row("sensor-dropout", "yaw-rate", 1.0, true, 0.3),
            row("sensor-dropout", "yaw-rate", 2.0, false, 0.05),
            row("sensor-dropout", "yaw-rate", 2.0, true, 0.9),
            row("message-loss", "sensors", 1.0, true, 0.0),
        ];
        let kinds: BTreeSet<String> = ["sensor-dropout", "message-loss", "motor-stuck"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let c = coverage(&rows, &kinds);
        assert_eq!(c.instants_s, vec![1.0, 2.0]);
        let get = |k: &str, t: &str, s: f64| {
            c.elements
                .iter()
                .find(|e| e.kind == k && e.target == t && e.start_s == s)
                .unwrap()
        };
        let e = get("sensor-dropout", "yaw-rate", 1.0);
        assert_eq!(
            (e.status(), e.variants, e.worst),
            (Status::Pass, 2, Some(2))
        );
        let e = get("sensor-dropout", "yaw-rate", 2.0);
        // the failed variant is worse than a passed one with a larger deviation
        assert_eq!((e.status(), e.failed, e.worst), (Status::Fail, 1, Some(3)));
        // a listed target of an injected kind that no variant reached
        assert_eq!(
            get("sensor-dropout", "speed", 1.0).status(),
            Status::NotCovered
        );
        assert_eq!(
            get("message-loss", "sensors", 2.0).status(),
            Status::NotCovered
        );
        assert!(c.never_injected.contains(&"sensor-bias".to_string()));
        assert!(!c.never_injected.contains(&"motor-stuck".to_string()));
        assert!(!c.never_injected.contains(&"sensor-dropout".to_string()));
    }
}
