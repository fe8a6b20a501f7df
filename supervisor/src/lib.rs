//! # supervisor: the `sbw` co-simulation supervisor
//!
//! Owns the clock, starts and watches the participant processes, injects faults, measures
//! timing and writes the run directory. The binary `sbw` is a thin wrapper over this library.
pub mod abort;
pub mod campaign;
pub mod cli;
pub mod clock;
pub mod conformance;
pub mod doctor;
pub mod engine;
pub mod faults;
pub mod output;
pub mod participant;
pub mod record;
pub mod rt;
pub mod scenario;
pub mod timing;
pub mod topology;
