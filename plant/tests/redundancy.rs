//! The redundant plant (`[vehicle.redundancy]`): equivalence with the single-channel plant, the
//! two-winding motor against its analytic solutions, the passivation paths, and the separation
//! of the two sensor channels.

use bus_types::faults::{Actuator, FaultKind, SensorChannel};
use bus_types::{
    actuator_status, channel_status, ActuatorCommand, ChannelRole, DriverCommand, FaultSlot,
    Payload, SensorFrame, Tick,
};
use plant::{Plant, PlantConfig, RedundantOutput, WindingInput};

const T: u64 = 1_000_000;
const H_S: f64 = 1e-3;

fn cfg(text: &str) -> PlantConfig {
    toml::from_str(text).unwrap()
}

fn redundant(extra: &str) -> Plant {
    Plant::new(&cfg(&format!("speed_kmh = 60.0\n[redundancy]\n{extra}")), 7).unwrap()
}

fn drv(td: f64) -> DriverCommand {
    DriverCommand {
        driver_torque_nm: td,
        speed_target_m_s: 60.0 / 3.6,
        ..Default::default()
    }
}

fn cmd(fw_v: f64, role: ChannelRole, flags: u32) -> ActuatorCommand {
    ActuatorCommand {
        fw_motor_voltage_v: fw_v,
        sw_motor_voltage_v: 0.3,
        channel_status: role.code() | flags,
        ..Default::default()
    }
}

fn slot(kind: FaultKind, target: u32, channel: u32, p0: f64) -> FaultSlot {
    FaultSlot {
        kind: kind.code(),
        target,
        channel,
        param0: p0,
        start_cycle: 0,
        schedule_index: kind.code(),
        ..Default::default()
    }
}

fn tick(k: u64, faults: &[FaultSlot]) -> Tick {
    let mut t = Tick::step(k, T);
    t.faults[..faults.len()].copy_from_slice(faults);
    t.active_faults = faults.len() as u32;
    t
}

/// One redundant step with both channels fresh.
fn both(
    p: &mut Plant,
    t: &Tick,
    d: &DriverCommand,
    a: &ActuatorCommand,
    b: &ActuatorCommand,
) -> RedundantOutput {
    p.step_redundant(t, d, [fresh(a, true), fresh(b, true)])
}

fn fresh(c: &ActuatorCommand, fresh: bool) -> WindingInput<'_> {
    WindingInput { command: c, fresh }
}

/// The paper's motor: R, L, K of the front-wheel parameters.
fn rlk(p: &Plant) -> (f64, f64, f64) {
    let f = &p.params().front_wheel;
    (f.r_wa_ohm, f.l_wa_h, f.k_wb_nm_a)
}

#[test]
fn equal_windings_are_the_single_channel_plant_bit_for_bit() {
    let sensors = "[sensors.yaw_rate]\nnoise_sigma = 0.002\n[sensors.lateral_accel]\nnoise_sigma = 0.05\nquantisation = 0.01\n";
    let mut single = Plant::new(&cfg(&format!("speed_kmh = 60.0\n{sensors}")), 7).unwrap();
    let mut red = Plant::new(
        &cfg(&format!("speed_kmh = 60.0\n{sensors}[redundancy]\n")),
        7,
    )
    .unwrap();
    assert!(red.is_redundant() && !single.is_redundant());
    for k in 0..3000u64 {
        let t = k as f64 * H_S;
        let d = drv(2.0 * (3.0 * t).sin());
        let c = ActuatorCommand {
            fw_motor_voltage_v: 4.0 * (5.0 * t).sin() + 0.5,
            sw_motor_voltage_v: -0.4 * (2.0 * t).cos(),
            channel_status: ChannelRole::Master.code(),
            ..Default::default()
        };
        let b = ActuatorCommand {
            channel_status: ChannelRole::Follower.code(),
            ..c
        };
        let tk = Tick::step(k, T);
        let s = single.step(&tk, &d, &c);
        let r = both(&mut red, &tk, &d, &c, &b);
        assert_eq!(s.truth.status, 0);
        assert_eq!(
            s.truth.as_bytes(),
            r.truth.as_bytes(),
            "truth differs in cycle {k}"
        );
        // Channel A reports its own winding: half the motor current, exactly (d = 0).
        let mut a = r.sensors[0];
        assert_eq!(
            a.fw_motor_current_a.to_bits(),
            (s.sensors.fw_motor_current_a * 0.5).to_bits(),
            "cycle {k}"
        );
        assert_eq!(a.actuator_status, actuator_status::WINDING_CONNECTED);
        a.fw_motor_current_a = s.sensors.fw_motor_current_a;
        a.actuator_status = 0;
        assert_eq!(
            a.as_bytes(),
            s.sensors.as_bytes(),
            "channel A differs in cycle {k}"
        );
        assert_eq!(single.state(), red.state());
    }
}

#[test]
fn one_winding_at_stall_gives_half_the_torque() {
    let v = 6.0;
    let stuck = slot(FaultKind::MotorStuck, Actuator::FwMotor.code(), 0, 0.0);
    let open_b = slot(FaultKind::WindingOpen, Actuator::FwMotor.code(), 1, 0.0);
    let (a, b) = (
        cmd(v, ChannelRole::Master, 0),
        cmd(v, ChannelRole::Follower, 0),
    );
    let mut p = redundant("");
    let (r, _, k) = rlk(&p);
    let mut two = redundant("");
    let (mut out1, mut out2) = (RedundantOutput::default(), RedundantOutput::default());
    for c in 0..300 {
        out1 = both(&mut p, &tick(c, &[stuck, open_b]), &drv(0.0), &a, &b);
        out2 = both(&mut two, &tick(c, &[stuck]), &drv(0.0), &a, &b);
    }
    let i_one = v / (2.0 * r);
    let rel = |x: f64, y: f64| (x - y).abs() / y.abs();
    assert!(
        rel(out1.windings[0].current_a, i_one) < 1e-9,
        "{:?}",
        out1.windings
    );
    assert_eq!(out1.windings[1].current_a, 0.0);
    assert!(!out1.windings[1].connected && out1.windings[0].connected);
    assert!(rel(out1.truth.fw_motor_torque_nm, k * i_one) < 1e-9);
    assert_eq!(out1.truth.fw_motor_voltage_v, v);
    assert!(rel(out2.truth.fw_motor_torque_nm, k * v / r) < 1e-9);
    assert!(rel(out1.sensors[0].fw_motor_current_a, i_one) < 1e-9);
    assert_eq!(out1.sensors[1].fw_motor_current_a, 0.0);
}

#[test]
fn difference_current_decays_with_the_motor_time_constant() {
    let mut p = redundant("");
    let (r, l, _) = rlk(&p);
    let d = drv(0.0);
    let mut out = RedundantOutput::default();
    for c in 0..100 {
        let (a, b) = (
            cmd(6.0, ChannelRole::Master, 0),
            cmd(2.0, ChannelRole::Follower, 0),
        );
        out = both(&mut p, &Tick::step(c, T), &d, &a, &b);
    }
    let diff = |o: &RedundantOutput| o.windings[0].current_a - o.windings[1].current_a;
    let d0 = diff(&out);
    assert!(
        (d0 - 4.0 / (2.0 * r)).abs() < 1e-9 * d0,
        "steady d = dv/(2R): {d0}"
    );
    let (a, b) = (
        cmd(4.0, ChannelRole::Master, 0),
        cmd(4.0, ChannelRole::Follower, 0),
    );
    for n in 1..=20 {
        out = both(&mut p, &Tick::step(100 + n, T), &d, &a, &b);
        let expected = d0 * (-(n as f64) * H_S * r / l).exp();
        assert!(
            (diff(&out) - expected).abs() < 1e-9 * d0,
            "step {n}: {} vs {expected}",
            diff(&out)
        );
    }
}

/// Runs `n` cycles from 0 with `inputs(k)` giving (A fresh, B fresh, A command, B command).
fn run(
    p: &mut Plant,
    faults: &[FaultSlot],
    cycles: std::ops::Range<u64>,
    mut inputs: impl FnMut(u64) -> (bool, bool, ActuatorCommand, ActuatorCommand),
    mut check: impl FnMut(u64, &RedundantOutput),
) {
    for k in cycles {
        let (fa, fb, a, b) = inputs(k);
        let out = p.step_redundant(&tick(k, faults), &drv(0.5), [fresh(&a, fa), fresh(&b, fb)]);
        check(k, &out);
    }
}

fn healthy(_: u64) -> (ActuatorCommand, ActuatorCommand) {
    (
        cmd(1.0, ChannelRole::Master, 0),
        cmd(1.0, ChannelRole::Follower, 0),
    )
}

#[test]
fn watchdog_trips_after_exactly_its_cycles_and_not_when_dead() {
    let silent_from = 11;
    for dead in [false, true] {
        let faults = if dead {
            vec![slot(
                FaultKind::WatchdogDead,
                Actuator::FwMotor.code(),
                1,
                0.0,
            )]
        } else {
            vec![]
        };
        let mut p = redundant("watchdog_cycles = 5");
        let inputs = |k| {
            let (a, b) = healthy(k);
            (true, k < silent_from, a, b)
        };
        run(&mut p, &faults, 0..100, inputs, |k, o| {
            let should_trip = !dead && k >= silent_from + 4; // the 5th silent step
            assert_eq!(
                o.windings[1].watchdog_tripped, should_trip,
                "cycle {k}, dead {dead}"
            );
            assert_eq!(o.windings[1].connected, !should_trip, "cycle {k}");
            let bits = o.sensors[1].actuator_status;
            assert_eq!(bits & actuator_status::WATCHDOG_TRIPPED != 0, should_trip);
            assert_eq!(bits & actuator_status::WINDING_CONNECTED == 0, should_trip);
            assert!(o.windings[0].connected && !o.windings[0].watchdog_tripped);
        });
    }
}

#[test]
fn watchdog_latches_when_the_channel_returns() {
    let mut p = redundant("watchdog_cycles = 3");
    let inputs = |k| {
        let (a, b) = healthy(k);
        (true, !(5..8).contains(&k), a, b)
    };
    run(&mut p, &[], 0..40, inputs, |k, o| {
        assert_eq!(o.windings[1].watchdog_tripped, k >= 7, "cycle {k}");
    });
}

#[test]
fn open_partner_from_b_opens_a_unless_stuck_closed() {
    for stuck in [false, true] {
        let faults = if stuck {
            vec![slot(
                FaultKind::DisableStuckClosed,
                Actuator::FwMotor.code(),
                0,
                0.0,
            )]
        } else {
            vec![]
        };
        let mut p = redundant("");
        let inputs = |k| {
            let a = cmd(2.0, ChannelRole::Master, 0);
            let flags = if k == 10 {
                channel_status::OPEN_PARTNER
            } else {
                0
            };
            (true, true, a, cmd(2.0, ChannelRole::Sole, flags))
        };
        run(&mut p, &faults, 0..30, inputs, |k, o| {
            let open = !stuck && k >= 10;
            assert_eq!(o.windings[0].switch_open, open, "cycle {k} stuck {stuck}");
            assert_eq!(o.windings[0].connected, !open);
            assert_eq!(o.windings[0].current_a == 0.0, open || k == 0, "cycle {k}");
            assert!(o.windings[1].connected);
        });
    }
}

#[test]
fn open_own_latches_the_own_switch() {
    let mut p = redundant("");
    let inputs = |k| {
        let f = if k == 4 { channel_status::OPEN_OWN } else { 0 };
        (
            true,
            true,
            cmd(2.0, ChannelRole::Master, 0),
            cmd(2.0, ChannelRole::Follower, f),
        )
    };
    run(&mut p, &[], 0..20, inputs, |k, o| {
        assert_eq!(o.windings[1].switch_open, k >= 4, "cycle {k}");
        assert!(!o.windings[0].switch_open);
    });
}

#[test]
fn switch_test_reads_back_without_disturbing_and_a_stuck_switch_fails_it() {
    for stuck in [false, true] {
        let faults = if stuck {
            vec![slot(
                FaultKind::DisableStuckClosed,
                Actuator::FwMotor.code(),
                0,
                0.0,
            )]
        } else {
            vec![]
        };
        let mut p = redundant("");
        let inputs = |k| {
            let f = if k == 20 {
                channel_status::TEST_SWITCH
            } else {
                0
            };
            (
                true,
                true,
                cmd(3.0, ChannelRole::Master, f),
                cmd(3.0, ChannelRole::Follower, 0),
            )
        };
        run(&mut p, &faults, 0..40, inputs, |k, o| {
            let opened = !stuck && k == 20;
            let bits = o.sensors[0].actuator_status;
            assert_eq!(
                bits & actuator_status::SWITCH_TEST_OPENED != 0,
                opened,
                "cycle {k}"
            );
            // The test pulse is far shorter than L/R: the winding keeps conducting.
            assert!(o.windings[0].connected, "cycle {k}");
            assert!(!o.windings[0].switch_open, "a test does not latch");
            assert!(k == 0 || o.windings[0].current_a.abs() > 0.0, "cycle {k}");
        });
    }
}

#[test]
fn a_held_command_keeps_driving_until_the_watchdog_acts() {
    let mut p = redundant("watchdog_cycles = 10");
    let inputs = |k| {
        let (a, b) = (
            cmd(5.0, ChannelRole::Master, 0),
            cmd(5.0, ChannelRole::Follower, 0),
        );
        (k < 50, true, a, b)
    };
    run(&mut p, &[], 1..80, inputs, |k, o| {
        let expect = if k < 59 { 5.0 } else { 0.0 };
        assert_eq!(o.windings[0].voltage_v, expect, "cycle {k}");
    });
}

#[test]
fn channel_b_sensor_fault_changes_only_channel_b() {
    let stuck_b = slot(
        FaultKind::SensorStuck,
        SensorChannel::SteerWheelAngle.code(),
        1,
        0.0,
    );
    let bias_b = slot(
        FaultKind::SensorBias,
        SensorChannel::YawRate.code(),
        1,
        0.125,
    );
    let mut faulty = redundant("");
    let mut clean = redundant("");
    let (a, b) = healthy(0);
    let mut first_b = None;
    for k in 0..500 {
        let d = drv(3.0);
        let f = both(&mut faulty, &tick(k, &[stuck_b, bias_b]), &d, &a, &b);
        let c = both(&mut clean, &Tick::step(k, T), &d, &a, &b);
        assert_eq!(
            f.sensors[0].as_bytes(),
            c.sensors[0].as_bytes(),
            "channel A, cycle {k}"
        );
        assert_eq!(
            f.sensors[1].yaw_rate_rad_s,
            c.sensors[1].yaw_rate_rad_s + 0.125
        );
        let b0 = *first_b.get_or_insert(f.sensors[1].steer_wheel_angle_rad);
        assert_eq!(f.sensors[1].steer_wheel_angle_rad, b0);
        if k > 50 {
            assert_ne!(
                f.sensors[1].steer_wheel_angle_rad,
                c.sensors[1].steer_wheel_angle_rad
            );
        }
    }
}

#[test]
fn channel_b_has_its_own_noise_and_offsets() {
    let text = "speed_kmh = 60.0\n[sensors.yaw_rate]\nnoise_sigma = 0.01\n[redundancy.offset_b]\nspeed = 0.25\n";
    let c = cfg(text);
    let r = c.redundancy.unwrap();
    assert_eq!(r.sensors_b, c.sensors, "sensors_b defaults to channel A's");
    assert_eq!(r.watchdog_cycles, 5);
    let mut p = Plant::new(&c, 3).unwrap();
    let (a, b) = healthy(0);
    let out = both(&mut p, &Tick::step(0, T), &drv(0.0), &a, &b);
    let [fa, fb]: [SensorFrame; 2] = out.sensors;
    assert_ne!(
        fa.yaw_rate_rad_s, fb.yaw_rate_rad_s,
        "independent noise streams"
    );
    assert_eq!(fb.speed_m_s, fa.speed_m_s + 0.25);
    assert_eq!(fb.steer_wheel_angle_rad, fa.steer_wheel_angle_rad);
}

#[test]
fn configuration_errors_name_the_key() {
    let bad = |extra: &str| {
        let c = cfg(&format!("speed_kmh = 60.0\n[redundancy]\n{extra}"));
        Plant::new(&c, 0).err().unwrap().key
    };
    assert_eq!(
        bad("watchdog_cycles = 0"),
        "vehicle.redundancy.watchdog_cycles"
    );
    assert_eq!(
        bad("winding_current_limit_a = -1.0"),
        "vehicle.redundancy.winding_current_limit_a"
    );
    assert_eq!(
        bad("[redundancy.sensors_b.speed]\nnoise_sigma = -1.0"),
        "vehicle.redundancy.sensors_b.speed.noise_sigma"
    );
    let unknown = toml::from_str::<PlantConfig>("speed_kmh = 1.0\n[redundancy]\nwatchdog = 3\n");
    assert!(unknown.is_err());
    let conv = cfg("speed_kmh = 60.0\nsteering = \"conventional\"\n[redundancy]\n");
    assert_eq!(
        Plant::new(&conv, 0).err().unwrap().key,
        "vehicle.redundancy"
    );
}

#[test]
fn stuck_inverter_applies_its_voltage() {
    let v_stuck = 5.0;
    let stuck_a = slot(
        FaultKind::WindingStuck,
        Actuator::FwMotor.code(),
        0,
        v_stuck,
    );
    let shaft = slot(FaultKind::MotorStuck, Actuator::FwMotor.code(), 0, 0.0);
    let (a, b) = (
        cmd(0.0, ChannelRole::Master, 0),
        cmd(0.0, ChannelRole::Follower, 0),
    );
    // Stalled shaft: omega = 0, so i_a = v/(2R) and i_b = 0 exactly at steady state.
    let mut p = redundant("");
    let (r, _, k) = rlk(&p);
    let mut out = RedundantOutput::default();
    for c in 0..300 {
        out = both(&mut p, &tick(c, &[stuck_a, shaft]), &drv(0.0), &a, &b);
    }
    assert!((out.windings[0].current_a - v_stuck / (2.0 * r)).abs() < 1e-9);
    assert!(out.windings[1].current_a.abs() < 1e-9);
    assert_eq!(out.windings[0].voltage_v, v_stuck);
    assert_eq!(out.truth.fw_motor_voltage_v, v_stuck / 2.0);
    // Free shaft: i_a = (v - K omega)/(2R) once the electrical transient (L/R = 2.5 ms) is over.
    let mut p = redundant("");
    let j = p.params().front_wheel.j_wm_kg_m2;
    for c in 0..3000 {
        let out = both(&mut p, &tick(c, &[stuck_a]), &drv(0.0), &a, &b);
        let omega = p.state()[18] / j;
        if c > 100 {
            let expected = (v_stuck - k * omega) / (2.0 * r);
            let err = (out.windings[0].current_a - expected).abs();
            assert!(
                err < 0.02 * expected.abs().max(1.0),
                "cycle {c}: {} vs {expected}",
                out.windings[0].current_a
            );
        }
    }
}

#[test]
fn feel_motor_follows_the_commanding_channel() {
    let mut p = redundant("");
    let a = ActuatorCommand {
        sw_motor_voltage_v: 1.0,
        ..cmd(0.0, ChannelRole::Master, channel_status::OPEN_OWN)
    };
    let b = ActuatorCommand {
        sw_motor_voltage_v: -2.0,
        ..cmd(0.0, ChannelRole::Sole, 0)
    };
    both(&mut p, &Tick::step(0, T), &drv(0.0), &a, &b);
    let out = both(&mut p, &Tick::step(1, T), &drv(0.0), &a, &b);
    assert_eq!(
        out.truth.sw_motor_voltage_v, -2.0,
        "A passivated: B (sole) drives the feel motor"
    );
    let f = cmd(0.0, ChannelRole::Follower, 0);
    let out = both(&mut p, &Tick::step(2, T), &drv(0.0), &a, &f);
    assert_eq!(out.truth.sw_motor_voltage_v, 0.0, "nobody in command: 0 V");
}
