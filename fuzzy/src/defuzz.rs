//! Defuzzification of Mamdani outputs: exact (piecewise-linear pieces in
//! closed form, adaptive Gauss-Kronrod elsewhere) or fuzzylite-style sampled.

use crate::engine::{Integration, OutputDef};
use crate::limits::MAX_QUADRATURE_INTERVALS;
use crate::norm::{SNorm, TNorm};
use crate::variable::Defuzzifier;

/// One activated term: a rule's conclusion `output IS term` with its degree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Act {
    pub term: usize,
    pub degree: f64,
    pub implication: TNorm,
}

/// Preallocated buffers of one output, linear in the number of its
/// activations (rule conclusions).
#[derive(Debug, Clone)]
pub(crate) struct Work {
    merged: Vec<Act>,
    /// Per term: its kinks are among the breakpoints already.
    seen: Vec<bool>,
    breaks: Vec<f64>,
    raw: Vec<(f64, f64)>,
    clips: Vec<f64>,
    lines: Vec<(f64, f64)>,
    cuts: Vec<f64>,
    cursors: Vec<usize>,
    samples: Vec<f64>,
    events: Vec<f64>,
}

impl Work {
    /// Buffers for `n_acts` activations.
    pub fn new(def: &OutputDef, n_acts: usize) -> Work {
        let kinks: usize = def.terms.iter().map(|t| t.kinks.len()).sum();
        Work {
            merged: Vec::with_capacity(n_acts),
            seen: vec![false; def.terms.len()],
            // the range's ends and each term's kinks once
            breaks: Vec::with_capacity(2 + kinks),
            raw: Vec::with_capacity(n_acts),
            clips: Vec::with_capacity(n_acts + 2),
            lines: Vec::with_capacity(n_acts),
            // the upper envelope of n lines has at most n pieces
            cuts: Vec::with_capacity(n_acts + 2),
            cursors: Vec::with_capacity(n_acts),
            samples: Vec::with_capacity((EVENT_CELLS + 1) * n_acts),
            // per cell: one clipping point per activation, one change of the maximum
            events: Vec::with_capacity(2 + EVENT_CELLS * (n_acts + 1)),
        }
    }
}

#[inline]
fn agg(def: &OutputDef, acts: &[Act], x: f64) -> f64 {
    let mut mu = 0.0;
    for a in acts {
        let m = def.terms[a.term].membership(x);
        let implied = a.implication.apply(m, a.degree);
        // f64::max would drop a NaN: report it instead
        if implied.is_nan() {
            return implied;
        }
        mu = def.aggregation.apply(mu, implied);
    }
    mu
}

/// The crisp value, or `None` if the set is empty (no area / no maximum).
/// A value that is not finite means the set was not finite somewhere (see
/// [`non_finite_term`]).
pub(crate) fn defuzzify(def: &OutputDef, acts: &[Act], work: &mut Work) -> Option<f64> {
    match def.integration {
        Integration::Sampled { resolution } => sampled(def, acts, resolution),
        Integration::Exact => exact(def, acts, work),
    }
}

/// After a set came out not finite: an activation whose implied membership
/// is not finite at a probe of the range (a grid, and the term's
/// parameters), as `(term, x, value)`.
pub(crate) fn non_finite_term(def: &OutputDef, acts: &[Act]) -> Option<(usize, f64, f64)> {
    const PROBES: usize = 1024;
    let (lo, hi) = (def.lo, def.hi);
    for a in acts {
        let term = &def.terms[a.term];
        let grid = (0..=PROBES).map(|i| lo + (hi - lo) * i as f64 / PROBES as f64);
        let own = term
            .term
            .shape()
            .parameters()
            .into_iter()
            .chain(term.kinks.iter().copied());
        for x in grid.chain(own.filter(|x| (lo..=hi).contains(x))) {
            let v = a.implication.apply(term.membership(x), a.degree);
            if !v.is_finite() {
                return Some((a.term, x, v));
            }
        }
    }
    None
}

// ---- fuzzylite-compatible sampling ----------------------------------------

const MACHEPS: f64 = 1e-6;
fn fl_eq(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() < MACHEPS
}
fn fl_gt(a: f64, b: f64) -> bool {
    !fl_eq(a, b) && a > b
}
fn fl_lt(a: f64, b: f64) -> bool {
    !fl_eq(a, b) && a < b
}
fn fl_ge(a: f64, b: f64) -> bool {
    fl_eq(a, b) || a > b
}
fn fl_le(a: f64, b: f64) -> bool {
    fl_eq(a, b) || a < b
}

fn sampled(def: &OutputDef, acts: &[Act], n: usize) -> Option<f64> {
    let (lo, hi) = (def.lo, def.hi);
    let dx = (hi - lo) / n as f64;
    let x_at = |i: usize| lo + (i as f64 + 0.5) * dx;
    match def.defuzzifier {
        Defuzzifier::Centroid => {
            let (mut m, mut a) = (0.0, 0.0);
            for i in 0..n {
                let x = x_at(i);
                let y = agg(def, acts, x);
                if !y.is_finite() {
                    return Some(y);
                }
                m += y * x;
                a += y;
            }
            (a > 0.0).then(|| m / a)
        }
        Defuzzifier::Bisector => {
            let (mut left, mut right) = (0usize, 0usize);
            let (mut la, mut ra) = (0.0, 0.0);
            let (mut xl, mut xr) = (lo, hi);
            for _ in 0..n {
                if fl_le(la, ra) {
                    xl = lo + (left as f64 + 0.5) * dx;
                    la += agg(def, acts, xl);
                    left += 1;
                } else {
                    xr = hi - (right as f64 + 0.5) * dx;
                    ra += agg(def, acts, xr);
                    right += 1;
                }
                if !(la + ra).is_finite() {
                    return Some(la + ra);
                }
            }
            (la + ra > 0.0).then(|| (la * xr + ra * xl) / (la + ra))
        }
        Defuzzifier::SmallestOfMaximum => {
            let (mut ymax, mut xs) = (-1.0, lo);
            for i in 0..n {
                let x = x_at(i);
                let y = agg(def, acts, x);
                if !y.is_finite() {
                    return Some(y);
                }
                if fl_gt(y, ymax) {
                    ymax = y;
                    xs = x;
                }
            }
            (ymax > 0.0).then_some(xs)
        }
        Defuzzifier::LargestOfMaximum => {
            let (mut ymax, mut xl) = (-1.0, hi);
            for i in 0..n {
                let x = x_at(i);
                let y = agg(def, acts, x);
                if !y.is_finite() {
                    return Some(y);
                }
                if fl_ge(y, ymax) {
                    ymax = y;
                    xl = x;
                }
            }
            (ymax > 0.0).then_some(xl)
        }
        Defuzzifier::MeanOfMaximum => {
            let (mut ymax, mut xs, mut xl, mut same) = (-1.0, lo, hi, false);
            for i in 0..n {
                let x = x_at(i);
                let y = agg(def, acts, x);
                if !y.is_finite() {
                    return Some(y);
                }
                if fl_gt(y, ymax) {
                    ymax = y;
                    xs = x;
                    xl = x;
                    same = true;
                } else if fl_eq(y, ymax) && same {
                    xl = x;
                } else if fl_lt(y, ymax) {
                    same = false;
                }
            }
            (ymax > 0.0).then_some(0.5 * (xs + xl))
        }
        Defuzzifier::WeightedAverage | Defuzzifier::WeightedSum => None,
    }
}

// ---- exact ----------------------------------------------------------------

#[derive(Debug, Clone, Copy)]
enum Seg {
    /// Linear from `(a, ya)` to `(b, yb)`.
    Linear { a: f64, b: f64, ya: f64, yb: f64 },
    /// Curved on `[a, b]`.
    Smooth { a: f64, b: f64 },
}

#[inline]
fn lin_area(a: f64, b: f64, ya: f64, yb: f64) -> (f64, f64) {
    let h = b - a;
    (
        0.5 * (ya + yb) * h,
        h / 6.0 * (a * (2.0 * ya + yb) + b * (ya + 2.0 * yb)),
    )
}

/// Absolute error per unit length accepted by the adaptive quadrature.
const TOLERANCE: f64 = 1e-11;

struct Ctx<'a> {
    def: &'a OutputDef,
    acts: &'a [Act],
    pl: bool,
}

/// Buffers of [`walk`].
struct Bufs<'a> {
    raw: &'a mut Vec<(f64, f64)>,
    clips: &'a mut Vec<f64>,
    lines: &'a mut Vec<(f64, f64)>,
    cuts: &'a mut Vec<f64>,
    cursors: &'a mut Vec<usize>,
    samples: &'a mut Vec<f64>,
    events: &'a mut Vec<f64>,
}

/// Curved pieces are scanned on this many cells for clipping points and
/// crossings, which become integration breakpoints (found by bisection):
/// quadrature rules cannot see a kink that falls between their nodes.
const EVENT_CELLS: usize = 16;

fn bisect(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let fa = f(a);
    for _ in 0..64 {
        let m = 0.5 * (a + b);
        if m <= a || m >= b {
            break;
        }
        if (f(m) < 0.0) == (fa < 0.0) {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

fn exact(def: &OutputDef, acts_in: &[Act], work: &mut Work) -> Option<f64> {
    let Work {
        merged,
        seen,
        breaks,
        raw,
        clips,
        lines,
        cuts,
        cursors,
        samples,
        events,
    } = work;
    // Merge activations of one term: max(t(d1, mu), t(d2, mu)) = t(max(d1, d2), mu)
    // for the monotone implications min and product under max aggregation.
    let mergeable = def.aggregation == SNorm::Maximum
        && acts_in
            .iter()
            .all(|a| matches!(a.implication, TNorm::Minimum | TNorm::AlgebraicProduct));
    merged.clear();
    for a in acts_in {
        if a.degree <= 0.0 {
            continue;
        }
        if mergeable
            && let Some(m) = merged
                .iter_mut()
                .find(|m| m.term == a.term && m.implication == a.implication)
        {
            m.degree = m.degree.max(a.degree);
            continue;
        }
        merged.push(*a);
    }
    let acts: &[Act] = merged;
    if acts.is_empty() {
        return None;
    }
    let (lo, hi) = (def.lo, def.hi);
    let pl = matches!(
        def.aggregation,
        SNorm::Maximum | SNorm::UnboundedSum | SNorm::BoundedSum
    ) && acts.iter().all(|a| {
        def.terms[a.term].pl.is_some()
            && matches!(a.implication, TNorm::Minimum | TNorm::AlgebraicProduct)
    });
    breaks.clear();
    breaks.push(lo);
    breaks.push(hi);
    seen.fill(false);
    for a in acts {
        let t = &def.terms[a.term];
        if !seen[a.term] {
            seen[a.term] = true;
            for &k in &t.kinks {
                if k > lo && k < hi {
                    breaks.push(k);
                }
            }
        }
    }
    breaks.sort_unstable_by(f64::total_cmp);
    breaks.dedup();
    let ctx = Ctx { def, acts, pl };
    let breaks: &[f64] = breaks;
    let mut bufs = Bufs {
        raw,
        clips,
        lines,
        cuts,
        cursors,
        samples,
        events,
    };
    match def.defuzzifier {
        Defuzzifier::Centroid => {
            let (mut area, mut moment) = (0.0, 0.0);
            walk(&ctx, breaks, &mut bufs, |s| {
                let (a, m) = seg_integrals(&ctx, s);
                area += a;
                moment += m;
                area.is_finite() && moment.is_finite()
            });
            if !(area.is_finite() && moment.is_finite()) {
                return Some(area + moment);
            }
            (area > 0.0).then(|| moment / area)
        }
        Defuzzifier::Bisector => {
            let mut total = 0.0;
            walk(&ctx, breaks, &mut bufs, |s| {
                total += seg_integrals(&ctx, s).0;
                total.is_finite()
            });
            if !total.is_finite() {
                return Some(total);
            }
            if total <= 0.0 {
                return None;
            }
            let half = 0.5 * total;
            let mut cum = 0.0;
            let mut result = hi;
            walk(&ctx, breaks, &mut bufs, |s| {
                let (ar, _) = seg_integrals(&ctx, s);
                if cum + ar < half || ar <= 0.0 {
                    cum += ar;
                    return true;
                }
                let r = half - cum;
                result = match s {
                    Seg::Linear { a, b, ya, yb } => {
                        let slope = (yb - ya) / (b - a);
                        // ya u + slope u^2 / 2 = r, stable root
                        let disc = (ya * ya + 2.0 * slope * r).max(0.0);
                        let den = ya + disc.sqrt();
                        let u = if den > 0.0 { 2.0 * r / den } else { 0.0 };
                        (a + u).clamp(a, b)
                    }
                    Seg::Smooth { a, b } => {
                        let (mut l, mut h) = (a, b);
                        for _ in 0..100 {
                            let m = 0.5 * (l + h);
                            if m <= l || m >= h {
                                break;
                            }
                            let (part, _) = adaptive(&ctx, a, m);
                            if part < r { l = m } else { h = m }
                        }
                        0.5 * (l + h)
                    }
                };
                false
            });
            Some(result)
        }
        Defuzzifier::SmallestOfMaximum
        | Defuzzifier::MeanOfMaximum
        | Defuzzifier::LargestOfMaximum => {
            // f64::max ignores NaN: look for values that are not finite as well
            let (mut ymax, mut bad): (f64, f64) = (0.0, 0.0);
            walk(&ctx, breaks, &mut bufs, |s| {
                match s {
                    Seg::Linear { ya, yb, .. } => {
                        ymax = ymax.max(ya).max(yb);
                        bad = ya + yb;
                    }
                    Seg::Smooth { a, b } => {
                        for i in 0..=SAMPLES {
                            let x = a + (b - a) * i as f64 / SAMPLES as f64;
                            let y = agg(def, acts, x);
                            ymax = ymax.max(y);
                            if !y.is_finite() {
                                bad = y;
                                break;
                            }
                        }
                    }
                }
                bad.is_finite()
            });
            if !(bad.is_finite() && ymax.is_finite()) {
                return Some(bad + ymax);
            }
            if ymax <= 0.0 {
                return None;
            }
            let thr = ymax - 1e-9 * ymax;
            let (mut smallest, mut largest) = (f64::NAN, f64::NAN);
            let (mut len, mut weighted) = (0.0, 0.0);
            let mut see = |x: f64, y: f64| {
                if y >= thr {
                    if smallest.is_nan() {
                        smallest = x;
                    }
                    largest = x;
                }
            };
            let mut plateau = |a: f64, b: f64| {
                len += b - a;
                weighted += (b - a) * 0.5 * (a + b);
            };
            walk(&ctx, breaks, &mut bufs, |s| {
                match s {
                    Seg::Linear { a, b, ya, yb } => {
                        see(a, ya);
                        see(b, yb);
                        if ya >= thr && yb >= thr {
                            plateau(a, b);
                        }
                    }
                    Seg::Smooth { a, b } => {
                        let mut prev = (a, agg(def, acts, a));
                        see(prev.0, prev.1);
                        for i in 1..=SAMPLES {
                            let x = a + (b - a) * i as f64 / SAMPLES as f64;
                            let y = agg(def, acts, x);
                            see(x, y);
                            if y >= thr && prev.1 >= thr {
                                plateau(prev.0, x);
                            }
                            prev = (x, y);
                        }
                    }
                }
                true
            });
            Some(match def.defuzzifier {
                Defuzzifier::SmallestOfMaximum => smallest,
                Defuzzifier::LargestOfMaximum => largest,
                _ if len > 0.0 => weighted / len,
                _ => 0.5 * (smallest + largest),
            })
        }
        Defuzzifier::WeightedAverage | Defuzzifier::WeightedSum => None,
    }
}

const SAMPLES: usize = 256;

fn seg_integrals(ctx: &Ctx<'_>, s: Seg) -> (f64, f64) {
    match s {
        Seg::Linear { a, b, ya, yb } => lin_area(a, b, ya, yb),
        Seg::Smooth { a, b } => adaptive(ctx, a, b),
    }
}

/// The kinks of the maximum of lines `(value at 0, value at 1)` on `[0, 1]`,
/// with 0 and 1, in order: from the line on top at 0, follow the first
/// steeper line that crosses it, and so on. The slope grows at each step,
/// so there are at most as many kinks as lines.
fn upper_envelope(lines: &[(f64, f64)], cuts: &mut Vec<f64>) {
    let slope = |i: usize| lines[i].1 - lines[i].0;
    cuts.clear();
    cuts.push(0.0);
    // on top at 0; of equals, the steepest
    let mut cur = (0..lines.len()).fold(0, |best, i| {
        let (a, b) = (lines[i].0, lines[best].0);
        if a > b || (a == b && slope(i) > slope(best)) {
            i
        } else {
            best
        }
    });
    let mut at = 0.0;
    loop {
        let mut next: Option<(usize, f64)> = None;
        for k in 0..lines.len() {
            let rise = slope(k) - slope(cur);
            // lines are finite here, so `rise` is not NaN
            if rise <= 0.0 {
                continue;
            }
            // where line k meets the current one
            let s = ((lines[cur].0 - lines[k].0) / rise).max(at);
            if s < 1.0 && next.is_none_or(|(j, sj)| s < sj || (s == sj && slope(k) > slope(j))) {
                next = Some((k, s));
            }
        }
        let Some((k, s)) = next else {
            break;
        };
        if s > at {
            cuts.push(s);
        }
        cur = k;
        at = s;
    }
    cuts.push(1.0);
}

/// Visits the pieces of the aggregated set between consecutive breakpoints;
/// `visit` returns false to stop.
fn walk(ctx: &Ctx<'_>, breaks: &[f64], bufs: &mut Bufs<'_>, mut visit: impl FnMut(Seg) -> bool) {
    let def = ctx.def;
    let Bufs {
        raw,
        clips,
        lines,
        cuts,
        cursors,
        samples,
        events,
    } = bufs;
    cursors.clear();
    if ctx.pl {
        cursors.resize(ctx.acts.len(), 0);
    }
    for w in breaks.windows(2) {
        let (x0, x1) = (w[0], w[1]);
        let h = x1 - x0;
        if h <= 0.0 {
            continue;
        }
        if !ctx.pl {
            // Find where an activated term crosses its clipping level (min
            // implication) or, under max aggregation, where two activated
            // terms cross: those are kinks of the aggregated set.
            let acts = ctx.acts;
            let n = acts.len();
            let at = |k: usize| x0 + h * k as f64 / EVENT_CELLS as f64;
            samples.clear();
            for k in 0..=EVENT_CELLS {
                let t = at(k);
                for a in acts {
                    samples.push(def.terms[a.term].membership(t));
                }
            }
            let value = |i: usize, m: f64| acts[i].implication.apply(m, acts[i].degree);
            let mu = |i: usize, t: f64| def.terms[acts[i].term].membership(t);
            // the activation on top at sample k (under max aggregation)
            let top = |k: usize| {
                (0..n).fold(0, |best, i| {
                    if value(i, samples[k * n + i]) > value(best, samples[k * n + best]) {
                        i
                    } else {
                        best
                    }
                })
            };
            events.clear();
            events.push(x0);
            for k in 0..EVENT_CELLS {
                let (ta, tb) = (at(k), at(k + 1));
                for i in 0..n {
                    let (ma, mb) = (samples[k * n + i], samples[(k + 1) * n + i]);
                    let d = acts[i].degree;
                    if acts[i].implication == TNorm::Minimum && (ma - d) * (mb - d) < 0.0 {
                        events.push(bisect(|t| mu(i, t) - d, ta, tb));
                    }
                }
                // The maximum has a kink where the activation on top changes;
                // crossings below the maximum are not kinks of the set.
                if def.aggregation == SNorm::Maximum && n > 1 {
                    let (i, j) = (top(k), top(k + 1));
                    let da = value(i, samples[k * n + i]) - value(j, samples[k * n + j]);
                    let db =
                        value(i, samples[(k + 1) * n + i]) - value(j, samples[(k + 1) * n + j]);
                    if i != j && da * db < 0.0 {
                        events.push(bisect(|t| value(i, mu(i, t)) - value(j, mu(j, t)), ta, tb));
                    }
                }
            }
            events.push(x1);
            if events.len() > 2 {
                events.sort_unstable_by(f64::total_cmp);
            }
            for e in events.windows(2) {
                if e[1] > e[0] && !visit(Seg::Smooth { a: e[0], b: e[1] }) {
                    return;
                }
            }
            continue;
        }
        // Each activated term is linear on (x0, x1), within one segment of
        // its points (all its points are breakpoints): interpolate there,
        // keeping a cursor per term as the sweep moves right.
        raw.clear();
        for (a, cur) in ctx.acts.iter().zip(cursors.iter_mut()) {
            let p = def.terms[a.term].pl.as_deref().unwrap_or(&[]);
            while *cur < p.len() && p[*cur].0 <= x0 {
                *cur += 1;
            }
            raw.push(if *cur == 0 {
                (p[0].1, p[0].1)
            } else if *cur == p.len() {
                (p[p.len() - 1].1, p[p.len() - 1].1)
            } else {
                let (xa, ya) = p[*cur - 1];
                let (xb, yb) = p[*cur];
                let s = (yb - ya) / (xb - xa);
                (ya + s * (x0 - xa), ya + s * (x1 - xa))
            });
        }
        // A term clipped by min implication kinks where it crosses its
        // level: split there (at most once per activation).
        clips.clear();
        clips.push(0.0);
        for (a, &(va, vb)) in ctx.acts.iter().zip(raw.iter()) {
            let d = a.degree;
            if a.implication == TNorm::Minimum && (va - d) * (vb - d) < 0.0 {
                clips.push((d - va) / (vb - va));
            }
        }
        clips.push(1.0);
        if clips.len() > 2 {
            clips.sort_unstable_by(f64::total_cmp);
        }
        for c in clips.windows(2) {
            let (sa, sb) = (c[0], c[1]);
            if sb <= sa {
                continue;
            }
            let at = |v: (f64, f64), s: f64| {
                if s == 0.0 {
                    v.0
                } else if s == 1.0 {
                    v.1
                } else {
                    v.0 + (v.1 - v.0) * s
                }
            };
            lines.clear();
            for (a, &v) in ctx.acts.iter().zip(raw.iter()) {
                let (ya, yb) = (at(v, sa), at(v, sb));
                lines.push(if a.implication == TNorm::Minimum {
                    (ya.min(a.degree), yb.min(a.degree))
                } else {
                    (ya * a.degree, yb * a.degree)
                });
            }
            let xa = if sa == 0.0 { x0 } else { x0 + sa * h };
            let xb = if sb == 1.0 { x1 } else { x0 + sb * h };
            if !linear_pieces(def.aggregation, xa, xb, lines, cuts, &mut visit) {
                return;
            }
        }
    }
}

/// Visits the aggregated set on `[x0, x1]`, where every activation is the
/// line `lines[i]` (values at `x0` and `x1`); returns false when `visit` did.
fn linear_pieces(
    aggregation: SNorm,
    x0: f64,
    x1: f64,
    lines: &[(f64, f64)],
    cuts: &mut Vec<f64>,
    visit: &mut impl FnMut(Seg) -> bool,
) -> bool {
    let h = x1 - x0;
    match aggregation {
        SNorm::Maximum => {
            if lines.len() == 1 {
                let (ya, yb) = lines[0];
                return visit(Seg::Linear {
                    a: x0,
                    b: x1,
                    ya,
                    yb,
                });
            }
            upper_envelope(lines, cuts);
            let ymax = |s: f64| {
                lines
                    .iter()
                    .fold(0.0f64, |m, &(ya, yb)| m.max(ya + (yb - ya) * s))
            };
            for c in cuts.windows(2) {
                if c[1] <= c[0] {
                    continue;
                }
                let seg = Seg::Linear {
                    a: x0 + c[0] * h,
                    b: if c[1] == 1.0 { x1 } else { x0 + c[1] * h },
                    ya: ymax(c[0]),
                    yb: ymax(c[1]),
                };
                if !visit(seg) {
                    return false;
                }
            }
            true
        }
        _ => {
            let ya: f64 = lines.iter().map(|l| l.0).sum();
            let yb: f64 = lines.iter().map(|l| l.1).sum();
            if aggregation == SNorm::BoundedSum && (ya - 1.0) * (yb - 1.0) < 0.0 {
                let s = (1.0 - ya) / (yb - ya);
                let xm = x0 + s * h;
                visit(Seg::Linear {
                    a: x0,
                    b: xm,
                    ya: ya.min(1.0),
                    yb: 1.0,
                }) && visit(Seg::Linear {
                    a: xm,
                    b: x1,
                    ya: 1.0,
                    yb: yb.min(1.0),
                })
            } else {
                let cap = if aggregation == SNorm::BoundedSum {
                    1.0
                } else {
                    f64::INFINITY
                };
                visit(Seg::Linear {
                    a: x0,
                    b: x1,
                    ya: ya.min(cap),
                    yb: yb.min(cap),
                })
            }
        }
    }
}

// Gauss-Kronrod 7/15 nodes and weights (QUADPACK).
const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_2,
    0.140_653_259_715_525_9,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_8,
];
const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

/// `(∫f, ∫x f, error estimates)` on `[a, b]` by Gauss-Kronrod 7/15.
fn gk15(f: &impl Fn(f64) -> f64, a: f64, b: f64) -> (f64, f64, f64, f64) {
    let c = 0.5 * (a + b);
    let h = 0.5 * (b - a);
    let fc = f(c);
    let (mut k, mut km) = (WGK[7] * fc, WGK[7] * fc * c);
    let (mut g, mut gm) = (WG[3] * fc, WG[3] * fc * c);
    for j in 0..7 {
        let dx = h * XGK[j];
        let (x1, x2) = (c - dx, c + dx);
        let (f1, f2) = (f(x1), f(x2));
        k += WGK[j] * (f1 + f2);
        km += WGK[j] * (f1 * x1 + f2 * x2);
        if j % 2 == 1 {
            g += WG[j / 2] * (f1 + f2);
            gm += WG[j / 2] * (f1 * x1 + f2 * x2);
        }
    }
    (k * h, km * h, ((k - g) * h).abs(), ((km - gm) * h).abs())
}

/// Adaptive Gauss-Kronrod on `[a, b]` of the aggregated set: `(area, moment)`.
fn adaptive(ctx: &Ctx<'_>, a: f64, b: f64) -> (f64, f64) {
    let f = |x: f64| agg(ctx.def, ctx.acts, x);
    let scale = ctx
        .def
        .lo
        .abs()
        .max(ctx.def.hi.abs())
        .max(ctx.def.hi - ctx.def.lo);
    adaptive_fn(&f, a, b, scale, ctx.def.hi - ctx.def.lo)
}

/// Adaptive Gauss-Kronrod of `f` and `x f` on `[a, b]`; `scale` bounds |x|,
/// `width` is the whole range.
fn adaptive_fn(f: &impl Fn(f64) -> f64, a: f64, b: f64, scale: f64, width: f64) -> (f64, f64) {
    const DEPTH: usize = 50;
    let mut stack = [(0.0f64, 0.0f64, 0usize); DEPTH + 2];
    let mut n = 1;
    stack[0] = (a, b, 0);
    let (mut area, mut moment) = (0.0, 0.0);
    // Depth-first, so at most DEPTH + 1 intervals wait when the budget runs
    // out; they are then accepted unsplit.
    let mut intervals = 0;
    while n > 0 {
        n -= 1;
        let (l, r, d) = stack[n];
        let (ar, mo, ea, em) = gk15(f, l, r);
        intervals += 1;
        if !(ar.is_finite() && mo.is_finite()) {
            return (ar, mo);
        }
        let tol = TOLERANCE * (r - l);
        if (ea <= tol && em <= tol * scale)
            || d >= DEPTH
            || r - l <= 1e-15 * width
            || intervals >= MAX_QUADRATURE_INTERVALS
        {
            area += ar;
            moment += mo;
        } else {
            let m = 0.5 * (l + r);
            stack[n] = (m, r, d + 1);
            stack[n + 1] = (l, m, d + 1);
            n += 2;
        }
    }
    (area, moment)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    #[test]
    fn quadrature_stops_after_its_budget_whatever_the_integrand() {
        // Noise never meets the tolerance: without a budget every branch
        // would split to depth 50 (2^50 intervals).
        let calls = Cell::new(0usize);
        let noisy = |x: f64| {
            calls.set(calls.get() + 1);
            let h = (x * 1e9).sin() * 43_758.545_3;
            h - h.floor()
        };
        let (area, _) = adaptive_fn(&noisy, 0.0, 1.0, 1.0, 1.0);
        assert!(area.is_finite());
        // 15 points per interval; at most DEPTH + 2 intervals wait when the budget runs out
        assert!(
            calls.get() <= 15 * (MAX_QUADRATURE_INTERVALS + 52),
            "{} evaluations",
            calls.get()
        );
        // a NaN stops it at once
        calls.set(0);
        let nan = |x: f64| {
            calls.set(calls.get() + 1);
            if x > 0.5 { f64::NAN } else { x }
        };
        assert!(adaptive_fn(&nan, 0.0, 1.0, 1.0, 1.0).0.is_nan());
        assert!(calls.get() <= 15 * 52);
        // a smooth integrand is exact well within it: ∫ x^2 on [0, 1] = 1/3, ∫ x^3 = 1/4
        let (a, m) = adaptive_fn(&|x: f64| x * x, 0.0, 1.0, 1.0, 1.0);
        assert!((a - 1.0 / 3.0).abs() < 1e-14 && (m - 0.25).abs() < 1e-14);
    }

    #[test]
    fn upper_envelope_by_hand() {
        let mut cuts = Vec::new();
        // y = 1 - s, y = s, y = 0.2: the max is 1 - s up to 1/2, then s
        upper_envelope(&[(1.0, 0.0), (0.0, 1.0), (0.2, 0.2)], &mut cuts);
        assert_eq!(cuts, [0.0, 0.5, 1.0]);
        // a line that crosses another below the max adds no kink:
        // y = 0.9 stays on top of 0.1 + 0.4 s and of 0.5 - 0.4 s (which cross at 1/2)
        upper_envelope(&[(0.1, 0.5), (0.9, 0.9), (0.5, 0.1)], &mut cuts);
        assert_eq!(cuts, [0.0, 1.0]);
        // three pieces: 1 - 2s, 0.4, then 2s - 1 (kinks at 0.3 and 0.7)
        upper_envelope(&[(0.4, 0.4), (-1.0, 1.0), (1.0, -1.0)], &mut cuts);
        assert_eq!(cuts.len(), 4);
        assert!((cuts[1] - 0.3).abs() < 1e-15 && (cuts[2] - 0.7).abs() < 1e-15);
    }
}
