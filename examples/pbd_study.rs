//! The position-based comparators' study (issue 15, docs/pbd.md): XPBD at several substep and
//! iteration counts and projective dynamics at several iteration counts, beside `implicit-euler`
//! (Newton to 1e-10) and `implicit-euler-linearized`, all at h = 1/60 s, on the P1 cloth
//! (experiments/scenes/p1-cloth.toml, N = 16, ks = 1e4 N/m) and on the stiff swinging chain
//! (experiments/scenes/swing-chain.toml, ks = 1e4 N/m):
//!
//! ```text
//! cargo run --release --example pbd_study [-- OUT_DIR [all|runs|sag]]   # default docs/results/pbd all
//! ```
//!
//! writes into OUT_DIR
//! - `runs.csv`: one row a run: scene, method label, integrator, substeps, iterations, status,
//!   wall time per frame (ms; measured on whatever machine runs it), solver sweeps per frame
//!   (`newton_iterations / steps`), factorizations, the RMS position error over the moving
//!   particles against the converged implicit-Euler run at the same h (`err_ie*`, m) and against
//!   rk45 at rtol 1e-9 (`err_rk45*`, m), after 10 frames (cloth) or 30 frames (chain) (`_short`,
//!   the work-precision diagrams) and at the end (1 s, 2 s), the largest speed at the end, and
//!   the energy (initial, final, largest |E - E0|, counted with the nominal ks). Runs end only
//!   on a non-finite state (the energy criterion is lifted: see docs/pbd.md);
//! - `sag.csv`: the hanging cloth (the P1 cloth with drag kd = 0.025 N s/m a particle, 4 s, when
//!   it hangs still): the sag (the lowest particle's depth below the pins, m) of backward Euler
//!   (its static equilibrium, reached by the linearized step) at ks from 1e2 to 1e6 N/m, and of
//!   XPBD and PD at ks = 1e4 N/m at several counts, with the effective stiffness that backward
//!   Euler's sag curve gives each (the ks at which its extension `sag - sag(1e6)` equals the
//!   method's, log-log interpolation);
//! - `work-precision-cloth.svg`, `work-precision-chain.svg` (error against the converged implicit
//!   Euler step and against rk45, over wall time per frame, every method on one plot) and
//!   `sag-iterations.svg` (XPBD's sag against its iteration count at ks = 1e4 N/m), each with a
//!   PNG beside it.
//!
//! Wall times taken on a shared machine are not timings: rerun this on a calm machine for the
//! time axis; the errors, counts and sags do not depend on the machine.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use stiffbench::experiment::plot::{draw, png_while, Kind, Plot, Scale, Series};
use stiffbench::run::{simulate, Outcome, RunConfig};
use stiffbench::scene::{self, Scene};

const H: f64 = 1.0 / 60.0;

/// One method of the study: an integrator with its `[integrator]` counts.
#[derive(Clone, Debug)]
struct Method {
    label: String,
    /// curve it belongs to in the plots
    family: String,
    integrator: &'static str,
    substeps: usize,
    iterations: usize,
    jacobi: bool,
}

impl Method {
    fn newton(integrator: &'static str) -> Method {
        Method {
            label: integrator.into(),
            family: integrator.into(),
            integrator,
            substeps: 1,
            iterations: 1,
            jacobi: false,
        }
    }
    fn xpbd(substeps: usize, iterations: usize, jacobi: bool) -> Method {
        let v = if jacobi { "xpbd-jacobi" } else { "xpbd" };
        let family = if iterations == 1 && substeps > 1 {
            format!("{v} (substeps, 1 iteration)")
        } else {
            format!("{v} ({substeps} substep{})", if substeps > 1 { "s" } else { "" })
        };
        Method {
            label: format!("{v} s={substeps} i={iterations}"),
            family,
            integrator: "xpbd",
            substeps,
            iterations,
            jacobi,
        }
    }
    fn pd(iterations: usize) -> Method {
        Method {
            label: format!("projective-dynamics i={iterations}"),
            family: "projective-dynamics".into(),
            integrator: "projective-dynamics",
            substeps: 1,
            iterations,
            jacobi: false,
        }
    }
    /// The `--set` overrides of its counts.
    fn sets(&self) -> Vec<String> {
        let mut s = vec![
            format!("integrator.iterations={}", self.iterations),
            format!("integrator.substeps={}", self.substeps),
        ];
        if self.jacobi {
            s.push("integrator.variant=\"jacobi\"".into());
        }
        s
    }
}

/// The methods of the work-precision study.
fn methods() -> Vec<Method> {
    let mut m = vec![
        Method::newton("implicit-euler"),
        Method::newton("implicit-euler-linearized"),
    ];
    for i in [1, 2, 5, 10, 20, 50, 100, 200, 500] {
        m.push(Method::pd(i));
    }
    for i in [1, 2, 5, 10, 20, 50, 100] {
        m.push(Method::xpbd(1, i, false));
    }
    for i in [1, 2, 5, 10, 20] {
        m.push(Method::xpbd(4, i, false));
    }
    for s in [2, 5, 10, 20, 50, 100] {
        m.push(Method::xpbd(s, 1, false));
    }
    for i in [10, 50, 200] {
        m.push(Method::xpbd(1, i, true));
    }
    m
}

fn load(text: &str, file: &str, sets: &[String]) -> Result<Scene, String> {
    scene::load_str(text, file, sets).map_err(|e| e.to_string())
}

fn run(sc: &Scene, integrator: &str, t_end: f64, tweak: impl FnOnce(&mut RunConfig)) -> Outcome {
    let mut cfg = RunConfig::new(integrator, H, t_end);
    cfg.every = 1;
    // the energy of a soft XPBD state counted with the nominal ks is far above the scene's
    // energy scale (docs/pbd.md): only non-finite states end a run here
    cfg.energy_factor = 1e12;
    sc.integrator.apply(&mut cfg.opts);
    tweak(&mut cfg);
    simulate(&sc.system, sc.state.clone(), &cfg)
}

/// Root mean square over the moving particles of the distance between two states (m).
fn rms(sc: &Scene, a: &[f64], b: &[f64]) -> f64 {
    let d = sc.system.layout.dim;
    let (mut sum, mut n) = (0.0, 0usize);
    for (p, (pa, pb)) in a.chunks(d).zip(b.chunks(d)).enumerate() {
        if sc.system.mass.inv_m[p * d] > 0.0 {
            sum += pa.iter().zip(pb).map(|(x, y)| (x - y).powi(2)).sum::<f64>();
            n += 1;
        }
    }
    (sum / n.max(1) as f64).sqrt()
}

/// One measured run.
struct Row {
    scene: &'static str,
    method: Method,
    status: String,
    ms_per_frame: f64,
    sweeps_per_frame: f64,
    factorizations: usize,
    err_ie: f64,
    err_rk45: f64,
    /// the same at the short horizon
    err_ie_short: f64,
    err_rk45_short: f64,
    max_speed: f64,
    e0: f64,
    e1: f64,
    drift: f64,
}

/// Positions of record `r` of `o` (its `nx` numbers).
fn at(o: &Outcome, r: usize) -> &[f64] {
    let nx = o.state.x.len();
    &o.record.x[r * nx..(r + 1) * nx]
}

/// Every method on scene `name` (file text `text`) to `t_end`, errors also after `short` frames.
fn study(name: &'static str, text: &str, t_end: f64, short: usize) -> Result<Vec<Row>, String> {
    let base = load(text, name, &[])?;
    let ie = run(&base, "implicit-euler", t_end, |_| {});
    let rk = run(&base, "rk45", t_end, |c| {
        c.opts.rtol = 1e-9;
        c.opts.atol = 1e-12;
    });
    if ie.summary.status.name() != "completed" || rk.summary.status.name() != "completed" {
        return Err(format!("{name}: a reference run diverged"));
    }
    let mut rows = Vec::new();
    for m in methods() {
        let sc = load(text, name, &m.sets())?;
        let o = run(&sc, m.integrator, t_end, |_| {});
        let s = &o.summary;
        let done = s.status.name() == "completed";
        let steps = s.steps.max(1) as f64;
        let err = |r: &Outcome| {
            if done {
                rms(&sc, &o.state.x, &r.state.x)
            } else {
                f64::NAN
            }
        };
        let err_short = |r: &Outcome| {
            if done {
                rms(&sc, at(&o, short), at(r, short))
            } else {
                f64::NAN
            }
        };
        eprintln!("{name}: {} {} {:.3e}", m.label, s.status.name(), err(&ie));
        rows.push(Row {
            scene: name,
            status: s.status.name().into(),
            ms_per_frame: 1e3 * s.wall_s / steps,
            sweeps_per_frame: s.stats.newton_iterations as f64 / steps,
            factorizations: s.stats.factorizations,
            err_ie: err(&ie),
            err_rk45: err(&rk),
            err_ie_short: err_short(&ie),
            err_rk45_short: err_short(&rk),
            max_speed: o.state.v.iter().fold(0.0f64, |a, v| a.max(v.abs())),
            e0: s.energy.initial,
            e1: s.energy.final_,
            drift: s.energy.max_abs_drift,
            method: m,
        });
    }
    // the references themselves, against each other
    let (ri, rr) = (&ie.summary, &rk.summary);
    eprintln!(
        "{name}: implicit-euler vs rk45 {:.3e} m; rk45 {} steps, {} nfe; ie energy {} -> {}, rk45 {} -> {}",
        rms(&base, &ie.state.x, &rk.state.x),
        rr.steps,
        rr.stats.force_evals,
        ri.energy.initial,
        ri.energy.final_,
        rr.energy.initial,
        rr.energy.final_
    );
    Ok(rows)
}

fn write_runs(path: &Path, rows: &[Row]) -> Result<(), String> {
    let mut s = String::from(
        "scene,method,integrator,variant,substeps,iterations,status,ms_per_frame,sweeps_per_frame,\
         factorizations,err_ie_short,err_rk45_short,err_ie,err_rk45,max_speed_end,energy_initial,\
         energy_final,energy_max_abs_drift\n",
    );
    for r in rows {
        let m = &r.method;
        let v = if m.jacobi { "jacobi" } else { "gauss-seidel" };
        let _ = writeln!(
            s,
            "{},{},{},{v},{},{},{},{:.4},{},{},{:.4e},{:.4e},{:.4e},{:.4e},{:.4e},{:.6e},{:.6e},{:.4e}",
            r.scene,
            m.label,
            m.integrator,
            m.substeps,
            m.iterations,
            r.status,
            r.ms_per_frame,
            r.sweeps_per_frame,
            r.factorizations,
            r.err_ie_short,
            r.err_rk45_short,
            r.err_ie,
            r.err_rk45,
            r.max_speed,
            r.e0,
            r.e1,
            r.drift
        );
    }
    std::fs::write(path, s).map_err(|e| format!("{}: {e}", path.display()))
}

/// Error (against the reference `pick`) over wall time per frame, one curve a family.
fn work_precision(rows: &[Row], scene: &str, title: &str, path: &Path) -> Result<(), String> {
    let mut families: Vec<String> = Vec::new();
    for r in rows.iter().filter(|r| r.scene == scene) {
        if !families.contains(&r.method.family) {
            families.push(r.method.family.clone());
        }
    }
    let mut series = Vec::new();
    for (reference, dashed) in [("implicit Euler", false), ("rk45", true)] {
        for (c, f) in families.iter().enumerate() {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.scene == scene && &r.method.family == f && r.status == "completed")
                .map(|r| {
                    (
                        r.ms_per_frame,
                        if dashed { r.err_rk45_short } else { r.err_ie_short },
                    )
                })
                .filter(|p| p.1 > 0.0 && p.1.is_finite())
                .collect();
            if pts.is_empty() || (reference == "implicit Euler" && f == "implicit-euler") {
                continue;
            }
            series.push(Series {
                label: format!("{f} vs {reference}"),
                kind: match (pts.len(), dashed) {
                    (1, _) => Kind::Points,
                    (_, true) => Kind::Dashed,
                    _ => Kind::LinePoints,
                },
                points: pts,
                color: c,
            });
        }
    }
    draw(
        path,
        &Plot::log_log(
            title.into(),
            "wall time per frame (ms)".into(),
            "RMS position error (m)".into(),
            series,
        ),
    )
}

/// The P1 cloth text with drag and every spring family at `ks`.
fn hanging(text: &str, ks: f64) -> String {
    let mut t = String::new();
    for line in text.lines() {
        let l = line.trim_start();
        if l.starts_with("structural") || l.starts_with("shear") || l.starts_with("bend") {
            let key = l.split_whitespace().next().unwrap_or("");
            let _ = writeln!(t, "{key} = {{ ks = {ks:e} }}");
        } else {
            let _ = writeln!(t, "{line}");
        }
    }
    t + "\n[[drag]]\nkd = 0.025\n"
}

/// The sag (m) of the hanging cloth: depth of the lowest particle below z = 0 (the pins).
fn sag(o: &Outcome) -> f64 {
    -o.state.x.chunks(3).map(|p| p[2]).fold(f64::INFINITY, f64::min)
}

/// The largest speed component at the end (m/s): near 0 when the cloth hangs still.
fn speed(o: &Outcome) -> f64 {
    o.state.v.iter().fold(0.0f64, |a, v| a.max(v.abs()))
}

/// The ks at which backward Euler's extension equals `ext`, from its sorted `(ks, ext)` curve
/// (extension falling with ks): log-log interpolation inside, `ks ext = const` of the nearest end
/// outside (the curve follows `ext ~ 1/ks` to 10% over 1e2..1e5 N/m).
fn effective_ks(curve: &[(f64, f64)], ext: f64) -> f64 {
    let (Some(&(k0, e0)), Some(&(kn, en))) = (curve.first(), curve.last()) else {
        return f64::NAN;
    };
    if ext.is_nan() || ext <= 0.0 {
        return f64::NAN;
    }
    if ext >= e0 {
        return k0 * e0 / ext;
    }
    if ext <= en {
        return kn * en / ext;
    }
    for w in curve.windows(2) {
        let ((k0, e0), (k1, e1)) = (w[0], w[1]);
        if (e1..=e0).contains(&ext) {
            let s = (ext.ln() - e0.ln()) / (e1.ln() - e0.ln());
            return (k0.ln() + s * (k1.ln() - k0.ln())).exp();
        }
    }
    f64::NAN
}

fn sag_study(text: &str, out: &Path) -> Result<(), String> {
    let t_end = 4.0;
    let mut s = String::from("method,substeps,iterations,ks,sag_m,extension_m,effective_ks,max_speed_end\n");
    let mut curve = Vec::new();
    let kss = [1e2, 3e2, 1e3, 3e3, 1e4, 3e4, 1e5];
    let mut sags = Vec::new();
    // the static sag of backward Euler: the linearized step has the same fixed points (f = 0 at
    // rest) and is a hundred times cheaper than Newton's here
    for ks in kss {
        let sc = load(&hanging(text, ks), "hanging", &[])?;
        let o = run(&sc, "implicit-euler-linearized", t_end, |_| {});
        eprintln!("hanging ks {ks:e}: sag {} max speed {}", sag(&o), speed(&o));
        sags.push((ks, sag(&o)));
    }
    // the inextensible sag, by Richardson from ext ~ 1/ks at the two stiffest (1.0000 m: the
    // cloth hangs its 1 m height below the pins); the linearized step does not settle at 1e6
    let n = sags.len();
    let ((k0, s0), (k1, s1)) = (sags[n - 2], sags[n - 1]);
    let rigid = (k1 * s1 - k0 * s0) / (k1 - k0);
    for &(ks, sg) in &sags {
        curve.push((ks, sg - rigid));
        let _ = writeln!(
            s,
            "implicit-euler-linearized,1,1,{ks:e},{sg:.6e},{:.4e},{ks:e},",
            sg - rigid
        );
    }
    let _ = writeln!(s, "inextensible (Richardson),,,inf,{rigid:.6e},0,inf,");
    let ks = 1e4;
    let text = hanging(text, ks);
    let mut xpbd_pts: Vec<(usize, Vec<(f64, f64)>)> = Vec::new();
    for subs in [1, 4, 16] {
        let mut pts = Vec::new();
        for it in [1, 2, 5, 10, 20, 50, 100, 200] {
            if subs * it > 200 {
                continue;
            }
            let m = Method::xpbd(subs, it, false);
            let o = run(&load(&text, "hanging", &m.sets())?, "xpbd", t_end, |_| {});
            let sg = sag(&o);
            let ext = sg - rigid;
            let (ke, v) = (effective_ks(&curve, ext), speed(&o));
            eprintln!("hanging xpbd s={subs} i={it}: sag {sg} ks_eff {ke:e} max speed {v}");
            let _ = writeln!(s, "xpbd,{subs},{it},{ks:e},{sg:.6e},{ext:.4e},{ke:.4e},{v:.3e}");
            pts.push((it as f64, sg));
        }
        xpbd_pts.push((subs, pts));
    }
    for it in [1, 2, 5, 10, 20, 50, 100] {
        let o = run(
            &load(&text, "hanging", &Method::pd(it).sets())?,
            "projective-dynamics",
            t_end,
            |_| {},
        );
        let sg = sag(&o);
        let ext = sg - rigid;
        let (ke, v) = (effective_ks(&curve, ext), speed(&o));
        eprintln!("hanging pd i={it}: sag {sg} ks_eff {ke:e} max speed {v}");
        let _ = writeln!(
            s,
            "projective-dynamics,1,{it},{ks:e},{sg:.6e},{ext:.4e},{ke:.4e},{v:.3e}"
        );
    }
    let p = out.join("sag.csv");
    std::fs::write(&p, s).map_err(|e| format!("{}: {e}", p.display()))?;
    let ie = sags.iter().find(|p| p.0 == ks).map_or(f64::NAN, |p| p.1);
    let mut series: Vec<Series> = xpbd_pts
        .into_iter()
        .enumerate()
        .map(|(c, (subs, pts))| Series {
            label: format!("xpbd, {subs} substep(s)"),
            points: pts,
            kind: Kind::LinePoints,
            color: c,
        })
        .collect();
    series.push(Series {
        label: "backward Euler's static sag, same ks".into(),
        points: vec![(1.0, ie), (200.0, ie)],
        kind: Kind::Dashed,
        color: 7,
    });
    draw(
        &out.join("sag-iterations.svg"),
        &Plot {
            title: "Hanging P1 cloth (N = 16, ks = 1e4 N/m, h = 1/60 s): XPBD's sag".into(),
            xlabel: "iterations per substep".into(),
            ylabel: "sag below the pins (m)".into(),
            x: Scale::Log,
            y: Scale::Linear,
            series,
        },
    )
}

fn main() -> Result<(), String> {
    let _png = png_while(true);
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "docs/results/pbd".into()),
    );
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let read = |p: &str| std::fs::read_to_string(p).map_err(|e| format!("{p}: {e}"));
    let cloth = read("experiments/scenes/p1-cloth.toml")?;
    let chain = read("experiments/scenes/swing-chain.toml")?;
    let part = std::env::args().nth(2).unwrap_or_else(|| "all".into());
    if part == "sag" {
        return sag_study(&cloth, &out);
    }
    let mut rows = study("p1-cloth", &cloth, 1.0, 10)?;
    rows.extend(study("swing-chain", &chain, 2.0, 30)?);
    write_runs(&out.join("runs.csv"), &rows)?;
    work_precision(
        &rows,
        "p1-cloth",
        "P1 cloth (N = 16, ks = 1e4 N/m), h = 1/60 s, error after 10 frames",
        &out.join("work-precision-cloth.svg"),
    )?;
    work_precision(
        &rows,
        "swing-chain",
        "Swinging chain (ks = 1e4 N/m), h = 1/60 s, error after 30 frames",
        &out.join("work-precision-chain.svg"),
    )?;
    if part == "all" {
        sag_study(&cloth, &out)?;
    }
    Ok(())
}
