use super::rules::{LARGE, MEDIUM, NEG, NEU, POS, SMALL};
use super::*;
use crate::rng::SplitMix64;

/// The rules as printed in the thesis, items 1-9 of Tables 14, 15 and 16 (V_abs, V_abs-w, a_abs).
const TABLES: [[&str; 9]; 3] = [
    [
        "If V_{abs} is negative and V_{rel} is negative, then ζ is large",
        "If V_{abs} is negative and V_{rel} is neutral, then ζ is medium",
        "If V_{abs} is negative and V_{rel} is positive, then ζ is small",
        "If V_{abs} is neutral and V_{rel} is negative, then ζ is medium",
        "If V_{abs} is neutral and V_{rel} is neutral, then ζ is medium",
        "If V_{abs} is neutral and V_{rel} is positive, then ζ is medium",
        "If V_{abs} is positive and V_{rel} is negative, then ζ is small",
        "If V_{abs} is positive and V_{rel} is neutral, then ζ is medium",
        "If V_{abs} is Positive and V_{rel} is positive, then ζ is large",
    ],
    [
        "If V_{abs-w} is negative and V_{rel} is negative, then ζ is small",
        "If V_{abs-w} is negative and V_{rel} is neutral, then ζ is medium",
        "If V_{abs-w} is negative and V_{rel} is positive, then ζ is large",
        "If V_{abs-w} is neutral and V_{rel} is negative, then ζ is medium",
        "If V_{abs-w} is neutral and V_{rel} is neutral, then ζ is medium",
        "If V_{abs-w} is neutral and V_{rel} is positive, then ζ is medium",
        "If V_{abs-w} is positive and V_{rel} is negative, then ζ is large",
        "If V_{abs-w} is positive and V_{rel} is neutral, then ζ is medium",
        "If V_{abs-w} is positive and V_{rel} is positive, then ζ is small",
    ],
    [
        "If a_{abs} is negative and V_{rel} is negative, then ζ is large",
        "If a_{abs} is negative and V_{rel} is neutral, then ζ is medium",
        "If a_{abs} is negative and V_{rel} is positive, then ζ is small",
        "If a_{abs} is neutral and V_{rel} is negative, then ζ is medium",
        "If a_{abs} is neutral and V_{rel} is neutral, then ζ is medium",
        "If a_{abs} is neutral and V_{rel} is positive, then ζ is medium",
        "If a_{abs} is positive and V_{rel} is negative, then ζ is small",
        "If a_{abs} is positive and V_{rel} is neutral, then ζ is medium",
        "If a_{abs} is Positive and V_{rel} is positive, then ζ is large",
    ],
];

fn only(set: usize) -> FuzzyConfig {
    let mut c = FuzzyConfig::default();
    let mut on = [false; 3];
    on[set] = true;
    c.rule_sets = RuleSets { sprung_velocity: on[0], unsprung_velocity: on[1], sprung_acceleration: on[2] };
    c
}

/// A crisp value fully in `term` (0 neg, 1 neu, 2 pos) of `sets`.
fn crisp(sets: &InputSets, term: usize) -> f64 {
    [-2.0 * sets.support, 0.0, 2.0 * sets.support][term]
}

#[test]
fn rules_follow_tables_14_15_16() {
    let word = |w: &str| match w.to_lowercase().as_str() {
        "negative" => NEG,
        "neutral" => NEU,
        "positive" => POS,
        "small" => SMALL,
        "medium" => MEDIUM,
        "large" => LARGE,
        other => panic!("unknown term {other}"),
    };
    for (set, table) in TABLES.iter().enumerate() {
        let law = FuzzyLaw::new(&only(set)).unwrap();
        let cfg = law.config();
        for (item, rule) in table.iter().enumerate() {
            // "If X is A and V_{rel} is B, then ζ is C"
            let w: Vec<&str> = rule.split([' ', ',']).filter(|s| !s.is_empty()).collect();
            let (first, rel, out) = (word(w[3]), word(w[7]), word(w[11]));
            assert_eq!(rules::RULES[set][first][rel], out, "table {} item {}", 14 + set, item + 1);
            // End to end: inputs fully in the rule's antecedents fire that rule alone, at strength 1.
            let mut x = FuzzyInputs { v_rel: crisp(&cfg.v_rel, rel), ..Default::default() };
            match set {
                0 => x.v_mass = crisp(&cfg.v_mass, first),
                1 => x.v_unsprung = crisp(&cfg.v_unsprung, first),
                _ => x.a_mass = crisp(&cfg.a_mass, first),
            }
            let mut want = [0.0; 3];
            want[out] = 1.0;
            assert_eq!(law.strengths(&x), want, "table {} item {}", 14 + set, item + 1);
            let alone = law.config().c_max_nspm * centroid(&cfg.output, &want);
            assert!((law.damping(&x) - alone).abs() < 1e-9);
        }
    }
}

/// Membership sets with round numbers for the hand computations: velocities neutral on [-0.1, 0.1],
/// fully negative/positive beyond 0.3 m/s (so a grade is (|x| - 0.1) / 0.2); acceleration 1 and 3 m/s^2.
/// Output sets the default thirds: small 1 on [0, 1/6] -> 0 at 1/3; medium 0 at 1/6 -> 1 on [1/3, 2/3]
/// -> 0 at 5/6; large 0 at 2/3 -> 1 on [5/6, 1]. C_max = 12000, C_min = 0.
fn hand_cfg() -> FuzzyConfig {
    let v = InputSets { core: 0.1, support: 0.3 };
    FuzzyConfig {
        v_mass: v,
        v_unsprung: v,
        v_rel: v,
        a_mass: InputSets { core: 1.0, support: 3.0 },
        ..Default::default()
    }
}

/// Strengths equal to 1e-12 (the grades' divisions round, e.g. (0.2 - 0.1) / 0.2 = 0.5000000000000001).
fn close3(got: [f64; 3], want: [f64; 3]) {
    assert!(got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-12), "{got:?} vs {want:?}");
}

#[test]
fn surface_matches_hand_computed_mamdani() {
    // Point 1, all three tables. v_mass = 0.2: neu 0.5, pos 0.5. v_unsprung = 0: neu 1. a_mass = 0: neu 1.
    // v_rel = 0.2: neu 0.5, pos 0.5.
    //   T14: (pos,pos) L min(.5,.5) = .5; (pos,neu) M .5; (neu,pos) M .5; (neu,neu) M .5.
    //   T15, T16: first variable neutral -> every rule M; (neu,neu) and (neu,pos) at .5.
    //   => w = [S 0, M .5, L .5].
    // Aggregate: 0 on [0, 1/6]; medium's ramp 6 (u - 1/6) up to .5 at u = 1/4; then .5 to u = 1 (medium
    // clipped at .5 until 3/4, where its falling ramp meets large's rising ramp at .5, large after).
    //   area   = 1/2 * 1/12 * 1/2 + 1/2 * 3/4 = 1/48 + 18/48 = 19/48
    //   moment = int_{1/6}^{1/4} 6 (u - 1/6) u du + 1/2 (1 - 1/16) / 2 = 1/216 + 15/64 = 3304/13824
    //   u* = (3304/13824) / (19/48) = 0.6038011696 -> C = 7245.614035 N s/m.
    let law = FuzzyLaw::new(&hand_cfg()).unwrap();
    let p1 = FuzzyInputs { v_mass: 0.2, v_unsprung: 0.0, a_mass: 0.0, v_rel: 0.2 };
    close3(law.strengths(&p1), [0.0, 0.5, 0.5]);
    let want = 12000.0 * (3304.0 / 13824.0) / (19.0 / 48.0);
    assert!((law.damping(&p1) - want).abs() < 1e-9, "{} vs {want}", law.damping(&p1));

    // Point 2, Table 14 alone. v_mass = -0.2: neg 0.5, neu 0.5. v_rel = 0.15: neu 0.75, pos 0.25.
    //   (neg,neu) M .5; (neg,pos) S .25; (neu,neu) M .5; (neu,pos) M .25 => w = [S .25, M .5, L 0].
    // Aggregate: .25 on [0, 5/24] (small clipped; medium's ramp passes .25 at 1/6 + 1/24 = 5/24), medium's
    // ramp to .5 at 1/4, .5 to 3/4, medium's falling ramp to 0 at 5/6, 0 after.
    //   area   = .25 * 5/24 + (.25 + .5)/2 * 1/24 + .5 * 1/2 + .5 * 1/12 / 2 = 5/96 + 1/64 + 1/4 + 1/48
    //          = 65/192
    //   moment = .25 (5/24)^2 / 2 + (1/24)(5/24 * 1 + 1/4 * 1.25)/6 + .5 (9/16 - 1/16)/2
    //            + (1/12)(3/4 * 1 + 5/6 * .5)/6 = 25/4608 + 25/6912 + 1/8 + 7/432
    //   u* = 2077/4680 = 0.4438034188 -> C = 5325.641026 N s/m.
    let mut c2 = hand_cfg();
    c2.rule_sets = RuleSets { sprung_velocity: true, unsprung_velocity: false, sprung_acceleration: false };
    let law2 = FuzzyLaw::new(&c2).unwrap();
    let p2 = FuzzyInputs { v_mass: -0.2, v_unsprung: 0.0, a_mass: 0.0, v_rel: 0.15 };
    close3(law2.strengths(&p2), [0.25, 0.5, 0.0]);
    let want = 12000.0 * 2077.0 / 4680.0;
    assert!((law2.damping(&p2) - want).abs() < 1e-9, "{} vs {want}", law2.damping(&p2));

    // Point 3, all tables, every input saturated: v_mass = 1 (pos), v_unsprung = 1 (pos), a_mass = -5
    // (neg), v_rel = 1 (pos). T14 (pos,pos) L 1; T15 (pos,pos) S 1; T16 (neg,pos) S 1 => w = [1, 0, 1].
    // small and large in full are mirror images: u* = 1/2 exactly -> C = 6000 N s/m.
    let p3 = FuzzyInputs { v_mass: 1.0, v_unsprung: 1.0, a_mass: -5.0, v_rel: 1.0 };
    close3(law.strengths(&p3), [1.0, 0.0, 1.0]);
    assert!((law.damping(&p3) - 6000.0).abs() < 1e-9);

    // Point 4, small alone in full (T14 (pos,neg)): area 1/6 + 1/12 = 1/4, moment 1/72 + 1/54 = 7/216,
    // u* = 7/54 = 0.1296296 -> C = 1555.5556 N s/m, the law's lowest output.
    let p4 = FuzzyInputs { v_mass: 1.0, v_rel: -1.0, ..Default::default() };
    close3(law2.strengths(&p4), [1.0, 0.0, 0.0]);
    assert!((law2.damping(&p4) - 12000.0 * 7.0 / 54.0).abs() < 1e-9);
    assert!((law2.output_range().0 - 12000.0 * 7.0 / 54.0).abs() < 1e-9);
    assert!((law2.output_range().1 - 12000.0 * 47.0 / 54.0).abs() < 1e-9);
}

/// The centroid by the midpoint rule on `n` cells: the discretised alternative, for comparison.
fn centroid_sampled(o: &OutputSets, w: &[f64; 3], n: usize) -> f64 {
    let (mut a, mut m) = (0.0, 0.0);
    for k in 0..n {
        let u = (k as f64 + 0.5) / n as f64;
        let y = (0..3).map(|j| membership::trapezoid(o.corners(j), u).min(w[j])).fold(0.0, f64::max);
        a += y;
        m += y * u;
    }
    m / a
}

#[test]
fn exact_centroid_agrees_with_fine_sampling() {
    // The midpoint rule's error on a piecewise-linear set is O(h^2) per kink, times the slope jump (up to
    // 1 / ramp width): measured 8e-8 of the universe at n = 20 000 cells and 6e-4 at n = 200 (the
    // grid a discretised centroid could afford at 2 kHz) over these random sets.
    let mut rng = SplitMix64::new(14);
    let (mut worst_fine, mut worst_coarse) = (0.0f64, 0.0f64);
    for _ in 0..300 {
        let support = rng.range(0.05, 0.5);
        let o = OutputSets { core: rng.range(0.0, support * 0.99), support };
        let mut w = [rng.unit(), rng.unit(), rng.unit()];
        w[(rng.next_u64() % 3) as usize] = rng.range(0.5, 1.0);
        let exact = centroid(&o, &w);
        worst_fine = worst_fine.max((exact - centroid_sampled(&o, &w, 20_000)).abs());
        worst_coarse = worst_coarse.max((exact - centroid_sampled(&o, &w, 200)).abs());
    }
    println!("exact vs midpoint rule: {worst_fine:.1e} at n = 20000, {worst_coarse:.1e} at n = 200");
    assert!(worst_fine < 1e-7, "{worst_fine}");
    // The sampled one at n = 200 is measurably worse: the exact one is doing work the grid does not.
    assert!(worst_coarse > 10.0 * worst_fine);
}

#[test]
fn symmetric_inputs_give_symmetric_outputs() {
    // Every table is unchanged by negating both its inputs ((neg,neg) <-> (pos,pos) have the same
    // conclusion, neutral maps to itself), and negating V_rel alone swaps small and large, keeping medium.
    // With input sets symmetric about 0 and output sets symmetric about u = 1/2 this gives exactly:
    //   (1) all four inputs negated -> the same C;
    //   (2) V_rel negated alone (equivalently, the three absolute variables negated) -> C_min + C_max - C.
    let mut rng = SplitMix64::new(16);
    let mut cfg = FuzzyConfig { c_min_nspm: 500.0, ..hand_cfg() };
    for k in 0..20_000 {
        if k % 1000 == 0 {
            cfg.rule_sets.unsprung_velocity = k % 2000 == 0;
        }
        let law = FuzzyLaw::new(&cfg).unwrap();
        let x = FuzzyInputs {
            v_mass: rng.range(-0.5, 0.5),
            v_unsprung: rng.range(-0.5, 0.5),
            a_mass: rng.range(-4.0, 4.0),
            v_rel: rng.range(-0.5, 0.5),
        };
        let neg = FuzzyInputs { v_mass: -x.v_mass, v_unsprung: -x.v_unsprung, a_mass: -x.a_mass, v_rel: -x.v_rel };
        assert_eq!(law.strengths(&neg), law.strengths(&x));
        assert_eq!(law.damping(&neg), law.damping(&x), "{x:?}");
        let flip = FuzzyInputs { v_rel: -x.v_rel, ..x };
        let [s, m, l] = law.strengths(&x);
        assert_eq!(law.strengths(&flip), [l, m, s]);
        let mirrored = cfg.c_min_nspm + cfg.c_max_nspm - law.damping(&x);
        assert!((law.damping(&flip) - mirrored).abs() < 1e-8, "{x:?}: {} vs {mirrored}", law.damping(&flip));
        let abs_flip = FuzzyInputs { v_rel: x.v_rel, ..neg };
        assert!((law.damping(&abs_flip) - mirrored).abs() < 1e-8);
    }
}

#[test]
fn outputs_bounded_and_finite_for_any_input() {
    let mut rng = SplitMix64::new(2000);
    let specials = [0.0, -0.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX, f64::MIN, 1e-300, -5e-324];
    let pick = |rng: &mut SplitMix64| -> f64 {
        match rng.next_u64() % 4 {
            0 => specials[(rng.next_u64() % specials.len() as u64) as usize],
            1 => rng.normal() * 10f64.powf(rng.range(-6.0, 6.0)),
            _ => rng.range(-2.0, 2.0),
        }
    };
    let mut law = FuzzyLaw::new(&FuzzyConfig::default()).unwrap();
    for k in 0..50_000 {
        // A fresh random valid configuration every 500 samples.
        if k % 500 == 1 {
            let sets = |rng: &mut SplitMix64| {
                let support = 10f64.powf(rng.range(-3.0, 2.0));
                InputSets { core: support * rng.range(0.0, 0.99), support }
            };
            let support = rng.range(0.01, 0.5);
            let c_min = rng.range(0.0, 5000.0);
            law = FuzzyLaw::new(&FuzzyConfig {
                c_min_nspm: c_min,
                c_max_nspm: c_min + rng.range(1.0, 30_000.0),
                v_mass: sets(&mut rng),
                v_unsprung: sets(&mut rng),
                a_mass: sets(&mut rng),
                v_rel: sets(&mut rng),
                output: OutputSets { core: support * rng.range(0.0, 0.99), support },
                rule_sets: RuleSets {
                    sprung_velocity: true,
                    unsprung_velocity: rng.unit() < 0.5,
                    sprung_acceleration: rng.unit() < 0.5,
                },
            })
            .unwrap();
        }
        let x = FuzzyInputs {
            v_mass: pick(&mut rng),
            v_unsprung: pick(&mut rng),
            a_mass: pick(&mut rng),
            v_rel: pick(&mut rng),
        };
        let c = law.damping(&x);
        let (lo, hi) = law.output_range();
        let cfg = law.config();
        assert!(c.is_finite(), "{x:?}");
        assert!(c >= cfg.c_min_nspm && c <= cfg.c_max_nspm, "{c} for {x:?}");
        let slack = 1e-9 * cfg.c_max_nspm;
        assert!(c >= lo - slack && c <= hi + slack, "{c} outside [{lo}, {hi}] for {x:?}");
        let f = law.fraction_of_max(c);
        assert!((0.0..=1.0).contains(&f));
        // Some rule always fires at >= 1/2: the sets partition each input.
        assert!(law.strengths(&x).iter().copied().fold(0.0, f64::max) >= 0.5);
    }
}

#[test]
fn defaults_config_and_errors() {
    let d = FuzzyLaw::new(&FuzzyConfig::default()).unwrap();
    assert_eq!((d.config().c_min_nspm, d.config().c_max_nspm), (0.0, 12000.0));
    assert_eq!(d.fraction_of_max(6000.0), 0.5);
    assert_eq!(d.fraction_of_max(f64::NAN), 0.0);
    assert_eq!(d.fraction_of_max(-1.0), 0.0);
    assert_eq!(d.fraction_of_max(1e9), 1.0);
    // Zero inputs: everything neutral, every rule's conclusion at (neu, neu) is medium -> the middle.
    assert_eq!(d.strengths(&FuzzyInputs::default()), [0.0, 1.0, 0.0]);
    assert!((d.damping(&FuzzyInputs::default()) - 6000.0).abs() < 1e-9);
    let s = States { v_mass: 0.1, v_base: -0.2, v_rel: 0.3, ..Default::default() };
    assert_eq!(
        FuzzyInputs::from_states(&s, 2.0),
        FuzzyInputs { v_mass: 0.1, v_unsprung: -0.2, a_mass: 2.0, v_rel: 0.3 }
    );

    let parsed: FuzzyConfig = toml::from_str("c_max_nspm = 20000\n[v_rel]\ncore = 0.01\nsupport = 0.2\n").unwrap();
    assert_eq!(parsed.c_max_nspm, 20000.0);
    assert_eq!(parsed.v_rel, InputSets { core: 0.01, support: 0.2 });
    assert_eq!(parsed.a_mass, FuzzyConfig::default().a_mass);
    assert!(toml::from_str::<FuzzyConfig>("c_maxx = 1").is_err());
    assert!(toml::from_str::<FuzzyConfig>("[v_rel]\ncore = 0.1\n").is_err(), "both breakpoints needed");

    let bad = |edit: &dyn Fn(&mut FuzzyConfig)| {
        let mut c = FuzzyConfig::default();
        edit(&mut c);
        FuzzyLaw::new(&c).unwrap_err().param
    };
    assert_eq!(bad(&|c| c.c_max_nspm = -1.0), "fuzzy.c_max_nspm");
    assert_eq!(bad(&|c| c.c_max_nspm = c.c_min_nspm), "fuzzy.c_max_nspm");
    assert_eq!(bad(&|c| c.c_min_nspm = f64::NAN), "fuzzy.c_min_nspm");
    assert_eq!(bad(&|c| c.v_mass.support = c.v_mass.core), "fuzzy.v_mass.support");
    assert_eq!(bad(&|c| c.a_mass.core = -0.1), "fuzzy.a_mass.core");
    assert_eq!(bad(&|c| c.v_unsprung.support = f64::INFINITY), "fuzzy.v_unsprung.support");
    assert_eq!(bad(&|c| c.output.support = 0.6), "fuzzy.output.support");
    assert_eq!(bad(&|c| c.output.core = 0.4), "fuzzy.output.support");
    assert_eq!(
        bad(&|c| c.rule_sets =
            RuleSets { sprung_velocity: false, unsprung_velocity: false, sprung_acceleration: false }),
        "fuzzy.rule_sets"
    );
}
