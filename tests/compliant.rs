//! The compliant (mixed) formulation: soft terms as KKT rows with compliance
//! `e = 1 / (g (ks gc + kd))` (src/constraint/compliant.rs, docs/compliant.md).
//!
//! - at moderate ks it takes the primal step (the same solution to Newton's tolerance), on the
//!   swinging chain and on a small damped cloth;
//! - at ks = inf (compliance 0) it is the hard KKT step of the rod chain;
//! - `ks = inf` with the primal formulation or an integrator without a Newton solve is bad input
//!   (exit 2, the file and the key, no file written);
//! - the rows' geometric stiffness blocks `scale sum_r mu_r H_r` match finite differences of
//!   `J^T mu` on random and degenerate configurations, and their projection is PSD.

mod common;

use std::process::Command;
use stiffbench::constraint::compliant::row_block;
use stiffbench::model::cloth::{ClothRest, ClothShear, ClothStretch, StretchAxes};
use stiffbench::model::spring::Spring;
use stiffbench::model::triangle::{Triangle2, Triangle3};
use stiffbench::model::{Condition, MAX_K, MAX_ROWS};
use stiffbench::run::{simulate, Outcome, RunConfig};
use stiffbench::scene;

const H: f64 = 1.0 / 30.0;

fn chain(links: &str, ks: &str) -> String {
    common::swing_chain(links, ks)
}

const CLOTH: &str = r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[integrator]
formulation = "auto"
[[cloth]]
width = 0.5
height = 0.5
nx = 5
ny = 5
mass = 0.2
plane = "xz"
pin = ["top-left", "top-right"]
structural = { ks = 1000.0, kd = 0.5 }
shear = { ks = 500.0, kd = 0.25 }
bend = { ks = 50.0, kd = 0.05 }
"#;

fn run_text(text: &str, integrator: &str, h: f64, t_end: f64, overrides: &[&str]) -> Outcome {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let sc = scene::load_str(text, "test.toml", &o).unwrap();
    let cfg = RunConfig::new(integrator, h, t_end);
    let out = simulate(&sc.system, sc.state.clone(), &cfg);
    assert!(out.summary.divergence.is_none(), "{:?}", out.summary.divergence);
    out
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

#[test]
fn compliant_and_primal_agree_at_moderate_stiffness_on_the_chain() {
    let text = chain("springs", "1e3");
    let p = run_text(
        &text,
        "implicit-euler",
        H,
        5.0 * H,
        &["integrator.formulation=primal"],
    );
    let c = run_text(
        &text,
        "implicit-euler",
        H,
        5.0 * H,
        &["integrator.formulation=compliant"],
    );
    // the chain moved (so the comparison is not of two states at rest)
    assert!(max_diff(&p.state.x, &chain_rest()) > 1e-2);
    let (dx, dv) = (max_diff(&p.state.x, &c.state.x), max_diff(&p.state.v, &c.state.v));
    assert!(dx < 1e-10 && dv < 1e-9, "dx {dx:e} dv {dv:e}");
    // a different ks gives a different state (the comparison can fail)
    let other = run_text(&chain("springs", "2e3"), "implicit-euler", H, 5.0 * H, &[]);
    assert!(max_diff(&other.state.x, &c.state.x) > 1e-5);
}

fn chain_rest() -> Vec<f64> {
    (0..10).flat_map(|i| [0.1 * i as f64, 0.0]).collect()
}

#[test]
fn compliant_and_primal_agree_at_moderate_stiffness_on_a_cloth() {
    let h = 1.0 / 60.0;
    let p = run_text(
        CLOTH,
        "implicit-euler",
        h,
        5.0 * h,
        &["integrator.formulation=primal"],
    );
    let c = run_text(
        CLOTH,
        "implicit-euler",
        h,
        5.0 * h,
        &["integrator.formulation=compliant"],
    );
    let (dx, dv) = (max_diff(&p.state.x, &c.state.x), max_diff(&p.state.v, &c.state.v));
    assert!(dx < 1e-10 && dv < 1e-9, "dx {dx:e} dv {dv:e}");
    // the two runs did use the two formulations
    let sc = scene::load_str(CLOTH, "t.toml", &["integrator.formulation=compliant".into()]).unwrap();
    assert!(
        sc.system
            .compliant_mask(Some(h))
            .iter()
            .filter(|m| !m.is_empty())
            .count()
            == 3
    );
    let sc = scene::load_str(CLOTH, "t.toml", &["integrator.formulation=primal".into()]).unwrap();
    assert!(sc.system.compliant_mask(Some(h)).iter().all(|m| m.is_empty()));
    assert!(c.summary.stats.newton_iterations <= 5 * 10);
}

#[test]
fn compliance_zero_reproduces_the_hard_kkt_step() {
    for integrator in ["implicit-euler", "bdf2", "implicit-midpoint"] {
        let rods = run_text(&chain("rods", ""), integrator, H, 5.0 * H, &[]);
        let rigid = run_text(&chain("springs", "inf"), integrator, H, 5.0 * H, &[]);
        let (dx, dv) = (
            max_diff(&rods.state.x, &rigid.state.x),
            max_diff(&rods.state.v, &rigid.state.v),
        );
        assert!(dx < 1e-10 && dv < 1e-9, "{integrator}: dx {dx:e} dv {dv:e}");
        // and a rigid spring's energy is reported as 0
        let w = rigid.record.energy_width();
        let spring_col = 4 + rigid.record.terms.iter().position(|t| t == "spring").unwrap();
        assert!(rigid.record.energy.chunks(w).all(|r| r[spring_col] == 0.0));
    }
}

#[test]
fn auto_picks_by_the_dimensionless_stiffness() {
    // h^2 ks w with w = 2/m = 2000 1/kg, h = 1/30 s: 22 at ks = 10 (primal), 2222 at 1e3
    let sc = scene::load_str(&chain("springs", "10"), "t.toml", &[]).unwrap();
    assert!(sc.system.compliant_mask(Some(H)).iter().all(|m| m.is_empty()));
    let sc = scene::load_str(&chain("springs", "1e3"), "t.toml", &[]).unwrap();
    assert!(sc
        .system
        .compliant_mask(Some(H))
        .iter()
        .any(|m| m.iter().all(|&c| c)));
    // the threshold is 100: ks = 44 gives 97.8 (primal), ks = 46 gives 102 (compliant)
    let sc = scene::load_str(&chain("springs", "44"), "t.toml", &[]).unwrap();
    assert!(sc.system.compliant_mask(Some(H)).iter().all(|m| m.is_empty()));
    let sc = scene::load_str(&chain("springs", "46"), "t.toml", &[]).unwrap();
    assert!(!sc.system.compliant_mask(Some(H)).iter().all(|m| m.is_empty()));
    // a spring's own key wins over [integrator] formulation
    let sc = scene::load_str(
        &chain("springs", "1e3"),
        "t.toml",
        &[
            "spring.*.formulation=primal".into(),
            "integrator.formulation=compliant".into(),
        ],
    )
    .unwrap();
    assert!(sc.system.compliant_mask(Some(H)).iter().all(|m| m.is_empty()));
}

#[test]
fn rigid_springs_with_primal_or_explicit_integrators_are_bad_input() {
    let text = chain("springs", "inf");
    let e = scene::load_str(&text, "s.toml", &["spring.*.formulation=primal".into()]).unwrap_err();
    assert_eq!((e.file.as_str(), e.key.as_str()), ("s.toml", "spring[0].ks"));
    assert!(e.message.contains("compliant"), "{}", e.message);
    let e = scene::load_str(&text, "s.toml", &["integrator.formulation=primal".into()]).unwrap_err();
    assert_eq!(e.key, "spring[0].ks");
    let e = scene::load_str(&text, "s.toml", &["integrator.name=rk4".into()]).unwrap_err();
    assert_eq!(e.key, "spring[0].ks");
    assert!(e.message.contains("rk4"), "{}", e.message);
    let e = scene::load_str(&text, "s.toml", &["integrator.formulation=sideways".into()]).unwrap_err();
    assert_eq!(e.key, "integrator.formulation");
    // isotropic damping cannot be compliant
    let iso = chain("springs", "1e3").replace(
        "ks = 1e3\n",
        "ks = 1e3\nkd = 0.1\ndamping = \"isotropic\"\nformulation = \"compliant\"\n",
    );
    let e = scene::load_str(&iso, "s.toml", &[]).unwrap_err();
    assert_eq!(e.key, "spring[0].formulation");
}

#[test]
fn cli_refuses_rigid_springs_with_an_explicit_integrator_or_primal() {
    let dir = std::env::temp_dir().join(format!("stiffbench-compliant-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene_path = dir.join("rigid.toml");
    std::fs::write(
        &scene_path,
        chain("springs", "inf").replace(
            "[integrator]\n",
            "[integrator]\nname = \"implicit-euler\"\ndt = 0.0333\nt_end = 0.1\n",
        ),
    )
    .unwrap();
    for args in [
        vec!["--integrator", "symplectic-euler"],
        vec!["--integrator", "implicit-euler-linearized"],
        vec!["--formulation", "primal"],
    ] {
        let out_dir = dir.join(format!("out-{}", args[1]));
        let out = Command::new(env!("CARGO_BIN_EXE_stiffbench"))
            .arg("run")
            .arg(&scene_path)
            .args(&args)
            .arg("--out")
            .arg(&out_dir)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("rigid.toml") && err.contains("spring[0].ks"),
            "{args:?}: {err}"
        );
        assert!(!out_dir.exists(), "{args:?}: a folder was written");
    }
    // and the compliant run writes which formulation it used
    let out_dir = dir.join("out-ok");
    let out = Command::new(env!("CARGO_BIN_EXE_stiffbench"))
        .arg("run")
        .arg(&scene_path)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap()).unwrap();
    let options = &summary["provenance"]["options"];
    assert_eq!(options["formulation"], "auto");
    assert_eq!(options["formulation_used"]["spring"], "compliant");
    std::fs::remove_dir_all(&dir).ok();
}

/// A small deterministic generator (xorshift) of numbers in [-1, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// `J(xl)^T mu` (k values).
fn jt_mu(cond: &dyn Condition, xl: &[f64], mu: &[f64]) -> Vec<f64> {
    let (k, rows) = (xl.len(), cond.rows());
    let mut c = [0.0; MAX_ROWS];
    let mut jac = [0.0; MAX_ROWS * MAX_K];
    cond.eval(xl, &mut c[..rows], &mut jac[..rows * k]);
    (0..k)
        .map(|i| (0..rows).map(|r| jac[r * k + i] * mu[r]).sum())
        .collect()
}

/// `row_block(scale = 1, exact)` against central differences of `J^T mu`; returns the largest
/// relative error.
fn fd_error(cond: &dyn Condition, xl: &[f64], mu: &[f64]) -> f64 {
    let k = xl.len();
    let mut block = vec![0.0; k * k];
    row_block(cond, xl, mu, 1.0, false, &mut block);
    let scale = block.iter().fold(1e-12f64, |m, b| m.max(b.abs()));
    let mut err = 0.0f64;
    for j in 0..k {
        let step = 1e-6 * (1.0 + xl[j].abs());
        let (mut xp, mut xm) = (xl.to_vec(), xl.to_vec());
        xp[j] += step;
        xm[j] -= step;
        let (fp, fm) = (jt_mu(cond, &xp, mu), jt_mu(cond, &xm, mu));
        for i in 0..k {
            let fd = (fp[i] - fm[i]) / (2.0 * step);
            err = err.max((fd - block[i * k + j]).abs() / scale);
        }
    }
    err
}

fn conditions() -> Vec<(Box<dyn Condition>, usize)> {
    let rest = ClothRest::new([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]).unwrap();
    vec![
        (Box::new(Spring::between(2, 0, 1, 0.1)), 4),
        (Box::new(Spring::between(3, 0, 1, 0.1)), 6),
        (Box::new(Spring::between(3, 0, 1, 0.0)), 6),
        (Box::new(Triangle2::new(0, 1, 2, 0.1)), 6),
        (Box::new(Triangle3::new(0, 1, 2, 0.1)), 9),
        (
            Box::new(ClothStretch::new(
                3,
                [0, 1, 2],
                rest,
                [1.0, 1.0],
                StretchAxes::Both,
            )),
            9,
        ),
        (Box::new(ClothShear::new(3, [0, 1, 2], rest)), 9),
    ]
}

#[test]
fn geometric_blocks_match_finite_differences() {
    let mut rng = Rng(0x9e3779b97f4a7c15);
    for (cond, k) in conditions() {
        for trial in 0..20 {
            let xl: Vec<f64> = (0..k).map(|_| rng.next()).collect();
            let mu: Vec<f64> = (0..cond.rows()).map(|_| rng.next()).collect();
            let e = fd_error(cond.as_ref(), &xl, &mu);
            assert!(e < 1e-5, "k = {k} trial {trial}: relative error {e:e}");
        }
        // degenerate: two stencil points 1e-3 apart, the others on a line
        let mut xl: Vec<f64> = (0..k).map(|i| 0.1 * i as f64).collect();
        let d = k / cond.particles().len();
        for a in 0..d {
            xl[d + a] = xl[a] + if a == 0 { 1e-3 } else { 0.0 };
        }
        let mu: Vec<f64> = (0..cond.rows()).map(|r| 0.5 - r as f64).collect();
        let e = fd_error(cond.as_ref(), &xl, &mu);
        assert!(e < 1e-4, "k = {k} degenerate: relative error {e:e}");
    }
}

#[test]
fn projected_blocks_are_psd_and_keep_tension() {
    // a rod under tension (mu < 0 in the KKT sign convention, scale -g): the block is PSD and kept
    let rod = Spring::between(2, 0, 1, 0.1);
    let xl = [0.0, 0.0, 0.1, 0.02];
    let (mut exact, mut proj) = ([0.0; 16], [0.0; 16]);
    row_block(&rod, &xl, &[-0.3], -0.1, false, &mut exact);
    row_block(&rod, &xl, &[-0.3], -0.1, true, &mut proj);
    assert!(max_diff(&exact, &proj) < 1e-12);
    assert!(exact[0] > 0.0);
    // under compression it is clamped to zero
    row_block(&rod, &xl, &[0.3], -0.1, true, &mut proj);
    assert!(proj.iter().all(|p| p.abs() < 1e-12), "{proj:?}");
    // random blocks: every projected one has no negative eigenvalue (x^T B x >= 0)
    let mut rng = Rng(12345);
    for (cond, k) in conditions() {
        let xl: Vec<f64> = (0..k).map(|_| rng.next()).collect();
        let mu: Vec<f64> = (0..cond.rows()).map(|_| rng.next()).collect();
        let mut b = vec![0.0; k * k];
        row_block(cond.as_ref(), &xl, &mu, -1.0, true, &mut b);
        for _ in 0..20 {
            let v: Vec<f64> = (0..k).map(|_| rng.next()).collect();
            let q: f64 = (0..k)
                .map(|i| (0..k).map(|j| v[i] * b[i * k + j] * v[j]).sum::<f64>())
                .sum();
            assert!(q >= -1e-10, "k = {k}: {q}");
        }
    }
}
