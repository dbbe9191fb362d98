//! Deformable structures in scene files: generators (`[[chain]]`, `[[cloth]]`, `[[lattice]]`,
//! `[[mesh]]`) and element energies (`[[area]]`, `[[volume]]`, and the Baraff-Witkin energies of a
//! cloth's triangles).
//!
//! This layer works on the parsed document before the core tables are checked: [`expand`] removes
//! its tables from the document, builds each structure with [`crate::generate`], appends the
//! generated particles to the document's `[[particle]]` array (after the scene's own particles, in
//! table order) and keeps the springs and elements, re-indexed; [`attach`] adds them to the built
//! system as force terms named after their kind (`structural`, `shear`, `bend`, `area`, `volume`,
//! `stretch`, `cloth-shear`, `cloth-bend`). The tables are documented in docs/scene.md.

use super::InputError;
use crate::generate::{self, Chain, ClothGrid, Lattice, Pin, SpringKind, SpringParams, Structure, TetSplit};
use crate::model::bend::Bend;
use crate::model::cloth::{ClothRest, ClothShear, ClothStretch, StretchAxes};
use crate::model::soft::{Condition, Element};
use crate::model::spring::Spring;
use crate::model::tetra::Tetra;
use crate::model::triangle::{Triangle2, Triangle3};
use crate::model::{Force, SoftCondition};
use crate::system::System;
use serde::Deserialize;
use std::collections::HashMap;

/// The generator and element tables this layer owns.
pub const TABLES: [&str; 6] = ["chain", "cloth", "lattice", "mesh", "area", "volume"];

#[derive(Deserialize, Clone, Copy, Debug)]
#[serde(deny_unknown_fields)]
struct Stiff {
    ks: f64,
    #[serde(default)]
    kd: f64,
}

impl Stiff {
    fn params(self) -> SpringParams {
        SpringParams::new(self.ks, self.kd)
    }
    /// Checks `ks, kd >= 0` (finite); the error names `{key}.ks` or `{key}.kd`.
    fn check(self, key: &str, file: &str) -> Result<(), InputError> {
        if !(self.ks.is_finite() && self.ks >= 0.0) {
            return Err(bad(
                file,
                format!("{key}.ks"),
                format!("must be a finite number >= 0, found {}", self.ks),
            ));
        }
        if !(self.kd.is_finite() && self.kd >= 0.0) {
            return Err(bad(
                file,
                format!("{key}.kd"),
                format!("must be a finite number >= 0, found {}", self.kd),
            ));
        }
        Ok(())
    }
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct ChainTable {
    n: usize,
    start: Vec<f64>,
    direction: Option<Vec<f64>>,
    spacing: f64,
    mass: f64,
    #[serde(default = "yes")]
    pin_first: bool,
    ks: f64,
    #[serde(default)]
    kd: f64,
    bend: Option<Stiff>,
}

fn yes() -> bool {
    true
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct StretchTable {
    ks_u: f64,
    ks_v: f64,
    #[serde(default)]
    kd: f64,
    #[serde(default = "one")]
    b_u: f64,
    #[serde(default = "one")]
    b_v: f64,
}

fn one() -> f64 {
    1.0
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct ClothTable {
    width: f64,
    height: f64,
    nx: usize,
    ny: usize,
    mass: f64,
    plane: Option<String>,
    origin: Option<Vec<f64>>,
    #[serde(default)]
    pin: Vec<toml::Value>,
    structural: Option<Stiff>,
    shear: Option<Stiff>,
    bend: Option<Stiff>,
    stretch_energy: Option<StretchTable>,
    shear_energy: Option<Stiff>,
    bend_energy: Option<Stiff>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct LatticeTable {
    n: [usize; 3],
    size: [f64; 3],
    origin: Option<[f64; 3]>,
    mass: f64,
    structural: Option<Stiff>,
    braces: Option<Stiff>,
    #[serde(default = "yes")]
    face_diagonals: bool,
    #[serde(default = "yes")]
    body_diagonals: bool,
    bend: Option<Stiff>,
    volume_energy: Option<Stiff>,
    split: Option<String>,
    #[serde(default)]
    pin: Vec<usize>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct MeshTable {
    file: String,
    density: f64,
    structural: Stiff,
    bend: Option<Stiff>,
    #[serde(default)]
    pin: Vec<usize>,
    offset: Option<Vec<f64>>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct AreaTable {
    a: usize,
    b: usize,
    c: usize,
    ks: f64,
    #[serde(default)]
    kd: f64,
    rest: Option<f64>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct VolumeTable {
    a: usize,
    b: usize,
    c: usize,
    d: usize,
    ks: f64,
    #[serde(default)]
    kd: f64,
    rest: Option<f64>,
}

/// An area element: (a, b, c, ks, kd, rest).
type AreaElement = (usize, usize, usize, f64, f64, Option<f64>);
/// A volume element: (a, b, c, d, ks, kd, rest).
type VolumeElement = (usize, usize, usize, usize, f64, f64, Option<f64>);

/// What [`expand`] took out of the document, ready to become force terms.
#[derive(Default)]
pub struct Extras {
    dim: usize,
    springs: [Vec<Element<Spring>>; 3],
    stretch: Vec<Element<ClothStretch>>,
    cloth_shear: Vec<Element<ClothShear>>,
    cloth_bend: Vec<Element<Bend>>,
    /// explicit area elements: (a, b, c, ks, kd, rest)
    area: Vec<AreaElement>,
    /// explicit and generated volume elements: (a, b, c, d, ks, kd, rest)
    volume: Vec<VolumeElement>,
}

impl Extras {
    /// True when the scene has none of these tables.
    pub fn is_empty(&self) -> bool {
        self.springs.iter().all(Vec::is_empty)
            && self.stretch.is_empty()
            && self.cloth_shear.is_empty()
            && self.cloth_bend.is_empty()
            && self.area.is_empty()
            && self.volume.is_empty()
    }
}

fn bad(file: &str, key: impl Into<String>, message: impl Into<String>) -> InputError {
    InputError::new(file, key, message)
}

fn table_array(doc: &mut toml::Table, name: &str, file: &str) -> Result<Vec<toml::Value>, InputError> {
    match doc.remove(name) {
        None => Ok(Vec::new()),
        Some(toml::Value::Array(a)) => Ok(a),
        Some(_) => Err(bad(
            file,
            name,
            format!("expected an array of tables: write [[{name}]]"),
        )),
    }
}

/// Reads one table; an error names the key at fault: `cloth[0].colour` (unknown), `cloth[0].nx`
/// (missing or of the wrong type), `cloth[0].shear.kdd` (unknown, in a sub-table).
fn typed<T: for<'de> Deserialize<'de>>(v: toml::Value, key: &str, file: &str) -> Result<T, InputError> {
    let err = match v.clone().try_into::<T>() {
        Ok(t) => return Ok(t),
        Err(e) => super::one_line(&e.to_string()),
    };
    let table = match &v {
        toml::Value::Table(t) => t,
        other => {
            return Err(bad(
                file,
                key,
                format!("expected a table, found {}", super::raw::type_name(other)),
            ))
        }
    };
    let quoted = |prefix: &str| -> Option<String> {
        let rest = &err[err.find(prefix)? + prefix.len()..];
        let rest = rest.strip_prefix('`')?;
        Some(rest[..rest.find('`')?].to_string())
    };
    if let Some(field) = quoted("unknown field ") {
        if table.contains_key(&field) {
            return Err(bad(
                file,
                format!("{key}.{field}"),
                format!("unknown key ({err})"),
            ));
        }
        for (name, sub) in table {
            if let toml::Value::Table(st) = sub {
                if st.contains_key(&field) {
                    return Err(bad(
                        file,
                        format!("{key}.{name}.{field}"),
                        format!("unknown key ({err})"),
                    ));
                }
            }
        }
    }
    if let Some(field) = quoted("missing field ") {
        if !table.contains_key(&field) {
            return Err(bad(
                file,
                format!("{key}.{field}"),
                format!("missing key ({err})"),
            ));
        }
    }
    // a value of the wrong type: the key whose removal changes the error
    for name in table.keys() {
        let mut less = table.clone();
        less.remove(name);
        let culprit = match toml::Value::Table(less).try_into::<T>() {
            Ok(_) => true,
            Err(e) => e.to_string().contains(&format!("missing field `{name}`")),
        };
        if culprit {
            return Err(bad(file, format!("{key}.{name}"), err));
        }
    }
    Err(bad(file, key, err))
}

fn vec3(v: &[f64], dim: usize, key: &str, file: &str) -> Result<[f64; 3], InputError> {
    if v.len() != dim {
        return Err(bad(
            file,
            key,
            format!("expected {dim} numbers, found {}", v.len()),
        ));
    }
    if v.iter().any(|a| !a.is_finite()) {
        return Err(bad(file, key, "every number must be finite"));
    }
    let mut out = [0.0; 3];
    out[..dim].copy_from_slice(v);
    Ok(out)
}

/// Removes this layer's tables from `doc`, appends the generated particles to its `[[particle]]`
/// array, and returns the springs and elements to attach after the build.
pub fn expand(doc: &mut toml::Value, file: &str) -> Result<Extras, InputError> {
    let root = match doc {
        toml::Value::Table(t) => t,
        _ => return Ok(Extras::default()),
    };
    let dim = match root.get("dim") {
        Some(toml::Value::Integer(d)) if *d == 2 || *d == 3 => *d as usize,
        _ => 3, // the core validation reports a bad dim
    };
    let mut extras = Extras {
        dim,
        ..Default::default()
    };
    let tables: Vec<(&str, Vec<toml::Value>)> = TABLES
        .iter()
        .map(|name| table_array(root, name, file).map(|a| (*name, a)))
        .collect::<Result<_, _>>()?;
    if tables.iter().all(|(_, a)| a.is_empty()) {
        return Ok(extras);
    }
    let mut n_particles = match root.get("particle") {
        Some(toml::Value::Array(a)) => a.len(),
        _ => 0,
    };
    let mut generated: Vec<toml::Value> = Vec::new();
    // estimated bytes of the structures generated so far, against the memory limit
    let mut used = 0.0;
    let dir = std::path::Path::new(file)
        .parent()
        .map(|p| p.to_path_buf())
        .unwrap_or_default();
    for (name, entries) in tables {
        for (i, entry) in entries.into_iter().enumerate() {
            let key = format!("{name}[{i}]");
            match name {
                "chain" | "cloth" | "lattice" | "mesh" => {
                    // `pin_velocity` (any generator): the pinned particles move at it instead
                    let mut entry = entry;
                    let pin_velocity = match entry.as_table_mut().and_then(|t| t.remove("pin_velocity")) {
                        None => None,
                        Some(v) => {
                            let pkey = format!("{key}.pin_velocity");
                            let nums: Vec<f64> = typed(v, &pkey, file)?;
                            Some(vec3(&nums, dim, &pkey, file)?)
                        }
                    };
                    whole_sizes(name, &entry, &key, file)?;
                    let (structure, energies) = generate_one(name, entry, &key, file, dim, &dir, &mut used)?;
                    if structure.dim != dim {
                        return Err(bad(
                            file,
                            &key,
                            format!("a {}D structure in a {dim}D scene", structure.dim),
                        ));
                    }
                    let off = n_particles;
                    push_structure(&structure, off, pin_velocity, &mut generated, &mut extras);
                    energies.attach(&structure, off, &mut extras, file, &key)?;
                    n_particles += structure.n_particles();
                }
                "area" => {
                    let t: AreaTable = typed(entry, &key, file)?;
                    check_stiff(t.ks, t.kd, &key, file)?;
                    extras.area.push((t.a, t.b, t.c, t.ks, t.kd, t.rest));
                }
                "volume" => {
                    let t: VolumeTable = typed(entry, &key, file)?;
                    check_stiff(t.ks, t.kd, &key, file)?;
                    if dim != 3 {
                        return Err(bad(file, &key, "volume elements need dim = 3"));
                    }
                    extras.volume.push((t.a, t.b, t.c, t.d, t.ks, t.kd, t.rest));
                }
                _ => unreachable!("TABLES"),
            }
        }
    }
    // index checks of the explicit elements, now that every particle is known
    for (i, e) in extras.area.iter().enumerate() {
        let key = format!("area[{i}]");
        check_indices(&[e.0, e.1, e.2], &["a", "b", "c"], n_particles, &key, file)?;
        if let Some(r) = e.5 {
            if !r.is_finite() || (dim == 3 && r < 0.0) {
                return Err(bad(
                    file,
                    format!("{key}.rest"),
                    "must be a finite number (>= 0 in 3D)",
                ));
            }
        }
    }
    for (i, e) in extras.volume.iter().enumerate() {
        check_indices(
            &[e.0, e.1, e.2, e.3],
            &["a", "b", "c", "d"],
            n_particles,
            &format!("volume[{i}]"),
            file,
        )?;
    }
    if !generated.is_empty() {
        match root
            .entry("particle")
            .or_insert_with(|| toml::Value::Array(Vec::new()))
        {
            toml::Value::Array(a) => a.extend(generated),
            _ => {
                return Err(bad(
                    file,
                    "particle",
                    "expected an array of tables: write [[particle]]",
                ))
            }
        }
    }
    Ok(extras)
}

fn check_stiff(ks: f64, kd: f64, key: &str, file: &str) -> Result<(), InputError> {
    Stiff { ks, kd }.check(key, file)
}

/// `v` finite and `> 0`, or an error at `key`.
fn positive(v: f64, key: &str, file: &str) -> Result<(), InputError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(file, key, format!("must be a finite number > 0, found {v}")))
    }
}

/// `n >= min`, or an error at `key`.
fn at_least(n: usize, min: usize, key: &str, file: &str) -> Result<(), InputError> {
    if n >= min {
        Ok(())
    } else {
        Err(bad(file, key, format!("must be at least {min}, found {n}")))
    }
}

fn check_indices(idx: &[usize], names: &[&str], n: usize, key: &str, file: &str) -> Result<(), InputError> {
    for (k, &p) in idx.iter().enumerate() {
        let at = format!("{key}.{}", names[k]);
        if p >= n {
            return Err(bad(
                file,
                at,
                format!("particle index {p} out of range (the scene has {n} particles)"),
            ));
        }
        if let Some(j) = idx[..k].iter().position(|&q| q == p) {
            return Err(bad(
                file,
                at,
                format!(
                    "particle {p} is also `{}`: an element needs distinct particles",
                    names[j]
                ),
            ));
        }
    }
    Ok(())
}

/// Energies a generator table asks for on its triangles or tetrahedra.
#[derive(Default)]
struct Energies {
    stretch: Option<StretchTable>,
    shear: Option<Stiff>,
    bend: Option<Stiff>,
    volume: Option<Stiff>,
}

impl Energies {
    fn attach(
        &self,
        s: &Structure,
        off: usize,
        ex: &mut Extras,
        file: &str,
        key: &str,
    ) -> Result<(), InputError> {
        let dim = s.dim;
        if let Some(st) = &self.stretch {
            for (t, tri) in s.triangles.iter().enumerate() {
                let rest = ClothRest::new(tri.uv)
                    .ok_or_else(|| bad(file, key, format!("triangle {t}: degenerate rest (u, v)")))?;
                let v = [tri.v[0] + off, tri.v[1] + off, tri.v[2] + off];
                let b = [st.b_u, st.b_v];
                ex.stretch.push(Element {
                    cond: ClothStretch::new(dim, v, rest, b, StretchAxes::U),
                    ks: st.ks_u,
                    kd: st.kd,
                });
                ex.stretch.push(Element {
                    cond: ClothStretch::new(dim, v, rest, b, StretchAxes::V),
                    ks: st.ks_v,
                    kd: st.kd,
                });
            }
        }
        if let Some(sh) = self.shear {
            for (t, tri) in s.triangles.iter().enumerate() {
                let rest = ClothRest::new(tri.uv)
                    .ok_or_else(|| bad(file, key, format!("triangle {t}: degenerate rest (u, v)")))?;
                let v = [tri.v[0] + off, tri.v[1] + off, tri.v[2] + off];
                ex.cloth_shear.push(Element {
                    cond: ClothShear::new(dim, v, rest),
                    ks: sh.ks,
                    kd: sh.kd,
                });
            }
        }
        if let Some(bd) = self.bend {
            if dim != 3 {
                return Err(bad(
                    file,
                    format!("{key}.bend_energy"),
                    "the dihedral bend energy needs dim = 3",
                ));
            }
            // inner edges: a directed edge (e0 -> e1) of one triangle with the opposite vertex p1,
            // and the reversed edge (e1 -> e0) of its neighbour with p2
            let mut edges: HashMap<(usize, usize), usize> = HashMap::new();
            for tri in &s.triangles {
                for k in 0..3 {
                    edges.insert((tri.v[k], tri.v[(k + 1) % 3]), tri.v[(k + 2) % 3]);
                }
            }
            let mut pairs: Vec<(usize, usize, usize, usize)> = edges
                .iter()
                .filter(|((a, b), _)| a < b)
                .filter_map(|(&(a, b), &p1)| edges.get(&(b, a)).map(|&p2| (a, b, p1, p2)))
                .collect();
            pairs.sort_unstable();
            for (e0, e1, p1, p2) in pairs {
                let cond = Bend::at_rest(e0 + off, e1 + off, p1 + off, p2 + off, &shifted(s, off));
                ex.cloth_bend.push(Element {
                    cond,
                    ks: bd.ks,
                    kd: bd.kd,
                });
            }
        }
        if let Some(vol) = self.volume {
            for t in &s.tetrahedra {
                ex.volume.push((
                    t[0] + off,
                    t[1] + off,
                    t[2] + off,
                    t[3] + off,
                    vol.ks,
                    vol.kd,
                    None,
                ));
            }
        }
        Ok(())
    }
}

/// The structure's positions placed at particle offset `off` of a zero-filled array (for the
/// `at_rest` constructors, which index global particles).
fn shifted(s: &Structure, off: usize) -> Vec<f64> {
    let mut x = vec![0.0; (off + s.n_particles()) * s.dim];
    x[off * s.dim..].copy_from_slice(&s.x);
    x
}

/// The size keys of a generator table (`chain.n`, `cloth.nx`, `cloth.ny`, `lattice.n[k]`) must
/// be whole numbers of at least 2 written as integers; checked before the table is read, so that
/// `nx = 2.5`, `nx = -3` or `n = 1e12` get a clear message.
fn whole_sizes(name: &str, entry: &toml::Value, key: &str, file: &str) -> Result<(), InputError> {
    let Some(t) = entry.as_table() else {
        return Ok(()); // typed() reports it
    };
    let one = |v: &toml::Value, at: String| -> Result<(), InputError> {
        let why = match v {
            toml::Value::Integer(i) if *i >= 2 => return Ok(()),
            toml::Value::Integer(i) => format!("found {i}"),
            toml::Value::Float(f) if f.is_finite() && f.fract() == 0.0 && *f >= 2.0 => {
                format!("found {f:e}, a float: write it as an integer ({f:.0})")
            }
            toml::Value::Float(f) => format!("found {f}"),
            _ => return Ok(()), // a wrong type: typed() names it
        };
        Err(bad(file, at, format!("must be a whole number >= 2, {why}")))
    };
    let keys: &[&str] = match name {
        "chain" | "lattice" => &["n"],
        "cloth" => &["nx", "ny"],
        _ => &[],
    };
    for k in keys {
        match t.get(*k) {
            Some(toml::Value::Array(a)) => {
                for (i, v) in a.iter().enumerate() {
                    one(v, format!("{key}.{k}[{i}]"))?;
                }
            }
            Some(v) => one(v, format!("{key}.{k}"))?,
            None => {}
        }
    }
    Ok(())
}

/// Refuses a structure of `size` (`None`: counts that overflow) over the memory limit, the error
/// at `key`; adds its estimate to `used`.
fn within_memory(
    size: Option<generate::Size>,
    what: &str,
    key: String,
    file: &str,
    used: &mut f64,
) -> Result<(), InputError> {
    let s = generate::Size::check(size, what, *used, crate::limits::max_memory())
        .map_err(|m| bad(file, key, m))?;
    *used += s.bytes();
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn generate_one(
    name: &str,
    entry: toml::Value,
    key: &str,
    file: &str,
    dim: usize,
    dir: &std::path::Path,
    used: &mut f64,
) -> Result<(Structure, Energies), InputError> {
    let gen_err = |m: String| bad(file, key, m);
    match name {
        "chain" => {
            let t: ChainTable = typed(entry, key, file)?;
            check_stiff(t.ks, t.kd, key, file)?;
            at_least(t.n, 2, &format!("{key}.n"), file)?;
            positive(t.spacing, &format!("{key}.spacing"), file)?;
            positive(t.mass, &format!("{key}.mass"), file)?;
            vec3(&t.start, dim, &format!("{key}.start"), file)?;
            if let Some(d) = &t.direction {
                let d = vec3(d, dim, &format!("{key}.direction"), file)?;
                if d.iter().all(|c| *c == 0.0) {
                    return Err(bad(file, format!("{key}.direction"), "must be a non-zero vector"));
                }
            }
            let down: Vec<f64> = if dim == 3 {
                vec![0.0, 0.0, -1.0]
            } else {
                vec![0.0, -1.0]
            };
            let mut c = Chain::new(
                t.n,
                &t.start,
                t.direction.as_deref().unwrap_or(&down),
                t.spacing,
                t.mass,
            );
            c.pin_first = t.pin_first;
            c.structural = SpringParams::new(t.ks, t.kd);
            if let Some(b) = t.bend {
                b.check(&format!("{key}.bend"), file)?;
                c.bend = Some(b.params());
            }
            let what = format!("a chain of {} particles", t.n);
            within_memory(c.size(), &what, format!("{key}.n"), file, used)?;
            Ok((c.build().map_err(gen_err)?, Energies::default()))
        }
        "cloth" => {
            let t: ClothTable = typed(entry, key, file)?;
            positive(t.width, &format!("{key}.width"), file)?;
            positive(t.height, &format!("{key}.height"), file)?;
            at_least(t.nx, 2, &format!("{key}.nx"), file)?;
            at_least(t.ny, 2, &format!("{key}.ny"), file)?;
            positive(t.mass, &format!("{key}.mass"), file)?;
            let mut g = ClothGrid::new(t.width, t.height, t.nx, t.ny, t.mass);
            g.dim = dim;
            g.plane = match t.plane.as_deref() {
                None if dim == 2 => generate::cloth::Plane::XY,
                None => generate::cloth::Plane::XZ,
                Some("xy") => generate::cloth::Plane::XY,
                Some("xz") => generate::cloth::Plane::XZ,
                Some("yz") => generate::cloth::Plane::YZ,
                Some(other) => {
                    return Err(bad(
                        file,
                        format!("{key}.plane"),
                        format!("'{other}' is not one of xy, xz, yz"),
                    ))
                }
            };
            if let Some(o) = &t.origin {
                g.origin = vec3(o, dim, &format!("{key}.origin"), file)?;
            }
            for (which, s) in [("structural", t.structural), ("shear", t.shear), ("bend", t.bend)] {
                if let Some(s) = s {
                    s.check(&format!("{key}.{which}"), file)?;
                }
            }
            g.structural = t.structural.map(Stiff::params);
            g.shear = t.shear.map(Stiff::params);
            g.bend = t.bend.map(Stiff::params);
            let big = if t.ny >= t.nx { "ny" } else { "nx" };
            let what = format!("a cloth of {} x {}", t.nx, t.ny);
            within_memory(g.size(), &what, format!("{key}.{big}"), file, used)?;
            g.pins = Vec::new();
            for (k, p) in t.pin.iter().enumerate() {
                let pin = match p {
                    toml::Value::String(s) => Pin::parse(s),
                    toml::Value::Integer(i) if *i >= 0 => Some(Pin::Index(*i as usize)),
                    _ => None,
                };
                let pin = pin.ok_or_else(|| {
                    bad(file, format!("{key}.pin[{k}]"), format!("{p} is not a particle index or a corner: top-left, top-right, bottom-left, bottom-right"))
                })?;
                if let Pin::Index(i) = pin {
                    if i >= t.nx * t.ny {
                        return Err(bad(
                            file,
                            format!("{key}.pin[{k}]"),
                            format!(
                                "particle {i} does not exist (the cloth has {} particles)",
                                t.nx * t.ny
                            ),
                        ));
                    }
                }
                g.pins.push(pin);
            }
            if let Some(st) = &t.stretch_energy {
                for (n, v) in [("ks_u", st.ks_u), ("ks_v", st.ks_v), ("kd", st.kd)] {
                    if !(v.is_finite() && v >= 0.0) {
                        return Err(bad(
                            file,
                            format!("{key}.stretch_energy.{n}"),
                            "must be a finite number >= 0",
                        ));
                    }
                }
                for (n, v) in [("b_u", st.b_u), ("b_v", st.b_v)] {
                    if !(v.is_finite() && v > 0.0) {
                        return Err(bad(
                            file,
                            format!("{key}.stretch_energy.{n}"),
                            "must be a number > 0",
                        ));
                    }
                }
            }
            for (which, s) in [("shear_energy", t.shear_energy), ("bend_energy", t.bend_energy)] {
                if let Some(s) = s {
                    s.check(&format!("{key}.{which}"), file)?;
                }
            }
            let s = g.build().map_err(gen_err)?;
            Ok((
                s,
                Energies {
                    stretch: t.stretch_energy,
                    shear: t.shear_energy,
                    bend: t.bend_energy,
                    volume: None,
                },
            ))
        }
        "lattice" => {
            let t: LatticeTable = typed(entry, key, file)?;
            if dim != 3 {
                return Err(bad(
                    file,
                    key,
                    format!("a lattice needs dim = 3 (the scene has dim = {dim})"),
                ));
            }
            if t.n.iter().any(|&n| n < 2) {
                return Err(bad(
                    file,
                    format!("{key}.n"),
                    format!("every count must be at least 2, found {:?}", t.n),
                ));
            }
            if !t.size.iter().all(|s| s.is_finite() && *s > 0.0) {
                return Err(bad(
                    file,
                    format!("{key}.size"),
                    format!("every side must be a finite number > 0, found {:?}", t.size),
                ));
            }
            positive(t.mass, &format!("{key}.mass"), file)?;
            let mut probe = Lattice::new(t.n, t.size, t.mass);
            probe.structural = t.structural.map(Stiff::params);
            probe.face_diagonals = t.braces.is_some() && t.face_diagonals;
            probe.body_diagonals = t.braces.is_some() && t.body_diagonals;
            probe.bend = t.bend.map(Stiff::params);
            let [nx, ny, nz] = t.n;
            let what = format!("a lattice of {nx} x {ny} x {nz}");
            within_memory(probe.size(), &what, format!("{key}.n"), file, used)?;
            let n_all = t.n[0] * t.n[1] * t.n[2];
            for (k, &p) in t.pin.iter().enumerate() {
                if p >= n_all {
                    return Err(bad(
                        file,
                        format!("{key}.pin[{k}]"),
                        format!("particle {p} does not exist (the lattice has {n_all} particles)"),
                    ));
                }
            }
            let mut l = Lattice::new(t.n, t.size, t.mass);
            if let Some(o) = t.origin {
                l.origin = vec3(&o, 3, &format!("{key}.origin"), file)?;
            }
            for (which, s) in [
                ("structural", t.structural),
                ("braces", t.braces),
                ("bend", t.bend),
                ("volume_energy", t.volume_energy),
            ] {
                if let Some(s) = s {
                    s.check(&format!("{key}.{which}"), file)?;
                }
            }
            l.structural = t.structural.map(Stiff::params);
            match t.braces {
                Some(b) => l.shear = b.params(),
                None => {
                    l.face_diagonals = false;
                    l.body_diagonals = false;
                }
            }
            if t.braces.is_some() {
                l.face_diagonals = t.face_diagonals;
                l.body_diagonals = t.body_diagonals;
            }
            l.bend = t.bend.map(Stiff::params);
            l.tets = match t.split.as_deref() {
                None | Some("five") => Some(TetSplit::Five),
                Some("six") => Some(TetSplit::Six),
                Some(other) => {
                    return Err(bad(
                        file,
                        format!("{key}.split"),
                        format!("'{other}' is not five or six"),
                    ))
                }
            };
            l.pins = t.pin;
            let s = l.build().map_err(gen_err)?;
            Ok((
                s,
                Energies {
                    volume: t.volume_energy,
                    ..Default::default()
                },
            ))
        }
        "mesh" => {
            let t: MeshTable = typed(entry, key, file)?;
            positive(t.density, &format!("{key}.density"), file)?;
            t.structural.check(&format!("{key}.structural"), file)?;
            if let Some(b) = t.bend {
                b.check(&format!("{key}.bend"), file)?;
            }
            let opts = generate::obj::ObjOptions {
                density: t.density,
                structural: t.structural.params(),
                bend: t.bend.map(Stiff::params),
            };
            let path = dir.join(&t.file);
            let mut s = generate::obj::read_obj(&path, &opts)
                .map_err(|e| bad(file, format!("{key}.file"), e.to_string()))?;
            let size = generate::Size {
                particles: s.n_particles(),
                springs: s.springs.len(),
                triangles: s.triangles.len(),
                tetrahedra: 0,
            };
            within_memory(Some(size), "the mesh", format!("{key}.file"), file, used)?;
            if s.dim != dim {
                return Err(bad(
                    file,
                    key,
                    format!("OBJ meshes are 3D; the scene has dim = {dim}"),
                ));
            }
            if let Some(o) = &t.offset {
                let o = vec3(o, 3, &format!("{key}.offset"), file)?;
                for p in 0..s.n_particles() {
                    for k in 0..3 {
                        s.x[p * 3 + k] += o[k];
                    }
                }
            }
            for (k, &p) in t.pin.iter().enumerate() {
                if p >= s.n_particles() {
                    return Err(bad(
                        file,
                        format!("{key}.pin[{k}]"),
                        format!("the mesh has {} vertices", s.n_particles()),
                    ));
                }
                s.pin(p);
            }
            Ok((s, Energies::default()))
        }
        _ => unreachable!("generator tables"),
    }
}

fn push_structure(
    s: &Structure,
    off: usize,
    pin_velocity: Option<[f64; 3]>,
    particles: &mut Vec<toml::Value>,
    ex: &mut Extras,
) {
    let dim = s.dim;
    for p in 0..s.n_particles() {
        let mut t = toml::Table::new();
        t.insert(
            "x".into(),
            toml::Value::Array(s.point(p).iter().map(|&a| toml::Value::Float(a)).collect()),
        );
        t.insert("mass".into(), toml::Value::Float(s.mass[p]));
        match (s.fixed[p], pin_velocity) {
            (true, Some(u)) => {
                let u = u[..dim].iter().map(|&a| toml::Value::Float(a)).collect();
                t.insert("prescribed_velocity".into(), toml::Value::Array(u));
            }
            (true, None) => {
                t.insert("fixed".into(), toml::Value::Boolean(true));
            }
            (false, _) => {}
        }
        particles.push(toml::Value::Table(t));
    }
    for l in &s.springs {
        let prm = s.param(l.kind);
        ex.springs[l.kind.index()].push(Element {
            cond: Spring::between(dim, l.a + off, l.b + off, l.rest),
            ks: prm.ks,
            kd: prm.kd,
        });
    }
}

fn term<C: Condition + 'static>(name: &str, dim: usize, e: Vec<Element<C>>) -> Option<Box<dyn Force>> {
    if e.is_empty() {
        None
    } else {
        Some(Box::new(SoftCondition::new(name, dim, e)))
    }
}

/// Adds the springs and elements of `extras` to `system` (rest values from the initial positions
/// `x` where a table gives none); returns the (name, count) of each term added.
pub fn attach(extras: Extras, system: &mut System, x: &[f64]) -> Vec<(String, usize)> {
    let dim = extras.dim;
    let mut terms: Vec<Box<dyn Force>> = Vec::new();
    let [structural, shear, bend] = extras.springs;
    for (kind, e) in [
        (SpringKind::Structural, structural),
        (SpringKind::Shear, shear),
        (SpringKind::Bend, bend),
    ] {
        terms.extend(term(kind.name(), dim, e));
    }
    terms.extend(term("stretch", dim, extras.stretch));
    terms.extend(term("cloth-shear", dim, extras.cloth_shear));
    terms.extend(term("cloth-bend", dim, extras.cloth_bend));
    if dim == 2 {
        let e = extras
            .area
            .iter()
            .map(|&(a, b, c, ks, kd, rest)| {
                // a 2D triangle's condition is the cross product: twice the signed area
                let cond = match rest {
                    Some(r) => Triangle2::new(a, b, c, 2.0 * r),
                    None => Triangle2::at_rest(a, b, c, x),
                };
                Element { cond, ks, kd }
            })
            .collect();
        terms.extend(term("area", dim, e));
    } else {
        let e = extras
            .area
            .iter()
            .map(|&(a, b, c, ks, kd, rest)| {
                let cond = match rest {
                    Some(r) => Triangle3::new(a, b, c, r),
                    None => Triangle3::at_rest(a, b, c, x),
                };
                Element { cond, ks, kd }
            })
            .collect();
        terms.extend(term("area", dim, e));
        let e = extras
            .volume
            .iter()
            .map(|&(a, b, c, d, ks, kd, rest)| {
                let cond = match rest {
                    Some(r) => Tetra::new(a, b, c, d, r),
                    None => Tetra::at_rest(a, b, c, d, x),
                };
                Element { cond, ks, kd }
            })
            .collect();
        terms.extend(term("volume", dim, e));
    }
    let counts = terms.iter().map(|t| (t.name().to_string(), t.len())).collect();
    system.forces.extend(terms);
    counts
}
