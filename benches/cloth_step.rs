//! The P1 cloth step (`benches/peers/README.md`): one `implicit-euler-linearized` step, h = 1/60,
//! projected stiffness, at N = 32, 64, 128, 256 (`CLOTH_SIZES=32,64,128` to restrict), split into
//! its phases:
//!
//! - `assembly`: `ImplicitMatrix::assemble` with the product term `y += dfdx v` (what the step does)
//! - `factorization`: `LinearSolver::factor` (numeric Cholesky, symbolic analysis reused)
//! - `solve`: `LinearSolver::solve` (two triangular solves)
//! - `step`: the whole step through `integrate::make("implicit-euler-linearized", ..)`
//!
//! each with `SolverSettings.parallel` false (`seq`: one factorization on one thread) and true
//! (`par`: the two-domain Cholesky of `linalg::split` on rayon's threads; in the whole step also
//! the force beside the assembly). Assembly does not read the flag: its `seq`/`par` pair runs the same
//! code and shows the noise. A last group, `assembly-parts` (sequential only), splits the assembly
//! into zeroing the values, the element kernels alone (a sink that drops the blocks), the assembly
//! without the product term, the force evaluation of the step, and the full assembly with the
//! springs sorted by particle (`node-order`) instead of family by family (the peer's order).
//! The group `ordering-nd` repeats factorization, solve and step (sequential) with
//! `SolverSettings.ordering = NestedDissection` instead of the default AMD.
//!
//! Every phase is measured at the same state: the cloth after 10 steps from rest (falling, springs
//! stretched). The whole step restarts from a copy of that state each iteration (the copy is not
//! timed). Run: `cargo bench --bench cloth_step`; medians are in
//! `target/criterion/<group>/<seq|par>/<N>/new/estimates.json`.

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, SamplingMode};
use std::hint::black_box;
use std::time::{Duration, Instant};
use stiffbench::bench::{p1_cloth, p1_cloth_with_springs, p1_spring_pairs, P1_H};
use stiffbench::integrate::{self, Integrator, Options};
use stiffbench::linalg::{ImplicitMatrix, LinearSolver, Ordering, SolveCounts, SolverSettings};
use stiffbench::model::{JacobianSink, Stiffness};
use stiffbench::state::State;
use stiffbench::system::System;

const SIZES: [usize; 4] = [32, 64, 128, 256];
/// steps from rest before measuring
const WARM_STEPS: usize = 10;
const MODE: Stiffness = Stiffness::Projected;

fn options(parallel: bool) -> Options {
    options_with(parallel, Ordering::default())
}

fn options_with(parallel: bool, ordering: Ordering) -> Options {
    Options {
        stiffness: MODE,
        solver: SolverSettings {
            parallel,
            ordering,
            ..SolverSettings::default()
        },
        ..Options::default()
    }
}

fn label(parallel: bool) -> &'static str {
    if parallel {
        "par"
    } else {
        "seq"
    }
}

/// The cloth after `WARM_STEPS` steps, with a matrix, solver and right-hand side ready at that
/// state, exactly as the linearized step prepares them.
struct Fixture {
    sys: System,
    state: State,
    matrix: ImplicitMatrix,
    solver: LinearSolver,
    f: Vec<f64>,
    y: Vec<f64>,
    rhs: Vec<f64>,
}

impl Fixture {
    fn new(n: usize, parallel: bool) -> Self {
        Self::with(n, options(parallel))
    }

    fn with(n: usize, opts: Options) -> Self {
        let (sys, mut state) = p1_cloth(n);
        let mut it = make(&sys, &opts);
        for _ in 0..WARM_STEPS {
            it.step(&sys, &mut state, P1_H).expect("warm-up step");
        }
        let matrix = ImplicitMatrix::new(&sys, MODE).expect("pattern");
        let solver = LinearSolver::new(&matrix, opts.solver).expect("symbolic");
        let nv = sys.nv();
        let nf = matrix.n();
        let mut fx = Fixture {
            sys,
            state,
            matrix,
            solver,
            f: vec![0.0; nv],
            y: vec![0.0; nv],
            rhs: vec![0.0; nf],
        };
        fx.assemble();
        fx.make_rhs();
        let mut counts = SolveCounts::default();
        fx.solver.factor(&fx.matrix, &mut counts).expect("factor");
        fx
    }

    /// What the step does before the factorization, minus the force: `y = 0`, then the assembly
    /// of `A = M - h^2 dfdx` with `y += dfdx v`.
    fn assemble(&mut self) {
        let s = &self.state;
        self.y.iter_mut().for_each(|e| *e = 0.0);
        self.matrix.assemble(
            &self.sys,
            s.t,
            &s.x,
            &s.v,
            MODE,
            P1_H,
            P1_H * P1_H,
            Some((&s.v, &mut self.y)),
        );
    }

    fn make_rhs(&mut self) {
        let s = &self.state;
        self.sys.force(s.t, &s.x, &s.v, &mut self.f);
        for (o, &d) in self.rhs.iter_mut().zip(&self.matrix.dof_of) {
            *o = P1_H * (self.f[d] + P1_H * self.y[d]);
        }
    }
}

fn make(sys: &System, opts: &Options) -> Box<dyn Integrator> {
    integrate::make("implicit-euler-linearized", sys, opts)
        .expect("known integrator")
        .expect("set-up")
}

/// A sink that drops the blocks (reads one value so that they are computed): the element kernels alone.
struct NullSink(f64);
impl JacobianSink for NullSink {
    #[inline(never)]
    fn add_block(&mut self, dofs: &[usize], dfdx: Option<&[f64]>, _dfdv: Option<&[f64]>) {
        if let Some(x) = dfdx {
            self.0 += x[0] + dofs[0] as f64;
        }
    }
    #[inline(never)]
    fn add_pair_block(&mut self, dofs: &[usize], bx: &[f64; 9], _bv: Option<&[f64; 9]>) {
        self.0 += bx[0] + dofs[0] as f64;
    }
}

fn print_sizes() {
    println!(
        "P1 cloth, implicit-euler-linearized, h = 1/60, projected stiffness; {WARM_STEPS} steps from rest"
    );
    println!(
        "{:>5} {:>9} {:>9} {:>11} {:>11} {:>11} {:>9} {:>12}",
        "N", "springs", "unknowns", "nnz(A)", "nnz(A_low)", "nnz(L)", "L/A_low", "setup (ms)"
    );
    // one line per ordering: AMD, then nested dissection
    for (n, ordering) in SIZES
        .iter()
        .flat_map(|&n| [(n, Ordering::Amd), (n, Ordering::NestedDissection)])
    {
        let (sys, _) = p1_cloth(n);
        let t0 = Instant::now();
        let m = ImplicitMatrix::new(&sys, MODE).expect("pattern");
        let settings = SolverSettings {
            ordering,
            ..SolverSettings::default()
        };
        let solver = LinearSolver::new(&m, settings).expect("symbolic");
        let setup = t0.elapsed();
        let nnz_l = match &solver {
            LinearSolver::Direct(d) => d.nnz_l(),
            LinearSolver::Cg(_) => 0,
        };
        let nnz = m.nnz();
        let low = (nnz + m.n()) / 2;
        println!(
            "{:>5} {:>9} {:>9} {:>11} {:>11} {:>11} {:>9.2} {:>12.1} {}",
            n,
            sys.forces[0].len(),
            m.n(),
            nnz,
            low,
            nnz_l,
            nnz_l as f64 / low as f64,
            setup.as_secs_f64() * 1e3,
            ordering.name()
        );
    }
}

fn cloth_step(c: &mut Criterion) {
    print_sizes();
    // `CLOTH_SIZES=32,64` restricts the sizes (N = 256 takes about a minute of the run)
    let sizes: Vec<usize> = match std::env::var("CLOTH_SIZES") {
        Ok(v) => v
            .split(',')
            .map(|s| s.trim().parse().expect("CLOTH_SIZES=32,64,.."))
            .collect(),
        Err(_) => SIZES.to_vec(),
    };
    let config = |g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>| {
        g.sample_size(10)
            .warm_up_time(Duration::from_millis(300))
            .measurement_time(Duration::from_millis(1500))
            .sampling_mode(SamplingMode::Flat);
    };

    let mut fixtures: Vec<(usize, bool, Fixture)> = Vec::new();
    for &n in &sizes {
        for parallel in [false, true] {
            fixtures.push((n, parallel, Fixture::new(n, parallel)));
        }
    }

    {
        let mut g = c.benchmark_group("assembly");
        config(&mut g);
        for (n, parallel, fx) in fixtures.iter_mut() {
            g.bench_function(BenchmarkId::new(label(*parallel), *n), |b| {
                b.iter(|| fx.assemble())
            });
        }
        g.finish();
    }
    {
        let mut g = c.benchmark_group("factorization");
        config(&mut g);
        for (n, parallel, fx) in fixtures.iter_mut() {
            let mut counts = SolveCounts::default();
            g.bench_function(BenchmarkId::new(label(*parallel), *n), |b| {
                b.iter(|| fx.solver.factor(&fx.matrix, &mut counts).expect("factor"))
            });
        }
        g.finish();
    }
    {
        let mut g = c.benchmark_group("solve");
        config(&mut g);
        for (n, parallel, fx) in fixtures.iter_mut() {
            let mut counts = SolveCounts::default();
            let rhs = fx.rhs.clone();
            let (solver, matrix) = (&mut fx.solver, &fx.matrix);
            g.bench_function(BenchmarkId::new(label(*parallel), *n), |b| {
                b.iter_batched_ref(
                    || rhs.clone(),
                    |r| solver.solve(matrix, r, &mut counts).expect("solve"),
                    BatchSize::SmallInput,
                )
            });
        }
        g.finish();
    }
    {
        let mut g = c.benchmark_group("step");
        config(&mut g);
        for (n, parallel, fx) in fixtures.iter_mut() {
            let mut it = make(&fx.sys, &options(*parallel));
            let (sys, state) = (&fx.sys, &fx.state);
            g.bench_function(BenchmarkId::new(label(*parallel), *n), |b| {
                b.iter_batched_ref(
                    || state.clone(),
                    |s| it.step(sys, s, P1_H).expect("step"),
                    BatchSize::SmallInput,
                )
            });
        }
        g.finish();
    }
    {
        // the nested-dissection ordering (sequential): factorization, solve and whole step, against
        // the `factorization`, `solve` and `step` groups (AMD, the default)
        let mut g = c.benchmark_group("ordering-nd");
        config(&mut g);
        for &n in &sizes {
            let mut fx = Fixture::with(n, options_with(false, Ordering::NestedDissection));
            let mut counts = SolveCounts::default();
            g.bench_function(BenchmarkId::new("factorization", n), |b| {
                b.iter(|| fx.solver.factor(&fx.matrix, &mut counts).expect("factor"))
            });
            let rhs = fx.rhs.clone();
            let (solver, matrix) = (&mut fx.solver, &fx.matrix);
            g.bench_function(BenchmarkId::new("solve", n), |b| {
                b.iter_batched_ref(
                    || rhs.clone(),
                    |r| solver.solve(matrix, r, &mut counts).expect("solve"),
                    BatchSize::SmallInput,
                )
            });
            let mut it = make(&fx.sys, &options_with(false, Ordering::NestedDissection));
            let (sys, state) = (&fx.sys, &fx.state);
            g.bench_function(BenchmarkId::new("step", n), |b| {
                b.iter_batched_ref(
                    || state.clone(),
                    |s| it.step(sys, s, P1_H).expect("step"),
                    BatchSize::SmallInput,
                )
            });
        }
        g.finish();
    }
    {
        let mut g = c.benchmark_group("assembly-parts");
        config(&mut g);
        for (n, _, fx) in fixtures.iter_mut().filter(|(_, p, _)| !*p) {
            g.bench_function(BenchmarkId::new("zero-values", *n), |b| {
                b.iter(|| fx.matrix.a.val_mut().iter_mut().for_each(|a| *a = 0.0))
            });
            let (sys, s) = (&fx.sys, &fx.state);
            g.bench_function(BenchmarkId::new("kernels-only", *n), |b| {
                b.iter(|| {
                    let mut sink = NullSink(0.0);
                    sys.add_jacobians(s.t, &s.x, &s.v, MODE, &mut sink);
                    black_box(sink.0)
                })
            });
            let matrix = &mut fx.matrix;
            g.bench_function(BenchmarkId::new("no-product", *n), |b| {
                b.iter(|| matrix.assemble(sys, s.t, &s.x, &s.v, MODE, P1_H, P1_H * P1_H, None))
            });
            let f = &mut fx.f;
            g.bench_function(BenchmarkId::new("force", *n), |b| {
                b.iter(|| sys.force(s.t, &s.x, &s.v, f))
            });
            // the same cloth and state with the springs sorted by their first particle (node-major)
            // instead of family by family: the effect of the element order on the scatter's caching
            let mut pairs: Vec<(usize, usize)> = p1_spring_pairs(*n)
                .into_iter()
                .map(|(a, b)| (a.min(b), a.max(b)))
                .collect();
            pairs.sort_unstable();
            let (sys2, _) = p1_cloth_with_springs(*n, &pairs);
            let mut m2 = ImplicitMatrix::new(&sys2, MODE).expect("pattern");
            let mut y2 = vec![0.0; sys2.nv()];
            g.bench_function(BenchmarkId::new("node-order", *n), |b| {
                b.iter(|| {
                    y2.iter_mut().for_each(|e| *e = 0.0);
                    m2.assemble(
                        &sys2,
                        s.t,
                        &s.x,
                        &s.v,
                        MODE,
                        P1_H,
                        P1_H * P1_H,
                        Some((&s.v, &mut y2)),
                    )
                })
            });
        }
        g.finish();
    }
}

criterion_group!(benches, cloth_step);
criterion_main!(benches);
