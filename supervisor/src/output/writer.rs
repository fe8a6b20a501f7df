//! The recorder's writer thread: drains the record channel, formats rows, writes them in
//! whole-row batches and keeps the run in memory for the summary.

use super::mcap_rec::McapRecorder;
use super::metrics::{Metrics, MetricsAcc};
use super::rows::{
    RowFormatter, SignalRow, TimingRow, TimingTable, SIGNAL_MAX_COLUMNS, TIMING_MAX_COLUMNS,
};
use super::{FaultEvent, Msg, RunMeta, Shared, MCAP_FLUSH_CYCLES, MCAP_FLUSH_CYCLES_FAST};
use crate::record::CycleRecord;
use anyhow::Context;
use crossbeam::channel::{Receiver, RecvTimeoutError, Sender};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

/// Most records formatted into one batch before it is written.
const MAX_BATCH: usize = 1000;
/// Most rows reserved in advance (about 4 min at 1 kHz, ~130 MB of rows; longer runs grow).
const MAX_RESERVE_ROWS: usize = 1 << 18;

/// The open output files.
pub(super) struct Files {
    signals: File,
    signals_path: PathBuf,
    /// Bytes of whole rows (and the header) in signals.csv.
    signals_len: u64,
    timing: File,
    timing_path: PathBuf,
    /// Bytes of whole rows (and the header) in timing.csv.
    timing_len: u64,
    mcap: Option<McapRecorder>,
    /// Files of an earlier run in the same directory, renamed out of the way; the caller
    /// deletes them off the engine's thread ([`remove_set_aside`]).
    pub(super) set_aside: Vec<PathBuf>,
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

/// Deletes the files [`Files::create`] set aside (best effort: a file that cannot be
/// removed stays under its hidden name).
pub(super) fn remove_set_aside(files: &[PathBuf]) {
    for f in files {
        let _ = std::fs::remove_file(f);
    }
}

impl Files {
    /// Creates the files and writes the CSV headers.
    pub(super) fn create(dir: &Path, meta: &RunMeta, mcap: bool) -> anyhow::Result<Files> {
        let mut set_aside_files = Vec::new();
        for (name, used) in [
            ("signals.csv", true),
            ("timing.csv", true),
            ("recording.mcap", mcap),
        ] {
            if used {
                set_aside(&dir.join(name), &mut set_aside_files);
            }
        }
        let open = |name: &str, header: &str| -> anyhow::Result<(File, PathBuf)> {
            let path = dir.join(name);
            let mut f =
                File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
            f.write_all(header.as_bytes())
                .with_context(|| format!("cannot write {}", path.display()))?;
            Ok((f, path))
        };
        let opened = (|| {
            let s = open("signals.csv", &meta.signal_layout.header())?;
            let t = open("timing.csv", &meta.timing_layout.header())?;
            let m = if mcap {
                Some(McapRecorder::create(&dir.join("recording.mcap"), meta)?)
            } else {
                None
            };
            Ok((s, t, m))
        })();
        let ((signals, signals_path), (timing, timing_path), mcap) = match opened {
            Ok(o) => o,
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
                return Err(e);
            }
        };
        Ok(Files {
            signals,
            signals_path,
            signals_len: meta.signal_layout.header().len() as u64,
            timing,
            timing_path,
            timing_len: meta.timing_layout.header().len() as u64,
            mcap,
            set_aside: set_aside_files,
        })
    }
}

/// What the writer thread hands back when the channel closes.
pub(super) struct WriterOutput {
    pub signals: Vec<SignalRow>,
    pub timing: TimingTable,
    /// Rows written to the files (equal to `signals.len()` unless `truncated`).
    pub rows_written: u64,
    /// The run outgrew `keep_rows`: `signals` and `timing` were given up (read the files).
    pub truncated: bool,
    pub events: Vec<FaultEvent>,
    /// The recording, still open so that the summary can be added to its metadata.
    pub mcap: Option<McapRecorder>,
    /// The metrics of every row written, against y = 0 (no reference path): measured while
    /// the run goes on, so that the end of the run need not go over the rows again.
    pub metrics: Metrics,
    /// I/O errors (the first one stops writing the file concerned).
    pub errors: Vec<String>,
}

/// Puts the calling thread in the normal time-sharing class. A thread inherits the policy
/// of the thread that spawned it; a writer or progress thread spawned from the SCHED_FIFO
/// clock thread would otherwise compete with the 1 kHz loop for the CPU.
pub(super) fn demote_to_normal_priority() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pthread_setschedparam on the calling thread with a valid, initialised
    // parameter; failure only leaves the policy as it was.
    unsafe {
        libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &param);
    }
}

/// The writer thread's body.
pub(super) fn run(
    rx: Receiver<Msg>,
    pool: Sender<Vec<CycleRecord>>,
    mut files: Files,
    meta: RunMeta,
    shared: Arc<Shared>,
    keep_rows: usize,
) -> WriterOutput {
    demote_to_normal_priority();
    // Reserve the whole run up front (when its length is known): growing two Vecs of
    // 60 000 rows by doubling copied tens of MB and was a visible share of the writer's time.
    let expected = if meta.duration_s.is_finite() && meta.duration_s > 0.0 && meta.period_us > 0 {
        ((meta.duration_s * 1e6 / meta.period_us as f64).round() as usize).saturating_add(1)
    } else {
        0
    };
    let reserve = expected.min(keep_rows).min(MAX_RESERVE_ROWS);
    let mut out = WriterOutput {
        signals: Vec::with_capacity(reserve),
        timing: TimingTable {
            layout: meta.timing_layout.clone(),
            rows: Vec::with_capacity(reserve),
        },
        rows_written: 0,
        truncated: false,
        events: Vec::new(),
        mcap: None,
        metrics: Metrics::default(),
        errors: Vec::new(),
    };
    let mut metrics = MetricsAcc::new(None);
    let mut sig_buf = Vec::with_capacity(1 << 20);
    let mut tim_buf = Vec::with_capacity(1 << 17);
    let mut sig_fmt = RowFormatter::<SIGNAL_MAX_COLUMNS>::new();
    let mut tim_fmt = RowFormatter::<TIMING_MAX_COLUMNS>::new();
    let mut since_mcap_flush = 0u64;
    let flush_cycles = if meta.mode == "realtime" {
        MCAP_FLUSH_CYCLES
    } else {
        MCAP_FLUSH_CYCLES_FAST
    };
    let mut csv_ok = true;
    let mut mcap_ok = true;
    let mut open = true;
    while open {
        let first = match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(m) => Some(m),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        let mut batch = 0usize;
        let mut next = first;
        while let Some(msg) = next.take() {
            match msg {
                Msg::Cycles(mut recs) => {
                    for rec in &recs {
                        let s = SignalRow::from_record(rec);
                        let t = TimingRow::from_record(rec, &meta.timing_layout);
                        let (sv, sn) = meta.signal_layout.values(&s, rec);
                        sig_fmt.write_slice(&sv[..sn], &mut sig_buf);
                        let (tv, tn) = t.to_array();
                        tim_fmt.write_slice(&tv[..tn], &mut tim_buf);
                        metrics.push(&s);
                        out.rows_written += 1;
                        if !out.truncated {
                            if out.signals.len() < keep_rows {
                                out.signals.push(s);
                                out.timing.rows.push(t);
                            } else {
                                // Too long to hold: free it now; finish() streams the files.
                                out.truncated = true;
                                out.signals = Vec::new();
                                out.timing.rows = Vec::new();
                            }
                        }
                        if let (Some(m), true) = (files.mcap.as_mut(), mcap_ok) {
                            if let Err(e) = m.write_cycle(rec, &meta) {
                                out.errors.push(format!("recording.mcap: {e:#}"));
                                mcap_ok = false;
                            }
                        }
                    }
                    since_mcap_flush += recs.len() as u64;
                    batch += recs.len();
                    recs.clear();
                    // Back to the engine for refilling (fails only once it has finished).
                    let _ = pool.try_send(recs);
                }
                Msg::Event(ev) => {
                    if let (Some(m), true) = (files.mcap.as_mut(), mcap_ok) {
                        if let Err(e) = m.write_event(&ev, &meta) {
                            out.errors.push(format!("recording.mcap: {e:#}"));
                            mcap_ok = false;
                        }
                    }
                    out.events.push(ev);
                }
            }
            if batch < MAX_BATCH {
                match rx.try_recv() {
                    Ok(m) => next = Some(m),
                    Err(crossbeam::channel::TryRecvError::Empty) => {}
                    Err(crossbeam::channel::TryRecvError::Disconnected) => open = false,
                }
            }
        }
        if csv_ok && !sig_buf.is_empty() {
            // One write per batch and file: rows reach the file whole.
            let r = files
                .signals
                .write_all(&sig_buf)
                .with_context(|| format!("cannot write {}", files.signals_path.display()))
                .and_then(|_| {
                    files
                        .timing
                        .write_all(&tim_buf)
                        .with_context(|| format!("cannot write {}", files.timing_path.display()))
                });
            if let Err(e) = r {
                // A failed write (disk full) may have left part of a row: cut both files back
                // to the last whole batch so every reader sees only complete rows.
                let _ = files.signals.set_len(files.signals_len);
                let _ = files.timing.set_len(files.timing_len);
                out.errors.push(format!("{e:#}"));
                csv_ok = false;
            } else {
                files.signals_len += sig_buf.len() as u64;
                files.timing_len += tim_buf.len() as u64;
            }
        }
        sig_buf.clear();
        tim_buf.clear();
        if since_mcap_flush >= flush_cycles || (first_is_timeout(batch) && since_mcap_flush > 0) {
            if let (Some(m), true) = (files.mcap.as_mut(), mcap_ok) {
                if let Err(e) = m.flush() {
                    out.errors.push(format!("recording.mcap: {e:#}"));
                    mcap_ok = false;
                } else {
                    shared
                        .mcap_flushed
                        .store(out.rows_written, Ordering::Release);
                }
            }
            since_mcap_flush = 0;
        }
        shared
            .written
            .store(out.signals.len() as u64, Ordering::Release);
    }
    if let Some(m) = files.mcap.as_mut() {
        if mcap_ok {
            if let Err(e) = m.flush() {
                out.errors.push(format!("recording.mcap: {e:#}"));
            }
        }
    }
    out.mcap = files.mcap.take();
    out.metrics = metrics.finish();
    out
}

/// An idle wake (nothing arrived for a while): flush the MCAP chunk so that a paused or
/// slow run is on disk too.
fn first_is_timeout(batch: usize) -> bool {
    batch == 0
}
