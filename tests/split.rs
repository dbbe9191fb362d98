//! The two-domain Cholesky (`linalg::split`, used by `--parallel`): its separator, its solves
//! against the sequential factorization, disconnected systems, the fallback on indefinite
//! matrices, and whole implicit steps.

use stiffbench::bench::{p1_cloth, p1_cloth_with_springs, p1_spring_pairs, P1_H};
use stiffbench::integrate::{self, Options};
use stiffbench::linalg::split::SplitSolver;
use stiffbench::linalg::{DirectSolver, Factorization, ImplicitMatrix, SolverSettings};
use stiffbench::model::Stiffness;
use stiffbench::state::State;
use stiffbench::system::System;

/// The P1 cloth after `steps` sequential steps (falling, springs stretched), with `A` assembled there.
fn deformed(sys: &System, state: &State, steps: usize, mode: Stiffness) -> (State, ImplicitMatrix) {
    let s = stepped(sys, state, "implicit-euler-linearized", false, steps, P1_H);
    let mut m = ImplicitMatrix::new(sys, mode).unwrap();
    m.assemble(sys, s.t, &s.x, &s.v, mode, P1_H, P1_H * P1_H, None);
    (s, m)
}

/// The state after `steps` steps of `h` with `name`, sequential or split (`parallel`).
fn stepped(sys: &System, s0: &State, name: &str, parallel: bool, steps: usize, h: f64) -> State {
    let opts = Options {
        stiffness: Stiffness::Projected,
        solver: SolverSettings {
            parallel,
            ..SolverSettings::default()
        },
        ..Options::default()
    };
    let mut it = integrate::make(name, sys, &opts).unwrap().unwrap();
    let mut s = s0.clone();
    for _ in 0..steps {
        it.step(sys, &mut s, h).unwrap();
    }
    s
}

fn rhs(n: usize) -> Vec<f64> {
    (0..n).map(|i| ((i * 7919) % 1000) as f64 / 500.0 - 1.0).collect()
}

fn rel_residual(m: &ImplicitMatrix, z: &[f64], b: &[f64]) -> f64 {
    let mut az = vec![0.0; b.len()];
    m.mul(z, &mut az);
    let num: f64 = az.iter().zip(b).map(|(a, b)| (a - b).powi(2)).sum();
    let den: f64 = b.iter().map(|b| b * b).sum();
    (num / den).sqrt()
}

fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(a, b)| (a - b).powi(2)).sum();
    let den: f64 = b.iter().map(|b| b * b).sum();
    (num / den).sqrt()
}

#[test]
fn the_cloth_splits_into_equal_halves_by_a_two_row_separator() {
    // N = 40: 1600 particles, two pinned: 4794 free coordinates. Bend springs reach two nodes
    // away, so the smallest separator is two grid lines: 2 x 40 nodes x 3 = 240 coordinates.
    let n = 40;
    let (sys, s0) = p1_cloth(n);
    let (_, m) = deformed(&sys, &s0, 0, Stiffness::Projected);
    let split = SplitSolver::try_new(&m).unwrap().expect("large enough to split");
    let [n1, n2, ns] = split.sizes();
    assert_eq!(n1 + n2 + ns, m.n());
    assert_eq!(ns, 240, "separator: {ns} coordinates");
    assert!((n1 as f64 - n2 as f64).abs() <= 6.0, "interiors {n1} and {n2}");
}

#[test]
fn split_solves_agree_with_the_sequential_factorization() {
    let (sys, s0) = p1_cloth(40);
    let (_, m) = deformed(&sys, &s0, 10, Stiffness::Projected);
    let b = rhs(m.n());
    let mut seq = DirectSolver::new(&m, false).unwrap();
    seq.factor(&m).unwrap();
    let mut z_seq = b.clone();
    seq.solve(&m, &mut z_seq).unwrap();
    let mut par = DirectSolver::new(&m, true).unwrap();
    assert!(par.split().is_some());
    par.factor(&m).unwrap();
    assert_eq!(par.current, Factorization::Split);
    let mut z = b.clone();
    par.solve(&m, &mut z).unwrap();
    let (res, diff) = (rel_residual(&m, &z, &b), rel_diff(&z, &z_seq));
    println!("split: relative residual {res:.2e}, difference to the sequential solve {diff:.2e}");
    assert!(res < 1e-12, "residual {res:e}");
    assert!(diff < 1e-10, "difference {diff:e}");
    // refactoring the same pattern with new values (another state) stays exact
    let (_, m2) = deformed(&sys, &s0, 20, Stiffness::Projected);
    par.factor(&m2).unwrap();
    let mut z2 = b.clone();
    par.solve(&m2, &mut z2).unwrap();
    assert!(rel_residual(&m2, &z2, &b) < 1e-12);
}

#[test]
fn disconnected_halves_split_without_a_separator() {
    // drop every spring that crosses between columns < 20 and columns >= 20: two cloths
    let n = 40;
    let pairs: Vec<_> = p1_spring_pairs(n)
        .into_iter()
        .filter(|&(a, b)| (a % n < n / 2) == (b % n < n / 2))
        .collect();
    let (sys, s0) = p1_cloth_with_springs(n, &pairs);
    let (_, m) = deformed(&sys, &s0, 5, Stiffness::Projected);
    let mut split = SplitSolver::try_new(&m).unwrap().expect("splits");
    let [n1, n2, ns] = split.sizes();
    assert_eq!(ns, 0, "no separator between disconnected parts");
    assert_eq!(n1, n2);
    split.factor(&m).unwrap();
    let b = rhs(m.n());
    let mut z = b.clone();
    split.solve(&mut z);
    assert!(rel_residual(&m, &z, &b) < 1e-12);
}

#[test]
fn an_indefinite_matrix_falls_back_to_the_whole_matrix_ldlt() {
    // exact stiffness of compressed springs (the cloth shrunk to 40 %) with a large step: the
    // transverse stiffness is negative and A indefinite, so the domains' Cholesky fails
    let (sys, mut s0) = p1_cloth(40);
    s0.x.iter_mut().for_each(|x| *x *= 0.4);
    let mut m = ImplicitMatrix::new(&sys, Stiffness::Exact).unwrap();
    let (cv, cx) = (0.5, 0.25);
    m.assemble(&sys, 0.0, &s0.x, &s0.v, Stiffness::Exact, cv, cx, None);
    let mut par = DirectSolver::new(&m, true).unwrap();
    assert!(par.split().is_some());
    par.factor(&m).unwrap();
    assert_ne!(
        par.current,
        Factorization::Split,
        "A is indefinite: the split must not be used"
    );
    let b = rhs(m.n());
    let mut z = b.clone();
    par.solve(&m, &mut z).unwrap();
    assert!(rel_residual(&m, &z, &b) < 1e-8);
}

#[test]
fn parallel_steps_match_sequential_steps() {
    let (sys, s0) = p1_cloth(32);
    for name in ["implicit-euler-linearized", "implicit-euler", "bdf2"] {
        let finals: Vec<State> = [false, true]
            .iter()
            .map(|&parallel| stepped(&sys, &s0, name, parallel, 20, P1_H))
            .collect();
        let d = rel_diff(&finals[1].x, &finals[0].x);
        println!("{name}: positions after 20 steps differ by {d:.2e}");
        assert!(d < 1e-10, "{name}: {d:e}");
    }
}

fn scene(text: &str) -> stiffbench::scene::Scene {
    stiffbench::scene::load_str(text, "split.toml", &[]).unwrap()
}

#[test]
fn a_jelly_cube_and_a_long_hair_split_and_step_like_the_sequential_solver() {
    // a 12^3 lattice with braces and tetrahedron volume energy (four-particle elements), pinned by
    // one face, and a 1000-particle chain pinned at one end
    let pins: Vec<String> = (0..144).map(|p| p.to_string()).collect();
    let jelly = format!(
        r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[[lattice]]
n = [12, 12, 12]
size = [0.3, 0.3, 0.3]
mass = 1.0
structural = {{ ks = 300.0, kd = 0.5 }}
braces = {{ ks = 150.0, kd = 0.25 }}
volume_energy = {{ ks = 1e4, kd = 1.0 }}
pin = [{}]
"#,
        pins.join(", ")
    );
    let hair = r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[[chain]]
n = 1000
start = [0.0, 0.0, 0.0]
direction = [1.0, 0.0, 0.0]
spacing = 0.001
mass = 0.5
ks = 1e4
kd = 0.1
bend = { ks = 100.0, kd = 0.01 }
"#;
    for (name, text, h) in [("jelly", jelly.as_str(), 0.01), ("hair", hair, 1.0 / 60.0)] {
        let sc = scene(text);
        let m = ImplicitMatrix::new(&sc.system, Stiffness::Projected).unwrap();
        let split = SplitSolver::try_new(&m).unwrap().expect("splits");
        let [n1, n2, ns] = split.sizes();
        println!(
            "{name}: {} unknowns, interiors {n1} and {n2}, separator {ns}",
            m.n()
        );
        assert!(ns * 10 <= m.n(), "{name}: separator {ns}");
        let finals: Vec<State> = [false, true]
            .iter()
            .map(|&parallel| stepped(&sc.system, &sc.state, "implicit-euler", parallel, 4, h))
            .collect();
        let d = rel_diff(&finals[1].x, &finals[0].x);
        let moved = rel_diff(&finals[0].x, &sc.state.x);
        println!("{name}: positions after 4 steps differ by {d:.2e} (moved {moved:.2e})");
        assert!(moved > 1e-6, "{name}: the scene should move");
        assert!(d < 1e-10, "{name}: {d:e}");
    }
}
