//! The recorder's writer thread: drains the record channel, derives each cycle's rows once,
//! feeds every output format ([`Artifact`](super::artifact::Artifact)) and keeps the run in
//! memory for the summary.

use super::artifact::{Cycle, FlushPoint};
use super::formats::AnyArtifact;
use super::{Msg, Shared};
use crate::analysis::{Metrics, MetricsAcc};
use crate::record::CycleRecord;
use crate::rows::{FaultEvent, RunMeta, SignalRow, TimingRow, TimingTable};
use crossbeam::channel::{Receiver, RecvTimeoutError, Sender};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

/// Most records formatted into one batch before it is written.
const MAX_BATCH: usize = 1000;

/// What the writer thread hands back when the channel closes.
pub(super) struct WriterOutput {
    pub signals: Vec<SignalRow>,
    pub timing: TimingTable,
    /// Rows written to the files (equal to `signals.len()` when `stride` is 1).
    pub rows_written: u64,
    /// `signals` and `timing` hold every `stride`-th row (rows 0, stride, 2 stride, ...): 1
    /// while the run fits in `keep_rows`, doubled each time it outgrows them again.
    pub stride: usize,
    pub events: Vec<FaultEvent>,
    /// The output formats, still open so that the summary can be added (MCAP metadata).
    pub artifacts: Vec<AnyArtifact>,
    /// The metrics of every row written, against y = 0 (no reference path): measured while
    /// the run goes on, so that the end of the run need not go over the rows again.
    pub metrics: Metrics,
    /// I/O errors (the first one stops writing the file concerned).
    pub errors: Vec<String>,
}

/// One output format on the writer thread; `live` until its first error.
struct Slot {
    artifact: AnyArtifact,
    live: bool,
}

impl Slot {
    /// Runs `f` on the format if it is still live; the first error is recorded and stops it.
    #[inline]
    fn run<T>(
        &mut self,
        errors: &mut Vec<String>,
        f: impl FnOnce(&mut AnyArtifact) -> anyhow::Result<T>,
    ) -> Option<T> {
        if !self.live {
            return None;
        }
        match f(&mut self.artifact) {
            Ok(v) => Some(v),
            Err(e) => {
                errors.push(format!("{e:#}"));
                self.live = false;
                None
            }
        }
    }
}

/// The writer thread's body.
pub(super) fn run(
    rx: Receiver<Msg>,
    pool: Sender<Vec<CycleRecord>>,
    artifacts: Vec<AnyArtifact>,
    meta: RunMeta,
    shared: Arc<Shared>,
    keep_rows: usize,
) -> WriterOutput {
    crate::rt::demote_to_normal_priority();
    // Reserve the whole run up front (when its length is known): growing two Vecs of
    // 60 000 rows by doubling copied tens of MB and was a visible share of the writer's time.
    let expected = if meta.duration_s.is_finite() && meta.duration_s > 0.0 && meta.period_us > 0 {
        ((meta.duration_s * 1e6 / meta.period_us as f64).round() as usize).saturating_add(1)
    } else {
        0
    };
    let keep_rows = keep_rows.max(2);
    let reserve = expected.min(keep_rows);
    let mut out = WriterOutput {
        signals: Vec::with_capacity(reserve),
        timing: TimingTable {
            layout: meta.timing_layout.clone(),
            rows: Vec::with_capacity(reserve),
        },
        rows_written: 0,
        stride: 1,
        events: Vec::new(),
        artifacts: Vec::new(),
        metrics: Metrics::default(),
        errors: Vec::new(),
    };
    let mut slots: Vec<Slot> = artifacts
        .into_iter()
        .map(|artifact| Slot {
            artifact,
            live: true,
        })
        .collect();
    let mut metrics = MetricsAcc::new(None);
    let mut open = true;
    while open {
        let first = match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(m) => Some(m),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        let mut batch = 0usize;
        let mut next = first;
        while let Some(msg) = next.take() {
            match msg {
                Msg::Cycles(mut recs) => {
                    for rec in &recs {
                        let s = SignalRow::from_record(rec);
                        let t = TimingRow::from_record(rec, &meta.timing_layout);
                        let cycle = Cycle {
                            record: rec,
                            signal: &s,
                            timing: &t,
                        };
                        for slot in &mut slots {
                            slot.run(&mut out.errors, |a| a.write_cycle(&cycle, &meta));
                        }
                        metrics.push(&s);
                        if out.rows_written.is_multiple_of(out.stride as u64) {
                            if out.signals.len() == keep_rows {
                                // Full: keep every other row and twice the stride, so memory
                                // stays at `keep_rows` whatever the run's length (the files
                                // hold every row; the metrics are measured on every row).
                                out.stride *= 2;
                                decimate_in_place(&mut out.signals);
                                decimate_in_place(&mut out.timing.rows);
                            }
                            if out.rows_written.is_multiple_of(out.stride as u64) {
                                out.signals.push(s);
                                out.timing.rows.push(t);
                            }
                        }
                        out.rows_written += 1;
                    }
                    batch += recs.len();
                    recs.clear();
                    // Back to the engine for refilling (fails only once it has finished).
                    let _ = pool.try_send(recs);
                }
                Msg::Event(ev) => {
                    for slot in &mut slots {
                        slot.run(&mut out.errors, |a| a.write_event(&ev, &meta));
                    }
                    out.events.push(ev);
                }
            }
            if batch < MAX_BATCH {
                match rx.try_recv() {
                    Ok(m) => next = Some(m),
                    Err(crossbeam::channel::TryRecvError::Empty) => {}
                    Err(crossbeam::channel::TryRecvError::Disconnected) => open = false,
                }
            }
        }
        // Nothing but events (or nothing at all) arrived: an idle wake.
        let at = if batch == 0 {
            FlushPoint::Idle
        } else {
            FlushPoint::Batch
        };
        let mut synced = true;
        for slot in &mut slots {
            synced &= slot.run(&mut out.errors, |a| a.flush(at)).unwrap_or(true);
        }
        if synced {
            shared.flushed.store(out.rows_written, Ordering::Release);
        }
        shared
            .written
            .store(out.signals.len() as u64, Ordering::Release);
    }
    for slot in &mut slots {
        slot.run(&mut out.errors, |a| a.flush(FlushPoint::End));
    }
    out.artifacts = slots.into_iter().map(|s| s.artifact).collect();
    out.metrics = metrics.finish();
    out
}

/// Keeps the rows at even positions (0, 2, 4, ...), in order, without reallocating.
fn decimate_in_place<T: Copy>(rows: &mut Vec<T>) {
    let n = rows.len().div_ceil(2);
    for i in 0..n {
        rows[i] = rows[2 * i];
    }
    rows.truncate(n);
}

#[cfg(test)]
mod tests {
    #[test]
    fn decimation_keeps_the_even_positions_in_order() {
        let mut v: Vec<u32> = (0..7).collect();
        super::decimate_in_place(&mut v);
        assert_eq!(v, [0, 2, 4, 6]);
        let mut e: Vec<u32> = Vec::new();
        super::decimate_in_place(&mut e);
        assert!(e.is_empty());
    }
}
