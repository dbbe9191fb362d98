//! The particle-system tables of a scene: `[[pair]]` (pair potentials), `[box]` (periodic
//! boundaries) and `[[crystal]]` (a lattice generator).
//!
//! Like [`super::deform`], this layer works on the parsed document before the core checks:
//! [`expand`] removes its tables, appends each crystal's particles to `[[particle]]` (after the
//! scene's own particles, before other generators' ones, in table order) and keeps the pair and
//! box settings; [`attach`] adds one [`crate::pair::PairForce`] a `[[pair]]` table after the build,
//! on every particle of the scene. The tables are documented in docs/scene.md.
//!
//! `[box] size` may be left out when the scene has a crystal: the box is then the first crystal's
//! extent (`cells * a` on each axis). `periodic` defaults to every axis.

use super::check::{non_negative, positive};
use super::raw::{typed, Bad, R};
use super::InputError;
use crate::generate::crystal::{Crystal, CrystalKind};
use crate::pair::{LennardJones, NeighborList, PairForce, PeriodicBox, Repulsion, DEFAULT_SKIN};
use crate::system::System;
use serde::Deserialize;

/// The tables this layer owns.
pub const TABLES: [&str; 3] = ["pair", "box", "crystal"];

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct LjTable {
    #[allow(dead_code)]
    kind: String,
    epsilon: f64,
    sigma: f64,
    cutoff: f64,
    #[serde(default)]
    shift: bool,
    skin: Option<f64>,
    parallel: Option<bool>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RepulsionTable {
    #[allow(dead_code)]
    kind: String,
    ks: f64,
    cutoff: f64,
    skin: Option<f64>,
    parallel: Option<bool>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct BoxTable {
    size: Option<Vec<f64>>,
    periodic: Option<Vec<bool>>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct CrystalTable {
    structure: String,
    cells: Vec<usize>,
    density: f64,
    mass: f64,
    temperature: Option<f64>,
    seed: Option<u64>,
}

/// A checked `[[pair]]` table.
#[derive(Clone, Copy, Debug)]
enum PairSpec {
    Lj {
        law: LennardJones,
        skin: f64,
        parallel: Option<bool>,
    },
    Repulsion {
        law: Repulsion,
        skin: f64,
        parallel: Option<bool>,
    },
}

/// What [`expand`] took out of the document.
#[derive(Default)]
pub struct PairExtras {
    pairs: Vec<(String, PairSpec)>,
    pbox: Option<PeriodicBox>,
}

impl PairExtras {
    /// True when the scene has no pair table.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }
}

/// Removes this layer's tables from `doc`, appends the crystals' particles, and returns the pair
/// forces to attach after the build.
pub fn expand(doc: &mut toml::Value, file: &str) -> Result<PairExtras, InputError> {
    expand_tables(doc).map_err(|b| InputError::new(file, b.key, b.message))
}

fn array(root: &mut toml::Table, name: &str) -> R<Vec<toml::Value>> {
    match root.remove(name) {
        None => Ok(Vec::new()),
        Some(toml::Value::Array(a)) => Ok(a),
        Some(_) => Err(Bad::new(
            name,
            format!("expected an array of tables: write [[{name}]]"),
        )),
    }
}

fn expand_tables(doc: &mut toml::Value) -> R<PairExtras> {
    let toml::Value::Table(root) = doc else {
        return Ok(PairExtras::default());
    };
    let dim = match root.get("dim") {
        Some(toml::Value::Integer(d)) if *d == 2 || *d == 3 => *d as usize,
        _ => 3,
    };
    let pairs = array(root, "pair")?;
    let crystals = array(root, "crystal")?;
    let boxt = root.remove("box");
    if pairs.is_empty() && crystals.is_empty() && boxt.is_none() {
        return Ok(PairExtras::default());
    }
    let mut first_extent = None;
    let mut generated = Vec::new();
    for (i, c) in crystals.into_iter().enumerate() {
        let key = format!("crystal[{i}]");
        if dim != 3 {
            return Err(Bad::new(key, "crystals are 3D only (dim = 3)"));
        }
        let extent = crystal(c, &key, &mut generated)?;
        first_extent.get_or_insert(extent);
    }
    let pbox = match boxt {
        None => None,
        Some(b) => Some(box_table(b, dim, first_extent)?),
    };
    let mut extras = PairExtras {
        pairs: Vec::new(),
        pbox,
    };
    for (i, p) in pairs.into_iter().enumerate() {
        let key = format!("pair[{i}]");
        let spec = pair_table(p, &key)?;
        let cutoff = match spec {
            PairSpec::Lj { law, .. } => crate::pair::PairLaw::cutoff(&law),
            PairSpec::Repulsion { law, .. } => crate::pair::PairLaw::cutoff(&law),
        };
        if let Some(b) = pbox {
            if let Err(e) = NeighborList::new(dim, cutoff, 0.0, Some(b)) {
                return Err(Bad::new("box.size", format!("{e} (the cutoff of {key})")));
            }
        }
        let base = match spec {
            PairSpec::Lj { .. } => "lennard-jones",
            PairSpec::Repulsion { .. } => "repulsion",
        };
        let same = extras.pairs.iter().filter(|(n, _)| n.starts_with(base)).count();
        let name = if same == 0 {
            base.to_string()
        } else {
            format!("{base}-{same}")
        };
        extras.pairs.push((name, spec));
    }
    if !generated.is_empty() {
        match root
            .entry("particle")
            .or_insert_with(|| toml::Value::Array(Vec::new()))
        {
            toml::Value::Array(a) => a.extend(generated),
            _ => {
                return Err(Bad::new(
                    "particle",
                    "expected an array of tables: write [[particle]]",
                ))
            }
        }
    }
    Ok(extras)
}

fn pair_table(p: toml::Value, key: &str) -> R<PairSpec> {
    let kind = super::raw::kind_of(&p, key, &["lennard-jones", "repulsion"])?.to_string();
    let skin_of = |s: Option<f64>| -> R<f64> {
        s.map_or(Ok(DEFAULT_SKIN), |s| non_negative(&format!("{key}.skin"), s))
    };
    if kind == "lennard-jones" {
        let t: LjTable = typed(p, key)?;
        let epsilon = non_negative(&format!("{key}.epsilon"), t.epsilon)?;
        let sigma = positive(&format!("{key}.sigma"), t.sigma)?;
        let cutoff = positive(&format!("{key}.cutoff"), t.cutoff)?;
        Ok(PairSpec::Lj {
            law: LennardJones::new(epsilon, sigma, cutoff, t.shift),
            skin: skin_of(t.skin)?,
            parallel: t.parallel,
        })
    } else {
        let t: RepulsionTable = typed(p, key)?;
        let ks = non_negative(&format!("{key}.ks"), t.ks)?;
        let cutoff = positive(&format!("{key}.cutoff"), t.cutoff)?;
        Ok(PairSpec::Repulsion {
            law: Repulsion::new(ks, cutoff),
            skin: skin_of(t.skin)?,
            parallel: t.parallel,
        })
    }
}

fn box_table(b: toml::Value, dim: usize, extent: Option<[f64; 3]>) -> R<PeriodicBox> {
    let t: BoxTable = typed(b, "box")?;
    let size = match (t.size, extent) {
        (Some(s), _) => {
            if s.len() != dim {
                return Err(Bad::new(
                    "box.size",
                    format!("expected {dim} numbers, found {}", s.len()),
                ));
            }
            let mut out = [0.0; 3];
            for (k, v) in s.iter().enumerate() {
                out[k] = positive(&format!("box.size[{k}]"), *v)?;
            }
            out
        }
        (None, Some(e)) => e,
        (None, None) => {
            return Err(Bad::new(
                "box.size",
                "missing (required when the scene has no [[crystal]])",
            ))
        }
    };
    let periodic = match t.periodic {
        None => [dim > 0, dim > 1, dim > 2],
        Some(p) if p.len() == dim => {
            let mut out = [false; 3];
            out[..dim].copy_from_slice(&p);
            out
        }
        Some(p) => {
            return Err(Bad::new(
                "box.periodic",
                format!("expected {dim} booleans, found {}", p.len()),
            ))
        }
    };
    Ok(PeriodicBox { size, periodic })
}

/// One crystal: checked, built, its particles appended to `out` as `[[particle]]` tables; returns
/// its extent.
fn crystal(c: toml::Value, key: &str, out: &mut Vec<toml::Value>) -> R<[f64; 3]> {
    let t: CrystalTable = typed(c, key)?;
    let kind = CrystalKind::parse(&t.structure).ok_or_else(|| {
        Bad::new(
            format!("{key}.structure"),
            format!(
                "unknown structure \"{}\" (expected one of \"fcc\", \"bcc\", \"sc\")",
                t.structure
            ),
        )
    })?;
    if t.cells.len() != 3 {
        return Err(Bad::new(
            format!("{key}.cells"),
            format!("expected 3 counts, found {}", t.cells.len()),
        ));
    }
    let desc = Crystal {
        kind,
        cells: [t.cells[0], t.cells[1], t.cells[2]],
        density: t.density,
        mass: t.mass,
        temperature: t.temperature,
        seed: t.seed.unwrap_or(0),
    };
    // the key at fault for each of the description's checks
    let fault = |m: &str| -> String {
        for k in ["cells", "density", "mass", "temperature"] {
            if m.starts_with(&format!("crystal: {k}")) {
                return format!("{key}.{k}");
            }
        }
        format!("{key}.cells")
    };
    let used = out.len() as f64 * crate::generate::BYTES_PER_PARTICLE;
    let built = desc.build(used).map_err(|m| Bad::new(fault(&m), m))?;
    out.reserve(built.x.len() / 3);
    for (x, v) in built.x.chunks_exact(3).zip(built.v.chunks_exact(3)) {
        let mut t = toml::Table::new();
        t.insert(
            "x".into(),
            toml::Value::Array(x.iter().map(|e| toml::Value::Float(*e)).collect()),
        );
        t.insert(
            "v".into(),
            toml::Value::Array(v.iter().map(|e| toml::Value::Float(*e)).collect()),
        );
        t.insert("mass".into(), toml::Value::Float(desc.mass));
        out.push(toml::Value::Table(t));
    }
    Ok(built.extent)
}

/// Adds the pair forces to `system` (on all its particles, whose positions are the first
/// coordinates of `x`); returns each term's name and element count for `stiffbench check`.
pub fn attach(extras: PairExtras, system: &mut System, x: &[f64]) -> Vec<(String, usize)> {
    let dim = system.layout.dim;
    let n = (0..system.layout.n_bodies())
        .filter(|&b| system.layout.kind(b) == crate::state::BodyKind::Particle)
        .count();
    let mut terms = Vec::new();
    for (name, spec) in extras.pairs {
        let force: Box<dyn crate::model::Force> = match spec {
            PairSpec::Lj { law, skin, parallel } => {
                let list = neighbor_list(dim, crate::pair::PairLaw::cutoff(&law), skin, extras.pbox);
                let parallel = parallel.unwrap_or_else(|| crate::pair::force::parallel_by_default(n));
                Box::new(PairForce::new(&name, law, dim, n, list, x, parallel))
            }
            PairSpec::Repulsion { law, skin, parallel } => {
                let list = neighbor_list(dim, crate::pair::PairLaw::cutoff(&law), skin, extras.pbox);
                let parallel = parallel.unwrap_or_else(|| crate::pair::force::parallel_by_default(n));
                Box::new(PairForce::new(&name, law, dim, n, list, x, parallel))
            }
        };
        terms.push((name, n));
        system.forces.push(force);
    }
    terms
}

/// The list for a checked cutoff and box ([`expand`] refused boxes too small for it).
fn neighbor_list(dim: usize, cutoff: f64, skin: f64, pbox: Option<PeriodicBox>) -> NeighborList {
    NeighborList::new(dim, cutoff, skin, pbox).unwrap_or_else(|_| {
        NeighborList::new(dim, cutoff, skin, None).expect("an open list is always possible")
    })
}
