//! The stability search: for each (combination, integrator), the largest stable step by doubling or
//! halving from 1/omega and then geometric bisection, and the highest frequency of the scene's
//! linearization it is compared with.

use super::super::data::StabRow;
use super::super::spec::{render_value, Spec, StabilitySpec};
use super::config::options;
use super::prepare::Prepared;
use crate::divergence::DivergenceKind;
use crate::experiment::lookup;
use crate::model::Stiffness;
use crate::run::{simulate, RunConfig};
use crate::system::{DenseJacobians, System};

/// The largest angular frequency of the linearization at the initial state, sqrt of the largest
/// eigenvalue of M^-1/2 K M^-1/2 over the moving coordinates (None when too large to do densely).
pub fn omega_max_linear(sys: &System, x: &[f64], v: &[f64]) -> Option<f64> {
    let n = sys.nv();
    if n == 0 || n > 600 {
        return None;
    }
    let mut jac = DenseJacobians::new(n);
    sys.add_jacobians(0.0, x, v, Stiffness::Exact, &mut jac);
    let moving: Vec<usize> = (0..n).filter(|&i| sys.mass.inv_m[i] != 0.0).collect();
    let m = moving.len();
    if m == 0 {
        return None;
    }
    let a = nalgebra::DMatrix::from_fn(m, m, |i, j| {
        let (gi, gj) = (moving[i], moving[j]);
        let k = -0.5 * (jac.dfdx[gi * n + gj] + jac.dfdx[gj * n + gi]);
        k * (sys.mass.inv_m[gi] * sys.mass.inv_m[gj]).sqrt()
    });
    let eig = a.symmetric_eigenvalues();
    let lmax = eig.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (lmax.is_finite() && lmax > 0.0).then(|| lmax.sqrt())
}

/// The stability frontier of task `k`: the largest step for which a run over `periods` periods of
/// the stiffest spring neither diverges nor lets the energy leave `energy_factor` times its scale;
/// with the kind of the failure of the smallest unstable step tried (the run at the frontier).
pub fn frontier(spec: &Spec, prep: &Prepared, k: usize) -> StabRow {
    let st = spec.stability.as_ref().expect("stability");
    let ni = st.integrators.len();
    let (c, ii) = (k / ni, k % ni);
    let sc = &prep.scenes[c];
    let name = &st.integrators[ii];
    let combo = &spec.combinations()[c];
    let si = spec.stiffness_index().expect("checked");
    let ks = match &combo[si] {
        toml::Value::Float(f) => *f,
        toml::Value::Integer(i) => *i as f64,
        _ => f64::NAN,
    };
    let m_min = sc
        .system
        .mass
        .m
        .iter()
        .zip(&sc.system.mass.inv_m)
        .filter(|(_, im)| **im != 0.0)
        .map(|(m, _)| *m)
        .fold(f64::INFINITY, f64::min);
    let omega = (ks / m_min).sqrt();
    let period = 2.0 * std::f64::consts::PI / omega;
    let base = options(spec, sc);
    let max_steps = 2_000_000usize;
    let mut trials = 0usize;
    // the smallest unstable step tried and the kind of its failure: the kind at the frontier
    let mut boundary: Option<(f64, DivergenceKind)> = None;
    // Some(stable) of a run with step h; None when it would exceed the step budget
    let mut trial = |h: f64| -> Option<bool> {
        let t_end = (st.periods * period).max(st.min_steps as f64 * h);
        if t_end / h > max_steps as f64 {
            return None;
        }
        trials += 1;
        let mut cfg = RunConfig::new(name, h, t_end);
        cfg.opts = base;
        cfg.trajectory = false;
        cfg.every = cfg.n_steps();
        cfg.energy_factor = st.energy_factor;
        let o = simulate(&sc.system, sc.state.clone(), &cfg);
        if let Some(d) = &o.summary.divergence {
            if boundary.is_none_or(|(b, _)| h < b) {
                boundary = Some((h, d.kind));
            }
        }
        Some(lookup::completed(&o))
    };
    let h0 = (1.0 / omega).clamp(st.h_min, st.h_max);
    let (lo, limit) = search(st, h0, &mut trial);
    let omega_max = omega_max_linear(&sc.system, &sc.state.x, &sc.state.v);
    StabRow {
        task_index: k,
        integrator: name.clone(),
        stiffness: ks,
        omega,
        h_max_stable: lo,
        sweep: combo.iter().map(render_value).collect(),
        limit: limit.to_string(),
        omega_max,
        trials,
        divergence_kind: boundary
            .map(|(_, kind)| kind.name().to_string())
            .unwrap_or_default(),
    }
}

/// The largest stable step from `h0`: bracketed by doubling (from a stable `h0`) or halving (from
/// an unstable one) within `[h_min, h_max]`, then narrowed by geometric bisection to a relative
/// width of `tolerance`. Returns it (None when even `h_min` is unstable) and what bounds it:
/// "bisection", "h_max", "h_min" or "step budget".
fn search(
    st: &StabilitySpec,
    h0: f64,
    trial: &mut impl FnMut(f64) -> Option<bool>,
) -> (Option<f64>, &'static str) {
    let (mut lo, hi, limit) = match trial(h0) {
        Some(true) => grow(st, h0, trial),
        Some(false) => shrink(st, h0, trial),
        None => (None, None, "step budget"),
    };
    if let (Some(mut a), Some(mut b)) = (lo, hi) {
        while b / a > 1.0 + st.tolerance {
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
    st: &StabilitySpec,
    h0: f64,
    trial: &mut impl FnMut(f64) -> Option<bool>,
) -> (Option<f64>, Option<f64>, &'static str) {
    let (mut lo, mut hi, mut limit) = (Some(h0), None, "bisection");
    let mut h = h0;
    loop {
        if h >= st.h_max {
            limit = "h_max";
            break;
        }
        h = (h * 2.0).min(st.h_max);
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
    st: &StabilitySpec,
    h0: f64,
    trial: &mut impl FnMut(f64) -> Option<bool>,
) -> (Option<f64>, Option<f64>, &'static str) {
    let (mut lo, mut hi, mut limit) = (None, Some(h0), "bisection");
    let mut h = h0;
    loop {
        if h <= st.h_min {
            limit = "h_min";
            break;
        }
        h = (h / 2.0).max(st.h_min);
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
