//! The validated spatial robot model, its state and forward kinematics.

use nalgebra::Unit;

use super::description::{Shape, SpatialDescription, SpatialInertial};
use super::urdf;
use crate::description::MAX_JOINTS;
use crate::error::{Error, Result, check_finite, check_len};
use crate::math::{Iso3, JointVector, Mat3, Quat, Real, Vec3};

/// The state of a spatial free-floating robot: the base link frame's pose in the world and the joint
/// angles (rad). With zero momentum the base velocity follows from the joint rates.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialState {
    /// The base link frame in the world: translation in m, a unit-quaternion rotation.
    pub base: Iso3,
    /// Joint angles, rad.
    pub q: JointVector,
}

impl SpatialState {
    /// A state from a base pose and joint angles.
    pub fn new(base: Iso3, q: JointVector) -> Self {
        Self { base, q }
    }

    /// A state from the command line's form: the base at `[x, y, z]` (m) with URDF's
    /// `R = Rz(yaw) Ry(pitch) Rx(roll)` from `[roll, pitch, yaw]` in degrees, and joint angles in degrees.
    pub fn from_degrees(position: [Real; 3], rpy_deg: [Real; 3], q_deg: &[Real]) -> Self {
        let [r, p, y] = rpy_deg.map(Real::to_radians);
        Self {
            base: Iso3::from_parts(Vec3::from(position).into(), Quat::from_euler_angles(r, p, y)),
            q: JointVector::from_iterator(q_deg.len(), q_deg.iter().map(|d| d.to_radians())),
        }
    }
}

/// Forward kinematics of every body, joint and centroid, in the world frame. Allocate once with
/// [`SpatialFrames::new`]; [`SpatialRobot::update_frames`] refills it in place.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialFrames {
    /// The pose of every body frame: index 0 the base, `i` the body of joint `i`.
    pub body: Vec<Iso3>,
    /// The origin of joint `j` (1-based) at index `j - 1`, m.
    pub joint_origin: Vec<Vec3>,
    /// The unit axis of joint `j` in world axes at index `j - 1`.
    pub joint_axis: Vec<Vec3>,
    /// The centroid of every body (base first), m.
    pub centroid: Vec<Vec3>,
    /// The inertia tensor of every body about its centroid in world axes, kg m^2.
    pub inertia: Vec<Mat3>,
    /// The end-effector frame.
    pub end_effector: Iso3,
    /// The system centre of mass, m.
    pub center_of_mass: Vec3,
}

impl SpatialFrames {
    /// Buffers sized for `robot`, filled for the base at the origin and every joint at zero (or at its
    /// lower limit where zero is outside).
    pub fn new(robot: &SpatialRobot) -> Self {
        let n = robot.joints();
        let mut frames = Self {
            body: vec![Iso3::identity(); n + 1],
            joint_origin: vec![Vec3::zeros(); n],
            joint_axis: vec![Vec3::z(); n],
            centroid: vec![Vec3::zeros(); n + 1],
            inertia: vec![Mat3::zeros(); n + 1],
            end_effector: Iso3::identity(),
            center_of_mass: Vec3::zeros(),
        };
        let q = robot.q_min.map(|lo| lo.max(0.0)).zip_map(&robot.q_max, |q, hi| q.min(hi));
        robot.update_frames_unchecked(&Iso3::identity(), q.as_slice(), &mut frames);
        frames
    }

    /// The base link frame's origin, m.
    pub fn base_position(&self) -> Vec3 {
        self.body[0].translation.vector
    }

    /// The end-effector frame's origin, m.
    pub fn end_effector_position(&self) -> Vec3 {
        self.end_effector.translation.vector
    }

    /// The world position of a point given in body `k`'s frame (0 the base).
    pub fn point_on(&self, body: usize, local: &Vec3) -> Vec3 {
        self.body[body].transform_point(&(*local).into()).coords
    }
}

/// A validated spatial free-floating robot: a rigid base carrying a serial chain of revolute joints
/// (SPEC section 12). Every quantity is SI with radians; velocities are in world axes.
#[derive(Debug, Clone)]
pub struct SpatialRobot {
    description: SpatialDescription,
    origins: Vec<Iso3>,
    axes: Vec<Unit<Vec3>>,
    pub(crate) q_min: JointVector,
    pub(crate) q_max: JointVector,
    pub(crate) inertials: Vec<SpatialInertial>,
    shapes: Vec<Vec<Shape>>,
    total_mass: Real,
    reach: Real,
    /// Unique per model built by [`SpatialRobot::new`] (clones share it): what the propagator's cache of
    /// evaluated states is keyed on with the state.
    id: u64,
}

static NEXT_SPATIAL_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

fn invalid(element: &str, field: &str, reason: String) -> Error {
    Error::Urdf { element: element.to_owned(), field: field.to_owned(), reason }
}

impl SpatialRobot {
    /// Validates a description and builds the model.
    ///
    /// # Errors
    /// [`Error::NoJoints`], [`Error::TooManyJoints`], or [`Error::Urdf`] naming the body or joint and the
    /// field: a non-finite pose, a zero axis, unordered limits, a body without positive mass, an inertia
    /// that is not positive definite, an end-effector body out of range or a setting out of its domain.
    pub fn new(description: SpatialDescription) -> Result<Self> {
        let n = description.joints.len();
        if n == 0 {
            return Err(Error::NoJoints);
        }
        if n > MAX_JOINTS {
            return Err(Error::TooManyJoints { max: MAX_JOINTS, got: n });
        }
        urdf::validate_settings(&description.settings, "settings")?;
        let bodies: Vec<_> =
            std::iter::once(&description.base).chain(description.joints.iter().map(|j| &j.body)).collect();
        for body in &bodies {
            let element = format!("link `{}`", body.name);
            let i = &body.inertial;
            let finite = i.mass.is_finite() && i.centroid.iter().chain(i.inertia.iter()).all(|v| v.is_finite());
            if !finite || i.mass <= 0.0 {
                return Err(invalid(
                    &element,
                    "inertial.mass",
                    format!("{} kg: every body needs a positive finite mass", i.mass),
                ));
            }
            let sym = (i.inertia - i.inertia.transpose()).norm() <= 1e-12 * i.inertia.norm();
            let smallest = i.inertia.symmetric_eigenvalues().min();
            if !sym || smallest.is_nan() || smallest <= 0.0 {
                return Err(invalid(&element, "inertial.inertia", "must be symmetric positive definite".into()));
            }
        }
        let mut origins = Vec::with_capacity(n);
        let mut axes = Vec::with_capacity(n);
        let mut q_min = JointVector::from_element(n, Real::NEG_INFINITY);
        let mut q_max = JointVector::from_element(n, Real::INFINITY);
        for (j, joint) in description.joints.iter().enumerate() {
            let element = format!("joint `{}`", joint.name);
            let o = &joint.origin;
            if !o.translation.vector.iter().chain(o.rotation.coords.iter()).all(|v| v.is_finite()) {
                return Err(invalid(&element, "origin", "is not finite".into()));
            }
            let norm = joint.axis.norm();
            if !(norm.is_finite() && norm > 1e-12) {
                return Err(invalid(
                    &element,
                    "axis",
                    format!("{:?} is not a finite non-zero vector", joint.axis.as_slice()),
                ));
            }
            if let Some((lo, hi)) = joint.limits {
                if lo.is_nan() || hi.is_nan() || lo >= hi {
                    return Err(invalid(&element, "limit", format!("lower {lo} rad must be below upper {hi} rad")));
                }
                q_min[j] = lo;
                q_max[j] = hi;
            }
            origins.push(*o);
            axes.push(Unit::new_normalize(joint.axis));
        }
        if description.end_effector_body > n {
            return Err(invalid(
                "end-effector",
                "body",
                format!("body {} does not exist (the robot has {} bodies)", description.end_effector_body, n + 1),
            ));
        }
        let ee = &description.end_effector;
        if !ee.translation.vector.iter().chain(ee.rotation.coords.iter()).all(|v| v.is_finite()) {
            return Err(invalid("end-effector", "origin", "is not finite".into()));
        }
        let inertials: Vec<SpatialInertial> = bodies.iter().map(|b| b.inertial).collect();
        let total_mass = inertials.iter().map(|b| b.mass).sum();
        // A body without a collision element gets a capsule from its frame origin to the next joint's
        // origin (the end-effector point on its own body, its frame origin on a last body without one).
        let radius = description.settings.default_link_radius;
        let shapes = bodies
            .iter()
            .enumerate()
            .map(|(k, body)| {
                if !body.shapes.is_empty() {
                    return body.shapes.clone();
                }
                let end = if k < n {
                    origins[k].translation.vector
                } else if description.end_effector_body == k {
                    ee.translation.vector
                } else {
                    Vec3::zeros()
                };
                vec![Shape::Capsule { a: Vec3::zeros(), b: end, radius }]
            })
            .collect();
        // The reach: the joint offsets from joint 1 to the end-effector, an upper bound of its distance.
        let ee_body = description.end_effector_body.max(1);
        let offsets: Real = (1..ee_body).map(|k| origins[k].translation.vector.norm()).sum::<Real>()
            + if description.end_effector_body >= 1 { ee.translation.vector.norm() } else { 0.0 };
        let reach = if description.settings.reach > 0.0 {
            description.settings.reach
        } else if offsets > 0.0 {
            offsets
        } else {
            1.0
        };
        let id = NEXT_SPATIAL_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if let Some(q) = &description.settings.q_m0_deg {
            let within = q
                .iter()
                .zip(q_min.iter().zip(q_max.iter()))
                .all(|(v, (lo, hi))| v.is_finite() && (*lo..=*hi).contains(&v.to_radians()));
            if q.len() != n || !within {
                return Err(invalid(
                    "settings",
                    "q_m0_deg",
                    format!("{q:?} must be {n} finite angles in degrees within the joint limits"),
                ));
            }
        }
        Ok(Self { description, origins, axes, q_min, q_max, inertials, shapes, total_mass, reach, id })
    }

    /// Loads a URDF file with its settings file beside it and builds the model (see [`urdf::load_urdf`]).
    ///
    /// # Errors
    /// As [`urdf::load_urdf`] and [`SpatialRobot::new`].
    pub fn from_urdf(path: &std::path::Path, ee_link: Option<&str>) -> Result<Self> {
        Self::new(urdf::load_urdf(path, ee_link)?)
    }

    pub(crate) fn id(&self) -> u64 {
        self.id
    }

    /// The description the model was built from.
    pub fn description(&self) -> &SpatialDescription {
        &self.description
    }

    /// The number of joints `n`.
    pub fn joints(&self) -> usize {
        self.origins.len()
    }

    /// The number of bodies, `n + 1` (the base first).
    pub fn bodies(&self) -> usize {
        self.origins.len() + 1
    }

    /// Redundant degrees of freedom for the 6-D pose task, `n - 6` (negative: the task is over-determined).
    pub fn redundancy(&self) -> isize {
        self.joints() as isize - 6
    }

    /// Lower joint limits, rad (`-inf` for a continuous joint).
    pub fn q_min(&self) -> &JointVector {
        &self.q_min
    }

    /// Upper joint limits, rad (`+inf` for a continuous joint).
    pub fn q_max(&self) -> &JointVector {
        &self.q_max
    }

    /// The total mass, kg.
    pub fn total_mass(&self) -> Real {
        self.total_mass
    }

    /// The reach `L` (m) that scales the angular rows of `J*` for its rank decision
    /// ([`super::description::SpatialSettings::reach`]).
    pub fn reach(&self) -> Real {
        self.reach
    }

    /// The collision shapes of body `k` (0 the base), in its frame, defaults filled in.
    pub fn shapes(&self, k: usize) -> &[Shape] {
        &self.shapes[k]
    }

    /// The mass properties of body `k` (0 the base), in its frame.
    pub fn inertial(&self, k: usize) -> &SpatialInertial {
        &self.inertials[k]
    }

    /// The joint frame of joint `j` (1-based) at `q = 0`, in its parent body's frame.
    pub fn joint_origin(&self, j: usize) -> &Iso3 {
        &self.origins[j - 1]
    }

    /// The unit axis of joint `j` (1-based), in its joint frame.
    pub fn joint_axis(&self, j: usize) -> &Vec3 {
        self.axes[j - 1].as_ref()
    }

    /// Whether every joint is within its limits.
    pub fn within_limits(&self, q: &JointVector) -> bool {
        q.iter().zip(self.q_min.iter().zip(self.q_max.iter())).all(|(q, (lo, hi))| (*lo..=*hi).contains(q))
    }

    /// Checks a state's dimensions and finiteness.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] or [`Error::NonFinite`] naming the part.
    pub fn check_state(&self, state: &SpatialState) -> Result<()> {
        check_len("joint angles", self.joints(), state.q.len())?;
        check_finite("joint angles", state.q.as_slice())?;
        check_finite("base position", state.base.translation.vector.as_slice())?;
        check_finite("base orientation", state.base.rotation.coords.as_slice())?;
        let norm = state.base.rotation.coords.norm();
        if (norm - 1.0).abs() > 1e-6 {
            return Err(Error::InvalidParameter {
                field: "base orientation".into(),
                value: norm,
                reason: "the quaternion must have unit norm",
            });
        }
        Ok(())
    }

    /// Forward kinematics of `state` into `frames`.
    ///
    /// # Errors
    /// As [`SpatialRobot::check_state`], and [`Error::DimensionMismatch`] for frames of another robot.
    pub fn update_frames(&self, state: &SpatialState, frames: &mut SpatialFrames) -> Result<()> {
        self.check_state(state)?;
        check_len("frames", self.bodies(), frames.body.len())?;
        self.update_frames_unchecked(&state.base, state.q.as_slice(), frames);
        Ok(())
    }

    /// Forward kinematics of `state`, allocating the frames.
    ///
    /// # Errors
    /// As [`SpatialRobot::check_state`].
    pub fn frames(&self, state: &SpatialState) -> Result<SpatialFrames> {
        let mut frames = SpatialFrames::new(self);
        self.update_frames(state, &mut frames)?;
        Ok(frames)
    }

    pub(crate) fn update_frames_unchecked(&self, base: &Iso3, q: &[Real], frames: &mut SpatialFrames) {
        frames.body[0] = *base;
        for j in 0..self.joints() {
            let joint = frames.body[j] * self.origins[j];
            frames.joint_origin[j] = joint.translation.vector;
            frames.joint_axis[j] = joint.rotation * self.axes[j].as_ref();
            frames.body[j + 1] = joint * Quat::from_axis_angle(&self.axes[j], q[j]);
        }
        let mut first_moment = Vec3::zeros();
        for (k, body) in self.inertials.iter().enumerate() {
            let pose = &frames.body[k];
            frames.centroid[k] = pose.transform_point(&body.centroid.into()).coords;
            let r = pose.rotation.to_rotation_matrix();
            frames.inertia[k] = r.matrix() * body.inertia * r.matrix().transpose();
            first_moment += frames.centroid[k] * body.mass;
        }
        frames.center_of_mass = first_moment / self.total_mass;
        frames.end_effector = frames.body[self.description.end_effector_body] * self.description.end_effector;
    }

    /// The linear velocity of a world point `point` rigid on body `k`, and that body's angular velocity,
    /// for a base twist (`v_b` of the base frame origin, `omega_b`) and joint rates: the first
    /// formulation of every velocity in this module, written out joint by joint.
    pub fn point_velocity(
        &self,
        frames: &SpatialFrames,
        k: usize,
        point: &Vec3,
        v_b: &Vec3,
        omega_b: &Vec3,
        qdot: &[Real],
    ) -> (Vec3, Vec3) {
        let mut v = v_b + omega_b.cross(&(point - frames.base_position()));
        let mut w = *omega_b;
        for j in 0..k {
            let z = frames.joint_axis[j] * qdot[j];
            v += z.cross(&(point - frames.joint_origin[j]));
            w += z;
        }
        (v, w)
    }

    /// Linear momentum and angular momentum about the centre of mass (kg m/s, kg m^2/s) for a base
    /// twist (`v_b` of the base frame origin and `omega_b`, world axes) and joint rates.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] or [`Error::NonFinite`] for bad rates.
    pub fn momentum(
        &self,
        frames: &SpatialFrames,
        v_b: &Vec3,
        omega_b: &Vec3,
        qdot: &JointVector,
    ) -> Result<(Vec3, Vec3)> {
        check_len("joint rates", self.joints(), qdot.len())?;
        check_finite("joint rates", qdot.as_slice())?;
        let (mut p, mut l) = (Vec3::zeros(), Vec3::zeros());
        for (k, body) in self.inertials.iter().enumerate() {
            let (v, w) = self.point_velocity(frames, k, &frames.centroid[k], v_b, omega_b, qdot.as_slice());
            p += v * body.mass;
            l += (frames.centroid[k] - frames.center_of_mass).cross(&(v * body.mass)) + frames.inertia[k] * w;
        }
        Ok((p, l))
    }

    /// The kinetic energy (J) for a base twist and joint rates.
    ///
    /// # Errors
    /// As [`SpatialRobot::momentum`].
    pub fn kinetic_energy(
        &self,
        frames: &SpatialFrames,
        v_b: &Vec3,
        omega_b: &Vec3,
        qdot: &JointVector,
    ) -> Result<Real> {
        check_len("joint rates", self.joints(), qdot.len())?;
        check_finite("joint rates", qdot.as_slice())?;
        let mut t = 0.0;
        for (k, body) in self.inertials.iter().enumerate() {
            let (v, w) = self.point_velocity(frames, k, &frames.centroid[k], v_b, omega_b, qdot.as_slice());
            t += 0.5 * (body.mass * v.norm_squared() + w.dot(&(frames.inertia[k] * w)));
        }
        Ok(t)
    }
}
