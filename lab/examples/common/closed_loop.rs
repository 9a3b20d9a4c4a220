//! The examples' runs on feasible episodes: the seeded `free` episodes with the oracle, and the end of a
//! run by the simulator's rule (a collision, success: every clearance above `d_s`, or the 600-step budget).
use spacebot_bench::{Distribution, EpisodeSet, Oracle, OracleConfig, generate};
use spacebot_dyn::{FreeFloatingRobot, ParameterSet, RobotDescription};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::{Period, Simulator, Termination};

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

/// How a run ended, as an index into the examples' tables (0 clear, 1 collision, 2 timeout); `None`
/// while it goes on. The simulator's one rule ([`Simulator::termination`]) decides.
pub fn end(sim: &Simulator, period: &Period) -> Option<usize> {
    sim.termination(Some(period)).map(|t| match t {
        Termination::Clear => 0,
        Termination::Collision => 1,
        _ => 2,
    })
}
