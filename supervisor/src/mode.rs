//! How a run's cycles are paced: realtime, lockstep or in-process (`--mode`, `timing.mode`).

use serde::{Deserialize, Serialize};
use std::fmt;

/// How the cycles are paced.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Separate processes paced to the wall clock.
    Realtime,
    /// Separate processes, each cycle as soon as the last one completed.
    #[default]
    Lockstep,
    /// The step code called directly in one process.
    Inprocess,
}

impl Mode {
    /// The mode called `name` (`realtime`, `lockstep`, `inprocess`).
    pub fn from_name(name: &str) -> Option<Mode> {
        [Mode::Realtime, Mode::Lockstep, Mode::Inprocess]
            .into_iter()
            .find(|m| m.name() == name)
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
            Mode::Inprocess => "inprocess",
        }
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
