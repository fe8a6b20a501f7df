//! The plant as an FMU (docs/fmu.md): `sbw fmu export` writes it; FMPy (pinned in
//! tests/python/requirements-fmu.txt) validates it and, fed per step with the inputs an
//! in-process run recorded, reproduces that run's signals.csv (tests/python/run_fmu.py).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tests::python::{python, workspace_root};

const SBW: &str = env!("CARGO_BIN_EXE_sbw-test");

fn sbw(args: &[&str]) -> Output {
    Command::new(SBW)
        .args(args)
        .output()
        .expect("start sbw-test")
}

fn text(o: &Output) -> String {
    format!(
        "status {}\n--- stdout\n{}\n--- stderr\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn export(dir: &Path, params: &str) -> PathBuf {
    let fmu = dir.join(format!("plant-{params}.fmu"));
    let o = sbw(&[
        "fmu",
        "export",
        "--params",
        params,
        "--out",
        fmu.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "sbw fmu export: {}", text(&o));
    fmu
}

#[test]
fn fmu_reproduces_inprocess_runs_and_passes_fmpy_validation() {
    let dir = tempfile::tempdir().unwrap();
    let fmu = export(dir.path(), "unladen");
    // Both bundled scenarios use the unladen set at mu 0.9; step-steer drives at 30 km/h.
    // Their whole 3 s: open-loop's torque pulse, step-steer's step, hold and release.
    for (scenario, speed_kmh) in [("open-loop", "100"), ("step-steer", "30")] {
        let run = dir.path().join(scenario);
        let o = sbw(&[
            "run",
            scenario,
            "--mode",
            "inprocess",
            "--out",
            run.to_str().unwrap(),
            "--quiet",
            "--no-plots",
        ]);
        assert!(o.status.success(), "sbw run {scenario}: {}", text(&o));
        let o = Command::new(python())
            .arg(workspace_root().join("tests/python/run_fmu.py"))
            .arg(&fmu)
            .arg(run.join("signals.csv"))
            .args(["--set", &format!("speed_kmh={speed_kmh}")])
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .output()
            .expect("start the venv python");
        eprintln!("{scenario}:\n{}", String::from_utf8_lossy(&o.stdout));
        assert!(o.status.success(), "run_fmu.py {scenario}: {}", text(&o));
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(out.contains("fmpy validation: no problems"), "{out}");
        assert!(
            out.contains("outputs match signals.csv over 3001 rows"),
            "{out}"
        );
    }
}

#[test]
fn fmu_export_refuses_bad_input_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let fmu = dir.path().join("p.fmu");
    let fmu = fmu.to_str().unwrap();
    let missing = dir.path().join("none.toml");
    for (args, says) in [
        (
            vec![
                "fmu",
                "export",
                "--params",
                missing.to_str().unwrap(),
                "--out",
                fmu,
            ],
            "--params",
        ),
        (
            vec!["fmu", "export", "--speed-kmh", "400", "--out", fmu],
            "--speed-kmh",
        ),
        (vec!["fmu", "export", "--out", "p.zip"], ".fmu"),
        (vec!["fmu", "export"], "required"),
    ] {
        let o = sbw(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.lines().count(), 1, "{args:?}: one sentence: {err}");
        assert!(
            err.contains(says) && !err.contains("panicked"),
            "{args:?}: {err}"
        );
    }
    assert!(!Path::new(fmu).exists());
    let laden = export(dir.path(), "laden");
    assert!(std::fs::metadata(laden).unwrap().len() > 10_000);
}
