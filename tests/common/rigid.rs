//! Helpers of the rigid-body contact tests (tests/rigid_contact.rs, rigid_capsule.rs,
//! rigid_box_box.rs): a random orientation, a stepping loop, and one contact resolution.

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use stiffbench::constraint::ConstraintSet;
use stiffbench::contact::{ContactQp, SimpleResponse};
use stiffbench::integrate::{IntegratorKind, Options};
use stiffbench::scene::Scene;
use stiffbench::state::State;
use stiffbench::step::Stepper;

/// A random unit quaternion `(w, x, y, z)`: the rotation by a scaled axis in `[-3, 3]^3`.
pub fn random_q(r: &mut impl Rng) -> [f64; 4] {
    let a = Vector3::new(
        r.random_range(-3.0..3.0),
        r.random_range(-3.0..3.0),
        r.random_range(-3.0..3.0),
    );
    let q = UnitQuaternion::from_scaled_axis(a);
    [q.w, q.i, q.j, q.k]
}

/// The stepper of integrator `name` on `sc` with default options.
pub fn stepper(sc: &Scene, name: &str) -> Stepper {
    let kind = IntegratorKind::from_name(name).unwrap();
    Stepper::new(kind, &sc.system, &Options::default()).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// `n` steps of `h` from the scene's state, calling `f` after each; returns the last state.
pub fn steps(sc: &Scene, name: &str, h: f64, n: usize, mut f: impl FnMut(&State)) -> State {
    let mut st = stepper(sc, name);
    let mut s = sc.state.clone();
    for i in 0..n {
        st.step(&sc.system, &mut s, h)
            .unwrap_or_else(|e| panic!("{name} step {i}: {e}"));
        f(&s);
    }
    s
}

/// One contact resolution of `sc`'s state (no step, h = 1e-3) by `method` (`"qp"` or the simple
/// response), `w` the QP friction's position weight.
pub fn resolve_once(sc: &mut Scene, method: &str, w: f64) {
    let (x0, v0) = (sc.state.x.clone(), sc.state.v.clone());
    let sys = &sc.system;
    let s = &mut sc.state;
    if method == "qp" {
        let mut qp = ContactQp::new(&ConstraintSet::empty(sys.layout.dim));
        qp.resolve(
            &sys.contacts,
            &sys.layout,
            &sys.mass,
            &v0,
            &mut s.x,
            &mut s.v,
            1e-3,
            w,
        )
        .expect("the QP solves");
    } else {
        SimpleResponse::default().resolve(
            &sys.contacts,
            &sys.layout,
            &sys.mass,
            &x0,
            &v0,
            &mut s.x,
            &mut s.v,
            1e-3,
        );
    }
}
