//! Molecular dynamics with pair forces: the `[[crystal]]` generator (counts, density, momentum,
//! temperature, seeds), LAMMPS's bench/in.lj (E_pair per atom at step 0 to 1e-7, the temperature
//! after 100 steps inside LAMMPS's spread over seeds) and velocity-verlet's energy law on a small
//! LJ system (fluctuation ~ dt^2, no drift).
#![allow(clippy::needless_range_loop)]

mod common;

use stiffbench::bench_lj::{lj_system, run_lj, LjBench, LjSetup};
use stiffbench::generate::crystal::{thermal_velocities, Crystal, CrystalKind};
use stiffbench::integrate::{IntegratorKind, Options};
use stiffbench::system::Energies;

fn crystal(kind: CrystalKind, cells: [usize; 3], density: f64, kt: Option<f64>, seed: u64) -> Crystal {
    Crystal {
        kind,
        cells,
        density,
        mass: 2.0,
        temperature: kt,
        seed,
    }
}

#[test]
fn crystal_counts_density_momentum_and_temperature() {
    for (kind, per_cell) in [(CrystalKind::Fcc, 4), (CrystalKind::Bcc, 2), (CrystalKind::Sc, 1)] {
        for cells in [[1, 1, 1], [3, 3, 3], [2, 5, 4]] {
            let c = crystal(kind, cells, 0.8442, Some(1.44), 7);
            let p = c.build(0.0).unwrap();
            let n = per_cell * cells[0] * cells[1] * cells[2];
            assert_eq!(p.x.len(), 3 * n, "{kind:?} {cells:?}: count");
            let volume: f64 = p.extent.iter().product();
            let density = n as f64 / volume;
            assert!(
                (density / 0.8442 - 1.0).abs() < 1e-14,
                "{kind:?} {cells:?}: density {density}"
            );
            // every particle inside the crystal's extent, none twice
            for q in p.x.chunks(3) {
                for a in 0..3 {
                    assert!(q[a] >= 0.0 && q[a] < p.extent[a] * (1.0 - 1e-12));
                }
            }
            // nearest neighbours (periodic): a/sqrt(2) fcc, a sqrt(3)/2 bcc, a sc
            let a = p.lattice;
            let want = match kind {
                CrystalKind::Fcc => a / 2f64.sqrt(),
                CrystalKind::Bcc => a * 3f64.sqrt() / 2.0,
                CrystalKind::Sc => a,
            };
            let mut dmin = f64::INFINITY;
            for i in 0..n {
                for j in i + 1..n {
                    let mut r2 = 0.0;
                    for k in 0..3 {
                        let mut d = p.x[3 * i + k] - p.x[3 * j + k];
                        d -= p.extent[k] * (d / p.extent[k]).round();
                        r2 += d * d;
                    }
                    dmin = dmin.min(r2.sqrt());
                }
            }
            if cells.iter().all(|&c| c >= 2) {
                assert!(
                    (dmin / want - 1.0).abs() < 1e-12,
                    "{kind:?} {cells:?}: nearest {dmin} vs {want}"
                );
            }
            // zero momentum and exactly kT over 3 N - 3 degrees of freedom
            let mut mom = [0.0; 3];
            for q in p.v.chunks(3) {
                for k in 0..3 {
                    mom[k] += 2.0 * q[k];
                }
            }
            let ke2: f64 = p.v.iter().map(|e| 2.0 * e * e).sum();
            assert!(
                mom.iter().all(|m| m.abs() < 1e-12 * n as f64),
                "{kind:?} {cells:?}: momentum {mom:?}"
            );
            if n > 1 {
                let t = ke2 / (3 * n - 3) as f64;
                assert!((t / 1.44 - 1.0).abs() < 1e-13, "{kind:?} {cells:?}: kT = {t}");
            } else {
                assert!(p.v.iter().all(|e| *e == 0.0), "one particle: at rest");
            }
        }
    }
    // fcc at 0.8442: a = (4 / 0.8442)^(1/3) = 1.6796 (LAMMPS: "Lattice spacing in x,y,z = 1.6795962")
    let a = crystal(CrystalKind::Fcc, [1, 1, 1], 0.8442, None, 0).lattice_constant();
    assert!((a - 1.6795962).abs() < 1e-7, "a = {a}");
}

#[test]
fn crystal_velocities_are_reproducible_by_seed() {
    let v1 = thermal_velocities(500, 1.0, 0.7, 87287);
    let v2 = thermal_velocities(500, 1.0, 0.7, 87287);
    let v3 = thermal_velocities(500, 1.0, 0.7, 87288);
    assert_eq!(v1, v2, "same seed, same velocities");
    let differ = v1.iter().zip(&v3).filter(|(a, b)| a != b).count();
    assert!(
        differ > 1400,
        "another seed, other velocities ({differ} of 1500 differ)"
    );
    // Gaussian components: kurtosis near 3 (uniform would give 1.8)
    let m2 = v1.iter().map(|e| e * e).sum::<f64>() / 1500.0;
    let m4 = v1.iter().map(|e| e.powi(4)).sum::<f64>() / 1500.0;
    assert!((m4 / (m2 * m2) - 3.0).abs() < 0.5, "kurtosis {}", m4 / (m2 * m2));
    // at rest without a temperature; refused sizes and values name the key
    let p = crystal(CrystalKind::Sc, [2, 2, 2], 1.0, None, 0)
        .build(0.0)
        .unwrap();
    assert!(p.v.iter().all(|e| *e == 0.0));
    assert!(crystal(CrystalKind::Sc, [0, 2, 2], 1.0, None, 0)
        .build(0.0)
        .is_err());
    assert!(crystal(CrystalKind::Sc, [2, 2, 2], -1.0, None, 0)
        .build(0.0)
        .is_err());
    assert!(
        crystal(CrystalKind::Fcc, [100_000, 100_000, 100_000], 1.0, None, 0)
            .build(0.0)
            .is_err()
    );
}

/// LAMMPS (Debian 12's `lmp`) on bench/in.lj with the seed changed (`bash
/// benches/peers/lammps_lj.sh 20 87287 1 2 3 4 5 6 7 8 9 10 11`): the temperature at step 100
/// and the largest |E(t) - E(0)| per atom over the thermo rows every 10 steps, for seeds 87287
/// and 1..=11. LAMMPS's own generator cannot be reproduced here, so our run is judged against
/// this spread.
const LAMMPS_T100: [f64; 12] = [
    0.757453, 0.759637, 0.761286, 0.757424, 0.763137, 0.763136, 0.764445, 0.757723, 0.761658, 0.761328,
    0.758178, 0.760988,
];
const LAMMPS_DRIFT: [f64; 12] = [
    8.926e-03, 9.112e-03, 9.106e-03, 8.989e-03, 8.956e-03, 9.020e-03, 8.934e-03, 9.108e-03, 8.999e-03,
    9.012e-03, 9.062e-03, 9.122e-03,
];

#[test]
fn lammps_bench_in_lj_epair_at_step_zero() {
    // the energy at step 0 depends on the positions only: LAMMPS prints E_pair = -6.7733681
    let (sys, state) = lj_system(20, 87287, false).unwrap();
    let n = state.x.len() / 3;
    assert_eq!(n, 32000);
    let mut e = Energies::default();
    sys.energies(&state.x, &state.v, &mut e);
    let epair = e.potential() / n as f64;
    assert!((epair - (-6.7733681)).abs() < 1e-7, "E_pair = {epair:.10}");
    let t0 = 2.0 * e.kinetic / (3 * n - 3) as f64;
    assert!((t0 - 1.44).abs() < 1e-12, "T(0) = {t0}");
}

#[test]
fn lammps_bench_in_lj_temperature_after_100_steps_within_lammps_spread() {
    let r = run_lj(&LjBench {
        cells: 20,
        steps: 100,
        seed: 87287,
        parallel: false,
    })
    .unwrap();
    let n = LAMMPS_T100.len() as f64;
    let mean = LAMMPS_T100.iter().sum::<f64>() / n;
    let sd = (LAMMPS_T100.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    assert!(
        (r.temp_end - mean).abs() <= 4.0 * sd.max(1e-4),
        "T(100) = {} vs LAMMPS {mean} +- {sd}",
        r.temp_end
    );
    assert!((r.epair0 - (-6.7733681)).abs() < 1e-7);
    // energy drift no worse than LAMMPS's (the largest of its seeds: the unshifted cutoff's jumps
    // make most of it, in both codes)
    let worst = LAMMPS_DRIFT.iter().cloned().fold(0.0, f64::max);
    assert!(
        r.max_abs_drift <= worst,
        "drift {} vs LAMMPS's up to {worst}",
        r.max_abs_drift
    );
    // the list was rebuilt (the crystal melts) but not every step
    assert!(r.rebuilds > 2 && r.rebuilds < 50, "rebuilds {}", r.rebuilds);
}

/// Total energy per atom every step of velocity-verlet at `dt` over `t_end`.
fn nve_energies(setup: &LjSetup, dt: f64, t_end: f64) -> Vec<f64> {
    let (sys, mut s) = setup.build().unwrap();
    let n = s.x.len() as f64 / 3.0;
    let mut integ = IntegratorKind::VelocityVerlet
        .make(&sys, &Options::default())
        .unwrap();
    let mut e = Energies::default();
    let steps = (t_end / dt).round() as usize;
    let mut out = Vec::with_capacity(steps + 1);
    sys.energies(&s.x, &s.v, &mut e);
    out.push(e.total() / n);
    for _ in 0..steps {
        integ.step(&sys, &mut s, dt).unwrap();
        sys.energies(&s.x, &s.v, &mut e);
        out.push(e.total() / n);
    }
    out
}

/// The energy fluctuation (standard deviation about the mean over the second half of the run, after
/// the start-up) and the drift (least-squares slope over the second half times its length).
fn fluctuation_and_drift(e: &[f64]) -> (f64, f64) {
    let tail = &e[e.len() / 2..];
    let m = tail.len() as f64;
    let mean = tail.iter().sum::<f64>() / m;
    let sd = (tail.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / m).sqrt();
    let tm = (m - 1.0) / 2.0;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (k, x) in tail.iter().enumerate() {
        sxy += (k as f64 - tm) * (x - mean);
        sxx += (k as f64 - tm).powi(2);
    }
    (sd, sxy / sxx * m)
}

#[test]
fn velocity_verlet_energy_fluctuation_scales_as_dt_squared_without_drift() {
    // 256 atoms (4^3 fcc) at density 0.8442, shifted LJ with cutoff 2.5
    let setup = LjSetup {
        cells: 4,
        kt: 0.05,
        shift: true,
        ..LjSetup::default()
    };
    let dts = [0.004, 0.002, 0.001];
    let mut fl = Vec::new();
    for &dt in &dts {
        let e = nve_energies(&setup, dt, 10.0);
        let (sd, drift) = fluctuation_and_drift(&e);
        println!("dt {dt}: fluctuation {sd:.3e}, drift {drift:.3e} per atom");
        assert!(
            drift.abs() < 2.0 * sd,
            "dt {dt}: drift {drift} against fluctuation {sd}"
        );
        fl.push(sd);
    }
    for k in 1..dts.len() {
        let slope = (fl[k - 1] / fl[k]).ln() / (dts[k - 1] / dts[k]).ln();
        println!("slope {slope:.3}");
        assert!(
            (slope - 2.0).abs() < 0.25,
            "slope {slope} between dt {} and {}",
            dts[k - 1],
            dts[k]
        );
    }
}

/// The benchmark's tables as a scene: 3^3 fcc cells, the box from the crystal.
const LJ_SCENE: &str = r#"
[integrator]
name = "velocity-verlet"
dt = 0.005
t_end = 0.05
[[crystal]]
structure = "fcc"
cells = [3, 3, 3]
density = 0.8442
mass = 1.0
temperature = 1.44
seed = 87287
[[pair]]
kind = "lennard-jones"
epsilon = 1.0
sigma = 1.0
cutoff = 2.5
[box]
periodic = [true, true, true]
"#;

#[test]
fn scene_tables_build_the_same_system_as_the_bench() {
    let sc = common::load_scene(LJ_SCENE);
    assert_eq!(sc.state.x.len(), 3 * 108);
    let (sys, state) = LjSetup {
        cells: 3,
        ..LjSetup::default()
    }
    .build()
    .unwrap();
    assert_eq!(sc.state.x, state.x);
    assert_eq!(sc.state.v, state.v, "the same seed, the same velocities");
    let (mut e1, mut e2) = (Energies::default(), Energies::default());
    sc.system.energies(&sc.state.x, &sc.state.v, &mut e1);
    sys.energies(&state.x, &state.v, &mut e2);
    assert_eq!(e1.potential(), e2.potential());
    assert!(
        e1.potential() < -5.0 * 108.0,
        "a dense LJ crystal: {}",
        e1.potential()
    );
    let o = common::run_completed(&sc, "velocity-verlet", 0.005, 0.05);
    assert_eq!(o.summary.steps, 10);
    // implicit steps across list rebuilds (the crystal melts): the Jacobian pattern stays the
    // first one, the runs complete, and implicit Euler loses energy, as it does
    for integ in ["implicit-euler", "bdf2"] {
        let o = common::run_completed(&sc, integ, 0.005, 0.5);
        let (e0, e1) = (o.summary.energy.initial, o.summary.energy.final_);
        assert!(e1 < e0, "{integ}: E {e0} -> {e1}");
    }
    // bad input names the key
    for (from, to, key) in [
        ("cutoff = 2.5", "cutoff = 2.5\nrange = 1", "pair[0]"),
        ("cutoff = 2.5", "cutoff = -1.0", "pair[0].cutoff"),
        (
            "structure = \"fcc\"",
            "structure = \"hcp\"",
            "crystal[0].structure",
        ),
        ("density = 0.8442", "density = 0.0", "crystal[0].density"),
        (
            "periodic = [true, true, true]",
            "periodic = [true, true]",
            "box.periodic",
        ),
        (
            "periodic = [true, true, true]",
            "size = [4.0, 9.0, 9.0]",
            "box.size",
        ),
    ] {
        let text = LJ_SCENE.replace(from, to);
        let Err(err) = stiffbench::scene::load_str(&text, "t.toml", &[]) else {
            panic!("accepted: {to}")
        };
        assert!(
            err.key.starts_with(key),
            "{to}: key {} ({})",
            err.key,
            err.message
        );
    }
}
