//! The resolved fault schedule of one run: each [`FaultSpec`] as a [`ScheduledFault`] with
//! cycle-exact onset and end, a seed and its probability decisions, and per cycle the faults a
//! [`Tick`] carries ([`FaultSchedule::fill_tick`]) with their onset/clear [`FaultEdges`].
//!
//! Everything here is a pure function of (specs, scenario seed, period, cycle): the per-cycle
//! probability is drawn by random access into a ChaCha8 stream, so the same seed gives the same
//! faults in every run mode, evaluated in any order.

use bus_types::faults::FaultKind;
use bus_types::{FaultSlot, Tick, MAX_ACTIVE_FAULTS};
use rand::RngCore;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::spec::{
    target_name, FailurePolicy, FaultConfigError, FaultSpec, ProbabilityPer, CHECK_PERIOD_NS,
};
use crate::rows::FaultEvent as OutputFaultEvent;

/// Most faults one scenario may list (the onset/clear edges of a cycle are a `u64` bit set).
pub const MAX_SCHEDULED_FAULTS: usize = 64;

/// The error for a fault list of `n` entries when that is more than [`MAX_SCHEDULED_FAULTS`].
pub(super) fn too_many_faults(n: usize) -> Option<FaultConfigError> {
    (n > MAX_SCHEDULED_FAULTS).then(|| FaultConfigError {
        key: "faults".into(),
        reason: format!("at most {MAX_SCHEDULED_FAULTS} faults per scenario, got {n}"),
    })
}

use bus_types::faults::splitmix64 as mix;

/// The seed of fault `index` when the scenario gives none.
pub fn derive_seed(scenario_seed: u64, index: u64) -> u64 {
    mix(scenario_seed ^ mix(index.wrapping_add(0x5B5B)))
}

/// A uniform number in [0, 1) for (seed, stream, position), from ChaCha8 in counter mode:
/// random access by cycle, so the decision of cycle k never depends on which cycles were
/// evaluated before (the same in every mode and after a restart).
fn uniform(seed: u64, stream: u64, position: u64) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng.set_word_pos(u128::from(position) * 2);
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// One fault, resolved to cycles and codes.
#[derive(Debug, Clone, PartialEq)]
pub struct ScheduledFault {
    /// Index in the scenario's list.
    pub index: u32,
    /// Kind.
    pub kind: FaultKind,
    /// Target code.
    pub target: u32,
    /// Redundant channel (0 = A or the single-channel system, 1 = B).
    pub channel: u32,
    /// Kebab-case kind name.
    pub kind_name: String,
    /// Kebab-case target name.
    pub target_name: String,
    /// First faulty cycle.
    pub start_cycle: u64,
    /// First cycle after the fault (exclusive); None = permanent.
    pub end_cycle: Option<u64>,
    /// Resolved first parameter.
    pub param0: f64,
    /// Resolved second parameter.
    pub param1: f64,
    /// Seed for randomised effects and for the probability draws.
    pub seed: u64,
    /// Probability per cycle (1 = always within the window).
    pub per_cycle_probability: f64,
    /// False when a per-run probability decided that this fault does not happen in this run.
    pub occurs: bool,
    /// Participant-failure policy.
    pub policy: FailurePolicy,
}

/// The target's name with the channel suffix the scenario wrote (`fw-motor.b`), if any.
fn with_channel_suffix(name: String, written: &str) -> String {
    match written.rsplit_once('.') {
        Some((_, s @ ("a" | "b"))) => format!("{name}.{s}"),
        _ => name,
    }
}

impl ScheduledFault {
    /// The fault of spec `index` of a scenario, once [`FaultSpec::resolve`] has checked it and
    /// found its `kind`, target code and parameters: onset and end rounded to whole cycles of
    /// `period_ns`, the seed (the spec's, else derived from the scenario seed and the index) and
    /// the per-run probability draw.
    pub(super) fn from_checked(
        spec: &FaultSpec,
        index: usize,
        checked: &super::spec::CheckedFault,
        scenario_seed: u64,
        period_ns: u64,
    ) -> Self {
        let super::spec::CheckedFault {
            kind,
            target_code,
            channel,
            params,
        } = *checked;
        let period_s = period_ns as f64 * 1e-9;
        let start_cycle = (spec.start_s / period_s).round() as u64;
        let end_cycle = spec
            .duration_s
            .map(|d| start_cycle + ((d / period_s).round() as u64).max(1));
        let seed = spec
            .seed
            .unwrap_or_else(|| derive_seed(scenario_seed, index as u64));
        let probability = spec.probability.unwrap_or(1.0);
        let occurs = match spec.probability_per {
            ProbabilityPer::Run => uniform(seed, 1, 0) < probability,
            ProbabilityPer::Cycle => true,
        };
        ScheduledFault {
            index: index as u32,
            kind,
            target: target_code,
            channel,
            kind_name: spec.kind.clone(),
            target_name: if super::spec::REDUNDANT_CHANNELS
                .iter()
                .any(|(n, _)| *n == spec.target)
            {
                spec.target.clone()
            } else {
                with_channel_suffix(target_name(kind, target_code), &spec.target)
            },
            start_cycle,
            end_cycle,
            param0: params[0],
            param1: params[1],
            seed,
            per_cycle_probability: if spec.probability_per == ProbabilityPer::Cycle {
                probability
            } else {
                1.0
            },
            occurs,
            // A redundant ECU channel's loss is survived: the other takes over.
            policy: spec.policy.unwrap_or(
                if super::spec::REDUNDANT_CHANNELS
                    .iter()
                    .any(|(n, _)| *n == spec.target)
                {
                    FailurePolicy::Continue
                } else {
                    FailurePolicy::Abort
                },
            ),
        }
    }

    /// True if cycle `cycle` lies within the fault's window (ignoring probability).
    pub fn in_window(&self, cycle: u64) -> bool {
        cycle >= self.start_cycle && self.end_cycle.is_none_or(|e| cycle < e)
    }

    /// True if the fault is active in `cycle` (window, per-run and per-cycle probability).
    pub fn active(&self, cycle: u64) -> bool {
        if !self.occurs || !self.in_window(cycle) {
            return false;
        }
        self.per_cycle_probability >= 1.0
            || (self.per_cycle_probability > 0.0
                && uniform(self.seed, 0, cycle) < self.per_cycle_probability)
    }

    /// The slot the tick carries while the fault is active.
    pub fn slot(&self) -> FaultSlot {
        FaultSlot {
            kind: self.kind.code(),
            target: self.target,
            schedule_index: self.index,
            channel: self.channel,
            start_cycle: self.start_cycle,
            param0: self.param0,
            param1: self.param1,
            seed: self.seed,
        }
    }
}

/// Onset and clear edges of one cycle, as bit sets over schedule indices.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultEdges {
    /// Bit i set: fault i became active in this cycle.
    pub onset: u64,
    /// Bit i set: fault i was active in the previous cycle and is not in this one.
    pub clear: u64,
}

impl FaultEdges {
    /// True if nothing changed.
    pub fn is_empty(&self) -> bool {
        self.onset == 0 && self.clear == 0
    }

    /// The edges from the active set `before` (previous cycle) to the active set `now`.
    fn between(before: u64, now: u64) -> Self {
        Self {
            onset: now & !before,
            clear: before & !now,
        }
    }
}

/// Onset or clear of a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultEdge {
    /// The fault became active.
    Onset,
    /// The fault ended.
    Clear,
}

/// A fault event for the recording (`/faults` channel of recording.mcap).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultEvent {
    /// Cycle of the edge.
    pub cycle: u64,
    /// Simulated time of the edge \[s\].
    pub time_s: f64,
    /// Index of the fault in the scenario.
    pub index: u32,
    /// Kebab-case kind.
    pub kind: String,
    /// Kebab-case target.
    pub target: String,
    /// Onset or clear.
    pub edge: FaultEdge,
    /// Resolved parameters.
    pub param0: f64,
    /// Second parameter.
    pub param1: f64,
}

/// The resolved fault schedule of one run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultSchedule {
    faults: Vec<ScheduledFault>,
    period_ns: u64,
}

impl FaultSchedule {
    /// Resolves `specs` with the scenario seed and cycle period. Fails with every problem found,
    /// including more than [`MAX_ACTIVE_FAULTS`] faults whose windows overlap in one cycle.
    pub fn new(
        specs: &[FaultSpec],
        scenario_seed: u64,
        period_ns: u64,
    ) -> Result<Self, Vec<FaultConfigError>> {
        let mut errs = Vec::new();
        let mut faults = Vec::with_capacity(specs.len());
        errs.extend(too_many_faults(specs.len()));
        if period_ns == 0 {
            errs.push(FaultConfigError {
                key: "timing.period".into(),
                reason: "period must be > 0".into(),
            });
            return Err(errs);
        }
        for (i, s) in specs.iter().enumerate() {
            match s.resolve(i, scenario_seed, period_ns) {
                Ok(f) => faults.push(f),
                Err(e) => errs.extend(e),
            }
        }
        // Overlap: the number of open windows only rises at an onset, so checking every onset
        // cycle finds the maximum.
        for f in &faults {
            let open = faults.iter().filter(|g| g.in_window(f.start_cycle)).count();
            if open > MAX_ACTIVE_FAULTS {
                errs.push(FaultConfigError {
                    key: format!("faults[{}].start_s", f.index),
                    reason: format!(
                        "{open} faults would be active at once at cycle {}; a tick carries at most {MAX_ACTIVE_FAULTS}",
                        f.start_cycle
                    ),
                });
                break;
            }
        }
        if errs.is_empty() {
            Ok(Self { faults, period_ns })
        } else {
            Err(errs)
        }
    }

    /// An empty schedule.
    pub fn empty(period_ns: u64) -> Self {
        Self {
            faults: Vec::new(),
            period_ns,
        }
    }

    /// The resolved faults, in scenario order.
    pub fn faults(&self) -> &[ScheduledFault] {
        &self.faults
    }

    /// True if there are no faults.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// Cycle period \[ns\].
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Simulated time of the start of `cycle` \[s\]. Divides (not multiply by 1e-9): correctly
    /// rounded, so 1001 cycles of 1 ms are 1.001 s.
    pub fn time_s(&self, cycle: u64) -> f64 {
        cycle as f64 * self.period_ns as f64 / 1e9
    }

    /// Bit set of the faults active in `cycle`.
    pub fn active_mask(&self, cycle: u64) -> u64 {
        let mut m = 0u64;
        for (i, f) in self.faults.iter().enumerate() {
            if f.active(cycle) {
                m |= 1 << i;
            }
        }
        m
    }

    /// Writes the faults active in `tick.cycle` into the tick (replacing what was there) and
    /// returns the onset/clear edges of this cycle. No allocation; a pure function of the cycle.
    pub fn fill_tick(&self, tick: &mut Tick) -> FaultEdges {
        let now = self.active_mask(tick.cycle);
        let before = if tick.cycle == 0 {
            0
        } else {
            self.active_mask(tick.cycle - 1)
        };
        tick.faults = [FaultSlot::default(); MAX_ACTIVE_FAULTS];
        let mut n = 0;
        for (i, f) in self.faults.iter().enumerate() {
            // The overlap check in `new` keeps n within the array.
            if now & (1 << i) != 0 && n < MAX_ACTIVE_FAULTS {
                tick.faults[n] = f.slot();
                n += 1;
            }
        }
        tick.active_faults = n as u32;
        FaultEdges::between(before, now)
    }

    /// The events of one cycle's edges (allocates: for the recorder's thread, not the clock's).
    pub fn events_of(&self, cycle: u64, edges: FaultEdges) -> Vec<FaultEvent> {
        let mut out = Vec::new();
        for (i, f) in self.faults.iter().enumerate() {
            for (mask, edge) in [
                (edges.clear, FaultEdge::Clear),
                (edges.onset, FaultEdge::Onset),
            ] {
                if mask & (1 << i) != 0 {
                    out.push(FaultEvent {
                        cycle,
                        time_s: self.time_s(cycle),
                        index: f.index,
                        kind: f.kind_name.clone(),
                        target: f.target_name.clone(),
                        edge,
                        param0: f.param0,
                        param1: f.param1,
                    });
                }
            }
        }
        out
    }

    /// Every onset/clear event of a run of `cycles` cycles, in time order.
    pub fn events(&self, cycles: u64) -> Vec<FaultEvent> {
        let mut out = Vec::new();
        let mut before = 0u64;
        for k in 0..cycles {
            let now = self.active_mask(k);
            if now != before {
                out.extend(self.events_of(k, FaultEdges::between(before, now)));
            }
            before = now;
        }
        out
    }

    /// The process faults of the schedule, for the
    /// [`ProcessFaultInjector`](super::ProcessFaultInjector).
    pub fn process_faults(&self) -> impl Iterator<Item = &ScheduledFault> {
        self.faults
            .iter()
            .filter(|f| f.kind.is_process() && f.occurs)
    }

    /// True if any fault needs real processes (signals), i.e. cannot run in inprocess mode.
    pub fn needs_processes(&self) -> bool {
        self.faults.iter().any(|f| f.kind.stops_process())
    }
}

/// The recorder's events for one cycle's onset/clear edges (`injected` / `cleared`), for the
/// MCAP `/faults` channel and the report. Allocates: call it only when `edges` is not empty.
pub fn recorder_events(
    schedule: &FaultSchedule,
    cycle: u64,
    edges: FaultEdges,
) -> Vec<OutputFaultEvent> {
    schedule
        .events_of(cycle, edges)
        .into_iter()
        .map(|e| OutputFaultEvent {
            cycle: e.cycle,
            time_s: e.time_s,
            event: match e.edge {
                FaultEdge::Onset => "injected".into(),
                FaultEdge::Clear => "cleared".into(),
            },
            kind: e.kind,
            target: e.target,
            detail: format!(
                "faults[{}] param0={} param1={}",
                e.index, e.param0, e.param1
            ),
        })
        .collect()
}

impl FaultSpec {
    /// Resolves the spec (entry `i` of the file) into cycles, codes, parameters and its seed.
    pub fn resolve(
        &self,
        i: usize,
        scenario_seed: u64,
        period_ns: u64,
    ) -> Result<ScheduledFault, Vec<FaultConfigError>> {
        let c = self.checked(i)?;
        Ok(ScheduledFault::from_checked(
            self,
            i,
            &c,
            scenario_seed,
            period_ns,
        ))
    }
}

/// Validates a scenario's whole fault list: each entry, the list length, and that no cycle has
/// more than [`MAX_ACTIVE_FAULTS`](bus_types::MAX_ACTIVE_FAULTS) faults active at once.
pub fn validate_faults(specs: &[FaultSpec]) -> Vec<FaultConfigError> {
    let mut errs: Vec<FaultConfigError> = specs
        .iter()
        .enumerate()
        .flat_map(|(i, s)| s.validate(i))
        .collect();
    errs.extend(too_many_faults(specs.len()));
    if errs.is_empty() {
        if let Err(e) = FaultSchedule::new(specs, 0, CHECK_PERIOD_NS) {
            errs.extend(e);
        }
    }
    errs
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::test_support::{spec, MS};
    use bus_types::faults::SensorChannel;

    #[test]
    fn onset_and_end_fall_on_exact_cycles() {
        for (period_ns, start_cycle, end_cycle) in
            [(MS, 1500, 1750), (MS / 2, 3000, 3500), (2 * MS, 750, 875)]
        {
            let s = spec("sensor-dropout", "steer-wheel-angle", 1.5, Some(0.25));
            let sched = FaultSchedule::new(&[s], 7, period_ns).unwrap();
            let mut onsets = Vec::new();
            let mut clears = Vec::new();
            for k in 0..4000 {
                let mut t = Tick::step(k, period_ns);
                let e = sched.fill_tick(&mut t);
                let active = (start_cycle..end_cycle).contains(&k);
                assert_eq!(t.active_faults, active as u32, "cycle {k}");
                if active {
                    let f = t.faults()[0];
                    assert_eq!(f.kind, FaultKind::SensorDropout.code());
                    assert_eq!(f.target, SensorChannel::SteerWheelAngle.code());
                    assert_eq!(f.start_cycle, start_cycle);
                    assert_eq!(f.schedule_index, 0);
                }
                if e.onset != 0 {
                    onsets.push(k);
                }
                if e.clear != 0 {
                    clears.push(k);
                }
            }
            assert_eq!(onsets, vec![start_cycle]);
            assert_eq!(clears, vec![end_cycle]);
            let ev = sched.events(4000);
            assert_eq!(ev.len(), 2);
            assert_eq!((ev[0].cycle, ev[0].edge), (start_cycle, FaultEdge::Onset));
            assert_eq!((ev[1].cycle, ev[1].edge), (end_cycle, FaultEdge::Clear));
        }
    }

    #[test]
    fn permanent_fault_stays_and_fault_at_cycle_zero_has_an_onset() {
        let sched =
            FaultSchedule::new(&[spec("message-loss", "sensors", 0.0, None)], 0, MS).unwrap();
        let mut t = Tick::step(0, MS);
        assert_eq!(sched.fill_tick(&mut t).onset, 1);
        for k in [1, 10, 1_000_000] {
            let mut t = Tick::step(k, MS);
            assert!(sched.fill_tick(&mut t).is_empty());
            assert_eq!(t.active_faults, 1);
        }
    }

    #[test]
    fn per_cycle_probability_is_seeded_deterministic_and_has_the_asked_rate() {
        let s = FaultSpec {
            probability: Some(0.3),
            ..spec("message-loss", "sensors", 0.0, None)
        };
        let a = FaultSchedule::new(std::slice::from_ref(&s), 11, MS).unwrap();
        let b = FaultSchedule::new(std::slice::from_ref(&s), 11, MS).unwrap();
        let c = FaultSchedule::new(std::slice::from_ref(&s), 12, MS).unwrap();
        let n = 20_000u64;
        let ma: Vec<u64> = (0..n).map(|k| a.active_mask(k)).collect();
        let mb: Vec<u64> = (0..n).map(|k| b.active_mask(k)).collect();
        let mc: Vec<u64> = (0..n).map(|k| c.active_mask(k)).collect();
        assert_eq!(ma, mb, "same seed, same faulty cycles");
        assert_ne!(ma, mc, "another scenario seed, another pattern");
        // Random access: evaluating cycles backwards gives the same answer.
        assert!((0..n).rev().all(|k| a.active_mask(k) == ma[k as usize]));
        let hits = ma.iter().filter(|m| **m != 0).count() as f64;
        let sd = (n as f64 * 0.3 * 0.7).sqrt();
        assert!((hits - 0.3 * n as f64).abs() < 5.0 * sd, "hits {hits}");
        // The slot content is bit-identical between the two schedules.
        let (mut ta, mut tb) = (Tick::step(5, MS), Tick::step(5, MS));
        a.fill_tick(&mut ta);
        b.fill_tick(&mut tb);
        for (x, y) in ta.faults.iter().zip(&tb.faults) {
            assert_eq!(x.seed, y.seed);
            assert_eq!(x.param0.to_bits(), y.param0.to_bits());
        }
        // An explicit fault seed overrides the scenario seed.
        let s2 = FaultSpec {
            seed: Some(99),
            ..s
        };
        let d = FaultSchedule::new(std::slice::from_ref(&s2), 1, MS).unwrap();
        let e = FaultSchedule::new(std::slice::from_ref(&s2), 2, MS).unwrap();
        assert!((0..2000).all(|k| d.active_mask(k) == e.active_mask(k)));
    }

    #[test]
    fn per_run_probability_decides_once_per_seed() {
        let s = FaultSpec {
            probability: Some(0.25),
            probability_per: ProbabilityPer::Run,
            ..spec("sensor-dropout", "yaw-rate", 0.5, Some(0.1))
        };
        let mut happened = 0;
        for seed in 0..2000u64 {
            let sched = FaultSchedule::new(std::slice::from_ref(&s), seed, MS).unwrap();
            let active: Vec<bool> = (500..600).map(|k| sched.active_mask(k) != 0).collect();
            // Whole window or nothing.
            assert!(active.iter().all(|a| *a == active[0]));
            happened += active[0] as u32;
        }
        let sd = (2000.0f64 * 0.25 * 0.75).sqrt();
        assert!((f64::from(happened) - 500.0).abs() < 5.0 * sd, "{happened}");
    }
}
