//! Sweeps GPM settings over seeded `free` episodes and prints success as a fraction of the oracle ceiling.
//! Run: `cargo run --release -p spacebot-bench --example gpm_tune`.
use spacebot_bench::*;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};

fn main() -> Result<()> {
    let d = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(d.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let set = generate(&robot, &geometry, Distribution::Free, 200, 1, 0)?;
    for limit_weight in [0.0, 0.05, 0.2, 1.0] {
        for limit_margin in [0.2, 0.5] {
            let mut gpm = Gpm::new(GpmConfig { limit_weight, limit_margin, ..GpmConfig::default() }, 3);
            let e = evaluate(&d, &set, &mut gpm, 600, |_, _| {})?;
            println!(
                "limit weight {limit_weight} margin {limit_margin}: success {:.3} ceiling {:.3} fraction {:.3} collisions {} timeouts {}",
                e.success_rate(),
                e.ceiling(),
                e.fraction_of_ceiling(),
                e.collisions,
                e.timeouts
            );
        }
    }
    Ok(())
}
