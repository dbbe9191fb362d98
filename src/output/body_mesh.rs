//! Triangle meshes of rigid bodies, for pictures and frame files (issue 13: "bodies drawn in
//! PNG/GIF and as meshes in OBJ/VTK frames").
//!
//! [`shape_mesh`] gives a closed, outward-oriented triangle mesh of a shape in its own frame:
//! - box: 8 vertices, 12 triangles (exact volume);
//! - sphere: a UV sphere of `n` segments around z and `n/2` rings (`n (n/2 - 1) + 2` vertices,
//!   `2 n (n/2 - 1)` triangles), inscribed;
//! - cylinder: `n`-gon prisms along z with a centre on each cap (`2 n + 2` vertices, `4 n`
//!   triangles), inscribed;
//! - capsule: a UV sphere with an odd number of rings whose upper half is moved up and lower
//!   half down by `length / 2`, so the band between its two middle rings becomes the `n`-gon
//!   prism of the cylinder part (its volume: the sphere's plus that prism's, exactly);
//! - a mesh body: its own vertices and triangles;
//! - 2D rectangle (2 triangles) and disk (a fan of `n`), in the plane z = 0.
//!
//! [`world_mesh`] places it at a body's state: a shape-frame point `p` is at `c + R_s (p -
//! centre)`, `c` the centre of mass and `R_s = R axes^-1` the shape frame's orientation (as
//! bodies.csv writes it; 2D: the turn by `theta` about z). [`volume`] is the divergence theorem
//! `V = 1/6 sum_t a . (b x c)`, which the tests compare with the shape's volume (exact for a box,
//! the inscribed polyhedra's closed forms for the sphere and the cylinder).
//!
//! [`super::body_visual`] puts them into `--image`, `--gif` and `--frames`.

use crate::rigid::inertia::BodyShape;
use crate::rigid::Body;
use crate::state::{quaternion, BodyKind, Layout};
use std::f64::consts::PI;

/// A triangle mesh: vertices and outward triangles (vertex indices).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// vertices (m)
    pub vertices: Vec<[f64; 3]>,
    /// triangles, counter-clockwise seen from outside
    pub triangles: Vec<[usize; 3]>,
}

/// The mesh of `shape` in its own frame, round shapes with `n` segments (at least 6; even).
pub fn shape_mesh(shape: &BodyShape, n: usize) -> TriMesh {
    let n = n.max(6).div_ceil(2) * 2;
    match shape {
        BodyShape::Box { size } => box_mesh(*size),
        BodyShape::Sphere { radius } => sphere_mesh(*radius, n),
        BodyShape::Cylinder { radius, length } => cylinder_mesh(*radius, *length, n),
        BodyShape::Capsule { radius, length } => capsule_mesh(*radius, *length, n),
        BodyShape::Mesh { vertices, triangles } => TriMesh {
            vertices: vertices.clone(),
            triangles: triangles.clone(),
        },
        BodyShape::Rectangle { size } => {
            let (a, b) = (0.5 * size[0], 0.5 * size[1]);
            TriMesh {
                vertices: vec![[-a, -b, 0.0], [a, -b, 0.0], [a, b, 0.0], [-a, b, 0.0]],
                triangles: vec![[0, 1, 2], [0, 2, 3]],
            }
        }
        BodyShape::Disk { radius } => {
            let mut vertices = vec![[0.0; 3]];
            vertices.extend(ring(*radius, 0.0, n));
            let triangles = (0..n).map(|i| [0, 1 + i, 1 + (i + 1) % n]).collect();
            TriMesh { vertices, triangles }
        }
    }
}

/// `n` points on the circle of radius `r` at height `z`, counter-clockwise about +z.
fn ring(r: f64, z: f64, n: usize) -> impl Iterator<Item = [f64; 3]> {
    (0..n).map(move |i| {
        let a = 2.0 * PI * i as f64 / n as f64;
        [r * a.cos(), r * a.sin(), z]
    })
}

fn box_mesh(size: [f64; 3]) -> TriMesh {
    let h = [0.5 * size[0], 0.5 * size[1], 0.5 * size[2]];
    let vertices = (0..8)
        .map(|i| {
            let s = |k: usize| if i >> k & 1 == 1 { h[k] } else { -h[k] };
            [s(0), s(1), s(2)]
        })
        .collect();
    // vertex i has bit k set when its coordinate k is +; each face as two outward triangles
    let triangles = vec![
        [0, 2, 3],
        [0, 3, 1], // z-
        [4, 5, 7],
        [4, 7, 6], // z+
        [0, 1, 5],
        [0, 5, 4], // y-
        [2, 6, 7],
        [2, 7, 3], // y+
        [0, 4, 6],
        [0, 6, 2], // x-
        [1, 3, 7],
        [1, 7, 5], // x+
    ];
    TriMesh { vertices, triangles }
}

fn sphere_mesh(r: f64, n: usize) -> TriMesh {
    let rings = n / 2;
    let mut vertices = vec![[0.0, 0.0, -r]];
    for k in 1..rings {
        let phi = PI * k as f64 / rings as f64;
        vertices.extend(ring(r * phi.sin(), -r * phi.cos(), n));
    }
    vertices.push([0.0, 0.0, r]);
    let top = vertices.len() - 1;
    let at = |k: usize, i: usize| 1 + (k - 1) * n + i % n;
    let mut triangles = Vec::new();
    for i in 0..n {
        triangles.push([0, at(1, i + 1), at(1, i)]);
        triangles.push([top, at(rings - 1, i), at(rings - 1, i + 1)]);
        for k in 1..rings - 1 {
            triangles.push([at(k, i), at(k, i + 1), at(k + 1, i + 1)]);
            triangles.push([at(k, i), at(k + 1, i + 1), at(k + 1, i)]);
        }
    }
    TriMesh { vertices, triangles }
}

fn cylinder_mesh(r: f64, length: f64, n: usize) -> TriMesh {
    let z = 0.5 * length;
    let mut vertices: Vec<[f64; 3]> = ring(r, -z, n).chain(ring(r, z, n)).collect();
    vertices.push([0.0, 0.0, -z]);
    vertices.push([0.0, 0.0, z]);
    let (bottom, top) = (2 * n, 2 * n + 1);
    let mut triangles = Vec::new();
    for i in 0..n {
        let j = (i + 1) % n;
        triangles.push([i, j, n + j]);
        triangles.push([i, n + j, n + i]);
        triangles.push([bottom, j, i]);
        triangles.push([top, n + i, n + j]);
    }
    TriMesh { vertices, triangles }
}

/// A capsule: the UV sphere of `n` or `n + 2` segments (whichever has an odd number of rings,
/// so no ring lies on the equator), its halves moved apart by `length`.
fn capsule_mesh(r: f64, length: f64, n: usize) -> TriMesh {
    let n = if (n / 2) % 2 == 1 { n } else { n + 2 };
    let mut m = sphere_mesh(r, n);
    for p in &mut m.vertices {
        p[2] += 0.5 * length * p[2].signum();
    }
    m
}

/// The mesh's enclosed volume by the divergence theorem, `1/6 sum a . (b x c)`.
pub fn volume(m: &TriMesh) -> f64 {
    m.triangles
        .iter()
        .map(|t| {
            let (a, b, c) = (m.vertices[t[0]], m.vertices[t[1]], m.vertices[t[2]]);
            a[0] * (b[1] * c[2] - b[2] * c[1])
                + a[1] * (b[2] * c[0] - b[0] * c[2])
                + a[2] * (b[0] * c[1] - b[1] * c[0])
        })
        .sum::<f64>()
        / 6.0
}

/// Places `shape_mesh` (in `local`) at `body`'s state `x` into `out` (world vertices; the
/// triangles copied).
pub fn world_mesh(body: &Body, layout: &Layout, x: &[f64], local: &TriMesh, out: &mut TriMesh) {
    let xo = layout.positions(body.index).start;
    let c = body.props.centre;
    out.triangles.clone_from(&local.triangles);
    out.vertices.clear();
    if layout.kind(body.index) == BodyKind::Rigid2 {
        let (s, co) = x[xo + 2].sin_cos();
        out.vertices.extend(local.vertices.iter().map(|p| {
            let (px, py) = (p[0] - c[0], p[1] - c[1]);
            [x[xo] + co * px - s * py, x[xo + 1] + s * px + co * py, 0.0]
        }));
        return;
    }
    let qs = quaternion(&x[xo + 3..xo + 7]) * body.props.axes.inverse();
    out.vertices.extend(local.vertices.iter().map(|p| {
        let w = qs * nalgebra::Vector3::new(p[0] - c[0], p[1] - c[1], p[2] - c[2]);
        [x[xo] + w.x, x[xo + 1] + w.y, x[xo + 2] + w.z]
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every directed edge once and its reverse once (closed and consistently oriented).
    fn closed(m: &TriMesh) -> bool {
        let mut edges = std::collections::HashMap::new();
        for t in &m.triangles {
            for k in 0..3 {
                *edges.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        edges
            .iter()
            .all(|(&(a, b), &c)| c == 1 && edges.get(&(b, a)) == Some(&1))
    }

    /// Box, sphere and cylinder meshes are closed, outward (positive volume), have the counts of
    /// the module documentation, and their divergence-theorem volume is the box's exactly and the
    /// inscribed polyhedra's closed forms (UV sphere: the sum of its ring frusta and caps;
    /// n-gon prism `n/2 r^2 sin(2 pi/n) L`), which tend to the shapes' volumes.
    #[test]
    fn meshes_are_closed_with_the_shapes_volumes() {
        let b = shape_mesh(
            &BodyShape::Box {
                size: [1.0, 2.0, 3.0],
            },
            16,
        );
        assert_eq!((b.vertices.len(), b.triangles.len()), (8, 12));
        assert!(closed(&b));
        assert!((volume(&b) - 6.0).abs() < 1e-14, "{}", volume(&b));
        let (r, l, n) = (0.4, 1.5, 32);
        let c = shape_mesh(&BodyShape::Cylinder { radius: r, length: l }, n);
        assert_eq!((c.vertices.len(), c.triangles.len()), (2 * n + 2, 4 * n));
        assert!(closed(&c));
        let prism = 0.5 * n as f64 * r * r * (2.0 * PI / n as f64).sin() * l;
        assert!((volume(&c) - prism).abs() < 1e-13, "{} {prism}", volume(&c));
        assert!((volume(&c) / (PI * r * r * l) - 1.0).abs() < 0.007);
        let s = shape_mesh(&BodyShape::Sphere { radius: r }, n);
        assert_eq!(
            (s.vertices.len(), s.triangles.len()),
            (n * (n / 2 - 1) + 2, 2 * n * (n / 2 - 1))
        );
        assert!(closed(&s));
        // the UV sphere: between rings k and k+1 a frustum of n-gons (area n/2 r_k^2 sin(2pi/n))
        let rings = n / 2;
        let zk = |k: usize| -> (f64, f64) {
            let phi = PI * k as f64 / rings as f64;
            (-r * phi.cos(), r * phi.sin())
        };
        let area = |rad: f64| 0.5 * n as f64 * rad * rad * (2.0 * PI / n as f64).sin();
        let mut want = 0.0;
        for k in 0..rings {
            let ((z0, r0), (z1, r1)) = (zk(k), zk(k + 1));
            let (a0, a1) = (area(r0), area(r1));
            // a frustum of similar polygons: h/3 (A0 + A1 + sqrt(A0 A1))
            want += (z1 - z0) / 3.0 * (a0 + a1 + (a0 * a1).sqrt());
        }
        assert!((volume(&s) - want).abs() < 1e-13, "{} {want}", volume(&s));
        assert!((volume(&s) / (4.0 / 3.0 * PI * r.powi(3)) - 1.0).abs() < 0.02);
    }

    /// The capsule mesh is closed and encloses its sphere mesh's volume plus the prism between
    /// its two middle rings (radius `r sin(pi (rings - 1) / (2 rings))`), exactly; and tends to
    /// the capsule's volume `pi r^2 L + 4/3 pi r^3`.
    #[test]
    fn the_capsule_mesh_is_a_stretched_sphere() {
        let (r, l) = (0.02, 0.1);
        for n in [30, 32, 64] {
            let c = shape_mesh(&BodyShape::Capsule { radius: r, length: l }, n);
            assert!(closed(&c));
            let m = if (n / 2) % 2 == 1 { n } else { n + 2 };
            let s = shape_mesh(&BodyShape::Sphere { radius: r }, m);
            assert_eq!(c.vertices.len(), s.vertices.len());
            let rings = m / 2;
            let rad = r * (PI * (rings - 1) as f64 / (2.0 * rings as f64)).sin();
            let prism = 0.5 * m as f64 * rad * rad * (2.0 * PI / m as f64).sin() * l;
            let want = volume(&s) + prism;
            assert!((volume(&c) - want).abs() < 1e-15, "{} {want}", volume(&c));
            let exact = PI * r * r * l + 4.0 / 3.0 * PI * r.powi(3);
            assert!((volume(&c) / exact - 1.0).abs() < 0.03, "{}", volume(&c) / exact);
        }
    }

    /// 2D shapes: the rectangle's and the disk's triangle areas (counter-clockwise, positive)
    /// are `a b` and the inscribed n-gon's.
    #[test]
    fn flat_shapes_have_their_areas() {
        let area = |m: &TriMesh| {
            m.triangles
                .iter()
                .map(|t| {
                    let (a, b, c) = (m.vertices[t[0]], m.vertices[t[1]], m.vertices[t[2]]);
                    0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
                })
                .sum::<f64>()
        };
        let r = shape_mesh(&BodyShape::Rectangle { size: [0.4, 0.2] }, 16);
        assert!((area(&r) - 0.08).abs() < 1e-15);
        let d = shape_mesh(&BodyShape::Disk { radius: 0.5 }, 24);
        assert_eq!(d.triangles.len(), 24);
        let want = 12.0 * 0.25 * (2.0 * PI / 24.0).sin();
        assert!((area(&d) - want).abs() < 1e-14);
    }

    /// A box placed at a turned 3D state keeps its volume, its corner (+, +, +) is at `c + R h`,
    /// and a 2D rectangle turned by 90 degrees has its corner (+a, +b) at `c + (-b, a)`.
    #[test]
    fn world_meshes_follow_the_body() {
        use crate::rigid::inertia::MassProperties;
        let props = |centre| MassProperties {
            mass: 1.0,
            centre,
            moments: [1.0; 3],
            axes: nalgebra::UnitQuaternion::identity(),
        };
        let mut l = Layout::particles(3, vec![false]);
        l.push_rigid(false);
        let shape = BodyShape::Box {
            size: [1.0, 2.0, 3.0],
        };
        let body = Body {
            index: 1,
            shape: shape.clone(),
            props: props([0.0; 3]),
        };
        let q = nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(0.3, -0.7, 0.2));
        let x = [9.0, 9.0, 9.0, 1.0, 2.0, 3.0, q.w, q.i, q.j, q.k];
        let local = shape_mesh(&shape, 8);
        let mut out = TriMesh::default();
        world_mesh(&body, &l, &x, &local, &mut out);
        assert!((volume(&out) - 6.0).abs() < 1e-12);
        let corner = q * nalgebra::Vector3::new(0.5, 1.0, 1.5);
        for k in 0..3 {
            assert!((out.vertices[7][k] - (x[3 + k] + corner[k])).abs() < 1e-14);
        }
        let mut l2 = Layout::particles(2, vec![]);
        l2.push_rigid(false);
        let rect = BodyShape::Rectangle { size: [0.4, 0.2] };
        let body = Body {
            index: 0,
            shape: rect.clone(),
            props: props([0.0; 3]),
        };
        world_mesh(&body, &l2, &[1.0, 2.0, 0.5 * PI], &shape_mesh(&rect, 8), &mut out);
        let p = out.vertices[2];
        assert!((p[0] - 0.9).abs() < 1e-14 && (p[1] - 2.2).abs() < 1e-14, "{p:?}");
    }
}
