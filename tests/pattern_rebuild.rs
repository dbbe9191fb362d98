//! Implicit integrators on a changing coupled set (issue 14): the matrix pattern and symbolic
//! factorization are kept while the set of coupled coordinates is unchanged and rebuilt, counted
//! in `pattern_rebuilds`, only when a term's `pattern_epoch` changes; births and deaths alone
//! never rebuild (an emitter's slots are in the pattern from the start); nothing allocates
//! between rebuilds, births and deaths included.

mod common;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use stiffbench::integrate::Options;
use stiffbench::lifecycle::Lifecycle;
use stiffbench::linalg::JacobianSink;
use stiffbench::model::{Force, ForceDecl, ForceJacobian, Stiffness};
use stiffbench::scene::{load_str, Scene};
use stiffbench::state::State;

use common::alloc::{allocations_during, Counting};

#[global_allocator]
static GLOBAL: Counting = Counting;

/// A zero-length spring `k` between particles 0 and 1 (3D) that is switched on and off between
/// steps, as a pair list gains and loses a pair: `f0 = k (x1 - x0) = -f1`,
/// `U = k/2 |x1 - x0|^2`, one pair block `B = -k I` while on, no block while off. Its
/// `pattern_epoch` counts the switches.
struct Tether {
    k: f64,
    on: Arc<AtomicBool>,
    epoch: Arc<AtomicU64>,
}

impl Tether {
    fn on(&self) -> bool {
        self.on.load(Ordering::Relaxed)
    }
}

impl Force for Tether {
    fn name(&self) -> &str {
        "tether"
    }
    fn declared(&self) -> ForceDecl {
        ForceDecl {
            elements: 1,
            variational: true,
            velocity_dependent: false,
            symmetric_exact: true,
            symmetric_projected: true,
        }
    }
    fn add_force(&self, _t: f64, x: &[f64], _v: &[f64], f: &mut [f64]) {
        if self.on() {
            for k in 0..3 {
                let d = self.k * (x[3 + k] - x[k]);
                f[k] += d;
                f[3 + k] -= d;
            }
        }
    }
    fn potential(&self, x: &[f64]) -> Option<f64> {
        let d2: f64 = (0..3).map(|k| (x[3 + k] - x[k]).powi(2)).sum();
        Some(if self.on() { 0.5 * self.k * d2 } else { 0.0 })
    }
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        Some(self)
    }
    fn pattern_epoch(&self) -> u64 {
        self.epoch.load(Ordering::Relaxed)
    }
}

impl ForceJacobian for Tether {
    fn pattern(&self, block: &mut dyn FnMut(&[usize])) {
        if self.on() {
            block(&[0, 1, 2, 3, 4, 5]);
        }
    }
    fn add_blocks(&self, _t: f64, _x: &[f64], _v: &[f64], _mode: Stiffness, sink: &mut dyn JacobianSink) {
        if self.on() {
            let k = self.k;
            let b = [-k, 0.0, 0.0, 0.0, -k, 0.0, 0.0, 0.0, -k];
            sink.add_pair_block(&[0, 1, 2, 3, 4, 5], &b, None);
        }
    }
}

/// Three particles under gravity with drag, and the tether between the first two (off).
fn tethered() -> (Scene, Arc<AtomicBool>, Arc<AtomicU64>) {
    let text = "dim = 3\ngravity = [0.0, 0.0, -9.81]\n[[drag]]\nkd = 0.05\n\
                [[particle]]\nx = [0.0, 0.0, 0.0]\nv = [0.0, 1.0, 0.0]\nmass = 1.0\n\
                [[particle]]\nx = [1.0, 0.0, 0.5]\nmass = 2.0\n\
                [[particle]]\nx = [0.0, 2.0, 0.0]\nv = [0.5, 0.0, 0.0]\nmass = 1.0\n";
    let mut sc = load_str(text, "tether.toml", &[]).unwrap_or_else(|e| panic!("{e}"));
    let (on, epoch) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicU64::new(0)));
    sc.system.forces.push(Box::new(Tether {
        k: 400.0,
        on: on.clone(),
        epoch: epoch.clone(),
    }));
    (sc, on, epoch)
}

fn switch(on: &AtomicBool, epoch: &AtomicU64) {
    on.fetch_xor(true, Ordering::Relaxed);
    epoch.fetch_add(1, Ordering::Relaxed);
}

const SWITCHES: [usize; 3] = [10, 25, 26];

#[test]
fn a_changed_coupled_set_rebuilds_once_and_steps_as_a_fresh_integrator() {
    for name in ["implicit-euler", "implicit-midpoint", "implicit-euler-linearized"] {
        let (sc, on, epoch) = tethered();
        let opts = Options::default();
        let h = 0.01;
        // the kept integrator, rebuilding itself at each switch
        let mut kept = common::make(name, &sc.system, &opts);
        let mut s = sc.state.clone();
        let mut rebuilds = 0;
        for i in 0..40 {
            if SWITCHES.contains(&i) {
                switch(&on, &epoch);
            }
            rebuilds += kept.step(&sc.system, &mut s, h).unwrap().pattern_rebuilds;
        }
        assert_eq!(rebuilds, SWITCHES.len(), "{name}");
        // the reference: a new integrator (pattern and factorization built from scratch) at each
        // switch; the same matrices, so the same numbers bit for bit
        switch(&on, &epoch); // back to off: three switches
        let mut fresh = common::make(name, &sc.system, &opts);
        let mut r = sc.state.clone();
        for i in 0..40 {
            if SWITCHES.contains(&i) {
                switch(&on, &epoch);
                fresh = common::make(name, &sc.system, &opts);
            }
            let st = fresh.step(&sc.system, &mut r, h).unwrap();
            assert_eq!(st.pattern_rebuilds, 0);
        }
        assert_eq!(s.x, r.x, "{name}");
        assert_eq!(s.v, r.v, "{name}");
        // and the tether acted: particles 0 and 1 ended nearer than free fall leaves them
        let d = |s: &State| (0..3).map(|k| (s.x[3 + k] - s.x[k]).powi(2)).sum::<f64>().sqrt();
        assert!(d(&s) < 1.0, "{name}: {}", d(&s));
    }
}

#[test]
fn adaptive_stiff_integrators_and_verlets_drag_kick_count_one_rebuild_a_change() {
    for name in ["bdf", "tr-bdf2", "esdirk34", "radau5", "velocity-verlet"] {
        let (sc, on, epoch) = tethered();
        let mut integ = common::make(name, &sc.system, &Options::default());
        let mut s = sc.state.clone();
        let mut rebuilds = 0;
        for i in 0..40 {
            if SWITCHES.contains(&i) {
                switch(&on, &epoch);
            }
            rebuilds += integ.step(&sc.system, &mut s, 0.01).unwrap().pattern_rebuilds;
        }
        assert_eq!(rebuilds, SWITCHES.len(), "{name}");
        assert!(s.is_finite());
    }
}

#[test]
fn only_a_rebuild_allocates() {
    for name in ["implicit-euler", "bdf2", "implicit-midpoint"] {
        let (sc, on, epoch) = tethered();
        let mut integ = common::make(name, &sc.system, &Options::default());
        let mut s = sc.state.clone();
        for _ in 0..3 {
            integ.step(&sc.system, &mut s, 0.01).unwrap();
        }
        let quiet = allocations_during(|| {
            for _ in 0..20 {
                integ.step(&sc.system, &mut s, 0.01).unwrap();
            }
        });
        assert_eq!(quiet, 0, "{name}: {quiet} allocations between rebuilds");
        switch(&on, &epoch);
        let mut st = Default::default();
        let at_rebuild = allocations_during(|| st = integ.step(&sc.system, &mut s, 0.01).unwrap());
        assert_eq!(st.pattern_rebuilds, 1);
        assert!(at_rebuild > 0, "{name}: a rebuild builds a new pattern");
        let after = allocations_during(|| {
            for _ in 0..20 {
                integ.step(&sc.system, &mut s, 0.01).unwrap();
            }
        });
        assert_eq!(after, 0, "{name}: {after} allocations after the rebuild");
    }
}

/// An emitter scene with Jacobian-bearing per-particle terms: births and deaths every few steps.
fn emitting() -> Scene {
    let text = "dim = 3\ngravity = [0.0, 0.0, -9.81]\n[[drag]]\nkd = 0.002\n\
                [[field]]\nkind = \"vortex\"\ncentre = [0.0, 0.0, 0.0]\nstrength = 0.5\ncore = 0.2\nkd = 0.01\n\
                [[emitter]]\nrate = 150.0\nposition = [0.0, 0.0, 0.0]\nspread = 0.05\n\
                velocity = [0.0, 0.0, 3.0]\nvelocity_spread = 0.5\nmass = 0.001\n\
                lifetime = 0.3\nlifetime_spread = 0.1\ncapacity = 80\nseed = 3\n\
                kill_box = { min = [-1.0, -1.0, -0.5], max = [1.0, 1.0, 0.6] }\n";
    load_str(text, "emit.toml", &[]).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn births_and_deaths_neither_rebuild_nor_allocate() {
    let sc = emitting();
    for name in [
        "implicit-euler",
        "bdf2",
        "implicit-midpoint",
        "symplectic-euler",
        "velocity-verlet",
        "bdf",
    ] {
        let mut s = sc.state.clone();
        let mut lc = Lifecycle::new(&sc.system, &mut s).unwrap();
        let mut integ = common::make(name, &sc.system, &Options::default());
        let h = 0.005;
        let mut step = |s: &mut State, lc: &mut Lifecycle<'_>| {
            let st = integ.step(&sc.system, s, h).unwrap();
            if lc.after_step(&sc.system, s) {
                integ.restart();
            }
            st.pattern_rebuilds
        };
        let mut rebuilds = 0;
        for _ in 0..5 {
            rebuilds += step(&mut s, &mut lc);
        }
        let before = lc.totals();
        let n = allocations_during(|| {
            for _ in 0..200 {
                rebuilds += step(&mut s, &mut lc);
            }
        });
        let after = lc.totals();
        assert!(after.births - before.births > 100, "{name}: {after:?}");
        assert!(after.deaths - before.deaths > 50, "{name}: {after:?}");
        assert_eq!(
            n, 0,
            "{name}: {n} allocations in 200 steps with births and deaths"
        );
        assert_eq!(rebuilds, 0, "{name}");
    }
}
