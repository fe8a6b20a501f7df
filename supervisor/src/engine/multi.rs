//! Lockstep and realtime modes: the supervisor's side of the bus.
//!
//! The supervisor publishes Tick k, waits for the three participants' [`TimingRecord`]s of
//! cycle k (each is sent after the participant's outputs, so a record means "my part of cycle k
//! is on the bus"), collects the cycle's samples for the recorder, then publishes Tick k+1.
//!
//! - lockstep: ticks go out as fast as the cycles complete; a record missing for
//!   `cycle_timeout_s` means a participant hangs (abort, exit 1). Up to
//!   `timing.lockstep_window` ticks are on the bus at once: each participant waits for its
//!   inputs of the exact cycle anyway (the data flow of participant/mod.rs), so releasing ahead
//!   changes no bit of the result, and the supervisor's collection and recording move off the
//!   critical path plant -> ECU -> plant. Communication and process faults need a window of 1
//!   (see [`lockstep_window`]).
//! - realtime: Tick k carries the absolute release `t0 + k T`; participants sleep until it
//!   themselves. The supervisor waits for cycle k's records until its deadline `t0 + (k+1) T`;
//!   what is missing then is a deadline miss of that participant, counted, and the run goes
//!   on (late cycles are never merged: every cycle is recorded, with its misses).
//!
//! A participant that exits (crash, kill) is detected by the process handle; the run aborts
//! naming it and the cycle, unless a scheduled process fault is acting on it.

use super::launch::{Launcher, Running};
use super::sink::Sink;
use super::{fresh_prefix, remove_run_files, RunOptions, RunOutcome, MAX_LOCKSTEP_WINDOW};
use crate::clock::{now_ns, Ticker};
use crate::faults::{FailurePolicy, ProcessFaultInjector, ProcessRequest};
use crate::participant::shell::{ShellOptions, READY_CYCLE};
use crate::participant::{role_name, Sealer};
use crate::record::{CycleRecord, Received, ECU, PARTICIPANTS, PLANT};
use crate::rt::RtRequest;
use crate::scenario::{Mode, Scenario};
use crate::timing::HostProbe;
use bus_types::faults::FaultKind;
use bus_types::services::{RunPrefix, Service};
use bus_types::transport::{wait_until, Bus, Publisher, Subscriber, WaitOutcome, WaitPolicy};
use bus_types::{
    ActuatorCommand, DriverCommand, ParticipantId, PlantTruth, SensorFrame, Tick, TickCommand,
    TimingRecord,
};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// Index of a participant in the per-participant arrays.
fn index_of(p: ParticipantId) -> Option<usize> {
    PARTICIPANTS.iter().position(|q| *q == p)
}

/// Position of a participant in `timing.cpus` (supervisor clock first, probe last).
fn cpu_slot(i: usize) -> usize {
    match i {
        PLANT => 1,
        ECU => 2,
        _ => 3,
    }
}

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
    let out = Supervisor::run(sc, opts, mode, launcher, &prefix);
    // Everything of the run is dropped by now; sweep what killed processes left behind.
    remove_run_files(&prefix);
    out
}

/// Participants the supervisor does not wait for in this tick, and whose death it expects: a
/// driver loss, and a freeze or crash under the restart policy. Under the abort policy a
/// crash ends the run (the death is detected) and a freeze is a hang (the timeout fires).
fn excluded_by_faults(tick: &Tick, policy: impl Fn(ParticipantId) -> FailurePolicy) -> [bool; 3] {
    let mut ex = [false; 3];
    for f in tick.faults() {
        let Ok(p) = ParticipantId::try_from(f.target) else {
            continue;
        };
        let Some(i) = index_of(p) else { continue };
        let restart = policy(p) == FailurePolicy::Restart;
        match FaultKind::try_from(f.kind) {
            Ok(FaultKind::DriverLoss) => ex[i] = true,
            Ok(FaultKind::ProcessFreeze | FaultKind::ProcessCrash) if restart => ex[i] = true,
            _ => {}
        }
    }
    ex
}

struct Supervisor;

impl Supervisor {
    fn run(
        sc: &Scenario,
        opts: &RunOptions,
        mode: Mode,
        launcher: &mut dyn Launcher,
        prefix: &RunPrefix,
    ) -> anyhow::Result<RunOutcome> {
        let mut sink = Sink::new(sc, opts, mode)?;
        let period_ns = sc.timing.period_ns();
        let realtime = mode == Mode::Realtime;
        let mut bus = Bus::new(prefix, "supervisor")?;
        bus.set_conditional_notify(!realtime);
        let mut tick_pub: Publisher<Tick> = bus.publisher(Service::Tick, true)?;
        let mut timing_sub: Subscriber<TimingRecord> = bus.subscriber(Service::Timing)?;
        let timing_waker = bus.waker(Service::Timing)?;
        let mut driver_sub: Subscriber<DriverCommand> = bus.subscriber(Service::Driver)?;
        let mut sensors_sub: Subscriber<SensorFrame> = bus.subscriber(Service::Sensors)?;
        let mut act_sub: Subscriber<ActuatorCommand> = bus.subscriber(Service::Actuators)?;
        let mut truth_sub: Subscriber<PlantTruth> = bus.subscriber(Service::Truth)?;

        let scen_file =
            TempFile(std::env::temp_dir().join(format!("{}scenario.toml", prefix.as_str())));
        std::fs::write(&scen_file.0, &sc.source_toml)?;

        let wait = WaitPolicy {
            spin_ns: sc.timing.spin_us * 1000,
            slice_ns: 20_000_000,
        };
        // In realtime the supervisor's SCHED_FIFO thread must not spin: on two cores it would
        // take a CPU from the participants (and the host probe) it is waiting for.
        let sup_wait = if realtime {
            WaitPolicy { spin_ns: 0, ..wait }
        } else {
            wait
        };
        let cycle_timeout_ns = (sc.timing.cycle_timeout_s * 1e9) as u64;
        // Ticks released ahead of the cycle being collected (lockstep only; 1 = none ahead).
        let window = lockstep_window(sc, realtime);
        let cpus = if realtime || !sc.timing.cpus.is_empty() || !sc.timing.lockstep_pin {
            sc.timing.cpus.clone()
        } else {
            auto_lockstep_cpus()
        };
        let rt_req = |slot: usize| RtRequest {
            fifo_priority: Some(sc.timing.priority),
            lock_memory: sc.timing.lock_memory,
            cpu: cpus.get(slot).copied(),
        };
        let shell_opts = |i: usize| ShellOptions {
            prefix: prefix.clone(),
            mode,
            wait,
            rt: if realtime {
                rt_req(cpu_slot(i))
            } else {
                RtRequest {
                    fifo_priority: sc.timing.lockstep_priority,
                    cpu: cpus.get(cpu_slot(i)).copied(),
                    ..RtRequest::default()
                }
            },
            hang_timeout_ns: cycle_timeout_ns,
            lockstep_window: window,
            parent_pid: std::process::id() as i32,
            release_offset_ns: period_ns
                * match i {
                    ECU => sc.timing.ecu_offset_pct as u64,
                    PLANT => 0,
                    _ => sc.timing.driver_offset_pct as u64,
                }
                / 100,
        };
        let stop = opts.stop.clone();
        let stopped = || stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed));

        let mut procs: Vec<Option<Box<dyn Running>>> = Vec::new();
        for (i, p) in PARTICIPANTS.iter().enumerate() {
            procs.push(Some(launcher.launch(*p, &shell_opts(i), &scen_file.0)?));
        }

        // ---- connect ----------------------------------------------------------------------
        let mut timing_mark = 0u64;
        let mut ready = [false; 3];
        let connect_deadline = now_ns() + (sc.timing.connect_timeout_s * 1e9) as u64;
        let mut died: Option<(usize, String)> = None;
        let out = wait_until(
            &timing_waker,
            wait,
            connect_deadline,
            || {
                timing_sub.poll();
                for a in timing_sub.since(timing_mark) {
                    if a.sample.payload.cycle == READY_CYCLE {
                        if let Some(i) = ParticipantId::try_from(a.sample.payload.participant)
                            .ok()
                            .and_then(index_of)
                        {
                            ready[i] = true;
                        }
                    }
                }
                timing_mark = timing_sub.arrivals();
                ready.iter().all(|r| *r)
            },
            || {
                if stopped() {
                    return false;
                }
                died = first_death(&mut procs, [false; 3]);
                died.is_none()
            },
        );
        let mut abort: Option<String> = None;
        if out != WaitOutcome::Ready {
            abort = Some(if stopped() {
                "interrupted before the first cycle".to_string()
            } else if let Some((i, how)) = &died {
                format!("{} {how} before connecting", role_name(PARTICIPANTS[*i]))
            } else {
                let missing: Vec<_> = (0..3)
                    .filter(|i| !ready[*i])
                    .map(|i| role_name(PARTICIPANTS[i]))
                    .collect();
                format!(
                    "{} did not connect within {} s",
                    missing.join(", "),
                    sc.timing.connect_timeout_s
                )
            });
        }

        let lead_ns = (20 * period_ns).max(20_000_000);
        let ticker = Ticker::starting_in(lead_ns, period_ns);

        if !realtime && abort.is_none() {
            let cpu = cpus.first().copied();
            if sc.timing.lockstep_priority.is_some() || cpu.is_some() {
                let st = crate::rt::apply(&RtRequest {
                    fifo_priority: sc.timing.lockstep_priority,
                    cpu,
                    ..RtRequest::default()
                });
                sink.warnings.extend(st.warnings);
            }
        }

        // ---- real-time set-up --------------------------------------------------------------
        let mut probe = None;
        let mut timing_label = None;
        if realtime && abort.is_none() {
            crate::rt::minimise_timer_slack();
            let st = crate::rt::apply(&rt_req(0));
            for w in &st.warnings {
                if !opts.quiet {
                    eprintln!("warning: {w}");
                }
                sink.warnings.push(w.clone());
            }
            timing_label = Some(crate::doctor::run_label(&st));
            if sc.timing.host_probe {
                // Half a period out of phase with the releases: the probe measures the host,
                // not its competition with the participants for the two cores.
                let t0 = ticker.t0_ns + period_ns / 2;
                probe = HostProbe::start(
                    t0,
                    period_ns,
                    RtRequest {
                        lock_memory: false,
                        ..rt_req(4)
                    },
                )
                .ok();
            }
        }

        // ---- cycles ------------------------------------------------------------------------
        let injector = ProcessFaultInjector::new(sink.schedule());
        let mut tick_seal = Sealer::default();
        let n = sc.cycles();
        let mut sensor_mark = 0u64;
        let publish = |k: u64,
                       sink: &Sink,
                       tick_pub: &mut Publisher<Tick>,
                       seal: &mut Sealer|
         -> anyhow::Result<Released> {
            let mut tick = Tick::step(k, period_ns);
            if realtime {
                tick.release_time_ns = ticker.release_ns(k);
            }
            let edges = sink.schedule().fill_tick(&mut tick);
            let mut s = seal.seal(ParticipantId::Supervisor, k, tick);
            tick_pub.send(&mut s)?;
            tick_pub.notify();
            Ok(Released {
                tick,
                sample: s,
                edges,
            })
        };
        for w in [
            &driver_sub as &dyn WarmUp,
            &sensors_sub,
            &act_sub,
            &truth_sub,
            &timing_sub,
        ] {
            w.warm();
        }
        tick_pub.warm_up();
        sink.start_clock();
        let slot_of = |cycle: u64| (cycle % MAX_LOCKSTEP_WINDOW as u64) as usize;
        // Released ticks and the timing records that arrived for them, by cycle.
        let mut released: [Option<Released>; MAX_LOCKSTEP_WINDOW as usize] = Default::default();
        let mut records: [[Option<(TimingRecord, u64)>; 3]; MAX_LOCKSTEP_WINDOW as usize] =
            Default::default();
        let mut published = 0u64;
        let mut k = 0u64;
        // Realtime: (first cycle, deadline) since which a participant sent no record.
        let mut silent_since: [Option<(u64, u64)>; 3] = [None; 3];
        while abort.is_none() && k < n {
            // ---- process faults due at this cycle, then release it (and, in a lockstep
            // window, the ones after it) ------------------------------------------------------
            // A resume (SIGCONT) waits until this cycle's tick is on the bus: the resumed
            // shell then finds its backlog ending in tick k and resynchronises to it, instead
            // of racing the release and replaying cycle k-1 (see `Common::next_tick`).
            let mut resume_pids: [Option<i32>; 3] = [None; 3];
            if k > 0 && !injector.is_empty() {
                let actions = injector.on_cycle(
                    k,
                    |p| index_of(p).and_then(|i| procs[i].as_ref().and_then(|r| r.pid())),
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
                    if let ProcessRequest::Restart(p) = a.request {
                        if let Some(i) = index_of(p) {
                            if let Some(mut old) = procs[i].take() {
                                old.kill();
                            }
                            bus.cleanup_dead_nodes();
                            procs[i] = Some(launcher.launch(p, &shell_opts(i), &scen_file.0)?);
                            if let Err(e) = wait_ready(
                                &mut timing_sub,
                                &timing_waker,
                                &mut timing_mark,
                                p,
                                wait,
                                connect_deadline_from_now(sc),
                            ) {
                                abort = Some(format!(
                                    "{} could not be restarted in cycle {k}: {e}",
                                    role_name(p)
                                ));
                            }
                        }
                    }
                }
                if abort.is_some() {
                    break;
                }
            }
            while published < n.min(k + window) {
                released[slot_of(published)] =
                    Some(publish(published, &sink, &mut tick_pub, &mut tick_seal)?);
                published += 1;
            }
            for pid in resume_pids.iter().flatten() {
                crate::faults::send_signal(*pid, libc::SIGCONT);
            }
            let Some(Released {
                tick,
                sample: tick_sample,
                edges,
            }) = released[slot_of(k)].take()
            else {
                unreachable!("tick {k} was released above");
            };
            sink.fault_edges(k, edges);
            let excluded = excluded_by_faults(&tick, |p| injector.policy_for(p, k));
            let deadline = if realtime {
                ticker.deadline_ns(k)
            } else {
                now_ns().saturating_add(cycle_timeout_ns)
            };
            let mut died: Option<(usize, String)> = None;
            let check_deaths = !realtime || k.is_multiple_of(64);
            let out = wait_until(
                &timing_waker,
                sup_wait,
                deadline,
                || {
                    timing_sub.poll();
                    for a in timing_sub.since(timing_mark) {
                        let r = a.sample.payload;
                        // Late records (of cycles already closed) are ignored: in realtime
                        // they were deadline misses.
                        if (k..published).contains(&r.cycle) && a.sample.checksum_ok() {
                            if let Some(i) = ParticipantId::try_from(r.participant)
                                .ok()
                                .and_then(index_of)
                            {
                                records[slot_of(r.cycle)][i] = Some((r, a.receive_time_ns));
                            }
                        }
                    }
                    timing_mark = timing_sub.arrivals();
                    let slots = &records[slot_of(k)];
                    (0..3).all(|i| excluded[i] || slots[i].is_some())
                },
                || {
                    if stopped() {
                        return false;
                    }
                    if check_deaths {
                        died = first_death(&mut procs, excluded);
                    }
                    died.is_none()
                },
            );
            let slots = std::mem::take(&mut records[slot_of(k)]);
            for i in 0..3 {
                if excluded[i]
                    && slots[i].is_none()
                    && injector.policy_for(PARTICIPANTS[i], k) == FailurePolicy::Restart
                {
                    sink.output_missing(PARTICIPANTS[i], k);
                }
            }
            match out {
                WaitOutcome::Ready => {}
                WaitOutcome::Aborted => {
                    abort = Some(match &died {
                        Some((i, how)) => {
                            format!("{} {how} in cycle {k}", role_name(PARTICIPANTS[*i]))
                        }
                        None => format!("interrupted by a signal in cycle {k}"),
                    });
                    break;
                }
                WaitOutcome::Deadline => {
                    if let Some((i, how)) = first_death(&mut procs, excluded) {
                        abort = Some(format!("{} {how} in cycle {k}", role_name(PARTICIPANTS[i])));
                        break;
                    }
                    if !realtime {
                        let mut silent: [bool; 3] =
                            [0, 1, 2].map(|i| !excluded[i] && slots[i].is_none());
                        // Name the one that hangs, not the one waiting for it: a plant that
                        // has published its truth is only waiting for the ECU's command; an
                        // ECU whose plant has not published is only waiting for the plant.
                        truth_sub.poll();
                        let plant_done = truth_sub.find_cycle(k).is_some();
                        if silent[PLANT] && silent[ECU] {
                            if plant_done {
                                silent[PLANT] = false;
                            } else {
                                silent[ECU] = false;
                            }
                        }
                        let missing: Vec<_> = (0..3)
                            .filter(|i| silent[*i])
                            .map(|i| role_name(PARTICIPANTS[i]))
                            .collect();
                        abort = Some(format!(
                            "{} did not finish cycle {k} within {} s (hung)",
                            missing.join(", "),
                            sc.timing.cycle_timeout_s
                        ));
                        break;
                    }
                }
            }
            let mut missed = [false; 3];
            let mut hung: Option<String> = None;
            if realtime {
                for i in 0..3 {
                    missed[i] = !excluded[i] && slots[i].is_none_or(|(_, t)| t > deadline);
                    // No record at all for `cycle_timeout_s`: the participant hangs; the
                    // failure policy (abort) applies as in lockstep.
                    if slots[i].is_some() || excluded[i] {
                        silent_since[i] = None;
                    } else {
                        let (first, since) = *silent_since[i].get_or_insert((k, deadline));
                        if hung.is_none() && now_ns().saturating_sub(since) > cycle_timeout_ns {
                            hung = Some(format!(
                                "{} sent nothing from cycle {first} to cycle {k} ({} s, hung)",
                                role_name(PARTICIPANTS[i]),
                                sc.timing.cycle_timeout_s
                            ));
                        }
                    }
                }
            }
            // ---- collect the cycle ---------------------------------------------------------
            driver_sub.poll();
            sensors_sub.poll();
            act_sub.poll();
            truth_sub.poll();
            // Sensors are recorded as the ECU received them: nothing new (a lost frame) stays
            // an empty sample, exactly as in the in-process mode. With ticks released ahead
            // the plant may already have published later frames; a window is only used
            // without communication faults, where cycle k's frame is the one stamped k.
            let sensors = if window > 1 {
                sensors_sub.find_cycle(k)
            } else {
                sensors_sub.newest_since(sensor_mark)
            };
            // A driver, ECU or plant output that missed its deadline is recorded as the newest
            // earlier one: that is what its consumer used, and its stamp (actuators_cycle
            // column) shows the age. Recording zeros instead would invent a vehicle at rest.
            let rec = CycleRecord {
                tick: tick_sample,
                driver: recv(
                    driver_sub
                        .find_cycle(k)
                        .or_else(|| driver_sub.newest_up_to(k)),
                ),
                sensors: recv(sensors),
                actuators: recv(act_sub.find_cycle(k).or_else(|| act_sub.newest_up_to(k))),
                truth: recv(
                    truth_sub
                        .find_cycle(k)
                        .or_else(|| truth_sub.newest_up_to(k)),
                ),
                timing: [0, 1, 2].map(|i| {
                    slots[i].map(|s| s.0).unwrap_or(TimingRecord {
                        cycle: k,
                        participant: PARTICIPANTS[i].code(),
                        ..Default::default()
                    })
                }),
                host_wake_latency_ns: probe.as_ref().map_or(0, |p: &HostProbe| p.latest_ns()),
            };
            sensor_mark = sensors_sub.arrivals();
            let mut rec = rec;
            for (t, m) in rec.timing.iter_mut().zip(missed) {
                // What the supervisor saw (a late or missing record) is a miss in timing.csv too.
                if m {
                    t.flags |= bus_types::TimingFlag::DeadlineMiss.code();
                }
            }
            if let Some(r) = sink.push(rec) {
                abort = Some(r);
                break;
            }
            if let Some(h) = hung {
                abort = Some(h);
                break;
            }
            k += 1;
        }

        // ---- stop --------------------------------------------------------------------------
        let mut stop_tick = Tick {
            cycle: k,
            command: TickCommand::Stop.code(),
            period_ns,
            ..Default::default()
        };
        stop_tick.time_s = k as f64 * period_ns as f64 * 1e-9;
        let mut s = tick_seal.seal(ParticipantId::Supervisor, k, stop_tick);
        let _ = tick_pub.send(&mut s);
        tick_pub.notify();
        // One second in all for a clean exit on the Stop tick, then SIGTERM, then SIGKILL (a
        // stopped or hung participant answers neither).
        let grace_end = std::time::Instant::now() + Duration::from_secs(1);
        for p in procs.iter_mut().flatten() {
            let left = grace_end.saturating_duration_since(std::time::Instant::now());
            if !p.wait_exit(left) {
                p.terminate();
            }
        }
        for p in procs.iter_mut().flatten() {
            if !p.wait_exit(Duration::from_millis(300)) {
                p.kill();
            }
        }
        if !cpus.is_empty() {
            // This thread may run further work (campaign jobs, tests): undo its pin.
            crate::rt::allow_all_cpus();
        }
        let host = probe.map(|p| p.finish().0);
        bus.cleanup_dead_nodes();
        sink.finish(abort, host.as_ref(), timing_label)
    }
}

trait WarmUp {
    fn warm(&self);
}
impl<T: bus_types::Payload> WarmUp for Subscriber<T> {
    fn warm(&self) {
        self.warm_up();
    }
}

fn recv<T: bus_types::Payload>(
    a: Option<&bus_types::transport::Arrival<T>>,
) -> Received<bus_types::Sample<T>> {
    match a {
        Some(a) => Received::checked(a.sample, a.receive_time_ns),
        None => Received::default(),
    }
}

/// A tick on the bus, kept until its cycle is collected.
struct Released {
    tick: Tick,
    sample: bus_types::TickSample,
    edges: crate::faults::FaultEdges,
}

/// How many ticks a run keeps on the bus at once. Realtime: 1 (the clock releases cycles).
/// Lockstep: `timing.lockstep_window`, except with communication or process faults: a delayed,
/// lost or babbled sample cannot be told apart by its stamp from one of a later cycle, and a
/// process fault must act at an exact cycle boundary, so those runs keep one tick at a time.
fn lockstep_window(sc: &Scenario, realtime: bool) -> u64 {
    let faults_need_one = sc
        .fault_schedule()
        .faults()
        .iter()
        .any(|f| f.kind.is_communication() || f.kind.is_process());
    if realtime || faults_need_one {
        1
    } else {
        u64::from(sc.timing.lockstep_window.clamp(1, MAX_LOCKSTEP_WINDOW))
    }
}

/// `timing.cpus` of a lockstep run that names none (see `timing.lockstep_pin`): supervisor
/// and ECU on the CPU this thread runs on, plant and driver on the next CPU it may use.
/// Nothing when this thread may use only one CPU (`taskset`, a cgroup): the user chose.
/// Concurrent runs (campaign jobs) start on different CPUs and so spread over a larger machine.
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

fn connect_deadline_from_now(sc: &Scenario) -> u64 {
    now_ns() + (sc.timing.connect_timeout_s * 1e9) as u64
}

/// Waits for the ready record of one (restarted) participant.
fn wait_ready(
    timing_sub: &mut Subscriber<TimingRecord>,
    waker: &bus_types::transport::Waker,
    mark: &mut u64,
    who: ParticipantId,
    wait: WaitPolicy,
    deadline: u64,
) -> Result<(), String> {
    let mut ok = false;
    let out = wait_until(
        waker,
        wait,
        deadline,
        || {
            timing_sub.poll();
            for a in timing_sub.since(*mark) {
                if a.sample.payload.cycle == READY_CYCLE
                    && a.sample.payload.participant == who.code()
                {
                    ok = true;
                }
            }
            *mark = timing_sub.arrivals();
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

/// The first participant (not excluded) that has exited, with how.
fn first_death(
    procs: &mut [Option<Box<dyn Running>>],
    excluded: [bool; 3],
) -> Option<(usize, String)> {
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
        let mut t = Tick::step(5, 1_000_000);
        t.active_faults = 1;
        t.faults[0].kind = FaultKind::ProcessFreeze.code();
        t.faults[0].target = ParticipantId::Ecu.code();
        assert_eq!(
            excluded_by_faults(&t, |_| FailurePolicy::Restart),
            [false, false, true]
        );
        assert_eq!(excluded_by_faults(&t, |_| FailurePolicy::Abort), [false; 3]);
        t.faults[0].kind = FaultKind::SensorBias.code();
        assert_eq!(
            excluded_by_faults(&t, |_| FailurePolicy::Restart),
            [false; 3]
        );
    }
}
