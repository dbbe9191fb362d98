//! A layout whose position and velocity lengths differ: particles plus a rigid body (7 positions,
//! 6 velocities) on which no force acts. Every integrator must move the particles exactly as it
//! moves them without the body, and turn the body at its constant angular velocity by the closed
//! form `q(t) = q0 exp(t Omega / 2)` (body-frame `Omega`), its centre moving at its constant velocity. An integrator
//! that assumed `x.len() == v.len()` (indexing `x` by velocity coordinates, copying one into the
//! other) would turn the quaternion wrongly or panic.

use stiffbench::integrate::{IntegratorKind, Options};
use stiffbench::model::drag::Drag;
use stiffbench::model::gravity::Gravity;
use stiffbench::model::soft::Element;
use stiffbench::model::spring::Spring;
use stiffbench::model::{Force, SoftCondition};
use stiffbench::state::{BodyKind, Layout, State};
use stiffbench::step::Stepper;
use stiffbench::system::{Mass, System};

const DIM: usize = 3;
const MASSES: [f64; 4] = [1.0, 0.5, 0.8, 0.3];
const FIXED: [bool; 4] = [true, false, false, false];
/// the body's mass and (isotropic) moment of inertia
const BODY_M: f64 = 2.0;
const BODY_I: f64 = 0.7;
const CENTRE: [f64; 3] = [1.0, -2.0, 0.5];
const CENTRE_V: [f64; 3] = [0.1, 0.2, -0.3];
/// below the particles' largest velocity component (2 m/s), so that Newton's mixed tolerance
/// `atol + rtol max |v|` is the same with and without the body
const OMEGA: [f64; 3] = [0.3, -0.5, 0.8];
const H: f64 = 1e-3;
const STEPS: usize = 200;

/// Springs (damped), drag and gravity on the particles only: fixed particle 0 at the origin, 1 and
/// 2 hanging from it, 3 flying off at 2 m/s.
fn forces() -> Vec<Box<dyn Force>> {
    let springs = vec![
        Element {
            cond: Spring::between(DIM, 0, 1, 0.5),
            ks: 50.0,
            kd: 0.2,
        },
        Element {
            cond: Spring::between(DIM, 1, 2, 0.4),
            ks: 80.0,
            kd: 0.1,
        },
    ];
    vec![
        Box::new(SoftCondition::new("springs", DIM, springs)),
        Box::new(Drag::new(DIM, 0.05, &FIXED)),
        Box::new(Gravity::new(DIM, &[0.0, 0.0, -9.81], &MASSES, &FIXED)),
    ]
}

fn particle_state() -> State {
    State {
        t: 0.0,
        x: vec![0.0, 0.0, 0.0, 0.3, 0.1, -0.4, 0.5, -0.2, -0.7, 0.0, 0.0, 1.0],
        v: vec![0.0, 0.0, 0.0, 0.4, -0.3, 0.2, -0.5, 0.6, 0.1, 2.0, 0.0, 0.0],
    }
}

/// The particles alone.
fn particles_only() -> (System, State) {
    let sys = System::new(
        Layout::particles(DIM, FIXED.to_vec()),
        Mass::particles(DIM, &MASSES, &FIXED),
        forces(),
    );
    (sys, particle_state())
}

/// The initial orientation: a turn of 0.9 rad about (1, 2, 2)/3.
fn q0() -> [f64; 4] {
    let (s, c) = (0.45f64).sin_cos();
    [c, s / 3.0, 2.0 * s / 3.0, 2.0 * s / 3.0]
}

/// The same particles and a free rigid body after them.
fn with_body() -> (System, State) {
    let mut layout = Layout::particles(DIM, FIXED.to_vec());
    let b = layout.push_rigid(false);
    assert_eq!(layout.kind(b), BodyKind::Rigid);
    let mut mass = Mass::particles(DIM, &MASSES, &FIXED);
    for m in [BODY_M, BODY_M, BODY_M, BODY_I, BODY_I, BODY_I] {
        mass.m.push(m);
        mass.inv_m.push(1.0 / m);
    }
    let mut s = particle_state();
    s.x.extend_from_slice(&CENTRE);
    s.x.extend_from_slice(&q0());
    s.v.extend_from_slice(&CENTRE_V);
    s.v.extend_from_slice(&OMEGA);
    assert_eq!((layout.nx(), layout.nv()), (19, 18));
    assert_eq!((s.x.len(), s.v.len()), (19, 18));
    (System::new(layout, mass, forces()), s)
}

/// `q(t) = q0 exp(t Omega / 2)` (body-axis angular velocity: the turn multiplies from the right).
fn closed_form_orientation(t: f64) -> [f64; 4] {
    let w = OMEGA.iter().map(|c| c * c).sum::<f64>().sqrt();
    let (s, c) = (0.5 * w * t).sin_cos();
    let b = [c, s * OMEGA[0] / w, s * OMEGA[1] / w, s * OMEGA[2] / w];
    let a = q0();
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

fn run(kind: IntegratorKind, sys: &System, mut s: State, opts: &Options) -> State {
    let mut stepper = Stepper::new(kind, sys, opts).unwrap_or_else(|e| panic!("{}: {e}", kind.name()));
    for i in 0..STEPS {
        stepper
            .step(sys, &mut s, H)
            .unwrap_or_else(|e| panic!("{} step {i}: {e}", kind.name()));
    }
    s
}

fn options(kind: IntegratorKind) -> Options {
    Options {
        // one Dormand-Prince step per step: the adaptive error norm is a mean over every
        // coordinate, so the body's (zero) errors would change the step sizes; see below
        // (the adaptive stiff methods likewise take one step of the run's dt)
        adaptive: !kind.info().adaptive,
        ..Options::default()
    }
}

/// The body's end state against the closed form.
fn assert_body(name: &str, s: &State) {
    let x = &s.x[12..19];
    let v = &s.v[12..18];
    for k in 0..3 {
        let want = CENTRE[k] + s.t * CENTRE_V[k];
        assert!(
            (x[k] - want).abs() < 1e-12,
            "{name}: centre {k} at {} instead of {want}",
            x[k]
        );
        assert!(
            (v[k] - CENTRE_V[k]).abs() < 1e-12,
            "{name}: centre velocity {:?}",
            v
        );
        assert!(
            (v[3 + k] - OMEGA[k]).abs() < 1e-12,
            "{name}: angular velocity {:?}",
            v
        );
    }
    let q = closed_form_orientation(s.t);
    for k in 0..4 {
        assert!(
            (x[3 + k] - q[k]).abs() < 1e-12,
            "{name}: orientation {:?} instead of {q:?}",
            &x[3..7]
        );
    }
    // it did turn: by |omega| t = 0.2 rad
    assert!((x[3] - q0()[0]).abs() > 1e-3, "{name}: the body did not turn");
}

#[test]
fn every_integrator_moves_particles_unchanged_beside_a_rigid_body() {
    for kind in IntegratorKind::ALL {
        let name = kind.name();
        let opts = options(kind);
        let (sys0, s0) = particles_only();
        let reference = run(kind, &sys0, s0.clone(), &opts);
        let (sys, s) = with_body();
        if matches!(kind, IntegratorKind::Xpbd | IntegratorKind::ProjectiveDynamics) {
            // they need vector positions (the position-based ones move points): they refuse
            // rigid bodies, by name
            let e = Stepper::new(kind, &sys, &opts).err().map(|e| e.to_string());
            let want = format!(
                "{name} does not step rigid bodies (particles only): use bdf2, implicit-euler or rk45"
            );
            assert_eq!(e.as_deref(), Some(want.as_str()));
            continue;
        }
        let end = run(kind, &sys, s, &opts);
        assert_eq!(end.t, reference.t, "{name}");
        let moved = (reference.x[3] - s0.x[3]).abs();
        assert!(moved > 1e-3, "{name}: particle 1 moved only {moved}");
        // the adaptive methods' simplified Newton stops on a weighted norm over every
        // coordinate (the body's too): equal to its Newton tolerance, not bit for bit
        let eps = if kind.info().adaptive && kind.info().implicit {
            1e-8
        } else {
            1e-12
        };
        for i in 0..12 {
            assert!(
                (end.x[i] - reference.x[i]).abs() < eps,
                "{name}: x[{i}] = {} without the body, {} with it",
                reference.x[i],
                end.x[i]
            );
            assert!(
                (end.v[i] - reference.v[i]).abs() < eps,
                "{name}: v[{i}] = {} without the body, {} with it",
                reference.v[i],
                end.v[i]
            );
        }
        assert_body(name, &end);
    }
}

/// Adaptive rk45: the body's errors enter the step-size control (as zeros beside the particles'),
/// so the particles follow a slightly different sequence of substeps; the body still turns by the
/// closed form, and the particles stay within the tolerance's reach of the run without it.
#[test]
fn adaptive_rk45_turns_the_body_by_the_closed_form() {
    let opts = Options::default();
    let (sys0, s0) = particles_only();
    let reference = run(IntegratorKind::Rk45, &sys0, s0, &opts);
    let (sys, s) = with_body();
    let end = run(IntegratorKind::Rk45, &sys, s, &opts);
    assert_body("rk45 (adaptive)", &end);
    for i in 0..12 {
        assert!(
            (end.x[i] - reference.x[i]).abs() < 1e-7,
            "x[{i}]: {} against {}",
            end.x[i],
            reference.x[i]
        );
    }
}
