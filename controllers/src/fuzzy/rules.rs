//! The rule bases of thesis Tables 14, 15 and 16, as data.
//!
//! Each table has nine rules over (a first variable, V_rel), with the same three terms per variable. A
//! rule's strength is the min of its two antecedent grades (Mamdani AND); the strength of an output term
//! is the max over all enabled rules that conclude it (Mamdani OR).

/// Input term index: negative.
pub const NEG: usize = 0;
/// Input term index: neutral.
pub const NEU: usize = 1;
/// Input term index: positive.
pub const POS: usize = 2;

/// Output term index: small.
pub const SMALL: usize = 0;
/// Output term index: medium.
pub const MEDIUM: usize = 1;
/// Output term index: large.
pub const LARGE: usize = 2;

/// `RULES[set][first][rel]`: the output term of rule set `set` (0: Table 14, V_abs of the sprung mass;
/// 1: Table 15, V_abs-w of the unsprung mass; 2: Table 16, a_abs of the sprung mass) when its first
/// variable is term `first` and V_rel is term `rel`. Items 1-9 of each table are read row by row
/// (`first` = negative, neutral, positive; within it `rel` = negative, neutral, positive).
pub const RULES: [[[usize; 3]; 3]; 3] = [
    // Table 14 (skyhook-like: same signs -> large).
    [[LARGE, MEDIUM, SMALL], [MEDIUM, MEDIUM, MEDIUM], [SMALL, MEDIUM, LARGE]],
    // Table 15 (groundhook-like: same signs -> small).
    [[SMALL, MEDIUM, LARGE], [MEDIUM, MEDIUM, MEDIUM], [LARGE, MEDIUM, SMALL]],
    // Table 16 (acceleration: same signs -> large).
    [[LARGE, MEDIUM, SMALL], [MEDIUM, MEDIUM, MEDIUM], [SMALL, MEDIUM, LARGE]],
];

/// Output-term strengths `[small, medium, large]` from the grades of each set's first variable
/// (`firsts[set]`), the grades of V_rel and which sets are enabled.
#[inline]
pub fn strengths(firsts: &[[f64; 3]; 3], rel: &[f64; 3], enabled: &[bool; 3]) -> [f64; 3] {
    let mut w = [0.0f64; 3];
    for set in 0..3 {
        if !enabled[set] {
            continue;
        }
        for (first, &g1) in firsts[set].iter().enumerate() {
            for (r, &g2) in rel.iter().enumerate() {
                let term = RULES[set][first][r];
                w[term] = w[term].max(g1.min(g2));
            }
        }
    }
    w
}
