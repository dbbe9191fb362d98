//! Models: everything that adds to the force `f` and, for implicit steps, to the force Jacobians
//! `dfdx` and `dfdv`.
//!
//! Three small interfaces:
//! - [`Force`]: a term of the force (`add_force`), with its potential energy and Rayleigh
//!   dissipation where it has them, and one [`ForceDecl`] stating its element count and whether it
//!   is variational, velocity-dependent and symmetric (the flags the integrators read).
//! - [`ForceJacobian`]: the term's Jacobian blocks on small stencils of velocity coordinates
//!   (declared once, refilled each step), a separate capability reached by [`Force::jacobian`]; a
//!   term without one says so (`None`).
//! - [`Condition`]: a vector function `C(x)` on a stencil of particles with its Jacobian
//!   `jac = dC/dx` and second derivatives. [`SoftCondition`] turns a list of conditions into a
//!   [`Force`] with the energy `E = ks/2 |C|^2`; constraints and contacts use them hard.
//!
//! Files (one model a file, its math in the file's doc comment):
//! - `mod.rs`: the interfaces above, [`Stiffness`], [`JacobianSink`], [`project_psd`], [`MODELS`];
//! - `condition.rs`: the [`Condition`] trait and the exact stiffness of a condition;
//! - `soft.rs`: [`SoftCondition`], conditions as damped soft energies;
//! - `spring.rs`: the spring condition (rest length, anchors, damping along or isotropic);
//! - `triangle.rs`: triangle area in 2D and 3D (and small 3-vector helpers);
//! - `tetra.rs`: tetrahedron volume;
//! - `tet_strain.rs`: tetrahedral strain (co-rotated, `|F - R|^2`), also projective dynamics' strain term;
//! - `cloth.rs`: Baraff-Witkin stretch and shear;
//! - `bend.rs`: the dihedral bending angle;
//! - `gravity.rs`, `drag.rs`, `field.rs`: forces on particles (gravity, viscous drag, wind,
//!   vortex, attractor).
//!
//! Glossary (used in every file): `x` positions, `v` velocities, `f` forces, `m`/`inv_m` masses,
//! `h` time step, `c` condition values, `jac` its Jacobian (rows of `C` by stencil coordinates,
//! row-major), `ks`/`kd` stiffness and damping, `dfdx`/`dfdv` force Jacobians, `lambda` multipliers.
//!
//! Coordinates: a model built with `dim` holds a [`crate::state::ParticleCoords`] and finds its
//! particles' coordinates only through it (particles come first in every
//! [`crate::state::Layout`]; other bodies, such as rigid ones, follow them and no model touches
//! their coordinates). Local stencil vectors (`xl`, `jac`, blocks) hold the stencil's particles one
//! after the other.

pub mod bend;
pub mod cloth;
pub mod condition;
pub mod drag;
pub mod field;
pub mod gravity;
pub mod soft;
pub mod spring;
pub mod tet_strain;
pub mod tetra;
pub mod triangle;

pub use condition::Condition;
pub use soft::SoftCondition;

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
    /// [`Stiffness::Projected`], with the springs' transverse term left out (`ks u u^T` alone, see
    /// [`spring`]): the Gauss-Newton Jacobian of Newton's recovery iteration after a watchdog step
    /// (`crate::integrate::newton`). Internal: not a command-line value (not in [`Stiffness::ALL`]).
    GaussNewton,
}

impl Stiffness {
    /// Every mode the command line offers, in the order it lists them ([`Stiffness::GaussNewton`]
    /// is internal to Newton and not among them).
    pub const ALL: [Stiffness; 2] = [Stiffness::Projected, Stiffness::Exact];
    /// The command-line name (`gauss-newton` for the internal mode, only in messages).
    pub fn name(self) -> &'static str {
        match self {
            Stiffness::Projected => "projected",
            Stiffness::Exact => "exact",
            Stiffness::GaussNewton => "gauss-newton",
        }
    }
    /// Whether element blocks are projected to PSD ([`Stiffness::Projected`] and
    /// [`Stiffness::GaussNewton`]).
    #[inline]
    pub fn is_projected(self) -> bool {
        matches!(self, Stiffness::Projected | Stiffness::GaussNewton)
    }
    /// The mode of Newton's recovery iteration from `self`: [`Stiffness::GaussNewton`] from
    /// [`Stiffness::Projected`]; any other mode unchanged (the exact stiffness has no Gauss-Newton
    /// variant here).
    #[inline]
    pub fn gauss_newton(self) -> Stiffness {
        match self {
            Stiffness::Projected => Stiffness::GaussNewton,
            other => other,
        }
    }
}

pub use crate::linalg::JacobianSink;

/// How an implicit Newton step treats a soft term `E = ks/2 |C|^2` (`docs/compliant.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Formulation {
    /// compliant when the dimensionless stiffness `h^2 ks w` reaches [`COMPLIANT_THRESHOLD`]
    /// (`w = J W J^T` the row's inverse-mass weight; the largest over the term's elements)
    #[default]
    Auto,
    /// the force and its stiffness in `A = M - h dfdv - h^2 dfdx`
    Primal,
    /// each element's rows as constraint rows with compliance in the bordered KKT system
    Compliant,
}

impl Formulation {
    /// Every formulation, in the order the command line lists them.
    pub const ALL: [Formulation; 3] = [Formulation::Auto, Formulation::Primal, Formulation::Compliant];
    /// Its name in scene files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Formulation::Auto => "auto",
            Formulation::Primal => "primal",
            Formulation::Compliant => "compliant",
        }
    }
    /// From a name.
    pub fn from_name(s: &str) -> Option<Self> {
        Formulation::ALL.into_iter().find(|f| f.name() == s)
    }
}

/// The threshold of [`Formulation::Auto`] on the dimensionless stiffness `h^2 ks w` of a term: at
/// or above it the term is stepped compliant. Measured by Newton iteration counts on the swinging
/// chain and a draped cloth (docs/compliant.md, "The threshold").
pub const COMPLIANT_THRESHOLD: f64 = 100.0;

/// A soft term's elements as rows `C(x)` with stiffness `ks` and damping `kd` along them: what the
/// compliant formulation ([`Formulation::Compliant`]) needs of a term (`crate::constraint::compliant`).
pub trait CompliantRows: Send + Sync {
    /// Number of elements.
    fn count(&self) -> usize;
    /// Element `e`: its condition, `ks` (may be infinite: the rigid limit) and `kd`; and whether it
    /// damps other rates than its rows' ([`Condition::damping_rows`] with `kd != 0`: such an
    /// element stays primal).
    fn element(&self, e: usize) -> (&dyn Condition, f64, f64, bool);
    /// `f += ` the force of the elements whose `skip` is false (the primal part of the term).
    fn add_force_except(&self, x: &[f64], v: &[f64], skip: &[bool], f: &mut [f64]);
}

/// What a force term declares about itself: known without evaluating it, fixed when the term is
/// built, returned whole by [`Force::declared`] (so there is one place to read and one to test:
/// `tests/force_declarations.rs` checks every field against the term's behaviour).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ForceDecl {
    /// number of elements (springs, particles, ...), as `stiffbench check` prints it
    pub elements: usize,
    /// whether the force is `-dU/dx - dPsi/dv` with the term's [`Force::potential`] `U` (zero when
    /// it has none) and [`Force::dissipation`] `Psi` (zero when it has none), so that implicit
    /// steps may minimise an incremental potential; `false` is the safe answer
    pub variational: bool,
    /// whether the force depends on the velocities (damping, drag, wind); when `false`, `add_force`
    /// does not read `v` and the blocks have no `dfdv`
    pub velocity_dependent: bool,
    /// whether the Jacobian blocks are symmetric with [`Stiffness::Exact`]
    pub symmetric_exact: bool,
    /// whether the Jacobian blocks are symmetric with [`Stiffness::Projected`] (and with
    /// [`Stiffness::GaussNewton`], which only leaves a symmetric term out of springs' blocks)
    pub symmetric_projected: bool,
}

impl ForceDecl {
    /// Whether the Jacobian blocks are symmetric in `mode`.
    #[inline]
    pub fn symmetric(&self, mode: Stiffness) -> bool {
        match mode {
            Stiffness::Exact => self.symmetric_exact,
            Stiffness::Projected | Stiffness::GaussNewton => self.symmetric_projected,
        }
    }
}

/// A term of the force: what every integrator needs. Its Jacobian, which implicit steps need, is
/// the separate capability [`ForceJacobian`] (as diffsol's `NonLinearOp` and
/// `NonLinearOpJacobian`), reached through [`Force::jacobian`].
///
/// `dyn Force` has the derived accessors `len`, `variational`, `velocity_dependent`,
/// `symmetric(mode)` (read off [`Force::declared`]) and `jacobian_pattern`, `add_jacobians`
/// (through [`Force::jacobian`]; nothing when the term has none), so they cannot disagree with the
/// declaration.
pub trait Force: Send + Sync {
    /// Name of the term (a column of energy.csv).
    fn name(&self) -> &str;
    /// The term's declaration (see [`ForceDecl`]); cheap (no pass over the elements), as the
    /// integrators read it every step.
    fn declared(&self) -> ForceDecl;
    /// `f += f_term(t, x, v)`; touches only the coordinates of the term's own particles.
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
    /// A scale of the energy this term can put into the system from outside (J), used by
    /// divergence detection when the initial energy is zero (for example `1/2 m |w|^2` for a wind,
    /// a fall across the scene for gravity). Zero (the default) for a term that only stores or
    /// dissipates energy: its potential's magnitude is counted already
    /// ([`crate::system::System::energy_scale`]). It stays here, beside `potential` and
    /// `dissipation`, because it is the same kind of thing: energy bookkeeping at `x`, which only the
    /// term can know and which is no flag.
    fn energy_scale(&self, _x: &[f64]) -> f64 {
        0.0
    }
    /// The term's Jacobian, or `None` when it has none: stated by every term, not defaulted.
    /// Implicit steps then take the term's `dfdx` and `dfdv` as zero, which is right only for a
    /// force that depends on neither `x` nor `v` (gravity); `tests/force_declarations.rs` checks it.
    fn jacobian(&self) -> Option<&dyn ForceJacobian>;
    /// The term's elements as rows for the compliant formulation, when it can be stepped so (the
    /// soft conditions); `None` (the default): always primal.
    fn compliant(&self) -> Option<&dyn CompliantRows> {
        None
    }
    /// Gives a term that acts on every particle (gravity, drag, fields, pair forces) the active
    /// flags of a scene with emitters (`crate::particles`): it then leaves inactive particles out
    /// of its potential, dissipation and energy scale (the system zeroes their force and Jacobian
    /// rows whatever the term does). Nothing (the default) for terms on fixed stencils, which
    /// never name an emitter's slot.
    fn attach_activity(&mut self, _activity: &std::sync::Arc<crate::particles::Activity>) {}
    /// A number that changes whenever the stencils of [`ForceJacobian::pattern`] change (a pair
    /// list rebuilt, so that other particles are coupled); constant (the default, 0) for a term
    /// whose pattern is fixed when it is built. It may change only between steps; the implicit
    /// integrators then rebuild their matrix pattern and symbolic factorization
    /// ([`crate::system::System::pattern_epoch`], docs/particles.md).
    fn pattern_epoch(&self) -> u64 {
        0
    }
    /// The term as tetrahedral strain elements, when it is one (projective dynamics steps them
    /// as distances to a rotation, `crate::integrate::pbd::projective`); `None` (the default).
    fn tet_strain(&self) -> Option<&tet_strain::TetStrain> {
        None
    }
    /// Called between steps with the time and positions the next step starts from, by the step
    /// pipeline and by the integrators before they read [`Force::pattern_epoch`] (at each attempt
    /// of the adaptive ones): a term whose structure follows the configuration (a pair list)
    /// updates it here, and changes its `pattern_epoch` here only. Nothing (the default) for a
    /// fixed term; it must allocate nothing when nothing changes
    /// ([`crate::system::System::between_steps`], docs/pairs.md).
    fn between_steps(&self, _t: f64, _x: &[f64]) {}
}

/// The Jacobian capability of a [`Force`]: blocks `dfdx`, `dfdv` on small stencils of velocity
/// coordinates, declared once per scene and refilled each step. Symmetry is declared with the
/// term ([`ForceDecl::symmetric`]).
pub trait ForceJacobian {
    /// Declares the stencils of the blocks, once per scene, in the order in which
    /// [`ForceJacobian::add_blocks`] fills them.
    fn pattern(&self, block: &mut dyn FnMut(&[usize]));
    /// Adds the blocks at `(t, x, v)` in `mode`, one [`JacobianSink`] call per declared stencil.
    fn add_blocks(&self, t: f64, x: &[f64], v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink);
}

/// The accessors derived from [`Force::declared`] and [`Force::jacobian`] (the names callers and
/// tests use), on every force term.
impl<'a> dyn Force + 'a {
    /// Number of elements ([`ForceDecl::elements`]).
    #[inline]
    pub fn len(&self) -> usize {
        self.declared().elements
    }
    /// True when the term has no elements.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// [`ForceDecl::variational`].
    #[inline]
    pub fn variational(&self) -> bool {
        self.declared().variational
    }
    /// [`ForceDecl::velocity_dependent`].
    #[inline]
    pub fn velocity_dependent(&self) -> bool {
        self.declared().velocity_dependent
    }
    /// [`ForceDecl::symmetric`].
    #[inline]
    pub fn symmetric(&self, mode: Stiffness) -> bool {
        self.declared().symmetric(mode)
    }
    /// [`ForceJacobian::pattern`]; declares nothing for a term without a Jacobian.
    #[inline]
    pub fn jacobian_pattern(&self, block: &mut dyn FnMut(&[usize])) {
        if let Some(j) = self.jacobian() {
            j.pattern(block);
        }
    }
    /// [`ForceJacobian::add_blocks`]; adds nothing for a term without a Jacobian.
    #[inline]
    pub fn add_jacobians(&self, t: f64, x: &[f64], v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink) {
        if let Some(j) = self.jacobian() {
            j.add_blocks(t, x, v, mode, sink);
        }
    }
}

/// The same derived accessors as on `dyn Force`, as inherent methods of a concrete force type
/// (so `term.velocity_dependent()` reads the same on a `Drag` as on a `Box<dyn Force>`): each one
/// calls the `dyn Force` one.
macro_rules! derived_accessors {
    ([$($gen:tt)*] $ty:ty) => {
        impl<$($gen)*> $ty {
            /// Number of elements ([`crate::model::ForceDecl::elements`]).
            pub fn len(&self) -> usize {
                <dyn $crate::model::Force>::len(self)
            }
            /// True when the term has no elements.
            pub fn is_empty(&self) -> bool {
                <dyn $crate::model::Force>::is_empty(self)
            }
            /// [`crate::model::ForceDecl::variational`].
            pub fn variational(&self) -> bool {
                <dyn $crate::model::Force>::variational(self)
            }
            /// [`crate::model::ForceDecl::velocity_dependent`].
            pub fn velocity_dependent(&self) -> bool {
                <dyn $crate::model::Force>::velocity_dependent(self)
            }
            /// [`crate::model::ForceDecl::symmetric`].
            pub fn symmetric(&self, mode: $crate::model::Stiffness) -> bool {
                <dyn $crate::model::Force>::symmetric(self, mode)
            }
            /// [`crate::model::ForceJacobian::pattern`] (nothing without a Jacobian).
            pub fn jacobian_pattern(&self, block: &mut dyn FnMut(&[usize])) {
                <dyn $crate::model::Force>::jacobian_pattern(self, block)
            }
            /// [`crate::model::ForceJacobian::add_blocks`] (nothing without a Jacobian).
            pub fn add_jacobians(
                &self,
                t: f64,
                x: &[f64],
                v: &[f64],
                mode: $crate::model::Stiffness,
                sink: &mut dyn $crate::model::JacobianSink,
            ) {
                <dyn $crate::model::Force>::add_jacobians(self, t, x, v, mode, sink)
            }
        }
    };
}
pub(crate) use derived_accessors;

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
pub const MODELS: [ModelInfo; 17] = [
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
    model("tet-strain", "lattice `strain_energy`", "tetrahedral strain (co-rotated): E = ks V/2 |F - R|^2, F = Ds Dm^-1, R its polar rotation"),
    model("stretch", "cloth `stretch_energy`", "Baraff-Witkin stretch: C = a (|w_u| - b_u, |w_v| - b_v)"),
    model("cloth-shear", "cloth `shear_energy`", "Baraff-Witkin shear: C = a w_u.w_v"),
    model("cloth-bend", "cloth `bend_energy`", "dihedral bending across an inner edge: C = theta - theta0"),
    model("constraint-penalty", "[constraints] method = \"penalty\"", "the hard constraints as a stiff energy penalty_ks/2 |C|^2"),
];
