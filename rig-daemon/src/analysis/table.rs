//! The terminal view of an [`AnalysisReport`]: per-step rows, per-curve RMS, the response-time summary
//! and the warnings.

use std::fmt::Write;

use super::report::{AnalysisReport, StepKind, StepReport, TimeStats};

/// Longest label shown (longer ones are cut with `~`).
const LABEL: usize = 40;

/// A step's label for the table: without its block's name (the plan's labels start with it), cut to
/// [`LABEL`] characters.
fn step_label(st: &StepReport) -> String {
    let prefix = format!("{}: ", st.block);
    label(st.label.strip_prefix(prefix.as_str()).filter(|_| !st.block.is_empty()).unwrap_or(&st.label))
}

fn label(s: &str) -> String {
    if s.chars().count() <= LABEL {
        s.to_string()
    } else {
        let cut: String = s.chars().take(LABEL - 1).collect();
        format!("{cut}~")
    }
}

fn opt(v: Option<f64>, prec: usize) -> String {
    v.filter(|x| x.is_finite()).map_or("-".into(), |x| format!("{x:.prec$}"))
}

/// The whole report as aligned text.
pub fn report_table(rep: &AnalysisReport) -> String {
    let mut s = String::new();
    let plan = rep.plan.as_ref().map_or("no plan".to_string(), |p| format!("plan \"{p}\", {} steps", rep.plan_steps));
    let _ = writeln!(
        s,
        "{}: {plan}, {} records, backend {}, damper {}, f_n {} Hz{}",
        rep.path,
        rep.records,
        if rep.backend.is_empty() { "?" } else { &rep.backend },
        rep.damper.as_deref().unwrap_or("?"),
        opt(rep.natural_freq_hz, 3),
        if rep.truncated { ", TRUNCATED" } else { "" }
    );
    let sines: Vec<&StepReport> = rep.steps.iter().filter(|x| x.kind == StepKind::Sine).collect();
    if !sines.is_empty() {
        let _ = writeln!(
            s,
            "\n{:>5} {:<w$} {:>7} {:>6} | {:>7} {:>7} {:>7} {:>7} | {:>7} {:>7} {:>7} {:>7} | {:>6} {:>7} {:>7} {:>6} {:>5}",
            "step",
            "sine steps",
            "f Hz",
            "r",
            "eta",
            "eta_p",
            "eta_s",
            "eta_h1",
            "lambda",
            "lam_p",
            "lam_s",
            "lam_h1",
            "h3",
            "offset",
            "nonsyn",
            "I A",
            "fs %",
            w = LABEL
        );
        for st in sines {
            match &st.sine {
                Some(x) => {
                    let _ = writeln!(
                        s,
                        "{:>5} {:<w$} {:>7.3} {:>6.3} | {:>7.4} {:>7.4} {:>7} {:>7.4} | {:>7.4} {:>7.4} {:>7} {:>7.4} | {:>6.4} {:>7.3} {:>6.3}{} {:>6.3} {:>5.1}",
                        st.index,
                        step_label(st),
                        x.freq_hz,
                        x.r,
                        x.eta,
                        x.eta_periodic,
                        opt(Some(x.eta_sync), 4),
                        x.eta_h1,
                        x.lambda,
                        x.lambda_periodic,
                        opt(Some(x.lambda_sync), 4),
                        x.lambda_h1,
                        x.eta_harmonics[2],
                        x.mean_offset,
                        x.nonsync,
                        if x.nonsync_flag { "!" } else { " " },
                        x.mean_current_a,
                        100.0 * x.fail_safe_share,
                        w = LABEL
                    );
                }
                None => {
                    let _ = writeln!(
                        s,
                        "{:>5} {:<w$} {}",
                        st.index,
                        step_label(st),
                        st.error.as_deref().unwrap_or("-"),
                        w = LABEL
                    );
                }
            }
        }
        for st in rep.steps.iter().filter_map(|x| x.sine.as_ref().and_then(|y| y.spectrum.as_ref().map(|sp| (x, sp)))) {
            let (st, sp) = st;
            let peaks: Vec<String> = sp
                .peaks
                .iter()
                .take(5)
                .map(|p| format!("{:.2} Hz ({:.2}x) {:.3}", p.freq_hz, p.order, p.eta))
                .collect();
            let _ = writeln!(
                s,
                "      spectrum of step {}: h3/h1 {:.4}; peaks (eta): {}",
                st.index,
                sp.h3_over_h1,
                peaks.join(", ")
            );
        }
    }
    if !rep.curves.is_empty() {
        let _ = writeln!(
            s,
            "\n{:<20} {:<28} {:>6} {:>6} {:>13} | {:>7} {:>7} {:>7} | {:>7} {:>7} {:>7} | {:>8} {:>8} {:>3}",
            "curve (RMS over r)",
            "law",
            "I_max",
            "points",
            "r range",
            "eta",
            "eta_s",
            "eta_h1",
            "lambda",
            "lam_s",
            "lam_h1",
            "pred_eta",
            "pred_lam",
            "!"
        );
        for c in &rep.curves {
            let (r0, r1) = (c.points.first().map_or(f64::NAN, |p| p.r), c.points.last().map_or(f64::NAN, |p| p.r));
            let _ = writeln!(
                s,
                "{:<20} {:<28} {:>6.3} {:>6} {:>13} | {:>7.4} {:>7} {:>7.4} | {:>7.4} {:>7} {:>7.4} | {:>8} {:>8} {:>3}",
                c.block.chars().take(20).collect::<String>(),
                crate::experiment::law_label(&c.params).chars().take(28).collect::<String>(),
                c.i_max_a,
                c.points.len(),
                format!("{r0:.3}-{r1:.3}"),
                c.rms.eta,
                opt(Some(c.rms_eta_sync), 4),
                c.rms.eta_h1,
                c.rms.lambda,
                opt(Some(c.rms_lambda_sync), 4),
                c.rms.lambda_h1,
                opt(c.rms.predicted_eta, 4),
                opt(c.rms.predicted_lambda, 4),
                c.nonsync_points
            );
        }
        let _ = writeln!(
            s,
            "eta, lambda: Max-Max of the measured signals; _p: of the 7-harmonic fit; _s: of the synchronous \
             average; _h1: first harmonic; !: points not periodic"
        );
    }
    let currents: Vec<&StepReport> = rep.steps.iter().filter(|x| x.kind == StepKind::CurrentStep).collect();
    if !currents.is_empty() {
        let _ = writeln!(
            s,
            "\n{:>5} {:<w$} {:>8} {:>9} {:>9} {:>8}",
            "step",
            "current steps",
            "t90 ms",
            "F0 N",
            "F1 N",
            "noise N",
            w = LABEL
        );
        for st in currents {
            match &st.current_step {
                Some(x) => {
                    let _ = writeln!(
                        s,
                        "{:>5} {:<w$} {:>8.3} {:>9.3} {:>9.3} {:>8.3}",
                        st.index,
                        step_label(st),
                        x.t90_ms,
                        x.f0_n,
                        x.f1_n,
                        x.noise_n,
                        w = LABEL
                    );
                }
                None => {
                    let _ = writeln!(
                        s,
                        "{:>5} {:<w$} {}",
                        st.index,
                        step_label(st),
                        st.error.as_deref().unwrap_or("-"),
                        w = LABEL
                    );
                }
            }
        }
    }
    if let Some(rt) = &rep.response_times {
        let _ = writeln!(
            s,
            "\n{:<22} {:>6} {:>9} {:>9} {:>9}",
            "response time (90 %)", "steps", "mean ms", "min ms", "max ms"
        );
        let row = |name: &str, t: &Option<TimeStats>| match t {
            Some(t) => format!("{name:<22} {:>6} {:>9.3} {:>9.3} {:>9.3}\n", t.count, t.mean_ms, t.min_ms, t.max_ms),
            None => format!("{name:<22} {:>6} {:>9} {:>9} {:>9}\n", 0, "-", "-", "-"),
        };
        s.push_str(&row("rising", &rt.rising));
        s.push_str(&row("falling", &rt.falling));
        s.push_str(&row("all", &rt.all));
        if rt.failed > 0 {
            let _ = writeln!(s, "{} current steps not measured (see their errors)", rt.failed);
        }
    }
    let others: Vec<&StepReport> = rep.steps.iter().filter(|x| x.kind == StepKind::None).collect();
    if !others.is_empty() {
        let _ = writeln!(
            s,
            "\n{:>5} {:<w$} {:>8} {:>8} {:>8} {:>9} {:>9} {:>6}",
            "step",
            "other steps",
            "s",
            "I mean",
            "fs %",
            "x_r rms",
            "x'' rms",
            "stale",
            w = LABEL
        );
        for st in others {
            let b = &st.stats;
            let _ = writeln!(
                s,
                "{:>5} {:<w$} {:>8.3} {:>8.3} {:>8.1} {:>8.3}mm {:>9.3} {:>6}",
                st.index,
                step_label(st),
                b.duration_s,
                b.mean_current_a,
                100.0 * b.fail_safe_share,
                b.x_rel_rms_m * 1e3,
                b.a_mass_rms_mps2,
                b.not_fresh[1].max(b.not_fresh[2]),
                w = LABEL
            );
        }
    }
    if !rep.warnings.is_empty() {
        let _ = writeln!(s, "\nwarnings:");
        const SHOWN: usize = 20;
        for w in rep.warnings.iter().take(SHOWN) {
            let _ = writeln!(s, "  {w}");
        }
        if rep.warnings.len() > SHOWN {
            let _ = writeln!(s, "  ... and {} more (all of them in --json)", rep.warnings.len() - SHOWN);
        }
    }
    s
}
