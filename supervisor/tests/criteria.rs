//! Criteria that follow the scenario: `min_distance_fraction` is the path length over the
//! scenario's speed times the simulated time, so `--set` of the speed or the duration does not
//! fail a scenario whose car behaves (an absolute 130 m did, for any speed but 100 km/h).

use std::process::Command;

fn run(args: &[&str], out: &std::path::Path) -> (Option<i32>, serde_json::Value) {
    let o = Command::new(env!("CARGO_BIN_EXE_sbw"))
        .args([
            "run",
            "lane-change",
            "--mode",
            "inprocess",
            "-q",
            "--no-plots",
            "--out",
        ])
        .arg(out)
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .unwrap();
    let s =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    (o.status.code(), s)
}

#[test]
fn the_distance_criterion_follows_speed_and_duration_overrides() {
    let dir = tempfile::tempdir().unwrap();
    for (set, speed_kmh, duration_s) in [
        (&["--set", "vehicle.speed_kmh=80"][..], 80.0, 5.0),
        (&["--set", "vehicle.speed_kmh=120"][..], 120.0, 5.0),
        (&["--duration", "2"][..], 100.0, 2.0),
    ] {
        let out = dir.path().join(format!("{speed_kmh}-{duration_s}"));
        let (code, s) = run(set, &out);
        let c = &s["criteria"]["min_distance_fraction"];
        assert_eq!(code, Some(0), "{set:?}: {}", s["abort_reason"]);
        // Independent of the code: V T from the override itself.
        let vt = speed_kmh / 3.6 * duration_s;
        let d = s["metrics"]["distance_m"].as_f64().unwrap();
        let v = c["value"].as_f64().unwrap();
        assert!((v - d / vt).abs() < 1e-9, "{set:?}: {v} vs {d} / {vt}");
        assert!(v > 0.936 && v <= 1.01, "{set:?}: {v}");
    }
    // The criterion can fail: no car covers 5 % more than its speed times the time.
    let out = dir.path().join("strict");
    let (code, s) = run(&["--set", "criteria.min_distance_fraction=1.05"], &out);
    assert_eq!(code, Some(1));
    assert_eq!(s["result"], "failed");
    assert_eq!(s["criteria"]["min_distance_fraction"]["passed"], false);
}
