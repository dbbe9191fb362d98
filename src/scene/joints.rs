//! The joint tables: `[[joint]]` (ball, hinge, fixed) and the `[[constraint]]`s with a body point
//! at an end (`a = { body = 0, at = [...] }`: kinds `distance` and `pin`). Like the body-point
//! springs ([`super::bodies`]) they are taken out of the document before the core checks
//! ([`extract`]) and attached after the bodies ([`attach`]): their rows join the system's
//! [`crate::constraint::ConstraintSet`] as body rows, and under `--constraints penalty` they are
//! also the stiff term "joint-penalty".
//!
//! Every error names the key at fault (`joint[2].axis`, `constraint[0].a.body`).

use super::bodies::end;
use super::check::{above, vector};
use super::raw::{join, type_name, typed, Bad, R};
use super::validate::CheckedScene;
use crate::constraint::Method;
use crate::contact::body_limit::HingeLimit;
use crate::contact::ContactMethod;
use crate::rigid::joint::ball::Ball;
use crate::rigid::joint::distance::PointDistance;
use crate::rigid::joint::hinge::Hinge;
use crate::rigid::joint::penalty::JointPenalty;
use crate::rigid::joint::{fixed::fixed, fixed::fixed2, BodyRow};
use crate::rigid::point::{Attach, PointState};
use crate::rigid::Body;
use crate::state::State;
use crate::system::System;
use serde::Deserialize;
use toml::Value;

/// `[[joint]]`
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJoint {
    kind: String,
    a: Value,
    b: Option<Value>,
    anchor: Option<Vec<f64>>,
    axis: Option<Vec<f64>>,
    min: Option<f64>,
    max: Option<f64>,
}

/// A `[[constraint]]` with a body point at an end.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPointConstraint {
    kind: String,
    a: Value,
    b: Option<Value>,
    anchor: Option<Vec<f64>>,
    length: Option<f64>,
    point: Option<Vec<f64>>,
}

/// The joint tables of a scene, taken out of its document.
#[derive(Clone, Debug, Default)]
pub(crate) struct JointTables {
    joints: Vec<Value>,
    /// (index among the `[[constraint]]` tables, table)
    constraints: Vec<(usize, Value)>,
}

impl JointTables {
    /// Whether the scene has joints or body-point constraints.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty() && self.constraints.is_empty()
    }
}

fn is_body_point(v: Option<&Value>) -> bool {
    matches!(v, Some(Value::Table(_)))
}

/// Takes `[[joint]]` and the body-point constraints out of `doc`.
pub(crate) fn extract(doc: &mut Value) -> R<JointTables> {
    let mut out = JointTables::default();
    let Some(t) = doc.as_table_mut() else {
        return Ok(out);
    };
    match t.remove("joint") {
        None => {}
        Some(Value::Array(a)) => out.joints = a,
        Some(v) => {
            return Err(Bad::new(
                "joint",
                format!("expected an array of tables ([[joint]]), found {}", type_name(&v)),
            ))
        }
    }
    if let Some(Value::Array(list)) = t.get_mut("constraint") {
        let all = std::mem::take(list);
        for (i, c) in all.into_iter().enumerate() {
            let tab = c.as_table();
            if tab.is_some_and(|t| is_body_point(t.get("a")) || is_body_point(t.get("b"))) {
                out.constraints.push((i, c));
            } else {
                list.push(c);
            }
        }
        if list.is_empty() {
            t.remove("constraint");
        }
    }
    Ok(out)
}

/// The scene's parts a joint reads.
struct Cx<'a> {
    spec: &'a CheckedScene,
    bodies: &'a [Body],
    sys: &'a System,
    state: &'a State,
}

impl Cx<'_> {
    fn end(&self, v: &Value, key: &str) -> R<Attach> {
        end(v, key, self.spec.particles.len(), self.bodies, self.spec.dim)
    }
    /// `b`, or the fixed point `anchor`: exactly one.
    fn other(&self, path: &str, b: &Option<Value>, anchor: &Option<Vec<f64>>) -> R<Attach> {
        match (b, anchor) {
            (Some(b), None) => self.end(b, &join(path, "b")),
            (None, Some(p)) => Ok(Attach::Anchor(vector(&join(path, "anchor"), p, self.spec.dim)?)),
            _ => Err(Bad::new(path, "give either `b` or `anchor`, exactly one")),
        }
    }
    fn point(&self, at: &Attach) -> [f64; 3] {
        PointState::eval(&self.sys.layout, at, &self.state.x, &self.state.v).p
    }
    /// A body end (hinge and fixed joints turn bodies, not particles).
    fn turning(&self, at: &Attach, key: &str) -> R<()> {
        match at {
            Attach::Particle(_) => Err(Bad::new(
                key,
                "a particle does not turn: hinge and fixed joints take body points ({ body = i, at = [...] }) or an anchor",
            )),
            _ => Ok(()),
        }
    }
}

/// One `[[joint]]` as row elements.
fn joint(v: &Value, path: &str, cx: &Cx, limits: &mut Vec<HingeLimit>) -> R<Vec<BodyRow>> {
    let r: RawJoint = typed(v.clone(), path)?;
    let a = cx.end(&r.a, &join(path, "a"))?;
    let b = cx.other(path, &r.b, &r.anchor)?;
    if a == b {
        return Err(Bad::new(join(path, "b"), "must differ from `a`"));
    }
    if matches!(a, Attach::Anchor(_)) {
        return Err(Bad::new(join(path, "a"), "must be a body point or a particle"));
    }
    let dim = cx.spec.dim;
    let kinds = ["ball", "hinge", "fixed"];
    if !kinds.contains(&r.kind.as_str()) {
        return Err(Bad::new(
            join(path, "kind"),
            format!(
                "unknown joint kind \"{}\" (expected one of \"ball\", \"hinge\", \"fixed\")",
                r.kind
            ),
        ));
    }
    if r.kind != "hinge" {
        for (key, val) in [
            ("axis", r.axis.is_some()),
            ("min", r.min.is_some()),
            ("max", r.max.is_some()),
        ] {
            if val {
                return Err(Bad::new(join(path, key), "only for hinge joints"));
            }
        }
    }
    let (pa, pb) = (cx.point(&a), cx.point(&b));
    let gap = (0..3).map(|k| (pa[k] - pb[k]).powi(2)).sum::<f64>().sqrt();
    if gap > 1e-6 {
        let key = join(path, if r.b.is_some() { "b" } else { "anchor" });
        return Err(Bad::new(
            key,
            format!(
                "the joint's two points are {gap:.3e} m apart at the start ({pa:?} and {pb:?}): they must coincide"
            ),
        ));
    }
    if r.kind == "ball" {
        return Ok(vec![BodyRow::Ball(Ball { a, b, dim })]);
    }
    if dim == 2 {
        return planar(&r, path, cx, a, b);
    }
    if dim != 3 {
        return Err(Bad::new(
            join(path, "kind"),
            format!(
                "\"{}\" joints are 3D (in 2D a \"ball\" joint is the hinge)",
                r.kind
            ),
        ));
    }
    cx.turning(&a, &join(path, "a"))?;
    cx.turning(&b, &join(path, "b"))?;
    let layout = &cx.sys.layout;
    if r.kind == "fixed" {
        return Ok(fixed(layout, a, b, &cx.state.x));
    }
    let key = join(path, "axis");
    let axis = r
        .axis
        .as_ref()
        .ok_or_else(|| Bad::new(key.clone(), "missing (required by kind = \"hinge\")"))?;
    let axis = vector(&key, axis, 3)?;
    let n = axis.iter().map(|c| c * c).sum::<f64>().sqrt();
    if n < 1e-12 {
        return Err(Bad::new(key, "must not be zero"));
    }
    angle_limits(path, r.min, r.max, cx)?;
    let h = Hinge::new(layout, a, b, axis.map(|c| c / n), &cx.state.x);
    if r.min.is_some() || r.max.is_some() {
        limits.push(HingeLimit {
            hinge: h.clone(),
            min: r.min,
            max: r.max,
        });
    }
    Ok(h.rows())
}

/// A 2D hinge (the ball rows: the planar hinge; no `axis`, no limits) or a 2D fixed joint
/// (ball + the relative angle, [`crate::rigid::joint::angle2`]).
fn planar(r: &RawJoint, path: &str, cx: &Cx, a: Attach, b: Attach) -> R<Vec<BodyRow>> {
    for (key, set) in [
        ("axis", r.axis.is_some()),
        ("min", r.min.is_some()),
        ("max", r.max.is_some()),
    ] {
        if set {
            let why = if key == "axis" {
                "not a key in 2D (the hinge axis is the plane's normal)"
            } else {
                "hinge limits are 3D only (not built in 2D)"
            };
            return Err(Bad::new(join(path, key), why));
        }
    }
    if r.kind == "hinge" {
        return Ok(vec![BodyRow::Ball(Ball { a, b, dim: 2 })]);
    }
    cx.turning(&a, &join(path, "a"))?;
    cx.turning(&b, &join(path, "b"))?;
    Ok(fixed2(&cx.sys.layout, a, b, &cx.state.x))
}

/// A hinge's `min`/`max` (rad): finite, within `(-pi, pi)` (the angle wraps there), around the
/// start's angle 0, `min < max`; the QP contact method only.
fn angle_limits(path: &str, min: Option<f64>, max: Option<f64>, cx: &Cx) -> R<()> {
    let pi = std::f64::consts::PI;
    for (key, val, sign) in [("min", min, -1.0), ("max", max, 1.0)] {
        let Some(x) = val else { continue };
        let key = join(path, key);
        if !x.is_finite() || x.abs() >= pi {
            return Err(Bad::new(
                key,
                format!("must be finite and within (-pi, pi) rad (the hinge angle wraps at +-pi), found {x}"),
            ));
        }
        if sign * x < 0.0 {
            return Err(Bad::new(
                key,
                format!("{x} rad excludes the start: the hinge angle is 0 there (min <= 0 <= max)"),
            ));
        }
        if cx.spec.contact_settings.method != ContactMethod::Qp {
            return Err(Bad::new(key, "hinge limits need [contact] method = \"qp\""));
        }
    }
    if let (Some(lo), Some(hi)) = (min, max) {
        if lo >= hi {
            return Err(Bad::new(
                join(path, "max"),
                format!("must be greater than `min` ({lo})"),
            ));
        }
    }
    Ok(())
}

/// One body-point `[[constraint]]` (kinds `distance` and `pin`).
fn point_constraint(v: &Value, path: &str, cx: &Cx) -> R<BodyRow> {
    let r: RawPointConstraint = typed(v.clone(), path)?;
    let a = cx.end(&r.a, &join(path, "a"))?;
    let dim = cx.spec.dim;
    match r.kind.as_str() {
        "distance" => {
            if r.point.is_some() {
                return Err(Bad::new(join(path, "point"), "only for kind = \"pin\""));
            }
            let b = cx.other(path, &r.b, &r.anchor)?;
            if a == b {
                return Err(Bad::new(join(path, "b"), "must differ from `a`"));
            }
            let length = match r.length {
                Some(l) => above(&join(path, "length"), l, 0.0, "m")?,
                None => {
                    let (pa, pb) = (cx.point(&a), cx.point(&b));
                    let l = (0..3).map(|k| (pa[k] - pb[k]).powi(2)).sum::<f64>().sqrt();
                    if l == 0.0 {
                        return Err(Bad::new(
                            join(path, "length"),
                            "the initial distance is zero: give a `length` > 0",
                        ));
                    }
                    l
                }
            };
            Ok(BodyRow::Distance(PointDistance { a, b, length }))
        }
        "pin" => {
            for (k, set) in [
                ("b", r.b.is_some()),
                ("anchor", r.anchor.is_some()),
                ("length", r.length.is_some()),
            ] {
                if set {
                    return Err(Bad::new(
                        join(path, k),
                        "not a key of kind = \"pin\" (it takes `point`)",
                    ));
                }
            }
            let p = match &r.point {
                Some(p) => vector(&join(path, "point"), p, dim)?,
                None => cx.point(&a),
            };
            Ok(BodyRow::Ball(Ball {
                a,
                b: Attach::Anchor(p),
                dim,
            }))
        }
        k => Err(Bad::new(
            join(path, "kind"),
            format!("\"{k}\" does not take body points (only \"distance\" and \"pin\" do)"),
        )),
    }
}

/// Builds the tables' rows and adds them to `sys` (and, under penalty, the term
/// "joint-penalty"); returns the terms' (name, count) for `stiffbench check`.
pub(crate) fn attach(
    tables: JointTables,
    spec: &CheckedScene,
    bodies: &[Body],
    sys: &mut System,
    state: &State,
) -> R<Vec<(String, usize)>> {
    if bodies.is_empty() {
        let key = match (tables.joints.is_empty(), tables.constraints.first()) {
            (false, _) => "joint".to_string(),
            (true, Some((i, _))) => format!("constraint[{i}]"),
            (true, None) => return Ok(Vec::new()),
        };
        return Err(Bad::new(key, "names a body point, but the scene has no [[body]]"));
    }
    let cx = Cx {
        spec,
        bodies,
        sys,
        state,
    };
    let mut rows = Vec::new();
    let mut add = |path: String, new: Vec<BodyRow>| -> R<()> {
        if new.iter().all(|r| r.all_fixed(&cx.sys.layout)) {
            return Err(Bad::new(
                path,
                "joins only fixed bodies and anchors: it cannot move anything",
            ));
        }
        rows.extend(new);
        Ok(())
    };
    let mut limits = Vec::new();
    for (i, v) in tables.joints.iter().enumerate() {
        let path = format!("joint[{i}]");
        add(path.clone(), joint(v, &path, &cx, &mut limits)?)?;
    }
    for (i, v) in &tables.constraints {
        let path = format!("constraint[{i}]");
        add(path.clone(), vec![point_constraint(v, &path, &cx)?])?;
    }
    let mut terms = Vec::new();
    let settings = spec.constraint_settings;
    if settings.method == Method::Penalty && !rows.is_empty() {
        let p = JointPenalty::new(
            &sys.layout,
            rows.clone(),
            settings.penalty_ks,
            settings.penalty_kd,
        );
        terms.push(("joint-penalty".to_string(), p.len()));
        sys.forces.push(Box::new(p));
    }
    sys.contacts.bodies.hinge_limits.extend(limits);
    let set = std::mem::take(&mut sys.constraints);
    sys.constraints = set.with_bodies(&sys.layout, rows);
    Ok(terms)
}
