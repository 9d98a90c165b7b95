//! The thesis's 2-40-1 perceptron (2.3): two inputs, 40 tanh hidden units, one linear output, with
//! min-max normalisation of inputs and output to [-1, 1]. Evaluated with fixed-size arrays.

use serde::{Deserialize, Serialize};

use crate::ParamError;

/// Hidden units, as in the thesis.
pub const HIDDEN: usize = 40;

/// Trained weights and normalisation of one network, as stored in a config file.
///
/// `y = lerp(out_range, b_out + sum_k w_out[k] tanh(w_in[k] . x + b_in[k]))` with
/// `x_i = 2 (input_i - in_min_i) / (in_max_i - in_min_i) - 1` after clamping each input to its range
/// (the network is not trusted outside the data it was trained on).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpWeights {
    /// Lower ends of the two inputs' ranges.
    pub in_min: [f64; 2],
    /// Upper ends of the two inputs' ranges (each > its `in_min`).
    pub in_max: [f64; 2],
    /// Output range `[min, max]` the network's [-1, 1] maps to (min < max).
    pub out_range: [f64; 2],
    /// Input weights of the hidden units, [`HIDDEN`] pairs.
    pub w_in: Vec<[f64; 2]>,
    /// Biases of the hidden units, [`HIDDEN`] values.
    pub b_in: Vec<f64>,
    /// Output weights, [`HIDDEN`] values.
    pub w_out: Vec<f64>,
    /// Output bias.
    pub b_out: f64,
}

impl MlpWeights {
    /// Check sizes, finiteness and ranges; `name` prefixes the parameter path.
    pub fn validate(&self, name: &str) -> Result<(), ParamError> {
        let count = |field: &str, n: usize| {
            if n == HIDDEN {
                Ok(())
            } else {
                Err(ParamError::new(format!("{name}.{field}"), format!("{n} values"), format!("needs {HIDDEN}")))
            }
        };
        count("w_in", self.w_in.len())?;
        count("b_in", self.b_in.len())?;
        count("w_out", self.w_out.len())?;
        let all = self.w_in.iter().flatten().chain(&self.b_in).chain(&self.w_out).chain([&self.b_out]);
        if let Some(bad) = all.into_iter().find(|x| !x.is_finite()) {
            return Err(ParamError::new(format!("{name}.weights"), bad, "must all be finite"));
        }
        for k in 0..2 {
            let (lo, hi) = (self.in_min[k], self.in_max[k]);
            if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                return Err(ParamError::new(
                    format!("{name}.in_max[{k}]"),
                    hi,
                    format!("must be finite and > in_min[{k}] = {lo}"),
                ));
            }
        }
        let [lo, hi] = self.out_range;
        if !(lo.is_finite() && hi.is_finite() && hi > lo) {
            return Err(ParamError::new(
                format!("{name}.out_range"),
                format!("[{lo}, {hi}]"),
                "must be finite, min < max",
            ));
        }
        Ok(())
    }
}

/// A validated network, evaluated without allocation.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    in_mid: [f64; 2],
    in_gain: [f64; 2],
    in_min: [f64; 2],
    in_max: [f64; 2],
    out_mid: f64,
    out_half: f64,
    w0: [f64; HIDDEN],
    w1: [f64; HIDDEN],
    b: [f64; HIDDEN],
    w_out: [f64; HIDDEN],
    b_out: f64,
}

impl Mlp {
    /// Validate `w` and build the network.
    pub fn new(w: &MlpWeights, name: &str) -> Result<Self, ParamError> {
        w.validate(name)?;
        let mut m = Mlp {
            in_mid: [0.0; 2],
            in_gain: [0.0; 2],
            in_min: w.in_min,
            in_max: w.in_max,
            out_mid: 0.5 * (w.out_range[0] + w.out_range[1]),
            out_half: 0.5 * (w.out_range[1] - w.out_range[0]),
            w0: [0.0; HIDDEN],
            w1: [0.0; HIDDEN],
            b: [0.0; HIDDEN],
            w_out: [0.0; HIDDEN],
            b_out: w.b_out,
        };
        for k in 0..2 {
            m.in_mid[k] = 0.5 * (w.in_min[k] + w.in_max[k]);
            m.in_gain[k] = 2.0 / (w.in_max[k] - w.in_min[k]);
        }
        for k in 0..HIDDEN {
            m.w0[k] = w.w_in[k][0];
            m.w1[k] = w.w_in[k][1];
            m.b[k] = w.b_in[k];
            m.w_out[k] = w.w_out[k];
        }
        Ok(m)
    }

    /// The network at inputs `(a, b)` (each clamped to its training range; NaN as the range's lower end),
    /// in output units. Finite for every input.
    #[inline]
    pub fn eval(&self, a: f64, b: f64) -> f64 {
        let x = [a, b];
        let mut z = [0.0f64; 2];
        for k in 0..2 {
            let v = if x[k].is_nan() { self.in_min[k] } else { x[k].clamp(self.in_min[k], self.in_max[k]) };
            z[k] = (v - self.in_mid[k]) * self.in_gain[k];
        }
        let mut y = self.b_out;
        for k in 0..HIDDEN {
            y += self.w_out[k] * (self.w0[k] * z[0] + self.w1[k] * z[1] + self.b[k]).tanh();
        }
        self.out_mid + self.out_half * y
    }

    /// The lower and upper ends of input `k`'s range.
    pub fn input_range(&self, k: usize) -> (f64, f64) {
        let k = k.min(1);
        (self.in_min[k], self.in_max[k])
    }
}
