//! Projective dynamics' fast step (issue 15, speed): the three-column solve of the constant
//! factor against faer's scalar solves, one local/global iteration against an independent dense
//! reference, and a step loop that allocates nothing.
#![allow(clippy::needless_range_loop)]

mod common;

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use stiffbench::bench::{p1_cloth, p1_spring_pairs, P1_GRAVITY, P1_H, P1_KS};
use stiffbench::integrate::Options;
use stiffbench::linalg::constant::ConstantSpd;

/// The lower triangle of `M/h^2 + ks sum (e_a - e_b)(e_a - e_b)^T` of the P1 cloth's springs over
/// its free particles (all but the two pinned ones), with free indices in the particle order.
fn cloth_matrix(n: usize) -> (usize, Vec<(usize, usize, f64)>, Vec<usize>) {
    let np = n * n;
    let mut free_of = vec![usize::MAX; np];
    let mut nf = 0;
    for p in 0..np {
        if p != 0 && p != n - 1 {
            free_of[p] = nf;
            nf += 1;
        }
    }
    let m = 1.0 / np as f64 / (P1_H * P1_H);
    let mut lower: Vec<_> = (0..nf).map(|i| (i, i, m)).collect();
    for (a, b) in p1_spring_pairs(n) {
        let (fa, fb) = (free_of[a], free_of[b]);
        for f in [fa, fb] {
            if f != usize::MAX {
                lower.push((f, f, P1_KS));
            }
        }
        if fa != usize::MAX && fb != usize::MAX {
            lower.push((fa.max(fb), fa.min(fb), -P1_KS));
        }
    }
    (nf, lower, free_of)
}

#[test]
fn three_column_solve_equals_three_scalar_solves_and_solves_the_system() {
    let mut r = common::fd::rng(15);
    for n in [5, 16, 33] {
        let (nf, mut lower, _) = cloth_matrix(n);
        // random positive extra weights keep it SPD and make the entries differ
        for e in lower.iter_mut() {
            e.2 *= r.random_range(0.5..2.0);
        }
        for i in 0..nf {
            lower.push((i, i, 4.0 * P1_KS));
        }
        let mut a = ConstantSpd::from_lower(nf, &lower).unwrap();
        let b: Vec<[f64; 3]> = (0..nf)
            .map(|_| {
                [
                    r.random_range(-1.0..1.0),
                    r.random_range(-1.0..1.0),
                    r.random_range(-1.0..1.0),
                ]
            })
            .collect();
        let mut x3 = b.clone();
        assert!(a.solve3_in_place(&mut x3).is_err(), "solved before factoring");
        a.factor().unwrap();
        a.solve3_in_place(&mut x3).unwrap();
        assert!(
            a.solve3_in_place(&mut x3[1..]).is_err(),
            "a wrong length is an error"
        );
        let mut worst = 0.0f64;
        for c in 0..3 {
            let mut col: Vec<f64> = b.iter().map(|v| v[c]).collect();
            a.solve_in_place(&mut col).unwrap();
            let scale = col.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for i in 0..nf {
                worst = worst.max((x3[i][c] - col[i]).abs() / scale);
            }
            // the residual of the three-column solution, from the triplets (both triangles)
            let mut res: Vec<f64> = b.iter().map(|v| v[c]).collect();
            for &(i, j, v) in &lower {
                res[i] -= v * x3[j][c];
                if i != j {
                    res[j] -= v * x3[i][c];
                }
            }
            let bn = b.iter().fold(0.0f64, |m, v| m.max(v[c].abs()));
            let rn = res.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(
                rn < 1e-10 * bn * 8.0 * P1_KS,
                "n = {n}, column {c}: residual {rn:e}"
            );
        }
        eprintln!("n = {n}: three columns vs scalar solves {worst:.2e}");
        assert!(
            worst < 1e-12,
            "n = {n}: three columns vs scalar solves differ by {worst:e}"
        );
        assert_eq!(a.factorizations(), 1);
    }
}

/// `iterations` local/global iterations of the P1 cloth's backward Euler step from `(x0, v0)`,
/// its springs' rest lengths `rest`, dense (nalgebra's Cholesky, one coordinate at a time): the
/// reference for the integrator.
fn dense_pd(n: usize, x0: &[f64], v0: &[f64], rest: &[f64], iterations: usize) -> Vec<f64> {
    let (nf, lower, free_of) = cloth_matrix(n);
    let mut a = DMatrix::<f64>::zeros(nf, nf);
    for (i, j, v) in lower {
        a[(i, j)] += v;
        if i != j {
            a[(j, i)] += v;
        }
    }
    let chol = a.cholesky().expect("SPD");
    let (h, m) = (P1_H, 1.0 / (n * n) as f64);
    let free = |p: usize| free_of[p] != usize::MAX;
    let mut y = x0.to_vec();
    for p in (0..n * n).filter(|&p| free(p)) {
        for k in 0..3 {
            y[3 * p + k] += h * (v0[3 * p + k] + h * P1_GRAVITY[k]);
        }
    }
    let pairs = p1_spring_pairs(n);
    let mut x = y.clone();
    for _ in 0..iterations {
        let mut next = x.clone();
        for k in 0..3 {
            let mut rhs = DVector::<f64>::zeros(nf);
            for p in (0..n * n).filter(|&p| free(p)) {
                rhs[free_of[p]] = m / (h * h) * y[3 * p + k];
            }
            for (&(pa, pb), &l) in pairs.iter().zip(rest) {
                let z: Vec<f64> = (0..3).map(|c| x[3 * pa + c] - x[3 * pb + c]).collect();
                let len = z.iter().map(|v| v * v).sum::<f64>().sqrt();
                let proj = l / len * z[k];
                // rhs_j += ks c_j (p - the known particle's part of x_a - x_b), c = (1, -1)
                if free(pa) {
                    let known = if free(pb) { 0.0 } else { -x[3 * pb + k] };
                    rhs[free_of[pa]] += P1_KS * (proj - known);
                }
                if free(pb) {
                    let known = if free(pa) { 0.0 } else { x[3 * pa + k] };
                    rhs[free_of[pb]] -= P1_KS * (proj - known);
                }
            }
            let sol = chol.solve(&rhs);
            for p in (0..n * n).filter(|&p| free(p)) {
                next[3 * p + k] = sol[free_of[p]];
            }
        }
        x = next;
    }
    x
}

#[test]
fn projective_dynamics_iterations_equal_a_dense_local_global_reference() {
    let n = 6;
    let (sys, mut state) = p1_cloth(n);
    // the springs' rest lengths: their lengths in the flat start
    let rest: Vec<f64> = p1_spring_pairs(n)
        .iter()
        .map(|&(a, b)| {
            (0..3)
                .map(|k| (state.x[3 * a + k] - state.x[3 * b + k]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .collect();
    // a moving start: random velocities on the free particles, a shaken position
    let mut r = common::fd::rng(3);
    for p in 0..n * n {
        if p != 0 && p != n - 1 {
            for k in 0..3 {
                state.v[3 * p + k] = r.random_range(-2.0..2.0);
                state.x[3 * p + k] += r.random_range(-0.02..0.02);
            }
        }
    }
    for iterations in [1, 3, 12] {
        let mut opts = Options::default();
        opts.pbd.iterations = iterations;
        let mut integ = common::make("projective-dynamics", &sys, &opts);
        let mut s = state.clone();
        integ.step(&sys, &mut s, P1_H).unwrap();
        let reference = dense_pd(n, &state.x, &state.v, &rest, iterations);
        let err =
            s.x.iter()
                .zip(&reference)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        let moved =
            s.x.iter()
                .zip(&state.x)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        eprintln!("{iterations} iterations: {err:.2e} from the dense reference, moved {moved:.3}");
        assert!(
            err < 1e-12,
            "{iterations} iterations: {err:e} from the dense reference"
        );
        assert!(
            moved > 1e-2,
            "{iterations} iterations: the step moved only {moved:e}"
        );
        // the velocity is the step's difference
        for i in 0..s.v.len() {
            let v = (s.x[i] - state.x[i]) / P1_H;
            assert!((s.v[i] - v).abs() < 1e-9, "v[{i}] = {} vs {v}", s.v[i]);
        }
    }
}

#[global_allocator]
static GLOBAL: common::alloc::Counting = common::alloc::Counting;

#[test]
fn projective_dynamics_steps_on_the_p1_cloth_do_not_allocate() {
    let (sys, state) = p1_cloth(16);
    for chebyshev in [None, Some(0.9)] {
        let mut opts = Options::default();
        opts.pbd.iterations = 10;
        opts.pbd.chebyshev = chebyshev;
        let mut integ = common::make("projective-dynamics", &sys, &opts);
        let mut s = state.clone();
        integ.step(&sys, &mut s, P1_H).unwrap();
        let n = common::alloc::allocations_during(|| {
            for _ in 0..10 {
                integ.step(&sys, &mut s, P1_H).unwrap();
            }
        });
        assert_eq!(n, 0, "chebyshev {chebyshev:?}: {n} allocations in 10 steps");
    }
}
