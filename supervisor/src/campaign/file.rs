//! The campaign file: its tables as types, and loading.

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
    /// Fault kind(s) (kebab-case, as in a scenario); several kinds share the other axes.
    pub kind: OneOrMany<String>,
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

pub(super) fn empty_target() -> OneOrMany<String> {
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
    /// Rules that leave points of the cross product out.
    #[serde(default)]
    pub exclude: Vec<ExcludeRule>,
}

/// A `[[matrix.exclude]]` rule: a fault variant whose first fault and overrides match every
/// key the rule gives (each one value or a list of values) is left out of the campaign.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExcludeRule {
    /// Fault kind(s).
    #[serde(default)]
    pub kind: Option<OneOrMany<String>>,
    /// Target(s).
    #[serde(default)]
    pub target: Option<OneOrMany<String>>,
    /// Onset(s) \[s\].
    #[serde(default)]
    pub start_s: Option<OneOrMany<f64>>,
    /// Fault duration(s) \[s\].
    #[serde(default)]
    pub duration_s: Option<OneOrMany<f64>>,
    /// Values of `[matrix] set` keys.
    #[serde(default)]
    pub set: BTreeMap<String, OneOrMany<toml::Value>>,
    /// Seed(s).
    #[serde(default)]
    pub seed: Option<OneOrMany<u64>>,
}

impl ExcludeRule {
    /// True when the rule gives no key (it would leave out everything).
    pub fn is_empty(&self) -> bool {
        self.kind.is_none()
            && self.target.is_none()
            && self.start_s.is_none()
            && self.duration_s.is_none()
            && self.set.is_empty()
            && self.seed.is_none()
    }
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

pub(super) fn yes() -> bool {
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

/// A campaign problem, with the key in the campaign file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct CampaignError {
    /// Key, e.g. `matrix.faults[2].params.sigma`.
    pub key: String,
    /// What is wrong.
    pub reason: String,
    /// The 1-based line of the campaign file where it is written, when it is.
    pub line: Option<usize>,
}

pub(super) fn cerr(key: impl Into<String>, reason: impl Into<String>) -> CampaignError {
    CampaignError {
        key: key.into(),
        reason: reason.into(),
        line: None,
    }
}

/// Reads and parses a campaign file.
pub fn load(path: &Path) -> Result<CampaignFile, Vec<CampaignError>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| vec![cerr("file", format!("cannot read: {e}"))])?;
    let at = |offset: Option<usize>| offset.map(|o| crate::scenario::line_of(&text, o));
    let syntax = |e: toml::de::Error| {
        let mut c = cerr("campaign", e.message().trim().replace('\n', " "));
        c.line = at(e.span().map(|s| s.start));
        vec![c]
    };
    // The same bound on every number as in a scenario file, before any of them is used.
    let tree: toml::Table = toml::from_str(&text).map_err(syntax)?;
    let bad = crate::scenario::out_of_range_numbers(&tree, "");
    if !bad.is_empty() {
        return Err(bad.into_iter().map(|e| cerr(e.key, e.reason)).collect());
    }
    // Every problem of the file at once, each at its line (as `sbw check` does for scenarios).
    let read = crate::scenario::deserialise_all::<CampaignFile>(&text, &|_| None);
    let mut c = match read.value {
        Some(c) if read.problems.is_empty() => c,
        _ if read.problems.is_empty() => {
            return Err(vec![cerr("campaign", "cannot be read as a campaign file")])
        }
        _ => {
            return Err(read
                .problems
                .into_iter()
                .map(|(offset, e)| CampaignError {
                    key: e.key,
                    reason: e.reason,
                    line: at(offset),
                })
                .collect())
        }
    };
    if c.name.is_empty() {
        c.name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "campaign".into());
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two misspelt keys of a campaign file: both reported, each at its line, with the key
    /// meant (issue 15, item 4, for campaign files as for scenarios).
    #[test]
    fn every_problem_of_a_campaign_file_is_reported_at_its_line() {
        let text = "name = \"c\"\nbase = \"x.toml\"\ndescripton = \"d\"\n\n[[matrix.faults]]\nkind = \"sensor-bias\"\ntarget = \"yaw-rate\"\nstart_s = 1.0\ndetect_within_cyles = 3\n";
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("c.toml");
        std::fs::write(&f, text).unwrap();
        let errs = load(&f).unwrap_err();
        let got: Vec<(Option<usize>, &str, &str)> = errs
            .iter()
            .map(|e| (e.line, e.key.as_str(), e.reason.as_str()))
            .collect();
        assert_eq!(
            got,
            vec![
                (
                    Some(3),
                    "descripton",
                    "unknown key; did you mean `description`?"
                ),
                (
                    Some(9),
                    "matrix.faults[0].detect_within_cyles",
                    "unknown key; did you mean `detect_within_cycles`?"
                ),
            ]
        );
    }
}
