//! The campaign table, `results.csv`: one [`ResultRow`] per variant, ordered by `id`.

use std::path::Path;

/// One row of results.csv.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResultRow {
    /// Row number in the whole campaign (references first); the table's order.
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
    /// Stable id of the variant (the same whatever the order of the campaign file's tables).
    pub variant_id: String,
    /// The `sbw` that ran it (provenance; a merged cluster campaign has several hosts).
    #[serde(default)]
    pub sbw_version: String,
    /// The git commit `sbw` was built from (empty outside a checkout).
    #[serde(default)]
    pub git_commit: String,
    /// That checkout had uncommitted changes (empty outside a checkout).
    #[serde(default)]
    pub git_dirty: Option<bool>,
    /// The host's kernel (`uname` release and version).
    #[serde(default)]
    pub kernel: String,
    /// The host's CPU model.
    #[serde(default)]
    pub cpu_model: String,
}

impl ResultRow {
    /// The CSV header line (with newline).
    pub fn csv_header() -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(ResultRow::default()).expect("a row serializes");
        let bytes = w.into_inner().expect("in memory");
        let text = String::from_utf8(bytes).expect("utf-8");
        let end = text.find('\n').map_or(text.len(), |i| i + 1);
        text[..end].to_string()
    }

    /// This row as one CSV line (with newline).
    pub fn csv_line(&self) -> Vec<u8> {
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        w.serialize(self).expect("a row serializes");
        w.into_inner().expect("in memory")
    }
}

/// Writes the table through a temporary file and a rename: the file is whole or absent.
pub fn write_results(path: &Path, rows: &[ResultRow]) -> anyhow::Result<()> {
    use anyhow::Context;
    let tmp = path.with_extension("csv.tmp");
    let mut buf = ResultRow::csv_header().into_bytes();
    for r in rows {
        buf.extend_from_slice(&r.csv_line());
    }
    std::fs::write(&tmp, &buf).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Reads a results.csv back as text records (tests, `sbw plot` of a campaign).
pub fn read_results(path: &Path) -> anyhow::Result<Vec<csv::StringRecord>> {
    let mut r = csv::Reader::from_path(path)?;
    Ok(r.records().collect::<Result<Vec<_>, _>>()?)
}

/// Reads a results.csv back as rows (`sbw campaign merge`).
pub fn read_rows(path: &Path) -> Result<Vec<ResultRow>, csv::Error> {
    let mut r = csv::Reader::from_path(path)?;
    r.deserialize().collect()
}
