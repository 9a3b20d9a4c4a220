//! The experiment runners: a model driven through the RL environment (its raw state and action, as E2 and
//! E3 and the trainer drive it) and through the simulator's closed loop (the deployed policy) reads the
//! same interface and ends each episode the same way, and E3's ceiling is the oracle of each group's robot.

use spacebot_bench::experiments::{self, MassKind};
use spacebot_bench::{Distribution, evaluate_known, feasibility};
use spacebot_rl::{ActionKind, ActorModel, Interface, ModelPolicy, Sac, SacConfig, StateKind, observation_scale};

fn untrained_agent(interface: Interface) -> ModelPolicy {
    let sac = Sac::new(interface.obs_dim(), interface.act_dim(), SacConfig::default(), 3).unwrap();
    let model = ActorModel::new(
        sac.actor().clone(),
        interface,
        observation_scale(3, 10f64.to_radians(), 0.1, interface.state),
        10f64.to_radians(),
        Default::default(),
    )
    .unwrap();
    ModelPolicy::new(&model, "model:untrained")
}

#[test]
fn environment_and_simulator_agree_on_every_outcome() {
    let description = experiments::paper_robot();
    let set = experiments::episodes(&description, Distribution::Free, 30, 1, 4).unwrap();
    // Every state and action kind, and a held action (decisions every third period) for the last state.
    let kinds = StateKind::ALL.into_iter().flat_map(|s| ActionKind::ALL.map(|a| (s, a, 1)));
    let held = ActionKind::ALL.map(|a| (StateKind::NullSpaceRates, a, 3));
    for (state, action, action_repeat) in kinds.chain(held) {
        let mut agent = untrained_agent(Interface { joints: 3, state, action, action_repeat });
        let runs = experiments::rollouts(&description, &set, &mut agent).unwrap();
        let feasible = vec![true; set.episodes.len()];
        let eval =
            evaluate_known(&description, &set, &feasible, &mut agent, experiments::EPISODE_STEPS, |_, _| {}).unwrap();
        let mut successes = 0;
        for (i, (r, o)) in runs.iter().zip(&eval.outcomes).enumerate() {
            assert_eq!(
                r.success, o.success,
                "{state:?} {action:?} x{action_repeat} episode {i}: environment and simulator disagree"
            );
            successes += usize::from(r.success);
            assert!(r.ret <= 0.0, "every reward term is non-positive");
        }
        assert!(successes > 0 && successes < runs.len(), "a mix of outcomes ({successes} of {})", runs.len());
    }
}

#[test]
fn mass_groups_use_one_episode_set_and_the_oracle_of_their_own_robot() {
    let mut agent = untrained_agent(Interface::paper(3));
    let groups = experiments::e3(&mut agent, MassKind::Base, &[100.0, 1000.0], 10, 2).unwrap();
    assert_eq!(groups.len(), 2);
    assert!(groups.iter().all(|g| g.episodes == 10 && (0.0..=1.0).contains(&g.success_rate)));
    // The oracle's verdicts for the paper robot on the same set agree with a direct call.
    let description = experiments::paper_robot().with_base_mass(100.0);
    let set = experiments::episodes(&experiments::paper_robot(), Distribution::Free, 10, 1, 2).unwrap();
    let f = feasibility(&description, &set, experiments::EPISODE_STEPS).unwrap();
    let ceiling = f.iter().filter(|x| **x).count() as f64 / 10.0;
    assert!((groups[0].ceiling - ceiling).abs() < 1e-12);
}
