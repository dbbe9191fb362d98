//! The Dzhanibekov flip period of the free top under each integrator (issue 13, docs/rigid.md),
//! against the closed form `T = 4 K(k) / lambda` of Jacobi's solution
//! (`stiffbench::rigid::free_top::flip_period`):
//!
//! ```text
//! cargo run --release --example rigid_flip_period [-- OUT_DIR]   # default docs/results/rigid-top-flip
//! ```
//!
//! runs experiments/scenes/rigid-top.toml under the integrators and steps of
//! experiments/rigid-top-flip.toml (over the same 30 s, three flips) and writes into OUT_DIR
//! `flip_period.csv` (one row a run: integrator, dt, status, the number of flips, the mean
//! measured period, its relative error against the closed form, and `Omega_y`'s lowest value)
//! and `flip_period.md` (the same as a table). A flip is a downward zero crossing of the
//! body-frame `Omega_y` (the intermediate axis), placed by linear interpolation between the
//! recorded steps; the mean period is `(t_last - t_first) / (flips - 1)`. A run that never flips
//! (or flips once) has no period. Counts only: no timings.

use std::fmt::Write as _;
use std::path::PathBuf;
use stiffbench::rigid::free_top::flip_period;
use stiffbench::run::{simulate, Outcome, RunConfig};
use stiffbench::scene::{self, Scene};

const INTEGRATORS: [&str; 9] = [
    "explicit-euler",
    "symplectic-euler",
    "velocity-verlet",
    "rk4",
    "implicit-euler",
    "implicit-euler-linearized",
    "implicit-midpoint",
    "bdf2",
    "rigid-splitting",
];
const DT: [f64; 4] = [0.02, 0.01, 0.005, 0.0025];
const T_END: f64 = 30.0;

/// Body 0's body-frame `Omega_y` at record `r`.
fn omega_y(o: &Outcome, sc: &Scene, r: usize) -> f64 {
    let nv = sc.system.layout.nv();
    o.record.v[r * nv + sc.system.layout.dofs(0).start + 4]
}

/// The downward zero crossings of `Omega_y` (linear interpolation between records).
fn crossings(o: &Outcome, sc: &Scene) -> Vec<f64> {
    let t = &o.record.times;
    let mut out = Vec::new();
    for r in 1..t.len() {
        let (a, b) = (omega_y(o, sc, r - 1), omega_y(o, sc, r));
        if a > 0.0 && b <= 0.0 {
            out.push(t[r - 1] + (t[r] - t[r - 1]) * a / (a - b));
        }
    }
    out
}

fn main() {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or("docs/results/rigid-top-flip".into()),
    );
    let sc = scene::load(std::path::Path::new("experiments/scenes/rigid-top.toml"), &[])
        .unwrap_or_else(|e| panic!("{e}"));
    let (m, v) = (&sc.system.mass.m, &sc.state.v);
    let o = sc.system.layout.dofs(0).start;
    let j = [m[o + 3], m[o + 4], m[o + 5]];
    let w = [v[o + 3], v[o + 4], v[o + 5]];
    let period = flip_period(j, w);
    let mut csv = String::from("integrator,dt,status,flips,period_s,period_rel_error,omega_y_min\n");
    let mut md = format!(
        "# The flip period under each integrator\n\n`cargo run --release --example rigid_flip_period` (examples/rigid_flip_period.rs): \
experiments/scenes/rigid-top.toml over {T_END} s; a flip is a downward zero crossing of the body-frame `Omega_y`; \
the mean period is `(t_last - t_first) / (flips - 1)`, against the closed form `T = 4 K(k) / lambda` = {period:.6} s \
(`stiffbench::rigid::free_top::flip_period`, Landau & Lifshitz section 37). `Omega_y` starts at +4 rad/s and \
reaches about -4 at each half turn.\n\n\
| integrator | dt (s) | status | flips | mean period (s) | relative error | lowest Omega_y (rad/s) |\n|---|---|---|---|---|---|---|\n"
    );
    for name in INTEGRATORS {
        for h in DT {
            let cfg = RunConfig::new(name, h, T_END);
            let o = simulate(&sc.system, sc.state.clone(), &cfg);
            let status = o.summary.status.name();
            let c = crossings(&o, &sc);
            let lowest = (0..o.record.times.len())
                .map(|r| omega_y(&o, &sc, r))
                .fold(f64::INFINITY, f64::min);
            let mean = (c.len() >= 2).then(|| (c[c.len() - 1] - c[0]) / (c.len() - 1) as f64);
            let rel = mean.map(|p| (p - period) / period);
            let f = |x: Option<f64>, p: usize| x.map_or(String::new(), |x| format!("{x:.p$e}"));
            writeln!(
                csv,
                "{name},{h},{status},{},{},{},{lowest}",
                c.len(),
                f(mean, 9),
                f(rel, 3)
            )
            .unwrap();
            let g = |x: Option<f64>, s: String| x.map_or("–".to_string(), |_| s);
            writeln!(
                md,
                "| {name} | {h} | {status} | {} | {} | {} | {lowest:.3} |",
                c.len(),
                g(mean, format!("{:.4}", mean.unwrap_or(0.0))),
                g(rel, format!("{:+.2e}", rel.unwrap_or(0.0))),
            )
            .unwrap();
        }
    }
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("flip_period.csv"), csv).unwrap();
    std::fs::write(out.join("flip_period.md"), md).unwrap();
    eprintln!(
        "closed-form period {period:.6} s; wrote {}",
        out.join("flip_period.md").display()
    );
}
