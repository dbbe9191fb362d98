//! The recorded states of a run as arrays: `(T, N, 3)` positions and velocities of the particles
//! and the `(T,)` times, for numpy (`--trajectory npy` writes them as x.npy, v.npy and t.npy; the
//! Python package hands them over in memory).
//!
//! A record holds, per recorded step, the whole state vector `x` (`layout.nx()` numbers) and `v`
//! (`layout.nv()`): the particles come first, `dim` numbers each ([`crate::state::Layout`]),
//! bodies of other kinds after them. [`particle_frames`] keeps the particles' coordinates, padded
//! to three (in 2D `z = vz = 0`, as trajectory.csv). When the state holds 3D particles only, the
//! record already is that array, and [`into_particle_frames`] moves it without a copy.
//!
//! The files are written by the npyz crate (format version 1.0, little-endian float64, C order).

use crate::run::Record;
use crate::state::{BodyKind, Layout};
use npyz::WriterBuilder;
use std::fs;
use std::io::{self, BufWriter};
use std::path::Path;

/// A run's particle states as `(T, N, 3)` arrays, row-major, and their times.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParticleFrames {
    /// recorded times (s), `T` of them
    pub t: Vec<f64>,
    /// positions (m), `T * N * 3`
    pub x: Vec<f64>,
    /// velocities (m/s), `T * N * 3`
    pub v: Vec<f64>,
    /// number of particles `N`
    pub n: usize,
}

/// The number of particles of `layout` (they come first).
pub fn particle_count(layout: &Layout) -> usize {
    (0..layout.n_bodies())
        .take_while(|&b| layout.kind(b) == BodyKind::Particle)
        .count()
}

/// The particle part of `states` (records of `stride` numbers, `dim` per particle first), padded
/// to three numbers per particle.
fn gather(states: &[f64], stride: usize, n: usize, dim: usize) -> Vec<f64> {
    if stride == 0 {
        return Vec::new();
    }
    let records = states.len() / stride;
    let mut out = vec![0.0; records * n * 3];
    for (r, s) in states.chunks_exact(stride).enumerate() {
        for p in 0..n {
            let o = (r * n + p) * 3;
            out[o..o + dim].copy_from_slice(&s[p * dim..p * dim + dim]);
        }
    }
    out
}

/// The particle states of `rec` (a run on `layout`), copied.
pub fn particle_frames(rec: &Record, layout: &Layout) -> ParticleFrames {
    let n = particle_count(layout);
    ParticleFrames {
        t: rec.times.clone(),
        x: gather(&rec.x, layout.nx(), n, layout.dim),
        v: gather(&rec.v, layout.nv(), n, layout.dim),
        n,
    }
}

/// The particle states of `rec`, moved out of it when the state is 3D particles only (no copy),
/// copied otherwise.
pub fn into_particle_frames(rec: &mut Record, layout: &Layout) -> ParticleFrames {
    let n = particle_count(layout);
    if layout.dim == 3 && layout.nx() == 3 * n && layout.nv() == 3 * n {
        ParticleFrames {
            t: std::mem::take(&mut rec.times),
            x: std::mem::take(&mut rec.x),
            v: std::mem::take(&mut rec.v),
            n,
        }
    } else {
        particle_frames(rec, layout)
    }
}

/// Writes `data` as a float64 array of `shape` to `path`.
pub fn write_array(path: &Path, shape: &[u64], data: &[f64]) -> io::Result<()> {
    let file = BufWriter::new(fs::File::create(path)?);
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(file)
        .begin_nd()?;
    w.extend(data.iter().copied())?;
    w.finish()
}

/// Writes x.npy and v.npy (`(T, N, 3)`) and t.npy (`(T,)`) of `rec` into `dir`.
pub fn write_trajectory_npy(dir: &Path, rec: &Record, layout: &Layout) -> io::Result<()> {
    let f = particle_frames(rec, layout);
    let shape = [f.t.len() as u64, f.n as u64, 3];
    write_array(&dir.join("x.npy"), &shape, &f.x)?;
    write_array(&dir.join("v.npy"), &shape, &f.v)?;
    write_array(&dir.join("t.npy"), &[f.t.len() as u64], &f.t)
}

/// Numbers per body per record in [`body_frames`]: `x, y, z, qw, qx, qy, qz, vx, vy, vz, wx, wy,
/// wz` (bodies.csv's columns after `t,body`).
pub const BODY_WIDTH: usize = 13;

/// The records of the rigid `bodies` (2D and 3D) as `(T, B, 13)` values, with the row count `B`
/// (`None` without bodies): each body's row is its bodies.csv row ([`crate::rigid::Body::row`]:
/// the centre, the orientation of the body's own frame, the centre velocity and the angular
/// velocity in world axes; a 2D body as a turn about z), where the Python package's `bodies` come
/// from.
pub fn body_frames(
    rec: &Record,
    layout: &Layout,
    bodies: &[crate::rigid::Body],
) -> Option<(Vec<f64>, usize)> {
    if bodies.is_empty() || layout.nx() == 0 || layout.nv() == 0 {
        return None;
    }
    let records = rec.times.len();
    let mut out = Vec::with_capacity(records * bodies.len() * BODY_WIDTH);
    for r in 0..records {
        let x = &rec.x[r * layout.nx()..(r + 1) * layout.nx()];
        let v = &rec.v[r * layout.nv()..(r + 1) * layout.nv()];
        for b in bodies {
            out.extend_from_slice(&b.row(layout, x, v));
        }
    }
    Some((out, bodies.len()))
}
