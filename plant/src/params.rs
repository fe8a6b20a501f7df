//! Parameter sets: the paper's Tables 4-6 plus the tyre data set, as data.
//!
//! The two bundled sets (`plant/params/unladen.toml`, `plant/params/laden.toml`) are compiled in
//! with `include_str!`, so `params = "unladen"` works from any working directory; any other string
//! is read as a file path. Every value is checked on load (finite; positive where physical) and a
//! bad one is reported with its dotted key, e.g. `steering_wheel.j_sw_kg_m2`.

use crate::ConfigError;
use serde::Deserialize;

/// The bundled unladen set (paper T5, section 3 validation).
pub const UNLADEN_TOML: &str = include_str!("../params/unladen.toml");
/// The bundled laden set (paper T4, section 6 lane change).
pub const LADEN_TOML: &str = include_str!("../params/laden.toml");

/// A complete parameter set.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// Name of the set.
    pub name: String,
    /// Where the numbers come from.
    pub source: String,
    /// Vehicle body and wheels (T4/T5).
    pub vehicle: VehicleParams,
    /// Drive-torque speed controller (docs/physics.md V8).
    pub speed_control: SpeedControlParams,
    /// Steering-wheel subsystem (T6, eq 25-37).
    pub steering_wheel: SteeringWheelParams,
    /// Front-wheel subsystem (T6, eq 38-52).
    pub front_wheel: FrontWheelParams,
    /// Mechanical steering column of the conventional car (eq 69).
    pub conventional: ConventionalParams,
    /// PAC2002 tyre data.
    pub tyre: TyreParams,
}

/// Vehicle body (paper T4/T5); field docs give unit and meaning, the TOML gives the source.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct VehicleParams {
    pub mass_kg: f64,
    pub sprung_mass_kg: f64,
    pub yaw_inertia_kg_m2: f64,
    pub roll_inertia_kg_m2: f64,
    /// May be of either sign.
    pub roll_yaw_product_kg_m2: f64,
    pub cg_to_front_axle_m: f64,
    pub cg_to_rear_axle_m: f64,
    pub track_m: f64,
    pub cg_height_m: f64,
    pub roll_arm_m: f64,
    pub wheel_spin_inertia_kg_m2: f64,
    pub wheel_radius_m: f64,
    pub roll_stiffness_front_nm_rad: f64,
    pub roll_stiffness_rear_nm_rad: f64,
    pub roll_damping_front_nms_rad: f64,
    pub roll_damping_rear_nms_rad: f64,
    pub gravity_m_s2: f64,
    pub rolling_resistance: f64,
    pub axle_cornering_stiffness_front_n_rad: f64,
    pub axle_cornering_stiffness_rear_n_rad: f64,
    pub low_speed_slip_floor_m_s: f64,
}

/// PI speed controller acting on the front drive torque.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct SpeedControlParams {
    pub kp_nm_per_m_s: f64,
    pub ki_nm_per_m: f64,
    pub torque_limit_nm: f64,
}

/// Steering-wheel subsystem, T6.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct SteeringWheelParams {
    pub j_sw_kg_m2: f64,
    pub b_sw_nms_rad: f64,
    pub c_sw_rad_nm: f64,
    pub j_sm_kg_m2: f64,
    pub b_sm_nms_rad: f64,
    pub c_sm_rad_nm: f64,
    pub r_sa_ohm: f64,
    pub l_sa_h: f64,
    pub k_sb_nm_a: f64,
    pub gear_ratio: f64,
    pub voltage_limit_v: f64,
}

/// Front-wheel subsystem, T6.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct FrontWheelParams {
    pub r_wa_ohm: f64,
    pub l_wa_h: f64,
    pub k_wb_nm_a: f64,
    pub j_wm_kg_m2: f64,
    pub b_wm_nms_rad: f64,
    pub c_wm_rad_nm: f64,
    pub pinion_radius_m: f64,
    pub steering_arm_m: f64,
    /// Use the power-conserving eq 41 (-q32/(G_r C_tr)) instead of the printed -G_r q32/C_tr.
    pub eq41_corrected: bool,
    pub rack_mass_kg: f64,
    pub b_r_ns_m: f64,
    pub c_tr_rad_nm: f64,
    pub b_tr_nms_rad: f64,
    pub steer_inertia_kg_m2: f64,
    pub mechanical_trail_m: f64,
    pub voltage_limit_v: f64,
}

/// Mechanical column (eq 69) of the conventional car.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct ConventionalParams {
    pub j_s_kg_m2: f64,
    pub b_s_nms_rad: f64,
    /// May be 0.
    pub k_s_nm_rad: f64,
    pub k_bd: f64,
    pub k_a: f64,
    pub overall_steering_ratio: f64,
}

macro_rules! tyre_params {
    ($($f:ident),+ $(,)?) => {
        /// PAC2002 pure-slip coefficients (ISO signs) and the per-axle LKY.
        #[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
        #[serde(deny_unknown_fields)]
        #[allow(missing_docs)]
        pub struct TyreParams {
            pub fnomin_n: f64,
            pub unloaded_radius_m: f64,
            pub lky_front: f64,
            pub lky_rear: f64,
            $(pub $f: f64,)+
        }
        impl TyreParams {
            /// The coefficients that may have any sign, with their names.
            fn signed_fields(&self) -> impl Iterator<Item = (&'static str, f64)> + '_ {
                [$((stringify!($f), self.$f)),+].into_iter()
            }
        }
    };
}
tyre_params!(
    pcx1, pdx1, pdx2, pdx3, pex1, pex2, pex3, pex4, pkx1, pkx2, pkx3, phx1, phx2, pvx1, pvx2, pcy1,
    pdy1, pdy2, pdy3, pey1, pey2, pey3, pey4, pky1, pky2, pky3, phy1, phy2, phy3, pvy1, pvy2, pvy3,
    pvy4, qbz1, qbz2, qbz3, qbz4, qbz5, qbz9, qbz10, qcz1, qdz1, qdz2, qdz3, qdz4, qdz6, qdz7,
    qdz8, qdz9, qez1, qez2, qez3, qez4, qez5, qhz1, qhz2, qhz3, qhz4,
);

impl Params {
    /// Loads `"unladen"`, `"laden"` (bundled) or a TOML file at `name_or_path`.
    pub fn load(name_or_path: &str) -> Result<Params, ConfigError> {
        let (text, origin) = match name_or_path {
            "unladen" => (UNLADEN_TOML.to_owned(), "bundled set 'unladen'".to_owned()),
            "laden" => (LADEN_TOML.to_owned(), "bundled set 'laden'".to_owned()),
            path => {
                let t = std::fs::read_to_string(path).map_err(|e| ConfigError {
                    key: "vehicle.params".into(),
                    reason: format!("cannot read parameter file {path}: {e}"),
                })?;
                (t, format!("parameter file {path}"))
            }
        };
        Self::from_toml(&text, &origin)
    }

    /// Parses and validates a parameter TOML text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Params, ConfigError> {
        let p: Params = toml::from_str(text).map_err(|e| ConfigError {
            key: "vehicle.params".into(),
            reason: format!("{origin}: {}", e.message()),
        })?;
        p.validate().map_err(|e| ConfigError {
            key: e.key,
            reason: format!("{} (in {origin})", e.reason),
        })?;
        Ok(p)
    }

    /// Checks every number: finite, and positive (or non-negative) where it is physical.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let v = &self.vehicle;
        positive("vehicle.mass_kg", v.mass_kg)?;
        positive("vehicle.sprung_mass_kg", v.sprung_mass_kg)?;
        if v.sprung_mass_kg > v.mass_kg {
            return Err(err(
                "vehicle.sprung_mass_kg",
                "must not exceed vehicle.mass_kg",
            ));
        }
        positive("vehicle.yaw_inertia_kg_m2", v.yaw_inertia_kg_m2)?;
        positive("vehicle.roll_inertia_kg_m2", v.roll_inertia_kg_m2)?;
        finite("vehicle.roll_yaw_product_kg_m2", v.roll_yaw_product_kg_m2)?;
        positive("vehicle.cg_to_front_axle_m", v.cg_to_front_axle_m)?;
        positive("vehicle.cg_to_rear_axle_m", v.cg_to_rear_axle_m)?;
        positive("vehicle.track_m", v.track_m)?;
        positive("vehicle.cg_height_m", v.cg_height_m)?;
        positive("vehicle.roll_arm_m", v.roll_arm_m)?;
        positive(
            "vehicle.wheel_spin_inertia_kg_m2",
            v.wheel_spin_inertia_kg_m2,
        )?;
        positive("vehicle.wheel_radius_m", v.wheel_radius_m)?;
        positive(
            "vehicle.roll_stiffness_front_nm_rad",
            v.roll_stiffness_front_nm_rad,
        )?;
        positive(
            "vehicle.roll_stiffness_rear_nm_rad",
            v.roll_stiffness_rear_nm_rad,
        )?;
        non_negative(
            "vehicle.roll_damping_front_nms_rad",
            v.roll_damping_front_nms_rad,
        )?;
        non_negative(
            "vehicle.roll_damping_rear_nms_rad",
            v.roll_damping_rear_nms_rad,
        )?;
        positive("vehicle.gravity_m_s2", v.gravity_m_s2)?;
        non_negative("vehicle.rolling_resistance", v.rolling_resistance)?;
        positive(
            "vehicle.axle_cornering_stiffness_front_n_rad",
            v.axle_cornering_stiffness_front_n_rad,
        )?;
        positive(
            "vehicle.axle_cornering_stiffness_rear_n_rad",
            v.axle_cornering_stiffness_rear_n_rad,
        )?;
        positive(
            "vehicle.low_speed_slip_floor_m_s",
            v.low_speed_slip_floor_m_s,
        )?;
        let roll_k = v.roll_stiffness_front_nm_rad + v.roll_stiffness_rear_nm_rad;
        if roll_k <= v.sprung_mass_kg * v.gravity_m_s2 * v.roll_arm_m {
            return Err(err(
                "vehicle.roll_stiffness_front_nm_rad",
                "total roll stiffness must exceed m_s g h_s (else the body capsizes statically)",
            ));
        }

        let s = &self.speed_control;
        non_negative("speed_control.kp_nm_per_m_s", s.kp_nm_per_m_s)?;
        non_negative("speed_control.ki_nm_per_m", s.ki_nm_per_m)?;
        positive("speed_control.torque_limit_nm", s.torque_limit_nm)?;

        let w = &self.steering_wheel;
        positive("steering_wheel.j_sw_kg_m2", w.j_sw_kg_m2)?;
        non_negative("steering_wheel.b_sw_nms_rad", w.b_sw_nms_rad)?;
        positive("steering_wheel.c_sw_rad_nm", w.c_sw_rad_nm)?;
        positive("steering_wheel.j_sm_kg_m2", w.j_sm_kg_m2)?;
        non_negative("steering_wheel.b_sm_nms_rad", w.b_sm_nms_rad)?;
        positive("steering_wheel.c_sm_rad_nm", w.c_sm_rad_nm)?;
        positive("steering_wheel.r_sa_ohm", w.r_sa_ohm)?;
        positive("steering_wheel.l_sa_h", w.l_sa_h)?;
        positive("steering_wheel.k_sb_nm_a", w.k_sb_nm_a)?;
        positive("steering_wheel.gear_ratio", w.gear_ratio)?;
        positive("steering_wheel.voltage_limit_v", w.voltage_limit_v)?;

        let f = &self.front_wheel;
        positive("front_wheel.r_wa_ohm", f.r_wa_ohm)?;
        positive("front_wheel.l_wa_h", f.l_wa_h)?;
        positive("front_wheel.k_wb_nm_a", f.k_wb_nm_a)?;
        positive("front_wheel.j_wm_kg_m2", f.j_wm_kg_m2)?;
        non_negative("front_wheel.b_wm_nms_rad", f.b_wm_nms_rad)?;
        positive("front_wheel.c_wm_rad_nm", f.c_wm_rad_nm)?;
        positive("front_wheel.pinion_radius_m", f.pinion_radius_m)?;
        positive("front_wheel.steering_arm_m", f.steering_arm_m)?;
        positive("front_wheel.rack_mass_kg", f.rack_mass_kg)?;
        non_negative("front_wheel.b_r_ns_m", f.b_r_ns_m)?;
        positive("front_wheel.c_tr_rad_nm", f.c_tr_rad_nm)?;
        non_negative("front_wheel.b_tr_nms_rad", f.b_tr_nms_rad)?;
        positive("front_wheel.steer_inertia_kg_m2", f.steer_inertia_kg_m2)?;
        non_negative("front_wheel.mechanical_trail_m", f.mechanical_trail_m)?;
        positive("front_wheel.voltage_limit_v", f.voltage_limit_v)?;

        let c = &self.conventional;
        positive("conventional.j_s_kg_m2", c.j_s_kg_m2)?;
        non_negative("conventional.b_s_nms_rad", c.b_s_nms_rad)?;
        non_negative("conventional.k_s_nm_rad", c.k_s_nm_rad)?;
        positive("conventional.k_bd", c.k_bd)?;
        non_negative("conventional.k_a", c.k_a)?;
        positive(
            "conventional.overall_steering_ratio",
            c.overall_steering_ratio,
        )?;

        let t = &self.tyre;
        positive("tyre.fnomin_n", t.fnomin_n)?;
        positive("tyre.unloaded_radius_m", t.unloaded_radius_m)?;
        positive("tyre.lky_front", t.lky_front)?;
        positive("tyre.lky_rear", t.lky_rear)?;
        for (name, value) in t.signed_fields() {
            if !value.is_finite() {
                return Err(ConfigError {
                    key: format!("tyre.{name}"),
                    reason: format!("must be finite, got {value}"),
                });
            }
        }
        positive("tyre.pcx1", t.pcx1)?;
        positive("tyre.pcy1", t.pcy1)?;
        positive("tyre.qcz1", t.qcz1)?;
        if t.pky2 == 0.0 {
            return Err(err("tyre.pky2", "must not be 0 (divides the load in Ky)"));
        }
        Ok(())
    }
}

fn err(key: &str, reason: &str) -> ConfigError {
    ConfigError {
        key: key.into(),
        reason: reason.into(),
    }
}

pub(crate) fn finite(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError {
            key: key.into(),
            reason: format!("must be finite, got {v}"),
        })
    }
}

pub(crate) fn positive(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError {
            key: key.into(),
            reason: format!("must be finite and > 0, got {v}"),
        })
    }
}

pub(crate) fn non_negative(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError {
            key: key.into(),
            reason: format!("must be finite and >= 0, got {v}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_sets_load_and_validate() {
        let u = Params::load("unladen").unwrap();
        let l = Params::load("laden").unwrap();
        assert_eq!(u.vehicle.mass_kg, 1300.0);
        assert_eq!(l.vehicle.mass_kg, 1600.0);
        assert_eq!(l.vehicle.cg_to_front_axle_m, 1.315);
    }

    #[test]
    fn bad_value_names_its_key() {
        let bad = UNLADEN_TOML.replace("j_sw_kg_m2 = 0.04", "j_sw_kg_m2 = -0.04");
        let e = Params::from_toml(&bad, "test").unwrap_err();
        assert_eq!(e.key, "steering_wheel.j_sw_kg_m2");
        let bad = UNLADEN_TOML.replace("pdy1 = -0.990", "pdy1 = nan");
        let e = Params::from_toml(&bad, "test").unwrap_err();
        assert_eq!(e.key, "tyre.pdy1");
    }

    #[test]
    fn unknown_key_and_missing_file_are_errors() {
        let bad = UNLADEN_TOML.replace("[vehicle]\n", "[vehicle]\nmass_typo = 3.0\n");
        let e = Params::from_toml(&bad, "test").unwrap_err();
        assert_eq!(e.key, "vehicle.params");
        assert!(e.reason.contains("mass_typo"), "{}", e.reason);
        let e = Params::load("/nonexistent/params.toml").unwrap_err();
        assert_eq!(e.key, "vehicle.params");
    }
}
