//! Reaction analysis: from the recorded signal rows (and what the supervisor noticed), when the
//! ECU detected each fault, what it did, how long it took to reach a safe state and to recover,
//! and how far the car strayed from the fault-free reference run ([`FaultReport`]).

use bus_types::{EcuState, ParticipantId};
use serde::Serialize;
use std::sync::Arc;

use super::schedule::{FaultSchedule, ScheduledFault};
use super::spec::kebab;
use super::spec::FailurePolicy;
use crate::rows::{FaultEvent as OutputFaultEvent, SignalRow};

/// One entry of the `faults` array of summary.json: the fault and the measured reaction.
///
/// Times are simulated seconds. "Error" figures compare this run with the fault-free reference
/// run of the same scenario (same seed, same driver), from the fault's onset to the end of the
/// run; they are None when no reference run was made.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct FaultReport {
    /// Index of the fault in the scenario's `faults` list.
    pub index: u32,
    /// Fault kind name (kebab-case).
    pub kind: String,
    /// Target name (kebab-case).
    pub target: String,
    /// Onset \[s\].
    pub start_s: f64,
    /// End \[s\]; None for permanent faults.
    pub end_s: Option<f64>,
    /// False when a probability decided that the fault did not happen in this run.
    pub occurred: bool,
    /// Cycles in which the fault was active.
    pub active_cycles: u64,
    /// First time the ECU's state or monitoring (or, for process faults, the supervisor)
    /// reported it \[s\]; None if never.
    pub detected_s: Option<f64>,
    /// Detection time minus onset \[cycles\].
    pub detection_latency_cycles: Option<u64>,
    /// Who detected it: `ecu-monitor`, `ecu-state` or `supervisor`.
    pub detected_by: Option<String>,
    /// Degraded mode entered (EcuState name, kebab-case), the policy taken for a process
    /// fault (`abort`, `restart`), or `none`.
    pub reaction: String,
    /// Onset to the first cycle in the degraded/safe state \[s\].
    pub time_to_safe_s: Option<f64>,
    /// Fault end to the first cycle back in the pre-fault state with no monitor findings \[s\].
    pub recovery_s: Option<f64>,
    /// Peak |yaw rate - reference run's yaw rate| after onset [rad/s].
    pub peak_yaw_rate_error_rad_s: Option<f64>,
    /// Peak lateral distance from the reference run's path after onset \[m\].
    pub peak_lateral_deviation_m: Option<f64>,
    /// Peak |steering-wheel angle - reference| after onset \[rad\].
    pub peak_steer_wheel_angle_error_rad: Option<f64>,
    /// Peak |road-wheel angle - reference| after onset \[rad\].
    pub peak_road_wheel_angle_error_rad: Option<f64>,
    /// Redundant system: onset to the first cycle the healthy channel was in sole command
    /// \[s\] (absent when the fault needs no switch-over or the run is single-channel).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub switch_over_s: Option<f64>,
    /// The same in cycles.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub switch_over_cycles: Option<u64>,
    /// Redundant system: integral of the lateral distance from the reference run's path after
    /// onset [m s].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub integral_lateral_deviation_m_s: Option<f64>,
    /// Redundant system: the peak lateral deviation stayed within the corridor
    /// (`faults::channels::CORRIDOR_M`, 0.3 m) of the fault-free run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub within_corridor: Option<bool>,
}

/// Per-fault state of the analysis.
#[derive(Debug, Clone, Copy, Default)]
struct Track {
    baseline_state: u32,
    active_cycles: u64,
    detected: Option<(u64, Detector)>,
    reaction_state: Option<(u64, u32)>,
    recovered: Option<u64>,
    /// Peak errors against the reference run, in the order of [`FaultReport`]'s peak fields:
    /// yaw rate, lateral deviation, steering-wheel angle, road-wheel angle.
    peaks: [f64; 4],
    have_reference: bool,
    /// Integral of the lateral deviation after onset [m s].
    deviation_integral: f64,
    /// The redundant channels' view of this fault.
    channels: super::channels::ChannelTrack,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Detector {
    Monitor,
    State,
    Supervisor,
    /// A consumer of the faulty participant's output found it missing (its timing record's
    /// `InputMissing`): the plant for a dead ECU or driver, an ECU or the driver for a dead
    /// plant.
    InputMonitor(ParticipantId),
}

impl Detector {
    fn name(self) -> String {
        match self {
            Detector::Monitor => "ecu-monitor".into(),
            Detector::State => "ecu-state".into(),
            Detector::Supervisor => "supervisor".into(),
            Detector::InputMonitor(p) => format!("{}-input-monitor", p.name().to_ascii_lowercase()),
        }
    }
}

/// Measures each fault's detection, reaction and effect, one signal row at a time.
///
/// Online use (the engine, every cycle): `observe(&SignalRow::from_record(&rec))`, then
/// [`FaultAnalyser::reports`] goes into `SummaryInputs::faults`. Offline use: [`analyse`].
/// `observe` does not allocate; rows must come in cycle order.
#[derive(Debug, Clone)]
pub struct FaultAnalyser {
    schedule: FaultSchedule,
    reference: Option<Arc<[SignalRow]>>,
    tracks: Vec<Track>,
    prev_state: u32,
    policies_taken: Vec<Option<FailurePolicy>>,
    /// A redundant run: detection comes from the channels ([`FaultAnalyser::observe_channels`]).
    redundant: bool,
    prev_channels: Option<super::channels::ChannelObservation>,
    /// Index into the reference near the car's x (None: the reference's x is not sorted).
    x_cursor: Option<usize>,
}

/// The `reaction` of a fault the supervisor handled with `policy`.
fn policy_reaction(policy: FailurePolicy) -> String {
    match policy {
        FailurePolicy::Abort => "abort".into(),
        FailurePolicy::Restart => "restart".into(),
        FailurePolicy::Continue => "continue".into(),
    }
}

fn state_of(row: &SignalRow) -> u32 {
    if row.ecu_state.is_finite() && row.ecu_state >= 0.0 {
        row.ecu_state as u32
    } else {
        u32::MAX
    }
}

/// States in which the ECU is not doing its full job because of a finding.
fn is_degraded(code: u32) -> bool {
    matches!(
        EcuState::try_from(code),
        Ok(EcuState::DegradedNoAfs | EcuState::HoldAndRamp | EcuState::SafeState)
    )
}

/// Index of the reference row of `cycle`: rows are one per cycle from cycle 0, but check.
fn reference_row(reference: &[SignalRow], cycle: u64) -> Option<&SignalRow> {
    let i = usize::try_from(cycle).ok()?;
    match reference.get(i) {
        Some(r) if r.cycle as u64 == cycle => Some(r),
        _ => reference.iter().find(|r| r.cycle as u64 == cycle),
    }
}

/// Lateral distance of (x, y) from the reference path: the reference y interpolated at x
/// when the reference x increases monotonically (a drive along +x, as in the lane change),
/// else the y difference at the same time.
/// `cursor`: given when the reference's x never decreases, the walk from the previous cycle's
/// index that replaces the binary search (same index; the car moves a row or so a cycle).
fn lateral_deviation(
    reference: &[SignalRow],
    same_time: &SignalRow,
    row: &SignalRow,
    cursor: Option<&mut usize>,
) -> f64 {
    let monotonic = reference.len() > 1 && reference[0].x < reference[reference.len() - 1].x;
    if monotonic && row.x >= reference[0].x && row.x <= reference[reference.len() - 1].x {
        let j = match cursor {
            Some(c) => first_at_or_after(reference, row.x, c),
            None => reference.partition_point(|r| r.x < row.x),
        };
        if j > 0 && j < reference.len() && reference[j].x > reference[j - 1].x {
            let (a, b) = (&reference[j - 1], &reference[j]);
            let w = (row.x - a.x) / (b.x - a.x);
            return (row.y - (a.y + w * (b.y - a.y))).abs();
        }
    }
    (row.y - same_time.y).abs()
}

/// `reference.partition_point(|r| r.x < x)` for a reference whose x never decreases, by
/// walking from `*cursor` (left at the answer for the next call).
fn first_at_or_after(reference: &[SignalRow], x: f64, cursor: &mut usize) -> usize {
    let mut j = (*cursor).min(reference.len());
    while j < reference.len() && reference[j].x < x {
        j += 1;
    }
    while j > 0 && reference[j - 1].x >= x {
        j -= 1;
    }
    *cursor = j;
    j
}

impl FaultAnalyser {
    /// An analyser for `schedule`; `reference` is the fault-free run's signals (one row per
    /// cycle), shared because a campaign compares many runs with one reference.
    pub fn new(schedule: FaultSchedule, reference: Option<Arc<[SignalRow]>>) -> Self {
        let n = schedule.faults().len();
        // Checked once here, so each cycle can walk instead of search (NaN fails the check).
        let x_cursor = reference
            .as_deref()
            .filter(|r| r.windows(2).all(|w| w[0].x <= w[1].x))
            .map(|_| 0);
        Self {
            schedule,
            reference,
            x_cursor,
            tracks: vec![
                Track {
                    baseline_state: EcuState::Normal.code(),
                    ..Default::default()
                };
                n
            ],
            prev_state: EcuState::Init.code(),
            policies_taken: vec![None; n],
            redundant: false,
            prev_channels: None,
        }
    }

    /// Analyses a run of the redundant system: a fault is detected when one of the ECU
    /// channels shows it ([`FaultAnalyser::observe_channels`] every cycle, before
    /// [`FaultAnalyser::observe`]), not by the supervisor's view of missing outputs.
    pub fn set_redundant(&mut self) {
        self.redundant = true;
    }

    /// Takes the channels' observation of one cycle (redundant runs).
    pub fn observe_channels(&mut self, obs: &super::channels::ChannelObservation) {
        for (f, t) in self.schedule.faults().iter().zip(self.tracks.iter_mut()) {
            t.channels.observe(f, obs, self.prev_channels.as_ref());
        }
        self.prev_channels = Some(*obs);
    }

    /// Takes the row of one cycle.
    pub fn observe(&mut self, row: &SignalRow) {
        let cycle = row.cycle as u64;
        let state = state_of(row);
        let flag_bits = |r: &SignalRow| {
            if r.monitor_flags.is_finite() {
                r.monitor_flags as u64
            } else {
                0
            }
        };
        let reference = self
            .reference
            .as_deref()
            .and_then(|r| reference_row(r, cycle).map(|same| (r, same)));
        // Only findings the fault-free run does not have in the same cycle count (a noisy
        // sensor tripping a plausibility check is not this fault's detection).
        let flags = flag_bits(row) & !reference.map_or(0, |(_, same)| flag_bits(same));
        let cursor = self.x_cursor.as_mut();
        let errors = reference.map(|(r, same)| {
            [
                (row.yaw_rate - same.yaw_rate).abs(),
                lateral_deviation(r, same, row, cursor),
                (row.steer_wheel_angle - same.steer_wheel_angle).abs(),
                (row.road_wheel_angle - same.road_wheel_angle).abs(),
            ]
        });
        for (f, t) in self.schedule.faults().iter().zip(self.tracks.iter_mut()) {
            if !f.occurs || cycle < f.start_cycle {
                continue;
            }
            if cycle == f.start_cycle {
                // The state just before onset is what "normal" means for this fault; a fault at
                // cycle 0 (ECU still in Init) is judged against Normal.
                t.baseline_state = if cycle == 0 || self.prev_state == EcuState::Init.code() {
                    EcuState::Normal.code()
                } else {
                    self.prev_state
                };
            }
            if f.active(cycle) {
                t.active_cycles += 1;
            }
            let ended = f.end_cycle.is_some_and(|e| cycle >= e);
            let left_baseline = state != t.baseline_state && state != EcuState::Init.code();
            if t.detected.is_none() && !ended {
                if flags != 0 {
                    t.detected = Some((cycle, Detector::Monitor));
                } else if left_baseline {
                    t.detected = Some((cycle, Detector::State));
                }
            }
            if t.reaction_state.is_none() && !ended && left_baseline {
                t.reaction_state = Some((cycle, state));
            }
            if ended && t.recovered.is_none() && state == t.baseline_state && flags == 0 {
                t.recovered = Some(cycle);
            }
            if let Some(e) = errors {
                t.have_reference = true;
                if e[1].is_finite() {
                    t.deviation_integral += e[1] * self.schedule.time_s(1);
                }
                for (p, v) in t.peaks.iter_mut().zip(e) {
                    // NaN-safe: a non-finite error is kept as the peak (the run went bad).
                    if v.is_nan() || v > *p {
                        *p = v;
                    }
                }
            }
        }
        self.prev_state = state;
    }

    /// The supervisor handled the missing output of `participant` in `cycle` with `policy`
    /// (a scheduled process fault: it killed or stopped the process itself, so this is the
    /// reaction, not a detection; who notices is measured by [`Self::observe_inputs`]).
    pub fn note_policy_taken(&mut self, participant: u32, cycle: u64, policy: FailurePolicy) {
        for (i, f) in self.schedule.faults().iter().enumerate() {
            if f.kind.is_process() && f.target == participant && f.occurs && cycle >= f.start_cycle
            {
                self.policies_taken[i].get_or_insert(policy);
            }
        }
    }

    /// The participants whose timing record of `cycle` says they computed with an older input
    /// than the cycle's (`InputMissing`): the first such participant other than the target of
    /// a process fault under way detects that fault (the plant's input monitor notices a dead
    /// ECU's missing command in the next cycle). Single-channel runs only: the redundant
    /// channels report their own detections.
    pub fn observe_inputs(&mut self, cycle: u64, missing_input: impl Iterator<Item = u32>) {
        if self.redundant {
            return;
        }
        for code in missing_input {
            let Ok(who) = ParticipantId::try_from(code) else {
                continue;
            };
            for (f, t) in self.schedule.faults().iter().zip(self.tracks.iter_mut()) {
                let ended = f.end_cycle.is_some_and(|e| cycle >= e);
                if f.kind.is_process()
                    && f.occurs
                    && f.target != code
                    && cycle >= f.start_cycle
                    && !ended
                    && t.detected.is_none()
                {
                    t.detected = Some((cycle, Detector::InputMonitor(who)));
                }
            }
        }
    }

    /// The engine aborted the run: a participant the abort names, in its detection cycle,
    /// counts as the supervisor's detection of a process fault under way on that participant
    /// (abort policy). When no fault under way targets a named participant (a plant reported
    /// hung while it waits for a dead ECU's command), the abort is the reaction to every one
    /// under way.
    pub fn note_abort(&mut self, abort: &crate::abort::Abort) {
        let cycle = abort.detection_cycle();
        let Some(cycle) = cycle else { return };
        let under_way =
            |f: &ScheduledFault| f.kind.is_process() && f.occurs && cycle >= f.start_cycle;
        let named = |f: &ScheduledFault| {
            ParticipantId::try_from(f.target).is_ok_and(|p| {
                let name = p.name().to_ascii_lowercase();
                abort.participants.contains(&name)
            })
        };
        // The participant the supervisor names is not always the one that failed (the plant
        // waits for a dead ECU's command and is reported hung), so when no fault under way
        // targets a named participant, the abort is the reaction to every one under way.
        let any_named = self
            .schedule
            .faults()
            .iter()
            .any(|f| under_way(f) && named(f));
        for (i, f) in self.schedule.faults().iter().enumerate() {
            if under_way(f) && (named(f) || !any_named) {
                let t = &mut self.tracks[i];
                if t.detected.is_none() {
                    t.detected = Some((cycle, Detector::Supervisor));
                }
                self.policies_taken[i].get_or_insert(FailurePolicy::Abort);
            }
        }
    }

    /// True if there is nothing to analyse (no faults scheduled).
    pub fn is_empty(&self) -> bool {
        self.schedule.is_empty()
    }

    /// One report per fault of the schedule, in scenario order.
    pub fn reports(&self) -> Vec<FaultReport> {
        // Divides (see `FaultSchedule::time_s`): 1001 cycles of 1 ms print as 1.001 s.
        let secs = |c: u64| self.schedule.time_s(c);
        self.schedule
            .faults()
            .iter()
            .zip(&self.tracks)
            .enumerate()
            .map(|(i, (f, t))| {
                let reaction = match (t.reaction_state, self.policies_taken[i]) {
                    (Some((_, s)), _) => EcuState::try_from(s)
                        .map(|s| kebab(s.name()))
                        .unwrap_or_else(|_| format!("state-{s}")),
                    (None, Some(p)) => policy_reaction(p),
                    // Detected by the supervisor and the run went on: the fault's policy acted.
                    (None, None)
                        if f.kind.is_process()
                            && (t.detected.is_some()
                                || (self.redundant && t.channels.detected.is_some())) =>
                    {
                        policy_reaction(f.policy)
                    }
                    (None, None) => "none".into(),
                };
                let peak = |j: usize| t.have_reference.then_some(t.peaks[j]);
                let detected = if self.redundant {
                    t.channels
                        .detected
                        .map(|(c, _, _)| (c, t.channels.detected_by().unwrap_or_default()))
                } else {
                    t.detected.map(|(c, d)| (c, d.name()))
                };
                let switch = t.channels.switch_over.filter(|_| self.redundant);
                let red = |v: Option<f64>| v.filter(|_| self.redundant);
                FaultReport {
                    index: f.index,
                    kind: f.kind_name.clone(),
                    target: f.target_name.clone(),
                    start_s: secs(f.start_cycle),
                    end_s: f.end_cycle.map(secs),
                    // A fault whose onset cycle aborted the run has no recorded row.
                    occurred: f.occurs && (t.active_cycles > 0 || t.detected.is_some()),
                    active_cycles: t.active_cycles,
                    detected_s: detected.as_ref().map(|(c, _)| secs(*c)),
                    detection_latency_cycles: detected.as_ref().map(|(c, _)| c - f.start_cycle),
                    detected_by: detected.map(|(_, d)| d),
                    reaction,
                    time_to_safe_s: t
                        .reaction_state
                        .filter(|(_, s)| is_degraded(*s))
                        .map(|(c, _)| secs(c - f.start_cycle)),
                    recovery_s: match (f.end_cycle, t.recovered) {
                        (Some(e), Some(r)) => Some(secs(r - e)),
                        _ => None,
                    },
                    peak_yaw_rate_error_rad_s: peak(0),
                    peak_lateral_deviation_m: peak(1),
                    peak_steer_wheel_angle_error_rad: peak(2),
                    peak_road_wheel_angle_error_rad: peak(3),
                    switch_over_s: switch.map(|c| secs(c - f.start_cycle)),
                    switch_over_cycles: switch.map(|c| c - f.start_cycle),
                    integral_lateral_deviation_m_s: red(t
                        .have_reference
                        .then_some(t.deviation_integral)),
                    within_corridor: red(peak(1)).map(|d| d <= super::channels::CORRIDOR_M),
                }
            })
            .collect()
    }
}

/// Offline reaction analysis of a finished run's signal rows against an optional fault-free
/// reference run's.
pub fn analyse(
    schedule: &FaultSchedule,
    run: &[SignalRow],
    reference: Option<&[SignalRow]>,
) -> Vec<FaultReport> {
    let mut a = FaultAnalyser::new(schedule.clone(), reference.map(Arc::from));
    for row in run {
        a.observe(row);
    }
    a.reports()
}

/// The recorder's events for what the analysis found (`detected`, `reaction`, `recovered`).
pub fn reaction_events(reports: &[FaultReport], period_ns: u64) -> Vec<OutputFaultEvent> {
    let mut out = Vec::new();
    for r in reports {
        let ev = |time_s: f64, event: &str, detail: String| OutputFaultEvent {
            cycle: 0,
            time_s,
            event: event.into(),
            kind: r.kind.clone(),
            target: r.target.clone(),
            detail,
        };
        if let (Some(t), Some(by)) = (r.detected_s, &r.detected_by) {
            out.push(ev(t, "detected", format!("faults[{}] by {by}", r.index)));
        }
        if let Some(t) = r.time_to_safe_s {
            out.push(ev(
                r.start_s + t,
                "reaction",
                format!("faults[{}] entered {}", r.index, r.reaction),
            ));
        }
        if let (Some(e), Some(t)) = (r.end_s, r.recovery_s) {
            out.push(ev(e + t, "recovered", format!("faults[{}]", r.index)));
        }
    }
    let period_s = period_ns.max(1) as f64 * 1e-9;
    for e in &mut out {
        e.cycle = (e.time_s / period_s).round() as u64;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::test_support::{spec, MS};
    use crate::faults::FaultSpec;

    fn row(cycle: u64, state: EcuState, flags: u32) -> SignalRow {
        let t = cycle as f64 * 1e-3;
        SignalRow {
            t,
            cycle: cycle as f64,
            x: 27.8 * t,
            y: 0.0,
            ecu_state: f64::from(state.code()),
            monitor_flags: f64::from(flags),
            actuators_cycle: cycle as f64,
            sensors_cycle: cycle as f64,
            ..Default::default()
        }
    }

    #[test]
    fn analyser_measures_detection_reaction_recovery_and_effect() {
        let sched =
            FaultSchedule::new(&[spec("sensor-dropout", "yaw-rate", 1.0, Some(1.0))], 0, MS)
                .unwrap();
        let reference: Vec<SignalRow> = (0..4000).map(|k| row(k, EcuState::Normal, 0)).collect();
        let mut signals = Vec::new();
        for k in 0..4000u64 {
            let (state, flags) = match k {
                0 => (EcuState::Init, 0),
                1001..=1002 => (EcuState::Normal, 4),
                1003..=2049 => (EcuState::DegradedNoAfs, 4),
                _ => (EcuState::Normal, 0),
            };
            let mut r = row(k, state, flags);
            if (1000..2000).contains(&k) {
                // A bump of the yaw rate and the path after the fault, peaking at cycle 1500.
                let bump = 1.0 - ((k as f64 - 1500.0) / 500.0).abs();
                r.yaw_rate = 0.02 * bump;
                r.y = 0.3 * bump;
                r.steer_wheel_angle = -0.1 * bump;
                r.road_wheel_angle = 0.005 * bump;
            }
            signals.push(r);
        }
        let run = signals;
        let r = &analyse(&sched, &run, Some(&reference))[0];
        assert_eq!(r.kind, "sensor-dropout");
        assert_eq!(r.target, "yaw-rate");
        assert_eq!((r.start_s, r.end_s), (1.0, Some(2.0)));
        assert_eq!(r.active_cycles, 1000);
        assert_eq!(r.detection_latency_cycles, Some(1));
        assert_eq!(r.detected_s, Some(1.001));
        assert_eq!(r.detected_by.as_deref(), Some("ecu-monitor"));
        assert_eq!(r.reaction, "degraded-no-afs");
        assert!((r.time_to_safe_s.unwrap() - 0.003).abs() < 1e-12);
        assert!((r.recovery_s.unwrap() - 0.050).abs() < 1e-12);
        assert!(
            (r.peak_yaw_rate_error_rad_s.unwrap() - 0.02).abs() < 1e-12,
            "{r:?}"
        );
        assert!((r.peak_lateral_deviation_m.unwrap() - 0.3).abs() < 1e-9);
        assert!((r.peak_steer_wheel_angle_error_rad.unwrap() - 0.1).abs() < 1e-12);
        assert!((r.peak_road_wheel_angle_error_rad.unwrap() - 0.005).abs() < 1e-12);
        // Without a reference there are no effect figures, the rest stays.
        let r2 = &analyse(&sched, &run, None)[0];
        assert_eq!(r2.peak_lateral_deviation_m, None);
        assert_eq!(r2.detected_s, r.detected_s);
        // An undetected fault: nothing changes in the ECU.
        let quiet = reference.clone();
        let r3 = &analyse(&sched, &quiet, Some(&reference))[0];
        assert_eq!(
            (r3.detected_s, r3.reaction.as_str(), r3.time_to_safe_s),
            (None, "none", None)
        );
        assert_eq!(r3.peak_yaw_rate_error_rad_s, Some(0.0));
    }

    #[test]
    fn a_crash_is_detected_by_the_consumer_that_misses_its_output() {
        let s = FaultSpec {
            policy: Some(FailurePolicy::Restart),
            ..spec("process-crash", "ecu", 0.5, Some(0.1))
        };
        let sched = FaultSchedule::new(&[s], 0, MS).unwrap();
        let mut a = FaultAnalyser::new(sched, None);
        for k in 0..1000 {
            let mut r = row(
                k,
                if k == 0 {
                    EcuState::Init
                } else {
                    EcuState::Normal
                },
                0,
            );
            if (500..600).contains(&k) {
                // What the engine records while the ECU is dead: no command of this cycle.
                r.actuators_cycle = 0.0;
                r.ecu_state = 0.0;
                if k == 500 {
                    // The supervisor killed it: its own act, not a detection.
                    a.note_policy_taken(ParticipantId::Ecu.code(), k, FailurePolicy::Restart);
                }
            }
            // The plant takes the command of cycle k within cycle k (to apply it from k+1):
            // its record of 500 already says it is missing.
            let plant_missing = (500..600)
                .contains(&k)
                .then_some(ParticipantId::Plant.code());
            // The dead ECU's own (absent) record never counts.
            let ecu_missing = (500..600).contains(&k).then_some(ParticipantId::Ecu.code());
            a.observe_inputs(k, plant_missing.into_iter().chain(ecu_missing));
            a.observe(&r);
        }
        let r = &a.reports()[0];
        assert_eq!(r.detection_latency_cycles, Some(0));
        assert_eq!(r.detected_by.as_deref(), Some("plant-input-monitor"));
        assert_eq!(r.reaction, "restart");
        assert_eq!(r.recovery_s, Some(0.0));
    }

    #[test]
    fn an_abort_reason_counts_as_the_supervisors_detection() {
        let specs = [
            spec("process-freeze", "ecu", 0.5, None),
            spec("sensor-bias", "speed", 0.1, None),
        ];
        let specs = [
            specs[0].clone(),
            FaultSpec {
                value: Some(1.0),
                ..specs[1].clone()
            },
        ];
        let sched = FaultSchedule::new(&specs, 0, MS).unwrap();
        let mut a = FaultAnalyser::new(sched, None);
        for k in 0..700 {
            a.observe(&row(
                k,
                if k == 0 {
                    EcuState::Init
                } else {
                    EcuState::Normal
                },
                0,
            ));
        }
        // The plant waits for the frozen ECU and is the one reported hung.
        a.note_abort(&crate::abort::Abort::of(
            "plant",
            Some(700),
            crate::abort::AbortCause::Hung { timeout_s: 2.0 },
        ));
        let r = a.reports();
        assert_eq!(r[0].detection_latency_cycles, Some(200));
        assert_eq!(r[0].detected_by.as_deref(), Some("supervisor"));
        assert_eq!(r[0].reaction, "abort");
        assert_eq!(r[1].detected_s, None, "not a process fault");
    }
}
