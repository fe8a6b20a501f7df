//! Campaigns at scale: shards merged give the unsharded table, a merge refuses missing,
//! overlapping and foreign shards, and a campaign killed with SIGKILL and resumed gives the
//! uninterrupted table without running any finished variant again.
//!
//! Small campaigns (1 s variants, in process: no iceoryx2 services), because debug builds are
//! slow. `cargo test -p supervisor --test campaign_scale`.

use std::path::{Path, PathBuf};
use std::process::Command;
use supervisor::campaign::{merge, run_campaign, CampaignOptions, ResultRow, Shard};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// A small campaign file in `dir`: 2 loads x (2 x 2 dropouts + 1 loss + 1 bias) + 2 references
/// = 14 variants of 1 s; `name` makes it another campaign file.
fn small_campaign(dir: &Path, name: &str) -> PathBuf {
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(
        &file,
        format!(
            r#"name = "{name}"
base = "{}"
set = ["duration_s=1.0", "timing.mode=inprocess"]
[matrix]
set = {{ "vehicle.params" = ["laden", "unladen"] }}
[[matrix.faults]]
kind = "sensor-dropout"
target = ["steer-wheel-angle", "yaw-rate"]
start_s = [0.3, 0.6]
duration_s = 0.1
detect_within_cycles = 3
[[matrix.faults]]
kind = "message-loss"
target = "sensors"
start_s = 0.5
duration_s = 0.01
detect_within_cycles = 3
[[matrix.faults]]
kind = "sensor-bias"
target = "yaw-rate"
start_s = 0.5
params = {{ value = 0.2 }}
[pass]
max_lateral_deviation_m = 0.001
"#,
            root().join("scenarios/lane-change.toml").display()
        ),
    )
    .unwrap();
    file
}

fn run(file: &Path, out: &Path, shard: Option<Shard>) -> Vec<ResultRow> {
    run_campaign(
        file,
        &CampaignOptions {
            jobs: Some(2),
            out: Some(out.to_path_buf()),
            quiet: true,
            shard,
            ..Default::default()
        },
    )
    .unwrap()
    .rows
}

/// The table without the wall-clock column.
fn table_without_wall(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let headers = r.headers().unwrap().clone();
    let wall = headers.iter().position(|h| h == "wall_s").unwrap();
    let mut out = vec![headers
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != wall)
        .map(|(_, h)| h.to_string())
        .collect::<Vec<_>>()];
    for rec in r.records() {
        let rec = rec.unwrap();
        out.push(
            rec.iter()
                .enumerate()
                .filter(|(i, _)| *i != wall)
                .map(|(_, v)| v.to_string())
                .collect(),
        );
    }
    out
}

fn sbw(args: &[&str]) -> (i32, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_sbw"))
        .args(args)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn three_shards_merged_are_the_unsharded_table_and_bad_merges_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let file = small_campaign(tmp.path(), "small");
    let whole = tmp.path().join("whole");
    let all = run(&file, &whole, None);
    assert_eq!(all.len(), 14);
    // some pass, some fail: both kinds of rows go through the shards
    assert!(all.iter().any(|r| r.pass) && all.iter().any(|r| !r.pass));

    let shard_dirs: Vec<PathBuf> = (1..=3).map(|k| tmp.path().join(format!("s{k}"))).collect();
    let mut sizes = Vec::new();
    for (k, d) in shard_dirs.iter().enumerate() {
        let rows = run(
            &file,
            d,
            Some(Shard {
                index: k + 1,
                count: 3,
            }),
        );
        sizes.push(rows.len());
    }
    // balanced: equal durations, so the sizes differ by at most one
    assert_eq!(sizes.iter().sum::<usize>(), 14, "{sizes:?}");
    assert!(
        sizes.iter().max().unwrap() - sizes.iter().min().unwrap() <= 1,
        "{sizes:?}"
    );

    // merged == unsharded, every column but wall_s (and the shard order does not matter)
    let merged = tmp.path().join("merged");
    let (code, out, err) = sbw(&[
        "campaign",
        "merge",
        s(&shard_dirs[2]),
        s(&shard_dirs[0]),
        s(&shard_dirs[1]),
        "--out",
        s(&merged),
    ]);
    assert_eq!(code, 1, "some variants fail: {out}{err}");
    assert_eq!(
        table_without_wall(&merged.join("results.csv")),
        table_without_wall(&whole.join("results.csv"))
    );
    assert_eq!(
        std::fs::read(merged.join("coverage.csv")).unwrap(),
        std::fs::read(whole.join("coverage.csv")).unwrap()
    );
    assert!(merged.join("report.html").exists());

    // a missing shard: exit 2, one line naming the missing variants by stable id
    let (code, _, err) = sbw(&[
        "campaign",
        "merge",
        s(&shard_dirs[0]),
        s(&shard_dirs[2]),
        "--out",
        s(&tmp.path().join("m2")),
    ]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    let shard2 = supervisor::campaign::read_rows(&shard_dirs[1].join("results.csv")).unwrap();
    for r in shard2.iter().take(3) {
        assert!(
            err.contains(&r.variant_id),
            "{} not named: {err}",
            r.variant_id
        );
    }
    assert!(err.contains("shard 2/3 not given"), "{err}");

    // overlapping: a shard twice
    let (code, _, err) = sbw(&[
        "campaign",
        "merge",
        s(&shard_dirs[0]),
        s(&shard_dirs[1]),
        s(&shard_dirs[2]),
        s(&shard_dirs[1]),
        "--out",
        s(&tmp.path().join("m3")),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("overlapping"), "{err}");

    // foreign: a shard of another campaign file
    let other = small_campaign(tmp.path(), "other");
    let other_dir = tmp.path().join("other1");
    run(&other, &other_dir, Some(Shard { index: 1, count: 3 }));
    let (code, _, err) = sbw(&[
        "campaign",
        "merge",
        s(&shard_dirs[0]),
        s(&shard_dirs[1]),
        s(&other_dir),
        "--out",
        s(&tmp.path().join("m4")),
    ]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains(s(&other_dir)) && err.contains("different campaign files"),
        "{err}"
    );
    // the library says the same, typed
    assert!(matches!(
        merge(&[shard_dirs[0].clone(), other_dir], &tmp.path().join("m5")),
        Err(supervisor::campaign::MergeError::Foreign { .. })
    ));
}

#[test]
fn a_killed_campaign_resumed_gives_the_uninterrupted_table_and_runs_nothing_twice() {
    let tmp = tempfile::tempdir().unwrap();
    let file = small_campaign(tmp.path(), "small");
    let whole = tmp.path().join("whole");
    let all = run(&file, &whole, None);

    let dir = tmp.path().join("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_sbw"))
        .args(["campaign", s(&file), "--jobs", "1", "--out", s(&dir)])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait for a few finished rows (header + 4 lines), then SIGKILL.
    let journal = dir.join("journal.csv");
    let rows_in = |p: &Path| {
        std::fs::read_to_string(p)
            .map(|t| t.lines().count().saturating_sub(1))
            .unwrap_or(0)
    };
    while rows_in(&journal) < 4 {
        assert!(
            child.try_wait().unwrap().is_none(),
            "finished before the kill"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let before = rows_in(&journal);
    assert!(
        before < all.len(),
        "killed mid-way: {before} of {}",
        all.len()
    );
    assert!(!dir.join("results.csv").exists());

    // without --resume the directory is not overwritten
    let (code, _, err) = sbw(&["campaign", s(&file), "--out", s(&dir)]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--resume"), "{err}");
    assert_eq!(rows_in(&journal), before);

    // nor finished by another campaign file
    let other = small_campaign(tmp.path(), "other");
    let (code, _, err) = sbw(&["campaign", s(&other), "--resume", "--out", s(&dir)]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("not other"), "{err}");
    assert_eq!(rows_in(&journal), before);

    let (code, out, err) = sbw(&["campaign", s(&file), "--resume", "--out", s(&dir)]);
    assert_eq!(code, 1, "some variants fail: {out}{err}");
    assert_eq!(
        table_without_wall(&dir.join("results.csv")),
        table_without_wall(&whole.join("results.csv"))
    );
    // Every finished run appends its row once: each variant is in the journal exactly once,
    // so none that had finished before the kill was run again.
    let ids: Vec<String> = supervisor::campaign::read_rows(&journal)
        .unwrap()
        .into_iter()
        .map(|r| r.variant_id)
        .collect();
    let mut unique = ids.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(ids.len(), all.len(), "{ids:?}");
    assert_eq!(unique.len(), all.len());
    let m = supervisor::campaign::Manifest::read(&dir).unwrap();
    assert_eq!(m.resumed_rows, before);
    // the references finished before the kill were read back, not simulated again
    assert_eq!(m.auxiliary_reference_runs, 0);
    assert!(
        out.contains(&format!("{before} resumed from the journal")),
        "{out}"
    );
}

#[test]
fn stable_ids_do_not_depend_on_the_order_of_the_tables() {
    let tmp = tempfile::tempdir().unwrap();
    let file = small_campaign(tmp.path(), "small");
    let text = std::fs::read_to_string(&file).unwrap();
    // the same campaign with its fault families in the reverse order
    let (head, families) = text.split_once("[[matrix.faults]]").unwrap();
    let (families, pass) = families.split_once("[pass]").unwrap();
    let mut parts: Vec<&str> = families.split("[[matrix.faults]]").collect();
    parts.reverse();
    let reordered = format!(
        "{head}{}[pass]{pass}",
        parts
            .iter()
            .map(|p| format!("[[matrix.faults]]{}", p.trim_end().to_string() + "\n"))
            .collect::<String>()
    );
    let file2 = tmp.path().join("reordered.toml");
    std::fs::write(&file2, reordered).unwrap();
    let list = |f: &Path| {
        let (code, out, err) = sbw(&["campaign", s(f), "--list"]);
        assert_eq!(code, 0, "{err}");
        let mut pairs: Vec<(String, String)> = out
            .lines()
            .skip(1)
            .filter(|l| l.contains('\t'))
            .map(|l| {
                let f: Vec<&str> = l.split('\t').collect();
                (f[3].to_string(), f[1].to_string())
            })
            .collect();
        let count = out.lines().last().unwrap().to_string();
        pairs.sort();
        (pairs, count)
    };
    let (a, count_a) = list(&file);
    let (b, count_b) = list(&file2);
    assert_eq!(a.len(), 14);
    assert!(count_a.starts_with("14 variants"), "{count_a}");
    assert_eq!(count_a, count_b);
    assert_eq!(a, b);
}
