//! Conventional (mechanical) steering: the paper's reference column, eq 69, driving the road
//! wheels through a rigid ratio (docs/physics.md G3).
//!
//! `J_s theta'' + B_s theta' + K_s theta = K_bd T_d - k_a T_a`, road-wheel angle
//! `delta = theta / OSR`. The aligning torque of the front tyres (sum over both, positive =
//! restoring in a left turn) reaches the rim through k_a (1/OSR for an unassisted rack), so the
//! driver feels the tyres and a released wheel self-centres. No motors, no ECU authority.
//! State `[theta_sw, theta_sw_rate]`, inputs `[T_d, T_a]`; exact ZOH like the by-wire subsystems.

use crate::params::ConventionalParams;
use nalgebra::SMatrix;

/// Continuous `(A, B)` of eq 69.
pub fn matrices(p: &ConventionalParams) -> (SMatrix<f64, 2, 2>, SMatrix<f64, 2, 2>) {
    let j = p.j_s_kg_m2;
    let a = SMatrix::<f64, 2, 2>::new(0.0, 1.0, -p.k_s_nm_rad / j, -p.b_s_nms_rad / j);
    let b = SMatrix::<f64, 2, 2>::new(0.0, 0.0, p.k_bd / j, -p.k_a / j);
    (a, b)
}
