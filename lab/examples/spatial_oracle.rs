//! How the spatial oracle's walks end on a robot's static episodes: `cargo run --release -p
//! spacebot-lab --example spatial_oracle -- URDF DISTRIBUTION EPISODES OBSTACLES SEED`. Prints the count
//! of each way's end (clear, collision, joint limit, timeout, singular) over both directions, and the
//! ceiling (docs/journal, issue 38).

use std::collections::BTreeMap;

use spacebot_bench::{Distribution, Oracle, OracleConfig, WayEnd, generate_for};
use spacebot_dyn::spatial::{SpatialRobot, urdf};
use spacebot_geom::spatial::SpatialGeometry;
use spacebot_planner::kind::Spatial;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).map_or("robots/spacebot7.urdf", String::as_str);
    let distribution = Distribution::from_name(args.get(2).map_or("free", String::as_str))?;
    let count: usize = args.get(3).map_or(Ok(100), |s| s.parse())?;
    let obstacles: usize = args.get(4).map_or(Ok(1), |s| s.parse())?;
    let seed: u64 = args.get(5).map_or(Ok(0), |s| s.parse())?;
    let description = urdf::load_urdf(std::path::Path::new(path), None)?;
    let robot = SpatialRobot::new(description.clone())?;
    let geometry = SpatialGeometry::new(&robot)?;
    let set = generate_for::<Spatial>(&robot, &geometry, distribution, count, obstacles, seed)?;
    let config = OracleConfig::for_robot::<Spatial>(&description, 600);
    let mut oracle = Oracle::<Spatial>::for_robot(&robot, geometry, description.settings.safe_distance, config)?;
    let mut ends: BTreeMap<String, usize> = BTreeMap::new();
    let mut feasible = 0;
    let started = std::time::Instant::now();
    for e in &set.episodes {
        let obstacles = e.obstacles_at_start(&description);
        let state = e.state();
        feasible += usize::from(oracle.decide(&robot, &state, &obstacles)?.is_feasible());
        for way in [1, -1] {
            let end = match oracle.walk_way(&robot, &state, &obstacles, way)? {
                WayEnd::Clear(_) => "clear".to_string(),
                other => format!("{other:?}"),
            };
            *ends.entry(end).or_default() += 1;
        }
    }
    println!(
        "{} episodes of `{}` ({} obstacles, seed {seed}): ceiling {feasible} ({:.1}%), {:.2} s",
        set.episodes.len(),
        distribution.name(),
        obstacles,
        100.0 * feasible as f64 / set.episodes.len() as f64,
        started.elapsed().as_secs_f64()
    );
    println!("way ends over both directions: {ends:?}");
    println!("rejections: {:?}", set.rejections);
    Ok(())
}
