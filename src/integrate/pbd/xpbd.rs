//! XPBD: extended position-based dynamics (Macklin, Müller & Chentanez 2016, "XPBD: Position-Based
//! Simulation of Compliant Constrained Dynamics"), with small steps (Macklin, Storey, Lu,
//! Terdiman, Chentanez, Jeschke & Müller 2019, "Small Steps in Physics Simulation").
//!
//! Every soft element `E = ks/2 |C|^2` with damping `kd` along its rows (the rows
//! [`crate::model::CompliantRows`] gives the compliant formulation) becomes a compliant constraint
//! with compliance `alpha = 1/ks`; every hard constraint (`crate::constraint`) has `alpha = 0`.
//! A step of `h` is `substeps` substeps of `hs = h / substeps`; each substep is
//!
//! ```text
//! v  <- v + hs W f_ext(x, v)            f_ext: gravity, drag, fields, soft elements with ks = 0
//! xp <- x;  x <- x + hs v;  lambda <- 0
//! `iterations` times, for every element (rows C, Jacobian J at the current x, W = M^-1):
//!     alpha~ = alpha / hs^2,   gamma = alpha~ beta~ / hs = alpha kd / hs   (beta~ = hs^2 kd)
//!     ((1 + gamma) J W J^T + alpha~ I) dlambda = -C - alpha~ lambda - gamma J (x - xp)
//!     lambda <- lambda + dlambda,   x <- x + W J^T dlambda
//! v  <- (x - xp) / hs
//! ```
//! (the paper's equations 18 and 26: Gauss-Seidel Newton on `M (x - x~) = J^T lambda`,
//! `C + alpha~ lambda = 0` with the geometric stiffness and the residual of the first equation
//! dropped). A multi-row element (a cloth triangle's two stretch rows, a pin's `d` rows) solves
//! its `rows x rows` block at once. With `alpha = 0` the rows are projected onto `C = 0`, as
//! SHAKE does, and the damping `gamma` is 0.
//!
//! Variants:
//! - Gauss-Seidel (the paper's): the elements one after the other, each at the positions the
//!   ones before it left.
//! - Jacobi: every element from the sweep's start positions, the corrections summed. Plain sums
//!   overshoot (every element correcting its particles fully) and
//!   blow up (a P1 cloth particle sits in up to 12 springs), as NVIDIA Warp 1.9.1's Jacobi XPBD does on the P1 cloth at N = 8; so each element's
//!   `dlambda` and correction are scaled by `omega / n`, `n` the largest number of elements on
//!   one of its moving particles (the constraint averaging of Macklin et al. 2014, "Unified
//!   Particle Physics for Real-Time Applications", section 4.2, applied per element so that
//!   `lambda` stays the multiplier of the applied correction), `omega` = `relaxation`.
//!
//! Known behaviours (measured in docs/pbd.md): with few iterations the solve stops short
//! of `C + alpha~ lambda = 0`, so the material is softer than `ks` (more so as `ks hs^2 / m`
//! grows); with many substeps of one iteration each it converges to the true dynamics
//! (symplectic-Euler-like, first order); energy decays (the iteration's error and the implicit
//! projection dissipate).
//!
//! Counts: `force_evals` one per substep, `newton_iterations` the sweeps (`substeps *
//! iterations`; the paper's Gauss-Seidel Newton iterations). Particles only.

use super::{particles_only, soft_elements, PbdSettings, Variant};
use crate::integrate::{Integrator, IntegratorInfo, IntegratorKind, IntegratorStats, StepError};
use crate::model::{Condition, MAX_K, MAX_ROWS};
use crate::state::{ParticleCoords, State};
use crate::system::System;

/// `xpbd` in `stiffbench list`.
pub const XPBD: IntegratorInfo = IntegratorInfo {
    name: "xpbd",
    order: 1,
    implicit: true,
    symplectic: false,
    stability: "unconditional (dissipative)",
    adaptive: false,
    summary: "XPBD (Macklin et al. 2016, 2019): substeps x iterations of compliant constraint projection, \
              alpha = 1/ks; converged only with many substeps, softer than ks with few iterations",
    position_weight: 1.0,
    projection_inside: true,
};

/// Where an element's rows come from.
#[derive(Clone, Copy, Debug)]
enum Source {
    /// element `1` of force term `0`
    Soft(usize, usize),
    /// hard constraint `0`
    Hard(usize),
}

/// One constraint of the solve.
#[derive(Clone, Copy, Debug)]
struct Item {
    src: Source,
    /// compliance `1/ks` (0 for hard constraints and `ks = inf`)
    alpha: f64,
    /// damping along the rows (N s/m for a length)
    kd: f64,
    /// first multiplier
    first: usize,
    /// the Jacobi scale `omega / n`
    jacobi: f64,
}

/// The XPBD integrator.
pub struct Xpbd {
    settings: PbdSettings,
    coords: ParticleCoords,
    items: Vec<Item>,
    skip: Vec<Vec<bool>>,
    lambda: Vec<f64>,
    f: Vec<f64>,
    xp: Vec<f64>,
    /// the velocities after the kick (fixed and prescribed coordinates keep theirs exactly)
    vp: Vec<f64>,
    /// the Jacobi sweep's summed corrections
    dx: Vec<f64>,
}

impl Xpbd {
    /// XPBD on `sys` with `settings`: every soft element with `ks > 0` and every hard constraint.
    pub fn new(sys: &System, settings: PbdSettings) -> Result<Self, StepError> {
        particles_only(sys, XPBD.name)?;
        if let Some(term) = sys.forces.iter().find(|t| t.tet_strain().is_some()) {
            return Err(StepError::TermUnsupported {
                integrator: XPBD.name,
                term: term.name().to_string(),
                why: "tetrahedral strain has no constraint rows here: use projective-dynamics or implicit-euler",
            });
        }
        let (skip, soft) = soft_elements(sys);
        let mut items = Vec::new();
        let mut rows = 0;
        for (t, e) in soft {
            let (cond, ks, kd, _) = sys.forces[t].compliant().expect("listed").element(e);
            let alpha = if ks.is_infinite() { 0.0 } else { 1.0 / ks };
            items.push(Item {
                src: Source::Soft(t, e),
                alpha,
                kd: if alpha == 0.0 { 0.0 } else { kd },
                first: rows,
                jacobi: 1.0,
            });
            rows += cond.rows();
        }
        for (c, hard) in sys.constraints.items.iter().enumerate() {
            items.push(Item {
                src: Source::Hard(c),
                alpha: 0.0,
                kd: 0.0,
                first: rows,
                jacobi: 1.0,
            });
            rows += hard.rows();
        }
        let mut x = Xpbd {
            settings,
            coords: ParticleCoords::new(sys.layout.dim),
            items,
            skip,
            lambda: vec![0.0; rows],
            f: vec![0.0; sys.nv()],
            xp: vec![0.0; sys.layout.nx()],
            vp: vec![0.0; sys.nv()],
            dx: vec![0.0; sys.nv()],
        };
        x.jacobi_scales(sys);
        Ok(x)
    }

    /// `omega / n` of every element, `n` the most elements on one of its moving particles.
    fn jacobi_scales(&mut self, sys: &System) {
        let d = self.coords.dim();
        let mut count = vec![0usize; sys.nv() / d.max(1)];
        for it in &self.items {
            for &p in cond(sys, it.src).particles() {
                count[p] += 1;
            }
        }
        let omega = self.settings.relaxation;
        for it in &mut self.items {
            let moving = |p: &&usize| sys.mass.inv_m[self.coords.v_dof(**p, 0)] > 0.0;
            let n = cond(sys, it.src)
                .particles()
                .iter()
                .filter(moving)
                .map(|&p| count[p])
                .max();
            it.jacobi = omega / n.unwrap_or(1).max(1) as f64;
        }
    }

    /// One sweep over every element (Gauss-Seidel or Jacobi) at substep `hs`.
    fn sweep(&mut self, sys: &System, x: &mut [f64], hs: f64) {
        let jacobi = self.settings.variant == Variant::Jacobi;
        if jacobi {
            self.dx.iter_mut().for_each(|d| *d = 0.0);
        }
        let mut corr = Correction::default();
        for it in &self.items {
            let c = cond(sys, it.src);
            let scale = if jacobi { it.jacobi } else { 1.0 };
            let lambda = &mut self.lambda[it.first..it.first + c.rows()];
            corr.solve(
                c,
                it,
                scale,
                hs,
                &sys.mass.inv_m,
                self.coords,
                x,
                &self.xp,
                lambda,
            );
            let target: &mut [f64] = if jacobi { &mut self.dx } else { &mut *x };
            for (&g, &d) in corr.dofs[..corr.k].iter().zip(&corr.dx[..corr.k]) {
                target[g] += d;
            }
        }
        if jacobi {
            for (xi, di) in x.iter_mut().zip(&self.dx) {
                *xi += di;
            }
        }
    }
}

/// The condition of an element.
#[inline]
fn cond(sys: &System, src: Source) -> &dyn Condition {
    match src {
        Source::Soft(t, e) => sys.forces[t].compliant().expect("a soft element").element(e).0,
        Source::Hard(c) => &sys.constraints.items[c],
    }
}

/// One element's correction: the stencil's coordinates and their position changes.
struct Correction {
    k: usize,
    dofs: [usize; MAX_K],
    dx: [f64; MAX_K],
}

impl Default for Correction {
    fn default() -> Self {
        Correction {
            k: 0,
            dofs: [0; MAX_K],
            dx: [0.0; MAX_K],
        }
    }
}

impl Correction {
    /// Solves `((1 + gamma) J W J^T + alpha~ I) dlambda = -C - alpha~ lambda - gamma J (x - xp)`
    /// for element `it` at `x`, adds `scale dlambda` to `lambda` and keeps the correction
    /// `scale W J^T dlambda` in `self` (nothing when the element cannot move).
    #[allow(clippy::too_many_arguments)]
    fn solve(
        &mut self,
        c: &dyn Condition,
        it: &Item,
        scale: f64,
        hs: f64,
        inv_m: &[f64],
        pc: ParticleCoords,
        x: &[f64],
        xp: &[f64],
        lambda: &mut [f64],
    ) {
        let (mut xl, mut xpl) = ([0.0; MAX_K], [0.0; MAX_K]);
        let (mut cv, mut jac) = ([0.0; MAX_ROWS], [0.0; MAX_ROWS * MAX_K]);
        let k = pc.gather_x(c.particles(), x, &mut xl);
        pc.gather_x(c.particles(), xp, &mut xpl);
        pc.stencil_dofs(c.particles(), &mut self.dofs);
        self.k = 0;
        let m = c.rows();
        c.eval(&xl[..k], &mut cv[..m], &mut jac[..m * k]);
        let at = it.alpha / (hs * hs);
        let gamma = it.alpha * it.kd / hs;
        let mut a = [0.0; MAX_ROWS * MAX_ROWS];
        let mut b = [0.0; MAX_ROWS];
        for r in 0..m {
            for q in 0..=r {
                let w: f64 = (0..k)
                    .map(|i| jac[r * k + i] * inv_m[self.dofs[i]] * jac[q * k + i])
                    .sum();
                a[r * m + q] = (1.0 + gamma) * w;
                a[q * m + r] = a[r * m + q];
            }
            a[r * m + r] += at;
            let rate: f64 = (0..k).map(|i| jac[r * k + i] * (xl[i] - xpl[i])).sum();
            b[r] = -cv[r] - at * lambda[r] - gamma * rate;
        }
        if !cholesky_solve(&mut a[..m * m], &mut b[..m], m) {
            return;
        }
        for r in 0..m {
            lambda[r] += scale * b[r];
        }
        for i in 0..k {
            let s: f64 = (0..m).map(|r| jac[r * k + i] * b[r]).sum();
            self.dx[i] = scale * inv_m[self.dofs[i]] * s;
        }
        self.k = k;
    }
}

/// Solves the small SPD system `a y = b` (`m x m`, row-major) in place by Cholesky; false (and
/// nothing solved) when a pivot is not positive (rows that cannot move: fixed particles, a
/// degenerate Jacobian) or the result is not finite.
fn cholesky_solve(a: &mut [f64], b: &mut [f64], m: usize) -> bool {
    for j in 0..m {
        let mut d = a[j * m + j];
        for p in 0..j {
            d -= a[j * m + p] * a[j * m + p];
        }
        if d.is_nan() || d <= 1e-300 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * m + j] = d;
        for i in j + 1..m {
            let mut s = a[i * m + j];
            for p in 0..j {
                s -= a[i * m + p] * a[j * m + p];
            }
            a[i * m + j] = s / d;
        }
    }
    for i in 0..m {
        let mut s = b[i];
        for p in 0..i {
            s -= a[i * m + p] * b[p];
        }
        b[i] = s / a[i * m + i];
    }
    for i in (0..m).rev() {
        let mut s = b[i];
        for p in i + 1..m {
            s -= a[p * m + i] * b[p];
        }
        b[i] = s / a[i * m + i];
    }
    b.iter().all(|v| v.is_finite())
}

impl Integrator for Xpbd {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::Xpbd
    }

    fn step(&mut self, sys: &System, state: &mut State, h: f64) -> Result<IntegratorStats, StepError> {
        let n_sub = self.settings.substeps.max(1);
        let hs = h / n_sub as f64;
        let mut stats = IntegratorStats {
            accepted_steps: 1,
            ..IntegratorStats::default()
        };
        let t0 = state.t;
        for sub in 0..n_sub {
            state.t = t0 + sub as f64 * hs;
            sys.force_except(state.t, &state.x, &state.v, &self.skip, &mut self.f);
            stats.force_evals += 1;
            for ((v, f), im) in state.v.iter_mut().zip(&self.f).zip(&sys.mass.inv_m) {
                *v += hs * im * f;
            }
            self.xp.copy_from_slice(&state.x);
            sys.layout.advance(&mut state.x, &state.v, hs);
            self.lambda.iter_mut().for_each(|l| *l = 0.0);
            for _ in 0..self.settings.iterations {
                self.sweep(sys, &mut state.x, hs);
                stats.newton_iterations += 1;
            }
            self.vp.copy_from_slice(&state.v);
            sys.layout.difference(&state.x, &self.xp, hs, &mut state.v);
            // a coordinate no force moves (zero inverse mass) keeps its velocity, not the
            // rounding of `(x - xp) / hs`
            for ((v, vp), im) in state.v.iter_mut().zip(&self.vp).zip(&sys.mass.inv_m) {
                if *im == 0.0 {
                    *v = *vp;
                }
            }
            if !state.x.iter().chain(&state.v).all(|q| q.is_finite()) {
                return Err(StepError::NonFinite.with_work(stats));
            }
        }
        state.t = t0 + h;
        Ok(stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The P1 spring cloth at N = 8 (ks = 1e4 N/m), stepped 3 s at h = 1/60 by Jacobi XPBD with
    /// 10 iterations and the Jacobi scale `scale` (`None`: the averaged one); the largest speed.
    fn jacobi_cloth(scale: Option<f64>) -> f64 {
        let text = "gravity = [0.0, 0.0, -9.81]\n[integrator]\nformulation = \"primal\"\n\
                    [[cloth]]\nwidth = 1.0\nheight = 1.0\nnx = 8\nny = 8\nmass = 1.0\nplane = \"xy\"\n\
                    pin = [\"bottom-left\", \"bottom-right\"]\nstructural = { ks = 1e4 }\n\
                    shear = { ks = 1e4 }\nbend = { ks = 1e4 }\n";
        let sc = crate::scene::load_str(text, "test.toml", &[]).expect("scene");
        let settings = PbdSettings {
            variant: Variant::Jacobi,
            ..PbdSettings::default()
        };
        let mut x = Xpbd::new(&sc.system, settings).expect("xpbd");
        if let Some(s) = scale {
            x.items.iter_mut().for_each(|it| it.jacobi = s);
        }
        let mut state = sc.state.clone();
        for _ in 0..180 {
            if x.step(&sc.system, &mut state, 1.0 / 60.0).is_err() {
                return f64::INFINITY;
            }
        }
        state.v.iter().fold(0.0f64, |m, v| m.max(v.abs()))
    }

    #[test]
    fn plain_jacobi_sums_blow_up_on_the_p1_cloth_and_averaged_ones_do_not() {
        // Warp 1.9.1's Jacobi XPBD (plain sums of the corrections) blows up here; so do ours
        let plain = jacobi_cloth(Some(1.0));
        assert!(
            plain.is_nan() || plain >= 100.0,
            "plain Jacobi: max speed {plain} m/s"
        );
        let averaged = jacobi_cloth(None);
        assert!(averaged < 20.0, "averaged Jacobi: max speed {averaged} m/s");
    }
}
