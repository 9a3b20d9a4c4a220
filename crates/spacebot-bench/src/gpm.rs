//! The gradient projection method (GPM): `phi_dot = k grad_q H`, the classical null-space baseline.
//!
//! `H(q) = -sum_i max(d_inf - d_i, 0)^2` over every component (base and links), with `d_i` the clearance
//! of component `i` and `d_inf = d_s + margin` the influence distance. By the envelope theorem the
//! derivative of a minimum distance is that of the distance between the two closest points held fixed on
//! their bodies, so `grad_q d_i = -J_p(x_i)^T u_i`, with `u_i` the unit vector from the robot's closest
//! point `x_i` to the obstacle and `J_p` the generalized (free-floating) Jacobian of that point. Then
//! `grad_q H = sum_i 2 max(d_inf - d_i, 0) grad_q d_i`, and `phi_dot` is clipped to the action bounds.

use spacebot_dyn::math::{JointVector, Matrix2xN, Real};
use spacebot_dyn::{BodyId, Frames, FreeFloatingRobot, RobotState};
use spacebot_geom::{Clearances, Obstacle, RobotGeometry};
use spacebot_planner::{NullSpacePolicy, Observation};

/// Settings of GPM.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpmConfig {
    /// The gain `k`, (rad/s) per unit of `grad_q H` (m^2/rad).
    pub gain: Real,
    /// Margin added to `d_s` to get the influence distance `d_inf`, m.
    pub margin: Real,
    /// Finite-difference step of the GPM-FD variant, rad.
    pub fd_step: Real,
}

impl Default for GpmConfig {
    fn default() -> Self {
        Self { gain: 400.0, margin: 0.005, fd_step: 1e-6 }
    }
}

/// How GPM obtains the gradient.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GradientMethod {
    /// Through the generalized point Jacobians of the closest points.
    Analytic,
    /// Central differences of `H`, recomputing kinematics and distances for every joint (the paper's
    /// "iterative computation of the kinematics"): the base follows the momentum map to first order.
    FiniteDifference,
}

/// The GPM policy.
pub struct Gpm {
    config: GpmConfig,
    method: GradientMethod,
    point_jacobian: Matrix2xN,
    gradient: JointVector,
    frames: Option<Frames>,
    clearances: Option<Clearances>,
    probe: Option<RobotState>,
    geometry: Option<RobotGeometry>,
}

impl Gpm {
    /// GPM with the analytic gradient.
    pub fn new(config: GpmConfig, joints: usize) -> Self {
        Self::with_method(config, joints, GradientMethod::Analytic)
    }

    /// GPM with a chosen gradient method.
    pub fn with_method(config: GpmConfig, joints: usize, method: GradientMethod) -> Self {
        Self {
            config,
            method,
            point_jacobian: Matrix2xN::zeros(joints),
            gradient: JointVector::zeros(joints),
            frames: None,
            clearances: None,
            probe: None,
            geometry: None,
        }
    }

    /// The last gradient `grad_q H` (m^2/rad).
    pub fn gradient(&self) -> &JointVector {
        &self.gradient
    }

    /// The objective `H` for given clearances.
    pub fn objective(clearances: &Clearances, influence: Real) -> Real {
        clearances.components().iter().map(|c| -(influence - c.clearance).max(0.0).powi(2)).sum()
    }

    /// `grad_q H` through the point Jacobians, written into `self.gradient`.
    pub fn analytic_gradient(&mut self, observation: &Observation<'_>) -> spacebot_planner::Result<()> {
        let influence = observation.safe_distance + self.config.margin;
        self.gradient.fill(0.0);
        for (i, c) in observation.clearances.components().iter().enumerate() {
            let weight = 2.0 * (influence - c.clearance).max(0.0);
            if weight == 0.0 || c.nearest.is_none() {
                continue;
            }
            observation.jacobian.point_jacobian(BodyId::from_component(i), c.robot_point, &mut self.point_jacobian)?;
            // grad d_i = -J_p^T u_i.
            self.gradient.gemv_tr(-weight, &self.point_jacobian, &c.direction, 1.0);
        }
        Ok(())
    }

    /// `grad_q H` by central differences, written into `self.gradient`.
    pub fn finite_difference_gradient(&mut self, observation: &Observation<'_>) -> spacebot_planner::Result<()> {
        let robot: &FreeFloatingRobot = observation.robot;
        let influence = observation.safe_distance + self.config.margin;
        let frames = self.frames.get_or_insert_with(|| Frames::new(robot));
        let clearances = self.clearances.get_or_insert_with(|| Clearances::new(robot));
        let probe = self.probe.get_or_insert_with(|| observation.state.clone());
        let geometry = match self.geometry {
            Some(g) => g,
            None => {
                let g = RobotGeometry::new(spacebot_geom::GeometryConfig {
                    safe_distance: observation.safe_distance,
                    ..spacebot_geom::GeometryConfig::default()
                })?;
                self.geometry = Some(g);
                g
            }
        };
        let obstacles: &[Obstacle] = observation.obstacles;
        let h = self.config.fd_step;
        let j_bm = observation.jacobian.j_bm();
        for j in 0..robot.joints() {
            let mut value = |sign: Real| -> spacebot_planner::Result<Real> {
                probe.base = observation.state.base + j_bm.column(j) * (sign * h);
                probe.q.copy_from(&observation.state.q);
                probe.q[j] += sign * h;
                robot.update_frames(probe, frames)?;
                geometry.compute(frames, obstacles, clearances)?;
                Ok(Self::objective(clearances, influence))
            };
            let plus = value(1.0)?;
            let minus = value(-1.0)?;
            self.gradient[j] = (plus - minus) / (2.0 * h);
        }
        Ok(())
    }
}

impl NullSpacePolicy for Gpm {
    fn name(&self) -> &str {
        match self.method {
            GradientMethod::Analytic => "gpm",
            GradientMethod::FiniteDifference => "gpm-fd",
        }
    }

    fn act(&mut self, observation: &Observation<'_>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        match self.method {
            GradientMethod::Analytic => self.analytic_gradient(observation)?,
            GradientMethod::FiniteDifference => self.finite_difference_gradient(observation)?,
        }
        let bound = observation.phi_max;
        for j in 0..phi_dot.len() {
            phi_dot[j] = (self.config.gain * self.gradient[j]).clamp(-bound, bound);
        }
        Ok(())
    }
}
