//! `Plant::step` must not allocate (hot loop of a real-time process): a counting global allocator
//! with a thread-local counter (so the harness's other threads do not count) watches full steps
//! in both steering modes, with sensor noise, sensor and actuator faults, a period change and
//! the frozen path after a non-finite state.

use bus_types::faults::{Actuator, FaultKind, SensorChannel};
use bus_types::{ActuatorCommand, DriverCommand, FaultSlot, Tick};
use plant::{Plant, PlantConfig};

#[global_allocator]
static GLOBAL: support::alloc_count::CountingAllocator = support::alloc_count::CountingAllocator;

fn allocations() -> u64 {
    support::alloc_count::allocations()
}

fn faulted_tick(k: u64, period_ns: u64) -> Tick {
    let mut t = Tick::step(k, period_ns);
    let slots = [
        (FaultKind::SensorNoise, SensorChannel::YawRate.code(), 0.01),
        (
            FaultKind::SensorStuck,
            SensorChannel::SteerWheelAngle.code(),
            0.0,
        ),
        (FaultKind::SensorDropout, SensorChannel::Speed.code(), 0.0),
        (FaultKind::TorqueLimit, Actuator::SwMotor.code(), 0.1),
        (FaultKind::MotorOpenCircuit, Actuator::FwMotor.code(), 0.0),
    ];
    for (i, (kind, target, p0)) in slots.iter().enumerate() {
        t.faults[i] = FaultSlot {
            kind: kind.code(),
            target: *target,
            param0: *p0,
            start_cycle: 10,
            seed: 3,
            ..Default::default()
        };
    }
    t.active_faults = slots.len() as u32;
    t
}

#[test]
fn step_allocates_nothing() {
    let text =
        "speed_kmh = 100.0\n[sensors.lateral_accel]\nnoise_sigma = 0.05\nquantisation = 0.01\n";
    for steering in ["sbw", "conventional"] {
        let cfg: PlantConfig =
            toml::from_str(&format!("steering = \"{steering}\"\n{text}")).unwrap();
        let mut plant = Plant::new(&cfg, 1).unwrap();
        let drv = DriverCommand {
            driver_torque_nm: 2.0,
            speed_target_m_s: 27.0,
            ..Default::default()
        };
        let act = ActuatorCommand {
            sw_motor_voltage_v: 1.0,
            fw_motor_voltage_v: 5.0,
            ..Default::default()
        };
        let before = allocations();
        for k in 0..500 {
            let t = if k % 2 == 0 {
                Tick::step(k, 1_000_000)
            } else {
                faulted_tick(k, 1_000_000)
            };
            std::hint::black_box(plant.step(&t, &drv, &act));
        }
        // Period change (re-discretisation) and the frozen path.
        std::hint::black_box(plant.step(&Tick::step(500, 500_000), &drv, &act));
        let nan = DriverCommand {
            driver_torque_nm: f64::NAN,
            ..drv
        };
        std::hint::black_box(plant.step(&Tick::step(501, 500_000), &nan, &act));
        std::hint::black_box(plant.step(&Tick::step(502, 500_000), &drv, &act));
        assert_eq!(allocations() - before, 0, "{steering}: step allocated");
    }
    // The counter works.
    let before = allocations();
    std::hint::black_box(vec![1u8; 16]);
    assert!(allocations() > before);
}

/// Fault slots that move the redundant plant through its winding connections: B's winding
/// open from cycle 100, A's inverter stuck from 200, B's watchdog dead, a channel-B sensor fault.
fn redundant_tick(k: u64, period_ns: u64) -> Tick {
    let mut t = Tick::step(k, period_ns);
    let fw = Actuator::FwMotor.code();
    let mut slots = vec![(
        FaultKind::SensorStuck,
        SensorChannel::YawRate.code(),
        1,
        0.0,
    )];
    if k >= 100 {
        slots.push((FaultKind::WindingOpen, fw, 1, 0.0));
    }
    if k >= 200 {
        slots.push((FaultKind::WindingStuck, fw, 0, 3.0));
        slots.push((FaultKind::WatchdogDead, fw, 1, 0.0));
    }
    for (i, (kind, target, channel, p0)) in slots.iter().enumerate() {
        t.faults[i] = FaultSlot {
            kind: kind.code(),
            target: *target,
            channel: *channel,
            param0: *p0,
            ..Default::default()
        };
    }
    t.active_faults = slots.len() as u32;
    t
}

#[test]
fn step_redundant_allocates_nothing() {
    use bus_types::{channel_status, ChannelRole};
    use plant::WindingInput;
    let text = "speed_kmh = 80.0\n[sensors.yaw_rate]\nnoise_sigma = 0.01\n[redundancy]\n";
    let mut plant = Plant::new(&toml::from_str(text).unwrap(), 1).unwrap();
    let drv = DriverCommand {
        driver_torque_nm: 1.0,
        speed_target_m_s: 22.0,
        ..Default::default()
    };
    let cmd = |role: ChannelRole, flags: u32| ActuatorCommand {
        sw_motor_voltage_v: 0.5,
        fw_motor_voltage_v: 4.0,
        channel_status: role.code() | flags,
        ..Default::default()
    };
    // Ticks built beforehand: the fault table above uses a Vec.
    let ticks: Vec<Tick> = (0..400).map(|k| redundant_tick(k, 1_000_000)).collect();
    let a_test = cmd(ChannelRole::Master, channel_status::TEST_SWITCH);
    let a = cmd(ChannelRole::Master, 0);
    let b = cmd(ChannelRole::Follower, 0);
    let b_open = cmd(ChannelRole::Sole, channel_status::OPEN_PARTNER);
    let before = allocations();
    for (k, t) in ticks.iter().enumerate() {
        let ca = if k % 50 == 0 { &a_test } else { &a };
        let cb = if k >= 300 { &b_open } else { &b };
        let w = [
            WindingInput {
                command: ca,
                fresh: true,
            },
            WindingInput {
                command: cb,
                fresh: k < 250,
            },
        ];
        std::hint::black_box(plant.step_redundant(t, &drv, w));
    }
    let w = [
        WindingInput {
            command: &a,
            fresh: true,
        },
        WindingInput {
            command: &b,
            fresh: true,
        },
    ];
    std::hint::black_box(plant.step_redundant(&Tick::step(400, 500_000), &drv, w));
    let nan = DriverCommand {
        driver_torque_nm: f64::NAN,
        ..drv
    };
    std::hint::black_box(plant.step_redundant(&Tick::step(401, 500_000), &nan, w));
    std::hint::black_box(plant.step_redundant(&Tick::step(402, 500_000), &drv, w));
    assert_eq!(allocations() - before, 0, "step_redundant allocated");
}
