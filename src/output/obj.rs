//! Frames of a run as a sequence of Wavefront OBJ files (one per frame), for Blender or ParaView.
//!
//! Each file holds the particles as vertices (`v x y z`, z = 0 in 2D), the springs as line
//! elements (`l a b`) and the triangles as faces (`f a b c`), 1-based. Blender imports the sequence
//! with a mesh-sequence add-on; ParaView opens `frame_*.obj` as a group of files.
//!
//! [`Topology`] (what to draw) and [`Frames`] (the positions of recorded states) are shared with
//! [`super::vtk`] and [`super::image`].

use crate::run::Record;
use crate::state::ParticleCoords;
use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// What to draw between the particles: line segments (springs) and triangles, as particle indices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Topology {
    /// segments (springs)
    pub lines: Vec<[usize; 2]>,
    /// triangles
    pub triangles: Vec<[usize; 3]>,
}

/// Positions of recorded states: `times.len()` frames of `x.len() / times.len()` coordinates each,
/// particle `p` of frame `r` at `ParticleCoords::new(dim).x(p)` of the frame's `x[r*nx ..]`;
/// velocities are optional.
#[derive(Clone, Copy, Debug)]
pub struct Frames<'a> {
    /// spatial dimension, 2 or 3
    pub dim: usize,
    /// time of each frame (s)
    pub times: &'a [f64],
    /// positions, frame after frame
    pub x: &'a [f64],
    /// velocities, frame after frame (same length as `x`), when known
    pub v: Option<&'a [f64]>,
    /// scenes with emitters: each particle's age fraction, frame after frame (one per particle;
    /// NaN: an empty slot, negative: not aged; `crate::output::age`)
    pub ages: Option<&'a [f32]>,
    /// scenes with emitters: each particle's id, frame after frame (`u64::MAX`: an empty slot)
    pub ids: Option<&'a [u64]>,
}

impl<'a> Frames<'a> {
    /// The recorded states of a run (`Outcome.record`; the run must have recorded its trajectory).
    pub fn from_record(rec: &'a Record, dim: usize) -> Self {
        let v = if rec.v.len() == rec.x.len() && !rec.v.is_empty() {
            Some(rec.v.as_slice())
        } else {
            None
        };
        let per_frame = |len: usize| {
            let n = rec.x.len().checked_div(dim).unwrap_or(0);
            !rec.times.is_empty() && len > 0 && len == n
        };
        Frames {
            dim,
            times: &rec.times,
            x: &rec.x,
            v,
            ages: per_frame(rec.ages.len()).then_some(rec.ages.as_slice()),
            ids: per_frame(rec.ids.len()).then_some(rec.ids.as_slice()),
        }
    }
    /// A single frame at time `t`.
    pub fn single(dim: usize, t: &'a [f64; 1], x: &'a [f64]) -> Self {
        Frames {
            dim,
            times: t,
            x,
            v: None,
            ages: None,
            ids: None,
        }
    }
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.times.len()
    }
    /// True when there are no frames.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }
    /// Coordinates per frame.
    pub fn nx(&self) -> usize {
        if self.times.is_empty() {
            0
        } else {
            self.x.len() / self.times.len()
        }
    }
    /// Number of particles (all coordinates of a frame are taken as particles).
    pub fn n_particles(&self) -> usize {
        self.nx() / self.dim
    }
    /// Positions of frame `r`.
    pub fn frame(&self, r: usize) -> &'a [f64] {
        let nx = self.nx();
        &self.x[r * nx..(r + 1) * nx]
    }
    /// Velocities of frame `r`, when known.
    pub fn velocity(&self, r: usize) -> Option<&'a [f64]> {
        let nx = self.nx();
        self.v.map(|v| &v[r * nx..(r + 1) * nx])
    }
    /// Age fractions of frame `r` (scenes with emitters).
    pub fn ages(&self, r: usize) -> Option<&'a [f32]> {
        let n = self.n_particles();
        self.ages.map(|a| &a[r * n..(r + 1) * n])
    }
    /// Particle ids of frame `r` (scenes with emitters).
    pub fn ids(&self, r: usize) -> Option<&'a [u64]> {
        let n = self.n_particles();
        self.ids.map(|a| &a[r * n..(r + 1) * n])
    }
    /// Particle `p` of frame `r` as a 3-vector (z = 0 in 2D).
    pub fn point(&self, r: usize, p: usize) -> [f64; 3] {
        point3(self.frame(r), self.dim, p)
    }
    /// The frames `0, every, 2 every, ...`, at most `max` of them (`max = 0`: no cap); the last
    /// record is not added unless it falls on the stride.
    pub fn selection(&self, every: usize, max: usize) -> Vec<usize> {
        let every = every.max(1);
        let mut out: Vec<usize> = (0..self.len()).step_by(every).collect();
        if max > 0 {
            out.truncate(max);
        }
        out
    }
}

/// Particle `p` of positions `x` as a 3-vector (z = 0 in 2D).
#[inline]
pub fn point3(x: &[f64], dim: usize, p: usize) -> [f64; 3] {
    let mut q = [0.0; 3];
    q[..dim].copy_from_slice(&x[ParticleCoords::new(dim).x(p)]);
    q
}

pub(crate) fn check_topology(topo: &Topology, n: usize) -> io::Result<()> {
    let bad = topo
        .lines
        .iter()
        .flatten()
        .chain(topo.triangles.iter().flatten())
        .find(|&&p| p >= n);
    match bad {
        Some(p) => Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("topology refers to particle {p}, but a frame has {n} particles"),
        )),
        None => Ok(()),
    }
}

/// Writes one OBJ frame: positions `x` (`dim` per particle), the lines and faces of `topo`.
pub fn write_obj(path: &Path, x: &[f64], dim: usize, topo: &Topology, comment: &str) -> io::Result<()> {
    let n = x.len() / dim;
    check_topology(topo, n)?;
    let mut w = BufWriter::new(fs::File::create(path)?);
    writeln!(w, "# stiffbench frame: {comment}")?;
    writeln!(
        w,
        "# {} vertices, {} lines, {} faces",
        n,
        topo.lines.len(),
        topo.triangles.len()
    )?;
    writeln!(w, "o stiffbench")?;
    for p in 0..n {
        let q = point3(x, dim, p);
        writeln!(w, "v {} {} {}", q[0], q[1], q[2])?;
    }
    for l in &topo.lines {
        writeln!(w, "l {} {}", l[0] + 1, l[1] + 1)?;
    }
    for t in &topo.triangles {
        writeln!(w, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1)?;
    }
    w.flush()
}

/// The file name of frame number `k` of a sequence: `{prefix}_{k:05}.{ext}`.
pub fn frame_name(prefix: &str, k: usize, ext: &str) -> String {
    format!("{prefix}_{k:05}.{ext}")
}

/// Writes the frames `0, every, 2 every, ...` (at most `max`, 0 for all) into `dir` (created if
/// needed) as `{prefix}_00000.obj`, `{prefix}_00001.obj`, ... (numbered consecutively) and returns
/// their paths.
pub fn write_obj_sequence(
    dir: &Path,
    prefix: &str,
    frames: &Frames,
    topo: &Topology,
    every: usize,
    max: usize,
) -> io::Result<Vec<PathBuf>> {
    write_sequence(dir, prefix, "obj", frames, every, max, |path, r| {
        write_obj(
            path,
            frames.frame(r),
            frames.dim,
            topo,
            &format!("record {r}, t = {} s", frames.times[r]),
        )
    })
}

/// Writes the frames `0, every, 2 every, ...` (at most `max`, 0 for all) into `dir` (created if
/// needed) as `{prefix}_00000.{ext}`, `{prefix}_00001.{ext}`, ... (numbered consecutively), record
/// `r` by `write(path, r)`, and returns their paths.
pub(crate) fn write_sequence(
    dir: &Path,
    prefix: &str,
    ext: &str,
    frames: &Frames,
    every: usize,
    max: usize,
    mut write: impl FnMut(&Path, usize) -> io::Result<()>,
) -> io::Result<Vec<PathBuf>> {
    fs::create_dir_all(dir)?;
    let mut out = Vec::new();
    for (k, r) in frames.selection(every, max).into_iter().enumerate() {
        let path = dir.join(frame_name(prefix, k, ext));
        write(&path, r)?;
        out.push(path);
    }
    Ok(out)
}
