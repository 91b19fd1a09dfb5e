//! The spring and damper along it: force, potential and stiffness blocks.

use crate::math::{Mat3, Real, Vec3, outer};

/// A spring as stored in a scene, 32 bytes: endpoints and resolved parameters, in this order
/// (the stencil sweep loads one as four `f64`, the endpoints' bits first).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub(crate) struct Link {
    a: u32,
    b: u32,
    /// The Hooke constant `k/l` \[N/m\] (`k` in N per unit strain).
    pub hooke: Real,
    /// `l` \[m\].
    pub l: Real,
    /// `c` [N s/m].
    pub c: Real,
}

impl Link {
    /// The spring between particles `a` and `b` (each below [`MAX_PARTICLES`]) of stiffness
    /// `k` [N per unit strain], rest length `l` \[m\] and damping `c` [N s/m].
    pub(crate) fn new(a: usize, b: usize, k: Real, l: Real, c: Real) -> Self {
        debug_assert!(a < MAX_PARTICLES && b < MAX_PARTICLES);
        Link {
            a: a as u32,
            b: b as u32,
            hooke: k / l,
            l,
            c,
        }
    }

    /// Its first particle.
    #[inline(always)]
    pub(crate) fn a(&self) -> usize {
        self.a as usize
    }

    /// Its second particle.
    #[inline(always)]
    pub(crate) fn b(&self) -> usize {
        self.b as usize
    }

    /// Its stiffness `k = (k/l) l` [N per unit strain] (to rounding: the Hooke constant is
    /// what is stored).
    pub(crate) fn stiffness(&self) -> Real {
        // `(k/l) l` can miss `k` in its last bits: of it and its nearest neighbours, the one
        // that divided by `l` gives back the stored constant, so that a spring made again
        // from its stiffness (a scene written to a file and read back) is the same spring.
        let k = self.hooke * self.l;
        if !(k.is_finite() && k > 0.0) {
            return k;
        }
        let bits = k.to_bits();
        [0i64, 1, -1, 2, -2]
            .into_iter()
            .map(|d| Real::from_bits(bits.wrapping_add_signed(d)))
            .find(|&c| c / self.l == self.hooke)
            .unwrap_or(k)
    }

    /// The same spring between particles `a` and `b` (each below [`MAX_PARTICLES`]), its
    /// parameters bit for bit: the spring of a renumbered scene.
    pub(crate) fn renamed(self, a: usize, b: usize) -> Self {
        debug_assert!(a < MAX_PARTICLES && b < MAX_PARTICLES);
        Link {
            a: a as u32,
            b: b as u32,
            ..self
        }
    }

    /// The same spring with its endpoints in increasing order (the force on each endpoint is
    /// the same, bit for bit).
    pub(crate) fn ordered(self) -> Self {
        if self.a <= self.b {
            self
        } else {
            Link {
                a: self.b,
                b: self.a,
                ..self
            }
        }
    }
}

/// Particles a scene can hold: spring endpoints are stored in 32 bits.
pub(crate) const MAX_PARTICLES: usize = u32::MAX as usize;

/// A spring evaluated at one configuration.
pub(crate) struct SpringEval {
    /// Unit direction `u = d/|d|`, `d = x_a - x_b`.
    pub u: Vec3,
    /// Current length `|d|` \[m\].
    #[cfg_attr(not(feature = "implicit"), allow(dead_code))]
    pub len: Real,
    /// Elastic force on `a` \[N\] (`-f` on `b`).
    pub f_elastic: Vec3,
}

/// The spring between `xa` and `xb`, or `None` while the endpoints coincide (no direction,
/// no force).
#[inline(always)]
pub(crate) fn eval(link: &Link, xa: &Vec3, xb: &Vec3) -> Option<SpringEval> {
    let d = xa - xb;
    let len = d.norm();
    if len > 0.0 {
        // One division, not three: u = d (1/|d|).
        let u = d * (1.0 / len);
        // -k (|d|/l - 1) u, written with (|d| - l) to keep the digits of a small strain.
        let f_elastic = u * (-link.hooke * (len - link.l));
        Some(SpringEval { u, len, f_elastic })
    } else {
        None
    }
}

/// The force on `a` of spring `link` at positions `xa, xb` and velocities `va, vb` (its
/// negative acts on `b`), or `None` while the endpoints coincide.
#[inline(always)]
pub(crate) fn force(link: &Link, xa: &Vec3, xb: &Vec3, va: &Vec3, vb: &Vec3) -> Option<Vec3> {
    eval(link, xa, xb).map(|s| {
        let mut fa = s.f_elastic;
        if link.c > 0.0 {
            fa += damper_force(link, &s.u, &(va - vb));
        }
        fa
    })
}

/// Damper force on `a` \[N\] along `u`: `-c (v_rel . u) u`.
#[inline(always)]
pub(crate) fn damper_force(link: &Link, u: &Vec3, v_rel: &Vec3) -> Vec3 {
    u * (-link.c * v_rel.dot(u))
}

/// Potential energy \[J\]: `k/(2l) (|d| - l)^2`.
#[inline(always)]
pub(crate) fn potential(link: &Link, len: Real) -> Real {
    let stretch = len - link.l;
    0.5 * link.hooke * stretch * stretch
}

/// The spring's stiffness block `K = -df_a/dx_a` [N/m]:
/// `(k/l) [u u^T + (1 - l/|d|) (I - u u^T)]`. With `project`, the transverse term is clamped
/// at 0, which makes `K` positive semidefinite (a compressed spring is otherwise indefinite).
#[inline(always)]
pub(crate) fn stiffness(link: &Link, u: &Vec3, len: Real, project: bool) -> Mat3 {
    stiffness_at_tension(link, u, len, tension(link, len), project)
}

/// The tension `(k/l) (|d| - l)` \[N\] of the spring at length `len` (negative when compressed).
#[inline(always)]
pub(crate) fn tension(link: &Link, len: Real) -> Real {
    link.hooke * (len - link.l)
}

/// The stiffness block with the transverse (geometric) term taken at the tension `tension`
/// \[N\] instead of the one the length gives: `(k/l) u u^T + (T/|d|) (I - u u^T)`; with
/// `project`, `T` is clamped at 0.
#[inline(always)]
pub(crate) fn stiffness_at_tension(
    link: &Link,
    u: &Vec3,
    len: Real,
    tension: Real,
    project: bool,
) -> Mat3 {
    let uu = outer(u);
    let transverse = if project { tension.max(0.0) } else { tension } / len;
    uu * link.hooke + (Mat3::identity() - uu) * transverse
}

/// `G delta` for the symmetric part `G` of `-h^2 d f_a/d x_a` of the damper force
/// `f_a = -c (v_rel . u) u`, whose direction `u` turns with the positions:
/// `G = (h^2 c/|d|) [sym(u (P v_rel)^T) + (v_rel . u) P]`, `P = I - u u^T`, applied to the
/// relative displacement `delta` [m/s here: the Newton operator acts on velocities].
#[cfg(feature = "implicit")]
#[inline(always)]
pub(crate) fn damper_position_product(
    link: &Link,
    u: &Vec3,
    len: Real,
    v_rel: &Vec3,
    delta: &Vec3,
    h: Real,
) -> Vec3 {
    let along = v_rel.dot(u);
    let transverse = v_rel - u * along;
    let u_delta = u.dot(delta);
    ((u * transverse.dot(delta) + transverse * u_delta) * 0.5 + (delta - u * u_delta) * along)
        * (h * h * link.c / len)
}
