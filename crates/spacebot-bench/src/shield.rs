//! A safety shield around any null-space policy: a one-step look-ahead through the model.
//!
//! Each control period the wrapped policy proposes `phi_dot`. The shield simulates the coming period
//! from the observed state with the simulator's own integrator and command ([`StepModel`]) and the
//! obstacles held where they are, and takes the smallest clearance over its sub-steps. It accepts the
//! first candidate of `phi_dot`, `phi_dot / 2`, `phi_dot / 4`, `0` and `-phi_dot / 2` that keeps that
//! clearance at or above the floor, or at least does not take it below where it is now (a clearance
//! already below the floor may stay, but not fall); when none does, the candidate with the largest
//! predicted clearance. For static obstacles the look-ahead is the simulator's period bit for bit, so
//! a shielded run never takes a clearance that starts at or above the floor below it (to 1 nm) as long
//! as one candidate keeps it there. With the end-effector held, standing still keeps every clearance
//! except where the task part itself moves the arm: near a singular `J_f`, where correcting a small
//! end-effector drift takes fast joint motion, every candidate may collide (measured: one episode in
//! 2,000 for the paper formulation's joint-space actions, none for the null-speed agents or the
//! classical methods). Moving obstacles move during the real period, so the guarantee holds only to
//! their displacement in one period.

use std::ops::ControlFlow;

use spacebot_dyn::math::{JointVector, Real};
use spacebot_geom::GeometryConfig;
use spacebot_planner::kind::{Planar, RobotKind, Target};
use spacebot_planner::{NullSpacePolicy, Observation, StepModel};

/// The default floor, m.
pub const DEFAULT_FLOOR: Real = 0.002;

/// How much a predicted clearance may fall and still count as "not falling", m (rounding).
const TOLERANCE: Real = 1e-9;

/// The scales of the proposed `phi_dot` the shield tries, in order.
pub const CANDIDATE_SCALES: [Real; 5] = [1.0, 0.5, 0.25, 0.0, -0.5];

/// A policy wrapped by the shield (named `shield:NAME`), for a robot of any kind (planar by default).
pub struct Shield<P, K: RobotKind = Planar> {
    inner: P,
    name: String,
    floor: Real,
    lookahead: Option<Lookahead<K>>,
    proposed: JointVector,
    candidate: JointVector,
    interventions: usize,
    steps: usize,
}

/// The look-ahead's buffers, made at the first step (they need the robot).
struct Lookahead<K: RobotKind> {
    propagator: K::Propagator,
    geometry: K::Geometry,
    probe: K::State,
}

impl<P: NullSpacePolicy> Shield<P> {
    /// Wraps a planar policy `inner` with a clearance floor of `floor` m (for example
    /// [`DEFAULT_FLOOR`]).
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] for a floor that is not finite and `>= 0`.
    pub fn new(inner: P, floor: Real) -> crate::Result<Self> {
        Self::for_kind(inner, floor)
    }
}

impl<K: RobotKind, P: NullSpacePolicy<K>> Shield<P, K> {
    /// Wraps a policy of any kind of robot ([`Shield::new`]).
    ///
    /// # Errors
    /// As [`Shield::new`].
    pub fn for_kind(inner: P, floor: Real) -> crate::Result<Self> {
        if !(floor.is_finite() && floor >= 0.0) {
            return Err(crate::Error::InvalidConfig {
                message: format!("the shield's floor must be finite and >= 0 m, not {floor}"),
            });
        }
        let name = format!("shield:{}", inner.name());
        Ok(Self {
            inner,
            name,
            floor,
            lookahead: None,
            proposed: JointVector::zeros(0),
            candidate: JointVector::zeros(0),
            interventions: 0,
            steps: 0,
        })
    }

    /// The wrapped policy.
    pub fn inner(&self) -> &P {
        &self.inner
    }

    /// The clearance floor, m.
    pub fn floor(&self) -> Real {
        self.floor
    }

    /// Steps since the last reset at which the shield replaced the proposed `phi_dot`, and all steps.
    pub fn interventions(&self) -> (usize, usize) {
        (self.interventions, self.steps)
    }

    /// The smallest signed distance over the coming period's sub-steps under `phi_dot` (clipped as
    /// the simulator clips), m: negative in contact, so that of candidates that all collide the
    /// shallowest is chosen; `-inf` if the look-ahead fails (it is then never preferred).
    fn predict(lookahead: &mut Lookahead<K>, observation: &Observation<'_, K>, phi_dot: &JointVector) -> Real {
        let StepModel { dt, x_des, xdot_des, orientation, angular_velocity, .. } = observation.step;
        let target = Target::<K> { position: x_des, velocity: xdot_des, orientation, angular_velocity };
        let Lookahead { propagator, geometry, probe } = lookahead;
        K::copy_state(observation.state, probe);
        let robot = observation.robot;
        let mut min = Real::INFINITY;
        let report =
            K::step(propagator, robot, probe, &target, phi_dot, dt, |_, frames| {
                match K::min_signed_distance(geometry, robot, frames, observation.obstacles) {
                    Ok(d) => {
                        min = min.min(d);
                        ControlFlow::Continue(())
                    }
                    Err(_) => {
                        min = Real::NEG_INFINITY;
                        ControlFlow::Break(())
                    }
                }
            });
        if report.is_err() { Real::NEG_INFINITY } else { min }
    }
}

impl<K: RobotKind, P: NullSpacePolicy<K> + Clone> Clone for Shield<P, K> {
    /// A shield of the same floor around a copy of the policy (the look-ahead's buffers are made on
    /// first use).
    fn clone(&self) -> Self {
        Self {
            inner: self.inner.clone(),
            name: self.name.clone(),
            floor: self.floor,
            lookahead: None,
            proposed: JointVector::zeros(0),
            candidate: JointVector::zeros(0),
            interventions: 0,
            steps: 0,
        }
    }
}

impl<K: RobotKind, P: NullSpacePolicy<K>> NullSpacePolicy<K> for Shield<P, K> {
    fn name(&self) -> &str {
        &self.name
    }

    fn act(&mut self, observation: &Observation<'_, K>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        self.inner.act(observation, phi_dot)?;
        self.steps += 1;
        let robot = observation.robot;
        let joints = K::joints(robot);
        if self.lookahead.is_none() || self.proposed.len() != joints {
            let settings = K::geometry_config(&observation.scenario.robot);
            let geometry =
                K::geometry(robot, &GeometryConfig { safe_distance: observation.safe_distance, ..settings })?;
            self.lookahead = Some(Lookahead {
                propagator: K::propagator(robot, observation.step.propagation),
                geometry,
                probe: observation.state.clone(),
            });
            self.proposed = JointVector::zeros(joints);
            self.candidate = JointVector::zeros(joints);
        }
        let lookahead = self.lookahead.as_mut().expect("made above");
        let now = K::min_clearance(observation.clearances);
        let bound = observation.phi_max;
        if phi_dot.iter().any(|v| !v.is_finite()) {
            return Err(spacebot_planner::Error::Policy {
                policy: self.name.clone(),
                message: "the shielded policy proposed a phi_dot that is not finite".into(),
            });
        }
        for (p, v) in self.proposed.iter_mut().zip(phi_dot.iter()) {
            *p = v.clamp(-bound, bound);
        }
        let mut best = (Real::NEG_INFINITY, 0.0);
        for scale in CANDIDATE_SCALES {
            for (c, p) in self.candidate.iter_mut().zip(self.proposed.iter()) {
                *c = scale * p;
            }
            let predicted = Self::predict(lookahead, observation, &self.candidate);
            if predicted >= self.floor || predicted >= now - TOLERANCE {
                best = (predicted, scale);
                break;
            }
            if predicted > best.0 {
                best = (predicted, scale);
            }
        }
        let scale = best.1;
        if scale != 1.0 {
            self.interventions += 1;
        }
        for (out, p) in phi_dot.iter_mut().zip(self.proposed.iter()) {
            *out = scale * p;
        }
        Ok(())
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.interventions = 0;
        self.steps = 0;
    }

    fn decision_period(&self) -> usize {
        self.inner.decision_period()
    }
}
