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
        let at = law.c_max_nspm.map_or(String::new(), |c| format!(" at C_max {c} N s/m"));
        let _ = writeln!(s, "\n{} {:?}{at}", law.law, law.params);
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
        let name = law.c_max_nspm.map_or(law.law.clone(), |c| format!("{} {c:.0}", law.law));
        let _ = writeln!(
            s,
            "{:<16} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9} {:>9} {:>4}/{:<3}",
            name,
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
    fig_104(&mut s, res);
    if res.laws.iter().any(|l| l.nonsync_points > 0) {
        let _ = writeln!(
            s,
            "\n! = non-synchronous part of x_r above {} Y: the steady state is not periodic there, and Max-Max\n    figures describe an envelope (see docs/science.md).",
            crate::sweep::NONSYNC_FLAG
        );
    }
    s
}

/// With a C_max list: thesis fig. 104's numbers, one row per C_max, per law the RMS of Max-Max |x''|
/// (m/s^2) and of |x_r| (m): eta and lambda times w_n^2 Y and Y.
fn fig_104(s: &mut String, res: &SweepResult) {
    let mut cs: Vec<f64> = res.laws.iter().filter_map(|l| l.c_max_nspm).collect();
    cs.dedup();
    if cs.is_empty() {
        return;
    }
    let mut names: Vec<&str> = Vec::new();
    for l in &res.laws {
        if !names.contains(&l.law.as_str()) {
            names.push(&l.law);
        }
    }
    let wn2y = (std::f64::consts::TAU * res.natural_freq_hz).powi(2) * res.amplitude_m;
    let _ = writeln!(
        s,
        "\nFig. 104: RMS over r = {:.3} .. {:.3} of Max-Max |x''| (m/s^2), |x_r| (m), per C_max (N s/m)",
        first_r(res),
        last_r(res)
    );
    let _ = write!(s, "{:>8}", "C_max");
    for n in &names {
        let _ = write!(s, " {:>22}", n);
    }
    let _ = writeln!(s);
    for c in cs {
        let _ = write!(s, "{c:>8.0}");
        for n in &names {
            match res.laws.iter().find(|l| l.law == *n && l.c_max_nspm == Some(c)) {
                Some(l) => {
                    let _ =
                        write!(s, " {:>22}", format!("{:.3}, {:.5}", l.rms.eta * wn2y, l.rms.lambda * res.amplitude_m));
                }
                None => {
                    let _ = write!(s, " {:>22}", "-");
                }
            }
        }
        let _ = writeln!(s);
    }
}

fn first_r(res: &SweepResult) -> f64 {
    res.laws.first().and_then(|l| l.points.first()).map_or(f64::NAN, |p| p.r)
}
fn last_r(res: &SweepResult) -> f64 {
    res.laws.first().and_then(|l| l.points.last()).map_or(f64::NAN, |p| p.r)
}
