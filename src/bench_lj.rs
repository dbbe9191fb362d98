#![doc(hidden)]
//! The LAMMPS LJ benchmark (its `bench/in.lj`), built as LAMMPS builds it, so that stiffbench
//! can be timed against `lmp` on the same problem (`stiffbench bench lj`, peer
//! `benches/peers/lammps_lj.sh`).
//!
//! ```text
//! fcc lattice at number density 0.8442 (a = 1.6796), n^3 cells (n = 20: 32 000 atoms), mass 1
//! periodic box n a on each axis, Lennard-Jones epsilon = sigma = 1, cutoff 2.5 (not shifted)
//! Verlet list skin 0.3 (LAMMPS's `neighbor 0.3 bin`; we rebuild on a half-skin move, LAMMPS
//!   every 20 steps without a check)
//! velocities at kT = 1.44 (our generator: LAMMPS's numbers cannot be reproduced, only their
//!   statistics), velocity-verlet (LAMMPS's `fix nve`) at dt = 0.005 for 100 steps
//! energies every 10 steps (LAMMPS's `thermo 10`), inside the timed loop as in LAMMPS's
//! ```

use crate::generate::crystal::{Crystal, CrystalKind};
use crate::integrate::{IntegratorKind, Options};
use crate::pair::{LennardJones, NeighborList, PairForce, PeriodicBox, DEFAULT_SKIN};
use crate::state::{Layout, State};
use crate::system::{Energies, Mass, System};
use std::sync::Arc;

/// The benchmark's settings.
#[derive(Clone, Copy, Debug)]
pub struct LjBench {
    /// fcc cells on each axis (20: 32 000 atoms)
    pub cells: usize,
    /// steps (100)
    pub steps: usize,
    /// velocity seed
    pub seed: u64,
    /// rayon-parallel force
    pub parallel: bool,
}

/// One run's figures (per atom, LJ units), as the peer script prints them.
#[derive(Clone, Copy, Debug)]
pub struct LjResult {
    /// atoms
    pub atoms: usize,
    /// E_pair per atom at t = 0
    pub epair0: f64,
    /// temperature `2 KE / (3 N - 3)` after the last step
    pub temp_end: f64,
    /// total energy per atom at t = 0 and after the last step
    pub etotal0: f64,
    /// total energy per atom after the last step
    pub etotal_end: f64,
    /// max |E(t) - E(0)| per atom over the records every 10 steps
    pub max_abs_drift: f64,
    /// the step loop's wall time (s)
    pub loop_s: f64,
    /// the step loop's processor time, all threads (s; `None` where the platform has no clock)
    pub loop_cpu_s: Option<f64>,
    /// list rebuilds during the loop
    pub rebuilds: u64,
}

/// The process's processor time (s), all threads: on a shared machine the loop's own cost.
fn cpu_time() -> Option<f64> {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid, writable timespec; the call only writes it
        let ok = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) } == 0;
        ok.then_some(ts.tv_sec as f64 + 1e-9 * ts.tv_nsec as f64)
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// The benchmark's system and initial state: `cells^3` fcc cells in a periodic box.
pub fn lj_system(cells: usize, seed: u64, parallel: bool) -> Result<(System, State), String> {
    LjSetup {
        cells,
        seed,
        parallel,
        ..LjSetup::default()
    }
    .build()
}

/// An LJ crystal in its periodic box: the benchmark's with other settings (the NVE experiment's
/// small systems).
#[derive(Clone, Copy, Debug)]
pub struct LjSetup {
    /// fcc cells on each axis
    pub cells: usize,
    /// number density
    pub density: f64,
    /// `kT` of the initial velocities
    pub kt: f64,
    /// the cutoff
    pub cutoff: f64,
    /// whether the potential is shifted to zero at the cutoff
    pub shift: bool,
    /// velocity seed
    pub seed: u64,
    /// rayon-parallel force
    pub parallel: bool,
}

impl Default for LjSetup {
    /// LAMMPS's bench/in.lj.
    fn default() -> Self {
        LjSetup {
            cells: 20,
            density: 0.8442,
            kt: 1.44,
            cutoff: 2.5,
            shift: false,
            seed: 87287,
            parallel: false,
        }
    }
}

impl LjSetup {
    /// The system (one Lennard-Jones term, epsilon = sigma = mass = 1) and its initial state.
    pub fn build(&self) -> Result<(System, State), String> {
        self.build_with_handle().map(|(sys, s, _)| (sys, s))
    }

    /// [`Self::build`], with a handle on the pair force (its rebuild count).
    pub fn build_with_handle(&self) -> Result<(System, State, Arc<PairForce<LennardJones>>), String> {
        let crystal = Crystal {
            kind: CrystalKind::Fcc,
            cells: [self.cells; 3],
            density: self.density,
            mass: 1.0,
            temperature: Some(self.kt),
            seed: self.seed,
        };
        let built = crystal.build(0.0)?;
        let n = built.x.len() / 3;
        let pbox = PeriodicBox {
            size: built.extent,
            periodic: [true; 3],
        };
        let list = NeighborList::new(3, self.cutoff, DEFAULT_SKIN, Some(pbox)).map_err(|e| e.to_string())?;
        let law = LennardJones::new(1.0, 1.0, self.cutoff, self.shift);
        let force = Arc::new(PairForce::new(
            "lennard-jones",
            law,
            3,
            n,
            list,
            &built.x,
            self.parallel,
        ));
        let fixed = vec![false; n];
        let sys = System::new(
            Layout::particles(3, fixed.clone()),
            Mass::particles(3, &vec![1.0; n], &fixed),
            vec![Box::new(force.clone())],
        );
        let state = State {
            t: 0.0,
            x: built.x,
            v: built.v,
        };
        Ok((sys, state, force))
    }
}

/// Runs the benchmark.
pub fn run_lj(b: &LjBench) -> Result<LjResult, String> {
    let setup = LjSetup {
        cells: b.cells,
        seed: b.seed,
        parallel: b.parallel,
        ..LjSetup::default()
    };
    let (sys, mut state, pair) = setup.build_with_handle()?;
    let n = state.x.len() / 3;
    let mut integ = IntegratorKind::VelocityVerlet
        .make(&sys, &Options::default())
        .map_err(|e| e.to_string())?;
    let mut e = Energies::default();
    sys.energies(&state.x, &state.v, &mut e);
    let (epair0, etotal0) = (e.potential() / n as f64, e.total() / n as f64);
    let rebuilds0 = pair.rebuilds();
    let mut drift: f64 = 0.0;
    let (start, cpu0) = (std::time::Instant::now(), cpu_time());
    for step in 1..=b.steps {
        integ.step(&sys, &mut state, 0.005).map_err(|e| e.to_string())?;
        if step % 10 == 0 || step == b.steps {
            sys.energies(&state.x, &state.v, &mut e);
            drift = drift.max((e.total() / n as f64 - etotal0).abs());
        }
    }
    let loop_s = start.elapsed().as_secs_f64();
    let loop_cpu_s = cpu_time().zip(cpu0).map(|(a, b)| a - b);
    sys.energies(&state.x, &state.v, &mut e);
    Ok(LjResult {
        atoms: n,
        epair0,
        temp_end: 2.0 * e.kinetic / (3 * n - 3) as f64,
        etotal0,
        etotal_end: e.total() / n as f64,
        max_abs_drift: drift,
        loop_s,
        loop_cpu_s,
        rebuilds: pair.rebuilds() - rebuilds0,
    })
}

/// The CSV header of [`LjResult::row`] (the peer script's columns, then ours).
pub const HEADER: &str =
    "seed,atoms,epair0,temp100,etotal0,etotal100,max_abs_drift,loop_s,step_ms,cpu_step_ms,builds";

impl LjResult {
    /// One CSV row.
    pub fn row(&self, seed: u64, steps: usize) -> String {
        format!(
            "{seed},{},{:.7},{:.6},{:.7},{:.7},{:.3e},{:.4},{:.3},{},{}",
            self.atoms,
            self.epair0,
            self.temp_end,
            self.etotal0,
            self.etotal_end,
            self.max_abs_drift,
            self.loop_s,
            1e3 * self.loop_s / steps.max(1) as f64,
            self.loop_cpu_s
                .map_or("".into(), |c| format!("{:.3}", 1e3 * c / steps.max(1) as f64)),
            self.rebuilds
        )
    }
}
