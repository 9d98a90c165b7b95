//! On-off semi-active laws (thesis ch. 1.4 and 6.1).
//!
//! Every law maps [`States`] to a [`Demand`]: a damping fraction of zeta_max and the branch that fired.
//! Laws decide on the hysteresis signs the estimator provides, never on raw noisy values (LRD, which
//! compares a magnitude against a threshold, and the fuzzy law, which grades the values themselves, are
//! the exceptions). They hold no clock and allocate nothing.

use crate::error::{check_positive, check_range};
use crate::fuzzy::{FuzzyConfig, FuzzyInputs, FuzzyLaw};
use crate::{Branch, Demand, ParamError, States};

/// A law and its parameters, as configured. Serialised with a `law` tag, e.g. `law = "nrs"`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "law", rename_all = "kebab-case", deny_unknown_fields)]
pub enum LawKind {
    /// Constant damping: `fraction` of zeta_max (1 = the passive reference at zeta_max).
    Passive {
        /// Damping fraction of zeta_max, in [0, 1].
        #[serde(default = "one")]
        fraction: f64,
    },
    /// Rakheja-Sankar (eq. 1-24): zeta_max when x_r x_r' <= 0, else beta zeta_max.
    RakhejaSankar {
        /// Low-state fraction beta, in [0, 1].
        #[serde(default)]
        beta: f64,
    },
    /// N-R-S (eq. 6-1): four states zeta_max, Gamma zeta_max, beta zeta_max, Gamma beta zeta_max.
    Nrs {
        /// Low-state fraction beta, in [0, Gamma].
        #[serde(default)]
        beta: f64,
        /// Asymmetry factor Gamma, in [0, 1].
        #[serde(default = "gamma_default")]
        gamma: f64,
    },
    /// On-off skyhook: zeta_max when x' (x' - y') >= 0, else beta zeta_max. On the 1-DOF bed this is
    /// eq. 1-19 (y' the base). On a 2-DOF rig it is eq. 1-18, x2' (x2' - x1') >= 0, with no change but what
    /// the states hold: `v_mass` = x2' (sprung), `v_base` = x1' (unsprung), `v_rel` = x2' - x1'; eq. 1-18's
    /// off state is 0, i.e. beta = 0. The test is on the hysteresis signs (never 0), so the equation's
    /// boundary x2' (x2' - x1') = 0 falls on the side the last sign change left.
    Skyhook {
        /// Low-state fraction beta, in [0, 1].
        #[serde(default)]
        beta: f64,
    },
    /// On-off groundhook (eq. 1-20, written for 2-DOF): beta zeta_max when x1' (x2' - x1') >= 0, else
    /// zeta_max, with x1' = `v_base`: the unsprung mass on a 2-DOF rig, the base on the 1-DOF bed, and
    /// x2' - x1' = `v_rel`. Eq. 1-20's low state is 0, i.e. beta = 0.
    Groundhook {
        /// Low-state fraction beta, in [0, 1].
        #[serde(default)]
        beta: f64,
    },
    /// Limited relative displacement (eq. 1-26): zeta_max when |x_r| >= delta, else beta zeta_max, with
    /// x_r = x2 - x1 (sprung minus unsprung) on a 2-DOF rig, x - y on the 1-DOF bed; offset-removed, so
    /// the static deflection under the sprung mass's weight does not count against delta.
    Lrd {
        /// Threshold delta, m (> 0).
        delta_m: f64,
        /// Low-state fraction beta, in [0, 1].
        #[serde(default)]
        beta: f64,
    },
    /// The hybrid fuzzy law of thesis 6.2 ([`crate::fuzzy`]): a damping coefficient C in
    /// [`FuzzyConfig::c_min_nspm`, `c_max_nspm`] from the sprung mass's velocity and acceleration, the
    /// lower end's velocity (`v_base`: the unsprung mass on a 2-DOF rig, the base on the bed) and the
    /// relative velocity, demanded as the fraction C / `c_max_nspm`; so `c_max_nspm` should be the
    /// damping the current map gives at fraction 1 (the damper's C_max). Its parameters sit beside
    /// `law = "fuzzy"`, all optional (docs/fuzzy.md).
    Fuzzy(FuzzyConfig),
}

fn one() -> f64 {
    1.0
}
fn gamma_default() -> f64 {
    0.7
}

/// Names accepted for `law`, for error messages and `--help`.
pub const LAW_NAMES: &[&str] = &["passive", "rakheja-sankar", "nrs", "skyhook", "groundhook", "lrd", "fuzzy"];

impl LawKind {
    /// Short, stable name (the serde tag).
    pub fn name(&self) -> &'static str {
        match self {
            LawKind::Passive { .. } => "passive",
            LawKind::RakhejaSankar { .. } => "rakheja-sankar",
            LawKind::Nrs { .. } => "nrs",
            LawKind::Skyhook { .. } => "skyhook",
            LawKind::Groundhook { .. } => "groundhook",
            LawKind::Lrd { .. } => "lrd",
            LawKind::Fuzzy(_) => "fuzzy",
        }
    }

    /// Numeric id logged with every cycle (stable across versions).
    pub fn id(&self) -> u8 {
        match self {
            LawKind::Passive { .. } => 0,
            LawKind::RakhejaSankar { .. } => 1,
            LawKind::Nrs { .. } => 2,
            LawKind::Skyhook { .. } => 3,
            LawKind::Groundhook { .. } => 4,
            LawKind::Lrd { .. } => 5,
            LawKind::Fuzzy(_) => 6,
        }
    }

    /// The default parameters of the law called `name` (one of [`LAW_NAMES`]).
    pub fn from_name(name: &str) -> Result<LawKind, ParamError> {
        Ok(match name {
            "passive" => LawKind::Passive { fraction: 1.0 },
            "rakheja-sankar" | "rs" | "r-s" => LawKind::RakhejaSankar { beta: 0.0 },
            "nrs" | "n-r-s" => LawKind::Nrs { beta: 0.0, gamma: gamma_default() },
            "skyhook" => LawKind::Skyhook { beta: 0.0 },
            "groundhook" => LawKind::Groundhook { beta: 0.0 },
            "lrd" => LawKind::Lrd { delta_m: 1e-3, beta: 0.0 },
            "fuzzy" => LawKind::Fuzzy(FuzzyConfig::default()),
            other => return Err(ParamError::new("law", other, format!("must be one of {}", LAW_NAMES.join(", ")))),
        })
    }

    /// Check every parameter against its allowed range.
    pub fn validate(&self) -> Result<(), ParamError> {
        match *self {
            LawKind::Passive { fraction } => check_range("law.fraction", fraction, 0.0, 1.0).map(drop),
            LawKind::RakhejaSankar { beta } | LawKind::Skyhook { beta } | LawKind::Groundhook { beta } => {
                check_range("law.beta", beta, 0.0, 1.0).map(drop)
            }
            LawKind::Nrs { beta, gamma } => {
                check_range("law.gamma", gamma, 0.0, 1.0)?;
                check_range("law.beta", beta, 0.0, 1.0)?;
                if beta > gamma {
                    return Err(ParamError::new(
                        "law.beta",
                        beta,
                        format!("must not exceed law.gamma = {gamma} (N-R-S needs 0 <= beta <= Gamma <= 1)"),
                    ));
                }
                Ok(())
            }
            LawKind::Lrd { delta_m, beta } => {
                check_positive("law.delta_m", delta_m)?;
                check_range("law.beta", beta, 0.0, 1.0).map(drop)
            }
            // The fuzzy config names its fields `fuzzy.*`; here they are the law's.
            LawKind::Fuzzy(cfg) => cfg.validate().map_err(|mut e| {
                if let Some(rest) = e.param.strip_prefix("fuzzy.") {
                    e.param = format!("law.{rest}");
                    e.allowed = e.allowed.replace("fuzzy.", "law.");
                }
                e
            }),
        }
    }

    /// Set one parameter by name (`beta`, `gamma`, `fraction`, `delta_m`; the fuzzy law's output range
    /// `c_min_nspm`, `c_max_nspm`), validating the result.
    pub fn with_param(mut self, key: &str, value: f64) -> Result<LawKind, ParamError> {
        let slot = match (&mut self, key) {
            (LawKind::Passive { fraction }, "fraction") => fraction,
            (LawKind::RakhejaSankar { beta }, "beta")
            | (LawKind::Skyhook { beta }, "beta")
            | (LawKind::Groundhook { beta }, "beta")
            | (LawKind::Nrs { beta, .. }, "beta")
            | (LawKind::Lrd { beta, .. }, "beta") => beta,
            (LawKind::Nrs { gamma, .. }, "gamma") => gamma,
            (LawKind::Lrd { delta_m, .. }, "delta_m") => delta_m,
            (LawKind::Fuzzy(c), "c_min_nspm") => &mut c.c_min_nspm,
            (LawKind::Fuzzy(c), "c_max_nspm") => &mut c.c_max_nspm,
            (law, key) => {
                return Err(ParamError::new(
                    format!("law.{key}"),
                    value,
                    format!("is not a parameter of {}; it has {}", law.name(), law.param_names().join(", ")),
                ))
            }
        };
        *slot = value;
        self.validate()?;
        Ok(self)
    }

    /// The value of parameter `name` (`fraction`, `beta`, `gamma`, `delta_m`), if the law has it.
    pub fn param(&self, name: &str) -> Option<f64> {
        match (*self, name) {
            (LawKind::Passive { fraction }, "fraction") => Some(fraction),
            (LawKind::RakhejaSankar { beta }, "beta")
            | (LawKind::Skyhook { beta }, "beta")
            | (LawKind::Groundhook { beta }, "beta")
            | (LawKind::Nrs { beta, .. }, "beta")
            | (LawKind::Lrd { beta, .. }, "beta") => Some(beta),
            (LawKind::Nrs { gamma, .. }, "gamma") => Some(gamma),
            (LawKind::Lrd { delta_m, .. }, "delta_m") => Some(delta_m),
            (LawKind::Fuzzy(c), "c_min_nspm") => Some(c.c_min_nspm),
            (LawKind::Fuzzy(c), "c_max_nspm") => Some(c.c_max_nspm),
            _ => None,
        }
    }

    /// Parameter names this law takes.
    pub fn param_names(&self) -> &'static [&'static str] {
        match self {
            LawKind::Passive { .. } => &["fraction"],
            LawKind::Nrs { .. } => &["beta", "gamma"],
            LawKind::Lrd { .. } => &["delta_m", "beta"],
            LawKind::Fuzzy(_) => &["c_min_nspm", "c_max_nspm"],
            _ => &["beta"],
        }
    }

    /// Damping fractions the law applies in the four quadrants of x_r = A cos(psi) (Q1: x_r > 0, x_r' < 0;
    /// Q2: both < 0; Q3: x_r < 0, x_r' > 0; Q4: both > 0), for the method of averaging. `None` for laws that
    /// do not switch on the x_r / x_r' quadrant (skyhook, groundhook, LRD, fuzzy).
    pub fn quadrant_fractions(&self) -> Option<[f64; 4]> {
        match *self {
            LawKind::Passive { fraction } => Some([fraction; 4]),
            LawKind::RakhejaSankar { beta } => Some([1.0, beta, 1.0, beta]),
            LawKind::Nrs { beta, gamma } => Some([gamma, gamma * beta, 1.0, beta]),
            _ => None,
        }
    }
}

/// A validated law, ready to run in the cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Law {
    kind: LawKind,
    /// The built fuzzy law (its rule-set mask precomputed) when `kind` is fuzzy.
    fuzzy: Option<FuzzyLaw>,
}

impl Law {
    /// Validate `kind` and build the law.
    pub fn new(kind: LawKind) -> Result<Law, ParamError> {
        kind.validate()?;
        let fuzzy = match &kind {
            LawKind::Fuzzy(cfg) => Some(FuzzyLaw::new(cfg)?),
            _ => None,
        };
        Ok(Law { kind, fuzzy })
    }

    /// The law's configuration.
    pub fn kind(&self) -> &LawKind {
        &self.kind
    }

    /// Decide the damping for one sample. Allocation-free, branch-only.
    #[inline]
    pub fn decide(&mut self, s: &States) -> Demand {
        let d = |fraction: f64, branch: Branch| Demand { fraction, branch };
        match self.kind {
            LawKind::Passive { fraction } => d(fraction, Branch::Constant),
            LawKind::RakhejaSankar { beta } => {
                // x_r x_r' <= 0: the spring and damper forces oppose, so damping lowers x''.
                if (s.sx as i32) * (s.sv as i32) <= 0 {
                    d(1.0, Branch::Max)
                } else {
                    d(beta, Branch::Low)
                }
            }
            LawKind::Nrs { beta, gamma } => match (s.sx > 0, s.sv > 0) {
                (false, true) => d(1.0, Branch::Max),
                (true, false) => d(gamma, Branch::High),
                (true, true) => d(beta, Branch::Low),
                (false, false) => d(gamma * beta, Branch::VeryLow),
            },
            LawKind::Skyhook { beta } => {
                if (s.s_vmass as i32) * (s.sv as i32) >= 0 {
                    d(1.0, Branch::Max)
                } else {
                    d(beta, Branch::Low)
                }
            }
            LawKind::Groundhook { beta } => {
                if (s.s_vbase as i32) * (s.sv as i32) >= 0 {
                    d(beta, Branch::Low)
                } else {
                    d(1.0, Branch::Max)
                }
            }
            LawKind::Lrd { delta_m, beta } => {
                if s.x_rel.abs() >= delta_m {
                    d(1.0, Branch::Max)
                } else {
                    d(beta, Branch::Low)
                }
            }
            LawKind::Fuzzy(_) => match &self.fuzzy {
                Some(f) => d(f.fraction_of_max(f.damping(&FuzzyInputs::from_states(s, s.a_mass))), Branch::Fuzzy),
                // `new` always builds it for a fuzzy kind; the passive off state if not.
                None => d(0.0, Branch::Fuzzy),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn st(sx: i8, sv: i8) -> States {
        States { sx, sv, valid: true, ..Default::default() }
    }

    fn decide(kind: LawKind, s: States) -> Demand {
        Law::new(kind).unwrap().decide(&s)
    }

    #[test]
    fn rakheja_sankar_eq_1_24() {
        let k = LawKind::RakhejaSankar { beta: 0.2 };
        // x_r x_r' <= 0 -> zeta_max
        assert_eq!(decide(k, st(1, -1)), Demand { fraction: 1.0, branch: Branch::Max });
        assert_eq!(decide(k, st(-1, 1)), Demand { fraction: 1.0, branch: Branch::Max });
        // x_r x_r' > 0 -> beta zeta_max
        assert_eq!(decide(k, st(1, 1)), Demand { fraction: 0.2, branch: Branch::Low });
        assert_eq!(decide(k, st(-1, -1)), Demand { fraction: 0.2, branch: Branch::Low });
    }

    #[test]
    fn nrs_eq_6_1_four_states() {
        let k = LawKind::Nrs { beta: 0.1, gamma: 0.7 };
        // x_r <= 0, x_r' > 0 -> zeta_max
        assert_eq!(decide(k, st(-1, 1)), Demand { fraction: 1.0, branch: Branch::Max });
        // x_r > 0, x_r' <= 0 -> Gamma zeta_max
        assert_eq!(decide(k, st(1, -1)), Demand { fraction: 0.7, branch: Branch::High });
        // x_r > 0, x_r' > 0 -> beta zeta_max
        assert_eq!(decide(k, st(1, 1)), Demand { fraction: 0.1, branch: Branch::Low });
        // x_r <= 0, x_r' <= 0 -> Gamma beta zeta_max
        let v = decide(k, st(-1, -1));
        assert_eq!(v.branch, Branch::VeryLow);
        assert!((v.fraction - 0.07).abs() < 1e-15);
    }

    #[test]
    fn nrs_reduces_to_rs_and_passive() {
        // beta = 0, Gamma = 1 is R-S; beta = Gamma = 1 is passive (thesis 6.1).
        for (sx, sv) in [(1, 1), (1, -1), (-1, 1), (-1, -1)] {
            let a = decide(LawKind::Nrs { beta: 0.0, gamma: 1.0 }, st(sx, sv)).fraction;
            let b = decide(LawKind::RakhejaSankar { beta: 0.0 }, st(sx, sv)).fraction;
            assert_eq!(a, b);
            assert_eq!(decide(LawKind::Nrs { beta: 1.0, gamma: 1.0 }, st(sx, sv)).fraction, 1.0);
        }
    }

    #[test]
    fn skyhook_eq_1_19() {
        let k = LawKind::Skyhook { beta: 0.0 };
        let s = |vm: i8, sv: i8| States { s_vmass: vm, sv, valid: true, ..Default::default() };
        assert_eq!(decide(k, s(1, 1)).fraction, 1.0);
        assert_eq!(decide(k, s(-1, -1)).fraction, 1.0);
        assert_eq!(decide(k, s(1, -1)).fraction, 0.0);
        assert_eq!(decide(k, s(-1, 1)).fraction, 0.0);
    }

    #[test]
    fn groundhook_eq_1_20() {
        let k = LawKind::Groundhook { beta: 0.0 };
        let s = |vb: i8, sv: i8| States { s_vbase: vb, sv, valid: true, ..Default::default() };
        assert_eq!(decide(k, s(1, 1)).fraction, 0.0);
        assert_eq!(decide(k, s(-1, -1)).fraction, 0.0);
        assert_eq!(decide(k, s(1, -1)).fraction, 1.0);
        assert_eq!(decide(k, s(-1, 1)).fraction, 1.0);
    }

    #[test]
    fn lrd_eq_1_26() {
        let k = LawKind::Lrd { delta_m: 1e-3, beta: 0.3 };
        let s = |x: f64| States { x_rel: x, valid: true, ..Default::default() };
        assert_eq!(decide(k, s(1e-3)).fraction, 1.0);
        assert_eq!(decide(k, s(-2e-3)).fraction, 1.0);
        assert_eq!(decide(k, s(0.5e-3)).fraction, 0.3);
        assert_eq!(decide(k, s(-0.99e-3)).branch, Branch::Low);
    }

    /// States of a 2-DOF quarter car from its sprung (x2) and unsprung (x1) positions and velocities, with
    /// plain signs (the estimator's truth path).
    fn two_dof(x2: f64, x1: f64, v2: f64, v1: f64) -> States {
        crate::truth_states(0, x2 - x1, v2 - v1, v2, v1)
    }

    #[test]
    fn two_dof_forms_follow_eqs_1_18_1_20_1_26() {
        // The laws against their equations evaluated on the raw 2-DOF quantities, over seeded random
        // states spanning body bounce (x2' and x1' alike) and wheel hop (|x1'| >> |x2'|).
        let (beta, delta) = (0.25, 4e-3);
        let mut sky = Law::new(LawKind::Skyhook { beta }).unwrap();
        let mut ground = Law::new(LawKind::Groundhook { beta }).unwrap();
        let mut lrd = Law::new(LawKind::Lrd { delta_m: delta, beta }).unwrap();
        let mut rng = crate::rng::SplitMix64::new(118);
        let mut fired = [[0usize; 2]; 3];
        for _ in 0..20_000 {
            let v1 = rng.normal() * 0.3;
            let v2 = if rng.unit() < 0.5 { v1 + rng.normal() * 0.05 } else { rng.normal() * 0.05 };
            let (x1, x2) = (rng.normal() * 5e-3, rng.normal() * 5e-3);
            let s = two_dof(x2, x1, v2, v1);
            // eq. 1-18: zeta_max when x2' (x2' - x1') >= 0, else the off state.
            let want = if v2 * (v2 - v1) >= 0.0 { (1.0, Branch::Max) } else { (beta, Branch::Low) };
            let got = sky.decide(&s);
            assert_eq!((got.fraction, got.branch), want, "skyhook at x2' {v2}, x1' {v1}");
            fired[0][(want.1 == Branch::Max) as usize] += 1;
            // eq. 1-20: off when x1' (x2' - x1') >= 0, else zeta_max.
            let want = if v1 * (v2 - v1) >= 0.0 { (beta, Branch::Low) } else { (1.0, Branch::Max) };
            let got = ground.decide(&s);
            assert_eq!((got.fraction, got.branch), want, "groundhook at x2' {v2}, x1' {v1}");
            fired[1][(want.1 == Branch::Max) as usize] += 1;
            // eq. 1-26: zeta_max when |x2 - x1| >= delta.
            let want = if (x2 - x1).abs() >= delta { (1.0, Branch::Max) } else { (beta, Branch::Low) };
            let got = lrd.decide(&s);
            assert_eq!((got.fraction, got.branch), want, "lrd at x2 {x2}, x1 {x1}");
            fired[2][(want.1 == Branch::Max) as usize] += 1;
        }
        // Every branch of every law was exercised, many times.
        assert!(fired.iter().flatten().all(|&n| n > 1000), "{fired:?}");
    }

    #[test]
    fn two_dof_cases_by_hand() {
        let sky = LawKind::Skyhook { beta: 0.0 };
        let ground = LawKind::Groundhook { beta: 0.0 };
        // Wheel hop: body rising slowly (x2' = 0.01), wheel rising fast (x1' = 0.3): x2' - x1' < 0.
        // Skyhook: x2' (x2' - x1') = 0.01 * -0.29 < 0 -> off (a damper force would push the body up).
        // Groundhook: x1' (x2' - x1') = 0.3 * -0.29 < 0 -> zeta_max (damping resists the wheel).
        let hop = two_dof(0.0, 0.0, 0.01, 0.3);
        assert_eq!(decide(sky, hop), Demand { fraction: 0.0, branch: Branch::Low });
        assert_eq!(decide(ground, hop), Demand { fraction: 1.0, branch: Branch::Max });
        // Body bounce: body rising (0.2), wheel still (0): skyhook 0.2 * 0.2 >= 0 -> zeta_max; groundhook
        // x1' = 0 -> product 0 >= 0 -> off.
        let bounce = two_dof(0.0, 0.0, 0.2, 0.0);
        assert_eq!(decide(sky, bounce), Demand { fraction: 1.0, branch: Branch::Max });
        assert_eq!(decide(ground, bounce), Demand { fraction: 0.0, branch: Branch::Low });
        // Wheel falling away under a falling body: x2' = -0.1, x1' = -0.4, x2' - x1' = 0.3.
        // Skyhook -0.1 * 0.3 < 0 -> off; groundhook -0.4 * 0.3 < 0 -> zeta_max.
        let fall = two_dof(0.0, 0.0, -0.1, -0.4);
        assert_eq!(decide(sky, fall).branch, Branch::Low);
        assert_eq!(decide(ground, fall).branch, Branch::Max);
        // LRD on the suspension stroke x2 - x1, not on either position: both masses 10 mm up, stroke 0.
        let lrd = LawKind::Lrd { delta_m: 5e-3, beta: 0.1 };
        assert_eq!(decide(lrd, two_dof(0.010, 0.010, 0.0, 0.0)).branch, Branch::Low);
        assert_eq!(decide(lrd, two_dof(0.004, -0.002, 0.0, 0.0)).branch, Branch::Max);
        assert_eq!(decide(lrd, two_dof(-0.003, 0.0015, 0.0, 0.0)).fraction, 0.1);
    }

    #[test]
    fn fuzzy_law_demands_its_centroid_over_c_max() {
        // The law in the cycle is FuzzyLaw's damping (tested against hand-computed Mamdani results in
        // fuzzy/tests.rs) over C_max, fed v_mass, v_base (the lower end), v_rel and a_mass from the states.
        let cfg = FuzzyConfig { c_max_nspm: 8000.0, ..Default::default() };
        let mut law = Law::new(LawKind::Fuzzy(cfg)).unwrap();
        let reference = FuzzyLaw::new(&cfg).unwrap();
        let mut rng = crate::rng::SplitMix64::new(104);
        let mut seen = (f64::INFINITY, f64::NEG_INFINITY);
        for _ in 0..2000 {
            let (v2, v1, a2) = (rng.normal() * 0.3, rng.normal() * 0.3, rng.normal() * 4.0);
            let s = crate::truth_states(0, 0.0, v2 - v1, v2, v1).with_a_mass(a2);
            let got = law.decide(&s);
            let c = reference.damping(&FuzzyInputs { v_mass: v2, v_unsprung: v1, a_mass: a2, v_rel: v2 - v1 });
            assert_eq!(got, Demand { fraction: c / 8000.0, branch: Branch::Fuzzy }, "at {v2} {v1} {a2}");
            seen = (seen.0.min(got.fraction), seen.1.max(got.fraction));
        }
        // The output moved over a good part of its range: centroids span [0.13, 0.87] of [C_min, C_max],
        // but with all three tables on, any input near 0 votes "medium" (docs/fuzzy.md), so random
        // inputs reach the top more easily than the bottom.
        assert!(seen.1 > 0.8 && seen.1 - seen.0 > 0.3, "{seen:?}");
        // The acceleration reaches the law: with only Table 16 enabled, a_mass alone moves the output.
        let only_acc = FuzzyConfig {
            rule_sets: crate::fuzzy::RuleSets {
                sprung_velocity: false,
                unsprung_velocity: false,
                sprung_acceleration: true,
            },
            ..cfg
        };
        let mut law = Law::new(LawKind::Fuzzy(only_acc)).unwrap();
        let s = crate::truth_states(0, 0.0, 0.3, 0.1, -0.2);
        assert_ne!(law.decide(&s.with_a_mass(5.0)).fraction, law.decide(&s.with_a_mass(-5.0)).fraction);
    }

    #[test]
    fn fuzzy_law_config_and_params() {
        #[derive(serde::Deserialize)]
        struct Doc {
            law: LawKind,
        }
        let doc: Doc = toml::from_str("[law]\nlaw = \"fuzzy\"\n").unwrap();
        assert_eq!(doc.law, LawKind::Fuzzy(FuzzyConfig::default()));
        assert_eq!(doc.law, LawKind::from_name("fuzzy").unwrap());
        let doc: Doc = toml::from_str("[law]\nlaw = \"fuzzy\"\nc_max_nspm = 6000.0\n").unwrap();
        assert_eq!(doc.law.param("c_max_nspm"), Some(6000.0));
        assert_eq!((doc.law.id(), doc.law.name()), (6, "fuzzy"));
        assert!(toml::from_str::<Doc>("[law]\nlaw = \"fuzzy\"\nbeta = 0.1\n").is_err());
        // Errors name the law's parameter, as the config spells it.
        let bad = LawKind::Fuzzy(FuzzyConfig { c_min_nspm: 9000.0, c_max_nspm: 8000.0, ..Default::default() });
        let e = Law::new(bad).unwrap_err();
        assert_eq!(e.param, "law.c_max_nspm");
        assert!(e.to_string().contains("law.c_min_nspm = 9000"), "{e}");
        let k = LawKind::from_name("fuzzy").unwrap().with_param("c_max_nspm", 16000.0).unwrap();
        assert_eq!(k.param("c_max_nspm"), Some(16000.0));
        let e = k.with_param("beta", 0.1).unwrap_err();
        assert!(e.to_string().contains("c_min_nspm, c_max_nspm"), "{e}");
        assert!(k.with_param("c_min_nspm", -1.0).is_err());
        assert_eq!(k.quadrant_fractions(), None);
    }

    #[test]
    fn passive_constant() {
        assert_eq!(
            decide(LawKind::Passive { fraction: 0.4 }, st(1, 1)),
            Demand { fraction: 0.4, branch: Branch::Constant }
        );
    }

    #[test]
    fn bad_parameters_are_named() {
        let e = Law::new(LawKind::Nrs { beta: 0.8, gamma: 0.6 }).unwrap_err();
        assert_eq!(e.param, "law.beta");
        assert!(e.to_string().contains("law.gamma"), "{e}");
        let e = Law::new(LawKind::RakhejaSankar { beta: 1.5 }).unwrap_err();
        assert!(e.to_string().contains("[0, 1]"), "{e}");
        let e = Law::new(LawKind::Lrd { delta_m: -1.0, beta: 0.0 }).unwrap_err();
        assert_eq!(e.param, "law.delta_m");
        assert!(Law::new(LawKind::Passive { fraction: f64::NAN }).is_err());
        let e = LawKind::from_name("fuzzzy").unwrap_err();
        assert!(e.to_string().contains("rakheja-sankar"), "{e}");
        let e = LawKind::from_name("rs").unwrap().with_param("gamma", 0.5).unwrap_err();
        assert!(e.to_string().contains("beta"), "{e}");
    }

    #[test]
    fn quadrants_match_polar_rules() {
        // eq. 3-14: R-S is zeta_max in Q1 and Q3, beta elsewhere.
        assert_eq!(LawKind::RakhejaSankar { beta: 0.2 }.quadrant_fractions(), Some([1.0, 0.2, 1.0, 0.2]));
        // The quadrant fractions agree with what decide() does on a point in each quadrant.
        let k = LawKind::Nrs { beta: 0.1, gamma: 0.7 };
        let q = k.quadrant_fractions().unwrap();
        let signs = [(1, -1), (-1, -1), (-1, 1), (1, 1)];
        for (i, (sx, sv)) in signs.into_iter().enumerate() {
            assert!((decide(k, st(sx, sv)).fraction - q[i]).abs() < 1e-15, "quadrant {}", i + 1);
        }
    }
}
