//! The pair Jacobian follows the neighbour list (issue 14): the list is rebuilt between steps
//! (`Force::between_steps`), its pairs (within `r_c + skin`) are the Jacobian's pattern, and the
//! implicit integrators rebuild their matrix pattern and symbolic factorization exactly when the
//! list's epoch changes. On a small Lennard-Jones liquid (108 atoms, periodic, melting from fcc at
//! kT = 1.44) over 300 steps: one pattern rebuild a list rebuild; the step after a rebuild equals
//! a fresh integrator's; the whole trajectory equals that of a reference whose Jacobian pattern
//! is every pair (never rebuilt); Newton's iterations per step do not grow with time (they do
//! with the pattern frozen at its first declaration, the behaviour before); nothing allocates
//! between rebuilds; the Jacobian after a rebuild matches finite differences.

mod common;

use std::sync::Arc;
use stiffbench::generate::crystal::{Crystal, CrystalKind};
use stiffbench::integrate::{IntegratorKind, Options};
use stiffbench::linalg::JacobianSink;
use stiffbench::model::{Force, ForceDecl, ForceJacobian, Stiffness};
use stiffbench::pair::force::pair_block;
use stiffbench::pair::{LennardJones, NeighborList, PairForce, PairLaw, PeriodicBox};
use stiffbench::state::{Layout, State};
use stiffbench::step::{StepStats, Stepper};
use stiffbench::system::{Mass, System};

use common::alloc::{allocations_during, Counting};
use common::fd::{assert_close, fd_dfdx, jacobians};

#[global_allocator]
static GLOBAL: Counting = Counting;

const CUTOFF: f64 = 2.0;
const SKIN: f64 = 0.3;
/// steps of the rebuild-count test, and of the trajectory test (long enough for the frozen
/// pattern to show)
const STEPS: usize = 300;
const LONG: usize = 500;
const H: f64 = 0.01;
const KT: f64 = 3.0;

type Lj = Arc<PairForce<LennardJones>>;

/// 3^3 fcc cells (108 atoms) at density 0.8442 and kT = 1.44 (a liquid: the crystal melts),
/// in its periodic box.
fn liquid() -> (State, PeriodicBox) {
    let c = Crystal {
        kind: CrystalKind::Fcc,
        cells: [3; 3],
        density: 0.8442,
        mass: 1.0,
        temperature: Some(KT),
        seed: 7,
    };
    let b = c.build(0.0).unwrap_or_else(|e| panic!("{e}"));
    let pbox = PeriodicBox {
        size: b.extent,
        periodic: [true; 3],
    };
    (
        State {
            t: 0.0,
            x: b.x,
            v: b.v,
        },
        pbox,
    )
}

/// The Lennard-Jones pair force on the atoms at `x`, its list built there.
fn lj_force(x: &[f64], pbox: PeriodicBox) -> Lj {
    let n = x.len() / 3;
    let list = NeighborList::new(3, CUTOFF, SKIN, Some(pbox)).unwrap_or_else(|e| panic!("{e}"));
    let law = LennardJones::new(1.0, 1.0, CUTOFF, false);
    Arc::new(PairForce::new("lj", law, 3, n, list, x, false))
}

fn system(n: usize, term: Box<dyn Force>) -> System {
    let fixed = vec![false; n];
    System::new(
        Layout::particles(3, fixed.clone()),
        Mass::particles(3, &vec![1.0; n], &fixed),
        vec![term],
    )
}

/// The pair force with its list rebuilt inside evaluations only and its pattern frozen at the
/// first declaration (it hides `between_steps` and `pattern_epoch`): the behaviour before.
struct Frozen(Lj);

/// The pair force with every pair `i < j` in its Jacobian's pattern (blocks zero beyond the
/// cutoff): an exact Jacobian that never needs a rebuild, the reference.
struct AllPairs(Lj, PeriodicBox);

macro_rules! forward_force {
    ($t:ty) => {
        impl Force for $t {
            fn name(&self) -> &str {
                "lj"
            }
            fn declared(&self) -> ForceDecl {
                self.0.declared()
            }
            fn add_force(&self, t: f64, x: &[f64], v: &[f64], f: &mut [f64]) {
                self.0.add_force(t, x, v, f)
            }
            fn potential(&self, x: &[f64]) -> Option<f64> {
                self.0.potential(x)
            }
            fn jacobian(&self) -> Option<&dyn ForceJacobian> {
                Some(self)
            }
        }
    };
}
forward_force!(Frozen);
forward_force!(AllPairs);

impl ForceJacobian for Frozen {
    fn pattern(&self, block: &mut dyn FnMut(&[usize])) {
        self.0.pattern(block)
    }
    fn add_blocks(&self, t: f64, x: &[f64], v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink) {
        self.0.add_blocks(t, x, v, mode, sink)
    }
}

impl AllPairs {
    fn n(&self) -> usize {
        self.0.len()
    }
}

impl ForceJacobian for AllPairs {
    fn pattern(&self, block: &mut dyn FnMut(&[usize])) {
        let n = self.n();
        for i in 0..n {
            for j in i + 1..n {
                block(&[3 * i, 3 * i + 1, 3 * i + 2, 3 * j, 3 * j + 1, 3 * j + 2]);
            }
        }
    }
    fn add_blocks(&self, _t: f64, x: &[f64], _v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink) {
        let (n, law) = (self.n(), LennardJones::new(1.0, 1.0, CUTOFF, false));
        for i in 0..n {
            for j in i + 1..n {
                let mut d = [0.0; 3];
                for a in 0..3 {
                    d[a] = x[3 * i + a] - x[3 * j + a];
                    d[a] -= self.1.size[a] * (d[a] / self.1.size[a]).round();
                }
                let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                let b = if r2 < law.cutoff().powi(2) {
                    pair_block(&law, &d, r2, mode)
                } else {
                    [0.0; 9]
                };
                let dofs = [3 * i, 3 * i + 1, 3 * i + 2, 3 * j, 3 * j + 1, 3 * j + 2];
                sink.add_pair_block(&dofs, &b, None);
            }
        }
    }
}

fn stepper(name: &str, sys: &System) -> Stepper {
    let kind = IntegratorKind::from_name(name).unwrap_or_else(|| panic!("{name}"));
    Stepper::new(kind, sys, &Options::default()).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// One step's record.
struct Record {
    stats: StepStats,
    /// the force's list rebuilds and step rebuilds during the step
    rebuilds: u64,
    step_rebuilds: u64,
    /// the pattern epoch after the step, and the state before it
    epoch: u64,
    before: State,
}

/// `steps` steps of `name` from `s` on `sys`, whose pair force is `lj`.
fn run(name: &str, sys: &System, lj: &Lj, s: &mut State, steps: usize) -> Vec<Record> {
    let mut st = stepper(name, sys);
    let mut out = Vec::with_capacity(steps);
    for k in 0..steps {
        let before = s.clone();
        let (r0, s0) = (lj.rebuilds(), lj.step_rebuilds());
        let stats = st
            .step(sys, s, H)
            .unwrap_or_else(|e| panic!("{name}: step {k}: {e}"));
        out.push(Record {
            stats,
            rebuilds: lj.rebuilds() - r0,
            step_rebuilds: lj.step_rebuilds() - s0,
            epoch: lj.pattern_epoch(),
            before,
        });
    }
    out
}

/// Mean Newton iterations a step over `recs`.
fn mean_iterations(recs: &[Record]) -> f64 {
    recs.iter().map(|r| r.stats.newton_iterations as f64).sum::<f64>() / recs.len() as f64
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0f64, |m, (p, q)| m.max((p - q).abs()))
}

#[test]
fn the_pattern_is_rebuilt_once_a_list_rebuild_and_steps_as_a_fresh_integrator() {
    for name in ["implicit-euler", "bdf2"] {
        let (s0, pbox) = liquid();
        let n = s0.x.len() / 3;
        let lj = lj_force(&s0.x, pbox);
        let sys = system(n, Box::new(lj.clone()));
        let mut s = s0.clone();
        let recs = run(name, &sys, &lj, &mut s, STEPS);
        let pattern: usize = recs.iter().map(|r| r.stats.pattern_rebuilds).sum();
        let (lists, between): (u64, u64) = recs
            .iter()
            .fold((0, 0), |(a, b), r| (a + r.rebuilds, b + r.step_rebuilds));
        println!("{name}: {lists} list rebuilds ({between} between steps), {pattern} pattern rebuilds");
        assert!(
            between >= 20,
            "{name}: the list must rebuild several times ({between})"
        );
        assert_eq!(
            pattern as u64, between,
            "{name}: one pattern rebuild a list rebuild between steps"
        );
        assert_eq!(
            lists, between,
            "{name}: no safety rebuild inside a step at this step size"
        );
        let mut prev = 1;
        for (k, r) in recs.iter().enumerate() {
            // a pattern rebuild exactly in the steps whose start saw a new list epoch
            assert_eq!(
                r.stats.pattern_rebuilds,
                usize::from(r.epoch != prev),
                "{name}: step {k}"
            );
            assert_eq!(
                r.stats.pattern_rebuilds as u64, r.step_rebuilds,
                "{name}: step {k}"
            );
            prev = r.epoch;
        }
        if name != "implicit-euler" {
            continue;
        }
        // the step after each rebuild equals a fresh system's and integrator's from its start
        let mut checked = 0;
        for (k, r) in recs
            .iter()
            .enumerate()
            .filter(|(_, r)| r.stats.pattern_rebuilds == 1)
        {
            let fresh_lj = lj_force(&r.before.x, pbox);
            let fresh = system(n, Box::new(fresh_lj));
            let mut a = r.before.clone();
            stepper(name, &fresh)
                .step(&fresh, &mut a, H)
                .unwrap_or_else(|e| panic!("{e}"));
            let end = recs.get(k + 1).map_or(&s, |q| &q.before);
            let (dx, dv) = (max_diff(&a.x, &end.x), max_diff(&a.v, &end.v));
            assert!(dx <= 1e-12 && dv <= 1e-12, "{name}: step {k}: {dx:.2e} {dv:.2e}");
            checked += 1;
        }
        assert_eq!(checked, pattern);
    }
}

#[test]
fn trajectories_equal_an_all_pairs_pattern_and_iterations_do_not_grow() {
    for name in ["implicit-euler", "bdf2"] {
        let (s0, pbox) = liquid();
        let n = s0.x.len() / 3;
        let run_with = |make: &dyn Fn(Lj) -> Box<dyn Force>| {
            let lj = lj_force(&s0.x, pbox);
            let sys = system(n, make(lj.clone()));
            let mut s = s0.clone();
            let recs = run(name, &sys, &lj, &mut s, LONG);
            (recs, s)
        };
        let (follow, s_follow) = run_with(&|lj| Box::new(lj));
        let (all, s_all) = run_with(&|lj| Box::new(AllPairs(lj, pbox)));
        let (frozen, _) = run_with(&|lj| Box::new(Frozen(lj)));
        // the same trajectory as the exact all-pairs Jacobian (round-off of another ordering,
        // grown by the liquid's chaos): measured over the first STEPS steps
        let mut worst = 0.0f64;
        for (a, b) in follow.iter().zip(&all).take(STEPS) {
            worst = worst.max(max_diff(&a.before.x, &b.before.x));
        }
        let end = max_diff(&s_follow.x, &s_all.x);
        let its = |r: &[Record]| r.iter().map(|r| r.stats.newton_iterations).sum::<usize>();
        let (early, late) = (0..60, LONG - 60..LONG);
        let table = [
            ("follows the list", &follow),
            ("all pairs", &all),
            ("frozen", &frozen),
        ];
        for (label, r) in table {
            println!(
                "{name} {label}: {} Newton iterations, {:.3}/step in steps 0..60, {:.3} in {}..{}",
                its(r),
                mean_iterations(&r[early.clone()]),
                mean_iterations(&r[late.clone()]),
                late.start,
                late.end
            );
        }
        println!("{name}: max |x - x_all_pairs| {worst:.3e} over {STEPS} steps, {end:.3e} after {LONG}");
        assert!(worst < 1e-8, "{name}: {worst:.3e}");
        let (f, a) = (its(&follow) as f64, its(&all) as f64);
        assert!(
            (f - a).abs() <= 0.01 * a,
            "{name}: Newton iterations {f} vs all pairs {a}"
        );
        let mean = |r: &[Record], w: &std::ops::Range<usize>| mean_iterations(&r[w.clone()]);
        let (e, l) = (mean(&follow, &early), mean(&follow, &late));
        assert!(l <= e, "{name}: iterations grew from {e} to {l}");
        let fl = mean(&frozen, &late);
        assert!(
            fl >= l + 0.5,
            "{name}: the frozen pattern should need more iterations ({fl} vs {l})"
        );
        assert!(frozen.iter().all(|r| r.stats.pattern_rebuilds == 0));
    }
}

#[test]
fn nothing_allocates_between_rebuilds() {
    for name in ["implicit-euler", "bdf2"] {
        let (mut s, pbox) = liquid();
        let n = s.x.len() / 3;
        let lj = lj_force(&s.x, pbox);
        let sys = system(n, Box::new(lj.clone()));
        let mut st = stepper(name, &sys);
        // the first steps: BDF2's start, the buffers' first growth
        for _ in 0..3 {
            st.step(&sys, &mut s, H).unwrap_or_else(|e| panic!("{e}"));
        }
        let (mut quiet, mut at_rebuild) = (0, 0);
        for k in 0..150 {
            let r0 = lj.rebuilds();
            let mut out = None;
            let allocs = allocations_during(|| out = Some(st.step(&sys, &mut s, H)));
            let stats = out
                .and_then(Result::ok)
                .unwrap_or_else(|| panic!("{name}: step {k} failed"));
            if lj.rebuilds() == r0 && stats.pattern_rebuilds == 0 {
                assert_eq!(allocs, 0, "{name}: step {k} allocated without a rebuild");
                quiet += 1;
            } else if stats.pattern_rebuilds > 0 {
                assert!(allocs > 0, "{name}: a pattern rebuild allocates its matrix");
                at_rebuild += 1;
            }
        }
        println!("{name}: {quiet} steps without allocation, {at_rebuild} with a rebuild");
        assert!(quiet >= 50 && at_rebuild >= 10, "{name}: {quiet} {at_rebuild}");
    }
}

#[test]
fn the_jacobian_after_a_rebuild_matches_finite_differences_and_holds_every_close_pair() {
    let (mut s, pbox) = liquid();
    let n = s.x.len() / 3;
    let lj = lj_force(&s.x, pbox);
    let first = lj.pattern_pairs();
    let sys = system(n, Box::new(lj.clone()));
    let mut st = stepper("implicit-euler", &sys);
    let mut rebuilt = 0;
    while rebuilt < 6 {
        let stats = st.step(&sys, &mut s, H).unwrap_or_else(|e| panic!("{e}"));
        rebuilt += stats.pattern_rebuilds;
    }
    // after the step that rebuilt, the list is the one declared (built at the step's start)
    let pattern = lj.pattern_pairs();
    let close = lj.close_pairs(&s.x);
    assert!(close.len() > 1000, "{}", close.len());
    let missing = |p: &[(usize, usize)]| close.iter().filter(|q| p.binary_search(q).is_err()).count();
    let mut sorted = pattern
        .iter()
        .map(|&(i, j)| (i.min(j), i.max(j)))
        .collect::<Vec<_>>();
    sorted.sort_unstable();
    let mut frozen = first
        .iter()
        .map(|&(i, j)| (i.min(j), i.max(j)))
        .collect::<Vec<_>>();
    frozen.sort_unstable();
    assert_eq!(
        missing(&sorted),
        0,
        "every pair within the cutoff is in the pattern"
    );
    let lost = missing(&frozen);
    println!(
        "pairs within the cutoff: {}, missing from the first pattern: {lost}",
        close.len()
    );
    assert!(
        lost >= 5,
        "the liquid rearranged: the first pattern misses pairs ({lost})"
    );
    for mode in [Stiffness::Exact, Stiffness::Projected] {
        let (dfdx, _) = jacobians(lj.as_ref(), 0.0, &s.x, &s.v, mode);
        if mode == Stiffness::Exact {
            let fd = fd_dfdx(lj.as_ref(), 0.0, &s.x, &s.v, 1e-6);
            let err = assert_close("dfdx after a rebuild", &dfdx, &fd, 1e-6);
            println!("dfdx vs central differences: {err:.2e}");
        } else {
            common::fd::assert_psd("projected -dfdx", &(-dfdx));
        }
    }
}

#[test]
fn emitted_particles_enter_the_pair_list_and_parked_slots_stay_out() {
    // 40 slots parked at one point: were they in the list, E(0) = ks/2 rc^2 C(40, 2) = 195 J
    let text =
        "dim = 3\ngravity = [0.0, 0.0, -1.0]\n[[pair]]\nkind = \"repulsion\"\nks = 50.0\ncutoff = 0.1\n\
                [[emitter]]\nrate = 100.0\nposition = [0.0, 0.0, 0.0]\nregion = \"ball\"\nspread = 0.15\n\
                velocity = [0.0, 0.0, 0.0]\nvelocity_spread = 0.2\nmass = 0.01\ncapacity = 40\n\
                lifetime = 0.25\nseed = 3\n";
    let sc = stiffbench::scene::load_str(text, "pairs-emitter.toml", &[]).unwrap_or_else(|e| panic!("{e}"));
    let cfg = stiffbench::run::RunConfig::new("implicit-euler", 0.01, 0.6);
    let o = stiffbench::run::simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(o.summary.energy.initial, 0.0, "parked slots are in no pair");
    assert_eq!(o.summary.steps, 60, "{:?}", o.summary.divergence);
    let p = o
        .summary
        .particles
        .unwrap_or_else(|| panic!("no particle counts"));
    assert!(p.births >= 50 && p.deaths >= 20, "{p:?}");
    let rebuilds = o.summary.stats.pattern_rebuilds;
    println!("{p:?}; pattern rebuilds {rebuilds} in 60 steps");
    assert!(
        rebuilds >= 10,
        "births and deaths change the pair list: {rebuilds}"
    );
    // the term's energy at the end equals the sum over the active pairs
    let x = &o.state.x;
    let names: Vec<&str> = sc.system.forces.iter().map(|f| f.name()).collect();
    let term = sc.system.forces.iter().find(|f| f.name().contains("repulsion"));
    let term = term.unwrap_or_else(|| panic!("no pair term in {names:?}"));
    term.between_steps(o.state.t, x);
    let flags = sc.system.activity().map(|a| a.read().clone()).unwrap_or_default();
    let active: Vec<usize> = (0..flags.len()).filter(|&i| flags[i]).collect();
    let mut brute = 0.0;
    for (k, &i) in active.iter().enumerate() {
        for &j in &active[k + 1..] {
            let r = (0..3)
                .map(|a| (x[3 * i + a] - x[3 * j + a]).powi(2))
                .sum::<f64>()
                .sqrt();
            if r < 0.1 {
                brute += 25.0 * (0.1 - r).powi(2);
            }
        }
    }
    let u = term.potential(x).unwrap_or(f64::NAN);
    println!(
        "{} active, pair energy {u:.6e} (brute force {brute:.6e})",
        active.len()
    );
    assert!(active.len() >= 10, "{}", active.len());
    assert!((u - brute).abs() <= 1e-12 * (1.0 + brute), "{u} vs {brute}");
}
