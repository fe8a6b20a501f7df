//! The open topology through the `sbw` front door: a Python ECU (another program, iceoryx2's
//! own API only) replaces the built-in one, two ECU processes run at once, a participant the
//! user starts (attach mode) joins a run, and bad participant tables or commands are refused
//! with one sentence.
//!
//! Each run gets its own iceoryx2 prefix from the supervisor, so these tests run in parallel
//! with each other and with a user's runs.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};
use tests::{compare_bits, Csv};

const SBW: &str = env!("CARGO_BIN_EXE_sbw-test");

/// The lane change of the bundled scenarios (driver torque, 100 km/h, laden), `duration_s`
/// long, with `participants` appended.
fn scenario(dir: &Path, duration_s: f64, ecu_mode: &str, participants: &str) -> PathBuf {
    let text = format!(
        r#"name = "t-participants"
duration_s = {duration_s}
seed = 1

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

fn run(scenario: &Path, out: &Path, mode: &str) -> Output {
    Command::new(SBW)
        .args(["run", scenario.to_str().unwrap(), "--mode", mode, "--out"])
        .arg(out)
        .args(["-q", "--no-plots"])
        .env("SBW_PYTHON", tests::python::python())
        .output()
        .expect("start sbw-test")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The Python ECU's command line, as `scenarios/python-ecu.toml` has it.
fn python_ecu() -> String {
    let ecu = tests::python::python_ecu_dir().join("ecu.py");
    format!(
        r#"[participants.ecu]
command = ["{{python}}", "{}", "--prefix", "{{prefix}}", "--name", "{{name}}", "--code", "{{code}}",
           "--scenario", "{{scenario}}", "--mode", "{{mode}}", "--offset-us", "{{offset_us}}"]
"#,
        ecu.display()
    )
}

/// The Python ECU in lockstep, twice: the same bits both times, and the road wheel follows the
/// steering wheel at the paper's fixed ratio 17.4 (the law the ECU implements, checked on the
/// plant's true angles). Tolerance: 2.5 mrad, an eighth of the 20 mrad the road wheel reaches
/// here; measured 1.0 mrad max, 0.5 mrad rms on the 5 s bundled lane change (0.7 s here).
#[test]
fn python_ecu_runs_in_lockstep_twice_with_the_same_bits_and_keeps_the_ratio() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario(dir.path(), 0.7, "sbw", &python_ecu());
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    for out in [&a, &b] {
        let o = run(&sc, out, "lockstep");
        assert!(
            o.status.success(),
            "status {:?}\n{}{}",
            o.status,
            text(&o.stdout),
            text(&o.stderr)
        );
    }
    let (ca, cb) = (
        Csv::read(&a.join("signals.csv")).unwrap(),
        Csv::read(&b.join("signals.csv")).unwrap(),
    );
    assert_eq!(ca.rows.len(), 701);
    compare_bits(&ca, &cb, None).unwrap();
    let (swa, rwa, rref, state) = (
        ca.col("steer_wheel_angle").unwrap(),
        ca.col("road_wheel_angle").unwrap(),
        ca.col("road_wheel_angle_ref").unwrap(),
        ca.col("ecu_state").unwrap(),
    );
    let mut worst = 0.0f64;
    let mut peak = 0.0f64;
    for r in 0..ca.rows.len() {
        let ratio_angle = ca.f64(r, swa) / 17.4;
        // The command is exactly the ratio law of the measured angle, which is the true one
        // here (no sensor noise in this parameter set).
        assert!((ca.f64(r, rref) - ratio_angle).abs() < 1e-9, "row {r}");
        worst = worst.max((ca.f64(r, rwa) - ratio_angle).abs());
        peak = peak.max(ca.f64(r, rwa).abs());
        if r > 2 {
            assert_eq!(ca.f64(r, state), 1.0, "row {r}: ECU not in Normal");
        }
    }
    assert!(peak > 0.005, "the wheels hardly moved: {peak} rad");
    assert!(worst < 2.5e-3, "road wheel off the ratio by {worst} rad");
    // The summary names the participant, how it started and its timing.
    let s = summary(&a);
    let ecu = s["participants"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "ecu")
        .unwrap()
        .clone();
    assert_eq!(ecu["start"], "command");
    let argv: Vec<&str> = ecu["command"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(argv[1].ends_with("ecu.py"), "{argv:?}");
    assert!(argv.contains(&"--prefix"), "{argv:?}");
    assert!(s["timing"]["ecu"]["exec_us"]["p50"].as_f64().unwrap() > 0.0);
}

/// Two built-in ECU processes: `ecu` commands, `ecu_b` shadows. Same inputs and code, so the
/// shadow's recorded commands equal the applied ones bit for bit; both have timing columns and
/// summary keys.
#[test]
fn a_shadow_ecu_process_computes_the_same_commands_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario(
        dir.path(),
        0.6,
        "sbw-afs",
        "[participants.ecu_b]\nrole = \"ecu\"\n",
    );
    for mode in ["lockstep", "inprocess"] {
        let out = dir.path().join(mode);
        let o = run(&sc, &out, mode);
        assert!(o.status.success(), "{mode}: {}", text(&o.stderr));
        let c = Csv::read(&out.join("signals.csv")).unwrap();
        let mut compared = 0;
        for col in [
            "v_s",
            "v_w",
            "road_wheel_angle_ref",
            "steer_wheel_angle_ref",
            "yaw_rate_ref",
            "afs_correction",
            "ecu_state",
            "actuators_cycle",
        ] {
            let (a, b) = (c.col(col).unwrap(), c.col(&format!("ecu_b_{col}")).unwrap());
            for r in 0..c.rows.len() {
                assert_eq!(
                    c.f64(r, a).to_bits(),
                    c.f64(r, b).to_bits(),
                    "{mode}: {col} row {r}"
                );
                compared += 1;
            }
        }
        assert_eq!(compared, 8 * 601);
        // The shadow did compute (its AFS acts in the manoeuvre).
        let afs = c.col("ecu_b_afs_correction").unwrap();
        assert!((0..c.rows.len()).any(|r| c.f64(r, afs) != 0.0));
        let t = Csv::read(&out.join("timing.csv")).unwrap();
        for p in ["driver", "plant", "ecu", "ecu_b"] {
            assert!(t.col(&format!("{p}_exec_us")).is_some(), "{mode}: {p}");
        }
        let s = summary(&out);
        assert!(s["timing"]["ecu_b"].is_object(), "{mode}");
        assert_eq!(s["participants"].as_array().unwrap().len(), 4);
    }
    // The lockstep processes and the in-process nodes agree too.
    let (l, i) = (
        Csv::read(&dir.path().join("lockstep/signals.csv")).unwrap(),
        Csv::read(&dir.path().join("inprocess/signals.csv")).unwrap(),
    );
    compare_bits(&l, &i, None).unwrap();
}

/// Attach mode: sbw prints how to start the participant and waits; started with the printed
/// command, the run completes. Not started, the run stops after `connect_timeout_s` with exit
/// 1 and one sentence naming it.
#[test]
fn an_attached_participant_joins_with_the_printed_command_or_is_named_when_it_never_comes() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario(
        dir.path(),
        0.3,
        "sbw-afs",
        "[participants.ecu]\nattach = true\n",
    );
    let out = dir.path().join("attached");
    let mut sup = Command::new(SBW)
        .args(["run", sc.to_str().unwrap(), "--out"])
        .arg(&out)
        .args(["-q", "--no-plots"])
        .stderr(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(sup.stderr.take().unwrap()).lines();
    let mut printed = None;
    let t0 = Instant::now();
    for line in lines.by_ref() {
        let line = line.unwrap();
        if let Some(cmd) = line.trim().strip_prefix("built in:") {
            printed = Some(cmd.trim().to_string());
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "nothing printed");
    }
    let printed = printed.expect("sbw printed the command of the attached participant");
    let argv: Vec<&str> = printed.split_whitespace().collect();
    assert!(
        argv.contains(&"--prefix") && argv.contains(&"ecu"),
        "{printed}"
    );
    let mut ecu = Command::new(argv[0])
        .args(&argv[1..])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let status = sup.wait().unwrap();
    let _ = ecu.wait();
    assert!(status.success(), "attached run: {status:?}");
    assert_eq!(Csv::read(&out.join("signals.csv")).unwrap().rows.len(), 301);
    assert_eq!(summary(&out)["participants"][2]["start"], "attach");

    // Nobody starts it.
    let sc = scenario(
        dir.path(),
        0.3,
        "sbw-afs",
        "[participants.ecu]\nattach = true\n",
    );
    let text_sc = std::fs::read_to_string(&sc)
        .unwrap()
        .replace("connect_timeout_s = 20", "connect_timeout_s = 1");
    std::fs::write(&sc, text_sc).unwrap();
    let o = run(&sc, &dir.path().join("never"), "lockstep");
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    let s = summary(&dir.path().join("never"));
    assert_eq!(
        s["abort_reason"].as_str().unwrap(),
        "ecu did not connect within 1 s"
    );
}

/// Bad tables exit 2 with one sentence naming file, key and reason; a command that exits
/// early aborts the run with exit 1 naming the participant.
#[test]
fn bad_participant_tables_are_refused_and_an_early_exit_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "[participants.pilot]\nrole = \"pilot\"\nattach = true\n",
            "participants.pilot.role: unknown role `pilot`",
        ),
        (
            "[participants.plant]\nsubscribes = [\"driver\", \"ecu_c/actuators\"]\n",
            "participants.plant.subscribes: topic `ecu_c/actuators` has no publisher",
        ),
        (
            "[participants.ecu_b]\nrole = \"ecu\"\npublishes = [\"actuators\"]\n",
            "participants.ecu_b.publishes: topic `actuators` is already published by `ecu`",
        ),
        (
            "[participants.ecu]\ncommand = [\"/no/such/ecu-program\"]\n",
            "participants.ecu.command: program `/no/such/ecu-program` not found",
        ),
    ];
    for (table, expected) in cases {
        let sc = scenario(dir.path(), 0.1, "sbw-afs", table);
        for args in [vec!["check"], vec!["run"]] {
            let mut cmd = Command::new(SBW);
            cmd.args(&args)
                .arg(&sc)
                .args(["--out"])
                .arg(dir.path().join("x"));
            if args[0] == "check" {
                cmd = Command::new(SBW);
                cmd.arg("check").arg(&sc);
            }
            let o = cmd.output().unwrap();
            let err = text(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{table}: {err}");
            // FILE:LINE: KEY: REASON, the line that of the key in the file.
            let key = expected.split(':').next().unwrap();
            let leaf = key.rsplit('.').next().unwrap();
            let text_of_sc = std::fs::read_to_string(&sc).unwrap();
            let line = text_of_sc
                .lines()
                .position(|l| l.trim_start().starts_with(&format!("{leaf} =")))
                .map(|i| i + 1)
                .unwrap();
            assert!(
                err.contains(&format!("{}:{line}: {expected}", sc.display())),
                "{table}: {err}"
            );
            assert_eq!(err.trim().lines().count(), 1, "{err}");
            assert!(!err.contains("panicked"), "{err}");
        }
    }
    // A command that exits at once.
    let sc = scenario(
        dir.path(),
        0.2,
        "sbw-afs",
        "[participants.ecu]\ncommand = [\"sh\", \"-c\", \"exit 3\"]\n",
    );
    let o = run(&sc, &dir.path().join("early"), "lockstep");
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    let reason = summary(&dir.path().join("early"))["abort_reason"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(
        reason.starts_with("ecu (pid ")
            && reason.ends_with("exited with status 3 before connecting"),
        "{reason}"
    );
}

/// `sbw participant check`: the Python ECU keeps the contract; the same ECU claiming another
/// sample layout is refused with a sentence naming both hashes, and one that sends under a
/// wrong participant code never counts as connected.
#[test]
fn participant_check_passes_the_python_ecu_and_fails_a_wrong_layout_or_code() {
    let dir = tempfile::tempdir().unwrap();
    let check = |sc: &Path| {
        Command::new(SBW)
            .args([
                "participant",
                "check",
                sc.to_str().unwrap(),
                "--name",
                "ecu",
            ])
            .args(["--cycles", "200"])
            .env("SBW_PYTHON", tests::python::python())
            .output()
            .unwrap()
    };
    let sc = scenario(dir.path(), 0.1, "sbw", &python_ecu());
    let o = check(&sc);
    let out = text(&o.stdout);
    assert!(o.status.success(), "{out}{}", text(&o.stderr));
    assert!(
        out.contains("ok    actuators: stamped cycle k, source 3"),
        "{out}"
    );
    assert!(
        out.contains("participant ecu keeps the contract (200 cycles)"),
        "{out}"
    );

    // The same program, told its layout hash is another one.
    let ecu_dir = tests::python::python_ecu_dir();
    let liar = dir.path().join("liar.py");
    std::fs::write(
        &liar,
        format!(
            "import runpy, sys\nsys.path.insert(0, {dir:?})\nimport sbw_bus\nsbw_bus.layout_hash = lambda: 0x1234\n\
             sys.argv[0] = 'ecu.py'\nrunpy.run_path({ecu:?}, run_name='__main__')\n",
            dir = ecu_dir.display().to_string(),
            ecu = ecu_dir.join("ecu.py").display().to_string()
        ),
    )
    .unwrap();
    let table = python_ecu().replace(
        &ecu_dir.join("ecu.py").display().to_string(),
        &liar.display().to_string(),
    );
    let sc = scenario(dir.path(), 0.1, "sbw", &table);
    let o = check(&sc);
    let out = text(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{out}");
    let expected = format!(
        "FAIL  ready record: ecu was refused: it has sample layout hash 0x0000000000001234 but this sbw's is {:#018x}",
        bus_types::contract::layout_hash()
    );
    assert!(out.contains(&expected), "{out}");

    // A wrong participant code: its ready record names nobody of this run.
    let table = python_ecu().replace("\"{code}\"", "\"9\"");
    let sc = scenario(dir.path(), 0.1, "sbw", &table);
    let text_sc = std::fs::read_to_string(&sc)
        .unwrap()
        .replace("connect_timeout_s = 20", "connect_timeout_s = 2");
    std::fs::write(&sc, text_sc).unwrap();
    let o = check(&sc);
    let out = text(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(
        out.contains("FAIL  connected: ecu did not connect within 2 s"),
        "{out}"
    );
}

/// What a mode does not measure is `null` in summary.json, never zeros: an in-process run reads
/// no clock (no execution time, no wake latency), a lockstep cycle has no scheduled release (no
/// wake latency), and there is no host probe outside realtime.
#[test]
fn unmeasured_timing_is_null_not_zero() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario(dir.path(), 0.1, "sbw-afs", "");
    for mode in ["inprocess", "lockstep"] {
        let out = dir.path().join(mode);
        let o = run(&sc, &out, mode);
        assert!(o.status.success(), "{mode}: {}", text(&o.stderr));
        let s = summary(&out);
        for p in ["driver", "plant", "ecu"] {
            let t = &s["timing"][p];
            assert!(t["wake_latency_us"].is_null(), "{mode} {p}: {t}");
            if mode == "inprocess" {
                assert!(t["exec_us"].is_null(), "{mode} {p}: {t}");
            } else {
                assert!(
                    t["exec_us"]["p50"].as_f64().unwrap() > 0.0,
                    "{mode} {p}: {t}"
                );
            }
        }
        assert!(s["timing"]["host_baseline"].is_null(), "{mode}");
    }
}
