//! One emitter: its births per step, its birth region and its random draws.
//!
//! ```text
//! births in the step ending at t:  n = floor((t' - t_last) rate),  t_last <- t_last + n / rate
//!                                  t' = min(t, stop);  nothing before start;  t_last(0) = start
//! ```
//! `t_last` is kept exactly as `start + k / rate`, with `k` the births counted so far (made or
//! refused), so `n = floor((t' - start) rate) - k`: the same count in exact arithmetic, without the
//! round-off a running sum `t_last += n / rate` would gather over many steps. The count is the
//! formula evaluated on the step's end time as the run computes it (`t0 + i dt`); a `rate dt` of
//! exactly 1 may give 0 then 2 where that product rounds below an integer.
//!
//! Each birth draws, in this order, from the emitter's own `ChaCha8Rng` seeded with `seed`: its
//! position in the region, its velocity offset (uniform in the ball of radius `velocity_spread`)
//! and its lifetime (uniform in `lifetime +- lifetime_spread`). A birth refused for want of a free
//! slot draws nothing. The same seed therefore gives the same particles, on every machine.
//!
//! Regions (`region`, about `position`; uniform by rejection from the enclosing cube):
//! - `ball` (default): the ball of radius `spread` (a disk in 2D);
//! - `box`: the box of full edge lengths `size`;
//! - `disk`: the disk of radius `spread` perpendicular to `normal` (2D: the segment of
//!   half-length `spread` perpendicular to `normal`);
//! - `surface`: the sphere of radius `spread` (2D: the circle), a uniform direction.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Where an emitter's particles are born, about its `position`.
#[derive(Clone, Debug, PartialEq)]
pub enum Region {
    /// the ball of this radius (m)
    Ball(f64),
    /// the box of these full edge lengths (m)
    Box([f64; 3]),
    /// the disk of this radius (m) perpendicular to the unit normal
    Disk(f64, [f64; 3]),
    /// the sphere surface of this radius (m)
    Surface(f64),
}

impl Region {
    /// The names of the `region` key.
    pub const NAMES: [&'static str; 4] = ["ball", "box", "disk", "surface"];
}

/// An axis-aligned box; a particle outside it dies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KillBox {
    /// lower corner (m)
    pub min: [f64; 3],
    /// upper corner (m)
    pub max: [f64; 3],
}

impl KillBox {
    /// Whether the point `x` (`dim` numbers) is outside.
    #[inline]
    pub fn outside(&self, x: &[f64]) -> bool {
        x.iter()
            .enumerate()
            .any(|(k, &xk)| !(xk >= self.min[k] && xk <= self.max[k]))
    }
}

/// A checked `[[emitter]]` table (docs/scene.md, "Emitters").
#[derive(Clone, Debug, PartialEq)]
pub struct EmitterSpec {
    /// births per second (> 0)
    pub rate: f64,
    /// first time of birth (s, >= 0)
    pub start: f64,
    /// no births after this time (s, > start), or never stopping
    pub stop: Option<f64>,
    /// centre of the birth region (m)
    pub position: [f64; 3],
    /// the birth region
    pub region: Region,
    /// mean birth velocity (m/s)
    pub velocity: [f64; 3],
    /// radius of the ball of velocity offsets (m/s)
    pub velocity_spread: f64,
    /// mass of each particle (kg)
    pub mass: f64,
    /// mean lifetime (s), or immortal
    pub lifetime: Option<f64>,
    /// half-width of the uniform lifetime spread (s, <= lifetime)
    pub lifetime_spread: f64,
    /// number of slots (the most particles alive at once)
    pub capacity: usize,
    /// random generator seed
    pub seed: u64,
    /// particles leaving this box die
    pub kill_box: Option<KillBox>,
}

/// A birth's draws: position, velocity, lifetime.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Birth {
    /// position (m), `dim` numbers then zeros
    pub x: [f64; 3],
    /// velocity (m/s)
    pub v: [f64; 3],
    /// lifetime (s), infinite for an immortal particle
    pub lifetime: f64,
}

impl EmitterSpec {
    /// Births counted up to time `t` (made or refused): `floor((min(t, stop) - start) rate)`,
    /// zero before `start`.
    pub fn births_until(&self, t: f64) -> u64 {
        let t = self.stop.map_or(t, |s| t.min(s));
        let n = ((t - self.start) * self.rate).floor();
        if n.is_finite() && n > 0.0 {
            // beyond 2^64 births the count saturates (a rate no run could make)
            n.min(u64::MAX as f64) as u64
        } else {
            0
        }
    }

    /// The emitter's random generator, at its start.
    pub fn rng(&self) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(self.seed)
    }

    /// Draws one birth in `dim` dimensions.
    pub fn draw(&self, dim: usize, rng: &mut ChaCha8Rng) -> Birth {
        let offset = match &self.region {
            Region::Ball(r) => scaled(in_ball(dim, rng), *r),
            Region::Box(size) => {
                let mut o = [0.0; 3];
                for k in 0..dim {
                    o[k] = (rng.random::<f64>() - 0.5) * size[k];
                }
                o
            }
            Region::Disk(r, n) => scaled(in_disk(dim, n, rng), *r),
            Region::Surface(r) => scaled(on_sphere(dim, rng), *r),
        };
        let dv = scaled(in_ball(dim, rng), self.velocity_spread);
        let lifetime = match self.lifetime {
            None => f64::INFINITY,
            Some(l) => (l + self.lifetime_spread * (2.0 * rng.random::<f64>() - 1.0)).max(0.0),
        };
        let mut b = Birth {
            x: [0.0; 3],
            v: [0.0; 3],
            lifetime,
        };
        for k in 0..dim {
            b.x[k] = self.position[k] + offset[k];
            b.v[k] = self.velocity[k] + dv[k];
        }
        b
    }
}

fn scaled(mut a: [f64; 3], s: f64) -> [f64; 3] {
    a.iter_mut().for_each(|c| *c *= s);
    a
}

/// A uniform point of the unit ball (unit disk in 2D), by rejection from the cube.
fn in_ball(dim: usize, rng: &mut ChaCha8Rng) -> [f64; 3] {
    loop {
        let mut p = [0.0; 3];
        for c in p.iter_mut().take(dim) {
            *c = 2.0 * rng.random::<f64>() - 1.0;
        }
        if p.iter().map(|c| c * c).sum::<f64>() <= 1.0 {
            return p;
        }
    }
}

/// A uniform direction (unit sphere; unit circle in 2D): a point of the ball, normalized (points
/// too near the centre are drawn again).
fn on_sphere(dim: usize, rng: &mut ChaCha8Rng) -> [f64; 3] {
    loop {
        let p = in_ball(dim, rng);
        let r = p.iter().map(|c| c * c).sum::<f64>().sqrt();
        if r > 1e-3 {
            return scaled(p, 1.0 / r);
        }
    }
}

/// A uniform point of the unit disk perpendicular to the unit normal `n` (2D: of the unit segment
/// perpendicular to `n`).
fn in_disk(dim: usize, n: &[f64; 3], rng: &mut ChaCha8Rng) -> [f64; 3] {
    let [t1, t2] = perpendicular(dim, n);
    let (a, b) = if dim == 2 {
        (2.0 * rng.random::<f64>() - 1.0, 0.0)
    } else {
        let p = in_ball(2, rng);
        (p[0], p[1])
    };
    [
        a * t1[0] + b * t2[0],
        a * t1[1] + b * t2[1],
        a * t1[2] + b * t2[2],
    ]
}

/// Two unit vectors perpendicular to the unit `n` and to each other (2D: one, and zero).
pub fn perpendicular(dim: usize, n: &[f64; 3]) -> [[f64; 3]; 2] {
    if dim == 2 {
        return [[-n[1], n[0], 0.0], [0.0; 3]];
    }
    // the axis least aligned with n, made perpendicular
    let k = (0..3)
        .min_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
        .unwrap_or(0);
    let mut e = [0.0; 3];
    e[k] = 1.0;
    let d = n[0] * e[0] + n[1] * e[1] + n[2] * e[2];
    let mut t1 = [e[0] - d * n[0], e[1] - d * n[1], e[2] - d * n[2]];
    let l = (t1[0] * t1[0] + t1[1] * t1[1] + t1[2] * t1[2]).sqrt();
    t1.iter_mut().for_each(|c| *c /= l);
    let t2 = [
        n[1] * t1[2] - n[2] * t1[1],
        n[2] * t1[0] - n[0] * t1[2],
        n[0] * t1[1] - n[1] * t1[0],
    ];
    [t1, t2]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(region: Region) -> EmitterSpec {
        EmitterSpec {
            rate: 10.0,
            start: 0.0,
            stop: None,
            position: [1.0, 2.0, 3.0],
            region,
            velocity: [0.0, 0.0, 1.0],
            velocity_spread: 0.5,
            mass: 1.0,
            lifetime: Some(2.0),
            lifetime_spread: 0.5,
            capacity: 10,
            seed: 3,
            kill_box: None,
        }
    }

    #[test]
    fn draws_stay_in_their_regions() {
        let n = [0.0, 0.6, 0.8];
        for (region, check) in [
            (Region::Ball(0.3), 0),
            (Region::Box([0.2, 0.4, 0.6]), 1),
            (Region::Disk(0.3, n), 2),
            (Region::Surface(0.3), 3),
        ] {
            let s = spec(region);
            let mut rng = s.rng();
            for _ in 0..500 {
                let b = s.draw(3, &mut rng);
                let o: Vec<f64> = (0..3).map(|k| b.x[k] - s.position[k]).collect();
                let r = o.iter().map(|c| c * c).sum::<f64>().sqrt();
                match check {
                    0 => assert!(r <= 0.3 + 1e-12),
                    1 => assert!(o[0].abs() <= 0.1 && o[1].abs() <= 0.2 && o[2].abs() <= 0.3),
                    2 => {
                        assert!(r <= 0.3 + 1e-12);
                        assert!((o[0] * n[0] + o[1] * n[1] + o[2] * n[2]).abs() < 1e-12);
                    }
                    _ => assert!((r - 0.3).abs() < 1e-12),
                }
                let dv: f64 = (0..3)
                    .map(|k| (b.v[k] - s.velocity[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                assert!(dv <= 0.5 + 1e-12);
                assert!((1.5..=2.5).contains(&b.lifetime));
            }
        }
    }

    #[test]
    fn ball_draws_fill_the_ball_uniformly() {
        // the fraction inside half the radius is 1/8 in 3D
        let s = spec(Region::Ball(1.0));
        let mut rng = s.rng();
        let n = 20000;
        let inside = (0..n)
            .filter(|_| {
                let b = s.draw(3, &mut rng);
                (0..3).map(|k| (b.x[k] - s.position[k]).powi(2)).sum::<f64>() < 0.25
            })
            .count();
        let frac = inside as f64 / n as f64;
        assert!((frac - 0.125).abs() < 0.01, "{frac}");
    }

    #[test]
    fn births_until_follows_start_and_stop() {
        let mut s = spec(Region::Ball(0.0));
        s.start = 1.0;
        s.stop = Some(2.0);
        assert_eq!(s.births_until(0.5), 0);
        assert_eq!(s.births_until(1.0), 0);
        assert_eq!(s.births_until(1.55), 5);
        assert_eq!(s.births_until(3.0), 10);
    }
}
