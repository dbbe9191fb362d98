//! Neighbours of pair forces: a uniform cell grid ("spatial buckets") and a Verlet list with a
//! skin, periodic axes by minimum image.
//!
//! ```text
//! list radius  r_l = r_c + skin
//! build:  bin every active particle into cells of edge >= r_l (counting sort, O(n)), copy the
//!         positions in cell order; for each cell, visit itself and the 13 cells of the half
//!         stencil ((dz, dy, dx) lexicographically > 0: 4 in 2D) and keep each pair closer than
//!         r_l (inside the own cell only the later particle of the cell order): a half list (each
//!         pair once, Newton's third law in the force), stored CSR by rows in cell order
//!         (row r is particle rows[r]; start[r]..start[r+1] into nbr) with the periodic image
//!         of each pair
//! reuse:  while every active particle has moved less than skin/2 since the build, no pair at
//!         distance < r_c can be missing (two particles approach by at most skin), so the force
//!         loops over the list alone: O(n) per step at a fixed density
//! ```
//! Periodic boxes: positions are never wrapped in the state (trajectories stay continuous, and
//! the integrators know nothing of the box). At each build every particle gets a wrap offset
//! `w_i = L floor(x_i / L)` on each periodic axis, the grid bins the wrapped positions
//! `x_i - w_i` in `[0, L)`, and each pair keeps the image shift `s in {-1, 0, 1}^3` (code 0..27) of
//! its minimum image at the build: `d_ij = (x_i - w_i) - (x_j - w_j) + s L`. On a periodic axis of
//! at least 3 cells the image is the one of the cell offset (a neighbour cell across the box edge
//! is its periodic image); an axis too short for 3 cells is one cell, and each candidate takes its
//! minimum image on it by rounding. Either way each pair is found once. While the list lives
//! (moves below skin/2) that image stays the minimum one, since `r_l <= L/2` is required (the skin
//! is reduced to fit, and a box with `L < 2 r_c` refused when the list is made:
//! [`NeighborList::new`]).
//!
//! Open axes: the grid spans the bounding box of the active positions at the build. The number
//! of cells is capped at `max(64, 2 n)` (larger cells when the particles are spread far apart),
//! so a build is O(n) in time and memory whatever the positions. Non-finite positions give an
//! empty list (the run's non-finite state check reports them).
//!
//! Activity: [`NeighborList::build`] takes `Option<&[bool]>` (all particles active when `None`);
//! inactive particles are in no pair and own no row.

/// A box with periodic axes (`size` is read on the periodic ones only).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeriodicBox {
    /// edge lengths (m)
    pub size: [f64; 3],
    /// which axes wrap
    pub periodic: [bool; 3],
}

/// What is wrong with a neighbour-list request.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NeighborError {
    /// a periodic axis shorter than twice the list radius: the minimum image would not be unique
    #[error("box axis {axis} has length {length}, which must be at least twice the cutoff ({cutoff}) for the minimum image")]
    BoxTooSmall {
        /// the axis (0, 1, 2)
        axis: usize,
        /// its length
        length: f64,
        /// the pair cutoff
        cutoff: f64,
    },
}

/// A half Verlet list on a cell grid (see the module documentation).
#[derive(Clone, Debug)]
pub struct NeighborList {
    dim: usize,
    cutoff: f64,
    skin: f64,
    pbox: Option<PeriodicBox>,
    /// the particle of each row, in cell order (the active particles only)
    pub rows: Vec<u32>,
    /// `start[r]..start[r + 1]` are row `r`'s entries of [`Self::nbr`] and [`Self::img`]
    pub start: Vec<u32>,
    /// the neighbours of each row's particle
    pub nbr: Vec<u32>,
    /// each pair's periodic image code (`0..27`, see [`Self::shift`])
    pub img: Vec<u8>,
    shifts: [[f64; 3]; 27],
    /// wrap offset of every position coordinate at the build (zero on open axes)
    pub wrap: Vec<f64>,
    x_ref: Vec<f64>,
    epoch: u64,
    checked: u64,
    cell_start: Vec<u32>,
    cell_of: Vec<u32>,
    /// wrapped positions, by particle (`dim` a particle), then in cell order (3 a particle)
    wrapped: Vec<f64>,
    xs: Vec<[f64; 3]>,
}

/// How an axis of the grid treats neighbours.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Wrap {
    /// clipped at the grid's ends
    Open,
    /// periodic with at least 3 cells: the image is the cell offset's
    Cells,
    /// periodic and a single cell: each candidate's minimum image by rounding
    Round,
}

/// One axis of the grid: origin, cell edge, cell count, how it wraps, the box length.
#[derive(Clone, Copy, Debug)]
struct Axis {
    lo: f64,
    cell: f64,
    n: usize,
    wrap: Wrap,
    length: f64,
}

impl Axis {
    fn index(&self, x: f64) -> usize {
        let c = ((x - self.lo) / self.cell).floor();
        if c >= 0.0 {
            (c as usize).min(self.n - 1)
        } else {
            0
        }
    }
    /// The neighbour cell at `c + off` and its image digit (0, 1, 2 for `s = -1, 0, 1`), or
    /// `None` off an open grid.
    fn neighbour(&self, c: usize, off: i64) -> Option<(usize, usize)> {
        let cc = c as i64 + off;
        let n = self.n as i64;
        match self.wrap {
            Wrap::Round | Wrap::Open if cc < 0 || cc >= n => None,
            Wrap::Cells if cc < 0 => Some(((cc + n) as usize, 2)),
            Wrap::Cells if cc >= n => Some(((cc - n) as usize, 0)),
            _ => Some((cc as usize, 1)),
        }
    }
}

/// The half stencil: offsets `(dx, dy, dz)` with `(dz, dy, dx) > 0` lexicographically, in 3D
/// (13) or in the plane `dz = 0` (4).
fn half_stencil(dim: usize) -> impl Iterator<Item = [i64; 3]> {
    let zs: &[i64] = if dim == 3 { &[0, 1] } else { &[0] };
    zs.iter().flat_map(move |&dz| {
        [-1i64, 0, 1].into_iter().flat_map(move |dy| {
            [-1i64, 0, 1]
                .into_iter()
                .map(move |dx| [dx, dy, dz])
                .filter(|o| (o[2], o[1], o[0]) > (0, 0, 0))
        })
    })
}

impl NeighborList {
    /// An empty list for pairs closer than `cutoff` with the skin `skin` (both in m, `> 0` and
    /// `>= 0`), in `dim` dimensions, in `pbox` when some axes are periodic. The skin is reduced so
    /// that `cutoff + skin <= L/2` on every periodic axis; a box with `L < 2 cutoff` is refused.
    pub fn new(dim: usize, cutoff: f64, skin: f64, pbox: Option<PeriodicBox>) -> Result<Self, NeighborError> {
        let mut skin = skin.max(0.0);
        let mut shifts = [[0.0; 3]; 27];
        if let Some(b) = pbox {
            for axis in 0..dim {
                if !b.periodic[axis] {
                    continue;
                }
                let length = b.size[axis];
                if length.is_nan() || length < 2.0 * cutoff {
                    return Err(NeighborError::BoxTooSmall { axis, length, cutoff });
                }
                skin = skin.min(0.5 * length - cutoff);
            }
            for (code, s) in shifts.iter_mut().enumerate() {
                let sk = [code % 3, (code / 3) % 3, code / 9];
                for a in 0..dim {
                    if b.periodic[a] {
                        s[a] = (sk[a] as f64 - 1.0) * b.size[a];
                    }
                }
            }
        }
        Ok(NeighborList {
            dim,
            cutoff,
            skin,
            pbox,
            rows: Vec::new(),
            start: vec![0],
            nbr: Vec::new(),
            img: Vec::new(),
            shifts,
            wrap: Vec::new(),
            x_ref: Vec::new(),
            epoch: 0,
            checked: 0,
            cell_start: Vec::new(),
            cell_of: Vec::new(),
            wrapped: Vec::new(),
            xs: Vec::new(),
        })
    }

    /// The pair cutoff `r_c` (m).
    pub fn cutoff(&self) -> f64 {
        self.cutoff
    }
    /// The skin in use (m; possibly reduced to fit the box).
    pub fn skin(&self) -> f64 {
        self.skin
    }
    /// How many times the list was built: its pattern version (0 before the first build).
    pub fn epoch(&self) -> u64 {
        self.epoch
    }
    /// Number of pairs in the list (within `r_c + skin` at the build).
    pub fn pairs(&self) -> usize {
        self.nbr.len()
    }
    /// Candidate distances computed by all builds so far (the build's work count).
    pub fn checked(&self) -> u64 {
        self.checked
    }
    /// The image shift of code `c` (`d_ij = x_i - w_i - (x_j - w_j) + shift(c)`).
    #[inline(always)]
    pub fn shift(&self, c: u8) -> &[f64; 3] {
        &self.shifts[c as usize]
    }
    /// `d` replaced by its minimum image on the periodic axes.
    pub fn min_image(&self, d: &mut [f64; 3]) {
        if let Some(b) = self.pbox {
            for a in 0..self.dim {
                if b.periodic[a] {
                    d[a] -= b.size[a] * (d[a] / b.size[a]).round();
                }
            }
        }
    }
    /// The pairs `(i, j, image code)` of the list, row by row.
    pub fn iter_pairs(&self) -> impl Iterator<Item = (usize, usize, u8)> + '_ {
        self.rows.iter().enumerate().flat_map(move |(r, &i)| {
            let (s, e) = (self.start[r] as usize, self.start[r + 1] as usize);
            self.nbr[s..e]
                .iter()
                .zip(&self.img[s..e])
                .map(move |(&j, &c)| (i as usize, j as usize, c))
        })
    }

    /// Whether the list must be rebuilt for positions `x`: never built, another particle count,
    /// or some particle moved more than half the skin since the build.
    pub fn needs_rebuild(&self, x: &[f64]) -> bool {
        self.needs_rebuild_within(x, 0.0)
    }

    /// [`Self::needs_rebuild`] with a look-ahead: true also when some particle moved more than
    /// `skin/2 - margin` (a step that moves no particle more than `margin` will then need no
    /// rebuild inside it).
    pub fn needs_rebuild_within(&self, x: &[f64], margin: f64) -> bool {
        if self.epoch == 0 || x.len() != self.x_ref.len() {
            return true;
        }
        let lim = (0.5 * self.skin - margin.max(0.0)).max(0.0).powi(2);
        let d = self.dim;
        x.chunks_exact(d).zip(self.x_ref.chunks_exact(d)).any(|(a, b)| {
            let mut s = 0.0;
            for k in 0..d {
                let e = a[k] - b[k];
                s += e * e;
            }
            s > lim
        })
    }

    /// Marks the list out of date: the next [`Self::needs_rebuild`] is true.
    pub fn invalidate(&mut self) {
        self.x_ref.clear();
    }

    /// Rebuilds the list at the positions `x` (`dim` coordinates a particle) of the particles
    /// `active` marks (all when `None`). Reuses its arrays: it allocates only when they grow.
    pub fn build(&mut self, x: &[f64], active: Option<&[bool]>) {
        let d = self.dim;
        let n = x.len() / d;
        let is_active = |i: usize| active.is_none_or(|a| a.get(i).copied().unwrap_or(false));
        self.epoch += 1;
        self.x_ref.clear();
        self.x_ref.extend_from_slice(&x[..n * d]);
        self.compute_wrap(x, n);
        self.rows.clear();
        self.start.clear();
        self.start.push(0);
        self.nbr.clear();
        self.img.clear();
        let Some(axes) = self.grid(n, &is_active) else {
            return;
        };
        self.bin(n, &axes, &is_active);
        self.collect(&axes);
    }

    fn compute_wrap(&mut self, x: &[f64], n: usize) {
        let d = self.dim;
        self.wrap.clear();
        self.wrap.resize(n * d, 0.0);
        self.wrapped.clear();
        self.wrapped.extend_from_slice(&x[..n * d]);
        if let Some(b) = self.pbox {
            for a in 0..d {
                if !b.periodic[a] {
                    continue;
                }
                let l = b.size[a];
                for i in 0..n {
                    let w = l * (x[i * d + a] / l).floor();
                    if w.is_finite() {
                        self.wrap[i * d + a] = w;
                        // rounding may give exactly l: keep the wrapped value in [0, l)
                        let y = x[i * d + a] - w;
                        self.wrapped[i * d + a] = if y >= l { y - l } else { y.max(0.0) };
                        if y >= l {
                            self.wrap[i * d + a] += l;
                        }
                    }
                }
            }
        }
    }

    /// The grid's axes over the wrapped positions, or `None` when a position is not finite or
    /// no particle is active.
    fn grid(&self, n: usize, is_active: &dyn Fn(usize) -> bool) -> Option<[Axis; 3]> {
        let d = self.dim;
        let rl = (self.cutoff + self.skin) * (1.0 + 1e-9);
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let mut count = 0usize;
        for i in (0..n).filter(|&i| is_active(i)) {
            count += 1;
            for a in 0..d {
                let v = self.wrapped[i * d + a];
                if !v.is_finite() {
                    return None;
                }
                lo[a] = lo[a].min(v);
                hi[a] = hi[a].max(v);
            }
        }
        if count == 0 {
            return None;
        }
        let one = Axis {
            lo: 0.0,
            cell: 1.0,
            n: 1,
            wrap: Wrap::Open,
            length: 0.0,
        };
        let mut axes = [one; 3];
        for a in 0..d {
            let periodic = self.pbox.is_some_and(|b| b.periodic[a]);
            let (l0, extent) = if periodic {
                (0.0, self.pbox.map_or(0.0, |b| b.size[a]))
            } else {
                (lo[a], hi[a] - lo[a])
            };
            let cells = (extent / rl).floor().clamp(1.0, 1e9) as usize;
            let wrap = if !periodic {
                Wrap::Open
            } else if cells >= 3 {
                Wrap::Cells
            } else {
                Wrap::Round
            };
            axes[a] = Axis {
                lo: l0,
                cell: 1.0,
                n: cells,
                wrap,
                length: extent,
            };
        }
        let cap = (2 * count).max(64) as f64;
        let total: f64 = axes[..d].iter().map(|ax| ax.n as f64).product();
        if total > cap {
            let f = (total / cap).powf(1.0 / d as f64);
            for ax in &mut axes[..d] {
                ax.n = ((ax.n as f64 / f).floor() as usize).max(1);
            }
        }
        for ax in &mut axes[..d] {
            if ax.wrap != Wrap::Open && ax.n < 3 {
                (ax.n, ax.wrap) = (1, Wrap::Round);
            }
            ax.cell = if ax.length > 0.0 {
                ax.length / ax.n as f64
            } else {
                1.0
            };
        }
        Some(axes)
    }

    /// Counting sort of the active particles into cells: `rows` (the particles in cell order),
    /// `cell_start` and the positions in cell order `xs`.
    fn bin(&mut self, n: usize, axes: &[Axis; 3], is_active: &dyn Fn(usize) -> bool) {
        let d = self.dim;
        let n_cells = axes[0].n * axes[1].n * axes[2].n;
        self.cell_of.clear();
        self.cell_of.resize(n, u32::MAX);
        self.cell_start.clear();
        self.cell_start.resize(n_cells + 1, 0);
        for i in (0..n).filter(|&i| is_active(i)) {
            let mut c = 0usize;
            for a in (0..d).rev() {
                c = c * axes[a].n + axes[a].index(self.wrapped[i * d + a]);
            }
            self.cell_of[i] = c as u32;
            self.cell_start[c + 1] += 1;
        }
        for c in 0..n_cells {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        let filled = self.cell_start[n_cells] as usize;
        self.rows.resize(filled, 0);
        self.xs.clear();
        self.xs.resize(filled, [0.0; 3]);
        for i in 0..n {
            let c = self.cell_of[i];
            if c != u32::MAX {
                // `cell_start[c]` walks through cell c; shifted back below
                let slot = self.cell_start[c as usize] as usize;
                self.rows[slot] = i as u32;
                self.xs[slot][..d].copy_from_slice(&self.wrapped[i * d..i * d + d]);
                self.cell_start[c as usize] += 1;
            }
        }
        for c in (1..=n_cells).rev() {
            self.cell_start[c] = self.cell_start[c - 1];
        }
        self.cell_start[0] = 0;
    }

    /// The half list from the binned particles, row by row in cell order.
    fn collect(&mut self, axes: &[Axis; 3]) {
        let rl2 = (self.cutoff + self.skin).powi(2);
        let mut stencil = [[0i64; 3]; 13];
        let mut k = 0;
        for o in half_stencil(self.dim) {
            stencil[k] = o;
            k += 1;
        }
        let stencil = &stencil[..k];
        let mut around = [(0usize, 0usize); 13];
        let (nx, ny) = (axes[0].n, axes[1].n);
        for c in 0..nx * ny * axes[2].n {
            let cc = [c % nx, (c / nx) % ny, c / (nx * ny)];
            let mut m = 0;
            'offsets: for o in stencil {
                let (mut cell, mut code, mut mult, mut stride) = (0, 0, 1, 1);
                for a in 0..3 {
                    let Some((k, digit)) = axes[a].neighbour(cc[a], o[a]) else {
                        continue 'offsets;
                    };
                    cell += k * stride;
                    code += digit * mult;
                    stride *= axes[a].n;
                    mult *= 3;
                }
                around[m] = (cell, code);
                m += 1;
            }
            let (s, e) = (self.cell_start[c] as usize, self.cell_start[c + 1] as usize);
            for p in s..e {
                self.scan(p, p + 1, e, 13, axes, rl2);
                for &(cell, code) in &around[..m] {
                    let (s2, e2) = (self.cell_start[cell] as usize, self.cell_start[cell + 1] as usize);
                    self.scan(p, s2, e2, code, axes, rl2);
                }
                self.start.push(self.nbr.len() as u32);
            }
        }
    }

    /// The pairs of slot `p` with the slots `s..e` (cell-offset image `code`) closer than
    /// `sqrt(rl2)`.
    #[inline]
    fn scan(&mut self, p: usize, s: usize, e: usize, code: usize, axes: &[Axis; 3], rl2: f64) {
        let sh = self.shifts[code];
        let xi = self.xs[p];
        let round = axes.iter().any(|a| a.wrap == Wrap::Round);
        self.checked += (e - s) as u64;
        for q in s..e {
            let xj = self.xs[q];
            let mut d = [
                xi[0] - xj[0] + sh[0],
                xi[1] - xj[1] + sh[1],
                xi[2] - xj[2] + sh[2],
            ];
            let mut code = code;
            if round {
                code = self.round_image(&mut d, code, axes);
            }
            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < rl2 {
                self.nbr.push(self.rows[q]);
                self.img.push(code as u8);
            }
        }
    }

    /// The minimum image on the one-cell periodic axes: `d` and the code updated.
    fn round_image(&self, d: &mut [f64; 3], mut code: usize, axes: &[Axis; 3]) -> usize {
        let mut mult = 1;
        for a in 0..3 {
            if axes[a].wrap == Wrap::Round {
                let l = axes[a].length;
                let s = -(d[a] / l).round().clamp(-1.0, 1.0);
                d[a] += s * l;
                // the digit of this axis was 1 (offset 0): it becomes s + 1
                code = code - mult + (s + 1.0) as usize * mult;
            }
            mult *= 3;
        }
        code
    }
}
