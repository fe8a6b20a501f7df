//! The list of the run's file formats ([`Artifact`] impls) and what the recorder does with
//! all of them: set an earlier run's large files aside, create, feed, flush, finish. One line
//! of the `artifacts!` list at the end adds a format.

use super::artifact::{Artifact, Cycle, FlushPoint};
use super::csv::CsvTables;
use super::mcap_rec::McapRecorder;
use super::RecorderOptions;
use crate::rows::{FaultEvent, RunMeta};
use serde_json::Value;
use std::path::{Path, PathBuf};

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
