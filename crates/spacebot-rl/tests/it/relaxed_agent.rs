//! The relaxed agent's formulation (issue 37): the discrete learner over the 15 relaxed decisions,
//! the environment that runs the agent's command through the CBF filter, and a tiny seeded training
//! run that resumes bit for bit and deploys.

use crate::common;

use spacebot_dyn::math::{JointVector, Real, Vec2};
use spacebot_planner::episodes::Distribution;
use spacebot_planner::{RELAXED_DECISIONS, RELAXED_DIRECTIONS, relaxed};
use spacebot_rl::{
    ActionKind, DiscreteSac, DistributionSource, EnvConfig, Environment, LearnerKind, ModelPolicy, NullSpaceEnv,
    ReplayBuffer, SacConfig, StateKind, Strategy, TrainConfig, Trainer,
};

#[test]
fn a_fifteen_armed_bandit_is_learned() {
    // One state, 15 decisions paying -|k - 11| / 4: the deterministic decision must be 11, and
    // every sampled one a whole index in range.
    let config = SacConfig {
        hidden: 32,
        batch_size: 64,
        buffer_size: 3000,
        target_entropy: 0.3,
        learning_rate: 3e-3,
        ..SacConfig::default()
    };
    let mut learner = DiscreteSac::new(2, ActionKind::RelaxedDiscrete, config, 9).unwrap();
    assert_eq!(learner.state().actor.shape().output, RELAXED_DECISIONS);
    let mut buffer = ReplayBuffer::new(2, 1, 3000);
    let obs = [0.5f32, -0.25];
    let reward = |k: usize| -((k as f32) - 11.0).abs() / 4.0;
    for i in 0..3000 {
        let k = i % RELAXED_DECISIONS;
        buffer.push(&obs, &[k as f32], reward(k), &obs, true).unwrap();
    }
    for _ in 0..1500 {
        learner.update(&buffer).unwrap();
    }
    let mut action = [0.0f32];
    learner.act(&obs, true, &mut action).unwrap();
    assert_eq!(action[0], 11.0);
    let mut seen = [0usize; RELAXED_DECISIONS];
    for _ in 0..300 {
        learner.act(&obs, false, &mut action).unwrap();
        assert_eq!(action[0].fract(), 0.0);
        seen[action[0] as usize] += 1;
    }
    assert!(seen[11] > 200, "{seen:?}");
}

#[test]
fn the_decision_grid_is_the_planners() {
    let kind = ActionKind::RelaxedDiscrete;
    assert_eq!((kind.decisions(), kind.len(3), kind.head_len(3)), (15, 1, 15));
    assert_eq!(ActionKind::with_decisions(15), Some(kind));
    assert_eq!(ActionKind::with_decisions(3), Some(ActionKind::NullSpeedDiscrete));
    assert_eq!(ActionKind::with_decisions(4), None);
    let shift = Vec2::new(0.004, -0.003);
    for null in [-1i8, 0, 1] {
        for rate in 0..=RELAXED_DIRECTIONS as u8 {
            let k = ActionKind::relaxed_index(null, rate);
            assert_eq!(kind.decision_index(kind.decision_value(k)), k);
            // The rate is the planners' `shift_rate` of the same choice.
            let v = kind.v_dev(&[k as Real], shift, 0.1);
            assert_eq!(v, relaxed::shift_rate(rate, RELAXED_DIRECTIONS, shift, 0.1));
        }
    }
    // Out-of-range indices are clipped, halves rounded.
    assert_eq!((kind.decision_index(-3.0), kind.decision_index(99.0), kind.decision_index(4.6)), (0, 14, 5));
    // The null part moves as null-speed-discrete's decision does.
    let robot = spacebot_dyn::FreeFloatingRobot::new(spacebot_dyn::ParameterSet::Paper.description()).unwrap();
    let state = spacebot_dyn::RobotState::new(
        nalgebra::Vector3::new(-0.2, 0.0, 0.0),
        JointVector::from_column_slice(&[0.4, 0.9, -0.6]),
    );
    let mut jac = spacebot_dyn::GeneralizedJacobian::new(&robot);
    jac.update(&robot, &state).unwrap();
    let (mut a, mut b) = (JointVector::zeros(3), JointVector::zeros(3));
    for null in [-1i8, 0, 1] {
        let k = ActionKind::relaxed_index(null, 3) as Real;
        kind.phi_dot(&jac, &[k], 0.17, &mut a).unwrap();
        ActionKind::NullSpeedDiscrete.phi_dot(&jac, &[Real::from(null)], 0.17, &mut b).unwrap();
        assert_eq!(a, b);
    }
}

fn relaxed_env(filter: bool) -> NullSpaceEnv<DistributionSource> {
    let config = EnvConfig {
        max_steps: 400,
        state: StateKind::RelaxedMotion,
        action: ActionKind::RelaxedDiscrete,
        delta: 0.01,
        filter,
        ..EnvConfig::default()
    };
    NullSpaceEnv::new(config, DistributionSource { distribution: Distribution::Moving, obstacles: 1 }).unwrap()
}

/// Runs one episode of `seed` with the constant decision `k`; returns (collided, interventions, and
/// whether every period the filter left alone applied the agent's own command).
fn episode(env: &mut NullSpaceEnv<DistributionSource>, seed: u64, k: usize) -> (bool, usize, bool) {
    let mut obs = vec![0.0; env.observation_len()];
    env.reset(seed, &mut obs).unwrap();
    let (mut collided, mut interventions, mut untouched_exact) = (false, 0, true);
    let mut phi = JointVector::zeros(3);
    loop {
        let observed = env.simulator().observation();
        let mut v_dev = env.interface().command(&observed, &[k as Real], &mut phi).unwrap();
        if env.config().filter {
            v_dev = spacebot_planner::cbf::within_rate_bound(v_dev);
        }
        let shift = observed.shift;
        let t = env.step(&[k as Real], &mut obs).unwrap();
        collided |= t.info.collision;
        interventions += t.info.interventions;
        if t.info.interventions == 0 && !t.terminated {
            let moved = env.simulator().shift() - shift;
            untouched_exact &= env.simulator().applied_phi() == &phi && (moved - v_dev * 0.1).norm() < 1e-15;
        }
        if t.terminated || t.truncated {
            return (collided, interventions, untouched_exact);
        }
    }
}

#[test]
fn the_filter_keeps_the_agent_off_the_obstacles_and_passes_a_safe_command_whole() {
    // Standing still with the return drive: every `moving` episode collides without avoidance.
    let still = ActionKind::relaxed_index(0, 0);
    let (mut plain, mut filtered) = (relaxed_env(false), relaxed_env(true));
    let (mut plain_hits, mut filtered_hits) = (0, 0);
    for seed in 0..4 {
        let (hit, interventions, _) = episode(&mut plain, seed, still);
        assert_eq!(interventions, 0, "no filter, no interventions");
        plain_hits += usize::from(hit);
        let (hit, interventions, exact) = episode(&mut filtered, seed, still);
        filtered_hits += usize::from(hit);
        assert!(interventions > 0, "seed {seed}: the filter must act on a command that collides");
        assert!(exact, "seed {seed}: a period the filter did not change runs the agent's command");
    }
    assert_eq!(plain_hits, 4);
    assert_eq!(filtered_hits, 0);
    // A shift direction moves the shift at the bound's rate while nothing is near.
    let mut env = relaxed_env(false);
    let mut obs = vec![0.0; env.observation_len()];
    env.reset(0, &mut obs).unwrap();
    let t = env.step(&[ActionKind::relaxed_index(0, 1) as Real], &mut obs).unwrap();
    assert_eq!(t.info.interventions, 0);
    assert!((env.simulator().shift() - Vec2::new(relaxed::V_DEV_MAX * 0.1, 0.0)).norm() < 1e-15);
    // The state carries the tube, the shift and its rate in its relaxed block.
    let tube = StateKind::NullSpaceMotion.len(3);
    assert_eq!(obs.len(), StateKind::RelaxedMotion.len(3));
    let expected = [0.01, relaxed::V_DEV_MAX * 0.1, 0.0, relaxed::V_DEV_MAX, 0.0];
    for (got, want) in obs[tube..tube + 5].iter().zip(expected) {
        assert!((got - want).abs() < 1e-15, "{:?}", &obs[tube..tube + 5]);
    }
}

#[test]
fn the_intervention_penalty_is_paid_per_intervened_period() {
    let still = [ActionKind::relaxed_index(0, 0) as Real];
    let mut priced = relaxed_env(true);
    let mut free = relaxed_env(true);
    let mut config = priced.config().clone();
    config.reward.intervention_penalty = -0.5;
    priced =
        NullSpaceEnv::new(config, DistributionSource { distribution: Distribution::Moving, obstacles: 1 }).unwrap();
    let mut obs = vec![0.0; free.observation_len()];
    priced.reset(2, &mut obs).unwrap();
    free.reset(2, &mut obs).unwrap();
    let mut seen = 0;
    loop {
        let a = priced.step(&still, &mut obs).unwrap();
        let b = free.step(&still, &mut obs).unwrap();
        assert_eq!(a.info.interventions, b.info.interventions);
        assert!((a.reward - (b.reward - 0.5 * a.info.interventions as Real)).abs() < 1e-12);
        seen += a.info.interventions;
        if a.terminated || a.truncated {
            break;
        }
    }
    assert!(seen > 0);
}

fn tiny() -> TrainConfig {
    let base = common::tiny(Strategy::RandomInit);
    TrainConfig {
        seed: 5,
        obstacles: 2,
        mixed_obstacles: true,
        moving_fraction: 0.5,
        max_steps: 60,
        tube_mm: 10.0,
        filter: true,
        state: StateKind::RelaxedMotion,
        action: ActionKind::RelaxedDiscrete,
        action_repeat: 5,
        learner: LearnerKind::DiscreteSac,
        sac: SacConfig { target_entropy: 1.0, ..base.sac },
        ..base
    }
}

#[test]
fn a_relaxed_run_inside_the_filter_trains_resumes_bit_for_bit_and_deploys() {
    let mut straight = Trainer::new(tiny()).unwrap();
    common::run(&mut straight, 4);
    let dir = std::env::temp_dir().join(format!("spacebot-relaxed-agent-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut first = Trainer::new(tiny()).unwrap();
    common::run(&mut first, 2);
    first.save(&dir, "test").unwrap();
    drop(first);
    let mut resumed = Trainer::resume(&dir).unwrap();
    common::run(&mut resumed, 2);
    assert!(straight.progress().gradient_steps > 0, "the tiny run must reach gradient steps");
    assert_eq!(straight.learner().state().unwrap(), resumed.learner().state().unwrap());
    let strip = |rows: &[spacebot_rl::EpochRow]| -> Vec<_> {
        rows.iter().map(|r| spacebot_rl::EpochRow { wall_s: 0.0, ..r.clone() }).collect()
    };
    assert_eq!(strip(straight.rows()), strip(resumed.rows()));
    let shares: Vec<Real> = straight.rows().iter().map(|r| r.train_interventions).collect();
    assert!(shares.iter().all(|s| (0.0..=1.0).contains(s)), "{shares:?}");
    assert!(shares.iter().any(|s| *s > 0.0), "the filter acted in some training period: {shares:?}");
    assert!(straight.csv().lines().next().unwrap().ends_with(",train_interventions"));
    let actor = straight.learner().actor().unwrap();
    assert_eq!((actor.shape().input, actor.shape().output), (40, 15));
    resumed.save(&dir, "test").unwrap();
    let policy = ModelPolicy::load(&dir).unwrap();
    assert_eq!(policy.info().action, ActionKind::RelaxedDiscrete);
    assert_eq!(policy.info().provenance.get(spacebot_rl::FILTER_KEY).map(String::as_str), Some("cbf"));
    assert_eq!(policy.info().provenance.get("tube_mm").map(String::as_str), Some("10"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn relaxed_settings_that_do_not_fit_are_refused() {
    let refused = |config: TrainConfig| Trainer::new(config).is_err();
    assert!(refused(TrainConfig { tube_mm: 0.0, ..tiny() }), "the relaxed action needs a tube");
    assert!(refused(TrainConfig { tube_mm: 80.0, ..tiny() }), "a tube above 50 mm");
    assert!(refused(TrainConfig { learner: LearnerKind::HandWritten, ..tiny() }));
    let mut entropy = tiny();
    entropy.sac.target_entropy = 2.8;
    assert!(refused(entropy), "the entropy target lies below ln 15 = 2.708");
}
