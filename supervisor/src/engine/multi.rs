//! Lockstep and realtime modes: the supervisor's side of the bus.
//!
//! A run goes through four steps over one [`Run`] that holds its state:
//! 1. [`Run::start`]: ports, the scenario file the participants read, the participants
//!    started (built in, their own `command`, or attached by the user) and their ready
//!    records awaited (each names its contract version and layout hash, checked here);
//! 2. per cycle k, [`Run::release`]: process faults due at k, then Tick k (and in a lockstep
//!    window the ticks after it) on the bus;
//! 3. [`Run::collect`]: every participant's [`TimingRecord`] of cycle k (each is sent after
//!    the participant's outputs, so a record means "my part of cycle k is on the bus"), then
//!    the cycle's samples to the recorder;
//! 4. [`Run::stop`]: the Stop tick, the participants' exit, the outcome.
//!
//! - lockstep: ticks go out as fast as the cycles complete; a record missing for
//!   `cycle_timeout_s` means a participant hangs (abort, exit 1). Up to
//!   `timing.lockstep_window` ticks are on the bus at once: each participant waits for its
//!   inputs of the exact cycle anyway (the data flow of participant/mod.rs), so releasing ahead
//!   changes no bit of the result, and the supervisor's collection and recording move off the
//!   critical path plant -> ECU -> plant (see [`lockstep_window`] for when it is 1).
//! - realtime: Tick k carries the absolute release `t0 + k T`; participants sleep until it
//!   themselves. The supervisor waits for cycle k's records until its deadline `t0 + (k+1) T`;
//!   what is missing then is a deadline miss of that participant, counted, and the run goes
//!   on (late cycles are never merged: every cycle is recorded, with its misses).
//!
//! Everything per participant (records, readiness, silence, CPU, offset) is indexed by the
//! participant's position in the scenario's [`Topology`]; nothing here knows how many there
//! are. A participant that exits (crash, kill) is detected by its process handle; the run
//! aborts naming it and the cycle, unless a scheduled process fault is acting on it.

use super::launch::{builtin_command, LaunchFiles, Launcher, Running};
use super::sink::Sink;
use super::{
    fresh_prefix, remove_run_files, ParticipantExit, RunOptions, RunOutcome, MAX_LOCKSTEP_WINDOW,
};
use crate::abort::{Abort, AbortCause};
use crate::clock::{now_ns, Ticker};
use crate::faults::{FailurePolicy, ProcessFaultInjector, ProcessRequest};
use crate::participant::shell::{lockstep_window, ShellOptions, READY_CYCLE};
use crate::participant::Sealer;
use crate::record::{CycleRecord, Received, RedundancyRecord, MAX_PARTICIPANTS, MAX_SHADOWS};
use crate::rt::RtRequest;
use crate::scenario::{Mode, Scenario};
use crate::timing::{HostProbes, HostSamples};
use crate::topology::{Role, Start, Topology};
use bus_types::contract::ReadyRecord;
use bus_types::faults::FaultKind;
use bus_types::services::{RunPrefix, Service};
use bus_types::{
    ActuatorCommand, DriverCommand, ParticipantId, PlantTruth, SensorFrame, Tick, TickCommand,
    TimingRecord,
};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Duration;
use transport::{wait_until, Bus, Publisher, Subscriber, WaitOutcome, WaitPolicy, Waker};

const W: usize = MAX_LOCKSTEP_WINDOW as usize;

/// Per-participant flags of one cycle, in record order.
type Flags = [bool; MAX_PARTICIPANTS];

struct TempFile(PathBuf);
impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

pub(crate) fn run_with(
    sc: &Scenario,
    opts: &RunOptions,
    mode: Mode,
    launcher: &mut dyn Launcher,
) -> anyhow::Result<RunOutcome> {
    let prefix = opts.prefix.clone().unwrap_or_else(fresh_prefix);
    let out = (|| {
        let mut run = Run::start(sc, opts, mode, launcher, &prefix)?;
        if run.abort.is_none() {
            run.set_up_timing();
            run.cycles()?;
        }
        run.stop()
    })();
    // Everything of the run is dropped by now; sweep what killed processes left behind.
    remove_run_files(&prefix);
    out
}

/// Participants the supervisor does not wait for in this tick, and whose death it expects: a
/// driver loss, and a freeze or crash under the restart policy. Under the abort policy a
/// crash ends the run (the death is detected) and a freeze is a hang (the timeout fires).
fn excluded_by_faults(
    tick: &Tick,
    topology: &Topology,
    policy: impl Fn(u32) -> FailurePolicy,
) -> Flags {
    let mut ex = [false; MAX_PARTICIPANTS];
    for f in tick.faults() {
        let Some(i) = topology.index_of_code(f.target) else {
            continue;
        };
        // A lost driver is never waited for; a frozen or crashed process only under the
        // restart and continue policies.
        let expected = policy(f.target) != FailurePolicy::Abort;
        if let Ok(k) = FaultKind::try_from(f.kind) {
            if k.stops_process() && (k == FaultKind::DriverLoss || expected) {
                ex[i] = true;
            }
        }
    }
    ex
}

/// The supervisor's ports.
struct Ports {
    tick_pub: Publisher<Tick>,
    tick_seal: Sealer,
    timing_sub: Subscriber<TimingRecord>,
    /// Arrivals on `timing_sub` already looked at.
    timing_mark: u64,
    driver_sub: Subscriber<DriverCommand>,
    sensors_sub: Subscriber<SensorFrame>,
    /// Arrivals on `sensors_sub` recorded so far.
    sensor_mark: u64,
    /// The commands the plant applies.
    act_sub: Subscriber<ActuatorCommand>,
    /// The shadow ECUs' commands, in `Topology::shadows` order.
    shadow_subs: Vec<Subscriber<ActuatorCommand>>,
    truth_sub: Subscriber<PlantTruth>,
    /// The redundant system's channels (None in a single-channel run).
    channels: Option<ChannelPorts>,
}

/// What the supervisor records of a redundant run beyond the single-channel samples.
struct ChannelPorts {
    sensors_b: Subscriber<SensorFrame>,
    sensors_b_mark: u64,
    commands: [Subscriber<ActuatorCommand>; 2],
    cross_links: [Subscriber<bus_types::CrossLink>; 2],
}

impl ChannelPorts {
    fn open(bus: &Bus, t: &Topology) -> anyhow::Result<Option<Self>> {
        if !t.is_redundant() {
            return Ok(None);
        }
        use crate::topology::CHANNELS;
        let topic = |name: &str, k: Service| bus_types::services::Topic::under(name, k);
        Ok(Some(Self {
            sensors_b: bus.subscriber(topic("b", Service::Sensors))?,
            sensors_b_mark: 0,
            commands: [
                bus.subscriber(topic(CHANNELS[0].0, Service::Actuators))?,
                bus.subscriber(topic(CHANNELS[1].0, Service::Actuators))?,
            ],
            cross_links: [
                bus.subscriber(topic(CHANNELS[0].0, Service::CrossLink))?,
                bus.subscriber(topic(CHANNELS[1].0, Service::CrossLink))?,
            ],
        }))
    }

    fn warm_up(&self) {
        self.sensors_b.warm_up();
        self.commands.iter().for_each(Subscriber::warm_up);
        self.cross_links.iter().for_each(Subscriber::warm_up);
    }

    /// Cycle k of both channels, as the in-process mode records it: channel B's frame as
    /// received (nothing new = an empty sample), each channel's newest command and cross-link
    /// sample of k (the last one it sent), and the channel in command.
    fn record(
        &mut self,
        k: u64,
        window: u64,
        sensors_a: &Received<bus_types::SensorSample>,
    ) -> RedundancyRecord {
        self.sensors_b.poll();
        self.commands.iter_mut().for_each(|s| {
            s.poll();
        });
        self.cross_links.iter_mut().for_each(|s| {
            s.poll();
        });
        // As channel A's frame: with ticks released ahead the plant may already have sent
        // later frames (a window is only used without communication faults).
        let sensors_b = recv(if window > 1 {
            self.sensors_b.find_cycle(k)
        } else {
            self.sensors_b.newest_since(self.sensors_b_mark)
        });
        self.sensors_b_mark = self.sensors_b.arrivals();
        let commands = [0, 1].map(|c| recv(self.commands[c].find_cycle(k)));
        let cross_links = [0, 1].map(|c| recv(self.cross_links[c].find_cycle(k)));
        let connected = [sensors_a, &sensors_b].map(|s| {
            s.sample.payload.actuator_status & bus_types::actuator_status::WINDING_CONNECTED != 0
        });
        let in_command = crate::participant::redundant::arbitrated(
            [&commands[0].sample.payload, &commands[1].sample.payload],
            connected,
        );
        RedundancyRecord {
            sensors_b,
            commands,
            cross_links,
            in_command: in_command as u8,
        }
    }
}

impl Ports {
    fn open(bus: &Bus, t: &Topology) -> anyhow::Result<Self> {
        let plant = &t.participants()[t
            .index_of_role(Role::Plant)
            .ok_or_else(|| anyhow::anyhow!("no plant"))?];
        let driver = &t.participants()[t
            .index_of_role(Role::Driver)
            .ok_or_else(|| anyhow::anyhow!("no driver"))?];
        let (_, act) = t
            .commanding()
            .ok_or_else(|| anyhow::anyhow!("the plant applies no ECU's commands"))?;
        let own = |p: &crate::topology::Participant, k: Service| {
            p.output(k).cloned().unwrap_or_else(|| k.into())
        };
        let p = Ports {
            tick_pub: bus.publisher(Service::Tick, true)?,
            tick_seal: Sealer::default(),
            timing_sub: bus.subscriber(Service::Timing)?,
            timing_mark: 0,
            driver_sub: bus.subscriber(own(driver, Service::Driver))?,
            sensors_sub: bus.subscriber(own(plant, Service::Sensors))?,
            sensor_mark: 0,
            act_sub: bus.subscriber(act.clone())?,
            shadow_subs: t
                .shadows()
                .iter()
                .take(MAX_SHADOWS)
                .map(|(_, topic)| bus.subscriber((*topic).clone()))
                .collect::<Result<_, _>>()?,
            truth_sub: bus.subscriber(own(plant, Service::Truth))?,
            channels: ChannelPorts::open(bus, t)?,
        };
        Ok(p)
    }

    /// Connects every port to the peers that exist now (after all participants are ready).
    fn warm_up(&self) {
        self.driver_sub.warm_up();
        self.sensors_sub.warm_up();
        self.act_sub.warm_up();
        self.truth_sub.warm_up();
        self.timing_sub.warm_up();
        for s in &self.shadow_subs {
            s.warm_up();
        }
        if let Some(c) = &self.channels {
            c.warm_up();
        }
        self.tick_pub.warm_up();
    }

    /// The ready records that arrived since the last look.
    fn ready_records(&mut self) -> Vec<ReadyRecord> {
        self.timing_sub.poll();
        let out = self
            .timing_sub
            .since(self.timing_mark)
            .filter(|a| a.sample.payload.cycle == READY_CYCLE && a.sample.checksum_ok())
            .filter_map(|a| ReadyRecord::of(&a.sample.payload))
            .collect();
        self.timing_mark = self.timing_sub.arrivals();
        out
    }
}

/// A tick on the bus, kept until its cycle is collected.
struct Released {
    tick: Tick,
    sample: bus_types::TickSample,
    edges: crate::faults::FaultEdges,
}

/// The state of one lockstep or realtime run.
struct Run<'a> {
    sc: &'a Scenario,
    opts: &'a RunOptions,
    topology: &'a Topology,
    mode: Mode,
    realtime: bool,
    period_ns: u64,
    /// Participants' input waits (spin, then block in slices).
    wait: WaitPolicy,
    /// The supervisor's own waits (no spinning in realtime: it would take a CPU from the
    /// participants and the host probe it waits for).
    sup_wait: WaitPolicy,
    cycle_timeout_ns: u64,
    /// Ticks released ahead of the cycle being collected (1 = none ahead).
    window: u64,
    /// `timing.cpus` as run (the automatic lockstep pinning resolved).
    cpus: Vec<usize>,
    sink: Sink,
    bus: Bus,
    ports: Ports,
    /// Wakes the supervisor when a timing record arrives.
    timing_waker: Waker,
    launcher: &'a mut dyn Launcher,
    /// The scenario as run, which every participant reads.
    scenario_file: TempFile,
    scenario_dir: PathBuf,
    prefix: RunPrefix,
    /// Process handles in record order; None for attached participants.
    procs: Vec<Option<Box<dyn Running>>>,
    ticker: Ticker,
    /// The in-run host probes (realtime, `timing.host_probe`).
    probes: Option<HostProbes>,
    /// CPUs the probes measure (the timing.csv columns' order).
    probe_cpus: Vec<usize>,
    /// The pre-run baseline (realtime, `timing.host_baseline_pre_s` > 0).
    host_pre: Option<HostSamples>,
    /// The PM QoS request of the run (realtime, `timing.cpu_dma_latency_us`).
    _dma_latency: Option<crate::rt::CpuDmaLatency>,
    timing_label: Option<String>,
    injector: ProcessFaultInjector,
    released: [Option<Released>; W],
    /// Timing records that arrived, by cycle slot and participant, with their publish time.
    records: [[Option<(TimingRecord, u64)>; MAX_PARTICIPANTS]; W],
    published: u64,
    /// Realtime: the first cycle of which a participant sent no record, since its last one.
    silent_since: [Option<u64>; MAX_PARTICIPANTS],
    /// Realtime: when a record of each participant last arrived (any cycle, late ones too)
    /// \[ns\]; silence for `timing.hang_timeout_ms` is a hang.
    last_heard_ns: [u64; MAX_PARTICIPANTS],
    /// `timing.hang_timeout_ms` \[ns\].
    hang_timeout_ns: u64,
    abort: Option<Abort>,
    /// Redundant ECU channels the supervisor found dead without a scheduled fault (a user's
    /// `kill -9`): treated from then on like a scheduled crash under the continue policy.
    lost: Flags,
    /// The next cycle to collect.
    k: u64,
}

fn slot_of(cycle: u64) -> usize {
    (cycle % W as u64) as usize
}

impl<'a> Run<'a> {
    // ---- 1. start -----------------------------------------------------------------------

    fn start(
        sc: &'a Scenario,
        opts: &'a RunOptions,
        mode: Mode,
        launcher: &'a mut dyn Launcher,
        prefix: &RunPrefix,
    ) -> anyhow::Result<Self> {
        let topology = &sc.topology;
        let period_ns = sc.timing.period_ns();
        let realtime = mode == Mode::Realtime;
        let cpus = if !sc.timing.cpus.is_empty() {
            sc.timing.cpus.clone()
        } else if realtime && sc.timing.realtime_pin {
            auto_realtime_cpus()
        } else if !realtime && sc.timing.lockstep_pin {
            auto_lockstep_cpus()
        } else {
            Vec::new()
        };
        let probe_cpus = if realtime && sc.timing.host_probe {
            crate::timing::probe_cpus(&cpus)
        } else {
            Vec::new()
        };
        // Held from before the pre-run probe to the end of the run (dropped with `Run`).
        let mut early_warnings = Vec::new();
        let dma_latency = match u32::try_from(sc.timing.cpu_dma_latency_us) {
            Ok(us) if realtime => match crate::rt::CpuDmaLatency::hold(us) {
                Ok(h) => Some(h),
                Err(e) => {
                    early_warnings.push(format!(
                        "cannot hold /dev/cpu_dma_latency at {us} us ({e}); idle exits may add latency"
                    ));
                    None
                }
            },
            _ => None,
        };
        // Before anything of the run exists: the host as the run will find it.
        let host_pre = if realtime && sc.timing.host_baseline_pre_s > 0.0 {
            HostProbes::measure_for(
                &probe_cpus,
                period_ns,
                Some(sc.timing.probe_priority()),
                sc.timing.host_baseline_pre_s,
            )
            .ok()
        } else {
            None
        };
        let mut sink = Sink::new(sc, opts, mode, &probe_cpus)?;
        sink.warnings.extend(early_warnings);
        let mut bus = Bus::new(prefix, "supervisor")?;
        bus.set_conditional_notify(!realtime);
        bus.set_foreign_peers(topology.has_foreign());
        let ports = Ports::open(&bus, topology)?;
        let timing_waker = bus.waker(Service::Timing)?;
        let scenario_dir = sc
            .scenario_dir
            .clone()
            .or_else(|| sc.path.parent().map(std::path::Path::to_path_buf))
            .map(|d| std::fs::canonicalize(&d).unwrap_or(d))
            .unwrap_or_else(|| PathBuf::from("."));
        let scenario_file =
            TempFile(std::env::temp_dir().join(format!("{}scenario.toml", prefix.as_str())));
        std::fs::write(
            &scenario_file.0,
            sc.as_run_by_participants(mode, &cpus, &scenario_dir),
        )?;
        let wait = WaitPolicy {
            spin_ns: sc.timing.spin_us * 1000,
            slice_ns: crate::participant::shell::WAIT_SLICE_NS,
        };
        let mut run = Run {
            sc,
            opts,
            topology,
            mode,
            realtime,
            period_ns,
            wait,
            sup_wait: if realtime {
                WaitPolicy { spin_ns: 0, ..wait }
            } else {
                wait
            },
            cycle_timeout_ns: (sc.timing.cycle_timeout_s * 1e9) as u64,
            window: lockstep_window(sc, mode),
            cpus,
            injector: ProcessFaultInjector::new(sink.schedule()),
            sink,
            bus,
            ports,
            timing_waker,
            launcher,
            scenario_file,
            scenario_dir,
            prefix: prefix.clone(),
            procs: Vec::new(),
            ticker: Ticker::starting_in(0, period_ns),
            probes: None,
            probe_cpus,
            host_pre,
            _dma_latency: dma_latency,
            timing_label: None,
            released: Default::default(),
            records: Default::default(),
            published: 0,
            silent_since: [None; MAX_PARTICIPANTS],
            last_heard_ns: [0; MAX_PARTICIPANTS],
            hang_timeout_ns: (sc.timing.hang_timeout_ms * 1e6) as u64,
            abort: None,
            lost: [false; MAX_PARTICIPANTS],
            k: 0,
        };
        for i in 0..topology.len() {
            let p = &topology.participants()[i];
            let proc = if p.start == Start::Attach {
                run.print_attach(i);
                None
            } else {
                Some(run.launch(i)?)
            };
            if let Some(argv) = proc.as_ref().and_then(|p| p.command_line()) {
                run.sink.participants[i] = super::sink::participant_entry(p, Some(argv));
            }
            run.procs.push(proc);
        }
        run.connect();
        Ok(run)
    }

    fn shell_options(&self, i: usize) -> ShellOptions {
        // The options the participant computes itself from the file (one function on both
        // sides), but with the resolved CPUs this process wrote into that file.
        let mut sc = self.sc.clone();
        sc.timing.cpus.clone_from(&self.cpus);
        ShellOptions::resolve(
            &sc,
            &self.topology.participants()[i],
            self.mode,
            self.prefix.clone(),
            std::process::id() as i32,
        )
    }

    fn launch(&mut self, i: usize) -> anyhow::Result<Box<dyn Running>> {
        let opts = self.shell_options(i);
        self.launcher.launch(
            &opts,
            LaunchFiles {
                scenario: &self.scenario_file.0,
                scenario_dir: &self.scenario_dir,
            },
        )
    }

    /// Attach mode: says how to start participant `i` (always, even with `-q`: the user must
    /// act).
    fn print_attach(&self, i: usize) {
        let p = &self.topology.participants()[i];
        let exe = std::env::current_exe().unwrap_or_else(|_| PathBuf::from("sbw"));
        let cmd = builtin_command(&exe, p, self.prefix.as_str(), &self.scenario_file.0);
        let how = if p.role == Role::Custom {
            String::new()
        } else {
            format!(
                "\n  built in:   {}\n  or your own program with the same prefix, name and code (docs/participants.md)",
                cmd.join(" ")
            )
        };
        eprintln!(
            "waiting up to {} s for participant `{}` (role {}, code {}) to connect: prefix {}, scenario {}{how}",
            self.sc.timing.connect_timeout_s,
            p.name,
            p.role.name(),
            p.code,
            self.prefix.as_str(),
            self.scenario_file.0.display(),
        );
    }

    /// Waits for every participant's ready record; sets the abort when one never comes,
    /// dies first, or speaks another contract.
    fn connect(&mut self) {
        let n = self.topology.len();
        let mut ready = [false; MAX_PARTICIPANTS];
        let mut refused: Option<(usize, String)> = None;
        let mut died: Option<(usize, String)> = None;
        let deadline = now_ns().saturating_add(secs_to_ns(self.sc.timing.connect_timeout_s));
        let stop = self.opts.stop.clone();
        let stopped = || stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed));
        let topology = self.topology;
        let mut scheduling = [None; MAX_PARTICIPANTS];
        let out = wait_until(
            &self.timing_waker,
            self.wait,
            deadline,
            || {
                for r in self.ports.ready_records() {
                    if let Some(i) = topology.index_of_code(r.participant) {
                        match r.mismatch() {
                            None => {
                                ready[i] = true;
                                scheduling[i] = r.scheduling;
                            }
                            Some(why) => refused = Some((i, why)),
                        }
                    }
                }
                refused.is_some() || ready[..n].iter().all(|r| *r)
            },
            || {
                if stopped() {
                    return false;
                }
                died = first_death(&mut self.procs, [false; MAX_PARTICIPANTS]);
                died.is_none()
            },
        );
        // What each participant's own thread obtained (summary.json `participants`).
        for (entry, s) in self.sink.participants.iter_mut().zip(scheduling) {
            if let Some(obj) = entry.as_object_mut() {
                obj.insert(
                    "scheduling".into(),
                    s.map_or(serde_json::Value::Null, |s| {
                        serde_json::json!({
                            "fifo_priority": s.fifo_priority,
                            "memory_locked": s.memory_locked,
                            "cpu": s.cpu,
                        })
                    }),
                );
            }
        }
        let name = |i: usize| topology.participants()[i].name.clone();
        self.abort = if let Some((i, why)) = refused {
            Some(Abort::of(&name(i), None, AbortCause::Refused { why }))
        } else if out == WaitOutcome::Ready {
            None
        } else if stopped() {
            Some(Abort::anonymous(None, AbortCause::Interrupted))
        } else if let Some((i, how)) = died {
            Some(Abort::of(
                &name(i),
                None,
                AbortCause::DiedBeforeConnect { how },
            ))
        } else {
            Some(Abort {
                participants: (0..n).filter(|i| !ready[*i]).map(name).collect(),
                cycle: None,
                cause: AbortCause::NotConnected {
                    timeout_s: self.sc.timing.connect_timeout_s,
                },
            })
        };
    }

    /// Scheduling of the supervisor thread, the host probe, the clock.
    fn set_up_timing(&mut self) {
        let lead_ns = (20 * self.period_ns).max(20_000_000);
        // mlockall of this process (realtime) can take tens of ms: the schedule starts after
        // it, or its first cycles would be late before they began.
        if !self.realtime {
            let cpu = self.cpus.first().copied();
            if self.sc.timing.lockstep_priority.is_some() || cpu.is_some() {
                let st = crate::rt::apply(&RtRequest {
                    fifo_priority: self.sc.timing.lockstep_priority,
                    cpu,
                    ..RtRequest::default()
                });
                self.sink.warnings.extend(st.warnings);
            }
        } else {
            crate::rt::minimise_timer_slack();
            let st = crate::rt::apply(&RtRequest {
                fifo_priority: self.sc.timing.supervisor_fifo(),
                lock_memory: self.sc.timing.lock_memory,
                cpu: self.cpus.first().copied(),
            });
            for w in &st.warnings {
                if !self.opts.quiet {
                    eprintln!("warning: {w}");
                }
                self.sink.warnings.push(w.clone());
            }
            self.timing_label = Some(crate::doctor::run_label(&st));
            self.ticker = Ticker::starting_in(lead_ns, self.period_ns);
            if self.sc.timing.host_probe {
                // Half a period out of phase with the releases: the probes measure the host,
                // not its competition with the participants at the release instant.
                let t0 = self.ticker.t0_ns + self.period_ns / 2;
                self.probes = HostProbes::start(
                    &self.probe_cpus,
                    t0,
                    self.period_ns,
                    Some(self.sc.timing.probe_priority()),
                )
                .ok();
            }
        }
        if !self.realtime {
            self.ticker = Ticker::starting_in(lead_ns, self.period_ns);
        }
        self.ports.warm_up();
        self.last_heard_ns = [now_ns(); MAX_PARTICIPANTS];
        self.sink.start_clock();
    }

    // ---- 2. and 3. the cycles -----------------------------------------------------------

    fn cycles(&mut self) -> anyhow::Result<()> {
        let n = self.sc.cycles();
        while self.abort.is_none() && self.k < n {
            let resume_pids = self.process_faults();
            if self.abort.is_some() {
                break;
            }
            self.release(n)?;
            for pid in resume_pids.iter().flatten() {
                crate::faults::send_signal(*pid, libc::SIGCONT);
            }
            self.collect()?;
            if self.abort.is_none() {
                self.k += 1;
            }
        }
        Ok(())
    }

    /// Process faults due at this cycle. A resume (SIGCONT) waits until this cycle's tick is
    /// on the bus (returned here, sent after the release): the resumed shell then finds its
    /// backlog ending in tick k and resynchronises to it, instead of racing the release and
    /// replaying cycle k-1 (see `Common::next_tick`).
    fn process_faults(&mut self) -> [Option<i32>; MAX_PARTICIPANTS] {
        let k = self.k;
        let mut resume_pids = [None; MAX_PARTICIPANTS];
        if k == 0 || self.injector.is_empty() {
            return resume_pids;
        }
        let topology = self.topology;
        let procs = &self.procs;
        let actions = self.injector.on_cycle(
            k,
            |p| {
                topology
                    .index_of_code(p)
                    .and_then(|i| procs[i].as_ref().and_then(|r| r.pid()))
            },
            |pid, sig| {
                if sig == libc::SIGCONT {
                    if let Some(slot) = resume_pids.iter_mut().find(|s| s.is_none()) {
                        *slot = Some(pid);
                        return pid > 0;
                    }
                }
                crate::faults::send_signal(pid, sig)
            },
        );
        for a in actions.iter() {
            let ProcessRequest::Restart(p) = a.request else {
                continue;
            };
            let Some(i) = topology.index_of_code(p) else {
                continue;
            };
            if let Some(mut old) = self.procs[i].take() {
                old.kill();
            }
            self.bus.cleanup_dead_nodes();
            let restarted = self.launch(i).and_then(|proc| {
                self.procs[i] = Some(proc);
                self.wait_ready(p).map_err(|e| anyhow::anyhow!(e))
            });
            // Nobody had a tick to answer while this thread restarted the process.
            self.last_heard_ns = [now_ns(); MAX_PARTICIPANTS];
            if let Err(e) = restarted {
                self.abort = Some(Abort::of(
                    &topology.participants()[i].name,
                    Some(k),
                    AbortCause::RestartFailed {
                        detail: format!("{e:#}"),
                    },
                ));
                break;
            }
        }
        resume_pids
    }

    /// Waits for the ready record of one (restarted) participant.
    fn wait_ready(&mut self, code: u32) -> Result<(), String> {
        let mut ok = false;
        let deadline = now_ns().saturating_add(secs_to_ns(self.sc.timing.connect_timeout_s));
        let out = wait_until(
            &self.timing_waker,
            self.wait,
            deadline,
            || {
                ok |= self
                    .ports
                    .ready_records()
                    .iter()
                    .any(|r| r.participant == code);
                ok
            },
            || true,
        );
        if out == WaitOutcome::Ready {
            Ok(())
        } else {
            Err("no ready signal".into())
        }
    }

    /// Puts tick k (and, in a lockstep window, the ones after it) on the bus.
    fn release(&mut self, n: u64) -> anyhow::Result<()> {
        while self.published < n.min(self.k + self.window) {
            let k = self.published;
            let mut tick = Tick::step(k, self.period_ns);
            if self.realtime {
                tick.release_time_ns = self.ticker.release_ns(k);
            }
            let edges = self.sink.schedule().fill_tick(&mut tick);
            self.mark_lost(&mut tick);
            let mut s = self
                .ports
                .tick_seal
                .seal(ParticipantId::Supervisor, k, tick);
            self.ports.tick_pub.send(&mut s)?;
            self.ports.tick_pub.notify();
            self.released[slot_of(k)] = Some(Released {
                tick,
                sample: s,
                edges,
            });
            self.published += 1;
        }
        Ok(())
    }

    /// Adds a crash slot to `tick` for each lost channel, so that nobody waits for it (the
    /// same as a scheduled crash: its consumers take its silence as given).
    fn mark_lost(&self, tick: &mut Tick) {
        for (i, p) in self.topology.participants().iter().enumerate() {
            let n = tick.active_faults as usize;
            if self.lost[i] && n < bus_types::MAX_ACTIVE_FAULTS {
                tick.faults[n] = bus_types::FaultSlot {
                    kind: FaultKind::ProcessCrash.code(),
                    target: p.code,
                    schedule_index: u32::MAX,
                    start_cycle: tick.cycle,
                    ..Default::default()
                };
                tick.active_faults += 1;
            }
        }
    }

    /// A participant died without a scheduled fault: in a redundant run a channel whose
    /// partner still runs is lost and the run goes on (true); anything else ends it.
    fn survive_death(&mut self, i: usize, how: &str) -> bool {
        let t = self.topology;
        let is_channel = t.is_redundant() && t.participants()[i].role == Role::Ecu;
        let partner_alive =
            (0..t.len()).any(|j| j != i && t.participants()[j].role == Role::Ecu && !self.lost[j]);
        if !(is_channel && partner_alive) {
            return false;
        }
        self.lost[i] = true;
        self.sink
            .channel_lost(&t.participants()[i].name, self.k, how);
        true
    }

    /// True when every ECU channel of a redundant run is lost or stopped in this cycle.
    fn channels_lost(&self, excluded: &Flags) -> bool {
        let t = self.topology;
        t.is_redundant()
            && (0..t.len())
                .filter(|i| t.participants()[*i].role == Role::Ecu)
                .all(|i| excluded[i] || self.lost[i])
    }

    /// Waits for cycle k's timing records, decides about deaths, hangs and misses, and hands
    /// the cycle to the recorder.
    fn collect(&mut self) -> anyhow::Result<()> {
        let k = self.k;
        let Some(Released {
            tick,
            sample: tick_sample,
            edges,
        }) = self.released[slot_of(k)].take()
        else {
            unreachable!("tick {k} was released before it is collected");
        };
        self.sink.fault_edges(k, edges);
        let topology = self.topology;
        let n = topology.len();
        let injector = &self.injector;
        let mut excluded = excluded_by_faults(&tick, topology, |p| injector.policy_for(p, k));
        for (e, l) in excluded.iter_mut().zip(self.lost) {
            *e |= l;
        }
        if self.channels_lost(&excluded) {
            let names = (0..n)
                .filter(|i| topology.participants()[*i].role == Role::Ecu)
                .map(|i| topology.participants()[i].name.clone())
                .collect();
            self.abort = Some(Abort {
                participants: names,
                cycle: Some(k),
                cause: AbortCause::ChannelsLost,
            });
            return Ok(());
        }
        let deadline = if self.realtime {
            self.ticker.deadline_ns(k)
        } else {
            now_ns().saturating_add(self.cycle_timeout_ns)
        };
        let stop = self.opts.stop.clone();
        let stopped = || stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed));
        let check_deaths = !self.realtime || k.is_multiple_of(64);
        // Realtime: when cycle k's records are not all in by `ahead_at`, tick k+1 goes out
        // then, so that a late participant does not make everyone late for k+1 (each sleeps
        // to its own release; a tick that came at the release instant would wake them by
        // data instead, late). Not with process faults, whose signals go out at the release.
        let mut ahead_at = (self.realtime
            && self.window == 1
            && self.injector.is_empty()
            && self.sc.timing.release_ahead)
            .then(|| self.ticker.release_ns(k + 1) - self.period_ns / 5);
        let (out, died) = loop {
            let published = self.published;
            let mut died: Option<(usize, String)> = None;
            let wait_end = ahead_at.map_or(deadline, |a| a.min(deadline));
            let out = wait_until(
                &self.timing_waker,
                self.sup_wait,
                wait_end,
                || {
                    let sub = &mut self.ports.timing_sub;
                    sub.poll();
                    for a in sub.since(self.ports.timing_mark) {
                        let r = a.sample.payload;
                        // Heard at its publish time (the sender's clock read as it sent), not at
                        // our receipt: a pause of this thread (a restart, a stall) is no silence.
                        if a.sample.checksum_ok() {
                            if let Some(i) = topology.index_of_code(r.participant) {
                                let sent = a.sample.stamp.publish_time_ns;
                                self.last_heard_ns[i] = self.last_heard_ns[i].max(sent);
                            }
                        }
                        // Late records (of cycles already closed) are ignored: in realtime
                        // they were deadline misses.
                        if (k..published).contains(&r.cycle) && a.sample.checksum_ok() {
                            if let Some(i) = topology.index_of_code(r.participant) {
                                // Kept with its publish stamp: whether the participant made
                                // its deadline does not depend on when this thread looked
                                // (a stall of the supervisor is not a miss of the plant).
                                let sent = a.sample.stamp.publish_time_ns;
                                self.records[slot_of(r.cycle)][i] = Some((r, sent));
                            }
                        }
                    }
                    self.ports.timing_mark = sub.arrivals();
                    let slots = &self.records[slot_of(k)];
                    (0..n).all(|i| excluded[i] || slots[i].is_some())
                },
                || {
                    if stopped() {
                        return false;
                    }
                    if check_deaths {
                        died = first_death(&mut self.procs, excluded);
                    }
                    died.is_none()
                },
            );
            if out == WaitOutcome::Deadline && wait_end < deadline {
                ahead_at = None;
                let n_cycles = self.sc.cycles();
                if k + 1 < n_cycles {
                    self.window = 2;
                    let released = self.release(n_cycles);
                    self.window = 1;
                    released?;
                }
                continue;
            }
            // A redundant channel that died unscheduled is lost, not the end of the run: wait on
            // for the others.
            match died.take() {
                Some((i, how)) if self.survive_death(i, &how) => excluded[i] = true,
                other => break (out, other),
            }
        };
        let slots = std::mem::take(&mut self.records[slot_of(k)]);
        for i in 0..n {
            if excluded[i] && slots[i].is_none() {
                let code = topology.participants()[i].code;
                let policy = self.injector.policy_for(code, k);
                if policy != FailurePolicy::Abort {
                    self.sink.output_missing(code, policy, k);
                }
            }
        }
        let name = |i: usize| topology.participants()[i].name.clone();
        match out {
            WaitOutcome::Ready => {}
            WaitOutcome::Aborted => {
                self.abort = Some(match died {
                    Some((i, how)) => Abort::of(&name(i), Some(k), AbortCause::Died { how }),
                    None => Abort::anonymous(Some(k), AbortCause::Interrupted),
                });
                return Ok(());
            }
            WaitOutcome::Deadline => {
                if let Some((i, how)) = first_death(&mut self.procs, excluded) {
                    if !self.survive_death(i, &how) {
                        self.abort = Some(Abort::of(&name(i), Some(k), AbortCause::Died { how }));
                        return Ok(());
                    }
                }
                if !self.realtime {
                    let silent = self.hung_in_lockstep(&slots, &excluded);
                    self.abort = Some(Abort {
                        participants: (0..n).filter(|i| silent[*i]).map(name).collect(),
                        cycle: Some(k),
                        cause: AbortCause::Hung {
                            timeout_s: self.sc.timing.cycle_timeout_s,
                        },
                    });
                    return Ok(());
                }
            }
        }
        let mut missed = [false; MAX_PARTICIPANTS];
        let mut hung: Option<Abort> = None;
        if self.realtime {
            for i in 0..n {
                missed[i] = !excluded[i] && slots[i].is_none_or(|(_, t)| t > deadline);
                // No record at all, not even a late one, for `timing.hang_timeout_ms` of
                // wall time: the participant hangs; the failure policy (abort) applies as in
                // lockstep. A participant excluded by a process fault is not waited for.
                if excluded[i] {
                    self.last_heard_ns[i] = now_ns();
                }
                if slots[i].is_some() || excluded[i] {
                    self.silent_since[i] = None;
                } else {
                    let first = *self.silent_since[i].get_or_insert(k);
                    let quiet = now_ns().saturating_sub(self.last_heard_ns[i]);
                    if hung.is_none() && quiet > self.hang_timeout_ns {
                        hung = Some(Abort::of(
                            &name(i),
                            Some(k),
                            AbortCause::Silent {
                                first,
                                timeout_s: self.sc.timing.hang_timeout_ms * 1e-3,
                            },
                        ));
                    }
                }
            }
        }
        let rec = self.cycle_record(tick_sample, &slots, &missed);
        if let Some(r) = self.sink.push(&rec) {
            let plant = topology
                .index_of_role(Role::Plant)
                .map_or("plant".to_string(), name);
            self.abort = Some(Abort::of(&plant, Some(k), AbortCause::PlantState(r)));
            return Ok(());
        }
        self.abort = hung;
        Ok(())
    }

    /// Which participants hang in a lockstep cycle without all records: the silent ones,
    /// except those only waiting for another. A plant that has published its truth is only
    /// waiting for the ECU's command; an ECU whose plant has not published is only waiting
    /// for the plant.
    fn hung_in_lockstep(
        &mut self,
        slots: &[Option<(TimingRecord, u64)>; MAX_PARTICIPANTS],
        excluded: &Flags,
    ) -> Flags {
        let t = self.topology;
        let mut silent = [false; MAX_PARTICIPANTS];
        for (i, s) in silent.iter_mut().enumerate().take(t.len()) {
            *s = !excluded[i] && slots[i].is_none();
        }
        let Some(plant) = t.index_of_role(Role::Plant) else {
            return silent;
        };
        let ecus: Vec<usize> = (0..t.len())
            .filter(|i| t.participants()[*i].role == Role::Ecu)
            .collect();
        if silent[plant] && ecus.iter().any(|e| silent[*e]) {
            self.ports.truth_sub.poll();
            if self.ports.truth_sub.find_cycle(self.k).is_some() {
                silent[plant] = false;
            } else {
                for e in ecus {
                    silent[e] = false;
                }
            }
        }
        silent
    }

    /// The recorder's view of cycle k.
    fn cycle_record(
        &mut self,
        tick: bus_types::TickSample,
        slots: &[Option<(TimingRecord, u64)>; MAX_PARTICIPANTS],
        missed: &Flags,
    ) -> CycleRecord {
        let k = self.k;
        let p = &mut self.ports;
        p.driver_sub.poll();
        p.sensors_sub.poll();
        p.act_sub.poll();
        p.truth_sub.poll();
        for s in &mut p.shadow_subs {
            s.poll();
        }
        // Sensors are recorded as the ECU received them: nothing new (a lost frame) stays
        // an empty sample, exactly as in the in-process mode. With ticks released ahead
        // the plant may already have published later frames; a window is only used
        // without communication faults, where cycle k's frame is the one stamped k.
        let sensors = if self.window > 1 {
            p.sensors_sub.find_cycle(k)
        } else {
            p.sensors_sub.newest_since(p.sensor_mark)
        };
        // A driver, ECU or plant output that missed its deadline is recorded as the newest
        // earlier one: that is what its consumer used, and its stamp (actuators_cycle
        // column) shows the age. Recording zeros instead would invent a vehicle at rest.
        let latest =
            |s: &Subscriber<ActuatorCommand>| recv(s.find_cycle(k).or_else(|| s.newest_up_to(k)));
        let mut shadows = [Received::default(); MAX_SHADOWS];
        for (r, s) in shadows.iter_mut().zip(&p.shadow_subs) {
            *r = latest(s);
        }
        let mut host_cpu_wake_latency_ns = [0; crate::rows::MAX_HOST_PROBES];
        let host_wake_latency_ns = self
            .probes
            .as_ref()
            .map_or(0, |p| p.latest_ns(&mut host_cpu_wake_latency_ns));
        let mut timing = [TimingRecord::default(); MAX_PARTICIPANTS];
        for (i, t) in timing.iter_mut().enumerate().take(self.topology.len()) {
            *t = slots[i].map(|s| s.0).unwrap_or(TimingRecord {
                cycle: k,
                participant: self.topology.participants()[i].code,
                ..Default::default()
            });
            // What the supervisor saw (a late or missing record) is a miss in timing.csv too.
            if missed[i] {
                t.flags |= bus_types::TimingFlag::DeadlineMiss.code();
            }
        }
        let sensors = recv(sensors);
        let mut actuators = latest(&p.act_sub);
        let redundancy = match &mut p.channels {
            Some(c) => {
                let r = c.record(k, self.window, &sensors);
                actuators = r.commands[usize::from(r.in_command)];
                r
            }
            None => RedundancyRecord::default(),
        };
        let rec = CycleRecord {
            tick,
            driver: recv(
                p.driver_sub
                    .find_cycle(k)
                    .or_else(|| p.driver_sub.newest_up_to(k)),
            ),
            sensors,
            actuators,
            truth: recv(
                p.truth_sub
                    .find_cycle(k)
                    .or_else(|| p.truth_sub.newest_up_to(k)),
            ),
            shadows,
            timing,
            host_wake_latency_ns,
            host_cpu_wake_latency_ns,
            redundancy,
        };
        p.sensor_mark = p.sensors_sub.arrivals();
        rec
    }

    // ---- 4. stop ------------------------------------------------------------------------

    fn stop(mut self) -> anyhow::Result<RunOutcome> {
        let k = self.k;
        let mut stop_tick = Tick {
            cycle: k,
            command: TickCommand::Stop.code(),
            period_ns: self.period_ns,
            ..Default::default()
        };
        stop_tick.time_s = k as f64 * self.period_ns as f64 * 1e-9;
        let mut s = self
            .ports
            .tick_seal
            .seal(ParticipantId::Supervisor, k, stop_tick);
        let _ = self.ports.tick_pub.send(&mut s);
        self.ports.tick_pub.notify();
        // One second in all for a clean exit on the Stop tick, then SIGTERM, then SIGKILL (a
        // stopped or hung participant answers neither).
        let mut exits = vec![ParticipantExit::NotWatched; self.procs.len()];
        // A participant the run found hung cannot answer the Stop tick: end it now rather
        // than after the grace below.
        if let Some(a) = &self.abort {
            if matches!(a.cause, AbortCause::Hung { .. } | AbortCause::Silent { .. }) {
                for (i, p) in self.procs.iter_mut().enumerate() {
                    let hung = a
                        .participants
                        .contains(&self.topology.participants()[i].name);
                    if let (Some(p), true) = (p, hung) {
                        p.kill();
                        exits[i] = ParticipantExit::Killed;
                    }
                }
            }
        }
        let grace_end = std::time::Instant::now() + Duration::from_secs(1);
        for (p, e) in self.procs.iter_mut().zip(exits.iter_mut()) {
            let Some(p) = p else { continue };
            if *e == ParticipantExit::Killed {
                continue;
            }
            let left = grace_end.saturating_duration_since(std::time::Instant::now());
            *e = if p.wait_exit(left) {
                ParticipantExit::OnStop
            } else {
                p.terminate();
                ParticipantExit::Terminated
            };
        }
        for (p, e) in self.procs.iter_mut().zip(exits.iter_mut()) {
            let Some(p) = p else { continue };
            if !p.wait_exit(Duration::from_millis(300)) {
                p.kill();
                *e = ParticipantExit::Killed;
            }
        }
        if !self.cpus.is_empty() {
            // This thread may run further work (campaign jobs, tests): undo its pin.
            crate::rt::allow_all_cpus();
        }
        let host = self.probes.take().map(HostProbes::finish);
        self.bus.cleanup_dead_nodes();
        let cpus: Vec<Option<usize>> = (0..self.topology.len())
            .map(|i| self.shell_options(i).rt.cpu)
            .collect();
        let mut out = self.sink.finish(
            self.abort,
            host.as_ref(),
            self.host_pre.as_ref(),
            &cpus,
            self.timing_label,
        )?;
        out.exits = exits;
        Ok(out)
    }
}

fn recv<T: bus_types::Payload>(
    a: Option<&transport::Arrival<T>>,
) -> Received<bus_types::Sample<T>> {
    match a {
        Some(a) => Received::checked(a.sample, a.receive_time_ns),
        None => Received::default(),
    }
}

/// Seconds (validated finite and positive at load) as nanoseconds, saturating.
fn secs_to_ns(s: f64) -> u64 {
    if s.is_finite() && s > 0.0 {
        (s * 1e9).min(u64::MAX as f64) as u64
    } else {
        0
    }
}

/// `timing.cpus` of a lockstep run that names none (see `timing.lockstep_pin`): supervisor
/// and ECU on the CPU this thread runs on, plant and driver on the next CPU it may use.
/// Nothing when this thread may use only one CPU (`taskset`, a cgroup): the user chose.
/// Concurrent runs (campaign jobs) start on different CPUs and so spread over a larger machine.
/// Realtime without `timing.cpus` (`timing.realtime_pin`): the plant and the ECUs on one
/// CPU, the supervisor and the driver on another. The plant and the ECU never run at the same
/// time (the ECU waits for the plant's frame, the plant for the ECU's command), so sharing a
/// CPU costs them nothing, and the ECU then wakes on a CPU whose only other thread is blocked.
fn auto_realtime_cpus() -> Vec<usize> {
    let allowed = crate::rt::allowed_cpus();
    if allowed.len() < 2 {
        return Vec::new();
    }
    let (a, b) = (allowed[0], allowed[1]);
    vec![b, a, a, b]
}

fn auto_lockstep_cpus() -> Vec<usize> {
    let allowed = crate::rt::allowed_cpus();
    if allowed.len() < 2 {
        return Vec::new();
    }
    // SAFETY: sched_getcpu has no preconditions; it returns -1 on failure.
    let here = usize::try_from(unsafe { libc::sched_getcpu() }).unwrap_or(usize::MAX);
    let i = allowed.iter().position(|c| *c == here).unwrap_or(0);
    let (a, b) = (allowed[i], allowed[(i + 1) % allowed.len()]);
    vec![a, b, a, b]
}

/// The first participant (not excluded) that has exited, with how.
fn first_death(procs: &mut [Option<Box<dyn Running>>], excluded: Flags) -> Option<(usize, String)> {
    for (i, p) in procs.iter_mut().enumerate() {
        if excluded[i] {
            continue;
        }
        if let Some(p) = p {
            let pid = p.pid();
            if let Some(how) = p.poll_exit() {
                return Some((
                    i,
                    match pid {
                        Some(pid) => format!("(pid {pid}) {how}"),
                        None => how,
                    },
                ));
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn automatic_lockstep_pinning_uses_two_allowed_cpus_or_none() {
        let allowed = crate::rt::allowed_cpus();
        assert!(!allowed.is_empty());
        let c = auto_lockstep_cpus();
        if allowed.len() >= 2 {
            // Supervisor with the ECU, plant with the driver, on two different CPUs.
            assert_eq!(c.len(), 4);
            assert_ne!(c[0], c[1]);
            assert!(allowed.contains(&c[0]) && allowed.contains(&c[1]), "{c:?}");
            assert_eq!((c[2], c[3]), (c[0], c[1]));
        }
        // A thread that may use a single CPU (taskset) is left alone.
        let one = allowed[0];
        std::thread::spawn(move || {
            assert!(crate::rt::pin_to_cpu(one));
            assert!(auto_lockstep_cpus().is_empty());
        })
        .join()
        .unwrap();
    }

    #[test]
    fn process_faults_exclude_their_target() {
        let t = Topology::default();
        let mut tick = Tick::step(5, 1_000_000);
        tick.active_faults = 1;
        tick.faults[0].kind = FaultKind::ProcessFreeze.code();
        tick.faults[0].target = ParticipantId::Ecu.code();
        let ecu = t.index_of_code(ParticipantId::Ecu.code()).unwrap();
        let ex = excluded_by_faults(&tick, &t, |_| FailurePolicy::Restart);
        assert_eq!(ex.iter().filter(|e| **e).count(), 1);
        assert!(ex[ecu]);
        assert_eq!(
            excluded_by_faults(&tick, &t, |_| FailurePolicy::Abort),
            [false; MAX_PARTICIPANTS]
        );
        tick.faults[0].kind = FaultKind::SensorBias.code();
        assert_eq!(
            excluded_by_faults(&tick, &t, |_| FailurePolicy::Restart),
            [false; MAX_PARTICIPANTS]
        );
    }

    #[test]
    fn seconds_saturate_instead_of_overflowing() {
        assert_eq!(secs_to_ns(1.5), 1_500_000_000);
        assert_eq!(secs_to_ns(1e300), u64::MAX);
        assert_eq!(secs_to_ns(f64::NAN), 0);
    }
}
