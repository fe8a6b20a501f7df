//! Fault campaigns: `sbw campaign CAMPAIGN.toml [--list] [--shard K/N] [--resume] [--jobs N]
//! [--out DIR]` and `sbw campaign merge DIR... --out DIR`.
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
//! throughput), `summary.png` (detection latency and peak lateral deviation per variant),
//! `coverage.csv` and `report.html`.
//!
//! Where each concept lives:
//!
//! | file | what |
//! |---|---|
//! | `file.rs` | the campaign file's tables as types, loading |
//! | `matrix.rs` | axes multiplied out, `[[matrix.exclude]]` rules, stable variant ids |
//! | `member.rs`, `verdict.rs` | one member run and its row; pass = outcome as expected |
//! | `shard.rs` | `--shard K/N`: deterministic slices balanced by simulated time |
//! | `plan.rs` | `campaign.json` and `variants.csv`: what a directory holds, for resume and merge |
//! | `resume.rs` | the journal (`journal.csv`) and the stored reference signals: `--resume` |
//! | `run.rs` | running a campaign or shard into its directory |
//! | `merge.rs` | `sbw campaign merge` |
//! | `coverage.rs`, `report.rs` | coverage.csv, report.html, the outputs of a finished directory |
//! | `progress.rs` | the progress line with ETA |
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

mod coverage;
mod file;
mod matrix;
mod member;
mod merge;
mod plan;
mod progress;
mod report;
mod results;
mod resume;
mod run;
mod shard;
mod verdict;

pub use coverage::{Coverage, Element, Status, COVERAGE_CSV};
pub use file::{
    load, CampaignError, CampaignFile, ExcludeRule, Expect, FaultFamily, Matrix, MultipleFault,
    OneOrMany, PassCriteria,
};
pub use matrix::{expand, stable_id, Variant};
pub use member::{reference_scenario_text, replace_tables, variant_scenario_text};
pub use merge::{merge, MergeError, MergeOutcome};
pub use plan::{Manifest, PlanRow, MANIFEST, PLAN};
pub use results::{read_results, read_rows, ResultRow};
pub use resume::{JournalError, JOURNAL};
pub use run::{
    load_campaign, run_campaign, CampaignOptions, CampaignOutcome, KeepRuns, Loaded, RunError,
};
pub use shard::{Shard, ShardParseError};

use std::path::{Path, PathBuf};

/// The one summary line of a campaign or shard: variants, failures, simulated and wall time,
/// real-time factor.
pub fn summary_line(o: &CampaignOutcome) -> String {
    let refs = o.rows.iter().filter(|r| r.kind == "none").count();
    let shard = if o.shard.count > 1 {
        format!("shard {}: ", o.shard)
    } else {
        String::new()
    };
    let resumed = if o.resumed > 0 {
        format!(
            " ({} resumed from the journal, {} run now)",
            o.resumed, o.ran
        )
    } else {
        String::new()
    };
    let aux = if o.auxiliary > 0 {
        format!(
            ", {} reference runs measured against but not in this table",
            o.auxiliary
        )
    } else {
        String::new()
    };
    format!(
        "{shard}{} runs ({} fault variants, {} references){resumed}, {} failed; {:.1} s simulated in {:.2} s wall = {:.0}x real time{aux}",
        o.rows.len(),
        o.rows.len() - refs,
        refs,
        o.failed(),
        o.simulated_s,
        o.wall_s,
        o.real_time_factor()
    )
}

/// `sbw campaign CAMPAIGN.toml [--shard K/N] [--resume] [--jobs N] [--out DIR]`: runs the
/// campaign, prints the summary line and where the results are. Exit status 0 when every
/// variant passed, 1 when some failed.
pub fn run_command(path: &Path, opts: &CampaignOptions) -> anyhow::Result<i32> {
    let o = run_campaign(path, opts)?;
    println!("{}", summary_line(&o));
    for r in o.rows.iter().filter(|r| !r.pass).take(10) {
        println!("  FAIL {}: {}", r.variant, r.fail_reason);
    }
    println!("results: {}", o.out_dir.join("results.csv").display());
    Ok(if o.failed() == 0 { 0 } else { 1 })
}

/// `sbw campaign CAMPAIGN.toml --list [--shard K/N]`: every variant (of the shard) with its
/// row number, stable id, shard and label, then the count.
pub fn list_command(path: &Path, shard: Option<Shard>) -> anyhow::Result<i32> {
    let shard = shard.unwrap_or(Shard { index: 1, count: 1 });
    let l = load_campaign(path, shard.count)?;
    let mut n = 0;
    let mut sim_s = 0.0;
    println!("id\tvariant_id\tshard\tvariant");
    for p in l.plan.iter().filter(|p| p.shard == shard.index) {
        println!(
            "{}\t{}\t{}/{}\t{}",
            p.id, p.variant_id, p.shard, shard.count, p.variant
        );
        n += 1;
        sim_s += p.duration_s;
    }
    let of = if shard.count > 1 {
        format!(" in shard {shard} (of {} in the campaign)", l.plan.len())
    } else {
        String::new()
    };
    println!("{n} variants{of}, {sim_s:.1} s simulated");
    Ok(0)
}

/// `sbw campaign merge DIR... --out DIR`: prints the summary and where the table is; exit 0
/// when every variant passed, 1 when some failed (refusals are errors: exit 2).
pub fn merge_command(dirs: &[PathBuf], out: &Path) -> anyhow::Result<i32> {
    let o = merge(dirs, out)?;
    let failed = o.rows.iter().filter(|r| !r.pass).count();
    let sim_s: f64 = o.rows.iter().map(|r| r.duration_s).sum();
    println!(
        "merged {} shard directories: {} runs, {failed} failed; {sim_s:.1} s simulated",
        dirs.len(),
        o.rows.len()
    );
    for r in o.rows.iter().filter(|r| !r.pass).take(10) {
        println!("  FAIL {}: {}", r.variant, r.fail_reason);
    }
    println!("results: {}", o.out.join("results.csv").display());
    Ok(if failed == 0 { 0 } else { 1 })
}
