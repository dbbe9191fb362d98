//! The scene file as typed tables, read from a `toml::Value` one table at a time so that every
//! error names its key (`spring[2].ks`, `particle[0].mass`).
//!
//! Each table is declared once with [`table!`], which derives a `#[serde(deny_unknown_fields)]`
//! struct and a `from_value(value, path)` that checks the keys first (unknown keys, then each
//! field's type, then missing required fields) before deserializing the whole struct. Nothing here
//! checks ranges: that is [`super::validate`].

use serde::de::value::UnitDeserializer;
use serde::Deserialize;
use toml::Value;

/// A problem with one key, before the file name is attached.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Bad {
    pub key: String,
    pub message: String,
}

impl Bad {
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Bad {
            key: key.into(),
            message: message.into(),
        }
    }
}

pub(crate) type R<T> = Result<T, Bad>;

/// `path.key`, or `key` at the top level.
pub(crate) fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

/// What kind of TOML value `v` is, for messages.
pub(crate) fn type_name(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a float",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a date-time",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table",
    }
}

/// serde's messages in the words of the scene documentation.
fn plain(message: &str) -> String {
    let mut m = message.trim().to_string();
    for (rust, words) in [
        ("expected f64", "expected a number"),
        ("expected usize", "expected a particle index (an integer >= 0)"),
        ("expected i64", "expected an integer"),
        ("expected a sequence", "expected an array"),
        ("expected a map", "expected a table"),
    ] {
        m = m.replace(rust, words);
    }
    m
}

/// Checks one field: present values must deserialize as `T`; absent ones must be optional.
pub(crate) fn check_field<T: for<'de> Deserialize<'de>>(value: Option<&Value>, key: &str) -> R<()> {
    match value {
        Some(v) => T::deserialize(v.clone())
            .map(|_| ())
            .map_err(|e| Bad::new(key, plain(e.message()))),
        // an `Option<T>` deserializes from unit as `None`; anything else is required
        None => T::deserialize(UnitDeserializer::<toml::de::Error>::new())
            .map(|_| ())
            .map_err(|_| Bad::new(key, "missing (required)")),
    }
}

/// The message for an unknown key: every accepted key, from the table's own `KEYS` and the
/// `extra` keys read elsewhere (the top level's generator and element tables).
pub(crate) fn unknown_key_message(keys: &[&str], extra: &[&str]) -> String {
    let known: Vec<String> = keys.iter().chain(extra).map(|k| format!("`{k}`")).collect();
    format!("unknown key (expected one of {})", known.join(", "))
}

/// Declares a table of the scene file; `Name + EXTRA { .. }` also accepts (and names in the
/// unknown-key message) the keys in `EXTRA`, tables another module reads and removes first.
macro_rules! table {
    (@extra) => { &[] };
    (@extra $extra:path) => { &$extra };
    ($(#[$m:meta])* $name:ident $(+ $extra:path)? { $($(#[$fm:meta])* $field:ident : $ty:ty),* $(,)? }) => {
        $(#[$m])*
        #[derive(Clone, Debug, serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        pub(crate) struct $name {
            $($(#[$fm])* pub $field: $ty,)*
        }

        impl $name {
            /// The keys of this table, in declaration order.
            pub const KEYS: &'static [&'static str] = &[$(stringify!($field)),*];
            /// The keys accepted beside [`Self::KEYS`] (read by another module before this table).
            pub const EXTRA_KEYS: &'static [&'static str] = table!(@extra $($extra)?);

            /// Reads the table at `path` (`""` for the top level), naming the key of any error.
            pub fn from_value(value: &toml::Value, path: &str) -> $crate::scene::raw::R<Self> {
                use $crate::scene::raw::{check_field, join, type_name, Bad};
                let what = if path.is_empty() { "the scene" } else { path };
                let table = value.as_table().ok_or_else(|| {
                    Bad::new(what, format!("expected a table, found {}", type_name(value)))
                })?;
                for key in table.keys() {
                    if !Self::KEYS.contains(&key.as_str()) && !Self::EXTRA_KEYS.contains(&key.as_str()) {
                        return Err(Bad::new(
                            join(path, key),
                            $crate::scene::raw::unknown_key_message(Self::KEYS, Self::EXTRA_KEYS),
                        ));
                    }
                }
                $( check_field::<$ty>(table.get(stringify!($field)), &join(path, stringify!($field)))?; )*
                <Self as serde::Deserialize>::deserialize(value.clone())
                    .map_err(|e| Bad::new(what, e.message().to_string()))
            }
        }
    };
}

table! {
    /// The top level of a scene file (the generator and element tables of
    /// [`crate::scene::deform::TABLES`] are read and removed before it).
    RawScene + crate::scene::deform::TABLES {
        dim: Option<i64>,
        gravity: Option<Vec<f64>>,
        integrator: Option<Value>,
        particle: Option<Vec<Value>>,
        spring: Option<Vec<Value>>,
        drag: Option<Vec<Value>>,
        field: Option<Vec<Value>>,
        constraint: Option<Vec<Value>>,
        constraints: Option<Value>,
        plane: Option<Vec<Value>>,
        sphere: Option<Vec<Value>>,
        contact: Option<Value>,
        divergence: Option<Value>,
        /// read by `emitters.rs`; here only whether there is any
        emitter: Option<Vec<Value>>,
    }
}

table! {
    /// `[integrator]`
    RawIntegrator {
        name: Option<String>,
        dt: Option<f64>,
        t_end: Option<f64>,
        rtol: Option<f64>,
        atol: Option<f64>,
        formulation: Option<String>,
        iterations: Option<usize>,
        substeps: Option<usize>,
        variant: Option<String>,
        relaxation: Option<f64>,
        chebyshev: Option<f64>,
    }
}

table! {
    /// `[[particle]]`
    RawParticle {
        x: Vec<f64>,
        v: Option<Vec<f64>>,
        mass: f64,
        fixed: Option<bool>,
        prescribed_velocity: Option<Vec<f64>>,
    }
}

table! {
    /// `[[spring]]`
    RawSpring {
        a: usize,
        b: Option<usize>,
        anchor: Option<Vec<f64>>,
        ks: f64,
        kd: Option<f64>,
        rest: Option<f64>,
        damping: Option<String>,
        formulation: Option<String>,
    }
}

table! {
    /// `[[drag]]`
    RawDrag {
        kd: f64,
    }
}

table! {
    /// `[[field]]` with `kind = "wind"`
    RawWind {
        #[allow(dead_code)] // read by `kind_of` before the table
        kind: String,
        velocity: Vec<f64>,
        gust: Option<f64>,
        frequency: Option<f64>,
        kd: f64,
    }
}

table! {
    /// `[[field]]` with `kind = "vortex"`
    RawVortex {
        #[allow(dead_code)] // read by `kind_of` before the table
        kind: String,
        centre: Vec<f64>,
        axis: Option<Vec<f64>>,
        strength: f64,
        core: f64,
        kd: f64,
    }
}

table! {
    /// `[[field]]` with `kind = "attractor"`
    RawAttractor {
        #[allow(dead_code)] // read by `kind_of` before the table
        kind: String,
        centre: Vec<f64>,
        strength: f64,
        eps: f64,
    }
}

table! {
    /// `[[constraint]]` with `kind = "distance"`
    RawDistance {
        #[allow(dead_code)] // read by `kind_of` before the table
        kind: String,
        a: usize,
        b: Option<usize>,
        anchor: Option<Vec<f64>>,
        length: Option<f64>,
        min: Option<f64>,
        max: Option<f64>,
        restitution: Option<f64>,
    }
}

table! {
    /// `[[constraint]]` with `kind = "circle"` or `"sphere"`
    RawBead {
        #[allow(dead_code)] // read by `kind_of` before the table
        kind: String,
        a: usize,
        centre: Vec<f64>,
        radius: Option<f64>,
        axis: Option<Vec<f64>>,
    }
}

table! {
    /// `[[constraint]]` with `kind = "line"`
    RawLine {
        #[allow(dead_code)] // read by `kind_of` before the table
        kind: String,
        a: usize,
        point: Option<Vec<f64>>,
        direction: Vec<f64>,
    }
}

table! {
    /// `[[constraint]]` with `kind = "plane"`
    RawSlidePlane {
        #[allow(dead_code)] // read by `kind_of` before the table
        kind: String,
        a: usize,
        point: Option<Vec<f64>>,
        normal: Vec<f64>,
    }
}

table! {
    /// `[[constraint]]` with `kind = "pin"`
    RawPin {
        #[allow(dead_code)] // read by `kind_of` before the table
        kind: String,
        a: usize,
        point: Option<Vec<f64>>,
    }
}

table! {
    /// `[constraints]`
    RawConstraints {
        method: Option<String>,
        ks: Option<f64>,
        kd: Option<f64>,
        penalty_ks: Option<f64>,
        penalty_kd: Option<f64>,
        tol: Option<f64>,
        max_iter: Option<i64>,
    }
}

table! {
    /// `[contact]`
    RawContact {
        method: Option<String>,
        penetration: Option<String>,
        margin: Option<f64>,
    }
}

table! {
    /// `[[plane]]`
    RawPlane {
        normal: Vec<f64>,
        offset: Option<f64>,
        restitution: Option<f64>,
        friction: Option<f64>,
    }
}

table! {
    /// `[[sphere]]` (an obstacle)
    RawSphere {
        centre: Vec<f64>,
        radius: f64,
        inside: Option<bool>,
        restitution: Option<f64>,
        friction: Option<f64>,
    }
}

table! {
    /// `[divergence]`
    RawDivergence {
        energy_factor: Option<f64>,
    }
}

/// The `kind` of a `[[field]]` or `[[constraint]]` table at `path`, which must be one of `kinds`.
pub(crate) fn kind_of<'a>(value: &'a Value, path: &str, kinds: &[&str]) -> R<&'a str> {
    let key = join(path, "kind");
    let list = kinds
        .iter()
        .map(|k| format!("\"{k}\""))
        .collect::<Vec<_>>()
        .join(", ");
    let table = value
        .as_table()
        .ok_or_else(|| Bad::new(path, format!("expected a table, found {}", type_name(value))))?;
    match table.get("kind") {
        None => Err(Bad::new(key, format!("missing (required): one of {list}"))),
        Some(Value::String(s)) if kinds.contains(&s.as_str()) => Ok(s.as_str()),
        Some(Value::String(s)) => Err(Bad::new(
            key,
            format!("unknown kind \"{s}\" (expected one of {list})"),
        )),
        Some(v) => Err(Bad::new(
            key,
            format!("expected a string, found {}", type_name(v)),
        )),
    }
}

/// Reads one table of a generator or element ([`super::deform`]: plain serde structs with
/// sub-tables, `deny_unknown_fields`); an error names the key at fault: `cloth[0].colour`
/// (unknown), `cloth[0].nx` (missing or of the wrong type), `cloth[0].shear.kdd` (unknown, in a
/// sub-table).
pub(crate) fn typed<T: for<'de> Deserialize<'de>>(v: Value, key: &str) -> R<T> {
    let err = match v.clone().try_into::<T>() {
        Ok(t) => return Ok(t),
        Err(e) => super::one_line(&e.to_string()),
    };
    let table = match &v {
        Value::Table(t) => t,
        other => {
            return Err(Bad::new(
                key,
                format!("expected a table, found {}", type_name(other)),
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
            return Err(Bad::new(format!("{key}.{field}"), format!("unknown key ({err})")));
        }
        for (name, sub) in table {
            if let Value::Table(st) = sub {
                if st.contains_key(&field) {
                    return Err(Bad::new(
                        format!("{key}.{name}.{field}"),
                        format!("unknown key ({err})"),
                    ));
                }
            }
        }
    }
    if let Some(field) = quoted("missing field ") {
        if !table.contains_key(&field) {
            return Err(Bad::new(format!("{key}.{field}"), format!("missing key ({err})")));
        }
    }
    // a value of the wrong type: the key whose removal changes the error
    for name in table.keys() {
        let mut less = table.clone();
        less.remove(name);
        let culprit = match Value::Table(less).try_into::<T>() {
            Ok(_) => true,
            Err(e) => e.to_string().contains(&format!("missing field `{name}`")),
        };
        if culprit {
            return Err(Bad::new(format!("{key}.{name}"), err));
        }
    }
    Err(Bad::new(key, err))
}
