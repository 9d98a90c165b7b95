//! Exact centroid of the Mamdani output set, allocation-free.
//!
//! The aggregated set `mu(u) = max_k min(w_k, T_k(u))` is piecewise linear. Between consecutive points
//! of {the corners of the three trapezoids, the points where each ramp meets its clip level w_k, 0, 1}
//! every clipped set is linear, so `mu` is linear except where two clipped sets cross; those crossings
//! are found per segment and the segment split there. Each linear piece is integrated exactly
//! (area `h (y0 + y1) / 2`, moment `h (x0 (2 y0 + y1) + x1 (y0 + 2 y1)) / 6`), so the centroid is exact up
//! to f64 rounding: no discretisation, no resolution to choose.

use super::membership::{trapezoid, OutputSets};

/// Breakpoints: 0 and 1, then per set its 4 corners and 2 clip points.
const MAX_POINTS: usize = 2 + 3 * 6;

/// Centroid in [0, 1] of `max_k min(w[k], set_k(u))`. With every strength 0 (impossible for the
/// partitioning input sets, but guarded) it returns 0.5, the middle of the universe.
pub fn centroid(sets: &OutputSets, w: &[f64; 3]) -> f64 {
    let corners = [sets.corners(0), sets.corners(1), sets.corners(2)];
    let w = w.map(|x| if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) });
    let mut pts = [0.0f64; MAX_POINTS];
    let mut n = 0;
    let mut push = |x: f64| {
        if n < MAX_POINTS {
            pts[n] = x.clamp(0.0, 1.0);
            n += 1;
        }
    };
    push(0.0);
    push(1.0);
    for (t, &wk) in corners.iter().zip(w.iter()) {
        for &c in t {
            push(c);
        }
        // Where the rising ramp reaches wk and where the falling ramp leaves it.
        push(t[0] + wk * (t[1] - t[0]));
        push(t[3] - wk * (t[3] - t[2]));
    }
    // Insertion sort: 20 values, no allocation.
    for i in 1..n {
        let mut j = i;
        while j > 0 && pts[j - 1] > pts[j] {
            pts.swap(j - 1, j);
            j -= 1;
        }
    }
    let f = |k: usize, u: f64| trapezoid(corners[k], u).min(w[k]);
    // The three clipped sets at every breakpoint, once.
    let mut vals = [[0.0f64; 3]; MAX_POINTS];
    for (v, &u) in vals.iter_mut().zip(&pts[..n]) {
        *v = [f(0, u), f(1, u), f(2, u)];
    }
    let (mut area, mut moment) = (0.0f64, 0.0f64);
    let mut piece = |x0: f64, y0: f64, x1: f64, y1: f64| {
        let h = x1 - x0;
        area += h * (y0 + y1) / 2.0;
        moment += h * (x0 * (2.0 * y0 + y1) + x1 * (y0 + 2.0 * y1)) / 6.0;
    };
    let top = |v: &[f64; 3]| v[0].max(v[1]).max(v[2]);
    for s in 1..n {
        let (x0, x1) = (pts[s - 1], pts[s]);
        if x1 <= x0 {
            continue;
        }
        let (v0, v1) = (vals[s - 1], vals[s]);
        // Crossings of the three clipped sets inside the segment (each is linear here): the max of
        // linear functions is linear between them.
        let mut cuts = [x1; 3];
        let mut m = 0;
        for (a, b) in [(0, 1), (0, 2), (1, 2)] {
            let d0 = v0[a] - v0[b];
            let d1 = v1[a] - v1[b];
            if d0 * d1 < 0.0 {
                cuts[m] = (x0 + (x1 - x0) * d0 / (d0 - d1)).clamp(x0, x1);
                m += 1;
            }
        }
        cuts[..m].sort_unstable_by(f64::total_cmp);
        let (mut from, mut y_from) = (x0, top(&v0));
        for &c in &cuts[..m] {
            // Each set at the cut, by linear interpolation within the segment.
            let t = (c - x0) / (x1 - x0);
            let y = top(&[0, 1, 2].map(|k| v0[k] + t * (v1[k] - v0[k])));
            piece(from, y_from, c, y);
            (from, y_from) = (c, y);
        }
        piece(from, y_from, x1, top(&v1));
    }
    if area > 0.0 && moment.is_finite() {
        (moment / area).clamp(0.0, 1.0)
    } else {
        0.5
    }
}
