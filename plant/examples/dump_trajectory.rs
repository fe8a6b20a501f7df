//! Prints every output of a 5 s lane change (by-wire: open-loop front-motor voltage sine;
//! conventional: driver-torque sine; sensor noise on) at 100 km/h, one `Debug` line per cycle.
//! `Debug` prints each `f64` exactly (shortest round-trip form), so diffing two dumps shows any
//! change in the bits: used to check that an optimisation of the step leaves the results
//! unchanged. `cargo run --release -p plant --example dump_trajectory -- sbw|conventional`.

use bus_types::{ActuatorCommand, DriverCommand, Tick};
use plant::{Plant, PlantConfig};
use std::io::Write;

fn main() {
    let steering = std::env::args().nth(1).unwrap_or_else(|| "sbw".into());
    let cfg: PlantConfig = toml::from_str(&format!(
        "speed_kmh = 100.0\nsteering = \"{steering}\"\n\
         [sensors.yaw_rate]\nnoise_sigma = 0.001\n"
    ))
    .unwrap();
    let mut plant = Plant::new(&cfg, 7).unwrap();
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    for k in 0..5000u64 {
        let t = k as f64 * 1e-3;
        // One full sine period over the first 3 s (a lane change), then straight.
        let s = if t < 3.0 {
            (t / 3.0 * std::f64::consts::TAU).sin()
        } else {
            0.0
        };
        let drv = DriverCommand {
            driver_torque_nm: 3.0 * s,
            speed_target_m_s: 100.0 / 3.6,
            ..Default::default()
        };
        let act = ActuatorCommand {
            sw_motor_voltage_v: -0.5 * s,
            fw_motor_voltage_v: 6.0 * s,
            ..Default::default()
        };
        let o = plant.step(&Tick::step(k, 1_000_000), &drv, &act);
        writeln!(out, "{o:?}").unwrap();
    }
}
