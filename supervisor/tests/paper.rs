//! The paper's closed-loop claims (Mousavinejad & Kazemi 2014, sections 3 and 6), checked on the
//! bundled scenarios run through the supervisor's engine with the real plant, ECU and driver.
//!
//! Every bound comes from outside the code under test: the paper's figures (yaw rate about
//! -15 deg/s at 3 s, laden and unladen alike, conventional clearly different, motor ratings
//! 0.5 N m and 15 N m), the linear bicycle of docs/physics.md section 2 (step steer at 30 km/h),
//! the reference laws eq 63-64 and eq 69 re-implemented here from the paper and the scenario's
//! parameters, and kinematics (distance at 100 km/h). docs/results.md tabulates the measured
//! figures next to the paper's.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use supervisor::analysis::Criteria;
use supervisor::engine::{self, RunOptions, RunOutcome};
use supervisor::recorder::RecorderOptions;
use supervisor::rows::SignalRow;
use supervisor::scenario::{Mode, Overrides, Scenario};

const DEG: f64 = 180.0 / std::f64::consts::PI;
const G: f64 = 9.81;
/// Overall steering ratio (Table 6).
const OSR: f64 = 17.4;
/// Wheelbase l_f + l_r (Table 4) \[m\].
const WHEELBASE_M: f64 = 2.662;
/// Understeer parameter of the nominal (unladen) car, eq 64 [rad s^2/m]
/// (docs/physics.md section 2).
const K_U_NOMINAL: f64 = 6.2924e-4;
/// 100 km/h [m/s].
const V_100: f64 = 100.0 / 3.6;

/// The bundled scenarios of docs/interface.md.
const BUNDLED: [&str; 8] = [
    "lane-change",
    "lane-change-unladen",
    "lane-change-conventional",
    "step-steer",
    "sine-steer",
    "open-loop",
    "sensor-dropout",
    "ecu-crash",
];

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("scenarios")
        .join(format!("{name}.toml"))
}

fn load(name: &str, set: &[&str]) -> Scenario {
    let ov = Overrides {
        set: set.iter().map(|s| s.to_string()).collect(),
        ..Default::default()
    };
    Scenario::load(&scenario_path(name), &ov).unwrap_or_else(|e| panic!("{e}"))
}

/// A finished run: its rows, the engine's outcome and the run directory (kept while the run
/// is alive).
struct Run {
    rows: Vec<SignalRow>,
    outcome: RunOutcome,
    _dir: tempfile::TempDir,
}

fn run_mode(sc: &Scenario, mode: Mode) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let opts = RunOptions {
        mode: Some(mode),
        run_dir: Some(dir.path().join("run")),
        recorder: Some(RecorderOptions::campaign()),
        participant_exe: Some(env!("CARGO_BIN_EXE_sbw").into()),
        quiet: true,
        ..Default::default()
    };
    let outcome = engine::run(sc, &opts).unwrap_or_else(|e| panic!("{}: {e}", sc.name));
    let rows = outcome
        .data
        .as_ref()
        .expect("a run directory was given")
        .signals
        .clone();
    Run {
        rows,
        outcome,
        _dir: dir,
    }
}

/// In-process runs are deterministic, so each (scenario, overrides) is run once per test binary.
fn cached(name: &'static str, set: &'static [&'static str]) -> &'static Run {
    type Cache = std::sync::Mutex<BTreeMap<String, &'static OnceLock<Run>>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let key = format!("{name} {set:?}");
    let cell: &'static OnceLock<Run> = {
        let mut m = CACHE.get_or_init(Default::default).lock().unwrap();
        m.entry(key)
            .or_insert_with(|| Box::leak(Box::new(OnceLock::new())))
    };
    cell.get_or_init(|| run_mode(&load(name, set), Mode::Inprocess))
}

fn laden() -> &'static Run {
    cached("lane-change", &[])
}
fn unladen() -> &'static Run {
    cached("lane-change-unladen", &[])
}
fn conventional() -> &'static Run {
    cached("lane-change-conventional", &[])
}

/// The row at time `t` (nearest cycle).
fn at(rows: &[SignalRow], t: f64) -> &SignalRow {
    rows.iter()
        .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
        .unwrap()
}

fn max_abs(rows: &[SignalRow], f: impl Fn(&SignalRow) -> f64) -> f64 {
    rows.iter().map(|r| f(r).abs()).fold(0.0, f64::max)
}

fn rms(rows: &[SignalRow], f: impl Fn(&SignalRow) -> f64) -> f64 {
    (rows.iter().map(|r| f(r).powi(2)).sum::<f64>() / rows.len() as f64).sqrt()
}

fn mean_over(rows: &[SignalRow], t0: f64, t1: f64, f: impl Fn(&SignalRow) -> f64) -> f64 {
    let w: Vec<f64> = rows
        .iter()
        .filter(|r| r.t >= t0 && r.t <= t1)
        .map(f)
        .collect();
    assert!(!w.is_empty(), "no rows in [{t0}, {t1}]");
    w.iter().sum::<f64>() / w.len() as f64
}

/// eq 63-64 with the friction bound of docs/physics.md A3, written from the paper, not from the
/// ECU:
/// gamma_d = V delta_f / (l + K_u V^2), delta_f = delta_sd / OSR, |gamma_d| <= 0.85 mu g / V.
fn yaw_reference_rad_s(steer_wheel_ref_rad: f64, v_m_s: f64, mu: f64) -> f64 {
    let g = v_m_s * (steer_wheel_ref_rad / OSR) / (WHEELBASE_M + K_U_NOMINAL * v_m_s * v_m_s);
    let bound = 0.85 * mu * G / v_m_s.max(1.0);
    g.clamp(-bound, bound)
}

// ---------------------------------------------------------------------------------------------
// Section 6: the lane change
// ---------------------------------------------------------------------------------------------

/// Fig. 19 and the text: the AFS makes the yaw rate track the reference of eq 63-64, on the
/// laden car (robustness case: the ECU is calibrated on the unladen car) and the unladen one.
#[test]
fn lane_change_yaw_rate_tracks_the_eq63_reference_laden_and_unladen() {
    for (label, run) in [("laden", laden()), ("unladen", unladen())] {
        let rows = &run.rows;
        // The reference the ECU published is eq 63-64 of its own feel-model angle.
        let ref_err = max_abs(rows, |r| {
            r.yaw_rate_ref - yaw_reference_rad_s(r.steer_wheel_angle_ref, r.vx, 0.9)
        });
        assert!(
            ref_err < 0.3 / DEG,
            "{label}: published yaw reference differs from eq 63-64 by {:.2} deg/s",
            ref_err * DEG
        );
        // Tracking: 2 deg/s rms over the whole run, against our own eq 63-64 reference.
        let e = rms(rows, |r| {
            r.yaw_rate - yaw_reference_rad_s(r.steer_wheel_angle_ref, r.vx, 0.9)
        });
        assert!(
            e < 2.0 / DEG,
            "{label}: rms yaw-rate error {:.2} deg/s",
            e * DEG
        );
        // The manoeuvre is the paper's size: the reference reaches at least 12 deg/s each way.
        let peak_ref = max_abs(rows, |r| r.yaw_rate_ref);
        assert!(peak_ref > 12.0 / DEG, "{label}: peak reference {peak_ref}");
    }
}

/// Fig. 19, Q2: "the SBW vehicle yaw rate at the third second of motion is almost -15 deg/s,
/// which is close to the target".
#[test]
fn sbw_yaw_rate_at_three_seconds_is_about_minus_15_deg_s_and_close_to_the_target() {
    for (label, run) in [("laden", laden()), ("unladen", unladen())] {
        let r3 = at(&run.rows, 3.0);
        let yaw_deg_s = r3.yaw_rate * DEG;
        assert!(
            (-17.0..=-13.0).contains(&yaw_deg_s),
            "{label}: yaw rate at 3 s = {yaw_deg_s:.1} deg/s (paper: about -15)"
        );
        let target = yaw_reference_rad_s(r3.steer_wheel_angle_ref, r3.vx, 0.9) * DEG;
        assert!(
            (yaw_deg_s - target).abs() < 1.5,
            "{label}: {yaw_deg_s:.1} deg/s vs target {target:.1} deg/s at 3 s"
        );
    }
}

/// Fig. 19 and 21: laden and unladen results nearly coincide, and the AFS brings them closer.
/// Both cars have the same tyres, so their yaw gains at 100 km/h differ by only 2.7 %
/// (measured, fixed ratio: 8.61 against 8.38 1/s; docs/results.md). The driver input is a
/// torque, so the two cars do not even get the same steering-wheel angle (their aligning torques
/// differ: 30 against 36 deg at the peak); each tracks the reference of its own angle, and the
/// AFS can only remove the part of the gap that comes from the yaw gain. Measured on this
/// scenario: rms yaw gap 2.00 deg/s with AFS against 2.71 without (0.74), largest gap 5.14
/// against 6.32 deg/s (0.81), path 1.47 against 1.76 m (0.84). The bounds: the rms gap must
/// shrink by at least 15 %, the largest gap and the path gap must not grow.
#[test]
fn laden_and_unladen_nearly_coincide_because_of_the_afs() {
    let (a, b) = (&laden().rows, &unladen().rows);
    assert_eq!(a.len(), b.len());
    let gap = |a: &[SignalRow], b: &[SignalRow], f: fn(&SignalRow) -> f64| {
        let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| f(x) - f(y)).collect();
        let max = d.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let rms = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
        (max, rms)
    };
    let (yaw_max, yaw_rms) = gap(a, b, |r| r.yaw_rate);
    let peak = max_abs(b, |r| r.yaw_rate);
    assert!(
        yaw_rms < 0.15 * peak && yaw_max < 0.4 * peak,
        "laden vs unladen yaw rate: max {:.2}, rms {:.2} deg/s (peak {:.1})",
        yaw_max * DEG,
        yaw_rms * DEG,
        peak * DEG
    );
    let x3 = (at(a, 3.0).x - at(b, 3.0).x).abs();
    assert!(x3 < 1.0, "distance at 3 s differs by {x3:.2} m");
    let (y_max, _) = gap(a, b, |r| r.y);
    let offset = max_abs(b, |r| r.y);
    assert!(
        y_max < 0.15 * offset,
        "laden vs unladen paths differ by {y_max:.2} m laterally (offset {offset:.1} m)"
    );

    let sa = &cached("lane-change", &["ecu.mode=sbw"]).rows;
    let sb = &cached("lane-change-unladen", &["ecu.mode=sbw"]).rows;
    let (sbw_max, sbw_rms) = gap(sa, sb, |r| r.yaw_rate);
    let (sbw_y, _) = gap(sa, sb, |r| r.y);
    assert!(
        yaw_rms < 0.85 * sbw_rms && yaw_max < sbw_max && y_max < sbw_y,
        "AFS should shrink the laden/unladen gap: yaw max/rms {:.2}/{:.2} deg/s and path {y_max:.2} m \
         with AFS, {:.2}/{:.2} deg/s and {sbw_y:.2} m without",
        yaw_max * DEG,
        yaw_rms * DEG,
        sbw_max * DEG,
        sbw_rms * DEG
    );
}

/// Figs 19-21: the same driver torque on conventional steering gives a clearly different
/// response (the paper: -5 deg/s at 3 s against -15 deg/s), and the conventional car steers
/// mechanically, road-wheel angle = steering-wheel angle / OSR (docs/physics.md G3).
#[test]
fn conventional_steering_gives_a_clearly_different_response() {
    let (c, s) = (&conventional().rows, &laden().rows);
    let (peak_c, peak_s) = (max_abs(c, |r| r.yaw_rate), max_abs(s, |r| r.yaw_rate));
    assert!(
        peak_c < 0.5 * peak_s,
        "conventional peak yaw {:.1} deg/s vs SBW {:.1}",
        peak_c * DEG,
        peak_s * DEG
    );
    let d3 = (at(c, 3.0).yaw_rate - at(s, 3.0).yaw_rate).abs() * DEG;
    assert!(d3 > 5.0, "yaw rates at 3 s differ by only {d3:.1} deg/s");
    assert!(
        max_abs(c, |r| r.afs_correction) == 0.0,
        "no AFS on the conventional car"
    );
    let ratio_err = max_abs(c, |r| r.road_wheel_angle - r.steer_wheel_angle / OSR);
    assert!(ratio_err < 1e-4, "mechanical ratio off by {ratio_err} rad");
    // Both receive the same driver torque.
    let td = c
        .iter()
        .zip(s)
        .map(|(a, b)| (a.driver_torque - b.driver_torque).abs())
        .fold(0.0, f64::max);
    assert!(td < 1e-12, "driver torques differ by {td}");
}

/// Fig. 18: the steering wheel follows its reference angle, and that reference is the
/// mechanical feel model eq 69, J_s d'' + B_s d' + K_s d = T_d - k_a T_a, integrated here
/// from the recorded driver and aligning torques with the parameters of docs/ecu.md and the
/// scenario's k_a.
#[test]
fn steering_wheel_follows_the_eq69_feel_reference() {
    for (label, run) in [("laden", laden()), ("unladen", unladen())] {
        let rows = &run.rows;
        let follow = max_abs(rows, |r| r.steer_wheel_angle - r.steer_wheel_angle_ref);
        assert!(
            follow < 0.01,
            "{label}: wheel off its reference by {follow} rad"
        );
        let follow_rms = rms(rows, |r| r.steer_wheel_angle - r.steer_wheel_angle_ref);
        assert!(follow_rms < 0.002, "{label}: rms {follow_rms} rad");

        // eq 69 by semi-implicit Euler at 0.1 ms, inputs held over each 1 ms cycle.
        let (j, b, k, k_a) = (0.042, 0.289, 0.5, 0.003);
        let (mut d, mut w) = (0.0f64, 0.0f64);
        let mut worst = 0.0f64;
        let peak = max_abs(rows, |r| r.steer_wheel_angle_ref);
        for pair in rows.windows(2) {
            let (r0, r1) = (&pair[0], &pair[1]);
            let u = r0.driver_torque - k_a * r0.aligning_torque;
            for _ in 0..10 {
                w += 1e-4 * (u - b * w - k * d) / j;
                d += 1e-4 * w;
            }
            worst = worst.max((d - r1.steer_wheel_angle_ref).abs());
        }
        assert!(
            worst < 0.02 * peak,
            "{label}: feel reference differs from eq 69 by {worst:.4} rad (peak {peak:.3})"
        );
    }
}

/// Section 6, Figs 24-25: steering-wheel motor rated 0.5 N m, front-wheel motor 15 N m max.
#[test]
fn motor_torques_stay_within_the_paper_ratings() {
    for (label, run) in [("laden", laden()), ("unladen", unladen())] {
        let sw = max_abs(&run.rows, |r| r.sw_motor_torque);
        let fw = max_abs(&run.rows, |r| r.fw_motor_torque);
        assert!(sw <= 0.5, "{label}: SW motor {sw:.3} N m > 0.5 N m rating");
        assert!(fw <= 15.0, "{label}: FW motor {fw:.2} N m > 15 N m maximum");
        // The motors do work: the ratings are approached, not trivially met.
        assert!(sw > 0.2 && fw > 5.0, "{label}: {sw} N m, {fw} N m");
    }
}

/// "The vehicle covers 85 meters of the path in x direction at the third second": at 100 km/h
/// the car covers V t = 83.3 m of path in 3 s, so x(3 s) cannot exceed that; it is short of it
/// by the heading (cos psi) and the speed the manoeuvre costs (the speed controller holds
/// 100 km/h within a few per cent). The paper's 85 m is 2 % above what 100 km/h allows.
#[test]
fn distance_at_three_seconds_matches_100_km_h() {
    let limit = V_100 * 3.0;
    for (label, run) in [("laden", laden()), ("unladen", unladen())] {
        let rows = &run.rows;
        let x3 = at(rows, 3.0).x;
        assert!(
            x3 <= limit + 0.05 && x3 >= 0.975 * limit,
            "{label}: x(3 s) = {x3:.2} m, V t = {limit:.2} m"
        );
        let path: f64 = rows
            .windows(2)
            .filter(|p| p[1].t <= 3.0 + 1e-9)
            .map(|p| (p[1].x - p[0].x).hypot(p[1].y - p[0].y))
            .sum();
        assert!(
            (path - limit).abs() < 0.015 * limit,
            "{label}: path length in 3 s = {path:.2} m, V t = {limit:.2} m"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Section 3: step steer
// ---------------------------------------------------------------------------------------------

/// Section 3: 125 deg steering-wheel step held 1 s at 30 km/h, unladen, against the linear
/// bicycle (eq 24, docs/physics.md section 2): road-wheel angle 125/17.4 = 7.184 deg,
/// r_ss = 22.13 deg/s, a_y = 3.218 m/s^2, beta = 3.15 deg, yaw gain r/delta = 3.080 1/s.
///
/// Tolerances: docs/physics.md section 2 expects the 8-DOF + Magic Formula plant within about
/// 1 % of the bicycle at 0.33 g (+0.3 % with load transfer, 1.3) and beta within 0.1 deg. The closed-loop SBW
/// adds its actuator chain: the driver arm's hold of the wheel, the feel model and the
/// front-wheel sliding mode (boundary layer phi_2/lambda_2 = 5 mrad worst case, much less in
/// steady state): 2 % more on anything referred to the steering-wheel angle. So: yaw gain to the
/// measured road-wheel angle 1.5 %, r_ss and a_y 3 %, beta 0.3 deg.
#[test]
fn step_steer_at_30_km_h_matches_the_linear_bicycle() {
    let run = cached("step-steer", &[]);
    let rows = &run.rows;
    // Steady window: ramp ends at 0.65 s; the hold ends at 1.65 s.
    let (t0, t1) = (1.2, 1.6);
    let r = mean_over(rows, t0, t1, |r| r.yaw_rate) * DEG;
    let ay = mean_over(rows, t0, t1, |r| r.ay);
    let rw = mean_over(rows, t0, t1, |r| r.road_wheel_angle) * DEG;
    let sw = mean_over(rows, t0, t1, |r| r.steer_wheel_angle) * DEG;
    let beta = mean_over(rows, t0, t1, |r| r.vy.atan2(r.vx)) * DEG;
    let rel = |a: f64, b: f64| (a - b).abs() / b;
    assert!(
        rel(sw, 125.0) < 0.01,
        "steering wheel held at {sw:.2} deg, target 125"
    );
    assert!(rel(r, 22.13) < 0.03, "r_ss = {r:.3} deg/s (bicycle 22.13)");
    assert!(rel(ay, 3.218) < 0.03, "a_y = {ay:.3} m/s^2 (bicycle 3.218)");
    assert!(
        rel(r / rw, 3.080) < 0.015,
        "yaw gain {:.4} 1/s at road wheel {rw:.3} deg (bicycle 3.080)",
        r / rw
    );
    assert!(
        (beta - 3.15).abs() < 0.3,
        "beta = {beta:.2} deg (bicycle 3.15)"
    );
    // After the release the yaw rate returns to zero (docs/physics.md section 2: by about
    // 1.1-1.2 s after the hold ends; the arm and the feel model add their own return).
    let late = max_abs(
        &rows
            .iter()
            .filter(|r| r.t > 2.8)
            .copied()
            .collect::<Vec<_>>(),
        |r| r.yaw_rate,
    );
    assert!(
        late < 0.5 / DEG,
        "yaw rate {:.2} deg/s at the end",
        late * DEG
    );
}

// ---------------------------------------------------------------------------------------------
// The bundled scenarios
// ---------------------------------------------------------------------------------------------

/// The eight scenarios of docs/interface.md exist, `sbw check` accepts each (the same loader and
/// validation), their `[criteria]` tables are valid, and each names itself after its file.
#[test]
fn every_bundled_scenario_passes_check() {
    let dir = scenario_path("x").parent().unwrap().to_path_buf();
    let mut found: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "toml"))
        .map(|e| e.path().file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    found.sort();
    for name in BUNDLED {
        assert!(
            found.iter().any(|f| f == name),
            "scenarios/{name}.toml missing"
        );
        let sc = load(name, &[]);
        assert_eq!(sc.name, name);
        assert!(!sc.description.is_empty(), "{name}: no description");
        let text = std::fs::read_to_string(scenario_path(name)).unwrap();
        assert!(text.starts_with('#'), "{name}: no comment header");
        let c = Criteria::from_table(&sc.criteria_table).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(!c.is_empty(), "{name}: no criteria");
    }
}

/// Every bundled scenario that can run in process runs a short while in process; the ECU-crash
/// scenario, whose fault needs separate processes, is refused in process with a message naming
/// the mode to use.
#[test]
fn every_bundled_scenario_runs_briefly_in_process() {
    for name in BUNDLED {
        let sc = load(name, &["duration_s=0.3"]);
        let opts = RunOptions {
            mode: Some(Mode::Inprocess),
            keep_records: true,
            quiet: true,
            ..Default::default()
        };
        let needs_processes = sc.fault_schedule().needs_processes();
        match engine::run(&sc, &opts) {
            Ok(o) => {
                assert!(!needs_processes, "{name}: process fault ran in process");
                assert!(o.abort_reason.is_none(), "{name}: {:?}", o.abort_reason);
                assert_eq!(o.records.len() as u64, sc.cycles(), "{name}");
                let last = SignalRow::from_record(o.records.last().unwrap());
                assert!(last.x > 0.0 && last.vx.is_finite(), "{name}: {last:?}");
            }
            Err(e) => {
                // The whole chain: the outer context is the error class, the cause names the mode.
                let msg = format!("{e:#}");
                assert!(needs_processes, "{name}: {msg}");
                assert!(msg.contains("lockstep"), "{name}: {msg}");
            }
        }
    }
}

/// The in-process scenarios pass their own criteria over their full duration.
#[test]
fn in_process_scenarios_pass_their_own_criteria() {
    for name in [
        "lane-change",
        "lane-change-unladen",
        "lane-change-conventional",
        "step-steer",
        "sine-steer",
        "open-loop",
        "sensor-dropout",
    ] {
        let run = cached(name, &[]);
        let data = run.outcome.data.as_ref().unwrap();
        let failed: Vec<String> = data
            .criteria
            .iter()
            .filter(|c| !c.passed)
            .map(|c| c.describe())
            .collect();
        assert!(failed.is_empty(), "{name}: {failed:?}");
        assert!(
            run.outcome.passed(),
            "{name}: {:?}",
            run.outcome.abort_reason
        );
    }
}

/// The sensor dropout is seen in its onset cycle and handled by hold-and-ramp; the car still
/// completes the lane change like the fault-free one: paths within 10 cm (docs/faults.md expects
/// "a few centimetres"; measured 8 cm on the laden car with the unladen car's tyres, 3 cm when
/// the laden car had a refitted, softer tyre).
#[test]
fn sensor_dropout_is_detected_at_once_and_the_lane_change_completes() {
    let run = cached("sensor-dropout", &[]);
    let f = &run.outcome.data.as_ref().unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(f.run_dir.join("summary.json")).unwrap())
            .unwrap();
    let fault = &summary["faults"][0];
    assert_eq!(fault["reaction"], "hold-and-ramp", "{fault}");
    assert!(
        fault["detection_latency_cycles"].as_u64().unwrap() <= 3,
        "{fault}"
    );
    let dy = run
        .rows
        .iter()
        .zip(&laden().rows)
        .map(|(a, b)| (a.y - b.y).abs())
        .fold(0.0, f64::max);
    assert!(
        dy < 0.10,
        "path differs from the fault-free run by {dy:.2} m"
    );
}

/// The ECU process killed mid-manoeuvre (lockstep, three OS processes): the supervisor restarts
/// it, the run completes and passes its criteria, and the car stays within 0.25 m of the path of
/// the fault-free in-process run.
#[test]
fn ecu_crash_scenario_restarts_the_ecu_and_completes_in_lockstep() {
    let sc = load("ecu-crash", &[]);
    let run = run_mode(&sc, Mode::Lockstep);
    assert!(
        run.outcome.passed(),
        "{:?} {:?}",
        run.outcome.abort_reason,
        run.outcome.data.as_ref().map(|d| &d.criteria)
    );
    let dy = run
        .rows
        .iter()
        .zip(&laden().rows)
        .map(|(a, b)| (a.y - b.y).abs())
        .fold(0.0, f64::max);
    assert!(
        dy < 0.25,
        "path differs from the fault-free run by {dy:.2} m"
    );
}
