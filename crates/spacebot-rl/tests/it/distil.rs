//! Distillation by DAgger: the fitted loss's gradient against finite differences, a student against
//! its teacher on states neither was fitted on, a teacher that is its own student, seeded
//! reproducibility, and the errors for settings and teachers that do not fit.
use std::path::PathBuf;

use spacebot_dyn::math::{JointVector, Vec2};
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::episodes::{Distribution, generate};
use spacebot_planner::{NullSpacePolicy, Scenario, Simulator, StateWriter};
use spacebot_rl::mlp::imitation_loss;
use spacebot_rl::mlp::{Mlp, MlpShape};
use spacebot_rl::rng::TrainRng;
use spacebot_rl::{
    ActionKind, ActorModel, DistilConfig, Error, Interface, ModelPolicy, StateKind, StudentInit, distil,
    observation_scale,
};

const PHI_MAX: f64 = 0.174_532_925_199_432_95;

fn interface() -> Interface {
    Interface { joints: 3, state: StateKind::NullSpaceMargins, action: ActionKind::NullSpeed, action_repeat: 5 }
}

/// A random actor of the deployed interface, saved in a fresh directory. Its mean output is scaled up
/// so that its actions spread over `[-1, 1]` rather than sit near 0.
fn teacher(name: &str, seed: u64) -> PathBuf {
    let i = interface();
    let shape = MlpShape { input: i.obs_dim(), hidden: 16, output: 2 * i.act_dim() };
    let mut mlp = Mlp::init(shape, &mut TrainRng::seed_from_u64(seed));
    let (w, b) = shape.offsets(2);
    for k in (w..w + shape.hidden).chain([b]) {
        mlp.params_mut()[k] *= 10.0;
    }
    let scale = observation_scale(i.joints, PHI_MAX, 0.1, i.state);
    let dir = std::env::temp_dir().join(format!("spacebot-distil-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    ActorModel::new(mlp, i, scale, PHI_MAX, Default::default()).unwrap().save(&dir).unwrap();
    dir
}

fn small() -> DistilConfig {
    DistilConfig {
        rounds: 2,
        episodes_per_round: 12,
        gradient_steps: 3000,
        batch_size: 64,
        learning_rate: 3e-3,
        init: StudentInit::Random,
        validation_episodes: 6,
        ..DistilConfig::default()
    }
}

/// The raw states at the decisions of `policy` run on `count` `free` episodes of `seed`.
fn visited_states(policy: &mut ModelPolicy, count: usize, seed: u64) -> Vec<Vec<f64>> {
    let d = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(d.clone()).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let mut writer = StateWriter::new(interface().state, 3);
    let mut out = Vec::new();
    for e in generate(&robot, &geometry, Distribution::Free, count, 1, seed).unwrap().episodes {
        let centres: Vec<Vec2> = e.obstacles.iter().map(|o| Vec2::new(o[0], o[1])).collect();
        let mut sim = Simulator::new(Scenario::hold(d.clone(), e.state(), &centres, 100)).unwrap();
        sim.reset().unwrap();
        policy.reset();
        let mut phi = JointVector::zeros(3);
        for k in 0..100 {
            if k % 5 == 0 {
                let mut raw = vec![0.0; writer.len()];
                writer.write(&sim.observation(), &mut raw).unwrap();
                out.push(raw);
            }
            policy.act(&sim.observation(), &mut phi).unwrap();
            let p = sim.advance(&phi).unwrap();
            if p.collision.is_some() || sim.clearances().collision() {
                break;
            }
        }
    }
    out
}

fn mean_abs_difference(a: &mut ModelPolicy, b: &mut ModelPolicy, states: &[Vec<f64>]) -> f32 {
    let (mut x, mut y) = ([0.0f32], [0.0f32]);
    let mut sum = 0.0;
    for s in states {
        a.action(s, &mut x).unwrap();
        b.action(s, &mut y).unwrap();
        sum += (x[0] - y[0]).abs();
    }
    sum / states.len() as f32
}

#[test]
fn the_imitation_gradient_matches_finite_differences() {
    let shape = MlpShape { input: 4, hidden: 5, output: 4 };
    let mut net = Mlp::init(shape, &mut TrainRng::seed_from_u64(11));
    let mut rng = TrainRng::seed_from_u64(12);
    let x: Vec<f32> = (0..3 * 4).map(|_| rng.standard_normal()).collect();
    let labels: Vec<f32> = (0..3 * 2).map(|_| (rng.standard_normal() * 0.5).tanh()).collect();
    let (loss, grad) = imitation_loss(&net, &x, &labels);
    assert!(loss > 1e-3, "a random network does not already imitate: loss {loss}");
    let h = 1e-2f32;
    let mut worst = 0.0f32;
    for p in 0..shape.len() {
        let keep = net.params()[p];
        net.params_mut()[p] = keep + h;
        let up = imitation_loss(&net, &x, &labels).0;
        net.params_mut()[p] = keep - h;
        let down = imitation_loss(&net, &x, &labels).0;
        net.params_mut()[p] = keep;
        let numeric = (up - down) / (2.0 * h);
        worst = worst.max((numeric - grad[p]).abs() / (1e-3 + grad[p].abs()));
    }
    assert!(worst < 2e-2, "largest relative gradient error {worst}");
    // The log standard deviation outputs (rows 2 and 3 of the last layer) are not fitted.
    let (w, b) = shape.offsets(2);
    let rows = shape.hidden;
    assert!(grad[w + 2 * rows..w + 4 * rows].iter().chain(&grad[b + 2..b + 4]).all(|g| *g == 0.0));
    assert!(grad[w..w + 2 * rows].iter().any(|g| *g != 0.0));
}

#[test]
fn a_student_learns_its_teacher_on_states_it_was_not_fitted_on() {
    let dir = teacher("learns", 21);
    let mut rows = Vec::new();
    let done = distil(&dir, &small(), Default::default(), |r| rows.push(*r)).unwrap();
    assert_eq!(done.rows, rows);
    assert_eq!(rows.len(), 3);
    assert!(rows[0].teacher_drove && !rows[1].teacher_drove && !rows[2].teacher_drove);
    assert!(rows.windows(2).all(|w| w[1].samples == w[0].samples + w[1].added && w[1].added > 0));
    let mut teacher_policy = ModelPolicy::load(&dir).unwrap();
    // States of episodes from another seed than any round's or the validation set's.
    let states = visited_states(&mut teacher_policy, 8, 5);
    assert!(states.len() > 50);
    let mut student = ModelPolicy::new(&done.model, "student");
    let untrained = ActorModel::new(
        Mlp::init(done.model.mlp().shape(), &mut TrainRng::seed_from_u64(0)),
        interface(),
        done.model.info().observation_scale.clone(),
        PHI_MAX,
        Default::default(),
    )
    .unwrap();
    let before = mean_abs_difference(&mut ModelPolicy::new(&untrained, "fresh"), &mut teacher_policy, &states);
    let after = mean_abs_difference(&mut student, &mut teacher_policy, &states);
    assert!(after < before / 5.0, "mean |student - teacher| {after} (a fresh network: {before})");
    assert_eq!(done.model.info().provenance["distilled_from"], dir.display().to_string());
    let csv = done.csv();
    assert_eq!(csv.lines().count(), 4);
    assert!(csv.starts_with("round,driver,"));
}

#[test]
fn a_teacher_distilled_from_its_own_weights_stays_itself() {
    let dir = teacher("self", 31);
    let config = DistilConfig { init: StudentInit::FirstMember, learning_rate: 1e-7, ..small() };
    let done = distil(&dir, &config, Default::default(), |_| {}).unwrap();
    // The error starts at rounding level. Adam normalises each step by the gradient's size, so even
    // rounding noise moves a weight by about the learning rate per step; at this tiny rate the student
    // stays the teacher, while a state recorded against another state's label would read as an error
    // of order 1e-2 or more whatever the rate.
    assert!(done.rows.iter().all(|r| r.loss < 1e-8), "{:?}", done.rows);
    let mut teacher_policy = ModelPolicy::load(&dir).unwrap();
    let states = visited_states(&mut teacher_policy, 4, 5);
    let drift = mean_abs_difference(&mut ModelPolicy::new(&done.model, "student"), &mut teacher_policy, &states);
    assert!(drift < 1e-4, "mean |student - teacher| {drift}");
}

#[test]
fn the_same_seed_distils_the_same_student_and_another_seed_does_not() {
    let dir = teacher("seeded", 41);
    let config =
        DistilConfig { rounds: 1, episodes_per_round: 4, gradient_steps: 50, validation_episodes: 2, ..small() };
    let a = distil(&dir, &config, Default::default(), |_| {}).unwrap();
    let b = distil(&dir, &config, Default::default(), |_| {}).unwrap();
    assert_eq!(a.model.mlp().params(), b.model.mlp().params());
    let c = distil(&dir, &DistilConfig { seed: 1, ..config }, Default::default(), |_| {}).unwrap();
    assert_ne!(a.model.mlp().params(), c.model.mlp().params());
}

#[test]
fn bad_settings_and_teachers_are_named_errors() {
    let dir = teacher("errors", 51);
    for (config, what) in [
        (DistilConfig { batch_size: 0, ..small() }, "batch_size"),
        (DistilConfig { episodes_per_round: 0, ..small() }, "episodes_per_round"),
        (DistilConfig { learning_rate: f64::NAN, ..small() }, "learning_rate"),
        (DistilConfig { max_steps: 0, ..small() }, "max_steps"),
    ] {
        let e = distil(&dir, &config, Default::default(), |_| {}).unwrap_err();
        assert!(matches!(&e, Error::InvalidConfig { message } if message.contains(what)), "{what}: {e}");
    }
    let missing = dir.join("no-such-model");
    let e = distil(&missing, &small(), Default::default(), |_| {}).unwrap_err();
    assert!(e.to_string().contains("no-such-model"), "{e}");
    // The TOML form round-trips, and an unknown key names the file.
    let path = dir.join("distil.toml");
    std::fs::write(&path, small().to_toml().unwrap()).unwrap();
    assert_eq!(DistilConfig::load(&path).unwrap(), small());
    std::fs::write(&path, "rounds = 2\nepisodes = 3\n").unwrap();
    let e = DistilConfig::load(&path).unwrap_err();
    assert!(e.to_string().contains("distil.toml") && e.to_string().contains("episodes"), "{e}");
}
