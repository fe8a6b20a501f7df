//! What makes a campaign resumable: the journal and the stored reference signals.
//!
//! `journal.csv` gets one results.csv row per variant the moment it finishes, in one `write`
//! to a file opened for appending, so a SIGKILL leaves whole rows and at most one torn last
//! line. `--resume` reads the rows back, cuts off a torn or unreadable tail, and runs only the
//! variants without a row; the rows read back are the bits that were written (CSV floats are
//! the shortest text that parses back to the same number), so the final table is the same as
//! an uninterrupted run's. A reference run's signals (what its fault variants are measured
//! against) are stored beside the journal before its row is, so a resumed campaign never
//! simulates a finished reference again.

use super::results::ResultRow;
use crate::rows::SignalRow;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The journal's file name in the campaign directory.
pub const JOURNAL: &str = "journal.csv";
/// Folder of the stored reference signals.
pub const REFERENCES: &str = "references";

/// How often the journal is flushed to the disk (a reboot may lose the rows of this last
/// interval, which a resume then runs again; a SIGKILL loses nothing: the kernel has them).
/// Not more often: a flush blocks the worker holding the journal for milliseconds.
const SYNC_INTERVAL: Duration = Duration::from_secs(10);

/// A journal problem.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// The file cannot be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The journal or a reference file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The journal's header is not this version's results.csv header.
    #[error(
        "{0}: its columns are not this sbw's results.csv columns (written by another version?)"
    )]
    Columns(PathBuf),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> JournalError + '_ {
    move |source| JournalError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The journal of a campaign directory, open for appending.
pub struct Journal {
    path: PathBuf,
    file: File,
    last_sync: Instant,
}

impl Journal {
    /// A new journal (header only). The caller has checked that the directory holds none.
    pub fn create(dir: &Path) -> Result<Journal, JournalError> {
        let path = dir.join(JOURNAL);
        let mut file = File::create(&path).map_err(io(&path))?;
        file.write_all(ResultRow::csv_header().as_bytes())
            .map_err(io(&path))?;
        Ok(Journal {
            path,
            file,
            last_sync: Instant::now(),
        })
    }

    /// Opens an existing journal: its complete rows (in the order written), and the journal
    /// with any torn tail cut off, ready for more rows.
    pub fn resume(dir: &Path) -> Result<(Journal, Vec<ResultRow>), JournalError> {
        let path = dir.join(JOURNAL);
        let bytes = std::fs::read(&path).map_err(io(&path))?;
        let header = ResultRow::csv_header();
        let (rows, good_len) = if bytes.len() < header.len() {
            // Killed before the header was complete: nothing was finished.
            (Vec::new(), 0)
        } else if !bytes.starts_with(header.as_bytes()) {
            return Err(JournalError::Columns(path));
        } else {
            read_rows(&bytes)
        };
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .map_err(io(&path))?;
        file.set_len(good_len as u64).map_err(io(&path))?;
        if good_len == 0 {
            file.write_all(header.as_bytes()).map_err(io(&path))?;
        }
        drop(file);
        let file = OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(io(&path))?;
        Ok((
            Journal {
                path,
                file,
                last_sync: Instant::now(),
            },
            rows,
        ))
    }

    /// Appends one finished variant's row (one `write`, so a kill cannot interleave rows).
    pub fn append(&mut self, row: &ResultRow) -> Result<(), JournalError> {
        let line = row.csv_line();
        self.file.write_all(&line).map_err(io(&self.path))?;
        if self.last_sync.elapsed() >= SYNC_INTERVAL {
            self.file.sync_data().map_err(io(&self.path))?;
            self.last_sync = Instant::now();
        }
        Ok(())
    }
}

/// The rows of a journal's bytes that parse, and the length of the bytes they span (the rest
/// is a torn or unreadable tail).
fn read_rows(bytes: &[u8]) -> (Vec<ResultRow>, usize) {
    // Only bytes up to the last newline can hold whole rows.
    let complete = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(&bytes[..complete]);
    let Ok(headers) = rdr.headers().cloned() else {
        return (Vec::new(), 0);
    };
    let mut good = rdr.position().byte() as usize;
    let mut rows = Vec::new();
    let mut rec = csv::StringRecord::new();
    while let Ok(true) = rdr.read_record(&mut rec) {
        match rec.deserialize::<ResultRow>(Some(&headers)) {
            Ok(r) => {
                rows.push(r);
                good = rdr.position().byte() as usize;
            }
            Err(_) => break,
        }
    }
    (rows, good)
}

fn reference_path(dir: &Path, variant_id: &str) -> PathBuf {
    dir.join(REFERENCES).join(format!("{variant_id}.f64"))
}

/// Stores a reference run's signal rows (raw little-endian f64, column order of
/// [`SignalRow`]), through a temporary file and a rename, so the file is whole or absent.
pub fn store_reference(
    dir: &Path,
    variant_id: &str,
    rows: &[SignalRow],
) -> Result<(), JournalError> {
    let path = reference_path(dir, variant_id);
    let folder = dir.join(REFERENCES);
    std::fs::create_dir_all(&folder).map_err(io(&folder))?;
    let mut buf = Vec::with_capacity(rows.len() * SignalRow::N * 8);
    for r in rows {
        for v in r.to_array() {
            buf.extend_from_slice(&v.to_le_bytes());
        }
    }
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, &buf).map_err(io(&tmp))?;
    std::fs::rename(&tmp, &path).map_err(io(&path))
}

/// A stored reference run's signal rows, if there are.
pub fn load_reference(dir: &Path, variant_id: &str) -> Option<Arc<[SignalRow]>> {
    let bytes = std::fs::read(reference_path(dir, variant_id)).ok()?;
    let row_bytes = SignalRow::N * 8;
    if bytes.is_empty() || bytes.len() % row_bytes != 0 {
        return None;
    }
    let rows: Option<Vec<SignalRow>> = bytes
        .chunks_exact(row_bytes)
        .map(|c| {
            let v: Vec<f64> = c
                .chunks_exact(8)
                .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
                .collect();
            SignalRow::from_slice(&v)
        })
        .collect();
    rows.map(Arc::from)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(i: usize) -> ResultRow {
        ResultRow {
            id: i,
            variant: format!("v{i}"),
            variant_id: format!("{i:012x}"),
            kind: "sensor-bias".into(),
            fail_reason: "a, \"quoted\"\nreason".into(),
            peak_lateral_deviation_m: Some(0.1 + i as f64 / 3.0),
            duration_s: 5.0,
            ..Default::default()
        }
    }

    #[test]
    fn a_torn_last_row_is_cut_off_and_the_rest_read_back_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let mut j = Journal::create(dir.path()).unwrap();
        for i in 0..3 {
            j.append(&row(i)).unwrap();
        }
        drop(j);
        // a kill in the middle of the fourth row's write
        let line = row(3).csv_line();
        let mut f = OpenOptions::new()
            .append(true)
            .open(dir.path().join(JOURNAL))
            .unwrap();
        f.write_all(&line[..line.len() / 2]).unwrap();
        drop(f);
        let (mut j, rows) = Journal::resume(dir.path()).unwrap();
        assert_eq!(rows, (0..3).map(row).collect::<Vec<_>>());
        j.append(&row(3)).unwrap();
        drop(j);
        let (_, rows) = Journal::resume(dir.path()).unwrap();
        assert_eq!(rows, (0..4).map(row).collect::<Vec<_>>());
    }

    #[test]
    fn reference_signals_are_stored_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let rows: Vec<SignalRow> = (0..4)
            .map(|i| SignalRow {
                t: i as f64 * 1e-3,
                y: 1.0 / (i as f64 + 3.0),
                ..Default::default()
            })
            .collect();
        store_reference(dir.path(), "abc", &rows).unwrap();
        assert_eq!(&*load_reference(dir.path(), "abc").unwrap(), &rows[..]);
        assert!(load_reference(dir.path(), "nope").is_none());
    }
}
