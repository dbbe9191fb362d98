//! Run outputs: summary.json, energy.csv and trajectory.csv (the contract's columns).
//!
//! Files are written into a temporary folder beside the destination and moved into place at the
//! end ([`folder`]), so a failed or refused run leaves nothing half-written, and nothing that
//! stiffbench did not write is replaced.
//!
//! Files:
//! - `mod.rs`: [`write_run`] and the three files of a run (summary.json, energy.csv,
//!   trajectory.csv);
//! - `folder.rs`: staged output folders ([`folder::stage`], [`folder::Staged`]) that never replace
//!   a file stiffbench did not write;
//! - `obj.rs`: frames as Wavefront OBJ files; [`obj::Topology`] (what to draw) and [`obj::Frames`]
//!   (the recorded positions), shared with `vtk.rs` and `image.rs`;
//! - `vtk.rs`: frames as legacy VTK polydata files;
//! - `image.rs`: a small software rasteriser: PNG pictures and animated GIFs of frames;
//! - `visual.rs`: the pictures and frame files of one run as the command line asks for them;
//! - `topology.rs`: [`topology_of`], the lines and triangles of a system's force elements.

pub mod bodies;
pub mod folder;
pub mod image;
pub mod obj;
pub mod topology;
pub mod visual;
pub mod vtk;

pub use topology::topology_of;

use crate::run::Outcome;
use crate::state::ParticleCoords;
use std::fs;
use std::io::{self, Write};
use std::path::Path;

/// The files of a run's folder (the frames, when asked for, go into `frames/`).
pub const RUN_FILES: [&str; 3] = ["summary.json", "energy.csv", "trajectory.csv"];

/// Writes the three files of a run into the folder `dir` (stiffbench's own output of `run`, or a
/// fresh or empty folder; anything else is refused, see [`folder::stage`]).
pub fn write_run(dir: &Path, outcome: &Outcome, dim: usize) -> Result<(), folder::FolderError> {
    let staged = folder::stage(dir, "run", &[], &RUN_FILES, false)?;
    write_run_files(staged.dir(), outcome, dim)
        .map_err(|e| folder::FolderError::Io(format!("{}: {e}", dir.display())))?;
    staged.commit()
}

/// Writes summary.json, energy.csv and trajectory.csv into the existing folder `dir`.
pub fn write_run_files(dir: &Path, outcome: &Outcome, dim: usize) -> io::Result<()> {
    write_summary(&dir.join("summary.json"), outcome)?;
    write_energy(&dir.join("energy.csv"), outcome)?;
    write_trajectory(&dir.join("trajectory.csv"), outcome, dim)
}

/// summary.json
pub fn write_summary(path: &Path, outcome: &Outcome) -> io::Result<()> {
    let text = serde_json::to_string_pretty(&outcome.summary).map_err(io::Error::other)?;
    fs::write(path, text + "\n")
}

/// energy.csv: `t,kinetic,potential,total`, one column per potential term, then momenta.
pub fn write_energy(path: &Path, outcome: &Outcome) -> io::Result<()> {
    let rec = &outcome.record;
    let mut w = csv::Writer::from_path(path)?;
    let mut header: Vec<String> = ["t", "kinetic", "potential", "total"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    header.extend(rec.terms.iter().cloned());
    header.extend(["px", "py", "pz", "lx", "ly", "lz"].iter().map(|s| s.to_string()));
    if rec.constraint_columns {
        header.extend(
            ["constraint_violation", "constraint_velocity", "constraint_force"]
                .iter()
                .map(|s| s.to_string()),
        );
    }
    w.write_record(&header)?;
    let width = rec.energy_width();
    for row in rec.energy.chunks(width) {
        w.write_record(row.iter().map(|v| v.to_string()))?;
    }
    w.flush()
}

/// trajectory.csv: `t,particle,x,y,z,vx,vy,vz`, one row per particle per recorded step.
pub fn write_trajectory(path: &Path, outcome: &Outcome, dim: usize) -> io::Result<()> {
    let rec = &outcome.record;
    let file = fs::File::create(path)?;
    let mut w = io::BufWriter::new(file);
    writeln!(w, "t,particle,x,y,z,vx,vy,vz")?;
    let nx = outcome.state.x.len();
    let nv = outcome.state.v.len();
    let n = nx / dim;
    let pc = ParticleCoords::new(dim);
    for (r, t) in rec.times.iter().enumerate() {
        let x = &rec.x[r * nx..(r + 1) * nx];
        let v = &rec.v[r * nv..(r + 1) * nv];
        for p in 0..n {
            let (px, pv) = (&x[pc.x(p)], &v[pc.v(p)]);
            let z = if dim == 3 { px[2] } else { 0.0 };
            let vz = if dim == 3 { pv[2] } else { 0.0 };
            writeln!(w, "{t},{p},{},{},{z},{},{},{vz}", px[0], px[1], pv[0], pv[1])?;
        }
    }
    w.flush()
}
