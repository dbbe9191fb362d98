//! Range checks of the hard constraints: the `[[constraint]]` tables (one function per kind:
//! distance rods and limits, circle and sphere beads, lines, planes, pins) and the
//! `[constraints]` settings. Part of [`super::validate`]; every error names the key at fault.

use super::check::{above, at_least, distance, element, index, nonzero_unit, unit_interval, vector};
use super::raw::{
    join, kind_of, Bad, RawBead, RawConstraints, RawDistance, RawLine, RawPin, RawSlidePlane, R,
};
use super::validate::{ends, initial_length, quoted_list, End, ParticleSpec};
use crate::constraint::distance::Distance;
use crate::constraint::pin::Pin;
use crate::constraint::slide::Slide;
use crate::constraint::sphere::Sphere;
use crate::constraint::{Hard, Method, Settings};
use crate::contact::Limit;
use toml::Value;

/// The constraint methods in the order the unknown-method message lists them (the library enum
/// [`Method`] has no list; the names are its own).
const METHODS: [Method; 5] = [
    Method::Auto,
    Method::Multipliers,
    Method::Projection,
    Method::Penalty,
    Method::Kkt,
];

/// What one `[[constraint]]` table is: a hard constraint, or a distance limit (an inequality the
/// contact stage keeps).
enum Checked {
    Hard(Hard),
    Limit(Limit),
}

/// The particles, the dimension and the key prefix of one `[[constraint]]` table.
struct ConstraintTable<'a> {
    particles: &'a [ParticleSpec],
    dim: usize,
    path: &'a str,
}

impl ConstraintTable<'_> {
    fn key(&self, k: &str) -> String {
        join(self.path, k)
    }

    /// Particle `a` of a one-particle constraint: it exists and it is not fixed.
    fn moving(&self, a: usize) -> R<usize> {
        let key_a = self.key("a");
        let a = index(&key_a, a, self.particles.len())?;
        if self.particles[a].fixed {
            Err(Bad::new(
                key_a,
                format!("particle {a} is fixed: a constraint on it alone cannot move it"),
            ))
        } else {
            Ok(a)
        }
    }

    /// `point`, or the particle's initial position when omitted.
    fn point(&self, p: &Option<Vec<f64>>, a: usize) -> R<[f64; 3]> {
        match p {
            Some(p) => vector(&self.key("point"), p, self.dim),
            None => Ok(self.particles[a].x),
        }
    }
}

/// `[[constraint]]`: the hard constraints, built, and the distance limits, in table order.
pub(crate) fn constraints(
    tables: Option<&[Value]>,
    particles: &[ParticleSpec],
    dim: usize,
) -> R<(Vec<Hard>, Vec<Limit>)> {
    let mut constraints = Vec::new();
    let mut limits = Vec::new();
    for (i, v) in tables.unwrap_or_default().iter().enumerate() {
        let path = element("constraint", i);
        let cx = ConstraintTable {
            particles,
            dim,
            path: &path,
        };
        let kind = kind_of(
            v,
            &path,
            &["distance", "circle", "sphere", "line", "plane", "pin"],
        )?;
        let checked = match kind {
            "distance" => distance_table(v, &cx)?,
            "circle" | "sphere" => Checked::Hard(bead(v, kind, &cx)?),
            "line" => Checked::Hard(line(v, &cx)?),
            "plane" => Checked::Hard(plane(v, &cx)?),
            _ => Checked::Hard(pin(v, &cx)?),
        };
        match checked {
            Checked::Hard(h) => constraints.push(h),
            Checked::Limit(l) => limits.push(l),
        }
    }
    Ok((constraints, limits))
}

/// `kind = "distance"`: a rigid rod (`length`, default the initial distance) or, with `min` /
/// `max`, a limit.
fn distance_table(v: &Value, cx: &ConstraintTable) -> R<Checked> {
    let (particles, dim) = (cx.particles, cx.dim);
    let r = RawDistance::from_value(v, cx.path)?;
    let (a, end) = ends(cx.path, r.a, r.b, r.anchor.as_ref(), particles, dim)?;
    let all_fixed = particles[a].fixed
        && (matches!(end, End::Anchor(_)) || matches!(end, End::Particle(b) if particles[b].fixed));
    if all_fixed {
        return Err(Bad::new(cx.path, "every particle of the constraint is fixed"));
    }
    if r.min.is_some() || r.max.is_some() {
        return limit(&r, a, end, cx).map(Checked::Limit);
    }
    if r.restitution.is_some() {
        return Err(Bad::new(cx.key("restitution"), "only for limits (`min`/`max`)"));
    }
    let length = match r.length {
        Some(l) => above(&cx.key("length"), l, 0.0, "m")?,
        None => {
            let l = initial_length(a, &end, particles);
            if l == 0.0 {
                return Err(Bad::new(
                    cx.key("length"),
                    "the initial distance is zero: give a `length` > 0",
                ));
            }
            l
        }
    };
    Ok(Checked::Hard(Hard::Distance(match end {
        End::Particle(b) => Distance::between(dim, a, b, length),
        End::Anchor(p) => Distance::anchored(dim, a, &p[..dim], length),
    })))
}

/// A distance limit: `min` >= 0, `max` > 0, `min <= max`, restitution in [0, 1].
fn limit(r: &RawDistance, a: usize, end: End, cx: &ConstraintTable) -> R<Limit> {
    if r.length.is_some() {
        return Err(Bad::new(
            cx.key("length"),
            "give either `length` (a rigid rod) or `min`/`max` (limits), not both",
        ));
    }
    let min = r.min.map(|m| at_least(&cx.key("min"), m, 0.0, "m")).transpose()?;
    let max = r.max.map(|m| above(&cx.key("max"), m, 0.0, "m")).transpose()?;
    if let (Some(lo), Some(hi)) = (min, max) {
        if lo > hi {
            return Err(Bad::new(
                cx.key("max"),
                format!("must be >= min ({lo} m), found {hi}"),
            ));
        }
    }
    let restitution = unit_interval(&cx.key("restitution"), r.restitution.unwrap_or(0.0))?;
    let (parts, n_parts, anchor) = match end {
        End::Particle(b) => ([a, b], 2, [0.0; 3]),
        End::Anchor(p) => ([a, a], 1, p),
    };
    Ok(Limit {
        parts,
        n_parts,
        anchor,
        min,
        max,
        restitution,
    })
}

/// `kind = "circle"` or `"sphere"`: a bead on a circle (3D: `axis` required) or a sphere; the
/// radius defaults to the initial distance from the centre.
fn bead(v: &Value, kind: &str, cx: &ConstraintTable) -> R<Hard> {
    let dim = cx.dim;
    let r = RawBead::from_value(v, cx.path)?;
    let a = cx.moving(r.a)?;
    let centre = vector(&cx.key("centre"), &r.centre, dim)?;
    let radius = match r.radius {
        Some(x) => above(&cx.key("radius"), x, 0.0, "m")?,
        None => {
            let l = distance(&cx.particles[a].x, &centre);
            if l == 0.0 {
                return Err(Bad::new(
                    cx.key("radius"),
                    "the particle is at the centre: give a `radius` > 0",
                ));
            }
            l
        }
    };
    let axis = match (&r.axis, kind, dim) {
        (None, "circle", 3) => {
            return Err(Bad::new(
                cx.key("axis"),
                "missing (required for a circle in 3D: the normal of its plane)",
            ))
        }
        (Some(_), "sphere", _) => return Err(Bad::new(cx.key("axis"), "only for kind = \"circle\"")),
        (Some(_), _, 2) => {
            return Err(Bad::new(
                cx.key("axis"),
                "only for dim = 3 (in 2D the circle is in the plane)",
            ))
        }
        (Some(ax), _, _) => Some(nonzero_unit(&cx.key("axis"), ax, dim)?),
        (None, _, _) => None,
    };
    Ok(Hard::Sphere(if kind == "circle" {
        Sphere::circle(dim, a, &centre[..dim], radius, axis)
    } else {
        Sphere::sphere(dim, a, &centre[..dim], radius)
    }))
}

/// `kind = "line"`: through `point` along `direction`.
fn line(v: &Value, cx: &ConstraintTable) -> R<Hard> {
    let r = RawLine::from_value(v, cx.path)?;
    let a = cx.moving(r.a)?;
    let p = cx.point(&r.point, a)?;
    let dir = nonzero_unit(&cx.key("direction"), &r.direction, cx.dim)?;
    Ok(Hard::Slide(Slide::line(cx.dim, a, &p[..cx.dim], dir)))
}

/// `kind = "plane"`: through `point` with `normal`.
fn plane(v: &Value, cx: &ConstraintTable) -> R<Hard> {
    let r = RawSlidePlane::from_value(v, cx.path)?;
    let a = cx.moving(r.a)?;
    let p = cx.point(&r.point, a)?;
    let n = nonzero_unit(&cx.key("normal"), &r.normal, cx.dim)?;
    Ok(Hard::Slide(Slide::plane(cx.dim, a, &p[..cx.dim], n)))
}

/// `kind = "pin"`: held at `point`.
fn pin(v: &Value, cx: &ConstraintTable) -> R<Hard> {
    let r = RawPin::from_value(v, cx.path)?;
    let a = cx.moving(r.a)?;
    let p = cx.point(&r.point, a)?;
    Ok(Hard::Pin(Pin::new(cx.dim, a, &p[..cx.dim])))
}

/// `[constraints]`: the method (by [`Method`]'s names) and its gains and tolerances.
pub(crate) fn settings(v: Option<&Value>) -> R<Settings> {
    let mut s = Settings::default();
    let Some(v) = v else {
        return Ok(s);
    };
    let r = RawConstraints::from_value(v, "constraints")?;
    if let Some(m) = &r.method {
        s.method = Method::from_name(m).ok_or_else(|| {
            let names = METHODS.map(Method::name);
            Bad::new(
                "constraints.method",
                format!(
                    "unknown method \"{m}\" (expected one of {})",
                    quoted_list(&names, ", ")
                ),
            )
        })?;
    }
    if let Some(x) = r.ks {
        s.ks = at_least("constraints.ks", x, 0.0, "1/s^2")?;
    }
    if let Some(x) = r.kd {
        s.kd = at_least("constraints.kd", x, 0.0, "1/s")?;
    }
    if let Some(x) = r.penalty_ks {
        s.penalty_ks = above("constraints.penalty_ks", x, 0.0, "N/m")?;
    }
    if let Some(x) = r.penalty_kd {
        s.penalty_kd = at_least("constraints.penalty_kd", x, 0.0, "N s/m")?;
    }
    if let Some(x) = r.tol {
        s.tol = above("constraints.tol", x, 0.0, "")?;
    }
    if let Some(n) = r.max_iter {
        if n < 1 {
            return Err(Bad::new(
                "constraints.max_iter",
                format!("must be >= 1, found {n}"),
            ));
        }
        s.max_iter = n as usize;
    }
    Ok(s)
}
