//! Each degradation path entered and left, with its detection latency in cycles, on crafted
//! sensor samples (sealed with `Sample::seal`, then faulted) from the test car of tests/common
//! in a gentle 100 km/h curve. Every finding shows in `monitor_flags` in the onset cycle; a path
//! with an N-cycle debounce is entered in cycle `onset + N - 1` (reaction latency N - 1 cycles
//! after onset, docs/faults.md convention), and left after M clean cycles.

mod common;

use bus_types::faults::SensorChannel;
use bus_types::{ActuatorCommand, EcuState, ParticipantId, SensorSample, Tick};
use common::*;
use ecu::monitor::flags;
use ecu::{Ecu, EcuConfig};

const ONSET: usize = 1000;
const END: usize = 1400;

/// Runs 2500 cycles; `fault(k, sample)` may alter or drop the sealed sample of cycle k.
fn run(
    cfg: &EcuConfig,
    mut fault: impl FnMut(usize, &mut Option<SensorSample>),
) -> Vec<ActuatorCommand> {
    let mut ecu = Ecu::new(cfg).unwrap();
    let mut car = MiniCar::new(UNLADEN, 100.0 / 3.6, 5.0);
    let mut out = Vec::new();
    for k in 0..2500usize {
        let mut s = Some(sealed(car.frame(), k as u64));
        fault(k, &mut s);
        let cmd = ecu.step(&Tick::step(k as u64, 1_000_000), s.as_ref());
        // a gentle left curve: 0.3 N m from 0.2 s
        let td = if k >= 200 { 0.3 } else { 0.0 };
        car.step(cmd.sw_motor_voltage_v, cmd.fw_motor_voltage_v, td);
        out.push(cmd);
    }
    out
}

fn state(c: &ActuatorCommand) -> EcuState {
    EcuState::try_from(c.ecu_state).unwrap()
}

/// First cycle >= from in state s.
fn first_in(cmds: &[ActuatorCommand], s: EcuState, from: usize) -> Option<usize> {
    (from..cmds.len()).find(|&k| state(&cmds[k]) == s)
}

fn channel_dropout(ch: SensorChannel) -> impl FnMut(usize, &mut Option<SensorSample>) {
    move |k, s| {
        if (ONSET..END).contains(&k) {
            if let Some(x) = s {
                x.payload.valid_mask &= !ch.bit();
                x.seal(ParticipantId::Plant, k as u64, k as u64, 0);
            }
        }
    }
}

fn check_path(
    cmds: &[ActuatorCommand],
    expected: EcuState,
    debounce: u32,
    recovery: u32,
) -> (usize, usize) {
    assert!(
        cmds[..ONSET]
            .iter()
            .skip(1)
            .all(|c| state(c) == EcuState::Normal),
        "not Normal before the fault"
    );
    let entered = first_in(cmds, expected, ONSET).expect("degraded state never entered");
    let left = first_in(cmds, EcuState::Normal, entered).expect("never recovered");
    let detection = entered - ONSET + 1;
    let recovery_latency = left - END + 1;
    println!(
        "{expected:?}: entered {} cycles after onset, Normal {} cycles after the fault ended",
        detection - 1,
        recovery_latency - 1
    );
    assert_eq!(detection, debounce as usize);
    assert_eq!(recovery_latency, recovery as usize);
    assert!(
        cmds[entered..END].iter().all(|c| state(c) == expected),
        "left {expected:?} while the fault was active"
    );
    (entered, left)
}

#[test]
fn yaw_rate_dropout_turns_the_afs_off_and_back_on() {
    let cfg = EcuConfig::default();
    let cmds = run(&cfg, channel_dropout(SensorChannel::YawRate));
    let (entered, left) = check_path(
        &cmds,
        EcuState::DegradedNoAfs,
        cfg.state.yaw_loss_cycles,
        cfg.state.recovery_cycles,
    );
    // AFS off: the road-wheel command is the plain ratio, no correction; the flag names the channel.
    for c in &cmds[entered..END] {
        assert_eq!(c.afs_correction_rad, 0.0);
        assert!(c.monitor_flags & flags::reported_invalid(SensorChannel::YawRate) != 0);
    }
    assert!(
        cmds[ONSET - 1].afs_correction_rad != 0.0,
        "AFS was active before"
    );
    assert!(cmds[left + 5].afs_correction_rad != 0.0, "AFS active again");
}

#[test]
fn implausible_lateral_acceleration_turns_the_afs_off() {
    let cfg = EcuConfig::default();
    let cmds = run(&cfg, |k, s| {
        if (ONSET..END).contains(&k) {
            if let Some(x) = s {
                x.payload.lateral_accel_m_s2 = 99.0; // outside +/-15 m/s^2
                x.seal(ParticipantId::Plant, k as u64, k as u64, 0);
            }
        }
    });
    // Recovery takes one more cycle: the jump from 99 back to the true value fails the rate check.
    check_path(
        &cmds,
        EcuState::DegradedNoAfs,
        cfg.state.yaw_loss_cycles,
        cfg.state.recovery_cycles + 1,
    );
    assert!(cmds[ONSET].monitor_flags & flags::implausible(SensorChannel::LateralAccel) != 0);
    assert!(cmds[END].monitor_flags & flags::implausible(SensorChannel::LateralAccel) != 0);
}

/// A gyro bias of 0.2 rad/s passes range and rate checks (after the onset jump); the model
/// cross-check flags it after `yaw_mismatch_cycles` and the AFS is switched off.
#[test]
fn biased_gyro_is_caught_by_the_model_cross_check() {
    let cfg = EcuConfig::default();
    let cmds = run(&cfg, |k, s| {
        if (ONSET..END).contains(&k) {
            if let Some(x) = s {
                x.payload.yaw_rate_rad_s += 0.2;
                x.seal(ParticipantId::Plant, k as u64, k as u64, 0);
            }
        }
    });
    let entered = first_in(&cmds, EcuState::DegradedNoAfs, ONSET).expect("bias not detected");
    let flagged = (ONSET..END)
        .find(|&k| cmds[k].monitor_flags & flags::YAW_MODEL_MISMATCH != 0)
        .unwrap();
    println!(
        "gyro bias: mismatch flagged {} cycles after onset, AFS off after {}",
        flagged - ONSET,
        entered - ONSET
    );
    // flagged once the mismatch held yaw_mismatch_cycles (counting from the cycle after the
    // onset jump), then the 5-cycle debounce of the yaw path
    assert_eq!(flagged - ONSET, cfg.observer.yaw_mismatch_cycles as usize);
    assert_eq!(entered - flagged, cfg.state.yaw_loss_cycles as usize - 1);
    assert!(cmds[entered..END]
        .iter()
        .all(|c| state(c) == EcuState::DegradedNoAfs));
    let back = first_in(&cmds, EcuState::Normal, END).expect("never recovered");
    assert!(back - END <= cfg.state.recovery_cycles as usize + 1);
}

#[test]
fn steer_angle_dropout_holds_then_ramps_the_road_wheel_command() {
    let cfg = EcuConfig::default();
    let cmds = run(&cfg, channel_dropout(SensorChannel::SteerWheelAngle));
    let (entered, _) = check_path(
        &cmds,
        EcuState::HoldAndRamp,
        cfg.state.steer_wheel_loss_cycles,
        cfg.state.recovery_cycles,
    );
    // Hold: the command of the last cycle before the state, for hold_cycles.
    let held = cmds[entered - 1].road_wheel_angle_ref_rad;
    for c in &cmds[entered..entered + cfg.state.hold_cycles as usize] {
        assert_eq!(c.road_wheel_angle_ref_rad, held);
    }
    // Ramp: never faster than ramp_rate; the SW-rate sensor is still valid, so the target is
    // the rate-integrated SW angle / OSR, and the steering-wheel motor keeps working.
    for w in cmds[entered..END].windows(2) {
        let d = (w[1].road_wheel_angle_ref_rad - w[0].road_wheel_angle_ref_rad).abs();
        assert!(d <= cfg.state.ramp_rate_rad_s * 1e-3 + 1e-15);
    }
    assert!(cmds[END - 1].sw_motor_voltage_v != 0.0);
}

/// SW angle and SW rate both lost: nothing to integrate, so the road-wheel command ramps to
/// straight ahead and the steering-wheel motor is off.
#[test]
fn steer_angle_and_rate_dropout_ramps_to_straight_ahead() {
    let cfg = EcuConfig::default();
    let both = SensorChannel::SteerWheelAngle.bit() | SensorChannel::SteerWheelRate.bit();
    let cmds = run(&cfg, move |k, s| {
        if (ONSET..END).contains(&k) {
            if let Some(x) = s {
                x.payload.valid_mask &= !both;
                x.seal(ParticipantId::Plant, k as u64, k as u64, 0);
            }
        }
    });
    let (entered, _) = check_path(
        &cmds,
        EcuState::HoldAndRamp,
        cfg.state.steer_wheel_loss_cycles,
        cfg.state.recovery_cycles,
    );
    let held = cmds[entered - 1].road_wheel_angle_ref_rad;
    assert!(
        held.abs() > 1e-3,
        "the curve should need some steering: {held}"
    );
    let ramp_start = entered + cfg.state.hold_cycles as usize;
    let expected_end = (held.abs()
        - cfg.state.ramp_rate_rad_s * 1e-3 * (END - 1 - ramp_start + 1) as f64)
        .max(0.0);
    assert!((cmds[END - 1].road_wheel_angle_ref_rad.abs() - expected_end).abs() < 1e-9);
    assert!(cmds[entered..END]
        .iter()
        .all(|c| c.sw_motor_voltage_v == 0.0));
}

/// Losing the column-torque or the rack-force sensor changes no state: the feel model is
/// slaved to the wheel, the aligning torque is estimated from eq 71; the flags say so.
#[test]
fn torque_sensor_losses_are_substituted_without_a_state_change() {
    let cfg = EcuConfig::default();
    for ch in [
        SensorChannel::ColumnTorque,
        SensorChannel::AligningTorque,
        SensorChannel::RoadWheelRate,
    ] {
        let cmds = run(&cfg, channel_dropout(ch));
        assert!(
            cmds[1..].iter().all(|c| state(c) == EcuState::Normal),
            "{ch:?}"
        );
        assert!(cmds[ONSET..END]
            .iter()
            .all(|c| c.monitor_flags & flags::reported_invalid(ch) != 0));
        assert!(cmds[ONSET..END]
            .iter()
            .all(|c| c.fw_motor_voltage_v.abs() < 42.0));
    }
}

#[test]
fn road_wheel_angle_dropout_enters_the_safe_state() {
    let cfg = EcuConfig::default();
    let cmds = run(&cfg, channel_dropout(SensorChannel::RoadWheelAngle));
    let (entered, left) = check_path(
        &cmds,
        EcuState::SafeState,
        cfg.state.road_wheel_loss_cycles,
        cfg.state.recovery_cycles,
    );
    for c in &cmds[entered..END] {
        assert_eq!((c.sw_motor_voltage_v, c.fw_motor_voltage_v), (0.0, 0.0));
    }
    // Bumpless restart: the command filter starts at the measured wheel, so the first voltages
    // after recovery stay well inside the clamp.
    for c in &cmds[left..left + 20] {
        assert!(
            c.fw_motor_voltage_v.abs() < 20.0,
            "{}",
            c.fw_motor_voltage_v
        );
    }
}

#[test]
fn frame_loss_holds_the_command_then_enters_the_safe_state() {
    let cfg = EcuConfig::default();
    let cmds = run(&cfg, |k, s| {
        if (ONSET..END).contains(&k) {
            *s = None;
        }
    });
    let (entered, _) = check_path(
        &cmds,
        EcuState::SafeState,
        cfg.state.frame_loss_cycles,
        cfg.state.recovery_cycles,
    );
    // While the loss is being confirmed, the last command is repeated.
    for c in &cmds[ONSET..entered] {
        assert_eq!(c.fw_motor_voltage_v, cmds[ONSET - 1].fw_motor_voltage_v);
        assert!(c.monitor_flags & flags::NO_DATA != 0);
    }
}

#[test]
fn corrupted_repeated_and_stale_frames_count_as_lost() {
    let cfg = EcuConfig::default();
    // checksum
    let cmds = run(&cfg, |k, s| {
        if (ONSET..END).contains(&k) {
            if let Some(x) = s {
                x.payload.yaw_rate_rad_s += 1e-6; // after sealing: the CRC no longer matches
            }
        }
    });
    check_path(
        &cmds,
        EcuState::SafeState,
        cfg.state.frame_loss_cycles,
        cfg.state.recovery_cycles,
    );
    assert!(cmds[ONSET].monitor_flags & flags::BAD_CHECKSUM != 0);
    // stale: the sample of cycle ONSET - 1 delivered again and again
    let mut frozen: Option<SensorSample> = None;
    let cmds = run(&cfg, move |k, s| {
        if k == ONSET - 1 {
            frozen = *s;
        }
        if (ONSET..END).contains(&k) {
            *s = frozen;
        }
    });
    check_path(
        &cmds,
        EcuState::SafeState,
        cfg.state.frame_loss_cycles,
        cfg.state.recovery_cycles,
    );
    assert!(cmds[ONSET].monitor_flags & flags::REPEATED != 0);
}

#[test]
fn a_single_spike_is_flagged_but_does_not_degrade() {
    let cfg = EcuConfig::default();
    let cmds = run(&cfg, |k, s| {
        if k == ONSET {
            if let Some(x) = s {
                x.payload.yaw_rate_rad_s += 0.5;
                x.seal(ParticipantId::Plant, k as u64, k as u64, 0);
            }
        }
    });
    assert!(cmds[ONSET].monitor_flags & flags::implausible(SensorChannel::YawRate) != 0);
    assert!(cmds[ONSET + 1].monitor_flags & flags::implausible(SensorChannel::YawRate) != 0);
    assert!(cmds[ONSET + 2].monitor_flags & flags::implausible(SensorChannel::YawRate) == 0);
    assert!(cmds[1..].iter().all(|c| state(c) == EcuState::Normal));
}

#[test]
fn passive_modes_publish_references_and_fixed_voltages() {
    let conv = EcuConfig {
        mode: "conventional".into(),
        ..Default::default()
    };
    let cmds = run(&conv, |_, _| {});
    assert!(cmds.iter().all(|c| state(c) == EcuState::Passive));
    assert!(cmds
        .iter()
        .all(|c| c.sw_motor_voltage_v == 0.0 && c.fw_motor_voltage_v == 0.0));
    let mut ol = EcuConfig {
        mode: "open-loop".into(),
        ..Default::default()
    };
    ol.open_loop.fw_motor_voltage_v = 3.0;
    ol.open_loop.start_s = 1.0;
    let cmds = run(&ol, |_, _| {});
    assert_eq!(cmds[999].fw_motor_voltage_v, 0.0);
    assert_eq!(cmds[1000].fw_motor_voltage_v, 3.0);
}

/// Same inputs, same bits: two runs through faults and recoveries.
#[test]
fn ecu_is_deterministic_to_the_bit() {
    let cfg = EcuConfig::default();
    let a = run(&cfg, channel_dropout(SensorChannel::SteerWheelAngle));
    let b = run(&cfg, channel_dropout(SensorChannel::SteerWheelAngle));
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(
            x.sw_motor_voltage_v.to_bits(),
            y.sw_motor_voltage_v.to_bits()
        );
        assert_eq!(
            x.fw_motor_voltage_v.to_bits(),
            y.fw_motor_voltage_v.to_bits()
        );
        assert_eq!(
            x.road_wheel_angle_ref_rad.to_bits(),
            y.road_wheel_angle_ref_rad.to_bits()
        );
        assert_eq!(x.monitor_flags, y.monitor_flags);
    }
}
