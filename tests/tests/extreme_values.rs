//! Every numeric command-line option and every numeric key of the bundled scenarios and
//! campaigns, at extreme values, through the real `sbw` binary (issue 14, item 7).
//!
//! Huge, NaN and infinite values must be refused: exit status 2 and one line on stderr that
//! names the option or key. Zero and negative values are in range for some keys (`start_s =
//! 0`, a negative bias), so for them the check is: refused the same way, or accepted, and then a
//! short in-process run of the accepted scenario ends without a panic. Never a panic, an abort
//! (exit 101 or 134, a signal) or a backtrace, which is what `timing.period_us =
//! 9223372036854775807` (overflow panic) and `timing.connect_timeout_s = 1e300` (accepted, then
//! `now + timeout` overflowed) did.
//!
//! The keys come from the files themselves (every number found in a bundled scenario or
//! campaign, arrays of tables included), plus the `[timing]` keys that no bundled scenario sets.

mod common_rel;

use common_rel::SBW;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn sbw(args: &[&str]) -> Output {
    Command::new(SBW)
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .output()
        .expect("start sbw-test")
}

fn show(o: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}--- stderr\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// No panic, no abort, no backtrace, whatever the exit status.
fn assert_no_crash(o: &Output, what: &str) {
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        matches!(o.status.code(), Some(0..=2)),
        "{what}: exit status {:?} (a panic is 101, an abort 134, a signal none)\n{}",
        o.status,
        show(o)
    );
    assert!(
        !e.contains("panicked at")
            && !e.contains("stack backtrace")
            && !e.contains("RUST_BACKTRACE"),
        "{what}: a panic\n{}",
        show(o)
    );
}

/// Exit 2 with exactly one line on stderr, which contains `name`.
fn assert_one_sentence(o: &Output, name: &str, what: &str) {
    assert_no_crash(o, what);
    assert_eq!(o.status.code(), Some(2), "{what}: not refused\n{}", show(o));
    let e = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = e.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{what}: not one line\n{}", show(o));
    assert!(
        lines[0].contains(name),
        "{what}: {name} not named\n{}",
        show(o)
    );
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The `*.toml` files of a bundled directory, sorted.
fn bundled(dir: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join(dir))
        .unwrap_or_else(|e| panic!("{dir}/: {e}"))
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    v.sort();
    assert!(!v.is_empty(), "no bundled {dir}");
    v
}

/// One step of a path into a TOML tree.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
enum Step {
    Key(String),
    Index(usize),
}

/// A numeric leaf: its path, its display name (`faults[0].start_s`) and whether it is an
/// integer in the file.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Leaf {
    path: Vec<Step>,
    name: String,
    integer: bool,
}

fn numeric_leaves(t: &toml::Table) -> Vec<Leaf> {
    fn walk(v: &toml::Value, path: &mut Vec<Step>, name: &str, out: &mut Vec<Leaf>) {
        match v {
            toml::Value::Integer(_) | toml::Value::Float(_) => out.push(Leaf {
                path: path.clone(),
                name: name.to_string(),
                integer: v.is_integer(),
            }),
            toml::Value::Array(a) => {
                for (i, e) in a.iter().enumerate() {
                    path.push(Step::Index(i));
                    walk(e, path, &format!("{name}[{i}]"), out);
                    path.pop();
                }
            }
            toml::Value::Table(t) => {
                for (k, e) in t {
                    path.push(Step::Key(k.clone()));
                    let n = if name.is_empty() {
                        k.clone()
                    } else {
                        format!("{name}.{k}")
                    };
                    walk(e, path, &n, out);
                    path.pop();
                }
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(
        &toml::Value::Table(t.clone()),
        &mut Vec::new(),
        "",
        &mut out,
    );
    out
}

/// `t` with the value at `path` replaced (tables on the way created).
fn with_value(t: &toml::Table, path: &[Step], value: toml::Value) -> toml::Table {
    let mut root = toml::Value::Table(t.clone());
    let mut cur = &mut root;
    for (i, s) in path.iter().enumerate() {
        let last = i + 1 == path.len();
        cur = match (s, cur) {
            (Step::Key(k), toml::Value::Table(t)) => {
                if last {
                    t.insert(k.clone(), value);
                    break;
                }
                t.entry(k.clone())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            (Step::Index(j), toml::Value::Array(a)) => {
                if last {
                    a[*j] = value;
                    break;
                }
                &mut a[*j]
            }
            (s, v) => panic!("path step {s:?} does not fit {v:?}"),
        };
    }
    match root {
        toml::Value::Table(t) => t,
        _ => unreachable!(),
    }
}

/// The values tried: (TOML value, must it be refused?).
fn extremes(integer: bool) -> Vec<(toml::Value, bool)> {
    use toml::Value::{Float, Integer};
    let mut v = vec![
        (Float(f64::NAN), true),
        (Float(f64::INFINITY), true),
        (Float(f64::NEG_INFINITY), true),
        (Float(1e300), true),
        (Float(-1e300), true),
    ];
    if integer {
        v.extend([
            (Integer(i64::MAX), true),
            (Integer(i64::MIN), true),
            (Integer(0), false),
            (Integer(-1), false),
        ]);
    } else {
        v.extend([(Float(0.0), false), (Float(-1.0), false)]);
    }
    v
}

/// Keys called `seed`/`seeds` are identifiers: any u64 is a seed, so a huge integer is fine.
fn is_seed(leaf: &Leaf) -> bool {
    leaf.path
        .iter()
        .any(|s| matches!(s, Step::Key(k) if k == "seed" || k == "seeds"))
}

#[test]
fn every_numeric_scenario_key_at_its_extremes_is_refused_or_runs() {
    let d = tempfile::tempdir().unwrap();
    // The `[timing]` keys no bundled scenario sets, tried on the first scenario.
    let extra_timing: &[(&str, bool)] = &[
        ("period_us", true),
        ("priority", true),
        ("connect_timeout_s", false),
        ("cycle_timeout_s", false),
        ("hang_timeout_ms", false),
        ("spin_us", true),
        ("lockstep_priority", true),
        ("lockstep_window", true),
        ("driver_offset_pct", true),
        ("ecu_offset_pct", true),
    ];
    let mut seen: BTreeSet<String> = BTreeSet::new();
    let mut tried = 0usize;
    for (fi, file) in bundled("scenarios").into_iter().enumerate() {
        let text = std::fs::read_to_string(&file).unwrap();
        let mut table: toml::Table =
            toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        // The copy lives in a temporary directory: its participants' commands still resolve
        // against the bundled directory.
        let dir = file.parent().unwrap().canonicalize().unwrap();
        table.insert(
            "scenario_dir".into(),
            toml::Value::String(dir.to_string_lossy().into_owned()),
        );
        let mut leaves = numeric_leaves(&table);
        if fi == 0 {
            for (k, integer) in extra_timing {
                leaves.push(Leaf {
                    path: vec![Step::Key("timing".into()), Step::Key(k.to_string())],
                    name: format!("timing.{k}"),
                    integer: *integer,
                });
            }
        }
        let stem = file.file_stem().unwrap().to_string_lossy().into_owned();
        for leaf in leaves {
            // Each key once (on the first scenario that has it), faults per scenario.
            if !leaf.name.starts_with("faults") && !seen.insert(leaf.name.clone()) {
                continue;
            }
            for (i, (value, refuse)) in extremes(leaf.integer).into_iter().enumerate() {
                let refuse = refuse && !(is_seed(&leaf) && value.is_integer());
                let shown = value.to_string();
                let f = d.path().join(format!("{stem}-{}-{i}.toml", leaf.name));
                std::fs::write(
                    &f,
                    toml::to_string(&with_value(&table, &leaf.path, value)).unwrap(),
                )
                .unwrap();
                let fs = f.to_str().unwrap();
                let what = format!("{stem}: {} = {shown}", leaf.name);
                let o = sbw(&["check", fs]);
                tried += 1;
                if refuse {
                    assert_one_sentence(&o, &leaf.name, &what);
                    continue;
                }
                assert_no_crash(&o, &what);
                if o.status.code() == Some(2) {
                    let e = String::from_utf8_lossy(&o.stderr);
                    assert!(
                        e.lines().all(|l| l.starts_with(fs)),
                        "{what}: a message line that does not name the file\n{}",
                        show(&o)
                    );
                    continue;
                }
                // Accepted: a short in-process run of it must not crash either.
                let out = d.path().join(format!("run-{stem}-{}-{i}", leaf.name));
                let mut args = vec![
                    "run",
                    fs,
                    "--mode",
                    "inprocess",
                    "-q",
                    "--no-plots",
                    "--out",
                    out.to_str().unwrap(),
                ];
                if leaf.name != "duration_s" {
                    args.extend(["--duration", "0.05"]);
                }
                assert_no_crash(&sbw(&args), &format!("run of {what}"));
                let _ = std::fs::remove_dir_all(&out);
            }
        }
    }
    assert!(
        tried > 200,
        "only {tried} cases: the key walk found too little"
    );
}

#[test]
fn every_numeric_campaign_key_at_its_extremes_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let mut tried = 0usize;
    for file in bundled("campaigns") {
        let text = std::fs::read_to_string(&file).unwrap();
        let mut table: toml::Table = toml::from_str(&text).unwrap();
        // `base` is relative to the campaign file; the copy is elsewhere.
        if let Some(toml::Value::String(b)) = table.get("base") {
            let abs = file.parent().unwrap().join(b).canonicalize().unwrap();
            table.insert(
                "base".into(),
                toml::Value::String(abs.to_string_lossy().into_owned()),
            );
        }
        let stem = file.file_stem().unwrap().to_string_lossy().into_owned();
        for leaf in numeric_leaves(&table) {
            // Only the values that must be refused: an accepted one would run the campaign.
            for (i, (value, refuse)) in extremes(leaf.integer).into_iter().enumerate() {
                if !refuse || (is_seed(&leaf) && value.is_integer()) {
                    continue;
                }
                let shown = value.to_string();
                let f = d.path().join(format!("{stem}-{}-{i}.toml", leaf.name));
                std::fs::write(
                    &f,
                    toml::to_string(&with_value(&table, &leaf.path, value)).unwrap(),
                )
                .unwrap();
                let out = d.path().join("never");
                let o = sbw(&[
                    "campaign",
                    f.to_str().unwrap(),
                    "--out",
                    out.to_str().unwrap(),
                ]);
                assert_one_sentence(&o, &leaf.name, &format!("{stem}: {} = {shown}", leaf.name));
                assert!(!out.exists(), "{stem}: {}: ran anyway", leaf.name);
                tried += 1;
            }
        }
    }
    assert!(
        tried > 20,
        "only {tried} cases: the key walk found too little"
    );
}

#[test]
fn every_numeric_option_at_its_extremes_exits_2_in_one_sentence() {
    let scenario = root().join("scenarios/lane-change.toml");
    let sc = scenario.to_str().unwrap();
    let campaign = root().join("campaigns/ecu-process-faults.toml");
    let cp = campaign.to_str().unwrap();
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("never");
    let out = out.to_str().unwrap();
    let bad = [
        "0",
        "-1",
        "1e300",
        "18446744073709551615",
        "NaN",
        "inf",
        "-inf",
    ];
    // (the command before the option, the option, values tried, what the message names)
    let mut cases: Vec<(Vec<&str>, &str, Vec<&str>, &str)> = vec![
        (
            vec!["run", sc, "--out", out],
            "--duration",
            bad.to_vec(),
            "duration_s",
        ),
        (
            vec!["run", sc, "--out", out],
            "--seed",
            vec!["-1", "1e300", "18446744073709551615", "NaN", "inf"],
            "seed",
        ),
        (
            vec!["campaign", cp, "--out", out],
            "--jobs",
            bad.to_vec(),
            "--jobs",
        ),
        (
            vec!["doctor"],
            "--seconds",
            vec!["-1", "1e300", "NaN", "inf", "-inf"],
            "--seconds",
        ),
        (
            vec!["doctor"],
            "--self-run",
            vec!["-1", "1e300", "NaN", "inf", "-inf"],
            "--self-run",
        ),
        (vec!["doctor"], "--priority", bad.to_vec(), "--priority"),
        (
            vec!["participant", "check", sc, "--name", "ecu"],
            "--cycles",
            bad.to_vec(),
            "--cycles",
        ),
    ];
    // `--set` of `check` and `run`: the same bound as in the file.
    for sub in ["check", "run"] {
        for key in [
            "timing.connect_timeout_s",
            "timing.period_us",
            "vehicle.speed_kmh",
        ] {
            for v in ["1e300", "nan", "-inf", "9223372036854775807"] {
                let arg = format!("{key}={v}");
                let mut a = vec![sub, sc];
                if sub == "run" {
                    a.extend(["--out", out]);
                }
                a.extend(["--set", &arg]);
                let o = sbw(&a);
                assert_one_sentence(&o, key, &format!("sbw {sub} --set {arg}"));
            }
        }
    }
    for opt in ["--points", "--fz-n", "--mu", "--min", "--max"] {
        let vals = if matches!(opt, "--min" | "--max") {
            vec!["1e300", "-1e300", "NaN", "inf", "-inf"]
        } else {
            bad.to_vec()
        };
        cases.push((vec!["tyre-curve"], opt, vals, opt));
    }
    // `sbw fmu export`: the FMU's defaults, bounded as vehicle.speed_kmh and vehicle.mu.
    let fmu = d.path().join("never.fmu");
    let fmu = fmu.to_str().unwrap();
    cases.push((
        vec!["fmu", "export", "--out", fmu],
        "--speed-kmh",
        vec!["-1", "301", "1e300", "NaN", "inf", "-inf"],
        "--speed-kmh",
    ));
    cases.push((
        vec!["fmu", "export", "--out", fmu],
        "--mu",
        bad.to_vec(),
        "--mu",
    ));
    for role in ["plant", "ecu", "driver"] {
        cases.push((
            vec![role, "--prefix", "sbwx_", "--scenario", sc],
            "--parent",
            vec!["-1", "1e300", "18446744073709551615", "NaN", "inf"],
            "--parent",
        ));
    }
    for (cmd, opt, vals, name) in cases {
        for v in vals {
            let arg = format!("{opt}={v}");
            let mut a = cmd.clone();
            a.push(&arg);
            let o = sbw(&a);
            assert_one_sentence(&o, name, &format!("sbw {} {arg}", cmd.join(" ")));
        }
    }
    assert!(
        !Path::new(out).exists() && !Path::new(fmu).exists(),
        "a refused command wrote its output"
    );
}
