//! The paper's 8-DOF vehicle (section 2, eq 1-18): longitudinal, lateral, yaw and roll motion of
//! the body and the spin of four wheels, with PAC2002 tyres; plus the planar position.
//!
//! Resolutions of the paper's errors (docs/physics.md section 6), as implemented:
//! * Wheel numbering FL, FR, RL, RR, ISO axes (x forward, y left, z up) (V6).
//! * Eq 1 (V1): `m (vx' - r vy) + m_s h_s (r' phi + 2 r phi') = sum Fx`.
//! * Eq 2 as printed, `m (vy' + r vx) - m_s h_s phi'' = sum Fy`, and eq 4 with the coupling sign
//!   that makes the mass matrix symmetric (V2): `I_xx phi'' - m_s h_s (vy' + vx r) - I_xz r' =
//!   sum Mx`, so the body rolls outward (phi > 0 = roll to the right) in a left turn.
//! * Eq 8 with the roll angle (V3): `sum Mx = m_s g h_s sin(phi) - (K_f + K_r) phi - (C_f + C_r) phi'`.
//! * Eq 7 as printed: the tyre aligning moments are not in the yaw balance (V7, optional there);
//!   they act on the steering through T_a. This keeps the linear range on the bicycle model.
//! * Eq 9 (V6): `M_zc = (d/2) [(Fx_FR + Fx_RR) - (Fx_FL + Fx_RL)]`, from `sum (x_i Fy_i - y_i Fx_i)`.
//! * Eq 13-16 (V4, V5 option (a)): quasi-static load transfer with the total CG height only,
//!   `Fz = static -/+ m a_x h/(2l) -/+ m a_y h l_{r,f}/(l d)` (left wheels lose load for a_y > 0),
//!   without the roll-stiffness term that double counts; so `sum Fz = m g` exactly. The
//!   algebraic loop Fz <-> a is broken with the accelerations `sum F/m` of the last RK4 stage of
//!   the previous step (docs/physics.md 5.3), and the loads are held over a step.
//! * Eq 17 (V8): wheel-frame force, `I_w w' = T_drive - R_w Fxw - f_r Fz R_w w/sqrt(w^2 + 1)`
//!   (w in rad/s: a smooth sgn 1 rad/s wide for the rolling-resistance torque, eq 18). Drive torque on the front wheels only
//!   (FWD), split equally, from the PI speed controller in `crate::Plant`.
//! * Slip (V9): `kappa = (R_w w - Vxw)/max(|Vxw|, eps)`, `alpha = atan2(Vyw, |Vxw|)` in the wheel
//!   frame, with eps = `low_speed_slip_floor_m_s`; the same road-wheel angle on both fronts.
//!
//! Integration: classical RK4 over the cycle, with the road-wheel angle interpolated linearly
//! between its values at the start and end of the step (the steering subsystems are stepped
//! first). The derivative evaluates the four corners as lanes (`crate::lanes`): one AVX register
//! when the CPU has AVX2 (detected once, in [`Vehicle::new`]; the whole step then runs in a
//! function compiled for AVX), two SSE2 registers otherwise. Tests check both against the
//! one-wheel-at-a-time formulation, and whole steps of the two paths against each other, bit
//! for bit.

#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
use crate::lanes::Avx;
use crate::lanes::{Base, Isa, Lanes, F4};
use crate::params::Params;
use crate::tyre::{Axle, LoadedTyres4, Side, Tyre, TyreSet4};
use nalgebra::{Matrix3, SVector, Vector3};

/// Front left.
pub const FL: usize = 0;
/// Front right.
pub const FR: usize = 1;
/// Rear left.
pub const RL: usize = 2;
/// Rear right.
pub const RR: usize = 3;

/// Number of vehicle states.
pub const NX: usize = 12;
/// State indices.
pub mod ix {
    /// Global x of the CG \[m\].
    pub const X: usize = 0;
    /// Global y of the CG \[m\].
    pub const Y: usize = 1;
    /// Heading \[rad\].
    pub const PSI: usize = 2;
    /// Body longitudinal velocity [m/s].
    pub const VX: usize = 3;
    /// Body lateral velocity [m/s].
    pub const VY: usize = 4;
    /// Yaw rate [rad/s].
    pub const R: usize = 5;
    /// Roll angle \[rad\].
    pub const PHI: usize = 6;
    /// Roll rate [rad/s].
    pub const PHI_DOT: usize = 7;
    /// Wheel spin rates FL, FR, RL, RR [rad/s].
    pub const OMEGA: usize = 8;
}

/// State vector type.
pub type State = SVector<f64, NX>;

/// Per-wheel and whole-car quantities at one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Forces {
    /// Body-frame force sums \[N\].
    pub sum_fx_n: f64,
    /// Body-frame lateral force sum \[N\].
    pub sum_fy_n: f64,
    /// Yaw moment [N m].
    pub sum_mz_nm: f64,
    /// Wheel-frame tyre forces \[N\].
    pub fxw_n: [f64; 4],
    /// Wheel-frame lateral forces \[N\].
    pub fyw_n: [f64; 4],
    /// Slip ratios [-].
    pub kappa: [f64; 4],
    /// Slip angles \[rad\].
    pub alpha_rad: [f64; 4],
}

/// The vehicle.
#[derive(Debug, Clone, Copy)]
pub struct Vehicle {
    m: f64,
    ms_hs: f64,
    ms_g_hs: f64,
    roll_k: f64,
    roll_c: f64,
    lf: f64,
    lr: f64,
    half_track: f64,
    h: f64,
    g: f64,
    iw: f64,
    rw: f64,
    fr: f64,
    eps: f64,
    inv_mass3: Matrix3<f64>,
    /// The four tyres' load-independent coefficients, as lanes.
    tyre_set: TyreSet4,
    /// The tyres at the loads of the current step, as lanes.
    loaded4: LoadedTyres4,
    /// Per wheel `f_r max(Fz, 0) R_w` of the held loads [N m] (rolling-resistance torque
    /// before the smooth sign).
    roll_torque_coef: F4,
    /// Corner positions FL, FR, RL, RR in the body frame, x and y \[m\].
    corner_x_m: F4,
    corner_y_m: F4,
    mechanical_trail_m: f64,
    /// State (see [`ix`]). Read freely; to change it use [`Vehicle::set_state`] or call
    /// [`Vehicle::state_changed`] afterwards (the cached first RK4 stage depends on it).
    pub x: State,
    /// Vertical loads used in the current step \[N\].
    pub fz_n: [f64; 4],
    /// `sum Fx / m`, `sum Fy / m` of the last RK4 stage of the last step [m/s^2]: the
    /// accelerations the vertical loads of the next step are computed from.
    pub accel_hold_m_s2: (f64, f64),
    /// Forces at the end of the last step.
    pub forces: Forces,
    /// Lateral acceleration `vy' + r vx` at the end of the last step [m/s^2].
    pub ay_m_s2: f64,
    /// Longitudinal acceleration `vx' - r vy` at the end of the last step [m/s^2].
    pub ax_m_s2: f64,
    /// Kingpin aligning torque of both front tyres `sum (t_m Fy - Mz)` [N m], > 0 restoring
    /// for a left turn.
    pub aligning_torque_nm: f64,
    /// Derivative at the current state (first-same-as-last: the next step's first RK4 stage),
    /// with the road-wheel angle and drive torque it was evaluated with.
    fsal: (State, f64, f64),
    /// AVX lanes for the step when the CPU has them (detected once, at construction); the
    /// baseline lanes otherwise. Both give the same bits.
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    avx: Option<Avx>,
}

impl Vehicle {
    /// Builds the vehicle in straight-line steady state at `speed_m_s` on friction `mu`: wheel
    /// speeds solved so each tyre carries the force of steady rolling (drive torque
    /// `f_r m g R_w` on the front axle, see [`Vehicle::steady_drive_torque_nm`]).
    pub fn new(p: &Params, mu: f64, speed_m_s: f64) -> Self {
        let v = &p.vehicle;
        let tyre = |axle, side| Tyre::of_vehicle(p, axle, side, mu);
        let tyres = [
            tyre(Axle::Front, Side::Left),
            tyre(Axle::Front, Side::Right),
            tyre(Axle::Rear, Side::Left),
            tyre(Axle::Rear, Side::Right),
        ];
        let ms_hs = v.sprung_mass_kg * v.roll_arm_m;
        #[rustfmt::skip]
        let m3 = Matrix3::new(
            v.mass_kg, 0.0, -ms_hs,
            0.0, v.yaw_inertia_kg_m2, -v.roll_yaw_product_kg_m2,
            -ms_hs, -v.roll_yaw_product_kg_m2, v.roll_inertia_kg_m2,
        );
        let mut veh = Self {
            m: v.mass_kg,
            ms_hs,
            ms_g_hs: ms_hs * v.gravity_m_s2,
            roll_k: v.roll_stiffness_front_nm_rad + v.roll_stiffness_rear_nm_rad,
            roll_c: v.roll_damping_front_nms_rad + v.roll_damping_rear_nms_rad,
            lf: v.cg_to_front_axle_m,
            lr: v.cg_to_rear_axle_m,
            half_track: 0.5 * v.track_m,
            h: v.cg_height_m,
            g: v.gravity_m_s2,
            iw: v.wheel_spin_inertia_kg_m2,
            rw: v.wheel_radius_m,
            fr: v.rolling_resistance,
            eps: v.low_speed_slip_floor_m_s,
            // Validation guarantees positive inertias and K > m_s g h_s; the block is positive
            // definite for any real vehicle, so the inverse exists.
            inv_mass3: m3.try_inverse().unwrap_or_else(Matrix3::zeros),
            tyre_set: TyreSet4::new(&tyres, 0.0),
            loaded4: LoadedTyres4::default(),
            roll_torque_coef: F4::default(),
            corner_x_m: F4::new([
                v.cg_to_front_axle_m,
                v.cg_to_front_axle_m,
                -v.cg_to_rear_axle_m,
                -v.cg_to_rear_axle_m,
            ]),
            corner_y_m: F4::new([
                0.5 * v.track_m,
                -0.5 * v.track_m,
                0.5 * v.track_m,
                -0.5 * v.track_m,
            ]),
            x: State::zeros(),
            fz_n: [0.0; 4],
            accel_hold_m_s2: (0.0, 0.0),
            forces: Forces::default(),
            ay_m_s2: 0.0,
            ax_m_s2: 0.0,
            aligning_torque_nm: 0.0,
            fsal: (State::zeros(), f64::NAN, 0.0),
            mechanical_trail_m: p.front_wheel.mechanical_trail_m,
            #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
            avx: Avx::detect(),
        };
        veh.x[ix::VX] = speed_m_s;
        veh.update_loads();
        // Wheel speeds of steady rolling: solve Fx0(kappa) = required force per wheel.
        let drive = veh.steady_drive_torque_nm();
        for i in 0..4 {
            let t_drive = if i < 2 { 0.5 * drive } else { 0.0 };
            let need = (t_drive - veh.fr * veh.fz_n[i] * veh.rw) / veh.rw;
            let tyre = veh.loaded4.lane(i);
            let (mut lo, mut hi) = (-0.05, 0.05);
            for _ in 0..80 {
                let mid = 0.5 * (lo + hi);
                if tyre.fx_fy(mid, 0.0).0 < need {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let kappa = 0.5 * (lo + hi);
            veh.x[ix::OMEGA + i] = speed_m_s * (1.0 + kappa) / veh.rw;
        }
        veh.finish_step(0.0, drive);
        veh
    }

    /// Drive torque of steady straight rolling, `f_r m g R_w` [N m] (overcomes rolling resistance).
    pub fn steady_drive_torque_nm(&self) -> f64 {
        self.fr * self.m * self.g * self.rw
    }

    /// Quasi-static vertical loads from the held accelerations (eq 13-16 as resolved).
    fn update_loads(&mut self) {
        self.update_loads_lanes(Base);
    }

    /// [`Vehicle::update_loads`] on the lanes of `isa`.
    #[inline(always)]
    fn update_loads_lanes<I: Isa>(&mut self, isa: I) {
        let (ax, ay) = self.accel_hold_m_s2;
        let l = self.lf + self.lr;
        let d = 2.0 * self.half_track;
        let (m, g, h) = (self.m, self.g, self.h);
        let front = m * g * self.lr / (2.0 * l) - m * ax * h / (2.0 * l);
        let rear = m * g * self.lf / (2.0 * l) + m * ax * h / (2.0 * l);
        let dy_f = m * ay * h * self.lr / (l * d);
        let dy_r = m * ay * h * self.lf / (l * d);
        self.fz_n = [front - dy_f, front + dy_f, rear - dy_r, rear + dy_r];
        // Same association as the formula in the derivative: (f_r Fz) R_w, then * omega.
        self.roll_torque_coef = F4::new(self.fz_n.map(|fz| self.fr * fz.max(0.0) * self.rw));
        self.loaded4 = self.tyre_set.at_load_lanes(isa, isa.lanes(self.fz_n));
    }

    /// Corner position (x_i, y_i) in the body frame \[m\].
    #[cfg(test)]
    fn corner(&self, i: usize) -> (f64, f64) {
        let x = if i < 2 { self.lf } else { -self.lr };
        let y = if i.is_multiple_of(2) {
            self.half_track
        } else {
            -self.half_track
        };
        (x, y)
    }

    /// State derivative at `x` with road-wheel angle `delta` and total front drive torque.
    ///
    /// The four corners are computed as lanes of [`F4`] (packed instructions); the arithmetic
    /// of each lane is that of the scalar formulation (`deriv_scalar`, kept as the test
    /// reference), so the result is the same to the bit. (Tests; the step passes the angle's
    /// sine and cosine, see [`Vehicle::deriv_base`].)
    #[cfg(test)]
    fn deriv(&self, x: &State, delta: f64, drive_nm: f64, out: Option<&mut Forces>) -> State {
        self.deriv_base(x, Steer::new(delta), drive_nm, out)
    }

    /// [`Vehicle::deriv`] on the baseline lanes, one out-of-line copy for the stages.
    #[inline(never)]
    fn deriv_base(
        &self,
        x: &State,
        steer: Steer,
        drive_nm: f64,
        out: Option<&mut Forces>,
    ) -> State {
        self.deriv_lanes(Base, x, steer, drive_nm, out)
    }

    /// [`Vehicle::deriv`] on AVX lanes (the same bits).
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    #[target_feature(enable = "avx,avx2")]
    fn deriv_avx(
        &self,
        isa: Avx,
        x: &State,
        steer: Steer,
        drive_nm: f64,
        out: Option<&mut Forces>,
    ) -> State {
        self.deriv_lanes(isa, x, steer, drive_nm, out)
    }

    /// [`Vehicle::deriv`] on the lanes of `isa`.
    #[inline(always)]
    fn deriv_lanes<I: Isa>(
        &self,
        isa: I,
        x: &State,
        steer: Steer,
        drive_nm: f64,
        out: Option<&mut Forces>,
    ) -> State {
        let k = |v: f64| isa.splat(v);
        let (vx, vy, r) = (x[ix::VX], x[ix::VY], x[ix::R]);
        let (sd, cd) = (steer.sin, steer.cos);
        // Wheel-frame rotation: the road-wheel angle at the front, none at the rear.
        let s = isa.lanes([sd, sd, 0.0, 0.0]);
        let c = isa.lanes([cd, cd, 1.0, 1.0]);
        let (xi, yi) = (isa.load(self.corner_x_m), isa.load(self.corner_y_m));
        let omega = isa.lanes([
            x[ix::OMEGA],
            x[ix::OMEGA + 1],
            x[ix::OMEGA + 2],
            x[ix::OMEGA + 3],
        ]);
        let vxc = k(vx) - k(r) * yi;
        let vyc = k(vy) + k(r) * xi;
        let vxw = vxc * c + vyc * s;
        let vyw = -vxc * s + vyc * c;
        let denom = vxw.abs().max(k(self.eps));
        let kappa = (k(self.rw) * omega - vxw) / denom;
        // atan2(vyw, |vxw|)
        let alpha = crate::fastmath::atan_lanes(isa, vyw / vxw.abs().max(k(1e-9)));
        let (fxw, fyw) = self.loaded4.fx_fy_lanes(isa, kappa, alpha);
        let fxb = fxw * c - fyw * s;
        let fyb = fxw * s + fyw * c;
        let mzb = xi * fyb - yi * fxb;
        let t_drive = isa.lanes([0.5 * drive_nm, 0.5 * drive_nm, 0.0, 0.0]);
        // Smooth sgn(omega) (algebraic, cheaper than tanh), 1 rad/s wide.
        let t_roll = isa.load(self.roll_torque_coef) * omega / (k(1.0) + omega * omega).sqrt();
        let omega_dot = (t_drive - k(self.rw) * fxw - t_roll) / self.iw;
        let mut f = Forces::default();
        let mut dx = State::zeros();
        let (fxb, fyb, mzb) = (fxb.to_array(), fyb.to_array(), mzb.to_array());
        let omega_dot = omega_dot.to_array();
        // Summed in wheel order, as the scalar formulation does.
        for i in 0..4 {
            f.sum_fx_n += fxb[i];
            f.sum_fy_n += fyb[i];
            f.sum_mz_nm += mzb[i];
            dx[ix::OMEGA + i] = omega_dot[i];
        }
        self.body_rates(x, &f, &mut dx);
        if let Some(o) = out {
            f.fxw_n = fxw.to_array();
            f.fyw_n = fyw.to_array();
            f.kappa = kappa.to_array();
            f.alpha_rad = alpha.to_array();
            *o = f;
        }
        dx
    }

    /// The rigid body's rates (position, yaw, velocities, roll) from the summed tyre forces:
    /// shared by the four-lane derivative and its scalar reference.
    #[inline(always)]
    fn body_rates(&self, x: &State, f: &Forces, dx: &mut State) {
        let (vx, vy, r) = (x[ix::VX], x[ix::VY], x[ix::R]);
        let (phi, phid) = (x[ix::PHI], x[ix::PHI_DOT]);
        let sum_mx =
            self.ms_g_hs * crate::fastmath::sin(phi) - self.roll_k * phi - self.roll_c * phid;
        let rhs = Vector3::new(
            f.sum_fy_n - self.m * r * vx,
            f.sum_mz_nm,
            sum_mx + self.ms_hs * vx * r,
        );
        let acc = self.inv_mass3 * rhs;
        let (vyd, rd, phidd) = (acc[0], acc[1], acc[2]);
        let vxd =
            (f.sum_fx_n + self.m * r * vy - self.ms_hs * (rd * phi + 2.0 * r * phid)) / self.m;
        let (sp, cp) = x[ix::PSI].sin_cos();
        dx[ix::X] = vx * cp - vy * sp;
        dx[ix::Y] = vx * sp + vy * cp;
        dx[ix::PSI] = r;
        dx[ix::VX] = vxd;
        dx[ix::VY] = vyd;
        dx[ix::R] = rd;
        dx[ix::PHI] = phid;
        dx[ix::PHI_DOT] = phidd;
    }

    /// The scalar formulation of [`Vehicle::deriv`] (one tyre at a time): the reference the
    /// four-lane version is tested against, bit for bit.
    #[cfg(test)]
    fn deriv_scalar(
        &self,
        x: &State,
        delta: f64,
        drive_nm: f64,
        out: Option<&mut Forces>,
    ) -> State {
        let (vx, vy, r) = (x[ix::VX], x[ix::VY], x[ix::R]);
        // |delta| < 1.5 rad (plausibility bound), so the polynomial sine covers both.
        let sd = crate::fastmath::sin(delta);
        let cd = crate::fastmath::sin(core::f64::consts::FRAC_PI_2 - delta.abs());
        let mut f = Forces::default();
        let mut dx = State::zeros();
        // Three passes over the wheels so the four (independent, latency-bound) tyre evaluations
        // sit next to each other and the CPU can overlap them.
        let mut rot = [(0.0, 1.0); 4];
        for i in 0..4 {
            let (xi, yi) = self.corner(i);
            let vxc = vx - r * yi;
            let vyc = vy + r * xi;
            let (s, c) = if i < 2 { (sd, cd) } else { (0.0, 1.0) };
            rot[i] = (s, c);
            let vxw = vxc * c + vyc * s;
            let vyw = -vxc * s + vyc * c;
            let denom = vxw.abs().max(self.eps);
            f.kappa[i] = (self.rw * x[ix::OMEGA + i] - vxw) / denom;
            f.alpha_rad[i] = crate::fastmath::atan(vyw / vxw.abs().max(1e-9)); // atan2(vyw, |vxw|)
        }
        let t0 = self.loaded4.lane(0).fx_fy(f.kappa[0], f.alpha_rad[0]);
        let t1 = self.loaded4.lane(1).fx_fy(f.kappa[1], f.alpha_rad[1]);
        let t2 = self.loaded4.lane(2).fx_fy(f.kappa[2], f.alpha_rad[2]);
        let t3 = self.loaded4.lane(3).fx_fy(f.kappa[3], f.alpha_rad[3]);
        let tyre = [t0, t1, t2, t3];
        for i in 0..4 {
            let (xi, yi) = self.corner(i);
            let (s, c) = rot[i];
            let (fxw, fyw) = tyre[i];
            let fxb = fxw * c - fyw * s;
            let fyb = fxw * s + fyw * c;
            f.sum_fx_n += fxb;
            f.sum_fy_n += fyb;
            f.sum_mz_nm += xi * fyb - yi * fxb;
            f.fxw_n[i] = fxw;
            f.fyw_n[i] = fyw;
            let omega = x[ix::OMEGA + i];
            let t_drive = if i < 2 { 0.5 * drive_nm } else { 0.0 };
            // Smooth sgn(omega) (algebraic, cheaper than tanh), 1 rad/s wide.
            let t_roll =
                self.fr * self.fz_n[i].max(0.0) * self.rw * omega / (1.0 + omega * omega).sqrt();
            dx[ix::OMEGA + i] = (t_drive - self.rw * fxw - t_roll) / self.iw;
        }
        self.body_rates(x, &f, &mut dx);
        if let Some(o) = out {
            *o = f;
        }
        dx
    }

    /// Integrates one step of `dt_s` with RK4; the road-wheel angle goes linearly from
    /// `delta_start_rad` to `delta_end_rad`; `drive_nm` is the total front drive torque (held).
    ///
    /// The loads of the step were set at the end of the previous one, so the derivative evaluated
    /// there for the outputs is exactly this step's first stage (first-same-as-last) when the
    /// angle is continuous; only the drive-torque term of the wheel equations is refreshed.
    /// After the step the loads follow the accelerations of the last stage (docs/physics.md 5.3).
    pub fn step(&mut self, dt_s: f64, delta_start_rad: f64, delta_end_rad: f64, drive_nm: f64) {
        #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
        if let Some(isa) = self.avx {
            // SAFETY: `isa` exists only because `Avx::detect` found AVX and AVX2 on this CPU.
            unsafe { self.step_avx(isa, dt_s, delta_start_rad, delta_end_rad, drive_nm) };
            return;
        }
        self.step_lanes(Base, dt_s, delta_start_rad, delta_end_rad, drive_nm);
    }

    /// [`Vehicle::step`] compiled for AVX (the same bits).
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    #[target_feature(enable = "avx,avx2")]
    fn step_avx(&mut self, isa: Avx, dt_s: f64, d0: f64, d1: f64, drive_nm: f64) {
        self.step_lanes(isa, dt_s, d0, d1, drive_nm);
    }

    /// Whether [`Vehicle::step`] uses the AVX lanes (the CPU has AVX and AVX2 and they are
    /// not switched off by [`Vehicle::set_avx_allowed`]).
    pub fn uses_avx(&self) -> bool {
        #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
        return self.avx.is_some();
        #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
        return false;
    }

    /// Allows (the default) or forbids the AVX lanes; they are used only if the CPU has them.
    /// Results are the same bits either way: for tests and benchmarks of both paths.
    pub fn set_avx_allowed(&mut self, allowed: bool) {
        #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
        {
            self.avx = if allowed { Avx::detect() } else { None };
        }
        #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
        let _ = allowed;
    }

    #[inline(always)]
    fn step_lanes<K: Kernel>(
        &mut self,
        isa: K,
        dt_s: f64,
        delta_start_rad: f64,
        delta_end_rad: f64,
        drive_nm: f64,
    ) {
        let h = dt_s;
        let dm = 0.5 * (delta_start_rad + delta_end_rad);
        // Each angle's sine and cosine once (k2 and k3 share the midpoint, k4 and the end of
        // step the end angle), ahead of the stages that wait for them.
        let (steer_mid, steer_end) = Steer::pair(isa, dm, delta_end_rad);
        let x0 = self.x;
        let (fsal, fsal_delta, fsal_drive) = self.fsal;
        let k1 = if fsal_delta == delta_start_rad {
            let mut k = fsal;
            let d = 0.5 * (drive_nm - fsal_drive) / self.iw;
            k[ix::OMEGA + FL] += d;
            k[ix::OMEGA + FR] += d;
            k
        } else {
            let steer = Steer::new(delta_start_rad);
            isa.deriv(self, &x0, steer, drive_nm, None)
        };
        let k2 = isa.deriv(self, &(x0 + k1 * (0.5 * h)), steer_mid, drive_nm, None);
        let k3 = isa.deriv(self, &(x0 + k2 * (0.5 * h)), steer_mid, drive_nm, None);
        let mut f4 = Forces::default();
        let k4 = isa.deriv(self, &(x0 + k3 * h), steer_end, drive_nm, Some(&mut f4));
        self.x = x0 + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        self.accel_hold_m_s2 = (f4.sum_fx_n / self.m, f4.sum_fy_n / self.m);
        self.update_loads_lanes(isa);
        self.finish_step_lanes(isa, delta_end_rad, steer_end, drive_nm);
    }

    /// Evaluates forces, accelerations and the aligning torque at the current state and loads.
    fn finish_step(&mut self, delta_rad: f64, drive_nm: f64) {
        self.finish_step_lanes(Base, delta_rad, Steer::new(delta_rad), drive_nm);
    }

    #[inline(always)]
    fn finish_step_lanes<K: Kernel>(
        &mut self,
        isa: K,
        delta_rad: f64,
        steer: Steer,
        drive_nm: f64,
    ) {
        let mut f = Forces::default();
        let x = self.x;
        let dx = isa.deriv(self, &x, steer, drive_nm, Some(&mut f));
        self.fsal = (dx, delta_rad, drive_nm);
        self.ay_m_s2 = dx[ix::VY] + x[ix::R] * x[ix::VX];
        self.ax_m_s2 = dx[ix::VX] - x[ix::R] * x[ix::VY];
        let (alpha, fy) = (isa.lanes(f.alpha_rad), isa.lanes(f.fyw_n));
        let mz = self.loaded4.mz_lanes(isa, alpha, fy).to_array();
        let mut ta = 0.0;
        for i in [FL, FR] {
            ta += self.mechanical_trail_m * f.fyw_n[i] - mz[i];
        }
        self.aligning_torque_nm = ta;
        self.forces = f;
    }

    /// The dynamic state, enough to restore this instant exactly with [`Vehicle::restore`].
    pub fn snapshot(&self) -> VehicleSnapshot {
        VehicleSnapshot {
            x: self.x,
            accel_hold_m_s2: self.accel_hold_m_s2,
            delta_rad: self.fsal.1,
            drive_nm: self.fsal.2,
        }
    }

    /// Returns to a [`Vehicle::snapshot`]: same state, loads and outputs (all recomputed
    /// deterministically from it).
    pub fn restore(&mut self, s: &VehicleSnapshot) {
        self.x = s.x;
        self.accel_hold_m_s2 = s.accel_hold_m_s2;
        self.update_loads();
        self.finish_step(s.delta_rad, s.drive_nm);
    }

    /// Sets the state (tests, restoring a snapshot) and re-evaluates the outputs.
    pub fn set_state(&mut self, x: State, accel_hold_m_s2: (f64, f64), delta_rad: f64) {
        self.x = x;
        self.accel_hold_m_s2 = accel_hold_m_s2;
        self.update_loads();
        self.finish_step(delta_rad, self.steady_drive_torque_nm());
    }

    /// Drops the cached derivative after an outside change of `x`.
    pub fn state_changed(&mut self) {
        self.fsal.1 = f64::NAN;
    }

    /// Mechanical trail used for T_a \[m\].
    pub fn mechanical_trail_m(&self) -> f64 {
        self.mechanical_trail_m
    }
}

/// Sine and cosine of the road-wheel angle (the front wheels' rotation into the wheel frame).
#[derive(Debug, Clone, Copy)]
struct Steer {
    sin: f64,
    cos: f64,
}

impl Steer {
    #[inline(always)]
    fn new(delta: f64) -> Steer {
        // |delta| < 1.5 rad (plausibility bound), so the polynomial sine covers both.
        Steer {
            sin: crate::fastmath::sin(delta),
            cos: crate::fastmath::sin(core::f64::consts::FRAC_PI_2 - delta.abs()),
        }
    }

    /// `(Steer::new(a), Steer::new(b))`, the four sines as the lanes of one evaluation (the
    /// lane sine gives the scalar one's bits).
    #[inline(always)]
    fn pair<I: Isa>(isa: I, a: f64, b: f64) -> (Steer, Steer) {
        use core::f64::consts::FRAC_PI_2;
        let arg = isa.lanes([a, FRAC_PI_2 - a.abs(), b, FRAC_PI_2 - b.abs()]);
        let v = crate::fastmath::sin_lanes(isa, arg).to_array();
        (
            Steer {
                sin: v[0],
                cos: v[1],
            },
            Steer {
                sin: v[2],
                cos: v[3],
            },
        )
    }
}

/// A lane instruction set together with the derivative compiled for it (one out-of-line
/// function per instruction set, called four times per step).
trait Kernel: Isa {
    fn deriv(
        self,
        v: &Vehicle,
        x: &State,
        steer: Steer,
        drive_nm: f64,
        out: Option<&mut Forces>,
    ) -> State;
}

impl Kernel for Base {
    #[inline(always)]
    fn deriv(
        self,
        v: &Vehicle,
        x: &State,
        steer: Steer,
        drive_nm: f64,
        out: Option<&mut Forces>,
    ) -> State {
        v.deriv_base(x, steer, drive_nm, out)
    }
}

#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
impl Kernel for Avx {
    #[inline(always)]
    fn deriv(
        self,
        v: &Vehicle,
        x: &State,
        steer: Steer,
        drive_nm: f64,
        out: Option<&mut Forces>,
    ) -> State {
        // SAFETY: `self` exists only because `Avx::detect` found AVX and AVX2 on this CPU.
        unsafe { v.deriv_avx(self, x, steer, drive_nm, out) }
    }
}

/// What [`Vehicle::restore`] needs (small, so the plant can take one every step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleSnapshot {
    x: State,
    accel_hold_m_s2: (f64, f64),
    delta_rad: f64,
    drive_nm: f64,
}

/// PI speed controller on the total front drive torque (docs/physics.md V8), discrete at the cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedController {
    /// Proportional gain [N m/(m/s)].
    pub kp_nm_per_m_s: f64,
    /// Integral gain [N m/m].
    pub ki_nm_per_m: f64,
    /// |torque| limit, also the integrator clamp (anti-windup) [N m].
    pub limit_nm: f64,
    /// Integrator state [N m].
    pub integral_nm: f64,
}

impl SpeedController {
    /// A controller from the parameter set, preloaded with the steady rolling torque `preload_nm`.
    pub fn new(p: &crate::params::SpeedControlParams, preload_nm: f64) -> Self {
        Self {
            kp_nm_per_m_s: p.kp_nm_per_m_s,
            ki_nm_per_m: p.ki_nm_per_m,
            limit_nm: p.torque_limit_nm,
            integral_nm: preload_nm.clamp(-p.torque_limit_nm, p.torque_limit_nm),
        }
    }

    /// Drive torque for speed error `target - vx` over a step of `dt_s` [N m].
    pub fn torque_nm(&mut self, target_m_s: f64, vx_m_s: f64, dt_s: f64) -> f64 {
        let err = target_m_s - vx_m_s;
        let lim = self.limit_nm;
        self.integral_nm = (self.integral_nm + self.ki_nm_per_m * err * dt_s).clamp(-lim, lim);
        (self.kp_nm_per_m_s * err + self.integral_nm).clamp(-lim, lim)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn bits(dx: &State, f: &Forces) -> Vec<u64> {
        let mut v: Vec<u64> = dx.iter().map(|x| x.to_bits()).collect();
        v.extend([f.sum_fx_n, f.sum_fy_n, f.sum_mz_nm].map(f64::to_bits));
        for a in [f.fxw_n, f.fyw_n, f.kappa, f.alpha_rad] {
            v.extend(a.map(f64::to_bits));
        }
        v
    }

    #[test]
    fn four_lane_derivative_gives_the_scalar_bits() {
        let p = Params::load("unladen").unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut veh = Vehicle::new(&p, 0.9, 20.0);
        for case in 0..20_000 {
            // Loads from gentle to wheel-lifting accelerations (Fz <= 0 on one side).
            let hold = (rng.gen_range(-12.0..12.0), rng.gen_range(-25.0..25.0));
            let mut x = State::zeros();
            x[ix::PSI] = rng.gen_range(-10.0..10.0);
            x[ix::VX] = match case % 4 {
                0 => rng.gen_range(-0.3..0.3), // around the low-speed slip floor
                _ => rng.gen_range(-5.0..60.0),
            };
            x[ix::VY] = rng.gen_range(-3.0..3.0);
            x[ix::R] = rng.gen_range(-1.5..1.5);
            x[ix::PHI] = rng.gen_range(-0.2..0.2);
            x[ix::PHI_DOT] = rng.gen_range(-2.0..2.0);
            for i in 0..4 {
                let slip = if case % 3 == 0 {
                    rng.gen_range(-1.0..1.0) // locked to spinning
                } else {
                    rng.gen_range(-0.05..0.05)
                };
                x[ix::OMEGA + i] = x[ix::VX] * (1.0 + slip) / p.vehicle.wheel_radius_m;
            }
            if case % 997 == 0 {
                x[case % NX] = f64::NAN;
            }
            veh.set_state(x, hold, 0.0);
            let delta = rng.gen_range(-0.6..0.6);
            let drive = rng.gen_range(-800.0..800.0);
            let (mut fa, mut fb) = (Forces::default(), Forces::default());
            let a = veh.deriv(&x, delta, drive, Some(&mut fa));
            let b = veh.deriv_scalar(&x, delta, drive, Some(&mut fb));
            let reference = bits(&b, &fb);
            assert_eq!(bits(&a, &fa), reference, "case {case}: {x:?}");
            #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
            if let Some(avx) = crate::lanes::Avx::detect() {
                let mut fc = Forces::default();
                let c = Kernel::deriv(avx, &veh, &x, Steer::new(delta), drive, Some(&mut fc));
                assert_eq!(bits(&c, &fc), reference, "AVX, case {case}: {x:?}");
            }
        }
        #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
        if crate::lanes::Avx::detect().is_none() {
            eprintln!("CPU without AVX2: AVX derivative not tested");
        }
    }

    fn step_bits(v: &Vehicle) -> Vec<u64> {
        let mut b = bits(&v.x, &v.forces);
        b.extend(v.fz_n.map(f64::to_bits));
        b.extend(
            [
                v.ay_m_s2,
                v.ax_m_s2,
                v.aligning_torque_nm,
                v.accel_hold_m_s2.0,
                v.accel_hold_m_s2.1,
            ]
            .map(f64::to_bits),
        );
        b
    }

    #[test]
    fn avx_and_baseline_steps_give_the_same_bits() {
        let p = Params::load("laden").unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut wide = Vehicle::new(&p, 0.8, 25.0);
        let mut base = wide;
        base.set_avx_allowed(false);
        assert!(!base.uses_avx());
        if !wide.uses_avx() {
            eprintln!("CPU without AVX2: both vehicles take the baseline path");
        }
        let mut delta = 0.0_f64;
        for k in 0..6000 {
            // A random walk in steering (into tyre saturation) and drive/brake torque, with
            // some angle jumps (no first-same-as-last) and a state poke.
            let next = if k % 500 == 250 {
                rng.gen_range(-0.3..0.3)
            } else {
                (delta + rng.gen_range(-2e-3..2e-3)).clamp(-0.4, 0.4)
            };
            let drive = rng.gen_range(-1500.0..1500.0);
            if k % 1000 == 999 {
                for v in [&mut wide, &mut base] {
                    v.x[ix::R] += 0.3;
                    v.state_changed();
                }
            }
            wide.step(1e-3, delta, next, drive);
            base.step(1e-3, delta, next, drive);
            assert_eq!(step_bits(&wide), step_bits(&base), "step {k}");
            delta = next;
        }
        assert!(wide.x.iter().all(|v| v.is_finite()), "{:?}", wide.x);
    }
}
