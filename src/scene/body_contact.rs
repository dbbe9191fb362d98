//! The bodies' contacts: `[contact] bodies` (body-body and particle-body pairs), taken out of the
//! document before the core checks ([`take`]), and every body's collider attached to the
//! system's contacts after the bodies are built ([`attach`]). `[[plane]]` and sphere obstacles act
//! on bodies always (the contract); pairs only when asked:
//! ```toml
//! [contact]
//! bodies = true                                      # pairs on, e = 0, mu = 0
//! bodies = { restitution = 0.5, friction = 0.3 }     # pairs on with these coefficients
//! ```

use super::raw::{type_name, Bad, R};
use crate::contact::BodyContacts;
use crate::rigid::collider::Collider;
use crate::rigid::Body;
use crate::system::System;
use toml::Value;

/// The body pairs' settings: `(on, restitution, friction)`.
pub(crate) type PairSettings = (bool, f64, f64);

fn coefficient(t: &toml::map::Map<String, Value>, key: &str, max: f64) -> R<f64> {
    let full = format!("contact.bodies.{key}");
    match t.get(key) {
        None => Ok(0.0),
        Some(v) => {
            let x = match v {
                Value::Float(f) => *f,
                Value::Integer(i) => *i as f64,
                o => {
                    return Err(Bad::new(
                        full,
                        format!("expected a number, found {}", type_name(o)),
                    ))
                }
            };
            if !(0.0..=max).contains(&x) {
                return Err(Bad::new(
                    full,
                    format!("expected a number in [0, {max}], found {x}"),
                ));
            }
            Ok(x)
        }
    }
}

/// Takes `contact.bodies` out of `doc`.
pub(crate) fn take(doc: &mut Value) -> R<PairSettings> {
    let Some(contact) = doc.get_mut("contact").and_then(Value::as_table_mut) else {
        return Ok((false, 0.0, 0.0));
    };
    match contact.remove("bodies") {
        None => Ok((false, 0.0, 0.0)),
        Some(Value::Boolean(b)) => Ok((b, 0.0, 0.0)),
        Some(Value::Table(t)) => {
            if let Some(k) = t.keys().find(|k| *k != "restitution" && *k != "friction") {
                return Err(Bad::new(
                    format!("contact.bodies.{k}"),
                    "unknown key (expected one of `restitution`, `friction`)",
                ));
            }
            Ok((
                true,
                coefficient(&t, "restitution", 1.0)?,
                coefficient(&t, "friction", f64::MAX)?,
            ))
        }
        Some(o) => Err(Bad::new(
            "contact.bodies",
            format!(
                "expected a boolean or a table {{ restitution, friction }}, found {}",
                type_name(&o)
            ),
        )),
    }
}

/// Gives the system's contacts every body's collider and the pairs' settings.
pub(crate) fn attach(system: &mut System, bodies: &[Body], (on, e, mu): PairSettings) {
    system.contacts.bodies = BodyContacts {
        colliders: bodies
            .iter()
            .filter_map(|b| Collider::of(&b.shape).map(|c| (b.index, c)))
            .collect(),
        pairs: on,
        restitution: e,
        friction: mu,
        hinge_limits: Vec::new(),
    };
}
