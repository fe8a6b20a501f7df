//! Front-wheel subsystem (paper section 4.2, eq 38-52, Table 6), plus the road-wheel angle.
//!
//! State `[p18, p22, p29, p34, q25, q32, delta]`: motor flux linkage L_wa i_w [V s], motor shaft
//! momentum [N m s], rack momentum [N s], steer momentum of the (lumped, docs/physics.md F5) front
//! wheels [N m s], motor-shaft twist \[rad\], tie-rod twist \[rad\], and the added road-wheel angle
//! \[rad\] (docs/physics.md F4: delta_w = p34/I_w is a *rate*). Inputs `[v_w, T_a]`.
//!
//! Deviations from eq 41-49, each from docs/physics.md section 6:
//! * F3: the aligning torque enters eq 43 (and B_w's second column) with a minus sign, so that
//!   T_a > 0 (positive for a left turn, see `vehicle`) is restoring, as in eq 72.
//! * F2: G_r is the steering-arm length (0.128 m in the bundled sets, so r_s = G_r/G_mr = 17.4 =
//!   OSR) and eq 41 uses the power-conserving `-q32/(G_r C_tr)` (the printed `-G_r q32/C_tr` only
//!   agrees with eq 42 when G_r = 1). Both are parameters (`steering_arm_m`, `eq41_corrected`), so
//!   the printed model (G_r = 1, eq 41 as printed) can be run too.
//! * S5: B_r is a rack damping in N s/m.

use crate::params::FrontWheelParams;
use nalgebra::SMatrix;

/// Index of the motor flux-linkage state p18.
pub const P18: usize = 0;
/// Index of the motor momentum p22.
pub const P22: usize = 1;
/// Index of the rack momentum p29.
pub const P29: usize = 2;
/// Index of the wheel steer momentum p34.
pub const P34: usize = 3;
/// Index of the motor-shaft twist q25.
pub const Q25: usize = 4;
/// Index of the tie-rod twist q32.
pub const Q32: usize = 5;
/// Index of the road-wheel angle.
pub const ANGLE: usize = 6;

/// `(A_w, B_w, C_w)` of eq 48-50 with the resolutions above.
pub fn matrices(
    p: &FrontWheelParams,
) -> (SMatrix<f64, 6, 6>, SMatrix<f64, 6, 2>, SMatrix<f64, 1, 6>) {
    let gr = p.steering_arm_m;
    let a36 = if p.eq41_corrected {
        -1.0 / (gr * p.c_tr_rad_nm)
    } else {
        -gr / p.c_tr_rad_nm
    };
    let iw = p.steer_inertia_kg_m2;
    #[rustfmt::skip]
    let a = SMatrix::<f64, 6, 6>::from_row_slice(&[
        -p.r_wa_ohm / p.l_wa_h, -p.k_wb_nm_a / p.j_wm_kg_m2, 0.0, 0.0, 0.0, 0.0,
        p.k_wb_nm_a / p.l_wa_h, -p.b_wm_nms_rad / p.j_wm_kg_m2, 0.0, 0.0, -1.0 / p.c_wm_rad_nm, 0.0,
        0.0, 0.0, -p.b_r_ns_m / p.rack_mass_kg, 0.0, 1.0 / (p.pinion_radius_m * p.c_wm_rad_nm), a36,
        0.0, 0.0, 0.0, -p.b_tr_nms_rad / iw, 0.0, 1.0 / p.c_tr_rad_nm,
        0.0, 1.0 / p.j_wm_kg_m2, -1.0 / (p.pinion_radius_m * p.rack_mass_kg), 0.0, 0.0, 0.0,
        0.0, 0.0, 1.0 / (gr * p.rack_mass_kg), -1.0 / iw, 0.0, 0.0,
    ]);
    #[rustfmt::skip]
    let b = SMatrix::<f64, 6, 2>::from_row_slice(&[
        1.0, 0.0,
        0.0, 0.0,
        0.0, 0.0,
        0.0, -1.0, // F3: -T_a
        0.0, 0.0,
        0.0, 0.0,
    ]);
    let c = SMatrix::<f64, 1, 6>::new(0.0, 0.0, 0.0, 1.0 / iw, 0.0, 0.0);
    (a, b, c)
}

/// Motor-to-wheel ratio r_s = G_r / G_mr [-].
pub fn motor_to_wheel_ratio(p: &FrontWheelParams) -> f64 {
    p.steering_arm_m / p.pinion_radius_m
}
