//! # tests: integration tests that start real processes
//!
//! The tests in `tests/tests/` run the `sbw-test` binary (the `sbw` front door built in this
//! package) as a user would: `run` in every mode, `check`, bad usage. Every run starts the
//! plant, ECU and driver as separate processes exchanging samples over iceoryx2 with a prefix
//! of its own, so the tests run in parallel without collisions.
//!
//! Helpers shared by the test files live here.

pub mod python;

use std::path::Path;

/// One parsed CSV file: header and rows of raw fields.
#[derive(Debug, Clone, PartialEq)]
pub struct Csv {
    /// Column names.
    pub header: Vec<String>,
    /// Rows, each as its fields.
    pub rows: Vec<Vec<String>>,
}

impl Csv {
    /// Reads a comma-separated file without quoting (what the recorder writes).
    pub fn read(path: &Path) -> std::io::Result<Csv> {
        let text = std::fs::read_to_string(path)?;
        let mut lines = text.lines();
        let header = lines
            .next()
            .unwrap_or("")
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .filter(|l| !l.is_empty())
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect();
        Ok(Csv { header, rows })
    }

    /// Index of a column.
    pub fn col(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    /// A field parsed as f64 (empty = NaN).
    pub fn f64(&self, row: usize, col: usize) -> f64 {
        self.rows[row]
            .get(col)
            .and_then(|s| s.parse().ok())
            .unwrap_or(f64::NAN)
    }
}

/// Compares two signal files value by value with `f64::to_bits` over the first `rows` rows
/// (all when None). Returns the first difference as text.
pub fn compare_bits(a: &Csv, b: &Csv, rows: Option<usize>) -> Result<(), String> {
    if a.header != b.header {
        return Err(format!("headers differ: {:?} vs {:?}", a.header, b.header));
    }
    let n = rows.unwrap_or(a.rows.len().max(b.rows.len()));
    if a.rows.len() < n || b.rows.len() < n {
        return Err(format!(
            "row counts {} and {} (need {n})",
            a.rows.len(),
            b.rows.len()
        ));
    }
    for r in 0..n {
        for (c, name) in a.header.iter().enumerate() {
            let (x, y) = (a.f64(r, c), b.f64(r, c));
            let same = x.to_bits() == y.to_bits()
                || (x.is_nan() && y.is_nan() && a.rows[r][c] == b.rows[r][c]);
            if !same {
                return Err(format!(
                    "row {r} column {name}: {} vs {}",
                    a.rows[r][c], b.rows[r][c]
                ));
            }
        }
    }
    Ok(())
}

/// The bundled lane change's physics (laden car, 100 km/h, SBW with AFS, a torque lane change)
/// as a scenario file `dir/scenario.toml` of `duration_s`, with `timing` lines added to its
/// `[timing]` table (period 1 ms). The realtime timing tests share it.
pub fn lane_change_scenario(
    dir: &Path,
    name: &str,
    duration_s: f64,
    seed: u64,
    timing: &str,
) -> std::path::PathBuf {
    let text = format!(
        r#"name = "{name}"
duration_s = {duration_s}
seed = {seed}

[timing]
period_us = 1000
{timing}

[vehicle]
params = "laden"
speed_kmh = 100.0

[ecu]
mode = "sbw-afs"

[driver]
kind = "torque-lane-change"
amplitude_nm = 3.0
period_s = 0.5
start_s = 0.05
"#
    );
    let p = dir.join("scenario.toml");
    std::fs::write(&p, text).expect("write the scenario");
    p
}

/// Runs `sbw run SCENARIO [--mode MODE] -q --no-plots --out OUT` with the binary `sbw` and
/// returns summary.json and the one-line result; panics unless the run completed (exit 0, or 1
/// for a failed criterion) and wrote its summary.
pub fn run_summary(
    sbw: &str,
    scenario: &Path,
    mode: Option<&str>,
    out: &Path,
) -> (serde_json::Value, String) {
    let mut c = std::process::Command::new(sbw);
    c.args(["run", &scenario.to_string_lossy(), "-q", "--no-plots"]);
    if let Some(m) = mode {
        c.args(["--mode", m]);
    }
    let o = c.arg("--out").arg(out).output().expect("start sbw");
    assert!(
        o.status.code().is_some_and(|c| c <= 1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let line = String::from_utf8_lossy(&o.stdout)
        .lines()
        .next()
        .unwrap_or_default()
        .to_string();
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    (
        serde_json::from_str(&text).expect("summary.json parses"),
        line,
    )
}
