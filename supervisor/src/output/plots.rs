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
//! and `metrics.csv` with the runs' metrics side by side, written to `RUN_A/plots/compare/`
//! unless another directory is given ([`plot_command_to`]).
//!
//! Drawing is slow in unoptimised builds (about 1 s per figure): the workspace should build
//! plotters and the PNG encoder with `opt-level = 3` even in the dev profile.

use super::metrics::path_y_at;
use super::rows::{read_signals_csv, read_timing_csv, SignalRow, TimingRow, TIMING_PARTICIPANTS};
use anyhow::{bail, Context};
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
        let first = (chunk[0].t, f(&chunk[0]));
        let (mut lo, mut hi) = ((0, first), (0, first));
        for (i, r) in chunk.iter().enumerate().skip(1) {
            let v = f(r);
            if v < lo.1 .1 {
                lo = (i, (r.t, v));
            }
            if v > hi.1 .1 {
                hi = (i, (r.t, v));
            }
        }
        let (a, b) = if lo.0 <= hi.0 { (lo, hi) } else { (hi, lo) };
        out.push(a.1);
        if b.0 != a.0 {
            out.push(b.1);
        }
    }
    out
}

/// The vehicle figures of one or several runs. With one run, references are drawn dashed;
/// with several, one colour per run.
fn vehicle_figures(
    runs: &[(String, &[SignalRow])],
    reference_path: Option<&[[f64; 2]]>,
) -> Vec<Figure> {
    let single = runs.len() == 1;
    let t = "t [s]";
    // (actual, reference) pairs per run.
    let pair = |title: &str,
                y: &str,
                f: &dyn Fn(&SignalRow) -> f64,
                fref: Option<&dyn Fn(&SignalRow) -> f64>| {
        let mut s = Vec::new();
        for (i, (name, rows)) in runs.iter().enumerate() {
            if single {
                s.push(line("actual", 0, false, ts(rows, f)));
                if let Some(fr) = fref {
                    s.push(line("reference", 1, true, ts(rows, fr)));
                }
            } else {
                s.push(line(name, i, false, ts(rows, f)));
            }
        }
        panel(title, t, y, s)
    };
    let mut figs = vec![
        fig(
            "driver_torque.png",
            "Driver torque (paper Fig. 17)",
            1,
            vec![pair(
                "driver torque",
                "torque [N m]",
                &|r| r.driver_torque,
                None,
            )],
        ),
        fig(
            "steer_wheel_angle.png",
            "Steering-wheel angle",
            1,
            vec![pair(
                "steering-wheel angle",
                "angle [deg]",
                &|r| r.steer_wheel_angle * DEG,
                Some(&|r| r.steer_wheel_angle_ref * DEG),
            )],
        ),
        fig(
            "yaw_rate.png",
            "Yaw rate (paper Figs 18-19)",
            1,
            vec![pair(
                "yaw rate",
                "yaw rate [deg/s]",
                &|r| r.yaw_rate * DEG,
                Some(&|r| r.yaw_rate_ref * DEG),
            )],
        ),
        fig(
            "lateral_accel.png",
            "Lateral acceleration (paper Fig. 20)",
            1,
            vec![pair("lateral acceleration", "ay [m/s^2]", &|r| r.ay, None)],
        ),
        fig(
            "afs_correction.png",
            "AFS correction (paper Fig. 22)",
            1,
            vec![pair(
                "AFS correction delta_c",
                "angle [deg]",
                &|r| r.afs_correction * DEG,
                None,
            )],
        ),
        fig(
            "road_wheel_angle.png",
            "Road-wheel angle (paper Fig. 23)",
            1,
            vec![pair(
                "road-wheel angle",
                "angle [deg]",
                &|r| r.road_wheel_angle * DEG,
                Some(&|r| r.road_wheel_angle_ref * DEG),
            )],
        ),
        fig(
            "motor_torques.png",
            "Motor torques (paper Figs 24-25)",
            1,
            vec![
                pair(
                    "steering-wheel motor",
                    "torque [N m]",
                    &|r| r.sw_motor_torque,
                    None,
                ),
                pair(
                    "front-wheel motor",
                    "torque [N m]",
                    &|r| r.fw_motor_torque,
                    None,
                ),
            ],
        ),
        fig(
            "tracking_errors.png",
            "Tracking errors (actual - reference)",
            1,
            vec![
                pair(
                    "yaw rate error",
                    "[deg/s]",
                    &|r| (r.yaw_rate - r.yaw_rate_ref) * DEG,
                    None,
                ),
                pair(
                    "steering-wheel angle error",
                    "[deg]",
                    &|r| (r.steer_wheel_angle - r.steer_wheel_angle_ref) * DEG,
                    None,
                ),
                pair(
                    "road-wheel angle error",
                    "[deg]",
                    &|r| (r.road_wheel_angle - r.road_wheel_angle_ref) * DEG,
                    None,
                ),
            ],
        ),
        fig(
            "roll_and_state.png",
            "Roll angle and ECU state",
            1,
            vec![
                pair(
                    "roll angle (positive outward)",
                    "roll [deg]",
                    &|r| r.roll * DEG,
                    None,
                ),
                {
                    let mut p = pair("ECU state (see docs/faults.md)", "", &|r| r.ecu_state, None);
                    p.state_axis = true;
                    p
                },
            ],
        ),
    ];
    // Motor voltages: commanded solid, applied dashed.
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
    figs.push(fig(
        "motor_voltages.png",
        "Motor voltages",
        1,
        vec![
            panel("steering-wheel motor v_s", t, "[V]", vs),
            panel("front-wheel motor v_w", t, "[V]", vw),
        ],
    ));
    // Path.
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
    if let (Some(p), Some((_, rows))) = (reference_path.filter(|p| !p.is_empty()), runs.first()) {
        // Sample the reference where the car was, so it spans the same x range.
        let pts = rows.iter().map(|r| (r.x, path_y_at(p, r.x))).collect();
        path.push(line("desired path", if single { 1 } else { 7 }, true, pts));
    }
    figs.push(fig(
        "path.png",
        "Path (paper Fig. 21)",
        1,
        vec![panel("path of the CG", "x [m]", "y [m]", path)],
    ));
    // Steering feel: driver torque against angle and against ay.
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
    figs.push(fig(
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
    ));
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
fn timing_figures(rows: &[TimingRow]) -> Vec<Figure> {
    let measured = rows
        .iter()
        .any(|r| (0..3).any(|i| r.wake_latency_us(i) > 0.0 || r.exec_us(i) > 0.0));
    if !measured {
        return Vec::new();
    }
    let host: Vec<f64> = rows.iter().map(|r| r.host_wake_latency_us).collect();
    let has_host = host.iter().any(|h| *h > 0.0);
    let mut wake = Vec::new();
    let mut exec = Vec::new();
    let mut tails = Vec::new();
    for (i, name) in TIMING_PARTICIPANTS.iter().enumerate() {
        let w: Vec<f64> = rows.iter().map(|r| r.wake_latency_us(i)).collect();
        let e: Vec<f64> = rows.iter().map(|r| r.exec_us(i)).collect();
        wake.push(hist_panel(name, &w, i));
        exec.push(hist_panel(name, &e, i));
        tails.push(Series {
            label: name.to_string(),
            color: COLORS[i],
            dashed: false,
            points: ccdf(&w),
        });
    }
    if has_host {
        wake.push(hist_panel("host baseline", &host, 7));
        tails.push(Series {
            label: "host baseline".into(),
            color: COLORS[7],
            dashed: true,
            points: ccdf(&host),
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
    vec![
        fig(
            "wake_latency_hist.png",
            "Wake latency (wake minus scheduled release)",
            2,
            wake,
        ),
        fig(
            "exec_time_hist.png",
            "Execution time (wake to output published); end-to-end: sensor publish to command at the plant",
            2,
            exec,
        ),
        fig(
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
        ),
    ]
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
    let mut ch = cb.build_cartesian_2d(x0..x1, y0..y1).map_err(err)?;
    let mut mesh = ch.configure_mesh();
    mesh.x_desc(p.x_label.as_str()).y_desc(p.y_label.as_str());
    if p.state_axis {
        mesh.y_labels(bus_types::EcuState::ALL.len() + 1)
            .y_label_formatter(&state_name);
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

fn draw_figure(dir: &Path, f: &Figure) -> anyhow::Result<PathBuf> {
    let path = dir.join(&f.file);
    let (w, h) = SIZE;
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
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
    write_png(&path, &rgb, SIZE)?;
    Ok(path)
}

/// Writes an 8-bit RGB image as PNG.
fn write_png(path: &Path, rgb: &[u8], size: (u32, u32)) -> anyhow::Result<()> {
    let bytes =
        encode_png(rgb, size).with_context(|| format!("cannot encode {}", path.display()))?;
    std::fs::write(path, bytes).with_context(|| format!("cannot write {}", path.display()))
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

/// Draws a list of figures into `dir`; a figure that fails is reported, the others drawn.
/// The figures are independent: they are drawn on up to [`PLOT_THREADS`] threads (each
/// loads the font once), results kept in the list's order.
fn draw_all(dir: &Path, figs: &[Figure]) -> anyhow::Result<(Vec<PathBuf>, Vec<String>)> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, PLOT_THREADS)
        .min(figs.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<Option<anyhow::Result<PathBuf>>> = (0..figs.len()).map(|_| None).collect();
    let work = || {
        let mut done = Vec::new();
        loop {
            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let Some(f) = figs.get(i) else { break };
            done.push((i, draw_figure(dir, f)));
        }
        done
    };
    let per_thread: Vec<Vec<(usize, anyhow::Result<PathBuf>)>> = std::thread::scope(|s| {
        let handles: Vec<_> = (1..threads).map(|_| s.spawn(work)).collect();
        let mut all = vec![work()];
        for h in handles {
            all.push(h.join().unwrap_or_default());
        }
        all
    });
    for (i, r) in per_thread.into_iter().flatten() {
        results[i] = Some(r);
    }
    let mut files = Vec::new();
    let mut warnings = Vec::new();
    for (f, r) in figs.iter().zip(results) {
        match r {
            Some(Ok(p)) => files.push(p),
            Some(Err(e)) => warnings.push(format!("{}: {e:#}", dir.join(&f.file).display())),
            None => warnings.push(format!(
                "{}: drawing thread failed",
                dir.join(&f.file).display()
            )),
        }
    }
    if files.is_empty() && !figs.is_empty() {
        bail!(
            "no plot could be drawn into {}: {}",
            dir.display(),
            warnings.join("; ")
        );
    }
    Ok((files, warnings))
}

/// Draws every figure of one run into `dir`; returns the files drawn and the figures that
/// failed.
pub fn draw_run(
    dir: &Path,
    signals: &[SignalRow],
    timing: &[TimingRow],
    reference_path: Option<&[[f64; 2]]>,
) -> anyhow::Result<(Vec<PathBuf>, Vec<String>)> {
    if signals.is_empty() {
        bail!("no cycles recorded: nothing to plot");
    }
    let mut figs = vehicle_figures(&[("run".into(), signals)], reference_path);
    figs.extend(timing_figures(timing));
    draw_all(dir, &figs)
}

/// Writes the driver's desired path next to the signals, so `sbw plot` can redraw it.
pub fn write_reference_path(run_dir: &Path, path: &[[f64; 2]]) -> anyhow::Result<()> {
    let mut s = String::from("x,y\n");
    for p in path {
        let mut b = Vec::new();
        super::rows::write_f64(&mut b, p[0]);
        b.push(b',');
        super::rows::write_f64(&mut b, p[1]);
        s.push_str(&String::from_utf8_lossy(&b));
        s.push('\n');
    }
    let f = run_dir.join(REFERENCE_PATH_FILE);
    std::fs::write(&f, s).with_context(|| format!("cannot write {}", f.display()))
}

/// File name of the driver's desired path in a run directory.
pub const REFERENCE_PATH_FILE: &str = "reference_path.csv";

fn read_reference_path(run_dir: &Path) -> anyhow::Result<Option<Vec<[f64; 2]>>> {
    let f = run_dir.join(REFERENCE_PATH_FILE);
    if !f.exists() {
        return Ok(None);
    }
    let text =
        std::fs::read_to_string(&f).with_context(|| format!("cannot read {}", f.display()))?;
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate().skip(1) {
        let mut it = l.split(',').map(|v| v.trim().parse::<f64>());
        match (it.next(), it.next()) {
            (Some(Ok(x)), Some(Ok(y))) => out.push([x, y]),
            _ => bail!("{}: line {}: expected two numbers x,y", f.display(), i + 1),
        }
    }
    Ok(Some(out))
}

/// Checks that `dir` is a run directory and reads its signals.
fn open_run(dir: &Path) -> anyhow::Result<Vec<SignalRow>> {
    if !dir.is_dir() {
        bail!("{}: no such run directory", dir.display());
    }
    let s = dir.join("signals.csv");
    if !s.is_file() {
        bail!(
            "{}: not a run directory of `sbw run` (it has no signals.csv)",
            dir.display()
        );
    }
    let rows = read_signals_csv(&s)?;
    if rows.is_empty() {
        bail!(
            "{}: signals.csv has no rows: nothing to plot",
            dir.display()
        );
    }
    Ok(rows)
}

/// `sbw plot RUN_DIR...`: one run redraws its `plots/`; several write overlays into
/// `RUN_A/plots/compare/`. Prints the directory written.
pub fn plot_command(runs: &[PathBuf]) -> anyhow::Result<()> {
    let dir = plot_command_to(runs, None)?;
    println!("{}", dir.display());
    Ok(())
}

/// As [`plot_command`], writing into `out` when given. Returns the directory written.
pub fn plot_command_to(runs: &[PathBuf], out: Option<&Path>) -> anyhow::Result<PathBuf> {
    match runs {
        [] => bail!("sbw plot: name at least one run directory"),
        [one] => {
            let signals = open_run(one)?;
            let tp = one.join("timing.csv");
            let timing = if tp.is_file() {
                read_timing_csv(&tp)?
            } else {
                Vec::new()
            };
            let refp = read_reference_path(one)?;
            let dir = out.map_or_else(|| one.join("plots"), Path::to_path_buf);
            let (_, warnings) = draw_run(&dir, &signals, &timing, refp.as_deref())?;
            for w in warnings {
                eprintln!("warning: {w}");
            }
            Ok(dir)
        }
        many => {
            let mut data = Vec::new();
            for d in many {
                let rows = open_run(d)?;
                data.push((run_label(d), rows));
            }
            // Legends name the scenario and mode when that tells the runs apart.
            let summaries: Vec<Option<serde_json::Value>> =
                many.iter().map(|d| read_summary(d)).collect();
            let names: Vec<Option<String>> = summaries
                .iter()
                .map(|s| {
                    let s = s.as_ref()?;
                    Some(format!(
                        "{} ({})",
                        s["scenario"].as_str()?,
                        s["mode"].as_str()?
                    ))
                })
                .collect();
            let unique = names.iter().all(Option::is_some)
                && names
                    .iter()
                    .collect::<std::collections::BTreeSet<_>>()
                    .len()
                    == names.len();
            if unique {
                for (d, n) in data.iter_mut().zip(&names) {
                    d.0 = n.clone().unwrap_or_default();
                }
            }
            let refp = read_reference_path(&many[0])?;
            let runs: Vec<(String, &[SignalRow])> = data
                .iter()
                .map(|(n, r)| (n.clone(), r.as_slice()))
                .collect();
            let figs = vehicle_figures(&runs, refp.as_deref());
            let dir = out.map_or_else(|| many[0].join("plots").join("compare"), Path::to_path_buf);
            let (_, warnings) = draw_all(&dir, &figs)?;
            for w in warnings {
                eprintln!("warning: {w}");
            }
            write_compare_metrics(&dir.join("metrics.csv"), many, &data, &summaries)?;
            Ok(dir)
        }
    }
}

fn read_summary(dir: &Path) -> Option<serde_json::Value> {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).ok()?).ok()
}

/// `compare/metrics.csv`: one row per run, the summary's metrics side by side (what the
/// paper's laden / unladen / conventional comparison quotes).
fn write_compare_metrics(
    path: &Path,
    dirs: &[PathBuf],
    data: &[(String, Vec<SignalRow>)],
    summaries: &[Option<serde_json::Value>],
) -> anyhow::Result<()> {
    let keys = super::metrics::Metrics::KEYS;
    let mut out = String::from("run,label,scenario,mode,result");
    for k in keys {
        out.push(',');
        out.push_str(k);
    }
    out.push('\n');
    for ((dir, (label, rows)), summary) in dirs.iter().zip(data).zip(summaries) {
        // Metrics from the summary when there is one, else recomputed from the signals.
        let metrics = match summary.as_ref().map(|s| &s["metrics"]) {
            Some(m) if m.is_object() => m.clone(),
            _ => super::metrics::Metrics::compute(rows, None).to_json(),
        };
        let field = |v: &serde_json::Value| match v {
            serde_json::Value::String(s) => s.replace(',', ";"),
            serde_json::Value::Null => String::new(),
            other => other.to_string(),
        };
        let sv = |k: &str| summary.as_ref().map_or(String::new(), |s| field(&s[k]));
        out.push_str(&format!(
            "{},{},{},{},{}",
            dir.display().to_string().replace(',', ";"),
            label.replace(',', ";"),
            sv("scenario"),
            sv("mode"),
            sv("result")
        ));
        for k in keys {
            out.push(',');
            out.push_str(&field(&metrics[*k]));
        }
        out.push('\n');
    }
    std::fs::write(path, out).with_context(|| format!("cannot write {}", path.display()))
}

/// Legend label of a run: its directory name.
fn run_label(dir: &Path) -> String {
    dir.file_name().map_or_else(
        || dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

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
