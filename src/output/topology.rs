//! What the pictures and frame files of a scene draw, read off the built system: every force
//! element on two particles (springs of `[[spring]]`, and the `structural`, `shear` and `bend`
//! springs of the generators) is a line, every element on three particles (`[[area]]` triangles,
//! the Baraff-Witkin `stretch` and `cloth-shear` elements of a cloth) a triangle. Elements on one
//! particle (anchored springs, drag) or four (dihedral bends, tetrahedra) draw nothing. Each line
//! and triangle appears once, in the order of the first element naming it.

use super::obj::Topology;
use crate::system::System;
use std::collections::HashSet;

/// The lines and triangles of `system`'s force elements (see the module documentation).
pub fn topology_of(system: &System) -> Topology {
    let dim = system.layout.dim;
    let mut topo = Topology::default();
    let mut lines: HashSet<[usize; 2]> = HashSet::new();
    let mut tris: HashSet<[usize; 3]> = HashSet::new();
    for force in &system.forces {
        force.jacobian_pattern(&mut |dofs: &[usize]| {
            if dim == 0 || !dofs.len().is_multiple_of(dim) {
                return;
            }
            // one particle per group of `dim` coordinates, each group starting at p * dim
            let ps: Vec<usize> = dofs.chunks(dim).map(|c| c[0] / dim).collect();
            match ps.len() {
                2 if ps[0] != ps[1] => {
                    let key = [ps[0].min(ps[1]), ps[0].max(ps[1])];
                    if lines.insert(key) {
                        topo.lines.push([ps[0], ps[1]]);
                    }
                }
                3 if ps[0] != ps[1] && ps[1] != ps[2] && ps[0] != ps[2] => {
                    let mut key = [ps[0], ps[1], ps[2]];
                    key.sort_unstable();
                    if tris.insert(key) {
                        topo.triangles.push([ps[0], ps[1], ps[2]]);
                    }
                }
                _ => {}
            }
        });
    }
    topo
}

/// The fixed particles of `system` (drawn highlighted).
pub fn fixed_particles(system: &System) -> Vec<usize> {
    (0..system.layout.n_bodies())
        .filter(|&b| system.layout.is_fixed(b))
        .collect()
}
