//! `Ecu::step` never allocates: a counting global allocator (thread-local counter, so the test
//! harness's other threads do not count) around 3000 steps through every state of the machine.

mod common;

use bus_types::{faults::SensorChannel, ParticipantId, SensorSample, Tick};
use common::*;
use ecu::{Ecu, EcuConfig};

#[global_allocator]
static GLOBAL: support::alloc_count::CountingAllocator = support::alloc_count::CountingAllocator;

fn allocations() -> u64 {
    support::alloc_count::allocations()
}

#[test]
fn ecu_step_does_not_allocate_in_any_state() {
    // The counter sees allocations on this thread (else the test below could not fail).
    let before = allocations();
    let probe = std::hint::black_box(vec![1u8; 16]);
    assert!(allocations() > before && probe.len() == 16);
    for mode in ["sbw-afs", "sbw", "conventional", "open-loop"] {
        let cfg = EcuConfig {
            mode: mode.into(),
            ..Default::default()
        };
        let mut ecu = Ecu::new(&cfg).unwrap();
        let mut car = MiniCar::new(UNLADEN, 27.8, 5.0);
        let mut total = 0;
        for k in 0..3000u64 {
            let mut s: Option<SensorSample> = Some(sealed(car.frame(), k));
            // Faults that walk the state machine: yaw loss, SW-angle loss, RW loss, frame loss.
            let drop = match k {
                500..=600 => SensorChannel::YawRate.bit(),
                900..=1000 => SensorChannel::SteerWheelAngle.bit(),
                1300..=1400 => SensorChannel::RoadWheelAngle.bit(),
                _ => 0,
            };
            if let Some(x) = s.as_mut() {
                if drop != 0 {
                    x.payload.valid_mask &= !drop;
                    x.seal(ParticipantId::Plant, k, k, 0);
                }
                if (1700..1800).contains(&k) {
                    x.payload.speed_m_s = f64::NAN; // non-finite data, after sealing
                }
            }
            if (2000..2100).contains(&k) {
                s = None;
            }
            let tick = Tick::step(k, 1_000_000);
            let before = allocations();
            let cmd = ecu.step(&tick, s.as_ref());
            total += allocations() - before;
            car.step(cmd.sw_motor_voltage_v, cmd.fw_motor_voltage_v, 0.3);
        }
        assert_eq!(total, 0, "mode {mode}: {total} allocations in Ecu::step");
    }
}
