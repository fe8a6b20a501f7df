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

/// The y of the "not detected" line on the latency axis (above every detected latency).
fn undetected_y(faults: &[FaultRun]) -> f64 {
    let top = faults
        .iter()
        .filter_map(|r| r.detection_latency_cycles)
        .map(|c| c as f64 + 1.0)
        .fold(10.0, f64::max);
    top * 2.0
}

/// `summary.png`: detection latency and peak lateral deviation per fault run (in the order
/// given, labelled with their ids), pass green, fail red, with a legend.
pub fn draw_campaign_summary(path: &Path, faults: &[FaultRun]) -> anyhow::Result<()> {
    let err = |e: &dyn std::fmt::Debug| anyhow::anyhow!("{e:?}");
    let root = BitMapBackend::new(path, (1400, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(
            &format!(
                "campaign: {} fault runs, {} failed (green = passed, red = failed)",
                faults.len(),
                faults.iter().filter(|r| !r.pass).count()
            ),
            ("sans-serif", 22),
        )
        .map_err(|e| err(&e))?;
    let (top_area, bottom) = root.split_vertically(440);
    let n = faults.len().max(1) as f64;
    let color = |r: &FaultRun| if r.pass { PASS } else { FAIL };
    let x_labels = faults.len().clamp(1, MAX_X_LABELS);
    let x_desc = "variant id (the id column of report.html's table)";
    // Latency + 1 on a log axis (0 cycles = detected in the onset cycle); undetected faults
    // as crosses on a line of their own, named "not detected", above every latency.
    let nd = undetected_y(faults);
    let top = nd * 2.0;
    let mut ch = ChartBuilder::on(&top_area)
        .caption(
            "detection latency plus one, in control cycles (1 = detected in the onset cycle)",
            ("sans-serif", 16),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..n - 0.5, (0.8..top).log_scale())
        .map_err(|e| err(&e))?;
    ch.configure_mesh()
        .x_desc(x_desc)
        .y_desc("latency + 1 (cycles, log scale)")
        .x_labels(x_labels)
        .x_label_formatter(&|v| x_label(faults, *v))
        .draw()
        .map_err(|e| err(&e))?;
    ch.draw_series(LineSeries::new(
        [(-0.5, nd), (n - 0.5, nd)],
        RGBColor(90, 90, 90).stroke_width(2),
    ))
    .map_err(|e| err(&e))?;
    ch.draw_series(std::iter::once(Text::new(
        "not detected (this line)",
        (-0.45, nd * 1.15),
        ("sans-serif", 15).into_font().color(&BLACK),
    )))
    .map_err(|e| err(&e))?;
    for (pass, name) in [(true, "passed"), (false, "failed")] {
        let c = if pass { PASS } else { FAIL };
        ch.draw_series(faults.iter().enumerate().filter_map(|(i, r)| {
            (r.pass == pass)
                .then_some(r.detection_latency_cycles)
                .flatten()
                .map(|l| Circle::new((i as f64, l as f64 + 1.0), 3, c.filled()))
        }))
        .map_err(|e| err(&e))?
        .label(format!("{name}, detected"))
        .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
    }
    for (pass, name) in [(true, "passed"), (false, "failed")] {
        let c = if pass { PASS } else { FAIL };
        ch.draw_series(
            faults
                .iter()
                .enumerate()
                .filter(|(_, r)| r.pass == pass && r.detection_latency_cycles.is_none())
                .map(|(i, _)| Cross::new((i as f64, nd), 4, c.stroke_width(2))),
        )
        .map_err(|e| err(&e))?
        .label(format!("{name}, not detected"))
        .legend(move |(x, y)| Cross::new((x + 10, y), 4, c.stroke_width(2)));
    }
    ch.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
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
        .y_label_area_size(70)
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
    for (pass, name) in [(true, "passed"), (false, "failed")] {
        let c = if pass { PASS } else { FAIL };
        ch.draw_series(
            dev.iter()
                .filter(|p| (p.2 == PASS) == pass)
                .map(|(x, y, c)| Circle::new((*x, *y), 3, c.filled())),
        )
        .map_err(|e| err(&e))?
        .label(name)
        .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
    }
    ch.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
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
    fn the_not_detected_line_is_above_every_latency() {
        let f = [run(0, Some(999)), run(1, None)];
        assert!(undetected_y(&f) > 1000.0);
        assert!(undetected_y(&[]) > 1.0);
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
