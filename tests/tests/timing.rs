//! The realtime timing measures through the `sbw` front door: every measure the summary
//! promises is filled in, the per-cycle phases in timing.csv add up the way their definitions
//! say, the host is probed before and during the run on each CPU the run uses, and a mode
//! that does not measure a quantity writes `null`.

use std::path::{Path, PathBuf};
use std::process::Command;
use tests::Csv;

const SBW: &str = env!("CARGO_BIN_EXE_sbw-test");
const PERIOD_US: f64 = 1000.0;

/// A realtime lane change of `duration_s` with extra `[timing]` lines.
fn scenario(dir: &Path, duration_s: f64, timing: &str) -> PathBuf {
    tests::lane_change_scenario(
        dir,
        "t-timing",
        duration_s,
        3,
        &format!("mode = \"realtime\"\n{timing}"),
    )
}

fn run(sc: &Path, mode: &str, out: &Path) -> serde_json::Value {
    run_with_line(sc, mode, out).0
}

/// The summary and the one-line result printed on stdout.
fn run_with_line(sc: &Path, mode: &str, out: &Path) -> (serde_json::Value, String) {
    tests::run_summary(SBW, sc, Some(mode), out)
}

/// The CPUs this process may run on (what an unpinned run probes).
fn allowed_cpus() -> Vec<String> {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let list = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .unwrap()
        .trim()
        .to_string();
    let mut cpus = Vec::new();
    for part in list.split(',') {
        let (a, b) = part.split_once('-').unwrap_or((part, part));
        let (a, b): (usize, usize) = (a.parse().unwrap(), b.parse().unwrap());
        cpus.extend((a..=b).map(|c| format!("cpu{c}")));
    }
    cpus.truncate(8);
    cpus
}

fn probe_cpus(baseline: &serde_json::Value) -> Vec<String> {
    let mut c: Vec<String> = baseline
        .as_object()
        .unwrap()
        .keys()
        .filter(|k| k.starts_with("cpu"))
        .cloned()
        .collect();
    c.sort_by_key(|k| k[3..].parse::<usize>().unwrap());
    c
}

/// Every measure is there and consistent with its definition, cycle by cycle.
#[test]
fn realtime_measures_are_filled_in_and_add_up() {
    let dir = tempfile::tempdir().unwrap();
    let pre_s = 0.5;
    // Unpinned: the probes cover every CPU the run may use (the pinned test is below).
    let sc = scenario(
        dir.path(),
        1.0,
        &format!("host_baseline_pre_s = {pre_s}\nrealtime_pin = false"),
    );
    let out = dir.path().join("rt");
    let (s, line) = run_with_line(&sc, "realtime", &out);
    let t = &s["timing"];
    // The one-line result counts late cycles as the summary does.
    let late = s["late_cycles"].as_u64().unwrap();
    if late == 0 {
        assert!(line.ends_with(", no late cycle"), "{line}");
    } else {
        assert!(
            line.contains(&format!(", {late} late cycles (deadline misses: ")),
            "{line}"
        );
    }

    // Host baselines before and during the run, one probe per CPU in use.
    let expected = allowed_cpus();
    for (key, min_s) in [("host_baseline_pre", pre_s), ("host_baseline", 1.0)] {
        let b = &t[key];
        assert!(b["wake_latency_us"]["p99"].is_number(), "{key}: {b}");
        assert_eq!(probe_cpus(b), expected, "{key}: one probe per CPU");
        let mut sum = 0;
        for c in &expected {
            let n = b[c]["samples"].as_u64().unwrap();
            // A probe wakes once a period; stalls skip releases, so ask for half of them.
            assert!(n as f64 >= 0.5 * min_s * 1000.0, "{key}.{c}: {n} samples");
            assert!(b[c]["wake_latency_us"]["p50"].as_f64().unwrap() > 0.0);
            sum += n;
        }
        assert_eq!(b["samples"].as_u64().unwrap(), sum, "{key}: merged = sum");
        assert!(b["late_wakeups"].as_u64().unwrap() <= sum);
    }

    let cycles = s["cycles"].as_u64().unwrap();
    for p in ["driver", "plant", "ecu"] {
        let v = &t[p];
        for q in [
            "wake_latency_us",
            "input_wait_us",
            "start_latency_us",
            "exec_us",
        ] {
            assert!(v[q]["p50"].is_number(), "{p}.{q}: {v}");
        }
        let timer = v["timer_wakes"].as_u64().unwrap();
        assert!(timer > 0 && timer <= cycles, "{p}: {timer} timer wakes");
        assert_eq!(v["vs_host"]["probe"], "merged", "{p} is not pinned");
    }

    // Per cycle: the input is there before the step starts, a timer wake comes before the
    // step, and a cycle without a miss fits input wait and execution into the period.
    let csv = Csv::read(&out.join("timing.csv")).unwrap();
    let column = |name: &str| -> Vec<f64> {
        let c = csv
            .col(name)
            .unwrap_or_else(|| panic!("timing.csv has no {name}"));
        (0..csv.rows.len()).map(|r| csv.f64(r, c)).collect()
    };
    let mut checked = 0;
    for p in ["driver", "plant", "ecu"] {
        let col = |s: &str| column(&format!("{p}_{s}"));
        let (wake, exec, miss) = (col("wake_latency_us"), col("exec_us"), col("deadline_miss"));
        let (input, start, timer) = (
            col("input_wait_us"),
            col("start_latency_us"),
            col("timer_wake"),
        );
        for k in 0..wake.len() {
            if miss[k] != 0.0 || exec[k] == 0.0 {
                continue; // a missed cycle's record may be the supervisor's placeholder
            }
            assert!(
                start[k] >= input[k],
                "{p} cycle {k}: start {} < input {}",
                start[k],
                input[k]
            );
            if timer[k] == 1.0 {
                assert!(start[k] >= wake[k], "{p} cycle {k}: start before its wake");
            }
            assert!(
                input[k] + exec[k] <= PERIOD_US,
                "{p} cycle {k}: input wait {} + execution {} > the period",
                input[k],
                exec[k]
            );
            checked += 1;
        }
    }
    assert!(
        checked as u64 > cycles,
        "only {checked} participant-cycles checked"
    );
    for c in expected {
        assert!(
            csv.col(&format!("host_{c}_wake_latency_us")).is_some(),
            "{c}"
        );
    }
}

/// A pinned run probes exactly the CPUs it is pinned to and compares each participant with
/// the probe of its own CPU; a lockstep run measures no wake-up, phase or host baseline.
#[test]
fn pinned_runs_probe_their_cpus_and_lockstep_writes_null() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario(
        dir.path(),
        0.3,
        "host_baseline_pre_s = 0.2\ncpus = [0, 0, 0, 0]",
    );
    let out = dir.path().join("pinned");
    let s = run(&sc, "realtime", &out);
    let t = &s["timing"];
    for key in ["host_baseline_pre", "host_baseline"] {
        assert_eq!(probe_cpus(&t[key]), ["cpu0"], "{key}");
    }
    for p in ["driver", "plant", "ecu"] {
        assert_eq!(t[p]["cpu"], 0, "{p}");
        assert_eq!(t[p]["vs_host"]["probe"], "cpu0", "{p}");
    }

    let out = dir.path().join("lockstep");
    let s = run(&sc, "lockstep", &out);
    let t = &s["timing"];
    assert!(
        t["host_baseline_pre"].is_null() && t["host_baseline"].is_null(),
        "{t}"
    );
    for p in ["driver", "plant", "ecu"] {
        for q in [
            "wake_latency_us",
            "input_wait_us",
            "start_latency_us",
            "vs_host",
        ] {
            assert!(t[p][q].is_null(), "lockstep {p}.{q}: {}", t[p][q]);
        }
        assert!(t[p]["exec_us"]["p50"].is_number(), "lockstep {p} executes");
        assert_eq!(t[p]["timer_wakes"], 0);
    }
}

/// `sbw doctor` reports a short self-run: the host before and during it and each
/// participant's timer wake latency against its probe; bad numbers are refused.
#[test]
fn doctor_reports_a_self_run() {
    let o = Command::new(SBW)
        .args(["doctor", "--seconds", "0.2", "--self-run", "0.5"])
        .output()
        .expect("start sbw-test");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        text.contains("self-run: realtime lane change, 501 cycles"),
        "{text}"
    );
    for line in [
        "host before the run",
        "host during the run",
        "raised the host's p99",
    ] {
        assert!(text.contains(line), "no '{line}' in:\n{text}");
    }
    for p in ["driver", "plant", "ecu"] {
        assert!(
            text.lines()
                .any(|l| l.trim_start().starts_with(p) && l.contains("timer wake p50")),
            "no line for {p} in:\n{text}"
        );
    }
    for bad in [["--self-run=-1"], ["--self-run=NaN"], ["--seconds=1e300"]] {
        let o = Command::new(SBW).arg("doctor").args(bad).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.lines().count(), 1, "{bad:?}: {err}");
    }
}
