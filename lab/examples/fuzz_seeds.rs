//! Writes the seed corpus of the fuzz targets into `fuzz/corpus/<target>/`: valid files of every kind
//! (the fuzzer mutates them; the stable test replays them).
//!
//! `cargo run -p spacebot-lab --example fuzz_seeds`

use std::path::Path;
use std::sync::atomic::AtomicBool;

use spacebot_dyn::{ParameterSet, RobotDescription};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::episodes::{Distribution, generate};
use spacebot_rl::{ExploreConfig, SacConfig, TrainConfig, Trainer};
use spacebot_tests::pack;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let corpus = root.join("fuzz/corpus");
    let put = |target: &str, name: &str, bytes: &[u8]| {
        let dir = corpus.join(target);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(name), bytes).unwrap();
    };
    for set in [ParameterSet::Paper, ParameterSet::UniformRod] {
        let d: RobotDescription = set.description();
        put("robot_toml", &format!("{}.toml", d.name), d.to_toml_string().unwrap().as_bytes());
    }
    let scenario = "name = \"two-obstacles\"\nrobot = \"uniform-rod\"\nsteps = 10\nstop_when_clear = false\n\
                    [initial]\nbase = [-0.2, 0.0]\nq_deg = [-45.0, -90.0, 45.0]\n[task]\nkind = \"line\"\n\
                    end = [-0.12, -0.21]\nduration = 4.0\nblend = 1.0\n[[obstacles]]\nradius = 0.005\n\
                    motion = { kind = \"static\", position = [0.3, 0.3] }\n[[obstacles]]\nradius = 0.005\n\
                    motion = { kind = \"lspb\", start = [0.3, -0.3], end = [0.2, -0.3], duration = 3.0, blend = 1.0 }\n";
    put("scenario_toml", "two-obstacles.toml", scenario.as_bytes());
    let hold = "name = \"hold\"\nrobot = \"paper\"\nsteps = 5\n[initial]\nbase = [-0.2, 0.0]\nbase_theta_deg = 3.0\n\
                q_deg = [20.0, -130.0, 140.0]\n[task]\nkind = \"hold\"\n";
    put("scenario_toml", "hold.toml", hold.as_bytes());

    let robot = spacebot_dyn::FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let set = generate(&robot, &geometry, Distribution::Free, 2, 2, 7).unwrap();
    let tmp = std::env::temp_dir().join(format!("spacebot-seeds-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    set.save(&tmp.join("episodes.json")).unwrap();
    put("episodes_json", "free-2x2.json", &std::fs::read(tmp.join("episodes.json")).unwrap());

    let model = root.join("models/curriculum");
    let (json, weights) =
        (std::fs::read(model.join("actor.json")).unwrap(), std::fs::read(model.join("actor.safetensors")).unwrap());
    put("actor", "curriculum", &pack(&json, &weights));
    put("safetensors", "curriculum-actor.safetensors", &weights);
    for ensemble in ["median5-guided", "median9-success"] {
        put(
            "ensemble_json",
            ensemble,
            &std::fs::read(root.join("models/beyond").join(ensemble).join("ensemble.json")).unwrap(),
        );
    }

    let config = TrainConfig {
        epochs: 1,
        episodes_per_epoch: 1,
        test_episodes: 1,
        max_steps: 10,
        free_eval_every: 0,
        sac: SacConfig { hidden: 4, batch_size: 4, buffer_size: 8, ..SacConfig::default() },
        explore: ExploreConfig { warmup_steps: 4, ..ExploreConfig::default() },
        ..TrainConfig::default()
    };
    let mut trainer = Trainer::new(config).unwrap();
    trainer.run_epoch(None, &AtomicBool::new(false)).unwrap();
    trainer.save(&tmp.join("run"), "seed").unwrap();
    let saved = spacebot_rl::io::resolve_saved(&tmp.join("run")).unwrap();
    let (tensors, json) = spacebot_rl::Checkpoint::files(&saved);
    let (tensors, json) = (std::fs::read(tensors).unwrap(), std::fs::read(json).unwrap());
    put("checkpoint", "tiny", &pack(&json, &tensors));
    put("safetensors", "tiny-checkpoint.safetensors", &tensors);
    let _ = std::fs::remove_dir_all(&tmp);
    println!("wrote the seed corpus in {}", corpus.display());
}
