//! Pair forces between particles: a law `U(r)` a file, the neighbour grid and Verlet list, and
//! the force term that sums a law over the list.
//!
//! Files:
//! - `mod.rs`: the [`PairLaw`] interface;
//! - `lennard_jones.rs`: the 12-6 Lennard-Jones potential, truncated, optionally shifted;
//! - `repulsion.rs`: the soft particle-particle collision force `ks/2 (r_c - r)^2`;
//! - `neighbors.rs`: the cell grid ("spatial buckets"), the half Verlet list with its skin,
//!   periodic boxes by minimum image, the activity mask;
//! - `force.rs`: [`PairForce`], a law over the list as a [`crate::model::Force`] with its
//!   Jacobian and pattern epoch.
//!
//! A law is a function of the squared distance `r^2 < r_c^2` only; the force on `i` of the pair
//! `(i, j)` with `d = x_i - x_j` is `g d` with `g = -U'(r)/r`, and the Jacobian blocks need `U''`
//! besides (see `force.rs`).

pub mod force;
pub mod lennard_jones;
pub mod neighbors;
pub mod repulsion;

pub use force::PairForce;
pub use lennard_jones::LennardJones;
pub use neighbors::{NeighborList, PeriodicBox};
pub use repulsion::Repulsion;

/// A pair potential `U(r)`, zero for `r >= cutoff`.
pub trait PairLaw: Send + Sync + 'static {
    /// The cutoff `r_c` (m): pairs at `r >= r_c` do not interact.
    fn cutoff(&self) -> f64;
    /// `(U(r), g = -U'(r)/r)` at `r2 = r^2 < r_c^2` (the force loop's call).
    fn energy_force(&self, r2: f64) -> (f64, f64);
    /// `(g = -U'(r)/r, U''(r))` at `r2 = r^2 < r_c^2` (the Jacobian's call).
    fn curvature(&self, r2: f64) -> (f64, f64);
}

/// The default skin of the Verlet list (m): LAMMPS's `neighbor 0.3 bin` of its `bench/in.lj`.
pub const DEFAULT_SKIN: f64 = 0.3;
