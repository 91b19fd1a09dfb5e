//! The static description of a particle system: particles, masses, springs, forces.
//!
//! A [`Scene`] is built once (every addition is validated, and a refused addition leaves the
//! scene as it was) and is read-only while it is stepped.

use std::sync::Arc;

use rayon::prelude::*;

#[cfg(feature = "collision")]
use crate::collision::Collider;
use crate::error::{Quantity, SceneError};
use crate::forces::spring::{Link, MAX_PARTICLES};
use crate::forces::{Coupling, Force};
use crate::math::{Real, Vec3};
use crate::state::State;

/// One particle to add to a scene.
///
/// ```
/// use mote_core::{Particle, Vec3};
/// let p = Particle::new(Vec3::new(0.0, 1.0, 0.0)).with_mass(0.5).with_velocity(Vec3::x());
/// let anchor = Particle::new(Vec3::zeros()).pinned();
/// # let _ = (p, anchor);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Particle {
    /// Initial position \[m\].
    pub position: Vec3,
    /// Initial velocity [m/s]. A pinned particle keeps this velocity for ever.
    pub velocity: Vec3,
    /// Mass \[kg\], finite and > 0 (default 1). Used for gravity and diagnostics even when pinned.
    pub mass: Real,
    /// A pinned particle has inverse mass 0: forces do not move it.
    pub pinned: bool,
    /// Radius \[m\] for collisions (a ball touches a collider at this distance); `None`
    /// takes the scene's [`Scene::set_particle_radius`] (default 0: a point).
    pub radius: Option<Real>,
}

impl Particle {
    /// A free particle of mass 1 kg at rest at `position` \[m\].
    pub fn new(position: Vec3) -> Self {
        Particle {
            position,
            velocity: Vec3::zeros(),
            mass: 1.0,
            pinned: false,
            radius: None,
        }
    }

    /// Sets the initial velocity [m/s].
    pub fn with_velocity(mut self, velocity: Vec3) -> Self {
        self.velocity = velocity;
        self
    }

    /// Sets the mass \[kg\].
    pub fn with_mass(mut self, mass: Real) -> Self {
        self.mass = mass;
        self
    }

    /// Pins the particle (inverse mass 0).
    pub fn pinned(mut self) -> Self {
        self.pinned = true;
        self
    }

    /// Sets the particle's own collision radius \[m\] (>= 0).
    pub fn with_radius(mut self, radius: Real) -> Self {
        self.radius = Some(radius);
        self
    }
}

/// A spring (and optional damper) between particles `a` and `b`.
///
/// Force on `a`, with `d = x_a - x_b`, `u = d/|d|`, `v_rel = v_a - v_b`:
/// `f_a = -k (|d|/l - 1) u - c (v_rel . u) u`, and `f_b = -f_a`.
/// `k` is per unit strain \[N\] (the Hooke constant is `k/l` [N/m]); its potential energy is
/// `k/(2l) (|d| - l)^2`. While the endpoints coincide (`|d| = 0`) the direction is undefined
/// and the spring exerts no force.
///
/// ```
/// use mote_core::Spring;
/// let s = Spring::new(0, 1, 1e3).with_damping(0.1).with_rest_length(0.5);
/// # let _ = s;
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spring {
    /// First endpoint (particle index).
    pub a: usize,
    /// Second endpoint (particle index).
    pub b: usize,
    /// Stiffness `k` [N per unit strain], finite and >= 0.
    pub stiffness: Real,
    /// Damping `c` [N s/m] along the spring, finite and >= 0 (0: no damper).
    pub damping: Real,
    /// Rest length `l` \[m\] > 0; `None` means the distance between the endpoints when added.
    pub rest_length: Option<Real>,
}

impl Spring {
    /// An undamped spring of stiffness `k` [N per unit strain] between `a` and `b`, resting at
    /// their current distance.
    pub fn new(a: usize, b: usize, stiffness: Real) -> Self {
        Spring {
            a,
            b,
            stiffness,
            damping: 0.0,
            rest_length: None,
        }
    }

    /// Sets the damping coefficient `c` [N s/m].
    pub fn with_damping(mut self, damping: Real) -> Self {
        self.damping = damping;
        self
    }

    /// Sets the rest length `l` \[m\].
    pub fn with_rest_length(mut self, rest_length: Real) -> Self {
        self.rest_length = Some(rest_length);
        self
    }
}

/// What the derived data of an integrator or a collision pass depends on: the sizes of a
/// scene's parts. Scenes only grow (particles, springs, forces, colliders are added, particles
/// pinned), so a change of any part changes its count; integrators compare it before a step
/// and prepare again when it differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct Layout {
    particles: usize,
    free: usize,
    springs: usize,
    forces: usize,
    #[cfg(feature = "collision")]
    colliders: usize,
}

/// In [`Scene`]'s stored spring indices: the spring's endpoints were swapped when ordered.
const SWAPPED: u32 = 1 << 31;

/// Room for one more item in `list`, doubling its capacity when it is full, or the
/// allocation's failure (a huge scene is an error, not an abort).
fn grow<T>(list: &mut Vec<T>) -> Result<(), std::collections::TryReserveError> {
    if list.len() == list.capacity() {
        list.try_reserve(list.len().max(8))?;
    }
    Ok(())
}

/// The static description of a particle system.
///
/// ```
/// use mote_core::{Particle, Scene, Spring, Vec3};
/// # fn main() -> Result<(), mote_core::SceneError> {
/// let mut scene = Scene::new();
/// scene.set_gravity(Vec3::new(0.0, -9.8, 0.0))?;
/// let anchor = scene.add_particle(Particle::new(Vec3::zeros()).pinned())?;
/// let bob = scene.add_particle(Particle::new(Vec3::new(0.0, -1.0, 0.0)))?;
/// scene.add_spring(Spring::new(anchor, bob, 100.0))?;
/// assert_eq!((scene.particle_count(), scene.spring_count()), (2, 1));
/// # Ok(()) }
/// ```
#[derive(Debug, Clone)]
pub struct Scene {
    gravity: Vec3,
    drag: Real,
    // The particle and spring arrays are shared between clones until one of them changes
    // (a Simulation made from a scene holds no second copy of them).
    x0: Arc<Vec<Vec3>>,
    v0: Arc<Vec<Vec3>>,
    mass: Arc<Vec<Real>>,
    inv_mass: Arc<Vec<Real>>,
    links: Arc<Vec<Link>>,
    /// When the springs were reordered for locality ([`Scene::order_springs`]): for each
    /// stored spring, its index as added, with [`SWAPPED`] set when its endpoints were
    /// swapped. Empty while they are stored as added. Shared by clones, as the particles
    /// and springs are (a Python scene, its pickling handle and its simulations hold one).
    spring_ids: Arc<Vec<u32>>,
    forces: Vec<Arc<dyn Force>>,
    /// Per particle: its own collision radius, if it has one (empty while none has).
    own_radius: Vec<Option<Real>>,
    /// Collision radius of particles without their own.
    default_radius: Real,
    #[cfg(feature = "collision")]
    colliders: Vec<Collider>,
    /// Number of particles that are not pinned.
    free: usize,
    /// Number of springs with a damper (c > 0).
    dampers: usize,
}

impl Default for Scene {
    fn default() -> Self {
        Scene::new()
    }
}

impl Scene {
    /// An empty scene without gravity or drag.
    pub fn new() -> Self {
        Scene {
            gravity: Vec3::zeros(),
            drag: 0.0,
            x0: Arc::default(),
            v0: Arc::default(),
            mass: Arc::default(),
            inv_mass: Arc::default(),
            links: Arc::default(),
            spring_ids: Arc::default(),
            forces: Vec::new(),
            own_radius: Vec::new(),
            default_radius: 0.0,
            #[cfg(feature = "collision")]
            colliders: Vec::new(),
            free: 0,
            dampers: 0,
        }
    }

    /// Sets the gravitational acceleration `g` [m/s^2]; every particle feels `m g`.
    pub fn set_gravity(&mut self, gravity: Vec3) -> Result<(), SceneError> {
        if let Some(&bad) = gravity.iter().find(|c| !c.is_finite()) {
            return Err(SceneError::InvalidParameter {
                name: "gravity",
                value: bad,
            });
        }
        self.gravity = gravity;
        Ok(())
    }

    /// Sets the linear air drag coefficient `c_air` [kg/s] >= 0: every particle feels `-c_air v`.
    pub fn set_drag(&mut self, drag: Real) -> Result<(), SceneError> {
        if !(drag.is_finite() && drag >= 0.0) {
            return Err(SceneError::InvalidParameter {
                name: "drag",
                value: drag,
            });
        }
        self.drag = drag;
        Ok(())
    }

    /// Adds a particle and returns its index.
    pub fn add_particle(&mut self, particle: Particle) -> Result<usize, SceneError> {
        Ok(self.add_particles([particle])?.start)
    }

    /// Adds particles, all or none: if one is invalid the scene is unchanged.
    /// Returns the range of their indices.
    pub fn add_particles(
        &mut self,
        particles: impl IntoIterator<Item = Particle>,
    ) -> Result<std::ops::Range<usize>, SceneError> {
        let start = self.x0.len();
        let (free, had_radii) = (self.free, !self.own_radius.is_empty());
        if let Err(e) = self.push_particles(particles.into_iter()) {
            // All or none: only the arrays' capacities stay. (Where nothing was appended the
            // arrays may still be shared, and are left so.)
            if self.x0.len() > start {
                Arc::make_mut(&mut self.x0).truncate(start);
                Arc::make_mut(&mut self.v0).truncate(start);
                Arc::make_mut(&mut self.mass).truncate(start);
                Arc::make_mut(&mut self.inv_mass).truncate(start);
            }
            self.own_radius.truncate(if had_radii { start } else { 0 });
            self.free = free;
            return Err(e);
        }
        Ok(start..self.x0.len())
    }

    /// Checks and appends `particles` one by one, straight into the scene's arrays (no copy of
    /// them all is made first: the caller undoes what was appended where one is refused).
    fn push_particles(
        &mut self,
        particles: impl Iterator<Item = Particle>,
    ) -> Result<(), SceneError> {
        let start = self.x0.len();
        let too_many = |count| SceneError::TooManyParticles {
            count,
            max: MAX_PARTICLES,
        };
        let out_of_memory = |count| SceneError::OutOfMemory {
            what: "particles",
            count,
        };
        let hinted = particles.size_hint().0;
        if hinted > MAX_PARTICLES - start {
            return Err(too_many(start.saturating_add(hinted)));
        }
        let (x0, v0) = (Arc::make_mut(&mut self.x0), Arc::make_mut(&mut self.v0));
        let (mass, inv_mass) = (
            Arc::make_mut(&mut self.mass),
            Arc::make_mut(&mut self.inv_mass),
        );
        let fits = x0.try_reserve_exact(hinted).is_ok()
            && v0.try_reserve_exact(hinted).is_ok()
            && mass.try_reserve_exact(hinted).is_ok()
            && inv_mass.try_reserve_exact(hinted).is_ok();
        if !fits {
            return Err(out_of_memory(hinted));
        }
        for p in particles {
            let particle = x0.len();
            if particle == MAX_PARTICLES {
                return Err(too_many(MAX_PARTICLES + 1));
            }
            // The inverse mass must be finite too: below ~1e-308 kg it is not.
            if !(p.mass.is_finite() && p.mass > 0.0 && (1.0 / p.mass).is_finite()) {
                return Err(SceneError::InvalidMass {
                    particle,
                    mass: p.mass,
                });
            }
            for (value, quantity) in [
                (&p.position, Quantity::Position),
                (&p.velocity, Quantity::Velocity),
            ] {
                if !value.iter().all(|c| c.is_finite()) {
                    return Err(SceneError::NonFiniteParticle { particle, quantity });
                }
            }
            if let Some(radius) = p.radius {
                if !(radius.is_finite() && radius >= 0.0) {
                    return Err(SceneError::InvalidRadius { particle, radius });
                }
            }
            // Radii are kept per particle from the first one that has its own (the list
            // stays empty until then).
            let radii = !self.own_radius.is_empty() || p.radius.is_some();
            let room = grow(x0).is_ok()
                && grow(v0).is_ok()
                && grow(mass).is_ok()
                && grow(inv_mass).is_ok()
                && (!radii
                    || self
                        .own_radius
                        .try_reserve(particle + 1 - self.own_radius.len())
                        .is_ok());
            if !room {
                return Err(out_of_memory(particle + 1 - start));
            }
            x0.push(p.position);
            v0.push(p.velocity);
            mass.push(p.mass);
            inv_mass.push(if p.pinned { 0.0 } else { 1.0 / p.mass });
            if radii {
                self.own_radius.resize(particle, None);
                self.own_radius.push(p.radius);
            }
            self.free += usize::from(!p.pinned);
        }
        Ok(())
    }

    /// Pins particle `particle` (inverse mass 0): it keeps its velocity whatever the forces.
    pub fn pin(&mut self, particle: usize) -> Result<(), SceneError> {
        self.check_particle(particle)?;
        if self.inv_mass[particle] > 0.0 {
            self.free -= 1;
        }
        Arc::make_mut(&mut self.inv_mass)[particle] = 0.0;
        Ok(())
    }

    /// Adds a spring and returns its index.
    pub fn add_spring(&mut self, spring: Spring) -> Result<usize, SceneError> {
        Ok(self.add_springs([spring])?.start)
    }

    /// Adds springs, all or none: if one is invalid the scene is unchanged.
    /// Returns the range of their indices.
    pub fn add_springs(
        &mut self,
        springs: impl IntoIterator<Item = Spring>,
    ) -> Result<std::ops::Range<usize>, SceneError> {
        let start = self.links.len();
        let n = self.x0.len();
        let out_of_memory = |count| SceneError::OutOfMemory {
            what: "springs",
            count,
        };
        let springs = springs.into_iter();
        let hinted = springs.size_hint().0;
        let mut links = Vec::new();
        links
            .try_reserve_exact(hinted)
            .map_err(|_| out_of_memory(hinted))?;
        for (offset, s) in springs.enumerate() {
            let spring = start + offset;
            grow(&mut links).map_err(|_| out_of_memory(offset + 1))?;
            for particle in [s.a, s.b] {
                if particle >= n {
                    return Err(SceneError::SpringEndpointOutOfRange {
                        spring,
                        particle,
                        particle_count: n,
                    });
                }
            }
            if s.a == s.b {
                return Err(SceneError::SpringToItself {
                    spring,
                    particle: s.a,
                });
            }
            let l = s
                .rest_length
                .unwrap_or_else(|| (self.x0[s.a] - self.x0[s.b]).norm());
            if !(l.is_finite() && l > 0.0) {
                return Err(SceneError::InvalidRestLength {
                    spring,
                    rest_length: l,
                });
            }
            // The Hooke constant k/l must be finite too (k = 1e10 on l = 1e-300 is not).
            if !(s.stiffness.is_finite() && s.stiffness >= 0.0 && (s.stiffness / l).is_finite()) {
                return Err(SceneError::InvalidStiffness {
                    spring,
                    stiffness: s.stiffness,
                });
            }
            if !(s.damping.is_finite() && s.damping >= 0.0) {
                return Err(SceneError::InvalidDamping {
                    spring,
                    damping: s.damping,
                });
            }
            links.push(Link::new(s.a, s.b, s.stiffness, l, s.damping));
        }
        let more = links.len();
        let fits = (self.spring_ids.is_empty()
            || Arc::make_mut(&mut self.spring_ids)
                .try_reserve(more)
                .is_ok())
            && (self.links.is_empty() || Arc::make_mut(&mut self.links).try_reserve(more).is_ok());
        if !fits {
            return Err(out_of_memory(more));
        }
        if !self.spring_ids.is_empty() {
            Arc::make_mut(&mut self.spring_ids)
                .extend((start..start + links.len()).map(|i| i as u32));
        }
        self.dampers += links.iter().filter(|l| l.c > 0.0).count();
        let stored = Arc::make_mut(&mut self.links);
        if stored.is_empty() {
            // The first springs are kept as made (no copy of them).
            *stored = links;
        } else {
            stored.extend(links);
        }
        Ok(start..self.links.len())
    }

    /// Adds a general force (see [`Force`]) and returns its index.
    pub fn add_force(&mut self, force: impl Force + 'static) -> Result<usize, SceneError> {
        let index = self.forces.len();
        if let Coupling::Dense(particles) = force.coupling() {
            if let Some(&particle) = particles.iter().find(|&&p| p >= self.x0.len()) {
                return Err(SceneError::ForceParticleOutOfRange {
                    force: index,
                    particle,
                    particle_count: self.x0.len(),
                });
            }
        }
        self.forces.push(Arc::new(force));
        Ok(index)
    }

    /// Sets the collision radius \[m\] (>= 0) of every particle that has none of its own
    /// ([`Particle::with_radius`]), now and added later.
    pub fn set_particle_radius(&mut self, radius: Real) -> Result<(), SceneError> {
        if !(radius.is_finite() && radius >= 0.0) {
            return Err(SceneError::InvalidParameter {
                name: "particle radius",
                value: radius,
            });
        }
        self.default_radius = radius;
        Ok(())
    }

    #[cfg(feature = "collision")]
    /// Adds a collider and returns its index.
    ///
    /// ```
    /// use mote_core::{Collider, Material, Particle, Scene, Shape, Vec3};
    /// # fn main() -> Result<(), Box<dyn std::error::Error>> {
    /// let mut scene = Scene::new();
    /// scene.add_collider(
    ///     Collider::new(Shape::half_space(Vec3::y(), 0.0)?).with_material(Material::elastic()),
    /// )?;
    /// assert_eq!(scene.collider_count(), 1);
    /// # Ok(()) }
    /// ```
    pub fn add_collider(&mut self, collider: Collider) -> Result<usize, SceneError> {
        Ok(self.add_colliders([collider])?.start)
    }

    #[cfg(feature = "collision")]
    /// Adds colliders, all or none: if one is invalid the scene is unchanged.
    /// Returns the range of their indices.
    pub fn add_colliders(
        &mut self,
        colliders: impl IntoIterator<Item = Collider>,
    ) -> Result<std::ops::Range<usize>, SceneError> {
        let start = self.colliders.len();
        let colliders: Vec<Collider> = colliders.into_iter().collect();
        for (offset, c) in colliders.iter().enumerate() {
            c.validate(start + offset)?;
        }
        self.colliders.extend(colliders);
        Ok(start..self.colliders.len())
    }

    #[cfg(feature = "collision")]
    /// The colliders.
    pub fn colliders(&self) -> &[Collider] {
        &self.colliders
    }

    #[cfg(feature = "collision")]
    /// Number of colliders.
    pub fn collider_count(&self) -> usize {
        self.colliders.len()
    }

    /// The collision radius \[m\] of particles without their own
    /// ([`Scene::set_particle_radius`]).
    pub fn particle_radius(&self) -> Real {
        self.default_radius
    }

    /// Particle `i`'s own collision radius \[m\], if it has one ([`Particle::with_radius`]).
    pub fn own_radius(&self, i: usize) -> Option<Real> {
        self.own_radius.get(i).copied().flatten()
    }

    /// Whether some particle has a collision radius of its own.
    #[cfg(feature = "collision")]
    pub(crate) fn has_own_radii(&self) -> bool {
        !self.own_radius.is_empty()
    }

    /// The collision radius of particle `i` \[m\] (0: a point).
    pub fn radius(&self, i: usize) -> Real {
        self.own_radius
            .get(i)
            .copied()
            .flatten()
            .unwrap_or(self.default_radius)
    }

    fn check_particle(&self, particle: usize) -> Result<(), SceneError> {
        if particle < self.x0.len() {
            Ok(())
        } else {
            Err(SceneError::ParticleOutOfRange {
                particle,
                particle_count: self.x0.len(),
            })
        }
    }

    /// The state at t = 0: the particles' initial positions and velocities.
    pub fn initial_state(&self) -> State {
        State::new(0.0, self.x0.to_vec(), self.v0.to_vec())
    }

    /// Number of particles.
    pub fn particle_count(&self) -> usize {
        self.x0.len()
    }

    /// Number of springs.
    pub fn spring_count(&self) -> usize {
        self.links.len()
    }

    /// Number of general (user) forces.
    pub fn force_count(&self) -> usize {
        self.forces.len()
    }

    /// Gravitational acceleration [m/s^2].
    pub fn gravity(&self) -> Vec3 {
        self.gravity
    }

    /// Linear drag coefficient [kg/s].
    pub fn drag(&self) -> Real {
        self.drag
    }

    /// Masses \[kg\], one per particle.
    pub fn masses(&self) -> &[Real] {
        &self.mass
    }

    /// Inverse masses [1/kg], one per particle; 0 for pinned particles.
    pub fn inverse_masses(&self) -> &[Real] {
        &self.inv_mass
    }

    /// Whether particle `i` is pinned.
    pub fn is_pinned(&self, particle: usize) -> bool {
        self.inv_mass[particle] == 0.0
    }

    /// The springs, in the order they were added, with their rest lengths resolved. The
    /// Hooke constant `k/l` is what is stored and used, so the stiffness given back is a `k`
    /// whose `k/l` is that constant: it can differ from the one given in its last bit, and a
    /// spring made from it is the same spring.
    pub fn springs(&self) -> impl ExactSizeIterator<Item = Spring> + '_ {
        let as_added: Vec<(usize, bool)> = if self.spring_ids.is_empty() {
            Vec::new()
        } else {
            let mut stored = vec![(0, false); self.links.len()];
            for (k, &id) in self.spring_ids.iter().enumerate() {
                stored[(id & !SWAPPED) as usize] = (k, id & SWAPPED != 0);
            }
            stored
        };
        (0..self.links.len()).map(move |i| {
            let (k, swapped) = as_added.get(i).copied().unwrap_or((i, false));
            let l = &self.links[k];
            let (a, b) = if swapped {
                (l.b(), l.a())
            } else {
                (l.a(), l.b())
            };
            Spring {
                a,
                b,
                stiffness: l.stiffness(),
                damping: l.c,
                rest_length: Some(l.l),
            }
        })
    }

    /// Stores the springs sorted by their endpoints, each with its lower endpoint first, so
    /// that a sweep over the particles in order meets each particle's springs together and
    /// finishes its force before moving on (see `integrate::sweep`). [`Scene::springs`] still
    /// lists them as added. Also gives back the memory the scene's growth reserved.
    ///
    /// A [`crate::Simulation`] does this to its own copy of the scene; a scene kept beside
    /// its simulations (Python's) does it first, so that they share one array of springs.
    pub fn order_springs(&mut self) {
        let sorted = |links: &[Link]| {
            links
                .windows(2)
                .all(|w| (w[0].a(), w[0].b()) <= (w[1].a(), w[1].b()))
                && links.iter().all(|l| l.a() < l.b())
        };
        if !sorted(&self.links) && self.links.len() < SWAPPED as usize {
            let ids = std::mem::take(&mut self.spring_ids);
            let links = Arc::make_mut(&mut self.links);
            // Sorted by (a, b, index): the order of a stable sort by endpoints, from an
            // unstable sort of plain keys (an indirect sort by `links[k]` reads at random).
            // The keys are distinct, so the parallel sort gives the one order on any threads.
            // Each key carries the spring's index as added, with its swap.
            let mut keys: Vec<(u64, u32, u32)> = links
                .par_iter_mut()
                .enumerate()
                .map(|(k, link)| {
                    let mut id = ids.get(k).copied().unwrap_or(k as u32);
                    if link.a() > link.b() {
                        *link = link.ordered();
                        id ^= SWAPPED;
                    }
                    let key = ((link.a() as u64) << 32) | link.b() as u64;
                    (key, k as u32, id)
                })
                .collect();
            drop(ids);
            keys.par_sort_unstable();
            *links = keys
                .par_iter()
                .map(|&(_, k, _)| links[k as usize])
                .collect();
            self.spring_ids = Arc::new(keys.par_iter().map(|&(_, _, id)| id).collect());
        }
        // Arrays shared with another scene are left as they are.
        fn shrink<T: Clone>(v: &mut Arc<Vec<T>>) {
            if let Some(v) = Arc::get_mut(v) {
                v.shrink_to_fit();
            }
        }
        shrink(&mut self.x0);
        shrink(&mut self.v0);
        shrink(&mut self.mass);
        shrink(&mut self.inv_mass);
        shrink(&mut self.links);
        self.own_radius.shrink_to_fit();
    }

    /// The same scene with its particles renumbered along its springs (reverse
    /// Cuthill–McKee), and `order`: particle `i` of the new scene is particle `order[i]` of
    /// this one. Spring `s` is still spring `s`, between the new numbers of its endpoints;
    /// masses, pins, radii, colliders and settings are carried over bit for bit.
    ///
    /// An explicit step keeps each particle's force in a ring as long as the largest
    /// distance between a spring's endpoint numbers, and reads its springs' far ends from
    /// memory, so a scene numbered along its springs steps faster: a cloth-1000 numbered at
    /// random 5 to 11 times (`benches/README.md`). The physics is the same; only the order
    /// in which each particle's forces add up changes, so trajectories agree to rounding,
    /// not bit for bit. A [`crate::Simulation`] does this itself for large scenes whose
    /// springs join distant numbers, behind its API (see there); this is the same
    /// renumbering, for a caller that wants the numbers, or smaller scenes.
    ///
    /// Refused with [`SceneError::RenumberedWithForces`] when the scene has user forces,
    /// whose particle numbers mote cannot change: renumber first, then add them.
    ///
    /// ```
    /// use mote_core::{Particle, Scene, Spring, Vec3};
    /// # fn main() -> Result<(), mote_core::SceneError> {
    /// // A chain whose particles were numbered out of order: 0 - 2 - 1.
    /// let mut scene = Scene::new();
    /// for x in [0.0, 2.0, 1.0] {
    ///     scene.add_particle(Particle::new(Vec3::new(x, 0.0, 0.0)))?;
    /// }
    /// scene.add_springs([Spring::new(0, 2, 10.0), Spring::new(2, 1, 10.0)])?;
    /// let (local, order) = scene.renumbered()?;
    /// for (new, &old) in order.iter().enumerate() {
    ///     assert_eq!(local.initial_state().positions()[new], scene.initial_state().positions()[old]);
    /// }
    /// // Each spring now joins neighbouring numbers.
    /// assert!(local.springs().all(|s| s.a.abs_diff(s.b) == 1));
    /// # Ok(()) }
    /// ```
    pub fn renumbered(&self) -> Result<(Scene, Vec<usize>), SceneError> {
        if !self.forces.is_empty() {
            return Err(SceneError::RenumberedWithForces {
                forces: self.forces.len(),
            });
        }
        let order = crate::ordering::reverse_cuthill_mckee(
            self.particle_count(),
            self.links.iter().map(|l| (l.a(), l.b())),
        );
        let mut new = vec![0; order.len()];
        for (k, &old) in order.iter().enumerate() {
            new[old] = k;
        }
        fn permuted<T: Copy>(values: &[T], order: &[usize]) -> Vec<T> {
            order.iter().map(|&old| values[old]).collect()
        }
        // The stored springs keep their places (and `spring_ids` its meaning: each stored
        // spring's endpoints are renamed, not swapped); a Simulation orders them again.
        let links = self
            .links
            .par_iter()
            .map(|l| l.renamed(new[l.a()], new[l.b()]))
            .collect();
        let scene = Scene {
            gravity: self.gravity,
            drag: self.drag,
            x0: Arc::new(permuted(&self.x0, &order)),
            v0: Arc::new(permuted(&self.v0, &order)),
            mass: Arc::new(permuted(&self.mass, &order)),
            inv_mass: Arc::new(permuted(&self.inv_mass, &order)),
            links: Arc::new(links),
            spring_ids: self.spring_ids.clone(),
            forces: Vec::new(),
            own_radius: if self.own_radius.is_empty() {
                Vec::new()
            } else {
                order.iter().map(|&old| self.own_radius(old)).collect()
            },
            default_radius: self.default_radius,
            #[cfg(feature = "collision")]
            colliders: self.colliders.clone(),
            free: self.free,
            dampers: self.dampers,
        };
        Ok((scene, order))
    }

    pub(crate) fn links(&self) -> &[Link] {
        &self.links
    }

    pub(crate) fn forces(&self) -> &[Arc<dyn Force>] {
        &self.forces
    }

    /// The sizes of the scene's parts (see [`Layout`]).
    /// Sets every spring's stiffness to `s` times that of the same spring in `original`
    /// (a clone of this scene; dampers as they are): the softened problems of Newton's
    /// continuation in stiffness.
    #[cfg(feature = "implicit")]
    pub(crate) fn scale_stiffness_from(&mut self, original: &Scene, s: Real) {
        let links = std::sync::Arc::make_mut(&mut self.links);
        for (link, o) in links.iter_mut().zip(original.links()) {
            link.hooke = o.hooke * s;
        }
    }

    pub(crate) fn layout(&self) -> Layout {
        Layout {
            particles: self.x0.len(),
            free: self.free,
            springs: self.links.len(),
            forces: self.forces.len(),
            #[cfg(feature = "collision")]
            colliders: self.colliders.len(),
        }
    }

    /// Whether any spring has a damper.
    pub(crate) fn has_dampers(&self) -> bool {
        self.dampers > 0
    }

    /// Checks that `state` fits this scene.
    pub(crate) fn check_state(&self, state: &State) -> Result<(), crate::error::StepError> {
        if state.particle_count() != self.particle_count() {
            return Err(crate::error::StepError::StateMismatch {
                scene_particles: self.particle_count(),
                state_particles: state.particle_count(),
            });
        }
        Ok(())
    }
}
