//! # report: what a person looks at after a run
//!
//! | file | module |
//! |---|---|
//! | `plots/*.png` | [`plots`]: the figures of one run (drawn at the end of `sbw run` on threads started with the run) |
//! | `plots/` again, `compare-A-vs-B/` | [`plot_command`](mod@plot_command): `sbw plot RUN_DIR...` redraws a run from its files or overlays several, with `metrics.csv`, in a directory of their own |
//! | `compare-A-vs-B/report.html` | `compare_page.rs`: the comparison's page (the runs, their metrics side by side, the overlays) |
//! | `reference_path.csv` | [`plot_command`](mod@plot_command): the driver's desired path, written beside the signals so `sbw plot` can draw it again |
//! | `report.html` | [`html`]: one self-contained page (result, criteria, metrics, timing, faults, every figure, the scenario) |
//! | campaign `summary.png` | [`campaign`]: detection latency and peak deviation of every fault run |
//!
//! This module reads the rows ([`crate::rows`], in memory or from the run's CSV files) and
//! shows what [`crate::analysis`] computed; [`crate::recorder`] calls it when a run
//! finishes. It imports nothing of the recorder.

pub mod campaign;
pub(crate) mod compare_page;
pub mod html;
pub mod labels;
pub mod numbers;
pub mod plot_command;
pub mod plots;

pub use campaign::{draw_campaign_summary, FaultRun};
pub use html::ReportInput;
pub use plot_command::{plot_command, plot_command_to, REFERENCE_PATH_FILE};
pub use plots::draw_run;

#[cfg(test)]
pub(crate) mod tests;
