//! Generalized state and its layout.
//!
//! `State { t, x, v }` holds generalized positions `x` and velocities `v`. The [`Layout`] knows which
//! body owns which coordinates, so integrators never write `x += h v` themselves: they call
//! [`Layout::advance`] (and [`Layout::difference`] for the inverse map, used by BDF2). Particles have
//! `dim` position and `dim` velocity coordinates; a rigid body (a later issue) will have 7 position
//! coordinates (a point and a unit quaternion) and 6 velocity coordinates, with `advance` applying the
//! exponential map. Nothing outside this file assumes `x.len() == v.len()`.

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
    /// Position of particle `p` (a `dim`-slice of `x`).
    pub fn point<'a>(&self, x: &'a [f64], p: usize) -> &'a [f64] {
        let o = self.x_offset[p];
        &x[o..o + self.dim]
    }
    /// For each velocity coordinate, whether it belongs to a fixed body.
    pub fn fixed_dofs(&self) -> Vec<bool> {
        let mut out = vec![false; self.nv];
        for b in 0..self.n_bodies() {
            if self.fixed[b] {
                let o = self.v_offset[b];
                out[o..o + self.dim].iter_mut().for_each(|f| *f = true);
            }
        }
        out
    }

    /// `x <- x (+) h v`: move every body along its velocity for a time `h`.
    /// For particles this is `x += h v`. Fixed bodies have zero velocity and never move; prescribed
    /// bodies (also out of the free set) keep their constant velocity and move with it.
    pub fn advance(&self, x: &mut [f64], v: &[f64], h: f64) {
        // every body, the fixed ones too: a fixed body's velocity is zero, a prescribed one moves
        // at its constant velocity (no force changes it, its inverse mass being zero)
        for b in 0..self.n_bodies() {
            match self.kinds[b] {
                BodyKind::Particle => {
                    let (xo, vo) = (self.x_offset[b], self.v_offset[b]);
                    for k in 0..self.dim {
                        x[xo + k] += h * v[vo + k];
                    }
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
            }
        }
    }
}
