//! Same configuration and seed => the same bits, for every kind; the seed only changes the noise,
//! and the noise has the requested statistics.

mod common;
use common::{all_kinds, run_loop, write_csv};
use driver::{Driver, DriverConfig, DriverKind};

fn bits(cfg: &DriverConfig, seed: u64) -> Vec<[u64; 3]> {
    let mut d = Driver::new(cfg, 25.0, seed).unwrap();
    let mut out = Vec::new();
    run_loop(&mut d, 4000, |c| {
        out.push([
            c.driver_torque_nm.to_bits(),
            c.steer_wheel_angle_target_rad.to_bits(),
            c.speed_target_m_s.to_bits(),
        ])
    });
    out
}

#[test]
fn every_kind_is_bit_for_bit_repeatable() {
    let dir = tempfile::tempdir().unwrap();
    let csv = write_csv(dir.path());
    for cfg in all_kinds(&csv) {
        let a = bits(&cfg, 42);
        assert_eq!(a, bits(&cfg, 42), "{:?}", cfg.kind);
        // The run is not trivially zero (each kind does something).
        assert!(
            a.iter().any(|b| f64::from_bits(b[0]) != 0.0),
            "{:?} never applied torque",
            cfg.kind
        );
        let noisy = cfg.torque_noise_sigma_nm.is_some();
        assert_eq!(
            a != bits(&cfg, 43),
            noisy,
            "{:?}: the seed must matter exactly when there is noise",
            cfg.kind
        );
    }
}

fn noise_samples(sigma: f64, cutoff: Option<f64>, n: usize) -> Vec<f64> {
    let cfg = DriverConfig {
        kind: Some(DriverKind::HandsOff),
        torque_noise_sigma_nm: Some(sigma),
        torque_noise_cutoff_hz: cutoff,
        ..Default::default()
    };
    let mut d = Driver::new(&cfg, 0.0, 9).unwrap();
    (0..n as u64)
        .map(|k| {
            d.step(&bus_types::Tick::step(k, 1_000_000), None)
                .driver_torque_nm
        })
        .collect()
}

fn mean_std_lag1(x: &[f64]) -> (f64, f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n;
    let cov1 = x.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum::<f64>() / (n - 1.0);
    (m, var.sqrt(), cov1 / var)
}

#[test]
fn white_torque_noise_has_the_requested_sigma_and_no_memory() {
    let (m, s, r1) = mean_std_lag1(&noise_samples(0.5, None, 200_000));
    assert!(m.abs() < 0.01, "mean {m}");
    assert!((s / 0.5 - 1.0).abs() < 0.02, "std {s}");
    assert!(r1.abs() < 0.01, "lag-1 correlation {r1}");
}

#[test]
fn filtered_torque_noise_keeps_sigma_and_has_the_first_order_correlation() {
    let cutoff = 2.0;
    let (m, s, r1) = mean_std_lag1(&noise_samples(0.5, Some(cutoff), 400_000));
    let a = (-std::f64::consts::TAU * cutoff * 1e-3).exp();
    assert!(m.abs() < 0.05, "mean {m}");
    assert!((s / 0.5 - 1.0).abs() < 0.1, "std {s}");
    assert!((r1 - a).abs() < 0.002, "lag-1 correlation {r1} vs {a}");
}
