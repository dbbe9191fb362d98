//! `stiffbench._native`: the stiffbench Rust core as a Python extension module (PyO3). The
//! Python package `stiffbench` (`python/stiffbench/__init__.py`) wraps it in the documented API
//! (docs/python.md); this module does the work:
//!
//! - [`run`]: one run through `stiffbench::run::simulate`, the same code path as `stiffbench run`
//!   (the flags' checks are `stiffbench::request::RunRequest::config`, shared with the command
//!   line); the records are moved into numpy arrays without a copy where the layout allows;
//! - [`load`] and [`Sim`]: a scene stepped from Python through the same `Stepper` and the same
//!   time schedule as the run loop, so that its states equal the command line's bit for bit;
//! - [`experiment`]: `stiffbench experiment` into a folder.
//!
//! The GIL is released (`Python::detach`) while stepping and while an experiment runs. Bad input
//! raises `ValueError` with the command line's message (file, key, what is wrong).

use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::Path;
use std::sync::{Mutex, MutexGuard};
use stiffbench::integrate::IntegratorKind;
use stiffbench::output::npy::{body_frames, into_particle_frames, particle_count, BODY_WIDTH};
use stiffbench::provenance::{sha256_hex, Provenance};
use stiffbench::request::RunRequest;
use stiffbench::run::{simulate, RunConfig};
use stiffbench::scene::{self, InputError, Scene};
use stiffbench::step::{StepStats, Stepper};
use stiffbench::system::Energies;

mod force;
use force::{take_error, ErrorSlot, PyForce};

/// The name a scene given as text has in messages and in the provenance.
const TEXT_NAME: &str = "<string>";

fn value_error(e: InputError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The request of `options` (name, value as text) for the scene `file`.
fn request(file: &str, options: &[(String, String)]) -> PyResult<RunRequest> {
    let mut req = RunRequest::default();
    for (key, value) in options {
        req.set(key, value)
            .map_err(|m| PyValueError::new_err(format!("{file}: {key}: {m}")))?;
    }
    Ok(req)
}

/// A scene from a path or from TOML text, with the request's table overrides and `set`; its name
/// in messages.
fn load_scene(scene_arg: &str, is_text: bool, set: &[String], req: &RunRequest) -> PyResult<(Scene, String)> {
    let tables = req.tables();
    if is_text {
        let sc = scene::load_str_with(scene_arg, TEXT_NAME, set, &tables).map_err(value_error)?;
        Ok((sc, TEXT_NAME.to_string()))
    } else {
        let sc = scene::load_with(Path::new(scene_arg), set, &tables).map_err(value_error)?;
        Ok((sc, scene_arg.to_string()))
    }
}

/// The checked scene and configuration of a run.
fn prepare(
    scene_arg: &str,
    is_text: bool,
    set: &[String],
    options: &[(String, String)],
    force: Option<Py<PyAny>>,
) -> PyResult<(Scene, RunConfig, String, Option<ErrorSlot>)> {
    let name = if is_text { TEXT_NAME } else { scene_arg };
    let req = request(name, options)?;
    let (mut sc, file) = load_scene(scene_arg, is_text, set, &req)?;
    let cfg = req.config(&file, &sc).map_err(value_error)?;
    let slot = match force {
        None => None,
        Some(callable) => Some(add_python_force(&mut sc, &cfg, &file, callable)?),
    };
    Ok((sc, cfg, file, slot))
}

/// Adds the Python force `callable` to the scene's terms, for an explicit integrator only.
fn add_python_force(sc: &mut Scene, cfg: &RunConfig, file: &str, callable: Py<PyAny>) -> PyResult<ErrorSlot> {
    let implicit = IntegratorKind::from_name(&cfg.integrator).is_some_and(|k| k.info().implicit);
    if implicit {
        return Err(PyValueError::new_err(format!(
            "{file}: force: a Python force has no Jacobian, so it runs with explicit integrators only \
             (not {})",
            cfg.integrator
        )));
    }
    let (term, slot) = PyForce::new(callable);
    sc.system.forces.push(Box::new(term));
    Ok(slot)
}

/// A `(rows, width)` view of the flat row-major `data`, moved into numpy without a copy.
fn table<'py>(py: Python<'py>, data: Vec<f64>, width: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let rows = if width == 0 { 0 } else { data.len() / width };
    PyArray1::from_vec(py, data).reshape([rows, width])
}

/// A `(T, N, 3)` array of the flat `data`, moved into numpy without a copy.
fn frames3<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    n: usize,
    width: usize,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let rows = if n * width == 0 {
        0
    } else {
        data.len() / (n * width)
    };
    PyArray1::from_vec(py, data).reshape([rows, n, width])
}

/// Runs a scene (`scene_arg` a path, or TOML text when `is_text`) with the `--set` assignments
/// `set` and the options (flag names with `_`, values as text). Returns a dict: `t`, `x`, `v`,
/// `bodies` (None without rigid bodies), `energy_table` (rows of energy.csv), `energy_columns`,
/// `summary_json` (summary.json's text).
#[pyfunction]
#[pyo3(signature = (scene_arg, is_text, set, options, force = None))]
fn run<'py>(
    py: Python<'py>,
    scene_arg: &str,
    is_text: bool,
    set: Vec<String>,
    options: Vec<(String, String)>,
    force: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (sc, cfg, file, slot) = prepare(scene_arg, is_text, &set, &options, force)?;
    let mut outcome = py.detach(|| simulate(&sc.system, sc.state.clone(), &cfg));
    if let Some(e) = slot.as_ref().and_then(take_error) {
        return Err(e);
    }
    let mut prov = Provenance::new(Path::new(&file), &set, cfg.options_record(&sc.system));
    if is_text {
        prov.scene_sha256 = Some(sha256_hex(scene_arg.as_bytes()));
    }
    outcome.summary.provenance = Some(prov);
    let summary =
        serde_json::to_string(&outcome.summary).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    let layout = &sc.system.layout;
    let out = PyDict::new(py);
    // rigid bodies (T, B, 13) first: the particle frames below may move the records out
    match body_frames(&outcome.record, layout, &sc.bodies) {
        Some((b, n)) => out.set_item("bodies", frames3(py, b, n, BODY_WIDTH)?)?,
        None => out.set_item("bodies", py.None())?,
    }
    let columns = stiffbench::output::energy_columns(&outcome.record);
    let width = outcome.record.energy_width();
    let energy = std::mem::take(&mut outcome.record.energy);
    let frames = into_particle_frames(&mut outcome.record, layout);
    out.set_item("t", PyArray1::from_vec(py, frames.t))?;
    out.set_item("x", frames3(py, frames.x, frames.n, 3)?)?;
    out.set_item("v", frames3(py, frames.v, frames.n, 3)?)?;
    out.set_item("energy_table", table(py, energy, width)?)?;
    out.set_item("energy_columns", columns)?;
    out.set_item("summary_json", summary)?;
    Ok(out)
}

/// What a [`Sim`] steps: the scene, its step pipeline and where it is in the run's schedule.
struct Inner {
    scene: Scene,
    stepper: Stepper,
    cfg: RunConfig,
    /// the start time
    t0: f64,
    /// steps taken
    steps: usize,
    /// the run's number of steps to `t_end` (the last one ends exactly there)
    n_steps: usize,
    /// why it stopped, once a step failed or the state turned non-finite
    diverged: Option<String>,
    stats: StepStats,
    energies: Energies,
}

impl Inner {
    /// The end of step `i` (0-based): as the run loop, `t0 + (i+1) dt`, the run's last step ending
    /// exactly at `t0 + t_end`.
    fn t_next(&self, i: usize) -> f64 {
        if i + 1 == self.n_steps {
            self.t0 + self.cfg.t_end
        } else {
            self.t0 + (i + 1) as f64 * self.cfg.dt
        }
    }

    /// Takes up to `n` steps; returns how many were taken.
    fn advance(&mut self, n: usize) -> usize {
        let mut taken = 0;
        while taken < n && self.diverged.is_none() {
            let i = self.steps;
            let t_next = self.t_next(i);
            let t_start = self.scene.state.t;
            let h = t_next - t_start;
            match self.stepper.step(&self.scene.system, &mut self.scene.state, h) {
                Ok(st) => self.stats += st,
                Err(e) => {
                    self.stats += e.work();
                    self.diverged = Some(format!("{e} at step {} (t = {t_start} s)", i + 1));
                    break;
                }
            }
            self.scene.state.t = t_next;
            self.steps += 1;
            taken += 1;
            if !self.scene.state.is_finite() {
                self.diverged = Some(format!(
                    "the state is not finite at step {} (t = {t_start} s)",
                    i + 1
                ));
            }
        }
        taken
    }
}

/// A loaded scene, stepped from Python (`stiffbench.load`).
#[pyclass(module = "stiffbench._native")]
struct Sim {
    inner: Mutex<Inner>,
    file: String,
    /// the error slot of a Python force, if the scene has one
    force_error: Option<ErrorSlot>,
}

impl Sim {
    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Loads a scene for stepping from Python (the options as for [`run`]).
#[pyfunction]
#[pyo3(signature = (scene_arg, is_text, set, options, force = None))]
fn load(
    scene_arg: &str,
    is_text: bool,
    set: Vec<String>,
    options: Vec<(String, String)>,
    force: Option<Py<PyAny>>,
) -> PyResult<Sim> {
    let (sc, cfg, file, force_error) = prepare(scene_arg, is_text, &set, &options, force)?;
    let kind = IntegratorKind::from_name(&cfg.integrator)
        .ok_or_else(|| PyValueError::new_err(format!("{file}: --integrator: unknown integrator")))?;
    let opts = stiffbench::integrate::Options {
        step: Some(cfg.dt),
        ..cfg.opts
    };
    let stepper = Stepper::new(kind, &sc.system, &opts)
        .map_err(|e| PyRuntimeError::new_err(format!("{file}: set-up failed: {e}")))?;
    let t0 = sc.state.t;
    let n_steps = cfg.n_steps();
    Ok(Sim {
        inner: Mutex::new(Inner {
            scene: sc,
            stepper,
            cfg,
            t0,
            steps: 0,
            n_steps,
            diverged: None,
            stats: StepStats::default(),
            energies: Energies::default(),
        }),
        file,
        force_error,
    })
}

#[pymethods]
impl Sim {
    /// Takes `n` steps of `dt` (the GIL released, unless the scene has a Python force); returns the
    /// number taken (fewer when a step
    /// failed or the state turned non-finite: then `diverged` says why).
    #[pyo3(signature = (n = 1))]
    fn step(&self, py: Python<'_>, n: usize) -> PyResult<usize> {
        let mut inner = self.lock();
        let inner: &mut Inner = &mut inner;
        // with a Python force the GIL stays held: the force takes it at every evaluation anyway,
        // and another thread holding it must not wait for this Sim's lock while we wait for it
        let taken = if self.force_error.is_some() {
            inner.advance(n)
        } else {
            py.detach(move || inner.advance(n))
        };
        match self.force_error.as_ref().and_then(take_error) {
            Some(e) => Err(e),
            None => Ok(taken),
        }
    }

    /// The state now: `(t, x, v)` with `x`, `v` of shape `(N, 3)` (copies).
    fn state<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(f64, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
        let inner = self.lock();
        let s = &inner.scene.state;
        let layout = &inner.scene.system.layout;
        let rec = stiffbench::run::Record {
            times: vec![s.t],
            x: s.x.clone(),
            v: s.v.clone(),
            ..Default::default()
        };
        let f = stiffbench::output::npy::particle_frames(&rec, layout);
        Ok((s.t, table(py, f.x, 3)?, table(py, f.v, 3)?))
    }

    /// The energies now (J): `kinetic`, `potential`, `total` and one per potential term.
    fn energy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let mut inner = self.lock();
        let inner: &mut Inner = &mut inner;
        let (sys, s) = (&inner.scene.system, &inner.scene.state);
        sys.energies(&s.x, &s.v, &mut inner.energies);
        let e = &inner.energies;
        let d = PyDict::new(py);
        d.set_item("kinetic", e.kinetic)?;
        d.set_item("potential", e.potential())?;
        d.set_item("total", e.total())?;
        for (name, value) in sys.potential_terms(&s.x).iter().zip(&e.terms) {
            d.set_item(name, *value)?;
        }
        Ok(d)
    }

    /// The time now (s).
    #[getter]
    fn t(&self) -> f64 {
        self.lock().scene.state.t
    }
    /// Steps taken.
    #[getter]
    fn steps(&self) -> usize {
        self.lock().steps
    }
    /// The run's number of steps to `t_end`.
    #[getter]
    fn n_steps(&self) -> usize {
        self.lock().n_steps
    }
    /// The step (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.lock().cfg.dt
    }
    /// The end time (s) of the run the scene describes.
    #[getter]
    fn t_end(&self) -> f64 {
        self.lock().cfg.t_end
    }
    /// The integrator's name.
    #[getter]
    fn integrator(&self) -> String {
        self.lock().cfg.integrator.clone()
    }
    /// 2 or 3.
    #[getter]
    fn dim(&self) -> usize {
        self.lock().scene.dim
    }
    /// Number of particles.
    #[getter]
    fn particles(&self) -> usize {
        particle_count(&self.lock().scene.system.layout)
    }
    /// Number of fixed particles.
    #[getter]
    fn fixed(&self) -> usize {
        self.lock().scene.counts.fixed
    }
    /// Degrees of freedom that move (as `stiffbench check`).
    #[getter]
    fn dofs(&self) -> usize {
        self.lock().scene.counts.dofs
    }
    /// The force terms: a list of `(name, elements)` (as `stiffbench check`).
    #[getter]
    fn terms<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        PyList::new(py, self.lock().scene.counts.terms.clone())
    }
    /// Why the stepping stopped (None while it goes on).
    #[getter]
    fn diverged(&self) -> Option<String> {
        self.lock().diverged.clone()
    }
    /// The statistics of the steps taken, as JSON text (summary.json's `stats`).
    #[getter]
    fn stats_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.lock().stats).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }
    /// The scene's name in messages (its path, or `<string>`).
    #[getter]
    fn file(&self) -> String {
        self.file.clone()
    }
}

/// Runs the experiment file `path` into the folder `out` (`jobs` threads; `force` as the flag).
/// Returns `out`.
#[pyfunction]
#[pyo3(signature = (path, out, jobs = None, force = false))]
fn experiment(py: Python<'_>, path: &str, out: &str, jobs: Option<usize>, force: bool) -> PyResult<String> {
    use stiffbench::experiment::{run_text_with, ExperimentError, RunOptions};
    let p = Path::new(path);
    let text = stiffbench::limits::read_input(p)
        .map_err(|e| PyValueError::new_err(format!("{path}: cannot read the experiment file: {e}")))?;
    stiffbench::experiment::check_jobs(jobs).map_err(|e| PyValueError::new_err(format!("{path}: {e}")))?;
    let opts = RunOptions {
        out: Some(out.into()),
        jobs,
        shard: None,
        quiet: true,
    };
    let done = py.detach(|| run_text_with(&text, p, &opts, force));
    match done {
        Ok(dir) => Ok(dir.display().to_string()),
        Err(ExperimentError::Input(m)) => Err(PyValueError::new_err(m)),
        Err(ExperimentError::Internal(m)) => Err(PyRuntimeError::new_err(m)),
    }
}

/// The integrator names, in `stiffbench list`'s order.
#[pyfunction]
fn integrators() -> Vec<&'static str> {
    IntegratorKind::ALL.iter().map(|k| k.name()).collect()
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(experiment, m)?)?;
    m.add_function(wrap_pyfunction!(integrators, m)?)?;
    m.add_class::<Sim>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
