//! Executing an experiment: the scenes of every swept combination, the references, the runs and the
//! stability frontier. Everything is indexed (run `i`, stability task `k`) and computed in parallel
//! on the current rayon pool; results are collected in index order, so they never depend on the
//! number of threads.

use super::data::{EnergySeries, Row, StabRow};
use super::spec::{render_value, ClosedForm, ErrorNorm, Reference, Spec};
use super::ExperimentError;
use crate::integrate::{self, Options};
use crate::model::Stiffness;
use crate::run::{simulate, Outcome, RunConfig};
use crate::scene::{self, Scene};
use crate::system::{DenseJacobians, Energies, System};
use rayon::prelude::*;
use std::io::IsTerminal;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Data of a one-particle scene for the closed forms.
#[derive(Clone, Debug)]
pub struct ClosedData {
    /// which closed form
    pub kind: ClosedForm,
    /// dimension
    pub dim: usize,
    /// initial position (m)
    pub x0: [f64; 3],
    /// initial velocity (m/s)
    pub v0: [f64; 3],
    /// mass (kg)
    pub m: f64,
    /// spring anchor (m)
    pub anchor: [f64; 3],
    /// spring stiffness (N/m)
    pub ks: f64,
    /// damping coefficient: spring kd plus drag kd (N s/m)
    pub c: f64,
    /// gravity (m/s^2)
    pub g: [f64; 3],
}

impl ClosedData {
    /// Position and velocity at time `t` (first `dim` components).
    pub fn state(&self, t: f64) -> (Vec<f64>, Vec<f64>) {
        let d = self.dim;
        let mut x = vec![0.0; d];
        let mut v = vec![0.0; d];
        match self.kind {
            ClosedForm::FreeFall => {
                for k in 0..d {
                    x[k] = self.x0[k] + self.v0[k] * t + 0.5 * self.g[k] * t * t;
                    v[k] = self.v0[k] + self.g[k] * t;
                }
            }
            ClosedForm::SmallAnglePendulum => {
                // the swing plane: down = g^, across = the horizontal part of the initial offset
                let (l, theta0, dtheta0, down, across) = self.pendulum();
                let w = self.omega();
                let (sn, cs) = (w * t).sin_cos();
                let theta = theta0 * cs + dtheta0 / w * sn;
                let dtheta = -theta0 * w * sn + dtheta0 * cs;
                for k in 0..d {
                    x[k] = self.anchor[k] + l * (theta.sin() * across[k] + theta.cos() * down[k]);
                    v[k] = l * dtheta * (theta.cos() * across[k] - theta.sin() * down[k]);
                }
            }
            _ => {
                // m y'' + c y' + ks y = 0 with y = x - x_eq, x_eq = anchor + m g / ks
                let w0sq = self.ks / self.m;
                let gamma = self.c / (2.0 * self.m);
                let disc = gamma * gamma - w0sq;
                let s = disc.abs().sqrt();
                let e = (-gamma * t).exp();
                // C(t), S(t) with S' = C, C' = -disc_sign s^2 S
                let (cc, ss, dc) = if s * t < 1e-9 {
                    (1.0, t, 0.0)
                } else if disc < 0.0 {
                    let (sn, cs) = (s * t).sin_cos();
                    (cs, sn / s, -s * sn)
                } else {
                    (((s * t).cosh()), (s * t).sinh() / s, s * (s * t).sinh())
                };
                for k in 0..d {
                    let xeq = self.anchor[k] + self.m * self.g[k] / self.ks;
                    let y0 = self.x0[k] - xeq;
                    let w = self.v0[k] + gamma * y0;
                    let y = e * (y0 * cc + w * ss);
                    x[k] = xeq + y;
                    v[k] = -gamma * y + e * (y0 * dc + w * cc);
                }
            }
        }
        (x, v)
    }

    /// Angular frequency of the undamped oscillator, or of the pendulum (rad/s).
    pub fn omega(&self) -> f64 {
        if self.kind == ClosedForm::SmallAnglePendulum {
            let (l, theta0, _, _, _) = self.pendulum();
            let g = self.g.iter().map(|a| a * a).sum::<f64>().sqrt();
            return (g / l).sqrt() / (1.0 + theta0 * theta0 / 16.0);
        }
        (self.ks / self.m).sqrt()
    }

    /// The phase (rad) of the oscillation at `(x, v)` along its initial direction:
    /// `atan2(-(v + gamma y)/omega_d, y)` with `y` the displacement from equilibrium (for the
    /// pendulum `atan2(-theta'/omega, theta)`); `None` when the motion does not oscillate
    /// (overdamped) or has no amplitude.
    pub fn phase(&self, x: &[f64], v: &[f64]) -> Option<f64> {
        let d = self.dim;
        if self.kind == ClosedForm::SmallAnglePendulum {
            let (_, _, _, down, across) = self.pendulum();
            let r: Vec<f64> = (0..d).map(|k| x[k] - self.anchor[k]).collect();
            let (ra, rd): (f64, f64) =
                (0..d).fold((0.0, 0.0), |(a, b), k| (a + r[k] * across[k], b + r[k] * down[k]));
            let theta = ra.atan2(rd);
            let l = (ra * ra + rd * rd).sqrt();
            let tangential: f64 = (0..d)
                .map(|k| v[k] * (theta.cos() * across[k] - theta.sin() * down[k]))
                .sum();
            return Some((-(tangential / l) / self.omega()).atan2(theta));
        }
        let w0sq = self.ks / self.m;
        let gamma = self.c / (2.0 * self.m);
        let wd2 = w0sq - gamma * gamma;
        if wd2.is_nan() || wd2 <= 0.0 {
            return None;
        }
        let wd = wd2.sqrt();
        let xeq: Vec<f64> = (0..d)
            .map(|k| self.anchor[k] + self.m * self.g[k] / self.ks)
            .collect();
        // the initial direction of the motion (displacement, or velocity when it starts at rest at xeq)
        let y0: Vec<f64> = (0..d).map(|k| self.x0[k] - xeq[k]).collect();
        let n0 = y0.iter().map(|a| a * a).sum::<f64>().sqrt();
        let dir: Vec<f64> = if n0 > 0.0 {
            y0.iter().map(|a| a / n0).collect()
        } else {
            let nv = (0..d).map(|k| self.v0[k] * self.v0[k]).sum::<f64>().sqrt();
            if nv == 0.0 {
                return None;
            }
            (0..d).map(|k| self.v0[k] / nv).collect()
        };
        let y: f64 = (0..d).map(|k| (x[k] - xeq[k]) * dir[k]).sum();
        let vy: f64 = (0..d).map(|k| v[k] * dir[k]).sum();
        Some((-(vy + gamma * y) / wd).atan2(y))
    }

    /// The pendulum's length, initial angle and angular velocity, and the unit vectors down (along
    /// gravity) and across (the horizontal direction of the initial offset).
    fn pendulum(&self) -> (f64, f64, f64, [f64; 3], [f64; 3]) {
        let gn = self.g.iter().map(|a| a * a).sum::<f64>().sqrt();
        let down = [self.g[0] / gn, self.g[1] / gn, self.g[2] / gn];
        let r = [
            self.x0[0] - self.anchor[0],
            self.x0[1] - self.anchor[1],
            self.x0[2] - self.anchor[2],
        ];
        let l = r.iter().map(|a| a * a).sum::<f64>().sqrt();
        let rd: f64 = (0..3).map(|k| r[k] * down[k]).sum();
        let h = [r[0] - rd * down[0], r[1] - rd * down[1], r[2] - rd * down[2]];
        let hn = h.iter().map(|a| a * a).sum::<f64>().sqrt();
        let across = if hn > 0.0 {
            [h[0] / hn, h[1] / hn, h[2] / hn]
        } else {
            // hanging straight down: swing along the initial velocity's horizontal part
            let vd: f64 = (0..3).map(|k| self.v0[k] * down[k]).sum();
            let vh = [
                self.v0[0] - vd * down[0],
                self.v0[1] - vd * down[1],
                self.v0[2] - vd * down[2],
            ];
            let vn = vh.iter().map(|a| a * a).sum::<f64>().sqrt().max(1e-300);
            [vh[0] / vn, vh[1] / vn, vh[2] / vn]
        };
        let theta0 = hn.atan2(rd);
        let vt: f64 = (0..3)
            .map(|k| self.v0[k] * (theta0.cos() * across[k] - theta0.sin() * down[k]))
            .sum();
        (l, theta0, vt / l, down, across)
    }
}

fn get_vec(doc: &toml::Value, key: &str, dim: usize) -> Option<[f64; 3]> {
    let arr = doc.get(key)?.as_array()?;
    let mut out = [0.0; 3];
    for k in 0..dim.min(arr.len()) {
        out[k] = match &arr[k] {
            toml::Value::Float(f) => *f,
            toml::Value::Integer(i) => *i as f64,
            _ => return None,
        };
    }
    Some(out)
}

fn get_num(doc: &toml::Value, key: &str) -> Option<f64> {
    match doc.get(key)? {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// The first top-level key of `doc` not in `allowed`.
fn unexpected_key<'a>(doc: &'a toml::Value, allowed: &[&str]) -> Option<&'a str> {
    doc.as_table()?
        .keys()
        .map(|k| k.as_str())
        .find(|k| !allowed.contains(k))
}

/// The array of tables `key` of `doc` (empty when absent).
fn array_of(doc: &toml::Value, key: &str) -> Vec<toml::Value> {
    doc.get(key)
        .and_then(|v| v.as_array())
        .cloned()
        .unwrap_or_default()
}

/// `(x, v, mass)` of a particle.
type ParticleState = ([f64; 3], [f64; 3], f64);

/// `(x, v, mass)` of the closed form's particle table `p` (`particle[0]`).
fn particle_state(p: &toml::Value, dim: usize) -> Result<ParticleState, (String, String)> {
    let x0 = get_vec(p, "x", dim).ok_or(("particle[0].x".to_string(), "expected a vector".to_string()))?;
    let v0 = get_vec(p, "v", dim).unwrap_or([0.0; 3]);
    let m = get_num(p, "mass").ok_or(("particle[0].mass".to_string(), "expected a number".to_string()))?;
    Ok((x0, v0, m))
}

/// Reads the closed-form data from the (overridden) scene document; the scene was checked already,
/// so only the shape (one particle, one anchored zero-rest spring, ...) is checked here.
/// Errors are `(key, message)`.
pub fn closed_data(kind: ClosedForm, doc: &toml::Value, sc: &Scene) -> Result<ClosedData, (String, String)> {
    let dim = sc.dim;
    let bad = |k: &str, m: String| Err((k.to_string(), m));
    let name = kind.name();
    if kind == ClosedForm::SmallAnglePendulum {
        return pendulum_data(doc, sc);
    }
    for key in ["constraint", "plane", "field"] {
        if doc
            .get(key)
            .and_then(|v| v.as_array())
            .is_some_and(|a| !a.is_empty())
        {
            return bad(
                &format!("{key}[0]"),
                format!("the closed form \"{name}\" takes only a particle, a spring, drag and gravity"),
            );
        }
    }
    let allowed = [
        "dim",
        "gravity",
        "integrator",
        "particle",
        "spring",
        "drag",
        "divergence",
    ];
    if let Some(key) = unexpected_key(doc, &allowed) {
        return bad(
            key,
            format!("the closed form \"{name}\" takes only a particle, a spring, drag and gravity"),
        );
    }
    let parts = array_of(doc, "particle");
    if parts.len() != 1 {
        return bad(
            "particle",
            format!(
                "the closed form \"{name}\" needs exactly one particle, found {}",
                parts.len()
            ),
        );
    }
    let p = &parts[0];
    if p.get("fixed").and_then(|v| v.as_bool()) == Some(true) {
        return bad(
            "particle[0].fixed",
            format!("the closed form \"{name}\" needs a moving particle"),
        );
    }
    let (x0, v0, m) = particle_state(p, dim)?;
    let g = get_vec(doc, "gravity", dim).unwrap_or([0.0; 3]);
    let springs = array_of(doc, "spring");
    let drag: f64 = doc
        .get("drag")
        .and_then(|v| v.as_array())
        .map(|a| a.iter().filter_map(|d| get_num(d, "kd")).sum())
        .unwrap_or(0.0);
    let mut data = ClosedData {
        kind,
        dim,
        x0,
        v0,
        m,
        anchor: [0.0; 3],
        ks: 0.0,
        c: drag,
        g,
    };
    match kind {
        ClosedForm::FreeFall => {
            if !springs.is_empty() {
                return bad(
                    "spring[0]",
                    "the closed form \"free-fall\" takes no springs".into(),
                );
            }
            if drag != 0.0 {
                return bad("drag[0].kd", "the closed form \"free-fall\" takes no drag".into());
            }
        }
        _ => {
            if springs.len() != 1 {
                return bad(
                    "spring",
                    format!(
                        "the closed form \"{name}\" needs exactly one spring, found {}",
                        springs.len()
                    ),
                );
            }
            let s = &springs[0];
            let anchor = get_vec(s, "anchor", dim).ok_or((
                "spring[0].anchor".to_string(),
                format!("the closed form \"{name}\" needs a spring to an anchor"),
            ))?;
            if get_num(s, "rest") != Some(0.0) {
                return bad(
                    "spring[0].rest",
                    format!("the closed form \"{name}\" needs rest = 0 (a linear, zero-length spring)"),
                );
            }
            let ks = get_num(s, "ks").unwrap_or(0.0);
            if ks <= 0.0 {
                return bad("spring[0].ks", format!("the closed form \"{name}\" needs ks > 0"));
            }
            let kd = get_num(s, "kd").unwrap_or(0.0);
            data.anchor = anchor;
            data.ks = ks;
            data.c += kd;
            if kind == ClosedForm::HarmonicOscillator && data.c != 0.0 {
                let key = if kd != 0.0 { "spring[0].kd" } else { "drag[0].kd" };
                return bad(
                    key,
                    "the closed form \"harmonic-oscillator\" is undamped: use \"damped-oscillator\"".into(),
                );
            }
        }
    }
    Ok(data)
}

/// The small-angle pendulum: one moving particle, one `distance` constraint to an anchor, gravity,
/// nothing else.
fn pendulum_data(doc: &toml::Value, sc: &Scene) -> Result<ClosedData, (String, String)> {
    let dim = sc.dim;
    let bad = |k: &str, m: &str| {
        Err((
            k.to_string(),
            format!("the closed form \"small-angle-pendulum\" {m}"),
        ))
    };
    let allowed = [
        "dim",
        "gravity",
        "integrator",
        "particle",
        "constraint",
        "constraints",
        "divergence",
    ];
    if let Some(key) = unexpected_key(doc, &allowed) {
        return bad(
            key,
            "takes only a particle, a distance constraint to an anchor and gravity",
        );
    }
    let parts = array_of(doc, "particle");
    if parts.len() != 1 || parts[0].get("fixed").and_then(|v| v.as_bool()) == Some(true) {
        return bad("particle", "needs exactly one moving particle");
    }
    let p = &parts[0];
    let (x0, v0, m) = particle_state(p, dim)?;
    let g = get_vec(doc, "gravity", dim).unwrap_or([0.0; 3]);
    if g.iter().all(|a| *a == 0.0) {
        return bad("gravity", "needs gravity");
    }
    let cons = array_of(doc, "constraint");
    if cons.len() != 1 || cons[0].get("kind").and_then(|v| v.as_str()) != Some("distance") {
        return bad(
            "constraint",
            "needs exactly one [[constraint]] of kind \"distance\"",
        );
    }
    let c = &cons[0];
    if c.get("min").is_some() || c.get("max").is_some() {
        return bad("constraint[0]", "needs a rigid rod, not a distance limit");
    }
    let anchor = get_vec(c, "anchor", dim).ok_or((
        "constraint[0].anchor".to_string(),
        "the closed form \"small-angle-pendulum\" needs a rod to an anchor".to_string(),
    ))?;
    let r: f64 = (0..3).map(|k| (x0[k] - anchor[k]).powi(2)).sum::<f64>().sqrt();
    if let Some(len) = get_num(c, "length") {
        if (len - r).abs() > 1e-9 * len {
            return bad(
                "constraint[0].length",
                "needs the particle to start on the rod (length = its initial distance)",
            );
        }
    }
    Ok(ClosedData {
        kind: ClosedForm::SmallAnglePendulum,
        dim,
        x0,
        v0,
        m,
        anchor,
        ks: 0.0,
        c: 0.0,
        g,
    })
}

/// One swept combination, loaded.
pub struct Prepared {
    /// the scene of each combination
    pub scenes: Vec<Scene>,
    /// closed-form data of each combination (with a closed-form reference)
    pub closed: Vec<Option<ClosedData>>,
    /// end time of the runs (s)
    pub t_end: f64,
}

/// Loads and checks the scene of every combination: all bad input is found here, before anything
/// runs or is written.
pub fn prepare(spec: &Spec) -> Result<Prepared, ExperimentError> {
    let scene_file = spec.scene.display().to_string();
    let text = match spec.scene_label.strip_prefix("builtin:") {
        Some(name) => scene::builtin(name).expect("checked by the parser").to_string(),
        None => crate::limits::read_input(&spec.scene).map_err(|e| {
            ExperimentError::Input(format!(
                "{}: scene: cannot read the scene \"{}\": {e}",
                spec.label, scene_file
            ))
        })?,
    };
    let combos = spec.combinations();
    let mut scenes = Vec::with_capacity(combos.len());
    let mut closed = Vec::with_capacity(combos.len());
    for combo in &combos {
        let overrides = spec.overrides(combo);
        let mut doc = scene::parse(&text, &scene_file)
            .map_err(|e| ExperimentError::Input(format!("{}: scene: {e}", spec.label)))?;
        for (o, (key, _)) in overrides.iter().zip(&spec.sweep) {
            scene::apply_override(&mut doc, o).map_err(|e| {
                ExperimentError::Input(format!(
                    "{}: sweep.\"{key}\": cannot set it in the scene {scene_file}: {e}",
                    spec.label
                ))
            })?;
        }
        let mut sc = scene::from_value(&doc, &scene_file).map_err(|e| {
            if overrides.is_empty() {
                ExperimentError::Input(format!("{}: scene: {e}", spec.label))
            } else {
                ExperimentError::Input(format!(
                    "{}: sweep (with {}): {e}",
                    spec.label,
                    overrides.join(", ")
                ))
            }
        })?;
        sc.path = spec.scene.clone();
        if let Reference::Closed(kind) = spec.reference {
            let d = closed_data(kind, &doc, &sc).map_err(|(k, m)| {
                ExperimentError::Input(format!(
                    "{}: reference.closed_form: scene {scene_file}: {k}: {m}",
                    spec.label
                ))
            })?;
            closed.push(Some(d));
        } else {
            closed.push(None);
        }
        scenes.push(sc);
    }
    let t_end = match spec.t_end.or(scenes[0].integrator.t_end) {
        Some(t) => t,
        // a stability-only experiment has no runs to end
        None if spec.dt.is_empty() => 0.0,
        None => {
            return Err(ExperimentError::Input(format!(
                "{}: t_end: missing (required): the end time (s), here or in the scene's [integrator]",
                spec.label
            )))
        }
    };
    check_budgets(spec, &scenes, t_end)?;
    Ok(Prepared {
        scenes,
        closed,
        t_end,
    })
}

/// Refuses, before anything runs, a run (of any `dt`, or the reference) whose steps exceed the
/// step budget or whose records exceed the memory limit; the error names the experiment's key.
fn check_budgets(spec: &Spec, scenes: &[Scene], t_end: f64) -> Result<(), ExperimentError> {
    if spec.dt.is_empty() {
        return Ok(());
    }
    let mut steps: Vec<(String, f64, bool)> = spec
        .dt
        .iter()
        .enumerate()
        .map(|(d, &h)| (format!("dt[{d}]"), h, false))
        .collect();
    if let Reference::Run { dt, .. } = &spec.reference {
        let key = if dt.is_some() {
            "reference.dt"
        } else {
            "dt (the reference's default step is a tenth of the smallest dt)"
        };
        let h = dt.unwrap_or_else(|| reference_dt(spec, t_end));
        steps.push((key.to_string(), h, true));
    }
    for (key, h, is_reference) in steps {
        let mut cfg = RunConfig::new("", h, t_end);
        cfg.trajectory = spec.error_norm == ErrorNorm::MaxSampled;
        let bad = |e: crate::run::BudgetError| ExperimentError::Input(format!("{}: {key}: {e}", spec.label));
        cfg.check_limits(0, 0, crate::limits::max_steps(), u64::MAX)
            .map_err(bad)?;
        // as the runs record: the reference every step for max-sampled, the others every_for
        let n = cfg.n_steps();
        cfg.every = match (is_reference, cfg.trajectory) {
            (true, true) => 1,
            (true, false) => n,
            (false, _) => every_for(spec, n),
        };
        for sc in scenes {
            cfg.check_budget(&sc.system, &sc.state).map_err(bad)?;
        }
    }
    Ok(())
}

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
}

fn moving_rms(sys: &System, x: &[f64], xr: &[f64]) -> f64 {
    let lay = &sys.layout;
    let d = lay.dim;
    let mut sum = 0.0;
    let mut n = 0usize;
    for b in 0..lay.n_bodies() {
        if sys.mass.inv_m[lay.v_offset(b)] == 0.0 {
            continue;
        }
        let o = lay.x_offset(b);
        let mut s = 0.0;
        for k in 0..d {
            let e = x[o + k] - xr[o + k];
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
                let rec = &outcome.record;
                let nx = sc.state.x.len();
                let nv = sc.state.v.len();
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
                    return Some(rec.x[last * nx..(last + 1) * nx].to_vec());
                }
                let k = match times.binary_search_by(|a| a.partial_cmp(&t).unwrap()) {
                    Ok(k) => return Some(rec.x[k * nx..(k + 1) * nx].to_vec()),
                    Err(0) => 0,
                    Err(k) => k - 1,
                };
                let (t0, t1) = (times[k], times[k + 1]);
                let h = t1 - t0;
                let s = (t - t0) / h;
                let x0 = &rec.x[k * nx..(k + 1) * nx];
                let x1 = &rec.x[(k + 1) * nx..(k + 2) * nx];
                let mut out = vec![0.0; nx];
                if nx == nv {
                    // cubic Hermite interpolation with the recorded velocities
                    let v0 = &rec.v[k * nv..(k + 1) * nv];
                    let v1 = &rec.v[(k + 1) * nv..(k + 2) * nv];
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
        }
    }

    fn final_energy(&self, sc: &Scene, t_end: f64) -> Option<f64> {
        match self {
            RefSolution::Missing(_) => None,
            RefSolution::Run { outcome } => Some(outcome.summary.energy.final_),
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
                Some(moving_rms(&sc.system, &o.state.x, &xr))
            }
            ErrorNorm::MaxSampled => {
                let nx = sc.state.x.len();
                let mut worst: f64 = 0.0;
                for (r, &t) in o.record.times.iter().enumerate() {
                    let xr = self.positions_at(sc, t)?;
                    worst = worst.max(moving_rms(&sc.system, &o.record.x[r * nx..(r + 1) * nx], &xr));
                }
                Some(worst)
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

fn options(spec: &Spec, sc: &Scene) -> Options {
    let mut opts = Options::default();
    if let Some(r) = spec.rtol.or(sc.integrator.rtol) {
        opts.rtol = r;
    }
    if let Some(a) = spec.atol.or(sc.integrator.atol) {
        opts.atol = a;
    }
    opts
}

/// The default reference step: a tenth of the smallest step (or t_end / 1000 without steps).
fn reference_dt(spec: &Spec, t_end: f64) -> f64 {
    spec.dt.iter().copied().fold(f64::INFINITY, f64::min).min(t_end) / 10.0
}

/// Computes the reference of combination `c`.
pub fn reference(spec: &Spec, prep: &Prepared, c: usize) -> RefSolution {
    let sc = &prep.scenes[c];
    match &spec.reference {
        Reference::None => RefSolution::Missing("the experiment has no [reference]".into()),
        Reference::Closed(_) => RefSolution::Closed(prep.closed[c].clone().expect("prepared")),
        Reference::Run {
            integrator,
            dt,
            rtol,
            atol,
        } => {
            let h = dt.unwrap_or_else(|| reference_dt(spec, prep.t_end));
            let mut cfg = RunConfig::new(integrator, h, prep.t_end);
            cfg.opts = options(spec, sc);
            if let Some(r) = rtol {
                cfg.opts.rtol = *r;
            } else if integrate::info(integrator).is_some_and(|i| i.adaptive) {
                cfg.opts.rtol = 1e-10;
            }
            cfg.opts.atol = atol.unwrap_or(cfg.opts.rtol * 1e-3);
            cfg.trajectory = spec.error_norm == ErrorNorm::MaxSampled;
            cfg.every = if cfg.trajectory { 1 } else { cfg.n_steps() };
            if let Some(f) = sc.divergence_energy_factor {
                cfg.energy_factor = f;
            }
            let o = simulate(&sc.system, sc.state.clone(), &cfg);
            if o.summary.status != "completed" {
                RefSolution::Missing(format!(
                    "the reference run ({integrator}, dt = {h} s) diverged: {}",
                    o.summary.reason.clone().unwrap_or_default()
                ))
            } else {
                RefSolution::Run { outcome: Box::new(o) }
            }
        }
    }
}

/// Records kept for the energy plot: about 500 points a run unless `every` is given.
fn every_for(spec: &Spec, n_steps: usize) -> usize {
    spec.every.unwrap_or_else(|| (n_steps / 500).max(1))
}

/// Progress on stderr: a bar on a terminal, plain lines otherwise.
pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
    done: AtomicUsize,
    total: usize,
    what: &'static str,
    lock: Mutex<()>,
}

impl Progress {
    /// Progress over `total` items.
    pub fn new(total: usize, what: &'static str, quiet: bool) -> Self {
        let bar = if !quiet && std::io::stderr().is_terminal() && total > 0 {
            let b = indicatif::ProgressBar::new(total as u64);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{prefix:>10} [{bar:40}] {pos}/{len} {msg} ({elapsed}, eta {eta})",
            ) {
                b.set_style(style.progress_chars("=> "));
            }
            b.set_prefix(what);
            Some(b)
        } else {
            None
        };
        Progress {
            bar,
            done: AtomicUsize::new(0),
            total,
            what,
            lock: Mutex::new(()),
        }
    }
    /// One item finished.
    pub fn tick(&self, msg: &str, quiet: bool) {
        let k = self.done.fetch_add(1, Ordering::SeqCst) + 1;
        if let Some(b) = &self.bar {
            b.set_message(msg.to_string());
            b.inc(1);
        } else if !quiet {
            let step = (self.total / 100).max(1);
            if k.is_multiple_of(step) || k == self.total {
                let _g = self.lock.lock();
                eprintln!("{} {k}/{}: {msg}", self.what, self.total);
            }
        }
    }
    /// Ends the bar.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// Everything an execution produced (for one shard or all).
pub struct Produced {
    /// rows of results.csv, by run index
    pub rows: Vec<Row>,
    /// rows of stability.csv, by task index
    pub stability: Vec<StabRow>,
    /// energy series of the runs chosen for the energy plot
    pub energy: Vec<EnergySeries>,
    /// reasons references are missing, by combination
    pub reference_notes: Vec<String>,
}

/// Runs the runs and stability tasks of `shard` (all without a shard) on the current rayon pool.
pub fn execute(spec: &Spec, prep: &Prepared, shard: Option<(usize, usize)>, quiet: bool) -> Produced {
    let in_shard = |i: usize| shard.is_none_or(|(k, n)| i % n == k);
    let n_runs = spec.n_runs();
    let run_ids: Vec<usize> = (0..n_runs).filter(|&i| in_shard(i)).collect();
    let n_combo = prep.scenes.len();
    let per_combo = spec.integrators.len() * spec.dt.len();
    let needed: Vec<usize> = (0..n_combo)
        .filter(|&c| per_combo > 0 && run_ids.iter().any(|&i| i / per_combo == c))
        .collect();
    let refs: Vec<(usize, RefSolution)> = needed
        .par_iter()
        .map(|&c| (c, reference(spec, prep, c)))
        .collect();
    let mut reference_notes = Vec::new();
    for (c, r) in &refs {
        if let RefSolution::Missing(why) = r {
            if !matches!(spec.reference, Reference::None) {
                let combo = spec.combinations()[*c]
                    .iter()
                    .map(render_value)
                    .collect::<Vec<_>>()
                    .join(", ");
                reference_notes.push(if combo.is_empty() {
                    why.clone()
                } else {
                    format!("({combo}) {why}")
                });
            }
        }
    }
    let ref_of = |c: usize| &refs.iter().find(|(k, _)| *k == c).expect("computed").1;
    let progress = Progress::new(run_ids.len(), "runs", quiet);
    let combos = spec.combinations();
    let results: Vec<(Row, Option<EnergySeries>)> = run_ids
        .par_iter()
        .map(|&i| {
            let (c, ii, d) = spec.run_at(i);
            let sc = &prep.scenes[c];
            let name = &spec.integrators[ii];
            let mut cfg = RunConfig::new(name, spec.dt[d], prep.t_end);
            cfg.opts = options(spec, sc);
            if let Some(f) = sc.divergence_energy_factor {
                cfg.energy_factor = f;
            }
            let keep_energy = spec.records_energy(i);
            cfg.trajectory = spec.error_norm == ErrorNorm::MaxSampled;
            let n = cfg.n_steps();
            cfg.every = if keep_energy || cfg.trajectory {
                every_for(spec, n)
            } else {
                n
            };
            let o = simulate(&sc.system, sc.state.clone(), &cfg);
            let completed = o.summary.status == "completed";
            let error = if completed {
                ref_of(c).error(sc, &o, spec.error_norm, prep.t_end)
            } else {
                None
            };
            let row = Row::from_outcome(i, &o, error, combos[c].iter().map(render_value).collect());
            let series = keep_energy.then(|| EnergySeries::from_record(i, name, &o));
            progress.tick(
                &format!(
                    "{name} dt={} {}",
                    spec.dt[d],
                    if completed { "completed" } else { "diverged" }
                ),
                quiet,
            );
            (row, series)
        })
        .collect();
    progress.finish();
    let mut rows = Vec::with_capacity(results.len());
    let mut energy = Vec::new();
    for (r, s) in results {
        rows.push(r);
        energy.extend(s);
    }
    let stability = match &spec.stability {
        None => Vec::new(),
        Some(_) => {
            let ids: Vec<usize> = (0..spec.n_stability()).filter(|&k| in_shard(k)).collect();
            let progress = Progress::new(ids.len(), "stability", quiet);
            let out: Vec<StabRow> = ids
                .par_iter()
                .map(|&k| {
                    let r = frontier(spec, prep, k);
                    progress.tick(
                        &format!("{} ks={}", r.integrator, crate::limits::fmt_num(r.stiffness)),
                        quiet,
                    );
                    r
                })
                .collect();
            progress.finish();
            out
        }
    };
    Produced {
        rows,
        stability,
        energy,
        reference_notes,
    }
}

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
/// the stiffest spring neither diverges nor lets the energy leave `energy_factor` times its scale.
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
        Some(o.summary.status == "completed")
    };
    let h0 = (1.0 / omega).clamp(st.h_min, st.h_max);
    let mut limit = "bisection";
    let (mut lo, mut hi): (Option<f64>, Option<f64>) = (None, None);
    match trial(h0) {
        Some(true) => {
            lo = Some(h0);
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
        }
        Some(false) => {
            hi = Some(h0);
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
        }
        None => limit = "step budget",
    }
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
    }
}
