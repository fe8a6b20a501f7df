//! The live one-line status of a run on stderr:
//! `cycle 1234/5000  t 1.234 s  misses 0  worst wake 87 us  dropped 0`.
//!
//! Shown only when stderr is a terminal (quiet in CI, pipes and files). The engine side only
//! stores a few atomics per cycle ([`Progress::observe`]); a separate thread formats and
//! prints the line at most 10 times a second, so the 1 kHz loop never formats or writes.

use crate::record::CycleRecord;
use bus_types::TimingFlag;
use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// Refresh interval of the line.
const REFRESH: Duration = Duration::from_millis(100);

#[derive(Debug, Default)]
struct State {
    cycle: AtomicU64,
    /// Misses counted from the records' deadline flags.
    misses: AtomicU64,
    /// Misses as the engine counts them (u64::MAX = not reported; then `misses` is shown).
    engine_misses: AtomicU64,
    worst_wake_ns: AtomicU64,
    dropped: AtomicU64,
    stop: AtomicBool,
}

/// Handle of the progress line.
pub struct Progress {
    state: Arc<State>,
    thread: Option<JoinHandle<()>>,
}

impl Progress {
    /// Starts the line when stderr is a terminal; `None` otherwise.
    pub fn start(total_cycles: Option<u64>, period_s: f64) -> Option<Progress> {
        if !std::io::stderr().is_terminal() {
            return None;
        }
        Some(Self::start_on(
            total_cycles,
            period_s,
            Box::new(std::io::stderr()),
        ))
    }

    /// Starts the line on any writer (tests).
    pub fn start_on(
        total_cycles: Option<u64>,
        period_s: f64,
        mut out: Box<dyn Write + Send>,
    ) -> Progress {
        let state = Arc::new(State {
            engine_misses: AtomicU64::new(u64::MAX),
            ..State::default()
        });
        let s = Arc::clone(&state);
        let thread = std::thread::Builder::new()
            .name("sbw-progress".into())
            .spawn(move || {
                crate::rt::demote_to_normal_priority();
                while !s.stop.load(Ordering::Acquire) {
                    std::thread::park_timeout(REFRESH);
                    let line = format_line(&s, total_cycles, period_s);
                    // \r + erase to end of line: rewrite in place.
                    let _ = write!(out, "\r{line}\x1b[K");
                    let _ = out.flush();
                }
                // The final state, and a newline so the shell prompt starts on its own line.
                let line = format_line(&s, total_cycles, period_s);
                let _ = writeln!(out, "\r{line}\x1b[K");
                let _ = out.flush();
            })
            .ok();
        Progress { state, thread }
    }

    /// Takes note of one cycle (atomics only).
    pub fn observe(&self, rec: &CycleRecord) {
        let s = &self.state;
        s.cycle.store(rec.tick.payload.cycle + 1, Ordering::Relaxed);
        let mut worst = 0;
        let mut misses = 0;
        for t in &rec.timing {
            worst = worst.max(t.wake_latency_ns);
            misses += ((t.flags & TimingFlag::DeadlineMiss.code()) != 0) as u64;
        }
        if misses > 0 {
            s.misses.fetch_add(misses, Ordering::Relaxed);
        }
        s.worst_wake_ns.fetch_max(worst, Ordering::Relaxed);
    }

    /// Takes note of the engine's own deadline-miss count (it sees misses the participants'
    /// flags do not, such as a late or missing participant); shown instead of the flag count.
    pub fn set_deadline_misses(&self, total: u64) {
        self.state.engine_misses.store(total, Ordering::Relaxed);
    }

    /// Takes note of a dropped record.
    pub fn note_drop(&self) {
        self.state.dropped.fetch_add(1, Ordering::Relaxed);
    }

    /// Prints the final line and ends the line's thread.
    pub fn finish(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        self.state.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.stop();
    }
}

fn format_line(s: &State, total: Option<u64>, period_s: f64) -> String {
    let cycle = s.cycle.load(Ordering::Relaxed);
    let t = cycle.saturating_sub(1) as f64 * period_s;
    let of = total.map(|n| format!("/{n}")).unwrap_or_default();
    let dropped = s.dropped.load(Ordering::Relaxed);
    let dropped = if dropped > 0 {
        format!("  dropped {dropped}")
    } else {
        String::new()
    };
    let misses = match s.engine_misses.load(Ordering::Relaxed) {
        u64::MAX => s.misses.load(Ordering::Relaxed),
        m => m,
    };
    format!(
        "cycle {cycle}{of}  t {t:.3} s  misses {misses}  worst wake {} us{dropped}",
        s.worst_wake_ns.load(Ordering::Relaxed) / 1000,
    )
}
