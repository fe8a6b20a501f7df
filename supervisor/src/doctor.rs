//! `sbw doctor`: can this machine's timing numbers be trusted?
//!
//! Checks what limits real-time behaviour (SCHED_FIFO and mlockall permission, a PREEMPT_RT
//! kernel, the CPU frequency governor, isolated CPUs, timer slack, RT throttling, running in
//! a virtual machine), then probes the timer latency at 1 kHz for a few seconds like
//! cyclictest. The verdict is `valid` (numbers mean what they say) or `indicative` (useful for
//! comparisons within one run, not as absolute figures). Every realtime run's summary carries
//! the same label, computed by [`run_label`] from the same checks without the probe.

use crate::rt::{RtRequest, RtStatus};
use crate::timing::{LatencyHistogram, Percentiles};
use std::fmt::Write as _;

/// One finding.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    /// What was checked.
    pub name: &'static str,
    /// True if it does not limit timing.
    pub ok: bool,
    /// What was found.
    pub detail: String,
}

/// What a short realtime lane change measured on this machine: the host before and during
/// the run, and each participant's timer wake latency against the probe of its CPU.
#[derive(Debug, Clone)]
pub struct SelfRun {
    /// The summary's `timing` object.
    pub timing: crate::timing::TimingReport,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles in which at least one participant missed its deadline.
    pub late_cycles: u64,
}

/// Everything `sbw doctor` found.
#[derive(Debug, Clone)]
pub struct Report {
    /// The checks, in print order.
    pub checks: Vec<Check>,
    /// The self-run, when asked for and it could run.
    pub self_run: Option<Result<SelfRun, String>>,
    /// Timer latency at 1 kHz, when probed.
    pub probe: Option<Percentiles>,
    /// Wakes later than one period, when probed.
    pub probe_overruns: u64,
    /// `valid` or `indicative`.
    pub verdict: &'static str,
}

fn read(path: &str) -> Option<String> {
    std::fs::read_to_string(path)
        .ok()
        .map(|s| s.trim().to_string())
}

use crate::provenance::kernel_version;

/// True on a PREEMPT_RT kernel.
pub fn preempt_rt() -> bool {
    read("/sys/kernel/realtime").is_some_and(|s| s == "1")
        || kernel_version().contains("PREEMPT_RT")
}

/// True when running under a hypervisor (the `hypervisor` CPU flag).
pub fn virtualised() -> bool {
    read("/proc/cpuinfo").is_some_and(|s| {
        s.lines()
            .any(|l| l.starts_with("flags") && l.split_whitespace().any(|w| w == "hypervisor"))
    })
}

/// Probes SCHED_FIFO on a scratch thread (so the caller's scheduling is untouched).
pub fn fifo_permitted(priority: u8) -> Result<(), String> {
    std::thread::spawn(move || crate::rt::set_fifo(priority))
        .join()
        .unwrap_or_else(|_| Err("probe thread failed".into()))
}

/// Tries mlockall and undoes it.
pub fn mlock_permitted() -> Result<(), String> {
    // SAFETY: mlockall/munlockall have no memory-safety preconditions.
    unsafe {
        if libc::mlockall(libc::MCL_CURRENT) == 0 {
            libc::munlockall();
            Ok(())
        } else {
            Err(std::io::Error::last_os_error().to_string())
        }
    }
}

/// The static checks (no probing).
pub fn checks(priority: u8) -> Vec<Check> {
    let mut v = Vec::new();
    let fifo = fifo_permitted(priority);
    v.push(Check {
        name: "SCHED_FIFO",
        ok: fifo.is_ok(),
        detail: match fifo {
            Ok(()) => format!("priority {priority} permitted"),
            Err(e) => format!("refused: {e} (run as root or grant CAP_SYS_NICE / an rtprio limit)"),
        },
    });
    let ml = mlock_permitted();
    v.push(Check {
        name: "mlockall",
        ok: ml.is_ok(),
        detail: match ml {
            Ok(()) => "permitted".into(),
            Err(e) => format!("refused: {e} (raise the memlock limit)"),
        },
    });
    let rt = preempt_rt();
    v.push(Check {
        name: "PREEMPT_RT kernel",
        ok: rt,
        detail: if rt {
            kernel_version()
        } else {
            format!("no: {}", kernel_version())
        },
    });
    let vm = virtualised();
    v.push(Check {
        name: "bare metal",
        ok: !vm,
        detail: if vm {
            "virtual machine: the hypervisor can stall the guest for milliseconds".into()
        } else {
            "yes".into()
        },
    });
    let mut governors: Vec<String> = Vec::new();
    for cpu in 0..crate::rt::online_cpus() {
        if let Some(g) = read(&format!(
            "/sys/devices/system/cpu/cpu{cpu}/cpufreq/scaling_governor"
        )) {
            if !governors.contains(&g) {
                governors.push(g);
            }
        }
    }
    v.push(Check {
        name: "CPU governor",
        ok: governors.is_empty() || governors.iter().all(|g| g == "performance"),
        detail: if governors.is_empty() {
            "not exposed (no cpufreq; fixed by the host)".into()
        } else {
            format!(
                "{} (performance avoids frequency-change stalls)",
                governors.join(", ")
            )
        },
    });
    let isolated = read("/sys/devices/system/cpu/isolated").unwrap_or_default();
    v.push(Check {
        name: "isolated CPUs",
        ok: !isolated.is_empty(),
        detail: if isolated.is_empty() {
            "none (isolcpus= keeps other work off the real-time cores)".into()
        } else {
            format!("{isolated} (pin with [timing] cpus)")
        },
    });
    let slack = crate::rt::timer_slack_ns();
    v.push(Check {
        name: "timer slack",
        ok: true,
        detail: format!(
            "{slack} ns for SCHED_OTHER threads (the runtime sets 1 ns; SCHED_FIFO has none)"
        ),
    });
    let rt_runtime = read("/proc/sys/kernel/sched_rt_runtime_us").unwrap_or_default();
    v.push(Check {
        name: "RT throttling",
        ok: true,
        detail: match rt_runtime.as_str() {
            "-1" => "off".into(),
            "" => "unknown".into(),
            us => format!("real-time tasks may use {us} us of each second (a safety net against runaway spinners)"),
        },
    });
    v
}

fn verdict_of(checks: &[Check], probe: Option<&Percentiles>) -> (&'static str, Vec<String>) {
    let mut why = Vec::new();
    for c in checks {
        let decisive = matches!(
            c.name,
            "SCHED_FIFO" | "mlockall" | "PREEMPT_RT kernel" | "bare metal"
        );
        if decisive && !c.ok {
            why.push(match c.name {
                "PREEMPT_RT kernel" => "not PREEMPT_RT".to_string(),
                "bare metal" => "virtual machine".to_string(),
                n => format!("no {n}"),
            });
        }
    }
    if let Some(p) = probe {
        if p.p999 > 200.0 {
            why.push(format!("timer latency p99.9 {:.0} us", p.p999));
        }
    }
    (
        if why.is_empty() {
            "valid"
        } else {
            "indicative"
        },
        why,
    )
}

/// The label of a realtime run: verdict, the scheduling obtained and what limits the host.
pub fn run_label(st: &RtStatus) -> String {
    let mut c = vec![
        Check {
            name: "SCHED_FIFO",
            ok: st.fifo_priority.is_some(),
            detail: String::new(),
        },
        Check {
            name: "mlockall",
            ok: st.memory_locked,
            detail: String::new(),
        },
    ];
    c.push(Check {
        name: "PREEMPT_RT kernel",
        ok: preempt_rt(),
        detail: String::new(),
    });
    c.push(Check {
        name: "bare metal",
        ok: !virtualised(),
        detail: String::new(),
    });
    let (verdict, why) = verdict_of(&c, None);
    if why.is_empty() {
        format!("{verdict} ({})", st.label())
    } else {
        format!("{verdict} ({}; {})", st.label(), why.join(", "))
    }
}

/// Probes timer latency: `seconds` of absolute sleeps at `period_ns` with `req`.
pub fn probe(seconds: f64, period_ns: u64, req: RtRequest) -> (LatencyHistogram, u64, RtStatus) {
    std::thread::spawn(move || {
        crate::rt::minimise_timer_slack();
        let st = crate::rt::apply(&req);
        let mut h = LatencyHistogram::new();
        let n = (seconds * 1e9 / period_ns as f64) as u64;
        let t = crate::clock::Ticker::starting_in(period_ns, period_ns);
        let mut over = 0;
        let mut k = 0;
        for _ in 0..n {
            let w = t.wait(k);
            h.record_ns(w.latency_ns);
            if w.latency_ns > period_ns {
                over += 1;
            }
            k = t.cycle_at(crate::clock::now_ns()) + 1;
        }
        // SAFETY: undo the probe's mlockall; no preconditions.
        unsafe { libc::munlockall() };
        (h, over, st)
    })
    .join()
    .unwrap_or_else(|_| (LatencyHistogram::new(), 0, RtStatus::default()))
}

/// Runs every check and, unless `seconds` is 0, the probe.
pub fn diagnose(seconds: f64, priority: u8) -> Report {
    let checks = checks(priority);
    let fifo_ok = checks.iter().any(|c| c.name == "SCHED_FIFO" && c.ok);
    let (probe, over) = if seconds > 0.0 {
        let req = RtRequest {
            fifo_priority: fifo_ok.then_some(priority),
            lock_memory: true,
            cpu: None,
        };
        let (h, over, _) = probe(seconds, 1_000_000, req);
        (Some(h.percentiles()), over)
    } else {
        (None, 0)
    };
    let (verdict, _) = verdict_of(&checks, probe.as_ref());
    Report {
        checks,
        self_run: None,
        probe,
        probe_overruns: over,
        verdict,
    }
}

impl Report {
    /// The printed report.
    pub fn render(&self, seconds: f64) -> String {
        let mut s = String::new();
        for c in &self.checks {
            let _ = writeln!(
                s,
                "{:<4} {:<18} {}",
                if c.ok { "ok" } else { "--" },
                c.name,
                c.detail
            );
        }
        if let Some(p) = &self.probe {
            let _ = writeln!(
                s,
                "timer latency at 1 kHz over {seconds} s: p50 {:.0} us, p99 {:.0} us, p99.9 {:.0} us, max {:.0} us; {} wakes later than one period",
                p.p50, p.p99, p.p999, p.max, self.probe_overruns
            );
        }
        match &self.self_run {
            Some(Ok(r)) => render_self_run(&mut s, r),
            Some(Err(e)) => {
                let _ = writeln!(s, "self-run: could not run ({e})");
            }
            None => {}
        }
        let (_, why) = verdict_of(&self.checks, self.probe.as_ref());
        if why.is_empty() {
            let _ = writeln!(
                s,
                "verdict: valid: timing figures of realtime runs can be taken as absolute numbers"
            );
        } else {
            let _ = writeln!(
                s,
                "verdict: indicative ({}): compare runs side by side and read each run's host_baseline, do not quote absolute figures",
                why.join(", ")
            );
        }
        s
    }
}

/// `p50 / p99` of a measure, or `-`.
fn pct(p: Option<&Percentiles>) -> String {
    p.map_or("-".into(), |p| {
        format!("p50 {:.0} us, p99 {:.0} us", p.p50, p.p99)
    })
}

fn render_self_run(s: &mut String, r: &SelfRun) {
    let t = &r.timing;
    let _ = writeln!(
        s,
        "self-run: realtime lane change, {} cycles, {} late (with a deadline miss)",
        r.cycles, r.late_cycles
    );
    for (label, b) in [
        ("host before the run", &t.host_baseline_pre),
        ("host during the run", &t.host_baseline),
    ] {
        if let Some(b) = b {
            let per_cpu: Vec<String> = b
                .cpus
                .iter()
                .map(|(c, f)| format!("{c} p99 {:.0} us", f.wake_latency_us.map_or(0.0, |p| p.p99)))
                .collect();
            let _ = writeln!(
                s,
                "  {label:<20} {}; {} of {} wake-ups later than 80 % of the period ({})",
                pct(b.merged.wake_latency_us.as_ref()),
                b.merged.late_wakeups,
                b.merged.samples,
                per_cpu.join(", ")
            );
        }
    }
    if let (Some(pre), Some(during)) = (&t.host_baseline_pre, &t.host_baseline) {
        if let (Some(a), Some(b)) = (pre.merged.wake_latency_us, during.merged.wake_latency_us) {
            if a.p99 > 0.0 {
                let _ = writeln!(
                    s,
                    "  the run raised the host's p99 timer latency {:.2}x",
                    b.p99 / a.p99
                );
            }
        }
    }
    for (name, p) in &t.participants {
        let ratio = p.vs_host.as_ref().map_or(String::new(), |r| {
            format!(" = {:.2}x / {:.2}x the {} probe", r.p50, r.p99, r.probe)
        });
        let _ = writeln!(
            s,
            "  {name:<20} timer wake {}{ratio}; start latency {}",
            pct(p.wake_latency_us.as_ref()),
            pct(p.start_latency_us.as_ref())
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verdict_is_valid_only_without_decisive_limits() {
        let ok = |name| Check {
            name,
            ok: true,
            detail: String::new(),
        };
        let mut c = vec![
            ok("SCHED_FIFO"),
            ok("mlockall"),
            ok("PREEMPT_RT kernel"),
            ok("bare metal"),
            ok("isolated CPUs"),
        ];
        assert_eq!(verdict_of(&c, None).0, "valid");
        c[4].ok = false; // advisory only
        assert_eq!(verdict_of(&c, None).0, "valid");
        c[2].ok = false;
        let (v, why) = verdict_of(&c, None);
        assert_eq!((v, why), ("indicative", vec!["not PREEMPT_RT".to_string()]));
        let slow = Percentiles {
            p999: 900.0,
            ..Default::default()
        };
        c[2].ok = true;
        assert_eq!(verdict_of(&c, Some(&slow)).0, "indicative");
    }
}
