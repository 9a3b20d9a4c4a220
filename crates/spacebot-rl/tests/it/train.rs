//! Training runs: exact resume from a checkpoint, typed errors for damaged checkpoints, the training CSV.

use std::sync::atomic::AtomicBool;

use crate::common;

use spacebot_rl::{
    ActionKind, ActorModel, Checkpoint, EpochOutcome, Error, ExploreConfig, GuideConfig, Interface, ModelPolicy,
    SacConfig, StateKind, Strategy, TrainConfig, Trainer,
};

use common::{run, tiny};

/// The rows without wall time (the only field that is not reproducible).
fn rows_without_time(trainer: &Trainer) -> Vec<String> {
    trainer.rows().iter().map(|r| format!("{:?}", spacebot_rl::EpochRow { wall_s: 0.0, ..r.clone() })).collect()
}

#[test]
fn e_epochs_straight_equal_half_then_resume_then_half_bit_for_bit() {
    // Both strategies with the paper's SAC, and the SAC options beyond it that keep state between steps
    // (n-step transitions), draw from the learner's RNG (exploration steps held for several decisions)
    // or depend on the epoch (a falling learning rate).
    let mut beyond = tiny(Strategy::RandomInit);
    beyond.sac = SacConfig { n_step: 3, final_learning_rate: Some(2e-4), ..beyond.sac };
    beyond.explore = ExploreConfig { epsilon: 0.2, hold: 3, ..beyond.explore };
    // The oracle's guidance (a ring small enough to wrap, labelled states drawn by every update).
    let mut guided = tiny(Strategy::RandomInit);
    guided.guide = GuideConfig { fraction: 0.5, capacity: 7, batch: 4, ..GuideConfig::default() };
    // Moving episodes among the training episodes (their own simulators at reset).
    let moving = TrainConfig { moving_fraction: 0.5, ..tiny(Strategy::RandomInit) };
    let configs = [tiny(Strategy::Curriculum), tiny(Strategy::RandomInit), beyond, guided, moving];
    for (k, config) in configs.into_iter().enumerate() {
        let strategy = config.strategy;
        let mut straight = guided_trainer(Trainer::new(config.clone()).unwrap());
        run(&mut straight, 4);

        let dir = std::env::temp_dir().join(format!("spacebot-resume-{k}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut first = guided_trainer(Trainer::new(config).unwrap());
        run(&mut first, 2);
        first.save(&dir, "test").unwrap();
        drop(first);
        let mut resumed = guided_trainer(Trainer::resume(&dir).unwrap());
        assert_eq!(resumed.progress().epochs_done, 2);
        run(&mut resumed, 2);
        assert!(resumed.finished());

        assert!(straight.progress().gradient_steps > 0, "the learner took gradient steps");
        assert_eq!(
            straight.learner().state().unwrap(),
            resumed.learner().state().unwrap(),
            "{}: learner state",
            strategy.name()
        );
        assert_eq!(rows_without_time(&straight), rows_without_time(&resumed), "{}: rows", strategy.name());
        assert_eq!(straight.progress().q_m0, resumed.progress().q_m0);
        assert_eq!(straight.guide_buffer(), resumed.guide_buffer(), "{}: guided states", strategy.name());
        assert_eq!(straight.progress().guide_corrections, resumed.progress().guide_corrections);
        if k == 3 {
            assert!(straight.progress().guide_corrections > 7, "the guide ring wrapped");
            assert_eq!(straight.guide_buffer().len(), 7);
        }
        let (best, actor) = straight.best().expect("the fixed set was evaluated");
        assert_eq!(Some((best, actor)), resumed.best(), "{}: the best actor", strategy.name());
        let saved = spacebot_rl::io::resolve_saved(&dir).unwrap();
        assert!(saved.join("best").join("actor.json").is_file(), "the best actor saved beside the checkpoint");
        let csv = std::fs::read_to_string(saved.join("train.csv")).unwrap();
        assert!(csv.starts_with("epoch,env_steps,gradient_steps,"));
        assert_eq!(csv.lines().count(), 3, "header and the two epochs saved");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// A guide that replaces an action whose first component is below 0.3 by full speed (1) in every
/// component, and counts what it was asked.
struct Eager(std::sync::Arc<std::sync::atomic::AtomicUsize>);

impl spacebot_rl::Relabel for Eager {
    fn relabel(&mut self, _: &spacebot_planner::Observation<'_>, label: &mut [f32]) -> spacebot_rl::Result<bool> {
        self.0.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if label[0] >= 0.3 {
            return Ok(false);
        }
        label.fill(1.0);
        Ok(true)
    }
}

/// `trainer` with the [`Eager`] guide attached when its configuration asks for guidance.
fn guided_trainer(mut trainer: Trainer) -> Trainer {
    if trainer.config().guided() {
        trainer.set_guide(Box::new(Eager(Default::default())));
    }
    trainer
}

#[test]
fn guidance_asks_its_share_of_the_decisions_after_the_warm_up_and_keeps_the_replaced_labels() {
    let guide = GuideConfig { fraction: 0.25, ..GuideConfig::default() };
    let config = TrainConfig { guide, free_eval_every: 0, ..tiny(Strategy::RandomInit) };
    let warmup = config.explore.warmup_steps as u64;
    // Without a guide the first guided decision is an error naming the setting.
    let mut bare = Trainer::new(config.clone()).unwrap();
    let e = bare.run_epoch(None, &AtomicBool::new(false)).expect_err("no guide attached");
    assert!(e.to_string().contains("guide.fraction"), "{e}");
    let asked = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut trainer = Trainer::new(config).unwrap();
    trainer.set_guide(Box::new(Eager(asked.clone())));
    run(&mut trainer, 4);
    let p = trainer.progress();
    let decisions = (p.env_steps - warmup) as f64;
    let queries = p.guide_queries as f64;
    assert_eq!(
        asked.load(std::sync::atomic::Ordering::Relaxed) as u64,
        p.guide_queries,
        "every query reached the guide"
    );
    // Binomial(decisions, 0.25): within four standard deviations.
    let sd = (decisions * 0.25 * 0.75).sqrt();
    assert!((queries - 0.25 * decisions).abs() < 4.0 * sd, "{queries} queries of {decisions} decisions");
    assert!(p.guide_corrections > 0 && p.guide_corrections < p.guide_queries, "some actions were replaced, not all");
    let guide = trainer.guide_buffer();
    assert_eq!(guide.len() as u64, p.guide_corrections.min(guide.capacity() as u64));
    // The model says it was guided.
    let model = trainer.model("test").unwrap();
    let note = model.info().provenance.get("guided").expect("provenance names the guidance");
    assert!(note.starts_with(&format!("{} of {} queried", p.guide_corrections, p.guide_queries)), "{note}");
    let base = TrainConfig::default();
    for guide in [
        GuideConfig { fraction: 1.5, ..GuideConfig::default() },
        GuideConfig { fraction: 0.1, capacity: 0, ..GuideConfig::default() },
        GuideConfig { min_speed: f64::NAN, ..GuideConfig::default() },
    ] {
        let e = TrainConfig { guide, ..base.clone() }.validate().expect_err("refused");
        assert!(e.to_string().contains("guide.fraction"), "{e}");
    }
}

#[test]
fn the_trainer_keeps_the_actor_of_its_best_free_evaluation() {
    // Every epoch evaluates the fixed set; the kept actor is the one after the epoch with the highest
    // success, the later of equals, and it is what `best/` deploys.
    let mut config = tiny(Strategy::RandomInit);
    config.epochs = 8;
    config.free_eval_every = 1;
    config.free_eval_episodes = 6;
    let mut trainer = Trainer::new(config).unwrap();
    assert!(trainer.best().is_none(), "nothing evaluated yet");
    let stop = AtomicBool::new(false);
    let mut evaluated = Vec::new();
    for _ in 0..8 {
        let EpochOutcome::Finished(row) = trainer.run_epoch(None, &stop).unwrap() else { panic!("interrupted") };
        evaluated.push((
            row.epoch,
            row.free_success.expect("evaluated every epoch"),
            trainer.learner().actor().unwrap(),
        ));
    }
    let top = evaluated.iter().map(|e| e.1).fold(f64::NEG_INFINITY, f64::max);
    let (epoch, success, actor) = evaluated.iter().rev().find(|e| e.1 == top).unwrap();
    let (best, kept) = trainer.best().unwrap();
    assert_eq!((best.epoch, best.success), (*epoch, *success));
    assert_eq!(kept, actor);
    let dir = std::env::temp_dir().join(format!("spacebot-best-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    trainer.save(&dir, "test").unwrap();
    let model = ActorModel::load(&dir.join("best")).unwrap();
    assert_eq!(model.mlp(), actor);
    assert_eq!(model.info().provenance.get("epochs"), Some(&epoch.to_string()));
    let row = &trainer.rows()[epoch - 1];
    assert_eq!(model.info().provenance.get("env_steps"), Some(&row.env_steps.to_string()));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn snapshots_keep_the_actor_of_every_nth_epoch_and_only_those() {
    let config = TrainConfig { snapshot_every: 2, free_eval_every: 0, ..tiny(Strategy::RandomInit) };
    let mut trainer = Trainer::new(config).unwrap();
    let dir = std::env::temp_dir().join(format!("spacebot-snapshots-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut actors = Vec::new();
    for _ in 0..4 {
        run(&mut trainer, 1);
        actors.push(trainer.learner().actor().unwrap());
        // Saved after every epoch, as a run with checkpoint_every = 1 would be.
        trainer.save(&dir, "test").unwrap();
    }
    for (i, actor) in actors.iter().enumerate() {
        let epoch = i + 1;
        let snapshot = Trainer::snapshot_dir(&dir, epoch);
        if epoch % 2 == 0 {
            let model = ActorModel::load(&snapshot).unwrap();
            assert_eq!(model.mlp(), actor, "epoch {epoch}: the actor after that epoch");
            assert_eq!(model.info().provenance.get("epochs"), Some(&epoch.to_string()));
        } else {
            assert!(!snapshot.exists(), "epoch {epoch} is not a multiple of 2");
        }
    }
    assert_ne!(actors[1], actors[3], "the two snapshots differ, so the comparison above could fail");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_trainer_lowers_the_learning_rate_epoch_by_epoch() {
    // Three epochs from 1e-3 down to 0: 1e-3, 5e-4, 0; in the last the networks stand still.
    let config = TrainConfig {
        epochs: 3,
        sac: SacConfig { final_learning_rate: Some(0.0), ..tiny(Strategy::RandomInit).sac },
        ..tiny(Strategy::RandomInit)
    };
    let mut trainer = Trainer::new(config.clone()).unwrap();
    let mut actors = Vec::new();
    for expected in [1e-3, 5e-4, 0.0] {
        run(&mut trainer, 1);
        assert_eq!(trainer.learner().learning_rate(), expected);
        actors.push(trainer.learner().actor().unwrap());
    }
    let steps = trainer.rows().iter().map(|r| r.gradient_steps).collect::<Vec<_>>();
    assert!(steps[2] > steps[1] && steps[1] > 0, "gradient steps in every epoch: {steps:?}");
    assert_ne!(actors[0], actors[1], "the actor learns at 5e-4");
    assert_eq!(actors[1], actors[2], "and stands still at 0");
    // Without a schedule the last epoch moves it.
    let mut constant = Trainer::new(TrainConfig { sac: tiny(Strategy::RandomInit).sac, ..config }).unwrap();
    run(&mut constant, 2);
    let second = constant.learner().actor().unwrap();
    run(&mut constant, 1);
    assert_eq!(constant.learner().learning_rate(), 1e-3);
    assert_ne!(second, constant.learner().actor().unwrap());
}

#[test]
fn the_curriculum_moves_q_m0_and_random_init_does_not() {
    let mut curriculum = Trainer::new(TrainConfig { return_threshold: -1e9, ..tiny(Strategy::Curriculum) }).unwrap();
    let start = curriculum.progress().q_m0.clone();
    run(&mut curriculum, 1);
    assert_ne!(curriculum.progress().q_m0, start, "every episode beats R_s = -1e9, so q_m0 moved");
    for (q, q0) in curriculum.progress().q_m0.iter().zip(&start) {
        assert!((q - q0).abs() <= 3.0 * 15f64.to_radians() + 1e-12, "three steps of at most 15 deg");
    }
    let mut random = Trainer::new(tiny(Strategy::RandomInit)).unwrap();
    let start = random.progress().q_m0.clone();
    run(&mut random, 1);
    assert_eq!(random.progress().q_m0, start);
}

#[test]
fn a_raised_stop_flag_interrupts_before_the_next_episode() {
    let mut trainer = Trainer::new(tiny(Strategy::Curriculum)).unwrap();
    let stop = AtomicBool::new(true);
    assert_eq!(trainer.run_epoch(None, &stop).unwrap(), EpochOutcome::Interrupted);
    assert_eq!(trainer.progress().env_steps, 0);
}

#[test]
fn damaged_or_foreign_checkpoints_are_typed_errors() {
    let dir = std::env::temp_dir().join(format!("spacebot-damaged-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut trainer = Trainer::new(tiny(Strategy::Curriculum)).unwrap();
    run(&mut trainer, 1);
    trainer.save(&dir, "test").unwrap();
    let saved = spacebot_rl::io::resolve_saved(&dir).unwrap();
    let (tensors, json) = Checkpoint::files(&saved);

    // Missing directory.
    assert!(matches!(Trainer::resume(&dir.join("nowhere")), Err(Error::Io { .. })));
    // A flipped byte anywhere (here in the replay buffer, the file's last bytes) is named by the manifest.
    let manifest = spacebot_rl::Manifest::load(&saved).unwrap().expect("written by save");
    assert_eq!(manifest.kind, spacebot_rl::ManifestKind::Checkpoint);
    assert!(manifest.files.contains_key("checkpoint.safetensors") && manifest.files.contains_key("actor.json"));
    let mut bytes = std::fs::read(&tensors).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 4;
    std::fs::write(&tensors, &bytes).unwrap();
    let e = Trainer::resume(&dir).err().expect("a flipped byte accepted");
    assert!(e.to_string().contains("checkpoint.safetensors") && e.to_string().contains("manifest"), "{e}");
    bytes[last] ^= 4;
    std::fs::write(&tensors, &bytes).unwrap();
    assert!(Trainer::resume(&dir).is_ok());
    // Without the manifest (a run stopped between its writes) the files are still checked themselves.
    std::fs::remove_file(saved.join(spacebot_rl::MANIFEST_FILE)).unwrap();
    // Truncated weights.
    let bytes = std::fs::read(&tensors).unwrap();
    std::fs::write(&tensors, &bytes[..bytes.len() / 2]).unwrap();
    let e = Trainer::resume(&dir).err().expect("truncated file accepted");
    assert!(matches!(e, Error::Checkpoint { .. }), "{e}");
    assert!(e.to_string().contains("checkpoint.safetensors"), "{e}");
    std::fs::write(&tensors, &bytes).unwrap();
    assert!(Trainer::resume(&dir).is_ok());
    // A JSON from another moment of the run.
    let text = std::fs::read_to_string(&json).unwrap();
    std::fs::write(&json, text.replacen("\"token\":\"", "\"token\":\"x", 1)).unwrap();
    let e = Trainer::resume(&dir).err().expect("mismatched pair accepted");
    assert!(e.to_string().contains("different moments"), "{e}");
    // A foreign JSON.
    std::fs::write(&json, "{\"hello\": 1}").unwrap();
    assert!(matches!(Trainer::resume(&dir), Err(Error::Checkpoint { .. })));
    // The model files: truncated weights, foreign JSON.
    let (weights, info) = ActorModel::files(&saved);
    let bytes = std::fs::read(&weights).unwrap();
    std::fs::write(&weights, &bytes[..100]).unwrap();
    assert!(matches!(ActorModel::load(&dir), Err(Error::Checkpoint { .. })));
    std::fs::write(&weights, &bytes).unwrap();
    assert!(ActorModel::load(&dir).is_ok());
    std::fs::write(&info, "[1, 2]").unwrap();
    assert!(matches!(ActorModel::load(&dir), Err(Error::Checkpoint { .. })));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn training_configs_read_from_toml_and_name_bad_keys() {
    let dir = std::env::temp_dir().join(format!("spacebot-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("good.toml");
    std::fs::write(&good, "epochs = 7\n[reward]\ncollision_penalty = -4000.0\n[sac]\nbatch_size = 64\n").unwrap();
    let config = TrainConfig::load(&good).unwrap();
    assert_eq!(config.epochs, 7);
    assert_eq!(config.reward.collision_penalty, -4000.0);
    assert_eq!(config.reward.lambda_1, 10.0, "unnamed keys keep the paper's values");
    assert_eq!(config.sac.batch_size, 64);
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "epochs = 7\nepohcs = 8\n").unwrap();
    let e = TrainConfig::load(&bad).expect_err("unknown key accepted");
    assert!(matches!(e, Error::InvalidConfig { .. }) && e.to_string().contains("epohcs"), "{e}");
    std::fs::write(&bad, "[sac]\nbatch_size = 0\n").unwrap();
    assert!(matches!(TrainConfig::load(&bad), Err(Error::InvalidConfig { .. })));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn states_and_actions_beyond_the_paper_travel_with_checkpoints_and_models() {
    for (state, action, action_repeat, width, act) in [
        (StateKind::NullSpaceMargins, ActionKind::Joint, 1, 22, 3),
        (StateKind::NullSpaceRates, ActionKind::NullSpeed, 4, 18, 1),
    ] {
        let dir = std::env::temp_dir().join(format!("spacebot-kinds-{}-{}", std::process::id(), state.name()));
        let _ = std::fs::remove_dir_all(&dir);
        let config = TrainConfig { state, action, action_repeat, ..tiny(Strategy::RandomInit) };
        let mut trainer = Trainer::new(config).unwrap();
        assert_eq!(
            (trainer.learner().actor().unwrap().shape().input, trainer.learner().actor().unwrap().shape().output),
            (width, 2 * act)
        );
        run(&mut trainer, 1);
        trainer.save(&dir, "test").unwrap();
        let resumed = Trainer::resume(&dir).unwrap();
        assert_eq!((resumed.config().state, resumed.config().action), (state, action));
        assert_eq!(resumed.config().action_repeat, action_repeat);
        let policy = ModelPolicy::load(&dir).unwrap();
        let info = policy.info();
        assert_eq!(info.interface(), Interface { joints: 3, state, action, action_repeat });
        assert_eq!((info.obs_dim, info.act_dim), (width, act));
        // A model file whose state kind does not fit its input width is refused.
        let saved = spacebot_rl::io::resolve_saved(&dir).unwrap();
        let (_, file) = ActorModel::files(&saved);
        let text = std::fs::read_to_string(&file).unwrap();
        let wrong = text.replacen(&format!("\"state\": \"{}\"", state.name()), "\"state\": \"paper\"", 1);
        assert_ne!(wrong, text);
        std::fs::write(&file, wrong).unwrap();
        // The manifest catches the edit first; without it, the widths do.
        assert!(matches!(ActorModel::load(&dir), Err(Error::Checkpoint { message }) if message.contains("actor.json")));
        std::fs::remove_file(saved.join(spacebot_rl::MANIFEST_FILE)).unwrap();
        assert!(matches!(ActorModel::load(&dir), Err(Error::InvalidConfig { .. })));
        let _ = std::fs::remove_dir_all(&dir);
    }
    // Files written before the fields existed are the paper's interface.
    let old = r#"{"format": "spacebot-actor", "version": 1, "obs_dim": 14, "act_dim": 3, "hidden": 8,
        "observation_scale": [1,1,1,1,1,1,1,1,1,1,1,1,1,1], "phi_max": 0.17}"#;
    let info: spacebot_rl::ModelInfo = serde_json::from_str(old).unwrap();
    assert_eq!(info.interface(), Interface::paper(3));
}

/// Kolmogorov-Smirnov distance of `x` from the uniform distribution on `[-1, 1]`.
fn ks_uniform(x: &mut [f32]) -> f64 {
    x.sort_by(f32::total_cmp);
    let n = x.len() as f64;
    x.iter()
        .enumerate()
        .map(|(i, &v)| {
            let cdf = ((f64::from(v) + 1.0) / 2.0).clamp(0.0, 1.0);
            (cdf - i as f64 / n).abs().max(((i + 1) as f64 / n - cdf).abs())
        })
        .fold(0.0, f64::max)
}

#[test]
fn exploration_hold_repeats_each_uniform_action_for_a_zeta_distributed_run() {
    // With epsilon 1 every decision after the warm-up explores, so the stored actions (one-step
    // transitions, in order) come in runs of one uniform draw each, cut at episode ends.
    // (share of stored actions equal to the one before, longest run)
    let run_with = |hold: usize| {
        let mut config = tiny(Strategy::RandomInit);
        config.sac.buffer_size = 5000;
        config.explore = ExploreConfig { epsilon: 1.0, hold, ..config.explore };
        let mut trainer = Trainer::new(config).unwrap();
        run(&mut trainer, 4);
        let (_, buffer) = trainer.learner_and_buffer();
        let [_, act, ..] = buffer.columns();
        let m = buffer.dims().1;
        let steps = 40..buffer.len();
        assert!(steps.len() >= 150, "only {} steps after the warm-up", steps.len());
        let (mut repeats, mut run, mut longest) = (0usize, 1usize, 1usize);
        for k in steps.start + 1..steps.end {
            if act[k * m..(k + 1) * m] == act[(k - 1) * m..k * m] {
                repeats += 1;
                run += 1;
                longest = longest.max(run);
            } else {
                run = 1;
            }
        }
        (repeats as f64 / (steps.len() - 1) as f64, longest)
    };
    assert_eq!(run_with(1), (0.0, 1), "a hold of 1 is the one-decision exploration");
    // Durations k in 1..=4 with P(k) ~ k^-2: a share 1 - 1/E[k] = 0.317 of the decisions repeat the one
    // before (a little less where an episode ends inside a run).
    let (share, longest) = run_with(4);
    assert!((0.22..0.34).contains(&share), "hold 4: {share} of the actions repeated");
    assert!((2..=4).contains(&longest), "hold 4: a run of {longest}");
}

#[test]
fn exploration_epsilon_replaces_that_share_of_the_actors_actions_by_uniform_ones() {
    // (share of post-warm-up steps whose action is not the actor's, KS distance of all their actions)
    let run_with = |epsilon: f64| {
        let mut config = tiny(Strategy::RandomInit);
        config.epochs = 8;
        // A nearly deterministic actor that barely learns, so the actor's action at a stored state now is
        // the one it took then.
        config.sac = SacConfig { buffer_size: 5000, log_std_max: -8.0, learning_rate: 1e-12, ..config.sac.clone() };
        config.explore.epsilon = epsilon;
        let mut trainer = Trainer::new(config).unwrap();
        run(&mut trainer, 8);
        let (sac, buffer) = trainer.learner_and_buffer();
        let [obs, act, ..] = buffer.columns();
        let (obs_dim, act_dim) = buffer.dims();
        let steps = 40..buffer.len();
        assert!(steps.len() >= 400, "only {} steps after the warm-up", steps.len());
        let mut own = vec![0.0f32; act_dim];
        let mut replaced = 0;
        for k in steps.clone() {
            sac.act(&obs[k * obs_dim..(k + 1) * obs_dim], true, &mut own).unwrap();
            let stored = &act[k * act_dim..(k + 1) * act_dim];
            replaced += usize::from(stored.iter().zip(&own).any(|(a, b)| (a - b).abs() > 0.01));
        }
        let mut actions = act[steps.start * act_dim..steps.end * act_dim].to_vec();
        (replaced as f64 / steps.len() as f64, ks_uniform(&mut actions))
    };
    for epsilon in [0.0, 0.3, 1.0] {
        let (share, ks) = run_with(epsilon);
        assert!((share - epsilon).abs() < 0.08, "epsilon {epsilon}: {share} of the actions were not the actor's");
        if epsilon == 1.0 {
            assert!(ks < 0.1, "epsilon 1: KS distance {ks} from uniform");
        }
    }
    let mut bad = tiny(Strategy::RandomInit);
    bad.explore.epsilon = 1.5;
    let message = Trainer::new(bad).err().expect("epsilon 1.5 is refused").to_string();
    assert!(message.contains("explore.epsilon"), "{message}");
}

#[test]
fn n_step_transitions_are_the_discounted_sums_of_the_one_step_ones() {
    // No gradient step (the warm-up outlasts the run), so both runs take the same uniform actions in the
    // same episodes; the n-step buffer is then a function of the one-step buffer, computed here.
    let buffer_of = |n_step: usize| {
        let mut config = tiny(Strategy::RandomInit);
        // Null-speed decisions held for 4 periods: 15 decisions an episode, some of which end it.
        (config.max_steps, config.epochs, config.action, config.action_repeat) = (60, 6, ActionKind::NullSpeed, 4);
        config.state = StateKind::NullSpaceRates;
        config.sac = SacConfig { buffer_size: 5000, n_step, gamma: 0.9, ..config.sac.clone() };
        config.explore.warmup_steps = 100_000;
        let mut trainer = Trainer::new(config).unwrap();
        run(&mut trainer, 6);
        let (_, buffer) = trainer.learner_and_buffer();
        let (od, ad) = buffer.dims();
        let [obs, act, reward, next, done] = buffer.columns();
        (0..buffer.len())
            .map(|k| {
                let row = |c: &[f32], w: usize| c[k * w..(k + 1) * w].to_vec();
                (row(obs, od), row(act, ad), reward[k], row(next, od), done[k] == 1.0)
            })
            .collect::<Vec<_>>()
    };
    let one = buffer_of(1);
    let (n, gamma) = (3, 0.9f64);
    // Episodes: a step ends one when it terminated or the next step does not start from its successor.
    let mut episodes = vec![Vec::new()];
    for (k, step) in one.iter().enumerate() {
        episodes.last_mut().unwrap().push(k);
        if step.4 || one.get(k + 1).is_some_and(|s| s.0 != step.3) {
            episodes.push(Vec::new());
        }
    }
    let mut expected = Vec::new();
    let (mut terminated, mut truncated) = (0, 0);
    for steps in episodes.iter().filter(|e| !e.is_empty()) {
        let ends_terminated = one[*steps.last().unwrap()].4;
        (terminated, truncated) =
            (terminated + usize::from(ends_terminated), truncated + usize::from(!ends_terminated));
        for t in 0..steps.len() {
            let last = (t + n - 1).min(steps.len() - 1);
            if last < t + n - 1 && !ends_terminated {
                continue; // a truncated tail is not stored
            }
            let sum: f64 = (t..=last).map(|j| gamma.powi((j - t) as i32) * f64::from(one[steps[j]].2)).sum();
            let done = ends_terminated && last == steps.len() - 1;
            let (s, a) = (&one[steps[t]].0, &one[steps[t]].1);
            expected.push((s.clone(), a.clone(), sum, one[steps[last]].3.clone(), done));
        }
    }
    assert!(terminated > 0 && truncated > 0, "{terminated} terminated and {truncated} truncated episodes");
    assert!(expected.len() > 100, "only {} transitions", expected.len());
    let got = buffer_of(n);
    assert_eq!(got.len(), expected.len());
    for (k, (g, e)) in got.iter().zip(&expected).enumerate() {
        assert_eq!((&g.0, &g.1, &g.3, g.4), (&e.0, &e.1, &e.3, e.4), "transition {k}");
        assert!((f64::from(g.2) - e.2).abs() < 1e-4 * (1.0 + e.2.abs()), "transition {k}: {} vs {}", g.2, e.2);
    }
    let mut bad = tiny(Strategy::RandomInit);
    bad.sac.n_step = 0;
    assert!(Trainer::new(bad).err().expect("n_step 0 is refused").to_string().contains("n_step"));
}
