//! Hard holonomic constraints `C(x) = 0`, built on the same [`Condition`] interface as the soft
//! energies, and the ways to keep them.
//!
//! Files:
//! - `mod.rs` (this file): [`Method`] and its resolution from an integrator's declared
//!   [`ConstraintSupport`], the [`Settings`] of the `[constraints]` table, [`Hard`] (one
//!   constraint), [`ConstraintSet`] (all of them: rows, `C`, `J`, `J^T lambda`, `J w`) and
//!   [`ConstraintError`];
//! - [`distance`] (rigid rods), [`sphere`] (bead on a circle or sphere), [`slide`] (on a line or
//!   plane), [`pin`] (at a point): the kinds, one file each;
//! - [`rows`]: the sparse `J W J^T` solve and the acceleration-level multipliers;
//! - [`projection`]: SHAKE on positions and RATTLE's velocity projection.
//!
//! The methods are
//! - multipliers at the acceleration level (Witkin 2001), [`rows::RowSolver`]:
//!   `J W J^T lambda = -Jdot v - J W f - ks C - kd Cdot`, `a = W (f + J^T lambda)`,
//!   used by every explicit integrator inside its force evaluations;
//! - kkt: inside implicit steps the same rows enter Newton's system at the velocity level (the KKT
//!   system of [`crate::linalg::kkt`]);
//! - projection ([`projection`]): SHAKE on positions along `W J^T`, then `J v = 0` (RATTLE),
//!   inside the symplectic integrators or as a stage after the step of the others
//!   (`crate::step::Stepper`);
//! - penalty: the same conditions as a stiff soft energy [`crate::model::SoftCondition`].
//!
//! This module knows no integrator: an integrator declares what it can do
//! ([`ConstraintSupport`]) and [`Method::resolve`] reads that. The theory, with every formula, is
//! in `docs/constraints.md`.

pub mod compliant;
pub mod distance;
pub mod pin;
pub mod projection;
pub mod rows;
pub mod shake_newton;
pub mod slide;
pub mod sphere;

use crate::model::soft::Condition;
use crate::model::{MAX_K, MAX_ROWS};
use crate::rigid::joint::{BodyRow, RowOut as BodyRowOut};
use crate::state::{Layout, ParticleCoords};
use projection::ProjectionError;
use rows::RowError;

/// Failures of a hard-constraint solve (multipliers, projection) or set-up.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum ConstraintError {
    /// the sparse `J W J^T` solve failed (set-up, factorization, non-finite multipliers)
    #[error("{0}")]
    Rows(#[from] RowError),
    /// SHAKE/RATTLE failed
    #[error("{0}")]
    Projection(#[from] ProjectionError),
    /// the KKT rows were asked of an implicit step with the CG solver
    #[error(
        "constraints kept inside an implicit step (kkt) need --solver direct: the KKT matrix is indefinite, \
         which CG cannot solve (or use --constraints projection or penalty)"
    )]
    KktNeedsDirect,
}

/// What an integrator can do with hard constraints inside its own step, as it declares it
/// (`crate::integrate::IntegratorKind::constraint_support`); [`Method::resolve`] reads it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConstraintSupport {
    /// it solves a (non)linear system each step: the multipliers enter at the velocity level
    /// (kkt); otherwise at the acceleration level (multipliers in its force evaluations)
    pub implicit: bool,
    /// it interleaves SHAKE/RATTLE with its own stages (symplectic Euler, velocity Verlet), and
    /// `auto` means projection for it
    pub projection_inside: bool,
    /// an integrator that keeps the hard constraints by projection whatever the setting (`xpbd`,
    /// whose compliance-0 rows are projections inside its iterations, and `projective-dynamics`,
    /// which has no rows for them and projects after its step): `auto`, `multipliers` and `kkt`
    /// mean projection for it
    pub projection_after: bool,
}

/// How the hard constraints are kept.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Method {
    /// by integrator: projection for the symplectic ones, multipliers for the others
    #[default]
    Auto,
    /// Lagrange multipliers at the acceleration level (explicit integrators; with an implicit
    /// integrator it resolves to [`Method::Kkt`])
    Multipliers,
    /// Lagrange multipliers at the velocity level inside the implicit integrators' Newton steps
    /// (the KKT system of [`crate::linalg::kkt`]); with an explicit integrator it resolves to
    /// [`Method::Multipliers`]
    Kkt,
    /// SHAKE/RATTLE projection of positions and velocities
    Projection,
    /// a stiff soft energy `ks/2 |C|^2`
    Penalty,
}

impl Method {
    /// Every method, in the order the command line lists them.
    pub const ALL: [Method; 5] = [
        Method::Auto,
        Method::Multipliers,
        Method::Projection,
        Method::Penalty,
        Method::Kkt,
    ];
    /// Its name in scene files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Method::Auto => "auto",
            Method::Multipliers => "multipliers",
            Method::Kkt => "kkt",
            Method::Projection => "projection",
            Method::Penalty => "penalty",
        }
    }
    /// From a name.
    pub fn from_name(s: &str) -> Option<Self> {
        Method::ALL.into_iter().find(|m| m.name() == s)
    }
    /// The method an integrator with the declared `support` actually uses (what a run reports
    /// as `constraint_method`): `auto` is projection (SHAKE/RATTLE) for the integrators that
    /// project inside their step (the symplectic ones), the velocity-level KKT system for the
    /// implicit ones and acceleration-level multipliers for the other explicit ones; `multipliers`
    /// and `kkt` are the two levels of the same Lagrange multipliers, so each resolves to the one
    /// the integrator can use (`kkt` for implicit integrators, `multipliers` for explicit ones).
    pub fn resolve(self, support: ConstraintSupport) -> Method {
        match self {
            Method::Auto if support.projection_inside => Method::Projection,
            Method::Auto | Method::Multipliers | Method::Kkt if support.projection_after => {
                Method::Projection
            }
            Method::Auto | Method::Multipliers | Method::Kkt if support.implicit => Method::Kkt,
            Method::Auto | Method::Kkt => Method::Multipliers,
            m => m,
        }
    }
}

/// The `[constraints]` table: method and parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// how the constraints are kept
    pub method: Method,
    /// Baumgarte position feedback `ks` (1/s^2) of the multiplier equation
    pub ks: f64,
    /// Baumgarte velocity feedback `kd` (1/s)
    pub kd: f64,
    /// penalty stiffness (N/m for a rod)
    pub penalty_ks: f64,
    /// penalty damping (N s/m for a rod)
    pub penalty_kd: f64,
    /// projection tolerance on `max |C|` (units of C)
    pub tol: f64,
    /// projection iteration limit (sweeps)
    pub max_iter: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            method: Method::Auto,
            ks: 0.0,
            kd: 0.0,
            penalty_ks: 1e4,
            penalty_kd: 0.0,
            tol: 1e-10,
            max_iter: 500,
        }
    }
}

/// One hard constraint.
#[derive(Clone, Debug)]
pub enum Hard {
    /// rigid rod
    Distance(distance::Distance),
    /// bead on a circle or sphere
    Sphere(sphere::Sphere),
    /// on a line or plane
    Slide(slide::Slide),
    /// at a point
    Pin(pin::Pin),
}

impl Hard {
    fn cond(&self) -> &dyn Condition {
        match self {
            Hard::Distance(c) => c,
            Hard::Sphere(c) => c,
            Hard::Slide(c) => c,
            Hard::Pin(c) => c,
        }
    }
    /// The kind's name, as in the scene file.
    pub fn kind(&self) -> &'static str {
        match self {
            Hard::Distance(_) => "distance",
            Hard::Sphere(s) if s.axis.is_some() => "circle",
            Hard::Sphere(_) => "sphere",
            Hard::Slide(_) => "slide",
            Hard::Pin(_) => "pin",
        }
    }
}

impl Condition for Hard {
    fn rows(&self) -> usize {
        self.cond().rows()
    }
    fn particles(&self) -> &[usize] {
        self.cond().particles()
    }
    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        self.cond().eval(xl, c, jac)
    }
    fn hessian(&self, xl: &[f64], row: usize, out: &mut [f64]) {
        self.cond().hessian(xl, row, out)
    }
}

/// Values of every row at one state: `C`, `Cdot = J v`, `Jdot v = v^T H v`, and each element's
/// Jacobian block (`rows x k`, row-major, at `jac[e * JAC_STRIDE ..]`).
#[derive(Clone, Debug, Default)]
pub struct RowValues {
    /// C (one per row)
    pub c: Vec<f64>,
    /// Cdot = J v
    pub cdot: Vec<f64>,
    /// Jdot v
    pub jdot_v: Vec<f64>,
    /// Jacobian blocks
    pub jac: Vec<f64>,
}

/// Stride of one element's Jacobian block in [`RowValues::jac`].
pub const JAC_STRIDE: usize = MAX_ROWS * MAX_K;

/// The hard constraints of a system, with their settings.
#[derive(Clone, Debug, Default)]
pub struct ConstraintSet {
    /// spatial dimension
    pub dim: usize,
    /// the constraints
    pub items: Vec<Hard>,
    /// method and parameters
    pub settings: Settings,
    /// rows on body points (joints; `crate::rigid::joint`), after `items`: element
    /// `items.len() + j` is `bodies[j]`
    pub bodies: Vec<BodyRow>,
    /// the layout the body rows read (set with them)
    body_layout: Option<Layout>,
    /// each body row's stencil coordinates (count, coordinates), found once by
    /// [`ConstraintSet::with_bodies`]
    body_dofs: Vec<(usize, [usize; MAX_K])>,
    offsets: Vec<usize>,
    n_rows: usize,
}

impl ConstraintSet {
    /// A set of `items` in `dim` dimensions.
    pub fn new(dim: usize, items: Vec<Hard>, settings: Settings) -> Self {
        let mut offsets = Vec::with_capacity(items.len());
        let mut n = 0;
        for it in &items {
            offsets.push(n);
            n += it.rows();
        }
        ConstraintSet {
            dim,
            items,
            settings,
            bodies: Vec::new(),
            body_layout: None,
            body_dofs: Vec::new(),
            offsets,
            n_rows: n,
        }
    }

    /// The same set with the body rows `rows` appended (on the bodies of `layout`).
    pub fn with_bodies(mut self, layout: &Layout, rows: Vec<BodyRow>) -> Self {
        for r in &rows {
            self.offsets.push(self.n_rows);
            self.n_rows += r.rows();
        }
        for r in &rows {
            let mut dofs = [0usize; MAX_K];
            let k = r.dofs(layout, &mut dofs);
            self.body_dofs.push((k, dofs));
        }
        self.bodies.extend(rows);
        self.body_layout = Some(layout.clone());
        self
    }

    /// Number of elements (the particle constraints, then the body rows).
    pub fn n_elements(&self) -> usize {
        self.items.len() + self.bodies.len()
    }

    /// The body rows' layout (set by [`ConstraintSet::with_bodies`]).
    pub fn body_layout(&self) -> Option<&Layout> {
        self.body_layout.as_ref()
    }

    /// Rows of element `e`.
    pub fn element_rows(&self, e: usize) -> usize {
        match self.items.get(e) {
            Some(it) => it.rows(),
            None => self.bodies[e - self.items.len()].rows(),
        }
    }

    /// The velocity coordinates of element `e`'s stencil into `out`; returns their count `k`.
    pub fn element_dofs(&self, e: usize, out: &mut [usize]) -> usize {
        match self.items.get(e) {
            Some(it) => self.coords().stencil_dofs(it.particles(), out),
            None => {
                let (k, dofs) = &self.body_dofs[e - self.items.len()];
                out[..*k].copy_from_slice(&dofs[..*k]);
                *k
            }
        }
    }

    /// The stencil of element `e` as blocks `(layout body, first velocity coordinate, count)`, in
    /// the order of its Jacobian's columns; returns the number of blocks.
    pub fn element_blocks(&self, e: usize, out: &mut [(usize, usize, usize); MAX_K]) -> usize {
        match self.items.get(e) {
            Some(it) => {
                let pc = self.coords();
                for (i, &p) in it.particles().iter().enumerate() {
                    out[i] = (p, pc.v(p).start, self.dim);
                }
                it.particles().len()
            }
            None => {
                let layout = self
                    .body_layout
                    .as_ref()
                    .expect("body rows come with their layout");
                let mut n = 0;
                for end in self.bodies[e - self.items.len()].ends() {
                    let r = crate::rigid::joint::end_dofs(layout, &end);
                    if let (false, Some(b)) = (r.is_empty(), crate::rigid::joint::end_body(&end)) {
                        out[n] = (b, r.start, r.len());
                        n += 1;
                    }
                }
                n
            }
        }
    }

    /// Body row `j`'s `C`, `J` (and the rates when `v` is given) into `c`, `jac` (and `cdot`,
    /// `jdot`).
    pub fn eval_body(
        &self,
        j: usize,
        x: &[f64],
        v: Option<&[f64]>,
        c: &mut [f64],
        jac: &mut [f64],
        rates: Option<(&mut [f64], &mut [f64])>,
    ) {
        let layout = self
            .body_layout
            .as_ref()
            .expect("body rows come with their layout");
        self.bodies[j].eval(layout, x, v, BodyRowOut { c, jac, rates });
    }
    /// An empty set.
    pub fn empty(dim: usize) -> Self {
        ConstraintSet::new(dim, Vec::new(), Settings::default())
    }
    /// No constraints.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty() && self.bodies.is_empty()
    }
    /// Total number of rows.
    pub fn n_rows(&self) -> usize {
        self.n_rows
    }
    /// First row of element `e`.
    pub fn offset(&self, e: usize) -> usize {
        self.offsets[e]
    }

    /// Sized buffers for [`ConstraintSet::eval`].
    pub fn values(&self) -> RowValues {
        RowValues {
            c: vec![0.0; self.n_rows],
            cdot: vec![0.0; self.n_rows],
            jdot_v: vec![0.0; self.n_rows],
            jac: vec![0.0; self.n_elements() * JAC_STRIDE],
        }
    }

    /// Where the particles' coordinates are.
    #[inline]
    pub fn coords(&self) -> ParticleCoords {
        ParticleCoords::new(self.dim)
    }

    /// Gathers the stencil positions of `cond` from `x`; returns `k`.
    #[inline]
    pub fn gather(&self, cond: &Hard, x: &[f64], out: &mut [f64; MAX_K]) -> usize {
        self.coords().gather_x(cond.particles(), x, out)
    }

    /// Gathers the stencil velocities (or any `v`-shaped vector) of `cond` from `v`; returns `k`.
    #[inline]
    pub fn gather_v(&self, cond: &Hard, v: &[f64], out: &mut [f64; MAX_K]) -> usize {
        self.coords().gather_v(cond.particles(), v, out)
    }

    /// `C` and `J` at `x` (and, when `v` is given, `Cdot` and `Jdot v`).
    pub fn eval(&self, x: &[f64], v: Option<&[f64]>, out: &mut RowValues) {
        let mut xl = [0.0; MAX_K];
        let mut vl = [0.0; MAX_K];
        let mut hess = [0.0; MAX_K * MAX_K];
        for (e, it) in self.items.iter().enumerate() {
            let k = self.gather(it, x, &mut xl);
            let rows = it.rows();
            let o = self.offsets[e];
            let jac = &mut out.jac[e * JAC_STRIDE..e * JAC_STRIDE + rows * k];
            it.eval(&xl[..k], &mut out.c[o..o + rows], jac);
            if let Some(v) = v {
                self.gather_v(it, v, &mut vl);
                for r in 0..rows {
                    out.cdot[o + r] = (0..k).map(|i| jac[r * k + i] * vl[i]).sum();
                    it.hessian(&xl[..k], r, &mut hess[..k * k]);
                    let mut s = 0.0;
                    for i in 0..k {
                        for j in 0..k {
                            s += vl[i] * hess[i * k + j] * vl[j];
                        }
                    }
                    out.jdot_v[o + r] = s;
                }
            }
        }
        let ni = self.items.len();
        for j in 0..self.bodies.len() {
            let e = ni + j;
            let (o, rows) = (self.offsets[e], self.bodies[j].rows());
            let (c, cdot, jdot) = (
                &mut out.c[o..o + rows],
                &mut out.cdot[o..o + rows],
                &mut out.jdot_v[o..o + rows],
            );
            let jac = &mut out.jac[e * JAC_STRIDE..(e + 1) * JAC_STRIDE];
            self.eval_body(j, x, v, c, jac, v.map(|_| (cdot, jdot)));
        }
    }

    /// `C` alone at `x` (one value per row; the body rows without their Jacobians).
    pub fn eval_c(&self, x: &[f64], c: &mut [f64]) {
        let mut xl = [0.0; MAX_K];
        let mut jac = [0.0; JAC_STRIDE];
        for (e, it) in self.items.iter().enumerate() {
            let k = self.gather(it, x, &mut xl);
            let (o, rows) = (self.offsets[e], it.rows());
            it.eval(&xl[..k], &mut c[o..o + rows], &mut jac[..rows * k]);
        }
        let Some(layout) = self.body_layout.as_ref() else {
            return;
        };
        let ni = self.items.len();
        for (j, row) in self.bodies.iter().enumerate() {
            let o = self.offsets[ni + j];
            row.value(layout, x, &mut c[o..o + row.rows()]);
        }
    }

    /// `(max |C|, max |Cdot|)` at `(x, v)`, using `buf` as scratch.
    pub fn violation(&self, x: &[f64], v: &[f64], buf: &mut RowValues) -> (f64, f64) {
        if self.is_empty() {
            return (0.0, 0.0);
        }
        self.eval(x, Some(v), buf);
        let m = |a: &[f64]| a.iter().fold(0.0f64, |m, c| m.max(c.abs()));
        (m(&buf.c), m(&buf.cdot))
    }

    /// `out += J^T lambda` (full-length `out`).
    pub fn add_jt(&self, vals: &RowValues, lambda: &[f64], out: &mut [f64]) {
        let mut dofs = [0usize; MAX_K];
        for e in 0..self.n_elements() {
            let rows = self.element_rows(e);
            let k = self.element_dofs(e, &mut dofs);
            let jac = &vals.jac[e * JAC_STRIDE..];
            let o = self.offsets[e];
            for (i, &g) in dofs[..k].iter().enumerate() {
                let mut s = 0.0;
                for r in 0..rows {
                    s += jac[r * k + i] * lambda[o + r];
                }
                out[g] += s;
            }
        }
    }

    /// `out = J w` (one value per row).
    pub fn mul_j(&self, vals: &RowValues, w: &[f64], out: &mut [f64]) {
        let mut dofs = [0usize; MAX_K];
        for e in 0..self.n_elements() {
            let rows = self.element_rows(e);
            let k = self.element_dofs(e, &mut dofs);
            let jac = &vals.jac[e * JAC_STRIDE..];
            let o = self.offsets[e];
            for r in 0..rows {
                let mut s = 0.0;
                for (i, &g) in dofs[..k].iter().enumerate() {
                    s += jac[r * k + i] * w[g];
                }
                out[o + r] = s;
            }
        }
    }
}
