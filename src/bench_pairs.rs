#![doc(hidden)]
//! The costs of pair forces for the lead to time on a calm machine (docs/pairs.md):
//!
//! - `stiffbench bench lj-rebuild`: how often the neighbour list is rebuilt (rebuilds per step,
//!   between steps and inside steps) and the implicit pattern with it, and what one rebuild costs:
//!   the median wall time of a list build, of the implicit matrix's pattern
//!   (`ImplicitMatrix::new`) and of its ordering + symbolic factorization (`LinearSolver::new`),
//!   beside the median step without a rebuild;
//! - `stiffbench bench lj-scaling`: the serial and the rayon-parallel force's step at several
//!   sizes, the thread count stated, and which of the two the default rule
//!   ([`crate::pair::force::parallel_by_default`]) picks.
//!
//! Both print CSV and take no timing themselves into any document.

use crate::bench_lj::{run_lj, LjBench, LjSetup};
use crate::integrate::{IntegratorKind, Options};
use crate::linalg::{ImplicitMatrix, LinearSolver};
use crate::pair::force::parallel_by_default;
use crate::pair::{NeighborList, PeriodicBox, DEFAULT_SKIN};
use crate::state::State;
use crate::step::Stepper;
use std::time::Instant;

/// The rebuild benchmark's settings.
#[derive(Clone, Debug)]
pub struct RebuildBench {
    /// fcc cells on each axis
    pub cells: usize,
    /// steps of the run that counts the rebuilds
    pub steps: usize,
    /// the integrator of that run
    pub integrator: String,
    /// the step (LJ time units)
    pub h: f64,
    /// repetitions of each timed build (the median is reported)
    pub repeats: usize,
}

/// The median of `v` (0 when empty).
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// The median wall time (ms) of `repeats` calls of `f`.
fn time_ms(repeats: usize, mut f: impl FnMut() -> Result<(), String>) -> Result<f64, String> {
    let mut t = Vec::with_capacity(repeats.max(1));
    for _ in 0..repeats.max(1) {
        let s = Instant::now();
        f()?;
        t.push(1e3 * s.elapsed().as_secs_f64());
    }
    Ok(median(&mut t))
}

/// The CSV header of [`rebuild_bench`].
pub const REBUILD_HEADER: &str = "atoms,integrator,h,steps,list_rebuilds,between_steps,inside_steps,\
pattern_rebuilds,rebuilds_per_step,pairs,list_build_ms,pattern_ms,symbolic_ms,step_ms_median,\
rebuild_step_ms_median";

/// Runs the rebuild benchmark; returns its CSV row.
pub fn rebuild_bench(b: &RebuildBench) -> Result<String, String> {
    let kind =
        IntegratorKind::from_name(&b.integrator).ok_or(format!("unknown integrator {}", b.integrator))?;
    let setup = LjSetup {
        cells: b.cells,
        ..LjSetup::default()
    };
    let (sys, mut s, pair) = setup.build_with_handle()?;
    let opts = Options::default();
    let mut st = Stepper::new(kind, &sys, &opts).map_err(|e| e.to_string())?;
    let (r0, b0) = (pair.rebuilds(), pair.step_rebuilds());
    let (mut pattern, mut quiet, mut rebuilt) = (0, Vec::new(), Vec::new());
    for _ in 0..b.steps {
        let r = pair.rebuilds();
        let t = Instant::now();
        let stats = st.step(&sys, &mut s, b.h).map_err(|e| e.to_string())?;
        let ms = 1e3 * t.elapsed().as_secs_f64();
        pattern += stats.pattern_rebuilds;
        if pair.rebuilds() == r && stats.pattern_rebuilds == 0 {
            quiet.push(ms);
        } else {
            rebuilt.push(ms);
        }
    }
    let (lists, between) = (pair.rebuilds() - r0, pair.step_rebuilds() - b0);
    let list_ms = list_build_ms(&setup, &s, b.repeats)?;
    let (pattern_ms, symbolic_ms) = if kind.info().implicit {
        let p = time_ms(b.repeats, || {
            ImplicitMatrix::new(&sys, opts.stiffness)
                .map(drop)
                .map_err(|e| e.to_string())
        })?;
        let m = ImplicitMatrix::new(&sys, opts.stiffness).map_err(|e| e.to_string())?;
        let q = time_ms(b.repeats, || {
            LinearSolver::new(&m, opts.solver)
                .map(drop)
                .map_err(|e| e.to_string())
        })?;
        (format!("{p:.4}"), format!("{q:.4}"))
    } else {
        (String::new(), String::new())
    };
    Ok(format!(
        "{},{},{},{},{lists},{between},{},{pattern},{:.4},{},{list_ms:.4},{pattern_ms},{symbolic_ms},{:.4},{:.4}",
        s.x.len() / 3,
        kind.name(),
        b.h,
        b.steps,
        lists - between,
        lists as f64 / b.steps.max(1) as f64,
        pair.listed_pairs(),
        median(&mut quiet),
        median(&mut rebuilt),
    ))
}

/// The median time (ms) of a list build at the state `s` of `setup`'s box (the arrays reused, as
/// in a run).
fn list_build_ms(setup: &LjSetup, s: &State, repeats: usize) -> Result<f64, String> {
    let n = s.x.len() / 3;
    let a = (4.0 / setup.density).cbrt();
    let pbox = PeriodicBox {
        size: [setup.cells as f64 * a; 3],
        periodic: [true; 3],
    };
    let mut list = NeighborList::new(3, setup.cutoff, DEFAULT_SKIN, Some(pbox)).map_err(|e| e.to_string())?;
    list.build(&s.x[..3 * n], None);
    time_ms(repeats, || {
        list.build(&s.x[..3 * n], None);
        Ok(())
    })
}

/// The CSV header of [`scaling_bench`].
pub const SCALING_HEADER: &str =
    "atoms,threads,serial_step_ms,parallel_step_ms,speedup,serial_cpu_step_ms,parallel_cpu_step_ms,default";

/// The serial and the parallel benchmark (`steps` velocity-Verlet steps of LAMMPS's in.lj) at
/// `cells`: one CSV row.
pub fn scaling_bench(cells: usize, steps: usize) -> Result<String, String> {
    let run = |parallel| {
        run_lj(&LjBench {
            cells,
            steps,
            seed: 87287,
            parallel,
        })
    };
    let (s, p) = (run(false)?, run(true)?);
    let ms = |t: f64| 1e3 * t / steps.max(1) as f64;
    let cpu = |c: Option<f64>| c.map_or(String::new(), |c| format!("{:.3}", ms(c)));
    Ok(format!(
        "{},{},{:.3},{:.3},{:.2},{},{},{}",
        s.atoms,
        rayon::current_num_threads(),
        ms(s.loop_s),
        ms(p.loop_s),
        s.loop_s / p.loop_s,
        cpu(s.loop_cpu_s),
        cpu(p.loop_cpu_s),
        if parallel_by_default(s.atoms) {
            "parallel"
        } else {
            "serial"
        },
    ))
}
