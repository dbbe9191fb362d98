//! Shared helpers for the integration tests: small closed-form systems and a stepping loop.
//!
//! Every test crate includes this module with `mod common;`; not every crate uses every helper.
#![allow(dead_code)]

pub mod alloc;

pub mod fd;

pub mod rigid;

use stiffbench::integrate::{self, Integrator, IntegratorStats as StepStats, Options, StepError};
use stiffbench::model::drag::Drag;
use stiffbench::model::gravity::Gravity;
use stiffbench::model::soft::Element;
use stiffbench::model::spring::{Damping, Spring};
use stiffbench::model::{Force, SoftCondition};
use stiffbench::state::{Layout, State};
use stiffbench::system::{Energies, Mass, System};

/// Builds a system of particles with masses `m` (and `fixed` flags) in `dim` dimensions.
pub fn particles(dim: usize, m: &[f64], fixed: &[bool], forces: Vec<Box<dyn Force>>) -> System {
    System::new(
        Layout::particles(dim, fixed.to_vec()),
        Mass::particles(dim, m, fixed),
        forces,
    )
}

/// A linear oscillator in 2D: one free particle of mass `m` on a zero-rest-length spring to the
/// origin, damped isotropically (`f = -ks x - kd v`, componentwise).
pub fn oscillator(m: f64, ks: f64, kd: f64) -> System {
    let dim = 2;
    let spring = SoftCondition::new(
        "spring",
        dim,
        vec![Element {
            cond: Spring::anchored(dim, 0, &[0.0, 0.0], 0.0).with_damping(Damping::Isotropic),
            ks,
            kd,
        }],
    );
    particles(dim, &[m], &[false], vec![Box::new(spring)])
}

/// The closed-form solution of `m x'' + kd x' + ks x = 0` (underdamped) for one scalar coordinate:
/// `(x(t), v(t))` from `(x0, v0)`.
pub fn oscillator_exact(m: f64, ks: f64, kd: f64, x0: f64, v0: f64, t: f64) -> (f64, f64) {
    let sigma = kd / (2.0 * m);
    let w2 = ks / m - sigma * sigma;
    assert!(w2 > 0.0, "underdamped only");
    let w = w2.sqrt();
    let a = x0;
    let b = (v0 + sigma * x0) / w;
    let (s, c) = (w * t).sin_cos();
    let e = (-sigma * t).exp();
    let x = e * (a * c + b * s);
    let v = e * (-sigma * (a * c + b * s) + w * (-a * s + b * c));
    (x, v)
}

/// Builds integrator `name` for `sys`, panicking on an unknown name or a failed set-up.
pub fn make(name: &str, sys: &System, opts: &Options) -> Box<dyn Integrator> {
    integrate::make(name, sys, opts)
        .unwrap_or_else(|| panic!("unknown integrator {name}"))
        .unwrap_or_else(|e| panic!("{name}: set-up failed: {e}"))
}

/// Takes `n` steps of `h`, returning the summed statistics (or the first error).
pub fn run(
    integ: &mut dyn Integrator,
    sys: &System,
    s: &mut State,
    h: f64,
    n: usize,
) -> Result<StepStats, StepError> {
    let mut total = StepStats::default();
    for _ in 0..n {
        total += integ.step(sys, s, h)?;
    }
    Ok(total)
}

/// Total energy (kinetic plus every potential) of `s`.
pub fn total_energy(sys: &System, s: &State) -> f64 {
    let mut e = Energies::default();
    sys.energies(&s.x, &s.v, &mut e);
    e.total()
}

/// A vertical chain in 3D: particle 0 fixed at the origin, particles `1..=n` of mass `m` below it
/// at spacing `spacing`, joined by springs of rest length `spacing` (stiffness `ks`, damping `kd`),
/// under gravity `(0, 0, -9.81)`. Returns the system and the state at rest.
pub fn hanging_chain(n: usize, m: f64, spacing: f64, ks: f64, kd: f64) -> (System, State) {
    let dim = 3;
    let np = n + 1;
    let masses = vec![m; np];
    let mut fixed = vec![false; np];
    fixed[0] = true;
    let springs = (0..n)
        .map(|i| Element {
            cond: Spring::between(dim, i, i + 1, spacing),
            ks,
            kd,
        })
        .collect();
    let forces: Vec<Box<dyn Force>> = vec![
        Box::new(SoftCondition::new("springs", dim, springs)),
        Box::new(Gravity::new(dim, &[0.0, 0.0, -9.81], &masses, &fixed)),
    ];
    let sys = particles(dim, &masses, &fixed, forces);
    let mut x = vec![0.0; np * dim];
    for p in 0..np {
        x[p * dim + 2] = -(p as f64) * spacing;
    }
    let state = State {
        t: 0.0,
        x,
        v: vec![0.0; np * dim],
    };
    (sys, state)
}

/// A small 2D system with a fixed particle: particle 0 fixed at `(0, 1)`, particles 1 and 2 hanging
/// from it by damped springs (one of zero rest length, damped isotropically: particles 1 and 2 head
/// for each other, and damping along a zero-length spring turns fast near coincidence, which
/// would spoil the smoothness the order tests rely on), under gravity and drag.
pub fn with_fixed_particle() -> (System, State) {
    let dim = 2;
    let m = [2.0, 1.0, 0.5];
    let fixed = [true, false, false];
    let springs = vec![
        Element {
            cond: Spring::between(dim, 0, 1, 0.5),
            ks: 40.0,
            kd: 0.3,
        },
        Element {
            cond: Spring::between(dim, 1, 2, 0.0).with_damping(Damping::Isotropic),
            ks: 25.0,
            kd: 0.1,
        },
    ];
    let forces: Vec<Box<dyn Force>> = vec![
        Box::new(SoftCondition::new("springs", dim, springs)),
        Box::new(Gravity::new(dim, &[0.0, -9.81], &m, &fixed)),
        Box::new(Drag::new(dim, 0.05, &fixed)),
    ];
    let sys = particles(dim, &m, &fixed, forces);
    let state = State {
        t: 0.0,
        x: vec![0.0, 1.0, 0.4, 0.7, 0.9, 0.2],
        v: vec![0.0, 0.0, 1.5, -0.5, -1.0, 2.0],
    };
    (sys, state)
}

/// Loads a scene from `text` (named `test.toml` in messages), panicking with the message and the
/// text on bad input.
pub fn load_scene(text: &str) -> stiffbench::scene::Scene {
    stiffbench::scene::load_str(text, "test.toml", &[]).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

/// Runs `sc` under `integrator` at step `dt` to `t_end` with default settings, asserting that the
/// run completed.
pub fn run_completed(
    sc: &stiffbench::scene::Scene,
    integrator: &str,
    dt: f64,
    t_end: f64,
) -> stiffbench::run::Outcome {
    let cfg = stiffbench::run::RunConfig::new(integrator, dt, t_end);
    let o = stiffbench::run::simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(
        o.summary.status, "completed",
        "{integrator}: {:?}",
        o.summary.reason
    );
    o
}

/// The command-line tests' scene file: a unit oscillator in 2D (a particle of 1 kg on a
/// zero-rest spring of 1 N/m to the origin), symplectic Euler at 0.1 s to 1 s.
pub const OSC_SCENE: &str = r#"
dim = 2
[integrator]
name = "symplectic-euler"
dt = 0.1
t_end = 1.0
[[particle]]
x = [1.0, 0.0]
mass = 1.0
[[spring]]
a = 0
anchor = [0.0, 0.0]
ks = 1.0
rest = 0.0
"#;

/// The stiffbench binary, as a command to add arguments to.
pub fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_stiffbench"))
}

/// A fresh, empty folder `stiffbench-<prefix>-<pid>-<name>` in the temporary directory.
pub fn tmp_dir(prefix: &str, name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("stiffbench-{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The swinging chain of issue 11 as scene text (experiments/scenes/swing-chain.toml and
/// swing-rods.toml): 10 beads of 1 g, 0.1 m apart on a horizontal line, the first fixed, 2D,
/// gravity; `links` is "rods" (distance constraints, kkt) or "springs" (stiffness `ks`).
pub fn swing_chain(links: &str, ks: &str) -> String {
    let mut s = String::from("dim = 2\ngravity = [0.0, -9.81]\n[integrator]\nformulation = \"auto\"\n");
    if links == "rods" {
        s += "[constraints]\nmethod = \"kkt\"\n";
    }
    for i in 0..10 {
        let fixed = if i == 0 { "fixed = true\n" } else { "" };
        s += &format!(
            "[[particle]]\nx = [{}, 0.0]\nmass = 0.001\n{fixed}",
            0.1 * i as f64
        );
    }
    for i in 0..9 {
        if links == "rods" {
            s += &format!("[[constraint]]\nkind = \"distance\"\na = {i}\nb = {}\n", i + 1);
        } else {
            s += &format!("[[spring]]\na = {i}\nb = {}\nks = {ks}\n", i + 1);
        }
    }
    s
}

/// Options with `rtol = atol = tol` (the adaptive methods' tolerances).
pub fn tol_opts(tol: f64) -> Options {
    Options {
        rtol: tol,
        atol: tol,
        ..Options::default()
    }
}

/// The global error a method of order `p` whose local error per step is held at `tol` reaches:
/// `10 tol^(p/(p+1))` (the steps scale like `tol^(1/(p+1))`).
pub fn tolerance_bound(p: u32, tol: f64) -> f64 {
    10.0 * tol.powf(p as f64 / (p as f64 + 1.0))
}

/// The complete elliptic integral of the first kind `K(k)` by the arithmetic-geometric mean.
pub fn elliptic_k(k: f64) -> f64 {
    let (mut a, mut b) = (1.0f64, (1.0 - k * k).sqrt());
    for _ in 0..30 {
        (a, b) = (0.5 * (a + b), (a * b).sqrt());
    }
    std::f64::consts::PI / (2.0 * a)
}
