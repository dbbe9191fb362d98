use std::time::Instant;
use stiffbench::bench::{p1_cloth, P1_H};
use stiffbench::linalg::split::SplitSolver;
use stiffbench::linalg::ImplicitMatrix;
use stiffbench::model::Stiffness;
fn main() {
    let n: usize = std::env::args().nth(1).unwrap_or("64".into()).parse().unwrap();
    let (sys, s0) = p1_cloth(n);
    let mode = Stiffness::Projected;
    let mut seq = ImplicitMatrix::new(&sys, mode).unwrap();
    let mut par = ImplicitMatrix::new(&sys, mode).unwrap();
    let split = SplitSolver::try_new(&par).unwrap().unwrap();
    assert!(par.plan_parallel(&sys, &split.sides(par.n())));
    let mut y = vec![0.0; s0.x.len()];
    rayon::scope(|_| {
        for r in 0..4 {
            let (name, m) = if r % 2 == 0 {
                ("seq", &mut seq)
            } else {
                ("par", &mut par)
            };
            let mut ts = vec![];
            for _ in 0..50 {
                let t = Instant::now();
                m.assemble(
                    &sys,
                    0.0,
                    &s0.x,
                    &s0.v,
                    mode,
                    P1_H,
                    P1_H * P1_H,
                    Some((&s0.v, &mut y)),
                );
                ts.push(t.elapsed().as_secs_f64() * 1e3);
            }
            ts.sort_by(f64::total_cmp);
            println!("{name}: median {:.3} ms", ts[25]);
        }
    });
}
