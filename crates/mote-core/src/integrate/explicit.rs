//! Explicit methods: each step evaluates forces a fixed number of times and does no solve.

use crate::error::StepError;
use crate::math::{Real, Vec3};
use crate::scene::Scene;
use crate::state::State;
use crate::stats::StepStats;

use super::forces::{self, force_failure};
use super::{Integrator, Prepared, check_step, finish_step, next_stamp};

/// Acceleration `f/m` from force and inverse mass; exactly zero for a pinned particle, even
/// when the force on it has overflowed (so only free particles can report divergence).
#[inline(always)]
fn accel(f: &Vec3, inverse_mass: Real) -> Vec3 {
    if inverse_mass > 0.0 {
        f * inverse_mass
    } else {
        Vec3::zeros()
    }
}

/// Buffers shared by the explicit methods, sized for one scene, and its collision pass.
#[derive(Debug, Clone, Default)]
struct Buffers {
    prepared: Prepared,
    f: Vec<Vec3>,
}

impl Buffers {
    /// Builds for `scene` unless already built for its layout; true when it did.
    fn prepare(&mut self, scene: &Scene) -> bool {
        if !self.prepared.prepare(scene) {
            return false;
        }
        self.f = vec![Vec3::zeros(); scene.particle_count()];
        true
    }
}

/// The [`Integrator`] impl of an explicit method with inherent `prepare_for` and `advance`.
macro_rules! explicit_integrator {
    ($ty:ident, $name:literal, $limit:expr) => {
        impl Integrator for $ty {
            fn name(&self) -> &'static str {
                $name
            }
            fn is_implicit(&self) -> bool {
                false
            }
            fn stability_limit(&self) -> Option<Real> {
                Some($limit)
            }
            fn prepare(&mut self, scene: &Scene) {
                self.prepare_for(scene);
            }
            fn step(
                &mut self,
                scene: &Scene,
                state: &State,
                out: &mut State,
                dt: Real,
            ) -> Result<StepStats, StepError> {
                check_step(scene, state, dt)?;
                self.prepare_for(scene);
                self.advance(scene, state, out, dt)
            }
        }
    };
}

/// Forward (explicit) Euler: `x' = x + dt v`, `v' = v + dt f(x, v)/m`.
///
/// First order; its energy grows by about `1 + w^2 dt^2` per step on an oscillator of angular
/// frequency `w`, so it is unstable on any undamped oscillation. Kept for teaching and
/// comparison.
#[derive(Debug, Clone, Default)]
pub struct ForwardEuler {
    buffers: Buffers,
}

impl ForwardEuler {
    /// Forward Euler.
    pub fn new() -> Self {
        Self::default()
    }

    /// Builds the buffers for `scene` unless they fit it.
    fn prepare_for(&mut self, scene: &Scene) {
        self.buffers.prepare(scene);
    }

    /// The step, its arguments checked and the buffers prepared.
    fn advance(
        &mut self,
        scene: &Scene,
        state: &State,
        out: &mut State,
        dt: Real,
    ) -> Result<StepStats, StepError> {
        out.advance_from(state, dt);
        let f = &mut self.buffers.f;
        let (x, v) = (state.positions(), state.velocities());
        forces::total(scene, state.time(), x, v, f).map_err(|e| force_failure(out.step(), e))?;
        let (xo, vo) = out.parts_mut();
        for i in 0..x.len() {
            xo[i] = x[i] + v[i] * dt;
            vo[i] = v[i] + accel(&f[i], scene.inverse_masses()[i]) * dt;
        }
        let mut stats = StepStats::explicit(1);
        finish_step(&self.buffers.prepared, scene, state, out, dt, &mut stats)?;
        Ok(stats)
    }
}

explicit_integrator!(ForwardEuler, "forward Euler", 0.0);

/// Symplectic (semi-implicit) Euler: `v' = v + dt f(x, v)/m`, `x' = x + dt v'`.
///
/// First order, symplectic: the energy of an undamped oscillator stays bounded while
/// `dt < 2/w`, and it blows up above. The cheapest stable explicit method.
#[derive(Debug, Clone, Default)]
pub struct SymplecticEuler {
    buffers: Buffers,
}

impl SymplecticEuler {
    /// Symplectic Euler.
    pub fn new() -> Self {
        Self::default()
    }

    /// Builds the buffers for `scene` unless they fit it.
    fn prepare_for(&mut self, scene: &Scene) {
        self.buffers.prepare(scene);
    }

    /// The step, its arguments checked and the buffers prepared.
    fn advance(
        &mut self,
        scene: &Scene,
        state: &State,
        out: &mut State,
        dt: Real,
    ) -> Result<StepStats, StepError> {
        out.advance_from(state, dt);
        let f = &mut self.buffers.f;
        let (x, v) = (state.positions(), state.velocities());
        forces::total(scene, state.time(), x, v, f).map_err(|e| force_failure(out.step(), e))?;
        let (xo, vo) = out.parts_mut();
        for i in 0..x.len() {
            vo[i] = v[i] + accel(&f[i], scene.inverse_masses()[i]) * dt;
            xo[i] = x[i] + vo[i] * dt;
        }
        let mut stats = StepStats::explicit(1);
        finish_step(&self.buffers.prepared, scene, state, out, dt, &mut stats)?;
        Ok(stats)
    }
}

explicit_integrator!(SymplecticEuler, "symplectic Euler", 2.0);

/// Velocity Verlet (leapfrog): `v+ = v + dt/2 a(x, v)`, `x' = x + dt v+`,
/// `v' = v+ + dt/2 a(x', v+)`.
///
/// Second order and symplectic for position-dependent forces, with one force evaluation per
/// step: the acceleration at the end of a step is kept for the start of the next, as long as
/// the next step starts from the state this integrator wrote. Velocity-dependent forces
/// (dampers, drag) are evaluated at the half-step velocity `v+`, which makes their
/// contribution first order; and since `a(x', v+)` is then not `a(x', v')`, a scene with
/// dampers, drag or user forces (which may depend on velocity) evaluates `a(x, v)` afresh
/// every step (two evaluations), so that a step depends on the state alone and a run resumed
/// from a saved state repeats bit for bit.
#[derive(Debug, Clone, Default)]
pub struct VelocityVerlet {
    buffers: Buffers,
    /// Stamp of the state whose acceleration `buffers.f` holds (as a force), 0 if none.
    cached: u64,
}

impl VelocityVerlet {
    /// Velocity Verlet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Builds the buffers for `scene` unless they fit it.
    fn prepare_for(&mut self, scene: &Scene) {
        if self.buffers.prepare(scene) {
            self.cached = 0;
        }
    }

    /// The step, its arguments checked and the buffers prepared.
    fn advance(
        &mut self,
        scene: &Scene,
        state: &State,
        out: &mut State,
        dt: Real,
    ) -> Result<StepStats, StepError> {
        let mut evaluations = 0;
        let (x, v) = (state.positions(), state.velocities());
        let f = &mut self.buffers.f;
        let step = state.step() + 1;
        let reusable = !scene.has_dampers() && scene.drag() == 0.0 && scene.force_count() == 0;
        if !reusable || state.stamp == 0 || state.stamp != self.cached {
            forces::total(scene, state.time(), x, v, f).map_err(|e| force_failure(step, e))?;
            evaluations += 1;
        }
        self.cached = 0;
        out.advance_from(state, dt);
        let w = scene.inverse_masses();
        let half = 0.5 * dt;
        {
            let (xo, vo) = out.parts_mut();
            for i in 0..x.len() {
                vo[i] = v[i] + accel(&f[i], w[i]) * half;
                xo[i] = x[i] + vo[i] * dt;
            }
        }
        let t = out.time();
        {
            let (xo, vo) = out.parts_mut();
            forces::total(scene, t, xo, vo, f).map_err(|e| force_failure(step, e))?;
            evaluations += 1;
            for i in 0..x.len() {
                vo[i] += accel(&f[i], w[i]) * half;
            }
        }
        let mut stats = StepStats::explicit(evaluations);
        // The force at the end of the step is kept for the next one, unless a collision
        // moved the particles it was evaluated at.
        if !finish_step(&self.buffers.prepared, scene, state, out, dt, &mut stats)? {
            out.stamp = next_stamp();
            self.cached = out.stamp;
        }
        Ok(stats)
    }
}

explicit_integrator!(VelocityVerlet, "velocity Verlet", 2.0);

/// The classical fourth-order Runge-Kutta method on `(x, v)`: four force evaluations per
/// step, for accuracy comparisons. Not symplectic: on an undamped oscillator its energy
/// decays slowly (as `dt^6` per period).
#[derive(Debug, Clone, Default)]
pub struct Rk4 {
    buffers: Buffers,
    xs: Vec<Vec3>,
    vs: Vec<Vec3>,
}

impl Rk4 {
    /// Classical Runge-Kutta.
    pub fn new() -> Self {
        Self::default()
    }

    /// Builds the buffers for `scene` unless they fit it.
    fn prepare_for(&mut self, scene: &Scene) {
        if self.buffers.prepare(scene) {
            self.xs = vec![Vec3::zeros(); scene.particle_count()];
            self.vs = vec![Vec3::zeros(); scene.particle_count()];
        }
    }

    /// The step, its arguments checked and the buffers prepared.
    fn advance(
        &mut self,
        scene: &Scene,
        state: &State,
        out: &mut State,
        dt: Real,
    ) -> Result<StepStats, StepError> {
        out.advance_from(state, dt);
        let step = out.step();
        let (x, v) = (state.positions(), state.velocities());
        let w = scene.inverse_masses();
        let (xs, vs, f) = (&mut self.xs, &mut self.vs, &mut self.buffers.f);
        let (xo, vo) = out.parts_mut();
        // Stage i evaluates the force at (xs, vs) = (x + c dt k_x, v + c dt k_v) of the
        // previous stage; out accumulates sum b_i k_i, with k_x = vs and k_v = f/m.
        xs.copy_from_slice(x);
        vs.copy_from_slice(v);
        for (stage, (c, b)) in [(0.0, 1.0), (0.5, 2.0), (0.5, 2.0), (1.0, 1.0)]
            .into_iter()
            .enumerate()
        {
            if stage > 0 {
                for i in 0..x.len() {
                    xs[i] = x[i] + vs[i] * (c * dt);
                    vs[i] = v[i] + accel(&f[i], w[i]) * (c * dt);
                }
            }
            forces::total(scene, state.time() + c * dt, xs, vs, f)
                .map_err(|e| force_failure(step, e))?;
            for i in 0..x.len() {
                if stage == 0 {
                    xo[i] = vs[i];
                    vo[i] = accel(&f[i], w[i]);
                } else {
                    xo[i] += vs[i] * b;
                    vo[i] += accel(&f[i], w[i]) * b;
                }
            }
        }
        let sixth = dt / 6.0;
        for i in 0..x.len() {
            xo[i] = x[i] + xo[i] * sixth;
            vo[i] = v[i] + vo[i] * sixth;
        }
        let mut stats = StepStats::explicit(4);
        finish_step(&self.buffers.prepared, scene, state, out, dt, &mut stats)?;
        Ok(stats)
    }
}

explicit_integrator!(Rk4, "RK4", 2.0 * std::f64::consts::SQRT_2);
