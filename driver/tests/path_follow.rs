//! The closed-loop driver must actually follow its path: a kinematic bicycle written here, with
//! its own steering-wheel inertia and its own copy of the path geometry (independent of the crate's
//! code), is driven through the co-simulation's cycle timing and must stay close to the centreline.

use bus_types::{PlantTruth, Tick};
use driver::{Driver, DriverConfig, DriverKind, PathKind};

const DT: f64 = 1e-3;
const SUBSTEPS: usize = 10;
const LF: f64 = 1.2247;
const LR: f64 = 1.4373;
const RATIO: f64 = 17.4;
/// Steering-wheel side as the driver feels it in SBW: the feel model's inertia, damping and a
/// centring spring (docs/physics.md S7: J_s = 0.042, B_s = 0.289, K_s up to 10).
const J_SW: f64 = 0.042;
const B_SW: f64 = 0.289;
const K_SW: f64 = 5.0;

/// Paper Table 4 (unladen) and the linear tyre of eq 23 (165 kN/rad per axle).
const MASS: f64 = 1300.0;
const IZ: f64 = 1808.8;
const C_AXLE: f64 = 165_000.0;

/// Bicycle at constant speed: kinematic (slip angle from geometry) or the linear single-track
/// model of the paper's eq 24 (lateral velocity and yaw rate states).
#[derive(Clone, Copy)]
struct Bicycle {
    x: f64,
    y: f64,
    psi: f64,
    v: f64,
    sw: f64,
    sw_rate: f64,
    dynamic: bool,
    vy: f64,
    r: f64,
}

impl Bicycle {
    fn integrate(&mut self, torque_nm: f64) {
        let h = DT / SUBSTEPS as f64;
        for _ in 0..SUBSTEPS {
            let acc = (torque_nm - B_SW * self.sw_rate - K_SW * self.sw) / J_SW;
            self.sw_rate += h * acc;
            self.sw += h * self.sw_rate;
            let delta = self.sw / RATIO;
            if self.dynamic {
                let (v, c) = (self.v, C_AXLE);
                let dvy = -(2.0 * c) / (MASS * v) * self.vy
                    - ((LF * c - LR * c) / (MASS * v) + v) * self.r
                    + c / MASS * delta;
                let dr = -(LF * c - LR * c) / (IZ * v) * self.vy
                    - (LF * LF * c + LR * LR * c) / (IZ * v) * self.r
                    + LF * c / IZ * delta;
                let (sp, cp) = self.psi.sin_cos();
                self.x += h * (v * cp - self.vy * sp);
                self.y += h * (v * sp + self.vy * cp);
                self.psi += h * self.r;
                self.vy += h * dvy;
                self.r += h * dr;
            } else {
                let beta = (LR * delta.tan() / (LF + LR)).atan();
                self.x += h * self.v * (self.psi + beta).cos();
                self.y += h * self.v * (self.psi + beta).sin();
                self.psi += h * self.v * beta.cos() * delta.tan() / (LF + LR);
            }
        }
    }
    fn truth(&self, t: f64) -> PlantTruth {
        PlantTruth {
            time_s: t,
            x_m: self.x,
            y_m: self.y,
            psi_rad: self.psi,
            vx_m_s: self.v,
            vy_m_s: self.vy,
            yaw_rate_rad_s: self.r,
            steer_wheel_angle_rad: self.sw,
            steer_wheel_rate_rad_s: self.sw_rate,
            ..Default::default()
        }
    }
}

fn smooth(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    6.0 * s.powi(5) - 15.0 * s.powi(4) + 10.0 * s.powi(3)
}

/// Runs the closed loop; returns (max |lateral error| \[m\], final |lateral error| \[m\],
/// max |SW angle| \[rad\]) with the error taken against `reference(x)`.
fn run(
    cfg: &DriverConfig,
    v: f64,
    duration_s: f64,
    reference: impl Fn(f64) -> f64,
) -> (f64, f64, f64) {
    run_with(cfg, v, duration_s, false, reference)
}

fn run_with(
    cfg: &DriverConfig,
    v: f64,
    duration_s: f64,
    dynamic: bool,
    reference: impl Fn(f64) -> f64,
) -> (f64, f64, f64) {
    let mut d = Driver::new(cfg, v, 1).unwrap();
    let mut car = Bicycle {
        x: 0.0,
        y: 0.0,
        psi: 0.0,
        v,
        sw: 0.0,
        sw_rate: 0.0,
        dynamic,
        vy: 0.0,
        r: 0.0,
    };
    let mut prev_truth: Option<PlantTruth> = None;
    let mut prev_torque = 0.0;
    let (mut max_err, mut last_err, mut max_sw) = (0.0f64, 0.0, 0.0f64);
    let n = (duration_s / DT) as u64;
    for k in 0..n {
        // Cycle k: the plant integrates over [t_{k-1}, t_k] with the command of cycle k-1, and
        // the driver answers the truth of cycle k-1 (the data flow of bus-types).
        if k > 0 {
            car.integrate(prev_torque);
        }
        let truth = car.truth(k as f64 * DT);
        let cmd = d.step(&Tick::step(k, 1_000_000), prev_truth.as_ref());
        prev_truth = Some(truth);
        prev_torque = cmd.driver_torque_nm;
        last_err = (car.y - reference(car.x)).abs();
        max_err = max_err.max(last_err);
        max_sw = max_sw.max(car.sw.abs());
    }
    (max_err, last_err, max_sw)
}

#[test]
fn single_lane_change_at_100_kmh_is_followed_within_ten_centimetres() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::PathFollow),
        path: Some(PathKind::SingleLaneChange),
        offset_m: Some(3.5),
        length_m: Some(60.0),
        start_x_m: Some(20.0),
        ..Default::default()
    };
    let v = 100.0 / 3.6;
    let (max_err, last_err, max_sw) = run(&cfg, v, 5.0, |x| 3.5 * smooth((x - 20.0) / 60.0));
    eprintln!(
        "SLC: max err {max_err:.3} m, final {last_err:.4} m, max SW {:.1} deg",
        max_sw.to_degrees()
    );
    assert!(max_err < 0.10, "max lateral error {max_err} m");
    assert!(last_err < 0.02, "final lateral error {last_err} m");
    // It really steered (a driver that does nothing would have a 3.5 m error).
    assert!(max_sw.to_degrees() > 5.0);
}

#[test]
fn iso_3888_1_double_lane_change_at_80_kmh_is_followed_within_twelve_centimetres() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::PathFollow),
        path: Some(PathKind::DoubleLaneChange),
        start_x_m: Some(10.0),
        ..Default::default()
    };
    let v = 80.0 / 3.6;
    // Path written again from docs/driver.md: sections 15/30/25/25/15/15 m from x = 10 m, shifts
    // of 50 m (from x = 15) and 41.67 m (from x = 71.67), offset 3.5 m.
    let reference = |x: f64| {
        3.5 * (smooth((x - 15.0) / 50.0) - smooth((x - (80.0 - 25.0 / 3.0)) / (125.0 / 3.0)))
    };
    let (max_err, last_err, _) = run(&cfg, v, 7.0, reference);
    eprintln!("DLC: max err {max_err:.3} m, final {last_err:.4} m");
    assert!(max_err < 0.12, "max lateral error {max_err} m");
    assert!(last_err < 0.02, "final lateral error {last_err} m");
}

#[test]
fn a_car_that_starts_off_the_path_converges_onto_it() {
    //! Pure pursuit with an initial 1 m offset on a straight path: the error must decay, not grow.
    let cfg = DriverConfig {
        kind: Some(DriverKind::PathFollow),
        path: Some(PathKind::SingleLaneChange),
        offset_m: Some(1.0),
        length_m: Some(1.0),
        start_x_m: Some(-10.0),
        ..Default::default()
    };
    let (_, last_err, _) = run(&cfg, 100.0 / 3.6, 6.0, |_| 1.0);
    assert!(last_err < 0.02, "final lateral error {last_err} m");
}

#[test]
fn single_lane_change_on_the_linear_single_track_model_stays_stable_and_close() {
    //! The paper's linear bicycle (eq 24, unladen) adds tyre and yaw lag the pure-pursuit law does
    //! not model: the closed loop must stay stable and within 0.3 m, and settle on the new lane.
    let cfg = DriverConfig {
        kind: Some(DriverKind::PathFollow),
        path: Some(PathKind::SingleLaneChange),
        ..Default::default()
    };
    let (max_err, last_err, _) = run_with(&cfg, 100.0 / 3.6, 6.0, true, |x| {
        3.5 * smooth((x - 20.0) / 60.0)
    });
    eprintln!("SLC dynamic: max err {max_err:.3} m, final {last_err:.4} m");
    assert!(max_err < 0.3, "max lateral error {max_err} m");
    assert!(last_err < 0.03, "final lateral error {last_err} m");
}
