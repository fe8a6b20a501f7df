//! An ECU of another program replayed over iceoryx2: started as a participant of a run of
//! its own (a fresh prefix), it gets the recorded Tick k, the sensor frame of k (none where
//! none arrived) and the truth of k from this process, one cycle at a time, and its command of
//! k is collected after its timing record of k (which it sends after its outputs). The
//! participant is started and connected by [`ExternalEcu::start`] and sent the Stop tick
//! when the [`ExternalEcu`] is dropped.
//!
//! This process plays the supervisor and the plant for the one participant: the same ports,
//! the same ready handshake (contract version, layout hash) and the same Stop tick as a
//! lockstep run with a foreign participant (one tick at a time, iceoryx2 events only). The
//! participant reads a scenario file as in a run, the recorded one with the `--set`
//! overrides, in which it is a `command` participant: so sbw's own `sbw ecu` started this way
//! also keeps to iceoryx2's events.

use super::read::RecordedCycle;
use super::{ReplayError, ReplayedEcu};
use crate::engine::launch::{LaunchFiles, Launcher, ProcessLauncher, Running};
use crate::participant::shell::{ShellOptions, READY_CYCLE, WAIT_SLICE_NS};
use crate::scenario::{Mode, Overrides, Scenario};
use crate::topology::Participant;
use bus_types::contract::ReadyRecord;
use bus_types::services::{RunPrefix, Service, Topic};
use bus_types::{
    ActuatorCommand, ParticipantId, PlantTruth, Sample, SensorFrame, Tick, TickCommand,
    TimingRecord,
};
use std::path::{Path, PathBuf};
use std::time::Duration;
use transport::{monotonic_ns, wait_until, Bus, Publisher, Subscriber, WaitOutcome, WaitPolicy};

/// The participant to start: the recorded run's commanding ECU, with this command line
/// (placeholders as in a scenario's `command`).
pub struct External<'a> {
    /// The scenario as replayed (recorded, with `--set`).
    pub scenario: &'a Scenario,
    /// Name of the ECU participant (the recorded run's commanding ECU).
    pub name: &'a str,
    /// Its command line, placeholders not yet replaced.
    pub command: &'a [String],
    /// The executable `{sbw}` stands for.
    pub sbw: PathBuf,
}

/// The scenario file the participant reads, removed when the replay ends.
struct TempFile(PathBuf);
impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The prefix's shared-memory files, removed when the replay ends (a killed participant
/// cannot remove its own).
struct PrefixFiles(RunPrefix);
impl Drop for PrefixFiles {
    fn drop(&mut self) {
        crate::engine::remove_run_files(&self.0);
    }
}

/// This process's side of the bus.
struct Ports {
    tick: Publisher<Tick>,
    sensors: Publisher<SensorFrame>,
    truth: Publisher<PlantTruth>,
    actuators: Subscriber<ActuatorCommand>,
    timing: Subscriber<TimingRecord>,
    /// Arrivals on `timing` already looked at.
    timing_mark: u64,
}

impl Ports {
    fn open(bus: &Bus, p: &Participant) -> Result<Self, ReplayError> {
        let input = |k: Service| -> Topic { p.input(k).cloned().unwrap_or_else(|| k.into()) };
        let output = p
            .output(Service::Actuators)
            .cloned()
            .unwrap_or_else(|| Service::Actuators.into());
        Ok(Self {
            tick: bus.publisher(Service::Tick, true)?,
            sensors: bus.publisher(input(Service::Sensors), true)?,
            truth: bus.publisher(input(Service::Truth), true)?,
            actuators: bus.subscriber(output)?,
            timing: bus.subscriber(Service::Timing)?,
            timing_mark: 0,
        })
    }

    fn warm_up(&self) {
        self.tick.warm_up();
        self.sensors.warm_up();
        self.truth.warm_up();
        self.actuators.warm_up();
        self.timing.warm_up();
    }

    /// The timing records that arrived since the last look, valid ones only.
    fn timing_records(&mut self) -> Vec<TimingRecord> {
        self.timing.poll();
        let out = self
            .timing
            .since(self.timing_mark)
            .filter(|a| a.sample.checksum_ok())
            .map(|a| a.sample.payload)
            .collect();
        self.timing_mark = self.timing.arrivals();
        out
    }
}

/// The replay's scenario with participant `name` started by `command`, as the text its
/// participant reads and as loaded here (the same file on both sides, as in a run).
fn participant_scenario(
    x: &External<'_>,
    dir: &Path,
    file: &Path,
) -> Result<(String, Scenario), ReplayError> {
    let text = x.scenario.as_run_by_participants(Mode::Lockstep, &[], dir);
    let mut root: toml::Table = toml::from_str(&text).map_err(|e| ReplayError::Participant {
        name: x.name.to_string(),
        why: format!("cannot write its scenario file: {e}"),
    })?;
    let participants = root
        .entry("participants")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let toml::Value::Table(t) = participants {
        let entry = t
            .entry(x.name)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(e) = entry {
            e.remove("attach");
            e.insert(
                "command".into(),
                toml::Value::Array(
                    x.command
                        .iter()
                        .map(|a| toml::Value::String(a.clone()))
                        .collect(),
                ),
            );
        }
    }
    let text = toml::to_string(&root).unwrap_or(text);
    // The file is this replay's own: name the keys, not its temporary path.
    let sc = Scenario::from_text(&text, file, &Overrides::default()).map_err(|e| {
        let keys: Vec<String> = e
            .errors
            .iter()
            .map(|k| format!("{}: {}", k.error.key, k.error.reason))
            .collect();
        ReplayError::Command(keys.join("; "))
    })?;
    Ok((text, sc))
}

/// A started participant, connected, and this process's side of its bus.
pub struct ExternalEcu {
    // Fields drop in this order (after the Stop tick of `drop`): the process, killed if it
    // is still there, before its ports, the bus and its files.
    proc: Box<dyn Running>,
    ports: Ports,
    /// Wakes this process when a timing record arrives.
    waker: transport::Waker,
    _bus: Bus,
    _file: TempFile,
    _prefix_files: PrefixFiles,
    p: Participant,
    wait: WaitPolicy,
    cycle_timeout_ns: u64,
    period_ns: u64,
    /// The next cycle after the last one fed (the Stop tick's).
    next_cycle: u64,
    stopped: bool,
}

impl ExternalEcu {
    /// Starts the participant with a prefix of its own and waits for its ready record.
    pub fn start(x: &External<'_>) -> Result<Self, ReplayError> {
        let prefix = crate::engine::fresh_prefix();
        let prefix_files = PrefixFiles(prefix.clone());
        let file = TempFile(std::env::temp_dir().join(format!("{}scenario.toml", prefix.as_str())));
        let dir = x
            .scenario
            .scenario_dir
            .clone()
            .or_else(|| x.scenario.path.parent().map(Path::to_path_buf))
            .unwrap_or_else(|| PathBuf::from("."));
        let (text, sc) = participant_scenario(x, &dir, &file.0)?;
        std::fs::write(&file.0, text).map_err(|e| ReplayError::Io {
            path: file.0.clone(),
            source: e,
        })?;
        let p = sc
            .topology
            .by_name(x.name)
            .cloned()
            .ok_or_else(|| ReplayError::Participant {
                name: x.name.to_string(),
                why: "not in the scenario".into(),
            })?;
        let mut bus = Bus::new(&prefix, "supervisor")?;
        bus.set_conditional_notify(false);
        bus.set_foreign_peers(true);
        let ports = Ports::open(&bus, &p)?;
        let waker = bus.waker(Service::Timing)?;
        let opts =
            ShellOptions::resolve(&sc, &p, Mode::Lockstep, prefix, std::process::id() as i32);
        let proc = ProcessLauncher::new(x.sbw.clone())
            .launch(
                &opts,
                LaunchFiles {
                    scenario: &file.0,
                    scenario_dir: &dir,
                },
            )
            .map_err(|e| ReplayError::Command(format!("{e:#}")))?;
        let mut ecu = ExternalEcu {
            proc,
            ports,
            waker,
            _bus: bus,
            _file: file,
            _prefix_files: prefix_files,
            p,
            wait: WaitPolicy {
                spin_ns: sc.timing.spin_us * 1000,
                slice_ns: WAIT_SLICE_NS,
            },
            cycle_timeout_ns: secs_ns(sc.timing.cycle_timeout_s),
            period_ns: sc.timing.period_ns(),
            next_cycle: 0,
            stopped: false,
        };
        ecu.connect(secs_ns(sc.timing.connect_timeout_s))?;
        Ok(ecu)
    }
}

impl ReplayedEcu for ExternalEcu {
    /// Tick, frame and truth of the cycle out; the participant's timing record and command in.
    fn step(&mut self, c: &RecordedCycle) -> Result<ActuatorCommand, ReplayError> {
        self.publish(c)?;
        self.next_cycle = c.tick.payload.cycle + 1;
        self.collect(c.tick.payload.cycle)
    }
}

impl Drop for ExternalEcu {
    fn drop(&mut self) {
        self.stop();
    }
}

fn secs_ns(s: f64) -> u64 {
    if s.is_finite() && s > 0.0 {
        (s * 1e9).min(u64::MAX as f64) as u64
    } else {
        0
    }
}

impl ExternalEcu {
    fn failed(&self, why: impl Into<String>) -> ReplayError {
        ReplayError::Participant {
            name: self.p.name.clone(),
            why: why.into(),
        }
    }

    /// Waits for the participant's ready record (or its death, or the connect timeout).
    fn connect(&mut self, timeout_ns: u64) -> Result<(), ReplayError> {
        let code = self.p.code;
        let mut refused = None;
        let mut died = None;
        let deadline = monotonic_ns().saturating_add(timeout_ns);
        let (ports, proc) = (&mut self.ports, &mut self.proc);
        let out = wait_until(
            &self.waker,
            self.wait,
            deadline,
            || {
                for r in ports.timing_records() {
                    if r.cycle != READY_CYCLE || r.participant != code {
                        continue;
                    }
                    match ReadyRecord::of(&r).and_then(|r| r.mismatch()) {
                        None => return true,
                        Some(why) => refused = Some(why),
                    }
                }
                refused.is_some()
            },
            || {
                died = proc.poll_exit();
                died.is_none()
            },
        );
        match (refused, died, out) {
            (Some(why), _, _) => Err(self.failed(format!("was refused: it {why}"))),
            (None, Some(how), _) => Err(self.failed(format!("{how} before it connected"))),
            (None, None, WaitOutcome::Ready) => {
                self.ports.warm_up();
                Ok(())
            }
            _ => Err(self.failed(format!(
                "did not connect within timing.connect_timeout_s ({} s)",
                timeout_ns as f64 * 1e-9
            ))),
        }
    }

    fn publish(&mut self, c: &RecordedCycle) -> Result<(), ReplayError> {
        let k = c.tick.payload.cycle;
        // As a lockstep release: no wall-clock release time (the participant runs in lockstep).
        let mut tick = c.tick;
        tick.payload.release_time_ns = 0;
        let seq = tick.stamp.sequence;
        tick.seal(ParticipantId::Supervisor, k, seq, 0);
        self.ports.tick.send(&mut tick)?;
        self.ports.tick.notify();
        if let Some(mut s) = c.sensors {
            self.ports.sensors.send(&mut s)?;
            self.ports.sensors.notify();
        }
        // The truth of k says "the plant has sent all of k"; where the recording holds an
        // older one (the plant was late), one stamped k says the same.
        let mut truth = c.truth;
        if truth.stamp.cycle != k {
            let (src, seq) = (truth.stamp.source, truth.stamp.sequence);
            truth.seal(src, k, seq, 0);
        }
        self.ports.truth.send(&mut truth)?;
        self.ports.truth.notify();
        Ok(())
    }

    /// The participant's timing record of cycle `k`, then its command of `k`.
    fn collect(&mut self, k: u64) -> Result<ActuatorCommand, ReplayError> {
        let code = self.p.code;
        let deadline = monotonic_ns().saturating_add(self.cycle_timeout_ns);
        let mut died = None;
        let (ports, proc) = (&mut self.ports, &mut self.proc);
        let out = wait_until(
            &self.waker,
            self.wait,
            deadline,
            || {
                ports
                    .timing_records()
                    .iter()
                    .any(|r| r.cycle == k && r.participant == code)
            },
            || {
                died = proc.poll_exit();
                died.is_none()
            },
        );
        if let Some(how) = died {
            return Err(self.failed(format!("{how} in cycle {k}")));
        }
        if out != WaitOutcome::Ready {
            return Err(self.failed(format!(
                "sent no timing record of cycle {k} within timing.cycle_timeout_s ({} s)",
                self.cycle_timeout_ns as f64 * 1e-9
            )));
        }
        self.ports.actuators.poll();
        match self.ports.actuators.find_cycle(k) {
            Some(a) => Ok(a.sample.payload),
            None => Err(self.failed(format!(
                "sent its timing record of cycle {k} but no command stamped {k}"
            ))),
        }
    }

    /// The Stop tick; one second to leave, then SIGTERM, then SIGKILL.
    fn stop(&mut self) {
        if std::mem::replace(&mut self.stopped, true) {
            return;
        }
        let k = self.next_cycle;
        let mut s = Sample::new(Tick {
            cycle: k,
            time_s: k as f64 * self.period_ns as f64 * 1e-9,
            period_ns: self.period_ns,
            command: TickCommand::Stop.code(),
            ..Default::default()
        });
        s.seal(ParticipantId::Supervisor, k, k, 0);
        let _ = self.ports.tick.send(&mut s);
        self.ports.tick.notify();
        if !self.proc.wait_exit(Duration::from_secs(1)) {
            self.proc.terminate();
            if !self.proc.wait_exit(Duration::from_millis(300)) {
                self.proc.kill();
            }
        }
    }
}
