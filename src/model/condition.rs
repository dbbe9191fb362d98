//! Conditions: vector functions `C(x)` of the positions of a few particles.
//!
//! A condition has `rows` values and a stencil of particles (`k = particles * dim` local
//! coordinates, the particles' positions one after the other, gathered through
//! [`crate::state::ParticleCoords`]). It gives its Jacobian and second derivatives in those local
//! coordinates:
//!
//! ```text
//! c    = C(xl)                     (rows values)
//! jac  = dC/dx                     (rows x k, row-major)
//! H_i  = d2C_i/dx2                 (k x k, row-major, one per row)
//! K    = ks jac^T jac + sum_i s_i H_i     the stiffness of the energy ks/2 |C|^2 with row forces s
//! ```
//! `K` with `s = ks c` is the exact Hessian of `ks/2 |C|^2` ([`exact_stiffness`]); a condition may
//! give its PSD projection (or, for two-particle pair forms, its `d x d` block) in closed form.
//!
//! The same conditions serve three uses: soft energies ([`super::soft::SoftCondition`], the force
//! terms), hard constraints `C(x) = 0` (`crate::constraint`: the distance, pin, slide and sphere
//! kinds, and every soft condition as a penalty), and inequality rows `C(x) >= 0` (`crate::contact`).

use super::{Stiffness, MAX_K};

/// A vector condition `C(x)` on a stencil of particles.
pub trait Condition: Send + Sync {
    /// Number of rows of `C` (at most [`super::MAX_ROWS`]).
    fn rows(&self) -> usize;
    /// The particles of the stencil, in the order of the local coordinates.
    fn particles(&self) -> &[usize];
    /// Writes `c` (`rows`) and `jac` (`rows x k`, row-major) at the stencil positions `xl` (`k`).
    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]);
    /// Writes `d2C_row/dx2` (`k x k`, row-major) at `xl`.
    fn hessian(&self, xl: &[f64], row: usize, out: &mut [f64]);
    /// Writes the PSD projection of the stiffness `ks jac^T jac + sum_i s_i d2C_i/dx2` in closed
    /// form and returns true, or returns false to let the caller project numerically; `s` holds the
    /// row forces `ks c_i + kd cdot_i`.
    fn projected_stiffness(&self, _xl: &[f64], _s: &[f64], _jac: &[f64], _ks: f64, _out: &mut [f64]) -> bool {
        false
    }
    /// For a two-particle condition whose Jacobian is `[Ja, -Ja]` and whose stiffness has the pair
    /// form `[[B, -B], [-B, B]]` (springs), or a one-particle condition whose stiffness is `B`
    /// alone (anchored springs): writes the `d x d` block `B` (row-major, stride 3) of the
    /// stiffness in `mode` (projected when [`Stiffness::is_projected`]; a spring drops its transverse
    /// term in [`Stiffness::GaussNewton`]), and returns true. `s` holds the row
    /// forces, `sd` the damped rates `kd D v` of the condition's own damping rows
    /// ([`Self::damping_rows`]; empty when it has none). The default (false) sends the element
    /// through the general `k x k` path.
    fn pair_stiffness(
        &self,
        _xl: &[f64],
        _s: &[f64],
        _sd: &[f64],
        _ks: f64,
        _mode: Stiffness,
        _out: &mut [f64; 9],
    ) -> bool {
        false
    }
    /// The force in closed form, for a two-particle condition whose force is `[f_a, -f_a]`
    /// (springs) or a one-particle condition whose force is `f_a` alone (anchored springs):
    /// writes `f_a` (`d` values) of the element's energy `ks/2 |C|^2` and damping `kd` at the
    /// stencil positions `xl` and velocities `vl` (`vl` is read only when `kd != 0`) and returns
    /// true. It must equal the general path's `-jac^T (ks c + kd jac v) - kd D^T D v`
    /// (`tests/model_derivatives.rs` checks it); it exists because the force alone is what the
    /// explicit integrators evaluate, and the general path fills the whole Jacobian to get it.
    /// The default (false) sends the element through the general path.
    fn pair_force(&self, _xl: &[f64], _vl: &[f64], _ks: f64, _kd: f64, _out: &mut [f64; 3]) -> bool {
        false
    }
    /// The rows `D` of the damped rates `D v`, when the condition is not damped along its own rows:
    /// writes `D` (`m x k`, row-major, `m <= MAX_ROWS`) at `xl` and returns `Some(m)`. The damping
    /// is then `f = -kd D^T D v`, `dfdv = -kd D^T D`, `Psi = kd/2 |D v|^2`; the row forces `s`
    /// hold only `ks c`, and the position derivative of the damping is the condition's to supply
    /// through [`Self::pair_stiffness`] (the general path leaves it out). `None` (the default):
    /// `D = jac`, the damping along the rows.
    fn damping_rows(&self, _xl: &[f64], _out: &mut [f64]) -> Option<usize> {
        None
    }
    /// The projective-dynamics form of the energy `ks/2 |C|^2`, when it has one: writes terms
    /// `t` with `ks/2 |C|^2 = sum_t ks/2 s_t^2 (|y_t| - L_t)^2`, `y_t = sum_j c_tj x_j + o_t`
    /// (a constant weighted sum of the stencil's particle positions plus an offset: a spring's
    /// `x_a - x_b`, a cloth triangle's `w_u`), and returns how many (0, the default: none). The
    /// energy is then the distance of `y_t` to its projection `L_t y_t / |y_t|` onto a sphere
    /// (Bouaziz et al. 2014; Liu et al. 2013 for springs): `crate::integrate::pbd::projective`.
    fn norm_terms(&self, _out: &mut [NormTerm; 2]) -> usize {
        0
    }
}

/// One term of a condition's projective-dynamics form ([`Condition::norm_terms`]):
/// `s (|y| - L)` with `y = sum_j weights[j] x_j + offset` over the stencil's particles `j`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NormTerm {
    /// weight `c_j` of each stencil particle (unused entries 0)
    pub weights: [f64; 4],
    /// constant offset `o` (m; a spring's `-anchor`)
    pub offset: [f64; 3],
    /// the projection's radius `L` (m; 0 projects onto the origin)
    pub rest: f64,
    /// scale `s` of the row (1 for a spring, the rest area for a cloth triangle)
    pub scale: f64,
}

/// `out = ks jac^T jac + sum_i s_i H_i` (`k x k`): the stiffness with row forces `s` (`s = ks c`
/// without damping: the exact Hessian of `ks/2 |C|^2`).
pub fn exact_stiffness<C: Condition>(
    cond: &C,
    xl: &[f64],
    s: &[f64],
    jac: &[f64],
    ks: f64,
    k: usize,
    out: &mut [f64],
) {
    let rows = cond.rows();
    for i in 0..k {
        for j in 0..k {
            let mut acc = 0.0;
            for r in 0..rows {
                acc += jac[r * k + i] * jac[r * k + j];
            }
            out[i * k + j] = ks * acc;
        }
    }
    let mut hess = [0.0; MAX_K * MAX_K];
    for r in 0..rows {
        if s[r] == 0.0 {
            continue;
        }
        cond.hessian(xl, r, &mut hess[..k * k]);
        for e in 0..k * k {
            out[e] += s[r] * hess[e];
        }
    }
}
