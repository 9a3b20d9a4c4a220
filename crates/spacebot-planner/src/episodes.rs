//! The seeded test-episode distributions of SPEC section 8 and `episodes.json`.

use std::path::Path;

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use spacebot_dyn::math::{JointVector, Real};
use spacebot_dyn::{Frames, FreeFloatingRobot, RobotState};
use spacebot_geom::{Clearances, Obstacle, RobotGeometry};

pub use crate::episode::{BASE, Episode, Rejections, self_intersects};
use crate::error::{Error, Result};
use crate::kind::{Coords, Planar, Point, RobotKind};
use crate::scenario::TaskSpec;

/// The named distributions of test episodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Distribution {
    /// `q` uniform within the joint limits.
    Free,
    /// `q = q_m0 + uniform(-45, 45) deg` per joint, clipped to the limits.
    NearStart,
    /// The end-effector on a line, obstacles crossing the arm at constant speed ([`crate::moving`]).
    Moving,
    /// E5, the paper's dynamic scenario, and scenarios drawn near it ([`crate::moving::e5_member`]).
    E5Family,
}

impl Distribution {
    /// `free` or `near-start`.
    pub fn name(self) -> &'static str {
        match self {
            Distribution::Free => "free",
            Distribution::NearStart => "near-start",
            Distribution::Moving => "moving",
            Distribution::E5Family => "e5-family",
        }
    }

    /// Whether the scene moves: the end-effector follows a line and the obstacles move, and an episode
    /// succeeds when nothing collides until the line ends (static episodes: when every clearance
    /// exceeds `d_s`).
    pub fn is_moving(self) -> bool {
        matches!(self, Distribution::Moving | Distribution::E5Family)
    }

    /// Parses `free`, `near-start` or `moving`.
    ///
    /// # Errors
    /// [`Error::InvalidScenario`] for any other name.
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "free" => Ok(Distribution::Free),
            "near-start" => Ok(Distribution::NearStart),
            "moving" => Ok(Distribution::Moving),
            "e5-family" => Ok(Distribution::E5Family),
            _ => Err(Error::InvalidScenario {
                message: format!("unknown distribution `{name}` (free, near-start, moving, e5-family)"),
            }),
        }
    }
}

/// A seeded set of episodes, the content of `episodes.json` (planar by default; a spatial robot's
/// set has the same form with its own base poses and 3-D points).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound(serialize = "", deserialize = ""))]
pub struct EpisodeSet<K: RobotKind = Planar> {
    /// `free` or `near-start`.
    pub distribution: Distribution,
    /// The seed the set was drawn with.
    pub seed: u64,
    /// Always `m, rad`.
    pub units: String,
    /// The episodes.
    pub episodes: Vec<Episode<K>>,
    /// What the generator rejected.
    #[serde(default)]
    pub rejections: Rejections,
}

pub use crate::planar_rules::Q_M0_DEG;

/// Places `count` obstacles around the arm of `frames` by the obstacle rule of SPEC section 8: each
/// uniform in the bounding box of the arm's joints and end-effector grown by `d_s + r_o`, accepted when
/// some link's clearance is in `(0, d_s)`, no component collides, and it is not within `d_s` of the
/// end-effector point. Up to 1,000 tries in all; `None` if they do not suffice (draw a new configuration).
/// The curriculum of the learning strategies uses this too.
///
/// # Errors
/// [`Error::Geom`] if `clearances` was sized for another robot.
pub fn place_obstacles(
    robot: &FreeFloatingRobot,
    frames: &Frames,
    geometry: &RobotGeometry,
    count: usize,
    rng: &mut StdRng,
    clearances: &mut Clearances,
    rejections: &mut Rejections,
) -> Result<Option<Vec<Obstacle>>> {
    let rule =
        ObstacleRule::<Planar> { geometry, safe: geometry.config().safe_distance, radius: Obstacle::PAPER_RADIUS };
    rule.place(robot, frames, count, rng, clearances, rejections)
}

/// The obstacle rule of SPEC section 8 for one kind of robot: its geometry, `d_s` and `r_o`.
pub struct ObstacleRule<'a, K: RobotKind> {
    /// The collision geometry.
    pub geometry: &'a K::Geometry,
    /// The safe distance `d_s`, m.
    pub safe: Real,
    /// The obstacles' radius `r_o`, m.
    pub radius: Real,
}

impl<K: RobotKind> ObstacleRule<'_, K> {
    /// [`place_obstacles`] for any kind: in space the box is the body origins' and the end-effector's,
    /// and "near the end-effector" is within `d_s` of its body ([`RobotKind::near_end_effector`]).
    ///
    /// # Errors
    /// As [`place_obstacles`].
    pub fn place(
        &self,
        robot: &K::Robot,
        frames: &K::Frames,
        count: usize,
        rng: &mut StdRng,
        clearances: &mut K::Clearances,
        rejections: &mut Rejections,
    ) -> Result<Option<Vec<K::Obstacle>>> {
        let safe = self.safe;
        let grow = safe + self.radius;
        let (mut lo, mut hi) = K::arm_box(frames);
        lo = lo - K::Point::splat(grow);
        hi += K::Point::splat(grow);
        let n = K::components(clearances) - 1;
        let mut placed: Vec<K::Obstacle> = Vec::with_capacity(count);
        let mut tries = 0;
        while placed.len() < count && tries < 1000 {
            tries += 1;
            let c = K::Point::from_fn(|d| rng.random_range(lo.coords()[d]..hi.coords()[d]));
            let candidate = K::obstacle(c, self.radius);
            if K::near_end_effector(self.geometry, robot, frames, &candidate, safe)? {
                rejections.near_end_effector += 1;
                continue;
            }
            K::compute(self.geometry, robot, frames, std::slice::from_ref(&candidate), clearances)?;
            if K::colliding_component(clearances).is_some() {
                rejections.collision += 1;
                continue;
            }
            let near_link = (1..=n).any(|i| {
                let d = K::nearest(clearances, i).clearance;
                d > 0.0 && d < safe
            });
            if !near_link {
                rejections.no_link_within_safe_distance += 1;
                continue;
            }
            placed.push(candidate);
        }
        Ok(if placed.len() == count { Some(placed) } else { None })
    }
}

/// `x` folded back into `[lo, hi]` by reflection at the bounds (clamped if it overshoots by more than
/// the width). The curriculum's walk uses it to stay within the joint limits: clipping instead would
/// park `q_m0` exactly at a limit, where the joint cannot move and most obstacles cannot be cleared.
pub fn reflect_into(x: Real, lo: Real, hi: Real) -> Real {
    let folded = if x > hi {
        2.0 * hi - x
    } else if x < lo {
        2.0 * lo - x
    } else {
        x
    };
    folded.clamp(lo, hi)
}

/// One step of the curriculum's walk of the start configuration (Algorithm 1): `q + uniform(-step,
/// step)` per joint (`step_deg` degrees), reflected at the joint limits; `q` itself if that
/// self-intersects. `frames` is scratch.
///
/// # Errors
/// [`Error::Dyn`] for a `q` of the wrong length.
pub fn curriculum_step(
    robot: &FreeFloatingRobot,
    geometry: &RobotGeometry,
    q: &[Real],
    step_deg: Real,
    rng: &mut StdRng,
    frames: &mut Frames,
) -> Result<Vec<Real>> {
    let step = step_deg.to_radians();
    let next: Vec<Real> = q
        .iter()
        .enumerate()
        .map(|(j, v)| {
            let d = if step > 0.0 { rng.random_range(-step..step) } else { 0.0 };
            reflect_into(v + d, robot.q_min()[j], robot.q_max()[j])
        })
        .collect();
    let state = RobotState::new(Vector3::new(BASE[0], BASE[1], BASE[2]), JointVector::from_column_slice(&next));
    robot.update_frames(&state, frames)?;
    Ok(if self_intersects(frames, geometry.config().base_half_size) { q.to_vec() } else { next })
}

/// An episode of the curriculum at the start configuration `q_m0` (the base at [`BASE`]) with
/// `obstacles` obstacles by the obstacle rule, drawn from `seed`. The rule may admit no obstacle around a
/// configuration (rare); then the configuration takes a curriculum step and placement is tried again,
/// up to 100 times (`None` after that). `frames` and `clearances` are scratch.
///
/// # Errors
/// [`Error::Dyn`] and [`Error::Geom`] for a `q_m0` or scratch that does not fit the robot.
pub fn curriculum_episode(
    robot: &FreeFloatingRobot,
    geometry: &RobotGeometry,
    (q_m0, obstacles, step_deg): (&[Real], usize, Real),
    seed: u64,
    frames: &mut Frames,
    clearances: &mut Clearances,
) -> Result<Option<Episode>> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut rejections = Rejections::default();
    let mut q = q_m0.to_vec();
    for _ in 0..100 {
        let state = RobotState::new(Vector3::new(BASE[0], BASE[1], BASE[2]), JointVector::from_column_slice(&q));
        robot.update_frames(&state, frames)?;
        if let Some(placed) =
            place_obstacles(robot, frames, geometry, obstacles, &mut rng, clearances, &mut rejections)?
        {
            return Ok(Some(Episode {
                base: BASE,
                q,
                obstacles: placed.iter().map(|o| [o.center.x, o.center.y]).collect(),
                task: None,
                motions: Vec::new(),
            }));
        }
        q = curriculum_step(robot, geometry, &q, step_deg, &mut rng, frames)?;
    }
    Ok(None)
}

/// Generates `count` episodes with `obstacles` obstacles each.
///
/// # Errors
/// [`Error::InvalidScenario`] if no valid episode can be placed after many attempts.
pub fn generate(
    robot: &FreeFloatingRobot,
    geometry: &RobotGeometry,
    distribution: Distribution,
    count: usize,
    obstacles: usize,
    seed: u64,
) -> Result<EpisodeSet> {
    let description = robot.description().clone();
    let mut clearances = Clearances::new(robot);
    let rule =
        ObstacleRule::<Planar> { geometry, safe: geometry.config().safe_distance, radius: Obstacle::PAPER_RADIUS };
    let mut drawer = StaticDrawer::<Planar>::new(robot, distribution)?;
    let mut e5_drawn = 0;
    draw_set(distribution, count, obstacles, seed, |rng, rejections| match distribution {
        Distribution::E5Family => {
            let drawn = crate::moving::e5_member(&description, e5_drawn == 0 && seed == 0, rng, rejections)?;
            e5_drawn += usize::from(drawn.is_some());
            Ok(drawn)
        }
        Distribution::Moving => {
            crate::moving::draw(robot, &description, geometry, obstacles, rng, &mut clearances, rejections)
        }
        Distribution::Free | Distribution::NearStart => {
            drawer.draw(robot, &rule, obstacles, rng, &mut clearances, rejections)
        }
    })
}

/// [`generate`] for any kind of robot: `free` and `near-start` by the same rules (docs/decisions.md,
/// "Spatial episodes"), the base at [`RobotKind::episode_base`], and `moving` by the rule of
/// [`crate::moving`] ([`crate::moving::draw_for`]). For a planar robot it draws the same episodes as
/// [`generate`].
///
/// # Errors
/// As [`generate`]; [`Error::InvalidScenario`] for `e5-family` on a spatial robot (E5's neighbourhood
/// is the planar scene's) and for `near-start` on a robot without `q_m0`.
pub fn generate_for<K: RobotKind>(
    robot: &K::Robot,
    geometry: &K::Geometry,
    distribution: Distribution,
    count: usize,
    obstacles: usize,
    seed: u64,
) -> Result<EpisodeSet<K>> {
    if distribution == Distribution::E5Family {
        return Err(Error::InvalidScenario {
            message: format!(
                "`{}` is the planar E5 scene's neighbourhood; a {} robot has `free`, `near-start` and `moving`",
                distribution.name(),
                K::NAME
            ),
        });
    }
    let description = K::description(robot);
    let config = K::geometry_config(description);
    let rule = ObstacleRule::<K> { geometry, safe: config.safe_distance, radius: K::obstacle_radius(description) };
    let mut clearances = K::clearances(robot);
    if distribution == Distribution::Moving {
        return draw_set(distribution, count, obstacles, seed, |rng, rejections| {
            let scratch = (&mut clearances, rejections);
            crate::moving::draw_for::<K>(robot, description, (geometry, config.safe_distance), obstacles, rng, scratch)
        });
    }
    let mut drawer = StaticDrawer::<K>::new(robot, distribution)?;
    draw_set(distribution, count, obstacles, seed, |rng, rejections| {
        drawer.draw(robot, &rule, obstacles, rng, &mut clearances, rejections)
    })
}

/// The episode generator of a kind of robot, every distribution it draws: [`generate`] in the plane
/// (`moving` and `e5-family` included), [`generate_for`] in space.
pub trait Generate: RobotKind {
    /// The `count` seeded episodes of `distribution` with `obstacles` obstacles each.
    ///
    /// # Errors
    /// The generator's errors; a distribution the kind does not draw, by name.
    fn generate(
        robot: &Self::Robot,
        geometry: &Self::Geometry,
        distribution: Distribution,
        count: usize,
        obstacles: usize,
        seed: u64,
    ) -> Result<EpisodeSet<Self>>;
}

impl Generate for Planar {
    fn generate(
        robot: &FreeFloatingRobot,
        geometry: &RobotGeometry,
        distribution: Distribution,
        count: usize,
        obstacles: usize,
        seed: u64,
    ) -> Result<EpisodeSet> {
        generate(robot, geometry, distribution, count, obstacles, seed)
    }
}

impl Generate for crate::kind::Spatial {
    fn generate(
        robot: &spacebot_dyn::spatial::SpatialRobot,
        geometry: &spacebot_geom::spatial::SpatialGeometry,
        distribution: Distribution,
        count: usize,
        obstacles: usize,
        seed: u64,
    ) -> Result<EpisodeSet<Self>> {
        generate_for::<Self>(robot, geometry, distribution, count, obstacles, seed)
    }
}

/// One static episode at a time: a configuration by the distribution's rule, then the obstacle rule.
struct StaticDrawer<K: RobotKind> {
    distribution: Distribution,
    /// The centre of `near-start` (rad), empty for the other distributions.
    centre: Vec<Real>,
    frames: K::Frames,
}

impl<K: RobotKind> StaticDrawer<K> {
    fn new(robot: &K::Robot, distribution: Distribution) -> Result<Self> {
        let centre = if distribution == Distribution::NearStart {
            K::near_start_centre(K::description(robot), K::joints(robot))?
        } else {
            Vec::new()
        };
        Ok(Self { distribution, centre, frames: K::frames_buffer(robot) })
    }

    /// One attempt: an episode, or none when the configuration intersects itself or admits no obstacles.
    fn draw(
        &mut self,
        robot: &K::Robot,
        rule: &ObstacleRule<'_, K>,
        obstacles: usize,
        rng: &mut StdRng,
        clearances: &mut K::Clearances,
        rejections: &mut Rejections,
    ) -> Result<Option<Episode<K>>> {
        let (q_min, q_max) = K::joint_limits(robot);
        let q: Vec<Real> = (0..K::joints(robot))
            .map(|j| {
                let (lo, hi) = (q_min[j], q_max[j]);
                match self.distribution {
                    Distribution::NearStart => {
                        (self.centre[j] + rng.random_range(-45f64.to_radians()..45f64.to_radians())).clamp(lo, hi)
                    }
                    _ => rng.random_range(lo..hi),
                }
            })
            .collect();
        let base = K::episode_base(K::description(robot));
        let state = K::state_at(&base, &q);
        K::update_frames(robot, &state, &mut self.frames)?;
        if K::self_intersects(robot, rule.geometry, &self.frames)? {
            rejections.self_intersection += 1;
            return Ok(None);
        }
        let Some(placed) = rule.place(robot, &self.frames, obstacles, rng, clearances, rejections)? else {
            return Ok(None);
        };
        Ok(Some(Episode {
            base,
            q,
            obstacles: placed.iter().map(|o| K::Coords::from_point(K::center(o))).collect(),
            task: None,
            motions: Vec::new(),
        }))
    }
}

/// The generators' loop: `attempt` until `count` episodes, with the checks and bounds of [`generate`].
fn draw_set<K: RobotKind>(
    distribution: Distribution,
    count: usize,
    obstacles: usize,
    seed: u64,
    mut attempt: impl FnMut(&mut StdRng, &mut Rejections) -> Result<Option<Episode<K>>>,
) -> Result<EpisodeSet<K>> {
    crate::check_count("episodes", count, crate::MAX_EPISODES)?;
    crate::check_count("obstacles", obstacles, crate::MAX_OBSTACLES)?;
    // Checked before any work: without an obstacle no episode can be accepted (a static one needs an
    // obstacle within d_s of a link, a moving one a collision without avoidance). The E5 family draws
    // its own obstacle.
    if obstacles == 0 && distribution != Distribution::E5Family {
        return Err(Error::InvalidScenario {
            message: format!(
                "`{}` episodes need at least one obstacle (got 0): {}",
                distribution.name(),
                if distribution.is_moving() {
                    "every episode must collide without avoidance"
                } else {
                    "every episode has an obstacle within d_s of a link"
                }
            ),
        });
    }
    let mut rng = StdRng::seed_from_u64(seed);
    let mut rejections = Rejections::default();
    let mut episodes = Vec::with_capacity(count.min(1024));
    const ATTEMPTS: usize = 100_000;
    const FIRST_ATTEMPTS: usize = 2_000;
    let mut attempts = 0;
    while episodes.len() < count {
        attempts += 1;
        if episodes.is_empty() && attempts > FIRST_ATTEMPTS {
            return Err(Error::InvalidScenario {
                message: format!(
                    "no episode with {obstacles} obstacles in {FIRST_ATTEMPTS} configurations: the obstacle rule \
                     cannot place that many around this arm (try fewer)"
                ),
            });
        }
        if attempts > ATTEMPTS * count.max(1) {
            return Err(Error::InvalidScenario {
                message: format!(
                    "no episode could be generated after {attempts} attempts: no configuration admitted an obstacle"
                ),
            });
        }
        episodes.extend(attempt(&mut rng, &mut rejections)?);
    }
    Ok(EpisodeSet { distribution, seed, units: "m, rad".into(), episodes, rejections })
}

impl<K: RobotKind> EpisodeSet<K> {
    /// Writes the set as JSON, atomically.
    ///
    /// # Errors
    /// [`Error::Io`].
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Parse { message: e.to_string() })?;
        spacebot_dyn::write_atomic(path, text.as_bytes())
            .map_err(|source| Error::Io { path: path.display().to_string(), source })
    }

    /// Reads a set written by [`EpisodeSet::save`] (a planar one: [`EpisodeSet::load`]).
    ///
    /// # Errors
    /// [`Error::Io`], or [`Error::Parse`] for malformed JSON, episodes with non-finite numbers or of
    /// another kind of robot.
    pub fn read(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
        Self::parse(&text)
    }

    /// Reads a set from the text of an `episodes.json` (a planar one: [`EpisodeSet::from_json_str`]).
    ///
    /// # Errors
    /// As [`EpisodeSet::read`].
    pub fn parse(text: &str) -> Result<Self> {
        let set: Self =
            serde_json::from_str(text).map_err(|e| Error::Parse { message: format!("episodes file: {e}") })?;
        crate::check_count("episodes", set.episodes.len(), crate::MAX_EPISODES)?;
        for (i, e) in set.episodes.iter().enumerate() {
            crate::check_count(&format!("episode {i}: obstacles"), e.obstacles.len(), crate::MAX_OBSTACLES)?;
            let finite = K::base_values(&e.base).iter().chain(&e.q).all(|v| v.is_finite())
                && e.obstacles.iter().all(|o| o.point().is_finite());
            if !finite {
                return Err(Error::Parse { message: format!("episodes file: episode {i} has a non-finite number") });
            }
            let bad = |e: Error| Error::Parse { message: format!("episodes file: episode {i}: {e}") };
            if !e.motions.is_empty() && e.motions.len() != e.obstacles.len() {
                return Err(Error::Parse {
                    message: format!(
                        "episodes file: episode {i} has {} obstacles and {} motions (one per obstacle, or none)",
                        e.obstacles.len(),
                        e.motions.len()
                    ),
                });
            }
            for m in &e.motions {
                m.validate().map_err(bad)?;
            }
            if let Some(TaskSpec::Line { end, duration, blend, .. }) = e.task {
                if !end.point().is_finite() {
                    return Err(Error::Parse {
                        message: format!("episodes file: episode {i}: task end is not finite"),
                    });
                }
                crate::lspb::LspbProfile::new(duration, blend).map_err(bad)?;
                crate::check_count(
                    &format!("episode {i}: task steps"),
                    (duration / 0.1).ceil() as usize,
                    crate::MAX_STEPS,
                )?;
            }
        }
        Ok(set)
    }
}

impl EpisodeSet<Planar> {
    /// Reads a planar set written by [`EpisodeSet::save`].
    ///
    /// # Errors
    /// [`Error::Io`], or [`Error::Parse`] for malformed JSON or episodes with non-finite numbers.
    pub fn load(path: &Path) -> Result<Self> {
        Self::read(path)
    }

    /// Reads a planar set from the text of an `episodes.json`.
    ///
    /// # Errors
    /// As [`EpisodeSet::load`].
    pub fn from_json_str(text: &str) -> Result<Self> {
        Self::parse(text)
    }
}
