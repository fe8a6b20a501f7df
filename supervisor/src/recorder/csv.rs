//! `signals.csv` and `timing.csv`: one row per cycle each, written together in whole-row
//! batches (one `write` per batch and file), so a crash never leaves half a row.
//!
//! The columns and the text of every number are those of [`crate::rows`]; this is the
//! [`Artifact`] that puts them into the two files.

use super::artifact::{Artifact, Cycle, FlushPoint};
use super::RecorderOptions;
use crate::rows::{RowFormatter, RunMeta, SIGNAL_MAX_COLUMNS, TIMING_MAX_COLUMNS};
use anyhow::Context;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The two CSV files of a run and the rows formatted since the last write.
pub(crate) struct CsvTables {
    signals: File,
    signals_path: PathBuf,
    /// Bytes of whole rows (and the header) in signals.csv.
    signals_len: u64,
    timing: File,
    timing_path: PathBuf,
    /// Bytes of whole rows (and the header) in timing.csv.
    timing_len: u64,
    /// Rows of signals.csv formatted since the last write.
    sig_buf: Vec<u8>,
    /// Rows of timing.csv formatted since the last write.
    tim_buf: Vec<u8>,
    sig_fmt: RowFormatter<SIGNAL_MAX_COLUMNS>,
    tim_fmt: RowFormatter<TIMING_MAX_COLUMNS>,
}

impl Artifact for CsvTables {
    const FILES: &'static [&'static str] = &["signals.csv", "timing.csv"];

    fn wanted(options: &RecorderOptions) -> bool {
        options.csv
    }

    /// Creates the files and writes the CSV headers.
    fn create(dir: &Path, meta: &RunMeta) -> anyhow::Result<Self> {
        let open = |name: &str, header: &str| -> anyhow::Result<(File, PathBuf)> {
            let path = dir.join(name);
            let mut f =
                File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
            f.write_all(header.as_bytes())
                .with_context(|| format!("cannot write {}", path.display()))?;
            Ok((f, path))
        };
        let signal_header = meta.signal_layout.header();
        let timing_header = meta.timing_layout.header();
        let (signals, signals_path) = open("signals.csv", &signal_header)?;
        let (timing, timing_path) = open("timing.csv", &timing_header)?;
        Ok(CsvTables {
            signals,
            signals_path,
            signals_len: signal_header.len() as u64,
            timing,
            timing_path,
            timing_len: timing_header.len() as u64,
            sig_buf: Vec::with_capacity(1 << 20),
            tim_buf: Vec::with_capacity(1 << 17),
            sig_fmt: RowFormatter::new(),
            tim_fmt: RowFormatter::new(),
        })
    }

    #[inline]
    fn write_cycle(&mut self, cycle: &Cycle<'_>, meta: &RunMeta) -> anyhow::Result<()> {
        let (sv, sn) = meta.signal_layout.values(cycle.signal, cycle.record);
        self.sig_fmt.write_slice(&sv[..sn], &mut self.sig_buf);
        let (tv, tn) = cycle.timing.to_array();
        self.tim_fmt.write_slice(&tv[..tn], &mut self.tim_buf);
        Ok(())
    }

    /// Writes the rows formatted since the last call, one `write` per file.
    fn flush(&mut self, _at: FlushPoint) -> anyhow::Result<bool> {
        if self.sig_buf.is_empty() {
            return Ok(true);
        }
        let r = self
            .signals
            .write_all(&self.sig_buf)
            .with_context(|| format!("cannot write {}", self.signals_path.display()))
            .and_then(|_| {
                self.timing
                    .write_all(&self.tim_buf)
                    .with_context(|| format!("cannot write {}", self.timing_path.display()))
            });
        let r = match r {
            Ok(()) => {
                self.signals_len += self.sig_buf.len() as u64;
                self.timing_len += self.tim_buf.len() as u64;
                Ok(true)
            }
            Err(e) => {
                // A failed write (disk full) may have left part of a row: cut both files back
                // to the last whole batch so every reader sees only complete rows.
                let _ = self.signals.set_len(self.signals_len);
                let _ = self.timing.set_len(self.timing_len);
                Err(e)
            }
        };
        self.sig_buf.clear();
        self.tim_buf.clear();
        r
    }
}
