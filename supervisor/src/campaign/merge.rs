//! `sbw campaign merge DIR... --out DIR`: the shards of one campaign combined into the table
//! and report of the whole campaign.
//!
//! The rows are taken as written (CSV floats read back are the same bits) and ordered by
//! `id`, so the merged results.csv is the unsharded run's in every column but `wall_s`. The
//! merge refuses directories of different campaign files, a variant in two directories, and
//! variants in none (naming them).

use super::plan::{read_plan, Manifest, PlanError, PlanRow};
use super::results::{read_rows, ResultRow};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// How many missing variants a message names.
const NAMED_MAX: usize = 10;

/// Why shards cannot be merged.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// No directories.
    #[error("nothing to merge: name the shard directories")]
    Nothing,
    /// A directory without a manifest or plan.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// A shard that did not finish.
    #[error("{0} is not finished (campaign.json says running): complete it with `sbw campaign CAMPAIGN.toml --shard K/N --resume --out {0}`")]
    Unfinished(PathBuf),
    /// A shard's table cannot be read.
    #[error("{path}: {reason}")]
    Table {
        /// The results.csv.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A shard of another campaign file (or of an edited one).
    #[error("{dir} is from campaign {found}, not {wanted} like {first}: shards of different campaign files cannot be merged")]
    Foreign {
        /// The odd directory.
        dir: PathBuf,
        /// Its campaign and fingerprint.
        found: String,
        /// The first directory.
        first: PathBuf,
        /// The first directory's campaign and fingerprint.
        wanted: String,
    },
    /// Shards of different slicings.
    #[error("{dir} is shard {found}, but {first} is of {count} shards: all shards of one merge come from the same --shard K/N count")]
    ShardCount {
        /// The odd directory.
        dir: PathBuf,
        /// Its shard.
        found: String,
        /// The first directory.
        first: PathBuf,
        /// The first directory's N.
        count: usize,
    },
    /// The same variant in two directories.
    #[error("{a} and {b} both hold variant {variant_id} ({label}): overlapping shards (the same shard twice?)")]
    Overlap {
        /// One directory.
        a: PathBuf,
        /// The other.
        b: PathBuf,
        /// The variant.
        variant_id: String,
        /// Its label.
        label: String,
    },
    /// Variants no directory holds.
    #[error(
        "{count} of the campaign's variants are in none of the directories ({shards}): {named}"
    )]
    Missing {
        /// How many.
        count: usize,
        /// The shards not given, or which are incomplete.
        shards: String,
        /// The first of them, `id (label)`.
        named: String,
    },
    /// The output directory.
    #[error("{0} already holds campaign results; choose another --out")]
    Occupied(PathBuf),
    /// Writing the output.
    #[error("{0}")]
    Output(String),
}

/// One shard directory, read.
struct ShardDir {
    dir: PathBuf,
    manifest: Manifest,
    plan: Vec<PlanRow>,
    rows: Vec<ResultRow>,
}

fn read_shard(dir: &Path) -> Result<ShardDir, MergeError> {
    let manifest = Manifest::read(dir)?;
    if manifest.state != "complete" {
        return Err(MergeError::Unfinished(dir.to_path_buf()));
    }
    let plan = read_plan(dir)?;
    let path = dir.join("results.csv");
    let rows = read_rows(&path).map_err(|e| MergeError::Table {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    Ok(ShardDir {
        dir: dir.to_path_buf(),
        manifest,
        plan,
        rows,
    })
}

/// What a merge produced.
#[derive(Debug)]
pub struct MergeOutcome {
    /// The merged table, by `id`.
    pub rows: Vec<ResultRow>,
    /// The output directory.
    pub out: PathBuf,
}

/// Merges shard directories into `out`.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<MergeOutcome, MergeError> {
    if dirs.is_empty() {
        return Err(MergeError::Nothing);
    }
    let shards: Vec<ShardDir> = dirs
        .iter()
        .map(|d| read_shard(d))
        .collect::<Result<_, _>>()?;
    let first = &shards[0];
    let count = first.manifest.shard().map_or(1, |s| s.count);
    for s in &shards[1..] {
        if s.manifest.fingerprint != first.manifest.fingerprint {
            return Err(MergeError::Foreign {
                dir: s.dir.clone(),
                found: format!("{} ({})", s.manifest.campaign, s.manifest.fingerprint),
                first: first.dir.clone(),
                wanted: format!(
                    "{} ({})",
                    first.manifest.campaign, first.manifest.fingerprint
                ),
            });
        }
        if s.manifest.shard().map_or(1, |x| x.count) != count {
            return Err(MergeError::ShardCount {
                dir: s.dir.clone(),
                found: s.manifest.shard.clone(),
                first: first.dir.clone(),
                count,
            });
        }
    }
    // Every variant once.
    let mut owner: HashMap<&str, &Path> = HashMap::new();
    let mut rows: Vec<ResultRow> = Vec::new();
    for s in &shards {
        for r in &s.rows {
            if let Some(a) = owner.insert(&r.variant_id, &s.dir) {
                return Err(MergeError::Overlap {
                    a: a.to_path_buf(),
                    b: s.dir.clone(),
                    variant_id: r.variant_id.clone(),
                    label: r.variant.clone(),
                });
            }
            rows.push(r.clone());
        }
    }
    let missing: Vec<&PlanRow> = first
        .plan
        .iter()
        .filter(|p| !owner.contains_key(p.variant_id.as_str()))
        .collect();
    if !missing.is_empty() {
        let mut by_shard: BTreeMap<usize, usize> = BTreeMap::new();
        for p in &missing {
            *by_shard.entry(p.shard).or_default() += 1;
        }
        let given: Vec<usize> = shards
            .iter()
            .filter_map(|s| s.manifest.shard().map(|x| x.index))
            .collect();
        let shards_text = by_shard
            .iter()
            .map(|(k, n)| {
                let how = if given.contains(k) {
                    "incomplete"
                } else {
                    "not given"
                };
                format!("shard {k}/{count} {how}: {n}")
            })
            .collect::<Vec<_>>()
            .join(", ");
        let mut named: Vec<String> = missing
            .iter()
            .take(NAMED_MAX)
            .map(|p| format!("{} ({})", p.variant_id, p.variant))
            .collect();
        if missing.len() > NAMED_MAX {
            named.push(format!("and {} more", missing.len() - NAMED_MAX));
        }
        return Err(MergeError::Missing {
            count: missing.len(),
            shards: shards_text,
            named: named.join(", "),
        });
    }
    rows.sort_by_key(|r| r.id);
    write_merged(&shards, out, &rows)?;
    Ok(MergeOutcome {
        rows,
        out: out.to_path_buf(),
    })
}

fn write_merged(shards: &[ShardDir], out: &Path, rows: &[ResultRow]) -> Result<(), MergeError> {
    if out.join("results.csv").exists() || out.join(super::resume::JOURNAL).exists() {
        return Err(MergeError::Occupied(out.to_path_buf()));
    }
    let output = |e: String| MergeError::Output(e);
    std::fs::create_dir_all(out)
        .map_err(|e| output(format!("cannot create {}: {e}", out.display())))?;
    let first = &shards[0];
    super::plan::write_plan(out, &first.plan)?;
    let wall_s: f64 = shards.iter().map(|s| s.manifest.wall_s).sum();
    let mut manifest = Manifest {
        state: "complete".into(),
        shard: String::new(),
        jobs: first.manifest.jobs,
        wall_s,
        resumed_rows: shards.iter().map(|s| s.manifest.resumed_rows).sum(),
        auxiliary_reference_runs: shards
            .iter()
            .map(|s| s.manifest.auxiliary_reference_runs)
            .sum(),
        merged_from: shards.iter().map(|s| s.dir.clone()).collect(),
        ..first.manifest.clone()
    };
    let kinds: HashMap<&str, &str> = first
        .plan
        .iter()
        .map(|p| (p.variant_id.as_str(), p.kinds.as_str()))
        .collect();
    super::report::write_outputs(out, &mut manifest, rows, |id| {
        kinds.get(id).copied().unwrap_or("")
    })
    .map_err(|e| output(format!("{e:#}")))?;
    manifest.real_time_factor = manifest.simulated_s / wall_s.max(1e-9);
    manifest.write(out)?;
    Ok(())
}
