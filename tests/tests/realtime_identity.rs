//! Realtime is the lockstep computation paced to the wall clock, at the real 1 kHz: every
//! cycle before the first one in which some participant had to use an older input, or did not
//! run at all (a participant stalled past a whole cycle skips it, counted, never merged), is
//! bit-identical to lockstep. A late but present input changes no bit; only the row the
//! recorder wrote for a cycle whose records came late may differ (it records what was on the
//! bus at the deadline), so those rows are left out of the comparison, and counted.
//!
//! Alone in its test binary: cargo runs test binaries one after another, so no other realtime
//! test shares the two CPUs with it.

use std::path::{Path, PathBuf};
use tests::{compare_bits, Csv};

const SBW: &str = env!("CARGO_BIN_EXE_sbw-test");

/// Fewest cycles that must be compared in the best of the attempts. Measured on the project's
/// 2-vCPU VM with this debug build at 1 ms (16 Dec 2026, host under load): the first cycle with
/// a missing input came at cycle 985 of 2001; on a quiet host most 2 s runs have none. A
/// failure here means realtime did not keep the lockstep data flow for even 0.1 s, three times.
const MIN_COMPARED: usize = 100;
const ATTEMPTS: usize = 3;

fn scenario(dir: &Path) -> PathBuf {
    tests::lane_change_scenario(dir, "t-rt-identity", 2.0, 11, "host_baseline_pre_s = 0.0")
}

fn run(sc: &Path, mode: &str, out: &Path) {
    let _ = tests::run_summary(SBW, sc, Some(mode), out);
}

/// Per cycle of timing.csv: (some participant missed its deadline, some used an older input
/// or did not run: no record of its own, which the supervisor fills with zeros and a miss).
fn flags(timing: &Csv) -> Vec<(bool, bool)> {
    let cols = |suffix: &str| -> Vec<usize> {
        timing
            .header
            .iter()
            .enumerate()
            .filter(|(_, h)| h.ends_with(suffix))
            .map(|(i, _)| i)
            .collect()
    };
    let (miss, missing, exec) = (
        cols("_deadline_miss"),
        cols("_input_missing"),
        cols("_exec_us"),
    );
    assert!(!miss.is_empty() && miss.len() == missing.len() && miss.len() == exec.len());
    (0..timing.rows.len())
        .map(|r| {
            let set = |c: usize| timing.f64(r, c) != 0.0;
            let late = miss.iter().any(|c| set(*c));
            let older = missing.iter().any(|c| set(*c));
            let skipped = miss.iter().zip(&exec).any(|(m, e)| set(*m) && !set(*e));
            (late, older || skipped)
        })
        .collect()
}

#[test]
fn realtime_equals_lockstep_at_1khz_up_to_the_first_missing_input() {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario(d.path());
    let ls = d.path().join("ls");
    run(&sc, "lockstep", &ls);
    let reference = Csv::read(&ls.join("signals.csv")).unwrap();
    let mut best = 0;
    for attempt in 0..ATTEMPTS {
        let rt = d.path().join(format!("rt{attempt}"));
        run(&sc, "realtime", &rt);
        let got = Csv::read(&rt.join("signals.csv")).unwrap();
        assert_eq!(got.rows.len(), reference.rows.len(), "every cycle recorded");
        let f = flags(&Csv::read(&rt.join("timing.csv")).unwrap());
        let first_missing = f.iter().position(|x| x.1).unwrap_or(f.len());
        // Compare each cycle before the first missing input (or skipped cycle) whose records
        // all came in time.
        let mut compared = 0;
        let mut late_rows = 0;
        for (k, (late, _)) in f.iter().enumerate().take(first_missing) {
            if *late {
                late_rows += 1;
                continue;
            }
            let one = |c: &Csv| Csv {
                header: c.header.clone(),
                rows: vec![c.rows[k].clone()],
            };
            compare_bits(&one(&got), &one(&reference), None)
                .unwrap_or_else(|e| panic!("attempt {attempt}, cycle {k}: {e}"));
            compared += 1;
        }
        eprintln!(
            "attempt {attempt}: {compared} cycles bit-identical, {late_rows} late rows left out, first missing input or skipped cycle: {first_missing}"
        );
        best = best.max(compared);
        if best >= MIN_COMPARED {
            return;
        }
    }
    panic!("at most {best} cycles could be compared in {ATTEMPTS} attempts (need {MIN_COMPARED})");
}
