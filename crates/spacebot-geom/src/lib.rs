//! # spacebot-geom
//!
//! Distance geometry between a free-floating planar robot and disc obstacles: the component shapes (a
//! square base, link segments with an optional radius) posed from `spacebot-dyn`'s forward kinematics,
//! the distance vectors `p_i` of Eq. (12) of the paper with saturation at a sensing range, clearances,
//! collision flags and the nearest obstacle per component (SPEC section 4). Point projections go through
//! parry2d-f64. Units are metres.
//!
//! ```
//! use spacebot_dyn::{FreeFloatingRobot, ParameterSet, RobotState};
//! use spacebot_geom::{Clearances, GeometryConfig, Obstacle, RobotGeometry};
//! use nalgebra::{Vector2, Vector3};
//!
//! let robot = FreeFloatingRobot::new(ParameterSet::Paper.description())?;
//! // Base at the origin, arm stretched along +x: link 1 runs from [0.05, 0] to [0.15, 0].
//! let frames = robot.frames(&RobotState::from_degrees(Vector3::zeros(), &[0.0, 0.0, 0.0]))?;
//! let geometry = RobotGeometry::new(GeometryConfig::default())?;
//! let obstacles = [Obstacle::new(Vector2::new(0.10, 0.03), 0.005)?];
//! let mut out = Clearances::new(&robot);
//! geometry.compute(&frames, &obstacles, &mut out)?;
//! // Link 1 passes 0.03 m below the centre; minus the 0.005 m radius leaves 0.025 m.
//! assert!((out.component(1).clearance - 0.025).abs() < 1e-12);
//! // p_1 points from the link up to the obstacle's surface.
//! assert!((out.component(1).p - Vector2::new(0.0, 0.025)).norm() < 1e-12);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod spatial;

use parry2d_f64::math::Vector as PVec;
use parry2d_f64::query::PointQuery;
use parry2d_f64::shape::{Cuboid, Segment};
use spacebot_dyn::math::{Real, Vec2, rotate_by};
use spacebot_dyn::{Frames, FreeFloatingRobot, MAX_JOINTS};

/// Metres taken off the conservative bound of [`RobotGeometry::min_signed_distance`] before a pair is
/// skipped, far above the bound's rounding and far below any distance that matters.
const BOUND_SLACK: Real = 1e-9;

/// Errors of `spacebot-geom`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An obstacle with a non-finite position or an invalid radius.
    #[error("obstacle {index}: {reason} (value {value})")]
    InvalidObstacle {
        /// Index of the obstacle in the slice passed (0 for [`Obstacle::new`]).
        index: usize,
        /// What is wrong.
        reason: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A geometry setting out of its domain.
    #[error("invalid geometry setting `{field}` = {value}: {reason}")]
    InvalidConfig {
        /// The setting.
        field: &'static str,
        /// The offending value.
        value: f64,
        /// What it must satisfy.
        reason: &'static str,
    },
    /// The output buffer was sized for another robot.
    #[error("clearance buffer has {got} components, the frames have {expected}")]
    DimensionMismatch {
        /// Components of the robot (n + 1).
        expected: usize,
        /// Components of the buffer.
        got: usize,
    },
}

/// The result type of `spacebot-geom`.
pub type Result<T> = std::result::Result<T, Error>;

/// Geometry settings (SPEC section 4). The defaults are the paper's scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeometryConfig {
    /// Half the side of the square base, centred on the base pose, m. The paper gives no base size;
    /// 0.05 m puts joint 1 on the base's edge.
    pub base_half_size: Real,
    /// Radius of every link around its segment, m (0: zero-thickness links, as in the paper).
    pub link_radius: Real,
    /// Distance vectors longer than this are saturated to this length, m.
    pub sensing_range: Real,
    /// The safe distance `d_s`, m.
    pub safe_distance: Real,
}

impl Default for GeometryConfig {
    fn default() -> Self {
        Self { base_half_size: 0.05, link_radius: 0.0, sensing_range: 0.1, safe_distance: 0.02 }
    }
}

/// A disc obstacle in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// Centre, m.
    pub center: Vec2,
    /// Radius, m (the paper's obstacles have 0.005 m).
    pub radius: Real,
}

impl Obstacle {
    /// The paper's obstacle radius `r_o`, m.
    pub const PAPER_RADIUS: Real = 0.005;

    /// A disc obstacle.
    ///
    /// # Errors
    /// [`Error::InvalidObstacle`] for a non-finite centre or a negative or non-finite radius.
    pub fn new(center: Vec2, radius: Real) -> Result<Self> {
        let obstacle = Self { center, radius };
        obstacle.validate(0)?;
        Ok(obstacle)
    }

    fn validate(&self, index: usize) -> Result<()> {
        for v in [self.center.x, self.center.y] {
            if !v.is_finite() {
                return Err(Error::InvalidObstacle { index, reason: "centre is not finite", value: v });
            }
        }
        if !(self.radius.is_finite() && self.radius >= 0.0) {
            return Err(Error::InvalidObstacle { index, reason: "radius must be finite and >= 0", value: self.radius });
        }
        Ok(())
    }
}

/// The distance of one robot component (base or link) to its nearest obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComponentDistance {
    /// Signed distance between the component's surface and the nearest obstacle's surface, m: negative
    /// when they overlap, `+inf` with no obstacle.
    pub signed_distance: Real,
    /// The clearance `||p_i||` before saturation: `max(signed_distance, 0)`, m. Zero means collision.
    pub clearance: Real,
    /// The distance vector `p_i` of Eq. (12), world frame, from the component's closest point to the
    /// obstacle's closest surface point, saturated to the sensing range (direction kept); zero on
    /// collision, `[sensing_range, 0]` with no obstacle.
    pub p: Vec2,
    /// The closest point on the component, m (meaningless with no obstacle).
    pub robot_point: Vec2,
    /// The closest point on the nearest obstacle's surface, m.
    pub obstacle_point: Vec2,
    /// Unit vector from `robot_point` towards the obstacle (zero when undefined).
    pub direction: Vec2,
    /// Index of the nearest obstacle, `None` with no obstacle.
    pub nearest: Option<usize>,
}

impl ComponentDistance {
    fn empty(range: Real) -> Self {
        Self {
            signed_distance: Real::INFINITY,
            clearance: Real::INFINITY,
            p: Vec2::new(range, 0.0),
            robot_point: Vec2::zeros(),
            obstacle_point: Vec2::zeros(),
            direction: Vec2::zeros(),
            nearest: None,
        }
    }

    /// Whether the component touches or overlaps an obstacle.
    pub fn collides(&self) -> bool {
        self.signed_distance <= 0.0
    }
}

/// The distances of every component, index 0 the base and `i` link `i`; allocate once per robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Clearances {
    components: Vec<ComponentDistance>,
}

impl Clearances {
    /// A buffer for `robot` (n + 1 components).
    pub fn new(robot: &FreeFloatingRobot) -> Self {
        Self::with_components(robot.joints() + 1)
    }

    /// A buffer for a given number of components.
    pub fn with_components(count: usize) -> Self {
        Self { components: vec![ComponentDistance::empty(GeometryConfig::default().sensing_range); count] }
    }

    /// Every component, base first.
    pub fn components(&self) -> &[ComponentDistance] {
        &self.components
    }

    /// Component `i` (0 = base, `i` = link `i`).
    pub fn component(&self, i: usize) -> &ComponentDistance {
        &self.components[i]
    }

    /// The smallest clearance over all components, m.
    pub fn min_clearance(&self) -> Real {
        self.components.iter().map(|c| c.clearance).fold(Real::INFINITY, Real::min)
    }

    /// Whether any component collides with an obstacle.
    pub fn collision(&self) -> bool {
        self.components.iter().any(ComponentDistance::collides)
    }

    /// Whether every component's clearance exceeds `safe_distance` (the success condition of SPEC section 5).
    pub fn all_clear(&self, safe_distance: Real) -> bool {
        self.components.iter().all(|c| c.clearance > safe_distance)
    }

    /// Writes `p_0, p_1, ..., p_n` (2 numbers each) into `out`, the obstacle part of the state of Eq. (13).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] unless `out` has `2 (n + 1)` entries.
    pub fn write_p(&self, out: &mut [Real]) -> Result<()> {
        if out.len() != 2 * self.components.len() {
            return Err(Error::DimensionMismatch { expected: 2 * self.components.len(), got: out.len() });
        }
        for (i, c) in self.components.iter().enumerate() {
            out[2 * i] = c.p.x;
            out[2 * i + 1] = c.p.y;
        }
        Ok(())
    }
}

/// The robot's collision geometry and the distance queries against obstacles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotGeometry {
    config: GeometryConfig,
}

impl RobotGeometry {
    /// Validates the settings.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a non-positive base size, sensing range or safe distance, or a negative
    /// link radius.
    pub fn new(config: GeometryConfig) -> Result<Self> {
        let positive = [
            ("base_half_size", config.base_half_size),
            ("sensing_range", config.sensing_range),
            ("safe_distance", config.safe_distance),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::InvalidConfig { field, value, reason: "must be finite and > 0" });
            }
        }
        if !(config.link_radius.is_finite() && config.link_radius >= 0.0) {
            return Err(Error::InvalidConfig {
                field: "link_radius",
                value: config.link_radius,
                reason: "must be finite and >= 0",
            });
        }
        Ok(Self { config })
    }

    /// The settings.
    pub fn config(&self) -> &GeometryConfig {
        &self.config
    }

    /// Computes every component's distance to its nearest obstacle (SPEC section 4, Eq. (12)).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `out` was sized for another robot, [`Error::InvalidObstacle`] for a
    /// bad obstacle (checked before anything is written).
    pub fn compute(&self, frames: &Frames, obstacles: &[Obstacle], out: &mut Clearances) -> Result<()> {
        let count = frames.joint_origin.len() + 1;
        if out.components.len() != count {
            return Err(Error::DimensionMismatch { expected: count, got: out.components.len() });
        }
        for (index, obstacle) in obstacles.iter().enumerate() {
            obstacle.validate(index)?;
        }
        for (i, slot) in out.components.iter_mut().enumerate() {
            let mut best = ComponentDistance::empty(self.config.sensing_range);
            for (j, obstacle) in obstacles.iter().enumerate() {
                let candidate = self.component_distance(frames, i, obstacle, j);
                if candidate.signed_distance < best.signed_distance {
                    best = candidate;
                }
            }
            *slot = best;
        }
        Ok(())
    }

    /// The smallest signed distance between any component and any obstacle, m (`+inf` with no obstacle):
    /// exactly the minimum of `signed_distance` that [`RobotGeometry::compute`] writes, bit for bit, but
    /// the exact distance of a pair is skipped when a cheap conservative bound shows it cannot be the
    /// minimum. The bound is the distance from the obstacle's centre to the component's bounding circle
    /// (centre of the box or mid-point of the segment; radius the half-diagonal or the half-length plus
    /// the link radius) less the obstacle's radius, which never exceeds the true signed distance. The
    /// pair with the smallest bound is measured first, so that with obstacles far from all but one
    /// component only that component's exact distance is taken. No allocation.
    ///
    /// # Errors
    /// [`Error::InvalidObstacle`] for a bad obstacle (checked first).
    pub fn min_signed_distance(&self, frames: &Frames, obstacles: &[Obstacle]) -> Result<Real> {
        for (index, obstacle) in obstacles.iter().enumerate() {
            obstacle.validate(index)?;
        }
        let count = frames.joint_origin.len() + 1;
        if count > MAX_JOINTS + 1 {
            // Frames built by hand for a longer chain than any robot has: every pair exactly.
            return Ok((0..count)
                .flat_map(|i| obstacles.iter().enumerate().map(move |(j, o)| (i, j, o)))
                .map(|(i, j, o)| self.component_distance(frames, i, o, j).signed_distance)
                .fold(Real::INFINITY, Real::min));
        }
        // Each component's bounding circle, computed once.
        let mut circles = [(Vec2::zeros(), 0.0); MAX_JOINTS + 1];
        for (i, circle) in circles.iter_mut().enumerate().take(count) {
            *circle = if i == 0 {
                (frames.base_position(), self.config.base_half_size * std::f64::consts::SQRT_2)
            } else {
                let (a, b) = frames.link_segment(i);
                ((a + b) * 0.5, (b - a).norm() * 0.5 + self.config.link_radius)
            };
        }
        let mut first: Option<(usize, usize, Real)> = None;
        for (i, (centre, reach)) in circles.iter().enumerate().take(count) {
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
        let mut best = self.component_distance(frames, i0, &obstacles[j0], j0).signed_distance;
        for (i, (centre, reach)) in circles.iter().enumerate().take(count) {
            for (j, o) in obstacles.iter().enumerate() {
                // Skip unless `|c - m| - reach - r_o - slack < best`, compared in squares (the slack
                // covers the bound's own rounding where it is tight, an obstacle on a segment's line).
                let limit = best + BOUND_SLACK + reach + o.radius;
                if (i, j) == (i0, j0) || limit <= 0.0 || (o.center - centre).norm_squared() >= limit * limit {
                    continue;
                }
                best = best.min(self.component_distance(frames, i, o, j).signed_distance);
            }
        }
        Ok(best)
    }

    /// Whether any component collides with any obstacle (no allocation, no output buffer).
    pub fn any_collision(&self, frames: &Frames, obstacles: &[Obstacle]) -> bool {
        let count = frames.joint_origin.len() + 1;
        (0..count)
            .any(|i| obstacles.iter().enumerate().any(|(j, o)| self.component_distance(frames, i, o, j).collides()))
    }

    /// The distance of component `i` (0 = base, `i` = link `i`) to one obstacle, whose index `index` is
    /// written into [`ComponentDistance::nearest`]: what [`RobotGeometry::compute`] minimises over the
    /// obstacles, for a method that needs every pair (a safety filter's barriers). The obstacle is not
    /// validated here; `i` must be at most the robot's joint count.
    pub fn pair_distance(&self, frames: &Frames, i: usize, obstacle: &Obstacle, index: usize) -> ComponentDistance {
        self.component_distance(frames, i, obstacle, index)
    }

    /// The distance of component `i` (0 = base, `i` = link `i`) to one obstacle.
    fn component_distance(&self, frames: &Frames, i: usize, obstacle: &Obstacle, index: usize) -> ComponentDistance {
        let c = obstacle.center;
        // Closest point of the component's core shape (the box, or the segment) to the obstacle centre,
        // the signed distance from that shape to the centre, and the component's own radius.
        let (closest, core_distance, radius) = if i == 0 {
            let rb = frames.base_position();
            let dir = frames.base_direction;
            let local = rotate_by(Vec2::new(dir.x, -dir.y), c - rb);
            let half = self.config.base_half_size;
            let cuboid = Cuboid::new(PVec::new(half, half));
            let solid = cuboid.project_local_point(to_parry(local), true);
            if solid.is_inside {
                let boundary = cuboid.project_local_point(to_parry(local), false);
                let b = from_parry(boundary.point);
                (rb + rotate_by(dir, b), -(b - local).norm(), 0.0)
            } else {
                let b = from_parry(solid.point);
                (rb + rotate_by(dir, b), (b - local).norm(), 0.0)
            }
        } else {
            let (a, b) = frames.link_segment(i);
            let projection = Segment::new(to_parry(a), to_parry(b)).project_local_point(to_parry(c), true);
            let closest = from_parry(projection.point);
            (closest, (c - closest).norm(), self.config.link_radius)
        };
        let offset = c - closest;
        let norm = offset.norm();
        // Outside the core shape the direction points from the shape to the centre; inside the box it is
        // reversed (the centre lies beyond the boundary point) so that it still points "outwards".
        let direction =
            if norm > 0.0 { if core_distance < 0.0 { -offset / norm } else { offset / norm } } else { Vec2::zeros() };
        let signed_distance = core_distance - radius - obstacle.radius;
        let clearance = signed_distance.max(0.0);
        let p = direction * clearance.min(self.config.sensing_range);
        ComponentDistance {
            signed_distance,
            clearance,
            p,
            robot_point: closest + direction * radius,
            obstacle_point: c - direction * obstacle.radius,
            direction,
            nearest: Some(index),
        }
    }
}

fn to_parry(v: Vec2) -> PVec {
    PVec::new(v.x, v.y)
}

fn from_parry(v: PVec) -> Vec2 {
    Vec2::new(v.x, v.y)
}
