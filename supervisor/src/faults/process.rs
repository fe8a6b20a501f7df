//! Faults the supervisor carries out on participant processes: SIGSTOP/SIGCONT for a freeze,
//! SIGKILL for a crash or a driver loss ([`ProcessFaultInjector`]), and what happens next under
//! the fault's [`FailurePolicy`] (abort the run, or restart/resume the participant). A deadline
//! overrun is the exception: no signal, the participant burns the CPU time itself
//! ([`burn_for_overrun`]).

use bus_types::faults::FaultKind;
use bus_types::{ParticipantId, Tick};

use super::schedule::{FaultSchedule, ScheduledFault};
use super::spec::FailurePolicy;

/// A request the injector cannot carry out itself: the engine owns the processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProcessRequest {
    /// Nothing to do.
    None,
    /// Start the participant (its code) again and resynchronise it to the current cycle
    /// (restart policy).
    Restart(u32),
    /// The participant (its code) was resumed (SIGCONT); the engine should wait for it to
    /// catch up.
    Resumed(u32),
}

/// What happened to a process fault in one cycle (for the recording and the abort reason).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProcessAction {
    /// Index of the fault in the scenario.
    pub index: u32,
    /// Code of the participant acted on.
    pub participant: u32,
    /// Signal sent (libc::SIGSTOP, SIGCONT, SIGKILL), 0 if none.
    pub signal: i32,
    /// Follow-up the engine must carry out.
    pub request: ProcessRequest,
}

/// Most process-fault actions in one cycle.
pub const MAX_PROCESS_ACTIONS: usize = 8;

/// The process-fault actions of one cycle (fixed size: the clock thread does not allocate).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProcessActions {
    actions: [Option<ProcessAction>; MAX_PROCESS_ACTIONS],
    len: usize,
}

impl ProcessActions {
    fn new() -> Self {
        Self {
            actions: [None; MAX_PROCESS_ACTIONS],
            len: 0,
        }
    }
    fn push(&mut self, a: ProcessAction) {
        if self.len < MAX_PROCESS_ACTIONS {
            self.actions[self.len] = Some(a);
            self.len += 1;
        }
    }
    /// The actions, in schedule order.
    pub fn iter(&self) -> impl Iterator<Item = &ProcessAction> {
        self.actions[..self.len].iter().flatten()
    }
    /// True if nothing happened.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// Sends SIGSTOP/SIGCONT/SIGKILL to participant processes at the cycles the schedule says.
///
/// The engine calls [`ProcessFaultInjector::on_cycle`] once per cycle, before releasing the
/// tick of that cycle, with a callback that maps a participant to its current pid (None when it
/// is not running, e.g. after a crash). Signals go out at the fault's onset cycle; a freeze is
/// resumed at its end cycle; a crash (or driver loss) with the restart policy asks the engine to
/// restart at the end cycle, or right away (next cycle) when the fault is permanent.
#[derive(Debug, Clone)]
pub struct ProcessFaultInjector {
    faults: Vec<ScheduledFault>,
}

impl ProcessFaultInjector {
    /// The injector for the process faults of `schedule`.
    pub fn new(schedule: &FaultSchedule) -> Self {
        Self {
            faults: schedule.process_faults().cloned().collect(),
        }
    }

    /// True if there is nothing to inject.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// The failure policy that applies to `participant` at `cycle`: the policy of the process
    /// fault acting on it that started last at or before `cycle`; abort when none did.
    pub fn policy_for(&self, participant: u32, cycle: u64) -> FailurePolicy {
        self.faults
            .iter()
            .filter(|f| f.target == participant && f.start_cycle <= cycle)
            .max_by_key(|f| f.start_cycle)
            .map(|f| f.policy)
            .unwrap_or_default()
    }

    /// Acts for `cycle`: sends the due signals through `kill` (normally [`send_signal`]) to the
    /// pids from `pid_of`, and returns what was done and what the engine must do next.
    pub fn on_cycle(
        &self,
        cycle: u64,
        mut pid_of: impl FnMut(u32) -> Option<i32>,
        mut kill: impl FnMut(i32, i32) -> bool,
    ) -> ProcessActions {
        let mut out = ProcessActions::new();
        for f in &self.faults {
            let p = f.target;
            let mut signal_to = |sig: i32, request: ProcessRequest, out: &mut ProcessActions| {
                let sent = pid_of(p).is_some_and(|pid| kill(pid, sig));
                out.push(ProcessAction {
                    index: f.index,
                    participant: p,
                    signal: if sent { sig } else { 0 },
                    request,
                });
            };
            match f.kind {
                FaultKind::ProcessFreeze => {
                    if cycle == f.start_cycle {
                        signal_to(libc::SIGSTOP, ProcessRequest::None, &mut out);
                    } else if f.end_cycle == Some(cycle) {
                        signal_to(libc::SIGCONT, ProcessRequest::Resumed(p), &mut out);
                    }
                }
                FaultKind::ProcessCrash | FaultKind::DriverLoss => {
                    if cycle == f.start_cycle {
                        signal_to(libc::SIGKILL, ProcessRequest::None, &mut out);
                    }
                    let restart_at = f.end_cycle.unwrap_or(f.start_cycle + 1);
                    if f.policy == FailurePolicy::Restart && cycle == restart_at {
                        out.push(ProcessAction {
                            index: f.index,
                            participant: p,
                            signal: 0,
                            request: ProcessRequest::Restart(p),
                        });
                    }
                }
                // Deadline overruns are carried out by the participant itself, from the tick.
                _ => {}
            }
        }
        out
    }
}

/// `kill(pid, sig)`; true if delivered.
pub fn send_signal(pid: i32, sig: i32) -> bool {
    if pid <= 0 {
        return false; // never signal a process group or every process
    }
    // SAFETY: kill has no memory-safety preconditions; pid > 0 addresses one process.
    unsafe { libc::kill(pid, sig) == 0 }
}

/// Burns CPU for the deadline-overrun faults of this tick that target `me` (called by a
/// participant shell after its step). Returns the time burnt \[ns\].
pub fn burn_for_overrun(tick: &Tick, me: ParticipantId) -> u64 {
    let mut ms = 0.0;
    for s in tick.faults() {
        if s.kind == FaultKind::DeadlineOverrun.code() && s.target == me.code() {
            ms += s.param0;
        }
    }
    if ms <= 0.0 {
        return 0;
    }
    // Checked: a sum of slots can still be out of a Duration's range (or NaN) on a bad tick.
    let Ok(want) = std::time::Duration::try_from_secs_f64(ms * 1e-3) else {
        return 0;
    };
    let t0 = std::time::Instant::now();
    while t0.elapsed() < want {
        std::hint::spin_loop();
    }
    t0.elapsed().as_nanos() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::test_support::{spec, MS};
    use crate::faults::FaultSpec;

    #[test]
    fn injector_sends_signals_at_the_scheduled_cycles() {
        let specs = [
            spec("process-freeze", "ecu", 0.1, Some(0.05)),
            FaultSpec {
                policy: Some(FailurePolicy::Restart),
                ..spec("process-crash", "plant", 0.2, Some(0.01))
            },
            FaultSpec {
                policy: Some(FailurePolicy::Restart),
                ..spec("driver-loss", "driver", 0.3, None)
            },
            spec("process-crash", "ecu", 0.4, None),
        ];
        let sched = FaultSchedule::new(&specs, 0, MS).unwrap();
        assert!(sched.needs_processes());
        let inj = ProcessFaultInjector::new(&sched);
        let pid_of = |p: u32| Some(100 + p as i32);
        let mut sent = Vec::new();
        let mut requests = Vec::new();
        for k in 0..600 {
            let acts = inj.on_cycle(k, pid_of, |pid, sig| {
                sent.push((k, pid, sig));
                true
            });
            for a in acts.iter() {
                if a.request != ProcessRequest::None {
                    requests.push((k, a.request));
                }
            }
        }
        let ecu = 100 + ParticipantId::Ecu.code() as i32;
        let plant = 100 + ParticipantId::Plant.code() as i32;
        let driver = 100 + ParticipantId::Driver.code() as i32;
        assert_eq!(
            sent,
            vec![
                (100, ecu, libc::SIGSTOP),
                (150, ecu, libc::SIGCONT),
                (200, plant, libc::SIGKILL),
                (300, driver, libc::SIGKILL),
                (400, ecu, libc::SIGKILL)
            ]
        );
        assert_eq!(
            requests,
            vec![
                (150, ProcessRequest::Resumed(ParticipantId::Ecu.code())),
                (210, ProcessRequest::Restart(ParticipantId::Plant.code())),
                (301, ProcessRequest::Restart(ParticipantId::Driver.code())),
            ]
        );
        assert_eq!(
            inj.policy_for(ParticipantId::Ecu.code(), 450),
            FailurePolicy::Abort
        );
        assert_eq!(
            inj.policy_for(ParticipantId::Plant.code(), 250),
            FailurePolicy::Restart
        );
        // No pid (participant not running): nothing is signalled.
        let acts = inj.on_cycle(100, |_| None, |_, _| panic!("must not signal"));
        assert_eq!(acts.iter().next().unwrap().signal, 0);
    }
}
