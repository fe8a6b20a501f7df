//! Ctrl-C during `sbw run`, as a user presses it: the first interrupt stops the run after its
//! cycle, every output is written and ends at a whole cycle, the result is `aborted` with the
//! reason "interrupted" and the exit status 1; a second interrupt ends the process at once and
//! says what was not written. In-process runs (no bus, so no prefix to keep apart).

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// A long in-process lane change into `out`, started and given time to record.
fn start_long_run(out: &Path) -> Child {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sbw"))
        .args([
            "run",
            "lane-change",
            "--mode",
            "inprocess",
            "--set",
            "duration_s=3600",
            "--out",
        ])
        .arg(out)
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the run records (its signals.csv has rows), at most 60 s.
    let t0 = Instant::now();
    while out.join("signals.csv").metadata().map_or(0, |m| m.len()) < 100_000 {
        // A run refused at the start (e.g. a disk too full for an hour's files) says why.
        if let Ok(Some(status)) = child.try_wait() {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                let _ = std::io::Read::read_to_string(&mut e, &mut err);
            }
            panic!("the run ended before it recorded ({status}): {err}");
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the run never started recording"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

fn interrupt(child: &Child) {
    // SAFETY: kill with a valid pid and signal number.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
}

#[test]
fn one_interrupt_writes_everything_to_the_last_whole_cycle_and_says_aborted() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let child = start_long_run(&out);
    interrupt(&child);
    let o = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stdout}{stderr}");
    assert!(stdout.contains(": aborted in inprocess mode"), "{stdout}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["result"], "aborted");
    assert!(
        summary["abort_reason"]
            .as_str()
            .unwrap()
            .contains("interrupted"),
        "{}",
        summary["abort_reason"]
    );
    // Stopped early, and signals.csv holds exactly the cycles the summary counts, each whole.
    let cycles = summary["cycles"].as_u64().unwrap();
    assert!(cycles > 0 && cycles < 3_600_001, "{cycles}");
    let text = std::fs::read_to_string(out.join("signals.csv")).unwrap();
    assert!(text.ends_with('\n'));
    let mut lines = text.lines();
    let columns = lines.next().unwrap().split(',').count();
    let mut rows = 0u64;
    for l in lines {
        assert_eq!(l.split(',').count(), columns, "row {rows} is torn: {l}");
        rows += 1;
    }
    assert_eq!(rows, cycles);
    assert!(out.join("report.html").exists());
}

#[test]
fn a_second_interrupt_stops_at_once_and_says_what_was_not_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let child = start_long_run(&out);
    interrupt(&child);
    // Two signals sent back to back may merge into one pending signal: leave the handler time
    // to take the first (the run then takes hundreds of ms to write its outputs).
    std::thread::sleep(Duration::from_millis(20));
    interrupt(&child);
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("interrupted again: stopped at once"),
        "{stderr}"
    );
    assert!(stderr.contains("summary.json"), "{stderr}");
}
