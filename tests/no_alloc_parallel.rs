//! The parallel step loop does not allocate, on any thread: `--parallel` splits the P1 cloth over
//! two threads (`linalg::split`), so this binary counts the allocations of every thread (a global
//! counter; the binary holds this one test so that no other test allocates meanwhile).
//!
//! The steps run inside rayon's pool (`rayon::scope`), as `stiffbench run --parallel` and the
//! experiment jobs run them: a `rayon::join` called from outside the pool goes through rayon's
//! global job injector, which allocates one queue block every 63 jobs; from a worker thread it
//! uses the worker's own deque and allocates nothing.

use std::alloc::{GlobalAlloc, Layout, System as SysAlloc};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering::SeqCst};
use stiffbench::bench::{p1_cloth, P1_H};
use stiffbench::integrate::{self, Options};
use stiffbench::linalg::{LinearSolver, SolverSettings};
use stiffbench::model::Stiffness;

struct Counting;
static COUNTING: AtomicBool = AtomicBool::new(false);
static COUNT: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTING.load(SeqCst) {
            COUNT.fetch_add(1, SeqCst);
        }
        unsafe { SysAlloc.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { SysAlloc.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if COUNTING.load(SeqCst) {
            COUNT.fetch_add(1, SeqCst);
        }
        unsafe { SysAlloc.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn parallel_implicit_steps_do_not_allocate_on_any_thread() {
    // the counter sees every thread: check it does
    COUNT.store(0, SeqCst);
    COUNTING.store(true, SeqCst);
    std::thread::spawn(|| std::hint::black_box(vec![0u8; 64]))
        .join()
        .unwrap();
    COUNTING.store(false, SeqCst);
    assert!(COUNT.load(SeqCst) >= 1, "the counter misses other threads");

    let (sys, s0) = p1_cloth(32);
    // steps counted: past rayon's injector block of 63 joins (4 joins a linearized step, 3 a
    // Newton iteration). Implicit Euler stops at 15: near t = 0.4 s its Newton slows down and
    // switches to the exact stiffness, whose indefinite matrix takes the LU fallback, and that
    // path allocates (sequential or not).
    for (name, steps) in [
        ("implicit-euler-linearized", 30),
        ("implicit-euler", 15),
        ("bdf2", 15),
    ] {
        let opts = Options {
            stiffness: Stiffness::Projected,
            solver: SolverSettings {
                parallel: true,
                ..SolverSettings::default()
            },
            ..Options::default()
        };
        let mut it = integrate::make(name, &sys, &opts).unwrap().unwrap();
        let mut s = s0.clone();
        rayon::scope(|_| {
            for _ in 0..3 {
                it.step(&sys, &mut s, P1_H).unwrap();
            }
            COUNT.store(0, SeqCst);
            COUNTING.store(true, SeqCst);
            for _ in 0..steps {
                it.step(&sys, &mut s, P1_H).unwrap();
            }
            COUNTING.store(false, SeqCst);
        });
        let n = COUNT.load(SeqCst);
        assert_eq!(
            n, 0,
            "{name} with --parallel allocated {n} times in {steps} steps"
        );
    }
    // and the split solver is the one in use
    let m = stiffbench::linalg::ImplicitMatrix::new(&sys, Stiffness::Projected).unwrap();
    match LinearSolver::new(
        &m,
        SolverSettings {
            parallel: true,
            ..SolverSettings::default()
        },
    )
    .unwrap()
    {
        LinearSolver::Direct(d) => assert!(d.split().is_some()),
        LinearSolver::Cg(_) => unreachable!(),
    }
}
