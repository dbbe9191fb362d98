//! The stability search: for each (combination, integrator), the largest stable step by doubling or
//! halving from 1/omega and then geometric bisection ([`crate::experiment::bisect`]), the highest
//! frequency of the scene's linearization, and the linear frontier ([`crate::experiment::linear`])
//! beside it.
//!
//! Every trial starts from the scene's initial state plus a deterministic seed: `perturbation`
//! times the sum of every mode shape of the linearization (each scaled to a largest component of
//! 1), so that no mode starts unexcited, scaled down when its linear energy would exceed
//! [`SEED_ENERGY`] times the energy scale (a seed must not be a motion of its own: 1e-6 m on
//! springs of 1e10 N/m is); without a linearization (`linear = false`, or one
//! refused) the seed is `perturbation` times a fixed pseudo-random sequence in [-1, 1] (splitmix64
//! of the coordinate's index) on each moving coordinate; rigid-body scenes get no seed. A trial
//! runs for the longest of `periods` periods of the stiffest spring, `min_steps` steps, and the
//! growth rule's steps
//!
//! ```text
//! N = 2 ln(G) / ln(rho_res),   G = sqrt(energy_factor * E_scale / E_seed)   (capped at max_growth_steps)
//! ```
//! with `rho_res` the spectral radius of the linear amplification matrix one bracket width
//! (`tolerance`) above the linear frontier, `E_seed` the seed's linear potential energy and
//! `E_scale` the seeded state's energy scale: a mode growing by `rho_res` per step from `E_seed`
//! crosses the detection threshold within `N / 2` steps (the factor 2 is a margin for the share of
//! the seed in the fastest-growing mode). Without a bounded linear frontier (unlimited, or not
//! computed) the rule adds nothing.

use super::super::bisect::{search, Bracket};
use super::super::data::StabRow;
use super::super::linear::{self, LinearError, LinearFrontier, Linearization};
use super::super::spec::{render_value, Spec, StabilitySpec};
use super::config::options;
use super::prepare::Prepared;
use crate::divergence::DivergenceKind;
use crate::experiment::lookup;
use crate::integrate::IntegratorKind;
use crate::model::Stiffness;
use crate::run::{simulate, RunConfig};
use crate::state::State;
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

/// The seed's linear energy is at most this fraction of the energy scale (its amplitude is
/// reduced to that when `perturbation` m a mode would be more).
const SEED_ENERGY: f64 = 1e-6;

/// The seeded initial state of every trial, the linear frontier and the growth rule's steps.
struct Seeded {
    state: State,
    linear: Result<LinearFrontier, LinearError>,
    growth_steps: usize,
}

/// The seed, the linear frontier of `name` on `sys` and the growth rule's steps (module doc).
fn seeded(st: &StabilitySpec, name: &str, sys: &System, s0: &State) -> Seeded {
    let lin = if st.linear {
        Linearization::at(sys, &s0.x, &s0.v).map_err(Some)
    } else {
        Err(None)
    };
    let mut state = s0.clone();
    let nv = sys.nv();
    let dx = match &lin {
        Ok(l) => {
            // at most SEED_ENERGY times the energy scale: the seed must not be a motion of its own
            let dx = l.seed(st.perturbation, nv);
            let cap = SEED_ENERGY * sys.energy_scale(&s0.x, &s0.v);
            let e = l.energy(&dx);
            let r = if e > cap { (cap / e).sqrt() } else { 1.0 };
            dx.into_iter().map(|d| d * r).collect()
        }
        Err(_) => fallback_seed(sys, st.perturbation),
    };
    if state.x.len() == nv {
        state.x.iter_mut().zip(&dx).for_each(|(x, d)| *x += d);
    }
    let kind = IntegratorKind::from_name(name).expect("checked");
    let linear = match &lin {
        Ok(l) => linear::frontier(kind, l, st.h_min, st.h_max),
        Err(Some(e)) => Err(e.clone()),
        Err(None) => Err(LinearError::Off),
    };
    let growth_steps = match (&lin, &linear) {
        (
            Ok(l),
            Ok(LinearFrontier {
                h: Some(h),
                limit: "bisection",
            }),
        ) => {
            let e_seed = l.energy(&dx);
            let e_scale = sys.energy_scale(&state.x, &state.v);
            let rho = linear::rho_above(kind, l, *h, st.tolerance).unwrap_or(1.0);
            growth(st, e_seed, e_scale, rho)
        }
        _ => 0,
    };
    Seeded {
        state,
        linear,
        growth_steps,
    }
}

/// `2 ln(G) / ln(rho)` steps, `G = sqrt(energy_factor e_scale / e_seed)` (ln G within [1, 50]),
/// capped at `max_growth_steps`; 0 when `rho <= 1`.
fn growth(st: &StabilitySpec, e_seed: f64, e_scale: f64, rho: f64) -> usize {
    if !(rho > 1.0 && rho.is_finite()) {
        return 0;
    }
    let ln_g = 0.5 * (st.energy_factor * e_scale / e_seed).ln();
    let ln_g = if ln_g.is_finite() {
        ln_g.clamp(1.0, 50.0)
    } else {
        50.0
    };
    let n = (2.0 * ln_g / rho.ln()).ceil();
    if n.is_finite() {
        (n as usize).min(st.max_growth_steps)
    } else {
        st.max_growth_steps
    }
}

/// `amplitude` times splitmix64 of each moving coordinate's index, mapped to [-1, 1].
fn fallback_seed(sys: &System, amplitude: f64) -> Vec<f64> {
    (0..sys.nv())
        .map(|i| {
            if sys.mass.inv_m[i] == 0.0 {
                return 0.0;
            }
            let mut z = (i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            amplitude * ((z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0)
        })
        .collect()
}

/// The swept stiffness of combination `combo` and `omega = sqrt(ks / m_min)` over the moving
/// coordinates of `sys`.
fn stiffness(spec: &Spec, combo: &[toml::Value], sys: &System) -> (f64, f64) {
    let si = spec.stiffness_index().expect("checked");
    let ks = match &combo[si] {
        toml::Value::Float(f) => *f,
        toml::Value::Integer(i) => *i as f64,
        _ => f64::NAN,
    };
    let m_min = sys
        .mass
        .m
        .iter()
        .zip(&sys.mass.inv_m)
        .filter(|(_, im)| **im != 0.0)
        .map(|(m, _)| *m)
        .fold(f64::INFINITY, f64::min);
    let omega = (ks / m_min).sqrt();
    (ks, omega)
}

/// The stability frontier of task `k`: the largest step for which a seeded run (module doc)
/// neither diverges nor lets the energy leave `energy_factor` times its scale, with the kind of
/// the failure of the smallest unstable step tried (the run at the frontier), and the linear
/// frontier beside it.
pub fn frontier(spec: &Spec, prep: &Prepared, k: usize) -> StabRow {
    let st = spec.stability.as_ref().expect("stability");
    let ni = st.integrators.len();
    let (c, ii) = (k / ni, k % ni);
    let sc = &prep.scenes[c];
    let name = &st.integrators[ii];
    let combo = &spec.combinations()[c];
    let (ks, omega) = stiffness(spec, combo, &sc.system);
    let period = 2.0 * std::f64::consts::PI / omega;
    let base = options(spec, sc);
    let max_steps = 2_000_000usize;
    let seed = seeded(st, name, &sc.system, &sc.state);
    let steps = |h: f64| {
        ((st.periods * period / h).ceil() as usize)
            .max(st.min_steps)
            .max(seed.growth_steps)
    };
    let mut trials = 0usize;
    // the smallest unstable step tried and the kind of its failure: the kind at the frontier
    let mut boundary: Option<(f64, DivergenceKind)> = None;
    // Some(stable) of a run with step h; None when it would exceed the step budget
    let mut trial = |h: f64| -> Option<bool> {
        let t_end = (st.periods * period)
            .max(st.min_steps as f64 * h)
            .max(seed.growth_steps as f64 * h);
        if t_end / h > max_steps as f64 {
            return None;
        }
        trials += 1;
        let mut cfg = RunConfig::new(name, h, t_end);
        cfg.opts = base;
        cfg.trajectory = false;
        cfg.every = cfg.n_steps();
        cfg.energy_factor = st.energy_factor;
        let o = simulate(&sc.system, seed.state.clone(), &cfg);
        if let Some(d) = &o.summary.divergence {
            if boundary.is_none_or(|(b, _)| h < b) {
                boundary = Some((h, d.kind));
            }
        }
        Some(lookup::completed(&o))
    };
    let br = Bracket {
        h_min: st.h_min,
        h_max: st.h_max,
        tolerance: st.tolerance,
    };
    let h0 = (1.0 / omega).clamp(st.h_min, st.h_max);
    let (lo, limit) = search(&br, h0, &mut trial);
    let omega_max = omega_max_linear(&sc.system, &sc.state.x, &sc.state.v);
    let (h_linear, linear_limit) = match &seed.linear {
        Ok(f) => (f.h, f.limit.to_string()),
        Err(e) => (None, e.to_string()),
    };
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
        h_linear,
        linear_limit,
        trial_steps: lo.map(steps).unwrap_or(0),
    }
}
