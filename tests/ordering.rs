//! The nested-dissection ordering (`stiffbench::linalg::ordering`) and the factorization reuse of the
//! direct solver (`SolverSettings.refactor_every`).

use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, LltRef, SymmetricOrdering};
use faer::sparse::{SparseColMat, Triplet};
use faer::{ColMut, Conj, Par, Side};
use rand::{Rng, SeedableRng};
use stiffbench::bench::{p1_cloth, P1_H};
use stiffbench::integrate::{self, Options};
use stiffbench::linalg::{
    mul_csc, ordering, ImplicitMatrix, LinearSolver, Ordering, SolveCounts, SolverSettings,
};
use stiffbench::model::Stiffness;
use stiffbench::state::State;
use stiffbench::system::System;

fn nd_settings() -> SolverSettings {
    SolverSettings {
        ordering: Ordering::NestedDissection,
        ..SolverSettings::default()
    }
}

/// The P1 cloth after `steps` steps and its assembled matrix.
fn cloth_matrix(n: usize, steps: usize) -> (System, State, ImplicitMatrix) {
    let (sys, mut st) = p1_cloth(n);
    let opts = Options {
        stiffness: Stiffness::Projected,
        ..Options::default()
    };
    let mut it = integrate::make("implicit-euler-linearized", &sys, &opts)
        .unwrap()
        .unwrap();
    for _ in 0..steps {
        it.step(&sys, &mut st, P1_H).unwrap();
    }
    let mut m = ImplicitMatrix::new(&sys, Stiffness::Projected).unwrap();
    m.assemble(
        &sys,
        st.t,
        &st.x,
        &st.v,
        Stiffness::Projected,
        P1_H,
        P1_H * P1_H,
        None,
    );
    (sys, st, m)
}

fn rel_residual(a: &SparseColMat<usize, f64>, z: &[f64], b: &[f64]) -> f64 {
    let mut r = vec![0.0; b.len()];
    mul_csc(a, z, &mut r);
    let num: f64 = r.iter().zip(b).map(|(r, b)| (r - b).powi(2)).sum();
    let den: f64 = b.iter().map(|b| b * b).sum();
    (num / den).sqrt()
}

#[test]
fn nodes_are_the_particles_and_the_ordering_is_a_permutation() {
    for n in [3usize, 8, 20] {
        let (_, _, m) = cloth_matrix(n, 0);
        let (node_of, start, g) = ordering::node_graph(&m);
        assert_eq!(g.n(), n * n - 2, "one node per free particle");
        assert_eq!(start.len(), g.n() + 1);
        for (i, &d) in m.dof_of.iter().enumerate() {
            // the free coordinates of a particle (dof / dim) form one node
            assert_eq!(m.dof_of[start[node_of[i] as usize]] / 3, d / 3);
        }
        let (fwd, inv) = ordering::nested_dissection(&m);
        assert!(ordering::is_permutation(&fwd, &inv));
        // each node's coordinates stay consecutive
        for w in fwd.chunks(3) {
            assert_eq!(w[0] + 1, w[1]);
            assert_eq!(w[1] + 1, w[2]);
        }
    }
    assert!(!ordering::is_permutation(&[0, 0], &[0, 1]));
}

#[test]
fn nested_dissection_solves_the_cloth() {
    let (_, _, m) = cloth_matrix(24, 10);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let b: Vec<f64> = (0..m.n()).map(|_| rng.random_range(-1.0..1.0)).collect();
    for settings in [nd_settings(), SolverSettings::default()] {
        let mut solver = LinearSolver::new(&m, settings).unwrap();
        let mut counts = SolveCounts::default();
        solver.factor(&m, &mut counts).unwrap();
        let mut z = b.clone();
        solver.solve(&m, &mut z, &mut counts).unwrap();
        let rel = rel_residual(&m.a, &z, &b);
        assert!(rel < 1e-10, "{:?}: relative residual {rel:e}", settings.ordering);
    }
}

#[test]
fn nested_dissection_solves_a_random_spd_matrix() {
    // a random sparse symmetric pattern (2x2 blocks: nodes of two coordinates), diagonally dominant
    let nodes = 700usize;
    let n = 2 * nodes;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut t = Vec::new();
    let mut diag = vec![1.0; n];
    for _ in 0..3 * nodes {
        let (p, q) = (rng.random_range(0..nodes), rng.random_range(0..nodes));
        if p == q {
            continue;
        }
        for (a, b) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
            let (i, j) = (2 * p + a, 2 * q + b);
            let v: f64 = rng.random_range(-1.0..1.0);
            t.push(Triplet::new(i, j, v));
            t.push(Triplet::new(j, i, v));
            diag[i] += v.abs();
            diag[j] += v.abs();
        }
    }
    for (i, d) in diag.iter().enumerate() {
        t.push(Triplet::new(i, i, *d));
        t.push(Triplet::new(i, i ^ 1, 0.0)); // full 2x2 diagonal blocks
    }
    let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &t).unwrap();
    let (fwd, inv) = ordering::nested_dissection_of(a.symbolic());
    assert!(ordering::is_permutation(&fwd, &inv));
    let sym = factorize_symbolic_cholesky(
        a.symbolic(),
        Side::Lower,
        SymmetricOrdering::Custom(PermRef::new_checked(&fwd, &inv, n)),
        Default::default(),
    )
    .unwrap();
    let mut l = vec![0.0; sym.len_val()];
    let req = faer::dyn_stack::StackReq::any_of(&[
        sym.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
        sym.solve_in_place_scratch::<f64>(1, Par::Seq),
    ]);
    let mut mem = faer::dyn_stack::MemBuffer::new(req);
    sym.factorize_numeric_llt::<f64>(
        &mut l,
        a.as_ref(),
        Side::Lower,
        Default::default(),
        Par::Seq,
        faer::dyn_stack::MemStack::new(&mut mem),
        Default::default(),
    )
    .unwrap();
    let b: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut z = b.clone();
    LltRef::<usize, f64>::new(&sym, &l).solve_in_place_with_conj(
        Conj::No,
        ColMut::from_slice_mut(&mut z).as_mat_mut(),
        Par::Seq,
        faer::dyn_stack::MemStack::new(&mut mem),
    );
    let rel = rel_residual(&a, &z, &b);
    assert!(rel < 1e-10, "relative residual {rel:e}");
}

/// nnz(L) (faer's stored values) on the N = 64 cloth: measured 2 114 064 with AMD and 2 792 511 with
/// this nested dissection (1.32x; docs/performance.md). On this 2D problem the ND is NOT below AMD:
/// the test pins both figures with a margin so that a change of either shows.
#[test]
fn nnz_l_of_both_orderings_on_the_n64_cloth() {
    let (_, _, m) = cloth_matrix(64, 0);
    let nnz = |settings: SolverSettings| match LinearSolver::new(&m, settings).unwrap() {
        LinearSolver::Direct(d) => d.nnz_l(),
        LinearSolver::Cg(_) => unreachable!(),
    };
    let amd = nnz(SolverSettings::default());
    let nd = nnz(nd_settings());
    assert!((2_000_000..2_250_000).contains(&amd), "AMD nnz(L) {amd}");
    assert!((2_550_000..3_000_000).contains(&nd), "ND nnz(L) {nd}");
    assert!((nd as f64) < 1.45 * amd as f64, "ND {nd} vs AMD {amd}");
}

/// `refactor_every = 4`: one factorization in four steps, the others solved by CG preconditioned
/// with the stale factor to `cg_tol` (or refactorized when CG does not get there in
/// `reuse.max_iter` iterations); the trajectory stays on the fresh-factorization one.
#[test]
fn factorization_reuse_follows_fresh_factorizations() {
    let n = 16;
    let (sys, st0) = p1_cloth(n);
    let run = |every: usize| {
        let solver = SolverSettings {
            refactor_every: every,
            cg_tol: 1e-10,
            ..SolverSettings::default()
        };
        let opts = Options {
            stiffness: Stiffness::Projected,
            solver,
            ..Options::default()
        };
        let mut it = integrate::make("implicit-euler-linearized", &sys, &opts)
            .unwrap()
            .unwrap();
        let mut st = st0.clone();
        let (mut fact, mut cg) = (0, 0);
        for _ in 0..20 {
            let s = it.step(&sys, &mut st, P1_H).unwrap();
            fact += s.factorizations;
            cg += s.cg_iterations;
        }
        (st, fact, cg)
    };
    let (fresh, f1, cg1) = run(1);
    let (reuse, f4, cg4) = run(4);
    assert_eq!((f1, cg1), (20, 0));
    // a fresh factorization every 4 calls, plus one each time CG gives up (`reuse.max_iter`)
    assert!((5..20).contains(&f4), "factorizations {f4}");
    assert!(cg4 > 0, "CG iterations {cg4}");
    let num: f64 = reuse.x.iter().zip(&fresh.x).map(|(a, b)| (a - b).powi(2)).sum();
    let den: f64 = fresh.x.iter().map(|b| b * b).sum();
    assert!(
        (num / den).sqrt() < 1e-8,
        "positions differ by {:e}",
        (num / den).sqrt()
    );
}
