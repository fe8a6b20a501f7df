//! The in-process cost of one 1 ms plant step, for the comparison with one FMU step through
//! FMPy (tests/python/bench_fmu.py; docs/fmu.md, "Performance"): `Plant::step` itself, and the
//! FMU's instance step (`Instance::do_step`, the same work without the C boundary), with the
//! inputs bench_fmu.py sets. Run with `cargo run --release -p sbw-plant-fmu --example
//! step_cost [STEPS REPEATS]`; prints the median and range over the repeats of the mean time
//! per step in microseconds.

use bus_types::{ActuatorCommand, DriverCommand, Tick};
use plant::{Plant, PlantConfig};
use sbw_plant_fmu::{Instance, ParamSpace, VehicleDefaults, STEP_SIZE_S};
use std::hint::black_box;
use std::time::Instant;

fn summary(name: &str, mut v: Vec<f64>) {
    v.sort_by(f64::total_cmp);
    println!(
        "{name:28} {:8.2} [{:.2}, {:.2}]",
        v[v.len() / 2],
        v[0],
        v[v.len() - 1]
    );
}

fn main() {
    let mut args = std::env::args().skip(1);
    let steps: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(5000);
    let repeats: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(7);
    let speed_kmh = 100.0;

    let mut plant = Plant::new(&PlantConfig::at_speed(speed_kmh), 0).expect("unladen plant");
    let mut k = 0u64;
    plant.step(
        &Tick::step(k, 1_000_000),
        &DriverCommand::default(),
        &ActuatorCommand::default(),
    );
    let mut direct = Vec::new();
    for r in 0..repeats {
        // Torque to one side, then the other: a bounded manoeuvre however long it runs.
        let sign = if r % 2 == 0 { 1.0 } else { -1.0 };
        let drv = DriverCommand {
            driver_torque_nm: 0.5 * sign,
            speed_target_m_s: speed_kmh / 3.6,
            ..Default::default()
        };
        let act = ActuatorCommand::default();
        let t0 = Instant::now();
        for _ in 0..steps {
            k += 1;
            let out = plant.step(black_box(&Tick::step(k, 1_000_000)), &drv, &act);
            black_box(out.truth.yaw_rate_rad_s);
        }
        direct.push(t0.elapsed().as_secs_f64() * 1e6 / steps as f64);
    }

    let v = VehicleDefaults { speed_kmh, mu: 0.9 };
    let space =
        ParamSpace::new(plant::params::UNLADEN_TOML, "unladen", &v.to_toml()).expect("parameters");
    let mut fmu = Instance::new(space);
    fmu.enter_initialization().expect("init");
    fmu.exit_initialization().expect("init");
    let mut n = 0u64;
    let mut instance = Vec::new();
    for r in 0..repeats {
        let sign = if r % 2 == 0 { 1.0 } else { -1.0 };
        fmu.set_real(0, 0.5 * sign).expect("driver_torque");
        let t0 = Instant::now();
        for _ in 0..steps {
            fmu.do_step(n as f64 * STEP_SIZE_S, STEP_SIZE_S)
                .expect("step");
            n += 1;
        }
        instance.push(t0.elapsed().as_secs_f64() * 1e6 / steps as f64);
    }
    println!("{steps} steps x {repeats} repeats; mean us per step: median [min, max]");
    summary("Plant::step (in process)", direct);
    summary("Instance::do_step", instance);
}
