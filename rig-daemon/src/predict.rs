//! `rig predict`: method-of-averaging curves and RMS figures for passive, R-S and N-R-S.

use std::fmt::Write;

use controllers::averaging::{grid, predict, rms_over};
use controllers::LawKind;
use serde::Serialize;

use crate::cli::PredictArgs;

/// One law's prediction.
#[derive(Debug, Serialize)]
pub struct LawPrediction {
    /// Law name.
    pub law: String,
    /// Quadrant damping ratios z1..z4 used.
    pub quadrant_zeta: [f64; 4],
    /// RMS eta over the range.
    pub rms_eta: f64,
    /// RMS lambda over the range.
    pub rms_lambda: f64,
    /// (r, eta, lambda) at the table step.
    pub curve: Vec<[f64; 3]>,
}

/// Predictions for the three laws the averaging method covers.
pub fn predictions(a: &PredictArgs) -> anyhow::Result<Vec<LawPrediction>> {
    controllers::error::check_range("--zeta", a.zeta, 0.0, 10.0)?;
    if !(a.dr > 0.0 && a.r_max > a.r_min && a.r_min >= 0.0) {
        anyhow::bail!(
            "--r-min/--r-max/--dr: need 0 <= r_min < r_max and dr > 0 (got {}, {}, {})",
            a.r_min,
            a.r_max,
            a.dr
        );
    }
    let laws = [
        LawKind::Passive { fraction: 1.0 },
        LawKind::RakhejaSankar { beta: a.beta },
        LawKind::Nrs { beta: a.beta, gamma: a.gamma },
    ];
    let mut out = Vec::new();
    for law in laws {
        law.validate()?;
        let z = law.quadrant_fractions().expect("quadrant laws").map(|f| f * a.zeta);
        let (rms_eta, rms_lambda) = rms_over(z, a.r_min, a.r_max, a.dr);
        let curve = if a.table_step > 0.0 {
            grid(a.r_min, a.r_max + a.table_step * 0.5, a.table_step)
                .map(|r| {
                    let p = predict(z, r);
                    [r, p.eta, p.lambda]
                })
                .collect()
        } else {
            Vec::new()
        };
        out.push(LawPrediction { law: law.name().to_string(), quadrant_zeta: z, rms_eta, rms_lambda, curve });
    }
    Ok(out)
}

/// Human-readable form of [`predictions`].
pub fn table(a: &PredictArgs, preds: &[LawPrediction]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "method of averaging, zeta_max = {}, beta = {}, Gamma = {}; RMS on r = {}, {}, ... below {} (eq. 3-22)",
        a.zeta,
        a.beta,
        a.gamma,
        a.r_min,
        a.r_min + a.dr,
        a.r_max
    );
    let _ = writeln!(s, "{:<16} {:>10} {:>10}", "law", "RMS eta", "RMS lambda");
    for p in preds {
        let _ = writeln!(s, "{:<16} {:>10.4} {:>10.4}", p.law, p.rms_eta, p.rms_lambda);
    }
    if preds.iter().any(|p| !p.curve.is_empty()) {
        let _ = write!(s, "\n{:>6}", "r");
        for p in preds {
            let _ = write!(s, " {:>13} {:>13}", format!("eta {}", short(&p.law)), format!("lam {}", short(&p.law)));
        }
        let _ = writeln!(s);
        for i in 0..preds[0].curve.len() {
            let _ = write!(s, "{:>6.2}", preds[0].curve[i][0]);
            for p in preds {
                let _ = write!(s, " {:>13.4} {:>13.4}", p.curve[i][1], p.curve[i][2]);
            }
            let _ = writeln!(s);
        }
    }
    s
}

fn short(law: &str) -> &str {
    match law {
        "rakheja-sankar" => "R-S",
        "nrs" => "N-R-S",
        other => other,
    }
}
