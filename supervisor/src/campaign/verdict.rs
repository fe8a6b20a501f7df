//! A member's verdict: the outcome it had, and whether that is what its variant expects.

use super::file::{CampaignFile, Expect};
use super::matrix::Variant;
use super::member::MemberResult;

/// What happened in a run, in the words of [`Expect`]: aborted, or inside / outside the
/// corridor of `[pass] max_lateral_deviation_m` around the fault-free run.
/// corridor of `[pass] max_lateral_deviation_m` around the fault-free run.
pub(super) fn outcome(c: &CampaignFile, r: &MemberResult) -> &'static str {
    if r.stopped_early {
        return Expect::Aborted.name();
    }
    let inside = match (
        c.pass.max_lateral_deviation_m,
        r.report
            .as_ref()
            .and_then(|rep| rep.peak_lateral_deviation_m),
    ) {
        (Some(lim), Some(x)) => x <= lim,
        _ => true,
    };
    if inside {
        Expect::Corridor.name()
    } else {
        Expect::OutsideCorridor.name()
    }
}

/// Pass (outcome as the variant expects, or within the `[pass]` criteria) and why not.
pub(super) fn verdict(c: &CampaignFile, v: &Variant, r: &MemberResult) -> (bool, String) {
    if let Some(e) = v.expect {
        if r.result == "error" {
            return (
                false,
                format!("run failed: {}", r.abort_reason.clone().unwrap_or_default()),
            );
        }
        let got = outcome(c, r);
        return if got == e.name() {
            (true, String::new())
        } else {
            let dev = r
                .report
                .as_ref()
                .and_then(|rep| rep.peak_lateral_deviation_m)
                .map_or(String::new(), |d| format!(", peak deviation {d:.3} m"));
            let why = r
                .abort_reason
                .as_ref()
                .map_or(String::new(), |a| format!(" ({a})"));
            (false, format!("expected {}, got {got}{dev}{why}", e.name()))
        };
    }
    let mut why = Vec::new();
    if r.result == "error" {
        why.push(format!(
            "run failed: {}",
            r.abort_reason.clone().unwrap_or_default()
        ));
    } else if c.pass.require_run_ok && r.result != "ok" {
        why.push(format!(
            "run {}: {}",
            r.result,
            r.abort_reason.clone().unwrap_or_default()
        ));
    }
    if let Some(rep) = &r.report {
        if let Some(n) = v.detect_within_cycles {
            match rep.detection_latency_cycles {
                Some(l) if l <= n => {}
                Some(l) => why.push(format!("detected after {l} cycles (limit {n})")),
                None => why.push("not detected".into()),
            }
        }
        if let (Some(lim), Some(x)) = (c.pass.max_lateral_deviation_m, rep.peak_lateral_deviation_m)
        {
            if x.is_nan() || x > lim {
                why.push(format!("lateral deviation {x:.3} m > {lim} m"));
            }
        }
        if let (Some(lim), Some(x)) = (
            c.pass.max_yaw_rate_error_rad_s,
            rep.peak_yaw_rate_error_rad_s,
        ) {
            if x.is_nan() || x > lim {
                why.push(format!("yaw-rate error {x:.4} rad/s > {lim} rad/s"));
            }
        }
    }
    (why.is_empty(), why.join("; "))
}
