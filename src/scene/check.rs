//! The value checks every scene table uses: finite numbers, ranges, vectors of `dim` numbers,
//! unit vectors, particle indices. Each returns the checked value or a [`Bad`] naming the key at
//! fault; the caller's file is attached once, in [`super::from_value`].
//!
//! Two wordings are part of the contract (tests and users read them) and both live here: the core
//! tables' (`[[particle]]`, `[[spring]]`, ...: "must be > 0 kg, found -1", with the unit) and the
//! generator and element tables' of [`super::deform`] ("must be a finite number > 0, found -1").

use super::raw::{Bad, R};

/// `path[i]`: the key of the `i`-th table of an array of tables.
pub(crate) fn element(path: &str, i: usize) -> String {
    format!("{path}[{i}]")
}

/// `x`, finite.
pub(crate) fn finite(key: &str, x: f64) -> R<f64> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(Bad::new(key, format!("must be a finite number, found {x}")))
    }
}

/// `" u"`, or nothing for no unit.
fn unit(u: &str) -> String {
    if u.is_empty() {
        String::new()
    } else {
        format!(" {u}")
    }
}

/// `x >= lo`, finite; the message names the unit `u`.
pub(crate) fn at_least(key: &str, x: f64, lo: f64, u: &str) -> R<f64> {
    finite(key, x)?;
    if x >= lo {
        Ok(x)
    } else {
        Err(Bad::new(key, format!("must be >= {lo}{}, found {x}", unit(u))))
    }
}

/// `x > lo`, finite; the message names the unit `u`.
pub(crate) fn above(key: &str, x: f64, lo: f64, u: &str) -> R<f64> {
    finite(key, x)?;
    if x > lo {
        Ok(x)
    } else {
        Err(Bad::new(key, format!("must be > {lo}{}, found {x}", unit(u))))
    }
}

/// A number in [0, 1].
pub(crate) fn unit_interval(key: &str, x: f64) -> R<f64> {
    finite(key, x)?;
    if (0.0..=1.0).contains(&x) {
        Ok(x)
    } else {
        Err(Bad::new(key, format!("must be in [0, 1], found {x}")))
    }
}

/// Exactly `dim` finite numbers, padded with zeros to 3.
pub(crate) fn vector(key: &str, v: &[f64], dim: usize) -> R<[f64; 3]> {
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

/// `|v|`.
pub(crate) fn norm(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// `|a - b|`.
pub(crate) fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    norm(&[a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

/// A non-zero vector of `dim` numbers, normalised.
pub(crate) fn nonzero_unit(key: &str, v: &[f64], dim: usize) -> R<[f64; 3]> {
    let a = vector(key, v, dim)?;
    Ok(unit_vector(key, &a)?.0)
}

/// `a / |a|` and `|a|`, computed as `(a / m) / |a / m|` with `m = max |a_i|`, so that tiny or huge
/// vectors (a normal of `1e-320`, of `1e300`) normalize without underflow or overflow. Refused:
/// the zero vector ("must be non-zero"), and a vector of several non-zero components of which one
/// is a subnormal number so small (below 2.2e-312, fewer than 12 digits) that its direction is
/// not known accurately ("too small to normalize").
pub(crate) fn unit_vector(key: &str, a: &[f64; 3]) -> R<([f64; 3], f64)> {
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

/// A particle index that exists (core tables).
pub(crate) fn index(key: &str, i: usize, n: usize) -> R<usize> {
    if i < n {
        Ok(i)
    } else {
        Err(Bad::new(
            key,
            format!("particle {i} does not exist (the scene has {n}, numbered from 0)"),
        ))
    }
}

// ---- the wording of the generator and element tables ([`super::deform`]) ----

/// Exactly `dim` finite numbers, padded with zeros to 3 (generator tables).
pub(crate) fn coords(key: &str, v: &[f64], dim: usize) -> R<[f64; 3]> {
    if v.len() != dim {
        return Err(Bad::new(
            key,
            format!("expected {dim} numbers, found {}", v.len()),
        ));
    }
    if v.iter().any(|a| !a.is_finite()) {
        return Err(Bad::new(key, "every number must be finite"));
    }
    let mut out = [0.0; 3];
    out[..dim].copy_from_slice(v);
    Ok(out)
}

/// `x` finite and `>= 0` (generator tables).
pub(crate) fn non_negative(key: &str, x: f64) -> R<f64> {
    if x.is_finite() && x >= 0.0 {
        Ok(x)
    } else {
        Err(Bad::new(key, format!("must be a finite number >= 0, found {x}")))
    }
}

/// `x` finite and `> 0` (generator tables).
pub(crate) fn positive(key: &str, x: f64) -> R<f64> {
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(Bad::new(key, format!("must be a finite number > 0, found {x}")))
    }
}

/// A count `n >= min` (generator tables).
pub(crate) fn count_at_least(key: &str, n: usize, min: usize) -> R<usize> {
    if n >= min {
        Ok(n)
    } else {
        Err(Bad::new(key, format!("must be at least {min}, found {n}")))
    }
}

/// The particles `idx` of an element, named `names` under `key` (`area[0].a`), exist among `n`
/// and are distinct (element tables).
pub(crate) fn distinct_particles(idx: &[usize], names: &[&str], n: usize, key: &str) -> R<()> {
    for (k, &p) in idx.iter().enumerate() {
        let at = format!("{key}.{}", names[k]);
        if p >= n {
            return Err(Bad::new(
                at,
                format!("particle index {p} out of range (the scene has {n} particles)"),
            ));
        }
        if let Some(j) = idx[..k].iter().position(|&q| q == p) {
            return Err(Bad::new(
                at,
                format!(
                    "particle {p} is also `{}`: an element needs distinct particles",
                    names[j]
                ),
            ));
        }
    }
    Ok(())
}
