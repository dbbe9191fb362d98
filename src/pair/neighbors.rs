//! Neighbours of pair forces: a uniform cell grid ("spatial buckets") and a Verlet list with a
//! skin, periodic axes by minimum image.
//!
//! ```text
//! list radius  r_l = r_c + skin
//! build:  bin every active particle into cells of edge >= r_l (counting sort, O(n)); for each
//!         particle i, visit the <= 27 cells around its own (9 in 2D) and keep each j > i with
//!         |d_ij| < r_l: a half list (each pair once, Newton's third law in the force), stored
//!         CSR (start[i]..start[i+1] into nbr) with the periodic image of each pair
//! reuse:  while every active particle has moved less than skin/2 since the build, no pair at
//!         distance < r_c can be missing (two particles approach by at most skin), so the force
//!         loops over the list alone: O(n) per step at a fixed density
//! ```
//! Periodic boxes: positions are never wrapped in the state (trajectories stay continuous, and
//! the integrators know nothing of the box). At each build every particle gets a wrap offset
//! `w_i = L floor(x_i / L)` on each periodic axis, the grid bins the wrapped positions
//! `x_i - w_i` in `[0, L)`, and each pair keeps the image shift `s in {-1, 0, 1}^3` (code 0..27) of
//! its minimum image at the build: `d_ij = (x_i - w_i) - (x_j - w_j) + s L`. While the list lives
//! (moves below skin/2) that image stays the minimum one, since `r_l <= L/2` is required (checked
//! when the list is made: [`NeighborList::new`]). On a periodic axis with fewer than 3 cells the
//! neighbouring cells are deduplicated, so no pair is found twice.
//!
//! Open axes: the grid spans the bounding box of the active positions at the build. The number
//! of cells is capped at `max(64, 2 n)` (larger cells when the particles are spread far apart),
//! so a build is O(n) in time and memory whatever the positions. Non-finite positions give an
//! empty list (the run's non-finite state check reports them).
//!
//! Activity: [`NeighborList::build`] takes `Option<&[bool]>` (all particles active when `None`);
//! inactive particles are in no pair.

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
    /// `start[i]..start[i + 1]` are particle `i`'s entries of [`Self::nbr`] and [`Self::img`]
    pub start: Vec<u32>,
    /// the neighbours `j > i` of each particle `i`
    pub nbr: Vec<u32>,
    /// each pair's periodic image code (`0..27`, see [`Self::shift`])
    pub img: Vec<u8>,
    shifts: [[f64; 3]; 27],
    /// wrap offset of every position coordinate at the build (zero on open axes)
    pub wrap: Vec<f64>,
    x_ref: Vec<f64>,
    epoch: u64,
    cell_of: Vec<u32>,
    cell_start: Vec<u32>,
    sorted: Vec<u32>,
    wrapped: Vec<f64>,
}

/// One axis of the grid: origin, cell edge, cell count, periodic or not.
#[derive(Clone, Copy, Debug)]
struct Axis {
    lo: f64,
    cell: f64,
    n: usize,
    periodic: bool,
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
    /// The distinct cells at `c - 1, c, c + 1` (wrapped or clipped); returns how many.
    fn around(&self, c: usize, out: &mut [usize; 3]) -> usize {
        let mut k = 0;
        for off in [-1i64, 0, 1] {
            let mut cc = c as i64 + off;
            if self.periodic {
                cc = cc.rem_euclid(self.n as i64);
            } else if cc < 0 || cc >= self.n as i64 {
                continue;
            }
            let cc = cc as usize;
            if !out[..k].contains(&cc) {
                out[k] = cc;
                k += 1;
            }
        }
        k
    }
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
                if !(length >= 2.0 * cutoff) {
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
            start: vec![0],
            nbr: Vec::new(),
            img: Vec::new(),
            shifts,
            wrap: Vec::new(),
            x_ref: Vec::new(),
            epoch: 0,
            cell_of: Vec::new(),
            cell_start: Vec::new(),
            sorted: Vec::new(),
            wrapped: Vec::new(),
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
    /// The image shift of code `c` (`d_ij = x_i - w_i - (x_j - w_j) + shift(c)`).
    #[inline(always)]
    pub fn shift(&self, c: u8) -> &[f64; 3] {
        &self.shifts[c as usize]
    }
    /// The number of particles of the last build.
    pub fn particles(&self) -> usize {
        self.start.len() - 1
    }

    /// Whether the list must be rebuilt for positions `x`: never built, another particle count,
    /// or some particle moved more than half the skin since the build.
    pub fn needs_rebuild(&self, x: &[f64]) -> bool {
        if self.epoch == 0 || x.len() != self.x_ref.len() {
            return true;
        }
        let lim = 0.25 * self.skin * self.skin;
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
        self.start.clear();
        self.start.push(0);
        self.nbr.clear();
        self.img.clear();
        let Some(axes) = self.grid(n, &is_active) else {
            self.start.resize(n + 1, 0);
            return;
        };
        self.bin(n, &axes, &is_active);
        self.collect(n, &axes, &is_active);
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
                        self.wrapped[i * d + a] = x[i * d + a] - w;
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
        let mut axes = [Axis { lo: 0.0, cell: 1.0, n: 1, periodic: false }; 3];
        for a in 0..d {
            let periodic = self.pbox.is_some_and(|b| b.periodic[a]);
            let (l0, extent) = if periodic {
                (0.0, self.pbox.map_or(0.0, |b| b.size[a]))
            } else {
                (lo[a], hi[a] - lo[a])
            };
            let cells = (extent / rl).floor().clamp(1.0, 1e9) as usize;
            axes[a] = Axis { lo: l0, cell: 1.0, n: cells, periodic };
        }
        let cap = (2 * count).max(64) as f64;
        let total: f64 = axes[..d].iter().map(|ax| ax.n as f64).product();
        if total > cap {
            let f = (total / cap).powf(1.0 / d as f64);
            for ax in &mut axes[..d] {
                ax.n = ((ax.n as f64 / f).floor() as usize).max(1);
            }
        }
        for a in 0..d {
            let periodic = axes[a].periodic;
            let extent = if periodic {
                self.pbox.map_or(0.0, |b| b.size[a])
            } else {
                hi[a] - lo[a]
            };
            axes[a].cell = if extent > 0.0 { extent / axes[a].n as f64 } else { 1.0 };
        }
        Some(axes)
    }

    /// Counting sort of the active particles into cells.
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
        self.sorted.clear();
        self.sorted.resize(filled, 0);
        let mut fill = std::mem::take(&mut self.cell_start);
        for i in 0..n {
            let c = self.cell_of[i];
            if c != u32::MAX {
                self.sorted[fill[c as usize] as usize] = i as u32;
                fill[c as usize] += 1;
            }
        }
        // `fill[c]` is now the end of cell c: shift back to starts
        for c in (1..=n_cells).rev() {
            fill[c] = fill[c - 1];
        }
        fill[0] = 0;
        self.cell_start = fill;
    }

    /// The half list from the binned particles.
    fn collect(&mut self, n: usize, axes: &[Axis; 3], is_active: &dyn Fn(usize) -> bool) {
        let d = self.dim;
        let rl2 = (self.cutoff + self.skin).powi(2);
        let size = self.pbox.map_or([0.0; 3], |b| b.size);
        for i in 0..n {
            if is_active(i) {
                let c = self.cell_of[i] as usize;
                let cc = [c % axes[0].n, (c / axes[0].n) % axes[1].n, c / (axes[0].n * axes[1].n)];
                let (mut around, mut k) = ([[0usize; 3]; 3], [1usize; 3]);
                for a in 0..d {
                    k[a] = axes[a].around(cc[a], &mut around[a]);
                }
                for iz in 0..k[2] {
                    for iy in 0..k[1] {
                        for ix in 0..k[0] {
                            let cell = (around[2][iz] * axes[1].n + around[1][iy]) * axes[0].n + around[0][ix];
                            self.pairs_in_cell(i, cell, axes, &size, rl2);
                        }
                    }
                }
            }
            self.start.push(self.nbr.len() as u32);
        }
    }

    #[inline]
    fn pairs_in_cell(&mut self, i: usize, cell: usize, axes: &[Axis; 3], size: &[f64; 3], rl2: f64) {
        let d = self.dim;
        let (s, e) = (self.cell_start[cell] as usize, self.cell_start[cell + 1] as usize);
        for k in s..e {
            let j = self.sorted[k] as usize;
            if j <= i {
                continue;
            }
            let mut r2 = 0.0;
            let mut code = 0usize;
            let mut mult = 1usize;
            for a in 0..3 {
                let mut sa = 1usize;
                if a < d {
                    let mut da = self.wrapped[i * d + a] - self.wrapped[j * d + a];
                    if axes[a].periodic {
                        let s = -(da / size[a]).round().clamp(-1.0, 1.0);
                        da += s * size[a];
                        sa = (s + 1.0) as usize;
                    }
                    r2 += da * da;
                }
                code += sa * mult;
                mult *= 3;
            }
            if r2 < rl2 {
                self.nbr.push(j as u32);
                self.img.push(code as u8);
            }
        }
    }
}
