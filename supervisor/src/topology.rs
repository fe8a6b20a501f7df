//! Who takes part in a run: the participants as data.
//!
//! A scenario without a `[participants]` table runs the three built-in participants `driver`,
//! `plant` and `ecu`. A table entry with one of those names changes that participant (how it
//! starts, its offset, its CPU, or `enabled = false`); an entry with any other name adds one
//! (`[participants.ecu_b] role = "ecu"`). Each participant has a role, the topics it
//! publishes and subscribes (defaults from role and name), a release offset, an optional CPU
//! and a way to start: built in (`sbw ecu ...`), a `command` that sbw starts, or `attach`
//! (the user starts it).
//!
//! Topic names: a default participant publishes the bare topic (`actuators`), any other one
//! the topic under its own name (`ecu_b/actuators`), so two ECUs coexist. The part after the
//! last `/` is the topic's kind and fixes its sample type. An ECU whose `actuators` topic no
//! one subscribes to is a shadow: it computes in parallel and its commands are recorded, not
//! applied.
//!
//! Participant codes (in `Stamp::source` and `TimingRecord::participant`): driver 1, plant 2,
//! ecu 3 as always, then 4, 5, ... for added participants in name order.

use bus_types::services::{Service, Topic};
use bus_types::KeyError;
use bus_types::ParticipantId;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Most participants in one run (fixed-size per-participant arrays on the 1 kHz path).
pub const MAX_PARTICIPANTS: usize = 8;
/// Most shadow command topics recorded per run.
pub const MAX_SHADOWS: usize = 3;
/// The redundant system's ECU channels, A first: participant name and code (A takes the
/// ECU's code 3, B the next one).
pub const CHANNELS: [(&str, u32); 2] = [("ecu_a", 3), ("ecu_b", 4)];

/// What a participant does in the cycle's data flow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Vehicle and steering physics: driver and actuator commands in, sensors and truth out.
    Plant,
    /// Controller: sensors in, actuator commands out.
    Ecu,
    /// Scripted driver: truth in, driver command out.
    Driver,
    /// Anything else that follows the cycle (a logger, a monitor): its own topics.
    Custom,
}

impl Role {
    /// Every role, for messages.
    pub const ALL: [Role; 4] = [Role::Plant, Role::Ecu, Role::Driver, Role::Custom];

    /// Lower-case name (scenario files, subcommands).
    pub fn name(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Ecu => "ecu",
            Role::Driver => "driver",
            Role::Custom => "custom",
        }
    }

    fn parse(s: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.name() == s)
    }

    /// Topic kinds the role publishes (besides `timing`, which every participant publishes).
    pub fn outputs(self) -> &'static [Service] {
        match self {
            Role::Plant => &[Service::Sensors, Service::Truth],
            Role::Ecu => &[Service::Actuators],
            Role::Driver => &[Service::Driver],
            Role::Custom => &[],
        }
    }

    /// Topic kinds the role takes, one topic each (besides `tick`).
    pub fn inputs(self) -> &'static [Service] {
        match self {
            Role::Plant => &[Service::Driver, Service::Actuators],
            // The ECU reads only the truth's stamp: "the plant has sent all of cycle k".
            Role::Ecu => &[Service::Sensors, Service::Truth],
            Role::Driver => &[Service::Truth],
            Role::Custom => &[],
        }
    }
}

/// How a participant process comes to be.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Start {
    /// sbw starts its own `sbw <role> ...`.
    BuiltIn,
    /// sbw starts this command line (placeholders not yet replaced, see [`expand`]).
    Command(Vec<String>),
    /// The user starts it; sbw prints the command and waits for it to connect.
    Attach,
}

/// One participant of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Participant {
    /// Unique name: node name, summary key, column prefix, process name.
    pub name: String,
    /// What it does.
    pub role: Role,
    /// Code in stamps and timing records.
    pub code: u32,
    /// Topics it publishes (timing not listed).
    pub publishes: Vec<Topic>,
    /// Topics it subscribes (tick not listed).
    pub subscribes: Vec<Topic>,
    /// Realtime wake offset into the cycle [% of the period]; None = from `[timing]`
    /// (`ShellOptions::resolve`).
    pub offset_pct: Option<u8>,
    /// CPU to pin to; None = from `timing.cpus` (built-in names) or not pinned.
    pub cpu: Option<usize>,
    /// How it starts.
    pub start: Start,
}

impl Participant {
    /// True for a participant that is not sbw's own code (a command or an attached program
    /// may be anything): the run then keeps to what any iceoryx2 program can do.
    pub fn is_foreign(&self) -> bool {
        self.start != Start::BuiltIn
    }

    /// The topic of `kind` it publishes.
    pub fn output(&self, kind: Service) -> Option<&Topic> {
        self.publishes.iter().find(|t| t.kind() == kind)
    }

    /// The topic of `kind` it subscribes.
    pub fn input(&self, kind: Service) -> Option<&Topic> {
        self.subscribes.iter().find(|t| t.kind() == kind)
    }
}

/// One `[participants.<name>]` table as written.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ParticipantTable {
    /// `plant`, `ecu`, `driver` or `custom`; implied for the built-in names.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub role: Option<String>,
    /// Topics published (default from role and name).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub publishes: Option<Vec<String>>,
    /// Topics subscribed (default: the built-in topics of the role's inputs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subscribes: Option<Vec<String>>,
    /// Realtime wake offset [% of the period].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_pct: Option<u8>,
    /// CPU to pin to.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu: Option<usize>,
    /// Command line sbw starts (placeholders `{prefix}`, `{scenario}`, `{name}`, `{code}`,
    /// `{mode}`, `{offset_us}`, `{python}`, `{sbw}`, `{scenario_dir}`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<Vec<String>>,
    /// The user starts it (sbw prints how and waits `timing.connect_timeout_s`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub attach: bool,
    /// `false` removes a built-in participant (e.g. `ecu` when `ecu_a` and `ecu_b` replace it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub enabled: Option<bool>,
}

/// The participants of a run, in record order (built-in names first).
#[derive(Debug, Clone, PartialEq)]
pub struct Topology {
    participants: Vec<Participant>,
    /// The fail-operational system: a plant with two sensor channels and two windings, ECU
    /// channels `ecu_a` and `ecu_b` (see [`Topology::redundant`]).
    redundant: bool,
}

/// The built-in participants in record order, with their codes.
const BUILT_IN: [(&str, Role, ParticipantId); 3] = [
    ("driver", Role::Driver, ParticipantId::Driver),
    ("plant", Role::Plant, ParticipantId::Plant),
    ("ecu", Role::Ecu, ParticipantId::Ecu),
];

impl Default for Topology {
    fn default() -> Self {
        Self {
            participants: BUILT_IN
                .iter()
                .map(|(name, role, id)| default_participant(name, *role, id.code()))
                .collect(),
            redundant: false,
        }
    }
}

fn default_participant(name: &str, role: Role, code: u32) -> Participant {
    Participant {
        name: name.to_string(),
        role,
        code,
        publishes: role.outputs().iter().map(|k| own_topic(name, *k)).collect(),
        subscribes: role.inputs().iter().map(|k| Topic::from(*k)).collect(),
        offset_pct: None,
        cpu: None,
        start: Start::BuiltIn,
    }
}

/// The topic of `kind` that participant `name` publishes by default: the bare topic for the
/// built-in names (today's service names stay valid), `name/kind` for any other.
fn own_topic(name: &str, kind: Service) -> Topic {
    if BUILT_IN.iter().any(|b| b.0 == name) {
        Topic::from(kind)
    } else {
        Topic::under(name, kind)
    }
}

fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 16
        && name.starts_with(|c: char| c.is_ascii_lowercase())
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
}

impl Topology {
    /// The redundant system's participants: the driver, the plant (channel A's sensors on
    /// `sensors`, B's on `b/sensors`, one command topic per winding) and the ECU channels
    /// `ecu_a` (code 3, the ECU's) and `ecu_b` (code 4), each reading its own sensors and the
    /// other's cross-link.
    pub fn redundant() -> Topology {
        // A is the ECU of the single-channel system: its code, its sensor topic.
        const _: () = assert!(CHANNELS[0].1 == ParticipantId::Ecu as u32);
        let channel_b_sensors = Topic::under("b", Service::Sensors);
        let mut plant = default_participant("plant", Role::Plant, ParticipantId::Plant.code());
        plant.publishes = vec![
            Topic::from(Service::Sensors),
            channel_b_sensors.clone(),
            Topic::from(Service::Truth),
        ];
        plant.subscribes = vec![
            Topic::from(Service::Driver),
            Topic::under(CHANNELS[0].0, Service::Actuators),
            Topic::under(CHANNELS[1].0, Service::Actuators),
        ];
        let channel = |name: &str, code: u32, sensors: Topic, partner: &str| Participant {
            publishes: vec![
                Topic::under(name, Service::Actuators),
                Topic::under(name, Service::CrossLink),
            ],
            subscribes: vec![
                sensors,
                Topic::from(Service::Truth),
                Topic::under(partner, Service::CrossLink),
            ],
            ..default_participant(name, Role::Ecu, code)
        };
        Topology {
            participants: vec![
                default_participant("driver", Role::Driver, ParticipantId::Driver.code()),
                plant,
                channel(
                    CHANNELS[0].0,
                    CHANNELS[0].1,
                    Topic::from(Service::Sensors),
                    CHANNELS[1].0,
                ),
                channel(
                    CHANNELS[1].0,
                    CHANNELS[1].1,
                    channel_b_sensors,
                    CHANNELS[0].0,
                ),
            ],
            redundant: true,
        }
    }

    /// True for the redundant system ([`Topology::redundant`]).
    pub fn is_redundant(&self) -> bool {
        self.redundant
    }

    /// The participants, in record order.
    pub fn participants(&self) -> &[Participant] {
        &self.participants
    }

    /// Number of participants.
    pub fn len(&self) -> usize {
        self.participants.len()
    }

    /// Never true for a validated topology (it has a plant and a driver).
    pub fn is_empty(&self) -> bool {
        self.participants.is_empty()
    }

    /// The names in record order (the per-participant columns and summary keys).
    pub fn names(&self) -> Vec<String> {
        self.participants.iter().map(|p| p.name.clone()).collect()
    }

    /// The participant called `name`.
    pub fn by_name(&self, name: &str) -> Option<&Participant> {
        self.participants.iter().find(|p| p.name == name)
    }

    /// Index (record order) of the participant with `code`.
    pub fn index_of_code(&self, code: u32) -> Option<usize> {
        self.participants.iter().position(|p| p.code == code)
    }

    /// Index of the first participant of `role`.
    pub fn index_of_role(&self, role: Role) -> Option<usize> {
        self.participants.iter().position(|p| p.role == role)
    }

    /// Index of the participant that publishes `topic`.
    pub fn publisher_of(&self, topic: &Topic) -> Option<usize> {
        self.participants
            .iter()
            .position(|p| p.publishes.contains(topic))
    }

    /// True if a participant is not sbw's own code.
    pub fn has_foreign(&self) -> bool {
        self.participants.iter().any(Participant::is_foreign)
    }

    /// The actuator topic the plant applies, and the participant that publishes it.
    pub fn commanding(&self) -> Option<(usize, &Topic)> {
        let plant = &self.participants[self.index_of_role(Role::Plant)?];
        let topic = plant.input(Service::Actuators)?;
        Some((self.publisher_of(topic)?, topic))
    }

    /// Actuator topics nobody applies (shadow ECUs), with their publishers, in record order.
    pub fn shadows(&self) -> Vec<(usize, &Topic)> {
        let applied: Vec<&Topic> = self
            .index_of_role(Role::Plant)
            .map(|i| {
                let p = &self.participants[i];
                p.subscribes
                    .iter()
                    .filter(|t| t.kind() == Service::Actuators)
                    .collect()
            })
            .unwrap_or_default();
        let mut out = Vec::new();
        for (i, p) in self.participants.iter().enumerate() {
            for t in &p.publishes {
                if t.kind() == Service::Actuators && !applied.contains(&t) {
                    out.push((i, t));
                }
            }
        }
        out
    }

    /// The topology of a scenario's `[participants]` table; every problem as a key error.
    pub fn from_tables(
        tables: &BTreeMap<String, ParticipantTable>,
    ) -> Result<Topology, Vec<KeyError>> {
        let mut errors = Vec::new();
        let mut participants = Vec::new();
        let mut next_code = 4u32;
        let builtin_names: Vec<&str> = BUILT_IN.iter().map(|b| b.0).collect();
        let added = tables
            .keys()
            .filter(|n| !builtin_names.contains(&n.as_str()));
        let names: Vec<&str> = builtin_names
            .iter()
            .copied()
            .chain(added.map(String::as_str))
            .collect();
        for name in names {
            let key = |k: &str| format!("participants.{name}.{k}");
            let table = tables.get(name).cloned().unwrap_or_default();
            let builtin = BUILT_IN.iter().find(|b| b.0 == name);
            if !valid_name(name) {
                errors.push(KeyError::new(
                    format!("participants.{name}"),
                    "a participant name is 1 to 16 characters of a-z, 0-9 and '_', starting with a letter",
                ));
                continue;
            }
            if table.enabled == Some(false) {
                if builtin.is_none() {
                    errors.push(KeyError::new(
                        key("enabled"),
                        "only a built-in participant (driver, plant, ecu) can be disabled; leave an added one out instead",
                    ));
                }
                continue;
            }
            let role = match (&table.role, builtin) {
                (Some(r), _) => {
                    match Role::parse(r) {
                        Some(role) => role,
                        None => {
                            errors.push(KeyError::new(
                            key("role"),
                            format!("unknown role `{r}`; expected one of plant, ecu, driver, custom"),
                        ));
                            continue;
                        }
                    }
                }
                (None, Some(b)) => b.1,
                (None, None) => {
                    errors.push(KeyError::new(
                        key("role"),
                        "missing: an added participant names its role (plant, ecu, driver or custom)",
                    ));
                    continue;
                }
            };
            if let Some(b) = builtin {
                if b.1 != role {
                    errors.push(KeyError::new(
                        key("role"),
                        format!("`{name}` is the built-in {}; give a participant of another role another name", b.1.name()),
                    ));
                    continue;
                }
            }
            let code = match builtin {
                Some(b) => b.2.code(),
                None => {
                    next_code += 1;
                    next_code - 1
                }
            };
            let mut p = default_participant(name, role, code);
            let mut topics = |list: &Option<Vec<String>>, k: &str| -> Option<Vec<Topic>> {
                let list = list.as_ref()?;
                let mut out = Vec::new();
                for t in list {
                    match Topic::parse(t) {
                        Ok(t) => out.push(t),
                        Err(reason) => errors.push(KeyError::new(key(k), reason)),
                    }
                }
                Some(out)
            };
            if let Some(ts) = topics(&table.publishes, "publishes") {
                p.publishes = ts;
            }
            if let Some(ts) = topics(&table.subscribes, "subscribes") {
                p.subscribes = ts;
            }
            let errors_before = errors.len();
            for t in &p.publishes {
                if matches!(t.kind(), Service::Tick | Service::Timing) {
                    errors.push(KeyError::new(
                        key("publishes"),
                        format!("`{}` is not a participant output (the supervisor publishes tick; timing is implied)", t.name()),
                    ));
                } else if role != Role::Custom && !role.outputs().contains(&t.kind()) {
                    errors.push(KeyError::new(
                        key("publishes"),
                        format!(
                            "role {} does not publish {} samples (`{}`)",
                            role.name(),
                            t.kind().leaf(),
                            t.name()
                        ),
                    ));
                }
            }
            if role != Role::Custom {
                for kind in role.inputs() {
                    let n = p.subscribes.iter().filter(|t| t.kind() == *kind).count();
                    if n != 1 {
                        errors.push(KeyError::new(
                            key("subscribes"),
                            format!(
                                "role {} takes exactly one {} topic, got {n}",
                                role.name(),
                                kind.leaf()
                            ),
                        ));
                    }
                }
                for kind in role.outputs() {
                    // Not again when a wrong topic in the same list was just reported.
                    if p.output(*kind).is_none() && errors.len() == errors_before {
                        errors.push(KeyError::new(
                            key("publishes"),
                            format!("role {} publishes a {} topic", role.name(), kind.leaf()),
                        ));
                    }
                }
            }
            p.offset_pct = table.offset_pct;
            if let Some(o) = table.offset_pct {
                if o > 80 {
                    errors.push(KeyError::new(
                        key("offset_pct"),
                        format!("must be 0..=80, got {o}"),
                    ));
                }
            }
            p.cpu = table.cpu;
            if let Some(c) = table.cpu {
                let n = crate::rt::online_cpus();
                if c >= n {
                    errors.push(KeyError::new(
                        key("cpu"),
                        format!("cpu {c} does not exist (this machine has {n})"),
                    ));
                }
            }
            p.start = match (&table.command, table.attach) {
                (Some(_), true) => {
                    errors.push(KeyError::new(
                        key("command"),
                        "give either `command` (sbw starts it) or `attach = true` (you start it), not both",
                    ));
                    Start::BuiltIn
                }
                (Some(c), false) => {
                    if c.is_empty() || c[0].trim().is_empty() {
                        errors.push(KeyError::new(
                            key("command"),
                            "is empty: give the program and its arguments",
                        ));
                    }
                    Start::Command(c.clone())
                }
                (None, true) => Start::Attach,
                (None, false) => {
                    if role == Role::Custom {
                        errors.push(KeyError::new(
                            key("command"),
                            "a custom participant has no built-in program: give `command = [...]` or `attach = true`",
                        ));
                    }
                    Start::BuiltIn
                }
            };
            participants.push(p);
        }
        let topology = Topology {
            participants,
            redundant: false,
        };
        if errors.is_empty() {
            topology.check_graph(&mut errors);
        }
        if errors.is_empty() {
            Ok(topology)
        } else {
            Err(errors)
        }
    }

    /// Whole-run rules: one plant and one driver, every subscribed topic published exactly
    /// once, limits of the fixed-size arrays.
    fn check_graph(&self, errors: &mut Vec<KeyError>) {
        for role in [Role::Plant, Role::Driver] {
            let n = self.participants.iter().filter(|p| p.role == role).count();
            if n != 1 {
                errors.push(KeyError::new(
                    "participants",
                    format!("a run has exactly one {}, this one has {n}", role.name()),
                ));
            }
        }
        if !errors.is_empty() {
            // A missing plant or driver leaves its topics without a publisher: say it once.
            return;
        }
        if self.len() > MAX_PARTICIPANTS {
            errors.push(KeyError::new(
                "participants",
                format!(
                    "at most {MAX_PARTICIPANTS} participants, got {}",
                    self.len()
                ),
            ));
        }
        for (i, p) in self.participants.iter().enumerate() {
            for t in &p.publishes {
                if let Some(j) = self.participants[..i]
                    .iter()
                    .position(|q| q.publishes.contains(t))
                {
                    errors.push(KeyError::new(
                        format!("participants.{}.publishes", p.name),
                        format!(
                            "topic `{}` is already published by `{}`: a topic has one publisher",
                            t.name(),
                            self.participants[j].name
                        ),
                    ));
                }
            }
        }
        for p in &self.participants {
            for t in &p.subscribes {
                if t.kind() != Service::Tick && self.publisher_of(t).is_none() {
                    errors.push(KeyError::new(
                        format!("participants.{}.subscribes", p.name),
                        format!("topic `{}` has no publisher in this run", t.name()),
                    ));
                }
            }
        }
        if errors.is_empty() && self.shadows().len() > MAX_SHADOWS {
            errors.push(KeyError::new(
                "participants",
                format!(
                    "at most {MAX_SHADOWS} shadow ECUs (actuator topics no one applies), got {}",
                    self.shadows().len()
                ),
            ));
        }
    }
}

/// What the placeholders of a `command` stand for in one run.
#[derive(Debug, Clone)]
pub struct Placeholders<'a> {
    /// `{prefix}`: the run prefix.
    pub prefix: &'a str,
    /// `{scenario}`: the scenario file as run (written by the supervisor).
    pub scenario: &'a str,
    /// `{scenario_dir}`: the directory of the user's scenario file (for paths beside it).
    pub scenario_dir: &'a str,
    /// `{mode}`: realtime or lockstep.
    pub mode: &'a str,
    /// `{sbw}`: this sbw executable.
    pub sbw: &'a str,
    /// `{offset_us}`: the participant's realtime wake offset into the cycle \[us\].
    pub offset_us: u64,
}

/// The Python interpreter for `{python}`: `SBW_PYTHON`, else `python3`.
pub fn python() -> String {
    std::env::var("SBW_PYTHON")
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "python3".to_string())
}

/// `command` with its placeholders replaced for participant `p`.
pub fn expand(command: &[String], p: &Participant, ph: &Placeholders<'_>) -> Vec<String> {
    let py = python();
    let code = p.code.to_string();
    command
        .iter()
        .map(|a| {
            a.replace("{prefix}", ph.prefix)
                .replace("{scenario_dir}", ph.scenario_dir)
                .replace("{scenario}", ph.scenario)
                .replace("{name}", &p.name)
                .replace("{code}", &code)
                .replace("{mode}", ph.mode)
                .replace("{python}", &py)
                .replace("{sbw}", ph.sbw)
                .replace("{offset_us}", &ph.offset_us.to_string())
        })
        .collect()
}

/// Where `program` would be found: itself when it contains a `/`, else the first
/// executable of that name on `PATH`.
pub fn find_program(program: &str) -> Option<std::path::PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let executable = |p: &std::path::Path| {
        p.metadata()
            .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
    };
    if program.contains('/') {
        let p = std::path::PathBuf::from(program);
        return executable(&p).then_some(p);
    }
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(program))
            .find(|p| executable(p))
    })
}

/// The problems of the `command` lines: a program that cannot be found, a file beside the
/// scenario (`{scenario_dir}/...`) that does not exist.
pub fn check_commands(t: &Topology, scenario_dir: &std::path::Path) -> Vec<KeyError> {
    let dir = scenario_dir.to_string_lossy();
    let ph = Placeholders {
        prefix: "sbw_check_",
        scenario: "scenario.toml",
        scenario_dir: if dir.is_empty() { "." } else { &dir },
        mode: "lockstep",
        sbw: "sbw",
        offset_us: 0,
    };
    let mut out = Vec::new();
    for p in t.participants() {
        let Start::Command(c) = &p.start else {
            continue;
        };
        let key = format!("participants.{}.command", p.name);
        let e = expand(c, p, &ph);
        let Some(program) = e.first().filter(|s| !s.trim().is_empty()) else {
            continue;
        };
        if program != "{sbw}" && c[0] != "{sbw}" && find_program(program).is_none() {
            out.push(KeyError::new(
                &key,
                format!("program `{program}` not found (not an executable file, nor on PATH)"),
            ));
        }
        for (raw, arg) in c.iter().zip(&e).skip(1) {
            if raw.contains("{scenario_dir}") && !std::path::Path::new(arg).exists() {
                out.push(KeyError::new(&key, format!("`{arg}` does not exist")));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn topo(text: &str) -> Result<Topology, Vec<KeyError>> {
        let t: BTreeMap<String, ParticipantTable> = toml::from_str(text).unwrap();
        Topology::from_tables(&t)
    }

    #[test]
    fn no_table_is_the_three_built_in_participants_in_record_order() {
        let t = topo("").unwrap();
        assert_eq!(t, Topology::default());
        let names: Vec<_> = t.participants().iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["driver", "plant", "ecu"]);
        let codes: Vec<_> = t.participants().iter().map(|p| p.code).collect();
        assert_eq!(codes, [1, 2, 3]);
        assert_eq!(
            t.commanding().map(|(i, tp)| (i, tp.name())),
            Some((2, "actuators"))
        );
        assert!(t.shadows().is_empty());
        assert!(!t.has_foreign());
    }

    #[test]
    fn an_added_ecu_publishes_under_its_name_and_is_a_shadow() {
        let t = topo("[ecu_b]\nrole = \"ecu\"\n").unwrap();
        let b = t.by_name("ecu_b").unwrap();
        assert_eq!(b.code, 4);
        assert_eq!(b.publishes[0].name(), "ecu_b/actuators");
        assert_eq!(
            b.subscribes.iter().map(|t| t.name()).collect::<Vec<_>>(),
            ["sensors", "truth"]
        );
        let s = t.shadows();
        assert_eq!(s.len(), 1);
        assert_eq!((s[0].0, s[0].1.name()), (3, "ecu_b/actuators"));
    }

    #[test]
    fn the_plant_can_apply_another_ecu_and_the_default_can_be_disabled() {
        let t = topo(
            "[ecu]\nenabled = false\n[ecu_a]\nrole = \"ecu\"\n[ecu_b]\nrole = \"ecu\"\n[plant]\nsubscribes = [\"driver\", \"ecu_a/actuators\"]\n",
        )
        .unwrap();
        assert!(t.by_name("ecu").is_none());
        let (i, topic) = t.commanding().unwrap();
        assert_eq!(
            (t.participants()[i].name.as_str(), topic.name()),
            ("ecu_a", "ecu_a/actuators")
        );
        assert_eq!(t.shadows().len(), 1);
    }

    #[test]
    fn bad_tables_name_key_and_reason() {
        let one = |text: &str| {
            let e = topo(text).unwrap_err();
            assert_eq!(e.len(), 1, "{e:?}");
            (e[0].key.clone(), e[0].reason.clone())
        };
        let (k, r) = one("[pilot]\nrole = \"pilot\"\ncommand = [\"x\"]\n");
        assert_eq!(k, "participants.pilot.role");
        assert!(r.contains("unknown role `pilot`"), "{r}");
        let (k, r) = one("[plant]\nsubscribes = [\"driver\", \"ecu_c/actuators\"]\n");
        assert_eq!(k, "participants.plant.subscribes");
        assert!(r.contains("`ecu_c/actuators` has no publisher"), "{r}");
        let (k, r) = one("[ecu_b]\nrole = \"ecu\"\npublishes = [\"actuators\"]\n");
        assert_eq!(k, "participants.ecu_b.publishes");
        assert!(r.contains("already published by `ecu`"), "{r}");
        let (k, _) = one("[x]\ncommand = [\"y\"]\n");
        assert_eq!(k, "participants.x.role");
        let (k, _) = one("[ecu]\ncommand = [\"a\"]\nattach = true\n");
        assert_eq!(k, "participants.ecu.command");
        let (k, _) = one("[Bad-Name]\nrole = \"custom\"\nattach = true\n");
        assert_eq!(k, "participants.Bad-Name");
        let (k, r) = one("[driver]\nenabled = false\n");
        assert_eq!(k, "participants");
        assert!(r.contains("exactly one driver"), "{r}");
        let (k, r) = one("[ecu_b]\nrole = \"ecu\"\npublishes = [\"sensors\"]\n");
        assert_eq!(k, "participants.ecu_b.publishes");
        assert!(r.contains("does not publish sensors"), "{r}");
    }

    #[test]
    fn placeholders_are_replaced() {
        let t = topo("[ecu]\ncommand = [\"{python}\", \"{scenario_dir}/x.py\", \"--prefix\", \"{prefix}\", \"--name\", \"{name}\", \"--code\", \"{code}\", \"{mode}\", \"{scenario}\"]\n").unwrap();
        let p = t.by_name("ecu").unwrap();
        let Start::Command(c) = &p.start else {
            panic!()
        };
        let ph = Placeholders {
            prefix: "P_",
            scenario: "/tmp/s.toml",
            scenario_dir: "/d",
            mode: "lockstep",
            sbw: "/bin/sbw",
            offset_us: 100,
        };
        let e = expand(c, p, &ph);
        assert_eq!(
            &e[1..],
            [
                "/d/x.py",
                "--prefix",
                "P_",
                "--name",
                "ecu",
                "--code",
                "3",
                "lockstep",
                "/tmp/s.toml"
            ]
        );
        assert!(t.has_foreign());
    }

    #[test]
    fn programs_are_found_on_the_path_or_by_their_path() {
        assert!(find_program("sh").is_some());
        assert!(find_program("/bin/sh").is_some());
        assert!(find_program("surely-no-such-program-xyz").is_none());
        assert!(find_program("./no/such/file").is_none());
    }
}
