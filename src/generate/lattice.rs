//! A 3D lattice (a jelly cube) of `nx x ny x nz` particles.
//!
//! Lattice point `(i, j, k)` is particle `p = (k ny + j) nx + i`, at
//! `origin + (i sx / (nx - 1), j sy / (ny - 1), k sz / (nz - 1))`; every particle has mass
//! `mass / (nx ny nz)`. With `C = (nx - 1)(ny - 1)(nz - 1)` cells:
//! - structural springs along the lattice edges: `(nx-1) ny nz + nx (ny-1) nz + nx ny (nz-1)`;
//! - shear braces across every face of every cell (both diagonals, each face once):
//!   `2 [(nx-1)(ny-1) nz + (nx-1) ny (nz-1) + nx (ny-1)(nz-1)]`, and across the body of every
//!   cell (its four body diagonals): `4 C`;
//! - bend springs `(i, i+2)` along each axis: `(nx-2) ny nz + nx (ny-2) nz + nx ny (nz-2)`;
//! - tetrahedra: `5 C` or `6 C` ([`TetSplit`]), positively oriented, filling the box exactly.

use super::{cross, dot, sub, sum_of_products, Size, SpringKind, SpringParams, Structure};

/// How each cell is cut into tetrahedra.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TetSplit {
    /// 5 per cell: four corner tetrahedra and a central one of a third of the cell's volume; the
    /// choice of corners alternates with the parity of `i + j + k`, so neighbouring cells agree on
    /// their shared faces
    Five,
    /// 6 per cell (Kuhn/Freudenthal): all share the cell diagonal `(i, j, k)-(i+1, j+1, k+1)`; the
    /// same cut in every cell, conforming across faces
    Six,
}

impl TetSplit {
    /// Both splits, in the order of [`TetSplit::NAMES`].
    pub const ALL: [TetSplit; 2] = [TetSplit::Five, TetSplit::Six];
    /// Their names in scene files: "five", "six".
    pub const NAMES: [&'static str; 2] = ["five", "six"];

    /// The name in scene files.
    pub fn name(self) -> &'static str {
        match self {
            TetSplit::Five => Self::NAMES[0],
            TetSplit::Six => Self::NAMES[1],
        }
    }

    /// The split named `name` ("five" or "six").
    pub fn from_name(name: &str) -> Option<TetSplit> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// The description of a lattice; build it with [`Lattice::build`].
#[derive(Clone, Debug, PartialEq)]
pub struct Lattice {
    /// particles along x, y, z (each >= 2)
    pub n: [usize; 3],
    /// extent along x, y, z (m, each > 0)
    pub size: [f64; 3],
    /// position of the corner `(0, 0, 0)`
    pub origin: [f64; 3],
    /// total mass (kg, > 0), shared equally
    pub mass: f64,
    /// edge springs, or `None` for none
    pub structural: Option<SpringParams>,
    /// parameters of the diagonal braces (used when `face_diagonals` or `body_diagonals`)
    pub shear: SpringParams,
    /// braces across the faces of the cells
    pub face_diagonals: bool,
    /// braces across the bodies of the cells
    pub body_diagonals: bool,
    /// second-neighbour springs along the axes, or `None` for none
    pub bend: Option<SpringParams>,
    /// tetrahedra, or `None` for none
    pub tets: Option<TetSplit>,
    /// pinned particles (indices)
    pub pins: Vec<usize>,
}

impl Lattice {
    /// An `nx x ny x nz` lattice filling the box `size` from the origin, of total mass `mass`, with
    /// edge springs and face and body braces of `ks = 1e3 N/m`, no bend springs, 5 tetrahedra per
    /// cell, nothing pinned.
    pub fn new(n: [usize; 3], size: [f64; 3], mass: f64) -> Self {
        Lattice {
            n,
            size,
            origin: [0.0; 3],
            mass,
            structural: Some(SpringParams::default()),
            shear: SpringParams::default(),
            face_diagonals: true,
            body_diagonals: true,
            bend: None,
            tets: Some(TetSplit::Five),
            pins: Vec::new(),
        }
    }

    /// Particle index of lattice point `(i, j, k)`.
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.n[1] + j) * self.n[0] + i
    }

    /// What the lattice makes, by the counts of the module documentation (`None` on overflow;
    /// every count at least 2).
    pub fn size(&self) -> Option<Size> {
        let [nx, ny, nz] = self.n;
        let (ax, ay, az) = (nx.checked_sub(1)?, ny.checked_sub(1)?, nz.checked_sub(1)?);
        let cells = crate::limits::product(&[ax, ay, az])?;
        let mut springs = 0usize;
        if self.structural.is_some() {
            springs = sum_of_products(&[&[ax, ny, nz], &[nx, ay, nz], &[nx, ny, az]])?;
        }
        if self.face_diagonals {
            let faces = sum_of_products(&[&[ax, ay, nz], &[ax, ny, az], &[nx, ay, az]])?;
            springs = springs.checked_add(faces.checked_mul(2)?)?;
        }
        if self.body_diagonals {
            springs = springs.checked_add(cells.checked_mul(4)?)?;
        }
        if self.bend.is_some() {
            let (bx, by, bz) = (nx.saturating_sub(2), ny.saturating_sub(2), nz.saturating_sub(2));
            springs =
                springs.checked_add(sum_of_products(&[&[bx, ny, nz], &[nx, by, nz], &[nx, ny, bz]])?)?;
        }
        let tetrahedra = match self.tets {
            None => 0,
            Some(TetSplit::Five) => cells.checked_mul(5)?,
            Some(TetSplit::Six) => cells.checked_mul(6)?,
        };
        Some(Size {
            particles: crate::limits::product(&self.n)?,
            springs,
            triangles: 0,
            tetrahedra,
        })
    }

    /// The description's own checks: resolution, memory, size and mass.
    fn check(&self) -> Result<(), String> {
        let [nx, ny, nz] = self.n;
        if nx < 2 || ny < 2 || nz < 2 {
            return Err(format!(
                "lattice: resolution must be at least 2 x 2 x 2, found {nx} x {ny} x {nz}"
            ));
        }
        Size::check(
            self.size(),
            &format!("a lattice of {nx} x {ny} x {nz}"),
            0.0,
            crate::limits::max_memory(),
        )?;
        if self.size.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(format!("lattice: size must be > 0, found {:?}", self.size));
        }
        if !(self.mass.is_finite() && self.mass > 0.0) {
            return Err(format!("lattice: mass must be > 0, found {}", self.mass));
        }
        Ok(())
    }

    /// Builds the structure, or says what is wrong with the description (also a lattice over the
    /// memory limit).
    pub fn build(&self) -> Result<Structure, String> {
        self.check()?;
        let mut s = Structure::new(3);
        if let Some(p) = self.structural {
            s.set_param(SpringKind::Structural, p);
        }
        s.set_param(SpringKind::Shear, self.shear);
        if let Some(p) = self.bend {
            s.set_param(SpringKind::Bend, p);
        }
        self.push_particles(&mut s);
        let n_all = s.n_particles();
        for &p in &self.pins {
            if p >= n_all {
                return Err(format!(
                    "lattice: pinned particle {p} does not exist ({n_all} particles)"
                ));
            }
            s.pin(p);
        }
        self.push_springs(&mut s);
        if let Some(split) = self.tets {
            self.push_tetrahedra(&mut s, split);
        }
        Ok(s)
    }

    /// Particle index of lattice point `(i, j, k)`.
    fn id(&self, i: usize, j: usize, k: usize) -> usize {
        let [nx, ny, _] = self.n;
        (k * ny + j) * nx + i
    }

    /// The lattice points, `i` fastest, each of an equal share of the mass.
    fn push_particles(&self, s: &mut Structure) {
        let [nx, ny, nz] = self.n;
        let m = self.mass / (nx * ny * nz) as f64;
        let h = [
            self.size[0] / (nx - 1) as f64,
            self.size[1] / (ny - 1) as f64,
            self.size[2] / (nz - 1) as f64,
        ];
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let q = [
                        self.origin[0] + i as f64 * h[0],
                        self.origin[1] + j as f64 * h[1],
                        self.origin[2] + k as f64 * h[2],
                    ];
                    s.push_particle(&q, m);
                }
            }
        }
    }

    /// A spring of `kind` from `base + from` to `base + to` for every base point where both exist.
    fn links(&self, s: &mut Structure, from: [usize; 3], to: [usize; 3], kind: SpringKind) {
        let n = self.n;
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let base = [i, j, k];
                    if (0..3).all(|c| base[c] + from[c].max(to[c]) < n[c]) {
                        let p = self.id(i + from[0], j + from[1], k + from[2]);
                        let q = self.id(i + to[0], j + to[1], k + to[2]);
                        s.push_spring(p, q, kind);
                    }
                }
            }
        }
    }

    /// Structural springs along each axis, face and body braces, bend springs along each axis
    /// (each when asked for), in that order.
    fn push_springs(&self, s: &mut Structure) {
        let z = [0, 0, 0];
        if self.structural.is_some() {
            for axis in 0..3 {
                let mut e = [0; 3];
                e[axis] = 1;
                self.links(s, z, e, SpringKind::Structural);
            }
        }
        if self.face_diagonals {
            // the face spanned by axes a < b: (0,0)-(1,1) and (1,0)-(0,1)
            for (a, b) in [(0, 1), (0, 2), (1, 2)] {
                let mut ea = [0; 3];
                ea[a] = 1;
                let mut eb = [0; 3];
                eb[b] = 1;
                let mut ab = [0; 3];
                ab[a] = 1;
                ab[b] = 1;
                self.links(s, z, ab, SpringKind::Shear);
                self.links(s, ea, eb, SpringKind::Shear);
            }
        }
        if self.body_diagonals {
            for (from, to) in [
                ([0, 0, 0], [1, 1, 1]),
                ([1, 0, 0], [0, 1, 1]),
                ([0, 1, 0], [1, 0, 1]),
                ([0, 0, 1], [1, 1, 0]),
            ] {
                self.links(s, from, to, SpringKind::Shear);
            }
        }
        if self.bend.is_some() {
            for axis in 0..3 {
                let mut e = [0; 3];
                e[axis] = 2;
                self.links(s, z, e, SpringKind::Bend);
            }
        }
    }

    /// The tetrahedra of every cell, positively oriented.
    fn push_tetrahedra(&self, s: &mut Structure, split: TetSplit) {
        let [nx, ny, nz] = self.n;
        for k in 0..nz - 1 {
            for j in 0..ny - 1 {
                for i in 0..nx - 1 {
                    let corner = |c: usize| self.id(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
                    for t in cell_tetrahedra(split, (i + j + k) % 2 == 0) {
                        let mut tet = t.map(corner);
                        let x = |p: usize| s.point3(p);
                        let vol = dot(
                            sub(x(tet[1]), x(tet[0])),
                            cross(sub(x(tet[2]), x(tet[0])), sub(x(tet[3]), x(tet[0]))),
                        );
                        if vol < 0.0 {
                            tet.swap(2, 3);
                        }
                        s.tetrahedra.push(tet);
                    }
                }
            }
        }
    }
}

/// The tetrahedra of one cell as its corners `c` (bit 0: `+i`, bit 1: `+j`, bit 2: `+k`); `even`:
/// `i + j + k` is even (the five-split alternates with it).
fn cell_tetrahedra(split: TetSplit, even: bool) -> Vec<[usize; 4]> {
    let mut cell = Vec::with_capacity(6);
    match split {
        TetSplit::Six => {
            // paths 0 -> e_a -> e_a + e_b -> 7 over the permutations (a, b, c)
            for (a, b) in [(1, 2), (1, 4), (2, 1), (2, 4), (4, 1), (4, 2)] {
                cell.push([0, a, a | b, 7]);
            }
        }
        TetSplit::Five => {
            // corner tetrahedra at the corners of one parity, the central one on the other four
            // corners
            let tips: [usize; 4] = if even { [1, 2, 4, 7] } else { [0, 3, 5, 6] };
            for t in tips {
                cell.push([t, t ^ 1, t ^ 2, t ^ 4]);
            }
            let centre: [usize; 4] = if even { [0, 3, 5, 6] } else { [1, 2, 4, 7] };
            cell.push(centre);
        }
    }
    cell
}
