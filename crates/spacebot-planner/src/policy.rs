//! The `NullSpacePolicy` seam: an observation in, a null-space velocity `phi_dot` out. No tensor types.

use spacebot_dyn::math::{JointVector, Matrix2xN, Real};
use spacebot_dyn::{BodyId, FreeFloatingRobot, GeneralizedJacobian, RobotState};
use spacebot_geom::{Clearances, Obstacle};

use crate::error::Result;

/// Everything a null-space method may look at in one control step.
///
/// The learned policy reads the state of Eq. (13) ([`Observation::write_state`]); a classical method such
/// as GPM also reads the robot, its state, the generalized Jacobian at that state and the closest points.
pub struct Observation<'a> {
    /// Time since the start of the scenario, s.
    pub time: Real,
    /// The robot model.
    pub robot: &'a FreeFloatingRobot,
    /// Base pose and joint angles.
    pub state: &'a RobotState,
    /// The last joint-rate command (rad/s): the `q_m_dot` of Eq. (13).
    pub qdot: &'a JointVector,
    /// Distances of every component to its nearest obstacle, with closest points and `p_i`.
    pub clearances: &'a Clearances,
    /// The obstacles at this time.
    pub obstacles: &'a [Obstacle],
    /// `J_bm`, `J_f`, `N_f` and friends at `state`.
    pub jacobian: &'a GeneralizedJacobian,
    /// The bound of every component of `phi_dot`, rad/s.
    pub phi_max: Real,
    /// The safe distance `d_s`, m.
    pub safe_distance: Real,
}

impl Observation<'_> {
    /// The length of the state of Eq. (13) for this robot: `n + n + 2 (n + 1)` (14 for 3 joints).
    pub fn state_len(&self) -> usize {
        StateKind::Paper.len(self.robot.joints())
    }

    /// Writes the state of Eq. (13), `[q_m, q_m_dot, p_0, ..., p_n]` (rad, rad/s, m), into `out`.
    ///
    /// # Errors
    /// [`crate::Error::Geom`] if `out` does not have [`Observation::state_len`] entries.
    pub fn write_state(&self, out: &mut [Real]) -> Result<()> {
        let n = self.robot.joints();
        if out.len() != self.state_len() {
            return Err(spacebot_geom::Error::DimensionMismatch { expected: self.state_len(), got: out.len() }.into());
        }
        out[..n].copy_from_slice(self.state.q.as_slice());
        out[n..2 * n].copy_from_slice(self.qdot.as_slice());
        self.clearances.write_p(&mut out[2 * n..])?;
        Ok(())
    }
}

/// Which state a learned policy sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StateKind {
    /// The paper's state of Eq. (13): `[q_m, q_m_dot, p_0, ..., p_n]`, `4n + 2` numbers.
    #[default]
    Paper,
    /// Eq. (13) followed by, for every component `i = 0..n`, the null-space projection `N_f grad_q d_i`
    /// of the gradient of its clearance (through the generalized Jacobian of its closest point, base
    /// coupling included; zero with no obstacle), n numbers each, m/rad: `4n + 2 + n (n + 1)` numbers
    /// (26 for 3 joints). `phi_dot . N_f grad_q d_i` is the rate at which `phi_dot` changes clearance `i`,
    /// so the policy need not learn the kinematics to know which way is away from an obstacle.
    NullSpaceGradients,
    /// Eq. (13) followed by, for every component `i = 0..n`, the rate `n . grad_q d_i` (m/rad) at which its
    /// clearance changes along the unit null vector `n` of `J_f` (signed so that `det([J_f; n^T]) > 0`;
    /// zero with no obstacle): `4n + 2 + n + 1` numbers (18 for 3 joints). One redundant joint only; the
    /// natural state for [`ActionKind::NullSpeed`].
    NullSpaceRates,
    /// [`StateKind::NullSpaceRates`] followed by, for every component `i = 0..n`, its margin to the safe
    /// distance in units of it, `(||p_i|| - d_s) / d_s` (`p_i` saturated at the sensing range, so the
    /// margin is at most `range / d_s - 1`; `-1` on contact): `4n + 2 + 2 (n + 1)` numbers (22 for 3
    /// joints). The clearances are in Eq. (13) only as the norms of the `p_i`; with the margins and the
    /// rates side by side, how far a motion along the curve is from success is one division away.
    NullSpaceMargins,
    /// [`StateKind::NullSpaceMargins`] with the `q_m_dot` slot reduced to its task part,
    /// `q_m_dot - n (n . q_m_dot)`: the null-space part of the last command (the policy's own last null
    /// speed) is left out, so the state says nothing about how fast the arm was moving along the curve
    /// (22 numbers for 3 joints). The simulator is kinematic at the velocity level, so that part does not
    /// change what any action does next; a policy that cannot read it cannot learn to hold a speed of 0
    /// because it held it before.
    NullSpaceMarginsTask,
}

impl StateKind {
    /// Every kind, in a fixed order.
    pub const ALL: [Self; 5] = [
        Self::Paper,
        Self::NullSpaceGradients,
        Self::NullSpaceRates,
        Self::NullSpaceMargins,
        Self::NullSpaceMarginsTask,
    ];

    /// The name in configuration files and reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::NullSpaceGradients => "null-space-gradients",
            Self::NullSpaceRates => "null-space-rates",
            Self::NullSpaceMargins => "null-space-margins",
            Self::NullSpaceMarginsTask => "null-space-margins-task",
        }
    }

    /// The kind of a name.
    ///
    /// # Errors
    /// [`crate::Error::InvalidScenario`] naming the known kinds.
    pub fn from_name(name: &str) -> Result<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name).ok_or_else(|| crate::Error::InvalidScenario {
            message: format!(
                "unknown state kind `{name}` (known: paper, null-space-gradients, null-space-rates, \
                 null-space-margins, null-space-margins-task)"
            ),
        })
    }

    /// The state length for a robot with `joints` joints.
    pub fn len(self, joints: usize) -> usize {
        let paper = 2 * joints + 2 * (joints + 1);
        match self {
            Self::Paper => paper,
            Self::NullSpaceGradients => paper + joints * (joints + 1),
            Self::NullSpaceRates => paper + joints + 1,
            Self::NullSpaceMargins | Self::NullSpaceMarginsTask => paper + 2 * (joints + 1),
        }
    }
}

/// Writes the state of a [`StateKind`], allocation-free after construction.
#[derive(Debug, Clone)]
pub struct StateWriter {
    kind: StateKind,
    point_jacobian: Matrix2xN,
    gradient: JointVector,
    projected: JointVector,
}

impl StateWriter {
    /// A writer for `kind` and a robot with `joints` joints.
    pub fn new(kind: StateKind, joints: usize) -> Self {
        Self {
            kind,
            point_jacobian: Matrix2xN::zeros(joints),
            gradient: JointVector::zeros(joints),
            projected: JointVector::zeros(joints),
        }
    }

    /// The kind.
    pub fn kind(&self) -> StateKind {
        self.kind
    }

    /// The state length.
    pub fn len(&self) -> usize {
        self.kind.len(self.gradient.len())
    }

    /// Always false: a state has at least the joint angles.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Writes the state of `observation` into `out`.
    ///
    /// # Errors
    /// [`crate::Error::Geom`] if `out` does not have [`StateWriter::len`] entries or the robot has another
    /// number of joints; the Jacobian's errors.
    pub fn write(&mut self, observation: &Observation<'_>, out: &mut [Real]) -> Result<()> {
        let n = self.gradient.len();
        if observation.robot.joints() != n || out.len() != self.len() {
            return Err(spacebot_geom::Error::DimensionMismatch { expected: self.len(), got: out.len() }.into());
        }
        let paper = observation.state_len();
        observation.write_state(&mut out[..paper])?;
        if self.kind == StateKind::Paper {
            return Ok(());
        }
        let margins = matches!(self.kind, StateKind::NullSpaceMargins | StateKind::NullSpaceMarginsTask);
        let null = match self.kind {
            StateKind::NullSpaceRates | StateKind::NullSpaceMargins | StateKind::NullSpaceMarginsTask => {
                Some(observation.jacobian.null_vector()?)
            }
            _ => None,
        };
        if let (StateKind::NullSpaceMarginsTask, Some(v)) = (self.kind, &null) {
            let along: Real = (0..n).map(|j| v[j] * out[n + j]).sum();
            for j in 0..n {
                out[n + j] -= along * v[j];
            }
        }
        let width = if null.is_some() { 1 } else { n };
        let projector = observation.jacobian.null_projector();
        for (i, c) in observation.clearances.components().iter().enumerate() {
            let slot = &mut out[paper + i * width..paper + (i + 1) * width];
            if c.nearest.is_none() {
                slot.fill(0.0);
                continue;
            }
            observation.jacobian.point_jacobian(BodyId::from_component(i), c.robot_point, &mut self.point_jacobian)?;
            // grad_q d_i = -J_p^T u_i (the envelope theorem, see spacebot-bench's GPM).
            self.gradient.gemv_tr(-1.0, &self.point_jacobian, &c.direction, 0.0);
            match &null {
                Some(v) => slot[0] = (0..n).map(|j| v[j] * self.gradient[j]).sum(),
                None => {
                    self.projected.gemv(1.0, projector, &self.gradient, 0.0);
                    slot.copy_from_slice(self.projected.as_slice());
                }
            }
        }
        if margins {
            let d_s = observation.safe_distance;
            if !(d_s.is_finite() && d_s > 0.0) {
                return Err(spacebot_geom::Error::InvalidConfig {
                    field: "safe_distance",
                    value: d_s,
                    reason: "must be finite and > 0",
                }
                .into());
            }
            let margins = paper + n + 1;
            for (i, c) in observation.clearances.components().iter().enumerate() {
                out[margins + i] = (c.p.norm() - d_s) / d_s;
            }
        }
        Ok(())
    }
}

/// What a learned policy's action means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionKind {
    /// The paper's Eq. (7): `a` in `[-1, 1]^n`, `phi_dot = phi_max a`, projected by `N_f`.
    #[default]
    Joint,
    /// One number `s` in `[-1, 1]`: `phi_dot = phi_max s n / ||n||_inf` with `n` the unit null vector of
    /// `J_f` (one redundant joint only). The fastest motion along the self-motion curve allowed by the
    /// bounds, in the direction and at the fraction `s` the policy chooses; `N_f phi_dot = phi_dot`. A
    /// subset of the paper's actions: the ones that do not waste speed outside the null space.
    NullSpeed,
}

impl ActionKind {
    /// Every kind, in a fixed order.
    pub const ALL: [Self; 2] = [Self::Joint, Self::NullSpeed];

    /// The name in configuration files and reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Joint => "joint",
            Self::NullSpeed => "null-speed",
        }
    }

    /// The kind of a name.
    ///
    /// # Errors
    /// [`crate::Error::InvalidScenario`] naming the known kinds.
    pub fn from_name(name: &str) -> Result<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name).ok_or_else(|| crate::Error::InvalidScenario {
            message: format!("unknown action kind `{name}` (known: joint, null-speed)"),
        })
    }

    /// The action length for a robot with `joints` joints.
    pub fn len(self, joints: usize) -> usize {
        match self {
            Self::Joint => joints,
            Self::NullSpeed => 1,
        }
    }

    /// `phi_dot` (rad/s) for `action` (each entry clipped to `[-1, 1]`) at the state of `jacobian`.
    ///
    /// # Errors
    /// [`crate::Error::Geom`] for a wrong action or `phi_dot` length; for [`ActionKind::NullSpeed`] the
    /// null vector's errors (more than one redundant joint, a singular `J_f`).
    pub fn phi_dot(
        self,
        jacobian: &GeneralizedJacobian,
        action: &[Real],
        phi_max: Real,
        phi_dot: &mut JointVector,
    ) -> Result<()> {
        let n = phi_dot.len();
        if action.len() != self.len(n) {
            return Err(spacebot_geom::Error::DimensionMismatch { expected: self.len(n), got: action.len() }.into());
        }
        match self {
            Self::Joint => {
                for j in 0..n {
                    phi_dot[j] = phi_max * action[j].clamp(-1.0, 1.0);
                }
            }
            Self::NullSpeed => {
                let v = jacobian.null_vector()?;
                if v.len() != n {
                    return Err(spacebot_geom::Error::DimensionMismatch { expected: v.len(), got: n }.into());
                }
                let scale = phi_max * action[0].clamp(-1.0, 1.0) / v.amax();
                for j in 0..n {
                    phi_dot[j] = scale * v[j];
                }
            }
        }
        Ok(())
    }
}

/// A null-space obstacle-avoidance method: the null-space module of the paper's Figure 2.
pub trait NullSpacePolicy {
    /// A short name for reports (`none`, `gpm`, `model:...`).
    fn name(&self) -> &str;

    /// Writes `phi_dot` (rad/s, one entry per joint) for `observation` into `phi_dot`. Implementations
    /// should stay within `observation.phi_max` per component; the simulator clips anyway.
    ///
    /// # Errors
    /// Whatever the method can fail with, as [`crate::Error::Policy`].
    fn act(&mut self, observation: &Observation<'_>, phi_dot: &mut JointVector) -> Result<()>;

    /// Called at the start of every scenario run.
    fn reset(&mut self) {}
}

/// No avoidance: `phi_dot = 0`, so the arm only tracks the end-effector task.
#[derive(Debug, Clone, Copy, Default)]
pub struct ZeroPolicy;

impl NullSpacePolicy for ZeroPolicy {
    fn name(&self) -> &str {
        "none"
    }

    fn act(&mut self, _observation: &Observation<'_>, phi_dot: &mut JointVector) -> Result<()> {
        phi_dot.fill(0.0);
        Ok(())
    }
}
