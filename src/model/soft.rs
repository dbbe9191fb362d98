//! Conditions used as soft energies.
//!
//! A [`Condition`] (see [`super::condition`]: `C(x)` on a stencil of particles, `k` local
//! coordinates, its Jacobian `jac = dC/dx` and second derivatives `d2C_i/dx2`) used as a soft
//! energy (Witkin 2001, "Physically Based Modeling", energy functions; Baraff & Witkin 1998,
//! section 4):
//!
//! ```text
//! E    = ks/2 |C|^2
//! f    = -ks jac^T C - kd jac^T Cdot,         Cdot = jac v
//! s    = ks C + kd Cdot                       (the force along each row: a spring's tension)
//! dfdx = -(ks jac^T jac + sum_i s_i d2C_i/dx2)    (or its PSD projection)
//! dfdv = -kd jac^T jac
//! ```
//! The geometric term uses the whole row force `s`, damping included: the position derivative of
//! the damping force is `-kd (sum_i Cdot_i d2C_i/dx2 + jac^T d(jac v)/dx)`, and its symmetric first
//! part is kept (for a spring, the transverse stiffness is the tension over the length,
//! `(ks (l - L) + kd ldot) / l`). Leaving it out, as Baraff & Witkin do, costs Newton its quadratic
//! convergence on a fast-falling damped cloth, where it is as large as the mass in the
//! out-of-plane directions (Newton then oscillated and stalled). The second part,
//! `-kd jac^T d(jac v)/dx`, is not symmetric and is left out (a spring: `-kd/l u v_rel^T (I - u u^T)`).
//! With `kd = 0` everything is exact.
//!
//! A condition may damp other rates than its rows' (`Condition::damping_rows`, springs whose damping
//! does not act along `C`): with damping rows `D`, `f = -ks jac^T C - kd D^T D v`,
//! `dfdv = -kd D^T D`, `Psi = kd/2 |D v|^2`, the row forces `s = ks C`, and the damped rates
//! `kd D v` go to the condition's closed-form stiffness, which adds the symmetric part of their
//! position derivative itself.

use super::{CompliantRows, Force, ForceDecl, ForceJacobian, JacobianSink, Stiffness, MAX_K, MAX_ROWS};
use crate::state::ParticleCoords;

pub use super::condition::{exact_stiffness, Condition};

/// One soft element: a condition with its stiffness and damping.
#[derive(Clone, Debug)]
pub struct Element<C> {
    /// the condition
    pub cond: C,
    /// stiffness (N/m for a length condition)
    pub ks: f64,
    /// damping along the condition (N s/m for a length condition)
    pub kd: f64,
}

/// A list of conditions used as the soft energy `E = ks/2 |C|^2` with damping `-kd jac^T Cdot`.
pub struct SoftCondition<C> {
    name: String,
    coords: ParticleCoords,
    elements: Vec<Element<C>>,
    /// whether some element is damped (`kd != 0`): the term depends on the velocities
    damped: bool,
}

impl<C: Condition> SoftCondition<C> {
    /// A soft term named `name` over `elements`, in `dim` dimensions.
    pub fn new(name: impl Into<String>, dim: usize, elements: Vec<Element<C>>) -> Self {
        SoftCondition {
            name: name.into(),
            coords: ParticleCoords::new(dim),
            damped: elements.iter().any(|e| e.kd != 0.0),
            elements,
        }
    }

    /// The elements (fixed once built, so that the declaration stays true).
    pub fn elements(&self) -> &[Element<C>] {
        &self.elements
    }

    #[inline]
    fn dofs(&self, cond: &C, out: &mut [usize; MAX_K]) -> usize {
        self.coords.stencil_dofs(cond.particles(), out)
    }
}

super::derived_accessors!([C: Condition] SoftCondition<C>);

/// One element's local values on the stack: positions, velocities, `C`, `jac`, the damping rows
/// and the row forces.
struct Local {
    k: usize,
    rows: usize,
    xl: [f64; MAX_K],
    vl: [f64; MAX_K],
    c: [f64; MAX_ROWS],
    jac: [f64; MAX_ROWS * MAX_K],
    dofs: [usize; MAX_K],
    /// the condition's own damping rows `D` (`nd x k`), when `nd > 0`
    drows: [f64; MAX_ROWS * MAX_K],
    /// number of own damping rows; 0 when damped along `jac`
    nd: usize,
    /// the damped rates `D v` (`jac v` when `nd == 0`); zero without damping
    rate: [f64; MAX_ROWS],
    /// row forces `ks c + kd jac v` (only `ks c` with own damping rows)
    s: [f64; MAX_ROWS],
    /// `kd D v` for own damping rows
    sd: [f64; MAX_ROWS],
}

impl Local {
    fn new() -> Self {
        Local {
            k: 0,
            rows: 0,
            xl: [0.0; MAX_K],
            vl: [0.0; MAX_K],
            c: [0.0; MAX_ROWS],
            jac: [0.0; MAX_ROWS * MAX_K],
            dofs: [0; MAX_K],
            drows: [0.0; MAX_ROWS * MAX_K],
            nd: 0,
            rate: [0.0; MAX_ROWS],
            s: [0.0; MAX_ROWS],
            sd: [0.0; MAX_ROWS],
        }
    }

    /// The damping rows: the condition's own, or `jac`; and their number.
    fn damping(&self) -> (&[f64], usize) {
        if self.nd > 0 {
            (&self.drows[..self.nd * self.k], self.nd)
        } else {
            (&self.jac[..self.rows * self.k], self.rows)
        }
    }

    /// Loads element `e` at `(x, v)`; `v` is read only when `kd != 0`.
    fn load<C: Condition>(&mut self, sc: &SoftCondition<C>, e: &Element<C>, x: &[f64], v: &[f64]) {
        let k = sc.coords.gather_x(e.cond.particles(), x, &mut self.xl);
        sc.dofs(&e.cond, &mut self.dofs);
        let rows = e.cond.rows();
        (self.k, self.rows) = (k, rows);
        e.cond
            .eval(&self.xl[..k], &mut self.c[..rows], &mut self.jac[..rows * k]);
        let damped = e.kd != 0.0;
        // an undamped element needs no damping rows (they would only be multiplied by kd = 0)
        self.nd = if damped {
            e.cond.damping_rows(&self.xl[..k], &mut self.drows).unwrap_or(0)
        } else {
            0
        };
        if damped {
            sc.coords.gather_v(e.cond.particles(), v, &mut self.vl);
        }
        let (dr, m) = self.damping();
        let mut rate = [0.0; MAX_ROWS];
        for r in 0..m {
            if damped {
                for i in 0..k {
                    rate[r] += dr[r * k + i] * self.vl[i];
                }
            }
        }
        self.rate = rate;
        let along = self.nd == 0;
        for r in 0..rows {
            let cdot = if along { self.rate[r] } else { 0.0 };
            self.s[r] = e.ks * self.c[r] + e.kd * cdot;
        }
        for r in 0..self.nd {
            self.sd[r] = e.kd * self.rate[r];
        }
    }

    /// `out[i * stride + j] = -kd sum_r D_ri D_rj` for `i, j < n`: the damping Jacobian `dfdv`.
    fn dfdv(&self, kd: f64, n: usize, stride: usize, out: &mut [f64]) {
        let (dr, m) = self.damping();
        let k = self.k;
        for i in 0..n {
            for j in 0..n {
                let mut g = 0.0;
                for r in 0..m {
                    g += dr[r * k + i] * dr[r * k + j];
                }
                out[i * stride + j] = -kd * g;
            }
        }
    }
}

impl<C: Condition> Force for SoftCondition<C> {
    fn name(&self) -> &str {
        &self.name
    }
    /// Variational with `Psi = sum kd/2 |D v|^2` (see [`Force::dissipation`] below); symmetric in
    /// both modes (`jac^T jac`, symmetric Hessians, `D^T D`); velocity-dependent when damped.
    fn declared(&self) -> ForceDecl {
        ForceDecl {
            elements: self.elements.len(),
            variational: true,
            velocity_dependent: self.damped,
            symmetric_exact: true,
            symmetric_projected: true,
        }
    }
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        Some(self)
    }
    fn add_force(&self, _t: f64, x: &[f64], v: &[f64], f: &mut [f64]) {
        self.add_force_masked(x, v, None, f);
    }
    fn compliant(&self) -> Option<&dyn CompliantRows> {
        Some(self)
    }

    /// `ks/2 |C|^2` summed; an element with `ks = inf` (the rigid limit, only stepped compliant)
    /// counts 0.
    fn potential(&self, x: &[f64]) -> Option<f64> {
        let mut xl = [0.0; MAX_K];
        let mut c = [0.0; MAX_ROWS];
        let mut jac = [0.0; MAX_ROWS * MAX_K];
        let mut e_total = 0.0;
        for e in &self.elements {
            if e.ks.is_infinite() {
                continue;
            }
            let k = self.coords.gather_x(e.cond.particles(), x, &mut xl);
            let rows = e.cond.rows();
            e.cond.eval(&xl[..k], &mut c[..rows], &mut jac[..rows * k]);
            e_total += 0.5 * e.ks * c[..rows].iter().map(|ci| ci * ci).sum::<f64>();
        }
        Some(e_total)
    }

    /// `Psi = sum kd/2 |D v|^2` with the damping rows `D` (`jac` unless the condition has its
    /// own; the position derivative of the damping is not part of it, as the non-symmetric part
    /// of it is left out of `dfdx`).
    fn dissipation(&self, _t: f64, x: &[f64], v: &[f64]) -> Option<f64> {
        let mut l = Local::new();
        let mut psi = 0.0;
        for e in &self.elements {
            if e.kd == 0.0 {
                continue;
            }
            l.load(self, e, x, v);
            let m = l.damping().1;
            for r in 0..m {
                psi += 0.5 * e.kd * l.rate[r] * l.rate[r];
            }
        }
        Some(psi)
    }
}

impl<C: Condition> SoftCondition<C> {
    /// `f += ` the force of the elements whose `skip` is false (all of them without `skip`).
    fn add_force_masked(&self, x: &[f64], v: &[f64], skip: Option<&[bool]>, f: &mut [f64]) {
        let mut l = Local::new();
        for (i, e) in self.elements.iter().enumerate() {
            if skip.is_some_and(|s| s[i]) || self.add_pair_force(e, x, v, &mut l, f) {
                continue;
            }
            self.add_general_force(e, x, v, &mut l, f);
        }
    }

    /// `f += ` element `e`'s force `f_l = -jac^T s - D^T sd` from its rows.
    fn add_general_force(&self, e: &Element<C>, x: &[f64], v: &[f64], l: &mut Local, f: &mut [f64]) {
        l.load(self, e, x, v);
        let (k, rows, nd) = (l.k, l.rows, l.nd);
        for i in 0..k {
            let mut fi = 0.0;
            for r in 0..rows {
                fi -= l.jac[r * k + i] * l.s[r];
            }
            for r in 0..nd {
                fi -= l.drows[r * k + i] * l.sd[r];
            }
            f[l.dofs[i]] += fi;
        }
    }
}

impl<C: Condition> SoftCondition<C> {
    /// `f += ` element `e`'s force through [`Condition::pair_force`], when the condition gives it in
    /// closed form (`f_a` on its first particle, `-f_a` on its second); returns whether it did.
    #[inline]
    fn add_pair_force(&self, e: &Element<C>, x: &[f64], v: &[f64], l: &mut Local, f: &mut [f64]) -> bool {
        let (d, parts) = (self.coords.dim(), e.cond.particles());
        if parts.len() > 2 {
            return false;
        }
        let k = self.coords.gather_x(parts, x, &mut l.xl);
        if e.kd != 0.0 {
            self.coords.gather_v(parts, v, &mut l.vl);
        }
        let mut fa = [0.0; 3];
        if !e.cond.pair_force(&l.xl[..k], &l.vl[..k], e.ks, e.kd, &mut fa) {
            return false;
        }
        for (p, sign) in parts.iter().zip([1.0, -1.0]) {
            for (a, fa_a) in fa[..d].iter().enumerate() {
                f[self.coords.v_dof(*p, a)] += sign * fa_a;
            }
        }
        true
    }
}

impl<C: Condition> CompliantRows for SoftCondition<C> {
    fn count(&self) -> usize {
        self.elements.len()
    }
    fn element(&self, e: usize) -> (&dyn Condition, f64, f64, bool) {
        let el = &self.elements[e];
        let xl = [0.0; MAX_K];
        let mut drows = [0.0; MAX_ROWS * MAX_K];
        let k = el.cond.particles().len() * self.coords.dim();
        // whether the condition has damping rows of its own (whether it has them does not depend
        // on the point for the conditions here; a zero stencil is enough to ask)
        let own = el.kd != 0.0 && el.cond.damping_rows(&xl[..k], &mut drows).is_some();
        (&el.cond, el.ks, el.kd, own)
    }
    fn add_force_except(&self, x: &[f64], v: &[f64], skip: &[bool], f: &mut [f64]) {
        self.add_force_masked(x, v, Some(skip), f);
    }
}

impl<C: Condition> ForceJacobian for SoftCondition<C> {
    fn pattern(&self, block: &mut dyn FnMut(&[usize])) {
        let mut dofs = [0; MAX_K];
        for e in &self.elements {
            let k = self.dofs(&e.cond, &mut dofs);
            block(&dofs[..k]);
        }
    }

    fn add_blocks(&self, _t: f64, x: &[f64], v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink) {
        let mut l = Local::new();
        for e in &self.elements {
            l.load(self, e, x, v);
            if !self.closed_form_block(e, &l, mode, sink) {
                self.general_block(e, &l, mode, sink);
            }
        }
    }
}

impl<C: Condition> SoftCondition<C> {
    /// The pair form (two particles: `dfdx = -[[K, -K], [-K, K]]`, `dfdv = -kd [[G, -G], [-G, G]]`
    /// with `G = Da^T Da`) or the one-particle block `K` alone, when the condition gives `K` in
    /// closed form; returns whether it did.
    fn closed_form_block(
        &self,
        e: &Element<C>,
        l: &Local,
        mode: Stiffness,
        sink: &mut dyn JacobianSink,
    ) -> bool {
        let (d, k, rows) = (self.coords.dim(), l.k, l.rows);
        let mut bx = [0.0; 9];
        if !((k == 2 * d || k == d)
            && e.cond
                .pair_stiffness(&l.xl[..k], &l.s[..rows], &l.sd[..l.nd], e.ks, mode, &mut bx))
        {
            return false;
        }
        bx.iter_mut().for_each(|b| *b = -*b);
        let mut bv = [0.0; 9];
        if e.kd != 0.0 {
            l.dfdv(e.kd, d, 3, &mut bv);
        }
        let dfdv = (e.kd != 0.0).then_some(&bv);
        if k == 2 * d {
            sink.add_pair_block(&l.dofs[..k], &bx, dfdv);
        } else {
            // one particle: the d x d blocks, compacted from stride 3 to stride d
            let (mut kx, mut kv) = ([0.0; 9], [0.0; 9]);
            for i in 0..d {
                for j in 0..d {
                    kx[i * d + j] = bx[i * 3 + j];
                    kv[i * d + j] = bv[i * 3 + j];
                }
            }
            sink.add_block(&l.dofs[..d], Some(&kx[..d * d]), dfdv.map(|_| &kv[..d * d]));
        }
        true
    }

    /// The general `k x k` block: the closed-form projection or the exact stiffness (projected
    /// numerically in projected mode), and the damping Jacobian.
    fn general_block(&self, e: &Element<C>, l: &Local, mode: Stiffness, sink: &mut dyn JacobianSink) {
        let (k, rows) = (l.k, l.rows);
        let kk = k * k;
        let mut kx = [0.0; MAX_K * MAX_K];
        let mut kv = [0.0; MAX_K * MAX_K];
        let (xl, s, jac) = (&l.xl[..k], &l.s[..rows], &l.jac[..rows * k]);
        let closed = mode.is_projected() && e.cond.projected_stiffness(xl, s, jac, e.ks, &mut kx[..kk]);
        if !closed {
            exact_stiffness(&e.cond, xl, s, jac, e.ks, k, &mut kx[..kk]);
            if mode.is_projected() {
                super::project_psd(&mut kx[..kk], k);
            }
        }
        kx[..kk].iter_mut().for_each(|a| *a = -*a);
        let dfdv = if e.kd != 0.0 {
            l.dfdv(e.kd, k, k, &mut kv[..kk]);
            Some(&kv[..kk])
        } else {
            None
        };
        sink.add_block(&l.dofs[..k], Some(&kx[..kk]), dfdv);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::spring::{Damping, Spring};

    /// The closed-form spring force ([`Condition::pair_force`]) equals the general path's
    /// `-jac^T s - D^T sd`, for every damping mode, rest length (zero included), anchored or not,
    /// in 2D and 3D, and at coincident points.
    #[test]
    fn pair_force_equals_the_general_path() {
        let mut seed = 12345u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let mut checked = 0;
        for dim in [2, 3] {
            for case in 0..64 {
                let rest = [0.0, 0.3, 1.0, 2.5][case % 4];
                let damping = [Damping::Along, Damping::Isotropic][(case / 4) % 2];
                let anchored = (case / 8) % 2 == 1;
                let coincide = (case / 16) % 4 == 0;
                let x: Vec<f64> = (0..2 * dim).map(|_| rnd()).collect();
                let mut x = x;
                if coincide {
                    let (a, b) = x.split_at_mut(dim);
                    b.copy_from_slice(a);
                }
                let v: Vec<f64> = (0..2 * dim).map(|_| rnd()).collect();
                let spring = if anchored {
                    Spring::anchored(dim, 0, &x[dim..], rest)
                } else {
                    Spring::between(dim, 0, 1, rest)
                }
                .with_damping(damping);
                let (ks, kd) = (10.0 + 90.0 * rnd().abs(), 2.0 * rnd().abs());
                let term = SoftCondition::new("s", dim, vec![Element { cond: spring, ks, kd }]);
                let mut l = Local::new();
                let (mut fast, mut general) = (vec![0.0; 2 * dim], vec![0.0; 2 * dim]);
                assert!(term.add_pair_force(&term.elements[0], &x, &v, &mut l, &mut fast));
                term.add_general_force(&term.elements[0], &x, &v, &mut l, &mut general);
                for (a, b) in fast.iter().zip(&general) {
                    assert!(
                        (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
                        "{fast:?} vs {general:?}"
                    );
                }
                checked += 1;
            }
        }
        assert_eq!(checked, 128);
    }
}
