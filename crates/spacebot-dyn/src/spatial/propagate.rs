//! Momentum-conserving propagation of a spatial robot over one control period (SPEC sections 3 and 12).
//!
//! The two modes of the plane, in space:
//!
//! * [`SpatialCommand::JointVelocity`] (mode (a)): joint rates held over the period.
//! * [`SpatialCommand::NullSpace`] (mode (b)): the desired end-effector pose moves with a held twist and
//!   Eq. (4), `q_dot = J*^+ (xdot_des + K_e e) + N_f phi_dot`, is re-evaluated at every stage of every
//!   sub-step. The pose error is `e = [p_des - p_e; log(R_des R_e^T)]` (the orientation error by the log
//!   map, world axes); within the period `p_des(t0 + s) = p_des + s v_des` and
//!   `R_des(t0 + s) = exp(s omega_des) R_des`.
//!
//! The base twist follows the momentum map, `[v_b; omega_b] = J_bm q_dot`. The state (base position,
//! base attitude as a unit quaternion, joint angles) is integrated by classical fourth-order Runge-Kutta
//! over [`crate::PropagationConfig::substeps`] sub-steps, the quaternion through
//! `d quat / dt = 1/2 [0; omega_b] quat` and renormalised at every stage (an embedding method on SO(3)).
//! Joint limits follow the plane's rule ([`crate::propagate`]).

use std::ops::ControlFlow;

use nalgebra::{Quaternion, Vector4, Vector6};

use super::jacobian::SpatialJacobian;
use super::model::{SpatialFrames, SpatialRobot, SpatialState};
use crate::error::{Error, Result, check_finite, check_len};
use crate::math::{Iso3, JointVector, Matrix6xN, Quat, Real, Vec3};
use crate::propagate::{Hold, LimitCheck, PropagationConfig, StepReport, apply_hold};

/// What is held over one control period of a spatial robot.
#[derive(Debug, Clone, Copy)]
pub enum SpatialCommand<'a> {
    /// Mode (a): joint rates (rad/s) held over the period.
    JointVelocity(&'a JointVector),
    /// Mode (b): Eq. (4) on the end-effector pose, re-evaluated at every stage.
    NullSpace {
        /// The desired end-effector pose at the start of the period.
        pose_des: Iso3,
        /// The desired linear velocity of the end-effector, held, m/s.
        v_des: Vec3,
        /// The desired angular velocity, world axes, held, rad/s.
        omega_des: Vec3,
        /// The null-space rate `phi_dot`, rad/s.
        phi_dot: &'a JointVector,
    },
}

/// What happened over one spatial control period: the plane's report (its `end_effector_error` the
/// position error, m) and the orientation error at the end, rad (mode (b)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialStepReport {
    /// Sub-steps, limits and the position error, as in the plane.
    pub step: StepReport,
    /// Mode (b): the angle of `R_des R_e^T` at the end of the period, rad.
    pub orientation_error: Option<Real>,
}

/// One accepted sub-step, shown to the observer of [`SpatialPropagator::step`].
#[derive(Debug)]
pub struct SpatialSubStep<'a> {
    /// Sub-step index within the period, from 0.
    pub index: usize,
    /// Time since the start of the period at the end of this sub-step, s.
    pub time: Real,
    /// The state at the end of the sub-step.
    pub state: &'a SpatialState,
    /// Its forward kinematics.
    pub frames: &'a SpatialFrames,
}

/// The time derivative of the state: base velocity, quaternion rate, joint rates.
#[derive(Debug, Clone)]
struct Rate {
    v: Vec3,
    quat: Vector4<Real>,
    q: JointVector,
}

/// Propagates a spatial robot; owns every buffer, so a step does not allocate.
pub struct SpatialPropagator {
    config: PropagationConfig,
    jacobian: Evaluated,
    stage: SpatialState,
    start: SpatialState,
    k: [Rate; 4],
    task: JointVector,
    null: JointVector,
    qdot: JointVector,
    start_task: JointVector,
    start_null: JointVector,
    start_j_bm: Matrix6xN,
    command_at_start: JointVector,
}

/// The Jacobian workspace with the state it was last evaluated at, and whether in full (mode (b)) or
/// only the coupling (mode (a)): a sub-step starts where the last one ended, evaluated already.
struct Evaluated {
    jacobian: SpatialJacobian,
    state: SpatialState,
    robot: u64,
    full: Option<bool>,
}

impl Evaluated {
    fn at(&mut self, robot: &SpatialRobot, state: &SpatialState, full: bool) -> Result<()> {
        let bits = |a: &[Real], b: &[Real]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
        let same = self.full.is_some_and(|f| f || !full)
            && self.robot == robot.id()
            && bits(self.state.q.as_slice(), state.q.as_slice())
            && bits(self.state.base.translation.vector.as_slice(), state.base.translation.vector.as_slice())
            && bits(self.state.base.rotation.coords.as_slice(), state.base.rotation.coords.as_slice());
        if same {
            return Ok(());
        }
        self.full = None;
        if full {
            self.jacobian.update_unchecked(robot, state)?;
        } else {
            self.jacobian.update_coupling_unchecked(robot, state);
        }
        copy_state(&mut self.state, state);
        self.robot = robot.id();
        self.full = Some(full);
        Ok(())
    }
}

impl SpatialPropagator {
    /// Buffers for `robot`.
    pub fn new(robot: &SpatialRobot, config: PropagationConfig) -> Self {
        let n = robot.joints();
        let rate = || Rate { v: Vec3::zeros(), quat: Vector4::zeros(), q: JointVector::zeros(n) };
        let state = SpatialState::new(Iso3::identity(), JointVector::zeros(n));
        Self {
            config,
            jacobian: Evaluated { jacobian: SpatialJacobian::new(robot), state: state.clone(), robot: 0, full: None },
            stage: state.clone(),
            start: state,
            k: [rate(), rate(), rate(), rate()],
            task: JointVector::zeros(n),
            null: JointVector::zeros(n),
            qdot: JointVector::zeros(n),
            start_task: JointVector::zeros(n),
            start_null: JointVector::zeros(n),
            start_j_bm: Matrix6xN::zeros(n),
            command_at_start: JointVector::zeros(n),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &PropagationConfig {
        &self.config
    }

    /// The joint-rate command at the start of the last period, rad/s.
    pub fn command_at_start(&self) -> &JointVector {
        &self.command_at_start
    }

    /// The Jacobian workspace, holding the state the last step ended in.
    pub fn jacobian(&self) -> &SpatialJacobian {
        &self.jacobian.jacobian
    }

    /// Evaluates the Jacobian in full at `state` and keeps it, as the plane's
    /// [`crate::Propagator::evaluate`]: a following mode-(b) [`SpatialPropagator::step`] from the same
    /// state reuses it, and so does a second call here.
    ///
    /// # Errors
    /// As [`SpatialRobot::check_state`], and [`Error::SvdFailed`].
    pub fn evaluate(&mut self, robot: &SpatialRobot, state: &SpatialState) -> Result<&SpatialJacobian> {
        robot.check_state(state)?;
        self.jacobian.at(robot, state, true)?;
        Ok(&self.jacobian.jacobian)
    }

    /// Propagates `state` over one period `dt` (s) under `command`, calling `observer` after every
    /// accepted sub-step; `ControlFlow::Break(())` stops the period there.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] or [`Error::NonFinite`] for bad inputs (the state is then
    /// unchanged), [`Error::InvalidParameter`] for a non-positive `dt` or zero sub-steps,
    /// [`Error::SvdFailed`].
    pub fn step(
        &mut self,
        robot: &SpatialRobot,
        state: &mut SpatialState,
        command: SpatialCommand<'_>,
        dt: Real,
        mut observer: impl FnMut(&SpatialSubStep<'_>) -> ControlFlow<()>,
    ) -> Result<SpatialStepReport> {
        robot.check_state(state)?;
        let n = robot.joints();
        match command {
            SpatialCommand::JointVelocity(qdot) => {
                check_len("joint-velocity command", n, qdot.len())?;
                check_finite("joint-velocity command", qdot.as_slice())?;
            }
            SpatialCommand::NullSpace { pose_des, v_des, omega_des, phi_dot } => {
                check_len("phi_dot", n, phi_dot.len())?;
                check_finite("phi_dot", phi_dot.as_slice())?;
                check_finite("desired position", pose_des.translation.vector.as_slice())?;
                check_finite("desired orientation", pose_des.rotation.coords.as_slice())?;
                check_finite("desired velocity", v_des.as_slice())?;
                check_finite("desired angular velocity", omega_des.as_slice())?;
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
            self.evaluate_for(robot, state, &command)?;
            let view = SpatialSubStep { index, time: t0 + h, state, frames: self.jacobian.jacobian.frames() };
            if observer(&view).is_break() {
                report.stopped = true;
                break;
            }
        }
        let mut orientation_error = None;
        if let SpatialCommand::NullSpace { pose_des, v_des, omega_des, .. } = command {
            let t = report.substeps as Real * h;
            let (dp, dr) = pose_error(&pose_des, &v_des, &omega_des, t, &self.jacobian.jacobian.frames().end_effector);
            report.end_effector_error = Some(dp.norm());
            orientation_error = Some(dr.norm());
        }
        Ok(SpatialStepReport { step: report, orientation_error })
    }

    fn evaluate_for(&mut self, robot: &SpatialRobot, state: &SpatialState, command: &SpatialCommand<'_>) -> Result<()> {
        self.jacobian.at(robot, state, matches!(command, SpatialCommand::NullSpace { .. }))
    }

    fn substep(
        &mut self,
        robot: &SpatialRobot,
        state: &mut SpatialState,
        command: &SpatialCommand<'_>,
        t0: Real,
        h: Real,
        first: bool,
        report: &mut StepReport,
    ) -> Result<()> {
        let n = robot.joints();
        copy_state(&mut self.start, state);
        copy_state(&mut self.stage, state);
        self.split(robot, command, t0)?;
        self.start_task.copy_from(&self.task);
        self.start_null.copy_from(&self.null);
        self.start_j_bm.copy_from(self.jacobian.jacobian.j_bm());
        let mut hold = Hold { mask: 0, scale: 1.0 };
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
            apply_hold(
                self.start_task.as_slice(),
                self.start_null.as_slice(),
                &hold,
                self.command_at_start.as_mut_slice(),
            );
        }
        copy_state(state, &self.stage);
        Ok(())
    }

    /// One RK4 sub-step from `self.start` into `self.stage`.
    fn rk4(
        &mut self,
        robot: &SpatialRobot,
        command: &SpatialCommand<'_>,
        t0: Real,
        h: Real,
        hold: &Hold,
    ) -> Result<()> {
        const C: [Real; 3] = [0.5, 0.5, 1.0];
        apply_hold(self.start_task.as_slice(), self.start_null.as_slice(), hold, self.qdot.as_mut_slice());
        let start_quat = *self.start.base.rotation.quaternion();
        Self::rate(&self.start_j_bm, &self.qdot, &start_quat, &mut self.k[0]);
        for s in 1..4 {
            let w = C[s - 1] * h;
            let (prev, _) = self.k.split_at(s);
            let k = &prev[s - 1];
            self.stage.base.translation.vector = self.start.base.translation.vector + k.v * w;
            self.stage.base.rotation = Quat::new_normalize(Quaternion::from(start_quat.coords + k.quat * w));
            self.stage.q.copy_from(&self.start.q);
            self.stage.q.axpy(w, &k.q, 1.0);
            self.split(robot, command, t0 + w)?;
            apply_hold(self.task.as_slice(), self.null.as_slice(), hold, self.qdot.as_mut_slice());
            let quat = *self.stage.base.rotation.quaternion();
            Self::rate(self.jacobian.jacobian.j_bm(), &self.qdot, &quat, &mut self.k[s]);
        }
        let w = h / 6.0;
        let [k1, k2, k3, k4] = &self.k;
        self.stage.base.translation.vector =
            self.start.base.translation.vector + (k1.v + k2.v * 2.0 + k3.v * 2.0 + k4.v) * w;
        let coords = start_quat.coords + (k1.quat + k2.quat * 2.0 + k3.quat * 2.0 + k4.quat) * w;
        self.stage.base.rotation = Quat::new_normalize(Quaternion::from(coords));
        self.stage.q.copy_from(&self.start.q);
        self.stage.q.axpy(w, &k1.q, 1.0);
        self.stage.q.axpy(2.0 * w, &k2.q, 1.0);
        self.stage.q.axpy(2.0 * w, &k3.q, 1.0);
        self.stage.q.axpy(w, &k4.q, 1.0);
        Ok(())
    }

    /// The state derivative for joint rates `qdot` at attitude `quat`.
    fn rate(j_bm: &Matrix6xN, qdot: &JointVector, quat: &Quaternion<Real>, out: &mut Rate) {
        let mut twist = Vector6::zeros();
        twist.gemv(1.0, j_bm, qdot, 0.0);
        out.v = Vec3::new(twist[0], twist[1], twist[2]);
        let omega = Quaternion::from_imag(Vec3::new(twist[3], twist[4], twist[5]));
        out.quat = (omega * quat).coords * 0.5;
        out.q.copy_from(qdot);
    }

    /// Evaluates the Jacobian at `self.stage` and splits the command into `self.task` and `self.null`.
    fn split(&mut self, robot: &SpatialRobot, command: &SpatialCommand<'_>, t: Real) -> Result<()> {
        self.jacobian.at(robot, &self.stage, matches!(command, SpatialCommand::NullSpace { .. }))?;
        match command {
            SpatialCommand::JointVelocity(qdot) => {
                self.task.copy_from(qdot);
                self.null.fill(0.0);
            }
            SpatialCommand::NullSpace { pose_des, v_des, omega_des, phi_dot } => {
                let end_effector = &self.jacobian.jacobian.frames().end_effector;
                let xdot = task_rate(pose_des, v_des, omega_des, t, end_effector, self.config.k_e);
                self.jacobian.jacobian.split_command(&xdot, phi_dot, &mut self.task, &mut self.null);
            }
        }
        Ok(())
    }
}

/// The task rate of Eq. (4) at time `t` into the period: `[v_des + K_e e_p; omega_des + K_e e_o]`
/// with [`pose_error`]'s errors (m/s and rad/s, world axes), what the task pseudoinverse takes.
pub fn task_rate(
    pose_des: &Iso3,
    v_des: &Vec3,
    omega_des: &Vec3,
    t: Real,
    end_effector: &Iso3,
    k_e: Real,
) -> Vector6<Real> {
    let (dp, dr) = pose_error(pose_des, v_des, omega_des, t, end_effector);
    Vector6::new(
        v_des.x + k_e * dp.x,
        v_des.y + k_e * dp.y,
        v_des.z + k_e * dp.z,
        omega_des.x + k_e * dr.x,
        omega_des.y + k_e * dr.y,
        omega_des.z + k_e * dr.z,
    )
}

/// The pose error at time `t` into the period: `[p_des(t) - p_e, log(R_des(t) R_e^T)]` (m, rad, world axes).
pub fn pose_error(pose_des: &Iso3, v_des: &Vec3, omega_des: &Vec3, t: Real, end_effector: &Iso3) -> (Vec3, Vec3) {
    let p = pose_des.translation.vector + v_des * t;
    let r = Quat::from_scaled_axis(omega_des * t) * pose_des.rotation;
    (p - end_effector.translation.vector, (r * end_effector.rotation.inverse()).scaled_axis())
}

/// `dst = src` without allocating.
fn copy_state(dst: &mut SpatialState, src: &SpatialState) {
    dst.base = src.base;
    dst.q.copy_from(&src.q);
}
