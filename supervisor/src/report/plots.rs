//! `plots/`: PNG figures of a run (plotters, bitmap backend), and overlays of several runs.
//!
//! One run (`sbw plot RUN_DIR`, and at the end of `sbw run`) gives the quantities of the
//! paper's Figs 17-27, in the paper's units (degrees for angles):
//!
//! | file | content |
//! |---|---|
//! | `driver_torque.png` | driver torque on the rim (Fig. 17) |
//! | `steer_wheel_angle.png` | steering-wheel angle vs the ECU's reference |
//! | `yaw_rate.png` | yaw rate vs reference gamma_d (Figs 18-19) |
//! | `lateral_accel.png` | lateral acceleration (Fig. 20) |
//! | `path.png` | path of the CG, with the driver's desired path when there is one (Fig. 21) |
//! | `afs_correction.png` | AFS correction delta_c (Fig. 22) |
//! | `road_wheel_angle.png` | road-wheel angle vs command (Fig. 23) |
//! | `motor_torques.png` | steering-wheel and front-wheel motor torques (Figs 24-25) |
//! | `steering_feel.png` | driver torque vs steering-wheel angle and vs ay (Figs 26-27) |
//! | `motor_voltages.png` | v_s, v_w commanded and applied |
//! | `tracking_errors.png` | yaw rate, steering-wheel angle and road-wheel angle errors |
//! | `roll_and_state.png` | roll angle and the ECU state code |
//! | `wake_latency_hist.png` | wake-latency histograms per participant and the host baseline |
//! | `exec_time_hist.png` | execution-time histograms and the end-to-end latency |
//! | `latency_ccdf.png` | wake-latency exceedance (P[latency > x], log scale): the tails |
//!
//! The timing figures are drawn only when the run measured wall-clock timing (not in the
//! in-process mode). Several runs (`sbw plot RUN_A RUN_B ...`) give the vehicle figures with
//! one line per run (legend: scenario and mode, or the directory name when those repeat),
//! and `metrics.csv` with the runs' metrics side by side, written to a new directory
//! `compare-A-vs-B` beside the first run unless another (new or empty) directory is given
//! ([`plot_command_to`](super::plot_command_to)).
//!
//! Drawing is slow in unoptimised builds (about 1 s per figure): the workspace should build
//! plotters and the PNG encoder with `opt-level = 3` even in the dev profile.

use crate::analysis::path_y_at;
use crate::rows::{SignalRow, TimingTable};
use anyhow::{bail, Context};
use base64::Engine as _;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Size of every figure [px].
const SIZE: (u32, u32) = (1100, 650);
/// Most points drawn per line (min/max decimation keeps the peaks).
const MAX_POINTS: usize = 4000;
const FONT: &str = "sans-serif";
/// Most threads drawing figures at once.
const PLOT_THREADS: usize = 4;

/// Tableau-10 colours: distinct on screen and in print.
const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// What [`COLORS`] look like, in words (the comparison page names each run's line).
const COLOR_NAMES: [&str; 10] = [
    "blue", "red", "green", "orange", "purple", "brown", "pink", "grey", "olive", "cyan",
];

/// Run `i` of an overlay: its colour in words, and whether its line in the time plots is
/// dashed (every second run, so identical runs still show as two lines).
pub(crate) fn overlay_style(i: usize) -> (&'static str, bool) {
    (COLOR_NAMES[i % COLOR_NAMES.len()], i % 2 == 1)
}

/// One line of a panel.
struct Series {
    label: String,
    color: RGBColor,
    dashed: bool,
    points: Vec<(f64, f64)>,
}

/// What a panel draws.
enum Content {
    Lines(Vec<Series>),
    /// Histogram bars (x0, x1, count) and a colour.
    Bars(Vec<(f64, f64, f64)>, RGBColor),
    /// Lines on a log-scale y axis (values in (0, 1]).
    LogLines(Vec<Series>),
}

struct Panel {
    title: String,
    x_label: String,
    y_label: String,
    content: Content,
    /// The y axis shows `EcuState` codes by name.
    state_axis: bool,
}

struct Figure {
    file: String,
    title: String,
    cols: usize,
    panels: Vec<Panel>,
}

const DEG: f64 = 180.0 / std::f64::consts::PI;

fn line(label: &str, color: usize, dashed: bool, points: Vec<(f64, f64)>) -> Series {
    Series {
        label: label.into(),
        color: COLORS[color % COLORS.len()],
        dashed,
        points: decimate(points),
    }
}

fn panel(title: &str, x_label: &str, y_label: &str, series: Vec<Series>) -> Panel {
    Panel {
        title: title.into(),
        x_label: x_label.into(),
        y_label: y_label.into(),
        content: Content::Lines(series),
        state_axis: false,
    }
}

fn fig(file: &str, title: &str, cols: usize, panels: Vec<Panel>) -> Figure {
    Figure {
        file: file.into(),
        title: title.into(),
        cols,
        panels,
    }
}

/// Keeps the first and last point and the min and max of each bucket, in time order, so a
/// 60 000-point line draws as fast as a 4 000-point one with every spike intact.
fn decimate(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if points.len() <= MAX_POINTS {
        return points;
    }
    let buckets = MAX_POINTS / 2;
    let per = points.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(MAX_POINTS + 2);
    for chunk in points.chunks(per) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = i;
            }
            if p.1 > chunk[hi].1 {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    out
}

/// A time series of one column, already decimated as [`decimate`] would (the same points):
/// building the full 60 000-point series first and then thinning it was most of the cost
/// of preparing a run's figures.
fn ts(rows: &[SignalRow], f: impl Fn(&SignalRow) -> f64) -> Vec<(f64, f64)> {
    if rows.len() <= MAX_POINTS {
        return rows.iter().map(|r| (r.t, f(r))).collect();
    }
    let per = rows.len().div_ceil(MAX_POINTS / 2);
    let mut out = Vec::with_capacity(MAX_POINTS + 2);
    for chunk in rows.chunks(per) {
        // Only the value is read per row; `t` only at the two points kept (each row is
        // 336 bytes: reading `t` too doubled the memory traffic of a pass).
        let first = f(&chunk[0]);
        let (mut lo, mut hi) = ((0, first), (0, first));
        for (i, r) in chunk.iter().enumerate().skip(1) {
            let v = f(r);
            if v < lo.1 {
                lo = (i, v);
            }
            if v > hi.1 {
                hi = (i, v);
            }
        }
        let (a, b) = if lo.0 <= hi.0 { (lo, hi) } else { (hi, lo) };
        out.push((chunk[a.0].t, a.1));
        if b.0 != a.0 {
            out.push((chunk[b.0].t, b.1));
        }
    }
    out
}

/// A figure still to be built: building one (thinning its series) is a good part of its
/// cost, so the drawing threads build them too, each figure where it is drawn.
type MakeFigure<'a> = Box<dyn FnOnce() -> Figure + Send + 'a>;

/// The runs of a set of figures: (legend name, rows).
type Runs<'a> = [(String, &'a [SignalRow])];

/// One panel of `f` against time per run; with one run, `fref` is drawn dashed as the
/// reference; with several, one colour per run and every second run dashed, so that two
/// identical runs (the usual result of a refactoring) still show as two lines.
fn pair(
    runs: &Runs<'_>,
    title: &str,
    y: &str,
    f: &dyn Fn(&SignalRow) -> f64,
    fref: Option<&dyn Fn(&SignalRow) -> f64>,
) -> Panel {
    let single = runs.len() == 1;
    let mut s = Vec::new();
    for (i, (name, rows)) in runs.iter().enumerate() {
        if single {
            s.push(line("actual", 0, false, ts(rows, f)));
            if let Some(fr) = fref {
                s.push(line("reference", 1, true, ts(rows, fr)));
            }
        } else {
            s.push(line(name, i, overlay_style(i).1, ts(rows, f)));
        }
    }
    panel(title, "t [s]", y, s)
}

/// Colour of the fault-free run overlaid on a fault run (grey: context, not a result).
const FAULT_FREE_COLOR: usize = 7;
/// Legend of that overlay.
pub const FAULT_FREE_LABEL: &str = "fault-free";
/// The figures that overlay the fault-free run.
pub const FAULT_FREE_FIGURES: [&str; 5] = [
    "steer_wheel_angle.png",
    "yaw_rate.png",
    "lateral_accel.png",
    "road_wheel_angle.png",
    "path.png",
];

/// `p` with the fault-free run's `f` against time added, grey and dashed, when there is one.
fn with_fault_free(
    mut p: Panel,
    fault_free: Option<&[SignalRow]>,
    f: &dyn Fn(&SignalRow) -> f64,
) -> Panel {
    if let (Some(rows), Content::Lines(s)) = (fault_free, &mut p.content) {
        s.push(line(FAULT_FREE_LABEL, FAULT_FREE_COLOR, true, ts(rows, f)));
    }
    p
}

/// The vehicle figures of one or several runs, to be built where they are drawn. With one
/// run, references are drawn dashed; with several, one colour per run. `fault_free` (one run
/// with faults only) is the same scenario run without its faults: the yaw-rate, steering,
/// lateral-acceleration and path figures overlay it, and the path figure adds the lateral
/// deviation from it.
fn vehicle_figures<'a>(
    runs: &'a Runs<'a>,
    reference_path: Option<&'a [[f64; 2]]>,
    fault_free: Option<&'a [SignalRow]>,
) -> Vec<MakeFigure<'a>> {
    let single = runs.len() == 1;
    let fault_free = fault_free.filter(|r| single && !r.is_empty());
    let t = "t [s]";
    let mut figs: Vec<MakeFigure<'a>> = vec![
        Box::new(move || {
            fig(
                "driver_torque.png",
                "Driver torque (paper Fig. 17)",
                1,
                vec![pair(
                    runs,
                    "driver torque",
                    "torque [N m]",
                    &|r| r.driver_torque,
                    None,
                )],
            )
        }),
        Box::new(move || {
            fig(
                "steer_wheel_angle.png",
                "Steering-wheel angle",
                1,
                vec![with_fault_free(
                    pair(
                        runs,
                        "steering-wheel angle",
                        "angle [deg]",
                        &|r| r.steer_wheel_angle * DEG,
                        Some(&|r| r.steer_wheel_angle_ref * DEG),
                    ),
                    fault_free,
                    &|r| r.steer_wheel_angle * DEG,
                )],
            )
        }),
        Box::new(move || {
            fig(
                "yaw_rate.png",
                "Yaw rate (paper Figs 18-19)",
                1,
                vec![with_fault_free(
                    pair(
                        runs,
                        "yaw rate (reference: the ECU's gamma_d)",
                        "yaw rate [deg/s]",
                        &|r| r.yaw_rate * DEG,
                        Some(&|r| r.yaw_rate_ref * DEG),
                    ),
                    fault_free,
                    &|r| r.yaw_rate * DEG,
                )],
            )
        }),
        Box::new(move || {
            fig(
                "lateral_accel.png",
                "Lateral acceleration (paper Fig. 20)",
                1,
                vec![with_fault_free(
                    pair(runs, "lateral acceleration", "ay [m/s^2]", &|r| r.ay, None),
                    fault_free,
                    &|r| r.ay,
                )],
            )
        }),
        Box::new(move || {
            fig(
                "afs_correction.png",
                "AFS correction (paper Fig. 22)",
                1,
                vec![pair(
                    runs,
                    "AFS correction delta_c",
                    "angle [deg]",
                    &|r| r.afs_correction * DEG,
                    None,
                )],
            )
        }),
        Box::new(move || {
            fig(
                "road_wheel_angle.png",
                "Road-wheel angle (paper Fig. 23)",
                1,
                vec![with_fault_free(
                    pair(
                        runs,
                        "road-wheel angle (reference: the ECU's command)",
                        "angle [deg]",
                        &|r| r.road_wheel_angle * DEG,
                        Some(&|r| r.road_wheel_angle_ref * DEG),
                    ),
                    fault_free,
                    &|r| r.road_wheel_angle * DEG,
                )],
            )
        }),
        Box::new(move || {
            fig(
                "motor_torques.png",
                "Motor torques (paper Figs 24-25)",
                1,
                vec![
                    pair(
                        runs,
                        "steering-wheel motor",
                        "torque [N m]",
                        &|r| r.sw_motor_torque,
                        None,
                    ),
                    pair(
                        runs,
                        "front-wheel motor",
                        "torque [N m]",
                        &|r| r.fw_motor_torque,
                        None,
                    ),
                ],
            )
        }),
        Box::new(move || {
            fig(
                "tracking_errors.png",
                "Tracking errors (actual - reference)",
                1,
                vec![
                    pair(
                        runs,
                        "yaw rate error",
                        "[deg/s]",
                        &|r| (r.yaw_rate - r.yaw_rate_ref) * DEG,
                        None,
                    ),
                    pair(
                        runs,
                        "steering-wheel angle error",
                        "[deg]",
                        &|r| (r.steer_wheel_angle - r.steer_wheel_angle_ref) * DEG,
                        None,
                    ),
                    pair(
                        runs,
                        "road-wheel angle error",
                        "[deg]",
                        &|r| (r.road_wheel_angle - r.road_wheel_angle_ref) * DEG,
                        None,
                    ),
                ],
            )
        }),
        Box::new(move || {
            fig(
                "roll_and_state.png",
                "Roll angle and ECU state",
                1,
                vec![
                    pair(
                        runs,
                        "roll angle (positive outward)",
                        "roll [deg]",
                        &|r| r.roll * DEG,
                        None,
                    ),
                    {
                        let mut p = pair(
                            runs,
                            "ECU state (see docs/faults.md)",
                            "",
                            &|r| r.ecu_state,
                            None,
                        );
                        p.state_axis = true;
                        p
                    },
                ],
            )
        }),
    ];
    // Motor voltages: commanded solid, applied dashed.
    figs.push(Box::new(move || {
        let mut vs = Vec::new();
        let mut vw = Vec::new();
        for (i, (name, rows)) in runs.iter().enumerate() {
            let (c, lab) = if single {
                (0, String::new())
            } else {
                (i, format!("{name} "))
            };
            vs.push(line(
                &format!("{lab}commanded"),
                c,
                false,
                ts(rows, |r| r.v_s),
            ));
            vw.push(line(
                &format!("{lab}commanded"),
                c,
                false,
                ts(rows, |r| r.v_w),
            ));
            if single {
                vs.push(line("applied", 1, true, ts(rows, |r| r.v_s_applied)));
                vw.push(line("applied", 1, true, ts(rows, |r| r.v_w_applied)));
            }
        }
        fig(
            "motor_voltages.png",
            "Motor voltages",
            1,
            vec![
                panel("steering-wheel motor v_s", t, "[V]", vs),
                panel("front-wheel motor v_w", t, "[V]", vw),
            ],
        )
    }));
    // Path.
    figs.push(Box::new(move || {
        let mut path = Vec::new();
        for (i, (name, rows)) in runs.iter().enumerate() {
            let label = if single { "CG path" } else { name.as_str() };
            path.push(line(
                label,
                i,
                false,
                rows.iter().map(|r| (r.x, r.y)).collect(),
            ));
        }
        let desired = reference_path.filter(|p| !p.is_empty());
        if let (Some(p), Some((_, rows))) = (desired, runs.first()) {
            // Sample the reference where the car was, so it spans the same x range.
            let pts = rows.iter().map(|r| (r.x, path_y_at(p, r.x))).collect();
            path.push(line("desired path", if single { 1 } else { 7 }, true, pts));
        }
        if let Some(ff) = fault_free {
            path.push(line(
                FAULT_FREE_LABEL,
                FAULT_FREE_COLOR,
                true,
                ff.iter().map(|r| (r.x, r.y)).collect(),
            ));
        }
        let mut panels = vec![panel(
            "path of the CG",
            "x [m]",
            "y: lateral offset from the start line [m]",
            path,
        )];
        // The deviations a reviewer asks about, each named for what it is measured from.
        if let (true, Some(p), Some((_, rows))) = (single, desired, runs.first()) {
            panels.push(panel(
                "lateral deviation from the driver's desired path (y - desired y at the same x)",
                t,
                "deviation [m]",
                vec![line(
                    "deviation",
                    0,
                    false,
                    ts(rows, |r| r.y - path_y_at(p, r.x)),
                )],
            ));
        }
        if let (Some(ff), Some((_, rows))) = (fault_free, runs.first()) {
            // At the same simulated time: a long run's rows in memory are every k-th cycle,
            // the fault-free run's are all of them (and an aborted run is shorter).
            let mut j = 0;
            let diff = rows
                .iter()
                .filter_map(|a| {
                    while ff.get(j).is_some_and(|b| b.t < a.t - 1e-9) {
                        j += 1;
                    }
                    ff.get(j)
                        .filter(|b| (b.t - a.t).abs() <= 1e-9)
                        .map(|b| (a.t, a.y - b.y))
                })
                .collect();
            panels.push(panel(
                "lateral deviation from the fault-free run (y - fault-free y at the same t)",
                t,
                "deviation [m]",
                vec![line("deviation", 3, false, diff)],
            ));
        }
        fig("path.png", "Path (paper Fig. 21)", 1, panels)
    }));
    // Steering feel: driver torque against angle and against ay.
    figs.push(Box::new(move || {
        let mut a = Vec::new();
        let mut b = Vec::new();
        for (i, (name, rows)) in runs.iter().enumerate() {
            let label = if single {
                "driver torque"
            } else {
                name.as_str()
            };
            a.push(line(
                label,
                i,
                false,
                rows.iter()
                    .map(|r| (r.steer_wheel_angle * DEG, r.driver_torque))
                    .collect(),
            ));
            b.push(line(
                label,
                i,
                false,
                rows.iter().map(|r| (r.ay, r.driver_torque)).collect(),
            ));
        }
        fig(
            "steering_feel.png",
            "Steering feel (paper Figs 26-27)",
            2,
            vec![
                panel(
                    "torque vs steering-wheel angle",
                    "steering-wheel angle [deg]",
                    "driver torque [N m]",
                    a,
                ),
                panel(
                    "torque vs lateral acceleration",
                    "ay [m/s^2]",
                    "driver torque [N m]",
                    b,
                ),
            ],
        )
    }));
    figs
}

/// Percentile of sorted values (nearest rank).
fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1;
    sorted[i]
}

/// A histogram panel of `values` [us]: 80 bins up to about 1.5 p99, so the body of the
/// distribution is readable; the tail beyond is counted in the title (and drawn in the
/// exceedance plot).
fn hist_panel(name: &str, values: &[f64], color: usize) -> Panel {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let (p50, p99, p999) = (
        percentile(&v, 0.5),
        percentile(&v, 0.99),
        percentile(&v, 0.999),
    );
    let max = v.last().copied().unwrap_or(0.0);
    let mut top = (p99 * 1.5).max(p50 * 3.0).max(1.0);
    if max <= top {
        top = (max * 1.02).max(1.0);
    }
    let bins = 80usize;
    let w = top / bins as f64;
    let mut counts = vec![0f64; bins];
    let mut over = 0usize;
    for x in &v {
        if *x > top {
            over += 1;
            continue;
        }
        let i = (x / w).floor().max(0.0) as usize;
        counts[i.min(bins - 1)] += 1.0;
    }
    let bars = counts
        .iter()
        .enumerate()
        .map(|(i, c)| (i as f64 * w, (i + 1) as f64 * w, *c))
        .collect();
    let over = if over > 0 {
        format!(" ({over} off axis)")
    } else {
        String::new()
    };
    let g = |v: f64| {
        if v >= 100.0 {
            format!("{v:.0}")
        } else {
            format!("{v:.1}")
        }
    };
    Panel {
        title: format!(
            "{name}: p50 {}  p99 {}  p99.9 {}  max {} us{over}",
            g(p50),
            g(p99),
            g(p999),
            g(max)
        ),
        x_label: "[us]".into(),
        y_label: "cycles".into(),
        content: Content::Bars(bars, COLORS[color % COLORS.len()]),
        state_axis: false,
    }
}

/// Exceedance steps P[X >= x] of the positive `values`, for the log-log tail plot.
fn ccdf(values: &[f64]) -> Vec<(f64, f64)> {
    let mut v: Vec<f64> = values
        .iter()
        .copied()
        .filter(|x| x.is_finite() && *x > 0.0)
        .collect();
    v.sort_by(f64::total_cmp);
    let n = v.len() as f64;
    // (distinct value, P[X >= value]).
    let mut levels: Vec<(f64, f64)> = Vec::new();
    for (i, x) in v.iter().enumerate() {
        if levels.last().is_none_or(|l| l.0 != *x) {
            levels.push((*x, (n - i as f64) / n));
        }
    }
    if levels.len() > MAX_POINTS {
        let step = levels.len().div_ceil(MAX_POINTS);
        let last = levels[levels.len() - 1];
        levels = levels.into_iter().step_by(step).collect();
        levels.push(last);
    }
    // Horizontal at each level until the next value, then the drop.
    let mut pts = Vec::with_capacity(levels.len() * 2);
    for (j, l) in levels.iter().enumerate() {
        if j > 0 {
            pts.push((l.0, levels[j - 1].1));
        }
        pts.push(*l);
    }
    pts
}

/// The timing figures, or none when the run has no wall-clock timing.
fn timing_figures(table: &TimingTable) -> Vec<Figure> {
    let rows = &table.rows;
    let names = &table.layout.names;
    let measured = rows
        .iter()
        .any(|r| (0..r.count).any(|i| r.wake_latency_us(i) > 0.0 || r.exec_us(i) > 0.0));
    if !measured {
        return Vec::new();
    }
    // One host series per probed CPU (the vCPUs of a VM differ); a single merged one for
    // an older timing.csv without per-CPU columns.
    let mut hosts: Vec<(String, Vec<f64>)> = table
        .layout
        .probe_cpus
        .iter()
        .enumerate()
        .map(|(j, cpu)| {
            let v = rows.iter().map(|r| r.host_cpu_wake_latency_us[j]).collect();
            (format!("host cpu{cpu}"), v)
        })
        .collect();
    if hosts.is_empty() {
        hosts.push((
            "host baseline".into(),
            rows.iter().map(|r| r.host_wake_latency_us).collect(),
        ));
    }
    hosts.retain(|(_, v)| v.iter().any(|h| *h > 0.0));
    let mut wake = Vec::new();
    let mut exec = Vec::new();
    let mut start = Vec::new();
    let mut tails = Vec::new();
    for (i, name) in names.iter().enumerate() {
        // Only timer wake-ups are wake latencies comparable with the host's.
        let w: Vec<f64> = rows
            .iter()
            .filter(|r| r.timer_wake(i))
            .map(|r| r.wake_latency_us(i))
            .collect();
        let e: Vec<f64> = rows.iter().map(|r| r.exec_us(i)).collect();
        if !w.is_empty() {
            wake.push(hist_panel(name, &w, i));
            tails.push(Series {
                label: name.to_string(),
                color: COLORS[i % COLORS.len()],
                dashed: false,
                points: ccdf(&w),
            });
        }
        exec.push(hist_panel(name, &e, i));
        if table.layout.phases {
            let st: Vec<f64> = rows
                .iter()
                .map(|r| r.participants[i].start_latency_us)
                .collect();
            if st.iter().any(|x| *x > 0.0) {
                start.push(hist_panel(name, &st, i));
            }
        }
    }
    for (j, (label, host)) in hosts.iter().enumerate() {
        let c = (7 - j) % COLORS.len();
        wake.push(hist_panel(label, host, c));
        tails.push(Series {
            label: label.clone(),
            color: COLORS[c],
            dashed: true,
            points: ccdf(host),
        });
    }
    let e2e: Vec<f64> = rows
        .iter()
        .map(|r| r.e2e_latency_us)
        .filter(|x| *x > 0.0)
        .collect();
    if !e2e.is_empty() {
        exec.push(hist_panel("end-to-end", &e2e, 4));
    }
    let mut figs = Vec::new();
    if !wake.is_empty() {
        figs.push(fig(
            "wake_latency_hist.png",
            "Timer wake latency (timer wake-ups only: wake minus scheduled release) and the host probes",
            2,
            wake,
        ));
    }
    figs.push(fig(
        "exec_time_hist.png",
        "Execution time (start of the step to output published); end-to-end: sensor publish to command at the plant",
        2,
        exec,
    ));
    if !start.is_empty() {
        figs.push(fig(
            "start_latency_hist.png",
            "Start latency (scheduled release to start of the step: wake-up and input wait together)",
            2,
            start,
        ));
    }
    if tails.is_empty() {
        return figs;
    }
    figs.push(fig(
        "latency_ccdf.png",
        "Wake-latency tails: fraction of cycles with latency above x",
        1,
        vec![Panel {
            title: "P[wake latency >= x] (log-log)".into(),
            x_label: "wake latency x [us]".into(),
            y_label: "fraction of cycles".into(),
            content: Content::LogLines(tails),
            state_axis: false,
        }],
    ));
    figs
}

/// Finite (min, max) of the points' coordinates, padded by 5 % (1 if degenerate).
fn bounds(series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for (px, py) in &s.points {
            if px.is_finite() && py.is_finite() {
                x = (x.0.min(*px), x.1.max(*px));
                y = (y.0.min(*py), y.1.max(*py));
            }
        }
    }
    (pad(x, false), pad(y, true))
}

fn pad(r: (f64, f64), margin: bool) -> (f64, f64) {
    if !r.0.is_finite() || !r.1.is_finite() {
        return (0.0, 1.0);
    }
    let span = r.1 - r.0;
    if span <= 0.0 || span < 1e-12 * r.0.abs().max(r.1.abs()) {
        let d = (r.0.abs() * 0.1).max(1e-3);
        return (r.0 - d, r.1 + d);
    }
    if margin {
        (r.0 - 0.05 * span, r.1 + 0.05 * span)
    } else {
        r
    }
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("{e:?}")
}

fn draw_lines(area: &Area<'_>, p: &Panel, series: &[Series], log_y: bool) -> anyhow::Result<()> {
    let ((x0, x1), (y0, y1)) = bounds(series);
    let mut cb = ChartBuilder::on(area);
    cb.caption(&p.title, (FONT, 17))
        .margin(8)
        .x_label_area_size(38)
        .y_label_area_size(if p.state_axis { 110 } else { 64 });
    let legend = series.len() > 1;
    if log_y {
        let ymin = series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .filter(|v| *v > 0.0)
            .fold(1.0f64, f64::min)
            .max(1e-7);
        let xmin = series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0))
            .filter(|v| *v > 0.0)
            .fold(f64::INFINITY, f64::min);
        let xmin = if xmin.is_finite() { xmin * 0.9 } else { 1.0 };
        let xmax = x1.max(xmin * 10.0);
        let mut ch = cb
            .build_cartesian_2d(
                (xmin..xmax * 1.1).log_scale(),
                (ymin * 0.8..1.0).log_scale(),
            )
            .map_err(err)?;
        ch.configure_mesh()
            .x_desc(p.x_label.as_str())
            .y_desc(p.y_label.as_str())
            .draw()
            .map_err(err)?;
        for s in series {
            let c = s.color;
            let st = ShapeStyle::from(&c).stroke_width(2);
            ch.draw_series(LineSeries::new(
                s.points.iter().copied().filter(|q| q.0 > 0.0 && q.1 > 0.0),
                st,
            ))
            .map_err(err)?
            .label(s.label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        }
        if legend {
            ch.configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(err)?;
        }
        return Ok(());
    }
    let (y0, y1) = if p.state_axis {
        (-0.5, bus_types::EcuState::ALL.len() as f64 - 0.5)
    } else {
        (y0, y1)
    };
    let state_name = |v: &f64| {
        let code = v.round();
        match bus_types::EcuState::try_from(code as u32) {
            Ok(s) if (v - code).abs() < 1e-9 && code >= 0.0 => s.name().to_string(),
            _ => String::new(),
        }
    };
    let x_tick = |v: &f64| super::numbers::tick_label(*v, x0, x1);
    let y_tick = |v: &f64| super::numbers::tick_label(*v, y0, y1);
    let mut ch = cb.build_cartesian_2d(x0..x1, y0..y1).map_err(err)?;
    let mut mesh = ch.configure_mesh();
    mesh.x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .x_label_formatter(&x_tick);
    if p.state_axis {
        mesh.y_labels(bus_types::EcuState::ALL.len() + 1)
            .y_label_formatter(&state_name);
    } else {
        mesh.y_label_formatter(&y_tick);
    }
    mesh.draw().map_err(err)?;
    for s in series {
        let c = s.color;
        let st = ShapeStyle::from(&c).stroke_width(2);
        let pts = s
            .points
            .iter()
            .copied()
            .filter(|q| q.0.is_finite() && q.1.is_finite());
        let anno = if s.dashed {
            ch.draw_series(DashedLineSeries::new(pts, 8, 5, st))
                .map_err(err)?
        } else {
            ch.draw_series(LineSeries::new(pts, st)).map_err(err)?
        };
        anno.label(s.label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    if legend {
        ch.configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

fn draw_bars(
    area: &Area<'_>,
    p: &Panel,
    bars: &[(f64, f64, f64)],
    color: RGBColor,
) -> anyhow::Result<()> {
    let x1 = bars.last().map_or(1.0, |b| b.1);
    let ymax = bars.iter().map(|b| b.2).fold(0.0, f64::max).max(1.0) * 1.05;
    let mut ch = ChartBuilder::on(area)
        .caption(&p.title, (FONT, 15))
        .margin(8)
        .x_label_area_size(38)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..x1, 0.0..ymax)
        .map_err(err)?;
    ch.configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .map_err(err)?;
    ch.draw_series(
        bars.iter()
            .filter(|b| b.2 > 0.0)
            .map(|b| Rectangle::new([(b.0, 0.0), (b.1, b.2)], color.filled())),
    )
    .map_err(err)?;
    Ok(())
}

/// Draws `f` into `rgb` (reused between the figures a thread draws: a fresh 2 MB image
/// per figure cost page faults and a clear) and writes it as PNG.
fn draw_figure(dir: &Path, f: &Figure, rgb: &mut Vec<u8>) -> anyhow::Result<PathBuf> {
    draw_figure_png(dir, f, rgb).map(|(p, _)| p)
}

/// As [`draw_figure`]; also returns the PNG bytes written.
fn draw_figure_png(
    dir: &Path,
    f: &Figure,
    rgb: &mut Vec<u8>,
) -> anyhow::Result<(PathBuf, Vec<u8>)> {
    let path = dir.join(&f.file);
    let (w, h) = SIZE;
    // The white background (what `fill(&WHITE)` on the whole image would write).
    rgb.clear();
    rgb.resize(w as usize * h as usize * 3, 255);
    {
        let root = BitMapBackend::with_buffer(rgb, SIZE).into_drawing_area();
        let root = root.titled(&f.title, (FONT, 22)).map_err(err)?;
        let cols = f.cols.max(1);
        let rows = f.panels.len().div_ceil(cols).max(1);
        let areas = root.split_evenly((rows, cols));
        for (p, area) in f.panels.iter().zip(areas.iter()) {
            match &p.content {
                Content::Lines(s) => draw_lines(area, p, s, false)?,
                Content::LogLines(s) => draw_lines(area, p, s, true)?,
                Content::Bars(b, c) => draw_bars(area, p, b, *c)?,
            }
        }
        root.present().map_err(err)?;
    }
    let png = write_png(&path, rgb, SIZE)?;
    Ok((path, png))
}

/// Writes an 8-bit RGB image as PNG; returns the file's bytes.
fn write_png(path: &Path, rgb: &[u8], size: (u32, u32)) -> anyhow::Result<Vec<u8>> {
    let bytes =
        encode_png(rgb, size).with_context(|| format!("cannot encode {}", path.display()))?;
    std::fs::write(path, &bytes).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(bytes)
}

/// Encodes an 8-bit RGB image (rows top to bottom) as PNG. The previous encoder settings
/// (adaptive filter: all five filters tried on every row) were the larger half of a
/// figure's cost; the fixed Paeth filter gives files of the same size (fast deflate on
/// plots, which are mostly flat colour) at a fraction of it. Measured on this project's
/// figures: Up or Sub filters are 3-12x larger, zlib levels 1-6 are 2-4x smaller but cost
/// several times more CPU.
pub(crate) fn encode_png(rgb: &[u8], (w, h): (u32, u32)) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::with_capacity(rgb.len() / 16);
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Fast);
    enc.set_filter(png::FilterType::Paeth);
    enc.set_adaptive_filter(png::AdaptiveFilterType::NonAdaptive);
    let mut wr = enc.write_header()?;
    wr.write_image_data(rgb)?;
    wr.finish()?;
    Ok(out)
}

/// Loads the plot font into plotters' caches: the process-wide one (fontconfig set-up and
/// the font file, tens of ms the first time in a process on the project's VM) and the
/// calling thread's own (the parsed font, about 10 ms per thread). One thread at a time,
/// so that only the first pays for fontconfig.
pub(crate) fn warm_up_fonts() {
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = ONE_AT_A_TIME.lock();
    let _ = (FONT, 17).into_font().box_size("0");
}

/// A figure drawn on a [`FigureWorkers`] thread: the file and its PNG in base64, for
/// `report.html` (encoded there, beside the other figures, not after them all).
type Embedded = anyhow::Result<(PathBuf, String)>;

/// One figure for a [`FigureWorkers`] thread: builds and draws it with the thread's image
/// buffer; returns the figure's file name and the result.
type Job = Box<dyn FnOnce(&mut Vec<u8>) -> (String, Embedded) + Send>;

/// A drawn figure: (position in the list, file name, result).
type Done = (usize, String, anyhow::Result<PathBuf>);

/// What [`FigureWorkers::draw_run`] drew: the files, the warnings of the figures that
/// failed, and the base64 of each file's PNG (in the order of `files`).
pub(crate) struct Drawn {
    pub files: Vec<PathBuf>,
    pub warnings: Vec<String>,
    pub base64: Vec<String>,
}

/// Threads that draw a run's figures, started with the run so that each has loaded the font
/// (see [`warm_up_fonts`]) while the run went on: the first figure of a thread started at
/// the end of the run took 10-40 ms longer than the others. Idle threads wait on a channel.
pub(crate) struct FigureWorkers {
    jobs: Option<crossbeam::channel::Sender<(usize, Job)>>,
    done: crossbeam::channel::Receiver<(usize, String, Embedded)>,
    handles: Vec<std::thread::JoinHandle<()>>,
}

impl FigureWorkers {
    /// Starts up to [`PLOT_THREADS`] threads (one per CPU) at normal priority; the first
    /// runs `first` (the recorder's deletion of an earlier run's files) before loading the
    /// font. None if no thread could start (`first` is then dropped unrun: the caller does
    /// that work itself).
    pub(crate) fn start(first: impl FnOnce() + Send + 'static) -> Option<FigureWorkers> {
        let n = std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .clamp(1, PLOT_THREADS);
        let (jobs, job_rx) = crossbeam::channel::unbounded::<(usize, Job)>();
        let (done_tx, done) = crossbeam::channel::unbounded();
        let mut first = Some(first);
        let mut handles = Vec::new();
        for k in 0..n {
            let job_rx = job_rx.clone();
            let done_tx = done_tx.clone();
            let first = first.take();
            let spawned = std::thread::Builder::new()
                .name(format!("sbw-plot{k}"))
                .spawn(move || {
                    crate::rt::demote_to_normal_priority();
                    if let Some(first) = first {
                        first();
                    }
                    warm_up_fonts();
                    let mut rgb = Vec::new();
                    for (i, job) in job_rx.iter() {
                        let (file, r) = job(&mut rgb);
                        if done_tx.send((i, file, r)).is_err() {
                            break;
                        }
                    }
                });
            match spawned {
                Ok(h) => handles.push(h),
                Err(_) => break,
            }
        }
        if handles.is_empty() {
            return None;
        }
        Some(FigureWorkers {
            jobs: Some(jobs),
            done,
            handles,
        })
    }

    /// Draws every figure of one run into `dir` (as [`draw_run`]) on these threads, which
    /// then end. `signals` is shared with them while they draw.
    pub(crate) fn draw_run(
        mut self,
        dir: &Path,
        signals: &std::sync::Arc<Vec<SignalRow>>,
        timing: &TimingTable,
        reference_path: Option<&[[f64; 2]]>,
        fault_free: Option<std::sync::Arc<[SignalRow]>>,
    ) -> anyhow::Result<Drawn> {
        if signals.is_empty() {
            bail!("no cycles recorded: nothing to plot");
        }
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let path: Option<std::sync::Arc<[[f64; 2]]>> = reference_path.map(Into::into);
        let n_vehicle = vehicle_figures(&[("run".to_string(), &signals[..])], None, None).len();
        let mut jobs: Vec<Job> = Vec::new();
        for i in 0..n_vehicle {
            let (signals, path, dir) = (signals.clone(), path.clone(), dir.to_path_buf());
            let fault_free = fault_free.clone();
            jobs.push(Box::new(move |rgb| {
                let runs = [("run".to_string(), &signals[..])];
                let make = vehicle_figures(&runs, path.as_deref(), fault_free.as_deref())
                    .into_iter()
                    .nth(i)
                    .expect("a figure of the list");
                let f = make();
                let r = draw_figure_png(&dir, &f, rgb);
                (
                    f.file,
                    r.map(|(p, png)| (p, base64::engine::general_purpose::STANDARD.encode(&png))),
                )
            }));
        }
        for f in timing_figures(timing) {
            let dir = dir.to_path_buf();
            jobs.push(Box::new(move |rgb| {
                let r = draw_figure_png(&dir, &f, rgb);
                (
                    f.file,
                    r.map(|(p, png)| (p, base64::engine::general_purpose::STANDARD.encode(&png))),
                )
            }));
        }
        let n = jobs.len();
        if let Some(tx) = self.jobs.take() {
            for (i, j) in jobs.into_iter().enumerate() {
                let _ = tx.send((i, j));
            }
            // Dropping the sender ends the threads once the list is drawn.
        }
        let mut results: Vec<Option<(String, anyhow::Result<PathBuf>)>> =
            (0..n).map(|_| None).collect();
        let mut base64: Vec<Option<String>> = (0..n).map(|_| None).collect();
        for (i, file, r) in self.done.iter() {
            if let Some(slot) = results.get_mut(i) {
                *slot = Some((
                    file,
                    r.map(|(p, b)| {
                        base64[i] = Some(b);
                        p
                    }),
                ));
            }
        }
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
        let (files, warnings) = collect(dir, results)?;
        Ok(Drawn {
            files,
            warnings,
            base64: base64.into_iter().flatten().collect(),
        })
    }
}

impl Drop for FigureWorkers {
    fn drop(&mut self) {
        self.jobs = None;
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

/// Builds and draws a list of figures into `dir`; a figure that fails is reported, the
/// others drawn. The figures are independent: they are built and drawn on up to
/// [`PLOT_THREADS`] threads, results kept in the list's order.
fn draw_all(dir: &Path, figs: Vec<MakeFigure<'_>>) -> anyhow::Result<(Vec<PathBuf>, Vec<String>)> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, PLOT_THREADS)
        .min(figs.len().max(1));
    let n = figs.len();
    let jobs: Vec<std::sync::Mutex<Option<MakeFigure<'_>>>> = figs
        .into_iter()
        .map(|f| std::sync::Mutex::new(Some(f)))
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let work = || {
        let mut done = Vec::new();
        let mut rgb = Vec::new();
        loop {
            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let Some(job) = jobs.get(i) else { break };
            let make = job.lock().ok().and_then(|mut j| j.take());
            if let Some(make) = make {
                let f = make();
                let r = draw_figure(dir, &f, &mut rgb);
                done.push((i, f.file, r));
            }
        }
        done
    };
    let per_thread: Vec<Vec<Done>> = std::thread::scope(|s| {
        let handles: Vec<_> = (1..threads).map(|_| s.spawn(work)).collect();
        let mut all = vec![work()];
        for h in handles {
            all.push(h.join().unwrap_or_default());
        }
        all
    });
    let mut results: Vec<Option<(String, anyhow::Result<PathBuf>)>> =
        (0..n).map(|_| None).collect();
    for (i, file, r) in per_thread.into_iter().flatten() {
        results[i] = Some((file, r));
    }
    collect(dir, results)
}

/// The files drawn and the warnings for the figures that failed, in the list's order.
fn collect(
    dir: &Path,
    results: Vec<Option<(String, anyhow::Result<PathBuf>)>>,
) -> anyhow::Result<(Vec<PathBuf>, Vec<String>)> {
    let n = results.len();
    let mut files = Vec::new();
    let mut warnings = Vec::new();
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Some((_, Ok(p))) => files.push(p),
            Some((file, Err(e))) => warnings.push(format!("{}: {e:#}", dir.join(file).display())),
            None => warnings.push(format!(
                "{}: figure {} of {n}: drawing thread failed",
                dir.display(),
                i + 1
            )),
        }
    }
    if files.is_empty() && n > 0 {
        bail!(
            "no plot could be drawn into {}: {}",
            dir.display(),
            warnings.join("; ")
        );
    }
    Ok((files, warnings))
}

/// Draws the vehicle figures of several runs into `dir`, one line per run (labelled with
/// the run's name); returns the files drawn and the figures that failed.
pub fn draw_overlay(
    dir: &Path,
    runs: &[(String, &[SignalRow])],
    reference_path: Option<&[[f64; 2]]>,
) -> anyhow::Result<(Vec<PathBuf>, Vec<String>)> {
    draw_all(dir, vehicle_figures(runs, reference_path, None))
}

/// Draws every figure of one run into `dir`; returns the files drawn and the figures that
/// failed.
pub fn draw_run(
    dir: &Path,
    signals: &[SignalRow],
    timing: &TimingTable,
    reference_path: Option<&[[f64; 2]]>,
) -> anyhow::Result<(Vec<PathBuf>, Vec<String>)> {
    draw_run_with(dir, signals, timing, reference_path, None)
}

/// [`draw_run`] of a fault run with its fault-free run overlaid (`fault_free`, see
/// `vehicle_figures`).
pub fn draw_run_with(
    dir: &Path,
    signals: &[SignalRow],
    timing: &TimingTable,
    reference_path: Option<&[[f64; 2]]>,
    fault_free: Option<&[SignalRow]>,
) -> anyhow::Result<(Vec<PathBuf>, Vec<String>)> {
    if signals.is_empty() {
        bail!("no cycles recorded: nothing to plot");
    }
    let runs = [("run".to_string(), signals)];
    let mut figs = vehicle_figures(&runs, reference_path, fault_free);
    for f in timing_figures(timing) {
        figs.push(Box::new(move || f));
    }
    draw_all(dir, figs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_runs_compared_are_two_distinguishable_lines() {
        let rows: Vec<SignalRow> = (0..10)
            .map(|k| SignalRow {
                t: k as f64 * 1e-3,
                yaw_rate: 0.1,
                ..Default::default()
            })
            .collect();
        let runs = [("a".to_string(), &rows[..]), ("b".to_string(), &rows[..])];
        let p = pair(&runs, "yaw", "rate", &|r| r.yaw_rate, None);
        let Content::Lines(s) = p.content else {
            panic!("a line panel")
        };
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].points, s[1].points, "the same data");
        assert_ne!(s[0].color, s[1].color);
        assert!(!s[0].dashed && s[1].dashed, "the second run is dashed");
    }

    #[test]
    fn a_fault_run_overlays_its_fault_free_run_and_a_fault_free_run_does_not() {
        let rows = |bias: f64| -> Vec<SignalRow> {
            (0..50)
                .map(|k| SignalRow {
                    t: k as f64 * 1e-3,
                    x: k as f64,
                    y: bias * k as f64,
                    yaw_rate: 0.1 + bias,
                    ..Default::default()
                })
                .collect()
        };
        let (faulted, clean) = (rows(0.01), rows(0.0));
        let runs = [("run".to_string(), &faulted[..])];
        let labels = |ff: Option<&[SignalRow]>| -> Vec<(String, Vec<Vec<String>>)> {
            vehicle_figures(&runs, None, ff)
                .into_iter()
                .map(|make| {
                    let f = make();
                    let panels = f
                        .panels
                        .iter()
                        .map(|p| match &p.content {
                            Content::Lines(s) => s.iter().map(|s| s.label.clone()).collect(),
                            _ => Vec::new(),
                        })
                        .collect();
                    (f.file, panels)
                })
                .collect()
        };
        let with = labels(Some(&clean));
        for (file, panels) in &with {
            let overlaid = panels
                .iter()
                .any(|p| p.iter().any(|l| l == FAULT_FREE_LABEL));
            assert_eq!(
                overlaid,
                FAULT_FREE_FIGURES.contains(&file.as_str()),
                "{file}: {panels:?}"
            );
        }
        for (file, panels) in labels(None) {
            assert!(
                !panels.iter().flatten().any(|l| l == FAULT_FREE_LABEL),
                "{file}"
            );
        }
        // The path figure adds the deviation from the fault-free run: y - y_ff, here 0.01 k.
        let path = vehicle_figures(&runs, None, Some(&clean))
            .into_iter()
            .map(|m| m())
            .find(|f| f.file == "path.png")
            .unwrap();
        assert_eq!(path.panels.len(), 2);
        assert!(path.panels[1].title.contains("fault-free run"));
        let Content::Lines(s) = &path.panels[1].content else {
            panic!("a line panel")
        };
        assert!((s[0].points[49].1 - 0.49).abs() < 1e-12);
        // A long run keeps every k-th row in memory: the deviation pairs rows by time.
        let every_third: Vec<SignalRow> = faulted.iter().step_by(3).copied().collect();
        let runs3 = [("run".to_string(), &every_third[..])];
        let path3 = vehicle_figures(&runs3, None, Some(&clean))
            .into_iter()
            .map(|m| m())
            .find(|f| f.file == "path.png")
            .unwrap();
        let Content::Lines(s3) = &path3.panels[1].content else {
            panic!("a line panel")
        };
        assert_eq!(s3[0].points.len(), every_third.len());
        for (p, r) in s3[0].points.iter().zip(&every_third) {
            assert_eq!(p.0, r.t);
            assert!((p.1 - r.y).abs() < 1e-12, "{p:?}");
        }
        // The fault-free run's path line is grey and dashed.
        let Content::Lines(s) = &path.panels[0].content else {
            panic!("a line panel")
        };
        let ff = s.iter().find(|s| s.label == FAULT_FREE_LABEL).unwrap();
        assert!(ff.dashed && ff.color == COLORS[FAULT_FREE_COLOR]);
    }

    #[test]
    fn series_are_decimated_to_the_same_points_as_the_full_series() {
        //! `ts` thins while it reads: it must pick exactly the points `decimate` picks from
        //! the whole series (spikes, NaN and flat stretches included), so figures are unchanged.
        let mut x = 0x9e37_79b9u32;
        for n in [1usize, 2, MAX_POINTS, MAX_POINTS + 1, 9_999, 60_001] {
            let rows: Vec<SignalRow> = (0..n)
                .map(|k| {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    let noise = (x % 1000) as f64 / 1000.0;
                    SignalRow {
                        t: k as f64 * 1e-3,
                        yaw_rate: match k % 997 {
                            0 => 50.0,                   // spike
                            1 => f64::NAN,               // bad sample
                            _ if k % 3000 < 500 => 0.25, // flat stretch
                            _ => (k as f64 * 1e-3).sin() + noise,
                        },
                        ..Default::default()
                    }
                })
                .collect();
            let f = |r: &SignalRow| r.yaw_rate * DEG;
            let full: Vec<(f64, f64)> = rows.iter().map(|r| (r.t, f(r))).collect();
            let want = decimate(full);
            let got = ts(&rows, f);
            assert_eq!(got.len(), want.len(), "n = {n}");
            for (g, w) in got.iter().zip(&want) {
                assert_eq!(g.0.to_bits(), w.0.to_bits(), "n = {n}");
                assert_eq!(g.1.to_bits(), w.1.to_bits(), "n = {n}");
            }
            // `line` decimates again: a thinned series must pass through untouched.
            assert!(got.len() <= MAX_POINTS, "n = {n}");
        }
    }
}
