//! `recording.mcap` read by other tools: the format's own Python packages (`mcap` and
//! `mcap-ros2-support`, pinned in tests/python/requirements-thirdparty.txt) decode every
//! message of a lockstep recording with the channels' `ros2msg` schemas and `cdr` encoding,
//! not sbw's decoder (tests/python/read_mcap.py). Checked here: one message per cycle on each
//! of the 8 channels, and the decoded values equal to `signals.csv`'s for the same cycle, bit
//! for bit (the script prints floats with 17 significant digits, signals.csv the shortest
//! round-trip text).
//!
//! Python and the packages come from the test venv (tests/src/python.rs): if they cannot be
//! installed the test fails, it never skips. The run gets its own iceoryx2 prefix.

use std::collections::BTreeMap;
use std::process::Command;
use tests::Csv;

const SBW: &str = env!("CARGO_BIN_EXE_sbw-test");

/// (topic, field path in the decoded message, signals.csv column) of every recorded value
/// that signals.csv also has.
const SAME_VALUES: &[(&str, &str, &str)] = &[
    ("/tick", "time_s", "t"),
    ("/tick", "cycle", "cycle"),
    ("/tick", "active_faults", "active_faults"),
    ("/truth", "x_m", "x"),
    ("/truth", "y_m", "y"),
    ("/truth", "psi_rad", "psi"),
    ("/truth", "vx_m_s", "vx"),
    ("/truth", "vy_m_s", "vy"),
    ("/truth", "yaw_rate_rad_s", "yaw_rate"),
    ("/truth", "ay_m_s2", "ay"),
    ("/truth", "roll_rad", "roll"),
    ("/truth", "steer_wheel_angle_rad", "steer_wheel_angle"),
    ("/truth", "steer_wheel_rate_rad_s", "steer_wheel_rate"),
    ("/truth", "road_wheel_angle_rad", "road_wheel_angle"),
    ("/truth", "sw_motor_torque_nm", "sw_motor_torque"),
    ("/truth", "fw_motor_torque_nm", "fw_motor_torque"),
    ("/truth", "aligning_torque_nm", "aligning_torque"),
    ("/truth", "driver_torque_nm", "driver_torque_applied"),
    ("/truth", "sw_motor_voltage_v", "v_s_applied"),
    ("/truth", "fw_motor_voltage_v", "v_w_applied"),
    ("/truth", "status", "plant_status"),
    ("/actuators", "sw_motor_voltage_v", "v_s"),
    ("/actuators", "fw_motor_voltage_v", "v_w"),
    ("/actuators", "yaw_rate_ref_rad_s", "yaw_rate_ref"),
    (
        "/actuators",
        "steer_wheel_angle_ref_rad",
        "steer_wheel_angle_ref",
    ),
    (
        "/actuators",
        "road_wheel_angle_ref_rad",
        "road_wheel_angle_ref",
    ),
    ("/actuators", "afs_correction_rad", "afs_correction"),
    (
        "/actuators",
        "lateral_velocity_est_m_s",
        "lateral_velocity_est",
    ),
    ("/actuators", "ecu_state", "ecu_state"),
    ("/actuators", "ecu_mode", "ecu_mode"),
    ("/actuators", "monitor_flags", "monitor_flags"),
    ("/actuators", "stamp.cycle", "actuators_cycle"),
    ("/driver", "driver_torque_nm", "driver_torque"),
    (
        "/driver",
        "steer_wheel_angle_target_rad",
        "steer_wheel_angle_target",
    ),
    ("/driver", "speed_target_m_s", "speed_target"),
    (
        "/sensors",
        "steer_wheel_angle_rad",
        "steer_wheel_angle_meas",
    ),
    ("/sensors", "road_wheel_angle_rad", "road_wheel_angle_meas"),
    ("/sensors", "yaw_rate_rad_s", "yaw_rate_meas"),
    ("/sensors", "lateral_accel_m_s2", "ay_meas"),
    ("/sensors", "column_torque_nm", "column_torque_meas"),
    ("/sensors", "valid_mask", "sensor_valid_mask"),
    ("/sensors", "stamp.cycle", "sensors_cycle"),
];

const TOPICS: [&str; 8] = [
    "/tick",
    "/driver",
    "/sensors",
    "/actuators",
    "/truth",
    "/timing/driver",
    "/timing/plant",
    "/timing/ecu",
];

fn field<'a>(msg: &'a serde_json::Value, path: &str) -> &'a serde_json::Value {
    path.split('.').fold(msg, |v, k| &v[k])
}

/// A decoded number: floats come as their repr text (parsed here, correctly rounded), integers
/// as JSON integers.
fn number(v: &serde_json::Value) -> Option<f64> {
    match v {
        serde_json::Value::String(s) => s.parse().ok(),
        serde_json::Value::Number(n) => n.as_u64().map(|u| u as f64).or_else(|| n.as_f64()),
        _ => None,
    }
}

#[test]
fn the_mcap_python_packages_decode_every_message_of_a_lockstep_recording_as_signals_csv_has_it() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let o = Command::new(SBW)
        .args([
            "run",
            "lane-change",
            "--mode",
            "lockstep",
            "--duration",
            "1",
        ])
        .args(["-q", "--no-plots", "--out"])
        .arg(&run)
        .output()
        .expect("start sbw-test");
    // The bundled lane change's criteria are for its 5 s: a 1 s run fails one (exit 1), and
    // writes its run directory all the same.
    assert!(
        run.join("recording.mcap").is_file(),
        "no recording: {:?}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    let script = tests::python::workspace_root().join("tests/python/read_mcap.py");
    let out = Command::new(tests::python::python())
        .arg(&script)
        .arg(run.join("recording.mcap"))
        .output()
        .expect("start the test venv's python");
    assert!(
        out.status.success(),
        "read_mcap.py failed: {:?}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let mut by_topic: BTreeMap<String, Vec<serde_json::Value>> = BTreeMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let v: serde_json::Value = serde_json::from_str(line).expect("one JSON object a line");
        let topic = v["topic"].as_str().expect("topic").to_string();
        by_topic.entry(topic).or_default().push(v["msg"].clone());
    }
    let signals = Csv::read(&run.join("signals.csv")).unwrap();
    let cycles = signals.rows.len();
    assert_eq!(cycles, 1001);
    let counts: BTreeMap<&str, usize> = by_topic
        .iter()
        .map(|(t, m)| (t.as_str(), m.len()))
        .collect();
    let expected: BTreeMap<&str, usize> = TOPICS.iter().map(|t| (*t, cycles)).collect();
    assert_eq!(counts, expected, "messages per topic");
    assert_eq!(counts.values().sum::<usize>(), 8008);

    // Each channel's messages in cycle order: the body's `t` names the cycle.
    for (topic, path, column) in SAME_VALUES {
        let col = signals
            .col(column)
            .unwrap_or_else(|| panic!("no column {column}"));
        for (k, msg) in by_topic[*topic].iter().enumerate() {
            assert_eq!(
                number(&msg["t"]).map(f64::to_bits),
                Some(signals.f64(k, signals.col("t").unwrap()).to_bits()),
                "{topic} message {k} is not of cycle {k}"
            );
            let v = field(msg, path);
            let decoded = number(v).unwrap_or_else(|| panic!("{topic} {path}: not a number: {v}"));
            let csv = signals.f64(k, col);
            assert_eq!(
                decoded.to_bits(),
                csv.to_bits(),
                "cycle {k}: {topic} {path} decoded {decoded:?}, signals.csv {column} {}",
                signals.rows[k][col]
            );
        }
    }
    // The timing channels name their cycle and participant.
    for (i, name) in ["driver", "plant", "ecu"].iter().enumerate() {
        for (k, msg) in by_topic[&format!("/timing/{name}")].iter().enumerate() {
            assert_eq!(msg["cycle"].as_u64(), Some(k as u64), "/timing/{name}");
            assert_eq!(
                msg["participant"].as_u64(),
                Some(i as u64 + 1),
                "/timing/{name}"
            );
        }
    }
}
