//! The validated robot model, its state and forward kinematics.

use serde::{Deserialize, Serialize};

use crate::description::RobotDescription;
use crate::error::{Error, Result, check_finite, check_len};
use crate::math::{BasePose, JointVector, Real, Vec2, cross, direction, perp, rotate_by};

pub use crate::description::MAX_JOINTS;

/// Which rigid body a point, a centroid or a component belongs to.
///
/// The payload is rigid on the last link, so a point on it belongs to `Link(n)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum BodyId {
    /// The free-floating base.
    Base,
    /// Link `i`, 1-based as in the paper (driven by joint `i`).
    Link(usize),
}

impl BodyId {
    /// The number of joints whose motion moves this body: 0 for the base, `i` for link `i`.
    pub fn moving_joints(self) -> usize {
        match self {
            BodyId::Base => 0,
            BodyId::Link(i) => i,
        }
    }

    /// The component index of SPEC section 4: 0 for the base, `i` for link `i`.
    pub fn component(self) -> usize {
        self.moving_joints()
    }

    /// The body of component `i` (0 = base, `i` = link `i`).
    pub fn from_component(i: usize) -> Self {
        if i == 0 { BodyId::Base } else { BodyId::Link(i) }
    }
}

/// One rigid body of the model, with its mass properties in SI units and radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Body {
    pub(crate) id: BodyId,
    /// True for the payload, whose frame is the end-effector frame rather than link n's joint frame.
    pub(crate) at_end_effector: bool,
    pub(crate) mass: Real,
    pub(crate) centroid: Vec2,
    pub(crate) inertia: Real,
}

/// The state of a free-floating robot: base pose and joint angles.
///
/// The base pose is `[x_b, y_b, theta_b]` of the base frame in the world (m, m, rad); `q` holds the joint
/// angles (rad). Velocities are not part of the state: with zero momentum the base velocity follows from
/// the joint rates (Eq. (2) of the paper).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotState {
    /// Base pose `[x_b, y_b, theta_b]`, m and rad.
    pub base: BasePose,
    /// Joint angles, rad.
    pub q: JointVector,
}

impl RobotState {
    /// A state from a base pose and joint angles.
    pub fn new(base: BasePose, q: JointVector) -> Self {
        Self { base, q }
    }

    /// A state with joint angles given in degrees, as the paper writes them.
    pub fn from_degrees(base: BasePose, q_deg: &[f64]) -> Self {
        Self { base, q: JointVector::from_iterator(q_deg.len(), q_deg.iter().map(|d| d.to_radians())) }
    }
}

/// Forward kinematics of every frame and body centroid, in the world frame.
///
/// Allocated once per robot with [`Frames::new`] and refilled in place by [`FreeFloatingRobot::update_frames`].
#[derive(Debug, Clone, PartialEq)]
pub struct Frames {
    /// The base pose the frames were computed for.
    pub base: BasePose,
    /// Origin of frame 0 (the mount), m.
    pub frame0: Vec2,
    /// Origin of frame `i` (joint `i`) at index `i - 1`, m.
    pub joint_origin: Vec<Vec2>,
    /// Absolute angle of frame `i` (link `i`) at index `i - 1`, rad.
    pub link_angle: Vec<Real>,
    /// The unit x axis of frame `i`, `[cos, sin]` of `link_angle[i - 1]`, at index `i - 1`.
    pub link_direction: Vec<Vec2>,
    /// The unit x axis of the base frame, `[cos, sin]` of the base angle.
    pub base_direction: Vec2,
    /// The end-effector point (origin of frame e), m.
    pub end_effector: Vec2,
    /// Centroid of every body, in the robot's body order (base, links 1..n, payload if any), m.
    pub centroid: Vec<Vec2>,
    /// The system centre of mass, m.
    pub center_of_mass: Vec2,
}

impl Frames {
    /// Buffers sized for `robot`, filled for a zero state.
    pub fn new(robot: &FreeFloatingRobot) -> Self {
        let mut frames = Self {
            base: BasePose::zeros(),
            frame0: Vec2::zeros(),
            joint_origin: vec![Vec2::zeros(); robot.joints()],
            link_angle: vec![0.0; robot.joints()],
            link_direction: vec![Vec2::new(1.0, 0.0); robot.joints()],
            base_direction: Vec2::new(1.0, 0.0),
            end_effector: Vec2::zeros(),
            centroid: vec![Vec2::zeros(); robot.bodies.len()],
            center_of_mass: Vec2::zeros(),
        };
        robot.update_frames_unchecked(&BasePose::zeros(), robot.q_min.as_slice(), &mut frames);
        frames
    }

    /// The base position `[x_b, y_b]`, m.
    pub fn base_position(&self) -> Vec2 {
        Vec2::new(self.base.x, self.base.y)
    }

    /// The end points of link `i` (1-based): from the origin of frame `i` to that of frame `i + 1`
    /// (the end-effector point for the last link), m.
    pub fn link_segment(&self, i: usize) -> (Vec2, Vec2) {
        let a = self.joint_origin[i - 1];
        let b = self.joint_origin.get(i).copied().unwrap_or(self.end_effector);
        (a, b)
    }

    /// The origin of the rotation axis of joint `j` (1-based), m.
    pub fn joint(&self, j: usize) -> Vec2 {
        self.joint_origin[j - 1]
    }

    /// The world position of a point given in a body's frame: the base frame for the base, frame `i`
    /// for link `i`.
    pub fn point_on(&self, body: BodyId, local: Vec2) -> Vec2 {
        match body {
            BodyId::Base => self.base_position() + rotate_by(self.base_direction, local),
            BodyId::Link(i) => self.joint_origin[i - 1] + rotate_by(self.link_direction[i - 1], local),
        }
    }
}

/// A validated free-floating planar robot: a base carrying a serial chain of revolute joints.
///
/// Built from a [`RobotDescription`] by [`FreeFloatingRobot::new`]; all derived quantities are in SI
/// units and radians.
#[derive(Debug, Clone)]
pub struct FreeFloatingRobot {
    description: RobotDescription,
    mount_a: Real,
    mount_theta: Real,
    joint_a: Vec<Real>,
    joint_offset: Vec<Real>,
    pub(crate) q_min: JointVector,
    pub(crate) q_max: JointVector,
    ee_a: Real,
    pub(crate) bodies: Vec<Body>,
    total_mass: Real,
    /// Unique per model built by [`FreeFloatingRobot::new`] (a clone, identical, shares it): what the
    /// propagator's kinematics cache is keyed on with the state.
    id: u64,
}

static NEXT_ROBOT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

impl FreeFloatingRobot {
    /// The model's identity (see the field): equal for clones, distinct between models built apart.
    pub(crate) fn id(&self) -> u64 {
        self.id
    }

    /// Validates `description` and builds the model.
    ///
    /// # Errors
    /// The errors of [`RobotDescription::validate`].
    pub fn new(description: RobotDescription) -> Result<Self> {
        description.validate()?;
        let n = description.joints.len();
        let to_vec = |v: [f64; 2]| Vec2::new(v[0], v[1]);
        let mut bodies = Vec::with_capacity(n + 2);
        bodies.push(Body {
            id: BodyId::Base,
            at_end_effector: false,
            mass: description.base.mass,
            centroid: to_vec(description.base.centroid),
            inertia: description.base.inertia,
        });
        for (i, joint) in description.joints.iter().enumerate() {
            bodies.push(Body {
                id: BodyId::Link(i + 1),
                at_end_effector: false,
                mass: joint.link.mass,
                centroid: to_vec(joint.link.centroid),
                inertia: joint.link.inertia,
            });
        }
        if let Some(p) = &description.payload {
            bodies.push(Body {
                id: BodyId::Link(n),
                at_end_effector: true,
                mass: p.mass,
                centroid: to_vec(p.centroid),
                inertia: p.inertia,
            });
        }
        let total_mass = bodies.iter().map(|b| b.mass).sum();
        Ok(Self {
            mount_a: description.mount.a,
            mount_theta: description.mount.theta_deg.to_radians(),
            joint_a: description.joints.iter().map(|j| j.a).collect(),
            joint_offset: description.joints.iter().map(|j| j.theta_offset_deg.to_radians()).collect(),
            q_min: JointVector::from_iterator(n, description.joints.iter().map(|j| j.min_deg.to_radians())),
            q_max: JointVector::from_iterator(n, description.joints.iter().map(|j| j.max_deg.to_radians())),
            ee_a: description.end_effector.a,
            bodies,
            total_mass,
            id: NEXT_ROBOT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
            description,
        })
    }

    /// The description the model was built from.
    pub fn description(&self) -> &RobotDescription {
        &self.description
    }

    /// The number of joints n.
    pub fn joints(&self) -> usize {
        self.joint_a.len()
    }

    /// The number of redundant degrees of freedom for the 2-D end-effector position task: `n - 2` (or 0).
    pub fn redundancy(&self) -> usize {
        self.joints().saturating_sub(2)
    }

    /// Lower joint limits, rad.
    pub fn q_min(&self) -> &JointVector {
        &self.q_min
    }

    /// Upper joint limits, rad.
    pub fn q_max(&self) -> &JointVector {
        &self.q_max
    }

    /// The total mass of the system, kg.
    pub fn total_mass(&self) -> Real {
        self.total_mass
    }

    /// The length of link `i` (1-based), m.
    pub fn link_length(&self, i: usize) -> Real {
        self.joint_a.get(i).copied().unwrap_or(self.ee_a)
    }

    /// Whether every joint angle of `q` lies within its limits (inclusive).
    pub fn within_limits(&self, q: &JointVector) -> bool {
        q.iter().zip(self.q_min.iter().zip(self.q_max.iter())).all(|(q, (lo, hi))| *lo <= *q && *q <= *hi)
    }

    /// Checks that `state` has n joint angles and only finite numbers.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] or [`Error::NonFinite`].
    pub fn check_state(&self, state: &RobotState) -> Result<()> {
        check_len("q", self.joints(), state.q.len())?;
        check_finite("base pose", state.base.as_slice())?;
        check_finite("q", state.q.as_slice())
    }

    /// Checks that `q` is a finite joint vector of length n and within the joint limits.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`], [`Error::NonFinite`], or [`Error::InvalidParameter`] naming the
    /// joint outside its limits.
    pub fn check_configuration(&self, q: &JointVector) -> Result<()> {
        check_len("q", self.joints(), q.len())?;
        check_finite("q", q.as_slice())?;
        for j in 0..self.joints() {
            if q[j] < self.q_min[j] || q[j] > self.q_max[j] {
                return Err(Error::InvalidParameter {
                    field: format!("q[{j}]"),
                    value: q[j],
                    reason: "is outside the joint limits",
                });
            }
        }
        Ok(())
    }

    /// Forward kinematics of every frame and centroid for `state`, written into `frames`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] or [`Error::NonFinite`] for a bad state.
    pub fn update_frames(&self, state: &RobotState, frames: &mut Frames) -> Result<()> {
        self.check_state(state)?;
        self.update_frames_unchecked(&state.base, state.q.as_slice(), frames);
        Ok(())
    }

    /// Forward kinematics without input checks (the caller guarantees lengths and finiteness).
    pub(crate) fn update_frames_unchecked(&self, base: &BasePose, q: &[Real], frames: &mut Frames) {
        let rb = Vec2::new(base.x, base.y);
        let theta_b = base.z;
        frames.base = *base;
        // Each angle's sine and cosine are taken once and kept in the frames.
        frames.base_direction = direction(theta_b);
        frames.frame0 = rb + self.mount_a * frames.base_direction;
        let mut angle = theta_b + self.mount_theta;
        let mut origin = frames.frame0;
        let mut previous = direction(angle);
        for i in 0..self.joints() {
            // Modified D-H: translate a_{i-1} along the previous x axis, then rotate by theta_i.
            origin += self.joint_a[i] * previous;
            angle += q[i] + self.joint_offset[i];
            previous = direction(angle);
            frames.joint_origin[i] = origin;
            frames.link_angle[i] = angle;
            frames.link_direction[i] = previous;
        }
        frames.end_effector = origin + self.ee_a * previous;
        let mut weighted = Vec2::zeros();
        for (k, body) in self.bodies.iter().enumerate() {
            let c = if body.at_end_effector {
                frames.end_effector + rotate_by(previous, body.centroid)
            } else {
                frames.point_on(body.id, body.centroid)
            };
            frames.centroid[k] = c;
            weighted += body.mass * c;
        }
        frames.center_of_mass = weighted / self.total_mass;
    }

    /// Forward kinematics into freshly allocated frames (convenience for one-off queries).
    ///
    /// # Errors
    /// As [`FreeFloatingRobot::update_frames`].
    pub fn frames(&self, state: &RobotState) -> Result<Frames> {
        let mut frames = Frames::new(self);
        self.update_frames(state, &mut frames)?;
        Ok(frames)
    }

    /// The velocity column of generalized coordinate `c` (0..3 base x, y, theta; 3.. joints) at a point
    /// `p` moved by the first `moving` joints: `d p / d nu_c`.
    #[inline]
    pub(crate) fn point_column(frames: &Frames, p: Vec2, moving: usize, c: usize) -> Vec2 {
        match c {
            0 => Vec2::new(1.0, 0.0),
            1 => Vec2::new(0.0, 1.0),
            2 => perp(p - frames.base_position()),
            _ => {
                let j = c - 3;
                if j < moving { perp(p - frames.joint_origin[j]) } else { Vec2::zeros() }
            }
        }
    }

    /// Centroid velocity (m/s) and angular velocity (rad/s) of body `k`, summed along the chain.
    fn body_velocity(
        frames: &Frames,
        k: usize,
        body: &Body,
        base_velocity: &BasePose,
        qdot: &JointVector,
    ) -> (Vec2, Real) {
        let r = frames.centroid[k];
        let mut v = Vec2::new(base_velocity.x, base_velocity.y) + base_velocity.z * perp(r - frames.base_position());
        let mut omega = base_velocity.z;
        for j in 0..body.id.moving_joints() {
            v += qdot[j] * perp(r - frames.joint_origin[j]);
            omega += qdot[j];
        }
        (v, omega)
    }

    /// Linear momentum (kg m/s) and angular momentum about the system centre of mass (kg m^2/s) of the
    /// whole system for base velocity `base_velocity` and joint rates `qdot`, summed body by body:
    /// `P = sum m_k v_k`, `L = sum m_k (r_k - r_g) x v_k + I_k omega_k`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] or [`Error::NonFinite`].
    pub fn momentum(&self, frames: &Frames, base_velocity: &BasePose, qdot: &JointVector) -> Result<(Vec2, Real)> {
        check_len("qdot", self.joints(), qdot.len())?;
        check_finite("qdot", qdot.as_slice())?;
        check_finite("base velocity", base_velocity.as_slice())?;
        let mut p = Vec2::zeros();
        let mut l = 0.0;
        for (k, body) in self.bodies.iter().enumerate() {
            let (v, omega) = Self::body_velocity(frames, k, body, base_velocity, qdot);
            p += body.mass * v;
            l += body.mass * cross(frames.centroid[k] - frames.center_of_mass, v) + body.inertia * omega;
        }
        Ok((p, l))
    }

    /// The kinetic energy `T = 1/2 sum (m_k |v_k|^2 + I_k omega_k^2)`, J.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] or [`Error::NonFinite`].
    pub fn kinetic_energy(&self, frames: &Frames, base_velocity: &BasePose, qdot: &JointVector) -> Result<Real> {
        check_len("qdot", self.joints(), qdot.len())?;
        check_finite("qdot", qdot.as_slice())?;
        check_finite("base velocity", base_velocity.as_slice())?;
        let mut t = 0.0;
        for (k, body) in self.bodies.iter().enumerate() {
            let (v, omega) = Self::body_velocity(frames, k, body, base_velocity, qdot);
            t += 0.5 * (body.mass * v.norm_squared() + body.inertia * omega * omega);
        }
        Ok(t)
    }
}
