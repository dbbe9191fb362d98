//! Contact: bouncing, resting, friction on an incline, and recorded failures.

mod common;

use common::{load_scene as load, run_completed as run};
use stiffbench::run::{simulate, Outcome, RunConfig};
use stiffbench::scene::Scene;

const G: f64 = 9.81;

fn ball(method: &str, penetration: &str) -> String {
    format!(
        "dim = 3\ngravity = [0.0, 0.0, -{G}]\n[contact]\nmethod = \"{method}\"\npenetration = \"{penetration}\"\n\
         [[particle]]\nx = [0.0, 0.0, 1.0]\nmass = 1.0\n[[plane]]\nnormal = [0.0, 0.0, 1.0]\nrestitution = 0.5\n"
    )
}

/// The heights of the local maxima of z after the first bounce.
fn peaks(o: &Outcome) -> (Vec<f64>, f64) {
    let nx = o.state.x.len();
    let z: Vec<f64> = (0..o.record.times.len())
        .map(|r| o.record.x[r * nx + 2])
        .collect();
    let lowest = z.iter().cloned().fold(f64::INFINITY, f64::min);
    let p = (1..z.len() - 1)
        .filter(|&k| z[k] > z[k - 1] && z[k] >= z[k + 1] && z[k] > 1e-3)
        .map(|k| z[k])
        .collect();
    (p, lowest)
}

#[test]
fn ball_rebounds_to_e_squared_and_never_sinks() {
    for (method, pen) in [("qp", "push"), ("simple", "push"), ("simple", "interpolate")] {
        let sc = load(&ball(method, pen));
        for integrator in ["symplectic-euler", "velocity-verlet", "rk4", "implicit-euler"] {
            let o = run(&sc, integrator, 1e-3, 2.0);
            let (p, lowest) = peaks(&o);
            assert!(!p.is_empty(), "{method}/{pen}/{integrator}: no rebound");
            assert!(
                (p[0] - 0.25).abs() <= 0.05 * 0.25,
                "{method}/{pen}/{integrator}: rebound {}",
                p[0]
            );
            assert!(lowest >= -1e-3, "{method}/{pen}/{integrator}: sank to {lowest}");
            if p.len() > 1 {
                let ratio = p[1] / p[0];
                assert!(
                    (ratio - 0.25).abs() < 0.03,
                    "{method}/{pen}/{integrator}: second bounce ratio {ratio}"
                );
            }
        }
    }
}

#[test]
fn resting_contact_rests() {
    let text = format!(
        "dim = 3\ngravity = [0.0, 0.0, -{G}]\n[[particle]]\nx = [0.3, -0.2, 0.0]\nmass = 2.0\n\
         [[plane]]\nnormal = [0.0, 0.0, 1.0]\nrestitution = 0.8\nfriction = 0.5\n"
    );
    let sc = load(&text);
    for integrator in [
        "symplectic-euler",
        "velocity-verlet",
        "rk4",
        "implicit-euler",
        "explicit-euler",
    ] {
        let o = run(&sc, integrator, 1e-3, 2.0);
        let nx = o.state.x.len();
        let mut worst = 0.0f64;
        for r in 0..o.record.times.len() {
            let p = &o.record.x[r * nx..r * nx + 3];
            worst = worst.max((p[0] - 0.3).abs() + (p[1] + 0.2).abs() + p[2].abs());
        }
        assert!(worst < 1e-8, "{integrator}: moved {worst:.3e} m");
        let v = o.state.v.iter().map(|a| a.abs()).fold(0.0, f64::max);
        assert!(v < 1e-8, "{integrator}: jitter {v:.3e} m/s");
    }
}

fn incline(theta: f64, mu: f64) -> String {
    let (s, c) = theta.sin_cos();
    format!(
        "dim = 3\ngravity = [0.0, 0.0, -{G}]\n[[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 1.0\n\
         [[plane]]\nnormal = [{}, 0.0, {c}]\nfriction = {mu}\n",
        -s
    )
}

#[test]
fn friction_on_an_incline_sticks_or_slides_at_g_sin_minus_mu_cos() {
    let theta = 30f64.to_radians();
    // mu > tan(theta) = 0.577: it stays
    let sc = load(&incline(theta, 0.8));
    let o = run(&sc, "symplectic-euler", 1e-3, 1.0);
    let moved = o.state.x.iter().map(|a| a.abs()).fold(0.0, f64::max);
    assert!(moved < 1e-7, "stuck particle moved {moved:.3e} m");
    // mu < tan(theta): it slides down with a = g (sin - mu cos)
    for integrator in ["symplectic-euler", "velocity-verlet", "rk4"] {
        for mu in [0.0, 0.2, 0.5] {
            let sc = load(&incline(theta, mu));
            let t = 1.0;
            let o = run(&sc, integrator, 1e-3, t);
            let down = [-theta.cos(), 0.0, -theta.sin()];
            let speed: f64 = (0..3).map(|k| o.state.v[k] * down[k]).sum();
            let expected = G * (theta.sin() - mu * theta.cos());
            let a = speed / t;
            assert!(
                (a - expected).abs() <= 0.01 * expected,
                "{integrator} mu = {mu}: a = {a}, expected {expected}"
            );
            // it stays on the plane
            let gap = -theta.sin() * o.state.x[0] + theta.cos() * o.state.x[2];
            assert!(gap.abs() < 1e-6, "{integrator} mu = {mu}: gap {gap:.3e}");
        }
    }
}

#[test]
fn particle_inside_a_sphere_and_distance_limits() {
    let text = format!(
        "dim = 2\ngravity = [0.0, -{G}]\n[[particle]]\nx = [0.5, 0.0]\nv = [2.0, 0.0]\nmass = 1.0\n\
         [[sphere]]\ncentre = [0.0, 0.0]\nradius = 1.0\ninside = true\n\
         [[particle]]\nx = [0.0, 0.5]\nmass = 1.0\nfixed = true\n[[particle]]\nx = [0.2, 0.5]\nv = [3.0, 0.0]\nmass = 1.0\n\
         [[constraint]]\nkind = \"distance\"\na = 2\nb = 1\nmin = 0.1\nmax = 0.4\n"
    );
    let sc = load(&text);
    let o = run(&sc, "velocity-verlet", 1e-3, 3.0);
    assert!(
        o.summary.max_constraint_violation < 1e-6,
        "{}",
        o.summary.max_constraint_violation
    );
    let x = &o.state.x;
    assert!((x[0] * x[0] + x[1] * x[1]).sqrt() <= 1.0 + 1e-9);
    let l = ((x[4] - x[2]).powi(2) + (x[5] - x[3]).powi(2)).sqrt();
    assert!((0.1 - 1e-9..=0.4 + 1e-9).contains(&l), "limit {l}");
}

#[test]
fn infeasible_contact_is_a_recorded_divergence() {
    // two planes that leave no room: z >= 0 and z <= -0.5
    let text = "dim = 3\n[[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 1.0\n\
                [[plane]]\nnormal = [0.0, 0.0, 1.0]\n[[plane]]\nnormal = [0.0, 0.0, -1.0]\noffset = 0.5\n";
    let sc = load(text);
    let o = simulate(
        &sc.system,
        sc.state.clone(),
        &RunConfig::new("symplectic-euler", 1e-2, 1.0),
    );
    assert_eq!(o.summary.status, "diverged");
    let reason = o.summary.reason.unwrap();
    assert!(reason.contains("contact QP"), "{reason}");
}

/// The summary of a run whose contact failed at step `k` (1-based) names the last completed step:
/// `steps = k - 1`, `t_reached` = the failed step's start = the reason's time, and the final state
/// is that of `t_reached`. (Issue 10: `steps 0, t_reached 0.001` with "at step 1 (t = 0 s)".)
fn assert_failure_agrees(o: &Outcome, dt: f64, label: &str) {
    assert_eq!(o.summary.status, "diverged", "{label}");
    let d = o.summary.divergence.as_ref().expect("a divergence");
    assert_eq!(
        o.summary.steps + 1,
        d.step,
        "{label}: steps {} but failed at {}",
        o.summary.steps,
        d.step
    );
    assert_eq!(
        o.summary.t_reached, d.t,
        "{label}: t_reached {} but failed at t = {}",
        o.summary.t_reached, d.t
    );
    assert!(
        (d.t - o.summary.steps as f64 * dt).abs() < 1e-12,
        "{label}: t {} after {} steps",
        d.t,
        o.summary.steps
    );
    assert_eq!(o.state.t, d.t, "{label}");
    let reason = o.summary.reason.as_deref().unwrap();
    let at = format!("at step {} (t = {} s)", d.step, d.t);
    assert!(
        reason.contains("contact QP") && reason.contains(&at),
        "{label}: {reason}, expected {at}"
    );
}

#[test]
fn contact_failure_summary_agrees_on_step_and_time() {
    // infeasible from the start: z >= 0 and z <= -0.5
    let text = "dim = 3\n[[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 1.0\n\
                [[plane]]\nnormal = [0.0, 0.0, 1.0]\n[[plane]]\nnormal = [0.0, 0.0, -1.0]\noffset = 0.5\n";
    let sc = load(text);
    for integrator in [
        "explicit-euler",
        "symplectic-euler",
        "rk4",
        "implicit-euler",
        "bdf2",
    ] {
        let o = simulate(
            &sc.system,
            sc.state.clone(),
            &RunConfig::new(integrator, 1e-3, 1.0),
        );
        assert_failure_agrees(&o, 1e-3, integrator);
        assert_eq!(o.summary.steps, 0, "{integrator}");
        assert_eq!(o.summary.t_reached, 0.0, "{integrator}");
        // the state is the one the run started from, not a half-resolved step
        assert_eq!(o.state.x, sc.state.x, "{integrator}");
        assert_eq!(o.state.v, sc.state.v, "{integrator}");
    }
}

/// A particle on a rope (a distance limit `max = 0.1`) from a handle moving down at 1 m/s,
/// above a floor: the handle drags it at the handle's speed, until the rope pins it to the floor
/// (handle at z = -0.1, t = 0.65 s), where no velocity satisfies both and the QP fails.
fn rope_to_a_handle_through_the_floor() -> Scene {
    load(
        "dim = 3\n[[particle]]\nx = [0.0, 0.0, 0.5]\nmass = 1.0\n\
         [[particle]]\nx = [0.0, 0.0, 0.55]\nmass = 1.0\nprescribed_velocity = [0.0, 0.0, -1.0]\n\
         [[constraint]]\nkind = \"distance\"\na = 0\nb = 1\nmax = 0.1\n\
         [[plane]]\nnormal = [0.0, 0.0, 1.0]\n",
    )
}

#[test]
fn rope_to_a_moving_handle_drags_at_its_speed_and_fails_at_the_floor() {
    let sc = rope_to_a_handle_through_the_floor();
    let dt = 0.01;
    for info in stiffbench::integrate::INTEGRATORS
        .iter()
        .filter(|i| i.steps_contacts())
    {
        let name = info.name;
        let o = simulate(&sc.system, sc.state.clone(), &RunConfig::new(name, dt, 1.0));
        // it used to be dragged through the floor (to z = -0.35) with the run "completed"
        assert_failure_agrees(&o, dt, name);
        let t = o.summary.t_reached;
        assert!((0.64..=0.67).contains(&t), "{name}: failed at t = {t}");
        let nx = o.state.x.len();
        let nv = o.state.v.len();
        for (r, &tr) in o.record.times.iter().enumerate() {
            let z = o.record.x[r * nx + 2];
            assert!(z >= -1e-9, "{name}: below the floor at t = {tr}: z = {z}");
            // taut from t = 0.15 s: dragged at 1 m/s (it used to keep v = 0 while it moved)
            if (0.2..0.6).contains(&tr) {
                let vz = o.record.v[r * nv + 2];
                assert!((vz + 1.0).abs() < 1e-6, "{name}: vz = {vz} at t = {tr}");
                assert!((z - (0.65 - tr)).abs() < 1e-6, "{name}: z = {z} at t = {tr}");
            }
        }
    }
}

#[test]
fn bdf2_ball_does_not_gain_height_after_an_impact() {
    // BDF2 read the impact's velocity jump from its history as a force and kept accelerating:
    // with e = 0.5 the ball rose to 1.56 m; an impact now restarts it. Every integrator and
    // contact response rebounds to e^2 = 0.25 of the drop within 5 %.
    for (method, pen) in [("qp", "push"), ("simple", "push"), ("simple", "interpolate")] {
        let sc = load(&ball(method, pen));
        for info in stiffbench::integrate::INTEGRATORS
            .iter()
            .filter(|i| i.steps_contacts())
        {
            let o = run(&sc, info.name, 1e-3, 2.0);
            let (p, lowest) = peaks(&o);
            let label = format!("{method}/{pen}/{}", info.name);
            assert!(!p.is_empty(), "{label}: no rebound");
            assert!((p[0] - 0.25).abs() <= 0.05 * 0.25, "{label}: rebound {}", p[0]);
            assert!(lowest >= -1e-3, "{label}: sank to {lowest}");
        }
    }
}
