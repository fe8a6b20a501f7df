//! One member run of a campaign: its scenario text, the run, and its results.csv row.

use super::file::CampaignFile;
use super::matrix::Variant;
use super::CampaignOptions;
use std::path::Path;
use std::sync::Arc;

/// The scenario text of one variant: the base scenario with the variant's fault appended to
/// its `[[faults]]` list (overrides and seed are applied by `Scenario::from_text`).
pub fn variant_scenario_text(base_text: &str, v: &Variant) -> Result<String, String> {
    let root: toml::Table = toml::from_str(base_text).map_err(|e| e.message().to_string())?;
    variant_text(&root, v)
}

/// [`variant_scenario_text`] of an already parsed base.
fn variant_text(base: &toml::Table, v: &Variant) -> Result<String, String> {
    let mut root = base.clone();
    for f in v.fault.iter().chain(&v.extra_faults) {
        let ft = toml::Value::try_from(f).map_err(|e| e.to_string())?;
        match root
            .entry("faults")
            .or_insert_with(|| toml::Value::Array(Vec::new()))
        {
            toml::Value::Array(a) => a.push(ft),
            _ => return Err("base scenario: `faults` is not an array of tables".into()),
        }
    }
    toml::to_string(&root).map_err(|e| e.to_string())
}

/// The base scenario with the top-level keys of `replace` substituted whole.
pub fn replace_tables(base_text: &str, replace: &toml::Table) -> Result<String, String> {
    if replace.is_empty() {
        return Ok(base_text.to_string());
    }
    let mut root: toml::Table = toml::from_str(base_text).map_err(|e| e.message().to_string())?;
    for (k, v) in replace {
        root.insert(k.clone(), v.clone());
    }
    toml::to_string(&root).map_err(|e| e.to_string())
}

/// The base scenario without any faults: the reference run's scenario text.
pub fn reference_scenario_text(base_text: &str) -> Result<String, String> {
    let root: toml::Table = toml::from_str(base_text).map_err(|e| e.message().to_string())?;
    reference_text(&root)
}

/// [`reference_scenario_text`] of an already parsed base.
fn reference_text(base: &toml::Table) -> Result<String, String> {
    let mut root = base.clone();
    root.remove("faults");
    toml::to_string(&root).map_err(|e| e.to_string())
}

/// A prepared member run.
pub(super) struct Member {
    pub(super) variant: Variant,
    pub(super) mode: crate::scenario::Mode,
    /// Simulated duration \[s\] (shard balance, ETA).
    pub(super) duration_s: f64,
}

/// The base scenario every member's scenario is made from. A member's scenario is made again
/// just before it runs and dropped after, so memory stays flat however many variants there are
/// (parsing costs about 2 % of a 5 s variant).
pub(super) struct Base {
    /// The base scenario's tables (after `[replace]`), parsed once.
    root: toml::Table,
    path: std::path::PathBuf,
}

impl Base {
    /// The scenario of variant `v`: the base with its faults, overrides and seed.
    pub(super) fn scenario(&self, v: &Variant) -> Result<crate::scenario::Scenario, Prepared> {
        use crate::scenario::{Overrides, Scenario};
        let text = if v.is_reference() {
            reference_text(&self.root)
        } else {
            variant_text(&self.root, v)
        }
        .map_err(Prepared::Text)?;
        let ov = Overrides {
            set: v.set.clone(),
            duration_s: None,
            seed: v.seed,
        };
        let mut sc = Scenario::from_text(&text, &self.path, &ov)
            .map_err(|e| Prepared::Scenario(format!("variant {}: {e}", v.label)))?;
        // The campaign's own reference runs are the fault-free comparison.
        sc.compare_fault_free = false;
        Ok(sc)
    }
}

/// Result of one member run, before the verdict.
pub(super) struct MemberResult {
    pub(super) signals: Arc<[crate::rows::SignalRow]>,
    pub(super) result: String,
    pub(super) abort_reason: Option<String>,
    /// The engine stopped the run early (not a failed criterion of the scenario).
    pub(super) stopped_early: bool,
    pub(super) report: Option<crate::faults::FaultReport>,
    pub(super) duration_s: f64,
    pub(super) wall_s: f64,
}

/// Every variant as a scenario (the base with its fault appended, its overrides and seed)
/// and the mode it runs in.
pub(super) fn prepare(
    c: &CampaignFile,
    base_path: &Path,
    variants: Vec<Variant>,
) -> Result<(Base, Vec<Member>), Vec<String>> {
    let base_text = std::fs::read_to_string(base_path).map_err(|e| {
        vec![format!(
            "{}: cannot read the base scenario: {e}",
            base_path.display()
        )]
    })?;
    let in_base = |e: String| vec![format!("{}: {e}", base_path.display())];
    let text = replace_tables(&base_text, &c.replace).map_err(in_base)?;
    let base = Base {
        root: toml::from_str(&text)
            .map_err(|e: toml::de::Error| in_base(e.message().to_string()))?,
        path: base_path.to_path_buf(),
    };
    // Parsing a thousand scenarios is a serial start-up cost of the campaign: on every core.
    let jobs = crate::rt::online_cpus().max(1);
    let chunk = variants.len().div_ceil(jobs).max(1);
    let mut prepared: Vec<Result<Member, Prepared>> = Vec::with_capacity(variants.len());
    std::thread::scope(|s| {
        let handles: Vec<_> = variants
            .chunks(chunk)
            .map(|part| {
                let base = &base;
                s.spawn(move || {
                    part.iter()
                        .map(|v| prepare_one(base, v))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            prepared.extend(h.join().expect("a prepare thread does not panic"));
        }
    });
    let mut errs = Vec::new();
    let mut out = Vec::with_capacity(prepared.len());
    for p in prepared {
        match p {
            Ok(m) => out.push(m),
            Err(Prepared::Text(e)) => {
                errs.push(format!("{}: {e}", base_path.display()));
                break;
            }
            // One message per distinct problem is enough (a bad family fails every point).
            Err(Prepared::Scenario(msg)) => {
                if errs.len() < 5 {
                    errs.push(msg);
                }
            }
        }
    }
    if errs.is_empty() {
        Ok((base, out))
    } else {
        Err(errs)
    }
}

/// Why a variant could not be prepared.
pub(super) enum Prepared {
    /// The base scenario's text (the same for every variant: the first message ends it).
    Text(String),
    /// The variant's scenario.
    Scenario(String),
}

/// Checks a variant's scenario and notes its mode and duration (the scenario is dropped).
fn prepare_one(base: &Base, v: &Variant) -> Result<Member, Prepared> {
    use crate::scenario::Mode;
    let sc = base.scenario(v)?;
    // A redundant system's channel crash or freeze is emulated in process.
    let mode = if sc.fault_schedule().needs_processes() && !sc.is_redundant() {
        Mode::Lockstep
    } else {
        Mode::Inprocess
    };
    Ok(Member {
        variant: v.clone(),
        mode,
        duration_s: sc.duration_s,
    })
}

/// Where a member run's directory goes when the campaign keeps it (`--keep-runs`).
pub(super) fn member_run_dir(out: &Path, v: &Variant) -> std::path::PathBuf {
    out.join("runs").join(&v.label)
}

/// Runs one member and measures its faults against `reference`; `kept`: into its run
/// directory under `out_dir`, with the figures and report.html a user opens to see what went
/// wrong (`--keep-runs`).
pub(super) fn run_member(
    m: &Member,
    base: &Base,
    reference: Option<Arc<[crate::rows::SignalRow]>>,
    opts: &CampaignOptions,
    out_dir: &Path,
    kept: bool,
) -> MemberResult {
    use crate::engine::{RunOptions, RunResult};
    use crate::recorder::RecorderOptions;
    use crate::rows::SignalRow;
    let ro = RunOptions {
        mode: Some(m.mode),
        run_dir: kept.then(|| member_run_dir(out_dir, &m.variant)),
        recorder: Some(if kept {
            RecorderOptions::campaign_kept()
        } else {
            RecorderOptions::campaign()
        }),
        participant_exe: opts.participant_exe.clone(),
        // The engine measures each fault against the reference on line; of a run only its
        // signal rows are kept, and only a reference run's (the others' are not needed).
        keep_signals: m.variant.is_reference(),
        reference,
        quiet: true,
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    let scenario = match base.scenario(&m.variant) {
        Ok(sc) => sc,
        // Checked before the campaign started; only a base file changed since could do this.
        Err(Prepared::Text(e) | Prepared::Scenario(e)) => return MemberResult::error(e, t0),
    };
    match crate::engine::run(&scenario, &ro) {
        Ok(mut o) => {
            let signals: Arc<[SignalRow]> = Arc::from(std::mem::take(&mut o.signals));
            let (result, abort_reason) = match (&o.data, o.result) {
                (Some(d), _) => (d.result.name().to_string(), d.abort_reason.clone()),
                (None, RunResult::Ok) => ("ok".to_string(), None),
                (None, r) => (r.name().to_string(), o.abort_reason.clone()),
            };
            // The campaign's faults are the last in the list (after any of the base
            // scenario's); of several, the one detected first, with the worst effect.
            let report = m.variant.fault.as_ref().map(|_| {
                let n = 1 + m.variant.extra_faults.len();
                let mut reports = std::mem::take(&mut o.faults);
                let ours = reports.split_off(reports.len().saturating_sub(n));
                combine_reports(ours)
            });
            MemberResult {
                result,
                abort_reason,
                stopped_early: o.abort.is_some(),
                report,
                duration_s: o.cycles.saturating_sub(1) as f64
                    * scenario.timing.period_us as f64
                    * 1e-6,
                wall_s: t0.elapsed().as_secs_f64(),
                signals,
            }
        }
        Err(e) => MemberResult::error(format!("{e:#}"), t0),
    }
}

impl MemberResult {
    /// A run that could not be made (row `result = error`).
    fn error(reason: String, t0: std::time::Instant) -> MemberResult {
        MemberResult {
            signals: Arc::from(Vec::new()),
            result: "error".into(),
            abort_reason: Some(reason),
            stopped_early: true,
            report: None,
            duration_s: 0.0,
            wall_s: t0.elapsed().as_secs_f64(),
        }
    }
}

/// One report for a variant's faults: the first's identity and detection, the worst peaks.
fn combine_reports(mut reports: Vec<crate::faults::FaultReport>) -> crate::faults::FaultReport {
    let mut first = if reports.is_empty() {
        return Default::default();
    } else {
        reports.remove(0)
    };
    let worst = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(x), Some(y)) if x.is_nan() || y.is_nan() => Some(f64::NAN),
        (Some(x), Some(y)) => Some(x.max(y)),
        (x, None) => x,
        (None, y) => y,
    };
    for r in reports {
        first.peak_lateral_deviation_m =
            worst(first.peak_lateral_deviation_m, r.peak_lateral_deviation_m);
        first.peak_yaw_rate_error_rad_s =
            worst(first.peak_yaw_rate_error_rad_s, r.peak_yaw_rate_error_rad_s);
        first.within_corridor = match (first.within_corridor, r.within_corridor) {
            (Some(a), Some(b)) => Some(a && b),
            (a, b) => a.or(b),
        };
    }
    first
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::FaultSpec;
    use serde::Deserialize;

    #[test]
    fn variant_text_appends_the_fault_to_the_base_list() {
        let base =
            "duration_s = 1\n[[faults]]\nkind = \"sensor-bias\"\ntarget = \"speed\"\nvalue = 1.0\n";
        let v = Variant {
            id: 0,
            variant_id: String::new(),
            label: "x".into(),
            set: vec![],
            seed: None,
            fault: Some(FaultSpec {
                duration_s: Some(0.1),
                ..FaultSpec::new("message-loss", "sensors", 0.5)
            }),
            family: Some(0),
            reference: None,
            detect_within_cycles: None,
            extra_faults: Vec::new(),
            expect: None,
        };
        #[derive(Deserialize)]
        struct S {
            faults: Vec<FaultSpec>,
        }
        let s: S = toml::from_str(&variant_scenario_text(base, &v).unwrap()).unwrap();
        assert_eq!(s.faults.len(), 2);
        assert_eq!(s.faults[1], *v.fault.as_ref().unwrap());
    }
}
