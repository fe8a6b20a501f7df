//! Fault schedule, process-fault injection and reaction measurement.
//!
//! A scenario lists its faults as `[[faults]]` tables ([`FaultSpec`]). The supervisor resolves
//! them once into a [`FaultSchedule`] (cycle-exact onset and end, per-fault seeds, probability
//! decisions) and, every cycle, writes the active faults into the [`Tick`] with
//! [`FaultSchedule::fill_tick`]. Every participant sees the same tick, so each fault is applied
//! where it physically happens: sensor and actuator faults in the plant's models, communication
//! faults in [`bus_types::comm_faults::CommFaultLayer`] between producer and consumer, process
//! faults by the supervisor itself through [`ProcessFaultInjector`]. Because the schedule is a
//! pure function of (specs, seed, period, cycle), the same seed gives the same faults in every
//! run mode.
//!
//! After a run, [`analyse`] turns the recorded signals into one [`FaultReport`] per fault:
//! when the ECU noticed, what it did, how long it took to reach a safe state, and how far the
//! car strayed from the fault-free reference run. See docs/faults.md.

use bus_types::faults::{Actuator, FaultKind, SensorChannel, Topic};
use bus_types::{EcuState, FaultSlot, ParticipantId, Tick, MAX_ACTIVE_FAULTS};
use rand::RngCore;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

use crate::output::{FaultEvent as OutputFaultEvent, RunData, SignalRow};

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
}

/// Most faults one scenario may list (the onset/clear edges of a cycle are a `u64` bit set).
pub const MAX_SCHEDULED_FAULTS: usize = 64;

/// Longest message delay a communication fault can impose \[cycles\]; the ring buffer of
/// [`bus_types::comm_faults::CommFaultLayer`] has this many slots.
pub const MAX_DELAY_CYCLES: u64 = bus_types::comm_faults::MAX_DELAY_CYCLES as u64;

/// Most extra copies a babbling fault can add in one cycle.
pub const MAX_BABBLE_COPIES: u64 = (bus_types::comm_faults::MAX_DELIVERY - 1) as u64;

/// What the supervisor does when a participant dies or hangs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FailurePolicy {
    /// Stop the run, exit status 1, `abort_reason` names the participant and the cycle.
    #[default]
    Abort,
    /// Restart the participant (or, after a freeze, resume it) and resynchronise it to the
    /// current cycle; the run goes on.
    Restart,
}

/// Whether a `probability` is drawn once per run or once per active cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProbabilityPer {
    /// Intermittent fault: each cycle of the window is faulty with the given probability.
    #[default]
    Cycle,
    /// The fault happens in this run (for its whole window) with the given probability.
    Run,
}

/// One `[[faults]]` entry of a scenario.
///
/// Parameters are given either by name (`value`, `gain`, `sigma`, ... — which names a kind
/// takes is in docs/faults.md and [`param_names`]) or raw as `param0`/`param1`, not both.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// Kebab-case [`FaultKind`] name, e.g. `"sensor-dropout"`.
    pub kind: String,
    /// Kebab-case target: a sensor channel (`"steer-wheel-angle"`), a topic (`"sensors"`), a
    /// motor (`"fw-motor"`) or a participant (`"ecu"`), depending on the kind.
    #[serde(default)]
    pub target: String,
    /// Onset \[s\]; rounded to the nearest cycle.
    #[serde(default)]
    pub start_s: f64,
    /// Duration \[s\]; absent = permanent (until the end of the run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// Raw first parameter (see [`FaultSlot::param0`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub param0: Option<f64>,
    /// Raw second parameter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub param1: Option<f64>,
    /// Added or substituted value (bias, spike amplitude, out-of-range value) [channel unit].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// Multiplier of a gain fault [-].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain: Option<f64>,
    /// Standard deviation of a noise fault [channel unit].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// Drift rate [channel unit / s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate: Option<f64>,
    /// Quantisation step [channel unit].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<f64>,
    /// Spike repetition period \[cycles\]; 0 = a single spike.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period_cycles: Option<f64>,
    /// Message delay \[cycles\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycles: Option<f64>,
    /// Signed offset added to the sequence counter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset: Option<f64>,
    /// Number of payload bits flipped per sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flips: Option<f64>,
    /// Extra copies per cycle of a babbling producer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub copies: Option<f64>,
    /// Saturation limit: \[V\] for voltage-saturation, [N m] for torque-limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limit: Option<f64>,
    /// CPU time burnt per cycle by a deadline overrun \[ms\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub burn_ms: Option<f64>,
    /// Probability in [0, 1] that the fault is active (see `probability_per`); absent = 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probability: Option<f64>,
    /// `"cycle"` (default, intermittent) or `"run"`.
    #[serde(default)]
    pub probability_per: ProbabilityPer,
    /// Per-fault seed; absent = derived from the scenario seed and the fault's index.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Participant-failure policy for process faults (default abort).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<FailurePolicy>,
}

/// A fault-configuration error naming the scenario key, e.g. `faults[2].target`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct FaultConfigError {
    /// Dotted key with the index of the fault.
    pub key: String,
    /// Why it is wrong.
    pub reason: String,
}

/// `"SteerWheelAngle"` -> `"steer-wheel-angle"`.
pub fn kebab(name: &str) -> String {
    let mut out = String::with_capacity(name.len() + 4);
    for (i, c) in name.chars().enumerate() {
        if c.is_ascii_uppercase() {
            if i > 0 {
                out.push('-');
            }
            out.push(c.to_ascii_lowercase());
        } else {
            out.push(c);
        }
    }
    out
}

/// Parses a kebab-case fault kind name (`None` is not a kind a user can ask for).
pub fn parse_kind(name: &str) -> Option<FaultKind> {
    FaultKind::ALL
        .iter()
        .copied()
        .find(|k| *k != FaultKind::None && kebab(k.name()) == name)
}

/// The kebab-case names of every fault kind.
pub fn kind_names() -> Vec<String> {
    FaultKind::ALL
        .iter()
        .filter(|k| **k != FaultKind::None)
        .map(|k| kebab(k.name()))
        .collect()
}

/// Target names valid for `kind`, and the code each maps to.
pub fn targets_of(kind: FaultKind) -> Vec<(String, u32)> {
    if kind.is_sensor() {
        SensorChannel::ALL
            .iter()
            .map(|c| (kebab(c.name()), c.code()))
            .collect()
    } else if kind.is_communication() {
        Topic::ALL
            .iter()
            .map(|t| (kebab(t.name()), t.code()))
            .collect()
    } else if kind.is_actuator() {
        Actuator::ALL
            .iter()
            .map(|a| (kebab(a.name()), a.code()))
            .collect()
    } else if kind == FaultKind::DriverLoss {
        vec![("driver".into(), ParticipantId::Driver.code())]
    } else {
        [
            ParticipantId::Driver,
            ParticipantId::Plant,
            ParticipantId::Ecu,
        ]
        .iter()
        .map(|p| (kebab(p.name()), p.code()))
        .collect()
    }
}

/// Kebab-case name of the target code of a slot of `kind`.
pub fn target_name(kind: FaultKind, code: u32) -> String {
    targets_of(kind)
        .into_iter()
        .find(|(_, c)| *c == code)
        .map(|(n, _)| n)
        .unwrap_or_else(|| format!("#{code}"))
}

/// A named parameter: its name, whether it is required, its default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamName {
    /// Scenario key.
    pub name: &'static str,
    /// Default when absent; `None` = required.
    pub default: Option<f64>,
}

const fn req(name: &'static str) -> ParamName {
    ParamName {
        name,
        default: None,
    }
}
const fn opt(name: &'static str, default: f64) -> ParamName {
    ParamName {
        name,
        default: Some(default),
    }
}

/// The named parameters of `kind` that map to `param0` and `param1`.
pub fn param_names(kind: FaultKind) -> [Option<ParamName>; 2] {
    use FaultKind as K;
    match kind {
        K::SensorBias | K::SensorOutOfRange => [Some(req("value")), None],
        K::SensorGain => [Some(req("gain")), None],
        K::SensorNoise => [Some(req("sigma")), None],
        K::SensorDrift => [Some(req("rate")), None],
        K::SensorSpike => [Some(req("value")), Some(opt("period_cycles", 0.0))],
        K::SensorQuantisation => [Some(req("step")), None],
        K::MessageDelay => [Some(req("cycles")), None],
        K::SequenceCorruption => [Some(opt("offset", -1.0)), None],
        K::BitFlip => [Some(opt("flips", 1.0)), None],
        K::Babbling => [Some(opt("copies", 1.0)), None],
        K::VoltageSaturation | K::TorqueLimit => [Some(req("limit")), None],
        K::DeadlineOverrun => [Some(req("burn_ms")), None],
        _ => [None, None],
    }
}

impl FaultSpec {
    /// A spec with kind, target and onset; everything else default (permanent, no params).
    pub fn new(kind: &str, target: &str, start_s: f64) -> Self {
        Self {
            kind: kind.into(),
            target: target.into(),
            start_s,
            ..Default::default()
        }
    }

    /// Named parameters that are set, as (name, value).
    fn named(&self) -> [(&'static str, Option<f64>); 12] {
        [
            ("value", self.value),
            ("gain", self.gain),
            ("sigma", self.sigma),
            ("rate", self.rate),
            ("step", self.step),
            ("period_cycles", self.period_cycles),
            ("cycles", self.cycles),
            ("offset", self.offset),
            ("flips", self.flips),
            ("copies", self.copies),
            ("limit", self.limit),
            ("burn_ms", self.burn_ms),
        ]
    }

    /// Checks this spec (index `i` in the scenario) and returns every problem found.
    pub fn validate(&self, i: usize) -> Vec<FaultConfigError> {
        match self.resolve(i, 0, 1_000_000) {
            Ok(_) => Vec::new(),
            Err(e) => e,
        }
    }

    /// Resolves the spec into cycles, codes and parameters.
    pub fn resolve(
        &self,
        i: usize,
        scenario_seed: u64,
        period_ns: u64,
    ) -> Result<ScheduledFault, Vec<FaultConfigError>> {
        let mut errs = Vec::new();
        let mut err = |field: &str, reason: String| {
            errs.push(FaultConfigError {
                key: format!("faults[{i}].{field}"),
                reason,
            });
        };
        let kind = parse_kind(&self.kind);
        if kind.is_none() {
            err(
                "kind",
                format!(
                    "unknown fault kind \"{}\"; expected one of {}",
                    self.kind,
                    kind_names().join(", ")
                ),
            );
        }
        let kind = kind.unwrap_or(FaultKind::None);
        let mut target_code = 0;
        if kind != FaultKind::None {
            let targets = targets_of(kind);
            let wanted = if self.target.is_empty() && kind == FaultKind::DriverLoss {
                "driver"
            } else {
                &self.target
            };
            match targets.iter().find(|(n, _)| n == wanted) {
                Some((_, c)) => target_code = *c,
                None => {
                    let names: Vec<&str> = targets.iter().map(|(n, _)| n.as_str()).collect();
                    err(
                        "target",
                        format!(
                            "\"{}\" is not a target of {}; expected one of {}",
                            self.target,
                            self.kind,
                            names.join(", ")
                        ),
                    )
                }
            }
        }
        if !self.start_s.is_finite() || self.start_s < 0.0 {
            err(
                "start_s",
                format!("must be a finite time >= 0 s, got {}", self.start_s),
            );
        }
        if let Some(d) = self.duration_s {
            if !d.is_finite() || d <= 0.0 {
                err(
                    "duration_s",
                    format!("must be > 0 s (omit it for a permanent fault), got {d}"),
                );
            }
        }
        if let Some(p) = self.probability {
            if !(0.0..=1.0).contains(&p) {
                err("probability", format!("must be within 0..1, got {p}"));
            }
        }
        if self.policy.is_some() && !kind.is_process() && kind != FaultKind::None {
            err(
                "policy",
                format!(
                    "only process faults take a failure policy, not {}",
                    self.kind
                ),
            );
        }
        if self.policy == Some(FailurePolicy::Restart) && kind == FaultKind::DeadlineOverrun {
            err(
                "policy",
                "a deadline overrun does not stop the process; use abort or omit it".into(),
            );
        }

        // Parameters: named ones allowed by the kind, or raw param0/param1.
        let names = param_names(kind);
        let allowed: Vec<&str> = names.iter().flatten().map(|p| p.name).collect();
        for (name, v) in self.named() {
            if v.is_some() && !allowed.contains(&name) && kind != FaultKind::None {
                let hint = if allowed.is_empty() {
                    "it takes no parameters".to_string()
                } else {
                    format!("it takes {}", allowed.join(", "))
                };
                err(name, format!("not a parameter of {}; {hint}", self.kind));
            }
        }
        let mut params = [0.0f64; 2];
        for (slot, (pname, raw)) in [
            (0usize, ("param0", self.param0)),
            (1, ("param1", self.param1)),
        ] {
            let named = names[slot];
            let named_val = named.and_then(|n| {
                self.named()
                    .iter()
                    .find(|(k, _)| *k == n.name)
                    .and_then(|(_, v)| *v)
            });
            let v = match (raw, named_val, named) {
                (Some(_), Some(_), Some(n)) => {
                    err(
                        pname,
                        format!("give either {pname} or {}, not both", n.name),
                    );
                    0.0
                }
                (Some(r), _, _) => r,
                (None, Some(v), _) => v,
                (None, None, Some(n)) => match n.default {
                    Some(d) => d,
                    None => {
                        err(
                            n.name,
                            format!("{} needs {} (or {pname})", self.kind, n.name),
                        );
                        0.0
                    }
                },
                (None, None, None) => 0.0,
            };
            if !v.is_finite() {
                err(pname, format!("must be finite, got {v}"));
            }
            params[slot] = v;
        }
        use FaultKind as K;
        let p0 = params[0];
        let p0_key = names[0].map(|n| n.name).unwrap_or("param0");
        let whole = |v: f64| v.fract() == 0.0;
        match kind {
            K::SensorNoise | K::SensorQuantisation if p0 <= 0.0 => {
                err(p0_key, format!("must be > 0, got {p0}"))
            }
            K::SensorSpike if params[1] < 0.0 || !whole(params[1]) => err(
                "period_cycles",
                format!("must be a whole number >= 0, got {}", params[1]),
            ),
            K::MessageDelay if !(whole(p0) && p0 >= 1.0 && p0 <= MAX_DELAY_CYCLES as f64) => err(
                p0_key,
                format!("must be a whole number of cycles in 1..={MAX_DELAY_CYCLES}, got {p0}"),
            ),
            K::SequenceCorruption if !whole(p0) || p0 == 0.0 => {
                err(p0_key, format!("must be a non-zero whole number, got {p0}"))
            }
            K::BitFlip if !(whole(p0) && (1.0..=64.0).contains(&p0)) => err(
                p0_key,
                format!("must be a whole number in 1..=64, got {p0}"),
            ),
            K::Babbling if !(whole(p0) && p0 >= 1.0 && p0 <= MAX_BABBLE_COPIES as f64) => err(
                p0_key,
                format!("must be a whole number in 1..={MAX_BABBLE_COPIES}, got {p0}"),
            ),
            K::VoltageSaturation | K::TorqueLimit if p0 < 0.0 => {
                err(p0_key, format!("must be >= 0, got {p0}"))
            }
            K::DeadlineOverrun if p0 <= 0.0 => err(p0_key, format!("must be > 0 ms, got {p0}")),
            _ => {}
        }
        if kind == FaultKind::ProcessFreeze
            && self.duration_s.is_none()
            && self.policy == Some(FailurePolicy::Restart)
        {
            err(
                "duration_s",
                "a freeze with the restart policy needs a duration (when to SIGCONT)".into(),
            );
        }
        if !errs.is_empty() {
            return Err(errs);
        }

        let period_s = period_ns as f64 * 1e-9;
        let start_cycle = (self.start_s / period_s).round() as u64;
        let end_cycle = self
            .duration_s
            .map(|d| start_cycle + ((d / period_s).round() as u64).max(1));
        let seed = self
            .seed
            .unwrap_or_else(|| derive_seed(scenario_seed, i as u64));
        let probability = self.probability.unwrap_or(1.0);
        let occurs = match self.probability_per {
            ProbabilityPer::Run => uniform(seed, 1, 0) < probability,
            ProbabilityPer::Cycle => true,
        };
        Ok(ScheduledFault {
            index: i as u32,
            kind,
            target: target_code,
            kind_name: self.kind.clone(),
            target_name: target_name(kind, target_code),
            start_cycle,
            end_cycle,
            param0: params[0],
            param1: params[1],
            seed,
            per_cycle_probability: if self.probability_per == ProbabilityPer::Cycle {
                probability
            } else {
                1.0
            },
            occurs,
            policy: self.policy.unwrap_or_default(),
        })
    }
}

/// Validates a scenario's whole fault list: each entry, the list length, and that no cycle has
/// more than [`MAX_ACTIVE_FAULTS`] faults active at once.
pub fn validate_faults(specs: &[FaultSpec]) -> Vec<FaultConfigError> {
    let mut errs: Vec<FaultConfigError> = specs
        .iter()
        .enumerate()
        .flat_map(|(i, s)| s.validate(i))
        .collect();
    if specs.len() > MAX_SCHEDULED_FAULTS {
        errs.push(FaultConfigError {
            key: "faults".into(),
            reason: format!(
                "at most {MAX_SCHEDULED_FAULTS} faults per scenario, got {}",
                specs.len()
            ),
        });
    }
    if errs.is_empty() {
        if let Err(e) = FaultSchedule::new(specs, 0, 1_000_000) {
            errs.extend(e);
        }
    }
    errs
}

/// SplitMix64 finaliser: decorrelates neighbouring seeds.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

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

impl ScheduledFault {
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
            reserved: 0,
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
        if specs.len() > MAX_SCHEDULED_FAULTS {
            errs.push(FaultConfigError {
                key: "faults".into(),
                reason: format!(
                    "at most {MAX_SCHEDULED_FAULTS} faults per scenario, got {}",
                    specs.len()
                ),
            });
        }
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
        FaultEdges {
            onset: now & !before,
            clear: before & !now,
        }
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
                        time_s: cycle as f64 * self.period_ns as f64 / 1e9,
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
                out.extend(self.events_of(
                    k,
                    FaultEdges {
                        onset: now & !before,
                        clear: before & !now,
                    },
                ));
            }
            before = now;
        }
        out
    }

    /// The process faults of the schedule, for [`ProcessFaultInjector`].
    pub fn process_faults(&self) -> impl Iterator<Item = &ScheduledFault> {
        self.faults
            .iter()
            .filter(|f| f.kind.is_process() && f.occurs)
    }

    /// True if any fault needs real processes (signals), i.e. cannot run in inprocess mode.
    pub fn needs_processes(&self) -> bool {
        self.faults.iter().any(|f| {
            matches!(
                f.kind,
                FaultKind::ProcessFreeze | FaultKind::ProcessCrash | FaultKind::DriverLoss
            )
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Process faults
// ---------------------------------------------------------------------------------------------

/// A request the injector cannot carry out itself: the engine owns the processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProcessRequest {
    /// Nothing to do.
    None,
    /// Start the participant again and resynchronise it to the current cycle (restart policy).
    Restart(ParticipantId),
    /// The participant was resumed (SIGCONT); the engine should wait for it to catch up.
    Resumed(ParticipantId),
}

/// What happened to a process fault in one cycle (for the recording and the abort reason).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProcessAction {
    /// Index of the fault in the scenario.
    pub index: u32,
    /// Participant acted on.
    pub participant: ParticipantId,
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
    pub fn policy_for(&self, participant: ParticipantId, cycle: u64) -> FailurePolicy {
        self.faults
            .iter()
            .filter(|f| f.target == participant.code() && f.start_cycle <= cycle)
            .max_by_key(|f| f.start_cycle)
            .map(|f| f.policy)
            .unwrap_or_default()
    }

    /// Acts for `cycle`: sends the due signals through `kill` (normally [`send_signal`]) to the
    /// pids from `pid_of`, and returns what was done and what the engine must do next.
    pub fn on_cycle(
        &self,
        cycle: u64,
        mut pid_of: impl FnMut(ParticipantId) -> Option<i32>,
        mut kill: impl FnMut(i32, i32) -> bool,
    ) -> ProcessActions {
        let mut out = ProcessActions::new();
        for f in &self.faults {
            let Ok(p) = ParticipantId::try_from(f.target) else {
                continue;
            };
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
    let t0 = std::time::Instant::now();
    let want = std::time::Duration::from_secs_f64(ms * 1e-3);
    while t0.elapsed() < want {
        std::hint::spin_loop();
    }
    t0.elapsed().as_nanos() as u64
}

// ---------------------------------------------------------------------------------------------
// Reaction measurement
// ---------------------------------------------------------------------------------------------

/// Per-fault state of the analysis.
#[derive(Debug, Clone, Copy, Default)]
struct Track {
    baseline_state: u32,
    active_cycles: u64,
    detected: Option<(u64, Detector)>,
    reaction_state: Option<(u64, u32)>,
    recovered: Option<u64>,
    peaks: [f64; 4],
    have_reference: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Detector {
    Monitor,
    State,
    Supervisor,
}

impl Detector {
    fn name(self) -> &'static str {
        match self {
            Detector::Monitor => "ecu-monitor",
            Detector::State => "ecu-state",
            Detector::Supervisor => "supervisor",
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
fn lateral_deviation(reference: &[SignalRow], same_time: &SignalRow, row: &SignalRow) -> f64 {
    let monotonic = reference.len() > 1 && reference[0].x < reference[reference.len() - 1].x;
    if monotonic && row.x >= reference[0].x && row.x <= reference[reference.len() - 1].x {
        let j = reference.partition_point(|r| r.x < row.x);
        if j > 0 && j < reference.len() && reference[j].x > reference[j - 1].x {
            let (a, b) = (&reference[j - 1], &reference[j]);
            let w = (row.x - a.x) / (b.x - a.x);
            return (row.y - (a.y + w * (b.y - a.y))).abs();
        }
    }
    (row.y - same_time.y).abs()
}

impl FaultAnalyser {
    /// An analyser for `schedule`; `reference` is the fault-free run's signals (one row per
    /// cycle), shared because a campaign compares many runs with one reference.
    pub fn new(schedule: FaultSchedule, reference: Option<Arc<[SignalRow]>>) -> Self {
        let n = schedule.faults().len();
        Self {
            schedule,
            reference,
            tracks: vec![
                Track {
                    baseline_state: EcuState::Normal.code(),
                    ..Default::default()
                };
                n
            ],
            prev_state: EcuState::Init.code(),
            policies_taken: vec![None; n],
        }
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
        let errors = reference.map(|(r, same)| {
            [
                (row.yaw_rate - same.yaw_rate).abs(),
                lateral_deviation(r, same, row),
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
            // A process fault shows as the participant's output of the cycle missing from the
            // record: the supervisor's per-cycle completeness check is what finds it.
            let output_missing = f.kind.is_process()
                && cycle > 0
                && match ParticipantId::try_from(f.target) {
                    Ok(ParticipantId::Ecu) => row.actuators_cycle != row.cycle,
                    Ok(ParticipantId::Plant) => row.sensors_cycle != row.cycle,
                    _ => false,
                };
            if t.detected.is_none() && !ended {
                if output_missing {
                    t.detected = Some((cycle, Detector::Supervisor));
                } else if flags != 0 {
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

    /// The supervisor noticed a dead or hung participant in `cycle` and took `policy`: marks
    /// the process faults on that participant that are under way as detected.
    pub fn note_supervisor_detection(
        &mut self,
        participant: ParticipantId,
        cycle: u64,
        policy: FailurePolicy,
    ) {
        for (i, f) in self.schedule.faults().iter().enumerate() {
            if f.kind.is_process()
                && f.target == participant.code()
                && f.occurs
                && cycle >= f.start_cycle
            {
                let t = &mut self.tracks[i];
                if t.detected.is_none() {
                    t.detected = Some((cycle, Detector::Supervisor));
                }
                self.policies_taken[i].get_or_insert(policy);
            }
        }
    }

    /// The engine aborted the run with `reason` (e.g. "ecu exited (killed by signal 9) in
    /// cycle 2001"): a participant named in it, in the cycle named in it, counts as the
    /// supervisor's detection of the process fault on that participant (abort policy).
    pub fn note_abort(&mut self, reason: &str) {
        let lower = reason.to_ascii_lowercase();
        let cycle = lower
            .split("cycle ")
            .nth(1)
            .and_then(|t| t.split(|c: char| !c.is_ascii_digit()).next())
            .and_then(|n| n.parse::<u64>().ok());
        let Some(cycle) = cycle else { return };
        let under_way =
            |f: &ScheduledFault| f.kind.is_process() && f.occurs && cycle >= f.start_cycle;
        let named = |f: &ScheduledFault| {
            ParticipantId::try_from(f.target).is_ok_and(|p| {
                let name = p.name().to_ascii_lowercase();
                lower
                    .split(|c: char| !c.is_ascii_alphanumeric())
                    .any(|w| w == name)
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
        // Divide (not multiply by 1e-9): correctly rounded, so 1001 cycles print as 1.001 s.
        let period_ns = self.schedule.period_ns() as f64;
        let secs = |c: u64| c as f64 * period_ns / 1e9;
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
                    (None, Some(FailurePolicy::Abort)) => "abort".into(),
                    (None, Some(FailurePolicy::Restart)) => "restart".into(),
                    // Detected by the supervisor and the run went on: the fault's policy acted.
                    (None, None) if f.kind.is_process() && t.detected.is_some() => match f.policy {
                        FailurePolicy::Abort => "abort".into(),
                        FailurePolicy::Restart => "restart".into(),
                    },
                    (None, None) => "none".into(),
                };
                let peak = |j: usize| t.have_reference.then_some(t.peaks[j]);
                FaultReport {
                    index: f.index,
                    kind: f.kind_name.clone(),
                    target: f.target_name.clone(),
                    start_s: secs(f.start_cycle),
                    end_s: f.end_cycle.map(secs),
                    // A fault whose onset cycle aborted the run has no recorded row.
                    occurred: f.occurs && (t.active_cycles > 0 || t.detected.is_some()),
                    active_cycles: t.active_cycles,
                    detected_s: t.detected.map(|(c, _)| secs(c)),
                    detection_latency_cycles: t.detected.map(|(c, _)| c - f.start_cycle),
                    detected_by: t.detected.map(|(_, d)| d.name().to_string()),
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
                }
            })
            .collect()
    }
}

/// The signals of the fault-free reference run of `sc`: the same scenario (seed, driver, car)
/// with its fault list emptied, run in process (fast, and bit-identical to the other modes).
pub fn reference_signals(sc: &crate::scenario::Scenario) -> anyhow::Result<Arc<[SignalRow]>> {
    let mut clean = sc.clone();
    clean.faults.clear();
    let opts = crate::engine::RunOptions {
        mode: Some(crate::scenario::Mode::Inprocess),
        keep_records: true,
        quiet: true,
        ..Default::default()
    };
    let o = crate::engine::run(&clean, &opts)?;
    Ok(o.records.iter().map(SignalRow::from_record).collect())
}

/// Offline reaction analysis of a finished run against an optional fault-free reference run.
pub fn analyse(
    schedule: &FaultSchedule,
    run: &RunData,
    reference: Option<&RunData>,
) -> Vec<FaultReport> {
    let mut a = FaultAnalyser::new(
        schedule.clone(),
        reference.map(|r| Arc::from(r.signals.as_slice())),
    );
    for row in &run.signals {
        a.observe(row);
    }
    a.reports()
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

    const MS: u64 = 1_000_000;

    fn spec(kind: &str, target: &str, start_s: f64, duration_s: Option<f64>) -> FaultSpec {
        FaultSpec {
            duration_s,
            ..FaultSpec::new(kind, target, start_s)
        }
    }

    fn keys(errs: &[FaultConfigError]) -> Vec<&str> {
        errs.iter().map(|e| e.key.as_str()).collect()
    }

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
    fn named_parameters_map_to_param0_and_param1() {
        let s = FaultSpec {
            value: Some(0.2),
            period_cycles: Some(50.0),
            ..spec("sensor-spike", "yaw-rate", 1.0, None)
        };
        let f = s.resolve(0, 0, MS).unwrap();
        assert_eq!((f.param0, f.param1), (0.2, 50.0));
        let s = FaultSpec {
            param0: Some(3.0),
            ..spec("message-delay", "actuators", 1.0, None)
        };
        assert_eq!(s.resolve(0, 0, MS).unwrap().param0, 3.0);
        // Defaults of optional parameters.
        assert_eq!(
            spec("bit-flip", "sensors", 0.0, None)
                .resolve(0, 0, MS)
                .unwrap()
                .param0,
            1.0
        );
        assert_eq!(
            spec("sequence-corruption", "sensors", 0.0, None)
                .resolve(0, 0, MS)
                .unwrap()
                .param0,
            -1.0
        );
    }

    #[test]
    fn bad_specs_name_the_key() {
        let e = spec("sensor-explodes", "yaw-rate", 0.0, None).validate(3);
        assert_eq!(keys(&e), vec!["faults[3].kind"]);
        let e = spec("sensor-bias", "ecu", 0.0, None).validate(0);
        assert_eq!(keys(&e), vec!["faults[0].target", "faults[0].value"]);
        let e = FaultSpec {
            value: Some(1.0),
            param0: Some(1.0),
            ..spec("sensor-bias", "yaw-rate", 0.0, None)
        }
        .validate(1);
        assert_eq!(keys(&e), vec!["faults[1].param0"]);
        let e = FaultSpec {
            gain: Some(2.0),
            ..spec("message-loss", "sensors", 0.0, None)
        }
        .validate(0);
        assert_eq!(keys(&e), vec!["faults[0].gain"]);
        let e = spec("sensor-dropout", "yaw-rate", -1.0, Some(0.0)).validate(0);
        assert_eq!(keys(&e), vec!["faults[0].start_s", "faults[0].duration_s"]);
        let e = FaultSpec {
            probability: Some(1.5),
            ..spec("message-loss", "sensors", 0.0, None)
        }
        .validate(0);
        assert_eq!(keys(&e), vec!["faults[0].probability"]);
        let e = FaultSpec {
            cycles: Some(2.5),
            ..spec("message-delay", "sensors", 0.0, None)
        }
        .validate(0);
        assert_eq!(keys(&e), vec!["faults[0].cycles"]);
        let e = FaultSpec {
            policy: Some(FailurePolicy::Restart),
            ..spec("sensor-dropout", "yaw-rate", 0.0, None)
        }
        .validate(0);
        assert_eq!(keys(&e), vec!["faults[0].policy"]);
        assert!(
            spec("driver-loss", "", 1.0, None).validate(0).is_empty(),
            "driver-loss defaults its target"
        );
        // Nine overlapping faults do not fit in a tick.
        let nine: Vec<FaultSpec> = (0..9)
            .map(|i| spec("sensor-dropout", "yaw-rate", 0.001 * i as f64, None))
            .collect();
        let e = validate_faults(&nine);
        assert_eq!(keys(&e), vec!["faults[8].start_s"]);
        assert!(validate_faults(&nine[..8]).is_empty());
    }

    #[test]
    fn toml_rejects_unknown_keys_and_reads_named_params() {
        #[derive(Deserialize)]
        struct S {
            faults: Vec<FaultSpec>,
        }
        let ok: S = toml::from_str(
            "[[faults]]\nkind = \"sensor-noise\"\ntarget = \"yaw-rate\"\nstart_s = 1.0\nduration_s = 0.5\nsigma = 0.01\n\
             [[faults]]\nkind = \"process-crash\"\ntarget = \"ecu\"\nstart_s = 2.0\npolicy = \"restart\"\n",
        )
        .unwrap();
        assert_eq!(ok.faults[0].sigma, Some(0.01));
        assert_eq!(ok.faults[1].policy, Some(FailurePolicy::Restart));
        assert!(validate_faults(&ok.faults).is_empty());
        let bad = toml::from_str::<S>("[[faults]]\nkind = \"sensor-noise\"\nsigmaa = 0.01\n");
        assert!(bad.err().unwrap().to_string().contains("sigmaa"));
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
        let pid_of = |p: ParticipantId| Some(100 + p.code() as i32);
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
                (150, ProcessRequest::Resumed(ParticipantId::Ecu)),
                (210, ProcessRequest::Restart(ParticipantId::Plant)),
                (301, ProcessRequest::Restart(ParticipantId::Driver)),
            ]
        );
        assert_eq!(
            inj.policy_for(ParticipantId::Ecu, 450),
            FailurePolicy::Abort
        );
        assert_eq!(
            inj.policy_for(ParticipantId::Plant, 250),
            FailurePolicy::Restart
        );
        // No pid (participant not running): nothing is signalled.
        let acts = inj.on_cycle(100, |_| None, |_, _| panic!("must not signal"));
        assert_eq!(acts.iter().next().unwrap().signal, 0);
    }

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
        let run = RunData {
            signals,
            ..Default::default()
        };
        let reference = RunData {
            signals: reference,
            ..Default::default()
        };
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
        let quiet = RunData {
            signals: reference.signals.clone(),
            ..Default::default()
        };
        let r3 = &analyse(&sched, &quiet, Some(&reference))[0];
        assert_eq!(
            (r3.detected_s, r3.reaction.as_str(), r3.time_to_safe_s),
            (None, "none", None)
        );
        assert_eq!(r3.peak_yaw_rate_error_rad_s, Some(0.0));
    }

    #[test]
    fn a_crash_is_detected_by_the_missing_output_and_reports_the_policy() {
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
            }
            a.observe(&r);
        }
        let r = &a.reports()[0];
        assert_eq!(r.detection_latency_cycles, Some(0));
        assert_eq!(r.detected_by.as_deref(), Some("supervisor"));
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
        a.note_abort("plant did not finish cycle 700 within 2 s (hung)");
        let r = a.reports();
        assert_eq!(r[0].detection_latency_cycles, Some(200));
        assert_eq!(r[0].detected_by.as_deref(), Some("supervisor"));
        assert_eq!(r[0].reaction, "abort");
        assert_eq!(r[1].detected_s, None, "not a process fault");
    }
}
