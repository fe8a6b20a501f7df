//! Timing statistics (owned by the runtime work): per-participant wake latency, execution
//! time, deadline misses, end-to-end latency and the host baseline.

use serde::Serialize;
use std::collections::BTreeMap;

/// Percentiles of one measured quantity \[us\].
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Percentiles {
    /// Median \[us\].
    pub p50: f64,
    /// 99th percentile \[us\].
    pub p99: f64,
    /// 99.9th percentile \[us\].
    pub p999: f64,
    /// Maximum \[us\].
    pub max: f64,
}

/// Timing of one participant. A quantity the mode does not measure is `None` (`null` in
/// summary.json), never zeros: in-process runs read no clock, lockstep runs have no scheduled
/// release to be late for.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct ParticipantTiming {
    /// Timer wake latency: wake minus scheduled release, over the cycles in which the
    /// participant slept on its own timer (`timer_wakes` of them); realtime only. This is the
    /// figure to compare with the host probe and with cyclictest.
    pub wake_latency_us: Option<Percentiles>,
    /// Cycles whose wake was on the participant's own timer (realtime).
    pub timer_wakes: u64,
    /// Scheduled release to the step's input available (realtime).
    pub input_wait_us: Option<Percentiles>,
    /// Scheduled release to the start of the step (realtime): what the participant's
    /// schedule cost it, wake-up and input wait together.
    pub start_latency_us: Option<Percentiles>,
    /// Execution time: start of the step to output published (lockstep and realtime).
    pub exec_us: Option<Percentiles>,
    /// Cycles whose output came after the deadline.
    pub deadline_misses: u64,
    /// The CPU the participant was pinned to (`timing.cpus`, its topology entry), if any.
    pub cpu: Option<usize>,
    /// Its timer wake latency against the in-run host probe of its own CPU (the merged probe
    /// when it is not pinned): p50 and p99 ratios.
    pub vs_host: Option<HostRatio>,
}

/// A participant's timer wake latency over a host probe's.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct HostRatio {
    /// Which probe: `cpu<N>`, or `merged` (all CPUs).
    pub probe: String,
    /// p50 over the probe's p50.
    pub p50: f64,
    /// p99 over the probe's p99.
    pub p99: f64,
}

/// One host probe's figures (one CPU).
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct ProbeFigures {
    /// Wake latency of the probe's own timer.
    pub wake_latency_us: Option<Percentiles>,
    /// Wake-ups measured.
    pub samples: u64,
    /// Wake-ups later than 80 % of the period (each one would have left a cycle almost no
    /// time).
    pub late_wakeups: u64,
    /// Periods those late wake-ups covered (a 6 ms stall is one late wake-up of the probe but
    /// six cycles of a run): what the host alone would have cost a run in late cycles.
    pub stalled_periods: u64,
}

/// `timing.host_baseline` and `timing.host_baseline_pre` of summary.json: the host's own
/// timer latency, merged over the CPUs the run uses, and per CPU (`cpu<N>`).
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct HostBaseline {
    /// Merged over every probe.
    #[serde(flatten)]
    pub merged: ProbeFigures,
    /// How long the probes ran \[s\].
    pub duration_s: f64,
    /// Per CPU: `cpu<N>` -> figures.
    #[serde(flatten)]
    pub cpus: BTreeMap<String, ProbeFigures>,
}

/// The `timing` object of summary.json.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct TimingReport {
    /// The host's own timer latency before the participants started (realtime,
    /// `timing.host_baseline_pre_s` > 0).
    pub host_baseline_pre: Option<HostBaseline>,
    /// The host's own timer latency during the run (realtime, `timing.host_probe`).
    pub host_baseline: Option<HostBaseline>,
    /// Per participant (`driver`, `plant`, `ecu`, ...).
    #[serde(flatten)]
    pub participants: BTreeMap<String, ParticipantTiming>,
    /// Sensor publish to command receipt at the plant.
    pub e2e_latency_us: Option<Percentiles>,
}

// ---------------------------------------------------------------------------------------------
// Accumulation (engine thread: no allocation after construction, no I/O)
// ---------------------------------------------------------------------------------------------

use crate::record::CycleRecord;
use hdrhistogram::Histogram;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

/// Largest latency a histogram tracks \[ns\] (10 s; larger values saturate into the top bucket).
const HIST_MAX_NS: u64 = 10_000_000_000;

/// A latency histogram in ns with 3 significant digits (fixed buckets, allocated once:
/// when made, or, [`LatencyHistogram::lazy`], at the first value).
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    h: Option<Histogram<u64>>,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    /// An empty histogram (1 ns .. 10 s).
    pub fn new() -> Self {
        Self {
            h: Some(Self::buckets()),
        }
    }
    /// An empty histogram whose buckets (about 400 kB) are allocated only when a value comes:
    /// an in-process run records no latencies, and a campaign makes thousands of runs.
    pub fn lazy() -> Self {
        Self { h: None }
    }
    fn buckets() -> Histogram<u64> {
        Histogram::new_with_bounds(1, HIST_MAX_NS, 3).expect("static bounds are valid")
    }
    /// Records one value \[ns\].
    pub fn record_ns(&mut self, v: u64) {
        self.h
            .get_or_insert_with(Self::buckets)
            .saturating_record(v);
    }
    /// Number of values.
    pub fn len(&self) -> u64 {
        self.h.as_ref().map_or(0, |h| h.len())
    }
    /// True if empty.
    pub fn is_empty(&self) -> bool {
        self.h.as_ref().is_none_or(|h| h.is_empty())
    }
    /// p50, p99, p99.9 and max \[us\].
    pub fn percentiles(&self) -> Percentiles {
        let Some(h) = self.h.as_ref().filter(|h| !h.is_empty()) else {
            return Percentiles::default();
        };
        let us = |ns: u64| ns as f64 / 1000.0;
        Percentiles {
            p50: us(h.value_at_quantile(0.5)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            max: us(h.max()),
        }
    }
    /// Adds another histogram's values.
    pub fn merge(&mut self, other: &LatencyHistogram) {
        if let Some(o) = &other.h {
            let _ = self.h.get_or_insert_with(Self::buckets).add(o);
        }
    }
    /// Number of values above `ns`.
    pub fn count_above_ns(&self, ns: u64) -> u64 {
        self.h
            .as_ref()
            .map_or(0, |h| h.len() - h.count_between(0, ns))
    }
    /// For the values above `ns`: the number of whole or partial `period_ns` each spans
    /// (rounded up), summed.
    pub fn periods_above_ns(&self, ns: u64, period_ns: u64) -> u64 {
        let Some(h) = &self.h else {
            return 0;
        };
        h.iter_recorded()
            .filter(|v| v.value_iterated_to() > ns)
            .map(|v| {
                let at = h.lowest_equivalent(v.value_iterated_to());
                v.count_at_value() * at.div_ceil(period_ns.max(1))
            })
            .sum()
    }
}

/// The percentiles of `h`, or None when nothing was measured.
fn measured(h: &LatencyHistogram) -> Option<Percentiles> {
    (!h.is_empty()).then(|| h.percentiles())
}

/// Per-participant timing of a run, fed once per cycle.
#[derive(Debug, Clone)]
pub struct TimingAccumulator {
    /// Participant names in record order (the summary's keys).
    names: Vec<String>,
    /// Record index of the participant whose records carry the end-to-end latency (the plant).
    e2e_from: Option<usize>,
    wake: Vec<LatencyHistogram>,
    timer_wakes: Vec<u64>,
    input_wait: Vec<LatencyHistogram>,
    start: Vec<LatencyHistogram>,
    exec: Vec<LatencyHistogram>,
    misses: Vec<u64>,
    input_missing: Vec<u64>,
    e2e: LatencyHistogram,
    /// Cycles in which at least one participant missed its deadline.
    pub late_cycles: u64,
}

impl Default for TimingAccumulator {
    /// The accumulator of the built-in participants.
    fn default() -> Self {
        Self::new(&crate::topology::Topology::default())
    }
}

impl TimingAccumulator {
    /// An accumulator for the participants of `topology` (allocates its histograms now).
    pub fn new(topology: &crate::topology::Topology) -> Self {
        Self::with_histograms(topology, LatencyHistogram::new)
    }

    /// An in-process run's accumulator: its histograms are allocated only if a latency comes.
    pub fn lazy(topology: &crate::topology::Topology) -> Self {
        Self::with_histograms(topology, LatencyHistogram::lazy)
    }

    fn with_histograms(
        topology: &crate::topology::Topology,
        make: fn() -> LatencyHistogram,
    ) -> Self {
        // A validated topology has at most MAX_PARTICIPANTS (the record's arrays).
        let n = topology.len();
        Self {
            names: topology.names(),
            e2e_from: topology.index_of_role(crate::topology::Role::Plant),
            wake: (0..n).map(|_| make()).collect(),
            timer_wakes: vec![0; n],
            input_wait: (0..n).map(|_| make()).collect(),
            start: (0..n).map(|_| make()).collect(),
            exec: (0..n).map(|_| make()).collect(),
            misses: vec![0; n],
            input_missing: vec![0; n],
            e2e: make(),
            late_cycles: 0,
        }
    }

    /// Adds the timing of one recorded cycle (a deadline miss is the `DeadlineMiss` flag, set
    /// by the participant when it finished late or by the supervisor when the record came late
    /// or never).
    pub fn add(&mut self, rec: &CycleRecord) {
        let mut any = false;
        for (i, t) in rec.timing[..self.names.len()].iter().enumerate() {
            if t.flags & bus_types::TimingFlag::DeadlineMiss.code() != 0 {
                self.misses[i] += 1;
                any = true;
            }
            if t.flags & bus_types::TimingFlag::InputMissing.code() != 0 {
                self.input_missing[i] += 1;
            }
            if t.cycle == rec.tick.payload.cycle && t.wake_time_ns > 0 {
                // The phases need a scheduled release (realtime ticks carry one); a wake
                // latency is a timer's only when the participant slept on its own timer.
                if rec.tick.payload.release_time_ns > 0 {
                    if t.flags & bus_types::TimingFlag::TimerWake.code() != 0 {
                        self.wake[i].record_ns(t.wake_latency_ns);
                        self.timer_wakes[i] += 1;
                    }
                    self.input_wait[i].record_ns(t.input_wait_ns);
                    self.start[i].record_ns(t.start_latency_ns);
                }
                self.exec[i].record_ns(t.exec_ns);
            }
        }
        let e2e = self.e2e_from.map_or(0, |i| rec.timing[i].e2e_latency_ns);
        if e2e > 0 {
            self.e2e.record_ns(e2e);
        }
        if any {
            self.late_cycles += 1;
        }
    }

    /// Deadline misses of participant index `i`.
    pub fn misses(&self, i: usize) -> u64 {
        self.misses[i]
    }

    /// Total deadline misses over all participants.
    pub fn total_misses(&self) -> u64 {
        self.misses.iter().sum()
    }

    /// Cycles in which participant `i` had to use an older input.
    pub fn input_missing(&self, i: usize) -> u64 {
        self.input_missing[i]
    }

    /// Wake-latency histogram of participant `i`.
    pub fn wake(&self, i: usize) -> &LatencyHistogram {
        &self.wake[i]
    }

    /// The summary's `timing` object. `host` and `host_pre` are the probes' samples during
    /// and before the run when they ran; `cpus[i]` is the CPU participant `i` was pinned to.
    pub fn report(
        &self,
        host: Option<&HostSamples>,
        host_pre: Option<&HostSamples>,
        cpus: &[Option<usize>],
    ) -> TimingReport {
        let mut participants = BTreeMap::new();
        for (i, name) in self.names.iter().enumerate() {
            let cpu = cpus.get(i).copied().flatten();
            let wake = measured(&self.wake[i]);
            participants.insert(
                name.clone(),
                ParticipantTiming {
                    wake_latency_us: wake,
                    timer_wakes: self.timer_wakes[i],
                    input_wait_us: measured(&self.input_wait[i]),
                    start_latency_us: measured(&self.start[i]),
                    exec_us: measured(&self.exec[i]),
                    deadline_misses: self.misses[i],
                    cpu,
                    vs_host: wake.and_then(|w| host.and_then(|h| h.ratio(&w, cpu))),
                },
            );
        }
        TimingReport {
            host_baseline_pre: host_pre.and_then(HostSamples::baseline),
            host_baseline: host.and_then(HostSamples::baseline),
            participants,
            e2e_latency_us: (!self.e2e.is_empty()).then(|| self.e2e.percentiles()),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Host baseline probes (cyclictest-like, one per CPU)
// ---------------------------------------------------------------------------------------------

/// What the host probes measured: one histogram per CPU, and for how long.
#[derive(Debug, Clone, Default)]
pub struct HostSamples {
    /// (CPU, its probe's wake latencies).
    pub per_cpu: Vec<(usize, LatencyHistogram)>,
    /// How long the probes ran \[s\].
    pub duration_s: f64,
    /// The probes' period \[ns\] (what "late" is measured against).
    pub period_ns: u64,
}

impl HostSamples {
    /// Wake-ups of `h` later than 80 % of the period.
    fn late(&self, h: &LatencyHistogram) -> u64 {
        h.count_above_ns(self.period_ns * 8 / 10)
    }

    fn figures(&self, h: &LatencyHistogram) -> ProbeFigures {
        ProbeFigures {
            wake_latency_us: measured(h),
            samples: h.len(),
            late_wakeups: self.late(h),
            stalled_periods: h.periods_above_ns(self.period_ns * 8 / 10, self.period_ns),
        }
    }

    /// Every probe's samples in one histogram.
    pub fn merged(&self) -> LatencyHistogram {
        let mut m = LatencyHistogram::new();
        for (_, h) in &self.per_cpu {
            m.merge(h);
        }
        m
    }

    /// The summary's object; None when no probe measured anything.
    pub fn baseline(&self) -> Option<HostBaseline> {
        let merged = self.merged();
        (!merged.is_empty()).then(|| HostBaseline {
            merged: self.figures(&merged),
            duration_s: self.duration_s,
            cpus: self
                .per_cpu
                .iter()
                .map(|(c, h)| (format!("cpu{c}"), self.figures(h)))
                .collect(),
        })
    }

    /// `wake` over the probe of `cpu` (the merged probe when None or not probed).
    fn ratio(&self, wake: &Percentiles, cpu: Option<usize>) -> Option<HostRatio> {
        let own = cpu.and_then(|c| self.per_cpu.iter().find(|(pc, _)| *pc == c));
        let (probe, p) = match own {
            Some((c, h)) => (format!("cpu{c}"), measured(h)?),
            None => ("merged".to_string(), measured(&self.merged())?),
        };
        (p.p50 > 0.0 && p.p99 > 0.0).then(|| HostRatio {
            probe,
            p50: wake.p50 / p.p50,
            p99: wake.p99 / p.p99,
        })
    }
}

/// The CPUs a run's host probes measure: the distinct entries of `timing.cpus` when the run
/// is pinned, else every CPU the supervisor may run on (at most
/// [`MAX_HOST_PROBES`](crate::rows::MAX_HOST_PROBES), ascending).
pub fn probe_cpus(pinned: &[usize]) -> Vec<usize> {
    let mut cpus: Vec<usize> = if pinned.is_empty() {
        crate::rt::allowed_cpus()
    } else {
        pinned.to_vec()
    };
    cpus.sort_unstable();
    cpus.dedup();
    cpus.truncate(crate::rows::MAX_HOST_PROBES);
    cpus
}

/// A thread pinned to one CPU that sleeps to absolute deadlines at the run's period and
/// records its own wake latency: the host's timer latency on that CPU.
struct HostProbe {
    cpu: usize,
    latest_ns: Arc<AtomicU64>,
    handle: Option<std::thread::JoinHandle<LatencyHistogram>>,
}

/// One probe per CPU the run uses, started together, stopped together.
pub struct HostProbes {
    stop: Arc<AtomicBool>,
    probes: Vec<HostProbe>,
    period_ns: u64,
    started: std::time::Instant,
}

impl HostProbes {
    /// Starts a probe on each of `cpus` with the period and SCHED_FIFO priority given; the
    /// first release is `t0_ns` (CLOCK_MONOTONIC). A probe that cannot be pinned or get its
    /// priority still runs (its figures are then indicative, as the run's label says).
    pub fn start(
        cpus: &[usize],
        t0_ns: u64,
        period_ns: u64,
        fifo_priority: Option<u8>,
    ) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let mut probes = Vec::with_capacity(cpus.len());
        for &cpu in cpus {
            let latest_ns = Arc::new(AtomicU64::new(0));
            let (s, l) = (Arc::clone(&stop), Arc::clone(&latest_ns));
            let handle = std::thread::Builder::new()
                .name(format!("sbw-probe-cpu{cpu}"))
                .spawn(move || {
                    crate::rt::minimise_timer_slack();
                    let _ = crate::rt::apply(&crate::rt::RtRequest {
                        fifo_priority,
                        lock_memory: false,
                        cpu: Some(cpu),
                    });
                    let mut h = LatencyHistogram::new();
                    let ticker = crate::clock::Ticker { t0_ns, period_ns };
                    let mut k = 0;
                    while !s.load(Ordering::Relaxed) {
                        let w = ticker.wait(k);
                        h.record_ns(w.latency_ns);
                        l.store(w.latency_ns, Ordering::Relaxed);
                        // Like cyclictest: after a stall, resume at the next future release
                        // instead of recording a burst of artificial back-to-back latencies.
                        k = ticker.cycle_at(crate::clock::now_ns()) + 1;
                    }
                    h
                })?;
            probes.push(HostProbe {
                cpu,
                latest_ns,
                handle: Some(handle),
            });
        }
        Ok(Self {
            stop,
            probes,
            period_ns,
            started: std::time::Instant::now(),
        })
    }

    /// Runs probes on `cpus` for `duration_s` and returns what they measured (the pre-run
    /// baseline: nothing else of the run exists yet).
    pub fn measure_for(
        cpus: &[usize],
        period_ns: u64,
        fifo_priority: Option<u8>,
        duration_s: f64,
    ) -> std::io::Result<HostSamples> {
        let t0 = crate::clock::now_ns() + period_ns;
        let probes = Self::start(cpus, t0, period_ns, fifo_priority)?;
        std::thread::sleep(std::time::Duration::from_secs_f64(duration_s.max(0.0)));
        Ok(probes.finish())
    }

    /// The newest wake latency of each probe \[ns\], in the order of the CPUs given to
    /// [`HostProbes::start`]; returns the largest.
    pub fn latest_ns(&self, out: &mut [u64]) -> u64 {
        let mut max = 0;
        for (o, p) in out.iter_mut().zip(&self.probes) {
            *o = p.latest_ns.load(Ordering::Relaxed);
            max = max.max(*o);
        }
        max
    }

    /// Stops the probes and returns their histograms.
    pub fn finish(mut self) -> HostSamples {
        self.stop.store(true, Ordering::Relaxed);
        let duration_s = self.started.elapsed().as_secs_f64();
        let per_cpu = self
            .probes
            .iter_mut()
            .map(|p| {
                let h = p
                    .handle
                    .take()
                    .and_then(|h| h.join().ok())
                    .unwrap_or_default();
                (p.cpu, h)
            })
            .collect();
        HostSamples {
            per_cpu,
            duration_s,
            period_ns: self.period_ns,
        }
    }
}

impl Drop for HostProbes {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for p in &mut self.probes {
            if let Some(h) = p.handle.take() {
                let _ = h.join();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Percentiles against a distribution whose quantiles are known exactly.
    #[test]
    fn percentiles_of_a_uniform_ramp() {
        let mut h = LatencyHistogram::new();
        for v in 1..=10_000u64 {
            h.record_ns(v * 1000); // 1 us .. 10 ms
        }
        let p = h.percentiles();
        assert!((p.p50 - 5000.0).abs() / 5000.0 < 2e-3, "{p:?}");
        assert!((p.p99 - 9900.0).abs() / 9900.0 < 2e-3, "{p:?}");
        assert!((p.p999 - 9990.0).abs() / 9990.0 < 2e-3, "{p:?}");
        assert!((p.max - 10_000.0).abs() / 10_000.0 < 2e-3, "{p:?}");
    }

    /// Late wake-ups and the periods they span, against counts made by hand.
    #[test]
    fn stalls_count_the_periods_they_cover() {
        let mut h = LatencyHistogram::new();
        for _ in 0..100 {
            h.record_ns(30_000); // ordinary wake-ups
        }
        h.record_ns(850_000); // late, inside one period
        h.record_ns(6_000_000); // a 6 ms stall: six periods
        h.record_ns(2_500_000); // three periods
        assert_eq!(h.count_above_ns(800_000), 3);
        assert_eq!(h.periods_above_ns(800_000, 1_000_000), 1 + 6 + 3);
    }

    #[test]
    fn misses_and_late_cycles_are_counted_separately() {
        let mut acc = TimingAccumulator::default();
        let miss = bus_types::TimingFlag::DeadlineMiss.code();
        let mut r = CycleRecord::default();
        r.timing[1].flags = miss;
        r.timing[2].flags = miss | bus_types::TimingFlag::InputMissing.code();
        acc.add(&r);
        let mut r = CycleRecord::default();
        r.timing[0].flags = miss;
        acc.add(&r);
        assert_eq!(acc.misses(0), 1);
        assert_eq!(acc.misses(1), 1);
        assert_eq!(acc.total_misses(), 3);
        assert_eq!(acc.late_cycles, 2);
        assert_eq!(acc.input_missing(2), 1);
    }
}
