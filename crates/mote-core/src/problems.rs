//! Ready-made scenes used by the examples, tests and benchmarks, defined once.

#[cfg(feature = "collision")]
use crate::collision::{Collider, Material, Shape};
use crate::error::SceneError;
use crate::forces::spring::MAX_PARTICLES;
use crate::math::{Real, Vec3};
use crate::scene::{Particle, Scene, Spring};

/// Standard gravity used by the ready-made scenes [m/s^2].
pub const GRAVITY: Vec3 = Vec3::new(0.0, -9.8, 0.0);

/// The cloth-N benchmark scene (`shared/scenes/cloth.md`): `n x n` particles on a grid in the
/// x-z plane at height 1 m, spacing `1/(n-1)`, mass `1/n^2` kg each, pinned at particles
/// (0, 0) and (n-1, 0); structural, shear and bend springs (about `6 n^2`) of stiffness
/// `stiffness` [N per unit strain] and damping 0.01 N s/m, resting at their initial length;
/// gravity (0, -9.8, 0). Particle (i, j) has index `i n + j`. The benchmark uses
/// `stiffness = 1000`.
///
/// ```
/// let scene = mote_core::problems::cloth(32, 1e3)?;
/// assert_eq!(scene.particle_count(), 1024);
/// assert_eq!(scene.spring_count(), 2 * 32 * 31 + 2 * 31 * 31 + 2 * 32 * 30);
/// # Ok::<(), mote_core::SceneError>(())
/// ```
pub fn cloth(n: usize, stiffness: Real) -> Result<Scene, SceneError> {
    cloth_grid(n, stiffness, CLOTH_DAMPING, true)
}

/// Damping \[N s/m\] of every spring of [`cloth`].
pub const CLOTH_DAMPING: Real = 0.01;

/// [`cloth`] with the damping `damping` \[N s/m\] on every spring instead of
/// [`CLOTH_DAMPING`].
///
/// ```
/// let scene = mote_core::problems::damped_cloth(8, 1e3, 1.0)?;
/// assert!(scene.springs().all(|s| s.damping == 1.0));
/// # Ok::<(), mote_core::SceneError>(())
/// ```
pub fn damped_cloth(n: usize, stiffness: Real, damping: Real) -> Result<Scene, SceneError> {
    cloth_grid(n, stiffness, damping, true)
}

/// Radius \[m\] of the sphere in [`cloth_on_sphere`].
pub const SPHERE_RADIUS: Real = 0.2;
/// Centre \[m\] of the sphere in [`cloth_on_sphere`]: under the middle of the cloth, the
/// sphere resting on the ground.
pub const SPHERE_CENTRE: Vec3 = Vec3::new(0.5, 0.2, 0.5);

#[cfg(feature = "collision")]
/// cloth-N without its pins, falling on a sphere (radius [`SPHERE_RADIUS`], centre
/// [`SPHERE_CENTRE`], inelastic, friction 0.5) that stands on the ground (the plane y = 0,
/// inelastic, friction 0.5): collider 0 is the sphere, collider 1 the ground.
///
/// ```
/// let scene = mote_core::problems::cloth_on_sphere(20, 1e3)?;
/// assert_eq!((scene.particle_count(), scene.collider_count()), (400, 2));
/// # Ok::<(), mote_core::SceneError>(())
/// ```
pub fn cloth_on_sphere(n: usize, stiffness: Real) -> Result<Scene, SceneError> {
    let mut scene = cloth_grid(n, stiffness, CLOTH_DAMPING, false)?;
    let rough = Material::inelastic().with_friction(0.5);
    let sphere = Shape::sphere(SPHERE_RADIUS).expect("a positive radius");
    let ground = Shape::half_space(Vec3::y(), 0.0).expect("a unit normal");
    scene.add_colliders([
        Collider::new(sphere).at(SPHERE_CENTRE).with_material(rough),
        Collider::new(ground).with_material(rough),
    ])?;
    Ok(scene)
}

fn cloth_grid(n: usize, stiffness: Real, damping: Real, pinned: bool) -> Result<Scene, SceneError> {
    if n < 2 {
        return Err(SceneError::InvalidParameter {
            name: "cloth size n (at least 2)",
            value: n as Real,
        });
    }
    let (count, mut springs) = room(n.checked_mul(n), 6)?;
    let mut scene = Scene::new();
    scene.set_gravity(GRAVITY)?;
    let h = 1.0 / (n - 1) as Real;
    let m = 1.0 / count as Real;
    scene.add_particles((0..count).map(|p| {
        let (i, j) = (p / n, p % n);
        let particle = Particle::new(Vec3::new(i as Real * h, 1.0, j as Real * h)).with_mass(m);
        if pinned && j == 0 && (i == 0 || i == n - 1) {
            particle.pinned()
        } else {
            particle
        }
    }))?;
    let id = |i: usize, j: usize| i * n + j;
    for i in 0..n {
        for j in 0..n {
            let mut link = |a: usize, b: usize| {
                let (a, b) = (a.min(b), a.max(b));
                springs.push(Spring::new(a, b, stiffness).with_damping(damping))
            };
            if i + 1 < n {
                link(id(i, j), id(i + 1, j));
            }
            if j + 1 < n {
                link(id(i, j), id(i, j + 1));
            }
            if i + 1 < n && j + 1 < n {
                link(id(i, j), id(i + 1, j + 1));
                link(id(i + 1, j), id(i, j + 1));
            }
            if i + 2 < n {
                link(id(i, j), id(i + 2, j));
            }
            if j + 2 < n {
                link(id(i, j), id(i, j + 2));
            }
        }
    }
    // Sorted by endpoints, the order a sweep over the particles wants (`Scene::order_springs`).
    springs.sort_by_key(|s| (s.a, s.b));
    scene.add_springs(springs)?;
    Ok(scene)
}

/// Room for a ready-made scene of `count` particles (none where the count overflowed) with
/// up to `springs_each` springs per particle: the count, and an empty list of springs with
/// that room. More particles than a scene holds, or than memory can hold, is an error, not
/// an abort (`cloth(1 << 40)`).
fn room(count: Option<usize>, springs_each: usize) -> Result<(usize, Vec<Spring>), SceneError> {
    let count = count
        .filter(|&c| c <= MAX_PARTICLES)
        .ok_or(SceneError::TooManyParticles {
            count: count.unwrap_or(usize::MAX),
            max: MAX_PARTICLES,
        })?;
    let springs = count.saturating_mul(springs_each);
    let mut list = Vec::new();
    list.try_reserve_exact(springs)
        .map_err(|_| SceneError::OutOfMemory {
            what: "springs",
            count: springs,
        })?;
    Ok((count, list))
}

/// Side of the block of [`hanging_block`] \[m\].
pub const BLOCK_SIDE: Real = 0.2;
/// Density of the block of [`hanging_block`] \[kg/m^3\] (a jelly's, about water's).
pub const BLOCK_DENSITY: Real = 1000.0;
/// Damping \[N s/m\] of every spring of [`hanging_block`].
pub const BLOCK_DAMPING: Real = 0.01;

/// A soft block hanging from its top face: `n x n x n` particles on a cubic lattice of side
/// [`BLOCK_SIDE`] (spacing `BLOCK_SIDE/(n-1)`), from (0, 1, 0) to (0.2, 1.2, 0.2), each of mass
/// `BLOCK_DENSITY BLOCK_SIDE^3 / n^3` (8 kg in all); the particles of its top face (y = 1.2)
/// pinned; springs along the lattice's edges and both diagonals of every face (about
/// `9 n^3`), stiffness `stiffness` [N per unit strain] and damping [`BLOCK_DAMPING`], resting
/// at their initial lengths; gravity (0, -9.8, 0). Released at rest, it stretches under its
/// weight, wobbles and settles: at `stiffness = 10` like a jelly (its bottom sags by 6 mm at
/// `n = 8` and 1.5 mm at `n = 16`, where more springs share the load), at `1e4` like a stiff
/// rubber (3 um at `n = 12`). Particle (i, j, l) at (i s, 1 + j s, l s) has index
/// `(i n + j) n + l`.
///
/// A graph of another shape than cloth's for the implicit benchmarks (issue 12): a 3-D
/// lattice, whose Cholesky factor fills far more than a sheet's, and whose Newton matrix
/// changes slowly once the first wobble has passed.
///
/// ```
/// let scene = mote_core::problems::hanging_block(6, 1e4)?;
/// assert_eq!(scene.particle_count(), 216);
/// // 3 n^2 (n-1) edges and 6 n (n-1)^2 face diagonals.
/// assert_eq!(scene.spring_count(), 3 * 36 * 5 + 6 * 6 * 25);
/// assert_eq!(scene.inverse_masses().iter().filter(|&&w| w == 0.0).count(), 36);
/// # Ok::<(), mote_core::SceneError>(())
/// ```
pub fn hanging_block(n: usize, stiffness: Real) -> Result<Scene, SceneError> {
    if n < 2 {
        return Err(SceneError::InvalidParameter {
            name: "block size n (at least 2)",
            value: n as Real,
        });
    }
    let (count, mut springs) = room(n.checked_mul(n).and_then(|c| c.checked_mul(n)), 9)?;
    let s = BLOCK_SIDE / (n - 1) as Real;
    let mass = BLOCK_DENSITY * BLOCK_SIDE.powi(3) / count as Real;
    let id = |i: usize, j: usize, l: usize| (i * n + j) * n + l;
    let mut scene = Scene::new();
    scene.set_gravity(GRAVITY)?;
    scene.add_particles((0..count).map(|p| {
        let (i, j, l) = (p / (n * n), p / n % n, p % n);
        let at = Vec3::new(i as Real * s, 1.0 + j as Real * s, l as Real * s);
        let p = Particle::new(at).with_mass(mass);
        if j == n - 1 { p.pinned() } else { p }
    }))?;
    // Forward neighbours: the three edges, and both diagonals of the three faces.
    const STEPS: [(isize, isize, isize); 9] = [
        (1, 0, 0),
        (0, 1, 0),
        (0, 0, 1),
        (1, 1, 0),
        (1, -1, 0),
        (1, 0, 1),
        (1, 0, -1),
        (0, 1, 1),
        (0, 1, -1),
    ];
    let inside = |c: usize, d: isize| c.checked_add_signed(d).filter(|&c| c < n);
    for i in 0..n {
        for j in 0..n {
            for l in 0..n {
                for (di, dj, dl) in STEPS {
                    if let (Some(a), Some(b), Some(c)) =
                        (inside(i, di), inside(j, dj), inside(l, dl))
                    {
                        springs.push(
                            Spring::new(id(i, j, l), id(a, b, c), stiffness)
                                .with_damping(BLOCK_DAMPING),
                        );
                    }
                }
            }
        }
    }
    scene.add_springs(springs)?;
    Ok(scene)
}

/// A chain of `n` particles of mass `mass` \[kg\] hanging in -y from a pinned anchor at the
/// origin (particle 0), joined by springs of stiffness `stiffness` [N per unit strain],
/// damping `damping` [N s/m] and rest length `spacing` \[m\], initially at rest length (so it
/// first stretches under gravity).
///
/// ```
/// let scene = mote_core::problems::chain(20, 1e5, 0.0, 0.01, 0.05)?;
/// assert_eq!((scene.particle_count(), scene.spring_count()), (21, 20));
/// # Ok::<(), mote_core::SceneError>(())
/// ```
pub fn chain(
    n: usize,
    stiffness: Real,
    damping: Real,
    mass: Real,
    spacing: Real,
) -> Result<Scene, SceneError> {
    room(n.checked_add(1), 0)?;
    let mut scene = Scene::new();
    scene.set_gravity(GRAVITY)?;
    scene.add_particle(Particle::new(Vec3::zeros()).pinned())?;
    scene.add_particles(
        (1..=n).map(|i| Particle::new(Vec3::new(0.0, -(i as Real) * spacing, 0.0)).with_mass(mass)),
    )?;
    scene.add_springs((1..=n).map(|i| {
        Spring::new(i - 1, i, stiffness)
            .with_damping(damping)
            .with_rest_length(spacing)
    }))?;
    Ok(scene)
}

/// The static equilibrium of [`chain`]: each spring stretched by the weight it carries,
/// `(n - i + 1) m g l / k` for spring `i`. Returns the positions, anchor first.
pub fn chain_equilibrium(n: usize, stiffness: Real, mass: Real, spacing: Real) -> Vec<Vec3> {
    let mut y = 0.0;
    let mut positions = vec![Vec3::zeros()];
    for i in 1..=n {
        let carried = (n - i + 1) as Real * mass * GRAVITY.norm();
        y -= spacing * (1.0 + carried / stiffness);
        positions.push(Vec3::new(0.0, y, 0.0));
    }
    positions
}
