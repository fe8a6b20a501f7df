//! The driver arm must turn an angle target into torque that actually puts the steering wheel
//! there: on a test inertia (the SBW feel model's J_s, B_s, a centring spring and a constant
//! aligning torque), closed through the co-simulation's one-cycle delay.

use bus_types::{PlantTruth, Tick};
use driver::{Driver, DriverConfig, DriverKind};

const J: f64 = 0.042; // kg m^2, docs/physics.md S7
const B: f64 = 0.289; // N m s/rad
const K: f64 = 3.0; // N m/rad centring
const T_ALIGN: f64 = 3.0; // N m, against left steer

struct Wheel {
    angle: f64,
    rate: f64,
}

impl Wheel {
    /// 1 ms with the driver torque held, 10 semi-implicit Euler sub-steps.
    fn step(&mut self, torque: f64) {
        let h = 1e-4;
        for _ in 0..10 {
            self.rate += h * (torque - B * self.rate - K * self.angle - T_ALIGN) / J;
            self.angle += h * self.rate;
        }
    }
}

struct Trace {
    t: Vec<f64>,
    angle: Vec<f64>,
    target: Vec<f64>,
    torque: Vec<f64>,
}

fn simulate(cfg: &DriverConfig, seconds: f64) -> Trace {
    let mut d = Driver::new(cfg, 30.0 / 3.6, 3).unwrap();
    // Start in equilibrium with the aligning torque, hands off: the wheel is pushed right.
    let mut w = Wheel {
        angle: -T_ALIGN / K,
        rate: 0.0,
    };
    let mut prev: Option<PlantTruth> = None;
    let mut prev_torque = 0.0;
    let mut tr = Trace {
        t: vec![],
        angle: vec![],
        target: vec![],
        torque: vec![],
    };
    for k in 0..(seconds * 1000.0) as u64 {
        if k > 0 {
            w.step(prev_torque);
        }
        let truth = PlantTruth {
            steer_wheel_angle_rad: w.angle,
            steer_wheel_rate_rad_s: w.rate,
            ..Default::default()
        };
        let c = d.step(&Tick::step(k, 1_000_000), prev.as_ref());
        prev = Some(truth);
        prev_torque = c.driver_torque_nm;
        tr.t.push(k as f64 * 1e-3);
        tr.angle.push(w.angle);
        tr.target.push(c.steer_wheel_angle_target_rad);
        tr.torque.push(c.driver_torque_nm);
    }
    tr
}

#[test]
fn arm_tracks_a_125_deg_step_against_centring_and_aligning_torque() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::AngleStep),
        amplitude_deg: Some(125.0),
        start_s: Some(0.5),
        ramp_s: Some(0.15),
        ..Default::default()
    };
    let tr = simulate(&cfg, 2.5);
    let a = 125f64.to_radians();
    // Before the step the arm holds the wheel at centre against the aligning torque.
    let i0 = 490;
    assert!(
        tr.angle[i0].abs() < 0.5f64.to_radians(),
        "at 0.49 s angle {} deg",
        tr.angle[i0].to_degrees()
    );
    // Within 0.5 s of the end of the ramp the angle is within 1 % of the target ...
    for i in 1150..2500 {
        assert!(
            (tr.angle[i] - a).abs() < 0.01 * a,
            "t = {}: {} deg",
            tr.t[i],
            tr.angle[i].to_degrees()
        );
    }
    // ... with a human-like overshoot (below 10 %; the 0.15 s ramp saturates the 15 N m arm),
    // and the torque respects the limit.
    let peak = tr.angle.iter().cloned().fold(f64::MIN, f64::max);
    assert!(peak < 1.10 * a, "overshoot to {} deg", peak.to_degrees());
    assert!(tr.torque.iter().all(|t| t.abs() <= 15.0 + 1e-12));
    // In steady state the arm supplies exactly what the wheel needs: K a + T_align.
    let last = *tr.torque.last().unwrap();
    assert!(
        (last - (K * a + T_ALIGN)).abs() < 0.05,
        "holding torque {last}"
    );
}

#[test]
fn arm_saturates_at_its_limit_and_recovers_without_windup() {
    //! A target the limited arm cannot reach (needs 3 * 3.5 + 3 = 13.5 N m > 8 N m): the torque
    //! sits at the limit; when the target comes back the arm must follow at once, not unwind a
    //! huge integral first.
    let cfg = DriverConfig {
        kind: Some(DriverKind::AngleStep),
        amplitude_deg: Some(200.0),
        ramp_s: Some(0.1),
        hold_s: Some(1.0),
        release_s: Some(0.1),
        arm_torque_limit_nm: Some(8.0),
        ..Default::default()
    };
    let tr = simulate(&cfg, 3.0);
    assert!((tr.torque[1000] - 8.0).abs() < 1e-12);
    // 0.4 s after the release ends the wheel is back within 2 deg of centre.
    assert!(
        tr.angle[1600].abs() < 2f64.to_radians(),
        "angle {} deg",
        tr.angle[1600].to_degrees()
    );
}

#[test]
fn arm_applies_no_torque_without_a_measurement() {
    let cfg = DriverConfig {
        kind: Some(DriverKind::AngleStep),
        amplitude_deg: Some(90.0),
        ..Default::default()
    };
    let mut d = Driver::new(&cfg, 10.0, 0).unwrap();
    let c = d.step(&Tick::step(500, 1_000_000), None);
    assert_eq!(c.driver_torque_nm, 0.0);
    assert!((c.steer_wheel_angle_target_rad - 90f64.to_radians()).abs() < 1e-12);
    let bad = PlantTruth {
        steer_wheel_angle_rad: f64::NAN,
        ..Default::default()
    };
    let c = d.step(&Tick::step(501, 1_000_000), Some(&bad));
    assert_eq!(c.driver_torque_nm, 0.0);
    let bad = PlantTruth {
        x_m: f64::INFINITY,
        ..Default::default()
    };
    let cfg = DriverConfig {
        kind: Some(DriverKind::PathFollow),
        path: Some(driver::PathKind::SingleLaneChange),
        ..Default::default()
    };
    let mut d = Driver::new(&cfg, 10.0, 0).unwrap();
    let c = d.step(&Tick::step(501, 1_000_000), Some(&bad));
    assert_eq!(
        (c.driver_torque_nm, c.steer_wheel_angle_target_rad),
        (0.0, 0.0)
    );
}
