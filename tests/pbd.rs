//! The position-based comparators `xpbd` and `projective-dynamics` (issue 15): numbers that
//! could fail, against closed forms and against the Newton-based integrators.

use stiffbench::run::{simulate, Outcome, RunConfig};
use stiffbench::scene::{self, Scene};

const G: f64 = 9.81;

fn load(text: &str) -> Scene {
    scene::load_str(text, "test.toml", &[]).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

fn run(sc: &Scene, integrator: &str, dt: f64, t_end: f64, every: usize) -> Outcome {
    let mut cfg = RunConfig::new(integrator, dt, t_end);
    cfg.every = every;
    sc.integrator.apply(&mut cfg.opts);
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(
        o.summary.status, "completed",
        "{integrator}: {:?}",
        o.summary.reason
    );
    o
}

/// The largest distance between the particles of two states (m).
fn max_distance(a: &[f64], b: &[f64], dim: usize) -> f64 {
    a.chunks(dim)
        .zip(b.chunks(dim))
        .map(|(p, q)| p.iter().zip(q).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt())
        .fold(0.0, f64::max)
}

/// An `n x n` spring cloth (P1's layout: 1 m square in x-y, pinned at the corners of row 0,
/// structural, shear and bend springs of `ks`), with `extra` lines in `[integrator]`.
fn cloth(n: usize, ks: f64, extra: &str) -> String {
    format!(
        "gravity = [0.0, 0.0, -{G}]\n[integrator]\nformulation = \"primal\"\n{extra}\n\
         [[cloth]]\nwidth = 1.0\nheight = 1.0\nnx = {n}\nny = {n}\nmass = 1.0\nplane = \"xy\"\n\
         pin = [\"bottom-left\", \"bottom-right\"]\nstructural = {{ ks = {ks} }}\nshear = {{ ks = {ks} }}\n\
         bend = {{ ks = {ks} }}\n"
    )
}

#[test]
fn projective_dynamics_at_500_iterations_is_backward_euler_on_a_16x16_cloth() {
    let h = 1.0 / 60.0;
    let t_end = 10.0 * h;
    // ks = 200 N/m: PD's plain iteration converges linearly, slower as h^2 ks / m grows (at
    // ks = 1e3 it is 9.6e-4 m off after 500 iterations, 2.4e-5 m after 2000)
    let newton = run(&load(&cloth(16, 200.0, "")), "implicit-euler", h, t_end, 10);
    let pd = run(
        &load(&cloth(16, 200.0, "iterations = 500")),
        "projective-dynamics",
        h,
        t_end,
        10,
    );
    assert_eq!(pd.summary.steps, 10);
    let d = max_distance(&pd.state.x, &newton.state.x, 3);
    assert!(
        d < 1e-4,
        "PD at 500 iterations is {d:.3e} m from Newton's backward Euler"
    );
    // and the cloth moved (the comparison is not of two resting states): the free corners fell
    let fall = max_distance(&newton.state.x, &load(&cloth(16, 200.0, "")).state.x, 3);
    assert!(fall > 0.05, "the cloth fell only {fall} m");
    // with 5 iterations it is visibly not converged
    let few = run(
        &load(&cloth(16, 200.0, "iterations = 5")),
        "projective-dynamics",
        h,
        t_end,
        10,
    );
    let d5 = max_distance(&few.state.x, &newton.state.x, 3);
    assert!(d5 > 10.0 * d, "5 iterations: {d5:.3e} m, 500: {d:.3e} m");
}

#[test]
fn projective_dynamics_factors_its_matrix_once_per_scene() {
    let h = 1.0 / 60.0;
    let sc = load(&cloth(8, 1e4, "iterations = 7"));
    let o = run(&sc, "projective-dynamics", h, 40.0 * h, 10);
    let s = &o.summary.stats;
    assert_eq!(o.summary.steps, 40);
    assert_eq!(s.factorizations, 1, "{s:?}");
    assert_eq!(s.newton_iterations, 40 * 7, "{s:?}");
    assert_eq!(s.linear_solves, 40 * 7 * 3, "{s:?}");
}

#[test]
fn projective_dynamics_chebyshev_gets_closer_in_the_same_iterations() {
    let h = 1.0 / 60.0;
    let t_end = 10.0 * h;
    let newton = run(&load(&cloth(8, 1e3, "")), "implicit-euler", h, t_end, 10);
    let plain = run(
        &load(&cloth(8, 1e3, "iterations = 20")),
        "projective-dynamics",
        h,
        t_end,
        10,
    );
    let cheb = run(
        &load(&cloth(8, 1e3, "iterations = 20\nchebyshev = 0.98")),
        "projective-dynamics",
        h,
        t_end,
        10,
    );
    let (dp, dc) = (
        max_distance(&plain.state.x, &newton.state.x, 3),
        max_distance(&cheb.state.x, &newton.state.x, 3),
    );
    assert!(dc < 0.5 * dp, "Chebyshev {dc:.3e} m against plain {dp:.3e} m");
}

/// A 2D pendulum of length `l` at angle `theta0` on a rigid rod (a hard distance constraint).
fn pendulum(l: f64, theta0: f64, extra: &str) -> String {
    format!(
        "dim = 2\ngravity = [0.0, -{G}]\n[integrator]\n{extra}\n[[particle]]\nx = [{}, {}]\nmass = 1.0\n\
         [[constraint]]\nkind = \"distance\"\na = 0\nanchor = [0.0, 0.0]\nlength = {l}\n",
        l * theta0.sin(),
        -l * theta0.cos()
    )
}

/// The mean period from the upward zero crossings of particle 0's x.
fn period(o: &Outcome) -> f64 {
    let (nx, t) = (o.state.x.len(), &o.record.times);
    let x = |r: usize| o.record.x[r * nx];
    let mut c = Vec::new();
    for r in 1..t.len() {
        if x(r - 1) < 0.0 && x(r) >= 0.0 {
            c.push(t[r - 1] + -x(r - 1) / (x(r) - x(r - 1)) * (t[r] - t[r - 1]));
        }
    }
    assert!(c.len() >= 4, "{} crossings", c.len());
    (c[c.len() - 1] - c[0]) / (c.len() - 1) as f64
}

#[test]
fn xpbd_with_20_substeps_keeps_the_rod_pendulum_period_within_half_a_percent() {
    let (l, theta0) = (1.0, 0.1);
    let expected = 2.0 * std::f64::consts::PI * (l / G).sqrt() * (1.0 + theta0 * theta0 / 16.0);
    let o = run(
        &load(&pendulum(l, theta0, "substeps = 20\niterations = 1")),
        "xpbd",
        1.0 / 60.0,
        10.0,
        1,
    );
    let p = period(&o);
    assert!(
        ((p - expected) / expected).abs() < 5e-3,
        "period {p} s, expected {expected} s"
    );
    // a single rod is projected exactly in one iteration, at any substep count
    let o1 = run(
        &load(&pendulum(l, theta0, "substeps = 1\niterations = 1")),
        "xpbd",
        1.0 / 60.0,
        10.0,
        1,
    );
    assert!(o1.summary.max_constraint_violation < 1e-9);
}

/// A hanging chain of `n` soft springs (2D), released horizontal.
fn soft_chain(n: usize, extra: &str) -> String {
    let mut s = format!("dim = 2\ngravity = [0.0, -{G}]\n[integrator]\n{extra}\n");
    s += "[[particle]]\nx = [0.0, 0.0]\nmass = 0.1\nfixed = true\n";
    for i in 1..=n {
        s += &format!("[[particle]]\nx = [{}, 0.0]\nmass = 0.1\n", 0.2 * i as f64);
        s += &format!("[[spring]]\na = {}\nb = {i}\nks = 10.0\n", i - 1);
    }
    s
}

#[test]
fn xpbd_with_100_substeps_follows_the_soft_chains_rk45_reference() {
    // first order in the substep: 4.4e-4 m at 100 substeps over 0.5 s (symplectic Euler at the
    // same substep is about 10 times closer)
    let t_end = 0.5;
    let sc = load(&soft_chain(4, "substeps = 100\niterations = 1"));
    let mut cfg = RunConfig::new("rk45", 1e-3, t_end);
    cfg.opts.rtol = 1e-10;
    cfg.opts.atol = 1e-12;
    let reference = simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(reference.summary.status, "completed");
    let o = run(&sc, "xpbd", 1.0 / 60.0, t_end, 10);
    let d = max_distance(&o.state.x, &reference.state.x, 2);
    assert!(d < 1e-3, "xpbd with 100 substeps is {d:.3e} m from rk45");
    // and the chain swung (tip far from its start), and 2 substeps are far off
    assert!(max_distance(&reference.state.x, &sc.state.x, 2) > 0.3);
    let few = load(&soft_chain(4, "substeps = 2\niterations = 1"));
    let d2 = max_distance(
        &run(&few, "xpbd", 1.0 / 60.0, t_end, 10).state.x,
        &reference.state.x,
        2,
    );
    assert!(d2 > 10.0 * d, "2 substeps {d2:.3e} m, 100 substeps {d:.3e} m");
}

/// A chain of `n` rigid rods (hard distance constraints) of 0.1 m, released horizontal.
fn rod_chain(n: usize, extra: &str) -> String {
    let mut s = format!("dim = 2\ngravity = [0.0, -{G}]\n[integrator]\n{extra}\n");
    s += "[[particle]]\nx = [0.0, 0.0]\nmass = 0.01\nfixed = true\n";
    for i in 1..=n {
        s += &format!("[[particle]]\nx = [{}, 0.0]\nmass = 0.01\n", 0.1 * i as f64);
        s += &format!("[[constraint]]\nkind = \"distance\"\na = {}\nb = {i}\n", i - 1);
    }
    s
}

#[test]
fn xpbd_with_compliance_zero_keeps_hard_constraints_to_solver_tolerance() {
    let h = 1.0 / 60.0;
    let o = run(
        &load(&rod_chain(6, "substeps = 4\niterations = 200")),
        "xpbd",
        h,
        1.0,
        1,
    );
    let v = o.summary.max_constraint_violation;
    assert!(v < 1e-9, "violation {v:.3e} m with 200 iterations");
    assert_eq!(o.summary.constraint_method.as_deref(), Some("projection"));
    // two iterations leave a visible violation: the rows are solved by the iterations
    let o2 = run(
        &load(&rod_chain(6, "substeps = 4\niterations = 2")),
        "xpbd",
        h,
        1.0,
        1,
    );
    assert!(o2.summary.max_constraint_violation > 1e3 * v.max(1e-15));
}

#[test]
fn xpbd_jacobi_is_stable_on_the_p1_cloth_at_n_8_with_10_iterations() {
    let h = 1.0 / 60.0;
    let jacobi = run(
        &load(&cloth(8, 1e4, "iterations = 10\nvariant = \"jacobi\"")),
        "xpbd",
        h,
        3.0,
        10,
    );
    assert!(jacobi
        .state
        .x
        .iter()
        .chain(&jacobi.state.v)
        .all(|q| q.is_finite()));
    // the cloth hangs below its pins, not far below (a 1 m cloth; stable, no blow-up)
    let z: Vec<f64> = jacobi.state.x.chunks(3).map(|p| p[2]).collect();
    let lowest = z.iter().copied().fold(f64::INFINITY, f64::min);
    assert!((-3.0..-0.5).contains(&lowest), "lowest z {lowest} m");
    let vmax = jacobi.state.v.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(vmax < 20.0, "max speed {vmax} m/s after 3 s");
    // Gauss-Seidel with as many iterations hangs at a comparable depth
    let gs = run(&load(&cloth(8, 1e4, "iterations = 10")), "xpbd", h, 3.0, 10);
    let gs_low = gs.state.x.chunks(3).map(|p| p[2]).fold(f64::INFINITY, f64::min);
    assert!(
        (lowest - gs_low).abs() < 0.5,
        "jacobi {lowest} m, gauss-seidel {gs_low} m"
    );
}

#[test]
fn bad_pbd_settings_name_their_key() {
    for (extra, key) in [
        ("iterations = 0", "integrator.iterations"),
        ("substeps = -1", "integrator.substeps"),
        ("variant = \"red-black\"", "integrator.variant"),
        ("relaxation = 2.5", "integrator.relaxation"),
        ("chebyshev = 1.0", "integrator.chebyshev"),
    ] {
        let e = scene::load_str(&pendulum(1.0, 0.1, extra), "test.toml", &[]).unwrap_err();
        assert!(e.to_string().contains(key), "{extra}: {e}");
    }
    // --set reaches them
    let sc = scene::load_str(
        &pendulum(1.0, 0.1, ""),
        "t.toml",
        &["integrator.iterations=7".into()],
    )
    .unwrap();
    assert_eq!(sc.integrator.pbd.iterations, 7);
}

#[test]
fn projective_dynamics_refuses_terms_without_a_distance_form() {
    let text =
        "dim = 2\n[[particle]]\nx = [0.0, 0.0]\nmass = 1.0\n[[particle]]\nx = [1.0, 0.0]\nmass = 1.0\n\
                [[particle]]\nx = [0.0, 1.0]\nmass = 1.0\n[[area]]\na = 0\nb = 1\nc = 2\nks = 10.0\n";
    let sc = load(text);
    let o = simulate(
        &sc.system,
        sc.state.clone(),
        &RunConfig::new("projective-dynamics", 0.01, 0.1),
    );
    assert_eq!(o.summary.status, "diverged");
    let reason = o.summary.reason.unwrap_or_default();
    assert!(reason.contains("area") && reason.contains("xpbd"), "{reason}");
    // xpbd steps it (compliance 1/ks on the area condition)
    let o = simulate(&sc.system, sc.state.clone(), &RunConfig::new("xpbd", 0.01, 0.1));
    assert_eq!(o.summary.status, "completed", "{:?}", o.summary.reason);
}

/// The distance between the end states of two runs of a small spring cloth (N = 6, ks = 1e3),
/// 10 steps of 1/60 s.
fn cloth6(extra: &str, integrator: &str) -> Vec<f64> {
    let h = 1.0 / 60.0;
    run(&load(&cloth(6, 1e3, extra)), integrator, h, 10.0 * h, 10)
        .state
        .x
}

#[test]
fn xpbd_gauss_seidel_and_jacobi_both_converge_as_the_iterations_grow() {
    let d = |a: &[f64], b: &[f64]| max_distance(a, b, 3);
    // Jacobi (averaged) moves less per sweep: it needs about 4 times the sweeps
    for (variant, first) in [("gauss-seidel", 25), ("jacobi", 100)] {
        let at = |i: usize| cloth6(&format!("iterations = {i}\nvariant = \"{variant}\""), "xpbd");
        let (x1, x2, x3, x4) = (at(first), at(4 * first), at(16 * first), at(64 * first));
        let (d1, d2, d3) = (d(&x1, &x2), d(&x2, &x3), d(&x3, &x4));
        // the changes shrink: a converging iteration (not a stalled or oscillating one)
        assert!(
            d2 < 0.5 * d1 && d3 < 0.5 * d2,
            "{variant}: {d1:.3e}, {d2:.3e}, {d3:.3e} m"
        );
        assert!(
            d3 < 1e-4,
            "{variant}: {} -> {} iterations still moves {d3:.3e} m",
            16 * first,
            64 * first
        );
    }
    // to nearby points (2.4e-4 m apart measured): XPBD drops the residual of M (x - x~) = J^T
    // lambda, so its fixed point depends a little on the order of the corrections; and both
    // 1.2e-3 to 1.4e-3 m from Newton's backward Euler step (the dropped residual again)
    let gs = cloth6("iterations = 1600", "xpbd");
    let jac = cloth6("iterations = 6400\nvariant = \"jacobi\"", "xpbd");
    let ie = cloth6("", "implicit-euler");
    let dj = d(&gs, &jac);
    assert!(dj < 5e-4, "gauss-seidel and jacobi end {dj:.3e} m apart");
    for (v, x) in [("gauss-seidel", &gs), ("jacobi", &jac)] {
        let di = d(x, &ie);
        assert!(di < 3e-3, "{v} converged is {di:.3e} m from implicit Euler");
    }
}

#[test]
fn xpbd_damping_follows_the_damped_oscillator() {
    // one 1 kg particle on an anchored spring (ks = 100 N/m, kd = 2 N s/m, rest 1 m) released
    // 0.1 m stretched, no gravity: x(t) = 1 + A e^(-zeta w t) cos(wd t - phi)
    let text =
        "dim = 2\n[integrator]\nsubsteps = 200\niterations = 1\n[[particle]]\nx = [1.1, 0.0]\nmass = 1.0\n\
                [[spring]]\na = 0\nanchor = [0.0, 0.0]\nks = 100.0\nkd = 2.0\nrest = 1.0\n";
    let (w, zeta) = (10.0f64, 0.1f64);
    let wd = w * (1.0 - zeta * zeta).sqrt();
    let exact = |t: f64| {
        let s = zeta * w;
        1.0 + 0.1 * (-s * t).exp() * ((wd * t).cos() + s / wd * (wd * t).sin())
    };
    let o = run(&load(text), "xpbd", 1.0 / 60.0, 1.0, 1);
    let nx = o.state.x.len();
    let mut worst = 0.0f64;
    for (r, &t) in o.record.times.iter().enumerate() {
        worst = worst.max((o.record.x[r * nx] - exact(t)).abs());
    }
    assert!(
        worst < 1e-3,
        "xpbd's damped spring is {worst:.3e} m off the closed form"
    );
    // the amplitude decayed as e^(-zeta w t) says (0.1 m -> 0.037 m in 1 s), not kept
    let undamped = run(
        &load(&text.replace("kd = 2.0", "kd = 0.0")),
        "xpbd",
        1.0 / 60.0,
        1.0,
        1,
    );
    let amp = |o: &Outcome| {
        (o.record.x.chunks(nx).map(|x| (x[0] - 1.0).abs()))
            .skip(o.record.times.len() / 2)
            .fold(0.0, f64::max)
    };
    assert!(
        amp(&o) < 0.06 && amp(&undamped) > 0.09,
        "{} {}",
        amp(&o),
        amp(&undamped)
    );
}

#[test]
fn xpbd_and_projective_dynamics_keep_the_cloth_above_an_obstacle_plane() {
    let h = 1.0 / 60.0;
    let plane = "[[plane]]\nnormal = [0.0, 0.0, 1.0]\noffset = -0.2\n";
    for integrator in ["xpbd", "projective-dynamics"] {
        let free = run(&load(&cloth(6, 1e3, "")), integrator, h, 1.0, 10);
        let low = |o: &Outcome| o.state.x.chunks(3).map(|p| p[2]).fold(f64::INFINITY, f64::min);
        assert!(
            low(&free) < -0.3,
            "{integrator}: without the plane the cloth falls to {}",
            low(&free)
        );
        let o = run(&load(&(cloth(6, 1e3, "") + plane)), integrator, h, 1.0, 10);
        assert!(
            low(&o) > -0.2 - 1e-9,
            "{integrator}: a particle at z = {} below the plane",
            low(&o)
        );
        assert!(
            o.summary.contact_method.is_some(),
            "{integrator}: {:?}",
            o.summary.contact_method
        );
    }
}
