//! One full 1 ms plant step (four tyres x four derivative evaluations, 8-DOF RK4, both steering
//! subsystems, sensors), plus its parts. Figures and history: `docs/model.md`, "Cost of a step".
//! The `_baseline` variants force the SSE2 lanes where the default step takes the AVX ones
//! (same bits; the default is what runs).

use bus_types::{ActuatorCommand, DriverCommand, Tick};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use plant::{Plant, PlantConfig};

fn bench(c: &mut Criterion) {
    for (steering, avx) in [("sbw", true), ("conventional", true), ("sbw", false)] {
        let cfg: PlantConfig =
            toml::from_str(&format!("speed_kmh = 100.0\nsteering = \"{steering}\"\n")).unwrap();
        let mut plant = Plant::new(&cfg, 1).unwrap();
        plant.set_avx_allowed(avx);
        let name = if avx {
            format!("plant_step_{steering}")
        } else {
            format!("plant_step_{steering}_baseline")
        };
        let drv = DriverCommand {
            driver_torque_nm: 1.5,
            speed_target_m_s: 100.0 / 3.6,
            ..Default::default()
        };
        let act = ActuatorCommand {
            sw_motor_voltage_v: -0.5,
            fw_motor_voltage_v: 2.0,
            ..Default::default()
        };
        let mut k = 0u64;
        // Into a turn first, so the tyres work off zero slip.
        for _ in 0..1000 {
            plant.step(&Tick::step(k, 1_000_000), &drv, &act);
            k += 1;
        }
        c.bench_function(&name, |b| {
            b.iter(|| {
                k += 1;
                // Stay in a bounded manoeuvre however many iterations criterion runs.
                let sign = if (k / 2000).is_multiple_of(2) {
                    1.0
                } else {
                    -1.0
                };
                let d = DriverCommand {
                    driver_torque_nm: 1.5 * sign,
                    ..drv
                };
                let a = ActuatorCommand {
                    sw_motor_voltage_v: -0.5 * sign,
                    fw_motor_voltage_v: 2.0 * sign,
                    ..act
                };
                let out = plant.step(
                    black_box(&Tick::step(k, 1_000_000)),
                    black_box(&d),
                    black_box(&a),
                );
                assert_eq!(out.truth.status, 0);
                out
            })
        });
    }
}

criterion_group!(benches, bench);

fn parts(c: &mut Criterion) {
    use plant::lanes::F4;
    use plant::params::Params;
    use plant::tyre::{Axle, Side, Tyre, TyreSet4};
    use plant::vehicle::Vehicle;
    let p = Params::load("unladen").unwrap();
    let t = Tyre::of_vehicle(&p, Axle::Front, Side::Left, 0.9).at_load(3443.0, 0.0);
    let mut k = 0.0;
    c.bench_function("part_tyre_fx_fy", |b| {
        b.iter(|| {
            k += 1e-6;
            t.fx_fy(black_box(0.01 + k), black_box(-0.03))
        })
    });
    // The four tyres at once, as the vehicle evaluates them (lanes FL, FR, RL, RR).
    let tyres = [
        Tyre::of_vehicle(&p, Axle::Front, Side::Left, 0.9),
        Tyre::of_vehicle(&p, Axle::Front, Side::Right, 0.9),
        Tyre::of_vehicle(&p, Axle::Rear, Side::Left, 0.9),
        Tyre::of_vehicle(&p, Axle::Rear, Side::Right, 0.9),
    ];
    let t4 = TyreSet4::new(&tyres, 0.0).at_load(F4::new([3443.0, 3300.0, 2933.0, 2800.0]));
    let mut k4 = 0.0;
    c.bench_function("part_tyres4_fx_fy", |b| {
        b.iter(|| {
            k4 += 1e-6;
            t4.fx_fy(
                black_box(F4::new([0.01 + k4, 0.012, 0.0, -0.003])),
                black_box(F4::new([-0.03, -0.031, -0.02, -0.021])),
            )
        })
    });
    for avx in [true, false] {
        let mut v = Vehicle::new(&p, 0.9, 27.0);
        v.set_avx_allowed(avx);
        let mut d = 0.0;
        let name = if avx {
            "part_vehicle_step"
        } else {
            "part_vehicle_step_baseline"
        };
        c.bench_function(name, |b| {
            b.iter(|| {
                d = if d > 0.02 { 0.0 } else { d + 1e-5 };
                v.step(1e-3, black_box(d), black_box(d + 1e-5), black_box(60.0));
            })
        });
    }
}

criterion_group!(components, parts);
criterion_main!(benches, components);
