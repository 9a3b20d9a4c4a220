//! Checks a relaxed agent's outcomes two ways on development `free` episodes: driven through the RL
//! environment it trained in, and deployed (`model:DIR`, inside its filter) in the simulator's loop.
//! `cargo run -p spacebot-lab --example relaxed_agent_check -- MODEL_DIR DISTRIBUTION EPISODES TUBE_MM`

use spacebot_planner::episodes::{Distribution, generate};
use spacebot_planner::{NullSpacePolicy, Simulator};
use spacebot_rl::{EnvConfig, Environment, FixedEpisode, ModelPolicy, NullSpaceEnv};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir = std::path::PathBuf::from(&args[1]);
    let distribution = Distribution::from_name(&args[2]).unwrap();
    let count: usize = args[3].parse().unwrap();
    let tube_mm: f64 = args[4].parse().unwrap();
    let description = spacebot_dyn::ParameterSet::Paper.description();
    let robot = spacebot_dyn::FreeFloatingRobot::new(description.clone()).unwrap();
    let geometry = spacebot_geom::RobotGeometry::new(spacebot_geom::GeometryConfig::default()).unwrap();
    let set = generate(&robot, &geometry, distribution, count, 1, 0).unwrap();
    let mut bare = ModelPolicy::load(&dir).unwrap();
    let info = bare.info().clone();
    let config = EnvConfig {
        state: info.state,
        action: info.action,
        action_repeat: info.action_repeat,
        delta: tube_mm * 1e-3,
        filter: true,
        ..EnvConfig::default()
    };
    let mut env = NullSpaceEnv::new(config, FixedEpisode::of(&set.episodes[0])).unwrap();
    let mut deployed = spacebot_bench::policies::by_name(&format!("model:{}", dir.display()), 3).unwrap();
    let mut obs = vec![0.0; env.observation_len()];
    let mut action = [0.0f32];
    let (mut env_ok, mut sim_ok, mut differ) = (0, 0, 0);
    for (i, e) in set.episodes.iter().enumerate() {
        *env.source_mut() = FixedEpisode::of(e);
        env.reset(0, &mut obs).unwrap();
        let scenario = env.simulator().scenario().clone();
        let end = loop {
            bare.action(&obs, &mut action).unwrap();
            let t = env.step(&[f64::from(action[0])], &mut obs).unwrap();
            if t.terminated || t.truncated {
                break (t.info.success, t.info.steps, t.terminated);
            }
        };
        deployed.reset();
        let (outcome, _) = Simulator::new(scenario).unwrap().run(&mut deployed).unwrap();
        env_ok += usize::from(end.0);
        sim_ok += usize::from(outcome.success());
        if end.0 != outcome.success() || end.1 != outcome.steps {
            differ += 1;
            println!(
                "episode {i}: env success {} after {} steps (terminated {}), simulator {} after {} ({:?})",
                end.0,
                end.1,
                end.2,
                outcome.success(),
                outcome.steps,
                outcome.termination
            );
        }
    }
    println!("env {env_ok}/{count}, simulator {sim_ok}/{count}, {differ} differ");
}
