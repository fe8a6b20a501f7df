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

#[test]
fn ecu_channel_pair_does_not_allocate() {
    use bus_types::{CrossLinkSample, Sample};
    use ecu::{ChannelId, EcuChannel, PartnerInput};
    let cfg = EcuConfig::default();
    let mut a = EcuChannel::new(&cfg, ChannelId::A).unwrap();
    let mut b = EcuChannel::new(&cfg, ChannelId::B).unwrap();
    let mut car = MiniCar::new(UNLADEN, 27.8, 5.0);
    let (mut la, mut lb): (Option<CrossLinkSample>, Option<CrossLinkSample>) = (None, None);
    let mut total = 0;
    for k in 0..3000u64 {
        let tick = Tick::step(k, 1_000_000);
        let mut fa = car.frame();
        fa.actuator_status = bus_types::actuator_status::WINDING_CONNECTED;
        let mut fb = fa;
        // a stuck SW angle on A from 500 and a yaw bias on B from 1000: cross-check,
        // attribution and substitution paths; A killed from 2500: B's takeover
        if k >= 500 {
            fa.steer_wheel_angle_rad = 0.0;
        }
        if k >= 1000 {
            fb.yaw_rate_rad_s += 0.05;
        }
        let (sa, sb) = (sealed(fa, k), sealed(fb, k));
        let a_alive = k < 2500;
        let before = allocations();
        if a_alive {
            a.compute(
                &tick,
                Some(&sa),
                PartnerInput {
                    sample: lb.as_ref(),
                    arrivals: 1,
                },
            );
        }
        b.compute(
            &tick,
            Some(&sb),
            PartnerInput {
                sample: la.as_ref(),
                arrivals: 0,
            },
        );
        let (ca, xa) = a.finish(PartnerInput::default());
        total += allocations() - before;
        let mut sxa = Sample::new(xa);
        sxa.seal(ParticipantId::Ecu, k, k, 0);
        let now = if a_alive { Some(sxa) } else { None };
        let before = allocations();
        let (cb, xb) = b.finish(PartnerInput {
            sample: now.as_ref(),
            arrivals: 1,
        });
        total += allocations() - before;
        let mut sxb = Sample::new(xb);
        sxb.seal(ParticipantId::Ecu, k, k, 0);
        la = now;
        lb = Some(sxb);
        let v = if a_alive {
            ca.fw_motor_voltage_v
        } else {
            cb.fw_motor_voltage_v
        };
        car.step(ca.sw_motor_voltage_v, v, 0.3);
    }
    assert_eq!(
        b.role(),
        bus_types::ChannelRole::Sole,
        "the paths were not walked"
    );
    assert_eq!(total, 0, "{total} allocations in EcuChannel");
}
