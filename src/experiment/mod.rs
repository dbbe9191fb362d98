//! Experiments: one scene under many integrators, steps and swept parameters, compared.
//!
//! ```text
//! experiment.toml --Spec::parse--> Spec --prepare: load the scene of every swept combination-->
//!   runs (combination x integrator x dt, by index) --rayon, one run a task--> rows
//!   [stability] --geometric bisection per (combination, integrator)--> frontier
//!   --> results.csv, stability.csv, energy/run_N.csv, meta.json --> plots (SVG) + report.md
//! ```
//! All bad input (the experiment file, the scene, every swept override, the closed form's
//! requirements) is found before anything runs, and nothing is written then. Outputs are written
//! into a temporary folder beside the destination and moved into place at the end; the folder
//! rules of [`crate::output::folder`] apply: an `--out` that holds files stiffbench did not write is
//! refused unless `--force`, and even then those files are kept; `--out` never holds the inputs.
//!
//! Sharding: `--shard I/N` runs the runs (and stability tasks) whose index `i` has `i % N == I`,
//! and writes the same files without the report; [`merge`] joins the shards' rows sorted by index
//! and writes exactly what an unsharded run writes (apart from the measured wall times).
//! Results never depend on the number of threads: each run is deterministic and rows are kept in
//! index order.
//!
//! The file format and the outputs are documented in `docs/experiments.md`.
//!
//! Files:
//! - `mod.rs`: [`run_file`] / [`run_text`] (parse, prepare, execute, write into a staged folder),
//!   [`merge`] of shard folders, [`Meta`] (meta.json), [`ExperimentError`], `--jobs` checks;
//! - `spec.rs`: the experiment file, parsed and checked part by part into [`Spec`] (top-level keys,
//!   `[sweep]`, `[reference]`, `error_norm`, `[stability]`, `[plot]`);
//! - `lookup.rs`: the one place experiment code reads integrator names (and their declared
//!   properties: order, adaptive, ...) and a run's status;
//! - `exec/`: running it (see [`exec`]): `prepare.rs` (scenes of every combination, budgets),
//!   `closed.rs` (closed-form solutions), `reference.rs` (reference runs and closed forms, the
//!   error norms), `runner.rs` (the runs of a shard), `stability.rs` (the stability search),
//!   `config.rs` (settings the runs share), `progress.rs` (progress on stderr);
//! - `data.rs`: the tables written and read back by `merge` ([`ResultRow`] of results.csv,
//!   [`StabRow`] of stability.csv, [`EnergySeries`] of energy/run_N.csv);
//! - `report.rs`: report.md, one function a section, computed from the rows alone;
//!   `report_stability.rs`: its linear-frontier part (both frontiers side by side, the map's
//!   markers); `report_ladder.rs`: the stiffness ladder's section (`[plot] ladder`): iterations
//!   and error against the swept stiffness;
//! - `linear.rs`: the linearization, the integrators' amplification matrices and the linear
//!   stability frontier; `bisect.rs`: the bracketing and bisection both frontiers share;
//! - `constraint_metrics.rs`: `[constraint_metrics]` and its report section;
//! - `frames.rs`: `[output]`: final-frame pictures and the triangles' shape error;
//! - `plot.rs`: the SVG (and PNG) plots.

pub mod bisect;
pub mod constraint_metrics;
pub mod data;
pub mod exec;
pub mod frames;
pub mod linear;
pub mod lookup;
pub mod plot;
pub mod report;
pub mod report_ladder;
pub mod report_stability;
pub mod spec;

pub use data::{EnergySeries, ResultRow, StabRow};
pub use spec::{ErrorNorm, Reference, Spec};

use crate::output::folder::{self, FolderError};
use crate::provenance::{sha256_hex, Provenance};
use serde::{Deserialize, Serialize};
use std::fs;
use std::path::{Path, PathBuf};

/// Why an experiment failed.
#[derive(Debug, Clone, PartialEq)]
pub enum ExperimentError {
    /// bad input: the message names the file and the key; exit status 2, nothing written
    Input(String),
    /// an internal failure (writing files, ...): exit status 1
    Internal(String),
}

impl std::fmt::Display for ExperimentError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExperimentError::Input(m) | ExperimentError::Internal(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for ExperimentError {}

impl ExperimentError {
    /// The process exit status of this error: 2 for bad input, 1 otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            ExperimentError::Input(_) => 2,
            ExperimentError::Internal(_) => 1,
        }
    }
}

fn internal(e: impl std::fmt::Display) -> ExperimentError {
    ExperimentError::Internal(e.to_string())
}

/// meta.json: what a result folder holds, so that `merge` can join shards and rebuild the report.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Meta {
    /// format version
    pub version: u32,
    /// the experiment file as named on the command line
    pub experiment_file: String,
    /// its text
    pub experiment_text: String,
    /// `[I, N]` for a shard, null for a whole run
    pub shard: Option<(usize, usize)>,
    /// runs in the whole experiment
    pub n_runs: usize,
    /// stability tasks in the whole experiment
    pub n_stability: usize,
    /// end time of the runs (s)
    pub t_end: f64,
    /// why references are missing
    pub reference_notes: Vec<String>,
    /// run indices whose energy series are stored in energy/
    pub energy_runs: Vec<usize>,
    /// how the results were made (scene and experiment sha256, machine, version); `merge`
    /// refuses shards whose scene or experiment differ
    #[serde(default)]
    pub provenance: Option<Provenance>,
}

/// The largest `--jobs`: 256, or four threads a core on larger machines.
pub fn max_jobs() -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    256.max(4 * cores)
}

/// Checks `--jobs` against `1..=max_jobs()`.
pub fn check_jobs(jobs: Option<usize>) -> Result<(), ExperimentError> {
    match jobs {
        Some(j) if j == 0 || j > max_jobs() => Err(ExperimentError::Input(format!(
            "--jobs: expected a number of threads from 1 to {}, found {j}",
            max_jobs()
        ))),
        _ => Ok(()),
    }
}

impl From<FolderError> for ExperimentError {
    fn from(e: FolderError) -> Self {
        match e {
            FolderError::Input(m) => ExperimentError::Input(m),
            FolderError::Io(m) => ExperimentError::Internal(m),
        }
    }
}

/// Options of [`run_spec`] beyond the file.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// output folder (default `results/<name>`, or `results/<name>-shard-I-of-N`)
    pub out: Option<PathBuf>,
    /// threads (default: rayon's, the number of cores)
    pub jobs: Option<usize>,
    /// `(I, N)`
    pub shard: Option<(usize, usize)>,
    /// no progress output
    pub quiet: bool,
}

/// Runs the experiment file at `path`: `stiffbench experiment FILE [--out DIR] [--jobs N]
/// [--shard I/N] [--force]`. Returns the output folder.
pub fn run_file(
    path: &Path,
    out: Option<&Path>,
    jobs: Option<usize>,
    shard: Option<(usize, usize)>,
    force: bool,
) -> Result<PathBuf, ExperimentError> {
    run_file_cost(path, out, jobs, shard, force, None)
}

/// [`run_file`] with `--cost nfe|wall` (`cost`), which replaces the file's `[plot] cost`.
pub fn run_file_cost(
    path: &Path,
    out: Option<&Path>,
    jobs: Option<usize>,
    shard: Option<(usize, usize)>,
    force: bool,
    cost: Option<spec::Cost>,
) -> Result<PathBuf, ExperimentError> {
    let text = crate::limits::read_input(path).map_err(|e| {
        ExperimentError::Input(format!(
            "{}: cannot read the experiment file: {e}",
            path.display()
        ))
    })?;
    let opts = RunOptions {
        out: out.map(Path::to_path_buf),
        jobs,
        shard,
        quiet: false,
    };
    run_text_cost(&text, path, &opts, force, cost)
}

/// Like [`run_file`], from the text of an experiment file named `path` (its folder resolves the
/// scene path), without `--force`.
pub fn run_text(text: &str, path: &Path, opts: &RunOptions) -> Result<PathBuf, ExperimentError> {
    run_text_with(text, path, opts, false)
}

/// [`run_text`] with `--force` (`force`): write beside files in `--out` that stiffbench did not
/// write (they are kept).
pub fn run_text_with(
    text: &str,
    path: &Path,
    opts: &RunOptions,
    force: bool,
) -> Result<PathBuf, ExperimentError> {
    run_text_cost(text, path, opts, force, None)
}

/// [`run_text_with`] with the cost measure `cost` replacing the file's `[plot] cost` (`--cost`).
pub fn run_text_cost(
    text: &str,
    path: &Path,
    opts: &RunOptions,
    force: bool,
    cost: Option<spec::Cost>,
) -> Result<PathBuf, ExperimentError> {
    let mut spec = Spec::parse(text, path)?;
    if let Some(c) = cost {
        spec.plot.cost = c;
    }
    if let Some((i, n)) = opts.shard {
        if n == 0 || i >= n {
            return Err(ExperimentError::Input(format!(
                "--shard: expected I/N with 0 <= I < N, found {i}/{n}"
            )));
        }
    }
    check_jobs(opts.jobs)?;
    let prep = exec::prepare(&spec)?;
    // [output]: final-frame pictures and shape errors (frames.rs), checked before any run; not in shards
    let frames_out = frames::parse(text, &spec)?.filter(|_| opts.shard.is_none());
    let out = opts.out.clone().unwrap_or_else(|| default_out(&spec, opts.shard));
    let mut inputs = vec![path, spec.scene.as_path()];
    if let Reference::Scene(r) = &spec.reference {
        inputs.push(r.path.as_path());
    }
    if let Reference::File { path, .. } = &spec.reference {
        inputs.push(path.as_path());
    }
    let staged = folder::stage(&out, "experiment", &inputs, &["results.csv", "meta.json"], force).map_err(
        |e| match e {
            FolderError::Input(m) => ExperimentError::Input(format!("{}: {m}", path.display())),
            other => other.into(),
        },
    )?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.unwrap_or(0))
        .build()
        .map_err(internal)?;
    let produced = pool.install(|| exec::execute(&spec, &prep, opts.shard, opts.quiet));
    let frames_made = frames_out
        .as_ref()
        .map(|f| pool.install(|| frames::produce(f, &spec, &prep, &produced.rows)));
    let meta = Meta {
        version: 1,
        experiment_file: path.display().to_string(),
        experiment_text: text.to_string(),
        shard: opts.shard,
        n_runs: spec.n_runs(),
        n_stability: spec.n_stability(),
        t_end: prep.t_end,
        reference_notes: produced.reference_notes.clone(),
        energy_runs: produced.energy.iter().map(|s| s.run_index).collect(),
        provenance: Some(experiment_provenance(&spec, path, text, opts)),
    };
    let input = report::Input {
        spec: &spec,
        meta: &meta,
        rows: &produced.rows,
        stability: &produced.stability,
        energy: &produced.energy,
    };
    let dir = staged.dir();
    write_folder(dir, &input, opts.shard.is_none())?;
    if let Some(m) = frames_made.as_ref() {
        frames::write(dir, &spec, &produced.rows, m).map_err(internal)?;
    }
    staged.commit()?;
    if !opts.quiet {
        match opts.shard {
            None => eprintln!("wrote {}", out.join("report.md").display()),
            Some((i, n)) => eprintln!(
                "wrote shard {i}/{n} into {} (join the shards with `stiffbench merge DIR... --out DIR`)",
                out.display()
            ),
        }
    }
    Ok(out)
}

/// The default output folder: `results/<name>`, or `results/<name>-shard-I-of-N`.
fn default_out(spec: &Spec, shard: Option<(usize, usize)>) -> PathBuf {
    match shard {
        None => PathBuf::from("results").join(&spec.name),
        Some((i, n)) => PathBuf::from("results").join(format!("{}-shard-{i}-of-{n}", spec.name)),
    }
}

/// Writes results.csv, stability.csv, the energy series, meta.json and (`with_report`) the report
/// and its plots into `dir`.
fn write_folder(dir: &Path, input: &report::Input, with_report: bool) -> Result<(), ExperimentError> {
    let spec = input.spec;
    let keys: Vec<String> = spec.sweep.iter().map(|(k, _)| k.clone()).collect();
    data::write_results(&dir.join("results.csv"), &keys, input.rows).map_err(internal)?;
    if spec.stability.is_some() {
        data::write_stability(&dir.join("stability.csv"), &keys, input.stability).map_err(internal)?;
    }
    if !input.energy.is_empty() {
        let edir = dir.join("energy");
        fs::create_dir_all(&edir).map_err(internal)?;
        for s in input.energy {
            s.write(&edir).map_err(internal)?;
        }
    }
    let meta = serde_json::to_string_pretty(input.meta).map_err(internal)?;
    fs::write(dir.join("meta.json"), meta + "\n").map_err(internal)?;
    if with_report {
        // written after the results: a failed plot or report is a warning, not a lost experiment
        plot::finish_report(dir, report::write(dir, input));
    }
    Ok(())
}

/// The provenance of an experiment: its scene and experiment file with their sha256, the
/// threads and shard, the machine and the binary.
fn experiment_provenance(spec: &Spec, path: &Path, text: &str, opts: &RunOptions) -> Provenance {
    let mut options = std::collections::BTreeMap::new();
    options.insert("jobs".to_string(), serde_json::json!(opts.jobs));
    options.insert("shard".to_string(), serde_json::json!(opts.shard));
    options.insert("cost".to_string(), serde_json::json!(spec.plot.cost.name()));
    options.insert("repeats".to_string(), serde_json::json!(spec.repeats));
    let mut p = Provenance::new(&spec.scene, &[], options);
    p.experiment = Some(path.display().to_string());
    p.experiment_sha256 = Some(sha256_hex(text.as_bytes()));
    p
}

/// Refuses shards made from different scene or experiment files (their sha256 in meta.json).
fn check_same_inputs(dirs: &[PathBuf], metas: &[Meta]) -> Result<(), ExperimentError> {
    let hashes = |m: &Meta| {
        m.provenance
            .as_ref()
            .map(|p| (p.scene_sha256.clone(), p.experiment_sha256.clone()))
    };
    let first = hashes(&metas[0]);
    for (d, m) in dirs.iter().zip(metas) {
        let bad = |m: String| ExperimentError::Input(format!("{}: meta.json: {m}", d.display()));
        let Some((scene, exp)) = hashes(m) else {
            return Err(bad(
                "provenance: missing (written by an older stiffbench, without the scene's \
                 sha256); run this shard again"
                    .into(),
            ));
        };
        let (scene0, exp0) = first.clone().unwrap_or_default();
        if scene != scene0 {
            return Err(bad(format!(
                "provenance.scene_sha256: computed from a different scene file than {} \
                 ({} against {}); refusing to mix the shards",
                dirs[0].display(),
                scene.as_deref().unwrap_or("null"),
                scene0.as_deref().unwrap_or("null")
            )));
        }
        if exp != exp0 {
            return Err(bad(format!(
                "provenance.experiment_sha256: computed from a different experiment file than {}",
                dirs[0].display()
            )));
        }
    }
    Ok(())
}

/// The meta.json of every shard folder, checked to be of one experiment (the same text, counts and
/// input hashes).
fn read_metas(dirs: &[PathBuf]) -> Result<Vec<Meta>, ExperimentError> {
    let bad = |d: &Path, m: String| ExperimentError::Input(format!("{}: {m}", d.display()));
    let mut metas = Vec::new();
    for d in dirs {
        let p = d.join("meta.json");
        let text = fs::read_to_string(&p).map_err(|e| {
            bad(
                d,
                format!("meta.json: cannot read it ({e}); is this a result folder?"),
            )
        })?;
        let m: Meta = serde_json::from_str(&text).map_err(|e| bad(d, format!("meta.json: {e}")))?;
        metas.push(m);
    }
    let first = &metas[0];
    for (d, m) in dirs.iter().zip(&metas) {
        if m.experiment_text != first.experiment_text {
            return Err(bad(
                d,
                format!(
                    "meta.json: experiment_text: not the experiment of {}",
                    dirs[0].display()
                ),
            ));
        }
        if m.n_runs != first.n_runs || m.n_stability != first.n_stability {
            return Err(bad(d, "meta.json: n_runs: shards of different expansions".into()));
        }
    }
    check_same_inputs(dirs, &metas)?;
    Ok(metas)
}

/// Joins the result folders of shards (`stiffbench merge DIR... --out DIR`): rows sorted by
/// run index, checked to come from the same experiment and to cover every run exactly once; then
/// writes results.csv, stability.csv, the energy series and the report, as an unsharded run would.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<(), ExperimentError> {
    merge_with(dirs, out, false)
}

/// [`merge`] with `--force` (`force`): write beside files in `--out` that stiffbench did not write.
pub fn merge_with(dirs: &[PathBuf], out: &Path, force: bool) -> Result<(), ExperimentError> {
    if dirs.is_empty() {
        return Err(ExperimentError::Input("merge: no folders given".into()));
    }
    let inputs: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
    let staged = folder::stage(out, "merge", &inputs, &["results.csv", "meta.json"], force)?;
    let metas = read_metas(dirs)?;
    let first = metas[0].clone();
    let mut spec = Spec::parse(&first.experiment_text, Path::new(&first.experiment_file))?;
    // `--cost` of the shards' runs
    let cost = first
        .provenance
        .as_ref()
        .and_then(|p| p.options.get("cost")?.as_str().and_then(spec::Cost::from_name));
    if let Some(c) = cost {
        spec.plot.cost = c;
    }
    let mut shards = read_shards(dirs, &metas, &spec)?;
    shards.rows.sort_by_key(|r| r.run_index);
    shards.stability.sort_by_key(|r| r.task_index);
    shards.energy.sort_by_key(|s| s.run_index);
    check_indices(
        shards.rows.iter().map(|r| r.run_index).collect(),
        first.n_runs,
        "run",
    )?;
    check_indices(
        shards.stability.iter().map(|r| r.task_index).collect(),
        first.n_stability,
        "stability task",
    )?;
    sort_notes(&spec, &mut shards.reference_notes);
    let meta = merged_meta(&first, dirs, &shards);
    let input = report::Input {
        spec: &spec,
        meta: &meta,
        rows: &shards.rows,
        stability: &shards.stability,
        energy: &shards.energy,
    };
    write_folder(staged.dir(), &input, true)?;
    staged.commit()?;
    eprintln!("wrote {}", out.join("report.md").display());
    Ok(())
}

/// The rows, stability rows, energy series and reference notes (each once) of every shard folder,
/// in folder order.
fn read_shards(dirs: &[PathBuf], metas: &[Meta], spec: &Spec) -> Result<exec::Executed, ExperimentError> {
    let keys: Vec<String> = spec.sweep.iter().map(|(k, _)| k.clone()).collect();
    let mut rows = Vec::new();
    let mut stab = Vec::new();
    let mut energy = Vec::new();
    let mut notes: Vec<String> = Vec::new();
    for (d, m) in dirs.iter().zip(metas) {
        rows.extend(data::read_results(&d.join("results.csv"), &keys).map_err(ExperimentError::Input)?);
        if spec.stability.is_some() {
            stab.extend(
                data::read_stability(&d.join("stability.csv"), &keys).map_err(ExperimentError::Input)?,
            );
        }
        for &i in &m.energy_runs {
            energy.push(EnergySeries::read(&d.join("energy"), i).map_err(ExperimentError::Input)?);
        }
        for n in &m.reference_notes {
            if !notes.contains(n) {
                notes.push(n.clone());
            }
        }
    }
    Ok(exec::Executed {
        rows,
        stability: stab,
        energy,
        reference_notes: notes,
    })
}

/// Checks that the sorted indices `idx` are exactly `0..n` (every `what` once).
fn check_indices(idx: Vec<usize>, n: usize, what: &str) -> Result<(), ExperimentError> {
    for (k, i) in idx.iter().enumerate() {
        if *i != k {
            let msg = if *i < k {
                format!("merge: {what} {i} appears in more than one folder")
            } else {
                format!("merge: {what} {k} is missing (not all shards given?)")
            };
            return Err(ExperimentError::Input(msg));
        }
    }
    if idx.len() != n {
        return Err(ExperimentError::Input(format!(
            "merge: {} of {n} {what}s present (not all shards given?)",
            idx.len()
        )));
    }
    Ok(())
}

/// Orders the reference notes by their combination, then by their text (the notes of a reference
/// scene, which name no combination), as an unsharded run does.
pub(crate) fn sort_notes(spec: &Spec, notes: &mut [String]) {
    let combos: Vec<String> = spec
        .combinations()
        .iter()
        .map(|c| c.iter().map(spec::render_value).collect::<Vec<_>>().join(", "))
        .collect();
    notes.sort_by_cached_key(|n| {
        let at = combos
            .iter()
            .position(|c| !c.is_empty() && n.starts_with(&format!("({c})")))
            .unwrap_or(0);
        (at, n.clone())
    });
}

/// The meta.json of the merged folder: the first shard's, as a whole run, with the provenance
/// naming the folders merged.
fn merged_meta(first: &Meta, dirs: &[PathBuf], shards: &exec::Executed) -> Meta {
    Meta {
        version: first.version,
        experiment_file: first.experiment_file.clone(),
        experiment_text: first.experiment_text.clone(),
        shard: None,
        n_runs: first.n_runs,
        n_stability: first.n_stability,
        t_end: first.t_end,
        reference_notes: shards.reference_notes.clone(),
        energy_runs: shards.energy.iter().map(|s| s.run_index).collect(),
        provenance: first.provenance.clone().map(|mut p| {
            p.options.insert("shard".into(), serde_json::Value::Null);
            p.options.insert(
                "merged_from".into(),
                serde_json::json!(dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>()),
            );
            p
        }),
    }
}
