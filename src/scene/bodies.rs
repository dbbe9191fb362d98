//! The rigid-body tables: `[[body]]`, `[rigid]`, and the `[[spring]]`s with a body point at an end
//! (`a = { body = 0, at = [...] }`). They are taken out of the document before the core checks
//! ([`extract`]) and attached to the built system after them ([`attach`]): the bodies' coordinates
//! follow the particles' in the layout, their masses `diag(m, m, m, J1, J2, J3)` follow in `Mass`,
//! and the terms body-gravity, gyroscopic, body-drag and body-spring are appended.
//!
//! Every error names the key at fault (`body[1].density`, `spring[3].a.at`).

use super::check::{above, index, positive, vector};
use super::raw::{join, type_name, typed, Bad, R};
use super::validate::CheckedScene;
use crate::rigid::gravity::BodyGravity;
use crate::rigid::gyroscopic::{Gyroscopic, GyroscopicTorque};
use crate::rigid::inertia::BodyShape;
use crate::rigid::point::Attach;
use crate::rigid::spring::{BodySprings, PointSpring};
use crate::rigid::{drag::BodyDrag, Body};
use crate::state::{rigid_body_omega, BodyKind, State};
use crate::system::System;
use nalgebra::{Quaternion, UnitQuaternion};
use serde::Deserialize;
use std::path::Path;
use toml::Value;

/// `[[body]]`
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBody {
    shape: String,
    size: Option<Vec<f64>>,
    radius: Option<f64>,
    length: Option<f64>,
    path: Option<String>,
    mass: Option<f64>,
    density: Option<f64>,
    x: Vec<f64>,
    q: Option<Vec<f64>>,
    angle: Option<f64>,
    v: Option<Vec<f64>>,
    omega: Option<Value>,
    inertia: Option<Value>,
    fixed: Option<bool>,
    drag: Option<f64>,
    angular_drag: Option<f64>,
}

/// `[rigid]`
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRigid {
    gyroscopic: Option<String>,
}

/// A `[[spring]]` with a body point at an end.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPointSpring {
    a: Value,
    b: Option<Value>,
    anchor: Option<Vec<f64>>,
    ks: f64,
    kd: Option<f64>,
    rest: Option<f64>,
}

/// The rigid-body tables of a scene, taken out of its document.
#[derive(Clone, Debug, Default)]
pub(crate) struct RigidTables {
    bodies: Vec<Value>,
    rigid: Option<Value>,
    /// (index among the `[[spring]]` tables, table)
    springs: Vec<(usize, Value)>,
    /// the scene file's folder (meshes are found relative to it)
    folder: std::path::PathBuf,
}

impl RigidTables {
    /// Whether the scene has rigid bodies.
    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty()
    }
}

fn is_body_point(v: Option<&Value>) -> bool {
    matches!(v, Some(Value::Table(_)))
}

/// Takes `[[body]]`, `[rigid]` and the body-point springs out of `doc`.
pub(crate) fn extract(doc: &mut Value, file: &str) -> R<RigidTables> {
    let mut out = RigidTables {
        folder: Path::new(file)
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default(),
        ..Default::default()
    };
    let Some(t) = doc.as_table_mut() else {
        return Ok(out);
    };
    match t.remove("body") {
        None => {}
        Some(Value::Array(a)) => out.bodies = a,
        Some(v) => {
            return Err(Bad::new(
                "body",
                format!("expected an array of tables ([[body]]), found {}", type_name(&v)),
            ))
        }
    }
    out.rigid = t.remove("rigid");
    if let Some(Value::Array(springs)) = t.get_mut("spring") {
        let all = std::mem::take(springs);
        for (i, s) in all.into_iter().enumerate() {
            let tab = s.as_table();
            if tab.is_some_and(|t| is_body_point(t.get("a")) || is_body_point(t.get("b"))) {
                out.springs.push((i, s));
            } else {
                springs.push(s);
            }
        }
        if springs.is_empty() {
            t.remove("spring");
        }
    }
    if out.bodies.is_empty() && !out.springs.is_empty() {
        let (i, _) = out.springs[0];
        return Err(Bad::new(
            format!("spring[{i}]"),
            "names a body point, but the scene has no [[body]]",
        ));
    }
    Ok(out)
}

/// A checked body, before it is attached.
struct BodySpec {
    body: Body,
    x: [f64; 3],
    q: UnitQuaternion<f64>,
    angle: f64,
    v: [f64; 3],
    omega: [f64; 3],
    fixed: bool,
    drag: f64,
    angular_drag: f64,
}

fn shape(r: &RawBody, path: &str, dim: usize, folder: &Path) -> R<BodyShape> {
    let need = |key: &str, v: Option<f64>| -> R<f64> {
        let k = join(path, key);
        positive(
            &k,
            v.ok_or_else(|| {
                Bad::new(
                    k.clone(),
                    format!("missing (required by shape = \"{}\")", r.shape),
                )
            })?,
        )
    };
    let size = |n: usize| -> R<Vec<f64>> {
        let k = join(path, "size");
        let s = r.size.as_ref().ok_or_else(|| {
            Bad::new(
                k.clone(),
                format!("missing (required by shape = \"{}\")", r.shape),
            )
        })?;
        let a = vector(&k, s, n)?;
        for c in &a[..n] {
            positive(&k, *c)?;
        }
        Ok(a[..n].to_vec())
    };
    let shapes: &[&str] = if dim == 3 {
        &["box", "sphere", "cylinder", "capsule", "mesh"]
    } else {
        &["rectangle", "disk"]
    };
    Ok(match (r.shape.as_str(), dim) {
        ("box", 3) => {
            let s = size(3)?;
            BodyShape::Box {
                size: [s[0], s[1], s[2]],
            }
        }
        ("sphere", 3) => BodyShape::Sphere {
            radius: need("radius", r.radius)?,
        },
        ("cylinder", 3) => BodyShape::Cylinder {
            radius: need("radius", r.radius)?,
            length: need("length", r.length)?,
        },
        ("capsule", 3) => BodyShape::Capsule {
            radius: need("radius", r.radius)?,
            length: need("length", r.length)?,
        },
        ("mesh", 3) => mesh(r, path, folder)?,
        ("rectangle", 2) => {
            let s = size(2)?;
            BodyShape::Rectangle { size: [s[0], s[1]] }
        }
        ("disk", 2) => BodyShape::Disk {
            radius: need("radius", r.radius)?,
        },
        (s, _) => {
            let list = shapes
                .iter()
                .map(|s| format!("\"{s}\""))
                .collect::<Vec<_>>()
                .join(", ");
            return Err(Bad::new(
                join(path, "shape"),
                format!("unknown shape \"{s}\" in {dim}D (expected one of {list})"),
            ));
        }
    })
}

fn mesh(r: &RawBody, path: &str, folder: &Path) -> R<BodyShape> {
    let key = join(path, "path");
    let p = r
        .path
        .as_ref()
        .ok_or_else(|| Bad::new(key.clone(), "missing (required by shape = \"mesh\")"))?;
    let full = folder.join(p);
    let s = crate::generate::obj::read_obj(&full, &Default::default())
        .map_err(|e| Bad::new(key.clone(), e.to_string()))?;
    let vertices = s.x.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let triangles = s.triangles.iter().map(|t| t.v).collect();
    let shape = BodyShape::Mesh { vertices, triangles };
    shape.volume().map_err(|e| Bad::new(key, e.to_string()))?;
    Ok(shape)
}

/// A number, or an array of `n` numbers (`omega` and `inertia`; 2D: one number).
fn numbers(v: &Value, key: &str, n: usize) -> R<[f64; 3]> {
    let list: Vec<f64> = match v {
        Value::Integer(i) => vec![*i as f64],
        Value::Float(f) => vec![*f],
        other => Vec::<f64>::deserialize(other.clone())
            .map_err(|_| Bad::new(key, format!("expected {n} numbers, found {}", type_name(other))))?,
    };
    vector(key, &list, n)
}

fn body(v: &Value, path: &str, index: usize, dim: usize, folder: &Path) -> R<BodySpec> {
    let r: RawBody = typed(v.clone(), path)?;
    let shape = shape(&r, path, dim, folder)?;
    let vol = shape
        .volume()
        .map_err(|e| Bad::new(join(path, "shape"), e.to_string()))?;
    let mass = match (r.mass, r.density) {
        (Some(m), None) => above(&join(path, "mass"), m, 0.0, "kg")?,
        (None, Some(d)) => {
            above(
                &join(path, "density"),
                d,
                0.0,
                if dim == 3 { "kg/m^3" } else { "kg/m^2" },
            )? * vol
        }
        _ => return Err(Bad::new(path, "give either `mass` or `density`, exactly one")),
    };
    let mut props = shape
        .mass_properties(mass)
        .map_err(|e| Bad::new(join(path, "shape"), e.to_string()))?;
    if let Some(i) = &r.inertia {
        let key = join(path, "inertia");
        let m = numbers(i, &key, if dim == 3 { 3 } else { 1 })?;
        for c in &m[..if dim == 3 { 3 } else { 1 }] {
            positive(&key, *c)?;
        }
        props.moments = if dim == 3 { m } else { [0.0, 0.0, m[0]] };
    }
    let x = vector(&join(path, "x"), &r.x, dim)?;
    let v = match &r.v {
        Some(v) => vector(&join(path, "v"), v, dim)?,
        None => [0.0; 3],
    };
    let q = match (&r.q, dim) {
        (Some(q), 3) => {
            let key = join(path, "q");
            if q.len() != 4 || q.iter().any(|c| !c.is_finite()) || q.iter().all(|c| *c == 0.0) {
                return Err(Bad::new(
                    key,
                    "expected 4 finite numbers (w, x, y, z), not all zero",
                ));
            }
            UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
        }
        (Some(_), _) => return Err(Bad::new(join(path, "q"), "2D bodies take `angle` (rad), not `q`")),
        (None, _) => UnitQuaternion::identity(),
    };
    if r.angle.is_some() && dim == 3 {
        return Err(Bad::new(
            join(path, "angle"),
            "3D bodies take `q` (w, x, y, z), not `angle`",
        ));
    }
    let angle = super::check::finite(&join(path, "angle"), r.angle.unwrap_or(0.0))?;
    let omega = match &r.omega {
        Some(w) => numbers(w, &join(path, "omega"), if dim == 3 { 3 } else { 1 })?,
        None => [0.0; 3],
    };
    let omega = if dim == 3 { omega } else { [0.0, 0.0, omega[0]] };
    let nonneg = |k: &str, x: Option<f64>| -> R<f64> {
        super::check::at_least(&join(path, k), x.unwrap_or(0.0), 0.0, "")
    };
    let (drag, angular_drag) = (nonneg("drag", r.drag)?, nonneg("angular_drag", r.angular_drag)?);
    let fixed = r.fixed.unwrap_or(false);
    Ok(BodySpec {
        body: Body { index, shape, props },
        x,
        q,
        angle,
        v,
        omega,
        fixed,
        drag,
        angular_drag,
    })
}

/// One end of a body-point spring.
pub(crate) fn end(v: &Value, key: &str, n_particles: usize, bodies: &[Body], dim: usize) -> R<Attach> {
    match v {
        Value::Integer(i) if *i >= 0 => Ok(Attach::Particle(index(key, *i as usize, n_particles)?)),
        Value::Table(t) => {
            for k in t.keys() {
                if k != "body" && k != "at" {
                    return Err(Bad::new(
                        format!("{key}.{k}"),
                        "unknown key (expected one of `body`, `at`)",
                    ));
                }
            }
            let b = match t.get("body") {
                Some(Value::Integer(i)) if *i >= 0 && (*i as usize) < bodies.len() => *i as usize,
                Some(Value::Integer(i)) => {
                    return Err(Bad::new(
                        format!("{key}.body"),
                        format!(
                            "body {i} does not exist (the scene has {}, numbered from 0)",
                            bodies.len()
                        ),
                    ))
                }
                Some(o) => {
                    return Err(Bad::new(
                        format!("{key}.body"),
                        format!("expected a body index, found {}", type_name(o)),
                    ))
                }
                None => return Err(Bad::new(format!("{key}.body"), "missing (required)")),
            };
            let at = match t.get("at") {
                None => [0.0; 3],
                Some(a) => {
                    let list = Vec::<f64>::deserialize(a.clone())
                        .map_err(|_| Bad::new(format!("{key}.at"), "expected an array of numbers"))?;
                    vector(&format!("{key}.at"), &list, dim)?
                }
            };
            // `at` is in the shape's axes from the centre of mass: into the principal axes
            let p = bodies[b].props.axes.inverse() * nalgebra::Vector3::from(at);
            Ok(Attach::Body {
                body: bodies[b].index,
                at: [p.x, p.y, p.z],
            })
        }
        other => Err(Bad::new(
            key,
            format!(
                "expected a particle index or a body point {{ body = i, at = [...] }}, found {}",
                type_name(other)
            ),
        )),
    }
}

fn spring(
    v: &Value,
    path: &str,
    spec: &CheckedScene,
    bodies: &[Body],
    sys: &System,
    state: &State,
) -> R<PointSpring> {
    let r: RawPointSpring = typed(v.clone(), path)?;
    let (n, dim) = (spec.particles.len(), spec.dim);
    let a = end(&r.a, &join(path, "a"), n, bodies, dim)?;
    let b = match (&r.b, &r.anchor) {
        (Some(b), None) => end(b, &join(path, "b"), n, bodies, dim)?,
        (None, Some(p)) => Attach::Anchor(vector(&join(path, "anchor"), p, dim)?),
        _ => return Err(Bad::new(path, "give either `b` or `anchor`, exactly one")),
    };
    if a == b {
        return Err(Bad::new(join(path, "b"), "must differ from `a`"));
    }
    let ks = super::check::at_least(&join(path, "ks"), r.ks, 0.0, "N/m")?;
    let kd = super::check::at_least(&join(path, "kd"), r.kd.unwrap_or(0.0), 0.0, "N s/m")?;
    let mut s = PointSpring {
        a,
        b,
        ks,
        kd,
        rest: 0.0,
    };
    s.rest = match r.rest {
        Some(l) => super::check::at_least(&join(path, "rest"), l, 0.0, "m")?,
        None => {
            let pa = crate::rigid::point::PointState::eval(&sys.layout, &s.a, &state.x, &state.v);
            let pb = crate::rigid::point::PointState::eval(&sys.layout, &s.b, &state.x, &state.v);
            (0..3).map(|k| (pa.p[k] - pb.p[k]).powi(2)).sum::<f64>().sqrt()
        }
    };
    Ok(s)
}

/// Each term's name and count, as `stiffbench check` lists them.
type TermCounts = Vec<(String, usize)>;

/// Appends the bodies of `tables` to `sys` and `state` and their terms to `sys.forces`; returns
/// the bodies and the terms' (name, count) for `stiffbench check`.
pub(crate) fn attach(
    tables: RigidTables,
    spec: &CheckedScene,
    sys: &mut System,
    state: &mut State,
) -> R<(Vec<Body>, TermCounts)> {
    let dim = spec.dim;
    let mut specs = Vec::new();
    for (i, v) in tables.bodies.iter().enumerate() {
        let index = sys.layout.n_bodies() + i;
        specs.push(body(v, &format!("body[{i}]"), index, dim, &tables.folder)?);
    }
    let gyro = match &tables.rigid {
        None => Gyroscopic::default(),
        Some(v) => {
            let r: RawRigid = typed(v.clone(), "rigid")?;
            match r.gyroscopic.as_deref() {
                None => Gyroscopic::default(),
                Some(g) => Gyroscopic::parse(g).ok_or_else(|| {
                    Bad::new(
                        "rigid.gyroscopic",
                        format!(
                            "unknown \"{g}\" (expected one of {})",
                            super::validate::quoted_list(&Gyroscopic::NAMES, ", ")
                        ),
                    )
                })?,
            }
        }
    };
    let (mut grav, mut gyros, mut drags) = (Vec::new(), Vec::new(), Vec::new());
    for s in &specs {
        push_body(s, sys, state);
        let (xo, vo) = (
            sys.layout.positions(s.body.index).start,
            sys.layout.dofs(s.body.index).start,
        );
        if s.fixed {
            continue;
        }
        grav.push((xo, vo, s.body.props.mass));
        if dim == 3 && gyro != Gyroscopic::Off {
            gyros.push((vo + 3, s.body.props.moments));
        }
        if s.drag > 0.0 || s.angular_drag > 0.0 {
            let (l, a) = if dim == 3 { (3, 3) } else { (2, 1) };
            drags.push((vo, l, a, s.drag, s.angular_drag));
        }
    }
    let bodies: Vec<Body> = specs.into_iter().map(|s| s.body).collect();
    let mut terms: Vec<Box<dyn crate::model::Force>> = Vec::new();
    if let Some(g) = spec.gravity {
        terms.push(Box::new(BodyGravity::new(dim, g, grav)));
    }
    if !gyros.is_empty() {
        terms.push(Box::new(GyroscopicTorque::new(
            gyros,
            gyro == Gyroscopic::Implicit,
        )));
    }
    if !drags.is_empty() {
        terms.push(Box::new(BodyDrag::new(drags)));
    }
    let mut springs = Vec::new();
    for (i, v) in &tables.springs {
        springs.push(spring(v, &format!("spring[{i}]"), spec, &bodies, sys, state)?);
    }
    if !springs.is_empty() {
        terms.push(Box::new(BodySprings::new(&sys.layout, springs)));
    }
    let counts = terms.iter().map(|t| (t.name().to_string(), t.len())).collect();
    sys.forces.extend(terms);
    Ok((bodies, counts))
}

/// The body's coordinates, velocities and masses after the particles'.
fn push_body(s: &BodySpec, sys: &mut System, state: &mut State) {
    let b = sys.layout.push_rigid(s.fixed);
    debug_assert_eq!(b, s.body.index);
    let p = &s.body.props;
    let inv = |m: f64| if s.fixed { 0.0 } else { 1.0 / m };
    if sys.layout.kind(b) == BodyKind::Rigid2 {
        state.x.extend_from_slice(&[s.x[0], s.x[1], s.angle]);
        let v = if s.fixed {
            [0.0; 3]
        } else {
            [s.v[0], s.v[1], s.omega[2]]
        };
        state.v.extend_from_slice(&v);
        for m in [p.mass, p.mass, p.moments[2]] {
            sys.mass.m.push(m);
            sys.mass.inv_m.push(inv(m));
        }
        return;
    }
    let q = crate::rigid::body_orientation(&s.q, p);
    let qa = [q.w, q.i, q.j, q.k];
    state.x.extend_from_slice(&s.x);
    state.x.extend_from_slice(&qa);
    let w = rigid_body_omega(&qa, &s.omega);
    if s.fixed {
        state.v.extend_from_slice(&[0.0; 6]);
    } else {
        state.v.extend_from_slice(&s.v);
        state.v.extend_from_slice(&w);
    }
    for m in [p.mass, p.mass, p.mass, p.moments[0], p.moments[1], p.moments[2]] {
        sys.mass.m.push(m);
        sys.mass.inv_m.push(inv(m));
    }
}
