//! Scene files: parse, override, check, build.
//!
//! ```text
//! text --parse--> toml::Value --apply --set overrides--> toml::Value
//!      --read typed tables (deny_unknown_fields), check every value--> CheckedScene
//!      --build only the terms the scene names--> System + State
//! ```
//! Every problem with the input comes back as an [`InputError`] that names the file and the key at
//! fault (`spring[2].ks`, `particle[0].mass`, `gravity`), or the line of a TOML syntax error
//! (`line 7`). The tables and keys are documented in `docs/scene.md`.
//!
//! Files, in the order a scene passes through them:
//! - `mod.rs`: [`load`], [`load_with`], [`load_str`], [`parse`], [`from_value`]; [`InputError`],
//!   [`Scene`], [`SceneCounts`], [`IntegratorSection`];
//! - `overrides.rs`: `--set KEY=VALUE` on the parsed document;
//! - `deform.rs`: the generator and element tables (`[[chain]]`, `[[cloth]]`, `[[lattice]]`,
//!   `[[mesh]]`, `[[area]]`, `[[volume]]`), expanded into particles before the core checks and
//!   attached as force terms after the build;
//! - `pairs.rs`: the particle-system tables (`[[pair]]`, `[box]`, `[[crystal]]`), crystals
//!   expanded into particles first, pair forces attached after the build;
//! - `generators.rs`: each generator table read, checked and built into a
//!   [`crate::generate::Structure`] (one function per table);
//! - `raw.rs`: the core tables as typed structs (the `table!` macro), `typed` for the generator
//!   tables, and `Bad`, a key and a message before the file is attached;
//! - `check.rs`: the value checks every table uses (finite, ranges, vectors, unit vectors,
//!   indices), one set for `validate.rs`, `constraints.rs` and `generators.rs`;
//! - `validate.rs`: range checks and defaults of the core tables, one function per table, into a
//!   `CheckedScene`;
//! - `constraints.rs`: the `[[constraint]]` kinds and the `[constraints]` settings;
//! - `emitters.rs`: the `[[emitter]]` tables, their slots and the system's
//!   [`crate::particles::Population`];
//! - `build.rs`: the `CheckedScene` as a [`System`] and its initial [`State`];
//! - `builtin.rs`: the scenes shipped in the binary.

mod bodies;
mod body_contact;
mod build;
mod builtin;
mod check;
mod constraints;
pub mod deform;
mod emitters;
pub mod formulation;
mod generators;
mod joints;
mod overrides;
pub mod pairs;
mod raw;
mod validate;

pub use builtin::{builtin, builtin_names};
pub use overrides::{apply_override, parse_value, set_path};

use crate::state::State;
use crate::system::System;
use std::path::{Path, PathBuf};

/// Bad input: the file, the key (or `line N`) at fault, and what is wrong.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{file}: {key}: {message}")]
pub struct InputError {
    /// the scene file as the user named it (or the name given to [`load_str`])
    pub file: String,
    /// the key at fault as a path (`spring[2].ks`, `gravity`, `integrator.dt`), the `--set` key,
    /// or `line N` for a TOML syntax error
    pub key: String,
    /// what is wrong
    pub message: String,
}

impl InputError {
    fn new(file: &str, key: impl Into<String>, message: impl Into<String>) -> Self {
        InputError {
            file: file.to_string(),
            key: key.into(),
            message: message.into(),
        }
    }
}

/// The scene's `[integrator]` table; command-line flags override it. Every value is checked
/// (`dt`, `t_end`, `rtol`, `atol` > 0, `name` a known integrator).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IntegratorSection {
    /// integrator name
    pub name: Option<String>,
    /// time step (s)
    pub dt: Option<f64>,
    /// end time (s)
    pub t_end: Option<f64>,
    /// relative tolerance of adaptive integrators
    pub rtol: Option<f64>,
    /// absolute tolerance of adaptive integrators
    pub atol: Option<f64>,
    /// the soft terms' default formulation (`auto` when not given)
    pub formulation: Option<crate::model::Formulation>,
    /// the position-based integrators' settings (`iterations`, `substeps`, `variant`,
    /// `relaxation`, `chebyshev`; defaults where not given)
    pub pbd: crate::integrate::pbd::PbdSettings,
}

impl IntegratorSection {
    /// The scene's integrator settings that shape every run's [`crate::integrate::Options`]
    /// (the position-based ones; tolerances are read where flags can override them).
    pub fn apply(&self, opts: &mut crate::integrate::Options) {
        opts.pbd = self.pbd;
    }
}

/// What a scene contains, for `stiffbench check`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SceneCounts {
    /// number of particles
    pub particles: usize,
    /// how many of them are fixed
    pub fixed: usize,
    /// degrees of freedom that move: the velocity coordinates of the bodies that are not fixed
    /// (`dim (particles - fixed)`)
    pub dofs: usize,
    /// each force term built, in the order of `System::forces`: (name, number of elements; for
    /// gravity, drag and fields that is the number of moving particles they act on)
    pub terms: Vec<(String, usize)>,
}

/// A loaded scene: the system the integrators step and its initial state.
pub struct Scene {
    /// the file (or the name given to [`load_str`])
    pub path: PathBuf,
    /// spatial dimension, 2 or 3
    pub dim: usize,
    /// layout, mass and the force terms the scene names
    pub system: System,
    /// initial state at t = 0
    pub state: State,
    /// the scene's `[integrator]` table
    pub integrator: IntegratorSection,
    /// `[divergence] energy_factor`, when given (> 1)
    pub divergence_energy_factor: Option<f64>,
    /// what the scene contains
    pub counts: SceneCounts,
    /// the rigid bodies (`[[body]]`), after the particles in the layout
    pub bodies: Vec<crate::rigid::Body>,
}

impl std::fmt::Debug for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene")
            .field("path", &self.path)
            .field("dim", &self.dim)
            .field("state", &self.state)
            .field("integrator", &self.integrator)
            .field("divergence_energy_factor", &self.divergence_energy_factor)
            .field("counts", &self.counts)
            .finish_non_exhaustive()
    }
}

/// Reads, overrides (`KEY=VALUE` each), checks and builds the scene file at `path`.
pub fn load(path: &Path, overrides: &[String]) -> Result<Scene, InputError> {
    let file = path.display().to_string();
    let text = crate::limits::read_input(path)
        .map_err(|e| InputError::new(&file, "file", format!("cannot read the scene: {e}")))?;
    let mut scene = load_str(&text, &file, overrides)?;
    scene.path = path.to_path_buf();
    Ok(scene)
}

/// Like [`load`], after setting `table.key = value` for each of `settings` (the table created when
/// the scene has none) and before the overrides: the command line's `--constraints M` is
/// `("constraints", "method", "M")`, `--contact M` is `("contact", "method", "M")`.
pub fn load_with(
    path: &Path,
    overrides: &[String],
    settings: &[(&str, &str, &str)],
) -> Result<Scene, InputError> {
    let file = path.display().to_string();
    let text = crate::limits::read_input(path)
        .map_err(|e| InputError::new(&file, "file", format!("cannot read the scene: {e}")))?;
    let mut scene = load_str_with(&text, &file, overrides, settings)?;
    scene.path = path.to_path_buf();
    Ok(scene)
}

/// Like [`load_with`], from the text of a scene; `file` names it in errors.
pub fn load_str_with(
    text: &str,
    file: &str,
    overrides: &[String],
    settings: &[(&str, &str, &str)],
) -> Result<Scene, InputError> {
    let file = file.to_string();
    let mut doc = parse(text, &file)?;
    if let toml::Value::Table(t) = &mut doc {
        for (table, key, value) in settings {
            let entry = t
                .entry(table.to_string())
                .or_insert_with(|| toml::Value::Table(Default::default()));
            match entry {
                toml::Value::Table(tt) => {
                    tt.insert(key.to_string(), toml::Value::String(value.to_string()));
                }
                other => {
                    return Err(InputError::new(
                        &file,
                        *table,
                        format!("expected a table, found {}", raw::type_name(other)),
                    ))
                }
            }
        }
    }
    for assignment in overrides {
        overrides::apply(&mut doc, assignment)
            .map_err(|(key, message)| InputError::new(&file, key, format!("--set: {message}")))?;
    }
    from_value(&doc, &file)
}

/// Like [`load`], from the text of a scene; `file` names it in errors.
pub fn load_str(text: &str, file: &str, overrides: &[String]) -> Result<Scene, InputError> {
    let mut doc = parse(text, file)?;
    for assignment in overrides {
        overrides::apply(&mut doc, assignment)
            .map_err(|(key, message)| InputError::new(file, key, format!("--set: {message}")))?;
    }
    from_value(&doc, file)
}

/// Parses the text of a scene into a TOML document (no checks beyond the syntax); a syntax error
/// names its line.
pub fn parse(text: &str, file: &str) -> Result<toml::Value, InputError> {
    match toml::from_str::<toml::Table>(text) {
        Ok(t) => Ok(toml::Value::Table(t)),
        Err(e) => {
            let (key, message) = match e.span() {
                Some(span) => {
                    let start = span.start.min(text.len());
                    let before = &text[..start];
                    let line = before.matches('\n').count() + 1;
                    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
                    (
                        format!("line {line}"),
                        format!("{} (column {column})", one_line(e.message())),
                    )
                }
                None => ("syntax".to_string(), one_line(e.message())),
            };
            Err(InputError::new(
                file,
                key,
                format!("TOML syntax error: {message}"),
            ))
        }
    }
}

/// toml's multi-line messages on one line.
fn one_line(message: &str) -> String {
    message
        .trim()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(": ")
}

/// Checks and builds a parsed (and possibly overridden) scene document; `file` names it in errors.
pub fn from_value(doc: &toml::Value, file: &str) -> Result<Scene, InputError> {
    // generators and element energies (deform.rs) expand into particles before the core checks
    let mut doc = doc.clone();
    // emitters (emitters.rs) are read first; their slots follow every other particle, and the
    // rigid bodies (bodies.rs) come after all particles
    let emitters = emitters::take(&doc).map_err(|b| InputError::new(file, b.key, b.message))?;
    let rigid = bodies::extract(&mut doc, file).map_err(|b| InputError::new(file, b.key, b.message))?;
    let joint_tables = joints::extract(&mut doc).map_err(|b| InputError::new(file, b.key, b.message))?;
    let body_pairs = body_contact::take(&mut doc).map_err(|b| InputError::new(file, b.key, b.message))?;
    let pair_extras = pairs::expand(&mut doc, file)?;
    let extras = deform::expand(&mut doc, file)?;
    let mut spec = validate::validate_with(&doc, !rigid.is_empty())
        .map_err(|b| InputError::new(file, b.key, b.message))?;
    formulation::check_springs(&spec).map_err(|b| InputError::new(file, b.key, b.message))?;
    let base = spec.particles.len();
    emitters::append_slots(&mut spec, &emitters);
    let (mut system, mut state, mut counts) = build::build(&spec);
    let springs = system.forces.iter().position(|f| f.name() == "spring");
    let mut own = Vec::new();
    if !extras.is_empty() {
        let (terms, requests) = deform::attach(extras, &mut system, &state.x);
        counts.terms.extend(terms);
        own = requests;
    }
    if !pair_extras.is_empty() {
        counts
            .terms
            .extend(pairs::attach(pair_extras, &mut system, &state.x));
    }
    formulation::plan(&spec, &mut system, springs, &own, &state.x);
    emitters::attach(&mut system, spec.dim, base, emitters);
    let mut rigid_bodies = Vec::new();
    if !rigid.is_empty() {
        let (b, terms) = bodies::attach(rigid, &spec, &mut system, &mut state)
            .map_err(|b| InputError::new(file, b.key, b.message))?;
        counts.dofs = (0..system.layout.n_bodies())
            .filter(|&b| !system.layout.is_fixed(b))
            .map(|b| system.layout.dofs(b).len())
            .sum();
        counts.terms.extend(terms);
        body_contact::attach(&mut system, &b, body_pairs);
        rigid_bodies = b;
    }
    if !joint_tables.is_empty() {
        let terms = joints::attach(joint_tables, &spec, &rigid_bodies, &mut system, &state)
            .map_err(|b| InputError::new(file, b.key, b.message))?;
        counts.terms.extend(terms);
    }
    Ok(Scene {
        bodies: rigid_bodies,
        path: PathBuf::from(file),
        dim: spec.dim,
        system,
        state,
        integrator: spec.integrator,
        divergence_energy_factor: spec.divergence_energy_factor,
        counts,
    })
}
