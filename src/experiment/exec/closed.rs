//! The closed-form references: a harmonic or damped oscillator, free fall and the small-angle
//! pendulum, with the data they read off the (overridden) scene document and the checks that the
//! scene is of the right shape (one particle, one anchored zero-rest spring, ...).

use super::super::spec::ClosedForm;
use crate::scene::Scene;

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
    let p = single_particle(doc, name)?;
    let (x0, v0, m) = particle_state(&p, dim)?;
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
        _ => add_spring(&mut data, &springs)?,
    }
    Ok(data)
}

/// The one moving particle of an oscillator or free-fall scene, which holds nothing but a
/// particle, springs, drag and gravity.
fn single_particle(doc: &toml::Value, name: &str) -> Result<toml::Value, (String, String)> {
    let bad = |k: &str, m: String| Err((k.to_string(), m));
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
    let mut parts = array_of(doc, "particle");
    if parts.len() != 1 {
        return bad(
            "particle",
            format!(
                "the closed form \"{name}\" needs exactly one particle, found {}",
                parts.len()
            ),
        );
    }
    let p = parts.remove(0);
    if p.get("fixed").and_then(|v| v.as_bool()) == Some(true) {
        return bad(
            "particle[0].fixed",
            format!("the closed form \"{name}\" needs a moving particle"),
        );
    }
    Ok(p)
}

/// The oscillators' one anchored, zero-rest spring: its anchor, stiffness and damping into `data`.
fn add_spring(data: &mut ClosedData, springs: &[toml::Value]) -> Result<(), (String, String)> {
    let bad = |k: &str, m: String| Err((k.to_string(), m));
    let (kind, dim) = (data.kind, data.dim);
    let name = kind.name();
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
    Ok(())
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
