//! The collision pass run after every step of a scene with colliders (see the module docs of
//! [`crate::collision`]): the colliders sorted for candidate search, built once when an
//! integrator is prepared for a scene, and the time-of-impact response.

use std::time::Instant;

use rayon::prelude::*;

use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::math::{Pose, Vector};
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy};
use parry3d_f64::query::{self, Ray, ShapeCastOptions};
use parry3d_f64::shape::Ball;

use crate::collision::shape::{Interior, below_height_field, glam, nalgebra};
use crate::collision::{Collider, MAX_HITS, Response, SKIN};
use crate::math::{Real, Vec3};
use crate::scene::Scene;
use crate::state::State;
use crate::stats::StepStats;

/// Static bounded colliders beyond which candidates come from a bounding-volume hierarchy.
const BVH_THRESHOLD: usize = 8;

/// A scene's colliders, sorted for candidate search: kinematic and unbounded ones (every
/// particle tests them), and static bounded ones (by box: a list or a hierarchy).
#[derive(Debug, Clone, Default)]
pub(crate) struct CollisionPass {
    colliders: Vec<Collider>,
    /// Per collider: its pose if it is static (`None` for a kinematic one).
    fixed: Vec<Option<Pose>>,
    /// Per collider: for a static half-space, its world outward normal and offset
    /// (`n . x <= offset` inside), cast analytically.
    planes: Vec<Option<(Vec3, Real)>>,
    /// Every plane of `planes` when all colliders are static half-spaces, else none.
    plane_list: Vec<(Vec3, Real)>,
    /// Kinematic or unbounded (half-space, …) colliders.
    always: Vec<usize>,
    /// Static bounded colliders and their world boxes.
    bounded: Vec<usize>,
    boxes: Vec<Aabb>,
    bvh: Option<Bvh>,
    /// Every collider is a static half-space: a particle on the outer side of each at both
    /// ends of its step is skipped with one test per plane.
    planes_only: bool,
}

/// The earliest hit along a particle's motion.
#[derive(Debug, Clone, Copy)]
struct Hit {
    collider: usize,
    /// Fraction of the cast segment at the hit.
    s: Real,
    /// Outward normal (world).
    normal: Vec3,
    /// The particle's position at the hit (world), on the surface.
    point: Vec3,
    /// The particle started the segment inside (or overlapping) the collider.
    inside: bool,
}

impl CollisionPass {
    pub fn is_empty(&self) -> bool {
        self.colliders.is_empty()
    }

    /// The pass over `colliders` (already validated): their static poses, half-space planes,
    /// boxes and, past [`BVH_THRESHOLD`] bounded ones, the hierarchy over the boxes.
    pub fn new(colliders: &[Collider]) -> Self {
        let mut pass = CollisionPass {
            colliders: colliders.to_vec(),
            ..Default::default()
        };
        pass.index();
        pass
    }

    /// Builds the candidate index of the colliders.
    fn index(&mut self) {
        self.fixed = self
            .colliders
            .iter()
            .map(|c| (!c.is_kinematic()).then(|| c.pose_at(0.0)))
            .collect();
        self.planes = self
            .colliders
            .iter()
            .map(|c| {
                let n = c.shape.plane?;
                if c.is_kinematic() {
                    return None;
                }
                // parry's half-space passes through its pose's origin.
                let pose = c.pose_at(0.0);
                let normal = nalgebra(pose.rotation * glam(&n));
                Some((normal, normal.dot(&nalgebra(pose.translation))))
            })
            .collect();
        self.always.clear();
        self.bounded.clear();
        self.boxes.clear();
        for (i, c) in self.colliders.iter().enumerate() {
            let aabb = c.shape.shape.compute_aabb(&c.pose_at(0.0));
            let finite = aabb.mins.is_finite() && aabb.maxs.is_finite();
            if c.is_kinematic() || !finite {
                self.always.push(i);
            } else {
                self.bounded.push(i);
                self.boxes.push(aabb);
            }
        }
        self.bvh = (self.bounded.len() > BVH_THRESHOLD)
            .then(|| Bvh::from_leaves(BvhBuildStrategy::Binned, &self.boxes));
        self.planes_only = self.planes.iter().all(Option::is_some);
        self.plane_list = match self.planes_only {
            true => self.planes.iter().flatten().copied().collect(),
            false => Vec::new(),
        };
    }

    /// The static half-spaces `(outward normal, offset)` when every collider is one: a
    /// sweep can test its particles against them as it writes them ([`clear_of`]).
    pub fn static_planes(&self) -> Option<&[(Vec3, Real)]> {
        (!self.plane_list.is_empty()).then_some(&self.plane_list[..])
    }

    /// Whether a particle of radius `r` moving from `x0` to `x1` stays on the outer side of
    /// every static half-space: then [`CollisionPass::cast`] finds no hit in any.
    #[inline(always)]
    fn clear_of_planes(&self, x0: &Vec3, x1: &Vec3, r: Real) -> bool {
        clear_of(&self.plane_list, x0, x1, r)
    }

    /// Calls `f` with every collider whose box meets `aabb`, and every kinematic or unbounded one.
    #[inline]
    fn candidates(&self, aabb: &Aabb, mut f: impl FnMut(usize)) {
        self.always.iter().for_each(|&c| f(c));
        match &self.bvh {
            Some(bvh) => bvh
                .intersect_aabb(aabb)
                .for_each(|leaf| f(self.bounded[leaf as usize])),
            None => {
                for (k, b) in self.boxes.iter().enumerate() {
                    if b.intersects(aabb) {
                        f(self.bounded[k]);
                    }
                }
            }
        }
    }

    /// Casts particle motion `x0 -> x1` (times `ta -> tb`, radius `r`) against collider `c`.
    fn cast(&self, c: usize, x0: &Vec3, x1: &Vec3, ta: Real, tb: Real, r: Real) -> Option<Hit> {
        if let Some((n, offset)) = self.planes[c] {
            // A static half-space: the signed distances of the ends fix the hit.
            let d0 = n.dot(x0) - offset - r;
            if d0 < 0.0 {
                return Some(Hit {
                    collider: c,
                    s: 0.0,
                    normal: n,
                    point: *x0,
                    inside: true,
                });
            }
            let d1 = n.dot(x1) - offset - r;
            if d1 >= 0.0 {
                return None;
            }
            let s = d0 / (d0 - d1);
            let point = x0 + (x1 - x0) * s;
            // On the surface, to rounding.
            return Some(Hit {
                collider: c,
                s,
                normal: n,
                point: point - n * (n.dot(&point) - offset - r),
                inside: false,
            });
        }
        let collider = &self.colliders[c];
        let shape = &*collider.shape.shape;
        let interior = collider.shape.interior;
        let fixed = self.fixed[c];
        let pa = fixed.unwrap_or_else(|| collider.pose_at(ta));
        let pb = fixed.unwrap_or_else(|| collider.pose_at(tb));
        let p0 = pa.inverse_transform_point(glam(x0));
        let d = pb.inverse_transform_point(glam(x1)) - p0;
        if interior == Interior::BelowHeightField && below_height_field(shape, p0) {
            return Some(Hit {
                collider: c,
                s: 0.0,
                normal: Vec3::zeros(),
                point: *x0,
                inside: true,
            });
        }
        if d == Vector::ZERO {
            // No relative motion: only a particle inside (or overlapping) can need anything.
            return self.push_out(c, x0, ta, r).map(|(point, normal)| Hit {
                collider: c,
                s: 0.0,
                normal,
                point,
                inside: true,
            });
        }
        let found = if r == 0.0 {
            let solid = interior == Interior::Solid;
            shape
                .cast_local_ray_and_get_normal(&Ray::new(p0, d), 1.0, solid)
                .map(|hit| {
                    let inside = solid && hit.time_of_impact == 0.0;
                    (hit.time_of_impact, hit.normal, inside)
                })
        } else {
            let options = ShapeCastOptions {
                max_time_of_impact: 1.0,
                target_distance: 0.0,
                stop_at_penetration: true,
                compute_impact_geometry_on_penetration: true,
            };
            let ball = Ball::new(r);
            query::cast_shapes(
                &Pose::IDENTITY,
                Vector::ZERO,
                shape,
                &Pose::from_translation(p0),
                d,
                &ball,
                options,
            )
            .ok()
            .flatten()
            .map(|hit| (hit.time_of_impact, hit.normal1, hit.time_of_impact == 0.0))
        };
        let (s, local_normal, inside) = match found {
            Some(hit) => hit,
            None => {
                // parry's casts converge to a tolerance (about 1e-8 of the motion for a ball
                // against a box) and miss a motion that ends that close to the surface or
                // that little inside: it touches at the end.
                let end = p0 + d;
                let (distance, normal) = collider.shape.local_signed_distance_and_normal(end);
                if distance >= r {
                    return None;
                }
                (1.0, normal.unwrap_or(-d / d.length()), false)
            }
        };
        let t = ta + s * (tb - ta);
        let pose = fixed.unwrap_or_else(|| collider.pose_at(t));
        let mut local_normal = local_normal;
        // An open surface or a height field seen from either side: the normal faces the particle.
        if interior != Interior::Solid && local_normal.dot(d) > 0.0 {
            local_normal = -local_normal;
        }
        let mut local = p0 + d * s;
        if !inside {
            // parry's casts converge to a tolerance (a ball against a box stops up to ~1e-8
            // of the motion inside): move the contact out along the normal to where the
            // particle just touches.
            let gap = collider.shape.local_signed_distance(local) - r;
            if gap < 0.0 {
                local -= local_normal * gap;
            }
        }
        let normal = nalgebra(pose.rotation * local_normal);
        let point = nalgebra(pose.transform_point(local));
        Some(Hit {
            collider: c,
            s,
            normal,
            point,
            inside,
        })
    }

    /// Where a particle at `x` (radius `r`, time `t`) inside or overlapping collider `c` must
    /// go, and the outward normal there; `None` if it is outside.
    fn push_out(&self, c: usize, x: &Vec3, t: Real, r: Real) -> Option<(Vec3, Vec3)> {
        let collider = &self.colliders[c];
        let shape = &*collider.shape.shape;
        let pose = self.fixed[c].unwrap_or_else(|| collider.pose_at(t));
        let p = pose.inverse_transform_point(glam(x));
        let proj = shape.project_local_point(p, false);
        let inside = match collider.shape.interior {
            Interior::Solid => shape.project_local_point(p, true).is_inside,
            Interior::TwoSided => false,
            Interior::BelowHeightField => below_height_field(shape, p),
        };
        let offset = proj.point - p;
        let distance = offset.length();
        let (point, normal) = if inside {
            if distance > 0.0 && distance.is_finite() {
                (proj.point, offset / distance)
            } else {
                // A point with no nearest direction (the centre of a ball): leave along a
                // fixed axis, to where a ray from inside first crosses the boundary.
                match feature_normal(shape, p).filter(|n| n.is_finite() && *n != Vector::ZERO) {
                    Some(n) if proj.point.is_finite() => (proj.point, n),
                    _ => {
                        let up = Vector::Y;
                        let exit = shape.cast_local_ray(&Ray::new(p, up), Real::MAX, false)?;
                        (p + up * exit, up)
                    }
                }
            }
        } else if distance < r && distance > 0.0 {
            (proj.point, -offset / distance)
        } else {
            return None;
        };
        let target = point + normal * (r + SKIN);
        Some((
            nalgebra(pose.transform_point(target)),
            nalgebra(pose.rotation * normal),
        ))
    }
}

/// The outward normal of a shape at a point on its boundary.
fn feature_normal(shape: &dyn parry3d_f64::shape::Shape, p: Vector) -> Option<Vector> {
    let (proj, feature) = shape.project_local_point_and_get_feature(p);
    shape.feature_normal_at_point(0, feature, proj.point)
}

/// The material's response to the relative velocity `v` at a surface with outward normal `n`,
/// `v . n < 0`.
#[inline]
fn respond(response: Response, friction: Real, v: &Vec3, n: &Vec3) -> Vec3 {
    let e = match response {
        Response::Sticky => return Vec3::zeros(),
        Response::Restitution(e) => e,
    };
    let vn = v.dot(n);
    let vt = v - n * vn;
    apply_friction(&vt, friction, (1.0 + e) * vn.abs()) - n * (e * vn)
}

/// Coulomb friction on tangential velocity `vt` for a normal velocity change `dvn` >= 0
/// (Bridson, Fedkiw and Anderson 2002): `max(0, 1 - mu dvn / |vt|) vt`.
#[inline]
fn apply_friction(vt: &Vec3, mu: Real, dvn: Real) -> Vec3 {
    if mu == 0.0 {
        return *vt;
    }
    let speed = vt.norm();
    if speed == 0.0 {
        return *vt;
    }
    vt * (1.0 - mu * dvn / speed).max(0.0)
}

/// Whether a particle of radius `r` moving from `x0` to `x1` stays on the outer side of
/// every half-space of `planes` (`(outward normal, offset)`) at both ends: then a cast
/// against any of them finds no hit.
#[inline(always)]
pub(crate) fn clear_of(planes: &[(Vec3, Real)], x0: &Vec3, x1: &Vec3, r: Real) -> bool {
    // Without early exits: one plane is the common case, and the sweep calls this for every
    // particle it moves.
    let mut clear = true;
    for (n, offset) in planes {
        clear &= (n.dot(x0) - offset - r >= 0.0) & (n.dot(x1) - offset - r >= 0.0);
    }
    clear
}

/// Particles from which the collision pass runs on the rayon threads, in chunks of
/// [`CHUNK`] (each particle's response depends on it alone, so the result does not depend on
/// the threads).
pub(crate) const PARALLEL_MIN: usize = 20_000;

/// Particles per parallel chunk of the collision pass.
const CHUNK: usize = 4096;

/// Resolves the collisions of the step `state -> out` of length `dt`; returns whether any
/// particle was changed.
pub(crate) fn resolve(
    pass: &CollisionPass,
    scene: &Scene,
    state: &State,
    out: &mut State,
    dt: Real,
    stats: &mut StepStats,
) -> bool {
    let started = Instant::now();
    let (x, v) = (state.positions(), state.velocities());
    let t0 = state.time();
    let (xo, vo) = out.parts_mut();
    // Particles `offset..` of the chunk `(xo, vo)`: whether any changed, and the counters.
    let chunk = |offset: usize, xo: &mut [Vec3], vo: &mut [Vec3]| {
        let inv = scene.inverse_masses();
        let mut stats = StepStats::default();
        let mut touched = false;
        for (k, (xo, vo)) in xo.iter_mut().zip(vo.iter_mut()).enumerate() {
            let i = offset + k;
            if inv[i] == 0.0 {
                continue;
            }
            let r = scene.radius(i);
            if pass.planes_only && pass.clear_of_planes(&x[i], xo, r) {
                continue;
            }
            let motion = Motion {
                x0: x[i],
                v0: v[i],
                x1: *xo,
                v1: *vo,
            };
            if let Some(m) = pass.resolve_particle(motion, r, t0, dt, &mut stats) {
                *xo = m.x1;
                *vo = m.v1;
                touched = true;
            }
        }
        (touched, stats)
    };
    let (touched, work) = if x.len() >= PARALLEL_MIN && rayon::current_num_threads() > 1 {
        xo.par_chunks_mut(CHUNK)
            .zip(vo.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, (xo, vo))| chunk(c * CHUNK, xo, vo))
            .reduce(
                || (false, StepStats::default()),
                |(a, mut sa), (b, sb)| {
                    sa += sb;
                    (a || b, sa)
                },
            )
    } else {
        chunk(0, xo, vo)
    };
    let time = stats.collision_time;
    *stats += work;
    stats.collision_time = time + started.elapsed();
    touched
}

/// A particle closer than this to a collider at the start of a step, and not moving away
/// from it, is in resting or sliding contact: its collisions are left to [`resolve`] rather
/// than located as events (a few skins: where the response leaves a particle).
pub(crate) const CONTACT_BAND: Real = 4.0 * SKIN;

/// The position tolerance to which an event is located along a particle's path \[m\]: a
/// hundredth of the skin, far below what the response moves it by.
const EVENT_TOLERANCE: Real = 1e-2 * SKIN;

/// Samples of the dense output between the swept segment's hit and the step's end that
/// look for the path's first entry (a path may curve back out of where its chord enters).
const EVENT_SAMPLES: usize = 8;

/// The particles of the step `state -> out` (of length `dt`) whose swept segment hits a
/// collider while they start clear of it and not in contact with it: `(particle, collider,
/// fraction of the segment at the hit)`, into `found` (cleared first).
pub(crate) fn crossings(
    pass: &CollisionPass,
    scene: &Scene,
    state: &State,
    out: &State,
    dt: Real,
    stats: &mut StepStats,
    found: &mut Vec<(usize, usize, Real)>,
) {
    found.clear();
    let (x, v) = (state.positions(), state.velocities());
    let (x1, v1) = (out.positions(), out.velocities());
    let t0 = state.time();
    let inv = scene.inverse_masses();
    for i in 0..x.len() {
        let r = scene.radius(i);
        if inv[i] == 0.0 || (pass.planes_only && pass.clear_of_planes(&x[i], &x1[i], r)) {
            continue;
        }
        let m = Motion {
            x0: x[i],
            v0: v[i],
            x1: x1[i],
            v1: v1[i],
        };
        let Some(hit) = pass.earliest(&m, r, t0, t0 + dt, stats) else {
            continue;
        };
        let collider = &pass.colliders[hit.collider];
        let gap = collider.signed_distance(&x[i], t0) - r;
        let leaving = (v[i] - collider.surface_velocity(&x[i], t0)).dot(&hit.normal) > 0.0;
        if hit.inside || gap <= 0.0 || (gap <= CONTACT_BAND && !leaving) {
            continue;
        }
        found.push((i, hit.collider, hit.s));
    }
}

/// The earliest fraction `s` of the step from `state` (of length `dt`) at which one of the
/// `found` particles, moving along `path(i, s)`, touches its collider: the root of its
/// signed distance along the path (Illinois' regula falsi), bracketed by the swept
/// segment's hit and samples up to the step's end, located to [`EVENT_TOLERANCE`] on the
/// inside. Returns `(s, particle, collider)`, or `None` if no path enters.
pub(crate) fn first_touch(
    pass: &CollisionPass,
    scene: &Scene,
    state: &State,
    dt: Real,
    found: &[(usize, usize, Real)],
    path: &dyn Fn(usize, Real) -> Vec3,
) -> Option<(Real, usize, usize)> {
    let t0 = state.time();
    let mut first: Option<(Real, usize, usize)> = None;
    for &(i, c, s_hit) in found {
        let collider = &pass.colliders[c];
        let r = scene.radius(i);
        let gap = |s: Real| collider.signed_distance(&path(i, s), t0 + s * dt) - r;
        let limit = first.map_or(1.0, |f| f.0);
        // The bracket: the last sample outside before the first inside.
        let (mut lo, mut glo) = (0.0, gap(0.0));
        let mut samples = [limit; EVENT_SAMPLES + 2];
        samples[0] = s_hit;
        for (k, s) in samples[1..=EVENT_SAMPLES].iter_mut().enumerate() {
            *s = (k + 1) as Real / EVENT_SAMPLES as Real;
        }
        samples.sort_by(Real::total_cmp);
        let mut hi = None;
        for s in samples {
            if s <= lo || s > limit {
                continue;
            }
            let g = gap(s);
            if g < 0.0 {
                hi = Some((s, g));
                break;
            }
            (lo, glo) = (s, g);
        }
        let Some((mut hi, mut ghi)) = hi else {
            continue;
        };
        // Illinois: regula falsi halving the weight of an end kept twice.
        let mut side = 0;
        for _ in 0..200 {
            if (path(i, hi) - path(i, lo)).norm() <= EVENT_TOLERANCE || hi - lo <= Real::EPSILON {
                break;
            }
            let mut s = hi - ghi * (hi - lo) / (ghi - glo);
            if !(s > lo && s < hi) {
                s = 0.5 * (lo + hi);
            }
            let g = gap(s);
            if g < 0.0 {
                (hi, ghi) = (s, g);
                if side == -1 {
                    glo *= 0.5;
                }
                side = -1;
            } else {
                (lo, glo) = (s, g);
                if side == 1 {
                    ghi *= 0.5;
                }
                side = 1;
            }
        }
        if first.is_none_or(|f| hi < f.0) {
            first = Some((hi, i, c));
        }
    }
    first
}

/// The response of particle `i` at `(x, v)`, touching collider `c` at time `t` (a located
/// event): moved out to the skin along the surface normal, and its velocity relative to the
/// surface answered by the material if it approaches.
pub(crate) fn respond_at(
    pass: &CollisionPass,
    scene: &Scene,
    (i, c): (usize, usize),
    (x, v): (&mut Vec3, &mut Vec3),
    t: Real,
    stats: &mut StepStats,
) {
    let Some((target, n)) = pass.push_out(c, x, t, scene.radius(i)) else {
        return;
    };
    *x = target;
    let collider = &pass.colliders[c];
    let u = collider.surface_velocity(x, t);
    let rel = *v - u;
    if rel.dot(&n) < 0.0 {
        stats.contacts += 1;
        let material = collider.material;
        *v = u + respond(material.response, material.friction, &rel, &n);
    }
}

/// A particle's motion over what remains of a step: from `(x0, v0)` to `(x1, v1)`.
#[derive(Debug, Clone, Copy)]
struct Motion {
    x0: Vec3,
    v0: Vec3,
    x1: Vec3,
    v1: Vec3,
}

impl CollisionPass {
    /// The earliest hit of motion `x0 -> x1` between times `ta` and `tb`.
    fn earliest(
        &self,
        m: &Motion,
        r: Real,
        ta: Real,
        tb: Real,
        stats: &mut StepStats,
    ) -> Option<Hit> {
        let mut aabb = Aabb::from_points([glam(&m.x0), glam(&m.x1)]);
        aabb.loosen(r + 2.0 * SKIN);
        let mut best: Option<Hit> = None;
        self.candidates(&aabb, |c| {
            stats.time_of_impact_queries += 1;
            if let Some(hit) = self.cast(c, &m.x0, &m.x1, ta, tb, r) {
                if best.is_none_or(|b| hit.s < b.s) {
                    best = Some(hit);
                }
            }
        });
        best
    }

    /// Resolves one particle's collisions; `Some` with its end of step if anything changed.
    fn resolve_particle(
        &self,
        mut m: Motion,
        r: Real,
        t0: Real,
        dt: Real,
        stats: &mut StepStats,
    ) -> Option<Motion> {
        let mut changed = false;
        // Fraction of the step already done.
        let mut f0 = 0.0;
        for _ in 0..MAX_HITS {
            let ta = t0 + f0 * dt;
            let tb = t0 + dt;
            let Some(hit) = self.earliest(&m, r, ta, tb, stats) else {
                return changed.then_some(m);
            };
            changed = true;
            stats.collision_substeps += 1;
            let collider = &self.colliders[hit.collider];
            if hit.inside {
                // Started inside: project out and remove the inward normal velocity.
                let Some((target, n)) = self.push_out(hit.collider, &m.x0, ta, r) else {
                    // On the boundary: nothing to move; nudge it out along the hit normal.
                    let shift = hit.normal * SKIN;
                    m.x0 += shift;
                    m.x1 += shift;
                    continue;
                };
                stats.push_outs += 1;
                let shift = target - m.x0;
                m.x0 += shift;
                m.x1 += shift;
                let vn = (m.v0 - collider.surface_velocity(&m.x0, ta)).dot(&n);
                if vn < 0.0 {
                    m.v0 -= n * vn;
                    m.v1 -= n * vn;
                }
                continue;
            }
            let n = hit.normal;
            let fc = f0 + hit.s * (1.0 - f0);
            let tc = t0 + fc * dt;
            let vc = m.v0 + (m.v1 - m.v0) * hit.s;
            let u = collider.surface_velocity(&hit.point, tc);
            let rel = vc - u;
            let material = collider.material;
            let vc_new = if rel.dot(&n) < 0.0 {
                stats.contacts += 1;
                u + respond(material.response, material.friction, &rel, &n)
            } else {
                vc
            };
            let rest = (1.0 - fc) * dt;
            let mut v_end = if material.response == Response::Sticky {
                u
            } else {
                vc_new + (m.v1 - m.v0) * (1.0 - hit.s)
            };
            // Resting and sliding contact: the rest of the step would still end at or inside
            // the surface, so remove the inward normal velocity (no restitution) with friction.
            let end_rel = v_end - u;
            let end_n = end_rel.dot(&n);
            if end_n < 0.0 && (vc_new + v_end - u * 2.0).dot(&n) <= 0.0 {
                let tangential = end_rel - n * end_n;
                v_end = u + apply_friction(&tangential, material.friction, -end_n);
            }
            m.x0 = hit.point + n * SKIN;
            m.v0 = vc_new;
            m.x1 = m.x0 + (vc_new + v_end) * (0.5 * rest);
            m.v1 = v_end;
            f0 = fc;
        }
        // Out of hits: project out of anything still containing the end point.
        let end = t0 + dt;
        let mut aabb = Aabb::from_points([glam(&m.x1)]);
        aabb.loosen(r + 2.0 * SKIN);
        self.candidates(&aabb, |c| {
            if let Some((target, n)) = self.push_out(c, &m.x1, end, r) {
                stats.push_outs += 1;
                m.x1 = target;
                let vn = (m.v1 - self.colliders[c].surface_velocity(&m.x1, end)).dot(&n);
                if vn < 0.0 {
                    m.v1 -= n * vn;
                }
            }
        });
        Some(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn response_laws() {
        let n = Vec3::y();
        let v = Vec3::new(3.0, -2.0, 0.0);
        assert_eq!(respond(Response::Sticky, 0.5, &v, &n), Vec3::zeros());
        assert_eq!(
            respond(Response::Restitution(0.0), 0.0, &v, &n),
            Vec3::new(3.0, 0.0, 0.0)
        );
        assert_eq!(
            respond(Response::Restitution(1.0), 0.0, &v, &n),
            Vec3::new(3.0, 2.0, 0.0)
        );
        let half = respond(Response::Restitution(0.5), 0.0, &v, &n);
        assert!((half - Vec3::new(3.0, 1.0, 0.0)).norm() < 1e-15);
        // Friction: |dv_n| = (1 + e)|v_n| = 2 with mu = 0.5 takes 1 m/s off |v_t| = 3.
        let rough = respond(Response::Restitution(0.0), 0.5, &v, &n);
        assert!((rough - Vec3::new(2.0, 0.0, 0.0)).norm() < 1e-15);
        // Enough friction stops the tangential motion and no more.
        let stuck = respond(Response::Restitution(0.0), 10.0, &v, &n);
        assert_eq!(stuck, Vec3::zeros());
    }
}

#[cfg(test)]
mod pass_tests {
    use super::*;
    use crate::collision::{Material, Shape};

    /// A point crossing the ground y = 0 at constant velocity, halfway through the step.
    fn crossing(material: Material) -> (Option<Motion>, StepStats) {
        let ground = Collider::new(Shape::half_space(Vec3::y(), 0.0).unwrap());
        let pass = CollisionPass::new(&[ground.with_material(material)]);
        let v = Vec3::new(1.0, -10.0, 0.0);
        let motion = Motion {
            x0: Vec3::new(0.0, 1.0, 0.0),
            v0: v,
            x1: Vec3::new(0.2, -1.0, 0.0),
            v1: v,
        };
        let mut stats = StepStats::default();
        (
            pass.resolve_particle(motion, 0.0, 0.0, 0.2, &mut stats),
            stats,
        )
    }

    /// The pass works on colliders alone: an inelastic hit stops the normal motion at the
    /// surface (kept `SKIN` outside) and keeps the tangential one; an elastic hit mirrors the
    /// motion about the surface. Tolerances: a few ulps of the 1 m scale.
    #[test]
    fn time_of_impact_response_without_a_scene() {
        let ulps = 8.0 * Real::EPSILON;
        let (stopped, stats) = crossing(Material::inelastic());
        let stopped = stopped.expect("a hit");
        assert_eq!((stats.contacts, stats.collision_substeps), (1, 1));
        assert!((stopped.x1.y - SKIN).abs() <= ulps, "{:?}", stopped.x1);
        assert!((stopped.x1.x - 0.2).abs() <= ulps);
        assert_eq!(stopped.v1, Vec3::new(1.0, 0.0, 0.0));
        let (bounced, _) = crossing(Material::elastic());
        let bounced = bounced.expect("a hit");
        assert!((bounced.x1 - Vec3::new(0.2, 1.0 + SKIN, 0.0)).norm() <= ulps);
        assert_eq!(bounced.v1, Vec3::new(1.0, 10.0, 0.0));
    }
}
