//! The `sbw` command line: `run`, `check`, `list`, `plot`, `doctor`, and the participant
//! shells `plant`, `ecu`, `driver` (hidden: the supervisor starts them, a user may too).
//!
//! Exit status: 0 the run completed, 1 it was aborted (or a criterion failed), 2 bad usage or
//! bad input. Failures print one sentence naming file, key and reason, never a backtrace.

use crate::bundled;
use crate::engine::{self, RunOptions};
use crate::participant::roles;
use crate::participant::shell::{ShellExit, ShellOptions};
use crate::scenario::{Mode, Overrides, Scenario};
use crate::topology::Role;
use bus_types::services::RunPrefix;
use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Exit status: bad usage or input.
pub const EXIT_USAGE: i32 = 2;
/// Most parallel runs of `sbw campaign --jobs` (far above any machine's CPU count).
const MAX_JOBS: usize = 1024;
/// Longest `sbw doctor --seconds` probe \[s\]: an hour.
const MAX_DOCTOR_S: f64 = 3600.0;
/// Exit status: run aborted.
pub const EXIT_ABORTED: i32 = 1;

#[derive(Parser, Debug)]
#[command(
    name = "sbw",
    version = env!("SBW_VERSION_LINE"),
    about = "Steer-by-wire co-simulation: plant, ECU and driver as real-time processes over iceoryx2"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Run a scenario and write its run directory.
    Run(RunArgs),
    /// Validate a scenario: prints every problem with its key and reason.
    Check {
        /// Scenario file, or the name of a bundled scenario (`sbw list`).
        scenario: PathBuf,
        /// Override a key (dotted path), e.g. --set vehicle.speed_kmh=60.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// The bundled scenarios and campaigns: where they are, one line each.
    List,
    /// Run a campaign (a sweep or Monte-Carlo batch of in-process runs), one shard of it, or
    /// merge shards (`sbw campaign merge DIR... --out DIR`).
    Campaign(CampaignArgs),
    /// Print a tyre characteristic (PAC2002 model of a parameter set) as CSV.
    TyreCurve(TyreArgs),
    /// Redraw the plots of a finished run, or compare several (overlays and metrics.csv in a
    /// directory of their own).
    Plot {
        /// Run directories.
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Several runs: the new or empty directory of the comparison (default: a new
        /// `compare-A-vs-B` beside the first run). One run: where to redraw (default its plots/).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
    /// Check this machine's real-time fitness and probe its timer latency.
    Doctor {
        /// Seconds of 1 kHz timer-latency probing (0 = checks only).
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// SCHED_FIFO priority to try.
        #[arg(long, default_value_t = 80)]
        priority: u8,
        /// Seconds of a realtime self-run of the bundled lane change after the probe (0 =
        /// none): the host's latency before and during the run, and each participant's.
        #[arg(long, default_value_t = 3.0)]
        self_run: f64,
    },
    /// Drive an ECU alone with a run's recorded inputs and compare its commands with the
    /// recorded ones (exit 1 on divergence).
    Replay(crate::replay::ReplayArgs),
    /// Participants: check that one keeps the bus contract (docs/participants.md).
    #[command(subcommand)]
    Participant(ParticipantCmd),
    /// The plant as an FMU for other tools (docs/fmu.md).
    #[command(subcommand)]
    Fmu(FmuCmd),
    /// Participant shell: the plant (started by `sbw run`).
    #[command(hide = true)]
    Plant(ShellArgs),
    /// Participant shell: the ECU.
    #[command(hide = true)]
    Ecu(ShellArgs),
    /// Participant shell: the driver.
    #[command(hide = true)]
    Driver(ShellArgs),
}

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct CampaignArgs {
    #[command(subcommand)]
    cmd: Option<CampaignCmd>,
    /// Campaign file, or the name of a bundled campaign (`sbw list`).
    #[arg(required = true)]
    campaign: Option<PathBuf>,
    /// Print the variants (of the shard) with their stable ids and the count; run nothing.
    #[arg(long)]
    list: bool,
    /// Run only the K-th of N deterministic slices, balanced by simulated time (e.g. 2/3).
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Finish the interrupted campaign in --out DIR: run only the variants without a row.
    #[arg(long)]
    resume: bool,
    /// Parallel runs (default: one per CPU).
    #[arg(long)]
    jobs: Option<usize>,
    /// Output directory (default runs/<campaign>-<UTC time>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Run only the variant with this stable id (`--list` shows them), with its reference.
    #[arg(long, value_name = "VARIANT_ID")]
    only: Option<String>,
    /// Keep the run directories of the variants under DIR/runs/: `all` (the default of a bare
    /// --keep-runs) or `failed`.
    #[arg(long, value_enum, value_name = "WHICH", num_args = 0..=1, default_missing_value = "all")]
    keep_runs: Option<crate::campaign::KeepRuns>,
}

#[derive(Subcommand, Debug)]
enum CampaignCmd {
    /// Combine shard directories into the table and report of the whole campaign.
    Merge {
        /// Shard directories.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output directory.
        #[arg(long, value_name = "DIR", required = true)]
        out: PathBuf,
    },
}

#[derive(Subcommand, Debug)]
enum ParticipantCmd {
    /// Run a short lockstep run and check one participant against the contract: ready record,
    /// stamps, sequence numbers, checksums, timing records, exit on the Stop tick.
    Check {
        /// Scenario that names the participant (its `[participants.<name>]` table).
        scenario: PathBuf,
        /// The participant to check.
        #[arg(long)]
        name: String,
        /// Cycles to run (2..=100000).
        #[arg(long, default_value_t = 500)]
        cycles: u64,
    },
}

#[derive(Subcommand, Debug)]
enum FmuCmd {
    /// Write the plant as an FMI 2.0 co-simulation FMU (1 ms fixed step).
    Export {
        /// Parameter set: "unladen", "laden" or a parameter TOML file.
        #[arg(long, default_value = "unladen")]
        params: String,
        /// Default of the FMU parameter speed_kmh (initial speed) [km/h].
        #[arg(long, default_value_t = 100.0)]
        speed_kmh: f64,
        /// Default of the FMU parameter mu (road friction) [-].
        #[arg(long, default_value_t = 0.9)]
        mu: f64,
        /// The .fmu file to write.
        #[arg(long, value_name = "FILE.fmu")]
        out: PathBuf,
    },
}

#[derive(Args, Debug)]
struct RunArgs {
    /// Scenario file, or the name of a bundled scenario (`sbw list`).
    scenario: PathBuf,
    /// Run mode (default: the scenario's `timing.mode`).
    #[arg(long, value_enum)]
    mode: Option<Mode>,
    /// Run directory (default runs/<scenario>-<UTC time>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Simulated duration [s].
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Seed.
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// Override a key (dotted path), e.g. --set vehicle.speed_kmh=60.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// No progress line.
    #[arg(long, short)]
    quiet: bool,
    /// Skip plots and the HTML report (CSV, MCAP and summary are still written).
    #[arg(long)]
    no_plots: bool,
    /// What the run records per cycle: `all` (signals.csv, timing.csv, recording.mcap),
    /// `signals` (the CSV files, no MCAP) or `none` (summary.json, plots and report only).
    #[arg(long, value_enum, default_value = "all")]
    record: crate::recorder::Record,
    /// Stream the run to Foxglove (WebSocket) on ADDR while it runs; default 127.0.0.1:8765
    /// (loopback: any other address must be given). docs/interface.md, "Live view".
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = crate::live::DEFAULT_ADDR)]
    live: Option<String>,
    /// --live: samples per simulated second [Hz].
    #[arg(long, value_name = "HZ", default_value_t = crate::live::DEFAULT_RATE_HZ)]
    live_rate: f64,
    /// --live: hold the run's start until a client subscribes, at most S seconds.
    #[arg(long, value_name = "S")]
    live_wait: Option<f64>,
}

#[derive(Args, Debug)]
struct TyreArgs {
    /// Parameter set: "unladen", "laden" or a parameter TOML file.
    #[arg(long, default_value = "unladen")]
    params: String,
    /// Axle whose tyre to use.
    #[arg(long, value_parser = ["front", "rear"], default_value = "front")]
    axle: String,
    /// Sweep: lateral (slip angle, in degrees) or longitudinal (slip ratio).
    #[arg(long, value_parser = ["lateral", "longitudinal"], default_value = "lateral")]
    kind: String,
    /// Vertical load [N].
    #[arg(long, default_value_t = 4000.0)]
    fz_n: f64,
    /// Road friction coefficient [-].
    #[arg(long, default_value_t = 0.9)]
    mu: f64,
    /// Sweep from (deg for lateral, - for longitudinal).
    #[arg(long, allow_negative_numbers = true, default_value_t = -15.0)]
    min: f64,
    /// Sweep to.
    #[arg(long, allow_negative_numbers = true, default_value_t = 15.0)]
    max: f64,
    /// Number of points.
    #[arg(long, default_value_t = 61)]
    points: usize,
}

#[derive(Args, Debug)]
struct ShellArgs {
    /// Run prefix (as printed by the supervisor).
    #[arg(long)]
    prefix: String,
    /// Scenario file (the run's scenario as the supervisor wrote it for its participants).
    #[arg(long)]
    scenario: PathBuf,
    /// Participant name in the scenario (default: the role's built-in name).
    #[arg(long)]
    name: Option<String>,
    /// realtime or lockstep (default: the scenario's `timing.mode`).
    #[arg(long, value_enum)]
    mode: Option<Mode>,
    /// Supervisor pid to watch (0 = none).
    #[arg(long, default_value_t = 0)]
    parent: i32,
}

/// Parses the arguments and runs; returns the exit status.
pub fn main() -> i32 {
    // `sbw list | head` must end quietly, like other command-line tools, not panic on EPIPE.
    // SAFETY: restoring the default disposition of SIGPIPE has no preconditions.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                let _ = e.print();
                return if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                    EXIT_USAGE
                } else {
                    0
                };
            }
            let text = e.render().to_string();
            let first = text
                .lines()
                .next()
                .unwrap_or("bad usage")
                .trim_start_matches("error: ")
                .to_string();
            eprintln!("sbw: {first} (see `sbw --help`)");
            return EXIT_USAGE;
        }
    };
    match cli.cmd {
        Cmd::Run(a) => cmd_run(a),
        Cmd::Check { scenario, set } => cmd_check(&scenario, set),
        Cmd::List => cmd_list(),
        Cmd::Campaign(a) => cmd_campaign(a),
        Cmd::TyreCurve(a) => cmd_tyre_curve(&a),
        Cmd::Plot { runs, out } => match crate::report::plot_command(&runs, out.as_deref()) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("sbw plot: {e:#}");
                EXIT_USAGE
            }
        },
        Cmd::Doctor {
            seconds,
            priority,
            self_run,
        } => {
            for (flag, v) in [("--seconds", seconds), ("--self-run", self_run)] {
                if !(0.0..=MAX_DOCTOR_S).contains(&v) {
                    eprintln!("sbw doctor: {flag}: must be 0..={MAX_DOCTOR_S} seconds, got {v:?}");
                    return EXIT_USAGE;
                }
            }
            if !(1..=99).contains(&priority) {
                eprintln!(
                    "sbw doctor: --priority: SCHED_FIFO priority must be 1..=99, got {priority}"
                );
                return EXIT_USAGE;
            }
            let mut r = crate::doctor::diagnose(seconds, priority);
            if self_run > 0.0 {
                r.self_run = Some(doctor_self_run(self_run, priority));
            }
            print!("{}", r.render(seconds));
            0
        }
        Cmd::Participant(ParticipantCmd::Check {
            scenario,
            name,
            cycles,
        }) => cmd_participant_check(&scenario, &name, cycles),
        Cmd::Fmu(FmuCmd::Export {
            params,
            speed_kmh,
            mu,
            out,
        }) => {
            use crate::fmu_export::{export, library_dir, ExportOptions};
            let opts = ExportOptions {
                params,
                speed_kmh,
                mu,
                out,
            };
            match library_dir().and_then(|dir| export(&opts, &dir)) {
                Ok(line) => {
                    println!("{line}");
                    0
                }
                Err(e) => {
                    eprintln!("sbw fmu export: {e}");
                    EXIT_USAGE
                }
            }
        }
        Cmd::Replay(a) => crate::replay::command(&a),
        Cmd::Plant(a) => cmd_shell(Role::Plant, a),
        Cmd::Ecu(a) => cmd_shell(Role::Ecu, a),
        Cmd::Driver(a) => cmd_shell(Role::Driver, a),
    }
}

fn cmd_campaign(a: CampaignArgs) -> i32 {
    use crate::campaign::{self, CampaignOptions};
    if let Some(j) = a.jobs.filter(|j| !(1..=MAX_JOBS).contains(j)) {
        eprintln!("sbw campaign: --jobs: must be 1..={MAX_JOBS}, got {j}");
        return EXIT_USAGE;
    }
    let result = match (a.cmd, a.campaign) {
        (Some(CampaignCmd::Merge { dirs, out }), _) => campaign::merge_command(&dirs, &out),
        (None, Some(file)) => {
            let file = match bundled::resolve(&file, bundled::Kind::Campaign) {
                Ok(f) => f,
                Err(e) => {
                    eprintln!("sbw campaign: {e}");
                    return EXIT_USAGE;
                }
            };
            let shard = match a.shard.as_deref().map(str::parse::<campaign::Shard>) {
                None => None,
                Some(Ok(s)) => Some(s),
                Some(Err(e)) => {
                    eprintln!("sbw campaign: {e}");
                    return EXIT_USAGE;
                }
            };
            if a.list {
                campaign::list_command(&file, shard)
            } else {
                let opts = CampaignOptions {
                    jobs: a.jobs,
                    out: a.out,
                    shard,
                    resume: a.resume,
                    only: a.only,
                    keep_runs: a.keep_runs.unwrap_or_default(),
                    ..Default::default()
                };
                campaign::run_command(&file, &opts)
            }
        }
        (None, None) => Err(anyhow::anyhow!("name a campaign file")),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            // One line per problem (a campaign file's problems are all reported at once).
            let chain: Vec<String> = e
                .chain()
                .filter(|c| c.to_string() != engine::InputError.to_string())
                .map(|c| c.to_string())
                .collect();
            for line in chain.join(": ").lines() {
                eprintln!("sbw campaign: {line}");
            }
            EXIT_USAGE
        }
    }
}

/// `sbw doctor`'s self-run: the bundled lane change in realtime for `seconds` with its
/// processes, recording nothing: what the co-simulation does to this host's timing.
fn doctor_self_run(seconds: f64, priority: u8) -> Result<crate::doctor::SelfRun, String> {
    const LANE_CHANGE: &str = include_str!("../../scenarios/lane-change.toml");
    let mut sc = Scenario::from_text(
        LANE_CHANGE,
        Path::new("lane-change.toml"),
        &Overrides::default(),
    )
    .map_err(|e| e.to_string())?;
    sc.duration_s = seconds;
    sc.timing.priority = priority;
    let opts = RunOptions {
        mode: Some(Mode::Realtime),
        quiet: true,
        ..Default::default()
    };
    let out = engine::run(&sc, &opts).map_err(|e| format!("{e:#}"))?;
    Ok(crate::doctor::SelfRun {
        late_cycles: out.late_cycles,
        cycles: out.cycles,
        timing: out.timing,
    })
}

fn load(path: &Path, ov: &Overrides) -> Result<Scenario, i32> {
    Scenario::load(path, ov).map_err(|e| {
        eprintln!("{e}");
        EXIT_USAGE
    })
}

/// The scenario file a user named: a path, or a bundled scenario's name from any directory.
fn resolve_scenario(arg: &Path) -> Result<PathBuf, i32> {
    bundled::resolve(arg, bundled::Kind::Scenario).map_err(|e| {
        eprintln!("{e}");
        EXIT_USAGE
    })
}

fn cmd_participant_check(path: &Path, name: &str, cycles: u64) -> i32 {
    if !(2..=100_000).contains(&cycles) {
        eprintln!("sbw participant check: --cycles: must be 2..=100000, got {cycles}");
        return EXIT_USAGE;
    }
    let path = &match resolve_scenario(path) {
        Ok(p) => p,
        Err(c) => return c,
    };
    let sc = match load(path, &Overrides::default()) {
        Ok(s) => s,
        Err(c) => return c,
    };
    let Some(p) = sc.topology.by_name(name) else {
        let names: Vec<&str> = sc
            .topology
            .participants()
            .iter()
            .map(|p| p.name.as_str())
            .collect();
        eprintln!(
            "{}: participants.{name}: no such participant (this scenario has {})",
            path.display(),
            names.join(", ")
        );
        return EXIT_USAGE;
    };
    println!(
        "checking participant {} (role {}, code {}) of {} in lockstep",
        p.name,
        p.role.name(),
        p.code,
        path.display()
    );
    match crate::conformance::check(&sc, name, cycles) {
        Ok(r) => {
            print!("{}", r.render());
            if r.conforms() {
                0
            } else {
                EXIT_ABORTED
            }
        }
        Err(e) => {
            eprintln!("sbw participant check: {}", one_line(&e));
            if engine::is_input_error(&e) {
                EXIT_USAGE
            } else {
                EXIT_ABORTED
            }
        }
    }
}

fn cmd_check(path: &Path, set: Vec<String>) -> i32 {
    let path = &match resolve_scenario(path) {
        Ok(p) => p,
        Err(c) => return c,
    };
    match load(
        path,
        &Overrides {
            set,
            ..Default::default()
        },
    ) {
        Ok(sc) => {
            println!(
                "{}: ok ({}: {} s, {} cycles of {} us, default mode {}, {} faults)",
                path.display(),
                sc.name,
                sc.duration_s,
                sc.cycles(),
                sc.timing.period_us,
                sc.timing.mode,
                sc.faults.len()
            );
            0
        }
        Err(code) => code,
    }
}

fn cmd_run(a: RunArgs) -> i32 {
    let ov = Overrides {
        set: a.set,
        duration_s: a.duration,
        seed: a.seed,
    };
    let path = match resolve_scenario(&a.scenario) {
        Ok(p) => p,
        Err(c) => return c,
    };
    let sc = match load(&path, &ov) {
        Ok(s) => s,
        Err(c) => return c,
    };
    let mode = a.mode.unwrap_or(sc.timing.mode);
    // Before anything real-time: the server's thread must not inherit SCHED_FIFO.
    let live = match crate::live::start_for_run(a.live.as_deref(), a.live_rate, a.live_wait, &sc) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("sbw run: {e}");
            return EXIT_USAGE;
        }
    };
    if mode != Mode::Inprocess {
        engine::remove_stale_run_files();
    }
    let run_dir = a.out.unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("{}-{}", sc.name, crate::clock::utc_stamp()))
    });
    let mut recorder = crate::recorder::RecorderOptions::for_mode(mode);
    if a.no_plots {
        recorder.plots = false;
        recorder.report = false;
    }
    a.record.apply(&mut recorder);
    if let Err(e) = check_disk_for(&sc, mode, &run_dir, &recorder) {
        eprintln!("sbw run: {e}");
        return EXIT_USAGE;
    }
    let stop = Arc::new(AtomicBool::new(false));
    let fwd = forward_signals_to(Arc::clone(&stop));
    let opts = RunOptions {
        mode: Some(mode),
        recorder: Some(recorder),
        run_dir: Some(run_dir.clone()),
        stop: Some(Arc::clone(&stop)),
        quiet: a.quiet,
        live: live.as_ref().map(crate::live::LiveServer::feed),
        ..Default::default()
    };
    let out = engine::run(&sc, &opts);
    stop.store(true, Ordering::Relaxed);
    let _ = fwd.join();
    match out {
        Ok(o) => print_outcome(&sc, mode, &o, &run_dir),
        Err(e) => {
            eprintln!("sbw run: {}", one_line(&e));
            if engine::is_input_error(&e) {
                EXIT_USAGE
            } else {
                EXIT_ABORTED
            }
        }
    }
}

/// A long run is refused before it starts when its files cannot fit; a short one that fills the
/// disk stops with exit 2 naming the file, its rows whole.
fn check_disk_for(
    sc: &Scenario,
    mode: Mode,
    run_dir: &Path,
    recorder: &crate::recorder::RecorderOptions,
) -> anyhow::Result<()> {
    let long = sc.duration_s > crate::recorder::LONG_RUN_S;
    if !long {
        return Ok(());
    }
    let cycles = (sc.duration_s * 1e6 / sc.timing.period_us as f64).ceil() as u64 + 1;
    let compressed = mode == Mode::Realtime || long;
    crate::recorder::disk::check_space(run_dir, cycles, sc.topology.len(), recorder, compressed)
        .map_err(anyhow::Error::from)
}

/// Forwards the process-wide signal flag (Ctrl-C) into a run's stop flag until the run sets it.
fn forward_signals_to(stop: Arc<AtomicBool>) -> std::thread::JoinHandle<()> {
    let flag = crate::rt::termination_flag();
    std::thread::spawn(move || {
        while !stop.load(Ordering::Relaxed) {
            if flag.load(Ordering::Relaxed) {
                stop.store(true, Ordering::Relaxed);
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    })
}

/// The one-line result of a finished run (and why it stopped or failed); its exit status.
fn print_outcome(sc: &Scenario, mode: Mode, o: &engine::RunOutcome, run_dir: &Path) -> i32 {
    let sim_s = o.cycles as f64 * sc.timing.period_us as f64 * 1e-6;
    let speed = if o.wall_s > 0.0 {
        sim_s / o.wall_s
    } else {
        0.0
    };
    // One count a reader can check against timing.csv: cycles in which anyone missed, then who
    // missed how often.
    let misses = if mode == Mode::Realtime && o.late_cycles > 0 {
        let who: Vec<String> = o
            .timing
            .participants
            .iter()
            .filter(|(_, t)| t.deadline_misses > 0)
            .map(|(n, t)| format!("{n} {}", t.deadline_misses))
            .collect();
        format!(
            ", {} late cycles (deadline misses: {}; from the first one the signals may differ from lockstep)",
            o.late_cycles,
            who.join(", ")
        )
    } else if mode == Mode::Realtime {
        ", no late cycle".to_string()
    } else {
        String::new()
    };
    // The run's word: stopped early, completed with a failed criterion, or ok.
    let verdict = match (&o.abort_reason, &o.data) {
        (Some(_), _) => "aborted",
        (None, Some(d)) => d.result.name(),
        (None, None) => "ok",
    };
    println!(
        "{}: {verdict} in {mode} mode, {} cycles, {sim_s:.3} s simulated in {:.3} s ({speed:.0}x real time){misses}",
        sc.name, o.cycles, o.wall_s
    );
    if let Some(r) = &o.abort_reason {
        eprintln!("aborted: {r}");
    } else if let Some(d) = &o.data {
        if let Some(r) = &d.abort_reason {
            eprintln!("failed: {r}");
        }
    }
    println!("run directory: {}", run_dir.display());
    if o.passed() {
        0
    } else {
        EXIT_ABORTED
    }
}

/// The error chain on one line, without the [`engine::InputError`] marker.
fn one_line(e: &anyhow::Error) -> String {
    e.chain()
        .filter(|c| c.to_string() != engine::InputError.to_string())
        .map(|c| c.to_string().replace('\n', "; "))
        .collect::<Vec<_>>()
        .join(": ")
}

/// The first line a bundled file says about itself: its `description`, else its first comment.
fn first_line(text: &str) -> String {
    let description = toml::from_str::<toml::Table>(text).ok().and_then(|t| {
        t.get("description")
            .and_then(|d| d.as_str().map(str::to_string))
    });
    description.unwrap_or_else(|| {
        text.lines()
            .map(str::trim)
            .find(|l| l.starts_with('#'))
            .map(|l| l.trim_start_matches('#').trim().to_string())
            .unwrap_or_default()
    })
}

fn cmd_list() -> i32 {
    let mut any = false;
    for (kind, title, run) in [
        (bundled::Kind::Scenario, "Scenarios", "sbw run NAME"),
        (bundled::Kind::Campaign, "Campaigns", "sbw campaign NAME"),
    ] {
        let Some(dir) = bundled::dir(kind) else {
            continue;
        };
        if any {
            println!();
        }
        any = true;
        println!("{title} in {} (`{run}` from any directory):", dir.display());
        for f in bundled::files(kind) {
            let text = std::fs::read_to_string(&f).unwrap_or_default();
            let name = f
                .file_stem()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            println!("  {name:<32} {}", first_line(&text));
        }
    }
    if !any {
        eprintln!("sbw list: no scenarios directory found next to this binary's workspace");
        return EXIT_USAGE;
    }
    0
}

/// Most points of one tyre-curve sweep (the output is one CSV line each; a sweep is for a plot).
const TYRE_CURVE_MAX_POINTS: usize = 100_000;

/// The one sentence that says which `sbw tyre-curve` option is out of its range, if one is.
fn tyre_curve_bounds(a: &TyreArgs) -> Result<(), String> {
    let within = |v: f64, lo: f64, hi: f64| v.is_finite() && v > lo && v <= hi;
    if !(2..=TYRE_CURVE_MAX_POINTS).contains(&a.points) {
        return Err(format!(
            "--points: must be 2..={TYRE_CURVE_MAX_POINTS}, got {}",
            a.points
        ));
    }
    if !within(a.fz_n, 0.0, 1e6) {
        return Err(format!(
            "--fz-n: must be > 0 and <= 1e6 N, got {:?}",
            a.fz_n
        ));
    }
    if !within(a.mu, 0.0, 10.0) {
        return Err(format!("--mu: must be > 0 and <= 10, got {:?}", a.mu));
    }
    for (key, v) in [("--min", a.min), ("--max", a.max)] {
        if !(v.is_finite() && v.abs() <= 1e3) {
            return Err(format!(
                "{key}: must be a finite number within +-1000, got {v:?}"
            ));
        }
    }
    if a.max <= a.min {
        return Err(format!(
            "--max: must be greater than --min ({} <= {})",
            a.max, a.min
        ));
    }
    Ok(())
}

fn cmd_tyre_curve(a: &TyreArgs) -> i32 {
    use plant::tyre::{Axle, Side, SlipKind, Tyre};
    let params = match plant::params::Params::load(&a.params) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("sbw tyre-curve: --params: {e}");
            return EXIT_USAGE;
        }
    };
    if let Err(problem) = tyre_curve_bounds(a) {
        eprintln!("sbw tyre-curve: {problem}");
        return EXIT_USAGE;
    }
    let axle = if a.axle == "rear" {
        Axle::Rear
    } else {
        Axle::Front
    };
    let tyre = Tyre::of_vehicle(&params, axle, Side::Left, a.mu);
    let (kind, scale, unit) = if a.kind == "longitudinal" {
        (SlipKind::Longitudinal, 1.0, "kappa")
    } else {
        (SlipKind::Lateral, std::f64::consts::PI / 180.0, "alpha_deg")
    };
    println!("{unit},fx_n,fy_n,mz_nm");
    use crate::report::numbers::round_sig;
    let loaded = tyre.at_load(a.fz_n, 0.0);
    let n = a.points;
    for i in 0..n {
        // The point in the user's unit, rounded to the decimal meant (-15 + i * 0.5, not
        // -14.999999999999998), and the curve at exactly that point.
        let x = round_sig(a.min + (a.max - a.min) * i as f64 / (n - 1) as f64, 12);
        let slip = x * scale;
        let (kappa, alpha) = match kind {
            SlipKind::Longitudinal => (slip, 0.0),
            SlipKind::Lateral => (0.0, slip),
        };
        let (fx_n, fy_n) = loaded.fx_fy(kappa, alpha);
        let mz_nm = loaded.mz(alpha, fy_n);
        // Forces to 6 significant digits: a characteristic read or plotted by people.
        println!(
            "{x},{},{},{}",
            round_sig(fx_n, 6),
            round_sig(fy_n, 6),
            round_sig(mz_nm, 6)
        );
    }
    0
}

fn cmd_shell(role: Role, a: ShellArgs) -> i32 {
    if a.parent < 0 {
        eprintln!(
            "sbw {}: --parent: a process id is >= 0 (0 = none), got {}",
            role.name(),
            a.parent
        );
        return EXIT_USAGE;
    }
    if a.parent > 0 {
        crate::rt::die_with_parent(a.parent);
    }
    let stop = crate::rt::participant_termination_flag();
    let prefix = match RunPrefix::new(&a.prefix) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("sbw {}: --prefix: {e}", role.name());
            return EXIT_USAGE;
        }
    };
    let sc = match load(&a.scenario, &Overrides::default()) {
        Ok(s) => s,
        Err(c) => return c,
    };
    let name = a.name.unwrap_or_else(|| role.name().to_string());
    let Some(p) = sc.topology.by_name(&name).filter(|p| p.role == role) else {
        eprintln!(
            "sbw {}: {}: participants.{name}: no {} participant of that name in this scenario",
            role.name(),
            a.scenario.display(),
            role.name()
        );
        return EXIT_USAGE;
    };
    crate::rt::set_thread_name(&format!("sbw-{name}"));
    let mode = a.mode.unwrap_or(sc.timing.mode);
    let opts = ShellOptions::resolve(&sc, p, mode, prefix, a.parent);
    let r = match role {
        Role::Plant if sc.is_redundant() => match sc.plant() {
            Ok(m) => crate::participant::redundant_roles::run_redundant_plant(&opts, m, stop),
            Err(e) => Err(e.into()),
        },
        Role::Ecu if sc.is_redundant() => {
            let id = if name == "ecu_b" {
                ecu::redundancy::ChannelId::B
            } else {
                ecu::redundancy::ChannelId::A
            };
            match sc.ecu_channel(id) {
                Ok(m) => crate::participant::redundant_roles::run_channel(&opts, m, stop),
                Err(e) => Err(e.into()),
            }
        }
        Role::Plant => match sc.plant() {
            Ok(m) => roles::run_plant(&opts, m, stop),
            Err(e) => Err(e.into()),
        },
        Role::Ecu => match sc.ecu() {
            Ok(m) => roles::run_ecu(&opts, m, stop),
            Err(e) => Err(e.into()),
        },
        Role::Driver => match sc.driver() {
            Ok(m) => roles::run_driver(&opts, m, stop),
            Err(e) => Err(e.into()),
        },
        Role::Custom => Err(anyhow::anyhow!(
            "a custom participant has no built-in shell"
        )),
    };
    match r {
        Ok(ShellExit::Stopped | ShellExit::Terminated) => 0,
        Err(e) => {
            eprintln!("sbw {name}: {}", one_line(&e));
            EXIT_ABORTED
        }
    }
}
