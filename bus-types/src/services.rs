//! Service names of one run, built from its prefix, in one place.
//!
//! A run (or a test) picks a prefix such as `sbw_1234_` that is used both as the iceoryx2
//! `config.global.prefix` (so its shared-memory files never collide with another run's) and as
//! the first component of every service name.

/// Largest prefix length accepted (iceoryx2 file names are limited).
pub const MAX_PREFIX_LEN: usize = 32;

/// Topics of a run. Each pub/sub service has an event service of the same name that wakes
/// the receiver.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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
}

impl Service {
    /// Every service of a run.
    pub const ALL: [Service; 6] = [
        Service::Tick,
        Service::Driver,
        Service::Sensors,
        Service::Actuators,
        Service::Truth,
        Service::Timing,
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
        }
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

    /// Full service name of `service` in this run, e.g. `sbw123_ab_/sensors`.
    pub fn service_name(&self, service: Service) -> String {
        format!("{}/{}", self.0, service.leaf())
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
    }
}
