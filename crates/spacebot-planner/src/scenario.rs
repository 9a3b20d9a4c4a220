//! Scenarios: a robot, its initial state, an end-effector task, obstacles with their motions, timing.

use std::path::Path;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use spacebot_dyn::math::Real;
use spacebot_dyn::{PropagationConfig, RobotDescription, RobotState};
use spacebot_geom::GeometryConfig;

use crate::error::{Error, Result};
use crate::kind::{Coords, Planar, Point, RobotKind};
use crate::lspb::{LspbProfile, ObstacleMotion};

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Termination {
    /// Every clearance exceeded the safe distance (only with `stop_when_clear`).
    Clear,
    /// A component touched an obstacle (only with `stop_on_collision`).
    Collision,
    /// The scenario's step budget was spent.
    Timeout,
    /// The end-effector left the tube (the relaxed regime, `delta > 0`).
    TubeExit,
}

/// The end-effector task of a scenario, as written in a file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields, bound(deserialize = "C: Coords"))]
pub enum TaskSpec<C: Coords = [Real; 2]> {
    /// Keep the end-effector where it starts (in space its orientation too).
    Hold,
    /// A straight line from the initial end-effector position to `end` (m) on an LSPB profile (in
    /// space the orientation is held where it starts).
    Line {
        /// Target, m.
        #[serde(deserialize_with = "crate::kind::exact_coords")]
        end: C,
        /// Duration, s.
        duration: Real,
        /// Blend time, s.
        blend: Real,
        /// Space only: the end-effector's orientation at `end`, `[roll, pitch, yaw]` in degrees with
        /// URDF's `R = Rz(yaw) Ry(pitch) Rx(roll)`, reached by a slerp on the same profile (absent: held
        /// where it starts).
        #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "crate::kind::exact_rpy")]
        end_rpy_deg: Option<[Real; 3]>,
    },
}

/// One obstacle of a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, bound(deserialize = "C: Coords"))]
pub struct ObstacleSpec<C: Coords = [Real; 2]> {
    /// Disc (sphere) radius, m.
    pub radius: Real,
    /// How it moves.
    pub motion: ObstacleMotion<C>,
}

pub use crate::kind::{InitialSpec, SpatialInitialSpec};

/// A scenario file (TOML). `robot` is a built-in parameter set name or a robot file path (in space,
/// a URDF file with its settings file beside it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, bound(serialize = "", deserialize = ""))]
pub struct ScenarioFile<K: RobotKind = Planar> {
    /// A name for reports.
    pub name: String,
    /// `paper`, `uniform-rod` or a path to a robot TOML file; in space a URDF file.
    pub robot: String,
    /// Initial base pose and joint angles.
    pub initial: K::Initial,
    /// The end-effector task.
    pub task: TaskSpec<K::Coords>,
    /// Obstacles.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec<K::Coords>>,
    /// Control period, s (the plane's 0.1 s, or the robot file's control period, when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<Real>,
    /// Number of control steps.
    pub steps: usize,
    /// Stop at the first collision.
    #[serde(default = "default_true")]
    pub stop_on_collision: bool,
    /// Stop as soon as every clearance exceeds the safe distance (test episodes).
    #[serde(default)]
    pub stop_when_clear: bool,
    /// Bound of each component of `phi_dot`, degrees per second (the plane's 10, or the robot file's
    /// `max_joint_rate_deg`, when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phi_max_deg: Option<Real>,
    /// The tube's radius `delta` around the end-effector's reference, m (SPEC section 11; 0, the
    /// default, is the null-space regime).
    #[serde(default)]
    pub delta: Real,
}

fn default_true() -> bool {
    true
}

/// A runnable scenario with every setting in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario<K: RobotKind = Planar> {
    /// A name for reports.
    pub name: String,
    /// The robot.
    pub robot: K::Description,
    /// Initial state (zero momentum is implied).
    pub initial: K::State,
    /// The end-effector task.
    pub task: TaskSpec<K::Coords>,
    /// Obstacles.
    pub obstacles: Vec<ObstacleSpec<K::Coords>>,
    /// Control period, s (0.1 in the paper).
    pub dt: Real,
    /// Control steps (600 in the paper).
    pub steps: usize,
    /// Stop at the first collision.
    pub stop_on_collision: bool,
    /// Stop as soon as every clearance exceeds `geometry.safe_distance`.
    pub stop_when_clear: bool,
    /// Bound of each component of `phi_dot`, rad/s (SPEC section 2: 10 deg/s).
    pub phi_max: Real,
    /// Collision geometry and `d_s`.
    pub geometry: GeometryConfig,
    /// Integrator settings and `K_e`.
    pub propagation: PropagationConfig,
    /// The tube's radius `delta`, m: how far the end-effector may leave its reference (SPEC section 11,
    /// [`crate::relaxed`]). 0 is the null-space regime of the paper, bit for bit.
    pub delta: Real,
}

/// E5's calibrated duration `T` of both the end-effector line and the obstacle motion, s
/// (docs/decisions.md records the search).
pub const PAPER_DYNAMIC_DURATION: Real = 37.55;
/// E5's calibrated LSPB blend fraction `beta` (blend time `beta T`).
pub const PAPER_DYNAMIC_BLEND_FRACTION: Real = 0.21;

impl Scenario<Planar> {
    /// The paper's dynamic scenario (section 4.3.3, E5 of SPEC section 10) with duration `t` s and blend
    /// fraction `beta`: base [-0.2, 0], q0 = [20, -130, 140] deg, end-effector line to [0.076, 0.070] m,
    /// an obstacle moving at constant speed from [-0.094, 0.100] to [-0.023, -0.010] m.
    ///
    /// # Errors
    /// [`Error::InvalidProfile`] for a bad `t` or `beta`.
    pub fn paper_dynamic_with(t: Real, beta: Real, steps: usize) -> Result<Self> {
        let profile = LspbProfile::with_blend_fraction(t, beta)?;
        Ok(Self {
            name: "paper-dynamic".into(),
            robot: spacebot_dyn::ParameterSet::Paper.description(),
            initial: RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[20.0, -130.0, 140.0]),
            task: TaskSpec::Line {
                end: [0.076, 0.070],
                duration: profile.duration(),
                blend: profile.blend(),
                end_rpy_deg: None,
            },
            obstacles: vec![ObstacleSpec {
                radius: spacebot_geom::Obstacle::PAPER_RADIUS,
                motion: ObstacleMotion::Linear { start: [-0.094, 0.100], end: [-0.023, -0.010], duration: t },
            }],
            dt: 0.1,
            steps,
            stop_on_collision: false,
            stop_when_clear: false,
            phi_max: 10f64.to_radians(),
            geometry: GeometryConfig::default(),
            propagation: PropagationConfig::default(),
            delta: 0.0,
        })
    }

    /// The paper's dynamic scenario with the calibrated duration and blend, run for 40 s (the motion ends
    /// at 37.55 s).
    pub fn paper_dynamic() -> Self {
        let steps = 400;
        // The constants are valid by construction (checked by a test).
        Self::paper_dynamic_with(PAPER_DYNAMIC_DURATION, PAPER_DYNAMIC_BLEND_FRACTION, steps)
            .unwrap_or_else(|_| unreachable!("the calibrated E5 constants form a valid profile"))
    }

    /// A built-in scenario (`paper-dynamic`) or a scenario TOML file.
    ///
    /// # Errors
    /// As [`Scenario::load`].
    pub fn builtin_or_file(name_or_path: &str) -> Result<Self> {
        if name_or_path == "paper-dynamic" { Ok(Self::paper_dynamic()) } else { Self::load(name_or_path) }
    }

    /// A planar test episode ([`Scenario::episode`]): the paper's obstacle radius, period, rate bound and
    /// scene.
    pub fn hold(
        robot: RobotDescription,
        initial: RobotState,
        obstacles: &[spacebot_dyn::math::Vec2],
        steps: usize,
    ) -> Self {
        Self::episode(robot, initial, obstacles, steps)
    }

    /// Reads a planar scenario TOML file ([`Scenario::load_toml`]).
    ///
    /// # Errors
    /// As [`Scenario::load_toml`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        Self::load_toml(path)
    }

    /// Parses a planar scenario from TOML ([`Scenario::parse_toml`]).
    ///
    /// # Errors
    /// As [`Scenario::load_toml`].
    pub fn from_toml_str(text: &str) -> Result<Self> {
        Self::parse_toml(text)
    }

    /// Builds and validates a planar scenario from its file form ([`Scenario::from_file_form`]).
    ///
    /// # Errors
    /// As [`Scenario::from_file_form`].
    pub fn from_file(file: ScenarioFile) -> Result<Self> {
        Self::from_file_form(file)
    }
}

impl<K: RobotKind> Scenario<K> {
    /// A test episode: hold the end-effector, static obstacles at `obstacles` (m) of the robot's
    /// obstacle radius, stop on collision or when clear; the robot's control period, rate bound and
    /// geometry settings (the plane's: 0.1 s, 10 deg/s, the paper's scene).
    pub fn episode(robot: K::Description, initial: K::State, obstacles: &[K::Point], steps: usize) -> Self {
        let radius = K::obstacle_radius(&robot);
        Self {
            name: "episode".into(),
            initial,
            task: TaskSpec::Hold,
            obstacles: obstacles
                .iter()
                .map(|p| ObstacleSpec {
                    radius,
                    motion: ObstacleMotion::Static { position: K::Coords::from_point(*p) },
                })
                .collect(),
            dt: K::default_dt(&robot),
            steps,
            stop_on_collision: true,
            stop_when_clear: true,
            phi_max: K::default_phi_max(&robot),
            geometry: K::geometry_config(&robot),
            propagation: PropagationConfig::default(),
            delta: 0.0,
            robot,
        }
    }

    /// Whether a run of this scenario succeeds by reaching the end of its steps without a collision: a
    /// scenario that does not stop when clear (a moving one, E5) is one to come through; a test episode
    /// (`stop_when_clear`) succeeds only when every clearance exceeds `d_s`, and running out of steps is
    /// its failure.
    /// In the relaxed regime (`delta > 0`) a task that moves must also return to the path's end
    /// (SPEC section 11), so running out of steps is a failure there too.
    pub fn succeeds_at_end(&self) -> bool {
        !self.stop_when_clear && (self.delta == 0.0 || self.task == TaskSpec::Hold)
    }

    /// Whether relaxed success ends a run ([`crate::relaxed`]): in the relaxed regime, for a test
    /// episode (`stop_when_clear`) and for a task that moves (which must return to its path's end).
    pub fn ends_on_success(&self) -> bool {
        self.delta > 0.0 && (self.stop_when_clear || self.task != TaskSpec::Hold)
    }

    /// This scenario with the tube `delta` (m, [`crate::relaxed::check_delta`]). A task that moves gets
    /// the settling time: its steps grow to cover [`crate::relaxed::SETTLING_TIME`] after the profile
    /// ends, the same for every method. `delta = 0` changes nothing else.
    ///
    /// # Errors
    /// [`Error::InvalidScenario`] naming a negative, non-finite or too large `delta`.
    pub fn with_delta(mut self, delta: Real) -> Result<Self> {
        crate::relaxed::check_delta(delta)?;
        self.delta = delta;
        if delta == 0.0 {
            return Ok(self);
        }
        if let TaskSpec::Line { duration, .. } = self.task {
            let needed = ((duration + crate::relaxed::SETTLING_TIME) / self.dt - 1e-9).ceil() as usize;
            self.steps = self.steps.max(needed);
        }
        Ok(self)
    }

    /// Whether a run of this scenario that ended by `termination`, with a collision somewhere in it or
    /// not (`collided`; a scenario that does not stop on collision runs on through one), succeeded
    /// ([`Scenario::succeeds_at_end`]): the one rule of success that the RL environment, the
    /// evaluation and the clairvoyant planner share.
    pub fn success(&self, termination: Termination, collided: bool) -> bool {
        !collided
            && match termination {
                Termination::Clear => true,
                Termination::Collision | Termination::TubeExit => false,
                Termination::Timeout => self.succeeds_at_end(),
            }
    }

    /// Reads a scenario TOML file of this kind of robot.
    ///
    /// # Errors
    /// [`Error::Io`], [`Error::Parse`] naming the key, or the validation errors of
    /// [`Scenario::from_file_form`].
    pub fn load_toml(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
        Self::parse_toml(&text)
    }

    /// Reads a scenario TOML file of this kind of robot with its `robot` replaced by `robot` (a
    /// command line's `--robot`).
    ///
    /// # Errors
    /// As [`Scenario::load_toml`].
    pub fn load_toml_with_robot(path: impl AsRef<Path>, robot: &str) -> Result<Self> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
        Self::parse_toml_with_robot(&text, robot)
    }

    /// Parses a scenario of this kind of robot from TOML with its `robot` replaced by `robot`.
    ///
    /// # Errors
    /// As [`Scenario::load_toml`].
    pub fn parse_toml_with_robot(text: &str, robot: &str) -> Result<Self> {
        let mut file: ScenarioFile<K> = toml::from_str(text).map_err(|e| Error::Parse { message: e.to_string() })?;
        file.robot = robot.to_string();
        Self::from_file_form(file)
    }

    /// Parses a scenario of this kind of robot from TOML.
    ///
    /// # Errors
    /// As [`Scenario::load_toml`].
    pub fn parse_toml(text: &str) -> Result<Self> {
        let file: ScenarioFile<K> = toml::from_str(text).map_err(|e| Error::Parse { message: e.to_string() })?;
        Self::from_file_form(file)
    }

    /// Builds and validates a scenario from its file form.
    ///
    /// # Errors
    /// The robot's errors, [`Error::InvalidProfile`] or [`Error::InvalidScenario`].
    pub fn from_file_form(file: ScenarioFile<K>) -> Result<Self> {
        let robot = K::load_description(&file.robot)?;
        let dt = file.dt.unwrap_or_else(|| K::default_dt(&robot));
        let phi_max = file.phi_max_deg.map_or_else(|| K::default_phi_max(&robot), Real::to_radians);
        let scenario = Self {
            name: file.name,
            initial: K::initial_state(&file.initial),
            task: file.task,
            obstacles: file.obstacles,
            dt,
            steps: file.steps,
            stop_on_collision: file.stop_on_collision,
            stop_when_clear: file.stop_when_clear,
            phi_max,
            geometry: K::geometry_config(&robot),
            propagation: PropagationConfig::default(),
            delta: 0.0,
            robot,
        };
        let scenario = scenario.with_delta(file.delta)?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// Checks the timing, the task, the obstacles and the initial state.
    ///
    /// # Errors
    /// [`Error::InvalidScenario`] or [`Error::InvalidProfile`] saying what is wrong.
    pub fn validate(&self) -> Result<()> {
        crate::check_name(&self.name)?;
        crate::check_count("steps", self.steps, crate::MAX_STEPS)?;
        crate::check_count("obstacles", self.obstacles.len(), crate::MAX_OBSTACLES)?;
        crate::relaxed::check_delta(self.delta)?;
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(Error::InvalidScenario { message: format!("dt = {} must be finite and > 0", self.dt) });
        }
        if !(self.phi_max.is_finite() && self.phi_max >= 0.0) {
            return Err(Error::InvalidScenario {
                message: format!("phi_max = {} must be finite and >= 0", self.phi_max),
            });
        }
        if let TaskSpec::Line { end, duration, blend, end_rpy_deg } = self.task {
            if !end.point().is_finite() {
                return Err(Error::InvalidScenario { message: "task end point is not finite".into() });
            }
            LspbProfile::new(duration, blend)?;
            if let Some(rpy) = end_rpy_deg {
                K::orientation_from_rpy(rpy)?;
            }
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            if !(o.radius.is_finite() && o.radius >= 0.0) {
                return Err(Error::InvalidScenario {
                    message: format!("obstacle {i}: radius {} must be >= 0", o.radius),
                });
            }
            o.motion.validate()?;
        }
        let robot = K::robot(&self.robot)?;
        K::check_state(&robot, &self.initial)?;
        K::check_configuration(&robot, K::q(&self.initial))?;
        Ok(())
    }
}
