//! Loading an experiment before anything runs: the scene of every swept combination (with its
//! overrides), the closed-form data, the end time, and the step and memory budgets of every run.

use super::super::spec::{ErrorNorm, Reference, SceneRef, Spec};
use super::super::ExperimentError;
use super::closed::{closed_data, ClosedData};
use super::config::{every_for, reference_dt};
use super::pose;
use crate::run::RunConfig;
use crate::scene::{self, Scene};

/// One swept combination, loaded.
pub struct Prepared {
    /// the scene of each combination
    pub scenes: Vec<Scene>,
    /// closed-form data of each combination (with a closed-form reference)
    pub closed: Vec<Option<ClosedData>>,
    /// end time of the runs (s)
    pub t_end: f64,
    /// the reference scene, with its `set` overrides (`[reference] scene = ...`)
    pub reference_scene: Option<Scene>,
    /// the stored state of `[reference] file = ...`: positions and (when stored) velocities of
    /// the moving particles
    pub reference_file: Option<(Vec<f64>, Option<Vec<f64>>)>,
}

/// Loads and checks the scene of every combination: all bad input is found here, before anything
/// runs or is written.
pub fn prepare(spec: &Spec) -> Result<Prepared, ExperimentError> {
    let scene_file = spec.scene.display().to_string();
    let text = match spec.scene_label.strip_prefix("builtin:") {
        Some(name) => scene::builtin(name).expect("checked by the parser").to_string(),
        None => crate::limits::read_input(&spec.scene).map_err(|e| {
            ExperimentError::Input(format!(
                "{}: scene: cannot read the scene \"{}\": {e}",
                spec.label, scene_file
            ))
        })?,
    };
    let combos = spec.combinations();
    let mut scenes = Vec::with_capacity(combos.len());
    let mut closed = Vec::with_capacity(combos.len());
    for combo in &combos {
        let overrides = spec.overrides(combo);
        let mut doc = scene::parse(&text, &scene_file)
            .map_err(|e| ExperimentError::Input(format!("{}: scene: {e}", spec.label)))?;
        for (o, (key, _)) in overrides.iter().zip(&spec.sweep) {
            scene::apply_override(&mut doc, o).map_err(|e| {
                ExperimentError::Input(format!(
                    "{}: sweep.\"{key}\": cannot set it in the scene {scene_file}: {e}",
                    spec.label
                ))
            })?;
        }
        let mut sc = scene::from_value(&doc, &scene_file).map_err(|e| {
            if overrides.is_empty() {
                ExperimentError::Input(format!("{}: scene: {e}", spec.label))
            } else {
                ExperimentError::Input(format!(
                    "{}: sweep (with {}): {e}",
                    spec.label,
                    overrides.join(", ")
                ))
            }
        })?;
        sc.path = spec.scene.clone();
        if let Reference::Closed(kind) = spec.reference {
            let d = closed_data(kind, &doc, &sc).map_err(|(k, m)| {
                ExperimentError::Input(format!(
                    "{}: reference.closed_form: scene {scene_file}: {k}: {m}",
                    spec.label
                ))
            })?;
            closed.push(Some(d));
        } else {
            closed.push(None);
        }
        scenes.push(sc);
    }
    let t_end = match spec.t_end.or(scenes[0].integrator.t_end) {
        Some(t) => t,
        // a stability-only experiment has no runs to end
        None if spec.dt.is_empty() => 0.0,
        None => {
            return Err(ExperimentError::Input(format!(
                "{}: t_end: missing (required): the end time (s), here or in the scene's [integrator]",
                spec.label
            )))
        }
    };
    check_norm_applies(spec, &scenes)?;
    let reference_scene = match &spec.reference {
        Reference::Scene(r) => Some(reference_scene(spec, r, &scenes)?),
        _ => None,
    };
    let reference_file = match &spec.reference {
        Reference::File { label, path } => Some(reference_file(spec, label, path, &scenes[0])?),
        _ => None,
    };
    check_budgets(spec, &scenes, t_end)?;
    if let Some(rs) = &reference_scene {
        check_reference_budgets(spec, rs, t_end)?;
    }
    Ok(Prepared {
        scenes,
        closed,
        t_end,
        reference_scene,
        reference_file,
    })
}

/// Refuses `error_norm = "final-rotation"` on a scene without a moving rigid body (its error
/// would be undefined, not 0).
fn check_norm_applies(spec: &Spec, scenes: &[Scene]) -> Result<(), ExperimentError> {
    if spec.error_norm != ErrorNorm::FinalRotation {
        return Ok(());
    }
    if scenes.iter().all(|s| pose::has_moving_rigid(&s.system.layout)) {
        return Ok(());
    }
    Err(ExperimentError::Input(format!(
        "{}: error_norm: \"final-rotation\" needs a moving rigid body ([[body]]): the scene {} has none (\"final-pose\" or \"final-rms\" measure particles)",
        spec.label,
        spec.scene.display()
    )))
}

/// Reads `[reference] file`: one number a line (blank lines and `#` comments skipped), the
/// positions of the moving particles of `sc` and optionally their velocities.
fn reference_file(
    spec: &Spec,
    label: &str,
    path: &std::path::Path,
    sc: &Scene,
) -> Result<(Vec<f64>, Option<Vec<f64>>), ExperimentError> {
    let bad = |m: String| ExperimentError::Input(format!("{}: reference.file: {label}: {m}", spec.label));
    let text = crate::limits::read_input(path).map_err(|e| bad(format!("cannot read it: {e}")))?;
    let mut vals = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let l = line.split('#').next().unwrap_or("").trim();
        if l.is_empty() {
            continue;
        }
        let x: f64 = l
            .parse()
            .map_err(|_| bad(format!("line {}: not a number: \"{l}\"", i + 1)))?;
        if !x.is_finite() {
            return Err(bad(format!("line {}: not a finite number: {l}", i + 1)));
        }
        vals.push(x);
    }
    let (_, dims) = moving_shape(sc);
    let n: usize = dims.iter().sum();
    if sc.state.x.len() != sc.state.v.len() {
        return Err(bad(
            "a stored reference needs a scene of particles (no rigid bodies)".into(),
        ));
    }
    if vals.len() == n {
        Ok((vals, None))
    } else if vals.len() == 2 * n {
        let v = vals.split_off(n);
        Ok((vals, Some(v)))
    } else {
        Err(bad(format!(
            "holds {} numbers; the scene's {} moving particles need {n} (positions) or {} (positions and velocities)",
            vals.len(),
            dims.len(),
            2 * n
        )))
    }
}

/// The moving bodies of `sc` and the length of each one's point (its dimension).
fn moving_shape(sc: &Scene) -> (usize, Vec<usize>) {
    let lay = &sc.system.layout;
    let dims: Vec<usize> = (0..lay.n_bodies())
        .filter(|&b| !lay.is_fixed(b))
        .map(|b| lay.point(&sc.state.x, b).len())
        .collect();
    (dims.len(), dims)
}

/// Loads the reference scene of `[reference] scene = ...` with its `set` overrides, and checks that
/// it has the moving particles of every combination's scene (same count and dimension: the distance
/// pairs them in order).
fn reference_scene(spec: &Spec, r: &SceneRef, scenes: &[Scene]) -> Result<Scene, ExperimentError> {
    let file = r.path.display().to_string();
    let bad = |key: &str, m: String| ExperimentError::Input(format!("{}: {key}: {m}", spec.label));
    let text = crate::limits::read_input(&r.path).map_err(|e| {
        bad(
            "reference.scene",
            format!("cannot read the scene \"{file}\": {e}"),
        )
    })?;
    let mut doc = scene::parse(&text, &file).map_err(|e| bad("reference.scene", e.to_string()))?;
    for (o, (key, _)) in r.overrides().iter().zip(&r.set) {
        scene::apply_override(&mut doc, o).map_err(|e| {
            bad(
                &format!("reference.set.\"{key}\""),
                format!("cannot set it in the scene {file}: {e}"),
            )
        })?;
    }
    let mut sc = scene::from_value(&doc, &file).map_err(|e| {
        if r.set.is_empty() {
            bad("reference.scene", e.to_string())
        } else {
            bad(
                "reference.set",
                format!("(with {}): {e}", r.overrides().join(", ")),
            )
        }
    })?;
    sc.path = r.path.clone();
    let (n_ref, dims_ref) = moving_shape(&sc);
    for s in scenes {
        let (n, dims) = moving_shape(s);
        if n != n_ref || dims != dims_ref {
            return Err(bad(
                "reference.scene",
                format!(
                    "the reference scene {file} has {n_ref} moving particles, the experiment's scene {} has {n} (of the same dimensions, paired in order, they must agree)",
                    spec.scene.display()
                ),
            ));
        }
    }
    if spec.error_norm.reads_orientations() {
        let kinds_ref = pose::moving_kinds(&sc.system.layout);
        if scenes
            .iter()
            .any(|s| pose::moving_kinds(&s.system.layout) != kinds_ref)
        {
            return Err(bad(
                "reference.scene",
                format!(
                    "the norm \"{}\" pairs the moving particles and rigid bodies in order: the reference scene {file} does not have the same kinds in the same order as the experiment's scene {}",
                    spec.error_norm.name(),
                    spec.scene.display()
                ),
            ));
        }
    }
    Ok(sc)
}

/// Refuses, before anything runs, a reference run of the reference scene over the step budget or
/// the memory limit (one for each `dt` with `integrator = "same"`, else the one at `reference.dt`).
fn check_reference_budgets(spec: &Spec, rs: &Scene, t_end: f64) -> Result<(), ExperimentError> {
    let Reference::Scene(r) = &spec.reference else {
        return Ok(());
    };
    let steps: Vec<(String, f64)> = match (&r.integrator, r.dt) {
        (None, _) => spec
            .dt
            .iter()
            .enumerate()
            .map(|(d, &h)| (format!("dt[{d}] (the reference scene's run)"), h))
            .collect(),
        (Some(_), Some(h)) => vec![("reference.dt".to_string(), h)],
        (Some(_), None) => vec![(
            "dt (the reference's default step is a tenth of the smallest dt)".to_string(),
            reference_dt(spec, t_end),
        )],
    };
    for (key, h) in steps {
        let mut cfg = RunConfig::new("", h, t_end);
        cfg.trajectory = spec.error_norm.sampled();
        let bad = |e: crate::run::BudgetError| ExperimentError::Input(format!("{}: {key}: {e}", spec.label));
        cfg.check_limits(0, 0, crate::limits::max_steps(), u64::MAX)
            .map_err(bad)?;
        cfg.every = if cfg.trajectory { 1 } else { cfg.n_steps() };
        cfg.check_budget(&rs.system, &rs.state).map_err(bad)?;
    }
    Ok(())
}

/// Refuses, before anything runs, a run (of any `dt`, or the reference) whose steps exceed the
/// step budget or whose records exceed the memory limit; the error names the experiment's key.
fn check_budgets(spec: &Spec, scenes: &[Scene], t_end: f64) -> Result<(), ExperimentError> {
    if spec.dt.is_empty() {
        return Ok(());
    }
    let mut steps: Vec<(String, f64, bool)> = spec
        .dt
        .iter()
        .enumerate()
        .map(|(d, &h)| (format!("dt[{d}]"), h, false))
        .collect();
    if let Reference::Run { dt, .. } = &spec.reference {
        let key = if dt.is_some() {
            "reference.dt"
        } else {
            "dt (the reference's default step is a tenth of the smallest dt)"
        };
        let h = dt.unwrap_or_else(|| reference_dt(spec, t_end));
        steps.push((key.to_string(), h, true));
    }
    for (key, h, is_reference) in steps {
        let mut cfg = RunConfig::new("", h, t_end);
        cfg.trajectory = spec.error_norm.sampled();
        let bad = |e: crate::run::BudgetError| ExperimentError::Input(format!("{}: {key}: {e}", spec.label));
        cfg.check_limits(0, 0, crate::limits::max_steps(), u64::MAX)
            .map_err(bad)?;
        // as the runs record: the reference every step for max-sampled, the others every_for
        let n = cfg.n_steps();
        cfg.every = match (is_reference, cfg.trajectory) {
            (true, true) => 1,
            (true, false) => n,
            (false, _) => every_for(spec, n),
        };
        for sc in scenes {
            cfg.check_budget(&sc.system, &sc.state).map_err(bad)?;
        }
    }
    Ok(())
}
