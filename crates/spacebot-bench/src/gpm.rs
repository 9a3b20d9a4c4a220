//! The gradient projection method (GPM): `phi_dot = k grad_q H`, the classical null-space baseline.
//!
//! `H(q) = sum_i h(d_i)` over every component (base and links), with `d_i` the clearance of component `i`,
//! `d_inf = d_s + margin` the influence distance and the logarithmic barrier
//! `h(d) = ln(d / d_inf) - (d - d_inf) / d_inf` for `d < d_inf`, 0 beyond: unbounded below at contact,
//! so that the ascent never trades one component's contact for another's clearance, and with
//! `h'(d) = 1/d - 1/d_inf` continuous at `d_inf`, so that the command does not chatter there. By the envelope theorem the
//! derivative of a minimum distance is that of the distance between the two closest points held fixed on
//! their bodies, so `grad_q d_i = -J_p(x_i)^T u_i`, with `u_i` the unit vector from the robot's closest
//! point `x_i` to the obstacle and `J_p` the generalized (free-floating) Jacobian of that point. Then
//! `grad_q H = sum_{d_i < d_inf} (1/d_i - 1/d_inf) grad_q d_i`, and `phi_dot = k grad_q H` is brought within the action
//! bounds by scaling the whole vector (not by clipping each component, which would turn it and could make
//! `grad_q H . N_f phi_dot` negative: the robot would then descend its own objective).

use spacebot_dyn::math::{JointVector, Real};
use spacebot_dyn::{Frames, FreeFloatingRobot};
use spacebot_geom::{Clearances, Obstacle, RobotGeometry};
use spacebot_planner::kind::{Planar, RobotKind, Spatial};
use spacebot_planner::{NullSpacePolicy, Observation};

/// Settings of GPM.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpmConfig {
    /// The gain `k`, (rad/s) per unit of `grad_q H` (1/rad).
    pub gain: Real,
    /// Margin added to `d_s` to get the influence distance `d_inf`, m.
    pub margin: Real,
    /// Finite-difference step of the GPM-FD variant, rad.
    pub fd_step: Real,
    /// Weight of the joint-limit barrier (dimensionless; 0, the default, turns it off: on 200 seeded
    /// `free` episodes it did not raise the success rate, see docs/decisions.md).
    pub limit_weight: Real,
    /// The joint-limit barrier acts within this distance of a limit, rad.
    pub limit_margin: Real,
}

impl Default for GpmConfig {
    fn default() -> Self {
        Self { gain: 1.0, margin: 0.005, fd_step: 1e-7, limit_weight: 0.0, limit_margin: 0.35 }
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

/// The GPM policy, for any kind of robot (the plane by default); the finite-difference gradient is
/// the plane's.
#[derive(Debug, Clone)]
pub struct Gpm<K: RobotKind = Planar> {
    config: GpmConfig,
    method: GradientMethod,
    point_jacobian: K::PointJacobian,
    gradient: JointVector,
    frames: Option<K::Frames>,
    clearances: Option<K::Clearances>,
    probe: Option<K::State>,
    geometry: Option<K::Geometry>,
}

impl Gpm<Planar> {
    /// GPM with the analytic gradient.
    pub fn new(config: GpmConfig, joints: usize) -> Self {
        Self::with_method(config, joints, GradientMethod::Analytic)
    }

    /// GPM with a chosen gradient method.
    pub fn with_method(config: GpmConfig, joints: usize, method: GradientMethod) -> Self {
        Self { method, ..Self::analytic(config, joints) }
    }
}

impl<K: RobotKind> Gpm<K> {
    /// GPM with the analytic gradient for a robot of this kind with `joints` joints.
    pub fn analytic(config: GpmConfig, joints: usize) -> Self {
        Self {
            config,
            method: GradientMethod::Analytic,
            point_jacobian: K::point_jacobian_buffer(joints),
            gradient: JointVector::zeros(joints),
            frames: None,
            clearances: None,
            probe: None,
            geometry: None,
        }
    }

    /// The last gradient `grad_q H` (1/rad).
    pub fn gradient(&self) -> &JointVector {
        &self.gradient
    }

    /// Adds the gradient of the joint-limit barrier to `self.gradient`.
    fn add_limit_gradient(&mut self, (q_min, q_max): (&JointVector, &JointVector), q: &JointVector) {
        let m = self.config.limit_margin;
        for j in 0..q.len() {
            let below = q[j] - q_min[j];
            let above = q_max[j] - q[j];
            // d/dq ln(delta) is +1/delta near the lower limit and -1/delta near the upper one.
            if below < above && below < m {
                self.gradient[j] += self.config.limit_weight / below.max(1e-12);
            } else if above <= below && above < m {
                self.gradient[j] -= self.config.limit_weight / above.max(1e-12);
            }
        }
    }

    /// `grad_q H` through the point Jacobians, written into `self.gradient`.
    ///
    /// # Errors
    /// The point Jacobians' errors.
    pub fn analytic_gradient(&mut self, observation: &Observation<'_, K>) -> spacebot_planner::Result<()> {
        let influence = observation.safe_distance + self.config.margin;
        self.gradient.fill(0.0);
        for i in 0..K::components(observation.clearances) {
            let c = K::nearest(observation.clearances, i);
            if c.clearance >= influence || c.clearance <= 0.0 || c.obstacle.is_none() {
                continue;
            }
            let weight = 1.0 / c.clearance - 1.0 / influence;
            // grad d_i = -J_p^T u_i.
            K::point_gradient(
                observation.jacobian,
                i,
                c.point,
                c.direction,
                -weight,
                true,
                &mut self.point_jacobian,
                &mut self.gradient,
            )?;
        }
        self.add_limit_gradient(K::joint_limits(observation.robot), K::q(observation.state));
        Ok(())
    }

    /// `phi_dot = k grad_q H`, the whole vector scaled within the bound `phi_max`.
    fn command(&self, phi_max: Real, phi_dot: &mut JointVector) {
        let largest = self.gradient.amax() * self.config.gain;
        let scale = if largest > phi_max { phi_max / largest } else { 1.0 };
        for j in 0..phi_dot.len() {
            phi_dot[j] = self.config.gain * scale * self.gradient[j];
        }
    }
}

impl Gpm<Planar> {
    /// The objective `H` for given clearances and joint angles: the clearance barrier `sum_i h(d_i)` plus the weighted
    /// joint-limit barrier `w sum_j ln(min(delta_j, m) / m)`, `delta_j` the distance of joint j to its
    /// nearer limit.
    pub fn objective(
        &self,
        robot: &FreeFloatingRobot,
        q: &JointVector,
        clearances: &Clearances,
        influence: Real,
    ) -> Real {
        objective(&self.config, robot, q, clearances, influence)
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
        let config = self.config;
        let j_bm = observation.jacobian.j_bm();
        for j in 0..robot.joints() {
            let mut value = |sign: Real| -> spacebot_planner::Result<Real> {
                probe.base = observation.state.base + j_bm.column(j) * (sign * h);
                probe.q.copy_from(&observation.state.q);
                probe.q[j] += sign * h;
                robot.update_frames(probe, frames)?;
                geometry.compute(frames, obstacles, clearances)?;
                Ok(objective(&config, robot, &probe.q, clearances, influence))
            };
            let plus = value(1.0)?;
            let minus = value(-1.0)?;
            self.gradient[j] = (plus - minus) / (2.0 * h);
        }
        Ok(())
    }
}

impl NullSpacePolicy for Gpm<Planar> {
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
        self.command(observation.phi_max, phi_dot);
        Ok(())
    }
}

/// GPM on a spatial robot: the analytic gradient (the only one [`Gpm::analytic`] builds).
impl NullSpacePolicy<Spatial> for Gpm<Spatial> {
    fn name(&self) -> &str {
        "gpm"
    }

    fn act(
        &mut self,
        observation: &Observation<'_, Spatial>,
        phi_dot: &mut JointVector,
    ) -> spacebot_planner::Result<()> {
        self.analytic_gradient(observation)?;
        self.command(observation.phi_max, phi_dot);
        Ok(())
    }
}

/// `H` of the module docs: the clearance barrier plus the weighted joint-limit barrier.
fn objective(
    config: &GpmConfig,
    robot: &FreeFloatingRobot,
    q: &JointVector,
    clearances: &Clearances,
    influence: Real,
) -> Real {
    let obstacles: Real = clearances
        .components()
        .iter()
        .map(|c| {
            let d = c.clearance.min(influence);
            (d / influence).ln() - (d - influence) / influence
        })
        .sum();
    let m = config.limit_margin;
    let limits: Real = (0..q.len())
        .map(|j| {
            let delta = (q[j] - robot.q_min()[j]).min(robot.q_max()[j] - q[j]).max(1e-12);
            (delta.min(m) / m).ln()
        })
        .sum();
    obstacles + config.limit_weight * limits
}
