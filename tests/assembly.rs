//! The sparse assembly equals the dense Jacobians: `ImplicitMatrix::assemble` (with its pair fast
//! path for two-particle springs, `JacobianSink::add_pair_block`) against `DenseJacobians` (the
//! general `k x k` blocks), for `A = M - cv dfdv - cx dfdx` on the free coordinates and the product
//! `y = dfdx w`, in both stiffness modes, on damped springs that are stretched, compressed, of zero
//! rest length, anchored, and attached to a fixed particle.

mod common;

use stiffbench::linalg::ImplicitMatrix;
use stiffbench::model::soft::Element;
use stiffbench::model::spring::Spring;
use stiffbench::model::triangle::Triangle3;
use stiffbench::model::{Force, SoftCondition, Stiffness};
use stiffbench::system::DenseJacobians;

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

#[test]
fn sparse_assembly_matches_the_dense_jacobians() {
    let dim = 3;
    let np = 7;
    let mut seed = 42u64;
    let x: Vec<f64> = (0..np * dim).map(|_| lcg(&mut seed)).collect();
    let v: Vec<f64> = (0..np * dim).map(|_| lcg(&mut seed)).collect();
    let w: Vec<f64> = (0..np * dim).map(|_| lcg(&mut seed)).collect();
    let dist = |a: usize, b: usize| -> f64 {
        (0..dim)
            .map(|k| (x[a * dim + k] - x[b * dim + k]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let el = |cond: Spring, ks: f64, kd: f64| Element { cond, ks, kd };
    let springs = SoftCondition::new(
        "springs",
        dim,
        vec![
            el(Spring::between(dim, 0, 1, 0.5 * dist(0, 1)), 30.0, 0.7), // stretched, damped
            el(Spring::between(dim, 1, 2, 2.0 * dist(1, 2)), 20.0, 0.0), // compressed
            el(Spring::between(dim, 2, 3, 0.0), 10.0, 0.3),              // zero rest length
            el(Spring::between(dim, 3, 4, dist(3, 4)), 15.0, 0.2),       // at rest
            el(Spring::between(dim, 4, 0, 1.5 * dist(4, 0)), 25.0, 0.4), // compressed, damped
            el(Spring::between(dim, 5, 6, 0.8 * dist(5, 6)), 12.0, 0.1), // to a fixed particle
            el(Spring::anchored(dim, 2, &[0.1, 0.2, 0.3], 0.4), 8.0, 0.5), // anchored: general path
        ],
    );
    // a non-pair term in the same system: the general path beside the pair path
    let area = SoftCondition::new(
        "area",
        dim,
        vec![Element {
            cond: Triangle3::new(0, 1, 3, 0.2),
            ks: 5.0,
            kd: 0.1,
        }],
    );
    let m: Vec<f64> = (0..np).map(|i| 0.1 + 0.05 * i as f64).collect();
    let mut fixed = vec![false; np];
    fixed[6] = true;
    let forces: Vec<Box<dyn Force>> = vec![Box::new(springs), Box::new(area)];
    let sys = common::particles(dim, &m, &fixed, forces);
    let (cv, cx) = (0.03, 0.002);
    for mode in [Stiffness::Projected, Stiffness::Exact] {
        let mut dense = DenseJacobians::new(np * dim);
        sys.add_jacobians(0.0, &x, &v, mode, &mut dense);
        let mut a = ImplicitMatrix::new(&sys, mode).unwrap();
        let mut y = vec![0.0; np * dim];
        a.assemble(&sys, 0.0, &x, &v, mode, cv, cx, Some((&w, &mut y)));
        // A on the free coordinates
        let free = &a.dof_of;
        let nf = free.len();
        let mut e = vec![0.0; nf];
        let mut col = vec![0.0; nf];
        let mut worst: f64 = 0.0;
        for (j, &gj) in free.iter().enumerate() {
            e.iter_mut().for_each(|v| *v = 0.0);
            e[j] = 1.0;
            a.mul(&e, &mut col);
            for (i, &gi) in free.iter().enumerate() {
                let mass = if i == j { sys.mass.m[gi] } else { 0.0 };
                let want = mass - cv * dense.dfdv[gi * dense.n + gj] - cx * dense.dfdx[gi * dense.n + gj];
                worst = worst.max((col[i] - want).abs());
            }
        }
        assert!(worst < 1e-13, "{mode:?}: A differs by {worst:e}");
        // the product over all coordinates
        let mut worst_y: f64 = 0.0;
        for (i, yi) in y.iter().enumerate() {
            let want: f64 = (0..np * dim).map(|j| dense.dfdx[i * dense.n + j] * w[j]).sum();
            worst_y = worst_y.max((yi - want).abs());
        }
        assert!(worst_y < 1e-12, "{mode:?}: dfdx w differs by {worst_y:e}");
        // the modes differ where a spring is compressed (the clamp), so the check is not vacuous
        if mode == Stiffness::Exact {
            let mut proj = DenseJacobians::new(np * dim);
            sys.add_jacobians(0.0, &x, &v, Stiffness::Projected, &mut proj);
            let diff: f64 = proj
                .dfdx
                .iter()
                .zip(&dense.dfdx)
                .map(|(p, q)| (p - q).abs())
                .sum();
            assert!(diff > 1.0, "projected and exact stiffness should differ ({diff})");
        }
    }
}
