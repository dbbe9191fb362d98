//! `[[emitter]]` tables: read and checked before the core tables, their slots appended to the
//! particles after validation (so no spring, element or constraint can name a slot), and the
//! [`Population`] attached to the built system (docs/scene.md, "Emitters"; `crate::particles`).

use super::check::{above, at_least, element, non_negative, nonzero_unit, vector};
use super::raw::{typed, Bad, R};
use super::validate::{CheckedScene, ParticleSpec};
use crate::particles::{EmitterSpec, KillBox, Population, Region};
use crate::system::System;
use serde::Deserialize;
use std::sync::Arc;

/// The most slots a scene may have (all emitters together), whatever the memory: 1e8.
pub const MAX_SLOTS: usize = 100_000_000;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct KillBoxTable {
    min: Vec<f64>,
    max: Vec<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EmitterTable {
    rate: f64,
    start: Option<f64>,
    stop: Option<f64>,
    position: Vec<f64>,
    region: Option<String>,
    spread: Option<f64>,
    size: Option<Vec<f64>>,
    normal: Option<Vec<f64>>,
    velocity: Option<Vec<f64>>,
    velocity_spread: Option<f64>,
    mass: f64,
    lifetime: Option<f64>,
    lifetime_spread: Option<f64>,
    capacity: i64,
    seed: Option<i64>,
    kill_box: Option<KillBoxTable>,
}

/// Reads and checks the `[[emitter]]` tables of the scene document.
pub(super) fn take(doc: &toml::Value) -> R<Vec<EmitterSpec>> {
    let Some(root) = doc.as_table() else {
        return Ok(Vec::new());
    };
    let dim = match root.get("dim") {
        Some(toml::Value::Integer(d)) if *d == 2 || *d == 3 => *d as usize,
        _ => 3, // the core validation reports a bad dim
    };
    let entries = match root.get("emitter") {
        None => return Ok(Vec::new()),
        Some(toml::Value::Array(a)) => a.clone(),
        Some(_) => {
            return Err(Bad::new(
                "emitter",
                "expected an array of tables: write [[emitter]]",
            ))
        }
    };
    let mut out = Vec::with_capacity(entries.len().min(1024));
    let mut slots = 0usize;
    for (i, entry) in entries.into_iter().enumerate() {
        let key = element("emitter", i);
        let spec = emitter(typed::<EmitterTable>(entry, &key)?, dim, &key)?;
        slots = slots.saturating_add(spec.capacity);
        within_limits(slots, &format!("{key}.capacity"))?;
        out.push(spec);
    }
    Ok(out)
}

/// Refuses `slots` over [`MAX_SLOTS`] or the memory limit (the generators' estimate a particle).
fn within_limits(slots: usize, key: &str) -> R<()> {
    if slots > MAX_SLOTS {
        return Err(Bad::new(
            key,
            format!("the emitters' capacities add up to {slots} slots, over the limit of {MAX_SLOTS}"),
        ));
    }
    let size = crate::generate::Size {
        particles: slots,
        springs: 0,
        triangles: 0,
        tetrahedra: 0,
    };
    crate::generate::Size::check(
        Some(size),
        "the emitters' slots",
        0.0,
        crate::limits::max_memory(),
    )
    .map(|_| ())
    .map_err(|m| Bad::new(key, m))
}

fn emitter(t: EmitterTable, dim: usize, key: &str) -> R<EmitterSpec> {
    let at = |k: &str| format!("{key}.{k}");
    let rate = above(&at("rate"), t.rate, 0.0, "1/s")?;
    let start = at_least(&at("start"), t.start.unwrap_or(0.0), 0.0, "s")?;
    let stop = match t.stop {
        None => None,
        Some(s) => Some(above(&at("stop"), s, start, "s (start)")?),
    };
    let lifetime = match t.lifetime {
        None => None,
        Some(l) => Some(above(&at("lifetime"), l, 0.0, "s")?),
    };
    let lifetime_spread = at_least(&at("lifetime_spread"), t.lifetime_spread.unwrap_or(0.0), 0.0, "s")?;
    if let (Some(l), true) = (lifetime, lifetime_spread > 0.0) {
        if lifetime_spread > l {
            return Err(Bad::new(
                at("lifetime_spread"),
                format!("must be <= lifetime ({l} s), found {lifetime_spread}"),
            ));
        }
    } else if lifetime.is_none() && lifetime_spread > 0.0 {
        return Err(Bad::new(at("lifetime_spread"), "needs a lifetime"));
    }
    if t.capacity < 1 {
        return Err(Bad::new(
            at("capacity"),
            format!("must be at least 1, found {}", t.capacity),
        ));
    }
    let capacity = usize::try_from(t.capacity).unwrap_or(usize::MAX);
    within_limits(capacity, &at("capacity"))?;
    let seed = match t.seed {
        None => 0,
        Some(s) if s >= 0 => s as u64,
        Some(s) => return Err(Bad::new(at("seed"), format!("must be >= 0, found {s}"))),
    };
    Ok(EmitterSpec {
        rate,
        start,
        stop,
        position: vector(&at("position"), &t.position, dim)?,
        region: region(&t, dim, key)?,
        velocity: match &t.velocity {
            None => [0.0; 3],
            Some(v) => vector(&at("velocity"), v, dim)?,
        },
        velocity_spread: non_negative(&at("velocity_spread"), t.velocity_spread.unwrap_or(0.0))?,
        mass: above(&at("mass"), t.mass, 0.0, "kg")?,
        lifetime,
        lifetime_spread,
        capacity,
        seed,
        kill_box: match &t.kill_box {
            None => None,
            Some(b) => Some(kill_box(b, dim, &at("kill_box"))?),
        },
    })
}

/// `region` and the keys it reads (`spread`, `size`, `normal`); a key the region does not read
/// is refused rather than ignored.
fn region(t: &EmitterTable, dim: usize, key: &str) -> R<Region> {
    let at = |k: &str| format!("{key}.{k}");
    let name = t.region.as_deref().unwrap_or("ball");
    let spread = || non_negative(&at("spread"), t.spread.unwrap_or(0.0));
    let unused = |k: &str, present: bool| -> R<()> {
        if present {
            Err(Bad::new(at(k), format!("not read by region \"{name}\"")))
        } else {
            Ok(())
        }
    };
    match name {
        "ball" | "surface" => {
            unused("size", t.size.is_some())?;
            unused("normal", t.normal.is_some())?;
            let r = spread()?;
            Ok(if name == "ball" {
                Region::Ball(r)
            } else {
                Region::Surface(r)
            })
        }
        "disk" => {
            unused("size", t.size.is_some())?;
            let n = match &t.normal {
                Some(n) => nonzero_unit(&at("normal"), n, dim)?,
                None if dim == 2 => [0.0, 1.0, 0.0],
                None => [0.0, 0.0, 1.0],
            };
            Ok(Region::Disk(spread()?, n))
        }
        "box" => {
            unused("spread", t.spread.is_some())?;
            unused("normal", t.normal.is_some())?;
            let Some(size) = &t.size else {
                return Err(Bad::new(at("size"), "missing (required by region \"box\")"));
            };
            let s = vector(&at("size"), size, dim)?;
            for (k, c) in s.iter().enumerate().take(dim) {
                if *c < 0.0 {
                    return Err(Bad::new(
                        at("size"),
                        format!("component {k} must be >= 0, found {c}"),
                    ));
                }
            }
            Ok(Region::Box(s))
        }
        other => Err(Bad::new(
            at("region"),
            format!(
                "unknown region \"{other}\" (expected one of {})",
                Region::NAMES.map(|n| format!("\"{n}\"")).join(", ")
            ),
        )),
    }
}

fn kill_box(b: &KillBoxTable, dim: usize, key: &str) -> R<KillBox> {
    let min = vector(&format!("{key}.min"), &b.min, dim)?;
    let max = vector(&format!("{key}.max"), &b.max, dim)?;
    for k in 0..dim {
        if max[k] <= min[k] {
            return Err(Bad::new(
                format!("{key}.max"),
                format!("component {k} must be > min ({}), found {}", min[k], max[k]),
            ));
        }
    }
    Ok(KillBox { min, max })
}

/// Appends every emitter's slots (parked at its centre, at rest) to the checked particles.
pub(super) fn append_slots(spec: &mut CheckedScene, emitters: &[EmitterSpec]) {
    let total: usize = emitters.iter().map(|e| e.capacity).sum();
    spec.particles.reserve(total);
    for e in emitters {
        let slot = ParticleSpec {
            x: e.position,
            v: [0.0; 3],
            mass: e.mass,
            fixed: false,
        };
        spec.particles.extend(std::iter::repeat_n(slot, e.capacity));
    }
}

/// Attaches the emitters to the built system: its [`Population`], the active flags given to
/// every force term and to the contacts.
pub(super) fn attach(system: &mut System, dim: usize, base: usize, emitters: Vec<EmitterSpec>) {
    if emitters.is_empty() {
        return;
    }
    let pop = Arc::new(Population::new(dim, base, emitters));
    for f in &mut system.forces {
        f.attach_activity(&pop.activity);
    }
    system.contacts.activity = Some(pop.activity.clone());
    system.population = Some(pop);
}
