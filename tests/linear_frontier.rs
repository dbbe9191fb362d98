//! The linear stability frontier (`experiment::linear`): its amplification matrices against each
//! method's closed-form 2 x 2 step on one mode, its frontier against the stability functions on a
//! linear chain, the nonlinear bisection's agreement with it on that chain, and bad input of the
//! `[stability]` keys it adds.
//!
//! The linear chain: 2D, 6 free particles of 1 g below a fixed one, 0.1 m apart, joined by springs
//! of rest length 0 (force `-ks (x_a - x_b)`, exactly linear in every direction), no gravity.

use nalgebra::DMatrix;
use std::path::{Path, PathBuf};
use stiffbench::experiment::linear::{self, Linearization, RHO_TOL};
use stiffbench::experiment::{self, ExperimentError, RunOptions};
use stiffbench::integrate::IntegratorKind as I;

const N: usize = 6;

/// The linear chain of ks (N/m).
fn chain(ks: f64) -> String {
    let mut s = String::from("dim = 2\n[integrator]\nname = \"rk4\"\ndt = 1e-4\nt_end = 0.1\n");
    for i in 0..=N {
        let fixed = if i == 0 { "fixed = true\n" } else { "" };
        s += &format!(
            "[[particle]]\nx = [{:.1}, 0.0]\nmass = 0.001\n{fixed}",
            0.1 * i as f64
        );
    }
    for i in 0..N {
        s += &format!("[[spring]]\na = {i}\nb = {}\nks = {ks}\nrest = 0.0\n", i + 1);
    }
    s
}

/// omega_max of the fixed-free chain of N masses m on springs ks: 2 sqrt(ks/m) sin((2N-1) pi / (2(2N+1))).
fn omega_chain(ks: f64) -> f64 {
    let a = (2 * N - 1) as f64 * std::f64::consts::PI / (2.0 * (2 * N + 1) as f64);
    2.0 * (ks / 1e-3).sqrt() * a.sin()
}

/// One step of each method on `x'' = -w2 x - c x'` from `(x, v)` (and `(x_-1, v_-1)` for bdf2),
/// written out by hand, independently of the library.
fn step(kind: I, w2: f64, c: f64, h: f64, y: &[f64]) -> Vec<f64> {
    let a = |x: f64, v: f64| -w2 * x - c * v;
    let (x, v) = (y[0], y[1]);
    match kind {
        I::ExplicitEuler => vec![x + h * v, v + h * a(x, v)],
        I::SymplecticEuler => {
            let v1 = v + h * a(x, v);
            vec![x + h * v1, v1]
        }
        I::VelocityVerlet => {
            let vh = v + 0.5 * h * a(x, v);
            let x1 = x + h * vh;
            // v1 = vh + h/2 (-w2 x1 - c v1)
            vec![x1, (vh - 0.5 * h * w2 * x1) / (1.0 + 0.5 * h * c)]
        }
        I::Rk4 => {
            let f = |p: (f64, f64)| (p.1, a(p.0, p.1));
            let k1 = f((x, v));
            let k2 = f((x + 0.5 * h * k1.0, v + 0.5 * h * k1.1));
            let k3 = f((x + 0.5 * h * k2.0, v + 0.5 * h * k2.1));
            let k4 = f((x + h * k3.0, v + h * k3.1));
            vec![
                x + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0),
                v + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1),
            ]
        }
        // (I - g L) y1 = r: x1 - g v1 = r0, v1 + g (w2 x1 + c v1) = r1
        I::ImplicitEuler => solve(h, w2, c, x, v),
        I::ImplicitMidpoint => {
            let m = solve(0.5 * h, w2, c, x, v);
            vec![2.0 * m[0] - x, 2.0 * m[1] - v]
        }
        I::Bdf2 => {
            let (xp, vp) = (y[2], y[3]);
            let r = (4.0 * x - xp) / 3.0;
            let s = (4.0 * v - vp) / 3.0;
            let n = solve(2.0 * h / 3.0, w2, c, r, s);
            vec![n[0], n[1], x, v]
        }
        _ => unreachable!(),
    }
}

/// `(x1, v1)` with `x1 = r0 + g v1`, `v1 = r1 + g a(x1, v1)`.
fn solve(g: f64, w2: f64, c: f64, r0: f64, r1: f64) -> Vec<f64> {
    let v1 = (r1 - g * w2 * r0) / (1.0 + g * c + g * g * w2);
    vec![r0 + g * v1, v1]
}

#[test]
fn amplification_matrices_match_closed_form_per_mode() {
    let kinds = [
        I::ExplicitEuler,
        I::SymplecticEuler,
        I::VelocityVerlet,
        I::Rk4,
        I::ImplicitEuler,
        I::ImplicitMidpoint,
        I::Bdf2,
    ];
    for (w, c) in [(1.7, 0.0), (3.0, 0.4)] {
        let m = 2.5; // mass 2.5 kg, K = m w^2, D = m c: q = sqrt(m) x, z = (q, h q')
        let k = DMatrix::from_element(1, 1, m * w * w);
        let d = DMatrix::from_element(1, 1, m * c);
        let lin = Linearization::from_matrices(&k, &d, &[m]).unwrap();
        assert!((lin.omega_max - w).abs() < 1e-12);
        for h in [0.01, 0.3, 1.1, 2.0] {
            for kind in kinds {
                let g = linear::amplification(kind, &lin, h).unwrap().unwrap();
                let n = g.nrows();
                assert_eq!(n, if kind == I::Bdf2 { 4 } else { 2 });
                // column j: the step of the basis vector e_j of z, mapped back to (x, v)
                let sm = m.sqrt();
                for j in 0..n {
                    let mut y = vec![0.0; n];
                    y[j] = if j % 2 == 0 { 1.0 / sm } else { 1.0 / (sm * h) };
                    let y1 = step(kind, w * w, c, h, &y);
                    for i in 0..n {
                        let z1 = if i % 2 == 0 { sm * y1[i] } else { sm * h * y1[i] };
                        assert!(
                            (g[(i, j)] - z1).abs() < 1e-12 * (1.0 + z1.abs()),
                            "{kind:?} w {w} c {c} h {h}: G[{i},{j}] = {} != {z1}",
                            g[(i, j)]
                        );
                    }
                }
            }
        }
    }
    let lin = Linearization::from_matrices(&DMatrix::identity(1, 1), &DMatrix::zeros(1, 1), &[1.0]).unwrap();
    assert!(matches!(
        linear::amplification(I::Rk45, &lin, 0.1),
        Err(linear::LinearError::Adaptive(_))
    ));
}

/// The linearization of the linear chain's scene at its initial state.
fn chain_linearization(ks: f64) -> Linearization {
    let sc = stiffbench::scene::load_str(&chain(ks), "chain.toml", &[]).unwrap();
    Linearization::at(&sc.system, &sc.state.x, &sc.state.v).unwrap()
}

#[test]
fn linear_frontier_matches_stability_functions_on_a_linear_chain() {
    for ks in [1e2, 1e6] {
        let lin = chain_linearization(ks);
        let w = omega_chain(ks);
        assert!(
            (lin.omega_max - w).abs() < 1e-9 * w,
            "omega_max {} != {w}",
            lin.omega_max
        );
        // the eigenvalues: N axial and N transverse modes of the same spectrum (zero-rest springs)
        let mut w2 = lin.omega2.clone();
        w2.sort_by(f64::total_cmp);
        assert_eq!(w2.len(), 2 * N);
        for k in 1..=N {
            let a = (2 * k - 1) as f64 * std::f64::consts::PI / (2.0 * (2 * N + 1) as f64);
            let want = 4.0 * ks / 1e-3 * a.sin().powi(2);
            for got in &w2[2 * (k - 1)..2 * k] {
                assert!((got - want).abs() < 1e-9 * want, "mode {k}: {got} != {want}");
            }
        }
        let expect = [
            (I::ExplicitEuler, (2.0 * RHO_TOL).sqrt()),
            (I::SymplecticEuler, 2.0),
            (I::VelocityVerlet, 2.0),
            (I::Rk4, 8f64.sqrt()),
        ];
        for (kind, hw) in expect {
            let f = linear::frontier(kind, &lin, 1e-10, 10.0).unwrap();
            assert_eq!(f.limit, "bisection", "{kind:?}");
            let got = f.h.unwrap() * w;
            assert!(
                (got / hw - 1.0).abs() < 0.01,
                "{kind:?} ks {ks}: h omega_max = {got}, want {hw}"
            );
        }
        for kind in [I::ImplicitEuler, I::ImplicitMidpoint, I::Bdf2] {
            let f = linear::frontier(kind, &lin, 1e-10, 10.0).unwrap();
            assert_eq!((f.limit, f.h), ("h_max", Some(10.0)), "{kind:?} is unlimited");
        }
    }
}

#[test]
fn linear_frontier_refuses_what_it_cannot_linearize() {
    // rods: hard constraints are refused, not linearized
    let rods = chain(1e3) + "[[constraint]]\nkind = \"distance\"\na = 0\nb = 1\n";
    let sc = stiffbench::scene::load_str(&rods, "rods.toml", &[]).unwrap();
    let e = Linearization::at(&sc.system, &sc.state.x, &sc.state.v).unwrap_err();
    assert_eq!(e, linear::LinearError::Constraints);
    // too large for a dense eigen-solve: refused before any allocation of that size
    let big = 400;
    let k = DMatrix::identity(big, big);
    let e = Linearization::from_matrices(&k, &k, &vec![1.0; big]).unwrap_err();
    assert!(e.to_string().contains("400 moving coordinates"), "{e}");
}

fn quiet(out: &Path) -> RunOptions {
    RunOptions {
        out: Some(out.to_path_buf()),
        jobs: Some(2),
        shard: None,
        quiet: true,
    }
}

/// The chain scene and an experiment with `stability` as its `[stability]` table, in a fresh folder.
fn setup(stability: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("chain.toml"), chain(1e3)).unwrap();
    let exp = format!(
        "scene = \"chain.toml\"\nintegrators = [\"explicit-euler\", \"symplectic-euler\", \"velocity-verlet\", \"rk4\", \"implicit-euler\", \"implicit-midpoint\", \"bdf2\"]\n[sweep]\n\"spring.*.ks\" = [1e2, 1e6]\n[stability]\n{stability}"
    );
    let file = dir.path().join("exp.toml");
    std::fs::write(&file, exp).unwrap();
    (dir, file)
}

#[test]
fn nonlinear_bisection_agrees_with_the_linear_frontier_on_a_linear_chain() {
    let (dir, file) = setup("h_min = 1e-9\nh_max = 1.0\ntolerance = 1e-3\nenergy_factor = 10\n");
    let out = dir.path().join("out");
    let text = std::fs::read_to_string(&file).unwrap();
    experiment::run_text(&text, &file, &quiet(&out)).unwrap();
    let mut r = csv::Reader::from_path(out.join("stability.csv")).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(|s| s.to_string()).collect();
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    // the new columns come after every existing one
    assert_eq!(
        &h[col("divergence_kind")..],
        &[
            "divergence_kind",
            "h_linear",
            "h_omega_linear",
            "agreement",
            "linear_limit",
            "trial_steps"
        ]
    );
    let rows: Vec<Vec<String>> = r
        .records()
        .map(|x| x.unwrap().iter().map(|s| s.to_string()).collect())
        .collect();
    assert_eq!(rows.len(), 14);
    for row in &rows {
        let name = row[col("integrator")].as_str();
        let f = |c: &str| row[col(c)].parse::<f64>().unwrap();
        let hw_lin = f("h_omega_linear");
        match name {
            "symplectic-euler" | "velocity-verlet" | "rk4" => {
                let want = if name == "rk4" { 8f64.sqrt() } else { 2.0 };
                assert!((hw_lin / want - 1.0).abs() < 0.01, "{name}: linear {hw_lin}");
                assert_eq!(row[col("limit")], "bisection");
                let agree = f("agreement");
                assert!(
                    agree.abs() < 0.01,
                    "{name} ks {}: nonlinear h omega_max {} vs linear {hw_lin}",
                    row[1],
                    f("h_omega_max")
                );
            }
            "explicit-euler" => {
                // unstable at every h > 0: the linear frontier is the tolerance's, sqrt(2 RHO_TOL);
                // the runs see growth only within their length, at a small h omega_max still
                assert!((hw_lin / (2.0 * RHO_TOL).sqrt() - 1.0).abs() < 0.01, "{hw_lin}");
                assert!(f("h_omega_max") < 0.1, "explicit Euler at {}", f("h_omega_max"));
            }
            _ => {
                assert_eq!(row[col("limit")], "h_max", "{name}");
                assert_eq!(row[col("linear_limit")], "h_max", "{name}");
                assert_eq!(f("agreement"), 0.0);
            }
        }
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("linear frontier"),
        "the report shows the linear frontier"
    );
}

fn input_error(stability: &str, key: &str) {
    let (dir, file) = setup(stability);
    let out = dir.path().join("out");
    let text = std::fs::read_to_string(&file).unwrap();
    let e = experiment::run_text(&text, &file, &quiet(&out)).unwrap_err();
    let msg = match &e {
        ExperimentError::Input(m) => m.clone(),
        other => panic!("expected bad input, got {other:?}"),
    };
    assert!(msg.contains("exp.toml"), "message does not name the file: {msg}");
    assert!(msg.contains(key), "message does not name {key}: {msg}");
    assert_eq!(e.exit_code(), 2);
    assert!(!out.exists(), "bad input wrote {}", out.display());
}

#[test]
fn bad_stability_keys_name_file_and_key() {
    input_error("linear = \"yes\"\n", "stability.linear");
    input_error("linear = 1\n", "stability.linear");
    input_error("perturbation = -1e-6\n", "stability.perturbation");
    input_error("perturbation = \"small\"\n", "stability.perturbation");
    input_error("perturbation = inf\n", "stability.perturbation");
    input_error("max_growth_steps = 0\n", "stability.max_growth_steps");
    input_error("max_growth_steps = 1.5\n", "stability.max_growth_steps");
    input_error("linearr = true\n", "linearr");
}
