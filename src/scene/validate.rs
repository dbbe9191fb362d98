//! Range checks: from the typed tables of [`super::raw`] to a [`CheckedScene`] whose every value
//! is known to be usable (finite, in range, vectors of `dim` numbers, indices that exist), with the
//! defaults filled in. Every error names the key at fault.
//!
//! [`validate`] reads the tables in a fixed order (the first error wins): the top level, `dim`,
//! `gravity`, `[integrator]`, `[[particle]]`, `[[spring]]`, `[[drag]]`, `[[field]]`, then
//! `[[constraint]]` and `[constraints]` ([`super::constraints`]), `[[plane]]`, `[[sphere]]`,
//! `[contact]`, `[divergence]`; one function per table.

use super::check::{above, at_least, element, finite, index, unit_interval, unit_vector, vector};
use super::raw::{
    join, kind_of, type_name, Bad, RawAttractor, RawContact, RawDivergence, RawDrag, RawIntegrator,
    RawParticle, RawPlane, RawScene, RawSphere, RawSpring, RawVortex, RawWind, R,
};
use super::IntegratorSection;
use crate::constraint::{Hard, Settings};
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
    /// its own formulation, when given (else `[integrator] formulation`)
    pub formulation: Option<crate::model::Formulation>,
}

/// A field, checked.
#[derive(Clone, Debug)]
pub(crate) struct FieldSpec {
    pub kind: FieldKind,
    /// drag towards the field velocity (N s/m); zero for the attractor
    pub kd: f64,
}

/// A whole scene, checked, defaults filled in: what [`super::build`] turns into a system.
#[derive(Clone, Debug)]
pub(crate) struct CheckedScene {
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

/// `[[spring]] damping`: "along" (the default) or "isotropic".
fn spring_damping(path: &str, name: Option<&str>) -> R<Damping> {
    match name {
        None => Ok(Damping::default()),
        Some(n) => Damping::parse(n).ok_or_else(|| {
            Bad::new(
                join(path, "damping"),
                format!(
                    "unknown damping \"{n}\" (expected one of {})",
                    quoted_list(&Damping::NAMES, ", ")
                ),
            )
        }),
    }
}

/// `"a", "b", "c"` (joined by `sep`), for the messages that list a library enum's names.
pub(crate) fn quoted_list(names: &[&str], sep: &str) -> String {
    names
        .iter()
        .map(|n| format!("\"{n}\""))
        .collect::<Vec<_>>()
        .join(sep)
}

/// Particle `a` and either particle `b` (not `a`) or a fixed `anchor`: exactly one of the two.
pub(crate) fn ends(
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
pub(crate) fn initial_length(a: usize, end: &End, particles: &[ParticleSpec]) -> f64 {
    match end {
        End::Particle(b) => super::check::distance(&particles[a].x, &particles[*b].x),
        End::Anchor(p) => super::check::distance(&particles[a].x, p),
    }
}

/// Checks every value of the scene document `doc` (overrides already applied).
#[allow(dead_code)] // the entry point of scenes without rigid bodies (`validate_with` in scene::from_value)
pub(crate) fn validate(doc: &Value) -> R<CheckedScene> {
    validate_with(doc, false)
}

/// [`validate`], accepting a scene without particles when it has rigid bodies (`bodies`).
pub(crate) fn validate_with(doc: &Value, bodies: bool) -> R<CheckedScene> {
    arrays_of_tables(doc)?;
    let raw = RawScene::from_value(doc, "")?;
    let dim = dimension(raw.dim)?;
    let gravity = gravity(raw.gravity.as_deref(), dim)?;
    let integrator = integrator(raw.integrator.as_ref())?;
    let emitters = raw.emitter.as_ref().is_some_and(|e| !e.is_empty());
    let particles = particles(raw.particle.as_deref(), dim, emitters || bodies)?;
    let springs = springs(raw.spring.as_deref(), &particles, dim)?;
    let drags = drags(raw.drag.as_deref())?;
    let fields = fields(raw.field.as_deref(), dim)?;
    let (constraints, limits) = super::constraints::constraints(raw.constraint.as_deref(), &particles, dim)?;
    let constraint_settings = super::constraints::settings(raw.constraints.as_ref())?;
    let mut obstacles = planes(raw.plane.as_deref(), dim)?;
    obstacles.extend(spheres(raw.sphere.as_deref(), dim)?);
    let contact_settings = contact(raw.contact.as_ref())?;
    let divergence_energy_factor = divergence(raw.divergence.as_ref())?;
    Ok(CheckedScene {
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

/// The tables of `[[...]]` arrays must be arrays (checked before the typed read, for a clearer
/// message than serde's).
fn arrays_of_tables(doc: &Value) -> R<()> {
    let Some(t) = doc.as_table() else {
        return Ok(());
    };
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
    Ok(())
}

/// `dim`: 2 or 3 (default 3).
fn dimension(dim: Option<i64>) -> R<usize> {
    match dim {
        None => Ok(3),
        Some(d @ (2 | 3)) => Ok(d as usize),
        Some(d) => Err(Bad::new("dim", format!("must be 2 or 3, found {d}"))),
    }
}

/// `gravity`: `dim` numbers; all zero is no gravity.
fn gravity(g: Option<&[f64]>, dim: usize) -> R<Option<[f64; 3]>> {
    let Some(g) = g else {
        return Ok(None);
    };
    let g = vector("gravity", g, dim)?;
    Ok(g.iter().any(|&c| c != 0.0).then_some(g))
}

/// The integrator named `name` exists: the one place scene files check an integrator name.
fn integrator_name(name: &str) -> R<()> {
    use crate::integrate::IntegratorKind;
    if IntegratorKind::from_name(name).is_some() {
        return Ok(());
    }
    Err(Bad::new(
        "integrator.name",
        format!(
            "unknown integrator \"{name}\" (known: {})",
            IntegratorKind::names()
        ),
    ))
}

/// `[integrator]`: a known name; `dt`, `t_end`, `rtol`, `atol` > 0.
fn integrator(v: Option<&Value>) -> R<IntegratorSection> {
    let Some(v) = v else {
        return Ok(IntegratorSection::default());
    };
    let r = RawIntegrator::from_value(v, "integrator")?;
    if let Some(name) = &r.name {
        integrator_name(name)?;
    }
    let positive = |key: &str, x: Option<f64>, u: &str| x.map(|x| above(key, x, 0.0, u)).transpose();
    Ok(IntegratorSection {
        name: r.name.clone(),
        dt: positive("integrator.dt", r.dt, "s")?,
        t_end: positive("integrator.t_end", r.t_end, "s")?,
        rtol: positive("integrator.rtol", r.rtol, "")?,
        atol: positive("integrator.atol", r.atol, "")?,
        formulation: super::formulation::parse("integrator.formulation", r.formulation.as_deref())?,
        pbd: pbd_settings(&r)?,
    })
}

/// `iterations`, `substeps` (1 ..= MAX_COUNT), `variant`, `relaxation` in (0, 2), `chebyshev`
/// in (0, 1) of `[integrator]`.
fn pbd_settings(r: &RawIntegrator) -> R<crate::integrate::pbd::PbdSettings> {
    use crate::integrate::pbd::{PbdSettings, Variant, MAX_COUNT};
    let mut s = PbdSettings::default();
    let count = |key: &str, n: Option<usize>, default: usize| -> R<usize> {
        match n {
            None => Ok(default),
            Some(n) if (1..=MAX_COUNT).contains(&n) => Ok(n),
            Some(n) => Err(Bad::new(
                key,
                format!("must be between 1 and {MAX_COUNT}, found {n}"),
            )),
        }
    };
    s.iterations = count("integrator.iterations", r.iterations, s.iterations)?;
    s.substeps = count("integrator.substeps", r.substeps, s.substeps)?;
    if let Some(v) = &r.variant {
        let names: Vec<&str> = Variant::ALL.iter().map(|v| v.name()).collect();
        s.variant = Variant::from_name(v).ok_or_else(|| {
            Bad::new(
                "integrator.variant",
                format!("unknown variant \"{v}\" (expected one of {})", names.join(", ")),
            )
        })?;
    }
    let open = |key: &str, x: f64, hi: f64| -> R<f64> {
        if x.is_finite() && x > 0.0 && x < hi {
            Ok(x)
        } else {
            Err(Bad::new(key, format!("must be in (0, {hi}), found {x}")))
        }
    };
    if let Some(w) = r.relaxation {
        s.relaxation = open("integrator.relaxation", w, 2.0)?;
    }
    s.chebyshev = r
        .chebyshev
        .map(|c| open("integrator.chebyshev", c, 1.0))
        .transpose()?;
    Ok(s)
}

/// `[[particle]]`: at least one, unless the scene has emitters or rigid bodies (`others`).
fn particles(tables: Option<&[Value]>, dim: usize, others: bool) -> R<Vec<ParticleSpec>> {
    let particles = tables
        .unwrap_or_default()
        .iter()
        .enumerate()
        .map(|(i, v)| particle(v, &element("particle", i), dim))
        .collect::<R<Vec<_>>>()?;
    if particles.is_empty() && !others {
        return Err(Bad::new(
            "particle",
            "the scene has no particles: add at least one [[particle]] table",
        ));
    }
    Ok(particles)
}

/// One `[[particle]]` at `path`: free, fixed (at rest) or prescribed (a constant velocity).
fn particle(v: &Value, path: &str, dim: usize) -> R<ParticleSpec> {
    let r = RawParticle::from_value(v, path)?;
    let x = vector(&join(path, "x"), &r.x, dim)?;
    let vel = match &r.v {
        None => [0.0; 3],
        Some(v) => vector(&join(path, "v"), v, dim)?,
    };
    let mass = above(&join(path, "mass"), r.mass, 0.0, "kg")?;
    let fixed = r.fixed.unwrap_or(false);
    let v = match &r.prescribed_velocity {
        None if fixed => [0.0; 3],
        None => vel,
        Some(pv) => {
            let key = join(path, "prescribed_velocity");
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
    Ok(ParticleSpec {
        x,
        v,
        mass,
        fixed: fixed || r.prescribed_velocity.is_some(),
    })
}

/// `[[spring]]`: two ends, `ks`, `kd`, `rest` >= 0 (rest defaults to the initial length).
fn springs(tables: Option<&[Value]>, particles: &[ParticleSpec], dim: usize) -> R<Vec<SpringSpec>> {
    let mut springs = Vec::new();
    for (i, v) in tables.unwrap_or_default().iter().enumerate() {
        let path = element("spring", i);
        let r = RawSpring::from_value(v, &path)?;
        let (a, end) = ends(&path, r.a, r.b, r.anchor.as_ref(), particles, dim)?;
        // ks = inf: the rigid limit (compliance 0), checked against the formulation later
        let ks = if r.ks == f64::INFINITY {
            r.ks
        } else {
            at_least(&join(&path, "ks"), r.ks, 0.0, "N/m")?
        };
        let formulation = super::formulation::parse(&join(&path, "formulation"), r.formulation.as_deref())?;
        let kd = at_least(&join(&path, "kd"), r.kd.unwrap_or(0.0), 0.0, "N s/m")?;
        let rest = match r.rest {
            Some(l) => at_least(&join(&path, "rest"), l, 0.0, "m")?,
            None => initial_length(a, &end, particles),
        };
        let damping = spring_damping(&path, r.damping.as_deref())?;
        springs.push(SpringSpec {
            a,
            end,
            ks,
            kd,
            rest,
            damping,
            formulation,
        });
    }
    Ok(springs)
}

/// `[[drag]]`: `kd` >= 0 each.
fn drags(tables: Option<&[Value]>) -> R<Vec<f64>> {
    let mut drags = Vec::new();
    for (i, v) in tables.unwrap_or_default().iter().enumerate() {
        let path = element("drag", i);
        let r = RawDrag::from_value(v, &path)?;
        drags.push(at_least(&join(&path, "kd"), r.kd, 0.0, "N s/m")?);
    }
    Ok(drags)
}

/// `[[field]]`: wind, vortex or attractor.
fn fields(tables: Option<&[Value]>, dim: usize) -> R<Vec<FieldSpec>> {
    let mut fields = Vec::new();
    for (i, v) in tables.unwrap_or_default().iter().enumerate() {
        let path = element("field", i);
        let spec = match kind_of(v, &path, &["wind", "vortex", "attractor"])? {
            "wind" => wind(v, &path, dim)?,
            "vortex" => vortex(v, &path, dim)?,
            _ => attractor(v, &path, dim)?,
        };
        fields.push(spec);
    }
    Ok(fields)
}

/// `[[field]] kind = "wind"`.
fn wind(v: &Value, path: &str, dim: usize) -> R<FieldSpec> {
    let key = |k: &str| join(path, k);
    let r = RawWind::from_value(v, path)?;
    Ok(FieldSpec {
        kind: FieldKind::Wind {
            velocity: vector(&key("velocity"), &r.velocity, dim)?,
            gust: at_least(&key("gust"), r.gust.unwrap_or(0.0), 0.0, "")?,
            frequency: at_least(&key("frequency"), r.frequency.unwrap_or(0.0), 0.0, "Hz")?,
        },
        kd: at_least(&key("kd"), r.kd, 0.0, "N s/m")?,
    })
}

/// `[[field]] kind = "vortex"`: the axis only in 3D (default vertical).
fn vortex(v: &Value, path: &str, dim: usize) -> R<FieldSpec> {
    let key = |k: &str| join(path, k);
    let r = RawVortex::from_value(v, path)?;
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
    Ok(FieldSpec {
        kind: FieldKind::Vortex {
            centre,
            axis,
            strength: finite(&key("strength"), r.strength)?,
            core: above(&key("core"), r.core, 0.0, "m")?,
        },
        kd: at_least(&key("kd"), r.kd, 0.0, "N s/m")?,
    })
}

/// `[[field]] kind = "attractor"`.
fn attractor(v: &Value, path: &str, dim: usize) -> R<FieldSpec> {
    let key = |k: &str| join(path, k);
    let r = RawAttractor::from_value(v, path)?;
    Ok(FieldSpec {
        kind: FieldKind::Attractor {
            centre: vector(&key("centre"), &r.centre, dim)?,
            strength: finite(&key("strength"), r.strength)?,
            eps: above(&key("eps"), r.eps, 0.0, "m")?,
        },
        kd: 0.0,
    })
}

/// `[[plane]]` obstacles: `normal . x >= offset`, the offset scaled with the normal.
fn planes(tables: Option<&[Value]>, dim: usize) -> R<Vec<Obstacle>> {
    let mut obstacles = Vec::new();
    for (i, v) in tables.unwrap_or_default().iter().enumerate() {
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
    Ok(obstacles)
}

/// `[[sphere]]` obstacles.
fn spheres(tables: Option<&[Value]>, dim: usize) -> R<Vec<Obstacle>> {
    let mut obstacles = Vec::new();
    for (i, v) in tables.unwrap_or_default().iter().enumerate() {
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
    Ok(obstacles)
}

/// The contact methods, by the names of [`ContactMethod`] (it has no list of its own).
const CONTACT_METHODS: [ContactMethod; 2] = [ContactMethod::Qp, ContactMethod::Simple];
/// The penetration responses, by the names of [`Penetration`] (it has no list of its own and
/// no `from_name`).
const PENETRATIONS: [Penetration; 2] = [Penetration::Push, Penetration::Interpolate];

/// `[contact]`: `method`, `penetration`, `margin` >= 0.
fn contact(v: Option<&Value>) -> R<ContactSettings> {
    let mut settings = ContactSettings::default();
    let Some(v) = v else {
        return Ok(settings);
    };
    let r = RawContact::from_value(v, "contact")?;
    if let Some(m) = &r.method {
        settings.method = ContactMethod::from_name(m).ok_or_else(|| {
            let names = CONTACT_METHODS.map(ContactMethod::name);
            Bad::new(
                "contact.method",
                format!(
                    "unknown method \"{m}\" (expected {})",
                    quoted_list(&names, " or ")
                ),
            )
        })?;
    }
    if let Some(p) = &r.penetration {
        settings.penetration = PENETRATIONS.into_iter().find(|q| q.name() == p).ok_or_else(|| {
            let names = PENETRATIONS.map(Penetration::name);
            Bad::new(
                "contact.penetration",
                format!("unknown \"{p}\" (expected {})", quoted_list(&names, " or ")),
            )
        })?;
    }
    if let Some(x) = r.margin {
        settings.margin = at_least("contact.margin", x, 0.0, "m")?;
    }
    Ok(settings)
}

/// `[divergence]`: `energy_factor` > 1.
fn divergence(v: Option<&Value>) -> R<Option<f64>> {
    let Some(v) = v else {
        return Ok(None);
    };
    let r = RawDivergence::from_value(v, "divergence")?;
    r.energy_factor
        .map(|f| above("divergence.energy_factor", f, 1.0, ""))
        .transpose()
}
