//! A pair potential as a force term: the sum of a [`PairLaw`] over the pairs of a
//! [`NeighborList`], with its Jacobian on the list's pattern.
//!
//! ```text
//! U = sum over pairs i < j with r_ij < r_c of U(r_ij)
//! f_i += g d_ij,  f_j -= g d_ij                 (one pass over the half list: Newton's third law)
//! dfdx block of (i, j) = [[B, -B], [-B, B]],    B = g I + ((-U'' - g)/r^2) d d^T (the law's file)
//! projected: -B replaced by max(0, U'') u u^T + max(0, -g) (I - u u^T)
//! ```
//! The list follows the configuration between steps: [`Force::between_steps`] (called by the
//! step pipeline and by the implicit integrators before each step, or each attempt, next to
//! where they read [`Force::pattern_epoch`]) rebuilds it when a particle has moved half the
//! skin since its build, and then declares its pairs (within `r_c + skin` at the build) as the
//! Jacobian's pattern and sets [`Force::pattern_epoch`] to the list's epoch, so the implicit
//! integrators rebuild their matrix pattern and symbolic factorization exactly then
//! (`Newton::refresh`). While no particle has moved half the skin, every pair closer than `r_c`
//! is in the list, so the pattern holds every nonzero block: the Jacobian is exact. A step that
//! moves some particle half the skin inside a Newton solve triggers a safety rebuild inside
//! [`Force::add_force`] / [`Force::potential`] (the force stays exact); the pattern and its
//! epoch then stay as declared until the next [`Force::between_steps`] re-declares them (the
//! blocks of the declared pairs are filled at the current minimum image, zero beyond the
//! cutoff, so the matrix being solved stays consistent). A list build is the only place that
//! may allocate, and only when the list grows.
//!
//! The potential is computed in the same pass as the force and kept with a copy of the positions,
//! so the energy of the state the integrator just evaluated costs a comparison, not a second pass.
//!
//! Parallel force (`parallel`): the particles are split into as many ranges as rayon has threads
//! (balanced by pair counts), each range accumulates into its own force buffer (the half list
//! writes to `j` of other ranges), then the buffers are summed. The buffers are allocated once.

use super::neighbors::NeighborList;
use super::PairLaw;
use crate::model::{Force, ForceDecl, ForceJacobian, JacobianSink, Stiffness};
use std::sync::Mutex;

/// The particle count from which a pair force runs in parallel when its table does not say
/// (`[[pair]] parallel` left out): [`parallel_by_default`].
pub const PARALLEL_MIN_PARTICLES: usize = 4096;

/// The default rule of the parallel force: parallel when rayon has more than one thread and
/// there are at least [`PARALLEL_MIN_PARTICLES`] particles. Why this size: a parallel evaluation
/// adds a fork-join (some microseconds) and the zeroing and summing of one force buffer a thread
/// (`3 n` coordinates each), against about 40 pairs an atom at LJ liquid density; below a few
/// thousand atoms a serial evaluation is a fraction of a millisecond, where the fixed cost and
/// the loss of bit-reproducibility across thread counts (the buffers are summed in thread order)
/// are not worth it. The threshold is an estimate to be checked against the lead's timings
/// (`stiffbench bench lj-scaling`, docs/pairs.md); the rule lives here only.
pub fn parallel_by_default(n: usize) -> bool {
    n >= PARALLEL_MIN_PARTICLES && rayon::current_num_threads() > 1
}

/// What the force keeps between evaluations.
struct Cache {
    list: NeighborList,
    active: Option<Vec<bool>>,
    /// positions less their wrap offsets, refreshed at each evaluation
    xw: Vec<f64>,
    /// the positions and potential of the last force evaluation
    last_x: Vec<f64>,
    last_u: f64,
    /// per-thread force buffers and range bounds of the parallel force
    buffers: Vec<Vec<f64>>,
    bounds: Vec<usize>,
    rebuilds: u64,
    /// rebuilds made by [`Force::between_steps`] (the others were safety rebuilds inside an
    /// evaluation)
    step_rebuilds: u64,
    /// the positions at the last [`Force::between_steps`] (empty before the first)
    x_hook: Vec<f64>,
    /// the list epoch the Jacobian's pattern was declared at ([`Force::pattern_epoch`])
    published: u64,
    /// the Jacobian's pattern: the pairs of the list at `published`
    jac_pairs: Vec<(u32, u32)>,
}

impl Cache {
    /// Declares the list's pairs as the Jacobian's pattern, at the list's epoch (allocates only
    /// when the pattern grows).
    fn publish(&mut self) {
        self.published = self.list.epoch();
        self.jac_pairs.clear();
        let list = &self.list;
        self.jac_pairs
            .extend(list.iter_pairs().map(|(i, j, _)| (i as u32, j as u32)));
    }
}

/// The sum of a pair law over all pairs closer than its cutoff.
pub struct PairForce<L: PairLaw> {
    name: String,
    law: L,
    dim: usize,
    n: usize,
    parallel: bool,
    cache: Mutex<Cache>,
    /// the emitters' active flags, followed between steps ([`Force::attach_activity`])
    activity: Option<std::sync::Arc<crate::particles::Activity>>,
}

impl<L: PairLaw> PairForce<L> {
    /// The pair force of `law` on the first `n` particles (`dim` coordinates each, the first
    /// `n dim` of `x`), its list built at `x`.
    pub fn new(
        name: &str,
        law: L,
        dim: usize,
        n: usize,
        list: NeighborList,
        x: &[f64],
        parallel: bool,
    ) -> Self {
        let x = &x[..(n * dim).min(x.len())];
        let threads = if parallel {
            rayon::current_num_threads().max(1)
        } else {
            1
        };
        let mut cache = Cache {
            list,
            active: None,
            xw: vec![0.0; n * dim],
            last_x: Vec::with_capacity(n * dim),
            last_u: 0.0,
            // one buffer at least: the energy without the force (a line search's) sums into it
            buffers: vec![vec![0.0; n * dim]; threads],
            bounds: Vec::with_capacity(threads + 1),
            rebuilds: 0,
            step_rebuilds: 0,
            x_hook: Vec::with_capacity(n * dim),
            published: 0,
            jac_pairs: Vec::new(),
        };
        cache.list.build(x, None);
        cache.publish();
        PairForce {
            name: name.to_string(),
            law,
            dim,
            n,
            parallel: threads > 1,
            cache: Mutex::new(cache),
            activity: None,
        }
    }

    /// Sets the particles that take part (all when `None`); the list is rebuilt at the next
    /// evaluation.
    pub fn set_active(&self, active: Option<&[bool]>) {
        let mut c = self.lock();
        c.active = active.map(<[bool]>::to_vec);
        c.last_x.clear();
        c.list.invalidate();
    }

    /// How many times the list was rebuilt after the first build.
    pub fn rebuilds(&self) -> u64 {
        self.lock().rebuilds
    }

    /// How many of [`Self::rebuilds`] were made between steps ([`Force::between_steps`]); the
    /// others were safety rebuilds inside an evaluation (a particle moved half the skin within
    /// a step), re-declared at the next step.
    pub fn step_rebuilds(&self) -> u64 {
        self.lock().step_rebuilds
    }

    /// The pairs `(i, j)` of the Jacobian's pattern (the list's pairs at the last declaration).
    pub fn pattern_pairs(&self) -> Vec<(usize, usize)> {
        let c = self.lock();
        c.jac_pairs
            .iter()
            .map(|&(i, j)| (i as usize, j as usize))
            .collect()
    }

    /// Number of pairs in the current list.
    pub fn listed_pairs(&self) -> usize {
        self.lock().list.pairs()
    }

    /// The pairs `(i, j)`, `i < j`, of the current list closer than the cutoff at `x`, sorted
    /// (for tests).
    pub fn close_pairs(&self, x: &[f64]) -> Vec<(usize, usize)> {
        let mut c = self.lock();
        self.refresh(&mut c, x);
        let rc2 = self.law.cutoff().powi(2);
        let d = self.dim;
        let mut out: Vec<(usize, usize)> = c
            .list
            .iter_pairs()
            .filter(|&(i, j, code)| {
                let s = c.list.shift(code);
                let r2: f64 = (0..d)
                    .map(|a| (c.xw[i * d + a] - c.xw[j * d + a] + s[a]).powi(2))
                    .sum();
                r2 < rc2
            })
            .map(|(i, j, _)| (i.min(j), i.max(j)))
            .collect();
        out.sort_unstable();
        out
    }

    /// Candidate distances computed by the list builds so far, and the number of builds.
    pub fn build_work(&self) -> (u64, u64) {
        let c = self.lock();
        (c.list.checked(), c.list.epoch())
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Cache> {
        self.cache.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Rebuilds the list when needed and refreshes the wrapped positions.
    fn refresh(&self, c: &mut Cache, x: &[f64]) {
        let x = &x[..(self.n * self.dim).min(x.len())];
        // births and deaths happen between steps, before the lifecycle measures their energy
        if let Some(a) = &self.activity {
            Self::follow_flags(c, &a.read(), self.n);
        }
        if c.list.needs_rebuild(x) {
            let Cache { list, active, .. } = &mut *c;
            list.build(x, active.as_deref());
            c.rebuilds += 1;
        }
        let c = &mut *c;
        for ((w, xi), o) in c.xw.iter_mut().zip(x).zip(&c.list.wrap) {
            *w = xi - o;
        }
    }

    /// Takes the emitters' flags (of the first `n` particles) when they differ from the list's;
    /// the list is then rebuilt (births and deaths change the coupled set). No allocation when
    /// they are equal.
    fn follow_flags(c: &mut Cache, flags: &[bool], n: usize) {
        let flags = &flags[..n.min(flags.len())];
        let same = c.active.as_deref().is_some_and(|m| m == flags);
        if !same {
            let m = c.active.get_or_insert_with(Vec::new);
            m.clear();
            m.extend_from_slice(flags);
            m.resize(n, true);
            c.list.invalidate();
            c.last_x.clear();
        }
    }

    /// Energy and force (`f += `) over the rows `lo..hi` of the list.
    fn accumulate(&self, list: &NeighborList, xw: &[f64], lo: usize, hi: usize, f: &mut [f64]) -> f64 {
        match self.dim {
            3 => kernel::<L, 3>(&self.law, list, xw, lo, hi, f),
            _ => kernel::<L, 2>(&self.law, list, xw, lo, hi, f),
        }
    }

    fn energy_and_force(&self, c: &mut Cache, x: &[f64], f: Option<&mut [f64]>) -> f64 {
        self.refresh(c, x);
        let Some(f) = f else {
            let mut scratch = std::mem::take(&mut c.buffers);
            let b = &mut scratch[0];
            b.iter_mut().for_each(|e| *e = 0.0);
            let u = self.accumulate(&c.list, &c.xw, 0, c.list.rows.len(), b);
            c.buffers = scratch;
            return u;
        };
        if !self.parallel {
            return self.accumulate(&c.list, &c.xw, 0, c.list.rows.len(), f);
        }
        self.parallel_force(c, f)
    }

    fn parallel_force(&self, c: &mut Cache, f: &mut [f64]) -> f64 {
        use rayon::prelude::*;
        let Cache {
            list,
            xw,
            buffers,
            bounds,
            ..
        } = c;
        let t = buffers.len();
        bounds.clear();
        bounds.push(0);
        let total = list.pairs().max(1);
        let rows = list.rows.len();
        let mut r = 0;
        for k in 1..t {
            let target = (total * k / t) as u32;
            while r < rows && list.start[r] < target {
                r += 1;
            }
            bounds.push(r);
        }
        bounds.push(rows);
        let (list, xw, bounds) = (&*list, &*xw, &*bounds);
        let u: f64 = buffers
            .par_iter_mut()
            .enumerate()
            .map(|(k, b)| {
                b.iter_mut().for_each(|e| *e = 0.0);
                self.accumulate(list, xw, bounds[k], bounds[k + 1], b)
            })
            .sum();
        let chunk = f.len().div_ceil(t).max(1);
        let bufs = &*buffers;
        f.par_chunks_mut(chunk).enumerate().for_each(|(k, fc)| {
            let (off, len) = (k * chunk, fc.len());
            for b in bufs {
                for (e, v) in fc.iter_mut().zip(&b[off..off + len]) {
                    *e += v;
                }
            }
        });
        u
    }
}

/// The look-ahead of [`Force::between_steps`]: the list is rebuilt between steps when some
/// particle is within `LOOKAHEAD` times the last step's largest move of half the skin, so that
/// the step that follows needs no safety rebuild inside its Newton solve (the iterates of a step
/// reach its end position before the next step starts).
const LOOKAHEAD: f64 = 1.5;

/// The largest distance a particle moved from `a` to `b` (`dim` coordinates each; 0 when `a` is
/// not of `b`'s length).
fn max_move(a: &[f64], b: &[f64], dim: usize) -> f64 {
    if a.len() != b.len() {
        return 0.0;
    }
    let mut m = 0.0f64;
    for (p, q) in a.chunks_exact(dim).zip(b.chunks_exact(dim)) {
        let d2: f64 = p.iter().zip(q).map(|(u, v)| (u - v) * (u - v)).sum();
        m = m.max(d2);
    }
    m.sqrt()
}

/// The force loop over the rows `lo..hi` of the half list (`D` the dimension); returns the
/// energy of those pairs.
#[inline]
fn kernel<L: PairLaw, const D: usize>(
    law: &L,
    list: &NeighborList,
    xw: &[f64],
    lo: usize,
    hi: usize,
    f: &mut [f64],
) -> f64 {
    let rc2 = law.cutoff() * law.cutoff();
    let mut u = 0.0;
    for r in lo..hi {
        let i = list.rows[r] as usize;
        let xi: [f64; D] = xw[i * D..i * D + D].try_into().unwrap_or([0.0; D]);
        let mut fi = [0.0; D];
        let (s, e) = (list.start[r] as usize, list.start[r + 1] as usize);
        for (&j, &c) in list.nbr[s..e].iter().zip(&list.img[s..e]) {
            let j = j as usize;
            let sh = list.shift(c);
            let xj = &xw[j * D..j * D + D];
            let mut d = [0.0; D];
            let mut r2 = 0.0;
            for a in 0..D {
                d[a] = xi[a] - xj[a] + sh[a];
                r2 += d[a] * d[a];
            }
            if r2 < rc2 {
                let (ui, g) = law.energy_force(r2);
                u += ui;
                let fj = &mut f[j * D..j * D + D];
                for a in 0..D {
                    fi[a] += g * d[a];
                    fj[a] -= g * d[a];
                }
            }
        }
        for a in 0..D {
            f[i * D + a] += fi[a];
        }
    }
    u
}

crate::model::derived_accessors!([L: PairLaw] PairForce<L>);

impl<L: PairLaw> Force for PairForce<L> {
    fn name(&self) -> &str {
        &self.name
    }
    /// One element per particle; conservative, no velocity dependence, symmetric blocks.
    fn declared(&self) -> ForceDecl {
        ForceDecl {
            elements: self.n,
            variational: true,
            velocity_dependent: false,
            symmetric_exact: true,
            symmetric_projected: true,
        }
    }
    fn add_force(&self, _t: f64, x: &[f64], _v: &[f64], f: &mut [f64]) {
        let mut c = self.lock();
        let u = self.energy_and_force(&mut c, x, Some(f));
        c.last_x.clear();
        c.last_x.extend_from_slice(&x[..(self.n * self.dim).min(x.len())]);
        c.last_u = u;
    }
    fn potential(&self, x: &[f64]) -> Option<f64> {
        let mut c = self.lock();
        if let Some(a) = &self.activity {
            Self::follow_flags(&mut c, &a.read(), self.n);
        }
        if c.last_x.as_slice() == &x[..(self.n * self.dim).min(x.len())] {
            return Some(c.last_u);
        }
        Some(self.energy_and_force(&mut c, x, None))
    }
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        Some(self)
    }
    /// Parked emitter slots take part in no pair: the list follows the flags (rebuilt at the
    /// next evaluation, and between steps whenever a birth or death changed them).
    fn attach_activity(&mut self, activity: &std::sync::Arc<crate::particles::Activity>) {
        let c = self.cache.get_mut().unwrap_or_else(|e| e.into_inner());
        Self::follow_flags(c, &activity.read(), self.n);
        self.activity = Some(activity.clone());
    }
    /// The list's epoch at the last declaration of the pattern (changed only between steps).
    fn pattern_epoch(&self) -> u64 {
        self.lock().published
    }
    /// Rebuilds the list when a particle moved half the skin since its build, less a look-ahead
    /// of 1.5 times the largest move since the last call ([`LOOKAHEAD`]), and declares the
    /// list's pairs as the Jacobian's pattern when the list changed since the last declaration
    /// (by this rebuild or by a safety rebuild inside the last step). Otherwise one pass over
    /// the positions, no allocation.
    fn between_steps(&self, _t: f64, x: &[f64]) {
        let mut guard = self.lock();
        let c = &mut *guard;
        let x = &x[..(self.n * self.dim).min(x.len())];
        // look ahead: the last step's largest move, with a margin, as the next step's
        let margin = LOOKAHEAD * max_move(&c.x_hook, x, self.dim);
        c.x_hook.clear();
        c.x_hook.extend_from_slice(x);
        if let Some(a) = &self.activity {
            Self::follow_flags(c, &a.read(), self.n);
        }
        if c.list.needs_rebuild_within(x, margin) {
            c.list.build(x, c.active.as_deref());
            c.rebuilds += 1;
            c.step_rebuilds += 1;
        }
        if c.list.epoch() != c.published {
            c.publish();
        }
    }
}

impl<L: PairLaw> ForceJacobian for PairForce<L> {
    /// One `[i, j]` block per pair of the list at the last declaration ([`Force::between_steps`];
    /// see the module doc).
    fn pattern(&self, block: &mut dyn FnMut(&[usize])) {
        let c = self.lock();
        let d = self.dim;
        let mut dofs = [0usize; 6];
        for &(i, j) in c.jac_pairs.iter() {
            for a in 0..d {
                dofs[a] = i as usize * d + a;
                dofs[d + a] = j as usize * d + a;
            }
            block(&dofs[..2 * d]);
        }
    }
    /// The blocks of the declared pairs at `x` (minimum image; zero beyond the cutoff), in the
    /// declared order.
    fn add_blocks(&self, _t: f64, x: &[f64], _v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink) {
        let c = self.lock();
        let list = &c.list;
        let d = self.dim;
        let rc2 = self.law.cutoff().powi(2);
        let mut dofs = [0usize; 6];
        for &(i, j) in c.jac_pairs.iter() {
            let (i, j) = (i as usize, j as usize);
            let mut dv = [0.0; 3];
            for a in 0..d {
                dofs[a] = i * d + a;
                dofs[d + a] = j * d + a;
                dv[a] = x[i * d + a] - x[j * d + a];
            }
            list.min_image(&mut dv);
            let r2 = dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2];
            let b = if r2 < rc2 && r2 > 0.0 {
                pair_block(&self.law, &dv, r2, mode)
            } else {
                [0.0; 9]
            };
            sink.add_pair_block(&dofs[..2 * d], &b, None);
        }
    }
}

/// The block `B = d f_i / d x_i` of one pair at `d` (`r2 = |d|^2 > 0`, inside the cutoff), in
/// `mode` (row-major, stride 3).
pub fn pair_block<L: PairLaw>(law: &L, d: &[f64; 3], r2: f64, mode: Stiffness) -> [f64; 9] {
    let (g, upp) = law.curvature(r2);
    // B = alpha I + beta u u^T with u = d / r
    let (alpha, beta) = if mode.is_projected() {
        // K = max(0, U'') u u^T + max(0, -g) (I - u u^T), B = -K
        let across = (-g).max(0.0);
        (-across, -upp.max(0.0) + across)
    } else {
        (g, -upp - g)
    };
    let mut b = [0.0; 9];
    for p in 0..3 {
        for q in 0..3 {
            b[p * 3 + q] = beta * d[p] * d[q] / r2 + if p == q { alpha } else { 0.0 };
        }
    }
    b
}

/// A shared pair force is a force (so that a caller may keep a handle to read
/// [`PairForce::rebuilds`] while the system owns the term).
impl<L: PairLaw> Force for std::sync::Arc<PairForce<L>> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn declared(&self) -> ForceDecl {
        (**self).declared()
    }
    fn add_force(&self, t: f64, x: &[f64], v: &[f64], f: &mut [f64]) {
        (**self).add_force(t, x, v, f)
    }
    fn potential(&self, x: &[f64]) -> Option<f64> {
        (**self).potential(x)
    }
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        (**self).jacobian()
    }
    fn pattern_epoch(&self) -> u64 {
        (**self).pattern_epoch()
    }
    fn between_steps(&self, t: f64, x: &[f64]) {
        (**self).between_steps(t, x)
    }
    /// Only while the handle is the sole owner (a scene's terms are boxed, not shared).
    fn attach_activity(&mut self, activity: &std::sync::Arc<crate::particles::Activity>) {
        if let Some(p) = std::sync::Arc::get_mut(self) {
            p.attach_activity(activity);
        }
    }
}
