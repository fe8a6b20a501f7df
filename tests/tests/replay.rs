//! `sbw replay RUN_DIR` through the front door: a recorded lane change replayed with the same
//! ECU is bit-identical (exit 0), with a changed parameter it diverges (exit 1, naming the
//! first divergent cycle and field, the cycle where the closed-loop run with that parameter
//! first differs too), bad input is one sentence and exit 2, and an ECU of another program
//! (sbw's own ECU as a `--participant-command`, the Python ECU) is replayed over iceoryx2.
//!
//! Every run and every external replay gets its own iceoryx2 prefix from the supervisor
//! (`sbw<pid>_<n>_<time>_`), so these tests run in parallel with each other and with others.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tests::Csv;

const SBW: &str = env!("CARGO_BIN_EXE_sbw-test");

/// A lane change (the bundled one's driver and ECU, k_a = 0.003, no criteria), `duration_s`
/// long, with `participants` appended.
fn scenario(dir: &Path, duration_s: f64, ecu_mode: &str, participants: &str) -> PathBuf {
    let text = format!(
        r#"name = "t-replay"
duration_s = {duration_s}
seed = 3

[timing]
mode = "lockstep"
period_us = 1000
connect_timeout_s = 20

[vehicle]
params = "laden"
speed_kmh = 100.0
mu = 0.9

[ecu]
mode = "{ecu_mode}"

[ecu.reference]
aligning_torque_scale = 0.003

[driver]
kind = "torque-lane-change"
amplitude_nm = 0.9
period_s = 3.0
start_s = 0.2

{participants}
"#
    );
    let p = dir.join("scenario.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn sbw(args: &[&str]) -> Output {
    Command::new(SBW)
        .args(args)
        .env("SBW_PYTHON", tests::python::python())
        .output()
        .expect("start sbw-test")
}

fn record(sc: &Path, out: &Path, mode: &str, set: &[&str]) {
    let mut args = vec![
        "run",
        sc.to_str().unwrap(),
        "--mode",
        mode,
        "-q",
        "--no-plots",
    ];
    args.extend(["--out", out.to_str().unwrap()]);
    for s in set {
        args.extend(["--set", s]);
    }
    let o = sbw(&args);
    assert!(o.status.success(), "sbw run: {}", show(&o));
}

fn show(o: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}--- stderr\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn replay(run: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["replay", run.to_str().unwrap()];
    args.extend(extra);
    sbw(&args)
}

/// The first row in which any ECU command column of two signal files differs.
fn first_command_difference(a: &Csv, b: &Csv) -> Option<usize> {
    let cols = [
        "v_s",
        "v_w",
        "yaw_rate_ref",
        "steer_wheel_angle_ref",
        "road_wheel_angle_ref",
        "afs_correction",
        "ecu_state",
    ];
    (0..a.rows.len().min(b.rows.len())).find(|&r| {
        cols.iter().any(|c| {
            let (i, j) = (a.col(c).unwrap(), b.col(c).unwrap());
            a.f64(r, i).to_bits() != b.f64(r, j).to_bits()
        })
    })
}

#[test]
fn a_lockstep_lane_change_replays_bit_identical_and_a_changed_parameter_diverges_where_the_closed_loop_does(
) {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario(dir.path(), 2.0, "sbw-afs", "");
    let run = dir.path().join("run");
    record(&sc, &run, "lockstep", &[]);

    let same = replay(&run, &[]);
    assert_eq!(same.status.code(), Some(0), "{}", show(&same));
    let out = String::from_utf8_lossy(&same.stdout);
    assert!(out.contains("2001 cycles"), "{out}");
    assert!(out.contains("bit-identical"), "{out}");

    let changed = "ecu.reference.aligning_torque_scale=0.006";
    let diverged = replay(&run, &["--set", changed]);
    assert_eq!(diverged.status.code(), Some(1), "{}", show(&diverged));
    let out = String::from_utf8_lossy(&diverged.stdout).into_owned();
    let line = out
        .lines()
        .find(|l| l.starts_with("diverged: first divergent cycle "))
        .unwrap_or_else(|| panic!("no divergence line in\n{out}"));
    let cycle: usize = line["diverged: first divergent cycle ".len()..]
        .split_whitespace()
        .next()
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no cycle in {line}"));
    assert!(line.contains(", field "), "{line}");
    // Open loop and closed loop see the same inputs up to the first command that differs: the
    // in-process run with the changed parameter first differs from the recorded one there.
    let other = dir.path().join("changed");
    record(&sc, &other, "inprocess", &[changed]);
    let (a, b) = (
        Csv::read(&run.join("signals.csv")).unwrap(),
        Csv::read(&other.join("signals.csv")).unwrap(),
    );
    assert_eq!(first_command_difference(&a, &b), Some(cycle), "{line}");

    // A tolerance wider than the difference accepts it (the integer fields did not change).
    let wide = replay(&run, &["--set", changed, "--tolerance", "1000"]);
    assert_eq!(wide.status.code(), Some(0), "{}", show(&wide));

    // sbw's own ECU as a program of another kind: over iceoryx2, one cycle at a time.
    let ext = replay(
        &run,
        &[
            "--participant-command",
            "{sbw} ecu --prefix {prefix} --scenario {scenario} --name {name}",
        ],
    );
    assert_eq!(ext.status.code(), Some(0), "{}", show(&ext));
    assert!(String::from_utf8_lossy(&ext.stdout).contains("bit-identical"));
}

#[test]
fn an_in_process_recording_replays_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario(dir.path(), 1.0, "sbw-afs", "");
    let run = dir.path().join("run");
    record(&sc, &run, "inprocess", &[]);
    let o = replay(&run, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", show(&o));
}

/// One sentence on stderr, nothing that looks like a panic, exit status 2.
fn assert_bad_input(o: &Output, says: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{}", show(o));
    assert!(err.contains(says), "stderr lacks {says:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
}

#[test]
fn bad_input_is_one_sentence_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario(dir.path(), 0.2, "sbw-afs", "");
    let run = dir.path().join("run");
    record(&sc, &run, "inprocess", &[]);
    let scenario_text = std::fs::read_to_string(run.join("scenario.toml")).unwrap();
    let mcap = std::fs::read(run.join("recording.mcap")).unwrap();
    let make = |name: &str, recording: Option<&[u8]>, scenario: &str| {
        let d = dir.path().join(name);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("scenario.toml"), scenario).unwrap();
        if let Some(r) = recording {
            std::fs::write(d.join("recording.mcap"), r).unwrap();
        }
        d
    };

    assert_bad_input(
        &replay(&dir.path().join("no-such-run"), &[]),
        "no such run directory",
    );
    let none = make("no-recording", None, &scenario_text);
    assert_bad_input(&replay(&none, &[]), "no recording.mcap");
    let garbage = make("garbage", Some(b"this is not an mcap file"), &scenario_text);
    assert_bad_input(&replay(&garbage, &[]), "not an MCAP file");
    let cut = make("cut", Some(&mcap[..mcap.len() / 2]), &scenario_text);
    assert_bad_input(&replay(&cut, &[]), "cut short");
    assert_bad_input(
        &replay(&run, &["--set", "ecu.no_such_key=1"]),
        "no_such_key",
    );
    assert_bad_input(&replay(&run, &["--tolerance", "-1"]), "--tolerance");
    assert_bad_input(
        &replay(&run, &["--participant-command", "/no/such/program --x"]),
        "participant-command",
    );
    let redundant = std::fs::read_to_string(
        tests::python::workspace_root().join("scenarios/redundant-lane-change.toml"),
    )
    .unwrap();
    let red = make("redundant", Some(&mcap), &redundant);
    assert_bad_input(&replay(&red, &[]), "redundant system");
}

/// The Python ECU of examples/python-ecu, as `scenarios/python-ecu.toml` starts it.
fn python_ecu_command() -> String {
    let ecu = tests::python::python_ecu_dir().join("ecu.py");
    format!(
        "{{python}} {} --prefix {{prefix}} --name {{name}} --code {{code}} --scenario {{scenario}} --mode {{mode}}",
        ecu.display()
    )
}

#[test]
fn a_run_recorded_with_the_python_ecu_replays_bit_identical_with_the_python_ecu() {
    let dir = tempfile::tempdir().unwrap();
    let words: Vec<String> = python_ecu_command()
        .split_whitespace()
        .map(|w| format!("{w:?}"))
        .collect();
    let table = format!("[participants.ecu]\ncommand = [{}]\n", words.join(", "));
    let sc = scenario(dir.path(), 0.5, "sbw", &table);
    let run = dir.path().join("run");
    record(&sc, &run, "lockstep", &[]);
    let cmd = python_ecu_command();
    let o = replay(&run, &["--participant-command", &cmd]);
    assert_eq!(o.status.code(), Some(0), "{}", show(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("501 cycles"));
    // sbw's own ECU is another law (the paper's controllers, not a fixed ratio): it diverges.
    let builtin = replay(&run, &[]);
    assert_eq!(builtin.status.code(), Some(1), "{}", show(&builtin));
}

/// A realtime recording has LZ4-compressed chunks; a run without a late cycle replays
/// bit-identical (with late cycles the ECU may have answered an older frame than the one
/// recorded, so only the reading is checked then).
#[test]
fn a_realtime_recording_with_lz4_chunks_is_read_and_replays_bit_identical_without_late_cycles() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario(dir.path(), 1.0, "sbw-afs", "");
    let run = dir.path().join("run");
    record(&sc, &run, "realtime", &[]);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let o = replay(&run, &[]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("1001 cycles"), "{}", show(&o));
    if summary["late_cycles"].as_u64() == Some(0) {
        assert_eq!(o.status.code(), Some(0), "{}", show(&o));
    } else {
        assert!(matches!(o.status.code(), Some(0 | 1)), "{}", show(&o));
    }
}

/// Lost, late, repeated, corrupted and babbled sensor frames: the ECU is replayed with exactly
/// the frames it got (none in a lost cycle, a failing checksum where one was corrupted), in
/// process and in lockstep.
#[test]
fn communication_faults_on_the_sensor_frames_replay_bit_identical() {
    let faults = r#"
[[faults]]
kind = "message-loss"
target = "sensors"
start_s = 0.3
duration_s = 0.02

[[faults]]
kind = "checksum-corruption"
target = "sensors"
start_s = 0.4
duration_s = 0.01

[[faults]]
kind = "message-delay"
target = "sensors"
start_s = 0.5
duration_s = 0.03
cycles = 3

[[faults]]
kind = "babbling"
target = "sensors"
start_s = 0.6
duration_s = 0.01
copies = 2
"#;
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario(dir.path(), 0.8, "sbw-afs", faults);
    for mode in ["inprocess", "lockstep"] {
        let run = dir.path().join(mode);
        record(&sc, &run, mode, &[]);
        let signals = Csv::read(&run.join("signals.csv")).unwrap();
        let cycle = signals.col("sensors_cycle").unwrap();
        // The faults acted: some cycle got no new frame or an older one.
        assert!(
            (0..signals.rows.len()).any(|r| signals.f64(r, cycle) != r as f64),
            "{mode}: every frame of its own cycle"
        );
        let o = replay(&run, &[]);
        assert_eq!(o.status.code(), Some(0), "{mode}: {}", show(&o));
    }
}
