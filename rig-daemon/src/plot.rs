//! SVG plots of sweeps: eta and lambda against r, one colour per law, the averaging prediction dashed.
//!
//! SVG (plotters' SVG backend) needs no fonts or native libraries on the machine, opens in any browser,
//! and drops into reports as it is.

use std::path::Path;

use plotters::prelude::*;

use crate::sweep::SweepResult;

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// Write a two-panel SVG (eta and lambda versus r) of `res` to `path`.
pub fn plot_sweep(res: &SweepResult, path: &Path) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (1000, 800)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(400);
    let title = format!(
        "{} damper, Y = {} mm, f_n = {:.2} Hz, signs from {:?}; dashed: averaging, x: not periodic",
        res.damper,
        res.amplitude_m * 1e3,
        res.natural_freq_hz,
        res.signs
    );
    panel(&top, res, &title, "eta (Max-Max)", |p| p.eta, |p| p.predicted_eta)?;
    panel(&bottom, res, "", "lambda (Max-Max)", |p| p.lambda, |p| p.predicted_lambda)?;
    root.present()?;
    Ok(())
}

type Getter = fn(&crate::sweep::PointResult) -> f64;
type PredGetter = fn(&crate::sweep::PointResult) -> Option<f64>;

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    res: &SweepResult,
    title: &str,
    ylabel: &str,
    get: Getter,
    pred: PredGetter,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let all = res.laws.iter().flat_map(|l| l.points.iter());
    let (mut rmin, mut rmax, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    for p in all {
        rmin = rmin.min(p.r);
        rmax = rmax.max(p.r);
        ymax = ymax.max(get(p)).max(pred(p).unwrap_or(0.0));
    }
    if !(rmin.is_finite() && rmax.is_finite()) {
        anyhow::bail!("nothing to plot: the sweep has no points");
    }
    if rmax <= rmin {
        rmax = rmin + 1.0;
    }
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(rmin..rmax, 0.0..(ymax * 1.1).max(1e-9))?;
    chart.configure_mesh().x_desc("r = w / w_n").y_desc(ylabel).draw()?;
    for (i, law) in res.laws.iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        chart
            .draw_series(LineSeries::new(law.points.iter().map(|p| (p.r, get(p))), c.stroke_width(2)))?
            .label(format!("{} (sim)", law.law))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart.draw_series(
            law.points.iter().filter(|p| p.nonsync_flag).map(|p| Cross::new((p.r, get(p)), 5, c.stroke_width(2))),
        )?;
        if law.points.iter().all(|p| pred(p).is_some()) {
            let pts: Vec<(f64, f64)> = law.points.iter().map(|p| (p.r, pred(p).unwrap_or(0.0))).collect();
            chart
                .draw_series(DashedLineSeries::new(pts, 6, 4, c.stroke_width(1)))?
                .label(format!("{} (averaging)", law.law))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(1)));
        }
    }
    chart.configure_series_labels().border_style(BLACK).background_style(WHITE.mix(0.8)).draw()?;
    Ok(())
}
