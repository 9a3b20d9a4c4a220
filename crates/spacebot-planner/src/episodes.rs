//! The seeded test-episode distributions of SPEC section 8 and `episodes.json`.

use std::path::Path;

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use spacebot_dyn::math::{JointVector, Real, Vec2};
use spacebot_dyn::{Frames, FreeFloatingRobot, RobotState};
use spacebot_geom::{Clearances, Obstacle, RobotGeometry};

pub use crate::episode::{BASE, Episode, Rejections, self_intersects};
use crate::error::{Error, Result};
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

/// A seeded set of episodes, the content of `episodes.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSet {
    /// `free` or `near-start`.
    pub distribution: Distribution,
    /// The seed the set was drawn with.
    pub seed: u64,
    /// Always `m, rad`.
    pub units: String,
    /// The episodes.
    pub episodes: Vec<Episode>,
    /// What the generator rejected.
    #[serde(default)]
    pub rejections: Rejections,
}

/// The paper's initial configuration `q_m0 = [-45, -90, 45]` deg, the centre of `near-start`.
pub const Q_M0_DEG: [Real; 3] = [-45.0, -90.0, 45.0];

/// Places `count` obstacles around the arm of `frames` by the obstacle rule of SPEC section 8: each
/// uniform in the bounding box of the arm's joints and end-effector grown by `d_s + r_o`, accepted when
/// some link's clearance is in `(0, d_s)`, no component collides, and it is not within `d_s` of the
/// end-effector point. Up to 1,000 tries in all; `None` if they do not suffice (draw a new configuration).
/// The curriculum of the learning strategies uses this too.
///
/// # Errors
/// [`Error::Geom`] if `clearances` was sized for another robot.
pub fn place_obstacles(
    frames: &Frames,
    geometry: &RobotGeometry,
    count: usize,
    rng: &mut StdRng,
    clearances: &mut Clearances,
    rejections: &mut Rejections,
) -> Result<Option<Vec<Obstacle>>> {
    let safe = geometry.config().safe_distance;
    let grow = safe + Obstacle::PAPER_RADIUS;
    let n = frames.joint_origin.len();
    let mut lo = frames.end_effector;
    let mut hi = frames.end_effector;
    for p in &frames.joint_origin {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    lo -= Vec2::new(grow, grow);
    hi += Vec2::new(grow, grow);
    let mut placed: Vec<Obstacle> = Vec::with_capacity(count);
    let mut tries = 0;
    while placed.len() < count && tries < 1000 {
        tries += 1;
        let c = Vec2::new(rng.random_range(lo.x..hi.x), rng.random_range(lo.y..hi.y));
        let candidate = Obstacle { center: c, radius: Obstacle::PAPER_RADIUS };
        if (c - frames.end_effector).norm() - candidate.radius <= safe {
            rejections.near_end_effector += 1;
            continue;
        }
        geometry.compute(frames, std::slice::from_ref(&candidate), clearances)?;
        if clearances.collision() {
            rejections.collision += 1;
            continue;
        }
        let near_link = (1..=n).any(|i| {
            let d = clearances.component(i).clearance;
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
        if let Some(placed) = place_obstacles(frames, geometry, obstacles, &mut rng, clearances, &mut rejections)? {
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
    let mut frames = Frames::new(robot);
    let mut clearances = Clearances::new(robot);
    let n = robot.joints();
    let description = robot.description().clone();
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
        if distribution == Distribution::E5Family {
            let paper = episodes.is_empty() && seed == 0;
            episodes.extend(crate::moving::e5_member(&description, paper, &mut rng, &mut rejections)?);
            continue;
        }
        if distribution.is_moving() {
            let drawn = crate::moving::draw(
                robot,
                &description,
                geometry,
                obstacles,
                &mut rng,
                &mut clearances,
                &mut rejections,
            )?;
            episodes.extend(drawn);
            continue;
        }
        let q = JointVector::from_iterator(
            n,
            (0..n).map(|j| {
                let (lo, hi) = (robot.q_min()[j], robot.q_max()[j]);
                match distribution {
                    Distribution::Free => rng.random_range(lo..hi),
                    Distribution::NearStart => {
                        let centre = Q_M0_DEG.get(j).copied().unwrap_or(0.0).to_radians();
                        (centre + rng.random_range(-45f64.to_radians()..45f64.to_radians())).clamp(lo, hi)
                    }
                    Distribution::Moving | Distribution::E5Family => unreachable!("drawn above"),
                }
            }),
        );
        let state = RobotState::new(Vector3::new(BASE[0], BASE[1], BASE[2]), q);
        robot.update_frames(&state, &mut frames)?;
        if self_intersects(&frames, geometry.config().base_half_size) {
            rejections.self_intersection += 1;
            continue;
        }
        let Some(placed) = place_obstacles(&frames, geometry, obstacles, &mut rng, &mut clearances, &mut rejections)?
        else {
            continue;
        };
        episodes.push(Episode {
            base: BASE,
            q: state.q.iter().copied().collect(),
            obstacles: placed.iter().map(|o| [o.center.x, o.center.y]).collect(),
            task: None,
            motions: Vec::new(),
        });
    }
    Ok(EpisodeSet { distribution, seed, units: "m, rad".into(), episodes, rejections })
}

impl EpisodeSet {
    /// Writes the set as JSON, atomically.
    ///
    /// # Errors
    /// [`Error::Io`].
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Parse { message: e.to_string() })?;
        spacebot_dyn::write_atomic(path, text.as_bytes())
            .map_err(|source| Error::Io { path: path.display().to_string(), source })
    }

    /// Reads a set written by [`EpisodeSet::save`].
    ///
    /// # Errors
    /// [`Error::Io`], or [`Error::Parse`] for malformed JSON or episodes with non-finite numbers.
    pub fn load(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
        Self::from_json_str(&text)
    }

    /// Reads a set from the text of an `episodes.json`.
    ///
    /// # Errors
    /// As [`EpisodeSet::load`].
    pub fn from_json_str(text: &str) -> Result<Self> {
        let set: Self =
            serde_json::from_str(text).map_err(|e| Error::Parse { message: format!("episodes file: {e}") })?;
        crate::check_count("episodes", set.episodes.len(), crate::MAX_EPISODES)?;
        for (i, e) in set.episodes.iter().enumerate() {
            crate::check_count(&format!("episode {i}: obstacles"), e.obstacles.len(), crate::MAX_OBSTACLES)?;
            let finite = e.base.iter().chain(&e.q).chain(e.obstacles.iter().flatten()).all(|v| v.is_finite());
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
                if !end.iter().all(|v| v.is_finite()) {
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
