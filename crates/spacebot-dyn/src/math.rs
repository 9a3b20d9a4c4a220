//! Type aliases and small planar helpers used throughout the crate.
//!
//! All quantities are SI: metres, radians, kilograms, seconds.

use nalgebra::{Dyn, OMatrix, U2, U3};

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
