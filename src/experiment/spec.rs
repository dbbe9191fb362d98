//! The experiment file: parsed and checked key by key, so that every error names the file and the key.
//!
//! Nothing here touches the scene: [`Spec::parse`] only reads the experiment's own TOML, so that
//! `merge` can rebuild the specification from the text stored beside the shards' results.

use super::lookup;
use super::ExperimentError;
use std::path::{Path, PathBuf};
use toml::Value;

/// How `error` is measured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorNorm {
    /// RMS over moving particles of |x(t_end) - x_ref(t_end)| (m), the contract's norm
    FinalRms,
    /// maximum over the recorded times of that RMS (m)
    MaxSampled,
    /// |E(t_end) - E_ref(t_end)| (J)
    Energy,
    /// |phase(t_end) - phase_ref(t_end)| (rad) of an oscillating closed form
    Phase,
    /// RMS over the moving particles and rigid bodies at t_end of |x - x_ref| for a particle and
    /// `sqrt(|x_c - x_c,ref|^2 + (r_g theta)^2)` for a body (m): `theta` the geodesic angle of
    /// `q_ref^-1 q` (rad), `r_g` the body's radius of gyration (m); without bodies it is
    /// `final-rms`
    FinalPose,
    /// maximum over the recorded times of the `final-pose` distance (m)
    MaxSampledPose,
    /// RMS over the moving rigid bodies of the geodesic angle of `q_ref^-1 q` at t_end (rad)
    FinalRotation,
}

impl ErrorNorm {
    /// Every norm, in the order the messages list them.
    pub const ALL: [ErrorNorm; 7] = [
        ErrorNorm::FinalRms,
        ErrorNorm::MaxSampled,
        ErrorNorm::Energy,
        ErrorNorm::Phase,
        ErrorNorm::FinalPose,
        ErrorNorm::MaxSampledPose,
        ErrorNorm::FinalRotation,
    ];
    /// The norm named `name` in the experiment file.
    pub fn from_name(name: &str) -> Option<ErrorNorm> {
        ErrorNorm::ALL.into_iter().find(|n| n.name() == name)
    }
    /// Name in the experiment file.
    pub fn name(self) -> &'static str {
        match self {
            ErrorNorm::FinalRms => "final-rms",
            ErrorNorm::MaxSampled => "max-sampled",
            ErrorNorm::Energy => "energy",
            ErrorNorm::Phase => "phase",
            ErrorNorm::FinalPose => "final-pose",
            ErrorNorm::MaxSampledPose => "max-sampled-pose",
            ErrorNorm::FinalRotation => "final-rotation",
        }
    }
    /// Whether the norm reads every recorded state (so that runs and references record them).
    pub fn sampled(self) -> bool {
        matches!(self, ErrorNorm::MaxSampled | ErrorNorm::MaxSampledPose)
    }
    /// Whether the norm reads the bodies' orientations.
    pub fn reads_orientations(self) -> bool {
        matches!(
            self,
            ErrorNorm::FinalPose | ErrorNorm::MaxSampledPose | ErrorNorm::FinalRotation
        )
    }
    /// Unit of the error.
    pub fn unit(self) -> &'static str {
        match self {
            ErrorNorm::Energy => "J",
            ErrorNorm::Phase | ErrorNorm::FinalRotation => "rad",
            _ => "m",
        }
    }
    /// One sentence for the report.
    pub fn describe(self) -> &'static str {
        match self {
            ErrorNorm::FinalRms => {
                "`final-rms`: the root mean square over the moving particles of |x(t_end) - x_ref(t_end)| (m)"
            }
            ErrorNorm::MaxSampled => {
                "`max-sampled`: the largest, over the recorded times t, of the root mean square over the moving particles of |x(t) - x_ref(t)| (m)"
            }
            ErrorNorm::Energy => "`energy`: |E(t_end) - E_ref(t_end)| (J), the error of the total energy at the end",
            ErrorNorm::Phase => {
                "`phase`: |phi(t_end) - phi_ref(t_end)| (rad, wrapped to [0, pi]), the phase of the oscillation along its initial direction, phi = atan2(-(v + gamma y)/omega_d, y) (for the pendulum, of theta and theta'/omega)"
            }
            ErrorNorm::FinalPose => POSE_TEXT,
            ErrorNorm::MaxSampledPose => {
                "`max-sampled-pose`: the largest, over the recorded times t, of the `final-pose` distance at t (m): the root mean square over the moving particles of |x - x_ref| and over the moving rigid bodies of sqrt(|x_c - x_c,ref|^2 + (r_g theta)^2), theta = |log(q_ref^-1 q)| the geodesic rotation angle (rad; 2D: the wrapped angle difference), r_g = sqrt((J1 + J2 + J3)/(3 m)) the body's radius of gyration (m; 2D: sqrt(J/m))"
            }
            ErrorNorm::FinalRotation => {
                "`final-rotation`: the root mean square over the moving rigid bodies of theta = |log(q_ref^-1 q)| at t_end, the geodesic angle of the rotation from the reference's orientation to the run's (rad, in [0, pi]; 2D: the wrapped angle difference); particles and centres are not counted"
            }
        }
    }
}

/// The report's sentence for `final-pose`.
const POSE_TEXT: &str = "`final-pose`: the root mean square at t_end over the moving particles of |x - x_ref| and over the moving rigid bodies of sqrt(|x_c - x_c,ref|^2 + (r_g theta)^2) (m), each particle and each body one term: x_c the body's centre, theta = |log(q_ref^-1 q)| = 2 atan2(|vec|, |w|) of q_ref^-1 q the geodesic rotation angle (rad, q and -q alike; 2D: the wrapped angle difference), r_g = sqrt((J1 + J2 + J3)/(3 m)) the body's radius of gyration (m, the RMS over axes of sqrt(J_n/m); 2D: sqrt(J/m)); without bodies it equals `final-rms`";

/// A closed-form solution computed from the scene's data.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClosedForm {
    /// one particle on an anchored zero-rest spring, no damping
    HarmonicOscillator,
    /// one particle on an anchored zero-rest spring with damping (spring kd plus drag)
    DampedOscillator,
    /// one particle under gravity alone
    FreeFall,
    /// one particle on a rigid rod (`[[constraint]] kind = "distance"` to an anchor) under gravity:
    /// `theta(t) = theta0 cos(w t) + (theta0'/w) sin(w t)`, `w = sqrt(g/L) / (1 + theta0^2/16)`
    /// (the small-angle solution with the first finite-amplitude correction of the period;
    /// accurate to O(theta0^3))
    SmallAnglePendulum,
}

impl ClosedForm {
    /// Every closed form, in the order the messages list them.
    pub const ALL: [ClosedForm; 4] = [
        ClosedForm::HarmonicOscillator,
        ClosedForm::DampedOscillator,
        ClosedForm::FreeFall,
        ClosedForm::SmallAnglePendulum,
    ];
    /// The closed form named `name` in the experiment file.
    pub fn from_name(name: &str) -> Option<ClosedForm> {
        ClosedForm::ALL.into_iter().find(|c| c.name() == name)
    }
    /// Whether it oscillates (so that the `phase` norm applies).
    pub fn oscillates(self) -> bool {
        self != ClosedForm::FreeFall
    }
    /// Name in the experiment file.
    pub fn name(self) -> &'static str {
        match self {
            ClosedForm::HarmonicOscillator => "harmonic-oscillator",
            ClosedForm::DampedOscillator => "damped-oscillator",
            ClosedForm::FreeFall => "free-fall",
            ClosedForm::SmallAnglePendulum => "small-angle-pendulum",
        }
    }
}

/// What `error` is measured against.
#[derive(Clone, Debug, PartialEq)]
pub enum Reference {
    /// no reference: the error column stays empty
    None,
    /// a run of the same scene (for each swept combination)
    Run {
        /// integrator name
        integrator: String,
        /// fixed step, or the macro step of an adaptive reference (default: the smallest dt / 10)
        dt: Option<f64>,
        /// relative tolerance (rk45)
        rtol: Option<f64>,
        /// absolute tolerance (rk45)
        atol: Option<f64>,
    },
    /// a closed form
    Closed(ClosedForm),
    /// runs of another scene (`[reference] scene = "other.toml"`): the distance to, e.g., the
    /// rigid-rod solution of a spring scene
    Scene(SceneRef),
    /// a stored state at t_end (`[reference] file = "state.txt"`): one number a line (`#`
    /// comments), the positions of the moving particles (x1, y1, ..., in particle order) and
    /// optionally their velocities after them, e.g. a peer's reference solution
    File {
        /// the path as written
        label: String,
        /// the path resolved against the experiment file's folder
        path: PathBuf,
    },
}

/// `[reference] scene = ...`: another scene (with its own overrides) that the runs are measured
/// against, pairing the moving particles of both scenes in order.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneRef {
    /// the path as written
    pub label: String,
    /// the path resolved against the experiment file's folder
    pub path: PathBuf,
    /// `set`: overrides applied to the reference scene, as (dotted path, value), in file order
    /// (the experiment's `[sweep]` is not applied to it)
    pub set: Vec<(String, Value)>,
    /// `integrator = "same"` (None): each run is compared with a run of the reference scene with
    /// the run's own integrator and dt; otherwise one run of the named integrator
    pub integrator: Option<String>,
    /// the fixed step of a named integrator
    pub dt: Option<f64>,
    /// relative tolerance of an adaptive named integrator
    pub rtol: Option<f64>,
    /// absolute tolerance of an adaptive named integrator
    pub atol: Option<f64>,
}

impl SceneRef {
    /// The `KEY=VALUE` overrides of `set`.
    pub fn overrides(&self) -> Vec<String> {
        self.set
            .iter()
            .map(|(k, v)| format!("{k}={}", override_value(v)))
            .collect()
    }
}

/// `[stability]`: the largest stable step for each integrator and swept stiffness.
#[derive(Clone, Debug, PartialEq)]
pub struct StabilitySpec {
    /// periods of the stiffest spring each trial runs for
    pub periods: f64,
    /// the smallest step tried (s)
    pub h_min: f64,
    /// the largest step tried (s)
    pub h_max: f64,
    /// relative width of the final bracket of the geometric bisection
    pub tolerance: f64,
    /// the swept dotted path that holds the stiffness (N/m)
    pub stiffness_key: String,
    /// a trial is unstable when |E(t) - E(0)| exceeds this factor times the energy scale
    pub energy_factor: f64,
    /// every trial takes at least this many steps
    pub min_steps: usize,
    /// integrators (default: the experiment's)
    pub integrators: Vec<String>,
    /// compute the linear frontier beside the bisection (and seed the runs with its modes)
    pub linear: bool,
    /// amplitude of the seed added to every mode of the initial state (m; 0: no seed)
    pub perturbation: f64,
    /// the most steps a trial takes to let a barely unstable mode grow (the growth rule's cap)
    pub max_growth_steps: usize,
}

/// `[plot]`
#[derive(Clone, Debug, PartialEq, Default)]
pub struct PlotSpec {
    /// the step of the runs whose energy is plotted against time (default: the largest dt)
    pub energy_dt: Option<f64>,
    /// the integrators whose energy is plotted (default: all)
    pub energy_integrators: Option<Vec<String>>,
    /// the swept values of the runs whose energy is plotted (default: the first combination)
    pub energy_at: Vec<(String, Value)>,
    /// target errors of the cost comparison (default: one chosen from the data)
    pub target_error: Vec<f64>,
    /// the energy axis of the energy plot: "total" (J, default) or "relative" (|E - E0| / |E0|, log)
    pub energy_axis: Option<String>,
    /// also write every plot as PNG beside its SVG
    pub png: bool,
    /// `cost = "wall" | "nfe"`: the x axis of the work-precision diagram and the measure of the
    /// cost verdicts (default wall time)
    pub cost: Cost,
    /// `ladder = "KEY"`: the swept stiffness of the stiffness ladder's plots (iterations per step
    /// and error against it, [`super::report_ladder`])
    pub ladder: Option<String>,
}

/// What a run's cost is measured in: the work-precision diagram's x axis and the verdicts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Cost {
    /// wall time of the step loop (s): the median of the timed repeats
    #[default]
    Wall,
    /// force evaluations (CVODE's `nfe`): a count that does not depend on the machine
    Nfe,
}

impl Cost {
    /// The cost named `name` (`--cost`, `[plot] cost`).
    pub fn from_name(name: &str) -> Option<Cost> {
        match name {
            "wall" => Some(Cost::Wall),
            "nfe" => Some(Cost::Nfe),
            _ => None,
        }
    }
    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Cost::Wall => "wall",
            Cost::Nfe => "nfe",
        }
    }
}

/// One run's step and tolerances within a combination: a fixed-step integrator runs once per
/// `dt`; with a tolerance sweep (`rtol = [...]`) an adaptive one runs once per tolerance, with the
/// largest `dt` as its output interval (and first step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Level {
    /// the step (s): fixed, or the output interval of an adaptive run
    pub dt: f64,
    /// the swept (rtol, atol) of an adaptive run (atol None: the experiment's or scene's default)
    pub tol: Option<(f64, Option<f64>)>,
}

/// A parsed experiment file.
#[derive(Clone, Debug, PartialEq)]
pub struct Spec {
    /// the file as given
    pub file: PathBuf,
    /// the file name used in messages
    pub label: String,
    /// experiment name (default: the file's stem)
    pub name: String,
    /// the question the experiment answers (shown in the report)
    pub question: Option<String>,
    /// the scene path as written
    pub scene_label: String,
    /// the scene path resolved against the experiment file's folder (`builtin:NAME` for a scene
    /// shipped in the binary)
    pub scene: PathBuf,
    /// integrators of the runs
    pub integrators: Vec<String>,
    /// steps of the runs (s)
    pub dt: Vec<f64>,
    /// end time (s); default the scene's `[integrator] t_end`
    pub t_end: Option<f64>,
    /// recording interval in steps (default: about 500 records a run)
    pub every: Option<usize>,
    /// rk45 tolerance of the runs (default: the scene's, then 1e-6)
    pub rtol: Option<f64>,
    /// rk45 absolute tolerance of the runs
    pub atol: Option<f64>,
    /// `rtol = [...]`: the tolerance sweep of the adaptive integrators (empty: none)
    pub rtols: Vec<f64>,
    /// `atol = [...]` beside a tolerance sweep: one for each rtol (empty: `atol` for all)
    pub atols: Vec<f64>,
    /// `repeats = N`: each run is timed N times, one at a time (None: one sample, taken while
    /// the runs share the pool)
    pub repeats: Option<usize>,
    /// swept dotted paths and their values (in file order)
    pub sweep: Vec<(String, Vec<Value>)>,
    /// what `error` is measured against
    pub reference: Reference,
    /// how `error` is measured
    pub error_norm: ErrorNorm,
    /// the stability frontier, when asked
    pub stability: Option<StabilitySpec>,
    /// plot settings
    pub plot: PlotSpec,
    /// the constraint experiments' metrics (`[constraint_metrics]`, see [`super::constraint_metrics`])
    pub constraint_metrics: Option<super::constraint_metrics::Metrics>,
}

/// Renders a TOML value as a `--set` value and a CSV cell (strings without quotes in the cell).
pub fn render_value(v: &Value) -> String {
    match v {
        Value::Float(f) => fmt_f64(*f),
        Value::Integer(i) => i.to_string(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The `--set` form of a value (strings quoted).
pub fn override_value(v: &Value) -> String {
    match v {
        Value::Float(f) => {
            if f.is_finite() && f.fract() == 0.0 && f.abs() < 1e15 {
                format!("{f:.1}")
            } else {
                format!("{f:e}")
            }
        }
        other => other.to_string(),
    }
}

/// False for a NaN or a negative infinity, also inside an array or a table; `inf` (the rigid
/// limit of a stiffness) is allowed, and the scene's validator decides where it means something.
fn sweepable_numbers(v: &Value) -> bool {
    match v {
        Value::Float(f) => f.is_finite() || *f == f64::INFINITY,
        Value::Array(a) => a.iter().all(sweepable_numbers),
        Value::Table(t) => t.values().all(sweepable_numbers),
        _ => true,
    }
}

/// Shortest round-trip display of a float.
pub fn fmt_f64(f: f64) -> String {
    format!("{f}")
}

struct Ctx<'a> {
    label: &'a str,
}

impl Ctx<'_> {
    fn bad(&self, key: &str, msg: impl std::fmt::Display) -> ExperimentError {
        ExperimentError::Input(format!("{}: {}: {}", self.label, key, msg))
    }
    fn type_name(v: &Value) -> &'static str {
        match v {
            Value::String(_) => "a string",
            Value::Integer(_) => "an integer",
            Value::Float(_) => "a float",
            Value::Boolean(_) => "a boolean",
            Value::Datetime(_) => "a date-time",
            Value::Array(_) => "an array",
            Value::Table(_) => "a table",
        }
    }
    fn keys(&self, t: &toml::Table, path: &str, allowed: &[&str]) -> Result<(), ExperimentError> {
        for k in t.keys() {
            if !allowed.contains(&k.as_str()) {
                let list: Vec<String> = allowed.iter().map(|a| format!("`{a}`")).collect();
                return Err(self.bad(
                    &join(path, k),
                    format!("unknown key (expected one of {})", list.join(", ")),
                ));
            }
        }
        Ok(())
    }
    fn num(&self, v: &Value, key: &str) -> Result<f64, ExperimentError> {
        match v {
            Value::Float(f) => Ok(*f),
            Value::Integer(i) => Ok(*i as f64),
            o => Err(self.bad(key, format!("expected a number, found {}", Self::type_name(o)))),
        }
    }
    fn pos(&self, v: &Value, key: &str) -> Result<f64, ExperimentError> {
        let x = self.num(v, key)?;
        if !(x.is_finite() && x > 0.0) {
            return Err(self.bad(key, format!("must be a finite number > 0, found {x}")));
        }
        Ok(x)
    }
    fn opt_pos(&self, t: &toml::Table, path: &str, key: &str) -> Result<Option<f64>, ExperimentError> {
        t.get(key).map(|v| self.pos(v, &join(path, key))).transpose()
    }
    fn string(&self, v: &Value, key: &str) -> Result<String, ExperimentError> {
        match v {
            Value::String(s) => Ok(s.clone()),
            o => Err(self.bad(key, format!("expected a string, found {}", Self::type_name(o)))),
        }
    }
    fn table<'v>(&self, v: &'v Value, key: &str) -> Result<&'v toml::Table, ExperimentError> {
        v.as_table()
            .ok_or_else(|| self.bad(key, format!("expected a table, found {}", Self::type_name(v))))
    }
    fn integrator(&self, v: &Value, key: &str) -> Result<String, ExperimentError> {
        let s = self.string(v, key)?;
        if lookup::integrator_info(&s).is_none() {
            let names = lookup::integrator_names();
            return Err(self.bad(
                key,
                format!(
                    "unknown integrator \"{s}\" (expected one of {})",
                    names.join(", ")
                ),
            ));
        }
        Ok(s)
    }
    fn integrators(&self, v: &Value, key: &str) -> Result<Vec<String>, ExperimentError> {
        let arr = v.as_array().ok_or_else(|| {
            self.bad(
                key,
                format!(
                    "expected an array of integrator names, found {}",
                    Self::type_name(v)
                ),
            )
        })?;
        if arr.is_empty() {
            return Err(self.bad(key, "needs at least one integrator"));
        }
        let mut out: Vec<String> = Vec::new();
        for (i, x) in arr.iter().enumerate() {
            let s = self.integrator(x, &format!("{key}[{i}]"))?;
            if out.contains(&s) {
                return Err(self.bad(&format!("{key}[{i}]"), format!("\"{s}\" is listed twice")));
            }
            out.push(s);
        }
        Ok(out)
    }
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else if key.contains('.') || key.contains('*') {
        format!("{path}.\"{key}\"")
    } else {
        format!("{path}.{key}")
    }
}

/// The top-level keys of an experiment file.
const TOP_KEYS: [&str; 17] = [
    "repeats",
    "name",
    "question",
    "scene",
    "integrators",
    "dt",
    "t_end",
    "every",
    "rtol",
    "atol",
    "sweep",
    "reference",
    "error_norm",
    "stability",
    "plot",
    "constraint_metrics",
    "output",
];

/// The TOML table of the experiment file's text; a syntax error names its line.
fn parse_toml(text: &str, label: &str) -> Result<toml::Table, ExperimentError> {
    text.parse::<toml::Table>().map_err(|e| {
        let msg = e.message().to_string();
        let line = e
            .span()
            .map(|s| {
                format!(
                    "line {}",
                    text[..s.start.min(text.len())].matches('\n').count() + 1
                )
            })
            .unwrap_or_else(|| "syntax".to_string());
        ExperimentError::Input(format!("{label}: {line}: {msg}"))
    })
}

/// The parts of the experiment file, one function each, in the order [`Spec::parse`] checks them.
impl Ctx<'_> {
    /// `name` (default: the file's stem).
    fn name(&self, doc: &toml::Table, path: &Path) -> Result<String, ExperimentError> {
        Ok(match doc.get("name") {
            Some(v) => {
                let s = self.string(v, "name")?;
                if s.is_empty() || s.contains('/') || s.contains('\\') || s == "." || s == ".." {
                    return Err(self.bad("name", "must be a non-empty name without path separators"));
                }
                s
            }
            None => path
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_else(|| "experiment".to_string()),
        })
    }

    /// `scene`: as written, and resolved against the experiment file's folder (or a built-in scene).
    fn scene(&self, doc: &toml::Table, path: &Path) -> Result<(String, PathBuf), ExperimentError> {
        let scene_label = match doc.get("scene") {
            Some(v) => self.string(v, "scene")?,
            None => {
                return Err(self.bad(
                    "scene",
                    "missing (required): the scene file, relative to this file",
                ))
            }
        };
        let base = path.parent().map(|p| p.to_path_buf()).unwrap_or_default();
        let scene = match scene_label.strip_prefix("builtin:") {
            Some(b) => {
                if crate::scene::builtin(b).is_none() {
                    let names: Vec<&str> = crate::scene::builtin_names().collect();
                    return Err(self.bad(
                        "scene",
                        format!("no built-in scene \"{b}\" (built in: {})", names.join(", ")),
                    ));
                }
                PathBuf::from(&scene_label)
            }
            None => base.join(&scene_label),
        };
        Ok((scene_label, scene))
    }

    /// `dt`: one step or a list of distinct steps (optional with `[stability]`).
    fn steps(&self, doc: &toml::Table, has_stability: bool) -> Result<Vec<f64>, ExperimentError> {
        Ok(match doc.get("dt") {
            Some(Value::Array(a)) => {
                let mut out: Vec<f64> = Vec::new();
                for (i, x) in a.iter().enumerate() {
                    let h = self.pos(x, &format!("dt[{i}]"))?;
                    if out.contains(&h) {
                        return Err(self.bad(&format!("dt[{i}]"), format!("{h} is listed twice")));
                    }
                    out.push(h);
                }
                if out.is_empty() && !has_stability {
                    return Err(self.bad("dt", "needs at least one step"));
                }
                out
            }
            Some(v @ (Value::Float(_) | Value::Integer(_))) => vec![self.pos(v, "dt")?],
            Some(v) => {
                return Err(self.bad(
                    "dt",
                    format!("expected an array of steps, found {}", Ctx::type_name(v)),
                ))
            }
            None if has_stability => Vec::new(),
            None => return Err(self.bad("dt", "missing (required): a list of steps (s)")),
        })
    }

    /// `rtol` / `atol` (`key`): one tolerance (`(Some, [])`), or a list of distinct ones swept
    /// (`(None, list)`).
    fn tolerances(&self, doc: &toml::Table, key: &str) -> Result<(Option<f64>, Vec<f64>), ExperimentError> {
        match doc.get(key) {
            None => Ok((None, Vec::new())),
            Some(Value::Array(a)) => {
                let mut out: Vec<f64> = Vec::new();
                for (i, x) in a.iter().enumerate() {
                    let r = self.pos(x, &format!("{key}[{i}]"))?;
                    if key == "rtol" && out.contains(&r) {
                        return Err(self.bad(&format!("{key}[{i}]"), format!("{r} is listed twice")));
                    }
                    out.push(r);
                }
                if out.is_empty() {
                    return Err(self.bad(key, "needs at least one tolerance"));
                }
                Ok((None, out))
            }
            Some(v) => Ok((Some(self.pos(v, key)?), Vec::new())),
        }
    }

    /// `[sweep]`: dotted paths and their values (numbers, finite or `inf`; strings; booleans), in
    /// file order.
    fn sweep(&self, v: &Value) -> Result<Vec<(String, Vec<Value>)>, ExperimentError> {
        let t = self.table(v, "sweep")?;
        let mut sweep = Vec::new();
        for (k, vals) in t {
            let key = join("sweep", k);
            if !k.contains('=') && k.trim().is_empty() {
                return Err(self.bad(&key, "empty path"));
            }
            let arr = vals.as_array().ok_or_else(|| {
                self.bad(
                    &key,
                    format!("expected an array of values, found {}", Ctx::type_name(vals)),
                )
            })?;
            if arr.is_empty() {
                return Err(self.bad(&key, "needs at least one value"));
            }
            if let Some(i) = arr.iter().position(|v| !sweepable_numbers(v)) {
                return Err(self.bad(
                    &format!("{key}[{i}]"),
                    format!(
                        "sweep values must be finite numbers, inf or strings, found {}",
                        arr[i]
                    ),
                ));
            }
            sweep.push((k.clone(), arr.clone()));
        }
        Ok(sweep)
    }

    /// `[reference]`: a closed form, or a run of an integrator (with `dt`, or `rtol`/`atol` when
    /// it is adaptive).
    fn reference(&self, v: &Value, base: &Path) -> Result<Reference, ExperimentError> {
        let t = self.table(v, "reference")?;
        self.keys(
            t,
            "reference",
            &[
                "integrator",
                "rtol",
                "atol",
                "dt",
                "closed_form",
                "scene",
                "set",
                "file",
            ],
        )?;
        if let Some(f) = t.get("file") {
            if let Some(k) = t.keys().find(|k| *k != "file") {
                return Err(self.bad(&format!("reference.{k}"), "not allowed with `file`"));
            }
            let label = self.string(f, "reference.file")?;
            if label.is_empty() {
                return Err(self.bad("reference.file", "expected a file, relative to this file"));
            }
            return Ok(Reference::File {
                path: base.join(&label),
                label,
            });
        }
        if t.contains_key("scene") {
            return self.scene_reference(t, base);
        }
        if t.contains_key("set") {
            return Err(self.bad(
                "reference.set",
                "only with `scene` (the overrides of the reference scene)",
            ));
        }
        if let Some(cf) = t.get("closed_form") {
            for k in ["integrator", "rtol", "atol", "dt"] {
                if t.contains_key(k) {
                    return Err(self.bad(&format!("reference.{k}"), "not allowed with `closed_form`"));
                }
            }
            let s = self.string(cf, "reference.closed_form")?;
            return match ClosedForm::from_name(&s) {
                Some(c) => Ok(Reference::Closed(c)),
                None => Err(self.bad(
                    "reference.closed_form",
                    format!(
                        "unknown closed form \"{s}\" (expected one of {})",
                        quoted(ClosedForm::ALL.iter().map(|c| c.name()))
                    ),
                )),
            };
        }
        let integrator = match t.get("integrator") {
            Some(v) => self.integrator(v, "reference.integrator")?,
            None => {
                return Err(self.bad(
                    "reference.integrator",
                    "missing (required): an integrator (with `rtol` or `dt`), or use `closed_form`",
                ))
            }
        };
        let dt = self.opt_pos(t, "reference", "dt")?;
        let rtol = self.opt_pos(t, "reference", "rtol")?;
        let atol = self.opt_pos(t, "reference", "atol")?;
        let adaptive = lookup::integrator_info(&integrator).is_some_and(|i| i.adaptive);
        if !adaptive && dt.is_none() {
            return Err(self.bad(
                "reference.dt",
                format!("missing (required): the fixed step of the {integrator} reference"),
            ));
        }
        if !adaptive && (rtol.is_some() || atol.is_some()) {
            let k = if rtol.is_some() { "rtol" } else { "atol" };
            return Err(self.bad(&format!("reference.{k}"), format!("{integrator} is not adaptive")));
        }
        Ok(Reference::Run {
            integrator,
            dt,
            rtol,
            atol,
        })
    }

    /// `[reference] scene = "other.toml"` with `set = { KEY = VALUE, ... }` and `integrator =
    /// "same"` (or a named integrator with `dt`, or `rtol`/`atol` when it is adaptive).
    fn scene_reference(&self, t: &toml::Table, base: &Path) -> Result<Reference, ExperimentError> {
        if t.contains_key("closed_form") {
            return Err(self.bad("reference.closed_form", "not allowed with `scene`"));
        }
        let label = self.string(&t["scene"], "reference.scene")?;
        if label.is_empty() || label.starts_with("builtin:") {
            return Err(self.bad("reference.scene", "expected a scene file, relative to this file"));
        }
        let set = match t.get("set") {
            None => Vec::new(),
            Some(v) => self.reference_set(v)?,
        };
        let integrator = match t.get("integrator") {
            Some(Value::String(s)) if s == "same" => None,
            Some(v) => Some(self.integrator(v, "reference.integrator")?),
            None => {
                return Err(self.bad(
                    "reference.integrator",
                    "missing (required): \"same\" (each run against a run of the reference scene with its own integrator and dt) or an integrator name",
                ))
            }
        };
        let dt = self.opt_pos(t, "reference", "dt")?;
        let rtol = self.opt_pos(t, "reference", "rtol")?;
        let atol = self.opt_pos(t, "reference", "atol")?;
        match &integrator {
            None => {
                if let Some(k) = ["dt", "rtol", "atol"].into_iter().find(|k| t.contains_key(*k)) {
                    return Err(self.bad(
                        &format!("reference.{k}"),
                        "not allowed with integrator = \"same\" (each reference run takes its run's settings)",
                    ));
                }
            }
            Some(name) => {
                let adaptive = lookup::integrator_info(name).is_some_and(|i| i.adaptive);
                if !adaptive && dt.is_none() {
                    return Err(self.bad(
                        "reference.dt",
                        format!("missing (required): the fixed step of the {name} reference"),
                    ));
                }
                if !adaptive && (rtol.is_some() || atol.is_some()) {
                    let k = if rtol.is_some() { "rtol" } else { "atol" };
                    return Err(self.bad(&format!("reference.{k}"), format!("{name} is not adaptive")));
                }
            }
        }
        Ok(Reference::Scene(SceneRef {
            path: base.join(&label),
            label,
            set,
            integrator,
            dt,
            rtol,
            atol,
        }))
    }

    /// `reference.set`: dotted paths of the reference scene and their values (as `[sweep]`'s).
    fn reference_set(&self, v: &Value) -> Result<Vec<(String, Value)>, ExperimentError> {
        let mut out = Vec::new();
        for (k, val) in self.table(v, "reference.set")? {
            let key = join("reference.set", k);
            if k.trim().is_empty() {
                return Err(self.bad(&key, "empty path"));
            }
            if !sweepable_numbers(val) {
                return Err(self.bad(
                    &key,
                    format!("expected a finite number, inf or a string, found {val}"),
                ));
            }
            out.push((k.clone(), val.clone()));
        }
        Ok(out)
    }

    /// `error_norm` (default `final-rms`); the phase norm needs an oscillating closed form.
    fn error_norm(&self, doc: &toml::Table, reference: &Reference) -> Result<ErrorNorm, ExperimentError> {
        let error_norm = match doc.get("error_norm") {
            None => ErrorNorm::FinalRms,
            Some(v) => {
                let s = self.string(v, "error_norm")?;
                ErrorNorm::from_name(&s).ok_or_else(|| {
                    self.bad(
                        "error_norm",
                        format!(
                            "unknown norm \"{s}\" (expected one of {})",
                            quoted(ErrorNorm::ALL.iter().map(|n| n.name()))
                        ),
                    )
                })?
            }
        };
        if matches!(reference, Reference::File { .. }) && error_norm.reads_orientations() {
            return Err(self.bad(
                "error_norm",
                format!(
                    "a stored reference (`reference.file`) holds no orientations: \"{}\" needs a reference run",
                    error_norm.name()
                ),
            ));
        }
        if matches!(reference, Reference::File { .. }) && !matches!(error_norm, ErrorNorm::FinalRms) {
            return Err(self.bad(
                "error_norm",
                format!(
                    "a stored reference (`reference.file`) holds the state at t_end only: \"{}\" needs a reference run or a closed form",
                    error_norm.name()
                ),
            ));
        }
        let oscillating = matches!(reference, Reference::Closed(c) if c.oscillates());
        if error_norm == ErrorNorm::Phase && !oscillating {
            return Err(self.bad(
                "error_norm",
                "the phase norm needs an oscillating closed-form reference: closed_form = \"harmonic-oscillator\", \"damped-oscillator\" or \"small-angle-pendulum\"",
            ));
        }
        Ok(error_norm)
    }

    /// `[stability]`: the search's bounds, tolerance and budget, the swept stiffness key (its values
    /// must be > 0) and the integrators (default: the experiment's).
    fn stability(
        &self,
        v: &Value,
        sweep: &[(String, Vec<Value>)],
        integrators: &[String],
    ) -> Result<StabilitySpec, ExperimentError> {
        let t = self.table(v, "stability")?;
        self.keys(
            t,
            "stability",
            &[
                "periods",
                "h_min",
                "h_max",
                "tolerance",
                "stiffness_key",
                "energy_factor",
                "min_steps",
                "integrators",
                "linear",
                "perturbation",
                "max_growth_steps",
            ],
        )?;
        let periods = self.opt_pos(t, "stability", "periods")?.unwrap_or(20.0);
        let h_min = self.opt_pos(t, "stability", "h_min")?.unwrap_or(1e-9);
        let h_max = self.opt_pos(t, "stability", "h_max")?.unwrap_or(1.0);
        if h_min >= h_max {
            return Err(self.bad(
                "stability.h_min",
                format!("must be below h_max = {h_max}, found {h_min}"),
            ));
        }
        let tolerance = self.opt_pos(t, "stability", "tolerance")?.unwrap_or(1e-3);
        if tolerance >= 1.0 {
            return Err(self.bad(
                "stability.tolerance",
                format!("must be below 1 (relative), found {tolerance}"),
            ));
        }
        let energy_factor = self.opt_pos(t, "stability", "energy_factor")?.unwrap_or(1e3);
        let min_steps = match t.get("min_steps") {
            Some(Value::Integer(k)) if *k >= 1 => *k as usize,
            Some(v) => {
                return Err(self.bad(
                    "stability.min_steps",
                    format!("expected an integer >= 1, found {v}"),
                ))
            }
            None => 20,
        };
        let stiffness_key = self.stiffness_key(t, sweep)?;
        let integrators = match t.get("integrators") {
            Some(v) => self.integrators(v, "stability.integrators")?,
            None => integrators.to_vec(),
        };
        let (linear, perturbation, max_growth_steps) = self.stability_seed(t)?;
        Ok(StabilitySpec {
            periods,
            h_min,
            h_max,
            tolerance,
            stiffness_key,
            energy_factor,
            min_steps,
            integrators,
            linear,
            perturbation,
            max_growth_steps,
        })
    }

    /// `stability.linear` (default true), `stability.perturbation` (m, >= 0, default 1e-6) and
    /// `stability.max_growth_steps` (an integer >= 1, default 20000).
    fn stability_seed(&self, t: &toml::Table) -> Result<(bool, f64, usize), ExperimentError> {
        let linear = match t.get("linear") {
            Some(Value::Boolean(b)) => *b,
            Some(o) => {
                return Err(self.bad(
                    "stability.linear",
                    format!("expected true or false, found {}", Self::type_name(o)),
                ))
            }
            None => true,
        };
        let perturbation = match t.get("perturbation") {
            Some(v) => {
                let a = self.num(v, "stability.perturbation")?;
                if !(a.is_finite() && a >= 0.0) {
                    return Err(self.bad(
                        "stability.perturbation",
                        format!("must be a finite number >= 0 (m), found {a}"),
                    ));
                }
                a
            }
            None => 1e-6,
        };
        let max_growth_steps = match t.get("max_growth_steps") {
            Some(Value::Integer(k)) if (1..=2_000_000).contains(k) => *k as usize,
            Some(v) => {
                return Err(self.bad(
                    "stability.max_growth_steps",
                    format!("expected an integer from 1 to 2000000, found {v}"),
                ))
            }
            None => 20_000,
        };
        Ok((linear, perturbation, max_growth_steps))
    }

    /// `stability.stiffness_key`: a swept key (default: the only one) whose values are all > 0.
    fn stiffness_key(
        &self,
        t: &toml::Table,
        sweep: &[(String, Vec<Value>)],
    ) -> Result<String, ExperimentError> {
        let stiffness_key = match t.get("stiffness_key") {
            Some(v) => {
                let k = self.string(v, "stability.stiffness_key")?;
                if !sweep.iter().any(|(s, _)| *s == k) {
                    return Err(self.bad(
                        "stability.stiffness_key",
                        format!("\"{k}\" is not a key of [sweep] (the stiffness must be swept)"),
                    ));
                }
                k
            }
            None if sweep.len() == 1 => sweep[0].0.clone(),
            None => {
                return Err(self.bad(
                    "stability.stiffness_key",
                    "missing (required): the swept dotted path of the stiffness, e.g. \"spring.*.ks\"",
                ))
            }
        };
        let (_, vals) = sweep.iter().find(|(s, _)| *s == stiffness_key).expect("checked");
        for (i, x) in vals.iter().enumerate() {
            let key = format!("{}[{i}]", join("sweep", &stiffness_key));
            let ks = self.num(x, &key)?;
            if !(ks.is_finite() && ks > 0.0) {
                return Err(self.bad(
                    &key,
                    format!("a stiffness for [stability] must be > 0, found {ks}"),
                ));
            }
        }
        Ok(stiffness_key)
    }

    /// `[plot]`: which runs' energy is plotted and how, the target errors, PNG copies.
    fn plot(
        &self,
        v: &Value,
        dt: &[f64],
        integrators: &[String],
        sweep: &[(String, Vec<Value>)],
    ) -> Result<PlotSpec, ExperimentError> {
        let mut plot = PlotSpec::default();
        let t = self.table(v, "plot")?;
        self.keys(
            t,
            "plot",
            &[
                "energy_dt",
                "energy_integrators",
                "energy_at",
                "target_error",
                "energy_axis",
                "png",
                "ladder",
                "cost",
            ],
        )?;
        if let Some(v) = t.get("cost") {
            let s = self.string(v, "plot.cost")?;
            plot.cost = Cost::from_name(&s).ok_or_else(|| {
                self.bad(
                    "plot.cost",
                    format!("expected \"wall\" or \"nfe\", found \"{s}\""),
                )
            })?;
        }
        plot.energy_dt = self.opt_pos(t, "plot", "energy_dt")?;
        if let Some(h) = plot.energy_dt {
            if !dt.contains(&h) {
                return Err(self.bad("plot.energy_dt", format!("{h} is not one of the experiment's dt")));
            }
        }
        if let Some(v) = t.get("energy_integrators") {
            let list = self.integrators(v, "plot.energy_integrators")?;
            for (i, s) in list.iter().enumerate() {
                if !integrators.contains(s) {
                    return Err(self.bad(
                        &format!("plot.energy_integrators[{i}]"),
                        format!("\"{s}\" is not one of the experiment's integrators"),
                    ));
                }
            }
            plot.energy_integrators = Some(list);
        }
        if let Some(v) = t.get("energy_at") {
            plot.energy_at = self.energy_at(v, sweep)?;
        }
        match t.get("target_error") {
            None => {}
            Some(Value::Array(a)) => {
                for (i, x) in a.iter().enumerate() {
                    plot.target_error
                        .push(self.pos(x, &format!("plot.target_error[{i}]"))?);
                }
            }
            Some(v) => plot.target_error.push(self.pos(v, "plot.target_error")?),
        }
        if let Some(v) = t.get("png") {
            plot.png = v.as_bool().ok_or_else(|| {
                self.bad(
                    "plot.png",
                    format!("expected true or false, found {}", Ctx::type_name(v)),
                )
            })?;
        }
        if let Some(v) = t.get("energy_axis") {
            let s = self.string(v, "plot.energy_axis")?;
            if s != "total" && s != "relative" {
                return Err(self.bad(
                    "plot.energy_axis",
                    format!("expected \"total\" or \"relative\", found \"{s}\""),
                ));
            }
            plot.energy_axis = Some(s);
        }
        if let Some(v) = t.get("ladder") {
            plot.ladder = Some(self.ladder_key(v, sweep)?);
        }
        Ok(plot)
    }

    /// `plot.ladder`: a swept key whose values are all stiffnesses > 0 (`inf` allowed).
    fn ladder_key(&self, v: &Value, sweep: &[(String, Vec<Value>)]) -> Result<String, ExperimentError> {
        let k = self.string(v, "plot.ladder")?;
        let Some((_, vals)) = sweep.iter().find(|(s, _)| *s == k) else {
            return Err(self.bad(
                "plot.ladder",
                format!("\"{k}\" is not a key of [sweep] (the ladder's stiffness must be swept)"),
            ));
        };
        for (i, x) in vals.iter().enumerate() {
            let key = format!("{}[{i}]", join("sweep", &k));
            let ks = self.num(x, &key)?;
            if ks.is_nan() || ks <= 0.0 {
                return Err(self.bad(&key, format!("a stiffness of the ladder must be > 0, found {ks}")));
            }
        }
        Ok(k)
    }

    /// `plot.energy_at`: swept keys and one of their swept values each.
    fn energy_at(
        &self,
        v: &Value,
        sweep: &[(String, Vec<Value>)],
    ) -> Result<Vec<(String, Value)>, ExperimentError> {
        let at = self.table(v, "plot.energy_at")?;
        let mut out = Vec::new();
        for (k, val) in at {
            let key = join("plot.energy_at", k);
            match sweep.iter().find(|(s, _)| s == k) {
                None => return Err(self.bad(&key, "not a key of [sweep]")),
                Some((_, vals)) => {
                    if !vals.iter().any(|x| values_equal(x, val)) {
                        return Err(self.bad(&key, format!("{val} is not one of the swept values")));
                    }
                }
            }
            out.push((k.clone(), val.clone()));
        }
        Ok(out)
    }
}

/// `"a", "b", "c"`.
fn quoted<'a>(names: impl Iterator<Item = &'a str>) -> String {
    names.map(|n| format!("\"{n}\"")).collect::<Vec<_>>().join(", ")
}

impl Spec {
    /// Reads and checks the experiment file at `path`.
    pub fn load(path: &Path) -> Result<Spec, ExperimentError> {
        let label = path.display().to_string();
        let text = crate::limits::read_input(path)
            .map_err(|e| ExperimentError::Input(format!("{label}: cannot read the experiment file: {e}")))?;
        Spec::parse(&text, path)
    }

    /// Parses the text of the experiment file `path` (used for messages, the default name and
    /// resolving the scene path).
    pub fn parse(text: &str, path: &Path) -> Result<Spec, ExperimentError> {
        let label = path.display().to_string();
        let cx = Ctx { label: &label };
        let doc = parse_toml(text, &label)?;
        cx.keys(&doc, "", &TOP_KEYS)?;
        let name = cx.name(&doc, path)?;
        let question = doc
            .get("question")
            .map(|v| cx.string(v, "question"))
            .transpose()?;
        let (scene_label, scene) = cx.scene(&doc, path)?;
        let has_stability = doc.contains_key("stability");
        let integrators = match doc.get("integrators") {
            Some(v) => cx.integrators(v, "integrators")?,
            None => return Err(cx.bad("integrators", "missing (required): a list of integrator names")),
        };
        let dt = cx.steps(&doc, has_stability)?;
        let t_end = cx.opt_pos(&doc, "", "t_end")?;
        let every = match doc.get("every") {
            Some(Value::Integer(k)) if *k >= 1 => Some(*k as usize),
            Some(v) => return Err(cx.bad("every", format!("expected an integer >= 1, found {v}"))),
            None => None,
        };
        let (rtol, rtols) = cx.tolerances(&doc, "rtol")?;
        let (atol, atols) = cx.tolerances(&doc, "atol")?;
        if !atols.is_empty() && atols.len() != rtols.len() {
            return Err(cx.bad(
                "atol",
                format!(
                    "a list of absolute tolerances needs one for each rtol: {} for {} rtol",
                    atols.len(),
                    rtols.len()
                ),
            ));
        }
        let repeats = match doc.get("repeats") {
            Some(Value::Integer(k)) if (1..=1000).contains(k) => Some(*k as usize),
            Some(v) => {
                return Err(cx.bad(
                    "repeats",
                    format!("expected an integer from 1 to 1000, found {v}"),
                ))
            }
            None => None,
        };
        let sweep = match doc.get("sweep") {
            Some(v) => cx.sweep(v)?,
            None => Vec::new(),
        };
        let reference = match doc.get("reference") {
            None => Reference::None,
            Some(v) => cx.reference(v, path.parent().unwrap_or(Path::new("")))?,
        };
        let error_norm = cx.error_norm(&doc, &reference)?;
        let stability = match doc.get("stability") {
            None => None,
            Some(v) => Some(cx.stability(v, &sweep, &integrators)?),
        };
        let plot = match doc.get("plot") {
            None => PlotSpec::default(),
            Some(v) => cx.plot(v, &dt, &integrators, &sweep)?,
        };
        let constraint_metrics = super::constraint_metrics::parse(&doc, &label)?;
        Ok(Spec {
            file: path.to_path_buf(),
            label,
            name,
            question,
            scene_label,
            scene,
            integrators,
            dt,
            t_end,
            every,
            rtol,
            atol,
            rtols,
            atols,
            repeats,
            sweep,
            reference,
            error_norm,
            stability,
            plot,
            constraint_metrics,
        })
    }

    /// Every combination of the swept values (the last key varies fastest); one empty
    /// combination without a sweep.
    pub fn combinations(&self) -> Vec<Vec<Value>> {
        let mut out: Vec<Vec<Value>> = vec![Vec::new()];
        for (_, vals) in &self.sweep {
            let mut next = Vec::with_capacity(out.len() * vals.len());
            for c in &out {
                for v in vals {
                    let mut c2 = c.clone();
                    c2.push(v.clone());
                    next.push(c2);
                }
            }
            out = next;
        }
        out
    }

    /// The `KEY=VALUE` overrides of one combination.
    pub fn overrides(&self, combo: &[Value]) -> Vec<String> {
        self.sweep
            .iter()
            .zip(combo)
            .map(|((k, _), v)| format!("{k}={}", override_value(v)))
            .collect()
    }

    /// Whether integrator `ii` runs once per tolerance of the sweep (adaptive, with `rtol = [...]`).
    pub fn sweeps_tolerance(&self, ii: usize) -> bool {
        !self.rtols.is_empty() && lookup::integrator_info(&self.integrators[ii]).is_some_and(|i| i.adaptive)
    }

    /// The runs of integrator `ii` in each combination: one per dt, or one per swept tolerance
    /// (see [`Level`]).
    pub fn levels(&self, ii: usize) -> Vec<Level> {
        if self.sweeps_tolerance(ii) {
            let dt = self.dt.iter().copied().fold(0.0, f64::max);
            self.rtols
                .iter()
                .enumerate()
                .map(|(k, &r)| Level {
                    dt,
                    tol: Some((r, self.atols.get(k).copied())),
                })
                .collect()
        } else {
            self.dt.iter().map(|&dt| Level { dt, tol: None }).collect()
        }
    }

    /// Runs in each combination: the sum over the integrators of their [`Spec::levels`].
    pub fn per_combo(&self) -> usize {
        (0..self.integrators.len()).map(|ii| self.levels(ii).len()).sum()
    }

    /// Number of runs: combinations x the runs of each combination.
    pub fn n_runs(&self) -> usize {
        self.combinations().len() * self.per_combo()
    }

    /// The (integrator, level) of the `k`-th run of a combination.
    pub fn in_combo(&self, k: usize) -> (usize, usize) {
        let mut k = k;
        for ii in 0..self.integrators.len() {
            let n = self.levels(ii).len();
            if k < n {
                return (ii, k);
            }
            k -= n;
        }
        (self.integrators.len().saturating_sub(1), 0)
    }

    /// The (combination, integrator, level) of run `index` (the level indexes [`Spec::levels`]).
    pub fn run_at(&self, index: usize) -> (usize, usize, usize) {
        let per = self.per_combo().max(1);
        let (ii, d) = self.in_combo(index % per);
        (index / per, ii, d)
    }

    /// The step and tolerances of run `index`.
    pub fn level_of(&self, index: usize) -> Level {
        let (_, ii, d) = self.run_at(index);
        self.levels(ii)[d]
    }

    /// Number of reference solutions: one per combination, or with `[reference] scene` one per
    /// run of a combination with `integrator = "same"` and a single one otherwise.
    pub fn n_references(&self) -> usize {
        match &self.reference {
            Reference::Scene(r) if r.integrator.is_none() => self.per_combo(),
            Reference::Scene(_) => 1,
            _ => self.combinations().len(),
        }
    }

    /// The reference solution run `index` is measured against (see [`Spec::n_references`]).
    pub fn reference_of(&self, index: usize) -> usize {
        let (c, _, _) = self.run_at(index);
        match &self.reference {
            Reference::Scene(r) if r.integrator.is_none() => index % self.per_combo().max(1),
            Reference::Scene(_) => 0,
            _ => c,
        }
    }

    /// Number of stability tasks: combinations x stability integrators.
    pub fn n_stability(&self) -> usize {
        self.stability
            .as_ref()
            .map(|s| self.combinations().len() * s.integrators.len())
            .unwrap_or(0)
    }

    /// Index of the stiffness key among the swept keys.
    pub fn stiffness_index(&self) -> Option<usize> {
        let s = self.stability.as_ref()?;
        self.sweep.iter().position(|(k, _)| *k == s.stiffness_key)
    }

    /// The combination whose energy is plotted.
    pub fn energy_combination(&self) -> usize {
        let combos = self.combinations();
        combos
            .iter()
            .position(|c| {
                self.plot.energy_at.iter().all(|(k, v)| {
                    let i = self.sweep.iter().position(|(s, _)| s == k).expect("checked");
                    values_equal(&c[i], v)
                })
            })
            .unwrap_or(0)
    }

    /// The step of the runs whose energy is plotted.
    pub fn energy_dt(&self) -> Option<f64> {
        self.plot.energy_dt.or_else(|| {
            self.dt
                .iter()
                .copied()
                .fold(None, |m: Option<f64>, h| Some(m.map_or(h, |m| m.max(h))))
        })
    }

    /// Whether run `index` records its energy for the energy plot.
    pub fn records_energy(&self, index: usize) -> bool {
        let (c, i, d) = self.run_at(index);
        let names_ok = self
            .plot
            .energy_integrators
            .as_ref()
            .is_none_or(|l| l.contains(&self.integrators[i]));
        let all = super::constraint_metrics::keeps_all_energy(&self.constraint_metrics);
        let dt = self.levels(i)[d].dt;
        let first_level = d == 0 || !self.sweeps_tolerance(i);
        (all || (c == self.energy_combination() && Some(dt) == self.energy_dt() && first_level)) && names_ok
    }
}

/// Numeric values compare as numbers (1 == 1.0); others structurally.
pub fn values_equal(a: &Value, b: &Value) -> bool {
    let num = |v: &Value| match v {
        Value::Float(f) => Some(*f),
        Value::Integer(i) => Some(*i as f64),
        _ => None,
    };
    match (num(a), num(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_of_norms_and_closed_forms_round_trip() {
        for n in ErrorNorm::ALL {
            assert_eq!(ErrorNorm::from_name(n.name()), Some(n));
        }
        for c in ClosedForm::ALL {
            assert_eq!(ClosedForm::from_name(c.name()), Some(c));
        }
        assert_eq!(ErrorNorm::from_name("l2"), None);
        assert_eq!(ClosedForm::from_name("Free-fall"), None);
        let oscillating: Vec<&str> = ClosedForm::ALL
            .iter()
            .filter(|c| c.oscillates())
            .map(|c| c.name())
            .collect();
        assert_eq!(
            oscillating,
            ["harmonic-oscillator", "damped-oscillator", "small-angle-pendulum"]
        );
    }

    fn parse_err(text: &str) -> String {
        Spec::parse(text, Path::new("x.toml")).unwrap_err().to_string()
    }

    #[test]
    fn unknown_names_list_every_choice() {
        let base = "scene = \"s.toml\"\nintegrators = [\"rk4\"]\ndt = [0.1]\n";
        assert_eq!(
            parse_err(&format!("{base}error_norm = \"l2\"\n")),
            "x.toml: error_norm: unknown norm \"l2\" (expected one of \"final-rms\", \"max-sampled\", \"energy\", \"phase\", \"final-pose\", \"max-sampled-pose\", \"final-rotation\")"
        );
        assert_eq!(
            parse_err(&format!("{base}[reference]\nclosed_form = \"nope\"\n")),
            "x.toml: reference.closed_form: unknown closed form \"nope\" (expected one of \"harmonic-oscillator\", \"damped-oscillator\", \"free-fall\", \"small-angle-pendulum\")"
        );
        let e = parse_err("scene = \"s.toml\"\nintegrators = [\"rk5\"]\ndt = [0.1]\n");
        assert!(
            e.starts_with("x.toml: integrators[0]: unknown integrator \"rk5\" (expected one of "),
            "{e}"
        );
        for i in crate::integrate::INTEGRATORS {
            assert!(e.contains(i.name), "{e} lacks {}", i.name);
        }
        assert_eq!(
            parse_err(&format!("{base}error_norm = \"phase\"\n[reference]\nclosed_form = \"free-fall\"\n")),
            "x.toml: error_norm: the phase norm needs an oscillating closed-form reference: closed_form = \"harmonic-oscillator\", \"damped-oscillator\" or \"small-angle-pendulum\""
        );
    }

    #[test]
    fn adaptive_reference_takes_tolerances_fixed_one_a_step() {
        let base = "scene = \"s.toml\"\nintegrators = [\"rk4\"]\ndt = [0.1]\n";
        let s = Spec::parse(
            &format!("{base}[reference]\nintegrator = \"rk45\"\nrtol = 1e-9\n"),
            Path::new("x.toml"),
        )
        .unwrap();
        assert!(matches!(s.reference, Reference::Run { rtol: Some(r), dt: None, .. } if r == 1e-9));
        assert_eq!(
            parse_err(&format!("{base}[reference]\nintegrator = \"rk4\"\n")),
            "x.toml: reference.dt: missing (required): the fixed step of the rk4 reference"
        );
        assert_eq!(
            parse_err(&format!(
                "{base}[reference]\nintegrator = \"rk4\"\ndt = 0.01\natol = 1e-3\n"
            )),
            "x.toml: reference.atol: rk4 is not adaptive"
        );
    }
}
