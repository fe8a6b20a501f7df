//! Helpers of the reliability and bad-input tests: start `sbw run` as a user would, find its
//! participant processes and their iceoryx2 prefix in /proc, send signals by pid, and check
//! what a run leaves behind (processes, shared-memory files, run-directory files).
//!
//! Every test run has a fresh iceoryx2 prefix (the supervisor picks `sbw<pid>_..._`), which
//! the participants receive as `--prefix`; the helpers read it from their command line, so a
//! test checks exactly its own run's files even with other runs going on in parallel.
#![allow(dead_code)] // each test file uses a different subset

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The `sbw` front door built in this package.
pub const SBW: &str = env!("CARGO_BIN_EXE_sbw-test");

/// The roles, as subcommands and in abort reasons.
pub const ROLES: [&str; 3] = ["plant", "ecu", "driver"];

/// A lane change (the bundled scenario's physics) of `duration_s` in `mode`, written to
/// `dir/<file>`; `extra` is appended verbatim (more sections or keys).
pub fn scenario_file(dir: &Path, file: &str, duration_s: f64, mode: &str, extra: &str) -> PathBuf {
    let text = format!(
        r#"# reliability test: lane change
name = "rel-lane-change"
duration_s = {duration_s}
seed = 11

[timing]
mode = "{mode}"
period_us = 1000

[vehicle]
params = "laden"
speed_kmh = 100.0
mu = 0.9

[ecu]
mode = "sbw-afs"

[driver]
kind = "torque-lane-change"
amplitude_nm = 3.0
period_s = 0.5
start_s = 0.05
{extra}"#
    );
    let p = dir.join(file);
    std::fs::write(&p, text).expect("write scenario");
    p
}

/// Process state letter from /proc/<pid>/stat (None when the process is gone).
pub fn proc_state(pid: i32) -> Option<char> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) S ..." - comm may contain spaces and parentheses: take the last ')'.
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.trim_start().chars().next()
}

/// True while `pid` exists and is not a zombie (an orphan's zombie waits for a reaper that
/// this container's init may never be; it no longer runs and holds no resources).
pub fn is_running(pid: i32) -> bool {
    matches!(proc_state(pid), Some(s) if s != 'Z' && s != 'X')
}

/// Children of `pid` (every thread's list).
pub fn children_of(pid: i32) -> Vec<i32> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(format!("/proc/{pid}/task")) {
        for t in rd.flatten() {
            if let Ok(s) = std::fs::read_to_string(t.path().join("children")) {
                out.extend(s.split_whitespace().filter_map(|x| x.parse::<i32>().ok()));
            }
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

/// Command line of `pid`.
pub fn cmdline(pid: i32) -> Vec<String> {
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .map(|b| {
            b.split(|c| *c == 0)
                .filter(|s| !s.is_empty())
                .map(|s| String::from_utf8_lossy(s).into_owned())
                .collect()
        })
        .unwrap_or_default()
}

/// Sends `sig` to `pid` (a process this test started or found as a child of one).
pub fn signal(pid: i32, sig: i32) {
    // SAFETY: kill() with a pid we own; no memory is involved.
    let r = unsafe { libc::kill(pid, sig) };
    assert_eq!(
        r,
        0,
        "kill({pid}, {sig}): {}",
        std::io::Error::last_os_error()
    );
}

/// The participants of one run: role -> pid, and the iceoryx2 prefix they were given.
#[derive(Debug, Clone)]
pub struct Participants {
    /// Role name -> pid.
    pub pids: BTreeMap<String, i32>,
    /// The run's iceoryx2 prefix.
    pub prefix: String,
}

/// A `sbw run` in progress, its output going to files (a pipe could fill and block it).
pub struct Run {
    pub child: Option<Child>,
    pub pid: i32,
    pub out: PathBuf,
    stdout: PathBuf,
    stderr: PathBuf,
    pub started: Instant,
    /// Every participant pid seen, killed on drop if still running (a failed test must not
    /// leave processes behind).
    seen: Vec<i32>,
}

/// How a run ended.
#[derive(Debug)]
pub struct Finished {
    pub status: ExitStatus,
    pub stdout: String,
    pub stderr: String,
    /// When the exit was observed.
    pub at: Instant,
}

impl Finished {
    /// stdout and stderr, for assertion messages.
    pub fn text(&self) -> String {
        format!(
            "status {:?}\n--- stdout\n{}--- stderr\n{}",
            self.status, self.stdout, self.stderr
        )
    }
}

impl Run {
    /// Starts `sbw run SCENARIO --mode MODE --out OUT -q --no-plots EXTRA...`.
    pub fn start(scenario: &Path, mode: &str, out: &Path, extra: &[&str]) -> Run {
        let dir = out.parent().expect("out has a parent");
        let tag = out.file_name().unwrap().to_string_lossy().into_owned();
        let stdout = dir.join(format!("{tag}.stdout"));
        let stderr = dir.join(format!("{tag}.stderr"));
        let child = Command::new(SBW)
            .arg("run")
            .arg(scenario)
            .args(["--mode", mode, "--out"])
            .arg(out)
            .args(["-q", "--no-plots"])
            .args(extra)
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stdout).unwrap())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .spawn()
            .expect("start sbw-test");
        Run {
            pid: child.id() as i32,
            child: Some(child),
            out: out.to_path_buf(),
            stdout,
            stderr,
            started: Instant::now(),
            seen: Vec::new(),
        }
    }

    /// Waits until the three participants run (and read their prefix), up to `timeout`.
    pub fn participants(&mut self, timeout: Duration) -> Participants {
        let end = Instant::now() + timeout;
        loop {
            let mut pids = BTreeMap::new();
            let mut prefix = None;
            for c in children_of(self.pid) {
                let args = cmdline(c);
                let Some(role) = args.get(1).filter(|r| ROLES.contains(&r.as_str())) else {
                    continue;
                };
                if let Some(i) = args.iter().position(|a| a == "--prefix") {
                    prefix = args.get(i + 1).cloned();
                }
                pids.insert(role.clone(), c);
                if !self.seen.contains(&c) {
                    self.seen.push(c);
                }
            }
            if pids.len() == 3 {
                if let Some(prefix) = prefix {
                    return Participants { pids, prefix };
                }
            }
            if Instant::now() > end {
                panic!(
                    "participants of sbw {} not found within {timeout:?} (found {pids:?}); stderr: {}",
                    self.pid,
                    std::fs::read_to_string(&self.stderr).unwrap_or_default()
                );
            }
            if let Some(st) = self
                .child
                .as_mut()
                .and_then(|c| c.try_wait().ok().flatten())
            {
                panic!(
                    "sbw exited ({st:?}) before its participants were seen; stderr: {}",
                    std::fs::read_to_string(&self.stderr).unwrap_or_default()
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Waits until signals.csv has at least `rows` data rows (the run is well under way);
    /// returns the count seen.
    pub fn wait_rows(&mut self, rows: usize, timeout: Duration) -> usize {
        let end = Instant::now() + timeout;
        loop {
            let n = data_lines(&self.out.join("signals.csv"));
            if n >= rows {
                return n;
            }
            if Instant::now() > end {
                panic!("signals.csv reached only {n} rows within {timeout:?}");
            }
            if let Some(st) = self
                .child
                .as_mut()
                .and_then(|c| c.try_wait().ok().flatten())
            {
                panic!(
                    "sbw exited ({st:?}) after {n} rows, before {rows}; stderr: {}",
                    std::fs::read_to_string(&self.stderr).unwrap_or_default()
                );
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Waits for sbw to exit (polling, so the exit instant is known to a few ms); kills it
    /// and fails after `timeout`.
    pub fn wait(&mut self, timeout: Duration) -> Finished {
        let end = Instant::now() + timeout;
        let child = self.child.as_mut().expect("not waited yet");
        let status = loop {
            if let Some(st) = child.try_wait().expect("try_wait") {
                break st;
            }
            if Instant::now() > end {
                let _ = child.kill();
                let _ = child.wait();
                panic!("sbw did not exit within {timeout:?}");
            }
            std::thread::sleep(Duration::from_millis(1));
        };
        let at = Instant::now();
        self.child = None;
        let read = |p: &Path| {
            let mut s = String::new();
            if let Ok(mut f) = std::fs::File::open(p) {
                let _ = f.read_to_string(&mut s);
            }
            s
        };
        Finished {
            status,
            stdout: read(&self.stdout),
            stderr: read(&self.stderr),
            at,
        }
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
        for p in &self.seen {
            if is_running(*p) && cmdline(*p).first().is_some_and(|a| a.ends_with("sbw-test")) {
                // SAFETY: kill() of a participant this test's run started.
                unsafe { libc::kill(*p, libc::SIGKILL) };
            }
        }
    }
}

/// Waits until none of `pids` runs; returns how long each took from `since` (None = still
/// running at `timeout`).
pub fn wait_gone(pids: &[i32], since: Instant, timeout: Duration) -> Vec<Option<Duration>> {
    let mut out = vec![None; pids.len()];
    let end = Instant::now() + timeout;
    loop {
        for (i, p) in pids.iter().enumerate() {
            if out[i].is_none() && !is_running(*p) {
                out[i] = Some(since.elapsed());
            }
        }
        if out.iter().all(Option::is_some) || Instant::now() > end {
            return out;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Number of complete data lines (header excluded) of a CSV file being written.
pub fn data_lines(path: &Path) -> usize {
    std::fs::read(path)
        .map(|b| b.iter().filter(|c| **c == b'\n').count().saturating_sub(1))
        .unwrap_or(0)
}

/// Every file or directory under /dev/shm and /tmp/iceoryx2 whose name starts with
/// `prefix`, and every iceoryx2 node directory in `node_dirs` that still exists.
pub fn leftovers(prefix: &str, node_dirs: &[PathBuf]) -> Vec<PathBuf> {
    fn walk(dir: &Path, prefix: &str, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().starts_with(prefix) {
                out.push(p.clone());
            }
            if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
                walk(&p, prefix, out);
            }
        }
    }
    let mut out = Vec::new();
    walk(Path::new("/dev/shm"), prefix, &mut out);
    walk(Path::new("/tmp/iceoryx2"), prefix, &mut out);
    out.extend(node_dirs.iter().filter(|d| d.exists()).cloned());
    out
}

/// The iceoryx2 node directories (`/tmp/iceoryx2/nodes/<node id>/`, not prefixed
/// themselves) that hold files of `prefix`: the nodes of a run, to be gone after it.
pub fn node_dirs_of(prefix: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir("/tmp/iceoryx2/nodes") {
        for e in rd.flatten() {
            let p = e.path();
            if !p.is_dir() {
                continue;
            }
            let mine = std::fs::read_dir(&p)
                .map(|r| {
                    r.flatten()
                        .any(|f| f.file_name().to_string_lossy().starts_with(prefix))
                })
                .unwrap_or(false);
            if mine {
                out.push(p);
            }
        }
    }
    out
}

/// Files of `prefix` with their mode bits, for the permission report.
pub fn modes_of(prefix: &str) -> Vec<(PathBuf, u32)> {
    use std::os::unix::fs::MetadataExt;
    let mut out: Vec<(PathBuf, u32)> = leftovers(prefix, &[])
        .into_iter()
        .filter_map(|p| std::fs::symlink_metadata(&p).ok().map(|m| (p, m.mode())))
        .collect();
    for d in node_dirs_of(prefix) {
        if let Ok(m) = std::fs::metadata(&d) {
            out.push((d, m.mode()));
        }
    }
    for d in [
        "/tmp/iceoryx2",
        "/tmp/iceoryx2/nodes",
        "/tmp/iceoryx2/services",
    ] {
        if let Ok(m) = std::fs::metadata(d) {
            out.push((PathBuf::from(d), m.mode()));
        }
    }
    out
}

/// A CSV file checked to be whole: a header, then rows that each have every column and end
/// with a newline. Returns (header, rows).
pub fn whole_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let text = String::from_utf8(bytes).expect("CSV is UTF-8");
    assert!(
        text.is_empty() || text.ends_with('\n'),
        "{} ends mid-row: ...{:?}",
        path.display(),
        &text[text.len().saturating_sub(80)..]
    );
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(
            r.len(),
            header.len(),
            "{} row {i} has {} of {} columns",
            path.display(),
            r.len(),
            header.len()
        );
    }
    (header, rows)
}

/// Messages per topic of an MCAP file, read with the mcap crate (fails on a damaged file);
/// also whether its summary section (written on a clean finish) is there.
pub fn mcap_topics(path: &Path) -> (BTreeMap<String, usize>, bool) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut topics = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("MCAP magic and header") {
        let m = m.unwrap_or_else(|e| panic!("{}: unreadable message: {e}", path.display()));
        *topics.entry(m.channel.topic.clone()).or_insert(0) += 1;
    }
    let summary = mcap::Summary::read(&bytes).ok().flatten().is_some();
    (topics, summary)
}

/// The summary.json of a run directory.
pub fn summary(dir: &Path) -> serde_json::Value {
    let p = dir.join("summary.json");
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The number after the last word "cycle" in an abort reason (the cycle the run ended in:
/// "sent nothing from cycle 305 to cycle 405" ends in 405).
pub fn cycle_in(reason: &str) -> Option<u64> {
    let i = reason.rfind("cycle ")?;
    reason[i + 6..]
        .split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()
}
