//! Generators of deformable structures: chains (hair), cloth grids, 3D lattices (jelly cubes) and
//! triangle meshes read from OBJ files.
//!
//! Every generator returns plain data, a [`Structure`]: particle positions, masses and fixed flags,
//! springs (two particle indices, a rest length and a [`SpringKind`], with stiffness and damping per
//! kind), triangles with rest `(u, v)` coordinates (for area and cloth models) and tetrahedra (for
//! volume models). Nothing here depends on the scene file: [`Structure::to_system`] turns a
//! structure into a [`System`] and a [`State`] with one spring term per kind, and scene wiring can
//! do the same from the same data. The exact counts of every generator are in docs/generators.md.
//!
//! Sizes are limited: each generator counts what it would make with checked arithmetic
//! ([`Size`], `size()` of each description) and refuses, before allocating anything, a structure
//! whose counts overflow or whose estimated memory ([`Size::bytes`]) exceeds the memory limit
//! ([`crate::limits::max_memory`]).
//!
//! Files:
//! - `mod.rs`: [`Structure`] (the plain data every generator returns, [`Structure::to_system`]),
//!   [`Link`], [`Tri`], [`SpringKind`], [`SpringParams`], [`Size`] and the memory estimates;
//! - `chain.rs`: [`Chain`], a line of masses (hair);
//! - `cloth.rs`: [`ClothGrid`], a rectangular grid, with its [`Plane`], [`Corner`] and
//!   [`ClothPin`];
//! - `crystal.rs`: [`crystal::Crystal`], fcc, bcc and sc lattices at a number density with
//!   seeded thermal velocities (particles only: pair forces act on them, `crate::pair`);
//! - `lattice.rs`: [`Lattice`], a 3D box of particles with braces and tetrahedra ([`TetSplit`]);
//! - `obj.rs`: [`read_obj`] and [`parse_obj`], a triangle mesh from a Wavefront OBJ file
//!   ([`ObjOptions`], [`ObjError`]).

pub mod chain;
pub mod cloth;
pub mod crystal;
pub mod lattice;
pub mod obj;

pub use chain::Chain;
pub use cloth::{ClothGrid, ClothPin, Corner, Plane};
pub use lattice::{Lattice, TetSplit};
pub use obj::{parse_obj, read_obj, ObjError, ObjOptions};

use crate::model::gravity::Gravity;
use crate::model::soft::Element;
use crate::model::spring::Spring;
use crate::model::{Force, SoftCondition};
use crate::state::{Layout, ParticleCoords, State};
use crate::system::{Mass, System};

/// Estimated bytes a generated particle takes while a scene is loaded (its table in the scene
/// document, the checked particle, the state and mass vectors): measured about 1.8-2.0 kB.
pub const BYTES_PER_PARTICLE: f64 = 2000.0;
/// Estimated bytes of a spring (its link, its element in a force term): measured about 170 B.
pub const BYTES_PER_SPRING: f64 = 150.0;
/// Estimated bytes of a triangle (vertices, rest coordinates, an element when an energy uses it).
pub const BYTES_PER_TRIANGLE: f64 = 100.0;
/// Estimated bytes of a tetrahedron.
pub const BYTES_PER_TETRAHEDRON: f64 = 50.0;

/// What a generator makes, counted before it builds anything.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Size {
    /// particles
    pub particles: usize,
    /// springs of every kind
    pub springs: usize,
    /// triangles
    pub triangles: usize,
    /// tetrahedra
    pub tetrahedra: usize,
}

impl Size {
    /// The estimated memory (bytes) of a scene holding this structure, from the `BYTES_PER_*`
    /// estimates. A run needs more: its records, and for implicit integrators the matrix and its
    /// factor (several times the scene's own memory).
    pub fn bytes(&self) -> f64 {
        self.particles as f64 * BYTES_PER_PARTICLE
            + self.springs as f64 * BYTES_PER_SPRING
            + self.triangles as f64 * BYTES_PER_TRIANGLE
            + self.tetrahedra as f64 * BYTES_PER_TETRAHEDRON
    }

    /// What the structure holds, for a message: "1.0e10 particles, 6.0e10 springs, 2.0e10
    /// triangles".
    pub fn describe(&self) -> String {
        let mut parts = vec![format!("{} particles", big(self.particles))];
        for (n, what) in [
            (self.springs, "springs"),
            (self.triangles, "triangles"),
            (self.tetrahedra, "tetrahedra"),
        ] {
            if n > 0 {
                parts.push(format!("{} {what}", big(n)));
            }
        }
        parts.join(", ")
    }

    /// Refuses `size` (`None`: counts that overflow) when it would need more than `limit` bytes
    /// (after `used` bytes taken by other structures of the same scene); `what` names the
    /// structure ("a cloth of 100000 x 100000").
    pub fn check(size: Option<Size>, what: &str, used: f64, limit: u64) -> Result<Size, String> {
        let Some(s) = size else {
            return Err(format!(
                "{what} is too large: its particle or element counts overflow a {}-bit integer",
                usize::BITS
            ));
        };
        let need = s.bytes();
        if need + used > limit as f64 {
            return Err(format!(
                "{what} would have {}: about {} (estimated at {} B a particle, {} B a spring, {} B a triangle, {} B a tetrahedron){}, over {}",
                s.describe(),
                crate::limits::fmt_bytes(need),
                BYTES_PER_PARTICLE,
                BYTES_PER_SPRING,
                BYTES_PER_TRIANGLE,
                BYTES_PER_TETRAHEDRON,
                if used > 0.0 {
                    format!(" besides {} for the scene's other structures", crate::limits::fmt_bytes(used))
                } else {
                    String::new()
                },
                crate::limits::memory_limit_text(limit)
            ));
        }
        Ok(s)
    }
}

/// A count for a message: exact below 1e6, `1.0e10` above.
fn big(n: usize) -> String {
    if n < 1_000_000 {
        n.to_string()
    } else {
        format!("{:.1e}", n as f64)
    }
}

/// `a * b + c * d + ...` of sizes, `None` on overflow.
pub(crate) fn sum_of_products(terms: &[&[usize]]) -> Option<usize> {
    terms
        .iter()
        .try_fold(0usize, |acc, t| acc.checked_add(crate::limits::product(t)?))
}

/// What a spring of a structure stands for; each kind has its own stiffness and damping.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SpringKind {
    /// along the edges of the structure (neighbours of a chain, grid edges, mesh edges)
    Structural,
    /// across the diagonals (cell diagonals of a cloth, face and body diagonals of a lattice)
    Shear,
    /// between second neighbours (`i, i+2`) or across a shared edge: resists bending
    Bend,
}

impl SpringKind {
    /// The three kinds, in the order of [`Structure::params`].
    pub const ALL: [SpringKind; 3] = [SpringKind::Structural, SpringKind::Shear, SpringKind::Bend];

    /// The name of the kind: "structural", "shear" or "bend" (also the name of its force term).
    pub fn name(self) -> &'static str {
        match self {
            SpringKind::Structural => "structural",
            SpringKind::Shear => "shear",
            SpringKind::Bend => "bend",
        }
    }

    /// Index into [`Structure::params`].
    pub fn index(self) -> usize {
        match self {
            SpringKind::Structural => 0,
            SpringKind::Shear => 1,
            SpringKind::Bend => 2,
        }
    }
}

/// Stiffness and damping of one kind of spring.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpringParams {
    /// stiffness (N/m)
    pub ks: f64,
    /// damping along the spring (N s/m)
    pub kd: f64,
}

impl SpringParams {
    /// `ks` (N/m) and `kd` (N s/m).
    pub fn new(ks: f64, kd: f64) -> Self {
        SpringParams { ks, kd }
    }
}

impl Default for SpringParams {
    fn default() -> Self {
        SpringParams { ks: 1e3, kd: 0.0 }
    }
}

/// A spring between particles `a` and `b` of a structure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    /// first end
    pub a: usize,
    /// second end
    pub b: usize,
    /// rest length (m): the initial distance for every generator
    pub rest: f64,
    /// its kind, which selects its stiffness and damping in [`Structure::params`]
    pub kind: SpringKind,
}

/// A triangle of a structure with the rest `(u, v)` coordinates of its vertices.
///
/// The rest coordinates are in metres in the triangle's own rest plane, counter-clockwise
/// (`(u1 - u0)(v2 - v0) - (u2 - u0)(v1 - v0) > 0`), ready for `model::cloth::ClothRest::new`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tri {
    /// vertex indices
    pub v: [usize; 3],
    /// rest `(u, v)` of each vertex (m)
    pub uv: [[f64; 2]; 3],
}

impl Tri {
    /// Rest area (m^2) from the `(u, v)` coordinates.
    pub fn rest_area(&self) -> f64 {
        let [a, b, c] = self.uv;
        0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]))
    }
}

/// A deformable structure: particles, springs, triangles and tetrahedra, as plain data.
#[derive(Clone, Debug, PartialEq)]
pub struct Structure {
    /// spatial dimension, 2 or 3
    pub dim: usize,
    /// positions, `dim` per particle (particle `p` owns `x[coords().x(p)]`)
    pub x: Vec<f64>,
    /// mass of each particle (kg)
    pub mass: Vec<f64>,
    /// fixed (pinned) particles
    pub fixed: Vec<bool>,
    /// springs
    pub springs: Vec<Link>,
    /// stiffness and damping of each kind, indexed by [`SpringKind::index`]
    pub params: [SpringParams; 3],
    /// triangles (cloth grids and OBJ meshes), counter-clockwise in `(u, v)`
    pub triangles: Vec<Tri>,
    /// tetrahedra (lattices), positively oriented: `det[b - a, c - a, d - a] > 0`
    pub tetrahedra: Vec<[usize; 4]>,
}

/// What [`Structure::to_system`] adds besides the springs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SystemOptions {
    /// uniform gravity (m/s^2, `dim` components used); `None` or all zero for none
    pub gravity: Option<[f64; 3]>,
}

impl SystemOptions {
    /// Gravity `g` (m/s^2).
    pub fn with_gravity(g: [f64; 3]) -> Self {
        SystemOptions { gravity: Some(g) }
    }
}

impl Structure {
    /// An empty structure in `dim` dimensions.
    pub fn new(dim: usize) -> Self {
        Structure {
            dim,
            x: Vec::new(),
            mass: Vec::new(),
            fixed: Vec::new(),
            springs: Vec::new(),
            params: [SpringParams::default(); 3],
            triangles: Vec::new(),
            tetrahedra: Vec::new(),
        }
    }

    /// Number of particles.
    pub fn n_particles(&self) -> usize {
        self.mass.len()
    }

    /// Where each particle's coordinates are in [`Structure::x`] (the layout of the system
    /// [`Structure::to_system`] builds).
    pub fn coords(&self) -> ParticleCoords {
        ParticleCoords::new(self.dim)
    }

    /// Position of particle `p` (`dim` numbers).
    pub fn point(&self, p: usize) -> &[f64] {
        &self.x[self.coords().x(p)]
    }

    /// Moves every particle by `offset` (its first `dim` numbers).
    pub fn translate(&mut self, offset: [f64; 3]) {
        let pc = self.coords();
        for p in 0..self.n_particles() {
            for (c, o) in self.x[pc.x(p)].iter_mut().zip(offset) {
                *c += o;
            }
        }
    }

    /// Position of particle `p` as a 3-vector (z = 0 in 2D).
    pub fn point3(&self, p: usize) -> [f64; 3] {
        let mut q = [0.0; 3];
        q[..self.dim].copy_from_slice(self.point(p));
        q
    }

    /// Distance between particles `a` and `b` (m).
    pub fn distance(&self, a: usize, b: usize) -> f64 {
        let (pa, pb) = (self.point(a), self.point(b));
        pa.iter()
            .zip(pb)
            .map(|(u, w)| (u - w) * (u - w))
            .sum::<f64>()
            .sqrt()
    }

    /// Total mass (kg).
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }

    /// Number of springs of `kind`.
    pub fn count(&self, kind: SpringKind) -> usize {
        self.springs.iter().filter(|s| s.kind == kind).count()
    }

    /// The stiffness and damping of `kind`.
    pub fn param(&self, kind: SpringKind) -> SpringParams {
        self.params[kind.index()]
    }

    /// Sets the stiffness and damping of `kind`.
    pub fn set_param(&mut self, kind: SpringKind, p: SpringParams) {
        self.params[kind.index()] = p;
    }

    /// Pins particle `p` (it never moves).
    pub fn pin(&mut self, p: usize) {
        self.fixed[p] = true;
    }

    /// Adds a particle and returns its index.
    pub fn push_particle(&mut self, x: &[f64], mass: f64) -> usize {
        self.x.extend_from_slice(&x[..self.dim]);
        self.mass.push(mass);
        self.fixed.push(false);
        self.mass.len() - 1
    }

    /// Adds a spring between `a` and `b` of `kind` at rest at the current distance.
    pub fn push_spring(&mut self, a: usize, b: usize, kind: SpringKind) {
        let rest = self.distance(a, b);
        self.springs.push(Link { a, b, rest, kind });
    }

    /// The springs as pairs of particles, for drawing.
    pub fn lines(&self) -> Vec<[usize; 2]> {
        self.springs.iter().map(|s| [s.a, s.b]).collect()
    }

    /// The triangles' vertex indices, for drawing.
    pub fn faces(&self) -> Vec<[usize; 3]> {
        self.triangles.iter().map(|t| t.v).collect()
    }

    /// What to draw of this structure: its springs as lines and its triangles as faces.
    pub fn topology(&self) -> crate::output::obj::Topology {
        crate::output::obj::Topology {
            lines: self.lines(),
            triangles: self.faces(),
        }
    }

    /// The spring terms, one [`SoftCondition<Spring>`] per kind that has springs, named after the
    /// kind ("structural", "shear", "bend"), in that order.
    pub fn spring_terms(&self) -> Vec<SoftCondition<Spring>> {
        let mut out = Vec::new();
        for kind in SpringKind::ALL {
            let SpringParams { ks, kd } = self.param(kind);
            let elements: Vec<Element<Spring>> = self
                .springs
                .iter()
                .filter(|s| s.kind == kind)
                .map(|s| Element {
                    cond: Spring::between(self.dim, s.a, s.b, s.rest),
                    ks,
                    kd,
                })
                .collect();
            if !elements.is_empty() {
                out.push(SoftCondition::new(kind.name(), self.dim, elements));
            }
        }
        out
    }

    /// A [`System`] and its initial [`State`] (at rest, t = 0): gravity first when asked for and
    /// non-zero (term "gravity"), then the springs, one term per kind ([`Structure::spring_terms`]).
    /// Triangles and tetrahedra are not turned into forces here.
    pub fn to_system(&self, opts: &SystemOptions) -> (System, State) {
        let d = self.dim;
        let mut forces: Vec<Box<dyn Force>> = Vec::new();
        if let Some(g) = opts.gravity {
            if g[..d].iter().any(|c| *c != 0.0) {
                forces.push(Box::new(Gravity::new(d, &g[..d], &self.mass, &self.fixed)));
            }
        }
        for term in self.spring_terms() {
            forces.push(Box::new(term));
        }
        let layout = Layout::particles(d, self.fixed.clone());
        let mass = Mass::particles(d, &self.mass, &self.fixed);
        let state = State {
            t: 0.0,
            x: self.x.clone(),
            v: vec![0.0; layout.nv()],
        };
        (System::new(layout, mass, forces), state)
    }

    /// Checks the invariants every generator guarantees: lengths agree, indices exist, masses are
    /// positive and finite, springs join distinct particles. Returns a description of the first
    /// violation.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.mass.len();
        if self.dim != 2 && self.dim != 3 {
            return Err(format!("dim must be 2 or 3, found {}", self.dim));
        }
        // the positions end where a particle `n` would begin
        if self.x.len() != self.coords().x(n).start || self.fixed.len() != n {
            return Err("positions, masses and fixed flags disagree in length".into());
        }
        if let Some(p) = self.mass.iter().position(|m| !(m.is_finite() && *m > 0.0)) {
            return Err(format!("particle {p} has mass {}", self.mass[p]));
        }
        if let Some(p) = self.x.iter().position(|q| !q.is_finite()) {
            return Err(format!("coordinate {p} is not finite"));
        }
        for (i, s) in self.springs.iter().enumerate() {
            if s.a >= n || s.b >= n || s.a == s.b {
                return Err(format!("spring {i} joins {} and {} ({} particles)", s.a, s.b, n));
            }
            if !(s.rest.is_finite() && s.rest >= 0.0) {
                return Err(format!("spring {i} has rest length {}", s.rest));
            }
        }
        for (i, t) in self.triangles.iter().enumerate() {
            if t.v.iter().any(|&p| p >= n) {
                return Err(format!("triangle {i} has a vertex out of range"));
            }
        }
        for (i, t) in self.tetrahedra.iter().enumerate() {
            if t.iter().any(|&p| p >= n) {
                return Err(format!("tetrahedron {i} has a vertex out of range"));
            }
        }
        Ok(())
    }
}

/// `a - b` in 3D.
#[inline]
pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a x b`.
#[inline]
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `a . b`.
#[inline]
pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `|a|`.
#[inline]
pub(crate) fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// The Euclidean norm of `v` without underflow or overflow: `m |v / m|` with `m = max |v_i|`
/// (`1e-320` along an axis has norm `1e-320`, not 0).
pub fn scaled_norm(v: &[f64]) -> f64 {
    let m = v.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if m == 0.0 || !m.is_finite() {
        return m;
    }
    m * v.iter().map(|c| (c / m) * (c / m)).sum::<f64>().sqrt()
}
