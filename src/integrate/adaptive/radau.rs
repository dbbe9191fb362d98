//! `radau5`: the three-stage Radau IIA method of order 5 with its simplified Newton iteration in
//! transformed variables, step control and dense output, after Hairer & Wanner's RADAU5 code
//! ("Solving Ordinary Differential Equations II", 2nd ed., IV.8; the constants as in scipy's
//! `solve_ivp(method="Radau")`).
//!
//! Method. On the first-order form `y = (x, v)`, `y' = F(t, y) = (v, M^-1 f(t, x, v))`, the stage
//! increments `Z_i = Y_i - y0` solve `Z = h (A (x) I) F(Z)` with `c = ((4 - sqrt6)/10,
//! (4 + sqrt6)/10, 1)`; the step is `y1 = y0 + Z_3` (stiffly accurate, L-stable, order 5, stage
//! order 3). For the mechanical system this is exactly: stage velocities `V_i = v0 + Z^v_i`,
//! positions `X_i = x0 + h sum_j a_ij V_j`, `M (V_i - v0) = h sum_j a_ij f(X_j, V_j)`.
//!
//! Newton. The simplified Newton matrix `I - h A (x) J` with `J = [[0, I], [W K, W D]]` (`D = dfdv`,
//! `K = dfdx` at the step start, `W = M^-1`) is decoupled by `A^-1 = T Lambda T^-1` (one real
//! eigenvalue `g`, a complex pair `a -+ i b`): the transformed increments `W = (T^-1 (x) I) Z` solve,
//! per eigenvalue `mu` (`g` and the complex `a - i b`), `(mu/h - J) dW = r`. With `s = h/mu` each such
//! first-order system reduces to one system of the velocity size:
//!
//! ```text
//! (s^-1 I - J) (dx, dv) = (rx, rv)  <=>  (M - s D - s^2 K) dv = s M rv + s^2 K rx,
//!                                        dx = s (rx + dv)
//! ```
//! (on fixed coordinates `dv = s rv`): one real symmetric matrix `M - (h/g) D - (h/g)^2 K` (SPD
//! when `D` and `K` are negative semidefinite, the projected stiffness) and one complex symmetric
//! one, `M - s D - s^2 K` with `s = h/(a - i b)`. The real one goes through the sparse Cholesky
//! ([`DirectSolver`]), the complex one through faer's complex sparse LU (simplicial, its symbolic
//! analysis done once, its numeric values in preallocated storage). `D` and `K` are kept on the
//! implicit matrix's pattern ([`ImplicitMatrix::assemble_parts`]), so a new `h` refactors without
//! evaluating the Jacobian again. Newton stops as in scipy: at most 6 iterations, the rate
//! `theta = |dW_k| / |dW_k-1|`, converged when `theta/(1 - theta) |dW| < tol_N`, divergent when
//! `theta >= 1` or the predicted error after the remaining iterations exceeds `tol_N`, with
//! `tol_N = max(10 eps / rtol, min(0.03, sqrt(rtol)))` in the weighted RMS norm. The start is the
//! last step's collocation polynomial extrapolated to the new stages.
//!
//! Reuse (RADAU5). The Jacobian is evaluated at the step start only when the last step's Newton was
//! slow (more than 2 iterations with `theta > 1e-3`), at a reset, or after a Newton failure with a
//! stale Jacobian (which first retries at the same `h` with a fresh one; a second failure returns
//! the error and the driver retries at `h/4`). The factorizations are redone only when `h` changes:
//! a proposed step within `[1, 1.2] h` keeps `h` (and the factorizations) unless the Jacobian is
//! renewed.
//!
//! Error estimate (RADAU5, scipy): `err = (g/h I - J)^-1 (F(t0, y0) + sum_i e_i Z_i / h)` with
//! `e = (-13 - 7 sqrt6, -13 + 7 sqrt6, -1)/3`: one more solve with the real matrix through the
//! reduction above; after a rejection (or on the first step) an error above 1 is refined once by
//! `err = (g/h I - J)^-1 (F(t0, y0 + err) + sum_i e_i Z_i / h)`. Its order is 3 (`err = O(h^4)`).
//!
//! Step control: Gustafsson's predictive controller as RADAU5, `h_new = h fac min(1, (h/h_old)
//! (err_old/err)^(1/4)) err^(-1/4)` with `fac = 0.9 (2 n_max + 1)/(2 n_max + n_newton)`, the growth
//! at most 10, after a rejection `h fac err^(-1/4)` (at least `h/5`) and no growth on the next step.
//! Two Newton-side limits on growth (not in RADAU5; they cut P2's Newton failures from 1890 to 82):
//! no growth past the step where the Newton rate, taken as growing like `h^2`, would reach 0.2,
//! and after a Newton failure at `h_f` (the driver retries at `h_f/4`) no proposal above `0.7 h_f`,
//! a bound relaxed by 3% per accepted step.
//!
//! Dense output: the collocation polynomial through `y0` and the three stages, cubic in
//! `s = (t - t0)/h`: `y(t0 + s h) = y0 + sum_k q_k s^k`, `q = Z^T P`.
//!
//! With hard constraints kept by the KKT system (`auto`, `multipliers`, `kkt`), the stages solve
//! the index-2 DAE `x' = v`, `M v' = f + J^T lambda`, `0 = J(x) v` (the velocity-level rows; Hairer &
//! Wanner II, VII.8 treat it as `B y' = F(y)` with `B = diag(I, I, 0)`): the multipliers `lambda` are
//! part of the first-order vector, and each transformed system gains the border
//! `[[M - s D - s^2 K, J^T], [J, -eps I]] (dv, nu) = (s M rv + s^2 K rx, -rl)`, `dlambda = -nu / s`,
//! with `J` at the step start (simplified Newton). The real one is factored by the quasi-definite
//! LDL^T of `crate::linalg::kkt`, the complex one by the same complex sparse LU on the bordered
//! pattern (`KktMatrix::fill_values`). The rows have no mass, so `B` zeroes their part of the
//! residual and of the error estimate's `sum e_i Z_i / h`; the multipliers are left out of the
//! Newton and error norms (index-2 variables; the positions and velocities carry the error). A reset
//! starts from the acceleration-level multipliers (`J W J^T lambda = -Jdot v - J W f`), so that
//! `F(t0, y0)` is the constrained motion's. The rows hold at every stage (stiffly accurate: at the
//! step's end) to Newton's tolerance; positions drift only as the index-2 solution does (rod pendulum
//! at tol 1e-8: 1.6e-9 m after one period). `projection` still projects after each output step.
//!
//! Rigid bodies: `y`'s position part `xi` has one entry per velocity coordinate ([`chart`]): a
//! particle's, a centre's or a 2D angle's coordinate itself, and on a 3D body's rotation the chart
//! coordinate `theta` at the step's start (`R = R0 exp([theta]x)`, zero at the current point).
//! The stage increments live in that tangent space, `X_i = x0 (+) Z^x_i`, and the rotation's
//! first-order equation is `theta' = dexp^-1_theta(Omega)` in closed form ([`chart::rate`]),
//! so the collocation solution is the one of a smooth ODE in a vector space and keeps order 5.
//! The simplified Newton's `J` leaves out `dexp^-1`'s departure from the identity (`O(|theta|)`:
//! only the iteration's rate feels it). Each accepted step moves the chart to its end.
//!
//! Scope: the linear solves are always direct (`--solver cg` is not used: the complex system is
//! not symmetric positive definite).

use super::chart::{self, log_at};
use super::control::ErrorWeights;
use super::{AdaptiveMethod, Tolerance};
use crate::constraint::rows::{border_rows, Multipliers};
use crate::constraint::{ConstraintError, RowValues};
use crate::integrate::{IntegratorInfo, IntegratorKind, IntegratorStats, Options, StepError};
use crate::linalg::{DirectSolver, ImplicitMatrix, KktMatrix, LinalgError, SolverSettings};
use crate::model::Stiffness;
use crate::system::System;
use faer::c64;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, LuRef, LuSymbolicParams, NumericLu, SymbolicLu};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::SparseColMat;
use faer::{ColMut, Conj, Par};

/// The declared properties of `radau5`.
pub const RADAU5: IntegratorInfo = IntegratorInfo {
    name: "radau5",
    order: 5,
    implicit: true,
    symplectic: false,
    stability: "L-stable",
    adaptive: true,
    summary:
        "adaptive Radau IIA order 5 (RADAU5: simplified Newton in transformed variables, --rtol, --atol)",
    position_weight: 0.5,
    projection_inside: false,
};

/// The nodes `c_i`.
const C: [f64; 3] = [0.15505102572168222, 0.6449489742783178, 1.0];
/// The error weights `e_i` (divided by `g`, as in scipy).
const E: [f64; 3] = [-10.048809399827414, 1.382142733160748, -1.0 / 3.0];
/// The real eigenvalue `g` of `A^-1`.
const MU_REAL: f64 = 3.637834252744496;
/// The complex eigenvalue `a - i b` of `A^-1`.
const MU_COMPLEX: (f64, f64) = (2.6810828736277523, -3.050430199247411);
/// `T` (columns: eigenvectors of `A^-1`), with the digits of RADAU5 and scipy.
#[allow(clippy::excessive_precision)]
const T: [[f64; 3]; 3] = [
    [0.09443876248897524, -0.14125529502095421, 0.03002919410514742],
    [0.25021312296533332, 0.20412935229379994, -0.38294211275726192],
    [1.0, 1.0, 0.0],
];
/// `T^-1`.
#[allow(clippy::excessive_precision)]
const TI: [[f64; 3]; 3] = [
    [4.17871859155190428, 0.32768282076106237, 0.52337644549944951],
    [-4.17871859155190428, -0.32768282076106237, 0.47662355450055044],
    [0.50287263494578682, -2.57192694985560522, 0.59603920482822492],
];
/// The dense output: `q = Z^T P`.
const P: [[f64; 3]; 3] = [
    [10.048809399827414, -25.62959144707664, 15.580782047249224],
    [-1.382142733160748, 10.296258113743303, -8.914115380582556],
    [1.0 / 3.0, -8.0 / 3.0, 10.0 / 3.0],
];
/// Newton iteration limit.
const NEWTON_MAXITER: usize = 6;
/// Slowest Newton rate at which the Jacobian is kept.
const THETA_KEEP: f64 = 1e-3;
/// The Newton rate the step may grow to (see [`Radau5::propose`]).
const THETA_GROW: f64 = 0.2;

/// The two transformed linear systems on the implicit matrix's pattern.
struct Systems {
    /// the pattern, and the real matrix's values
    mat: ImplicitMatrix,
    mode: Stiffness,
    /// `M`, `dfdv`, `dfdx` on the pattern
    m: Vec<f64>,
    d: Vec<f64>,
    k: Vec<f64>,
    real: DirectSolver,
    cmat: SparseColMat<usize, c64>,
    lu_sym: SymbolicLu<usize>,
    lu: NumericLu<usize, c64>,
    mem: MemBuffer,
    /// the step of the current factorizations
    h: Option<f64>,
    /// free scratch: real right side, `K w` (two), complex right side
    b: Vec<f64>,
    kw: Vec<f64>,
    kw2: Vec<f64>,
    g: Vec<f64>,
    cb: Vec<c64>,
    /// the hard constraints' rows when they are kept by the KKT system
    border: Option<Border>,
}

/// The constraint rows bordering both systems (`--constraints kkt`): the real bordered matrix
/// ([`KktMatrix`]: LDL^T, quasi-definite), the rows' Jacobian `J` at the step start, and the
/// complex matrix's values on the bordered pattern before they go to the LU.
struct Border {
    kkt: KktMatrix,
    vals: RowValues,
    /// the complex `M - s D - s^2 K` on the implicit matrix's pattern
    ca: Vec<c64>,
    /// real right side / solution of the bordered system (free coordinates, then the rows)
    z: Vec<f64>,
}

impl Systems {
    fn new(sys: &System, opts: &Options, kkt: bool) -> Result<Self, LinalgError> {
        let mat = ImplicitMatrix::new(sys, opts.stiffness)?;
        let settings = SolverSettings {
            refactor_every: 1,
            ..opts.solver
        };
        let real = DirectSolver::with_settings(&mat, &settings)?;
        let nnz = mat.a.val().len();
        let border = if kkt {
            let kkt = KktMatrix::new(&mat, &border_rows(&sys.constraints))?;
            Some(Border {
                z: vec![0.0; kkt.size()],
                kkt,
                vals: sys.constraints.values(),
                ca: vec![c64::new(0.0, 0.0); nnz],
            })
        } else {
            None
        };
        // the complex system: on the bordered pattern with rows, on the implicit matrix's without
        let pattern = match &border {
            Some(b) => b.kkt.k.symbolic().to_owned(),
            None => mat.a.symbolic().to_owned(),
        }
        .map_err(build)?;
        let (n, nc) = (mat.n(), pattern.nrows());
        let cnnz = pattern.compute_nnz();
        let cmat = SparseColMat::new(pattern, vec![c64::new(0.0, 0.0); cnnz]);
        let params = LuSymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SIMPLICIAL,
            ..Default::default()
        };
        let lu_sym = factorize_symbolic_lu(cmat.symbolic(), params).map_err(build)?;
        let req = StackReq::any_of(&[
            lu_sym.factorize_numeric_lu_scratch::<c64>(Par::Seq, Default::default()),
            lu_sym.solve_in_place_scratch::<c64>(1, Par::Seq),
        ]);
        Ok(Systems {
            mat,
            mode: opts.stiffness,
            m: vec![0.0; nnz],
            d: vec![0.0; nnz],
            k: vec![0.0; nnz],
            real,
            cmat,
            lu_sym,
            lu: NumericLu::new(),
            mem: MemBuffer::try_new(req).map_err(build)?,
            h: None,
            b: vec![0.0; n],
            kw: vec![0.0; n],
            kw2: vec![0.0; n],
            g: vec![0.0; n],
            cb: vec![c64::new(0.0, 0.0); nc],
            border,
        })
    }

    /// Evaluates `D` and `K` at `(t, x, v)`; the factorizations are then out of date.
    fn jacobian(&mut self, sys: &System, t: f64, x: &[f64], v: &[f64], stats: &mut IntegratorStats) {
        self.mat
            .assemble_parts(sys, t, x, v, self.mode, &mut self.m, &mut self.d, &mut self.k);
        if let Some(b) = &mut self.border {
            sys.constraints.eval(x, None, &mut b.vals);
        }
        stats.jacobian_evals += 1;
        self.h = None;
    }

    /// Factorizes the real and the complex matrix for the step `h` (one setup).
    fn factor(&mut self, sys: &System, h: f64, stats: &mut IntegratorStats) -> Result<(), LinalgError> {
        self.h = None;
        stats.factorizations += 1;
        let s = h / MU_REAL;
        for (a, ((m, d), k)) in self
            .mat
            .a
            .val_mut()
            .iter_mut()
            .zip(self.m.iter().zip(&self.d).zip(&self.k))
        {
            *a = m - s * d - s * s * k;
        }
        let pivots = match &mut self.border {
            Some(b) => {
                b.kkt.fill(&self.mat, &b.vals.jac, &sys.mass.inv_m, None, None);
                b.kkt.factor()?;
                b.kkt.pivot_ratio()
            }
            None => {
                self.real.factor(&self.mat)?;
                self.real.pivot_ratio()
            }
        };
        if let Some(c) = pivots {
            stats.condition_estimate = stats.condition_estimate.max(c);
        }
        let s = c64::new(h, 0.0) / c64::new(MU_COMPLEX.0, MU_COMPLEX.1);
        let s2 = s * s;
        let out = match &mut self.border {
            Some(b) => &mut b.ca[..],
            None => self.cmat.val_mut(),
        };
        for (a, ((m, d), k)) in out.iter_mut().zip(self.m.iter().zip(&self.d).zip(&self.k)) {
            *a = c64::new(*m, 0.0) - s * d - s2 * k;
        }
        if let Some(b) = &self.border {
            b.kkt.fill_values(&b.ca, &b.vals.jac, self.cmat.val_mut());
        }
        self.lu_sym
            .factorize_numeric_lu(
                &mut self.lu,
                self.cmat.as_ref(),
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            )
            .map_err(|e| LinalgError::Factorization(format!("complex LU: {e:?}")))?;
        self.h = Some(h);
        Ok(())
    }

    /// `y = K w` on free vectors.
    fn mul_k(&self, w: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|e| *e = 0.0);
        let sym = self.mat.a.symbolic();
        let (cp, ri) = (sym.col_ptr(), sym.row_idx());
        for (j, &wj) in w.iter().enumerate() {
            if wj != 0.0 {
                for p in cp[j]..cp[j + 1] {
                    y[ri[p]] += self.k[p] * wj;
                }
            }
        }
    }

    /// Solves `(g/h B - J) (dx, dv, dl) = (rx, rv, rl)` (full vectors; `rl`, `dl` the rows',
    /// empty without them) with the real factorization.
    #[allow(clippy::too_many_arguments)]
    fn solve_real(
        &mut self,
        sys: &System,
        h: f64,
        [rx, rv, rl]: [&[f64]; 3],
        [dx, dv, dl]: [&mut [f64]; 3],
        stats: &mut IntegratorStats,
    ) -> Result<(), LinalgError> {
        let s = h / MU_REAL;
        self.mat.gather(rx, &mut self.g);
        let mut kw = std::mem::take(&mut self.kw);
        self.mul_k(&self.g, &mut kw);
        for (i, &dof) in self.mat.dof_of.iter().enumerate() {
            self.b[i] = s * sys.mass.m[dof] * rv[dof] + s * s * kw[i];
        }
        self.kw = kw;
        match &mut self.border {
            Some(bd) => {
                // the rows `J dv = -rl` bordered by `nu = -s dl`
                let nf = self.b.len();
                bd.z[..nf].copy_from_slice(&self.b);
                for (z, r) in bd.z[nf..].iter_mut().zip(rl) {
                    *z = -r;
                }
                bd.kkt.solve(&mut bd.z)?;
                self.b.copy_from_slice(&bd.z[..nf]);
                for (d, z) in dl.iter_mut().zip(&bd.z[nf..]) {
                    *d = -z / s;
                }
            }
            None => self.real.solve(&self.mat, &mut self.b)?,
        }
        stats.linear_solves += 1;
        for (o, r) in dv.iter_mut().zip(rv) {
            *o = s * r;
        }
        for (i, &dof) in self.mat.dof_of.iter().enumerate() {
            dv[dof] = self.b[i];
        }
        for ((o, r), d) in dx.iter_mut().zip(rx).zip(dv.iter()) {
            *o = s * (r + d);
        }
        Ok(())
    }

    /// Solves `(mu/h I - J) d = r` for the complex eigenvalue `mu = a - i b`, the real and
    /// imaginary parts of `r = (rx, rv)` and `d = (dx, dv)` as separate full vectors.
    fn solve_complex(
        &mut self,
        sys: &System,
        h: f64,
        r: [&[f64]; 6],
        d: [&mut [f64]; 6],
        stats: &mut IntegratorStats,
    ) {
        let [rxr, rxi, rvr, rvi, rlr, rli] = r;
        let s = c64::new(h, 0.0) / c64::new(MU_COMPLEX.0, MU_COMPLEX.1);
        let s2 = s * s;
        let (mut kw, mut kw2) = (std::mem::take(&mut self.kw), std::mem::take(&mut self.kw2));
        self.mat.gather(rxr, &mut self.g);
        self.mul_k(&self.g, &mut kw);
        self.mat.gather(rxi, &mut self.g);
        self.mul_k(&self.g, &mut kw2);
        for (i, &dof) in self.mat.dof_of.iter().enumerate() {
            let m = sys.mass.m[dof];
            self.cb[i] = s * c64::new(m * rvr[dof], m * rvi[dof]) + s2 * c64::new(kw[i], kw2[i]);
        }
        self.kw = kw;
        self.kw2 = kw2;
        let nf = self.mat.n();
        if let Some(bd) = &self.border {
            for r in 0..rlr.len() {
                let inert = bd.kkt.inert[r];
                self.cb[nf + r] = if inert {
                    c64::new(0.0, 0.0)
                } else {
                    -c64::new(rlr[r], rli[r])
                };
            }
        }
        LuRef::new_unchecked(&self.lu_sym, &self.lu).solve_in_place_with_conj(
            Conj::No,
            ColMut::from_slice_mut(&mut self.cb).as_mat_mut(),
            Par::Seq,
            MemStack::new(&mut self.mem),
        );
        stats.linear_solves += 1;
        let [dxr, dxi, dvr, dvi, dlr, dli] = d;
        for r in 0..dlr.len() {
            let z = -self.cb[nf + r] / s;
            dlr[r] = z.re;
            dli[r] = z.im;
        }
        for j in 0..rvr.len() {
            let z = s * c64::new(rvr[j], rvi[j]);
            dvr[j] = z.re;
            dvi[j] = z.im;
        }
        for (i, &dof) in self.mat.dof_of.iter().enumerate() {
            dvr[dof] = self.cb[i].re;
            dvi[dof] = self.cb[i].im;
        }
        for j in 0..rxr.len() {
            let z = s * c64::new(rxr[j] + dvr[j], rxi[j] + dvi[j]);
            dxr[j] = z.re;
            dxi[j] = z.im;
        }
    }
}

/// A first-order vector's `x`, `v` and rows' parts (`n`, `n`, the rest).
fn split3(y: &[f64], n: usize) -> [&[f64]; 3] {
    let (x, rest) = y.split_at(n);
    let (v, l) = rest.split_at(n);
    [x, v, l]
}

/// [`split3`] of a mutable vector.
fn split3_mut(y: &mut [f64], n: usize) -> [&mut [f64]; 3] {
    let (x, rest) = y.split_at_mut(n);
    let (v, l) = rest.split_at_mut(n);
    [x, v, l]
}

fn build<E: std::fmt::Debug>(e: E) -> LinalgError {
    LinalgError::Build(format!("radau5 complex system: {e:?}"))
}

/// A first-order vector `(x, v, lambda)` of the three stages (`x` first, then `v`, `n` each,
/// then the `m` multipliers when the hard constraints are kept by the KKT system).
type StageVectors = [Vec<f64>; 3];

/// The Radau IIA method of order 5.
pub struct Radau5 {
    n: usize,
    /// constraint rows in the stages (zero without KKT)
    m: usize,
    /// the rows at a stage, and the consistent multipliers of a reset
    rows: RowValues,
    mult: Option<Multipliers>,
    weights: ErrorWeights,
    lin: Systems,
    /// the current point, and `F` there (`y = (xi, v, lambda)`; `x` the positions, the chart's
    /// base)
    t: f64,
    x: Vec<f64>,
    y: Vec<f64>,
    f0: Vec<f64>,
    f0_valid: bool,
    /// the attempted step and its end
    h_try: f64,
    x1: Vec<f64>,
    y1: Vec<f64>,
    /// the velocity offsets of the 3D rotations and the position offsets of their quaternions
    rot: Vec<usize>,
    rot_q: Vec<usize>,
    /// stage increments `Z`, transformed `W`, stage derivatives `F`
    z: StageVectors,
    w: StageVectors,
    f: StageVectors,
    /// Newton scratch: real residual and increment, complex residual and increment (re, im)
    r: [Vec<f64>; 3],
    dw: [Vec<f64>; 3],
    /// stage state and force scratch
    xs: Vec<f64>,
    vs: Vec<f64>,
    fb: Vec<f64>,
    /// the dense output of the last accepted step: start, step, start point, `q`
    dense_t: f64,
    dense_h: f64,
    dense_x: Vec<f64>,
    dense_y: Vec<f64>,
    q: StageVectors,
    have_dense: bool,
    /// the Jacobian is at the current point / must be renewed before the next attempt
    jac_current: bool,
    jac_stale: bool,
    /// the last Newton solve: iterations and rate (0 when it took one iteration)
    n_iter: usize,
    rate: f64,
    /// control memory: the last accepted step and its error; first step; last attempt rejected
    h_acc: Option<f64>,
    err_acc: f64,
    first: bool,
    rejected: bool,
    /// the largest step the controller proposes after a Newton failure (relaxed each step)
    h_cap: f64,
    /// the options and the system's `pattern_epoch` the systems were built with (a changed
    /// coupled set builds them again)
    opts: Options,
    epoch: u64,
}

impl Radau5 {
    /// Builds the method for `sys`: the pattern, the symbolic factorizations and all scratch.
    pub fn new(sys: &System, opts: &Options, kkt: bool) -> Result<Self, StepError> {
        let layout = &sys.layout;
        let nxw = layout.nx();
        let kkt = kkt && !sys.constraints.is_empty();
        let (n, m) = (sys.nv(), if kkt { sys.constraints.n_rows() } else { 0 });
        let mult = if kkt {
            let set = &sys.constraints;
            Some(Multipliers::new(set, &sys.mass.inv_m).map_err(ConstraintError::from)?)
        } else {
            None
        };
        let v2 = || vec![0.0; 2 * n + m];
        let st = || [v2(), v2(), v2()];
        Ok(Radau5 {
            n,
            m,
            rows: sys.constraints.values(),
            mult,
            weights: ErrorWeights::new(layout),
            lin: Systems::new(sys, opts, kkt)?,
            t: 0.0,
            x: vec![0.0; nxw],
            y: v2(),
            f0: v2(),
            f0_valid: false,
            h_try: 0.0,
            x1: vec![0.0; nxw],
            y1: v2(),
            rot: chart::rotations(layout),
            rot_q: (0..layout.n_bodies())
                .filter(|&b| layout.kind(b) == crate::state::BodyKind::Rigid)
                .map(|b| layout.x_offset(b) + 3)
                .collect(),
            z: st(),
            w: st(),
            f: st(),
            r: st(),
            dw: st(),
            xs: vec![0.0; nxw],
            vs: vec![0.0; n],
            fb: vec![0.0; n],
            dense_t: 0.0,
            dense_h: 0.0,
            dense_x: vec![0.0; nxw],
            dense_y: v2(),
            q: st(),
            have_dense: false,
            jac_current: false,
            jac_stale: true,
            n_iter: 0,
            rate: 0.0,
            h_acc: None,
            err_acc: 1.0,
            first: true,
            rejected: false,
            h_cap: f64::INFINITY,
            opts: *opts,
            epoch: sys.pattern_epoch(),
        })
    }

    /// `out = F(t, y0 + dy)` (first-order), one force evaluation: `(v, M^-1 (f + J^T lambda),
    /// J v)` with rows, the last part the algebraic equations `0 = J(x) v`.
    fn eval(
        &mut self,
        sys: &System,
        t: f64,
        dy: Option<&[f64]>,
        out: &mut [f64],
        stats: &mut IntegratorStats,
    ) {
        let n = self.n;
        self.xs.copy_from_slice(&self.x);
        self.vs.copy_from_slice(&self.y[n..2 * n]);
        if let Some(dy) = dy {
            sys.layout.advance(&mut self.xs, &dy[..n], 1.0);
            for (v, d) in self.vs.iter_mut().zip(&dy[n..2 * n]) {
                *v += d;
            }
        }
        sys.force(t, &self.xs, &self.vs, &mut self.fb);
        stats.force_evals += 1;
        if self.m > 0 {
            let set = &sys.constraints;
            set.eval(&self.xs, Some(&self.vs), &mut self.rows);
            let l = &mut out[2 * n..];
            l.copy_from_slice(&self.y[2 * n..]);
            if let Some(dy) = dy {
                l.iter_mut().zip(&dy[2 * n..]).for_each(|(a, d)| *a += d);
            }
            set.add_jt(&self.rows, l, &mut self.fb);
            l.copy_from_slice(&self.rows.cdot);
        }
        match dy {
            // the chart coordinates' rate, dexp^-1 on the rotations (zero chart coordinate at
            // the base: the velocity itself)
            Some(dy) if !self.rot.is_empty() => chart::rate(&self.rot, &dy[..n], &self.vs, &mut out[..n]),
            _ => out[..n].copy_from_slice(&self.vs),
        }
        sys.mass.solve(&self.fb, &mut out[n..2 * n]);
    }

    /// The velocities of a reset made consistent with the rows, `J(x) v = 0` (the mass-metric
    /// projection `v <- v - W J^T (J W J^T)^-1 J v`, an inelastic impulse along the rows). The
    /// stages solve the index-2 DAE, whose solution has `J v = 0` from `t0` on: from an
    /// inconsistent start its velocity must jump within the first step, the multipliers grow as
    /// `1/h` and no step size meets the error test (a rod pendulum started with 0.7 m/s along
    /// its rod: 221 steps and 12 rejections for two output steps alone, and beside a pinned
    /// stiff cloth a step collapsing to 1e-9 s). The projection is that jump's limit `h -> 0`;
    /// a state already consistent is left as it is (to round-off).
    fn consistent_velocities(&mut self, sys: &System) {
        let n = self.n;
        let Some(mult) = &mut self.mult else { return };
        let (x, v) = (&self.x[..], &mut self.y[n..2 * n]);
        // a failed solve (degenerate rows) leaves the velocities as they were
        let _ = mult.project_velocity(&sys.constraints, &sys.mass.inv_m, x, v);
    }

    /// The multipliers of a reset: the acceleration-level ones at the current point (Witkin's
    /// `J W J^T lambda = -Jdot v - J W f`), so that `F(t0, y0)` of the first error estimate is the
    /// constrained motion's (zero when that solve fails: the stages do not depend on them).
    fn consistent_multipliers(&mut self, sys: &System, t: f64) {
        let n = self.n;
        let Some(mult) = &mut self.mult else { return };
        let (x, v) = (&self.x[..], &self.y[n..2 * n]);
        sys.force(t, x, v, &mut self.fb);
        let ok = mult
            .add_force(&sys.constraints, &sys.mass.inv_m, x, v, &mut self.fb, 0.0, 0.0)
            .is_ok();
        let l = &mut self.y[2 * n..];
        if ok && mult.lambda.iter().all(|e| e.is_finite()) {
            l.copy_from_slice(&mult.lambda);
        } else {
            l.iter_mut().for_each(|e| *e = 0.0);
        }
    }

    /// The weighted RMS norm of a first-order vector `e` between the current point and the
    /// point of positions `x1` and first-order vector `y1`.
    fn norm(&self, tol: &Tolerance, e: &[f64], x1: &[f64], y1: &[f64]) -> f64 {
        let n = self.n;
        let (y0, v1) = (&self.y, &y1[n..2 * n]);
        self.weights
            .norm(tol, &e[..n], &e[n..2 * n], &self.x, x1, &y0[n..2 * n], v1)
    }

    /// The Newton start: the last collocation polynomial extrapolated to the stages, or zero.
    fn guess(&mut self, h: f64) {
        for i in 0..3 {
            if self.have_dense {
                let s = (self.t + C[i] * h - self.dense_t) / self.dense_h;
                for j in 0..self.y.len() {
                    let p = self.dense_y[j] + s * (self.q[0][j] + s * (self.q[1][j] + s * self.q[2][j]));
                    self.z[i][j] = p - self.y[j];
                }
            } else {
                self.z[i].iter_mut().for_each(|e| *e = 0.0);
            }
        }
        if self.have_dense {
            self.guess_rotations(h);
        }
        for i in 0..3 {
            for j in 0..self.y.len() {
                self.w[i][j] = TI[i][0] * self.z[0][j] + TI[i][1] * self.z[1][j] + TI[i][2] * self.z[2][j];
            }
        }
    }

    /// The Newton start's rotations: the last collocation polynomial's orientations at the new
    /// stages (in the last step's chart) taken to the current chart.
    fn guess_rotations(&mut self, h: f64) {
        for i in 0..3 {
            let s = (self.t + C[i] * h - self.dense_t) / self.dense_h;
            for (&o, &xq) in self.rot.iter().zip(&self.rot_q) {
                let mut th = [0.0; 3];
                for (a, t) in th.iter_mut().enumerate() {
                    let j = o + a;
                    *t = s * (self.q[0][j] + s * (self.q[1][j] + s * self.q[2][j]));
                }
                let r = crate::state::quaternion(&self.dense_x[xq..xq + 4])
                    * nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::from(th));
                let z = log_at(&self.x[xq..xq + 4], &[r.w, r.i, r.j, r.k]);
                self.z[i][o..o + 3].copy_from_slice(&z);
            }
        }
        for i in 0..3 {
            for &o in &self.rot {
                for j in o..o + 3 {
                    self.w[i][j] =
                        TI[i][0] * self.z[0][j] + TI[i][1] * self.z[1][j] + TI[i][2] * self.z[2][j];
                }
            }
        }
    }

    /// One Newton iteration's increment `dW` from the stage derivatives (in `self.dw`); returns
    /// its weighted norm.
    fn increment(
        &mut self,
        sys: &System,
        h: f64,
        tol: &Tolerance,
        stats: &mut IntegratorStats,
    ) -> Result<f64, StepError> {
        let n = self.n;
        let (mr, (mcr, mci)) = (MU_REAL / h, (MU_COMPLEX.0 / h, MU_COMPLEX.1 / h));
        for j in 0..self.y.len() {
            let f = [self.f[0][j], self.f[1][j], self.f[2][j]];
            let tf = |row: &[f64; 3]| row[0] * f[0] + row[1] * f[1] + row[2] * f[2];
            // the rows' algebraic equations have no mass (`B = diag(I, I, 0)`)
            let (w0, w1, w2) = if j < 2 * n {
                (self.w[0][j], self.w[1][j], self.w[2][j])
            } else {
                (0.0, 0.0, 0.0)
            };
            self.r[0][j] = tf(&TI[0]) - mr * w0;
            // (mcr + i mci) (w1 + i w2)
            self.r[1][j] = tf(&TI[1]) - (mcr * w1 - mci * w2);
            self.r[2][j] = tf(&TI[2]) - (mci * w1 + mcr * w2);
        }
        let [d0, d1, d2] = &mut self.dw;
        let r0 = &self.r[0];
        self.lin
            .solve_real(sys, h, split3(r0, n), split3_mut(d0, n), stats)?;
        let ([r1x, r1v, r1l], [r2x, r2v, r2l]) = (split3(&self.r[1], n), split3(&self.r[2], n));
        let ([d1x, d1v, d1l], [d2x, d2v, d2l]) = (split3_mut(d1, n), split3_mut(d2, n));
        self.lin.solve_complex(
            sys,
            h,
            [r1x, r2x, r1v, r2v, r1l, r2l],
            [d1x, d2x, d1v, d2v, d1l, d2l],
            stats,
        );
        let mut sum = 0.0;
        for i in 0..3 {
            sum += self.norm(tol, &self.dw[i], &self.x, &self.y).powi(2);
        }
        let norm = (sum / 3.0).sqrt();
        if norm.is_finite() {
            Ok(norm)
        } else {
            Err(StepError::NonFinite)
        }
    }

    /// `W += dW`, and the stage increments `Z = T W`.
    fn add_increment(&mut self) {
        for i in 0..3 {
            for (w, d) in self.w[i].iter_mut().zip(&self.dw[i]) {
                *w += d;
            }
        }
        for i in 0..3 {
            for j in 0..self.y.len() {
                self.z[i][j] = T[i][0] * self.w[0][j] + T[i][1] * self.w[1][j] + T[i][2] * self.w[2][j];
            }
        }
    }

    /// The simplified Newton iteration on the collocation system (scipy's
    /// `solve_collocation_system`); leaves the stage increments in `z`.
    fn newton(
        &mut self,
        sys: &System,
        h: f64,
        tol: &Tolerance,
        stats: &mut IntegratorStats,
    ) -> Result<(), StepError> {
        let newton_tol = (10.0 * f64::EPSILON / tol.rtol).max(0.03f64.min(tol.rtol.sqrt()));
        self.guess(h);
        let mut old: Option<f64> = None;
        self.rate = 0.0;
        for k in 0..NEWTON_MAXITER {
            for i in 0..3 {
                let mut fi = std::mem::take(&mut self.f[i]);
                let zi = std::mem::take(&mut self.z[i]);
                self.eval(sys, self.t + C[i] * h, Some(&zi), &mut fi, stats);
                self.z[i] = zi;
                self.f[i] = fi;
            }
            stats.newton_iterations += 1;
            self.n_iter = k + 1;
            let norm = self.increment(sys, h, tol, stats)?;
            let rate = old.map(|o| norm / o);
            if let Some(r) = rate {
                self.rate = r;
                let diverging =
                    r >= 1.0 || r.powi((NEWTON_MAXITER - k) as i32) / (1.0 - r) * norm > newton_tol;
                // an increment a thousandth of Newton's tolerance has converged whatever the
                // rate: at round-off the ratio of two increments is noise (a hinged body at rest
                // gave 6e-19 after 4e-19 of the tolerance, a "divergence" at every step)
                if diverging && norm <= 1e-3 * newton_tol {
                    self.rate = 0.0;
                    self.add_increment();
                    return Ok(());
                }
                if diverging {
                    return Err(StepError::NewtonNotConverged {
                        iterations: k + 1,
                        residual: norm,
                    });
                }
            }
            self.add_increment();
            if norm == 0.0 || rate.is_some_and(|r| r / (1.0 - r) * norm < newton_tol) {
                return Ok(());
            }
            old = Some(norm);
        }
        Err(StepError::NewtonNotConverged {
            iterations: NEWTON_MAXITER,
            residual: old.unwrap_or(f64::NAN),
        })
    }

    /// The local error estimate of the converged step (its weighted norm).
    fn error(
        &mut self,
        sys: &System,
        h: f64,
        tol: &Tolerance,
        stats: &mut IntegratorStats,
    ) -> Result<f64, StepError> {
        let mut err = self.local_error(sys, h, None, tol, stats)?;
        if err > 1.0 && (self.first || self.rejected) {
            let e = std::mem::take(&mut self.dw[1]);
            let mut fe = std::mem::take(&mut self.r[1]);
            self.eval(sys, self.t, Some(&e), &mut fe, stats);
            self.dw[1] = e;
            err = self.local_error(sys, h, Some(&fe), tol, stats)?;
            self.r[1] = fe;
        }
        Ok(err)
    }

    /// `err = (g/h I - J)^-1 (F + sum e_i Z_i / h)` with `F = F(t0, y0)` or `f` (into `dw[1]`).
    fn local_error(
        &mut self,
        sys: &System,
        h: f64,
        f: Option<&[f64]>,
        tol: &Tolerance,
        stats: &mut IntegratorStats,
    ) -> Result<f64, StepError> {
        let n = self.n;
        let f0 = std::mem::take(&mut self.f0);
        let f = f.unwrap_or(&f0);
        for j in 0..self.y.len() {
            let ez = E[0] * self.z[0][j] + E[1] * self.z[1][j] + E[2] * self.z[2][j];
            // `B (sum e_i Z_i) / h`: none on the rows' algebraic equations
            self.r[0][j] = f[j] + if j < 2 * n { ez / h } else { 0.0 };
        }
        self.f0 = f0;
        self.lin.solve_real(
            sys,
            h,
            split3(&self.r[0], n),
            split3_mut(&mut self.dw[1], n),
            stats,
        )?;
        Ok(self.norm(tol, &self.dw[1], &self.x1, &self.y1))
    }
}

impl AdaptiveMethod for Radau5 {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::Radau5
    }

    fn error_order(&self) -> u32 {
        3
    }

    fn reset(&mut self, sys: &System, t: f64, x: &[f64], v: &[f64]) {
        let n = self.n;
        self.t = t;
        self.x.copy_from_slice(x);
        chart::to_chart(&sys.layout, x, &mut self.y[..n]);
        self.y[n..2 * n].copy_from_slice(v);
        self.consistent_velocities(sys);
        self.consistent_multipliers(sys, t);
        self.f0_valid = false;
        self.have_dense = false;
        self.jac_stale = true;
        self.jac_current = false;
        self.h_acc = None;
        self.err_acc = 1.0;
        self.first = true;
        self.rejected = false;
        self.h_cap = f64::INFINITY;
    }

    fn time(&self) -> f64 {
        self.t
    }

    fn attempt(
        &mut self,
        sys: &System,
        h: f64,
        tol: &Tolerance,
        stats: &mut IntegratorStats,
    ) -> Result<f64, StepError> {
        let n = self.n;
        sys.between_steps(self.t, &self.y[..n]);
        if sys.pattern_epoch() != self.epoch {
            // a changed coupled set (a pair list): new patterns and symbolic factorizations
            self.lin = Systems::new(sys, &self.opts, self.m > 0)?;
            self.epoch = sys.pattern_epoch();
            (self.jac_stale, self.jac_current) = (true, false);
            stats.pattern_rebuilds += 1;
        }
        if !self.f0_valid {
            let mut f0 = std::mem::take(&mut self.f0);
            self.eval(sys, self.t, None, &mut f0, stats);
            self.f0 = f0;
            self.f0_valid = true;
        }
        loop {
            if self.jac_stale {
                self.lin.jacobian(sys, self.t, &self.x, &self.y[n..2 * n], stats);
                self.jac_stale = false;
                self.jac_current = true;
            }
            if self.lin.h != Some(h) {
                self.lin
                    .factor(sys, h, stats)
                    .inspect_err(|_| stats.newton_failures += 1)?;
            }
            match self.newton(sys, h, tol, stats) {
                Ok(()) => break,
                Err(_) if !self.jac_current => self.jac_stale = true,
                Err(e) => {
                    stats.newton_failures += 1;
                    self.h_cap = 0.7 * h;
                    return Err(e);
                }
            }
        }
        self.h_try = h;
        for j in 0..self.y.len() {
            self.y1[j] = self.y[j] + self.z[2][j];
        }
        // the end's chart is centred on it: zero chart coordinates on the rotations
        for &o in &self.rot {
            self.y1[o..o + 3].iter_mut().for_each(|e| *e = 0.0);
        }
        self.x1.copy_from_slice(&self.x);
        sys.layout.advance(&mut self.x1, &self.z[2][..n], 1.0);
        self.error(sys, h, tol, stats)
    }

    fn accept(&mut self, _sys: &System) {
        let h = self.h_try;
        self.dense_t = self.t;
        self.dense_h = h;
        self.dense_x.copy_from_slice(&self.x);
        self.dense_y.copy_from_slice(&self.y);
        for k in 0..3 {
            for j in 0..self.y.len() {
                self.q[k][j] = self.z[0][j] * P[0][k] + self.z[1][j] * P[1][k] + self.z[2][j] * P[2][k];
            }
        }
        self.have_dense = true;
        self.t += h;
        self.x.copy_from_slice(&self.x1);
        self.y.copy_from_slice(&self.y1);
        self.f0_valid = false;
        self.jac_current = false;
        self.jac_stale = self.n_iter > 2 && self.rate > THETA_KEEP;
        self.first = false;
    }

    fn propose(&mut self, h: f64, err: f64, accepted: bool, _ctl: &mut super::control::PiController) -> f64 {
        let safety = 0.9 * (2 * NEWTON_MAXITER + 1) as f64 / (2 * NEWTON_MAXITER + self.n_iter) as f64;
        if !err.is_finite() {
            self.rejected = true;
            return 0.2 * h;
        }
        let err = err.max(1e-10);
        if !accepted {
            self.rejected = true;
            return h * (safety * err.powf(-0.25)).max(0.2);
        }
        let mult = self
            .h_acc
            .map_or(1.0, |ho| h / ho * (self.err_acc / err).powf(0.25));
        let mut fac = (safety * mult.min(1.0) * err.powf(-0.25)).clamp(0.2, 10.0);
        if self.rejected {
            fac = fac.min(1.0);
        }
        // the Newton rate grows like h^2 (the Jacobian's error enters as h^2 A^2 dK): no growth
        // past the step where it would reach THETA_GROW (a limit on growth only)
        if self.rate > 0.0 {
            fac = fac.min((THETA_GROW / self.rate).sqrt().max(1.0));
        }
        // and not past 0.7 of the last step whose Newton failed, a bound relaxed by 3% a step
        fac = fac.min((self.h_cap / h).max(1.0));
        self.h_cap *= 1.03;
        self.rejected = false;
        self.h_acc = Some(h);
        self.err_acc = err;
        if !self.jac_stale && (1.0..=1.2).contains(&fac) {
            h
        } else {
            h * fac
        }
    }

    fn interpolate(&self, sys: &System, t: f64, x: &mut [f64], v: &mut [f64]) {
        let n = self.n;
        let s = if self.dense_h > 0.0 {
            (t - self.dense_t) / self.dense_h
        } else {
            0.0
        };
        let p = |j: usize| self.dense_y[j] + s * (self.q[0][j] + s * (self.q[1][j] + s * self.q[2][j]));
        if !self.have_dense {
            x.copy_from_slice(&self.x);
            v.copy_from_slice(&self.y[n..2 * n]);
            return;
        }
        chart::from_chart(&sys.layout, &self.dense_x, p, x);
        for j in n..2 * n {
            v[j - n] = p(j);
        }
    }

    fn current(&self) -> (&[f64], &[f64]) {
        (&self.x, &self.y[self.n..2 * self.n])
    }
}
