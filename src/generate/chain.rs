//! A chain (or a hair): a line of `n` masses.
//!
//! Particle `i` is at `start + i spacing dir^` (`dir^` the unit direction), each of mass
//! `mass / n`. Springs: `n - 1` structural (`i, i+1`) and, when asked for, `n - 2` bend springs
//! (`i, i+2`), every one at rest at its initial length.

use super::{Size, SpringKind, SpringParams, Structure};

/// The description of a chain; build it with [`Chain::build`].
#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    /// number of particles (>= 2)
    pub n: usize,
    /// position of particle 0 (2 or 3 numbers: the structure's dimension)
    pub start: Vec<f64>,
    /// direction of the line (any non-zero length; normalised)
    pub direction: Vec<f64>,
    /// distance between neighbours (m, > 0)
    pub spacing: f64,
    /// total mass (kg, > 0), shared equally
    pub mass: f64,
    /// pin particle 0
    pub pin_first: bool,
    /// neighbour springs
    pub structural: SpringParams,
    /// second-neighbour springs `(i, i+2)`, or `None` for none
    pub bend: Option<SpringParams>,
}

impl Chain {
    /// A chain of `n` particles from `start` along `direction`, `spacing` apart, of total mass
    /// `mass`; first particle pinned, no bend springs, structural springs of `ks = 1e3 N/m`.
    pub fn new(n: usize, start: &[f64], direction: &[f64], spacing: f64, mass: f64) -> Self {
        Chain {
            n,
            start: start.to_vec(),
            direction: direction.to_vec(),
            spacing,
            mass,
            pin_first: true,
            structural: SpringParams::default(),
            bend: None,
        }
    }

    /// What the chain makes: `n` particles, `n - 1` structural and (with bend) `n - 2` bend
    /// springs (`None` on overflow).
    pub fn size(&self) -> Option<Size> {
        let bend = if self.bend.is_some() {
            self.n.saturating_sub(2)
        } else {
            0
        };
        Some(Size {
            particles: self.n,
            springs: self.n.saturating_sub(1).checked_add(bend)?,
            ..Size::default()
        })
    }

    /// Builds the structure, or says what is wrong with the description (also a chain over the
    /// memory limit).
    pub fn build(&self) -> Result<Structure, String> {
        let dim = self.start.len();
        if dim != 2 && dim != 3 {
            return Err(format!("chain: start must have 2 or 3 numbers, found {dim}"));
        }
        if self.direction.len() != dim {
            return Err(format!(
                "chain: direction must have {dim} numbers, found {}",
                self.direction.len()
            ));
        }
        if self.n < 2 {
            return Err(format!("chain: needs at least 2 particles, found {}", self.n));
        }
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return Err(format!("chain: spacing must be > 0, found {}", self.spacing));
        }
        if !(self.mass.is_finite() && self.mass > 0.0) {
            return Err(format!("chain: mass must be > 0, found {}", self.mass));
        }
        let len = super::scaled_norm(&self.direction);
        if !(len.is_finite() && len > 0.0) {
            return Err("chain: direction must be non-zero (and finite)".into());
        }
        Size::check(
            self.size(),
            &format!("a chain of {} particles", self.n),
            0.0,
            crate::limits::max_memory(),
        )?;
        let mut s = Structure::new(dim);
        s.set_param(SpringKind::Structural, self.structural);
        if let Some(b) = self.bend {
            s.set_param(SpringKind::Bend, b);
        }
        let m = self.mass / self.n as f64;
        let mut p = vec![0.0; dim];
        for i in 0..self.n {
            for (k, pk) in p.iter_mut().enumerate() {
                *pk = self.start[k] + i as f64 * self.spacing * self.direction[k] / len;
            }
            s.push_particle(&p, m);
        }
        if self.pin_first {
            s.pin(0);
        }
        for i in 0..self.n - 1 {
            s.push_spring(i, i + 1, SpringKind::Structural);
        }
        if self.bend.is_some() {
            for i in 0..self.n.saturating_sub(2) {
                s.push_spring(i, i + 2, SpringKind::Bend);
            }
        }
        Ok(s)
    }
}
