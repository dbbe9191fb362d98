//! Colour and opacity of emitted particles by age, in the PNG and GIF pictures (issue 14: "a
//! lifetime per particle, with colour and opacity by age").
//!
//! ```text
//! u = (t - birth) / lifetime            in [0, 1]  (immortal particles: / the run's length)
//! colour(u) = YOUNG + (MIDDLE - YOUNG) 2u          for u <= 1/2
//!           = MIDDLE + (OLD - MIDDLE) (2u - 1)     for u >= 1/2      (rounded to the nearest byte)
//! opacity(u) = 1 - (1 - MIN_OPACITY) u             (a disc is blended over what is below it)
//! ```
//! so a particle is born bright yellow and opaque, is red at half its life and fades to a faint
//! grey as it dies. The age fractions come from the run's record
//! (`crate::run::Record::ages`, from [`crate::lifecycle::Lifecycle::ages_into`]): NaN marks an
//! empty slot (not drawn), a negative number a particle of the scene's own (drawn plainly).

use super::image::Rgb;

/// Colour at birth.
pub const YOUNG: Rgb = [255, 200, 40];
/// Colour at half the lifetime.
pub const MIDDLE: Rgb = [215, 60, 25];
/// Colour at death.
pub const OLD: Rgb = [110, 110, 120];
/// Opacity at death (1 at birth).
pub const MIN_OPACITY: f64 = 0.15;

/// How a particle of age fraction `u` is drawn: `None` for an empty slot (NaN), `plain` and
/// opaque for a particle that is not aged (`u < 0`), else [`colour`] and [`opacity`] of `u`.
pub fn style(u: f32, plain: Rgb) -> Option<(Rgb, f64)> {
    if u.is_nan() {
        None
    } else if u < 0.0 {
        Some((plain, 1.0))
    } else {
        let u = (u as f64).min(1.0);
        Some((colour(u), opacity(u)))
    }
}

/// The colour ramp of the module documentation, at `u` in `[0, 1]`.
pub fn colour(u: f64) -> Rgb {
    let u = u.clamp(0.0, 1.0);
    let (a, b, s) = if u <= 0.5 {
        (YOUNG, MIDDLE, 2.0 * u)
    } else {
        (MIDDLE, OLD, 2.0 * u - 1.0)
    };
    let mut c = [0u8; 3];
    for k in 0..3 {
        c[k] = (a[k] as f64 + (b[k] as f64 - a[k] as f64) * s).round() as u8;
    }
    c
}

/// The opacity of the module documentation, at `u` in `[0, 1]`.
pub fn opacity(u: f64) -> f64 {
    1.0 - (1.0 - MIN_OPACITY) * u.clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ramp_passes_through_its_stops() {
        assert_eq!(colour(0.0), YOUNG);
        assert_eq!(colour(0.5), MIDDLE);
        assert_eq!(colour(1.0), OLD);
        // a quarter: halfway between YOUNG and MIDDLE, rounded
        assert_eq!(colour(0.25), [235, 130, 33]);
        assert_eq!(opacity(0.0), 1.0);
        assert!((opacity(1.0) - MIN_OPACITY).abs() < 1e-15);
        assert!((opacity(0.5) - 0.575).abs() < 1e-15);
        assert_eq!(style(f32::NAN, [1, 2, 3]), None);
        assert_eq!(style(-1.0, [1, 2, 3]), Some(([1, 2, 3], 1.0)));
    }
}
