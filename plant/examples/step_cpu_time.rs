//! Runs 200 000 plant steps (a weaving manoeuvre at 100 km/h) so that the CPU time per step can
//! be measured on a loaded machine with `perf stat -e task-clock` (wall-clock benchmarks are
//! inflated when other processes share the cores): `cargo run --release -p plant --example
//! step_cpu_time -- sbw|conventional [baseline]` (`baseline`: the SSE2 lanes even where the
//! CPU has AVX2; same bits).

use bus_types::{ActuatorCommand, DriverCommand, Tick};
use plant::{Plant, PlantConfig};

fn main() {
    let steering = std::env::args().nth(1).unwrap_or_else(|| "sbw".into());
    let cfg: PlantConfig =
        toml::from_str(&format!("speed_kmh = 100.0\nsteering = \"{steering}\"\n")).unwrap();
    let mut plant = Plant::new(&cfg, 1).unwrap();
    plant.set_avx_allowed(std::env::args().nth(2).as_deref() != Some("baseline"));
    let act = ActuatorCommand {
        sw_motor_voltage_v: -0.5,
        fw_motor_voltage_v: 2.0,
        ..Default::default()
    };
    let n = 200_000u64;
    let start = std::time::Instant::now();
    let mut acc = 0.0;
    for k in 0..n {
        let sign = if (k / 2000).is_multiple_of(2) {
            1.0
        } else {
            -1.0
        };
        let d = DriverCommand {
            driver_torque_nm: 1.5 * sign,
            speed_target_m_s: 100.0 / 3.6,
            ..Default::default()
        };
        let a = ActuatorCommand {
            sw_motor_voltage_v: -0.5 * sign,
            fw_motor_voltage_v: 2.0 * sign,
            ..act
        };
        let out = plant.step(&Tick::step(k, 1_000_000), std::hint::black_box(&d), &a);
        assert_eq!(
            out.truth.status, 0,
            "the manoeuvre must stay valid (cycle {k})"
        );
        acc += out.truth.yaw_rate_rad_s;
    }
    let wall = start.elapsed().as_secs_f64();
    println!(
        "{steering}: {n} steps, wall {:.3} us/step, checksum {acc:.6} ({:016x})",
        wall / n as f64 * 1e6,
        acc.to_bits()
    );
}
