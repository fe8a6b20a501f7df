//! Long runs keep the supervisor's memory flat (issue: memory and disk grow with the run).
//! A measurement, not a timed check: opt-in (`cargo test --release -p supervisor --test
//! long_runs -- --ignored`), because a 20-minute simulated run takes tens of seconds of a
//! release build and gigabytes of disk. The figures of docs/interface.md ("Long runs") come
//! from it.

use std::path::Path;
use std::process::Command;

/// Maximum resident set of `sbw run lane-change --mode inprocess` of `duration_s` [kB], and
/// the bytes of each file it wrote.
fn run_rss_kb(duration_s: u32, extra: &[&str], out: &Path) -> (i64, Vec<(String, u64)>) {
    // Reaped by wait4 below, which also gives its resource usage (Child::wait does not).
    #[allow(clippy::zombie_processes)]
    let child = Command::new(env!("CARGO_BIN_EXE_sbw"))
        .args([
            "run",
            "lane-change",
            "--mode",
            "inprocess",
            "-q",
            "--no-plots",
            "--set",
        ])
        .arg(format!("duration_s={duration_s}"))
        .args(extra)
        .arg("--out")
        .arg(out)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut status = 0;
    // SAFETY: rusage is plain data filled by wait4 for our own child.
    let ru = unsafe {
        let mut ru: libc::rusage = std::mem::zeroed();
        assert_eq!(
            libc::wait4(child.id() as i32, &mut status, 0, &mut ru),
            child.id() as i32
        );
        ru
    };
    assert!(
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "status {status}"
    );
    let mut files: Vec<(String, u64)> = std::fs::read_dir(out)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                e.metadata().unwrap().len(),
            )
        })
        .collect();
    files.sort();
    (ru.ru_maxrss, files)
}

#[test]
#[ignore = "a measurement: minutes of CPU and gigabytes of disk (run with --ignored)"]
fn memory_stays_flat_from_ten_seconds_to_twenty_minutes() {
    let dir = tempfile::tempdir().unwrap();
    let mut peaks = Vec::new();
    for d in [10u32, 60, 300, 1200] {
        let out = dir.path().join(format!("d{d}"));
        let (kb, files) = run_rss_kb(d, &[], &out);
        eprintln!("{d} s: max RSS {} MB, files {files:?}", kb / 1024);
        for (name, bytes) in &files {
            eprintln!(
                "  {name}: {:.0} bytes per simulated second",
                *bytes as f64 / d as f64
            );
        }
        peaks.push(kb);
        std::fs::remove_dir_all(&out).unwrap();
    }
    // The bound the issue sets: under 100 MB for any duration; and no growth from 1 to 20
    // minutes beyond 10 % (the in-memory rows are decimated to a fixed count).
    for &kb in &peaks {
        assert!(kb < 100 * 1024, "max RSS {kb} kB");
    }
    assert!(peaks[3] < peaks[1] + peaks[1] / 10, "{peaks:?}");
    let out = dir.path().join("none");
    let (kb, files) = run_rss_kb(300, &["--record", "none"], &out);
    eprintln!(
        "300 s --record none: max RSS {} MB, files {files:?}",
        kb / 1024
    );
    assert!(files
        .iter()
        .all(|(n, _)| !n.ends_with(".csv") && !n.ends_with(".mcap")));
}

#[test]
fn record_chooses_the_per_cycle_files_and_the_summary_stays_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let mut metrics = Vec::new();
    for (what, expect) in [
        ("all", &["recording.mcap", "signals.csv", "timing.csv"][..]),
        ("signals", &["signals.csv", "timing.csv"][..]),
        ("none", &[][..]),
    ] {
        let out = dir.path().join(what);
        let (_, files) = run_rss_kb(5, &["--record", what], &out);
        let names: Vec<&str> = files.iter().map(|(n, _)| n.as_str()).collect();
        for f in ["recording.mcap", "signals.csv", "timing.csv"] {
            assert_eq!(
                names.contains(&f),
                expect.contains(&f),
                "--record {what}: {names:?}"
            );
        }
        assert!(names.contains(&"summary.json"), "{names:?}");
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        metrics.push(s["metrics"].to_string());
    }
    // The metrics are measured on the rows, not read back from the files.
    assert_eq!(metrics[0], metrics[1]);
    assert_eq!(metrics[0], metrics[2]);
}
