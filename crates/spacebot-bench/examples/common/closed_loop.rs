//! The examples' runs on feasible episodes: the seeded `free` episodes with the oracle, and the end of a
//! run (a collision, success: every clearance above `d_s`, or the 600-step budget).
use spacebot_bench::{Distribution, EpisodeSet, Oracle, OracleConfig, generate};
use spacebot_dyn::{FreeFloatingRobot, ParameterSet, RobotDescription};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::{Period, Simulator};

/// The paper robot, `count` seeded `free` episodes (seed 0, one obstacle) and the oracle.
pub fn free_episodes(
    count: usize,
) -> Result<(RobotDescription, FreeFloatingRobot, EpisodeSet, Oracle), Box<dyn std::error::Error>> {
    let d = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(d.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let set = generate(&robot, &geometry, Distribution::Free, count, 1, 0)?;
    let oracle = Oracle::new(&robot, geometry, OracleConfig::default())?;
    Ok((d, robot, set, oracle))
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    Clear = 0,
    Collision = 1,
    Timeout = 2,
}

/// The end after `steps` control periods, the last one `period`; `None` while the run goes on.
pub fn end(sim: &Simulator, period: &Period, steps: usize) -> Option<End> {
    if period.collision.is_some() || sim.clearances().collision() {
        Some(End::Collision)
    } else if sim.clearances().all_clear(sim.scenario().geometry.safe_distance) {
        Some(End::Clear)
    } else if steps >= 600 {
        Some(End::Timeout)
    } else {
        None
    }
}
