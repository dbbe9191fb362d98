//! A rectangular cloth grid of `nx x ny` particles.
//!
//! Grid point `(i, j)` (`i = 0..nx` along the width, `j = 0..ny` along the height) is particle
//! `p = j nx + i`, at `origin + (i width / (nx - 1)) u^ + (j height / (ny - 1)) v^` where `u^`, `v^`
//! are the plane's unit axes. Its rest coordinates are `(u, v) = (i width / (nx - 1), j height /
//! (ny - 1))`. Corners: left is `i = 0`, right `i = nx - 1`, bottom `j = 0`, top `j = ny - 1` (the
//! top is the far end of `v^`). Every particle has mass `mass / (nx ny)`.
//!
//! Springs (each kind only when its parameters are given):
//! - structural: `(i, j)-(i+1, j)` and `(i, j)-(i, j+1)`: `ny (nx - 1) + nx (ny - 1)`;
//! - shear: both diagonals of every cell: `2 (nx - 1)(ny - 1)`;
//! - bend: `(i, j)-(i+2, j)` and `(i, j)-(i, j+2)`: `ny (nx - 2) + nx (ny - 2)`.
//!
//! Triangles: two per cell, `(i, j), (i+1, j), (i+1, j+1)` and `(i, j), (i+1, j+1), (i, j+1)`,
//! counter-clockwise in `(u, v)`: `2 (nx - 1)(ny - 1)`.

use super::{cross, dot, norm, sum_of_products, Size, SpringKind, SpringParams, Structure, Tri};

/// The orientation of the cloth: the directions of its width (`u`) and height (`v`) axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Plane {
    /// `u = x`, `v = y` (horizontal in a z-up world; the only plane in 2D)
    XY,
    /// `u = x`, `v = z` (vertical in a z-up world, a hanging curtain)
    XZ,
    /// `u = y`, `v = z`
    YZ,
    /// any two non-parallel directions (normalised; `v` is made orthogonal to `u`)
    Axes {
        /// width direction
        u: [f64; 3],
        /// height direction
        v: [f64; 3],
    },
}

impl Plane {
    /// The planes that have a name, in the order of [`Plane::NAMES`].
    pub const NAMED: [Plane; 3] = [Plane::XY, Plane::XZ, Plane::YZ];
    /// Their names in scene files: "xy", "xz", "yz".
    pub const NAMES: [&'static str; 3] = ["xy", "xz", "yz"];

    /// The plane named `name` ("xy", "xz" or "yz").
    pub fn from_name(name: &str) -> Option<Plane> {
        Self::NAMES
            .iter()
            .position(|n| *n == name)
            .map(|i| Self::NAMED[i])
    }

    /// The unit axes `(u^, v^)`, or an error for parallel or zero directions.
    pub fn axes(&self) -> Result<([f64; 3], [f64; 3]), String> {
        match *self {
            Plane::XY => Ok(([1.0, 0.0, 0.0], [0.0, 1.0, 0.0])),
            Plane::XZ => Ok(([1.0, 0.0, 0.0], [0.0, 0.0, 1.0])),
            Plane::YZ => Ok(([0.0, 1.0, 0.0], [0.0, 0.0, 1.0])),
            Plane::Axes { u, v } => {
                let lu = norm(u);
                if !(lu.is_finite() && lu > 0.0) {
                    return Err("cloth: plane axis u must be non-zero".into());
                }
                let u = [u[0] / lu, u[1] / lu, u[2] / lu];
                let vu = dot(v, u);
                let w = [v[0] - vu * u[0], v[1] - vu * u[1], v[2] - vu * u[2]];
                let lw = norm(w);
                if !(lw.is_finite() && lw > 1e-12 * norm(v).max(1e-300)) || norm(cross(u, v)) == 0.0 {
                    return Err("cloth: plane axes u and v must not be parallel".into());
                }
                Ok((u, [w[0] / lw, w[1] / lw, w[2] / lw]))
            }
        }
    }
}

/// A corner of the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Corner {
    /// `(0, ny - 1)`
    TopLeft,
    /// `(nx - 1, ny - 1)`
    TopRight,
    /// `(0, 0)`
    BottomLeft,
    /// `(nx - 1, 0)`
    BottomRight,
}

impl Corner {
    /// The four corners, in the order scene-file messages list them.
    pub const ALL: [Corner; 4] = [
        Corner::TopLeft,
        Corner::TopRight,
        Corner::BottomLeft,
        Corner::BottomRight,
    ];

    /// Reads "top-left", "top-right", "bottom-left" or "bottom-right".
    pub fn parse(name: &str) -> Option<Corner> {
        match name {
            "top-left" => Some(Corner::TopLeft),
            "top-right" => Some(Corner::TopRight),
            "bottom-left" => Some(Corner::BottomLeft),
            "bottom-right" => Some(Corner::BottomRight),
            _ => None,
        }
    }
    /// The name ("top-left", ...).
    pub fn name(self) -> &'static str {
        match self {
            Corner::TopLeft => "top-left",
            Corner::TopRight => "top-right",
            Corner::BottomLeft => "bottom-left",
            Corner::BottomRight => "bottom-right",
        }
    }
    /// The particle index of this corner in an `nx x ny` grid.
    pub fn index(self, nx: usize, ny: usize) -> usize {
        match self {
            Corner::TopLeft => (ny - 1) * nx,
            Corner::TopRight => (ny - 1) * nx + nx - 1,
            Corner::BottomLeft => 0,
            Corner::BottomRight => nx - 1,
        }
    }
}

/// A pinned particle of a cloth grid: by index or by corner.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClothPin {
    /// particle `j nx + i`
    Index(usize),
    /// a corner of the grid
    Corner(Corner),
}

impl ClothPin {
    /// Reads a corner name ("top-left", ...) or a particle index ("12").
    pub fn parse(text: &str) -> Option<ClothPin> {
        Corner::parse(text)
            .map(ClothPin::Corner)
            .or_else(|| text.parse().ok().map(ClothPin::Index))
    }
}

/// The description of a cloth grid; build it with [`ClothGrid::build`].
#[derive(Clone, Debug, PartialEq)]
pub struct ClothGrid {
    /// extent along `u` (m, > 0)
    pub width: f64,
    /// extent along `v` (m, > 0)
    pub height: f64,
    /// particles along the width (>= 2)
    pub nx: usize,
    /// particles along the height (>= 2)
    pub ny: usize,
    /// total mass (kg, > 0), shared equally
    pub mass: f64,
    /// spatial dimension: 3, or 2 (then the plane must be [`Plane::XY`])
    pub dim: usize,
    /// orientation
    pub plane: Plane,
    /// position of the bottom-left corner, grid point `(0, 0)` (`dim` numbers used)
    pub origin: [f64; 3],
    /// structural springs, or `None` for none
    pub structural: Option<SpringParams>,
    /// shear springs, or `None` for none
    pub shear: Option<SpringParams>,
    /// bend springs, or `None` for none
    pub bend: Option<SpringParams>,
    /// pinned particles
    pub pins: Vec<ClothPin>,
}

impl ClothGrid {
    /// A `width x height` cloth of `nx x ny` particles and total mass `mass` in the XZ plane (a
    /// curtain in a z-up world) with its bottom-left corner at the origin; structural, shear and
    /// bend springs of `ks = 1e3 N/m`, no damping, nothing pinned.
    pub fn new(width: f64, height: f64, nx: usize, ny: usize, mass: f64) -> Self {
        ClothGrid {
            width,
            height,
            nx,
            ny,
            mass,
            dim: 3,
            plane: Plane::XZ,
            origin: [0.0; 3],
            structural: Some(SpringParams::default()),
            shear: Some(SpringParams::default()),
            bend: Some(SpringParams::default()),
            pins: Vec::new(),
        }
    }

    /// The same grid with the two top corners pinned.
    pub fn pin_top_corners(mut self) -> Self {
        self.pins.push(ClothPin::Corner(Corner::TopLeft));
        self.pins.push(ClothPin::Corner(Corner::TopRight));
        self
    }

    /// Particle index of grid point `(i, j)`.
    pub fn index(&self, i: usize, j: usize) -> usize {
        j * self.nx + i
    }

    /// What the grid makes, by the counts of the module documentation (`None` on overflow;
    /// both counts at least 2).
    pub fn size(&self) -> Option<Size> {
        let (nx, ny) = (self.nx, self.ny);
        let (ax, ay) = (nx.checked_sub(1)?, ny.checked_sub(1)?);
        let cells = ax.checked_mul(ay)?;
        let mut springs = 0usize;
        if self.structural.is_some() {
            springs = sum_of_products(&[&[ny, ax], &[nx, ay]])?;
        }
        if self.shear.is_some() {
            springs = springs.checked_add(cells.checked_mul(2)?)?;
        }
        if self.bend.is_some() {
            let (bx, by) = (nx.saturating_sub(2), ny.saturating_sub(2));
            springs = springs.checked_add(sum_of_products(&[&[ny, bx], &[nx, by]])?)?;
        }
        Some(Size {
            particles: nx.checked_mul(ny)?,
            springs,
            triangles: cells.checked_mul(2)?,
            tetrahedra: 0,
        })
    }

    /// Builds the structure, or says what is wrong with the description (also a grid over the
    /// memory limit).
    pub fn build(&self) -> Result<Structure, String> {
        let (nx, ny) = (self.nx, self.ny);
        if nx < 2 || ny < 2 {
            return Err(format!(
                "cloth: resolution must be at least 2 x 2, found {nx} x {ny}"
            ));
        }
        Size::check(
            self.size(),
            &format!("a cloth of {nx} x {ny}"),
            0.0,
            crate::limits::max_memory(),
        )?;
        if !(self.width.is_finite() && self.width > 0.0 && self.height.is_finite() && self.height > 0.0) {
            return Err(format!(
                "cloth: size must be > 0, found {} x {}",
                self.width, self.height
            ));
        }
        if !(self.mass.is_finite() && self.mass > 0.0) {
            return Err(format!("cloth: mass must be > 0, found {}", self.mass));
        }
        if self.dim != 2 && self.dim != 3 {
            return Err(format!("cloth: dim must be 2 or 3, found {}", self.dim));
        }
        if self.dim == 2 && self.plane != Plane::XY {
            return Err("cloth: a 2D cloth lies in the XY plane".into());
        }
        if self.origin.iter().any(|c| !c.is_finite()) {
            return Err("cloth: origin must be finite".into());
        }
        let (u, v) = self.plane.axes()?;
        let mut s = Structure::new(self.dim);
        for (kind, p) in [
            (SpringKind::Structural, self.structural),
            (SpringKind::Shear, self.shear),
            (SpringKind::Bend, self.bend),
        ] {
            if let Some(p) = p {
                s.set_param(kind, p);
            }
        }
        let uv = self.push_particles(&mut s, u, v);
        for pin in &self.pins {
            let p = match *pin {
                ClothPin::Index(p) => p,
                ClothPin::Corner(c) => c.index(nx, ny),
            };
            if p >= nx * ny {
                return Err(format!(
                    "cloth: pinned particle {p} does not exist ({} particles)",
                    nx * ny
                ));
            }
            s.pin(p);
        }
        self.push_springs(&mut s);
        self.push_triangles(&mut s, &uv);
        Ok(s)
    }

    /// The grid points, `i` fastest, each of an equal share of the mass, along the unit axes
    /// `u`, `v`; returns their rest `(u, v)` coordinates.
    fn push_particles(&self, s: &mut Structure, u: [f64; 3], v: [f64; 3]) -> Vec<[f64; 2]> {
        let (nx, ny) = (self.nx, self.ny);
        let (du, dv) = (self.width / (nx - 1) as f64, self.height / (ny - 1) as f64);
        let m = self.mass / (nx * ny) as f64;
        let mut uv = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let (a, b) = (i as f64 * du, j as f64 * dv);
                let mut q = [0.0; 3];
                for k in 0..3 {
                    q[k] = self.origin[k] + a * u[k] + b * v[k];
                }
                s.push_particle(&q[..self.dim], m);
                uv.push([a, b]);
            }
        }
        uv
    }

    /// Structural, shear and bend springs (each kind when asked for), in that order.
    fn push_springs(&self, s: &mut Structure) {
        let (nx, ny) = (self.nx, self.ny);
        let id = |i: usize, j: usize| self.index(i, j);
        if self.structural.is_some() {
            for j in 0..ny {
                for i in 0..nx - 1 {
                    s.push_spring(id(i, j), id(i + 1, j), SpringKind::Structural);
                }
            }
            for j in 0..ny - 1 {
                for i in 0..nx {
                    s.push_spring(id(i, j), id(i, j + 1), SpringKind::Structural);
                }
            }
        }
        if self.shear.is_some() {
            for j in 0..ny - 1 {
                for i in 0..nx - 1 {
                    s.push_spring(id(i, j), id(i + 1, j + 1), SpringKind::Shear);
                    s.push_spring(id(i + 1, j), id(i, j + 1), SpringKind::Shear);
                }
            }
        }
        if self.bend.is_some() {
            for j in 0..ny {
                for i in 0..nx.saturating_sub(2) {
                    s.push_spring(id(i, j), id(i + 2, j), SpringKind::Bend);
                }
            }
            for j in 0..ny.saturating_sub(2) {
                for i in 0..nx {
                    s.push_spring(id(i, j), id(i, j + 2), SpringKind::Bend);
                }
            }
        }
    }

    /// Two triangles a cell, counter-clockwise in the rest coordinates `uv`.
    fn push_triangles(&self, s: &mut Structure, uv: &[[f64; 2]]) {
        let id = |i: usize, j: usize| self.index(i, j);
        for j in 0..self.ny - 1 {
            for i in 0..self.nx - 1 {
                for t in [
                    [id(i, j), id(i + 1, j), id(i + 1, j + 1)],
                    [id(i, j), id(i + 1, j + 1), id(i, j + 1)],
                ] {
                    s.triangles.push(Tri {
                        v: t,
                        uv: [uv[t[0]], uv[t[1]], uv[t[2]]],
                    });
                }
            }
        }
    }
}
