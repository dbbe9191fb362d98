//! The generator tables of a scene file (`[[chain]]`, `[[cloth]]`, `[[lattice]]`, `[[mesh]]`):
//! each is read, checked and built into a [`Structure`] by [`crate::generate`], with the element
//! energies it asks for ([`StructureEnergies`]). One function per table; [`super::deform`] places
//! the structures in the scene. Every error names the key at fault.

use super::check::{coords, count_at_least, non_negative, positive};
use super::raw::{typed, Bad, R};
use crate::generate::obj::ObjOptions;
use crate::generate::{
    self, Chain, ClothGrid, ClothPin, Corner, Lattice, Plane, SpringParams, Structure, TetSplit,
};
use serde::Deserialize;
use std::path::Path;
use toml::Value;

/// `ks` and `kd` of a kind of spring or element (`{ ks = 100, kd = 0.1 }`).
#[derive(Deserialize, Clone, Copy, Debug)]
#[serde(deny_unknown_fields)]
pub(super) struct Stiff {
    pub ks: f64,
    #[serde(default)]
    pub kd: f64,
}

impl Stiff {
    pub fn params(self) -> SpringParams {
        SpringParams::new(self.ks, self.kd)
    }
    /// Checks `ks, kd >= 0` (finite); the error names `{key}.ks` or `{key}.kd`.
    pub fn check(self, key: &str) -> R<()> {
        non_negative(&format!("{key}.ks"), self.ks)?;
        non_negative(&format!("{key}.kd"), self.kd)?;
        Ok(())
    }
    /// Checks each of `stiffs` that is given, at `{key}.{name}`.
    fn check_each(stiffs: &[(&str, Option<Stiff>)], key: &str) -> R<()> {
        for (which, s) in stiffs {
            if let Some(s) = s {
                s.check(&format!("{key}.{which}"))?;
            }
        }
        Ok(())
    }
}

/// A lattice's `strain_energy = { ks, s_min, s_max }` (tetrahedral strain, undamped: `kd` must
/// be 0 when given).
#[derive(Deserialize, Clone, Copy, Debug)]
#[serde(deny_unknown_fields)]
pub(super) struct StrainTable {
    pub ks: f64,
    #[serde(default)]
    pub kd: f64,
    #[serde(default = "one")]
    pub s_min: f64,
    #[serde(default = "one")]
    pub s_max: f64,
}

impl StrainTable {
    /// Checks `ks >= 0` (finite), `kd = 0` and `0 <= s_min <= 1 <= s_max` (finite), at `key`.
    fn check(self, key: &str) -> R<()> {
        non_negative(&format!("{key}.ks"), self.ks)?;
        if self.kd != 0.0 {
            return Err(Bad::new(
                format!("{key}.kd"),
                "the tetrahedral strain energy is undamped: kd must be 0 (add [[drag]] for damping)",
            ));
        }
        if !(0.0..=1.0).contains(&self.s_min) {
            return Err(Bad::new(format!("{key}.s_min"), "must be in [0, 1]"));
        }
        if !(self.s_max >= 1.0 && self.s_max.is_finite()) {
            return Err(Bad::new(format!("{key}.s_max"), "must be a finite number >= 1"));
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

/// A cloth's Baraff-Witkin stretch energy (`stretch_energy = { ks_u, ks_v, kd, b_u, b_v }`).
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(super) struct StretchTable {
    pub ks_u: f64,
    pub ks_v: f64,
    #[serde(default)]
    pub kd: f64,
    #[serde(default = "one")]
    pub b_u: f64,
    #[serde(default = "one")]
    pub b_v: f64,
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
    pin: Vec<Value>,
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
    strain_energy: Option<StrainTable>,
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

/// Energies a generator table asks for on its triangles or tetrahedra.
#[derive(Default)]
pub(super) struct StructureEnergies {
    pub stretch: Option<StretchTable>,
    pub shear: Option<Stiff>,
    pub bend: Option<Stiff>,
    pub volume: Option<Stiff>,
    /// tetrahedral strain (`tet-strain`) on the tetrahedra
    pub strain: Option<StrainTable>,
}

/// Where a generator table is read: its key (`cloth[0]`), the scene's dimension, the folder of
/// the scene file (for meshes), and the estimated bytes of the structures generated so far.
pub(super) struct GenContext<'a> {
    pub key: &'a str,
    pub dim: usize,
    pub dir: &'a Path,
    pub used: &'a mut f64,
}

impl GenContext<'_> {
    /// `{key}.{k}`
    fn at(&self, k: &str) -> String {
        format!("{}.{k}", self.key)
    }

    /// Refuses a structure of `size` (`None`: counts that overflow) over the memory limit, the
    /// error at `key`; adds its estimate to the bytes used.
    fn within_memory(&mut self, size: Option<generate::Size>, what: &str, key: String) -> R<()> {
        let s = generate::Size::check(size, what, *self.used, crate::limits::max_memory())
            .map_err(|m| Bad::new(key, m))?;
        *self.used += s.bytes();
        Ok(())
    }

    /// A generator's own refusal (`build()`), at the table's key.
    fn built(&self, s: Result<Structure, String>) -> R<Structure> {
        s.map_err(|m| Bad::new(self.key, m))
    }
}

/// Reads, checks and builds the generator table `entry` of kind `name` (one of the generator
/// names of [`super::deform::TABLES`]).
pub(super) fn generate(name: &str, entry: Value, cx: &mut GenContext) -> R<(Structure, StructureEnergies)> {
    match name {
        "chain" => chain(entry, cx),
        "cloth" => cloth(entry, cx),
        "lattice" => lattice(entry, cx),
        "mesh" => mesh(entry, cx),
        _ => unreachable!("generator tables"),
    }
}

/// `[[chain]]`: `n >= 2` particles from `start` along `direction` (default: down).
fn chain(entry: Value, cx: &mut GenContext) -> R<(Structure, StructureEnergies)> {
    let (key, dim) = (cx.key, cx.dim);
    let t: ChainTable = typed(entry, key)?;
    Stiff { ks: t.ks, kd: t.kd }.check(key)?;
    count_at_least(&cx.at("n"), t.n, 2)?;
    positive(&cx.at("spacing"), t.spacing)?;
    positive(&cx.at("mass"), t.mass)?;
    coords(&cx.at("start"), &t.start, dim)?;
    if let Some(d) = &t.direction {
        let d = coords(&cx.at("direction"), d, dim)?;
        if d.iter().all(|c| *c == 0.0) {
            return Err(Bad::new(cx.at("direction"), "must be a non-zero vector"));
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
        b.check(&cx.at("bend"))?;
        c.bend = Some(b.params());
    }
    let what = format!("a chain of {} particles", t.n);
    cx.within_memory(c.size(), &what, cx.at("n"))?;
    Ok((cx.built(c.build())?, StructureEnergies::default()))
}

/// `[[cloth]]`: an `nx x ny` grid in a named plane, pins, springs and the Baraff-Witkin energies.
fn cloth(entry: Value, cx: &mut GenContext) -> R<(Structure, StructureEnergies)> {
    let (key, dim) = (cx.key, cx.dim);
    let t: ClothTable = typed(entry, key)?;
    positive(&cx.at("width"), t.width)?;
    positive(&cx.at("height"), t.height)?;
    count_at_least(&cx.at("nx"), t.nx, 2)?;
    count_at_least(&cx.at("ny"), t.ny, 2)?;
    positive(&cx.at("mass"), t.mass)?;
    let mut g = ClothGrid::new(t.width, t.height, t.nx, t.ny, t.mass);
    g.dim = dim;
    g.plane = match t.plane.as_deref() {
        None if dim == 2 => Plane::XY,
        None => Plane::XZ,
        Some(name) => Plane::from_name(name).ok_or_else(|| {
            Bad::new(
                cx.at("plane"),
                format!("'{name}' is not one of {}", Plane::NAMES.join(", ")),
            )
        })?,
    };
    if let Some(o) = &t.origin {
        g.origin = coords(&cx.at("origin"), o, dim)?;
    }
    Stiff::check_each(
        &[("structural", t.structural), ("shear", t.shear), ("bend", t.bend)],
        key,
    )?;
    g.structural = t.structural.map(Stiff::params);
    g.shear = t.shear.map(Stiff::params);
    g.bend = t.bend.map(Stiff::params);
    let big = if t.ny >= t.nx { "ny" } else { "nx" };
    let what = format!("a cloth of {} x {}", t.nx, t.ny);
    cx.within_memory(g.size(), &what, cx.at(big))?;
    g.pins = cloth_pins(&t.pin, t.nx * t.ny, key)?;
    if let Some(st) = &t.stretch_energy {
        check_stretch(st, key)?;
    }
    Stiff::check_each(
        &[("shear_energy", t.shear_energy), ("bend_energy", t.bend_energy)],
        key,
    )?;
    let s = cx.built(g.build())?;
    let energies = StructureEnergies {
        stretch: t.stretch_energy,
        shear: t.shear_energy,
        bend: t.bend_energy,
        volume: None,
        strain: None,
    };
    Ok((s, energies))
}

/// A cloth's `pin` list: particle indices (below `n`) or corner names.
fn cloth_pins(pins: &[Value], n: usize, key: &str) -> R<Vec<ClothPin>> {
    let mut out = Vec::with_capacity(pins.len());
    for (k, p) in pins.iter().enumerate() {
        let at = format!("{key}.pin[{k}]");
        let pin = match p {
            Value::String(s) => ClothPin::parse(s),
            Value::Integer(i) if *i >= 0 => Some(ClothPin::Index(*i as usize)),
            _ => None,
        };
        let pin = pin.ok_or_else(|| {
            let corners: Vec<&str> = Corner::ALL.iter().map(|c| c.name()).collect();
            Bad::new(
                &at,
                format!("{p} is not a particle index or a corner: {}", corners.join(", ")),
            )
        })?;
        if let ClothPin::Index(i) = pin {
            if i >= n {
                return Err(Bad::new(
                    at,
                    format!("particle {i} does not exist (the cloth has {n} particles)"),
                ));
            }
        }
        out.push(pin);
    }
    Ok(out)
}

/// `stretch_energy`: `ks_u`, `ks_v`, `kd` >= 0 and `b_u`, `b_v` > 0.
fn check_stretch(st: &StretchTable, key: &str) -> R<()> {
    for (n, v) in [("ks_u", st.ks_u), ("ks_v", st.ks_v), ("kd", st.kd)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Bad::new(
                format!("{key}.stretch_energy.{n}"),
                "must be a finite number >= 0",
            ));
        }
    }
    for (n, v) in [("b_u", st.b_u), ("b_v", st.b_v)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Bad::new(
                format!("{key}.stretch_energy.{n}"),
                "must be a number > 0",
            ));
        }
    }
    Ok(())
}

/// `[[lattice]]`: an `nx x ny x nz` box (3D only) with springs, braces and tetrahedra.
fn lattice(entry: Value, cx: &mut GenContext) -> R<(Structure, StructureEnergies)> {
    let (key, dim) = (cx.key, cx.dim);
    let t: LatticeTable = typed(entry, key)?;
    if dim != 3 {
        return Err(Bad::new(
            key,
            format!("a lattice needs dim = 3 (the scene has dim = {dim})"),
        ));
    }
    if t.n.iter().any(|&n| n < 2) {
        return Err(Bad::new(
            cx.at("n"),
            format!("every count must be at least 2, found {:?}", t.n),
        ));
    }
    if !t.size.iter().all(|s| s.is_finite() && *s > 0.0) {
        return Err(Bad::new(
            cx.at("size"),
            format!("every side must be a finite number > 0, found {:?}", t.size),
        ));
    }
    positive(&cx.at("mass"), t.mass)?;
    let mut l = Lattice::new(t.n, t.size, t.mass);
    l.structural = t.structural.map(Stiff::params);
    l.face_diagonals = t.braces.is_some() && t.face_diagonals;
    l.body_diagonals = t.braces.is_some() && t.body_diagonals;
    l.bend = t.bend.map(Stiff::params);
    if let Some(b) = t.braces {
        l.shear = b.params();
    }
    // counted with the default split (five tetrahedra a cell), before `split` is read
    let [nx, ny, nz] = t.n;
    let what = format!("a lattice of {nx} x {ny} x {nz}");
    cx.within_memory(l.size(), &what, cx.at("n"))?;
    let n_all = nx * ny * nz;
    for (k, &p) in t.pin.iter().enumerate() {
        if p >= n_all {
            return Err(Bad::new(
                format!("{key}.pin[{k}]"),
                format!("particle {p} does not exist (the lattice has {n_all} particles)"),
            ));
        }
    }
    if let Some(o) = t.origin {
        l.origin = coords(&cx.at("origin"), &o, 3)?;
    }
    Stiff::check_each(
        &[
            ("structural", t.structural),
            ("braces", t.braces),
            ("bend", t.bend),
            ("volume_energy", t.volume_energy),
        ],
        key,
    )?;
    if let Some(st) = t.strain_energy {
        st.check(&format!("{key}.strain_energy"))?;
    }
    l.tets = match t.split.as_deref() {
        None => Some(TetSplit::Five),
        Some(name) => Some(TetSplit::from_name(name).ok_or_else(|| {
            Bad::new(
                cx.at("split"),
                format!("'{name}' is not {}", TetSplit::NAMES.join(" or ")),
            )
        })?),
    };
    l.pins = t.pin;
    let s = cx.built(l.build())?;
    let energies = StructureEnergies {
        volume: t.volume_energy,
        strain: t.strain_energy,
        ..Default::default()
    };
    Ok((s, energies))
}

/// `[[mesh]]`: a triangle mesh read from an OBJ file (relative to the scene's folder).
fn mesh(entry: Value, cx: &mut GenContext) -> R<(Structure, StructureEnergies)> {
    let (key, dim) = (cx.key, cx.dim);
    let t: MeshTable = typed(entry, key)?;
    positive(&cx.at("density"), t.density)?;
    t.structural.check(&cx.at("structural"))?;
    if let Some(b) = t.bend {
        b.check(&cx.at("bend"))?;
    }
    let opts = ObjOptions {
        density: t.density,
        structural: t.structural.params(),
        bend: t.bend.map(Stiff::params),
    };
    let path = cx.dir.join(&t.file);
    let mut s = generate::obj::read_obj(&path, &opts).map_err(|e| Bad::new(cx.at("file"), e.to_string()))?;
    let size = generate::Size {
        particles: s.n_particles(),
        springs: s.springs.len(),
        triangles: s.triangles.len(),
        tetrahedra: 0,
    };
    cx.within_memory(Some(size), "the mesh", cx.at("file"))?;
    if s.dim != dim {
        return Err(Bad::new(
            key,
            format!("OBJ meshes are 3D; the scene has dim = {dim}"),
        ));
    }
    if let Some(o) = &t.offset {
        s.translate(coords(&cx.at("offset"), o, 3)?);
    }
    for (k, &p) in t.pin.iter().enumerate() {
        if p >= s.n_particles() {
            return Err(Bad::new(
                format!("{key}.pin[{k}]"),
                format!("the mesh has {} vertices", s.n_particles()),
            ));
        }
        s.pin(p);
    }
    Ok((s, StructureEnergies::default()))
}

/// The size keys of a generator table (`chain.n`, `cloth.nx`, `cloth.ny`, `lattice.n[k]`) must
/// be whole numbers of at least 2 written as integers; checked before the table is read, so that
/// `nx = 2.5`, `nx = -3` or `n = 1e12` get a clear message.
pub(super) fn whole_sizes(name: &str, entry: &Value, key: &str) -> R<()> {
    let Some(t) = entry.as_table() else {
        return Ok(()); // typed() reports it
    };
    let one = |v: &Value, at: String| -> R<()> {
        let why = match v {
            Value::Integer(i) if *i >= 2 => return Ok(()),
            Value::Integer(i) => format!("found {i}"),
            Value::Float(f) if f.is_finite() && f.fract() == 0.0 && *f >= 2.0 => {
                format!("found {f:e}, a float: write it as an integer ({f:.0})")
            }
            Value::Float(f) => format!("found {f}"),
            _ => return Ok(()), // a wrong type: typed() names it
        };
        Err(Bad::new(at, format!("must be a whole number >= 2, {why}")))
    };
    let keys: &[&str] = match name {
        "chain" | "lattice" => &["n"],
        "cloth" => &["nx", "ny"],
        _ => &[],
    };
    for k in keys {
        match t.get(*k) {
            Some(Value::Array(a)) => {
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
