//! Reliability of real runs under faults of their own (issue 7): a participant killed or
//! stopped mid-run, the supervisor killed, two runs at once, a plant state that explodes.
//! Each test starts `sbw run` as a user would, finds the participant processes as children of
//! the `sbw` process, signals them by pid, and then checks what the run promised: exit status,
//! `summary.json`, whole CSV rows, a readable MCAP file, and nothing left behind (no process,
//! no iceoryx2 file of the run's prefix in /dev/shm or /tmp/iceoryx2).
//!
//! Time bounds are the issue's own (exit within 0.5 s of a participant's death, participants
//! gone within 1 s of the supervisor's), asserted with a [`MARGIN`] factor for this noisy
//! shared VM; every measured value is printed (`cargo test -- --nocapture` shows them).

mod common_rel;

use common_rel::*;
use std::path::Path;
use std::time::{Duration, Instant};

/// Factor on the time bounds: the VM stalls for up to ~13 ms at random and runs
/// several builds at once; a real regression (seconds, or never) still fails.
const MARGIN: f64 = 4.0;

/// Realtime runs of a debug build use a 2 ms period: an unoptimised plant step takes about
/// 1 ms, and these tests are about failures, not about timing.
const RT_PERIOD: &str = "timing.period_us=2000";

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

/// The run directory after an aborted run: whole rows, as many as the summary's cycles, one
/// per cycle without gaps, and a readable recording with one tick per row. Returns the rows.
fn check_run_dir_whole(out: &Path) -> usize {
    let s = summary(out);
    let (sh, srows) = whole_csv(&out.join("signals.csv"));
    let (th, trows) = whole_csv(&out.join("timing.csv"));
    let cycles = s["cycles"].as_u64().expect("summary cycles") as usize;
    assert_eq!(srows.len(), cycles, "signals.csv rows vs summary cycles");
    assert_eq!(trows.len(), cycles, "timing.csv rows vs summary cycles");
    let tcol = sh.iter().position(|h| h == "t").expect("t column");
    let ccol = th.iter().position(|h| h == "cycle").expect("cycle column");
    let period_s = s["period_us"].as_f64().unwrap_or(1000.0) * 1e-6;
    for (i, r) in trows.iter().enumerate() {
        assert_eq!(
            r[ccol],
            i.to_string(),
            "timing.csv row {i} is not cycle {i}"
        );
    }
    if let Some(last) = srows.last() {
        let t: f64 = last[tcol].parse().expect("t is a number");
        let want = (cycles - 1) as f64 * period_s;
        assert!((t - want).abs() < 1e-9, "last t = {t}, want {want}");
    }
    let (topics, finished) = mcap_topics(&out.join("recording.mcap"));
    assert!(
        finished,
        "recording.mcap has no summary section (not closed)"
    );
    assert_eq!(
        topics.get("/tick").copied().unwrap_or(0),
        cycles,
        "MCAP /tick messages vs cycles: {topics:?}"
    );
    cycles
}

/// SIGKILL of `role` in a `mode` run: exit 1 within 0.5 s naming it and the cycle, whole
/// files, nothing left.
fn kill_participant(role: &str, mode: &str) {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario_file(d.path(), "s.toml", 20.0, mode, "");
    let out = d.path().join("run");
    let extra: &[&str] = if mode == "realtime" {
        &["--set", RT_PERIOD]
    } else {
        &[]
    };
    let mut run = Run::start(&sc, mode, &out, extra);
    let parts = run.participants(Duration::from_secs(20));
    let rows_before = run.wait_rows(300, Duration::from_secs(60));
    let nodes = node_dirs_of(&parts.prefix);
    let victim = parts.pids[role];
    let t_kill = Instant::now();
    signal(victim, libc::SIGKILL);
    let fin = run.wait(Duration::from_secs(60));
    let exit_s = secs(fin.at - t_kill);
    eprintln!("[{mode}/{role}] sbw exited {exit_s:.3} s after SIGKILL of the {role} (pid {victim}), rows before: {rows_before}");
    assert_eq!(fin.status.code(), Some(1), "{}", fin.text());
    assert!(!fin.stderr.contains("panicked"), "{}", fin.text());
    let s = summary(&out);
    assert_eq!(s["result"], "aborted", "{s}");
    let reason = s["abort_reason"].as_str().unwrap_or_default().to_string();
    assert!(
        reason.contains(role),
        "abort_reason does not name the {role}: {reason}"
    );
    let k = cycle_in(&reason).unwrap_or_else(|| panic!("no cycle in: {reason}"));
    assert!(
        k as usize >= rows_before,
        "aborted in cycle {k} before the kill (row {rows_before})"
    );
    assert!(fin.stderr.contains(role), "{}", fin.text());
    let cycles = check_run_dir_whole(&out);
    eprintln!("[{mode}/{role}] abort: {reason}; {cycles} whole rows kept");
    assert!(
        exit_s <= 0.5 * MARGIN,
        "exit {exit_s:.3} s after the death (issue: 0.5 s, margin x{MARGIN})"
    );
    let all: Vec<i32> = parts.pids.values().copied().collect();
    let gone = wait_gone(&all, Instant::now(), Duration::from_secs(1));
    assert!(
        gone.iter().all(Option::is_some),
        "participants still running after sbw exited: {:?}",
        parts.pids
    );
    let left = leftovers(&parts.prefix, &nodes);
    assert!(left.is_empty(), "files of the run left behind: {left:?}");
}

#[test]
fn sigkill_of_plant_in_lockstep_aborts_naming_it_and_keeps_whole_files() {
    kill_participant("plant", "lockstep");
}

#[test]
fn sigkill_of_ecu_in_lockstep_aborts_naming_it_and_keeps_whole_files() {
    kill_participant("ecu", "lockstep");
}

#[test]
fn sigkill_of_driver_in_lockstep_aborts_naming_it_and_keeps_whole_files() {
    kill_participant("driver", "lockstep");
}

#[test]
fn sigkill_of_plant_in_realtime_aborts_naming_it_and_keeps_whole_files() {
    kill_participant("plant", "realtime");
}

#[test]
fn sigkill_of_ecu_in_realtime_aborts_naming_it_and_keeps_whole_files() {
    kill_participant("ecu", "realtime");
}

#[test]
fn sigkill_of_driver_in_realtime_aborts_naming_it_and_keeps_whole_files() {
    kill_participant("driver", "realtime");
}

/// SIGKILL of the supervisor: the participants notice (parent-death signal, liveness check)
/// and leave within 1 s; the next run starts cleanly and removes what the dead run left in
/// /dev/shm and /tmp/iceoryx2, without touching a run that is still alive.
#[test]
fn sigkill_of_sbw_ends_every_participant_within_1s_and_the_next_run_cleans_up() {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario_file(d.path(), "s.toml", 20.0, "lockstep", "");
    let out = d.path().join("killed");
    let mut run = Run::start(&sc, "lockstep", &out, &[]);
    let parts = run.participants(Duration::from_secs(20));
    run.wait_rows(300, Duration::from_secs(60));
    let nodes = node_dirs_of(&parts.prefix);
    let t_kill = Instant::now();
    signal(run.pid, libc::SIGKILL);
    let fin = run.wait(Duration::from_secs(10));
    assert_eq!(fin.status.code(), None, "sbw was killed by a signal");
    let pids: Vec<i32> = parts.pids.values().copied().collect();
    let gone = wait_gone(&pids, t_kill, Duration::from_secs(10));
    for ((role, pid), g) in parts.pids.iter().zip(&gone) {
        let g =
            g.unwrap_or_else(|| panic!("the {role} (pid {pid}) still runs 10 s after sbw died"));
        eprintln!(
            "[sbw killed] {role} (pid {pid}) gone after {:.3} s",
            secs(g)
        );
        assert!(
            secs(g) <= 1.0 * MARGIN,
            "{role} took {:.3} s (issue: 1 s)",
            secs(g)
        );
    }
    // A run that is alive while the next one starts: its files must survive the clean-up.
    let sc_live = scenario_file(d.path(), "live.toml", 3.0, "lockstep", "");
    let live_out = d.path().join("live");
    let mut live = Run::start(&sc_live, "lockstep", &live_out, &[]);
    let live_parts = live.participants(Duration::from_secs(20));
    live.wait_rows(50, Duration::from_secs(60));
    // The next run.
    let sc_next = scenario_file(d.path(), "next.toml", 0.3, "lockstep", "");
    let next_out = d.path().join("next");
    let mut next = Run::start(&sc_next, "lockstep", &next_out, &[]);
    let f = next.wait(Duration::from_secs(120));
    assert_eq!(f.status.code(), Some(0), "the next run: {}", f.text());
    assert_eq!(summary(&next_out)["result"], "ok");
    let left = leftovers(&parts.prefix, &nodes);
    let fl = live.wait(Duration::from_secs(300));
    assert_eq!(
        fl.status.code(),
        Some(0),
        "the live run was disturbed: {}",
        fl.text()
    );
    assert_eq!(whole_csv(&live_out.join("signals.csv")).1.len(), 3001);
    assert!(leftovers(&live_parts.prefix, &[]).is_empty());
    assert!(
        left.is_empty(),
        "files of the killed run (prefix {}) still there after the next run: {left:?}",
        parts.prefix
    );
}

/// SIGSTOP of `role`: the supervisor sees the missing outputs as a deadline failure, then
/// applies the scenario's policy (abort, the default), and the stopped process is removed.
fn stop_participant(role: &str, mode: &str) {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario_file(d.path(), "s.toml", 20.0, mode, "");
    let out = d.path().join("run");
    // A 0.2 s hang timeout: a debug build's slowest honest cycle is a few ms.
    let mut extra = vec!["--set", "timing.cycle_timeout_s=0.2"];
    if mode == "realtime" {
        extra.extend(["--set", RT_PERIOD]);
    }
    let mut run = Run::start(&sc, mode, &out, &extra);
    let parts = run.participants(Duration::from_secs(20));
    let rows_before = run.wait_rows(300, Duration::from_secs(60));
    let nodes = node_dirs_of(&parts.prefix);
    let victim = parts.pids[role];
    let t_stop = Instant::now();
    signal(victim, libc::SIGSTOP);
    let fin = run.wait(Duration::from_secs(60));
    let exit_s = secs(fin.at - t_stop);
    eprintln!("[{mode}/{role} stopped] sbw exited after {exit_s:.3} s");
    assert_eq!(fin.status.code(), Some(1), "{}", fin.text());
    let s = summary(&out);
    assert_eq!(s["result"], "aborted", "{s}");
    let reason = s["abort_reason"].as_str().unwrap_or_default().to_string();
    eprintln!("[{mode}/{role} stopped] abort: {reason}");
    assert!(
        reason.contains(role),
        "abort_reason does not name the {role}: {reason}"
    );
    let k = cycle_in(&reason).unwrap_or_else(|| panic!("no cycle in: {reason}"));
    assert!(
        k as usize >= rows_before,
        "aborted in cycle {k} before the stop (row {rows_before})"
    );
    let cycles = check_run_dir_whole(&out);
    if mode == "realtime" {
        // Every cycle from the first miss on is flagged as a miss of the stopped participant,
        // and the policy acted within the hang timeout (plus the supervisor's liveness
        // check interval) of the first miss.
        let (th, trows) = whole_csv(&out.join("timing.csv"));
        let mcol = th
            .iter()
            .position(|h| *h == format!("{role}_deadline_miss"))
            .expect("deadline miss column");
        let first = (rows_before..trows.len())
            .find(|r| trows[*r][mcol] != "0")
            .unwrap_or_else(|| {
                panic!("no deadline miss of the {role} recorded after row {rows_before}")
            });
        for (r, row) in trows.iter().enumerate().skip(first) {
            assert_ne!(row[mcol], "0", "cycle {r} after the hang is not flagged");
        }
        // "Within a few cycles": the rows on disk lag the bus by a few cycles, and the VM
        // stalls for up to ~7 cycles of 2 ms.
        assert!(
            first - rows_before <= 50,
            "first miss in cycle {first}, {} cycles after the stop (row {rows_before})",
            first - rows_before
        );
        // Realtime hang detection is `timing.hang_timeout_ms` (50 ms) of wall time without any
        // record: 25 cycles of 2 ms, plus the VM's stalls (up to ~7 cycles), plus the rows on
        // disk lagging the bus. It was `cycle_timeout_s` (here 0.2 s, 2 s by default) before.
        let allowed = 25 + 25;
        eprintln!("[{mode}/{role} stopped] first miss in cycle {first}, abort in cycle {k} ({cycles} rows)");
        assert!(
            k as usize - first <= allowed,
            "abort {k} long after the first miss {first} (allowed {allowed} cycles)"
        );
        assert!(
            reason.contains("0.05 s, hung"),
            "the reason names the hang timeout: {reason}"
        );
    }
    let pids: Vec<i32> = parts.pids.values().copied().collect();
    let gone = wait_gone(&pids, Instant::now(), Duration::from_secs(1));
    assert!(
        gone.iter().all(Option::is_some),
        "participants still running: {:?}",
        parts.pids
    );
    let left = leftovers(&parts.prefix, &nodes);
    assert!(left.is_empty(), "files of the run left behind: {left:?}");
}

#[test]
fn sigstop_of_ecu_in_lockstep_is_a_hang_that_aborts_naming_it() {
    stop_participant("ecu", "lockstep");
}

#[test]
fn sigstop_of_plant_in_realtime_is_a_deadline_failure_that_aborts_naming_it() {
    stop_participant("plant", "realtime");
}

#[test]
fn sigstop_of_driver_in_realtime_is_a_deadline_failure_that_aborts_naming_it() {
    stop_participant("driver", "realtime");
}

#[test]
fn sigstop_of_ecu_in_realtime_is_a_deadline_failure_that_aborts_naming_it() {
    stop_participant("ecu", "realtime");
}

/// Two lockstep runs at once, each with its own prefix, write the same signals as one run
/// alone (bit for bit), and the iceoryx2 files of a run are not writable by other users.
#[test]
fn two_runs_at_once_give_the_same_signals_as_alone_and_are_not_writable_by_others() {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario_file(d.path(), "s.toml", 2.0, "lockstep", "");
    let alone = d.path().join("alone");
    let mut a = Run::start(&sc, "lockstep", &alone, &[]);
    let fa = a.wait(Duration::from_secs(300));
    assert_eq!(fa.status.code(), Some(0), "{}", fa.text());

    let (ob, oc) = (d.path().join("b"), d.path().join("c"));
    let mut b = Run::start(&sc, "lockstep", &ob, &[]);
    let mut c = Run::start(&sc, "lockstep", &oc, &[]);
    let pb = b.participants(Duration::from_secs(20));
    let pc = c.participants(Duration::from_secs(20));
    assert_ne!(pb.prefix, pc.prefix, "two runs share an iceoryx2 prefix");
    b.wait_rows(20, Duration::from_secs(60));
    let modes = modes_of(&pb.prefix);
    let intruder = intrude_as_nobody(&pb.prefix, &sc);
    let fb = b.wait(Duration::from_secs(300));
    let fc = c.wait(Duration::from_secs(300));
    assert_eq!(fb.status.code(), Some(0), "{}", fb.text());
    assert_eq!(fc.status.code(), Some(0), "{}", fc.text());
    let sa = std::fs::read(alone.join("signals.csv")).unwrap();
    let sb = std::fs::read(ob.join("signals.csv")).unwrap();
    let scc = std::fs::read(oc.join("signals.csv")).unwrap();
    assert_eq!(whole_csv(&alone.join("signals.csv")).1.len(), 2001);
    assert!(sa == sb, "run b (concurrent) differs from the run alone");
    assert!(sa == scc, "run c (concurrent) differs from the run alone");
    match intruder {
        Some((status, err)) => {
            eprintln!(
                "[permissions] a plant started as user nobody on run b's prefix: {status:?}: {}",
                err.trim()
            );
            assert!(!status.success(), "another user joined run b");
        }
        None => eprintln!("note: not root; the other-user intrusion check was skipped"),
    }

    // Permissions of what iceoryx2 created for run b (the report in docs/reliability.md).
    assert!(
        modes.iter().any(|(p, _)| p.starts_with("/dev/shm")),
        "no shm file seen: {modes:?}"
    );
    let mut by_kind = std::collections::BTreeMap::new();
    for (p, m) in &modes {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        // Node directories are named by node id: show them as one kind.
        let shown = p.display().to_string();
        let shown = match shown.strip_prefix("/tmp/iceoryx2/nodes/") {
            Some(rest)
                if rest
                    .split('/')
                    .next()
                    .is_some_and(|d| d.chars().all(|c| c.is_ascii_digit())) =>
            {
                let tail = rest.split_once('/').map(|(_, t)| t.to_string());
                match tail {
                    Some(t) => format!("/tmp/iceoryx2/nodes/<node id>/{t}"),
                    None => "/tmp/iceoryx2/nodes/<node id>".to_string(),
                }
            }
            _ => shown,
        };
        let p = Path::new(&shown);
        let kind = if p.starts_with("/dev/shm") {
            format!("/dev/shm/*.{}", name.rsplit('.').next().unwrap_or(""))
        } else if name.contains('.') {
            format!(
                "{}/*.{}",
                p.parent().unwrap().display(),
                name.rsplit('.').next().unwrap()
            )
        } else {
            p.display().to_string()
        };
        by_kind
            .entry(kind)
            .or_insert_with(Vec::new)
            .push(*m & 0o7777);
        if name.ends_with(".global_mgmt") {
            // iceoryx2 creates its per-prefix node counter world-writable on purpose
            // (`enable_global_access`); it holds one AtomicU32 and no sample (see
            // docs/reliability.md, "What the file permissions protect").
            continue;
        }
        assert_eq!(
            m & 0o002,
            0,
            "{} is writable by others ({:o})",
            p.display(),
            m & 0o7777
        );
        assert_eq!(
            m & 0o020,
            0,
            "{} is writable by the group ({:o})",
            p.display(),
            m & 0o7777
        );
    }
    for (k, ms) in &by_kind {
        let mut ms = ms.clone();
        ms.sort_unstable();
        ms.dedup();
        let ms: Vec<String> = ms.iter().map(|m| format!("{m:04o}")).collect();
        eprintln!("[permissions] {k}: {}", ms.join(" "));
    }
}

/// An absurd but valid driver torque makes the plant state explode: the run aborts at that
/// cycle naming the state variable, every row up to it is kept, and lockstep and in-process
/// agree on the cycle and the bits.
#[test]
fn exploding_plant_aborts_at_that_cycle_naming_the_state_and_keeps_the_data() {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario_file(d.path(), "s.toml", 2.0, "lockstep", "");
    let set = ["--set", "driver.amplitude_nm=1e5"];
    let mut outs = Vec::new();
    for mode in ["lockstep", "inprocess"] {
        let out = d.path().join(mode);
        let mut run = Run::start(&sc, mode, &out, &set);
        let fin = run.wait(Duration::from_secs(120));
        assert_eq!(fin.status.code(), Some(1), "{mode}: {}", fin.text());
        assert!(!fin.stderr.contains("panicked"), "{}", fin.text());
        let s = summary(&out);
        assert_eq!(s["result"], "aborted");
        let reason = s["abort_reason"].as_str().unwrap_or_default().to_string();
        eprintln!("[explode/{mode}] {reason}");
        let named = plant::STATE_NAMES.iter().find(|n| reason.contains(*n));
        assert!(named.is_some(), "no state variable named in: {reason}");
        let k = cycle_in(&reason).expect("cycle in the reason") as usize;
        let (h, rows) = whole_csv(&out.join("signals.csv"));
        // The bad cycle itself is recorded (its frozen state), nothing after it.
        assert_eq!(rows.len(), k + 1, "rows kept vs abort cycle {k}");
        assert!(k > 10 && k < 2000, "exploded in cycle {k}");
        let tcol = h.iter().position(|c| c == "t").unwrap();
        let t: f64 = rows[k][tcol].parse().unwrap();
        assert!((t - k as f64 * 1e-3).abs() < 1e-9);
        for r in &rows[..k] {
            for v in r {
                let x: f64 = v.parse().unwrap_or(0.0);
                assert!(
                    x.is_finite(),
                    "non-finite value before the abort cycle: {r:?}"
                );
            }
        }
        outs.push((reason, std::fs::read(out.join("signals.csv")).unwrap()));
    }
    assert_eq!(
        outs[0].0, outs[1].0,
        "lockstep and in-process abort differently"
    );
    assert!(
        outs[0].1 == outs[1].1,
        "lockstep and in-process signals differ"
    );
}

/// Starts a plant as user `nobody` on `prefix` (a second plant publishing into another
/// user's run) and returns how it ended; None when this process cannot switch users.
fn intrude_as_nobody(prefix: &str, scenario: &Path) -> Option<(std::process::ExitStatus, String)> {
    use std::os::unix::process::CommandExt;
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return None;
    }
    // The scenario must be readable by nobody, so that the attempt gets as far as iceoryx2.
    let copy = std::env::temp_dir().join(format!("{prefix}intruder.toml"));
    std::fs::copy(scenario, &copy).ok()?;
    let _ = std::fs::set_permissions(&copy, std::os::unix::fs::PermissionsExt::from_mode(0o644));
    let out = std::process::Command::new(SBW)
        .args(["plant", "--prefix", prefix, "--scenario"])
        .arg(&copy)
        .args(["--mode", "lockstep", "--hang-timeout-ms", "2000"])
        .uid(65534)
        .gid(65534)
        .stdin(std::process::Stdio::null())
        .output()
        .ok();
    let _ = std::fs::remove_file(&copy);
    let out = out?;
    Some((
        out.status,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    ))
}
