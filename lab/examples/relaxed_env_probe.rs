//! Probe of the relaxed agent's environment (issue 37): constant decisions on development episodes,
//! with and without the filter, to see what the environment lets a simple policy reach.
//! `cargo run -p spacebot-lab --example relaxed_env_probe -- DISTRIBUTION EPISODES TUBE_MM`

use spacebot_planner::episodes::{Distribution, generate};
use spacebot_rl::{ActionKind, EnvConfig, Environment, FixedEpisode, NullSpaceEnv, StateKind};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let distribution = Distribution::from_name(args.get(1).map_or("free", String::as_str)).unwrap();
    let count: usize = args.get(2).map_or(30, |s| s.parse().unwrap());
    let tube_mm: f64 = args.get(3).map_or(10.0, |s| s.parse().unwrap());
    let description = spacebot_dyn::ParameterSet::Paper.description();
    let robot = spacebot_dyn::FreeFloatingRobot::new(description.clone()).unwrap();
    let geometry = spacebot_geom::RobotGeometry::new(spacebot_geom::GeometryConfig::default()).unwrap();
    let set = generate(&robot, &geometry, distribution, count, 1, 0).unwrap();
    for filter in [false, true] {
        for null in [-1i8, 1] {
            let config = EnvConfig {
                state: StateKind::RelaxedMotion,
                action: ActionKind::RelaxedDiscrete,
                action_repeat: 5,
                delta: tube_mm * 1e-3,
                filter,
                ..EnvConfig::default()
            };
            let mut env = NullSpaceEnv::new(config, FixedEpisode::of(&set.episodes[0])).unwrap();
            let mut obs = vec![0.0; env.observation_len()];
            let (mut ok, mut hits, mut exits, mut interventions, mut periods) = (0, 0, 0, 0, 0);
            for e in &set.episodes {
                *env.source_mut() = FixedEpisode::of(e);
                env.reset(0, &mut obs).unwrap();
                let action = [ActionKind::relaxed_index(null, 0) as f64];
                loop {
                    let t = env.step(&action, &mut obs).unwrap();
                    interventions += t.info.interventions;
                    if t.terminated || t.truncated {
                        ok += usize::from(t.info.success);
                        hits += usize::from(t.info.collision);
                        exits += usize::from(env.simulator().relaxed_track().tube_exit.is_some());
                        periods += t.info.steps;
                        break;
                    }
                }
            }
            println!(
                "filter {filter} null {null:+}: success {ok}/{count}, collisions {hits}, tube exits {exits}, interventions {interventions} of {periods} periods"
            );
        }
    }
}
