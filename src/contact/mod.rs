//! Inequality constraints `C(x) >= 0`: particles against obstacles (planes, inside or outside
//! spheres) and distance limits on rods (joint limits), with restitution and Coulomb friction.
//!
//! Each pair (particle, obstacle) or side of a limit is a one-row [`Condition`]
//! (`crate::model::Condition`), the gap `phi(x)` with its normal Jacobian `J_n = dphi/dx`:
//!
//! ```text
//! plane  n . x >= offset:        phi = n . x - offset,       J_n = n^T
//! outside a sphere (c, R):       phi = |x - c| - R,          J_n = u^T,  u = (x - c)/|x - c|
//! inside a sphere (c, R):        phi = R - |x - c|,          J_n = -u^T
//! rod limit  min <= l <= max:    phi = l - min  or  max - l,  J_n = +-[u^T, -u^T]
//! ```
//! Contacts are resolved after each step of any integrator, by the QP of [`qp`] (the default) or
//! the simple response of [`simple`]; both read only the [`ContactSet`], the [`Layout`] and the
//! [`Mass`] (no `System`). `docs/constraints.md` has the formulation and its sources.
//!
//! Files:
//! - `mod.rs`: the scene's data ([`Shape`], [`Obstacle`], [`Limit`]), the `[contact]` settings
//!   ([`ContactMethod`], [`Penetration`], [`ContactSettings`]), the [`ContactSet`] and
//!   [`ContactError`];
//! - `obstacle.rs`: [`ObstacleGap`], the gap of a particle to a plane or sphere, as a condition;
//! - `limit.rs`: [`LimitGap`], one side of a distance limit on the spring's rod geometry, as a
//!   condition (with the choice at coincident points);
//! - `row.rs`: [`ContactRow`] (a gap condition evaluated at a state, with friction tangents and the
//!   products `J_n w`, `J_n W J_n^T`, `W J_n^T s`), [`Source`], and the set's active rows and
//!   push-out;
//! - `qp.rs`: [`ContactQp`], the velocity QP with friction (clarabel), and its [`ContactStats`];
//! - `simple.rs`: [`SimpleResponse`], the course's reflection with push-back or interpolation;
//! - `body.rs`, `body_pair.rs`: rows of rigid bodies ([`BodyRow`], over the bodies' velocity
//!   coordinates through `G = dp/dq`): body points against obstacles, and ball-ball and
//!   ball-cuboid pairs (particles as balls of radius 0); `body_qp.rs` the QP over them (it runs
//!   instead of `qp.rs`'s when there are body contacts), `body_simple.rs` the course's impulse;
//! - `body_limit.rs`: hinge angle limits as rows of the body QP;
//! - `box_pair.rs`: box-box rows (the manifold of `crate::rigid::box_box`); `pair_search.rs`:
//!   the candidate pairs by the broad phase (`crate::rigid::broad_phase`);
//! - `body_capsule.rs`: capsule rows (end caps on obstacles, ball-capsule, capsule-capsule,
//!   capsule-box), by closest points of segments;
//! - `body_joint_push.rs`: the body push-out holding the hard constraints' rows (joints);
//! - `tests.rs`: unit tests (finite differences of the gaps, the rows against the hand-made
//!   formulas they replaced, coincident points, a rigid body after the particles).
//!
//! [`Condition`]: crate::model::Condition
//! [`Layout`]: crate::state::Layout
//! [`Mass`]: crate::state::Mass

pub mod body;
pub mod body_capsule;
pub mod body_joint_push;
pub mod body_limit;
pub mod body_pair;
pub mod body_qp;
pub mod body_simple;
pub mod box_pair;
pub mod limit;
pub mod obstacle;
pub mod pair_search;
pub mod qp;
pub mod row;
pub mod simple;

pub use body::{BodyContacts, BodyRow, BodySource};
pub use limit::LimitGap;
pub use obstacle::ObstacleGap;
pub use qp::{ContactQp, ContactStats};
pub use row::{ContactRow, Source};
pub use simple::SimpleResponse;

#[cfg(test)]
mod tests;

/// The shape of an obstacle.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// particles stay where `normal . x >= offset` (unit normal)
    Plane {
        /// unit normal
        normal: [f64; 3],
        /// m
        offset: f64,
    },
    /// a sphere (a circle in 2D): particles stay outside, or inside
    Sphere {
        /// centre (m)
        centre: [f64; 3],
        /// radius (m)
        radius: f64,
        /// particles are kept inside (a bowl) rather than outside (a ball)
        inside: bool,
    },
}

/// An obstacle that every moving particle meets.
#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    /// where it is
    pub shape: Shape,
    /// Newton's coefficient of restitution in [0, 1]
    pub restitution: f64,
    /// Coulomb friction coefficient mu >= 0
    pub friction: f64,
}

/// A distance limit `min <= |x_a - x_b| <= max` (or to an anchor).
#[derive(Clone, Debug, PartialEq)]
pub struct Limit {
    /// particles (a, b); `b` unused when anchored
    pub parts: [usize; 2],
    /// 2 for two particles, 1 for an anchor
    pub n_parts: usize,
    /// the anchor (m)
    pub anchor: [f64; 3],
    /// lower limit (m)
    pub min: Option<f64>,
    /// upper limit (m)
    pub max: Option<f64>,
    /// restitution in [0, 1]
    pub restitution: f64,
}

/// How contacts are resolved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ContactMethod {
    /// a QP over velocities with clarabel (friction cones)
    #[default]
    Qp,
    /// reflect the normal velocity with restitution, tangential unchanged
    Simple,
}

impl ContactMethod {
    /// Every method, in the order the command line lists them.
    pub const ALL: [ContactMethod; 2] = [ContactMethod::Qp, ContactMethod::Simple];
    /// The name in scene files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ContactMethod::Qp => "qp",
            ContactMethod::Simple => "simple",
        }
    }
    /// From a name.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "qp" => Some(ContactMethod::Qp),
            "simple" => Some(ContactMethod::Simple),
            _ => None,
        }
    }
}

/// What the simple response does with a penetrating particle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Penetration {
    /// push it back to the surface along the normal
    #[default]
    Push,
    /// go back to the impact time along the step, reflect, and finish the step
    Interpolate,
}

impl Penetration {
    /// The name in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Penetration::Push => "push",
            Penetration::Interpolate => "interpolate",
        }
    }
}

/// The `[contact]` table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactSettings {
    /// QP or simple
    pub method: ContactMethod,
    /// push back or interpolate (simple response)
    pub penetration: Penetration,
    /// a contact is active when `phi < margin` at the end of a step (m)
    pub margin: f64,
}

impl Default for ContactSettings {
    fn default() -> Self {
        ContactSettings {
            method: ContactMethod::Qp,
            penetration: Penetration::Push,
            margin: 1e-9,
        }
    }
}

/// The obstacles and limits of a system.
#[derive(Clone, Debug, Default)]
pub struct ContactSet {
    /// spatial dimension
    pub dim: usize,
    /// obstacles
    pub obstacles: Vec<Obstacle>,
    /// distance limits
    pub limits: Vec<Limit>,
    /// settings
    pub settings: ContactSettings,
    /// the active flags of a scene with emitters: obstacles make no rows for inactive particles
    pub activity: Option<std::sync::Arc<crate::particles::Activity>>,
    /// the rigid bodies' colliders and the body pairs' settings (`body.rs`)
    pub bodies: BodyContacts,
}

impl ContactSet {
    /// No obstacles or limits.
    pub fn empty(dim: usize) -> Self {
        ContactSet {
            dim,
            ..Default::default()
        }
    }
    /// Whether there is nothing to collide with.
    pub fn is_empty(&self) -> bool {
        self.obstacles.is_empty()
            && self.limits.is_empty()
            && (!self.bodies.pairs || self.bodies.colliders.is_empty())
            && self.bodies.hinge_limits.is_empty()
    }
}

/// Failures of the contact resolution (recorded as a run's divergence, the Display text its
/// reason).
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum ContactError {
    /// clarabel refused the QP's settings
    #[error("contact QP failed: settings: {0}")]
    Settings(String),
    /// clarabel could not set the QP up
    #[error("contact QP failed: set-up: {0}")]
    SetUp(String),
    /// the QP ended without a solution (infeasible: rows that leave no room; iteration limit)
    #[error("contact QP failed: {status:?} with {rows} active contact rows")]
    Unsolved {
        /// clarabel's status
        status: clarabel::solver::SolverStatus,
        /// the active contact rows
        rows: usize,
    },
    /// the solution holds a NaN or an infinity
    #[error("contact QP failed: non-finite solution")]
    NonFinite,
}
