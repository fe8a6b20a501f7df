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

/// Everything `sbw doctor` found.
#[derive(Debug, Clone)]
pub struct Report {
    /// The checks, in print order.
    pub checks: Vec<Check>,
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

fn kernel_version() -> String {
    // SAFETY: utsname is plain data filled by uname.
    unsafe {
        let mut u: libc::utsname = std::mem::zeroed();
        if libc::uname(&mut u) != 0 {
            return String::new();
        }
        let f = |a: &[libc::c_char]| {
            std::ffi::CStr::from_ptr(a.as_ptr())
                .to_string_lossy()
                .into_owned()
        };
        format!("{} {}", f(&u.release), f(&u.version))
    }
}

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
                "timer latency at 1 kHz over {seconds:.0} s: p50 {:.0} us, p99 {:.0} us, p99.9 {:.0} us, max {:.0} us; {} wakes later than one period",
                p.p50, p.p99, p.p999, p.max, self.probe_overruns
            );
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
