//! # plant: the vehicle and its steering hardware, as pure step code
//!
//! The physics of Mousavinejad & Kazemi (2014), sections 2 and 4, with the errata resolved as in
//! `docs/physics.md` and documented in `docs/model.md`:
//! the 8-DOF vehicle with PAC2002 tyres ([`vehicle`], [`tyre`]), the steering-wheel and
//! front-wheel bond-graph subsystems discretised exactly ([`steering_wheel`], [`front_wheel`],
//! [`lti`], [`motor`]), the mechanical column of the conventional car ([`conventional`]), and the
//! sensors with their faults ([`sensors`]). Parameters are data ([`params`]).
//! With `[vehicle.redundancy]` the same plant is fail-operational ([`redundancy`]): two sensor
//! channels, a two-winding front-wheel motor and per-winding passivation paths, stepped by
//! [`Plant::step_redundant`] (docs/model.md, "Dual-winding front-wheel motor").
//!
//! One cycle (see bus-types): cycle 0 only publishes the initial state; cycle k >= 1 integrates
//! `[t_{k-1}, t_k]` with the actuator and driver commands of cycle k-1 held, then publishes the
//! state at t_k. `step` does no I/O, no allocation, and never panics on bad numbers: a non-finite
//! or exploding state is reported in `PlantTruth::status` (the state is frozen at the last good
//! value from then on).
//!
//! ```
//! use bus_types::{ActuatorCommand, DriverCommand, Tick};
//! use plant::{Plant, PlantConfig};
//! let cfg: PlantConfig = toml::from_str("speed_kmh = 30.0\nsteering = \"conventional\"").unwrap();
//! let mut plant = Plant::new(&cfg, 1).unwrap();
//! let drv = DriverCommand { driver_torque_nm: 1.0, speed_target_m_s: 30.0 / 3.6, ..Default::default() };
//! let act = ActuatorCommand::default();
//! for k in 0..200 {
//!     let out = plant.step(&Tick::step(k, 1_000_000), &drv, &act);
//!     assert_eq!(out.truth.status, 0);
//! }
//! ```

pub mod conventional;
mod dual_winding;
pub mod fastmath;
pub mod front_wheel;
pub mod lanes;
pub mod lti;
pub mod motor;
pub mod params;
pub mod redundancy;
pub mod sensors;
pub mod steering_wheel;
pub mod tyre;
pub mod vehicle;

use bus_types::faults::{Actuator, FaultKind};
use bus_types::{ActuatorCommand, DriverCommand, PlantOutput, PlantStatus, PlantTruth, Tick};
use dual_winding::{DualOutput, DualWinding};
use lti::Zoh;
use motor::{MotorDrive, MotorFaults, MotorOutput};
use nalgebra::{SVector, Vector2};
use params::Params;
use redundancy::{channel_truth, feel_motor_voltage_v, Passivation, RedundancyToml, WindingFaults};
pub use redundancy::{RedundancyConfig, RedundantOutput, WindingInput, WindingState};
use sensors::{SensorConfig, Sensors, TrueValues};
use serde::Deserialize;
use vehicle::{ix, SpeedController, Vehicle};

/// Scenario section `[vehicle]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(from = "PlantConfigToml")]
pub struct PlantConfig {
    /// Parameter set: "unladen", "laden" or a path to a parameter TOML file.
    #[serde(default = "default_params")]
    pub params: String,
    /// Initial (and target) speed [km/h].
    pub speed_kmh: f64,
    /// Road friction coefficient [-].
    #[serde(default = "default_mu")]
    pub mu: f64,
    /// Steering hardware: by-wire (motors) or conventional (mechanical column).
    #[serde(default)]
    pub steering: SteeringKind,
    /// Sensor noise and resolution per channel (`[vehicle.sensors.<channel>]`), default off.
    #[serde(default)]
    pub sensors: SensorConfig,
    /// The fail-operational plant (`[vehicle.redundancy]`): two sensor channels, two windings
    /// on the front-wheel motor, their passivation paths; absent = the single-channel plant.
    #[serde(default)]
    pub redundancy: Option<RedundancyConfig>,
}

/// `[vehicle]` as written (channel B's sensors default to channel A's, known only here).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct PlantConfigToml {
    #[serde(default = "default_params")]
    params: String,
    speed_kmh: f64,
    #[serde(default = "default_mu")]
    mu: f64,
    #[serde(default)]
    steering: SteeringKind,
    #[serde(default)]
    sensors: SensorConfig,
    #[serde(default)]
    redundancy: Option<RedundancyToml>,
}

impl From<PlantConfigToml> for PlantConfig {
    fn from(t: PlantConfigToml) -> Self {
        let redundancy = t.redundancy.map(|r| r.resolve(&t.sensors));
        Self {
            params: t.params,
            speed_kmh: t.speed_kmh,
            mu: t.mu,
            steering: t.steering,
            sensors: t.sensors,
            redundancy,
        }
    }
}

fn default_params() -> String {
    "unladen".into()
}
fn default_mu() -> f64 {
    0.9
}

impl PlantConfig {
    /// A configuration with defaults at `speed_kmh`.
    pub fn at_speed(speed_kmh: f64) -> Self {
        Self {
            params: default_params(),
            speed_kmh,
            mu: default_mu(),
            steering: SteeringKind::default(),
            sensors: SensorConfig::default(),
            redundancy: None,
        }
    }

    /// Checks the section's own values (the parameter set is checked when loaded).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.speed_kmh.is_finite() && (0.0..=300.0).contains(&self.speed_kmh)) {
            return Err(ConfigError {
                key: "vehicle.speed_kmh".into(),
                reason: format!(
                    "must be a finite speed in 0..=300 km/h, got {}",
                    self.speed_kmh
                ),
            });
        }
        if !(self.mu.is_finite() && self.mu > 0.0 && self.mu <= 2.0) {
            return Err(ConfigError {
                key: "vehicle.mu".into(),
                reason: format!("must be in (0, 2], got {}", self.mu),
            });
        }
        self.sensors.validate()?;
        let Some(r) = &self.redundancy else {
            return Ok(());
        };
        if self.steering != SteeringKind::Sbw {
            return Err(ConfigError::new(
                "vehicle.redundancy",
                "needs steering = \"sbw\" (the windings are the front-wheel motor's)",
            ));
        }
        r.validate()
    }
}

/// Steering hardware.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum SteeringKind {
    /// Steer-by-wire: steering-wheel and front-wheel subsystems with motors.
    #[default]
    Sbw,
    /// Mechanical: road-wheel angle = steering-wheel angle / OSR.
    Conventional,
}

/// A configuration error naming the key (`vehicle.mu`): the workspace's one key-error type.
pub use bus_types::KeyError as ConfigError;

/// Names of the plant's state variables, indexed by `PlantTruth::bad_state_index`.
pub const STATE_NAMES: [&str; 27] = [
    "x_m",
    "y_m",
    "psi_rad",
    "vx_m_s",
    "vy_m_s",
    "yaw_rate_rad_s",
    "roll_rad",
    "roll_rate_rad_s",
    "wheel_speed_fl_rad_s",
    "wheel_speed_fr_rad_s",
    "wheel_speed_rl_rad_s",
    "wheel_speed_rr_rad_s",
    "sw_motor_flux_p14_v_s",
    "sw_motor_momentum_p10_nms",
    "sw_wheel_momentum_p2_nms",
    "sw_column_twist_q5_rad",
    "steer_wheel_angle_rad",
    "fw_motor_flux_p18_v_s",
    "fw_motor_momentum_p22_nms",
    "fw_rack_momentum_p29_ns",
    "fw_wheel_momentum_p34_nms",
    "fw_motor_shaft_twist_q25_rad",
    "fw_tie_rod_twist_q32_rad",
    "road_wheel_angle_rad",
    "column_angle_rad",
    "column_rate_rad_s",
    "speed_control_integral_nm",
];
const SW0: usize = 12;
const FW0: usize = 17;
const CONV0: usize = 24;
const SPEED_I: usize = 26;

/// Plausibility bounds of each state (|value| above it = `Exploded`).
const STATE_LIMITS: [f64; 27] = [
    1e7, 1e7, 1e4, // x, y, psi: far beyond any run
    100.0, 50.0, 10.0, // vx, vy, yaw rate
    0.6, 20.0, // roll: 34 deg is past rollover
    1000.0, 1000.0, 1000.0, 1000.0, // wheel spin (1000 rad/s = 1026 km/h)
    1.0, 10.0, 50.0, 1.0, 1000.0, // SW: flux (3700 A), momenta, twist, angle (160 turns)
    1.0, 10.0, 1e3, 1e3, 1.0, 1.0, 1.5, // FW: flux (1900 A), ..., road wheel 86 deg
    1000.0, 500.0, // column
    1e6,   // integrator (clamped anyway)
];

/// Dynamic state that a failed step rolls back to.
#[derive(Debug, Clone, Copy)]
struct Snapshot {
    vehicle: vehicle::VehicleSnapshot,
    sw: SVector<f64, 5>,
    fw: SVector<f64, 7>,
    col: Vector2<f64>,
    speed_integral_nm: f64,
    diff_a: f64,
}

/// The parts of the plant that only the redundant configuration has.
struct Redundant {
    cfg: RedundancyConfig,
    /// Channel B's sensors (channel A's are the plant's own).
    sensors_b: Sensors,
    dual: DualWinding,
    paths: [Passivation; 2],
    /// Which windings conducted in the last step.
    connected: [bool; 2],
    out: DualOutput,
    last: RedundantOutput,
}

/// The front-wheel motor's input for a step.
#[derive(Debug, Clone, Copy)]
enum FwInput {
    /// The single-channel motor's voltage.
    Single(f64),
    /// Per winding: the voltage its inverter is asked for and whether it conducts.
    Dual {
        volts: [f64; 2],
        connected: [bool; 2],
    },
}

/// The plant.
pub struct Plant {
    params: Params,
    steering: SteeringKind,
    dt_s: f64,
    vehicle: Vehicle,
    sw: MotorDrive<5, 7>,
    fw: MotorDrive<7, 9>,
    col_a: nalgebra::Matrix2<f64>,
    col_b: nalgebra::Matrix2<f64>,
    col: Zoh<2, 2>,
    col_x: Vector2<f64>,
    speed: SpeedController,
    sensors: Sensors,
    status: PlantStatus,
    bad_index: u32,
    last: PlantOutput,
    sw_out: MotorOutput,
    fw_out: MotorOutput,
    driver_torque_nm: f64,
    redundant: Option<Redundant>,
}

/// Default cycle period until a tick says otherwise \[s\].
const DEFAULT_PERIOD_S: f64 = 1e-3;

impl Plant {
    /// Builds the plant in straight-line steady state at the configured speed.
    pub fn new(cfg: &PlantConfig, seed: u64) -> Result<Plant, ConfigError> {
        let params = Params::load(&cfg.params)?;
        Self::with_params(params, cfg, seed)
    }

    /// Builds the plant from a parameter set given as data (validated here, like `cfg`);
    /// `cfg.params` is not used.
    pub fn with_params(params: Params, cfg: &PlantConfig, seed: u64) -> Result<Plant, ConfigError> {
        cfg.validate()?;
        params.validate()?;
        let dt = DEFAULT_PERIOD_S;
        let speed = cfg.speed_kmh / 3.6;
        let vehicle = Vehicle::new(&params, cfg.mu, speed);
        let sp = &params.steering_wheel;
        let (a, b, c) = steering_wheel::matrices(sp);
        let (a5, b5) = lti::with_integrator::<4, 5, 2>(&a, &b, &c);
        let sw = MotorDrive::<5, 7>::new(
            a5,
            b5,
            dt,
            steering_wheel::P14,
            steering_wheel::P10,
            1.0 / sp.l_sa_h,
            -sp.k_sb_nm_a, // eq 27: +i gives -torque on the shaft (docs/physics.md S3)
            sp.voltage_limit_v,
        );
        let fp = &params.front_wheel;
        let (a, b, c) = front_wheel::matrices(fp);
        let (a7, b7) = lti::with_integrator::<6, 7, 2>(&a, &b, &c);
        let fw = MotorDrive::<7, 9>::new(
            a7,
            b7,
            dt,
            front_wheel::P18,
            front_wheel::P22,
            1.0 / fp.l_wa_h,
            fp.k_wb_nm_a,
            fp.voltage_limit_v,
        );
        let (col_a, col_b) = conventional::matrices(&params.conventional);
        let col = Zoh::new::<4>(&col_a, &col_b, dt);
        let speed_ctl =
            SpeedController::new(&params.speed_control, vehicle.steady_drive_torque_nm());
        let mut plant = Plant {
            steering: cfg.steering,
            dt_s: dt,
            vehicle,
            sw,
            fw,
            col_a,
            col_b,
            col,
            col_x: Vector2::zeros(),
            speed: speed_ctl,
            sensors: Sensors::new(&cfg.sensors, seed),
            redundant: cfg
                .redundancy
                .as_ref()
                .map(|r| Redundant::new(r, &params.front_wheel, dt, seed)),
            status: PlantStatus::Ok,
            bad_index: 0,
            last: PlantOutput::default(),
            sw_out: MotorOutput::default(),
            fw_out: MotorOutput::default(),
            driver_torque_nm: 0.0,
            params,
        };
        plant.last.truth = plant.truth(0.0);
        Ok(plant)
    }

    /// True when built with `[vehicle.redundancy]`.
    pub fn is_redundant(&self) -> bool {
        self.redundant.is_some()
    }

    /// The parameter set in use.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The vehicle model (read-only, for tests and diagnostics).
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// Allows (the default) or forbids the AVX lanes of the vehicle step; they are used only if
    /// the CPU has AVX and AVX2. The outputs are the same bits either way (for tests and
    /// benchmarks of both paths).
    pub fn set_avx_allowed(&mut self, allowed: bool) {
        self.vehicle.set_avx_allowed(allowed);
    }

    /// The whole state vector, in [`STATE_NAMES`] order.
    pub fn state(&self) -> [f64; 27] {
        let mut s = [0.0; 27];
        s[..12].copy_from_slice(self.vehicle.x.as_slice());
        s[SW0..SW0 + 5].copy_from_slice(self.sw.x.as_slice());
        s[FW0..FW0 + 7].copy_from_slice(self.fw.x.as_slice());
        s[CONV0] = self.col_x[0];
        s[CONV0 + 1] = self.col_x[1];
        s[SPEED_I] = self.speed.integral_nm;
        s
    }

    /// Overwrites one state variable (fault-injection and robustness tests).
    pub fn set_state_variable(&mut self, index: usize, value: f64) {
        match index {
            0..12 => {
                self.vehicle.x[index] = value;
                self.vehicle.state_changed();
            }
            SW0..FW0 => self.sw.x[index - SW0] = value,
            FW0..CONV0 => self.fw.x[index - FW0] = value,
            CONV0 | 25 => self.col_x[index - CONV0] = value,
            SPEED_I => self.speed.integral_nm = value,
            _ => {}
        }
    }

    fn road_wheel_angle_rad(&self) -> f64 {
        match self.steering {
            SteeringKind::Sbw => self.fw.x[front_wheel::ANGLE],
            SteeringKind::Conventional => {
                self.col_x[0] / self.params.conventional.overall_steering_ratio
            }
        }
    }

    fn road_wheel_rate_rad_s(&self) -> f64 {
        match self.steering {
            SteeringKind::Sbw => {
                self.fw.x[front_wheel::P34] / self.params.front_wheel.steer_inertia_kg_m2
            }
            SteeringKind::Conventional => {
                self.col_x[1] / self.params.conventional.overall_steering_ratio
            }
        }
    }

    fn steer_wheel(&self) -> (f64, f64, f64) {
        match self.steering {
            SteeringKind::Sbw => {
                let p = &self.params.steering_wheel;
                (
                    steering_wheel::Readout::angle_rad(&self.sw.x),
                    steering_wheel::Readout::rate_rad_s(p, &self.sw.x),
                    steering_wheel::Readout::column_torque_nm(p, &self.sw.x),
                )
            }
            SteeringKind::Conventional => {
                // Torque through the column below the rim: driver torque minus what the rim's
                // own inertia and damping take (J_sw, B_sw of T6).
                let p = &self.params.steering_wheel;
                let u = Vector2::new(self.driver_torque_nm, self.vehicle.aligning_torque_nm);
                let acc = (self.col_a * self.col_x + self.col_b * u)[1];
                let torque =
                    self.driver_torque_nm - p.j_sw_kg_m2 * acc - p.b_sw_nms_rad * self.col_x[1];
                (self.col_x[0], self.col_x[1], torque)
            }
        }
    }

    fn truth(&self, time_s: f64) -> PlantTruth {
        let x = &self.vehicle.x;
        let (swa, swr, _) = self.steer_wheel();
        PlantTruth {
            time_s,
            x_m: x[ix::X],
            y_m: x[ix::Y],
            psi_rad: x[ix::PSI],
            vx_m_s: x[ix::VX],
            vy_m_s: x[ix::VY],
            yaw_rate_rad_s: x[ix::R],
            ay_m_s2: self.vehicle.ay_m_s2,
            roll_rad: x[ix::PHI],
            driver_torque_nm: self.driver_torque_nm,
            steer_wheel_angle_rad: swa,
            steer_wheel_rate_rad_s: swr,
            road_wheel_angle_rad: self.road_wheel_angle_rad(),
            sw_motor_torque_nm: self.sw_out.torque_nm,
            fw_motor_torque_nm: self.fw_out.torque_nm,
            aligning_torque_nm: self.vehicle.aligning_torque_nm,
            sw_motor_voltage_v: self.sw_out.voltage_v,
            fw_motor_voltage_v: self.fw_out.voltage_v,
            status: self.status.code(),
            bad_state_index: self.bad_index,
        }
    }

    fn measure(&mut self, tick: &Tick) -> bus_types::SensorFrame {
        let truth = self.true_values();
        let period = self.period_s(tick);
        self.sensors
            .measure(&truth, tick.faults(), tick.cycle, tick.time_s, period)
    }

    /// The period sensors use for drift faults \[s\].
    fn period_s(&self, tick: &Tick) -> f64 {
        if tick.period_ns > 0 {
            tick.period_s()
        } else {
            self.dt_s
        }
    }

    /// The true values of the sensor signals, in `SensorChannel` order.
    fn true_values(&self) -> TrueValues {
        let (swa, swr, col) = self.steer_wheel();
        [
            swa,
            swr,
            col,
            self.road_wheel_angle_rad(),
            self.road_wheel_rate_rad_s(),
            self.vehicle.x[ix::R],
            self.vehicle.ay_m_s2,
            self.vehicle.x[ix::VX],
            self.vehicle.aligning_torque_nm,
            self.sw_out.current_a,
            self.fw_out.current_a,
        ]
    }

    fn motor_faults(tick: &Tick) -> (MotorFaults, MotorFaults) {
        let mut f = [MotorFaults::NONE; 2];
        for s in tick.faults() {
            let Ok(kind) = FaultKind::try_from(s.kind) else {
                continue;
            };
            if !kind.is_actuator() {
                continue;
            }
            let Ok(target) = Actuator::try_from(s.target) else {
                continue;
            };
            let m = &mut f[target.code() as usize];
            match kind {
                FaultKind::MotorOpenCircuit => m.open_circuit = true,
                FaultKind::MotorStuck => m.stuck = true,
                FaultKind::VoltageSaturation => {
                    m.voltage_limit_v = m.voltage_limit_v.min(s.param0.abs())
                }
                FaultKind::TorqueLimit => m.torque_limit_nm = m.torque_limit_nm.min(s.param0.abs()),
                _ => {}
            }
        }
        (
            f[Actuator::SwMotor.code() as usize],
            f[Actuator::FwMotor.code() as usize],
        )
    }

    fn rediscretise(&mut self, dt: f64) {
        self.sw.discretise(dt);
        self.fw.discretise(dt);
        if let Some(r) = self.redundant.as_mut() {
            r.dual.discretise(dt);
        }
        self.col = Zoh::new::<4>(&self.col_a, &self.col_b, dt);
        self.dt_s = dt;
    }

    /// Checks every state; returns the first bad one.
    fn health(&self) -> Option<(PlantStatus, usize)> {
        let s = self.state();
        if let Some(i) = s.iter().position(|v| !v.is_finite()) {
            return Some((PlantStatus::NonFinite, i));
        }
        let outputs_finite =
            self.vehicle.ay_m_s2.is_finite() && self.vehicle.aligning_torque_nm.is_finite();
        if !outputs_finite {
            return Some((PlantStatus::NonFinite, ix::VY));
        }
        if let Some(r) = &self.redundant {
            if !r.dual.diff_a.is_finite() {
                return Some((PlantStatus::NonFinite, FW0 + front_wheel::P18));
            }
        }
        s.iter()
            .zip(STATE_LIMITS.iter())
            .position(|(v, l)| v.abs() > *l)
            .map(|i| (PlantStatus::Exploded, i))
    }

    /// One cycle (see the crate doc for the data flow).
    pub fn step(
        &mut self,
        tick: &Tick,
        driver: &DriverCommand,
        act: &ActuatorCommand,
    ) -> PlantOutput {
        if self.status != PlantStatus::Ok {
            // Frozen: repeat the last good state with the status, at the new time.
            let mut out = self.last;
            out.truth.time_s = tick.time_s;
            return out;
        }
        if tick.cycle > 0 {
            let fw = FwInput::Single(act.fw_motor_voltage_v);
            if !self.advance(tick, driver, act.sw_motor_voltage_v, fw) {
                return self.last;
            }
        }
        let sensors = self.measure(tick);
        let truth = self.truth(tick.time_s);
        self.last = PlantOutput { sensors, truth };
        self.last
    }

    /// Integrates one period (cycle > 0); on a bad state rolls back, sets the status, makes
    /// `self.last` the frozen output and returns false.
    fn advance(&mut self, tick: &Tick, driver: &DriverCommand, sw_v: f64, fw: FwInput) -> bool {
        let dt = tick.period_s();
        if dt.is_finite() && dt > 0.0 && dt != self.dt_s {
            self.rediscretise(dt);
        }
        let snap = self.snapshot();
        self.integrate(tick, driver, sw_v, fw);
        let Some((status, i)) = self.health() else {
            return true;
        };
        self.status = status;
        self.bad_index = i as u32;
        self.restore(&snap);
        let mut out = self.last;
        out.truth.time_s = tick.time_s;
        out.truth.status = status.code();
        out.truth.bad_state_index = i as u32;
        self.last = out;
        false
    }

    fn snapshot(&self) -> Snapshot {
        Snapshot {
            vehicle: self.vehicle.snapshot(),
            sw: self.sw.x,
            fw: self.fw.x,
            col: self.col_x,
            speed_integral_nm: self.speed.integral_nm,
            diff_a: self.redundant.as_ref().map_or(0.0, |r| r.dual.diff_a),
        }
    }

    fn restore(&mut self, snap: &Snapshot) {
        self.vehicle.restore(&snap.vehicle);
        self.sw.x = snap.sw;
        self.fw.x = snap.fw;
        self.col_x = snap.col;
        self.speed.integral_nm = snap.speed_integral_nm;
        if let Some(r) = self.redundant.as_mut() {
            r.dual.diff_a = snap.diff_a;
        }
    }

    /// One cycle of the redundant plant (same data flow as [`Plant::step`]: integrates over
    /// the previous period with the held inputs, then measures). `windings[x]` is channel x's
    /// held command (A = 0) and whether it is fresh. Never panics; a bad state is reported in
    /// `truth.status` as by `step`. On a single-channel plant it runs `step` with channel A's
    /// command and reports that frame for both channels.
    pub fn step_redundant(
        &mut self,
        tick: &Tick,
        driver: &DriverCommand,
        windings: [WindingInput<'_>; 2],
    ) -> RedundantOutput {
        let Some(r) = self.redundant.as_ref() else {
            let out = self.step(tick, driver, windings[0].command);
            return RedundantOutput {
                sensors: [out.sensors; 2],
                truth: out.truth,
                windings: [WindingState::default(); 2],
            };
        };
        if self.status != PlantStatus::Ok {
            let mut out = r.last;
            out.truth = self.last.truth;
            out.truth.time_s = tick.time_s;
            return out;
        }
        if tick.cycle > 0 {
            let (sw_v, fw) = self.passivate(tick, &windings);
            if !self.advance(tick, driver, sw_v, fw) {
                return self.frozen_redundant();
            }
        }
        self.measure_redundant(tick)
    }

    /// The passivation paths for this step: the feel motor's voltage and the windings' input.
    fn passivate(&mut self, tick: &Tick, w: &[WindingInput<'_>; 2]) -> (f64, FwInput) {
        let Some(r) = self.redundant.as_mut() else {
            return (0.0, FwInput::Single(0.0));
        };
        let faults = WindingFaults::of_tick(tick.faults());
        let cycles = r.cfg.watchdog_cycles;
        let mut connected = [false; 2];
        let mut volts = [0.0; 2];
        for x in 0..2 {
            let conducts = r.paths[x].update(&w[x], w[1 - x].command, &faults[x], cycles);
            connected[x] = conducts && !faults[x].open;
            volts[x] = faults[x]
                .stuck_voltage_v
                .unwrap_or(w[x].command.fw_motor_voltage_v);
        }
        r.connected = connected;
        let sw_v = feel_motor_voltage_v(w, &r.paths);
        (sw_v, FwInput::Dual { volts, connected })
    }

    /// The output after a step that froze the plant.
    fn frozen_redundant(&mut self) -> RedundantOutput {
        let Some(r) = self.redundant.as_mut() else {
            return RedundantOutput::default();
        };
        r.last.truth = self.last.truth;
        r.last
    }

    /// Both sensor channels and the truth at the end of a redundant step.
    fn measure_redundant(&mut self, tick: &Tick) -> RedundantOutput {
        let shared = self.true_values();
        let period = self.period_s(tick);
        let truth = self.truth(tick.time_s);
        let Some(r) = self.redundant.as_mut() else {
            return RedundantOutput::default();
        };
        let (faults, cycle, t) = (tick.faults(), tick.cycle, tick.time_s);
        let a = channel_truth(&shared, r.out.current_a[0]);
        let b = channel_truth(&shared, r.out.current_a[1]);
        let mut sensors = [
            self.sensors.measure(&a, faults, cycle, t, period),
            r.sensors_b.measure(&b, faults, cycle, t, period),
        ];
        let windings = [0, 1].map(|x| r.winding_state(x));
        for (frame, x) in sensors.iter_mut().zip(0..2) {
            frame.actuator_status = r.paths[x].status_bits(r.connected[x]);
        }
        r.last = RedundantOutput {
            sensors,
            truth,
            windings,
        };
        self.last = PlantOutput {
            sensors: sensors[0],
            truth,
        };
        r.last
    }

    fn integrate(&mut self, tick: &Tick, driver: &DriverCommand, sw_v: f64, fw: FwInput) {
        let dt = self.dt_s;
        let td = driver.driver_torque_nm;
        self.driver_torque_nm = td;
        let ta = self.vehicle.aligning_torque_nm;
        let delta0 = self.road_wheel_angle_rad();
        match self.steering {
            SteeringKind::Sbw => {
                let (fs, ff) = Self::motor_faults(tick);
                let vs = self.sw.step(sw_v, td, &fs);
                self.fw_out = self.step_front_wheel(fw, ta, &ff);
                self.sw_out = self.sw.output(vs);
            }
            SteeringKind::Conventional => {
                self.col_x = self.col.step(&self.col_x, &Vector2::new(td, ta));
            }
        }
        let delta1 = self.road_wheel_angle_rad();
        let drive = self
            .speed
            .torque_nm(driver.speed_target_m_s, self.vehicle.x[ix::VX], dt);
        self.vehicle.step(dt, delta0, delta1, drive);
    }
}

impl Plant {
    /// The front-wheel motor over one step with aligning torque `ta_nm`.
    fn step_front_wheel(&mut self, fw: FwInput, ta_nm: f64, faults: &MotorFaults) -> MotorOutput {
        match (fw, self.redundant.as_mut()) {
            (FwInput::Dual { volts, connected }, Some(r)) => {
                r.out = r.dual.step(&mut self.fw, volts, connected, ta_nm, faults);
                r.out.total
            }
            (FwInput::Single(v), _) => {
                let vw = self.fw.step(v, ta_nm, faults);
                self.fw.output(vw)
            }
            (FwInput::Dual { volts, .. }, None) => {
                let vw = self.fw.step((volts[0] + volts[1]) * 0.5, ta_nm, faults);
                self.fw.output(vw)
            }
        }
    }
}

impl Redundant {
    fn new(cfg: &RedundancyConfig, fp: &params::FrontWheelParams, dt_s: f64, seed: u64) -> Self {
        // Channel B's noise: its own stream, from the run seed (A keeps the run seed itself).
        let seed_b = bus_types::faults::splitmix64(seed);
        Self {
            cfg: *cfg,
            sensors_b: Sensors::for_channel(&cfg.sensors_b, seed_b, 1, &cfg.offset_b.values()),
            dual: DualWinding::new(fp, dt_s, cfg.winding_current_limit_a),
            paths: [Passivation::default(); 2],
            connected: [true; 2],
            out: DualOutput::default(),
            last: RedundantOutput::default(),
        }
    }

    fn winding_state(&self, x: usize) -> WindingState {
        WindingState {
            connected: self.connected[x],
            switch_open: self.paths[x].switch_open,
            watchdog_tripped: self.paths[x].watchdog_tripped,
            current_a: self.out.current_a[x],
            voltage_v: self.out.voltage_v[x],
        }
    }
}
