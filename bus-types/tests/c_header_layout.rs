//! The C header `include/sbw_bus.h` must describe exactly the Rust layouts: a C/C++ ECU built
//! against it shares memory with our participants. This test compiles a C program that prints
//! every size and offset and compares them with `size_of`/`offset_of!`.

use bus_types::*;
use std::mem::{offset_of, size_of};
use std::process::Command;

/// Rust side: (C expression, value) pairs.
fn rust_layout() -> Vec<(String, usize)> {
    let mut v = Vec::new();
    macro_rules! s {
        ($c:literal, $t:ty) => {
            v.push((format!("sizeof({})", $c), size_of::<$t>()));
        };
    }
    macro_rules! o {
        ($c:literal, $t:ty, $($f:ident),+) => {
            $( v.push((format!("offsetof({}, {})", $c, stringify!($f)), offset_of!($t, $f))); )+
        };
    }
    s!("sbw_stamp_t", Stamp);
    o!(
        "sbw_stamp_t",
        Stamp,
        cycle,
        sequence,
        publish_time_ns,
        source,
        checksum
    );
    s!("sbw_fault_slot_t", FaultSlot);
    o!(
        "sbw_fault_slot_t",
        FaultSlot,
        kind,
        target,
        schedule_index,
        channel,
        start_cycle,
        param0,
        param1,
        seed
    );
    s!("sbw_tick_t", Tick);
    o!(
        "sbw_tick_t",
        Tick,
        cycle,
        time_s,
        period_ns,
        release_time_ns,
        command,
        active_faults,
        faults
    );
    s!("sbw_driver_command_t", DriverCommand);
    o!(
        "sbw_driver_command_t",
        DriverCommand,
        driver_torque_nm,
        steer_wheel_angle_target_rad,
        speed_target_m_s
    );
    s!("sbw_sensor_frame_t", SensorFrame);
    o!(
        "sbw_sensor_frame_t",
        SensorFrame,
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
        valid_mask
    );
    s!("sbw_actuator_command_t", ActuatorCommand);
    o!(
        "sbw_actuator_command_t",
        ActuatorCommand,
        sw_motor_voltage_v,
        fw_motor_voltage_v,
        yaw_rate_ref_rad_s,
        steer_wheel_angle_ref_rad,
        road_wheel_angle_ref_rad,
        afs_correction_rad,
        lateral_velocity_est_m_s,
        ecu_state,
        ecu_mode,
        monitor_flags
    );
    s!("sbw_plant_truth_t", PlantTruth);
    o!(
        "sbw_plant_truth_t",
        PlantTruth,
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
        bad_state_index
    );
    s!("sbw_timing_record_t", TimingRecord);
    o!(
        "sbw_timing_record_t",
        TimingRecord,
        cycle,
        wake_time_ns,
        wake_latency_ns,
        exec_ns,
        e2e_latency_ns,
        input_wait_ns,
        start_latency_ns,
        participant,
        flags
    );
    s!("sbw_cross_link_t", CrossLink);
    o!(
        "sbw_cross_link_t",
        CrossLink,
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
        partner_findings
    );
    s!("sbw_tick_sample_t", TickSample);
    s!("sbw_cross_link_sample_t", CrossLinkSample);
    s!("sbw_driver_sample_t", DriverSample);
    s!("sbw_sensor_sample_t", SensorSample);
    s!("sbw_actuator_sample_t", ActuatorSample);
    s!("sbw_truth_sample_t", TruthSample);
    s!("sbw_timing_sample_t", TimingSample);
    o!("sbw_sensor_sample_t", SensorSample, payload);
    o!("sbw_tick_sample_t", TickSample, payload);
    v
}

#[test]
fn c_header_matches_rust_layout() {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".to_string());
    let dir = std::env::temp_dir().join(format!("sbw_c_header_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let layout = rust_layout();
    let mut prog = String::from(
        "#include <stdio.h>\n#include <stddef.h>\n#include \"sbw_bus.h\"\nint main(void) {\n",
    );
    for (expr, _) in &layout {
        prog.push_str(&format!("  printf(\"%zu\\n\", (size_t)({expr}));\n"));
    }
    prog.push_str(
        "  printf(\"%u\\n\", SBW_BUS_LAYOUT_VERSION);\n  printf(\"%u %u\\n\", SBW_DATA_ID_SENSOR_FRAME, SBW_DATA_ID_ACTUATOR_COMMAND);\n  printf(\"%u %llu %llu\\n\", SBW_CONTRACT_VERSION, (unsigned long long)SBW_LAYOUT_HASH, (unsigned long long)SBW_READY_CYCLE);\n  return 0;\n}\n",
    );
    let src = dir.join("layout.c");
    let exe = dir.join("layout");
    std::fs::write(&src, prog).unwrap();
    let include = concat!(env!("CARGO_MANIFEST_DIR"), "/include");
    let out = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Werror", "-I", include, "-o"])
        .arg(&exe)
        .arg(&src)
        .output()
        .expect("a C compiler (cc) is needed for the header test");
    assert!(
        out.status.success(),
        "cc failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = Command::new(&exe).output().unwrap();
    let text = String::from_utf8(run.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    for (i, (expr, rust)) in layout.iter().enumerate() {
        assert_eq!(
            lines[i].parse::<usize>().unwrap(),
            *rust,
            "{expr}: C and Rust disagree"
        );
    }
    assert_eq!(
        lines[layout.len()].parse::<u32>().unwrap(),
        BUS_LAYOUT_VERSION
    );
    assert_eq!(
        lines[layout.len() + 1],
        format!("{} {}", SensorFrame::DATA_ID, ActuatorCommand::DATA_ID)
    );
    assert_eq!(
        lines[layout.len() + 2],
        format!(
            "{} {} {}",
            contract::CONTRACT_VERSION,
            contract::layout_hash(),
            contract::READY_CYCLE
        ),
        "SBW_CONTRACT_VERSION, SBW_LAYOUT_HASH, SBW_READY_CYCLE"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
