//! Fault injection end to end: faults from a scenario's `[[faults]]` list, run through the real
//! plant, ECU and driver in process, measured by `faults::FaultAnalyser` against the fault-free
//! reference run of the same scenario. These protect the issue's "must show" items: a
//! steering-angle sensor dropout in the lane change is detected within 3 cycles and the car
//! stays on its path; a yaw-rate loss turns AFS off; every bus fault is found by the ECU's E2E
//! checks; the same seed gives the same bits.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use supervisor::engine::{self, RunOptions};
use supervisor::faults::{FaultAnalyser, FaultReport};
use supervisor::rows::SignalRow;
use supervisor::scenario::{Mode, Overrides, Scenario};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn lane_change() -> PathBuf {
    root().join("scenarios/lane-change.toml")
}

/// The lane change with `faults` (TOML `[[faults]]` tables) appended and `set` overrides.
/// `set` may start with `driver=path-follow`: the closed-loop driver following a 3.5 m lane
/// change instead of the paper's open-loop torque input (with an open-loop driver nobody
/// steers back, so any change of heading grows into a large path difference by the end).
fn scenario(faults: &str, set: &[&str]) -> Scenario {
    let path = lane_change();
    let mut text = std::fs::read_to_string(&path).unwrap();
    let mut set = set;
    if set.first() == Some(&"driver=path-follow") {
        let cut = text
            .find("[driver]")
            .expect("lane-change.toml has a [driver] table");
        text.truncate(cut);
        text.push_str("[driver]\nkind = \"path-follow\"\npath = \"single-lane-change\"\n");
        set = &set[1..];
    }
    let text = text + "\n" + faults;
    let ov = Overrides {
        set: set.iter().map(|s| s.to_string()).collect(),
        ..Default::default()
    };
    Scenario::from_text(&text, &path, &ov).unwrap_or_else(|e| panic!("{e}"))
}

fn signals(sc: &Scenario) -> Vec<SignalRow> {
    let opts = RunOptions {
        mode: Some(Mode::Inprocess),
        keep_records: true,
        quiet: true,
        ..Default::default()
    };
    let o = engine::run(sc, &opts).unwrap();
    assert!(o.abort_reason.is_none(), "{:?}", o.abort_reason);
    o.records.iter().map(SignalRow::from_record).collect()
}

/// Runs the scenario with one fault and its fault-free reference; returns the fault's report
/// and both signal traces.
fn run_with_fault(fault: &str, set: &[&str]) -> (FaultReport, Vec<SignalRow>, Vec<SignalRow>) {
    let reference: Arc<[SignalRow]> = signals(&scenario("", set)).into();
    let sc = scenario(fault, set);
    let run = signals(&sc);
    let mut a = FaultAnalyser::new(sc.fault_schedule(), Some(Arc::clone(&reference)));
    for r in &run {
        a.observe(r);
    }
    let rep = a.reports().pop().unwrap();
    (rep, run, reference.to_vec())
}

fn fault(kind: &str, target: &str, start_s: f64, duration_s: f64, extra: &str) -> String {
    format!("[[faults]]\nkind = \"{kind}\"\ntarget = \"{target}\"\nstart_s = {start_s}\nduration_s = {duration_s}\n{extra}\n")
}

const INPROCESS: &[&str] = &["timing.mode=inprocess"];

#[test]
fn steering_angle_dropout_in_the_lane_change_is_detected_within_3_cycles_and_the_car_stays_on_path()
{
    let (r, run, reference) = run_with_fault(
        &fault("sensor-dropout", "steer-wheel-angle", 1.5, 0.2, ""),
        INPROCESS,
    );
    eprintln!("{r:#?}");
    assert!(r.occurred);
    let lat = r.detection_latency_cycles.expect("dropout not detected");
    assert!(lat <= 3, "detected after {lat} cycles");
    assert_ne!(r.reaction, "none");
    // The car stays in its lane: with the paper's open-loop torque input nobody steers back,
    // so the small heading change of the hold-and-ramp grows until the end of the run; 0.5 m
    // keeps a 1.8 m wide car inside a 3.5 m lane. (With the closed-loop driver, see below, the
    // deviation stays under 0.1 m.)
    let dev = r.peak_lateral_deviation_m.unwrap();
    assert!(dev < 0.5, "lateral deviation {dev} m");
    // The manoeuvre really happened (otherwise "small deviation" would be trivial).
    let max_y = reference.iter().map(|r| r.y.abs()).fold(0.0, f64::max);
    assert!(
        max_y > 1.0,
        "the reference lane change moved only {max_y} m sideways"
    );
    assert_eq!(run.len(), reference.len());
}

#[test]
fn yaw_rate_loss_switches_afs_off_and_the_driver_keeps_the_car_on_path() {
    let set = ["driver=path-follow", "timing.mode=inprocess"];
    let (r, run, reference) =
        run_with_fault(&fault("sensor-dropout", "yaw-rate", 1.5, 1.0, ""), &set);
    eprintln!("{r:#?}");
    assert!(r.detection_latency_cycles.expect("not detected") <= 3);
    assert_eq!(r.reaction, "degraded-no-afs");
    // Degraded within the ECU's debounce (a few cycles), back to normal after the fault.
    assert!(r.time_to_safe_s.unwrap() <= 0.010, "{:?}", r.time_to_safe_s);
    assert!(r.recovery_s.is_some());
    let max_y = reference.iter().map(|r| r.y).fold(0.0, f64::max);
    assert!(
        max_y > 3.0,
        "the reference lane change reached only {max_y} m"
    );
    // AFS off: no AFS correction while the yaw rate is missing.
    let window: Vec<&SignalRow> = run.iter().filter(|s| s.t > 1.51 && s.t < 2.49).collect();
    assert!(
        window.iter().all(|s| s.afs_correction == 0.0),
        "AFS still active"
    );
    let dev = r.peak_lateral_deviation_m.unwrap();
    assert!(dev < 0.3, "lateral deviation {dev} m");
}

#[test]
fn every_sensor_bus_fault_is_found_by_the_ecu_e2e_checks() {
    for (kind, extra) in [
        ("message-loss", ""),
        ("message-delay", "cycles = 3"),
        ("message-repeat", ""),
        ("sequence-corruption", ""),
        ("checksum-corruption", ""),
        ("bit-flip", "flips = 2"),
    ] {
        let sc = scenario(&fault(kind, "sensors", 2.0, 0.02, extra), INPROCESS);
        let run = signals(&sc);
        let mut a = FaultAnalyser::new(sc.fault_schedule(), None);
        for r in &run {
            a.observe(r);
        }
        let r = a.reports().pop().unwrap();
        assert_eq!(
            r.detected_by.as_deref(),
            Some("ecu-monitor"),
            "{kind}: {r:?}"
        );
        assert!(r.detection_latency_cycles.unwrap() <= 1, "{kind}: {r:?}");
    }
}

#[test]
fn same_seed_same_bits_with_random_faults() {
    let faults = fault("sensor-noise", "yaw-rate", 1.0, 2.0, "sigma = 0.02")
        + &fault("message-loss", "sensors", 1.0, 2.0, "probability = 0.2")
        + &fault(
            "bit-flip",
            "actuators",
            1.5,
            1.0,
            "probability = 0.1\nflips = 3",
        );
    let a = signals(&scenario(&faults, &["timing.mode=inprocess", "seed=5"]));
    let b = signals(&scenario(&faults, &["timing.mode=inprocess", "seed=5"]));
    let c = signals(&scenario(&faults, &["timing.mode=inprocess", "seed=6"]));
    let bits = |v: &[SignalRow]| {
        v.iter()
            .flat_map(|r| r.to_array().map(f64::to_bits))
            .collect::<Vec<u64>>()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_ne!(bits(&a), bits(&c), "another seed must give other faults");
}

#[test]
fn steering_angle_dropout_with_the_closed_loop_driver_also_stays_on_path() {
    let set = ["driver=path-follow", "timing.mode=inprocess"];
    let (r, _, _) = run_with_fault(
        &fault("sensor-dropout", "steer-wheel-angle", 1.5, 0.2, ""),
        &set,
    );
    assert!(r.detection_latency_cycles.unwrap() <= 3);
    assert!(r.peak_lateral_deviation_m.unwrap() < 0.10, "{r:?}");
}

#[test]
fn summary_json_carries_the_measured_reaction() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario(
        &fault("sensor-dropout", "road-wheel-angle", 2.0, 0.1, ""),
        INPROCESS,
    );
    let opts = RunOptions {
        mode: Some(Mode::Inprocess),
        run_dir: Some(dir.path().join("run")),
        recorder: Some(supervisor::recorder::RecorderOptions::campaign()),
        quiet: true,
        ..Default::default()
    };
    engine::run(&sc, &opts).unwrap();
    let text = std::fs::read_to_string(dir.path().join("run/summary.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let f = &v["faults"][0];
    assert_eq!(f["kind"], "sensor-dropout");
    assert_eq!(f["target"], "road-wheel-angle");
    assert_eq!(f["start_s"], 2.0);
    assert_eq!(f["end_s"], 2.1);
    assert_eq!(f["detected_s"], 2.0, "{f}");
    assert_eq!(f["reaction"], "safe-state", "{f}");
}

/// The campaign test's corridor, the redundant system's 0.3 m: the 0.1 s dropouts and 10 ms
/// message faults of this 2.5 s lane change move the car by 0.03-0.21 m (measured; the yaw-rate
/// dropout at 1 s on the unladen car is the largest), and a variant beyond the limit fails its
/// criterion, so the criterion can fail.
const MAX_DEVIATION_M: f64 = 0.3;

#[test]
fn campaign_runs_every_variant_and_writes_results() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("small.toml");
    std::fs::write(
        &file,
        format!(
            r#"name = "small"
base = "{}"
set = ["duration_s=2.5", "timing.mode=inprocess"]
[matrix]
set = {{ "vehicle.params" = ["laden", "unladen"] }}
[[matrix.faults]]
kind = "sensor-dropout"
target = ["steer-wheel-angle", "yaw-rate"]
start_s = [1.0, 2.0]
duration_s = 0.1
detect_within_cycles = 3
[[matrix.faults]]
kind = "message-loss"
target = "sensors"
start_s = 1.5
duration_s = 0.01
detect_within_cycles = 3
[[matrix.faults]]
kind = "babbling"
target = "sensors"
start_s = 1.5
duration_s = 0.01
detect_within_cycles = 3
[pass]
max_lateral_deviation_m = {MAX_DEVIATION_M}
"#,
            lane_change().display()
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let opts = supervisor::campaign::CampaignOptions {
        jobs: Some(2),
        out: Some(out.clone()),
        quiet: true,
        ..Default::default()
    };
    let o = supervisor::campaign::run_campaign(&file, &opts).unwrap();
    // 2 loads x (4 dropouts + 1 loss + 1 babbling) + 2 references.
    assert_eq!(o.rows.len(), 14);
    assert_eq!(o.rows.iter().filter(|r| r.kind == "none").count(), 2);
    for r in o.rows.iter().filter(|r| r.kind != "none") {
        assert_eq!(r.result, "ok", "{r:?}");
        let peak = r
            .peak_lateral_deviation_m
            .unwrap_or_else(|| panic!("compared with its reference: {r:?}"));
        assert!(peak <= MAX_DEVIATION_M, "{r:?}");
        if r.kind == "babbling" {
            // identical copies do not reach a newest-only consumer: not detected, so it fails
            assert!(!r.pass && r.fail_reason.contains("not detected"), "{r:?}");
        } else {
            assert!(r.pass, "{r:?}");
            assert!(r.detection_latency_cycles.unwrap() <= 3);
        }
        assert!((r.duration_s - 2.5).abs() < 1e-9);
    }
    assert_eq!(o.failed(), 2);
    let rows = supervisor::campaign::read_results(&out.join("results.csv")).unwrap();
    assert_eq!(rows.len(), 14);
    assert!(out.join("summary.png").metadata().unwrap().len() > 1000);
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("campaign.json")).unwrap()).unwrap();
    assert_eq!(j["runs"], 14);
    assert_eq!(j["failed"], 2);
}

#[test]
fn bundled_campaign_has_at_least_100_valid_variants() {
    let path = root().join("campaigns/lane-change-faults.toml");
    let c = supervisor::campaign::load(&path).unwrap();
    let v = supervisor::campaign::expand(&c).unwrap();
    let faults = v.iter().filter(|x| !x.is_reference()).count();
    assert!(faults >= 100, "{faults} variants");
    // Every variant is a valid scenario (the same check `sbw campaign` makes before running).
    let base = path.parent().unwrap().join(&c.base);
    let text = std::fs::read_to_string(&base).unwrap();
    let text = supervisor::campaign::replace_tables(&text, &c.replace).unwrap();
    for x in &v {
        let t = supervisor::campaign::variant_scenario_text(&text, x).unwrap();
        let ov = Overrides {
            set: x.set.clone(),
            seed: x.seed,
            ..Default::default()
        };
        Scenario::from_text(&t, &base, &ov).unwrap_or_else(|e| panic!("{}: {e}", x.label));
    }
}

/// Runs a lane change with the closed-loop driver and one process fault (`fault` TOML) in
/// lockstep for `duration_s`; returns the abort reason and the fault's summary.json entry.
fn lockstep_fault_summary(fault: &str, duration_s: f64) -> (Option<String>, serde_json::Value) {
    let sc = scenario(
        fault,
        &[
            "driver=path-follow",
            "timing.mode=lockstep",
            &format!("duration_s={duration_s}"),
            "timing.cycle_timeout_s=0.5",
        ],
    );
    let dir = tempfile::tempdir().unwrap();
    let opts = RunOptions {
        mode: Some(Mode::Lockstep),
        run_dir: Some(dir.path().join("run")),
        recorder: Some(supervisor::recorder::RecorderOptions::campaign()),
        participant_exe: Some(env!("CARGO_BIN_EXE_sbw").into()),
        quiet: true,
        ..Default::default()
    };
    let o = engine::run(&sc, &opts).unwrap();
    let v: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("run/summary.json")).unwrap(),
    )
    .unwrap();
    (o.abort_reason, v["faults"][0].clone())
}

#[test]
fn ecu_crash_in_lockstep_aborts_and_is_reported_as_detected_by_the_supervisor() {
    let (abort, f) = lockstep_fault_summary(
        "[[faults]]\nkind = \"process-crash\"\ntarget = \"ecu\"\nstart_s = 1.0\n",
        1.5,
    );
    assert!(abort.is_some(), "the run must abort (abort policy)");
    assert_eq!(f["detected_by"], "supervisor", "{f}");
    assert_eq!(f["reaction"], "abort", "{f}");
    assert!(f["detection_latency_cycles"].as_u64().unwrap() <= 3, "{f}");
}

#[test]
fn driver_crash_with_restart_in_lockstep_is_detected_by_the_plant() {
    // The supervisor kills the driver itself, so its noticing is not a detection: the plant,
    // which computes cycle k+1 with the driver command of k, finds it missing (its timing
    // record's InputMissing) one cycle after the crash.
    let (abort, f) = lockstep_fault_summary(
        &fault("process-crash", "driver", 1.0, 0.02, "policy = \"restart\""),
        1.2,
    );
    assert!(abort.is_none(), "{abort:?}");
    assert_eq!(f["detected_by"], "plant-input-monitor", "{f}");
    assert_eq!(f["detection_latency_cycles"], 1, "{f}");
    assert_eq!(f["reaction"], "restart", "{f}");
}

/// Counts heap allocations of the current thread only (the harness runs other tests in
/// parallel threads).
mod alloc_count {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;
    thread_local!(pub static COUNT: Cell<u64> = const { Cell::new(0) });
    pub struct Counting;
    // SAFETY: forwards to the system allocator; only counts.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, l: Layout) -> *mut u8 {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
            // SAFETY: same layout contract as the caller's.
            unsafe { System.alloc(l) }
        }
        unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
            // SAFETY: p came from System.alloc with l.
            unsafe { System.dealloc(p, l) }
        }
    }
}
#[global_allocator]
static ALLOC: alloc_count::Counting = alloc_count::Counting;

#[test]
fn fault_schedule_comm_layer_and_analyser_do_not_allocate_per_cycle() {
    use bus_types::faults::Topic;
    use bus_types::{ParticipantId, Sample, SensorFrame, Tick};
    use supervisor::participant::comm_faults::CommFaultLayer;
    let sc = scenario(
        &(fault("message-delay", "sensors", 0.1, 0.5, "cycles = 4")
            + &fault(
                "bit-flip",
                "sensors",
                0.2,
                0.5,
                "flips = 5\nprobability = 0.5",
            )
            + &fault("babbling", "sensors", 0.3, 0.5, "copies = 2")
            + &fault("sequence-corruption", "sensors", 0.4, 0.1, "")
            + &fault("sensor-noise", "yaw-rate", 0.0, 1.0, "sigma = 0.1")),
        INPROCESS,
    );
    let schedule = sc.fault_schedule();
    let reference: Arc<[SignalRow]> = (0..1000)
        .map(|k| SignalRow {
            cycle: k as f64,
            ..Default::default()
        })
        .collect();
    let mut analyser = FaultAnalyser::new(schedule.clone(), Some(reference));
    let mut layer = CommFaultLayer::<SensorFrame>::new();
    let before = alloc_count::COUNT.with(|c| c.get());
    let mut delivered = 0usize;
    for k in 0..1000u64 {
        let mut tick = Tick::step(k, 1_000_000);
        let _ = schedule.fill_tick(&mut tick);
        let mut s = Sample::new(SensorFrame::default());
        s.seal(ParticipantId::Plant, k, k, 0);
        delivered += layer.apply(&tick, Topic::Sensors, Some(&s)).len();
        analyser.observe(&SignalRow {
            cycle: k as f64,
            ecu_state: 1.0,
            ..Default::default()
        });
    }
    let after = alloc_count::COUNT.with(|c| c.get());
    assert_eq!(after - before, 0, "allocations in the per-cycle path");
    assert!(delivered > 1000, "babbling delivered extra copies");
}

/// Throughput of the bundled campaign (a measurement, not a check: run it with
/// `cargo test --release -p supervisor --test faults bundled_campaign_throughput -- --ignored --nocapture`).
#[test]
#[ignore = "measurement; run in release"]
fn bundled_campaign_throughput() {
    let dir = tempfile::tempdir().unwrap();
    let opts = supervisor::campaign::CampaignOptions {
        out: Some(dir.path().join("out")),
        quiet: true,
        ..Default::default()
    };
    let o = supervisor::campaign::run_campaign(
        &root().join("campaigns/lane-change-faults.toml"),
        &opts,
    )
    .unwrap();
    let failed: Vec<String> = o
        .rows
        .iter()
        .filter(|r| !r.pass)
        .map(|r| format!("{}: {}", r.variant, r.fail_reason))
        .collect();
    println!(
        "{} runs, {} failed, {:.1} s simulated in {:.3} s wall = {:.0}x real time\n{}",
        o.rows.len(),
        o.failed(),
        o.simulated_s,
        o.wall_s,
        o.real_time_factor(),
        failed.join("\n")
    );
    std::fs::copy(
        dir.path().join("out/results.csv"),
        "/tmp/lane-change-faults-results.csv",
    )
    .ok();
    std::fs::copy(
        dir.path().join("out/summary.png"),
        "/tmp/lane-change-faults-summary.png",
    )
    .ok();
}

/// Cost of the faults machinery per cycle (a measurement: run in release with `--ignored
/// --nocapture`): schedule, the three comm-fault layers of the plant, and the analyser.
#[test]
#[ignore = "measurement; run in release"]
fn per_cycle_fault_overhead() {
    use bus_types::faults::Topic;
    use bus_types::{ActuatorCommand, DriverCommand, ParticipantId, Sample, SensorFrame, Tick};
    use supervisor::participant::comm_faults::CommFaultLayer;
    let sc = scenario(
        &(fault("sensor-dropout", "yaw-rate", 0.5, 100.0, "")
            + &fault("message-loss", "sensors", 1.0, 100.0, "probability = 0.1")),
        INPROCESS,
    );
    let schedule = sc.fault_schedule();
    let n = 1_000_000u64;
    let reference: Arc<[SignalRow]> = (0..n)
        .map(|k| SignalRow {
            cycle: k as f64,
            x: k as f64 * 0.03,
            ..Default::default()
        })
        .collect();
    let mut analyser = FaultAnalyser::new(schedule.clone(), Some(reference));
    let (mut ls, mut la, mut ld) = (
        CommFaultLayer::<SensorFrame>::new(),
        CommFaultLayer::<ActuatorCommand>::new(),
        CommFaultLayer::<DriverCommand>::new(),
    );
    let mut s = Sample::new(SensorFrame::default());
    let mut a = Sample::new(ActuatorCommand::default());
    let mut d = Sample::new(DriverCommand::default());
    let mut delivered = 0usize;
    let t0 = std::time::Instant::now();
    for k in 0..n {
        let mut tick = Tick::step(k, 1_000_000);
        let _ = schedule.fill_tick(&mut tick);
        s.seal(ParticipantId::Plant, k, k, 0);
        a.seal(ParticipantId::Ecu, k, k, 0);
        d.seal(ParticipantId::Driver, k, k, 0);
        delivered += ls.apply(&tick, Topic::Sensors, Some(&s)).len();
        delivered += la.apply(&tick, Topic::Actuators, Some(&a)).len();
        delivered += ld.apply(&tick, Topic::Driver, Some(&d)).len();
    }
    let t1 = std::time::Instant::now();
    for k in 0..n {
        analyser.observe(&SignalRow {
            cycle: k as f64,
            x: k as f64 * 0.03,
            ecu_state: 1.0,
            ..Default::default()
        });
    }
    let t2 = std::time::Instant::now();
    println!(
        "schedule + 3 comm layers (incl. 3 seals): {:.3} us/cycle; analyser: {:.3} us/cycle ({delivered} delivered)",
        (t1 - t0).as_secs_f64() * 1e6 / n as f64,
        (t2 - t1).as_secs_f64() * 1e6 / n as f64
    );
    assert!(analyser.reports().len() == 2);
}

#[test]
fn a_frozen_participant_resumes_at_the_current_cycle_in_lockstep_with_the_same_bits_twice() {
    // Frozen (SIGSTOP) in cycles 1000..1020, resumed with SIGCONT in cycle 1020. The resumed
    // process must pick up cycle 1020 itself, not replay the 20 cycles closed without it
    // (replayed outputs and records pushed current ones out of their consumers' rings, and
    // a participant then looked hung in cycle 1020), and its consumers must not wait for
    // outputs of the cycles it was frozen in.
    for target in ["ecu", "plant", "driver"] {
        let sc = scenario(
            &fault("process-freeze", target, 1.0, 0.02, "policy = \"restart\""),
            &[
                "driver=path-follow",
                "timing.mode=lockstep",
                "duration_s=1.1",
                "timing.cycle_timeout_s=0.5",
            ],
        );
        let run = || {
            let opts = RunOptions {
                mode: Some(Mode::Lockstep),
                keep_records: true,
                participant_exe: Some(env!("CARGO_BIN_EXE_sbw").into()),
                quiet: true,
                ..Default::default()
            };
            let o = engine::run(&sc, &opts).unwrap();
            assert!(o.abort_reason.is_none(), "{target}: {:?}", o.abort_reason);
            o.records
        };
        let a = run();
        let out = |k: usize| match target {
            "ecu" => a[k].actuators.sample.stamp,
            "plant" => a[k].truth.sample.stamp,
            _ => a[k].driver.sample.stamp,
        };
        assert_eq!(out(999).cycle, 999, "{target}");
        // Frozen: its consumers hold its output of cycle 999.
        assert_eq!(out(1010).cycle, 999, "{target}");
        // Resumed at 1020 with the next sequence number: nothing was sent in between.
        assert_eq!(
            (out(1020).cycle, out(1020).sequence),
            (1020, out(999).sequence + 1),
            "{target}"
        );
        let b = run();
        let bits = |r: &[supervisor::record::CycleRecord]| -> Vec<u64> {
            r.iter()
                .flat_map(|c| {
                    let t = c.truth.sample.payload;
                    [t.y_m, t.yaw_rate_rad_s, t.fw_motor_torque_nm]
                })
                .map(f64::to_bits)
                .collect()
        };
        assert!(bits(&a) == bits(&b), "{target}: two runs differ");
    }
}

#[test]
fn process_fault_campaign_runs_lockstep_with_abort_and_restart_policies() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("proc.toml");
    std::fs::write(
        &file,
        format!(
            r#"base = "{}"
set = ["duration_s=1.6", "timing.cycle_timeout_s=0.5"]
[replace.driver]
kind = "path-follow"
path = "single-lane-change"
[[matrix.faults]]
kind = "process-freeze"
target = "ecu"
start_s = 1.0
duration_s = 0.02
policy = "restart"
detect_within_cycles = 3
[[matrix.faults]]
kind = "process-crash"
target = "ecu"
start_s = 1.0
duration_s = 0.02
policy = "restart"
detect_within_cycles = 3
[[matrix.faults]]
kind = "process-crash"
target = "ecu"
start_s = 1.0
policy = "abort"
detect_within_cycles = 3
[pass]
require_run_ok = false
"#,
            lane_change().display()
        ),
    )
    .unwrap();
    let opts = supervisor::campaign::CampaignOptions {
        jobs: Some(2),
        out: Some(dir.path().join("out")),
        participant_exe: Some(env!("CARGO_BIN_EXE_sbw").into()),
        quiet: true,
        ..Default::default()
    };
    let o = supervisor::campaign::run_campaign(&file, &opts).unwrap();
    assert_eq!(o.rows.len(), 4);
    let by = |label: &str| {
        o.rows
            .iter()
            .find(|r| r.variant.starts_with(label))
            .unwrap()
    };
    for r in &o.rows[1..] {
        assert_eq!(r.mode, "lockstep", "{r:?}");
        assert!(r.pass, "{r:?}");
    }
    let freeze = by("process-freeze");
    assert_eq!(
        (freeze.result.as_str(), freeze.reaction.as_str()),
        ("ok", "restart"),
        "{freeze:?}"
    );
    let restart = by("process-crash-ecu-at1s-for");
    assert_eq!(
        (restart.result.as_str(), restart.reaction.as_str()),
        ("ok", "restart"),
        "{restart:?}"
    );
    assert!(restart.recovery_s.is_some(), "{restart:?}");
    let abort = o
        .rows
        .iter()
        .find(|r| r.kind == "process-crash" && r.fault_duration_s.is_none())
        .unwrap();
    assert_eq!(
        (abort.result.as_str(), abort.reaction.as_str()),
        ("aborted", "abort"),
        "{abort:?}"
    );
}

/// Rows of cycles [from, to) of a run.
fn window(run: &[SignalRow], from: usize, to: usize) -> &[SignalRow] {
    &run[from..to]
}

#[test]
fn every_sensor_fault_kind_has_its_specified_effect_on_the_measurement() {
    // Yaw-rate channel (bit 5), window cycles 1000..1500; configured sensor noise is off, so
    // the fault-free measurement equals the truth and the residual is the fault's effect.
    let (k0, k1) = (1000usize, 1500usize);
    let run_kind = |kind: &str, extra: &str| {
        signals(&scenario(
            &fault(kind, "yaw-rate", 1.0, 0.5, extra),
            INPROCESS,
        ))
    };
    let res = |r: &SignalRow| r.yaw_rate_meas - r.yaw_rate;

    let run = run_kind("sensor-dropout", "");
    for r in window(&run, k0, k1) {
        assert_eq!((r.sensor_valid_mask as u32) & (1 << 5), 0);
        assert_eq!(r.yaw_rate_meas, 0.0);
    }
    assert_ne!(
        (run[k1].sensor_valid_mask as u32) & (1 << 5),
        0,
        "valid again after the fault"
    );

    let run = run_kind("sensor-stuck", "");
    let held = run[k0].yaw_rate;
    assert!(window(&run, k0, k1).iter().all(|r| r.yaw_rate_meas == held));
    assert!(
        window(&run, k0, k1).iter().any(|r| r.yaw_rate != held),
        "truth moved while stuck"
    );
    assert_eq!(res(&run[k1 + 1]), 0.0, "released");

    let run = run_kind("sensor-bias", "value = 0.05");
    assert!(window(&run, k0, k1)
        .iter()
        .all(|r| (res(r) - 0.05).abs() < 1e-12));
    assert_eq!(res(&run[k0 - 1]), 0.0);

    let run = run_kind("sensor-gain", "gain = 1.5");
    assert!(window(&run, k0, k1)
        .iter()
        .all(|r| (r.yaw_rate_meas - 1.5 * r.yaw_rate).abs() < 1e-12));

    let run = run_kind("sensor-drift", "rate = 0.1");
    assert!(window(&run, k0, k1)
        .iter()
        .all(|r| (res(r) - 0.1 * (r.t - 1.0)).abs() < 1e-9));

    let run = run_kind("sensor-spike", "value = 0.3\nperiod_cycles = 100");
    for (i, r) in window(&run, k0, k1).iter().enumerate() {
        let want = if i % 100 == 0 { 0.3 } else { 0.0 };
        assert!(
            (res(r) - want).abs() < 1e-12,
            "cycle {}: {}",
            k0 + i,
            res(r)
        );
    }

    let run = run_kind("sensor-quantisation", "step = 0.01");
    assert!(window(&run, k0, k1)
        .iter()
        .all(|r| (r.yaw_rate_meas - (r.yaw_rate / 0.01).round() * 0.01).abs() < 1e-12));

    let run = run_kind("sensor-out-of-range", "value = 10.0");
    assert!(window(&run, k0, k1).iter().all(|r| r.yaw_rate_meas == 10.0));

    let run = run_kind("sensor-noise", "sigma = 0.02");
    let w: Vec<f64> = window(&run, k0, k1).iter().map(res).collect();
    let n = w.len() as f64;
    let mean = w.iter().sum::<f64>() / n;
    let sd = (w.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    assert!(mean.abs() < 4.0 * 0.02 / n.sqrt(), "mean {mean}");
    assert!((sd / 0.02 - 1.0).abs() < 0.15, "sd {sd}");
}

#[test]
fn every_actuator_fault_kind_has_its_specified_effect_on_the_motor() {
    // Front-wheel motor during the steering of the lane change, cycles 1500..1700. The first
    // cycle of the window is skipped: the motor models apply the fault over [t_k, t_k+1].
    let (k0, k1) = (1501usize, 1700usize);
    let set = ["driver=path-follow", "timing.mode=inprocess"];
    let run_kind = |kind: &str, extra: &str| {
        signals(&scenario(&fault(kind, "fw-motor", 1.5, 0.2, extra), &set))
    };
    let reference = signals(&scenario("", &set));
    assert!(
        window(&reference, k0, k1)
            .iter()
            .any(|r| r.v_w_applied.abs() > 1.0),
        "motor busy in the window"
    );
    assert!(window(&reference, k0, k1)
        .iter()
        .any(|r| r.fw_motor_torque.abs() > 0.5));

    let run = run_kind("motor-open-circuit", "");
    assert!(
        window(&run, k0 + 1, k1)
            .iter()
            .all(|r| r.fw_motor_torque == 0.0),
        "open circuit: no torque"
    );

    let run = run_kind("voltage-saturation", "limit = 1.0");
    assert!(window(&run, k0, k1)
        .iter()
        .all(|r| r.v_w_applied.abs() <= 1.0 + 1e-12));

    let run = run_kind("torque-limit", "limit = 0.5");
    assert!(window(&run, k0 + 1, k1)
        .iter()
        .all(|r| r.fw_motor_torque.abs() <= 0.5 + 1e-9));

    // Stuck shaft: the road wheels stay where they were, up to the compliance between motor
    // and rack, while in the fault-free run the wheels sweep through the second half of the
    // lane change.
    let run = run_kind("motor-stuck", "");
    let rw = |v: &[SignalRow]| {
        let w = window(v, k0, k1);
        let lo = w
            .iter()
            .map(|r| r.road_wheel_angle)
            .fold(f64::INFINITY, f64::min);
        let hi = w
            .iter()
            .map(|r| r.road_wheel_angle)
            .fold(f64::NEG_INFINITY, f64::max);
        hi - lo
    };
    let (stuck, free) = (rw(&run), rw(&reference));
    assert!(
        stuck < 0.1 * free,
        "stuck motor: road wheels moved {stuck} rad (free: {free} rad)"
    );
}

#[test]
fn faults_give_the_same_bits_in_lockstep_and_inprocess() {
    let faults = fault("sensor-noise", "yaw-rate", 0.2, 0.5, "sigma = 0.02")
        + &fault("message-loss", "sensors", 0.3, 0.5, "probability = 0.2")
        + &fault("message-delay", "sensors", 0.9, 0.1, "cycles = 3")
        + &fault(
            "bit-flip",
            "actuators",
            0.5,
            0.3,
            "probability = 0.1\nflips = 3",
        )
        + &fault("message-repeat", "driver", 1.0, 0.05, "")
        + &fault("motor-open-circuit", "sw-motor", 1.1, 0.05, "");
    let set = ["driver=path-follow", "duration_s=1.5", "seed=3"];
    let sc = scenario(&faults, &set);
    let run = |mode: Mode| {
        let opts = RunOptions {
            mode: Some(mode),
            keep_records: true,
            quiet: true,
            participant_exe: Some(env!("CARGO_BIN_EXE_sbw").into()),
            ..Default::default()
        };
        let o = engine::run(&sc, &opts).unwrap();
        assert!(o.abort_reason.is_none(), "{mode}: {:?}", o.abort_reason);
        o.records
            .iter()
            .map(SignalRow::from_record)
            .collect::<Vec<_>>()
    };
    let a = run(Mode::Inprocess);
    let b = run(Mode::Lockstep);
    assert_eq!(a.len(), b.len());
    for (ra, rb) in a.iter().zip(&b) {
        for (i, (x, y)) in ra.to_array().iter().zip(rb.to_array()).enumerate() {
            assert_eq!(
                x.to_bits(),
                y.to_bits(),
                "cycle {}: column {}",
                ra.cycle,
                SignalRow::COLUMNS[i]
            );
        }
    }
}

/// `compare_fault_free = true` makes a single run measure its fault's effect against the same
/// scenario without faults: the bundled sensor-dropout scenario reports a small but non-zero
/// lateral deviation (the car stays controllable) and detection within 3 cycles.
#[test]
fn single_run_compares_against_an_automatic_fault_free_run() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/sensor-dropout.toml"
    );
    let sc =
        Scenario::load(Path::new(path), &Overrides::default()).expect("bundled scenario loads");
    assert!(sc.compare_fault_free);
    let dir = std::env::temp_dir().join(format!("sbw_cmp_ref_{}", std::process::id()));
    let opts = RunOptions {
        mode: Some(Mode::Inprocess),
        run_dir: Some(dir.clone()),
        quiet: true,
        ..Default::default()
    };
    let o = engine::run(&sc, &opts).unwrap();
    assert!(o.abort_reason.is_none(), "{:?}", o.abort_reason);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let f = &summary["faults"][0];
    let dev = f["peak_lateral_deviation_m"]
        .as_f64()
        .expect("deviation vs reference reported");
    assert!(dev > 0.0 && dev < 0.5, "peak lateral deviation {dev} m");
    let latency = f["detection_latency_cycles"].as_u64().expect("detected");
    assert!(latency <= 3, "detected after {latency} cycles");
    let _ = std::fs::remove_dir_all(&dir);
}

/// An ECU crash during a *realtime* run, under both failure policies: with `restart` the run
/// completes and the crash is reported as detected within a few cycles; with `abort` the run
/// stops with a reason naming the ECU. In both cases no process of the run and no iceoryx2 file
/// of its prefix is left behind.
#[test]
fn ecu_crash_in_realtime_under_both_policies_leaves_nothing_behind() {
    use supervisor::faults::FailurePolicy;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/ecu-crash.toml");
    for policy in [FailurePolicy::Restart, FailurePolicy::Abort] {
        let ov = Overrides {
            set: vec!["duration_s=3.0".into()],
            ..Default::default()
        };
        let mut sc = Scenario::load(Path::new(path), &ov).expect("bundled scenario loads");
        sc.faults[0].policy = Some(policy);
        let prefix = format!("sbwtcr{}{}_", std::process::id(), policy as u8);
        let dir = std::env::temp_dir().join(format!("sbw_{prefix}"));
        let opts = RunOptions {
            mode: Some(Mode::Realtime),
            run_dir: Some(dir.clone()),
            recorder: Some(supervisor::recorder::RecorderOptions::campaign()),
            prefix: Some(bus_types::services::RunPrefix::new(&prefix).unwrap()),
            participant_exe: Some(env!("CARGO_BIN_EXE_sbw").into()),
            quiet: true,
            ..Default::default()
        };
        let o = engine::run(&sc, &opts).unwrap();
        match policy {
            FailurePolicy::Restart => {
                assert!(o.abort_reason.is_none(), "restart: {:?}", o.abort_reason);
                let summary: serde_json::Value = serde_json::from_str(
                    &std::fs::read_to_string(dir.join("summary.json")).unwrap(),
                )
                .unwrap();
                let f = &summary["faults"][0];
                let detected = f["detected_s"].as_f64().expect("crash detected");
                let start = f["start_s"].as_f64().unwrap();
                // "within a few cycles": 10 ms is ten 1 ms cycles, generous on a noisy VM.
                assert!(
                    detected - start <= 0.010,
                    "detected {detected} s, crash {start} s"
                );
            }
            FailurePolicy::Abort => {
                let why = o.abort_reason.clone().expect("abort policy stops the run");
                assert!(
                    why.contains("ecu"),
                    "abort reason should name the ECU: {why}"
                );
            }
            FailurePolicy::Continue => unreachable!("only abort and restart are run here"),
        }
        let leftovers: Vec<_> = ["/dev/shm", "/tmp/iceoryx2"]
            .iter()
            .flat_map(|d| walk(Path::new(d)))
            .filter(|p| p.to_string_lossy().contains(&prefix))
            .collect();
        assert!(
            leftovers.is_empty(),
            "{policy:?}: left behind {leftovers:?}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Every file below `dir` (empty if it does not exist).
fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            }
            out.push(p);
        }
    }
    out
}

/// `--keep-runs failed` keeps the run directory of the failing variant only; `--only ID`
/// runs one variant (with its reference) and keeps both with `--keep-runs`; an unknown id is
/// bad input. Through the CLI, as a user runs it.
#[test]
fn campaign_keeps_failed_runs_and_reruns_one_variant_by_id() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("two.toml");
    std::fs::write(
        &file,
        format!(
            r#"name = "two"
base = "{}"
set = ["duration_s=1.5", "timing.mode=inprocess"]
[[matrix.faults]]
kind = "sensor-dropout"
target = "yaw-rate"
start_s = 1.0
duration_s = 0.1
detect_within_cycles = 3
[[matrix.faults]]
kind = "babbling"
target = "sensors"
start_s = 1.0
duration_s = 0.01
detect_within_cycles = 3
"#,
            lane_change().display()
        ),
    )
    .unwrap();
    let sbw = env!("CARGO_BIN_EXE_sbw");
    let run = |args: &[&str]| {
        let o = std::process::Command::new(sbw)
            .arg("campaign")
            .arg(&file)
            .args(args)
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let listed: Vec<(String, String)> = {
        let (code, out, _) = run(&["--list"]);
        assert_eq!(code, Some(0));
        out.lines()
            .skip(1)
            .filter_map(|l| {
                let f: Vec<&str> = l.split('\t').collect();
                (f.len() == 4).then(|| (f[1].to_string(), f[3].to_string()))
            })
            .collect()
    };
    let id_of = |label: &str| {
        listed
            .iter()
            .find(|(_, l)| l.starts_with(label))
            .map(|(id, _)| id.clone())
            .unwrap_or_else(|| panic!("{label} in {listed:?}"))
    };

    let all = dir.path().join("all");
    let (code, _, err) = run(&[
        "--keep-runs",
        "failed",
        "--out",
        all.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    assert_eq!(
        code,
        Some(1),
        "the babbling variant fails (not detected): {err}"
    );
    let kept: Vec<String> = std::fs::read_dir(all.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(kept.len(), 1, "{kept:?}");
    assert!(kept[0].starts_with("babbling-sensors"), "{kept:?}");
    let kept_dir = all.join("runs").join(&kept[0]);
    assert!(kept_dir.join("signals.csv").exists());
    // A kept run is one to look at: its report and figures, linked from the campaign's page.
    assert!(kept_dir.join("report.html").is_file());
    assert!(kept_dir.join("plots/yaw_rate.png").is_file());
    let page = std::fs::read_to_string(all.join("report.html")).unwrap();
    assert!(
        page.contains(&format!("runs/{}/report.html", kept[0])),
        "the campaign report links the kept run's report"
    );
    // The kept directory comes from a second run after the verdict: the same bits as the
    // variant run alone and kept.
    let alone = dir.path().join("alone");
    let babbling = id_of("babbling-sensors");
    let (code, _, err) = run(&[
        "--only",
        &babbling,
        "--keep-runs",
        "--out",
        alone.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert_eq!(
        std::fs::read(kept_dir.join("signals.csv")).unwrap(),
        std::fs::read(alone.join("runs").join(&kept[0]).join("signals.csv")).unwrap(),
        "kept run and the variant alone: the same signals"
    );

    let one = dir.path().join("one");
    let id = id_of("sensor-dropout-yaw-rate");
    let (code, _, err) = run(&["--only", &id, "--keep-runs", "--out", one.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{err}");
    let rows = supervisor::campaign::read_rows(&one.join("results.csv")).unwrap();
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0].variant_id, id);
    // The same row as in the whole campaign's table, but for the wall time.
    let whole = supervisor::campaign::read_rows(&all.join("results.csv")).unwrap();
    let same = whole.iter().find(|r| r.variant_id == id).unwrap();
    assert_eq!(
        rows[0].peak_lateral_deviation_m.map(f64::to_bits),
        same.peak_lateral_deviation_m.map(f64::to_bits)
    );
    assert_eq!(
        rows[0].detected_s.map(f64::to_bits),
        same.detected_s.map(f64::to_bits)
    );
    assert_eq!(
        std::fs::read_dir(one.join("runs")).unwrap().count(),
        2,
        "variant and reference"
    );

    let (code, _, err) = run(&[
        "--only",
        "0000000000000000",
        "--out",
        dir.path().join("x").to_str().unwrap(),
    ]);
    assert_eq!(code, Some(2));
    assert!(err.contains("no variant 0000000000000000"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}
