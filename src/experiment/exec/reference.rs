//! The references the runs are measured against: a high-accuracy run of the same scene (for each
//! swept combination), a closed form, or runs of another scene (`[reference] scene`, e.g. the
//! rigid-rod chain beside a spring chain; with `integrator = "same"` one run for each integrator
//! and dt of the experiment), and the error of a run against one under each norm.
//!
//! Against another scene the moving particles of both scenes are paired in order (prepare checks
//! that their count and dimension agree): the distance at time t is
//! `sqrt(1/n sum_k |x_k(t) - y_k(t)|^2)` over the n moving particles, x of the run, y of the
//! reference scene's run. The pose norms (`final-pose`, `max-sampled-pose`, `final-rotation`,
//! [`super::pose`]) pair the moving bodies in the same way (prepare checks their kinds agree) and
//! take each body's radius of gyration from the run's scene.

use super::super::data::MoreErrors;
use super::super::spec::{ErrorNorm, Reference, SceneRef, Spec};
use super::closed::ClosedData;
use super::config::{apply_tolerances, reference_dt, run_config};
use super::pose::{pose_sums, same_pairs, PoseSums};
use super::prepare::Prepared;
use crate::experiment::lookup;
use crate::run::{simulate, Outcome};
use crate::scene::Scene;
use crate::system::{Energies, System};

/// A reference solution of one combination.
pub enum RefSolution {
    /// nothing to compare with (no reference, or it failed: the reason)
    Missing(String),
    /// a reference run: final state, final energy, and (for `max-sampled`) every step
    Run {
        /// the reference run
        outcome: Box<Outcome>,
    },
    /// a closed form
    Closed(ClosedData),
    /// a stored state at `t`: positions and (when stored) velocities of the whole system (the
    /// fixed particles' from the scene)
    File {
        /// the time of the state (s)
        t: f64,
        /// positions
        x: Vec<f64>,
        /// velocities
        v: Option<Vec<f64>>,
    },
    /// a run of another scene, whose moving particles are paired in order with the run's
    Scene {
        /// the reference scene's run
        outcome: Box<Outcome>,
        /// the x offset of each moving particle of the reference scene
        moving: Vec<usize>,
        /// lengths of the reference scene's x and v
        nx: usize,
        /// (for the Hermite interpolation between records)
        nv: usize,
    },
}

/// The x offsets of the moving bodies of `sys`, in order.
fn moving_offsets(sys: &System) -> Vec<usize> {
    let lay = &sys.layout;
    (0..lay.n_bodies())
        .filter(|&b| !lay.is_fixed(b))
        .map(|b| lay.x_offset(b))
        .collect()
}

/// The root mean square of |x_a - x_b| over paired points: `a[k]` of `x` with `b[k]` of `xr`,
/// each `dim` long (m).
fn paired_rms(a: &[usize], x: &[f64], b: &[usize], xr: &[f64], dim: usize) -> f64 {
    if a.is_empty() {
        return 0.0;
    }
    let mut sum = 0.0;
    for (&oa, &ob) in a.iter().zip(b) {
        for k in 0..dim {
            let e = x[oa + k] - xr[ob + k];
            sum += e * e;
        }
    }
    (sum / a.len() as f64).sqrt()
}

/// The root mean square over the moving particles of |x - xr| (m).
fn moving_rms(sys: &System, x: &[f64], xr: &[f64]) -> f64 {
    let lay = &sys.layout;
    let mut sum = 0.0;
    let mut n = 0usize;
    for b in 0..lay.n_bodies() {
        if lay.is_fixed(b) {
            continue;
        }
        let mut s = 0.0;
        for (xk, rk) in lay.point(x, b).iter().zip(lay.point(xr, b)) {
            let e = xk - rk;
            s += e * e;
        }
        sum += s;
        n += 1;
    }
    if n == 0 {
        0.0
    } else {
        (sum / n as f64).sqrt()
    }
}

/// Record `k` of a run's recorded states, each `width` numbers long.
#[inline]
fn frame(data: &[f64], width: usize, k: usize) -> &[f64] {
    &data[k * width..(k + 1) * width]
}

/// The positions of the reference run `outcome` of scene `sc` at `t`: a recorded state, or
/// (between records) cubic Hermite interpolation with the recorded velocities when positions and
/// velocities align, linear interpolation otherwise; None past the run's end.
fn run_positions_at(outcome: &Outcome, (nx, nv): (usize, usize), t: f64) -> Option<Vec<f64>> {
    let rec = &outcome.record;
    if rec.times.is_empty() {
        return if (t - outcome.state.t).abs() <= 1e-12 * t.abs().max(1.0) {
            Some(outcome.state.x.clone())
        } else {
            None
        };
    }
    let times = &rec.times;
    let last = times.len() - 1;
    if t >= times[last] - 1e-12 * t.abs().max(1.0) {
        if t > times[last] + 1e-9 * t.abs().max(1.0) {
            return None;
        }
        return Some(frame(&rec.x, nx, last).to_vec());
    }
    let k = match times.binary_search_by(|a| a.partial_cmp(&t).unwrap()) {
        Ok(k) => return Some(frame(&rec.x, nx, k).to_vec()),
        Err(0) => 0,
        Err(k) => k - 1,
    };
    let (t0, t1) = (times[k], times[k + 1]);
    let h = t1 - t0;
    let s = (t - t0) / h;
    let x0 = frame(&rec.x, nx, k);
    let x1 = frame(&rec.x, nx, k + 1);
    let mut out = vec![0.0; nx];
    if nx == nv {
        // cubic Hermite interpolation with the recorded velocities
        let v0 = frame(&rec.v, nv, k);
        let v1 = frame(&rec.v, nv, k + 1);
        let (s2, s3) = (s * s, s * s * s);
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        for i in 0..nx {
            out[i] = h00 * x0[i] + h10 * h * v0[i] + h01 * x1[i] + h11 * h * v1[i];
        }
    } else {
        for i in 0..nx {
            out[i] = (1.0 - s) * x0[i] + s * x1[i];
        }
    }
    Some(out)
}

impl RefSolution {
    /// Positions of the whole system at `t` (None when unavailable).
    fn positions_at(&self, sc: &Scene, t: f64) -> Option<Vec<f64>> {
        match self {
            RefSolution::Missing(_) => None,
            RefSolution::Closed(d) => {
                let (x, _) = d.state(t);
                Some(x)
            }
            RefSolution::Run { outcome } => {
                run_positions_at(outcome, (sc.state.x.len(), sc.state.v.len()), t)
            }
            RefSolution::Scene { outcome, nx, nv, .. } => run_positions_at(outcome, (*nx, *nv), t),
            RefSolution::File { t: tr, x, .. } => {
                ((t - tr).abs() <= 1e-9 * tr.abs().max(1.0)).then(|| x.clone())
            }
        }
    }

    /// Velocities of the whole system at the end time `t_end` of a completed run (None when the
    /// reference has none there: another scene, a file of positions only).
    fn velocities_at_end(&self, sc: &Scene, t_end: f64) -> Option<Vec<f64>> {
        match self {
            RefSolution::Closed(d) => Some(d.state(t_end).1),
            RefSolution::Run { outcome } => {
                let t = outcome.state.t;
                ((t - t_end).abs() <= 1e-9 * t_end.abs().max(1.0)
                    && outcome.state.v.len() == sc.state.v.len())
                .then(|| outcome.state.v.clone())
            }
            RefSolution::File { v, .. } => v.clone(),
            _ => None,
        }
    }

    /// The further norms of a completed run `o` at t_end: the largest absolute position
    /// coordinate error and the RMS velocity error over the moving particles (particles only:
    /// None for rigid bodies and against another scene).
    pub fn more_errors(&self, sc: &Scene, o: &Outcome, t_end: f64) -> MoreErrors {
        if matches!(self, RefSolution::Scene { .. } | RefSolution::Missing(_))
            || sc.state.x.len() != sc.state.v.len()
        {
            return MoreErrors::default();
        }
        let lay = &sc.system.layout;
        let moving: Vec<usize> = (0..lay.n_bodies()).filter(|&b| !lay.is_fixed(b)).collect();
        let max = self.positions_at(sc, t_end).map(|xr| {
            let mut m: f64 = 0.0;
            for &b in &moving {
                for (a, r) in lay.point(&o.state.x, b).iter().zip(lay.point(&xr, b)) {
                    m = m.max((a - r).abs());
                }
            }
            m
        });
        let velocity = self
            .velocities_at_end(sc, t_end)
            .map(|vr| moving_rms(&sc.system, &o.state.v, &vr));
        MoreErrors { max, velocity }
    }

    /// The distance between the run's positions `x` (of scene `sc`) and the reference's `xr`:
    /// the RMS over the moving particles, paired in order with another scene's.
    fn distance(&self, sc: &Scene, x: &[f64], xr: &[f64]) -> f64 {
        match self {
            RefSolution::Scene { moving, .. } => {
                let lay = &sc.system.layout;
                // every body's point is `dim` long
                let dim = if lay.n_bodies() > 0 {
                    lay.point(x, 0).len()
                } else {
                    0
                };
                paired_rms(&moving_offsets(&sc.system), x, moving, xr, dim)
            }
            _ => moving_rms(&sc.system, x, xr),
        }
    }

    /// The pose sums of the run's positions `x` (of scene `sc`) against the reference's `xr`:
    /// every moving particle and body with its own, or paired in order with another scene's.
    fn pose(&self, sc: &Scene, x: &[f64], xr: &[f64]) -> PoseSums {
        let lay = &sc.system.layout;
        let pairs: Vec<(usize, usize)> = match self {
            RefSolution::Scene { moving, .. } => same_pairs(lay)
                .into_iter()
                .zip(moving)
                .map(|((b, _), &ob)| (b, ob))
                .collect(),
            _ => same_pairs(lay),
        };
        pose_sums(lay, &sc.system.mass, x, xr, &pairs)
    }

    fn final_energy(&self, sc: &Scene, t_end: f64) -> Option<f64> {
        match self {
            RefSolution::Missing(_) => None,
            RefSolution::Run { outcome } | RefSolution::Scene { outcome, .. } => {
                Some(outcome.summary.energy.final_)
            }
            RefSolution::File { .. } => None,
            RefSolution::Closed(d) => {
                let (x, v) = d.state(t_end);
                let mut e = Energies::default();
                sc.system.energies(&x, &v, &mut e);
                Some(e.total())
            }
        }
    }

    /// The error of a completed run under `norm`.
    pub fn error(&self, sc: &Scene, o: &Outcome, norm: ErrorNorm, t_end: f64) -> Option<f64> {
        match norm {
            ErrorNorm::FinalRms => {
                let xr = self.positions_at(sc, t_end)?;
                Some(self.distance(sc, &o.state.x, &xr))
            }
            ErrorNorm::MaxSampled => {
                let nx = sc.state.x.len();
                let mut worst: f64 = 0.0;
                for (r, &t) in o.record.times.iter().enumerate() {
                    let xr = self.positions_at(sc, t)?;
                    worst = worst.max(self.distance(sc, frame(&o.record.x, nx, r), &xr));
                }
                Some(worst)
            }
            ErrorNorm::FinalPose => {
                let xr = self.positions_at(sc, t_end)?;
                Some(self.pose(sc, &o.state.x, &xr).pose())
            }
            ErrorNorm::MaxSampledPose => {
                let nx = sc.state.x.len();
                let mut worst: f64 = 0.0;
                for (r, &t) in o.record.times.iter().enumerate() {
                    let xr = self.positions_at(sc, t)?;
                    worst = worst.max(self.pose(sc, frame(&o.record.x, nx, r), &xr).pose());
                }
                Some(worst)
            }
            ErrorNorm::FinalRotation => {
                let xr = self.positions_at(sc, t_end)?;
                self.pose(sc, &o.state.x, &xr).rotation()
            }
            ErrorNorm::Energy => Some((o.summary.energy.final_ - self.final_energy(sc, t_end)?).abs()),
            ErrorNorm::Phase => match self {
                RefSolution::Closed(d) => {
                    let (xr, vr) = d.state(t_end);
                    let run = d.phase(&o.state.x, &o.state.v)?;
                    let reference = d.phase(&xr, &vr)?;
                    let mut e = (run - reference).rem_euclid(2.0 * std::f64::consts::PI);
                    if e > std::f64::consts::PI {
                        e = 2.0 * std::f64::consts::PI - e;
                    }
                    Some(e)
                }
                _ => None,
            },
        }
    }
}

/// Computes reference `key` (see [`Spec::reference_of`]: the combination, or with a reference
/// scene the (integrator, dt) pair).
pub fn reference(spec: &Spec, prep: &Prepared, key: usize) -> RefSolution {
    match &spec.reference {
        Reference::None => RefSolution::Missing("the experiment has no [reference]".into()),
        Reference::Closed(_) => RefSolution::Closed(prep.closed[key].clone().expect("prepared")),
        Reference::Run {
            integrator,
            dt,
            rtol,
            atol,
        } => {
            let h = dt.unwrap_or_else(|| reference_dt(spec, prep.t_end));
            match reference_run(
                spec,
                &prep.scenes[key],
                integrator,
                h,
                Tol::Given(*rtol, *atol),
                prep.t_end,
            ) {
                Ok(o) => RefSolution::Run { outcome: Box::new(o) },
                Err(why) => RefSolution::Missing(why),
            }
        }
        Reference::Scene(r) => scene_reference(spec, prep, r, key),
        Reference::File { .. } => file_reference(prep, key),
    }
}

/// The stored state of `[reference] file`, scattered into the moving particles of the scene of
/// combination `key` (the fixed ones keep the scene's state).
fn file_reference(prep: &Prepared, key: usize) -> RefSolution {
    let sc = &prep.scenes[key];
    let (xs, vs) = prep.reference_file.as_ref().expect("prepared");
    let lay = &sc.system.layout;
    let mut x = sc.state.x.clone();
    let mut v = vs.as_ref().map(|_| sc.state.v.clone());
    let mut k = 0usize;
    for b in (0..lay.n_bodies()).filter(|&b| !lay.is_fixed(b)) {
        let o = lay.x_offset(b);
        let d = lay.point(&sc.state.x, b).len();
        x[o..o + d].copy_from_slice(&xs[k..k + d]);
        if let (Some(v), Some(vs)) = (v.as_mut(), vs.as_ref()) {
            v[o..o + d].copy_from_slice(&vs[k..k + d]);
        }
        k += d;
    }
    RefSolution::File { t: prep.t_end, x, v }
}

/// Reference `key` of `[reference] scene`: with `integrator = "same"`, the run of the reference
/// scene with the `key`-th (integrator, dt) of the experiment; else the one named.
fn scene_reference(spec: &Spec, prep: &Prepared, r: &SceneRef, key: usize) -> RefSolution {
    let rs = prep.reference_scene.as_ref().expect("prepared");
    let (integrator, h, tol) = match &r.integrator {
        None => {
            let (ii, d) = spec.in_combo(key);
            let level = spec.levels(ii)[d];
            (spec.integrators[ii].clone(), level.dt, Tol::Level(level.tol))
        }
        Some(name) => (
            name.clone(),
            r.dt.unwrap_or_else(|| reference_dt(spec, prep.t_end)),
            Tol::Given(r.rtol, r.atol),
        ),
    };
    match reference_run(spec, rs, &integrator, h, tol, prep.t_end) {
        Ok(o) => RefSolution::Scene {
            outcome: Box::new(o),
            moving: moving_offsets(&rs.system),
            nx: rs.state.x.len(),
            nv: rs.state.v.len(),
        },
        Err(why) => RefSolution::Missing(format!("{} ({}): {why}", r.label, integrator)),
    }
}

/// The tolerances of a reference run.
enum Tol {
    /// the reference's (`rtol`, `atol`) (default rtol 1e-10 when adaptive, atol = rtol / 1000)
    Given(Option<f64>, Option<f64>),
    /// the options of the run it is compared with (`integrator = "same"`), with the run's swept
    /// tolerances
    Level(Option<(f64, Option<f64>)>),
}

/// A reference run of `integrator` with step `h` and tolerances `tol` on `sc`, recording every
/// step for `max-sampled`; why it is missing when it diverged.
fn reference_run(
    spec: &Spec,
    sc: &Scene,
    integrator: &str,
    h: f64,
    tol: Tol,
    t_end: f64,
) -> Result<Outcome, String> {
    let mut cfg = run_config(spec, sc, integrator, h, t_end);
    match tol {
        Tol::Given(rtol, atol) => {
            if let Some(r) = rtol {
                cfg.opts.rtol = r;
            } else if lookup::integrator_info(integrator).is_some_and(|i| i.adaptive) {
                cfg.opts.rtol = 1e-10;
            }
            cfg.opts.atol = atol.unwrap_or(cfg.opts.rtol * 1e-3);
        }
        Tol::Level(level) => apply_tolerances(&mut cfg.opts, level),
    }
    cfg.trajectory = spec.error_norm.sampled();
    cfg.every = if cfg.trajectory { 1 } else { cfg.n_steps() };
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    if lookup::completed(&o) {
        Ok(o)
    } else {
        Err(format!(
            "the reference run ({integrator}, dt = {h} s) diverged: {}",
            o.summary.reason.clone().unwrap_or_default()
        ))
    }
}
