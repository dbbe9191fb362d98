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
//! - [`request`] checks a run's settings (the command line's flags, the Python package's keywords)
//!   into a [`run::RunConfig`]; [`extend`] shows your own force term and integrator.
//!
//! # Example
//!
//! Load a scene from its text, step it and read its energy: a particle of 1 kg on a
//! zero-length spring of 1 N/m, `x(t) = cos t`, energy 0.5 J, stepped by the implicit midpoint
//! rule (which keeps the energy of a linear system exactly, up to rounding).
//!
//! ```
//! use stiffbench::integrate::{IntegratorKind, Options};
//! use stiffbench::step::Stepper;
//! use stiffbench::system::Energies;
//!
//! let text = r#"
//! dim = 2
//! [[particle]]
//! x = [1.0, 0.0]
//! mass = 1.0
//! [[spring]]
//! a = 0
//! anchor = [0.0, 0.0]
//! ks = 1.0
//! rest = 0.0
//! "#;
//! let mut sc = stiffbench::scene::load_str(text, "oscillator.toml", &[]).unwrap();
//! let mut stepper = Stepper::new(IntegratorKind::ImplicitMidpoint, &sc.system, &Options::default()).unwrap();
//! let h = 0.01;
//! for _ in 0..100 {
//!     stepper.step(&sc.system, &mut sc.state, h).unwrap();
//! }
//! let mut e = Energies::default();
//! sc.system.energies(&sc.state.x, &sc.state.v, &mut e);
//! assert!((e.total() - 0.5).abs() < 1e-9);
//! assert!((sc.state.x[0] - 1f64.cos()).abs() < 1e-4); // second order: error ~ t h^2 / 24
//! assert_eq!(sc.system.potential_terms(&sc.state.x), ["spring"]);
//! ```
//!
//! The same run with its diagnostics and records is [`run::simulate`]; `stiffbench run` and the
//! Python package go through it.
#![warn(missing_docs)]
// Numerical kernels index several arrays with one loop variable (x, v, f, jac rows); iterator
// chains over zipped slices would hide the math, so the lint is off crate-wide.
#![allow(clippy::needless_range_loop)]

#[doc(hidden)]
pub mod bench;
pub mod bench_lj;
pub mod bench_pairs;
pub mod constraint;
pub mod contact;
pub mod diagnostics;
pub mod divergence;
pub mod experiment;
pub mod extend;
pub mod generate;
pub mod integrate;
pub mod lifecycle;
pub mod limits;
pub mod linalg;
pub mod model;
pub mod output;
pub mod pair;
pub mod particles;
pub mod provenance;
pub mod request;
pub mod rigid;
pub mod run;
pub mod scene;
#[doc(hidden)]
pub mod showcase;
pub mod state;
pub mod step;
pub mod system;
