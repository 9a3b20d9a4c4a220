//! The `moving` distribution of test episodes (issue 24; docs/decisions.md, "The moving distribution"):
//! the end-effector moves along a straight line while discs cross the arm at constant speed.
//!
//! An episode is drawn in four steps:
//!
//! 1. the start configuration by the `free` rule (joint angles uniform within the limits, a
//!    self-intersecting arm rejected), the base at [`BASE`];
//! 2. the end-effector task: a straight line of direction uniform in `[0, 2 pi)` and length uniform in
//!    [`LINE_LENGTH`] from the start point, on an LSPB profile of duration uniform in [`DURATION`] with a
//!    blend of [`BLEND_FRACTION`] of it. The run without avoidance (`phi_dot = 0`, no obstacle) over the
//!    `ceil(T / dt)` control steps must stop no joint at its limit, keep `J_f`'s smaller singular value at
//!    or above [`MIN_SINGULAR_VALUE`] and the end-effector within [`MAX_TRACKING_ERROR`] of its line,
//!    or the task is drawn again (up to [`TASK_TRIES`] times, then a new configuration);
//! 3. each obstacle: a disc of the paper's radius at constant velocity, speed uniform in [`SPEED`] and
//!    direction uniform, placed so that it passes through a point of a link (a link uniform in `1..n`, a
//!    point uniform along it) of the run without avoidance at a control step uniform in
//!    [`CROSSING`]`T`: so it comes within `d_s` of a link (it touches it) when nothing avoids it. It is
//!    rejected when it starts within `d_s` of any component, or when its path comes within `d_s` of the
//!    end-effector's line (no null motion can clear an obstacle there); up to [`OBSTACLE_TRIES`] tries
//!    each, then a new task;
//! 4. the episode is kept only if the run without avoidance, with every obstacle, collides (it does by
//!    construction; the check is the definition).
//!
//! The episode lasts `ceil(T / dt)` control steps and succeeds when nothing collides by then.

use rand::RngExt;
use rand::rngs::StdRng;
use spacebot_dyn::FreeFloatingRobot;
use spacebot_dyn::math::{JointVector, Real};
use spacebot_geom::{Clearances, RobotGeometry};

pub use crate::episode::moving_scenario as scenario;
use crate::episode::{Episode, Rejections, steps_of};
use crate::error::Result;
use crate::kind::{Coords, Planar, Point, RobotKind};
use crate::lspb::ObstacleMotion;
use crate::scenario::{Scenario, TaskSpec};
use crate::simulator::Simulator;

/// The end-effector line's length, m.
pub const LINE_LENGTH: (Real, Real) = (0.03, 0.10);
/// Its duration `T`, s.
pub const DURATION: (Real, Real) = (20.0, 60.0);
/// The LSPB blend time as a fraction of `T`.
pub const BLEND_FRACTION: Real = 0.2;
/// An obstacle's speed, m/s.
pub const SPEED: (Real, Real) = (0.001, 0.005);
/// When an obstacle crosses the arm, as fractions of `T`.
pub const CROSSING: (Real, Real) = (0.2, 0.9);
/// The smallest singular value of `J_f` the run without avoidance may reach, m/rad.
pub const MIN_SINGULAR_VALUE: Real = 0.02;
/// The largest end-effector tracking error the run without avoidance may reach, m.
pub const MAX_TRACKING_ERROR: Real = 0.001;
/// Tasks drawn per configuration.
pub const TASK_TRIES: usize = 10;
/// Placements tried per obstacle.
pub const OBSTACLE_TRIES: usize = 100;

/// The run without avoidance: each control step's frames, or `None` when it stops a joint at a limit,
/// nears a singularity or leaves its line.
fn free_run<K: RobotKind>(sim: &mut Simulator<K>, steps: usize) -> Result<Option<Vec<K::Frames>>> {
    let n = K::joints(sim.robot());
    let zero = JointVector::zeros(n);
    let mut run = Vec::with_capacity(steps + 1);
    for step in 0..=steps {
        let jacobian = sim.jacobian();
        let frames = K::frames(jacobian);
        if K::task_singular_value(sim.robot(), jacobian)? < MIN_SINGULAR_VALUE
            || (K::end_effector(frames) - sim.desired_position()).length() > MAX_TRACKING_ERROR
        {
            return Ok(None);
        }
        run.push(frames.clone());
        if step == steps {
            break;
        }
        if sim.advance(&zero)?.limit {
            return Ok(None);
        }
    }
    Ok(Some(run))
}

/// One `moving` episode of the plane with `count` obstacles from `rng` ([`draw_for`]).
///
/// # Errors
/// As [`draw_for`].
pub fn draw(
    robot: &FreeFloatingRobot,
    description: &spacebot_dyn::RobotDescription,
    geometry: &RobotGeometry,
    count: usize,
    rng: &mut StdRng,
    clearances: &mut Clearances,
    rejections: &mut Rejections,
) -> Result<Option<Episode>> {
    let scratch = (clearances, rejections);
    draw_for::<Planar>(robot, description, (geometry, geometry.config().safe_distance), count, rng, scratch)
}

/// One `moving` episode of a robot of any kind with `count` obstacles from `rng`, or `None` when the
/// configuration drawn admits none (draw again). `geometry` comes with its safe distance `d_s`;
/// `clearances` is scratch for `robot`, and the rejections are counted into `rejections`. The rule is
/// the module's; in space the line's direction is uniform on the sphere, the end-effector's
/// orientation is held, the smallest singular value is that of `diag(I, L I) J*`, a link's points
/// lie on its axis between its joint and the next, and an obstacle's path is rejected when it comes
/// within `d_s` of the end-effector's body at any control step of the run without avoidance.
///
/// # Errors
/// Numerical errors of the layers below.
pub fn draw_for<K: RobotKind>(
    robot: &K::Robot,
    description: &K::Description,
    (geometry, safe): (&K::Geometry, Real),
    count: usize,
    rng: &mut StdRng,
    (clearances, rejections): (&mut K::Clearances, &mut Rejections),
) -> Result<Option<Episode<K>>> {
    let n = K::joints(robot);
    let (q_min, q_max) = K::joint_limits(robot);
    let q: Vec<Real> = (0..n).map(|j| rng.random_range(q_min[j]..q_max[j])).collect();
    let base = K::episode_base(description);
    let state = K::state_at(&base, &q);
    let mut start_frames = K::frames_buffer(robot);
    K::update_frames(robot, &state, &mut start_frames)?;
    if K::self_intersects(robot, geometry, &start_frames)? {
        rejections.self_intersection += 1;
        return Ok(None);
    }
    let x0 = K::end_effector(&start_frames);
    let dt = K::default_dt(description);
    for _ in 0..TASK_TRIES {
        let direction = K::Point::random_unit(rng);
        let length = rng.random_range(LINE_LENGTH.0..LINE_LENGTH.1);
        let duration = rng.random_range(DURATION.0..DURATION.1);
        let end = x0 + direction * length;
        let task = TaskSpec::Line {
            end: K::Coords::from_point(end),
            duration,
            blend: BLEND_FRACTION * duration,
            end_rpy_deg: None,
        };
        let steps = steps_of(duration, dt);
        let bare = Episode::<K> { base, q: q.clone(), obstacles: vec![], task: Some(task), motions: vec![] };
        let mut sim = Simulator::new(scenario(description, &bare))?;
        let Some(run) = free_run(&mut sim, steps)? else {
            rejections.task_not_trackable += 1;
            continue;
        };
        let placing = Placing::<K> { robot, description, geometry, safe, run: &run, line: (x0, end), duration, dt };
        let mut motions = Vec::with_capacity(count);
        while motions.len() < count {
            let Some(motion) = placing.place(&start_frames, rng, clearances, rejections)? else {
                break;
            };
            motions.push(motion);
        }
        if motions.len() < count {
            continue;
        }
        let episode = Episode::<K> {
            base,
            q: q.clone(),
            obstacles: motions.iter().map(|m| K::Coords::from_point(m.position(0.0))).collect(),
            task: Some(task),
            motions,
        };
        // The definition: the run without avoidance collides.
        let mut check = Simulator::new(scenario(description, &episode))?;
        let (outcome, _) = check.run(&mut crate::ZeroPolicy)?;
        if !outcome.collided() {
            rejections.no_collision_without_avoidance += 1;
            continue;
        }
        return Ok(Some(episode));
    }
    Ok(None)
}

/// What placing an obstacle across the run without avoidance needs.
struct Placing<'a, K: RobotKind> {
    robot: &'a K::Robot,
    description: &'a K::Description,
    geometry: &'a K::Geometry,
    /// The safe distance `d_s`, m.
    safe: Real,
    /// The frames of each control step of the run without avoidance.
    run: &'a [K::Frames],
    /// The end-effector's line.
    line: (K::Point, K::Point),
    duration: Real,
    dt: Real,
}

impl<K: RobotKind> Placing<'_, K> {
    /// One obstacle crossing the run, or `None` after [`OBSTACLE_TRIES`] rejected placements.
    fn place(
        &self,
        start_frames: &K::Frames,
        rng: &mut StdRng,
        clearances: &mut K::Clearances,
        rejections: &mut Rejections,
    ) -> Result<Option<ObstacleMotion<K::Coords>>> {
        let safe = self.safe;
        let radius = K::obstacle_radius(self.description);
        let n = K::joints(self.robot);
        let last = self.run.len() - 1;
        for _ in 0..OBSTACLE_TRIES {
            let k = rng.random_range(((CROSSING.0 * last as Real) as usize)..=((CROSSING.1 * last as Real) as usize));
            let link = rng.random_range(0..n);
            let (a, b) = K::link_segment(&self.run[k], link + 1);
            let through = a + (b - a) * rng.random_range(0.0..1.0);
            let speed = rng.random_range(SPEED.0..SPEED.1);
            let velocity = K::Point::random_unit(rng) * speed;
            let t = k as Real * self.dt;
            let start = through - velocity * t;
            let end = start + velocity * self.duration;
            let obstacle = K::obstacle(start, radius);
            K::compute(self.geometry, self.robot, start_frames, std::slice::from_ref(&obstacle), clearances)?;
            if K::min_clearance(clearances) <= safe {
                rejections.near_robot_at_start += 1;
                continue;
            }
            if K::path_near_task(self.robot, self.run, self.dt, (start, velocity, end), radius, self.line, safe)? {
                rejections.near_end_effector_path += 1;
                continue;
            }
            let (start, end) = (K::Coords::from_point(start), K::Coords::from_point(end));
            return Ok(Some(ObstacleMotion::Linear { start, end, duration: self.duration }));
        }
        Ok(None)
    }
}

/// The neighbourhood of E5 (issue 24): both durations (the end-effector's line and the obstacle's
/// motion) within 10% of the calibrated 37.55 s, the obstacle's start and end points within 1 cm per
/// coordinate.
pub const E5_DURATION_SPREAD: Real = 0.1;
/// The spread of E5's obstacle points per coordinate, m.
pub const E5_POINT_SPREAD: Real = 0.01;

/// One member of the E5 family: the paper's scenario itself when `paper` (the first episode of set 0),
/// else one drawn near it, kept only if the run without avoidance still collides (`None` otherwise:
/// draw again).
///
/// # Errors
/// Numerical errors of the layers below.
pub fn e5_member(
    description: &spacebot_dyn::RobotDescription,
    paper: bool,
    rng: &mut StdRng,
    rejections: &mut Rejections,
) -> Result<Option<Episode>> {
    let e5 = Scenario::paper_dynamic();
    let (TaskSpec::Line { end, duration, blend, .. }, ObstacleMotion::Linear { start: a, end: b, duration: d }) =
        (e5.task, e5.obstacles[0].motion)
    else {
        unreachable!("E5 is a line and a linear obstacle")
    };
    let mut spread = |x: Real, s: Real| if paper { x } else { x + rng.random_range(-s..s) };
    let task_scale = spread(1.0, E5_DURATION_SPREAD);
    let obstacle_duration = d * spread(1.0, E5_DURATION_SPREAD);
    let start = [spread(a[0], E5_POINT_SPREAD), spread(a[1], E5_POINT_SPREAD)];
    let stop = [spread(b[0], E5_POINT_SPREAD), spread(b[1], E5_POINT_SPREAD)];
    let episode = Episode {
        base: [e5.initial.base.x, e5.initial.base.y, e5.initial.base.z],
        q: e5.initial.q.iter().copied().collect(),
        obstacles: vec![start],
        task: Some(TaskSpec::Line {
            end,
            duration: duration * task_scale,
            blend: blend * task_scale,
            end_rpy_deg: None,
        }),
        motions: vec![ObstacleMotion::Linear { start, end: stop, duration: obstacle_duration }],
    };
    let mut check = Simulator::new(scenario(description, &episode))?;
    let (outcome, _) = check.run(&mut crate::ZeroPolicy)?;
    if !outcome.collided() {
        rejections.no_collision_without_avoidance += 1;
        return Ok(None);
    }
    Ok(Some(episode))
}
