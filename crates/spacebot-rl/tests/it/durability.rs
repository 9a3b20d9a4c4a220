//! Saves that survive a kill at any instant, and a divergence that never reaches the disk.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use spacebot_dyn::files::fault;
use spacebot_rl::{ActorModel, EpochOutcome, Error, ExploreConfig, SacConfig, Strategy, TrainConfig, Trainer};

fn tiny() -> TrainConfig {
    TrainConfig {
        strategy: Strategy::Curriculum,
        seed: 5,
        epochs: 1000,
        episodes_per_epoch: 2,
        test_episodes: 1,
        max_steps: 20,
        free_eval_every: 1,
        free_eval_episodes: 2,
        sac: SacConfig { hidden: 8, batch_size: 8, buffer_size: 200, ..SacConfig::default() },
        explore: ExploreConfig { warmup_steps: 20, ..ExploreConfig::default() },
        ..TrainConfig::default()
    }
}

fn epoch(trainer: &mut Trainer) -> spacebot_rl::Result<EpochOutcome> {
    trainer.run_epoch(None, &AtomicBool::new(false))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("spacebot-durability-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The names in `dir`, sorted.
fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map(|e| e.filter_map(|e| e.ok()?.file_name().into_string().ok()).collect())
        .unwrap_or_default();
    names.sort();
    names
}

#[test]
fn a_save_killed_between_any_two_filesystem_operations_leaves_a_loadable_run() {
    let mut trainer = Trainer::new(tiny()).unwrap();
    epoch(&mut trainer).unwrap();
    // How many filesystem operations one save takes.
    let counted = scratch("count");
    trainer.save(&counted, "test").unwrap();
    fault::count();
    trainer.save(&counted, "test").unwrap();
    let ops = fault::disarm();
    assert!(ops >= 10, "a save is at least a folder, its files, syncs and renames: {ops}");
    let _ = std::fs::remove_dir_all(&counted);

    for kill_at in 0..=ops {
        let dir = scratch(&format!("kill{kill_at}"));
        trainer.save(&dir, "test").unwrap();
        let before = trainer.progress().epochs_done;
        epoch(&mut trainer).unwrap();
        fault::arm(kill_at);
        let result = trainer.save(&dir, "test");
        let fired = fault::fired();
        fault::disarm();
        assert_eq!(result.is_err(), fired, "kill at operation {kill_at}: {result:?}");
        assert!(fired || kill_at >= ops, "kill at {kill_at} of {ops} operations did not stop the save");

        // The run loads whole: the old save or the new one, never a mix.
        let resumed = Trainer::resume(&dir).unwrap_or_else(|e| panic!("kill at operation {kill_at}: {e}"));
        let done = resumed.progress().epochs_done;
        assert!(done == before || done == before + 1, "kill at {kill_at}: epoch {done}");
        let model = ActorModel::load(&dir).unwrap_or_else(|e| panic!("kill at operation {kill_at}: {e}"));
        let actor = resumed.learner().actor().unwrap();
        assert_eq!(model.mlp().params(), actor.params(), "the actor is never behind the checkpoint");

        // The next start cleans what the kill left, and saves again.
        Trainer::clean_leftovers(&dir).unwrap();
        assert!(entries(&dir).iter().all(|n| !n.starts_with('.')), "kill at {kill_at}: {:?}", entries(&dir));
        resumed.save(&dir, "test").unwrap();
        let saves: Vec<String> = entries(&dir).into_iter().filter(|n| n.starts_with("save-")).collect();
        assert_eq!(saves.len(), 1, "kill at {kill_at}: one save folder after a clean save: {:?}", entries(&dir));
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn a_planted_nan_stops_training_with_a_named_error_and_the_last_checkpoint_stays() {
    let dir = scratch("nan");
    let mut trainer = Trainer::new(tiny()).unwrap();
    epoch(&mut trainer).unwrap();
    epoch(&mut trainer).unwrap();
    trainer.save(&dir, "test").unwrap();
    let good = trainer.progress().epochs_done;

    let mut state = trainer.learner().state().unwrap();
    state.adam[1].v[3] = f32::NAN;
    let config = trainer.config().clone();
    let (od, ad) = (state.actor.shape().input, state.actor.shape().output / 2);
    let learner = spacebot_rl::backend::build(config.learner, od, ad, config.sac.clone(), state).unwrap();
    trainer.set_learner(learner).unwrap();

    // Saving it is refused before anything is written, naming the moment.
    let e = trainer.save(&dir, "test").expect_err("a NaN moment saved");
    assert!(matches!(&e, Error::Diverged { what, .. } if what.contains("adam1.v[3]")), "{e}");
    // Training on stops at the end of the epoch with the same kind of error.
    let e = epoch(&mut trainer).expect_err("trained on through a NaN");
    assert!(matches!(e, Error::Diverged { epoch, .. } if epoch == good + 1), "{e}");
    assert!(e.to_string().contains("not finite") || e.to_string().contains("NaN"), "{e}");
    // The last good checkpoint is untouched and resumes.
    let resumed = Trainer::resume(&dir).unwrap();
    assert_eq!(resumed.progress().epochs_done, good);
    assert!(resumed.learner().state().unwrap().first_non_finite().is_none());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_checkpoint_with_a_nan_moment_is_refused_naming_it() {
    // Written by hand (the trainer refuses to): the loader's guard is the second line.
    let dir = scratch("nan-load");
    let mut trainer = Trainer::new(tiny()).unwrap();
    epoch(&mut trainer).unwrap();
    trainer.save(&dir, "test").unwrap();
    let saved = spacebot_rl::io::resolve_saved(&dir).unwrap();
    std::fs::remove_file(saved.join(spacebot_rl::MANIFEST_FILE)).unwrap();
    let (tensors, _) = spacebot_rl::Checkpoint::files(&saved);
    let bytes = std::fs::read(&tensors).unwrap();
    let parsed = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let view = parsed.tensor("adam0.m").unwrap();
    let offset = view.data().as_ptr() as usize - bytes.as_ptr() as usize;
    let mut damaged = bytes.clone();
    damaged[offset..offset + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&tensors, &damaged).unwrap();
    let e = Trainer::resume(&dir).err().expect("a NaN moment loaded");
    assert!(e.to_string().contains("adam0.m[0]") && e.to_string().contains("not finite"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_standalone_model_save_killed_anywhere_leaves_the_old_model_or_the_new_one() {
    use spacebot_rl::mlp::{Mlp, MlpShape};
    use spacebot_rl::rng::TrainRng;
    use spacebot_rl::{Interface, observation_scale};
    let interface = Interface::paper(3);
    let make = |seed: u64| {
        let shape = MlpShape { input: interface.obs_dim(), hidden: 8, output: 2 * interface.act_dim() };
        let mlp = Mlp::init(shape, &mut TrainRng::seed_from_u64(seed));
        let scale = observation_scale(3, 0.17, 0.1, interface.state);
        ActorModel::new(mlp, interface, scale, 0.17, Default::default()).unwrap()
    };
    let (old, new) = (make(1), make(2));
    let extras: [(&str, &[u8]); 1] = [("distil.csv", b"round\n1\n")];
    let counted = scratch("model-count");
    old.save_with(&counted, &extras, None).unwrap();
    fault::count();
    new.save_with(&counted, &extras, None).unwrap();
    let ops = fault::disarm();
    assert!(ops >= 6, "a folder, four files, syncs and renames: {ops}");
    let _ = std::fs::remove_dir_all(&counted);
    for kill_at in 0..=ops {
        let dir = scratch(&format!("model-kill{kill_at}"));
        old.save_with(&dir, &extras, None).unwrap();
        fault::arm(kill_at);
        let result = new.save_with(&dir, &extras, None);
        let fired = fault::fired();
        fault::disarm();
        assert_eq!(result.is_err(), fired, "kill at {kill_at}: {result:?}");
        match ActorModel::load(&dir) {
            // The old folder or the new one, whole (the manifest checks every file).
            Ok(model) => {
                let params = model.mlp().params();
                assert!(params == old.mlp().params() || params == new.mlp().params(), "kill at {kill_at}: a mix");
                if !fired {
                    assert_eq!(params, new.mlp().params());
                }
                assert_eq!(std::fs::read(dir.join("distil.csv")).unwrap(), extras[0].1);
            }
            // Between the two renames: the old folder is aside, complete, under its temporary name.
            Err(_) => {
                let name = dir.file_name().unwrap().to_string_lossy().into_owned();
                let aside = spacebot_dyn::files::temporary_of(&dir.with_file_name(format!("{name}-old")));
                let kept = ActorModel::load(&aside).unwrap_or_else(|e| panic!("kill at {kill_at}: nothing loads: {e}"));
                assert_eq!(kept.mlp().params(), old.mlp().params());
                let _ = std::fs::remove_dir_all(&aside);
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir_all(spacebot_dyn::files::temporary_of(&dir));
    }
    // A folder holding anything else is refused and left as it was.
    let dir = scratch("model-foreign");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("notes.txt"), b"mine").unwrap();
    let err = new.save(&dir).unwrap_err().to_string();
    assert!(err.contains("notes.txt"), "{err}");
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_ensemble_of_a_live_training_run_keeps_loading_as_the_run_trains_on() {
    use spacebot_rl::{EnsembleInfo, ModelPolicy};
    let mut trainer = Trainer::new(tiny()).unwrap();
    epoch(&mut trainer).unwrap();
    let run = scratch("live-run");
    trainer.save(&run, "test").unwrap();
    let ensemble = scratch("live-ensemble");
    let info = EnsembleInfo::assemble(&ensemble, &[&run], Default::default()).unwrap();
    // The member is a copy inside the ensemble, not the run's save folder.
    assert!(info.members[0].starts_with("members"), "{:?}", info.members);
    assert!(info.provenance.keys().any(|k| k.starts_with("pinned member 0")));
    let before = ModelPolicy::load(&ensemble).unwrap();
    let state = vec![0.2; 14];
    let (mut a, mut b) = (vec![0.0f32; 3], vec![0.0f32; 3]);
    let mut first = before;
    first.action(&state, &mut a).unwrap();
    // The run trains on and saves: its old save folder is gone; the ensemble still loads, unchanged.
    epoch(&mut trainer).unwrap();
    trainer.save(&run, "test").unwrap();
    let mut after = ModelPolicy::load(&ensemble).unwrap();
    after.action(&state, &mut b).unwrap();
    assert_eq!(a, b);
    let _ = std::fs::remove_dir_all(&run);
    let _ = std::fs::remove_dir_all(&ensemble);
}
