//! Running a campaign (or one shard of it) into its directory, resumably.
//!
//! 1. Load the file, multiply the matrix out, prepare every variant's scenario and assign
//!    the shards ([`Loaded`]).
//! 2. Open the directory: a new one gets `campaign.json` (running), `variants.csv` and an
//!    empty journal; `--resume` checks that the directory is this campaign's and shard's and
//!    reads the journal's finished rows.
//! 3. Run what is left: reference runs first (their signals are what the fault variants are
//!    measured against), then the in-process variants on every core, then the lockstep ones
//!    (three processes each) one at a time. Each finished variant's row goes to the journal
//!    at once.
//! 4. Write the table and the report (`report::write_outputs`).

use super::file::{CampaignError, CampaignFile};
use super::matrix::Variant;
use super::member::{member_run_dir, prepare, run_member, Base, Member, MemberResult};
use super::plan::{fingerprint, Manifest, PlanError, PlanRow, MANIFEST};
use super::progress::{progress_loop, Counters, Plan};
use super::results::ResultRow;
use super::resume::{load_reference, store_reference, Journal, JournalError, JOURNAL};
use super::shard::{assign, Shard};
use super::verdict::result_row;
use crate::rows::SignalRow;
use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// How to run a campaign.
#[derive(Debug, Clone, Default)]
pub struct CampaignOptions {
    /// Parallel runs; None = every online CPU.
    pub jobs: Option<usize>,
    /// Output directory; None = `runs/campaign-<name>-<UTC time>/`.
    pub out: Option<PathBuf>,
    /// Executable with the participant subcommands (lockstep members); None = this executable.
    pub participant_exe: Option<PathBuf>,
    /// Which member runs keep a run directory under `<out>/runs/<variant>/`.
    pub keep_runs: KeepRuns,
    /// No progress bar and no summary lines.
    pub quiet: bool,
    /// Run only this slice (None = the whole campaign).
    pub shard: Option<Shard>,
    /// Finish the interrupted campaign in `out`: run only the variants without a row.
    pub resume: bool,
    /// Run only the variant with this stable id (and the reference it is measured against).
    pub only: Option<String>,
}

/// `--keep-runs`: the run directories a campaign keeps (signals.csv, summary.json, ...).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum KeepRuns {
    /// None: only the campaign's table (the default; runs are measured on line).
    #[default]
    None,
    /// Every member run, references included.
    All,
    /// The variants that failed their criteria (a passing run's directory is removed).
    Failed,
}

/// What a finished campaign (or shard) produced.
#[derive(Debug, Clone)]
pub struct CampaignOutcome {
    /// The output directory.
    pub out_dir: PathBuf,
    /// One row per variant of this directory, by `id`.
    pub rows: Vec<ResultRow>,
    /// Wall time of this process \[s\].
    pub wall_s: f64,
    /// Simulated time of the runs this process made \[s\].
    pub simulated_s: f64,
    /// Variants this process ran.
    pub ran: usize,
    /// Rows taken from the journal (`--resume`).
    pub resumed: usize,
    /// Reference runs made only for their signals (another shard owns their rows).
    pub auxiliary: usize,
    /// The slice (1/1 unsharded).
    pub shard: Shard,
}

impl CampaignOutcome {
    /// Variants that failed their criteria.
    pub fn failed(&self) -> usize {
        self.rows.iter().filter(|r| !r.pass).count()
    }
    /// Simulated seconds per wall second of this process.
    pub fn real_time_factor(&self) -> f64 {
        self.simulated_s / self.wall_s.max(1e-9)
    }
}

/// Why a campaign could not run (bad input, or its directory; failed variants are rows).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The campaign file or its matrix.
    #[error("{}", join_errors(.path, .errors))]
    File {
        /// The campaign file.
        path: PathBuf,
        /// Every problem.
        errors: Vec<CampaignError>,
    },
    /// The base scenario, or variants that are not valid scenarios.
    #[error("{}", .0.join("\n"))]
    Variants(Vec<String>),
    /// `--resume` without a directory.
    #[error("--resume needs --out DIR, the directory of the campaign to finish")]
    ResumeWithoutOut,
    /// `--only` with `--shard` or `--resume`.
    #[error("--only runs one variant: it cannot be combined with --shard or --resume")]
    OnlyWithSlice,
    /// `--only` of an id the campaign does not have.
    #[error("the campaign has no variant {0} (`sbw campaign FILE --list` shows the stable ids)")]
    NoSuchVariant(String),
    /// A directory with results, without `--resume`.
    #[error("{0} already holds campaign results; finish it with --resume or choose another --out")]
    Occupied(PathBuf),
    /// `--resume` of a directory of another campaign file or shard.
    #[error("{dir} holds campaign {found}, not {wanted} (another or an edited campaign file, or another --shard)")]
    NotThisCampaign {
        /// The directory.
        dir: PathBuf,
        /// What its campaign.json says (name, shard, fingerprint).
        found: String,
        /// What this command runs.
        wanted: String,
    },
    /// A journal row of a variant this campaign or shard does not have.
    #[error("{dir}/journal.csv has a row of variant {variant_id}, which this campaign and shard do not have")]
    ForeignRow {
        /// The directory.
        dir: PathBuf,
        /// The row's stable id.
        variant_id: String,
    },
    /// The directory's manifest or plan.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// The journal or a stored reference.
    #[error(transparent)]
    Journal(#[from] JournalError),
    /// The directory itself.
    #[error("cannot create {path}: {source}")]
    Dir {
        /// The directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

fn join_errors(path: &Path, errs: &[CampaignError]) -> String {
    errs.iter()
        .map(|e| match e.line {
            Some(n) => format!("{}:{n}: {}: {}", path.display(), e.key, e.reason),
            None => format!("{}: {}: {}", path.display(), e.key, e.reason),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// A campaign file loaded, multiplied out, prepared and sliced.
pub struct Loaded {
    /// The file.
    pub c: CampaignFile,
    /// Every variant's member run, by `id`.
    pub(super) members: Vec<Member>,
    /// The base scenario the members' scenarios are made from.
    pub(super) base: Base,
    /// The plan: every variant with its stable id and shard.
    pub plan: Vec<PlanRow>,
    /// Hash of the campaign file and the base scenario.
    pub fingerprint: String,
    /// The campaign file as given, made absolute (the report's rerun lines).
    pub file: PathBuf,
}

impl Loaded {
    /// The variants.
    pub fn variants(&self) -> impl Iterator<Item = &Variant> {
        self.members.iter().map(|m| &m.variant)
    }
}

/// Loads, expands and prepares a campaign file, and assigns its variants to `shards` slices.
pub fn load_campaign(path: &Path, shards: usize) -> Result<Loaded, RunError> {
    let file_err = |errors| RunError::File {
        path: path.to_path_buf(),
        errors,
    };
    let c = super::file::load(path).map_err(file_err)?;
    let variants = super::matrix::expand(&c).map_err(file_err)?;
    let base_path = path.parent().unwrap_or(Path::new(".")).join(&c.base);
    let file_bytes = std::fs::read(path).unwrap_or_default();
    let base_bytes = std::fs::read(&base_path).unwrap_or_default();
    let (base, members) = prepare(&c, &base_path, variants).map_err(RunError::Variants)?;
    let keyed: Vec<(&str, f64)> = members
        .iter()
        .map(|m| (m.variant.variant_id.as_str(), m.duration_s))
        .collect();
    let shard_of = assign(&keyed, shards);
    let plan = members
        .iter()
        .zip(shard_of)
        .map(|(m, shard)| PlanRow {
            id: m.variant.id,
            variant_id: m.variant.variant_id.clone(),
            variant: m.variant.label.clone(),
            shard,
            duration_s: m.duration_s,
            kinds: m
                .variant
                .faults()
                .map(|f| f.kind.as_str())
                .collect::<Vec<_>>()
                .join(";"),
        })
        .collect();
    Ok(Loaded {
        c,
        members,
        base,
        plan,
        fingerprint: fingerprint(&[&file_bytes, &base_bytes]),
        // Absolute, so a rerun line works from wherever the report is read.
        file: std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf()),
    })
}

/// The manifest of a campaign directory as it starts.
fn start_manifest(l: &Loaded, shard: Shard, jobs: usize) -> Manifest {
    Manifest {
        campaign: l.c.name.clone(),
        description: l.c.description.clone(),
        base: l.c.base.clone(),
        fingerprint: l.fingerprint.clone(),
        state: "running".into(),
        shard: shard.to_string(),
        campaign_variants: l.plan.len(),
        jobs,
        campaign_file: l.file.clone(),
        ..Default::default()
    }
}

/// Opens the campaign directory: a new one, or (`resume`) the interrupted one of this
/// campaign and shard with its finished rows.
fn open_dir(
    dir: &Path,
    l: &Loaded,
    shard: Shard,
    jobs: usize,
    resume: bool,
) -> Result<(Journal, Vec<ResultRow>), RunError> {
    let mine: BTreeSet<&str> = l
        .plan
        .iter()
        .filter(|p| p.shard == shard.index)
        .map(|p| p.variant_id.as_str())
        .collect();
    if resume && dir.join(MANIFEST).exists() {
        let m = Manifest::read(dir)?;
        if m.fingerprint != l.fingerprint || m.shard != shard.to_string() {
            return Err(RunError::NotThisCampaign {
                dir: dir.to_path_buf(),
                found: format!("{} shard {} ({})", m.campaign, m.shard, m.fingerprint),
                wanted: format!("{} shard {shard} ({})", l.c.name, l.fingerprint),
            });
        }
        let (journal, rows) = Journal::resume(dir)?;
        let mut seen = BTreeSet::new();
        let mut kept = Vec::with_capacity(rows.len());
        for r in rows {
            if !mine.contains(r.variant_id.as_str()) {
                return Err(RunError::ForeignRow {
                    dir: dir.to_path_buf(),
                    variant_id: r.variant_id,
                });
            }
            // A row is appended once per finished run; keep the first should one repeat.
            if seen.insert(r.variant_id.clone()) {
                kept.push(r);
            }
        }
        return Ok((journal, kept));
    }
    if dir.join(JOURNAL).exists() || dir.join("results.csv").exists() {
        return Err(RunError::Occupied(dir.to_path_buf()));
    }
    std::fs::create_dir_all(dir).map_err(|source| RunError::Dir {
        path: dir.to_path_buf(),
        source,
    })?;
    start_manifest(l, shard, jobs).write(dir)?;
    super::plan::write_plan(dir, &l.plan)?;
    Ok((Journal::create(dir)?, Vec::new()))
}

/// Shared state of the workers.
struct Shared<'a> {
    c: &'a CampaignFile,
    base: &'a Base,
    dir: &'a Path,
    opts: &'a CampaignOptions,
    /// Variant ids whose rows this process writes.
    owned: &'a BTreeSet<usize>,
    journal: Mutex<Journal>,
    rows: Mutex<Vec<ResultRow>>,
    /// Reference signals by variant `id`.
    references: Mutex<Vec<Option<Arc<[SignalRow]>>>>,
    counters: Counters,
    /// The first output error; workers stop taking runs once there is one.
    error: Mutex<Option<JournalError>>,
    failed_output: AtomicBool,
}

impl Shared<'_> {
    /// Records a finished member: its reference signals (stored before its row, so a row
    /// in the journal means its signals are on disk), then its row.
    fn finish(&self, m: &Member, r: MemberResult) -> Result<(), JournalError> {
        let v = &m.variant;
        if v.is_reference() {
            store_reference(self.dir, &v.variant_id, &r.signals)?;
            self.references.lock().unwrap_or_else(|e| e.into_inner())[v.id] =
                Some(Arc::clone(&r.signals));
        }
        if self.owned.contains(&v.id) {
            let row = result_row(self.c, m, &r);
            if self.opts.keep_runs == KeepRuns::Failed && !row.pass {
                // Its verdict is known only now: the run is made again into its directory
                // (a member run is deterministic, in process or lockstep: the same bits), so
                // that the passing majority draws no figures and writes no files.
                let reference = v.reference.and_then(|id| {
                    self.references.lock().unwrap_or_else(|e| e.into_inner())[id].clone()
                });
                let again = run_member(m, self.base, reference, self.opts, self.dir, true);
                if again.result != r.result {
                    eprintln!(
                        "warning: {}: the kept run ended {} where the campaign's ended {}: {}",
                        member_run_dir(self.dir, v).display(),
                        again.result,
                        r.result,
                        again.abort_reason.as_deref().unwrap_or("")
                    );
                }
            }
            if !row.pass {
                self.counters.failed.fetch_add(1, Ordering::Relaxed);
            }
            self.journal
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .append(&row)?;
            self.rows
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .push(row);
        }
        Ok(())
    }

    /// Runs `members` on `jobs` threads.
    fn run_phase(&self, members: &[&Member], jobs: usize) {
        let next = AtomicUsize::new(0);
        std::thread::scope(|s| {
            for _ in 0..jobs.max(1).min(members.len().max(1)) {
                s.spawn(|| loop {
                    if self.failed_output.load(Ordering::Relaxed) {
                        break;
                    }
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(m) = members.get(i) else { break };
                    let reference = m.variant.reference.and_then(|id| {
                        self.references.lock().unwrap_or_else(|e| e.into_inner())[id].clone()
                    });
                    let keep_all = self.opts.keep_runs == KeepRuns::All;
                    let r = run_member(m, self.base, reference, self.opts, self.dir, keep_all);
                    self.counters
                        .sim_ms
                        .fetch_add((r.duration_s * 1e3) as usize, Ordering::Relaxed);
                    if let Err(e) = self.finish(m, r) {
                        self.failed_output.store(true, Ordering::Relaxed);
                        self.error
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .get_or_insert(e);
                    }
                    self.counters.done.fetch_add(1, Ordering::Relaxed);
                });
            }
        });
    }
}

/// What is left to run in a campaign directory.
struct Work<'a> {
    /// The variants of this shard without a row.
    todo: Vec<&'a Member>,
    /// The reference runs to make first: `todo`'s and the auxiliary ones.
    refs: Vec<&'a Member>,
    /// `todo`'s in-process fault variants.
    inproc: Vec<&'a Member>,
    /// `todo`'s lockstep fault variants.
    lockstep: Vec<&'a Member>,
    /// References run only for their signals (another shard owns their rows).
    auxiliary: Vec<&'a Member>,
    /// Reference signals read back from the directory, by variant `id`.
    references: Vec<Option<Arc<[SignalRow]>>>,
}

/// The variants of the shard (`owned`) that have no row yet (`done`: stable ids), and the
/// references they are measured against: stored ones are read back, the others run (as rows
/// when this shard owns them, else only for their signals).
fn work<'a>(l: &'a Loaded, dir: &Path, owned: &BTreeSet<usize>, done: &BTreeSet<&str>) -> Work<'a> {
    let todo: Vec<&Member> = l
        .members
        .iter()
        .filter(|m| owned.contains(&m.variant.id) && !done.contains(m.variant.variant_id.as_str()))
        .collect();
    let mut references: Vec<Option<Arc<[SignalRow]>>> = vec![None; l.members.len()];
    let mut auxiliary: Vec<&Member> = Vec::new();
    let needed: BTreeSet<usize> = todo.iter().filter_map(|m| m.variant.reference).collect();
    for id in needed {
        let m = &l.members[id];
        if let Some(s) = load_reference(dir, &m.variant.variant_id) {
            references[id] = Some(s);
        } else if !owned.contains(&id) || done.contains(m.variant.variant_id.as_str()) {
            auxiliary.push(m);
        }
    }
    let refs: Vec<&Member> = auxiliary
        .iter()
        .copied()
        .chain(todo.iter().copied().filter(|m| m.variant.is_reference()))
        .collect();
    let (lockstep, inproc): (Vec<&Member>, Vec<&Member>) = todo
        .iter()
        .copied()
        .filter(|m| !m.variant.is_reference())
        .partition(|m| m.mode == crate::scenario::Mode::Lockstep);
    Work {
        todo,
        refs,
        inproc,
        lockstep,
        auxiliary,
        references,
    }
}

/// Runs a campaign file (or its `opts.shard`). Member runs that fail are rows in
/// results.csv, not errors; errors are bad input (file, matrix, base scenario, directory) and
/// output problems.
pub fn run_campaign(path: &Path, opts: &CampaignOptions) -> anyhow::Result<CampaignOutcome> {
    let t0 = std::time::Instant::now();
    let shard = opts.shard.unwrap_or(Shard { index: 1, count: 1 });
    if opts.resume && opts.out.is_none() {
        return Err(RunError::ResumeWithoutOut.into());
    }
    if opts.only.is_some() && (opts.shard.is_some() || opts.resume) {
        return Err(RunError::OnlyWithSlice.into());
    }
    let l = load_campaign(path, shard.count)?;
    let only = match &opts.only {
        Some(id) => Some(
            l.plan
                .iter()
                .find(|p| &p.variant_id == id)
                .map(|p| p.id)
                .ok_or_else(|| RunError::NoSuchVariant(id.clone()))?,
        ),
        None => None,
    };
    let dir = match &opts.out {
        Some(d) => d.clone(),
        None => PathBuf::from("runs").join(format!(
            "campaign-{}-{}",
            l.c.name,
            crate::clock::utc_stamp()
        )),
    };
    let jobs = opts.jobs.unwrap_or_else(crate::rt::online_cpus).max(1);
    let (journal, resumed) = open_dir(&dir, &l, shard, jobs, opts.resume)?;

    let owned: BTreeSet<usize> = l
        .plan
        .iter()
        .filter(|p| only.map_or(p.shard == shard.index, |id| p.id == id))
        .map(|p| p.id)
        .collect();
    let done: BTreeSet<&str> = resumed.iter().map(|r| r.variant_id.as_str()).collect();
    let Work {
        todo,
        refs,
        inproc,
        lockstep,
        auxiliary,
        references,
    } = work(&l, &dir, &owned, &done);

    let shared = Shared {
        c: &l.c,
        base: &l.base,
        dir: &dir,
        opts,
        owned: &owned,
        journal: Mutex::new(journal),
        rows: Mutex::new(Vec::with_capacity(todo.len())),
        references: Mutex::new(references),
        counters: Counters::default(),
        error: Mutex::new(None),
        failed_output: AtomicBool::new(false),
    };
    shared.counters.failed.store(
        resumed.iter().filter(|r| !r.pass).count(),
        Ordering::Relaxed,
    );
    let what = if shard.count > 1 {
        format!("campaign {} shard {shard}", l.c.name)
    } else {
        format!("campaign {}", l.c.name)
    };
    let progress = Plan {
        total: refs.len() + inproc.len() + lockstep.len(),
        total_sim_s: refs
            .iter()
            .chain(&inproc)
            .chain(&lockstep)
            .map(|m| m.duration_s)
            .sum(),
        what: &what,
    };
    std::thread::scope(|s| {
        if !opts.quiet {
            s.spawn(|| progress_loop(&progress, &shared.counters, t0));
        }
        shared.run_phase(&refs, jobs);
        shared.run_phase(&inproc, jobs);
        // Each lockstep run is three processes already.
        shared.run_phase(&lockstep, 1);
        shared.counters.stop.store(true, Ordering::Relaxed);
    });
    if let Some(e) = shared
        .error
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .take()
    {
        return Err(e.into());
    }
    let ran = todo.len();
    let mut rows = shared.rows.into_inner().unwrap_or_else(|e| e.into_inner());
    let simulated_s = rows.iter().map(|r| r.duration_s).sum::<f64>()
        + auxiliary.iter().map(|m| m.duration_s).sum::<f64>();
    let resumed_n = resumed.len();
    rows.extend(resumed);
    rows.sort_by_key(|r| r.id);
    let outcome = CampaignOutcome {
        out_dir: dir,
        rows,
        wall_s: t0.elapsed().as_secs_f64(),
        simulated_s,
        ran,
        resumed: resumed_n,
        auxiliary: auxiliary.len(),
        shard,
    };
    write_complete(&l, jobs, &outcome)?;
    Ok(outcome)
}

/// The finished directory's table, report and manifest (`complete`).
fn write_complete(l: &Loaded, jobs: usize, o: &CampaignOutcome) -> anyhow::Result<()> {
    let mut manifest = start_manifest(l, o.shard, jobs);
    manifest.state = "complete".into();
    manifest.wall_s = o.wall_s;
    manifest.resumed_rows = o.resumed;
    manifest.auxiliary_reference_runs = o.auxiliary;
    manifest.real_time_factor = o.real_time_factor();
    let kinds: HashMap<&str, &str> = l
        .plan
        .iter()
        .map(|p| (p.variant_id.as_str(), p.kinds.as_str()))
        .collect();
    super::report::write_outputs(&o.out_dir, &mut manifest, &o.rows, |id| {
        kinds.get(id).copied().unwrap_or("")
    })
}
