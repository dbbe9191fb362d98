//! Projective dynamics: the backward Euler step solved by local/global iterations (Bouaziz,
//! Martin, Liu, Kavan & Pauly 2014, "Projective Dynamics: Fusing Constraint Projections for Fast
//! Simulation"; Liu, Bargteil, O'Brien & Kavan 2013, "Fast Simulation of Mass-Spring Systems"),
//! with Chebyshev acceleration as an option (Wang 2015, "A Chebyshev Semi-Iterative Approach for
//! Accelerating Projective and Position-Based Dynamics").
//!
//! Backward Euler with the forces at the step's end, `x = x0 + h v`, is the minimiser of
//!
//! ```text
//! g(x) = 1/(2 h^2) |x - y|_M^2 + sum_t w_t/2 |y_t(x) - p_t|^2,     y = x0 + h v0 + h^2 W f_ext
//! ```
//! when every soft element's energy `ks/2 |C|^2` is a sum of distances of `y_t = sum_j c_tj x_j
//! + o_t` to its projection `p_t = L_t y_t / |y_t|` onto a sphere
//! ([`crate::model::Condition::norm_terms`]): `ks/2 (|x_a - x_b| - L)^2` for a spring,
//! `ks/2 a^2 (|w_u| - b_u)^2 + ..` for a cloth triangle's stretch (its strain along the two
//! material directions), each with weight `w_t = ks s_t^2`; and the tetrahedral strain
//! `ks V/2 |F - R|^2` ([`crate::model::tet_strain`]), a distance of `F = sum_k x_k g_k^T` (linear
//! in the positions: the three columns of `F` are three such `y_t` with weights `g_k`) to its
//! projection onto the rotations, `R` the polar rotation of `F` (by SVD, a reflection flipped:
//! Bouaziz et al. 2014, section 5), weight `w = ks V`. The iteration alternates
//!
//! ```text
//! local:   p_t = L_t y_t(x) / |y_t(x)|,   R_i = polar rotation of F_i(x)   (each element alone)
//! global:  (M/h^2 + sum_t w_t c_t c_t^T + sum_i w_i G_i G_i^T) x
//!              = M/h^2 y + sum_t w_t c_t (p_t - o_t) + sum_i w_i G_i R_i^T
//! ```
//! (`G_i` the `4 x 3` matrix of a tetrahedron's rows `g_k`, on its four particles: the scalar
//! form of `w_i A_i^T A_i`, the same for each coordinate.)
//! The global matrix is constant (a scalar `n x n` matrix over the moving particles, the same for
//! each of the `d` coordinates): assembled and factored once by faer
//! ([`crate::linalg::constant::ConstantSpd`]) and reused by every iteration of every step (it is
//! refactored only if the step `h` changes by more than 1e-9 relative); a step costs `iterations` local steps and
//! `iterations` pairs of triangular solves of three columns (the `d <= 3` coordinates together,
//! [`ConstantSpd::solve3_in_place`]: one pass over the factor for all three).
//!
//! Speed: the known (fixed, prescribed) particles stay at `y` through the iterations, so their
//! part of each `y_t` and the offsets go into the step's constant right-hand side
//! `M/h^2 y - sum_t w_t c_t (o_t + y_known)`, computed once a step; an iteration copies it and
//! adds `w_t c_t p_t` of each row, the rows stored flat by stencil size (1 to 4 particles), the
//! positions and right-hand sides as `[x, y, z]` per particle (0 beyond the dimension). Each iteration does not increase `g`, and its
//! fixed points are the stationary points of `g`: with enough iterations the step is backward
//! Euler's (tests/pbd.rs, to 1e-4 m on a cloth). Fixed and prescribed particles are known, at
//! `x0 + h v0`, and move to the right-hand side.
//!
//! Chebyshev (`chebyshev = rho`, the estimated spectral radius of the plain iteration): from the
//! second iterate on, `x_k+1 = omega_k+1 (x^_k+1 - x_k-1) + x_k-1` with `omega_2 = 2 / (2 -
//! rho^2)`, `omega_k+1 = 4 / (4 - rho^2 omega_k)` (Wang 2015, equation 10 with `gamma = 1`).
//!
//! Other terms: gravity, drag and fields, and the damping `-kd J^T J v` of the projected
//! elements, act explicitly, at the step's start (in `y`); the tetrahedral strain is undamped.
//! A soft term without a distance form
//! (triangle area, tetrahedron volume, cloth shear and bending) is refused, as is a rigid element
//! (`ks = inf`); hard constraints are kept by the projection stage after the step (SHAKE/RATTLE).
//! Counts: `newton_iterations` the local/global iterations (projective dynamics is a quasi-Newton
//! method with a constant Hessian, Liu et al. 2017), `linear_solves` the solves,
//! `factorizations` one per scene.

use super::{particles_only, soft_elements, PbdSettings};
use crate::integrate::{Integrator, IntegratorInfo, IntegratorKind, IntegratorStats, StepError};
use crate::linalg::constant::ConstantSpd;
use crate::model::condition::NormTerm;
use crate::model::tet_strain::Polar;
use crate::model::{MAX_K, MAX_ROWS};
use crate::state::{ParticleCoords, State};
use crate::system::System;
use nalgebra::{Matrix3, Vector3};

/// `projective-dynamics` in `stiffbench list`.
pub const PROJECTIVE_DYNAMICS: IntegratorInfo = IntegratorInfo {
    name: "projective-dynamics",
    order: 1,
    implicit: true,
    symplectic: false,
    stability: "unconditional (dissipative)",
    adaptive: false,
    summary: "projective dynamics (Bouaziz et al. 2014): local/global iterations of backward Euler, one \
              constant matrix factored once; springs, cloth stretch, tetrahedral strain; Chebyshev (Wang 2015) optional",
    position_weight: 1.0,
    projection_inside: false,
};

/// Unused entry of [`Row::free`]: the particle is known (fixed or prescribed).
const KNOWN: usize = usize::MAX;

/// One distance term `w/2 |sum_j c_j x_j + o - p|^2` (as built, before it is split by its
/// stencil's size into [`Rows`]).
#[derive(Clone, Copy, Debug)]
struct Row {
    parts: [usize; 4],
    /// free index of each part (`KNOWN` for a fixed or prescribed particle)
    free: [usize; 4],
    n: usize,
    t: NormTerm,
    w: f64,
}

/// A distance term of stencil size `N` in the step loop's flat form (48 bytes for a spring): its
/// particles, the weights `c_j`, `w c_j` (0 for a known particle: its part of `y_t` moves to the
/// step's constant right-hand side, and its slot of the right-hand side is not solved for) and
/// the radius. A row with an offset is kept as built, in [`Rows::offset`].
#[derive(Clone, Copy, Debug)]
struct FlatRow<const N: usize> {
    parts: [u32; N],
    c: [f64; N],
    wc: [f64; N],
    rest: f64,
}

/// The rows of stencil size 1 to 4 (a spring to a particle, a cloth triangle, ..), the rows with
/// an offset (a spring to an anchor), and the few that have a constant part (an offset or a known
/// particle).
#[derive(Clone, Debug, Default)]
struct Rows {
    r1: Vec<FlatRow<1>>,
    r2: Vec<FlatRow<2>>,
    r3: Vec<FlatRow<3>>,
    r4: Vec<FlatRow<4>>,
    /// the rows with an offset, as built
    offset: Vec<Row>,
    /// the rows with an offset or a known particle, as built
    constant: Vec<Row>,
}

impl Rows {
    /// The flat rows; `None` when a particle index does not fit in 32 bits.
    fn new(rows: &[Row]) -> Option<Self> {
        let mut out = Rows::default();
        for r in rows {
            if r.parts[..r.n].iter().any(|&p| p > u32::MAX as usize) {
                return None;
            }
            match r.n {
                _ if r.t.offset != [0.0; 3] => out.offset.push(*r),
                1 => out.r1.push(flat(r)),
                2 => out.r2.push(flat(r)),
                3 => out.r3.push(flat(r)),
                _ => out.r4.push(flat(r)),
            }
            if r.t.offset != [0.0; 3] || r.free[..r.n].contains(&KNOWN) {
                out.constant.push(*r);
            }
        }
        Some(out)
    }

    /// `rhs_j -= w c_j (o + y_known)` (`rhs` by particle): the rows' constant part in a step.
    fn add_constant(&self, pos: &[[f64; 3]], rhs: &mut [[f64; 3]]) {
        for r in &self.constant {
            let mut z = r.t.offset;
            for j in 0..r.n {
                if r.free[j] == KNOWN {
                    let p = pos[r.parts[j]];
                    for a in 0..3 {
                        z[a] += r.t.weights[j] * p[a];
                    }
                }
            }
            for j in 0..r.n {
                if r.free[j] != KNOWN {
                    let (wc, b) = (r.w * r.t.weights[j], &mut rhs[r.parts[j]]);
                    for a in 0..3 {
                        b[a] -= wc * z[a];
                    }
                }
            }
        }
    }

    /// The local step: `rhs_j += w c_j p_t` (`rhs` by particle), `p_t = L_t y_t / |y_t|` at the
    /// positions `pos`, `y_t = sum_j c_j x_j + o_t`.
    fn add_projections(&self, pos: &[[f64; 3]], rhs: &mut [[f64; 3]]) {
        for r in &self.offset {
            let mut z = r.t.offset;
            for j in 0..r.n {
                let p = pos[r.parts[j]];
                for a in 0..3 {
                    z[a] += r.t.weights[j] * p[a];
                }
            }
            let l = (z[0] * z[0] + z[1] * z[1] + z[2] * z[2]).sqrt();
            let s = if l > 0.0 { r.t.rest / l } else { 0.0 };
            for j in (0..r.n).filter(|&j| r.free[j] != KNOWN) {
                let (k, b) = (r.w * r.t.weights[j] * s, &mut rhs[r.parts[j]]);
                for a in 0..3 {
                    b[a] += k * z[a];
                }
            }
        }
        project(&self.r1, pos, rhs);
        project(&self.r2, pos, rhs);
        project(&self.r3, pos, rhs);
        project(&self.r4, pos, rhs);
    }
}

fn flat<const N: usize>(r: &Row) -> FlatRow<N> {
    let mut f = FlatRow {
        parts: [0; N],
        c: [0.0; N],
        wc: [0.0; N],
        rest: r.t.rest,
    };
    for j in 0..N {
        f.parts[j] = r.parts[j] as u32;
        f.c[j] = r.t.weights[j];
        if r.free[j] != KNOWN {
            f.wc[j] = r.w * r.t.weights[j];
        }
    }
    f
}

/// `rhs_j += w c_j L y / |y|`, `y = sum_j c_j x_j`, for the parts `j` of `rows` (a known part
/// has `w c_j = 0`).
#[inline]
fn project<const N: usize>(rows: &[FlatRow<N>], pos: &[[f64; 3]], rhs: &mut [[f64; 3]]) {
    for r in rows {
        let mut z = [0.0; 3];
        for j in 0..N {
            let p = pos[r.parts[j] as usize];
            for a in 0..3 {
                z[a] += r.c[j] * p[a];
            }
        }
        let l = (z[0] * z[0] + z[1] * z[1] + z[2] * z[2]).sqrt();
        let s = if l > 0.0 { r.rest / l } else { 0.0 };
        for j in 0..N {
            let (k, b) = (r.wc[j] * s, &mut rhs[r.parts[j] as usize]);
            for a in 0..3 {
                b[a] += k * z[a];
            }
        }
    }
}

/// One tetrahedral strain term `w/2 |F(x) - R|^2`, `F = sum_k x_k g_k^T`, `w = ks V`
/// ([`crate::model::tet_strain`]); its projection `R` is the polar rotation of `F`.
#[derive(Clone, Copy, Debug)]
struct TetRow {
    parts: [usize; 4],
    free: [usize; 4],
    g: [[f64; 3]; 4],
    w: f64,
    limits: [f64; 2],
}

/// The projective dynamics integrator.
pub struct Projective {
    settings: PbdSettings,
    coords: ParticleCoords,
    skip: Vec<Vec<bool>>,
    /// projected elements with damping, stepped explicitly
    damped: Vec<(usize, usize)>,
    rows: Rows,
    /// tetrahedral strain terms (3D)
    tets: Vec<TetRow>,
    /// particle of each free index
    particle_of: Vec<usize>,
    /// lower triangle of `sum_t w_t c_t c_t^T` on the free particles
    stiffness: Vec<(usize, usize, f64)>,
    matrix: Option<ConstantSpd>,
    /// the step `matrix` was factored for
    h: f64,
    f: Vec<f64>,
    x0: Vec<f64>,
    /// the velocity that carries `x0` to `y`
    v1: Vec<f64>,
    /// every particle's position, 3 coordinates (0 beyond the dimension): the iterate
    pos: Vec<[f64; 3]>,
    /// the iterate before the current one, and the current one (Chebyshev)
    prev: Vec<[f64; 3]>,
    cur: Vec<[f64; 3]>,
    /// the step's constant right-hand side `M/h^2 y - sum_t w_t c_t (o_t + y_known)`, and the
    /// iteration's, one `[x, y, z]` per particle (a known particle's slot is not solved for)
    rhs0: Vec<[f64; 3]>,
    rhs: Vec<[f64; 3]>,
    /// the free particles' right-hand side, then their solution
    sol: Vec<[f64; 3]>,
}

impl Projective {
    /// Projective dynamics on `sys` with `settings`; refuses soft terms without a distance form.
    pub fn new(sys: &System, settings: PbdSettings) -> Result<Self, StepError> {
        let name = PROJECTIVE_DYNAMICS.name;
        particles_only(sys, name)?;
        let coords = ParticleCoords::new(sys.layout.dim);
        let n_particles = sys.nv() / coords.dim().max(1);
        let mut free_of = vec![KNOWN; n_particles];
        let mut particle_of = Vec::new();
        for (p, f) in free_of.iter_mut().enumerate() {
            if sys.mass.inv_m[coords.v_dof(p, 0)] > 0.0 {
                *f = particle_of.len();
                particle_of.push(p);
            }
        }
        let (mut skip, soft) = soft_elements(sys);
        let mut rows = Vec::new();
        let mut damped = Vec::new();
        let mut terms = [NormTerm::default(); 2];
        for (t, e) in soft {
            let term = &sys.forces[t];
            let (cond, ks, kd, _) = term.compliant().expect("listed").element(e);
            let unsupported = |why| StepError::TermUnsupported {
                integrator: name,
                term: term.name().to_string(),
                why,
            };
            if ks.is_infinite() {
                return Err(unsupported(
                    "a rigid element (ks = inf) has no finite weight: use xpbd",
                ));
            }
            let nt = cond.norm_terms(&mut terms);
            if nt == 0 {
                return Err(unsupported(
                    "its energy is not a distance to a projection (projective dynamics steps springs, \
                     cloth stretch and tetrahedral strain): use xpbd or implicit-euler",
                ));
            }
            if kd != 0.0 {
                damped.push((t, e));
            }
            let parts = cond.particles();
            for nt in &terms[..nt] {
                let mut row = Row {
                    parts: [0; 4],
                    free: [KNOWN; 4],
                    n: parts.len(),
                    t: *nt,
                    w: ks * nt.scale * nt.scale,
                };
                for (j, &p) in parts.iter().enumerate() {
                    row.parts[j] = p;
                    row.free[j] = free_of[p];
                }
                rows.push(row);
            }
        }
        let tets = tet_rows(sys, &free_of, &mut skip);
        let mut stiffness = stiffness_entries(&rows);
        tet_stiffness_entries(&tets, &mut stiffness);
        let (nv, nf) = (sys.nv(), particle_of.len());
        Ok(Projective {
            settings,
            coords,
            skip,
            damped,
            rows: Rows::new(&rows).ok_or(StepError::TermUnsupported {
                integrator: name,
                term: "particles".to_string(),
                why: "more than 2^32 particles",
            })?,
            tets,
            particle_of,
            stiffness,
            matrix: None,
            h: f64::NAN,
            f: vec![0.0; nv],
            x0: vec![0.0; sys.layout.nx()],
            v1: vec![0.0; nv],
            pos: vec![[0.0; 3]; n_particles],
            prev: vec![[0.0; 3]; n_particles],
            cur: vec![[0.0; 3]; n_particles],
            rhs0: vec![[0.0; 3]; n_particles],
            rhs: vec![[0.0; 3]; n_particles],
            sol: vec![[0.0; 3]; nf],
        })
    }

    /// The factorizations done so far (one per scene unless the step changes).
    pub fn factorizations(&self) -> usize {
        self.matrix.as_ref().map_or(0, |m| m.factorizations())
    }

    /// Assembles and factors `M/h^2 + sum_t w_t c_t c_t^T` for step `h` (a rebuild: only when
    /// `h` differs from the factored one); returns the factorizations done.
    fn prepare(&mut self, sys: &System, h: f64) -> Result<usize, StepError> {
        // the run's steps differ in their last bits (`t_next - t`): the same step for the matrix
        if self.matrix.is_some() && (self.h - h).abs() <= 1e-9 * h {
            return Ok(0);
        }
        let mut lower = self.stiffness.clone();
        for (i, &p) in self.particle_of.iter().enumerate() {
            lower.push((i, i, sys.mass.m[self.coords.v_dof(p, 0)] / (h * h)));
        }
        let mut m = ConstantSpd::from_lower(self.particle_of.len(), &lower)?;
        if !self.particle_of.is_empty() {
            m.factor()?;
        }
        let done = m.factorizations();
        self.matrix = Some(m);
        self.h = h;
        Ok(done)
    }

    /// `f += -kd J^T (J v)` of the damped projected elements at `(x, v)` (damping along the rows,
    /// or along the condition's own damping rows).
    fn add_damping(&self, sys: &System, x: &[f64], v: &[f64], f: &mut [f64]) {
        let pc = self.coords;
        let (mut xl, mut vl, mut dofs) = ([0.0; MAX_K], [0.0; MAX_K], [0usize; MAX_K]);
        let (mut c, mut jac) = ([0.0; MAX_ROWS], [0.0; MAX_ROWS * MAX_K]);
        for &(t, e) in &self.damped {
            let (cond, _, kd, _) = sys.forces[t].compliant().expect("listed").element(e);
            let k = pc.gather_x(cond.particles(), x, &mut xl);
            pc.gather_v(cond.particles(), v, &mut vl);
            pc.stencil_dofs(cond.particles(), &mut dofs);
            let m = match cond.damping_rows(&xl[..k], &mut jac) {
                Some(m) => m,
                None => {
                    let m = cond.rows();
                    cond.eval(&xl[..k], &mut c[..m], &mut jac[..m * k]);
                    m
                }
            };
            for r in 0..m {
                let rate: f64 = (0..k).map(|i| jac[r * k + i] * vl[i]).sum();
                for i in 0..k {
                    f[dofs[i]] -= kd * jac[r * k + i] * rate;
                }
            }
        }
    }

    /// The step's constant right-hand side `rhs0 = M/h^2 y - sum_t w_t c_t (o_t + y_known)`
    /// (`pos` holds `y`: the known particles stay there through the iterations).
    fn prepare_rhs(&mut self, sys: &System) {
        let h = self.h;
        for &p in &self.particle_of {
            let m = sys.mass.m[self.coords.v_dof(p, 0)] / (h * h);
            self.rhs0[p] = self.pos[p].map(|y| m * y);
        }
        self.rows.add_constant(&self.pos, &mut self.rhs0);
    }

    /// One local/global iteration from `pos` (the free particles' positions change in place),
    /// with the factored matrix's step: the local step's right-hand side, one three-column solve.
    fn iterate(&mut self) -> Result<(), StepError> {
        self.rhs.copy_from_slice(&self.rhs0);
        self.rows.add_projections(&self.pos, &mut self.rhs);
        self.add_tet_projections();
        if self.sol.is_empty() {
            return Ok(());
        }
        for (s, &p) in self.sol.iter_mut().zip(&self.particle_of) {
            *s = self.rhs[p];
        }
        let m = self.matrix.as_mut().expect("prepared");
        m.solve3_in_place(&mut self.sol)?;
        for (s, &p) in self.sol.iter().zip(&self.particle_of) {
            self.pos[p] = *s;
        }
        Ok(())
    }
}

impl Projective {
    /// The local step of the tetrahedra and their right-hand side: `rhs_j += w (R - F_known) g_j`
    /// for each free vertex `j`, `R` the polar rotation of `F(x)`, `F_known` the known vertices'
    /// part of `F`.
    fn add_tet_projections(&mut self) {
        for t in &self.tets {
            let mut f = Matrix3::zeros();
            let mut known = Matrix3::zeros();
            for k in 0..4 {
                let x = self.pos[t.parts[k]];
                for a in 0..3 {
                    for i in 0..3 {
                        let v = x[a] * t.g[k][i];
                        f[(a, i)] += v;
                        if t.free[k] == KNOWN {
                            known[(a, i)] += v;
                        }
                    }
                }
            }
            // the projection U clamp(S) V^T (the rotation R with the default limits [1, 1])
            let target = (Polar::of(&f).clamped(t.limits) - known) * t.w;
            for j in 0..4 {
                if t.free[j] == KNOWN {
                    continue;
                }
                let tg = target * Vector3::from(t.g[j]);
                let b = &mut self.rhs[t.parts[j]];
                for a in 0..3 {
                    b[a] += tg[a];
                }
            }
        }
    }

    /// `pos <- x` (a particle's unused coordinates 0), or `x <- pos` with `to_state`.
    fn copy_positions(&mut self, x: &mut [f64], to_state: bool) {
        let d = self.coords.dim();
        for (p, xp) in self.pos.iter_mut().zip(x.chunks_exact_mut(d)) {
            if to_state {
                xp.copy_from_slice(&p[..d]);
            } else {
                p[..d].copy_from_slice(xp);
            }
        }
    }
}

/// The tetrahedral strain terms of `sys` (every element of every [`crate::model::tet_strain::TetStrain`] term), their
/// terms marked in `skip` (all elements taken over).
fn tet_rows(sys: &System, free_of: &[usize], skip: &mut [Vec<bool>]) -> Vec<TetRow> {
    let mut out = Vec::new();
    for (t, term) in sys.forces.iter().enumerate() {
        let Some(ts) = term.tet_strain() else {
            continue;
        };
        skip[t] = vec![true; ts.elements().len()];
        for e in ts.elements() {
            out.push(TetRow {
                parts: e.parts,
                free: e.parts.map(|p| free_of[p]),
                g: e.g,
                w: e.ks * e.volume,
                limits: e.limits,
            });
        }
    }
    out
}

/// Adds the lower triangle of `sum w (g_k . g_l)` of the tetrahedra over the free particles.
fn tet_stiffness_entries(tets: &[TetRow], out: &mut Vec<(usize, usize, f64)>) {
    for t in tets {
        for k in 0..4 {
            for l in 0..4 {
                let (fk, fl) = (t.free[k], t.free[l]);
                if fk == KNOWN || fl == KNOWN || fk < fl {
                    continue;
                }
                let gg: f64 = (0..3).map(|i| t.g[k][i] * t.g[l][i]).sum();
                out.push((fk, fl, t.w * gg));
            }
        }
    }
}

/// Wang's `omega_k+1` after iteration `k` (0-based) with spectral radius `rho`, from
/// `omega_k` (`omega`).
#[inline]
fn chebyshev_omega(k: usize, rho: f64, omega: f64) -> f64 {
    match k {
        0 => 1.0,
        1 => 2.0 / (2.0 - rho * rho),
        _ => 4.0 / (4.0 - rho * rho * omega),
    }
}

/// The lower triangle of `sum_t w_t c_t c_t^T` over the free particles.
fn stiffness_entries(rows: &[Row]) -> Vec<(usize, usize, f64)> {
    let mut out = Vec::new();
    for r in rows {
        for i in 0..r.n {
            for j in 0..r.n {
                let (fi, fj) = (r.free[i], r.free[j]);
                if fi == KNOWN || fj == KNOWN || fi < fj {
                    continue;
                }
                out.push((fi, fj, r.w * r.t.weights[i] * r.t.weights[j]));
            }
        }
    }
    out
}

impl Integrator for Projective {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::ProjectiveDynamics
    }

    fn step(&mut self, sys: &System, state: &mut State, h: f64) -> Result<IntegratorStats, StepError> {
        let mut stats = IntegratorStats {
            accepted_steps: 1,
            force_evals: 1,
            ..IntegratorStats::default()
        };
        stats.factorizations += self.prepare(sys, h).map_err(|e| e.with_work(stats))?;
        sys.force_except(state.t, &state.x, &state.v, &self.skip, &mut self.f);
        let mut f = std::mem::take(&mut self.f);
        self.add_damping(sys, &state.x, &state.v, &mut f);
        self.x0.copy_from_slice(&state.x);
        // y = x0 + h v0 + h^2 W f: the inertial target (and the known particles' end positions)
        for (((v1, v), fi), im) in self.v1.iter_mut().zip(&state.v).zip(&f).zip(&sys.mass.inv_m) {
            *v1 = v + h * im * fi;
        }
        self.f = f;
        sys.layout.advance(&mut state.x, &self.v1, h);
        self.copy_positions(&mut state.x, false);
        self.prepare_rhs(sys);
        let rho = self.settings.chebyshev;
        let mut omega = 1.0;
        for k in 0..self.settings.iterations {
            if rho.is_some() {
                self.cur.copy_from_slice(&self.pos);
            }
            let r = self.iterate();
            stats.newton_iterations += 1;
            stats.linear_solves += self.coords.dim();
            r.map_err(|e| e.with_work(stats))?;
            if let Some(rho) = rho {
                omega = chebyshev_omega(k, rho, omega);
                if k > 0 {
                    // x_k+1 = omega (x^_k+1 - x_k-1) + x_k-1
                    for (xi, pi) in self.pos.iter_mut().zip(&self.prev) {
                        for a in 0..3 {
                            xi[a] = omega * (xi[a] - pi[a]) + pi[a];
                        }
                    }
                }
                std::mem::swap(&mut self.prev, &mut self.cur);
            }
        }
        self.copy_positions(&mut state.x, true);
        sys.layout.difference(&state.x, &self.x0, h, &mut state.v);
        // a coordinate no force moves (zero inverse mass) keeps its velocity `v1 = v0`, not the
        // rounding of `(x - x0) / h`
        for ((v, v1), im) in state.v.iter_mut().zip(&self.v1).zip(&sys.mass.inv_m) {
            if *im == 0.0 {
                *v = *v1;
            }
        }
        state.t += h;
        if !state.x.iter().chain(&state.v).all(|q| q.is_finite()) {
            return Err(StepError::NonFinite.with_work(stats));
        }
        Ok(stats)
    }
}
