//! Distance geometry of spatial robots (SPEC section 12): links as capsules, the base as a box, sphere
//! obstacles, and the 3-D distance vectors `p_i` of Eq. (12), saturated at the sensing range as in the
//! plane.
//!
//! Point-segment and segment-segment distances have closed forms ([`point_segment`],
//! [`segment_segment`]), exact to rounding; boxes go through parry3d-f64, which is also the oracle the
//! closed forms are tested against. A component is one body of the robot (0 the base, `i` the body of
//! joint `i`) with all its shapes; its distance is the smallest over them.
//!
//! ```
//! use spacebot_dyn::math::Vec3;
//! use spacebot_geom::spatial::{point_segment, segment_segment};
//!
//! // The point [0, 1, 0] is 1 m from the segment along x from the origin to [2, 0, 0], nearest [0, 0, 0] .. [2, 0, 0] at x = 0.
//! let (closest, d) = point_segment(&Vec3::new(0.0, 1.0, 0.0), &Vec3::zeros(), &Vec3::new(2.0, 0.0, 0.0));
//! assert!((d - 1.0).abs() < 1e-15 && closest.norm() < 1e-15);
//! // Two skew segments, one along x at z = 0 and one along y at z = 0.5, cross 0.5 m apart.
//! let (_, _, d) = segment_segment(
//!     &Vec3::new(-1.0, 0.0, 0.0), &Vec3::new(1.0, 0.0, 0.0),
//!     &Vec3::new(0.0, -1.0, 0.5), &Vec3::new(0.0, 1.0, 0.5),
//! );
//! assert!((d - 0.5).abs() < 1e-15);
//! ```

use parry3d_f64::math::{Pose, Vector as PVec};
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::Cuboid;
use spacebot_dyn::MAX_JOINTS;
use spacebot_dyn::math::{Iso3, Real, Vec3};
use spacebot_dyn::spatial::{Shape, SpatialFrames, SpatialRobot};

use crate::{Error, Result};

/// Metres taken off the conservative bound of [`SpatialGeometry::min_signed_distance`] before a pair is
/// skipped (as in the plane).
const BOUND_SLACK: Real = 1e-9;

/// The closest point of the segment `[a, b]` to `p`, and their distance (m). A degenerate segment is a point.
pub fn point_segment(p: &Vec3, a: &Vec3, b: &Vec3) -> (Vec3, Real) {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let closest = a + ab * t;
    (closest, (p - closest).norm())
}

/// The closest points of the segments `[p1, q1]` and `[p2, q2]`, and their distance (m), in closed form
/// (Ericson, Real-Time Collision Detection, section 5.1.9): the unconstrained minimiser of the squared
/// distance over the parameters, clamped to the unit square edge by edge. Parallel and degenerate
/// segments are handled.
pub fn segment_segment(p1: &Vec3, q1: &Vec3, p2: &Vec3, q2: &Vec3) -> (Vec3, Vec3, Real) {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let (a, e, f) = (d1.norm_squared(), d2.norm_squared(), d2.dot(&r));
    let (s, t) = if a == 0.0 && e == 0.0 {
        (0.0, 0.0)
    } else if a == 0.0 {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e == 0.0 {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            // Parallel segments (denom 0): any s works; take 0 and let t follow.
            let mut s = if denom > 0.0 { ((b * f - c * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    let c1 = p1 + d1 * s;
    let c2 = p2 + d2 * t;
    (c1, c2, (c1 - c2).norm())
}

/// A sphere obstacle in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphereObstacle {
    /// Centre, m.
    pub center: Vec3,
    /// Radius, m.
    pub radius: Real,
}

impl SphereObstacle {
    /// A sphere obstacle.
    ///
    /// # Errors
    /// [`Error::InvalidObstacle`] for a non-finite centre or a negative or non-finite radius.
    pub fn new(center: Vec3, radius: Real) -> Result<Self> {
        let obstacle = Self { center, radius };
        obstacle.validate(0)?;
        Ok(obstacle)
    }

    fn validate(&self, index: usize) -> Result<()> {
        if let Some(v) = self.center.iter().find(|v| !v.is_finite()) {
            return Err(Error::InvalidObstacle { index, reason: "centre is not finite", value: *v });
        }
        if !(self.radius.is_finite() && self.radius >= 0.0) {
            return Err(Error::InvalidObstacle { index, reason: "radius must be finite and >= 0", value: self.radius });
        }
        Ok(())
    }
}

/// The distance of one spatial component (a body with its shapes) to its nearest obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialComponentDistance {
    /// Signed distance between the component's surface and the nearest obstacle's surface, m (negative
    /// when they overlap, `+inf` with no obstacle).
    pub signed_distance: Real,
    /// `max(signed_distance, 0)`, m; zero means collision.
    pub clearance: Real,
    /// `p_i`: from the component's closest point to the obstacle's closest surface point, saturated to
    /// the sensing range (direction kept); zero on collision, `[sensing_range, 0, 0]` with no obstacle.
    pub p: Vec3,
    /// The closest point on the component, m.
    pub robot_point: Vec3,
    /// The closest point on the obstacle's surface, m.
    pub obstacle_point: Vec3,
    /// Unit vector from the component towards the obstacle (zero where undefined).
    pub direction: Vec3,
    /// Index of the nearest obstacle, `None` with no obstacle.
    pub nearest: Option<usize>,
}

impl SpatialComponentDistance {
    fn empty(range: Real) -> Self {
        Self {
            signed_distance: Real::INFINITY,
            clearance: Real::INFINITY,
            p: Vec3::new(range, 0.0, 0.0),
            robot_point: Vec3::zeros(),
            obstacle_point: Vec3::zeros(),
            direction: Vec3::zeros(),
            nearest: None,
        }
    }

    /// Whether the component touches or overlaps an obstacle.
    pub fn collides(&self) -> bool {
        self.signed_distance <= 0.0
    }
}

/// The distances of every component of a spatial robot, base first; allocate once per robot.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialClearances {
    components: Vec<SpatialComponentDistance>,
}

impl SpatialClearances {
    /// A buffer for `robot` (one component per body).
    pub fn new(robot: &SpatialRobot) -> Self {
        Self {
            components: vec![
                SpatialComponentDistance::empty(robot.description().settings.sensing_range);
                robot.bodies()
            ],
        }
    }

    /// Every component, base first.
    pub fn components(&self) -> &[SpatialComponentDistance] {
        &self.components
    }

    /// Component `k` (0 the base).
    pub fn component(&self, k: usize) -> &SpatialComponentDistance {
        &self.components[k]
    }

    /// The smallest clearance, m.
    pub fn min_clearance(&self) -> Real {
        self.components.iter().map(|c| c.clearance).fold(Real::INFINITY, Real::min)
    }

    /// Whether any component collides.
    pub fn collision(&self) -> bool {
        self.components.iter().any(SpatialComponentDistance::collides)
    }

    /// Whether every clearance exceeds `safe_distance`.
    pub fn all_clear(&self, safe_distance: Real) -> bool {
        self.components.iter().all(|c| c.clearance > safe_distance)
    }

    /// Writes `p_0, .., p_n` (3 numbers each) into `out`, the obstacle part of the generalized Eq. (13).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] unless `out` has `3 (n + 1)` entries.
    pub fn write_p(&self, out: &mut [Real]) -> Result<()> {
        if out.len() != 3 * self.components.len() {
            return Err(Error::DimensionMismatch { expected: 3 * self.components.len(), got: out.len() });
        }
        for (i, c) in self.components.iter().enumerate() {
            out[3 * i..3 * i + 3].copy_from_slice(c.p.as_slice());
        }
        Ok(())
    }
}

/// A shape posed in the world: what one distance query needs.
#[derive(Debug, Clone, Copy)]
enum Posed {
    Capsule { a: Vec3, b: Vec3, radius: Real },
    Sphere { center: Vec3, radius: Real },
    Cuboid { pose: Iso3, half_extents: Vec3 },
}

impl Posed {
    fn new(shape: &Shape, body: &Iso3) -> Self {
        match *shape {
            Shape::Capsule { a, b, radius } => Posed::Capsule {
                a: body.transform_point(&a.into()).coords,
                b: body.transform_point(&b.into()).coords,
                radius,
            },
            Shape::Sphere { center, radius } => {
                Posed::Sphere { center: body.transform_point(&center.into()).coords, radius }
            }
            Shape::Cuboid { pose, half_extents } => Posed::Cuboid { pose: body * pose, half_extents },
        }
    }

    /// A ball containing the shape: centre and radius.
    fn bounding_ball(&self) -> (Vec3, Real) {
        match *self {
            Posed::Capsule { a, b, radius } => ((a + b) * 0.5, (b - a).norm() * 0.5 + radius),
            Posed::Sphere { center, radius } => (center, radius),
            Posed::Cuboid { pose, half_extents } => (pose.translation.vector, half_extents.norm()),
        }
    }

    /// The closest point of the shape's core to `c` (a segment's, a sphere's centre, or the box's own
    /// surface), the signed distance from the core to `c`, and the radius around the core.
    fn core(&self, c: &Vec3) -> (Vec3, Real, Real) {
        match *self {
            Posed::Capsule { a, b, radius } => {
                let (closest, d) = point_segment(c, &a, &b);
                (closest, d, radius)
            }
            Posed::Sphere { center, radius } => (center, (c - center).norm(), radius),
            Posed::Cuboid { pose, half_extents } => {
                let local = pose.inverse_transform_point(&(*c).into()).coords;
                let cuboid = Cuboid::new(to_parry(&half_extents));
                let solid = cuboid.project_local_point(to_parry(&local), true);
                let (point, signed) = if solid.is_inside {
                    let boundary = from_parry(cuboid.project_local_point(to_parry(&local), false).point);
                    (boundary, -(boundary - local).norm())
                } else {
                    let p = from_parry(solid.point);
                    (p, (p - local).norm())
                };
                (pose.transform_point(&point.into()).coords, signed, 0.0)
            }
        }
    }
}

/// The spatial robot's collision geometry against sphere obstacles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialGeometry {
    sensing_range: Real,
}

impl SpatialGeometry {
    /// The geometry of `robot`, with its settings' sensing range.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a non-positive sensing range.
    pub fn new(robot: &SpatialRobot) -> Result<Self> {
        let range = robot.description().settings.sensing_range;
        if !(range.is_finite() && range > 0.0) {
            return Err(Error::InvalidConfig {
                field: "sensing_range",
                value: range,
                reason: "must be finite and > 0",
            });
        }
        Ok(Self { sensing_range: range })
    }

    /// Every component's distance to its nearest obstacle (Eq. (12) in space).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a buffer or frames of another robot, [`Error::InvalidObstacle`]
    /// for a bad obstacle (checked before anything is written).
    pub fn compute(
        &self,
        robot: &SpatialRobot,
        frames: &SpatialFrames,
        obstacles: &[SphereObstacle],
        out: &mut SpatialClearances,
    ) -> Result<()> {
        self.check(robot, frames, obstacles)?;
        if out.components.len() != robot.bodies() {
            return Err(Error::DimensionMismatch { expected: robot.bodies(), got: out.components.len() });
        }
        for (k, slot) in out.components.iter_mut().enumerate() {
            *slot = self.nearest(robot, frames, k, obstacles, 0);
        }
        Ok(())
    }

    /// Component `k`'s distance to the nearest of `obstacles`, the first of them numbered `first`
    /// (checked inputs).
    fn nearest(
        &self,
        robot: &SpatialRobot,
        frames: &SpatialFrames,
        k: usize,
        obstacles: &[SphereObstacle],
        first: usize,
    ) -> SpatialComponentDistance {
        let mut best = SpatialComponentDistance::empty(self.sensing_range);
        for shape in robot.shapes(k) {
            let posed = Posed::new(shape, &frames.body[k]);
            for (j, obstacle) in obstacles.iter().enumerate() {
                let candidate = self.distance(&posed, obstacle, first + j);
                if candidate.signed_distance < best.signed_distance {
                    best = candidate;
                }
            }
        }
        best
    }

    /// Component `k`'s (0 the base, `i` link `i`) distance to one obstacle, the `index`-th: the
    /// nearest of its shapes, as [`SpatialGeometry::compute`] measures each pair.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for frames of another robot or a component it does not have,
    /// [`Error::InvalidObstacle`] for a bad obstacle.
    pub fn pair_distance(
        &self,
        robot: &SpatialRobot,
        frames: &SpatialFrames,
        k: usize,
        obstacle: &SphereObstacle,
        index: usize,
    ) -> Result<SpatialComponentDistance> {
        self.check(robot, frames, &[])?;
        obstacle.validate(index)?;
        if k >= robot.bodies() {
            return Err(Error::DimensionMismatch { expected: robot.bodies(), got: k + 1 });
        }
        Ok(self.nearest(robot, frames, k, std::slice::from_ref(obstacle), index))
    }

    fn check(&self, robot: &SpatialRobot, frames: &SpatialFrames, obstacles: &[SphereObstacle]) -> Result<()> {
        if frames.body.len() != robot.bodies() {
            return Err(Error::DimensionMismatch { expected: robot.bodies(), got: frames.body.len() });
        }
        for (index, obstacle) in obstacles.iter().enumerate() {
            obstacle.validate(index)?;
        }
        Ok(())
    }

    /// The smallest signed distance between any component and any obstacle, m (`+inf` with none):
    /// exactly the minimum that [`SpatialGeometry::compute`] finds, but a pair's exact distance is skipped
    /// when the distance from the obstacle to the shape's bounding ball, a conservative lower bound,
    /// shows it cannot be the minimum (the plane's early-out). No allocation: up to `2 (MAX_JOINTS + 1)`
    /// shapes are bounded on the stack; a robot with more has every pair measured exactly.
    ///
    /// # Errors
    /// As [`SpatialGeometry::compute`].
    pub fn min_signed_distance(
        &self,
        robot: &SpatialRobot,
        frames: &SpatialFrames,
        obstacles: &[SphereObstacle],
    ) -> Result<Real> {
        self.check(robot, frames, obstacles)?;
        let mut posed =
            [(Posed::Sphere { center: Vec3::zeros(), radius: 0.0 }, Vec3::zeros(), 0.0); 2 * (MAX_JOINTS + 1)];
        let mut count = 0;
        let mut overflow = false;
        for k in 0..robot.bodies() {
            for shape in robot.shapes(k) {
                let p = Posed::new(shape, &frames.body[k]);
                if count < posed.len() {
                    let (centre, reach) = p.bounding_ball();
                    posed[count] = (p, centre, reach);
                    count += 1;
                } else {
                    overflow = true;
                }
            }
        }
        if overflow {
            // More shapes than the stack buffer holds: every pair exactly.
            let mut best = Real::INFINITY;
            for k in 0..robot.bodies() {
                for shape in robot.shapes(k) {
                    let p = Posed::new(shape, &frames.body[k]);
                    for (j, o) in obstacles.iter().enumerate() {
                        best = best.min(self.distance(&p, o, j).signed_distance);
                    }
                }
            }
            return Ok(best);
        }
        let shapes = &posed[..count];
        let mut first: Option<(usize, usize, Real)> = None;
        for (i, (_, centre, reach)) in shapes.iter().enumerate() {
            for (j, o) in obstacles.iter().enumerate() {
                let lower = (o.center - centre).norm() - reach - o.radius;
                if first.is_none_or(|(_, _, b)| lower < b) {
                    first = Some((i, j, lower));
                }
            }
        }
        let Some((i0, j0, _)) = first else {
            return Ok(Real::INFINITY);
        };
        let mut best = self.distance(&shapes[i0].0, &obstacles[j0], j0).signed_distance;
        for (i, (p, centre, reach)) in shapes.iter().enumerate() {
            for (j, o) in obstacles.iter().enumerate() {
                let limit = best + BOUND_SLACK + reach + o.radius;
                if (i, j) == (i0, j0) || limit <= 0.0 || (o.center - centre).norm_squared() >= limit * limit {
                    continue;
                }
                best = best.min(self.distance(p, o, j).signed_distance);
            }
        }
        Ok(best)
    }

    fn distance(&self, shape: &Posed, obstacle: &SphereObstacle, index: usize) -> SpatialComponentDistance {
        let c = obstacle.center;
        let (closest, core, radius) = shape.core(&c);
        let offset = c - closest;
        let norm = offset.norm();
        // Inside a box the centre lies beyond the boundary point: reverse so that it still points outwards.
        let direction =
            if norm > 0.0 { if core < 0.0 { -offset / norm } else { offset / norm } } else { Vec3::zeros() };
        let signed_distance = core - radius - obstacle.radius;
        let clearance = signed_distance.max(0.0);
        SpatialComponentDistance {
            signed_distance,
            clearance,
            p: direction * clearance.min(self.sensing_range),
            robot_point: closest + direction * radius,
            obstacle_point: c - direction * obstacle.radius,
            direction,
            nearest: Some(index),
        }
    }
}

fn to_parry(v: &Vec3) -> PVec {
    PVec::new(v.x, v.y, v.z)
}

fn from_parry(v: PVec) -> Vec3 {
    Vec3::new(v.x, v.y, v.z)
}

/// The parry3d pose of an isometry (for tests and callers that query parry themselves).
pub fn to_parry_pose(iso: &Iso3) -> Pose {
    let q = iso.rotation;
    Pose::from_parts(to_parry(&iso.translation.vector), parry3d_f64::math::Rotation::from_xyzw(q.i, q.j, q.k, q.w))
}

/// The signed distance from `obstacle` to body `body`'s shapes at `frames` (the smallest over them), m:
/// what [`SpatialGeometry::compute`] gives that component for that obstacle alone.
///
/// # Errors
/// [`Error::DimensionMismatch`] for frames of another robot or a body it does not have,
/// [`Error::InvalidObstacle`] for a bad obstacle.
pub fn body_distance(
    robot: &SpatialRobot,
    frames: &SpatialFrames,
    body: usize,
    obstacle: &SphereObstacle,
) -> Result<Real> {
    if frames.body.len() != robot.bodies() || body >= robot.bodies() {
        return Err(Error::DimensionMismatch { expected: robot.bodies(), got: frames.body.len().min(body) });
    }
    obstacle.validate(0)?;
    let mut best = Real::INFINITY;
    for shape in robot.shapes(body) {
        let (_, core, radius) = Posed::new(shape, &frames.body[body]).core(&obstacle.center);
        best = best.min(core - radius - obstacle.radius);
    }
    Ok(best)
}

/// The distance between bodies `k` and `l` at `frames`, the smallest over their shapes (parry3d-f64's;
/// 0 where they touch or overlap), m; `+inf` if either has no shape.
fn bodies_apart(robot: &SpatialRobot, frames: &SpatialFrames, k: usize, l: usize) -> Real {
    let mut best = Real::INFINITY;
    for a in robot.shapes(k) {
        for b in robot.shapes(l) {
            let (pa, sa) = parry_shape(a, &frames.body[k]);
            let (pb, sb) = parry_shape(b, &frames.body[l]);
            // Every pair of these shapes is supported; an unsupported pair would read as apart.
            if let Ok(d) = parry3d_f64::query::distance(&pa, sa.as_ref(), &pb, sb.as_ref()) {
                best = best.min(d.distance);
            }
        }
    }
    best
}

/// A body's shape as parry3d-f64 poses and holds it, in the world.
fn parry_shape(shape: &Shape, body: &Iso3) -> (Pose, Box<dyn parry3d_f64::shape::Shape>) {
    match Posed::new(shape, body) {
        Posed::Capsule { a, b, radius } => {
            (Pose::identity(), Box::new(parry3d_f64::shape::Capsule::new(to_parry(&a), to_parry(&b), radius)))
        }
        Posed::Sphere { center, radius } => {
            (Pose::from_translation(to_parry(&center)), Box::new(parry3d_f64::shape::Ball::new(radius)))
        }
        Posed::Cuboid { pose, half_extents } => (to_parry_pose(&pose), Box::new(Cuboid::new(to_parry(&half_extents)))),
    }
}

/// The self-intersection rule of the spatial episode distributions: whether two bodies of the robot
/// at `frames` are closer than `gap` (m), among the pairs that the rule checks. It skips a pair that a
/// joint joins (a body and its parent) and a pair already closer than `gap` at `home` (the robot's
/// frames with every joint at zero): the "adjacent" and "default" pairs whose collision checks MoveIt's
/// setup assistant disables, shapes that overlap by design (on `spacebot7` each capsule with the one
/// two bodies on, across the 5 cm bodies between them). Allocates; for the episode generators.
///
/// # Errors
/// [`Error::DimensionMismatch`] for frames of another robot.
pub fn self_intersects(robot: &SpatialRobot, frames: &SpatialFrames, home: &SpatialFrames, gap: Real) -> Result<bool> {
    let n = robot.bodies();
    if frames.body.len() != n || home.body.len() != n {
        return Err(Error::DimensionMismatch { expected: n, got: frames.body.len().min(home.body.len()) });
    }
    for k in 0..n {
        for l in k + 2..n {
            if bodies_apart(robot, home, k, l) >= gap && bodies_apart(robot, frames, k, l) < gap {
                return Ok(true);
            }
        }
    }
    Ok(false)
}
