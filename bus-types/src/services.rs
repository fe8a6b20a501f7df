//! Service names of one run, built from its prefix, in one place.
//!
//! A run (or a test) picks a prefix such as `sbw_1234_` that is used both as the iceoryx2
//! `config.global.prefix` (so its shared-memory files never collide with another run's) and as
//! the first component of every service name.

/// Largest prefix length accepted (iceoryx2 file names are limited).
pub const MAX_PREFIX_LEN: usize = 32;

/// Topics of a run. Each pub/sub service has an event service of the same name that wakes
/// the receiver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Service {
    /// Supervisor -> all: [`crate::Tick`].
    Tick,
    /// Driver -> plant: [`crate::DriverCommand`].
    Driver,
    /// Plant -> ECU: [`crate::SensorFrame`].
    Sensors,
    /// ECU -> plant: [`crate::ActuatorCommand`].
    Actuators,
    /// Plant -> driver, supervisor: [`crate::PlantTruth`].
    Truth,
    /// Participants -> supervisor: [`crate::TimingRecord`].
    Timing,
    /// Redundant ECU channel -> the other: [`crate::CrossLink`].
    CrossLink,
}

impl Service {
    /// Every service of a run.
    pub const ALL: [Service; 7] = [
        Service::Tick,
        Service::Driver,
        Service::Sensors,
        Service::Actuators,
        Service::Truth,
        Service::Timing,
        Service::CrossLink,
    ];

    /// Last component of the service name.
    pub const fn leaf(self) -> &'static str {
        match self {
            Service::Tick => "tick",
            Service::Driver => "driver",
            Service::Sensors => "sensors",
            Service::Actuators => "actuators",
            Service::Truth => "truth",
            Service::Timing => "timing",
            Service::CrossLink => "xlink",
        }
    }
}

impl Service {
    /// The kind whose leaf name is `leaf`.
    pub fn from_leaf(leaf: &str) -> Option<Service> {
        Service::ALL.into_iter().find(|s| s.leaf() == leaf)
    }

    /// Position in [`Service::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// Wait-board slots: one per built-in topic, then shared by hashing for named topics.
pub const BOARD_SLOTS: usize = 16;

/// A topic of a run: its name (`actuators`, or `ecu_b/actuators` for a topic of an added
/// participant) and its kind, the last name component, which fixes the sample type.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Topic {
    name: String,
    kind: Service,
}

impl From<Service> for Topic {
    fn from(kind: Service) -> Self {
        Self {
            name: kind.leaf().to_string(),
            kind,
        }
    }
}

impl Topic {
    /// The topic of `kind` under `owner`: `owner/kind`.
    pub fn under(owner: &str, kind: Service) -> Self {
        Self {
            name: format!("{owner}/{}", kind.leaf()),
            kind,
        }
    }

    /// Parses `kind` or `owner/kind` (owner: a-z, 0-9, '_'); the error says why not.
    pub fn parse(text: &str) -> Result<Self, String> {
        let (owner, leaf) = match text.rsplit_once('/') {
            Some((o, l)) => (Some(o), l),
            None => (None, text),
        };
        let Some(kind) = Service::from_leaf(leaf) else {
            let kinds: Vec<_> = Service::ALL.iter().map(|s| s.leaf()).collect();
            return Err(format!(
                "topic `{text}`: the last part names the sample kind, one of {}",
                kinds.join(", ")
            ));
        };
        if let Some(o) = owner {
            let ok = !o.is_empty()
                && o.len() <= 16
                && o.chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
            if !ok {
                return Err(format!(
                    "topic `{text}`: the owner part is 1 to 16 characters of a-z, 0-9 and '_'"
                ));
            }
        }
        Ok(Self {
            name: text.to_string(),
            kind,
        })
    }

    /// The topic name, e.g. `ecu_b/actuators`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The kind of sample it carries.
    pub fn kind(&self) -> Service {
        self.kind
    }

    /// True for the built-in topic of its kind (no owner part).
    pub fn is_bare(&self) -> bool {
        self.name == self.kind.leaf()
    }

    /// Slot on the run's wait board: the kind's own for bare topics; a named topic shares one
    /// of the remaining slots by hash (a shared slot only costs a spurious wake-up, after
    /// which a waiter re-checks its data).
    pub fn board_slot(&self) -> usize {
        if self.is_bare() {
            return self.kind.index();
        }
        let spare = BOARD_SLOTS - Service::ALL.len();
        let h = crate::contract::fnv1a64(self.name.as_bytes());
        Service::ALL.len() + (h % spare as u64) as usize
    }
}

impl core::fmt::Display for Topic {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.name)
    }
}

/// Error of a bad prefix.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PrefixError {
    /// Empty or longer than [`MAX_PREFIX_LEN`].
    #[error("run prefix must be 1 to {MAX_PREFIX_LEN} characters, got {0}")]
    Length(usize),
    /// A character outside `[A-Za-z0-9_]`.
    #[error("run prefix may only contain letters, digits and '_': {0:?}")]
    Character(String),
}

/// Validated run prefix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunPrefix(String);

impl RunPrefix {
    /// Checks and wraps a prefix.
    pub fn new(prefix: &str) -> Result<Self, PrefixError> {
        if prefix.is_empty() || prefix.len() > MAX_PREFIX_LEN {
            return Err(PrefixError::Length(prefix.len()));
        }
        if !prefix
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_')
        {
            return Err(PrefixError::Character(prefix.to_string()));
        }
        Ok(Self(prefix.to_string()))
    }

    /// A fresh prefix for a run started by process `pid` at `nanos` since the epoch.
    pub fn for_run(pid: u32, nanos: u128) -> Self {
        Self(format!("sbw{}_{:x}_", pid, (nanos & 0xffff_ffff) as u32))
    }

    /// The prefix text (also the iceoryx2 file prefix).
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Full service name of `topic` in this run, e.g. `sbw123_ab_/sensors` or
    /// `sbw123_ab_/ecu_b/actuators`.
    pub fn service_name(&self, topic: impl Into<Topic>) -> String {
        format!("{}/{}", self.0, topic.into().name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_distinct_and_prefixed() {
        let p = RunPrefix::new("test_a_").unwrap();
        let names: Vec<_> = Service::ALL.iter().map(|s| p.service_name(*s)).collect();
        for (i, a) in names.iter().enumerate() {
            assert!(a.starts_with("test_a_/"));
            for b in &names[i + 1..] {
                assert_ne!(a, b);
            }
        }
        assert!(RunPrefix::new("a/b").is_err());
        assert!(RunPrefix::new("").is_err());
        assert_eq!(
            p.service_name(Topic::under("ecu_b", Service::Actuators)),
            "test_a_/ecu_b/actuators"
        );
    }

    #[test]
    fn topics_parse_their_kind_and_get_a_board_slot() {
        let t = Topic::parse("ecu_b/actuators").unwrap();
        assert_eq!((t.kind(), t.is_bare()), (Service::Actuators, false));
        assert!((Service::ALL.len()..BOARD_SLOTS).contains(&t.board_slot()));
        assert_eq!(
            Topic::parse("sensors").unwrap(),
            Topic::from(Service::Sensors)
        );
        assert_eq!(
            Topic::from(Service::Truth).board_slot(),
            Service::Truth.index()
        );
        assert!(Topic::parse("ecu_b/commands")
            .unwrap_err()
            .contains("sample kind"));
        assert!(Topic::parse("A/actuators")
            .unwrap_err()
            .contains("owner part"));
        assert!(Topic::parse("/actuators").is_err());
    }
}
