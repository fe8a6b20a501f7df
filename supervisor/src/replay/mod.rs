//! `sbw replay RUN_DIR`: an ECU driven alone, open loop, with the inputs recorded in a run's
//! `recording.mcap`, its actuator commands compared cycle by cycle with the recorded ones.
//!
//! - [`read`]: the recording back into cycles (tick, sensor frame, truth, recorded command);
//! - [`builtin`]: sbw's own ECU stepped in this process, as its node was in the run;
//! - [`external`]: an ECU of another program (`--participant-command`) as a participant over
//!   iceoryx2, fed one cycle at a time;
//! - [`compare`]: first divergent cycle, per-field largest and rms difference, the verdict.
//!
//! The ECU is configured from the run's `scenario.toml` with `--set` applied on top. Exit
//! status: 0 within the tolerance (default: bit-identical), 1 beyond it (or the external ECU
//! failed), 2 bad input (one sentence). The redundant system (two ECU channels with their
//! cross-link) is refused: its channels depend on each other within the cycle.

pub mod builtin;
pub mod compare;
pub mod external;
pub mod read;

use crate::scenario::{Overrides, Scenario};
use compare::{Comparison, Tolerance};
use std::path::{Path, PathBuf};

/// Exit status: within tolerance.
const EXIT_SAME: i32 = 0;
/// Exit status: diverged, or the external ECU failed.
const EXIT_DIVERGED: i32 = 1;
/// Exit status: bad input.
const EXIT_USAGE: i32 = 2;
/// Largest `--tolerance` (the +-1e9 bound of every number a user gives).
const MAX_TOLERANCE: f64 = 1e9;

/// The command line of `sbw replay`.
#[derive(clap::Args, Debug, Clone)]
pub struct ReplayArgs {
    /// Run directory (with recording.mcap and scenario.toml).
    pub run_dir: PathBuf,
    /// The ECU to drive: `built-in` (sbw's own, in this process).
    #[arg(long, value_parser = ["built-in"], default_value = "built-in", conflicts_with = "participant_command")]
    pub ecu: String,
    /// An ECU of another program instead, started as a participant: one argument, words
    /// separated by spaces, placeholders as in a scenario's `command` ({prefix}, {name},
    /// {code}, {mode}, {scenario}, {scenario_dir}, {python}, {sbw}).
    #[arg(long, value_name = "CMD", allow_hyphen_values = true)]
    pub participant_command: Option<String>,
    /// Override a key of the run's scenario (dotted path), e.g.
    /// --set ecu.reference.aligning_torque_scale=0.006.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Largest absolute difference of a float field that still counts as equal (0 =
    /// bit-identical); integer fields must always be equal.
    #[arg(
        long,
        value_name = "ABS",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    pub tolerance: f64,
}

/// Why a replay could not be done.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The run directory does not exist.
    #[error("{0}: no such run directory")]
    NoRunDir(PathBuf),
    /// A file of the run directory is missing.
    #[error("{dir}: no {file} in this run directory ({why})")]
    Missing {
        /// The run directory.
        dir: PathBuf,
        /// The file's name.
        file: &'static str,
        /// What it is for.
        why: &'static str,
    },
    /// A file cannot be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The recording is not one this replay can read.
    #[error("{path}: cannot be replayed: {why}")]
    BadRecording {
        /// The recording.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// The scenario (with `--set`) does not load.
    #[error("{0}")]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// A scenario key that makes no ECU.
    #[error("{0}")]
    Key(String),
    /// The redundant system.
    #[error("{0}: the redundant system ([vehicle.redundancy], two ECU channels with a cross-link) cannot be replayed: each channel's command depends on the other's output within the cycle; replay a single-channel run")]
    Redundant(PathBuf),
    /// A bad option value.
    #[error("{0}")]
    Usage(String),
    /// The external ECU's command does not start (or makes a bad scenario).
    #[error("--participant-command: {0}")]
    Command(String),
    /// The external ECU failed during the replay.
    #[error("participant {name} {why}")]
    Participant {
        /// Its name.
        name: String,
        /// What happened.
        why: String,
    },
    /// The bus.
    #[error("iceoryx2: {0}")]
    Transport(#[from] transport::TransportError),
}

impl ReplayError {
    /// True for bad input (exit status 2); false for a failure of the external ECU (1).
    pub fn is_input(&self) -> bool {
        !matches!(
            self,
            ReplayError::Participant { .. } | ReplayError::Transport(_)
        )
    }
}

/// Which ECU a replay drives.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EcuChoice {
    /// sbw's own ECU, in process.
    BuiltIn,
    /// A participant started by this command line (placeholders not yet replaced).
    Command(Vec<String>),
}

/// What a replay is asked to do.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The ECU.
    pub ecu: EcuChoice,
    /// `--set` overrides on top of the run's scenario.
    pub set: Vec<String>,
    /// The comparison's tolerance.
    pub tolerance: Tolerance,
}

/// The result of a replay.
#[derive(Debug, Clone)]
pub struct ReplayOutcome {
    /// The comparison.
    pub comparison: Comparison,
    /// Simulated time replayed \[s\].
    pub simulated_s: f64,
    /// Wall time of the whole replay (reading, driving, comparing) \[s\].
    pub wall_s: f64,
    /// The participant replayed (the run's commanding ECU).
    pub participant: String,
}

impl ReplayOutcome {
    /// Simulated time over wall time.
    pub fn speed(&self) -> f64 {
        if self.wall_s > 0.0 {
            self.simulated_s / self.wall_s
        } else {
            0.0
        }
    }
}

/// Replays the ECU of the run in `run_dir`.
pub fn replay(run_dir: &Path, opts: &ReplayOptions) -> Result<ReplayOutcome, ReplayError> {
    let started = std::time::Instant::now();
    if !run_dir.is_dir() {
        return Err(ReplayError::NoRunDir(run_dir.to_path_buf()));
    }
    let missing = |file, why| ReplayError::Missing {
        dir: run_dir.to_path_buf(),
        file,
        why,
    };
    let mcap = run_dir.join("recording.mcap");
    if !mcap.is_file() {
        return Err(missing("recording.mcap", "the inputs to replay"));
    }
    let scenario_file = run_dir.join("scenario.toml");
    if !scenario_file.is_file() {
        return Err(missing("scenario.toml", "the ECU's configuration as run"));
    }
    let sc = Scenario::load(
        &scenario_file,
        &Overrides {
            set: opts.set.clone(),
            ..Default::default()
        },
    )?;
    if sc.is_redundant() {
        return Err(ReplayError::Redundant(run_dir.to_path_buf()));
    }
    let t = &sc.topology;
    let name = t
        .commanding()
        .map(|(i, _)| t.participants()[i].name.clone())
        .ok_or_else(|| ReplayError::Key("the run's plant applies no ECU's commands".into()))?;
    let mut ecu: Box<dyn ReplayedEcu> = match &opts.ecu {
        EcuChoice::BuiltIn => Box::new(builtin::BuiltIn(
            sc.ecu().map_err(|e| ReplayError::Key(e.to_string()))?,
        )),
        EcuChoice::Command(command) => {
            Box::new(external::ExternalEcu::start(&external::External {
                scenario: &sc,
                name: &name,
                command,
                sbw: std::env::current_exe().unwrap_or_else(|_| PathBuf::from("sbw")),
            })?)
        }
    };
    // One cycle at a time as the file is read: nothing of the recording is kept.
    let mut comparator = compare::Comparator::new(opts.tolerance);
    let recording = read::read(&mcap, |c| {
        let replayed = ecu.step(c)?;
        let tick = &c.tick.payload;
        comparator.push(tick.cycle, tick.time_s, &c.actuators.payload, &replayed);
        Ok(())
    })?;
    drop(ecu);
    let period_s = sc.timing.period_us as f64 * 1e-6;
    Ok(ReplayOutcome {
        comparison: comparator.finish(),
        simulated_s: recording.cycles as f64 * period_s,
        wall_s: started.elapsed().as_secs_f64(),
        participant: name,
    })
}

/// An ECU under replay: its command for one recorded cycle.
pub trait ReplayedEcu {
    /// Cycle `c`'s inputs in, its command out.
    fn step(&mut self, c: &read::RecordedCycle) -> Result<bus_types::ActuatorCommand, ReplayError>;
}

impl ReplayArgs {
    fn options(&self) -> Result<ReplayOptions, ReplayError> {
        if !(self.tolerance.is_finite() && (0.0..=MAX_TOLERANCE).contains(&self.tolerance)) {
            return Err(ReplayError::Usage(format!(
                "--tolerance: must be 0..={MAX_TOLERANCE:e} (an absolute difference), got {:?}",
                self.tolerance
            )));
        }
        let ecu = match &self.participant_command {
            None => EcuChoice::BuiltIn,
            Some(c) => {
                let words: Vec<String> = c.split_whitespace().map(str::to_string).collect();
                if words.is_empty() {
                    return Err(ReplayError::Usage(
                        "--participant-command: empty command".into(),
                    ));
                }
                EcuChoice::Command(words)
            }
        };
        Ok(ReplayOptions {
            ecu,
            set: self.set.clone(),
            tolerance: Tolerance {
                abs: self.tolerance,
            },
        })
    }
}

/// `sbw replay`: prints the comparison; returns the exit status.
pub fn command(a: &ReplayArgs) -> i32 {
    let result = a.options().and_then(|o| {
        let which = match &o.ecu {
            EcuChoice::BuiltIn => "the built-in ECU".to_string(),
            EcuChoice::Command(c) => format!("`{}`", c.join(" ")),
        };
        replay(&a.run_dir, &o).map(|out| (out, which))
    });
    match result {
        Ok((out, which)) => {
            println!(
                "replay of {} ({}) with {which}: {} cycles, {:.3} s simulated in {:.3} s ({:.0}x real time)",
                a.run_dir.display(),
                out.participant,
                out.comparison.cycles,
                out.simulated_s,
                out.wall_s,
                out.speed()
            );
            print!("{}", out.comparison.render());
            if out.comparison.within() {
                EXIT_SAME
            } else {
                EXIT_DIVERGED
            }
        }
        Err(e) => {
            eprintln!("sbw replay: {}", e.to_string().replace('\n', "; "));
            if e.is_input() {
                EXIT_USAGE
            } else {
                EXIT_DIVERGED
            }
        }
    }
}
