//! # supervisor: the `sbw` co-simulation supervisor
//!
//! Owns the clock, starts and watches the participant processes, injects faults, measures
//! timing and writes the run directory. The binary `sbw` is a thin wrapper over this library.
//!
//! The run directory is written in three layers, each a directory of its own: [`recorder`]
//! (what is written while the run goes on: CSV, MCAP, the progress line, the [`Recorder`]
//! itself), [`analysis`] (metrics, criteria, summary.json) and [`report`] (plots, `sbw plot`,
//! report.html, the campaign figure), over the rows they all read ([`rows`]). The recorder
//! calls the other two when a run finishes; analysis and report never import the recorder,
//! and analysis never imports the report.
//!
//! [`Recorder`]: recorder::Recorder
pub mod abort;
pub mod analysis;
pub mod bundled;
pub mod campaign;
pub mod cli;
pub mod clock;
pub mod conformance;
pub mod doctor;
pub mod engine;
pub mod faults;
pub mod fmu_export;
pub mod live;
pub mod mode;
pub mod participant;
pub mod provenance;
pub mod record;
pub mod recorder;
pub mod replay;
pub mod report;
pub mod rows;
pub mod rt;
pub mod scenario;
pub mod timing;
pub mod topology;
