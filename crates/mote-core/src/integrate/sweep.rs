//! The fused force sweep of the explicit methods: forces and the integrator's update in one
//! pass over the particles, on any number of threads, bit for bit the same.
//!
//! **One pass.** With the springs stored sorted by their lower endpoint
//! ([`Scene::order_springs`](crate::Scene)), a sweep over the particles in index order has met
//! every spring of particle `i` once it has done the springs whose lower endpoint is `i`: the
//! others, from lower particles, came before. So `i`'s force is complete there and the
//! integrator updates `i` at once ([`Sink::take`]), while its data is in cache. Forces
//! accumulate in a ring of slots, a power of two above the largest endpoint distance (`2N + 1`
//! for cloth-N: 48 KiB at N = 1000), so the accumulators never go to memory.
//!
//! **The same bits.** Each particle's force is summed in the order of [`super::total`]: the
//! external force, then the springs in their stored order. So a sweep gives exactly the
//! forces of the plain loops.
//!
//! **Colliders.** A sink may test each particle it moves against the scene's static
//! half-spaces ([`Sink::clear`]); where every particle stayed clear of them, the step has no
//! collision pass (it would change nothing). The sinks of the explicit fixed-step methods
//! do, where every collider is a static half-space.
//!
//! Scenes whose springs form a stencil (a cloth's grid) take the four-lane sweep of
//! [`super::stencil`] instead, from [`STENCIL_MIN`] particles up; other scenes of fewer than
//! [`SWEEP_MIN`] particles, and stencil scenes of fewer than [`STENCIL_MIN`], take the plain
//! loops.
//!
//! **Threads.** The particles are cut into blocks, one per thread, each at least a ring long. A block's springs whose upper
//! endpoint lies in the next block ("outgoing", a few rows of a cloth) are evaluated first,
//! once, into a halo; then every block sweeps on its own thread, taking its outgoing springs'
//! forces from the halo, and the next block adds them to its particles' external forces
//! before its own springs, which is where they come in the stored order. So the sums, and
//! the results, do not depend on the number of blocks: one thread and two give the same bits.

use std::ops::Range;

use super::stencil::Stencil;
use crate::forces::spring::{Link, force as spring_force};
use crate::math::{Real, Vec3};
use crate::scene::{Layout, Scene};

/// Particles below which the explicit methods take the plain loops instead of the general
/// sweep, and a stencil sweep runs on one thread: while a scene's data stays in the core's
/// caches the three simple loops run faster than the general sweep (cloth-32 and cloth-100:
/// 41 against 47 ns per particle-step), and from there the sweep runs faster on one thread
/// and on several (cloth-316: 87 against 71 ns on one thread, 35 on two;
/// `benches/explicit.rs`). A stencil sweep runs faster than the plain loops from
/// [`STENCIL_MIN`] particles up (cloth-32: 61 against 77 ns, cloth-100: 51 against 72, one
/// thread, 2026-12-21).
pub(crate) const SWEEP_MIN: usize = 20_000;

/// Particles below which a scene whose springs form a stencil takes the plain loops too: the
/// stencil sweep's fixed cost per pass (halos, rings, partial groups of four) outweighs its
/// gain on the smallest scenes. Symplectic Euler on one thread, best of 5 (2026-12-21):
/// cloth-12 (144 particles) 67 ns per particle-step against 60 with the plain loops, cloth-16
/// (256) 57 against 62, cloth-32 54 against 68; a two-particle oscillator under RK4 ran 2.5
/// to 3 times slower in the stencil sweep.
pub(crate) const STENCIL_MIN: usize = 200;

/// The external force on a particle of mass `m` moving at `v`: `m g - c_air v`.
#[inline(always)]
pub(super) fn external(g: &Vec3, drag: Real, m: Real, v: &Vec3) -> Vec3 {
    if drag > 0.0 { g * m - v * drag } else { g * m }
}

/// Four particles' forces given by component (`f[c][t]`), by particle.
#[inline(always)]
pub(super) fn by_particle(f: &[[Real; 4]; 3]) -> [Vec3; 4] {
    std::array::from_fn(|t| Vec3::new(f[0][t], f[1][t], f[2][t]))
}

/// What a sweep hands each particle's force to: an integrator's update of one block of
/// particles, holding the positions and velocities the forces are taken at.
pub(crate) trait Sink: Send + Sized {
    /// Positions of the block's particles \[m\] (index 0 is its first).
    fn positions(&self) -> &[Vec3];
    /// Velocities of the block's particles \[m/s\].
    fn velocities(&self) -> &[Vec3];
    /// The complete force \[N\] on the block's particle `k`. After this the sweep reads
    /// neither its position nor its velocity again, so the sink may overwrite them.
    fn take(&mut self, k: usize, f: Vec3);
    /// The complete forces \[N\] on the block's particles `k..k + 4`, by component (`f[c][t]`
    /// is component `c` of particle `k + t`'s): the same as four [`Sink::take`]s in order.
    #[inline(always)]
    fn take4(&mut self, k: usize, f: &[[Real; 4]; 3]) {
        for (t, f) in by_particle(f).into_iter().enumerate() {
            self.take(k + t, f);
        }
    }
    /// The sinks of particles `..k` and `k..`.
    fn split_at(self, k: usize) -> (Self, Self);
    /// Whether every value it wrote was finite (false may be a false alarm: the caller then
    /// looks for the culprit).
    fn finite(&self) -> bool;
    /// Whether every particle it moved stayed clear of the scene's static half-spaces at
    /// both ends of its step (then the collision pass has nothing to do); false if it did
    /// not test.
    fn clear(&self) -> bool {
        false
    }
}

/// The static half-spaces `(outward normal, offset)` a sink tests the particles it moves
/// against, and the particles' radius \[m\] ([`Prepared::sweep_planes`](super::Prepared)); none
/// where the collision pass must test them itself.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Planes<'a> {
    pub planes: &'a [(Vec3, Real)],
    // Without collisions there are no planes, and nothing reads it.
    #[cfg_attr(not(feature = "collision"), allow(dead_code))]
    pub radius: Real,
}

impl Planes<'_> {
    /// Whether there is nothing to test.
    pub fn is_empty(&self) -> bool {
        self.planes.is_empty()
    }

    /// Whether a particle of inverse mass `w` moving from `x0` to `x1` stays clear of every
    /// plane at both ends; a pinned one (`w = 0`) does not move, and the pass skips it too.
    #[cfg(feature = "collision")]
    #[inline(always)]
    pub fn keep_clear(&self, w: Real, x0: &Vec3, x1: &Vec3) -> bool {
        let r = self.radius;
        let clear = match self.planes {
            // One plane (a ground), the common case, without the loop: the same test.
            [(n, offset)] => (n.dot(x0) - offset - r >= 0.0) & (n.dot(x1) - offset - r >= 0.0),
            planes => crate::contact::clear_of(planes, x0, x1, r),
        };
        (w == 0.0) | clear
    }
}

/// What a sweep's sink reports of the values it wrote (see [`Sink::finite`] and
/// [`Sink::clear`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Written {
    pub finite: bool,
    pub clear: bool,
}

impl Written {
    /// What `sink` reports.
    pub(super) fn of<S: Sink>(sink: &S) -> Self {
        Written {
            finite: sink.finite(),
            clear: sink.clear(),
        }
    }

    /// Both blocks' reports together.
    pub(super) fn and(self, other: Written) -> Self {
        Written {
            finite: self.finite && other.finite,
            clear: self.clear && other.clear,
        }
    }
}

/// A block of the sweep: its particles, springs (stored indices) and halo slots.
#[derive(Debug, Clone, Default)]
struct Block {
    particles: Range<usize>,
    springs: Range<usize>,
    /// Its outgoing springs' slots in `Sweep::halo` and `Sweep::outgoing`.
    halo: Range<usize>,
    /// The halo entries ending in it, in `Sweep::incoming`.
    incoming: Range<usize>,
}

/// The plan of a sweep over one scene, and its buffers.
#[derive(Debug, Clone, Default)]
pub(crate) struct Sweep {
    /// The layout and thread count it was built for.
    built_for: Option<(Layout, usize)>,
    /// Whether the scene can be swept: springs sorted by lower endpoint, no user forces.
    usable: bool,
    /// Slots per ring, less one.
    mask: usize,
    blocks: Vec<Block>,
    /// One ring per block.
    rings: Vec<Vec3>,
    /// The springs leaving each block (stored indices), block after block.
    outgoing: Vec<u32>,
    /// Their forces on their lower endpoints, this evaluation.
    halo: Vec<Option<Vec3>>,
    /// (particle, halo slot) of each outgoing spring, by block of the particle, sorted.
    incoming: Vec<(u32, u32)>,
    /// The plan of a stencil sweep, which replaces the above where the springs form one.
    stencil: Option<Stencil>,
}

impl Sweep {
    /// Plans the sweep of `scene` on `threads` threads unless already planned; whether the
    /// scene can be swept.
    pub(crate) fn prepare(&mut self, scene: &Scene, threads: usize) -> bool {
        let key = (scene.layout(), threads);
        if self.built_for == Some(key) {
            return self.usable;
        }
        *self = Sweep {
            built_for: Some(key),
            ..Sweep::default()
        };
        let links = scene.links();
        let n = scene.particle_count();
        self.usable = scene.force_count() == 0
            && links.iter().all(|l| l.a() < l.b())
            && links.windows(2).all(|w| w[0].a() <= w[1].a());
        if !self.usable {
            return false;
        }
        let threads = if n >= SWEEP_MIN { threads } else { 1 };
        if n >= STENCIL_MIN {
            self.stencil = Stencil::plan(scene, threads);
        }
        if self.stencil.is_some() {
            return true;
        }
        if n < SWEEP_MIN {
            self.usable = false;
            return false;
        }
        let reach = links.iter().map(|l| l.b() - l.a()).max().unwrap_or(0);
        let ring = (reach + 1).next_power_of_two().min(n.next_power_of_two());
        self.mask = ring - 1;
        let count = threads.min(n / ring).max(1);
        let bounds: Vec<usize> = (0..=count).map(|k| k * n / count).collect();
        for k in 0..count {
            let particles = bounds[k]..bounds[k + 1];
            let first = links.partition_point(|l| l.a() < particles.start);
            let last = links.partition_point(|l| l.a() < particles.end);
            let halo_start = self.outgoing.len();
            self.outgoing.extend(
                (first..last)
                    .filter(|&s| links[s].b() >= particles.end)
                    .map(|s| s as u32),
            );
            self.blocks.push(Block {
                particles,
                springs: first..last,
                halo: halo_start..self.outgoing.len(),
                incoming: 0..0,
            });
        }
        self.halo = vec![None; self.outgoing.len()];
        // The halo entries ending in each block, by particle and then in stored order (the
        // slots are in stored order): block k's come from block k - 1 only, since a block is
        // at least a ring long and a spring reaches less than a ring.
        let mut incoming: Vec<(u32, u32)> = self
            .outgoing
            .iter()
            .enumerate()
            .map(|(h, &s)| (links[s as usize].b() as u32, h as u32))
            .collect();
        incoming.sort_unstable();
        for block in &mut self.blocks {
            let (start, end) = (block.particles.start as u32, block.particles.end as u32);
            block.incoming = incoming.partition_point(|&(p, _)| p < start)
                ..incoming.partition_point(|&(p, _)| p < end);
        }
        self.incoming = incoming;
        self.rings = vec![Vec3::zeros(); count * ring];
        true
    }

    /// Sweeps `scene` (prepared, usable): hands every particle's force to `sink`, which covers
    /// all particles; what it reports of the values it wrote.
    pub(crate) fn run<S: Sink>(&mut self, scene: &Scene, sink: S) -> Written {
        debug_assert!(self.usable && sink.positions().len() == scene.particle_count());
        if let Some(stencil) = &mut self.stencil {
            return stencil.run(scene, sink);
        }
        let links = scene.links();
        {
            let (x, v) = (sink.positions(), sink.velocities());
            for (slot, &s) in self.halo.iter_mut().zip(&self.outgoing) {
                let link = &links[s as usize];
                let (a, b) = (link.a(), link.b());
                *slot = spring_force(link, &x[a], &x[b], &v[a], &v[b]);
            }
        }
        let shared = Shared {
            scene,
            links,
            mask: self.mask,
            halo: &self.halo,
            incoming: &self.incoming,
        };
        shared.blocks(&self.blocks, &mut self.rings, sink)
    }
}

/// What every block of one sweep reads.
struct Shared<'a> {
    scene: &'a Scene,
    links: &'a [Link],
    mask: usize,
    halo: &'a [Option<Vec3>],
    incoming: &'a [(u32, u32)],
}

impl Shared<'_> {
    /// Sweeps `blocks` (consecutive) with their `rings` into `sink`, which covers their
    /// particles: halves in parallel.
    fn blocks<S: Sink>(&self, blocks: &[Block], rings: &mut [Vec3], sink: S) -> Written {
        if let [block] = blocks {
            return self.block(block, rings, sink);
        }
        let mid = blocks.len() / 2;
        let split = blocks[mid].particles.start - blocks[0].particles.start;
        let (low, high) = sink.split_at(split);
        let (low_rings, high_rings) = rings.split_at_mut(mid * (self.mask + 1));
        let (a, b) = rayon::join(
            || self.blocks(&blocks[..mid], low_rings, low),
            || self.blocks(&blocks[mid..], high_rings, high),
        );
        a.and(b)
    }

    /// Sweeps one block into `sink` (its particles, from index 0).
    fn block<S: Sink>(&self, block: &Block, ring: &mut [Vec3], mut sink: S) -> Written {
        let (g, drag) = (self.scene.gravity(), self.scene.drag());
        let m = &self.scene.masses()[block.particles.clone()];
        let (p0, p1) = (block.particles.start, block.particles.end);
        let mask = self.mask;
        let len = mask + 1;
        let mut next_incoming = block.incoming.start;
        // The force a particle starts with: external, then the halo's springs ending in it.
        let mut start = |k: usize, v: &Vec3| {
            let mut f = external(&g, drag, m[k], v);
            let i = (p0 + k) as u32;
            while next_incoming < block.incoming.end && self.incoming[next_incoming].0 == i {
                if let Some(fa) = self.halo[self.incoming[next_incoming].1 as usize] {
                    f -= fa;
                }
                next_incoming += 1;
            }
            f
        };
        for k in 0..len.min(p1 - p0) {
            ring[(p0 + k) & mask] = start(k, &sink.velocities()[k]);
        }
        let mut s = block.springs.start;
        let mut h = block.halo.start;
        for i in p0..p1 {
            let k = i - p0;
            // i's own springs add to a register, not through its slot (the same sum, in the
            // same order).
            let mut fi = ring[i & mask];
            while s < block.springs.end && self.links[s].a() == i {
                let link = &self.links[s];
                let b = link.b();
                if b >= p1 {
                    if let Some(fa) = self.halo[h] {
                        fi += fa;
                    }
                    h += 1;
                } else {
                    let (x, v) = (sink.positions(), sink.velocities());
                    let kb = b - p0;
                    if let Some(fa) = spring_force(link, &x[k], &x[kb], &v[k], &v[kb]) {
                        fi += fa;
                        ring[b & mask] -= fa;
                    }
                }
                s += 1;
            }
            sink.take(k, fi);
            if k + len < p1 - p0 {
                ring[i & mask] = start(k + len, &sink.velocities()[k + len]);
            }
        }
        Written::of(&sink)
    }
}
