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

use super::Sealer;
use crate::clock::{now_ns, sleep_until_ns};
use crate::scenario::{Mode, Scenario};
use crate::topology::{Participant, Role};
use anyhow::Context;
use bus_types::services::{RunPrefix, Service, Topic};
use bus_types::{ParticipantId, Tick, TickCommand, TimingFlag, TimingRecord};
use std::sync::atomic::{AtomicBool, Ordering};
use transport::{wait_until, Bus, Publisher, Subscriber, WaitOutcome, WaitPolicy, Waker};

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

/// Ticks a run keeps on the bus at once: lockstep `timing.lockstep_window`, realtime
/// `timing.realtime_window` (ticks released ahead of their release time, so that a stall of
/// the supervisor does not stop the participants, which sleep to each tick's release
/// themselves), except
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
    if faults_need_one || sc.topology.has_foreign() {
        return 1;
    }
    let fits = (transport::RING / sc.topology.len().max(1)).max(1) as u64;
    let asked = if mode == Mode::Realtime {
        sc.timing.realtime_window
    } else {
        sc.timing.lockstep_window
    };
    u64::from(asked.clamp(1, crate::scenario::MAX_LOCKSTEP_WINDOW)).min(fits)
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
        let cpu = pinned_cpu(sc, p);
        let rt = if realtime {
            crate::rt::RtRequest {
                fifo_priority: Some(realtime_priority(sc, p)),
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
            release_offset_ns: sc.timing.period_ns() * u64::from(offset_pct(sc, p)) / 100,
        }
    }
}

/// The CPU participant `p` is pinned to: its own `cpu`, else its role's entry of
/// `timing.cpus`.
pub fn pinned_cpu(sc: &Scenario, p: &Participant) -> Option<usize> {
    p.cpu
        .or_else(|| cpu_slot(p.role).and_then(|i| sc.timing.cpus.get(i).copied()))
}

/// Realtime SCHED_FIFO priority of `p`: `timing.priority`, or with `timing.chain_priorities`
/// one step lower per link of the cycle's chain (plant, then the ECU channels, then the
/// driver and added participants), so that on a shared CPU the participant the others wait
/// for runs first.
fn realtime_priority(sc: &Scenario, p: &Participant) -> u8 {
    let base = sc.timing.priority;
    if !sc.timing.chain_priorities {
        return base;
    }
    let below = match p.role {
        Role::Plant => 0,
        Role::Ecu => 1,
        Role::Driver | Role::Custom => 2,
    };
    base.saturating_sub(below).max(1)
}

/// Realtime wake offset of `p` [% of the period]: its own `offset_pct`, else the scenario's
/// offset for its role (the ECU after the plant's frame, the driver between the two).
fn offset_pct(sc: &Scenario, p: &Participant) -> u8 {
    p.offset_pct.unwrap_or(match p.role {
        Role::Ecu => sc.timing.ecu_offset_pct,
        Role::Driver => sc.timing.driver_offset_pct,
        Role::Plant | Role::Custom => 0,
    })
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
pub(super) struct Common<'a> {
    pub(super) bus: Bus,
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
    /// The phases of the cycle in progress (reset at every tick).
    phases: Phases,
}

/// When, within one cycle, a shell's step had its inputs, started and published: the times
/// its timing record reports relative to the scheduled release.
#[derive(Debug, Clone, Copy, Default)]
struct Phases {
    /// Latest availability of an input the step waited for: the input sample's publish stamp,
    /// or the end of the wait when it never came \[ns\] (0 = no input awaited).
    input_ns: u64,
    /// Start of the step (inputs in hand) \[ns\]; None = the wake.
    step_start_ns: Option<u64>,
    /// Outputs published \[ns\]; None = the end of the cycle.
    output_ns: Option<u64>,
}

/// What the wake of one cycle observed.
#[derive(Debug, Clone, Copy)]
struct Wake {
    /// When the shell woke \[ns\].
    wake_ns: u64,
    /// Its scheduled release: the tick's release plus its offset \[ns\] (0 = no schedule).
    scheduled_ns: u64,
    /// True when it slept on its own timer to `scheduled_ns` (the release was still ahead).
    timer: bool,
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
            phases: Phases::default(),
        })
    }

    /// An input the step waits for became available at `at_ns` (its publish stamp, or the
    /// end of a wait that timed out). Only inputs before the step count: the plant's wait for
    /// the ECU's answer after its step is the end-to-end latency, not an input wait.
    pub(super) fn input_available(&mut self, at_ns: u64) {
        if self.phases.step_start_ns.is_none() {
            self.phases.input_ns = self.phases.input_ns.max(at_ns);
        }
    }

    /// The step starts now (its inputs are in hand).
    pub(super) fn step_starts(&mut self) {
        self.phases.step_start_ns = Some(now_ns());
    }

    /// The step's outputs are published now.
    pub(super) fn outputs_sent(&mut self) {
        self.phases.output_ns = Some(now_ns());
    }

    pub(super) fn alive(&self) -> bool {
        !self.stop.load(Ordering::Relaxed)
            && (self.opts.parent_pid <= 0 || crate::rt::process_alive(self.opts.parent_pid))
    }

    /// Polls the tick topic for a Stop command (checked while waiting for inputs too).
    pub(super) fn stop_seen(&mut self) -> bool {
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

    /// The ready record, with the scheduling this shell's thread obtained.
    fn ready(&mut self, st: &crate::rt::RtStatus) -> anyhow::Result<()> {
        let ready = bus_types::contract::ReadyRecord {
            scheduling: Some(bus_types::contract::Scheduling {
                fifo_priority: st.fifo_priority,
                memory_locked: st.memory_locked,
                cpu: st.cpu.and_then(|c| u32::try_from(c).ok()),
            }),
            ..bus_types::contract::ReadyRecord::this_build(self.me)
        };
        let rec = ready.to_timing();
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
        let a = if self.opts.mode == Mode::Realtime {
            // Ticks may be released ahead: take the first unseen one whose cycle is not over
            // yet (a shell that fell behind skips the closed cycles, counted, never merged).
            let now = now_ns();
            self.ticks
                .since(last)
                .find(|a| {
                    let t = &a.sample.payload;
                    t.release_time_ns == 0 || t.release_time_ns + t.period_ns > now
                })
                .copied()
                .unwrap_or(newest)
        } else if in_order {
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
    pub(super) fn tick_of(&self, cycle: u64) -> Option<Tick> {
        self.ticks.find_cycle(cycle).map(|a| a.sample.payload)
    }

    /// True if a process fault acted on `producer` in cycle `tick.cycle - 1`, whose output
    /// this shell consumes now: a producer frozen then, resumed now, never made that output.
    pub(super) fn faulted_before(&self, tick: &Tick, producer: ParticipantId) -> bool {
        tick.cycle > 0
            && self
                .tick_of(tick.cycle - 1)
                .is_some_and(|t| producer_faulted(&t, producer))
    }

    /// In realtime sleeps until the scheduled release (the tick's plus this shell's offset)
    /// when it is still ahead; a release already past is no timer wake-up and is not slept for.
    fn wake(&mut self, tick: &Tick) -> Wake {
        self.phases = Phases::default();
        if self.opts.mode == Mode::Realtime && tick.release_time_ns > 0 {
            let at = tick.release_time_ns + self.opts.release_offset_ns;
            let timer = now_ns() < at;
            if timer {
                sleep_until_ns(at);
            }
            Wake {
                wake_ns: now_ns(),
                scheduled_ns: at,
                timer,
            }
        } else {
            Wake {
                wake_ns: now_ns(),
                scheduled_ns: 0,
                timer: false,
            }
        }
    }

    /// Deadline for input waits: realtime 90% into the cycle (so this shell's own record
    /// still reaches the supervisor in time), lockstep the hang timeout.
    pub(super) fn input_deadline(&self, tick: &Tick) -> u64 {
        if self.opts.mode == Mode::Realtime && tick.release_time_ns > 0 {
            tick.release_time_ns + tick.period_ns * 9 / 10
        } else {
            now_ns().saturating_add(self.opts.hang_timeout_ns)
        }
    }

    /// Deadline for an input its producer made in the previous cycle (the plant's driver
    /// command, the driver's truth): realtime a tenth of a period after this shell's scheduled
    /// release. Such an input is due by the release of this cycle; when it is not there soon
    /// after, its producer has missed its deadline (the run is no longer bit-identical anyway),
    /// and waiting most of the cycle for it would make this shell late too. Lockstep: the hang
    /// timeout, as for every input.
    pub(super) fn previous_cycle_input_deadline(&self, tick: &Tick) -> u64 {
        if self.opts.mode == Mode::Realtime && tick.release_time_ns > 0 {
            tick.release_time_ns + self.opts.release_offset_ns + tick.period_ns / 10
        } else {
            self.input_deadline(tick)
        }
    }

    pub(super) fn policy(&self) -> WaitPolicy {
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
        wake: Wake,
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
        if wake.timer {
            flags |= TimingFlag::TimerWake.code();
        }
        let start = self.phases.step_start_ns.unwrap_or(wake.wake_ns);
        let output = self.phases.output_ns.unwrap_or(end);
        // Measured from the scheduled release; without a schedule (lockstep) there is none.
        let since_release = |t: u64| {
            if wake.scheduled_ns > 0 {
                t.saturating_sub(wake.scheduled_ns)
            } else {
                0
            }
        };
        let rec = TimingRecord {
            cycle: tick.cycle,
            wake_time_ns: wake.wake_ns,
            wake_latency_ns: since_release(wake.wake_ns),
            exec_ns: output.saturating_sub(start),
            e2e_latency_ns: e2e_ns,
            input_wait_ns: since_release(self.phases.input_ns),
            start_latency_ns: since_release(start),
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
pub fn producer_faulted(tick: &Tick, producer: impl Into<u32>) -> bool {
    use bus_types::faults::FaultKind;
    let producer = producer.into();
    tick.faults().iter().any(|f| {
        f.target == producer && FaultKind::try_from(f.kind).is_ok_and(FaultKind::stops_process)
    })
}

/// Waits for the sample of `cycle` on `sub`; on timeout returns the newest one of an older
/// cycle that arrived after `after` (None if none) and false.
pub(super) fn wait_input<T: bus_types::Payload>(
    c: &mut Common<'_>,
    sub: &mut Subscriber<T>,
    waker: &Waker,
    cycle: u64,
    deadline: u64,
) -> (Option<transport::Arrival<T>>, bool) {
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
        WaitOutcome::Ready => {
            let got = sub.find_cycle(cycle).copied();
            if let Some(a) = &got {
                c.input_available(a.sample.stamp.publish_time_ns);
            }
            (got, true)
        }
        _ => {
            c.input_available(now_ns());
            (sub.newest_up_to(cycle).copied(), false)
        }
    }
}

/// Waits until the plant's truth of cycle `k` (or a later one) is on the bus: the plant has
/// then sent every sensor frame it will send in `k` (none under message loss, several when
/// babbling). True if it came before `deadline`.
pub(super) fn wait_plant_done(
    c: &mut Common<'_>,
    sensors_waker: &Waker,
    plant_done: &mut Subscriber<bus_types::PlantTruth>,
    k: u64,
    deadline: u64,
) -> bool {
    let policy = c.policy();
    let out = wait_until(
        sensors_waker,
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
    let at = match plant_done.newest() {
        Some(a) if out == WaitOutcome::Ready => a.sample.stamp.publish_time_ns,
        _ => now_ns(),
    };
    c.input_available(at);
    out == WaitOutcome::Ready
}

/// The topic of `kind` participant `p` subscribes (its role's default when not listed).
pub(super) fn input_topic(p: &Participant, kind: Service) -> Topic {
    p.input(kind).cloned().unwrap_or_else(|| kind.into())
}

/// The topic of `kind` participant `p` publishes.
pub(super) fn output_topic(p: &Participant, kind: Service) -> Topic {
    p.output(kind).cloned().unwrap_or_else(|| kind.into())
}

fn exit_of(c: &Common<'_>) -> ShellExit {
    if c.stopping {
        ShellExit::Stopped
    } else {
        ShellExit::Terminated
    }
}

/// Applies the shell's real-time request; returns what it obtained (the ready record says).
fn setup_rt(opts: &ShellOptions) -> crate::rt::RtStatus {
    // Realtime always; lockstep only when the scenario asks for a priority (`timing.
    // lockstep_priority`, which keeps a lockstep run fast on a machine busy with other work)
    // or for CPUs (`timing.cpus`).
    if opts.mode == Mode::Realtime || opts.rt.fifo_priority.is_some() || opts.rt.cpu.is_some() {
        crate::rt::minimise_timer_slack();
        let st = crate::rt::apply(&opts.rt);
        for w in &st.warnings {
            eprintln!("warning: {w}");
        }
        st
    } else {
        crate::rt::RtStatus::default()
    }
}

/// What a role adds to the shell: its ports, the event that wakes it for a tick, and its
/// part of the cycle. The shell ([`run`]) does the rest, the same for every role: connect,
/// ready record, ticks in order, the realtime wake, the timing record, the exit.
pub(super) trait ShellRole {
    /// True if the shell waits for ticks on the tick event; false if the role's
    /// [`ShellRole::tick_source`] wakes it instead.
    fn wakes_on_tick(opts: &ShellOptions) -> bool;

    /// The waker of the event that also announces a tick (used when the shell has no tick
    /// listener).
    fn tick_source(&self) -> Option<&Waker> {
        None
    }

    /// Connects the role's ports to every peer that exists now (called at the first tick:
    /// every peer is up then, and it is still the lead time before the first release).
    fn warm_up(&mut self);

    /// The cycle of `tick` after the wake: wait for the inputs, step, publish. `first` is true
    /// for the first tick this shell takes.
    fn cycle(&mut self, c: &mut Common<'_>, tick: &Tick, first: bool) -> anyhow::Result<CycleEnd>;
}

/// What a role's cycle reports for the timing record.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct CycleEnd {
    /// End-to-end latency measured in the cycle \[ns\] (the plant's), else 0.
    pub e2e_ns: u64,
    /// [`TimingFlag`] bits.
    pub flags: u32,
}

/// The one participant shell: `open` makes the role's ports on the shell's bus.
pub(super) fn run<R: ShellRole>(
    opts: &ShellOptions,
    stop: &AtomicBool,
    open: impl FnOnce(&mut Common<'_>) -> anyhow::Result<R>,
) -> anyhow::Result<ShellExit> {
    let mut c = Common::new(opts, stop, R::wakes_on_tick(opts))?;
    let mut role = open(&mut c)?;
    let st = setup_rt(opts);
    c.ready(&st)?;
    let mut first = true;
    while let Some(tick) = c.next_tick(role.tick_source()) {
        if first {
            c.timing.warm_up();
            role.warm_up();
        }
        let wake = c.wake(&tick);
        let end = role.cycle(&mut c, &tick, first)?;
        first = false;
        c.finish(&tick, wake, end.e2e_ns, end.flags)?;
        if c.stopping {
            break;
        }
    }
    Ok(exit_of(&c))
}
