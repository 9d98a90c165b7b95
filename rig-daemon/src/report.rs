//! Terminal tables for sweeps and predictions.

use std::fmt::Write;

use crate::sweep::SweepResult;

/// A readable table of a sweep: one block per law, then the RMS summary.
pub fn sweep_table(res: &SweepResult) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "sweep: {}{} damper, f_n = {:.3} Hz, Y = {} mm, signs: {:?}, settle {} s, measure {} s, seed {}{}",
        if res.model == "quarter-car" { "quarter car, " } else { "" },
        res.damper,
        res.natural_freq_hz,
        res.amplitude_m * 1e3,
        res.signs,
        res.settle_s,
        res.measure_s,
        res.seed,
        if res.model == "quarter-car" {
            "\n(x'' = sprung mass, x_r = stroke, f_n = w_b / 2 pi; pred = closed form, passive only)"
        } else {
            ""
        }
    );
    for law in &res.laws {
        let _ = writeln!(s, "\n{} {:?}", law.law, law.params);
        let _ = writeln!(
            s,
            "{:>7} {:>7} {:>8} {:>8} {:>8} {:>8} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8} {:>8}",
            "f Hz",
            "r",
            "eta",
            "lambda",
            "eta_h1",
            "lam_h1",
            "h3",
            "h5",
            "h7",
            "offset",
            "nonsyn",
            "pred_eta",
            "pred_lam"
        );
        for p in &law.points {
            let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
            let _ = writeln!(
                s,
                "{:>7.3} {:>7.3} {:>8.4} {:>8.4} {:>8.4} {:>8.4} {:>7.4} {:>7.4} {:>7.4} {:>7.3} {:>6.3}{} {:>8} {:>8}",
                p.freq_hz,
                p.r,
                p.eta,
                p.lambda,
                p.eta_h1,
                p.lambda_h1,
                p.eta_h357[0],
                p.eta_h357[1],
                p.eta_h357[2],
                p.mean_offset,
                p.nonsync,
                if p.nonsync_flag { "!" } else { " " },
                opt(p.predicted_eta),
                opt(p.predicted_lambda)
            );
        }
    }
    let _ = writeln!(s, "\nRMS over r = {:.3} .. {:.3} (eq. 3-23, trapezoidal)", first_r(res), last_r(res));
    let _ = writeln!(
        s,
        "{:<16} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8}",
        "law", "eta", "lambda", "eta_h1", "lam_h1", "pred_eta", "pred_lam", "nonsync"
    );
    for law in &res.laws {
        let r = &law.rms;
        let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
        let _ = writeln!(
            s,
            "{:<16} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9} {:>9} {:>4}/{:<3}",
            law.law,
            r.eta,
            r.lambda,
            r.eta_h1,
            r.lambda_h1,
            opt(r.predicted_eta),
            opt(r.predicted_lambda),
            law.nonsync_points,
            law.points.len()
        );
    }
    if res.laws.iter().any(|l| l.nonsync_points > 0) {
        let _ = writeln!(
            s,
            "\n! = non-synchronous part of x_r above {} Y: the steady state is not periodic there, and Max-Max\n    figures describe an envelope (see docs/science.md).",
            crate::sweep::NONSYNC_FLAG
        );
    }
    s
}

fn first_r(res: &SweepResult) -> f64 {
    res.laws.first().and_then(|l| l.points.first()).map_or(f64::NAN, |p| p.r)
}
fn last_r(res: &SweepResult) -> f64 {
    res.laws.first().and_then(|l| l.points.last()).map_or(f64::NAN, |p| p.r)
}
