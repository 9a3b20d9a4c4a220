//! The discrete SAC learner: its policy gradient against finite differences, a bandit it must solve,
//! and training runs that resume bit for bit and deploy as a model.

use crate::common;

use spacebot_rl::discrete::{policy_score_gradient, softmax};
use spacebot_rl::{
    ActionKind, DiscreteSac, LearnerKind, ModelPolicy, ReplayBuffer, SacConfig, StateKind, Strategy, TrainConfig,
    Trainer,
};

/// `sum_k pi_k (alpha ln pi_k - m_k)` at `scores`, in f64.
fn loss(scores: &[f64], m: &[f64], alpha: f64) -> f64 {
    let max = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let z: f64 = scores.iter().map(|s| (s - max).exp()).sum();
    scores
        .iter()
        .zip(m)
        .map(|(s, m)| {
            let lp = s - max - z.ln();
            lp.exp() * (alpha * lp - m)
        })
        .sum()
}

#[test]
fn the_policy_gradient_matches_finite_differences() {
    let cases: [([f32; 3], [f32; 3], f32); 4] = [
        ([0.3, -1.2, 2.0], [1.0, -0.5, 0.25], 0.2),
        ([0.0, 0.0, 0.0], [3.0, -3.0, 0.0], 1.0),
        ([5.0, -5.0, 0.1], [-2.0, 4.0, 1.0], 0.05),
        ([-0.7, 0.7, 0.0], [0.0, 0.0, 0.0], 0.5),
    ];
    for (scores, m, alpha) in cases {
        let (mut pi, mut log_pi, mut grad) = ([0.0f32; 3], [0.0f32; 3], [0.0f32; 3]);
        softmax(&scores, &mut pi, &mut log_pi);
        assert!((pi.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        policy_score_gradient(&pi, &log_pi, &m, alpha, &mut grad);
        let s64: Vec<f64> = scores.iter().map(|v| f64::from(*v)).collect();
        let m64: Vec<f64> = m.iter().map(|v| f64::from(*v)).collect();
        for j in 0..3 {
            let h = 1e-6;
            let (mut up, mut down) = (s64.clone(), s64.clone());
            up[j] += h;
            down[j] -= h;
            let fd = (loss(&up, &m64, f64::from(alpha)) - loss(&down, &m64, f64::from(alpha))) / (2.0 * h);
            assert!((f64::from(grad[j]) - fd).abs() < 1e-4, "{scores:?} {m:?} {alpha}: d{j} {} vs {fd}", grad[j]);
        }
        // The gradient of a softmax objective sums to zero over the scores.
        assert!(grad.iter().sum::<f32>().abs() < 1e-6);
    }
}

#[test]
fn a_one_state_bandit_is_learned_values_and_all() {
    // One state, three decisions paying -1, 1 and 0, each episode one step: Q must approach the
    // rewards and the policy the middle decision, with entropy near its target.
    let config = SacConfig {
        hidden: 32,
        batch_size: 64,
        buffer_size: 3000,
        target_entropy: 0.2,
        learning_rate: 3e-3,
        ..SacConfig::default()
    };
    let mut learner = DiscreteSac::new(2, ActionKind::NullSpeedDiscrete, config, 5).unwrap();
    let mut buffer = ReplayBuffer::new(2, 1, 3000);
    let obs = [0.5f32, -0.25];
    let rewards = [-1.0f32, 1.0, 0.0];
    for i in 0..3000 {
        let k = i % 3;
        buffer.push(&obs, &[spacebot_planner::DISCRETE_SPEEDS[k] as f32], rewards[k], &obs, true).unwrap();
    }
    for _ in 0..1500 {
        learner.update(&buffer).unwrap();
    }
    let q = {
        let state = learner.state();
        let mut out = [0.0f32; 3];
        let mut scratch = vec![0.0; 64];
        state.critics[0].forward_one(&obs, &mut scratch, &mut out);
        out
    };
    for k in 0..3 {
        assert!((q[k] - rewards[k]).abs() < 0.05, "Q = {q:?}");
    }
    let mut action = [0.0f32];
    learner.act(&obs, true, &mut action).unwrap();
    assert_eq!(action[0], 0.0, "the deterministic decision is the best one (s = 0)");
    let (mut pi, mut log_pi, mut scores) = ([0.0f32; 3], [0.0f32; 3], [0.0f32; 3]);
    let mut scratch = vec![0.0; 64];
    learner.state().actor.forward_one(&obs, &mut scratch, &mut scores);
    softmax(&scores, &mut pi, &mut log_pi);
    let entropy = -(0..3).map(|k| pi[k] * log_pi[k]).sum::<f32>();
    assert!(pi[1] > 0.9 && (entropy - 0.2).abs() < 0.1, "pi {pi:?}, entropy {entropy}");
    // Sampled decisions are decisions.
    let mut seen = [0usize; 3];
    for _ in 0..300 {
        learner.act(&obs, false, &mut action).unwrap();
        seen[(action[0] + 1.0) as usize] += 1;
    }
    assert!(seen[1] > 250 && seen.iter().sum::<usize>() == 300, "{seen:?}");
}

fn tiny() -> TrainConfig {
    let base = common::tiny(Strategy::RandomInit);
    TrainConfig {
        seed: 3,
        state: StateKind::NullSpaceMargins,
        action: ActionKind::NullSpeedDiscrete,
        action_repeat: 5,
        learner: LearnerKind::DiscreteSac,
        sac: SacConfig { target_entropy: 0.4, ..base.sac },
        ..base
    }
}

use common::run;

#[test]
fn a_discrete_run_resumes_bit_for_bit_and_deploys_its_decisions() {
    let mut straight = Trainer::new(tiny()).unwrap();
    run(&mut straight, 4);
    let dir = std::env::temp_dir().join(format!("spacebot-discrete-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut first = Trainer::new(tiny()).unwrap();
    run(&mut first, 2);
    first.save(&dir, "test").unwrap();
    drop(first);
    let mut resumed = Trainer::resume(&dir).unwrap();
    run(&mut resumed, 2);
    assert!(straight.progress().gradient_steps > 0);
    assert_eq!(straight.learner().state().unwrap(), resumed.learner().state().unwrap());
    assert_eq!(straight.learner().name(), "discrete-sac");
    let actor = straight.learner().actor().unwrap();
    assert_eq!((actor.shape().input, actor.shape().output), (22, 3));
    // The model deploys: its info says discrete, its actions are decisions.
    resumed.save(&dir, "test").unwrap();
    let mut policy = ModelPolicy::load(&dir).unwrap();
    assert_eq!(policy.info().action, ActionKind::NullSpeedDiscrete);
    assert_eq!(policy.info().head_len(), 3);
    let description = spacebot_dyn::ParameterSet::Paper.description();
    let robot = spacebot_dyn::FreeFloatingRobot::new(description.clone()).unwrap();
    let geometry = spacebot_geom::RobotGeometry::new(spacebot_geom::GeometryConfig::default()).unwrap();
    let set = spacebot_planner::episodes::generate(
        &robot,
        &geometry,
        spacebot_planner::episodes::Distribution::Free,
        5,
        1,
        21,
    )
    .unwrap();
    for e in &set.episodes {
        let centres: Vec<_> = e.discs().iter().map(|d| d.center).collect();
        let mut sim = spacebot_planner::Simulator::new(spacebot_planner::Scenario::hold(
            description.clone(),
            e.state(),
            &centres,
            30,
        ))
        .unwrap();
        let mut phi = spacebot_dyn::math::JointVector::zeros(3);
        use spacebot_planner::NullSpacePolicy;
        policy.reset();
        let o = sim.observation();
        policy.act(&o, &mut phi).unwrap();
        // Full speed one way or the other, or standing still: every component at 0 or +-phi_max.
        for v in phi.iter() {
            assert!(v.abs() < 1e-12 || (v.abs() - o.phi_max).abs() < 1e-12, "{phi:?}");
        }
        sim.advance(&phi).unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn discrete_settings_that_do_not_fit_are_refused() {
    let refused = |config: TrainConfig| Trainer::new(config).is_err();
    assert!(
        refused(TrainConfig { learner: LearnerKind::HandWritten, ..tiny() }),
        "a discrete action needs discrete-sac"
    );
    assert!(refused(TrainConfig { action: ActionKind::NullSpeed, ..tiny() }), "discrete-sac needs the discrete action");
    let mut guided = tiny();
    guided.guide.fraction = 0.1;
    assert!(refused(guided), "no guidance for a discrete actor");
    let mut entropy = tiny();
    entropy.sac.target_entropy = -6.0;
    assert!(refused(entropy.clone()), "a discrete entropy is between 0 and ln 3");
    entropy.sac.target_entropy = 1.2;
    assert!(refused(entropy));
    assert!(DiscreteSac::from_state(22, 3, tiny().sac, spacebot_rl::SacState::initial(22, 3, &tiny().sac, 0)).is_err());
}
