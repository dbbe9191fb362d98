//! The assembled mechanical system: layout, mass and the force terms a scene names.

use crate::constraint::ConstraintSet;
use crate::contact::ContactSet;
use crate::model::{Force, JacobianSink, Stiffness};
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
        }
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

    /// Angular momentum about the origin `sum m x cross v` (in 2D only the z component).
    pub fn angular_momentum(&self, x: &[f64], v: &[f64]) -> [f64; 3] {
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
    pub fn add_jacobians(&self, t: f64, x: &[f64], v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink) {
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
