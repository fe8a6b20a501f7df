//! Fault campaigns: `sbw campaign CAMPAIGN.toml [--jobs N] [--out DIR]`.
//!
//! A campaign is one base scenario and a matrix: fault families (kind x target x onset x
//! duration x parameter values), `--set`-style dimensions (for example `vehicle.params` laden /
//! unladen) and seeds. [`expand`] multiplies it out into [`Variant`]s, each the base scenario
//! plus one fault and a few overrides. Every distinct (overrides, seed) combination also gets a
//! fault-free reference run, so each variant's effect is measured against the same car on the
//! same road without the fault.
//!
//! Runs go in parallel on all cores (std scoped threads pulling from a shared counter); member
//! runs use the in-process mode, except variants with process faults, which need real
//! processes and run in lockstep. Each member writes a small run directory (CSV and summary,
//! no plots); the campaign writes `results.csv` (one row per run), `campaign.json` (counts and
//! throughput) and `summary.png` (detection latency and peak lateral deviation per variant).
//!
//! ```toml
//! name = "lane-change-faults"
//! base = "../scenarios/lane-change.toml"   # relative to the campaign file
//! set = ["duration_s=6"]                    # applied to every run
//! [replace.driver]                          # whole tables replaced in the base scenario
//! kind = "path-follow"
//! path = "single-lane-change"
//! [matrix]
//! seeds = [1, 2]
//! set = { "vehicle.params" = ["laden", "unladen"] }
//! [[matrix.faults]]
//! kind = "sensor-dropout"
//! target = ["steer-wheel-angle", "yaw-rate"]
//! start_s = [1.0, 2.0]
//! duration_s = [0.2]                        # omit for permanent faults
//! detect_within_cycles = 3                  # pass criterion for this family
//! [[matrix.faults]]
//! kind = "sensor-bias"
//! target = "yaw-rate"
//! start_s = 1.5
//! params = { value = [0.02, 0.05] }
//! [pass]
//! max_lateral_deviation_m = 0.5             # vs the reference run
//! ```

use crate::faults::{FailurePolicy, FaultSpec};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A value or a list of values in the matrix.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum OneOrMany<T> {
    /// Several values (one variant each). First, so that a list is never taken as one value.
    Many(Vec<T>),
    /// A single value.
    One(T),
}

impl<T: Clone> OneOrMany<T> {
    /// The values.
    pub fn values(&self) -> Vec<T> {
        match self {
            OneOrMany::One(v) => vec![v.clone()],
            OneOrMany::Many(v) => v.clone(),
        }
    }
}

/// One family of faults in the matrix.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultFamily {
    /// Fault kind (kebab-case, as in a scenario).
    pub kind: String,
    /// Target(s).
    #[serde(default = "empty_target")]
    pub target: OneOrMany<String>,
    /// Onset time(s) \[s\].
    pub start_s: OneOrMany<f64>,
    /// Duration(s) \[s\]; absent = permanent.
    #[serde(default)]
    pub duration_s: Option<OneOrMany<f64>>,
    /// Named fault parameters (`value`, `gain`, `sigma`, `cycles`, ...), each one or many values.
    #[serde(default)]
    pub params: BTreeMap<String, OneOrMany<f64>>,
    /// Probability of the fault (see `FaultSpec::probability`).
    #[serde(default)]
    pub probability: Option<f64>,
    /// Failure policy of process faults.
    #[serde(default)]
    pub policy: Option<FailurePolicy>,
    /// Pass criterion: the ECU must detect the fault within this many cycles of its onset.
    #[serde(default)]
    pub detect_within_cycles: Option<u64>,
    /// The outcome the variants of this family must have (default: the `[pass]` criteria).
    #[serde(default)]
    pub expect: Option<Expect>,
}

/// The outcome a variant is expected to have; `pass` means "as expected".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Expect {
    /// The run completes and the car stays within the `[pass]` corridor
    /// (`max_lateral_deviation_m`) of the fault-free run: the fault is tolerated.
    Corridor,
    /// The run completes but the car leaves the corridor: a fault the architecture does not
    /// cover (stated, not hidden).
    OutsideCorridor,
    /// The supervisor stops the run (for example both ECU channels lost).
    Aborted,
}

impl Expect {
    /// Kebab-case name (results.csv).
    pub fn name(self) -> &'static str {
        match self {
            Expect::Corridor => "corridor",
            Expect::OutsideCorridor => "outside-corridor",
            Expect::Aborted => "aborted",
        }
    }
}

/// A chosen combination of faults (`[[doubles]]`), with its expected outcome and why.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MultipleFault {
    /// Label (the member run's name).
    pub label: String,
    /// Why this outcome is expected (for the reader of the file and the table).
    #[serde(default)]
    pub note: String,
    /// The outcome.
    pub expect: Expect,
    /// The faults, as in a scenario's `[[faults]]`.
    pub faults: Vec<FaultSpec>,
}

fn empty_target() -> OneOrMany<String> {
    OneOrMany::One(String::new())
}

/// The `[matrix]` table.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Matrix {
    /// Seeds; each variant runs once per seed (default: the base scenario's seed).
    #[serde(default)]
    pub seeds: Vec<u64>,
    /// Dotted scenario keys, each with the values to sweep (`--set KEY=VALUE` semantics).
    #[serde(default)]
    pub set: BTreeMap<String, OneOrMany<toml::Value>>,
    /// Fault families.
    #[serde(default)]
    pub faults: Vec<FaultFamily>,
}

/// The `[pass]` table: campaign-level pass criteria, measured against the reference run.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PassCriteria {
    /// Largest allowed peak lateral deviation from the reference run \[m\].
    #[serde(default)]
    pub max_lateral_deviation_m: Option<f64>,
    /// Largest allowed peak yaw-rate error vs the reference run [rad/s].
    #[serde(default)]
    pub max_yaw_rate_error_rad_s: Option<f64>,
    /// Default detection limit for families that give none \[cycles\].
    #[serde(default)]
    pub detect_within_cycles: Option<u64>,
    /// Whether a run the engine or the scenario's criteria aborted fails the variant
    /// (default true; false for campaigns that expect aborts, e.g. crash with abort policy).
    #[serde(default = "yes")]
    pub require_run_ok: bool,
}

fn yes() -> bool {
    true
}

/// A campaign file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignFile {
    /// Name (default: the file stem).
    #[serde(default)]
    pub name: String,
    /// What the campaign rehearses.
    #[serde(default)]
    pub description: String,
    /// Base scenario, relative to the campaign file.
    pub base: PathBuf,
    /// Overrides applied to every run (`KEY=VALUE`).
    #[serde(default)]
    pub set: Vec<String>,
    /// Whole tables of the base scenario replaced for every run, e.g. `[replace.driver]` to put
    /// another driver model in the loop (`set` can only change keys the table allows).
    #[serde(default)]
    pub replace: toml::Table,
    /// Make fault-free reference runs (default true).
    #[serde(default = "yes")]
    pub reference: bool,
    /// The matrix.
    #[serde(default)]
    pub matrix: Matrix,
    /// Pass criteria.
    #[serde(default)]
    pub pass: PassCriteria,
    /// Chosen multiple faults, each with its expected outcome.
    #[serde(default)]
    pub doubles: Vec<MultipleFault>,
}

/// One run of the campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// Row number in results.csv (references first).
    pub id: usize,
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
}

/// A campaign problem, with the key in the campaign file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct CampaignError {
    /// Key, e.g. `matrix.faults[2].params.sigma`.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

fn cerr(key: impl Into<String>, reason: impl Into<String>) -> CampaignError {
    CampaignError {
        key: key.into(),
        reason: reason.into(),
    }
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

/// Multiplies the matrix out: reference runs first (one per overrides x seed combination,
/// when `reference` is on), then every fault variant. Fails with every problem of the file.
pub fn expand(c: &CampaignFile) -> Result<Vec<Variant>, Vec<CampaignError>> {
    let mut errs = Vec::new();
    // Override dimensions: cartesian product of the `set` lists (BTreeMap: stable key order).
    let mut combos: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for (key, vals) in &c.matrix.set {
        let vals = vals.values();
        if vals.is_empty() {
            errs.push(cerr(
                format!("matrix.set.{key}"),
                "needs at least one value",
            ));
        }
        let mut next = Vec::with_capacity(combos.len() * vals.len());
        for combo in &combos {
            for v in &vals {
                let mut c2 = combo.clone();
                c2.push((key.clone(), value_text(v)));
                next.push(c2);
            }
        }
        combos = next;
    }
    let seeds: Vec<Option<u64>> = if c.matrix.seeds.is_empty() {
        vec![None]
    } else {
        c.matrix.seeds.iter().map(|s| Some(*s)).collect()
    };
    let overrides_of = |combo: &[(String, String)]| -> Vec<String> {
        c.set
            .iter()
            .cloned()
            .chain(combo.iter().map(|(k, v)| format!("{k}={v}")))
            .collect()
    };
    let combo_label = |combo: &[(String, String)], seed: Option<u64>| -> String {
        let mut parts: Vec<String> = combo.iter().map(|(_, v)| v.clone()).collect();
        if let Some(s) = seed {
            parts.push(format!("seed{s}"));
        }
        parts.join("-")
    };

    let mut out = Vec::new();
    // reference id by (combo index, seed index)
    let mut ref_id = vec![vec![None; seeds.len()]; combos.len()];
    if c.reference {
        for (ci, combo) in combos.iter().enumerate() {
            for (si, seed) in seeds.iter().enumerate() {
                let id = out.len();
                ref_id[ci][si] = Some(id);
                let tail = combo_label(combo, *seed);
                out.push(Variant {
                    id,
                    label: if tail.is_empty() {
                        "reference".into()
                    } else {
                        format!("reference-{tail}")
                    },
                    set: overrides_of(combo),
                    seed: *seed,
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
    if c.matrix.faults.is_empty() && c.doubles.is_empty() {
        errs.push(cerr(
            "matrix.faults",
            "a campaign needs at least one [[matrix.faults]] family or [[doubles]] entry",
        ));
    }
    for (fi, fam) in c.matrix.faults.iter().enumerate() {
        let key = |k: &str| format!("matrix.faults[{fi}].{k}");
        let targets = fam.target.values();
        let starts = fam.start_s.values();
        let durations: Vec<Option<f64>> = match &fam.duration_s {
            None => vec![None],
            Some(d) => d.values().into_iter().map(Some).collect(),
        };
        for (name, list) in [
            ("target", targets.len()),
            ("start_s", starts.len()),
            ("duration_s", durations.len()),
        ] {
            if list == 0 {
                errs.push(cerr(key(name), "needs at least one value"));
            }
        }
        // Parameter dimensions.
        let mut pcombos: Vec<Vec<(String, f64)>> = vec![Vec::new()];
        for (pname, vals) in &fam.params {
            let vals = vals.values();
            if vals.is_empty() {
                errs.push(cerr(
                    key(&format!("params.{pname}")),
                    "needs at least one value",
                ));
            }
            let mut next = Vec::new();
            for pc in &pcombos {
                for v in &vals {
                    let mut p2 = pc.clone();
                    p2.push((pname.clone(), *v));
                    next.push(p2);
                }
            }
            pcombos = next;
        }
        let detect = fam.detect_within_cycles.or(c.pass.detect_within_cycles);
        let mut family_checked = false;
        for target in &targets {
            for start in &starts {
                for dur in &durations {
                    for pc in &pcombos {
                        let spec = match build_spec(fam, target, *start, *dur, pc) {
                            Ok(s) => s,
                            Err(e) => {
                                if !family_checked {
                                    errs.push(cerr(key("params"), e));
                                    family_checked = true;
                                }
                                continue;
                            }
                        };
                        let problems = spec.validate(0);
                        if !problems.is_empty() {
                            if !family_checked {
                                for p in problems {
                                    let field = p.key.trim_start_matches("faults[0].");
                                    let field = if fam.params.contains_key(field) {
                                        format!("params.{field}")
                                    } else {
                                        field.to_string()
                                    };
                                    errs.push(cerr(key(&field), p.reason));
                                }
                                family_checked = true;
                            }
                            continue;
                        }
                        let mut label = spec.kind.clone();
                        if !spec.target.is_empty() {
                            label.push('-');
                            label.push_str(&spec.target);
                        }
                        label.push_str(&format!("-at{}s", short(*start)));
                        if let Some(d) = dur {
                            label.push_str(&format!("-for{}s", short(*d)));
                        }
                        for (n, v) in pc {
                            label.push_str(&format!("-{n}{}", short(*v)));
                        }
                        for (ci, combo) in combos.iter().enumerate() {
                            for (si, seed) in seeds.iter().enumerate() {
                                let tail = combo_label(combo, *seed);
                                let id = out.len();
                                out.push(Variant {
                                    id,
                                    label: if tail.is_empty() {
                                        label.clone()
                                    } else {
                                        format!("{label}-{tail}")
                                    },
                                    set: overrides_of(combo),
                                    seed: *seed,
                                    fault: Some(spec.clone()),
                                    family: Some(fi),
                                    reference: ref_id[ci][si],
                                    detect_within_cycles: detect,
                                    extra_faults: Vec::new(),
                                    expect: fam.expect,
                                });
                            }
                        }
                    }
                }
            }
        }
    }
    expand_doubles(c, &combos, &seeds, &ref_id, &mut out, &mut errs);
    if errs.is_empty() {
        Ok(out)
    } else {
        Err(errs)
    }
}

/// The `[[doubles]]` entries, once per overrides x seed combination like a family's points.
fn expand_doubles(
    c: &CampaignFile,
    combos: &[Vec<(String, String)>],
    seeds: &[Option<u64>],
    ref_id: &[Vec<Option<usize>>],
    out: &mut Vec<Variant>,
    errs: &mut Vec<CampaignError>,
) {
    for (di, d) in c.doubles.iter().enumerate() {
        let key = |k: &str| format!("doubles[{di}].{k}");
        if d.faults.len() < 2 {
            errs.push(cerr(
                key("faults"),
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
        for (ci, combo) in combos.iter().enumerate() {
            for (si, seed) in seeds.iter().enumerate() {
                let mut parts: Vec<String> = combo.iter().map(|(_, v)| v.clone()).collect();
                if let Some(s) = seed {
                    parts.push(format!("seed{s}"));
                }
                let id = out.len();
                out.push(Variant {
                    id,
                    label: if parts.is_empty() {
                        d.label.clone()
                    } else {
                        format!("{}-{}", d.label, parts.join("-"))
                    },
                    set: c
                        .set
                        .iter()
                        .cloned()
                        .chain(combo.iter().map(|(k, v)| format!("{k}={v}")))
                        .collect(),
                    seed: *seed,
                    fault: Some(d.faults[0].clone()),
                    family: None,
                    reference: ref_id[ci][si],
                    detect_within_cycles: None,
                    extra_faults: d.faults[1..].to_vec(),
                    expect: Some(d.expect),
                });
            }
        }
    }
}

/// A [`FaultSpec`] from a family and one point of its matrix (through the TOML tree, so the
/// named parameters are checked by the same `deny_unknown_fields` as in a scenario).
fn build_spec(
    fam: &FaultFamily,
    target: &str,
    start_s: f64,
    duration_s: Option<f64>,
    params: &[(String, f64)],
) -> Result<FaultSpec, String> {
    let mut t = toml::Table::new();
    t.insert("kind".into(), toml::Value::String(fam.kind.clone()));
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

/// Reads and parses a campaign file.
pub fn load(path: &Path) -> Result<CampaignFile, Vec<CampaignError>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| vec![cerr("file", format!("cannot read: {e}"))])?;
    let syntax = |e: toml::de::Error| vec![cerr("campaign", e.message().trim().replace('\n', " "))];
    // The same bound on every number as in a scenario file, before any of them is used.
    let tree: toml::Table = toml::from_str(&text).map_err(syntax)?;
    let bad = crate::scenario::out_of_range_numbers(&tree, "");
    if !bad.is_empty() {
        return Err(bad.into_iter().map(|e| cerr(e.key, e.reason)).collect());
    }
    let mut c: CampaignFile = toml::from_str(&text).map_err(syntax)?;
    if c.name.is_empty() {
        c.name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "campaign".into());
    }
    Ok(c)
}

/// The scenario text of one variant: the base scenario with the variant's fault appended to
/// its `[[faults]]` list (overrides and seed are applied by `Scenario::from_text`).
pub fn variant_scenario_text(base_text: &str, v: &Variant) -> Result<String, String> {
    let mut root: toml::Table = toml::from_str(base_text).map_err(|e| e.message().to_string())?;
    for f in v.fault.iter().chain(&v.extra_faults) {
        let ft = toml::Value::try_from(f).map_err(|e| e.to_string())?;
        match root
            .entry("faults")
            .or_insert_with(|| toml::Value::Array(Vec::new()))
        {
            toml::Value::Array(a) => a.push(ft),
            _ => return Err("base scenario: `faults` is not an array of tables".into()),
        }
    }
    toml::to_string(&root).map_err(|e| e.to_string())
}

/// The base scenario with the top-level keys of `replace` substituted whole.
pub fn replace_tables(base_text: &str, replace: &toml::Table) -> Result<String, String> {
    if replace.is_empty() {
        return Ok(base_text.to_string());
    }
    let mut root: toml::Table = toml::from_str(base_text).map_err(|e| e.message().to_string())?;
    for (k, v) in replace {
        root.insert(k.clone(), v.clone());
    }
    toml::to_string(&root).map_err(|e| e.to_string())
}

/// The base scenario without any faults: the reference run's scenario text.
pub fn reference_scenario_text(base_text: &str) -> Result<String, String> {
    let mut root: toml::Table = toml::from_str(base_text).map_err(|e| e.message().to_string())?;
    root.remove("faults");
    toml::to_string(&root).map_err(|e| e.to_string())
}

// ---------------------------------------------------------------------------------------------
// Running
// ---------------------------------------------------------------------------------------------

/// How to run a campaign.
#[derive(Debug, Clone, Default)]
pub struct CampaignOptions {
    /// Parallel runs; None = every online CPU.
    pub jobs: Option<usize>,
    /// Output directory; None = `runs/campaign-<name>-<UTC time>/`.
    pub out: Option<PathBuf>,
    /// Executable with the participant subcommands (lockstep members); None = this executable.
    pub participant_exe: Option<PathBuf>,
    /// Write a run directory (signals.csv, summary.json) for every member run.
    pub write_runs: bool,
    /// No progress bar and no summary lines.
    pub quiet: bool,
}

/// One row of results.csv.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ResultRow {
    /// Row number (references first).
    pub id: usize,
    /// Variant label.
    pub variant: String,
    /// Fault kind (`none` for a reference run).
    pub kind: String,
    /// Fault target.
    pub target: String,
    /// Onset \[s\].
    pub start_s: Option<f64>,
    /// Fault duration \[s\] (empty = permanent).
    pub fault_duration_s: Option<f64>,
    /// The fault's parameters, `name=value` separated by `;`.
    pub params: String,
    /// The variant's overrides, separated by `;`.
    pub set: String,
    /// Seed (empty = the base scenario's).
    pub seed: Option<u64>,
    /// Run mode.
    pub mode: String,
    /// `ok` or `aborted` (the run itself).
    pub result: String,
    /// The variant's verdict against the campaign's pass criteria.
    pub pass: bool,
    /// Why it failed.
    pub fail_reason: String,
    /// Detection time \[s\].
    pub detected_s: Option<f64>,
    /// Detection latency \[cycles\].
    pub detection_latency_cycles: Option<u64>,
    /// Degraded mode entered or policy taken.
    pub reaction: String,
    /// Onset to degraded/safe state \[s\].
    pub time_to_safe_s: Option<f64>,
    /// Fault end to recovered \[s\].
    pub recovery_s: Option<f64>,
    /// Peak yaw-rate error vs reference [rad/s].
    pub peak_yaw_rate_error_rad_s: Option<f64>,
    /// Peak lateral deviation from the reference path \[m\].
    pub peak_lateral_deviation_m: Option<f64>,
    /// Peak steering-wheel angle error vs reference \[rad\].
    pub peak_steer_wheel_angle_error_rad: Option<f64>,
    /// Peak road-wheel angle error vs reference \[rad\].
    pub peak_road_wheel_angle_error_rad: Option<f64>,
    /// Simulated duration of the run \[s\].
    pub duration_s: f64,
    /// Wall-clock time of the run \[s\].
    pub wall_s: f64,
    /// Redundant system: onset to the healthy channel in sole command \[cycles\].
    pub switch_over_cycles: Option<u64>,
    /// The outcome the variant was to have (`corridor`, `outside-corridor`, `aborted`;
    /// empty: the `[pass]` criteria).
    pub expected: String,
    /// The outcome it had, in the same words.
    pub outcome: String,
}

/// What a finished campaign produced.
#[derive(Debug, Clone)]
pub struct CampaignOutcome {
    /// The output directory.
    pub out_dir: PathBuf,
    /// One row per run.
    pub rows: Vec<ResultRow>,
    /// Wall time of the whole campaign \[s\].
    pub wall_s: f64,
    /// Simulated time of all runs \[s\].
    pub simulated_s: f64,
}

impl CampaignOutcome {
    /// Fault variants that failed their criteria.
    pub fn failed(&self) -> usize {
        self.rows.iter().filter(|r| !r.pass).count()
    }
    /// Simulated seconds per wall second.
    pub fn real_time_factor(&self) -> f64 {
        self.simulated_s / self.wall_s.max(1e-9)
    }
}

/// A prepared member run.
struct Member {
    variant: Variant,
    scenario: crate::scenario::Scenario,
    mode: crate::scenario::Mode,
}

/// Result of one member run, before the verdict.
struct MemberResult {
    signals: Arc<[crate::rows::SignalRow]>,
    result: String,
    abort_reason: Option<String>,
    /// The engine stopped the run early (not a failed criterion of the scenario).
    stopped_early: bool,
    report: Option<crate::faults::FaultReport>,
    duration_s: f64,
    wall_s: f64,
}

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

fn prepare(
    c: &CampaignFile,
    base_path: &Path,
    variants: Vec<Variant>,
) -> Result<Vec<Member>, Vec<String>> {
    use crate::scenario::{Mode, Overrides, Scenario};
    let base_text = std::fs::read_to_string(base_path).map_err(|e| {
        vec![format!(
            "{}: cannot read the base scenario: {e}",
            base_path.display()
        )]
    })?;
    let base_text = replace_tables(&base_text, &c.replace)
        .map_err(|e| vec![format!("{}: {e}", base_path.display())])?;
    let mut errs = Vec::new();
    let mut out = Vec::with_capacity(variants.len());
    for v in variants {
        let text = if v.is_reference() {
            reference_scenario_text(&base_text)
        } else {
            variant_scenario_text(&base_text, &v)
        };
        let text = match text {
            Ok(t) => t,
            Err(e) => {
                errs.push(format!("{}: {e}", base_path.display()));
                break;
            }
        };
        let ov = Overrides {
            set: v.set.clone(),
            duration_s: None,
            seed: v.seed,
        };
        match Scenario::from_text(&text, base_path, &ov) {
            Ok(mut sc) => {
                // The campaign's own reference runs are the fault-free comparison.
                sc.compare_fault_free = false;
                // A redundant system's channel crash or freeze is emulated in process.
                let mode = if sc.fault_schedule().needs_processes() && !sc.is_redundant() {
                    Mode::Lockstep
                } else {
                    Mode::Inprocess
                };
                out.push(Member {
                    variant: v,
                    scenario: sc,
                    mode,
                });
            }
            Err(e) => {
                // One message per distinct problem is enough (a bad family fails every point).
                let msg = format!("variant {}: {e}", v.label);
                if errs.len() < 5 {
                    errs.push(msg);
                }
            }
        }
    }
    if errs.is_empty() {
        Ok(out)
    } else {
        Err(errs)
    }
}

fn run_member(
    m: &Member,
    reference: Option<Arc<[crate::rows::SignalRow]>>,
    opts: &CampaignOptions,
    out_dir: &Path,
) -> MemberResult {
    use crate::engine::{RunOptions, RunResult};
    use crate::recorder::RecorderOptions;
    use crate::rows::SignalRow;
    let ro = RunOptions {
        mode: Some(m.mode),
        run_dir: opts
            .write_runs
            .then(|| out_dir.join("runs").join(&m.variant.label)),
        recorder: Some(RecorderOptions::campaign()),
        participant_exe: opts.participant_exe.clone(),
        // The engine measures each fault against the reference on line; of a run only its
        // signal rows are kept, and only a reference run's (the others' are not needed).
        keep_signals: m.variant.is_reference(),
        reference,
        quiet: true,
        ..Default::default()
    };
    let duration_s = m.scenario.duration_s;
    let t0 = std::time::Instant::now();
    match crate::engine::run(&m.scenario, &ro) {
        Ok(mut o) => {
            let signals: Arc<[SignalRow]> = Arc::from(std::mem::take(&mut o.signals));
            let (result, abort_reason) = match (&o.data, o.result) {
                (Some(d), _) => (d.result.name().to_string(), d.abort_reason.clone()),
                (None, RunResult::Ok) => ("ok".to_string(), None),
                (None, r) => (r.name().to_string(), o.abort_reason.clone()),
            };
            // The campaign's faults are the last in the list (after any of the base
            // scenario's); of several, the one detected first, with the worst effect.
            let report = m.variant.fault.as_ref().map(|_| {
                let n = 1 + m.variant.extra_faults.len();
                let mut reports = std::mem::take(&mut o.faults);
                let ours = reports.split_off(reports.len().saturating_sub(n));
                combine_reports(ours)
            });
            MemberResult {
                result,
                abort_reason,
                stopped_early: o.abort.is_some(),
                report,
                duration_s: o.cycles.saturating_sub(1) as f64
                    * m.scenario.timing.period_us as f64
                    * 1e-6,
                wall_s: t0.elapsed().as_secs_f64(),
                signals,
            }
        }
        Err(e) => MemberResult {
            signals: Arc::from(Vec::new()),
            result: "error".into(),
            abort_reason: Some(format!("{e:#}")),
            stopped_early: true,
            report: None,
            duration_s: 0.0 * duration_s,
            wall_s: t0.elapsed().as_secs_f64(),
        },
    }
}

/// One report for a variant's faults: the first's identity and detection, the worst peaks.
fn combine_reports(mut reports: Vec<crate::faults::FaultReport>) -> crate::faults::FaultReport {
    let mut first = if reports.is_empty() {
        return Default::default();
    } else {
        reports.remove(0)
    };
    let worst = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(x), Some(y)) if x.is_nan() || y.is_nan() => Some(f64::NAN),
        (Some(x), Some(y)) => Some(x.max(y)),
        (x, None) => x,
        (None, y) => y,
    };
    for r in reports {
        first.peak_lateral_deviation_m =
            worst(first.peak_lateral_deviation_m, r.peak_lateral_deviation_m);
        first.peak_yaw_rate_error_rad_s =
            worst(first.peak_yaw_rate_error_rad_s, r.peak_yaw_rate_error_rad_s);
        first.within_corridor = match (first.within_corridor, r.within_corridor) {
            (Some(a), Some(b)) => Some(a && b),
            (a, b) => a.or(b),
        };
    }
    first
}

/// What happened in a run, in the words of [`Expect`]: aborted, or inside / outside the
/// corridor of `[pass] max_lateral_deviation_m` around the fault-free run.
fn outcome(c: &CampaignFile, r: &MemberResult) -> &'static str {
    if r.stopped_early {
        return Expect::Aborted.name();
    }
    let inside = match (
        c.pass.max_lateral_deviation_m,
        r.report
            .as_ref()
            .and_then(|rep| rep.peak_lateral_deviation_m),
    ) {
        (Some(lim), Some(x)) => x <= lim,
        _ => true,
    };
    if inside {
        Expect::Corridor.name()
    } else {
        Expect::OutsideCorridor.name()
    }
}

fn verdict(c: &CampaignFile, v: &Variant, r: &MemberResult) -> (bool, String) {
    if let Some(e) = v.expect {
        if r.result == "error" {
            return (
                false,
                format!("run failed: {}", r.abort_reason.clone().unwrap_or_default()),
            );
        }
        let got = outcome(c, r);
        return if got == e.name() {
            (true, String::new())
        } else {
            let dev = r
                .report
                .as_ref()
                .and_then(|rep| rep.peak_lateral_deviation_m)
                .map_or(String::new(), |d| format!(", peak deviation {d:.3} m"));
            let why = r
                .abort_reason
                .as_ref()
                .map_or(String::new(), |a| format!(" ({a})"));
            (false, format!("expected {}, got {got}{dev}{why}", e.name()))
        };
    }
    let mut why = Vec::new();
    if r.result == "error" {
        why.push(format!(
            "run failed: {}",
            r.abort_reason.clone().unwrap_or_default()
        ));
    } else if c.pass.require_run_ok && r.result != "ok" {
        why.push(format!(
            "run {}: {}",
            r.result,
            r.abort_reason.clone().unwrap_or_default()
        ));
    }
    if let Some(rep) = &r.report {
        if let Some(n) = v.detect_within_cycles {
            match rep.detection_latency_cycles {
                Some(l) if l <= n => {}
                Some(l) => why.push(format!("detected after {l} cycles (limit {n})")),
                None => why.push("not detected".into()),
            }
        }
        if let (Some(lim), Some(x)) = (c.pass.max_lateral_deviation_m, rep.peak_lateral_deviation_m)
        {
            if x.is_nan() || x > lim {
                why.push(format!("lateral deviation {x:.3} m > {lim} m"));
            }
        }
        if let (Some(lim), Some(x)) = (
            c.pass.max_yaw_rate_error_rad_s,
            rep.peak_yaw_rate_error_rad_s,
        ) {
            if x.is_nan() || x > lim {
                why.push(format!("yaw-rate error {x:.4} rad/s > {lim} rad/s"));
            }
        }
    }
    (why.is_empty(), why.join("; "))
}

/// Runs `members` on `jobs` threads; `done` counts finished runs for the progress bar.
fn run_parallel(
    members: &[Member],
    references: &[Option<Arc<[crate::rows::SignalRow]>>],
    jobs: usize,
    opts: &CampaignOptions,
    out_dir: &Path,
    done: &AtomicUsize,
    sim_done_ms: &AtomicUsize,
) -> Vec<MemberResult> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<MemberResult>>> =
        Mutex::new((0..members.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1).min(members.len().max(1)) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(m) = members.get(i) else { break };
                let reference = m
                    .variant
                    .reference
                    .and_then(|id| references.get(id).cloned().flatten());
                let r = run_member(m, reference, opts, out_dir);
                sim_done_ms.fetch_add((r.duration_s * 1e3) as usize, Ordering::Relaxed);
                results.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(r);
                done.fetch_add(1, Ordering::Relaxed);
            });
        }
    });
    results
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .map(|r| r.expect("every member ran"))
        .collect()
}

/// Draws a progress bar on stderr until `total` runs are done (only on a terminal).
fn progress_loop(
    total: usize,
    done: &AtomicUsize,
    sim_ms: &AtomicUsize,
    failed: &AtomicUsize,
    stop: &std::sync::atomic::AtomicBool,
    t0: std::time::Instant,
) {
    use std::io::Write;
    let width = 30;
    loop {
        let d = done.load(Ordering::Relaxed).min(total);
        let filled = (d * width).checked_div(total).unwrap_or(width);
        let wall = t0.elapsed().as_secs_f64().max(1e-9);
        let rtf = sim_ms.load(Ordering::Relaxed) as f64 * 1e-3 / wall;
        let mut err = std::io::stderr().lock();
        let _ = write!(
            err,
            "\r[{}{}] {d}/{total} runs  {rtf:.0}x real time  {} failed  {wall:.1} s ",
            "#".repeat(filled),
            ".".repeat(width - filled),
            failed.load(Ordering::Relaxed)
        );
        let _ = err.flush();
        if stop.load(Ordering::Relaxed) {
            let _ = writeln!(err);
            break;
        }
        drop(err);
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}

/// Runs a campaign file. Member runs that fail are rows in results.csv, not errors; errors are
/// bad input (file, matrix, base scenario) and output problems.
pub fn run_campaign(path: &Path, opts: &CampaignOptions) -> anyhow::Result<CampaignOutcome> {
    use anyhow::Context;
    use std::io::IsTerminal;
    let t0 = std::time::Instant::now();
    let c = load(path).map_err(|e| anyhow::anyhow!(join_errors(path, &e)))?;
    let variants = expand(&c).map_err(|e| anyhow::anyhow!(join_errors(path, &e)))?;
    let base_path = path.parent().unwrap_or(Path::new(".")).join(&c.base);
    let members = prepare(&c, &base_path, variants).map_err(|e| anyhow::anyhow!(e.join("\n")))?;
    let out_dir = match &opts.out {
        Some(d) => d.clone(),
        None => {
            PathBuf::from("runs").join(format!("campaign-{}-{}", c.name, crate::clock::utc_stamp()))
        }
    };
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let jobs = opts.jobs.unwrap_or_else(crate::rt::online_cpus).max(1);

    let total = members.len();
    let done = AtomicUsize::new(0);
    let sim_ms = AtomicUsize::new(0);
    let failed = AtomicUsize::new(0);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let show = !opts.quiet && std::io::stderr().is_terminal();
    let (refs, rest): (Vec<&Member>, Vec<&Member>) =
        members.iter().partition(|m| m.variant.is_reference());
    let (lockstep, inproc): (Vec<&Member>, Vec<&Member>) = rest
        .into_iter()
        .partition(|m| m.mode == crate::scenario::Mode::Lockstep);
    let mut results: Vec<Option<MemberResult>> = (0..total).map(|_| None).collect();
    std::thread::scope(|s| -> anyhow::Result<()> {
        if show {
            s.spawn(|| progress_loop(total, &done, &sim_ms, &failed, &stop, t0));
        }
        // 1. Fault-free references, 2. in-process variants, 3. lockstep variants one at a time
        //    (each is three processes already).
        let mut reference_signals: Vec<Option<Arc<[crate::rows::SignalRow]>>> = vec![None; total];
        let phases: [(Vec<&Member>, usize); 3] = [(refs, jobs), (inproc, jobs), (lockstep, 1)];
        for (phase, n) in phases {
            let owned: Vec<Member> = phase
                .iter()
                .map(|m| Member {
                    variant: m.variant.clone(),
                    scenario: m.scenario.clone(),
                    mode: m.mode,
                })
                .collect();
            let rs = run_parallel(
                &owned,
                &reference_signals,
                n,
                opts,
                &out_dir,
                &done,
                &sim_ms,
            );
            for (m, r) in owned.iter().zip(rs) {
                let (pass, _) = verdict(&c, &m.variant, &r);
                if !pass {
                    failed.fetch_add(1, Ordering::Relaxed);
                }
                if m.variant.is_reference() {
                    reference_signals[m.variant.id] = Some(Arc::clone(&r.signals));
                }
                results[m.variant.id] = Some(r);
            }
        }
        stop.store(true, Ordering::Relaxed);
        Ok(())
    })?;
    let mut rows = Vec::with_capacity(total);
    let mut simulated_s = 0.0;
    for (m, r) in members.iter().zip(results) {
        let r = r.expect("every member ran");
        simulated_s += r.duration_s;
        let (pass, fail_reason) = verdict(&c, &m.variant, &r);
        let mut row = result_row(m, &r, pass, fail_reason);
        if !m.variant.is_reference() {
            row.outcome = outcome(&c, &r).to_string();
        }
        rows.push(row);
    }
    let wall_s = t0.elapsed().as_secs_f64();
    let outcome = CampaignOutcome {
        out_dir: out_dir.clone(),
        rows,
        wall_s,
        simulated_s,
    };
    write_results(&out_dir.join("results.csv"), &outcome.rows)?;
    let summary = serde_json::json!({
        "campaign": c.name,
        "description": c.description,
        "base": c.base,
        "runs": outcome.rows.len(),
        "reference_runs": outcome.rows.iter().filter(|r| r.kind == "none").count(),
        "passed": outcome.rows.iter().filter(|r| r.pass).count(),
        "failed": outcome.failed(),
        "jobs": jobs,
        "simulated_s": simulated_s,
        "wall_s": wall_s,
        "real_time_factor": outcome.real_time_factor(),
    });
    std::fs::write(
        out_dir.join("campaign.json"),
        serde_json::to_string_pretty(&summary)? + "\n",
    )
    .with_context(|| format!("cannot write {}", out_dir.join("campaign.json").display()))?;
    let fault_runs: Vec<crate::report::FaultRun> = outcome
        .rows
        .iter()
        .filter(|r| r.kind != "none")
        .map(|r| crate::report::FaultRun {
            pass: r.pass,
            detection_latency_cycles: r.detection_latency_cycles,
            peak_lateral_deviation_m: r.peak_lateral_deviation_m,
        })
        .collect();
    if let Err(e) = crate::report::draw_campaign_summary(&out_dir.join("summary.png"), &fault_runs)
    {
        eprintln!("warning: summary.png: {e:#}");
    }
    Ok(outcome)
}

fn join_errors(path: &Path, errs: &[CampaignError]) -> String {
    errs.iter()
        .map(|e| format!("{}: {}: {}", path.display(), e.key, e.reason))
        .collect::<Vec<_>>()
        .join("\n")
}

fn result_row(m: &Member, r: &MemberResult, pass: bool, fail_reason: String) -> ResultRow {
    let v = &m.variant;
    let f = v.fault.as_ref();
    let rep = r.report.clone().unwrap_or_default();
    let params = f
        .map(|f| {
            let t = toml::Value::try_from(f).ok();
            let mut parts = Vec::new();
            if let Some(toml::Value::Table(t)) = t {
                for (k, val) in t {
                    if !matches!(
                        k.as_str(),
                        "kind" | "target" | "start_s" | "duration_s" | "probability_per"
                    ) {
                        parts.push(format!("{k}={val}"));
                    }
                }
            }
            parts.join(";")
        })
        .unwrap_or_default();
    ResultRow {
        id: v.id,
        variant: v.label.clone(),
        kind: f.map_or("none".into(), |f| f.kind.clone()),
        target: f.map_or(String::new(), |f| f.target.clone()),
        start_s: f.map(|f| f.start_s),
        fault_duration_s: f.and_then(|f| f.duration_s),
        params,
        set: v.set.join(";"),
        seed: v.seed,
        mode: m.mode.name().into(),
        result: r.result.clone(),
        pass,
        fail_reason,
        detected_s: rep.detected_s,
        detection_latency_cycles: rep.detection_latency_cycles,
        reaction: if f.is_some() {
            rep.reaction
        } else {
            String::new()
        },
        time_to_safe_s: rep.time_to_safe_s,
        recovery_s: rep.recovery_s,
        peak_yaw_rate_error_rad_s: rep.peak_yaw_rate_error_rad_s,
        peak_lateral_deviation_m: rep.peak_lateral_deviation_m,
        peak_steer_wheel_angle_error_rad: rep.peak_steer_wheel_angle_error_rad,
        peak_road_wheel_angle_error_rad: rep.peak_road_wheel_angle_error_rad,
        duration_s: r.duration_s,
        wall_s: r.wall_s,
        switch_over_cycles: rep.switch_over_cycles,
        expected: v.expect.map_or(String::new(), |e| e.name().to_string()),
        outcome: String::new(),
    }
}

fn write_results(path: &Path, rows: &[ResultRow]) -> anyhow::Result<()> {
    use anyhow::Context;
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("cannot write {}", path.display()))?;
    for r in rows {
        w.serialize(r)?;
    }
    w.flush()?;
    Ok(())
}

/// Reads a results.csv back (tests, `sbw plot` of a campaign).
pub fn read_results(path: &Path) -> anyhow::Result<Vec<csv::StringRecord>> {
    let mut r = csv::Reader::from_path(path)?;
    Ok(r.records().collect::<Result<Vec<_>, _>>()?)
}

/// `sbw campaign CAMPAIGN.toml [--jobs N] [--out DIR]`: runs the campaign, prints where the
/// results are and the throughput. Exit status 0 when every variant passed, 1 when some failed.
pub fn run_command(path: &Path, jobs: Option<usize>, out: Option<&Path>) -> anyhow::Result<i32> {
    let opts = CampaignOptions {
        jobs,
        out: out.map(Path::to_path_buf),
        ..Default::default()
    };
    let o = run_campaign(path, &opts)?;
    let refs = o.rows.iter().filter(|r| r.kind == "none").count();
    println!(
        "{} runs ({} fault variants, {} references), {} failed; {:.1} s simulated in {:.2} s wall = {:.0}x real time",
        o.rows.len(),
        o.rows.len() - refs,
        refs,
        o.failed(),
        o.simulated_s,
        o.wall_s,
        o.real_time_factor()
    );
    for r in o.rows.iter().filter(|r| !r.pass).take(10) {
        println!("  FAIL {}: {}", r.variant, r.fail_reason);
    }
    println!("results: {}", o.out_dir.join("results.csv").display());
    Ok(if o.failed() == 0 { 0 } else { 1 })
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn variant_text_appends_the_fault_to_the_base_list() {
        let base =
            "duration_s = 1\n[[faults]]\nkind = \"sensor-bias\"\ntarget = \"speed\"\nvalue = 1.0\n";
        let v = Variant {
            id: 0,
            label: "x".into(),
            set: vec![],
            seed: None,
            fault: Some(FaultSpec {
                duration_s: Some(0.1),
                ..FaultSpec::new("message-loss", "sensors", 0.5)
            }),
            family: Some(0),
            reference: None,
            detect_within_cycles: None,
            extra_faults: Vec::new(),
            expect: None,
        };
        #[derive(Deserialize)]
        struct S {
            faults: Vec<FaultSpec>,
        }
        let s: S = toml::from_str(&variant_scenario_text(base, &v).unwrap()).unwrap();
        assert_eq!(s.faults.len(), 2);
        assert_eq!(s.faults[1], *v.fault.as_ref().unwrap());
    }
}
