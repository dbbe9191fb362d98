//! Inequality constraints `C(x) >= 0`: particles against obstacles (planes, inside or outside
//! spheres) and distance limits on rods (joint limits), with restitution and Coulomb friction.
//!
//! Each pair (particle, obstacle) or limit is a one-row condition, the gap `phi(x)` with its normal
//! Jacobian `J_n = dphi/dx`:
//!
//! ```text
//! plane  n . x >= offset:        phi = n . x - offset,       J_n = n^T
//! outside a sphere (c, R):       phi = |x - c| - R,          J_n = u^T,  u = (x - c)/|x - c|
//! inside a sphere (c, R):        phi = R - |x - c|,          J_n = -u^T
//! rod limit  min <= l <= max:    phi = l - min  or  max - l,  J_n = +-[u^T, -u^T]
//! ```
//! Contacts are resolved after each step of any integrator ([`crate::integrate::constrained`]),
//! by the QP of [`qp`] (the default) or the simple response of [`simple`]; `docs/constraints.md`
//! has the formulation and its sources.

pub mod qp;
pub mod simple;

/// The shape of an obstacle.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// particles stay where `normal . x >= offset` (unit normal)
    Plane {
        /// unit normal
        normal: [f64; 3],
        /// m
        offset: f64,
    },
    /// a sphere (a circle in 2D): particles stay outside, or inside
    Sphere {
        /// centre (m)
        centre: [f64; 3],
        /// radius (m)
        radius: f64,
        /// particles are kept inside (a bowl) rather than outside (a ball)
        inside: bool,
    },
}

/// An obstacle that every moving particle meets.
#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    /// where it is
    pub shape: Shape,
    /// Newton's coefficient of restitution in [0, 1]
    pub restitution: f64,
    /// Coulomb friction coefficient mu >= 0
    pub friction: f64,
}

/// A distance limit `min <= |x_a - x_b| <= max` (or to an anchor).
#[derive(Clone, Debug, PartialEq)]
pub struct Limit {
    /// particles (a, b); `b` unused when anchored
    pub parts: [usize; 2],
    /// 2 for two particles, 1 for an anchor
    pub n_parts: usize,
    /// the anchor (m)
    pub anchor: [f64; 3],
    /// lower limit (m)
    pub min: Option<f64>,
    /// upper limit (m)
    pub max: Option<f64>,
    /// restitution in [0, 1]
    pub restitution: f64,
}

/// How contacts are resolved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ContactMethod {
    /// a QP over velocities with clarabel (friction cones)
    #[default]
    Qp,
    /// reflect the normal velocity with restitution, tangential unchanged
    Simple,
}

impl ContactMethod {
    /// Every method, in the order the command line lists them.
    pub const ALL: [ContactMethod; 2] = [ContactMethod::Qp, ContactMethod::Simple];
    /// The name in scene files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ContactMethod::Qp => "qp",
            ContactMethod::Simple => "simple",
        }
    }
    /// From a name.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "qp" => Some(ContactMethod::Qp),
            "simple" => Some(ContactMethod::Simple),
            _ => None,
        }
    }
}

/// What the simple response does with a penetrating particle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Penetration {
    /// push it back to the surface along the normal
    #[default]
    Push,
    /// go back to the impact time along the step, reflect, and finish the step
    Interpolate,
}

impl Penetration {
    /// The name in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Penetration::Push => "push",
            Penetration::Interpolate => "interpolate",
        }
    }
}

/// The `[contact]` table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactSettings {
    /// QP or simple
    pub method: ContactMethod,
    /// push back or interpolate (simple response)
    pub penetration: Penetration,
    /// a contact is active when `phi < margin` at the end of a step (m)
    pub margin: f64,
}

impl Default for ContactSettings {
    fn default() -> Self {
        ContactSettings {
            method: ContactMethod::Qp,
            penetration: Penetration::Push,
            margin: 1e-9,
        }
    }
}

/// Where a contact row comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// obstacle `o` and particle `p`
    Obstacle(usize, usize),
    /// limit `l`: `false` for `min`, `true` for `max`
    Limit(usize, bool),
}

/// One contact row: the gap, its normal Jacobian, and the tangent directions for friction.
#[derive(Clone, Copy, Debug)]
pub struct Row {
    /// where it comes from
    pub source: Source,
    /// particles
    pub parts: [usize; 2],
    /// number of particles (1 or 2)
    pub np: usize,
    /// `J_n`, `dim` numbers per particle
    pub jac: [f64; 6],
    /// tangent directions (obstacles only), `dim - 1` of them
    pub tangents: [[f64; 3]; 2],
    /// gap (m)
    pub phi: f64,
    /// restitution
    pub e: f64,
    /// friction
    pub mu: f64,
}

/// The obstacles and limits of a system.
#[derive(Clone, Debug, Default)]
pub struct ContactSet {
    /// spatial dimension
    pub dim: usize,
    /// obstacles
    pub obstacles: Vec<Obstacle>,
    /// distance limits
    pub limits: Vec<Limit>,
    /// settings
    pub settings: ContactSettings,
}

fn tangents_of(n: &[f64; 3], dim: usize) -> [[f64; 3]; 2] {
    if dim == 2 {
        return [[-n[1], n[0], 0.0], [0.0; 3]];
    }
    let e = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let d = e[0] * n[0] + e[1] * n[1] + e[2] * n[2];
    let t = [e[0] - d * n[0], e[1] - d * n[1], e[2] - d * n[2]];
    let l = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
    let t1 = [t[0] / l, t[1] / l, t[2] / l];
    let t2 = [
        n[1] * t1[2] - n[2] * t1[1],
        n[2] * t1[0] - n[0] * t1[2],
        n[0] * t1[1] - n[1] * t1[0],
    ];
    [t1, t2]
}

impl ContactSet {
    /// No obstacles or limits.
    pub fn empty(dim: usize) -> Self {
        ContactSet {
            dim,
            ..Default::default()
        }
    }
    /// Whether there is nothing to collide with.
    pub fn is_empty(&self) -> bool {
        self.obstacles.is_empty() && self.limits.is_empty()
    }

    /// The row from `source` at positions `x`.
    pub fn row(&self, source: Source, x: &[f64]) -> Row {
        let d = self.dim;
        let mut row = Row {
            source,
            parts: [0; 2],
            np: 1,
            jac: [0.0; 6],
            tangents: [[0.0; 3]; 2],
            phi: 0.0,
            e: 0.0,
            mu: 0.0,
        };
        match source {
            Source::Obstacle(o, p) => {
                let ob = &self.obstacles[o];
                row.parts = [p, p];
                row.e = ob.restitution;
                row.mu = ob.friction;
                let xp = &x[p * d..p * d + d];
                let n = match &ob.shape {
                    Shape::Plane { normal, offset } => {
                        row.phi = (0..d).map(|k| normal[k] * xp[k]).sum::<f64>() - offset;
                        *normal
                    }
                    Shape::Sphere {
                        centre,
                        radius,
                        inside,
                    } => {
                        let mut r = [0.0; 3];
                        for k in 0..d {
                            r[k] = xp[k] - centre[k];
                        }
                        let l = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
                        // at the centre the direction is undefined: take the first axis
                        let u = if l > 0.0 {
                            [r[0] / l, r[1] / l, r[2] / l]
                        } else {
                            [1.0, 0.0, 0.0]
                        };
                        if *inside {
                            row.phi = radius - l;
                            [-u[0], -u[1], -u[2]]
                        } else {
                            row.phi = l - radius;
                            u
                        }
                    }
                };
                row.jac[..d].copy_from_slice(&n[..d]);
                row.tangents = tangents_of(&n, d);
            }
            Source::Limit(l, upper) => {
                let lim = &self.limits[l];
                row.parts = lim.parts;
                row.np = lim.n_parts;
                row.e = lim.restitution;
                let a = lim.parts[0];
                let mut r = [0.0; 3];
                for k in 0..d {
                    let other = if lim.n_parts == 2 {
                        x[lim.parts[1] * d + k]
                    } else {
                        lim.anchor[k]
                    };
                    r[k] = x[a * d + k] - other;
                }
                let len = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
                let u = if len > 0.0 {
                    [r[0] / len, r[1] / len, r[2] / len]
                } else {
                    [1.0, 0.0, 0.0]
                };
                let s = if upper { -1.0 } else { 1.0 };
                row.phi = if upper {
                    lim.max.unwrap_or(f64::INFINITY) - len
                } else {
                    len - lim.min.unwrap_or(0.0)
                };
                for k in 0..d {
                    row.jac[k] = s * u[k];
                    if lim.n_parts == 2 {
                        row.jac[d + k] = -s * u[k];
                    }
                }
            }
        }
        row
    }

    /// Every row whose gap at `x` is below `margin`, for the moving particles (`inv_m` non-zero).
    pub fn active(&self, x: &[f64], inv_m: &[f64], margin: f64, out: &mut Vec<Row>) {
        out.clear();
        let d = self.dim;
        let n = inv_m.len() / d.max(1);
        for o in 0..self.obstacles.len() {
            for p in 0..n {
                if inv_m[p * d] == 0.0 {
                    continue;
                }
                let row = self.row(Source::Obstacle(o, p), x);
                if row.phi < margin {
                    out.push(row);
                }
            }
        }
        for (l, lim) in self.limits.iter().enumerate() {
            let moving = lim.parts[..lim.n_parts].iter().any(|&p| inv_m[p * d] != 0.0);
            if !moving {
                continue;
            }
            for upper in [false, true] {
                if (upper && lim.max.is_none()) || (!upper && lim.min.is_none()) {
                    continue;
                }
                let row = self.row(Source::Limit(l, upper), x);
                if row.phi < margin {
                    out.push(row);
                }
            }
        }
    }

    /// The deepest penetration `max(0, -phi)` over all rows at `x` (m).
    pub fn max_penetration(&self, x: &[f64], inv_m: &[f64], buf: &mut Vec<Row>) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        self.active(x, inv_m, 0.0, buf);
        buf.iter().fold(0.0f64, |m, r| m.max(-r.phi))
    }

    /// `J_n w` for one row.
    pub fn jn(&self, row: &Row, w: &[f64]) -> f64 {
        let d = self.dim;
        let mut s = 0.0;
        for i in 0..row.np {
            for k in 0..d {
                s += row.jac[i * d + k] * w[row.parts[i] * d + k];
            }
        }
        s
    }

    /// `J_n W J_n^T` for one row.
    pub fn jwj(&self, row: &Row, inv_m: &[f64]) -> f64 {
        let d = self.dim;
        let mut s = 0.0;
        for i in 0..row.np {
            for k in 0..d {
                s += row.jac[i * d + k].powi(2) * inv_m[row.parts[i] * d + k];
            }
        }
        s
    }

    /// `q += W J_n^T * s` for one row.
    pub fn add_wjt(&self, row: &Row, inv_m: &[f64], s: f64, q: &mut [f64]) {
        let d = self.dim;
        for i in 0..row.np {
            for k in 0..d {
                let g = row.parts[i] * d + k;
                q[g] += inv_m[g] * row.jac[i * d + k] * s;
            }
        }
    }

    /// Pushes the positions out of every penetrating row (`phi < 0`) along `W J_n^T`, by
    /// Gauss-Seidel sweeps (at most `sweeps`), re-evaluating each row. Returns the remaining
    /// deepest penetration.
    pub fn push_out(&self, rows: &[Row], inv_m: &[f64], x: &mut [f64], sweeps: usize) -> f64 {
        let mut worst = 0.0f64;
        for _ in 0..sweeps {
            worst = 0.0;
            for r in rows {
                let row = self.row(r.source, x);
                if row.phi >= 0.0 {
                    continue;
                }
                worst = worst.max(-row.phi);
                let k = self.jwj(&row, inv_m);
                if k > 0.0 {
                    self.add_wjt(&row, inv_m, -row.phi / k, x);
                }
            }
            if worst == 0.0 {
                break;
            }
        }
        worst
    }
}

/// Failures of the contact resolution (recorded as a divergence).
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum ContactError {
    /// the QP had no solution or the solver failed
    #[error("contact QP failed: {0}")]
    Qp(String),
}
