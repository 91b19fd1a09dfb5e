//! The stencil sweep: the fused force sweep for scenes whose springs join each particle to a
//! few fixed index offsets ahead of it (a cloth's grid: `1, 2, N - 1, N, N + 1, 2N`), four
//! particles at a time.
//!
//! **Why.** The general sweep ([`super::sweep`]) walks each particle's springs one by one and
//! scatters every force into a ring of particle slots: its bookkeeping (the loop over a
//! particle's springs, the ring, the halo) costs as much as the springs' arithmetic
//! (`benches/README.md`, issue 13). Where the springs form a stencil, a run of consecutive
//! particles has its springs at the same offsets, so four consecutive particles and their
//! four partners at one offset are contiguous in memory: their springs are evaluated in four
//! lanes (AVX2 where the processor has it), and each spring's force goes to a ring of its
//! offset, indexed by its lower endpoint, from which its upper endpoint gathers it.
//!
//! **The same bits.** A particle's force is summed in the order of [`super::total`]: the
//! external force, then its springs in their stored order, which sorted by endpoints
//! ([`Scene::order_springs`]) is the springs from below by decreasing offset, then its own by
//! increasing offset. The lanes do each spring's operations in the order
//! [`crate::forces::spring::force`] does; a missing spring (or one whose endpoints coincide)
//! subtracts `+0` (which leaves any sum as it is) or adds nothing. So a stencil sweep gives
//! exactly the forces of the plain loops, on any number of threads, with or without AVX2
//! (`tests/threads.rs`).
//!
//! **Threads.** As in the general sweep, the particles are cut into blocks (at multiples of
//! four), one per thread. The forces of the springs that leave a block are evaluated first,
//! at the step's start, into its halo: the block takes them from there, and the next block
//! starts its rings with them, so no block reads a particle another one moves.

// Lanes `t` and components `c` index several arrays at once: plain index loops read best.
#![allow(clippy::needless_range_loop)]

use std::ops::Range;

use super::sweep::{Sink, Written, external};
use crate::forces::spring::{Link, force as spring_force};
use crate::math::{Real, Vec3};
use crate::scene::Scene;

/// Particles per group: one AVX2 register of `f64`.
const LANES: usize = 4;

/// The most distinct offsets a stencil may have (a particle's springs are a bit mask).
const MAX_OFFSETS: usize = 8;

/// A block of a stencil sweep: its particles (starting at a multiple of [`LANES`]) and the
/// stored index of its first particle's first spring.
#[derive(Debug, Clone)]
struct Block {
    particles: Range<usize>,
    first_spring: usize,
}

/// The rings of one block's buffer: for each offset `q` and component `c`, a ring of
/// `mask[q] + 1` slots by lower endpoint (a power of two, at least the offset plus a group:
/// a slot is read `offsets[q]` particles after it is written, and a group writes four), with
/// [`LANES`] slots more that repeat its first ones (so that a group reads four consecutive
/// slots without wrapping), from `start[q] + c (mask[q] + 1 + LANES)`.
#[derive(Debug, Clone, Copy)]
struct RingShape {
    mask: [usize; MAX_OFFSETS],
    start: [usize; MAX_OFFSETS],
    /// The buffer's length.
    len: usize,
}

impl RingShape {
    fn of(offsets: &[usize]) -> RingShape {
        let mut shape = RingShape {
            mask: [0; MAX_OFFSETS],
            start: [0; MAX_OFFSETS],
            len: 0,
        };
        for (q, &o) in offsets.iter().enumerate() {
            shape.mask[q] = (o + LANES).next_power_of_two() - 1;
            shape.start[q] = shape.len;
            shape.len += 3 * shape.ring(q);
        }
        shape
    }

    /// The length of offset `q`'s rings, with the repeated slots.
    #[inline(always)]
    fn ring(&self, q: usize) -> usize {
        self.mask[q] + 1 + LANES
    }

    /// Where the ring of offset `q` and component `c` starts.
    #[inline(always)]
    fn base(&self, q: usize, c: usize) -> usize {
        self.start[q] + c * self.ring(q)
    }
}

/// The plan of a stencil sweep over one scene, and its buffers.
#[derive(Debug, Clone)]
pub(super) struct Stencil {
    /// The distinct offsets `b - a` of the springs, increasing.
    offsets: Vec<usize>,
    /// Per particle, bit `q`: it has a spring to the particle `offsets[q]` ahead.
    masks: Vec<u8>,
    /// The mask of a particle with every offset's spring.
    full: u8,
    /// Where each offset's rings lie in a block's buffer, and their sizes.
    shape: RingShape,
    /// Whether the four-lane kernel runs in AVX2.
    avx2: bool,
    blocks: Vec<Block>,
    /// One buffer of rings per block, laid out as `shape` says.
    rings: Vec<Vec<Real>>,
    /// Per block but the last, the forces on their lower endpoints of the springs leaving
    /// it: for each of its last `reach` particles, one entry per offset.
    halos: Vec<Vec<Option<Vec3>>>,
}

impl Stencil {
    /// The stencil plan of `scene` (springs sorted by endpoints, each lower first) on
    /// `threads` threads, or `None` when its springs are no stencil: more than
    /// [`MAX_OFFSETS`] distinct offsets, or two springs between the same particles.
    pub(super) fn plan(scene: &Scene, threads: usize) -> Option<Stencil> {
        let links = scene.links();
        let n = scene.particle_count();
        let mut offsets: Vec<usize> = Vec::with_capacity(MAX_OFFSETS);
        for link in links {
            let o = link.b() - link.a();
            if !offsets.contains(&o) {
                if offsets.len() == MAX_OFFSETS {
                    return None;
                }
                offsets.push(o);
            }
        }
        offsets.sort_unstable();
        let reach = *offsets.last()?;
        if links
            .windows(2)
            .any(|w| (w[0].a(), w[0].b()) == (w[1].a(), w[1].b()))
        {
            return None;
        }
        let mut masks = vec![0u8; n];
        for link in links {
            let q = offsets.partition_point(|&o| o < link.b() - link.a());
            masks[link.a()] |= 1 << q;
        }
        let ring = (reach + LANES).next_power_of_two();
        let count = threads.min(n / ring).max(1);
        let bounds: Vec<usize> = (0..=count)
            .map(|k| {
                if k == count {
                    n
                } else {
                    k * n / count / LANES * LANES
                }
            })
            .collect();
        let blocks: Vec<Block> = bounds
            .windows(2)
            .map(|w| Block {
                particles: w[0]..w[1],
                first_spring: links.partition_point(|l| l.a() < w[0]),
            })
            .collect();
        let shape = RingShape::of(&offsets);
        Some(Stencil {
            full: (1u16 << offsets.len()).wrapping_sub(1) as u8,
            masks,
            avx2: avx2(),
            rings: vec![vec![0.0; shape.len]; count],
            shape,
            halos: vec![vec![None; reach * offsets.len()]; count - 1],
            blocks,
            offsets,
        })
    }

    /// The largest offset.
    fn reach(&self) -> usize {
        self.offsets[self.offsets.len() - 1]
    }

    /// Sweeps `scene` (planned) into `sink`, which covers all particles; whether everything
    /// it wrote was finite.
    pub(super) fn run<S: Sink>(&mut self, scene: &Scene, sink: S) -> Written {
        debug_assert!(sink.positions().len() == scene.particle_count());
        let links = scene.links();
        let reach = self.reach();
        let q_count = self.offsets.len();
        {
            let (x, v) = (sink.positions(), sink.velocities());
            for (block, halo) in self.blocks.iter().zip(&mut self.halos) {
                let end = block.particles.end;
                let start = end - reach;
                let mut s = links.partition_point(|l| l.a() < start);
                for a in start..end {
                    for (q, &o) in self.offsets.iter().enumerate() {
                        if self.masks[a] & (1 << q) != 0 {
                            let b = a + o;
                            halo[(a - start) * q_count + q] = if b >= end {
                                spring_force(&links[s], &x[a], &x[b], &v[a], &v[b])
                            } else {
                                None
                            };
                            s += 1;
                        }
                    }
                }
            }
        }
        let plan = Plan {
            links,
            masses: scene.masses(),
            gravity: scene.gravity(),
            drag: scene.drag(),
            offsets: &self.offsets,
            masks: &self.masks,
            full: self.full,
            shape: self.shape,
            reach,
            avx2: self.avx2,
        };
        plan.blocks(&self.blocks, &mut self.rings, &self.halos, None, sink)
    }
}

/// Whether this processor runs AVX2.
fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// What every block of one stencil sweep reads.
struct Plan<'a> {
    links: &'a [Link],
    masses: &'a [Real],
    gravity: Vec3,
    drag: Real,
    offsets: &'a [usize],
    masks: &'a [u8],
    full: u8,
    shape: RingShape,
    reach: usize,
    avx2: bool,
}

impl Plan<'_> {
    /// Sweeps `blocks` (consecutive) into `sink`, which covers their particles: halves in
    /// parallel. `halos` holds the halos of these blocks, and `before` the one of the block
    /// before them.
    fn blocks<S: Sink>(
        &self,
        blocks: &[Block],
        rings: &mut [Vec<Real>],
        halos: &[Vec<Option<Vec3>>],
        before: Option<&[Option<Vec3>]>,
        sink: S,
    ) -> Written {
        if let [block] = blocks {
            return self.block(block, &mut rings[0], halos.first(), before, sink);
        }
        let mid = blocks.len() / 2;
        let split = blocks[mid].particles.start - blocks[0].particles.start;
        let (low, high) = sink.split_at(split);
        let (low_rings, high_rings) = rings.split_at_mut(mid);
        let (a, b) = rayon::join(
            || self.blocks(&blocks[..mid], low_rings, &halos[..mid], before, low),
            || {
                let halos_high = halos.get(mid..).unwrap_or(&[]);
                self.blocks(
                    &blocks[mid..],
                    high_rings,
                    halos_high,
                    Some(&halos[mid - 1][..]),
                    high,
                )
            },
        );
        a.and(b)
    }

    /// Sweeps one block into `sink` (its particles, from index 0), with its own halo `halo`
    /// (none for the last block) and the halo `before` of the block before it.
    fn block<S: Sink>(
        &self,
        block: &Block,
        ring: &mut [Real],
        halo: Option<&Vec<Option<Vec3>>>,
        before: Option<&[Option<Vec3>]>,
        mut sink: S,
    ) -> Written {
        ring.fill(0.0);
        let p0 = block.particles.start;
        if let Some(before) = before {
            let start = p0 - self.reach;
            for (a, forces) in (start..p0).zip(before.chunks_exact(self.offsets.len())) {
                for (q, f) in forces.iter().enumerate() {
                    self.put(ring, q, a, &f.unwrap_or_else(Vec3::zeros));
                }
            }
        }
        let halo = halo.map_or(&[][..], |h| &h[..]);
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: the processor runs AVX2 (`avx2()`), the only requirement of `lanes_avx2`.
            unsafe { self.lanes_avx2(block, ring, halo, &mut sink) };
            return Written::of(&sink);
        }
        self.tail(block, p0, block.first_spring, ring, halo, &mut sink);
        Written::of(&sink)
    }

    /// Sweeps a block in groups of four particles while their springs stay inside it (in
    /// AVX2), then one by one ([`Plan::tail`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn lanes_avx2<S: Sink>(
        &self,
        block: &Block,
        ring: &mut [Real],
        halo: &[Option<Vec3>],
        sink: &mut S,
    ) {
        let Range { start: p0, end: p1 } = block.particles;
        let groups = (p1 - p0).saturating_sub(self.reach) / LANES;
        let mut s = block.first_spring;
        let mut p = p0;
        for _ in 0..groups {
            s = self.group4(p, p0, s, ring, sink);
            p += LANES;
        }
        self.tail(block, p, s, ring, halo, sink);
    }

    /// Sweeps a block's particles from `p` (whose first spring is `s`) one by one, the springs
    /// that leave the block taken from its `halo`.
    fn tail<S: Sink>(
        &self,
        block: &Block,
        mut p: usize,
        mut s: usize,
        ring: &mut [Real],
        halo: &[Option<Vec3>],
        sink: &mut S,
    ) {
        let Range { start: p0, end: p1 } = block.particles;
        while p < p1 {
            s = self.particle(p, p0, p1, s, ring, halo, sink);
            p += 1;
        }
    }

    /// The particle `p` (block `p0..p1`) whose first spring is `s`: its springs evaluated
    /// into the rings (those leaving the block taken from its `halo`), then its force summed
    /// and handed to `sink`; the first spring of the next particle.
    #[allow(clippy::too_many_arguments)]
    fn particle<S: Sink>(
        &self,
        p: usize,
        p0: usize,
        p1: usize,
        s: usize,
        ring: &mut [Real],
        halo: &[Option<Vec3>],
        sink: &mut S,
    ) -> usize {
        let k = p - p0;
        let mut own = [None; MAX_OFFSETS];
        let mut next = s;
        for (q, &o) in self.offsets.iter().enumerate() {
            if self.masks[p] & (1 << q) != 0 {
                // (A spring of the last block never leaves it: no halo is read there.)
                own[q] = if p + o >= p1 {
                    halo[(p + self.reach - p1) * self.offsets.len() + q]
                } else {
                    let (x, v) = (sink.positions(), sink.velocities());
                    spring_force(&self.links[next], &x[k], &x[k + o], &v[k], &v[k + o])
                };
                next += 1;
            }
            self.put(ring, q, p, &own[q].unwrap_or_else(Vec3::zeros));
        }
        // The external force, the springs from below by decreasing offset (through the
        // rings), then the particle's own by increasing offset.
        let mut total = external(
            &self.gravity,
            self.drag,
            self.masses[p],
            &sink.velocities()[k],
        );
        let shape = &self.shape;
        for (q, &o) in self.offsets.iter().enumerate().rev() {
            let slot = p.wrapping_sub(o) & shape.mask[q];
            for c in 0..3 {
                total[c] -= ring[shape.base(q, c) + slot];
            }
        }
        for f in own.iter().flatten() {
            total += f;
        }
        sink.take(k, total);
        next
    }

    /// Sets the slot of particle `a` in the rings of offset `q` to `f`, and its repeat.
    fn put(&self, ring: &mut [Real], q: usize, a: usize, f: &Vec3) {
        let shape = &self.shape;
        let slot = a & shape.mask[q];
        for c in 0..3 {
            let ring = &mut ring[shape.base(q, c)..][..shape.ring(q)];
            ring[slot] = f[c];
            if slot < LANES {
                ring[shape.mask[q] + 1 + slot] = f[c];
            }
        }
    }
}

/// The four-lane group in AVX2.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;
    use std::mem::MaybeUninit;

    use super::{LANES, MAX_OFFSETS, Plan, Sink};
    use crate::forces::spring::Link;
    use crate::math::{Real, Vec3};

    /// How far ahead, in springs, the group's springs are prefetched.
    const PREFETCH_SPRINGS: usize = 256;

    /// How far past a group's farthest partner, in particles, their positions and velocities
    /// are prefetched: cloth-1000 on one thread ran at 59 ns per particle-step without, 53 at
    /// 128 particles and 46 at 256, and on two threads at 41, 28 and 24 (best of 4 runs,
    /// 2026-12-21).
    const PREFETCH_PARTICLES: usize = 256;

    // `load3` reads four vectors as twelve consecutive `f64`.
    const _: () = assert!(std::mem::size_of::<Vec3>() == 3 * std::mem::size_of::<Real>());

    /// The four vectors from `u`, by component.
    ///
    /// # Safety
    /// `u` points to four vectors (twelve `f64`) of one slice.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn load3(u: *const Vec3) -> [__m256d; 3] {
        let p = u.cast::<Real>();
        // SAFETY: the caller's promise; nalgebra's storage is a `repr(C)` array of three
        // `f64` (the size is asserted above).
        let (m0, m1, m2) = unsafe {
            (
                _mm256_loadu_pd(p),
                _mm256_loadu_pd(p.add(4)),
                _mm256_loadu_pd(p.add(8)),
            )
        };
        // m0 = [x0 y0 | z0 x1], m1 = [y1 z1 | x2 y2], m2 = [z2 x3 | y3 z3].
        let b = _mm256_permute2f128_pd::<0x21>(m1, m2); // [x2 y2 | z2 x3]
        let lo = _mm256_permute2f128_pd::<0x20>(m0, b); // [x0 y0 | x2 y2]
        let hi = _mm256_permute2f128_pd::<0x31>(m0, b); // [z0 x1 | z2 x3]
        let mid = _mm256_permute2f128_pd::<0x30>(m1, m2); // [y1 z1 | y3 z3]
        [
            _mm256_shuffle_pd::<0b1010>(lo, hi),
            _mm256_shuffle_pd::<0b0101>(lo, mid),
            _mm256_shuffle_pd::<0b1010>(hi, mid),
        ]
    }

    /// Four values from a slice.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn load(values: &[Real]) -> __m256d {
        let values = &values[..4];
        // SAFETY: four `f64` from the slice's start.
        unsafe { _mm256_loadu_pd(values.as_ptr()) }
    }

    /// A spring's row: its endpoints' bits, `k/l`, `l`, `c`.
    ///
    /// # Safety
    /// `link` points to a spring.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn load_link(link: *const Link) -> __m256d {
        const _: () = assert!(std::mem::size_of::<Link>() == 4 * std::mem::size_of::<Real>());
        // SAFETY: `Link` is `repr(C)`: two `u32` then three `f64`, 32 bytes.
        unsafe { _mm256_loadu_pd(link.cast::<Real>()) }
    }

    /// Stores four values at a slice's start.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn store(to: &mut [Real], values: __m256d) {
        let to = &mut to[..4];
        // SAFETY: four `f64` from the slice's start.
        unsafe { _mm256_storeu_pd(to.as_mut_ptr(), values) }
    }

    impl Plan<'_> {
        /// [`Plan::particle`] for the four particles from `p` (block from `p0`, first spring
        /// `s`), all of whose springs stay in the block: each lane does the scalar's
        /// operations in its order, so it gives the same bits.
        #[target_feature(enable = "avx2")]
        #[inline]
        pub(super) fn group4<S: Sink>(
            &self,
            p: usize,
            p0: usize,
            s: usize,
            ring: &mut [Real],
            sink: &mut S,
        ) -> usize {
            let k = p - p0;
            let q_count = self.offsets.len();
            let shape = &self.shape;
            // Every index below stays inside these bounds: the group's partners are in the
            // block (the caller stops a reach before its end), its springs are stored from
            // `s`, and a ring read or written at a slot `<= mask[q]` reads four slots.
            let (x, v) = (sink.positions(), sink.velocities());
            assert!(k + self.reach + LANES <= x.len() && x.len() == v.len());
            assert!(p + LANES <= self.masks.len() && p + LANES <= self.masses.len());
            assert!(ring.len() >= shape.len);
            let masks: [u8; LANES] = std::array::from_fn(|t| self.masks[p + t]);
            // Four particles with every spring of the stencil: theirs are a stencil apart.
            let regular = masks.iter().all(|&m| m == self.full);
            let mut first = [0usize; LANES];
            let next = if regular {
                s + LANES * q_count
            } else {
                let mut next = s;
                for t in 0..LANES {
                    first[t] = next;
                    next += masks[t].count_ones() as usize;
                }
                next
            };
            assert!(next <= self.links.len());
            // The springs of a group some way ahead, from memory into the cache: the hardware's
            // prefetcher alone leaves this stream stalling.
            let ahead = s + PREFETCH_SPRINGS;
            if ahead + 2 * LANES * MAX_OFFSETS <= self.links.len() {
                let row = std::ptr::from_ref(&self.links[ahead]).cast::<i8>();
                for line in 0..(q_count * LANES).div_ceil(2) {
                    // SAFETY: a prefetch reads nothing; the address is inside `links` (checked).
                    unsafe { _mm_prefetch::<_MM_HINT_T0>(row.add(64 * line)) };
                }
            }
            // The positions and velocities some way past the group's farthest partner (the
            // stream's leading edge), likewise: two cache lines each, as a group moves 96
            // bytes of each.
            for u in [x, v] {
                let row = u
                    .as_ptr()
                    .wrapping_add(k + self.reach + PREFETCH_PARTICLES)
                    .cast::<i8>();
                // (A prefetch reads nothing, so the address may lie past the slice.)
                _mm_prefetch::<_MM_HINT_T0>(row);
                _mm_prefetch::<_MM_HINT_T0>(row.wrapping_add(64));
            }
            // SAFETY (for every `add` below): within the bounds asserted above.
            let (xp, vp) = unsafe { (x.as_ptr().add(k), v.as_ptr().add(k)) };
            let links = self.links.as_ptr();
            let rp = ring.as_mut_ptr();
            // SAFETY: particles `k..k + 4` (asserted).
            let (xa, va) = unsafe { (load3(xp), load3(vp)) };
            let all = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
            let zero = _mm256_setzero_pd();
            let sign = _mm256_set1_pd(-0.0);
            // The forces of the group's own springs, and the lanes that have one, for the
            // offsets `..q_count` (left unset beyond: a zeroed array cost a call to `memset`
            // per group).
            let mut own = [[MaybeUninit::<__m256d>::uninit(); 3]; MAX_OFFSETS];
            let mut has = [MaybeUninit::<__m256d>::uninit(); MAX_OFFSETS];
            for (q, &o) in self.offsets.iter().enumerate() {
                let slot = p & shape.mask[q];
                // The group's slots are a multiple of four: only the first repeats.
                let repeat = slot == 0;
                let (hooke, l, damping, present) = if regular {
                    // Four rows [endpoints, k/l, l, c] a stencil apart, transposed.
                    // SAFETY: springs `s..next` (asserted), `next = s + 4 q_count` here.
                    let r: [__m256d; LANES] = std::array::from_fn(|t| unsafe {
                        load_link(links.add(s + t * q_count + q))
                    });
                    let (t0, t1) = (
                        _mm256_unpacklo_pd(r[0], r[1]),
                        _mm256_unpackhi_pd(r[0], r[1]),
                    );
                    let (t2, t3) = (
                        _mm256_unpacklo_pd(r[2], r[3]),
                        _mm256_unpackhi_pd(r[2], r[3]),
                    );
                    (
                        _mm256_permute2f128_pd::<0x20>(t1, t3),
                        _mm256_permute2f128_pd::<0x31>(t0, t2),
                        _mm256_permute2f128_pd::<0x31>(t1, t3),
                        all,
                    )
                } else {
                    let bit = 1u8 << q;
                    let mut hooke = [0.0; LANES];
                    let mut l = [0.0; LANES];
                    let mut damping = [0.0; LANES];
                    let mut present = [0.0; LANES];
                    for t in 0..LANES {
                        if masks[t] & bit != 0 {
                            let rank = (masks[t] & (bit - 1)).count_ones() as usize;
                            let link = &self.links[first[t] + rank];
                            (hooke[t], l[t], damping[t]) = (link.hooke, link.l, link.c);
                            present[t] = Real::from_bits(u64::MAX);
                        }
                    }
                    (load(&hooke), load(&l), load(&damping), load(&present))
                };
                // SAFETY: `k + o + 4 <= k + reach + 4` particles (asserted).
                let (xb, vb) = unsafe { (load3(xp.add(o)), load3(vp.add(o))) };
                let d = [
                    _mm256_sub_pd(xa[0], xb[0]),
                    _mm256_sub_pd(xa[1], xb[1]),
                    _mm256_sub_pd(xa[2], xb[2]),
                ];
                let length = _mm256_sqrt_pd(_mm256_add_pd(
                    _mm256_add_pd(_mm256_mul_pd(d[0], d[0]), _mm256_mul_pd(d[1], d[1])),
                    _mm256_mul_pd(d[2], d[2]),
                ));
                let inverse = _mm256_div_pd(_mm256_set1_pd(1.0), length);
                let u = [
                    _mm256_mul_pd(d[0], inverse),
                    _mm256_mul_pd(d[1], inverse),
                    _mm256_mul_pd(d[2], inverse),
                ];
                let tension = _mm256_mul_pd(_mm256_xor_pd(hooke, sign), _mm256_sub_pd(length, l));
                let relative = [
                    _mm256_sub_pd(va[0], vb[0]),
                    _mm256_sub_pd(va[1], vb[1]),
                    _mm256_sub_pd(va[2], vb[2]),
                ];
                let dot = _mm256_add_pd(
                    _mm256_add_pd(
                        _mm256_mul_pd(relative[0], u[0]),
                        _mm256_mul_pd(relative[1], u[1]),
                    ),
                    _mm256_mul_pd(relative[2], u[2]),
                );
                let along = _mm256_mul_pd(_mm256_xor_pd(damping, sign), dot);
                let damped = _mm256_cmp_pd::<_CMP_GT_OQ>(damping, zero);
                let valid = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(length, zero), present);
                for c in 0..3 {
                    let elastic = _mm256_mul_pd(u[c], tension);
                    let f = _mm256_blendv_pd(
                        elastic,
                        _mm256_add_pd(elastic, _mm256_mul_pd(u[c], along)),
                        damped,
                    );
                    own[q][c] = MaybeUninit::new(f);
                    let stored = _mm256_and_pd(f, valid);
                    let base = shape.base(q, c);
                    // SAFETY: the buffer holds every ring (asserted), and
                    // `slot + 4 <= mask + 1 + 4`, the ring's length.
                    unsafe {
                        _mm256_storeu_pd(rp.add(base + slot), stored);
                        if repeat {
                            _mm256_storeu_pd(rp.add(base + shape.mask[q] + 1), stored);
                        }
                    }
                }
                has[q] = MaybeUninit::new(valid);
            }
            // The sums, as in `Plan::particle`.
            let m = load(&self.masses[p..]);
            let g = self.gravity;
            let mut total: [__m256d; 3] =
                std::array::from_fn(|c| _mm256_mul_pd(_mm256_set1_pd(g[c]), m));
            if self.drag > 0.0 {
                let drag = _mm256_set1_pd(self.drag);
                for c in 0..3 {
                    total[c] = _mm256_sub_pd(total[c], _mm256_mul_pd(va[c], drag));
                }
            }
            for (q, &o) in self.offsets.iter().enumerate().rev() {
                let from = p.wrapping_sub(o) & shape.mask[q];
                for c in 0..3 {
                    // SAFETY: as for the stores, `from <= mask[q]`.
                    let incoming = unsafe { _mm256_loadu_pd(rp.add(shape.base(q, c) + from)) };
                    total[c] = _mm256_sub_pd(total[c], incoming);
                }
            }
            for q in 0..q_count {
                // SAFETY: set for every offset `q < q_count` above.
                let (own, has) = unsafe { (own[q].map(|f| f.assume_init()), has[q].assume_init()) };
                for c in 0..3 {
                    total[c] = _mm256_blendv_pd(total[c], _mm256_add_pd(total[c], own[c]), has);
                }
            }
            let mut out = [[0.0; LANES]; 3];
            for c in 0..3 {
                store(&mut out[c], total[c]);
            }
            sink.take4(k, &out);
            next
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Particle, Spring};

    /// A sink that records each particle's force.
    struct Record<'a> {
        x: &'a [Vec3],
        v: &'a [Vec3],
        f: &'a mut [Vec3],
    }

    impl Sink for Record<'_> {
        fn positions(&self) -> &[Vec3] {
            self.x
        }
        fn velocities(&self) -> &[Vec3] {
            self.v
        }
        fn take(&mut self, k: usize, f: Vec3) {
            self.f[k] = f;
        }
        fn split_at(self, k: usize) -> (Self, Self) {
            let (x, xx) = self.x.split_at(k);
            let (v, vv) = self.v.split_at(k);
            let (f, ff) = self.f.split_at_mut(k);
            (
                Record { x, v, f },
                Record {
                    x: xx,
                    v: vv,
                    f: ff,
                },
            )
        }
        fn finite(&self) -> bool {
            true
        }
    }

    /// cloth-40 with its particles moved and set moving (a fixed pseudo-random sequence),
    /// every 11th spring left out, every 7th undamped, air drag, and the endpoints of one
    /// spring made to coincide (no force): every case a lane can meet.
    fn scene() -> (Scene, Vec<Vec3>, Vec<Vec3>) {
        let cloth = crate::problems::cloth(40, 1e3).unwrap();
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut noise = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as Real / (1u64 << 53) as Real - 0.5
        };
        let state = cloth.initial_state();
        let mut x: Vec<Vec3> = state
            .positions()
            .iter()
            .map(|p| p + Vec3::new(noise(), noise(), noise()) * 1e-3)
            .collect();
        let v: Vec<Vec3> = x
            .iter()
            .map(|_| Vec3::new(noise(), noise(), noise()))
            .collect();
        let mut scene = Scene::new();
        scene.set_gravity(cloth.gravity()).unwrap();
        scene.set_drag(0.3).unwrap();
        scene
            .add_particles(x.iter().map(|&p| Particle::new(p).with_mass(1e-3)))
            .unwrap();
        let springs: Vec<Spring> = cloth
            .springs()
            .enumerate()
            .filter(|(i, _)| i % 11 != 5)
            .map(|(i, s)| {
                if i % 7 == 3 {
                    Spring { damping: 0.0, ..s }
                } else {
                    s
                }
            })
            .collect();
        let (a, b) = (springs[100].a, springs[100].b);
        scene.add_springs(springs).unwrap();
        scene.order_springs();
        x[b] = x[a];
        (scene, x, v)
    }

    #[test]
    fn every_lane_width_and_block_count_gives_the_forces_of_the_plain_loops() {
        let (scene, x, v) = scene();
        let mut plain = vec![Vec3::zeros(); x.len()];
        super::super::forces::total(&scene, 0.0, &x, &v, &mut plain).unwrap();
        let bits = |f: &[Vec3]| -> Vec<u64> {
            f.iter()
                .flat_map(|p| p.iter().map(|c| c.to_bits()))
                .collect()
        };
        for threads in [1, 2, 3] {
            for vector in [false, avx2()] {
                let mut stencil = Stencil::plan(&scene, threads).expect("a stencil");
                assert_eq!(stencil.blocks.len(), threads);
                stencil.avx2 = vector;
                let mut f = vec![Vec3::zeros(); x.len()];
                stencil.run(
                    &scene,
                    Record {
                        x: &x,
                        v: &v,
                        f: &mut f,
                    },
                );
                assert!(
                    bits(&f) == bits(&plain),
                    "{threads} blocks, AVX2 {vector}: not the plain loops' bits"
                );
            }
        }
    }
}
