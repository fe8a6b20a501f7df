//! Tests of the run directory a [`Recorder`] leaves, end to end: the files read back with
//! independent readers (the `csv` crate, `serde_json`, the `mcap` crate's reader, headless
//! Chromium when installed), the summary and criteria verdicts as `finish` writes them, the
//! figures and report it draws, and the writer's behaviour under drops, crashes and reruns.

use super::*;
use crate::report::{plot_command_to, REFERENCE_PATH_FILE};
use crate::rows::{
    read_signals_csv, read_signals_csv_every, read_timing_csv, SignalLayout, TimingLayout,
};
use crate::timing::{ParticipantTiming, Percentiles, TimingReport};
use bus_types::{ParticipantId, TimingFlag};
use std::collections::BTreeMap;

const PERIOD_NS: u64 = 1_000_000;
/// A plausible CLOCK_MONOTONIC origin, so stamps look like a real run's.
const T0_NS: u64 = 5_000_000_000_000;
const V: f64 = 27.5; // forward speed [m/s]
const R: f64 = 0.25; // yaw rate [rad/s]

fn meta(name: &str, mode: &str, toml: &str) -> RunMeta {
    RunMeta {
        scenario_name: name.into(),
        scenario_toml: toml.into(),
        mode: crate::mode::Mode::from_name(mode).expect("a mode name"),
        seed: 7,
        period_us: 1000,
        duration_s: 1.0,
        timing_layout: TimingLayout::default(),
        signal_layout: SignalLayout::default(),
    }
}

fn quiet(o: RecorderOptions) -> RecorderOptions {
    RecorderOptions {
        progress: false,
        ..o
    }
}

/// Cycle k of a steady circular turn (x = V/R sin(Rt), y = V/R (1 - cos(Rt)), ay = V R),
/// stamped as a real-time run would be, with a few awkward numbers mixed in.
fn synth(k: u64) -> CycleRecord {
    let t = k as f64 * 1e-3;
    let psi = R * t;
    let mut c = CycleRecord::default();
    c.tick.payload = bus_types::Tick::step(k, PERIOD_NS);
    c.tick.payload.release_time_ns = T0_NS + k * PERIOD_NS;
    c.tick
        .seal(ParticipantId::Supervisor, k, k, T0_NS + k * PERIOD_NS + 500);
    let tr = &mut c.truth.sample.payload;
    tr.time_s = t;
    tr.x_m = V / R * psi.sin();
    tr.y_m = V / R * (1.0 - psi.cos());
    tr.psi_rad = psi;
    tr.vx_m_s = V;
    tr.vy_m_s = -0.1 * (k as f64).sqrt();
    tr.yaw_rate_rad_s = R;
    tr.ay_m_s2 = V * R;
    tr.roll_rad = 0.1 + 0.2; // 0.30000000000000004
    tr.driver_torque_nm = 1e-300 * k as f64;
    tr.steer_wheel_angle_rad = -0.0;
    tr.sw_motor_torque_nm = (t * 7.0).sin() * 0.4;
    tr.fw_motor_torque_nm = f64::MIN_POSITIVE / 3.0; // subnormal
    tr.aligning_torque_nm = std::f64::consts::PI * 1e17;
    c.truth
        .sample
        .seal(ParticipantId::Plant, k, k, T0_NS + k * PERIOD_NS + 40_000);
    c.truth.receive_time_ns = T0_NS + k * PERIOD_NS + 45_000;
    c.truth.checksum_ok = c.truth.sample.checksum_ok();
    c.sensors.sample.payload.yaw_rate_rad_s = R;
    c.sensors.sample.payload.valid_mask = bus_types::faults::SensorChannel::ALL_VALID;
    c.sensors
        .sample
        .seal(ParticipantId::Plant, k, k, T0_NS + k * PERIOD_NS + 40_000);
    c.sensors.receive_time_ns = T0_NS + k * PERIOD_NS + 46_000;
    c.sensors.checksum_ok = c.sensors.sample.checksum_ok();
    c.driver.sample.payload.driver_torque_nm = 2.0 * (t * 3.0).sin();
    c.driver
        .sample
        .seal(ParticipantId::Driver, k, k, T0_NS + k * PERIOD_NS + 30_000);
    c.driver.receive_time_ns = T0_NS + k * PERIOD_NS + 35_000;
    c.driver.checksum_ok = c.driver.sample.checksum_ok();
    let ac = &mut c.actuators.sample.payload;
    ac.yaw_rate_ref_rad_s = R;
    ac.ecu_state = 1;
    ac.sw_motor_voltage_v = 0.5;
    c.actuators
        .sample
        .seal(ParticipantId::Ecu, k, k, T0_NS + k * PERIOD_NS + 80_000);
    c.actuators.receive_time_ns = T0_NS + k * PERIOD_NS + 85_000;
    c.actuators.checksum_ok = c.actuators.sample.checksum_ok();
    // The built-in participants in record order: driver, plant, ecu.
    let topology = crate::topology::Topology::default();
    let index = |name: &str| topology.participants().iter().position(|p| p.name == name);
    for (i, p) in topology.participants().iter().enumerate() {
        c.timing[i] = bus_types::TimingRecord {
            cycle: k,
            wake_time_ns: T0_NS + k * PERIOD_NS + 20_000 + i as u64,
            wake_latency_ns: 20_000 + (k % 17) * 1000 + i as u64 * 333,
            exec_ns: 5_000 + i as u64 * 1000,
            e2e_latency_ns: if Some(i) == index("plant") { 45_000 } else { 0 },
            input_wait_ns: 1_000 * i as u64,
            start_latency_ns: 21_000 + (k % 17) * 1000 + i as u64 * 333,
            participant: p.code,
            flags: TimingFlag::TimerWake.code()
                | if k == 100 && Some(i) == index("ecu") {
                    TimingFlag::DeadlineMiss.code()
                } else {
                    0
                },
        };
    }
    c.host_wake_latency_ns = 18_000 + (k % 13) * 700;
    c
}

fn timing_report(misses: u64) -> TimingReport {
    let p = Percentiles {
        p50: 20.0,
        p99: 30.0,
        p999: 35.0,
        max: 40.0,
    };
    let mut participants = BTreeMap::new();
    for n in ["driver", "plant", "ecu"] {
        participants.insert(
            n.to_string(),
            ParticipantTiming {
                wake_latency_us: Some(p),
                timer_wakes: 1000,
                input_wait_us: Some(p),
                start_latency_us: Some(p),
                exec_us: Some(p),
                deadline_misses: if n == "ecu" { misses } else { 0 },
                ..Default::default()
            },
        );
    }
    TimingReport {
        host_baseline_pre: None,
        host_baseline: Some(crate::timing::HostBaseline {
            merged: crate::timing::ProbeFigures {
                wake_latency_us: Some(p),
                samples: 1000,
                late_wakeups: 0,
                stalled_periods: 0,
            },
            duration_s: 1.0,
            cpus: BTreeMap::new(),
        }),
        participants,
        e2e_latency_us: Some(p),
    }
}

fn inputs(cycles: u64) -> SummaryInputs {
    SummaryInputs {
        result: crate::abort::RunResult::Ok,
        cycles,
        timing: timing_report(1),
        timing_label: Some("SCHED_FIFO 80 (test)".into()),
        ..Default::default()
    }
}

/// Runs `n` synthetic cycles through a recorder and finishes it.
fn run(dir: &Path, n: u64, toml: &str, opts: RecorderOptions) -> RunData {
    let mut rec =
        Recorder::start_with(dir, &meta("circle", "realtime", toml), quiet(opts)).unwrap();
    rec.record_event(FaultEvent {
        cycle: 50,
        time_s: 0.05,
        event: "injected".into(),
        kind: "sensor-dropout".into(),
        target: "yaw-rate".into(),
        detail: String::new(),
    });
    for k in 0..n {
        rec.record(&synth(k));
    }
    rec.finish(inputs(n)).unwrap()
}

#[test]
fn signals_csv_has_the_contract_columns_and_round_trips_every_bit() {
    //! The CSV is the main interface for notebooks: names, order, row count and exact values.
    let dir = tempfile::tempdir().unwrap();
    let n = 1234;
    let data = run(
        dir.path(),
        n,
        "",
        RecorderOptions {
            mcap: false,
            plots: false,
            report: false,
            ..Default::default()
        },
    );
    let mut rd = ::csv::Reader::from_path(dir.path().join("signals.csv")).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(&header[..23], &rows::CONTRACT_SIGNAL_COLUMNS[..]);
    assert_eq!(header, SignalRow::COLUMNS);
    let mut count = 0u64;
    for (k, r) in rd.records().enumerate() {
        let r = r.unwrap();
        let expect = SignalRow::from_record(&synth(k as u64)).to_array();
        for (i, field) in r.iter().enumerate() {
            let v: f64 = field.parse().unwrap();
            assert_eq!(
                v.to_bits(),
                expect[i].to_bits(),
                "row {k} column {}: {field}",
                header[i]
            );
        }
        count += 1;
    }
    assert_eq!(count, n);
    assert_eq!(data.signals.len() as u64, n);
    assert_eq!(data.signals[77], SignalRow::from_record(&synth(77)));
    // Units: SI, e.g. ay = V R in m/s^2 and angles in rad.
    assert_eq!(data.signals[10].ay, V * R);
    assert_eq!(data.signals[1000].psi, R * 1.0);
    // timing.csv: one row per cycle, microseconds.
    let timing = read_timing_csv(&dir.path().join("timing.csv")).unwrap();
    assert_eq!(timing.len() as u64, n);
    let (plant, ecu) = (
        timing.layout.index_of("plant").unwrap(),
        timing.layout.index_of("ecu").unwrap(),
    );
    assert_eq!(timing[100].participants[ecu].deadline_miss, 1.0);
    assert_eq!(timing[100].participants[plant].deadline_miss, 0.0);
    assert_eq!(
        timing[5].participants[plant].wake_latency_us,
        (20_000.0 + 5000.0 + 333.0) / 1000.0
    );
    assert_eq!(timing[5].e2e_latency_us, 45.0);
    // Integer nanoseconds print as exact decimal microseconds (no 25.333000000000002).
    let text = std::fs::read_to_string(dir.path().join("timing.csv")).unwrap();
    let line6: Vec<&str> = text.lines().nth(6).unwrap().split(',').collect();
    let col = TimingLayout::default()
        .columns()
        .iter()
        .position(|c| c.0 == "plant_wake_latency_us")
        .unwrap();
    assert_eq!(line6[col], "25.333");
    assert_eq!(
        timing[5].host_wake_latency_us,
        (18_000.0 + 5.0 * 700.0) / 1000.0
    );
}

#[test]
fn summary_json_has_the_contract_keys() {
    let dir = tempfile::tempdir().unwrap();
    run(
        dir.path(),
        300,
        "",
        RecorderOptions {
            mcap: false,
            plots: false,
            report: false,
            ..Default::default()
        },
    );
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    for k in [
        "scenario",
        "mode",
        "seed",
        "cycles",
        "period_us",
        "result",
        "abort_reason",
        "timing",
        "faults",
        "metrics",
    ] {
        assert!(s.get(k).is_some(), "summary.json lacks {k}");
    }
    assert_eq!(s["scenario"], "circle");
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["seed"], 7);
    assert_eq!(s["cycles"], 300);
    assert_eq!(s["period_us"], 1000);
    assert_eq!(s["result"], "ok");
    assert!(s["abort_reason"].is_null());
    for q in ["p50", "p99", "p999", "max"] {
        assert!(s["timing"]["host_baseline"]["wake_latency_us"][q].is_number());
        assert!(s["timing"]["e2e_latency_us"][q].is_number());
    }
    for p in ["driver", "plant", "ecu"] {
        assert!(s["timing"][p]["wake_latency_us"]["p99"].is_number());
        assert!(s["timing"][p]["exec_us"]["max"].is_number());
        assert!(s["timing"][p]["deadline_misses"].is_u64());
    }
    assert!(s["faults"].is_array());
    for m in [
        "rms_yaw_rate_error",
        "max_abs_yaw_rate_error",
        "max_abs_ay",
        "max_lateral_deviation_m",
        "max_sw_motor_torque_nm",
        "max_fw_motor_torque_nm",
    ] {
        assert!(
            s["metrics"][m].is_number(),
            "metric {m}: {}",
            s["metrics"][m]
        );
    }
    assert_eq!(s["metrics"]["max_abs_ay"].as_f64().unwrap(), V * R);
    assert_eq!(s["recorder"]["dropped_records"], 0);
    assert_eq!(s["timing_label"], "SCHED_FIFO 80 (test)");
}

/// Reads every message of an MCAP file: (topic, log_time, publish_time, body decoded to JSON).
fn read_mcap(bytes: &[u8], lenient: bool) -> Vec<(String, u64, u64, Value)> {
    let stream = if lenient {
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
            .unwrap()
    } else {
        mcap::MessageStream::new(bytes).unwrap()
    };
    let mut out = Vec::new();
    for m in stream {
        match m {
            Ok(m) => out.push((m.channel.topic.clone(), m.log_time, m.publish_time, {
                let schema = m
                    .channel
                    .schema
                    .as_ref()
                    .expect("every channel has a schema");
                assert_eq!(schema.encoding, "ros2msg");
                assert_eq!(m.channel.message_encoding, "cdr");
                mcap_rec::decode_cdr(std::str::from_utf8(&schema.data).unwrap(), &m.data).unwrap()
            })),
            Err(e) if lenient => {
                let _ = e; // an unfinished file ends in a torn record
                break;
            }
            Err(e) => panic!("mcap read error: {e}"),
        }
    }
    out
}

#[test]
fn mcap_has_every_sample_with_stamps_and_the_scenario() {
    //! The recording must be complete and ordered, or Foxglove and scripts mislead.
    let dir = tempfile::tempdir().unwrap();
    let n = 1050; // not a multiple of the flush interval
    let toml = "name = \"circle\"\n[criteria]\nmax_abs_ay_m_s2 = 10.0\n";
    run(
        dir.path(),
        n,
        toml,
        RecorderOptions {
            plots: false,
            report: false,
            ..Default::default()
        },
    );
    let bytes = std::fs::read(dir.path().join("recording.mcap")).unwrap();
    let msgs = read_mcap(&bytes, false);
    let mut per: BTreeMap<String, Vec<(u64, u64, Value)>> = BTreeMap::new();
    for (t, l, p, v) in msgs {
        per.entry(t).or_default().push((l, p, v));
    }
    let topics = mcap_rec::topics(&meta("x", "lockstep", ""));
    for topic in &topics[..8] {
        let m = &per[topic.as_str()];
        assert_eq!(m.len() as u64, n, "{topic}");
        assert!(
            m.windows(2).all(|w| w[0].0 <= w[1].0),
            "{topic}: log_time not monotonic"
        );
        assert!(
            m.windows(2).all(|w| w[0].1 <= w[1].1),
            "{topic}: publish_time not monotonic"
        );
    }
    assert_eq!(per["/faults"].len(), 1);
    assert_eq!(per["/faults"][0].2["kind"], "sensor-dropout");
    // log_time = receive stamp, publish_time = publish stamp, body carries both.
    let (log, publ, body) = &per["/truth"][500];
    assert_eq!(*log, T0_NS + 500 * PERIOD_NS + 45_000);
    assert_eq!(*publ, T0_NS + 500 * PERIOD_NS + 40_000);
    assert_eq!(body["stamp"]["cycle"], 500);
    assert_eq!(body["stamp"]["checksum_ok"], true);
    assert_eq!(body["receive_time_ns"], T0_NS + 500 * PERIOD_NS + 45_000);
    assert_eq!(body["ay_m_s2"].as_f64().unwrap(), V * R);
    assert_eq!(per["/actuators"][3].2["ecu_state"], 1);
    assert_eq!(
        per["/timing/ecu"][100].2["flags"],
        TimingFlag::DeadlineMiss.code() | TimingFlag::TimerWake.code()
    );
    // Metadata: the scenario as run, and the summary.
    let mut scenario = None;
    let mut summary = None;
    for r in mcap::read::LinearReader::new(&bytes).unwrap() {
        if let mcap::records::Record::Metadata(m) = r.unwrap() {
            match m.name.as_str() {
                "scenario" => scenario = Some(m.metadata),
                "summary" => summary = Some(m.metadata),
                _ => {}
            }
        }
    }
    let scenario = scenario.expect("scenario metadata");
    assert_eq!(scenario["scenario_toml"], toml);
    assert_eq!(scenario["mode"], "realtime");
    let summary: Value =
        serde_json::from_str(&summary.expect("summary metadata")["summary_json"]).unwrap();
    assert_eq!(summary["cycles"], n);
    // Indexed summary agrees with the stream.
    let s = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("summary section");
    let stats = s.stats.expect("statistics");
    assert_eq!(stats.message_count, 8 * n + 1);
}

#[test]
fn inprocess_mcap_uses_simulated_time_where_no_clock_was_read() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recorder::start_with(
        dir.path(),
        &meta("x", "inprocess", ""),
        quiet(RecorderOptions::for_mode(crate::mode::Mode::Inprocess)),
    )
    .unwrap();
    for k in 0..250 {
        let mut c = CycleRecord::default();
        c.tick.payload = bus_types::Tick::step(k, PERIOD_NS);
        rec.record(&c);
    }
    rec.finish(SummaryInputs {
        result: crate::abort::RunResult::Ok,
        cycles: 250,
        ..Default::default()
    })
    .unwrap();
    let msgs = read_mcap(
        &std::fs::read(dir.path().join("recording.mcap")).unwrap(),
        false,
    );
    let truth: Vec<_> = msgs.iter().filter(|m| m.0 == "/truth").collect();
    assert_eq!(truth.len(), 250);
    assert_eq!(truth[123].1, 123 * PERIOD_NS);
    assert_eq!(truth[123].2, 123 * PERIOD_NS);
}

#[test]
fn failed_criterion_aborts_the_run_and_names_the_criterion() {
    let dir = tempfile::tempdir().unwrap();
    // V R = 6.875 m/s^2; the synthetic run has one deadline miss (timing_report(1)).
    let toml = "[criteria]\nmax_abs_ay_m_s2 = 6.0\nmax_deadline_misses = 1\nmin_distance_m = 1.0\n";
    let opts = RecorderOptions {
        mcap: false,
        plots: false,
        report: false,
        ..Default::default()
    };
    let data = run(dir.path(), 200, toml, opts);
    assert_eq!(data.result, crate::abort::RunResult::Failed);
    let reason = data.abort_reason.clone().unwrap();
    assert!(reason.contains("max_abs_ay_m_s2"), "{reason}");
    assert!(!reason.contains("max_deadline_misses"), "{reason}");
    let s = &data.summary;
    assert_eq!(s["result"], "failed");
    assert_eq!(s["criteria"]["max_abs_ay_m_s2"]["passed"], false);
    assert_eq!(
        s["criteria"]["max_abs_ay_m_s2"]["value"].as_f64().unwrap(),
        V * R
    );
    assert_eq!(
        s["criteria"]["max_abs_ay_m_s2"]["limit"].as_f64().unwrap(),
        6.0
    );
    assert_eq!(s["criteria"]["max_deadline_misses"]["passed"], true);
    assert_eq!(
        s["criteria"]["max_deadline_misses"]["value"]
            .as_f64()
            .unwrap(),
        1.0
    );
    // 0.2 s at 27.5 m/s.
    assert_eq!(s["criteria"]["min_distance_m"]["passed"], true);

    let dir2 = tempfile::tempdir().unwrap();
    let data = run(
        dir2.path(),
        200,
        "[criteria]\nmax_abs_ay_m_s2 = 7.0\nmax_deadline_misses = 0\n",
        opts,
    );
    assert_eq!(data.result, crate::abort::RunResult::Failed);
    assert!(data.abort_reason.unwrap().contains("max_deadline_misses"));

    let dir3 = tempfile::tempdir().unwrap();
    let data = run(
        dir3.path(),
        200,
        "[criteria]\nmax_abs_ay_m_s2 = 7.0\n",
        opts,
    );
    assert!(data.passed());
    assert!(data.abort_reason.is_none());
}

#[test]
fn engine_abort_reason_comes_first_and_is_kept() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recorder::start_with(
        dir.path(),
        &meta("x", "lockstep", "[criteria]\nmax_abs_ay_m_s2 = 1.0\n"),
        quiet(RecorderOptions::campaign()),
    )
    .unwrap();
    for k in 0..10 {
        rec.record(&synth(k));
    }
    let data = rec
        .finish(SummaryInputs {
            result: crate::abort::RunResult::Aborted,
            abort_reason: Some("the ECU process died".into()),
            cycles: 10,
            ..Default::default()
        })
        .unwrap();
    let reason = data.abort_reason.unwrap();
    assert!(reason.starts_with("the ECU process died"), "{reason}");
    assert!(reason.contains("max_abs_ay_m_s2"));
}

#[test]
fn unwritable_run_directory_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain-file");
    std::fs::write(&file, "x").unwrap();
    let err = Recorder::start(&file.join("run"), &meta("x", "inprocess", ""))
        .err()
        .unwrap();
    let msg = format!("{err:#}");
    assert!(msg.contains("cannot create the run directory"), "{msg}");
}

#[test]
fn a_crash_mid_run_leaves_files_that_parse_up_to_the_last_full_row() {
    //! The recorder's thread is never stopped and the MCAP never finished (as after SIGKILL).
    let dir = tempfile::tempdir().unwrap();
    let n = 777;
    let mut rec = Recorder::start_with(
        dir.path(),
        &meta("x", "realtime", ""),
        quiet(RecorderOptions::default()),
    )
    .unwrap();
    for k in 0..n {
        rec.record(&synth(k));
    }
    // Wait (no timing assertion) until the rows are written and the writer's idle flush has
    // closed the last MCAP chunk.
    let flushed = |r: &Recorder| r.shared.flushed.load(std::sync::atomic::Ordering::Acquire);
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while (rec.written() < n || flushed(&rec) < n) && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert_eq!(rec.written(), n);
    assert_eq!(flushed(&rec), n);
    std::mem::forget(rec);
    let rows = read_signals_csv(&dir.path().join("signals.csv")).unwrap();
    assert_eq!(rows.len() as u64, n);
    assert_eq!(rows[n as usize - 1], SignalRow::from_record(&synth(n - 1)));
    assert_eq!(
        read_timing_csv(&dir.path().join("timing.csv"))
            .unwrap()
            .len() as u64,
        n
    );
    let bytes = std::fs::read(dir.path().join("recording.mcap")).unwrap();
    assert!(mcap::Summary::read(&bytes).is_err() || mcap::Summary::read(&bytes).unwrap().is_none());
    let msgs = read_mcap(&bytes, true);
    let truth = msgs.iter().filter(|m| m.0 == "/truth").count() as u64;
    assert_eq!(truth, n);
    // A torn last line (the write interrupted mid-row) is ignored, the rest kept.
    let mut text = std::fs::read_to_string(dir.path().join("signals.csv")).unwrap();
    text.push_str("0.778,1.5,2");
    std::fs::write(dir.path().join("torn.csv"), &text).unwrap();
    assert_eq!(
        read_signals_csv(&dir.path().join("torn.csv"))
            .unwrap()
            .len() as u64,
        n
    );
    // A malformed row in the middle is an error naming the line.
    let bad = text.replacen("\n0.001,", "\nxyz,", 1);
    std::fs::write(dir.path().join("bad.csv"), bad).unwrap();
    let e = read_signals_csv(&dir.path().join("bad.csv"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 3"), "{e}");
}

#[test]
fn dropping_the_recorder_without_finish_keeps_every_record() {
    let dir = tempfile::tempdir().unwrap();
    {
        let mut rec = Recorder::start_with(
            dir.path(),
            &meta("x", "realtime", ""),
            quiet(RecorderOptions::default()),
        )
        .unwrap();
        for k in 0..321 {
            rec.record(&synth(k));
        }
    }
    assert_eq!(
        read_signals_csv(&dir.path().join("signals.csv"))
            .unwrap()
            .len(),
        321
    );
    let msgs = read_mcap(
        &std::fs::read(dir.path().join("recording.mcap")).unwrap(),
        false,
    );
    assert_eq!(msgs.iter().filter(|m| m.0 == "/tick").count(), 321);
    assert!(!dir.path().join("summary.json").exists());
}

#[test]
fn full_run_writes_plots_and_a_self_contained_report() {
    let dir = tempfile::tempdir().unwrap();
    let toml =
        "name = \"circle\"\n# <script>alert(1)</script>\n[criteria]\nmax_abs_ay_m_s2 = 10.0\n";
    let mut rec = Recorder::start_with(
        dir.path(),
        &meta("circle", "realtime", toml),
        quiet(RecorderOptions::default()),
    )
    .unwrap();
    for k in 0..1500 {
        rec.record(&synth(k));
    }
    let mut si = inputs(1500);
    si.reference_path = Some(vec![[0.0, 0.0], [50.0, 3.0]]);
    let data = rec.finish(si).unwrap();
    assert!(data.warnings.is_empty(), "{:?}", data.warnings);
    let plots: Vec<String> = std::fs::read_dir(dir.path().join("plots"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png"))
        .collect();
    for f in [
        "driver_torque.png",
        "yaw_rate.png",
        "path.png",
        "steering_feel.png",
        "wake_latency_hist.png",
        "latency_ccdf.png",
    ] {
        assert!(plots.iter().any(|p| p == f), "{f} missing from {plots:?}");
    }
    let png = std::fs::read(dir.path().join("plots/yaw_rate.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(dir.path().join(REFERENCE_PATH_FILE).is_file());
    let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert_eq!(html.matches("<img class=\"plot\"").count(), plots.len());
    assert!(html.contains("data:image/png;base64,iVBORw0KGgo")); // PNG signature in base64
    assert!(
        !html.contains("src=\"http"),
        "report must not load external resources"
    );
    assert!(
        !html.contains("<script>alert"),
        "scenario text must be escaped"
    );
    assert!(html.contains("max_abs_ay_m_s2"));
    chromium_shows_figures(&dir.path().join("report.html"), plots.len());

    // `sbw plot RUN_DIR` redraws; several runs overlay into a directory of their own.
    std::fs::remove_dir_all(dir.path().join("plots")).unwrap();
    plot_command_to(&[dir.path().to_path_buf()], None).unwrap();
    assert!(dir.path().join("plots/yaw_rate.png").is_file());
    assert!(dir.path().join("plots/path.png").is_file());
    let other = tempfile::tempdir().unwrap();
    run(
        other.path(),
        800,
        "",
        RecorderOptions {
            mcap: false,
            plots: false,
            report: false,
            ..Default::default()
        },
    );
    let out = plot_command_to(
        &[dir.path().to_path_buf(), other.path().to_path_buf()],
        None,
    )
    .unwrap();
    // A directory of its own beside the first run, named after the runs; a second
    // comparison goes into another new one, and an occupied --out is refused.
    let name = |d: &tempfile::TempDir| d.path().file_name().unwrap().to_string_lossy().into_owned();
    let parent = dir.path().parent().unwrap();
    let expected = parent.join(format!("compare-{}-vs-{}", name(&dir), name(&other)));
    let cleanup = RemoveOnDrop(vec![
        expected.clone(),
        expected.with_file_name(format!(
            "{}-2",
            expected.file_name().unwrap().to_string_lossy()
        )),
    ]);
    assert_eq!(out, expected);
    let again = plot_command_to(
        &[dir.path().to_path_buf(), other.path().to_path_buf()],
        None,
    )
    .unwrap();
    assert_eq!(again, cleanup.0[1]);
    let before = std::fs::read(out.join("metrics.csv")).unwrap();
    let e = plot_command_to(
        &[other.path().to_path_buf(), dir.path().to_path_buf()],
        Some(&out),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("exists and is not empty"), "{e}");
    assert_eq!(std::fs::read(out.join("metrics.csv")).unwrap(), before);
    assert!(out.join("yaw_rate.png").is_file());
    assert!(!out.join("wake_latency_hist.png").exists());
    let table = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 3);
    assert!(lines[0].starts_with("run,label,scenario,mode,result,rms_yaw_rate_error,"));
    let ay_col = lines[0].split(',').position(|c| c == "max_abs_ay").unwrap();
    for l in &lines[1..] {
        assert_eq!(
            l.split(',').nth(ay_col).unwrap().parse::<f64>().unwrap(),
            V * R
        );
    }
    // The comparison's page: both runs, each line style named, every overlay that was
    // drawn embedded and linked (none that was not), the first run's own report linked.
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    let title = format!("{} vs {}", name(&dir), name(&other));
    assert!(page.contains(&format!("<title>sbw plot: {title}</title>")));
    let runs_table = &page[page.find("<table id=\"runs\">").unwrap()..];
    let runs_table = &runs_table[..runs_table.find("</table>").unwrap()];
    assert_eq!(runs_table.matches("<tr><td>").count(), 2);
    for (d, style) in [(&dir, "blue, solid"), (&other, "red, dashed")] {
        let row = runs_table
            .split("<tr><td>")
            .find(|r| r.starts_with(&format!("{}</td>", name(d))))
            .unwrap_or_else(|| panic!("no row of {}", name(d)));
        assert!(row.contains(style), "{row}");
        assert!(row.contains("<td>circle</td>"), "the scenario: {row}");
    }
    let pngs: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png"))
        .collect();
    assert!(!pngs.is_empty());
    assert_eq!(page.matches("<figure id=\"fig-").count(), pngs.len());
    assert_eq!(page.matches("<img class=\"plot\"").count(), pngs.len());
    for p in &pngs {
        let b64 = crate::report::html::base64(&std::fs::read(out.join(p)).unwrap());
        assert!(page.contains(&b64), "{p} embedded");
        assert!(page.contains(&format!("<a href=\"{p}\">")), "{p} linked");
    }
    assert!(
        !page.contains("wake_latency_hist.png"),
        "not drawn: not shown"
    );
    let href = format!("../{}/report.html", name(&dir));
    assert!(page.contains(&format!("<a href=\"{href}\">")), "{href}");
    assert!(out.join(&href).is_file());
    assert_eq!(
        page.matches("/report.html\">").count(),
        1,
        "the other run has none"
    );
    // Metrics side by side with units in words, rounded for people (ay = 6.875 m/s^2).
    let ay = page
        .lines()
        .find(|l| l.contains("<code>max_abs_ay</code>"))
        .unwrap();
    assert!(ay.contains("m/s²"), "{ay}");
    assert_eq!(ay.matches("<td>6.875</td>").count(), 2, "{ay}");
    assert!(!page.contains("src=\"http"));
    chromium_shows_figures(&out.join("report.html"), pngs.len());
}

#[test]
fn the_report_lists_only_the_files_the_run_left_and_reads_as_words() {
    //! No MCAP, no plots kept: the page must not list them; its tables must pass the
    //! reader's checks on a real summary (the synthetic run's awkward numbers included).
    let dir = tempfile::tempdir().unwrap();
    let toml =
        "name = \"circle\"\n[criteria]\nmax_abs_ay_m_s2 = 10.0\nrms_yaw_rate_error_rad_s = 0.3\n";
    let data = run(
        dir.path(),
        400,
        toml,
        RecorderOptions {
            mcap: false,
            plots: false,
            ..Default::default()
        },
    );
    assert!(!dir.path().join("plots").exists());
    let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    let listed: Vec<String> = crate::report::tests::table_cells(&html, "files")
        .unwrap()
        .into_iter()
        .map(|r| r[0].0.clone())
        .collect();
    for f in &listed {
        let on_disk = dir.path().join(f.trim_end_matches('/'));
        assert!(on_disk.exists(), "{f} listed but not on disk: {listed:?}");
    }
    for f in ["signals.csv", "timing.csv", "summary.json", "report.html"] {
        assert!(listed.iter().any(|l| l == f), "{f} missing: {listed:?}");
    }
    let cycles = data.summary["cycles"].to_string();
    crate::report::tests::check_tables_for_a_reader(&html, &[&cycles]);
    assert!(!html.contains("fault-free-note"));
}

#[test]
fn a_fault_run_with_its_fault_free_run_says_so_on_its_figures() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recorder::start_with(
        dir.path(),
        &meta("circle", "inprocess", "name = \"circle\"\n"),
        quiet(RecorderOptions {
            mcap: false,
            ..Default::default()
        }),
    )
    .unwrap();
    assert!(rec.draws_figures());
    let clean: Vec<SignalRow> = (0..300)
        .map(|k| SignalRow::from_record(&synth(k)))
        .collect();
    rec.set_fault_free(clean.into());
    for k in 0..300 {
        rec.record(&synth(k));
    }
    let data = rec.finish(inputs(300)).unwrap();
    assert!(data.warnings.is_empty(), "{:?}", data.warnings);
    let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(html.contains("id=\"fault-free-note\""));
    for f in crate::report::plots::FAULT_FREE_FIGURES {
        let fig = &html[html.find(&format!("<figure id=\"fig-{f}\"")).unwrap()..];
        let caption = &fig[..fig.find("</figure>").unwrap()];
        assert!(caption.contains("with the fault-free run"), "{f}");
    }
    let driver = &html[html.find("<figure id=\"fig-driver_torque.png\"").unwrap()..];
    assert!(!driver[..driver.find("</figure>").unwrap()].contains("fault-free"));
}

/// The browser the way `.ci/run` finds it: `chromium` on PATH (Debian's package).
fn find_chromium() -> Option<std::path::PathBuf> {
    crate::topology::find_program("chromium")
}

/// Opens the report in headless Chromium and checks that every figure decoded (the page's
/// script writes the count into `#figures-status`). Without a browser the check is skipped
/// with a note on a developer's machine, and fails under CI (`CI=true`), where `.ci/run`
/// installs it: a skipped check must never pass as a passed one there.
fn chromium_shows_figures(report: &Path, expected: usize) {
    let Some(chromium) = find_chromium() else {
        let ci = std::env::var("CI").is_ok_and(|v| v == "true" || v == "1");
        assert!(
            !ci,
            "CI=true but no `chromium` on PATH: the report rendering check cannot run (.ci/run installs Debian's chromium)"
        );
        eprintln!(
            "note: no `chromium` on PATH; report rendering check skipped (it fails under CI=true)"
        );
        return;
    };
    let profile = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(&chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--virtual-time-budget=10000",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg("--dump-dom")
        .arg(format!("file://{}", report.display()))
        .output()
        .expect("run chromium");
    let dom = String::from_utf8_lossy(&out.stdout);
    let needle = format!("data-shown=\"{expected}\"");
    assert!(
        expected > 0 && dom.contains(&needle),
        "chromium did not show {expected} figures; status: {:?}; stderr: {}",
        dom.find("figures-status")
            .map(|i| &dom[i..(i + 120).min(dom.len())]),
        String::from_utf8_lossy(&out.stderr)
    );
    let widths = dom.matches("data-width=\"1100\"").count();
    assert_eq!(widths, expected, "every figure decodes at its full width");
}

#[test]
fn progress_line_reports_cycles_misses_and_worst_latency() {
    #[derive(Clone, Default)]
    struct Sink(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);
    impl std::io::Write for Sink {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    let sink = Sink::default();
    let p = Progress::start_on(Some(200), 1e-3, Box::new(sink.clone()));
    for k in 0..200 {
        p.observe(&synth(k));
    }
    p.finish();
    let text = String::from_utf8(sink.0.lock().unwrap().clone()).unwrap();
    let last = text.rsplit('\r').next().unwrap();
    // Worst wake: cycle 16 of participant ECU: 20 000 + 16 000 + 666 ns = 36 us.
    assert!(
        last.starts_with("cycle 200/200  t 0.199 s  misses 1  worst wake 36 us"),
        "{last:?}"
    );
    assert!(text.ends_with('\n'));
    // The engine's own count wins over the flags.
    let sink = Sink::default();
    let p = Progress::start_on(None, 1e-3, Box::new(sink.clone()));
    p.observe(&synth(100));
    p.set_deadline_misses(15);
    p.finish();
    let text = String::from_utf8(sink.0.lock().unwrap().clone()).unwrap();
    assert!(
        text.rsplit('\r')
            .next()
            .unwrap()
            .starts_with("cycle 101  t 0.100 s  misses 15"),
        "{text:?}"
    );
}

#[test]
fn a_full_channel_drops_and_counts_records_instead_of_blocking() {
    //! Real-time mode must never wait for the disk; what is lost must be reported.
    let dir = tempfile::tempdir().unwrap();
    let opts = quiet(RecorderOptions {
        mcap: false,
        plots: false,
        report: false,
        ..Default::default()
    });
    let mut rec = Recorder::start_inner(
        dir.path(),
        &meta("x", "realtime", ""),
        opts,
        2,
        KEEP_ROWS_MAX,
    )
    .unwrap();
    let n = 20_000;
    for k in 0..n {
        rec.record(&synth(k));
        if k == 10 {
            rec.record_event(FaultEvent {
                cycle: k,
                event: "injected".into(),
                ..Default::default()
            });
        }
    }
    let data = rec.finish(inputs(n)).unwrap();
    let written = read_signals_csv(&dir.path().join("signals.csv"))
        .unwrap()
        .len() as u64;
    assert!(
        data.dropped_records > 0,
        "a 2-slot channel cannot keep up with a tight loop"
    );
    assert_eq!(written + data.dropped_records, n);
    assert_eq!(
        data.summary["recorder"]["dropped_records"],
        data.dropped_records
    );
    assert_eq!(data.summary["recorder"]["recorded_cycles"], written);
    // The event was kept even though the channel was full.
    assert_eq!(data.events.len(), 1);

    // With backpressure (lockstep, in-process) nothing is lost.
    let dir = tempfile::tempdir().unwrap();
    let opts = quiet(RecorderOptions {
        backpressure: true,
        ..opts
    });
    let mut rec = Recorder::start_inner(
        dir.path(),
        &meta("x", "lockstep", ""),
        opts,
        2,
        KEEP_ROWS_MAX,
    )
    .unwrap();
    for k in 0..3000 {
        rec.record(&synth(k));
    }
    let data = rec.finish(inputs(3000)).unwrap();
    assert_eq!(data.dropped_records, 0);
    assert_eq!(data.signals.len(), 3000);
}

#[test]
fn a_run_too_long_for_memory_keeps_every_kth_row_and_exact_metrics() {
    //! Soak runs must not grow the supervisor without bound, nor lose exact metrics.
    let n = 2500u64;
    let opts = quiet(RecorderOptions {
        mcap: false,
        plots: false,
        report: false,
        ..Default::default()
    });
    let full = tempfile::tempdir().unwrap();
    let mut rec = Recorder::start_inner(
        full.path(),
        &meta("x", "lockstep", ""),
        opts,
        CHANNEL_CAPACITY,
        KEEP_ROWS_MAX,
    )
    .unwrap();
    for k in 0..n {
        rec.record(&synth(k));
    }
    let a = rec.finish(inputs(n)).unwrap();
    let long = tempfile::tempdir().unwrap();
    let mut rec = Recorder::start_inner(
        long.path(),
        &meta("x", "lockstep", ""),
        opts,
        CHANNEL_CAPACITY,
        1000,
    )
    .unwrap();
    for k in 0..n {
        rec.record(&synth(k));
    }
    let b = rec.finish(inputs(n)).unwrap();
    assert_eq!(a.signal_stride, 1);
    assert_eq!(a.signals.len() as u64, n);
    assert_eq!(
        b.metrics, a.metrics,
        "streamed metrics equal in-memory ones"
    );
    assert_eq!(b.summary["recorder"]["recorded_cycles"], n);
    // 1000 rows held: full at rows 1000 and 2000, so every 4th row is kept, in memory that
    // never held more than 1000.
    assert_eq!(b.signal_stride, 4);
    let every_4th: Vec<_> = a.signals.iter().step_by(4).copied().collect();
    assert_eq!(b.signals, every_4th);
    assert_eq!(b.signals.len(), 625);
    assert_eq!(b.timing.rows.len(), 625);
    assert_eq!(b.timing.rows[100], a.timing.rows[400]);
    assert_eq!(
        read_signals_csv_every(&long.path().join("signals.csv"), 7).unwrap()[3],
        a.signals[21]
    );
}

#[test]
fn a_run_aborted_before_its_first_cycle_still_leaves_a_summary_and_report() {
    let dir = tempfile::tempdir().unwrap();
    let rec = Recorder::start_with(
        dir.path(),
        &meta("x", "realtime", "[criteria]\nmax_abs_ay_m_s2 = 1.0\n"),
        quiet(RecorderOptions::default()),
    )
    .unwrap();
    let data = rec
        .finish(SummaryInputs {
            result: crate::abort::RunResult::Aborted,
            abort_reason: Some("sbw-ecu did not start".into()),
            ..Default::default()
        })
        .unwrap();
    assert_eq!(data.result, crate::abort::RunResult::Aborted);
    assert!(data.summary["metrics"]["max_abs_ay"].is_null());
    assert_eq!(data.summary["criteria"]["max_abs_ay_m_s2"]["passed"], false);
    assert!(dir.path().join("summary.json").is_file());
    let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(html.contains("sbw-ecu did not start"));
    assert_eq!(
        read_signals_csv(&dir.path().join("signals.csv"))
            .unwrap()
            .len(),
        0
    );
}

#[test]
fn mcap_cdr_bodies_sit_at_cdr_aligned_offsets() {
    //! Foxglove decodes the bodies from the ros2msg schema by the CDR rules, not by our
    //! decoder: read one /truth and one /tick message at hand-computed offsets (4-byte
    //! header, then every primitive aligned to its size counted after the header).
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recorder::start_with(
        dir.path(),
        &meta("x", "realtime", ""),
        quiet(RecorderOptions {
            plots: false,
            report: false,
            ..Default::default()
        }),
    )
    .unwrap();
    let mut c = synth(7);
    c.truth.sample.payload.status = 3;
    c.truth.sample.payload.bad_state_index = 11;
    // Changed after sealing: what a collector would have found and recorded.
    c.truth.checksum_ok = c.truth.sample.checksum_ok();
    c.tick.payload.active_faults = 1;
    c.tick.payload.faults[0] = bus_types::FaultSlot {
        kind: 2,
        target: 5,
        schedule_index: 1,
        channel: 1,
        start_cycle: 4,
        param0: 0.125,
        param1: -3.5,
        seed: 99,
    };
    rec.record(&c);
    rec.finish(SummaryInputs {
        result: crate::abort::RunResult::Ok,
        cycles: 1,
        ..Default::default()
    })
    .unwrap();
    let bytes = std::fs::read(dir.path().join("recording.mcap")).unwrap();
    let mut truth = None;
    let mut tick = None;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        match m.channel.topic.as_str() {
            "/truth" => truth = Some((m.data.to_vec(), m.channel.schema.clone().unwrap())),
            "/tick" => tick = Some(m.data.to_vec()),
            _ => {}
        }
    }
    let (b, schema) = truth.unwrap();
    let schema = std::str::from_utf8(&schema.data).unwrap().to_string();
    assert!(schema.starts_with("# simulated time [s]\nfloat64 t\nsbw/Stamp stamp\n"));
    assert!(schema.contains("\nMSG: sbw/Stamp\nuint64 cycle\n"));
    let f64_at =
        |b: &[u8], rel: usize| f64::from_le_bytes(b[4 + rel..12 + rel].try_into().unwrap());
    let u64_at =
        |b: &[u8], rel: usize| u64::from_le_bytes(b[4 + rel..12 + rel].try_into().unwrap());
    let u32_at = |b: &[u8], rel: usize| u32::from_le_bytes(b[4 + rel..8 + rel].try_into().unwrap());
    assert_eq!(b[..4], [0x00, 0x01, 0x00, 0x00]);
    let tr = &c.truth.sample.payload;
    assert_eq!(f64_at(&b, 0), c.tick.payload.time_s); // t
    assert_eq!(u64_at(&b, 8), c.truth.sample.stamp.cycle);
    assert_eq!(u64_at(&b, 16), c.truth.sample.stamp.sequence);
    assert_eq!(u64_at(&b, 24), c.truth.sample.stamp.publish_time_ns);
    assert_eq!(u32_at(&b, 32), c.truth.sample.stamp.source);
    assert_eq!(u32_at(&b, 36), c.truth.sample.stamp.checksum);
    assert_eq!(b[4 + 40], c.truth.sample.checksum_ok() as u8);
    // bool at 40, so receive_time_ns pads to 48.
    assert_eq!(u64_at(&b, 48), c.truth.receive_time_ns);
    let fields = [
        tr.time_s,
        tr.x_m,
        tr.y_m,
        tr.psi_rad,
        tr.vx_m_s,
        tr.vy_m_s,
        tr.yaw_rate_rad_s,
        tr.ay_m_s2,
        tr.roll_rad,
        tr.driver_torque_nm,
        tr.steer_wheel_angle_rad,
        tr.steer_wheel_rate_rad_s,
        tr.road_wheel_angle_rad,
        tr.sw_motor_torque_nm,
        tr.fw_motor_torque_nm,
        tr.aligning_torque_nm,
        tr.sw_motor_voltage_v,
        tr.fw_motor_voltage_v,
    ];
    for (i, v) in fields.iter().enumerate() {
        assert_eq!(f64_at(&b, 56 + 8 * i).to_bits(), v.to_bits(), "field {i}");
    }
    assert_eq!(u32_at(&b, 200), 3);
    assert_eq!(u32_at(&b, 204), 11);
    assert_eq!(b.len(), 4 + 208);
    // The tick: ... command u32 at 80, active_faults at 84, sequence length at 88, then
    // the slot: kind 92, target 96, schedule_index 100, channel 104, start_cycle aligned to 112.
    let t = tick.unwrap();
    assert_eq!(u64_at(&t, 48), 7); // cycle
    assert_eq!(u32_at(&t, 84), 1);
    assert_eq!(u32_at(&t, 88), 1);
    assert_eq!(
        (
            u32_at(&t, 92),
            u32_at(&t, 96),
            u32_at(&t, 100),
            u32_at(&t, 104)
        ),
        (2, 5, 1, 1)
    );
    assert_eq!(u64_at(&t, 112), 4);
    assert_eq!(f64_at(&t, 120), 0.125);
    assert_eq!(f64_at(&t, 128), -3.5);
    assert_eq!(u64_at(&t, 136), 99);
    assert_eq!(t.len(), 4 + 144);
    // And the generic decoder reads the same values by name.
    let v = mcap_rec::decode_cdr(&schema, &b).unwrap();
    assert_eq!(v["stamp"]["cycle"], c.truth.sample.stamp.cycle);
    assert_eq!(v["bad_state_index"], 11);
    assert_eq!(v["x_m"].as_f64().unwrap(), tr.x_m);
}

#[test]
fn mcap_indexes_lead_to_every_message_in_both_chunk_formats() {
    //! Foxglove and the indexed readers seek through the summary: every chunk index, message
    //! index and metadata index must point at the record it names, in the LZ4 chunks of a
    //! real-time run and the stored chunks of the faster modes alike.
    for (mode, compression) in [("realtime", "lz4"), ("lockstep", "")] {
        let dir = tempfile::tempdir().unwrap();
        let n = 2 * MCAP_FLUSH_CYCLES_FAST + 7; // several chunks, the last one short
        let mut rec = Recorder::start_with(
            dir.path(),
            &meta("idx", mode, ""),
            quiet(RecorderOptions {
                plots: false,
                report: false,
                backpressure: mode != "realtime",
                ..Default::default()
            }),
        )
        .unwrap();
        for k in 0..n {
            rec.record(&synth(k));
            if k == 10 {
                rec.record_event(FaultEvent {
                    cycle: k,
                    time_s: 0.01,
                    event: "injected".into(),
                    ..Default::default()
                });
            }
        }
        let data = rec.finish(inputs(n)).unwrap();
        assert_eq!(data.dropped_records, 0, "{mode}");
        let bytes = std::fs::read(dir.path().join("recording.mcap")).unwrap();
        let s = mcap::Summary::read(&bytes).unwrap().expect("summary");
        let stats = s.stats.clone().expect("statistics");
        assert_eq!(stats.message_count, 8 * n + 1, "{mode}");
        assert_eq!(
            stats.channel_count as usize,
            mcap_rec::topics(&meta("x", mode, "")).len()
        );
        assert_eq!(stats.chunk_count as usize, s.chunk_indexes.len());
        assert!(s.chunk_indexes.len() >= 2, "{mode}: a chunk per flush");
        let mut seen = 0u64;
        let mut last_end = 0;
        for ci in &s.chunk_indexes {
            assert_eq!(ci.compression, compression, "{mode}");
            assert!(ci.message_start_time <= ci.message_end_time);
            assert!(
                ci.message_start_time >= last_end,
                "{mode}: chunks in time order"
            );
            last_end = ci.message_end_time;
            let streamed: Vec<_> = s
                .stream_chunk(&bytes, ci)
                .unwrap()
                .map(|m| m.unwrap())
                .collect();
            let indexes = s.read_message_indexes(&bytes, ci).unwrap();
            let indexed: usize = indexes.values().map(Vec::len).sum();
            assert_eq!(indexed, streamed.len(), "{mode}");
            for (channel, entries) in &indexes {
                // seek_message decompresses the chunk up to the message: sample the entries.
                for e in entries.iter().step_by(397).chain(entries.last()) {
                    let m = s.seek_message(&bytes, ci, e).unwrap();
                    assert_eq!(m.channel.topic, channel.topic);
                    assert_eq!(m.log_time, e.log_time);
                    assert!((ci.message_start_time..=ci.message_end_time).contains(&m.log_time));
                }
            }
            seen += streamed.len() as u64;
        }
        assert_eq!(seen, stats.message_count, "{mode}");
        let names: Vec<String> = s
            .metadata_indexes
            .iter()
            .map(|i| mcap::read::metadata(&bytes, i).unwrap().name)
            .collect();
        assert_eq!(names, ["scenario", "summary"], "{mode}");
    }
}

#[test]
fn metrics_measured_while_recording_match_a_pass_over_the_rows() {
    //! The writer thread measures the metrics as rows go by; the summary must hold exactly
    //! what a separate pass over the recorded rows gives (bit for bit, `null`s included).
    let dir = tempfile::tempdir().unwrap();
    let data = run(dir.path(), 3210, "", RecorderOptions::campaign());
    let again = Metrics::compute(&data.signals, None).to_json();
    assert_eq!(data.metrics.to_json(), again);
    assert_eq!(data.summary["metrics"], again);
    assert!(data.metrics.distance_m > 0.0);
}

#[test]
fn a_rerun_into_the_same_directory_replaces_the_files_and_leaves_nothing_behind() {
    //! The large files of an earlier run are renamed away and deleted beside the new run:
    //! afterwards the directory holds the new run's files only (no hidden leftovers), with
    //! the new run's rows, and the recording reads back.
    let dir = tempfile::tempdir().unwrap();
    let opts = RecorderOptions {
        plots: false,
        report: false,
        ..Default::default()
    };
    run(dir.path(), 4000, "", opts);
    let before = std::fs::metadata(dir.path().join("recording.mcap"))
        .unwrap()
        .len();
    assert!(before > 1 << 20, "the test needs a file that is set aside");
    let data = run(dir.path(), 1500, "", opts);
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "recording.mcap",
            "scenario.toml",
            "signals.csv",
            "summary.json",
            "timing.csv"
        ]
    );
    assert_eq!(
        rows::read_signals_csv(&dir.path().join("signals.csv"))
            .unwrap()
            .len(),
        1500
    );
    assert_eq!(
        rows::read_timing_csv(&dir.path().join("timing.csv"))
            .unwrap()
            .len(),
        1500
    );
    assert_eq!(data.signals.len(), 1500);
    let bytes = std::fs::read(dir.path().join("recording.mcap")).unwrap();
    let n = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/truth")
        .count();
    assert_eq!(n, 1500);
}

#[test]
fn a_rerun_that_cannot_create_its_files_leaves_the_earlier_run_as_it_was() {
    //! The earlier run's large files are renamed away before the new ones are created; when
    //! creating one fails (here timing.csv is a directory), they get their names back.
    let dir = tempfile::tempdir().unwrap();
    let opts = RecorderOptions {
        plots: false,
        report: false,
        ..Default::default()
    };
    run(dir.path(), 4000, "", opts);
    let signals = std::fs::read(dir.path().join("signals.csv")).unwrap();
    assert!(
        signals.len() > 1 << 20,
        "the test needs a file that is set aside"
    );
    std::fs::remove_file(dir.path().join("timing.csv")).unwrap();
    std::fs::create_dir(dir.path().join("timing.csv")).unwrap();
    let r = Recorder::start_with(dir.path(), &meta("circle", "realtime", ""), quiet(opts));
    assert!(r.is_err());
    assert_eq!(
        std::fs::read(dir.path().join("signals.csv")).unwrap(),
        signals
    );
    let hidden: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(hidden.is_empty(), "{hidden:?}");
}

#[test]
fn a_recorder_refuses_to_start_on_bad_criteria() {
    let dir = tempfile::tempdir().unwrap();
    let r = Recorder::start(
        dir.path(),
        &meta("x", "inprocess", "[criteria]\nmax_ay = 1\n"),
    );
    assert!(r.is_err());
}

/// Removes the directories when dropped (outputs a test writes beside its temporary ones).
struct RemoveOnDrop(Vec<std::path::PathBuf>);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        for d in &self.0 {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}
