//! Tests of the analysis: the metrics against hand-computed values, the reference path
//! interpolation, and the criteria (parsing with their keys, verdicts).

use super::*;
use crate::rows::SignalRow;
use crate::timing::TimingReport;
use serde_json::Value;

#[test]
fn metrics_match_hand_computed_values() {
    // 2000 rows, t = k ms: yaw-rate error e = A sin(2 pi t) over two whole periods, so
    // mean(e^2) = A^2/2 exactly in the limit of the sampled sum (error below 1e-12 here).
    let a = 0.05;
    let rows: Vec<SignalRow> = (0..2000)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let e = a * (2.0 * std::f64::consts::PI * t).sin();
            SignalRow {
                t,
                x: 20.0 * t,
                y: 0.5 + if k == 700 { 0.3 } else { 0.0 },
                yaw_rate: 0.1 + e,
                yaw_rate_ref: 0.1,
                ay: if k == 1500 { -7.5 } else { 1.0 },
                sw_motor_torque: if k == 10 { -0.42 } else { 0.1 },
                fw_motor_torque: 3.0 * (k as f64 / 1999.0),
                ..Default::default()
            }
        })
        .collect();
    let m = Metrics::compute(&rows, None);
    assert!(
        (m.rms_yaw_rate_error - a / 2f64.sqrt()).abs() < 1e-12,
        "{}",
        m.rms_yaw_rate_error
    );
    // sin peaks at t = 0.25 s (k = 250), exactly sampled.
    assert!((m.max_abs_yaw_rate_error - a).abs() < 1e-15);
    assert_eq!(m.max_abs_ay, 7.5);
    assert_eq!(m.max_lateral_deviation_m, 0.8); // |y| vs y = 0
    assert_eq!(m.lateral_deviation_reference, "y=0");
    assert_eq!(m.max_sw_motor_torque_nm, 0.42);
    assert_eq!(m.max_fw_motor_torque_nm, 3.0);
    // 1997 straight steps of 0.02 m, and the bump's two slanted steps.
    let expect = 1997.0 * 0.02 + 2.0 * 0.02f64.hypot(0.3);
    assert!((m.distance_m - expect).abs() < 1e-9, "{}", m.distance_m);
    assert!(m.yaw_rate_at_3s_rad_s.is_none()); // run ends at 1.999 s
                                               // Against a path: the line y = 0.5 from x = 0 to x = 100 leaves only the bump.
    let m = Metrics::compute(&rows, Some(&[[0.0, 0.5], [100.0, 0.5]]));
    assert!((m.max_lateral_deviation_m - 0.3).abs() < 1e-15);
    assert_eq!(m.lateral_deviation_reference, "driver_path");
    // A NaN anywhere poisons the metric (never passes a criterion).
    let mut bad = rows.clone();
    bad[3].ay = f64::NAN;
    let m = Metrics::compute(&bad, None);
    assert!(m.max_abs_ay.is_nan());
    assert_eq!(m.nonfinite_rows, 1);
    assert!(Metrics::compute(&[], None).max_abs_ay.is_nan());
    // KEYS names every serialised field, in order.
    let keys: Vec<String> = match serde_json::to_value(&m).unwrap() {
        Value::Object(o) => o.keys().cloned().collect(),
        _ => unreachable!(),
    };
    let mut sorted: Vec<&str> = Metrics::KEYS.to_vec();
    sorted.sort_unstable();
    assert_eq!(keys, sorted);
}

#[test]
fn sampled_path_interpolates_back_to_the_function() {
    let f = |x: f64| 1.75 * (1.0 - (x / 30.0).cos());
    let p = sample_path(f, 100.0, 0.5);
    assert_eq!(p.len(), 201);
    assert_eq!(p[200], [100.0, f(100.0)]);
    // Linear interpolation error of a cosine: below h^2/8 * max|f''| = 0.25/8 * 1.75/900.
    for x in [0.3, 17.77, 60.1, 99.9] {
        assert!((metrics::path_y_at(&p, x) - f(x)).abs() < 0.25 / 8.0 * 1.75 / 900.0 + 1e-15);
    }
    assert!(sample_path(f, f64::NAN, 0.5).is_empty());
}

#[test]
fn path_interpolation_holds_the_ends() {
    let p = [[0.0, 0.0], [10.0, 1.0], [20.0, 1.0], [30.0, 4.0]];
    assert_eq!(metrics::path_y_at(&p, -5.0), 0.0);
    assert_eq!(metrics::path_y_at(&p, 5.0), 0.5);
    assert_eq!(metrics::path_y_at(&p, 15.0), 1.0);
    assert_eq!(metrics::path_y_at(&p, 25.0), 2.5);
    assert_eq!(metrics::path_y_at(&p, 99.0), 4.0);
}

#[test]
fn bad_criteria_are_rejected_with_their_key() {
    let e = Criteria::from_scenario_toml("[criteria]\nmax_abs_ay_m_s2 = -1.0\n").unwrap_err();
    assert_eq!(e.key, "criteria.max_abs_ay_m_s2");
    let e = Criteria::from_scenario_toml("[criteria]\nmax_abs_ay_m_s2 = nan\n").unwrap_err();
    assert_eq!(e.key, "criteria.max_abs_ay_m_s2");
    let e = Criteria::from_scenario_toml("[criteria]\nmax_ay = 1.0\n").unwrap_err();
    assert_eq!(e.key, "criteria.max_ay");
    assert!(e.reason.contains("unknown field"), "{e}");
    let e = Criteria::from_scenario_toml(
        "[criteria]\nmax_abs_ay_m_s2 = 1.0\nmax_deadline_misses = \"big\"\n",
    )
    .unwrap_err();
    assert_eq!(e.key, "criteria.max_deadline_misses", "{e}");
    let e = Criteria::from_scenario_toml("criteria = 3\n").unwrap_err();
    assert_eq!(e.key, "criteria");
    assert!(Criteria::from_scenario_toml("[vehicle]\nspeed_kmh = 100\n")
        .unwrap()
        .is_empty());
}

#[test]
fn undetected_fault_fails_the_detection_criterion() {
    let c: Criteria = toml::from_str("max_fault_detection_s = 0.05").unwrap();
    let m = Metrics::default();
    let t = TimingReport::default();
    let detected = [crate::faults::FaultReport {
        start_s: 1.0,
        detected_s: Some(1.02),
        ..Default::default()
    }];
    let ctx = criteria::EvalContext {
        metrics: &m,
        timing: &t,
        faults: &detected,
        dropped_records: 0,
        nominal_distance_m: f64::NAN,
    };
    let r = c.evaluate(&ctx);
    assert!(r[0].passed);
    assert!((r[0].value - 0.02).abs() < 1e-12);
    // A timing limit in a mode without wall clock is reported as not measured, and passes.
    let c2: Criteria = toml::from_str("max_e2e_latency_p99_us = 200.0").unwrap();
    let r = c2.evaluate(&ctx);
    assert!(r[0].passed && !r[0].measured);
    let missed = [crate::faults::FaultReport {
        start_s: 1.0,
        detected_s: None,
        ..Default::default()
    }];
    let ctx = criteria::EvalContext {
        metrics: &m,
        timing: &t,
        faults: &missed,
        dropped_records: 0,
        nominal_distance_m: f64::NAN,
    };
    assert!(!c.evaluate(&ctx)[0].passed);
}
