//! The total force of a scene: gravity, drag, springs with dampers, user forces.
//!
//! Each kind is evaluated only when the scene has it: a scene without springs runs no spring
//! loop, a scene without drag no drag term.

use crate::error::{ForceError, ForceFault, StepError};
use crate::forces::spring;
use crate::math::{Real, Vec3};
use crate::scene::Scene;

/// A user force failed: its index and its error.
pub(crate) type UserForceFailure = (usize, ForceError);

/// The [`StepError`] for a failed user force in step `step`.
pub(crate) fn force_failure(step: u64, (force, source): UserForceFailure) -> StepError {
    StepError::Force {
        step,
        force,
        source,
    }
}

/// Sets `f` to the external and drag forces: `m g - c_air v` (no springs, no user forces).
#[inline]
pub(crate) fn set_external(scene: &Scene, v: &[Vec3], f: &mut [Vec3]) {
    let g = scene.gravity();
    let drag = scene.drag();
    let m = scene.masses();
    if drag > 0.0 {
        for ((fi, &mi), vi) in f.iter_mut().zip(m).zip(v) {
            *fi = g * mi - vi * drag;
        }
    } else {
        for (fi, &mi) in f.iter_mut().zip(m) {
            *fi = g * mi;
        }
    }
}

/// Adds the spring and damper forces at `(x, v)` into `f`.
#[inline]
pub(crate) fn add_springs(scene: &Scene, x: &[Vec3], v: &[Vec3], f: &mut [Vec3]) {
    for link in scene.links() {
        let (a, b) = (link.a(), link.b());
        if let Some(fa) = spring::force(link, &x[a], &x[b], &v[a], &v[b]) {
            f[a] += fa;
            f[b] -= fa;
        }
    }
}

/// Adds every user force at `(t, x, v)` into `f`. A force that makes a finite `f` non-finite
/// fails with [`ForceFault::NonFiniteForce`], naming it (a non-finite `f` before the user
/// forces is the state's divergence, reported by the integrator).
#[inline]
pub(crate) fn add_user(
    scene: &Scene,
    t: Real,
    x: &[Vec3],
    v: &[Vec3],
    f: &mut [Vec3],
) -> Result<(), UserForceFailure> {
    let check = first_non_finite(f).is_none();
    for (index, force) in scene.forces().iter().enumerate() {
        force.add_forces(t, x, v, f).map_err(|e| (index, e))?;
        if let Some(particle) = first_non_finite(f).filter(|_| check) {
            return Err((index, Box::new(ForceFault::NonFiniteForce { particle })));
        }
    }
    Ok(())
}

/// The first entry of `f` with a non-finite component.
fn first_non_finite(f: &[Vec3]) -> Option<usize> {
    f.iter().position(|fi| !fi.iter().all(|c| c.is_finite()))
}

/// Sets `f` to the total force \[N\] at `(t, x, v)`.
pub(crate) fn total(
    scene: &Scene,
    t: Real,
    x: &[Vec3],
    v: &[Vec3],
    f: &mut [Vec3],
) -> Result<(), UserForceFailure> {
    set_external(scene, v, f);
    if scene.spring_count() > 0 {
        add_springs(scene, x, v, f);
    }
    if scene.force_count() > 0 {
        add_user(scene, t, x, v, f)?;
    }
    Ok(())
}
