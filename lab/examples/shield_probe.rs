//! Steps one episode under a shielded policy and prints, per step, the clearance now, the wrapped
//! policy's command and the shield's, a fresh look-ahead's smallest signed distance for the applied
//! command and the smallest clearance over the period as the simulator ran it. Found the paper
//! formulation's one shielded collision in 2,000 test episodes (every candidate, standing still
//! included, collided: the task part moved the arm).
//!
//! Run: `cargo run -p spacebot-lab --example shield_probe -- POLICY EPISODES_JSON INDEX`.
use spacebot_bench::policies::by_name;
use spacebot_dyn::math::JointVector;
use spacebot_planner::episodes::EpisodeSet;
use spacebot_planner::{Scenario, Simulator};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, name, file, index] = args.as_slice() else {
        return Err("usage: shield_probe POLICY EPISODES_JSON INDEX".into());
    };
    let set = EpisodeSet::load(std::path::Path::new(file))?;
    let e = &set.episodes[index.parse::<usize>()?];
    let centres: Vec<_> = e.discs().iter().map(|o| o.center).collect();
    let description = spacebot_dyn::ParameterSet::Paper.description();
    let mut sim = Simulator::new(Scenario::hold(description, e.state(), &centres, 600))?;
    let mut policy = by_name(name, 3)?;
    let mut inner = by_name(name.strip_prefix("shield:").unwrap_or(name), 3)?;
    let (mut phi, mut raw) = (JointVector::zeros(3), JointVector::zeros(3));
    policy.reset();
    inner.reset();
    for step in 0..600 {
        if sim.termination(None).is_some() {
            break;
        }
        let now = sim.clearances().min_clearance();
        let o = sim.observation();
        inner.act(&o, &mut raw)?;
        policy.act(&o, &mut phi)?;
        // The look-ahead by hand, with a fresh propagator.
        let predicted = {
            let mut propagator = spacebot_dyn::Propagator::new(o.robot, o.step.propagation);
            let geometry = spacebot_geom::RobotGeometry::new(spacebot_geom::GeometryConfig::default())?;
            let mut probe = o.state.clone();
            let mut min = f64::INFINITY;
            let obstacles = o.obstacles.to_vec();
            propagator.step(
                o.robot,
                &mut probe,
                spacebot_dyn::Command::NullSpace { x_des: o.step.x_des, xdot_des: o.step.xdot_des, phi_dot: &phi },
                o.step.dt,
                |sub| {
                    min = min.min(geometry.min_signed_distance(sub.frames, &obstacles).unwrap());
                    std::ops::ControlFlow::Continue(())
                },
            )?;
            min
        };
        let period = sim.advance(&phi)?;
        print!("predicted {:>9.6} mm ", predicted * 1e3);
        println!(
            "{step:>4} now {:>9.6} mm  raw {:>8.4?} applied {:>8.4?}  period min {:>9.6} mm  collision {}",
            now * 1e3,
            raw.as_slice(),
            phi.as_slice(),
            period.min_clearance * 1e3,
            period.collision.is_some()
        );
    }
    Ok(())
}
