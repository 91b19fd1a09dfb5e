//! Exact solutions and scene builders shared by the integration tests.
#![allow(dead_code)]

use mote::{Integrator, Particle, Real, Scene, Simulation, Spring, Vec3};

/// One particle of mass `m` on a spring of Hooke constant `k/l` to a pinned anchor at the
/// origin, along x, released from rest at `x0` from its rest length `l`. Angular frequency
/// `w = sqrt(k/(l m))`; damping `c` gives `zeta = c / (2 sqrt(k m / l))`.
pub struct Oscillator {
    pub k: Real,
    pub l: Real,
    pub m: Real,
    pub c: Real,
    /// Initial displacement from rest [m].
    pub x0: Real,
}

impl Oscillator {
    pub const UNIT: Oscillator = Oscillator {
        k: 1.0,
        l: 1.0,
        m: 1.0,
        c: 0.0,
        x0: 0.1,
    };

    pub fn omega(&self) -> Real {
        (self.k / (self.l * self.m)).sqrt()
    }

    pub fn scene(&self) -> Scene {
        let mut scene = Scene::new();
        let anchor = scene
            .add_particle(Particle::new(Vec3::zeros()).pinned())
            .unwrap();
        let bob = scene
            .add_particle(Particle::new(Vec3::new(self.l + self.x0, 0.0, 0.0)).with_mass(self.m))
            .unwrap();
        scene
            .add_spring(
                Spring::new(anchor, bob, self.k)
                    .with_damping(self.c)
                    .with_rest_length(self.l),
            )
            .unwrap();
        scene
    }

    /// Exact displacement from rest at time t (underdamped or undamped).
    pub fn displacement(&self, t: Real) -> Real {
        let w0 = self.omega();
        let zeta = self.c / (2.0 * (self.k * self.m / self.l).sqrt());
        assert!(zeta < 1.0, "underdamped only");
        let wd = w0 * (1.0 - zeta * zeta).sqrt();
        let decay = (-zeta * w0 * t).exp();
        self.x0 * decay * ((wd * t).cos() + zeta * w0 / wd * (wd * t).sin())
    }
}

/// The integrator called `name` in the registry ([`mote::integrate::INTEGRATORS`]), with
/// default options.
pub fn integrator(name: &str) -> Box<dyn Integrator> {
    mote::integrate::by_name(name).unwrap_or_else(|| panic!("unknown integrator {name}"))
}

/// The names of every integrator of this build.
pub fn all() -> impl Iterator<Item = &'static str> {
    mote::integrate::INTEGRATORS.iter().map(|i| i.name)
}

/// The names of the fixed-step integrators of this build.
pub fn fixed_step() -> impl Iterator<Item = &'static str> {
    mote::integrate::INTEGRATORS
        .iter()
        .filter(|i| !i.adaptive)
        .map(|i| i.name)
}

/// Runs `scene` to time `t_end` with `steps` steps and returns the simulation.
pub fn run(scene: Scene, name: &str, t_end: Real, steps: u64) -> Simulation {
    let mut sim = Simulation::with_boxed(scene, integrator(name));
    sim.advance(t_end / steps as Real, steps).unwrap();
    sim
}

/// A closed unit cube mesh centred at the origin, every face wound outward: its 8 vertices
/// and 12 triangles.
pub fn unit_cube() -> (Vec<Vec3>, Vec<[usize; 3]>) {
    let vertices = (0..8)
        .map(|i| {
            Vec3::new(
                (i & 1) as Real - 0.5,
                ((i >> 1) & 1) as Real - 0.5,
                ((i >> 2) & 1) as Real - 0.5,
            )
        })
        .collect();
    let faces = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    (vertices, faces)
}

/// A permutation of `0..n` from a seeded Fisher–Yates shuffle (a 64-bit LCG).
pub fn shuffle(n: usize, seed: u64) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    let mut s = seed;
    for i in (1..n).rev() {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        p.swap(i, (s >> 33) as usize % (i + 1));
    }
    p
}

#[cfg(feature = "collision")]
/// `scene` with particle `i` renamed `label[i]`, its springs listed in the same order, every
/// fourth particle with a radius of its own, and its colliders.
pub fn relabelled(scene: &Scene, label: &[usize]) -> Scene {
    let state = scene.initial_state();
    let mut particles = vec![Particle::new(Vec3::zeros()); label.len()];
    for (i, &l) in label.iter().enumerate() {
        let p = Particle::new(state.positions()[i])
            .with_velocity(Vec3::new(0.0, 0.0, 0.01 * (i % 7) as Real))
            .with_mass(scene.masses()[i])
            .with_radius(if i % 4 == 0 { 0.002 } else { 0.0 });
        particles[l] = if scene.is_pinned(i) { p.pinned() } else { p };
    }
    let mut out = Scene::new();
    out.set_gravity(scene.gravity()).unwrap();
    out.add_particles(particles).unwrap();
    out.add_springs(scene.springs().map(|s| Spring {
        a: label[s.a],
        b: label[s.b],
        ..s
    }))
    .unwrap();
    out.add_colliders(scene.colliders().iter().cloned())
        .unwrap();
    out
}

/// Backward Euler with `options` (which must estimate the error) on the two scenes issue 12
/// asks every solver option to converge on: the stiff chain (20 particles, k = 1e8, 60 steps
/// of 1/60 s), which must settle within 1e-9 m of its analytic equilibrium, and
/// cloth-on-sphere-12 (40 steps), which must touch the sphere and rest on it, every step
/// converged within 1e-6 of the smallest rest length. Returns the factorisations each took.
#[cfg(feature = "implicit")]
pub fn converges_on_the_stiff_chain_and_cloth_on_a_sphere(
    options: mote::NewtonOptions,
) -> (u64, u64) {
    use mote::{BackwardEuler, problems};
    let dt = 1.0 / 60.0;
    let (n, k, mass, spacing) = (20, 1e8, 0.01, 0.05);
    let chain = problems::chain(n, k, 0.01, mass, spacing).unwrap();
    let mut sim = Simulation::new(chain, BackwardEuler::new(options));
    let mut chain_factorizations = 0;
    for step in 1..=60 {
        let stats = sim.step(dt).unwrap();
        let error = stats.error_estimate.expect("asked for");
        assert!(
            stats.converged && error <= 1e-6 * spacing,
            "chain, step {step}: {error:e} m"
        );
        chain_factorizations += stats.factorizations;
    }
    let equilibrium = problems::chain_equilibrium(n, k, mass, spacing);
    let off = sim
        .state()
        .positions()
        .iter()
        .zip(&equilibrium)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, Real::max);
    assert!(off <= 1e-9, "{off:e} m from equilibrium");

    let scene = problems::cloth_on_sphere(12, 1e3).unwrap();
    let mut sim = Simulation::new(scene, BackwardEuler::new(options));
    let (mut contacts, mut cloth_factorizations) = (0, 0);
    for step in 1..=40 {
        let stats = sim.step(dt).unwrap();
        let error = stats.error_estimate.expect("asked for");
        // cloth-on-sphere-12: rest length 1/11 m.
        assert!(
            stats.converged && error <= 1e-6 / 11.0,
            "cloth, step {step}: {error:e} m"
        );
        contacts += stats.contacts;
        cloth_factorizations += stats.factorizations;
    }
    assert!(contacts > 0);
    // It rests on the sphere: no particle inside it (beyond the contact's tolerance).
    let inside = sim
        .state()
        .positions()
        .iter()
        .map(|p| problems::SPHERE_RADIUS - (p - problems::SPHERE_CENTRE).norm())
        .fold(Real::NEG_INFINITY, Real::max);
    assert!(inside < 1e-3, "{inside} m inside the sphere");
    (chain_factorizations, cloth_factorizations)
}
