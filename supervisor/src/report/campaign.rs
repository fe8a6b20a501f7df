//! A campaign's `summary.png`: detection latency and peak lateral deviation of every fault
//! run, pass green, fail red (`sbw campaign` draws it beside `results.csv`).

use plotters::prelude::*;
use std::path::Path;

/// One fault run of a campaign (the reference runs are left out), as the figure shows it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FaultRun {
    /// The variant's verdict against the campaign's pass criteria.
    pub pass: bool,
    /// Detection latency [cycles]; None = not detected.
    pub detection_latency_cycles: Option<u64>,
    /// Peak lateral deviation from the fault-free run [m].
    pub peak_lateral_deviation_m: Option<f64>,
}

/// `summary.png`: detection latency and peak lateral deviation per fault run (in the order
/// given), pass green, fail red.
pub fn draw_campaign_summary(path: &Path, faults: &[FaultRun]) -> anyhow::Result<()> {
    let err = |e: &dyn std::fmt::Debug| anyhow::anyhow!("{e:?}");
    let root = BitMapBackend::new(path, (1400, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(
            &format!(
                "campaign: {} fault runs, {} failed",
                faults.len(),
                faults.iter().filter(|r| !r.pass).count()
            ),
            ("sans-serif", 22),
        )
        .map_err(|e| err(&e))?;
    let (top_area, bottom) = root.split_vertically(440);
    let n = faults.len().max(1) as f64;
    let color = |r: &FaultRun| {
        if r.pass {
            RGBColor(0, 140, 60)
        } else {
            RGBColor(200, 30, 30)
        }
    };
    // Latency + 1 on a log axis (0 cycles = detected in the onset cycle); undetected faults
    // as crosses along the top edge so they stay visible.
    let lat: Vec<(f64, Option<f64>, RGBColor)> = faults
        .iter()
        .enumerate()
        .map(|(i, r)| {
            (
                i as f64,
                r.detection_latency_cycles.map(|c| c as f64 + 1.0),
                color(r),
            )
        })
        .collect();
    let top = lat.iter().filter_map(|p| p.1).fold(10.0, f64::max) * 3.0;
    let mut ch = ChartBuilder::on(&top_area)
        .caption(
            "detection latency + 1 [cycles] (1 = detected in the onset cycle; x at the top = not detected)",
            ("sans-serif", 16),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.5..n - 0.5, (0.8..top).log_scale())
        .map_err(|e| err(&e))?;
    ch.configure_mesh()
        .x_desc("variant")
        .draw()
        .map_err(|e| err(&e))?;
    ch.draw_series(
        lat.iter()
            .filter_map(|(x, y, c)| y.map(|y| Circle::new((*x, y), 3, c.filled()))),
    )
    .map_err(|e| err(&e))?;
    ch.draw_series(
        lat.iter()
            .filter(|p| p.1.is_none())
            .map(|(x, _, c)| Cross::new((*x, top / 1.3), 4, c.stroke_width(2))),
    )
    .map_err(|e| err(&e))?;
    let dev: Vec<(f64, f64, RGBColor)> = faults
        .iter()
        .enumerate()
        .filter_map(|(i, r)| {
            r.peak_lateral_deviation_m
                .filter(|d| d.is_finite())
                .map(|d| (i as f64, d, color(r)))
        })
        .collect();
    let dev_max = dev.iter().map(|p| p.1).fold(0.01, f64::max) * 1.1;
    let mut ch = ChartBuilder::on(&bottom)
        .caption(
            "peak lateral deviation from the fault-free run [m]",
            ("sans-serif", 16),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.5..n - 0.5, 0.0..dev_max)
        .map_err(|e| err(&e))?;
    ch.configure_mesh()
        .x_desc("variant")
        .y_label_formatter(&|v| super::numbers::tick_label(*v, 0.0, dev_max))
        .draw()
        .map_err(|e| err(&e))?;
    ch.draw_series(
        dev.iter()
            .map(|(x, y, c)| Circle::new((*x, *y), 3, c.filled())),
    )
    .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
