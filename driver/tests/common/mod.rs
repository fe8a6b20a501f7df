//! One configuration of every driver kind, shared by the determinism and allocation tests
//! (a module, not a test target).
#![allow(dead_code)]

use bus_types::{DriverCommand, PlantTruth, Tick};
use driver::{Driver, DriverConfig, DriverKind, LaneChangeShape, PathKind, Quantity};

/// Every kind, with noise on some of them; the CSV kind reads `csv_file`.
pub fn all_kinds(csv_file: &std::path::Path) -> Vec<DriverConfig> {
    let base = DriverConfig::default();
    vec![
        DriverConfig {
            kind: Some(DriverKind::HandsOff),
            torque_noise_sigma_nm: Some(0.2),
            ..base.clone()
        },
        DriverConfig {
            kind: Some(DriverKind::TorqueStep),
            amplitude_nm: Some(2.0),
            hold_s: Some(1.0),
            ..base.clone()
        },
        DriverConfig {
            kind: Some(DriverKind::TorqueRamp),
            rate_nm_s: Some(1.0),
            amplitude_nm: Some(3.0),
            ..base.clone()
        },
        DriverConfig {
            kind: Some(DriverKind::TorqueSine),
            amplitude_nm: Some(1.0),
            frequency_hz: Some(0.5),
            ..base.clone()
        },
        DriverConfig {
            kind: Some(DriverKind::TorqueLaneChange),
            amplitude_nm: Some(2.0),
            period_s: Some(2.0),
            shape: Some(LaneChangeShape::PulsePair),
            torque_noise_sigma_nm: Some(0.1),
            torque_noise_cutoff_hz: Some(3.0),
            ..base.clone()
        },
        DriverConfig {
            kind: Some(DriverKind::AngleStep),
            amplitude_deg: Some(125.0),
            hold_s: Some(1.0),
            ..base.clone()
        },
        DriverConfig {
            kind: Some(DriverKind::AngleRamp),
            rate_deg_s: Some(13.5),
            ..base.clone()
        },
        DriverConfig {
            kind: Some(DriverKind::AngleSine),
            amplitude_deg: Some(20.0),
            frequency_hz: Some(0.2),
            ..base.clone()
        },
        DriverConfig {
            kind: Some(DriverKind::SineWithDwell),
            amplitude_deg: Some(90.0),
            torque_noise_sigma_nm: Some(0.3),
            ..base.clone()
        },
        DriverConfig {
            kind: Some(DriverKind::Table),
            quantity: Some(Quantity::Angle),
            points: Some(vec![[0.0, 0.0], [1.0, 30.0], [2.0, -30.0], [3.0, 0.0]]),
            ..base.clone()
        },
        DriverConfig {
            kind: Some(DriverKind::Csv),
            quantity: Some(Quantity::Torque),
            file: Some(csv_file.to_path_buf()),
            ..base.clone()
        },
        DriverConfig {
            kind: Some(DriverKind::PathFollow),
            path: Some(PathKind::SingleLaneChange),
            ..base.clone()
        },
        DriverConfig {
            kind: Some(DriverKind::PathFollow),
            path: Some(PathKind::DoubleLaneChange),
            torque_noise_sigma_nm: Some(0.1),
            ..base
        },
    ]
}

pub fn write_csv(dir: &std::path::Path) -> std::path::PathBuf {
    let f = dir.join("torque.csv");
    std::fs::write(&f, "t,torque\n0,0\n0.5,1\n1.5,-1\n2,0\n").unwrap();
    f
}

/// A crude closed loop (steering-wheel inertia + point-mass heading) so angle and path drivers
/// see a moving plant; runs `cycles` and calls `each` with every command.
pub fn run_loop(d: &mut Driver, cycles: u64, mut each: impl FnMut(&DriverCommand)) {
    let (mut sw, mut rate, mut x, mut y, mut psi) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let v = 25.0;
    let mut prev: Option<PlantTruth> = None;
    let mut torque = 0.0;
    for k in 0..cycles {
        if k > 0 {
            rate += 1e-3 * (torque - 0.3 * rate - 3.0 * sw) / 0.042;
            sw += 1e-3 * rate;
            psi += 1e-3 * v * (sw / 17.4).tan() / 2.662;
            x += 1e-3 * v * psi.cos();
            y += 1e-3 * v * psi.sin();
        }
        let truth = PlantTruth {
            x_m: x,
            y_m: y,
            psi_rad: psi,
            vx_m_s: v,
            steer_wheel_angle_rad: sw,
            steer_wheel_rate_rad_s: rate,
            ..Default::default()
        };
        let c = d.step(&Tick::step(k, 1_000_000), prev.as_ref());
        each(&c);
        torque = c.driver_torque_nm;
        prev = Some(truth);
    }
}
