//! Scenario section `[ecu]`: the ECU's mode and its own calibration.
//!
//! The ECU carries its own copy of every plant parameter it needs (it must not depend on the
//! plant crate, and a real ECU is calibrated, not told the truth). The calibration is the
//! nominal **unladen** vehicle of the paper (Tables 4-6): the AFS is designed on the nominal
//! parameters and has to stay robust on the laden plant (docs/physics.md A4). Every field names its
//! unit and source; sub-tables (`[ecu.afs]`, `[ecu.front_wheel]`, ...) may be given partially,
//! missing keys take the defaults below.

use crate::ConfigError;
use bus_types::EcuMode;
use serde::Deserialize;

/// Scenario section `[ecu]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EcuConfig {
    /// Controller set: "sbw-afs", "sbw", "conventional", "open-loop".
    #[serde(default = "default_mode")]
    pub mode: String,
    /// Nominal vehicle used by the yaw reference, the AFS and the observer.
    #[serde(default)]
    pub vehicle: VehicleCalibration,
    /// Yaw-rate reference (eq 63-64) and steering-feel reference model (eq 69).
    #[serde(default)]
    pub reference: ReferenceConfig,
    /// AFS sliding-mode yaw controller (eq 53-66).
    #[serde(default)]
    pub afs: AfsConfig,
    /// Lateral-velocity observer.
    #[serde(default)]
    pub observer: ObserverConfig,
    /// Steering-wheel motor PID (eq 67-71).
    #[serde(default)]
    pub sw_pid: SwPidConfig,
    /// Front-wheel model terms and sliding-mode controller (eq 72-85).
    #[serde(default)]
    pub front_wheel: FrontWheelConfig,
    /// Fixed voltages of the `open-loop` mode.
    #[serde(default)]
    pub open_loop: OpenLoopConfig,
    /// Per-signal plausibility limits.
    #[serde(default)]
    pub monitor: MonitorConfig,
    /// Debounce and recovery of the degradation state machine.
    #[serde(default)]
    pub state: StateConfig,
    /// Two-channel redundancy (`[ecu.redundancy]`, used by `redundancy::EcuChannel` only).
    #[serde(default)]
    pub redundancy: crate::redundancy::config::RedundancyConfig,
}

fn default_mode() -> String {
    "sbw-afs".into()
}

impl Default for EcuConfig {
    fn default() -> Self {
        Self {
            mode: default_mode(),
            vehicle: VehicleCalibration::default(),
            reference: ReferenceConfig::default(),
            afs: AfsConfig::default(),
            observer: ObserverConfig::default(),
            sw_pid: SwPidConfig::default(),
            front_wheel: FrontWheelConfig::default(),
            open_loop: OpenLoopConfig::default(),
            monitor: MonitorConfig::default(),
            state: StateConfig::default(),
            redundancy: crate::redundancy::config::RedundancyConfig::default(),
        }
    }
}

/// Parses the scenario's mode string.
pub fn parse_mode(s: &str) -> Option<EcuMode> {
    match s {
        "sbw-afs" => Some(EcuMode::SbwAfs),
        "sbw" => Some(EcuMode::Sbw),
        "conventional" => Some(EcuMode::Conventional),
        "open-loop" => Some(EcuMode::OpenLoop),
        _ => None,
    }
}

/// Nominal (unladen) vehicle, paper Tables 4 and 5.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleCalibration {
    /// Vehicle mass m \[kg\]. Table 4 unladen: 1300.
    pub mass_kg: f64,
    /// Yaw moment of inertia I_zz [kg m^2]. Table 4 unladen: 1808.8.
    pub yaw_inertia_kg_m2: f64,
    /// CG to front axle l_f \[m\]. Table 4 unladen: 1.2247.
    pub cg_to_front_axle_m: f64,
    /// CG to rear axle l_r \[m\]. Table 4 unladen: 1.4373.
    pub cg_to_rear_axle_m: f64,
    /// Front axle cornering stiffness C_f (both tyres) [N/rad]. Table 5: 165000.
    pub front_cornering_stiffness_n_rad: f64,
    /// Rear axle cornering stiffness C_r (both tyres) [N/rad]. Table 5: 165000.
    pub rear_cornering_stiffness_n_rad: f64,
    /// Overall steering ratio OSR [-] (steering-wheel angle / road-wheel angle). Paper eq 64: 17.4.
    pub overall_steering_ratio: f64,
    /// Road friction assumed by the yaw-rate bound [-]. Paper section 6: 0.9.
    pub road_friction: f64,
    /// Fraction of the friction limit allowed for the reference yaw rate [-].
    /// docs/physics.md A3: 0.85.
    pub friction_bound_factor: f64,
    /// Gravitational acceleration g [m/s^2]. Table 5: 9.81.
    pub gravity_m_s2: f64,
    /// Pneumatic + mechanical trail t_p + t_m \[m\] of eq 71, for the aligning-torque estimate
    /// used when the rack-force sensor is lost. docs/physics.md S7: 0.025 + 0.02.
    pub total_trail_m: f64,
}

impl Default for VehicleCalibration {
    fn default() -> Self {
        Self {
            mass_kg: 1300.0,
            yaw_inertia_kg_m2: 1808.8,
            cg_to_front_axle_m: 1.2247,
            cg_to_rear_axle_m: 1.4373,
            front_cornering_stiffness_n_rad: 165_000.0,
            rear_cornering_stiffness_n_rad: 165_000.0,
            overall_steering_ratio: 17.4,
            road_friction: 0.9,
            friction_bound_factor: 0.85,
            gravity_m_s2: 9.81,
            total_trail_m: 0.045,
        }
    }
}

/// Where the driver's road-wheel angle delta_f = SW / OSR is taken from.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum SteerSource {
    /// The steering-feel reference angle delta_sd (eq 64 as printed); its rate is a model
    /// state, so gamma_d's derivative is analytic and noise-free.
    #[default]
    Reference,
    /// The measured steering-wheel angle; its rate is the low-passed SW-rate sensor.
    Measured,
}

/// Reference generation: eq 63-64 and the steering-feel model eq 69 (docs/physics.md S7).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ReferenceConfig {
    /// Source of delta_f for the yaw reference and the plain-ratio road-wheel command.
    pub steer_source: SteerSource,
    /// Feel-model inertia J_s [kg m^2]. docs/physics.md S7: J_sw + J_sm/G^2 = 0.042.
    pub inertia_kg_m2: f64,
    /// Feel-model damping B_s [N m s/rad].
    /// docs/physics.md S7: B_sw + (B_sm + K_sb^2/R_sa)/G^2 = 0.289.
    pub damping_nm_s_rad: f64,
    /// Feel-model centring stiffness K_s [N m/rad]. docs/physics.md S7: 0-10; 0.5 gives a gentle
    /// return at standstill where the aligning torque vanishes (see `aligning_torque_scale`).
    pub stiffness_nm_rad: f64,
    /// Torsion-bar to driver-torque ratio K_bd [-]. docs/physics.md S7: 1.
    pub torsion_bar_ratio: f64,
    /// Aligning-torque feedback scale k_a [-]. docs/physics.md S7: 1/OSR = 0.057 (unassisted)
    /// down to 0.02 (assisted). 0.006 chosen: the SW motor holds the driver torque in a curve, at the
    /// motor G (K_s delta_sd + k_a T_a); with T_a = 124 N m at 0.4 g (docs/physics.md 5.2) that is
    /// 0.49 (0.5 x 0.38 + 0.006 x 124) = 0.46 N m, inside the paper's 0.5 N m rating.
    pub aligning_torque_scale: f64,
    /// Steering-wheel (rim + column) inertia J_sw [kg m^2]. Table 6: 0.04. The column torque
    /// sensor sits below the wheel, so the driver torque is reconstructed as
    /// T_col + J_sw theta'' + B_sw theta' (eq 25).
    pub wheel_inertia_kg_m2: f64,
    /// Steering-wheel viscous damping B_sw [N m s/rad]. Table 6: 0.225.
    pub wheel_damping_nm_s_rad: f64,
    /// Low-pass time constant of the SW acceleration used in that reconstruction \[s\].
    pub accel_filter_tau_s: f64,
    /// Steering-wheel angle lock of the feel model \[rad\]: road-wheel lock 35 deg x OSR = 10.6.
    pub angle_limit_rad: f64,
    /// Time constant of the low-pass on the SW-rate sensor when `steer_source = "measured"` \[s\].
    /// docs/physics.md A2: about 20 ms.
    pub rate_filter_tau_s: f64,
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        Self {
            steer_source: SteerSource::Reference,
            inertia_kg_m2: 0.042,
            damping_nm_s_rad: 0.289,
            stiffness_nm_rad: 0.5,
            torsion_bar_ratio: 1.0,
            aligning_torque_scale: 0.006,
            wheel_inertia_kg_m2: 0.04,
            wheel_damping_nm_s_rad: 0.225,
            accel_filter_tau_s: 0.005,
            angle_limit_rad: 10.6,
            rate_filter_tau_s: 0.02,
        }
    }
}

/// Which lateral velocity the AFS law uses.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum VySource {
    /// The 2-DOF observer estimate (see `observer`).
    #[default]
    Observer,
    /// V_y = 0 (drops the a21 V_y term): shows how much the AFS depends on the estimate.
    Zero,
}

/// AFS sliding-mode controller, eq 53-66 with docs/physics.md A1-A3.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct AfsConfig {
    /// Sliding-surface convergence rate lambda_1 [1/s]. docs/physics.md A2 suggests 5-10; 15 chosen
    /// (docs/ecu.md: laden bicycle + 40 ms actuator lag, stable down to a 100 ms lag).
    pub lambda_1_s: f64,
    /// Switching gain beta_1 [rad/s^2]: bound on the yaw-acceleration model error, laden vs
    /// nominal a21 V_y at 100 km/h is about 0.3. docs/physics.md A2: 0.05-0.2; 0.5 chosen.
    pub beta_1_rad_s2: f64,
    /// Boundary-layer thickness phi_1 [rad/s] (eq 62). docs/physics.md A2: 0.01-0.02.
    pub phi_1_rad_s: f64,
    /// Authority limit on the correction |delta_c| \[rad\] (road wheel).
    pub max_correction_rad: f64,
    /// Below this speed the AFS is off; it fades in linearly up to twice this speed [m/s]
    /// (the bicycle model is singular at V_x = 0).
    pub min_speed_m_s: f64,
    /// Lateral velocity used in the law.
    pub lateral_velocity_source: VySource,
}

impl Default for AfsConfig {
    fn default() -> Self {
        Self {
            lambda_1_s: 15.0,
            beta_1_rad_s2: 0.5,
            phi_1_rad_s: 0.02,
            max_correction_rad: 0.15,
            min_speed_m_s: 5.0,
            lateral_velocity_source: VySource::Observer,
        }
    }
}

/// Lateral-velocity observer on the nominal 2-DOF model (see `observer`).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ObserverConfig {
    /// Weight k of the measured lateral acceleration against the model's (0 = pure model,
    /// 1 = pure kinematic integration) [-]. 0.8: kinematics dominate transients, the tyre model
    /// removes drift with time constant 1/((1-k)(C_f+C_r)/(m V)) (0.55 s at 100 km/h).
    pub accel_weight: f64,
    /// Yaw-rate innovation gain l_gamma [1/s].
    pub yaw_gain_s: f64,
    /// Below this speed the estimate is held at 0 [m/s].
    pub min_speed_m_s: f64,
    /// Yaw-rate cross-check threshold |gamma_m - gamma_model| [rad/s] (see `observer`).
    pub yaw_mismatch_rad_s: f64,
    /// Consecutive cycles over the threshold before the yaw rate is judged implausible \[cycles\].
    pub yaw_mismatch_cycles: u32,
}

impl Default for ObserverConfig {
    fn default() -> Self {
        Self {
            accel_weight: 0.8,
            yaw_gain_s: 50.0,
            min_speed_m_s: 2.0,
            yaw_mismatch_rad_s: 0.15,
            yaw_mismatch_cycles: 100,
        }
    }
}

/// Steering-wheel motor PID, docs/physics.md 5.1 / S8.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SwPidConfig {
    /// Proportional gain K_p [V/rad]. docs/physics.md 5.1: 20 (crossover 2.8 Hz, PM 58 deg,
    /// GM 9.1 dB).
    pub kp_v_rad: f64,
    /// Integral gain K_i [V/(rad s)]. docs/physics.md 5.1: 30.
    pub ki_v_rad_s: f64,
    /// Derivative gain K_d [V s/rad]. docs/physics.md 5.1: 1.
    pub kd_v_s_rad: f64,
    /// Derivative filter corner \[Hz\]. docs/physics.md 5.1: 200.
    pub derivative_filter_hz: f64,
    /// Voltage clamp \[V\]. docs/physics.md S6: +/-12.
    pub voltage_limit_v: f64,
    /// Torque feedforward [V/(N m)]: the voltage that makes the motor hold one N m at the column
    /// at standstill, R_sa G / K_sb = 0.1685 x 0.49 / 0.045 = 1.835 (Table 6). The feel model's
    /// J_s and B_s are the wheel's own (with the shorted motor's back-EMF damping), so the motor
    /// only has to add K_s delta_sd + k_a T_a + (1 - K_bd) T_d: fed forward, the PID corrects
    /// the rest. 0 disables.
    pub feedforward_v_per_nm: f64,
    /// Sign of the plant: SW rate per volt has this sign. Table 3 m4 < 0 (eq 27/28 gyrator
    /// signs, docs/physics.md S3): -1. Set +1 if the plant flips the gyrator.
    pub plant_sign: f64,
}

impl Default for SwPidConfig {
    fn default() -> Self {
        Self {
            kp_v_rad: 20.0,
            ki_v_rad_s: 30.0,
            kd_v_s_rad: 1.0,
            derivative_filter_hz: 200.0,
            voltage_limit_v: 12.0,
            feedforward_v_per_nm: 0.1685 * 0.49 / 0.045,
            plant_sign: -1.0,
        }
    }
}

/// Front-wheel model terms (eq 72-75, docs/physics.md F6-F7) and SMC gains (F8-F9).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct FrontWheelConfig {
    /// Motor-to-kingpin ratio r_s [-]. docs/physics.md F7 with G_r = 0.128 m: G_r/G_mr = 17.4.
    pub steer_ratio: f64,
    /// Effective steer inertia J_w at the kingpin [kg m^2]. F7: I_w + M_r G_r^2 + J_wm r_s^2 = 2.44.
    pub inertia_kg_m2: f64,
    /// Effective viscous damping B_w [N m s/rad]. F7: B_tr + B_r G_r^2 + B_wm r_s^2 = 41.7.
    pub damping_nm_s_rad: f64,
    /// Motor efficiency kappa [-]. 1.0: the plant's motor delivers K_wb i without loss (F7
    /// suggests 0.9 if unknown; a design model with 0.9 steers the wheel 5 % past its command).
    pub motor_efficiency: f64,
    /// Motor torque / back-EMF constant K_wb [N m/A]. Table 6: 0.65.
    pub motor_constant_nm_a: f64,
    /// Armature resistance R_wa \[ohm\]. Table 6: 0.21.
    pub armature_resistance_ohm: f64,
    /// Estimated kingpin friction amplitude T_f0 [N m] in T_f = T_f0 tanh(rate/scale)
    /// (docs/physics.md F10). 0: left to the robustness term; align with the plant's value.
    pub friction_torque_nm: f64,
    /// Rate scale of the tanh friction [rad/s]. F10: 0.01.
    pub friction_rate_scale_rad_s: f64,
    /// Sliding-surface slope lambda_2 [1/s]. F9: 15-25, below a third of the 84 rad/s tie-rod mode.
    pub lambda_2_s: f64,
    /// Reaching margin eta [rad/s^2] (eq 84). F9: 1-5.
    pub eta_rad_s2: f64,
    /// Constant part of the model-error bound F [rad/s^2] (eq 77): covers about 49 N m of
    /// unmodelled friction at J_w = 2.44.
    pub uncertainty_abs_rad_s2: f64,
    /// Relative part of F, times |f_hat| [-]. F9: 0.2.
    pub uncertainty_rel: f64,
    /// Boundary-layer thickness phi_2 [rad/s] (eq 85). F9 suggests 0.02-0.05; 0.1 chosen: same
    /// tracking error on the 6-state bond-graph plant, a third of the voltage activity.
    pub phi_2_rad_s: f64,
    /// Voltage clamp \[V\]. docs/physics.md S6: +/-42.
    pub voltage_limit_v: f64,
    /// Motor torque limit, enforced as a current limit through the voltage window
    /// E +/- R_wa I_max [N m]. Paper section 6: 15 N m max. 0 disables it.
    pub motor_torque_limit_nm: f64,
    /// Road-wheel angle limit of the command \[rad\]. docs/physics.md A2: 35 deg = 0.61.
    pub angle_limit_rad: f64,
    /// Road-wheel rate limit of the command [rad/s]; the motor's 500 rpm gives 3.0 at r_s = 17.4.
    pub rate_limit_rad_s: f64,
    /// Natural frequency of the critically damped command filter that makes the smooth
    /// delta_wd, its rate and acceleration for the SMC [rad/s].
    pub command_filter_omega_rad_s: f64,
    /// Low-pass time constant of the fallback derivative of the road-wheel angle, used when the
    /// road-wheel rate sensor is invalid \[s\].
    pub rate_fallback_tau_s: f64,
}

impl Default for FrontWheelConfig {
    fn default() -> Self {
        Self {
            steer_ratio: 17.4,
            inertia_kg_m2: 2.44,
            damping_nm_s_rad: 41.7,
            motor_efficiency: 1.0,
            motor_constant_nm_a: 0.65,
            armature_resistance_ohm: 0.21,
            friction_torque_nm: 0.0,
            friction_rate_scale_rad_s: 0.01,
            lambda_2_s: 20.0,
            eta_rad_s2: 5.0,
            uncertainty_abs_rad_s2: 20.0,
            uncertainty_rel: 0.2,
            phi_2_rad_s: 0.1,
            voltage_limit_v: 42.0,
            motor_torque_limit_nm: 15.0,
            angle_limit_rad: 0.61,
            rate_limit_rad_s: 2.0,
            command_filter_omega_rad_s: 50.0,
            rate_fallback_tau_s: 0.005,
        }
    }
}

/// Fixed voltages of the `open-loop` mode (plant identification).
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct OpenLoopConfig {
    /// Steering-wheel motor voltage from `start_s` on \[V\].
    pub sw_motor_voltage_v: f64,
    /// Front-wheel motor voltage from `start_s` on \[V\].
    pub fw_motor_voltage_v: f64,
    /// Time from which the voltages are applied (0 V before) \[s\].
    pub start_s: f64,
}

/// Plausibility limits of one sensor channel.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ChannelLimits {
    /// Largest plausible magnitude [channel unit].
    pub max_abs: f64,
    /// Largest plausible rate of change [channel unit / s].
    pub max_rate_per_s: f64,
    /// Allowance for noise and quantisation added to `max_rate_per_s * dt` [channel unit].
    pub jump_margin: f64,
}

const fn lim(max_abs: f64, max_rate_per_s: f64, jump_margin: f64) -> ChannelLimits {
    ChannelLimits {
        max_abs,
        max_rate_per_s,
        jump_margin,
    }
}

/// Per-channel plausibility limits (range and rate). A channel table replaces all three values.
/// Defaults are physical bounds of the paper's car with margin, see docs/ecu.md.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct MonitorConfig {
    /// Steering-wheel angle \[rad\]: lock 10.6 rad, hand speed 30 rad/s.
    pub steer_wheel_angle: ChannelLimits,
    /// Steering-wheel rate [rad/s].
    pub steer_wheel_rate: ChannelLimits,
    /// Column torque [N m].
    pub column_torque: ChannelLimits,
    /// Road-wheel angle \[rad\]: lock 0.61 rad, motor-limited rate 3 rad/s.
    pub road_wheel_angle: ChannelLimits,
    /// Road-wheel rate [rad/s].
    pub road_wheel_rate: ChannelLimits,
    /// Yaw rate [rad/s].
    pub yaw_rate: ChannelLimits,
    /// Lateral acceleration [m/s^2] (feed-through of the steer rate gives large jerks).
    pub lateral_accel: ChannelLimits,
    /// Longitudinal speed [m/s].
    pub speed: ChannelLimits,
    /// Aligning torque, both wheels [N m].
    pub aligning_torque: ChannelLimits,
    /// Steering-wheel motor current \[A\].
    pub sw_motor_current: ChannelLimits,
    /// Front-wheel motor current \[A\].
    pub fw_motor_current: ChannelLimits,
}

impl Default for MonitorConfig {
    fn default() -> Self {
        Self {
            steer_wheel_angle: lim(12.0, 30.0, 0.01),
            steer_wheel_rate: lim(40.0, 3000.0, 0.5),
            column_torque: lim(40.0, 5000.0, 0.5),
            road_wheel_angle: lim(0.7, 5.0, 0.002),
            road_wheel_rate: lim(6.0, 2000.0, 0.2),
            yaw_rate: lim(2.5, 20.0, 0.02),
            lateral_accel: lim(15.0, 1000.0, 1.0),
            speed: lim(70.0, 15.0, 0.2),
            aligning_torque: lim(2000.0, 2.0e5, 20.0),
            sw_motor_current: lim(100.0, 1.0e6, 5.0),
            fw_motor_current: lim(150.0, 1.0e6, 5.0),
        }
    }
}

impl MonitorConfig {
    /// Limits in `SensorChannel` code order.
    pub fn as_array(&self) -> [ChannelLimits; 11] {
        [
            self.steer_wheel_angle,
            self.steer_wheel_rate,
            self.column_torque,
            self.road_wheel_angle,
            self.road_wheel_rate,
            self.yaw_rate,
            self.lateral_accel,
            self.speed,
            self.aligning_torque,
            self.sw_motor_current,
            self.fw_motor_current,
        ]
    }
}

/// Debounce and recovery of the state machine (see `state`).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct StateConfig {
    /// Consecutive cycles without a usable frame before SafeState \[cycles\].
    pub frame_loss_cycles: u32,
    /// Consecutive usable frames with the road-wheel angle bad before SafeState \[cycles\].
    pub road_wheel_loss_cycles: u32,
    /// Consecutive usable frames with the SW angle bad before HoldAndRamp \[cycles\].
    pub steer_wheel_loss_cycles: u32,
    /// Consecutive usable frames with yaw rate, lateral acceleration or speed bad before
    /// DegradedNoAfs \[cycles\].
    pub yaw_loss_cycles: u32,
    /// Consecutive clean cycles before returning to a less degraded state \[cycles\].
    pub recovery_cycles: u32,
    /// HoldAndRamp: cycles the last road-wheel command is held before the ramp starts \[cycles\].
    pub hold_cycles: u32,
    /// HoldAndRamp: ramp rate of the road-wheel command towards its fallback target [rad/s].
    pub ramp_rate_rad_s: f64,
}

impl Default for StateConfig {
    fn default() -> Self {
        Self {
            frame_loss_cycles: 5,
            road_wheel_loss_cycles: 3,
            steer_wheel_loss_cycles: 3,
            yaw_loss_cycles: 5,
            recovery_cycles: 50,
            hold_cycles: 50,
            ramp_rate_rad_s: 0.1,
        }
    }
}

fn err(key: &str, reason: &str) -> ConfigError {
    ConfigError {
        key: format!("ecu.{key}"),
        reason: reason.into(),
    }
}

fn positive(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(err(key, &format!("must be a positive number, got {v}")))
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(err(key, &format!("must be a number >= 0, got {v}")))
    }
}

impl EcuConfig {
    /// Checks every value; returns the first error, naming its dotted key.
    pub fn validate(&self) -> Result<EcuMode, ConfigError> {
        let mode = parse_mode(&self.mode).ok_or_else(|| {
            err(
                "mode",
                &format!(
                    "unknown mode {:?}; expected sbw-afs, sbw, conventional or open-loop",
                    self.mode
                ),
            )
        })?;
        let v = &self.vehicle;
        positive("vehicle.mass_kg", v.mass_kg)?;
        positive("vehicle.yaw_inertia_kg_m2", v.yaw_inertia_kg_m2)?;
        positive("vehicle.cg_to_front_axle_m", v.cg_to_front_axle_m)?;
        positive("vehicle.cg_to_rear_axle_m", v.cg_to_rear_axle_m)?;
        positive(
            "vehicle.front_cornering_stiffness_n_rad",
            v.front_cornering_stiffness_n_rad,
        )?;
        positive(
            "vehicle.rear_cornering_stiffness_n_rad",
            v.rear_cornering_stiffness_n_rad,
        )?;
        positive("vehicle.overall_steering_ratio", v.overall_steering_ratio)?;
        positive("vehicle.road_friction", v.road_friction)?;
        positive("vehicle.friction_bound_factor", v.friction_bound_factor)?;
        positive("vehicle.gravity_m_s2", v.gravity_m_s2)?;
        non_negative("vehicle.total_trail_m", v.total_trail_m)?;
        let l = v.cg_to_front_axle_m + v.cg_to_rear_axle_m;
        let ku = v.mass_kg
            * (v.cg_to_rear_axle_m * v.rear_cornering_stiffness_n_rad
                - v.cg_to_front_axle_m * v.front_cornering_stiffness_n_rad)
            / (l * v.front_cornering_stiffness_n_rad * v.rear_cornering_stiffness_n_rad);
        if ku < 0.0 {
            // An oversteering calibration makes eq 63 singular at the critical speed.
            return Err(err(
                "vehicle",
                "the calibration oversteers (K_u < 0): eq 63 has a critical speed",
            ));
        }
        let r = &self.reference;
        positive("reference.inertia_kg_m2", r.inertia_kg_m2)?;
        positive("reference.damping_nm_s_rad", r.damping_nm_s_rad)?;
        non_negative("reference.stiffness_nm_rad", r.stiffness_nm_rad)?;
        non_negative("reference.torsion_bar_ratio", r.torsion_bar_ratio)?;
        non_negative("reference.aligning_torque_scale", r.aligning_torque_scale)?;
        positive("reference.angle_limit_rad", r.angle_limit_rad)?;
        non_negative("reference.wheel_inertia_kg_m2", r.wheel_inertia_kg_m2)?;
        non_negative("reference.wheel_damping_nm_s_rad", r.wheel_damping_nm_s_rad)?;
        non_negative("reference.accel_filter_tau_s", r.accel_filter_tau_s)?;
        non_negative("reference.rate_filter_tau_s", r.rate_filter_tau_s)?;
        let a = &self.afs;
        positive("afs.lambda_1_s", a.lambda_1_s)?;
        positive("afs.beta_1_rad_s2", a.beta_1_rad_s2)?;
        positive("afs.phi_1_rad_s", a.phi_1_rad_s)?;
        non_negative("afs.max_correction_rad", a.max_correction_rad)?;
        positive("afs.min_speed_m_s", a.min_speed_m_s)?;
        let o = &self.observer;
        if !(o.accel_weight.is_finite() && (0.0..1.0).contains(&o.accel_weight)) {
            return Err(err(
                "observer.accel_weight",
                "must be in [0, 1) (1 would drift without bound)",
            ));
        }
        positive("observer.yaw_gain_s", o.yaw_gain_s)?;
        positive("observer.min_speed_m_s", o.min_speed_m_s)?;
        positive("observer.yaw_mismatch_rad_s", o.yaw_mismatch_rad_s)?;
        if o.yaw_mismatch_cycles == 0 {
            return Err(err(
                "observer.yaw_mismatch_cycles",
                "must be at least 1 cycle",
            ));
        }
        let p = &self.sw_pid;
        non_negative("sw_pid.kp_v_rad", p.kp_v_rad)?;
        non_negative("sw_pid.ki_v_rad_s", p.ki_v_rad_s)?;
        non_negative("sw_pid.kd_v_s_rad", p.kd_v_s_rad)?;
        positive("sw_pid.derivative_filter_hz", p.derivative_filter_hz)?;
        positive("sw_pid.voltage_limit_v", p.voltage_limit_v)?;
        non_negative("sw_pid.feedforward_v_per_nm", p.feedforward_v_per_nm)?;
        if p.plant_sign != 1.0 && p.plant_sign != -1.0 {
            return Err(err("sw_pid.plant_sign", "must be 1 or -1"));
        }
        let f = &self.front_wheel;
        positive("front_wheel.steer_ratio", f.steer_ratio)?;
        positive("front_wheel.inertia_kg_m2", f.inertia_kg_m2)?;
        non_negative("front_wheel.damping_nm_s_rad", f.damping_nm_s_rad)?;
        positive("front_wheel.motor_efficiency", f.motor_efficiency)?;
        positive("front_wheel.motor_constant_nm_a", f.motor_constant_nm_a)?;
        positive(
            "front_wheel.armature_resistance_ohm",
            f.armature_resistance_ohm,
        )?;
        non_negative("front_wheel.friction_torque_nm", f.friction_torque_nm)?;
        positive(
            "front_wheel.friction_rate_scale_rad_s",
            f.friction_rate_scale_rad_s,
        )?;
        positive("front_wheel.lambda_2_s", f.lambda_2_s)?;
        positive("front_wheel.eta_rad_s2", f.eta_rad_s2)?;
        non_negative(
            "front_wheel.uncertainty_abs_rad_s2",
            f.uncertainty_abs_rad_s2,
        )?;
        non_negative("front_wheel.uncertainty_rel", f.uncertainty_rel)?;
        positive("front_wheel.phi_2_rad_s", f.phi_2_rad_s)?;
        positive("front_wheel.voltage_limit_v", f.voltage_limit_v)?;
        non_negative("front_wheel.motor_torque_limit_nm", f.motor_torque_limit_nm)?;
        positive("front_wheel.angle_limit_rad", f.angle_limit_rad)?;
        positive("front_wheel.rate_limit_rad_s", f.rate_limit_rad_s)?;
        positive(
            "front_wheel.command_filter_omega_rad_s",
            f.command_filter_omega_rad_s,
        )?;
        non_negative("front_wheel.rate_fallback_tau_s", f.rate_fallback_tau_s)?;
        let ol = &self.open_loop;
        if !(ol.sw_motor_voltage_v.is_finite()
            && ol.sw_motor_voltage_v.abs() <= self.sw_pid.voltage_limit_v)
        {
            return Err(err(
                "open_loop.sw_motor_voltage_v",
                "must be a number within sw_pid.voltage_limit_v",
            ));
        }
        if !(ol.fw_motor_voltage_v.is_finite() && ol.fw_motor_voltage_v.abs() <= f.voltage_limit_v)
        {
            return Err(err(
                "open_loop.fw_motor_voltage_v",
                "must be a number within front_wheel.voltage_limit_v",
            ));
        }
        non_negative("open_loop.start_s", ol.start_s)?;
        let names = [
            "steer_wheel_angle",
            "steer_wheel_rate",
            "column_torque",
            "road_wheel_angle",
            "road_wheel_rate",
            "yaw_rate",
            "lateral_accel",
            "speed",
            "aligning_torque",
            "sw_motor_current",
            "fw_motor_current",
        ];
        for (name, l) in names.iter().zip(self.monitor.as_array()) {
            positive(&format!("monitor.{name}.max_abs"), l.max_abs)?;
            positive(&format!("monitor.{name}.max_rate_per_s"), l.max_rate_per_s)?;
            non_negative(&format!("monitor.{name}.jump_margin"), l.jump_margin)?;
        }
        let s = &self.state;
        for (key, n) in [
            ("state.frame_loss_cycles", s.frame_loss_cycles),
            ("state.road_wheel_loss_cycles", s.road_wheel_loss_cycles),
            ("state.steer_wheel_loss_cycles", s.steer_wheel_loss_cycles),
            ("state.yaw_loss_cycles", s.yaw_loss_cycles),
            ("state.recovery_cycles", s.recovery_cycles),
        ] {
            if n == 0 {
                return Err(err(key, "must be at least 1 cycle"));
            }
        }
        positive("state.ramp_rate_rad_s", s.ramp_rate_rad_s)?;
        self.redundancy.validate()?;
        Ok(mode)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_modes_parse() {
        assert_eq!(EcuConfig::default().validate(), Ok(EcuMode::SbwAfs));
        for (s, m) in [
            ("sbw-afs", EcuMode::SbwAfs),
            ("sbw", EcuMode::Sbw),
            ("conventional", EcuMode::Conventional),
            ("open-loop", EcuMode::OpenLoop),
        ] {
            assert_eq!(parse_mode(s), Some(m));
        }
        assert_eq!(parse_mode("afs"), None);
    }

    #[test]
    fn toml_sections_may_be_partial_and_unknown_keys_are_refused() {
        let c: EcuConfig = toml::from_str(
            "mode = \"sbw\"\n[afs]\nlambda_1_s = 9.0\n[monitor.yaw_rate]\nmax_abs = 3.0\nmax_rate_per_s = 30.0\njump_margin = 0.05\n",
        )
        .unwrap();
        assert_eq!(c.validate(), Ok(EcuMode::Sbw));
        assert_eq!(c.afs.lambda_1_s, 9.0);
        assert_eq!(c.afs.beta_1_rad_s2, AfsConfig::default().beta_1_rad_s2);
        assert_eq!(c.monitor.yaw_rate.max_abs, 3.0);
        assert_eq!(c.front_wheel, FrontWheelConfig::default());
        assert!(toml::from_str::<EcuConfig>("[afs]\nlambda = 1.0\n").is_err());
        assert!(toml::from_str::<EcuConfig>("gain = 1.0\n").is_err());
    }

    #[test]
    fn bad_values_name_their_key() {
        let mut c = EcuConfig {
            mode: "bogus".into(),
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().key, "ecu.mode");
        c.mode = "sbw".into();
        c.front_wheel.lambda_2_s = -1.0;
        assert_eq!(c.validate().unwrap_err().key, "ecu.front_wheel.lambda_2_s");
        c.front_wheel.lambda_2_s = 20.0;
        c.monitor.yaw_rate.max_abs = f64::NAN;
        assert_eq!(
            c.validate().unwrap_err().key,
            "ecu.monitor.yaw_rate.max_abs"
        );
        c.monitor.yaw_rate.max_abs = 2.5;
        c.vehicle.cg_to_front_axle_m = 2.0; // l_f C_f > l_r C_r: oversteer
        assert_eq!(c.validate().unwrap_err().key, "ecu.vehicle");
    }
}
