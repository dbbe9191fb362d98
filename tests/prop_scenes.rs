//! Property test: random small valid scenes run for a few steps under every integrator.
//!
//! A scene is drawn from particles (some fixed), springs (between particles or to anchors, rest
//! length given, zero or the initial length), drag, gravity, a plane obstacle below every
//! particle (with restitution and friction), a distance constraint (a rod to an anchor), a small
//! cloth grid, and the constraint and contact methods. Only the contract
//! is checked, never a number of the physics:
//! - the scene loads (`scene::load_str`: a valid scene is never refused);
//! - `run::simulate` under every integrator neither panics nor hangs, and ends `completed`, or
//!   `diverged` with a reason;
//! - through the binary, a few cases: `run` exits 0 on a valid scene (completed or diverged) and
//!   writes `summary.json` with such a status; a scene broken by one bad value exits 2 and writes
//!   nothing.
//!
//! The sizes are bounded whatever the seed (at most 5 particles, a 4 x 4 cloth, 6 steps), and the
//! number of cases is fixed, so the test stays well under a few seconds in release.

use proptest::prelude::*;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::Command;
use stiffbench::integrate::INTEGRATORS;
use stiffbench::run::{simulate, RunConfig};
use stiffbench::scene;

/// A spring's second end.
#[derive(Clone, Debug)]
enum End {
    Particle(usize),
    Anchor(Vec<f64>),
}

#[derive(Clone, Debug)]
enum Rest {
    Initial,
    Zero,
    Given(f64),
}

#[derive(Clone, Debug)]
struct SpringSpec {
    a: usize,
    end: End,
    ks: f64,
    kd: f64,
    rest: Rest,
}

#[derive(Clone, Debug)]
struct ClothSpec {
    nx: usize,
    ny: usize,
    ks: f64,
    kd: f64,
    shear: bool,
    bend: bool,
}

/// A random small scene, as the generator draws it (indices are reduced modulo the particle count
/// when the scene is written).
#[derive(Clone, Debug)]
struct SceneSpec {
    dim: usize,
    particles: Vec<(Vec<f64>, Vec<f64>, f64, bool)>,
    springs: Vec<SpringSpec>,
    drag: Option<f64>,
    gravity: Option<Vec<f64>>,
    /// normal, restitution, friction coefficient
    plane: Option<(Vec<f64>, f64, f64)>,
    rod: Option<(usize, Vec<f64>)>,
    cloth: Option<ClothSpec>,
    /// `[constraints] method` (an index into [`CONSTRAINT_METHODS`], none: the default)
    constraint_method: Option<usize>,
    /// `[contact] method` (an index into [`CONTACT_METHODS`], none: the default)
    contact_method: Option<usize>,
    dt: f64,
    steps: usize,
}

const CONSTRAINT_METHODS: [&str; 5] = ["auto", "multipliers", "projection", "penalty", "kkt"];
const CONTACT_METHODS: [&str; 2] = ["qp", "simple"];

fn vector(dim: usize, r: f64) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-r..r, dim)
}

/// A stiffness spread over decades: 0 or 10^[-2, 5].
fn stiffness() -> impl Strategy<Value = f64> {
    prop_oneof![1 => Just(0.0), 6 => (-2.0f64..5.0).prop_map(|e| 10f64.powf(e))]
}

fn spring(dim: usize) -> impl Strategy<Value = SpringSpec> {
    let end = prop_oneof![
        (0usize..8).prop_map(End::Particle),
        vector(dim, 2.0).prop_map(End::Anchor)
    ];
    let rest = prop_oneof![
        Just(Rest::Initial),
        Just(Rest::Zero),
        (0.01f64..2.0).prop_map(Rest::Given)
    ];
    (
        0usize..8,
        end,
        stiffness(),
        prop_oneof![Just(0.0), 0.0f64..2.0],
        rest,
    )
        .prop_map(|(a, end, ks, kd, rest)| SpringSpec { a, end, ks, kd, rest })
}

fn cloth() -> impl Strategy<Value = ClothSpec> {
    (
        2usize..=4,
        2usize..=4,
        stiffness(),
        0.0f64..1.0,
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(|(nx, ny, ks, kd, shear, bend)| ClothSpec {
            nx,
            ny,
            ks,
            kd,
            shear,
            bend,
        })
}

fn scene_spec() -> impl Strategy<Value = SceneSpec> {
    (2usize..=3).prop_flat_map(|dim| {
        let particle = (
            vector(dim, 1.0),
            vector(dim, 1.0),
            0.1f64..10.0,
            prop::bool::weighted(0.2),
        );
        (
            Just(dim),
            prop::collection::vec(particle, 1..=5),
            prop::collection::vec(spring(dim), 0..=4),
            prop::option::of(0.0f64..2.0),
            prop::option::of(vector(dim, 10.0)),
            prop::option::of((
                vector(dim, 1.0),
                0.0f64..=1.0,
                prop_oneof![Just(0.0), 0.0f64..1.0],
            )),
            prop::option::of((0usize..8, vector(dim, 2.0))),
            prop::option::weighted(0.3, cloth()),
            (
                prop::option::of(0..CONSTRAINT_METHODS.len()),
                prop::option::of(0..CONTACT_METHODS.len()),
                (-4.0f64..-2.0).prop_map(|e| 10f64.powf(e)),
                1usize..=6,
            ),
        )
            .prop_map(
                |(
                    dim,
                    particles,
                    springs,
                    drag,
                    gravity,
                    plane,
                    rod,
                    cloth,
                    (constraint_method, contact_method, dt, steps),
                )| SceneSpec {
                    dim,
                    particles,
                    springs,
                    drag,
                    gravity,
                    plane,
                    rod,
                    cloth,
                    constraint_method,
                    contact_method,
                    dt,
                    steps,
                },
            )
    })
}

fn vec_text(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
    format!("[{}]", parts.join(", "))
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

impl SceneSpec {
    /// The scene's TOML text (always a valid scene: degenerate draws are left out).
    fn text(&self) -> String {
        let mut s = String::new();
        let n = self.particles.len();
        let _ = writeln!(s, "dim = {}", self.dim);
        if let Some(g) = &self.gravity {
            let _ = writeln!(s, "gravity = {}", vec_text(g));
        }
        let _ = writeln!(
            s,
            "[integrator]\ndt = {:?}\nt_end = {:?}",
            self.dt,
            self.dt * self.steps as f64
        );
        for (x, v, m, fixed) in &self.particles {
            let _ = writeln!(s, "[[particle]]\nx = {}\nmass = {m:?}", vec_text(x));
            if *fixed {
                let _ = writeln!(s, "fixed = true");
            } else {
                let _ = writeln!(s, "v = {}", vec_text(v));
            }
        }
        for sp in &self.springs {
            self.write_spring(&mut s, sp);
        }
        if let Some(kd) = self.drag {
            let _ = writeln!(s, "[[drag]]\nkd = {kd:?}");
        }
        self.write_rod(&mut s, n);
        self.write_cloth(&mut s);
        self.write_plane(&mut s);
        if let Some(m) = self.constraint_method {
            let _ = writeln!(s, "[constraints]\nmethod = \"{}\"", CONSTRAINT_METHODS[m]);
        }
        if let Some(m) = self.contact_method {
            let _ = writeln!(s, "[contact]\nmethod = \"{}\"", CONTACT_METHODS[m]);
        }
        s
    }

    fn write_spring(&self, s: &mut String, sp: &SpringSpec) {
        let n = self.particles.len();
        let a = sp.a % n;
        let xa = &self.particles[a].0;
        let (end, xb) = match &sp.end {
            End::Particle(b) if n > 1 && *b % n != a => {
                (format!("b = {}", b % n), self.particles[b % n].0.clone())
            }
            End::Particle(_) => return,
            End::Anchor(p) => (format!("anchor = {}", vec_text(p)), p.clone()),
        };
        let rest = match sp.rest {
            Rest::Initial if distance(xa, &xb) < 1e-3 => return,
            Rest::Initial => String::new(),
            Rest::Zero => "rest = 0.0\n".to_string(),
            Rest::Given(r) => format!("rest = {r:?}\n"),
        };
        let _ = write!(
            s,
            "[[spring]]\na = {a}\n{end}\nks = {:?}\nkd = {:?}\n{rest}",
            sp.ks, sp.kd
        );
    }

    /// A rod from a moving particle to an anchor at least 1 cm away.
    fn write_rod(&self, s: &mut String, n: usize) {
        let Some((a, anchor)) = &self.rod else { return };
        let a = a % n;
        let (x, _, _, fixed) = &self.particles[a];
        if *fixed || distance(x, anchor) < 1e-2 {
            return;
        }
        let _ = writeln!(
            s,
            "[[constraint]]\nkind = \"distance\"\na = {a}\nanchor = {}",
            vec_text(anchor)
        );
    }

    fn write_cloth(&self, s: &mut String) {
        let Some(c) = &self.cloth else { return };
        let origin = vec![2.0; self.dim];
        let _ = writeln!(
            s,
            "[[cloth]]\nwidth = 0.5\nheight = 0.5\nnx = {}\nny = {}\nmass = 0.2\norigin = {}\n\
             pin = [\"top-left\"]\nstructural = {{ ks = {:?}, kd = {:?} }}",
            c.nx,
            c.ny,
            vec_text(&origin),
            c.ks,
            c.kd
        );
        if c.shear {
            let _ = writeln!(s, "shear = {{ ks = {:?}, kd = {:?} }}", c.ks, c.kd);
        }
        if c.bend && c.nx > 2 && c.ny > 2 {
            let _ = writeln!(s, "bend = {{ ks = {:?} }}", c.ks / 10.0);
        }
    }

    /// A plane obstacle 5 cm below every particle (the cloth's included), with a non-degenerate
    /// normal.
    fn write_plane(&self, s: &mut String) {
        let Some((normal, restitution, friction)) = &self.plane else {
            return;
        };
        let norm = dot(normal, normal).sqrt();
        if norm < 0.1 {
            return;
        }
        let mut lowest = self
            .particles
            .iter()
            .map(|p| dot(normal, &p.0))
            .fold(f64::INFINITY, f64::min);
        if self.cloth.is_some() {
            // the cloth lies in the box [2, 2.5]^dim
            let corner: f64 = normal.iter().map(|c| 2.0 * c + 0.5 * c.min(0.0)).sum();
            lowest = lowest.min(corner);
        }
        let offset = lowest - 0.05 * norm;
        let _ = writeln!(
            s,
            "[[plane]]\nnormal = {}\noffset = {offset:?}\nrestitution = {restitution:?}\nfriction = {friction:?}",
            vec_text(normal)
        );
    }
}

/// The fixed number of cases, or `PROPTEST_CASES` for a longer search by hand.
fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// The run's contract: completed, or diverged with a reason.
fn check_status(status: &str, reason: Option<&str>, what: &str) -> Result<(), TestCaseError> {
    prop_assert!(
        status == "completed" || (status == "diverged" && reason.is_some_and(|r| !r.is_empty())),
        "{what}: status {status:?}, reason {reason:?}"
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(96), max_shrink_iters: 200, ..ProptestConfig::default() })]

    #[test]
    fn prop_random_scenes_run_under_every_integrator(spec in scene_spec()) {
        let text = spec.text();
        let sc = scene::load_str(&text, "prop.toml", &[])
            .map_err(|e| TestCaseError::fail(format!("valid scene refused: {e}\n{text}")))?;
        for info in INTEGRATORS {
            let mut cfg = RunConfig::new(info.name, spec.dt, spec.dt * spec.steps as f64);
            cfg.trajectory = false;
            let out = simulate(&sc.system, sc.state.clone(), &cfg);
            let s = &out.summary;
            check_status(&s.status, s.reason.as_deref(), &format!("{}\n{text}", info.name))?;
            prop_assert!(s.steps <= spec.steps, "{}: {} steps of {}", info.name, s.steps, spec.steps);
        }
    }
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stiffbench"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stiffbench-prop-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A value that makes a valid scene bad input: (the key's line to append after the first
/// `[[particle]]` table's `mass`, or a top-level line).
const BREAKERS: [&str; 4] = ["mass = -1.0", "mass = nan", "colour = 1", "mass = \"heavy\""];

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(8), max_shrink_iters: 20, ..ProptestConfig::default() })]

    #[test]
    fn prop_random_scenes_through_the_binary(spec in scene_spec(), which in 0usize..INTEGRATORS.len(), breaker in 0usize..BREAKERS.len()) {
        let dir = tmp(&format!("{which}-{breaker}-{}", spec.steps));
        let text = spec.text();
        let path = dir.join("scene.toml");
        std::fs::write(&path, &text).unwrap();
        let out_dir = dir.join("out");
        let name = INTEGRATORS[which].name;
        let out = bin().arg("run").arg(&path).args(["--integrator", name, "--out"]).arg(&out_dir).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).to_string();
        prop_assert_eq!(out.status.code(), Some(0), "{}: {}\n{}", name, stderr, text);
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap()).unwrap();
        check_status(
            summary["status"].as_str().unwrap_or(""),
            summary["reason"].as_str(),
            &format!("{name} (binary)\n{text}"),
        )?;

        // the same scene with one bad value in the first particle: exit 2, the key named, no output
        let bad_text = text.replacen("\nmass = ", &format!("\n{}\nmass_was = ", BREAKERS[breaker]), 1);
        let bad_text = bad_text.replacen("\nmass_was = ", "\n# ", 1);
        let bad_path = dir.join("bad.toml");
        std::fs::write(&bad_path, &bad_text).unwrap();
        let bad_out = dir.join("bad-out");
        let out = bin().arg("run").arg(&bad_path).args(["--integrator", name, "--out"]).arg(&bad_out).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).to_string();
        prop_assert_eq!(out.status.code(), Some(2), "{}\n{}", stderr, bad_text);
        prop_assert!(stderr.contains("bad.toml") && stderr.contains("particle[0]"), "{}", stderr);
        prop_assert!(!bad_out.exists(), "bad input wrote {}", bad_out.display());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
