//! Debug helper: prints GPM runs of failing feasible episodes.
use spacebot_bench::*;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::{Scenario, Simulator};

fn main() -> Result<()> {
    let d = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(d.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let set = generate(&robot, &geometry, Distribution::Free, 30, 1, 0)?;
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig::default())?;
    for (i, e) in set.episodes.iter().enumerate() {
        let f = oracle.decide(&robot, &e.state(), &e.discs())?;
        let centres: Vec<_> = e.discs().iter().map(|o| o.center).collect();
        let mut sim = Simulator::new(Scenario::hold(d.clone(), e.state(), &centres, 600))?;
        let mut gpm = Gpm::new(GpmConfig::default(), 3);
        let (s, trace) = sim.run(&mut gpm)?;
        println!("ep {i}: oracle {f:?} gpm {:?} steps {} min {:.4}", s.termination, s.steps, s.min_clearance);
        if s.termination != spacebot_planner::Termination::Clear && f.is_feasible() {
            for r in (0..trace.rows()).step_by((trace.rows() / 8).max(1)) {
                let row = trace.row(r);
                let n = row.len();
                println!(
                    "   t {:.1} q {:.3} {:.3} {:.3} clear {:.4} {:.4} {:.4} {:.4}",
                    row[0],
                    row[4],
                    row[5],
                    row[6],
                    row[n - 4],
                    row[n - 3],
                    row[n - 2],
                    row[n - 1]
                );
            }
        }
    }
    Ok(())
}
