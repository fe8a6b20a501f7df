//! The campaign's progress on stderr: runs done, real-time factor, failures, wall time and
//! the estimated time left, for the whole campaign or one shard.
//!
//! On a terminal one line redrawn ten times a second; otherwise (a batch scheduler's log
//! file) one plain line every ten seconds, so a cluster job's log shows where it is.

use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// What the workers count for the progress line.
#[derive(Debug, Default)]
pub struct Counters {
    /// Runs finished by this process.
    pub done: AtomicUsize,
    /// Simulated time finished by this process \[ms\].
    pub sim_ms: AtomicUsize,
    /// Failed variants (those resumed included).
    pub failed: AtomicUsize,
    /// Set when every run is done.
    pub stop: AtomicBool,
}

/// What the line is about.
pub struct Plan<'a> {
    /// Runs this process makes.
    pub total: usize,
    /// Their simulated time \[s\].
    pub total_sim_s: f64,
    /// `campaign NAME` or `campaign NAME shard K/N`.
    pub what: &'a str,
}

/// One status line.
fn line(p: &Plan, c: &Counters, wall_s: f64) -> String {
    let done = c.done.load(Ordering::Relaxed).min(p.total);
    let sim_s = c.sim_ms.load(Ordering::Relaxed) as f64 * 1e-3;
    let rtf = sim_s / wall_s.max(1e-9);
    let eta = if sim_s > 0.0 {
        format!("{:.0} s", (p.total_sim_s - sim_s).max(0.0) / rtf)
    } else {
        "?".into()
    };
    let width = 30;
    let filled = (done * width).checked_div(p.total).unwrap_or(width);
    format!(
        "{} [{}{}] {done}/{} runs  {rtf:.0}x real time  {} failed  {wall_s:.1} s  ETA {eta}",
        p.what,
        "#".repeat(filled),
        ".".repeat(width - filled),
        p.total,
        c.failed.load(Ordering::Relaxed),
    )
}

/// Shows the progress until `c.stop` is set.
pub fn progress_loop(p: &Plan, c: &Counters, t0: Instant) {
    let terminal = std::io::stderr().is_terminal();
    let every = if terminal {
        Duration::from_millis(100)
    } else {
        Duration::from_secs(10)
    };
    let mut last = Instant::now();
    loop {
        let stop = c.stop.load(Ordering::Relaxed);
        if terminal || stop || last.elapsed() >= every {
            let text = line(p, c, t0.elapsed().as_secs_f64());
            let mut err = std::io::stderr().lock();
            let _ = if terminal {
                write!(err, "\r{text} ")
            } else {
                writeln!(err, "{text}")
            };
            if terminal && stop {
                let _ = writeln!(err);
            }
            let _ = err.flush();
            last = Instant::now();
        }
        if stop {
            break;
        }
        // Short sleeps, so the end of the campaign is not held up by the interval.
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_line_has_the_counts_the_rate_and_the_time_left() {
        let c = Counters::default();
        c.done.store(5, Ordering::Relaxed);
        c.sim_ms.store(25_000, Ordering::Relaxed);
        c.failed.store(1, Ordering::Relaxed);
        let p = Plan {
            total: 10,
            total_sim_s: 50.0,
            what: "campaign x shard 2/3",
        };
        let l = line(&p, &c, 0.05);
        assert!(
            l.starts_with("campaign x shard 2/3 [###############"),
            "{l}"
        );
        assert!(l.contains("5/10 runs  500x real time  1 failed"), "{l}");
        assert!(l.ends_with("ETA 0 s"), "{l}");
    }
}
