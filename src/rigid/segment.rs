//! Closest points of line segments, for capsule contacts (a capsule is the set of points within
//! `r` of its axis segment, so its gaps are segment distances minus radii).
//!
//! Point-segment: `P(s) = p0 + s d`, `s in [0, 1]`, the closest point to `y` is
//! `s = clamp((y - p0).d / d.d, 0, 1)` (`s = 0` for a zero-length segment).
//!
//! Segment-segment (Ericson, *Real-Time Collision Detection*, 2005, section 5.1.9):
//! with `d1 = p1 - p0`, `d2 = q1 - q0`, `r = p0 - q0`, `a = d1.d1`, `e = d2.d2`, `b = d1.d2`,
//! `c = d1.r`, `f = d2.r`, the squared distance `|P(s) - Q(t)|^2` is a convex quadratic on the
//! unit square. Its unconstrained minimum in `s` at the line's closest `t` is
//! `s = clamp((b f - c e) / (a e - b^2), 0, 1)` (`denom = a e - b^2 >= 0`); then
//! `t = (b s + f) / e`, and if `t` leaves `[0, 1]` it is clamped and `s` recomputed for it,
//! `s = clamp((b t - c) / a, 0, 1)`. When the segments are parallel (`denom <= eps a e`) every
//! `s` of the overlap is a minimum: this routine takes `s = 0` there, and the capsule contacts add
//! the four end-point rows so that a parallel pair gets a contact at each end of its overlap
//! (`crate::contact::body_capsule`). Zero-length segments reduce to point-segment.
//!
//! The minimum of a convex function of one variable on an interval ([`golden_min`]) finds the
//! deepest point of a segment against a convex body whose signed distance is known (a box):
//! the signed distance function of a convex set is convex, so along a segment it is a convex
//! function of `s`.

/// `a . b`.
#[inline]
pub fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `a - b`.
#[inline]
pub fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `p0 + s (p1 - p0)`.
#[inline]
pub fn lerp(p0: &[f64; 3], p1: &[f64; 3], s: f64) -> [f64; 3] {
    [
        p0[0] + s * (p1[0] - p0[0]),
        p0[1] + s * (p1[1] - p0[1]),
        p0[2] + s * (p1[2] - p0[2]),
    ]
}

/// The parameter `s in [0, 1]` of the point of segment `p0 p1` closest to `y`.
pub fn closest_to_point(p0: &[f64; 3], p1: &[f64; 3], y: &[f64; 3]) -> f64 {
    let d = sub(p1, p0);
    let dd = dot(&d, &d);
    if dd <= f64::MIN_POSITIVE {
        return 0.0;
    }
    (dot(&sub(y, p0), &d) / dd).clamp(0.0, 1.0)
}

/// The parameters `(s, t)` in `[0, 1]^2` of the closest points of segments `p0 p1` and `q0 q1`
/// (Ericson 5.1.9; parallel segments take `s = 0`).
pub fn closest_segments(p0: &[f64; 3], p1: &[f64; 3], q0: &[f64; 3], q1: &[f64; 3]) -> (f64, f64) {
    let (d1, d2, r) = (sub(p1, p0), sub(q1, q0), sub(p0, q0));
    let (a, e, f) = (dot(&d1, &d1), dot(&d2, &d2), dot(&d2, &r));
    let tiny = f64::MIN_POSITIVE;
    if a <= tiny && e <= tiny {
        return (0.0, 0.0);
    }
    if a <= tiny {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = dot(&d1, &r);
    if e <= tiny {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = dot(&d1, &d2);
    let denom = a * e - b * b;
    // parallel (up to rounding): any s of the overlap; take s = 0
    let mut s = if denom > 1e-14 * a * e {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// The distance between `P(s)` and `Q(t)`.
pub fn distance_at(p0: &[f64; 3], p1: &[f64; 3], q0: &[f64; 3], q1: &[f64; 3], s: f64, t: f64) -> f64 {
    let d = sub(&lerp(p0, p1, s), &lerp(q0, q1, t));
    dot(&d, &d).sqrt()
}

/// The minimizer of a convex `f` on `[lo, hi]` by golden-section search (to `1e-13 (hi - lo)`).
pub fn golden_min(lo: f64, hi: f64, f: impl Fn(f64) -> f64) -> f64 {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (lo, hi);
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    let tol = 1e-13 * (hi - lo).abs();
    while (b - a).abs() > tol {
        if fc <= fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    // the ends are candidates too (a minimum on the boundary); ties go to the inner point
    let m = 0.5 * (a + b);
    [m, lo, hi]
        .into_iter()
        .min_by(|x, y| f(*x).total_cmp(&f(*y)))
        .unwrap_or(m)
}
