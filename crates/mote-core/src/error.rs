//! Typed errors: what went wrong and where.
//!
//! [`SceneError`] refuses an invalid scene when it is built (the scene is left as it was);
//! [`ShapeError`] refuses a collider shape; [`StepError`] reports a step that could not be
//! taken (the state is left as it was). Every error of the engine is here.

use std::fmt;

use crate::math::Real;

/// Which per-particle quantity an error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Position \[m\].
    Position,
    /// Velocity [m/s].
    Velocity,
    /// Net force \[N\].
    Force,
}

impl fmt::Display for Quantity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Quantity::Position => "position",
            Quantity::Velocity => "velocity",
            Quantity::Force => "force",
        })
    }
}

/// A scene description was refused. Each variant names the culprit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// A particle's mass is negative, zero, not finite, or so small that its inverse is not
    /// (pin the particle to make it immovable).
    #[error(
        "particles[{particle}]: mass must be finite and > 0 with a finite inverse (pin the particle instead), got {mass}"
    )]
    InvalidMass {
        /// Index the particle has (or would have had).
        particle: usize,
        /// The mass given \[kg\].
        mass: Real,
    },
    /// A particle's position or velocity has a non-finite component.
    #[error("particles[{particle}]: {quantity} is not finite")]
    NonFiniteParticle {
        /// Index the particle has (or would have had).
        particle: usize,
        /// Which quantity is not finite.
        quantity: Quantity,
    },
    /// A particle index does not exist in the scene.
    #[error("particle index {particle} out of range (the scene has {particle_count} particles)")]
    ParticleOutOfRange {
        /// The index given.
        particle: usize,
        /// Number of particles in the scene.
        particle_count: usize,
    },
    /// A spring endpoint does not exist.
    #[error(
        "springs[{spring}]: endpoint {particle} out of range (the scene has {particle_count} particles)"
    )]
    SpringEndpointOutOfRange {
        /// Index the spring has (or would have had).
        spring: usize,
        /// The endpoint given.
        particle: usize,
        /// Number of particles in the scene.
        particle_count: usize,
    },
    /// More particles than a scene holds (spring endpoints are stored in 32 bits).
    #[error("particles: a scene holds at most {max} particles, {count} were asked for")]
    TooManyParticles {
        /// Particles the scene would have had.
        count: usize,
        /// The most it can hold.
        max: usize,
    },
    /// The memory for the particles or springs asked for cannot be had (an allocation that
    /// fails is this error, not an abort; the scene is unchanged).
    #[error("{what}: {count} of them need more memory than can be had")]
    OutOfMemory {
        /// What was being added: `"particles"` or `"springs"`.
        what: &'static str,
        /// How many (at least, for an iterator that had not ended).
        count: usize,
    },
    /// A spring joins a particle to itself.
    #[error("springs[{spring}]: joins particle {particle} to itself")]
    SpringToItself {
        /// Index the spring has (or would have had).
        spring: usize,
        /// The particle at both ends.
        particle: usize,
    },
    /// A spring's rest length is not a finite positive number (also when the default rest
    /// length, the initial distance, is zero).
    #[error("springs[{spring}]: rest length must be finite and > 0, got {rest_length}")]
    InvalidRestLength {
        /// Index the spring has (or would have had).
        spring: usize,
        /// The rest length \[m\].
        rest_length: Real,
    },
    /// A spring's stiffness is negative or not finite, or its Hooke constant `k/l` is not.
    #[error(
        "springs[{spring}]: stiffness must be finite and >= 0, and finite over the rest length, got {stiffness}"
    )]
    InvalidStiffness {
        /// Index the spring has (or would have had).
        spring: usize,
        /// The stiffness [N per unit strain].
        stiffness: Real,
    },
    /// A spring's damping coefficient is negative or not finite.
    #[error("springs[{spring}]: damping must be finite and >= 0, got {damping}")]
    InvalidDamping {
        /// Index the spring has (or would have had).
        spring: usize,
        /// The damping coefficient [N s/m].
        damping: Real,
    },
    /// A scene-wide parameter is invalid (non-finite gravity, negative drag, …).
    #[error("{name}: invalid value {value}")]
    InvalidParameter {
        /// Name of the parameter.
        name: &'static str,
        /// The value given (the first offending component for a vector).
        value: Real,
    },
    /// A particle's radius is negative or not finite.
    #[error("particles[{particle}]: radius must be finite and >= 0, got {radius}")]
    InvalidRadius {
        /// Index the particle has (or would have had).
        particle: usize,
        /// The radius given \[m\].
        radius: Real,
    },
    /// A collider's placement, motion or material is invalid (restitution outside \[0, 1\],
    /// negative friction, a non-finite position or velocity).
    #[error("colliders[{collider}]: {parameter} {}, got {value}", collider_rule(.parameter))]
    InvalidCollider {
        /// Index the collider has (or would have had).
        collider: usize,
        /// The offending parameter (`"restitution"`, `"friction"`, `"velocity"`, …).
        parameter: &'static str,
        /// The value given (the first offending component for a vector).
        value: Real,
    },
    /// A user force declared a coupling with a particle that does not exist.
    #[error(
        "forces[{force}]: couples particle {particle}, out of range (the scene has {particle_count} particles)"
    )]
    ForceParticleOutOfRange {
        /// Index of the user force.
        force: usize,
        /// The particle given.
        particle: usize,
        /// Number of particles in the scene.
        particle_count: usize,
    },
    /// [`crate::Scene::renumbered`] on a scene with user forces, which hold particle numbers
    /// the renumbering cannot change.
    #[error(
        "renumbered: the scene has {forces} user force(s), which name particles by number; renumber the scene before adding them"
    )]
    RenumberedWithForces {
        /// Number of user forces in the scene.
        forces: usize,
    },
}

/// The error a user force returns; it is passed through unchanged in [`StepError::Force`].
pub type ForceError = Box<dyn std::error::Error + Send + Sync>;

/// What the engine found wrong with a user force's output: the source of a
/// [`StepError::Force`] naming that force.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ForceFault {
    /// It added a non-finite force.
    #[error("it returned a non-finite force on particle {particle}")]
    NonFiniteForce {
        /// The first particle whose force is not finite.
        particle: usize,
    },
    /// Its Jacobian (analytic, or differences of its forces) has a non-finite block.
    #[error("its Jacobian block df[{i}]/d(x, v)[{j}] is not finite")]
    NonFiniteJacobian {
        /// The particle whose force it is.
        i: usize,
        /// The particle it is differentiated by.
        j: usize,
    },
    /// Its Jacobian makes the Newton matrix indefinite even with every spring projected: the
    /// force grows along some motion faster than the masses and springs hold it (`M - h df/dv
    /// - h^2 df/dx` has a non-positive direction).
    #[error(
        "its Jacobian makes the Newton matrix indefinite (the force grows faster than the masses hold it at this step)"
    )]
    IndefiniteJacobian,
}

/// A step could not be taken. The state given to the step is unchanged.
#[derive(Debug, thiserror::Error)]
pub enum StepError {
    /// The step size is not a finite positive number, or is below the smallest normal one
    /// (`f64::MIN_POSITIVE`, 2.2e-308 s).
    #[error("dt: time step must be finite and > 0 (at least 2.2e-308 s), got {dt}")]
    InvalidTimeStep {
        /// The step size given \[s\].
        dt: Real,
    },
    /// The step produced a non-finite value: the method is unstable at this step size.
    #[error(
        "step {step} diverged: particles[{particle}] {quantity} is not finite (reduce dt, or take an implicit integrator if this one is explicit)"
    )]
    Diverged {
        /// The step that failed (1 for the first step from the initial state).
        step: u64,
        /// The first particle with a non-finite value.
        particle: usize,
        /// Which quantity blew up.
        quantity: Quantity,
    },
    /// Newton's method did not reach its tolerance within its iteration budget.
    #[error(
        "step {step}: Newton did not converge in {iterations} iterations (residual {residual:e} m/s)"
    )]
    NewtonDidNotConverge {
        /// The step that failed.
        step: u64,
        /// Newton iterations taken.
        iterations: usize,
        /// Final residual (the largest velocity error [m/s], see [`crate::NewtonOptions`]).
        residual: Real,
    },
    /// The projected Newton matrix `M - h df/dv - h^2 df/dx`, positive definite by
    /// construction, did not factorise in double precision: its condition, about
    /// `h^2 k / (l m)` for the stiffest spring and lightest particle, is beyond `1e16`.
    /// Heavier particles, softer springs or a smaller step make it solvable (an adaptive
    /// implicit method takes a smaller step by itself).
    #[error(
        "step {step}: the Newton matrix is positive definite but does not factorise in double precision (its condition, about h^2 k / (l m), is beyond 1e16): use heavier particles, softer springs or a smaller dt"
    )]
    SingularNewtonMatrix {
        /// The step that failed.
        step: u64,
    },
    /// The state does not fit the scene (particle count differs).
    #[error("state has {state_particles} particles but the scene has {scene_particles}")]
    StateMismatch {
        /// Particles in the scene.
        scene_particles: usize,
        /// Particles in the state.
        state_particles: usize,
    },
    /// An argument of [`crate::Simulation::run`] is invalid (a negative or non-finite
    /// duration, a recording interval of 0), or of [`crate::Simulation::set_threads`] (0
    /// threads, more than [`crate::Simulation::MAX_THREADS`], or a pool the system refuses).
    #[error("{parameter}: invalid value {value}")]
    InvalidRun {
        /// The argument.
        parameter: &'static str,
        /// Its value.
        value: Real,
    },
    /// A run's duration is not a whole number of its steps.
    #[error("duration {duration} s is not a whole number of steps of {dt} s")]
    NotWholeSteps {
        /// The duration asked for \[s\].
        duration: Real,
        /// The step \[s\].
        dt: Real,
    },
    /// A sample time of [`crate::Simulation::run_sampled`] is not increasing, not inside the
    /// run, or (for a fixed-step method) not a whole number of steps from its start.
    #[error("t_eval[{index}] = {time} s: {}", sample_rule(.dt))]
    InvalidSampleTime {
        /// Its index in the times given.
        index: usize,
        /// The time \[s\].
        time: Real,
        /// The fixed step it must be a multiple of \[s\] (`None`: adaptive).
        dt: Option<Real>,
    },
    /// A run would take more steps than a count can hold exactly (2^53).
    #[error("duration / dt = {steps:e} steps: more than a run can count (2^53)")]
    TooManySteps {
        /// `duration / dt`.
        steps: Real,
    },
    /// An adaptive method used its `max_steps` internal steps inside one step without
    /// reaching its end (a scene too stiff for an explicit method, or a tolerance near
    /// round-off); the state is unchanged.
    #[error(
        "step {step}: {steps} adaptive steps reached only t = {time} s (max_steps); the scene may be too stiff for an explicit method, or the tolerance too tight"
    )]
    TooManyAdaptiveSteps {
        /// The step that failed (1-based).
        step: u64,
        /// How far it got \[s\].
        time: Real,
        /// The internal steps taken, accepted and rejected.
        steps: u64,
    },
    /// An adaptive method's step size fell below what the time can resolve (a singular or
    /// diverging solution); the state is unchanged.
    #[error(
        "step {step}: the adaptive step size fell to {size:e} s at t = {time} s, below the rounding of the time: the solution may be singular or diverging"
    )]
    StepSizeTooSmall {
        /// The step that failed (1-based).
        step: u64,
        /// Where \[s\].
        time: Real,
        /// The step size \[s\].
        size: Real,
    },
    /// The caller stopped the work: its `keep_going` said no (Python's Ctrl-C).
    #[error("stopped by the caller after {steps} steps")]
    Interrupted {
        /// Steps completed before it stopped.
        steps: u64,
    },
    /// The sparse Cholesky factor of the Newton matrix does not fit in memory (its
    /// allocation failed when the integrator was prepared for the scene).
    #[error(
        "step {step}: the Newton matrix's Cholesky factor needs {bytes} bytes, more than can be had: solve with LinearSolver::ConjugateGradient, or simulate a smaller scene"
    )]
    FactorOutOfMemory {
        /// The step that could not be taken (1-based).
        step: u64,
        /// Bytes the factor and its workspace need.
        bytes: u128,
    },
    /// A run's frames do not fit in memory.
    #[error(
        "the run's frames need {bytes} bytes, more than can be had: record fewer frames (record_every) or a shorter run"
    )]
    OutOfMemory {
        /// Bytes the frames need.
        bytes: u128,
    },
    /// A state given to the simulation has a non-finite position or velocity.
    #[error("state: particles[{particle}] {quantity} is not finite")]
    InvalidState {
        /// The first particle with a non-finite value.
        particle: usize,
        /// Which quantity is not finite.
        quantity: Quantity,
    },
    /// A state given to the simulation has a non-finite time.
    #[error("state: time must be finite, got {time}")]
    InvalidTime {
        /// The time given \[s\].
        time: Real,
    },
    /// An explicit integrator was given a step above the scene's stable step and the
    /// simulation was asked to refuse such steps ([`crate::StabilityCheck::Refuse`]).
    #[error("{}", unstable_message(.dt, .stable_dt, .integrator))]
    UnstableStep {
        /// The step given \[s\].
        dt: Real,
        /// The estimated largest stable step \[s\] ([`crate::stability::stable_dt`]).
        stable_dt: Real,
        /// The integrator's name.
        integrator: &'static str,
    },
    /// The energy grew by more than the simulation's guard factor in one step
    /// ([`crate::Simulation::set_energy_guard`]); the state is the one before the step.
    #[error(
        "step {step} diverged: the energy grew {ratio:e} times in one step (the guard allows {factor}); reduce dt, or take an implicit integrator if this one is explicit"
    )]
    EnergyGrowth {
        /// The step that failed.
        step: u64,
        /// Energy after the step over energy before (in magnitude).
        ratio: Real,
        /// The guard factor.
        factor: Real,
    },
    /// A user force returned an error; it is passed through unchanged.
    #[error("step {step}: forces[{force}] failed: {source}")]
    Force {
        /// The step that failed.
        step: u64,
        /// Index of the user force in the scene.
        force: usize,
        /// The error the force returned.
        #[source]
        source: ForceError,
    },
}

/// A shape was refused when built. Each variant names the shape and the culprit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShapeError {
    /// A parameter is not finite.
    #[error("{shape}: {parameter} is not finite")]
    NonFinite {
        /// The shape (`"sphere"`, `"cuboid"`, …).
        shape: &'static str,
        /// The parameter (`"radius"`, `"vertices[3]"`, …).
        parameter: String,
    },
    /// A coordinate or length is larger than the collision queries can square
    /// ([`crate::Shape::MAX_EXTENT`]).
    #[error(
        "{shape}: {parameter} is {value:e} m, beyond the largest extent a shape may have (1e100 m)"
    )]
    TooLarge {
        /// The shape.
        shape: &'static str,
        /// The parameter (`"a"`, `"heights[0][1]"`, …).
        parameter: String,
        /// Its largest component \[m\].
        value: Real,
    },
    /// A length that must be positive is not.
    #[error("{shape}: {parameter} must be > 0, got {value}")]
    NotPositive {
        /// The shape.
        shape: &'static str,
        /// The parameter.
        parameter: &'static str,
        /// The value given \[m\].
        value: Real,
    },
    /// A triangle refers to a vertex that does not exist.
    #[error(
        "triangle mesh: triangles[{triangle}] refers to vertex {index}, but there are {vertex_count} vertices"
    )]
    IndexOutOfRange {
        /// The triangle.
        triangle: usize,
        /// The vertex index given.
        index: usize,
        /// Number of vertices.
        vertex_count: usize,
    },
    /// The geometry cannot make the shape: no triangles, a triangle of zero area, fewer than
    /// four points not all in one plane for a convex hull, a height field smaller than 2x2, a
    /// compound with no parts, an inconsistently oriented closed mesh, ….
    #[error("{shape}: {reason}")]
    Degenerate {
        /// The shape.
        shape: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// An OBJ file could not be read.
    #[error("OBJ file {path}: {reason}")]
    Obj {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
}

/// What a collider parameter must be, for [`SceneError::InvalidCollider`].
fn collider_rule(parameter: &str) -> &'static str {
    match parameter {
        "restitution" => "must be in [0, 1]",
        "friction" => "must be finite and >= 0",
        _ => "must be finite",
    }
}

/// The message of [`StepError::UnstableStep`].
fn unstable_message(dt: &Real, stable_dt: &Real, integrator: &str) -> String {
    if *stable_dt == 0.0 {
        format!(
            "dt = {dt:e} s: {integrator} gains energy at every step on this scene's undamped oscillations; use an implicit integrator (backward Euler, implicit midpoint)"
        )
    } else {
        format!(
            "dt = {dt:e} s is above the largest stable step of {integrator} for this scene, about {stable_dt:e} s: take a smaller step or an implicit integrator (backward Euler, implicit midpoint)"
        )
    }
}

/// What a sample time must be.
fn sample_rule(dt: &Option<Real>) -> String {
    match dt {
        Some(dt) => format!(
            "sample times must increase, lie inside the run and be whole numbers of steps of {dt} s from its start"
        ),
        None => "sample times must be finite, increase and lie inside the run".into(),
    }
}

/// A scene file could not be read or written ([`crate::scenefile`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneFileError {
    /// The file could not be read or written.
    #[error("{path}: {reason}")]
    Io {
        /// The file.
        path: String,
        /// What the system said.
        reason: String,
    },
    /// The file is not a valid scene: a TOML syntax error, an unknown key, a value of the
    /// wrong type, a bad value, or a scene the engine refuses (a [`SceneError`] or
    /// [`ShapeError`], named here by the table that made it).
    #[error("{path}:{line}:{column}: {}{reason}", key_prefix(.key))]
    Invalid {
        /// The file (`"<string>"` for a scene parsed from text).
        path: String,
        /// The line, from 1.
        line: usize,
        /// The column, from 1.
        column: usize,
        /// The key at fault, as a path (`"cloth[0].mass"`); empty for a syntax error.
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// The scene holds something a file cannot describe (a user [`crate::Force`]).
    #[error("the scene cannot be written as a file: {reason}")]
    Unrepresentable {
        /// What cannot be written.
        reason: String,
    },
}

/// `"key: "`, or nothing for no key.
fn key_prefix(key: &str) -> String {
    if key.is_empty() {
        String::new()
    } else {
        format!("{key}: ")
    }
}
