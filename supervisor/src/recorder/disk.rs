//! What a run records (`--record`), how many bytes that is per cycle, and whether the run
//! directory's file system has room for it before the run starts.

use super::RecorderOptions;
use std::path::{Path, PathBuf};

/// `sbw run --record`: the per-cycle files of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Record {
    /// signals.csv, timing.csv and recording.mcap.
    #[default]
    All,
    /// signals.csv and timing.csv, no MCAP.
    Signals,
    /// No per-cycle file: summary.json, plots and report.html (from the rows kept in memory).
    None,
}

impl Record {
    /// Sets the recorder's formats accordingly.
    pub fn apply(self, o: &mut RecorderOptions) {
        o.csv = self != Record::None;
        o.mcap = self == Record::All;
    }
}

/// Bytes per cycle of each file, measured on the bundled lane change (3 participants,
/// release build): signals.csv 668, timing.csv 64, recording.mcap 1284 uncompressed and 478
/// with LZ4 chunks. The estimate rounds them up and adds timing.csv's share per participant,
/// so a redundant or two-ECU run (more columns) is not underestimated.
const SIGNALS_CSV_B: u64 = 800;
const TIMING_CSV_B_PER_PARTICIPANT: u64 = 30;
const MCAP_B_PER_PARTICIPANT: u64 = 500;
/// LZ4 shrinks the chunks about 2.7 times; the estimate takes 2.
const MCAP_LZ4_DIVISOR: u64 = 2;
/// Left free beside the estimate (the summary, plots, report and the file system's own needs).
const MARGIN_B: u64 = 64 << 20;

/// Estimated size of a run's per-cycle files \[bytes\].
pub fn estimated_bytes(
    cycles: u64,
    participants: usize,
    options: &RecorderOptions,
    mcap_compressed: bool,
) -> u64 {
    let p = participants.max(1) as u64;
    let mut per_cycle = 0;
    if options.csv {
        per_cycle += SIGNALS_CSV_B + TIMING_CSV_B_PER_PARTICIPANT * p;
    }
    if options.mcap {
        let mcap = MCAP_B_PER_PARTICIPANT * p;
        per_cycle += if mcap_compressed {
            mcap / MCAP_LZ4_DIVISOR
        } else {
            mcap
        };
    }
    cycles.saturating_mul(per_cycle)
}

/// Why a run cannot start on this disk.
#[derive(Debug, thiserror::Error)]
pub enum DiskError {
    /// Not enough free space for the estimate.
    #[error(
        "{dir}: {free_mb} MB free, the run needs about {needed_mb} MB ({cycles} cycles); \
         record less (--record signals or --record none), run shorter, or choose another --out"
    )]
    TooSmall {
        /// The directory whose file system was asked.
        dir: PathBuf,
        /// Free space for an unprivileged user \[MB\].
        free_mb: u64,
        /// Estimate plus margin \[MB\].
        needed_mb: u64,
        /// Cycles of the run.
        cycles: u64,
    },
}

/// Free bytes for an unprivileged user on the file system of `dir` (or of its nearest
/// existing ancestor: the run directory is usually made by the run).
pub fn free_bytes(dir: &Path) -> Option<u64> {
    let mut d = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    while !d.exists() {
        d = match d.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        if d == Path::new(".") {
            break;
        }
    }
    let c = std::ffi::CString::new(d.as_os_str().as_encoded_bytes()).ok()?;
    // SAFETY: statvfs fills the zeroed plain-data struct from a NUL-terminated path.
    unsafe {
        let mut s: libc::statvfs = std::mem::zeroed();
        if libc::statvfs(c.as_ptr(), &mut s) != 0 {
            return None;
        }
        Some((s.f_bavail as u64).saturating_mul(s.f_frsize as u64))
    }
}

/// Refuses a run whose per-cycle files would not fit on the file system of `run_dir`
/// (an unknown free space is not a refusal).
pub fn check_space(
    run_dir: &Path,
    cycles: u64,
    participants: usize,
    options: &RecorderOptions,
    mcap_compressed: bool,
) -> Result<(), DiskError> {
    let needed =
        estimated_bytes(cycles, participants, options, mcap_compressed).saturating_add(MARGIN_B);
    match free_bytes(run_dir) {
        Some(free) if free < needed => Err(DiskError::TooSmall {
            dir: run_dir.to_path_buf(),
            free_mb: free >> 20,
            needed_mb: needed.div_ceil(1 << 20),
            cycles,
        }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_follows_what_is_recorded() {
        let mut o = RecorderOptions::default();
        let all = estimated_bytes(1000, 3, &o, false);
        Record::Signals.apply(&mut o);
        let signals = estimated_bytes(1000, 3, &o, false);
        Record::None.apply(&mut o);
        assert_eq!(estimated_bytes(1000, 3, &o, false), 0);
        assert!(signals < all);
        // Measured per cycle on the lane change: 676 + 65 (CSV) and 1284 (MCAP): the
        // estimate must not be below it.
        assert!(signals >= 1000 * (668 + 64));
        assert!(all >= 1000 * (668 + 64 + 1284));
        let mut o = RecorderOptions::default();
        Record::All.apply(&mut o);
        assert!(estimated_bytes(1000, 3, &o, true) >= 1000 * (668 + 64 + 478));
    }

    #[test]
    fn a_run_larger_than_the_disk_is_refused_in_one_sentence() {
        let dir = tempfile::tempdir().unwrap();
        let free = free_bytes(dir.path()).expect("statvfs of a temp dir");
        let o = RecorderOptions::default();
        // More cycles than the free space could hold at one byte each.
        let e = check_space(&dir.path().join("new/run"), free, 3, &o, false).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("MB free") && !text.contains('\n'), "{text}");
        assert!(check_space(dir.path(), 10, 3, &o, false).is_ok());
    }
}
