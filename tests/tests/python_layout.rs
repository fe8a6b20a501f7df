//! The Python participant's contract module `examples/python-ecu/sbw_bus.py` must describe
//! exactly the Rust samples: its ctypes structures share memory with our participants, and its
//! checksums are checked by them (and theirs by it). Like `bus-types/tests/c_header_layout.rs`
//! for the C header: every size and every field offset against `size_of`/`offset_of!`, the
//! layout text and hash against `bus_types::contract`, and CRCs both ways.

use bus_types::contract::{layout_hash, layout_text, CONTRACT_VERSION, READY_CYCLE};
use bus_types::faults::FaultKind;
use bus_types::*;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::Write;
use std::mem::{align_of, offset_of, size_of};
use std::process::{Command, Stdio};
use tests::python::{python, python_ecu_dir};

/// Runs `script` in the test venv with `sbw_bus` importable, `input` on stdin; parses stdout.
fn run_python(args: &[&str], input: &str) -> Value {
    let mut child = Command::new(python())
        .args(args)
        .current_dir(python_ecu_dir())
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the venv python");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(input.as_bytes())
        .expect("write to python");
    let out = child.wait_with_output().expect("python output");
    assert!(
        out.status.success(),
        "python {args:?} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "python printed no JSON ({e}):\n{}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// Rust side: type name -> (size, alignment, field -> offset).
type Layout = BTreeMap<&'static str, (usize, usize, BTreeMap<&'static str, usize>)>;

fn rust_layout() -> Layout {
    let mut m = Layout::new();
    macro_rules! t {
        ($t:ident { $($f:ident),+ $(,)? }) => {
            m.insert(
                stringify!($t),
                (
                    size_of::<$t>(),
                    align_of::<$t>(),
                    [$((stringify!($f), offset_of!($t, $f))),+].into_iter().collect(),
                ),
            );
        };
    }
    t!(Stamp {
        cycle,
        sequence,
        publish_time_ns,
        source,
        checksum
    });
    t!(FaultSlot {
        kind,
        target,
        schedule_index,
        channel,
        start_cycle,
        param0,
        param1,
        seed
    });
    t!(Tick {
        cycle,
        time_s,
        period_ns,
        release_time_ns,
        command,
        active_faults,
        faults
    });
    t!(DriverCommand {
        driver_torque_nm,
        steer_wheel_angle_target_rad,
        speed_target_m_s
    });
    t!(SensorFrame {
        steer_wheel_angle_rad,
        steer_wheel_rate_rad_s,
        column_torque_nm,
        road_wheel_angle_rad,
        road_wheel_rate_rad_s,
        yaw_rate_rad_s,
        lateral_accel_m_s2,
        speed_m_s,
        aligning_torque_nm,
        sw_motor_current_a,
        fw_motor_current_a,
        valid_mask,
        actuator_status,
    });
    t!(ActuatorCommand {
        sw_motor_voltage_v,
        fw_motor_voltage_v,
        yaw_rate_ref_rad_s,
        steer_wheel_angle_ref_rad,
        road_wheel_angle_ref_rad,
        afs_correction_rad,
        lateral_velocity_est_m_s,
        ecu_state,
        ecu_mode,
        monitor_flags,
        channel_status,
    });
    t!(PlantTruth {
        time_s,
        x_m,
        y_m,
        psi_rad,
        vx_m_s,
        vy_m_s,
        yaw_rate_rad_s,
        ay_m_s2,
        roll_rad,
        driver_torque_nm,
        steer_wheel_angle_rad,
        steer_wheel_rate_rad_s,
        road_wheel_angle_rad,
        sw_motor_torque_nm,
        fw_motor_torque_nm,
        aligning_torque_nm,
        sw_motor_voltage_v,
        fw_motor_voltage_v,
        status,
        bad_state_index,
    });
    t!(TimingRecord {
        cycle,
        wake_time_ns,
        wake_latency_ns,
        exec_ns,
        e2e_latency_ns,
        input_wait_ns,
        start_latency_ns,
        participant,
        flags,
    });
    t!(CrossLink {
        steer_wheel_angle_rad,
        steer_wheel_rate_rad_s,
        column_torque_nm,
        road_wheel_angle_rad,
        road_wheel_rate_rad_s,
        yaw_rate_rad_s,
        lateral_accel_m_s2,
        speed_m_s,
        fw_voltage_computed_v,
        fw_voltage_applied_v,
        sw_voltage_computed_v,
        road_wheel_angle_ref_rad,
        steer_wheel_angle_ref_rad,
        reserved_f,
        valid_mask,
        suspect_mask,
        role,
        partner_findings,
    });
    m
}

/// (iceoryx2 type name, size, alignment, payload offset, data id) of every `Sample<T>`.
fn rust_samples() -> Vec<(&'static str, usize, usize, usize, u32)> {
    fn one<T: Payload>() -> (&'static str, usize, usize, usize, u32) {
        (
            T::SAMPLE_TYPE_NAME,
            size_of::<Sample<T>>(),
            align_of::<Sample<T>>(),
            offset_of!(Sample<T>, payload),
            T::DATA_ID,
        )
    }
    vec![
        one::<Tick>(),
        one::<DriverCommand>(),
        one::<SensorFrame>(),
        one::<ActuatorCommand>(),
        one::<PlantTruth>(),
        one::<TimingRecord>(),
        one::<CrossLink>(),
    ]
}

#[test]
fn every_size_offset_and_the_layout_hash_match_rust() {
    let py = run_python(&["check_layout.py", "--json"], "");
    let rust = rust_layout();
    let types = py["types"].as_object().expect("types");
    assert_eq!(
        types.len(),
        rust.len(),
        "python describes other types: {:?}",
        types.keys().collect::<Vec<_>>()
    );
    let mut checked = 0;
    for (name, (size, align, fields)) in &rust {
        let t = &types
            .get(*name)
            .unwrap_or_else(|| panic!("sbw_bus.py has no {name}"));
        assert_eq!(t["size"].as_u64(), Some(*size as u64), "size of {name}");
        assert_eq!(
            t["align"].as_u64(),
            Some(*align as u64),
            "alignment of {name}"
        );
        let pf = t["fields"].as_object().expect("fields");
        assert_eq!(
            pf.len(),
            fields.len(),
            "{name}: python fields {:?}, rust fields {:?}",
            pf.keys().collect::<Vec<_>>(),
            fields.keys().collect::<Vec<_>>()
        );
        for (f, off) in fields {
            assert_eq!(
                pf.get(*f).and_then(Value::as_u64),
                Some(*off as u64),
                "offset of {name}.{f}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 94, "every field of the nine structures");

    // The wrappers under the names iceoryx2 compares (type name, size and alignment must be
    // identical for the services to open).
    let samples = py["samples"].as_object().expect("samples");
    for (name, size, align, payload_offset, data_id) in rust_samples() {
        let s = samples
            .get(name)
            .unwrap_or_else(|| panic!("sbw_bus.py has no sample type named {name}"));
        assert_eq!(s["size"].as_u64(), Some(size as u64), "size of {name}");
        assert_eq!(
            s["align"].as_u64(),
            Some(align as u64),
            "alignment of {name}"
        );
        assert_eq!(s["payload_offset"].as_u64(), Some(payload_offset as u64));
        assert_eq!(
            s["data_id"].as_u64(),
            Some(u64::from(data_id)),
            "data id of {name}"
        );
    }

    assert_eq!(py["layout_text"].as_str(), Some(layout_text().as_str()));
    assert_eq!(py["layout_hash"].as_u64(), Some(layout_hash()));
    assert_eq!(
        py["contract_version"].as_u64(),
        Some(u64::from(CONTRACT_VERSION))
    );
}

// --- checksums ----------------------------------------------------------------------------------

/// A sample's bytes as they lie in shared memory (little endian, repr(C)).
fn sample_bytes<T: Payload>(s: &Sample<T>) -> Vec<u8> {
    let mut v = Vec::with_capacity(size_of::<Sample<T>>());
    v.extend_from_slice(&s.stamp.cycle.to_le_bytes());
    v.extend_from_slice(&s.stamp.sequence.to_le_bytes());
    v.extend_from_slice(&s.stamp.publish_time_ns.to_le_bytes());
    v.extend_from_slice(&s.stamp.source.to_le_bytes());
    v.extend_from_slice(&s.stamp.checksum.to_le_bytes());
    v.extend_from_slice(s.payload.as_bytes());
    assert_eq!(v.len(), size_of::<Sample<T>>());
    v
}

/// The inverse of [`sample_bytes`].
fn sample_from<T: Payload>(b: &[u8]) -> Sample<T> {
    assert_eq!(b.len(), size_of::<Sample<T>>(), "sample length");
    let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().unwrap());
    let u32_at = |i: usize| u32::from_le_bytes(b[i..i + 4].try_into().unwrap());
    let mut s = Sample::new(T::default());
    s.stamp = Stamp {
        cycle: u64_at(0),
        sequence: u64_at(8),
        publish_time_ns: u64_at(16),
        source: u32_at(24),
        checksum: u32_at(28),
    };
    s.payload
        .as_bytes_mut()
        .copy_from_slice(&b[size_of::<Stamp>()..]);
    s
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

/// Python's part: checksums of given samples, seals of given samples, CRCs of given bytes.
const CRC_SCRIPT: &str = r#"
import json, sys
import sbw_bus as sb
req = json.load(sys.stdin)
kinds = {s.PAYLOAD.__name__: s for s in sb.SAMPLE_TYPES}
out = {"check": [], "seal": [], "crc": [sb.crc32_autosar(bytes.fromhex(h)) for h in req["crc"]]}
for c in req["check"]:
    s = kinds[c["type"]].from_buffer_copy(bytes.fromhex(c["hex"]))
    out["check"].append({"checksum": sb.compute_checksum(s), "ok": sb.checksum_ok(s)})
for c in req["seal"]:
    s = kinds[c["type"]].from_buffer_copy(bytes.fromhex(c["hex"]))
    sb.seal(s, c["source"], c["cycle"], c["sequence"], c["publish_time_ns"])
    out["seal"].append(bytes(s).hex())
json.dump(out, sys.stdout)
"#;

/// One sample of every kind the test exchanges, type-erased as (type, bytes, re-check).
struct Case {
    kind: &'static str,
    bytes: Vec<u8>,
    checksum: u32,
    verify: fn(&[u8]) -> bool,
}

fn case<T: Payload>(kind: &'static str, s: Sample<T>) -> Case {
    Case {
        kind,
        bytes: sample_bytes(&s),
        checksum: s.stamp.checksum,
        verify: |b| sample_from::<T>(b).checksum_ok(),
    }
}

fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let mut sf = Sample::new(SensorFrame {
        steer_wheel_angle_rad: 0.25,
        steer_wheel_rate_rad_s: -1.5,
        road_wheel_angle_rad: 0.014,
        speed_m_s: 27.78,
        aligning_torque_nm: 93.5,
        valid_mask: faults::SensorChannel::ALL_VALID,
        ..Default::default()
    });
    sf.seal(ParticipantId::Plant, 7, 9, 123_456);
    out.push(case("SensorFrame", sf));
    let mut act = Sample::new(ActuatorCommand {
        sw_motor_voltage_v: 1.5,
        fw_motor_voltage_v: -3.0,
        road_wheel_angle_ref_rad: 0.25 / 17.4,
        ecu_state: EcuState::Normal.code(),
        ecu_mode: EcuMode::Sbw.code(),
        ..Default::default()
    });
    act.seal(ParticipantId::Ecu, 7, 7, 0);
    out.push(case("ActuatorCommand", act));
    // A tick without faults: only its 40-byte header is protected, so junk in an unused slot
    // must not change the checksum on either side.
    let mut t0 = Tick::step(11, 1_000_000);
    t0.faults[3].param0 = 9.0;
    let mut t0 = Sample::new(t0);
    t0.seal(ParticipantId::Supervisor, 11, 11, 0);
    out.push(case("Tick", t0));
    // Two active faults, and junk in slot 5.
    let mut t2 = Tick::step(12, 1_000_000);
    t2.release_time_ns = 5_000_000_000;
    t2.active_faults = 2;
    t2.faults[0] = FaultSlot {
        kind: FaultKind::SensorDropout.code(),
        target: faults::SensorChannel::YawRate.code(),
        schedule_index: 0,
        channel: 0,
        start_cycle: 10,
        param0: 0.0,
        param1: 0.0,
        seed: 77,
    };
    t2.faults[1] = FaultSlot {
        kind: FaultKind::SensorBias.code(),
        target: faults::SensorChannel::RoadWheelAngle.code(),
        schedule_index: 1,
        start_cycle: 12,
        param0: 0.01,
        param1: -2.5,
        ..Default::default()
    };
    t2.faults[5].seed = 0xdead_beef;
    let mut t2 = Sample::new(t2);
    t2.seal(ParticipantId::Supervisor, 12, 12, 0);
    out.push(case("Tick", t2));
    let mut truth = Sample::new(PlantTruth {
        time_s: 0.012,
        x_m: 33.3,
        vx_m_s: 27.78,
        road_wheel_angle_rad: 0.01,
        ..Default::default()
    });
    truth.seal(ParticipantId::Plant, 12, 12, 42);
    out.push(case("PlantTruth", truth));
    let mut drv = Sample::new(DriverCommand {
        driver_torque_nm: 0.8,
        speed_target_m_s: 27.78,
        ..Default::default()
    });
    drv.seal(ParticipantId::Driver, 3, 4, 0);
    out.push(case("DriverCommand", drv));
    let ready = contract::ReadyRecord::this_build(3).to_timing();
    let mut rec = Sample::new(ready);
    rec.seal(ParticipantId::Ecu, READY_CYCLE, 0, 0);
    out.push(case("TimingRecord", rec));
    out
}

#[test]
fn checksums_agree_both_ways() {
    let cases = cases();
    // Raw CRC vectors: the catalogue check string and every length up to two payloads.
    let raw: Vec<Vec<u8>> = std::iter::once(b"123456789".to_vec())
        .chain((0..200usize).step_by(13).map(|n| {
            (0..n)
                .map(|i| (i as u32).wrapping_mul(2_654_435_761).to_le_bytes()[2])
                .collect()
        }))
        .collect();
    let req = json!({
        "crc": raw.iter().map(|b| hex(b)).collect::<Vec<_>>(),
        "check": cases.iter().map(|c| json!({"type": c.kind, "hex": hex(&c.bytes)})).collect::<Vec<_>>(),
        // Python seals each sample again with another cycle, sequence and source.
        "seal": cases.iter().enumerate().map(|(i, c)| json!({
            "type": c.kind, "hex": hex(&c.bytes), "source": i % 4,
            "cycle": 1000 + i as u64, "sequence": 5000 + i as u64, "publish_time_ns": 99,
        })).collect::<Vec<_>>(),
    });
    let py = run_python(&["-c", CRC_SCRIPT], &req.to_string());

    let crcs = py["crc"].as_array().expect("crc");
    assert_eq!(
        crcs[0].as_u64(),
        Some(0x1697_D06A),
        "check value of 123456789"
    );
    for (b, c) in raw.iter().zip(crcs) {
        assert_eq!(
            c.as_u64(),
            Some(u64::from(e2e::crc32_autosar(b))),
            "CRC of {} bytes",
            b.len()
        );
    }

    let checks = py["check"].as_array().expect("check");
    assert_eq!(checks.len(), cases.len());
    for (i, (c, p)) in cases.iter().zip(checks).enumerate() {
        assert_eq!(
            p["checksum"].as_u64(),
            Some(u64::from(c.checksum)),
            "case {i} ({}): python computes another checksum",
            c.kind
        );
        assert_eq!(p["ok"], json!(true), "case {i} ({})", c.kind);
    }

    let sealed = py["seal"].as_array().expect("seal");
    assert_eq!(sealed.len(), cases.len());
    for (i, (c, p)) in cases.iter().zip(sealed).enumerate() {
        let b = unhex(p.as_str().expect("hex"));
        assert!(
            (c.verify)(&b),
            "case {i} ({}): Rust rejects the sample python sealed",
            c.kind
        );
        let cycle = u64::from_le_bytes(b[0..8].try_into().unwrap());
        let sequence = u64::from_le_bytes(b[8..16].try_into().unwrap());
        let publish = u64::from_le_bytes(b[16..24].try_into().unwrap());
        let source = u32::from_le_bytes(b[24..28].try_into().unwrap());
        assert_eq!(
            (cycle, sequence, publish, source as usize),
            (1000 + i as u64, 5000 + i as u64, 99, i % 4),
            "case {i}: the stamp python wrote"
        );
        // And the check is real: one flipped payload bit makes Rust reject it.
        let mut bad = b.clone();
        bad[size_of::<Stamp>()] ^= 0x04;
        assert!(!(c.verify)(&bad), "case {i}: corrupted sample accepted");
    }
}
