//! # sbw-plant-fmu: the plant as an FMI 2.0 co-simulation FMU
//!
//! The shared library (`libsbw_plant_fmu.so`, in the FMU as `binaries/linux64/sbw_plant.so`)
//! exports the FMI 2.0 C functions ([`ffi`]) over the plant's own step code
//! ([`plant::Plant::step`]), one 1 ms cycle per `fmi2DoStep`. The rlib gives `sbw fmu export`
//! the same variable table ([`vars`]) and the modelDescription.xml made from it ([`xml`]).
//!
//! The step's data flow is the co-simulation's (ARCHITECTURE.md, "One 1 ms cycle k"): the
//! inputs set before `fmi2DoStep(t_{k-1}, 1 ms)` are the commands of cycle k-1, held over
//! `[t_{k-1}, t_k]`; the outputs after it are the plant's truth at `t_k`, the `signals.csv` row
//! of cycle k. docs/fmu.md has the user's side.

pub mod ffi;
pub mod model;
pub mod vars;
pub mod xml;

pub use model::{
    Instance, ParamSpace, VehicleDefaults, PARAMS_RESOURCE, STEP_SIZE_S, VEHICLE_RESOURCE,
};

/// The FMU's `modelIdentifier`: the name of its shared library in `binaries/<platform>/`.
pub const MODEL_IDENTIFIER: &str = "sbw_plant";

/// The file name cargo gives the shared library on this platform.
pub const LIBRARY_FILE: &str = "libsbw_plant_fmu.so";
