//! Pair forces (`src/pair/`): the laws against finite differences and closed forms, the pair force
//! term's force and Jacobians against finite differences (random, near the cutoff, small r, periodic
//! images), the cell-grid Verlet list against all pairs (random, periodic, near box edges, after
//! moves within the skin) with its rebuild rule, and the minimum image.
#![allow(clippy::needless_range_loop)]

mod common;

use common::fd::{assert_close, assert_psd, fd_dfdx, fd_gradient, force, jacobians, rng, vec_as_mat};
use rand::Rng;
use stiffbench::model::{Force, Stiffness};
use stiffbench::pair::{LennardJones, NeighborList, PairForce, PairLaw, PeriodicBox, Repulsion};

/// `U(r)` of a law at `r` (through `energy_force`).
fn energy<L: PairLaw>(law: &L, r: f64) -> f64 {
    law.energy_force(r * r).0
}

/// `-U'(r)` by central differences.
fn fd_force<L: PairLaw>(law: &L, r: f64, h: f64) -> f64 {
    -(energy(law, r + h) - energy(law, r - h)) / (2.0 * h)
}

/// `U''(r)` by central differences of `U'(r) = -g r`.
fn fd_curvature<L: PairLaw>(law: &L, r: f64, h: f64) -> f64 {
    let du = |r: f64| -law.energy_force(r * r).1 * r;
    (du(r + h) - du(r - h)) / (2.0 * h)
}

/// Checks `g = -U'/r` and `U''` of `law` at `r` against central differences (relative `tol`).
fn check_law<L: PairLaw>(label: &str, law: &L, r: f64, tol: f64) {
    let h = 1e-6 * r;
    let (_, g) = law.energy_force(r * r);
    let (g2, upp) = law.curvature(r * r);
    assert_eq!(g, g2, "{label}: the two calls disagree on g at r = {r}");
    let f_fd = fd_force(law, r, h);
    let upp_fd = fd_curvature(law, r, h);
    let scale = |a: f64, b: f64| a.abs().max(b.abs()).max(1e-12);
    assert!(
        (g * r - f_fd).abs() <= tol * scale(g * r, f_fd),
        "{label}: force {} vs fd {f_fd} at r = {r}",
        g * r
    );
    assert_ne!(g * r, f_fd, "{label}: force equals its fd bit for bit at r = {r}");
    assert!(
        (upp - upp_fd).abs() <= tol * scale(upp, upp_fd),
        "{label}: U'' {upp} vs fd {upp_fd} at r = {r}"
    );
}

#[test]
fn lennard_jones_law_matches_finite_differences_and_closed_forms() {
    let mut r = rng(14);
    for shift in [false, true] {
        for (eps, sigma, rc) in [(1.0, 1.0, 2.5), (0.3, 0.7, 1.9), (2.0, 1.3, 4.0)] {
            let law = LennardJones::new(eps, sigma, rc, shift);
            let label = format!("lj eps {eps} sigma {sigma} rc {rc} shift {shift}");
            // random distances, near the cutoff, small r (0.6 sigma: U ~ 1e3 eps)
            for _ in 0..40 {
                check_law(&label, &law, r.random_range(0.8 * sigma..rc), 1e-7);
            }
            check_law(&label, &law, rc * (1.0 - 1e-6), 1e-7);
            check_law(&label, &law, 0.6 * sigma, 1e-7);
            check_law(&label, &law, 0.3 * sigma, 1e-6);
            // the minimum at 2^(1/6) sigma: U = -eps (less the shift), no force
            let rmin = 2f64.powf(1.0 / 6.0) * sigma;
            let sc6 = (sigma / rc).powi(6);
            let u_shift = if shift { 4.0 * eps * (sc6 * sc6 - sc6) } else { 0.0 };
            let (u, g) = law.energy_force(rmin * rmin);
            assert!(
                (u - (-eps - u_shift)).abs() < 1e-13 * eps,
                "{label}: U(rmin) = {u}"
            );
            assert!(g.abs() < 1e-12 * eps, "{label}: g(rmin) = {g}");
            // U(sigma) = 0 less the shift
            assert!((law.energy_force(sigma * sigma).0 + u_shift).abs() < 1e-13 * eps);
            // at the cutoff: zero when shifted, 4 eps (sc6^2 - sc6) when not
            let u_rc = law.energy_force(rc * rc * (1.0 - 1e-15)).0;
            let want = if shift { 0.0 } else { 4.0 * eps * (sc6 * sc6 - sc6) };
            assert!(
                (u_rc - want).abs() < 1e-12 * eps,
                "{label}: U(rc-) = {u_rc}, want {want}"
            );
        }
    }
    // LAMMPS's lj/cut 2.5 (bench/in.lj): U(2.5) = -0.0163169...
    let u = LennardJones::new(1.0, 1.0, 2.5, false).energy_force(6.25).0;
    assert!((u - (-0.016316891136)).abs() < 1e-11, "U(2.5) = {u}");
}

#[test]
fn repulsion_law_matches_finite_differences() {
    let law = Repulsion::new(1e4, 0.2);
    let mut r = rng(15);
    for _ in 0..40 {
        check_law("repulsion", &law, r.random_range(0.01..0.2), 1e-6);
    }
    check_law("repulsion near contact", &law, 0.2 * (1.0 - 1e-4), 1e-5);
    // U = ks/2 (rc - r)^2, zero force at contact, finite at r = 0
    assert!((energy(&law, 0.1) - 0.5 * 1e4 * 0.01).abs() < 1e-12);
    assert!(law.energy_force(0.2 * 0.2 * (1.0 - 1e-15)).1.abs() < 1e-6);
    let (u0, g0) = law.energy_force(0.0);
    assert!(u0.is_finite() && g0 == 0.0);
}

/// A pair force of `law` over particles `x` (3D) in `pbox`.
fn term<L: PairLaw>(law: L, x: &[f64], skin: f64, pbox: Option<PeriodicBox>) -> PairForce<L> {
    let list = NeighborList::new(3, law.cutoff(), skin, pbox).unwrap();
    PairForce::new("pair", law, 3, x.len() / 3, list, x, false)
}

/// All pairs `i < j` closer than `rc`, by minimum image on the periodic axes of `pbox`.
fn brute_pairs(x: &[f64], dim: usize, rc: f64, pbox: Option<PeriodicBox>) -> Vec<(usize, usize)> {
    let n = x.len() / dim;
    let mut out = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let mut r2 = 0.0;
            for a in 0..dim {
                let mut d = x[i * dim + a] - x[j * dim + a];
                if let Some(b) = pbox.filter(|b| b.periodic[a]) {
                    d -= b.size[a] * (d / b.size[a]).round();
                }
                r2 += d * d;
            }
            if r2 < rc * rc {
                out.push((i, j));
            }
        }
    }
    out
}

/// Energy, force and the Jacobians of a pair term against finite differences; projected PSD.
fn check_term<L: PairLaw>(label: &str, t: &PairForce<L>, x: &[f64]) {
    let v = vec![0.0; x.len()];
    let f = force(t, 0.0, x, &v);
    let g = fd_gradient(t, x, 1e-6);
    assert_close(
        &format!("{label}: force vs -grad U"),
        &vec_as_mat(&f),
        &vec_as_mat(&(-g)),
        1e-6,
    );
    let (dfdx, dfdv) = jacobians(t, 0.0, x, &v, Stiffness::Exact);
    let fd = fd_dfdx(t, 0.0, x, &v, 1e-6);
    assert_close(&format!("{label}: dfdx"), &dfdx, &fd, 1e-5);
    assert!(dfdv.iter().all(|e| *e == 0.0), "{label}: dfdv not zero");
    assert!(
        (&dfdx - dfdx.transpose()).norm() <= 1e-12 * dfdx.norm().max(1.0),
        "{label}: not symmetric"
    );
    let (kp, _) = jacobians(t, 0.0, x, &v, Stiffness::Projected);
    assert_psd(&format!("{label}: -dfdx projected"), &(-kp));
}

#[test]
fn lennard_jones_term_force_and_jacobian_match_finite_differences() {
    let mut r = rng(16);
    let pbox = PeriodicBox {
        size: [6.0, 5.5, 7.0],
        periodic: [true, true, false],
    };
    for shift in [false, true] {
        let law = LennardJones::new(1.0, 1.0, 2.5, shift);
        // random: 12 particles in the box, no two closer than 0.85
        let mut x: Vec<f64> = Vec::new();
        while x.len() < 36 {
            let p = [
                r.random_range(0.0..6.0),
                r.random_range(0.0..5.5),
                r.random_range(0.0..7.0),
            ];
            let ok = x.chunks(3).all(|q| {
                let mut r2 = 0.0;
                for a in 0..3 {
                    let mut d = p[a] - q[a];
                    if a < 2 {
                        d -= pbox.size[a] * (d / pbox.size[a]).round();
                    }
                    r2 += d * d;
                }
                r2 > 0.85 * 0.85
            });
            if ok {
                x.extend(p);
            }
        }
        check_term(
            &format!("random, shift {shift}"),
            &term(law, &x, 0.3, Some(pbox)),
            &x,
        );
        // one pair near the cutoff (2.5 - 1e-3), one at small r (0.7), one across the periodic edge
        let x = [
            0.2, 0.3, 0.1, 2.699, 0.3, 0.1, 3.0, 3.0, 3.0, 3.0, 3.7, 3.0, 5.8, 4.0, 5.0, 0.5, 4.0, 5.0,
        ];
        let t = term(law, &x, 0.3, Some(pbox));
        assert_eq!(
            t.close_pairs(&x),
            vec![(0, 1), (2, 3), (4, 5)],
            "near-cutoff pairs"
        );
        check_term(&format!("cutoff, small r, image, shift {shift}"), &t, &x);
    }
}

#[test]
fn repulsion_term_force_and_jacobian_match_finite_differences() {
    let mut r = rng(17);
    let x: Vec<f64> = (0..30).map(|_| r.random_range(0.0..0.6)).collect();
    let t = term(Repulsion::new(500.0, 0.25), &x, 0.05, None);
    assert!(t.close_pairs(&x).len() >= 5, "too few contacts to test");
    check_term("repulsion", &t, &x);
}

/// The list's pairs closer than the cutoff against all pairs, on `x`.
fn same_pairs<L: PairLaw>(label: &str, t: &PairForce<L>, x: &[f64], rc: f64, pbox: Option<PeriodicBox>) {
    let want = brute_pairs(x, 3, rc, pbox);
    let got = t.close_pairs(x);
    assert_eq!(got, want, "{label}: grid pairs differ from all pairs");
}

#[test]
fn cell_grid_finds_the_same_pairs_as_all_pairs() {
    let mut r = rng(18);
    let law = LennardJones::new(1.0, 1.0, 1.0, false);
    // open, periodic on all axes, mixed, and a periodic axis too short for 3 cells (one cell,
    // minimum image by rounding)
    let boxes = [
        None,
        Some(PeriodicBox {
            size: [8.0, 8.0, 8.0],
            periodic: [true; 3],
        }),
        Some(PeriodicBox {
            size: [9.0, 4.5, 6.0],
            periodic: [true, false, true],
        }),
        Some(PeriodicBox {
            size: [2.3, 7.0, 5.0],
            periodic: [true, true, true],
        }),
    ];
    for (k, pbox) in boxes.iter().enumerate() {
        let size = pbox.map_or([6.0, 5.0, 4.0], |b| b.size);
        for trial in 0..4 {
            let n = 150 + 50 * trial;
            // near box edges: a third of the particles within 0.05 of a face, some outside [0, L)
            let x: Vec<f64> = (0..3 * n)
                .map(|c| {
                    let l = size[c % 3];
                    match r.random_range(0..6) {
                        0 => r.random_range(0.0..0.05),
                        1 => l - r.random_range(0.0..0.05),
                        2 => r.random_range(0.0..l) + l * r.random_range(-2..3) as f64,
                        _ => r.random_range(0.0..l),
                    }
                })
                .collect();
            let x: Vec<f64> = x
                .chunks(3)
                .flat_map(|p| {
                    (0..3).map(move |a| {
                        // open axes keep their positions in the box
                        if pbox.is_some_and(|b| b.periodic[a]) {
                            p[a]
                        } else {
                            p[a].rem_euclid(size[a])
                        }
                    })
                })
                .collect();
            let t = term(law, &x, 0.3, *pbox);
            let label = format!("box {k}, trial {trial}");
            same_pairs(&label, &t, &x, 1.0, *pbox);
            assert!(t.close_pairs(&x).len() > n / 4, "{label}: too few pairs to test");
            // moves within half the skin: no rebuild, the same pairs as all pairs at the new x
            let builds = t.build_work().1;
            let moved: Vec<f64> = x.iter().map(|e| e + r.random_range(-0.04..0.04)).collect();
            same_pairs(&format!("{label}, moved"), &t, &moved, 1.0, *pbox);
            assert_eq!(t.build_work().1, builds, "{label}: rebuilt within the skin");
        }
    }
}

#[test]
fn cell_grid_finds_the_same_pairs_in_2d() {
    let mut r = rng(19);
    let law = LennardJones::new(1.0, 1.0, 1.0, false);
    for pbox in [
        None,
        Some(PeriodicBox {
            size: [7.0, 3.0, 0.0],
            periodic: [true, true, false],
        }),
    ] {
        let x: Vec<f64> = (0..400)
            .map(|c| r.random_range(0.0..if c % 2 == 0 { 7.0 } else { 3.0 }))
            .collect();
        let list = NeighborList::new(2, 1.0, 0.2, pbox).unwrap();
        let t = PairForce::new("lj", law, 2, 200, list, &x, false);
        let want = brute_pairs(&x, 2, 1.0, pbox);
        assert!(want.len() > 100);
        assert_eq!(t.close_pairs(&x), want, "2D {pbox:?}");
    }
}

#[test]
fn list_is_rebuilt_exactly_when_a_particle_moved_half_the_skin() {
    let pbox = PeriodicBox {
        size: [10.0; 3],
        periodic: [true; 3],
    };
    let mut r = rng(20);
    let x: Vec<f64> = (0..300).map(|_| r.random_range(0.0..10.0)).collect();
    let law = LennardJones::new(1.0, 1.0, 1.2, false);
    let t = term(law, &x, 0.4, Some(pbox));
    let v = vec![0.0; x.len()];
    let mut f = vec![0.0; x.len()];
    let builds0 = t.build_work().1;
    assert_eq!(builds0, 1, "one build when made");
    // one particle moved by 0.199 (< skin/2 = 0.2): no rebuild
    let mut y = x.clone();
    y[30] += 0.199;
    t.add_force(0.0, &y, &v, &mut f);
    assert_eq!(t.build_work().1, 1);
    same_pairs("0.199", &t, &y, 1.2, Some(pbox));
    // by 0.201: rebuilt once, and not again at the same positions
    y[30] = x[30] + 0.201;
    t.add_force(0.0, &y, &v, &mut f);
    assert_eq!(t.build_work().1, 2);
    t.add_force(0.0, &y, &v, &mut f);
    assert_eq!(t.build_work().1, 2);
    // a diagonal move of |d| = 0.21 with each component below 0.2 rebuilds too
    let mut z = y.clone();
    for a in 0..3 {
        z[60 + a] += 0.21 / 3f64.sqrt();
    }
    t.add_force(0.0, &z, &v, &mut f);
    assert_eq!(t.build_work().1, 3);
    assert_eq!(t.rebuilds(), 2, "rebuilds after the first build");
    same_pairs("diagonal", &t, &z, 1.2, Some(pbox));
    // the Jacobian's pattern is the first declaration's, frozen across the rebuilds
    let mut blocks = 0;
    t.jacobian_pattern(&mut |_| blocks += 1);
    let mut again = 0;
    t.add_force(0.0, &x, &v, &mut f);
    t.jacobian_pattern(&mut |_| again += 1);
    assert_eq!(blocks, again);
}

#[test]
fn minimum_image_across_the_box_and_for_unwrapped_positions() {
    let l = 10.0;
    let pbox = PeriodicBox {
        size: [l; 3],
        periodic: [true; 3],
    };
    let law = LennardJones::new(1.0, 1.0, 2.5, false);
    let (u11, g11) = law.energy_force(1.1 * 1.1);
    // 0.5 and l - 0.6: distance 1.1 through the face x = 0, also when shifted by whole boxes
    for (wrap_a, wrap_b) in [(0.0, 0.0), (3.0, 0.0), (-2.0, 5.0), (1.0, -1.0)] {
        let x = [0.5 + wrap_a * l, 4.0, 4.0, l - 0.6 + wrap_b * l, 4.0, 4.0];
        let t = term(law, &x, 0.3, Some(pbox));
        let u = t.potential(&x).unwrap();
        assert!((u - u11).abs() < 1e-12, "U = {u}, want {u11}");
        let mut f = [0.0; 6];
        t.add_force(0.0, &x, &[0.0; 6], &mut f);
        // d = x_a - x_b (minimum image) = +1.1 along x: repulsive at 1.1 (g > 0) pushes a to +x
        assert!(
            (f[0] - g11 * 1.1).abs() < 1e-10 && (f[3] + g11 * 1.1).abs() < 1e-10,
            "{f:?}"
        );
        assert!(f[1].abs() + f[2].abs() < 1e-14);
    }
    // an open box sees the far image not at all
    let x = [0.5, 4.0, 4.0, l - 0.6, 4.0, 4.0];
    assert_eq!(term(law, &x, 0.3, None).potential(&x).unwrap(), 0.0);
    // a box shorter than twice the cutoff is refused; the skin is cut to fit L/2
    assert!(NeighborList::new(
        3,
        2.5,
        0.3,
        Some(PeriodicBox {
            size: [4.9, 9.0, 9.0],
            periodic: [true; 3]
        })
    )
    .is_err());
    let list = NeighborList::new(
        3,
        2.5,
        0.3,
        Some(PeriodicBox {
            size: [5.2, 9.0, 9.0],
            periodic: [true; 3],
        }),
    );
    assert!((list.unwrap().skin() - 0.1).abs() < 1e-12);
}

#[test]
fn inactive_particles_are_in_no_pair() {
    let mut r = rng(21);
    let x: Vec<f64> = (0..240).map(|_| r.random_range(0.0..4.0)).collect();
    let law = LennardJones::new(1.0, 1.0, 1.0, false);
    let t = term(law, &x, 0.2, None);
    let active: Vec<bool> = (0..80).map(|i| i % 3 != 0).collect();
    t.set_active(Some(&active));
    let want: Vec<(usize, usize)> = brute_pairs(&x, 3, 1.0, None)
        .into_iter()
        .filter(|&(i, j)| active[i] && active[j])
        .collect();
    assert!(want.len() > 20);
    assert_eq!(t.close_pairs(&x), want);
}

#[test]
fn parallel_force_equals_the_serial_force() {
    let pbox = PeriodicBox {
        size: [9.0; 3],
        periodic: [true; 3],
    };
    let mut r = rng(22);
    let x: Vec<f64> = (0..1500).map(|_| r.random_range(0.0..9.0)).collect();
    let law = Repulsion::new(10.0, 1.0);
    let serial = term(law, &x, 0.3, Some(pbox));
    let list = NeighborList::new(3, 1.0, 0.3, Some(pbox)).unwrap();
    let par = PairForce::new("pair", law, 3, 500, list, &x, true);
    let v = vec![0.0; x.len()];
    let (mut f1, mut f2) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    serial.add_force(0.0, &x, &v, &mut f1);
    par.add_force(0.0, &x, &v, &mut f2);
    let scale = f1.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    assert!(scale > 1.0);
    for (a, b) in f1.iter().zip(&f2) {
        assert!((a - b).abs() <= 1e-12 * scale, "{a} vs {b}");
    }
    let (u1, u2) = (serial.potential(&x).unwrap(), par.potential(&x).unwrap());
    assert!((u1 - u2).abs() <= 1e-12 * u1.abs());
}
