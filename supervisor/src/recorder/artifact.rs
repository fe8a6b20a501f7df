//! The file formats the writer thread produces while a run goes on, each one [`Artifact`].
//!
//! Adding an output format: implement [`Artifact`] for the type that writes it and add one
//! line to the [`artifacts!`] list at the end of this file. The recorder then sets aside an
//! earlier run's large files of that format, creates the format's files at start (when
//! [`Artifact::wanted`] says the run's options ask for it), feeds it every cycle and fault
//! event on the writer thread, flushes it when the writer has drained the channel, and
//! finishes it with the summary at the end of the run.
//!
//! Dispatch is static: the list becomes the enum [`AnyArtifact`], one variant per format, and
//! each call is a `match` on it (no boxing, no virtual call per row). The writer thread
//! derives the rows of a cycle once ([`Cycle`]) for every format.

use super::csv::CsvTables;
use super::mcap_rec::McapRecorder;
use super::RecorderOptions;
use crate::record::CycleRecord;
use crate::rows::{FaultEvent, RunMeta, SignalRow, TimingRow};
use serde_json::Value;
use std::path::{Path, PathBuf};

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

/// Declares the list of formats: the enum [`AnyArtifact`] and its static dispatch.
macro_rules! artifacts {
    ($( $(#[$doc:meta])* $variant:ident($ty:ty), )*) => {
        /// One format of the [`artifacts!`] list.
        // One value per format and run, created at start and moved to the writer thread
        // once: the size of the largest (the CSV formatters' remembered text, ~4 kB) costs
        // nothing, a box would cost an indirection per row.
        #[allow(clippy::large_enum_variant)]
        pub(crate) enum AnyArtifact {
            $( $(#[$doc])* $variant($ty), )*
        }

        impl AnyArtifact {
            /// The files of the formats `options` asks for, in list order.
            fn files(options: &RecorderOptions) -> Vec<&'static str> {
                let mut files = Vec::new();
                $(
                    if <$ty as Artifact>::wanted(options) {
                        files.extend_from_slice(<$ty as Artifact>::FILES);
                    }
                )*
                files
            }

            /// Creates the formats `options` asks for, in list order.
            fn create_all(
                dir: &Path,
                meta: &RunMeta,
                options: &RecorderOptions,
            ) -> anyhow::Result<Vec<AnyArtifact>> {
                let mut all = Vec::new();
                $(
                    if <$ty as Artifact>::wanted(options) {
                        all.push(AnyArtifact::$variant(<$ty as Artifact>::create(dir, meta)?));
                    }
                )*
                Ok(all)
            }

            /// [`Artifact::write_cycle`] of the format.
            #[inline]
            pub(crate) fn write_cycle(
                &mut self,
                cycle: &Cycle<'_>,
                meta: &RunMeta,
            ) -> anyhow::Result<()> {
                match self {
                    $( AnyArtifact::$variant(a) => a.write_cycle(cycle, meta), )*
                }
            }

            /// [`Artifact::write_event`] of the format.
            pub(crate) fn write_event(
                &mut self,
                event: &FaultEvent,
                meta: &RunMeta,
            ) -> anyhow::Result<()> {
                match self {
                    $( AnyArtifact::$variant(a) => a.write_event(event, meta), )*
                }
            }

            /// [`Artifact::flush`] of the format.
            pub(crate) fn flush(&mut self, at: FlushPoint) -> anyhow::Result<bool> {
                match self {
                    $( AnyArtifact::$variant(a) => a.flush(at), )*
                }
            }

            /// [`Artifact::finish`] of the format.
            pub(crate) fn finish(self, summary: &Value) -> anyhow::Result<()> {
                match self {
                    $( AnyArtifact::$variant(a) => a.finish(summary), )*
                }
            }
        }
    };
}

/// Files of an earlier run at least this large are set aside rather than truncated.
const SET_ASIDE_MIN_BYTES: u64 = 1 << 20;

/// Renames a large file of an earlier run out of the way, so that creating the new file
/// does not wait for the old one's pages to be freed (truncating the 40 MB signals.csv and
/// 75 MB recording.mcap of a 60 s run took about 25 ms on the project's VM, on the engine's
/// thread, before the first cycle). The hidden name `.NAME.old-PID` is removed by
/// [`remove_set_aside`]; if the rename fails, the file is truncated as before.
fn set_aside(path: &Path, out: &mut Vec<PathBuf>) {
    let Ok(m) = std::fs::symlink_metadata(path) else {
        return;
    };
    if !m.is_file() || m.len() < SET_ASIDE_MIN_BYTES {
        return;
    }
    let Some(name) = path.file_name() else { return };
    let to = path.with_file_name(format!(
        ".{}.old-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    if std::fs::rename(path, &to).is_ok() {
        out.push(to);
    }
}

/// Deletes the files [`open_all`] set aside (best effort: a file that cannot be removed
/// stays under its hidden name).
pub(super) fn remove_set_aside(files: &[PathBuf]) {
    for f in files {
        let _ = std::fs::remove_file(f);
    }
}

/// Creates every format `options` asks for in the run directory `dir`, after setting an
/// earlier run's large files aside. Returns the formats and the files set aside, which the
/// caller deletes off the engine's thread ([`remove_set_aside`]). When a format cannot be
/// created, the earlier run's files get their names back.
pub(super) fn open_all(
    dir: &Path,
    meta: &RunMeta,
    options: &RecorderOptions,
) -> anyhow::Result<(Vec<AnyArtifact>, Vec<PathBuf>)> {
    let mut set_aside_files = Vec::new();
    for name in AnyArtifact::files(options) {
        set_aside(&dir.join(name), &mut set_aside_files);
    }
    match AnyArtifact::create_all(dir, meta, options) {
        Ok(all) => Ok((all, set_aside_files)),
        Err(e) => {
            // No run will follow: the earlier run's files get their names back.
            for aside in &set_aside_files {
                let back = aside.file_name().and_then(|n| {
                    let n = n.to_string_lossy();
                    let n = n.strip_prefix('.')?;
                    Some(aside.with_file_name(&n[..n.rfind(".old-")?]))
                });
                if back.is_none_or(|b| std::fs::rename(aside, b).is_err()) {
                    let _ = std::fs::remove_file(aside);
                }
            }
            Err(e)
        }
    }
}

// The formats of a run, in the order they are created, fed and finished.
artifacts! {
    /// `signals.csv` and `timing.csv` ([`CsvTables`]).
    Csv(CsvTables),
    /// `recording.mcap` ([`McapRecorder`]).
    Mcap(McapRecorder),
}
