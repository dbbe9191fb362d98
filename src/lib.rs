//! stiffbench: a workbench for numerical experiments on stiff mechanical systems.
//!
//! The pipeline: a scene file is parsed and validated ([`scene`]) and built into a [`system::System`]
//! (layout, mass and only the force terms the scene names, [`model`]) and an initial
//! [`state::State`]; a run ([`run`]) steps an [`integrate::Integrator`] over it, recording energies,
//! momenta and divergence ([`diagnostics`]), and writes the contract's files ([`output`]).
//! Implicit integrators assemble the sparse matrix `M - h dfdv - h^2 dfdx` with a pattern built once
//! and factorize it with faer ([`linalg`]).
#![warn(missing_docs)]
// Numerical kernels index several arrays with one loop variable (x, v, f, jac rows); iterator
// chains over zipped slices would hide the math, so the lint is off crate-wide.
#![allow(clippy::needless_range_loop)]

pub mod bench;
pub mod constraint;
pub mod contact;
pub mod diagnostics;
pub mod experiment;
pub mod generate;
pub mod integrate;
pub mod limits;
pub mod linalg;
pub mod model;
pub mod output;
pub mod provenance;
pub mod run;
pub mod scene;
pub mod showcase;
pub mod state;
pub mod step;
pub mod system;
