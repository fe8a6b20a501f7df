//! A member's verdict: the outcome it had, and whether that is what its variant expects.

use super::file::{CampaignFile, Expect};
use super::matrix::Variant;
use super::member::{Member, MemberResult};
use super::results::ResultRow;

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

/// The results.csv row of a finished member, with its verdict.
/// The provenance columns of this process's rows.
fn provenance_row() -> ResultRow {
    let p = crate::provenance::this();
    ResultRow {
        sbw_version: p.sbw_version.clone(),
        git_commit: p.git_commit.clone().unwrap_or_default(),
        git_dirty: p.git_dirty,
        kernel: p.kernel.clone(),
        cpu_model: p.cpu_model.clone(),
        ..Default::default()
    }
}

pub(super) fn result_row(c: &CampaignFile, m: &Member, r: &MemberResult) -> ResultRow {
    let (pass, fail_reason) = verdict(c, &m.variant, r);
    let v = &m.variant;
    let f = v.fault.as_ref();
    let rep = r.report.clone().unwrap_or_default();
    let params = f
        .map(|f| {
            let t = toml::Value::try_from(f).ok();
            let mut parts = Vec::new();
            if let Some(toml::Value::Table(t)) = t {
                for (k, val) in t {
                    if !matches!(
                        k.as_str(),
                        "kind" | "target" | "start_s" | "duration_s" | "probability_per"
                    ) {
                        parts.push(format!("{k}={val}"));
                    }
                }
            }
            parts.join(";")
        })
        .unwrap_or_default();
    let mut row = ResultRow {
        id: v.id,
        variant_id: v.variant_id.clone(),
        variant: v.label.clone(),
        kind: f.map_or("none".into(), |f| f.kind.clone()),
        target: f.map_or(String::new(), |f| f.target.clone()),
        start_s: f.map(|f| f.start_s),
        fault_duration_s: f.and_then(|f| f.duration_s),
        params,
        set: v.set.join(";"),
        seed: v.seed,
        mode: m.mode.name().into(),
        result: r.result.clone(),
        pass,
        fail_reason,
        detected_s: rep.detected_s,
        detection_latency_cycles: rep.detection_latency_cycles,
        reaction: if f.is_some() {
            rep.reaction
        } else {
            String::new()
        },
        time_to_safe_s: rep.time_to_safe_s,
        recovery_s: rep.recovery_s,
        peak_yaw_rate_error_rad_s: rep.peak_yaw_rate_error_rad_s,
        peak_lateral_deviation_m: rep.peak_lateral_deviation_m,
        peak_steer_wheel_angle_error_rad: rep.peak_steer_wheel_angle_error_rad,
        peak_road_wheel_angle_error_rad: rep.peak_road_wheel_angle_error_rad,
        duration_s: r.duration_s,
        wall_s: r.wall_s,
        switch_over_cycles: rep.switch_over_cycles,
        expected: v.expect.map_or(String::new(), |e| e.name().to_string()),
        outcome: String::new(),
        ..provenance_row()
    };
    if !v.is_reference() {
        row.outcome = outcome(c, r).to_string();
    }
    row
}
