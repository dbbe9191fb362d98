//! 2D joints: `hinge` (the planar hinge: the ball rows) and `fixed` (ball + the relative-angle
//! row of src/rigid/joint/angle2.rs): the rows against finite differences, a welded pair that keeps
//! its relative pose while it swings on a hinge, and bad keys named.

mod common;

use rand::Rng;
use stiffbench::integrate::{IntegratorKind, Options};
use stiffbench::step::Stepper;

const PAIR: &str = r#"
dim = 2
gravity = [0.0, -9.81]
[[body]]
shape = "rectangle"
size = [0.4, 0.1]
mass = 1.0
x = [0.2, 0.0]
[[body]]
shape = "rectangle"
size = [0.1, 0.3]
mass = 0.5
x = [0.45, 0.1]
angle = 0.0
[[joint]]
kind = "hinge"
a = { body = 0, at = [-0.2, 0.0] }
anchor = [0.0, 0.0]
[[joint]]
kind = "fixed"
a = { body = 0, at = [0.2, 0.0] }
b = { body = 1, at = [-0.05, -0.1] }
"#;

#[test]
fn the_2d_rows_match_their_differences() {
    let sc = common::load_scene(PAIR);
    let cs = &sc.system.constraints;
    let layout = &sc.system.layout;
    assert_eq!(cs.n_rows(), 2 + 2 + 1, "hinge 2 rows, fixed 2 + 1");
    let mut r = common::fd::rng(81);
    let mut vals = cs.values();
    let (mut plus, mut minus) = (cs.values(), cs.values());
    for _ in 0..20 {
        let mut x = sc.state.x.clone();
        for xi in x.iter_mut() {
            *xi += r.random_range(-0.5..0.5);
        }
        let v: Vec<f64> = (0..layout.nv()).map(|_| r.random_range(-1.0..1.0)).collect();
        cs.eval(&x, Some(&v), &mut vals);
        let eps = 1e-6;
        let (mut xp, mut xm) = (x.clone(), x.clone());
        layout.advance(&mut xp, &v, eps);
        layout.advance(&mut xm, &v, -eps);
        cs.eval(&xp, None, &mut plus);
        cs.eval(&xm, None, &mut minus);
        for i in 0..cs.n_rows() {
            let fd = (plus.c[i] - minus.c[i]) / (2.0 * eps);
            assert!(
                (fd - vals.cdot[i]).abs() < 1e-7,
                "row {i}: Cdot {} fd {fd}",
                vals.cdot[i]
            );
            // Jdot v against the second difference of C along x (+) t v
            let second = (plus.c[i] - 2.0 * vals.c[i] + minus.c[i]) / (eps * eps);
            assert!(
                (second - vals.jdot_v[i]).abs() < 1e-3 * (1.0 + second.abs()),
                "row {i}: Jdot v"
            );
        }
        // the angle row: C = theta_a - theta_b - rest, J = [0 0 1 | 0 0 -1]
        let (ta, tb) = (x[layout.positions(0).start + 2], x[layout.positions(1).start + 2]);
        assert!(
            (vals.c[4] - (ta - tb)).abs() < 1e-12,
            "angle row {} vs {}",
            vals.c[4],
            ta - tb
        );
    }
}

#[test]
fn a_2d_fixed_joint_holds_the_relative_pose_while_it_swings() {
    let sc = common::load_scene(PAIR);
    let layout = &sc.system.layout;
    let (a, b) = (layout.positions(0).start, layout.positions(1).start);
    let rel = |x: &[f64]| {
        let th = x[a + 2];
        let (dx, dy) = (x[b] - x[a], x[b + 1] - x[a + 1]);
        // b's centre in a's frame, and the relative angle
        [
            th.cos() * dx + th.sin() * dy,
            -th.sin() * dx + th.cos() * dy,
            x[b + 2] - th,
        ]
    };
    let r0 = rel(&sc.state.x);
    for name in ["symplectic-euler", "implicit-euler"] {
        let kind = IntegratorKind::from_name(name).unwrap();
        let mut st = Stepper::new(kind, &sc.system, &Options::default()).unwrap();
        let mut s = sc.state.clone();
        let (mut worst, mut swing) = (0.0f64, 0.0f64);
        for _ in 0..2000 {
            st.step(&sc.system, &mut s, 1e-3).unwrap();
            let r1 = rel(&s.x);
            worst = worst.max((0..3).map(|k| (r1[k] - r0[k]).abs()).fold(0.0, f64::max));
            swing = swing.max(s.x[a + 2].abs());
        }
        println!("{name}: relative pose within {worst:.2e}, swing {swing:.3} rad");
        assert!(worst < 1e-8, "{name}: relative pose moved {worst:e}");
        assert!(swing > 0.5, "{name}: swung only {swing} rad");
    }
}

#[test]
fn bad_2d_joint_keys_name_the_key() {
    for (from, to, key) in [
        (
            "kind = \"hinge\"\n",
            "kind = \"hinge\"\naxis = [0.0, 0.0, 1.0]\n",
            "joint[0].axis",
        ),
        (
            "kind = \"hinge\"\n",
            "kind = \"hinge\"\nmin = -0.2\n",
            "joint[0].min",
        ),
        (
            "kind = \"fixed\"\n",
            "kind = \"fixed\"\naxis = [0.0, 0.0, 1.0]\n",
            "joint[1].axis",
        ),
    ] {
        let text = PAIR.replacen(from, to, 1);
        let e = stiffbench::scene::load_str(&text, "t.toml", &[]).err();
        let s = e
            .map(|e| e.to_string())
            .unwrap_or_else(|| panic!("accepted: {to}"));
        assert!(s.contains(key), "{to}: {s}");
    }
}

/// `eval_c` (SHAKE's Newton steps read `C` alone) gives `eval`'s values for every 2D row,
/// the relative-angle row included.
#[test]
fn the_values_alone_equal_the_full_evaluation() {
    let sc = common::load_scene(PAIR);
    let cs = &sc.system.constraints;
    let mut r = common::fd::rng(82);
    let mut vals = cs.values();
    let mut c = vec![0.0; cs.n_rows()];
    for _ in 0..20 {
        let mut x = sc.state.x.clone();
        for xi in x.iter_mut() {
            *xi += r.random_range(-0.5..0.5);
        }
        cs.eval(&x, None, &mut vals);
        cs.eval_c(&x, &mut c);
        assert!(vals.c.iter().any(|v| v.abs() > 1e-3), "the rows are broken");
        for (i, (a, b)) in c.iter().zip(&vals.c).enumerate() {
            assert!((a - b).abs() <= 1e-15, "row {i}: {a} vs {b}");
        }
    }
}
