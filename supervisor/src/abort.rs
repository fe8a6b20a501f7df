//! Why a run stopped early, as data: who, in which cycle, and what happened. The summary's
//! `abort_reason` is its one-line text ([`Abort`]'s `Display`); the fault analysis
//! (`faults::FaultAnalyser::note_abort`) reads the fields, never the text.

use std::fmt;

/// How a run ended: the word of summary.json's `result` and of the one-line result.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RunResult {
    /// Every cycle completed (and, once judged, every criterion passed).
    #[default]
    Ok,
    /// Completed, but a criterion of the scenario failed; the reason names them.
    Failed,
    /// Stopped early (a participant died or hung, non-finite state, Ctrl-C); see the reason.
    Aborted,
}

impl RunResult {
    /// The word: `ok`, `failed` or `aborted`.
    pub fn name(self) -> &'static str {
        match self {
            RunResult::Ok => "ok",
            RunResult::Failed => "failed",
            RunResult::Aborted => "aborted",
        }
    }
}

impl fmt::Display for RunResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What stopped the run.
#[derive(Debug, Clone, PartialEq)]
pub enum AbortCause {
    /// A participant process exited (`how`: "exited with status 3", "was killed by signal 9").
    Died {
        /// How it ended, with its pid when known.
        how: String,
    },
    /// The same, before it had connected.
    DiedBeforeConnect {
        /// How it ended.
        how: String,
    },
    /// Participants never sent their ready record.
    NotConnected {
        /// `timing.connect_timeout_s`.
        timeout_s: f64,
    },
    /// A participant connected with a contract this sbw does not speak.
    Refused {
        /// Why (names both versions or both layout hashes).
        why: String,
    },
    /// Lockstep: no record of the cycle for `timing.cycle_timeout_s`.
    Hung {
        /// `timing.cycle_timeout_s`.
        timeout_s: f64,
    },
    /// Realtime: no record at all from cycle `first` on for the hang timeout.
    Silent {
        /// First cycle without a record.
        first: u64,
        /// The timeout \[s\].
        timeout_s: f64,
    },
    /// A restart after a process fault failed.
    RestartFailed {
        /// Why.
        detail: String,
    },
    /// Stopped by a signal (Ctrl-C) or a stop request.
    Interrupted,
    /// The plant reported a bad state (the sentence says which and when).
    PlantState(String),
    /// Both ECU channels of the redundant system are lost (dead or stopped): nothing steers.
    ChannelsLost,
}

/// A typed abort: the participants it names (record order), the cycle, the cause.
#[derive(Debug, Clone, PartialEq)]
pub struct Abort {
    /// Participants named (the dead, hung or unconnected ones); empty when none is to blame.
    pub participants: Vec<String>,
    /// Cycle in which it happened; None before the first cycle.
    pub cycle: Option<u64>,
    /// What happened.
    pub cause: AbortCause,
}

impl Abort {
    /// The cycle the fault analysis credits with the detection: where the silence began for a
    /// participant that went silent, else the cycle of the abort.
    pub fn detection_cycle(&self) -> Option<u64> {
        match self.cause {
            AbortCause::Silent { first, .. } => Some(first),
            _ => self.cycle,
        }
    }

    /// An abort naming one participant.
    pub fn of(participant: &str, cycle: Option<u64>, cause: AbortCause) -> Self {
        Self {
            participants: vec![participant.to_string()],
            cycle,
            cause,
        }
    }

    /// An abort naming nobody.
    pub fn anonymous(cycle: Option<u64>, cause: AbortCause) -> Self {
        Self {
            participants: Vec::new(),
            cycle,
            cause,
        }
    }
}

impl fmt::Display for Abort {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let who = self.participants.join(", ");
        let k = self.cycle.unwrap_or(0);
        match &self.cause {
            AbortCause::Died { how } => write!(f, "{who} {how} in cycle {k}"),
            AbortCause::DiedBeforeConnect { how } => write!(f, "{who} {how} before connecting"),
            AbortCause::NotConnected { timeout_s } => {
                write!(f, "{who} did not connect within {timeout_s} s")
            }
            AbortCause::Refused { why } => write!(f, "{who} was refused: it {why}"),
            AbortCause::Hung { timeout_s } => {
                write!(
                    f,
                    "{who} did not finish cycle {k} within {timeout_s} s (hung)"
                )
            }
            AbortCause::Silent { first, timeout_s } => write!(
                f,
                "{who} sent nothing from cycle {first} to cycle {k} ({timeout_s} s, hung)"
            ),
            AbortCause::RestartFailed { detail } => {
                write!(f, "{who} could not be restarted in cycle {k}: {detail}")
            }
            AbortCause::Interrupted => match self.cycle {
                Some(k) => write!(f, "interrupted by a signal in cycle {k}"),
                None => f.write_str("interrupted before the first cycle"),
            },
            AbortCause::PlantState(s) => f.write_str(s),
            AbortCause::ChannelsLost => write!(
                f,
                "{who}: both ECU channels lost in cycle {k}; nothing steers the car"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_text_names_participant_cause_and_cycle() {
        let a = Abort::of("ecu", Some(700), AbortCause::Hung { timeout_s: 2.0 });
        assert_eq!(
            a.to_string(),
            "ecu did not finish cycle 700 within 2 s (hung)"
        );
        let a = Abort {
            participants: vec!["plant".into(), "ecu_b".into()],
            cycle: None,
            cause: AbortCause::NotConnected { timeout_s: 10.0 },
        };
        assert_eq!(a.to_string(), "plant, ecu_b did not connect within 10 s");
        let a = Abort::anonymous(None, AbortCause::Interrupted);
        assert_eq!(a.to_string(), "interrupted before the first cycle");
    }
}
