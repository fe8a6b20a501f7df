//! Steering-wheel subsystem (paper section 4.1, eq 25-37, Table 6), plus the wheel angle.
//!
//! State `[p14, p10, p2, q5, theta_sw]`: motor flux linkage L_sa i_s [V s], motor shaft momentum
//! [N m s], steering-wheel momentum [N m s], column twist (series compliance of column and motor
//! shaft, eq 26) \[rad\], and the added steering-wheel angle \[rad\] (docs/physics.md S1: the
//! paper's output delta_s = p2/J_sw is a *rate*; theta_sw integrates it). Inputs `[v_s, T_d]`.
//! A_s and B_s are exactly eq 33/34 as printed; they reproduce Table 3 with its n/m labels swapped
//! (docs/physics.md S2). The motor sign of eq 27/28 is kept (docs/physics.md S3): +v_s drives a
//! negative motor torque `-K_sb i_s`, which is why Table 3's m4 < 0.

use crate::params::SteeringWheelParams;
use nalgebra::SMatrix;

/// Index of the motor flux-linkage state p14.
pub const P14: usize = 0;
/// Index of the motor momentum state p10.
pub const P10: usize = 1;
/// Index of the steering-wheel momentum p2.
pub const P2: usize = 2;
/// Index of the column twist q5.
pub const Q5: usize = 3;
/// Index of the steering-wheel angle.
pub const ANGLE: usize = 4;

/// The paper's `(A_s, B_s, C_s)` (eq 33-35) from Table 6 values.
pub fn matrices(
    p: &SteeringWheelParams,
) -> (SMatrix<f64, 4, 4>, SMatrix<f64, 4, 2>, SMatrix<f64, 1, 4>) {
    let g = p.gear_ratio;
    let cs = p.c_sw_rad_nm + p.c_sm_rad_nm * g * g;
    #[rustfmt::skip]
    let a = SMatrix::<f64, 4, 4>::from_row_slice(&[
        -p.r_sa_ohm / p.l_sa_h, p.k_sb_nm_a / p.j_sm_kg_m2, 0.0, 0.0,
        -p.k_sb_nm_a / p.l_sa_h, -p.b_sm_nms_rad / p.j_sm_kg_m2, 0.0, g / p.c_sw_rad_nm,
        0.0, 0.0, -p.b_sw_nms_rad / p.j_sw_kg_m2, -1.0 / p.c_sw_rad_nm,
        0.0, -g * p.c_sw_rad_nm / (p.j_sm_kg_m2 * cs), p.c_sw_rad_nm / (p.j_sw_kg_m2 * cs), 0.0,
    ]);
    #[rustfmt::skip]
    let b = SMatrix::<f64, 4, 2>::from_row_slice(&[
        1.0, 0.0,
        0.0, 0.0,
        0.0, 1.0,
        0.0, 0.0,
    ]);
    let c = SMatrix::<f64, 1, 4>::new(0.0, 0.0, 1.0 / p.j_sw_kg_m2, 0.0);
    (a, b, c)
}

/// Readouts of the steering-wheel subsystem state `x`.
pub struct Readout;

impl Readout {
    /// Steering-wheel angle \[rad\].
    pub fn angle_rad(x: &nalgebra::SVector<f64, 5>) -> f64 {
        x[ANGLE]
    }
    /// Steering-wheel rate p2/J_sw [rad/s].
    pub fn rate_rad_s(p: &SteeringWheelParams, x: &nalgebra::SVector<f64, 5>) -> f64 {
        x[P2] / p.j_sw_kg_m2
    }
    /// Column torque q5/C_sw [N m] (the torque the column spring applies to the wheel; what a
    /// torsion-bar sensor between wheel and motor gear reads).
    pub fn column_torque_nm(p: &SteeringWheelParams, x: &nalgebra::SVector<f64, 5>) -> f64 {
        x[Q5] / p.c_sw_rad_nm
    }
}

/// DC gains of the printed model's output p2/J_sw: (rate per volt, rate per N m of driver
/// torque), from `-C A^-1 B`; docs/physics.md 5.1 gives -1.8845 and 3.4576.
pub fn dc_gains(p: &SteeringWheelParams) -> (f64, f64) {
    let (a, b, c) = matrices(p);
    match a.try_inverse() {
        Some(inv) => {
            let g = -(c * inv * b);
            (g[(0, 0)], g[(0, 1)])
        }
        None => (f64::NAN, f64::NAN),
    }
}
