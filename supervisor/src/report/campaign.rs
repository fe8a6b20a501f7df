//! A campaign's `summary.png`: detection latency and peak lateral deviation of every fault
//! run, pass green, fail red (`sbw campaign` draws it beside `results.csv`).

use plotters::prelude::*;
use std::path::Path;

/// One fault run of a campaign (the reference runs are left out), as the figure shows it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FaultRun {
    /// The variant's row id in results.csv (the x axis labels; report.html's table is the key).
    pub id: usize,
    /// The variant's verdict against the campaign's pass criteria.
    pub pass: bool,
    /// Detection latency [cycles]; None = not detected.
    pub detection_latency_cycles: Option<u64>,
    /// Peak lateral deviation from the fault-free run [m].
    pub peak_lateral_deviation_m: Option<f64>,
}

const PASS: RGBColor = RGBColor(0, 140, 60);
const FAIL: RGBColor = RGBColor(200, 30, 30);
/// Most x labels drawn: a label per run up to this, else every k-th.
const MAX_X_LABELS: usize = 40;

/// The x label at position `v`: the id of the run drawn there, nothing between runs.
fn x_label(faults: &[FaultRun], v: f64) -> String {
    let i = v.round();
    if (v - i).abs() > 1e-6 || i < 0.0 {
        return String::new();
    }
    faults
        .get(i as usize)
        .map_or(String::new(), |r| r.id.to_string())
}

/// The top of the latency axis: above every detected latency + 1, at least 10.
fn latency_top(faults: &[FaultRun]) -> f64 {
    faults
        .iter()
        .filter_map(|r| r.detection_latency_cycles)
        .map(|c| c as f64 + 1.0)
        .fold(10.0, f64::max)
        * 1.5
}

/// `summary.png`: detection latency and peak lateral deviation per fault run (in the order
/// given, labelled with their ids), pass green, fail red, with a legend. Undetected faults
/// are crosses in a strip of their own named "not detected", apart from the latency axis,
/// so they never read as a latency.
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
    let (legend, rest) = root.split_vertically(30);
    draw_legend(&legend).map_err(|e| err(&e))?;
    let (top_area, bottom) = rest.split_vertically(440);
    let (strip, lat_area) = top_area.split_vertically(80);
    let n = faults.len().max(1) as f64;
    let color = |r: &FaultRun| if r.pass { PASS } else { FAIL };
    let x_labels = faults.len().clamp(1, MAX_X_LABELS);
    let x_desc = "variant id (the id column of report.html's table)";
    // The strip: one row, its only label "not detected".
    let mut ch = ChartBuilder::on(&strip)
        .caption(
            "detection latency plus one, in control cycles (1 = detected in the onset cycle)",
            ("sans-serif", 16),
        )
        .margin_left(10)
        .margin_right(10)
        .margin_top(5)
        .x_label_area_size(0)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(-0.5..n - 0.5, 0i32..2i32)
        .map_err(|e| err(&e))?;
    ch.configure_mesh()
        .disable_x_mesh()
        .disable_y_mesh()
        .disable_x_axis()
        .x_labels(0)
        .y_labels(3)
        .y_label_style(("sans-serif", 15))
        .y_label_formatter(&|v| {
            if *v == 1 {
                "not detected".into()
            } else {
                String::new()
            }
        })
        .draw()
        .map_err(|e| err(&e))?;
    ch.draw_series(std::iter::once(Rectangle::new(
        [(-0.5, 0), (n - 0.5, 2)],
        RGBColor(242, 242, 242).filled(),
    )))
    .map_err(|e| err(&e))?;
    ch.draw_series(
        faults
            .iter()
            .enumerate()
            .filter(|(_, r)| r.detection_latency_cycles.is_none())
            .map(|(i, r)| Cross::new((i as f64, 1), 5, color(r).stroke_width(2))),
    )
    .map_err(|e| err(&e))?;
    // Latency + 1 on a log axis (0 cycles = detected in the onset cycle).
    let top = latency_top(faults);
    let mut ch = ChartBuilder::on(&lat_area)
        .margin_left(10)
        .margin_right(10)
        .margin_bottom(10)
        .x_label_area_size(40)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(-0.5..n - 0.5, (0.8..top).log_scale())
        .map_err(|e| err(&e))?;
    ch.configure_mesh()
        .x_desc(x_desc)
        .y_desc("latency + 1 (cycles, log scale)")
        .x_labels(x_labels)
        .x_label_formatter(&|v| x_label(faults, *v))
        .draw()
        .map_err(|e| err(&e))?;
    ch.draw_series(faults.iter().enumerate().filter_map(|(i, r)| {
        r.detection_latency_cycles
            .map(|l| Circle::new((i as f64, l as f64 + 1.0), 3, color(r).filled()))
    }))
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
            "peak lateral deviation from the fault-free reference run, in metres",
            ("sans-serif", 16),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(-0.5..n - 0.5, 0.0..dev_max)
        .map_err(|e| err(&e))?;
    ch.configure_mesh()
        .x_desc(x_desc)
        .y_desc("deviation (metres)")
        .x_labels(x_labels)
        .x_label_formatter(&|v| x_label(faults, *v))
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

/// Width of the y label areas, the same in every panel so their x axes line up [px].
const Y_LABEL_AREA: u32 = 110;

/// The legend row under the title: the colours and the marks.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let font = ("sans-serif", 15).into_font().color(&BLACK);
    let y = 15;
    let mut x = 120;
    for (c, text) in [(PASS, "passed"), (FAIL, "failed")] {
        area.draw(&Circle::new((x, y), 5, c.filled()))?;
        area.draw(&Text::new(text, (x + 12, y - 8), font.clone()))?;
        x += 110;
    }
    area.draw(&Cross::new((x, y), 5, BLACK.stroke_width(2)))?;
    area.draw(&Text::new(
        "a fault never detected (in the pass or fail colour)",
        (x + 12, y - 8),
        font.clone(),
    ))?;
    area.draw(&Text::new(
        "x axis: each fault run at its variant id; reference runs left out",
        (x + 430, y - 8),
        font,
    ))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(id: usize, latency: Option<u64>) -> FaultRun {
        FaultRun {
            id,
            pass: latency.is_some(),
            detection_latency_cycles: latency,
            peak_lateral_deviation_m: Some(0.1),
        }
    }

    #[test]
    fn x_labels_are_the_runs_ids_and_nothing_between_them() {
        let f = [run(3, Some(1)), run(7, None), run(12, Some(900))];
        assert_eq!(x_label(&f, 0.0), "3");
        assert_eq!(x_label(&f, 1.0 + 1e-9), "7");
        assert_eq!(x_label(&f, 2.0), "12");
        assert_eq!(x_label(&f, 0.5), "");
        assert_eq!(x_label(&f, -1.0), "");
        assert_eq!(x_label(&f, 3.0), "");
    }

    #[test]
    fn the_latency_axis_holds_every_detected_latency() {
        let f = [run(0, Some(999)), run(1, None)];
        assert!(latency_top(&f) > 1000.0);
        assert!(latency_top(&[]) >= 10.0);
    }

    #[test]
    fn the_figure_is_drawn_for_many_runs_and_for_none() {
        let dir = tempfile::tempdir().unwrap();
        let many: Vec<FaultRun> = (0..300)
            .map(|i| run(i + 2, (i % 3 != 0).then_some(i as u64)))
            .collect();
        for (k, f) in [many.as_slice(), &[]].into_iter().enumerate() {
            let p = dir.path().join(format!("s{k}.png"));
            draw_campaign_summary(&p, f).unwrap();
            assert!(std::fs::metadata(&p).unwrap().len() > 1000);
        }
    }
}
