//! # analysis: what a run's rows mean
//!
//! The numbers `summary.json` reports and the verdict they give, computed from the rows of
//! [`crate::rows`] and what the engine knows at the end of a run:
//!
//! | module | what |
//! |---|---|
//! | [`metrics`] | vehicle metrics of a run ([`Metrics`]), in one pass ([`MetricsAcc`], which the writer thread feeds as rows go by) or over stored rows |
//! | [`criteria`] | the scenario's `[criteria]` table ([`Criteria`]) and its verdicts ([`CriterionResult`]) |
//! | [`summary`] | the engine's end-of-run facts ([`SummaryInputs`]: timing, fault reactions, result) and the summary.json assembled from them ([`summarise`]) |
//!
//! This module reads [`crate::rows`] and the engine's reports ([`crate::timing`],
//! [`crate::faults`]); it imports nothing of [`crate::recorder`] (which calls it when a run
//! finishes) or [`crate::report`] (which shows what it computed).

pub mod criteria;
pub mod metrics;
pub mod summary;

pub use criteria::{Criteria, CriteriaError, CriterionResult, EvalContext};
pub use metrics::{path_y_at, sample_path, Metrics, MetricsAcc};
pub use summary::{summarise, RecorderCounts, Summary, SummaryInputs};

#[cfg(test)]
mod tests;
