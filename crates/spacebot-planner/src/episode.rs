//! One episode and the rules every distribution draws by: the start state and scenario of an
//! [`Episode`], the rejection counts, the base pose, and the self-intersection test. Both generators
//! ([`crate::episodes`] for the static distributions, [`crate::moving`] for the moving one) build on this
//! module; it depends on neither.

use serde::{Deserialize, Serialize};
use spacebot_dyn::math::{Real, Vec2};
use spacebot_geom::Obstacle;

use crate::kind::{Coords, Planar, RobotKind};

use crate::lspb::ObstacleMotion;
use crate::scenario::{ObstacleSpec, Scenario, TaskSpec};

/// One test episode: a start configuration and obstacle centres (every obstacle of the robot's
/// obstacle radius: the plane's 0.005 m); for a moving episode also the end-effector's line and each
/// obstacle's motion, in the scenario file's terms. Generic over the kind of robot (planar by
/// default): the base pose and the points have the kind's lengths, the file's form is the same.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound(serialize = "", deserialize = ""))]
pub struct Episode<K: RobotKind = Planar> {
    /// Base pose: `[x, y, theta]` in the plane, `[x, y, z, roll, pitch, yaw]` in space; m and rad.
    pub base: K::BasePose,
    /// Joint angles, rad.
    pub q: Vec<Real>,
    /// Obstacle centres (at the start, for moving ones), m.
    pub obstacles: Vec<K::Coords>,
    /// The end-effector task (absent: hold it where it starts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<TaskSpec<K::Coords>>,
    /// Each obstacle's motion (absent: static at `obstacles`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub motions: Vec<ObstacleMotion<K::Coords>>,
}

impl<K: RobotKind> Episode<K> {
    /// The start state.
    pub fn state(&self) -> K::State {
        K::state_at(&self.base, &self.q)
    }

    /// Whether the scene moves (a task or an obstacle motion).
    pub fn is_moving(&self) -> bool {
        self.task.is_some() || !self.motions.is_empty()
    }

    /// The scenario of the episode for `robot`: `steps` control steps for a static episode (stopped on
    /// collision or when clear), the line's for a moving one (stopped on collision).
    pub fn scenario(&self, robot: &K::Description, steps: usize) -> Scenario<K> {
        if self.is_moving() {
            moving_scenario(robot, self)
        } else {
            let centres: Vec<K::Point> = self.obstacles.iter().map(Coords::point).collect();
            Scenario::<K>::episode(robot.clone(), self.state(), &centres, steps)
        }
    }

    /// The obstacles at the start, of the robot's obstacle radius (the plane's discs of the paper's
    /// radius).
    pub fn obstacles_at_start(&self, robot: &K::Description) -> Vec<K::Obstacle> {
        let radius = K::obstacle_radius(robot);
        self.obstacles.iter().map(|o| K::obstacle(o.point(), radius)).collect()
    }
}

impl Episode {
    /// The obstacles as discs of the paper's radius (at the start, for moving ones).
    pub fn discs(&self) -> Vec<Obstacle> {
        self.obstacles
            .iter()
            .map(|o| Obstacle { center: Vec2::new(o[0], o[1]), radius: Obstacle::PAPER_RADIUS })
            .collect()
    }
}

/// Counts of rejected samples while generating a set.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rejections {
    /// Configurations rejected because the arm intersects itself or the base.
    pub self_intersection: usize,
    /// Obstacle samples with no link inside `(0, d_s)`.
    pub no_link_within_safe_distance: usize,
    /// Obstacle samples colliding with a component.
    pub collision: usize,
    /// Obstacle samples within `d_s` of the end-effector point (untestable by any null-space method).
    pub near_end_effector: usize,
    /// Moving: end-effector lines whose run without avoidance stopped a joint, neared a singularity or
    /// left the line.
    #[serde(default)]
    pub task_not_trackable: usize,
    /// Moving: obstacle placements starting within `d_s` of the robot.
    #[serde(default)]
    pub near_robot_at_start: usize,
    /// Moving: obstacle placements whose path comes within `d_s` of the end-effector's line.
    #[serde(default)]
    pub near_end_effector_path: usize,
    /// Moving: episodes whose run without avoidance did not collide.
    #[serde(default)]
    pub no_collision_without_avoidance: usize,
}

pub use crate::planar_rules::{BASE, self_intersects};

/// The scenario of a moving episode: its start, line and obstacle motions, run until the line ends
/// (success unless something collides first).
pub fn moving_scenario<K: RobotKind>(description: &K::Description, episode: &Episode<K>) -> Scenario<K> {
    let mut s = Scenario::<K>::episode(description.clone(), episode.state(), &[], 1);
    s.name = "moving-episode".into();
    if let Some(task) = episode.task {
        s.task = task;
        if let TaskSpec::Line { duration, .. } = task {
            s.steps = steps_of(duration, s.dt);
        }
    }
    let radius = K::obstacle_radius(description);
    s.obstacles = episode.motions.iter().map(|m| ObstacleSpec { radius, motion: *m }).collect();
    s.stop_when_clear = false;
    s
}

/// Control steps of `dt` s of a line of duration `t` s.
pub(crate) fn steps_of(t: Real, dt: Real) -> usize {
    (t / dt).ceil() as usize
}
