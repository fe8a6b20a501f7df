//! Cost of one `Ecu::step` in sbw-afs mode on a lane-change-like input (seeded, sealed frames).
use bus_types::{faults::SensorChannel, ParticipantId, Sample, SensorFrame, SensorSample, Tick};
use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion};
use ecu::{Ecu, EcuConfig};
use std::cell::Cell;

fn frames(n: usize) -> Vec<SensorSample> {
    (0..n)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let w = std::f64::consts::PI;
            let sw = 0.4 * (w * t).sin();
            let mut s = Sample::new(SensorFrame {
                steer_wheel_angle_rad: sw,
                steer_wheel_rate_rad_s: 0.4 * w * (w * t).cos(),
                column_torque_nm: 1.5 * (w * t).sin(),
                road_wheel_angle_rad: sw / 17.4,
                road_wheel_rate_rad_s: 0.4 * w * (w * t).cos() / 17.4,
                yaw_rate_rad_s: 0.2 * (w * t - 0.2).sin(),
                lateral_accel_m_s2: 5.0 * (w * t - 0.2).sin(),
                speed_m_s: 27.78,
                aligning_torque_nm: 80.0 * (w * t - 0.1).sin(),
                valid_mask: SensorChannel::ALL_VALID,
                ..Default::default()
            });
            s.seal(ParticipantId::Plant, k as u64, k as u64, 0);
            s
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let n = 4096;
    let input = frames(n);
    let mut ecu = Ecu::new(&EcuConfig::default()).unwrap();
    let k = Cell::new(0u64);
    c.bench_function("ecu_step_sbw_afs", |b| {
        b.iter_batched(
            || {
                // Sealing is the producer's work, outside the measurement; cycle numbers keep
                // increasing so the monitor always sees fresh, in-order samples.
                let cyc = k.get();
                k.set(cyc + 1);
                let mut s = input[(cyc % n as u64) as usize];
                s.seal(ParticipantId::Plant, cyc, cyc, 0);
                (Tick::step(cyc, 1_000_000), s)
            },
            |(tick, s)| black_box(ecu.step(&tick, Some(black_box(&s)))),
            BatchSize::SmallInput,
        )
    });
}

/// The E2E part alone: CRC-32/AUTOSAR over the stamp and the 96-byte frame (bus-types).
fn bench_crc(c: &mut Criterion) {
    let mut s = frames(1)[0];
    s.seal(ParticipantId::Plant, 7, 7, 0);
    c.bench_function("sensor_sample_checksum", |b| {
        b.iter(|| black_box(&s).checksum_ok())
    });
}

criterion_group!(benches, bench, bench_crc, bench_channel);
criterion_main!(benches);

/// One redundant channel step (B as Follower: both phases, the cross-check included) on the
/// same input; the partner's cross-links are pre-sealed outside the measurement.
fn bench_channel(c: &mut Criterion) {
    use bus_types::{CrossLink, CrossLinkSample};
    use ecu::{ChannelId, EcuChannel, PartnerInput};
    let n = 4096;
    let input = frames(n);
    let link = |k: u64, f: &SensorFrame| {
        let mut s: CrossLinkSample = Sample::new(CrossLink {
            steer_wheel_angle_rad: f.steer_wheel_angle_rad,
            steer_wheel_rate_rad_s: f.steer_wheel_rate_rad_s,
            column_torque_nm: f.column_torque_nm,
            road_wheel_angle_rad: f.road_wheel_angle_rad,
            road_wheel_rate_rad_s: f.road_wheel_rate_rad_s,
            yaw_rate_rad_s: f.yaw_rate_rad_s,
            lateral_accel_m_s2: f.lateral_accel_m_s2,
            speed_m_s: f.speed_m_s,
            valid_mask: 0xff,
            role: bus_types::ChannelRole::Master.code(),
            ..Default::default()
        });
        s.seal(ParticipantId::Ecu, k, k, 0);
        s
    };
    let mut ch = EcuChannel::new(&EcuConfig::default(), ChannelId::B).unwrap();
    let k = Cell::new(0u64);
    c.bench_function("ecu_channel_step_follower", |b| {
        b.iter_batched(
            || {
                let cyc = k.get();
                k.set(cyc + 1);
                let i = (cyc % n as u64) as usize;
                let mut s = input[i];
                s.payload.actuator_status = bus_types::actuator_status::WINDING_CONNECTED;
                s.seal(ParticipantId::Plant, cyc, cyc, 0);
                let prev = link(cyc.saturating_sub(1), &input[i.saturating_sub(1)].payload);
                let now = link(cyc, &input[i].payload);
                (Tick::step(cyc, 1_000_000), s, prev, now)
            },
            |(tick, s, prev, now)| {
                let p = PartnerInput {
                    sample: (tick.cycle > 0).then_some(&prev),
                    arrivals: 0,
                };
                ch.compute(&tick, Some(black_box(&s)), p);
                black_box(ch.finish(PartnerInput {
                    sample: Some(&now),
                    arrivals: 1,
                }))
            },
            BatchSize::SmallInput,
        )
    });
}
