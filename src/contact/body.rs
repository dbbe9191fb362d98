//! Contacts of rigid bodies: the gaps of body points to the obstacles (`[[plane]]`, spheres), as
//! rows over the bodies' velocity coordinates.
//!
//! A contact is a point `p_A` of a body (or a particle) that must stay on the free side of a
//! surface with unit normal `n` (world, from the surface towards `A`), with gap `phi`. The point
//! moves with its body's coordinates by `G = dp/dq` ([`crate::rigid::point`]), so the row's
//! normal Jacobian and the friction tangents' are
//! ```text
//! J_n = n^T (G_A - G_B)       J_t,k = t_k^T (G_A - G_B)      (G_B = 0 for an obstacle)
//! W = blockdiag(1/m, J_1^-1, J_2^-1, J_3^-1)                  (principal moments, body axes)
//! J_n W J_n^T = 1/m_A + (r_A x n).J_world,A^-1 (r_A x n)  + (the same for B)
//! ```
//! which is the denominator of the course's impulse (`1/m_s = 0` for a fixed surface).
//! Gaps to obstacles (the candidate points of [`Collider::points_towards`]):
//! ```text
//! plane n.x >= offset:   sphere  phi = n.c - r - offset             point c - r n
//!                        vertex  phi = n.p - offset                 (box, rectangle, cylinder rim)
//! outside a ball (C, R): sphere  phi = |c - C| - R - r,  n = u(c)    u(y) = (y - C)/|y - C|
//!                        vertex  phi = |p - C| - R,      n = u(p)
//! inside a ball (C, R):  sphere  phi = R - |c - C| - r,  n = -u(c)
//!                        vertex  phi = R - |p - C|,      n = -u(p)
//! ```
//! Each `J_n` is the exact derivative of its `phi` along the layout's tangent map (the sphere's
//! angular part is `n.(R (Omega x r n)) = 0`; tests/rigid_contact.rs checks by finite
//! differences). Body pairs are in `body_pair.rs`; the QP over these rows is `body_qp.rs`.

use super::row::tangents_of;
use super::{ContactRow, ContactSet, Shape, Source};
use crate::rigid::collider::{nudge, Collider, Pose};
use crate::rigid::point::{Attach, PointState};
use crate::state::{Layout, Mass, ParticleCoords};

/// The most velocity coordinates of a row (two 3D bodies).
pub const BODY_K: usize = 12;

/// The bodies that collide, and how body pairs do.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BodyContacts {
    /// (layout body, its collider), one per body that has one
    pub colliders: Vec<(usize, Collider)>,
    /// body-body and particle-body contacts are on (`[contact] bodies`)
    pub pairs: bool,
    /// restitution of body pairs
    pub restitution: f64,
    /// Coulomb friction of body pairs
    pub friction: f64,
    /// the hinges' angle limits (`body_limit.rs`)
    pub hinge_limits: Vec<super::body_limit::HingeLimit>,
}

/// The ball side of a pair: a particle (radius 0) or a round collider.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ball {
    /// a particle (its layout index)
    Particle(usize),
    /// a collider (its index in [`BodyContacts::colliders`])
    Body(usize),
}

/// Where a body row comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodySource {
    /// a particle row ([`ContactRow`]) carried into the body QP
    Particle(Source),
    /// obstacle `o`, collider `c`, candidate point `k`
    Obstacle(usize, usize, usize),
    /// a ball against collider `c` (round or cuboid)
    Pair(Ball, usize),
    /// hinge limit `i` (`body_limit.rs`), its upper side (`true`) or lower
    HingeLimit(usize, bool),
    /// the boxes of colliders `i < j`, one point of their manifold (`box_pair.rs`)
    BoxBox(usize, usize, crate::rigid::box_box::BoxFeature),
    /// capsule collider `a` against collider `b` (a capsule or a box), row `k`
    /// (`body_capsule.rs`)
    Capsule(usize, usize, usize),
}

/// One contact row over the velocity coordinates of at most two bodies.
#[derive(Clone, Copy, Debug)]
pub struct BodyRow {
    /// where it comes from
    pub source: BodySource,
    /// the layout bodies (particles or rigid bodies) it moves, and how many
    pub bodies: [usize; 2],
    /// number of bodies (1 or 2)
    pub nb: usize,
    /// their velocity coordinates, `dofs[..n]` (body 0's first)
    pub dofs: [usize; BODY_K],
    /// number of coordinates
    pub n: usize,
    /// coordinates of the first body
    pub n0: usize,
    /// `J_n` over `dofs`
    pub jn: [f64; BODY_K],
    /// tangent rows `J_t` over `dofs` (`dim - 1` of them when `mu > 0`)
    pub jt: [[f64; BODY_K]; 2],
    /// number of tangent rows
    pub nt: usize,
    /// gap (m)
    pub phi: f64,
    /// restitution
    pub e: f64,
    /// friction
    pub mu: f64,
}

impl BodyRow {
    /// The row of the point `a` (and `b`, the other side, if any) with normal `n` and gap `phi`
    /// at `(x, v)`.
    #[allow(clippy::too_many_arguments)]
    pub fn of_points(
        layout: &Layout,
        source: BodySource,
        a: (usize, Attach),
        b: Option<(usize, Attach)>,
        n: &[f64; 3],
        phi: f64,
        (e, mu): (f64, f64),
        x: &[f64],
        v: &[f64],
    ) -> BodyRow {
        let d = layout.dim;
        let mut row = BodyRow {
            source,
            bodies: [a.0; 2],
            nb: 1,
            dofs: [0; BODY_K],
            n: 0,
            n0: 0,
            jn: [0.0; BODY_K],
            jt: [[0.0; BODY_K]; 2],
            nt: if mu > 0.0 { d - 1 } else { 0 },
            phi,
            e,
            mu,
        };
        let t = tangents_of(n, d);
        let sides = [Some((a, 1.0)), b.map(|b| (b, -1.0))];
        for ((body, at), sign) in sides.into_iter().flatten() {
            let ps = PointState::eval(layout, &at, x, v);
            if sign < 0.0 {
                row.bodies[1] = body;
                row.nb = 2;
            }
            for j in 0..ps.n {
                let col = row.n + j;
                row.dofs[col] = ps.dofs[j];
                for k in 0..d {
                    row.jn[col] += sign * n[k] * ps.g[k][j];
                    for (tt, jt) in t.iter().zip(row.jt.iter_mut()) {
                        jt[col] += sign * tt[k] * ps.g[k][j];
                    }
                }
            }
            row.n += ps.n;
            if sign > 0.0 {
                row.n0 = row.n;
            }
        }
        row
    }

    /// A particle row in the body QP's form.
    pub fn of_particle_row(r: &ContactRow, coords: ParticleCoords) -> BodyRow {
        let d = coords.dim();
        let mut row = BodyRow {
            source: BodySource::Particle(r.source),
            bodies: r.parts,
            nb: r.np,
            dofs: [0; BODY_K],
            n: r.np * d,
            n0: d,
            jn: [0.0; BODY_K],
            jt: [[0.0; BODY_K]; 2],
            nt: if r.has_friction() { d - 1 } else { 0 },
            phi: r.phi,
            e: r.e,
            mu: if r.has_friction() { r.mu } else { 0.0 },
        };
        for i in 0..r.np {
            for k in 0..d {
                row.dofs[i * d + k] = coords.v_dof(r.parts[i], k);
                row.jn[i * d + k] = r.jac[i * d + k];
            }
        }
        for t in 0..row.nt {
            row.jt[t][..d].copy_from_slice(&r.tangents[t][..d]);
        }
        row
    }

    /// `J_n w`.
    #[inline]
    pub fn jn_dot(&self, w: &[f64]) -> f64 {
        (0..self.n).map(|i| self.jn[i] * w[self.dofs[i]]).sum()
    }

    /// `J_n W J_n^T`.
    #[inline]
    pub fn jwj(&self, inv_m: &[f64]) -> f64 {
        (0..self.n)
            .map(|i| self.jn[i] * self.jn[i] * inv_m[self.dofs[i]])
            .sum()
    }

    /// `v += W J_n^T s`.
    #[inline]
    pub fn add_wjt_v(&self, inv_m: &[f64], s: f64, v: &mut [f64]) {
        for i in 0..self.n {
            v[self.dofs[i]] += inv_m[self.dofs[i]] * self.jn[i] * s;
        }
    }

    /// Moves the positions along the tangent increment `W J_n^T s` of each body.
    pub fn nudge_x(&self, layout: &Layout, inv_m: &[f64], s: f64, x: &mut [f64]) {
        let mut delta = [0.0; BODY_K];
        for i in 0..self.n {
            delta[i] = inv_m[self.dofs[i]] * self.jn[i] * s;
        }
        nudge(layout, self.bodies[0], x, &delta[..self.n0]);
        if self.nb == 2 {
            nudge(layout, self.bodies[1], x, &delta[self.n0..self.n]);
        }
    }

    /// Sets this row's bodies at `x0 (+) delta` (`delta` shaped like `v`).
    pub fn place(&self, layout: &Layout, x0: &[f64], delta: &[f64], x: &mut [f64]) {
        for &b in &self.bodies[..self.nb] {
            place(layout, b, x0, delta, x);
        }
    }

    /// Moves the positions out of the gap, `x (+)= W J_n^T (-phi / J_n W J_n^T)`.
    pub fn push(&self, layout: &Layout, inv_m: &[f64], x: &mut [f64]) {
        let k = self.jwj(inv_m);
        if k > 0.0 {
            self.nudge_x(layout, inv_m, -self.phi / k, x);
        }
    }
}

/// Sets layout body `b` at `x0 (+) delta` (its positions from `x0`, moved along its part of
/// `delta`).
pub fn place(layout: &Layout, b: usize, x0: &[f64], delta: &[f64], x: &mut [f64]) {
    let xs = layout.positions(b);
    x[xs.clone()].copy_from_slice(&x0[xs]);
    nudge(layout, b, x, &delta[layout.dofs(b)]);
}

impl ContactSet {
    /// Whether rows over bodies exist: colliders with obstacles, or body pairs.
    pub fn has_body_contacts(&self) -> bool {
        let b = &self.bodies;
        !b.colliders.is_empty() && (!self.obstacles.is_empty() || b.pairs)
    }

    /// The row of `src` at `(x, v)` (`v` for the points' velocities only; any slice of `nv`).
    pub fn body_row(&self, layout: &Layout, src: BodySource, x: &[f64], v: &[f64]) -> BodyRow {
        match src {
            BodySource::Particle(s) => {
                let coords = layout.particle_coords();
                BodyRow::of_particle_row(&self.row(coords, s, x), coords)
            }
            BodySource::Obstacle(o, c, k) => self.obstacle_row(layout, o, c, k, x, v),
            BodySource::Pair(ball, c) => self.pair_row(layout, ball, c, x, v),
            BodySource::HingeLimit(i, upper) => self.bodies.hinge_limits[i].row(layout, src, upper, x),
            BodySource::BoxBox(i, j, f) => self.box_box_row(layout, (i, j), f, x, v),
            BodySource::Capsule(a, b, k) => self.capsule_row(layout, a, b, k, x, v),
        }
    }

    /// The direction from obstacle `o` towards the point `y`, with the surface's signed distance
    /// to `y` (`n.y - offset` for a plane, `|y - C| - R` outside a ball, `R - |y - C|` inside).
    pub(super) fn obstacle_normal(&self, o: usize, y: &[f64; 3]) -> ([f64; 3], f64) {
        let d = self.dim;
        match &self.obstacles[o].shape {
            Shape::Plane { normal, offset } => {
                let s: f64 = (0..d).map(|k| normal[k] * y[k]).sum();
                (*normal, s - offset)
            }
            Shape::Sphere {
                centre,
                radius,
                inside,
            } => {
                let mut r = [0.0; 3];
                for k in 0..d {
                    r[k] = y[k] - centre[k];
                }
                let l = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
                let u = if l > 0.0 {
                    [r[0] / l, r[1] / l, r[2] / l]
                } else {
                    [1.0, 0.0, 0.0]
                };
                if *inside {
                    ([-u[0], -u[1], -u[2]], radius - l)
                } else {
                    (u, l - radius)
                }
            }
        }
    }

    /// The row of candidate point `k` of collider `c` against obstacle `o`.
    fn obstacle_row(&self, layout: &Layout, o: usize, c: usize, k: usize, x: &[f64], v: &[f64]) -> BodyRow {
        let (body, col) = self.bodies.colliders[c];
        let pose = Pose::of(layout, body, x);
        let ob = &self.obstacles[o];
        let (n, phi, at) = match col {
            Collider::Round(r) => {
                let (n, dist) = self.obstacle_normal(o, &pose.c);
                let mut pts = [[0.0; 3]; Collider::MAX_POINTS];
                col.points_towards(&pose, &n, &mut pts);
                (n, dist - r, pts[0])
            }
            Collider::Capsule(r, l) => self.capsule_obstacle_gap(o, &pose, r, l, k),
            _ => {
                let (nc, _) = self.obstacle_normal(o, &pose.c);
                let mut pts = [[0.0; 3]; Collider::MAX_POINTS];
                col.points_towards(&pose, &nc, &mut pts);
                let p = pose.to_world(&pts[k]);
                let (n, dist) = self.obstacle_normal(o, &p);
                (n, dist, pts[k])
            }
        };
        let at = Attach::Body { body, at };
        let src = BodySource::Obstacle(o, c, k);
        let coef = (ob.restitution, ob.friction);
        BodyRow::of_points(layout, src, (body, at), None, &n, phi, coef, x, v)
    }

    /// Every body row whose gap at `x` is below `margin` (obstacles, then pairs), after the
    /// particle rows `particle` carried over.
    pub fn body_active(
        &self,
        layout: &Layout,
        particle: &[ContactRow],
        x: &[f64],
        v: &[f64],
        margin: f64,
        out: &mut Vec<BodyRow>,
    ) {
        out.clear();
        let coords = layout.particle_coords();
        out.extend(particle.iter().map(|r| BodyRow::of_particle_row(r, coords)));
        for o in 0..self.obstacles.len() {
            for (c, &(body, col)) in self.bodies.colliders.iter().enumerate() {
                if layout.is_fixed(body) {
                    continue;
                }
                for k in 0..col.n_points() {
                    let row = self.obstacle_row(layout, o, c, k, x, v);
                    if row.phi < margin {
                        out.push(row);
                    }
                }
            }
        }
        if self.bodies.pairs {
            self.pair_active(layout, x, v, margin, out);
        }
    }

    /// Pushes the positions out of the rows' gaps along `W J_n^T`: Hildreth's projection
    /// (Gauss-Seidel over the rows, each re-evaluated at the current positions, with each row's
    /// accumulated push `lambda_i >= 0`, so that a row may take back what it pushed too far),
    /// which converges to the nearest non-penetrating positions in the metric `M` (a box flat on
    /// a plane is pushed straight up, not tilted by the first corner's push). At most `sweeps`
    /// sweeps; returns the deepest penetration left.
    pub fn body_push_out(
        &self,
        layout: &Layout,
        mass: &Mass,
        rows: &[BodyRow],
        x: &mut [f64],
        v: &[f64],
        sweeps: usize,
    ) -> f64 {
        // the pushes add up in the tangent space of the starting positions, `x = x_0 (+) delta`:
        // turns applied one after another would leave their commutators (a box pushed at its four
        // corners would yaw by the square of the tilts)
        let x0 = x.to_vec();
        let mut delta = vec![0.0; layout.nv()];
        let mut pushed = vec![0.0; rows.len()];
        for _ in 0..sweeps {
            let mut moved = 0.0f64;
            for (r, acc) in rows.iter().zip(pushed.iter_mut()) {
                // a hinge limit is not pushed in positions (it would break the joint)
                if matches!(r.source, BodySource::HingeLimit(..)) {
                    continue;
                }
                // the gap at the current positions, the direction of the rows as given (a chord
                // iteration: directions from one linearization keep the pushes' sum exact)
                let phi = self.body_row(layout, r.source, x, v).phi;
                let k = r.jwj(&mass.inv_m);
                if k <= 0.0 || (phi >= 0.0 && *acc == 0.0) {
                    continue;
                }
                let next = (*acc - phi / k).max(0.0);
                let s = next - *acc;
                *acc = next;
                moved = moved.max((s * k).abs());
                r.add_wjt_v(&mass.inv_m, s, &mut delta);
                r.place(layout, &x0, &delta, x);
            }
            if moved <= 1e-15 {
                break;
            }
        }
        rows.iter()
            .filter(|r| !matches!(r.source, BodySource::HingeLimit(..)))
            .map(|r| self.body_row(layout, r.source, x, v).phi)
            .fold(0.0, |m: f64, p| m.max(-p))
    }

    /// The deepest penetration of the body rows at `x` (m).
    pub fn body_max_penetration(&self, layout: &Layout, x: &[f64]) -> f64 {
        if !self.has_body_contacts() {
            return 0.0;
        }
        let mut rows = Vec::new();
        let v = vec![0.0; layout.nv()];
        self.body_active(layout, &[], x, &v, 0.0, &mut rows);
        rows.iter().fold(0.0, |m, r| m.max(-r.phi))
    }
}
