//! Propagation of one control period under a joint-velocity command, momentum-conserving.
//!
//! SPEC section 3 defines two modes:
//!
//! * [`Command::JointVelocity`] (mode (a)): a joint-velocity command held over the period.
//! * [`Command::NullSpace`] (mode (b)): the closed loop of the planner. The desired end-effector motion and
//!   the null-space velocity `phi_dot` are held over the period and Eq. (4),
//!   `q_dot = J_f^+ (x_e_dot_des + K_e (x_e_des - x_e)) + N_f phi_dot`, is re-evaluated at every stage of
//!   every integrator sub-step, as a joint servo running faster than the 10 Hz planner would. Within the
//!   period the desired position moves with the held desired velocity: `x_e_des(t0 + s) = x_e_des + s x_e_dot_des`.
//!
//! In both modes the base follows the momentum map `x_b_dot = J_bm q_dot` (Eq. (2)); the state
//! `[x_b, y_b, theta_b, q]` is integrated with classical fourth-order Runge-Kutta over
//! [`PropagationConfig::substeps`] equal sub-steps.
//!
//! Joint limits (SPEC section 3): the task part and the null part of the command are handled separately.
//! When a sub-step would carry a joint past a limit, the null part is scaled down until no joint crosses;
//! a joint that the task part alone would carry past its limit is stopped (its rate is zero for the rest of
//! that sub-step, so it halts within one sub-step's travel of the limit) and the step reports a
//! [`LimitEvent`]. The end-effector then leaves its path, which [`StepReport::end_effector_error`] shows.

use std::ops::ControlFlow;

use crate::description::MAX_JOINTS;
use crate::error::{Error, Result, check_finite, check_len};
use crate::jacobian::GeneralizedJacobian;
use crate::math::{BasePose, JointVector, Matrix3xN, Real, Vec2};
use crate::robot::{Frames, FreeFloatingRobot, RobotState};

/// Settings of the propagation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PropagationConfig {
    /// RK4 sub-steps per control period.
    pub substeps: usize,
    /// The end-effector drift-correction gain `K_e` of Eq. (4), 1/s.
    pub k_e: Real,
}

impl Default for PropagationConfig {
    fn default() -> Self {
        Self { substeps: 4, k_e: 2.0 }
    }
}

/// What is held over one control period.
#[derive(Debug, Clone, Copy)]
pub enum Command<'a> {
    /// Mode (a): joint rates (rad/s) held over the period.
    JointVelocity(&'a JointVector),
    /// Mode (b): Eq. (4) re-evaluated at every sub-step.
    NullSpace {
        /// The desired end-effector position at the start of the period, m.
        x_des: Vec2,
        /// The desired end-effector velocity, held over the period, m/s.
        xdot_des: Vec2,
        /// The null-space velocity `phi_dot`, rad/s.
        phi_dot: &'a JointVector,
    },
}

/// A joint stopped at its limit because the task part of the command alone would have carried it across.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitEvent {
    /// The joint, 1-based.
    pub joint: usize,
    /// Its angle when it was stopped, rad.
    pub value: Real,
    /// Its lower limit, rad.
    pub min: Real,
    /// Its upper limit, rad.
    pub max: Real,
}

/// What happened during one control period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Sub-steps integrated (fewer than configured when the observer stopped the step).
    pub substeps: usize,
    /// Whether the observer stopped the step early.
    pub stopped: bool,
    /// The first joint stopped at a limit by the task part, if any.
    pub limit: Option<LimitEvent>,
    /// The joints stopped at a limit in this period, bit `j - 1` for joint `j`.
    pub limited_joints: u64,
    /// The smallest factor applied to the null part of the command (1 when no limit was near).
    pub null_scale: Real,
    /// Mode (b): distance of the end-effector from the desired position at the end of the period, m.
    pub end_effector_error: Option<Real>,
}

/// One accepted integrator sub-step, shown to the observer of [`Propagator::step`].
#[derive(Debug)]
pub struct SubStep<'a> {
    /// Sub-step index within the period, from 0.
    pub index: usize,
    /// Time since the start of the period at the end of this sub-step, s.
    pub time: Real,
    /// The state at the end of the sub-step.
    pub state: &'a RobotState,
    /// Forward kinematics of that state.
    pub frames: &'a Frames,
}

/// Propagates a robot over control periods; owns every buffer it needs, so a step does not allocate.
pub struct Propagator {
    config: PropagationConfig,
    jacobian: GeneralizedJacobian,
    /// What `jacobian` holds: the state and robot it was evaluated for, and how far.
    evaluated: RobotState,
    evaluated_robot: u64,
    level: Level,
    stage: RobotState,
    start: RobotState,
    k: [(BasePose, JointVector); 4],
    task: JointVector,
    null: JointVector,
    qdot: JointVector,
    start_task: JointVector,
    start_null: JointVector,
    start_j_bm: Matrix3xN,
    command_at_start: JointVector,
}

/// The joint-limit state of one sub-step: the joints stopped and the factor on the null part.
pub(crate) struct Hold {
    pub(crate) mask: u64,
    pub(crate) scale: Real,
}

/// One integration attempt's joints against their limits (SPEC section 3), shared by the planar and
/// the spatial propagators.
pub(crate) struct LimitCheck<'a> {
    /// The joint angles the attempt ended at, and those it started from, rad.
    pub(crate) q_end: &'a [Real],
    pub(crate) q_start: &'a [Real],
    /// The task and null parts of the command at the sub-step's start, rad/s.
    pub(crate) task: &'a [Real],
    pub(crate) null: &'a [Real],
    pub(crate) q_min: &'a [Real],
    pub(crate) q_max: &'a [Real],
}

impl LimitCheck<'_> {
    /// Applies the rule to `hold` after attempt `attempt` of a sub-step of `h` seconds: a joint the task
    /// part alone carries across is stopped and reported, otherwise the null part is scaled down.
    /// Returns whether any joint crossed (and the sub-step must be integrated again).
    pub(crate) fn apply(&self, h: Real, attempt: usize, hold: &mut Hold, report: &mut StepReport) -> bool {
        let n = self.q_end.len();
        let mut crossing = false;
        for j in 0..n {
            let q = self.q_end[j];
            let (lo, hi) = (self.q_min[j], self.q_max[j]);
            if (lo..=hi).contains(&q) || hold.mask & (1 << j) != 0 {
                continue;
            }
            crossing = true;
            let limit = if q > hi { hi } else { lo };
            let q0 = self.q_start[j];
            let task_end = q0 + h * self.task[j];
            let task_alone_crosses = !(lo..=hi).contains(&task_end);
            let null_rate = self.null[j] * hold.scale;
            let last_try = attempt + 1 > 2 * n;
            if task_alone_crosses || null_rate == 0.0 || last_try {
                hold.mask |= 1 << j;
                report.limited_joints |= 1 << j;
                if report.limit.is_none() {
                    report.limit = Some(LimitEvent { joint: j + 1, value: q0, min: lo, max: hi });
                }
            } else {
                // First-order estimate of the null fraction that just reaches the limit, with margin.
                let room = (limit - task_end) / (h * self.null[j]);
                hold.scale = (room.clamp(0.0, 1.0) * 0.9).min(hold.scale * 0.9);
            }
        }
        crossing
    }
}

/// `qdot = mask (task + scale null)`: a command after the joint-limit rule.
pub(crate) fn apply_hold(task: &[Real], null: &[Real], hold: &Hold, qdot: &mut [Real]) {
    for j in 0..task.len() {
        let on = if hold.mask & (1 << j) != 0 { 0.0 } else { 1.0 };
        qdot[j] = on * (task[j] + hold.scale * null[j]);
    }
}

/// How much of the generalized Jacobian is current for the recorded state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Level {
    Stale,
    /// Frames and `J_bm` (mode (a)).
    Coupling,
    /// Frames, `J_bm`, `J_f`, its SVD, the pseudoinverses and `N_f` (mode (b)).
    Full,
}

impl Propagator {
    /// Buffers for `robot`.
    pub fn new(robot: &FreeFloatingRobot, config: PropagationConfig) -> Self {
        let n = robot.joints();
        let zero = || (BasePose::zeros(), JointVector::zeros(n));
        let state = RobotState::new(BasePose::zeros(), JointVector::zeros(n));
        Self {
            config,
            jacobian: GeneralizedJacobian::new(robot),
            evaluated: state.clone(),
            evaluated_robot: 0,
            level: Level::Stale,
            stage: state.clone(),
            start: state,
            k: [zero(), zero(), zero(), zero()],
            task: JointVector::zeros(n),
            null: JointVector::zeros(n),
            qdot: JointVector::zeros(n),
            start_task: JointVector::zeros(n),
            start_null: JointVector::zeros(n),
            start_j_bm: Matrix3xN::zeros(n),
            command_at_start: JointVector::zeros(n),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &PropagationConfig {
        &self.config
    }

    /// The joint-rate command at the start of the last period (rad/s): the state's `q_m_dot` of SPEC section 5.
    pub fn command_at_start(&self) -> &JointVector {
        &self.command_at_start
    }

    /// The generalized-Jacobian workspace. After [`Propagator::step`] it holds the state the step ended
    /// in (in full for mode (b); frames and `J_bm` only for mode (a)), after [`Propagator::evaluate`] the
    /// state given.
    pub fn jacobian(&self) -> &GeneralizedJacobian {
        &self.jacobian
    }

    /// Evaluates the generalized Jacobian in full at `state` (see [`GeneralizedJacobian::update`]) and
    /// keeps it: a following [`Propagator::step`] from the same state reuses it instead of evaluating
    /// it again, and so does a second call here. The result depends only on the robot and the state.
    ///
    /// # Errors
    /// As [`GeneralizedJacobian::update`].
    pub fn evaluate(&mut self, robot: &FreeFloatingRobot, state: &RobotState) -> Result<&GeneralizedJacobian> {
        robot.check_state(state)?;
        self.stage.base = state.base;
        self.stage.q.copy_from(&state.q);
        self.evaluate_stage(robot, Level::Full)?;
        Ok(&self.jacobian)
    }

    /// Brings the Jacobian to `level` at `self.stage`, unless it already is there for this robot.
    fn evaluate_stage(&mut self, robot: &FreeFloatingRobot, level: Level) -> Result<()> {
        let robot_id = robot.id();
        let bits = |a: &[Real], b: &[Real]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
        let same = self.evaluated_robot == robot_id
            && self.level >= level
            && bits(self.evaluated.base.as_slice(), self.stage.base.as_slice())
            && bits(self.evaluated.q.as_slice(), self.stage.q.as_slice());
        if same {
            return Ok(());
        }
        self.level = Level::Stale;
        match level {
            Level::Full => self.jacobian.update_unchecked(robot, &self.stage)?,
            _ => self.jacobian.update_coupling_unchecked(robot, &self.stage),
        }
        self.evaluated.base = self.stage.base;
        self.evaluated.q.copy_from(&self.stage.q);
        self.evaluated_robot = robot_id;
        self.level = level;
        Ok(())
    }

    /// Propagates `state` over one control period `dt` (s) under `command`, calling `observer` after every
    /// accepted sub-step; the observer may stop the period early by returning `ControlFlow::Break(())`
    /// (the planner does on collision), in which case `state` is the state of that sub-step.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] or [`Error::NonFinite`] for bad inputs (the state is then unchanged),
    /// [`Error::InvalidParameter`] for a non-positive `dt` or zero sub-steps, [`Error::SvdFailed`].
    pub fn step(
        &mut self,
        robot: &FreeFloatingRobot,
        state: &mut RobotState,
        command: Command<'_>,
        dt: Real,
        mut observer: impl FnMut(&SubStep<'_>) -> ControlFlow<()>,
    ) -> Result<StepReport> {
        robot.check_state(state)?;
        let n = robot.joints();
        match command {
            Command::JointVelocity(qdot) => {
                check_len("joint-velocity command", n, qdot.len())?;
                check_finite("joint-velocity command", qdot.as_slice())?;
            }
            Command::NullSpace { x_des, xdot_des, phi_dot } => {
                check_len("phi_dot", n, phi_dot.len())?;
                check_finite("phi_dot", phi_dot.as_slice())?;
                check_finite("x_e_des", x_des.as_slice())?;
                check_finite("x_e_dot_des", xdot_des.as_slice())?;
            }
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::InvalidParameter { field: "dt".into(), value: dt, reason: "must be finite and > 0" });
        }
        if self.config.substeps == 0 {
            return Err(Error::InvalidParameter { field: "substeps".into(), value: 0.0, reason: "must be >= 1" });
        }
        let h = dt / self.config.substeps as Real;
        let mut report = StepReport {
            substeps: 0,
            stopped: false,
            limit: None,
            limited_joints: 0,
            null_scale: 1.0,
            end_effector_error: None,
        };
        for index in 0..self.config.substeps {
            let t0 = index as Real * h;
            self.substep(robot, state, &command, t0, h, index == 0, &mut report)?;
            report.substeps = index + 1;
            // The next sub-step starts here, and the caller reads the end state: evaluate once, keep it.
            self.evaluate_stage(robot, Self::level(&command))?;
            let view = SubStep { index, time: t0 + h, state, frames: self.jacobian.frames() };
            if observer(&view).is_break() {
                report.stopped = true;
                break;
            }
        }
        if let Command::NullSpace { x_des, xdot_des, .. } = command {
            let t = report.substeps as Real * h;
            // The Jacobian workspace holds the forward kinematics of the last accepted sub-step.
            report.end_effector_error = Some((self.jacobian.frames().end_effector - (x_des + xdot_des * t)).norm());
        }
        Ok(report)
    }

    /// One RK4 sub-step with the joint-limit rule; `state` is advanced in place.
    fn substep(
        &mut self,
        robot: &FreeFloatingRobot,
        state: &mut RobotState,
        command: &Command<'_>,
        t0: Real,
        h: Real,
        first: bool,
        report: &mut StepReport,
    ) -> Result<()> {
        let n = robot.joints();
        self.start.base = state.base;
        self.start.q.copy_from(&state.q);
        // The split of the command at the start of the sub-step decides how a limit is handled.
        self.stage.base = state.base;
        self.stage.q.copy_from(&state.q);
        self.split(robot, command, t0)?;
        self.start_task.copy_from(&self.task);
        self.start_null.copy_from(&self.null);
        self.start_j_bm.copy_from(self.jacobian.j_bm());
        let mut hold = Hold { mask: 0, scale: 1.0 };
        // Each retry either lowers the null scale or stops one more joint, so n + 2 tries suffice; the last
        // one stops every joint that still crosses, which cannot cross.
        for attempt in 0..(2 * n + 2) {
            self.rk4(robot, command, t0, h, &hold)?;
            let joints = LimitCheck {
                q_end: self.stage.q.as_slice(),
                q_start: self.start.q.as_slice(),
                task: self.start_task.as_slice(),
                null: self.start_null.as_slice(),
                q_min: robot.q_min.as_slice(),
                q_max: robot.q_max.as_slice(),
            };
            if !joints.apply(h, attempt, &mut hold, report) {
                break;
            }
        }
        report.null_scale = report.null_scale.min(hold.scale);
        if first {
            Self::apply_hold(&self.start_task, &self.start_null, &hold, &mut self.command_at_start);
        }
        state.base = self.stage.base;
        state.q.copy_from(&self.stage.q);
        Ok(())
    }

    /// Integrates one RK4 sub-step from `self.start` into `self.stage`.
    fn rk4(&mut self, robot: &FreeFloatingRobot, command: &Command<'_>, t0: Real, h: Real, hold: &Hold) -> Result<()> {
        const C: [Real; 3] = [0.5, 0.5, 1.0];
        // Stage 1 sits at the sub-step's start, where `substep` already evaluated the command.
        Self::apply_hold(&self.start_task, &self.start_null, hold, &mut self.qdot);
        let (kb, kq) = &mut self.k[0];
        kb.gemv(1.0, &self.start_j_bm, &self.qdot, 0.0);
        kq.copy_from(&self.qdot);
        for s in 1..4 {
            let (kb, kq) = &self.k[s - 1];
            self.stage.base = self.start.base + kb * (C[s - 1] * h);
            self.stage.q.copy_from(&self.start.q);
            self.stage.q.axpy(C[s - 1] * h, kq, 1.0);
            self.derivative(robot, command, t0 + C[s - 1] * h, hold, s)?;
        }
        let w = h / 6.0;
        let [(b1, q1), (b2, q2), (b3, q3), (b4, q4)] = &self.k;
        self.stage.base = self.start.base + (b1 + b2 * 2.0 + b3 * 2.0 + b4) * w;
        self.stage.q.copy_from(&self.start.q);
        self.stage.q.axpy(w, q1, 1.0);
        self.stage.q.axpy(2.0 * w, q2, 1.0);
        self.stage.q.axpy(2.0 * w, q3, 1.0);
        self.stage.q.axpy(w, q4, 1.0);
        Ok(())
    }

    /// How much of the Jacobian a command needs.
    fn level(command: &Command<'_>) -> Level {
        match command {
            Command::JointVelocity(_) => Level::Coupling,
            Command::NullSpace { .. } => Level::Full,
        }
    }

    /// Splits the command at `self.stage` into `self.task` and `self.null` (joint rates, rad/s).
    fn split(&mut self, robot: &FreeFloatingRobot, command: &Command<'_>, t: Real) -> Result<()> {
        self.evaluate_stage(robot, Self::level(command))?;
        match command {
            Command::JointVelocity(qdot) => {
                self.task.copy_from(qdot);
                self.null.fill(0.0);
            }
            Command::NullSpace { x_des, xdot_des, phi_dot } => {
                let target = x_des + xdot_des * t;
                let error = target - self.jacobian.frames().end_effector;
                let xdot = xdot_des + error * self.config.k_e;
                self.jacobian.split_command(xdot, phi_dot, &mut self.task, &mut self.null);
            }
        }
        Ok(())
    }

    /// `qdot = mask (task + scale null)`: the command after the joint-limit rule.
    fn apply_hold(task: &JointVector, null: &JointVector, hold: &Hold, qdot: &mut JointVector) {
        apply_hold(task.as_slice(), null.as_slice(), hold, qdot.as_mut_slice());
    }

    /// The state derivative at `self.stage` into `self.k[slot]`.
    fn derivative(
        &mut self,
        robot: &FreeFloatingRobot,
        command: &Command<'_>,
        t: Real,
        hold: &Hold,
        slot: usize,
    ) -> Result<()> {
        self.split(robot, command, t)?;
        Self::apply_hold(&self.task, &self.null, hold, &mut self.qdot);
        let (kb, kq) = &mut self.k[slot];
        kb.gemv(1.0, self.jacobian.j_bm(), &self.qdot, 0.0);
        kq.copy_from(&self.qdot);
        Ok(())
    }
}

const _: () = assert!(MAX_JOINTS <= 64, "limit masks are 64-bit");
