//! Where an in-process run's time goes: the simulation loop alone (target >= 1000x real
//! time), the recorder alone on the cycles of a real run (CSV only, CSV + MCAP, everything),
//! the figures of a 60 s run alone as `sbw plot` draws them (on threads started for the
//! purpose; at the end of `sbw run` they are drawn after the loop, on its critical path), and
//! a whole 60 s lane change with its run directory (target >= 200x, issue 2).
//!
//! `cargo bench -p supervisor --bench inprocess`. Times are per iteration; the lines printed
//! at the end convert medians of a few plain runs to "x real time".

use criterion::{criterion_group, criterion_main, Criterion};
use std::path::Path;
use std::time::Instant;
use supervisor::analysis::SummaryInputs;
use supervisor::engine::{self, RunOptions};
use supervisor::record::CycleRecord;
use supervisor::recorder::{Recorder, RecorderOptions};
use supervisor::report::plots;
use supervisor::rows::{RunMeta, SignalLayout, SignalRow, TimingLayout, TimingRow, TimingTable};
use supervisor::scenario::{Mode, Overrides, Scenario};

fn lane_change(duration_s: f64) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lane-change.toml");
    Scenario::load(
        &path,
        &Overrides {
            duration_s: Some(duration_s),
            ..Default::default()
        },
    )
    .expect("scenarios/lane-change.toml")
}

fn opts(run_dir: Option<&Path>) -> RunOptions {
    RunOptions {
        mode: Some(Mode::Inprocess),
        run_dir: run_dir.map(Path::to_path_buf),
        quiet: true,
        ..Default::default()
    }
}

/// The recorder options compared: what each output adds.
fn variants() -> [(&'static str, RecorderOptions); 3] {
    let base = RecorderOptions {
        progress: false,
        backpressure: true,
        ..RecorderOptions::default()
    };
    [
        (
            "csv",
            RecorderOptions {
                mcap: false,
                plots: false,
                report: false,
                ..base
            },
        ),
        (
            "csv_mcap",
            RecorderOptions {
                plots: false,
                report: false,
                ..base
            },
        ),
        ("all", base),
    ]
}

fn record(dir: &Path, meta: &RunMeta, records: &[CycleRecord], o: RecorderOptions) {
    let mut r = Recorder::start_with(dir, meta, o).unwrap();
    for c in records {
        r.record(c);
    }
    r.finish(SummaryInputs {
        result: supervisor::abort::RunResult::Ok,
        cycles: records.len() as u64,
        ..Default::default()
    })
    .unwrap();
}

fn median_s(mut f: impl FnMut(), n: usize) -> f64 {
    let mut v: Vec<f64> = (0..n)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[n / 2]
}

fn benches(c: &mut Criterion) {
    let sc10 = lane_change(10.0);
    let sc60 = lane_change(60.0);
    let tmp = tempfile::tempdir().unwrap();
    let mut g = c.benchmark_group("inprocess");
    g.sample_size(10);
    g.bench_function("loop_lane_change_10s", |b| {
        b.iter(|| engine::run(&sc10, &opts(None)).unwrap())
    });
    let records = engine::run(
        &sc10,
        &RunOptions {
            keep_records: true,
            ..opts(None)
        },
    )
    .unwrap()
    .records;
    let meta = RunMeta {
        scenario_name: sc10.name.clone(),
        scenario_toml: sc10.source_toml.clone(),
        mode: Mode::Inprocess,
        seed: sc10.seed,
        period_us: sc10.timing.period_us,
        duration_s: sc10.duration_s,
        timing_layout: TimingLayout::of(&sc10.topology),
        signal_layout: SignalLayout::of(&sc10.topology),
    };
    for (name, o) in variants() {
        let dir = tmp.path().join(name);
        g.bench_function(format!("recorder_10s_{name}"), |b| {
            b.iter(|| record(&dir, &meta, &records, o))
        });
    }
    let records60 = engine::run(
        &sc60,
        &RunOptions {
            keep_records: true,
            ..opts(None)
        },
    )
    .unwrap()
    .records;
    let signals60: Vec<SignalRow> = records60.iter().map(SignalRow::from_record).collect();
    let layout = TimingLayout::of(&sc60.topology);
    let timing60 = TimingTable {
        rows: records60
            .iter()
            .map(|r| TimingRow::from_record(r, &layout))
            .collect(),
        layout,
    };
    drop(records60);
    let plot_dir = tmp.path().join("plots60");
    g.bench_function("plots_60s", |b| {
        b.iter(|| plots::draw_run(&plot_dir, &signals60, &timing60, None).unwrap())
    });
    let dir60 = tmp.path().join("run60");
    g.bench_function("run_lane_change_60s_with_run_dir", |b| {
        b.iter(|| engine::run(&sc60, &opts(Some(&dir60))).unwrap())
    });
    g.finish();

    let loop_s = median_s(|| drop(engine::run(&sc10, &opts(None)).unwrap()), 5);
    println!(
        "loop: 10 s simulated in {loop_s:.4} s = {:.0}x real time (target 1000x)",
        10.0 / loop_s
    );
    for (name, o) in variants() {
        let dir = tmp.path().join(name);
        let s = median_s(|| record(&dir, &meta, &records, o), 3);
        println!(
            "recorder ({name}): 10 s of cycles in {s:.4} s = {:.0}x",
            10.0 / s
        );
    }
    let s = median_s(|| drop(engine::run(&sc60, &opts(Some(&dir60))).unwrap()), 3);
    println!(
        "whole run: 60 s lane change with run directory in {s:.3} s = {:.0}x real time (target 200x)",
        60.0 / s
    );
}

criterion_group!(inprocess, benches);
criterion_main!(inprocess);
