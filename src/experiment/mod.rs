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
//! into a temporary folder beside the destination and renamed into place at the end.
//!
//! Sharding: `--shard I/N` runs the runs (and stability tasks) whose index `i` has `i % N == I`,
//! and writes the same files without the report; [`merge`] joins the shards' rows sorted by index
//! and writes exactly what an unsharded run writes (apart from the measured wall times).
//! Results never depend on the number of threads: each run is deterministic and rows are kept in
//! index order.
//!
//! The file format and the outputs are documented in `docs/experiments.md`.

pub mod constraint_metrics;
pub mod data;
pub mod exec;
pub mod frames;
pub mod plot;
pub mod report;
pub mod spec;

pub use data::{EnergySeries, Row, StabRow};
pub use spec::{ErrorNorm, Reference, Spec};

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
/// [--shard I/N]`. Returns the output folder.
pub fn run_file(
    path: &Path,
    out: Option<&Path>,
    jobs: Option<usize>,
    shard: Option<(usize, usize)>,
) -> Result<PathBuf, ExperimentError> {
    let text = fs::read_to_string(path).map_err(|e| {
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
    run_text(&text, path, &opts)
}

/// Like [`run_file`], from the text of an experiment file named `path` (its folder resolves the
/// scene path).
pub fn run_text(text: &str, path: &Path, opts: &RunOptions) -> Result<PathBuf, ExperimentError> {
    let spec = Spec::parse(text, path)?;
    if let Some((i, n)) = opts.shard {
        if n == 0 || i >= n {
            return Err(ExperimentError::Input(format!(
                "--shard: expected I/N with 0 <= I < N, found {i}/{n}"
            )));
        }
    }
    if opts.jobs == Some(0) {
        return Err(ExperimentError::Input(
            "--jobs: expected a number of threads >= 1, found 0".into(),
        ));
    }
    let prep = exec::prepare(&spec)?;
    // [output]: final-frame pictures and shape errors (frames.rs), checked before any run; not in shards
    let frames_out = frames::parse(text, &spec)?.filter(|_| opts.shard.is_none());
    let out = match &opts.out {
        Some(o) => o.clone(),
        None => match opts.shard {
            None => PathBuf::from("results").join(&spec.name),
            Some((i, n)) => PathBuf::from("results").join(format!("{}-shard-{i}-of-{n}", spec.name)),
        },
    };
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
    };
    let input = report::Input {
        spec: &spec,
        meta: &meta,
        rows: &produced.rows,
        stability: &produced.stability,
        energy: &produced.energy,
    };
    write_atomically(&out, |dir| {
        write_folder(dir, &input, opts.shard.is_none())?;
        frames_made.as_ref().map_or(Ok(()), |m| {
            frames::write(dir, &spec, &produced.rows, m).map_err(internal)
        })
    })?;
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

/// Writes into a fresh temporary folder beside `out`, then renames it to `out` (replacing an
/// older `out`).
fn write_atomically(
    out: &Path,
    fill: impl FnOnce(&Path) -> Result<(), ExperimentError>,
) -> Result<(), ExperimentError> {
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&parent).map_err(|e| internal(format!("{}: {e}", parent.display())))?;
    let tmp = tempfile::Builder::new()
        .prefix(".stiffbench-experiment-")
        .tempdir_in(&parent)
        .map_err(|e| internal(format!("{}: {e}", parent.display())))?;
    fill(tmp.path())?;
    if out.exists() {
        let old = tempfile::Builder::new()
            .prefix(".stiffbench-old-")
            .tempdir_in(&parent)
            .map_err(internal)?;
        let old_path = old.path().join("old");
        fs::rename(out, &old_path).map_err(|e| internal(format!("{}: {e}", out.display())))?;
        fs::rename(tmp.path(), out).map_err(|e| internal(format!("{}: {e}", out.display())))?;
        drop(old);
    } else {
        fs::rename(tmp.path(), out).map_err(|e| internal(format!("{}: {e}", out.display())))?;
    }
    Ok(())
}

/// Joins the result folders of shards (`stiffbench merge DIR... --out DIR`): rows sorted by
/// run index, checked to come from the same experiment and to cover every run exactly once; then
/// writes results.csv, stability.csv, the energy series and the report, as an unsharded run would.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<(), ExperimentError> {
    if dirs.is_empty() {
        return Err(ExperimentError::Input("merge: no folders given".into()));
    }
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
    let first = metas[0].clone();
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
    let spec = Spec::parse(&first.experiment_text, Path::new(&first.experiment_file))?;
    let keys: Vec<String> = spec.sweep.iter().map(|(k, _)| k.clone()).collect();
    let mut rows = Vec::new();
    let mut stab = Vec::new();
    let mut energy = Vec::new();
    let mut notes: Vec<String> = Vec::new();
    for (d, m) in dirs.iter().zip(&metas) {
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
    rows.sort_by_key(|r| r.run_index);
    stab.sort_by_key(|r| r.task_index);
    energy.sort_by_key(|s| s.run_index);
    let check = |idx: Vec<usize>, n: usize, what: &str| -> Result<(), ExperimentError> {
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
    };
    check(rows.iter().map(|r| r.run_index).collect(), first.n_runs, "run")?;
    check(
        stab.iter().map(|r| r.task_index).collect(),
        first.n_stability,
        "stability task",
    )?;
    // The order of the notes follows the combinations, like an unsharded run.
    let combos: Vec<String> = spec
        .combinations()
        .iter()
        .map(|c| c.iter().map(spec::render_value).collect::<Vec<_>>().join(", "))
        .collect();
    notes.sort_by_key(|n| {
        combos
            .iter()
            .position(|c| !c.is_empty() && n.starts_with(&format!("({c})")))
            .unwrap_or(0)
    });
    let meta = Meta {
        version: first.version,
        experiment_file: first.experiment_file.clone(),
        experiment_text: first.experiment_text.clone(),
        shard: None,
        n_runs: first.n_runs,
        n_stability: first.n_stability,
        t_end: first.t_end,
        reference_notes: notes,
        energy_runs: energy.iter().map(|s| s.run_index).collect(),
    };
    let input = report::Input {
        spec: &spec,
        meta: &meta,
        rows: &rows,
        stability: &stab,
        energy: &energy,
    };
    write_atomically(out, |dir| write_folder(dir, &input, true))?;
    eprintln!("wrote {}", out.join("report.md").display());
    Ok(())
}
