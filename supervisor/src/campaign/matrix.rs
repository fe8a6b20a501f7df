//! The matrix: a campaign's axes multiplied out into [`Variant`]s, the `[[matrix.exclude]]`
//! rules applied, and each variant's stable id.
//!
//! The axes are the fault families' kinds, targets, onsets, durations and parameter values,
//! the `[matrix] set` keys (parameter set, speed, road friction, ... with `--set` semantics)
//! and the seeds. Reference runs come first (one per overrides x seed combination), then the
//! families in file order, then the `[[doubles]]`: `id` is that row number. `variant_id` is a
//! hash of what is simulated (faults, overrides, seed), so it does not depend on the order of
//! the file's tables, and names a variant across shards, resumes and merges.

use super::file::{cerr, CampaignError, CampaignFile, ExcludeRule, Expect, FaultFamily};
use crate::faults::FaultSpec;

/// One run of the campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// Row number in results.csv (references first).
    pub id: usize,
    /// Stable id: 16 hex digits of a hash of the faults, overrides and seed.
    pub variant_id: String,
    /// Short readable label, also the member run directory's name.
    pub label: String,
    /// Overrides of this run (campaign-wide ones first).
    pub set: Vec<String>,
    /// Seed (None = the base scenario's).
    pub seed: Option<u64>,
    /// The injected fault (None for a reference run).
    pub fault: Option<FaultSpec>,
    /// Index of the fault family in the matrix.
    pub family: Option<usize>,
    /// `id` of the reference run to compare with.
    pub reference: Option<usize>,
    /// Detection limit \[cycles\] for the pass verdict.
    pub detect_within_cycles: Option<u64>,
    /// Further faults injected with `fault` (a `[[doubles]]` entry).
    pub extra_faults: Vec<FaultSpec>,
    /// The outcome the variant must have (None: the `[pass]` criteria decide).
    pub expect: Option<Expect>,
}

impl Variant {
    /// True for a fault-free reference run.
    pub fn is_reference(&self) -> bool {
        self.fault.is_none()
    }

    /// Every fault the variant injects (the first one first).
    pub fn faults(&self) -> impl Iterator<Item = &FaultSpec> {
        self.fault.iter().chain(&self.extra_faults)
    }

    /// What is simulated, as text: the faults in order, the overrides sorted, the seed.
    fn identity(&self) -> String {
        let mut set = self.set.clone();
        set.sort();
        let faults: Vec<String> = self
            .faults()
            .map(|f| serde_json::to_string(f).expect("a fault serializes"))
            .collect();
        format!(
            "faults=[{}] set=[{}] seed={:?}",
            faults.join(","),
            set.join(";"),
            self.seed
        )
    }
}

/// 64-bit FNV-1a: small, fixed forever, the same on every machine (std's hasher is not).
fn fnv1a64(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The stable id of a variant.
pub fn stable_id(v: &Variant) -> String {
    format!("{:016x}", fnv1a64(&v.identity()))
}

/// Formats a number the short way for labels (`0.25`, `1`, `-3`).
fn short(v: f64) -> String {
    let s = format!("{v}");
    s.trim_end_matches(".0").to_string()
}

fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The cartesian product of named value lists, in key order.
fn product<T: Clone>(dims: &[(String, Vec<T>)]) -> Vec<Vec<(String, T)>> {
    let mut out: Vec<Vec<(String, T)>> = vec![Vec::new()];
    for (name, vals) in dims {
        let mut next = Vec::with_capacity(out.len() * vals.len());
        for combo in &out {
            for v in vals {
                let mut c2 = combo.clone();
                c2.push((name.clone(), v.clone()));
                next.push(c2);
            }
        }
        out = next;
    }
    out
}

/// The axes every fault point is multiplied by: the `[matrix] set` combinations and seeds.
struct Axes<'a> {
    c: &'a CampaignFile,
    combos: Vec<Vec<(String, String)>>,
    seeds: Vec<Option<u64>>,
    /// Reference id by (combo index, seed index).
    ref_id: Vec<Vec<Option<usize>>>,
}

impl<'a> Axes<'a> {
    fn new(c: &'a CampaignFile, errs: &mut Vec<CampaignError>) -> Axes<'a> {
        let dims: Vec<(String, Vec<String>)> = c
            .matrix
            .set
            .iter()
            .map(|(key, vals)| {
                let vals: Vec<String> = vals.values().iter().map(value_text).collect();
                if vals.is_empty() {
                    errs.push(cerr(
                        format!("matrix.set.{key}"),
                        "needs at least one value",
                    ));
                }
                (key.clone(), vals)
            })
            .collect();
        let combos = product(&dims);
        let seeds: Vec<Option<u64>> = if c.matrix.seeds.is_empty() {
            vec![None]
        } else {
            c.matrix.seeds.iter().map(|s| Some(*s)).collect()
        };
        let ref_id = vec![vec![None; seeds.len()]; combos.len()];
        Axes {
            c,
            combos,
            seeds,
            ref_id,
        }
    }

    /// The overrides of combination `ci` (campaign-wide ones first).
    fn overrides(&self, ci: usize) -> Vec<String> {
        self.c
            .set
            .iter()
            .cloned()
            .chain(self.combos[ci].iter().map(|(k, v)| format!("{k}={v}")))
            .collect()
    }

    /// `label` with the values of combination `ci` and seed `si` appended.
    fn label(&self, label: &str, ci: usize, si: usize) -> String {
        let mut parts: Vec<String> = self.combos[ci].iter().map(|(_, v)| v.clone()).collect();
        if let Some(s) = self.seeds[si] {
            parts.push(format!("seed{s}"));
        }
        match (label.is_empty(), parts.is_empty()) {
            (_, true) => label.to_string(),
            (true, false) => parts.join("-"),
            (false, false) => format!("{label}-{}", parts.join("-")),
        }
    }

    /// One reference run per combination and seed.
    fn push_references(&mut self, out: &mut Vec<Variant>) {
        for ci in 0..self.combos.len() {
            for si in 0..self.seeds.len() {
                let id = out.len();
                self.ref_id[ci][si] = Some(id);
                let tail = self.label("", ci, si);
                out.push(Variant {
                    id,
                    variant_id: String::new(),
                    label: if tail.is_empty() {
                        "reference".into()
                    } else {
                        format!("reference-{tail}")
                    },
                    set: self.overrides(ci),
                    seed: self.seeds[si],
                    fault: None,
                    family: None,
                    reference: None,
                    detect_within_cycles: None,
                    extra_faults: Vec::new(),
                    expect: None,
                });
            }
        }
    }

    /// One fault point (`first` and `extra` faults) on every combination and seed.
    fn push_point(&self, point: Point, out: &mut Vec<Variant>) {
        for ci in 0..self.combos.len() {
            for si in 0..self.seeds.len() {
                out.push(Variant {
                    id: out.len(),
                    variant_id: String::new(),
                    label: self.label(&point.label, ci, si),
                    set: self.overrides(ci),
                    seed: self.seeds[si],
                    fault: Some(point.first.clone()),
                    family: point.family,
                    reference: self.ref_id[ci][si],
                    detect_within_cycles: point.detect_within_cycles,
                    extra_faults: point.extra.clone(),
                    expect: point.expect,
                });
            }
        }
    }
}

/// A point of a fault family (or a `[[doubles]]` entry) before the overrides and seeds.
struct Point {
    label: String,
    first: FaultSpec,
    extra: Vec<FaultSpec>,
    family: Option<usize>,
    detect_within_cycles: Option<u64>,
    expect: Option<Expect>,
}

/// Multiplies the matrix out: reference runs first (one per overrides x seed combination,
/// when `reference` is on), then every fault variant, less the excluded ones; each with its
/// stable id. Fails with every problem of the file.
pub fn expand(c: &CampaignFile) -> Result<Vec<Variant>, Vec<CampaignError>> {
    let mut errs = Vec::new();
    let mut axes = Axes::new(c, &mut errs);
    let mut out = Vec::new();
    if c.reference {
        axes.push_references(&mut out);
    }
    if c.matrix.faults.is_empty() && c.doubles.is_empty() {
        errs.push(cerr(
            "matrix.faults",
            "a campaign needs at least one [[matrix.faults]] family or [[doubles]] entry",
        ));
    }
    for (fi, fam) in c.matrix.faults.iter().enumerate() {
        for point in family_points(c, fi, fam, &mut errs) {
            axes.push_point(point, &mut out);
        }
    }
    for point in doubles_points(c, &mut errs) {
        axes.push_point(point, &mut out);
    }
    for (ri, rule) in c.matrix.exclude.iter().enumerate() {
        if rule.is_empty() {
            errs.push(cerr(
                format!("matrix.exclude[{ri}]"),
                "a rule needs at least one key (kind, target, start_s, duration_s, set, seed)",
            ));
        }
    }
    if !errs.is_empty() {
        return Err(errs);
    }
    let mut out = exclude(out, &c.matrix.exclude);
    assign_stable_ids(&mut out)?;
    Ok(out)
}

/// The points of one family: kinds x targets x onsets x durations x parameter values.
fn family_points(
    c: &CampaignFile,
    fi: usize,
    fam: &FaultFamily,
    errs: &mut Vec<CampaignError>,
) -> Vec<Point> {
    let key = |k: &str| format!("matrix.faults[{fi}].{k}");
    let kinds = fam.kind.values();
    let targets = fam.target.values();
    let starts = fam.start_s.values();
    let durations: Vec<Option<f64>> = match &fam.duration_s {
        None => vec![None],
        Some(d) => d.values().into_iter().map(Some).collect(),
    };
    for (name, list) in [
        ("kind", kinds.len()),
        ("target", targets.len()),
        ("start_s", starts.len()),
        ("duration_s", durations.len()),
    ] {
        if list == 0 {
            errs.push(cerr(key(name), "needs at least one value"));
        }
    }
    let dims: Vec<(String, Vec<f64>)> = fam
        .params
        .iter()
        .map(|(name, vals)| {
            let vals = vals.values();
            if vals.is_empty() {
                errs.push(cerr(
                    key(&format!("params.{name}")),
                    "needs at least one value",
                ));
            }
            (name.clone(), vals)
        })
        .collect();
    let pcombos = product(&dims);
    let detect = fam.detect_within_cycles.or(c.pass.detect_within_cycles);
    let mut points = Vec::new();
    for kind in &kinds {
        // One report of a kind's problems is enough (a bad family fails every point).
        let mut checked = false;
        for target in &targets {
            for start in &starts {
                for dur in &durations {
                    for pc in &pcombos {
                        let spec = match build_spec(fam, kind, target, *start, *dur, pc) {
                            Ok(s) => s,
                            Err(e) => {
                                if !checked {
                                    errs.push(cerr(key("params"), e));
                                    checked = true;
                                }
                                continue;
                            }
                        };
                        let problems = spec.validate(0);
                        if !problems.is_empty() {
                            if !checked {
                                for p in problems {
                                    let field = p.key.trim_start_matches("faults[0].");
                                    let field = if fam.params.contains_key(field) {
                                        format!("params.{field}")
                                    } else {
                                        field.to_string()
                                    };
                                    errs.push(cerr(key(&field), p.reason));
                                }
                                checked = true;
                            }
                            continue;
                        }
                        points.push(Point {
                            label: point_label(&spec, *start, *dur, pc),
                            first: spec,
                            extra: Vec::new(),
                            family: Some(fi),
                            detect_within_cycles: detect,
                            expect: fam.expect,
                        });
                    }
                }
            }
        }
    }
    points
}

/// `kind-target-at<onset>s[-for<duration>s][-<param><value>...]`.
fn point_label(spec: &FaultSpec, start: f64, dur: Option<f64>, pc: &[(String, f64)]) -> String {
    let mut label = spec.kind.clone();
    if !spec.target.is_empty() {
        label.push('-');
        label.push_str(&spec.target);
    }
    label.push_str(&format!("-at{}s", short(start)));
    if let Some(d) = dur {
        label.push_str(&format!("-for{}s", short(d)));
    }
    for (n, v) in pc {
        label.push_str(&format!("-{n}{}", short(*v)));
    }
    label
}

/// The `[[doubles]]` entries, each multiplied by the overrides and seeds like a family's points.
fn doubles_points(c: &CampaignFile, errs: &mut Vec<CampaignError>) -> Vec<Point> {
    let mut points = Vec::new();
    for (di, d) in c.doubles.iter().enumerate() {
        if d.faults.len() < 2 {
            errs.push(cerr(
                format!("doubles[{di}].faults"),
                "a multiple fault has two or more faults",
            ));
            continue;
        }
        let problems: Vec<_> = d
            .faults
            .iter()
            .enumerate()
            .flat_map(|(i, f)| {
                f.validate(i)
                    .into_iter()
                    .map(move |p| cerr(format!("doubles[{di}].{}", p.key), p.reason))
            })
            .collect();
        if !problems.is_empty() {
            errs.extend(problems);
            continue;
        }
        points.push(Point {
            label: d.label.clone(),
            first: d.faults[0].clone(),
            extra: d.faults[1..].to_vec(),
            family: None,
            detect_within_cycles: None,
            expect: Some(d.expect),
        });
    }
    points
}

/// A [`FaultSpec`] from a family and one point of its matrix (through the TOML tree, so the
/// named parameters are checked by the same `deny_unknown_fields` as in a scenario).
fn build_spec(
    fam: &FaultFamily,
    kind: &str,
    target: &str,
    start_s: f64,
    duration_s: Option<f64>,
    params: &[(String, f64)],
) -> Result<FaultSpec, String> {
    let mut t = toml::Table::new();
    t.insert("kind".into(), toml::Value::String(kind.to_string()));
    t.insert("target".into(), toml::Value::String(target.to_string()));
    t.insert("start_s".into(), toml::Value::Float(start_s));
    if let Some(d) = duration_s {
        t.insert("duration_s".into(), toml::Value::Float(d));
    }
    for (n, v) in params {
        t.insert(n.clone(), toml::Value::Float(*v));
    }
    if let Some(p) = fam.probability {
        t.insert("probability".into(), toml::Value::Float(p));
    }
    let mut spec: FaultSpec = toml::Value::Table(t)
        .try_into()
        .map_err(|e: toml::de::Error| e.message().to_string())?;
    spec.policy = fam.policy;
    Ok(spec)
}

/// True when `rule` matches the fault variant `v` (every key it gives).
fn rule_matches(rule: &ExcludeRule, v: &Variant) -> bool {
    let Some(f) = &v.fault else { return false };
    let has = |list: &Option<super::file::OneOrMany<String>>, x: &str| {
        list.as_ref()
            .is_none_or(|l| l.values().iter().any(|y| y == x))
    };
    let has_f64 = |list: &Option<super::file::OneOrMany<f64>>, x: Option<f64>| {
        list.as_ref()
            .is_none_or(|l| x.is_some_and(|x| l.values().contains(&x)))
    };
    has(&rule.kind, &f.kind)
        && has(&rule.target, &f.target)
        && has_f64(&rule.start_s, Some(f.start_s))
        && has_f64(&rule.duration_s, f.duration_s)
        && rule
            .seed
            .as_ref()
            .is_none_or(|l| v.seed.is_some_and(|s| l.values().contains(&s)))
        && rule.set.iter().all(|(key, vals)| {
            vals.values()
                .iter()
                .any(|val| v.set.contains(&format!("{key}={}", value_text(val))))
        })
}

/// Leaves out the fault variants an exclude rule matches, and the reference runs no variant
/// is left to use; renumbers the rest.
fn exclude(variants: Vec<Variant>, rules: &[ExcludeRule]) -> Vec<Variant> {
    if rules.is_empty() {
        return variants;
    }
    let faults_kept: Vec<Variant> = variants
        .iter()
        .filter(|v| !v.is_reference() && !rules.iter().any(|r| rule_matches(r, v)))
        .cloned()
        .collect();
    let used: std::collections::BTreeSet<usize> =
        faults_kept.iter().filter_map(|v| v.reference).collect();
    let mut new_id = vec![None; variants.len()];
    let mut out: Vec<Variant> = Vec::with_capacity(variants.len());
    for v in variants
        .iter()
        .filter(|v| v.is_reference() && used.contains(&v.id))
        .cloned()
        .chain(faults_kept)
    {
        new_id[v.id] = Some(out.len());
        out.push(v);
    }
    for (i, v) in out.iter_mut().enumerate() {
        v.id = i;
        v.reference = v.reference.and_then(|r| new_id[r]);
    }
    out
}

/// Gives every variant its stable id; two variants that simulate the same thing are an error
/// (they would be one result under two rows).
fn assign_stable_ids(variants: &mut [Variant]) -> Result<(), Vec<CampaignError>> {
    let mut seen: std::collections::HashMap<String, usize> = Default::default();
    let mut errs = Vec::new();
    for i in 0..variants.len() {
        let id = stable_id(&variants[i]);
        if let Some(&j) = seen.get(&id) {
            errs.push(cerr(
                "matrix",
                format!(
                    "variants {} and {} are the same run (same faults, overrides and seed)",
                    variants[j].label, variants[i].label
                ),
            ));
        }
        seen.insert(id.clone(), i);
        variants[i].variant_id = id;
    }
    if errs.is_empty() {
        Ok(())
    } else {
        Err(errs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::file::CampaignFile;

    fn campaign(text: &str) -> CampaignFile {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn matrix_expands_to_the_product_of_its_dimensions() {
        let c = campaign(
            r#"
base = "x.toml"
[matrix]
seeds = [1, 2, 3]
set = { "vehicle.params" = ["laden", "unladen"] }
[[matrix.faults]]
kind = "sensor-dropout"
target = ["steer-wheel-angle", "yaw-rate"]
start_s = [1.0, 1.5, 2.0]
duration_s = [0.1, 0.5]
[[matrix.faults]]
kind = "sensor-noise"
target = "yaw-rate"
start_s = 1.0
params = { sigma = [0.01, 0.02, 0.05] }
[[matrix.faults]]
kind = "message-delay"
target = "sensors"
start_s = [1.0, 2.0]
params = { cycles = [1, 2, 5, 10] }
"#,
        );
        let v = expand(&c).unwrap();
        let loads_seeds = 2 * 3;
        let faults = 2 * 3 * 2 + 3 + 2 * 4;
        assert_eq!(
            v.len(),
            loads_seeds + faults * loads_seeds,
            "{:?}",
            v.iter().map(|x| &x.label).collect::<Vec<_>>()
        );
        assert_eq!(v.iter().filter(|x| x.is_reference()).count(), loads_seeds);
        // ids are row numbers, every fault run points at the reference of its load and seed
        for (i, x) in v.iter().enumerate() {
            assert_eq!(x.id, i);
            if let Some(r) = x.reference {
                let r = &v[r];
                assert!(r.is_reference());
                assert_eq!((&r.set, r.seed), (&x.set, x.seed));
            }
        }
        // labels are unique (they name the member run directories)
        let mut labels: Vec<&str> = v.iter().map(|x| x.label.as_str()).collect();
        labels.sort();
        labels.dedup();
        assert_eq!(
            labels.len(),
            v.len(),
            "{:?}",
            v.iter().map(|x| &x.label).collect::<Vec<_>>()
        );
        let d = v
            .iter()
            .find(|x| x.label == "message-delay-sensors-at2s-cycles5-unladen-seed3")
            .unwrap();
        assert_eq!(d.fault.as_ref().unwrap().cycles, Some(5.0));
        assert_eq!(d.set, vec!["vehicle.params=unladen".to_string()]);
    }

    #[test]
    fn bad_families_name_the_campaign_key() {
        let c = campaign(
            r#"
base = "x.toml"
[[matrix.faults]]
kind = "sensor-bias"
target = "yaw-rate"
start_s = 1.0
params = { gain = [2.0] }
[[matrix.faults]]
kind = "sensor-dropout"
target = "steering"
start_s = 1.0
"#,
        );
        let e = expand(&c).unwrap_err();
        let keys: Vec<&str> = e.iter().map(|e| e.key.as_str()).collect();
        assert_eq!(
            keys,
            vec![
                "matrix.faults[0].params.gain",
                "matrix.faults[0].value",
                "matrix.faults[1].target"
            ]
        );
    }
    #[test]
    fn exclude_rules_filter_the_product_and_drop_unused_references() {
        let c = campaign(
            r#"
base = "x.toml"
[matrix]
set = { "vehicle.params" = ["laden", "unladen"], "vehicle.mu" = [0.9, 0.5] }
[[matrix.exclude]]
kind = "sensor-stuck"
set = { "vehicle.mu" = 0.5 }
[[matrix.exclude]]
set = { "vehicle.params" = "unladen", "vehicle.mu" = 0.5 }
[[matrix.faults]]
kind = ["sensor-dropout", "sensor-stuck"]
target = "yaw-rate"
start_s = [1.0, 2.0]
"#,
        );
        let v = expand(&c).unwrap();
        let has = |x: &Variant, kv: &str| x.set.iter().any(|s| s == kv);
        // unladen on mu 0.5 is gone altogether, its reference with it
        assert!(!v
            .iter()
            .any(|x| has(x, "vehicle.params=unladen") && has(x, "vehicle.mu=0.5")));
        assert_eq!(v.iter().filter(|x| x.is_reference()).count(), 3);
        // stuck only on mu 0.9 (2 loads x 2 onsets), dropout on the three combinations left
        let kind = |k: &str| {
            v.iter()
                .filter(|x| x.fault.as_ref().is_some_and(|f| f.kind == k))
                .count()
        };
        assert_eq!((kind("sensor-stuck"), kind("sensor-dropout")), (4, 6));
        // renumbered: ids are row numbers, references point at the right rows
        for (i, x) in v.iter().enumerate() {
            assert_eq!(x.id, i);
            if let Some(r) = x.reference {
                assert!(v[r].is_reference());
                assert_eq!(v[r].set, x.set);
            }
        }
        // a rule without keys would leave out everything: refused
        let mut bad = c.clone();
        bad.matrix.exclude.push(ExcludeRule::default());
        let e = expand(&bad).unwrap_err();
        assert_eq!(e[0].key, "matrix.exclude[2]");
    }
}
