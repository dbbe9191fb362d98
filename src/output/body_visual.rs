//! The pictures and frame files of a run with rigid bodies: each recorded state becomes the
//! particles' positions followed by the vertices of every body's mesh ([`super::body_mesh`],
//! placed at the body's state), and the topology gains each mesh's triangles (offset past the
//! particles), so `--image`, `--gif` and `--frames obj|vtk` draw boxes, spheres, cylinders, mesh
//! bodies, rectangles and disks as shaded triangles (pictures) and faces (OBJ `f`, VTK polygons),
//! through the same writers as the particles. 2D bodies lie in the plane z = 0 (dropped in 2D).
//! Without this, a body's 7 (or 3) coordinates would be drawn as points.

use super::body_mesh::{shape_mesh, world_mesh, TriMesh};
use super::obj::Topology;
use crate::rigid::Body;
use crate::run::Record;
use crate::state::Layout;

/// Segments of the round shapes' meshes in pictures and frames.
pub const SEGMENTS: usize = 16;

/// Every frame of `rec` as points (particles, then body-mesh vertices, `dim` coordinates each),
/// and `topo` with the meshes' triangles; `None` without bodies.
pub fn with_bodies(
    rec: &Record,
    layout: &Layout,
    bodies: &[Body],
    topo: &Topology,
) -> Option<(Vec<f64>, Topology)> {
    if bodies.is_empty() || rec.times.is_empty() {
        return None;
    }
    let (dim, nx) = (layout.dim, layout.nx());
    let np = (0..layout.n_bodies())
        .filter(|&b| layout.kind(b) == crate::state::BodyKind::Particle)
        .count();
    let local: Vec<TriMesh> = bodies.iter().map(|b| shape_mesh(&b.shape, SEGMENTS)).collect();
    let mut out = topo.clone();
    let mut offset = np;
    for m in &local {
        out.triangles.extend(
            m.triangles
                .iter()
                .map(|t| [t[0] + offset, t[1] + offset, t[2] + offset]),
        );
        offset += m.vertices.len();
    }
    let frames = rec.x.len() / nx;
    let mut x = Vec::with_capacity(frames * offset * dim);
    let mut placed = TriMesh::default();
    for r in 0..frames {
        let xr = &rec.x[r * nx..(r + 1) * nx];
        x.extend_from_slice(&xr[..np * dim]);
        for (b, m) in bodies.iter().zip(&local) {
            world_mesh(b, layout, xr, m, &mut placed);
            for p in &placed.vertices {
                x.extend_from_slice(&p[..dim]);
            }
        }
    }
    Some((x, out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::image::{render, RenderOptions, View};
    use crate::rigid::inertia::{BodyShape, MassProperties};

    /// One particle and a box body over two frames: 1 + 8 points a frame, the box's 12
    /// triangles after the spring's topology, the corners where the box is; the picture of the
    /// box covers many more pixels than the particle alone.
    #[test]
    fn a_box_becomes_eight_points_and_twelve_triangles() {
        let mut l = Layout::particles(3, vec![false]);
        l.push_rigid(false);
        let body = Body {
            index: 1,
            shape: BodyShape::Box {
                size: [1.0, 1.0, 1.0],
            },
            props: MassProperties {
                mass: 1.0,
                centre: [0.0; 3],
                moments: [1.0; 3],
                axes: nalgebra::UnitQuaternion::identity(),
            },
        };
        let frame = [3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let rec = Record {
            times: vec![0.0, 1.0],
            x: [frame, frame].concat(),
            ..Default::default()
        };
        let topo = Topology::default();
        let (x, t) = with_bodies(&rec, &l, &[body], &topo).expect("bodies");
        assert_eq!(x.len(), 2 * 9 * 3);
        assert_eq!(t.triangles.len(), 12);
        assert!(t.triangles.iter().flatten().all(|&i| (1..9).contains(&i)));
        assert_eq!(&x[..3], &[3.0, 0.0, 0.0]);
        assert_eq!(&x[3 * 8..3 * 9], &[0.5, 0.5, 0.5]);
        let opts = RenderOptions::new(200, 100, View::XZ);
        let with = render(&x[..27], 3, &t, &opts).count_unlike(opts.background);
        let alone = render(&x[..27], 3, &topo, &opts).count_unlike(opts.background);
        assert!(with > alone + 1000, "{with} against {alone}");
    }
}
