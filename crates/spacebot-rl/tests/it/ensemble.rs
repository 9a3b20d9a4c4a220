//! Median ensembles of deployed actors: the combination rule against an independent computation from
//! the members' own policies, the directory format, and the errors for files that do not fit.
//! Needs no training stack.
use std::path::{Path, PathBuf};

use spacebot_dyn::math::JointVector;
use spacebot_planner::{NullSpacePolicy, Scenario, Simulator};
use spacebot_rl::mlp::{Mlp, MlpShape};
use spacebot_rl::rng::TrainRng;
use spacebot_rl::{
    ActionKind, ActorModel, ENSEMBLE_FILE, EnsembleInfo, Error, Interface, ModelPolicy, StateKind, observation_scale,
};

const PHI_MAX: f64 = 0.174_532_925_199_432_95;

fn model(interface: Interface, seed: u64) -> ActorModel {
    let shape = MlpShape { input: interface.obs_dim(), hidden: 16, output: 2 * interface.act_dim() };
    let mlp = Mlp::init(shape, &mut TrainRng::seed_from_u64(seed));
    let scale = observation_scale(interface.joints, PHI_MAX, 0.1, interface.state);
    ActorModel::new(mlp, interface, scale, PHI_MAX, Default::default()).unwrap()
}

fn joint() -> Interface {
    Interface::paper(3)
}

fn null_speed() -> Interface {
    Interface { joints: 3, state: StateKind::NullSpaceMargins, action: ActionKind::NullSpeed, action_repeat: 5 }
}

/// Deterministic, varied raw states of `width` numbers.
fn states(width: usize) -> impl Iterator<Item = Vec<f64>> {
    (0..200).map(move |s| (0..width).map(|k| ((s * width + k) as f64 * 0.37).sin() * 1.5).collect())
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("spacebot-ensemble-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn an_ensemble_of_one_is_its_member() {
    for interface in [joint(), null_speed()] {
        let m = model(interface, 3);
        let mut single = ModelPolicy::new(&m, "single");
        let mut one = ModelPolicy::from_members(std::slice::from_ref(&m), "one").unwrap();
        assert_eq!(one.members(), 1);
        let (mut a, mut b) = (vec![0.0f32; interface.act_dim()], vec![0.0f32; interface.act_dim()]);
        for state in states(interface.obs_dim()) {
            single.action(&state, &mut a).unwrap();
            one.action(&state, &mut b).unwrap();
            assert_eq!(a, b);
        }
        // And in closed loop, through the state writer and the action repeat.
        let mut sim = Simulator::new(Scenario::paper_dynamic()).unwrap();
        sim.reset().unwrap();
        let (mut p, mut q) = (JointVector::zeros(3), JointVector::zeros(3));
        for _ in 0..40 {
            single.act(&sim.observation(), &mut p).unwrap();
            one.act(&sim.observation(), &mut q).unwrap();
            assert_eq!(p, q);
            sim.advance(&p).unwrap();
        }
    }
}

#[test]
fn an_ensemble_acts_on_the_componentwise_median_of_its_members() {
    for (interface, count) in [(joint(), 3), (joint(), 4), (null_speed(), 5), (null_speed(), 2)] {
        let models: Vec<_> = (0..count).map(|k| model(interface, 10 + k as u64)).collect();
        let mut members: Vec<_> = models.iter().map(|m| ModelPolicy::new(m, "member")).collect();
        let mut ensemble = ModelPolicy::from_members(&models, "ensemble").unwrap();
        assert_eq!(ensemble.members(), count);
        let act = interface.act_dim();
        let mut outputs = vec![vec![0.0f32; act]; count];
        let mut combined = vec![0.0f32; act];
        // Which member supplied the median: it must vary, or the test would not tell a median apart
        // from one member's output.
        let mut suppliers = std::collections::BTreeSet::new();
        for state in states(interface.obs_dim()) {
            for (member, out) in members.iter_mut().zip(&mut outputs) {
                member.action(&state, out).unwrap();
            }
            ensemble.action(&state, &mut combined).unwrap();
            for j in 0..act {
                let mut column: Vec<f32> = outputs.iter().map(|o| o[j]).collect();
                column.sort_by(f32::total_cmp);
                let expected =
                    if count % 2 == 1 { column[count / 2] } else { 0.5 * (column[count / 2 - 1] + column[count / 2]) };
                assert!((combined[j] - expected).abs() <= 1e-7, "{interface:?} x{count}: {combined:?} vs {expected}");
                if count % 2 == 1 {
                    suppliers.insert(outputs.iter().position(|o| o[j] == combined[j]).unwrap());
                }
            }
        }
        assert!(count % 2 == 0 || suppliers.len() > 1, "the median always came from one member");
    }
}

#[test]
fn an_ensemble_directory_loads_its_members_and_deploys_their_median() {
    let root = temp("assemble");
    let sources: Vec<PathBuf> = (0..3).map(|k| root.join(format!("run{k}"))).collect();
    let models: Vec<_> = (0..3).map(|k| model(null_speed(), 20 + k)).collect();
    for (m, dir) in models.iter().zip(&sources) {
        m.save(dir).unwrap();
    }
    std::fs::write(sources[1].join("train.csv"), "epoch\n1\n").unwrap();
    models[1].save(&sources[1]).unwrap(); // the manifest now lists the training curve too
    let dir = root.join("ensemble");
    let refs: Vec<&Path> = sources.iter().map(PathBuf::as_path).collect();
    let info = EnsembleInfo::assemble(&dir, &refs, [("rule".to_string(), "test".to_string())].into()).unwrap();
    // The members are referred to, not copied: by their paths relative to the ensemble, with the hashes
    // of their manifests in the ensemble's.
    assert_eq!(info.members, ["../run0", "../run1", "../run2"].map(PathBuf::from));
    assert!(!dir.join("run1").exists() && !dir.join("0-run0").exists(), "no copy");
    assert!(EnsembleInfo::is_ensemble(&dir) && !EnsembleInfo::is_ensemble(&sources[0]));
    let manifest = spacebot_rl::Manifest::load(&dir).unwrap().expect("written");
    assert_eq!(manifest.kind, spacebot_rl::ManifestKind::Ensemble);
    assert_eq!(manifest.members.len(), 3);
    let member = spacebot_rl::Manifest::load(&sources[1]).unwrap().expect("written by save");
    assert!(member.files.contains_key("actor.safetensors") && member.files.contains_key("train.csv"));
    let loaded = ModelPolicy::load(&dir).unwrap();
    assert_eq!(loaded.members(), 3);
    assert_eq!(loaded.ensemble_info(), Some(&info));
    assert_eq!(loaded.info().interface(), null_speed());
    // A member saved again after the ensemble was assembled is named, not silently used.
    models[2].save(&sources[2]).unwrap();
    std::fs::write(sources[2].join("train.csv"), "epoch\n2\n").unwrap();
    spacebot_rl::Manifest::of_files(&sources[2], spacebot_rl::ManifestKind::Model, None, &ActorModel::FILES)
        .unwrap()
        .save(&sources[2])
        .unwrap();
    let e = ModelPolicy::load(&dir).unwrap_err();
    assert!(e.to_string().contains("run2") && e.to_string().contains("changed after"), "{e}");
    std::fs::remove_file(sources[2].join("train.csv")).unwrap();
    models[2].save(&sources[2]).unwrap();
    // A flipped byte in a member's weights is named by the file.
    let weights = sources[0].join("actor.safetensors");
    let mut bytes = std::fs::read(&weights).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&weights, &bytes).unwrap();
    let e = ActorModel::load(&sources[0]).unwrap_err();
    assert!(e.to_string().contains("actor.safetensors") && e.to_string().contains("manifest"), "{e}");
    bytes[last] ^= 1;
    std::fs::write(&weights, &bytes).unwrap();
    let mut loaded = ModelPolicy::load(&dir).unwrap();
    let mut built = ModelPolicy::from_members(&models, "built").unwrap();
    let (mut a, mut b) = ([0.0f32], [0.0f32]);
    for state in states(null_speed().obs_dim()) {
        loaded.action(&state, &mut a).unwrap();
        built.action(&state, &mut b).unwrap();
        assert_eq!(a, b);
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn bad_ensembles_are_typed_errors_that_name_the_problem() {
    let root = temp("bad");
    let (good, paper) = (root.join("good"), root.join("paper"));
    model(null_speed(), 1).save(&good).unwrap();
    model(joint(), 2).save(&paper).unwrap();
    let dir = root.join("ensemble");
    let write = |text: &str| {
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(ENSEMBLE_FILE), text).unwrap();
    };
    let members = |list: &str| format!(r#"{{"format": "spacebot-ensemble", "version": 1, "members": [{list}]}}"#);

    assert!(matches!(
        ModelPolicy::from_members(&[], "none"),
        Err(Error::InvalidConfig { message }) if message.contains("at least one")
    ));
    // Members that read different states or write different actions cannot vote together.
    let e = ModelPolicy::from_members(&[model(null_speed(), 1), model(joint(), 2)], "mixed").unwrap_err();
    assert!(matches!(&e, Error::InvalidConfig { message } if message.contains("member 1")), "{e}");
    write(&members(r#""../good", "../paper""#));
    assert!(matches!(ModelPolicy::load(&dir), Err(Error::InvalidConfig { .. })));
    let refs = [good.as_path(), paper.as_path()];
    assert!(matches!(
        EnsembleInfo::assemble(&root.join("never"), &refs, Default::default()),
        Err(Error::InvalidConfig { .. })
    ));
    assert!(!root.join("never").exists(), "a refused ensemble writes nothing");

    // A missing member names its path.
    write(&members(r#""../good", "../gone""#));
    let e = ModelPolicy::load(&dir).unwrap_err();
    assert!(matches!(&e, Error::Io { path, .. } if path.to_string_lossy().contains("gone")), "{e}");
    // Foreign, empty, truncated and unknown-key files.
    for (text, needle) in [
        (r#"{"format": "spacebot-actor", "version": 1, "members": ["../good"]}"#.to_string(), "spacebot-ensemble"),
        (members(""), "no member"),
        (members(r#""../good""#)[..30].to_string(), "EOF"),
        (members(r#""../good""#).replace("\"version\"", "\"combine\": \"mean\", \"version\""), "combine"),
    ] {
        write(&text);
        let e = ModelPolicy::load(&dir).unwrap_err();
        assert!(matches!(&e, Error::Checkpoint { message } if message.contains(needle)), "{text}: {e}");
    }
    // A member whose weights are truncated is named.
    let bytes = std::fs::read(good.join("actor.safetensors")).unwrap();
    std::fs::write(good.join("actor.safetensors"), &bytes[..bytes.len() / 2]).unwrap();
    write(&members(r#""../good""#));
    let e = ModelPolicy::load(&dir).unwrap_err();
    assert!(matches!(&e, Error::Checkpoint { message } if message.contains("good")), "{e}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_deployed_actor_refuses_a_non_finite_observation() {
    // A network maps a NaN to a finite, meaningless action; a flight computer must get an error.
    for members in [1, 3] {
        let models: Vec<ActorModel> = (0..members).map(|k| model(joint(), 10 + k as u64)).collect();
        let mut policy = ModelPolicy::from_members(&models, "nan").unwrap();
        let mut action = vec![0.0f32; 3];
        let mut state = vec![0.1; joint().obs_dim()];
        policy.action(&state, &mut action).unwrap();
        for (k, bad) in [(4, f64::NAN), (9, f64::INFINITY)] {
            state[k] = bad;
            assert!(
                matches!(policy.action(&state, &mut action), Err(Error::NonFinite { what: "state", index }) if index == k)
            );
            state[k] = 0.1;
        }
    }
}
