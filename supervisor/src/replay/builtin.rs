//! The built-in ECU replayed in this process: its pure step code (`ecu::Ecu::step`) called
//! with exactly what its node got in the recorded run, cycle by cycle: Tick k as released and
//! the sensor sample of cycle k as received (stamp, checksum and payload bit for bit; none
//! where none arrived). The plant's truth only told the recorded ECU "all of k is sent"; in
//! process there is nothing to wait for.

use super::read::RecordedCycle;
use super::{ReplayError, ReplayedEcu};
use crate::participant::EcuModel;
use bus_types::ActuatorCommand;

/// An ECU model stepped in process.
pub struct BuiltIn<E: EcuModel>(pub E);

impl<E: EcuModel> ReplayedEcu for BuiltIn<E> {
    fn step(&mut self, c: &RecordedCycle) -> Result<ActuatorCommand, ReplayError> {
        Ok(self.0.step(&c.tick.payload, c.sensors.as_ref()))
    }
}
