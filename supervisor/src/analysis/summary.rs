//! `summary.json`: the run's facts, timing, faults, [`Metrics`] and [`Criteria`] verdicts in
//! one object, and the run's final result.
//!
//! `summary.json` has the keys of docs/interface.md plus `criteria` (every stated criterion
//! with `value`, `limit`, `bound`, `passed`, `measured`), `timing_label`, `duration_s`,
//! `recorder` (`recorded_cycles`, `dropped_records`, `in_memory_stride`), `sbw_version` and
//! the engine's `extra` keys. A failed criterion turns `result` into `aborted` and names
//! itself in `abort_reason`.

use super::criteria::{Criteria, CriterionResult, EvalContext};
use super::metrics::Metrics;
use crate::abort::RunResult;
use crate::faults::FaultReport;
use crate::rows::RunMeta;
use crate::timing::TimingReport;
use anyhow::Context;
use serde_json::{json, Map, Value};
use std::path::Path;

/// What only the engine knows at the end of a run.
#[derive(Debug, Clone, Default)]
pub struct SummaryInputs {
    /// `ok` or `aborted` as the engine saw it (a failed criterion turns `ok` into `aborted`).
    pub result: RunResult,
    /// Why the engine aborted.
    pub abort_reason: Option<String>,
    /// Cycles completed.
    pub cycles: u64,
    /// The `timing` object.
    pub timing: TimingReport,
    /// The `faults` array: the fault-reaction analysis of every injected fault.
    pub faults: Vec<FaultReport>,
    /// One line describing the timing set-up (scheduling policy, priority, host), for the
    /// summary (`timing_label`) and the report.
    pub timing_label: Option<String>,
    /// Extra top-level keys for summary.json (never overwriting the contract's keys).
    pub extra: Map<String, Value>,
    /// The driver's desired path as (x, y) points [m] sorted by x, when the driver follows one;
    /// `max_lateral_deviation_m` is measured against it (else against y = 0).
    pub reference_path: Option<Vec<[f64; 2]>>,
    /// The scenario's initial speed [m/s] (for `min_distance_fraction`; None: unknown).
    pub speed_m_s: Option<f64>,
    /// The cycle period [s] (with `cycles`, the simulated time of the run).
    pub period_s: f64,
}

/// What the recorder did, for the `recorder` object.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecorderCounts {
    /// Rows written to the files.
    pub recorded_cycles: u64,
    /// Records dropped because the channel was full.
    pub dropped_records: u64,
    /// 1, or k when only every k-th row was kept in memory.
    pub in_memory_stride: usize,
}

/// The end of a run, judged.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// Every criterion of the scenario with its value and limit.
    pub criteria: Vec<CriterionResult>,
    /// Final result: `ok` or `aborted`.
    pub result: RunResult,
    /// Why the run was aborted (engine reason or failed criteria).
    pub abort_reason: Option<String>,
    /// summary.json.
    pub json: Value,
}

/// Evaluates `criteria` on the run and assembles summary.json.
pub fn summarise(
    meta: &RunMeta,
    inputs: &SummaryInputs,
    metrics: &Metrics,
    criteria: &Criteria,
    counts: RecorderCounts,
) -> Summary {
    let ctx = EvalContext {
        metrics,
        timing: &inputs.timing,
        faults: &inputs.faults,
        dropped_records: counts.dropped_records,
        nominal_distance_m: inputs.speed_m_s.map_or(f64::NAN, |v| {
            v * inputs.cycles.saturating_sub(1) as f64 * inputs.period_s
        }),
    };
    let criteria = criteria.evaluate(&ctx);
    let (result, abort_reason) = final_result(inputs, &criteria);
    let json = build_summary(
        meta,
        inputs,
        metrics,
        &criteria,
        result,
        &abort_reason,
        counts,
    );
    Summary {
        criteria,
        result,
        abort_reason,
        json,
    }
}

/// Writes summary.json as the run directory holds it (pretty-printed, one final newline).
pub fn write(path: &Path, summary: &Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(summary)?;
    std::fs::write(path, text + "\n").with_context(|| format!("cannot write {}", path.display()))
}

/// Combines the engine's result with the criteria: a completed run with a failed criterion
/// has `failed`; a run the engine stopped stays `aborted` (its reason first, then any failed
/// criteria).
fn final_result(
    inputs: &SummaryInputs,
    criteria: &[CriterionResult],
) -> (RunResult, Option<String>) {
    let failed: Vec<String> = criteria
        .iter()
        .filter(|c| !c.passed)
        .map(|c| c.describe())
        .collect();
    let engine_ok = inputs.result == RunResult::Ok;
    if engine_ok && failed.is_empty() {
        return (RunResult::Ok, None);
    }
    let mut reasons = Vec::new();
    if !engine_ok {
        reasons.push(
            inputs
                .abort_reason
                .clone()
                .unwrap_or_else(|| "aborted by the engine".into()),
        );
    }
    reasons.extend(failed);
    let result = if engine_ok {
        RunResult::Failed
    } else {
        RunResult::Aborted
    };
    (result, Some(reasons.join("; ")))
}

fn build_summary(
    meta: &RunMeta,
    inputs: &SummaryInputs,
    metrics: &Metrics,
    criteria: &[CriterionResult],
    result: RunResult,
    abort_reason: &Option<String>,
    counts: RecorderCounts,
) -> Value {
    let RecorderCounts {
        recorded_cycles: recorded,
        dropped_records: dropped,
        in_memory_stride: stride,
    } = counts;
    let mut crit = Map::new();
    for c in criteria {
        crit.insert(
            c.name.clone(),
            serde_json::to_value(c).unwrap_or(Value::Null),
        );
    }
    let mut s = json!({
        "scenario": meta.scenario_name,
        "mode": meta.mode.name(),
        "seed": meta.seed,
        "cycles": inputs.cycles,
        "period_us": meta.period_us,
        "result": result.name(),
        "abort_reason": abort_reason,
        "timing": serde_json::to_value(&inputs.timing).unwrap_or(Value::Null),
        "faults": serde_json::to_value(&inputs.faults).unwrap_or(Value::Null),
        "metrics": metrics.to_json(),
        "criteria": Value::Object(crit),
        "timing_label": inputs.timing_label,
        // Divide (not multiply by 1e-6) so 5001 cycles of 1000 us print as 5.001, not 5.0009999999999994.
        "duration_s": (inputs.cycles as f64 * meta.period_us as f64) / 1e6,
        "recorder": {"recorded_cycles": recorded, "dropped_records": dropped, "in_memory_stride": stride},
        "sbw_version": env!("CARGO_PKG_VERSION"),
        "provenance": serde_json::to_value(crate::provenance::this()).unwrap_or(Value::Null),
    });
    if let Value::Object(map) = &mut s {
        for (k, v) in &inputs.extra {
            map.entry(k.clone()).or_insert_with(|| v.clone());
        }
    }
    s
}
