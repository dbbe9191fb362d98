//! What the pictures and frame files of a scene draw, read off the built system: every force
//! element on two particles (springs of `[[spring]]`, and the `structural`, `shear` and `bend`
//! springs of the generators) is a line, every element on three particles (`[[area]]` triangles,
//! the Baraff-Witkin `stretch` and `cloth-shear` elements of a cloth) a triangle. Elements on one
//! particle (anchored springs, drag) or four (dihedral bends, tetrahedra) draw nothing. Each line
//! and triangle appears once, in the order of the first element naming it.

use super::obj::Topology;
use crate::state::Layout;
use crate::system::System;
use std::collections::HashSet;

/// The lines and triangles of `system`'s force elements (see the module documentation).
pub fn topology_of(system: &System) -> Topology {
    let layout = &system.layout;
    // the body that owns each velocity coordinate
    let mut owner = vec![usize::MAX; layout.nv()];
    for b in 0..layout.n_bodies() {
        for i in layout.dofs(b) {
            owner[i] = b;
        }
    }
    let mut topo = Topology::default();
    let mut lines: HashSet<[usize; 2]> = HashSet::new();
    let mut tris: HashSet<[usize; 3]> = HashSet::new();
    for force in &system.forces {
        force.jacobian_pattern(&mut |dofs: &[usize]| {
            let Some(ps) = bodies_of(dofs, &owner, layout) else {
                return;
            };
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

/// The bodies of a stencil's velocity coordinates `dofs`, one per group of a body's coordinates
/// (`owner` maps a coordinate to its body); `None` when the groups do not tile `dofs`.
fn bodies_of(dofs: &[usize], owner: &[usize], layout: &Layout) -> Option<Vec<usize>> {
    let mut bodies = Vec::new();
    let mut i = 0;
    while i < dofs.len() {
        let b = *owner.get(dofs[i]).filter(|&&b| b != usize::MAX)?;
        let n = layout.dofs(b).len();
        if n == 0 {
            return None;
        }
        bodies.push(b);
        i += n;
    }
    (i == dofs.len()).then_some(bodies)
}

/// The fixed particles of `system` (drawn highlighted).
pub fn fixed_particles(system: &System) -> Vec<usize> {
    (0..system.layout.n_bodies())
        .filter(|&b| system.layout.is_fixed(b))
        .collect()
}
