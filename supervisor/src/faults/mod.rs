//! Fault schedule, process-fault injection and reaction measurement.
//!
//! A scenario lists its faults as `[[faults]]` tables ([`FaultSpec`]). The supervisor resolves
//! them once into a [`FaultSchedule`] (cycle-exact onset and end, per-fault seeds, probability
//! decisions) and, every cycle, writes the active faults into the [`Tick`](bus_types::Tick) with
//! [`FaultSchedule::fill_tick`]. Every participant sees the same tick, so each fault is applied
//! where it physically happens: sensor and actuator faults in the plant's models, communication
//! faults in [`crate::participant::comm_faults::CommFaultLayer`] between producer and
//! consumer, process faults by the supervisor itself through [`ProcessFaultInjector`]. Because
//! the schedule is a pure function of (specs, seed, period, cycle), the same seed gives the same
//! faults in every run mode.
//!
//! After a run, [`analyse`] turns the recorded signals into one [`FaultReport`] per fault:
//! when the ECU noticed, what it did, how long it took to reach a safe state, and how far the
//! car strayed from the fault-free reference run. See docs/faults.md.
//!
//! # The parts
//!
//! - `spec.rs`, the scenario file's side: [`FaultSpec`] (one `[[faults]]` table), the kebab-case
//!   names of kinds, targets and parameters ([`parse_kind`], [`targets_of`], [`param_names`]),
//!   and the checks that report a bad entry as a [`FaultConfigError`] naming its key
//!   ([`FaultSpec::validate`], [`validate_faults`]).
//! - `schedule.rs`, the resolved [`FaultSchedule`]: each spec as a [`ScheduledFault`] (cycles,
//!   target code, parameters, seed, probability decision), the faults of each tick
//!   ([`FaultSchedule::fill_tick`]), their onset/clear [`FaultEdges`] and the events recorded
//!   for them ([`FaultEvent`], [`recorder_events`]).
//! - `process.rs`, process faults: the [`FailurePolicy`], the [`ProcessFaultInjector`] that sends
//!   SIGSTOP/SIGCONT/SIGKILL at the scheduled cycles and hands the engine a [`ProcessRequest`]
//!   (restart, resumed), [`send_signal`], and [`burn_for_overrun`] for a deadline overrun.
//! - `reaction.rs`, the measurement: [`FaultAnalyser`] turns the recorded rows into
//!   [`FaultReport`]s (detection, reaction, time to safe state, recovery, peak errors against the
//!   fault-free run of `engine::fault_free_reference`); [`analyse`] does it offline; [`reaction_events`]
//!   are its events for the recording.
//!
//! # How a fault flows, from the file to the tick to the reaction
//!
//! 1. **File.** The `[[faults]]` tables deserialize into [`FaultSpec`]s (unknown keys are
//!    refused by serde). [`FaultSpec::resolve`] checks one entry: kind, target, times,
//!    probability, policy and parameters (by name or as `param0`/`param1`), every problem as a
//!    [`FaultConfigError`] with its key.
//! 2. **Schedule.** [`FaultSchedule::new`], with the scenario's seed and cycle period (the
//!    scenario calls it when it is validated and when it runs), resolves every spec: onset and
//!    end rounded to cycles, a seed per fault ([`derive_seed`] unless the spec gives one), a
//!    per-run probability drawn once; it refuses more than [`MAX_SCHEDULED_FAULTS`] entries and
//!    more than [`MAX_ACTIVE_FAULTS`](bus_types::MAX_ACTIVE_FAULTS) windows open in one cycle.
//! 3. **Tick.** Before releasing tick k the engine calls [`FaultSchedule::fill_tick`]: the
//!    faults active in cycle k (window and per-cycle probability, [`ScheduledFault::active`])
//!    go into the tick's slots, and the onset/clear [`FaultEdges`] go to the recorder as
//!    `injected`/`cleared` events ([`recorder_events`]).
//! 4. **Processes.** In the multi-process modes the engine asks the [`ProcessFaultInjector`]
//!    each cycle which signals are due and carries out the [`ProcessRequest`]s it returns; the
//!    policy of the fault under way ([`ProcessFaultInjector::policy_for`]) decides whether a
//!    dead or hung participant ends the run or is restarted. A deadline overrun is burnt by the
//!    participant itself ([`burn_for_overrun`]).
//! 5. **Reaction.** Every recorded cycle goes to a [`FaultAnalyser`] as a
//!    [`SignalRow`](crate::rows::SignalRow), together with who computed without a fresh input
//!    ([`FaultAnalyser::observe_inputs`]: the detection of a process fault by the consumer
//!    that notices it), the policy the supervisor applied ([`FaultAnalyser::note_policy_taken`])
//!    and the typed abort ([`FaultAnalyser::note_abort`], the supervisor's own detection). [`FaultAnalyser::reports`] gives the
//!    `faults` array of summary.json, and [`reaction_events`] its `detected`, `reaction` and
//!    `recovered` events.

pub mod channels;
mod process;
mod reaction;
mod schedule;
mod spec;

pub use process::{
    burn_for_overrun, send_signal, ProcessAction, ProcessActions, ProcessFaultInjector,
    ProcessRequest, MAX_PROCESS_ACTIONS,
};
pub use reaction::{analyse, reaction_events, FaultAnalyser, FaultReport};
pub use schedule::{
    derive_seed, recorder_events, validate_faults, FaultEdge, FaultEdges, FaultEvent,
    FaultSchedule, ScheduledFault, MAX_SCHEDULED_FAULTS,
};
pub use spec::{
    kebab, kind_names, param_names, parse_kind, target_name, targets_of, FailurePolicy,
    FaultConfigError, FaultSpec, ParamName, ProbabilityPer, MAX_BABBLE_COPIES, MAX_DELAY_CYCLES,
};
pub use spec::{needs_redundancy, split_channel, takes_channel, REDUNDANT_CHANNELS};

#[cfg(test)]
mod test_support {
    //! Helpers shared by the unit tests of the parts.

    use super::FaultSpec;

    /// One millisecond \[ns\], the cycle period of most tests.
    pub(super) const MS: u64 = 1_000_000;

    /// A spec of `kind` on `target` from `start_s`, for `duration_s` (None = permanent).
    pub(super) fn spec(
        kind: &str,
        target: &str,
        start_s: f64,
        duration_s: Option<f64>,
    ) -> FaultSpec {
        FaultSpec {
            duration_s,
            ..FaultSpec::new(kind, target, start_s)
        }
    }
}
