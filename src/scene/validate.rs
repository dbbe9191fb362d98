//! Range checks: from the typed tables of [`super::raw`] to a [`Spec`] whose every value is known
//! to be usable (finite, in range, vectors of `dim` numbers, indices that exist), with the defaults
//! filled in. Every error names the key at fault.

use super::raw::{
    join, kind_of, type_name, Bad, RawAttractor, RawBead, RawConstraints, RawContact, RawDistance,
    RawDivergence, RawDrag, RawIntegrator, RawLine, RawParticle, RawPin, RawPlane, RawScene, RawSlidePlane,
    RawSphere, RawSpring, RawVortex, RawWind, R,
};
use super::IntegratorSection;
use crate::constraint::distance::Distance;
use crate::constraint::pin::Pin;
use crate::constraint::slide::Slide;
use crate::constraint::sphere::Sphere;
use crate::constraint::{Hard, Method, Settings};
use crate::contact::{ContactMethod, ContactSettings, Limit, Obstacle, Penetration, Shape};
use crate::model::field::FieldKind;
use crate::model::spring::Damping;
use toml::Value;

/// A particle, checked.
#[derive(Clone, Debug)]
pub(crate) struct ParticleSpec {
    /// position (m), `dim` numbers then zeros
    pub x: [f64; 3],
    /// velocity (m/s); zero for a fixed particle, the prescribed one for a prescribed particle
    pub v: [f64; 3],
    /// mass (kg), > 0
    pub mass: f64,
    /// not moved by forces: fixed (at rest) or prescribed (at a constant velocity)
    pub fixed: bool,
}

/// The second end of a spring or distance constraint.
#[derive(Clone, Debug)]
pub(crate) enum End {
    Particle(usize),
    Anchor([f64; 3]),
}

/// A spring, checked, with its rest length resolved.
#[derive(Clone, Debug)]
pub(crate) struct SpringSpec {
    pub a: usize,
    pub end: End,
    /// N/m, >= 0
    pub ks: f64,
    /// N s/m, >= 0
    pub kd: f64,
    /// m, >= 0 (default: the initial length)
    pub rest: f64,
    /// what the damper acts on (default: along the spring)
    pub damping: Damping,
}

/// A field, checked.
#[derive(Clone, Debug)]
pub(crate) struct FieldSpec {
    pub kind: FieldKind,
    /// drag towards the field velocity (N s/m); zero for the attractor
    pub kd: f64,
}

/// A whole scene, checked, defaults filled in.
#[derive(Clone, Debug)]
pub(crate) struct Spec {
    pub dim: usize,
    /// present and non-zero, or `None`
    pub gravity: Option<[f64; 3]>,
    pub integrator: IntegratorSection,
    pub particles: Vec<ParticleSpec>,
    pub springs: Vec<SpringSpec>,
    /// the `kd` of each `[[drag]]` table
    pub drags: Vec<f64>,
    pub fields: Vec<FieldSpec>,
    /// hard constraints, built
    pub constraints: Vec<Hard>,
    /// the `[constraints]` table
    pub constraint_settings: Settings,
    /// distance limits (inequalities)
    pub limits: Vec<Limit>,
    /// obstacles: `[[plane]]` then `[[sphere]]` tables
    pub obstacles: Vec<Obstacle>,
    /// the `[contact]` table
    pub contact_settings: ContactSettings,
    pub divergence_energy_factor: Option<f64>,
}

fn finite(key: &str, x: f64) -> R<f64> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(Bad::new(key, format!("must be a finite number, found {x}")))
    }
}

fn unit(u: &str) -> String {
    if u.is_empty() {
        String::new()
    } else {
        format!(" {u}")
    }
}

/// `x >= lo`, finite.
/// `[[spring]] damping`: "along" (the default) or "isotropic".
fn spring_damping(path: &str, name: Option<&str>) -> R<Damping> {
    match name {
        None => Ok(Damping::default()),
        Some(n) => Damping::parse(n).ok_or_else(|| {
            Bad::new(
                join(path, "damping"),
                format!("unknown damping \"{n}\" (expected one of \"along\", \"isotropic\")"),
            )
        }),
    }
}

fn at_least(key: &str, x: f64, lo: f64, u: &str) -> R<f64> {
    finite(key, x)?;
    if x >= lo {
        Ok(x)
    } else {
        Err(Bad::new(key, format!("must be >= {lo}{}, found {x}", unit(u))))
    }
}

/// `x > lo`, finite.
fn above(key: &str, x: f64, lo: f64, u: &str) -> R<f64> {
    finite(key, x)?;
    if x > lo {
        Ok(x)
    } else {
        Err(Bad::new(key, format!("must be > {lo}{}, found {x}", unit(u))))
    }
}

/// Exactly `dim` finite numbers, padded with zeros to 3.
fn vector(key: &str, v: &[f64], dim: usize) -> R<[f64; 3]> {
    if v.len() != dim {
        return Err(Bad::new(
            key,
            format!("expected {dim} numbers (dim = {dim}), found {}", v.len()),
        ));
    }
    let mut out = [0.0; 3];
    for (k, &c) in v.iter().enumerate() {
        if !c.is_finite() {
            return Err(Bad::new(
                key,
                format!("component {k} must be a finite number, found {c}"),
            ));
        }
        out[k] = c;
    }
    Ok(out)
}

fn norm(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    norm(&[a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

/// A particle index that exists.
fn index(key: &str, i: usize, n: usize) -> R<usize> {
    if i < n {
        Ok(i)
    } else {
        Err(Bad::new(
            key,
            format!("particle {i} does not exist (the scene has {n}, numbered from 0)"),
        ))
    }
}

/// Particle `a` and either particle `b` (not `a`) or a fixed `anchor`: exactly one of the two.
fn ends(
    path: &str,
    a: usize,
    b: Option<usize>,
    anchor: Option<&Vec<f64>>,
    particles: &[ParticleSpec],
    dim: usize,
) -> R<(usize, End)> {
    let n = particles.len();
    let a = index(&join(path, "a"), a, n)?;
    let end = match (b, anchor) {
        (Some(_), Some(_)) => {
            return Err(Bad::new(
                path,
                "give either `b` (a particle) or `anchor` (a fixed point), not both",
            ))
        }
        (None, None) => {
            return Err(Bad::new(
                path,
                "needs `b` (a second particle) or `anchor` (a fixed point)",
            ))
        }
        (Some(b), None) => {
            let key = join(path, "b");
            let b = index(&key, b, n)?;
            if b == a {
                return Err(Bad::new(key, format!("must differ from `a` (both are {a})")));
            }
            End::Particle(b)
        }
        (None, Some(p)) => End::Anchor(vector(&join(path, "anchor"), p, dim)?),
    };
    Ok((a, end))
}

/// The initial distance between the two ends.
fn initial_length(a: usize, end: &End, particles: &[ParticleSpec]) -> f64 {
    match end {
        End::Particle(b) => distance(&particles[a].x, &particles[*b].x),
        End::Anchor(p) => distance(&particles[a].x, p),
    }
}

/// A number in [0, 1].
fn unit_interval(key: &str, x: f64) -> R<f64> {
    finite(key, x)?;
    if (0.0..=1.0).contains(&x) {
        Ok(x)
    } else {
        Err(Bad::new(key, format!("must be in [0, 1], found {x}")))
    }
}

/// A non-zero vector of `dim` numbers, normalised.
fn nonzero_unit(key: &str, v: &[f64], dim: usize) -> R<[f64; 3]> {
    let a = vector(key, v, dim)?;
    Ok(unit_vector(key, &a)?.0)
}

/// `a / |a|` and `|a|`, computed as `(a / m) / |a / m|` with `m = max |a_i|`, so that tiny or huge
/// vectors (a normal of `1e-320`, of `1e300`) normalize without underflow or overflow. Refused:
/// the zero vector ("must be non-zero"), and a vector of several non-zero components of which one
/// is a subnormal number so small (below 2.2e-312, fewer than 12 digits) that its direction is
/// not known accurately ("too small to normalize").
fn unit_vector(key: &str, a: &[f64; 3]) -> R<([f64; 3], f64)> {
    let m = a.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if m == 0.0 {
        return Err(Bad::new(key, "must be non-zero"));
    }
    let nonzero = a.iter().filter(|c| **c != 0.0).count();
    // a subnormal c = k 2^-1074 is known to 1/k: at least 1e12 for 12 digits
    let coarse = a.iter().any(|c| *c != 0.0 && c.abs() < 1e12 * f64::from_bits(1));
    if nonzero > 1 && coarse {
        return Err(Bad::new(
            key,
            format!("{a:?} is too small to normalize accurately (components below 2.2e-312 have fewer than 12 digits); scale it up"),
        ));
    }
    let s = [a[0] / m, a[1] / m, a[2] / m];
    let n = norm(&s);
    Ok(([s[0] / n, s[1] / n, s[2] / n], m * n))
}

fn element(path: &str, i: usize) -> String {
    format!("{path}[{i}]")
}

/// Checks every value of the scene document `doc` (overrides already applied).
pub(crate) fn validate(doc: &Value) -> R<Spec> {
    if let Some(t) = doc.as_table() {
        for key in [
            "particle",
            "spring",
            "drag",
            "field",
            "constraint",
            "plane",
            "sphere",
        ] {
            match t.get(key) {
                None | Some(Value::Array(_)) => {}
                Some(v) => {
                    return Err(Bad::new(
                        key,
                        format!("expected an array of tables ([[{key}]]), found {}", type_name(v)),
                    ))
                }
            }
        }
    }
    let raw = RawScene::from_value(doc, "")?;

    let dim = match raw.dim {
        None => 3,
        Some(d @ (2 | 3)) => d as usize,
        Some(d) => return Err(Bad::new("dim", format!("must be 2 or 3, found {d}"))),
    };

    let gravity = match &raw.gravity {
        None => None,
        Some(g) => {
            let g = vector("gravity", g, dim)?;
            if g.iter().any(|&c| c != 0.0) {
                Some(g)
            } else {
                None
            }
        }
    };

    let integrator = match &raw.integrator {
        None => IntegratorSection::default(),
        Some(v) => {
            let r = RawIntegrator::from_value(v, "integrator")?;
            if let Some(name) = &r.name {
                if crate::integrate::info(name).is_none() {
                    let known: Vec<&str> = crate::integrate::INTEGRATORS.iter().map(|i| i.name).collect();
                    return Err(Bad::new(
                        "integrator.name",
                        format!("unknown integrator \"{name}\" (known: {})", known.join(", ")),
                    ));
                }
            }
            IntegratorSection {
                name: r.name.clone(),
                dt: r.dt.map(|h| above("integrator.dt", h, 0.0, "s")).transpose()?,
                t_end: r
                    .t_end
                    .map(|t| above("integrator.t_end", t, 0.0, "s"))
                    .transpose()?,
                rtol: r.rtol.map(|t| above("integrator.rtol", t, 0.0, "")).transpose()?,
                atol: r.atol.map(|t| above("integrator.atol", t, 0.0, "")).transpose()?,
            }
        }
    };

    let mut particles = Vec::new();
    for (i, v) in raw.particle.iter().flatten().enumerate() {
        let path = element("particle", i);
        let r = RawParticle::from_value(v, &path)?;
        let x = vector(&join(&path, "x"), &r.x, dim)?;
        let vel = match &r.v {
            None => [0.0; 3],
            Some(v) => vector(&join(&path, "v"), v, dim)?,
        };
        let mass = above(&join(&path, "mass"), r.mass, 0.0, "kg")?;
        let fixed = r.fixed.unwrap_or(false);
        let v = match &r.prescribed_velocity {
            None if fixed => [0.0; 3],
            None => vel,
            Some(pv) => {
                let key = join(&path, "prescribed_velocity");
                if fixed {
                    return Err(Bad::new(
                        &key,
                        "a particle is either fixed (at rest) or prescribed (moving at a constant velocity), not both",
                    ));
                }
                if r.v.is_some() {
                    return Err(Bad::new(
                        &key,
                        "give the velocity once: `prescribed_velocity` is also the initial velocity (drop `v`)",
                    ));
                }
                vector(&key, pv, dim)?
            }
        };
        particles.push(ParticleSpec {
            x,
            v,
            mass,
            fixed: fixed || r.prescribed_velocity.is_some(),
        });
    }
    if particles.is_empty() {
        return Err(Bad::new(
            "particle",
            "the scene has no particles: add at least one [[particle]] table",
        ));
    }

    let mut springs = Vec::new();
    for (i, v) in raw.spring.iter().flatten().enumerate() {
        let path = element("spring", i);
        let r = RawSpring::from_value(v, &path)?;
        let (a, end) = ends(&path, r.a, r.b, r.anchor.as_ref(), &particles, dim)?;
        let ks = at_least(&join(&path, "ks"), r.ks, 0.0, "N/m")?;
        let kd = at_least(&join(&path, "kd"), r.kd.unwrap_or(0.0), 0.0, "N s/m")?;
        let rest = match r.rest {
            Some(l) => at_least(&join(&path, "rest"), l, 0.0, "m")?,
            None => initial_length(a, &end, &particles),
        };
        let damping = spring_damping(&path, r.damping.as_deref())?;
        springs.push(SpringSpec {
            a,
            end,
            ks,
            kd,
            rest,
            damping,
        });
    }

    let mut drags = Vec::new();
    for (i, v) in raw.drag.iter().flatten().enumerate() {
        let path = element("drag", i);
        let r = RawDrag::from_value(v, &path)?;
        drags.push(at_least(&join(&path, "kd"), r.kd, 0.0, "N s/m")?);
    }

    let mut fields = Vec::new();
    for (i, v) in raw.field.iter().flatten().enumerate() {
        let path = element("field", i);
        let key = |k: &str| join(&path, k);
        let spec = match kind_of(v, &path, &["wind", "vortex", "attractor"])? {
            "wind" => {
                let r = RawWind::from_value(v, &path)?;
                FieldSpec {
                    kind: FieldKind::Wind {
                        velocity: vector(&key("velocity"), &r.velocity, dim)?,
                        gust: at_least(&key("gust"), r.gust.unwrap_or(0.0), 0.0, "")?,
                        frequency: at_least(&key("frequency"), r.frequency.unwrap_or(0.0), 0.0, "Hz")?,
                    },
                    kd: at_least(&key("kd"), r.kd, 0.0, "N s/m")?,
                }
            }
            "vortex" => {
                let r = RawVortex::from_value(v, &path)?;
                let centre = vector(&key("centre"), &r.centre, dim)?;
                let axis = match (dim, &r.axis) {
                    (2, Some(_)) => {
                        return Err(Bad::new(
                            key("axis"),
                            "only for dim = 3 (in 2D the axis is out of the plane)",
                        ))
                    }
                    // 2D: out of the plane; 3D default: vertical
                    (_, None) => [0.0, 0.0, 1.0],
                    (_, Some(a)) => {
                        let a = vector(&key("axis"), a, dim)?;
                        unit_vector(&key("axis"), &a)?.0
                    }
                };
                FieldSpec {
                    kind: FieldKind::Vortex {
                        centre,
                        axis,
                        strength: finite(&key("strength"), r.strength)?,
                        core: above(&key("core"), r.core, 0.0, "m")?,
                    },
                    kd: at_least(&key("kd"), r.kd, 0.0, "N s/m")?,
                }
            }
            _ => {
                let r = RawAttractor::from_value(v, &path)?;
                FieldSpec {
                    kind: FieldKind::Attractor {
                        centre: vector(&key("centre"), &r.centre, dim)?,
                        strength: finite(&key("strength"), r.strength)?,
                        eps: above(&key("eps"), r.eps, 0.0, "m")?,
                    },
                    kd: 0.0,
                }
            }
        };
        fields.push(spec);
    }

    let mut constraints = Vec::new();
    let mut limits = Vec::new();
    for (i, v) in raw.constraint.iter().flatten().enumerate() {
        let path = element("constraint", i);
        let key = |k: &str| join(&path, k);
        let kind = kind_of(
            v,
            &path,
            &["distance", "circle", "sphere", "line", "plane", "pin"],
        )?;
        let moving = |a: usize, key_a: &str| -> R<()> {
            if particles[a].fixed {
                Err(Bad::new(
                    key_a,
                    format!("particle {a} is fixed: a constraint on it alone cannot move it"),
                ))
            } else {
                Ok(())
            }
        };
        // an omitted point defaults to the particle's initial position
        let point = |p: &Option<Vec<f64>>, a: usize| -> R<[f64; 3]> {
            match p {
                Some(p) => vector(&key("point"), p, dim),
                None => Ok(particles[a].x),
            }
        };
        match kind {
            "distance" => {
                let r = RawDistance::from_value(v, &path)?;
                let (a, end) = ends(&path, r.a, r.b, r.anchor.as_ref(), &particles, dim)?;
                let all_fixed = particles[a].fixed
                    && (matches!(end, End::Anchor(_))
                        || matches!(end, End::Particle(b) if particles[b].fixed));
                if all_fixed {
                    return Err(Bad::new(
                        path.clone(),
                        "every particle of the constraint is fixed",
                    ));
                }
                let limit = r.min.is_some() || r.max.is_some();
                if limit {
                    if r.length.is_some() {
                        return Err(Bad::new(
                            key("length"),
                            "give either `length` (a rigid rod) or `min`/`max` (limits), not both",
                        ));
                    }
                    let min = r.min.map(|m| at_least(&key("min"), m, 0.0, "m")).transpose()?;
                    let max = r.max.map(|m| above(&key("max"), m, 0.0, "m")).transpose()?;
                    if let (Some(lo), Some(hi)) = (min, max) {
                        if lo > hi {
                            return Err(Bad::new(
                                key("max"),
                                format!("must be >= min ({lo} m), found {hi}"),
                            ));
                        }
                    }
                    let restitution = unit_interval(&key("restitution"), r.restitution.unwrap_or(0.0))?;
                    let (parts, n_parts, anchor) = match end {
                        End::Particle(b) => ([a, b], 2, [0.0; 3]),
                        End::Anchor(p) => ([a, a], 1, p),
                    };
                    limits.push(Limit {
                        parts,
                        n_parts,
                        anchor,
                        min,
                        max,
                        restitution,
                    });
                    continue;
                }
                if r.restitution.is_some() {
                    return Err(Bad::new(key("restitution"), "only for limits (`min`/`max`)"));
                }
                let length = match r.length {
                    Some(l) => above(&key("length"), l, 0.0, "m")?,
                    None => {
                        let l = initial_length(a, &end, &particles);
                        if l == 0.0 {
                            return Err(Bad::new(
                                key("length"),
                                "the initial distance is zero: give a `length` > 0",
                            ));
                        }
                        l
                    }
                };
                constraints.push(Hard::Distance(match end {
                    End::Particle(b) => Distance::between(dim, a, b, length),
                    End::Anchor(p) => Distance::anchored(dim, a, &p[..dim], length),
                }));
            }
            "circle" | "sphere" => {
                let r = RawBead::from_value(v, &path)?;
                let a = index(&key("a"), r.a, particles.len())?;
                moving(a, &key("a"))?;
                let centre = vector(&key("centre"), &r.centre, dim)?;
                let radius = match r.radius {
                    Some(x) => above(&key("radius"), x, 0.0, "m")?,
                    None => {
                        let l = distance(&particles[a].x, &centre);
                        if l == 0.0 {
                            return Err(Bad::new(
                                key("radius"),
                                "the particle is at the centre: give a `radius` > 0",
                            ));
                        }
                        l
                    }
                };
                let axis = match (&r.axis, kind, dim) {
                    (None, "circle", 3) => {
                        return Err(Bad::new(
                            key("axis"),
                            "missing (required for a circle in 3D: the normal of its plane)",
                        ))
                    }
                    (Some(_), "sphere", _) => {
                        return Err(Bad::new(key("axis"), "only for kind = \"circle\""))
                    }
                    (Some(_), _, 2) => {
                        return Err(Bad::new(
                            key("axis"),
                            "only for dim = 3 (in 2D the circle is in the plane)",
                        ))
                    }
                    (Some(ax), _, _) => Some(nonzero_unit(&key("axis"), ax, dim)?),
                    (None, _, _) => None,
                };
                constraints.push(Hard::Sphere(if kind == "circle" {
                    Sphere::circle(dim, a, &centre[..dim], radius, axis)
                } else {
                    Sphere::sphere(dim, a, &centre[..dim], radius)
                }));
            }
            "line" => {
                let r = RawLine::from_value(v, &path)?;
                let a = index(&key("a"), r.a, particles.len())?;
                moving(a, &key("a"))?;
                let p = point(&r.point, a)?;
                let dir = nonzero_unit(&key("direction"), &r.direction, dim)?;
                constraints.push(Hard::Slide(Slide::line(dim, a, &p[..dim], dir)));
            }
            "plane" => {
                let r = RawSlidePlane::from_value(v, &path)?;
                let a = index(&key("a"), r.a, particles.len())?;
                moving(a, &key("a"))?;
                let p = point(&r.point, a)?;
                let n = nonzero_unit(&key("normal"), &r.normal, dim)?;
                constraints.push(Hard::Slide(Slide::plane(dim, a, &p[..dim], n)));
            }
            _ => {
                let r = RawPin::from_value(v, &path)?;
                let a = index(&key("a"), r.a, particles.len())?;
                moving(a, &key("a"))?;
                let p = point(&r.point, a)?;
                constraints.push(Hard::Pin(Pin::new(dim, a, &p[..dim])));
            }
        }
    }

    let mut constraint_settings = Settings::default();
    if let Some(v) = &raw.constraints {
        let r = RawConstraints::from_value(v, "constraints")?;
        if let Some(m) = &r.method {
            constraint_settings.method = Method::from_name(m).ok_or_else(|| {
                Bad::new("constraints.method", format!("unknown method \"{m}\" (expected one of \"auto\", \"multipliers\", \"projection\", \"penalty\", \"kkt\")"))
            })?;
        }
        if let Some(x) = r.ks {
            constraint_settings.ks = at_least("constraints.ks", x, 0.0, "1/s^2")?;
        }
        if let Some(x) = r.kd {
            constraint_settings.kd = at_least("constraints.kd", x, 0.0, "1/s")?;
        }
        if let Some(x) = r.penalty_ks {
            constraint_settings.penalty_ks = above("constraints.penalty_ks", x, 0.0, "N/m")?;
        }
        if let Some(x) = r.penalty_kd {
            constraint_settings.penalty_kd = at_least("constraints.penalty_kd", x, 0.0, "N s/m")?;
        }
        if let Some(x) = r.tol {
            constraint_settings.tol = above("constraints.tol", x, 0.0, "")?;
        }
        if let Some(n) = r.max_iter {
            if n < 1 {
                return Err(Bad::new(
                    "constraints.max_iter",
                    format!("must be >= 1, found {n}"),
                ));
            }
            constraint_settings.max_iter = n as usize;
        }
    }

    let mut obstacles = Vec::new();
    for (i, v) in raw.plane.iter().flatten().enumerate() {
        let path = element("plane", i);
        let r = RawPlane::from_value(v, &path)?;
        let normal = vector(&join(&path, "normal"), &r.normal, dim)?;
        let (normal, n) = unit_vector(&join(&path, "normal"), &normal)?;
        let offset = finite(&join(&path, "offset"), r.offset.unwrap_or(0.0))? / n;
        if !offset.is_finite() {
            return Err(Bad::new(
                join(&path, "offset"),
                format!(
                    "offset / |normal| = {} / {n:e} overflows: scale the normal up",
                    r.offset.unwrap_or(0.0)
                ),
            ));
        }
        let restitution = unit_interval(&join(&path, "restitution"), r.restitution.unwrap_or(0.0))?;
        let friction = at_least(&join(&path, "friction"), r.friction.unwrap_or(0.0), 0.0, "")?;
        obstacles.push(Obstacle {
            shape: Shape::Plane {
                normal,
                // `normal . x >= offset` with the given normal; scale the offset with the normal
                offset,
            },
            restitution,
            friction,
        });
    }
    for (i, v) in raw.sphere.iter().flatten().enumerate() {
        let path = element("sphere", i);
        let r = RawSphere::from_value(v, &path)?;
        obstacles.push(Obstacle {
            shape: Shape::Sphere {
                centre: vector(&join(&path, "centre"), &r.centre, dim)?,
                radius: above(&join(&path, "radius"), r.radius, 0.0, "m")?,
                inside: r.inside.unwrap_or(false),
            },
            restitution: unit_interval(&join(&path, "restitution"), r.restitution.unwrap_or(0.0))?,
            friction: at_least(&join(&path, "friction"), r.friction.unwrap_or(0.0), 0.0, "")?,
        });
    }

    let mut contact_settings = ContactSettings::default();
    if let Some(v) = &raw.contact {
        let r = RawContact::from_value(v, "contact")?;
        if let Some(m) = &r.method {
            contact_settings.method = ContactMethod::from_name(m).ok_or_else(|| {
                Bad::new(
                    "contact.method",
                    format!("unknown method \"{m}\" (expected \"qp\" or \"simple\")"),
                )
            })?;
        }
        if let Some(p) = &r.penetration {
            contact_settings.penetration = match p.as_str() {
                "push" => Penetration::Push,
                "interpolate" => Penetration::Interpolate,
                _ => {
                    return Err(Bad::new(
                        "contact.penetration",
                        format!("unknown \"{p}\" (expected \"push\" or \"interpolate\")"),
                    ))
                }
            };
        }
        if let Some(x) = r.margin {
            contact_settings.margin = at_least("contact.margin", x, 0.0, "m")?;
        }
    }

    let divergence_energy_factor = match &raw.divergence {
        None => None,
        Some(v) => {
            let r = RawDivergence::from_value(v, "divergence")?;
            r.energy_factor
                .map(|f| above("divergence.energy_factor", f, 1.0, ""))
                .transpose()?
        }
    };

    Ok(Spec {
        dim,
        gravity,
        integrator,
        particles,
        springs,
        drags,
        fields,
        constraints,
        constraint_settings,
        limits,
        obstacles,
        contact_settings,
        divergence_energy_factor,
    })
}
