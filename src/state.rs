//! Generalized state and its layout.
//!
//! `State { t, x, v }` holds generalized positions `x` and velocities `v`. The [`Layout`] knows which
//! body owns which coordinates, so integrators never write `x += h v` themselves: they call
//! [`Layout::advance`] (and [`Layout::difference`] for the inverse map, used by BDF2). Particles have
//! `dim` position and `dim` velocity coordinates. A rigid body in 3D has 7 position coordinates (its
//! centre of mass and the unit quaternion `q = (w, x, y, z)` of its orientation) and 6 velocity
//! coordinates (the centre's velocity in world axes, then the angular velocity `Omega` in the
//! BODY's principal axes); `advance` applies the exponential map `q <- q exp(h Omega / 2)` and
//! `difference` its inverse `Omega = 2 log(q_b^-1 q_a) / h`. A rigid body in 2D has 3 and 3: `(x, y,
//! theta)` and `(vx, vy, omega)`. Body-frame angular velocities keep the mass the constant diagonal
//! `diag(m, m, m, J1, J2, J3)` ([`Mass`]); the price is the gyroscopic torque `-Omega x J Omega`,
//! a velocity-dependent force term (`crate::rigid::gyroscopic`). The scene's `omega` and
//! bodies.csv's `wx, wy, wz` are world-frame (`omega_world = R Omega`): they are converted at that
//! boundary ([`rigid_world_omega`], [`rigid_body_omega`]). Nothing outside this file assumes
//! `x.len() == v.len()`.
//!
//! Particles always come first, in both `x` and `v`: particle `p` owns `x[p d .. p d + d]` and
//! `v[p d .. p d + d]`. That is the one place this arithmetic is written: models, constraints and
//! contacts find particle coordinates through [`ParticleCoords`] (or [`Layout::dofs`] and
//! [`Layout::positions`] for any body), so bodies of other kinds can follow the particles.
//!
//! The diagonal [`Mass`] of the velocity coordinates lives here too: a body's mass is part of how
//! its coordinates are laid out (`m` and `inv_m` are `nv` long; `inv_m = 0` on fixed bodies).

/// Time, generalized positions and velocities.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// time (s)
    pub t: f64,
    /// generalized positions (m), `layout.nx()` long
    pub x: Vec<f64>,
    /// generalized velocities (m/s), `layout.nv()` long
    pub v: Vec<f64>,
}

impl State {
    /// True when every coordinate is finite.
    pub fn is_finite(&self) -> bool {
        self.t.is_finite() && self.x.iter().all(|q| q.is_finite()) && self.v.iter().all(|q| q.is_finite())
    }
}

/// The kind of a body, which fixes how its coordinates are stored and advanced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyKind {
    /// a point mass: `dim` positions, `dim` velocities
    Particle,
    /// a rigid body in 3D: 7 positions (the centre of mass, then the unit quaternion
    /// `(w, x, y, z)` of its orientation) and 6 velocities (the centre's velocity in world axes,
    /// then the angular velocity `Omega` in body axes); [`Layout::advance`] applies the exponential
    /// map `q <- q exp(h Omega / 2)`
    Rigid,
    /// a rigid body in 2D: 3 positions `(x, y, theta)`, 3 velocities `(vx, vy, omega)`;
    /// [`Layout::advance`] is `theta += h omega`
    Rigid2,
}

impl BodyKind {
    /// Number of position coordinates of a body of this kind in `dim` dimensions.
    pub fn nx(self, dim: usize) -> usize {
        match self {
            BodyKind::Particle => dim,
            BodyKind::Rigid => 7,
            BodyKind::Rigid2 => 3,
        }
    }
    /// Number of velocity coordinates of a body of this kind in `dim` dimensions.
    pub fn nv(self, dim: usize) -> usize {
        match self {
            BodyKind::Particle => dim,
            BodyKind::Rigid => 6,
            BodyKind::Rigid2 => 3,
        }
    }
}

/// Where the particles' coordinates are: particle `p` owns `x[p d .. p d + d]` and
/// `v[p d .. p d + d]` (particles come first in every [`Layout`]). Models, constraints and
/// contacts hold one instead of doing this arithmetic themselves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParticleCoords {
    dim: usize,
}

impl ParticleCoords {
    /// The particle coordinates of a layout in `dim` dimensions.
    pub const fn new(dim: usize) -> Self {
        ParticleCoords { dim }
    }
    /// Spatial dimension (coordinates per particle).
    #[inline]
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// The position coordinates of particle `p` (a range of `x`).
    #[inline]
    pub fn x(&self, p: usize) -> core::ops::Range<usize> {
        p * self.dim..p * self.dim + self.dim
    }
    /// The velocity coordinates of particle `p` (a range of `v`, `f` and the matrices' rows).
    #[inline]
    pub fn v(&self, p: usize) -> core::ops::Range<usize> {
        p * self.dim..p * self.dim + self.dim
    }
    /// Velocity coordinate `a` (0 .. dim) of particle `p`.
    #[inline]
    pub fn v_dof(&self, p: usize, a: usize) -> usize {
        p * self.dim + a
    }
    /// Position coordinate `a` (0 .. dim) of particle `p`.
    #[inline]
    pub fn x_dof(&self, p: usize, a: usize) -> usize {
        p * self.dim + a
    }
    /// Copies the positions of `particles` from `x` into `out` (a stencil's local coordinates,
    /// `particles.len() * dim` of them); returns that count.
    #[inline]
    pub fn gather_x(&self, particles: &[usize], x: &[f64], out: &mut [f64]) -> usize {
        self.gather(particles, x, out)
    }
    /// Copies the velocities (or any `v`-shaped vector: forces, accelerations) of `particles`
    /// into `out`; returns the count.
    #[inline]
    pub fn gather_v(&self, particles: &[usize], v: &[f64], out: &mut [f64]) -> usize {
        self.gather(particles, v, out)
    }
    /// The copy behind `gather_x` and `gather_v` (a particle's `x` and `v` coordinates share their
    /// offsets). The copies have the constant lengths 2 and 3 where they can, so they compile to
    /// moves rather than a `memcpy` call per particle (which cost more than the spring force itself
    /// on the P2 chain).
    #[inline]
    fn gather(&self, particles: &[usize], src: &[f64], out: &mut [f64]) -> usize {
        let d = self.dim;
        for (i, &p) in particles.iter().enumerate() {
            match d {
                2 => out[i * 2..i * 2 + 2].copy_from_slice(&src[p * 2..p * 2 + 2]),
                3 => out[i * 3..i * 3 + 3].copy_from_slice(&src[p * 3..p * 3 + 3]),
                _ => out[i * d..i * d + d].copy_from_slice(&src[self.x(p)]),
            }
        }
        particles.len() * d
    }
    /// Adds the local `v`-shaped vector `local` of a stencil over `particles` into `out`.
    #[inline]
    pub fn scatter_add_v(&self, particles: &[usize], local: &[f64], out: &mut [f64]) {
        let d = self.dim;
        for (i, &p) in particles.iter().enumerate() {
            for a in 0..d {
                out[self.v_dof(p, a)] += local[i * d + a];
            }
        }
    }
    /// Writes the velocity coordinates of a stencil over `particles` into `out`; returns the count.
    #[inline]
    pub fn stencil_dofs(&self, particles: &[usize], out: &mut [usize]) -> usize {
        let d = self.dim;
        for (i, &p) in particles.iter().enumerate() {
            for a in 0..d {
                out[i * d + a] = self.v_dof(p, a);
            }
        }
        particles.len() * d
    }
}

/// Diagonal mass of the velocity coordinates (particles; a rigid body's entries are its mass
/// three times, then its principal moments of inertia).
#[derive(Clone, Debug)]
pub struct Mass {
    /// mass of each velocity coordinate (kg)
    pub m: Vec<f64>,
    /// inverse mass of each velocity coordinate; zero for fixed bodies
    pub inv_m: Vec<f64>,
}

impl Mass {
    /// Diagonal mass of particles with masses `m_particle` in `dim` dimensions.
    pub fn particles(dim: usize, m_particle: &[f64], fixed: &[bool]) -> Self {
        let mut m = Vec::with_capacity(m_particle.len() * dim);
        let mut inv_m = Vec::with_capacity(m_particle.len() * dim);
        for (p, &mp) in m_particle.iter().enumerate() {
            for _ in 0..dim {
                m.push(mp);
                inv_m.push(if fixed[p] { 0.0 } else { 1.0 / mp });
            }
        }
        Mass { m, inv_m }
    }
    /// `out = M v`
    pub fn mul(&self, v: &[f64], out: &mut [f64]) {
        for i in 0..v.len() {
            out[i] = self.m[i] * v[i];
        }
    }
    /// `a = M^-1 f` (zero on fixed coordinates)
    pub fn solve(&self, f: &[f64], a: &mut [f64]) {
        for i in 0..f.len() {
            a[i] = self.inv_m[i] * f[i];
        }
    }
    /// kinetic energy `1/2 v^T M v` (J)
    pub fn kinetic(&self, v: &[f64]) -> f64 {
        0.5 * v.iter().zip(&self.m).map(|(vi, mi)| mi * vi * vi).sum::<f64>()
    }
}

/// Where each body's coordinates live in `x` and `v`.
#[derive(Clone, Debug)]
pub struct Layout {
    /// spatial dimension, 2 or 3
    pub dim: usize,
    kinds: Vec<BodyKind>,
    fixed: Vec<bool>,
    /// offset of each body in `x`
    x_offset: Vec<usize>,
    /// offset of each body in `v`
    v_offset: Vec<usize>,
    nx: usize,
    nv: usize,
}

impl Layout {
    /// A layout of `fixed.len()` particles in `dim` dimensions.
    pub fn particles(dim: usize, fixed: Vec<bool>) -> Self {
        let n = fixed.len();
        Layout {
            dim,
            kinds: vec![BodyKind::Particle; n],
            x_offset: (0..n).map(|p| p * dim).collect(),
            v_offset: (0..n).map(|p| p * dim).collect(),
            fixed,
            nx: n * dim,
            nv: n * dim,
        }
    }
    /// The same layout with a rigid body appended (after every particle, so particle coordinates
    /// keep their places): [`BodyKind::Rigid`] in 3D, [`BodyKind::Rigid2`] in 2D. Returns its
    /// body index.
    pub fn push_rigid(&mut self, fixed: bool) -> usize {
        let kind = if self.dim == 2 {
            BodyKind::Rigid2
        } else {
            BodyKind::Rigid
        };
        self.kinds.push(kind);
        self.fixed.push(fixed);
        self.x_offset.push(self.nx);
        self.v_offset.push(self.nv);
        self.nx += kind.nx(self.dim);
        self.nv += kind.nv(self.dim);
        self.kinds.len() - 1
    }
    /// Whether any body is rigid (2D or 3D).
    pub fn has_rigid(&self) -> bool {
        self.kinds.iter().any(|k| *k != BodyKind::Particle)
    }
    /// Whether any body turns on the rotation group (a 3D rigid body).
    pub fn has_rotations(&self) -> bool {
        self.kinds.contains(&BodyKind::Rigid)
    }
    /// `out = d theta/dt`, the rate of the tangent coordinates `theta = h incr` (the displacement
    /// `x (+) theta` from a base point) moving at velocity `v`: `v` itself for particles, centres
    /// and 2D angles; for a 3D body's rotation (`R = R0 exp([theta]x)`, body angular velocity
    /// `Omega`) the inverse derivative of the exponential map, truncated after the second
    /// Bernoulli term (the next one is `O(|theta|^4)`, enough for Runge-Kutta-Munthe-Kaas methods
    /// up to order 5): `dexp^-1(Omega) = Omega + 1/2 theta x Omega + 1/12 theta x (theta x Omega)`.
    pub fn tangent_rate(&self, incr: &[f64], h: f64, v: &[f64], out: &mut [f64]) {
        out.copy_from_slice(v);
        for (b, _) in self
            .kinds
            .iter()
            .enumerate()
            .filter(|(_, k)| **k == BodyKind::Rigid)
        {
            let o = self.v_offset[b] + 3;
            let th = [h * incr[o], h * incr[o + 1], h * incr[o + 2]];
            let w = [v[o], v[o + 1], v[o + 2]];
            let c1 = cross3(&th, &w);
            let c2 = cross3(&th, &c1);
            for k in 0..3 {
                out[o + k] = w[k] + 0.5 * c1[k] + c2[k] / 12.0;
            }
        }
    }
    /// Where the particles' coordinates are (particles come first).
    pub fn particle_coords(&self) -> ParticleCoords {
        ParticleCoords::new(self.dim)
    }
    /// The velocity coordinates of body `b` (a range of `v`, `f` and the matrices' rows).
    pub fn dofs(&self, b: usize) -> core::ops::Range<usize> {
        let o = self.v_offset[b];
        o..o + self.kinds[b].nv(self.dim)
    }
    /// The position coordinates of body `b` (a range of `x`).
    pub fn positions(&self, b: usize) -> core::ops::Range<usize> {
        let o = self.x_offset[b];
        o..o + self.kinds[b].nx(self.dim)
    }
    /// number of bodies
    pub fn n_bodies(&self) -> usize {
        self.kinds.len()
    }
    /// length of `x`
    pub fn nx(&self) -> usize {
        self.nx
    }
    /// length of `v`
    pub fn nv(&self) -> usize {
        self.nv
    }
    /// kind of body `b`
    pub fn kind(&self, b: usize) -> BodyKind {
        self.kinds[b]
    }
    /// whether body `b` is fixed (never moves; removed from linear systems)
    pub fn is_fixed(&self, b: usize) -> bool {
        self.fixed[b]
    }
    /// number of bodies that move
    pub fn n_moving(&self) -> usize {
        self.fixed.iter().filter(|f| !**f).count()
    }
    /// offset of body `b`'s coordinates in `x`
    pub fn x_offset(&self, b: usize) -> usize {
        self.x_offset[b]
    }
    /// offset of body `b`'s coordinates in `v`
    pub fn v_offset(&self, b: usize) -> usize {
        self.v_offset[b]
    }
    /// Position of body `p` (a particle's point, a rigid body's centre: a `dim`-slice of `x`).
    pub fn point<'a>(&self, x: &'a [f64], p: usize) -> &'a [f64] {
        let o = self.x_offset[p];
        &x[o..o + self.dim]
    }
    /// For each velocity coordinate, whether it belongs to a fixed body.
    pub fn fixed_dofs(&self) -> Vec<bool> {
        let mut out = vec![false; self.nv];
        for b in 0..self.n_bodies() {
            if self.fixed[b] {
                out[self.dofs(b)].iter_mut().for_each(|f| *f = true);
            }
        }
        out
    }

    /// `x <- x (+) h v`: move every body along its velocity for a time `h`.
    /// For particles this is `x += h v`. Fixed bodies have zero velocity and never move; prescribed
    /// bodies (also out of the free set) keep their constant velocity and move with it.
    pub fn advance(&self, x: &mut [f64], v: &[f64], h: f64) {
        // every body, the fixed ones too: a fixed body's velocity is zero, a prescribed one moves
        // at its constant velocity (no force changes it, its inverse mass being zero). The
        // particles come first and share their offsets in x and v: one pass over them.
        let np = self.kinds.partition_point(|k| *k == BodyKind::Particle);
        let n = np * self.dim;
        for (xk, vk) in x[..n].iter_mut().zip(&v[..n]) {
            *xk += h * vk;
        }
        for b in np..self.n_bodies() {
            match self.kinds[b] {
                BodyKind::Particle => {
                    let (xo, vo) = (self.x_offset[b], self.v_offset[b]);
                    for k in 0..self.dim {
                        x[xo + k] += h * v[vo + k];
                    }
                }
                BodyKind::Rigid => {
                    let (xo, vo) = (self.x_offset[b], self.v_offset[b]);
                    rigid_advance(&mut x[xo..xo + 7], &v[vo..vo + 6], h);
                }
                BodyKind::Rigid2 => {
                    let (xo, vo) = (self.x_offset[b], self.v_offset[b]);
                    for k in 0..3 {
                        x[xo + k] += h * v[vo + k];
                    }
                }
            }
        }
    }

    /// `x_b <- x_b (+) h w` for body `b` alone, `w` its own velocity coordinates (`dofs(b).len()`
    /// values): SHAKE moves one constraint's bodies along its correction with it.
    pub fn advance_body(&self, b: usize, x: &mut [f64], w: &[f64], h: f64) {
        let xo = self.x_offset[b];
        match self.kinds[b] {
            BodyKind::Rigid => rigid_advance(&mut x[xo..xo + 7], &w[..6], h),
            kind => {
                for k in 0..kind.nv(self.dim) {
                    x[xo + k] += h * w[k];
                }
            }
        }
    }

    /// `out <- (a (-) b) / h`: the velocity that carries `b` to `a` in a time `h` (the inverse of
    /// [`Layout::advance`]).
    pub fn difference(&self, a: &[f64], b: &[f64], h: f64, out: &mut [f64]) {
        for body in 0..self.n_bodies() {
            match self.kinds[body] {
                BodyKind::Particle => {
                    let (xo, vo) = (self.x_offset[body], self.v_offset[body]);
                    for k in 0..self.dim {
                        out[vo + k] = (a[xo + k] - b[xo + k]) / h;
                    }
                }
                BodyKind::Rigid => {
                    let (xo, vo) = (self.x_offset[body], self.v_offset[body]);
                    rigid_difference(&a[xo..xo + 7], &b[xo..xo + 7], h, &mut out[vo..vo + 6]);
                }
                BodyKind::Rigid2 => {
                    let (xo, vo) = (self.x_offset[body], self.v_offset[body]);
                    for k in 0..3 {
                        out[vo + k] = (a[xo + k] - b[xo + k]) / h;
                    }
                }
            }
        }
    }
}

fn cross3(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The unit quaternion stored at `q[0..4]` as `(w, x, y, z)` (normalised).
pub fn quaternion(q: &[f64]) -> nalgebra::UnitQuaternion<f64> {
    nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
}

/// A 3D rigid body's world-frame angular velocity `R(q) Omega` from its body-frame one.
pub fn rigid_world_omega(q: &[f64], omega_body: &[f64]) -> [f64; 3] {
    let w = quaternion(q) * nalgebra::Vector3::new(omega_body[0], omega_body[1], omega_body[2]);
    [w.x, w.y, w.z]
}

/// A 3D rigid body's body-frame angular velocity `R(q)^T omega` from its world-frame one.
pub fn rigid_body_omega(q: &[f64], omega_world: &[f64]) -> [f64; 3] {
    let w = quaternion(q).inverse() * nalgebra::Vector3::new(omega_world[0], omega_world[1], omega_world[2]);
    [w.x, w.y, w.z]
}

/// A rigid body's `x <- x (+) h v`: the centre moves by `h v`, the orientation turns by the
/// rotation vector `h Omega` in BODY axes, `q <- q exp(h Omega / 2)` (renormalised).
fn rigid_advance(x: &mut [f64], v: &[f64], h: f64) {
    for k in 0..3 {
        x[k] += h * v[k];
    }
    let turn = nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(v[3], v[4], v[5]) * h);
    let q = quaternion(&x[3..7]) * turn;
    x[3..7].copy_from_slice(&[q.w, q.i, q.j, q.k]);
}

/// The inverse of [`rigid_advance`]: the velocity and body angular velocity that carry `b` to `a`
/// in a time `h` (`Omega = log(q_b^-1 q_a) / h`, the shorter rotation).
fn rigid_difference(a: &[f64], b: &[f64], h: f64, out: &mut [f64]) {
    for k in 0..3 {
        out[k] = (a[k] - b[k]) / h;
    }
    let w = (quaternion(&b[3..7]).inverse() * quaternion(&a[3..7])).scaled_axis() / h;
    out[3..6].copy_from_slice(w.as_slice());
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A layout of two particles then a rigid body: x is 2*3 + 7 long, v 2*3 + 6.
    fn mixed() -> Layout {
        let mut l = Layout::particles(3, vec![false, true]);
        l.push_rigid(false);
        l
    }

    #[test]
    fn particles_come_first_and_a_rigid_body_has_seven_positions_and_six_velocities() {
        let l = mixed();
        assert_eq!((l.nx(), l.nv()), (13, 12));
        let pc = l.particle_coords();
        for p in 0..2 {
            assert_eq!(l.dofs(p), pc.v(p));
            assert_eq!(l.positions(p), pc.x(p));
        }
        assert_eq!((l.positions(2), l.dofs(2)), (6..13, 6..12));
        assert_eq!(l.fixed_dofs().iter().filter(|f| **f).count(), 3);
    }

    /// A constant angular velocity about z turns the body by `h |omega|` per step (closed form
    /// `q = (cos(theta/2), 0, 0, sin(theta/2))`), and `difference` recovers the velocity exactly.
    #[test]
    fn rigid_advance_is_the_exponential_map_and_difference_its_inverse() {
        let l = mixed();
        let mut x = vec![0.0; l.nx()];
        x[6 + 3] = 1.0; // identity orientation
        let mut v = vec![0.0; l.nv()];
        v[6..12].copy_from_slice(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.7]);
        let (h, n) = (0.1, 25);
        let x0 = x.clone();
        let mut prev = x.clone();
        for _ in 0..n {
            prev.copy_from_slice(&x);
            l.advance(&mut x, &v, h);
        }
        let theta = 0.7 * h * n as f64;
        assert!((x[6] - h * n as f64).abs() < 1e-12);
        assert!((x[9] - (theta / 2.0).cos()).abs() < 1e-12 && (x[12] - (theta / 2.0).sin()).abs() < 1e-12);
        assert_eq!(&x[..6], &x0[..6], "particles without velocity stay");
        let mut back = vec![0.0; l.nv()];
        l.difference(&x, &prev, h, &mut back);
        for k in 6..12 {
            assert!(
                (back[k] - v[k]).abs() < 1e-12,
                "{k}: {} against {}",
                back[k],
                v[k]
            );
        }
    }

    /// From a turned orientation `q0` (0.9 rad about (1, 2, 2)/3), a body-frame angular velocity
    /// turns the body by the closed form `q0 exp(t Omega / 2)` (the turn multiplies from the
    /// right), and the world-frame angular velocity `R Omega` stays constant.
    #[test]
    fn body_frame_angular_velocity_multiplies_from_the_right() {
        let l = mixed();
        let (s, c) = (0.45f64).sin_cos();
        let q0 = [c, s / 3.0, 2.0 * s / 3.0, 2.0 * s / 3.0];
        let mut x = vec![0.0; l.nx()];
        x[9..13].copy_from_slice(&q0);
        let mut v = vec![0.0; l.nv()];
        let omega = [0.3, -0.5, 0.8];
        v[9..12].copy_from_slice(&omega);
        let w0 = rigid_world_omega(&x[9..13], &omega);
        for _ in 0..40 {
            l.advance(&mut x, &v, 0.05);
        }
        let want = quaternion(&q0)
            * nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::from(omega) * 2.0);
        let got = quaternion(&x[9..13]);
        assert!(got.angle_to(&want) < 1e-12, "{got:?} against {want:?}");
        let w1 = rigid_world_omega(&x[9..13], &omega);
        for k in 0..3 {
            assert!((w1[k] - w0[k]).abs() < 1e-12);
        }
        let back = rigid_body_omega(&x[9..13], &w1);
        for k in 0..3 {
            assert!((back[k] - omega[k]).abs() < 1e-12);
        }
        let norm: f64 = x[9..13].iter().map(|a| a * a).sum();
        assert!((norm - 1.0).abs() < 1e-14);
    }

    /// A 2D body: 3 positions `(x, y, theta)` and 3 velocities, advanced linearly.
    #[test]
    fn a_2d_rigid_body_has_three_and_three() {
        let mut l = Layout::particles(2, vec![false]);
        let b = l.push_rigid(false);
        assert_eq!(l.kind(b), BodyKind::Rigid2);
        assert_eq!((l.nx(), l.nv(), l.positions(b), l.dofs(b)), (5, 5, 2..5, 2..5));
        let mut x = vec![0.0, 0.0, 1.0, 2.0, 0.5];
        let v = vec![0.0, 0.0, 0.1, 0.2, -0.3];
        let x0 = x.clone();
        l.advance(&mut x, &v, 2.0);
        for (a, b) in x.iter().zip([0.0, 0.0, 1.2, 2.4, -0.1]) {
            assert!((a - b).abs() < 1e-15, "{x:?}");
        }
        let mut back = vec![0.0; 5];
        l.difference(&x, &x0, 2.0, &mut back);
        for k in 2..5 {
            assert!((back[k] - v[k]).abs() < 1e-15);
        }
    }
}
