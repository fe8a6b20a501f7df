//! The whole plant step: data-flow contract (prime cycle, status reporting, determinism),
//! conventional steering, sensor and actuator faults, configuration errors, and the same bits
//! from the AVX and the baseline lanes.

use bus_types::faults::{Actuator, FaultKind, SensorChannel};
use bus_types::{ActuatorCommand, DriverCommand, FaultSlot, PlantStatus, Tick};
use plant::{Plant, PlantConfig, SteeringKind, STATE_NAMES};

const T: u64 = 1_000_000;

fn cfg(text: &str) -> PlantConfig {
    toml::from_str(text).unwrap()
}

fn drv(td: f64, kmh: f64) -> DriverCommand {
    DriverCommand {
        driver_torque_nm: td,
        speed_target_m_s: kmh / 3.6,
        ..Default::default()
    }
}

fn with_fault(cycle: u64, kind: FaultKind, target: u32, p0: f64, p1: f64, start: u64) -> Tick {
    let mut t = Tick::step(cycle, T);
    t.faults[0] = FaultSlot {
        kind: kind.code(),
        target,
        start_cycle: start,
        param0: p0,
        param1: p1,
        seed: 42,
        ..Default::default()
    };
    t.active_faults = 1;
    t
}

#[test]
fn prime_cycle_publishes_the_initial_state_without_integrating() {
    let mut p = Plant::new(&PlantConfig::at_speed(100.0), 0).unwrap();
    let before = p.state();
    let out = p.step(
        &Tick::step(0, T),
        &drv(5.0, 100.0),
        &ActuatorCommand {
            sw_motor_voltage_v: 12.0,
            ..Default::default()
        },
    );
    assert_eq!(p.state(), before);
    assert_eq!(out.truth.time_s, 0.0);
    assert!((out.truth.vx_m_s - 100.0 / 3.6).abs() < 1e-12);
    assert!((out.sensors.speed_m_s - 100.0 / 3.6).abs() < 1e-12);
    assert_eq!(out.sensors.valid_mask, SensorChannel::ALL_VALID);
    let out = p.step(
        &Tick::step(1, T),
        &drv(5.0, 100.0),
        &ActuatorCommand::default(),
    );
    assert!(
        out.truth.steer_wheel_rate_rad_s > 0.0,
        "cycle 1 integrates with the held driver torque"
    );
    assert!((out.truth.time_s - 1e-3).abs() < 1e-15);
}

#[test]
fn non_finite_input_is_reported_as_status_and_the_state_freezes() {
    let mut p = Plant::new(&PlantConfig::at_speed(60.0), 0).unwrap();
    let act = ActuatorCommand::default();
    for k in 0..10 {
        p.step(&Tick::step(k, T), &drv(1.0, 60.0), &act);
    }
    let good = p.state();
    let out = p.step(&Tick::step(10, T), &drv(f64::NAN, 60.0), &act);
    assert_eq!(out.truth.status, PlantStatus::NonFinite.code());
    let name = STATE_NAMES[out.truth.bad_state_index as usize];
    assert!(
        name.starts_with("sw_"),
        "NaN driver torque enters the steering-wheel subsystem first: {name}"
    );
    assert_eq!(p.state(), good, "state frozen at the last good value");
    for v in [
        out.truth.vx_m_s,
        out.truth.yaw_rate_rad_s,
        out.truth.steer_wheel_angle_rad,
    ] {
        assert!(v.is_finite());
    }
    let later = p.step(&Tick::step(11, T), &drv(1.0, 60.0), &act);
    assert_eq!(later.truth.status, PlantStatus::NonFinite.code());
    assert_eq!(p.state(), good);
    assert!((later.truth.time_s - 0.011).abs() < 1e-12);
}

#[test]
fn implausible_state_is_reported_as_exploded() {
    let mut p = Plant::new(&PlantConfig::at_speed(60.0), 0).unwrap();
    p.step(
        &Tick::step(0, T),
        &drv(0.0, 60.0),
        &ActuatorCommand::default(),
    );
    let i = STATE_NAMES.iter().position(|n| *n == "vy_m_s").unwrap();
    p.set_state_variable(i, 80.0);
    let out = p.step(
        &Tick::step(1, T),
        &drv(0.0, 60.0),
        &ActuatorCommand::default(),
    );
    assert_eq!(out.truth.status, PlantStatus::Exploded.code());
    assert_eq!(out.truth.bad_state_index as usize, i);
}

fn run(
    p: &mut Plant,
    n: u64,
    d: &DriverCommand,
    a: &ActuatorCommand,
) -> Vec<bus_types::PlantOutput> {
    (0..n).map(|k| p.step(&Tick::step(k, T), d, a)).collect()
}

#[test]
fn same_seed_same_bits_with_sensor_noise() {
    let text = "speed_kmh = 80.0\n[sensors.yaw_rate]\nnoise_sigma = 0.01\nquantisation = 0.001\n";
    let d = drv(2.0, 80.0);
    let a = ActuatorCommand {
        sw_motor_voltage_v: -1.0,
        fw_motor_voltage_v: 3.0,
        ..Default::default()
    };
    let r1 = run(&mut Plant::new(&cfg(text), 7).unwrap(), 300, &d, &a);
    let r2 = run(&mut Plant::new(&cfg(text), 7).unwrap(), 300, &d, &a);
    let r3 = run(&mut Plant::new(&cfg(text), 8).unwrap(), 300, &d, &a);
    let bits = |r: &[bus_types::PlantOutput]| {
        r.iter()
            .map(|o| o.sensors.yaw_rate_rad_s.to_bits() ^ o.truth.y_m.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&r1), bits(&r2));
    assert_ne!(bits(&r1), bits(&r3));
    // Noise is there, quantised to the resolution.
    let noisy = &r1[200].sensors.yaw_rate_rad_s;
    assert!((noisy / 0.001 - (noisy / 0.001).round()).abs() < 1e-9);
    let dev: f64 = r1
        .iter()
        .map(|o| (o.sensors.yaw_rate_rad_s - o.truth.yaw_rate_rad_s).powi(2))
        .sum::<f64>()
        / 300.0;
    assert!((dev.sqrt() - 0.01).abs() < 0.002, "sigma {}", dev.sqrt());
}

#[test]
fn conventional_steering_follows_the_column_and_self_centres() {
    let c = cfg("speed_kmh = 60.0\nsteering = \"conventional\"\n");
    assert_eq!(c.steering, SteeringKind::Conventional);
    let mut p = Plant::new(&c, 0).unwrap();
    let act = ActuatorCommand {
        sw_motor_voltage_v: 12.0,
        fw_motor_voltage_v: 42.0,
        ..Default::default()
    };
    let mut last = None;
    for k in 0..3000 {
        let td = if k < 1500 { 3.0 } else { 0.0 };
        let o = p.step(&Tick::step(k, T), &drv(td, 60.0), &act);
        assert!(
            (o.truth.road_wheel_angle_rad - o.truth.steer_wheel_angle_rad / 17.4).abs() < 1e-12
        );
        assert_eq!(
            o.truth.sw_motor_torque_nm, 0.0,
            "no motors in a conventional car"
        );
        if k == 1499 {
            // Driver torque balanced by the aligning torque through k_a: a steady turn.
            assert!(o.truth.yaw_rate_rad_s > 0.05 && o.truth.aligning_torque_nm > 0.0);
            let balance = 3.0 - p.params().conventional.k_a * o.truth.aligning_torque_nm;
            assert!(balance.abs() < 0.1, "rim torque balance {balance}");
        }
        last = Some(o);
    }
    // Released: the aligning torque brings the wheel back towards centre.
    let o = last.unwrap();
    assert!(
        o.truth.steer_wheel_angle_rad.abs() < 0.05,
        "{}",
        o.truth.steer_wheel_angle_rad
    );
}

#[test]
fn sensor_faults_act_on_their_channel() {
    let d = drv(1.0, 60.0);
    let a = ActuatorCommand::default();
    let mut p = Plant::new(&PlantConfig::at_speed(60.0), 0).unwrap();
    for k in 0..100 {
        p.step(&Tick::step(k, T), &d, &a);
    }
    let yaw = SensorChannel::YawRate.code();
    let swa = SensorChannel::SteerWheelAngle.code();
    // Dropout: invalid bit cleared and value zeroed, others untouched.
    let o = p.step(
        &with_fault(100, FaultKind::SensorDropout, swa, 0.0, 0.0, 100),
        &d,
        &a,
    );
    assert_eq!(
        o.sensors.valid_mask,
        SensorChannel::ALL_VALID & !SensorChannel::SteerWheelAngle.bit()
    );
    assert_eq!(o.sensors.steer_wheel_angle_rad, 0.0);
    assert!(o.truth.steer_wheel_angle_rad > 0.0);
    assert_eq!(o.sensors.yaw_rate_rad_s, o.truth.yaw_rate_rad_s);
    // Bias, gain, out of range.
    let o = p.step(
        &with_fault(101, FaultKind::SensorBias, yaw, 0.5, 0.0, 101),
        &d,
        &a,
    );
    assert!((o.sensors.yaw_rate_rad_s - o.truth.yaw_rate_rad_s - 0.5).abs() < 1e-12);
    let o = p.step(
        &with_fault(102, FaultKind::SensorGain, swa, 2.0, 0.0, 102),
        &d,
        &a,
    );
    assert!((o.sensors.steer_wheel_angle_rad - 2.0 * o.truth.steer_wheel_angle_rad).abs() < 1e-12);
    let o = p.step(
        &with_fault(103, FaultKind::SensorOutOfRange, yaw, 99.0, 0.0, 103),
        &d,
        &a,
    );
    assert_eq!(o.sensors.yaw_rate_rad_s, 99.0);
    // Stuck: holds the onset value while the truth moves on.
    let onset = p.step(
        &with_fault(104, FaultKind::SensorStuck, swa, 0.0, 0.0, 104),
        &d,
        &a,
    );
    let mut o = onset;
    for k in 105..200 {
        o = p.step(
            &with_fault(k, FaultKind::SensorStuck, swa, 0.0, 0.0, 104),
            &d,
            &a,
        );
    }
    assert_eq!(
        o.sensors.steer_wheel_angle_rad,
        onset.sensors.steer_wheel_angle_rad
    );
    assert!(o.truth.steer_wheel_angle_rad > onset.truth.steer_wheel_angle_rad + 0.1);
    // Released when the fault ends.
    let o = p.step(&Tick::step(200, T), &d, &a);
    assert_eq!(
        o.sensors.steer_wheel_angle_rad,
        o.truth.steer_wheel_angle_rad
    );
    // Drift: param0 per second since onset.
    let o = p.step(
        &with_fault(300, FaultKind::SensorDrift, yaw, 0.2, 0.0, 200),
        &d,
        &a,
    );
    assert!((o.sensors.yaw_rate_rad_s - o.truth.yaw_rate_rad_s - 0.02).abs() < 1e-9);
    // Spike every 10 cycles.
    let s = p.step(
        &with_fault(310, FaultKind::SensorSpike, yaw, 1.0, 10.0, 300),
        &d,
        &a,
    );
    let n = p.step(
        &with_fault(311, FaultKind::SensorSpike, yaw, 1.0, 10.0, 300),
        &d,
        &a,
    );
    assert!((s.sensors.yaw_rate_rad_s - s.truth.yaw_rate_rad_s - 1.0).abs() < 1e-12);
    assert_eq!(n.sensors.yaw_rate_rad_s, n.truth.yaw_rate_rad_s);
    // Quantisation.
    let o = p.step(
        &with_fault(312, FaultKind::SensorQuantisation, swa, 0.1, 0.0, 312),
        &d,
        &a,
    );
    assert!(
        (o.sensors.steer_wheel_angle_rad / 0.1 - (o.sensors.steer_wheel_angle_rad / 0.1).round())
            .abs()
            < 1e-9
    );
    // Noise: seeded by the fault's seed and cycle offset (reproducible, zero mean, param0 sigma).
    let mut sum = 0.0;
    let mut sq = 0.0;
    for k in 313..1313 {
        let o = p.step(
            &with_fault(k, FaultKind::SensorNoise, yaw, 0.05, 0.0, 313),
            &d,
            &a,
        );
        let e = o.sensors.yaw_rate_rad_s - o.truth.yaw_rate_rad_s;
        sum += e;
        sq += e * e;
    }
    let (mean, sd) = (sum / 1000.0, (sq / 1000.0 - (sum / 1000.0).powi(2)).sqrt());
    assert!(
        mean.abs() < 0.006 && (sd - 0.05).abs() < 0.006,
        "noise mean {mean} sd {sd}"
    );
}

#[test]
fn actuator_faults_act_on_their_motor() {
    let d = drv(0.0, 60.0);
    let a = ActuatorCommand {
        sw_motor_voltage_v: 5.0,
        fw_motor_voltage_v: 20.0,
        ..Default::default()
    };
    let fw = Actuator::FwMotor.code();
    let sw = Actuator::SwMotor.code();
    let go = |f: Option<(FaultKind, u32, f64)>| {
        let mut p = Plant::new(&PlantConfig::at_speed(60.0), 0).unwrap();
        let mut o = None;
        for k in 0..300 {
            let t = match f {
                Some((kind, target, p0)) => with_fault(k, kind, target, p0, 0.0, 0),
                None => Tick::step(k, T),
            };
            o = Some(p.step(&t, &d, &a));
        }
        o.unwrap().truth
    };
    let healthy = go(None);
    assert!(healthy.road_wheel_angle_rad > 0.01 && healthy.fw_motor_voltage_v == 20.0);
    let open = go(Some((FaultKind::MotorOpenCircuit, fw, 0.0)));
    assert_eq!(open.fw_motor_torque_nm, 0.0);
    assert_eq!(open.fw_motor_voltage_v, 0.0);
    assert!(
        open.road_wheel_angle_rad.abs() < 1e-3,
        "open front motor: wheels stay centred"
    );
    assert!(
        (open.sw_motor_voltage_v - 5.0).abs() < 1e-12,
        "the other motor is unaffected"
    );
    let stuck = go(Some((FaultKind::MotorStuck, fw, 0.0)));
    assert!(stuck.road_wheel_angle_rad.abs() < 1e-3 && stuck.fw_motor_torque_nm.abs() > 1.0);
    let sat = go(Some((FaultKind::VoltageSaturation, fw, 4.0)));
    assert_eq!(sat.fw_motor_voltage_v, 4.0);
    assert!(sat.road_wheel_angle_rad < 0.5 * healthy.road_wheel_angle_rad);
    let lim = go(Some((FaultKind::TorqueLimit, sw, 0.2)));
    assert!(lim.sw_motor_torque_nm.abs() <= 0.2 + 1e-9);
    let healthy_sw = healthy.sw_motor_torque_nm.abs();
    assert!(
        healthy_sw > 0.2,
        "the limit is active: healthy {healthy_sw}"
    );
    // Supply clamps of docs/physics.md S6.
    let big = ActuatorCommand {
        sw_motor_voltage_v: 100.0,
        fw_motor_voltage_v: -100.0,
        ..Default::default()
    };
    let mut p = Plant::new(&PlantConfig::at_speed(60.0), 0).unwrap();
    p.step(&Tick::step(0, T), &d, &big);
    let o = p.step(&Tick::step(1, T), &d, &big);
    assert_eq!(
        (o.truth.sw_motor_voltage_v, o.truth.fw_motor_voltage_v),
        (12.0, -42.0)
    );
}

#[test]
fn configuration_errors_name_the_key() {
    let e = Plant::new(&cfg("speed_kmh = 60.0\nmu = -1.0\n"), 0)
        .err()
        .unwrap();
    assert_eq!(e.key, "vehicle.mu");
    let e = Plant::new(&cfg("speed_kmh = 1e9\n"), 0).err().unwrap();
    assert_eq!(e.key, "vehicle.speed_kmh");
    let e = Plant::new(
        &cfg("speed_kmh = 60.0\n[sensors.speed]\nnoise_sigma = -1.0\n"),
        0,
    )
    .err()
    .unwrap();
    assert_eq!(e.key, "vehicle.sensors.speed.noise_sigma");
    let e = Plant::new(
        &cfg("speed_kmh = 60.0\nparams = \"no/such/file.toml\"\n"),
        0,
    )
    .err()
    .unwrap();
    assert_eq!(e.key, "vehicle.params");
    assert!(toml::from_str::<PlantConfig>("speed_kmh = 60.0\nsensors = { yaw = {} }\n").is_err());
    // A parameter file given by path works from anywhere.
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/params/laden.toml");
    let p = Plant::new(&cfg(&format!("speed_kmh = 60.0\nparams = \"{path}\"\n")), 0).unwrap();
    assert_eq!(p.params().vehicle.mass_kg, 1600.0);
}

#[test]
fn period_change_is_followed() {
    // A 2 ms tick period integrates 2 ms per cycle.
    let mut p = Plant::new(&PlantConfig::at_speed(36.0), 0).unwrap();
    let mut o = None;
    for k in 0..=100 {
        o = Some(p.step(
            &Tick::step(k, 2_000_000),
            &drv(0.0, 36.0),
            &ActuatorCommand::default(),
        ));
    }
    let t = o.unwrap().truth;
    assert!((t.time_s - 0.2).abs() < 1e-12);
    assert!((t.x_m - 2.0).abs() < 1e-3, "10 m/s for 0.2 s: {}", t.x_m);
}

mod robustness {
    //! Arbitrary commands (finite or not, far outside any sane range) never panic: the plant
    //! either stays Ok or reports a status, and its outputs are always finite.
    use super::*;
    use proptest::prelude::*;

    fn any_f64() -> impl Strategy<Value = f64> {
        prop_oneof![
            -1e4..1e4f64,
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(-1e300)
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn arbitrary_commands_never_panic(td in any_f64(), vs in any_f64(), vw in any_f64(), v in any_f64(), conv in any::<bool>()) {
            let mut c = PlantConfig::at_speed(80.0);
            if conv { c.steering = SteeringKind::Conventional; }
            let mut p = Plant::new(&c, 0).unwrap();
            let d = DriverCommand { driver_torque_nm: td, speed_target_m_s: v, ..Default::default() };
            let a = ActuatorCommand { sw_motor_voltage_v: vs, fw_motor_voltage_v: vw, ..Default::default() };
            for k in 0..400 {
                let o = p.step(&Tick::step(k, T), &d, &a);
                prop_assert!(o.truth.vx_m_s.is_finite() && o.truth.yaw_rate_rad_s.is_finite() && o.truth.road_wheel_angle_rad.is_finite());
                prop_assert!(PlantStatus::try_from(o.truth.status).is_ok());
                if o.truth.status != 0 {
                    prop_assert!((o.truth.bad_state_index as usize) < STATE_NAMES.len());
                }
            }
        }
    }
}

#[test]
fn avx_and_baseline_lanes_give_the_same_outputs() {
    for steering in ["sbw", "conventional"] {
        let text = format!(
            "speed_kmh = 90.0\nsteering = \"{steering}\"\n[sensors.yaw_rate]\nnoise_sigma = 0.01\n"
        );
        let mut auto = Plant::new(&cfg(&text), 3).unwrap();
        let mut base = Plant::new(&cfg(&text), 3).unwrap();
        base.set_avx_allowed(false);
        assert!(!base.vehicle().uses_avx());
        if !auto.vehicle().uses_avx() {
            eprintln!("CPU without AVX2: both plants take the baseline path");
        }
        let mut turned = 0.0_f64;
        for k in 0..4000u64 {
            // Weaving into the non-linear tyre range, with braking and accelerating phases.
            let phase = (k as f64 * 2e-3).sin();
            let d = DriverCommand {
                driver_torque_nm: 4.0 * phase,
                speed_target_m_s: if (k / 1000) % 2 == 0 { 15.0 } else { 35.0 },
                ..Default::default()
            };
            let a = ActuatorCommand {
                sw_motor_voltage_v: -phase,
                fw_motor_voltage_v: 6.0 * phase,
                ..Default::default()
            };
            let tick = Tick::step(k, T);
            let (oa, ob) = (auto.step(&tick, &d, &a), base.step(&tick, &d, &a));
            // Debug prints the shortest round-trip form of every f64: equal strings, equal bits.
            assert_eq!(format!("{oa:?}"), format!("{ob:?}"), "{steering} cycle {k}");
            assert_eq!(oa.truth.status, 0, "{steering} cycle {k}");
            turned = turned.max(oa.truth.road_wheel_angle_rad.abs());
        }
        assert!(
            turned > 0.01,
            "{steering}: the wheels must steer ({turned} rad)"
        );
    }
}
