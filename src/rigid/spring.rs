//! Damped springs between points of bodies (and particles, and fixed anchors): the term
//! "body-spring".
//!
//! With `d = p_a - p_b`, `u = pdot_a - pdot_b` (points and velocities from [`super::point`]),
//! `l = |d|`, `n = d / l`:
//! ```text
//! rest L > 0:  f = -(ks (l - L) + kd n.u) n      U = ks/2 (l - L)^2     Psi = kd/2 (n.u)^2
//!              K = df/dd = -n (ks n + kd P u)^T - s P,  P = (1 - n n^T)/l,  s = ks (l - L) + kd n.u
//!              D = df/du = -kd n n^T
//! rest L = 0:  f = -ks d - kd u,   K = -ks 1,   D = -kd 1,   U = ks/2 |d|^2,  Psi = kd/2 |u|^2
//! ```
//! On the stencil of both points' coordinates `S = [G_a, -G_b]` (`Sdot` likewise from
//! `dpdot/dq`): the generalized force `S^T f` (the force on each centre and its torque `r x R^T f`
//! in body axes), and
//! ```text
//! dfdv = S^T D S        dfdx = S^T K S + S^T D Sdot + H_a(f) + H_b(-f)
//! ```
//! with `H` each lever's geometric stiffness. `exact` gives these blocks (not symmetric: the
//! levers and the damping's turn); `projected` gives the symmetric part of `dfdx` projected to
//! negative semi-definite (eigenvalues clamped, [`crate::model::project_psd`]) and the same `dfdv`
//! (symmetric, negative semi-definite). Source: Witkin & Baraff 2001, "Rigid Body Dynamics" (forces
//! at points, `T = r x F`); the Jacobians are checked by finite differences in tests/rigid_derivatives.rs.

use super::point::{Attach, PointState};
use crate::model::{project_psd, Force, ForceDecl, ForceJacobian, JacobianSink, Stiffness, MAX_K};
use crate::state::Layout;

/// One spring between two points.
#[derive(Clone, Debug, PartialEq)]
pub struct PointSpring {
    /// first end
    pub a: Attach,
    /// second end
    pub b: Attach,
    /// N/m
    pub ks: f64,
    /// N s/m
    pub kd: f64,
    /// rest length (m)
    pub rest: f64,
}

/// The springs with a body point at one end or both.
pub struct BodySprings {
    layout: Layout,
    springs: Vec<PointSpring>,
}

/// One spring's stencil, force and Jacobian blocks at a state.
struct Local {
    k: usize,
    dofs: [usize; MAX_K],
    force: [f64; MAX_K],
    dfdx: [f64; MAX_K * MAX_K],
    dfdv: [f64; MAX_K * MAX_K],
}

impl BodySprings {
    /// The springs on the bodies of `layout` (a copy of it: where each body's coordinates are).
    pub fn new(layout: &Layout, springs: Vec<PointSpring>) -> Self {
        BodySprings {
            layout: layout.clone(),
            springs,
        }
    }

    /// `(d, u)` of spring `s` and its two point states.
    fn ends(&self, s: &PointSpring, x: &[f64], v: &[f64]) -> (PointState, PointState, [f64; 3], [f64; 3]) {
        let pa = PointState::eval(&self.layout, &s.a, x, v);
        let pb = PointState::eval(&self.layout, &s.b, x, v);
        let d = [0, 1, 2].map(|k| pa.p[k] - pb.p[k]);
        let u = [0, 1, 2].map(|k| pa.pdot[k] - pb.pdot[k]);
        (pa, pb, d, u)
    }

    /// The spring force `f` on end a and its derivatives `K`, `D` (3 x 3, row-major).
    fn law(s: &PointSpring, d: &[f64; 3], u: &[f64; 3], dim: usize) -> ([f64; 3], [f64; 9], [f64; 9]) {
        let (mut f, mut kk, mut dd) = ([0.0; 3], [0.0; 9], [0.0; 9]);
        if s.rest == 0.0 {
            for a in 0..dim {
                f[a] = -s.ks * d[a] - s.kd * u[a];
                kk[a * 3 + a] = -s.ks;
                dd[a * 3 + a] = -s.kd;
            }
            return (f, kk, dd);
        }
        let l = d.iter().map(|c| c * c).sum::<f64>().sqrt();
        if l < 1e-300 {
            return (f, kk, dd);
        }
        let n = d.map(|c| c / l);
        let nu: f64 = (0..3).map(|a| n[a] * u[a]).sum();
        let sv = s.ks * (l - s.rest) + s.kd * nu;
        // P u = (u - n (n.u)) / l
        let pu = [0, 1, 2].map(|a| (u[a] - n[a] * nu) / l);
        for a in 0..dim {
            f[a] = -sv * n[a];
            for b in 0..dim {
                let p = ((a == b) as u8 as f64 - n[a] * n[b]) / l;
                kk[a * 3 + b] = -n[a] * (s.ks * n[b] + s.kd * pu[b]) - sv * p;
                dd[a * 3 + b] = -s.kd * n[a] * n[b];
            }
        }
        (f, kk, dd)
    }

    /// Spring `s`'s stencil, generalized force and exact blocks at `(x, v)`.
    fn local(&self, s: &PointSpring, x: &[f64], v: &[f64]) -> Local {
        let dim = self.layout.dim;
        let (pa, pb, d, u) = self.ends(s, x, v);
        let (f, kk, dd) = Self::law(s, &d, &u, dim);
        let k = pa.n + pb.n;
        let mut l = Local {
            k,
            dofs: [0; MAX_K],
            force: [0.0; MAX_K],
            dfdx: [0.0; MAX_K * MAX_K],
            dfdv: [0.0; MAX_K * MAX_K],
        };
        // S and Sdot: dim x k
        let (mut sm, mut sd) = ([[0.0; MAX_K]; 3], [[0.0; MAX_K]; 3]);
        for (o, p, sign) in [(0, &pa, 1.0), (pa.n, &pb, -1.0)] {
            for j in 0..p.n {
                l.dofs[o + j] = p.dofs[j];
                for a in 0..dim {
                    sm[a][o + j] = sign * p.g[a][j];
                    sd[a][o + j] = sign * p.gdot[a][j];
                }
            }
        }
        for i in 0..k {
            l.force[i] = (0..dim).map(|a| sm[a][i] * f[a]).sum();
            for j in 0..k {
                let (mut x_ij, mut v_ij) = (0.0, 0.0);
                for a in 0..dim {
                    for b in 0..dim {
                        x_ij += sm[a][i] * (kk[a * 3 + b] * sm[b][j] + dd[a * 3 + b] * sd[b][j]);
                        v_ij += sm[a][i] * dd[a * 3 + b] * sm[b][j];
                    }
                }
                l.dfdx[i * k + j] = x_ij;
                l.dfdv[i * k + j] = v_ij;
            }
        }
        pa.add_lever_stiffness(&f, &mut l.dfdx, k, 0);
        pb.add_lever_stiffness(&f.map(|c| -c), &mut l.dfdx, k, pa.n);
        l
    }
}

crate::model::derived_accessors!([] BodySprings);

impl Force for BodySprings {
    fn name(&self) -> &str {
        "body-spring"
    }
    /// One element per spring; variational (`U`, `Psi` above); symmetric only projected.
    fn declared(&self) -> ForceDecl {
        ForceDecl {
            elements: self.springs.len(),
            variational: true,
            velocity_dependent: self.springs.iter().any(|s| s.kd != 0.0),
            symmetric_exact: false,
            symmetric_projected: true,
        }
    }
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        Some(self)
    }
    fn add_force(&self, _t: f64, x: &[f64], v: &[f64], f: &mut [f64]) {
        for s in &self.springs {
            let l = self.local(s, x, v);
            for i in 0..l.k {
                f[l.dofs[i]] += l.force[i];
            }
        }
    }
    fn potential(&self, x: &[f64]) -> Option<f64> {
        let mut e = 0.0;
        for s in &self.springs {
            let (_, _, d, _) = self.ends(s, x, x);
            let l2: f64 = d.iter().map(|c| c * c).sum();
            e += if s.rest == 0.0 {
                0.5 * s.ks * l2
            } else {
                0.5 * s.ks * (l2.sqrt() - s.rest).powi(2)
            };
        }
        Some(e)
    }
    fn dissipation(&self, _t: f64, x: &[f64], v: &[f64]) -> Option<f64> {
        let mut psi = 0.0;
        for s in &self.springs {
            let (_, _, d, u) = self.ends(s, x, v);
            if s.rest == 0.0 {
                psi += 0.5 * s.kd * u.iter().map(|c| c * c).sum::<f64>();
            } else {
                let l = d.iter().map(|c| c * c).sum::<f64>().sqrt();
                if l > 1e-300 {
                    let nu: f64 = (0..3).map(|a| d[a] * u[a]).sum::<f64>() / l;
                    psi += 0.5 * s.kd * nu * nu;
                }
            }
        }
        Some(psi)
    }
}

impl ForceJacobian for BodySprings {
    fn pattern(&self, block: &mut dyn FnMut(&[usize])) {
        let (x, v) = (vec![0.0; self.layout.nx()], vec![0.0; self.layout.nv()]);
        for s in &self.springs {
            let pa = PointState::eval(&self.layout, &s.a, &x, &v);
            let pb = PointState::eval(&self.layout, &s.b, &x, &v);
            let mut dofs = [0usize; MAX_K];
            dofs[..pa.n].copy_from_slice(&pa.dofs[..pa.n]);
            dofs[pa.n..pa.n + pb.n].copy_from_slice(&pb.dofs[..pb.n]);
            block(&dofs[..pa.n + pb.n]);
        }
    }
    fn add_blocks(&self, _t: f64, x: &[f64], v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink) {
        for s in &self.springs {
            let mut l = self.local(s, x, v);
            let k = l.k;
            if mode != Stiffness::Exact {
                // -psd(-sym(dfdx))
                let mut a = [0.0; MAX_K * MAX_K];
                for i in 0..k {
                    for j in 0..k {
                        a[i * k + j] = -0.5 * (l.dfdx[i * k + j] + l.dfdx[j * k + i]);
                    }
                }
                project_psd(&mut a, k);
                for (o, ai) in l.dfdx[..k * k].iter_mut().zip(&a[..k * k]) {
                    *o = -ai;
                }
            }
            sink.add_block(&l.dofs[..k], Some(&l.dfdx[..k * k]), Some(&l.dfdv[..k * k]));
        }
    }
}
