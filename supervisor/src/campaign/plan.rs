//! What a campaign directory says about itself, for `--resume` and `sbw campaign merge`:
//! `campaign.json` (the manifest: which campaign file, which shard, counts and times) and
//! `variants.csv` (the whole campaign's variants, each with its stable id and shard).

use super::shard::Shard;
use std::path::{Path, PathBuf};

/// The manifest's file name.
pub const MANIFEST: &str = "campaign.json";
/// The plan's file name.
pub const PLAN: &str = "variants.csv";

/// `campaign.json`. Written when the campaign starts (`state = "running"`) and again when it
/// ends (`"complete"`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    /// Campaign name.
    pub campaign: String,
    /// What it rehearses.
    pub description: String,
    /// Base scenario, as the campaign file names it.
    pub base: PathBuf,
    /// Hash of the campaign file's and the base scenario's bytes: shards and resumes of
    /// another (or an edited) campaign file differ.
    pub fingerprint: String,
    /// `running` or `complete`.
    pub state: String,
    /// This directory's slice (`K/N`; `1/1` unsharded; empty for a merge).
    pub shard: String,
    /// Variants of the whole campaign.
    pub campaign_variants: usize,
    /// Rows of this directory's results.csv.
    pub runs: usize,
    /// Of which reference runs.
    pub reference_runs: usize,
    /// Rows that pass.
    pub passed: usize,
    /// Rows that fail.
    pub failed: usize,
    /// Parallel runs.
    pub jobs: usize,
    /// Simulated time of the rows \[s\].
    pub simulated_s: f64,
    /// Wall time \[s\]: of this process (a merge: the sum of its shards').
    pub wall_s: f64,
    /// simulated_s / wall_s.
    pub real_time_factor: f64,
    /// Rows taken from the journal of an interrupted run (`--resume`).
    #[serde(default)]
    pub resumed_rows: usize,
    /// Reference runs simulated only for the signals their variants are measured against
    /// (another shard owns their rows).
    #[serde(default)]
    pub auxiliary_reference_runs: usize,
    /// The directories a merge combined.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub merged_from: Vec<PathBuf>,
    /// The campaign file, made absolute where it was run (report.html's rerun lines; empty
    /// in directories written before it was recorded).
    #[serde(default, skip_serializing_if = "path_is_empty")]
    pub campaign_file: PathBuf,
}

fn path_is_empty(p: &Path) -> bool {
    p.as_os_str().is_empty()
}

/// One row of variants.csv.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlanRow {
    /// Row number of the whole campaign.
    pub id: usize,
    /// Stable id.
    pub variant_id: String,
    /// Label.
    pub variant: String,
    /// The shard (1-based) that runs it.
    pub shard: usize,
    /// Simulated duration \[s\].
    pub duration_s: f64,
    /// Every fault kind it injects, `;`-separated (empty: a reference run).
    pub kinds: String,
}

/// A problem with a campaign directory's own files.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// Missing or unreadable.
    #[error("{path} cannot be read ({reason}): not a campaign directory?")]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// Cannot be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), PlanError> {
    let tmp = path.with_extension("tmp");
    let w = |source| PlanError::Write {
        path: path.to_path_buf(),
        source,
    };
    std::fs::write(&tmp, bytes).map_err(w)?;
    std::fs::rename(&tmp, path).map_err(w)
}

impl Manifest {
    /// Writes `dir/campaign.json` (through a rename: whole or absent).
    pub fn write(&self, dir: &Path) -> Result<(), PlanError> {
        let text = serde_json::to_string_pretty(self).expect("a manifest serializes") + "\n";
        write_atomically(&dir.join(MANIFEST), text.as_bytes())
    }

    /// Reads `dir/campaign.json`.
    pub fn read(dir: &Path) -> Result<Manifest, PlanError> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|e| PlanError::Unreadable {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        serde_json::from_str(&text).map_err(|e| PlanError::Unreadable {
            path,
            reason: e.to_string(),
        })
    }

    /// The shard it names (None for a merge's directory).
    pub fn shard(&self) -> Option<Shard> {
        self.shard.parse().ok()
    }
}

/// Writes `dir/variants.csv`.
pub fn write_plan(dir: &Path, rows: &[PlanRow]) -> Result<(), PlanError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).expect("a plan row serializes");
    }
    write_atomically(&dir.join(PLAN), &w.into_inner().expect("in memory"))
}

/// Reads `dir/variants.csv`.
pub fn read_plan(dir: &Path) -> Result<Vec<PlanRow>, PlanError> {
    let path = dir.join(PLAN);
    let bad = |reason: String| PlanError::Unreadable {
        path: path.clone(),
        reason,
    };
    let mut r = csv::Reader::from_path(&path).map_err(|e| bad(e.to_string()))?;
    r.deserialize()
        .collect::<Result<Vec<PlanRow>, _>>()
        .map_err(|e| bad(e.to_string()))
}

/// 64-bit FNV-1a of several byte strings, each length-prefixed, as 16 hex digits.
pub fn fingerprint(parts: &[&[u8]]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |b: u8| h = (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
    for p in parts {
        for b in (p.len() as u64).to_le_bytes() {
            eat(b);
        }
        for &b in *p {
            eat(b);
        }
    }
    format!("{h:016x}")
}
