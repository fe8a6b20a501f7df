//! What every file format the writer thread produces while a run goes on implements: the
//! [`Artifact`] trait, and the [`Cycle`] and [`FlushPoint`] it is fed with.
//!
//! Adding an output format: implement [`Artifact`] for the type that writes it and add one
//! line to the `artifacts!` list at the end of `formats.rs`. The recorder then sets aside an
//! earlier run's large files of that format, creates the format's files at start (when
//! [`Artifact::wanted`] says the run's options ask for it), feeds it every cycle and fault
//! event on the writer thread, flushes it when the writer has drained the channel, and
//! finishes it with the summary at the end of the run.
//!
//! Dispatch is static: the list becomes the enum `AnyArtifact`, one variant per format, and
//! each call is a `match` on it (no boxing, no virtual call per row). The writer thread
//! derives the rows of a cycle once ([`Cycle`]) for every format.

use super::RecorderOptions;
use crate::record::CycleRecord;
use crate::rows::{FaultEvent, RunMeta, SignalRow, TimingRow};
use serde_json::Value;
use std::path::Path;

/// One cycle as every format sees it: the record and its rows (derived once per cycle).
pub(crate) struct Cycle<'a> {
    /// What the engine recorded.
    pub record: &'a CycleRecord,
    /// Its signals.csv row.
    pub signal: &'a SignalRow,
    /// Its timing.csv row.
    pub timing: &'a TimingRow,
}

/// When the writer thread asks a format to flush.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum FlushPoint {
    /// The writer has drained what was waiting in the channel (at most about 1000 records).
    Batch,
    /// The writer woke without a cycle to write (nothing arrived for 200 ms, or only fault
    /// events): a paused or slow run should be on disk too.
    Idle,
    /// The channel has closed; no cycle follows.
    End,
}

/// One output format of a run: one or more files written while the run goes on.
///
/// Called on the recorder's writer thread (SCHED_OTHER), never on the engine's:
/// [`create`](Artifact::create) at start, [`write_cycle`](Artifact::write_cycle) once per
/// cycle in cycle order, [`write_event`](Artifact::write_event) for each fault event between
/// the cycles, [`flush`](Artifact::flush) after each batch, and [`finish`](Artifact::finish)
/// with the summary once the run has ended. `write_cycle` is the hot path: no allocation
/// per cycle (buffers grow, amortised, and are reused). The first error stops the format
/// (it is reported in the run's errors; the other formats go on).
pub(crate) trait Artifact: Sized + Send {
    /// The files it writes in the run directory; an earlier run's large ones are renamed
    /// away before [`create`](Artifact::create) (and deleted beside the run).
    const FILES: &'static [&'static str];

    /// Whether a run with these options writes it.
    fn wanted(options: &RecorderOptions) -> bool;

    /// Creates the files in the run directory `dir` and writes their headers.
    fn create(dir: &Path, meta: &RunMeta) -> anyhow::Result<Self>;

    /// Appends one cycle.
    fn write_cycle(&mut self, cycle: &Cycle<'_>, meta: &RunMeta) -> anyhow::Result<()>;

    /// Appends one fault event (a format without a place for events ignores it).
    fn write_event(&mut self, _event: &FaultEvent, _meta: &RunMeta) -> anyhow::Result<()> {
        Ok(())
    }

    /// Moves what was written into the files as the format does (whole rows, closed
    /// chunks). True when everything written so far is now in the files.
    fn flush(&mut self, at: FlushPoint) -> anyhow::Result<bool>;

    /// Closes the files at the end of the run, with summary.json (default: the files close
    /// when it is dropped).
    fn finish(self, _summary: &Value) -> anyhow::Result<()> {
        Ok(())
    }
}
