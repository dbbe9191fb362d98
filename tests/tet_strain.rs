//! Tetrahedral strain (`src/model/tet_strain.rs`, lattice `strain_energy`): finite-difference
//! checks of its energy, gradient and stiffness on random and degenerate tetrahedra, rigid-motion
//! invariance, and projective dynamics' strain term against implicit Euler with Newton (issue 15).
#![allow(clippy::needless_range_loop)]

mod common;

use nalgebra::{DMatrix, Matrix3, Rotation3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use stiffbench::model::tet_strain::TetElement;
use stiffbench::model::Stiffness;
use stiffbench::run::{simulate, Outcome, RunConfig};
use stiffbench::scene::{self, Scene};

/// A tetrahedron with random rest shape (non-degenerate), `ks` in [1, 10].
fn random_tet(r: &mut ChaCha8Rng) -> TetElement {
    loop {
        let rest = common::fd::rand_vec(r, 12, -1.0, 1.0);
        let ks = r.random_range(1.0..10.0);
        if let Some(e) = TetElement::at_rest([0, 1, 2, 3], &rest, ks) {
            if e.volume > 0.02 {
                return e;
            }
        }
    }
}

fn grad(e: &TetElement, x: &[f64]) -> Vec<f64> {
    let mut g = vec![0.0; 12];
    e.gradient(x, &mut g);
    g
}

fn stiff(e: &TetElement, x: &[f64], mode: Stiffness) -> DMatrix<f64> {
    let mut k = vec![0.0; 144];
    e.stiffness(x, mode, &mut k);
    DMatrix::from_row_slice(12, 12, &k)
}

/// The largest relative error of `a` against `b` (scaled by `b`'s largest entry).
fn rel(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / scale
}

/// Central differences of the energy (gradient) and of the gradient (stiffness) at `x`.
fn fd(e: &TetElement, x: &[f64], h: f64) -> (Vec<f64>, DMatrix<f64>) {
    let mut g = vec![0.0; 12];
    let mut k = DMatrix::zeros(12, 12);
    for i in 0..12 {
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[i] += h;
        xm[i] -= h;
        g[i] = (e.energy(&xp) - e.energy(&xm)) / (2.0 * h);
        let (gp, gm) = (grad(e, &xp), grad(e, &xm));
        for j in 0..12 {
            k[(j, i)] = (gp[j] - gm[j]) / (2.0 * h);
        }
    }
    (g, k)
}

/// Deformed positions: `F0` applied to the rest positions of `e` (read back from its `g`), plus
/// noise of size `noise`.
fn deformed(e: &TetElement, f0: &Matrix3<f64>, noise: f64, r: &mut ChaCha8Rng) -> Vec<f64> {
    // rest positions with a at the origin: X_b - X_a = columns of Dm = (rows of g)^-1
    let ginv = Matrix3::from_rows(&[
        nalgebra::RowVector3::from(e.g[1]),
        nalgebra::RowVector3::from(e.g[2]),
        nalgebra::RowVector3::from(e.g[3]),
    ]);
    let dm = ginv.try_inverse().unwrap();
    let mut x = vec![0.0; 12];
    for k in 1..4 {
        let p = f0 * dm.column(k - 1);
        x[3 * k..3 * k + 3].copy_from_slice(p.as_slice());
    }
    for xi in &mut x {
        *xi += noise * r.random_range(-1.0..1.0);
    }
    x
}

fn min_eig(k: &DMatrix<f64>) -> f64 {
    let s = (k + k.transpose()) * 0.5;
    s.symmetric_eigenvalues()
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min)
}

/// Checks gradient and exact stiffness against central differences, the projected stiffness
/// for PSD, and the Gauss-Newton one against `ks V A^T A`; returns the largest errors.
fn check(label: &str, e: &TetElement, x: &[f64]) -> (f64, f64) {
    let scale = 1.0 + x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let (g_fd, k_fd) = fd(e, x, 1e-6 * scale);
    let (g, k) = (grad(e, x), stiff(e, x, Stiffness::Exact));
    let eg = rel(&g, &g_fd);
    let ek = rel(k.as_slice(), k_fd.as_slice());
    assert!(eg < 1e-6, "{label}: gradient {eg:e}");
    assert!(ek < 1e-5, "{label}: exact stiffness {ek:e}");
    let kp = stiff(e, x, Stiffness::Projected);
    let norm = kp.amax();
    assert!(
        min_eig(&kp) > -1e-10 * norm,
        "{label}: projected not PSD: {}",
        min_eig(&kp)
    );
    let kg = stiff(e, x, Stiffness::GaussNewton);
    for a in 0..4 {
        for b in 0..4 {
            let gg: f64 = (0..3).map(|i| e.g[a][i] * e.g[b][i]).sum();
            for i in 0..3 {
                for j in 0..3 {
                    let want = if i == j { e.ks * e.volume * gg } else { 0.0 };
                    assert!((kg[(3 * a + i, 3 * b + j)] - want).abs() <= 1e-12 * (1.0 + want.abs()));
                }
            }
        }
    }
    // translation invariance: the forces sum to zero
    for a in 0..3 {
        let s: f64 = (0..4).map(|k| g[3 * k + a]).sum();
        assert!(
            s.abs() < 1e-10 * (1.0 + g.iter().fold(0.0f64, |m, v| m.max(v.abs()))),
            "{label}"
        );
    }
    (eg, ek)
}

#[test]
fn tet_strain_derivatives_match_finite_differences_on_random_and_degenerate_tets() {
    let mut r = common::fd::rng(21);
    let mut worst = (0.0f64, 0.0f64);
    let mut checked = 0;
    for case in 0..40 {
        let e = random_tet(&mut r);
        let f0 = match case % 5 {
            // random general deformation
            0 => Matrix3::from_fn(|_, _| r.random_range(-1.5..1.5)),
            // stretched: all s_p + s_q >= 2, projected == exact
            1 => Matrix3::from_diagonal(&Vector3::new(1.6, 1.3, 1.1)),
            // flat: rank 2
            2 => Matrix3::from_diagonal(&Vector3::new(1.2, 0.8, 0.0)),
            // nearly flat
            3 => Matrix3::from_diagonal(&Vector3::new(1.1, 0.9, 1e-4)),
            // inverted
            _ => Matrix3::from_diagonal(&Vector3::new(1.3, 0.9, -0.4)),
        };
        let rot = Rotation3::from_scaled_axis(Vector3::new(
            r.random_range(-3.0..3.0),
            r.random_range(-3.0..3.0),
            r.random_range(-3.0..3.0),
        ));
        let noise = if case % 5 == 0 {
            0.0
        } else {
            1e-3 * (case % 5 != 2) as u8 as f64
        };
        let x = deformed(&e, &(rot.matrix() * f0), noise, &mut r);
        let (eg, ek) = check(&format!("case {case}"), &e, &x);
        worst = (worst.0.max(eg), worst.1.max(ek));
        if case % 5 == 1 {
            let d = stiff(&e, &x, Stiffness::Projected) - stiff(&e, &x, Stiffness::Exact);
            assert!(
                d.amax() < 1e-12 * stiff(&e, &x, Stiffness::Exact).amax(),
                "case {case}"
            );
        }
        if case % 5 == 3 {
            // compressed: the exact stiffness is indefinite there, the projection is not a copy
            assert!(min_eig(&stiff(&e, &x, Stiffness::Exact)) < 0.0, "case {case}");
        }
        checked += 1;
    }
    assert_eq!(checked, 40);
    eprintln!(
        "worst relative errors: gradient {:.2e}, stiffness {:.2e}",
        worst.0, worst.1
    );
}

#[test]
fn an_inverted_tet_has_the_closed_form_energy() {
    // F = diag(2, 1.5, -0.5): the closest rotation is I (proper singular values 2, 1.5, -0.5),
    // E = ks V / 2 ((2 - 1)^2 + (1.5 - 1)^2 + (-0.5 - 1)^2) = 1.75 ks V
    let mut r = common::fd::rng(5);
    let e = random_tet(&mut r);
    let x = deformed(
        &e,
        &Matrix3::from_diagonal(&Vector3::new(2.0, 1.5, -0.5)),
        0.0,
        &mut r,
    );
    let want = 1.75 * e.ks * e.volume;
    assert!(
        (e.energy(&x) - want).abs() < 1e-12 * want,
        "{} vs {want}",
        e.energy(&x)
    );
    // a flat one, F = diag(1, 1, 0): E = ks V / 2
    let x = deformed(
        &e,
        &Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0)),
        0.0,
        &mut r,
    );
    let want = 0.5 * e.ks * e.volume;
    assert!((e.energy(&x) - want).abs() < 1e-12 * want);
}

#[test]
fn rigid_motions_have_zero_strain_energy_and_force() {
    let mut r = common::fd::rng(8);
    for _ in 0..50 {
        let e = random_tet(&mut r);
        let rot = Rotation3::from_scaled_axis(Vector3::new(
            r.random_range(-3.1..3.1),
            r.random_range(-3.1..3.1),
            r.random_range(-3.1..3.1),
        ));
        let mut x = deformed(&e, rot.matrix(), 0.0, &mut r);
        let shift = common::fd::rand_vec(&mut r, 3, -10.0, 10.0);
        for k in 0..4 {
            for a in 0..3 {
                x[3 * k + a] += shift[a];
            }
        }
        let w = e.ks * e.volume;
        assert!(e.energy(&x) < 1e-20 * w, "E = {}", e.energy(&x));
        let g = grad(&e, &x);
        let gmax = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(gmax < 1e-12 * w * 10.0, "|f| = {gmax}");
        // and a stretch does cost energy (the test can fail)
        let s = deformed(&e, &(rot.matrix() * 1.1), 0.0, &mut r);
        assert!(e.energy(&s) > 1e-3 * w);
    }
}

fn load(text: &str) -> Scene {
    scene::load_str(text, "test.toml", &[]).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

fn run(sc: &Scene, integrator: &str, dt: f64, t_end: f64) -> Outcome {
    let mut cfg = RunConfig::new(integrator, dt, t_end);
    cfg.every = 10;
    sc.integrator.apply(&mut cfg.opts);
    simulate(&sc.system, sc.state.clone(), &cfg)
}

/// A beam of 5 x 2 x 2 particles (4 cells, 20 tetrahedra), 0.4 m along x, pinned at its x = 0
/// face, hanging under gravity, with strain stiffness `ks` and `extra` lines in `[integrator]`.
fn beam(ks: f64, extra: &str) -> String {
    format!(
        "gravity = [0.0, 0.0, -9.81]\n[integrator]\n{extra}\n[[lattice]]\nn = [5, 2, 2]\n\
         size = [0.4, 0.1, 0.1]\nmass = 1.0\nstrain_energy = {{ ks = {ks} }}\npin = [0, 5, 10, 15]\n"
    )
}

fn max_distance(a: &[f64], b: &[f64]) -> f64 {
    a.chunks(3)
        .zip(b.chunks(3))
        .map(|(p, q)| p.iter().zip(q).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt())
        .fold(0.0, f64::max)
}

#[test]
fn projective_dynamics_with_tet_strain_converges_to_backward_euler() {
    let h = 1.0 / 60.0;
    let t_end = 10.0 * h;
    let ks = 2e4;
    let newton = run(&load(&beam(ks, "")), "implicit-euler", h, t_end);
    assert_eq!(newton.summary.status, "completed", "{:?}", newton.summary.reason);
    let pd = run(
        &load(&beam(ks, "iterations = 500")),
        "projective-dynamics",
        h,
        t_end,
    );
    assert_eq!(pd.summary.status, "completed", "{:?}", pd.summary.reason);
    assert_eq!(pd.summary.steps, 10);
    let d = max_distance(&pd.state.x, &newton.state.x);
    assert!(
        d < 1e-5,
        "PD at 500 iterations is {d:.3e} m from Newton's backward Euler"
    );
    // the beam moved: its free end sagged
    let sag = max_distance(&newton.state.x, &load(&beam(ks, "")).state.x);
    assert!(sag > 0.01, "the beam sagged only {sag} m");
    // few iterations are visibly off
    let few = run(
        &load(&beam(ks, "iterations = 3")),
        "projective-dynamics",
        h,
        t_end,
    );
    let d3 = max_distance(&few.state.x, &newton.state.x);
    assert!(d3 > 100.0 * d, "3 iterations: {d3:.3e} m, 500: {d:.3e} m");
    eprintln!("PD vs Newton: 500 it. {d:.3e} m, 3 it. {d3:.3e} m, sag {sag:.3e} m");
}

#[test]
fn projective_dynamics_factors_once_with_tetrahedra() {
    let h = 1.0 / 60.0;
    let o = run(
        &load(&beam(1e5, "iterations = 7")),
        "projective-dynamics",
        h,
        30.0 * h,
    );
    assert_eq!(o.summary.status, "completed", "{:?}", o.summary.reason);
    let s = &o.summary.stats;
    assert_eq!(o.summary.steps, 30);
    assert_eq!(s.factorizations, 1, "{s:?}");
    assert_eq!(s.newton_iterations, 30 * 7, "{s:?}");
    assert_eq!(s.linear_solves, 30 * 7 * 3, "{s:?}");
}

#[test]
fn xpbd_refuses_tet_strain_and_a_damped_strain_is_refused_by_key() {
    let o = run(&load(&beam(1e4, "")), "xpbd", 1.0 / 60.0, 0.1);
    assert_ne!(o.summary.status, "completed");
    let why = format!("{:?}", o.summary.reason);
    assert!(why.contains("tet-strain"), "{why}");
    let text = beam(1e4, "").replace("{ ks = 10000 }", "{ ks = 1e4, kd = 1.0 }");
    match scene::load_str(&text, "t.toml", &[]) {
        Ok(_) => panic!("a damped strain energy loaded"),
        Err(e) => assert!(e.to_string().contains("lattice[0].strain_energy.kd"), "{e}"),
    }
}

#[global_allocator]
static GLOBAL: common::alloc::Counting = common::alloc::Counting;

#[test]
fn tet_strain_steps_do_not_allocate() {
    let sc = load(&beam(2e4, ""));
    for name in ["projective-dynamics", "implicit-euler", "rk4"] {
        let mut opts = stiffbench::integrate::Options::default();
        opts.pbd.iterations = 20;
        let mut integ = common::make(name, &sc.system, &opts);
        let mut s = sc.state.clone();
        for _ in 0..3 {
            integ.step(&sc.system, &mut s, 1e-3).unwrap();
        }
        let n = common::alloc::allocations_during(|| {
            for _ in 0..10 {
                integ.step(&sc.system, &mut s, 1e-3).unwrap();
            }
        });
        assert_eq!(n, 0, "{name} allocated {n} times in 10 steps");
    }
}

#[test]
fn newton_with_the_exact_and_the_projected_strain_stiffness_reach_the_same_step() {
    // the exact stiffness (indefinite where the beam is compressed) and its projection give
    // Newton different iterates, the same converged backward Euler steps
    let h = 1.0 / 60.0;
    let sc = load(&beam(2e4, ""));
    let mut out = Vec::new();
    for mode in [Stiffness::Projected, Stiffness::Exact] {
        let mut cfg = RunConfig::new("implicit-euler", h, 10.0 * h);
        sc.integrator.apply(&mut cfg.opts);
        cfg.opts.stiffness = mode;
        let o = simulate(&sc.system, sc.state.clone(), &cfg);
        assert_eq!(o.summary.status, "completed", "{mode:?}: {:?}", o.summary.reason);
        out.push(o);
    }
    let d = max_distance(&out[0].state.x, &out[1].state.x);
    assert!(d < 1e-8, "exact and projected Newton end {d:.3e} m apart");
    // and Newton converged in few iterations a step with either
    for o in &out {
        let it = o.summary.stats.newton_iterations as f64 / o.summary.steps as f64;
        assert!(it < 8.0, "{it} Newton iterations a step");
    }
}

#[test]
fn rk4_conserves_the_energy_of_a_swinging_strained_beam() {
    // gravity, kinetic and strain energy exchange as the pinned beam swings down; with rk4 at a
    // small step the total is conserved, which it is not if the force is not -dE/dx
    let sc = load(&beam(2e4, ""));
    let mut cfg = RunConfig::new("rk4", 2e-4, 0.3);
    cfg.every = 100;
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(o.summary.status, "completed", "{:?}", o.summary.reason);
    let drift = o.summary.energy.max_abs_drift;
    let fall = max_distance(&o.state.x, &sc.state.x);
    // the beam's weight times its fall sets the scale: about 9.81 * 0.1 J
    assert!(fall > 0.05, "fell {fall} m");
    assert!(drift < 1e-6, "rk4 energy drift {drift:.3e} J");
    eprintln!("rk4 tet beam: fall {fall:.3e} m, energy drift {drift:.3e} J");
}

#[test]
fn projective_dynamics_converges_slower_on_a_stiffer_strained_beam() {
    // PD's constant matrix holds the full ks V A^T A in the rotational modes the true Hessian
    // leaves soft: the error after a fixed number of iterations grows with h^2 ks / m
    let h = 1.0 / 60.0;
    let t_end = 10.0 * h;
    let mut table = Vec::new();
    for ks in [2e4, 1e6] {
        let newton = run(&load(&beam(ks, "")), "implicit-euler", h, t_end);
        assert_eq!(newton.summary.status, "completed", "{:?}", newton.summary.reason);
        let mut errs = Vec::new();
        for it in [10, 50, 500] {
            let pd = run(
                &load(&beam(ks, &format!("iterations = {it}"))),
                "projective-dynamics",
                h,
                t_end,
            );
            assert_eq!(pd.summary.status, "completed", "{:?}", pd.summary.reason);
            errs.push(max_distance(&pd.state.x, &newton.state.x));
        }
        assert!(errs[0] > errs[1] && errs[1] > errs[2], "ks {ks}: {errs:?}");
        table.push(errs);
    }
    for j in 0..3 {
        assert!(table[1][j] > table[0][j], "{table:?}");
    }
    eprintln!("PD error vs Newton after 10 frames (10 / 50 / 500 it.): ks 2e4 {:.2e} {:.2e} {:.2e}; ks 1e6 {:.2e} {:.2e} {:.2e}",
        table[0][0], table[0][1], table[0][2], table[1][0], table[1][1], table[1][2]);
}

#[test]
fn strain_limits_derivatives_match_finite_differences_and_inside_costs_nothing() {
    use stiffbench::model::tet_strain::Polar;
    let mut r = common::fd::rng(33);
    let (lo, hi) = (0.8, 1.25);
    let mut checked = 0;
    while checked < 40 {
        let e = random_tet(&mut r).with_limits(lo, hi);
        let f0 = match checked % 4 {
            0 => Matrix3::from_fn(|_, _| r.random_range(-1.5..1.5)),
            1 => Matrix3::from_diagonal(&Vector3::new(1.5, 1.1, 0.5)),
            2 => Matrix3::from_diagonal(&Vector3::new(1.4, 0.9, -0.3)),
            _ => Matrix3::from_diagonal(&Vector3::new(1.2, 1.0, 1e-4)),
        };
        let rot = Rotation3::from_scaled_axis(Vector3::new(
            r.random_range(-3.0..3.0),
            r.random_range(-3.0..3.0),
            r.random_range(-3.0..3.0),
        ));
        let x = deformed(&e, &(rot.matrix() * f0), 1e-3, &mut r);
        // the energy is C1 only: stay off the kinks s = s_min, s_max and the ridge s_p + s_q = 0
        let s = Polar::of(&e.deformation(&x)).s;
        if s.iter()
            .any(|si| (si - lo).abs() < 1e-3 || (si - hi).abs() < 1e-3)
            || s[1] + s[2] < 1e-3
        {
            continue;
        }
        check(&format!("limits case {checked}"), &e, &x);
        checked += 1;
    }
    // singular values inside the limits: no energy, no force (any rotation)
    let e = random_tet(&mut r).with_limits(lo, hi);
    let rot = Rotation3::from_scaled_axis(Vector3::new(0.3, -1.2, 2.0));
    let x = deformed(
        &e,
        &(rot.matrix() * Matrix3::from_diagonal(&Vector3::new(1.2, 0.85, 1.0))),
        0.0,
        &mut r,
    );
    assert!(e.energy(&x) < 1e-20 * e.ks * e.volume);
    assert!(grad(&e, &x).iter().all(|g| g.abs() < 1e-12 * e.ks * e.volume));
    // outside: s = (1.5, 1, 0.5) against [0.8, 1.25] costs ks V / 2 (0.25^2 + 0.3^2)
    let x = deformed(
        &e,
        &(rot.matrix() * Matrix3::from_diagonal(&Vector3::new(1.5, 1.0, 0.5))),
        0.0,
        &mut r,
    );
    let want = 0.5 * e.ks * e.volume * (0.25f64.powi(2) + 0.3f64.powi(2));
    assert!(
        (e.energy(&x) - want).abs() < 1e-12 * want,
        "{} vs {want}",
        e.energy(&x)
    );
}

#[test]
fn projective_dynamics_with_strain_limits_converges_to_backward_euler() {
    let h = 1.0 / 60.0;
    let t_end = 10.0 * h;
    let text =
        |extra: &str| beam(2e4, extra).replace("{ ks = 20000 }", "{ ks = 2e4, s_min = 0.95, s_max = 1.05 }");
    let newton = run(&load(&text("")), "implicit-euler", h, t_end);
    assert_eq!(newton.summary.status, "completed", "{:?}", newton.summary.reason);
    let pd = run(&load(&text("iterations = 500")), "projective-dynamics", h, t_end);
    assert_eq!(pd.summary.status, "completed", "{:?}", pd.summary.reason);
    let d = max_distance(&pd.state.x, &newton.state.x);
    assert!(
        d < 1e-5,
        "PD with strain limits at 500 iterations: {d:.3e} m from Newton"
    );
    // the limits make the beam softer: it sags farther than without them
    let plain = run(&load(&beam(2e4, "")), "implicit-euler", h, t_end);
    let start = load(&beam(2e4, "")).state.x;
    let (sag, sag0) = (
        max_distance(&newton.state.x, &start),
        max_distance(&plain.state.x, &start),
    );
    assert!(sag > sag0 + 1e-3, "with limits {sag:.4} m, without {sag0:.4} m");
    eprintln!("limits: PD 500 it. {d:.3e} m from Newton; sag {sag:.4} m (without limits {sag0:.4} m)");
    for (bad, key) in [("s_min = 1.5", "s_min"), ("s_max = 0.5", "s_max")] {
        let t = beam(2e4, "").replace("{ ks = 20000 }", &format!("{{ ks = 2e4, {bad} }}"));
        match scene::load_str(&t, "t.toml", &[]) {
            Ok(_) => panic!("{bad} loaded"),
            Err(e) => assert!(
                e.to_string().contains(&format!("lattice[0].strain_energy.{key}")),
                "{e}"
            ),
        }
    }
}
