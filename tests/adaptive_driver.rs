//! The adaptive driver (src/integrate/adaptive/driver.rs) through its ESDIRK methods: records on
//! the output times whether the internal steps are shorter or longer than the output interval,
//! the fixed-step mode, and a restart when the state is changed between steps; all against the
//! damped oscillator's closed form.

mod common;

use common::*;
use stiffbench::integrate::{IntegratorStats, Options};
use stiffbench::state::State;

const M: f64 = 1.0;
const KS: f64 = 4.0;
const KD: f64 = 0.4;

/// The largest error against the closed form from `(x0, v0)` at `t0`.
fn error(s: &State, t0: f64, x0: &[f64], v0: &[f64]) -> f64 {
    (0..2)
        .map(|k| {
            let (xe, ve) = oscillator_exact(M, KS, KD, x0[k], v0[k], s.t - t0);
            (s.x[k] - xe).abs().max((s.v[k] - ve).abs())
        })
        .fold(0.0, f64::max)
}

/// `n` records every `dt`; the largest error and the statistics.
fn records(name: &str, dt: f64, n: usize, opts: &Options) -> (f64, IntegratorStats) {
    let sys = oscillator(M, KS, KD);
    let s0 = State {
        t: 0.0,
        x: vec![1.0, 0.0],
        v: vec![0.0, 1.0],
    };
    let mut s = s0.clone();
    let mut integ = make(name, &sys, opts);
    let (mut err, mut st) = (0.0f64, IntegratorStats::default());
    for k in 0..n {
        st += integ
            .step(&sys, &mut s, dt)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(
            (s.t - (k + 1) as f64 * dt).abs() < 1e-12,
            "{name}: record at {}",
            s.t
        );
        err = err.max(error(&s, 0.0, &s0.x, &s0.v));
    }
    (err, st)
}

#[test]
fn records_land_on_the_output_times_with_long_and_short_internal_steps() {
    for (name, p) in [("tr-bdf2", 2), ("esdirk34", 4)] {
        let tol = 1e-6;
        // output every 1 ms: the internal steps are much longer, every record interpolated
        let (e_fine, st_fine) = records(name, 1e-3, 3000, &tol_opts(tol));
        // output every 0.5 s: many internal steps per record
        let (e_coarse, st_coarse) = records(name, 0.5, 6, &tol_opts(tol));
        eprintln!(
            "{name}: dt 1e-3: error {e_fine:.3e}, {} steps; dt 0.5: error {e_coarse:.3e}, {} steps",
            st_fine.accepted_steps, st_coarse.accepted_steps
        );
        assert!(
            st_fine.accepted_steps < 300,
            "{name}: {} steps",
            st_fine.accepted_steps
        );
        assert!(
            st_coarse.accepted_steps > 12,
            "{name}: {} steps",
            st_coarse.accepted_steps
        );
        assert!(
            e_fine.max(e_coarse) < tolerance_bound(p, tol),
            "{name}: {e_fine:e} {e_coarse:e}"
        );
        // about the same internal steps whatever the output interval
        let (f, c) = (st_fine.accepted_steps, st_coarse.accepted_steps);
        assert!(f < 2 * c && c < 2 * f, "{name}: {st_fine:?} vs {st_coarse:?}");
    }
}

#[test]
fn fixed_step_mode_takes_one_step_per_record() {
    let opts = Options {
        adaptive: false,
        ..Options::default()
    };
    for name in ["tr-bdf2", "esdirk34"] {
        let (err, st) = records(name, 0.01, 100, &opts);
        assert_eq!(st.accepted_steps, 100, "{name}");
        assert_eq!(st.rejected_steps, 0, "{name}");
        assert!(err < 1e-4, "{name}: {err:e}");
    }
}

/// A state changed between two steps (as a restart or an impact does) is taken as the new start:
/// the records follow the closed form from the changed state.
#[test]
fn a_state_changed_between_steps_restarts_the_method() {
    let sys = oscillator(M, KS, KD);
    for (name, p) in [("tr-bdf2", 2), ("esdirk34", 4)] {
        let tol = 1e-7;
        let mut integ = make(name, &sys, &tol_opts(tol));
        let mut s = State {
            t: 0.0,
            x: vec![1.0, 0.0],
            v: vec![0.0, 1.0],
        };
        for _ in 0..10 {
            integ.step(&sys, &mut s, 0.1).unwrap();
        }
        s.v = vec![-2.0, 0.5];
        let (t0, x0, v0) = (s.t, s.x.clone(), s.v.clone());
        let mut err = 0.0f64;
        for _ in 0..10 {
            integ.step(&sys, &mut s, 0.1).unwrap();
            err = err.max(error(&s, t0, &x0, &v0));
        }
        assert!(
            err < tolerance_bound(p, tol),
            "{name}: error {err:e} after the change"
        );
    }
}

/// The scene tests/prop_scenes.rs found on which radau5's step size collapsed to ~1e-9 s (a rod
/// pendulum beside a pinned stiff cloth, under kkt): the rod's start had 0.696 m/s along the rod
/// (`J v != 0`), which the index-2 stages can only meet by a velocity jump inside the first step
/// (multipliers growing as `1/h`, no step size passing the error test). radau5's reset now makes
/// the velocities consistent (the mass-metric projection onto `J v = 0`): the pair completes in
/// 35 accepted steps and 2 rejections (measured), the rod alone in 67 and 4 (it took 221 and 12
/// before), the rod's velocity along the rod is 0 after the run, and the energy falls by the
/// impulse's `1/2 m (v.n)^2` = 1.3399 J (and the gravity work over 2.7 ms).
const ROD_BESIDE_CLOTH: &str = r#"
dim = 3
gravity = [-3.070465186549373, -2.8966321928366, 6.120311097430217]
[integrator]
dt = 0.0013568980643435095
t_end = 0.002713796128687019
[[particle]]
x = [-0.16802233171054262, 0.3378434141787568, 0.9034178288446839]
mass = 5.535179574421332
v = [-0.7403568764064199, 0.9018280672726684, -0.2643451867448412]
[[constraint]]
kind = "distance"
a = 0
anchor = [0.27182251078676134, -0.19029766593840905, 0.2916999949122725]
"#;

const PINNED_CLOTH: &str = r#"
[[cloth]]
width = 0.5
height = 0.5
nx = 3
ny = 4
mass = 0.2
origin = [2.0, 2.0, 2.0]
pin = ["top-left"]
structural = { ks = 76672.81531462698, kd = 0.3487516044364772 }
"#;

#[test]
fn radau5_completes_the_rod_beside_the_stiff_cloth() {
    use stiffbench::run::{simulate, RunConfig, RunStatus};
    let dt = 0.0013568980643435095;
    for (text, most) in [
        (format!("{ROD_BESIDE_CLOTH}{PINNED_CLOTH}"), 60),
        (ROD_BESIDE_CLOTH.to_string(), 100),
    ] {
        let sc = stiffbench::scene::load_str(&text, "collapse.toml", &[]).unwrap();
        let mut cfg = RunConfig::new("radau5", dt, 2.0 * dt);
        cfg.trajectory = false;
        let out = simulate(&sc.system, sc.state.clone(), &cfg);
        let s = &out.summary;
        eprintln!(
            "radau5: {:?} in {} accepted, {} rejected steps",
            s.status, s.stats.accepted_steps, s.stats.rejected_steps
        );
        assert_eq!(s.status, RunStatus::Completed, "{:?}", s.reason);
        assert!(s.stats.accepted_steps < most, "{} steps", s.stats.accepted_steps);
        // the rod's particle moves across its rod only
        let (x, v) = (&out.state.x[..3], &out.state.v[..3]);
        let a = [0.27182251078676134, -0.19029766593840905, 0.2916999949122725];
        let d: Vec<f64> = (0..3).map(|k| x[k] - a[k]).collect();
        let l = d.iter().map(|e| e * e).sum::<f64>().sqrt();
        let vn = (0..3).map(|k| v[k] * d[k]).sum::<f64>() / l;
        assert!(vn.abs() < 1e-6, "velocity along the rod {vn:e}");
        assert!((l - 0.9201060777593886).abs() < 1e-6, "rod length {l}");
        // the kinetic energy the projection took: 1/2 m (v.n)^2 at the start
        let (m, vn0) = (5.535179574421332, 0.6958218771222491);
        let lost = s.energy.initial - s.energy.final_;
        assert!(
            (lost - 0.5 * m * vn0 * vn0).abs() < 0.01,
            "energy lost {lost} against the impulse's {}",
            0.5 * m * vn0 * vn0
        );
    }
}

/// The driver's attempt bound ([`MAX_ATTEMPTS_PER_STEP`]) ends an output step whose accepted
/// steps stay far below it as a step-size underflow, with its reason, instead of running for
/// hours: an undamped 1e8 N/m spring on 1 kg (period 0.63 ms) under radau5 at rtol = atol =
/// 1e-10 and one output step of 50 s would need ~1e7 steps (measured: the bound ends it after
/// 99740 accepted and 260 rejected steps at h = 1.2e-6 s). (The scene of the rod beside the
/// stiff cloth, which collapsed to 1e-9 s and first tested this bound, completes since radau5's
/// consistent reset: `radau5_completes_the_rod_beside_the_stiff_cloth`.)
#[test]
fn a_collapsed_step_size_ends_as_data_not_a_hang() {
    use stiffbench::run::{simulate, RunConfig};
    let text = r#"
dim = 2
gravity = [0.0, 0.0]
[integrator]
dt = 50.0
t_end = 50.0
[[particle]]
x = [1.01, 0.0]
mass = 1.0
[[spring]]
a = 0
anchor = [0.0, 0.0]
ks = 1e8
kd = 0.0
rest = 1.0
"#;
    let sc = stiffbench::scene::load_str(text, "collapse.toml", &[]).unwrap();
    let mut cfg = RunConfig::new("radau5", 50.0, 50.0);
    cfg.opts.rtol = 1e-10;
    cfg.opts.atol = 1e-10;
    cfg.trajectory = false;
    let out = simulate(&sc.system, sc.state.clone(), &cfg);
    let s = &out.summary;
    let attempts = s.stats.accepted_steps + s.stats.rejected_steps;
    let max = stiffbench::integrate::adaptive::driver::MAX_ATTEMPTS_PER_STEP;
    assert!(attempts <= 2 * max + 2, "{attempts} attempts");
    assert!(
        attempts >= max / 2,
        "{attempts} attempts: the bound was not what ended it"
    );
    assert_eq!(s.status, stiffbench::run::RunStatus::Diverged);
    let reason = s.reason.as_deref().unwrap_or("");
    assert!(reason.contains("step size underflow"), "{:?}: {reason}", s.status);
}
