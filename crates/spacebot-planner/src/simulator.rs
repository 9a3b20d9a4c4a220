//! The closed-loop simulator: trajectory generator plus null-space module, combined by Eq. (4).

use std::ops::ControlFlow;
use std::path::Path;

use spacebot_dyn::math::{JointVector, Real};

use crate::error::{Error, Result};
use crate::kind::{Coords, Planar, Point, RobotKind, Target};
use crate::lspb::{EndEffectorTask, LineTrajectory, LspbProfile};
use crate::policy::{NullSpacePolicy, Observation, StepModel};
pub use crate::scenario::Termination;
use crate::scenario::{Scenario, TaskSpec};

/// A collision: when and which component (0 = base, `i` = link `i`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionEvent {
    /// Time of the first sub-step in contact, s.
    pub time: Real,
    /// The component.
    pub component: usize,
}

/// What one episode did: how it ended, and per-episode event counts and extremes.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Outcome {
    /// How it ended.
    pub termination: Termination,
    /// Control steps taken.
    pub steps: usize,
    /// The first collision, if any.
    pub collision: Option<CollisionEvent>,
    /// The first time some clearance fell below the safe distance, s (at control steps).
    pub first_breach: Option<Real>,
    /// The smallest clearance seen at any control step or sub-step, m.
    pub min_clearance: Real,
    /// Control steps (the start included) at which some clearance was below the safe distance.
    pub below_safe_steps: usize,
    /// The largest end-effector distance from its desired position at a control step, m.
    pub max_ee_error: Real,
    /// Control steps in which a joint was stopped at its limit by the task part.
    pub limit_steps: usize,
    /// Control steps begun at a singular state (`J_f` of rank below 2), where the null vector is
    /// undefined: a null-speed policy commands `phi_dot = 0` for those periods.
    pub singular_steps: usize,
    /// Sum over steps of the policy's wall time to produce `phi_dot`, s.
    pub policy_time: Real,
    /// Median policy time per step, s.
    pub policy_time_median: Real,
    /// The policy's time for the first step, s (a planner's planning latency).
    pub policy_time_first: Real,
    /// The 99th percentile of the policy's time per step, s (nearest rank).
    pub policy_time_p99: Real,
    /// The largest deviation `|x_e - x_des|` from the reference at any sub-step, m.
    pub max_deviation: Real,
    /// The root mean square of the deviation over the control steps, m.
    pub rms_deviation: Real,
    /// Time off the path: control steps with the deviation above [`crate::relaxed::RETURN_TOLERANCE`]
    /// times the period, s.
    pub time_off_path: Real,
    /// Relaxed regime: the time of relaxed success ([`crate::relaxed`]), s.
    pub success_time: Option<Real>,
    /// Relaxed regime: from the first time off the path to relaxed success, s (none if it never left
    /// the path or never came back).
    pub time_to_return: Option<Real>,
    /// Relaxed regime: the first time every clearance exceeded `d_s` with the tube held and no
    /// collision (a hold task), or the profile's end reached so (a task that moves), s.
    pub cleared: Option<Real>,
    /// Relaxed regime: the first sub-step outside the tube, s.
    pub tube_exit: Option<Real>,
    /// The largest change of the base's attitude from its start, rad.
    pub attitude_change: Real,
    /// What the policy's safety filter did, if it has one.
    pub filter: crate::FilterCounts,
}

impl Outcome {
    /// Whether the episode ended clear of every obstacle.
    pub fn success(&self) -> bool {
        self.termination == Termination::Clear
    }

    /// Whether it ended in a collision.
    pub fn collided(&self) -> bool {
        self.termination == Termination::Collision
    }
}

/// A recorded run: one row per control step (and the initial state), the CSV columns of SPEC section 10.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    columns: Vec<String>,
    data: Vec<Real>,
}

impl Trace {
    /// The columns of SPEC section 10 (the plane) or 12 (space): time, the base pose, the joints, the
    /// end-effector and its desired position, in space its orientation error, every obstacle's centre,
    /// every component's clearance.
    fn new<K: RobotKind>(joints: usize, obstacles: usize, capacity: usize) -> Self {
        let mut columns: Vec<String> = vec!["t".into()];
        columns.extend(K::BASE_COLUMNS.iter().map(|s| s.to_string()));
        columns.extend((1..=joints).map(|j| format!("q{j}")));
        columns.extend(K::AXES.iter().map(|a| format!("{a}_e")));
        columns.extend(K::AXES.iter().map(|a| format!("{a}_e_des")));
        if K::ORIENTED {
            columns.push("orientation_error".into());
        }
        for k in 1..=obstacles {
            columns.extend(K::AXES.iter().map(|a| format!("o{a}{k}")));
        }
        columns.push("clearance_base".into());
        columns.extend((1..=joints).map(|j| format!("clearance_link{j}")));
        let width = columns.len();
        Self { columns, data: Vec::with_capacity(capacity.min(4096) * width) }
    }

    /// The column names.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// The number of rows.
    pub fn rows(&self) -> usize {
        self.data.len() / self.columns.len()
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &[Real] {
        let w = self.columns.len();
        &self.data[i * w..(i + 1) * w]
    }

    /// The values of the column named `name`, if any.
    pub fn column(&self, name: &str) -> Option<Vec<Real>> {
        let c = self.columns.iter().position(|n| n == name)?;
        Some((0..self.rows()).map(|i| self.row(i)[c]).collect())
    }

    /// The CSV text: a header and one row per control step, numbers in Rust's round-trip `{}` format.
    pub fn to_csv(&self) -> String {
        let mut out = self.columns.join(",");
        out.push('\n');
        for i in 0..self.rows() {
            let row: Vec<String> = self.row(i).iter().map(|v| format!("{v}")).collect();
            out.push_str(&row.join(","));
            out.push('\n');
        }
        out
    }

    /// Writes the CSV atomically.
    ///
    /// # Errors
    /// [`Error::Io`].
    pub fn write_csv(&self, path: &Path) -> Result<()> {
        spacebot_dyn::write_atomic(path, self.to_csv().as_bytes())
            .map_err(|source| Error::Io { path: path.display().to_string(), source })
    }
}

/// The relaxed regime's record of a run so far ([`crate::relaxed`]): updated at every sub-step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RelaxedTrack {
    /// Whether something collided.
    pub collided: bool,
    /// The first time outside the tube, s.
    pub tube_exit: Option<Real>,
    /// The time of relaxed success, s.
    pub success_at: Option<Real>,
    /// The first time "cleared" ([`Outcome::cleared`]), s.
    pub cleared_at: Option<Real>,
    /// The largest deviation from the reference, m.
    pub max_deviation: Real,
}

impl RelaxedTrack {
    /// Takes in the state at time `t`: its deviation `deviation` from the reference (m), whether
    /// something collides, and whether every clearance exceeds `d_s`. Nothing after success counts.
    fn update<K: RobotKind>(
        &mut self,
        scenario: &Scenario<K>,
        t: Real,
        deviation: Real,
        collides: bool,
        all_clear: bool,
    ) {
        use crate::relaxed::{RETURN_TOLERANCE, TUBE_TOLERANCE};
        if self.success_at.is_some() {
            return;
        }
        self.max_deviation = self.max_deviation.max(deviation);
        self.collided |= collides;
        let delta = scenario.delta;
        if delta == 0.0 {
            return;
        }
        if self.tube_exit.is_none() && deviation > delta + TUBE_TOLERANCE {
            self.tube_exit = Some(t);
        }
        if self.collided || self.tube_exit.is_some() {
            return;
        }
        let (cleared, done) = match scenario.task {
            TaskSpec::Hold => (all_clear, all_clear && deviation <= RETURN_TOLERANCE),
            TaskSpec::Line { duration, .. } => {
                let ended = t >= duration - 1e-9;
                (ended, ended && deviation <= RETURN_TOLERANCE)
            }
        };
        if cleared && self.cleared_at.is_none() {
            self.cleared_at = Some(t);
        }
        if done && scenario.ends_on_success() {
            self.success_at = Some(t);
        }
    }
}

/// Runs a scenario in closed loop with a null-space policy: one simulator for every kind of robot
/// ([`RobotKind`]; the plane by default).
pub struct Simulator<K: RobotKind = Planar> {
    scenario: Scenario<K>,
    robot: K::Robot,
    geometry: K::Geometry,
    task: EndEffectorTask<K::Point>,
    /// Also holds the generalized Jacobian of the current state (evaluated by the last step or by
    /// `observe`).
    propagator: K::Propagator,
    clearances: K::Clearances,
    sub_clearances: K::Clearances,
    obstacles: Vec<K::Obstacle>,
    state: K::State,
    qdot: JointVector,
    phi: JointVector,
    hold_point: K::Point,
    /// The task's orientation at the start: the end-effector's (nothing in the plane).
    orientation: K::Orientation,
    /// The orientation a line's end turns it to (`end_rpy_deg`; none: held).
    end_orientation: Option<K::Orientation>,
    policy_times: Vec<Real>,
    time: Real,
    /// Control periods since the last reset.
    steps: usize,
    /// The relaxed regime's shift `s` of the tracked reference, m (zero at `delta = 0`).
    shift: K::Point,
    /// The rate of the shift applied in the last period, m/s.
    v_dev: K::Point,
    track: RelaxedTrack,
}

impl<K: RobotKind> Simulator<K> {
    /// Validates the scenario, prepares every buffer and observes the start: its kinematics and
    /// clearances are ready before the first step, as after [`Simulator::reset`].
    ///
    /// # Errors
    /// The scenario's validation errors; numerical errors of the start's kinematics and distances.
    pub fn new(scenario: Scenario<K>) -> Result<Self> {
        scenario.validate()?;
        let robot = K::robot(&scenario.robot)?;
        let geometry = K::geometry(&robot, &scenario.geometry)?;
        let mut propagator = K::propagator(&robot, scenario.propagation);
        let frames = K::frames(K::evaluate(&mut propagator, &robot, &scenario.initial)?);
        let (start, orientation) = (K::end_effector(frames), K::orientation(frames));
        let task = match scenario.task {
            TaskSpec::Hold => EndEffectorTask::Hold,
            TaskSpec::Line { end, duration, blend, .. } => EndEffectorTask::Line(LineTrajectory {
                start,
                end: end.point(),
                profile: LspbProfile::new(duration, blend)?,
            }),
        };
        let end_orientation = match scenario.task {
            TaskSpec::Line { end_rpy_deg: Some(rpy), .. } => Some(K::orientation_from_rpy(rpy)?),
            _ => None,
        };
        let n = K::joints(&robot);
        let obstacles = scenario.obstacles.iter().map(|o| K::obstacle(o.motion.position(0.0), o.radius)).collect();
        let mut sim = Self {
            propagator,
            clearances: K::clearances(&robot),
            sub_clearances: K::clearances(&robot),
            state: scenario.initial.clone(),
            qdot: JointVector::zeros(n),
            phi: JointVector::zeros(n),
            hold_point: start,
            orientation,
            end_orientation,
            policy_times: Vec::with_capacity(scenario.steps.min(4096)),
            time: 0.0,
            steps: 0,
            shift: K::Point::origin(),
            v_dev: K::Point::origin(),
            track: RelaxedTrack::default(),
            obstacles,
            geometry,
            task,
            robot,
            scenario,
        };
        sim.observe()?;
        Ok(sim)
    }

    /// The robot model.
    pub fn robot(&self) -> &K::Robot {
        &self.robot
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario<K> {
        &self.scenario
    }

    /// The current state.
    pub fn state(&self) -> &K::State {
        &self.state
    }

    /// The desired end-effector position at `t` and the velocity held over the period that starts at `t`:
    /// the secant `(x_des(t + dt) - x_des(t)) / dt`, so that the held motion reaches the next desired point
    /// exactly at the end of the period (holding the instantaneous velocity instead would lag by
    /// `a dt / (2 K_e)` through every blend).
    fn desired(&self, t: Real) -> (K::Point, K::Point) {
        match &self.task {
            EndEffectorTask::Hold => (self.hold_point, K::Point::origin()),
            EndEffectorTask::Line(line) => {
                let dt = self.scenario.dt;
                let now = line.position(t);
                (now, (line.position(t + dt) - now) / dt)
            }
        }
    }

    /// The task's orientation at `t` and the angular velocity held over the period that starts at `t`
    /// (the secant, as for the position): a slerp from the start to a line's end orientation on the
    /// line's profile, or the start's held.
    fn desired_orientation(&self, t: Real) -> (K::Orientation, spacebot_dyn::math::Vec3) {
        match (&self.task, &self.end_orientation) {
            (EndEffectorTask::Line(line), Some(end)) => {
                let dt = self.scenario.dt;
                let now = K::slerp(&self.orientation, end, line.profile.position(t));
                let next = K::slerp(&self.orientation, end, line.profile.position(t + dt));
                (now, K::angular_rate(&now, &next, dt))
            }
            _ => (self.orientation, spacebot_dyn::math::Vec3::zeros()),
        }
    }

    fn place_obstacles(obstacles: &mut [K::Obstacle], scenario: &Scenario<K>, t: Real) {
        for (o, spec) in obstacles.iter_mut().zip(&scenario.obstacles) {
            K::set_center(o, spec.motion.position(t));
        }
    }

    /// An empty trace with this scenario's columns, for [`Simulator::record`].
    pub fn new_trace(&self) -> Trace {
        Trace::new::<K>(K::joints(&self.robot), self.scenario.obstacles.len(), self.scenario.steps + 1)
    }

    /// Appends the current state as one row of `trace` (made by [`Simulator::new_trace`] of this
    /// simulator's scenario): the row [`Simulator::run`] records after every control period.
    pub fn record(&self, trace: &mut Trace) {
        let t = self.time;
        let frames = K::frames(K::jacobian(&self.propagator));
        let (x_des, _) = self.desired(t);
        let d = &mut trace.data;
        d.push(t);
        K::push_base(&self.state, d);
        d.extend(K::q(&self.state).iter());
        d.extend(K::end_effector(frames).coords());
        d.extend(x_des.coords());
        d.extend(K::orientation_error(frames, &self.desired_orientation(t).0));
        for o in &self.obstacles {
            d.extend(K::center(o).coords());
        }
        d.extend(K::component_clearances(&self.clearances));
    }

    /// Puts the robot back to the scenario's initial state at `t = 0` and observes it.
    ///
    /// # Errors
    /// Numerical errors of the layers below.
    pub fn reset(&mut self) -> Result<()> {
        self.state = self.scenario.initial.clone();
        self.qdot.fill(0.0);
        self.time = 0.0;
        self.steps = 0;
        self.shift = K::Point::origin();
        self.v_dev = K::Point::origin();
        self.track = RelaxedTrack::default();
        (self.hold_point, self.orientation) = self.scenario_start()?;
        self.observe()
    }

    /// Where the run is: the state, the last command, the time and the step count (the scenario fixes
    /// everything else). [`Simulator::restore`] continues from it exactly as the run would have.
    pub fn snapshot(&self) -> Snapshot<K> {
        Snapshot {
            state: self.state.clone(),
            qdot: self.qdot.clone(),
            time: self.time,
            steps: self.steps,
            shift: self.shift,
            v_dev: self.v_dev,
            track: self.track,
        }
    }

    /// [`Simulator::snapshot`] written into `out`, without allocating when `out` was taken from a
    /// simulator of the same robot (a search's node buffers).
    pub fn snapshot_into(&self, out: &mut Snapshot<K>) {
        K::copy_state(&self.state, &mut out.state);
        if out.qdot.len() == self.qdot.len() {
            out.qdot.copy_from(&self.qdot);
        } else {
            out.qdot = self.qdot.clone();
        }
        out.time = self.time;
        out.steps = self.steps;
        out.shift = self.shift;
        out.v_dev = self.v_dev;
        out.track = self.track;
    }

    /// Replaces how obstacle `j` moves: a planner's model of the scene (`mpc` moves each obstacle on at
    /// its measured velocity). It takes effect at the next observation ([`Simulator::restore`], a
    /// period).
    ///
    /// # Errors
    /// [`Error::InvalidScenario`] for an obstacle that does not exist.
    pub fn set_obstacle_motion(&mut self, j: usize, motion: crate::lspb::ObstacleMotion<K::Coords>) -> Result<()> {
        let count = self.scenario.obstacles.len();
        let spec = self.scenario.obstacles.get_mut(j).ok_or_else(|| Error::InvalidScenario {
            message: format!("obstacle {j} does not exist (the scenario has {count})"),
        })?;
        spec.motion = motion;
        Ok(())
    }

    /// Continues from `snapshot` (of this simulator's scenario): a look-ahead or a search restores the
    /// runs it branches from. The kinematics and distances are those of the snapshot's state.
    ///
    /// # Errors
    /// [`Error::Dyn`] for a snapshot of another robot or a state outside the joint limits.
    pub fn restore(&mut self, snapshot: &Snapshot<K>) -> Result<()> {
        K::check_state(&self.robot, &snapshot.state)?;
        if snapshot.qdot.len() != self.qdot.len() {
            return Err(spacebot_dyn::Error::DimensionMismatch {
                what: "snapshot command",
                expected: self.qdot.len(),
                got: snapshot.qdot.len(),
            }
            .into());
        }
        K::copy_state(&snapshot.state, &mut self.state);
        self.qdot.copy_from(&snapshot.qdot);
        self.time = snapshot.time;
        self.steps = snapshot.steps;
        self.shift = snapshot.shift;
        self.v_dev = snapshot.v_dev;
        self.track = snapshot.track;
        self.observe()
    }

    /// Starts a new episode of the same robot and timing from `initial`, with static obstacles at
    /// `obstacles` (m) of the robot's obstacle radius (the paper's in the plane): the reset of the RL
    /// environment. The end-effector task becomes "hold".
    ///
    /// # Errors
    /// [`Error::Dyn`] for a state of the wrong length, non-finite or outside the joint limits.
    pub fn reset_episode(&mut self, initial: K::State, obstacles: &[K::Point]) -> Result<()> {
        K::check_state(&self.robot, &initial)?;
        K::check_configuration(&self.robot, K::q(&initial))?;
        self.scenario.initial = initial;
        self.scenario.task = TaskSpec::Hold;
        self.task = EndEffectorTask::Hold;
        let radius = K::obstacle_radius(&self.scenario.robot);
        self.scenario.obstacles = obstacles
            .iter()
            .map(|p| crate::scenario::ObstacleSpec {
                radius,
                motion: crate::lspb::ObstacleMotion::Static { position: K::Coords::from_point(*p) },
            })
            .collect();
        self.obstacles = obstacles.iter().map(|p| K::obstacle(*p, radius)).collect();
        self.reset()
    }

    /// Places the obstacles at the current time and computes the kinematics and distances of the state,
    /// and takes the state into the relaxed regime's record.
    fn observe(&mut self) -> Result<()> {
        Self::place_obstacles(&mut self.obstacles, &self.scenario, self.time);
        // A cache hit after a step: the propagator evaluated the state the step ended in.
        let jacobian = K::evaluate(&mut self.propagator, &self.robot, &self.state)?;
        let frames = K::frames(jacobian);
        K::compute(&self.geometry, &self.robot, frames, &self.obstacles, &mut self.clearances)?;
        let deviation = (K::end_effector(frames) - self.desired(self.time).0).length();
        let all_clear = K::all_clear(&self.clearances, self.scenario.geometry.safe_distance);
        let collision = K::colliding_component(&self.clearances).is_some();
        self.track.update(&self.scenario, self.time, deviation, collision, all_clear);
        Ok(())
    }

    /// The end-effector's pose at the scenario's initial state (the hold task's point, the orientation
    /// the task holds).
    fn scenario_start(&mut self) -> Result<(K::Point, K::Orientation)> {
        let frames = K::frames(K::evaluate(&mut self.propagator, &self.robot, &self.scenario.initial)?);
        Ok((K::end_effector(frames), K::orientation(frames)))
    }

    /// The relaxed regime's shift `s` of the tracked reference now, m.
    pub fn shift(&self) -> K::Point {
        self.shift
    }

    /// The relaxed regime's record of the run so far.
    pub fn relaxed_track(&self) -> &RelaxedTrack {
        &self.track
    }

    /// The deviation `|x_e - x_des|` of the end-effector from its reference now, m.
    pub fn deviation(&self) -> Real {
        (K::end_effector(K::frames(K::jacobian(&self.propagator))) - self.desired(self.time).0).length()
    }

    /// Time since the start of the scenario, s.
    pub fn time(&self) -> Real {
        self.time
    }

    /// The distances at the current state.
    pub fn clearances(&self) -> &K::Clearances {
        &self.clearances
    }

    /// The generalized Jacobian at the current state.
    pub fn jacobian(&self) -> &K::Jacobian {
        K::jacobian(&self.propagator)
    }

    /// What the null-space module sees now.
    pub fn observation(&self) -> Observation<'_, K> {
        let (reference, xdot_des) = self.desired(self.time);
        let x_des = self.tracked(reference);
        let (orientation, angular_velocity) = self.desired_orientation(self.time);
        Observation {
            time: self.time,
            robot: &self.robot,
            state: &self.state,
            qdot: &self.qdot,
            clearances: &self.clearances,
            obstacles: &self.obstacles,
            jacobian: K::jacobian(&self.propagator),
            phi_max: self.scenario.phi_max,
            safe_distance: self.scenario.geometry.safe_distance,
            step: StepModel {
                dt: self.scenario.dt,
                propagation: self.scenario.propagation,
                x_des,
                xdot_des,
                reference,
                orientation,
                angular_velocity,
            },
            scenario: &self.scenario,
            tube: self.scenario.delta,
            shift: self.shift,
            v_dev: self.v_dev,
        }
    }

    /// The point the closed loop tracks for the reference point `reference`: shifted by `s` in the
    /// relaxed regime, the reference itself (untouched, bit for bit) at `delta = 0`.
    fn tracked(&self, reference: K::Point) -> K::Point {
        if self.scenario.delta > 0.0 { reference + self.shift } else { reference }
    }

    /// The desired end-effector position now, m.
    pub fn desired_position(&self) -> K::Point {
        self.desired(self.time).0
    }

    /// Advances one control period with the null-space velocity `phi_dot` (rad/s, clipped to the bounds):
    /// Eq. (4) with `K_e`, mode (b) propagation, collisions checked at every sub-step with the obstacles
    /// at the sub-step's time; then observes the new state. With `stop_on_collision` a collision ends the
    /// period at the sub-step where it happened.
    ///
    /// # Errors
    /// [`Error::Policy`] for a `phi_dot` that is not a finite joint vector; numerical errors below.
    pub fn advance(&mut self, phi_dot: &JointVector) -> Result<Period> {
        self.advance_relaxed(phi_dot, K::Point::origin())
    }

    /// As [`Simulator::advance`] with the relaxed command (`phi_dot`, `v_dev`) of SPEC section 11: for
    /// `delta > 0` the closed loop tracks the shifted reference `x_des + s`, `s` moving at `v_dev` (m/s,
    /// scaled down to [`crate::relaxed::V_DEV_MAX`]) over the period; at `delta = 0` `v_dev` is
    /// ignored. The deviation from `x_des`, the tube and relaxed success are checked at every sub-step.
    ///
    /// # Errors
    /// As [`Simulator::advance`]; [`Error::Policy`] for a non-finite `v_dev`.
    pub fn advance_relaxed(&mut self, phi_dot: &JointVector, v_dev: K::Point) -> Result<Period> {
        if phi_dot.len() != K::joints(&self.robot) || phi_dot.iter().any(|v| !v.is_finite()) {
            return Err(Error::Policy {
                policy: "caller".into(),
                message: "phi_dot is not a finite joint vector".into(),
            });
        }
        if !v_dev.is_finite() {
            return Err(Error::Policy { policy: "caller".into(), message: format!("v_dev = {v_dev:?} is not finite") });
        }
        let bound = self.scenario.phi_max;
        for (p, v) in self.phi.iter_mut().zip(phi_dot.iter()) {
            *p = v.clamp(-bound, bound);
        }
        let relaxed = self.scenario.delta > 0.0;
        self.v_dev = if relaxed { crate::relaxed::clamp_rate(v_dev) } else { K::Point::origin() };
        let t = self.time;
        let (reference, xdot_des) = self.desired(t);
        let x_des = self.tracked(reference);
        let xdot_tracked = if relaxed { xdot_des + self.v_dev } else { xdot_des };
        let (orientation, angular_velocity) = self.desired_orientation(t);
        let target = Target { position: x_des, velocity: xdot_tracked, orientation, angular_velocity };
        let (geometry, robot, obstacles, sub_clearances) =
            (&self.geometry, &self.robot, &mut self.obstacles, &mut self.sub_clearances);
        let scenario = &self.scenario;
        let track = &mut self.track;
        let mut collision: Option<CollisionEvent> = None;
        let mut min_clearance = Real::INFINITY;
        let report =
            K::step(&mut self.propagator, robot, &mut self.state, &target, &self.phi, scenario.dt, |time, frames| {
                // Nothing after relaxed success counts: the episode ended there.
                if track.success_at.is_some() {
                    return ControlFlow::Continue(());
                }
                Self::place_obstacles(obstacles, scenario, t + time);
                // The exact minimum over every component and obstacle, with the exact distance skipped
                // for pairs that a conservative bound shows cannot be it; all distances only on contact.
                let Ok(nearest) = K::min_signed_distance(geometry, robot, frames, obstacles) else {
                    return ControlFlow::Break(());
                };
                min_clearance = min_clearance.min(nearest.max(0.0));
                if collision.is_none() && nearest <= 0.0 {
                    if K::compute(geometry, robot, frames, obstacles, sub_clearances).is_err() {
                        return ControlFlow::Break(());
                    }
                    let component = K::colliding_component(sub_clearances).unwrap_or(0);
                    collision = Some(CollisionEvent { time: t + time, component });
                    if scenario.stop_on_collision {
                        track.collided = true;
                        return ControlFlow::Break(());
                    }
                }
                let deviation = (K::end_effector(frames) - (reference + xdot_des * time)).length();
                let all_clear = nearest > scenario.geometry.safe_distance;
                track.update(scenario, t + time, deviation, nearest <= 0.0, all_clear);
                ControlFlow::Continue(())
            })?;
        self.qdot.copy_from(K::command_at_start(&self.propagator));
        self.time = if report.stopped { collision.map(|c| c.time).unwrap_or(t + scenario.dt) } else { t + scenario.dt };
        if relaxed {
            self.shift += self.v_dev * (self.time - t);
        }
        self.steps += 1;
        self.observe()?;
        Ok(Period { collision, stopped: report.stopped, limit: report.limit.is_some(), min_clearance })
    }

    /// Control periods since the last reset.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The one rule that ends an episode, applied at the start and after every control period
    /// (`period`, the one just taken): a collision in the period or at the current state ends it with
    /// `stop_on_collision`; otherwise every clearance above the safe distance ends it with
    /// `stop_when_clear`; otherwise the scenario's step budget does. `None` while it goes on. The
    /// closed-loop run, the RL environment, the evaluation, the distillation and the trainer's test
    /// episodes all end their episodes by it.
    pub fn termination(&self, period: Option<&Period>) -> Option<Termination> {
        let collided =
            period.is_some_and(|p| p.collision.is_some()) || K::colliding_component(&self.clearances).is_some();
        if self.scenario.delta > 0.0 {
            // Relaxed success is decided at the sub-step where it happens (nothing after it counts).
            return if self.track.success_at.is_some() {
                Some(Termination::Clear)
            } else if collided && self.scenario.stop_on_collision {
                Some(Termination::Collision)
            } else if self.track.tube_exit.is_some() {
                Some(Termination::TubeExit)
            } else if self.steps >= self.scenario.steps {
                Some(Termination::Timeout)
            } else {
                None
            };
        }
        if collided && self.scenario.stop_on_collision {
            Some(Termination::Collision)
        } else if self.scenario.stop_when_clear && K::all_clear(&self.clearances, self.scenario.geometry.safe_distance)
        {
            Some(Termination::Clear)
        } else if self.steps >= self.scenario.steps {
            Some(Termination::Timeout)
        } else {
            None
        }
    }

    /// The policy's time for each step of the last [`Simulator::run`], s, sorted (its latency
    /// distribution).
    pub fn policy_times(&self) -> &[Real] {
        &self.policy_times
    }

    /// The null-space velocity actually applied in the last period (after clipping), rad/s.
    pub fn applied_phi(&self) -> &JointVector {
        &self.phi
    }

    /// Runs the scenario from its initial state with `policy` until [`Simulator::termination`] ends it,
    /// returning the outcome and the trace.
    ///
    /// # Errors
    /// Policy errors and numerical errors of the layers below.
    pub fn run(&mut self, policy: &mut dyn NullSpacePolicy<K>) -> Result<(Outcome, Trace)> {
        self.reset()?;
        self.policy_times.clear();
        policy.reset();
        let safe = self.scenario.geometry.safe_distance;
        let mut trace = self.new_trace();
        let mut outcome = Outcome {
            termination: Termination::Timeout,
            steps: 0,
            collision: None,
            first_breach: None,
            min_clearance: Real::INFINITY,
            below_safe_steps: 0,
            max_ee_error: 0.0,
            limit_steps: 0,
            singular_steps: 0,
            policy_time: 0.0,
            policy_time_median: 0.0,
            policy_time_first: 0.0,
            policy_time_p99: 0.0,
            max_deviation: 0.0,
            rms_deviation: 0.0,
            time_off_path: 0.0,
            success_time: None,
            time_to_return: None,
            cleared: None,
            tube_exit: None,
            attitude_change: 0.0,
            filter: crate::FilterCounts::default(),
        };
        let mut action = JointVector::zeros(K::joints(&self.robot));
        let mut v_dev = K::Point::origin();
        let start = self.state.clone();
        let (mut squares, mut rows, mut first_off) = (0.0, 0usize, None);
        loop {
            let t = self.time;
            self.record(&mut trace);
            let x_des = self.desired_position();
            let min = K::min_clearance(&self.clearances);
            outcome.min_clearance = outcome.min_clearance.min(min);
            let deviation = (K::end_effector(K::frames(K::jacobian(&self.propagator))) - x_des).length();
            outcome.max_ee_error = outcome.max_ee_error.max(deviation);
            outcome.attitude_change = outcome.attitude_change.max(K::attitude_change(&start, &self.state));
            squares += deviation * deviation;
            rows += 1;
            if deviation > crate::relaxed::RETURN_TOLERANCE {
                outcome.time_off_path += self.scenario.dt;
                first_off.get_or_insert(t);
            }
            if min < safe {
                outcome.below_safe_steps += 1;
                if outcome.first_breach.is_none() {
                    outcome.first_breach = Some(t);
                }
            }
            if outcome.collision.is_none()
                && let Some(component) = K::colliding_component(&self.clearances)
            {
                outcome.collision = Some(CollisionEvent { time: t, component });
            }
            if let Some(end) = self.termination(None) {
                outcome.termination = end;
                break;
            }
            outcome.singular_steps += usize::from(K::rank(K::jacobian(&self.propagator)) < K::TASK_RANK);
            let started = std::time::Instant::now();
            policy.act_relaxed(&self.observation(), &mut action, &mut v_dev)?;
            self.policy_times.push(started.elapsed().as_secs_f64());
            let period = self.advance_relaxed(&action, v_dev).map_err(|e| match e {
                Error::Policy { message, .. } => Error::Policy { policy: policy.name().into(), message },
                other => other,
            })?;
            outcome.min_clearance = outcome.min_clearance.min(period.min_clearance);
            outcome.limit_steps += usize::from(period.limit);
            outcome.steps = self.steps;
            if outcome.collision.is_none() {
                outcome.collision = period.collision;
            }
            if period.stopped {
                // Stopped inside the period by a collision: record the state where it happened.
                self.record(&mut trace);
                outcome.termination = Termination::Collision;
                break;
            }
        }
        outcome.policy_time = self.policy_times.iter().sum();
        outcome.policy_time_first = self.policy_times.first().copied().unwrap_or(0.0);
        outcome.policy_time_median = median(&mut self.policy_times);
        outcome.policy_time_p99 = percentile_sorted(&self.policy_times, 0.99);
        outcome.max_deviation = self.track.max_deviation;
        outcome.rms_deviation = (squares / rows.max(1) as Real).sqrt();
        outcome.success_time = self.track.success_at;
        outcome.time_to_return = self.track.success_at.zip(first_off).map(|(back, off)| back - off);
        outcome.cleared = self.track.cleared_at;
        outcome.tube_exit = self.track.tube_exit;
        outcome.filter = policy.filter_counts();
        Ok((outcome, trace))
    }
}

/// The nearest-rank percentile `p` (in `[0, 1]`) of sorted `values`; 0 for none.
pub fn percentile_sorted(values: &[Real], p: Real) -> Real {
    if values.is_empty() {
        return 0.0;
    }
    let rank = (p * values.len() as Real).ceil() as usize;
    values[rank.clamp(1, values.len()) - 1]
}

/// A point of a run to continue from ([`Simulator::snapshot`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot<K: RobotKind = Planar> {
    /// Base pose and joint angles.
    pub state: K::State,
    /// The last joint-rate command.
    pub qdot: JointVector,
    /// Time since the start, s.
    pub time: Real,
    /// Control steps taken.
    pub steps: usize,
    /// The relaxed regime's shift of the tracked reference, m.
    pub shift: K::Point,
    /// The shift's rate over the last period, m/s.
    pub v_dev: K::Point,
    /// The relaxed regime's record so far.
    pub track: RelaxedTrack,
}

/// What one control period did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Period {
    /// The first collision in the period, if any.
    pub collision: Option<CollisionEvent>,
    /// Whether the period was cut short by a collision (`stop_on_collision`).
    pub stopped: bool,
    /// Whether a joint was stopped at its limit by the task part.
    pub limit: bool,
    /// The smallest clearance over the period's sub-steps, m.
    pub min_clearance: Real,
}

/// The median of `values` (sorted in place); 0 for none.
pub fn median(values: &mut [Real]) -> Real {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(|a, b| a.total_cmp(b));
    let m = values.len() / 2;
    if values.len() % 2 == 1 { values[m] } else { 0.5 * (values[m - 1] + values[m]) }
}
