//! The linear stability frontier: each fixed-step integrator applied to the linearization of a
//! scene, as a dense amplification matrix, and the largest step whose spectral radius is <= 1.
//!
//! # The linearization
//! At a state `(x0, v0)` (the experiment uses the scene's initial state: the runs start there, a
//! scene need not have an equilibrium, and on the chains of springs the stiffness that sets
//! `omega_max`, the axial `ks`, is the same at the equilibrium), with the exact stiffness
//! `K = -df/dx` (not the projected one) and the damping `D = -df/dv`, over the moving coordinates
//! only (fixed and prescribed ones removed), the motion near `(x0, v0)` obeys
//!
//! ```text
//! x'' = -M^-1 (K x + D v)     (constant forces, gravity, drop out of the amplification)
//! ```
//! In mass-weighted coordinates `q = M^1/2 x`: `q'' = A q + B q'` with `A = -M^-1/2 K M^-1/2`,
//! `B = -M^-1/2 D M^-1/2`. `omega_max` is the square root of the largest eigenvalue of the
//! symmetric part of `-A`. Hard constraints, contacts and rigid bodies (whose positions are not
//! their velocities' integrals) are not linearized: [`LinearError`] says so.
//!
//! # The amplification matrices
//! One step of each method on `y = (q, q')`, `y' = L y`, `L = [[0, I], [A, B]]`, is `y1 = G y0`:
//!
//! ```text
//! explicit-euler             G = I + hL
//! symplectic-euler           G = Drift(h) Kick(h)                kick v += h(Aq + Bv), then drift q += h v
//! velocity-verlet            G = Kick*(h/2) Drift(h) Kick(h/2)   Kick*: v1 = (I - h/2 B)^-1 (v + h/2 A q1)
//! rk4                        G = I + hL + (hL)^2/2 + (hL)^3/6 + (hL)^4/24
//! implicit-euler(-linearized) G = (I - hL)^-1                    (one Newton step is exact on a linear system)
//! implicit-midpoint          G = (I - hL/2)^-1 (I + hL/2)
//! bdf2                       [y2; y1] = [[4/3 P, -1/3 P], [I, 0]] [y1; y0],  P = (I - 2h/3 L)^-1
//! ```
//! (the last a two-step companion matrix). rk45 is adaptive: its step is not fixed, so it has no
//! fixed-step frontier ([`LinearError::Adaptive`]). The matrices are built in the scaled state
//! `z = (q, h q')`, where `hL` becomes `[[0, I], [h^2 A, h B]]`: the same eigenvalues, with entries
//! of order `(h omega)^2` instead of `h omega^2`, so that the eigenvalues come out to about machine
//! precision times the norm.
//!
//! # The criterion
//! A step `h` is linearly stable when the spectral radius `rho(G(h)) <= 1 + RHO_TOL`,
//! `RHO_TOL = 1e-6`. The tolerance is there for the neutral modes: undamped symplectic methods
//! (and every method on a zero-frequency mode, a Jordan block `[[1, 1], [0, 1]]` in `z`) have
//! eigenvalues exactly on the unit circle, which a Schur decomposition returns to within
//! `sqrt(eps) ~ 1e-8` when they are defective. 1e-6 is well above that noise and far below any
//! growth the nonlinear runs can see. Its one visible cost: explicit Euler on an undamped system,
//! `rho = sqrt(1 + (h omega)^2)`, unstable at every `h > 0`, meets it at
//! `h omega_max = sqrt(2 RHO_TOL) = 1.41e-3`: a frontier 0 within the tolerance.
//! The frontier is found by the same bracketing and geometric bisection as the nonlinear runs, to
//! a relative width of [`H_REL_TOL`].
//!
//! The dense eigen-solve of a `2m x 2m` matrix (`4m` for bdf2) over `m` moving coordinates is
//! refused above [`MAX_MOVING`] coordinates (and the Jacobian is not assembled above
//! [`MAX_COORDS`] coordinates in all): nothing that size is allocated.

use super::bisect::{search, Bracket};
use crate::integrate::IntegratorKind;
use crate::model::Stiffness;
use crate::system::{DenseJacobians, System};
use nalgebra::DMatrix;

/// The most moving coordinates a linear frontier is computed for (a 480 x 480 bdf2 companion).
pub const MAX_MOVING: usize = 120;
/// The most velocity coordinates (moving or not) whose dense Jacobian is assembled.
pub const MAX_COORDS: usize = 600;
/// The spectral radius allowed above 1 (see the module's doc).
pub const RHO_TOL: f64 = 1e-6;
/// Relative width of the linear frontier's final bracket.
pub const H_REL_TOL: f64 = 1e-7;

/// Why a linear frontier is not computed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LinearError {
    /// the scene has hard constraints
    #[error("not computed: hard constraints are not linearized")]
    Constraints,
    /// the scene has contacts
    #[error("not computed: contacts are not linearized")]
    Contacts,
    /// the scene has rigid bodies
    #[error("not computed: rigid bodies are not linearized (positions are not the velocities' integrals)")]
    RigidBodies,
    /// too many coordinates for a dense eigen-solve
    #[error("not computed: {found} {what} coordinates, more than the {max} a dense eigen-solve takes")]
    TooLarge {
        /// "moving" or "velocity"
        what: &'static str,
        /// how many
        found: usize,
        /// the limit
        max: usize,
    },
    /// nothing moves
    #[error("not computed: no moving coordinate")]
    NoMoving,
    /// a Jacobian entry or an eigenvalue is not finite
    #[error("not computed: non-finite Jacobian or eigenvalue")]
    NonFinite,
    /// the integrator has no fixed step
    #[error("none: {0} is adaptive, its step is not fixed")]
    Adaptive(String),
    /// a position-based method: its step is an iteration stopped after a set count
    #[error("none: {0} stops its iterations after a set count (no closed amplification matrix)")]
    Iterative(String),
    /// `[stability] linear = false`
    #[error("off")]
    Off,
}

/// The linearization of a system at a state, over its moving coordinates.
#[derive(Clone, Debug)]
pub struct Linearization {
    /// the velocity coordinates that move, in order
    pub moving: Vec<usize>,
    /// `sqrt(m_i)` of each moving coordinate
    pub sqrt_m: Vec<f64>,
    /// `A = -M^-1/2 K M^-1/2` (m x m)
    pub a: DMatrix<f64>,
    /// `B = -M^-1/2 D M^-1/2` (m x m)
    pub b: DMatrix<f64>,
    /// sqrt of the largest eigenvalue of the symmetric part of `-A` (0 when none is positive)
    pub omega_max: f64,
    /// the mode shapes `M^-1/2 u_k` of the symmetric part of `-A`, over the moving coordinates,
    /// each scaled to a largest component of +1 (the first largest in magnitude made positive)
    pub modes: Vec<Vec<f64>>,
    /// the squared frequencies of the modes (eigenvalues of the symmetric part of `-A`)
    pub omega2: Vec<f64>,
}

impl Linearization {
    /// The linearization of `sys` at `(x, v)`: exact stiffness and damping, fixed coordinates
    /// removed; refused (see [`LinearError`]) for constraints, contacts, rigid bodies and sizes
    /// beyond [`MAX_MOVING`] / [`MAX_COORDS`], before anything of that size is allocated.
    pub fn at(sys: &System, x: &[f64], v: &[f64]) -> Result<Self, LinearError> {
        if !sys.constraints.is_empty() {
            return Err(LinearError::Constraints);
        }
        if !sys.contacts.is_empty() {
            return Err(LinearError::Contacts);
        }
        let n = sys.nv();
        if sys.layout.nx() != n {
            return Err(LinearError::RigidBodies);
        }
        if n > MAX_COORDS {
            return Err(LinearError::TooLarge {
                what: "velocity",
                found: n,
                max: MAX_COORDS,
            });
        }
        let moving: Vec<usize> = (0..n).filter(|&i| sys.mass.inv_m[i] != 0.0).collect();
        if moving.len() > MAX_MOVING {
            return Err(LinearError::TooLarge {
                what: "moving",
                found: moving.len(),
                max: MAX_MOVING,
            });
        }
        let mut jac = DenseJacobians::new(n);
        sys.add_jacobians(0.0, x, v, Stiffness::Exact, &mut jac);
        let m = moving.len();
        let k = DMatrix::from_fn(m, m, |i, j| -jac.dfdx[moving[i] * n + moving[j]]);
        let d = DMatrix::from_fn(m, m, |i, j| -jac.dfdv[moving[i] * n + moving[j]]);
        let mass: Vec<f64> = moving.iter().map(|&i| sys.mass.m[i]).collect();
        let mut lin = Self::from_matrices(&k, &d, &mass)?;
        lin.moving = moving;
        Ok(lin)
    }

    /// The linearization of `M x'' = -K x - D v` with `M = diag(mass)` (all coordinates moving).
    pub fn from_matrices(k: &DMatrix<f64>, d: &DMatrix<f64>, mass: &[f64]) -> Result<Self, LinearError> {
        let m = mass.len();
        if m == 0 {
            return Err(LinearError::NoMoving);
        }
        if m > MAX_MOVING {
            return Err(LinearError::TooLarge {
                what: "moving",
                found: m,
                max: MAX_MOVING,
            });
        }
        let s: Vec<f64> = mass.iter().map(|mi| mi.sqrt()).collect();
        let a = DMatrix::from_fn(m, m, |i, j| -k[(i, j)] / (s[i] * s[j]));
        let b = DMatrix::from_fn(m, m, |i, j| -d[(i, j)] / (s[i] * s[j]));
        if a.iter().chain(b.iter()).any(|e| !e.is_finite()) {
            return Err(LinearError::NonFinite);
        }
        let sym = (&a + a.transpose()) * -0.5;
        let eig = sym.symmetric_eigen();
        let omega2: Vec<f64> = eig.eigenvalues.iter().copied().collect();
        let lmax = omega2.iter().copied().fold(0.0, f64::max);
        let modes = (0..m)
            .map(|c| {
                let u: Vec<f64> = (0..m).map(|i| eig.eigenvectors[(i, c)] / s[i]).collect();
                unit_max(u)
            })
            .collect();
        Ok(Linearization {
            moving: (0..m).collect(),
            sqrt_m: s,
            a,
            b,
            omega_max: lmax.sqrt(),
            modes,
            omega2,
        })
    }

    /// The seed of the nonlinear runs: `amplitude` times the sum of every mode shape, over the
    /// velocity coordinates (`nv` of them; zero on the fixed ones).
    pub fn seed(&self, amplitude: f64, nv: usize) -> Vec<f64> {
        let mut dx = vec![0.0; nv];
        for mode in &self.modes {
            for (c, &i) in self.moving.iter().enumerate() {
                dx[i] += amplitude * mode[c];
            }
        }
        dx
    }

    /// The linear potential energy of a displacement `dx` (over all velocity coordinates):
    /// `1/2 dx^T K_sym dx` (J).
    pub fn energy(&self, dx: &[f64]) -> f64 {
        let m = self.moving.len();
        let q = nalgebra::DVector::from_fn(m, |c, _| self.sqrt_m[c] * dx[self.moving[c]]);
        -0.5 * q.dot(&(&self.a * &q))
    }
}

/// `u` scaled so that its largest component in magnitude (the first such) is +1.
fn unit_max(mut u: Vec<f64>) -> Vec<f64> {
    let mut big = 0.0f64;
    for &e in &u {
        if e.abs() > big.abs() {
            big = e;
        }
    }
    if big != 0.0 {
        u.iter_mut().for_each(|e| *e /= big);
    }
    u
}

/// The amplification matrix of one step `h` of `kind` on `lin`, in the scaled state
/// `z = (q, h q')` (`2m x 2m`; bdf2's companion `4m x 4m` on `(z_n+1, z_n)`); `None` when an
/// implicit method's matrix `I - c hL` is singular.
pub fn amplification(
    kind: IntegratorKind,
    lin: &Linearization,
    h: f64,
) -> Result<Option<DMatrix<f64>>, LinearError> {
    use IntegratorKind as I;
    let m = lin.a.nrows();
    let id = DMatrix::<f64>::identity(2 * m, 2 * m);
    let mut hl = DMatrix::<f64>::zeros(2 * m, 2 * m);
    hl.view_mut((0, m), (m, m)).fill_with_identity();
    hl.view_mut((m, 0), (m, m)).copy_from(&(&lin.a * (h * h)));
    hl.view_mut((m, m), (m, m)).copy_from(&(&lin.b * h));
    let inv = |c: f64| (&id - &hl * c).try_inverse();
    Ok(match kind {
        I::ExplicitEuler => Some(&id + &hl),
        I::SymplecticEuler => Some(drift(m, 1.0) * kick(lin, h, 1.0)),
        I::VelocityVerlet => kick_implicit(lin, h).map(|k2| k2 * drift(m, 1.0) * kick(lin, h, 0.5)),
        I::Rk4 => {
            let mut g = id.clone();
            let mut term = id.clone();
            for j in 1..=4 {
                term = &term * &hl / j as f64;
                g += &term;
            }
            Some(g)
        }
        I::ImplicitEuler | I::ImplicitEulerLinearized => inv(1.0),
        I::ImplicitMidpoint => inv(0.5).map(|p| p * (&id + &hl * 0.5)),
        I::Bdf2 => inv(2.0 / 3.0).map(|p| {
            let mut g = DMatrix::<f64>::zeros(4 * m, 4 * m);
            g.view_mut((0, 0), (2 * m, 2 * m)).copy_from(&(&p * (4.0 / 3.0)));
            g.view_mut((0, 2 * m), (2 * m, 2 * m))
                .copy_from(&(&p * (-1.0 / 3.0)));
            g.view_mut((2 * m, 0), (2 * m, 2 * m)).fill_with_identity();
            g
        }),
        // on particles: velocity Verlet with both kicks explicit
        I::RigidSplitting => Some(kick(lin, h, 0.5) * drift(m, 1.0) * kick(lin, h, 0.5)),
        I::Rk45 | I::Bdf | I::TrBdf2 | I::Esdirk34 | I::Radau5 => {
            return Err(LinearError::Adaptive(kind.name().to_string()))
        }
        I::Xpbd | I::ProjectiveDynamics => return Err(LinearError::Iterative(kind.name().to_string())),
    })
}

/// The drift `q += c h q'` in `z`: `[[I, c I], [0, I]]`.
fn drift(m: usize, c: f64) -> DMatrix<f64> {
    let mut g = DMatrix::<f64>::identity(2 * m, 2 * m);
    g.view_mut((0, m), (m, m)).fill_diagonal(c);
    g
}

/// The explicit kick `q' += c h (A q + B q')` in `z`: `[[I, 0], [c h^2 A, I + c h B]]`.
fn kick(lin: &Linearization, h: f64, c: f64) -> DMatrix<f64> {
    let m = lin.a.nrows();
    let mut g = DMatrix::<f64>::identity(2 * m, 2 * m);
    g.view_mut((m, 0), (m, m)).copy_from(&(&lin.a * (c * h * h)));
    let mut vv = &lin.b * (c * h);
    for i in 0..m {
        vv[(i, i)] += 1.0;
    }
    g.view_mut((m, m), (m, m)).copy_from(&vv);
    g
}

/// Verlet's second half kick, implicit in the velocity: `q'1 = (I - h/2 B)^-1 (q' + h/2 A q)`.
fn kick_implicit(lin: &Linearization, h: f64) -> Option<DMatrix<f64>> {
    let m = lin.a.nrows();
    let w = (DMatrix::<f64>::identity(m, m) - &lin.b * (0.5 * h)).try_inverse()?;
    let mut g = DMatrix::<f64>::identity(2 * m, 2 * m);
    g.view_mut((m, 0), (m, m))
        .copy_from(&(&w * &lin.a * (0.5 * h * h)));
    g.view_mut((m, m), (m, m)).copy_from(&w);
    Some(g)
}

/// The spectral radius of `g` (by a real Schur decomposition, its deflation tolerance relaxed
/// from 1e-14 to 1e-10 when it does not converge: the Jordan blocks of neutral modes can stall
/// the strictest one); `None` when none converges or it is not finite.
pub fn spectral_radius(g: DMatrix<f64>) -> Option<f64> {
    if g.iter().any(|e| !e.is_finite()) {
        return None;
    }
    let schur = [1e-14, 1e-12, 1e-10]
        .iter()
        .find_map(|&eps| nalgebra::linalg::Schur::try_new(g.clone(), eps, 50_000))?;
    let rho = schur
        .complex_eigenvalues()
        .iter()
        .map(|c| c.norm())
        .fold(0.0, f64::max);
    rho.is_finite().then_some(rho)
}

/// The spectral radius of one step `h` of `kind` on `lin` (infinite when the step matrix is
/// singular or the eigenvalues do not converge).
pub fn radius(kind: IntegratorKind, lin: &Linearization, h: f64) -> Result<f64, LinearError> {
    Ok(amplification(kind, lin, h)?
        .and_then(spectral_radius)
        .unwrap_or(f64::INFINITY))
}

/// A linear frontier.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearFrontier {
    /// the largest step with `rho <= 1 + RHO_TOL` (s); None when even `h_min` is unstable
    pub h: Option<f64>,
    /// what bounds it: "bisection", "h_max" (stable up to h_max: unlimited there), "h_min"
    pub limit: &'static str,
}

/// The linear frontier of `kind` on `lin` within `[h_min, h_max]`, starting from `1/omega_max`.
pub fn frontier(
    kind: IntegratorKind,
    lin: &Linearization,
    h_min: f64,
    h_max: f64,
) -> Result<LinearFrontier, LinearError> {
    radius(kind, lin, h_min)?; // refuses rk45 before the search
    let br = Bracket {
        h_min,
        h_max,
        tolerance: H_REL_TOL,
    };
    let h0 = if lin.omega_max > 0.0 {
        (1.0 / lin.omega_max).clamp(h_min, h_max)
    } else {
        h_max
    };
    let mut trial = |h: f64| Some(radius(kind, lin, h).map(|r| r <= 1.0 + RHO_TOL).unwrap_or(false));
    let (h, limit) = search(&br, h0, &mut trial);
    Ok(LinearFrontier { h, limit })
}

/// The spectral radius at `h (1 + rel)`, just above a frontier `h` at a bracket's resolution.
pub fn rho_above(kind: IntegratorKind, lin: &Linearization, h: f64, rel: f64) -> Option<f64> {
    radius(kind, lin, h * (1.0 + rel)).ok().filter(|r| r.is_finite())
}
