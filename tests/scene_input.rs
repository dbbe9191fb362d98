//! The scene loader: every validation check names the file and the key, `--set` overrides, defaults,
//! only the terms a scene names are built, the built-in scenes load.

use stiffbench::scene::{self, apply_override, builtin, builtin_names, InputError, Scene};

const FILE: &str = "test.toml";

/// A 2D scene of two free particles, with `top` before the tables and `tables` after them.
fn two(top: &str, tables: &str) -> String {
    format!(
        "dim = 2\n{top}\n[[particle]]\nx = [0.0, 0.0]\nmass = 1.0\n\n[[particle]]\nx = [1.0, 0.0]\nmass = 2.0\n\n{tables}\n"
    )
}

/// A 3D scene of one fixed and one free particle, with `top` and `tables` as for [`two`].
fn three(top: &str, tables: &str) -> String {
    format!(
        "{top}\n[[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 1.0\nfixed = true\n\n[[particle]]\nx = [0.0, 0.0, -1.0]\nmass = 0.5\n\n{tables}\n"
    )
}

fn ok(text: &str) -> Scene {
    scene::load_str(text, FILE, &[]).unwrap_or_else(|e| panic!("rejected: {e}\n{text}"))
}

fn ok_with(text: &str, sets: &[&str]) -> Scene {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    scene::load_str(text, FILE, &sets).unwrap_or_else(|e| panic!("rejected: {e}\n{text}"))
}

/// Loads `text` expecting an error at `key`, checks that the message names the file and the key.
fn bad(text: &str, key: &str) -> InputError {
    let e = scene::load_str(text, FILE, &[]).expect_err(&format!("accepted, but {key} is wrong:\n{text}"));
    check_names(&e, key);
    e
}

fn bad_with(text: &str, sets: &[&str], key: &str) -> InputError {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let e = scene::load_str(text, FILE, &sets).expect_err(&format!("accepted, but {key} is wrong"));
    check_names(&e, key);
    e
}

fn check_names(e: &InputError, key: &str) {
    assert_eq!(e.file, FILE, "{e}");
    assert_eq!(e.key, key, "{e}");
    assert!(!e.message.is_empty());
    assert!(e.to_string().starts_with(&format!("{FILE}: {key}: ")), "{e}");
}

fn spring_energy(s: &Scene) -> f64 {
    let term = s
        .system
        .forces
        .iter()
        .find(|f| f.name() == "spring")
        .expect("a spring term");
    term.potential(&s.state.x).unwrap()
}

fn force(s: &Scene) -> Vec<f64> {
    let mut f = vec![0.0; s.system.nv()];
    s.system.force(s.state.t, &s.state.x, &s.state.v, &mut f);
    f
}

fn term_names(s: &Scene) -> Vec<&str> {
    s.counts.terms.iter().map(|(n, _)| n.as_str()).collect()
}

// ---- the error type ----

#[test]
fn input_error_displays_file_key_message() {
    let e = InputError {
        file: "a.toml".into(),
        key: "spring[2].ks".into(),
        message: "must be >= 0".into(),
    };
    assert_eq!(e.to_string(), "a.toml: spring[2].ks: must be >= 0");
    let _: &dyn std::error::Error = &e;
}

// ---- validation, one check at a time ----

#[test]
fn dim_is_2_or_3() {
    for d in ["1", "4", "0", "-3"] {
        let e = bad(&two("", "").replace("dim = 2", &format!("dim = {d}")), "dim");
        assert!(e.message.contains("2 or 3"), "{e}");
    }
    bad(&two("", "").replace("dim = 2", "dim = 2.5"), "dim");
    bad(&two("", "").replace("dim = 2", "dim = \"2\""), "dim");
    // default 3
    assert_eq!(ok(&three("", "")).dim, 3);
    assert_eq!(ok(&two("", "")).dim, 2);
}

#[test]
fn every_number_is_finite() {
    bad(
        &two("", "").replace("mass = 1.0", "mass = nan"),
        "particle[0].mass",
    );
    bad(
        &two("", "").replace("mass = 2.0", "mass = inf"),
        "particle[1].mass",
    );
    bad(
        &two("", "").replace("x = [1.0, 0.0]", "x = [1.0, nan]"),
        "particle[1].x",
    );
    bad(&two("gravity = [0.0, -inf]", ""), "gravity");
    // ks = inf is the rigid limit (issue 11); -inf and nan are still refused
    bad(&two("", "[[spring]]\na = 0\nb = 1\nks = -inf"), "spring[0].ks");
    bad(&two("", "[[spring]]\na = 0\nb = 1\nks = nan"), "spring[0].ks");
    bad(
        &two("", "[[spring]]\na = 0\nb = 1\nks = 1.0\nkd = nan"),
        "spring[0].kd",
    );
    bad(
        &two("", "[[spring]]\na = 0\nb = 1\nks = 1.0\nrest = inf"),
        "spring[0].rest",
    );
    bad(
        &two("", "[[spring]]\na = 0\nanchor = [nan, 0.0]\nks = 1.0"),
        "spring[0].anchor",
    );
    bad(&two("", "[integrator]\ndt = nan"), "integrator.dt");
    bad(&two("", "[integrator]\nt_end = inf"), "integrator.t_end");
    bad(&two("", "[[drag]]\nkd = nan"), "drag[0].kd");
    bad(
        &two(
            "",
            "[[field]]\nkind = \"attractor\"\ncentre = [0.0, 0.0]\nstrength = nan\neps = 0.1",
        ),
        "field[0].strength",
    );
    bad(
        &two("", "[divergence]\nenergy_factor = inf"),
        "divergence.energy_factor",
    );
}

#[test]
fn vectors_have_dim_numbers() {
    let e = bad(
        &two("", "").replace("x = [1.0, 0.0]", "x = [1.0, 0.0, 0.0]"),
        "particle[1].x",
    );
    assert!(e.message.contains("expected 2 numbers"), "{e}");
    bad(
        &two("", "").replace("x = [0.0, 0.0]", "x = [0.0]"),
        "particle[0].x",
    );
    bad(
        &two("", "").replace("x = [0.0, 0.0]\n", "x = [0.0, 0.0]\nv = [1.0, 2.0, 3.0]\n"),
        "particle[0].v",
    );
    bad(&two("gravity = [0.0, 0.0, -9.81]", ""), "gravity");
    bad(
        &two("", "[[spring]]\na = 0\nanchor = [0.0, 0.0, 0.0]\nks = 1.0"),
        "spring[0].anchor",
    );
    // default dim is 3: a 2D vector is wrong
    bad(&three("gravity = [0.0, -9.81]", ""), "gravity");
    bad(
        &three("", "[[field]]\nkind = \"wind\"\nvelocity = [1.0, 0.0]\nkd = 0.1"),
        "field[0].velocity",
    );
}

#[test]
fn mass_is_positive() {
    bad(
        &two("", "").replace("mass = 1.0", "mass = 0.0"),
        "particle[0].mass",
    );
    let e = bad(
        &two("", "").replace("mass = 2.0", "mass = -2.0"),
        "particle[1].mass",
    );
    assert!(e.message.contains("> 0"), "{e}");
}

#[test]
fn spring_ks_kd_rest_are_not_negative() {
    bad(&two("", "[[spring]]\na = 0\nb = 1\nks = -1.0"), "spring[0].ks");
    bad(
        &two("", "[[spring]]\na = 0\nb = 1\nks = 1.0\nkd = -0.1"),
        "spring[0].kd",
    );
    bad(
        &two("", "[[spring]]\na = 0\nb = 1\nks = 1.0\nrest = -0.5"),
        "spring[0].rest",
    );
    // zero is allowed for all three
    ok(&two(
        "",
        "[[spring]]\na = 0\nb = 1\nks = 0.0\nkd = 0.0\nrest = 0.0",
    ));
}

#[test]
fn spring_has_exactly_one_of_b_and_anchor() {
    let e = bad(
        &two("", "[[spring]]\na = 0\nb = 1\nanchor = [0.0, 0.0]\nks = 1.0"),
        "spring[0]",
    );
    assert!(e.message.contains("not both"), "{e}");
    let e = bad(&two("", "[[spring]]\na = 0\nks = 1.0"), "spring[0]");
    assert!(e.message.contains("anchor"), "{e}");
}

#[test]
fn indices_are_in_range_and_distinct() {
    let springs = "[[spring]]\na = 0\nb = 1\nks = 1.0\n\n";
    bad(
        &two("", &format!("{springs}[[spring]]\na = 2\nb = 1\nks = 1.0")),
        "spring[1].a",
    );
    bad(
        &two("", &format!("{springs}[[spring]]\na = 0\nb = 7\nks = 1.0")),
        "spring[1].b",
    );
    bad(
        &two(
            "",
            &format!("{springs}[[spring]]\na = 5\nanchor = [0.0, 0.0]\nks = 1.0"),
        ),
        "spring[1].a",
    );
    let e = bad(&two("", "[[spring]]\na = 1\nb = 1\nks = 1.0"), "spring[0].b");
    assert!(e.message.contains("differ"), "{e}");
    // negative and fractional indices are type errors at the key
    bad(&two("", "[[spring]]\na = -1\nb = 1\nks = 1.0"), "spring[0].a");
    bad(&two("", "[[spring]]\na = 0\nb = 1.0\nks = 1.0"), "spring[0].b");
}

#[test]
fn at_least_one_particle() {
    bad("dim = 2\n", "particle");
    bad("dim = 2\nparticle = []\n", "particle");
    bad(
        "dim = 3\ngravity = [0.0, 0.0, -9.81]\n[integrator]\ndt = 0.1\n",
        "particle",
    );
}

#[test]
fn integrator_dt_and_t_end_are_positive() {
    bad(&two("", "[integrator]\ndt = 0.0"), "integrator.dt");
    bad(&two("", "[integrator]\ndt = -0.01"), "integrator.dt");
    bad(&two("", "[integrator]\nt_end = 0.0"), "integrator.t_end");
    bad(&two("", "[integrator]\nt_end = -1.0"), "integrator.t_end");
    bad(&two("", "[integrator]\nrtol = 0.0"), "integrator.rtol");
    bad(&two("", "[integrator]\natol = -1e-9"), "integrator.atol");
    bad(&two("", "[integrator]\ndt = \"small\""), "integrator.dt");
    let s = ok(&two(
        "",
        "[integrator]\ndt = 0.01\nt_end = 2\nrtol = 1e-8\natol = 1e-10",
    ));
    assert_eq!(s.integrator.dt, Some(0.01));
    assert_eq!(s.integrator.t_end, Some(2.0));
    assert_eq!(s.integrator.rtol, Some(1e-8));
    assert_eq!(s.integrator.atol, Some(1e-10));
    assert_eq!(s.integrator.name, None);
    // absent table: all None
    assert_eq!(ok(&two("", "")).integrator, scene::IntegratorSection::default());
}

#[test]
fn integrator_name_is_known() {
    let e = bad(
        &two("", "[integrator]\nname = \"leapfrog-ish\""),
        "integrator.name",
    );
    assert!(
        e.message.contains("leapfrog-ish") && e.message.contains("rk4"),
        "{e}"
    );
    bad(&two("", "[integrator]\nname = 4"), "integrator.name");
    for info in stiffbench::integrate::INTEGRATORS {
        let s = ok(&two("", &format!("[integrator]\nname = \"{}\"", info.name)));
        assert_eq!(s.integrator.name.as_deref(), Some(info.name));
    }
}

#[test]
fn unknown_keys_are_errors() {
    let e = bad(&two("gravty = [0.0, -9.81]", ""), "gravty");
    assert!(e.message.contains("unknown key"), "{e}");
    bad(
        &two("", "[[spring]]\na = 0\nb = 1\nks = 1.0\nkss = 2.0"),
        "spring[0].kss",
    );
    bad(&two("", "[integrator]\nsteps = 100"), "integrator.steps");
    bad(
        &two("", "").replace("mass = 2.0", "mass = 2.0\nvelocity = [0.0, 0.0]"),
        "particle[1].velocity",
    );
    bad(&two("", "[[drag]]\nkd = 0.1\nlinear = true"), "drag[0].linear");
    bad(
        &two(
            "",
            "[[field]]\nkind = \"wind\"\nvelocity = [1.0, 0.0]\nkd = 0.1\nturbulence = 0.5",
        ),
        "field[0].turbulence",
    );
    bad(
        &two(
            "",
            "[[field]]\nkind = \"attractor\"\ncentre = [0.0, 0.0]\nstrength = 1.0\neps = 0.1\nkd = 1.0",
        ),
        "field[0].kd",
    );
    bad(&two("", "[divergence]\nfactor = 10.0"), "divergence.factor");
    bad(
        &two("", "[[plane]]\nnormal = [0.0, 1.0]\nstiffness = 0.3"),
        "plane[0].stiffness",
    );
    bad(
        &two(
            "",
            "[[constraint]]\nkind = \"distance\"\na = 0\nb = 1\nstiff = true",
        ),
        "constraint[0].stiff",
    );
}

#[test]
fn wrong_types_and_missing_keys_name_the_key() {
    let e = bad(
        &two("", "[[spring]]\na = 0\nb = 1\nks = \"stiff\""),
        "spring[0].ks",
    );
    assert!(e.message.contains("invalid type"), "{e}");
    let e = bad(&two("", "").replace("mass = 1.0\n", ""), "particle[0].mass");
    assert!(e.message.contains("missing"), "{e}");
    bad(&two("", "").replace("x = [1.0, 0.0]\n", ""), "particle[1].x");
    bad(&two("", "[[spring]]\na = 0\nb = 1"), "spring[0].ks");
    bad(&two("", "[[spring]]\nb = 1\nks = 1.0"), "spring[0].a");
    bad(
        &two("", "").replace("mass = 2.0", "mass = 2.0\nfixed = 1"),
        "particle[1].fixed",
    );
    bad(
        &two("", "").replace("x = [0.0, 0.0]", "x = \"origin\""),
        "particle[0].x",
    );
    bad(&two("spring = 3", ""), "spring");
    bad(&two("integrator = 3", ""), "integrator");
    bad(&two("gravity = -9.81", ""), "gravity");
    bad(&two("", "[[drag]]"), "drag[0].kd");
}

#[test]
fn drag_kd_is_not_negative() {
    let e = bad(&two("", "[[drag]]\nkd = -0.1"), "drag[0].kd");
    assert!(e.message.contains(">= 0"), "{e}");
    bad(
        &two("", "[[drag]]\nkd = 0.1\n\n[[drag]]\nkd = -1.0"),
        "drag[1].kd",
    );
    ok(&two("", "[[drag]]\nkd = 0.0"));
}

#[test]
fn fields_are_checked() {
    let f = |body: &str| two("", &format!("[[field]]\n{body}"));
    let e = bad(&f("velocity = [1.0, 0.0]\nkd = 0.1"), "field[0].kind");
    assert!(e.message.contains("wind"), "{e}");
    bad(&f("kind = \"tornado\"\ncentre = [0.0, 0.0]"), "field[0].kind");
    bad(&f("kind = 3"), "field[0].kind");
    // wind
    bad(
        &f("kind = \"wind\"\nvelocity = [1.0, 0.0]\nkd = -0.1"),
        "field[0].kd",
    );
    bad(&f("kind = \"wind\"\nvelocity = [1.0, 0.0]"), "field[0].kd");
    bad(
        &f("kind = \"wind\"\nvelocity = [1.0, 0.0]\nkd = 0.1\ngust = -0.5"),
        "field[0].gust",
    );
    bad(
        &f("kind = \"wind\"\nvelocity = [1.0, 0.0]\nkd = 0.1\nfrequency = -1.0"),
        "field[0].frequency",
    );
    // vortex
    let v2 = "kind = \"vortex\"\ncentre = [0.0, 0.0]\nstrength = 1.0\nkd = 0.1";
    bad(&f(&format!("{v2}\ncore = 0.0")), "field[0].core");
    bad(&f(&format!("{v2}\ncore = -0.1")), "field[0].core");
    let e = bad(
        &f(&format!("{v2}\ncore = 0.1\naxis = [0.0, 1.0]")),
        "field[0].axis",
    );
    assert!(e.message.contains("3"), "{e}");
    bad(
        &f("kind = \"vortex\"\ncentre = [0.0, 0.0]\nstrength = 1.0\ncore = 0.1\nkd = -1.0"),
        "field[0].kd",
    );
    let v3 = "[[field]]\nkind = \"vortex\"\ncentre = [0.0, 0.0, 0.0]\nstrength = 1.0\ncore = 0.1\nkd = 0.1";
    let e = bad(
        &three("", &format!("{v3}\naxis = [0.0, 0.0, 0.0]")),
        "field[0].axis",
    );
    assert!(e.message.contains("non-zero"), "{e}");
    bad(&three("", &format!("{v3}\naxis = [0.0, 1.0]")), "field[0].axis");
    ok(&three("", &format!("{v3}\naxis = [0.0, 0.0, 5.0]")));
    ok(&three("", v3));
    // attractor
    let a = "kind = \"attractor\"\ncentre = [0.0, 0.0]\nstrength = 1.0";
    bad(&f(&format!("{a}\neps = 0.0")), "field[0].eps");
    bad(&f(&format!("{a}\neps = -1.0")), "field[0].eps");
    bad(&f(a), "field[0].eps");
    ok(&f(&format!("{a}\neps = 0.1")));
    // a repeller is an attractor of negative strength
    ok(&f(
        "kind = \"attractor\"\ncentre = [0.0, 0.0]\nstrength = -1.0\neps = 0.1",
    ));
}

#[test]
fn vortex_axis_is_normalised() {
    // a vortex about z with the axis given as (0, 0, 5): the same force as with (0, 0, 1)
    let v = |axis: &str| {
        three(
            "",
            &format!("[[field]]\nkind = \"vortex\"\ncentre = [1.0, 0.0, 0.0]\nstrength = 2.0\ncore = 0.1\nkd = 0.5\naxis = {axis}"),
        )
    };
    let (f1, f5) = (
        force(&ok(&v("[0.0, 0.0, 1.0]"))),
        force(&ok(&v("[0.0, 0.0, 5.0]"))),
    );
    assert!(f1.iter().any(|c| *c != 0.0));
    for (a, b) in f1.iter().zip(&f5) {
        assert!((a - b).abs() <= 1e-12 * a.abs().max(1.0), "{f1:?} vs {f5:?}");
    }
}

#[test]
fn divergence_energy_factor_is_above_one() {
    bad(
        &two("", "[divergence]\nenergy_factor = 1.0"),
        "divergence.energy_factor",
    );
    bad(
        &two("", "[divergence]\nenergy_factor = 0.5"),
        "divergence.energy_factor",
    );
    assert_eq!(
        ok(&two("", "[divergence]\nenergy_factor = 10.0")).divergence_energy_factor,
        Some(10.0)
    );
    assert_eq!(ok(&two("", "")).divergence_energy_factor, None);
}

#[test]
fn constraints_are_checked_and_built() {
    let c = |body: &str| two("", &format!("[[constraint]]\n{body}"));
    let s = ok(&c("kind = \"distance\"\na = 0\nb = 1\nlength = 1.0"));
    assert_eq!(s.system.constraints.items.len(), 1);
    assert_eq!(s.system.constraints.n_rows(), 1);
    let s = ok(&c("kind = \"distance\"\na = 1\nanchor = [0.0, 0.0]"));
    assert_eq!(s.system.constraints.items[0].kind(), "distance");
    bad(
        &c("kind = \"distance\"\na = 0\nb = 1\nlength = 0.0"),
        "constraint[0].length",
    );
    bad(
        &c("kind = \"distance\"\na = 0\nb = 1\nlength = -1.0"),
        "constraint[0].length",
    );
    bad(&c("kind = \"hinge\"\na = 0\nb = 1"), "constraint[0].kind");
    bad(&c("a = 0\nb = 1"), "constraint[0].kind");
    bad(&c("kind = \"distance\"\na = 2\nb = 1"), "constraint[0].a");
    bad(&c("kind = \"distance\"\na = 0\nb = 0"), "constraint[0].b");
    bad(
        &c("kind = \"distance\"\na = 0\nb = 1\nanchor = [0.0, 0.0]"),
        "constraint[0]",
    );
    bad(&c("kind = \"distance\"\na = 0"), "constraint[0]");
    bad(
        &c("kind = \"distance\"\na = 0\nanchor = [0.0, 0.0, 0.0]"),
        "constraint[0].anchor",
    );
    // the default length is the initial distance, which must then be positive
    bad(
        &c("kind = \"distance\"\na = 0\nanchor = [0.0, 0.0]"),
        "constraint[0].length",
    );
}

#[test]
fn planes_are_checked_and_built() {
    let p = |body: &str| two("", &format!("[[plane]]\n{body}"));
    let s = ok(&p("normal = [0.0, 1.0]\noffset = -1.0\nrestitution = 0.5"));
    assert_eq!(s.system.contacts.obstacles.len(), 1);
    assert_eq!(s.system.contacts.obstacles[0].restitution, 0.5);
    ok(&p("normal = [0.0, 1.0]"));
    bad(&p("normal = [0.0, 0.0]"), "plane[0].normal");
    bad(&p("normal = [0.0, 1.0, 0.0]"), "plane[0].normal");
    bad(&p("offset = 0.0"), "plane[0].normal");
    bad(
        &p("normal = [0.0, 1.0]\nrestitution = 1.5"),
        "plane[0].restitution",
    );
    bad(
        &p("normal = [0.0, 1.0]\nrestitution = -0.1"),
        "plane[0].restitution",
    );
    bad(&p("normal = [0.0, 1.0]\noffset = nan"), "plane[0].offset");
    // 0 and 1 are both allowed
    ok(&p("normal = [0.0, 1.0]\nrestitution = 0.0"));
    ok(&p("normal = [0.0, 1.0]\nrestitution = 1.0"));
    bad(&p("normal = [0.0, 1.0]\nfriction = -0.1"), "plane[0].friction");
}

#[test]
fn toml_syntax_errors_name_the_line() {
    let text = "dim = 2\n\n[[particle]]\nx = [0.0, 0.0\nmass = 1.0\n";
    let e = scene::load_str(text, FILE, &[]).unwrap_err();
    assert_eq!(e.file, FILE);
    assert!(e.key.starts_with("line "), "{e}");
    let line: usize = e.key["line ".len()..].parse().unwrap();
    assert!((4..=5).contains(&line), "{e}");
    assert!(e.message.contains("TOML"), "{e}");

    let e = bad("dim = 2\ndim = 3\n", "line 2");
    assert!(
        e.message.contains("dim") || e.message.contains("duplicate"),
        "{e}"
    );
    bad("dim = 2\n[[particle]]\nx = [0.0, 0.0]\nmass = = 1.0\n", "line 4");
    bad("dim = 2\nthis is not toml\n", "line 2");
}

#[test]
fn load_reads_a_file_and_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scene.toml");
    std::fs::write(&path, two("", "[[spring]]\na = 0\nb = 1\nks = -1.0")).unwrap();
    let e = scene::load(&path, &[]).unwrap_err();
    assert_eq!(e.file, path.display().to_string());
    assert_eq!(e.key, "spring[0].ks");
    assert!(e
        .to_string()
        .starts_with(&format!("{}: spring[0].ks: ", path.display())));

    std::fs::write(&path, two("", "[[spring]]\na = 0\nb = 1\nks = 1.0")).unwrap();
    let s = scene::load(&path, &["spring.0.ks=3".to_string()]).unwrap();
    assert_eq!(s.path, path);
    assert_eq!(s.counts.terms, vec![("spring".to_string(), 1)]);

    let missing = dir.path().join("nope.toml");
    let e = scene::load(&missing, &[]).unwrap_err();
    assert_eq!(e.file, missing.display().to_string());
    assert_eq!(e.key, "file");
}

// ---- overrides ----

fn doc(text: &str) -> toml::Value {
    scene::parse(text, FILE).unwrap()
}

const TWO_SPRINGS: &str = "dim = 2\n\n[[particle]]\nx = [0.0, 0.0]\nmass = 1.0\nfixed = true\n\n\
[[particle]]\nx = [1.0, 0.0]\nmass = 1.0\n\n[[particle]]\nx = [0.0, 2.0]\nmass = 1.0\n\n\
[[spring]]\na = 0\nb = 1\nks = 1.0\nrest = 0.0\n\n[[spring]]\na = 0\nb = 2\nks = 1.0\nrest = 0.0\n";

#[test]
fn override_single_index() {
    let mut d = doc(TWO_SPRINGS);
    apply_override(&mut d, "spring.1.ks=1e6").unwrap();
    assert_eq!(d["spring"][1]["ks"].as_float(), Some(1e6));
    assert_eq!(d["spring"][0]["ks"].as_float(), Some(1.0));
    // through the loader: E = ks/2 |d|^2 for zero-rest springs: 1/2 * 1 + 1/2 * k2 * 4
    assert_eq!(spring_energy(&ok(TWO_SPRINGS)), 0.5 + 2.0);
    assert_eq!(
        spring_energy(&ok_with(TWO_SPRINGS, &["spring.1.ks=10"])),
        0.5 + 20.0
    );
    // `spring[1].ks` is the same path
    assert_eq!(
        spring_energy(&ok_with(TWO_SPRINGS, &["spring[1].ks=10"])),
        0.5 + 20.0
    );
    // later overrides win
    assert_eq!(
        spring_energy(&ok_with(TWO_SPRINGS, &["spring.1.ks=10", "spring.1.ks=3"])),
        0.5 + 6.0
    );
}

#[test]
fn override_wildcard() {
    let mut d = doc(TWO_SPRINGS);
    apply_override(&mut d, "spring.*.ks=1e6").unwrap();
    for s in d["spring"].as_array().unwrap() {
        assert_eq!(s["ks"].as_float(), Some(1e6));
    }
    assert_eq!(
        spring_energy(&ok_with(TWO_SPRINGS, &["spring.*.ks=4"])),
        4.0 * 0.5 + 4.0 * 2.0
    );
    // a new optional key on every element
    let s = ok_with(TWO_SPRINGS, &["spring.*.kd=0.5"]);
    assert!(s.system.forces[0].velocity_dependent());
    // every particle
    let s = ok_with(TWO_SPRINGS, &["particle.*.mass=2.5"]);
    assert!(s.system.mass.m.iter().all(|&m| m == 2.5));
}

#[test]
fn override_vector_and_scalars() {
    let text = three("", "");
    let mut d = doc(&text);
    apply_override(&mut d, "gravity=[0,0,-1]").unwrap();
    let g: Vec<f64> = d["gravity"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_integer().unwrap() as f64)
        .collect();
    assert_eq!(g, vec![0.0, 0.0, -1.0]);
    // integers are accepted where floats are expected
    let s = ok_with(&text, &["gravity=[0,0,-1]"]);
    assert_eq!(term_names(&s), vec!["gravity"]);
    assert_eq!(force(&s), vec![0.0, 0.0, 0.0, 0.0, 0.0, -0.5]);
    // one component of a vector
    let s = ok_with(&text, &["particle.1.x.2=-3"]);
    assert_eq!(s.state.x, vec![0.0, 0.0, 0.0, 0.0, 0.0, -3.0]);
}

#[test]
fn override_integrator_table() {
    let text = two("", "[integrator]\nname = \"rk4\"\ndt = 0.1");
    let s = ok_with(
        &text,
        &[
            "integrator.dt=0.001",
            "integrator.name=implicit-euler",
            "integrator.t_end=5",
        ],
    );
    assert_eq!(s.integrator.dt, Some(0.001));
    assert_eq!(s.integrator.name.as_deref(), Some("implicit-euler"));
    assert_eq!(s.integrator.t_end, Some(5.0));
    // a value that is not TOML is a string; a quoted one is one too
    let s = ok_with(&text, &["integrator.name=\"bdf2\""]);
    assert_eq!(s.integrator.name.as_deref(), Some("bdf2"));
    // overridden values are checked like the file's
    bad_with(&text, &["integrator.dt=-1"], "integrator.dt");
    bad_with(&text, &["integrator.name=euler"], "integrator.name");
}

#[test]
fn override_of_a_nonexistent_path_is_an_error_naming_the_key() {
    let mut d = doc(TWO_SPRINGS);
    for (set, key) in [
        ("spring.5.ks=1", "spring.5.ks"),
        ("sprng.0.ks=1", "sprng.0.ks"),
        ("spring.x.ks=1", "spring.x.ks"),
        ("particle.0.mass.x=1", "particle.0.mass.x"),
        ("integrator.dt=0.1", "integrator.dt"),
        ("drag.*.kd=1", "drag.*.kd"),
        ("*.ks=1", "*.ks"),
    ] {
        let e = apply_override(&mut d, set).expect_err(set);
        assert!(e.starts_with(&format!("{key}: ")), "{e}");
        let e = bad_with(TWO_SPRINGS, &[set], key);
        assert!(e.message.contains("--set"), "{e}");
    }
    assert!(apply_override(&mut d, "spring.0.ks").is_err());
    bad_with(TWO_SPRINGS, &["spring.0.ks"], "spring.0.ks");
    // the document is unchanged by failed overrides
    assert_eq!(d, doc(TWO_SPRINGS));
}

#[test]
fn overridden_values_are_validated() {
    bad_with(TWO_SPRINGS, &["spring.0.ks=-1"], "spring[0].ks");
    bad_with(TWO_SPRINGS, &["spring.*.ks=stiff"], "spring[0].ks");
    bad_with(TWO_SPRINGS, &["spring.1.b=9"], "spring[1].b");
    bad_with(TWO_SPRINGS, &["spring.0.kss=1"], "spring[0].kss");
    bad_with(TWO_SPRINGS, &["gravity=[0,-9.81,0]"], "gravity");
    bad_with(TWO_SPRINGS, &["grvity=[0,-9.81]"], "grvity");
    bad_with(TWO_SPRINGS, &["dim=3"], "particle[0].x");
}

// ---- defaults and what is built ----

#[test]
fn rest_defaults_to_initial_length() {
    // |(3, 4)| = 5
    let between = two("", "[[spring]]\na = 0\nb = 1\nks = 10.0").replace("x = [1.0, 0.0]", "x = [3.0, 4.0]");
    let s = ok(&between);
    assert_eq!(spring_energy(&s), 0.0);
    assert!(force(&s).iter().all(|c| c.abs() < 1e-12));
    // stretched to 6: E = ks/2 (6 - 5)^2
    let mut x = s.state.x.clone();
    x[2] = 6.0 * 0.6;
    x[3] = 6.0 * 0.8;
    let e = s.system.forces[0].potential(&x).unwrap();
    assert!((e - 5.0).abs() < 1e-12, "{e}");
    // an explicit rest length is kept: E = 10/2 (5 - 1)^2
    assert_eq!(
        spring_energy(&ok(&between.replace("ks = 10.0", "ks = 10.0\nrest = 1.0"))),
        80.0
    );

    let anchored = two("", "[[spring]]\na = 1\nanchor = [4.0, 3.0]\nks = 10.0")
        .replace("x = [1.0, 0.0]", "x = [1.0, -1.0]");
    let s = ok(&anchored);
    assert_eq!(spring_energy(&s), 0.0);
    let mut x = s.state.x.clone();
    x[2] = 4.0;
    x[3] = 3.0 - 7.0;
    assert!((s.system.forces[0].potential(&x).unwrap() - 10.0 / 2.0 * 4.0).abs() < 1e-12);
}

#[test]
fn only_named_forces_are_built() {
    // nothing but particles: no terms at all
    let s = ok(&two("", ""));
    assert!(s.system.forces.is_empty());
    assert_eq!(s.counts.terms, vec![]);
    // zero gravity and an empty spring list are not terms
    let s = ok(&two(
        "gravity = [0.0, 0.0]\nspring = []\ndrag = []\nfield = []",
        "",
    ));
    assert!(s.system.forces.is_empty(), "{:?}", s.counts);
    // gravity alone
    let s = ok(&three("gravity = [0.0, 0.0, -9.81]", ""));
    assert_eq!(s.counts.terms, vec![("gravity".to_string(), 1)]);
    // springs alone
    let s = ok(TWO_SPRINGS);
    assert_eq!(s.counts.terms, vec![("spring".to_string(), 2)]);
    // drag alone
    let s = ok(&two("", "[[drag]]\nkd = 0.1"));
    assert_eq!(s.counts.terms, vec![("drag".to_string(), 2)]);

    // everything, in the order gravity, spring, drag (one per table), fields (one per table)
    let all = three(
        "gravity = [0.0, 0.0, -9.81]",
        "[[spring]]\na = 0\nb = 1\nks = 100.0\n\n[[spring]]\na = 1\nanchor = [1.0, 0.0, 0.0]\nks = 5.0\nkd = 0.1\n\n\
         [[field]]\nkind = \"wind\"\nvelocity = [1.0, 0.0, 0.0]\nkd = 0.1\ngust = 0.5\nfrequency = 2.0\n\n\
         [[drag]]\nkd = 0.1\n\n[[drag]]\nkd = 0.2\n\n\
         [[field]]\nkind = \"vortex\"\ncentre = [0.0, 0.0, 0.0]\nstrength = 1.0\ncore = 0.1\nkd = 0.5\n\n\
         [[field]]\nkind = \"attractor\"\ncentre = [0.0, 0.0, 1.0]\nstrength = 2.0\neps = 0.05",
    );
    let s = ok(&all);
    assert_eq!(
        term_names(&s),
        vec!["gravity", "spring", "drag", "drag", "wind", "vortex", "attractor"]
    );
    let lens: Vec<usize> = s.counts.terms.iter().map(|(_, n)| *n).collect();
    assert_eq!(lens, vec![1, 2, 1, 1, 1, 1, 1]);
    assert_eq!(s.counts.particles, 2);
    assert_eq!(s.counts.fixed, 1);
    assert_eq!(s.counts.dofs, 3);
    assert_eq!(s.system.forces.len(), s.counts.terms.len());
}

#[test]
fn particles_state_mass_and_fixed() {
    let text = two("", "")
        .replace("mass = 1.0", "mass = 1.0\nv = [5.0, 6.0]\nfixed = true")
        .replace("mass = 2.0", "mass = 2.0\nv = [0.5, -0.25]");
    let s = ok(&text);
    assert_eq!(s.state.t, 0.0);
    assert_eq!(s.state.x, vec![0.0, 0.0, 1.0, 0.0]);
    // a fixed particle is at rest whatever its `v`
    assert_eq!(s.state.v, vec![0.0, 0.0, 0.5, -0.25]);
    assert_eq!(s.system.mass.m, vec![1.0, 1.0, 2.0, 2.0]);
    assert_eq!(s.system.mass.inv_m, vec![0.0, 0.0, 0.5, 0.5]);
    assert!(s.system.layout.is_fixed(0) && !s.system.layout.is_fixed(1));
    assert_eq!(
        s.counts,
        scene::SceneCounts {
            particles: 2,
            fixed: 1,
            dofs: 2,
            terms: vec![]
        }
    );
    // v defaults to zero
    assert_eq!(ok(&two("", "")).state.v, vec![0.0; 4]);
}

// ---- built-in scenes ----

#[test]
fn builtin_oscillator_loads() {
    let text = builtin("oscillator").expect("oscillator");
    let s = ok(text);
    assert_eq!(s.dim, 2);
    assert_eq!(
        s.counts,
        scene::SceneCounts {
            particles: 1,
            fixed: 0,
            dofs: 2,
            terms: vec![("spring".into(), 1)]
        }
    );
    assert_eq!(s.state.x, vec![1.0, 0.0]);
    assert_eq!(s.state.v, vec![0.0, 0.0]);
    assert_eq!(s.system.mass.m, vec![1.0, 1.0]);
    assert_eq!(s.integrator.name.as_deref(), Some("symplectic-euler"));
    assert_eq!(s.integrator.dt, Some(0.1));
    assert_eq!(s.integrator.t_end, Some(10.0));
    // f = -ks x with ks = 1 and rest 0; E = 1/2
    assert_eq!(force(&s), vec![-1.0, 0.0]);
    assert_eq!(spring_energy(&s), 0.5);
}

#[test]
fn builtin_chain_loads() {
    let s = ok(builtin("chain").expect("chain"));
    assert_eq!(s.dim, 3);
    assert_eq!(s.counts.particles, 11);
    assert_eq!(s.counts.fixed, 1);
    assert_eq!(s.counts.dofs, 30);
    assert_eq!(
        s.counts.terms,
        vec![("gravity".into(), 10), ("spring".into(), 10)]
    );
    assert!(s.system.layout.is_fixed(0));
    assert!(s.system.mass.m.iter().all(|&m| m == 0.001));
    assert_eq!(s.integrator.name.as_deref(), Some("implicit-euler"));
    assert_eq!(s.integrator.dt, Some(1.0 / 60.0));
    assert_eq!(s.integrator.t_end, Some(2.0));
    // hanging below the fixed particle, springs at their initial length, gravity along -z
    for p in 1..11 {
        assert!(s.state.x[3 * p + 2] < s.state.x[3 * (p - 1) + 2]);
    }
    assert_eq!(spring_energy(&s), 0.0);
    let f = force(&s);
    for p in 1..11 {
        assert!((f[3 * p + 2] + 0.001 * 9.81).abs() < 1e-9, "{f:?}");
    }
}

#[test]
fn builtin_scenes_are_the_shipped_files() {
    let names: Vec<&str> = builtin_names().collect();
    assert!(names.contains(&"oscillator") && names.contains(&"chain"));
    for name in names {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("experiments/scenes")
            .join(format!("{name}.toml"));
        let file = std::fs::read_to_string(&path).unwrap();
        assert_eq!(builtin(name).unwrap(), file, "{name}");
        scene::load(&path, &[]).unwrap();
    }
    assert!(builtin("no-such-scene").is_none());
}

#[test]
fn the_documented_example_loads() {
    let doc = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/scene.md"))
        .unwrap();
    let start = doc.find("## Example").expect("an example section");
    let body = &doc[start..];
    let open = body.find("```toml\n").unwrap() + "```toml\n".len();
    let close = open + body[open..].find("```").unwrap();
    let s = ok(&body[open..close]);
    assert_eq!(term_names(&s), vec!["gravity", "spring", "drag", "wind"]);
    assert_eq!(spring_energy(&s), 0.0);
}
