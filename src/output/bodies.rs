//! bodies.csv: `t,body,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz`, one row per rigid body per recorded
//! step (the orientation of the body's shape frame; the WORLD-frame angular velocity; in 2D the
//! rotation is about z and `z`, `vz`, `wx`, `wy` are 0).

use crate::rigid::Body;
use crate::run::Outcome;
use crate::state::Layout;
use std::io::{self, Write};
use std::path::Path;

/// The header of bodies.csv (contract).
pub const HEADER: &str = "t,body,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz";

/// Writes bodies.csv for the `bodies` of `layout` from the run's records.
pub fn write_bodies(path: &Path, outcome: &Outcome, layout: &Layout, bodies: &[Body]) -> io::Result<()> {
    let rec = &outcome.record;
    let mut w = io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "{HEADER}")?;
    let (nx, nv) = (layout.nx(), layout.nv());
    for (r, t) in rec.times.iter().enumerate() {
        let x = &rec.x[r * nx..(r + 1) * nx];
        let v = &rec.v[r * nv..(r + 1) * nv];
        for (i, b) in bodies.iter().enumerate() {
            write!(w, "{t},{i}")?;
            for c in b.row(layout, x, v) {
                write!(w, ",{c}")?;
            }
            writeln!(w)?;
        }
    }
    w.flush()
}

/// Rewrites trajectory.csv with the particles only (the first `n` bodies of the layout), for a
/// run whose layout also holds rigid bodies.
pub fn write_particles(path: &Path, outcome: &Outcome, layout: &Layout, n: usize) -> io::Result<()> {
    let rec = &outcome.record;
    let dim = layout.dim;
    let mut w = io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "t,particle,x,y,z,vx,vy,vz")?;
    let (nx, nv) = (layout.nx(), layout.nv());
    let pc = layout.particle_coords();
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
