//! The run engine: one cycle data flow, three ways of executing it.
//!
//! - [`Mode::Inprocess`]: the participant nodes are called directly, in one thread.
//! - [`Mode::Lockstep`]: one OS process per participant, cycle k+1 released as soon as cycle k
//!   is complete (as fast as possible, deterministic).
//! - [`Mode::Realtime`]: the same processes, each cycle released at `t0 + k * T` on an
//!   absolute-deadline clock, every participant's output checked against the deadline.
//!
//! All three go through the nodes of [`crate::participant`], so a realtime run without misses,
//! a lockstep run and an in-process run record the same bits. [`run`] is reentrant (no global
//! state: campaigns call it from many threads at once).

mod inprocess;
pub mod launch;
mod multi;
mod redundant;
mod sink;
#[cfg(test)]
mod tests;

use crate::record::CycleRecord;
use crate::recorder::{RecorderOptions, RunData};
use crate::scenario::{Mode, Scenario};
use crate::timing::TimingReport;
use bus_types::services::RunPrefix;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

pub use crate::abort::{Abort, AbortCause, RunResult};
pub use launch::{Launcher, ProcessLauncher, Running};

/// Most ticks a lockstep run keeps on the bus at once; bounded by the subscribers' ring
/// ([`transport::RING`]), which must hold one timing record per participant and cycle in flight
/// (a run of more than four participants gets a smaller window, see
/// `participant::shell::lockstep_window`).
pub use crate::scenario::MAX_LOCKSTEP_WINDOW;
const _: () = assert!(4 * MAX_LOCKSTEP_WINDOW as usize <= transport::RING);

/// Marks an error as the user's input or environment (exit status 2): the run directory
/// cannot be written, or the scenario cannot run in the requested mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputError;

impl std::fmt::Display for InputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("bad input")
    }
}

/// True if `e` is (or wraps) an [`InputError`].
pub fn is_input_error(e: &anyhow::Error) -> bool {
    e.downcast_ref::<InputError>().is_some()
}

/// How to run a scenario.
#[derive(Clone, Default)]
pub struct RunOptions {
    /// Mode; None = the scenario's default.
    pub mode: Option<Mode>,
    /// Run directory to write; None = write nothing (the outcome still has the timing and,
    /// with `keep_records`, every cycle).
    pub run_dir: Option<PathBuf>,
    /// Recorder options; None = [`RecorderOptions::for_mode`].
    pub recorder: Option<RecorderOptions>,
    /// iceoryx2 prefix; None = a fresh one for this run.
    pub prefix: Option<RunPrefix>,
    /// Set to stop the run early (Ctrl-C); the run ends as aborted.
    pub stop: Option<Arc<AtomicBool>>,
    /// Executable that has the `plant`/`ecu`/`driver` subcommands; None = this executable.
    pub participant_exe: Option<PathBuf>,
    /// Keep every [`CycleRecord`] in [`RunOutcome::records`].
    pub keep_records: bool,
    /// Keep every cycle's signal row in [`RunOutcome::signals`] (a fraction of a record's
    /// size: what a campaign keeps of its reference runs).
    pub keep_signals: bool,
    /// The fault-free run to measure each fault's effect against (a campaign's reference of
    /// the same overrides and seed); None = the scenario's `compare_fault_free` decides.
    pub reference: Option<Arc<[crate::rows::SignalRow]>>,
    /// No progress or warning lines on stderr.
    pub quiet: bool,
    /// `sbw run --live`: decimated cycles and fault events go to this feed too (summary.json
    /// `live`).
    pub live: Option<Arc<crate::live::LiveFeed>>,
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The mode it ran in.
    pub mode: Mode,
    /// Ok or aborted (by the engine; a failed criterion is in `data`).
    pub result: RunResult,
    /// Why it was aborted: names the participant and the cycle where that applies.
    pub abort_reason: Option<String>,
    /// The same as data.
    pub abort: Option<Abort>,
    /// Cycles completed.
    pub cycles: u64,
    /// Timing statistics (the summary's `timing` object).
    pub timing: TimingReport,
    /// `valid` / `indicative` plus the scheduling obtained (realtime only).
    pub timing_label: Option<String>,
    /// Deadline misses over all participants.
    pub deadline_misses: u64,
    /// Cycles in which at least one participant missed its deadline.
    pub late_cycles: u64,
    /// Cycles in which some participant used an older input than the data flow prescribes.
    pub input_missing: u64,
    /// Every cycle, when `keep_records` was set.
    pub records: Vec<CycleRecord>,
    /// Every cycle's signal row, when `keep_signals` was set.
    pub signals: Vec<crate::rows::SignalRow>,
    /// The reaction analysis of every fault of the scenario (summary.json's `faults`).
    pub faults: Vec<crate::faults::FaultReport>,
    /// The recorder's result (run directory written), when a run directory was given.
    pub data: Option<RunData>,
    /// Wall-clock time of the cycle loop \[s\].
    pub wall_s: f64,
    /// One-line problems that did not stop the run (no SCHED_FIFO, ...).
    pub warnings: Vec<String>,
    /// How each participant process ended, in record order (empty in process).
    pub exits: Vec<ParticipantExit>,
}

/// How a participant process ended at the end of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParticipantExit {
    /// It exited by itself on the Stop tick (within the one-second grace).
    OnStop,
    /// It needed SIGTERM.
    Terminated,
    /// It answered neither and was killed.
    Killed,
    /// Not a process of this supervisor (attached by the user).
    NotWatched,
}

impl RunOutcome {
    /// True if the run completed and every criterion passed.
    pub fn passed(&self) -> bool {
        self.result == RunResult::Ok && self.data.as_ref().is_none_or(|d| d.passed())
    }
}

/// True once the run's stop flag (Ctrl-C, a test) is set.
fn stop_requested(opts: &RunOptions) -> bool {
    opts.stop
        .as_ref()
        .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
}

/// Runs `scenario` with the real plant, ECU and driver.
pub fn run(scenario: &Scenario, opts: &RunOptions) -> anyhow::Result<RunOutcome> {
    let mode = opts.mode.unwrap_or(scenario.timing.mode);
    match mode {
        Mode::Inprocess => {
            if let Some(p) = scenario
                .topology
                .participants()
                .iter()
                .find(|p| p.is_foreign())
            {
                return Err(anyhow::anyhow!(
                    "{}: participants.{}: is a program of its own (`command` or `attach`); in-process runs only sbw's built-in step code: run with --mode lockstep or realtime",
                    scenario.path.display(),
                    p.name
                )
                .context(InputError));
            }
            if scenario.is_redundant() {
                return redundant::run(scenario, opts);
            }
            if scenario.fault_schedule().needs_processes() {
                return Err(anyhow::anyhow!(
                    "{}: faults: process faults (freeze, crash, driver loss) need separate processes; run with --mode lockstep or realtime",
                    scenario.path.display()
                )
                .context(InputError));
            }
            inprocess::run_with(
                scenario,
                opts,
                scenario.plant()?,
                scenario.ecu()?,
                scenario.driver()?,
            )
        }
        Mode::Lockstep | Mode::Realtime => {
            let exe = match &opts.participant_exe {
                Some(p) => p.clone(),
                None => std::env::current_exe()?,
            };
            let mut launcher = ProcessLauncher::new(exe);
            multi::run_with(scenario, opts, mode, &mut launcher)
        }
    }
}

/// Runs `scenario` in process with the given models (tests and benches of the runtime).
#[doc(hidden)]
pub fn run_inprocess_with<P, E, D>(
    scenario: &Scenario,
    opts: &RunOptions,
    plant: P,
    ecu: E,
    driver: D,
) -> anyhow::Result<RunOutcome>
where
    P: crate::participant::PlantModel,
    E: crate::participant::EcuModel + Clone,
    D: crate::participant::DriverModel,
{
    inprocess::run_with(scenario, opts, plant, ecu, driver)
}

/// Runs `scenario` over iceoryx2 with participants started by `launcher` (tests of the runtime
/// use threads with simple models).
#[doc(hidden)]
pub fn run_multi_with(
    scenario: &Scenario,
    opts: &RunOptions,
    mode: Mode,
    launcher: &mut dyn Launcher,
) -> anyhow::Result<RunOutcome> {
    multi::run_with(scenario, opts, mode, launcher)
}

/// The signals of `sc` without its faults, run in process: the reference a fault run is
/// compared with (`compare_fault_free`), made before the run starts.
pub fn fault_free_reference(
    sc: &Scenario,
) -> anyhow::Result<std::sync::Arc<[crate::rows::SignalRow]>> {
    let mut clean = sc.clone();
    clean.faults.clear();
    // The signal rows only (a fraction of a cycle record's size): all the comparison reads.
    let opts = RunOptions {
        mode: Some(Mode::Inprocess),
        keep_signals: true,
        quiet: true,
        ..Default::default()
    };
    let o = run(&clean, &opts)?;
    Ok(o.signals.into())
}

/// Longest run whose figures get the fault-free overlay by default (the scenario not asking
/// for `compare_fault_free`): 2^17 cycles, 131 s at 1 kHz. The fault-free run holds every
/// signal row (336 bytes a cycle, 44 MB here) and costs an in-process run of the scenario.
pub const FAULT_FREE_OVERLAY_MAX_CYCLES: u64 = 1 << 17;

/// A fresh run prefix for this process.
pub fn fresh_prefix() -> RunPrefix {
    use std::sync::atomic::{AtomicU32, Ordering};
    // A per-process counter keeps concurrent runs of one process apart (campaigns, tests).
    static N: AtomicU32 = AtomicU32::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    RunPrefix::new(&format!(
        "sbw{}_{}_{:x}_",
        std::process::id(),
        n,
        (nanos & 0xffff_ffff) as u32
    ))
    .unwrap_or_else(|_| RunPrefix::for_run(std::process::id(), nanos))
}

/// Removes files this run's prefix left in /dev/shm and /tmp/iceoryx2 (after a participant
/// was killed, iceoryx2 cannot remove its own resources).
pub fn remove_run_files(prefix: &RunPrefix) -> usize {
    transport::remove_prefix_files(prefix)
}

/// Removes what earlier runs of `sbw` left behind when their supervisor was killed (SIGKILL
/// leaves no chance to clean up): files of prefixes `sbw<pid>_...` whose process is gone.
pub fn remove_stale_run_files() -> usize {
    transport::remove_files_matching(|name| {
        let Some(rest) = name.strip_prefix("sbw") else {
            return false;
        };
        let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
        if digits.is_empty() || !rest[digits.len()..].starts_with('_') {
            return false;
        }
        match digits.parse::<i32>() {
            Ok(pid) => pid != std::process::id() as i32 && !crate::rt::process_alive(pid),
            Err(_) => false,
        }
    })
}
