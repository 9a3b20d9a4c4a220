//! The seam between the planner and a kind of robot: everything the scenario, the simulator, the
//! observation and a policy need from the robot's kinematics and geometry, behind one trait.
//!
//! * [`Planar`]: the paper's robot in the plane (SPEC sections 2-4): a base with `s = 3`, a 2-D
//!   end-effector position task, disc obstacles.
//! * [`Spatial`]: a robot read from URDF (SPEC section 12): a base with `s = 6`, a 6-D pose task (the
//!   position along the path, the orientation held where it starts or slerped to a line's end), sphere
//!   obstacles.
//!
//! A kind names its types ([`RobotKind::Point`] for positions and velocities, the state, the
//! propagator, the geometry, ...) and the few operations the closed loop performs on them. Everything
//! above the seam ([`crate::Scenario`], [`crate::Simulator`], [`crate::Observation`],
//! [`crate::NullSpacePolicy`]) is written once, generic over the kind, with [`Planar`] as the default
//! type argument, so that planar code reads as before and runs the same instructions. A new kind of
//! robot implements [`RobotKind`]; it adds no simulator, scenario or policy of its own
//! (docs/architecture.md, "The robot seam").

use std::fmt::Debug;
use std::ops::{Add, AddAssign, ControlFlow, Div, Mul, Neg, Sub};

use rand::RngExt;
use rand::rngs::StdRng;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use spacebot_dyn::math::{Iso3, JointVector, Matrix2xN, Matrix6xN, Quat, Real, Vec2, Vec3};
use spacebot_dyn::spatial::{
    SpatialCommand, SpatialDescription, SpatialFrames, SpatialJacobian, SpatialPropagator, SpatialRobot, SpatialState,
};
use spacebot_dyn::{
    BodyId, Command, Frames, FreeFloatingRobot, GeneralizedJacobian, PropagationConfig, Propagator, RobotDescription,
    RobotState, StepReport,
};
use spacebot_geom::spatial::{SpatialClearances, SpatialGeometry, SphereObstacle};
use spacebot_geom::{Clearances, GeometryConfig, Obstacle, RobotGeometry};

use crate::error::Result;

/// A position or velocity of the task space's translation: `Vec2` in the plane, `Vec3` in space.
pub trait Point:
    Copy
    + Debug
    + PartialEq
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Real, Output = Self>
    + Div<Real, Output = Self>
    + Neg<Output = Self>
    + AddAssign
{
    /// The number of coordinates.
    const DIM: usize;
    /// The origin.
    fn origin() -> Self;
    /// The Euclidean length.
    fn length(&self) -> Real;
    /// The squared length.
    fn length_squared(&self) -> Real;
    /// The dot product.
    fn dot(&self, other: &Self) -> Real;
    /// The coordinates, `x` first.
    fn coords(&self) -> &[Real];
    /// The point whose coordinate `d` is `f(d)`, called for `d = 0, 1, ...` in that order.
    fn from_fn(f: impl FnMut(usize) -> Real) -> Self;
    /// Every coordinate `v`.
    fn splat(v: Real) -> Self {
        Self::from_fn(|_| v)
    }
    /// The coordinate-wise minimum.
    fn inf(&self, other: &Self) -> Self {
        Self::from_fn(|d| self.coords()[d].min(other.coords()[d]))
    }
    /// The coordinate-wise maximum.
    fn sup(&self, other: &Self) -> Self {
        Self::from_fn(|d| self.coords()[d].max(other.coords()[d]))
    }
    /// Whether every coordinate is finite.
    fn is_finite(&self) -> bool {
        self.coords().iter().all(|v| v.is_finite())
    }
    /// A direction uniform on the unit circle (one draw: the angle in `[0, 2 pi)`) or the unit sphere
    /// (two draws: `z` in `[-1, 1)`, then the azimuth).
    fn random_unit(rng: &mut StdRng) -> Self;
    /// The unit outward normals of the polytope that stands for a ball in linear rows (the safety
    /// filter's tube and rate bound, [`crate::cbf`]): 16 directions round the circle; on the sphere the
    /// 42 vertices of a once-subdivided icosahedron (its 12 vertices and its 30 edges' midpoints).
    fn ball_normals() -> &'static [Self];
    /// The faces' distance of that polytope inscribed in the unit ball: `{x : m^T x <= c}` for every
    /// normal `m` has its farthest vertex at 1. In the plane `cos(pi / 16)`; on the sphere the cosine
    /// of the largest angle between a triangle of the normals' hull and its circumcentre.
    fn ball_face() -> Real;
}

/// [`Point::ball_normals`] and [`Point::ball_face`] in the plane: the regular 16-gon.
fn circle_polygon() -> &'static (Vec<Vec2>, Real) {
    static POLYGON: std::sync::OnceLock<(Vec<Vec2>, Real)> = std::sync::OnceLock::new();
    POLYGON.get_or_init(|| {
        const SIDES: usize = 16;
        let normals = (0..SIDES)
            .map(|k| {
                let a = 2.0 * std::f64::consts::PI * k as Real / SIDES as Real;
                Vec2::new(a.cos(), a.sin())
            })
            .collect();
        (normals, (std::f64::consts::PI / SIDES as Real).cos())
    })
}

/// [`Point::ball_normals`] and [`Point::ball_face`] on the sphere: the icosahedron subdivided once,
/// its vertices pushed onto the sphere. The polytope's vertices lie along the circumcentres of the
/// hull's triangles, at `c / cos(angle)`; `c` is the smallest such cosine.
fn sphere_polytope() -> &'static (Vec<Vec3>, Real) {
    static POLYTOPE: std::sync::OnceLock<(Vec<Vec3>, Real)> = std::sync::OnceLock::new();
    POLYTOPE.get_or_init(|| {
        let phi = (1.0 + (5.0 as Real).sqrt()) / 2.0;
        let mut vertices: Vec<Vec3> = Vec::with_capacity(42);
        for (a, b) in [(1.0, phi), (1.0, -phi), (-1.0, phi), (-1.0, -phi)] {
            vertices.push(Vec3::new(0.0, a, b).normalize());
            vertices.push(Vec3::new(a, b, 0.0).normalize());
            vertices.push(Vec3::new(b, 0.0, a).normalize());
        }
        // The icosahedron's faces: the triples of vertices that are pairwise neighbours.
        let edge = (vertices[0] - vertices[1]).norm().min((vertices[0] - vertices[2]).norm());
        let near = |i: usize, j: usize| (vertices[i] - vertices[j]).norm() < edge * 1.01;
        let mut faces = Vec::with_capacity(20);
        for i in 0..12 {
            for j in i + 1..12 {
                for k in j + 1..12 {
                    if near(i, j) && near(j, k) && near(i, k) {
                        faces.push([i, j, k]);
                    }
                }
            }
        }
        // Each face into four, through its edges' midpoints (one new vertex per edge).
        let mut midpoints: Vec<((usize, usize), usize)> = Vec::with_capacity(30);
        let mut midpoint = |vertices: &mut Vec<Vec3>, i: usize, j: usize| {
            let key = (i.min(j), i.max(j));
            if let Some((_, m)) = midpoints.iter().find(|(k, _)| *k == key) {
                return *m;
            }
            vertices.push((vertices[i] + vertices[j]).normalize());
            midpoints.push((key, vertices.len() - 1));
            vertices.len() - 1
        };
        let mut triangles = Vec::with_capacity(80);
        for [a, b, c] in faces {
            let (ab, bc, ca) =
                (midpoint(&mut vertices, a, b), midpoint(&mut vertices, b, c), midpoint(&mut vertices, c, a));
            triangles.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        let face = triangles
            .iter()
            .map(|&[a, b, c]| {
                let centre = (vertices[b] - vertices[a]).cross(&(vertices[c] - vertices[a])).normalize();
                centre.dot(&vertices[a]).abs()
            })
            .fold(1.0, Real::min);
        (vertices, face)
    })
}

/// [`Point::random_unit`] on the circle.
fn unit_circle(rng: &mut StdRng) -> Vec2 {
    let angle = rng.random_range(0.0..std::f64::consts::TAU);
    Vec2::new(angle.cos(), angle.sin())
}

/// [`Point::random_unit`] on the sphere (Archimedes: `z` uniform gives a uniform area).
fn unit_sphere(rng: &mut StdRng) -> Vec3 {
    let z: Real = rng.random_range(-1.0..1.0);
    let azimuth = rng.random_range(0.0..std::f64::consts::TAU);
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(r * azimuth.cos(), r * azimuth.sin(), z)
}

/// [`Point`] for a nalgebra vector of `$dim` coordinates: each operation nalgebra's own.
macro_rules! point_impl {
    ($t:ty, $dim:literal, $unit:ident, $ball:ident) => {
        impl Point for $t {
            const DIM: usize = $dim;
            fn origin() -> Self {
                <$t>::zeros()
            }
            fn length(&self) -> Real {
                self.norm()
            }
            fn length_squared(&self) -> Real {
                self.norm_squared()
            }
            fn dot(&self, other: &Self) -> Real {
                nalgebra::Matrix::dot(self, other)
            }
            fn coords(&self) -> &[Real] {
                self.as_slice()
            }
            fn from_fn(f: impl FnMut(usize) -> Real) -> Self {
                // In order: `from_iterator` takes the coordinates one after another.
                <$t>::from_iterator((0..$dim).map(f))
            }
            fn random_unit(rng: &mut StdRng) -> Self {
                $unit(rng)
            }
            fn ball_normals() -> &'static [Self] {
                &$ball().0
            }
            fn ball_face() -> Real {
                $ball().1
            }
        }
    };
}

point_impl!(Vec2, 2, unit_circle, circle_polygon);
point_impl!(Vec3, 3, unit_sphere, sphere_polytope);

/// A point as files write it: `[x, y]` or `[x, y, z]` in m, read with its length checked.
pub trait Coords: Copy + Debug + PartialEq + Serialize + DeserializeOwned + Send + Sync + 'static {
    /// The point it writes.
    type Point: Point;
    /// As a point.
    fn point(&self) -> Self::Point;
    /// From a point.
    fn from_point(p: Self::Point) -> Self;
    /// From exactly [`Point::DIM`] numbers.
    fn from_slice(values: &[Real]) -> Option<Self>;
}

/// [`Coords`] for `[Real; $dim]` written from the point `$p`.
macro_rules! coords_impl {
    ($dim:literal, $p:ty) => {
        impl Coords for [Real; $dim] {
            type Point = $p;
            fn point(&self) -> $p {
                <$p>::from_column_slice(self)
            }
            fn from_point(p: $p) -> Self {
                p.into()
            }
            fn from_slice(values: &[Real]) -> Option<Self> {
                values.try_into().ok()
            }
        }
    };
}

coords_impl!(2, Vec2);
coords_impl!(3, Vec3);

/// [`Coords`] read from files with their length checked, as [`spacebot_dyn::math::exact_array`]. Use as
/// `#[serde(deserialize_with = "crate::kind::exact_coords")]`.
///
/// # Errors
/// The deserialiser's error, naming the expected and the given length.
pub fn exact_coords<'de, D: serde::Deserializer<'de>, C: Coords>(d: D) -> std::result::Result<C, D::Error> {
    use serde::Deserialize;
    let values = Vec::<Real>::deserialize(d)?;
    C::from_slice(&values).ok_or_else(|| {
        let n = <C::Point as Point>::DIM;
        serde::de::Error::invalid_length(values.len(), &format!("an array of exactly {n} numbers").as_str())
    })
}

/// The initial state of a planar robot as written in a scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    /// Base position, m.
    #[serde(deserialize_with = "spacebot_dyn::math::exact_array")]
    pub base: [Real; 2],
    /// Base orientation, degrees.
    #[serde(default)]
    pub base_theta_deg: Real,
    /// Joint angles, degrees.
    pub q_deg: Vec<Real>,
}

/// The initial state of a spatial robot as written in a scenario file (SPEC section 12's base pose).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpatialInitialSpec {
    /// Base link frame position, m.
    #[serde(deserialize_with = "spacebot_dyn::math::exact_array")]
    pub base: [Real; 3],
    /// Base orientation `[roll, pitch, yaw]`, degrees, with URDF's `R = Rz(yaw) Ry(pitch) Rx(roll)`.
    #[serde(default, deserialize_with = "spacebot_dyn::math::exact_array")]
    pub base_rpy_deg: [Real; 3],
    /// Joint angles, degrees.
    pub q_deg: Vec<Real>,
}

/// One component's nearest obstacle, as the classical methods read it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest<P> {
    /// The clearance, m (zero on contact, `+inf` with no obstacle).
    pub clearance: Real,
    /// The closest point on the component, m.
    pub point: P,
    /// The unit vector from the component towards the obstacle (zero where undefined).
    pub direction: P,
    /// The nearest obstacle's index, none with no obstacle.
    pub obstacle: Option<usize>,
    /// `p_i` of Eq. (12): to the obstacle's closest surface point, saturated to the sensing range.
    pub p: P,
    /// Whether the component touches or overlaps the obstacle.
    pub collides: bool,
}

/// One component's distance to one obstacle: what a barrier row of the safety filter reads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairDistance<P> {
    /// The signed distance between their surfaces, m (negative on overlap).
    pub signed_distance: Real,
    /// The closest point on the component, m.
    pub point: P,
    /// The unit vector from the component towards the obstacle (zero where undefined).
    pub direction: P,
}

/// An optional `[roll, pitch, yaw]` read from files with its length checked (as
/// [`spacebot_dyn::math::exact_array`]).
///
/// # Errors
/// The deserialiser's error, naming the expected and the given length.
pub fn exact_rpy<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Option<[Real; 3]>, D::Error> {
    spacebot_dyn::math::exact_array(d).map(Some)
}

/// What the closed loop tracks over one control period: the task's target at its start and its rate,
/// held over the period (Eq. (4) with `K_e`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target<K: RobotKind> {
    /// The desired end-effector position at the start of the period, m.
    pub position: K::Point,
    /// Its velocity, held over the period, m/s.
    pub velocity: K::Point,
    /// The desired orientation at the start of the period ([`RobotKind::Orientation`]; nothing in the
    /// plane).
    pub orientation: K::Orientation,
    /// Its angular velocity, world axes, held over the period, rad/s (zero in the plane).
    pub angular_velocity: Vec3,
}

/// A kind of robot the planner runs (module documentation). Every function is the kind's own
/// operation on its own types; none allocates unless its documentation says so.
pub trait RobotKind: Copy + Debug + PartialEq + Default + Send + Sync + 'static {
    /// Positions and velocities of the task's translation, obstacle centres, the tube's shift.
    type Point: Point;
    /// A point as files write it.
    type Coords: Coords<Point = Self::Point>;
    /// The task's orientation beside its position: `()` in the plane, a unit quaternion in space.
    type Orientation: Copy + Debug + PartialEq + Send + Sync + 'static;
    /// The initial state as a scenario file writes it.
    type Initial: Clone + Debug + PartialEq + Serialize + DeserializeOwned + Send + Sync;
    /// What a robot file describes.
    type Description: Clone + Debug + PartialEq + Send + Sync;
    /// The validated model.
    type Robot: Clone + Send + Sync;
    /// The base pose and the joint angles.
    type State: Clone + Debug + PartialEq + Send + Sync;
    /// Forward kinematics of every body.
    type Frames: Clone + Debug + Send + Sync;
    /// The generalized Jacobian's workspace at one state.
    type Jacobian;
    /// The momentum-conserving propagation, with its buffers.
    type Propagator: Send;
    /// The collision geometry.
    type Geometry: Copy + Debug + Send + Sync;
    /// One obstacle at one time.
    type Obstacle: Clone + Debug + PartialEq + Send + Sync;
    /// Every component's distance to its nearest obstacle.
    type Clearances: Clone + Debug + Send + Sync;
    /// A point's generalized Jacobian (the plane's 2 x n, space's 6 x n).
    type PointJacobian: Clone + Debug + Send + Sync;
    /// An episode's base pose as episodes files write it: `[x, y, theta]` in the plane, `[x, y, z,
    /// roll, pitch, yaw]` in space (m and rad; roll-pitch-yaw as URDF's).
    type BasePose: Copy + Debug + PartialEq + Serialize + DeserializeOwned + Send + Sync + 'static;

    /// The kind's name in reports and errors (`planar`, `spatial`).
    const NAME: &'static str;
    /// The rank of a non-singular task Jacobian `J*`: 2 in the plane, 6 in space.
    const TASK_RANK: usize;
    /// The names of the base pose's columns in a run's CSV (SPEC sections 10 and 12).
    const BASE_COLUMNS: &'static [&'static str];
    /// The axes' names (`x`, `y`, `z`), for the CSV's point columns.
    const AXES: &'static [&'static str];
    /// Whether the task has an orientation (the CSV then has its error's column).
    const ORIENTED: bool;

    /// Reads a robot: the plane's built-in parameter set name or robot TOML file, a URDF file (with its
    /// settings file beside it) in space.
    ///
    /// # Errors
    /// The files' errors, naming the problem.
    fn load_description(robot: &str) -> Result<Self::Description>;
    /// The state a scenario file's initial state writes.
    fn initial_state(initial: &Self::Initial) -> Self::State;
    /// The control period a scenario of this robot has unless its file says otherwise, s.
    fn default_dt(description: &Self::Description) -> Real;
    /// The bound of each component of `phi_dot` unless a scenario file says otherwise, rad/s.
    fn default_phi_max(description: &Self::Description) -> Real;
    /// Validates a description into a model.
    ///
    /// # Errors
    /// The description's errors.
    fn robot(description: &Self::Description) -> Result<Self::Robot>;
    /// The number of joints.
    fn joints(robot: &Self::Robot) -> usize;
    /// The joint angles of a state.
    fn q(state: &Self::State) -> &JointVector;
    /// Checks a state's dimensions and finiteness.
    ///
    /// # Errors
    /// The model's error naming the part.
    fn check_state(robot: &Self::Robot, state: &Self::State) -> Result<()>;
    /// Checks joint angles against the limits.
    ///
    /// # Errors
    /// The model's error naming the joint.
    fn check_configuration(robot: &Self::Robot, q: &JointVector) -> Result<()>;
    /// Copies a state into a buffer of the same robot without allocating.
    fn copy_state(from: &Self::State, to: &mut Self::State);
    /// The largest rotation of the base between two states, rad.
    fn attitude_change(start: &Self::State, now: &Self::State) -> Real;
    /// One number of the base's attitude for a search's merge bins, rad: the plane's angle; in space
    /// the rotation's angle from the world's axes (attitudes of equal angle share its bins).
    fn attitude_key(state: &Self::State) -> Real;
    /// Appends the base pose's CSV columns ([`RobotKind::BASE_COLUMNS`]).
    fn push_base(state: &Self::State, out: &mut Vec<Real>);

    /// The propagation's buffers for a robot.
    fn propagator(robot: &Self::Robot, config: PropagationConfig) -> Self::Propagator;
    /// Evaluates the Jacobian in full at a state and keeps it (a following step from the same state
    /// reuses it).
    ///
    /// # Errors
    /// The state's and the decomposition's errors.
    fn evaluate<'a>(
        propagator: &'a mut Self::Propagator,
        robot: &Self::Robot,
        state: &Self::State,
    ) -> Result<&'a Self::Jacobian>;
    /// The Jacobian the propagator holds (the state the last step ended in).
    fn jacobian(propagator: &Self::Propagator) -> &Self::Jacobian;
    /// The joint-rate command at the start of the last period, rad/s.
    fn command_at_start(propagator: &Self::Propagator) -> &JointVector;
    /// Propagates `state` over one period `dt` under Eq. (4) towards `target` with the null-space rate
    /// `phi_dot`, calling `observer` with the time into the period and the frames after every sub-step;
    /// `ControlFlow::Break(())` stops the period there.
    ///
    /// # Errors
    /// The propagation's errors.
    fn step(
        propagator: &mut Self::Propagator,
        robot: &Self::Robot,
        state: &mut Self::State,
        target: &Target<Self>,
        phi_dot: &JointVector,
        dt: Real,
        observer: impl FnMut(Real, &Self::Frames) -> ControlFlow<()>,
    ) -> Result<StepReport>;
    /// The frames the Jacobian was evaluated with.
    fn frames(jacobian: &Self::Jacobian) -> &Self::Frames;
    /// The rank the Jacobian's decomposition decided for `J*`.
    fn rank(jacobian: &Self::Jacobian) -> usize;
    /// The end-effector's position, m.
    fn end_effector(frames: &Self::Frames) -> Self::Point;
    /// The end-effector's orientation.
    fn orientation(frames: &Self::Frames) -> Self::Orientation;
    /// The angle between the end-effector's orientation and `desired`, rad (none in the plane, where
    /// the task has no orientation: the CSV then has no column for it).
    fn orientation_error(frames: &Self::Frames, desired: &Self::Orientation) -> Option<Real>;
    /// A task's orientation as files write it, `[roll, pitch, yaw]` in degrees.
    ///
    /// # Errors
    /// [`crate::Error::InvalidScenario`] in the plane (its task has no orientation) or for a
    /// non-finite angle.
    fn orientation_from_rpy(rpy_deg: [Real; 3]) -> Result<Self::Orientation>;
    /// The orientation the fraction `s` of the way from `start` to `end` (a slerp).
    fn slerp(start: &Self::Orientation, end: &Self::Orientation, s: Real) -> Self::Orientation;
    /// The constant angular velocity (world axes, rad/s) that turns `from` into `to` in `dt`.
    fn angular_rate(from: &Self::Orientation, to: &Self::Orientation, dt: Real) -> Vec3;

    /// The collision geometry of a robot with a scenario's settings.
    ///
    /// # Errors
    /// The geometry's errors for bad settings.
    fn geometry(robot: &Self::Robot, config: &GeometryConfig) -> Result<Self::Geometry>;
    /// The geometry settings a scenario of this robot starts from (`d_s` and the sensing range from
    /// the robot's file in space).
    fn geometry_config(description: &Self::Description) -> GeometryConfig;
    /// The radius of an episode's obstacle, m (the plane's `r_o`, the robot file's in space).
    fn obstacle_radius(description: &Self::Description) -> Real;
    /// A distance buffer for a robot.
    fn clearances(robot: &Self::Robot) -> Self::Clearances;
    /// An obstacle.
    fn obstacle(center: Self::Point, radius: Real) -> Self::Obstacle;
    /// Moves an obstacle's centre.
    fn set_center(obstacle: &mut Self::Obstacle, center: Self::Point);
    /// An obstacle's centre.
    fn center(obstacle: &Self::Obstacle) -> Self::Point;
    /// An obstacle's radius, m.
    fn radius(obstacle: &Self::Obstacle) -> Real;
    /// Every component's distance to its nearest obstacle.
    ///
    /// # Errors
    /// The geometry's errors for bad obstacles or buffers of another robot.
    fn compute(
        geometry: &Self::Geometry,
        robot: &Self::Robot,
        frames: &Self::Frames,
        obstacles: &[Self::Obstacle],
        out: &mut Self::Clearances,
    ) -> Result<()>;
    /// The smallest signed distance between any component and any obstacle, m, without allocating.
    ///
    /// # Errors
    /// As [`RobotKind::compute`].
    fn min_signed_distance(
        geometry: &Self::Geometry,
        robot: &Self::Robot,
        frames: &Self::Frames,
        obstacles: &[Self::Obstacle],
    ) -> Result<Real>;
    /// Component `component`'s (0 the base, `i` link `i`) distance to one obstacle, the `index`-th.
    ///
    /// # Errors
    /// A component or frames of another robot.
    fn pair_distance(
        geometry: &Self::Geometry,
        robot: &Self::Robot,
        frames: &Self::Frames,
        component: usize,
        obstacle: &Self::Obstacle,
        index: usize,
    ) -> Result<PairDistance<Self::Point>>;
    /// The task part of Eq. (4)'s command at the start of a period towards `target` with the gain
    /// `k_e`, as the propagation computes it: `A u` (rad/s) into `rates` and the columns of `A` that
    /// take the position's rate into `columns` (`columns[j][d]`, [`Point::DIM`] used), `A` the task
    /// pseudoinverse the propagation uses and `u` the task rate with its error term. `rates` and
    /// `columns` have one entry per joint.
    fn task_term(
        jacobian: &Self::Jacobian,
        target: &Target<Self>,
        k_e: Real,
        rates: &mut [Real],
        columns: &mut [[Real; 3]],
    );
    /// The clearance of every component, base first, m.
    fn component_clearances(clearances: &Self::Clearances) -> impl Iterator<Item = Real> + '_;
    /// The first component in contact, if any.
    fn colliding_component(clearances: &Self::Clearances) -> Option<usize>;
    /// The smallest clearance, m.
    fn min_clearance(clearances: &Self::Clearances) -> Real;
    /// Whether every clearance exceeds `safe_distance`.
    fn all_clear(clearances: &Self::Clearances, safe_distance: Real) -> bool;
    /// The number of components (the base and every link).
    fn components(clearances: &Self::Clearances) -> usize;
    /// Component `i`'s nearest obstacle.
    fn nearest(clearances: &Self::Clearances, i: usize) -> Nearest<Self::Point>;
    /// The joint limits `(q_min, q_max)`, rad.
    fn joint_limits(robot: &Self::Robot) -> (&JointVector, &JointVector);
    /// A point Jacobian's buffer for `joints` joints.
    fn point_jacobian_buffer(joints: usize) -> Self::PointJacobian;
    /// The gradient in `q` of `weight (direction . x)` for the point `x`, now at `point`, held on
    /// component `component`: `weight J_p^T direction`, through the point's generalized (free-floating)
    /// Jacobian `J_p` (the translation rows in space), evaluated into `scratch`; added to `gradient`
    /// with `accumulate`, written over it otherwise.
    ///
    /// # Errors
    /// A component of another robot, buffers of the wrong size.
    #[allow(clippy::too_many_arguments)]
    fn point_gradient(
        jacobian: &Self::Jacobian,
        component: usize,
        point: Self::Point,
        direction: Self::Point,
        weight: Real,
        accumulate: bool,
        scratch: &mut Self::PointJacobian,
        gradient: &mut JointVector,
    ) -> Result<()>;
    /// `f` of the unit null vector of `J*` (one redundant joint; signed so that `det([J*; n^T]) > 0`),
    /// none at a singular state, where it is undefined; without allocating.
    ///
    /// # Errors
    /// The decomposition's errors other than a singular `J*` (a robot with more than one redundant
    /// joint).
    fn with_null_vector<R>(jacobian: &Self::Jacobian, f: impl FnOnce(&[Real]) -> R) -> Result<Option<R>>;
    /// The null-space projector `N_f` (n x n).
    fn null_projector(jacobian: &Self::Jacobian) -> &spacebot_dyn::math::MatrixN;
    /// Writes every component's `p_i` (Eq. (12)), base first, [`Point::DIM`] numbers each.
    ///
    /// # Errors
    /// A buffer of the wrong length.
    fn write_p(clearances: &Self::Clearances, out: &mut [Real]) -> Result<()>;

    /// The description a model was validated from.
    fn description(robot: &Self::Robot) -> &Self::Description;
    /// A frames buffer for a robot.
    fn frames_buffer(robot: &Self::Robot) -> Self::Frames;
    /// Forward kinematics of `state` into `frames` (no Jacobian).
    ///
    /// # Errors
    /// The model's errors for a state or frames of another robot.
    fn update_frames(robot: &Self::Robot, state: &Self::State, frames: &mut Self::Frames) -> Result<()>;
    /// The base pose of every generated episode: the plane's [`crate::planar_rules::BASE`], the origin with
    /// the world's axes in space.
    fn episode_base(description: &Self::Description) -> Self::BasePose;
    /// The numbers of a base pose, as a file writes them.
    fn base_values(base: &Self::BasePose) -> &[Real];
    /// The state with the base at `base` and the joints at `q` (rad).
    fn state_at(base: &Self::BasePose, q: &[Real]) -> Self::State;
    /// The centre `q_m0` of the `near-start` distribution, rad, one per joint: the paper's
    /// `[-45, -90, 45]` deg in the plane (zero for further joints), the settings file's `q_m0_deg` in
    /// space.
    ///
    /// # Errors
    /// [`crate::Error::InvalidScenario`] for a spatial robot whose settings file has no `q_m0_deg`.
    fn near_start_centre(description: &Self::Description, joints: usize) -> Result<Vec<Real>>;
    /// The self-intersection rule of the episode distributions (docs/decisions.md, "Spatial episodes"):
    /// in the plane SPEC section 8's (links 1 and 3, the joints and the end-effector against the base);
    /// in space, two bodies that no joint joins and that are apart at the home pose closer than 0.01 m.
    ///
    /// # Errors
    /// Frames of another robot.
    fn self_intersects(robot: &Self::Robot, geometry: &Self::Geometry, frames: &Self::Frames) -> Result<bool>;
    /// The smallest box holding the joints' origins and the end-effector: where the obstacle rule
    /// draws (before it grows by `d_s + r_o`).
    fn arm_box(frames: &Self::Frames) -> (Self::Point, Self::Point);
    /// Whether `obstacle` is within `safe` of what the task holds fixed, which no null-space motion can
    /// move away: the end-effector point in the plane, the end-effector's body in space (the 6-D task
    /// fixes its pose).
    ///
    /// # Errors
    /// Frames of another robot.
    fn near_end_effector(
        geometry: &Self::Geometry,
        robot: &Self::Robot,
        frames: &Self::Frames,
        obstacle: &Self::Obstacle,
        safe: Real,
    ) -> Result<bool>;
    /// The smallest singular value of the task Jacobian `J*` at `jacobian`'s state, m/rad (in space
    /// of `diag(I, L I) J*` with the arm's reach `L`): the `moving` rule's trackability check. May
    /// allocate.
    ///
    /// # Errors
    /// The decomposition's errors.
    fn task_singular_value(robot: &Self::Robot, jacobian: &Self::Jacobian) -> Result<Real>;
    /// Link `i`'s axis (`1..=n`): from joint `i` to joint `i + 1`, the last link's to the end-effector.
    fn link_segment(frames: &Self::Frames, i: usize) -> (Self::Point, Self::Point);
    /// Whether an obstacle of `radius` moving from `start` at `velocity` to `end` comes within `safe`
    /// of what the task holds fixed during the run `run` (the frames of each control step of `dt` s
    /// without avoidance): in the plane the end-effector's line `line` (the segment distance), in space
    /// the end-effector's body at each step (the pose task fixes it; no null motion clears it).
    ///
    /// # Errors
    /// Frames of another robot.
    #[allow(clippy::too_many_arguments)] // the obstacle's path and the task's, each whole
    fn path_near_task(
        robot: &Self::Robot,
        run: &[Self::Frames],
        dt: Real,
        path: (Self::Point, Self::Point, Self::Point),
        radius: Real,
        line: (Self::Point, Self::Point),
        safe: Real,
    ) -> Result<bool>;
}

/// The planar robot of the paper (SPEC sections 2-4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Planar;

/// A spatial robot read from URDF (SPEC section 12).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Spatial;

/// The operations whose code is the same for every kind: each kind's types have these methods and
/// fields under the same names (the kind's own types from spacebot-dyn and spacebot-geom).
macro_rules! same_operations {
    () => {
        fn robot(description: &Self::Description) -> Result<Self::Robot> {
            Ok(<Self::Robot>::new(description.clone())?)
        }
        fn joints(robot: &Self::Robot) -> usize {
            robot.joints()
        }
        fn description(robot: &Self::Robot) -> &Self::Description {
            robot.description()
        }
        fn frames_buffer(robot: &Self::Robot) -> Self::Frames {
            <Self::Frames>::new(robot)
        }
        fn update_frames(robot: &Self::Robot, state: &Self::State, frames: &mut Self::Frames) -> Result<()> {
            Ok(robot.update_frames(state, frames)?)
        }
        fn q(state: &Self::State) -> &JointVector {
            &state.q
        }
        fn check_state(robot: &Self::Robot, state: &Self::State) -> Result<()> {
            Ok(robot.check_state(state)?)
        }
        fn copy_state(from: &Self::State, to: &mut Self::State) {
            to.base = from.base;
            if to.q.len() == from.q.len() {
                to.q.copy_from(&from.q);
            } else {
                to.q = from.q.clone();
            }
        }
        fn propagator(robot: &Self::Robot, config: PropagationConfig) -> Self::Propagator {
            <Self::Propagator>::new(robot, config)
        }
        fn evaluate<'a>(
            propagator: &'a mut Self::Propagator,
            robot: &Self::Robot,
            state: &Self::State,
        ) -> Result<&'a Self::Jacobian> {
            Ok(propagator.evaluate(robot, state)?)
        }
        fn jacobian(propagator: &Self::Propagator) -> &Self::Jacobian {
            propagator.jacobian()
        }
        fn command_at_start(propagator: &Self::Propagator) -> &JointVector {
            propagator.command_at_start()
        }
        fn frames(jacobian: &Self::Jacobian) -> &Self::Frames {
            jacobian.frames()
        }
        fn rank(jacobian: &Self::Jacobian) -> usize {
            jacobian.rank()
        }
        fn clearances(robot: &Self::Robot) -> Self::Clearances {
            <Self::Clearances>::new(robot)
        }
        fn obstacle(center: Self::Point, radius: Real) -> Self::Obstacle {
            Self::Obstacle { center, radius }
        }
        fn set_center(obstacle: &mut Self::Obstacle, center: Self::Point) {
            obstacle.center = center;
        }
        fn center(obstacle: &Self::Obstacle) -> Self::Point {
            obstacle.center
        }
        fn radius(obstacle: &Self::Obstacle) -> Real {
            obstacle.radius
        }
        fn null_projector(jacobian: &Self::Jacobian) -> &spacebot_dyn::math::MatrixN {
            jacobian.null_projector()
        }
        fn with_null_vector<R>(jacobian: &Self::Jacobian, f: impl FnOnce(&[Real]) -> R) -> Result<Option<R>> {
            match jacobian.null_vector() {
                Err(spacebot_dyn::Error::Singular { .. }) => Ok(None),
                Err(e) => Err(e.into()),
                Ok(v) => Ok(Some(f(v.as_slice()))),
            }
        }
        fn component_clearances(clearances: &Self::Clearances) -> impl Iterator<Item = Real> + '_ {
            clearances.components().iter().map(|c| c.clearance)
        }
        fn colliding_component(clearances: &Self::Clearances) -> Option<usize> {
            clearances.components().iter().position(|c| c.collides())
        }
        fn min_clearance(clearances: &Self::Clearances) -> Real {
            clearances.min_clearance()
        }
        fn all_clear(clearances: &Self::Clearances, safe_distance: Real) -> bool {
            clearances.all_clear(safe_distance)
        }
        fn write_p(clearances: &Self::Clearances, out: &mut [Real]) -> Result<()> {
            Ok(clearances.write_p(out)?)
        }
        fn components(clearances: &Self::Clearances) -> usize {
            clearances.components().len()
        }
        fn nearest(clearances: &Self::Clearances, i: usize) -> Nearest<Self::Point> {
            let c = clearances.component(i);
            Nearest {
                clearance: c.clearance,
                point: c.robot_point,
                direction: c.direction,
                obstacle: c.nearest,
                p: c.p,
                collides: c.collides(),
            }
        }
        fn joint_limits(robot: &Self::Robot) -> (&JointVector, &JointVector) {
            (robot.q_min(), robot.q_max())
        }
    };
}

impl RobotKind for Planar {
    type Initial = InitialSpec;
    type Point = Vec2;
    type Coords = [Real; 2];
    type Orientation = ();
    type Description = RobotDescription;
    type Robot = FreeFloatingRobot;
    type State = RobotState;
    type Frames = Frames;
    type Jacobian = GeneralizedJacobian;
    type Propagator = Propagator;
    type Geometry = RobotGeometry;
    type Obstacle = Obstacle;
    type Clearances = Clearances;
    type PointJacobian = Matrix2xN;
    type BasePose = [Real; 3];

    const NAME: &'static str = "planar";
    const TASK_RANK: usize = 2;
    const BASE_COLUMNS: &'static [&'static str] = &["x_b", "y_b", "theta_b"];
    const AXES: &'static [&'static str] = &["x", "y"];
    const ORIENTED: bool = false;

    fn load_description(robot: &str) -> Result<RobotDescription> {
        Ok(RobotDescription::builtin_or_file(robot)?)
    }
    fn initial_state(initial: &InitialSpec) -> RobotState {
        let base = nalgebra::Vector3::new(initial.base[0], initial.base[1], initial.base_theta_deg.to_radians());
        RobotState::from_degrees(base, &initial.q_deg)
    }
    fn default_dt(_description: &RobotDescription) -> Real {
        0.1
    }
    fn default_phi_max(_description: &RobotDescription) -> Real {
        10f64.to_radians()
    }

    fn check_configuration(robot: &FreeFloatingRobot, q: &JointVector) -> Result<()> {
        Ok(robot.check_configuration(q)?)
    }
    fn attitude_change(start: &RobotState, now: &RobotState) -> Real {
        (now.base.z - start.base.z).abs()
    }
    fn attitude_key(state: &RobotState) -> Real {
        state.base.z
    }
    fn push_base(state: &RobotState, out: &mut Vec<Real>) {
        out.extend([state.base.x, state.base.y, state.base.z]);
    }

    fn step(
        propagator: &mut Propagator,
        robot: &FreeFloatingRobot,
        state: &mut RobotState,
        target: &Target<Self>,
        phi_dot: &JointVector,
        dt: Real,
        mut observer: impl FnMut(Real, &Frames) -> ControlFlow<()>,
    ) -> Result<StepReport> {
        let command = Command::NullSpace { x_des: target.position, xdot_des: target.velocity, phi_dot };
        Ok(propagator.step(robot, state, command, dt, |sub| observer(sub.time, sub.frames))?)
    }
    fn end_effector(frames: &Frames) -> Vec2 {
        frames.end_effector
    }
    fn orientation(_frames: &Frames) {}
    fn orientation_error(_frames: &Frames, _desired: &()) -> Option<Real> {
        None
    }
    fn orientation_from_rpy(_rpy_deg: [Real; 3]) -> Result<()> {
        Err(crate::Error::InvalidScenario {
            message: "a planar robot's task has no orientation: `end_rpy_deg` is for spatial robots".into(),
        })
    }
    fn slerp(_start: &(), _end: &(), _s: Real) {}
    fn angular_rate(_from: &(), _to: &(), _dt: Real) -> Vec3 {
        Vec3::zeros()
    }

    fn geometry(_robot: &FreeFloatingRobot, config: &GeometryConfig) -> Result<RobotGeometry> {
        Ok(RobotGeometry::new(*config)?)
    }
    fn geometry_config(_description: &RobotDescription) -> GeometryConfig {
        GeometryConfig::default()
    }
    fn obstacle_radius(_description: &RobotDescription) -> Real {
        Obstacle::PAPER_RADIUS
    }
    fn compute(
        geometry: &RobotGeometry,
        _robot: &FreeFloatingRobot,
        frames: &Frames,
        obstacles: &[Obstacle],
        out: &mut Clearances,
    ) -> Result<()> {
        Ok(geometry.compute(frames, obstacles, out)?)
    }
    fn min_signed_distance(
        geometry: &RobotGeometry,
        _robot: &FreeFloatingRobot,
        frames: &Frames,
        obstacles: &[Obstacle],
    ) -> Result<Real> {
        Ok(geometry.min_signed_distance(frames, obstacles)?)
    }
    fn pair_distance(
        geometry: &RobotGeometry,
        _robot: &FreeFloatingRobot,
        frames: &Frames,
        component: usize,
        obstacle: &Obstacle,
        index: usize,
    ) -> Result<PairDistance<Vec2>> {
        if component > frames.joint_origin.len() {
            return Err(spacebot_geom::Error::DimensionMismatch {
                expected: frames.joint_origin.len() + 1,
                got: component + 1,
            }
            .into());
        }
        let c = geometry.pair_distance(frames, component, obstacle, index);
        Ok(PairDistance { signed_distance: c.signed_distance, point: c.robot_point, direction: c.direction })
    }
    fn task_term(
        jacobian: &GeneralizedJacobian,
        target: &Target<Self>,
        k_e: Real,
        rates: &mut [Real],
        columns: &mut [[Real; 3]],
    ) {
        let u = target.velocity + (target.position - jacobian.frames().end_effector) * k_e;
        let pinv = jacobian.task_pinv();
        for (j, (rate, column)) in rates.iter_mut().zip(columns.iter_mut()).enumerate() {
            *column = [pinv[(j, 0)], pinv[(j, 1)], 0.0];
            *rate = column[0] * u.x + column[1] * u.y;
        }
    }
    fn point_jacobian_buffer(joints: usize) -> Matrix2xN {
        Matrix2xN::zeros(joints)
    }
    fn point_gradient(
        jacobian: &GeneralizedJacobian,
        component: usize,
        point: Vec2,
        direction: Vec2,
        weight: Real,
        accumulate: bool,
        scratch: &mut Matrix2xN,
        gradient: &mut JointVector,
    ) -> Result<()> {
        jacobian.point_jacobian(BodyId::from_component(component), point, scratch)?;
        gradient.gemv_tr(weight, scratch, &direction, if accumulate { 1.0 } else { 0.0 });
        Ok(())
    }

    fn episode_base(_description: &RobotDescription) -> [Real; 3] {
        crate::planar_rules::BASE
    }
    fn base_values(base: &[Real; 3]) -> &[Real] {
        base
    }
    fn state_at(base: &[Real; 3], q: &[Real]) -> RobotState {
        RobotState::new(nalgebra::Vector3::new(base[0], base[1], base[2]), JointVector::from_column_slice(q))
    }
    fn near_start_centre(_description: &RobotDescription, joints: usize) -> Result<Vec<Real>> {
        Ok((0..joints).map(|j| crate::planar_rules::Q_M0_DEG.get(j).copied().unwrap_or(0.0).to_radians()).collect())
    }
    fn self_intersects(_robot: &FreeFloatingRobot, geometry: &RobotGeometry, frames: &Frames) -> Result<bool> {
        Ok(crate::planar_rules::self_intersects(frames, geometry.config().base_half_size))
    }
    fn arm_box(frames: &Frames) -> (Vec2, Vec2) {
        let mut lo = frames.end_effector;
        let mut hi = frames.end_effector;
        for p in &frames.joint_origin {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        (lo, hi)
    }
    fn near_end_effector(
        _geometry: &RobotGeometry,
        _robot: &FreeFloatingRobot,
        frames: &Frames,
        obstacle: &Obstacle,
        safe: Real,
    ) -> Result<bool> {
        Ok((obstacle.center - frames.end_effector).norm() - obstacle.radius <= safe)
    }
    fn task_singular_value(_robot: &FreeFloatingRobot, jacobian: &GeneralizedJacobian) -> Result<Real> {
        Ok(jacobian.singular_values()[1])
    }
    fn link_segment(frames: &Frames, i: usize) -> (Vec2, Vec2) {
        frames.link_segment(i)
    }
    fn path_near_task(
        _robot: &FreeFloatingRobot,
        _run: &[Frames],
        _dt: Real,
        (start, _velocity, end): (Vec2, Vec2, Vec2),
        radius: Real,
        (line_start, line_end): (Vec2, Vec2),
        safe: Real,
    ) -> Result<bool> {
        Ok(crate::planar_rules::segment_distance(start, end, line_start, line_end) - radius <= safe)
    }

    same_operations!();
}

impl RobotKind for Spatial {
    type Initial = SpatialInitialSpec;
    type Point = Vec3;
    type Coords = [Real; 3];
    type Orientation = Quat;
    type Description = SpatialDescription;
    type Robot = SpatialRobot;
    type State = SpatialState;
    type Frames = SpatialFrames;
    type Jacobian = SpatialJacobian;
    type Propagator = SpatialPropagator;
    type Geometry = SpatialGeometry;
    type Obstacle = SphereObstacle;
    type Clearances = SpatialClearances;
    type PointJacobian = Matrix6xN;
    type BasePose = [Real; 6];

    const NAME: &'static str = "spatial";
    const TASK_RANK: usize = 6;
    const BASE_COLUMNS: &'static [&'static str] = &["x_b", "y_b", "z_b", "qw_b", "qx_b", "qy_b", "qz_b"];
    const AXES: &'static [&'static str] = &["x", "y", "z"];
    const ORIENTED: bool = true;

    fn load_description(robot: &str) -> Result<SpatialDescription> {
        Ok(spacebot_dyn::spatial::urdf::load_urdf(std::path::Path::new(robot), None)?)
    }
    fn initial_state(initial: &SpatialInitialSpec) -> SpatialState {
        SpatialState::from_degrees(initial.base, initial.base_rpy_deg, &initial.q_deg)
    }
    fn default_dt(description: &SpatialDescription) -> Real {
        description.settings.control_period
    }
    fn default_phi_max(description: &SpatialDescription) -> Real {
        description.settings.max_joint_rate_deg.to_radians()
    }

    fn check_configuration(robot: &SpatialRobot, q: &JointVector) -> Result<()> {
        if q.len() != robot.joints() || q.iter().any(|v| !v.is_finite()) || !robot.within_limits(q) {
            return Err(crate::Error::InvalidScenario {
                message: format!(
                    "the joint angles {:?} rad are not {} finite angles within the joint limits",
                    q.as_slice(),
                    robot.joints()
                ),
            });
        }
        Ok(())
    }
    fn attitude_change(start: &SpatialState, now: &SpatialState) -> Real {
        start.base.rotation.angle_to(&now.base.rotation)
    }
    fn attitude_key(state: &SpatialState) -> Real {
        state.base.rotation.angle()
    }
    fn push_base(state: &SpatialState, out: &mut Vec<Real>) {
        let t = state.base.translation.vector;
        let r = state.base.rotation;
        out.extend([t.x, t.y, t.z, r.w, r.i, r.j, r.k]);
    }

    fn step(
        propagator: &mut SpatialPropagator,
        robot: &SpatialRobot,
        state: &mut SpatialState,
        target: &Target<Self>,
        phi_dot: &JointVector,
        dt: Real,
        mut observer: impl FnMut(Real, &SpatialFrames) -> ControlFlow<()>,
    ) -> Result<StepReport> {
        let command = SpatialCommand::NullSpace {
            pose_des: Iso3::from_parts(target.position.into(), target.orientation),
            v_des: target.velocity,
            omega_des: target.angular_velocity,
            phi_dot,
        };
        Ok(propagator.step(robot, state, command, dt, |sub| observer(sub.time, sub.frames))?.step)
    }
    fn end_effector(frames: &SpatialFrames) -> Vec3 {
        frames.end_effector_position()
    }
    fn orientation(frames: &SpatialFrames) -> Quat {
        frames.end_effector.rotation
    }
    fn orientation_error(frames: &SpatialFrames, desired: &Quat) -> Option<Real> {
        Some(frames.end_effector.rotation.angle_to(desired))
    }
    fn orientation_from_rpy(rpy_deg: [Real; 3]) -> Result<Quat> {
        if rpy_deg.iter().any(|v| !v.is_finite()) {
            return Err(crate::Error::InvalidScenario { message: format!("end_rpy_deg {rpy_deg:?} is not finite") });
        }
        let [r, p, y] = rpy_deg.map(Real::to_radians);
        Ok(Quat::from_euler_angles(r, p, y))
    }
    fn slerp(start: &Quat, end: &Quat, s: Real) -> Quat {
        start.slerp(end, s)
    }
    fn angular_rate(from: &Quat, to: &Quat, dt: Real) -> Vec3 {
        (to * from.inverse()).scaled_axis() / dt
    }

    fn geometry(robot: &SpatialRobot, _config: &GeometryConfig) -> Result<SpatialGeometry> {
        Ok(SpatialGeometry::new(robot)?)
    }
    fn geometry_config(description: &SpatialDescription) -> GeometryConfig {
        let s = &description.settings;
        GeometryConfig { sensing_range: s.sensing_range, safe_distance: s.safe_distance, ..GeometryConfig::default() }
    }
    fn obstacle_radius(description: &SpatialDescription) -> Real {
        description.settings.obstacle_radius
    }
    fn compute(
        geometry: &SpatialGeometry,
        robot: &SpatialRobot,
        frames: &SpatialFrames,
        obstacles: &[SphereObstacle],
        out: &mut SpatialClearances,
    ) -> Result<()> {
        Ok(geometry.compute(robot, frames, obstacles, out)?)
    }
    fn min_signed_distance(
        geometry: &SpatialGeometry,
        robot: &SpatialRobot,
        frames: &SpatialFrames,
        obstacles: &[SphereObstacle],
    ) -> Result<Real> {
        Ok(geometry.min_signed_distance(robot, frames, obstacles)?)
    }
    fn pair_distance(
        geometry: &SpatialGeometry,
        robot: &SpatialRobot,
        frames: &SpatialFrames,
        component: usize,
        obstacle: &SphereObstacle,
        index: usize,
    ) -> Result<PairDistance<Vec3>> {
        let c = geometry.pair_distance(robot, frames, component, obstacle, index)?;
        Ok(PairDistance { signed_distance: c.signed_distance, point: c.robot_point, direction: c.direction })
    }
    fn task_term(
        jacobian: &SpatialJacobian,
        target: &Target<Self>,
        k_e: Real,
        rates: &mut [Real],
        columns: &mut [[Real; 3]],
    ) {
        let pose = Iso3::from_parts(target.position.into(), target.orientation);
        let end_effector = &jacobian.frames().end_effector;
        let u =
            spacebot_dyn::spatial::task_rate(&pose, &target.velocity, &target.angular_velocity, 0.0, end_effector, k_e);
        let pinv = jacobian.task_pinv();
        for (j, (rate, column)) in rates.iter_mut().zip(columns.iter_mut()).enumerate() {
            *column = [pinv[(j, 0)], pinv[(j, 1)], pinv[(j, 2)]];
            *rate = (0..6).map(|r| pinv[(j, r)] * u[r]).sum();
        }
    }
    fn point_jacobian_buffer(joints: usize) -> Matrix6xN {
        Matrix6xN::zeros(joints)
    }
    fn point_gradient(
        jacobian: &SpatialJacobian,
        component: usize,
        point: Vec3,
        direction: Vec3,
        weight: Real,
        accumulate: bool,
        scratch: &mut Matrix6xN,
        gradient: &mut JointVector,
    ) -> Result<()> {
        jacobian.point_jacobian(component, &point, scratch)?;
        gradient.gemv_tr(weight, &scratch.fixed_rows::<3>(0), &direction, if accumulate { 1.0 } else { 0.0 });
        Ok(())
    }

    fn episode_base(_description: &SpatialDescription) -> [Real; 6] {
        [0.0; 6]
    }
    fn base_values(base: &[Real; 6]) -> &[Real] {
        base
    }
    fn state_at(base: &[Real; 6], q: &[Real]) -> SpatialState {
        let rotation = Quat::from_euler_angles(base[3], base[4], base[5]);
        SpatialState::new(Iso3::from_parts(Vec3::new(base[0], base[1], base[2]).into(), rotation), q.to_vec().into())
    }
    fn near_start_centre(description: &SpatialDescription, joints: usize) -> Result<Vec<Real>> {
        match &description.settings.q_m0_deg {
            Some(q) if q.len() == joints => Ok(q.iter().map(|v| v.to_radians()).collect()),
            Some(q) => Err(crate::Error::InvalidScenario {
                message: format!("q_m0_deg of {} has {} angles for {joints} joints", description.name, q.len()),
            }),
            None => Err(crate::Error::InvalidScenario {
                message: format!(
                    "`near-start` needs the centre q_m0: {}'s settings file (beside its URDF) has no `q_m0_deg`",
                    description.name
                ),
            }),
        }
    }
    fn self_intersects(robot: &SpatialRobot, _geometry: &SpatialGeometry, frames: &SpatialFrames) -> Result<bool> {
        let home = robot.frames(&SpatialState::new(Iso3::identity(), JointVector::zeros(robot.joints())))?;
        Ok(spacebot_geom::spatial::self_intersects(robot, frames, &home, SELF_GAP)?)
    }
    fn arm_box(frames: &SpatialFrames) -> (Vec3, Vec3) {
        let mut lo = frames.end_effector_position();
        let mut hi = lo;
        for body in frames.body.iter().skip(1) {
            let p = body.translation.vector;
            lo = lo.inf(&p);
            hi = hi.sup(&p);
        }
        (lo, hi)
    }
    fn near_end_effector(
        _geometry: &SpatialGeometry,
        robot: &SpatialRobot,
        frames: &SpatialFrames,
        obstacle: &SphereObstacle,
        safe: Real,
    ) -> Result<bool> {
        let body = robot.description().end_effector_body;
        Ok(spacebot_geom::spatial::body_distance(robot, frames, body, obstacle)? <= safe)
    }
    fn task_singular_value(robot: &SpatialRobot, jacobian: &SpatialJacobian) -> Result<Real> {
        // The scaled A = diag(I, L I) J*: the angular rows in m/rad through the reach L.
        let mut a = jacobian.j_f().clone();
        for r in 3..6 {
            let mut row = a.row_mut(r);
            row *= robot.reach();
        }
        Ok(a.singular_values().iter().copied().fold(Real::INFINITY, Real::min))
    }
    fn link_segment(frames: &SpatialFrames, i: usize) -> (Vec3, Vec3) {
        let to = frames.joint_origin.get(i).copied().unwrap_or_else(|| frames.end_effector_position());
        (frames.joint_origin[i - 1], to)
    }
    fn path_near_task(
        robot: &SpatialRobot,
        run: &[SpatialFrames],
        dt: Real,
        (start, velocity, _end): (Vec3, Vec3, Vec3),
        radius: Real,
        _line: (Vec3, Vec3),
        safe: Real,
    ) -> Result<bool> {
        let body = robot.description().end_effector_body;
        for (k, frames) in run.iter().enumerate() {
            let sphere = SphereObstacle::new(start + velocity * (k as Real * dt), radius)?;
            if spacebot_geom::spatial::body_distance(robot, frames, body, &sphere)? <= safe {
                return Ok(true);
            }
        }
        Ok(false)
    }

    same_operations!();
}

/// The self-intersection rule's gap in space, m (the plane's 0.01 m of SPEC section 8).
pub const SELF_GAP: Real = 0.01;
