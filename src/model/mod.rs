//! Models: everything that adds to the force `f` and, for implicit steps, to the force Jacobians
//! `dfdx` and `dfdv`.
//!
//! Two small interfaces:
//! - [`Force`]: a term of the force, with its potential energy where it has one, and its Jacobian
//!   blocks on small stencils of velocity coordinates (declared once, refilled each step).
//! - [`Condition`]: a vector function `C(x)` on a stencil of particles with its Jacobian `jac = dC/dx`
//!   and second derivatives. [`SoftCondition`] turns a list of conditions into a [`Force`] with the
//!   energy `E = ks/2 |C|^2`.
//!
//! Glossary (used in every file): `x` positions, `v` velocities, `f` forces, `m`/`inv_m` masses,
//! `h` time step, `c` condition values, `jac` its Jacobian (rows of `C` by stencil coordinates,
//! row-major), `ks`/`kd` stiffness and damping, `dfdx`/`dfdv` force Jacobians, `lambda` multipliers.
//!
//! Invariant: particle `p` owns `x[p*dim .. p*dim+dim]` and `v[p*dim .. p*dim+dim]` (particles come
//! first in the [`crate::state::Layout`]; other bodies, when they exist, follow them).

pub mod bend;
pub mod cloth;
pub mod drag;
pub mod field;
pub mod gravity;
pub mod soft;
pub mod spring;
pub mod tetra;
pub mod triangle;

pub use soft::{Condition, SoftCondition};

/// The largest stencil a local block may have (4 particles in 3D).
pub const MAX_K: usize = 12;
/// The largest number of rows of a condition.
pub const MAX_ROWS: usize = 4;

/// Which force Jacobian implicit integrators use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Stiffness {
    /// each element's stiffness block projected to positive semi-definite (the default)
    #[default]
    Projected,
    /// each element's exact stiffness, possibly indefinite
    Exact,
}

impl Stiffness {
    /// Every mode, in the order the command line lists them.
    pub const ALL: [Stiffness; 2] = [Stiffness::Projected, Stiffness::Exact];
    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Stiffness::Projected => "projected",
            Stiffness::Exact => "exact",
        }
    }
}

/// Receives local Jacobian blocks in the order in which [`Force::jacobian_pattern`] declared them.
///
/// A block covers `dofs` (velocity coordinates, `k = dofs.len()`); `dfdx` and `dfdv` are `k x k`,
/// row-major: entry `i*k + j` is `d f[dofs[i]] / d q[dofs[j]]`. `None` means zero.
pub trait JacobianSink {
    /// Adds one block.
    fn add_block(&mut self, dofs: &[usize], dfdx: Option<&[f64]>, dfdv: Option<&[f64]>);

    /// Adds one two-particle block of the pair form `[[B, -B], [-B, B]]` (springs): `dofs` are the
    /// `2 d` coordinates of the two particles, `bx` and `bv` the `d x d` blocks `B` of `dfdx` and
    /// `dfdv` (row-major with stride 3). The same as [`Self::add_block`] with the expanded blocks
    /// (this default); a sink may use the form to do a quarter of the work.
    fn add_pair_block(&mut self, dofs: &[usize], bx: &[f64; 9], bv: Option<&[f64; 9]>) {
        let k = dofs.len();
        let d = k / 2;
        let mut x = [0.0; MAX_K * MAX_K];
        let mut v = [0.0; MAX_K * MAX_K];
        for i in 0..d {
            for j in 0..d {
                for (sign, r, c) in [
                    (1.0, i, j),
                    (-1.0, i, d + j),
                    (-1.0, d + i, j),
                    (1.0, d + i, d + j),
                ] {
                    x[r * k + c] = sign * bx[i * 3 + j];
                    if let Some(bv) = bv {
                        v[r * k + c] = sign * bv[i * 3 + j];
                    }
                }
            }
        }
        self.add_block(dofs, Some(&x[..k * k]), bv.map(|_| &v[..k * k]));
    }
}

/// A term of the force.
pub trait Force: Send + Sync {
    /// Name of the term (a column of energy.csv).
    fn name(&self) -> &str;
    /// Number of elements (springs, particles, ...), for `stiffbench check`.
    fn len(&self) -> usize;
    /// True when the term has no elements.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// `f += f_term(t, x, v)`.
    fn add_force(&self, t: f64, x: &[f64], v: &[f64], f: &mut [f64]);
    /// Potential energy (J), or `None` for a non-conservative term.
    fn potential(&self, _x: &[f64]) -> Option<f64> {
        None
    }
    /// Rayleigh dissipation function `Psi(t, x, v)` (W) of a velocity-dependent term whose force is
    /// `f = -dPsi/dv`, or `None` when the term has none (or does not depend on velocity).
    /// Implicit steps use it with the potentials to judge Newton steps by the incremental potential.
    fn dissipation(&self, _t: f64, _x: &[f64], _v: &[f64]) -> Option<f64> {
        None
    }
    /// Whether the force is `-dU/dx - dPsi/dv` with the term's [`Force::potential`] `U` (zero when
    /// it has none) and [`Force::dissipation`] `Psi` (zero when it has none): a property of the
    /// term, known without evaluating it. The default is the safe `false`.
    fn variational(&self) -> bool {
        false
    }
    /// A scale of the energy this term can put into the system (J), used by divergence detection
    /// when the initial energy is zero (for example `1/2 m |w|^2` for a wind).
    fn energy_scale(&self, _x: &[f64]) -> f64 {
        0.0
    }
    /// Declares the stencils of the Jacobian blocks, once per scene, in the order in which
    /// [`Force::add_jacobians`] fills them.
    fn jacobian_pattern(&self, _block: &mut dyn FnMut(&[usize])) {}
    /// Adds the Jacobian blocks at `(t, x, v)`.
    fn add_jacobians(&self, _t: f64, _x: &[f64], _v: &[f64], _mode: Stiffness, _sink: &mut dyn JacobianSink) {
    }
    /// Whether the force depends on the velocities (damping, drag, wind).
    fn velocity_dependent(&self) -> bool {
        false
    }
    /// Whether the blocks this term produces in `mode` are symmetric.
    fn symmetric(&self, _mode: Stiffness) -> bool {
        true
    }
}

/// Projects a symmetric `k x k` row-major matrix to positive semi-definite in place (eigenvalues
/// clamped at zero), by cyclic Jacobi rotations on the stack: no allocation.
pub fn project_psd(a: &mut [f64], k: usize) {
    debug_assert!(k <= MAX_K && a.len() >= k * k);
    let mut m = [0.0; MAX_K * MAX_K];
    let mut q = [0.0; MAX_K * MAX_K];
    for i in 0..k {
        for j in 0..k {
            m[i * k + j] = 0.5 * (a[i * k + j] + a[j * k + i]);
            q[i * k + j] = if i == j { 1.0 } else { 0.0 };
        }
    }
    let scale: f64 = m[..k * k].iter().map(|e| e * e).sum::<f64>().sqrt();
    if scale == 0.0 {
        // the symmetric part is zero (e.g. an antisymmetric input): its projection is zero
        a[..k * k].iter_mut().for_each(|e| *e = 0.0);
        return;
    }
    if !scale.is_finite() {
        return;
    }
    for _sweep in 0..30 {
        let mut off = 0.0;
        for i in 0..k {
            for j in i + 1..k {
                off += m[i * k + j] * m[i * k + j];
            }
        }
        if off.sqrt() <= 1e-15 * scale {
            break;
        }
        for p in 0..k {
            for r in p + 1..k {
                let apr = m[p * k + r];
                if apr.abs() <= 1e-300 {
                    continue;
                }
                let theta = (m[r * k + r] - m[p * k + p]) / (2.0 * apr);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for i in 0..k {
                    let mip = m[i * k + p];
                    let mir = m[i * k + r];
                    m[i * k + p] = c * mip - s * mir;
                    m[i * k + r] = s * mip + c * mir;
                }
                for i in 0..k {
                    let mpi = m[p * k + i];
                    let mri = m[r * k + i];
                    m[p * k + i] = c * mpi - s * mri;
                    m[r * k + i] = s * mpi + c * mri;
                }
                for i in 0..k {
                    let qip = q[i * k + p];
                    let qir = q[i * k + r];
                    q[i * k + p] = c * qip - s * qir;
                    q[i * k + r] = s * qip + c * qir;
                }
            }
        }
    }
    // a = Q diag(max(lambda, 0)) Q^T
    for i in 0..k {
        for j in 0..k {
            let mut s = 0.0;
            for e in 0..k {
                let lam = m[e * k + e];
                if lam > 0.0 {
                    s += q[i * k + e] * lam * q[j * k + e];
                }
            }
            a[i * k + j] = s;
        }
    }
}

/// The velocity coordinates of particle `p` in `dim` dimensions.
#[inline]
pub fn dofs_of(p: usize, dim: usize) -> core::ops::Range<usize> {
    p * dim..p * dim + dim
}

/// A model a scene can name, for `stiffbench list`.
#[derive(Clone, Copy, Debug)]
pub struct ModelInfo {
    /// the name of its force term (as `stiffbench check` prints it); "particle" for the point mass
    pub term: &'static str,
    /// where a scene names it
    pub table: &'static str,
    /// what it is
    pub what: &'static str,
}

const fn model(term: &'static str, table: &'static str, what: &'static str) -> ModelInfo {
    ModelInfo { term, table, what }
}

/// Every model a scene can name, for `stiffbench list`: one entry per force term a scene can build
/// (`tests/list_check.rs` checks that every term of a scene using every table is listed).
pub const MODELS: [ModelInfo; 16] = [
    model("particle", "[[particle]]", "point mass; fixed particles never move and leave the linear systems, prescribed ones move at their velocity"),
    model("gravity", "gravity = [..]", "uniform gravity m g, any direction; E = -m g.x"),
    model("spring", "[[spring]]", "damped spring between particles or to an anchor; C = |x_a - x_b| - L (or C = x_a - x_b when L = 0); damping along the spring (default) or isotropic (damping = ...)"),
    model("drag", "[[drag]]", "viscous drag f = -kd v"),
    model("wind", "[[field]] kind = \"wind\"", "uniform, optionally gusting wind: f = kd (w(t) - v)"),
    model("vortex", "[[field]] kind = \"vortex\"", "swirl around an axis: f = kd (w(x) - v), w = s (a x r) / (|r_perp|^2 + core^2)"),
    model("attractor", "[[field]] kind = \"attractor\"", "point attractor/repeller: E = -m s / sqrt(|r|^2 + eps^2)"),
    model("structural", "generators' `structural`", "springs along the edges of a chain, cloth, lattice or mesh"),
    model("shear", "cloth `shear`, lattice `braces`", "springs across the cell diagonals (cloth) and face/body diagonals (lattice)"),
    model("bend", "generators' `bend`", "springs between second neighbours or across a shared edge"),
    model("area", "[[area]]", "triangle area: C = (b - a) x (c - a) - A in 2D (twice the signed area), C = |n|/2 - A in 3D"),
    model("volume", "[[volume]], lattice `volume_energy`", "tetrahedron volume: C = (b - a).((c - a) x (d - a))/6 - V0 (signed)"),
    model("stretch", "cloth `stretch_energy`", "Baraff-Witkin stretch: C = a (|w_u| - b_u, |w_v| - b_v)"),
    model("cloth-shear", "cloth `shear_energy`", "Baraff-Witkin shear: C = a w_u.w_v"),
    model("cloth-bend", "cloth `bend_energy`", "dihedral bending across an inner edge: C = theta - theta0"),
    model("constraint-penalty", "[constraints] method = \"penalty\"", "the hard constraints as a stiff energy penalty_ks/2 |C|^2"),
];
