//! The run loop: divergence as data, energy bookkeeping, momenta, and the fallbacks of the linear
//! solver, on systems built in code.

mod common;

use stiffbench::model::gravity::Gravity;
use stiffbench::model::soft::Element;
use stiffbench::model::spring::Spring;
use stiffbench::model::{Force, SoftCondition, Stiffness};
use stiffbench::run::{simulate, RunConfig};
use stiffbench::state::State;
use stiffbench::system::System;

/// A horizontal chain at height zero, released from rest, its first particle fixed: E(0) = 0
/// exactly (gravity's potential is zero at z = 0, springs at rest, no motion).
fn horizontal_chain(n: usize, ks: f64) -> (System, State) {
    let dim = 3;
    let masses = vec![0.01; n];
    let mut fixed = vec![false; n];
    fixed[0] = true;
    let springs = (0..n - 1)
        .map(|i| Element {
            cond: Spring::between(dim, i, i + 1, 0.125),
            ks,
            kd: 0.0,
        })
        .collect();
    let forces: Vec<Box<dyn Force>> = vec![
        Box::new(SoftCondition::new("spring", dim, springs)),
        Box::new(Gravity::new(dim, &[0.0, 0.0, -9.81], &masses, &fixed)),
    ];
    let sys = common::particles(dim, &masses, &fixed, forces);
    let mut x = vec![0.0; n * dim];
    for p in 0..n {
        x[p * dim] = p as f64 * 0.125; // exact in binary: the springs start exactly at rest
    }
    (
        sys,
        State {
            t: 0.0,
            x,
            v: vec![0.0; n * dim],
        },
    )
}

#[test]
fn a_chain_released_from_zero_energy_is_not_a_divergence() {
    let (sys, s) = horizontal_chain(10, 1e3);
    for name in ["implicit-euler", "symplectic-euler", "velocity-verlet", "bdf2"] {
        let dt = if name.starts_with("implicit") || name == "bdf2" {
            1.0 / 60.0
        } else {
            1e-3
        };
        let o = simulate(&sys, s.clone(), &RunConfig::new(name, dt, 1.0));
        assert_eq!(o.summary.energy.initial, 0.0);
        assert_eq!(o.summary.status, "completed", "{name}: {:?}", o.summary.reason);
        assert!(
            o.summary.energy.max_rel_drift.is_none(),
            "E(0) = 0: relative drift is null"
        );
        // the chain fell and swings: kinetic energy was made from gravity's potential, the total
        // stayed near zero
        let rows: Vec<&[f64]> = o.record.energy.chunks(o.record.energy_width()).collect();
        let min_pot = rows.iter().map(|r| r[2]).fold(f64::INFINITY, f64::min);
        let max_total = rows.iter().map(|r| r[3]).fold(f64::NEG_INFINITY, f64::max);
        assert!(
            min_pot < -0.05 && max_total < 1e-3,
            "{name}: min potential {min_pot} max total {max_total}"
        );
    }
}

#[test]
fn an_explicit_blow_up_is_recorded_with_its_step_and_time() {
    let (sys, s) = horizontal_chain(10, 1e8);
    let o = simulate(&sys, s, &RunConfig::new("explicit-euler", 1.0 / 60.0, 1.0));
    assert_eq!(o.summary.status, "diverged");
    let d = o.summary.divergence.clone().unwrap();
    assert!(d.step >= 1 && d.step < 60);
    assert!((d.t - (d.step - 1) as f64 / 60.0).abs() < 1e-12);
    let reason = o.summary.reason.clone().unwrap();
    assert!(reason.contains(&format!("at step {}", d.step)), "{reason}");
    assert!(
        reason.contains("energy blow-up") || reason.contains("non-finite"),
        "{reason}"
    );
    assert_eq!(o.summary.steps, d.step.min(o.summary.steps));
}

#[test]
fn a_newton_failure_is_recorded() {
    let (sys, s) = horizontal_chain(10, 1e6);
    let mut cfg = RunConfig::new("implicit-euler", 1.0 / 30.0, 1.0);
    cfg.opts.newton_max_iter = 1;
    cfg.opts.newton_tol = 1e-14;
    let o = simulate(&sys, s, &cfg);
    assert_eq!(o.summary.status, "diverged");
    let reason = o.summary.reason.unwrap();
    assert!(
        reason.contains("Newton did not converge in 1 iterations"),
        "{reason}"
    );
    assert_eq!(o.summary.divergence.unwrap().step, 1);
}

#[test]
fn exact_stiffness_of_compressed_springs_falls_back_or_reports() {
    // A 2D chain squeezed to half its rest length: the exact stiffness is indefinite
    // (transverse eigenvalue ks (1 - L/l) = -ks), so Cholesky meets a non-positive pivot.
    let dim = 2;
    let n = 6;
    let masses = vec![1e-3; n];
    let mut fixed = vec![false; n];
    fixed[0] = true;
    let springs = (0..n - 1)
        .map(|i| Element {
            cond: Spring::between(dim, i, i + 1, 0.2),
            ks: 1e4,
            kd: 0.0,
        })
        .collect();
    let sys = common::particles(
        dim,
        &masses,
        &fixed,
        vec![Box::new(SoftCondition::new("spring", dim, springs))],
    );
    let mut x = vec![0.0; n * dim];
    for p in 0..n {
        x[p * dim] = p as f64 * 0.1;
        x[p * dim + 1] = if p % 2 == 1 { 1e-3 } else { 0.0 };
    }
    let s = State {
        t: 0.0,
        x,
        v: vec![0.0; n * dim],
    };
    for (stiffness, name) in [(Stiffness::Exact, "exact"), (Stiffness::Projected, "projected")] {
        let mut cfg = RunConfig::new("implicit-euler-linearized", 1e-2, 0.05);
        cfg.opts.stiffness = stiffness;
        let o = simulate(&sys, s.clone(), &cfg);
        // either the fallback solved it (status completed, and the state stayed finite), or the run
        // recorded why the linear algebra failed; never a panic or a silent NaN
        match o.summary.status.as_str() {
            "completed" => assert!(o.state.is_finite(), "{name}"),
            _ => {
                let r = o.summary.reason.unwrap();
                assert!(
                    r.contains("factorization")
                        || r.contains("inaccurate")
                        || r.contains("energy")
                        || r.contains("non-finite"),
                    "{name}: {r}"
                );
            }
        }
        assert_eq!(o.summary.stiffness, name);
    }
    // the projected run factors by Cholesky: exactly one factorization per step
    let mut cfg = RunConfig::new("implicit-euler-linearized", 1e-2, 0.05);
    cfg.opts.stiffness = Stiffness::Projected;
    let o = simulate(&sys, s, &cfg);
    assert_eq!(o.summary.stats.factorizations, 5);
}

#[test]
fn the_direct_solver_falls_back_from_cholesky_on_an_indefinite_matrix() {
    use stiffbench::linalg::{DirectSolver, Factorization, ImplicitMatrix};
    // one particle on an anchored compressed spring in 2D: A = M + h^2 K_exact has the transverse
    // entry m + h^2 ks (1 - L/l) < 0 for a large step
    let dim = 2;
    let spring = SoftCondition::new(
        "spring",
        dim,
        vec![Element {
            cond: Spring::anchored(dim, 0, &[0.0, 0.0], 1.0),
            ks: 100.0,
            kd: 0.0,
        }],
    );
    let sys = common::particles(dim, &[1.0], &[false], vec![Box::new(spring)]);
    let x = [0.5, 0.0];
    let v = [0.0, 0.0];
    let mut m = ImplicitMatrix::new(&sys, Stiffness::Exact).unwrap();
    let h = 1.0;
    m.assemble(&sys, 0.0, &x, &v, Stiffness::Exact, h, h * h, None);
    // A = diag(1 + 100, 1 + 100 (1 - 1/0.5)) = diag(101, -99)
    assert!((m.diag(0) - 101.0).abs() < 1e-12 && (m.diag(1) + 99.0).abs() < 1e-12);
    let mut d = DirectSolver::new(&m, false).unwrap();
    d.factor(&m).unwrap();
    assert_ne!(
        d.current,
        Factorization::Llt,
        "Cholesky cannot factor an indefinite matrix"
    );
    let mut rhs = vec![101.0, -198.0];
    d.solve(&m, &mut rhs).unwrap();
    assert!(
        (rhs[0] - 1.0).abs() < 1e-12 && (rhs[1] - 2.0).abs() < 1e-12,
        "{rhs:?}"
    );
}

#[test]
fn momentum_of_a_free_system() {
    // two particles on a spring, no gravity, no fixed particle: linear momentum is conserved exactly
    // by every integrator (internal forces cancel), angular momentum by the symplectic ones and the
    // midpoint rule (to round-off) -- and recorded in energy.csv's momentum columns
    let dim = 3;
    let spring = SoftCondition::new(
        "spring",
        dim,
        vec![Element {
            cond: Spring::between(dim, 0, 1, 1.0),
            ks: 50.0,
            kd: 0.0,
        }],
    );
    let sys = common::particles(dim, &[1.0, 2.0], &[false, false], vec![Box::new(spring)]);
    let s = State {
        t: 0.0,
        x: vec![0.0, 0.0, 0.0, 1.2, 0.0, 0.0],
        v: vec![0.0, 1.0, 0.0, 0.3, -0.5, 0.2],
    };
    for info in stiffbench::integrate::INTEGRATORS {
        let o = simulate(&sys, s.clone(), &RunConfig::new(info.name, 1e-2, 2.0));
        assert_eq!(o.summary.status, "completed");
        let w = o.record.energy_width();
        let rows: Vec<&[f64]> = o.record.energy.chunks(w).collect();
        let (first, last) = (rows[0], rows[rows.len() - 1]);
        let p0 = &first[w - 6..w - 3];
        let p1 = &last[w - 6..w - 3];
        // projective dynamics: its global solves conserve momentum to their round-off only
        let tol = if info.name == "projective-dynamics" {
            1e-10
        } else {
            1e-12
        };
        for k in 0..3 {
            assert!(
                (p0[k] - p1[k]).abs() < tol,
                "{}: linear momentum {p0:?} -> {p1:?}",
                info.name
            );
        }
        assert!((p0[0] - 0.6).abs() < 1e-15 && (p0[1] - 0.0).abs() < 1e-15);
        let l0 = &first[w - 3..];
        let l1 = &last[w - 3..];
        let dl = (0..3).map(|k| (l0[k] - l1[k]).abs()).fold(0.0, f64::max);
        if ["symplectic-euler", "velocity-verlet", "implicit-midpoint"].contains(&info.name) {
            assert!(dl < 1e-9, "{}: angular momentum drifted by {dl:e}", info.name);
        }
    }
}

#[test]
fn steps_end_exactly_at_t_end() {
    let sys = common::oscillator(1.0, 1.0, 0.0);
    let s = State {
        t: 0.0,
        x: vec![1.0, 0.0],
        v: vec![0.0, 0.0],
    };
    // 1.0 / 0.3 is not a whole number: four steps, the last one shorter
    let o = simulate(&sys, s, &RunConfig::new("rk4", 0.3, 1.0));
    assert_eq!(o.summary.steps, 4);
    assert_eq!(o.state.t, 1.0);
    assert!((o.state.x[0] - 1f64.cos()).abs() < 1e-3);
}

#[test]
fn variational_flags_agree_with_what_the_terms_provide() {
    // a term that says it is variational must provide a dissipation function and, if it depends on
    // position, a potential; the vortex (w(x) is not a gradient field) is the one that is not
    use stiffbench::model::drag::Drag;
    use stiffbench::model::field::{Field, FieldKind};
    let dim = 3;
    let m = [1.0, 2.0];
    let fixed = [false, false];
    let x = [0.1, 0.2, 0.3, 1.0, -0.5, 0.4];
    let v = [0.3, -0.1, 0.2, 0.0, 0.5, -0.2];
    let terms: Vec<(Box<dyn Force>, bool)> = vec![
        (
            Box::new(SoftCondition::new(
                "s",
                dim,
                vec![Element {
                    cond: Spring::between(dim, 0, 1, 0.5),
                    ks: 3.0,
                    kd: 0.2,
                }],
            )),
            true,
        ),
        (Box::new(Gravity::new(dim, &[0.0, 0.0, -9.81], &m, &fixed)), true),
        (Box::new(Drag::new(dim, 0.3, &fixed)), true),
        (
            Box::new(Field::new(
                dim,
                FieldKind::Wind {
                    velocity: [1.0, 0.0, 0.0],
                    gust: 0.2,
                    frequency: 1.0,
                },
                0.5,
                &m,
                &fixed,
            )),
            true,
        ),
        (
            Box::new(Field::new(
                dim,
                FieldKind::Attractor {
                    centre: [0.0; 3],
                    strength: 1.0,
                    eps: 0.1,
                },
                0.0,
                &m,
                &fixed,
            )),
            true,
        ),
        (
            Box::new(Field::new(
                dim,
                FieldKind::Vortex {
                    centre: [0.0; 3],
                    axis: [0.0, 0.0, 1.0],
                    strength: 1.0,
                    core: 0.1,
                },
                0.5,
                &m,
                &fixed,
            )),
            false,
        ),
    ];
    for (t, expected) in &terms {
        assert_eq!(t.variational(), *expected, "{}", t.name());
        if t.variational() {
            assert!(t.dissipation(0.3, &x, &v).is_some(), "{}", t.name());
            assert!(
                t.potential(&x).is_some() || t.velocity_dependent(),
                "{}",
                t.name()
            );
        }
    }
}
