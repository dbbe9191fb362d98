//! Executing an experiment: the scenes of every swept combination, the references, the runs and the
//! stability frontier. Everything is indexed (run `i`, stability task `k`) and computed in parallel
//! on the current rayon pool; results are collected in index order, so they never depend on the
//! number of threads.
//!
//! Files:
//! - `prepare.rs`: [`prepare`] loads and checks the scene of every combination and the run budgets
//!   before anything runs ([`Prepared`]);
//! - `closed.rs`: the closed-form solutions ([`ClosedData`]) and [`closed_data`], which reads them
//!   off a scene and checks its shape;
//! - `pose.rs`: the body-aware distances of the pose norms (geodesic rotation angle, radius of
//!   gyration, the pose RMS over particles and bodies);
//! - `reference.rs`: the references ([`RefSolution`]: a high-accuracy run of the same scene, or a
//!   closed form), [`reference`], and the error of a run under each norm;
//! - `runner.rs`: [`execute`], the runs and stability tasks of a shard, into [`Executed`];
//! - `stability.rs`: the stability search ([`frontier`]) and [`omega_max_linear`];
//! - `config.rs`: the settings the runs share (options, recording interval, reference step);
//! - `progress.rs`: [`TaskProgress`] on stderr.

mod closed;
mod config;
pub mod pose;
mod prepare;
mod progress;
mod reference;
mod runner;
mod stability;

pub use closed::{closed_data, ClosedData};
pub use prepare::{prepare, Prepared};
pub use progress::TaskProgress;
pub use reference::{reference, RefSolution};
pub use runner::{execute, Executed};
pub use stability::{frontier, omega_max_linear};

pub(crate) use config::run_config;
