//! The dynamic state: time, step count, positions and velocities in flat arrays.

use crate::math::{Real, Vec3};

/// Time `t` \[s\], step count, positions `x` \[m\] and velocities `v` [m/s] of every particle.
///
/// Positions and velocities are flat arrays of [`Vec3`] (shape (N, 3), contiguous `f64`).
/// A state is produced by [`crate::Scene::initial_state`] and advanced by an
/// [`crate::Integrator`]; changing it through the `_mut` accessors is allowed and makes
/// integrators drop any value they cached from the previous step.
#[derive(Debug, PartialEq)]
pub struct State {
    t: Real,
    step: u64,
    x: Vec<Vec3>,
    v: Vec<Vec3>,
    /// Non-zero when this state was written by an integrator that may have cached values for it.
    pub(crate) stamp: u64,
}

impl Clone for State {
    fn clone(&self) -> Self {
        State {
            t: self.t,
            step: self.step,
            x: self.x.clone(),
            v: self.v.clone(),
            stamp: self.stamp,
        }
    }

    /// Copies `source` into the arrays already held (no allocation when the sizes match).
    fn clone_from(&mut self, source: &Self) {
        self.t = source.t;
        self.step = source.step;
        self.x.clone_from(&source.x);
        self.v.clone_from(&source.v);
        self.stamp = source.stamp;
    }
}

impl State {
    /// A state at time `t` with the given positions \[m\] and velocities [m/s].
    ///
    /// # Panics
    /// If the two arrays differ in length.
    pub fn new(t: Real, positions: Vec<Vec3>, velocities: Vec<Vec3>) -> Self {
        assert_eq!(
            positions.len(),
            velocities.len(),
            "positions and velocities must have the same length"
        );
        State {
            t,
            step: 0,
            x: positions,
            v: velocities,
            stamp: 0,
        }
    }

    /// Time \[s\].
    pub fn time(&self) -> Real {
        self.t
    }

    /// Number of steps taken to reach this state.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// Number of particles.
    pub fn particle_count(&self) -> usize {
        self.x.len()
    }

    /// Positions \[m\], one per particle.
    pub fn positions(&self) -> &[Vec3] {
        &self.x
    }

    /// Velocities [m/s], one per particle.
    pub fn velocities(&self) -> &[Vec3] {
        &self.v
    }

    /// Mutable positions \[m\].
    pub fn positions_mut(&mut self) -> &mut [Vec3] {
        self.stamp = 0;
        &mut self.x
    }

    /// Mutable velocities [m/s].
    pub fn velocities_mut(&mut self) -> &mut [Vec3] {
        self.stamp = 0;
        &mut self.v
    }

    /// Sets the time \[s\].
    pub fn set_time(&mut self, t: Real) {
        self.stamp = 0;
        self.t = t;
    }

    /// Sets the step count.
    pub fn set_step(&mut self, step: u64) {
        self.step = step;
    }

    /// Both arrays, for integrators: positions and velocities mutably, time and step.
    pub(crate) fn parts_mut(&mut self) -> (&mut [Vec3], &mut [Vec3]) {
        (&mut self.x, &mut self.v)
    }

    /// Makes `self` the successor of `prev` after a step of `dt`: same size, time advanced,
    /// step count incremented.
    pub(crate) fn advance_from(&mut self, prev: &State, dt: Real) {
        if self.x.len() != prev.x.len() {
            self.x.resize(prev.x.len(), Vec3::zeros());
            self.v.resize(prev.v.len(), Vec3::zeros());
        }
        self.t = prev.t + dt;
        self.step = prev.step + 1;
        self.stamp = 0;
    }

    /// The first particle whose position or velocity is not finite.
    pub fn first_non_finite(&self) -> Option<(usize, crate::error::Quantity)> {
        first_non_finite(&self.x, &self.v)
    }
}

/// The first index at which `x` or `v` has a non-finite component.
pub(crate) fn first_non_finite(x: &[Vec3], v: &[Vec3]) -> Option<(usize, crate::error::Quantity)> {
    for (i, (xi, vi)) in x.iter().zip(v).enumerate() {
        if !xi.iter().all(|c| c.is_finite()) {
            return Some((i, crate::error::Quantity::Position));
        }
        if !vi.iter().all(|c| c.is_finite()) {
            return Some((i, crate::error::Quantity::Velocity));
        }
    }
    None
}
