//! Colliders: parry3d shapes with a pose, an optional prescribed motion and a material, and
//! the collision pass that runs after every step of a scene that has any.
//!
//! **The pass.** After the integrator has moved a particle from `(x, v)` to `(x', v')`, the
//! segment `x -> x'` is cast against the colliders (a ray for a point particle, a ball for a
//! particle with a radius), always, so a fast particle cannot tunnel through a thin plate.
//! At the earliest hit, at fraction `s` of the step, the particle is moved to the contact
//! point; the velocity there is interpolated, `v_c = v + s (v' - v)` (exact for constant
//! forces); its part relative to the surface, `v_rel = v_c - u` (`u` the surface velocity at
//! the contact, non-zero for a kinematic collider), is split about the outward normal `n`
//! into `v_n` and `v_t`, and if it approaches (`v_rel . n < 0`) the material responds:
//!
//! - sticky: `v_rel <- 0` (the particle then moves with the surface for the rest of the step);
//! - restitution `e` in \[0, 1\] (inelastic `e = 0`, elastic `e = 1`): `v_rel <- v_t' - e v_n`;
//! - Coulomb friction `mu` on the tangential part, as in Bridson, Fedkiw and Anderson (2002):
//!   `v_t' = max(0, 1 - mu (1 + e) |v_n| / |v_t|) v_t`.
//!
//! The particle then moves for the rest of the step, `(1 - s) dt`, with the new velocity plus
//! the remaining velocity change `(1 - s)(v' - v)` (trapezoidal in velocity, exact for
//! constant forces). If that motion would still end at or inside the surface (a particle
//! resting or sliding on it: gravity pulls it back in within the step), the inward normal
//! part of the end velocity is removed without restitution, and friction acts with that
//! normal velocity change; so a resting particle does not bounce and a sliding one feels
//! friction every step. The remainder is cast again, up to [`MAX_HITS`] hits per step (a
//! corner, a wedge); past that the particle is projected out of any collider it is in and
//! its approaching normal velocity removed.
//!
//! A contact is kept [`SKIN`] outside the surface so that the next cast starts outside.
//! A particle that starts a step inside a collider (placed there, or pushed in by springs) is
//! projected to the nearest boundary point and its inward normal velocity removed
//! ([`StepStats::push_outs`](crate::StepStats::push_outs)).
//!
//! **Kinematic colliders** move with a constant linear and angular velocity about their own
//! origin. A particle's segment is cast in the collider's frame (its end points taken into
//! the frame at the start and end of the motion), which is exact for translation and
//! first-order in `dt` for rotation.
//!
//! **Implicit integrators.** The pass runs after the Newton solve, on the solved step: the
//! solve itself does not know about colliders, so springs that push particles into a
//! collider are answered only by the response (the particles are stopped at the surface and
//! the springs stay strained), not by a contact force inside the solve.
//!
//! With more than a few static colliders, candidates come from parry's bounding-volume
//! hierarchy over their boxes, so the cost grows like `log M` per particle, not `M`.

pub(crate) mod shape;

pub use shape::{Shape, ShapeError, ShapeParams};

use parry3d_f64::math::{Pose, Rot3};

use shape::{glam, rotation};

use crate::error::SceneError;
use crate::math::{Real, Vec3};

/// Hits handled per particle and step before the particle is projected out (enough for the
/// corner of a box, where three faces meet, with room for a bounce in it).
pub const MAX_HITS: usize = 8;

/// Distance \[m\] outside the surface at which a contact is placed, so that the next cast of
/// the particle's motion starts outside: far below any length a scene resolves, far above the
/// rounding of positions up to 1e6 m.
pub const SKIN: Real = 1e-9;

/// How a collider's surface responds to a particle that hits it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Response {
    /// The particle stops relative to the surface (`v_rel <- 0`).
    Sticky,
    /// The normal velocity is reversed and scaled by the coefficient of restitution `e` in
    /// \[0, 1\]: 0 is perfectly inelastic, 1 elastic.
    Restitution(Real),
}

/// A collider's surface: its response and its Coulomb friction coefficient.
///
/// ```
/// use mote_core::Material;
/// let bouncy = Material::restitution(0.8).with_friction(0.2);
/// let mud = Material::sticky();
/// # let _ = (bouncy, mud);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// The normal response.
    pub response: Response,
    /// Coulomb friction coefficient `mu >= 0` (0: frictionless).
    pub friction: Real,
}

impl Default for Material {
    /// Inelastic and frictionless.
    fn default() -> Self {
        Material::inelastic()
    }
}

impl Material {
    /// `v_rel <- 0` at impact.
    pub fn sticky() -> Self {
        Material {
            response: Response::Sticky,
            friction: 0.0,
        }
    }

    /// The normal velocity is removed (`e = 0`).
    pub fn inelastic() -> Self {
        Material::restitution(0.0)
    }

    /// The normal velocity is reversed (`e = 1`).
    pub fn elastic() -> Self {
        Material::restitution(1.0)
    }

    /// Coefficient of restitution `e` in \[0, 1\] (checked when the collider is added).
    pub fn restitution(e: Real) -> Self {
        Material {
            response: Response::Restitution(e),
            friction: 0.0,
        }
    }

    /// Sets the Coulomb friction coefficient `mu >= 0`.
    pub fn with_friction(mut self, mu: Real) -> Self {
        self.friction = mu;
        self
    }
}

/// A shape placed in the scene, static or moving with a prescribed velocity.
///
/// ```
/// use mote_core::{Collider, Material, Shape, Vec3};
/// # fn main() -> Result<(), mote_core::ShapeError> {
/// let ground = Collider::new(Shape::half_space(Vec3::y(), 0.0)?)
///     .with_material(Material::restitution(0.5).with_friction(0.3));
/// let drum = Collider::new(Shape::cylinder(0.5, 1.0)?)
///     .at(Vec3::new(0.0, 2.0, 0.0))
///     .rotated(Vec3::new(std::f64::consts::FRAC_PI_2, 0.0, 0.0))
///     .moving(Vec3::zeros(), Vec3::new(0.0, 0.0, 3.0));
/// # let _ = (ground, drum);
/// # Ok(()) }
/// ```
#[derive(Debug, Clone)]
pub struct Collider {
    pub(crate) shape: Shape,
    position: Vec3,
    orientation: Rot3,
    velocity: Vec3,
    angular_velocity: Vec3,
    pub(crate) material: Material,
}

impl Collider {
    /// A static collider of `shape` at the origin, unrotated, inelastic and frictionless.
    pub fn new(shape: Shape) -> Self {
        Collider {
            shape,
            position: Vec3::zeros(),
            orientation: Rot3::IDENTITY,
            velocity: Vec3::zeros(),
            angular_velocity: Vec3::zeros(),
            material: Material::default(),
        }
    }

    /// Places the collider's origin at `position` \[m\] (at time 0 for a moving one).
    pub fn at(mut self, position: Vec3) -> Self {
        self.position = position;
        self
    }

    /// Rotates the collider by `axis_angle` (axis times angle \[rad\]) about its origin.
    pub fn rotated(mut self, axis_angle: Vec3) -> Self {
        self.orientation = rotation(&axis_angle) * self.orientation;
        self
    }

    /// Makes the collider kinematic: it translates with `velocity` [m/s] and spins with
    /// `angular_velocity` [rad/s] (world axes) about its origin, whatever hits it.
    pub fn moving(mut self, velocity: Vec3, angular_velocity: Vec3) -> Self {
        self.velocity = velocity;
        self.angular_velocity = angular_velocity;
        self
    }

    /// Sets the surface material.
    pub fn with_material(mut self, material: Material) -> Self {
        self.material = material;
        self
    }

    /// The shape.
    pub fn shape(&self) -> &Shape {
        &self.shape
    }

    /// The material.
    pub fn material(&self) -> Material {
        self.material
    }

    /// The collider's origin at time 0 \[m\].
    pub fn position(&self) -> Vec3 {
        self.position
    }

    /// The collider's orientation at time 0, as axis times angle \[rad\].
    pub fn rotation(&self) -> Vec3 {
        shape::nalgebra(self.orientation.to_scaled_axis())
    }

    /// The prescribed linear velocity [m/s] and angular velocity [rad/s] (zero when static).
    pub fn motion(&self) -> (Vec3, Vec3) {
        (self.velocity, self.angular_velocity)
    }

    /// Whether the collider moves.
    pub fn is_kinematic(&self) -> bool {
        self.velocity != Vec3::zeros() || self.angular_velocity != Vec3::zeros()
    }

    /// The collider's origin at time `t` \[m\].
    pub fn position_at(&self, t: Real) -> Vec3 {
        self.position + self.velocity * t
    }

    /// The velocity [m/s] of the collider's material point at `x` \[m\] at time `t`.
    pub fn surface_velocity(&self, x: &Vec3, t: Real) -> Vec3 {
        self.velocity + self.angular_velocity.cross(&(x - self.position_at(t)))
    }

    /// The distance \[m\] from `x` to the collider's surface at time `t`, negative inside
    /// (an open mesh has no inside: the distance is then never negative).
    ///
    /// ```
    /// use mote_core::{Collider, Shape, Vec3};
    /// let ball = Collider::new(Shape::sphere(1.0).unwrap()).at(Vec3::new(0.0, 2.0, 0.0));
    /// assert!((ball.signed_distance(&Vec3::zeros(), 0.0) - 1.0).abs() < 1e-12);
    /// assert!((ball.signed_distance(&Vec3::new(0.0, 2.5, 0.0), 0.0) + 0.5).abs() < 1e-12);
    /// ```
    pub fn signed_distance(&self, x: &Vec3, t: Real) -> Real {
        let p = self.pose_at(t).inverse_transform_point(glam(x));
        self.shape.local_signed_distance(p)
    }

    /// The pose of the parry shape at time `t`.
    pub(crate) fn pose_at(&self, t: Real) -> Pose {
        let spin = if self.angular_velocity == Vec3::zeros() {
            self.orientation
        } else {
            rotation(&(self.angular_velocity * t)) * self.orientation
        };
        Pose::from_parts(glam(&self.position_at(t)), spin) * self.shape.local
    }

    /// Checks the collider's numbers; `index` names it in the error.
    pub(crate) fn validate(&self, index: usize) -> Result<(), SceneError> {
        let bad = |parameter: &'static str, value: Real| SceneError::InvalidCollider {
            collider: index,
            parameter,
            value,
        };
        for (name, v) in [
            ("position", self.position),
            ("velocity", self.velocity),
            ("angular_velocity", self.angular_velocity),
        ] {
            if let Some(&c) = v.iter().find(|c| !c.is_finite()) {
                return Err(bad(name, c));
            }
        }
        if !self.orientation.is_finite() {
            return Err(bad("rotation", Real::NAN));
        }
        if let Response::Restitution(e) = self.material.response {
            if !(0.0..=1.0).contains(&e) {
                return Err(bad("restitution", e));
            }
        }
        let mu = self.material.friction;
        if !(mu.is_finite() && mu >= 0.0) {
            return Err(bad("friction", mu));
        }
        Ok(())
    }
}
