//! What the trainer needs of a kind of robot beyond the environment's seam ([`crate::EnvKind`]): the
//! robot a configuration names, and the curriculum's walk of the start configuration (the plane's
//! only so far).

use rand::rngs::StdRng;
use spacebot_dyn::math::Real;
use spacebot_dyn::{Frames, FreeFloatingRobot, ParameterSet, RobotDescription};
use spacebot_geom::{Clearances, RobotGeometry};
use spacebot_planner::episodes::{self, Episode, Generate};
use spacebot_planner::kind::{Planar, Spatial};

use crate::config::{Strategy, TrainConfig};
use crate::env::EnvKind;
use crate::error::{Error, Result};

/// A kind of robot the trainer runs on. The rule for a new kind: its [`TrainKind::robot_of`]
/// reads the robot from [`TrainConfig::robot`] (or refuses one), and a strategy or distribution it
/// cannot draw is refused by name in [`TrainKind::check`], before anything runs.
pub trait TrainKind: EnvKind + Generate {
    /// The scratch buffers of the curriculum's walk.
    type Scratch: Send;
    /// The robot `config` trains on.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a robot file this kind does not take (or lacks); the file's
    /// errors.
    fn robot_of(config: &TrainConfig) -> Result<Self::Description>;
    /// Refuses the settings this kind cannot train with, by name.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`].
    fn check(config: &TrainConfig) -> Result<()>;
    /// The scratch buffers for `robot`.
    fn scratch(robot: &Self::Robot) -> Self::Scratch;
    /// One episode of the curriculum at `q_m0` ([`episodes::curriculum_episode`]): `walk` is the
    /// start configuration, the obstacle count and the step in degrees.
    ///
    /// # Errors
    /// The generator's errors.
    fn curriculum_episode(
        robot: &Self::Robot,
        geometry: &Self::Geometry,
        walk: (&[Real], usize, Real),
        seed: u64,
        scratch: &mut Self::Scratch,
    ) -> Result<Option<Episode<Self>>>;
    /// One step of the curriculum's walk of `q` ([`episodes::curriculum_step`]).
    ///
    /// # Errors
    /// The generator's errors.
    fn curriculum_step(
        robot: &Self::Robot,
        geometry: &Self::Geometry,
        q: &[Real],
        step_deg: Real,
        rng: &mut StdRng,
        scratch: &mut Self::Scratch,
    ) -> Result<Vec<Real>>;
}

impl TrainKind for Planar {
    type Scratch = (Frames, Clearances);

    fn robot_of(config: &TrainConfig) -> Result<RobotDescription> {
        match &config.robot {
            None => Ok(ParameterSet::Paper.description()),
            Some(path) => Err(Error::InvalidConfig {
                message: format!("robot = `{path}` names a spatial robot; this run trains the planar paper robot"),
            }),
        }
    }

    fn check(_config: &TrainConfig) -> Result<()> {
        Ok(())
    }

    fn scratch(robot: &FreeFloatingRobot) -> (Frames, Clearances) {
        (Frames::new(robot), Clearances::new(robot))
    }

    fn curriculum_episode(
        robot: &FreeFloatingRobot,
        geometry: &RobotGeometry,
        walk: (&[Real], usize, Real),
        seed: u64,
        (frames, clearances): &mut (Frames, Clearances),
    ) -> Result<Option<Episode>> {
        Ok(episodes::curriculum_episode(robot, geometry, walk, seed, frames, clearances)?)
    }

    fn curriculum_step(
        robot: &FreeFloatingRobot,
        geometry: &RobotGeometry,
        q: &[Real],
        step_deg: Real,
        rng: &mut StdRng,
        (frames, _): &mut (Frames, Clearances),
    ) -> Result<Vec<Real>> {
        Ok(episodes::curriculum_step(robot, geometry, q, step_deg, rng, frames)?)
    }
}

impl TrainKind for Spatial {
    /// The curriculum is refused in space ([`TrainKind::check`]).
    type Scratch = ();

    fn robot_of(config: &TrainConfig) -> Result<spacebot_dyn::spatial::SpatialDescription> {
        let Some(path) = &config.robot else {
            return Err(Error::InvalidConfig {
                message: "a spatial run needs `robot`, the robot's URDF file (cargo xtask train --robot FILE.urdf)"
                    .into(),
            });
        };
        spacebot_dyn::spatial::urdf::load_urdf(std::path::Path::new(path), None)
            .map_err(|e| Error::InvalidConfig { message: format!("robot `{path}`: {e}") })
    }

    fn check(config: &TrainConfig) -> Result<()> {
        let refused = if config.strategy == Strategy::Curriculum {
            Some("strategy `curriculum` (its walk of q_m0 is the plane's); use `random-init`".to_string())
        } else if config.action == spacebot_planner::ActionKind::RelaxedDiscrete {
            Some("action `relaxed-discrete`: its grid of shift directions is the plane's".into())
        } else {
            None
        };
        match refused {
            Some(what) => Err(Error::InvalidConfig { message: format!("a spatial run cannot take {what}") }),
            None => Ok(()),
        }
    }

    fn scratch(_robot: &spacebot_dyn::spatial::SpatialRobot) {}

    fn curriculum_episode(
        _: &spacebot_dyn::spatial::SpatialRobot,
        _: &spacebot_geom::spatial::SpatialGeometry,
        _: (&[Real], usize, Real),
        _: u64,
        (): &mut (),
    ) -> Result<Option<Episode<Spatial>>> {
        Err(Error::InvalidConfig { message: "the curriculum is the plane's only".into() })
    }

    fn curriculum_step(
        _: &spacebot_dyn::spatial::SpatialRobot,
        _: &spacebot_geom::spatial::SpatialGeometry,
        _: &[Real],
        _: Real,
        _: &mut StdRng,
        (): &mut (),
    ) -> Result<Vec<Real>> {
        Err(Error::InvalidConfig { message: "the curriculum is the plane's only".into() })
    }
}
