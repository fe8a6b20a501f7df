//! A realtime run is paced to the wall clock end to end: its cycle loop takes as long as the
//! time it simulates, the host is probed, and each participant's own thread reports the
//! scheduling it obtained (SCHED_FIFO, mlockall, its CPU) into summary.json.

use std::path::Path;

const SBW: &str = env!("CARGO_BIN_EXE_sbw-test");

/// True if this process may make a thread SCHED_FIFO (what the participants will ask for).
fn fifo_permitted() -> bool {
    std::thread::spawn(|| {
        let p = libc::sched_param { sched_priority: 1 };
        // SAFETY: pthread_setschedparam on the calling (scratch) thread with a valid parameter.
        unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &p) == 0 }
    })
    .join()
    .unwrap_or(false)
}

fn run(dir: &Path, duration_s: f64) -> serde_json::Value {
    let sc = tests::lane_change_scenario(
        dir,
        "t-pacing",
        duration_s,
        5,
        "mode = \"realtime\"\nhost_baseline_pre_s = 0.2",
    );
    tests::run_summary(SBW, &sc, None, &dir.join("run")).0
}

#[test]
fn realtime_takes_wall_time_as_simulated_and_reports_each_participants_scheduling() {
    let d = tempfile::tempdir().unwrap();
    let duration_s = 2.0;
    let s = run(d.path(), duration_s);
    assert_eq!(s["mode"], "realtime");
    // The cycle loop runs 2001 cycles of 1 ms from a release schedule: never faster than the
    // simulated time (the 20 ms lead before cycle 0 and the stop are in the wall time too),
    // and late only by what the host stalls (a few tens of ms on this VM; 0.3 s is the band).
    let wall = s["wall_time_s"].as_f64().unwrap();
    let sim = s["cycles"].as_f64().unwrap() * 1e-3;
    assert!(
        wall >= sim && wall <= sim + 0.3,
        "wall time {wall} s for {sim} s simulated"
    );
    assert!(s["timing"]["host_baseline"]["wake_latency_us"]["p50"].is_number());
    assert!(s["timing"]["host_baseline_pre"]["wake_latency_us"]["p50"].is_number());

    // Each participant's own scheduling, as its thread obtained it.
    let fifo = fifo_permitted();
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    for p in s["participants"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap();
        let sched = &p["scheduling"];
        assert!(sched.is_object(), "{name}: no scheduling reported: {p}");
        if fifo {
            assert_eq!(sched["fifo_priority"], 80, "{name}: {sched}");
            assert_eq!(sched["memory_locked"], true, "{name}: {sched}");
        } else {
            assert!(sched["fifo_priority"].is_null(), "{name}: {sched}");
        }
        // The default layout pins the plant and the ECU together, the driver apart.
        if cpus >= 2 {
            let cpu = sched["cpu"].as_u64();
            assert!(cpu.is_some(), "{name} is not pinned: {sched}");
            assert_eq!(
                Some(cpu.unwrap()),
                s["timing"][name]["cpu"].as_u64(),
                "{name}"
            );
        }
    }
    let cpu_of = |n: &str| {
        s["participants"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == n)
            .map(|p| p["scheduling"]["cpu"].clone())
            .unwrap()
    };
    if cpus >= 2 {
        assert_eq!(cpu_of("plant"), cpu_of("ecu"));
        assert_ne!(cpu_of("plant"), cpu_of("driver"));
    }
}
