//! stiffbench: a workbench for numerical experiments on stiff mechanical systems.
//!
//! The pipeline, in the order a run takes it (each stage knows only the ones before it):
//!
//! ```text
//! scene file --scene::load--> System (+ State) --step::Stepper--> run::simulate --> output
//!                                                                       |
//!                                          experiment: sweeps of runs --+--> reports, plots
//! ```
//! - [`scene`] parses, validates and builds a scene (with [`generate`] for chains, cloths,
//!   lattices and meshes) into a [`system::System`]: the [`state::Layout`] of the bodies'
//!   coordinates, their [`state::Mass`], only the force terms the scene names ([`model`]), hard
//!   constraints ([`constraint`]) and contacts ([`contact`]); and the initial [`state::State`].
//! - [`step`] runs one step as a list of stages: the integrator ([`integrate`]), then the
//!   projection of the hard constraints, then the contact resolution. Implicit integrators build
//!   and factor sparse matrices with [`linalg`], which knows matrices and solvers only.
//! - [`run`] steps a system to its end time, watching energies and divergence ([`diagnostics`]),
//!   and names what ended a diverged run by its kind ([`divergence`]);
//!   [`output`] writes the contract's files, with [`provenance`] and the [`limits`] on sizes.
//! - [`experiment`] sweeps runs over integrators, steps and parameters, against references, and
//!   writes reports and plots.
#![warn(missing_docs)]
// Numerical kernels index several arrays with one loop variable (x, v, f, jac rows); iterator
// chains over zipped slices would hide the math, so the lint is off crate-wide.
#![allow(clippy::needless_range_loop)]

#[doc(hidden)]
pub mod bench;
pub mod bench_lj;
pub mod constraint;
pub mod contact;
pub mod diagnostics;
pub mod divergence;
pub mod experiment;
pub mod generate;
pub mod integrate;
pub mod limits;
pub mod linalg;
pub mod model;
pub mod output;
pub mod pair;
pub mod provenance;
pub mod run;
pub mod scene;
#[doc(hidden)]
pub mod showcase;
pub mod state;
pub mod step;
pub mod system;
