//! Test-only plant models written from the paper's equations, independent of the ECU code:
//! the steering-wheel subsystem (eq 25-35, Table 6), the front-wheel bond graph (eq 38-49 with
//! docs/physics.md F2/F3: G_r = 0.128 m, eq 41 power-conserving, -T_a), and the linear 2-DOF
//! bicycle (eq 20-24) with the aligning torque of eq 71. Each is integrated with RK4 sub-steps
//! inside the 1 ms cycle (docs/physics.md 5.3). Not the project's plant: a reference to test the
//! controllers on.
#![allow(dead_code)]

use bus_types::{faults::SensorChannel, ParticipantId, Sample, SensorFrame, SensorSample};

fn rk4<const N: usize>(x: &mut [f64; N], h: f64, f: impl Fn(&[f64; N]) -> [f64; N]) {
    let add = |a: &[f64; N], b: &[f64; N], s: f64| {
        let mut r = *a;
        for i in 0..N {
            r[i] += s * b[i];
        }
        r
    };
    let k1 = f(x);
    let k2 = f(&add(x, &k1, h / 2.0));
    let k3 = f(&add(x, &k2, h / 2.0));
    let k4 = f(&add(x, &k3, h));
    for i in 0..N {
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

/// Steering-wheel subsystem, eq 33 with Table 6; state [p14, p10, p2, q5, theta_sw].
pub struct SwPlant {
    pub x: [f64; 5],
    a: [[f64; 4]; 4],
}

pub const J_SW: f64 = 0.04;
const C_SW: f64 = 5.8e-3;
const L_SA: f64 = 2.69e-4;
const K_SB: f64 = 0.045;

impl SwPlant {
    pub fn new() -> Self {
        let (r, l, k, jsm, bsm, csm, g) = (0.1685, L_SA, K_SB, 4.8e-4, 3.4e-3, 1.59e-3, 0.49);
        let (jsw, bsw, csw) = (J_SW, 0.225, C_SW);
        let den = csw + csm * g * g;
        let a = [
            [-r / l, k / jsm, 0.0, 0.0],
            [-k / l, -bsm / jsm, 0.0, g / csw],
            [0.0, 0.0, -bsw / jsw, -1.0 / csw],
            [0.0, -g * csw / (jsm * den), csw / (jsw * den), 0.0],
        ];
        Self { x: [0.0; 5], a }
    }

    fn deriv(&self, x: &[f64; 5], v: f64, td: f64) -> [f64; 5] {
        let mut d = [0.0; 5];
        for (di, row) in d.iter_mut().zip(&self.a) {
            *di = row.iter().zip(x).map(|(a, xj)| a * xj).sum();
        }
        d[0] += v;
        d[2] += td;
        d[4] = x[2] / J_SW;
        d
    }

    /// One 1 ms period with held inputs, 20 RK4 sub-steps.
    pub fn step(&mut self, v: f64, td: f64) {
        let a = self.a;
        let me = SwPlant { x: self.x, a };
        let mut x = self.x;
        for _ in 0..20 {
            rk4(&mut x, 5e-5, |s| me.deriv(s, v, td));
        }
        self.x = x;
    }

    pub fn angle(&self) -> f64 {
        self.x[4]
    }
    pub fn rate(&self) -> f64 {
        self.x[2] / J_SW
    }
    pub fn column_torque(&self) -> f64 {
        self.x[3] / C_SW
    }
    pub fn current(&self) -> f64 {
        self.x[0] / L_SA
    }
    /// Torque the motor applies to its shaft (eq 27: -K_sb i).
    pub fn motor_torque(&self) -> f64 {
        -K_SB * self.current()
    }
}

/// Front-wheel bond graph; state [p18, p22, p29, p34, q25, q32, delta].
pub struct FwPlant {
    pub x: [f64; 7],
    pub friction_nm: f64,
}

const R_WA: f64 = 0.21;
const L_WA: f64 = 0.52e-3;
const K_WB: f64 = 0.65;
const I_W: f64 = 2.11;

impl FwPlant {
    pub fn new(friction_nm: f64) -> Self {
        Self {
            x: [0.0; 7],
            friction_nm,
        }
    }

    fn deriv(x: &[f64; 7], v: f64, ta: f64, tf0: f64) -> [f64; 7] {
        let (jwm, bwm, cwm, gmr, mr, br, ctr, btr, gr) = (
            9.8e-4, 5.7e-4, 1.29e-3, 7.367e-3, 2.0, 90.0, 6.72e-5, 40.0, 0.128,
        );
        let [p18, p22, p29, p34, q25, q32, _] = *x;
        let w = p34 / I_W;
        let tf = tf0 * (w / 0.01).tanh();
        [
            -R_WA / L_WA * p18 - K_WB / jwm * p22 + v,
            K_WB / L_WA * p18 - bwm / jwm * p22 - q25 / cwm,
            -br / mr * p29 + q25 / (gmr * cwm) - q32 / (gr * ctr),
            -btr / I_W * p34 + q32 / ctr - ta - tf,
            p22 / jwm - p29 / (gmr * mr),
            p29 / (gr * mr) - p34 / I_W,
            w,
        ]
    }

    /// One 1 ms period with held voltage and aligning torque, 20 RK4 sub-steps.
    pub fn step(&mut self, v: f64, ta: f64) {
        let tf0 = self.friction_nm;
        for _ in 0..20 {
            rk4(&mut self.x, 5e-5, |s| Self::deriv(s, v, ta, tf0));
        }
    }

    pub fn angle(&self) -> f64 {
        self.x[6]
    }
    pub fn rate(&self) -> f64 {
        self.x[3] / I_W
    }
    pub fn current(&self) -> f64 {
        self.x[0] / L_WA
    }
    pub fn motor_torque(&self) -> f64 {
        K_WB * self.current()
    }
}

/// Linear bicycle eq 20-24 at constant speed.
#[derive(Clone, Copy)]
pub struct Bicycle {
    pub m: f64,
    pub iz: f64,
    pub lf: f64,
    pub lr: f64,
    pub c: f64,
    pub v: f64,
    pub vy: f64,
    pub r: f64,
}

pub const UNLADEN: (f64, f64, f64, f64) = (1300.0, 1808.8, 1.2247, 1.4373);
pub const LADEN: (f64, f64, f64, f64) = (1600.0, 1991.0, 1.315, 1.347);

impl Bicycle {
    pub fn new(p: (f64, f64, f64, f64), v: f64) -> Self {
        Self {
            m: p.0,
            iz: p.1,
            lf: p.2,
            lr: p.3,
            c: 165_000.0,
            v,
            vy: 0.0,
            r: 0.0,
        }
    }

    /// (F_yf, F_yr) at a state and road-wheel angle.
    fn forces(&self, vy: f64, r: f64, delta: f64) -> (f64, f64) {
        (
            -self.c * ((vy + self.lf * r) / self.v - delta),
            -self.c * ((vy - self.lr * r) / self.v),
        )
    }

    /// (V_y', gamma') at the current state for a road-wheel angle (eq 20-23).
    pub fn derivatives(&self, delta: f64) -> (f64, f64) {
        let (f, r) = self.forces(self.vy, self.r, delta);
        (
            (f + r) / self.m - self.v * self.r,
            (self.lf * f - self.lr * r) / self.iz,
        )
    }

    pub fn ay(&self, delta: f64) -> f64 {
        let (f, r) = self.forces(self.vy, self.r, delta);
        (f + r) / self.m
    }

    /// Aligning torque eq 71 with t_p + t_m = 0.045 m (restoring for a left turn).
    pub fn aligning_torque(&self, delta: f64) -> f64 {
        0.045 * self.forces(self.vy, self.r, delta).0
    }

    pub fn step(&mut self, delta: f64) {
        let me = *self;
        let mut x = [self.vy, self.r];
        for _ in 0..4 {
            rk4(&mut x, 2.5e-4, |s| {
                let (f, r) = me.forces(s[0], s[1], delta);
                [
                    (f + r) / me.m - me.v * s[1],
                    (me.lf * f - me.lr * r) / me.iz,
                ]
            });
        }
        self.vy = x[0];
        self.r = x[1];
    }
}

/// The three together, as the ECU sees them.
pub struct MiniCar {
    pub sw: SwPlant,
    pub fw: FwPlant,
    pub car: Bicycle,
}

impl MiniCar {
    pub fn new(p: (f64, f64, f64, f64), speed_m_s: f64, friction_nm: f64) -> Self {
        Self {
            sw: SwPlant::new(),
            fw: FwPlant::new(friction_nm),
            car: Bicycle::new(p, speed_m_s),
        }
    }

    pub fn frame(&self) -> SensorFrame {
        let d = self.fw.angle();
        SensorFrame {
            steer_wheel_angle_rad: self.sw.angle(),
            steer_wheel_rate_rad_s: self.sw.rate(),
            column_torque_nm: self.sw.column_torque(),
            road_wheel_angle_rad: d,
            road_wheel_rate_rad_s: self.fw.rate(),
            yaw_rate_rad_s: self.car.r,
            lateral_accel_m_s2: self.car.ay(d),
            speed_m_s: self.car.v,
            aligning_torque_nm: self.car.aligning_torque(d),
            sw_motor_current_a: self.sw.current(),
            fw_motor_current_a: self.fw.current(),
            valid_mask: SensorChannel::ALL_VALID,
            actuator_status: 0,
        }
    }

    /// One period with the ECU's voltages and the driver's torque (co-simulation: the coupling
    /// road-wheel angle and aligning torque are held over the period).
    pub fn step(&mut self, v_s: f64, v_w: f64, driver_torque_nm: f64) {
        let d = self.fw.angle();
        let ta = self.car.aligning_torque(d);
        self.sw.step(v_s, driver_torque_nm);
        self.fw.step(v_w, ta);
        self.car.step(d);
    }
}

/// A sealed plant sample of cycle `k`.
pub fn sealed(frame: SensorFrame, k: u64) -> SensorSample {
    let mut s = Sample::new(frame);
    s.seal(ParticipantId::Plant, k, k, 0);
    s
}
