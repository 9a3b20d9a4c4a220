//! The experiment runners: a model driven through the RL environment (its raw state and action, as E2 and
//! E3 and the trainer drive it) and through the simulator's closed loop (the deployed policy) reads the
//! same interface and ends each episode the same way, and E3's ceiling is the oracle of each group's robot.

use spacebot_bench::experiments::{self, MassKind};
use spacebot_bench::{Distribution, evaluate_known, feasibility};
use spacebot_rl::{ActionKind, ActorModel, Interface, ModelPolicy, Sac, SacConfig, StateKind, observation_scale};

fn untrained_agent(interface: Interface) -> ModelPolicy {
    untrained_agent_seeded(interface, 3)
}

fn untrained_agent_seeded(interface: Interface, seed: u64) -> ModelPolicy {
    // A discrete action's actor scores the three decisions (discrete SAC's); the others are Gaussian.
    let actor = if interface.action.is_discrete() {
        let config = SacConfig { target_entropy: 0.4, ..SacConfig::default() };
        spacebot_rl::DiscreteSac::new(interface.obs_dim(), interface.action, config, seed)
            .unwrap()
            .state()
            .actor
            .clone()
    } else {
        Sac::new(interface.obs_dim(), interface.act_dim(), SacConfig::default(), seed).unwrap().actor().clone()
    };
    let model = ActorModel::new(
        actor,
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
        // An untrained actor that solves some episodes and not others, so that the agreement is
        // tested at both ends (the first of a few actor seeds that does: one that always stands still
        // solves none).
        let interface = Interface { joints: 3, state, action, action_repeat };
        let mut mixed = false;
        for seed in 3..8 {
            let mut agent = untrained_agent_seeded(interface, seed);
            let runs = experiments::rollouts(&description, &set, &mut agent).unwrap();
            let feasible = vec![true; set.episodes.len()];
            let eval = evaluate_known(&description, &set, &feasible, &mut agent, experiments::EPISODE_STEPS, |_, _| {})
                .unwrap();
            let mut successes = 0;
            for (i, (r, o)) in runs.iter().zip(&eval.outcomes).enumerate() {
                assert_eq!(
                    r.success, o.success,
                    "{state:?} {action:?} x{action_repeat} episode {i}: environment and simulator disagree"
                );
                successes += usize::from(r.success);
                assert!(r.ret <= 0.0, "every reward term is non-positive");
            }
            if successes > 0 && successes < runs.len() {
                mixed = true;
                break;
            }
        }
        assert!(mixed, "{state:?} {action:?} x{action_repeat}: no actor seed gave a mix of outcomes");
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

#[test]
fn threads_change_no_outcome_and_no_verdict() {
    // A held action makes the policy stateful within an episode: the copies must be reset between them.
    let description = experiments::paper_robot();
    let set = experiments::episodes(&description, Distribution::Free, 40, 1, 9).unwrap();
    let one = spacebot_bench::feasibility_threads(&description, &set, experiments::EPISODE_STEPS, 1).unwrap();
    for threads in [2, 3] {
        let many = spacebot_bench::feasibility_threads(&description, &set, experiments::EPISODE_STEPS, threads);
        assert_eq!(one, many.unwrap(), "{threads} oracle threads");
    }
    let interface =
        Interface { joints: 3, state: StateKind::NullSpaceRates, action: ActionKind::Joint, action_repeat: 3 };
    let mut agent = untrained_agent(interface);
    let gpm = spacebot_bench::Gpm::new(spacebot_bench::GpmConfig::default(), 3);
    let steps = experiments::EPISODE_STEPS;
    let alone = evaluate_known(&description, &set, &one, &mut agent, steps, |_, _| {}).unwrap();
    let alone_gpm = evaluate_known(&description, &set, &one, &mut gpm.clone(), steps, |_, _| {}).unwrap();
    let key = |e: &spacebot_bench::Evaluation| -> Vec<(bool, bool, usize, Option<bool>)> {
        e.outcomes.iter().map(|o| (o.success, o.collision, o.steps, o.feasible)).collect()
    };
    for threads in [2, 3] {
        let copies = vec![agent.clone(); threads];
        let eval = spacebot_bench::evaluate_parallel(&description, &set, &one, copies, steps, |_, _| {}).unwrap();
        assert_eq!(key(&alone), key(&eval), "{threads} agent threads");
        let copies = vec![gpm.clone(); threads];
        let eval = spacebot_bench::evaluate_parallel(&description, &set, &one, copies, steps, |_, _| {}).unwrap();
        assert_eq!(key(&alone_gpm), key(&eval), "{threads} GPM threads");
    }
    let mixed = key(&alone).iter().map(|k| k.0).filter(|s| *s).count();
    assert!(mixed > 0 && mixed < set.episodes.len(), "a mix of outcomes ({mixed})");
    assert!(
        spacebot_bench::evaluate_parallel::<_, ModelPolicy>(&description, &set, &one, vec![], steps, |_, _| {})
            .is_err()
    );
}
