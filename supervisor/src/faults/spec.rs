//! What a scenario file says about its faults: the `[[faults]]` tables ([`FaultSpec`]), the
//! kebab-case names of kinds, targets and parameters, and the checks that turn a bad entry into
//! a [`FaultConfigError`] naming its key (`faults[2].target: ...`).
//!
//! [`FaultSpec::resolve`] checks one entry and hands what it found (kind, target code,
//! parameters) to the schedule, which turns times into cycles and draws the seeds
//! (`ScheduledFault::from_checked`): the cycle period and the seeds matter only from there on.

use bus_types::faults::{Actuator, FaultKind, SensorChannel, Topic};
use bus_types::ParticipantId;
use serde::{Deserialize, Serialize};

/// Longest message delay a communication fault can impose \[cycles\]; the ring buffer of
/// [`crate::participant::comm_faults::CommFaultLayer`] has this many slots.
pub const MAX_DELAY_CYCLES: u64 = crate::participant::comm_faults::MAX_DELAY_CYCLES as u64;

/// Most extra copies a babbling fault can add in one cycle.
pub const MAX_BABBLE_COPIES: u64 = (crate::participant::comm_faults::MAX_DELIVERY - 1) as u64;

/// Cycle period a fault list is checked with when its scenario's is not at hand
/// ([`FaultSpec::validate`], [`validate_faults`]) \[ns\]: 1 ms. A scenario checks its list with
/// its own seed and period (`Scenario::validate` builds the [`FaultSchedule`]).
pub(super) const CHECK_PERIOD_NS: u64 = 1_000_000;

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
    /// Raw first parameter (see [`FaultSlot::param0`](bus_types::FaultSlot::param0)).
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
    } else if matches!(
        kind,
        FaultKind::ChannelBabbling | FaultKind::ChannelWrongOutput
    ) {
        REDUNDANT_CHANNELS
            .iter()
            .map(|(n, c)| (n.to_string(), *c))
            .collect()
    } else {
        [
            ParticipantId::Driver,
            ParticipantId::Plant,
            ParticipantId::Ecu,
        ]
        .iter()
        .map(|p| (kebab(p.name()), p.code()))
        .chain(REDUNDANT_CHANNELS.iter().map(|(n, c)| (n.to_string(), *c)))
        .collect()
    }
}

/// The two ECU channels of a redundant scenario as process targets, with their participant
/// codes (the topology's table).
pub const REDUNDANT_CHANNELS: [(&str, u32); 2] = crate::topology::CHANNELS;

/// True for kinds whose target may carry a redundant channel suffix (`.a`, `.b`): sensors,
/// actuators and communication links exist once per channel in a redundant scenario.
pub fn takes_channel(kind: FaultKind) -> bool {
    kind.is_sensor() || kind.is_actuator() || kind.is_communication()
}

/// Splits `steer-wheel-angle.b` into the target name and the channel (0 = A or none, 1 = B);
/// None for a suffix other than `.a` / `.b`.
pub fn split_channel(target: &str) -> Option<(&str, u32)> {
    match target.rsplit_once('.') {
        Some((base, "a")) => Some((base, 0)),
        Some((base, "b")) => Some((base, 1)),
        Some(_) => None,
        None => Some((target, 0)),
    }
}

/// True for kinds that exist only in a redundant system (channel faults, winding faults,
/// the cross-link).
pub fn needs_redundancy(kind: FaultKind, target_code: u32) -> bool {
    use FaultKind as K;
    matches!(
        kind,
        K::WindingOpen
            | K::WindingStuck
            | K::DisableStuckClosed
            | K::WatchdogDead
            | K::ChannelBabbling
            | K::ChannelWrongOutput
    ) || (kind.is_communication() && target_code == Topic::CrossLink.code())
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
        K::WindingStuck | K::ChannelWrongOutput => [Some(req("value")), None],
        K::ChannelBabbling => [Some(opt("copies", 1.0)), None],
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
        match self.checked(i) {
            Ok(_) => Vec::new(),
            Err(e) => e,
        }
    }

    /// Checks the spec (entry `i` of the file) and decodes its kind, target and parameters;
    /// `FaultSpec::resolve` (schedule.rs) turns the result into cycles and seeds.
    pub(super) fn checked(&self, i: usize) -> Result<CheckedFault, Vec<FaultConfigError>> {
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
        let mut channel = 0;
        if kind != FaultKind::None {
            let targets = targets_of(kind);
            let mut wanted = if self.target.is_empty() && kind == FaultKind::DriverLoss {
                "driver"
            } else {
                &self.target
            };
            if takes_channel(kind) {
                match split_channel(wanted) {
                    Some((base, ch)) => {
                        wanted = base;
                        channel = ch;
                    }
                    None => err(
                        "target",
                        format!(
                            "\"{}\": a channel suffix is .a or .b (redundant scenarios)",
                            self.target
                        ),
                    ),
                }
            }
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
        if self.policy == Some(FailurePolicy::Restart) && kind.is_process() && !kind.stops_process()
        {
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

        Ok(CheckedFault {
            kind,
            target_code,
            channel,
            params,
        })
    }
}

/// A fault entry that passed its checks, decoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct CheckedFault {
    /// The kind.
    pub kind: FaultKind,
    /// Target code (meaning depends on the kind).
    pub target_code: u32,
    /// Redundant channel (0 = A or the single-channel system, 1 = B).
    pub channel: u32,
    /// param0, param1 with defaults applied.
    pub params: [f64; 2],
}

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
    /// Go on without it (a redundant ECU channel: the other takes over); its loss is a
    /// fault event, a frozen one resumes at the end of the freeze.
    Continue,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::test_support::{spec, MS};
    use crate::faults::validate_faults;

    fn keys(errs: &[FaultConfigError]) -> Vec<&str> {
        errs.iter().map(|e| e.key.as_str()).collect()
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
}
