//! Cost of one `Driver::step` for the cheapest (torque table) and the most expensive kinds
//! (angle profile through the arm, pure-pursuit path following with filtered noise).

use bus_types::{PlantTruth, Tick};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use driver::{Driver, DriverConfig, DriverKind, PathKind, Quantity};

fn bench(c: &mut Criterion) {
    let cases = [
        (
            "table_torque",
            DriverConfig {
                kind: Some(DriverKind::Table),
                quantity: Some(Quantity::Torque),
                points: Some(
                    (0..1000)
                        .map(|i| [i as f64 * 0.01, (i as f64 * 0.1).sin()])
                        .collect(),
                ),
                ..Default::default()
            },
        ),
        (
            "sine_with_dwell_arm",
            DriverConfig {
                kind: Some(DriverKind::SineWithDwell),
                amplitude_deg: Some(100.0),
                ..Default::default()
            },
        ),
        (
            "path_follow_dlc_noise",
            DriverConfig {
                kind: Some(DriverKind::PathFollow),
                path: Some(PathKind::DoubleLaneChange),
                torque_noise_sigma_nm: Some(0.1),
                torque_noise_cutoff_hz: Some(2.0),
                ..Default::default()
            },
        ),
    ];
    for (name, cfg) in cases {
        let mut d = Driver::new(&cfg, 22.0, 1).unwrap();
        let mut k = 0u64;
        let truth = PlantTruth {
            x_m: 30.0,
            y_m: 0.3,
            psi_rad: 0.02,
            vx_m_s: 22.0,
            steer_wheel_angle_rad: 0.1,
            ..Default::default()
        };
        c.bench_function(name, |b| {
            b.iter(|| {
                k = (k + 1) % 10_000; // stay within 10 s of simulated time
                black_box(d.step(&Tick::step(k, 1_000_000), Some(black_box(&truth))))
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
