//! `sbw participant check SCENARIO --name N`: does a participant keep the contract of
//! docs/participants.md, on its own, before it joins a real run?
//!
//! The check is a short lockstep run of the scenario without its faults, with every other
//! participant as the scenario has it, kept in memory. Then it reads what participant N did:
//! its ready record was accepted (contract version, layout hash), every sample it published is
//! stamped with the cycle it belongs to, its own code and a sequence number one above the last,
//! and carries a valid CRC; it sent one timing record per cycle with the right cycle and code
//! and never had to fall back to an older input; and it left by itself on the Stop tick.

use crate::engine::{self, AbortCause, ParticipantExit, RunOptions, RunOutcome};
use crate::record::{CycleRecord, Received};
use crate::scenario::{Mode, Scenario};
use crate::topology::{Participant, Role};
use bus_types::{Payload, Sample, TimingFlag};

/// One finding of the check.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Finding {
    /// What was checked, in a few words.
    pub what: String,
    /// None if it held, else what was wrong (the first instance and how many).
    pub problem: Option<String>,
}

impl Finding {
    fn ok(what: impl Into<String>) -> Self {
        Self {
            what: what.into(),
            problem: None,
        }
    }
    fn fail(what: impl Into<String>, problem: impl Into<String>) -> Self {
        Self {
            what: what.into(),
            problem: Some(problem.into()),
        }
    }
}

/// The result of a check.
#[derive(Debug, Clone)]
pub struct Report {
    /// The participant checked.
    pub name: String,
    /// Cycles run.
    pub cycles: u64,
    /// Every finding, in check order.
    pub findings: Vec<Finding>,
}

impl Report {
    /// True if every check held.
    pub fn conforms(&self) -> bool {
        self.findings.iter().all(|f| f.problem.is_none())
    }

    /// The report as printed: one line per finding, then the verdict.
    pub fn render(&self) -> String {
        let mut s = String::new();
        for f in &self.findings {
            match &f.problem {
                None => s.push_str(&format!("  ok    {}\n", f.what)),
                Some(p) => s.push_str(&format!("  FAIL  {}: {p}\n", f.what)),
            }
        }
        s.push_str(&if self.conforms() {
            format!(
                "participant {} keeps the contract ({} cycles)\n",
                self.name, self.cycles
            )
        } else {
            format!("participant {} does not keep the contract\n", self.name)
        });
        s
    }
}

/// Runs the check of participant `name` of `sc` for `cycles` cycles.
pub fn check(sc: &Scenario, name: &str, cycles: u64) -> anyhow::Result<Report> {
    let p = sc
        .topology
        .by_name(name)
        .ok_or_else(|| anyhow::anyhow!("participants.{name}: no participant of that name"))?
        .clone();
    let mut sc = sc.clone();
    sc.faults.clear();
    sc.compare_fault_free = false;
    sc.criteria_table = toml::Table::new();
    sc.duration_s = (cycles.max(2) - 1) as f64 * sc.timing.period_us as f64 * 1e-6;
    let out = engine::run(
        &sc,
        &RunOptions {
            mode: Some(Mode::Lockstep),
            keep_records: true,
            quiet: true,
            ..Default::default()
        },
    )?;
    Ok(Report {
        name: name.to_string(),
        cycles: out.records.len() as u64,
        findings: findings(&sc, &p, &out),
    })
}

fn findings(sc: &Scenario, p: &Participant, out: &RunOutcome) -> Vec<Finding> {
    let mut f = Vec::new();
    let named = |a: &engine::Abort| a.participants.contains(&p.name);
    match &out.abort {
        Some(a) if matches!(a.cause, AbortCause::Refused { .. }) && named(a) => {
            f.push(Finding::fail("ready record", a.to_string()));
            return f;
        }
        Some(a) if a.cycle.is_none() => {
            f.push(Finding::fail("connected", a.to_string()));
            return f;
        }
        _ => f.push(Finding::ok(format!(
            "connected: contract version {}, layout hash {:#018x}",
            bus_types::contract::CONTRACT_VERSION,
            bus_types::contract::layout_hash()
        ))),
    }
    match &out.abort {
        None => f.push(Finding::ok(format!("ran {} cycles", out.records.len()))),
        Some(a) => f.push(Finding::fail("ran every cycle", a.to_string())),
    }
    let t = &sc.topology;
    let shadows = t.shadows();
    let commanding = t.commanding().map(|(i, _)| i);
    let me = t.index_of_code(p.code);
    match p.role {
        Role::Ecu => {
            if me == commanding {
                f.push(stamps("actuators", p, &out.records, |r| r.actuators));
            } else if let Some(s) = shadows.iter().position(|(i, _)| Some(*i) == me) {
                f.push(stamps("its actuator topic", p, &out.records, |r| {
                    r.shadows[s]
                }));
            }
        }
        Role::Plant => {
            f.push(stamps("truth", p, &out.records, |r| r.truth));
            f.push(stamps("sensors", p, &out.records, |r| r.sensors));
        }
        Role::Driver => f.push(stamps("driver", p, &out.records, |r| r.driver)),
        Role::Custom => {}
    }
    if let Some(i) = me {
        f.push(timing(p, i, &out.records));
        f.push(match out.exits.get(i) {
            Some(ParticipantExit::OnStop) => Finding::ok("left on the Stop tick"),
            Some(ParticipantExit::NotWatched) => {
                Finding::ok("left on the Stop tick: not watched (attached)")
            }
            Some(e) => Finding::fail(
                "left on the Stop tick",
                format!("still running 1 s after the Stop tick ({e:?})"),
            ),
            None => Finding::fail("left on the Stop tick", "no process"),
        });
    }
    f
}

/// Every recorded sample of one output: stamped cycle k, the participant's code, sequence +1,
/// valid CRC.
fn stamps<T: Payload>(
    what: &str,
    p: &Participant,
    records: &[CycleRecord],
    pick: impl Fn(&CycleRecord) -> Received<Sample<T>>,
) -> Finding {
    let label = format!(
        "{what}: stamped cycle k, source {}, sequence +1, valid CRC",
        p.code
    );
    let mut bad = 0usize;
    let mut first: Option<String> = None;
    let mut last_seq: Option<u64> = None;
    for r in records {
        let k = r.tick.payload.cycle;
        let s = pick(r);
        let st = s.sample.stamp;
        let problem = if !s.checksum_ok {
            Some(format!("cycle {k}: CRC does not match"))
        } else if st.cycle != k {
            Some(format!("cycle {k}: stamped cycle {}", st.cycle))
        } else if st.source != p.code {
            Some(format!("cycle {k}: source {}", st.source))
        } else if last_seq.is_some_and(|q| st.sequence != q.wrapping_add(1)) {
            Some(format!(
                "cycle {k}: sequence {} after {}",
                st.sequence,
                last_seq.unwrap_or(0)
            ))
        } else {
            None
        };
        last_seq = Some(st.sequence);
        if let Some(pr) = problem {
            bad += 1;
            first.get_or_insert(pr);
        }
    }
    match first {
        None => Finding::ok(format!("{label} ({} samples)", records.len())),
        Some(p) => Finding::fail(label, format!("{p} ({bad} of {} samples)", records.len())),
    }
}

/// One timing record per cycle, of that cycle and code, no input missing.
fn timing(p: &Participant, i: usize, records: &[CycleRecord]) -> Finding {
    let label = "timing: one record per cycle, of that cycle, no InputMissing";
    let mut first = None;
    let mut bad = 0;
    for r in records {
        let k = r.tick.payload.cycle;
        let t = r.timing[i];
        let problem = if t.participant != p.code || t.cycle != k {
            Some(format!(
                "cycle {k}: record of cycle {} from code {}",
                t.cycle, t.participant
            ))
        } else if t.flags & TimingFlag::InputMissing.code() != 0 {
            Some(format!(
                "cycle {k}: InputMissing (an input of the cycle was not waited for)"
            ))
        } else {
            None
        };
        if let Some(pr) = problem {
            bad += 1;
            first.get_or_insert(pr);
        }
    }
    match first {
        None => Finding::ok(label),
        Some(pr) => Finding::fail(label, format!("{pr} ({bad} of {} cycles)", records.len())),
    }
}
