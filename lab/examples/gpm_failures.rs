//! Classifies GPM's failures on feasible `free` episodes: stopped at a joint limit or at an interior
//! stationary point of its objective. Run: `cargo run --release -p spacebot-lab --example gpm_failures`.
use spacebot_bench::*;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::{Scenario, Simulator, Termination};

fn main() -> Result<()> {
    let d = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(d.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let set = generate(&robot, &geometry, Distribution::Free, 500, 1, 0)?;
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig::default())?;
    let (mut at_limit, mut interior, mut wrong_way) = (0, 0, 0);
    for e in &set.episodes {
        let f = oracle.decide(&robot, &e.state(), &e.discs())?;
        let Feasibility::Feasible { direction, .. } = f else { continue };
        let centres: Vec<_> = e.discs().iter().map(|o| o.center).collect();
        let mut sim = Simulator::new(Scenario::hold(d.clone(), e.state(), &centres, 600))?;
        let mut gpm = Gpm::new(GpmConfig::default(), 3);
        // Which way along the curve does GPM start?
        sim.reset()?;
        let mut phi = spacebot_dyn::math::JointVector::zeros(3);
        spacebot_planner::NullSpacePolicy::act(&mut gpm, &sim.observation(), &mut phi)?;
        let n = sim.jacobian().null_vector()?;
        let first = n.dot(&phi).signum() as i8;
        let (s, _) = sim.run(&mut gpm)?;
        if s.termination == Termination::Clear {
            continue;
        }
        let q = &sim.state().q;
        let near_limit =
            (0..3).any(|j| (q[j] - robot.q_min()[j]).abs() < 0.02 || (robot.q_max()[j] - q[j]).abs() < 0.02);
        if near_limit {
            at_limit += 1
        } else {
            interior += 1
        }
        if direction != 0 && first != direction {
            wrong_way += 1
        }
    }
    println!(
        "GPM failures on feasible episodes: {at_limit} stopped at a joint limit, {interior} at an interior stationary point; {wrong_way} started the other way from the oracle's direction"
    );
    Ok(())
}
