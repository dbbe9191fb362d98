//! The P1 cloth (`stiffbench::bench::p1_cloth`) stepped a few times with `implicit-euler-linearized`,
//! for the memory and scaling figures of docs/performance.md (peak resident memory under
//! `/usr/bin/time -v`; per-step wall times printed):
//!
//! ```text
//! cargo build --release --example p1_cloth
//! /usr/bin/time -v target/release/examples/p1_cloth --n 256 --steps 3 [--ordering amd|nd] [--par]
//!     [--refactor-every K [--cg-tol TOL] [--compare]]
//! ```
//! Prints the size, nnz(L), the set-up time (pattern, ordering and symbolic analysis) and each
//! step's time; with `--compare` also runs the same steps with fresh factorizations and reports the
//! relative difference of the positions (the accuracy of `--refactor-every`, or of the two-domain
//! solver of `--par`, against sequential fresh factorizations).

use std::time::Instant;
use stiffbench::bench::{p1_cloth, P1_H};
use stiffbench::integrate::{self, Options};
use stiffbench::linalg::{ImplicitMatrix, LinearSolver, Ordering, SolverSettings};
use stiffbench::model::Stiffness;

fn main() {
    let mut n = 64usize;
    let mut steps = 3usize;
    let mut settings = SolverSettings::default();
    let mut compare = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().unwrap_or_else(|| panic!("{a} needs a value"));
        match a.as_str() {
            "--n" => n = val().parse().expect("--n N"),
            "--steps" => steps = val().parse().expect("--steps S"),
            "--ordering" => {
                settings.ordering = match val().as_str() {
                    "amd" => Ordering::Amd,
                    "nd" => Ordering::NestedDissection,
                    o => panic!("unknown ordering {o} (amd, nd)"),
                }
            }
            "--refactor-every" => settings.refactor_every = val().parse().expect("--refactor-every K"),
            "--cg-tol" => settings.cg_tol = val().parse().expect("--cg-tol TOL"),
            "--par" => settings.parallel = true,
            "--compare" => compare = true,
            _ => panic!("unknown argument {a}"),
        }
    }
    let (sys, state0) = p1_cloth(n);
    let t0 = Instant::now();
    let m = ImplicitMatrix::new(&sys, Stiffness::Projected).expect("pattern");
    let solver = LinearSolver::new(&m, settings).expect("symbolic");
    let setup = t0.elapsed().as_secs_f64() * 1e3;
    let (nnz_l, split) = match &solver {
        LinearSolver::Direct(d) => (d.nnz_l(), d.split().map(|s| s.sizes())),
        LinearSolver::Cg(_) => (0, None),
    };
    drop(solver);
    drop(m);
    println!(
        "N = {n}: {} unknowns, nnz(L) = {nnz_l} ({:.0} MB), ordering {}, set-up {setup:.0} ms",
        3 * (n * n - 2),
        nnz_l as f64 * 8e-6,
        settings.ordering.name()
    );
    if let Some([n1, n2, ns]) = split {
        println!("two domains: interiors {n1} and {n2}, separator {ns} coordinates");
    }
    let run = |settings: SolverSettings, label: &str| {
        let opts = Options {
            stiffness: Stiffness::Projected,
            solver: settings,
            ..Options::default()
        };
        let mut state = state0.clone();
        let mut it = integrate::make("implicit-euler-linearized", &sys, &opts)
            .expect("known")
            .expect("set-up");
        let mut times = Vec::new();
        let mut cg = 0;
        let mut per_step = Vec::new();
        for _ in 0..steps {
            let t = Instant::now();
            let stats = it.step(&sys, &mut state, P1_H).expect("step");
            times.push(t.elapsed().as_secs_f64() * 1e3);
            cg += stats.cg_iterations;
            per_step.push(stats.cg_iterations);
        }
        if cg > 0 {
            println!("{label}: CG iterations per step {per_step:?}");
        }
        let mut sorted = times.clone();
        sorted.sort_by(f64::total_cmp);
        println!(
            "{label}: {steps} steps, median {:.3} ms, CG iterations {cg}; steps (ms): {}",
            sorted[steps / 2],
            times
                .iter()
                .map(|t| format!("{t:.1}"))
                .collect::<Vec<_>>()
                .join(" ")
        );
        state
    };
    let s = run(settings, "steps");
    if compare {
        let fresh = run(
            SolverSettings {
                refactor_every: 1,
                parallel: false,
                ..settings
            },
            "fresh",
        );
        let num: f64 = s.x.iter().zip(&fresh.x).map(|(a, b)| (a - b).powi(2)).sum();
        let den: f64 = fresh.x.iter().map(|b| b * b).sum();
        let dv: f64 = s.v.iter().zip(&fresh.v).map(|(a, b)| (a - b).powi(2)).sum();
        let vn: f64 = fresh.v.iter().map(|b| b * b).sum();
        println!(
            "relative difference after {steps} steps: positions {:.3e}, velocities {:.3e}",
            (num / den).sqrt(),
            (dv / vn).sqrt()
        );
    }
}
