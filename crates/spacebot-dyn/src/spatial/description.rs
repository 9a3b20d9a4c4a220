//! The plain description of a spatial free-floating robot: bodies, joints, collision shapes and the
//! settings a URDF file cannot say.
//!
//! A description is what [`super::urdf`] makes of a URDF file (after merging fixed joints), and what a
//! program may build by hand. [`super::SpatialRobot::new`] validates it.

use serde::{Deserialize, Serialize};

use crate::math::{Iso3, Mat3, Real, Vec3};

/// A collision shape rigid on a body, in that body's frame (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// The points within `radius` of the segment from `a` to `b` (a URDF cylinder is read as a capsule).
    Capsule {
        /// One end of the core segment, body frame.
        a: Vec3,
        /// The other end, body frame.
        b: Vec3,
        /// Radius around the segment.
        radius: Real,
    },
    /// A ball.
    Sphere {
        /// Centre, body frame.
        center: Vec3,
        /// Radius.
        radius: Real,
    },
    /// A box.
    Cuboid {
        /// The box's pose in the body frame (its centre and axes).
        pose: Iso3,
        /// Half the side lengths along the box's own axes.
        half_extents: Vec3,
    },
}

impl Shape {
    /// The same shape in the frame `frame` (`frame` maps this shape's frame into the new one).
    pub fn transformed(&self, frame: &Iso3) -> Shape {
        match *self {
            Shape::Capsule { a, b, radius } => Shape::Capsule {
                a: frame.transform_point(&a.into()).coords,
                b: frame.transform_point(&b.into()).coords,
                radius,
            },
            Shape::Sphere { center, radius } => {
                Shape::Sphere { center: frame.transform_point(&center.into()).coords, radius }
            }
            Shape::Cuboid { pose, half_extents } => Shape::Cuboid { pose: frame * pose, half_extents },
        }
    }
}

/// The mass properties of one rigid body, in its own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialInertial {
    /// Mass, kg (zero only for a body that moves with another, before merging).
    pub mass: Real,
    /// The centre of mass in the body frame, m.
    pub centroid: Vec3,
    /// The inertia tensor about the centre of mass, in body-frame axes, kg m^2.
    pub inertia: Mat3,
}

impl SpatialInertial {
    /// No mass.
    pub fn zero() -> Self {
        Self { mass: 0.0, centroid: Vec3::zeros(), inertia: Mat3::zeros() }
    }

    /// The combined body of `self` and `other`, with `other` given in a frame that `frame` maps into
    /// `self`'s: masses add, centroids average by mass, inertias add after the parallel-axis theorem.
    pub fn merged(&self, other: &SpatialInertial, frame: &Iso3) -> SpatialInertial {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            return SpatialInertial::zero();
        }
        let r = frame.rotation.to_rotation_matrix();
        let other_centroid = frame.transform_point(&other.centroid.into()).coords;
        let centroid = (self.centroid * self.mass + other_centroid * other.mass) / mass;
        // I_c = sum of I_k + m_k (|d_k|^2 I - d_k d_k^T), d_k the offset of body k's centroid from c.
        let shift = |m: Real, d: Vec3| (Mat3::identity() * d.norm_squared() - d * d.transpose()) * m;
        let inertia = self.inertia
            + shift(self.mass, self.centroid - centroid)
            + r.matrix() * other.inertia * r.matrix().transpose()
            + shift(other.mass, other_centroid - centroid);
        SpatialInertial { mass, centroid, inertia }
    }
}

/// One rigid body of the chain: its name, mass properties and collision shapes.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialBody {
    /// The URDF link name (of the moving link; merged fixed links are listed in `merged`).
    pub name: String,
    /// Links merged into this body by fixed joints.
    pub merged: Vec<String>,
    /// Mass properties in the body frame.
    pub inertial: SpatialInertial,
    /// Collision shapes in the body frame; empty means the default capsule of [`SpatialSettings`].
    pub shapes: Vec<Shape>,
}

/// A revolute joint and the body it drives.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialJoint {
    /// The URDF joint name.
    pub name: String,
    /// The joint frame at `q = 0` in the parent body's frame (URDF's `<origin>`, fixed joints before it
    /// composed in).
    pub origin: Iso3,
    /// The unit rotation axis in the joint frame (URDF's `<axis>`, normalised).
    pub axis: Vec3,
    /// Lower and upper limits, rad; `None` for a continuous joint.
    pub limits: Option<(Real, Real)>,
    /// The body the joint drives (its frame is the joint frame rotated by `q` about `axis`).
    pub body: SpatialBody,
}

/// What URDF cannot say: the scene and controller settings of SPEC section 12, read from a TOML file
/// beside the URDF (same stem, `.toml`), each with a documented default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpatialSettings {
    /// The safe distance `d_s`, m.
    pub safe_distance: Real,
    /// The radius of the sphere obstacles, m.
    pub obstacle_radius: Real,
    /// Distance vectors `p_i` longer than this are saturated to it, m.
    pub sensing_range: Real,
    /// The control period, s.
    pub control_period: Real,
    /// The bound on each component of the null-space rate `phi_dot`, deg/s. A long arm needs less than
    /// the plane's 10 deg/s: the far end of an arm of reach `L` sweeps `L phi_dot dt` in a period.
    pub max_joint_rate_deg: Real,
    /// The radius of the capsule given to a body without a `<collision>`, m.
    pub default_link_radius: Real,
    /// The arm's reach `L` in m, which scales the angular rows of `J*` for its rank decision; 0 means the
    /// sum of the joint offsets from joint 1 to the end-effector.
    pub reach: Real,
    /// The centre `q_m0` of the `near-start` episode distribution, degrees, one per joint (the plane's
    /// is the paper's `[-45, -90, 45]`); absent: the robot has no `near-start` episodes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q_m0_deg: Option<Vec<Real>>,
}

impl Default for SpatialSettings {
    fn default() -> Self {
        Self {
            safe_distance: 0.02,
            obstacle_radius: 0.005,
            sensing_range: 0.1,
            control_period: 0.1,
            max_joint_rate_deg: 10.0,
            default_link_radius: 0.02,
            reach: 0.0,
            q_m0_deg: None,
        }
    }
}

/// A spatial free-floating robot: a base and a serial chain of revolute joints (SPEC section 12).
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialDescription {
    /// The robot's name (URDF's `<robot name>`).
    pub name: String,
    /// The free-floating base (the URDF root link).
    pub base: SpatialBody,
    /// The joints from the base outwards.
    pub joints: Vec<SpatialJoint>,
    /// The body carrying the end-effector frame: 0 the base, `i` the body of joint `i`.
    pub end_effector_body: usize,
    /// The end-effector frame in that body's frame.
    pub end_effector: Iso3,
    /// The name of the end-effector link.
    pub end_effector_link: String,
    /// Scene and controller settings.
    pub settings: SpatialSettings,
}
