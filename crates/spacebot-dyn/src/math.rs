//! Type aliases and small planar helpers used throughout the crate.
//!
//! All quantities are SI: metres, radians, kilograms, seconds.

use nalgebra::{Dyn, OMatrix, U2, U3, U6};

/// The scalar type of the physics: every physical quantity is an `f64`.
pub type Real = f64;
/// A planar vector or point in the world frame, metres unless stated otherwise.
pub type Vec2 = nalgebra::Vector2<f64>;
/// A base pose `[x_b, y_b, theta_b]` (m, m, rad) or a base velocity `[x_b_dot, y_b_dot, theta_b_dot]`.
pub type BasePose = nalgebra::Vector3<f64>;
/// A vector with one entry per joint (rad, rad/s or N m).
pub type JointVector = nalgebra::DVector<f64>;
/// A dynamically sized square matrix.
pub type MatrixN = nalgebra::DMatrix<f64>;
/// A 2 x n matrix, the shape of a planar position Jacobian.
pub type Matrix2xN = OMatrix<f64, U2, Dyn>;
/// A 3 x n matrix, the shape of the base coupling `J_bm`.
pub type Matrix3xN = OMatrix<f64, U3, Dyn>;
/// An n x 2 matrix, the shape of the pseudoinverse of a planar position Jacobian.
pub type MatrixNx2 = OMatrix<f64, Dyn, U2>;
/// A spatial vector or point in the world frame (SPEC section 12), metres unless stated otherwise.
pub type Vec3 = nalgebra::Vector3<f64>;
/// A 3 x 3 matrix: a rotation or an inertia tensor.
pub type Mat3 = nalgebra::Matrix3<f64>;
/// A rigid transform in space: a spatial body pose, translation in m.
pub type Iso3 = nalgebra::Isometry3<f64>;
/// A unit quaternion: a spatial orientation.
pub type Quat = nalgebra::UnitQuaternion<f64>;
/// A 6 x n matrix, the shape of a spatial Jacobian (three linear rows, then three angular ones).
pub type Matrix6xN = OMatrix<f64, U6, Dyn>;
/// An n x 6 matrix, the shape of the pseudoinverse of a spatial Jacobian.
pub type MatrixNx6 = OMatrix<f64, Dyn, U6>;

/// The skew-symmetric matrix of `v`: `skew(v) w = v x w`.
#[inline]
pub fn skew(v: &Vec3) -> Mat3 {
    Mat3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Rotates `v` by +90 degrees: `perp([x, y]) = [-y, x]`, so that `d/dt (R(theta) v) = theta_dot perp(R(theta) v)`.
#[inline]
pub fn perp(v: Vec2) -> Vec2 {
    Vec2::new(-v.y, v.x)
}

/// The scalar planar cross product `a.x b.y - a.y b.x`.
#[inline]
pub fn cross(a: Vec2, b: Vec2) -> Real {
    a.x * b.y - a.y * b.x
}

/// The unit vector at angle `theta` (rad) from the world x axis.
#[inline]
pub fn direction(theta: Real) -> Vec2 {
    let (s, c) = theta.sin_cos();
    Vec2::new(c, s)
}

/// Rotates `v` by `theta` (rad).
#[inline]
pub fn rotate(theta: Real, v: Vec2) -> Vec2 {
    let (s, c) = theta.sin_cos();
    Vec2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// Rotates `v` by the angle whose `[cos, sin]` is `direction`: `rotate(theta, v)` with the sine and
/// cosine already taken.
#[inline]
pub fn rotate_by(direction: Vec2, v: Vec2) -> Vec2 {
    let (c, s) = (direction.x, direction.y);
    Vec2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// Fixed-length arrays read from files with their length checked: TOML's reader fills a `[f64; N]`
/// from the first `N` numbers of a longer array and drops the rest. Use as
/// `#[serde(deserialize_with = "spacebot_dyn::math::exact_array")]`.
///
/// # Errors
/// The deserialiser's error, naming the expected and the given length.
pub fn exact_array<'de, D: serde::Deserializer<'de>, const N: usize>(d: D) -> std::result::Result<[f64; N], D::Error> {
    use serde::Deserialize;
    let values = Vec::<f64>::deserialize(d)?;
    let len = values.len();
    values
        .try_into()
        .map_err(|_| serde::de::Error::invalid_length(len, &format!("an array of exactly {N} numbers").as_str()))
}
