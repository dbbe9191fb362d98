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
//!
//! The generator tables themselves are read and built in [`super::generators`]; this file places
//! the structures in the scene and turns the energies they ask for into elements.

use super::check::{coords, distinct_particles};
use super::formulation;
use super::generators::{self, GenContext, Stiff, StructureEnergies};
use super::raw::{typed, Bad, R};
use super::InputError;
use crate::generate::{SpringKind, Structure};
use crate::model::bend::Bend;
use crate::model::cloth::{ClothRest, ClothShear, ClothStretch, StretchAxes};
use crate::model::soft::{Condition, Element};
use crate::model::spring::Spring;
use crate::model::tet_strain::{TetElement, TetStrain};
use crate::model::tetra::Tetra;
use crate::model::triangle::{Triangle2, Triangle3};
use crate::model::{Force, Formulation, SoftCondition};
use crate::state::ParticleCoords;
use crate::system::System;
use serde::Deserialize;
use std::collections::HashMap;

/// The generator and element tables this layer owns.
pub const TABLES: [&str; 6] = ["chain", "cloth", "lattice", "mesh", "area", "volume"];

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
    /// generated tetrahedral strain elements (lattice `strain_energy`)
    strain: Vec<TetElement>,
    /// each term's own formulation requests, one an element in the order above (`None`: the
    /// element asks nothing, `[integrator] formulation` applies)
    requests: HashMap<&'static str, Vec<Option<Formulation>>>,
}

/// The formulations a generator table asks for (its `formulation` keys): each spring kind's (by
/// [`SpringKind::index`]) and each element energy's.
#[derive(Default, Clone, Copy)]
struct Forms {
    springs: [Option<Formulation>; 3],
    stretch: Option<Formulation>,
    shear: Option<Formulation>,
    bend: Option<Formulation>,
    volume: Option<Formulation>,
}

/// Takes the `formulation` keys out of the generator table `entry` of kind `name` at `key`: a
/// chain's own (its structural springs) and its `bend`'s; a cloth's, lattice's or mesh's spring
/// families (`structural`, `shear` or a lattice's `braces`, `bend`) and energies
/// (`stretch_energy`, `shear_energy`, `bend_energy`, `volume_energy`).
fn generator_forms(name: &str, entry: &mut toml::Value, key: &str) -> R<Forms> {
    let (own, subs): (bool, &[&str]) = match name {
        "chain" => (true, &["bend"]),
        "cloth" => (
            false,
            &[
                "structural",
                "shear",
                "bend",
                "stretch_energy",
                "shear_energy",
                "bend_energy",
            ],
        ),
        "lattice" => (false, &["structural", "braces", "bend", "volume_energy"]),
        _ => (false, &["structural", "bend"]),
    };
    let f = formulation::take(entry, key, own, subs)?;
    let of = |n: &str| formulation::of(&f, n);
    let structural = if own { "" } else { "structural" };
    let shear = if name == "lattice" { "braces" } else { "shear" };
    Ok(Forms {
        springs: [of(structural), of(shear), of("bend")],
        stretch: of("stretch_energy"),
        shear: of("shear_energy"),
        bend: of("bend_energy"),
        volume: of("volume_energy"),
    })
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
            && self.strain.is_empty()
    }

    /// Records that the next `n` elements of the term `term` ask for `f`.
    fn ask(&mut self, term: &'static str, f: Option<Formulation>, n: usize) {
        let r = self.requests.entry(term).or_default();
        r.extend(std::iter::repeat_n(f, n));
    }
}

fn table_array(doc: &mut toml::Table, name: &str) -> R<Vec<toml::Value>> {
    match doc.remove(name) {
        None => Ok(Vec::new()),
        Some(toml::Value::Array(a)) => Ok(a),
        Some(_) => Err(Bad::new(
            name,
            format!("expected an array of tables: write [[{name}]]"),
        )),
    }
}

/// Removes this layer's tables from `doc`, appends the generated particles to its `[[particle]]`
/// array, and returns the springs and elements to attach after the build.
pub fn expand(doc: &mut toml::Value, file: &str) -> Result<Extras, InputError> {
    expand_tables(doc, file).map_err(|b| InputError::new(file, b.key, b.message))
}

/// The particles generated so far: how many the scene has (its own, then the generated ones),
/// the generated ones' tables, and the estimated bytes of their structures.
struct Generated {
    n_particles: usize,
    tables: Vec<toml::Value>,
    used: f64,
}

/// [`expand`], its errors without the file.
fn expand_tables(doc: &mut toml::Value, file: &str) -> R<Extras> {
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
        .map(|name| table_array(root, name).map(|a| (*name, a)))
        .collect::<R<_>>()?;
    if tables.iter().all(|(_, a)| a.is_empty()) {
        return Ok(extras);
    }
    let mut gen = Generated {
        n_particles: match root.get("particle") {
            Some(toml::Value::Array(a)) => a.len(),
            _ => 0,
        },
        tables: Vec::new(),
        used: 0.0,
    };
    let dir = std::path::Path::new(file)
        .parent()
        .map(|p| p.to_path_buf())
        .unwrap_or_default();
    for (name, entries) in tables {
        for (i, entry) in entries.into_iter().enumerate() {
            let key = format!("{name}[{i}]");
            match name {
                "chain" | "cloth" | "lattice" | "mesh" => {
                    generator(name, entry, &key, &dir, &mut gen, &mut extras)?
                }
                "area" => {
                    let (e, f) = area_table(entry, &key)?;
                    extras.area.push(e);
                    extras.ask("area", f, 1);
                }
                "volume" => {
                    let (e, f) = volume_table(entry, &key, dim)?;
                    extras.volume.push(e);
                    extras.ask("volume", f, 1);
                }
                _ => unreachable!("TABLES"),
            }
        }
    }
    check_elements(&extras, gen.n_particles)?;
    if !gen.tables.is_empty() {
        match root
            .entry("particle")
            .or_insert_with(|| toml::Value::Array(Vec::new()))
        {
            toml::Value::Array(a) => a.extend(gen.tables),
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

/// One generator table at `key`: built, its particles appended (pinned ones fixed, or moving at
/// `pin_velocity`), its springs and energies kept, re-indexed after the particles so far.
fn generator(
    name: &str,
    mut entry: toml::Value,
    key: &str,
    dir: &std::path::Path,
    gen: &mut Generated,
    extras: &mut Extras,
) -> R<()> {
    let dim = extras.dim;
    // `pin_velocity` (any generator): the pinned particles move at it instead
    let pin_velocity = match entry.as_table_mut().and_then(|t| t.remove("pin_velocity")) {
        None => None,
        Some(v) => {
            let pkey = format!("{key}.pin_velocity");
            let nums: Vec<f64> = typed(v, &pkey)?;
            Some(coords(&pkey, &nums, dim)?)
        }
    };
    generators::whole_sizes(name, &entry, key)?;
    let forms = generator_forms(name, &mut entry, key)?;
    let mut cx = GenContext {
        key,
        dim,
        dir,
        used: &mut gen.used,
    };
    let (structure, energies) = generators::generate(name, entry, &mut cx)?;
    if structure.dim != dim {
        return Err(Bad::new(
            key,
            format!("a {}D structure in a {dim}D scene", structure.dim),
        ));
    }
    let off = gen.n_particles;
    push_structure(&structure, off, pin_velocity, &mut gen.tables, extras);
    for kind in [SpringKind::Structural, SpringKind::Shear, SpringKind::Bend] {
        let n = structure.springs.iter().filter(|l| l.kind == kind).count();
        extras.ask(kind.name(), forms.springs[kind.index()], n);
    }
    attach_energies(&energies, &structure, off, extras, key)?;
    let n_tri = structure.triangles.len();
    if energies.stretch.is_some() {
        extras.ask("stretch", forms.stretch, 2 * n_tri);
    }
    if energies.shear.is_some() {
        extras.ask("cloth-shear", forms.shear, n_tri);
    }
    let n_bend = extras.cloth_bend.len() - extras.requests.get("cloth-bend").map_or(0, Vec::len);
    extras.ask("cloth-bend", forms.bend, n_bend);
    if energies.volume.is_some() {
        extras.ask("volume", forms.volume, structure.tetrahedra.len());
    }
    gen.n_particles += structure.n_particles();
    Ok(())
}

/// `[[area]]`: a triangle `a, b, c` with `ks`, `kd` >= 0 (indices checked once every particle is
/// known, in [`check_elements`]), and its own `formulation`.
fn area_table(mut entry: toml::Value, key: &str) -> R<(AreaElement, Option<Formulation>)> {
    let f = formulation::of(&formulation::take(&mut entry, key, true, &[])?, "");
    let t: AreaTable = typed(entry, key)?;
    Stiff { ks: t.ks, kd: t.kd }.check(key)?;
    Ok(((t.a, t.b, t.c, t.ks, t.kd, t.rest), f))
}

/// `[[volume]]`: a tetrahedron `a, b, c, d` (3D only) with `ks`, `kd` >= 0, and its own
/// `formulation`.
fn volume_table(mut entry: toml::Value, key: &str, dim: usize) -> R<(VolumeElement, Option<Formulation>)> {
    let f = formulation::of(&formulation::take(&mut entry, key, true, &[])?, "");
    let t: VolumeTable = typed(entry, key)?;
    Stiff { ks: t.ks, kd: t.kd }.check(key)?;
    if dim != 3 {
        return Err(Bad::new(key, "volume elements need dim = 3"));
    }
    Ok(((t.a, t.b, t.c, t.d, t.ks, t.kd, t.rest), f))
}

/// Index checks of the explicit elements, once every particle is known, and the area elements'
/// rest values.
fn check_elements(extras: &Extras, n_particles: usize) -> R<()> {
    for (i, e) in extras.area.iter().enumerate() {
        let key = format!("area[{i}]");
        distinct_particles(&[e.0, e.1, e.2], &["a", "b", "c"], n_particles, &key)?;
        if let Some(r) = e.5 {
            if !r.is_finite() || (extras.dim == 3 && r < 0.0) {
                return Err(Bad::new(
                    format!("{key}.rest"),
                    "must be a finite number (>= 0 in 3D)",
                ));
            }
        }
    }
    for (i, e) in extras.volume.iter().enumerate() {
        distinct_particles(
            &[e.0, e.1, e.2, e.3],
            &["a", "b", "c", "d"],
            n_particles,
            &format!("volume[{i}]"),
        )?;
    }
    Ok(())
}

/// The elements of the energies a generator table asked for (`energies`), on the structure `s`
/// placed at particle offset `off`; an error names the table `key`.
fn attach_energies(
    energies: &StructureEnergies,
    s: &Structure,
    off: usize,
    ex: &mut Extras,
    key: &str,
) -> R<()> {
    if let Some(st) = &energies.stretch {
        stretch_elements(st, s, off, ex, key)?;
    }
    if let Some(sh) = energies.shear {
        for (t, tri) in s.triangles.iter().enumerate() {
            let rest = ClothRest::new(tri.uv)
                .ok_or_else(|| Bad::new(key, format!("triangle {t}: degenerate rest (u, v)")))?;
            let v = [tri.v[0] + off, tri.v[1] + off, tri.v[2] + off];
            ex.cloth_shear.push(Element {
                cond: ClothShear::new(s.dim, v, rest),
                ks: sh.ks,
                kd: sh.kd,
            });
        }
    }
    if let Some(bd) = energies.bend {
        bend_elements(bd, s, off, ex, key)?;
    }
    if let Some(st) = energies.strain {
        strain_elements(st, s, off, ex, key)?;
    }
    if let Some(vol) = energies.volume {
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

/// The tetrahedral strain elements (lattice `strain_energy`): one on every tetrahedron, at rest
/// in the generated positions, with the table's strain limits (checked when the table was read).
fn strain_elements(
    st: generators::StrainTable,
    s: &Structure,
    off: usize,
    ex: &mut Extras,
    key: &str,
) -> R<()> {
    let key = format!("{key}.strain_energy");
    let pc: ParticleCoords = s.coords();
    let mut rest = [0.0; 12];
    for (n, t) in s.tetrahedra.iter().enumerate() {
        pc.gather_x(t, &s.x, &mut rest);
        let parts = [t[0] + off, t[1] + off, t[2] + off, t[3] + off];
        let e = TetElement::at_rest(parts, &rest, st.ks)
            .ok_or_else(|| Bad::new(&key, format!("tetrahedron {n}: degenerate rest shape")))?
            .with_limits(st.s_min, st.s_max);
        ex.strain.push(e);
    }
    Ok(())
}

/// The Baraff-Witkin stretch elements: two a triangle (the `u` and `v` axes).
fn stretch_elements(
    st: &generators::StretchTable,
    s: &Structure,
    off: usize,
    ex: &mut Extras,
    key: &str,
) -> R<()> {
    for (t, tri) in s.triangles.iter().enumerate() {
        let rest = ClothRest::new(tri.uv)
            .ok_or_else(|| Bad::new(key, format!("triangle {t}: degenerate rest (u, v)")))?;
        let v = [tri.v[0] + off, tri.v[1] + off, tri.v[2] + off];
        let b = [st.b_u, st.b_v];
        ex.stretch.push(Element {
            cond: ClothStretch::new(s.dim, v, rest, b, StretchAxes::U),
            ks: st.ks_u,
            kd: st.kd,
        });
        ex.stretch.push(Element {
            cond: ClothStretch::new(s.dim, v, rest, b, StretchAxes::V),
            ks: st.ks_v,
            kd: st.kd,
        });
    }
    Ok(())
}

/// The dihedral bend elements (3D only): one on every inner edge, a directed edge (e0 -> e1) of
/// one triangle with the opposite vertex p1 and the reversed edge (e1 -> e0) of its neighbour
/// with p2, in sorted order.
fn bend_elements(bd: Stiff, s: &Structure, off: usize, ex: &mut Extras, key: &str) -> R<()> {
    if s.dim != 3 {
        return Err(Bad::new(
            format!("{key}.bend_energy"),
            "the dihedral bend energy needs dim = 3",
        ));
    }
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
    Ok(())
}

/// The structure's positions placed at particle offset `off` of a zero-filled array (for the
/// `at_rest` constructors, which index global particles).
fn shifted(s: &Structure, off: usize) -> Vec<f64> {
    let pc: ParticleCoords = s.coords();
    let mut x = vec![0.0; pc.x(off + s.n_particles()).start];
    x[pc.x(off).start..].copy_from_slice(&s.x);
    x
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

/// The (name, count) of each term [`attach`] added, and the formulation requests of the terms
/// whose elements ask for one (by index in the system's forces, one an element).
pub type Attached = (Vec<(String, usize)>, Vec<(usize, Vec<Option<Formulation>>)>);

/// Adds the springs and elements of `extras` to `system` (rest values from the initial positions
/// `x` where a table gives none).
pub fn attach(mut extras: Extras, system: &mut System, x: &[f64]) -> Attached {
    let dim = extras.dim;
    let mut requests = std::mem::take(&mut extras.requests);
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
        if !extras.strain.is_empty() {
            terms.push(Box::new(TetStrain::new("tet-strain", extras.strain)));
        }
    }
    let counts = terms.iter().map(|t| (t.name().to_string(), t.len())).collect();
    let first = system.forces.len();
    let asked = terms
        .iter()
        .enumerate()
        .filter_map(|(i, t)| {
            let r = requests.remove(t.name())?;
            r.iter().any(Option::is_some).then_some((first + i, r))
        })
        .collect();
    system.forces.extend(terms);
    (counts, asked)
}
