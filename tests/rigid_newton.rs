//! Newton with the default projected stiffness on stiff springs between rigid bodies (issue 13):
//! the projected lever blocks make Newton linear and it stalled (scaled residual 8.7e-10 after 50
//! iterations at 1e5 N/m); a stalled projected solve on a system of bodies is now retried from
//! its iterate with the exact blocks (`newton::projected_stall_fallback`), counted as one
//! `newton_failures`.

mod common;

use stiffbench::run::{simulate, RunConfig};

/// Two boxes joined by a stiff spring between body points, spinning: at 1e4, 1e5 and 1e6 N/m
/// (`h sqrt(k/m)` = 1.4 to 14) implicit Euler at 0.01 s with the default projected stiffness
/// completes 200 steps, its energy never above its start, in at most 4.5 Newton iterations a step
/// on average (measured 693, 740, 836 in 200), with at most 3 fallbacks to the exact blocks.
#[test]
fn projected_newton_on_stiff_body_springs_falls_back_to_the_exact_blocks() {
    for ks in ["1e4", "1e5", "1e6"] {
        let text = format!(
            "dim = 3\n[[body]]\nshape = \"box\"\nsize = [0.2, 0.2, 0.2]\nmass = 0.5\nx = [0.0, 0.0, 0.0]\n\
             omega = [0.0, 0.0, 1.0]\n[[body]]\nshape = \"box\"\nsize = [0.2, 0.2, 0.2]\nmass = 0.5\n\
             x = [0.5, 0.0, 0.0]\nv = [0.5, 0.2, 0.0]\nomega = [1.0, 0.0, 0.0]\n[[spring]]\n\
             a = {{ body = 0, at = [0.1, 0.05, 0.0] }}\nb = {{ body = 1, at = [-0.1, 0.0, 0.05] }}\n\
             ks = {ks}\nrest = 0.25\n"
        );
        let sc = common::load_scene(&text);
        let cfg = RunConfig::new("implicit-euler", 0.01, 2.0);
        let o = simulate(&sc.system, sc.state.clone(), &cfg);
        assert_eq!(
            o.summary.status.name(),
            "completed",
            "{ks}: {:?}",
            o.summary.reason
        );
        let st = &o.summary.stats;
        eprintln!(
            "ks {ks}: {} Newton iterations in {} steps, {} fallbacks",
            st.newton_iterations, o.summary.steps, st.newton_failures
        );
        assert!(2 * st.newton_iterations <= 9 * o.summary.steps, "{ks}: {st:?}");
        assert!(st.newton_failures <= 3, "{ks}: {st:?}");
        let e = &o.record.energy;
        let cols = e.len() / o.record.times.len();
        for r in 0..o.record.times.len() {
            assert!(e[r * cols + 3] <= e[3] * (1.0 + 1e-9), "{ks}: energy rose");
        }
    }
}
