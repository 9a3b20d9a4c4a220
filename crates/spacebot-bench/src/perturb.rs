//! Robustness (issue 24): a policy that sees a noisy world and acts late.
//!
//! [`Perturbed`] wraps any policy. Each control step it draws Gaussian noise on the measured joint
//! angles (`q_sigma`, rad) and on every obstacle's measured centre (`position_sigma`, m, per axis),
//! recomputes the kinematics and the distances of that noisy measurement, and gives the wrapped policy
//! the observation of it; the command it returns is applied `latency` control periods later (zero
//! until then). The simulator moves the true robot among the true obstacles. The noise of an episode
//! is drawn from a seed and the episode's start (its joint angles and obstacle positions, bit for bit),
//! so every method sees the same draw in the same episode whatever thread runs it.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use spacebot_dyn::math::{JointVector, Real, Vec2};
use spacebot_dyn::{GeneralizedJacobian, RobotState};
use spacebot_geom::{Clearances, GeometryConfig, Obstacle, RobotGeometry};
use spacebot_planner::{NullSpacePolicy, Observation};

use crate::error::{Error, Result};

/// The perturbation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerturbConfig {
    /// Standard deviation of the noise on each obstacle coordinate, m.
    pub position_sigma: Real,
    /// Standard deviation of the noise on each joint angle, rad.
    pub q_sigma: Real,
    /// Control periods between an observation and its command.
    pub latency: usize,
    /// Seed of the noise.
    pub seed: u64,
}

impl PerturbConfig {
    /// Whether it changes anything.
    pub fn is_identity(&self) -> bool {
        self.position_sigma == 0.0 && self.q_sigma == 0.0 && self.latency == 0
    }

    /// Checks the settings.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a negative or non-finite deviation, or a latency above 100 periods.
    pub fn validate(&self) -> Result<()> {
        let ok = |s: Real| s.is_finite() && s >= 0.0;
        if !ok(self.position_sigma) || !ok(self.q_sigma) {
            return Err(Error::InvalidConfig { message: "noise deviations must be finite and >= 0".into() });
        }
        if self.latency > 100 {
            return Err(Error::InvalidConfig {
                message: format!("a latency of {} periods is above the maximum 100", self.latency),
            });
        }
        Ok(())
    }

    /// A short description for reports.
    pub fn describe(&self) -> String {
        format!(
            "obstacle positions +- {} mm, joint angles +- {} deg (one sigma), latency {} period(s), noise seed {}",
            self.position_sigma * 1e3,
            self.q_sigma.to_degrees(),
            self.latency,
            self.seed
        )
    }
}

/// The buffers of the noisy measurement, made at the first step (they need the robot).
struct Measured {
    jacobian: GeneralizedJacobian,
    clearances: Clearances,
    geometry: RobotGeometry,
    state: RobotState,
    obstacles: Vec<Obstacle>,
    /// The last `latency + 1` commands, oldest first at `head`.
    queue: Vec<JointVector>,
    head: usize,
}

/// A policy behind noisy measurements and a delay.
pub struct Perturbed<P> {
    inner: P,
    config: PerturbConfig,
    rng: StdRng,
    measured: Option<Measured>,
    started: bool,
}

/// A standard normal draw (Box-Muller on two uniforms).
fn normal(rng: &mut StdRng) -> Real {
    let u: Real = rng.random_range(Real::EPSILON..1.0);
    let v: Real = rng.random_range(0.0..1.0);
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// The episode's noise seed: `seed` mixed with the bits of the start's joint angles and obstacles.
fn episode_seed(seed: u64, observation: &Observation<'_>) -> u64 {
    let mut h = seed ^ 0x9E37_79B9_7F4A_7C15;
    let mut mix = |x: u64| {
        h ^= x;
        h = h.wrapping_mul(0x0100_0000_01B3).rotate_left(29);
    };
    observation.state.q.iter().for_each(|q| mix(q.to_bits()));
    for o in observation.obstacles {
        mix(o.center.x.to_bits());
        mix(o.center.y.to_bits());
    }
    h
}

impl<P: NullSpacePolicy> Perturbed<P> {
    /// Wraps `inner`.
    ///
    /// # Errors
    /// As [`PerturbConfig::validate`].
    pub fn new(inner: P, config: PerturbConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self { inner, config, rng: StdRng::seed_from_u64(config.seed), measured: None, started: false })
    }

    /// The wrapped policy.
    pub fn inner(&self) -> &P {
        &self.inner
    }
}

impl<P: NullSpacePolicy> NullSpacePolicy for Perturbed<P> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn act(&mut self, observation: &Observation<'_>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        let robot = observation.robot;
        if !self.started {
            self.rng = StdRng::seed_from_u64(episode_seed(self.config.seed, observation));
            self.started = true;
            if let Some(m) = &mut self.measured {
                m.queue.iter_mut().for_each(|c| c.fill(0.0));
                m.head = 0;
            }
        }
        if self.measured.as_ref().is_none_or(|m| m.state.q.len() != robot.joints()) {
            let geometry = RobotGeometry::new(GeometryConfig {
                safe_distance: observation.safe_distance,
                ..GeometryConfig::default()
            })?;
            self.measured = Some(Measured {
                jacobian: GeneralizedJacobian::new(robot),
                clearances: Clearances::new(robot),
                geometry,
                state: observation.state.clone(),
                obstacles: Vec::with_capacity(spacebot_planner::MAX_OBSTACLES),
                queue: (0..=self.config.latency).map(|_| JointVector::zeros(robot.joints())).collect(),
                head: 0,
            });
        }
        let m = self.measured.as_mut().expect("made above");
        m.state.base = observation.state.base;
        for j in 0..robot.joints() {
            let noisy = observation.state.q[j] + self.config.q_sigma * normal(&mut self.rng);
            m.state.q[j] = noisy.clamp(robot.q_min()[j], robot.q_max()[j]);
        }
        m.obstacles.clear();
        for o in observation.obstacles {
            let noise = Vec2::new(normal(&mut self.rng), normal(&mut self.rng)) * self.config.position_sigma;
            m.obstacles.push(Obstacle { center: o.center + noise, radius: o.radius });
        }
        m.jacobian.update(robot, &m.state)?;
        m.geometry.compute(m.jacobian.frames(), &m.obstacles, &mut m.clearances)?;
        let seen = Observation {
            state: &m.state,
            clearances: &m.clearances,
            obstacles: &m.obstacles,
            jacobian: &m.jacobian,
            ..*observation
        };
        // The newest command goes where the oldest was; the one `latency` periods old is applied.
        let k = m.queue.len();
        let newest = (m.head + k - 1) % k;
        self.inner.act(&seen, &mut m.queue[newest])?;
        phi_dot.copy_from(&m.queue[m.head]);
        m.queue[m.head].fill(0.0);
        m.head = (m.head + 1) % k;
        Ok(())
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.started = false;
    }

    fn decision_period(&self) -> usize {
        self.inner.decision_period()
    }
}
