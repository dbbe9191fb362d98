//! The assembled mechanical system: layout, mass and the force terms a scene names.

use crate::constraint::ConstraintSet;
use crate::contact::ContactSet;
use crate::model::{Force, Formulation, JacobianSink, Stiffness, COMPLIANT_THRESHOLD};
use crate::model::{MAX_K, MAX_ROWS};
use crate::state::Layout;
pub use crate::state::Mass;

/// A mechanical system: what the integrators see.
pub struct System {
    /// where each body's coordinates are
    pub layout: Layout,
    /// the mass matrix
    pub mass: Mass,
    /// the force terms, only those the scene names
    pub forces: Vec<Box<dyn Force>>,
    /// hard holonomic constraints `C(x) = 0` (empty by default)
    pub constraints: ConstraintSet,
    /// inequality constraints `C(x) >= 0`: obstacles and distance limits (empty by default)
    pub contacts: ContactSet,
    /// how the implicit Newton steps treat each soft term (parallel to `forces`; a term without
    /// a plan, or a system without plans, is primal): see [`System::plan_formulation`]
    pub plans: Vec<Option<TermPlan>>,
    /// the soft terms' default formulation, as the scene set it (`[integrator] formulation`)
    pub formulation: Formulation,
    /// the emitters and the active flags of their slots (`crate::particles`); `None`: every
    /// particle is always active
    pub population: Option<std::sync::Arc<crate::particles::Population>>,
}

/// The formulation asked of a soft term's elements, and what `auto` needs to decide.
#[derive(Clone, Debug, PartialEq)]
pub struct TermPlan {
    /// the formulation of each element, as asked
    pub requests: Vec<Formulation>,
    /// `max ks w` over the term's `auto` elements (1/s^2; `w = J W J^T` at the initial positions)
    pub auto_stiffness: f64,
    /// the first element with `ks = inf`, if any
    pub rigid: Option<usize>,
    /// the first element that damps other rates than its rows' (it stays primal), if any
    pub own_damping: Option<usize>,
}

/// Energies of one state.
#[derive(Clone, Debug, Default)]
pub struct Energies {
    /// kinetic energy (J)
    pub kinetic: f64,
    /// potential energy of each conservative term (J), in the order of `System::potential_terms`
    pub terms: Vec<f64>,
}

impl Energies {
    /// Total potential energy (J).
    pub fn potential(&self) -> f64 {
        self.terms.iter().sum()
    }
    /// Kinetic plus potential (J).
    pub fn total(&self) -> f64 {
        self.kinetic + self.potential()
    }
}

impl System {
    /// A system of `forces` on the bodies of `layout` with mass `mass`.
    pub fn new(layout: Layout, mass: Mass, forces: Vec<Box<dyn Force>>) -> Self {
        let dim = layout.dim;
        System {
            layout,
            mass,
            forces,
            constraints: ConstraintSet::empty(dim),
            contacts: ContactSet::empty(dim),
            plans: Vec::new(),
            formulation: Formulation::Auto,
            population: None,
        }
    }

    /// The epoch of the coupled set: the wrapping sum of every term's [`Force::pattern_epoch`].
    /// It changes when some term's Jacobian stencils change (never with births and deaths alone:
    /// an emitter's slots are in the pattern from the start); the implicit integrators compare it
    /// with the epoch of their pattern before each step and rebuild on a change.
    pub fn pattern_epoch(&self) -> u64 {
        self.forces
            .iter()
            .fold(0u64, |a, f| a.wrapping_add(f.pattern_epoch()))
    }

    /// Every term's [`Force::between_steps`] at the state `(t, x)` a step starts from: pair lists
    /// are rebuilt here (and their pattern epochs changed), never inside a Newton solve.
    pub fn between_steps(&self, t: f64, x: &[f64]) {
        for f in &self.forces {
            f.between_steps(t, x);
        }
    }

    /// The active flags (`None`: every particle active).
    #[inline]
    pub fn activity(&self) -> Option<&crate::particles::Activity> {
        self.population.as_deref().map(|p| p.activity.as_ref())
    }

    /// Zeroes `f` (`v`-shaped) on the coordinates of inactive particles.
    fn mask_inactive(&self, f: &mut [f64]) {
        let Some(act) = self.activity() else {
            return;
        };
        let flags = act.read();
        let pc = crate::state::ParticleCoords::new(self.layout.dim);
        for (p, _) in flags.iter().enumerate().filter(|(_, on)| !**on) {
            f[pc.v(p)].iter_mut().for_each(|fi| *fi = 0.0);
        }
    }

    /// Records the formulation `requests` of the elements of term `term` (one per element; a
    /// term that cannot be stepped compliant is left alone), with the weights `w = J W J^T` of
    /// its rows at the positions `x` for `auto`.
    pub fn plan_formulation(&mut self, term: usize, requests: Vec<Formulation>, x: &[f64]) {
        let Some(rows) = self.forces[term].compliant() else {
            return;
        };
        let pc = crate::state::ParticleCoords::new(self.layout.dim);
        let mut plan = TermPlan {
            requests,
            auto_stiffness: 0.0,
            rigid: None,
            own_damping: None,
        };
        let (mut xl, mut c, mut jac) = ([0.0; MAX_K], [0.0; MAX_ROWS], [0.0; MAX_ROWS * MAX_K]);
        let mut dofs = [0usize; MAX_K];
        for e in 0..rows.count() {
            let (cond, ks, _, own) = rows.element(e);
            if own && plan.own_damping.is_none() {
                plan.own_damping = Some(e);
            }
            if ks.is_infinite() && plan.rigid.is_none() {
                plan.rigid = Some(e);
            }
            if plan.requests[e] != Formulation::Auto || own {
                continue;
            }
            let k = pc.gather_x(cond.particles(), x, &mut xl);
            pc.stencil_dofs(cond.particles(), &mut dofs);
            let m = cond.rows();
            cond.eval(&xl[..k], &mut c[..m], &mut jac[..m * k]);
            for r in 0..m {
                let w: f64 = (0..k)
                    .map(|i| jac[r * k + i].powi(2) * self.mass.inv_m[dofs[i]])
                    .sum();
                plan.auto_stiffness = plan.auto_stiffness.max(ks * w);
            }
        }
        if self.plans.len() < self.forces.len() {
            self.plans.resize(self.forces.len(), None);
        }
        self.plans[term] = Some(plan);
    }

    /// Which elements of each term an implicit Newton step with step `h` (None: unknown, `auto`
    /// is then primal unless `ks = inf`) takes as compliant rows: one list per term (empty for a
    /// term stepped primal). `auto` picks compliant for the whole term's `auto` elements when
    /// `h^2 max(ks w) >= COMPLIANT_THRESHOLD`; an element damped along other rates than its rows
    /// stays primal.
    pub fn compliant_mask(&self, h: Option<f64>) -> Vec<Vec<bool>> {
        let mut out = vec![Vec::new(); self.forces.len()];
        for (t, plan) in self.plans.iter().enumerate() {
            let (Some(plan), Some(rows)) = (plan, self.forces[t].compliant()) else {
                continue;
            };
            let auto = match h {
                Some(h) => h * h * plan.auto_stiffness >= COMPLIANT_THRESHOLD,
                None => plan.auto_stiffness.is_infinite(),
            };
            let mask: Vec<bool> = (0..rows.count())
                .map(|e| {
                    let (_, ks, kd, own) = rows.element(e);
                    !own && (ks > 0.0 || kd > 0.0)
                        && match plan.requests[e] {
                            Formulation::Compliant => true,
                            Formulation::Primal => false,
                            Formulation::Auto => auto,
                        }
                })
                .collect();
            if mask.iter().any(|&m| m) {
                out[t] = mask;
            }
        }
        out
    }

    /// The formulation each planned soft term is stepped with at step `h` by an integrator with
    /// (`newton`) or without a Newton solve of its own: `(term, "primal" | "compliant" | "mixed")`.
    pub fn formulation_used(&self, h: f64, newton: bool) -> Vec<(String, &'static str)> {
        let mask = self.compliant_mask(Some(h));
        let mut out = Vec::new();
        for (t, plan) in self.plans.iter().enumerate() {
            if plan.is_none() {
                continue;
            }
            let m = &mask[t];
            let used = if !newton || m.iter().all(|&c| !c) {
                "primal"
            } else if m.iter().all(|&c| c) {
                "compliant"
            } else {
                "mixed"
            };
            out.push((self.forces[t].name().to_string(), used));
        }
        out
    }

    /// `f = ` the force of every term at `(t, x, v)` except the elements `skip` marks (one list
    /// per term, empty: none skipped; see [`System::compliant_mask`]); zero on fixed coordinates.
    pub fn force_except(&self, t: f64, x: &[f64], v: &[f64], skip: &[Vec<bool>], f: &mut [f64]) {
        f.iter_mut().for_each(|fi| *fi = 0.0);
        for (i, term) in self.forces.iter().enumerate() {
            match (skip.get(i), term.compliant()) {
                (Some(s), Some(rows)) if !s.is_empty() => rows.add_force_except(x, v, s, f),
                // a term without rows whose every element is taken over (tetrahedral strain in
                // projective dynamics): left out
                (Some(s), None) if !s.is_empty() && s.iter().all(|&b| b) => {}
                _ => term.add_force(t, x, v, f),
            }
        }
        for (fi, im) in f.iter_mut().zip(&self.mass.inv_m) {
            if *im == 0.0 {
                *fi = 0.0;
            }
        }
        self.mask_inactive(f);
    }

    /// The same system with the hard constraints `set`.
    pub fn with_constraints(mut self, set: ConstraintSet) -> Self {
        self.constraints = set;
        self
    }

    /// The same system with the inequality constraints `set`.
    pub fn with_contacts(mut self, set: ContactSet) -> Self {
        self.contacts = set;
        self
    }

    /// Number of velocity coordinates.
    pub fn nv(&self) -> usize {
        self.layout.nv()
    }

    /// `f = sum of all terms at (t, x, v)`; zero on fixed coordinates.
    pub fn force(&self, t: f64, x: &[f64], v: &[f64], f: &mut [f64]) {
        f.iter_mut().for_each(|fi| *fi = 0.0);
        for term in &self.forces {
            term.add_force(t, x, v, f);
        }
        for (fi, im) in f.iter_mut().zip(&self.mass.inv_m) {
            if *im == 0.0 {
                *fi = 0.0;
            }
        }
        self.mask_inactive(f);
    }

    /// `a = M^-1 f(t, x, v)`, using `f` as scratch.
    pub fn acceleration(&self, t: f64, x: &[f64], v: &[f64], f: &mut [f64], a: &mut [f64]) {
        self.force(t, x, v, f);
        self.mass.solve(f, a);
    }

    /// Names of the terms that have a potential energy.
    pub fn potential_terms(&self, x: &[f64]) -> Vec<String> {
        self.forces
            .iter()
            .filter(|t| t.potential(x).is_some())
            .map(|t| t.name().to_string())
            .collect()
    }

    /// Kinetic and potential energies; `out.terms` is reused (no allocation once sized).
    pub fn energies(&self, x: &[f64], v: &[f64], out: &mut Energies) {
        out.kinetic = self.mass.kinetic(v);
        out.terms.clear();
        for t in &self.forces {
            if let Some(e) = t.potential(x) {
                out.terms.push(e);
            }
        }
    }

    /// Linear momentum `sum m v` (3 components; z = 0 in 2D).
    pub fn linear_momentum(&self, v: &[f64]) -> [f64; 3] {
        let d = self.layout.dim;
        let mut p = [0.0; 3];
        for b in 0..self.layout.n_bodies() {
            let o = self.layout.v_offset(b);
            for k in 0..d {
                p[k] += self.mass.m[o + k] * v[o + k];
            }
        }
        p
    }

    /// Angular momentum about the origin `sum m x cross v` (in 2D only the z component), plus
    /// each rigid body's spin `R J Omega` (world axes; 2D: `J omega` about z).
    pub fn angular_momentum(&self, x: &[f64], v: &[f64]) -> [f64; 3] {
        let mut l = self.orbital_momentum(x, v);
        for b in 0..self.layout.n_bodies() {
            let (xo, vo) = (self.layout.x_offset(b), self.layout.v_offset(b));
            let m = &self.mass.m;
            match self.layout.kind(b) {
                crate::state::BodyKind::Particle => {}
                crate::state::BodyKind::Rigid2 => l[2] += m[vo + 2] * v[vo + 2],
                crate::state::BodyKind::Rigid => {
                    let j = [0, 1, 2].map(|k| m[vo + 3 + k] * v[vo + 3 + k]);
                    let w = crate::state::rigid_world_omega(&x[xo + 3..xo + 7], &j);
                    (0..3).for_each(|k| l[k] += w[k]);
                }
            }
        }
        l
    }

    /// Angular momentum about the origin of the bodies' centres alone, `sum m x cross v`.
    pub fn orbital_momentum(&self, x: &[f64], v: &[f64]) -> [f64; 3] {
        let d = self.layout.dim;
        let mut l = [0.0; 3];
        for b in 0..self.layout.n_bodies() {
            let (xo, vo) = (self.layout.x_offset(b), self.layout.v_offset(b));
            let m = self.mass.m[vo];
            let (p, q) = (&x[xo..xo + d], &v[vo..vo + d]);
            if d == 3 {
                l[0] += m * (p[1] * q[2] - p[2] * q[1]);
                l[1] += m * (p[2] * q[0] - p[0] * q[2]);
                l[2] += m * (p[0] * q[1] - p[1] * q[0]);
            } else {
                l[2] += m * (p[0] * q[1] - p[1] * q[0]);
            }
        }
        l
    }

    /// A scale of the energies the system can exchange (J): the initial kinetic energy plus the
    /// magnitude of each potential, plus each term's own scale. Divergence detection compares energy
    /// changes with it, so a scene with zero initial energy is still judged sensibly.
    pub fn energy_scale(&self, x: &[f64], v: &[f64]) -> f64 {
        let mut s = self.mass.kinetic(v);
        // prescribed bodies can drag the whole system along: its kinetic energy at their speed
        // (a body's first `dim` velocity coordinates are its point's: a particle's, a rigid
        // body's centre)
        let dim = self.layout.dim;
        let (mut mass, mut u2) = (0.0, 0.0f64);
        for b in 0..self.layout.n_bodies() {
            let o = self.layout.dofs(b).start;
            mass += self.mass.m[o];
            if self.layout.is_fixed(b) {
                u2 = u2.max(v[o..o + dim].iter().map(|c| c * c).sum());
            }
        }
        s += 0.5 * mass * u2;
        for t in &self.forces {
            if let Some(e) = t.potential(x) {
                s += e.abs();
            }
            s += t.energy_scale(x);
        }
        s
    }

    /// Whether the force derives from potentials and Rayleigh dissipation functions
    /// (`f = -dU/dx - dPsi/dv`), so that implicit steps minimise an incremental potential: every
    /// term declares so ([`crate::model::ForceDecl::variational`]).
    pub fn variational(&self) -> bool {
        self.forces.iter().all(|f| f.declared().variational)
    }

    /// `sum_i U_i(x) + g sum_i Psi_i(t, x, v)`: the force part of the incremental potential of an
    /// implicit step of effective size `g` (terms without a potential or dissipation count zero).
    pub fn potential_and_dissipation(&self, t: f64, x: &[f64], v: &[f64], g: f64) -> f64 {
        let mut e = 0.0;
        for f in &self.forces {
            e += f.potential(x).unwrap_or(0.0) + g * f.dissipation(t, x, v).unwrap_or(0.0);
        }
        e
    }

    /// Whether every Jacobian block is symmetric in `mode` (as every term declares).
    pub fn symmetric(&self, mode: Stiffness) -> bool {
        self.forces.iter().all(|t| t.declared().symmetric(mode))
    }

    /// Adds the Jacobian blocks of every term that has a Jacobian to `sink` (one
    /// [`Force::jacobian`] look-up per term; a term without one contributes zero).
    /// With emitters, the blocks go through [`crate::particles::MaskedSink`]: an inactive
    /// particle's rows and columns are zero.
    pub fn add_jacobians(&self, t: f64, x: &[f64], v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink) {
        if let Some(act) = self.activity() {
            let view = crate::particles::ActiveView::of(Some(act));
            let mut masked = crate::particles::MaskedSink {
                inner: sink,
                view: &view,
                dim: self.layout.dim,
                particle_dofs: act.len() * self.layout.dim,
            };
            for term in &self.forces {
                if let Some(jac) = term.jacobian() {
                    jac.add_blocks(t, x, v, mode, &mut masked);
                }
            }
            return;
        }
        for term in &self.forces {
            if let Some(jac) = term.jacobian() {
                jac.add_blocks(t, x, v, mode, sink);
            }
        }
    }
}

/// The structure of the implicit matrix `M - a dfdv - b dfdx` (linear algebra knows a system
/// only through this): the velocity coordinates, the free ones (nonzero inverse mass), the
/// force terms' Jacobian stencils and blocks.
impl crate::linalg::BlockStructure for System {
    type Mode = Stiffness;
    #[inline]
    fn n_coords(&self) -> usize {
        self.nv()
    }
    #[inline]
    fn is_free(&self, i: usize) -> bool {
        self.mass.inv_m[i] != 0.0
    }
    #[inline]
    fn mass_diag(&self) -> &[f64] {
        &self.mass.m
    }
    fn declare_blocks(&self, block: &mut dyn FnMut(&[usize])) {
        // the models' stencils fit the sinks' default pair block
        const _: () = assert!(crate::model::MAX_K <= crate::linalg::MAX_BLOCK);
        for term in &self.forces {
            term.jacobian_pattern(block);
        }
    }
    #[inline]
    fn blocks_symmetric(&self, mode: Stiffness) -> bool {
        self.symmetric(mode)
    }
    #[inline]
    fn add_blocks(&self, t: f64, x: &[f64], v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink) {
        self.add_jacobians(t, x, v, mode, sink);
    }
}

/// A dense Jacobian sink, for tests and small systems: accumulates `dfdx` and `dfdv` (n x n,
/// row-major).
pub struct DenseJacobians {
    /// size
    pub n: usize,
    /// d f / d x
    pub dfdx: Vec<f64>,
    /// d f / d v
    pub dfdv: Vec<f64>,
}

impl DenseJacobians {
    /// Zero matrices of size `n`.
    pub fn new(n: usize) -> Self {
        DenseJacobians {
            n,
            dfdx: vec![0.0; n * n],
            dfdv: vec![0.0; n * n],
        }
    }
}

impl JacobianSink for DenseJacobians {
    fn add_block(&mut self, dofs: &[usize], dfdx: Option<&[f64]>, dfdv: Option<&[f64]>) {
        let k = dofs.len();
        for (i, &gi) in dofs.iter().enumerate() {
            for (j, &gj) in dofs.iter().enumerate() {
                if let Some(a) = dfdx {
                    self.dfdx[gi * self.n + gj] += a[i * k + j];
                }
                if let Some(a) = dfdv {
                    self.dfdv[gi * self.n + gj] += a[i * k + j];
                }
            }
        }
    }
}
