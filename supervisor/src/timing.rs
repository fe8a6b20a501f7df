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
    /// Wake latency (actual wake minus scheduled release); realtime only.
    pub wake_latency_us: Option<Percentiles>,
    /// Execution time (wake to output published); lockstep and realtime.
    pub exec_us: Option<Percentiles>,
    /// Cycles whose output came after the deadline.
    pub deadline_misses: u64,
}

/// The `timing` object of summary.json.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct TimingReport {
    /// The host's own timer latency measured in the same run.
    pub host_baseline: Option<ParticipantTiming>,
    /// Per participant (`driver`, `plant`, `ecu`, `supervisor`).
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
                // A wake latency needs a scheduled release (realtime ticks carry one).
                if rec.tick.payload.release_time_ns > 0 {
                    self.wake[i].record_ns(t.wake_latency_ns);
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

    /// The summary's `timing` object; `host` is the probe's histogram when one ran.
    pub fn report(&self, host: Option<&LatencyHistogram>) -> TimingReport {
        let mut participants = BTreeMap::new();
        for (i, name) in self.names.iter().enumerate() {
            participants.insert(
                name.clone(),
                ParticipantTiming {
                    wake_latency_us: measured(&self.wake[i]),
                    exec_us: measured(&self.exec[i]),
                    deadline_misses: self.misses[i],
                },
            );
        }
        TimingReport {
            host_baseline: host.filter(|h| !h.is_empty()).map(|h| ParticipantTiming {
                wake_latency_us: Some(h.percentiles()),
                ..Default::default()
            }),
            participants,
            e2e_latency_us: (!self.e2e.is_empty()).then(|| self.e2e.percentiles()),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Host baseline probe (cyclictest-like)
// ---------------------------------------------------------------------------------------------

/// A thread that sleeps to absolute deadlines at the run's period and priority and records
/// its own wake latency: the host's timer latency, measured in the same run.
pub struct HostProbe {
    stop: Arc<AtomicBool>,
    latest_ns: Arc<AtomicU64>,
    handle: Option<std::thread::JoinHandle<(LatencyHistogram, crate::rt::RtStatus)>>,
}

impl HostProbe {
    /// Starts the probe with the same period and real-time request as the clock thread; its
    /// first release is `t0_ns` (CLOCK_MONOTONIC).
    pub fn start(t0_ns: u64, period_ns: u64, rt: crate::rt::RtRequest) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let latest_ns = Arc::new(AtomicU64::new(0));
        let (s, l) = (Arc::clone(&stop), Arc::clone(&latest_ns));
        let handle = std::thread::Builder::new()
            .name("sbw-host-probe".into())
            .spawn(move || {
                crate::rt::minimise_timer_slack();
                let st = crate::rt::apply(&crate::rt::RtRequest {
                    lock_memory: false,
                    ..rt
                });
                let mut h = LatencyHistogram::new();
                let ticker = crate::clock::Ticker { t0_ns, period_ns };
                let mut k = 0;
                while !s.load(Ordering::Relaxed) {
                    let w = ticker.wait(k);
                    h.record_ns(w.latency_ns);
                    l.store(w.latency_ns, Ordering::Relaxed);
                    // Like cyclictest: after a stall, resume at the next future release instead of
                    // recording a burst of artificial back-to-back "latencies".
                    k = ticker.cycle_at(crate::clock::now_ns()) + 1;
                }
                (h, st)
            })?;
        Ok(Self {
            stop,
            latest_ns,
            handle: Some(handle),
        })
    }

    /// The newest wake latency \[ns\].
    pub fn latest_ns(&self) -> u64 {
        self.latest_ns.load(Ordering::Relaxed)
    }

    /// Stops the probe and returns its histogram and the scheduling it got.
    pub fn finish(mut self) -> (LatencyHistogram, crate::rt::RtStatus) {
        self.stop.store(true, Ordering::Relaxed);
        self.handle
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for HostProbe {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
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
