//! SVG plots of an [`AnalysisReport`] (plotters' SVG backend, as `crate::plot`): transmissibility curves
//! per block, the spectrum of each spectrum step, and the force responses of the current steps (an
//! overlay of all kept traces plus a few representative steps with the 90 % point marked).

use std::path::{Path, PathBuf};

use anyhow::Context;
use plotters::prelude::*;

use super::report::{AnalysisReport, Curve, CurvePoint, ResponseResult, Spectrum, StepReport};

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

/// Representative current steps plotted on their own, at most.
const SINGLE_RESPONSES: usize = 4;

/// Write every plot the report has material for into `dir` (created if missing); returns the files.
pub fn write_plots(rep: &AnalysisReport, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut files = Vec::new();
    let mut blocks: Vec<&str> = Vec::new();
    for c in &rep.curves {
        if !blocks.contains(&c.block.as_str()) {
            blocks.push(&c.block);
        }
    }
    for b in blocks {
        let curves: Vec<&Curve> = rep.curves.iter().filter(|c| c.block == b).collect();
        let path = dir.join(format!("transmissibility-{}.svg", slug(b)));
        transmissibility(rep, b, &curves, &path).with_context(|| format!("plotting {}", path.display()))?;
        files.push(path);
    }
    for st in &rep.steps {
        if let Some(sp) = st.sine.as_ref().and_then(|x| x.spectrum.as_ref()) {
            let path = dir.join(format!("spectrum-step{}.svg", st.index));
            spectrum(st, sp, &path).with_context(|| format!("plotting {}", path.display()))?;
            files.push(path);
        }
    }
    let responses: Vec<(&StepReport, &ResponseResult)> = rep
        .steps
        .iter()
        .filter_map(|s| s.current_step.as_ref().filter(|r| !r.trace.is_empty()).map(|r| (s, r)))
        .collect();
    if !responses.is_empty() {
        let path = dir.join("response-overlay.svg");
        overlay(&responses, &path).with_context(|| format!("plotting {}", path.display()))?;
        files.push(path);
        for (st, r) in representative(&responses) {
            let path = dir.join(format!("response-step{}.svg", st.index));
            single_response(st, r, &path).with_context(|| format!("plotting {}", path.display()))?;
            files.push(path);
        }
    }
    Ok(files)
}

/// A file-name-safe form of a block name.
fn slug(s: &str) -> String {
    let t: String = s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect();
    if t.is_empty() {
        "log".into()
    } else {
        t
    }
}

fn transmissibility(rep: &AnalysisReport, block: &str, curves: &[&Curve], path: &Path) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (1000, 800)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(400);
    let title = format!(
        "{block}: {} damper, f_n = {} Hz; lines: synchronous average, o: raw Max-Max, dashed: averaging, x: not periodic",
        rep.damper.as_deref().unwrap_or("?"),
        rep.natural_freq_hz.map_or("?".into(), |f| format!("{f:.3}"))
    );
    // The synchronous average where it exists (noise-free Max-Max), the raw figure otherwise.
    let eta = |p: &CurvePoint| if p.eta_sync.is_finite() { p.eta_sync } else { p.eta };
    let lambda = |p: &CurvePoint| if p.lambda_sync.is_finite() { p.lambda_sync } else { p.lambda };
    curve_panel(&top, curves, &title, "eta (Max-Max)", [eta, |p| p.eta], |p| p.predicted_eta)?;
    curve_panel(&bottom, curves, "", "lambda (Max-Max)", [lambda, |p| p.lambda], |p| p.predicted_lambda)?;
    root.present()?;
    Ok(())
}

type Get = fn(&CurvePoint) -> f64;
type GetPred = fn(&CurvePoint) -> Option<f64>;

fn curve_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    curves: &[&Curve],
    title: &str,
    ylabel: &str,
    [get, raw]: [Get; 2],
    pred: GetPred,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let (mut r0, mut r1, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    for p in curves.iter().flat_map(|c| c.points.iter()) {
        if p.r.is_finite() {
            r0 = r0.min(p.r);
            r1 = r1.max(p.r);
        }
        for v in [get(p), raw(p), pred(p).unwrap_or(0.0)] {
            if v.is_finite() {
                ymax = ymax.max(v);
            }
        }
    }
    if !(r0.is_finite() && r1.is_finite()) {
        anyhow::bail!("no finite points to plot");
    }
    if r1 <= r0 {
        r1 = r0 + 1.0;
    }
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(r0..r1, 0.0..(ymax * 1.1).max(1e-9))?;
    chart.configure_mesh().x_desc("r = f / f_n").y_desc(ylabel).draw()?;
    let shades = curve_colours(curves);
    for (c, &col) in curves.iter().zip(shades.iter()) {
        let name = format!("{}, {} A", crate::experiment::law_label(&c.params), c.i_max_a);
        let pts: Vec<(f64, f64)> = c.points.iter().map(|p| (p.r, get(p))).filter(|p| p.1.is_finite()).collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 2, col.filled())))?;
        chart.draw_series(
            c.points.iter().map(|p| (p.r, raw(p))).filter(|p| p.1.is_finite()).map(|p| Circle::new(p, 4, col)),
        )?;
        chart.draw_series(
            c.points.iter().filter(|p| p.nonsync_flag).map(|p| Cross::new((p.r, get(p)), 6, col.stroke_width(2))),
        )?;
        if c.points.iter().all(|p| pred(p).is_some()) {
            let pp: Vec<(f64, f64)> = c.points.iter().map(|p| (p.r, pred(p).unwrap_or(0.0))).collect();
            chart
                .draw_series(DashedLineSeries::new(pp, 6, 4, col.stroke_width(1)))?
                .label(format!("{name} (averaging)"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(1)));
        }
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 11))
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .draw()?;
    Ok(())
}

/// One hue per law (with its parameters), darker for a higher maximum current, so a plan with many
/// laws and currents stays readable.
fn curve_colours(curves: &[&Curve]) -> Vec<RGBColor> {
    let laws: Vec<String> = curves.iter().map(|c| crate::experiment::law_label(&c.params)).collect();
    let mut distinct: Vec<&String> = Vec::new();
    for l in &laws {
        if !distinct.contains(&l) {
            distinct.push(l);
        }
    }
    curves
        .iter()
        .zip(laws.iter())
        .map(|(c, l)| {
            let hue = COLORS[distinct.iter().position(|d| *d == l).unwrap_or(0) % COLORS.len()];
            let mut currents: Vec<f64> =
                curves.iter().zip(laws.iter()).filter(|(_, m)| *m == l).map(|(d, _)| d.i_max_a).collect();
            currents.sort_by(f64::total_cmp);
            currents.dedup();
            let rank = currents.iter().position(|&i| i == c.i_max_a).unwrap_or(0);
            // The lowest current is mixed 60 % towards white, the highest not at all.
            let light = if currents.len() > 1 { 0.6 * (1.0 - rank as f64 / (currents.len() - 1) as f64) } else { 0.0 };
            let mix = |v: u8| (v as f64 + (255.0 - v as f64) * light).round() as u8;
            RGBColor(mix(hue.0), mix(hue.1), mix(hue.2))
        })
        .collect()
}

fn spectrum(st: &StepReport, sp: &Spectrum, path: &Path) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (1000, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let pts: Vec<(f64, f64)> = sp.curve.iter().copied().filter(|p| p.0 > 0.0 && p.1 > 0.0).collect();
    let (Some(fmax), Some(amax)) = (pts.iter().map(|p| p.0).reduce(f64::max), pts.iter().map(|p| p.1).reduce(f64::max))
    else {
        anyhow::bail!("empty spectrum");
    };
    let amin = (amax * 1e-6).max(pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min));
    let f_exc = st.sine.as_ref().map_or(f64::NAN, |x| x.freq_hz);
    let title = format!(
        "step {}: {}; x'' spectrum (Hann, {} samples), h3/h1 = {:.4}",
        st.index, st.label, sp.samples, sp.h3_over_h1
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..fmax, (amin..amax * 2.0).log_scale())?;
    chart.configure_mesh().x_desc("frequency, Hz").y_desc("amplitude of x'', m/s^2").draw()?;
    if f_exc.is_finite() {
        for k in 1..=10 {
            let f = k as f64 * f_exc;
            if f <= fmax {
                let c = if k % 2 == 1 { RGBColor(200, 120, 120) } else { RGBColor(200, 200, 200) };
                chart.draw_series(DashedLineSeries::new(vec![(f, amin), (f, amax * 2.0)], 4, 4, c.stroke_width(1)))?;
            }
        }
    }
    chart.draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1.max(amin))), COLORS[0].stroke_width(1)))?;
    root.present()?;
    Ok(())
}

/// First rising, first falling, then the slowest of each, without repeats.
fn representative<'a>(rs: &[(&'a StepReport, &'a ResponseResult)]) -> Vec<(&'a StepReport, &'a ResponseResult)> {
    let mut pick: Vec<(&StepReport, &ResponseResult)> = Vec::new();
    let mut add = |c: Option<&(&'a StepReport, &'a ResponseResult)>| {
        if let Some(&c) = c {
            if !pick.iter().any(|p| p.0.index == c.0.index) && pick.len() < SINGLE_RESPONSES {
                pick.push(c);
            }
        }
    };
    add(rs.iter().find(|r| r.1.rising));
    add(rs.iter().find(|r| !r.1.rising));
    add(rs.iter().filter(|r| r.1.rising).max_by(|a, b| a.1.t90_ms.total_cmp(&b.1.t90_ms)));
    add(rs.iter().filter(|r| !r.1.rising).max_by(|a, b| a.1.t90_ms.total_cmp(&b.1.t90_ms)));
    pick
}

fn overlay(rs: &[(&StepReport, &ResponseResult)], path: &Path) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (1000, 800)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(400);
    for (area, rising) in [(&top, true), (&bottom, false)] {
        let set: Vec<&(&StepReport, &ResponseResult)> = rs.iter().filter(|r| r.1.rising == rising).collect();
        let tmax = set.iter().map(|r| r.1.f1_window_ms[1]).fold(10.0, f64::max);
        let title = format!(
            "{} current steps ({}): (F - F0) / (F1 - F0); dots: 90 % points",
            if rising { "rising" } else { "falling" },
            set.len()
        );
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(-10.0..tmax.min(100.0), -0.2..1.3)?;
        chart.configure_mesh().x_desc("t after the step, ms").y_desc("normalised force").draw()?;
        chart.draw_series(DashedLineSeries::new(vec![(-10.0, 0.9), (tmax, 0.9)], 6, 4, BLACK.stroke_width(1)))?;
        for (i, (_, r)) in set.iter().enumerate() {
            let col = COLORS[i % COLORS.len()].mix(0.5);
            let d = r.f1_n - r.f0_n;
            let pts = r.trace.iter().map(|&(t, f)| (t, (f - r.f0_n) / d));
            chart.draw_series(LineSeries::new(pts, col.stroke_width(1)))?;
            chart.draw_series(std::iter::once(Circle::new((r.t90_ms, 0.9), 3, BLACK.filled())))?;
        }
    }
    root.present()?;
    Ok(())
}

fn single_response(st: &StepReport, r: &ResponseResult, path: &Path) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (1000, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let (mut lo, mut hi) = (r.f0_n.min(r.f1_n), r.f0_n.max(r.f1_n));
    for &(_, f) in &r.trace {
        lo = lo.min(f);
        hi = hi.max(f);
    }
    let pad = 0.1 * (hi - lo).max(1e-6);
    let (t0, t1) = (r.f0_window_ms[0].min(-5.0), r.f1_window_ms[1]);
    let title = format!("step {}: {}; t90 = {:.3} ms", st.index, st.label, r.t90_ms);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))?;
    chart.configure_mesh().x_desc("t after the step, ms").y_desc("damper force, N").draw()?;
    chart.draw_series(LineSeries::new(r.trace.iter().copied(), COLORS[0].stroke_width(1)))?;
    chart.draw_series(r.trace.iter().map(|&p| Circle::new(p, 2, COLORS[0].filled())))?;
    let level = r.f0_n + 0.9 * (r.f1_n - r.f0_n);
    let hline = |y: f64, a: f64, b: f64| DashedLineSeries::new(vec![(a, y), (b, y)], 6, 4, BLACK.stroke_width(1));
    chart.draw_series(hline(r.f0_n, r.f0_window_ms[0], r.f0_window_ms[1]))?;
    chart.draw_series(hline(r.f1_n, r.f1_window_ms[0], r.f1_window_ms[1]))?;
    chart.draw_series(hline(level, t0, t1))?;
    chart.draw_series(std::iter::once(Cross::new((r.t90_ms, level), 8, COLORS[1].stroke_width(2))))?;
    root.present()?;
    Ok(())
}
