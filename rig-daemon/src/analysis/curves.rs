//! Over many steps: transmissibility curves (sine steps grouped by block, law and maximum current,
//! sorted by frequency, with RMS figures over r) and the summary of current-step response times.

use super::report::{Curve, CurvePoint, ResponseSummary, StepReport, TimeStats};
use crate::experiment::law_label;
use crate::sweep::{rms_figures, PointResult};

/// Curves of the sine steps; groups of one point (a lone sine step) are not curves.
pub fn curves(steps: &[StepReport]) -> Vec<Curve> {
    // Keyed by (block, law label, i_max bits), in order of first appearance.
    type Key = (String, String, u64);
    let mut groups: Vec<(Key, Vec<&StepReport>)> = Vec::new();
    for s in steps {
        let (Some(_), Some(law)) = (&s.sine, &s.law) else { continue };
        let key = (s.block.clone(), law_label(law), s.i_max_a.unwrap_or(f64::NAN).to_bits());
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(s),
            None => groups.push((key, vec![s])),
        }
    }
    let mut out = Vec::new();
    for (_, mut members) in groups {
        if members.len() < 2 {
            continue;
        }
        members.sort_by(|a, b| sine_f(a).total_cmp(&sine_f(b)));
        let points: Vec<CurvePoint> = members
            .iter()
            .filter_map(|s| {
                let x = s.sine.as_ref()?;
                Some(CurvePoint {
                    step: s.index,
                    freq_hz: x.freq_hz,
                    r: x.r,
                    eta: x.eta,
                    lambda: x.lambda,
                    eta_periodic: x.eta_periodic,
                    lambda_periodic: x.lambda_periodic,
                    eta_sync: x.eta_sync,
                    lambda_sync: x.lambda_sync,
                    eta_h1: x.eta_h1,
                    lambda_h1: x.lambda_h1,
                    nonsync_flag: x.nonsync_flag,
                    predicted_eta: x.predicted_eta,
                    predicted_lambda: x.predicted_lambda,
                })
            })
            .collect();
        let as_points: Vec<PointResult> = members
            .iter()
            .filter_map(|s| {
                let x = s.sine.as_ref()?;
                Some(PointResult {
                    r: x.r,
                    freq_hz: x.freq_hz,
                    eta: x.eta,
                    lambda: x.lambda,
                    eta_h1: x.eta_h1,
                    lambda_h1: x.lambda_h1,
                    eta_h357: [x.eta_harmonics[2], x.eta_harmonics[4], x.eta_harmonics[6]],
                    mean_offset: x.mean_offset,
                    nonsync: x.nonsync,
                    nonsync_flag: x.nonsync_flag,
                    mean_current_a: x.mean_current_a,
                    fail_safe_share: x.fail_safe_share,
                    predicted_eta: x.predicted_eta,
                    predicted_lambda: x.predicted_lambda,
                })
            })
            .collect();
        // The periodic and synchronous figures through the same rule, put in the Max-Max slots.
        let rms_of = |get: fn(&CurvePoint) -> (f64, f64)| {
            let v: Vec<PointResult> = as_points
                .iter()
                .zip(points.iter())
                .map(|(p, c)| {
                    let (eta, lambda) = get(c);
                    PointResult { eta, lambda, ..p.clone() }
                })
                .collect();
            rms_figures(&v)
        };
        let rms_p = rms_of(|c| (c.eta_periodic, c.lambda_periodic));
        let rms_s = rms_of(|c| (c.eta_sync, c.lambda_sync));
        let first = members[0];
        let Some(params) = first.law else { continue };
        out.push(Curve {
            block: first.block.clone(),
            law: params.name().to_string(),
            params,
            i_max_a: first.i_max_a.unwrap_or(f64::NAN),
            nonsync_points: points.iter().filter(|p| p.nonsync_flag).count(),
            rms: rms_figures(&as_points),
            rms_eta_periodic: rms_p.eta,
            rms_lambda_periodic: rms_p.lambda,
            rms_eta_sync: rms_s.eta,
            rms_lambda_sync: rms_s.lambda,
            points,
        });
    }
    out
}

fn sine_f(s: &StepReport) -> f64 {
    s.sine.as_ref().map_or(f64::NAN, |x| x.freq_hz)
}

/// Mean, min and max response time of the rising, falling and all current steps.
pub fn response_summary(steps: &[StepReport]) -> Option<ResponseSummary> {
    let current: Vec<&StepReport> = steps.iter().filter(|s| s.kind == super::StepKind::CurrentStep).collect();
    if current.is_empty() {
        return None;
    }
    let ok: Vec<_> = current.iter().filter_map(|s| s.current_step.as_ref()).collect();
    let pick = |rising: Option<bool>| -> Vec<f64> {
        ok.iter().filter(|r| rising.is_none_or(|want| r.rising == want)).map(|r| r.t90_ms).collect()
    };
    Some(ResponseSummary {
        rising: TimeStats::of(&pick(Some(true))),
        falling: TimeStats::of(&pick(Some(false))),
        all: TimeStats::of(&pick(None)),
        failed: current.len() - ok.len(),
    })
}
