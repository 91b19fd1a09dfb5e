//! Explicit methods: each step evaluates forces a fixed number of times and does no solve.

use crate::error::StepError;

use crate::math::{Real, Vec3};
use crate::scene::Scene;
use crate::state::State;
use crate::stats::StepStats;

use super::forces::{self, force_failure};
use super::sweep::{Planes, Sink, Sweep, by_particle};
use super::{Integrator, Prepared, Written, check_step, finish_step, finish_swept, next_stamp};

/// Acceleration `f/m` from force and inverse mass; exactly zero for a pinned particle, even
/// when the force on it has overflowed (so only free particles can report divergence).
#[inline(always)]
pub(super) fn accel(f: &Vec3, inverse_mass: Real) -> Vec3 {
    if inverse_mass > 0.0 {
        f * inverse_mass
    } else {
        Vec3::zeros()
    }
}

/// Whether a sum of the components of finite values is finite: false for any NaN or
/// infinity among them (or, as a false alarm, a sum that overflows).
#[inline(always)]
fn finite_sum(a: &Vec3, b: &Vec3) -> bool {
    (a.x + a.y + a.z + b.x + b.y + b.z).is_finite()
}

/// Buffers shared by the explicit methods, sized for one scene, and its collision pass.
#[derive(Debug, Clone, Default)]
struct Buffers {
    prepared: Prepared,
    /// The plan of the fused force sweep (scenes without user forces).
    sweep: Sweep,
    /// Forces \[N\] per particle, for scenes the sweep cannot do (sized on first use).
    f: Vec<Vec3>,
}

impl Buffers {
    /// Builds for `scene` unless already built for its layout; true when it did.
    fn prepare(&mut self, scene: &Scene) -> bool {
        if !self.prepared.prepare(scene) {
            return false;
        }
        self.f = Vec::new();
        true
    }

    /// Whether this step can sweep (planned for the current thread count).
    fn sweeps(&mut self, scene: &Scene) -> bool {
        self.sweep.prepare(scene, rayon::current_num_threads())
    }

    /// The force buffer, sized for `scene`.
    fn forces(&mut self, scene: &Scene) -> &mut Vec<Vec3> {
        self.f.resize(scene.particle_count(), Vec3::zeros());
        &mut self.f
    }

    /// A step of a method with one force evaluation, `update` taking a particle's position,
    /// velocity and acceleration to its end of step: swept, or by the plain loops.
    fn one_evaluation<U>(
        &mut self,
        scene: &Scene,
        state: &State,
        out: &mut State,
        dt: Real,
        update: U,
    ) -> Result<StepStats, StepError>
    where
        U: Fn(&Vec3, &Vec3, Vec3) -> (Vec3, Vec3) + Copy + Send,
    {
        out.advance_from(state, dt);
        let mut stats = StepStats::explicit(1);
        if self.sweeps(scene) {
            let planes = self.prepared.sweep_planes(scene);
            let written = sweep_update(&mut self.sweep, scene, state, out, planes, update);
            finish_swept(&self.prepared, scene, state, out, dt, &mut stats, written)?;
            return Ok(stats);
        }
        let step = out.step();
        let f = self.forces(scene);
        let (x, v) = (state.positions(), state.velocities());
        forces::total(scene, state.time(), x, v, f).map_err(|e| force_failure(step, e))?;
        let (xo, vo) = out.parts_mut();
        let w = scene.inverse_masses();
        for i in 0..x.len() {
            (xo[i], vo[i]) = update(&x[i], &v[i], accel(&f[i], w[i]));
        }
        finish_step(&self.prepared, scene, state, out, dt, &mut stats)?;
        Ok(stats)
    }
}

/// The sink of a one-evaluation update: from `(x, v)` and the acceleration, the particle's
/// next position and velocity, written to `(xo, vo)`.
/// It also tests each moved particle against the static half-spaces `planes`, so that the
/// collision pass can be left out where none comes near.
/// `PLANES` says whether there are half-spaces to test (the test is compiled out without).
struct Update<'a, U, const PLANES: bool> {
    x: &'a [Vec3],
    v: &'a [Vec3],
    w: &'a [Real],
    xo: &'a mut [Vec3],
    vo: &'a mut [Vec3],
    update: U,
    finite: bool,
    planes: Planes<'a>,
    clear: bool,
}

impl<'a, U, const PLANES: bool> Update<'a, U, PLANES> {
    fn new(
        scene: &'a Scene,
        state: &'a State,
        out: &'a mut State,
        planes: Planes<'a>,
        update: U,
    ) -> Self {
        let (xo, vo) = out.parts_mut();
        Update {
            x: state.positions(),
            v: state.velocities(),
            w: scene.inverse_masses(),
            xo,
            vo,
            update,
            finite: true,
            planes,
            clear: !planes.is_empty(),
        }
    }
}

impl<U, const PLANES: bool> Sink for Update<'_, U, PLANES>
where
    U: Fn(&Vec3, &Vec3, Vec3) -> (Vec3, Vec3) + Copy + Send,
{
    fn positions(&self) -> &[Vec3] {
        self.x
    }
    fn velocities(&self) -> &[Vec3] {
        self.v
    }
    #[inline(always)]
    fn take(&mut self, k: usize, f: Vec3) {
        let (x, v) = (self.update)(&self.x[k], &self.v[k], accel(&f, self.w[k]));
        self.finite &= finite_sum(&x, &v);
        // Without a branch on `clear` (it would split the update's straight-line code).
        #[cfg(feature = "collision")]
        if PLANES {
            self.clear &= self.planes.keep_clear(self.w[k], &self.x[k], &x);
        }
        self.xo[k] = x;
        self.vo[k] = v;
    }
    #[inline(always)]
    fn take4(&mut self, k: usize, f: &[[Real; 4]; 3]) {
        // Four takes on the window `k..k + 4`, its bounds checked once.
        let r = k..k + 4;
        // The updates as without planes, then the four particles' plane tests apart: inside
        // the updates the tests added 65 instructions per particle-step (callgrind, cloth-150,
        // one thread, a ground plane the cloth never reaches), apart from them 26.
        let mut window = Update::<_, false> {
            x: &self.x[r.clone()],
            v: &self.v[r.clone()],
            w: &self.w[r.clone()],
            xo: &mut self.xo[r.clone()],
            vo: &mut self.vo[r.clone()],
            update: self.update,
            finite: self.finite,
            planes: self.planes,
            clear: self.clear,
        };
        for (t, f) in by_particle(f).into_iter().enumerate() {
            window.take(t, f);
        }
        self.finite = window.finite;
        #[cfg(feature = "collision")]
        if PLANES {
            let (x, w, xo) = (&self.x[r.clone()], &self.w[r.clone()], &self.xo[r]);
            for t in 0..4 {
                self.clear &= self.planes.keep_clear(w[t], &x[t], &xo[t]);
            }
        }
    }
    fn split_at(self, k: usize) -> (Self, Self) {
        let (x, xx) = self.x.split_at(k);
        let (v, vv) = self.v.split_at(k);
        let (w, ww) = self.w.split_at(k);
        let (xo, xxo) = self.xo.split_at_mut(k);
        let (vo, vvo) = self.vo.split_at_mut(k);
        let part = |x, v, w, xo, vo| Update {
            x,
            v,
            w,
            xo,
            vo,
            update: self.update,
            finite: self.finite,
            planes: self.planes,
            clear: self.clear,
        };
        (part(x, v, w, xo, vo), part(xx, vv, ww, xxo, vvo))
    }
    fn finite(&self) -> bool {
        self.finite
    }
    fn clear(&self) -> bool {
        self.clear
    }
}

/// Sweeps `scene` into an [`Update`] of `state` into `out` by `update`, testing the moved
/// particles against `planes` (half-spaces and radius, [`Prepared::sweep_planes`]) if any.
fn sweep_update<U>(
    sweep: &mut Sweep,
    scene: &Scene,
    state: &State,
    out: &mut State,
    planes: Planes<'_>,
    update: U,
) -> Written
where
    U: Fn(&Vec3, &Vec3, Vec3) -> (Vec3, Vec3) + Copy + Send,
{
    if planes.is_empty() {
        sweep.run(
            scene,
            Update::<_, false>::new(scene, state, out, planes, update),
        )
    } else {
        sweep.run(
            scene,
            Update::<_, true>::new(scene, state, out, planes, update),
        )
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
        let update = move |x: &Vec3, v: &Vec3, a: Vec3| (x + v * dt, v + a * dt);
        self.buffers.one_evaluation(scene, state, out, dt, update)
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
        let update = move |x: &Vec3, v: &Vec3, a: Vec3| {
            let v = v + a * dt;
            (x + v * dt, v)
        };
        self.buffers.one_evaluation(scene, state, out, dt, update)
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
        let step = state.step() + 1;
        let reusable = !scene.has_dampers() && scene.drag() == 0.0 && scene.force_count() == 0;
        let fresh = !reusable || state.stamp == 0 || state.stamp != self.cached;
        self.cached = 0;
        let half = 0.5 * dt;
        let kick_drift = move |x: &Vec3, v: &Vec3, a: Vec3| {
            let v = v + a * half;
            (x + v * dt, v)
        };
        let w = scene.inverse_masses();
        let written = if self.buffers.sweeps(scene) {
            out.advance_from(state, dt);
            // The positions are final after the drift: the test against the static
            // half-spaces is made there.
            let planes = self.buffers.prepared.sweep_planes(scene);
            let clear = if fresh {
                evaluations += 1;
                let sweep = &mut self.buffers.sweep;
                sweep_update(sweep, scene, state, out, planes, kick_drift).clear
            } else if planes.is_empty() {
                let (x, v) = (state.positions(), state.velocities());
                let f = &self.buffers.f;
                let (xo, vo) = out.parts_mut();
                for i in 0..x.len() {
                    (xo[i], vo[i]) = kick_drift(&x[i], &v[i], accel(&f[i], w[i]));
                }
                false
            } else {
                let f = &self.buffers.f;
                let mut sink = Update::<_, true>::new(scene, state, out, planes, kick_drift);
                for (i, &fi) in f.iter().enumerate() {
                    sink.take(i, fi);
                }
                sink.clear
            };
            if reusable {
                self.buffers.forces(scene);
            }
            let Buffers { sweep, f, .. } = &mut self.buffers;
            let store = reusable.then_some(f.as_mut_slice());
            let (xo, vo) = out.parts_mut();
            let sink = Kick {
                x: xo,
                v: vo,
                w,
                half,
                store,
                finite: true,
            };
            evaluations += 1;
            Written {
                clear,
                ..sweep.run(scene, sink)
            }
        } else {
            let (x, v) = (state.positions(), state.velocities());
            let f = self.buffers.forces(scene);
            if fresh {
                forces::total(scene, state.time(), x, v, f).map_err(|e| force_failure(step, e))?;
                evaluations += 1;
            }
            out.advance_from(state, dt);
            let t = out.time();
            let (xo, vo) = out.parts_mut();
            for i in 0..x.len() {
                (xo[i], vo[i]) = kick_drift(&x[i], &v[i], accel(&f[i], w[i]));
            }
            forces::total(scene, t, xo, vo, f).map_err(|e| force_failure(step, e))?;
            evaluations += 1;
            for i in 0..x.len() {
                vo[i] += accel(&f[i], w[i]) * half;
            }
            Written {
                finite: false,
                clear: false,
            }
        };
        let mut stats = StepStats::explicit(evaluations);
        // The force at the end of the step is kept for the next one, unless a collision
        // moved the particles it was evaluated at.
        let prepared = &self.buffers.prepared;
        if !finish_swept(prepared, scene, state, out, dt, &mut stats, written)? {
            out.stamp = next_stamp();
            self.cached = out.stamp;
        }
        Ok(stats)
    }
}

/// The sink of velocity Verlet's second half kick, in place: `v += a dt/2` at the positions
/// `x` the forces are taken at; keeps the force for the next step when `store` is given.
struct Kick<'a> {
    x: &'a [Vec3],
    v: &'a mut [Vec3],
    w: &'a [Real],
    half: Real,
    store: Option<&'a mut [Vec3]>,
    finite: bool,
}

impl Sink for Kick<'_> {
    fn positions(&self) -> &[Vec3] {
        self.x
    }
    fn velocities(&self) -> &[Vec3] {
        self.v
    }
    #[inline(always)]
    fn take(&mut self, k: usize, f: Vec3) {
        self.v[k] += accel(&f, self.w[k]) * self.half;
        self.finite &= finite_sum(&self.x[k], &self.v[k]);
        if let Some(store) = &mut self.store {
            store[k] = f;
        }
    }
    #[inline(always)]
    fn take4(&mut self, k: usize, f: &[[Real; 4]; 3]) {
        // Four takes on the window `k..k + 4`, its bounds checked once.
        let r = k..k + 4;
        let mut window = Kick {
            x: &self.x[r.clone()],
            v: &mut self.v[r.clone()],
            w: &self.w[r.clone()],
            half: self.half,
            store: self.store.as_deref_mut().map(|store| &mut store[r]),
            finite: self.finite,
        };
        for (t, f) in by_particle(f).into_iter().enumerate() {
            window.take(t, f);
        }
        self.finite = window.finite;
    }
    fn split_at(self, k: usize) -> (Self, Self) {
        let (x, xx) = self.x.split_at(k);
        let (v, vv) = self.v.split_at_mut(k);
        let (w, ww) = self.w.split_at(k);
        let (store, sstore) = match self.store {
            Some(f) => {
                let (f, ff) = f.split_at_mut(k);
                (Some(f), Some(ff))
            }
            None => (None, None),
        };
        let part = |x, v, w, store| Kick {
            x,
            v,
            w,
            half: self.half,
            store,
            finite: self.finite,
        };
        (part(x, v, w, store), part(xx, vv, ww, sstore))
    }
    fn finite(&self) -> bool {
        self.finite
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
        if self.buffers.sweeps(scene) {
            let (xo, vo) = out.parts_mut();
            let mut stage = Stage {
                x: state.positions(),
                v: state.velocities(),
                xs: &mut self.xs,
                vs: &mut self.vs,
                w: scene.inverse_masses(),
                xo,
                vo,
                stage: 0,
                dt,
                finite: true,
                planes: self.buffers.prepared.sweep_planes(scene),
                clear: false,
            };
            let mut written = Written {
                finite: true,
                clear: false,
            };
            for k in 0..4 {
                stage.stage = k;
                // The last stage's report: its values are the step's.
                written = self.buffers.sweep.run(scene, stage.reborrow());
            }
            let mut stats = StepStats::explicit(4);
            finish_swept(
                &self.buffers.prepared,
                scene,
                state,
                out,
                dt,
                &mut stats,
                written,
            )?;
            return Ok(stats);
        }
        let step = out.step();
        let (x, v) = (state.positions(), state.velocities());
        let w = scene.inverse_masses();
        let f = self.buffers.forces(scene);
        let (xs, vs) = (&mut self.xs, &mut self.vs);
        let (xo, vo) = out.parts_mut();
        // Stage i evaluates the force at (xs, vs) = (x + c dt k_x, v + c dt k_v) of the
        // previous stage; out accumulates sum b_i k_i, with k_x = vs and k_v = f/m.
        xs.copy_from_slice(x);
        vs.copy_from_slice(v);
        for (stage, (c, b)) in RK4_STAGES.into_iter().enumerate() {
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

/// The nodes `c` and weights `b` of classical Runge-Kutta's four stages.
const RK4_STAGES: [(Real, Real); 4] = [(0.0, 1.0), (0.5, 2.0), (0.5, 2.0), (1.0, 1.0)];

/// The sink of one Runge-Kutta stage: the force at the stage state `(xs, vs)` (the state
/// `(x, v)` itself at stage 0) gives `k_v = f/m` (`k_x = vs`); `(xo, vo)` accumulates
/// `sum b k`, and `(xs, vs)` becomes the next stage's state in place; the last stage writes
/// the step's end, `x + dt/6 sum b k_x`.
struct Stage<'a> {
    x: &'a [Vec3],
    v: &'a [Vec3],
    xs: &'a mut [Vec3],
    vs: &'a mut [Vec3],
    w: &'a [Real],
    xo: &'a mut [Vec3],
    vo: &'a mut [Vec3],
    stage: usize,
    dt: Real,
    finite: bool,
    /// The static half-spaces and radius the last stage tests each particle against, as
    /// [`Update`] does.
    planes: Planes<'a>,
    clear: bool,
}

impl Stage<'_> {
    /// The same sink, borrowed for one sweep.
    fn reborrow(&mut self) -> Stage<'_> {
        Stage {
            x: self.x,
            v: self.v,
            xs: self.xs,
            vs: self.vs,
            w: self.w,
            xo: self.xo,
            vo: self.vo,
            stage: self.stage,
            dt: self.dt,
            finite: true,
            planes: self.planes,
            clear: !self.planes.is_empty(),
        }
    }
}

impl Sink for Stage<'_> {
    fn positions(&self) -> &[Vec3] {
        if self.stage == 0 { self.x } else { self.xs }
    }
    fn velocities(&self) -> &[Vec3] {
        if self.stage == 0 { self.v } else { self.vs }
    }
    #[inline(always)]
    fn take(&mut self, k: usize, f: Vec3) {
        let a = accel(&f, self.w[k]);
        let vs = if self.stage == 0 {
            self.v[k]
        } else {
            self.vs[k]
        };
        let b = RK4_STAGES[self.stage].1;
        if self.stage == 0 {
            self.xo[k] = vs;
            self.vo[k] = a;
        } else {
            self.xo[k] += vs * b;
            self.vo[k] += a * b;
        }
        if self.stage < 3 {
            let c = RK4_STAGES[self.stage + 1].0;
            self.xs[k] = self.x[k] + vs * (c * self.dt);
            self.vs[k] = self.v[k] + a * (c * self.dt);
        } else {
            let sixth = self.dt / 6.0;
            self.xo[k] = self.x[k] + self.xo[k] * sixth;
            self.vo[k] = self.v[k] + self.vo[k] * sixth;
            self.finite &= finite_sum(&self.xo[k], &self.vo[k]);
            #[cfg(feature = "collision")]
            if self.clear {
                self.clear = self.planes.keep_clear(self.w[k], &self.x[k], &self.xo[k]);
            }
        }
    }
    #[inline(always)]
    fn take4(&mut self, k: usize, f: &[[Real; 4]; 3]) {
        // Four takes on the window `k..k + 4`, its bounds checked once.
        let r = k..k + 4;
        let mut window = Stage {
            x: &self.x[r.clone()],
            v: &self.v[r.clone()],
            xs: &mut self.xs[r.clone()],
            vs: &mut self.vs[r.clone()],
            w: &self.w[r.clone()],
            xo: &mut self.xo[r.clone()],
            vo: &mut self.vo[r],
            stage: self.stage,
            dt: self.dt,
            finite: self.finite,
            planes: self.planes,
            clear: self.clear,
        };
        for (t, f) in by_particle(f).into_iter().enumerate() {
            window.take(t, f);
        }
        (self.finite, self.clear) = (window.finite, window.clear);
    }
    fn split_at(self, k: usize) -> (Self, Self) {
        let (x, xx) = self.x.split_at(k);
        let (v, vv) = self.v.split_at(k);
        let (xs, xxs) = self.xs.split_at_mut(k);
        let (vs, vvs) = self.vs.split_at_mut(k);
        let (w, ww) = self.w.split_at(k);
        let (xo, xxo) = self.xo.split_at_mut(k);
        let (vo, vvo) = self.vo.split_at_mut(k);
        let (stage, dt, finite) = (self.stage, self.dt, self.finite);
        let (planes, clear) = (self.planes, self.clear);
        (
            Stage {
                x,
                v,
                xs,
                vs,
                w,
                xo,
                vo,
                stage,
                dt,
                finite,
                planes,
                clear,
            },
            Stage {
                x: xx,
                v: vv,
                xs: xxs,
                vs: vvs,
                w: ww,
                xo: xxo,
                vo: vvo,
                stage,
                dt,
                finite,
                planes,
                clear,
            },
        )
    }
    fn finite(&self) -> bool {
        self.finite
    }
    fn clear(&self) -> bool {
        self.clear
    }
}
