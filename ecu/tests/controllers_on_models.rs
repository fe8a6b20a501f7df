//! Each controller against its own law on an independent model of the plant it controls
//! (tests/common: Table 6 steering wheel, bond-graph front wheel, 2-DOF bicycle), and the whole
//! ECU in a lane change on those models.

mod common;

use bus_types::Tick;
use common::*;
use ecu::config::{FrontWheelConfig, ReferenceConfig, SteerSource, SwPidConfig, VySource};
use ecu::fw_smc::{CommandFilter, FrontWheelSmc, FwSmcInput};

use ecu::reference::{DriverTorqueEstimator, SteerFeelModel};
use ecu::sw_pid::SteerWheelPid;
use ecu::{Ecu, EcuConfig};

/// The test plant reproduces Table 3's DC gains (docs/physics.md 5.1): omega/v_s = -1.8845,
/// omega/T_d = 3.4576 (rad/s per V, per N m). Guards the reference model itself.
#[test]
fn steering_wheel_test_plant_matches_table_3_dc_gains() {
    let mut p = SwPlant::new();
    for _ in 0..4000 {
        p.step(1.0, 0.0);
    }
    assert!(
        (p.rate() - (-6.90626e8 / 3.66476e8)).abs() < 1e-3,
        "{}",
        p.rate()
    );
    let mut p = SwPlant::new();
    for _ in 0..4000 {
        p.step(0.0, 1.0);
    }
    assert!(
        (p.rate() - 1.26715e9 / 3.66476e8).abs() < 1e-3,
        "{}",
        p.rate()
    );
}

/// The steering feel: on the Table 6 steering wheel, driven by the driver torque, the PID
/// (with its feedforward) makes the wheel follow delta_sd, and delta_sd — computed by the ECU
/// from the column torque it measures — moves like eq 69 driven by the driver's torque
/// J_s x'' + B_s x' + K_s x = T_d, integrated here independently. Lane-change-like torque
/// (0.5 Hz, 1 N m sine) then a held 0.6 N m (integral action). Voltage within +/-12 V.
#[test]
fn sw_pid_gives_the_feel_of_the_reference_model() {
    let rc = ReferenceConfig::default();
    let mut feel = SteerFeelModel::new(&rc, 1e-3);
    let mut est = DriverTorqueEstimator::new(&rc);
    let mut pid = SteerWheelPid::new(&SwPidConfig::default());
    let mut p = SwPlant::new();
    let (js, bs, ks) = (rc.inertia_kg_m2, rc.damping_nm_s_rad, rc.stiffness_nm_rad);
    let mut ideal = [0.0f64, 0.0f64];
    let (mut worst_follow, mut worst_feel, mut peak, mut vmax) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let td_at = |t: f64| {
        if t < 2.0 {
            (std::f64::consts::PI * t).sin()
        } else {
            0.6
        }
    };
    for k in 0..6000 {
        let t = k as f64 * 1e-3;
        let td_hat = est.estimate(p.column_torque(), Some(p.rate()), 1e-3);
        let (r, _) = feel.step(td_hat, 0.0);
        let hold = feel.holding_torque_nm(0.0);
        let v = pid.step(r, p.angle(), hold, 1e-3).voltage_v;
        vmax = vmax.max(v.abs());
        p.step(v, td_at(t));
        // eq 69 under the true driver torque, RK4 at 0.1 ms
        for j in 0..10 {
            let h = 1e-4;
            let tt = t + j as f64 * h;
            let f = |x: [f64; 2], tq: f64| [x[1], (tq - bs * x[1] - ks * x[0]) / js];
            let k1 = f(ideal, td_at(tt));
            let k2 = f(
                [ideal[0] + h / 2.0 * k1[0], ideal[1] + h / 2.0 * k1[1]],
                td_at(tt + h / 2.0),
            );
            let k3 = f(
                [ideal[0] + h / 2.0 * k2[0], ideal[1] + h / 2.0 * k2[1]],
                td_at(tt + h / 2.0),
            );
            let k4 = f([ideal[0] + h * k3[0], ideal[1] + h * k3[1]], td_at(tt + h));
            ideal[0] += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]);
            ideal[1] += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]);
        }
        worst_follow = worst_follow.max((p.angle() - r).abs());
        worst_feel = worst_feel.max((p.angle() - ideal[0]).abs());
        peak = peak.max(ideal[0].abs());
    }
    let expected = 0.6 / ks;
    println!(
        "sw feel: follow err {worst_follow:.4} rad, feel err {worst_feel:.4} rad of peak {peak:.3}; final {:.4} vs {expected:.4}; vmax {vmax:.2} V",
        p.angle()
    );
    assert!(
        worst_follow < 0.02 * peak,
        "follow {worst_follow} peak {peak}"
    );
    assert!(worst_feel < 0.05 * peak, "feel {worst_feel} peak {peak}");
    assert!((p.angle() - expected).abs() < 0.005 * expected);
    assert!(vmax <= 12.0);
}

/// Result of a front-wheel run.
struct FwRun {
    /// Time for |S| to first reach phi_2 from S0 = -lambda_2 * 0.03 \[s\].
    reach_s: f64,
    /// Max |S| / phi_2 during the first 0.44 s after reaching (tie-rod ringing).
    s_ratio_settling: f64,
    /// Max |S| / phi_2 while tracking the smooth command (t >= 0.5 s).
    s_ratio_tracking: f64,
    /// Max angle error while tracking \[rad\].
    err_tracking: f64,
    vmax: f64,
    torque_max: f64,
}

/// Runs the front-wheel SMC on a plant: 0.5 s of reaching a held 0.03 rad from rest (no
/// command filter: S starts at -lambda_2 0.03), then 2.5 s of a smooth 0.5 Hz cosine of 0.03 rad
/// amplitude through the command filter, with a restoring aligning torque of 3000 N m/rad
/// (eq 71 magnitude at speed) that the SMC measures.
fn fw_run(cfg: &FrontWheelConfig, plant: &mut dyn FnMut(f64, f64) -> (f64, f64, f64)) -> FwRun {
    let smc = FrontWheelSmc::new(cfg);
    let mut filt = CommandFilter::new(cfg);
    let phi = smc.boundary_layer_rad_s();
    let mut r = FwRun {
        reach_s: f64::NAN,
        s_ratio_settling: 0.0,
        s_ratio_tracking: 0.0,
        err_tracking: 0.0,
        vmax: 0.0,
        torque_max: 0.0,
    };
    filt.reset_to(0.03, 0.0);
    let (mut angle, mut rate, _) = plant(0.0, 0.0);
    for k in 0..3000 {
        let t = k as f64 * 1e-3;
        let (d, dr, dd) = if t < 0.5 {
            (0.03, 0.0, 0.0)
        } else {
            filt.step(0.03 * (std::f64::consts::PI * (t - 0.5)).cos(), 1e-3)
        };
        let ta = 3000.0 * angle;
        let o = smc.step(&FwSmcInput {
            angle_rad: angle,
            rate_rad_s: rate,
            aligning_torque_nm: ta,
            ref_angle_rad: d,
            ref_rate_rad_s: dr,
            ref_accel_rad_s2: dd,
        });
        r.vmax = r.vmax.max(o.voltage_v.abs());
        let s_ratio = o.surface_rad_s.abs() / phi;
        if r.reach_s.is_nan() && s_ratio <= 1.0 {
            r.reach_s = t;
        }
        if t >= 0.5 {
            r.s_ratio_tracking = r.s_ratio_tracking.max(s_ratio);
            r.err_tracking = r.err_tracking.max((angle - d).abs());
        } else if !r.reach_s.is_nan() {
            r.s_ratio_settling = r.s_ratio_settling.max(s_ratio);
        }
        let (a, w, torque) = plant(o.voltage_v, ta);
        angle = a;
        rate = w;
        r.torque_max = r.torque_max.max(torque.abs());
    }
    r
}

fn bond_graph(friction_nm: f64) -> impl FnMut(f64, f64) -> (f64, f64, f64) {
    let mut p = FwPlant::new(friction_nm);
    move |v, ta| {
        if v != 0.0 || ta != 0.0 {
            p.step(v, ta);
        }
        (p.angle(), p.rate(), p.motor_torque())
    }
}

/// The SMC's own design model, written here from eq 72-75 with F6 (rigid, no inductance):
/// J_w d'' + B_w d' + T_f = r_s K kappa i - T_a, i = (v - K r_s d')/R, with a kingpin friction
/// of 20 N m (8.2 rad/s^2, inside the bound F) that the SMC does not know. Explicit Euler at
/// 0.05 ms.
fn design_model(cfg: &FrontWheelConfig) -> impl FnMut(f64, f64) -> (f64, f64, f64) {
    let (rs, j, b, kap, k, r) = (
        cfg.steer_ratio,
        cfg.inertia_kg_m2,
        cfg.damping_nm_s_rad,
        cfg.motor_efficiency,
        cfg.motor_constant_nm_a,
        cfg.armature_resistance_ohm,
    );
    let (mut d, mut w, mut first) = (0.0f64, 0.0f64, true);
    move |v, ta| {
        let mut torque = 0.0;
        if !first {
            for _ in 0..20 {
                let i = (v - k * rs * w) / r;
                torque = k * kap * i;
                let acc = (rs * torque - b * w - 20.0 * (w / 0.01).tanh() - ta) / j;
                d += 5e-5 * w;
                w += 5e-5 * acc;
            }
        }
        first = false;
        (d, w, torque)
    }
}

/// On its own design model with an unknown but bounded disturbance, the SMC does exactly
/// what eq 83-89 promise: S reaches the boundary layer within |S0|/eta and never leaves it,
/// and the tracking error stays below phi_2/lambda_2.
#[test]
fn fw_smc_on_its_design_model_reaches_and_stays_in_the_boundary_layer() {
    let cfg = FrontWheelConfig::default();
    let r = fw_run(&cfg, &mut design_model(&cfg));
    println!(
        "fw smc, design model: reach {:.3} s, max|S|/phi settling {:.2} tracking {:.2}, err {:.5} rad",
        r.reach_s, r.s_ratio_settling, r.s_ratio_tracking, r.err_tracking
    );
    assert!(
        r.reach_s < cfg.lambda_2_s * 0.03 / cfg.eta_rad_s2,
        "reaching took {} s",
        r.reach_s
    );
    assert!(r.s_ratio_settling <= 1.0 && r.s_ratio_tracking <= 1.0);
    assert!(r.err_tracking <= cfg.phi_2_rad_s / cfg.lambda_2_s);
}

/// On the 6-state bond graph (tie-rod mode at 13 Hz and motor inductance that the SMC's model
/// ignores) with 10 N m of unknown kingpin friction: S reaches the layer as fast; the violent
/// reaching from a 0.03 rad step rings the tie-rod mode and S overshoots the layer briefly
/// (bounded here at 1.5 phi_2); on a smooth command S stays inside and the error below
/// phi_2/lambda_2. Voltage and motor torque respect +/-42 V and 15 N m.
#[test]
fn fw_smc_on_the_bond_graph_reaches_and_stays_in_the_boundary_layer() {
    let cfg = FrontWheelConfig::default();
    let r = fw_run(&cfg, &mut bond_graph(10.0));
    println!(
        "fw smc, bond graph: reach {:.3} s, max|S|/phi settling {:.2} tracking {:.2}, err {:.5} rad, vmax {:.1} V, torque {:.2} N m",
        r.reach_s, r.s_ratio_settling, r.s_ratio_tracking, r.err_tracking, r.vmax, r.torque_max
    );
    assert!(
        r.reach_s < cfg.lambda_2_s * 0.03 / cfg.eta_rad_s2,
        "reaching took {} s",
        r.reach_s
    );
    assert!(r.s_ratio_settling <= 1.5);
    assert!(
        r.s_ratio_tracking <= 1.0,
        "left the layer: {}",
        r.s_ratio_tracking
    );
    assert!(r.err_tracking <= cfg.phi_2_rad_s / cfg.lambda_2_s);
    assert!(r.vmax <= 42.0);
    // The current limit acts through the voltage; the inductance (2.5 ms) allows a small overshoot.
    assert!(r.torque_max <= 15.0 * 1.05, "motor torque {}", r.torque_max);
}

/// Friction beyond the SMC's bound F (77 N m, eq 76 as printed, against F ~ 49 N m equivalent)
/// voids the guarantee but the error stays bounded; told the friction (front_wheel.
/// friction_torque_nm), the SMC is back inside its layer.
#[test]
fn fw_smc_beyond_its_uncertainty_bound_and_with_the_friction_known() {
    let unknown = fw_run(&FrontWheelConfig::default(), &mut bond_graph(77.0));
    let known_cfg = FrontWheelConfig {
        friction_torque_nm: 77.0,
        ..Default::default()
    };
    let known = fw_run(&known_cfg, &mut bond_graph(77.0));
    println!(
        "fw smc, 77 N m friction: unknown err {:.4} rad (|S|/phi {:.2}), known err {:.4} rad (|S|/phi {:.2})",
        unknown.err_tracking, unknown.s_ratio_tracking, known.err_tracking, known.s_ratio_tracking
    );
    assert!(unknown.err_tracking < 0.05 && unknown.vmax <= 42.0);
    assert!(known.err_tracking <= known_cfg.phi_2_rad_s / known_cfg.lambda_2_s);
    assert!(known.s_ratio_tracking <= 1.0);
}

/// The AFS law (designed on the nominal car) against the laden bicycle written in tests/common:
/// for every state of a lane-change envelope with |S| > phi_1, the Lyapunov derivative
/// S S' (S' from the test model, the law's delta applied) is negative; and from a 0.2 rad/s
/// yaw error with the true V_y, S reaches the layer and stays in it.
#[test]
fn afs_lyapunov_derivative_is_negative_on_the_laden_bicycle() {
    use ecu::afs::{Afs, AfsInput};
    use ecu::config::{AfsConfig, VehicleCalibration};
    let c = AfsConfig::default();
    let afs = Afs::new(&VehicleCalibration::default(), &c);
    let v = 100.0 / 3.6;
    let mut checked = 0;
    for p in [UNLADEN, LADEN] {
        for ivy in -4..=4 {
            for ig in -6..=6 {
                for igd in -6..=6 {
                    for igdd in [-0.5, 0.0, 0.5] {
                        let mut car = Bicycle::new(p, v);
                        car.vy = 0.125 * ivy as f64;
                        car.r = 0.05 * ig as f64;
                        let gd = 0.05 * igd as f64;
                        let s = car.r - gd;
                        if s.abs() <= c.phi_1_rad_s {
                            continue;
                        }
                        let o = afs.evaluate(&AfsInput {
                            yaw_rate_rad_s: car.r,
                            yaw_rate_ref_rad_s: gd,
                            yaw_accel_ref_rad_s2: igdd,
                            lateral_velocity_m_s: car.vy,
                            speed_m_s: v,
                            driver_angle_rad: gd / 8.8,
                            angle_limit_rad: 0.61,
                        });
                        if o.limited {
                            continue; // authority limit: the law is not applied as designed
                        }
                        let (_, r_dot) = car.derivatives(o.road_wheel_angle_rad);
                        let s_dot = r_dot - igdd;
                        assert!(
                            s * s_dot < 0.0,
                            "S {s} S' {s_dot} vy {} r {}",
                            car.vy,
                            car.r
                        );
                        checked += 1;
                    }
                }
            }
        }
    }
    assert!(checked > 3000, "{checked}");
    // Reaching: ideal actuator (the law's delta applied over the next 1 ms).
    let mut car = Bicycle::new(LADEN, v);
    let gd = 0.2;
    let mut reached = None;
    for k in 0..1000 {
        let o = afs.evaluate(&AfsInput {
            yaw_rate_rad_s: car.r,
            yaw_rate_ref_rad_s: gd,
            yaw_accel_ref_rad_s2: 0.0,
            lateral_velocity_m_s: car.vy,
            speed_m_s: v,
            driver_angle_rad: gd / 8.8,
            angle_limit_rad: 0.61,
        });
        let s = car.r - gd;
        match reached {
            None if s.abs() <= c.phi_1_rad_s => reached = Some(k),
            Some(_) => assert!(s.abs() <= c.phi_1_rad_s, "left the layer at {k}: S {s}"),
            None => {}
        }
        car.step(o.road_wheel_angle_rad);
    }
    let k = reached.expect("never reached the layer");
    println!("afs reaching on the laden bicycle: {k} ms from S0 = -0.2 rad/s");
    // no slower than the reaching law's worst case |S0| / beta_1 (with lambda_1 far faster)
    assert!((k as f64) * 1e-3 < 0.2 / c.beta_1_rad_s2);
}

struct LaneChange {
    rms_yaw_err: f64,
    peak_yaw_ref: f64,
    yaw: Vec<f64>,
    worst_sw_follow: f64,
    max_sw_torque: f64,
    max_fw_torque: f64,
    max_ay: f64,
    max_vy_err: f64,
}

fn lane_change(cfg: &EcuConfig, p: (f64, f64, f64, f64)) -> LaneChange {
    let mut ecu = Ecu::new(cfg).unwrap();
    let mut car = MiniCar::new(p, 100.0 / 3.6, 5.0);
    let mut out = LaneChange {
        rms_yaw_err: 0.0,
        peak_yaw_ref: 0.0,
        yaw: Vec::new(),
        worst_sw_follow: 0.0,
        max_sw_torque: 0.0,
        max_fw_torque: 0.0,
        max_ay: 0.0,
        max_vy_err: 0.0,
    };
    let n = 5000;
    let mut sum = 0.0;
    for k in 0..n {
        let t = k as f64 * 1e-3;
        let frame = car.frame();
        let cmd = ecu.step(
            &Tick::step(k as u64, 1_000_000),
            Some(&sealed(frame, k as u64)),
        );
        // Driver: one 0.5 Hz sine of torque, 0.8 N m, for 2 s (a single lane change).
        let td = if t < 2.0 {
            0.8 * (std::f64::consts::PI * t).sin()
        } else {
            0.0
        };
        let e = frame.yaw_rate_rad_s - cmd.yaw_rate_ref_rad_s;
        sum += e * e;
        out.peak_yaw_ref = out.peak_yaw_ref.max(cmd.yaw_rate_ref_rad_s.abs());
        out.yaw.push(frame.yaw_rate_rad_s);
        out.worst_sw_follow = out
            .worst_sw_follow
            .max((frame.steer_wheel_angle_rad - cmd.steer_wheel_angle_ref_rad).abs());
        out.max_ay = out.max_ay.max(frame.lateral_accel_m_s2.abs());
        out.max_vy_err = out
            .max_vy_err
            .max((cmd.lateral_velocity_est_m_s - car.car.vy).abs());
        car.step(cmd.sw_motor_voltage_v, cmd.fw_motor_voltage_v, td);
        out.max_sw_torque = out.max_sw_torque.max(car.sw.motor_torque().abs());
        out.max_fw_torque = out.max_fw_torque.max(car.fw.motor_torque().abs());
    }
    out.rms_yaw_err = (sum / n as f64).sqrt();
    out
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The paper's claim on linear models: with the AFS (designed on the unladen car) the laden and
/// unladen cars' yaw rates nearly coincide and track gamma_d; without AFS the laden car tracks
/// worse. The wheel follows its reference and both motors stay inside their ratings
/// (0.5 N m steering-wheel motor, 15 N m front-wheel motor).
#[test]
fn lane_change_on_linear_models_tracks_and_is_robust_to_load() {
    let afs = EcuConfig::default();
    let sbw = EcuConfig {
        mode: "sbw".into(),
        ..Default::default()
    };
    let afs_unladen = lane_change(&afs, UNLADEN);
    let afs_laden = lane_change(&afs, LADEN);
    let sbw_unladen = lane_change(&sbw, UNLADEN);
    let sbw_laden = lane_change(&sbw, LADEN);
    for (name, r) in [
        ("afs unladen", &afs_unladen),
        ("afs laden", &afs_laden),
        ("sbw unladen", &sbw_unladen),
        ("sbw laden", &sbw_laden),
    ] {
        println!(
            "{name}: rms yaw err {:.3} deg/s of peak ref {:.2} deg/s; max ay {:.2} m/s2; sw follow {:.4} rad; T_sw {:.3} N m; T_fw {:.2} N m; vy err {:.3} m/s",
            r.rms_yaw_err.to_degrees(),
            r.peak_yaw_ref.to_degrees(),
            r.max_ay,
            r.worst_sw_follow,
            r.max_sw_torque,
            r.max_fw_torque,
            r.max_vy_err
        );
    }
    let afs_spread = max_diff(&afs_laden.yaw, &afs_unladen.yaw);
    let sbw_spread = max_diff(&sbw_laden.yaw, &sbw_unladen.yaw);
    println!(
        "laden-unladen max yaw difference: afs {:.3} deg/s, sbw {:.3} deg/s",
        afs_spread.to_degrees(),
        sbw_spread.to_degrees()
    );
    assert!(
        afs_laden.peak_yaw_ref.to_degrees() > 7.0,
        "manoeuvre too gentle"
    );
    // The residual is mostly the 40 ms lag of the road-wheel command filter (gamma_d is a
    // steady-state gain, instantaneous in delta_f).
    assert!(afs_laden.rms_yaw_err < 0.07 * afs_laden.peak_yaw_ref);
    assert!(afs_laden.rms_yaw_err < 0.5 * sbw_laden.rms_yaw_err);
    assert!(afs_spread < 0.5 * sbw_spread);
    for r in [&afs_unladen, &afs_laden, &sbw_unladen, &sbw_laden] {
        assert!(r.worst_sw_follow < 0.005, "sw follow {}", r.worst_sw_follow);
    }
    // Ratings for the paper's system; without AFS the car reaches a higher a_y for the same
    // driver torque, so the feel model asks for more holding torque (reported above).
    for r in [&afs_unladen, &afs_laden] {
        assert!(r.max_sw_torque <= 0.5, "sw motor {}", r.max_sw_torque);
        assert!(
            r.max_fw_torque <= 15.0 * 1.05,
            "fw motor {}",
            r.max_fw_torque
        );
    }
}

/// The measured-angle source of delta_f (`reference.steer_source = "measured"`) works as well:
/// the wheel follows delta_sd so closely that both give the same yaw tracking.
#[test]
fn lane_change_with_the_measured_steering_angle_as_source() {
    let mut cfg = EcuConfig::default();
    cfg.reference.steer_source = SteerSource::Measured;
    let r = lane_change(&cfg, LADEN);
    println!(
        "measured source, laden: rms yaw err {:.3} deg/s of peak {:.2}",
        r.rms_yaw_err.to_degrees(),
        r.peak_yaw_ref.to_degrees()
    );
    assert!(r.rms_yaw_err < 0.07 * r.peak_yaw_ref);
}

/// How much the AFS depends on the V_y estimate: the same lane change with V_y = 0 in the law
/// instead of the observer. On the laden car the nominal a21 is wrong anyway (l_f C_f - l_r C_r
/// is 6.6x smaller laden), so the estimate matters little; the test bounds the difference.
#[test]
fn afs_dependence_on_the_lateral_velocity_estimate() {
    let mut zero_cfg = EcuConfig::default();
    zero_cfg.afs.lateral_velocity_source = VySource::Zero;
    for (name, p) in [("unladen", UNLADEN), ("laden", LADEN)] {
        let obs = lane_change(&EcuConfig::default(), p);
        let zero = lane_change(&zero_cfg, p);
        println!(
            "{name} rms yaw err: observer {:.3} deg/s (max vy err {:.3} m/s), vy = 0: {:.3} deg/s",
            obs.rms_yaw_err.to_degrees(),
            obs.max_vy_err,
            zero.rms_yaw_err.to_degrees()
        );
        assert!(obs.max_vy_err < 0.2);
        assert!((obs.rms_yaw_err - zero.rms_yaw_err).abs() < 0.02 * obs.peak_yaw_ref);
    }
}
