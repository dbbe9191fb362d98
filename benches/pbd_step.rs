//! The position-based comparators' step on the P1 cloth (`benches/peers/README.md`, N = 64 by
//! default, `PBD_SIZES=32,64` to choose), h = 1/60, beside the linearized step (issue 15, speed):
//!
//! - `pbd-step/projective-dynamics-10/N`: one projective-dynamics step of 10 local/global
//!   iterations, its matrix factored before the timing (it is factored once per scene: the step
//!   is 10 local steps and 10 three-column triangular solve pairs, the three coordinates at once);
//! - `pbd-step/xpbd-10/N`: one XPBD step, 1 substep of 10 Gauss-Seidel sweeps;
//! - `pbd-step/implicit-euler-linearized/N`: one linearized implicit Euler step (assembly,
//!   factorization, solve), the `step/seq` of `benches/cloth_step.rs`.
//!
//! Every step starts from the cloth after 10 linearized steps from rest (the state is copied
//! outside the timing). Run: `cargo bench --bench pbd_step`; medians in
//! `target/criterion/pbd-step/<name>/<N>/new/estimates.json`. The peer's step:
//! `python3 benches/peers/cloth.py bench` (numpy + CHOLMOD, benches/peers/README.md).

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion};
use std::time::Duration;
use stiffbench::bench::{p1_cloth, P1_H};
use stiffbench::integrate::{self, Options};

const WARM_STEPS: usize = 10;

fn pbd_step(c: &mut Criterion) {
    let sizes: Vec<usize> = match std::env::var("PBD_SIZES") {
        Ok(v) => v
            .split(',')
            .map(|s| s.trim().parse().expect("PBD_SIZES=32,64,.."))
            .collect(),
        Err(_) => vec![64],
    };
    let mut g = c.benchmark_group("pbd-step");
    g.sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    for n in sizes {
        let (sys, mut state) = p1_cloth(n);
        let lin_opts = Options::default();
        let mut lin = integrate::make("implicit-euler-linearized", &sys, &lin_opts)
            .expect("a name")
            .expect("linearized");
        for _ in 0..WARM_STEPS {
            lin.step(&sys, &mut state, P1_H).expect("warm-up step");
        }
        for name in ["projective-dynamics", "xpbd", "implicit-euler-linearized"] {
            let mut opts = Options::default();
            opts.pbd.iterations = 10;
            let mut it = integrate::make(name, &sys, &opts).expect("a name").expect(name);
            // the first step factors projective dynamics' matrix (once per scene)
            it.step(&sys, &mut state.clone(), P1_H).expect("first step");
            let label = if name == "implicit-euler-linearized" {
                name.to_string()
            } else {
                format!("{name}-10")
            };
            g.bench_function(BenchmarkId::new(label, n), |b| {
                b.iter_batched_ref(
                    || state.clone(),
                    |s| it.step(&sys, s, P1_H).expect("step"),
                    BatchSize::SmallInput,
                )
            });
        }
    }
    g.finish();
}

criterion_group!(benches, pbd_step);
criterion_main!(benches);
