//! # recorder: the run directory, written while the run goes on
//!
//! Everything a finished run leaves behind, and the machinery that writes it without
//! disturbing the 1 kHz loop:
//!
//! | file | written by |
//! |---|---|
//! | `scenario.toml` | [`Recorder::start`]: the scenario text exactly as run |
//! | `signals.csv` | writer thread, one row per cycle ([`SignalRow`]; `csv.rs`) |
//! | `timing.csv` | writer thread, one row per cycle ([`TimingRow`](crate::rows::TimingRow); `csv.rs`) |
//! | `recording.mcap` | writer thread: every sample with publish and receive stamps ([`mcap_rec`]) |
//! | `summary.json` | [`Recorder::finish`], assembled by [`crate::analysis::summary`]: run facts, timing, faults, metrics, criteria |
//! | `plots/*.png` | [`Recorder::finish`] and `sbw plot` ([`crate::report::plots`]) |
//! | `report.html` | [`Recorder::finish`]: one self-contained page ([`crate::report::html`]) |
//! | `reference_path.csv` | [`Recorder::finish`], when [`SummaryInputs::reference_path`] is given |
//!
//! The files written while the run goes on are the output formats of `artifact.rs`: each one
//! implements its trait `Artifact`, and adding a format is one implementation and one line in
//! that file's list. The rows and their text are [`crate::rows`]; what the
//! summary says is [`crate::analysis`]; the figures and the page are [`crate::report`]. The
//! recorder calls the last two when the run finishes; neither imports the recorder.
//!
//! The engine calls [`Recorder::record`] once per cycle. That call only copies the
//! [`CycleRecord`] into a batch taken from a pool allocated at start, hands full batches to
//! the writer over a bounded channel and bumps a few atomics for the [`Progress`] line: no
//! formatting, no allocation, and in real-time mode no blocking (batches of one record sent
//! with `try_send`; when every batch is in flight the record is dropped and counted in the
//! summary). Lockstep and in-process runs, which have no wall clock to keep up with, send
//! batches of [`BATCH_CYCLES_FAST`] (one channel operation and at most one wake-up of the
//! writer per batch) and wait for the writer when the pool is empty
//! ([`RecorderOptions::backpressure`]): nothing is lost. Formatting and file I/O happen on a writer thread
//! (SCHED_OTHER even when spawned from a real-time thread). It writes each batch of rows with
//! one `write` call and closes the MCAP chunk every [`MCAP_FLUSH_CYCLES`] cycles
//! ([`MCAP_FLUSH_CYCLES_FAST`] in the modes faster than real time) and whenever
//! it goes idle, so a crash of the supervisor loses at most the records still in the channel
//! and the open chunk, never half a CSV row.
//!
//! The end of a run is on the critical path of every batch run, so it is spread over
//! threads too: the writer measures the [`Metrics`] as rows go by; the figure threads are
//! started with the run and load the plot font while it goes on (the first also deletes the
//! large files an earlier run left in the directory, which are renamed away at start rather
//! than truncated on the engine's thread); at the end they draw the figures and base64 them
//! for the report while another thread writes summary.json and closes the MCAP file.
//!
//! ```no_run
//! use supervisor::analysis::SummaryInputs;
//! use supervisor::recorder::Recorder;
//! use supervisor::record::CycleRecord;
//! use supervisor::rows::RunMeta;
//! # fn main() -> anyhow::Result<()> {
//! let meta = RunMeta { scenario_name: "demo".into(), mode: supervisor::mode::Mode::Inprocess, period_us: 1000,
//!                      duration_s: 1.0, ..Default::default() };
//! let mut rec = Recorder::start("runs/demo".as_ref(), &meta)?;
//! for k in 0..1000 {
//!     let mut c = CycleRecord::default();
//!     c.tick.payload = bus_types::Tick::step(k, 1_000_000);
//!     rec.record(&c);
//! }
//! let data = rec.finish(SummaryInputs { result: supervisor::abort::RunResult::Ok, cycles: 1000, ..Default::default() })?;
//! assert_eq!(data.signals.len(), 1000);
//! # Ok(()) }
//! ```

pub(crate) mod artifact;
pub(crate) mod csv;
pub mod disk;
mod formats;
pub mod mcap_rec;
mod mcap_write;
pub mod progress;
pub use disk::Record;
mod writer;

pub use progress::Progress;

use crate::abort::RunResult;
use crate::analysis::{self, Criteria, CriterionResult, Metrics, MetricsAcc, SummaryInputs};
use crate::record::CycleRecord;
use crate::report;
use crate::rows::{self, FaultEvent, RunMeta, SignalRow, TimingTable};
use anyhow::{bail, Context};
use crossbeam::channel::{self, Receiver, Sender, TrySendError};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Capacity of the record channel [cycles]: 8 s at 1 kHz (about 11 MB), far more than any
/// stall of the writer thread seen on the project's VM (tens of ms), so drops mean a real fault.
pub const CHANNEL_CAPACITY: usize = 8192;

/// Cycles per batch handed to the writer in the lockstep and in-process modes. One channel
/// operation (and at most one wake of the writer) per batch instead of per cycle; 64 records
/// (about 85 kB) keep a batch in the cache between the two threads.
pub const BATCH_CYCLES_FAST: usize = 64;

/// Records the lockstep and in-process modes keep in flight (filled batches waiting for the
/// writer plus the one being filled): enough to ride out a writer's file write, small enough
/// to stay in the cache. These modes wait for the writer when all are in use.
pub const IN_FLIGHT_FAST: usize = 2048;

/// Rows kept in memory for [`RunData`] and the plots: 32 768 cycles (about 33 s at 1 kHz,
/// about 40 MB of signal and timing rows). A longer run keeps every 2nd, 4th, ... row
/// ([`RunData::signal_stride`]), so the supervisor's memory does not grow with the run (in
/// realtime all of it is locked by mlockall); the files hold every row and the metrics are
/// measured on every row. 32 768 points are still several per pixel of a plot.
pub const KEEP_ROWS_MAX: usize = 32_768;

/// Simulated duration beyond which recording.mcap is LZ4-compressed in every mode, not only
/// in realtime \[s\]: long runs are bounded by disk, short ones by the writer's CPU.
pub const LONG_RUN_S: f64 = 60.0;

/// The MCAP chunk is closed and flushed every this many cycles (100 ms at 1 kHz): a crash
/// loses at most one chunk of the recording; the CSV files lose nothing that was written.
pub const MCAP_FLUSH_CYCLES: u64 = 100;

/// The same for the lockstep and in-process modes, which run many times faster than real
/// time: 2000 cycles are still only tens of ms of wall time there, and chunks of 100 cycles
/// (600 per minute simulated, each with its own compressor, index and seek) cost more than
/// compressing the data.
pub const MCAP_FLUSH_CYCLES_FAST: u64 = 2000;

/// Which outputs a [`Recorder`] produces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecorderOptions {
    /// Write `signals.csv` and `timing.csv`.
    pub csv: bool,
    /// Write `recording.mcap`.
    pub mcap: bool,
    /// Draw `plots/`.
    pub plots: bool,
    /// Write `report.html` (embeds the plots; drawn even when `plots` is false).
    pub report: bool,
    /// Show the live progress line on stderr when it is a terminal.
    pub progress: bool,
    /// When the channel is full, wait for the writer instead of dropping the record. Right for
    /// lockstep and in-process runs (no wall clock to keep up with, faster than the writer);
    /// never for real-time runs, where [`Recorder::record`] must not block.
    pub backpressure: bool,
    /// Start the figure threads (font loading) and the deletion of an earlier run's files
    /// in the same directory beside the run, instead of before it (deletion) and after it
    /// (figures). Not in real-time runs: that work is kernel time (file reads, page faults,
    /// freeing a big file's pages), which delays the wake-ups of the real-time threads on a
    /// kernel without full preemption (measured: a third of the wakes over 150 us of a
    /// realtime lane change fell in its first 200 ms).
    pub beside_run: bool,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            csv: true,
            mcap: true,
            plots: true,
            report: true,
            progress: true,
            backpressure: false,
            beside_run: true,
        }
    }
}

impl RecorderOptions {
    /// Full outputs; backpressure and work beside the run everywhere but in the real-time
    /// mode.
    pub fn for_mode(mode: crate::mode::Mode) -> Self {
        let realtime = mode == crate::mode::Mode::Realtime;
        Self {
            backpressure: !realtime,
            beside_run: !realtime,
            ..Self::default()
        }
    }

    /// A campaign member run that is kept (`--keep-runs`): as [`RecorderOptions::campaign`],
    /// with the figures and report.html a user opens to see what went wrong.
    pub fn campaign_kept() -> Self {
        Self {
            plots: true,
            report: true,
            ..Self::campaign()
        }
    }

    /// Campaign member runs: CSV and summary only, no progress line, lossless.
    pub fn campaign() -> Self {
        Self {
            csv: true,
            mcap: false,
            plots: false,
            report: false,
            progress: false,
            backpressure: true,
            beside_run: true,
        }
    }
}

/// The run in memory, for campaigns, fault-reaction analysis and tests.
#[derive(Debug, Clone, Default)]
pub struct RunData {
    /// The run directory.
    pub run_dir: PathBuf,
    /// Every row of signals.csv.
    pub signals: Vec<SignalRow>,
    /// Every row of timing.csv, with its columns.
    pub timing: TimingTable,
    /// Vehicle metrics (the `metrics` object).
    pub metrics: Metrics,
    /// Every criterion of the scenario with its value and limit.
    pub criteria: Vec<CriterionResult>,
    /// Final result: `ok` or `aborted`.
    pub result: RunResult,
    /// Why the run was aborted (engine reason or failed criteria).
    pub abort_reason: Option<String>,
    /// summary.json as written.
    pub summary: Value,
    /// Records dropped because the channel was full.
    pub dropped_records: u64,
    /// Problems that did not stop the run (a plot that could not be drawn, ...).
    pub warnings: Vec<String>,
    /// Fault events recorded with [`Recorder::record_event`].
    pub events: Vec<FaultEvent>,
    /// 1 when `signals` and `timing` hold every row; k when the run was longer than
    /// [`KEEP_ROWS_MAX`] and they hold every k-th row (the files hold all; the metrics are
    /// exact either way).
    pub signal_stride: usize,
}

impl RunData {
    /// True if the run completed and every criterion passed (exit status 0).
    pub fn passed(&self) -> bool {
        self.result == RunResult::Ok
    }
}

/// Messages to the writer thread.
enum Msg {
    /// Cycle records in cycle order; the writer returns the emptied batch to the pool.
    Cycles(Vec<CycleRecord>),
    Event(FaultEvent),
}

/// Counters shared by the engine side and the writer thread.
#[derive(Debug, Default)]
struct Shared {
    /// Records dropped because the channel was full.
    dropped: AtomicU64,
    /// Cycle records whose rows have reached the files.
    written: AtomicU64,
    /// Cycle records every output format has put into its files (the CSV rows written and
    /// the MCAP chunk closed).
    flushed: AtomicU64,
}

/// Writes one run directory. Create with [`Recorder::start`], feed with [`Recorder::record`],
/// close with [`Recorder::finish`]. Dropping it without `finish` still writes every record
/// already sent and closes the MCAP file properly (no summary).
pub struct Recorder {
    run_dir: PathBuf,
    meta: RunMeta,
    options: RecorderOptions,
    tx: Option<Sender<Msg>>,
    /// Empty batches coming back from the writer (all allocated at start).
    pool: Receiver<Vec<CycleRecord>>,
    /// The batch being filled; None when the pool had none left (real-time mode drops then).
    batch: Option<Vec<CycleRecord>>,
    /// Records per batch: 1 in real-time mode (each record reaches the writer at once, as
    /// before batching), [`BATCH_CYCLES_FAST`] otherwise.
    batch_len: usize,
    writer: Option<JoinHandle<writer::WriterOutput>>,
    shared: Arc<Shared>,
    progress: Option<Progress>,
    criteria: Criteria,
    /// Fault events that found the channel full; resent before the next cycle.
    pending_events: Vec<FaultEvent>,
    /// The threads that draw the figures at the end, started with the run (they load the
    /// plot font meanwhile; the first also deletes the files of an earlier run).
    workers: Option<report::plots::FigureWorkers>,
    /// The thread that deletes the files of an earlier run when no figures are drawn.
    cleanup: Option<JoinHandle<()>>,
    /// The same scenario run without its faults, overlaid on this run's figures.
    fault_free: Option<Arc<[SignalRow]>>,
}

impl Recorder {
    /// Creates `run_dir`, writes `scenario.toml` and starts the writer thread with the
    /// options of [`RecorderOptions::for_mode`].
    pub fn start(run_dir: &Path, meta: &RunMeta) -> anyhow::Result<Recorder> {
        Self::start_with(run_dir, meta, RecorderOptions::for_mode(meta.mode))
    }

    /// As [`Recorder::start`], with explicit options.
    pub fn start_with(
        run_dir: &Path,
        meta: &RunMeta,
        options: RecorderOptions,
    ) -> anyhow::Result<Recorder> {
        Self::start_inner(run_dir, meta, options, CHANNEL_CAPACITY, KEEP_ROWS_MAX)
    }

    /// As [`Recorder::start_with`], with a channel of `capacity` cycles and at most
    /// `keep_rows` rows in memory (tests).
    fn start_inner(
        run_dir: &Path,
        meta: &RunMeta,
        options: RecorderOptions,
        capacity: usize,
        keep_rows: usize,
    ) -> anyhow::Result<Recorder> {
        crate::rt::set_run_phase(crate::rt::RunPhase::Recording);
        // Parse the criteria first: a bad [criteria] table is bad input, found before the run.
        let criteria = Criteria::from_scenario_toml(&meta.scenario_toml)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        if meta.period_us == 0 {
            bail!("run period must be > 0 us");
        }
        std::fs::create_dir_all(run_dir)
            .with_context(|| format!("cannot create the run directory {}", run_dir.display()))?;
        let scenario_path = run_dir.join("scenario.toml");
        std::fs::write(&scenario_path, &meta.scenario_toml).with_context(|| {
            format!(
                "cannot write {} (is the run directory writable?)",
                scenario_path.display()
            )
        })?;
        let (artifacts, set_aside) = formats::open_all(run_dir, meta, &options)?;
        // Every batch is allocated here, none on the engine's thread later. Real-time runs keep
        // the full `capacity` in flight (drops mean a stalled writer); the faster modes wait
        // for the writer anyway and keep fewer, for the cache.
        let capacity = capacity.max(1);
        let (batch_len, in_flight) = if options.backpressure {
            let b = BATCH_CYCLES_FAST.min(capacity);
            (b, capacity.min(IN_FLIGHT_FAST).max(b))
        } else {
            (1, capacity)
        };
        let batches = (in_flight / batch_len).max(1);
        // Both channels hold every batch (and the message channel a few events besides), so
        // sending a batch does not wait; only the pool can run dry.
        let (tx, rx) = channel::bounded(batches + 16);
        let (pool_tx, pool) = channel::bounded(batches);
        for _ in 1..batches {
            let _ = pool_tx.send(Vec::with_capacity(batch_len));
        }
        let batch = Some(Vec::with_capacity(batch_len));
        let shared = Arc::new(Shared::default());
        let shared_w = Arc::clone(&shared);
        let meta_w = meta.clone();
        let writer = std::thread::Builder::new()
            .name("sbw-recorder".into())
            .spawn(move || writer::run(rx, pool_tx, artifacts, meta_w, shared_w, keep_rows))
            .context("cannot start the recorder thread")?;
        let total_cycles = if meta.duration_s.is_finite() && meta.duration_s > 0.0 {
            // Cycles 0..=N: the prime cycle at t = 0 plus one per period.
            Some((meta.duration_s * 1e6 / meta.period_us as f64).round() as u64 + 1)
        } else {
            None
        };
        let progress = options
            .progress
            .then(|| Progress::start(total_cycles, meta.period_us as f64 * 1e-6))
            .flatten();
        // Beside the run, on helper threads (SCHED_OTHER, so a real-time caller's loop
        // keeps its priority): delete the files of an earlier run in this directory, and
        // start the figure threads, which load the plot font while the run goes on. Where a
        // thread cannot start, the files are deleted here and the figures drawn on threads
        // started at the end.
        let (mut workers, mut cleanup) = (None, None);
        if !options.beside_run {
            // Figures on threads started at the end; old files deleted below, before the run.
        } else if options.plots || options.report {
            let files = set_aside.clone();
            workers =
                report::plots::FigureWorkers::start(move || formats::remove_set_aside(&files));
        } else if !set_aside.is_empty() {
            let files = set_aside.clone();
            cleanup = std::thread::Builder::new()
                .name("sbw-cleanup".into())
                .spawn(move || {
                    crate::rt::demote_to_normal_priority();
                    formats::remove_set_aside(&files);
                })
                .ok();
        }
        if workers.is_none() && cleanup.is_none() {
            formats::remove_set_aside(&set_aside);
        }
        Ok(Recorder {
            run_dir: run_dir.to_path_buf(),
            meta: meta.clone(),
            options,
            tx: Some(tx),
            pool,
            batch,
            batch_len,
            writer: Some(writer),
            shared,
            progress,
            criteria,
            pending_events: Vec::new(),
            workers,
            cleanup,
            fault_free: None,
        })
    }

    /// True if `finish` draws figures (plots/ or report.html), which is when a fault run's
    /// fault-free reference is worth computing for them.
    pub fn draws_figures(&self) -> bool {
        self.options.plots || self.options.report
    }

    /// The fault-free run of this (fault) run's scenario: its figures overlay it (grey,
    /// dashed, "fault-free"). Only for figures: summary.json is not affected.
    pub fn set_fault_free(&mut self, rows: Arc<[SignalRow]>) {
        self.fault_free = Some(rows);
    }

    /// The run directory.
    pub fn run_dir(&self) -> &Path {
        &self.run_dir
    }

    /// The criteria parsed from the scenario's `[criteria]` table.
    pub fn criteria(&self) -> &Criteria {
        &self.criteria
    }

    /// Hands one cycle to the writer. Never blocks in real-time mode (when every batch is in
    /// flight the record is dropped and counted); never allocates. In the lockstep and
    /// in-process modes records go in batches of [`BATCH_CYCLES_FAST`] and a full pool waits
    /// for the writer.
    pub fn record(&mut self, rec: &CycleRecord) {
        if let Some(p) = &self.progress {
            p.observe(rec);
        }
        if self.tx.is_none() {
            return;
        }
        if !self.pending_events.is_empty() {
            self.resend_events();
        }
        if self
            .batch
            .as_ref()
            .is_some_and(|b| b.len() >= self.batch_len)
        {
            // A full batch that found the channel full last time (events took its room).
            self.send_batch(false);
        }
        if self.batch.is_none() {
            self.batch = if self.options.backpressure {
                self.pool.recv().ok()
            } else {
                self.pool.try_recv().ok()
            };
        }
        match self.batch.as_mut() {
            Some(batch) if batch.len() < self.batch_len => {
                // The one copy of the record on the engine's side: into the batch.
                batch.push(*rec);
                if batch.len() >= self.batch_len {
                    self.send_batch(false);
                }
            }
            _ => self.note_drop(),
        }
    }

    fn note_drop(&self) {
        self.shared.dropped.fetch_add(1, Ordering::Relaxed);
        if let Some(p) = &self.progress {
            p.note_drop();
        }
    }

    /// Sends the batch being filled (if any records are in it). Waits for room only with
    /// backpressure or when `wait` (the end of the run); otherwise a batch that finds the
    /// channel full stays where it is.
    fn send_batch(&mut self, wait: bool) {
        let Some(tx) = &self.tx else { return };
        let Some(b) = self.batch.take_if(|b| !b.is_empty()) else {
            return;
        };
        let n = b.len() as u64;
        let r = if wait || self.options.backpressure {
            tx.send(Msg::Cycles(b))
                .map_err(|e| TrySendError::Disconnected(e.0))
        } else {
            tx.try_send(Msg::Cycles(b))
        };
        match r {
            Ok(()) => {}
            Err(TrySendError::Full(Msg::Cycles(b))) => self.batch = Some(b),
            // The writer thread is gone (it panicked): the records are lost, and counted.
            Err(_) => {
                self.shared.dropped.fetch_add(n, Ordering::Relaxed);
            }
        }
    }

    /// Sends the fault events that found the channel full, in order.
    fn resend_events(&mut self) {
        let Some(tx) = &self.tx else { return };
        while let Some(ev) = self.pending_events.first() {
            match tx.try_send(Msg::Event(ev.clone())) {
                Ok(()) => drop(self.pending_events.remove(0)),
                Err(_) => break,
            }
        }
    }

    /// Tells the progress line the engine's deadline-miss count so far (atomic store; call as
    /// often as convenient, e.g. every cycle).
    pub fn set_deadline_misses(&self, total: u64) {
        if let Some(p) = &self.progress {
            p.set_deadline_misses(total);
        }
    }

    /// Records a fault event (MCAP `/faults` channel, report). Never blocks: if the channel
    /// is full the event waits in the recorder and goes with the next cycle (events are rare
    /// and must not be lost).
    pub fn record_event(&mut self, event: FaultEvent) {
        // The cycles before the event go first: the writer places events on the time axis
        // of the newest cycle it has seen.
        self.send_batch(false);
        if !self.pending_events.is_empty() {
            self.resend_events();
        }
        if let Some(tx) = &self.tx {
            if !self.pending_events.is_empty() {
                self.pending_events.push(event);
            } else if let Err(TrySendError::Full(Msg::Event(ev))) = tx.try_send(Msg::Event(event)) {
                self.pending_events.push(ev);
            }
        }
    }

    /// Records dropped so far because the channel was full.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Cycle records whose rows have reached the files so far.
    pub fn written(&self) -> u64 {
        self.shared.written.load(Ordering::Acquire)
    }

    /// Stops the writer, writes summary.json, draws the plots and the report.
    pub fn finish(mut self, inputs: SummaryInputs) -> anyhow::Result<RunData> {
        if let Some(p) = self.progress.take() {
            p.finish();
        }
        let out = self.stop_writer()?;
        crate::rt::set_run_phase(crate::rt::RunPhase::Finishing);
        let writer::WriterOutput {
            signals,
            timing,
            rows_written,
            stride,
            events,
            artifacts,
            metrics: streamed,
            errors,
        } = out;
        if let Some(e) = errors.first() {
            bail!("recording into {} failed: {e}", self.run_dir.display());
        }
        let dropped = self.dropped();
        let ref_path = inputs.reference_path.as_deref();
        let (metrics, signals, timing, stride) = if ref_path.is_none_or(|p| p.is_empty()) {
            // Measured by the writer as the rows went by (every row, in order).
            (streamed, signals, timing, stride)
        } else if stride == 1 {
            (Metrics::compute(&signals, ref_path), signals, timing, 1)
        } else {
            // Against a reference path, on every row: one streaming pass over signals.csv
            // (memory stays flat; the in-memory rows are decimated).
            let mut acc = MetricsAcc::new(ref_path);
            rows::for_each_signal_row(&self.run_dir.join("signals.csv"), |r| acc.push(&r))?;
            (acc.finish(), signals, timing, stride)
        };
        let analysis::Summary {
            criteria,
            result,
            abort_reason,
            json: summary,
        } = analysis::summarise(
            &self.meta,
            &inputs,
            &metrics,
            &self.criteria,
            analysis::RecorderCounts {
                recorded_cycles: rows_written,
                dropped_records: dropped,
                in_memory_stride: stride,
            },
        );
        // The summary, the reference path and the end of the MCAP file are small writes
        // that mostly wait for the file system (tens of ms on the project's VM when the run
        // directory is rewritten); they go on beside the figures, which are CPU work.
        let summary_path = self.run_dir.join("summary.json");
        let run_dir = self.run_dir.clone();
        let draw = self.options.plots || self.options.report;
        let workers = self.workers.take();
        let fault_free = self.fault_free.take();
        let overlaid = draw && fault_free.is_some();
        if let Some(h) = self.cleanup.take() {
            let _ = h.join();
        }
        let (io, plotted, signals) = std::thread::scope(|s| {
            let io = s.spawn(|| -> anyhow::Result<Vec<String>> {
                analysis::summary::write(&summary_path, &summary)?;
                let mut warnings = Vec::new();
                if let Some(p) = inputs.reference_path.as_deref().filter(|p| !p.is_empty()) {
                    if let Err(e) = report::plot_command::write_reference_path(&run_dir, p) {
                        warnings.push(format!("{e:#}"));
                    }
                }
                for a in artifacts {
                    if let Err(e) = a.finish(&summary) {
                        warnings.push(format!("{e:#}"));
                    }
                }
                Ok(warnings)
            });
            let ref_path = inputs.reference_path.as_deref();
            let plot_dir = run_dir.join("plots");
            let (plotted, signals) = match (draw, workers) {
                (true, Some(w)) => {
                    // Shared with the figure threads while they draw, then handed back.
                    let shared = std::sync::Arc::new(signals);
                    let r = w
                        .draw_run(&plot_dir, &shared, &timing, ref_path, fault_free)
                        .map(|d| (d.files, d.warnings, Some(d.base64)));
                    let signals =
                        std::sync::Arc::try_unwrap(shared).unwrap_or_else(|a| (*a).clone());
                    (Some(r), signals)
                }
                (true, None) => {
                    let r = report::plots::draw_run_with(
                        &plot_dir,
                        &signals,
                        &timing,
                        ref_path,
                        fault_free.as_deref(),
                    )
                    .map(|(f, w)| (f, w, None));
                    (Some(r), signals)
                }
                (false, _) => (None, signals),
            };
            let io = io
                .join()
                .unwrap_or_else(|_| Err(anyhow::anyhow!("the summary writer panicked")));
            (io, plotted, signals)
        });
        let mut warnings = io?;
        let mut plot_files = Vec::new();
        let mut plots_base64 = None;
        match plotted {
            Some(Ok((files, w, b))) => {
                plot_files = files;
                plots_base64 = b;
                warnings.extend(w);
            }
            Some(Err(e)) => warnings.push(format!("plots: {e:#}")),
            None => {}
        }
        if self.options.report {
            let files = report::html::files_on_disk(&self.run_dir, self.options.plots);
            let page = report::html::ReportInput {
                meta: &self.meta,
                summary: &summary,
                criteria: &criteria,
                events: &events,
                plots: &plot_files,
                plots_base64: plots_base64.as_deref(),
                warnings: &warnings,
                files: &files,
                fault_free_overlay: overlaid && !plot_files.is_empty(),
            };
            if let Err(e) = report::html::write(&self.run_dir.join("report.html"), &page) {
                warnings.push(format!("report.html: {e:#}"));
            }
        }
        if !self.options.plots && !plot_files.is_empty() {
            // Drawn only for the report: keep the run directory as the options asked.
            let _ = std::fs::remove_dir_all(self.run_dir.join("plots"));
        }
        for w in &warnings {
            eprintln!("warning: {w}");
        }
        Ok(RunData {
            run_dir: self.run_dir.clone(),
            signals,
            timing,
            metrics,
            criteria,
            result,
            abort_reason,
            summary,
            dropped_records: dropped,
            warnings,
            events,
            signal_stride: stride,
        })
    }

    fn stop_writer(&mut self) -> anyhow::Result<writer::WriterOutput> {
        self.send_batch(true);
        if let Some(tx) = self.tx.take() {
            for ev in self.pending_events.drain(..) {
                let _ = tx.send(Msg::Event(ev));
            }
        }
        match self.writer.take() {
            Some(h) => h
                .join()
                .map_err(|_| anyhow::anyhow!("the recorder thread panicked")),
            None => bail!("recorder already finished"),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Some(p) = self.progress.take() {
            p.finish();
        }
        if self.writer.is_some() {
            // Not finished (engine error or panic): keep what was recorded.
            let _ = self.stop_writer();
        }
        self.workers = None;
        if let Some(h) = self.cleanup.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests;
