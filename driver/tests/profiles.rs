//! Every open-loop profile, evaluated through `Driver::step` at the tick times, against its
//! analytic definition written out here (values at chosen times, end points, continuity).

use std::f64::consts::{PI, TAU};

use bus_types::{PlantTruth, Tick};
use driver::{AngleUnit, Driver, DriverConfig, DriverKind, LaneChangeShape, Quantity};

const PERIOD_NS: u64 = 1_000_000;

/// A tick at exactly `t` (spot checks between cycle times are allowed: profiles are closed-form).
fn tick_at(t: f64) -> Tick {
    Tick {
        time_s: t,
        ..Tick::step((t * 1000.0).round() as u64, PERIOD_NS)
    }
}

/// Torque at time t (truth present, as in every cycle after the first).
fn torque(d: &mut Driver, t: f64) -> f64 {
    d.step(&tick_at(t), Some(&PlantTruth::default()))
        .driver_torque_nm
}

fn target(d: &mut Driver, t: f64) -> f64 {
    d.step(&tick_at(t), Some(&PlantTruth::default()))
        .steer_wheel_angle_target_rad
}

/// All values of a run of `seconds`, one per cycle.
fn series(cfg: &DriverConfig, seconds: f64, f: fn(&mut Driver, f64) -> f64) -> Vec<(f64, f64)> {
    let mut d = Driver::new(cfg, 20.0, 0).unwrap();
    (0..(seconds * 1000.0) as u64)
        .map(|k| {
            let t = k as f64 * 1e-3;
            (t, f(&mut d, t))
        })
        .collect()
}

fn max_jump(s: &[(f64, f64)]) -> f64 {
    s.windows(2)
        .map(|w| (w[1].1 - w[0].1).abs())
        .fold(0.0, f64::max)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + b.abs())
}

#[test]
fn torque_step_ramps_holds_and_releases() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::TorqueStep),
        amplitude_nm: Some(2.0),
        start_s: Some(0.5),
        ramp_s: Some(0.2),
        hold_s: Some(1.0),
        release_s: Some(0.4),
        ..Default::default()
    };
    let mut d = Driver::new(&cfg, 20.0, 0).unwrap();
    for (t, want) in [
        (0.0, 0.0),
        (0.499, 0.0),
        (0.5, 0.0),
        (0.6, 1.0),
        (0.65, 1.5),
        (0.7, 2.0),
        (1.2, 2.0),
        (1.699, 2.0),
        (1.8, 1.5),
        (2.0, 0.5),
        (2.1, 0.0),
        (5.0, 0.0),
    ] {
        let got = torque(&mut d, t);
        assert!(close(got, want), "t = {t}: {got} != {want}");
    }
    // Continuity: no cycle changes by more than the ramp slope allows.
    let s = series(&cfg, 3.0, torque);
    assert!(max_jump(&s) <= 2.0 / 0.2 * 1e-3 + 1e-12);
}

#[test]
fn torque_step_without_hold_is_held_to_the_end_and_defaults_to_a_0_1_s_ramp() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::TorqueStep),
        amplitude_nm: Some(-3.0),
        ..Default::default()
    };
    let mut d = Driver::new(&cfg, 20.0, 0).unwrap();
    assert!(close(torque(&mut d, 0.05), -1.5));
    assert!(close(torque(&mut d, 0.1), -3.0));
    assert!(close(torque(&mut d, 100.0), -3.0));
}

#[test]
fn angle_step_is_the_papers_125_deg_held_one_second() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::AngleStep),
        amplitude_deg: Some(125.0),
        start_s: Some(0.5),
        ramp_s: Some(0.15),
        hold_s: Some(1.0),
        ..Default::default()
    };
    let a = 125.0 * PI / 180.0;
    let mut d = Driver::new(&cfg, 30.0 / 3.6, 0).unwrap();
    for (t, want) in [
        (0.4, 0.0),
        (0.575, a / 2.0),
        (0.65, a),
        (1.649, a),
        (1.725, a / 2.0),
        (1.8, 0.0),
        (3.0, 0.0),
    ] {
        let got = target(&mut d, t);
        assert!(close(got, want), "t = {t}: {got} != {want}");
    }
}

#[test]
fn ramps_rise_at_their_rate_and_stop_at_the_final_value() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::TorqueRamp),
        rate_nm_s: Some(4.0),
        amplitude_nm: Some(3.0),
        start_s: Some(1.0),
        ..Default::default()
    };
    let mut d = Driver::new(&cfg, 20.0, 0).unwrap();
    for (t, want) in [(0.5, 0.0), (1.0, 0.0), (1.5, 2.0), (1.75, 3.0), (9.0, 3.0)] {
        assert!(close(torque(&mut d, t), want), "t = {t}");
    }
    // The FMVSS 126 slowly increasing steer: 13.5 deg/s, unbounded.
    let cfg = DriverConfig {
        kind: Some(DriverKind::AngleRamp),
        rate_deg_s: Some(-13.5),
        ..Default::default()
    };
    let mut d = Driver::new(&cfg, 20.0, 0).unwrap();
    assert!(close(target(&mut d, 10.0), (-135.0f64).to_radians()));
}

#[test]
fn sines_match_a_sin_2_pi_f_t_and_end_after_their_cycles() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::TorqueSine),
        amplitude_nm: Some(1.5),
        frequency_hz: Some(0.2),
        start_s: Some(1.0),
        cycles: Some(1.5),
        ..Default::default()
    };
    let s = series(&cfg, 12.0, torque);
    for &(t, v) in &s {
        let want = if (1.0..8.5).contains(&t) {
            1.5 * (TAU * 0.2 * (t - 1.0)).sin()
        } else {
            0.0
        };
        assert!((v - want).abs() < 1e-9, "t = {t}: {v} vs {want}");
    }
    assert!(max_jump(&s) <= 1.5 * TAU * 0.2 * 1e-3 + 1e-12);

    let cfg = DriverConfig {
        kind: Some(DriverKind::AngleSine),
        amplitude_deg: Some(30.0),
        frequency_hz: Some(0.5),
        ..Default::default()
    };
    let mut d = Driver::new(&cfg, 20.0, 0).unwrap();
    assert!(close(target(&mut d, 0.5), 30f64.to_radians()));
    assert!(close(target(&mut d, 1.5), -30f64.to_radians()));
    assert!(close(target(&mut d, 100.5), 30f64.to_radians()));
}

#[test]
fn torque_lane_change_sine_is_one_period() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::TorqueLaneChange),
        amplitude_nm: Some(3.0),
        start_s: Some(0.5),
        period_s: Some(2.0),
        ..Default::default()
    };
    let s = series(&cfg, 4.0, torque);
    for &(t, v) in &s {
        let want = if (0.5..2.5).contains(&t) {
            3.0 * (PI * (t - 0.5)).sin()
        } else {
            0.0
        };
        assert!((v - want).abs() < 1e-9, "t = {t}");
    }
    // Left first, then right, and a zero mean: the car ends heading straight.
    let mean: f64 = s.iter().map(|p| p.1).sum::<f64>() / s.len() as f64;
    assert!(mean.abs() < 1e-6);
    assert!(close(s[1000].1, 3.0) && close(s[2000].1, -3.0));
}

#[test]
fn torque_lane_change_pulse_pair_has_trapezoids_of_half_a_period() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::TorqueLaneChange),
        shape: Some(LaneChangeShape::PulsePair),
        amplitude_nm: Some(2.0),
        start_s: Some(1.0),
        period_s: Some(2.0),
        ramp_s: Some(0.2),
        ..Default::default()
    };
    let mut d = Driver::new(&cfg, 20.0, 0).unwrap();
    for (t, want) in [
        (0.9, 0.0),
        (1.1, 1.0),
        (1.2, 2.0),
        (1.5, 2.0),
        (1.9, 1.0),
        (2.0, 0.0),
        (2.1, -1.0),
        (2.5, -2.0),
        (2.9, -1.0),
        (3.0, 0.0),
        (4.0, 0.0),
    ] {
        let got = torque(&mut d, t);
        assert!((got - want).abs() < 1e-9, "t = {t}: {got} != {want}");
    }
    let s = series(&cfg, 4.0, torque);
    assert!(max_jump(&s) <= 2.0 / 0.2 * 1e-3 + 1e-9);
    // Default edge time is period / 8.
    let cfg = DriverConfig {
        ramp_s: None,
        ..cfg
    };
    let mut d = Driver::new(&cfg, 20.0, 0).unwrap();
    assert!((torque(&mut d, 1.125) - 1.0).abs() < 1e-9);
}

#[test]
fn sine_with_dwell_follows_fmvss_126_timing() {
    //! 0.7 Hz sine, 500 ms dwell at the second peak (3/4 period = 1.0714 s after the beginning of
    //! steer), completion of steer at 1/0.7 + 0.5 = 1.9286 s.
    let a_deg = 100.0;
    let cfg = DriverConfig {
        kind: Some(DriverKind::SineWithDwell),
        amplitude_deg: Some(a_deg),
        start_s: Some(1.0),
        ..Default::default()
    };
    let a = a_deg * PI / 180.0;
    let f = 0.7;
    let t_dwell = 0.75 / f;
    let t_cos = 1.0 / f + 0.5;
    let reference = |tau: f64| {
        if tau < 0.0 || tau >= t_cos {
            0.0
        } else if tau < t_dwell {
            a * (TAU * f * tau).sin()
        } else if tau < t_dwell + 0.5 {
            -a
        } else {
            a * (TAU * f * (tau - 0.5)).sin()
        }
    };
    let s = series(&cfg, 4.0, target);
    for &(t, v) in &s {
        assert!((v - reference(t - 1.0)).abs() < 1e-9, "t = {t}");
    }
    let mut d = Driver::new(&cfg, 80.0 / 3.6, 0).unwrap();
    assert!(close(target(&mut d, 1.0 + 0.25 / f), a)); // first peak
    assert!(target(&mut d, 1.0 + 0.5 / f).abs() < 1e-12); // zero crossing at half a period
    assert!(close(target(&mut d, 1.0 + t_dwell + 0.01), -a));
    assert!(close(target(&mut d, 1.0 + t_dwell + 0.49), -a));
    assert!(target(&mut d, 1.0 + t_dwell + 0.51) > -a);
    assert!(target(&mut d, 1.0 + t_cos + 0.001).abs() < 1e-12);
    // Dwell begins within one cycle of 1.0714 s.
    let first_dwell = s.iter().find(|p| close(p.1, -a)).unwrap().0 - 1.0;
    assert!(
        (first_dwell - t_dwell).abs() <= 1e-3,
        "dwell starts at {first_dwell}"
    );
    // Continuous: the steepest change is the sine's own slope.
    assert!(max_jump(&s) <= a * TAU * f * 1e-3 + 1e-12);
}

#[test]
fn table_interpolates_linearly_and_holds_its_end_values() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::Table),
        quantity: Some(Quantity::Torque),
        points: Some(vec![[1.0, 0.0], [2.0, 4.0], [2.5, -1.0], [4.0, -1.0]]),
        ..Default::default()
    };
    let mut d = Driver::new(&cfg, 20.0, 0).unwrap();
    for (t, want) in [
        (0.0, 0.0),
        (1.25, 1.0),
        (2.0, 4.0),
        (2.25, 1.5),
        (3.0, -1.0),
        (10.0, -1.0),
    ] {
        assert!(close(torque(&mut d, t), want), "t = {t}");
    }
    // Going back in time (a lookup behind the cursor) gives the same values.
    for (t, want) in [(1.5, 2.0), (2.4, 0.0), (1.1, 0.4)] {
        assert!(close(torque(&mut d, t), want), "back to t = {t}");
    }
    // Angle tables are in degrees unless told otherwise.
    let cfg = DriverConfig {
        kind: Some(DriverKind::Table),
        quantity: Some(Quantity::Angle),
        points: Some(vec![[0.0, 0.0], [1.0, 90.0]]),
        ..Default::default()
    };
    let mut d = Driver::new(&cfg, 20.0, 0).unwrap();
    assert!(close(target(&mut d, 0.5), PI / 4.0));
}

#[test]
fn csv_profile_equals_the_same_table() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("sw.csv");
    std::fs::write(
        &file,
        "# steering-wheel angle, rad\nt,steer_wheel_angle\n0.0, 0.0\n1.0, 0.5\n\n3.0,-0.5\n",
    )
    .unwrap();
    let cfg = DriverConfig {
        kind: Some(DriverKind::Csv),
        quantity: Some(Quantity::Angle),
        angle_unit: Some(AngleUnit::Rad),
        file: Some(file),
        ..Default::default()
    };
    let table = DriverConfig {
        kind: Some(DriverKind::Table),
        quantity: Some(Quantity::Angle),
        angle_unit: Some(AngleUnit::Rad),
        points: Some(vec![[0.0, 0.0], [1.0, 0.5], [3.0, -0.5]]),
        ..Default::default()
    };
    let a = series(&cfg, 4.0, target);
    let b = series(&table, 4.0, target);
    assert_eq!(a, b);
    assert!(close(a[2000].1, 0.0) && close(a[500].1, 0.25));
}

#[test]
fn relative_csv_paths_resolve_against_the_scenario_folder() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("inputs")).unwrap();
    std::fs::write(dir.path().join("inputs/t.csv"), "0,1\n1,2\n").unwrap();
    let mut cfg = DriverConfig {
        kind: Some(DriverKind::Csv),
        quantity: Some(Quantity::Torque),
        file: Some("inputs/t.csv".into()),
        ..Default::default()
    };
    cfg.resolve_paths(dir.path());
    let mut d = Driver::new(&cfg, 20.0, 0).unwrap();
    assert!(close(torque(&mut d, 0.5), 1.5));
}

#[test]
fn hands_off_applies_no_torque_and_speed_target_is_the_initial_speed_or_override() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::HandsOff),
        ..Default::default()
    };
    let mut d = Driver::new(&cfg, 27.5, 0).unwrap();
    let c = d.step(&tick_at(1.0), None);
    assert_eq!(
        (
            c.driver_torque_nm,
            c.steer_wheel_angle_target_rad,
            c.speed_target_m_s
        ),
        (0.0, 0.0, 27.5)
    );
    let cfg = DriverConfig {
        speed_kmh: Some(72.0),
        ..cfg
    };
    let mut d = Driver::new(&cfg, 27.5, 0).unwrap();
    assert!(close(d.step(&tick_at(1.0), None).speed_target_m_s, 20.0));
}

#[test]
fn torque_profiles_need_no_measurement_and_report_no_angle_target() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::TorqueStep),
        amplitude_nm: Some(2.0),
        ramp_s: Some(0.0),
        ..Default::default()
    };
    let mut d = Driver::new(&cfg, 20.0, 0).unwrap();
    let c = d.step(&tick_at(0.0), None);
    assert_eq!(
        (c.driver_torque_nm, c.steer_wheel_angle_target_rad),
        (2.0, 0.0)
    );
}
