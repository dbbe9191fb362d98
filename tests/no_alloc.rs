//! The step loop does not allocate: every integrator, after its first step, takes further steps
//! without a single heap allocation (counted by a global allocator on this thread only).

mod common;

use stiffbench::integrate::{Options, INTEGRATORS};
use stiffbench::linalg::SolverKind;

use common::alloc::{allocations_during, Counting};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn no_integrator_allocates_in_its_step_loop() {
    // a damped chain with gravity: springs, damping and gravity all in play
    let (sys, state0) = common::hanging_chain(8, 0.01, 0.1, 1e3, 0.05);
    for solver in [SolverKind::Direct, SolverKind::Cg] {
        for info in INTEGRATORS {
            let mut opts = Options::default();
            opts.solver.kind = solver;
            let mut integ = common::make(info.name, &sys, &opts);
            let mut s = state0.clone();
            // warm-up: first steps may size caches (BDF2 history, Verlet's cached acceleration)
            for _ in 0..3 {
                integ.step(&sys, &mut s, 1e-3).unwrap();
            }
            let n = allocations_during(|| {
                for _ in 0..20 {
                    integ.step(&sys, &mut s, 1e-3).unwrap();
                }
            });
            assert_eq!(
                n, 0,
                "{} ({:?}) allocated {n} times in 20 steps",
                info.name, solver
            );
        }
    }
}

#[test]
fn constrained_steps_do_not_allocate() {
    // a chain of five rods from a fixed point, with a spring across two links: multipliers inside
    // RK4's force evaluations, SHAKE/RATTLE inside Verlet, the KKT system inside the implicit steps
    let mut text = String::from("dim = 3\ngravity = [0.0, 0.0, -9.81]\n");
    text += "[[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 0.1\nfixed = true\n";
    for i in 1..=5 {
        text += &format!(
            "[[particle]]\nx = [{}, 0.0, {}]\nmass = 0.1\n",
            0.2 * i as f64,
            0.02 * (i % 2) as f64
        );
        text += &format!("[[constraint]]\nkind = \"distance\"\na = {}\nb = {}\n", i - 1, i);
    }
    text += "[[spring]]\na = 1\nb = 3\nks = 50.0\n";
    for (method, integrator) in [
        ("multipliers", "rk4"),
        ("multipliers", "explicit-euler"),
        ("projection", "velocity-verlet"),
        ("projection", "symplectic-euler"),
        ("kkt", "implicit-euler"),
        ("kkt", "implicit-midpoint"),
        ("kkt", "bdf2"),
        ("kkt", "implicit-euler-linearized"),
    ] {
        let sc = stiffbench::scene::load_str(&text, "chain.toml", &[]).unwrap();
        let mut sys = sc.system;
        sys.constraints.settings.method = stiffbench::constraint::Method::from_name(method).unwrap();
        let mut integ = common::make(integrator, &sys, &Options::default());
        let mut s = sc.state.clone();
        for _ in 0..3 {
            integ.step(&sys, &mut s, 1e-3).unwrap();
        }
        let n = allocations_during(|| {
            for _ in 0..20 {
                integ.step(&sys, &mut s, 1e-3).unwrap();
            }
        });
        assert_eq!(n, 0, "{method} in {integrator} allocated {n} times in 20 steps");
    }
}

#[test]
fn the_counter_counts() {
    let n = allocations_during(|| {
        let v = vec![1.0f64; 100];
        std::hint::black_box(v);
    });
    assert_eq!(n, 1);
}
