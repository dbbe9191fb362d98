//! Box-box contact geometry: the separating-axis test and the contact manifold of two oriented
//! boxes (centres `c_a`, `c_b`, unit axes `a_k`, `b_k` (the columns of `R`), half edges `h`).
//!
//! **Separating axes** (Gottschalk, Lin & Manocha 1996). For a unit axis `L`, with
//! `d = c_b - c_a`,
//! ```text
//! r_a(L) = sum_k h_a,k |L.a_k|,   r_b(L) = sum_k h_b,k |L.b_k|,
//! overlap(L) = r_a(L) + r_b(L) - |L.d|        (< 0: L separates the boxes by -overlap)
//! ```
//! on the 15 axes `a_1..a_3`, `b_1..b_3` and `a_i x b_j / |a_i x b_j|` (skipped when
//! `|a_i x b_j| < 1e-6`: parallel edges add no axis). `overlap(L) = min(h_(A-B)(L), h_(A-B)(-L))`
//! with `h_(A-B)(u) = u.(c_a - c_b) + r_a(u) + r_b(u)` the support function of the Minkowski
//! difference, whose face normals are exactly these axes: the least overlap over the 15 axes is
//! the penetration depth (the least translation that separates the boxes), and its axis the
//! normal. The normal is oriented from `a` to `b` (`n.d >= 0`). For stability the choice is biased
//! to faces: `b`'s face over `a`'s only when its overlap is smaller by more than `1e-3 min(h)`,
//! and an edge axis over the best face only when smaller by more than
//! `0.05 |overlap_face| + 1e-9 min(h)` (Box2D and ODE bias the same way). When no point of the
//! chosen axis's manifold is below `margin` (a face preferred over an edge contact: the incident
//! points fall outside the reference face), the next axis by overlap gives the manifold.
//!
//! **Manifold** of a face axis: the reference face (of the box `r` whose axis won, normal `n`
//! from `r` to the incident box `i`) and the incident face (the face of `i` most anti-parallel
//! to `n`). The incident face's 4 vertices are clipped against the reference face's 4 side planes
//! `s.(p - c_r) <= h_s` (Sutherland & Hodgman 1974), leaving at most 8 points, each one of
//! ```text
//! VertexFace: a vertex v of i under the face:       phi = n.(v - c_r) - h_n
//! EdgeSide:   an incident edge p0 p1 crossing side s:  t = (h_s - s.(p0 - c_r)) / s.(p1 - p0),
//!             p = p0 + t (p1 - p0),  t in [0, 1]:   phi = n.(p - c_r) - h_n
//! corner:     a vertex k of r over the incident face (two side planes met): kept as VertexFace
//!             with the roles swapped, phi = n_i.(k - c_i) - h_i
//! ```
//! and those with `phi < margin` are kept. An edge axis `a_i x b_j` gives one point: the support
//! edges of `a` (along `a_i`, furthest along `n`) and of `b` (along `b_j`, furthest along `-n`),
//! their closest points `p_a`, `p_b` (segments, clamped), `n = (e_a x e_b)/|e_a x e_b|`
//! oriented `n.d >= 0`, and `phi = n.(p_b - p_a)`.
//!
//! Each point is a [`BoxFeature`] (integers only), so a row can be re-evaluated at moved positions
//! (the push-out does). With the point `p` taken fixed in both boxes, the row's Jacobian is
//! `J_n = n^T (G_i,p - G_r,p)`. It is the exact derivative of `phi` for a vertex against a face
//! (the face normal turns with `r`: `d phi = n.(dv - dc_r - w_r x (v - c_r))`) and for two edges
//! whose closest points are inside both (the envelope theorem: `p_b - p_a` is along `n`, and
//! `n` is normal to both edges). An edge-side point also slides along its edge as the boxes move:
//! its exact derivative is `m^T (G_i,p - G_r,p)` with `m = n - (n.e)/(s.e) s`, `e = p1 - p0`; the
//! row keeps the contact's normal `n` (the force acts along `n`), which is exact when the
//! incident edge is parallel to the reference face (boxes resting face on face).
//!
//! Vertices are numbered by their sign bits (bit k set: `+h_k` along axis k), faces `2k` (`+a_k`)
//! and `2k + 1` (`-a_k`), edges `4k + s` (along axis k, at the signs `s` of the two other axes in
//! increasing order, bit 0 the first).

use super::collider::Pose;
use nalgebra::Vector3;

type V = Vector3<f64>;

/// An oriented box: centre, unit axes (world) and half edges.
#[derive(Clone, Copy, Debug)]
pub struct Obb {
    /// centre (world)
    pub c: V,
    /// unit axes (world), the columns of `R`
    pub axes: [V; 3],
    /// half edges along the axes
    pub h: [f64; 3],
}

/// One contact point of two boxes, by the features that make it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoxFeature {
    /// vertex `vertex` of the incident box under face `face` of the reference box (`ref_b`: the
    /// reference is box `b`)
    VertexFace {
        /// the reference (face) box is `b`
        ref_b: bool,
        /// the reference face
        face: u8,
        /// the incident vertex
        vertex: u8,
    },
    /// edge `edge` of the incident box where it crosses the side plane `side` of the reference box,
    /// against face `face`
    EdgeSide {
        /// the reference (face) box is `b`
        ref_b: bool,
        /// the reference face
        face: u8,
        /// the incident edge
        edge: u8,
        /// the reference side face crossed
        side: u8,
    },
    /// edge `ea` of `a` against edge `eb` of `b` (closest points)
    EdgeEdge {
        /// edge of `a`
        ea: u8,
        /// edge of `b`
        eb: u8,
    },
}

/// A contact point at a state: the normal points to box `b` when `toward_b` (else to `a`).
#[derive(Clone, Copy, Debug)]
pub struct BoxPoint {
    /// the normal points from `a` to `b` (else from `b` to `a`)
    pub toward_b: bool,
    /// unit normal (world)
    pub n: [f64; 3],
    /// gap (m, negative when penetrating)
    pub phi: f64,
    /// the contact point on the box the normal points to (world)
    pub p_toward: [f64; 3],
    /// the contact point on the other box (world)
    pub p_other: [f64; 3],
}

/// The separating-axis test's choice: axis `0..15`, unit normal from `a` to `b`, overlap (m).
#[derive(Clone, Copy, Debug)]
pub struct Sat {
    /// axis: `0..3` faces of `a`, `3..6` faces of `b`, `6 + 3 i + j` the edges `a_i x b_j`
    pub axis: usize,
    /// unit normal from `a` to `b`
    pub normal: [f64; 3],
    /// overlap on the axis (penetration depth; negative: separated by `-overlap`)
    pub overlap: f64,
}

/// The most points of one box-box manifold.
pub const MAX_MANIFOLD: usize = 8;

fn arr(v: &V) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn sign_bit(k: u8, bit: usize) -> f64 {
    if k >> bit & 1 == 1 {
        1.0
    } else {
        -1.0
    }
}

/// The two axes other than `k`, in increasing order.
fn others(k: usize) -> (usize, usize) {
    match k {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

impl Obb {
    /// The box of half edges `h` at `pose`.
    pub fn of(pose: &Pose, h: &[f64; 3]) -> Obb {
        let r = &pose.rot;
        Obb {
            c: V::from(pose.c),
            axes: [r.column(0).into(), r.column(1).into(), r.column(2).into()],
            h: *h,
        }
    }
    /// `r(L) = sum_k h_k |L.a_k|` (the support radius along `l`).
    pub fn radius(&self, l: &V) -> f64 {
        (0..3).map(|k| self.h[k] * l.dot(&self.axes[k]).abs()).sum()
    }
    /// Vertex `k` (sign bits) in the world.
    pub fn vertex(&self, k: u8) -> V {
        (0..3).fold(self.c, |p, j| p + self.axes[j] * (sign_bit(k, j) * self.h[j]))
    }
    /// The outward unit normal of face `f`.
    pub fn face_normal(&self, f: u8) -> V {
        let s = if f.is_multiple_of(2) { 1.0 } else { -1.0 };
        self.axes[(f / 2) as usize] * s
    }
    /// The endpoints of edge `e` (from `-h` to `+h` along its axis).
    pub fn edge(&self, e: u8) -> (V, V) {
        let k = (e / 4) as usize;
        let (o1, o2) = others(k);
        let mut v = 0u8;
        v |= (e & 1) << o1;
        v |= (e >> 1 & 1) << o2;
        (self.vertex(v), self.vertex(v | 1 << k))
    }
}

/// The edge joining vertices `v0` and `v1` (differing in one bit).
fn edge_between(v0: u8, v1: u8) -> u8 {
    let k = (v0 ^ v1).trailing_zeros() as usize;
    let (o1, o2) = others(k);
    (k as u8) * 4 + (v0 >> o1 & 1) + 2 * (v0 >> o2 & 1)
}

/// The unit axis `k` of the 15 (`None` for a degenerate edge cross product).
pub fn axis(a: &Obb, b: &Obb, k: usize) -> Option<V> {
    match k {
        0..3 => Some(a.axes[k]),
        3..6 => Some(b.axes[k - 3]),
        6..15 => {
            let l = a.axes[(k - 6) / 3].cross(&b.axes[(k - 6) % 3]);
            let n = l.norm();
            (n >= 1e-6).then(|| l / n)
        }
        _ => None,
    }
}

/// `overlap(L) = r_a(L) + r_b(L) - |L.(c_b - c_a)|`.
pub fn overlap(a: &Obb, b: &Obb, l: &V) -> f64 {
    a.radius(l) + b.radius(l) - l.dot(&(b.c - a.c)).abs()
}

fn oriented(a: &Obb, b: &Obb, k: usize, l: V) -> Sat {
    let n = if l.dot(&(b.c - a.c)) < 0.0 { -l } else { l };
    Sat {
        axis: k,
        normal: arr(&n),
        overlap: overlap(a, b, &l),
    }
}

fn least(a: &Obb, b: &Obb, axes: core::ops::Range<usize>) -> Option<Sat> {
    axes.filter_map(|k| axis(a, b, k).map(|l| oriented(a, b, k, l)))
        .min_by(|p, q| p.overlap.total_cmp(&q.overlap))
}

/// The least overlap over the 15 axes (no bias): the penetration depth and its normal.
pub fn min_overlap(a: &Obb, b: &Obb) -> Sat {
    least(a, b, 0..15).expect("face axes are never degenerate")
}

/// The separating-axis test with the bias to faces (module doc).
pub fn separating_axis(a: &Obb, b: &Obb) -> Sat {
    candidates(a, b)[0].expect("face axes")
}

/// The axes in the order of preference: the biased choice, then the others of the best face of
/// `a`, of `b` and the best edge, by increasing overlap.
fn candidates(a: &Obb, b: &Obb) -> [Option<Sat>; 3] {
    let hmin = a.h.iter().chain(&b.h).fold(f64::MAX, |m, &h| m.min(h));
    let fa = least(a, b, 0..3).expect("face axes");
    let fb = least(a, b, 3..6).expect("face axes");
    let (face, other) = if fb.overlap < fa.overlap - 1e-3 * hmin {
        (fb, fa)
    } else {
        (fa, fb)
    };
    match least(a, b, 6..15) {
        Some(e) if e.overlap < face.overlap - (0.05 * face.overlap.abs() + 1e-9 * hmin) => {
            let (p, q) = if face.overlap <= other.overlap {
                (face, other)
            } else {
                (other, face)
            };
            [Some(e), Some(p), Some(q)]
        }
        Some(e) if e.overlap < other.overlap => [Some(face), Some(e), Some(other)],
        e => [Some(face), Some(other), e],
    }
}

/// The closest points of the segments `p0 p1` and `q0 q1`.
fn closest_segments(p0: &V, p1: &V, q0: &V, q1: &V) -> (V, V) {
    let (d1, d2, r) = (p1 - p0, q1 - q0, p0 - q0);
    let (a, e, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
    let (c, b) = (d1.dot(&r), d1.dot(&d2));
    let den = a * e - b * b;
    let mut s = if den > 1e-14 * a * e {
        ((b * f - c * e) / den).clamp(0.0, 1.0)
    } else {
        0.5
    };
    let mut t = if e > 0.0 { (b * s + f) / e } else { 0.0 };
    if t < 0.0 {
        t = 0.0;
        s = if a > 0.0 { (-c / a).clamp(0.0, 1.0) } else { 0.0 };
    } else if t > 1.0 {
        t = 1.0;
        s = if a > 0.0 {
            ((b - c) / a).clamp(0.0, 1.0)
        } else {
            0.0
        };
    }
    (p0 + d1 * s, q0 + d2 * t)
}

/// The point of `feature` at the boxes' poses.
pub fn eval(a: &Obb, b: &Obb, feature: BoxFeature) -> BoxPoint {
    let pick = |ref_b: bool| if ref_b { (b, a) } else { (a, b) };
    match feature {
        BoxFeature::VertexFace { ref_b, face, vertex } => {
            let (r, i) = pick(ref_b);
            let n = r.face_normal(face);
            let p = i.vertex(vertex);
            let phi = n.dot(&(p - r.c)) - r.h[(face / 2) as usize];
            face_point(ref_b, n, phi, p)
        }
        BoxFeature::EdgeSide {
            ref_b,
            face,
            edge,
            side,
        } => {
            let (r, i) = pick(ref_b);
            let n = r.face_normal(face);
            let (p0, p1) = i.edge(edge);
            let s = r.face_normal(side);
            let den = s.dot(&(p1 - p0));
            let num = r.h[(side / 2) as usize] - s.dot(&(p0 - r.c));
            let t = if den.abs() > 1e-300 {
                (num / den).clamp(0.0, 1.0)
            } else {
                0.5
            };
            let p = p0 + (p1 - p0) * t;
            let phi = n.dot(&(p - r.c)) - r.h[(face / 2) as usize];
            face_point(ref_b, n, phi, p)
        }
        BoxFeature::EdgeEdge { ea, eb } => edge_point(a, b, ea, eb),
    }
}

fn face_point(ref_b: bool, n: V, phi: f64, p: V) -> BoxPoint {
    BoxPoint {
        toward_b: !ref_b,
        n: arr(&n),
        phi,
        p_toward: arr(&p),
        p_other: arr(&p),
    }
}

fn edge_point(a: &Obb, b: &Obb, ea: u8, eb: u8) -> BoxPoint {
    let (a0, a1) = a.edge(ea);
    let (b0, b1) = b.edge(eb);
    let (pa, pb) = closest_segments(&a0, &a1, &b0, &b1);
    let cross = (a1 - a0).cross(&(b1 - b0));
    let d = b.c - a.c;
    let l = if cross.norm() > 1e-9 * (a1 - a0).norm() * (b1 - b0).norm() {
        cross
    } else if (pb - pa).norm() > 0.0 {
        pb - pa
    } else {
        d
    };
    let mut n = l.try_normalize(0.0).unwrap_or_else(V::x);
    if n.dot(&d) < 0.0 {
        n = -n;
    }
    BoxPoint {
        toward_b: true,
        n: arr(&n),
        phi: n.dot(&(pb - pa)),
        p_toward: arr(&pb),
        p_other: arr(&pa),
    }
}

/// The points of the contact between `a` and `b` whose gap is below `margin`, written to `out`;
/// returns how many (none when an axis separates the boxes by more than `margin`).
pub fn manifold(a: &Obb, b: &Obb, margin: f64, out: &mut [BoxFeature; MAX_MANIFOLD]) -> usize {
    if min_overlap(a, b).overlap < -margin {
        return 0;
    }
    // the preferred axis; when its points all lie above `margin` (a face chosen by the bias over
    // an edge contact, whose incident points fall outside the reference face), the next
    for sat in candidates(a, b).into_iter().flatten() {
        let n = manifold_on(a, b, &sat, margin, out);
        if n > 0 {
            return n;
        }
    }
    0
}

/// The manifold of the axis `sat`.
fn manifold_on(a: &Obb, b: &Obb, sat: &Sat, margin: f64, out: &mut [BoxFeature; MAX_MANIFOLD]) -> usize {
    if sat.axis >= 6 {
        let n = V::from(sat.normal);
        let (i, j) = ((sat.axis - 6) / 3, (sat.axis - 6) % 3);
        let ea = support_edge(a, i, &n);
        let eb = support_edge(b, j, &-n);
        out[0] = BoxFeature::EdgeEdge { ea, eb };
        return (eval(a, b, out[0]).phi < margin) as usize;
    }
    let ref_b = sat.axis >= 3;
    let (r, i) = if ref_b { (b, a) } else { (a, b) };
    let ni = if ref_b {
        -V::from(sat.normal)
    } else {
        V::from(sat.normal)
    };
    let k = sat.axis % 3;
    let face = (k as u8) * 2 + (ni.dot(&r.axes[k]) < 0.0) as u8;
    let mut poly = Polygon::incident(i, &ni);
    let (o1, o2) = others(k);
    for side in [o1 * 2, o1 * 2 + 1, o2 * 2, o2 * 2 + 1] {
        poly.clip(r, face, side as u8);
    }
    let mut count = 0;
    for q in 0..poly.n {
        let f = match poly.tag[q] {
            Tag::Vert(vertex) => BoxFeature::VertexFace { ref_b, face, vertex },
            Tag::Edge(edge, side) => BoxFeature::EdgeSide {
                ref_b,
                face,
                edge,
                side,
            },
            Tag::Corner(vertex) => BoxFeature::VertexFace {
                ref_b: !ref_b,
                face: poly.face,
                vertex,
            },
        };
        if eval(a, b, f).phi < margin && count < MAX_MANIFOLD {
            out[count] = f;
            count += 1;
        }
    }
    count
}

/// The edge of `o` along axis `k` furthest along `n`.
fn support_edge(o: &Obb, k: usize, n: &V) -> u8 {
    let (o1, o2) = others(k);
    let up = |j: usize| (n.dot(&o.axes[j]) >= 0.0) as u8;
    (k as u8) * 4 + up(o1) + 2 * up(o2)
}

/// What a clipped polygon's vertex is.
#[derive(Clone, Copy, Debug)]
enum Tag {
    /// an incident vertex
    Vert(u8),
    /// an incident edge crossing a reference side
    Edge(u8, u8),
    /// a reference vertex (two sides met)
    Corner(u8),
}

/// What a clipped polygon's edge (from a vertex to the next) lies on.
#[derive(Clone, Copy, Debug)]
enum Along {
    /// an incident edge
    Edge(u8),
    /// a reference side plane
    Side(u8),
}

/// The incident face being clipped: at most 8 vertices with their tags and out-edges.
struct Polygon {
    p: [V; MAX_MANIFOLD],
    tag: [Tag; MAX_MANIFOLD],
    along: [Along; MAX_MANIFOLD],
    n: usize,
    face: u8,
}

impl Polygon {
    /// The face of `i` most anti-parallel to `n`, its vertices in a cycle.
    fn incident(i: &Obb, n: &V) -> Polygon {
        let j = (0..3)
            .max_by(|&p, &q| n.dot(&i.axes[p]).abs().total_cmp(&n.dot(&i.axes[q]).abs()))
            .unwrap_or(0);
        let up = n.dot(&i.axes[j]) < 0.0;
        let face = (j as u8) * 2 + (!up) as u8;
        let (o1, o2) = others(j);
        let base = (up as u8) << j;
        let cycle = [0u8, 1 << o1, 1 << o1 | 1 << o2, 1 << o2].map(|v| v | base);
        let mut poly = Polygon {
            p: [V::zeros(); MAX_MANIFOLD],
            tag: [Tag::Vert(0); MAX_MANIFOLD],
            along: [Along::Edge(0); MAX_MANIFOLD],
            n: 4,
            face,
        };
        for q in 0..4 {
            poly.p[q] = i.vertex(cycle[q]);
            poly.tag[q] = Tag::Vert(cycle[q]);
            poly.along[q] = Along::Edge(edge_between(cycle[q], cycle[(q + 1) % 4]));
        }
        poly
    }

    /// Keeps the part inside the side plane `side` of the reference box `r` (face `face`).
    fn clip(&mut self, r: &Obb, face: u8, side: u8) {
        let s = r.face_normal(side);
        let hs = r.h[(side / 2) as usize];
        let tol = 1e-9 * (1.0 + hs);
        let dist = |p: &V| s.dot(&(p - r.c)) - hs;
        let old = (self.p, self.tag, self.along, self.n);
        self.n = 0;
        for q in 0..old.3 {
            let (p, pn) = (old.0[q], old.0[(q + 1) % old.3]);
            let (dp, dq) = (dist(&p), dist(&pn));
            let inside = dp <= tol;
            if inside {
                self.push(p, old.1[q], old.2[q]);
            }
            if inside != (dq <= tol) {
                let t = (dp / (dp - dq)).clamp(0.0, 1.0);
                let x = p + (pn - p) * t;
                let tag = match old.2[q] {
                    Along::Edge(e) => Tag::Edge(e, side),
                    Along::Side(prev) => Tag::Corner(corner(face, prev, side)),
                };
                let along = if inside { Along::Side(side) } else { old.2[q] };
                self.push(x, tag, along);
            }
        }
    }

    fn push(&mut self, p: V, tag: Tag, along: Along) {
        if self.n < MAX_MANIFOLD {
            self.p[self.n] = p;
            self.tag[self.n] = tag;
            self.along[self.n] = along;
            self.n += 1;
        }
    }
}

/// The reference box's vertex on face `face` and the side faces `s1`, `s2`.
fn corner(face: u8, s1: u8, s2: u8) -> u8 {
    [face, s1, s2]
        .iter()
        .fold(0u8, |v, &f| v | ((f % 2 == 0) as u8) << (f / 2))
}
