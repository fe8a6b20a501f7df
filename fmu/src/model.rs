//! The FMU instance as safe Rust: parameters, inputs, the FMI 2.0 co-simulation state machine
//! and the plant step. The C ABI ([`crate::ffi`]) only converts pointers and statuses.

use crate::vars::{self, Param, Var, INPUTS, REAL_OUTPUTS};
use bus_types::{ActuatorCommand, DriverCommand, PlantStatus, PlantTruth, Tick};
use plant::params::Params;
use plant::{Plant, PlantConfig, SteeringKind};
use serde::Deserialize;

/// The only communication step the FMU takes \[s\]: the co-simulation's 1 ms cycle.
pub const STEP_SIZE_S: f64 = 0.001;
/// The same in nanoseconds (the plant's tick period).
pub const PERIOD_NS: u64 = 1_000_000;
/// Resource file of the parameter set (as exported, comments kept).
pub const PARAMS_RESOURCE: &str = "params.toml";
/// Resource file of the vehicle's defaults (`speed_kmh`, `mu`).
pub const VEHICLE_RESOURCE: &str = "vehicle.toml";
/// Index of `speed_kmh` among the parameters.
const P_SPEED: usize = 0;
/// Index of `mu` among the parameters.
const P_MU: usize = 1;
/// Seed of the plant's sensor noise: sensors are not outputs, so any fixed value will do.
const SEED: u64 = 0;

/// `resources/vehicle.toml`.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VehicleDefaults {
    /// Initial speed, and the default speed target \[km/h\].
    pub speed_kmh: f64,
    /// Road friction coefficient [-].
    pub mu: f64,
}

impl VehicleDefaults {
    /// The text of `resources/vehicle.toml`.
    pub fn to_toml(&self) -> String {
        format!(
            "# Defaults of the FMU's parameters speed_kmh and mu (written by sbw fmu export).\n\
             speed_kmh = {:?}\nmu = {:?}\n",
            self.speed_kmh, self.mu
        )
    }
}

/// The parameters: `speed_kmh`, `mu`, then every number of the parameter set as
/// `params.<section>.<key>` (in the TOML's key order), with the set they came from.
#[derive(Debug, Clone)]
pub struct ParamSpace {
    /// The parameters, in value-reference order (from [`vars::VR_PARAM0`]).
    pub params: Vec<Param>,
    /// The parameter set's TOML as parsed; numbers are replaced by the current values.
    base: toml::Table,
    /// Per `params.*` parameter: (section, key) in `base`.
    paths: Vec<(String, String)>,
    /// The exported resource texts (for the GUID).
    texts: (String, String),
}

impl ParamSpace {
    /// From the parameter set's TOML (`origin` names it in errors) and
    /// `resources/vehicle.toml`'s text; every value is checked as `sbw run` checks it.
    pub fn new(params_toml: &str, origin: &str, vehicle_toml: &str) -> Result<Self, String> {
        let defaults: VehicleDefaults = toml::from_str(vehicle_toml)
            .map_err(|e| format!("{VEHICLE_RESOURCE}: {}", e.message()))?;
        let set = Params::from_toml(params_toml, origin)
            .map_err(|e| format!("{}: {}", e.key, e.reason))?;
        let base: toml::Table =
            toml::from_str(params_toml).map_err(|e| format!("{origin}: {}", e.message()))?;
        let mut params = vec![
            Param {
                name: "speed_kmh".into(),
                start: defaults.speed_kmh,
                unit: Some("km/h"),
                description: "initial speed (straight-line steady state) and default speed target"
                    .into(),
            },
            Param {
                name: "mu".into(),
                start: defaults.mu,
                unit: None,
                description: "road friction coefficient".into(),
            },
        ];
        let mut paths = Vec::new();
        for (section, table) in &base {
            let Some(table) = table.as_table() else {
                continue; // name, source
            };
            for (key, value) in table {
                // Booleans (front_wheel.eq41_corrected) stay as exported: a model variant, not a
                // number to tune.
                let start = match value {
                    toml::Value::Float(f) => *f,
                    toml::Value::Integer(i) => *i as f64,
                    _ => continue,
                };
                params.push(Param {
                    name: format!("params.{section}.{key}"),
                    start,
                    unit: None,
                    description: format!("parameter set \"{}\": {section}.{key}", set.name),
                });
                paths.push((section.clone(), key.clone()));
            }
        }
        let space = Self {
            params,
            base,
            paths,
            texts: (params_toml.to_owned(), vehicle_toml.to_owned()),
        };
        space.plant_config(&space.starts())?;
        Ok(space)
    }

    /// The exported defaults, in parameter order.
    pub fn starts(&self) -> Vec<f64> {
        self.params.iter().map(|p| p.start).collect()
    }

    /// The plant's parameter set and configuration for the parameter values `values`; a bad
    /// value is one sentence naming the parameter.
    fn plant_config(&self, values: &[f64]) -> Result<(Params, PlantConfig), String> {
        let mut table = self.base.clone();
        for ((section, key), v) in self.paths.iter().zip(&values[2..]) {
            if let Some(t) = table.get_mut(section).and_then(|t| t.as_table_mut()) {
                t.insert(key.clone(), toml::Value::Float(*v));
            }
        }
        let set: Params = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| format!("parameter set: {}", e.message()))?;
        set.validate()
            .map_err(|e| format!("params.{}: {}", e.key, e.reason))?;
        let mut cfg = PlantConfig::at_speed(values[P_SPEED]);
        cfg.mu = values[P_MU];
        cfg.steering = SteeringKind::Sbw;
        cfg.validate().map_err(|e| {
            let name = e.key.trim_start_matches("vehicle.");
            format!("{name}: {}", e.reason)
        })?;
        Ok((set, cfg))
    }

    /// The GUID of this export: a hash of the variable table and the resources, so a
    /// modelDescription.xml and the resources it was made with belong together.
    pub fn guid(&self) -> String {
        let mut h = Fnv128::default();
        h.write(env!("CARGO_PKG_VERSION").as_bytes());
        for i in INPUTS {
            h.write(i.name.as_bytes());
        }
        for o in REAL_OUTPUTS {
            h.write(o.name.as_bytes());
        }
        for p in &self.params {
            h.write(p.name.as_bytes());
        }
        h.write(self.texts.0.as_bytes());
        h.write(self.texts.1.as_bytes());
        let (a, b) = (h.a, h.b);
        format!(
            "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
            a >> 32,
            (a >> 16) & 0xffff,
            a & 0xffff,
            b >> 48,
            b & 0xffff_ffff_ffff
        )
    }
}

/// Two 64-bit FNV-1a hashes with different offsets (a GUID needs no cryptography).
struct Fnv128 {
    a: u64,
    b: u64,
}

impl Default for Fnv128 {
    fn default() -> Self {
        Self {
            a: 0xcbf2_9ce4_8422_2325,
            b: 0x6c62_272e_07bb_0142,
        }
    }
}

impl Fnv128 {
    fn write(&mut self, bytes: &[u8]) {
        for &x in bytes.iter().chain([0xffu8].iter()) {
            self.a = (self.a ^ u64::from(x)).wrapping_mul(0x0000_0100_0000_01b3);
            self.b = (self.b ^ u64::from(x)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

/// The FMI 2.0 co-simulation states this FMU distinguishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// After fmi2Instantiate (or fmi2Reset): parameters and inputs may be set.
    Instantiated,
    /// Between fmi2EnterInitializationMode and fmi2ExitInitializationMode.
    Initialization,
    /// Stepping.
    StepComplete,
    /// After fmi2Terminate.
    Terminated,
    /// After an error: only fmi2Reset and fmi2FreeInstance help.
    Error,
}

/// What a successful step reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stepped {
    /// The plant is healthy.
    Ok,
    /// The plant froze in this step (non-finite or exploding state, see `plant_status`).
    Froze,
}

/// One FMU instance.
pub struct Instance {
    space: ParamSpace,
    values: Vec<f64>,
    inputs: [f64; 4],
    speed_target_set: bool,
    state: State,
    plant: Option<Plant>,
    truth: PlantTruth,
    cycle: u64,
    start_time_s: f64,
}

impl Instance {
    /// A new instance with the exported defaults.
    pub fn new(space: ParamSpace) -> Self {
        let values = space.starts();
        let mut inputs = [0.0; 4];
        inputs[vars::IN_SPEED_TARGET] = values[P_SPEED] / 3.6;
        Self {
            space,
            values,
            inputs,
            speed_target_set: false,
            state: State::Instantiated,
            plant: None,
            truth: PlantTruth::default(),
            cycle: 0,
            start_time_s: 0.0,
        }
    }

    /// The parameters.
    pub fn space(&self) -> &ParamSpace {
        &self.space
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// Marks the instance as failed (a panic caught at the C boundary).
    pub fn fail(&mut self) {
        self.state = State::Error;
    }

    /// Back to [`State::Instantiated`] with the exported defaults (fmi2Reset).
    pub fn reset(&mut self) {
        let space = self.space.clone();
        *self = Self::new(space);
    }

    /// Reads are allowed after fmi2Terminate too (the last step's outputs).
    fn readable(&self, what: &str) -> Result<(), String> {
        if self.state == State::Error {
            return self.usable(what);
        }
        Ok(())
    }

    fn usable(&self, what: &str) -> Result<(), String> {
        match self.state {
            State::Error => Err(format!(
                "{what}: the instance is in the error state (fmi2Reset or fmi2FreeInstance)"
            )),
            State::Terminated => Err(format!("{what}: the instance is terminated")),
            _ => Ok(()),
        }
    }

    /// fmi2SetupExperiment: only the start time matters (the step is fixed, the tolerance is
    /// not used by a discrete-time model).
    pub fn setup_experiment(&mut self, start_time_s: f64) -> Result<(), String> {
        if self.state != State::Instantiated {
            return Err("fmi2SetupExperiment: only before fmi2EnterInitializationMode".into());
        }
        if !start_time_s.is_finite() {
            return Err(format!(
                "fmi2SetupExperiment: start time must be finite, got {start_time_s}"
            ));
        }
        self.start_time_s = start_time_s;
        Ok(())
    }

    /// fmi2EnterInitializationMode.
    pub fn enter_initialization(&mut self) -> Result<(), String> {
        if self.state != State::Instantiated {
            return Err("fmi2EnterInitializationMode: only once after fmi2Instantiate".into());
        }
        self.state = State::Initialization;
        Ok(())
    }

    /// fmi2ExitInitializationMode: builds the plant from the parameters (a bad one is an
    /// error naming it); the outputs are then those of cycle 0 (the initial state).
    pub fn exit_initialization(&mut self) -> Result<(), String> {
        if self.state != State::Initialization {
            return Err(
                "fmi2ExitInitializationMode: only after fmi2EnterInitializationMode".into(),
            );
        }
        self.ensure_plant()?;
        self.state = State::StepComplete;
        Ok(())
    }

    /// Builds the plant (if not built since the last parameter change) and its cycle-0 output.
    fn ensure_plant(&mut self) -> Result<(), String> {
        if self.plant.is_some() {
            return Ok(());
        }
        let (set, cfg) = self.space.plant_config(&self.values)?;
        let mut plant = Plant::with_params(set, &cfg, SEED).map_err(|e| {
            let key = e.key.trim_start_matches("vehicle.");
            format!("{key}: {}", e.reason)
        })?;
        self.truth = plant
            .step(
                &Tick::step(0, PERIOD_NS),
                &self.driver(),
                &ActuatorCommand::default(),
            )
            .truth;
        self.plant = Some(plant);
        self.cycle = 0;
        Ok(())
    }

    fn driver(&self) -> DriverCommand {
        let speed_target_m_s = if self.speed_target_set {
            self.inputs[vars::IN_SPEED_TARGET]
        } else {
            self.values[P_SPEED] / 3.6
        };
        DriverCommand {
            driver_torque_nm: self.inputs[vars::IN_DRIVER_TORQUE],
            steer_wheel_angle_target_rad: 0.0,
            speed_target_m_s,
        }
    }

    fn n_params(&self) -> usize {
        self.values.len()
    }

    /// fmi2SetReal of one variable.
    pub fn set_real(&mut self, vr: u32, value: f64) -> Result<(), String> {
        self.usable("fmi2SetReal")?;
        match vars::lookup(vr, self.n_params()) {
            Some(Var::Input(i)) => {
                if !value.is_finite() {
                    return Err(format!(
                        "fmi2SetReal: input {} must be finite, got {value}",
                        INPUTS[i].name
                    ));
                }
                self.inputs[i] = value;
                if i == vars::IN_SPEED_TARGET {
                    self.speed_target_set = true;
                }
                Ok(())
            }
            Some(Var::Param(i)) => {
                let name = &self.space.params[i].name;
                if self.state == State::StepComplete {
                    return Err(format!(
                        "fmi2SetReal: parameter {name} is fixed: set it before fmi2ExitInitializationMode"
                    ));
                }
                if !value.is_finite() {
                    return Err(format!(
                        "fmi2SetReal: parameter {name} must be finite, got {value}"
                    ));
                }
                self.values[i] = value;
                // Built again, with the new value, when next needed.
                self.plant = None;
                Ok(())
            }
            Some(Var::Output(i)) => Err(format!(
                "fmi2SetReal: {} is an output and cannot be set",
                REAL_OUTPUTS[i].name
            )),
            Some(Var::PlantStatus) | None => Err(format!(
                "fmi2SetReal: no Real variable has value reference {vr}"
            )),
        }
    }

    /// fmi2GetReal of one variable. Outputs are those of the last step (in initialization
    /// mode: the initial state with the parameters set so far).
    pub fn get_real(&mut self, vr: u32) -> Result<f64, String> {
        self.readable("fmi2GetReal")?;
        match vars::lookup(vr, self.n_params()) {
            Some(Var::Input(i)) => Ok(if i == vars::IN_SPEED_TARGET {
                self.driver().speed_target_m_s
            } else {
                self.inputs[i]
            }),
            Some(Var::Param(i)) => Ok(self.values[i]),
            Some(Var::Output(i)) => {
                self.outputs_ready("fmi2GetReal")?;
                Ok((REAL_OUTPUTS[i].get)(&self.truth))
            }
            Some(Var::PlantStatus) | None => Err(format!(
                "fmi2GetReal: no Real variable has value reference {vr}"
            )),
        }
    }

    /// fmi2GetInteger of one variable (only `plant_status`).
    pub fn get_integer(&mut self, vr: u32) -> Result<i32, String> {
        self.readable("fmi2GetInteger")?;
        match vars::lookup(vr, self.n_params()) {
            Some(Var::PlantStatus) => {
                self.outputs_ready("fmi2GetInteger")?;
                Ok(self.truth.status as i32)
            }
            _ => Err(format!(
                "fmi2GetInteger: no Integer variable has value reference {vr}"
            )),
        }
    }

    fn outputs_ready(&mut self, what: &str) -> Result<(), String> {
        match self.state {
            State::Instantiated => Err(format!(
                "{what}: outputs are available from fmi2EnterInitializationMode on"
            )),
            State::Initialization => self.ensure_plant(),
            _ => Ok(()),
        }
    }

    /// fmi2DoStep: one plant cycle from `t` to `t + h` with the inputs held. Only `h` = 1 ms
    /// (the cycle the plant is discretised for), and only from the FMU's own time.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<Stepped, String> {
        self.usable("fmi2DoStep")?;
        if self.state != State::StepComplete {
            return Err("fmi2DoStep: only after fmi2ExitInitializationMode".into());
        }
        // The importer's own sum of steps may differ from ours in the last bits.
        if (h - STEP_SIZE_S).abs() > 1e-12 {
            return Err(format!(
                "fmi2DoStep: communication step size must be {STEP_SIZE_S} s (the fixed 1 ms cycle), got {h} s"
            ));
        }
        let now = self.start_time_s + self.cycle as f64 * STEP_SIZE_S;
        if (t - now).abs() > 1e-9 * now.abs().max(1.0) {
            return Err(format!(
                "fmi2DoStep: current communication point must be the FMU's time {now} s, got {t} s"
            ));
        }
        let driver = self.driver();
        let act = ActuatorCommand {
            sw_motor_voltage_v: self.inputs[vars::IN_V_S],
            fw_motor_voltage_v: self.inputs[vars::IN_V_W],
            ..Default::default()
        };
        let Some(plant) = self.plant.as_mut() else {
            return Err("fmi2DoStep: the plant was not built".into());
        };
        let was_ok = self.truth.status == PlantStatus::Ok.code();
        self.cycle += 1;
        self.truth = plant
            .step(&Tick::step(self.cycle, PERIOD_NS), &driver, &act)
            .truth;
        if was_ok && self.truth.status != PlantStatus::Ok.code() {
            return Ok(Stepped::Froze);
        }
        Ok(Stepped::Ok)
    }

    /// fmi2Terminate.
    pub fn terminate(&mut self) -> Result<(), String> {
        self.usable("fmi2Terminate")?;
        self.state = State::Terminated;
        Ok(())
    }

    /// The name of the state variable that froze the plant (for the warning).
    pub fn bad_state(&self) -> &'static str {
        plant::STATE_NAMES
            .get(self.truth.bad_state_index as usize)
            .copied()
            .unwrap_or("?")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vars::{VR_OUTPUT0, VR_PARAM0};

    fn unladen() -> Instance {
        let v = VehicleDefaults {
            speed_kmh: 100.0,
            mu: 0.9,
        };
        Instance::new(
            ParamSpace::new(plant::params::UNLADEN_TOML, "unladen", &v.to_toml()).unwrap(),
        )
    }

    fn vr_of(name: &str) -> u32 {
        VR_OUTPUT0 + REAL_OUTPUTS.iter().position(|o| o.name == name).unwrap() as u32
    }

    #[test]
    fn steps_only_at_one_millisecond_and_in_order() {
        let mut f = unladen();
        f.enter_initialization().unwrap();
        f.exit_initialization().unwrap();
        let vx0 = f.get_real(vr_of("vx")).unwrap();
        assert!((vx0 - 100.0 / 3.6).abs() < 1e-9);
        let e = f.do_step(0.0, 0.002).unwrap_err();
        assert!(e.contains("must be 0.001 s"), "{e}");
        assert_eq!(f.do_step(0.0, STEP_SIZE_S), Ok(Stepped::Ok));
        let e = f.do_step(0.0, STEP_SIZE_S).unwrap_err();
        assert!(e.contains("communication point"), "{e}");
        assert_eq!(f.do_step(0.001, STEP_SIZE_S), Ok(Stepped::Ok));
    }

    #[test]
    fn parameters_are_fixed_after_initialization_and_checked() {
        let mut f = unladen();
        let mass = f
            .space()
            .params
            .iter()
            .position(|p| p.name == "params.vehicle.mass_kg")
            .unwrap() as u32;
        f.set_real(VR_PARAM0 + mass, -1.0).unwrap();
        f.enter_initialization().unwrap();
        let e = f.exit_initialization().unwrap_err();
        assert!(e.starts_with("params.vehicle.mass_kg"), "{e}");
        f.set_real(VR_PARAM0 + mass, 1500.0).unwrap();
        f.set_real(VR_PARAM0, 60.0).unwrap();
        f.exit_initialization().unwrap();
        let vx0 = f.get_real(vr_of("vx")).unwrap();
        assert!((vx0 - 60.0 / 3.6).abs() < 1e-9);
        let e = f.set_real(VR_PARAM0 + mass, 1400.0).unwrap_err();
        assert!(e.contains("is fixed"), "{e}");
        assert!(f.set_real(vr_of("vx"), 1.0).is_err());
    }
}
