//! Steering subsystems against the paper's Table 3 and docs/physics.md section 5 (independent
//! references: the published coefficients and eigenvalues, an independent simulation of the
//! published transfer function, and the exactness of the ZOH discretisation).

use bus_types::{ActuatorCommand, DriverCommand, Tick};
use nalgebra::{Complex, SMatrix};
use plant::params::Params;
use plant::{front_wheel, steering_wheel, Plant, PlantConfig};

/// Characteristic polynomial coefficients [1, c1, .., cn] of `a` (Faddeev-LeVerrier).
fn charpoly<const N: usize>(a: &SMatrix<f64, N, N>) -> Vec<f64> {
    let mut c = vec![1.0];
    let mut m = SMatrix::<f64, N, N>::zeros();
    let id = SMatrix::<f64, N, N>::identity();
    for k in 1..=N {
        m = a * m + id * c[k - 1];
        let ck = -(a * m).trace() / k as f64;
        c.push(ck);
    }
    c
}

/// Numerator of `c (sI - A)^-1 b` (D = 0): charpoly(A - b c) - charpoly(A).
fn numerator<const N: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SMatrix<f64, N, 1>,
    c: &SMatrix<f64, 1, N>,
) -> Vec<f64> {
    let p0 = charpoly(a);
    let p1 = charpoly(&(a - b * c));
    p1.iter().zip(&p0).map(|(x, y)| x - y).collect()
}

fn sig4(x: f64, reference: f64) -> bool {
    // Equal to 4 significant digits of the reference.
    (x - reference).abs() <= 0.5e-3 * reference.abs().max(1e-300) + 1e-12
}

#[test]
fn table3_coefficients_from_the_implemented_matrices() {
    let p = Params::load("unladen").unwrap();
    let (a, b, c) = steering_wheel::matrices(&p.steering_wheel);
    let den = charpoly(&a);
    for (got, want) in den[1..].iter().zip([6.391e2, 1.0864e5, 5.3816e7, 3.6648e8]) {
        assert!(sig4(*got, want), "den {got} vs Table 3 {want}");
    }
    // Table 3 "n" belongs to delta_s/T_d (docs/physics.md S2: labels swapped).
    let n_td = numerator(&a, &b.fixed_view::<4, 1>(0, 1).into_owned(), &c);
    for (got, want) in n_td[1..].iter().zip([25.0, 1.5837e4, 2.5259e6, 1.2671e9]) {
        assert!(sig4(*got, want), "n {got} vs Table 3 {want}");
    }
    // Table 3 "m" belongs to delta_s/v_s; m1..m3 are round-off in the paper, exactly 0 here.
    let m_vs = numerator(&a, &b.fixed_view::<4, 1>(0, 0).into_owned(), &c);
    for got in &m_vs[1..4] {
        assert!(got.abs() < 1e-6 * 6.9063e8, "m1..m3 should vanish: {got}");
    }
    assert!(sig4(m_vs[4], -6.9063e8), "m4 {}", m_vs[4]);
    let (dc_v, dc_t) = steering_wheel::dc_gains(&p.steering_wheel);
    assert!(
        sig4(dc_t, 3.4576) && sig4(dc_v, -1.8845),
        "DC gains {dc_t} {dc_v}"
    );
}

fn sorted_eigs<const N: usize>(a: &SMatrix<f64, N, N>) -> Vec<Complex<f64>> {
    let d = nalgebra::DMatrix::from_iterator(N, N, a.iter().copied());
    let mut e: Vec<_> = d.complex_eigenvalues().iter().copied().collect();
    e.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
    e
}

fn assert_eigs(got: &[Complex<f64>], want: &[(f64, f64)], rel: f64) {
    assert_eq!(got.len(), want.len());
    let mut want: Vec<_> = want.iter().map(|&(r, i)| Complex::new(r, i)).collect();
    want.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
    for (g, w) in got.iter().zip(&want) {
        assert!((g - w).norm() <= rel * w.norm(), "eigenvalue {g} vs {w}");
    }
}

#[test]
fn steering_wheel_eigenvalues_match_physics_5_1() {
    let p = Params::load("unladen").unwrap();
    let (a, _, _) = steering_wheel::matrices(&p.steering_wheel);
    assert_eigs(
        &sorted_eigs(&a),
        &[
            (-604.914, 0.0),
            (-13.6432, 295.954),
            (-13.6432, -295.954),
            (-6.90211, 0.0),
        ],
        0.5e-4,
    );
}

#[test]
fn front_wheel_eigenvalues_match_physics_5_2_both_variants() {
    let mut p = Params::load("unladen").unwrap();
    let (a, _, _) = front_wheel::matrices(&p.front_wheel);
    // G_r = 0.128 m, eq 41 corrected (the bundled choice); docs/physics.md 5.2 gives 3 significant
    // digits.
    assert_eigs(
        &sorted_eigs(&a),
        &[
            (-22.2, 2902.0),
            (-22.2, -2902.0),
            (-191.0, 864.0),
            (-191.0, -864.0),
            (-20.7, 79.6),
            (-20.7, -79.6),
        ],
        2e-3,
    );
    // As printed: G_r = 1, eq 41 as printed.
    p.front_wheel.steering_arm_m = 1.0;
    p.front_wheel.eq41_corrected = false;
    let (a, _, _) = front_wheel::matrices(&p.front_wheel);
    assert_eigs(
        &sorted_eigs(&a),
        &[
            (-22.29, 2833.0),
            (-22.29, -2833.0),
            (-202.2, 836.6),
            (-202.2, -836.6),
            (-9.682, 83.39),
            (-9.682, -83.39),
        ],
        5e-4,
    );
    assert!(
        (front_wheel::motor_to_wheel_ratio(&Params::load("unladen").unwrap().front_wheel) - 17.375)
            .abs()
            < 0.01
    );
}

/// Runs the by-wire plant open loop (both motors at 0 V) with a driver-torque step of `td` from
/// t = 0, at `period_ns`, for `seconds`; returns (t, SW rate, road-wheel angle) per cycle.
fn open_loop(td: f64, fw_voltage: f64, period_ns: u64, seconds: f64) -> Vec<(f64, f64, f64)> {
    let cfg = PlantConfig::at_speed(30.0);
    let mut plant = Plant::new(&cfg, 0).unwrap();
    let drv = DriverCommand {
        driver_torque_nm: td,
        speed_target_m_s: 30.0 / 3.6,
        ..Default::default()
    };
    let act = ActuatorCommand {
        fw_motor_voltage_v: fw_voltage,
        ..Default::default()
    };
    let n = (seconds / (period_ns as f64 * 1e-9)).round() as u64;
    (0..=n)
        .map(|k| {
            let o = plant.step(&Tick::step(k, period_ns), &drv, &act);
            assert_eq!(o.truth.status, 0);
            (
                o.truth.time_s,
                o.truth.steer_wheel_rate_rad_s,
                o.truth.road_wheel_angle_rad,
            )
        })
        .collect()
}

/// Independent reference: Table 3's delta_s/T_d (n over d) in controllable canonical form,
/// integrated with RK4 at 1 us, sampled every 1 ms.
fn table3_step_response(td: f64, seconds: f64) -> Vec<f64> {
    let d = [6.391e2, 1.0864e5, 5.3816e7, 3.6648e8];
    let n = [25.0, 1.5837e4, 2.5259e6, 1.2671e9];
    let f = |z: &[f64; 4]| -> [f64; 4] {
        [
            z[1],
            z[2],
            z[3],
            td - d[3] * z[0] - d[2] * z[1] - d[1] * z[2] - d[0] * z[3],
        ]
    };
    let out = |z: &[f64; 4]| n[3] * z[0] + n[2] * z[1] + n[1] * z[2] + n[0] * z[3];
    let h = 1e-6;
    let mut z = [0.0; 4];
    let mut y = vec![out(&z)];
    let steps = (seconds * 1000.0).round() as usize;
    for _ in 0..steps {
        for _ in 0..1000 {
            let add = |a: &[f64; 4], k: &[f64; 4], s: f64| {
                [
                    a[0] + s * k[0],
                    a[1] + s * k[1],
                    a[2] + s * k[2],
                    a[3] + s * k[3],
                ]
            };
            let k1 = f(&z);
            let k2 = f(&add(&z, &k1, h / 2.0));
            let k3 = f(&add(&z, &k2, h / 2.0));
            let k4 = f(&add(&z, &k3, h));
            for i in 0..4 {
                z[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        y.push(out(&z));
    }
    y
}

#[test]
fn open_loop_steering_wheel_rate_follows_table3() {
    let td = 1.0;
    let run = open_loop(td, 0.0, 1_000_000, 1.5);
    let reference = table3_step_response(td, 1.5);
    let mut worst = 0.0_f64;
    for ((_, rate, _), r) in run.iter().zip(&reference) {
        worst = worst.max((rate - r).abs());
    }
    eprintln!("open loop: max |rate - Table 3 TF| = {worst:.3e} rad/s");
    // Table 3 has 5 significant digits: agreement to 0.1 % of the DC gain.
    assert!(worst < 1e-3 * 3.4576, "max deviation {worst} rad/s");
    let final_rate = run.last().unwrap().1;
    assert!(
        (final_rate / td - 3.4576).abs() < 5e-4 * 3.4576,
        "DC gain {final_rate}"
    );
    // Lightly damped 47 Hz mode: the rate overshoots early (the reference shows it too).
    let peak = run.iter().take(100).map(|r| r.1).fold(f64::MIN, f64::max);
    assert!(peak > 0.0);
}

#[test]
fn zoh_halving_the_step_changes_nothing_beyond_tolerance() {
    // SW subsystem: exact ZOH with constant inputs, so 1 ms and 0.5 ms agree to round-off.
    // FW subsystem: its T_a input is held per cycle, so the difference is the O(h) hold error
    // of the coupling; stated tolerance 0.1 % of the road-wheel angle at 1 s (measured 0.015 %).
    let a = open_loop(2.0, 6.0, 1_000_000, 1.0);
    let b = open_loop(2.0, 6.0, 500_000, 1.0);
    let mut worst_rate = 0.0_f64;
    for (k, ra) in a.iter().enumerate() {
        let rb = b[2 * k];
        assert!((ra.0 - rb.0).abs() < 1e-12);
        worst_rate = worst_rate.max((ra.1 - rb.1).abs());
    }
    assert!(worst_rate < 1e-9, "SW rate differs by {worst_rate}");
    let (da, db) = (a.last().unwrap().2, b.last().unwrap().2);
    eprintln!("zoh: SW rate diff {worst_rate:.3e} rad/s; road wheel {da:.6e} vs {db:.6e} rad");
    assert!(da.abs() > 1e-3, "front motor moved the wheel: {da}");
    assert!(
        (da - db).abs() < 1e-3 * da.abs(),
        "road-wheel angle {da} vs {db}"
    );
}
