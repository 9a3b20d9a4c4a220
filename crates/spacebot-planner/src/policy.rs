//! The `NullSpacePolicy` seam: an observation in, a null-space velocity `phi_dot` out. No tensor types.

use spacebot_dyn::PropagationConfig;
use spacebot_dyn::math::{JointVector, Real, Vec2};

use crate::error::Result;
use crate::kind::{Planar, Point, RobotKind};

/// Everything a null-space method may look at in one control step.
///
/// The learned policy reads the state of Eq. (13) ([`Observation::write_state`]); a classical method such
/// as GPM also reads the robot, its state, the generalized Jacobian at that state and the closest points.
pub struct Observation<'a, K: RobotKind = Planar> {
    /// Time since the start of the scenario, s.
    pub time: Real,
    /// The robot model.
    pub robot: &'a K::Robot,
    /// Base pose and joint angles.
    pub state: &'a K::State,
    /// The last joint-rate command (rad/s): the `q_m_dot` of Eq. (13).
    pub qdot: &'a JointVector,
    /// Distances of every component to its nearest obstacle, with closest points and `p_i`.
    pub clearances: &'a K::Clearances,
    /// The obstacles at this time.
    pub obstacles: &'a [K::Obstacle],
    /// `J_bm`, `J_f`, `N_f` and friends at `state`.
    pub jacobian: &'a K::Jacobian,
    /// The bound of every component of `phi_dot`, rad/s.
    pub phi_max: Real,
    /// The safe distance `d_s`, m.
    pub safe_distance: Real,
    /// What the coming control period does with a `phi_dot`: a look-ahead through the model (the
    /// safety shield, a planner) reproduces the simulator's period with it.
    pub step: StepModel<K>,
    /// The scenario being run, the future included (the task's line, every obstacle's motion): what a
    /// clairvoyant planner plans from. A reactive method reads the present only (the fields above, and
    /// the obstacles' present velocities, which [`crate::StateKind::NullSpaceMotion`] takes from here:
    /// `scenario.obstacles[j]` is `obstacles[j]`).
    pub scenario: &'a crate::Scenario<K>,
    /// The tube's radius `delta`, m (0: the null-space regime, where a relaxed command's `v_dev` is
    /// ignored).
    pub tube: Real,
    /// The shift `s` of the reference the closed loop tracks now, m ([`crate::relaxed`]); zero at
    /// `delta = 0`.
    pub shift: K::Point,
    /// The rate `v_dev` the shift moved at over the last control period, m/s (after the simulator's
    /// bound; zero at the start and at `delta = 0`).
    pub v_dev: K::Point,
}

/// The coming control period as the simulator will run it: its length, the integrator and the task
/// part of the command of Eq. (4), held over the period. With the obstacles where they are, a
/// [`spacebot_dyn::Propagator`] of this configuration stepped from the observed state under
/// `Command::NullSpace { x_des, xdot_des, phi_dot }` for `dt` is the simulator's period exactly (for
/// static obstacles; moving ones move during the period).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepModel<K: RobotKind = Planar> {
    /// The control period, s.
    pub dt: Real,
    /// Sub-steps and the drift-correction gain of the propagation.
    pub propagation: PropagationConfig,
    /// The position the closed loop tracks at the start of the period, m: the reference plus the
    /// relaxed regime's shift (the reference itself at `delta = 0`).
    pub x_des: K::Point,
    /// The desired end-effector velocity over the period, m/s.
    pub xdot_des: K::Point,
    /// The reference (the path's point) at the start of the period, m: deviations are measured from it.
    pub reference: K::Point,
    /// The task's orientation at the start of the period (nothing in the plane).
    pub orientation: K::Orientation,
    /// Its angular velocity over the period, world axes, rad/s (zero in the plane, and for a held
    /// orientation).
    pub angular_velocity: spacebot_dyn::math::Vec3,
}

impl<K: RobotKind> StepModel<K> {
    /// The task part of the relaxed command (`phi_dot`, `v_dev`) over this period as the simulator
    /// runs it: the shifted reference moves at `xdot_des + v_dev`.
    pub fn target(&self, v_dev: K::Point) -> crate::kind::Target<K> {
        crate::kind::Target {
            position: self.x_des,
            velocity: self.xdot_des + v_dev,
            orientation: self.orientation,
            angular_velocity: self.angular_velocity,
        }
    }
}

impl StepModel {
    /// The paper's period (0.1 s) and integrator holding the end-effector at `x_des`: the model of an
    /// episode of the test distributions.
    pub fn hold(x_des: Vec2) -> Self {
        Self {
            dt: 0.1,
            propagation: PropagationConfig::default(),
            x_des,
            xdot_des: Vec2::zeros(),
            reference: x_des,
            orientation: (),
            angular_velocity: spacebot_dyn::math::Vec3::zeros(),
        }
    }

    /// The mode-(b) command of the relaxed command (`phi_dot`, `v_dev`) over this period: the shifted
    /// reference moves at `xdot_des + v_dev`. With `v_dev = 0` it is the simulator's null-space period.
    pub fn command<'a>(&self, phi_dot: &'a JointVector, v_dev: Vec2) -> spacebot_dyn::Command<'a> {
        spacebot_dyn::Command::NullSpace { x_des: self.x_des, xdot_des: self.xdot_des + v_dev, phi_dot }
    }
}

/// The length of the state of Eq. (13) for `joints` joints: `n + n + 2 (n + 1)`; the other state kinds
/// ([`crate::StateKind`]) start with it.
pub const fn paper_state_len(joints: usize) -> usize {
    2 * joints + 2 * (joints + 1)
}

impl<K: RobotKind> Observation<'_, K> {
    /// The length of the state of Eq. (13) for this robot: `n + n + D (n + 1)` for a task space of
    /// `D` = 2 or 3 translations (14 for the plane's 3 joints).
    pub fn state_len(&self) -> usize {
        let n = K::joints(self.robot);
        2 * n + K::Point::DIM * (n + 1)
    }

    /// Writes the state of Eq. (13), `[q_m, q_m_dot, p_0, ..., p_n]` (rad, rad/s, m), into `out`.
    ///
    /// # Errors
    /// [`crate::Error::Geom`] if `out` does not have [`Observation::state_len`] entries.
    pub fn write_state(&self, out: &mut [Real]) -> Result<()> {
        let n = K::joints(self.robot);
        if out.len() != self.state_len() {
            return Err(spacebot_geom::Error::DimensionMismatch { expected: self.state_len(), got: out.len() }.into());
        }
        out[..n].copy_from_slice(K::q(self.state).as_slice());
        out[n..2 * n].copy_from_slice(self.qdot.as_slice());
        K::write_p(self.clearances, &mut out[2 * n..])?;
        Ok(())
    }
}

/// A null-space obstacle-avoidance method: the null-space module of the paper's Figure 2.
pub trait NullSpacePolicy<K: RobotKind = Planar> {
    /// A short name for reports (`none`, `gpm`, `model:...`).
    fn name(&self) -> &str;

    /// Writes `phi_dot` (rad/s, one entry per joint) for `observation` into `phi_dot`. Implementations
    /// should stay within `observation.phi_max` per component; the simulator clips anyway.
    ///
    /// # Errors
    /// Whatever the method can fail with, as [`crate::Error::Policy`].
    fn act(&mut self, observation: &Observation<'_, K>, phi_dot: &mut JointVector) -> Result<()>;

    /// The relaxed command (SPEC section 11): `phi_dot` as [`NullSpacePolicy::act`] and the rate
    /// `v_dev` (m/s) of the shift of the reference, which the simulator bounds by
    /// [`crate::relaxed::V_DEV_MAX`] and ignores at `delta = 0`. By default a null-space method's:
    /// `act`, and `v_dev = 0`.
    ///
    /// # Errors
    /// As [`NullSpacePolicy::act`].
    fn act_relaxed(
        &mut self,
        observation: &Observation<'_, K>,
        phi_dot: &mut JointVector,
        v_dev: &mut K::Point,
    ) -> Result<()> {
        *v_dev = K::Point::origin();
        self.act(observation, phi_dot)
    }

    /// What a safety filter did since the last reset (zero for a method that filters nothing).
    fn filter_counts(&self) -> crate::FilterCounts {
        crate::FilterCounts::default()
    }

    /// Called at the start of every scenario run.
    fn reset(&mut self) {}

    /// Control periods each decision is held for (1: a decision every period). A learned policy
    /// trained with an action repeat `k` reports `k`; reports of step time say per what they count.
    fn decision_period(&self) -> usize {
        1
    }
}

/// A boxed policy is a policy (so that copies made by name can run on threads of their own).
impl<K: RobotKind, P: NullSpacePolicy<K> + ?Sized> NullSpacePolicy<K> for Box<P> {
    fn name(&self) -> &str {
        (**self).name()
    }

    fn act(&mut self, observation: &Observation<'_, K>, phi_dot: &mut JointVector) -> Result<()> {
        (**self).act(observation, phi_dot)
    }

    fn act_relaxed(
        &mut self,
        observation: &Observation<'_, K>,
        phi_dot: &mut JointVector,
        v_dev: &mut K::Point,
    ) -> Result<()> {
        (**self).act_relaxed(observation, phi_dot, v_dev)
    }

    fn filter_counts(&self) -> crate::FilterCounts {
        (**self).filter_counts()
    }

    fn reset(&mut self) {
        (**self).reset()
    }

    fn decision_period(&self) -> usize {
        (**self).decision_period()
    }
}

/// No avoidance: `phi_dot = 0`, so the arm only tracks the end-effector task.
#[derive(Debug, Clone, Copy, Default)]
pub struct ZeroPolicy;

impl<K: RobotKind> NullSpacePolicy<K> for ZeroPolicy {
    fn name(&self) -> &str {
        "none"
    }

    fn act(&mut self, _observation: &Observation<'_, K>, phi_dot: &mut JointVector) -> Result<()> {
        phi_dot.fill(0.0);
        Ok(())
    }
}
