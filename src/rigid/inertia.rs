//! Mass properties of rigid shapes with uniform density: mass, centre of mass and the principal
//! moments and axes of the inertia tensor about the centre.
//!
//! Closed forms (full edge lengths `a, b, c`; radius `r`; cylinder length `L` along the body z):
//! ```text
//! box       V = a b c            I = m/12 (b^2 + c^2, a^2 + c^2, a^2 + b^2)
//! sphere    V = 4/3 pi r^3       I = 2/5 m r^2 (each axis)
//! cylinder  V = pi r^2 L         I = (m (3 r^2 + L^2)/12, same, m r^2 / 2)
//! rectangle A = a b (2D)         I = m (a^2 + b^2)/12 = 1/3 m (l^2 + w^2) with half-lengths l, w
//! disk      A = pi r^2 (2D)      I = 1/2 m r^2
//! ```
//! A closed triangle mesh (outward, counter-clockwise faces) by the divergence theorem: every
//! triangle `(a, b, c)` with the origin spans a tetrahedron of signed volume `V_t = a.(b x c)/6`,
//! whose first and second moments are `V_t (a + b + c)/4` and
//! `C_t = V_t/20 (a a^T + b b^T + c c^T + s s^T)`, `s = a + b + c` (Tonon 2004; the same
//! integrals as Mirtich 1996). Summed: volume `V`, centroid `c`, covariance `C` about the origin;
//! about the centroid `C_c = C - V c c^T` and the inertia tensor `I = rho (tr(C_c) 1 - C_c)`.
//! Its eigen-decomposition (nalgebra's `SymmetricEigen`) gives the principal moments and the axes.
//! Moving the reference point by `d` adds `m (|d|^2 1 - d d^T)` ([`parallel_axis`]).

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// A shape whose mass properties are known.
#[allow(missing_docs)] // the fields are named in each variant's line
#[derive(Clone, Debug, PartialEq)]
pub enum BodyShape {
    /// a box of full edge lengths `size` (m), centred, edges along the body axes
    Box { size: [f64; 3] },
    /// a ball of radius `radius` (m)
    Sphere { radius: f64 },
    /// a solid cylinder of radius `radius` and length `length` along the body z axis (m)
    Cylinder { radius: f64, length: f64 },
    /// a capsule: a cylinder of radius `radius` and length `length` along the body z axis (m),
    /// closed by two hemispheres of the same radius (tip to tip `length + 2 radius`)
    Capsule { radius: f64, length: f64 },
    /// a closed triangle mesh: vertices in its own frame (m) and outward triangles
    Mesh {
        vertices: Vec<[f64; 3]>,
        triangles: Vec<[usize; 3]>,
    },
    /// a 2D rectangle of full side lengths `size` (m)
    Rectangle { size: [f64; 2] },
    /// a 2D disk of radius `radius` (m)
    Disk { radius: f64 },
}

/// What a shape's mass properties could not be made of.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum InertiaError {
    /// the mesh encloses no positive volume (open, inside-out or flat)
    #[error("the mesh encloses no positive volume ({volume:.3e} m^3): it must be closed, with outward (counter-clockwise) faces")]
    NoVolume {
        /// the signed volume found
        volume: f64,
    },
    /// an edge is not shared by exactly two triangles of opposite orientation
    #[error(
        "the mesh is not closed: edge {a}-{b} is not shared by exactly two consistently oriented triangles"
    )]
    Open {
        /// first vertex of the edge
        a: usize,
        /// second vertex
        b: usize,
    },
    /// a triangle names a vertex that does not exist
    #[error("triangle {triangle} names vertex {vertex}, but the mesh has {count}")]
    BadIndex {
        /// the triangle
        triangle: usize,
        /// the vertex index
        vertex: usize,
        /// the number of vertices
        count: usize,
    },
}

/// The mass properties of a body: mass, centre of mass (in the shape's frame), principal moments
/// and the principal axes (`axes * v_body = v_shape`).
#[derive(Clone, Debug, PartialEq)]
pub struct MassProperties {
    /// kg
    pub mass: f64,
    /// centre of mass in the shape's own frame (m); zero for the centred primitives
    pub centre: [f64; 3],
    /// principal moments of inertia about the centre (kg m^2); 2D: only `moments[2]` (about z)
    pub moments: [f64; 3],
    /// the principal axes in the shape's frame (identity for the primitives)
    pub axes: UnitQuaternion<f64>,
}

/// The principal moments `(I_x, I_y, I_z)` of a uniform capsule of mass `m`, radius `r` and
/// cylinder length `l` along z. The cylinder takes `m_c = m l / (l + 4r/3)`, the two hemispheres
/// together `m_s = m - m_c`; each hemisphere's centre of mass is `3r/8` from its flat face, so
/// about its own centre it has `I = (m_s/2) (2/5 r^2 - (3r/8)^2)` across the axis, and the
/// parallel-axis shift by `l/2 + 3r/8` gives
/// ```text
/// I_z = m_c r^2 / 2 + 2/5 m_s r^2
/// I_x = I_y = m_c (l^2/12 + r^2/4) + m_s (2/5 r^2 + l^2/4 + 3 l r / 8)
/// ```
pub fn capsule_moments(m: f64, r: f64, l: f64) -> [f64; 3] {
    let mc = m * l / (l + 4.0 / 3.0 * r);
    let ms = m - mc;
    let side = mc * (l * l / 12.0 + r * r / 4.0) + ms * (0.4 * r * r + l * l / 4.0 + 3.0 * l * r / 8.0);
    [side, side, 0.5 * mc * r * r + 0.4 * ms * r * r]
}

impl BodyShape {
    /// Its volume (m^3; in 2D its area, m^2).
    pub fn volume(&self) -> Result<f64, InertiaError> {
        use std::f64::consts::PI;
        Ok(match self {
            BodyShape::Box { size } => size[0] * size[1] * size[2],
            BodyShape::Sphere { radius } => 4.0 / 3.0 * PI * radius.powi(3),
            BodyShape::Cylinder { radius, length } => PI * radius * radius * length,
            BodyShape::Capsule { radius, length } => PI * radius * radius * (length + 4.0 / 3.0 * radius),
            BodyShape::Mesh { vertices, triangles } => mesh_moments(vertices, triangles)?.0,
            BodyShape::Rectangle { size } => size[0] * size[1],
            BodyShape::Disk { radius } => PI * radius * radius,
        })
    }

    /// Its mass properties at mass `mass` (kg, > 0), uniform density.
    pub fn mass_properties(&self, mass: f64) -> Result<MassProperties, InertiaError> {
        let (centre, moments, axes) = match self {
            BodyShape::Box { size: [a, b, c] } => {
                let k = mass / 12.0;
                (
                    [0.0; 3],
                    [k * (b * b + c * c), k * (a * a + c * c), k * (a * a + b * b)],
                    UnitQuaternion::identity(),
                )
            }
            BodyShape::Sphere { radius } => (
                [0.0; 3],
                [0.4 * mass * radius * radius; 3],
                UnitQuaternion::identity(),
            ),
            BodyShape::Cylinder { radius, length } => {
                let side = mass * (3.0 * radius * radius + length * length) / 12.0;
                (
                    [0.0; 3],
                    [side, side, 0.5 * mass * radius * radius],
                    UnitQuaternion::identity(),
                )
            }
            BodyShape::Capsule { radius, length } => (
                [0.0; 3],
                capsule_moments(mass, *radius, *length),
                UnitQuaternion::identity(),
            ),
            BodyShape::Rectangle { size: [a, b] } => (
                [0.0; 3],
                [0.0, 0.0, mass * (a * a + b * b) / 12.0],
                UnitQuaternion::identity(),
            ),
            BodyShape::Disk { radius } => (
                [0.0; 3],
                [0.0, 0.0, 0.5 * mass * radius * radius],
                UnitQuaternion::identity(),
            ),
            BodyShape::Mesh { vertices, triangles } => return mesh_properties(vertices, triangles, mass),
        };
        Ok(MassProperties {
            mass,
            centre,
            moments,
            axes,
        })
    }
}

/// Volume, first moment `V c` and covariance `C` about the origin of a closed mesh.
fn mesh_moments(
    vertices: &[[f64; 3]],
    triangles: &[[usize; 3]],
) -> Result<(f64, Vector3<f64>, Matrix3<f64>), InertiaError> {
    let (mut vol, mut first, mut cov) = (0.0, Vector3::zeros(), Matrix3::zeros());
    for (t, tri) in triangles.iter().enumerate() {
        let mut p = [Vector3::zeros(); 3];
        for (k, &i) in tri.iter().enumerate() {
            let q = vertices.get(i).ok_or(InertiaError::BadIndex {
                triangle: t,
                vertex: i,
                count: vertices.len(),
            })?;
            p[k] = Vector3::from(*q);
        }
        let [a, b, c] = p;
        let vt = a.dot(&b.cross(&c)) / 6.0;
        let s = a + b + c;
        vol += vt;
        first += s * (vt / 4.0);
        cov += (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose()) * (vt / 20.0);
    }
    closed(triangles)?;
    if !(vol > 0.0 && vol.is_finite()) {
        return Err(InertiaError::NoVolume { volume: vol });
    }
    Ok((vol, first, cov))
}

/// Whether every directed edge `(a, b)` of the triangles appears once, and its reverse `(b, a)`
/// once: a closed, consistently oriented surface (the divergence theorem needs no less).
fn closed(triangles: &[[usize; 3]]) -> Result<(), InertiaError> {
    let mut edges = std::collections::HashMap::with_capacity(3 * triangles.len());
    for t in triangles {
        for k in 0..3 {
            *edges.entry((t[k], t[(k + 1) % 3])).or_insert(0usize) += 1;
        }
    }
    for (&(a, b), &n) in &edges {
        if n != 1 || edges.get(&(b, a)) != Some(&1) {
            return Err(InertiaError::Open { a, b });
        }
    }
    Ok(())
}

/// The inertia tensor about the origin of a closed mesh of mass `mass` (uniform density), with its
/// volume and centre of mass: the tensor before the shift to the centre.
pub fn mesh_inertia_about_origin(
    vertices: &[[f64; 3]],
    triangles: &[[usize; 3]],
    mass: f64,
) -> Result<(Matrix3<f64>, [f64; 3]), InertiaError> {
    let (vol, first, cov) = mesh_moments(vertices, triangles)?;
    let rho = mass / vol;
    Ok((inertia_of_covariance(&(cov * rho)), (first / vol).into()))
}

/// `I = tr(C) 1 - C` for a mass-weighted covariance `C = int rho r r^T dV`.
fn inertia_of_covariance(c: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::identity() * c.trace() - c
}

/// `I_d = I_c + m (|d|^2 1 - d d^T)`: the inertia about a point at `d` from the centre of mass,
/// from the inertia `I_c` about the centre (the parallel-axis theorem).
pub fn parallel_axis(i_centre: &Matrix3<f64>, mass: f64, d: &[f64; 3]) -> Matrix3<f64> {
    let d = Vector3::from(*d);
    i_centre + (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * mass
}

/// The mass properties of a closed mesh: centre, principal moments (ascending) and axes.
fn mesh_properties(
    vertices: &[[f64; 3]],
    triangles: &[[usize; 3]],
    mass: f64,
) -> Result<MassProperties, InertiaError> {
    let (vol, first, cov) = mesh_moments(vertices, triangles)?;
    let c = first / vol;
    let cov_c = (cov - c * c.transpose() * vol) * (mass / vol);
    let i = inertia_of_covariance(&cov_c);
    let (moments, axes) = principal(&i);
    Ok(MassProperties {
        mass,
        centre: c.into(),
        moments,
        axes,
    })
}

/// The principal moments (ascending) of a symmetric inertia tensor and the rotation whose columns
/// are the principal axes (a right-handed frame).
pub fn principal(i: &Matrix3<f64>) -> ([f64; 3], UnitQuaternion<f64>) {
    let eig = nalgebra::SymmetricEigen::new(*i);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let mut r = Matrix3::zeros();
    for (k, &o) in order.iter().enumerate() {
        r.set_column(k, &eig.eigenvectors.column(o));
    }
    if r.determinant() < 0.0 {
        let c = -r.column(2);
        r.set_column(2, &c);
    }
    let rot = nalgebra::Rotation3::from_matrix_unchecked(r);
    (
        order.map(|o| eig.eigenvalues[o]),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-300)
    }

    /// A closed box mesh of full edges `size`, centred at `offset` and turned by `turn`.
    pub(crate) fn box_mesh(
        size: [f64; 3],
        turn: UnitQuaternion<f64>,
        offset: [f64; 3],
    ) -> (Vec<[f64; 3]>, Vec<[usize; 3]>) {
        let mut v = Vec::new();
        for i in 0..8 {
            let p = Vector3::new(
                if i & 1 == 0 { -0.5 } else { 0.5 } * size[0],
                if i & 2 == 0 { -0.5 } else { 0.5 } * size[1],
                if i & 4 == 0 { -0.5 } else { 0.5 } * size[2],
            );
            let q = turn * p + Vector3::from(offset);
            v.push([q.x, q.y, q.z]);
        }
        // outward faces, counter-clockwise seen from outside
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let t = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        (v, t)
    }

    #[test]
    fn rectangle_and_disk_match_the_course() {
        let (l, w, m) = (0.3, 0.2, 2.5);
        let p = BodyShape::Rectangle {
            size: [2.0 * l, 2.0 * w],
        }
        .mass_properties(m)
        .unwrap();
        assert!(close(p.moments[2], m * (l * l + w * w) / 3.0, 1e-14));
        let p = BodyShape::Disk { radius: 0.4 }.mass_properties(m).unwrap();
        assert!(close(p.moments[2], 0.5 * m * 0.16, 1e-14));
        assert!(close(
            BodyShape::Disk { radius: 0.4 }.volume().unwrap(),
            std::f64::consts::PI * 0.16,
            1e-14
        ));
    }

    /// The box, sphere and cylinder closed forms against a brute-force midpoint sum over a grid
    /// of cells (an independent integration).
    #[test]
    fn primitives_match_a_grid_integration() {
        let n = 60;
        type Inside = fn([f64; 3]) -> bool;
        let shapes: [(BodyShape, [f64; 3], Inside); 3] = [
            (
                BodyShape::Box {
                    size: [0.2, 0.4, 0.6],
                },
                [0.2, 0.4, 0.6],
                |_| true,
            ),
            (BodyShape::Sphere { radius: 0.5 }, [1.0; 3], |p| {
                p[0] * p[0] + p[1] * p[1] + p[2] * p[2] <= 0.25
            }),
            (
                BodyShape::Cylinder {
                    radius: 0.3,
                    length: 1.0,
                },
                [0.6, 0.6, 1.0],
                |p| p[0] * p[0] + p[1] * p[1] <= 0.09,
            ),
        ];
        for (shape, span, inside) in shapes {
            let (mut vol, mut ii) = (0.0, [0.0; 3]);
            let dv = span.iter().product::<f64>() / (n * n * n) as f64;
            for i in 0..n {
                for j in 0..n {
                    for k in 0..n {
                        let p = [0, 1, 2]
                            .map(|a| ([i, j, k][a] as f64 + 0.5) / n as f64 * span[a] - 0.5 * span[a]);
                        if inside(p) {
                            vol += dv;
                            ii[0] += dv * (p[1] * p[1] + p[2] * p[2]);
                            ii[1] += dv * (p[0] * p[0] + p[2] * p[2]);
                            ii[2] += dv * (p[0] * p[0] + p[1] * p[1]);
                        }
                    }
                }
            }
            let v = shape.volume().unwrap();
            assert!(close(vol, v, 0.01), "{shape:?}: volume {vol} against {v}");
            let p = shape.mass_properties(v).unwrap();
            for a in 0..3 {
                assert!(
                    close(ii[a], p.moments[a], 0.015),
                    "{shape:?}: I{a} {} against {}",
                    ii[a],
                    p.moments[a]
                );
            }
        }
    }

    #[test]
    fn an_obj_box_has_the_box_inertia_turned_and_offset_too() {
        let size = [0.2, 0.5, 0.9];
        let want = BodyShape::Box { size }.mass_properties(3.0).unwrap();
        let (v, t) = box_mesh(size, UnitQuaternion::identity(), [0.0; 3]);
        let p = BodyShape::Mesh {
            vertices: v,
            triangles: t,
        }
        .mass_properties(3.0)
        .unwrap();
        // the mesh's moments ascend; the box's edges grow, so its moments descend: axis a is edge 2 - a
        for a in 0..3 {
            assert!(close(p.moments[a], want.moments[2 - a], 1e-12), "{p:?}");
        }
        let turn = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.7, 0.4));
        let (v, t) = box_mesh(size, turn, [1.0, -2.0, 0.5]);
        let shape = BodyShape::Mesh {
            vertices: v.clone(),
            triangles: t.clone(),
        };
        assert!(close(shape.volume().unwrap(), 0.09, 1e-12));
        let p = shape.mass_properties(3.0).unwrap();
        for a in 0..3 {
            assert!(close(p.moments[a], want.moments[2 - a], 1e-10), "{p:?}");
            assert!((p.centre[a] - [1.0, -2.0, 0.5][a]).abs() < 1e-12);
        }
        // the principal axes are the box's turned edges (up to sign)
        for a in 0..3 {
            let axis = p.axes * Vector3::ith(a, 1.0);
            let edge = turn * Vector3::ith(2 - a, 1.0);
            assert!((axis.dot(&edge).abs() - 1.0).abs() < 1e-10, "axis {a}");
        }
        // the parallel-axis theorem: the tensor about the origin is the centred one shifted
        let (about_origin, c) = mesh_inertia_about_origin(&v, &t, 3.0).unwrap();
        let r = p.axes.to_rotation_matrix();
        let i_c = r.matrix() * Matrix3::from_diagonal(&Vector3::from(p.moments)) * r.matrix().transpose();
        let shifted = parallel_axis(&i_c, 3.0, &c);
        assert!(
            (shifted - about_origin).norm() < 1e-12 * about_origin.norm(),
            "{shifted} against {about_origin}"
        );
        // and it changes: a real shift
        assert!((about_origin - i_c).norm() > 1.0);
    }

    #[test]
    fn an_open_or_inside_out_mesh_is_refused() {
        let (v, mut t) = box_mesh([1.0; 3], UnitQuaternion::identity(), [0.0; 3]);
        let mut inside_out = t.clone();
        inside_out.iter_mut().for_each(|tri| tri.swap(1, 2));
        assert!(matches!(
            BodyShape::Mesh {
                vertices: v.clone(),
                triangles: inside_out
            }
            .volume(),
            Err(InertiaError::NoVolume { .. })
        ));
        let mut open = t.clone();
        open.pop();
        assert!(matches!(
            BodyShape::Mesh {
                vertices: v.clone(),
                triangles: open
            }
            .volume(),
            Err(InertiaError::Open { .. })
        ));
        t.truncate(2);
        t[0][0] = 99;
        assert!(matches!(
            BodyShape::Mesh {
                vertices: v,
                triangles: t
            }
            .volume(),
            Err(InertiaError::BadIndex { vertex: 99, .. })
        ));
    }
}
