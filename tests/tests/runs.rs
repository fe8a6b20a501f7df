//! End-to-end runs through the `sbw` front door with real processes over iceoryx2: the three
//! modes give the same bits, a dead participant aborts the run naming it, and bad input
//! exits with status 2 and one sentence.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tests::{compare_bits, Csv};

const SBW: &str = env!("CARGO_BIN_EXE_sbw-test");

/// A short lane change (the bundled scenario's physics, 0.6 s) written into `dir`.
fn scenario(dir: &Path, extra: &str) -> PathBuf {
    let text = format!(
        r#"# test lane change
name = "t-lane-change"
duration_s = 0.6
seed = 7

[timing]
mode = "lockstep"
period_us = 1000

[vehicle]
params = "laden"
speed_kmh = 100.0
mu = 0.9

[ecu]
mode = "sbw-afs"

[driver]
kind = "torque-lane-change"
amplitude_nm = 3.0
period_s = 0.5
start_s = 0.05
{extra}"#
    );
    let p = dir.join("scenario.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn sbw(args: &[&str]) -> Output {
    Command::new(SBW)
        .args(args)
        .output()
        .expect("start sbw-test")
}

fn run(scenario: &Path, mode: &str, out: &Path, extra: &[&str]) -> Output {
    let mut a = vec![
        "run",
        scenario.to_str().unwrap(),
        "--mode",
        mode,
        "--out",
        out.to_str().unwrap(),
        "-q",
        "--no-plots",
    ];
    a.extend_from_slice(extra);
    sbw(&a)
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn signals(dir: &Path) -> Csv {
    Csv::read(&dir.join("signals.csv")).expect("signals.csv")
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// Lockstep is deterministic: two runs write byte-identical signals.csv.
#[test]
fn lockstep_twice_gives_identical_signals() {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario(d.path(), "");
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    let oa = run(&sc, "lockstep", &a, &[]);
    assert!(oa.status.success(), "{}", text(&oa));
    let ob = run(&sc, "lockstep", &b, &[]);
    assert!(ob.status.success(), "{}", text(&ob));
    let (sa, sb) = (
        std::fs::read(a.join("signals.csv")).unwrap(),
        std::fs::read(b.join("signals.csv")).unwrap(),
    );
    assert_eq!(signals(&a).rows.len(), 601);
    assert!(sa == sb, "two lockstep runs differ");
    // The car actually did something: the lane change moved it sideways.
    let s = signals(&a);
    let y = s.col("y").unwrap();
    assert!(
        s.f64(600, y).abs() > 0.01,
        "no lateral motion: y = {}",
        s.f64(600, y)
    );
}

/// The same step code in one process and in three processes over shared memory: same bits.
#[test]
fn inprocess_equals_lockstep_bit_for_bit() {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario(d.path(), "");
    let (a, b) = (d.path().join("ip"), d.path().join("ls"));
    let epoch_s = || {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs()
    };
    let before = epoch_s();
    let oa = run(&sc, "inprocess", &a, &[]);
    assert!(oa.status.success(), "{}", text(&oa));
    let ob = run(&sc, "lockstep", &b, &[]);
    assert!(ob.status.success(), "{}", text(&ob));
    let after = epoch_s();
    compare_bits(&signals(&a), &signals(&b), None).unwrap();
    assert_eq!(summary(&b)["mode"], "lockstep");
    // When each run started, as RFC 3339 UTC: read back by GNU date, between the clock
    // readings around the runs.
    for dir in [&a, &b] {
        let started = summary(dir)["started_utc"].as_str().unwrap().to_string();
        let o = Command::new("date")
            .args(["-u", "-d", &started, "+%s"])
            .output()
            .unwrap();
        assert!(o.status.success(), "date cannot read {started:?}");
        let t: u64 = String::from_utf8_lossy(&o.stdout).trim().parse().unwrap();
        assert!(before <= t && t <= after, "{started} not within the runs");
    }
}

/// A participant that dies mid-run aborts it: exit 1 and a reason naming it and the cycle.
#[test]
fn killed_ecu_aborts_the_run_naming_it() {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario(
        d.path(),
        "\n[[faults]]\nkind = \"process-crash\"\ntarget = \"ecu\"\nstart_s = 0.2\n",
    );
    let out = d.path().join("crash");
    let o = run(&sc, "lockstep", &out, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let s = summary(&out);
    assert_eq!(s["result"], "aborted");
    let reason = s["abort_reason"].as_str().unwrap_or_default().to_string();
    assert!(
        reason.contains("ecu") && reason.contains("cycle"),
        "{reason}"
    );
    assert!(text(&o).contains("ecu"), "{}", text(&o));
}

/// A missing scenario file: exit 2, one line naming the file.
#[test]
fn missing_scenario_file_exits_2_with_one_sentence() {
    let o = sbw(&["run", "/nonexistent/nothing.toml"]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(e.trim().lines().count(), 1, "{e}");
    assert!(
        e.contains("/nonexistent/nothing.toml") && e.contains("no such scenario file"),
        "{e}"
    );
    // ... and names what can be run by name instead.
    assert!(e.contains("lane-change") && e.contains("step-steer"), "{e}");
    assert!(!e.contains("panicked") && !e.contains("backtrace"), "{e}");
    // A bare name that is no bundled scenario: the same sentence; the same for campaigns.
    for (args, word) in [
        (["run", "lane-chnage"], "no such scenario file"),
        (["campaign", "no-campaign"], "no such campaign file"),
    ] {
        let o = sbw(&args);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{e}");
        assert!(e.contains(args[1]) && e.contains(word), "{e}");
    }
}

/// `scenario.toml` of a run directory is the scenario exactly as run: every override that
/// changed the run (`--mode`, `--set`, `--duration`, `--seed`) is in it, so that running the
/// saved file alone repeats the run, in the same mode and with a byte-identical `signals.csv`.
#[test]
fn saved_scenario_reruns_identically() {
    let d = tempfile::tempdir().unwrap();
    // The file says lockstep; the run is in-process, at another speed, shorter, reseeded.
    let f = scenario(d.path(), "");
    let first = d.path().join("first");
    let o = run(
        &f,
        "inprocess",
        &first,
        &[
            "--set",
            "vehicle.speed_kmh=80",
            "--duration",
            "0.4",
            "--seed",
            "3",
        ],
    );
    let code = o.status.code();
    assert!(matches!(code, Some(0 | 1)), "{}", text(&o));
    let saved = first.join("scenario.toml");
    let t: toml::Table = toml::from_str(&std::fs::read_to_string(&saved).unwrap()).unwrap();
    assert_eq!(t["timing"]["mode"].as_str(), Some("inprocess"), "{t}");
    assert_eq!(t["vehicle"]["speed_kmh"].as_integer(), Some(80), "{t}");
    assert_eq!(t["duration_s"].as_float(), Some(0.4), "{t}");
    assert_eq!(t["seed"].as_integer(), Some(3), "{t}");
    // The rerun: no flags but where to write.
    let again = d.path().join("again");
    let o2 = sbw(&[
        "run",
        saved.to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
        "-q",
        "--no-plots",
    ]);
    assert_eq!(o2.status.code(), code, "{}", text(&o2));
    assert!(text(&o2).contains("in inprocess mode"), "{}", text(&o2));
    assert!(text(&o2).starts_with("t-lane-change:"), "{}", text(&o2));
    let a = std::fs::read(first.join("signals.csv")).unwrap();
    assert_eq!(a, std::fs::read(again.join("signals.csv")).unwrap());
    // 0.4 s of 1 ms cycles, the prime cycle included, under a header.
    assert_eq!(a.iter().filter(|&&b| b == b'\n').count(), 402);
    // The saved file of the rerun is the same scenario again.
    assert_eq!(
        std::fs::read_to_string(&saved).unwrap(),
        std::fs::read_to_string(again.join("scenario.toml")).unwrap()
    );
}

/// The bundled scenarios and campaigns run by the names `sbw list` shows, from any directory:
/// `lane-change` and `lane-change.toml` from a temporary working directory give the bits of
/// the file given by its path.
#[test]
fn bundled_scenario_runs_by_name_from_another_directory() {
    let cwd = tempfile::tempdir().unwrap();
    let out = tempfile::tempdir().unwrap();
    let in_cwd = |args: &[&str]| {
        Command::new(SBW)
            .args(args)
            .current_dir(cwd.path())
            .output()
            .expect("start sbw-test")
    };
    let by_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lane-change.toml");
    let mut dirs = Vec::new();
    for (i, arg) in ["lane-change", "lane-change.toml", by_path.to_str().unwrap()]
        .into_iter()
        .enumerate()
    {
        let d = out.path().join(format!("r{i}"));
        let o = in_cwd(&[
            "run",
            arg,
            "--mode",
            "inprocess",
            "--out",
            d.to_str().unwrap(),
            "-q",
            "--no-plots",
        ]);
        assert_eq!(o.status.code(), Some(0), "run {arg}: {}", text(&o));
        dirs.push(d);
    }
    for d in &dirs[..2] {
        assert_eq!(
            std::fs::read(d.join("signals.csv")).unwrap(),
            std::fs::read(dirs[2].join("signals.csv")).unwrap(),
            "{} differs from the run of the file by path",
            d.display()
        );
    }
    let o = in_cwd(&["check", "step-steer"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let o = in_cwd(&["campaign", "lane-change-faults", "--list"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(text(&o).contains("variants"), "{}", text(&o));
    // `sbw list`: where the files are, the campaigns too, by the names that run.
    let o = in_cwd(&["list"]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(0), "{t}");
    let scen_dir = std::fs::canonicalize(by_path.parent().unwrap()).unwrap();
    assert!(
        t.lines().any(|l| l.starts_with("Scenarios in ")
            && std::fs::canonicalize(l["Scenarios in ".len()..].split(" (").next().unwrap_or(""))
                .ok()
                == Some(scen_dir.clone())),
        "{t}"
    );
    assert!(t.contains("Campaigns in "), "{t}");
    for name in ["lane-change", "lane-change-faults"] {
        assert!(
            t.lines().any(|l| l.split_whitespace().next() == Some(name)),
            "{name} not listed: {t}"
        );
    }
}

/// Bad usage (unknown flag, missing argument, bad mode): exit 2, one line.
#[test]
fn bad_usage_exits_2_with_one_sentence() {
    for args in [
        &["run"][..],
        &["run", "x.toml", "--bogus"],
        &["run", "x.toml", "--mode", "fast"],
        &["frobnicate"],
    ] {
        let o = sbw(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(e.trim().lines().count(), 1, "{args:?}: {e}");
    }
}

/// A misspelt key or a bad value names file, key and reason; `check` finds it before a run.
#[test]
fn bad_keys_exit_2_naming_file_key_and_reason() {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario(d.path(), "");
    let o = sbw(&["check", sc.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let o = sbw(&["check", sc.to_str().unwrap(), "--set", "timing.period_us=3"]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("scenario.toml") && e.contains("timing.period_us"),
        "{e}"
    );
    let o = sbw(&["run", sc.to_str().unwrap(), "--set", "timing.perod_us=1000"]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("perod_us"), "{e}");
}

/// A run that completes but fails a criterion says `failed` (not `aborted`: it did not stop
/// early), names the criterion, and exits 1; the same run with the criterion met says `ok`.
#[test]
fn a_failed_criterion_is_failed_not_aborted() {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario(d.path(), "\n[criteria]\nmax_abs_ay_m_s2 = 1e-9\n");
    let out = d.path().join("failed");
    let o = run(&sc, "inprocess", &out, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        stdout.contains(": failed in inprocess mode"),
        "{}",
        text(&o)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("failed: criterion max_abs_ay_m_s2"));
    let s = summary(&out);
    assert_eq!(s["result"], "failed");
    assert!(s["abort_reason"]
        .as_str()
        .unwrap()
        .contains("max_abs_ay_m_s2"));
    let ok = d.path().join("ok");
    let o = run(
        &sc,
        "inprocess",
        &ok,
        &["--set", "criteria.max_abs_ay_m_s2=100"],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(summary(&ok)["result"], "ok");
}

/// `sbw tyre-curve` prints for people: the sweep points are the decimals meant (`-15`,
/// `-14.5`, ..., not `-14.999999999999998`), no `-0`, forces to 6 significant digits, and the
/// forces are the model's at those points (plant::tyre evaluated here, to that precision).
#[test]
fn tyre_curve_prints_the_sweep_points_meant() {
    use plant::tyre::{Axle, Side, Tyre};
    let o = sbw(&["tyre-curve"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let mut lines = out.lines();
    assert_eq!(lines.next(), Some("alpha_deg,fx_n,fy_n,mz_nm"));
    let params = plant::params::Params::load("unladen").unwrap();
    let tyre = Tyre::of_vehicle(&params, Axle::Front, Side::Left, 0.9).at_load(4000.0, 0.0);
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 61);
    for (i, row) in rows.iter().enumerate() {
        let cells: Vec<&str> = row.split(',').collect();
        // Halves are exact in binary, so this is the text of the decimal meant.
        let meant = -15.0 + 0.5 * i as f64;
        assert_eq!(cells[0], meant.to_string(), "row {i}: {row}");
        let alpha = meant.to_radians();
        let (fx, fy) = tyre.fx_fy(0.0, alpha);
        let mz = tyre.mz(alpha, fy);
        for (cell, model) in cells[1..].iter().zip([fx, fy, mz]) {
            let v: f64 = cell.parse().unwrap();
            assert!(!(v == 0.0 && cell.starts_with('-')), "row {i}: {row}");
            let digits = cell.trim_start_matches('-').replace('.', "");
            let significant = digits.trim_start_matches('0').trim_end_matches('0').len();
            assert!(significant <= 6, "row {i}: {cell} has {significant} digits");
            assert!(
                (v - model).abs() <= 5e-6 * model.abs(),
                "row {i}: {cell} against the model's {model}"
            );
        }
    }
    // A sweep of tenths (not exact in binary) comes out as tenths too.
    let o = sbw(&[
        "tyre-curve",
        "--kind",
        "longitudinal",
        "--min",
        "-0.3",
        "--max",
        "0.3",
        "--points",
        "7",
    ]);
    let first: Vec<String> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap_or("").to_string())
        .collect();
    assert_eq!(first, ["-0.3", "-0.2", "-0.1", "0", "0.1", "0.2", "0.3"]);
}

/// `sbw plot A B` writes its comparison into a directory of its own, named after the runs and
/// beside the first, a new one each time, and refuses an `--out` that has files (exit 2, one
/// sentence) instead of overwriting them; the runs' own directories are left as they were.
#[test]
fn plot_of_two_runs_writes_a_directory_of_its_own() {
    let d = tempfile::tempdir().unwrap();
    let f = scenario(d.path(), "");
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    for (dir, speed) in [(&a, "vehicle.speed_kmh=100"), (&b, "vehicle.speed_kmh=80")] {
        let o = run(&f, "inprocess", dir, &["--set", speed]);
        assert!(matches!(o.status.code(), Some(0 | 1)), "{}", text(&o));
    }
    let listing = |p: &Path| {
        let mut v: Vec<_> = std::fs::read_dir(p)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        v.sort();
        v
    };
    let a_before = listing(&a);
    let args = ["plot", a.to_str().unwrap(), b.to_str().unwrap()];
    let o = sbw(&args);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let first = d.path().join("compare-a-vs-b");
    assert_eq!(
        String::from_utf8_lossy(&o.stdout).trim(),
        first.display().to_string()
    );
    assert!(first.join("metrics.csv").is_file() && first.join("yaw_rate.png").is_file());
    assert_eq!(listing(&a), a_before, "the first run's directory changed");
    let o = sbw(&args);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let second = d.path().join("compare-a-vs-b-2");
    assert_eq!(
        String::from_utf8_lossy(&o.stdout).trim(),
        second.display().to_string()
    );
    let before = std::fs::read(first.join("metrics.csv")).unwrap();
    let o = sbw(&[args[0], args[1], args[2], "--out", first.to_str().unwrap()]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(e.trim().lines().count(), 1, "{e}");
    assert!(e.contains("not empty"), "{e}");
    assert_eq!(std::fs::read(first.join("metrics.csv")).unwrap(), before);
}
