//! The participants' per-cycle logic, shared by every run mode.
//!
//! Each participant is a pure step function (in its own crate) wrapped here in a small
//! state machine that seals its outputs (sequence counter, checksum) and, for the plant,
//! applies the communication fault layer to what it sends and receives. The in-process
//! engine calls these nodes directly; the process shells ([`shell`]) call the very same
//! methods with samples taken from iceoryx2. That is what makes a realtime run without misses,
//! a lockstep run and an in-process run bit-identical: the transport only moves bytes and
//! writes publish times, which the checksum does not cover.
//!
//! Data flow of cycle k (see ARCHITECTURE.md):
//! - plant: `receive_driver(tick_{k-1}, DriverCommand_{k-1})`, then `step(tick_k)` ->
//!   sensor deliveries (after comm faults) + truth k; later `receive_actuator(tick_k,
//!   ActuatorCommand_k)` (after comm faults), held for the integration over [t_k, t_{k+1}].
//! - ECU: `cycle(tick_k, newest sensor frame delivered in cycle k)` -> ActuatorCommand k.
//! - driver: `cycle(tick_k, PlantTruth_{k-1})` -> DriverCommand k.

pub mod comm_faults;
pub mod redundant;
pub mod redundant_roles;
pub mod roles;
pub mod shell;

use bus_types::faults::Topic;
use bus_types::{
    ActuatorCommand, ActuatorSample, DriverCommand, DriverSample, ParticipantId, PlantOutput,
    PlantTruth, Sample, SensorFrame, SensorSample, Tick, TruthSample,
};
use comm_faults::{CommFaultLayer, Delivery};

/// Lower-case name of a participant: subcommand, file and summary key (`plant`, `ecu`, ...).
pub const fn role_name(p: ParticipantId) -> &'static str {
    match p {
        ParticipantId::Supervisor => "supervisor",
        ParticipantId::Driver => "driver",
        ParticipantId::Plant => "plant",
        ParticipantId::Ecu => "ecu",
    }
}

/// The plant's pure step.
pub trait PlantModel {
    /// One cycle (bus-types data flow).
    fn step(&mut self, tick: &Tick, driver: &DriverCommand, act: &ActuatorCommand) -> PlantOutput;
}
/// The ECU's pure step.
pub trait EcuModel {
    /// One cycle; `sensors` is the newest frame delivered this cycle.
    fn step(&mut self, tick: &Tick, sensors: Option<&SensorSample>) -> ActuatorCommand;
}
/// The driver's pure step.
pub trait DriverModel {
    /// One cycle; `truth` is the plant truth of the previous cycle.
    fn step(&mut self, tick: &Tick, truth: Option<&PlantTruth>) -> DriverCommand;
}

impl PlantModel for plant::Plant {
    fn step(&mut self, tick: &Tick, driver: &DriverCommand, act: &ActuatorCommand) -> PlantOutput {
        plant::Plant::step(self, tick, driver, act)
    }
}
impl EcuModel for ecu::Ecu {
    fn step(&mut self, tick: &Tick, sensors: Option<&SensorSample>) -> ActuatorCommand {
        ecu::Ecu::step(self, tick, sensors)
    }
}
impl DriverModel for driver::Driver {
    fn step(&mut self, tick: &Tick, truth: Option<&PlantTruth>) -> DriverCommand {
        driver::Driver::step(self, tick, truth)
    }
}

/// Seals payloads with a per-publisher sequence counter (publish time 0: the transport
/// writes the real one).
#[derive(Debug, Clone, Copy, Default)]
pub struct Sealer {
    next: u64,
}

impl Sealer {
    /// Seals `payload` for `cycle`; `source` is the publisher's participant code.
    pub fn seal<T: bus_types::Payload>(
        &mut self,
        source: impl Into<u32>,
        cycle: u64,
        payload: T,
    ) -> Sample<T> {
        let mut s = Sample::new(payload);
        s.seal(source, cycle, self.next, 0);
        self.next = self.next.wrapping_add(1);
        s
    }
}

/// What the plant publishes in one cycle.
#[derive(Debug, Clone, Copy)]
pub struct PlantCycle {
    /// Sensor frames that reach the ECU this cycle, in order (after comm faults).
    pub sensors: Delivery<SensorFrame>,
    /// The truth of this cycle.
    pub truth: TruthSample,
}

/// The plant with its sealing and its side of the communication fault layer.
pub struct PlantNode<P: PlantModel> {
    model: P,
    /// Participant code its samples are sealed with.
    code: u32,
    sensor_seal: Sealer,
    truth_seal: Sealer,
    sensor_faults: CommFaultLayer<SensorFrame>,
    actuator_faults: CommFaultLayer<ActuatorCommand>,
    driver_faults: CommFaultLayer<DriverCommand>,
    /// Command applied by the motors: the newest intact command delivered (zero-order hold).
    held_act: ActuatorCommand,
    /// Driver input held the same way.
    held_driver: DriverCommand,
}

impl<P: PlantModel> PlantNode<P> {
    /// Wraps a model (the built-in plant's code).
    pub fn new(model: P) -> Self {
        Self::with_code(model, ParticipantId::Plant.code())
    }

    /// Wraps a model that seals as participant `code`.
    pub fn with_code(model: P, code: u32) -> Self {
        Self {
            model,
            code,
            sensor_seal: Sealer::default(),
            truth_seal: Sealer::default(),
            sensor_faults: CommFaultLayer::new(),
            actuator_faults: CommFaultLayer::new(),
            driver_faults: CommFaultLayer::new(),
            held_act: ActuatorCommand::default(),
            held_driver: DriverCommand::default(),
        }
    }

    /// Takes the driver command sent in the cycle of `tick` (None = nothing arrived) through
    /// the comm-fault layer; an intact delivered command replaces the held one.
    pub fn receive_driver(&mut self, tick: &Tick, sent: Option<&DriverSample>) {
        let d = self.driver_faults.apply(tick, Topic::Driver, sent);
        if let Some(s) = d.as_slice().iter().rev().find(|s| s.checksum_ok()) {
            self.held_driver = s.payload;
        }
    }

    /// Takes the actuator command sent in the cycle of `tick` through the comm-fault layer;
    /// the motor drivers apply the newest intact command and hold it otherwise.
    pub fn receive_actuator(&mut self, tick: &Tick, sent: Option<&ActuatorSample>) {
        let d = self.actuator_faults.apply(tick, Topic::Actuators, sent);
        if let Some(s) = d.as_slice().iter().rev().find(|s| s.checksum_ok()) {
            self.held_act = s.payload;
        }
    }

    /// One plant cycle with the held inputs.
    pub fn step(&mut self, tick: &Tick) -> PlantCycle {
        let out = self.model.step(tick, &self.held_driver, &self.held_act);
        let k = tick.cycle;
        let sensor = self.sensor_seal.seal(self.code, k, out.sensors);
        let truth = self.truth_seal.seal(self.code, k, out.truth);
        let sensors = self
            .sensor_faults
            .apply(tick, Topic::Sensors, Some(&sensor));
        PlantCycle { sensors, truth }
    }
}

/// The ECU with its sealing.
pub struct EcuNode<E: EcuModel> {
    model: E,
    code: u32,
    seal: Sealer,
}

impl<E: EcuModel> EcuNode<E> {
    /// Wraps a model (the built-in ECU's code).
    pub fn new(model: E) -> Self {
        Self::with_code(model, ParticipantId::Ecu.code())
    }

    /// Wraps a model that seals as participant `code`.
    pub fn with_code(model: E, code: u32) -> Self {
        Self {
            model,
            code,
            seal: Sealer::default(),
        }
    }
    /// One ECU cycle.
    pub fn cycle(&mut self, tick: &Tick, sensors: Option<&SensorSample>) -> ActuatorSample {
        let a = self.model.step(tick, sensors);
        self.seal.seal(self.code, tick.cycle, a)
    }
}

/// The driver with its sealing.
pub struct DriverNode<D: DriverModel> {
    model: D,
    code: u32,
    seal: Sealer,
}

impl<D: DriverModel> DriverNode<D> {
    /// Wraps a model (the built-in driver's code).
    pub fn new(model: D) -> Self {
        Self::with_code(model, ParticipantId::Driver.code())
    }

    /// Wraps a model that seals as participant `code`.
    pub fn with_code(model: D, code: u32) -> Self {
        Self {
            model,
            code,
            seal: Sealer::default(),
        }
    }
    /// One driver cycle; `truth` is the plant truth of the previous cycle.
    pub fn cycle(&mut self, tick: &Tick, truth: Option<&TruthSample>) -> DriverSample {
        let d = self.model.step(tick, truth.map(|t| &t.payload));
        self.seal.seal(self.code, tick.cycle, d)
    }
}

/// Simple, real models for tests of the runtime itself (not for users): a first-order
/// lag plant, a proportional ECU and a sine driver, each deterministic and allocation-free.
#[doc(hidden)]
pub mod testing {
    use super::*;

    /// A first-order system y' = (u - y) / tau driven by the front motor voltage.
    #[derive(Debug, Clone, Default)]
    pub struct LagPlant {
        /// State.
        pub y: f64,
    }
    impl PlantModel for LagPlant {
        fn step(
            &mut self,
            tick: &Tick,
            driver: &DriverCommand,
            act: &ActuatorCommand,
        ) -> PlantOutput {
            if tick.cycle > 0 {
                let dt = tick.period_s();
                self.y +=
                    dt * (act.fw_motor_voltage_v - self.y) / 0.05 + 1e-3 * driver.driver_torque_nm;
            }
            PlantOutput {
                sensors: SensorFrame {
                    road_wheel_angle_rad: self.y,
                    valid_mask: u32::MAX,
                    ..Default::default()
                },
                truth: PlantTruth {
                    time_s: tick.time_s,
                    road_wheel_angle_rad: self.y,
                    driver_torque_nm: driver.driver_torque_nm,
                    fw_motor_voltage_v: act.fw_motor_voltage_v,
                    ..Default::default()
                },
            }
        }
    }
    /// u = k (ref - y) with ref = 0.1, or 0 V without data.
    #[derive(Debug, Clone, Default)]
    pub struct PEcu;
    impl EcuModel for PEcu {
        fn step(&mut self, _tick: &Tick, sensors: Option<&SensorSample>) -> ActuatorCommand {
            let v = sensors.map_or(0.0, |s| 3.0 * (0.1 - s.payload.road_wheel_angle_rad));
            ActuatorCommand {
                fw_motor_voltage_v: v,
                road_wheel_angle_ref_rad: 0.1,
                ..Default::default()
            }
        }
    }
    /// A 0.5 Hz torque sine that also reacts to the truth it sees.
    #[derive(Debug, Clone, Default)]
    pub struct SineDriver;
    impl DriverModel for SineDriver {
        fn step(&mut self, tick: &Tick, truth: Option<&PlantTruth>) -> DriverCommand {
            let y = truth.map_or(0.0, |t| t.road_wheel_angle_rad);
            DriverCommand {
                driver_torque_nm: (std::f64::consts::PI * tick.time_s).sin() - 0.5 * y,
                ..Default::default()
            }
        }
    }
}
