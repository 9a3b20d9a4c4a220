//! `config.toml` version 2 and the migration of version-1 files: every committed model's configuration
//! loads, moved keys land in their tables, retired keys pass only at their no-op values.

use std::path::Path;

use spacebot_rl::config::REMOVED_AFTER;
use spacebot_rl::{CONFIG_VERSION, StateKind, TrainConfig};

/// Every `config.toml` under `models/`.
fn committed_configs() -> Vec<std::path::PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
    let mut out = Vec::new();
    let mut stack = vec![root];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.file_name().is_some_and(|n| n == "config.toml") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn every_committed_configuration_loads_and_round_trips_through_version_2() {
    let configs = committed_configs();
    assert!(configs.len() >= 14, "{} configurations found", configs.len());
    for path in configs {
        let config = TrainConfig::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(config.version, CONFIG_VERSION);
        let text = config.to_toml().unwrap();
        assert!(text.starts_with("version = 2"), "{text}");
        assert_eq!(TrainConfig::from_toml(&text, "round trip").unwrap(), config, "{}", path.display());
    }
    // The guided runs' settings moved to [guide] and [explore].
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
    let guided = TrainConfig::load(&models.join("beyond/guided-random-init/config.toml")).unwrap();
    assert_eq!((guided.guide.fraction, guided.guide.capacity, guided.guide.min_speed), (0.05, 20_000, 0.25));
    assert_eq!((guided.guide.weight, guided.guide.batch), (10.0, 32));
    assert_eq!((guided.explore.warmup_steps, guided.explore.epsilon, guided.explore.hold), (1000, 0.0, 1));
    assert_eq!((guided.state, guided.sac.n_step), (StateKind::NullSpaceMargins, 3));
    let paper = TrainConfig::load(&models.join("curriculum/config.toml")).unwrap();
    assert_eq!(paper, TrainConfig::default(), "the paper's run is the default configuration");
}

#[test]
fn a_retired_key_passes_at_its_no_op_value_and_is_an_error_naming_it_otherwise() {
    for (text, key) in [
        ("restart_fraction = 0.25\n", "restart_fraction"),
        ("[reward]\nprogress_shaping = 5.0\n", "reward.progress_shaping"),
        ("[sac]\naction_search = 8\n", "sac.action_search"),
    ] {
        let e = TrainConfig::from_toml(text, "old.toml").unwrap_err().to_string();
        assert!(e.contains("old.toml") && e.contains(key) && e.contains(REMOVED_AFTER), "{text}: {e}");
        let no_op = text.replace("0.25", "0.0").replace("5.0", "0.0").replace("= 8", "= 0");
        TrainConfig::from_toml(&no_op, "old.toml").unwrap_or_else(|e| panic!("{no_op}: {e}"));
    }
    // Keys that only tuned a switched-off option pass at any value.
    let tuned = "restart_pool = 3\n[reward]\nshaping_horizon = 7\n[sac]\naction_search_weight = 2.0\naction_search_margin = 1.0\n";
    assert_eq!(TrainConfig::from_toml(tuned, "old.toml").unwrap(), TrainConfig::default());
    for state in ["null-space-gradients", "null-space-margins-task"] {
        let e = TrainConfig::from_toml(&format!("state = \"{state}\"\n"), "old.toml").unwrap_err().to_string();
        assert!(e.contains(state) && e.contains(REMOVED_AFTER), "{e}");
    }
    // Version 2 has none of them: there they are unknown keys.
    let e = TrainConfig::from_toml("version = 2\nrestart_fraction = 0.0\n", "new.toml").unwrap_err().to_string();
    assert!(e.contains("restart_fraction"), "{e}");
    let e = TrainConfig::from_toml("version = 2\n[sac]\nwarmup_steps = 10\n", "new.toml").unwrap_err().to_string();
    assert!(e.contains("warmup_steps"), "{e}");
}

#[test]
fn version_1_keys_move_to_their_tables_and_unknown_versions_are_refused() {
    let v1 = "guide_fraction = 0.1\nguide_capacity = 50\nguide_min_speed = 0.5\n[sac]\nwarmup_steps = 7\n\
              exploration_epsilon = 0.2\nexploration_hold = 3\nguide_weight = 2.0\nguide_batch = 4\n";
    let c = TrainConfig::from_toml(v1, "v1").unwrap();
    assert_eq!(
        (c.guide.fraction, c.guide.capacity, c.guide.min_speed, c.guide.weight, c.guide.batch),
        (0.1, 50, 0.5, 2.0, 4)
    );
    assert_eq!((c.explore.warmup_steps, c.explore.epsilon, c.explore.hold), (7, 0.2, 3));
    let v2 = "version = 2\n[guide]\nfraction = 0.1\ncapacity = 50\nmin_speed = 0.5\nweight = 2.0\nbatch = 4\n\
              [explore]\nwarmup_steps = 7\nepsilon = 0.2\nhold = 3\n";
    assert_eq!(TrainConfig::from_toml(v2, "v2").unwrap(), c);
    for (text, needle) in
        [("version = 3\n", "version"), ("version = \"two\"\n", "version"), ("epochs = -1\n", "epochs")]
    {
        let e = TrainConfig::from_toml(text, "x.toml").unwrap_err().to_string();
        assert!(e.contains("x.toml") && e.contains(needle), "{text}: {e}");
    }
    let e = TrainConfig::from_toml("[sac]\nlearning_rat = 0.1\n", "x.toml").unwrap_err().to_string();
    assert!(e.contains("learning_rat"), "{e}");
}

#[cfg(not(feature = "candle"))]
#[test]
fn a_candle_run_without_the_feature_is_an_error_naming_it() {
    let config = TrainConfig { learner: spacebot_rl::LearnerKind::Candle, ..TrainConfig::default() };
    let e = spacebot_rl::Trainer::new(config).err().expect("refused").to_string();
    assert!(e.contains("candle") && e.contains("feature"), "{e}");
}
