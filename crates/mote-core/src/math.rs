//! Scalar and vector types used throughout mote.
//!
//! Everything is `f64`: particle systems with stiff springs lose too many digits in `f32`
//! (a spring's strain `|d|/l - 1` is a difference of nearly equal numbers).

/// The floating-point type of every physical quantity.
pub type Real = f64;

/// A 3-vector: position \[m\], velocity [m/s], force \[N\], ….
pub type Vec3 = nalgebra::Vector3<Real>;

/// A 3x3 matrix: one particle-particle block of a Jacobian.
pub type Mat3 = nalgebra::Matrix3<Real>;

/// Machine epsilon of [`Real`].
pub const EPS: Real = Real::EPSILON;

/// `u u^T` for a 3-vector `u`.
#[inline]
pub(crate) fn outer(u: &Vec3) -> Mat3 {
    u * u.transpose()
}
