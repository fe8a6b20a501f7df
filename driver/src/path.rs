//! The closed-loop driver: a desired path and a pure-pursuit steering law.
//!
//! The path is a centreline `y(x)` in the global frame (x forward at t = 0, y left), which is
//! enough for lane changes: a single lane change (one lateral shift) or the ISO 3888-1 double
//! lane change (docs/physics.md section 3: sections 15/30/25/25/15/15 m, offset 3.5 m). Lateral
//! transitions use the quintic smoothstep `10 s^3 - 15 s^4 + 6 s^5`, whose slope and curvature
//! are zero at both ends, so the path has continuous curvature (a driver can follow it without a
//! steering-wheel jump).
//!
//! A double-lane-change path confined to the gap sections (30 m and 25 m) would need 1.1 g and
//! 1.6 g at 80 km/h, beyond any road; real drivers start turning inside the lanes. Our shifts are
//! therefore centred on the gaps and 1/0.6 times as long, placing the path at 20 % / 80 % of each
//! shift at the gates: within 0.058 * offset (0.20 m for 3.5 m) of the lane centres, inside the
//! lane tolerances of a 1.7 m wide car, with peak demands of 0.41 g and 0.59 g at 80 km/h.
//!
//! Pure pursuit (Coulter 1992) steers the rear axle along the circular arc through a look-ahead
//! point on the path: with the look-ahead point at angle `alpha` from the heading and chord
//! length `L`, the arc curvature is `kappa = 2 sin(alpha) / L`, and the kinematic road-wheel angle
//! is `atan(l kappa)`. On a path of constant curvature the arc is the path itself, so the law has
//! no steady error in the kinematic limit; the look-ahead grows with speed (`preview_s * vx`),
//! which is what keeps it stable at highway speed. The steering-wheel target is the road-wheel
//! angle times the steering ratio; the arm model turns it into torque.

use bus_types::PlantTruth;

/// The desired path geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PathGeometry {
    /// y = 0 before `start_x_m`, a smooth shift to `offset_m` over `length_m`, then `offset_m`.
    SingleLaneChange {
        /// Where the shift begins \[m\].
        start_x_m: f64,
        /// Length of the shift \[m\].
        length_m: f64,
        /// Lateral offset \[m\], positive = left.
        offset_m: f64,
    },
    /// ISO 3888-1 course starting at `start_x_m`: 15 m entry lane (y = 0), 30 m gap, 25 m side
    /// lane (y = `offset_m`), 25 m gap, 15 + 15 m exit lane (y = 0). The two shifts are smooth
    /// transitions of 50 m and 41.7 m centred on the gaps (see [`PathGeometry::lateral_m`]).
    DoubleLaneChange {
        /// Where the entry lane begins \[m\].
        start_x_m: f64,
        /// Offset of the side lane \[m\], positive = left.
        offset_m: f64,
    },
}

/// ISO 3888-1 section lengths \[m\] (docs/physics.md section 3).
pub const ISO_3888_1_SECTIONS_M: [f64; 6] = [15.0, 30.0, 25.0, 25.0, 15.0, 15.0];

/// Quintic smoothstep on [0, 1], clamped outside.
fn smoothstep5(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
}

impl PathGeometry {
    /// Lateral position of the centreline at global `x_m` \[m\].
    pub fn lateral_m(&self, x_m: f64) -> f64 {
        match *self {
            PathGeometry::SingleLaneChange {
                start_x_m,
                length_m,
                offset_m,
            } => offset_m * smoothstep5((x_m - start_x_m) / length_m),
            PathGeometry::DoubleLaneChange {
                start_x_m,
                offset_m,
            } => {
                let [s1, s2, s3, s4, _, _] = ISO_3888_1_SECTIONS_M;
                // Each transition is centred on its gap section and spans gap / 0.6, so the path
                // is at 20 % and 80 % of the shift at the section boundaries (the gates).
                let (len_out, len_back) = (s2 / 0.6, s4 / 0.6);
                let out_start = start_x_m + s1 - 0.2 * len_out;
                let back_start = start_x_m + s1 + s2 + s3 - 0.2 * len_back;
                offset_m
                    * (smoothstep5((x_m - out_start) / len_out)
                        - smoothstep5((x_m - back_start) / len_back))
            }
        }
    }

    /// Global x where the path ends (the last section's end) \[m\].
    pub fn end_x_m(&self) -> f64 {
        match *self {
            PathGeometry::SingleLaneChange {
                start_x_m,
                length_m,
                ..
            } => start_x_m + length_m,
            PathGeometry::DoubleLaneChange { start_x_m, .. } => {
                start_x_m + ISO_3888_1_SECTIONS_M.iter().sum::<f64>()
            }
        }
    }
}

/// Pure-pursuit parameters (the driver's internal model of the car).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PurePursuit {
    /// Look-ahead time \[s\].
    pub preview_s: f64,
    /// Minimum look-ahead distance \[m\].
    pub min_preview_m: f64,
    /// Wheelbase \[m\].
    pub wheelbase_m: f64,
    /// CG to rear axle \[m\] (pure pursuit steers the rear axle).
    pub cg_to_rear_axle_m: f64,
    /// Steering-wheel angle per road-wheel angle [-].
    pub steering_ratio: f64,
    /// Steering-wheel target limit \[rad\].
    pub max_steer_wheel_angle_rad: f64,
}

/// A path and the law that follows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathFollower {
    /// The path.
    pub geometry: PathGeometry,
    /// The steering law.
    pub pursuit: PurePursuit,
}

impl PathFollower {
    /// Steering-wheel angle target \[rad\] from the vehicle state, or `None` if the state is not
    /// finite.
    pub fn steer_wheel_target_rad(&self, truth: &PlantTruth) -> Option<f64> {
        let p = &self.pursuit;
        let (x, y, psi, vx) = (truth.x_m, truth.y_m, truth.psi_rad, truth.vx_m_s);
        if !(x.is_finite() && y.is_finite() && psi.is_finite() && vx.is_finite()) {
            return None;
        }
        let (s, c) = psi.sin_cos();
        let (xr, yr) = (x - p.cg_to_rear_axle_m * c, y - p.cg_to_rear_axle_m * s);
        let look = (p.preview_s * vx.abs()).max(p.min_preview_m);
        // The look-ahead point is taken `look` ahead in global x; the path is a function of x
        // and lane-change headings are small, so this is the circle intersection to first order.
        let xt = xr + look;
        let yt = self.geometry.lateral_m(xt);
        let (dx, dy) = (xt - xr, yt - yr);
        let chord = dx.hypot(dy);
        let alpha = dy.atan2(dx) - psi;
        let kappa = 2.0 * alpha.sin() / chord;
        let road_wheel = (p.wheelbase_m * kappa).atan();
        let lim = p.max_steer_wheel_angle_rad;
        Some((p.steering_ratio * road_wheel).clamp(-lim, lim))
    }
}
