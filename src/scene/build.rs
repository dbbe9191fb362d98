//! From a [`CheckedScene`] to the [`System`] the integrators see and its initial [`State`].
//!
//! Only the terms the scene names are built, in a fixed order: gravity (when present and non-zero),
//! the springs (one soft term named "spring"), one drag term per `[[drag]]` table, one field term per
//! `[[field]]` table.

use super::validate::{CheckedScene, End};
use super::SceneCounts;
use crate::constraint::{ConstraintSet, Method};
use crate::contact::ContactSet;
use crate::model::drag::Drag;
use crate::model::field::Field;
use crate::model::gravity::Gravity;
use crate::model::soft::Element;
use crate::model::spring::Spring;
use crate::model::{Force, SoftCondition};
use crate::state::{Layout, State};
use crate::system::{Mass, System};

/// Builds the system, its initial state (t = 0; fixed particles at rest) and the counts.
pub(crate) fn build(spec: &CheckedScene) -> (System, State, SceneCounts) {
    let dim = spec.dim;
    let fixed: Vec<bool> = spec.particles.iter().map(|p| p.fixed).collect();
    let m: Vec<f64> = spec.particles.iter().map(|p| p.mass).collect();
    let layout = Layout::particles(dim, fixed.clone());
    let mut x = Vec::with_capacity(layout.nx());
    let mut v = Vec::with_capacity(layout.nv());
    for p in &spec.particles {
        x.extend_from_slice(&p.x[..dim]);
        v.extend_from_slice(&p.v[..dim]);
    }

    let mut forces: Vec<Box<dyn Force>> = Vec::new();
    if let Some(g) = &spec.gravity {
        forces.push(Box::new(Gravity::new(dim, &g[..dim], &m, &fixed)));
    }
    if !spec.springs.is_empty() {
        let elements = spec
            .springs
            .iter()
            .map(|s| Element {
                cond: match &s.end {
                    End::Particle(b) => Spring::between(dim, s.a, *b, s.rest),
                    End::Anchor(p) => Spring::anchored(dim, s.a, &p[..dim], s.rest),
                }
                .with_damping(s.damping),
                ks: s.ks,
                kd: s.kd,
            })
            .collect();
        forces.push(Box::new(SoftCondition::new("spring", dim, elements)));
    }
    for &kd in &spec.drags {
        forces.push(Box::new(Drag::new(dim, kd, &fixed)));
    }
    for f in &spec.fields {
        forces.push(Box::new(Field::new(dim, f.kind.clone(), f.kd, &m, &fixed)));
    }

    // penalty: the constraints as a stiff soft energy (they stay in the set, to be measured)
    if spec.constraint_settings.method == Method::Penalty && !spec.constraints.is_empty() {
        let (ks, kd) = (
            spec.constraint_settings.penalty_ks,
            spec.constraint_settings.penalty_kd,
        );
        let elements = spec
            .constraints
            .iter()
            .map(|c| Element {
                cond: c.clone(),
                ks,
                kd,
            })
            .collect();
        forces.push(Box::new(SoftCondition::new("constraint-penalty", dim, elements)));
    }

    let n_fixed = fixed.iter().filter(|f| **f).count();
    let counts = SceneCounts {
        particles: spec.particles.len(),
        fixed: n_fixed,
        dofs: (0..layout.n_bodies())
            .filter(|&b| !layout.is_fixed(b))
            .map(|b| layout.dofs(b).len())
            .sum(),
        terms: forces.iter().map(|f| (f.name().to_string(), f.len())).collect(),
    };
    let constraints = ConstraintSet::new(dim, spec.constraints.clone(), spec.constraint_settings);
    let contacts = ContactSet {
        dim,
        obstacles: spec.obstacles.clone(),
        limits: spec.limits.clone(),
        settings: spec.contact_settings,
        activity: None,
        bodies: Default::default(),
    };
    let system = System::new(layout, Mass::particles(dim, &m, &fixed), forces)
        .with_constraints(constraints)
        .with_contacts(contacts);
    (system, State { t: 0.0, x, v }, counts)
}
