//! Process shells: connect a participant node to iceoryx2 and loop over the supervisor's
//! ticks. Used by `sbw plant|ecu|driver` (one process each) and, in tests, by threads.
//!
//! Per cycle a shell waits for the Tick (blocking), in realtime sleeps until the tick's
//! absolute release time (its own `clock_nanosleep`, so its wake latency is the host's timer
//! latency and not the supervisor's hand-off), waits for its inputs of the right cycle
//! (spin, then block), computes, publishes, and reports a [`TimingRecord`].
//!
//! Input waits: in lockstep without a limit other than `hang_timeout` (the supervisor decides
//! about hangs); in realtime until the cycle's input deadline, after which the newest older
//! input is used and the record says so (`InputMissing`). A shell ends on a Stop tick, on
//! SIGTERM, or when its parent (the supervisor) is gone.

use super::{DriverModel, DriverNode, EcuModel, EcuNode, PlantModel, PlantNode, Sealer};
use crate::clock::{now_ns, sleep_until_ns};
use crate::scenario::{Mode, Scenario};
use crate::topology::{Participant, Role};
use anyhow::Context;
use bus_types::services::{RunPrefix, Service, Topic};
use bus_types::transport::{
    wait_until, Bus, Publisher, Subscriber, WaitOutcome, WaitPolicy, Waker,
};
use bus_types::{
    ActuatorCommand, DriverCommand, ParticipantId, PlantTruth, SensorFrame, Tick, TickCommand,
    TimingFlag, TimingRecord,
};
use std::sync::atomic::{AtomicBool, Ordering};

/// Cycle number of the "connected and ready" record each shell sends once at start.
pub use bus_types::contract::READY_CYCLE;

/// Position of a built-in participant in `timing.cpus` (supervisor clock first, probe last);
/// an added participant takes the slot of its role.
fn cpu_slot(role: Role) -> Option<usize> {
    match role {
        Role::Plant => Some(1),
        Role::Ecu => Some(2),
        Role::Driver => Some(3),
        Role::Custom => None,
    }
}

/// Ticks a lockstep run keeps on the bus at once. Realtime: 1 (the clock releases cycles).
/// Lockstep: `timing.lockstep_window`, except
/// - with communication or process faults: a delayed, lost or babbled sample cannot be told
///   apart by its stamp from one of a later cycle, and a process fault must act at an exact
///   cycle boundary, so those runs keep one tick at a time;
/// - with a foreign participant: one tick at a time is the simplest contract to implement;
/// - with more participants than the timing ring holds records of a full window.
pub fn lockstep_window(sc: &Scenario, mode: Mode) -> u64 {
    let faults_need_one = sc
        .fault_schedule()
        .faults()
        .iter()
        .any(|f| f.kind.is_communication() || f.kind.is_process());
    if mode == Mode::Realtime || faults_need_one || sc.topology.has_foreign() {
        return 1;
    }
    let fits = (bus_types::transport::RING / sc.topology.len().max(1)).max(1) as u64;
    u64::from(
        sc.timing
            .lockstep_window
            .clamp(1, crate::engine::MAX_LOCKSTEP_WINDOW),
    )
    .min(fits)
}

/// How a shell runs.
#[derive(Debug, Clone)]
pub struct ShellOptions {
    /// Who this shell is: name, role, code, topics.
    pub participant: Participant,
    /// The run has participants of other programs: wake-ups through iceoryx2 events only.
    pub foreign_peers: bool,
    /// Run prefix (iceoryx2 file prefix and service names).
    pub prefix: RunPrefix,
    /// Realtime or lockstep (inprocess has no shells).
    pub mode: Mode,
    /// Spin-then-block settings for input waits.
    pub wait: WaitPolicy,
    /// Real-time settings of the shell's thread (realtime mode only).
    pub rt: crate::rt::RtRequest,
    /// Longest wait for anything in lockstep before giving up \[ns\].
    pub hang_timeout_ns: u64,
    /// Lockstep: ticks the supervisor releases ahead of the cycle it collects (1..=4). A
    /// backlog of this many unseen ticks means this shell was frozen (see `next_tick`).
    pub lockstep_window: u64,
    /// The supervisor's pid; the shell stops when it disappears (0 = not watched).
    pub parent_pid: i32,
    /// Realtime: wake this long after the cycle's release \[ns\]. The ECU runs with an offset
    /// (a time-triggered schedule), so that it does not compete with the plant and the driver
    /// for the CPU at the release instant and finds the sensor frame already there.
    pub release_offset_ns: u64,
}

impl ShellOptions {
    /// Everything the shell of participant `p` needs, from the scenario as run: the
    /// supervisor computes its launch options with this function and a shell started as
    /// `sbw <role> --scenario F --name N` computes the same ones from the same file.
    pub fn resolve(
        sc: &Scenario,
        p: &Participant,
        mode: Mode,
        prefix: RunPrefix,
        parent_pid: i32,
    ) -> Self {
        let realtime = mode == Mode::Realtime;
        let cpu = p
            .cpu
            .or_else(|| cpu_slot(p.role).and_then(|i| sc.timing.cpus.get(i).copied()));
        let rt = if realtime {
            crate::rt::RtRequest {
                fifo_priority: Some(sc.timing.priority),
                lock_memory: sc.timing.lock_memory,
                cpu,
            }
        } else {
            crate::rt::RtRequest {
                fifo_priority: sc.timing.lockstep_priority,
                cpu,
                ..crate::rt::RtRequest::default()
            }
        };
        ShellOptions {
            participant: p.clone(),
            foreign_peers: sc.topology.has_foreign(),
            prefix,
            mode,
            wait: WaitPolicy {
                spin_ns: sc.timing.spin_us.saturating_mul(1000),
                slice_ns: WAIT_SLICE_NS,
            },
            rt,
            hang_timeout_ns: (sc.timing.cycle_timeout_s * 1e9) as u64,
            lockstep_window: lockstep_window(sc, mode),
            parent_pid,
            release_offset_ns: sc.timing.period_ns() * u64::from(p.offset_pct(&sc.timing)) / 100,
        }
    }
}

/// Longest single block of a wait before the caller's liveness check runs again \[ns\].
pub const WAIT_SLICE_NS: u64 = 20_000_000;

/// Why a shell ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShellExit {
    /// Stop tick received.
    Stopped,
    /// SIGTERM, or the supervisor disappeared.
    Terminated,
}

/// The part every shell shares: tick input, timing output, liveness.
struct Common<'a> {
    bus: Bus,
    /// This participant's code (stamps, timing records).
    me: u32,
    opts: ShellOptions,
    stop: &'a AtomicBool,
    ticks: Subscriber<Tick>,
    /// None: this shell is woken by another topic's event (the ECU in lockstep).
    tick_waker: Option<Waker>,
    timing: Publisher<TimingRecord>,
    timing_seal: Sealer,
    last_tick_index: u64,
    last_cycle: Option<u64>,
    /// Cycles released but never seen by this shell (it was busy): counted, never merged.
    skipped: u64,
    stopping: bool,
}

impl<'a> Common<'a> {
    fn new(opts: &ShellOptions, stop: &'a AtomicBool, tick_wake: bool) -> anyhow::Result<Self> {
        // A supervisor pinned by `timing.cpus` passes its mask on to the processes it starts
        // (restarts, later runs of the same process); each shell pins itself or not.
        crate::rt::allow_all_cpus();
        let me = opts.participant.code;
        let mut bus =
            Bus::new(&opts.prefix, &opts.participant.name).context("connect to the bus")?;
        bus.set_conditional_notify(opts.mode != Mode::Realtime);
        bus.set_foreign_peers(opts.foreign_peers);
        let ticks = bus.subscriber::<Tick>(Service::Tick)?;
        let tick_waker = if tick_wake {
            Some(bus.waker(Service::Tick)?)
        } else {
            None
        };
        let timing = bus.publisher::<TimingRecord>(Service::Timing, true)?;
        Ok(Self {
            bus,
            me,
            opts: opts.clone(),
            stop,
            ticks,
            tick_waker,
            timing,
            timing_seal: Sealer::default(),
            last_tick_index: 0,
            last_cycle: None,
            skipped: 0,
            stopping: false,
        })
    }

    fn alive(&self) -> bool {
        !self.stop.load(Ordering::Relaxed)
            && (self.opts.parent_pid <= 0 || crate::rt::process_alive(self.opts.parent_pid))
    }

    /// Polls the tick topic for a Stop command (checked while waiting for inputs too).
    fn stop_seen(&mut self) -> bool {
        if self.stopping {
            return true;
        }
        self.ticks.poll();
        if let Some(a) = self.ticks.newest() {
            if a.sample.payload.command == TickCommand::Stop.code() {
                self.stopping = true;
            }
        }
        self.stopping
    }

    fn ready(&mut self) -> anyhow::Result<()> {
        let rec = bus_types::contract::ReadyRecord::this_build(self.me).to_timing();
        let mut s = self.timing_seal.seal(self.me, READY_CYCLE, rec);
        self.timing.send(&mut s)?;
        self.timing.notify();
        Ok(())
    }

    /// Waits for the next tick (woken by the tick event, or by `other` when this shell has no
    /// tick listener); None when the run is over for this shell.
    fn next_tick(&mut self, other: Option<&Waker>) -> Option<Tick> {
        let policy = WaitPolicy {
            spin_ns: if self.opts.mode == Mode::Realtime {
                0
            } else {
                self.opts.wait.spin_ns
            },
            ..self.opts.wait
        };
        let last = self.last_tick_index;
        // Lockstep takes every tick in order (the supervisor may release several ahead);
        // realtime takes the newest and counts the ones it never saw as skipped.
        let in_order = self.opts.mode != Mode::Realtime;
        let ticks = &mut self.ticks;
        let stop = self.stop;
        let parent = self.opts.parent_pid;
        let waker = self.tick_waker.as_ref().or(other)?;
        let out = wait_until(
            waker,
            policy,
            u64::MAX,
            || {
                ticks.poll();
                ticks.newest().is_some_and(|a| a.index > last)
            },
            || !stop.load(Ordering::Relaxed) && (parent <= 0 || crate::rt::process_alive(parent)),
        );
        if out != WaitOutcome::Ready {
            return None;
        }
        let newest = *self.ticks.newest()?;
        let a = if in_order {
            let oldest = *self.ticks.since(last).next()?;
            // The supervisor releases at most a window ahead of the cycle it collects, and it
            // collects a cycle only once this shell has done it, unless this shell was
            // excluded (frozen by a process fault, then resumed). A backlog of a whole window
            // means that: the backlog's cycles are closed, so resynchronise to the newest
            // tick instead of replaying them (replayed outputs and timing records of closed
            // cycles would push the current ones out of their consumers' rings).
            let behind = newest
                .sample
                .payload
                .cycle
                .saturating_sub(oldest.sample.payload.cycle);
            if behind >= self.opts.lockstep_window.max(1) {
                newest
            } else {
                oldest
            }
        } else {
            newest
        };
        self.last_tick_index = a.index;
        let tick = a.sample.payload;
        if !a.sample.checksum_ok() || tick.command == TickCommand::Stop.code() {
            self.stopping = true;
            return None;
        }
        if let Some(prev) = self.last_cycle {
            self.skipped += tick.cycle.saturating_sub(prev + 1);
        }
        self.last_cycle = Some(tick.cycle);
        Some(tick)
    }

    /// Tick `cycle` if it is still in this shell's ring (a shell resumed after a freeze
    /// never took the ticks of the cycles it was frozen in, but they were released).
    fn tick_of(&self, cycle: u64) -> Option<Tick> {
        self.ticks.find_cycle(cycle).map(|a| a.sample.payload)
    }

    /// True if a process fault acted on `producer` in cycle `tick.cycle - 1`, whose output
    /// this shell consumes now: a producer frozen then, resumed now, never made that output.
    fn faulted_before(&self, tick: &Tick, producer: ParticipantId) -> bool {
        tick.cycle > 0
            && self
                .tick_of(tick.cycle - 1)
                .is_some_and(|t| producer_faulted(&t, producer))
    }

    /// In realtime sleeps until the release; returns (wake time, wake latency).
    fn wake(&self, tick: &Tick) -> (u64, u64) {
        if self.opts.mode == Mode::Realtime && tick.release_time_ns > 0 {
            let at = tick.release_time_ns + self.opts.release_offset_ns;
            sleep_until_ns(at);
            let w = now_ns();
            (w, w.saturating_sub(at))
        } else {
            (now_ns(), 0)
        }
    }

    /// Deadline for input waits: realtime 90% into the cycle (so this shell's own record
    /// still reaches the supervisor in time), lockstep the hang timeout.
    fn input_deadline(&self, tick: &Tick) -> u64 {
        if self.opts.mode == Mode::Realtime && tick.release_time_ns > 0 {
            tick.release_time_ns + tick.period_ns * 9 / 10
        } else {
            now_ns().saturating_add(self.opts.hang_timeout_ns)
        }
    }

    fn policy(&self) -> WaitPolicy {
        if self.opts.mode == Mode::Realtime {
            // A SCHED_FIFO spinner starves everything below it on its core: spin briefly.
            WaitPolicy {
                spin_ns: self.opts.wait.spin_ns.min(10_000),
                ..self.opts.wait
            }
        } else {
            self.opts.wait
        }
    }

    fn finish(
        &mut self,
        tick: &Tick,
        wake: (u64, u64),
        e2e_ns: u64,
        mut flags: u32,
    ) -> anyhow::Result<()> {
        if let Ok(me) = ParticipantId::try_from(self.me) {
            crate::faults::burn_for_overrun(tick, me);
        }
        let end = now_ns();
        if tick.release_time_ns > 0 && end > tick.release_time_ns + tick.period_ns {
            flags |= TimingFlag::DeadlineMiss.code();
        }
        let rec = TimingRecord {
            cycle: tick.cycle,
            wake_time_ns: wake.0,
            wake_latency_ns: wake.1,
            exec_ns: end.saturating_sub(wake.0),
            e2e_latency_ns: e2e_ns,
            participant: self.me,
            flags,
        };
        let mut s = self.timing_seal.seal(self.me, tick.cycle, rec);
        self.timing.send(&mut s)?;
        self.timing.notify();
        Ok(())
    }
}

/// True if a process fault (freeze, crash, driver loss) acts on `producer` in this tick: its
/// output is not waited for (whatever is there is used), the supervisor decides the rest.
pub fn producer_faulted(tick: &Tick, producer: ParticipantId) -> bool {
    use bus_types::faults::FaultKind;
    tick.faults().iter().any(|f| {
        f.target == producer.code()
            && [
                FaultKind::ProcessFreeze,
                FaultKind::ProcessCrash,
                FaultKind::DriverLoss,
            ]
            .iter()
            .any(|k| k.code() == f.kind)
    })
}

/// Waits for the sample of `cycle` on `sub`; on timeout returns the newest one of an older
/// cycle that arrived after `after` (None if none) and false.
fn wait_input<T: bus_types::Payload>(
    c: &mut Common<'_>,
    sub: &mut Subscriber<T>,
    waker: &Waker,
    cycle: u64,
    deadline: u64,
) -> (Option<bus_types::transport::Arrival<T>>, bool) {
    let policy = c.policy();
    let out = wait_until(
        waker,
        policy,
        deadline,
        || {
            sub.poll();
            sub.find_cycle(cycle).is_some()
        },
        || c.alive() && !c.stop_seen(),
    );
    match out {
        WaitOutcome::Ready => (sub.find_cycle(cycle).copied(), true),
        _ => (sub.newest_up_to(cycle).copied(), false),
    }
}

/// The topic of `kind` participant `p` subscribes (its role's default when not listed).
fn input_topic(p: &Participant, kind: Service) -> Topic {
    p.input(kind).cloned().unwrap_or_else(|| kind.into())
}

/// The topic of `kind` participant `p` publishes.
fn output_topic(p: &Participant, kind: Service) -> Topic {
    p.output(kind).cloned().unwrap_or_else(|| kind.into())
}

fn exit_of(c: &Common<'_>) -> ShellExit {
    if c.stopping {
        ShellExit::Stopped
    } else {
        ShellExit::Terminated
    }
}

fn setup_rt(opts: &ShellOptions) {
    // Realtime always; lockstep only when the scenario asks for a priority (`timing.
    // lockstep_priority`, which keeps a lockstep run fast on a machine busy with other work)
    // or for CPUs (`timing.cpus`).
    if opts.mode == Mode::Realtime || opts.rt.fifo_priority.is_some() || opts.rt.cpu.is_some() {
        crate::rt::minimise_timer_slack();
        let st = crate::rt::apply(&opts.rt);
        for w in &st.warnings {
            eprintln!("warning: {w}");
        }
    }
}

/// The plant's shell.
pub fn run_plant<P: PlantModel>(
    opts: &ShellOptions,
    model: P,
    stop: &AtomicBool,
) -> anyhow::Result<ShellExit> {
    let mut c = Common::new(opts, stop, true)?;
    let me = &opts.participant;
    let driver_topic = input_topic(me, Service::Driver);
    let act_topic = input_topic(me, Service::Actuators);
    let mut driver_in = c.bus.subscriber::<DriverCommand>(driver_topic.clone())?;
    let driver_waker = c.bus.waker(driver_topic)?;
    let mut act_in = c.bus.subscriber::<ActuatorCommand>(act_topic.clone())?;
    let act_waker = c.bus.waker(act_topic)?;
    let mut sensors_out = c
        .bus
        .publisher::<SensorFrame>(output_topic(me, Service::Sensors), true)?;
    // The driver may wait for the truth in every mode: in realtime when the plant is late, in
    // lockstep when the supervisor has released ticks ahead and the driver runs in front.
    let mut truth_out = c
        .bus
        .publisher::<PlantTruth>(output_topic(me, Service::Truth), true)?;
    let mut node = PlantNode::with_code(model, me.code);
    setup_rt(opts);
    c.ready()?;
    let mut prev_tick: Option<Tick> = None;
    let mut last_act_index = 0u64;
    let mut last_driver_index = 0u64;
    while let Some(tick) = c.next_tick(None) {
        if prev_tick.is_none() {
            // Every peer is up once the first tick arrives: connect now, in the lead time
            // before the first release, instead of inside cycle 0.
            c.timing.warm_up();
            sensors_out.warm_up();
            truth_out.warm_up();
            driver_in.warm_up();
            act_in.warm_up();
        }
        let wake = c.wake(&tick);
        let deadline = c.input_deadline(&tick);
        // The command consumed is the driver's of the previous cycle.
        let driver_deadline = if producer_faulted(&tick, ParticipantId::Driver)
            || c.faulted_before(&tick, ParticipantId::Driver)
        {
            0
        } else {
            deadline
        };
        let ecu_deadline = if producer_faulted(&tick, ParticipantId::Ecu) {
            0
        } else {
            deadline
        };
        let mut flags = 0;
        // Resumed after a freeze (a jump over closed cycles): the previous cycle is the one
        // before this tick, whose command the driver sent meanwhile, not the last one done here.
        let before_tick = prev_tick.map(|pt| match tick.cycle.checked_sub(1) {
            Some(before) if before != pt.cycle => c.tick_of(before).unwrap_or(Tick {
                cycle: before,
                ..pt
            }),
            _ => pt,
        });
        // The driver command of the previous cycle, through the comm-fault layer.
        if let Some(pt) = before_tick {
            let (got, exact) = wait_input(
                &mut c,
                &mut driver_in,
                &driver_waker,
                pt.cycle,
                driver_deadline,
            );
            if !exact {
                flags |= TimingFlag::InputMissing.code();
            }
            let got = got.filter(|a| a.index > last_driver_index);
            if let Some(a) = &got {
                last_driver_index = a.index;
            }
            node.receive_driver(&pt, got.as_ref().map(|a| &a.sample));
        }
        let out = node.step(&tick);
        let mut sensor_publish_ns = 0;
        for s in out.sensors.as_slice() {
            let mut s = *s;
            sensor_publish_ns = sensors_out.send(&mut s)?;
        }
        let mut truth = out.truth;
        truth_out.send(&mut truth)?;
        sensors_out.notify();
        truth_out.notify();
        // The ECU's answer to this cycle's frame: end-to-end latency, then hold it.
        let (got, exact) = wait_input(&mut c, &mut act_in, &act_waker, tick.cycle, ecu_deadline);
        let mut e2e = 0;
        if exact {
            if let Some(a) = &got {
                if sensor_publish_ns > 0 {
                    e2e = a.receive_time_ns.saturating_sub(sensor_publish_ns);
                }
            }
        } else {
            flags |= TimingFlag::InputMissing.code();
        }
        let got = got.filter(|a| a.index > last_act_index);
        if let Some(a) = &got {
            last_act_index = a.index;
        }
        node.receive_actuator(&tick, got.as_ref().map(|a| &a.sample));
        c.finish(&tick, wake, e2e, flags)?;
        prev_tick = Some(tick);
        if c.stopping {
            break;
        }
    }
    Ok(exit_of(&c))
}

/// The ECU's shell.
pub fn run_ecu<E: EcuModel>(
    opts: &ShellOptions,
    model: E,
    stop: &AtomicBool,
) -> anyhow::Result<ShellExit> {
    // In lockstep the ECU has nothing to do before the plant's frame: it is woken by the
    // sensor event (tick k is on the bus before the plant starts k), which saves the tick
    // wake-up of one process per cycle.
    let lockstep = opts.mode != Mode::Realtime;
    let mut c = Common::new(opts, stop, !lockstep)?;
    let me = &opts.participant;
    let sensors_topic = input_topic(me, Service::Sensors);
    let mut sensors_in = c.bus.subscriber::<SensorFrame>(sensors_topic.clone())?;
    let sensors_waker = c.bus.waker(sensors_topic)?;
    // Only the cycle number of the truth is used: it tells the ECU that the plant has sent
    // everything it will send this cycle (zero frames under message loss, several when
    // babbling). The ECU never reads the truth's content.
    let mut plant_done = c
        .bus
        .subscriber::<PlantTruth>(input_topic(me, Service::Truth))?;
    let mut act_out = c
        .bus
        .publisher::<ActuatorCommand>(output_topic(me, Service::Actuators), true)?;
    let mut node = EcuNode::with_code(model, me.code);
    setup_rt(opts);
    c.ready()?;
    let mut mark = 0u64;
    let mut first = true;
    while let Some(tick) = c.next_tick(Some(&sensors_waker)) {
        if first {
            c.timing.warm_up();
            act_out.warm_up();
            sensors_in.warm_up();
            plant_done.warm_up();
            first = false;
        }
        let wake = c.wake(&tick);
        let deadline = if producer_faulted(&tick, ParticipantId::Plant) {
            0
        } else {
            c.input_deadline(&tick)
        };
        let policy = c.policy();
        let k = tick.cycle;
        let out = wait_until(
            &sensors_waker,
            policy,
            deadline,
            || {
                plant_done.poll();
                plant_done
                    .newest()
                    .is_some_and(|a| a.sample.stamp.cycle >= k)
            },
            || c.alive() && !c.stop_seen(),
        );
        let mut flags = 0;
        if out != WaitOutcome::Ready {
            flags |= TimingFlag::InputMissing.code();
        }
        sensors_in.poll();
        // With ticks released ahead (a lockstep window, only without communication faults,
        // so cycle k's frame is the one stamped k) a plant that does not wait for this ECU
        // (it is a shadow) may already have published later frames: take the one of k.
        let delivered = if opts.lockstep_window > 1 {
            sensors_in.find_cycle(k).copied()
        } else {
            sensors_in.newest_since(mark).copied()
        };
        mark = sensors_in.arrivals();
        let mut act = node.cycle(&tick, delivered.as_ref().map(|a| &a.sample));
        act_out.send(&mut act)?;
        act_out.notify();
        c.finish(&tick, wake, 0, flags)?;
        if c.stopping {
            break;
        }
    }
    Ok(exit_of(&c))
}

/// The driver's shell.
pub fn run_driver<D: DriverModel>(
    opts: &ShellOptions,
    model: D,
    stop: &AtomicBool,
) -> anyhow::Result<ShellExit> {
    let mut c = Common::new(opts, stop, true)?;
    let me = &opts.participant;
    let truth_topic = input_topic(me, Service::Truth);
    let mut truth_in = c.bus.subscriber::<PlantTruth>(truth_topic.clone())?;
    let truth_waker = c.bus.waker(truth_topic)?;
    // As for the truth: the plant may find the command late and block on it.
    let mut cmd_out = c
        .bus
        .publisher::<DriverCommand>(output_topic(me, Service::Driver), true)?;
    let mut node = DriverNode::with_code(model, me.code);
    setup_rt(opts);
    c.ready()?;
    let mut first = true;
    while let Some(tick) = c.next_tick(None) {
        // A driver restarted by the supervisor starts in a later cycle; the truth of the
        // cycle before was published before it subscribed (topics keep no history).
        let restarted = first && tick.cycle > 0;
        if first {
            c.timing.warm_up();
            cmd_out.warm_up();
            truth_in.warm_up();
            first = false;
        }
        let wake = c.wake(&tick);
        // The truth consumed is the plant's of the previous cycle.
        let deadline = if restarted
            || producer_faulted(&tick, ParticipantId::Plant)
            || c.faulted_before(&tick, ParticipantId::Plant)
        {
            0
        } else {
            c.input_deadline(&tick)
        };
        let mut flags = 0;
        let truth = if tick.cycle == 0 {
            None
        } else {
            let (got, exact) = wait_input(
                &mut c,
                &mut truth_in,
                &truth_waker,
                tick.cycle - 1,
                deadline,
            );
            if !exact {
                flags |= TimingFlag::InputMissing.code();
            }
            got
        };
        let mut cmd = node.cycle(&tick, truth.as_ref().map(|a| &a.sample));
        cmd_out.send(&mut cmd)?;
        cmd_out.notify();
        c.finish(&tick, wake, 0, flags)?;
        if c.stopping {
            break;
        }
    }
    Ok(exit_of(&c))
}
