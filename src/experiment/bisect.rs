//! The search for the largest stable step, shared by the nonlinear runs and the linear frontier:
//! from `h0`, doubling (when stable) or halving (when unstable) within `[h_min, h_max]` to a
//! bracket, then geometric bisection to a relative width `tolerance`. A trial returns
//! `Some(stable)`, or `None` when it cannot be made (a step budget).

/// The search's bounds and resolution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bracket {
    /// the smallest step tried (s)
    pub h_min: f64,
    /// the largest step tried (s)
    pub h_max: f64,
    /// relative width of the final bracket
    pub tolerance: f64,
}

/// The largest stable step from `h0` (None when even `h_min` is unstable) and what bounds it:
/// "bisection", "h_max", "h_min" or "step budget".
pub fn search(
    br: &Bracket,
    h0: f64,
    trial: &mut impl FnMut(f64) -> Option<bool>,
) -> (Option<f64>, &'static str) {
    let (mut lo, hi, limit) = match trial(h0) {
        Some(true) => grow(br, h0, trial),
        Some(false) => shrink(br, h0, trial),
        None => (None, None, "step budget"),
    };
    if let (Some(mut a), Some(mut b)) = (lo, hi) {
        while b / a > 1.0 + br.tolerance {
            let mid = (a * b).sqrt();
            match trial(mid) {
                Some(true) => a = mid,
                Some(false) => b = mid,
                None => break,
            }
        }
        lo = Some(a);
    }
    (lo, limit)
}

/// A bracket `(stable, unstable, limit)` from the stable step `h0`, doubling up to `h_max`.
fn grow(
    br: &Bracket,
    h0: f64,
    trial: &mut impl FnMut(f64) -> Option<bool>,
) -> (Option<f64>, Option<f64>, &'static str) {
    let (mut lo, mut hi, mut limit) = (Some(h0), None, "bisection");
    let mut h = h0;
    loop {
        if h >= br.h_max {
            limit = "h_max";
            break;
        }
        h = (h * 2.0).min(br.h_max);
        match trial(h) {
            Some(true) => lo = Some(h),
            Some(false) => {
                hi = Some(h);
                break;
            }
            None => {
                limit = "step budget";
                break;
            }
        }
    }
    (lo, hi, limit)
}

/// A bracket `(stable, unstable, limit)` from the unstable step `h0`, halving down to `h_min`.
fn shrink(
    br: &Bracket,
    h0: f64,
    trial: &mut impl FnMut(f64) -> Option<bool>,
) -> (Option<f64>, Option<f64>, &'static str) {
    let (mut lo, mut hi, mut limit) = (None, Some(h0), "bisection");
    let mut h = h0;
    loop {
        if h <= br.h_min {
            limit = "h_min";
            break;
        }
        h = (h / 2.0).max(br.h_min);
        match trial(h) {
            Some(true) => {
                lo = Some(h);
                break;
            }
            Some(false) => hi = Some(h),
            None => {
                limit = "step budget";
                break;
            }
        }
    }
    (lo, hi, limit)
}
