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
//! - `vtk.rs`: frames as legacy VTK polydata files, with a ParaView `.pvd` index;
//! - `npy.rs`: the particle states as `(T, N, 3)` arrays, and as x.npy, v.npy, t.npy;
//! - `image.rs`: a small software rasteriser: PNG pictures and animated GIFs of frames;
//! - `visual.rs`: the pictures and frame files of one run as the command line asks for them;
//! - `topology.rs`: [`topology_of`], the lines and triangles of a system's force elements.

pub mod age;
pub mod bodies;
pub mod body_mesh;
pub mod body_visual;
pub mod folder;
pub mod image;
pub mod npy;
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

/// How `stiffbench run` writes the recorded states (`--trajectory`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TrajectoryFormat {
    /// trajectory.csv (the default)
    #[default]
    Csv,
    /// x.npy, v.npy and t.npy (numpy's format, float64, shapes (T, N, 3), (T, N, 3), (T,))
    Npy,
    /// no trajectory file (the states are not even recorded unless a picture needs them)
    None,
}

impl TrajectoryFormat {
    /// Every format, in the order `--help` lists them.
    pub const ALL: [TrajectoryFormat; 3] = [
        TrajectoryFormat::None,
        TrajectoryFormat::Csv,
        TrajectoryFormat::Npy,
    ];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            TrajectoryFormat::Csv => "csv",
            TrajectoryFormat::Npy => "npy",
            TrajectoryFormat::None => "none",
        }
    }

    /// The files it writes into a run's folder.
    pub fn files(self) -> &'static [&'static str] {
        match self {
            TrajectoryFormat::Csv => &["trajectory.csv"],
            TrajectoryFormat::Npy => &["x.npy", "v.npy", "t.npy"],
            TrajectoryFormat::None => &[],
        }
    }
}

/// The files of a run's folder (the frames, when asked for, go into `frames/`).
pub const RUN_FILES: [&str; 4] = ["summary.json", "energy.csv", "trajectory.csv", "particles.csv"];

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
    if !outcome.record.particles.is_empty() {
        write_particles(&dir.join("particles.csv"), outcome)?;
    }
    write_trajectory(&dir.join("trajectory.csv"), outcome, dim)
}

/// particles.csv (scenes with emitters): `t,births,deaths,refused,alive,energy_born,
/// energy_removed,total_accounted`, one row per energy row; births, deaths and refused count
/// since the previous row, the energies are cumulative (J), and `total_accounted` is
/// `total - energy_born + energy_removed`, what the energy check compares with `E(0)`.
pub fn write_particles(path: &Path, outcome: &Outcome) -> io::Result<()> {
    let file = fs::File::create(path)?;
    let mut w = io::BufWriter::new(file);
    writeln!(
        w,
        "t,births,deaths,refused,alive,energy_born,energy_removed,total_accounted"
    )?;
    for (t, c, acc) in &outcome.record.particles {
        writeln!(
            w,
            "{t},{},{},{},{},{},{},{acc}",
            c.births, c.deaths, c.refused, c.alive, c.energy_born, c.energy_removed
        )?;
    }
    w.flush()
}

/// Writes summary.json, energy.csv and the trajectory in `format` (trajectory.csv; x.npy, v.npy
/// and t.npy; or nothing) into the existing folder `dir`, for a run on `layout`.
pub fn write_run_files_as(
    dir: &Path,
    outcome: &Outcome,
    layout: &crate::state::Layout,
    format: TrajectoryFormat,
) -> io::Result<()> {
    use TrajectoryFormat as F;
    write_summary(&dir.join("summary.json"), outcome)?;
    write_energy(&dir.join("energy.csv"), outcome)?;
    if !outcome.record.particles.is_empty() {
        write_particles(&dir.join("particles.csv"), outcome)?;
    }
    match format {
        F::Csv => write_trajectory(&dir.join("trajectory.csv"), outcome, layout.dim),
        F::Npy => npy::write_trajectory_npy(dir, &outcome.record, layout),
        F::None => Ok(()),
    }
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
    w.write_record(energy_columns(rec))?;
    let width = rec.energy_width();
    for row in rec.energy.chunks(width) {
        w.write_record(row.iter().map(|v| v.to_string()))?;
    }
    w.flush()
}

/// The names of the columns of `rec`'s energy rows (energy.csv's header): `t, kinetic,
/// potential, total`, one per potential term, the momenta `px .. lz`, and the constraint columns
/// when the system has constraints or contacts.
pub fn energy_columns(rec: &crate::run::Record) -> Vec<String> {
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
    header
}

/// trajectory.csv: `t,particle,x,y,z,vx,vy,vz`, one row per particle per recorded step.
pub fn write_trajectory(path: &Path, outcome: &Outcome, dim: usize) -> io::Result<()> {
    let rec = &outcome.record;
    let file = fs::File::create(path)?;
    let mut w = io::BufWriter::new(file);
    writeln!(w, "t,particle,x,y,z,vx,vy,vz")?;
    let nx = outcome.state.x.len();
    let nv = outcome.state.v.len();
    // rigid bodies (7 positions, 6 velocities) follow the particles: never read past either
    // array (main.rs rewrites the file with the particles alone when there are bodies)
    let n = (nx / dim).min(nv / dim);
    let pc = ParticleCoords::new(dim);
    // with emitters: only the particles alive at the record, by id
    let n_ids = if rec.times.is_empty() {
        0
    } else {
        rec.ids.len() / rec.times.len()
    };
    for (r, t) in rec.times.iter().enumerate() {
        let x = &rec.x[r * nx..(r + 1) * nx];
        let v = &rec.v[r * nv..(r + 1) * nv];
        let ids = &rec.ids[r * n_ids..(r + 1) * n_ids];
        for p in 0..n {
            let p_id = match ids.get(p) {
                None => p as u64,
                Some(&crate::particles::NO_ID) => continue,
                Some(&id) => id,
            };
            let (px, pv) = (&x[pc.x(p)], &v[pc.v(p)]);
            let z = if dim == 3 { px[2] } else { 0.0 };
            let vz = if dim == 3 { pv[2] } else { 0.0 };
            writeln!(w, "{t},{p_id},{},{},{z},{},{},{vz}", px[0], px[1], pv[0], pv[1])?;
        }
    }
    w.flush()
}
