//! `[output]` of an experiment file: pictures of the final frame of chosen runs and the shape error
//! (area of the triangles) of every run, written into the report folder and appended to
//! report.md.
//!
//! ```toml
//! [output]
//! images = [{ integrator = "implicit-euler", dt = 0.0333 }]  # runs whose final frame is drawn
//! view = "iso"           # xy, xz, yz or iso; default xy in 2D, xz in 3D
//! size = [640, 480]      # pixels
//! shape_error = true     # the largest relative change of any triangle's area during each run
//! ```
//! Each image names an integrator and a step of the experiment, and optionally `at`, the swept
//! combination (`at = { "cloth.0.nx" = 8 }`; default: the first). The runs drawn and measured are run
//! again after the experiment's own runs (the same configuration, so the same result); the
//! triangles are those of the scene's three-particle force elements (`[[area]]`, the
//! Baraff-Witkin cloth elements), as in `stiffbench::output::topology_of`. Shards and `merge` do
//! not produce these outputs.

use super::data::ResultRow;
use super::exec::{run_config, Prepared};
use super::lookup;
use super::plot::{self, Kind, Plot, Series};
use super::spec::{render_value, values_equal, Spec};
use super::ExperimentError;
use crate::output::image::{write_png, View};
use crate::output::topology_of;
use crate::output::visual::{default_view, render_options};
use crate::run::simulate;
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::Path;
use toml::Value;

/// One image: the final frame of the run (combination, integrator, dt).
#[derive(Clone, Debug)]
pub struct Image {
    /// the integrator's name
    pub integrator: String,
    /// its step (s)
    pub dt: f64,
    /// the swept combination's index
    pub combination: usize,
}

/// The parsed `[output]` table.
#[derive(Clone, Debug, Default)]
pub struct Output {
    /// the final frames to draw
    pub images: Vec<Image>,
    /// the projection (None: by dimension)
    pub view: Option<View>,
    /// picture size
    pub size: (u32, u32),
    /// measure the triangles' area error of every run
    pub shape_error: bool,
}

fn bad(label: &str, key: &str, msg: impl std::fmt::Display) -> ExperimentError {
    ExperimentError::Input(format!("{label}: {key}: {msg}"))
}

/// Reads `[output]` from the experiment text (None when absent); `spec` is the parsed rest.
pub fn parse(text: &str, spec: &Spec) -> Result<Option<Output>, ExperimentError> {
    let label = &spec.label;
    let doc: toml::Table = match text.parse() {
        Ok(d) => d,
        Err(_) => return Ok(None), // reported by Spec::parse
    };
    let t = match doc.get("output") {
        None => return Ok(None),
        Some(Value::Table(t)) => t,
        Some(_) => return Err(bad(label, "output", "expected a table: write [output]")),
    };
    let mut out = Output {
        size: (640, 480),
        ..Default::default()
    };
    for key in t.keys() {
        if !["images", "view", "size", "shape_error"].contains(&key.as_str()) {
            return Err(bad(
                label,
                &format!("output.{key}"),
                "unknown key (expected one of `images`, `view`, `size`, `shape_error`)",
            ));
        }
    }
    if let Some(v) = t.get("view") {
        let name = v
            .as_str()
            .ok_or_else(|| bad(label, "output.view", "expected a string"))?;
        out.view = Some(View::parse(name).ok_or_else(|| {
            bad(
                label,
                "output.view",
                format!("\"{name}\" is not one of xy, xz, yz, iso"),
            )
        })?);
    }
    if let Some(v) = t.get("size") {
        let ok = v.as_array().filter(|a| a.len() == 2).and_then(|a| {
            let w = a[0].as_integer().filter(|w| (16..=4096).contains(w))?;
            let h = a[1].as_integer().filter(|h| (16..=4096).contains(h))?;
            Some((w as u32, h as u32))
        });
        out.size = ok.ok_or_else(|| {
            bad(
                label,
                "output.size",
                "expected [width, height] in pixels, each 16 to 4096",
            )
        })?;
    }
    if let Some(v) = t.get("shape_error") {
        out.shape_error = v
            .as_bool()
            .ok_or_else(|| bad(label, "output.shape_error", "expected true or false"))?;
    }
    if let Some(v) = t.get("images") {
        let list = v.as_array().ok_or_else(|| {
            bad(
                label,
                "output.images",
                "expected a list of { integrator, dt } tables",
            )
        })?;
        let combos = spec.combinations();
        for (i, item) in list.iter().enumerate() {
            out.images.push(image(item, i, spec, &combos)?);
        }
    }
    Ok(Some(out))
}

/// `output.images[i]`: an integrator and a step of the experiment, and the swept combination `at`
/// (default: the first).
fn image(item: &Value, i: usize, spec: &Spec, combos: &[Vec<Value>]) -> Result<Image, ExperimentError> {
    let label = &spec.label;
    let key = format!("output.images[{i}]");
    let it = item
        .as_table()
        .ok_or_else(|| bad(label, &key, "expected { integrator = \"...\", dt = ... }"))?;
    for k in it.keys() {
        if !["integrator", "dt", "at"].contains(&k.as_str()) {
            return Err(bad(
                label,
                &format!("{key}.{k}"),
                "unknown key (expected `integrator`, `dt`, `at`)",
            ));
        }
    }
    let integrator = it.get("integrator").and_then(Value::as_str).ok_or_else(|| {
        bad(
            label,
            &format!("{key}.integrator"),
            "missing (required): one of the experiment's integrators",
        )
    })?;
    if !spec.integrators.iter().any(|n| n == integrator) {
        return Err(bad(
            label,
            &format!("{key}.integrator"),
            format!("\"{integrator}\" is not one of the experiment's integrators"),
        ));
    }
    let dt = match it.get("dt") {
        Some(Value::Float(f)) => *f,
        Some(Value::Integer(n)) => *n as f64,
        _ => {
            return Err(bad(
                label,
                &format!("{key}.dt"),
                "missing (required): one of the experiment's steps",
            ))
        }
    };
    let dt = *spec
        .dt
        .iter()
        .find(|h| (**h - dt).abs() <= 1e-9 * dt.abs())
        .ok_or_else(|| {
            bad(
                label,
                &format!("{key}.dt"),
                format!("{dt} is not one of the experiment's steps"),
            )
        })?;
    let combination = match it.get("at") {
        None => 0,
        Some(at) => combination_at(at, &key, spec, combos)?,
    };
    Ok(Image {
        integrator: integrator.to_string(),
        dt,
        combination,
    })
}

/// The index of the swept combination `output.images[i].at` names.
fn combination_at(
    at: &Value,
    key: &str,
    spec: &Spec,
    combos: &[Vec<Value>],
) -> Result<usize, ExperimentError> {
    let label = &spec.label;
    let at = at.as_table().ok_or_else(|| {
        bad(
            label,
            &format!("{key}.at"),
            "expected a table of swept key = value",
        )
    })?;
    let found = combos.iter().position(|c| {
        at.iter().all(|(k, v)| {
            spec.sweep
                .iter()
                .position(|(sk, _)| sk == k)
                .is_some_and(|j| values_equal(&c[j], v))
        })
    });
    found.ok_or_else(|| {
        bad(
            label,
            &format!("{key}.at"),
            "no swept combination has these values",
        )
    })
}

/// One final frame to draw: the picture's file, what to draw and its caption.
struct FinalFrame {
    /// `final_K.png`
    file: String,
    /// the triangles and edges drawn
    topo: crate::output::obj::Topology,
    /// the final positions
    x: Vec<f64>,
    /// spatial dimension
    dim: usize,
    /// projection and size
    opts: crate::output::image::RenderOptions,
    /// the run and how it ended
    caption: String,
}

/// What [`produce`] made, to be written by [`write`].
pub struct FrameOutputs {
    images: Vec<FinalFrame>,
    shape: Vec<(usize, f64)>,
}

/// The area of triangle `t` (signed in 2D).
fn area(x: &[f64], dim: usize, t: [usize; 3]) -> f64 {
    let p = |i: usize| crate::output::obj::point3(x, dim, t[i]);
    let (a, b, c) = (p(0), p(1), p(2));
    let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ];
    if dim == 2 {
        0.5 * n[2]
    } else {
        0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
    }
}

/// Runs the runs `out` needs again (in parallel on the current pool) and draws the images.
pub fn produce(out: &Output, spec: &Spec, prep: &Prepared, rows: &[ResultRow]) -> FrameOutputs {
    let images = out
        .images
        .par_iter()
        .enumerate()
        .map(|(k, im)| final_frame(out, spec, prep, k, im))
        .collect();
    let shape = if out.shape_error {
        rows.par_iter()
            .filter(|r| r.completed())
            .map(|r| (r.run_index, shape_error(spec, prep, r)))
            .collect()
    } else {
        Vec::new()
    };
    FrameOutputs { images, shape }
}

/// The final frame of image `k`, `im`, run again.
fn final_frame(out: &Output, spec: &Spec, prep: &Prepared, k: usize, im: &Image) -> FinalFrame {
    let sc = &prep.scenes[im.combination];
    let o = simulate(&sc.system, sc.state.clone(), &{
        let mut c = run_config(spec, sc, &im.integrator, im.dt, prep.t_end);
        c.trajectory = false;
        c.every = c.n_steps().max(1);
        c
    });
    let topo = topology_of(&sc.system);
    let view = out.view.unwrap_or_else(|| default_view(sc.dim));
    let opts = render_options(&sc.system, view, out.size);
    let combo = spec
        .sweep
        .iter()
        .zip(&spec.combinations()[im.combination])
        .map(|((k, _), v)| format!("{k} = {}", render_value(v)))
        .collect::<Vec<_>>()
        .join(", ");
    let caption = format!(
        "{} at dt = {} s{}: {} at t = {} s ({} steps, {:.3} s wall)",
        im.integrator,
        im.dt,
        if combo.is_empty() {
            String::new()
        } else {
            format!(" ({combo})")
        },
        lookup::status_text(&o),
        o.state.t,
        o.summary.steps,
        o.summary.wall_s
    );
    FinalFrame {
        file: format!("final_{k}.png"),
        topo,
        x: o.state.x.clone(),
        dim: sc.dim,
        opts,
        caption,
    }
}

/// The largest relative area change of any triangle over the recorded steps of the completed run
/// `r`, run again recording every step (NaN without triangles).
fn shape_error(spec: &Spec, prep: &Prepared, r: &ResultRow) -> f64 {
    let (c, _, _) = spec.run_at(r.run_index);
    let sc = &prep.scenes[c];
    let mut cfg = run_config(spec, sc, &r.integrator, r.dt, prep.t_end);
    cfg.trajectory = true;
    cfg.every = 1;
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    let tris = topology_of(&sc.system).triangles;
    let a0: Vec<f64> = tris.iter().map(|&t| area(&sc.state.x, sc.dim, t)).collect();
    let nx = sc.state.x.len();
    let mut worst: f64 = 0.0;
    for x in o.record.x.chunks(nx) {
        for (t, a) in tris.iter().zip(&a0) {
            if *a != 0.0 {
                worst = worst.max((area(x, sc.dim, *t) - a).abs() / a.abs());
            }
        }
    }
    if tris.is_empty() {
        f64::NAN
    } else {
        worst
    }
}

/// Writes the images, shape_error.csv and its plot into `dir`, and appends their section to
/// `dir/report.md` when it exists.
pub fn write(dir: &Path, spec: &Spec, rows: &[ResultRow], p: &FrameOutputs) -> Result<(), String> {
    let mut md = String::new();
    if !p.images.is_empty() {
        let _ = writeln!(md, "## Final frames\n");
        for f in &p.images {
            let (file, caption) = (&f.file, &f.caption);
            write_png(&dir.join(file), &f.x, f.dim, &f.topo, &f.opts).map_err(|e| format!("{file}: {e}"))?;
            let _ = writeln!(
                md,
                "![{caption}]({file})\n\n*{caption}* (fixed particles in red)\n"
            );
        }
    }
    if !p.shape.is_empty() {
        shape_section(dir, spec, rows, &p.shape, &mut md)?;
    }
    let report = dir.join("report.md");
    if !md.is_empty() && report.exists() {
        let mut text = std::fs::read_to_string(&report).map_err(|e| e.to_string())?;
        text.push('\n');
        text.push_str(&md);
        std::fs::write(&report, text).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// `## Shape error`: shape_error.csv, the table, and with one swept key the slopes and the plot of
/// the area error against it.
fn shape_section(
    dir: &Path,
    spec: &Spec,
    rows: &[ResultRow],
    shape: &[(usize, f64)],
    md: &mut String,
) -> Result<(), String> {
    let keys: Vec<&str> = spec.sweep.iter().map(|(k, _)| k.as_str()).collect();
    let mut csv = String::from("run_index,integrator,dt");
    for k in &keys {
        let _ = write!(csv, ",{k}");
    }
    csv.push_str(",max_rel_area_error\n");
    let _ = writeln!(md, "## Shape error\n");
    let _ = writeln!(
        md,
        "The largest relative change of any triangle's area, max over the recorded steps and the \
         triangles of |A(t) - A(0)| / |A(0)|, of every completed run (triangles: the scene's \
         three-particle elements).\n"
    );
    let _ = writeln!(
        md,
        "| integrator | dt (s) | {} | max relative area error |",
        keys.join(" | ")
    );
    let _ = writeln!(md, "|---|---|{}---|", "---|".repeat(keys.len()));
    let mut series: Vec<Series> = Vec::new();
    for (run, err) in shape {
        let r = rows
            .iter()
            .find(|r| r.run_index == *run)
            .expect("a run of the experiment");
        let _ = write!(csv, "{run},{},{}", r.integrator, r.dt);
        for s in &r.sweep {
            let _ = write!(csv, ",{s}");
        }
        let _ = writeln!(csv, ",{err}");
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.3e} |",
            r.integrator,
            r.dt,
            r.sweep.join(" | "),
            err
        );
        if keys.len() == 1 {
            if let Ok(x) = r.sweep[0].parse::<f64>() {
                add_shape_point(&mut series, r, x, *err);
            }
        }
    }
    std::fs::write(dir.join("shape_error.csv"), csv).map_err(|e| format!("shape_error.csv: {e}"))?;
    let _ = writeln!(md);
    if !series.is_empty() && series.iter().any(|s| s.points.len() >= 2) {
        for s in &series {
            let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(|(_, e)| *e > 1e-15).collect();
            if let Some(slope) = super::report::loglog_slope(&pts) {
                let _ = writeln!(
                    md,
                    "- {}: the area error falls as {}^{:.2} (least-squares slope, log-log)",
                    s.label, keys[0], slope
                );
            }
        }
        let _ = writeln!(md);
        let plt = Plot::log_log(
            "Area error against stiffness".into(),
            keys[0].to_string(),
            "max relative area error".into(),
            series,
        );
        plot::draw(&dir.join("shape_error.svg"), &plt)?;
        let _ = writeln!(md, "![area error against {}](shape_error.svg)\n", keys[0]);
    }
    Ok(())
}

/// Adds the point (swept value `x`, area error `err`) of run `r` to its (integrator, dt) series.
fn add_shape_point(series: &mut Vec<Series>, r: &ResultRow, x: f64, err: f64) {
    let label = format!("{}, dt = {} s", r.integrator, r.dt);
    match series.iter_mut().find(|s| s.label == label) {
        Some(s) => s.points.push((x, err)),
        None => {
            let color = lookup::integrator_color(&r.integrator) + series.len();
            series.push(Series {
                label,
                points: vec![(x, err)],
                kind: Kind::LinePoints,
                color,
            })
        }
    }
}
