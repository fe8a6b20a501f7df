//! Where every mode's cycles go: the recorder (run directory), the timing statistics, the
//! optional in-memory copy, and the checks that turn a bad plant state into an abort.

use super::{RunOptions, RunOutcome, RunResult};
use crate::analysis::SummaryInputs;
use crate::faults::FaultSchedule;
use crate::record::CycleRecord;
use crate::recorder::{Recorder, RecorderOptions};
use crate::rows::RunMeta;
use crate::scenario::{Mode, Scenario};
use crate::timing::{HostSamples, TimingAccumulator};
use anyhow::Context;
use bus_types::PlantStatus;

pub(crate) struct Sink {
    recorder: Option<Recorder>,
    records: Option<Vec<CycleRecord>>,
    /// Every cycle's signal row (`RunOptions::keep_signals`).
    signals: Option<Vec<crate::rows::SignalRow>>,
    /// A redundant run: the channels' reaction is analysed too.
    redundant: bool,
    /// Redundant runs: the first cycle of degraded operation (a channel lost or passive, or a
    /// latched finding; see `ChannelObservation::degraded`).
    degraded_from: Option<u64>,
    pub acc: TimingAccumulator,
    schedule: FaultSchedule,
    /// Measures each fault's detection and reaction from the recorded cycles (faults work).
    analyser: crate::faults::FaultAnalyser,
    pub cycles: u64,
    pub input_missing: u64,
    /// The scenario's initial speed [m/s] (the criterion `min_distance_fraction`).
    speed_m_s: f64,
    mode: Mode,
    pub warnings: Vec<String>,
    /// summary.json `participants`: one object per participant in record order (name, role,
    /// code, how it started, the command line that ran).
    pub participants: Vec<serde_json::Value>,
    started: std::time::Instant,
    /// When the cycle loop started, on the calendar (summary.json `started_utc`).
    started_at: std::time::SystemTime,
    /// `--live`: the decimated cycles and the fault events are offered to it too.
    live: Option<std::sync::Arc<crate::live::LiveFeed>>,
}

/// The summary entry of one participant; `argv` is the command line that started it (none
/// for an in-process node or an attached program).
pub(crate) fn participant_entry(
    p: &crate::topology::Participant,
    argv: Option<&[String]>,
) -> serde_json::Value {
    use crate::topology::Start;
    serde_json::json!({
        "name": p.name,
        "role": p.role.name(),
        "code": p.code,
        "start": match p.start {
            Start::BuiltIn => "built-in",
            Start::Command(_) => "command",
            Start::Attach => "attach",
        },
        "command": argv,
    })
}

impl Sink {
    /// A sink for a run of `sc` in `mode`; `probe_cpus` are the CPUs with a host probe (a
    /// timing.csv column each).
    pub fn new(
        sc: &Scenario,
        opts: &RunOptions,
        mode: Mode,
        probe_cpus: &[usize],
    ) -> anyhow::Result<Self> {
        let recorder = match &opts.run_dir {
            Some(dir) => {
                let meta = RunMeta {
                    scenario_name: sc.name.clone(),
                    scenario_toml: sc.as_run(mode),
                    mode,
                    seed: sc.seed,
                    period_us: sc.timing.period_us,
                    duration_s: sc.duration_s,
                    timing_layout: crate::rows::TimingLayout::of(&sc.topology)
                        .with_probes(probe_cpus),
                    signal_layout: crate::rows::SignalLayout::of(&sc.topology),
                };
                let mut ro = opts
                    .recorder
                    .unwrap_or_else(|| RecorderOptions::for_mode(mode));
                if opts.quiet {
                    ro.progress = false;
                }
                Some(Recorder::start_with(dir, &meta, ro).context(super::InputError)?)
            }
            None => None,
        };
        // The fault-free reference run, made before this run starts so the realtime loop
        // only compares against rows already in memory.
        let reference = if let Some(r) = &opts.reference {
            Some(std::sync::Arc::clone(r))
        } else if sc.compare_fault_free && !sc.faults.is_empty() {
            Some(super::fault_free_reference(sc).context("fault-free reference run")?)
        } else {
            None
        };
        // A fault run's figures overlay its fault-free run, by default: in process it costs
        // about one in-process run of the scenario (0.5 s for the 5 s lane change in a debug
        // build), little beside the figures themselves. It is made here for the figures only
        // when the scenario does not ask for the comparison, so summary.json stays as the
        // scenario asked; a scenario with a program of its own cannot run in process, and a
        // run longer than FAULT_FREE_OVERLAY_MAX_CYCLES would hold too many rows: no overlay.
        let mut recorder = recorder;
        let mut warnings = Vec::new();
        if let Some(rec) = recorder.as_mut().filter(|r| r.draws_figures()) {
            if !sc.faults.is_empty() {
                let overlay = match &reference {
                    Some(r) => Some(std::sync::Arc::clone(r)),
                    None if sc.topology.participants().iter().any(|p| p.is_foreign())
                        || sc.cycles() > super::FAULT_FREE_OVERLAY_MAX_CYCLES =>
                    {
                        None
                    }
                    None => match super::fault_free_reference(sc) {
                        Ok(r) => Some(r),
                        Err(e) => {
                            warnings.push(format!(
                                "no fault-free overlay in the figures: the fault-free run failed: {e:#}"
                            ));
                            None
                        }
                    },
                };
                if let Some(r) = overlay {
                    rec.set_fault_free(r);
                }
            }
        }
        let n = sc.cycles() as usize;
        Ok(Self {
            recorder,
            records: opts.keep_records.then(|| Vec::with_capacity(n)),
            signals: opts.keep_signals.then(|| Vec::with_capacity(n)),
            // Real processes' latencies go into histograms made now (not on the cycle path); an
            // in-process run has none, and a campaign makes thousands of them.
            acc: if mode == Mode::Inprocess {
                TimingAccumulator::lazy(&sc.topology)
            } else {
                TimingAccumulator::new(&sc.topology)
            },
            speed_m_s: sc.speed_m_s(),
            schedule: sc.fault_schedule(),
            analyser: {
                let mut a = crate::faults::FaultAnalyser::new(sc.fault_schedule(), reference);
                if sc.is_redundant() {
                    a.set_redundant();
                }
                a
            },
            redundant: sc.is_redundant(),
            degraded_from: None,
            cycles: 0,
            input_missing: 0,
            mode,
            warnings,
            participants: sc
                .topology
                .participants()
                .iter()
                .map(|p| participant_entry(p, None))
                .collect(),
            started: std::time::Instant::now(),
            started_at: std::time::SystemTime::now(),
            live: opts.live.clone(),
        })
    }

    /// Restarts the wall clock (after set-up, so `wall_s` is the cycle loop only).
    pub fn start_clock(&mut self) {
        self.started = std::time::Instant::now();
        self.started_at = std::time::SystemTime::now();
        if let Some(l) = &self.live {
            l.mark_start();
        }
    }

    /// The tick of cycle `k` of an in-process run: the cycle's faults filled in, their onset
    /// and clear events recorded, sealed by the supervisor.
    pub fn release_in_process(
        &mut self,
        k: u64,
        period_ns: u64,
        seal: &mut crate::participant::Sealer,
    ) -> (bus_types::Tick, bus_types::TickSample) {
        let mut tick = bus_types::Tick::step(k, period_ns);
        let edges = self.schedule.fill_tick(&mut tick);
        self.fault_edges(k, edges);
        let sample = seal.seal(bus_types::ParticipantId::Supervisor, k, tick);
        (tick, sample)
    }

    pub fn schedule(&self) -> &FaultSchedule {
        &self.schedule
    }

    /// Records fault onset/clear events (rare, allocates).
    pub fn fault_edges(&mut self, cycle: u64, edges: crate::faults::FaultEdges) {
        if edges.is_empty() {
            return;
        }
        if self.recorder.is_none() && self.live.is_none() {
            return;
        }
        for e in crate::faults::recorder_events(&self.schedule, cycle, edges) {
            if let Some(l) = &self.live {
                l.event(e.clone());
            }
            if let Some(r) = &mut self.recorder {
                r.record_event(e);
            }
        }
    }

    /// A participant under a process fault with the restart policy sent nothing for `cycle`:
    /// the supervisor's completeness check is the fault's detection. (The ECU's and the
    /// plant's missing outputs also show in the recorded stamps; the driver's do not.)
    /// A redundant ECU channel died without a scheduled fault and the run goes on with its
    /// partner: a fault event and a warning say so.
    pub fn channel_lost(&mut self, name: &str, cycle: u64, how: &str) {
        let time_s = self.schedule.time_s(cycle);
        self.warnings.push(format!(
            "{name} {how} in cycle {cycle} (not a scheduled fault); the run went on with its partner channel"
        ));
        let e = crate::rows::FaultEvent {
            cycle,
            time_s,
            event: "lost".into(),
            kind: "unscheduled-death".into(),
            target: name.into(),
            detail: how.into(),
        };
        if let Some(l) = &self.live {
            l.event(e.clone());
        }
        if let Some(r) = &mut self.recorder {
            r.record_event(e);
        }
    }

    pub fn output_missing(&mut self, who: u32, policy: crate::faults::FailurePolicy, cycle: u64) {
        self.analyser.note_policy_taken(who, cycle, policy);
    }

    /// Takes one completed cycle; returns an abort reason when the plant state went bad.
    pub fn push(&mut self, rec: &CycleRecord) -> Option<String> {
        self.acc.add(rec);
        if rec
            .timing
            .iter()
            .any(|t| t.flags & bus_types::TimingFlag::InputMissing.code() != 0)
        {
            self.input_missing += 1;
        }
        self.cycles += 1;
        let truth = rec.truth.sample.payload;
        let k = rec.tick.payload.cycle;
        if self.redundant {
            let obs = crate::faults::channels::ChannelObservation::of(rec);
            if self.degraded_from.is_none() && obs.degraded() {
                self.degraded_from = Some(rec.tick.payload.cycle);
            }
            if !self.analyser.is_empty() {
                self.analyser.observe_channels(&obs);
            }
        }
        if !self.analyser.is_empty() || self.signals.is_some() {
            let row = crate::rows::SignalRow::from_record(rec);
            if !self.analyser.is_empty() {
                let missing = rec
                    .timing
                    .iter()
                    .filter(|t| t.flags & bus_types::TimingFlag::InputMissing.code() != 0)
                    .map(|t| t.participant);
                self.analyser.observe_inputs(k, missing);
                self.analyser.observe(&row);
            }
            if let Some(v) = &mut self.signals {
                v.push(row);
            }
        }
        if let Some(v) = &mut self.records {
            v.push(*rec);
        }
        if let Some(r) = &mut self.recorder {
            r.record(rec);
        }
        if let Some(l) = &self.live {
            l.offer(rec);
        }
        match PlantStatus::try_from(truth.status) {
            Ok(PlantStatus::Ok) => None,
            Ok(s) => {
                let i = truth.bad_state_index as usize;
                let name = plant::STATE_NAMES.get(i).copied().unwrap_or("?");
                Some(format!(
                    "plant state {} ({name}) {} at t = {:.3} s (cycle {k})",
                    i,
                    if s == PlantStatus::NonFinite {
                        "went non-finite"
                    } else {
                        "left its plausible range"
                    },
                    truth.time_s
                ))
            }
            Err(_) => Some(format!(
                "plant reported an invalid status code {} in cycle {k}",
                truth.status
            )),
        }
    }

    /// Closes the run: writes summary and plots when there is a recorder.
    pub fn finish(
        mut self,
        abort: Option<crate::abort::Abort>,
        host: Option<&HostSamples>,
        host_pre: Option<&HostSamples>,
        cpus: &[Option<usize>],
        timing_label: Option<String>,
    ) -> anyhow::Result<RunOutcome> {
        let wall_s = self.started.elapsed().as_secs_f64();
        let abort_reason = abort.as_ref().map(ToString::to_string);
        let timing = self.acc.report(host, host_pre, cpus);
        let result = if abort_reason.is_some() {
            RunResult::Aborted
        } else {
            RunResult::Ok
        };
        let mut extra = serde_json::Map::new();
        extra.insert("deadline_misses".into(), self.acc.total_misses().into());
        extra.insert("late_cycles".into(), self.acc.late_cycles.into());
        extra.insert("input_missing_cycles".into(), self.input_missing.into());
        extra.insert("wall_time_s".into(), wall_s.into());
        extra.insert(
            "started_utc".into(),
            crate::clock::rfc3339_utc(self.started_at).into(),
        );
        extra.insert(
            "participants".into(),
            serde_json::Value::Array(std::mem::take(&mut self.participants)),
        );
        if !self.warnings.is_empty() {
            extra.insert("warnings".into(), self.warnings.clone().into());
        }
        if self.redundant {
            extra.insert("degraded".into(), self.degraded_from.is_some().into());
            extra.insert(
                "degraded_from_s".into(),
                self.degraded_from.map(|c| self.schedule.time_s(c)).into(),
            );
        }
        if let Some(a) = &abort {
            self.analyser.note_abort(a);
        }
        let faults = self.analyser.reports();
        if let Some(l) = self.live.take() {
            for e in crate::faults::reaction_events(&faults, self.schedule.period_ns()) {
                l.event(e);
            }
            extra.insert("live".into(), l.finish());
        }
        let data = match self.recorder {
            Some(mut r) => Some(
                {
                    for e in crate::faults::reaction_events(&faults, self.schedule.period_ns()) {
                        r.record_event(e);
                    }
                    r
                }
                .finish(SummaryInputs {
                    result,
                    abort_reason: abort_reason.clone(),
                    cycles: self.cycles,
                    timing: timing.clone(),
                    faults: faults.clone(),
                    timing_label: timing_label.clone(),
                    extra,
                    reference_path: None,
                    speed_m_s: Some(self.speed_m_s),
                    period_s: self.schedule.period_ns() as f64 * 1e-9,
                })
                .context(super::InputError)?,
            ),
            None => None,
        };
        Ok(RunOutcome {
            mode: self.mode,
            result,
            abort_reason,
            abort,
            cycles: self.cycles,
            timing,
            timing_label,
            deadline_misses: self.acc.total_misses(),
            late_cycles: self.acc.late_cycles,
            input_missing: self.input_missing,
            records: self.records.unwrap_or_default(),
            signals: self.signals.unwrap_or_default(),
            faults,
            data,
            wall_s,
            warnings: self.warnings,
            exits: Vec::new(),
        })
    }
}
