//! The fail-operational system end to end (docs/safety.md): two sensor channels, two ECU
//! channels with their cross-link, two windings. Each test checks a behaviour against an
//! independent expectation: the single-channel system the fault-free pair must equal, the
//! physics of the injected fault (a stuck sensor stays, a killed process sends nothing), the
//! 10 ms switch-over and 0.3 m corridor the architecture promises, and bits run to run.

use std::path::{Path, PathBuf};

use supervisor::engine::{self, RunOptions, RunOutcome};
use supervisor::scenario::{Mode, Overrides, Scenario};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The redundant lane change with the closed-loop path-following driver (a driver who steers
/// back, as in campaigns/single-point-faults.toml) and `faults` appended.
fn redundant(faults: &str, path_follow: bool) -> Scenario {
    let path = root().join("scenarios/redundant-lane-change.toml");
    let mut text = std::fs::read_to_string(&path).unwrap();
    if path_follow {
        let start = text.find("[driver]").unwrap();
        let end = text.find("[criteria]").unwrap();
        text.replace_range(
            start..end,
            "[driver]\nkind = \"path-follow\"\npath = \"single-lane-change\"\n\n",
        );
    }
    text = text.replace("seed = 0\n", "seed = 0\ncompare_fault_free = true\n");
    let text = text + "\n" + faults;
    Scenario::from_text(&text, &path, &Overrides::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// Runs `sc` in `mode` into a run directory of its own; returns the outcome and summary.json.
fn run(sc: &Scenario, mode: Mode, tag: &str) -> (RunOutcome, serde_json::Value) {
    let prefix = format!("sbwtred{}{tag}_", std::process::id());
    let dir = std::env::temp_dir().join(format!("sbw_{prefix}"));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = RunOptions {
        mode: Some(mode),
        run_dir: Some(dir.clone()),
        recorder: Some(supervisor::recorder::RecorderOptions::campaign()),
        prefix: Some(bus_types::services::RunPrefix::new(&prefix).unwrap()),
        participant_exe: Some(env!("CARGO_BIN_EXE_sbw").into()),
        keep_records: true,
        quiet: true,
        ..Default::default()
    };
    let o = engine::run(sc, &opts).unwrap();
    let summary = serde_json::from_str(
        &std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written"),
    )
    .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    (o, summary)
}

fn fault(summary: &serde_json::Value) -> &serde_json::Value {
    &summary["faults"][0]
}

/// Every recorded signal of every cycle, as bits.
fn bits(o: &RunOutcome) -> Vec<Vec<u64>> {
    o.records
        .iter()
        .map(|r| {
            supervisor::rows::SignalRow::from_record(r)
                .to_array()
                .iter()
                .map(|v| v.to_bits())
                .collect()
        })
        .collect()
}

/// With both channels healthy the follower applies the master's command in the same cycle
/// and two windings at equal voltage are the single motor: the redundant car must be driven
/// bit for bit as the single-channel car with channel A's sensors.
#[test]
fn fault_free_pair_drives_the_car_exactly_as_one_ecu() {
    let pair = redundant("", false);
    let single_path = root().join("scenarios/lane-change.toml");
    let ov = Overrides {
        set: [
            "vehicle.sensors.steer_wheel_angle.noise_sigma=0.0005",
            "vehicle.sensors.road_wheel_angle.noise_sigma=0.0001",
            "vehicle.sensors.yaw_rate.noise_sigma=0.0005",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        ..Default::default()
    };
    let single = Scenario::load(&single_path, &ov).unwrap();
    let (a, _) = run(&pair, Mode::Inprocess, "pair");
    let (b, _) = run(&single, Mode::Inprocess, "single");
    assert_eq!(a.records.len(), b.records.len());
    for (k, (x, y)) in a.records.iter().zip(&b.records).enumerate() {
        let (tx, ty) = (&x.truth.sample.payload, &y.truth.sample.payload);
        for (p, q) in [
            (tx.y_m, ty.y_m),
            (tx.yaw_rate_rad_s, ty.yaw_rate_rad_s),
            (tx.road_wheel_angle_rad, ty.road_wheel_angle_rad),
            (tx.fw_motor_torque_nm, ty.fw_motor_torque_nm),
            (tx.steer_wheel_angle_rad, ty.steer_wheel_angle_rad),
        ] {
            assert_eq!(p.to_bits(), q.to_bits(), "cycle {k}");
        }
    }
}

/// Same scenario, same seed: the same bits, faults and all.
#[test]
fn a_redundant_run_is_deterministic() {
    let sc = redundant(
        "[[faults]]\nkind = \"sensor-stuck\"\ntarget = \"steer-wheel-angle.b\"\nstart_s = 1.5\n\
         [[faults]]\nkind = \"process-crash\"\ntarget = \"ecu_a\"\nstart_s = 2.5\n",
        true,
    );
    let (a, _) = run(&sc, Mode::Inprocess, "det1");
    let (b, _) = run(&sc, Mode::Inprocess, "det2");
    assert_eq!(bits(&a), bits(&b));
}

/// A stuck steering-wheel angle sensor: the single-channel ECU has no second reading to
/// compare with; in the redundant system the stuck channel's reading stays while the other
/// and the integrated rate move, so the vote finds it and the channel substitutes the good
/// reading. On either channel: detected, and the path stays in the 0.3 m corridor.
#[test]
fn a_stuck_steering_wheel_angle_is_found_on_either_channel() {
    // The single-channel system with the same driver and the same fault: nothing to compare
    // with, so nothing is detected and the car leaves the path by metres.
    let path = root().join("scenarios/lane-change.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let (start, end) = (
        text.find("[driver]").unwrap(),
        text.find("[criteria]").unwrap(),
    );
    let mut text = text.clone();
    text.replace_range(
        start..end,
        "[driver]\nkind = \"path-follow\"\npath = \"single-lane-change\"\n\n",
    );
    let text = text.replace("seed = 0\n", "seed = 0\ncompare_fault_free = true\n")
        + "\n[[faults]]\nkind = \"sensor-stuck\"\ntarget = \"steer-wheel-angle\"\nstart_s = 2.0\n";
    let single = Scenario::from_text(&text, &path, &Overrides::default()).unwrap();
    let (_, s) = run(&single, Mode::Inprocess, "stucksingle");
    let f = fault(&s);
    assert!(f["detected_s"].is_null(), "{f}");
    assert!(f["peak_lateral_deviation_m"].as_f64().unwrap() > 1.0, "{f}");
    for ch in ["a", "b"] {
        let sc = redundant(
            &format!(
                "[[faults]]\nkind = \"sensor-stuck\"\ntarget = \"steer-wheel-angle.{ch}\"\nstart_s = 2.0\n"
            ),
            true,
        );
        let (o, s) = run(&sc, Mode::Inprocess, &format!("stuck{ch}"));
        assert!(o.abort_reason.is_none(), "{:?}", o.abort_reason);
        let f = fault(&s);
        assert!(
            f["detected_s"].is_f64(),
            "stuck angle on {ch} not detected: {f}"
        );
        let by = f["detected_by"].as_str().unwrap();
        assert!(by.ends_with("sensor-vote"), "{ch}: {by}");
        let dev = f["peak_lateral_deviation_m"].as_f64().unwrap();
        assert!(dev < 0.3, "{ch}: {dev} m");
        // The faulty channel, and only it, blames its own reading.
        let bit = 1u32 << bus_types::faults::SensorChannel::SteerWheelAngle.code();
        let (mine, other) = if ch == "a" { (0, 1) } else { (1, 0) };
        let last = &o.records.last().unwrap().redundancy.cross_links;
        assert_ne!(last[mine].sample.payload.suspect_mask & bit, 0, "{ch}");
        assert_eq!(last[other].sample.payload.suspect_mask & bit, 0, "{ch}");
    }
}

/// ECU-A killed with SIGKILL at 2.0 s of the lane change, a real process in lockstep: B
/// finds A silent on the cross-link and is in sole command within 10 ms; the run completes,
/// degraded, in the corridor; and the in-process emulation of the crash gives the same bits.
#[test]
fn ecu_a_killed_b_takes_over_within_ten_cycles() {
    let sc = Scenario::load(
        &root().join("scenarios/redundant-ecu-crash.toml"),
        &Overrides::default(),
    )
    .unwrap();
    let (lock, s) = run(&sc, Mode::Lockstep, "kill");
    assert!(lock.abort_reason.is_none(), "{:?}", lock.abort_reason);
    assert_eq!(s["result"], "ok");
    assert_eq!(s["degraded"], true);
    let f = fault(&s);
    assert_eq!(f["detected_by"], "ecu_b-partner-monitor");
    let switch = f["switch_over_cycles"]
        .as_u64()
        .expect("switch-over measured");
    assert!(switch <= 10, "{switch} cycles");
    assert!(f["peak_lateral_deviation_m"].as_f64().unwrap() < 0.3);
    assert_eq!(f["reaction"], "continue");
    let (emulated, _) = run(&sc, Mode::Inprocess, "killemu");
    assert_eq!(bits(&lock), bits(&emulated));
}

/// ECU-A frozen with SIGSTOP for 0.5 s: it keeps its last command on its winding until B
/// opens A's switch (and A's watchdog trips); when A resumes it finds its winding gone and
/// stays passive. B is in sole command within 10 ms.
#[test]
fn ecu_a_frozen_b_takes_over_within_ten_cycles() {
    let sc = redundant(
        "[[faults]]\nkind = \"process-freeze\"\ntarget = \"ecu_a\"\nstart_s = 2.0\nduration_s = 0.5\n",
        false,
    );
    let (o, s) = run(&sc, Mode::Lockstep, "freeze");
    assert!(o.abort_reason.is_none(), "{:?}", o.abort_reason);
    let f = fault(&s);
    assert!(f["switch_over_cycles"].as_u64().unwrap() <= 10, "{f}");
    assert!(f["peak_lateral_deviation_m"].as_f64().unwrap() < 0.3, "{f}");
    let end = &o.records.last().unwrap().redundancy.commands;
    let role =
        |i: usize| end[i].sample.payload.channel_status & bus_types::channel_status::ROLE_MASK;
    assert_eq!(role(0), bus_types::ChannelRole::Passive.code());
    assert_eq!(role(1), bus_types::ChannelRole::Sole.code());
}

/// A babbling ECU-A (three extra samples a cycle with random voltages, sealed as real ones)
/// refreshes its watchdog, so only B can stop it: B sees more than one sample a cycle and
/// opens A's winding within 10 ms.
#[test]
fn a_babbling_channel_is_cut_off_by_the_other() {
    let sc = redundant(
        "[[faults]]\nkind = \"channel-babbling\"\ntarget = \"ecu_a\"\nstart_s = 2.0\ncopies = 3\n",
        true,
    );
    let (o, s) = run(&sc, Mode::Inprocess, "babble");
    assert!(o.abort_reason.is_none(), "{:?}", o.abort_reason);
    let f = fault(&s);
    assert!(f["switch_over_cycles"].as_u64().unwrap() <= 10, "{f}");
    assert!(f["within_corridor"].as_bool().unwrap(), "{f}");
    let last = o.records.last().unwrap();
    let a_frame = last.sensors.sample.payload.actuator_status;
    assert_eq!(a_frame & bus_types::actuator_status::WINDING_CONNECTED, 0);
}

/// A stuck inverter on winding A (6 V whatever A commands): the winding's current is not the
/// one A's applied voltage can drive through 2R against the back-EMF, so A's current check
/// finds it and A passivates its own winding; B steers alone.
#[test]
fn a_stuck_inverter_is_found_by_its_own_channel() {
    let sc = redundant(
        "[[faults]]\nkind = \"winding-stuck\"\ntarget = \"fw-motor.a\"\nstart_s = 2.0\nvalue = 6.0\n",
        true,
    );
    let (o, s) = run(&sc, Mode::Inprocess, "stuckinv");
    assert!(o.abort_reason.is_none(), "{:?}", o.abort_reason);
    let f = fault(&s);
    assert!(
        f["detected_by"].as_str().unwrap().starts_with("ecu_a"),
        "{f}"
    );
    assert!(f["switch_over_cycles"].as_u64().unwrap() <= 10, "{f}");
    assert!(f["peak_lateral_deviation_m"].as_f64().unwrap() < 0.3, "{f}");
}

/// Losing both channels leaves nothing to steer: the run stops, naming both.
#[test]
fn losing_both_channels_aborts_naming_them() {
    let sc = redundant(
        "[[faults]]\nkind = \"process-crash\"\ntarget = \"ecu_a\"\nstart_s = 1.0\n\
         [[faults]]\nkind = \"process-crash\"\ntarget = \"ecu_b\"\nstart_s = 1.5\n",
        false,
    );
    let (o, s) = run(&sc, Mode::Inprocess, "both");
    let why = o.abort_reason.expect("the run must stop");
    assert!(why.contains("ecu_a") && why.contains("ecu_b"), "{why}");
    assert_eq!(s["result"], "aborted");
    assert_eq!(o.cycles, 1500, "stopped in the cycle both were gone");
}

/// Channel B, its windings and the cross-link exist only in the redundant system: a
/// single-channel scenario naming them is refused with the key.
#[test]
fn a_single_channel_scenario_refuses_redundant_targets() {
    let path = root().join("scenarios/lane-change.toml");
    for (kind, target) in [
        ("sensor-stuck", "yaw-rate.b"),
        ("winding-open", "fw-motor"),
        ("message-loss", "cross-link"),
        ("process-crash", "ecu_b"),
    ] {
        let text = std::fs::read_to_string(&path).unwrap()
            + &format!("\n[[faults]]\nkind = \"{kind}\"\ntarget = \"{target}\"\nstart_s = 1.0\n");
        let e = Scenario::from_text(&text, &path, &Overrides::default())
            .expect_err(&format!("{kind} {target} accepted"));
        let msg = e.to_string();
        assert!(msg.contains("faults[0].target"), "{msg}");
        assert!(msg.contains("redundant"), "{msg}");
    }
}

/// recording.mcap of a redundant run has both channels' commands and cross-links and channel
/// B's frames, one message per cycle each, read back with the `mcap` crate; the decoded roles
/// are the ones the run recorded (B in sole command at the end of the crash scenario).
#[test]
fn the_recording_holds_both_channels() {
    let sc = Scenario::load(
        &root().join("scenarios/redundant-ecu-crash.toml"),
        &Overrides::default(),
    )
    .unwrap();
    let dir = std::env::temp_dir().join(format!("sbw_tredmcap{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = RunOptions {
        mode: Some(Mode::Inprocess),
        run_dir: Some(dir.clone()),
        recorder: Some(supervisor::recorder::RecorderOptions {
            mcap: true,
            ..supervisor::recorder::RecorderOptions::campaign()
        }),
        quiet: true,
        ..Default::default()
    };
    let o = engine::run(&sc, &opts).unwrap();
    let bytes = std::fs::read(dir.join("recording.mcap")).unwrap();
    let mut count = std::collections::BTreeMap::<String, u64>::new();
    let mut last_b_role = None;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        *count.entry(m.channel.topic.clone()).or_default() += 1;
        if m.channel.topic == "/ecu_b/xlink" {
            let schema = m.channel.schema.as_ref().unwrap();
            let v = supervisor::recorder::mcap_rec::decode_cdr(
                std::str::from_utf8(&schema.data).unwrap(),
                &m.data,
            )
            .unwrap();
            last_b_role = v["role"].as_u64();
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    for t in [
        "/b/sensors",
        "/ecu_a/actuators",
        "/ecu_b/actuators",
        "/ecu_a/xlink",
        "/ecu_b/xlink",
    ] {
        assert_eq!(count.get(t), Some(&o.cycles), "{t}: {count:?}");
    }
    assert_eq!(
        last_b_role,
        Some(u64::from(bus_types::ChannelRole::Sole.code()))
    );
}

/// The single-point-fault campaign: every single fault of every redundant element, at two
/// instants, laden and unladen, stays within the corridor and no run stops; every chosen
/// multiple fault behaves as its entry states; and the table is the same bits run to run
/// (every column but the wall-clock one).
#[test]
fn the_single_point_campaign_passes_and_repeats_exactly() {
    use supervisor::campaign::{run_campaign, CampaignOptions};
    let path = root().join("campaigns/single-point-faults.toml");
    let run = |tag: &str| {
        let out = std::env::temp_dir().join(format!("sbw_tspf{}{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let o = run_campaign(
            &path,
            &CampaignOptions {
                out: Some(out.clone()),
                quiet: true,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(out.join("results.csv").exists());
        let _ = std::fs::remove_dir_all(&out);
        o
    };
    let a = run("a");
    let singles: Vec<_> = a
        .rows
        .iter()
        .filter(|r| r.kind != "none" && r.expected == "corridor" && !r.outcome.is_empty())
        .collect();
    assert!(
        singles.len() >= 200,
        "{} single-point variants",
        singles.len()
    );
    for r in &a.rows {
        assert!(r.pass, "{}: {}", r.variant, r.fail_reason);
    }
    let b = run("b");
    assert_eq!(a.rows.len(), b.rows.len());
    for (x, y) in a.rows.iter().zip(&b.rows) {
        let (mut x, mut y) = (x.clone(), y.clone());
        x.wall_s = 0.0;
        y.wall_s = 0.0;
        assert_eq!(x, y);
    }
}

/// The same SIGKILL of ECU-A in realtime, at the real 1 kHz: B is in sole command within 10
/// cycles and the run completes. The path's deviation is not asserted here: in realtime it
/// also carries the host's deadline misses (measured on the 2-vCPU VM, 16 Dec: 0.018-0.16 m
/// with 24-134 late cycles of 5001); the lockstep test holds the corridor exactly. A VM stall
/// can make a single run miss the mark, so up to three runs are made. A debug build cannot
/// keep 1 kHz (every cycle is late and the channels never settle into their roles), so this
/// one runs on a release build: `cargo test --release -p supervisor --test redundancy --
/// --ignored`.
#[test]
#[ignore = "realtime at 1 kHz needs a release build (see the doc comment)"]
fn ecu_a_killed_in_realtime_b_takes_over_within_ten_cycles() {
    let sc = Scenario::load(
        &root().join("scenarios/redundant-ecu-crash.toml"),
        &Overrides::default(),
    )
    .unwrap();
    let mut last = String::new();
    for attempt in 0..3 {
        let (o, s) = run(&sc, Mode::Realtime, &format!("rtkill{attempt}"));
        let f = fault(&s);
        let switch = f["switch_over_cycles"].as_u64();
        if o.abort.is_none() && switch.is_some_and(|c| c <= 10) {
            assert_eq!(f["detected_by"], "ecu_b-partner-monitor");
            return;
        }
        last = format!("abort {:?}, fault {f}", o.abort_reason);
    }
    panic!("no realtime run took over within 10 cycles: {last}");
}
