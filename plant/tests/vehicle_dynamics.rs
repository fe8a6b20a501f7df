//! The 8-DOF vehicle against the linear bicycle model (paper eq 24, docs/physics.md section 2) and
//! physical invariants. The road-wheel angle is prescribed directly (the vehicle alone), with a
//! PI speed controller holding the speed, as the "constant speed" tests require.

use plant::params::Params;
use plant::vehicle::{ix, SpeedController, Vehicle};

struct Run {
    veh: Vehicle,
    speed: SpeedController,
    target_m_s: f64,
    delta_rad: f64,
}

impl Run {
    fn new(set: &str, speed_kmh: f64) -> Self {
        Self::with_params(Params::load(set).unwrap(), speed_kmh)
    }

    fn with_params(p: Params, speed_kmh: f64) -> Self {
        let veh = Vehicle::new(&p, 0.9, speed_kmh / 3.6);
        let speed = SpeedController::new(&p.speed_control, veh.steady_drive_torque_nm());
        Self {
            veh,
            speed,
            target_m_s: speed_kmh / 3.6,
            delta_rad: 0.0,
        }
    }

    fn step_to(&mut self, delta_rad: f64, dt: f64) {
        let drive = self
            .speed
            .torque_nm(self.target_m_s, self.veh.x[ix::VX], dt);
        self.veh.step(dt, self.delta_rad, delta_rad, drive);
        self.delta_rad = delta_rad;
    }

    /// Ramp to `delta` over `ramp_s`, hold until `t_end`; calls `each` after every step.
    fn ramp_hold(
        &mut self,
        delta: f64,
        ramp_s: f64,
        t_end: f64,
        dt: f64,
        mut each: impl FnMut(&Vehicle, f64),
    ) {
        let n = (t_end / dt).round() as usize;
        for k in 1..=n {
            let t = k as f64 * dt;
            let d = delta * (t / ramp_s).min(1.0);
            self.step_to(d, dt);
            each(&self.veh, t);
        }
    }
}

fn bicycle_yaw_gain(p: &Params, v: f64) -> f64 {
    let q = &p.vehicle;
    let (cf, cr) = (
        q.axle_cornering_stiffness_front_n_rad,
        q.axle_cornering_stiffness_rear_n_rad,
    );
    let l = q.cg_to_front_axle_m + q.cg_to_rear_axle_m;
    let ku = q.mass_kg * (q.cg_to_rear_axle_m * cr - q.cg_to_front_axle_m * cf) / (l * cf * cr); // eq 64
    v / (l + ku * v * v) // eq 63/24
}

/// The bicycle model's own assumptions (paper section 2.4: no longitudinal forces; docs/physics.md
/// 1.1: tyre offsets zeroed for validation runs): rolling resistance 0, conicity/ply-steer 0.
fn bicycle_conditions(set: &str) -> Params {
    let mut p = Params::load(set).unwrap();
    p.vehicle.rolling_resistance = 0.0;
    let t = &mut p.tyre;
    (t.phy1, t.phy2, t.pvy1, t.pvy2) = (0.0, 0.0, 0.0, 0.0);
    p
}

fn steady_gain(p: &Params, kmh: f64, sw_deg: f64) -> f64 {
    let delta = (sw_deg / 17.4_f64).to_radians();
    let mut run = Run::with_params(p.clone(), kmh);
    run.ramp_hold(delta, 0.2, 6.0, 1e-3, |_, _| {});
    run.veh.x[ix::R] / delta
}

#[test]
fn steady_yaw_gain_within_one_percent_of_bicycle() {
    let cond = bicycle_conditions("unladen");
    let full = Params::load("unladen").unwrap();
    // Small steer: about 0.1 g at each speed.
    for (kmh, sw_deg) in [(30.0, 30.0), (60.0, 12.0), (100.0, 5.0)] {
        let want = bicycle_yaw_gain(&cond, kmh / 3.6);
        let gain = steady_gain(&cond, kmh, sw_deg);
        let gain_full = steady_gain(&full, kmh, sw_deg);
        eprintln!(
            "{kmh} km/h: r/delta {gain:.4} 1/s, bicycle {want:.4} ({:+.3} %); full model {:+.3} %",
            (gain / want - 1.0) * 100.0,
            (gain_full / want - 1.0) * 100.0
        );
        assert!(
            (gain / want - 1.0).abs() < 0.01,
            "{kmh} km/h: {gain} vs {want}"
        );
        // With rolling resistance and the tyre offsets, lateral load transfer adds a small
        // understeer moment (docs/model.md): never more than 2.5 %, and always understeer.
        assert!(
            gain_full < gain && gain_full / want > 0.975,
            "{kmh} km/h full model {gain_full}"
        );
    }
}

#[test]
fn step_steer_125_deg_at_30_kmh_matches_physics_section_2() {
    let mut run = Run::new("unladen", 30.0);
    let delta = (125.0_f64 / 17.4).to_radians();
    let mut peak_r = 0.0_f64;
    run.ramp_hold(delta, 0.15, 4.0, 1e-3, |v, _| {
        peak_r = peak_r.max(v.x[ix::R])
    });
    let r = run.veh.x[ix::R].to_degrees();
    let ay = run.veh.ay_m_s2;
    let beta = (run.veh.x[ix::VY] / run.veh.x[ix::VX]).atan().to_degrees();
    eprintln!(
        "step steer: r {r:.3} deg/s, ay {ay:.3} m/s^2, beta {beta:.3} deg, roll {:.3} deg",
        run.veh.x[ix::PHI].to_degrees()
    );
    assert!((r / 22.13 - 1.0).abs() < 0.01, "r_ss {r}");
    assert!((ay / 3.22 - 1.0).abs() < 0.01, "ay {ay}");
    assert!((beta - 3.15).abs() < 0.1, "beta {beta}");
    // Overdamped at 30 km/h (docs/physics.md section 2): no yaw overshoot worth the name.
    assert!(peak_r.to_degrees() < r * 1.01);
    // Speed held by the controller.
    assert!((run.veh.x[ix::VX] - 30.0 / 3.6).abs() < 0.05);
}

#[test]
fn vertical_loads_sum_to_weight_and_body_rolls_outward() {
    let p = Params::load("unladen").unwrap();
    let mg = p.vehicle.mass_kg * p.vehicle.gravity_m_s2;
    let mut run = Run::new("unladen", 80.0);
    let delta = (40.0_f64 / 17.4).to_radians();
    let mut worst = 0.0_f64;
    run.ramp_hold(delta, 0.3, 4.0, 1e-3, |v, _| {
        worst = worst.max((v.fz_n.iter().sum::<f64>() - mg).abs());
    });
    assert!(worst < 1e-9 * mg, "sum Fz - m g up to {worst} N");
    let v = &run.veh;
    assert!(v.ay_m_s2 > 3.0, "a left turn: ay {}", v.ay_m_s2);
    // Roll outward (phi > 0 = to the right in a left turn), steady phi = m_s h_s ay/(K - m_s g h_s).
    let q = &p.vehicle;
    let k = q.roll_stiffness_front_nm_rad + q.roll_stiffness_rear_nm_rad;
    let ms_hs = q.sprung_mass_kg * q.roll_arm_m;
    let phi_ss = ms_hs * v.ay_m_s2 / (k - ms_hs * q.gravity_m_s2);
    eprintln!(
        "roll {:.4} deg, analytic {:.4} deg",
        v.x[ix::PHI].to_degrees(),
        phi_ss.to_degrees()
    );
    assert!(v.x[ix::PHI] > 0.0);
    assert!((v.x[ix::PHI] / phi_ss - 1.0).abs() < 0.01);
    // Outer (right) wheels carry more load.
    assert!(v.fz_n[1] > v.fz_n[0] && v.fz_n[3] > v.fz_n[2]);
}

#[test]
fn straight_line_drift_is_negligible() {
    let mut run = Run::new("unladen", 100.0);
    run.ramp_hold(0.0, 1.0, 10.0, 1e-3, |_, _| {});
    let x = &run.veh.x;
    eprintln!(
        "drift after 10 s: y {:.3e} m, psi {:.3e} rad, vx {:.6} m/s",
        x[ix::Y],
        x[ix::PSI],
        x[ix::VX]
    );
    assert!(x[ix::Y].abs() < 1e-6 && x[ix::PSI].abs() < 1e-9 && x[ix::PHI].abs() < 1e-9);
    assert!((x[ix::VX] - 100.0 / 3.6).abs() < 1e-3);
    assert!((x[ix::X] - 10.0 * 100.0 / 3.6).abs() < 0.05);
}

#[test]
fn plus_and_minus_steer_are_mirror_images() {
    let delta = (60.0_f64 / 17.4).to_radians();
    let mut a = Run::new("laden", 100.0);
    let mut b = Run::new("laden", 100.0);
    for k in 1..=3000 {
        let d = delta * (k as f64 * 1e-3 * 2.0).min(1.0) * (k as f64 * 1e-3 * 3.0).sin();
        a.step_to(d, 1e-3);
        b.step_to(-d, 1e-3);
        let (xa, xb) = (&a.veh.x, &b.veh.x);
        for i in [ix::Y, ix::PSI, ix::VY, ix::R, ix::PHI] {
            assert!(
                (xa[i] + xb[i]).abs() <= 1e-9 * (1.0 + xa[i].abs()),
                "state {i} at step {k}: {} vs {}",
                xa[i],
                xb[i]
            );
        }
        for i in [ix::X, ix::VX] {
            assert!((xa[i] - xb[i]).abs() <= 1e-9 * (1.0 + xa[i].abs()));
        }
    }
}

#[test]
fn rk4_halving_the_step_converges() {
    // Step steer at 60 km/h, 1 ms vs 0.5 ms: the integration and load-transfer hold errors.
    let delta = (90.0_f64 / 17.4).to_radians();
    let mut a = Run::new("unladen", 60.0);
    let mut b = Run::new("unladen", 60.0);
    let mut worst_r = 0.0_f64;
    let mut worst_ay = 0.0_f64;
    let (mut ra, mut rb) = (Vec::new(), Vec::new());
    a.ramp_hold(delta, 0.15, 2.0, 1e-3, |v, _| {
        ra.push((v.x[ix::R], v.ay_m_s2))
    });
    b.ramp_hold(delta, 0.15, 2.0, 5e-4, |v, _| {
        rb.push((v.x[ix::R], v.ay_m_s2))
    });
    for (k, (r, ay)) in ra.iter().enumerate() {
        let (r2, ay2) = rb[2 * k + 1];
        worst_r = worst_r.max((r - r2).abs());
        worst_ay = worst_ay.max((ay - ay2).abs());
    }
    eprintln!("RK4 1 ms vs 0.5 ms: max |dr| {worst_r:.3e} rad/s, max |day| {worst_ay:.3e} m/s^2");
    // Stated tolerance: 1e-4 rad/s yaw rate (0.03 % of the 0.33 rad/s response) and 2.5e-3 m/s^2
    // lateral acceleration (0.05 % of 5.5 m/s^2; the one-step hold of the load transfer dominates).
    assert!(worst_r < 1e-4 && worst_ay < 2.5e-3);
}
