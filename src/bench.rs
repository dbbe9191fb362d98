#![doc(hidden)]
//! Shared set-up of the benchmarks: the P1 cloth of `benches/peers/README.md`, built exactly as
//! the numpy + CHOLMOD peer (`cloth.py`) builds it, so that stiffbench can be timed against the
//! peer on the same problem.
//!
//! ```text
//! grid N x N, particle p = j*N + i (i column, j row), spacing s = 1/(N-1) m, mass 1/N^2 kg each
//! x_p = (i s, j s, 0), v = 0                      (flat in the x-y plane, at rest)
//! fixed: particles 0 and N-1                      (the two corners of row 0)
//! springs ks = 1e4 N/m, kd = 0, rest = initial length:
//!   structural (i,j)-(i+1,j), (i,j)-(i,j+1)
//!   shear      (i,j)-(i+1,j+1), (i+1,j)-(i,j+1)
//!   bend       (i,j)-(i+2,j), (i,j)-(i,j+2)
//! gravity (0, 0, -9.81) m/s^2
//! step: implicit-euler-linearized, h = 1/60 s, projected stiffness
//! ```
//! The springs are listed in the peer's order (the six families in turn, each row by row), so the
//! force and Jacobian sums run in the same order.

use crate::model::gravity::Gravity;
use crate::model::soft::Element;
use crate::model::spring::Spring;
use crate::model::SoftCondition;
use crate::state::{Layout, State};
use crate::system::{Mass, System};

/// The P1 time step (s).
pub const P1_H: f64 = 1.0 / 60.0;
/// The stiffness of every P1 spring (N/m).
pub const P1_KS: f64 = 1.0e4;
/// The P1 gravity (m/s^2).
pub const P1_GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

/// The spring pairs `(a, b)` of the P1 cloth on an `n x n` grid, in the peer's order: structural
/// along rows, structural along columns, the two shear diagonals, bend along rows, bend along
/// columns; within a family row by row (`j` outer, `i` inner).
pub fn p1_spring_pairs(n: usize) -> Vec<(usize, usize)> {
    let idx = |i: usize, j: usize| j * n + i;
    let mut pairs = Vec::with_capacity(6 * n * n);
    // structural (i,j)-(i+1,j)
    for j in 0..n {
        for i in 0..n.saturating_sub(1) {
            pairs.push((idx(i, j), idx(i + 1, j)));
        }
    }
    // structural (i,j)-(i,j+1)
    for j in 0..n.saturating_sub(1) {
        for i in 0..n {
            pairs.push((idx(i, j), idx(i, j + 1)));
        }
    }
    // shear (i,j)-(i+1,j+1)
    for j in 0..n.saturating_sub(1) {
        for i in 0..n.saturating_sub(1) {
            pairs.push((idx(i, j), idx(i + 1, j + 1)));
        }
    }
    // shear (i+1,j)-(i,j+1)
    for j in 0..n.saturating_sub(1) {
        for i in 0..n.saturating_sub(1) {
            pairs.push((idx(i + 1, j), idx(i, j + 1)));
        }
    }
    // bend (i,j)-(i+2,j)
    for j in 0..n {
        for i in 0..n.saturating_sub(2) {
            pairs.push((idx(i, j), idx(i + 2, j)));
        }
    }
    // bend (i,j)-(i,j+2)
    for j in 0..n.saturating_sub(2) {
        for i in 0..n {
            pairs.push((idx(i, j), idx(i, j + 2)));
        }
    }
    pairs
}

/// Builds the P1 cloth on an `n x n` grid (`n >= 2`): the system (3D particles, a
/// `SoftCondition<Spring>` named `"springs"` and [`Gravity`]) and its initial state (flat, at rest,
/// `t = 0`). Particles `0` and `n-1` are fixed (zero inverse mass), so implicit integrators remove
/// them from the linear system: `3 (n^2 - 2)` unknowns.
pub fn p1_cloth(n: usize) -> (System, State) {
    p1_cloth_with_springs(n, &p1_spring_pairs(n))
}

/// [`p1_cloth`] with the springs `pairs` (particle indices) in the order given, for experiments on
/// the element order (the physics does not depend on it, only the rounding of the sums does):
/// `p1_cloth(n)` is `p1_cloth_with_springs(n, &p1_spring_pairs(n))`.
pub fn p1_cloth_with_springs(n: usize, pairs: &[(usize, usize)]) -> (System, State) {
    assert!(n >= 2, "the P1 cloth needs n >= 2");
    const DIM: usize = 3;
    let np = n * n;
    let s = 1.0 / (n - 1) as f64;
    let mut fixed = vec![false; np];
    fixed[0] = true;
    fixed[n - 1] = true;
    let layout = Layout::particles(DIM, fixed.clone());
    let pc = layout.particle_coords();
    let mut x = vec![0.0; layout.nx()];
    for j in 0..n {
        for i in 0..n {
            let p = j * n + i;
            x[pc.x_dof(p, 0)] = i as f64 * s;
            x[pc.x_dof(p, 1)] = j as f64 * s;
        }
    }
    let m_particle = vec![1.0 / np as f64; np];

    let elements: Vec<Element<Spring>> = pairs
        .iter()
        .map(|&(a, b)| {
            let d: f64 = (0..DIM)
                .map(|k| (x[pc.x_dof(a, k)] - x[pc.x_dof(b, k)]).powi(2))
                .sum();
            Element {
                cond: Spring::between(DIM, a, b, d.sqrt()),
                ks: P1_KS,
                kd: 0.0,
            }
        })
        .collect();
    let springs = SoftCondition::new("springs", DIM, elements);
    let gravity = Gravity::new(DIM, &P1_GRAVITY, &m_particle, &fixed);
    let sys = System::new(
        layout,
        Mass::particles(DIM, &m_particle, &fixed),
        vec![Box::new(springs), Box::new(gravity)],
    );
    let state = State {
        t: 0.0,
        v: vec![0.0; sys.nv()],
        x,
    };
    (sys, state)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::{self, Options};

    #[test]
    fn p1_sizes_match_the_peer() {
        for (n, springs) in [(32, 6 * 32 * 32 - 10 * 32 + 2), (5, 6 * 25 - 50 + 2)] {
            let (sys, st) = p1_cloth(n);
            assert_eq!(sys.forces[0].len(), springs);
            assert_eq!(sys.nv(), 3 * n * n);
            assert_eq!(st.x.len(), 3 * n * n);
            assert_eq!(sys.mass.inv_m.iter().filter(|m| **m == 0.0).count(), 6);
        }
        // 3066 unknowns at N = 32 (the README's count)
        let (sys, _) = p1_cloth(32);
        let m = crate::linalg::ImplicitMatrix::new(&sys, crate::model::Stiffness::Projected).unwrap();
        assert_eq!(m.n(), 3066);
    }

    #[test]
    fn p1_starts_at_rest_in_equilibrium_of_the_springs() {
        let (sys, st) = p1_cloth(8);
        let mut f = vec![0.0; sys.nv()];
        sys.force(0.0, &st.x, &st.v, &mut f);
        let m = 1.0 / 64.0;
        for p in 0..64 {
            let fixed = p == 0 || p == 7;
            assert!(f[3 * p].abs() < 1e-12 && f[3 * p + 1].abs() < 1e-12);
            let fz = if fixed { 0.0 } else { -9.81 * m };
            assert!((f[3 * p + 2] - fz).abs() < 1e-12);
        }
    }

    /// The peer's checksums after 1 s: `cloth.py check --n 32 --steps 60` (numpy + CHOLMOD).
    #[test]
    fn p1_matches_the_peer_after_one_second() {
        let n = 32;
        let (sys, mut st) = p1_cloth(n);
        let opts = Options::default();
        let mut it = integrate::make("implicit-euler-linearized", &sys, &opts)
            .unwrap()
            .unwrap();
        for _ in 0..60 {
            it.step(&sys, &mut st, P1_H).unwrap();
        }
        let np = n * n;
        let z = |p: usize| st.x[3 * p + 2];
        let mean_z = (0..np).map(z).sum::<f64>() / np as f64;
        let min_z = (0..np).map(z).fold(f64::INFINITY, f64::min);
        let corner = &st.x[3 * (np - 1)..3 * np];
        let ke = sys.mass.kinetic(&st.v);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
        assert!(close(mean_z, -0.4588696139538566), "mean_z {mean_z}");
        assert!(close(min_z, -0.9216040380052087), "min_z {min_z}");
        assert!(close(corner[0], 0.9999681977800832), "corner {corner:?}");
        assert!(close(corner[1], -0.35141164729668545), "corner {corner:?}");
        assert!(close(corner[2], -0.9214850675870403), "corner {corner:?}");
        assert!((ke - 0.011051289971203606).abs() <= 1e-9 * 0.011, "kinetic {ke}");
        // the next step's matrix
        let mut m = crate::linalg::ImplicitMatrix::new(&sys, crate::model::Stiffness::Projected).unwrap();
        let h = P1_H;
        m.assemble(
            &sys,
            st.t,
            &st.x,
            &st.v,
            crate::model::Stiffness::Projected,
            h,
            h * h,
            None,
        );
        let vals = m.a.val();
        let frob = vals.iter().map(|a| a * a).sum::<f64>().sqrt();
        let sum: f64 = vals.iter().sum();
        assert!(close(frob, 781.345413561579), "|A|_F {frob}");
        assert!((sum - 40.21825327214101).abs() <= 1e-8 * 40.0, "sum A {sum}");
    }

    #[test]
    fn p1_linearized_step_falls() {
        let (sys, mut st) = p1_cloth(8);
        let mut it = integrate::make("implicit-euler-linearized", &sys, &Options::default())
            .unwrap()
            .unwrap();
        it.step(&sys, &mut st, P1_H).unwrap();
        assert!(st.x.iter().all(|q| q.is_finite()));
        assert_eq!(&st.x[0..3], &[0.0, 0.0, 0.0]);
        let zmin = (0..64).map(|p| st.x[3 * p + 2]).fold(f64::INFINITY, f64::min);
        assert!(zmin < 0.0);
    }
}
