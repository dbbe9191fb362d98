//! Crystals: particles on a cubic lattice (fcc, bcc, sc) at a number density, with optional
//! random velocities at a temperature.
//!
//! ```text
//! basis (in units of the lattice constant a):
//!   sc:  (0,0,0)                                        1 particle a cell
//!   bcc: (0,0,0) (1/2,1/2,1/2)                          2
//!   fcc: (0,0,0) (1/2,1/2,0) (1/2,0,1/2) (0,1/2,1/2)    4
//! a = (basis / density)^(1/3)                           (fcc at 0.8442: a = 1.6796)
//! particle of cell (i, j, k) and basis b, in the order k, j, i, b (b fastest):
//!   x = a ((i, j, k) + basis_b),   the crystal fills [0, n_x a) x [0, n_y a) x [0, n_z a)
//! velocities (temperature kT, seed):
//!   v_p,a ~ N(0, 1) from ChaCha8(seed) by Box-Muller, then v -= mean(v) (zero total momentum
//!   for equal masses), then scaled so that sum m |v|^2 / (3 N - 3) = kT exactly
//!   (k_B = 1: LJ units; the 3 N - 3 degrees of freedom of LAMMPS's `compute temp` after the
//!   momentum is removed; N = 1 gives v = 0)
//! ```
//! LAMMPS's `velocity all create 1.44 87287` draws from its own generator (and by default a
//! uniform, not a Gaussian, distribution, looping over atoms in its own order): these velocities
//! share only its statistics (zero momentum, the exact temperature), not its numbers.
//!
//! Sizes are checked before anything is allocated ([`super::Size`], the memory limit).

use super::Size;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A cubic lattice structure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CrystalKind {
    /// simple cubic, 1 particle a cell
    Sc,
    /// body-centred cubic, 2
    Bcc,
    /// face-centred cubic, 4
    Fcc,
}

impl CrystalKind {
    /// The scene file's names.
    pub const NAMES: [&'static str; 3] = ["fcc", "bcc", "sc"];
    /// From a name.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "fcc" => Some(CrystalKind::Fcc),
            "bcc" => Some(CrystalKind::Bcc),
            "sc" => Some(CrystalKind::Sc),
            _ => None,
        }
    }
    /// The basis, in units of the lattice constant.
    pub fn basis(self) -> &'static [[f64; 3]] {
        match self {
            CrystalKind::Sc => &[[0.0, 0.0, 0.0]],
            CrystalKind::Bcc => &[[0.0, 0.0, 0.0], [0.5, 0.5, 0.5]],
            CrystalKind::Fcc => &[[0.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]],
        }
    }
}

/// A crystal description (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Crystal {
    /// lattice structure
    pub kind: CrystalKind,
    /// cells along x, y, z
    pub cells: [usize; 3],
    /// number density (particles per unit volume), `> 0`
    pub density: f64,
    /// mass of each particle, `> 0`
    pub mass: f64,
    /// `kT` of the random velocities (`None`: at rest)
    pub temperature: Option<f64>,
    /// the random generator's seed
    pub seed: u64,
}

/// The particles of a crystal.
#[derive(Clone, Debug, PartialEq)]
pub struct CrystalParticles {
    /// positions, 3 a particle
    pub x: Vec<f64>,
    /// velocities, 3 a particle
    pub v: Vec<f64>,
    /// the lattice constant `a`
    pub lattice: f64,
    /// the crystal's extent `cells * a` along each axis (the periodic box it fills)
    pub extent: [f64; 3],
}

impl Crystal {
    /// The lattice constant `a = (basis / density)^(1/3)`.
    pub fn lattice_constant(&self) -> f64 {
        (self.kind.basis().len() as f64 / self.density).cbrt()
    }

    /// The particle count, or `None` on overflow.
    pub fn count(&self) -> Option<usize> {
        crate::limits::product(&self.cells)?.checked_mul(self.kind.basis().len())
    }

    /// Checks the description and the memory limit (`used` bytes taken by the scene already).
    pub fn check(&self, used: f64) -> Result<(), String> {
        if self.cells.contains(&0) {
            return Err(format!(
                "crystal: cells must be at least 1, found {:?}",
                self.cells
            ));
        }
        if !(self.density.is_finite() && self.density > 0.0) {
            return Err(format!("crystal: density must be > 0, found {}", self.density));
        }
        if !(self.mass.is_finite() && self.mass > 0.0) {
            return Err(format!("crystal: mass must be > 0, found {}", self.mass));
        }
        if let Some(t) = self.temperature {
            if !(t.is_finite() && t >= 0.0) {
                return Err(format!("crystal: temperature must be >= 0, found {t}"));
            }
        }
        let c = self.cells;
        let size = self.count().map(|particles| Size {
            particles,
            springs: 0,
            triangles: 0,
            tetrahedra: 0,
        });
        Size::check(
            size,
            &format!("a crystal of {} x {} x {} cells", c[0], c[1], c[2]),
            used,
            crate::limits::max_memory(),
        )?;
        Ok(())
    }

    /// Builds the particles (after [`Self::check`]).
    pub fn build(&self, used: f64) -> Result<CrystalParticles, String> {
        self.check(used)?;
        let a = self.lattice_constant();
        let n = self.count().unwrap_or(0);
        let mut x = Vec::with_capacity(3 * n);
        for k in 0..self.cells[2] {
            for j in 0..self.cells[1] {
                for i in 0..self.cells[0] {
                    for b in self.kind.basis() {
                        x.push(a * (i as f64 + b[0]));
                        x.push(a * (j as f64 + b[1]));
                        x.push(a * (k as f64 + b[2]));
                    }
                }
            }
        }
        let v = match self.temperature {
            Some(kt) => thermal_velocities(n, self.mass, kt, self.seed),
            None => vec![0.0; 3 * n],
        };
        let extent = [0, 1, 2].map(|ax| a * self.cells[ax] as f64);
        Ok(CrystalParticles {
            x,
            v,
            lattice: a,
            extent,
        })
    }
}

/// Velocities of `n` particles of mass `m` in 3D: Gaussian from `seed`, mean removed, scaled to
/// the temperature `kt` over `3 n - 3` degrees of freedom.
pub fn thermal_velocities(n: usize, m: f64, kt: f64, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut v = Vec::with_capacity(3 * n);
    while v.len() < 3 * n {
        // Box-Muller: two standard normals from two uniforms in (0, 1]
        let u1: f64 = 1.0 - rng.random::<f64>();
        let u2: f64 = rng.random::<f64>();
        let r = (-2.0 * u1.ln()).sqrt();
        let th = std::f64::consts::TAU * u2;
        v.push(r * th.cos());
        if v.len() < 3 * n {
            v.push(r * th.sin());
        }
    }
    if n < 2 {
        v.iter_mut().for_each(|e| *e = 0.0);
        return v;
    }
    for a in 0..3 {
        let mean = v.iter().skip(a).step_by(3).sum::<f64>() / n as f64;
        v.iter_mut().skip(a).step_by(3).for_each(|e| *e -= mean);
    }
    let t = m * v.iter().map(|e| e * e).sum::<f64>() / (3 * n - 3) as f64;
    let scale = if t > 0.0 { (kt / t).sqrt() } else { 0.0 };
    v.iter_mut().for_each(|e| *e *= scale);
    v
}
