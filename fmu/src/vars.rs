//! The variable table: the one list of the FMU's variables that both the C ABI ([`crate::ffi`])
//! and modelDescription.xml ([`crate::xml`]) are made from, so the two cannot drift.
//!
//! Value references: inputs 0.., Real outputs 100.., the Integer output 200, parameters
//! 1000.. (in [`ParamSpace`] order).

use bus_types::PlantTruth;

/// One input (causality input, Real, held over the communication step).
#[derive(Debug, Clone, Copy)]
pub struct Input {
    /// Name, as the `signals.csv` column it is recorded in.
    pub name: &'static str,
    /// Unit.
    pub unit: &'static str,
    /// What it is.
    pub description: &'static str,
}

/// The inputs, in value-reference order.
pub const INPUTS: [Input; 4] = [
    Input {
        name: "driver_torque",
        unit: "N m",
        description: "driver torque on the rim, held over the step",
    },
    Input {
        name: "v_s",
        unit: "V",
        description: "steering-wheel motor voltage command, held over the step",
    },
    Input {
        name: "v_w",
        unit: "V",
        description: "front-wheel motor voltage command, held over the step",
    },
    Input {
        name: "speed_target",
        unit: "m/s",
        description: "speed target of the plant's speed controller (default: speed_kmh / 3.6)",
    },
];
/// Index of `driver_torque` in [`INPUTS`] (= its value reference).
pub const IN_DRIVER_TORQUE: usize = 0;
/// Index of `v_s`.
pub const IN_V_S: usize = 1;
/// Index of `v_w`.
pub const IN_V_W: usize = 2;
/// Index of `speed_target`.
pub const IN_SPEED_TARGET: usize = 3;

/// One Real output, read from the plant's truth at the end of the step.
#[derive(Debug, Clone, Copy)]
pub struct Output {
    /// Name: the `signals.csv` column of the same quantity.
    pub name: &'static str,
    /// Unit.
    pub unit: &'static str,
    /// What it is.
    pub description: &'static str,
    /// The value in the truth.
    pub get: fn(&PlantTruth) -> f64,
}

/// First value reference of the Real outputs.
pub const VR_OUTPUT0: u32 = 100;
/// Value reference of the Integer output `plant_status`.
pub const VR_PLANT_STATUS: u32 = 200;
/// First value reference of the parameters.
pub const VR_PARAM0: u32 = 1000;
/// Name of the Integer output.
pub const PLANT_STATUS: &str = "plant_status";

macro_rules! outputs {
    ($($name:ident: $unit:literal, $desc:literal, $field:ident;)+) => {
        /// The Real outputs, in value-reference order (from [`VR_OUTPUT0`]).
        pub const REAL_OUTPUTS: &[Output] = &[$(Output {
            name: stringify!($name),
            unit: $unit,
            description: $desc,
            get: |t: &PlantTruth| t.$field,
        }),+];
    };
}

outputs! {
    x: "m", "CG position, global x", x_m;
    y: "m", "CG position, global y (left)", y_m;
    psi: "rad", "heading", psi_rad;
    vx: "m/s", "body longitudinal velocity", vx_m_s;
    vy: "m/s", "body lateral velocity", vy_m_s;
    yaw_rate: "rad/s", "yaw rate", yaw_rate_rad_s;
    ay: "m/s2", "lateral acceleration at the CG", ay_m_s2;
    roll: "rad", "roll angle, positive outward in a left turn", roll_rad;
    steer_wheel_angle: "rad", "steering-wheel angle", steer_wheel_angle_rad;
    steer_wheel_rate: "rad/s", "steering-wheel rate", steer_wheel_rate_rad_s;
    road_wheel_angle: "rad", "road-wheel steer angle", road_wheel_angle_rad;
    sw_motor_torque: "N m", "steering-wheel motor torque", sw_motor_torque_nm;
    fw_motor_torque: "N m", "front-wheel motor torque", fw_motor_torque_nm;
    aligning_torque: "N m", "self-aligning torque, both front wheels", aligning_torque_nm;
    driver_torque_applied: "N m", "driver torque the plant applied over the last step", driver_torque_nm;
    v_s_applied: "V", "steering-wheel motor voltage applied (after the supply limit)", sw_motor_voltage_v;
    v_w_applied: "V", "front-wheel motor voltage applied (after the supply limit)", fw_motor_voltage_v;
}

/// What the variable of a value reference is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Var {
    /// An input, by index into [`INPUTS`].
    Input(usize),
    /// A Real output, by index into [`REAL_OUTPUTS`].
    Output(usize),
    /// The Integer output `plant_status`.
    PlantStatus,
    /// A parameter, by index into the [`ParamSpace`].
    Param(usize),
}

/// The variable of value reference `vr`, given `n_params` parameters.
pub fn lookup(vr: u32, n_params: usize) -> Option<Var> {
    let v = vr as usize;
    if v < INPUTS.len() {
        Some(Var::Input(v))
    } else if (VR_OUTPUT0 as usize..VR_OUTPUT0 as usize + REAL_OUTPUTS.len()).contains(&v) {
        Some(Var::Output(v - VR_OUTPUT0 as usize))
    } else if vr == VR_PLANT_STATUS {
        Some(Var::PlantStatus)
    } else if (VR_PARAM0 as usize..VR_PARAM0 as usize + n_params).contains(&v) {
        Some(Var::Param(v - VR_PARAM0 as usize))
    } else {
        None
    }
}

/// One parameter (causality parameter, variability fixed: set before
/// `fmi2ExitInitializationMode`).
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// Name: `speed_kmh`, `mu`, or `params.<section>.<key>` of the parameter set.
    pub name: String,
    /// The exported default.
    pub start: f64,
    /// Unit (only where the name does not carry it).
    pub unit: Option<&'static str>,
    /// What it is.
    pub description: String,
}
