//! Scenario files: loading, `--set` overrides, validation with errors that name file, key
//! and reason.
//!
//! A scenario is one TOML file (`[timing]`, `[vehicle]`, `[ecu]`, `[driver]`, `[[faults]]`,
//! `[criteria]`). Overrides are applied to the parsed TOML tree before it is deserialised,
//! so `--set vehicle.speed_kmh=60` is checked exactly like the same key in the file. Every
//! section rejects unknown keys, so a typo is an error rather than a silently ignored line.
//! A file is checked whole: every problem is reported at once, at its line ([`problems`]).

mod locate;
mod problems;

use crate::faults::{FaultSchedule, FaultSpec};
pub use locate::line_of;
pub use problems::deserialise_all;
pub use problems::{Problem, Where};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::{Path, PathBuf};

pub use crate::mode::Mode;

fn d_period() -> u64 {
    1000
}
fn d_priority() -> u8 {
    80
}
fn d_true() -> bool {
    true
}
fn d_connect() -> f64 {
    10.0
}
fn d_cycle_timeout() -> f64 {
    2.0
}
fn d_hang_timeout() -> f64 {
    50.0
}
fn d_dma_latency() -> i64 {
    -1
}
fn d_pre() -> f64 {
    1.0
}
fn d_spin() -> u64 {
    200
}
fn d_window() -> u8 {
    4
}
fn d_ecu_offset() -> u8 {
    10
}
fn d_driver_offset() -> u8 {
    5
}

/// Longest `timing.connect_timeout_s` and `timing.cycle_timeout_s` \[s\]: a day, so that
/// `now + timeout` can neither overflow nor mean "never".
pub const MAX_TIMEOUT_S: f64 = 86_400.0;

/// Largest magnitude of any number in a scenario or campaign file. No key needs more in its
/// own unit (the largest defaults are 1e6); the bound keeps infinities, NaN and values such
/// as 1e300 out of every later product and conversion. Seeds are exempt (any u64 is a seed).
pub const MAX_NUMBER: f64 = 1e9;

/// Every number of a TOML tree outside [`MAX_NUMBER`] (and every NaN or infinity), named by
/// its dotted key (`faults[1].start_s`) under `prefix`. Keys called `seed` or `seeds` are
/// exempt.
pub fn out_of_range_numbers(table: &toml::Table, prefix: &str) -> Vec<KeyError> {
    fn walk(v: &toml::Value, key: &str, exempt: bool, out: &mut Vec<KeyError>) {
        match v {
            toml::Value::Float(f) if !f.is_finite() => out.push(KeyError::new(
                key,
                format!("must be a finite number, got {f}"),
            )),
            toml::Value::Float(f) if !exempt && f.abs() > MAX_NUMBER => out.push(KeyError::new(
                key,
                format!("must be within +-{MAX_NUMBER:e}, got {f:e}"),
            )),
            toml::Value::Integer(i) if !exempt && (*i as f64).abs() > MAX_NUMBER => out.push(
                KeyError::new(key, format!("must be within +-{MAX_NUMBER:e}, got {i}")),
            ),
            toml::Value::Array(a) => {
                for (i, e) in a.iter().enumerate() {
                    walk(e, &format!("{key}[{i}]"), exempt, out);
                }
            }
            toml::Value::Table(t) => {
                for (k, e) in t {
                    let exempt = exempt || k == "seed" || k == "seeds";
                    let key = if key.is_empty() {
                        k.clone()
                    } else {
                        format!("{key}.{k}")
                    };
                    walk(e, &key, exempt, out);
                }
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(&toml::Value::Table(table.clone()), prefix, false, &mut out);
    out
}

/// Largest `timing.lockstep_window`: ticks a lockstep run keeps on the bus at once.
pub const MAX_LOCKSTEP_WINDOW: u8 = 4;

/// Scenario section `[timing]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TimingConfig {
    /// Default run mode of this scenario (`--mode` overrides).
    #[serde(default)]
    pub mode: Mode,
    /// Cycle period \[us\]. Default 1000 (1 kHz).
    #[serde(default = "d_period")]
    pub period_us: u64,
    /// SCHED_FIFO priority of the real-time threads (clock, participants, host probe), 1..=99.
    #[serde(default = "d_priority")]
    pub priority: u8,
    /// Lock memory (mlockall) in real-time runs.
    #[serde(default = "d_true")]
    pub lock_memory: bool,
    /// CPUs to pin to in real-time and lockstep runs, in the order supervisor clock, plant,
    /// ECU, driver, host probe (shorter lists pin only the first ones; empty = no pinning).
    #[serde(default)]
    pub cpus: Vec<usize>,
    /// Run the host-baseline probes (one thread per CPU the run uses) during real-time runs.
    #[serde(default = "d_true")]
    pub host_probe: bool,
    /// Realtime: run the host-baseline probes this long before the participants start \[s\]
    /// (`timing.host_baseline_pre` of the summary); 0 = off. Every realtime run starts this
    /// much later.
    #[serde(default = "d_pre")]
    pub host_baseline_pre_s: f64,
    /// SCHED_FIFO priority of the host probes (absent: see [`TimingConfig::probe_priority`]).
    #[serde(default)]
    pub probe_priority: Option<u8>,
    /// SCHED_FIFO priority of the supervisor's clock and collection thread in realtime
    /// (absent: see [`TimingConfig::supervisor_fifo`]; 0 = SCHED_OTHER).
    #[serde(default)]
    pub supervisor_priority: Option<u8>,
    /// Realtime: give the participants priorities in the order of the cycle's chain (plant
    /// `priority`, ECU one below, driver two below) instead of all `priority`.
    #[serde(default)]
    pub chain_priorities: bool,
    /// Realtime: when a cycle's records are not all in at 80 % of the period, release the next
    /// cycle's tick then instead of at the deadline, so that one late participant does not
    /// make the next cycle late for everyone.
    #[serde(default = "d_true")]
    pub release_ahead: bool,
    /// Realtime without `cpus`: pin the plant and the ECUs to one CPU and the supervisor and
    /// the driver to another (see docs/timing.md for the layouts measured: the
    /// ECU's and driver's timer wake p50 were 0.85-1.45x their own CPU's probe, against
    /// 1.07-2.6x the merged probe unpinned). No effect with fewer than two CPUs.
    #[serde(default = "d_true")]
    pub realtime_pin: bool,
    /// Realtime: hold this PM QoS limit on `/dev/cpu_dma_latency` for the run \[us\], as
    /// cyclictest does with 0 (every CPU kept out of idle states that are slow to leave); -1 =
    /// leave the machine's setting (the default: on the 2-vCPU VM, 0 made the hypervisor stall
    /// the busy-polling vCPUs two to three times as often, docs/timing.md).
    #[serde(default = "d_dma_latency")]
    pub cpu_dma_latency_us: i64,
    /// Longest wait for the participants to connect \[s\].
    #[serde(default = "d_connect")]
    pub connect_timeout_s: f64,
    /// A lockstep cycle that takes longer than this means a participant hangs \[s\].
    #[serde(default = "d_cycle_timeout")]
    pub cycle_timeout_s: f64,
    /// Realtime: a participant from which no record at all (not even a late one) arrived for
    /// this long is hung, and its supervision policy applies \[ms of wall time\]. Wall time,
    /// not a count of missed deadlines, so a VM stall of a few ms is no hang.
    #[serde(default = "d_hang_timeout")]
    pub hang_timeout_ms: f64,
    /// How long a waiting process spins before it blocks \[us\] (lockstep speed vs CPU use).
    #[serde(default = "d_spin")]
    pub spin_us: u64,
    /// Lockstep: run the supervisor and the participants SCHED_FIFO at this priority (absent =
    /// SCHED_OTHER). Keeps lockstep fast on a machine busy with other work; the waiting
    /// processes spin at most `spin_us` before blocking, and the kernel's RT throttling still
    /// leaves other tasks 5% of the CPU.
    #[serde(default)]
    pub lockstep_priority: Option<u8>,
    /// Lockstep: how many ticks may be on the bus at once (1 = tick k+1 only after cycle k is
    /// collected). With more, the participants run on their data dependencies alone and the
    /// supervisor collects behind them, off the critical path. Scenarios with communication or
    /// process faults always run with 1 (see engine/multi.rs).
    #[serde(default = "d_window")]
    pub lockstep_window: u8,
    /// Realtime: how many ticks may be on the bus at once (1 = tick k+1 only after cycle k is
    /// collected). With more, a participant already has the ticks of the next cycles while the
    /// supervisor is stalled (a VM stall of a few ms), and keeps its schedule. Same exceptions
    /// as `lockstep_window`.
    #[serde(default = "d_window")]
    pub realtime_window: u8,
    /// Lockstep without `cpus`: pin the supervisor and the ECU to the CPU the supervisor starts
    /// on and the plant and the driver to the next one, so that the plant -> ECU -> plant
    /// hand-offs always cross between the same two cores (measured on the 2-vCPU VM: 55-62x
    /// real time pinned, 26-40x left to the scheduler). Off on a machine busy with other
    /// pinned work; no effect with fewer than two CPUs.
    #[serde(default = "d_true")]
    pub lockstep_pin: bool,
    /// Realtime: the driver wakes this far into the cycle [% of the period], after the plant,
    /// so that the two do not contend for one CPU at the release instant (its command is only
    /// used in the next cycle, so the offset does not change the data flow).
    #[serde(default = "d_driver_offset")]
    pub driver_offset_pct: u8,
    /// Realtime: the ECU wakes this far into the cycle [% of the period], after the plant has
    /// published the sensor frame (time-triggered schedule).
    #[serde(default = "d_ecu_offset")]
    pub ecu_offset_pct: u8,
}

impl Default for TimingConfig {
    fn default() -> Self {
        Self {
            mode: Mode::default(),
            period_us: d_period(),
            priority: d_priority(),
            lock_memory: true,
            cpus: Vec::new(),
            host_probe: true,
            host_baseline_pre_s: d_pre(),
            probe_priority: None,
            supervisor_priority: None,
            chain_priorities: false,
            release_ahead: true,
            realtime_pin: true,
            cpu_dma_latency_us: d_dma_latency(),
            connect_timeout_s: d_connect(),
            cycle_timeout_s: d_cycle_timeout(),
            hang_timeout_ms: d_hang_timeout(),
            spin_us: d_spin(),
            ecu_offset_pct: d_ecu_offset(),
            driver_offset_pct: d_driver_offset(),
            lockstep_priority: None,
            lockstep_window: d_window(),
            realtime_window: d_window(),
            lockstep_pin: true,
        }
    }
}

impl TimingConfig {
    /// SCHED_FIFO priority of the host probes: `probe_priority`, else the participants'.
    pub fn probe_priority(&self) -> u8 {
        self.probe_priority.unwrap_or(self.priority)
    }

    /// SCHED_FIFO priority of the supervisor's thread in realtime (None = SCHED_OTHER):
    /// `supervisor_priority` (0 = SCHED_OTHER), else the participants'.
    pub fn supervisor_fifo(&self) -> Option<u8> {
        match self.supervisor_priority {
            Some(0) => None,
            Some(p) => Some(p),
            None => Some(self.priority),
        }
    }

    /// Cycle period \[ns\].
    pub fn period_ns(&self) -> u64 {
        // Saturating: the validation that rejects a huge period calls this before it reports.
        self.period_us.saturating_mul(1000)
    }

    fn validate(&self, out: &mut Vec<KeyError>) {
        if !(10..=1_000_000).contains(&self.period_us) {
            out.push(KeyError::new(
                "timing.period_us",
                format!("must be 10..=1000000 us, got {}", self.period_us),
            ));
        }
        if !(1..=99).contains(&self.priority) {
            out.push(KeyError::new(
                "timing.priority",
                format!("SCHED_FIFO priority must be 1..=99, got {}", self.priority),
            ));
        }
        let n = crate::rt::online_cpus();
        for (i, c) in self.cpus.iter().enumerate() {
            if *c >= n {
                out.push(KeyError::new(
                    format!("timing.cpus[{i}]"),
                    format!("cpu {c} does not exist (this machine has {n})"),
                ));
            }
        }
        if !(self.host_baseline_pre_s.is_finite()
            && (0.0..=60.0).contains(&self.host_baseline_pre_s))
        {
            out.push(KeyError::new(
                "timing.host_baseline_pre_s",
                format!("must be 0..=60 s, got {}", self.host_baseline_pre_s),
            ));
        }
        if !(-1..=1_000_000).contains(&self.cpu_dma_latency_us) {
            out.push(KeyError::new(
                "timing.cpu_dma_latency_us",
                format!(
                    "must be -1 (leave it) or 0..=1000000 us, got {}",
                    self.cpu_dma_latency_us
                ),
            ));
        }
        if let Some(p) = self.probe_priority {
            if !(1..=99).contains(&p) {
                out.push(KeyError::new(
                    "timing.probe_priority",
                    format!("SCHED_FIFO priority must be 1..=99, got {p}"),
                ));
            }
        }
        if let Some(p) = self.supervisor_priority {
            if p > 99 {
                out.push(KeyError::new(
                    "timing.supervisor_priority",
                    format!("SCHED_FIFO priority must be 0 (SCHED_OTHER) or 1..=99, got {p}"),
                ));
            }
        }
        if let Some(p) = self.lockstep_priority {
            if !(1..=99).contains(&p) {
                out.push(KeyError::new(
                    "timing.lockstep_priority",
                    format!("SCHED_FIFO priority must be 1..=99, got {p}"),
                ));
            }
        }
        if !(1..=MAX_LOCKSTEP_WINDOW).contains(&self.realtime_window) {
            out.push(KeyError::new(
                "timing.realtime_window",
                format!(
                    "must be 1..={}, got {}",
                    MAX_LOCKSTEP_WINDOW, self.realtime_window
                ),
            ));
        }
        if !(1..=MAX_LOCKSTEP_WINDOW).contains(&self.lockstep_window) {
            out.push(KeyError::new(
                "timing.lockstep_window",
                format!(
                    "must be 1..={}, got {}",
                    MAX_LOCKSTEP_WINDOW, self.lockstep_window
                ),
            ));
        }
        if self.driver_offset_pct > 80 {
            out.push(KeyError::new(
                "timing.driver_offset_pct",
                format!("must be 0..=80, got {}", self.driver_offset_pct),
            ));
        }
        if self.ecu_offset_pct > 80 {
            out.push(KeyError::new(
                "timing.ecu_offset_pct",
                format!("must be 0..=80, got {}", self.ecu_offset_pct),
            ));
        }
        if !(self.connect_timeout_s > 0.0 && self.connect_timeout_s <= MAX_TIMEOUT_S) {
            out.push(KeyError::new(
                "timing.connect_timeout_s",
                format!(
                    "must be > 0 and at most a day ({MAX_TIMEOUT_S} s), got {:?}",
                    self.connect_timeout_s
                ),
            ));
        }
        if !(self.hang_timeout_ms > 0.0 && self.hang_timeout_ms <= 3_600_000.0) {
            out.push(KeyError::new(
                "timing.hang_timeout_ms",
                format!(
                    "must be > 0 and at most an hour (3600000), got {:?}",
                    self.hang_timeout_ms
                ),
            ));
        }
        if !(self.cycle_timeout_s > 0.0 && self.cycle_timeout_s <= MAX_TIMEOUT_S) {
            out.push(KeyError::new(
                "timing.cycle_timeout_s",
                format!(
                    "must be > 0 and at most a day ({MAX_TIMEOUT_S} s), got {:?}",
                    self.cycle_timeout_s
                ),
            ));
        }
        if self.spin_us > self.period_us.max(1_000_000) {
            out.push(KeyError::new(
                "timing.spin_us",
                format!(
                    "must be at most the period or 1 s, whichever is longer, got {}",
                    self.spin_us
                ),
            ));
        }
    }
}

/// A whole scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name used for the run directory; default: the file stem.
    #[serde(default)]
    pub name: String,
    /// One line saying what the scenario shows.
    #[serde(default)]
    pub description: String,
    /// Simulated duration \[s\].
    pub duration_s: f64,
    /// Seed of every random process in the run.
    #[serde(default)]
    pub seed: u64,
    /// Clock and scheduling.
    #[serde(default)]
    pub timing: TimingConfig,
    /// The plant.
    pub vehicle: plant::PlantConfig,
    /// The ECU.
    #[serde(default = "default_ecu")]
    pub ecu: ecu::EcuConfig,
    /// The driver.
    pub driver: driver::DriverConfig,
    /// Scheduled faults.
    #[serde(default)]
    pub faults: Vec<FaultSpec>,
    /// `[participants.<name>]` tables as written (none: the built-in driver, plant, ecu).
    #[serde(default)]
    pub participants: std::collections::BTreeMap<String, crate::topology::ParticipantTable>,
    /// The participants of the run, resolved from `participants` at load.
    #[serde(skip)]
    pub topology: crate::topology::Topology,
    /// What `{scenario_dir}` in a participant's `command` stands for; default: the directory
    /// of this file. (The supervisor sets it in the copy its participants read.)
    #[serde(default)]
    pub scenario_dir: Option<PathBuf>,
    /// Also run the same scenario without its faults (in process, before the run) and report
    /// each fault's effect as the peak difference from that fault-free run.
    #[serde(default)]
    pub compare_fault_free: bool,
    /// Pass/fail criteria as written; [`Scenario::criteria`] parses them. Kept raw here so that
    /// a bad entry is reported by `analysis::Criteria` with its own key (`criteria.max_ay: ...`).
    #[serde(default, rename = "criteria")]
    pub criteria_table: toml::Table,
    /// The scenario as run (overrides applied), for `scenario.toml` in the run directory.
    #[serde(skip)]
    pub source_toml: String,
    /// The file it came from.
    #[serde(skip)]
    pub path: PathBuf,
}

fn default_ecu() -> ecu::EcuConfig {
    toml::from_str("").expect("EcuConfig has defaults for every key")
}

/// One problem: the key and the reason (the workspace's one key-error type).
pub use bus_types::KeyError;

/// Everything wrong with one scenario file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct ScenarioError {
    /// The file.
    pub file: PathBuf,
    /// The problems, in file order where known.
    pub errors: Vec<Problem>,
}

impl ScenarioError {
    fn at_file(file: &Path, error: KeyError) -> Self {
        Self {
            file: file.to_path_buf(),
            errors: vec![Problem::new(Where::File, error)],
        }
    }
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, p) in self.errors.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            let (file, e) = (self.file.display(), &p.error);
            match &p.at {
                Where::Line(n) => write!(f, "{file}:{n}: {}: {}", e.key, e.reason)?,
                Where::Set(arg) => write!(f, "{file}: {}: {} (from {arg})", e.key, e.reason)?,
                Where::File => write!(f, "{file}: {}: {}", e.key, e.reason)?,
            }
        }
        Ok(())
    }
}

/// Command-line changes to a scenario.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    /// `KEY=VALUE` pairs, applied in order.
    pub set: Vec<String>,
    /// `--duration`.
    pub duration_s: Option<f64>,
    /// `--seed`.
    pub seed: Option<u64>,
}

/// Parses `text` as a TOML scalar or inline value; anything unparsable is a string.
fn parse_value(text: &str) -> toml::Value {
    #[derive(Deserialize)]
    struct W {
        v: toml::Value,
    }
    match toml::from_str::<W>(&format!("v = {text}")) {
        Ok(w) => w.v,
        Err(_) => toml::Value::String(text.to_string()),
    }
}

fn apply_set(root: &mut toml::Table, kv: &str) -> Result<(), KeyError> {
    let Some((key, value)) = kv.split_once('=') else {
        return Err(KeyError::new(kv, "--set expects KEY=VALUE"));
    };
    let key = key.trim();
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(KeyError::new(key, "empty component in dotted key"));
    }
    let mut table = root;
    for p in &parts[..parts.len() - 1] {
        let entry = table
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = match entry {
            toml::Value::Table(t) => t,
            _ => return Err(KeyError::new(key, format!("`{p}` is not a table"))),
        };
    }
    table.insert(
        parts[parts.len() - 1].to_string(),
        parse_value(value.trim()),
    );
    Ok(())
}

/// A TOML syntax error: the parser's message at its line, keyed by what is written there.
fn syntax_error(text: &str, e: &toml::de::Error) -> Problem {
    let msg = e.message().trim().to_string();
    let Some(span) = e.span() else {
        return Problem::new(Where::File, KeyError::new("scenario", msg));
    };
    let line = locate::line_of(text, span.start);
    let line_text = text.lines().nth(line - 1).unwrap_or("").trim();
    let k = line_text
        .split('=')
        .next()
        .unwrap_or("")
        .trim()
        .trim_matches(|c| c == '[' || c == ']');
    let key = if k.is_empty() { "syntax" } else { k };
    Problem::new(Where::Line(line), KeyError::new(key, msg))
}

/// The command-line arguments that changed keys: (dotted key, the argument as given).
struct CommandLine(Vec<(String, String)>);

impl CommandLine {
    fn of(ov: &Overrides) -> Self {
        let mut v: Vec<(String, String)> = ov
            .set
            .iter()
            .map(|kv| {
                let key = kv.split_once('=').map_or(kv.as_str(), |(k, _)| k).trim();
                (key.to_string(), format!("--set {kv}"))
            })
            .collect();
        if let Some(d) = ov.duration_s {
            v.push(("duration_s".into(), format!("--duration {d}")));
        }
        if let Some(s) = ov.seed {
            v.push(("seed".into(), format!("--seed {s}")));
        }
        Self(v)
    }

    /// The argument that set `key`, a table holding it, or a key inside it.
    fn set(&self, key: &str) -> Option<&str> {
        self.0
            .iter()
            .rev()
            .find(|(k, _)| problems::under(key, k) || problems::under(k, key))
            .map(|(_, arg)| arg.as_str())
    }
}

/// Keys valid in a table when they depend on what the table says: a driver takes its kind's keys.
fn valid_keys_at(root: &toml::Table, table: &str) -> Option<Vec<&'static str>> {
    if table != "driver" {
        return None;
    }
    let driver = root.get("driver")?.as_table()?;
    let kind: driver::DriverKind = driver.get("kind")?.clone().try_into().ok()?;
    let quantity: Option<driver::Quantity> = driver
        .get("quantity")
        .and_then(|q| q.clone().try_into().ok());
    let mut keys = vec!["kind"];
    keys.extend(kind.keys_taken(quantity));
    Some(keys)
}

/// Problems gathered while loading: at most one per key (a problem derived from another, or the
/// same one found again, is not repeated), none under an entry already taken out.
struct Found<'a> {
    text: &'a str,
    map: locate::KeyMap,
    given: CommandLine,
    removed: Vec<String>,
    renamed: Vec<(String, String)>,
    list: Vec<Problem>,
}

impl Found<'_> {
    fn known(&self, key: &str) -> bool {
        self.list.iter().any(|p| p.error.key == key)
            || self.removed.iter().any(|r| problems::under(key, r))
    }

    fn push(&mut self, at: Where, e: KeyError) {
        if !self.known(&e.key) {
            self.list.push(Problem::new(at, e));
        }
    }

    /// Places a problem by its key: the argument that set it, else its line in the file (a
    /// key read under a suggested spelling: the line of the misspelt key).
    fn push_key(&mut self, e: KeyError) {
        let written = self
            .renamed
            .iter()
            .find(|(suggested, _)| problems::under(&e.key, suggested))
            .map_or(e.key.as_str(), |(_, as_written)| as_written.as_str());
        let at = match self.given.set(&e.key) {
            Some(arg) => Where::Set(arg.to_string()),
            None => self
                .map
                .line_of(self.text, written)
                .map_or(Where::File, Where::Line),
        };
        self.push(at, e);
    }

    /// The problems, the file's in line order first.
    fn into_sorted(mut self) -> Vec<Problem> {
        self.list.sort_by_key(|p| match p.at {
            Where::Line(n) => (0, n),
            Where::Set(_) => (1, 0),
            Where::File => (2, 0),
        });
        self.list
    }
}

impl Scenario {
    /// Reads, overrides, deserialises and validates a scenario. Every problem found is in the
    /// error.
    pub fn load(path: &Path, ov: &Overrides) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            ScenarioError::at_file(path, KeyError::new("file", format!("cannot read: {e}")))
        })?;
        Self::from_text(&text, path, ov)
    }

    /// As [`Scenario::load`], from text already read.
    pub fn from_text(text: &str, path: &Path, ov: &Overrides) -> Result<Scenario, ScenarioError> {
        let fail = |errors: Vec<Problem>| ScenarioError {
            file: path.to_path_buf(),
            errors,
        };
        let mut root: toml::Table =
            toml::from_str(text).map_err(|e| fail(vec![syntax_error(text, &e)]))?;
        let mut found = Found {
            text,
            map: locate::KeyMap::parse(text).unwrap_or_default(),
            given: CommandLine::of(ov),
            removed: Vec::new(),
            renamed: Vec::new(),
            list: Vec::new(),
        };
        for kv in &ov.set {
            if let Err(e) = apply_set(&mut root, kv) {
                found.push(Where::Set(format!("--set {kv}")), e);
            }
        }
        if let Some(d) = ov.duration_s {
            root.insert("duration_s".into(), toml::Value::Float(d));
        }
        if let Some(s) = ov.seed {
            if s > i64::MAX as u64 {
                found.push(
                    Where::Set(format!("--seed {s}")),
                    KeyError::new("seed", "must be at most 2^63-1 (TOML integers are signed)"),
                );
            } else {
                root.insert("seed".into(), toml::Value::Integer(s as i64));
            }
        }
        let keys_at = |t: &str| valid_keys_at(&root, t);
        // The file as written: every problem serde finds, at its line; one the command line
        // replaced is moot.
        let in_file = problems::deserialise_all::<Scenario>(text, &keys_at);
        for (offset, e) in in_file.problems {
            if found.given.set(&e.key).is_none() {
                let at = offset.map_or(Where::File, |o| Where::Line(locate::line_of(text, o)));
                found.push(at, e);
            }
        }
        found.renamed.clone_from(&in_file.renamed);
        // Entries taken out of the file; one the command line sets is checked as set.
        let taken_out: Vec<String> = in_file
            .removed
            .into_iter()
            .filter(|p| found.given.set(p).is_none())
            .collect();
        let source_toml = toml::to_string(&root).unwrap_or_else(|_| text.to_string());
        // With the command line applied: what it broke, named by its argument.
        let value = if found.given.0.is_empty() {
            found.removed = taken_out;
            in_file.value
        } else {
            let applied = problems::deserialise_all::<Scenario>(&source_toml, &keys_at);
            found.removed = taken_out;
            for (_, e) in applied.problems {
                found.push_key(e);
            }
            found.removed.extend(applied.removed);
            applied.value
        };
        // Absurd numbers are reported, and the checks below (which compute with them) skipped.
        let absurd = out_of_range_numbers(&root, "");
        let checkable = absurd.is_empty();
        for e in absurd {
            found.push_key(e);
        }
        let Some(mut sc) = value.filter(|_| checkable) else {
            if found.list.is_empty() {
                // Every problem found was an echo of another: never an error without one.
                found.list.push(Problem::new(
                    Where::File,
                    KeyError::new("scenario", "cannot be read as a scenario"),
                ));
            }
            return Err(fail(found.into_sorted()));
        };
        sc.source_toml = source_toml;
        sc.path = path.to_path_buf();
        if sc.name.is_empty() {
            sc.name = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "scenario".into());
        }
        for e in sc.resolve_topology(path) {
            found.push_key(e);
        }
        for e in sc.validate() {
            found.push_key(e);
        }
        if found.list.is_empty() {
            Ok(sc)
        } else {
            Err(fail(found.into_sorted()))
        }
    }

    /// The participants of the run: the redundant system's fixed four, or the `[participants]`
    /// tables (their commands checked against the scenario's directory).
    fn resolve_topology(&mut self, path: &Path) -> Vec<KeyError> {
        let mut errors = Vec::new();
        if self.vehicle.redundancy.is_some() {
            if self.participants.is_empty() {
                self.topology = crate::topology::Topology::redundant();
            } else {
                errors.push(KeyError::new(
                    "participants",
                    "a redundant scenario ([vehicle.redundancy]) has fixed participants (driver, plant, ecu_a, ecu_b); remove the [participants] table",
                ));
            }
        } else {
            match crate::topology::Topology::from_tables(&self.participants) {
                Ok(t) => {
                    let dir = self
                        .scenario_dir
                        .clone()
                        .unwrap_or_else(|| path.parent().unwrap_or(Path::new(".")).to_path_buf());
                    errors.extend(crate::topology::check_commands(&t, &dir));
                    self.topology = t;
                }
                Err(es) => errors.extend(es),
            }
        }
        errors
    }

    /// True for the fail-operational system (`[vehicle.redundancy]`).
    pub fn is_redundant(&self) -> bool {
        self.topology.is_redundant()
    }

    /// Every problem of an already deserialised scenario (each crate's own validation).
    pub fn validate(&self) -> Vec<KeyError> {
        let mut out = Vec::new();
        if !(self.duration_s > 0.0 && self.duration_s.is_finite()) {
            out.push(KeyError::new(
                "duration_s",
                format!(
                    "must be a positive number of seconds, got {}",
                    self.duration_s
                ),
            ));
        } else if self.duration_s > 24.0 * 3600.0 {
            out.push(KeyError::new(
                "duration_s",
                "longer than a day; split the run",
            ));
        }
        self.timing.validate(&mut out);
        let plant = self.plant().err();
        out.extend(self.ecu().err());
        // The driver is built for the vehicle's speed; with a bad vehicle, only its own keys
        // are checked (a bad speed is the vehicle's problem, not a second one of the driver's).
        out.extend(match plant {
            Some(_) => self
                .driver
                .validate()
                .err()
                .map(|e| KeyError::new(prefixed("driver", &e.key), e.reason)),
            None => self.driver().err(),
        });
        out.extend(plant);
        if let Err(e) = crate::analysis::Criteria::from_table(&self.criteria_table) {
            out.push(KeyError::new(e.key, e.reason));
        }
        if self.timing.period_us > 0 {
            match FaultSchedule::new(&self.faults, self.seed, self.timing.period_ns()) {
                Err(es) => out.extend(es.into_iter().map(|e| KeyError::new(e.key, e.reason))),
                Ok(s) if !self.topology.is_redundant() => out.extend(single_channel_faults(&s)),
                Ok(_) => {}
            }
        }
        out
    }

    /// The scenario text the participants of a run read: as run, with the mode, the CPUs and
    /// the scenario directory the supervisor resolved, so that a shell computes the same
    /// options from it as the supervisor did (`ShellOptions::resolve`).
    pub fn as_run_by_participants(&self, mode: Mode, cpus: &[usize], dir: &Path) -> String {
        let mut root: toml::Table = toml::from_str(&self.source_toml).unwrap_or_default();
        Self::set_mode(&mut root, mode);
        let timing = root
            .entry("timing")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(t) = timing {
            t.insert(
                "cpus".into(),
                toml::Value::Array(
                    cpus.iter()
                        .map(|c| toml::Value::Integer(*c as i64))
                        .collect(),
                ),
            );
        }
        root.insert(
            "scenario_dir".into(),
            toml::Value::String(dir.display().to_string()),
        );
        toml::to_string(&root).unwrap_or_else(|_| self.source_toml.clone())
    }

    /// `scenario.toml` of a run directory: the scenario exactly as run in `mode`, so that
    /// `sbw run` of that file alone repeats the run. The overrides (`--set`, `--duration`,
    /// `--seed`) are in [`Scenario::source_toml`] already; added here are the mode (`--mode`,
    /// else the file's), the name (the run directory's, else the copy's file stem would be
    /// used) and, for participants of their own, the directory `{scenario_dir}` stood for.
    pub fn as_run(&self, mode: Mode) -> String {
        let mut root: toml::Table = match toml::from_str(&self.source_toml) {
            Ok(r) => r,
            Err(_) => return self.source_toml.clone(),
        };
        Self::set_mode(&mut root, mode);
        root.insert("name".into(), toml::Value::String(self.name.clone()));
        if !self.participants.is_empty() && self.scenario_dir.is_none() {
            let dir = match self.path.parent() {
                Some(d) if !d.as_os_str().is_empty() => d,
                _ => Path::new("."),
            };
            let dir = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
            root.insert(
                "scenario_dir".into(),
                toml::Value::String(dir.display().to_string()),
            );
        }
        toml::to_string(&root).unwrap_or_else(|_| self.source_toml.clone())
    }

    fn set_mode(root: &mut toml::Table, mode: Mode) {
        let timing = root
            .entry("timing")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(t) = timing {
            t.insert("mode".into(), toml::Value::String(mode.name().into()));
        }
    }

    /// The built-in plant of this scenario (`[vehicle]`, the seed); the error's key is the
    /// scenario key.
    pub fn plant(&self) -> Result<plant::Plant, KeyError> {
        plant::Plant::new(&self.vehicle, self.seed)
            .map_err(|e| KeyError::new(prefixed("vehicle", &e.key), e.reason))
    }

    /// The built-in ECU of this scenario (`[ecu]`).
    pub fn ecu(&self) -> Result<ecu::Ecu, KeyError> {
        ecu::Ecu::new(&self.ecu).map_err(|e| KeyError::new(prefixed("ecu", &e.key), e.reason))
    }

    /// ECU channel `id` of this redundant scenario (`[ecu]`, `[ecu.redundancy]`).
    pub fn ecu_channel(
        &self,
        id: ecu::redundancy::ChannelId,
    ) -> Result<ecu::redundancy::EcuChannel, KeyError> {
        ecu::redundancy::EcuChannel::new(&self.ecu, id)
            .map_err(|e| KeyError::new(prefixed("ecu", &e.key), e.reason))
    }

    /// The built-in driver of this scenario (`[driver]`, the initial speed, the seed).
    pub fn driver(&self) -> Result<driver::Driver, KeyError> {
        driver::Driver::new(&self.driver, self.speed_m_s(), self.seed)
            .map_err(|e| KeyError::new(prefixed("driver", &e.key), e.reason))
    }

    /// The pass/fail criteria (validated at load).
    pub fn criteria(&self) -> crate::analysis::Criteria {
        crate::analysis::Criteria::from_table(&self.criteria_table).unwrap_or_default()
    }

    /// Initial speed [m/s].
    pub fn speed_m_s(&self) -> f64 {
        self.vehicle.speed_kmh / 3.6
    }

    /// Number of cycles of the run (the prime cycle 0 included).
    pub fn cycles(&self) -> u64 {
        let n = (self.duration_s * 1e6 / self.timing.period_us as f64).round() as u64;
        n + 1
    }

    /// The fault schedule (validated at load).
    pub fn fault_schedule(&self) -> FaultSchedule {
        FaultSchedule::new(&self.faults, self.seed, self.timing.period_ns())
            .unwrap_or_else(|_| FaultSchedule::empty(self.timing.period_ns()))
    }
}

/// Adds the section name unless the crate already did.
fn prefixed(section: &str, key: &str) -> String {
    if key.starts_with(&format!("{section}.")) || key == section {
        key.to_string()
    } else {
        format!("{section}.{key}")
    }
}

/// The faults a single-channel scenario cannot have: channel B's sensors and links, the
/// windings, the ECU channels and their cross-link exist only in a redundant one.
fn single_channel_faults(s: &FaultSchedule) -> Vec<KeyError> {
    s.faults()
        .iter()
        .filter(|f| {
            f.channel != 0
                || crate::faults::needs_redundancy(f.kind, f.target)
                || (f.kind.is_process() && f.target == crate::faults::REDUNDANT_CHANNELS[1].1)
        })
        .map(|f| {
            KeyError::new(
                format!("faults[{}].target", f.index),
                format!(
                    "{} of {} needs the redundant system ([vehicle.redundancy])",
                    f.kind_name, f.target_name
                ),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_parses_scalars_and_falls_back_to_strings() {
        let mut t = toml::Table::new();
        apply_set(&mut t, "vehicle.speed_kmh=60").unwrap();
        apply_set(&mut t, "vehicle.params=laden").unwrap();
        apply_set(&mut t, "timing.mode=\"realtime\"").unwrap();
        apply_set(&mut t, "a.b.c=true").unwrap();
        assert_eq!(t["vehicle"]["speed_kmh"], toml::Value::Integer(60));
        assert_eq!(t["vehicle"]["params"], toml::Value::String("laden".into()));
        assert_eq!(t["timing"]["mode"], toml::Value::String("realtime".into()));
        assert_eq!(t["a"]["b"]["c"], toml::Value::Boolean(true));
        assert!(apply_set(&mut t, "vehicle.speed_kmh.x=1").is_err());
        assert!(apply_set(&mut t, "novalue").is_err());
    }

    #[test]
    fn syntax_errors_name_the_line() {
        let e = Scenario::from_text(
            "duration_s = 1\n[vehicle\nspeed_kmh = 3",
            Path::new("x.toml"),
            &Overrides::default(),
        )
        .unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("x.toml:2: vehicle: "), "{s}");
    }

    #[test]
    fn timing_section_rejects_unknown_keys_and_bad_values() {
        let r: Result<TimingConfig, _> = toml::from_str("period_ms = 1");
        assert!(r.is_err());
        let t: TimingConfig =
            toml::from_str("period_us = 5\npriority = 0\nlockstep_window = 0").unwrap();
        let mut errs = Vec::new();
        t.validate(&mut errs);
        let keys: Vec<_> = errs.iter().map(|e| e.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "timing.period_us",
                "timing.priority",
                "timing.lockstep_window"
            ]
        );
        // The window is bounded by what the subscribers' rings hold.
        let t: TimingConfig = toml::from_str("lockstep_window = 5").unwrap();
        let mut errs = Vec::new();
        t.validate(&mut errs);
        assert_eq!(errs.len(), 1, "{errs:?}");
    }
}
