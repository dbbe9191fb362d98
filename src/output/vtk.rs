//! Frames of a run as legacy VTK polydata files (`.vtk`, ASCII, version 3.0) for ParaView.
//!
//! Each file holds: the frame's time as field data `TIME`; the particles as `POINTS`; one
//! `VERTICES` cell per particle (so the particles show without a glyph filter); the springs as
//! `LINES` (2-point cells); the triangles as `POLYGONS` (3-point cells); and, when the frames carry
//! velocities, `POINT_DATA` with the vectors `velocity` and the scalars `speed`. ParaView opens the
//! numbered files `{prefix}_00000.vtk, ...` as one time series.
//!
//! Scenes with emitters ([`write_vtk_cloud`]) write the particles alive in the frame only (a point
//! cloud whose size changes from frame to frame), with the point data `id` (the particle's id,
//! never reused: ParaView's "Temporal Particles To Pathlines" follows it) and `age` (the age
//! fraction of `crate::output::age`; -1 for the scene's own particles) besides `velocity` and
//! `speed`; the springs and triangles, which name the scene's own particles only, are renumbered.

use super::obj::{check_topology, point3, write_sequence, Frames, Topology};
use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Writes one VTK frame at time `t`: positions `x` (`dim` per particle), velocities `v` if given.
pub fn write_vtk(
    path: &Path,
    t: f64,
    x: &[f64],
    v: Option<&[f64]>,
    dim: usize,
    topo: &Topology,
) -> io::Result<()> {
    let n = x.len() / dim;
    check_topology(topo, n)?;
    let mut w = BufWriter::new(fs::File::create(path)?);
    writeln!(w, "# vtk DataFile Version 3.0")?;
    writeln!(w, "stiffbench frame t = {t} s")?;
    writeln!(w, "ASCII")?;
    writeln!(w, "DATASET POLYDATA")?;
    writeln!(w, "FIELD FieldData 1")?;
    writeln!(w, "TIME 1 1 double")?;
    writeln!(w, "{t}")?;
    writeln!(w, "POINTS {n} double")?;
    for p in 0..n {
        let q = point3(x, dim, p);
        writeln!(w, "{} {} {}", q[0], q[1], q[2])?;
    }
    if n > 0 {
        writeln!(w, "VERTICES {} {}", n, 2 * n)?;
        for p in 0..n {
            writeln!(w, "1 {p}")?;
        }
    }
    if !topo.lines.is_empty() {
        writeln!(w, "LINES {} {}", topo.lines.len(), 3 * topo.lines.len())?;
        for l in &topo.lines {
            writeln!(w, "2 {} {}", l[0], l[1])?;
        }
    }
    if !topo.triangles.is_empty() {
        writeln!(
            w,
            "POLYGONS {} {}",
            topo.triangles.len(),
            4 * topo.triangles.len()
        )?;
        for t in &topo.triangles {
            writeln!(w, "3 {} {} {}", t[0], t[1], t[2])?;
        }
    }
    if let Some(v) = v {
        writeln!(w, "POINT_DATA {n}")?;
        writeln!(w, "VECTORS velocity double")?;
        for p in 0..n {
            let q = point3(v, dim, p);
            writeln!(w, "{} {} {}", q[0], q[1], q[2])?;
        }
        writeln!(w, "SCALARS speed double 1")?;
        writeln!(w, "LOOKUP_TABLE default")?;
        for p in 0..n {
            let q = point3(v, dim, p);
            writeln!(w, "{}", (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt())?;
        }
    }
    w.flush()
}

/// Writes the frames `0, every, 2 every, ...` (at most `max`, 0 for all) into `dir` (created if
/// needed) as `{prefix}_00000.vtk`, `{prefix}_00001.vtk`, ... and returns their paths.
pub fn write_vtk_sequence(
    dir: &Path,
    prefix: &str,
    frames: &Frames,
    topo: &Topology,
    every: usize,
    max: usize,
) -> io::Result<Vec<PathBuf>> {
    write_sequence(dir, prefix, "vtk", frames, every, max, |path, r| {
        if let (Some(ages), Some(ids)) = (frames.ages(r), frames.ids(r)) {
            return write_vtk_cloud(path, frames, r, (ages, ids), topo);
        }
        write_vtk(
            path,
            frames.times[r],
            frames.frame(r),
            frames.velocity(r),
            frames.dim,
            topo,
        )
    })
}

/// One frame `r` of a scene with emitters: the particles alive in it (age fraction not NaN), in
/// index order, with their `id` and `age` (see the module documentation).
pub fn write_vtk_cloud(
    path: &Path,
    frames: &Frames,
    r: usize,
    (ages, ids): (&[f32], &[u64]),
    topo: &Topology,
) -> io::Result<()> {
    let (dim, x, t) = (frames.dim, frames.frame(r), frames.times[r]);
    let n_all = x.len() / dim;
    check_topology(topo, n_all)?;
    let alive: Vec<usize> = (0..n_all).filter(|&p| !ages[p].is_nan()).collect();
    let mut index = vec![usize::MAX; n_all];
    for (q, &p) in alive.iter().enumerate() {
        index[p] = q;
    }
    let n = alive.len();
    let mut w = BufWriter::new(fs::File::create(path)?);
    writeln!(w, "# vtk DataFile Version 3.0")?;
    writeln!(w, "stiffbench frame t = {t} s ({n} particles alive)")?;
    writeln!(
        w,
        "ASCII\nDATASET POLYDATA\nFIELD FieldData 1\nTIME 1 1 double\n{t}"
    )?;
    writeln!(w, "POINTS {n} double")?;
    for &p in &alive {
        let q = point3(x, dim, p);
        writeln!(w, "{} {} {}", q[0], q[1], q[2])?;
    }
    if n > 0 {
        writeln!(w, "VERTICES {} {}", n, 2 * n)?;
        for q in 0..n {
            writeln!(w, "1 {q}")?;
        }
    }
    let lines: Vec<[usize; 2]> = topo
        .lines
        .iter()
        .filter(|l| l.iter().all(|&p| index[p] != usize::MAX))
        .map(|l| [index[l[0]], index[l[1]]])
        .collect();
    if !lines.is_empty() {
        writeln!(w, "LINES {} {}", lines.len(), 3 * lines.len())?;
        for l in &lines {
            writeln!(w, "2 {} {}", l[0], l[1])?;
        }
    }
    let tris: Vec<[usize; 3]> = topo
        .triangles
        .iter()
        .filter(|t| t.iter().all(|&p| index[p] != usize::MAX))
        .map(|t| [index[t[0]], index[t[1]], index[t[2]]])
        .collect();
    if !tris.is_empty() {
        writeln!(w, "POLYGONS {} {}", tris.len(), 4 * tris.len())?;
        for t in &tris {
            writeln!(w, "3 {} {} {}", t[0], t[1], t[2])?;
        }
    }
    cloud_point_data(&mut w, frames, r, &alive, (ages, ids))?;
    w.flush()
}

/// The point data of [`write_vtk_cloud`]: `id`, `age`, and `velocity`, `speed` when known.
fn cloud_point_data(
    w: &mut impl Write,
    frames: &Frames,
    r: usize,
    alive: &[usize],
    (ages, ids): (&[f32], &[u64]),
) -> io::Result<()> {
    if alive.is_empty() {
        return Ok(());
    }
    writeln!(w, "POINT_DATA {}", alive.len())?;
    writeln!(w, "SCALARS id unsigned_long 1\nLOOKUP_TABLE default")?;
    for &p in alive {
        writeln!(w, "{}", ids[p])?;
    }
    writeln!(w, "SCALARS age float 1\nLOOKUP_TABLE default")?;
    for &p in alive {
        writeln!(w, "{}", ages[p])?;
    }
    if let Some(v) = frames.velocity(r) {
        writeln!(w, "VECTORS velocity double")?;
        for &p in alive {
            let q = point3(v, frames.dim, p);
            writeln!(w, "{} {} {}", q[0], q[1], q[2])?;
        }
        writeln!(w, "SCALARS speed double 1\nLOOKUP_TABLE default")?;
        for &p in alive {
            let q = point3(v, frames.dim, p);
            writeln!(w, "{}", (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt())?;
        }
    }
    Ok(())
}

/// Writes a ParaView collection (`.pvd`, VTKFile type `Collection`) at `path` listing `files`
/// (paths relative to the `.pvd`'s folder) with their `times` (s), so that ParaView opens them
/// as one time series with the run's times (not the frame numbers).
pub fn write_pvd(path: &Path, times: &[f64], files: &[String]) -> io::Result<()> {
    let mut w = BufWriter::new(fs::File::create(path)?);
    writeln!(w, "<?xml version=\"1.0\"?>")?;
    writeln!(
        w,
        "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">"
    )?;
    writeln!(w, "  <Collection>")?;
    for (t, f) in times.iter().zip(files) {
        let f = f
            .replace('&', "&amp;")
            .replace('"', "&quot;")
            .replace('<', "&lt;");
        writeln!(
            w,
            "    <DataSet timestep=\"{t}\" group=\"\" part=\"0\" file=\"{f}\"/>"
        )?;
    }
    writeln!(w, "  </Collection>")?;
    writeln!(w, "</VTKFile>")?;
    w.flush()
}

/// [`write_vtk_sequence`], then `{prefix}.pvd` beside the frames ([`write_pvd`]). Returns the
/// frames' paths (the index not among them).
pub fn write_vtk_series(
    dir: &Path,
    prefix: &str,
    frames: &Frames,
    topo: &Topology,
    every: usize,
    max: usize,
) -> io::Result<Vec<PathBuf>> {
    let paths = write_vtk_sequence(dir, prefix, frames, topo, every, max)?;
    let times: Vec<f64> = frames
        .selection(every, max)
        .into_iter()
        .map(|r| frames.times[r])
        .collect();
    let names: Vec<String> = paths
        .iter()
        .map(|p| {
            p.file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned())
        })
        .collect();
    write_pvd(&dir.join(format!("{prefix}.pvd")), &times, &names)?;
    Ok(paths)
}
