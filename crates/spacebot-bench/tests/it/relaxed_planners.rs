//! The relaxed planners (issue 37): `relaxed-clairvoyant`'s plans replay to what its search reported,
//! its shift-rate grid is the documented one, with no directions the shift stays zero, and `mpc`
//! decides from the present only: two scenes that agree until some time get the same commands until
//! then.

use spacebot_bench::clairvoyant::{
    Clairvoyant, ClairvoyantConfig, MAX_DIRECTIONS, plan, plan_any, shift_rate, shift_rate_in,
};
use spacebot_bench::mpc::{Mpc, MpcConfig};
use spacebot_bench::{Distribution, generate, policies};
use spacebot_dyn::math::Vec2;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::relaxed::V_DEV_MAX;
use spacebot_planner::{NullSpacePolicy, ObstacleMotion, Scenario, Simulator};

const TUBE: f64 = 0.01;

fn moving(count: usize, seed: u64) -> Vec<Scenario> {
    let description = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(description.clone()).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let set = generate(&robot, &geometry, Distribution::Moving, count, 1, seed).unwrap();
    set.episodes.iter().map(|e| e.scenario(&description, 600).with_delta(TUBE).unwrap()).collect()
}

#[test]
fn the_shift_rate_grid_is_the_return_drive_and_evenly_spaced_directions_at_the_bound() {
    let dt = 0.1;
    // The return drive: back to the path in one period when it can, at the bound's rate when it cannot.
    let near = Vec2::new(0.001, -0.0005);
    assert!((shift_rate(0, 4, near, dt) - (-near / dt)).norm() < 1e-15);
    let far = Vec2::new(0.006, 0.008);
    let back = shift_rate(0, 4, far, dt);
    assert!((back.norm() - V_DEV_MAX).abs() < 1e-15 && (back.normalize() + far.normalize()).norm() < 1e-12);
    for directions in [1usize, 4, 8] {
        for j in 1..=directions {
            let v = shift_rate(j as u8, directions, far, dt);
            let angle = std::f64::consts::TAU * (j - 1) as f64 / directions as f64;
            assert!((v - Vec2::new(angle.cos(), angle.sin()) * V_DEV_MAX).norm() < 1e-15, "{j} of {directions}");
        }
    }
    // With no directions every index is the return drive.
    assert_eq!(shift_rate(3, 0, far, dt), back);
}

#[test]
fn a_relaxed_plan_replays_to_what_the_search_reported() {
    let config = ClairvoyantConfig { beam: 6, directions: 4, ..ClairvoyantConfig::default() };
    let mut moved = false;
    for scenario in moving(4, 61) {
        let planned = plan(&scenario, &config).unwrap();
        assert_eq!((planned.decisions.len(), planned.directions), (planned.rates.len(), 4));
        let mut policy = Clairvoyant::new(config);
        let mut sim = Simulator::new(scenario.clone()).unwrap();
        let (outcome, _) = sim.run(&mut policy).unwrap();
        assert_eq!(policy.plan(), Some(&planned), "the policy plans what plan() plans");
        assert_eq!(outcome.steps, planned.steps);
        assert_eq!(scenario.success(outcome.termination, outcome.collision.is_some()), planned.success);
        if planned.success {
            assert_eq!(outcome.min_clearance, planned.min_clearance, "bit for bit");
            assert!(outcome.max_deviation <= TUBE + 1e-6 && outcome.success_time.is_some());
        }
        moved |= planned.rates.iter().any(|r| *r != 0);
    }
    assert!(moved, "some plan leaves the path");
}

#[test]
fn a_plan_that_cannot_succeed_leaves_the_tube_rather_than_collide() {
    // With shift directions the search can take the end-effector out of its tube before a collision it
    // cannot avoid; without them it cannot, and its failed plans collide.
    let (with, without) = (
        ClairvoyantConfig { beam: 4, directions: 4, ..ClairvoyantConfig::default() },
        ClairvoyantConfig { beam: 4, ..ClairvoyantConfig::default() },
    );
    let (mut failed, mut collided_without) = (0, 0);
    for scenario in moving(8, 64) {
        let run = |config: ClairvoyantConfig| {
            let mut sim = Simulator::new(scenario.clone()).unwrap();
            sim.run(&mut Clairvoyant::new(config)).unwrap().0
        };
        let outcome = run(with);
        if scenario.success(outcome.termination, outcome.collision.is_some()) {
            continue;
        }
        failed += 1;
        assert!(outcome.collision.is_none() && outcome.tube_exit.is_some(), "{:?}", outcome.termination);
        collided_without += usize::from(run(without).collision.is_some());
        // Tried in turn, the settings keep a failure that touches nothing over the first one.
        let any = plan_any(&scenario, &[without, with]).unwrap();
        assert!(!any.success && any.safe && any.rates.len() == any.decisions.len());
    }
    assert!(failed > 0 && collided_without > 0, "{failed} failed, {collided_without} collided without directions");
}

#[test]
fn the_spatial_grid_is_the_six_axis_directions_at_the_bound() {
    use spacebot_dyn::math::Vec3;
    use spacebot_planner::kind::Spatial;
    use spacebot_planner::relaxed::{SPATIAL_DIRECTIONS, directions_for};
    let far = Vec3::new(0.004, -0.002, 0.001);
    let mut seen = Vec::new();
    for j in 1..=SPATIAL_DIRECTIONS {
        let v = shift_rate_in::<Spatial>(j as u8, SPATIAL_DIRECTIONS, far, 0.1).unwrap();
        assert!((v.norm() - V_DEV_MAX).abs() < 1e-15 && v.iter().filter(|c| **c != 0.0).count() == 1, "{v}");
        assert!(seen.iter().all(|u: &Vec3| (u - v).norm() > 1e-9), "direction {j} repeats");
        seen.push(v);
    }
    // They sum to zero: each axis both ways.
    assert!(seen.iter().sum::<Vec3>().norm() < 1e-15);
    // The return drive is the plane's rule; another count, or a direction beyond six, is refused.
    let near = far * 0.1;
    assert!((shift_rate_in::<Spatial>(0, 6, near, 0.1).unwrap() - (-near / 0.1)).norm() < 1e-15);
    let back = shift_rate_in::<Spatial>(0, 6, far, 0.1).unwrap();
    assert!((back.norm() - V_DEV_MAX).abs() < 1e-15 && (back.normalize() + far.normalize()).norm() < 1e-12);
    let refused = shift_rate_in::<Spatial>(1, 4, far, 0.1).unwrap_err().to_string();
    assert!(refused.contains("6 axis directions"), "{refused}");
    assert!(shift_rate_in::<Spatial>(7, 6, far, 0.1).is_err());
    // A planar count of four becomes six in space, none stays none, and the plane keeps its own.
    assert_eq!((directions_for::<Spatial>(4), directions_for::<Spatial>(0)), (6, 0));
    assert_eq!(directions_for::<spacebot_planner::kind::Planar>(4), 4);
}

#[test]
fn with_no_directions_the_shift_stays_zero() {
    let config = ClairvoyantConfig { beam: 6, ..ClairvoyantConfig::default() };
    for scenario in moving(3, 62) {
        let planned = plan(&scenario, &config).unwrap();
        assert!(planned.rates.iter().all(|r| *r == 0));
        let mut sim = Simulator::new(scenario).unwrap();
        sim.run(&mut Clairvoyant::new(config)).unwrap();
        assert_eq!(sim.shift(), Vec2::zeros());
    }
}

#[test]
fn mpc_decides_from_the_present_only() {
    // The same scene twice, but in the second the obstacle stops 30% into the episode: until
    // then the two agree, so a causal planner commands the same; after it they may part.
    let config = MpcConfig::single(ClairvoyantConfig { beam: 3, directions: 4, ..ClairvoyantConfig::default() }, 2);
    let scenario = moving(1, 63).remove(0);
    let mut stopping = scenario.clone();
    let stop = 0.3 * scenario.steps as f64 * scenario.dt;
    for spec in &mut stopping.obstacles {
        let ObstacleMotion::Linear { start, end, duration } = spec.motion else { panic!("a moving disc") };
        let s = stop / duration;
        let at = [start[0] + (end[0] - start[0]) * s, start[1] + (end[1] - start[1]) * s];
        spec.motion = ObstacleMotion::Linear { start, end: at, duration: stop };
    }
    let trace =
        |s: &Scenario| Simulator::new(s.clone()).unwrap().run(&mut Mpc::new(config.clone()).unwrap()).unwrap().1;
    let (a, b) = (trace(&scenario), trace(&stopping));
    let t = a.column("t").unwrap();
    // The stopping disc's positions are the same motion written another way, equal to an ulp, and so
    // are the clearances to it; the robot's state must be the same bit for bit.
    let disc: Vec<bool> =
        a.columns().iter().map(|c| c.starts_with("ox") || c.starts_with("oy") || c.starts_with("clearance")).collect();
    let mut compared = 0;
    for i in 0..a.rows().min(b.rows()) {
        if t[i] > stop + 1e-9 {
            break;
        }
        for (k, (x, y)) in a.row(i).iter().zip(b.row(i)).enumerate() {
            if disc[k] {
                assert!((x - y).abs() <= 1e-12, "row {i}, {}: {x} vs {y}", a.columns()[k]);
            } else {
                assert_eq!(x, y, "row {i} (t = {}), {}", t[i], a.columns()[k]);
            }
        }
        compared += 1;
    }
    assert!(compared > 10, "{compared} rows before the scenes part");
    // The test can tell: the clairvoyant search, which reads the whole scene, moves otherwise before
    // the stop in the two.
    let search = config.stages[0].search;
    let seer = |s: &Scenario| Simulator::new(s.clone()).unwrap().run(&mut Clairvoyant::new(search)).unwrap().1;
    let (a, b) = (seer(&scenario), seer(&stopping));
    let q1 = (a.column("q1").unwrap(), b.column("q1").unwrap());
    let before = (0..a.rows().min(b.rows())).filter(|i| t.get(*i).is_some_and(|t| *t <= stop));
    assert!(before.clone().count() > 10 && before.into_iter().any(|i| q1.0[i] != q1.1[i]));
}

#[test]
fn bad_settings_are_refused_and_the_planners_have_names() {
    let scenario = Scenario::paper_dynamic();
    let config = ClairvoyantConfig { directions: MAX_DIRECTIONS + 1, ..ClairvoyantConfig::default() };
    assert!(plan(&scenario, &config).is_err());
    assert!(Mpc::new(MpcConfig::single(ClairvoyantConfig::default(), 0)).is_err());
    assert!(Mpc::new(MpcConfig::single(config, 4)).is_err());
    assert!(Mpc::new(MpcConfig { stages: Vec::new() }).is_err());
    assert_eq!(policies::by_name("mpc", 3).unwrap().name(), "mpc");
    assert_eq!(policies::by_name("relaxed-clairvoyant", 3).unwrap().name(), "relaxed-clairvoyant");
    assert_eq!(policies::uses_oracle("relaxed-clairvoyant"), Some(true));
    assert_eq!(policies::uses_oracle("mpc"), Some(false));
}

#[test]
fn a_relaxed_agent_trained_inside_the_filter_deploys_inside_it_and_ends_as_in_training() {
    use spacebot_rl::{
        ActionKind, DistributionSource, EnvConfig, Environment, LearnerKind, ModelPolicy, NullSpaceEnv, SacConfig,
        StateKind, Strategy, TrainConfig, Trainer,
    };
    let config = TrainConfig {
        strategy: Strategy::RandomInit,
        seed: 4,
        epochs: 1,
        episodes_per_epoch: 2,
        test_episodes: 1,
        max_steps: 40,
        free_eval_every: 0,
        moving_fraction: 1.0,
        tube_mm: 10.0,
        filter: true,
        state: StateKind::RelaxedMotion,
        action: ActionKind::RelaxedDiscrete,
        action_repeat: 5,
        learner: LearnerKind::DiscreteSac,
        sac: SacConfig { hidden: 16, batch_size: 16, buffer_size: 200, target_entropy: 1.0, ..SacConfig::default() },
        ..TrainConfig::default()
    };
    let mut trainer = Trainer::new(config).unwrap();
    trainer.run_epoch(None, &std::sync::atomic::AtomicBool::new(false)).unwrap();
    let dir = std::env::temp_dir().join(format!("spacebot-relaxed-deploy-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    trainer.save(&dir, "test").unwrap();
    let name = format!("model:{}", dir.display());
    let mut deployed = policies::by_name(&name, 3).unwrap();
    assert_eq!(deployed.name(), name, "the filter keeps the agent's name");
    let mut bare = ModelPolicy::load(&dir).unwrap();
    // The environment the agent trained in and the simulator's closed loop with the deployed policy:
    // the same end, the same time, the same clearance, on episodes where the filter acts.
    let env_config = EnvConfig {
        max_steps: 600,
        state: StateKind::RelaxedMotion,
        action: ActionKind::RelaxedDiscrete,
        action_repeat: 5,
        delta: TUBE,
        filter: true,
        ..EnvConfig::default()
    };
    let source = DistributionSource { distribution: Distribution::Moving, obstacles: 1 };
    let mut env = NullSpaceEnv::new(env_config, source).unwrap();
    let mut obs = vec![0.0; env.observation_len()];
    let mut action = [0.0f32];
    let description = ParameterSet::Paper.description();
    let mut acted = 0;
    for seed in 0..3 {
        env.reset(seed, &mut obs).unwrap();
        let scenario = env.simulator().scenario().clone();
        let mut interventions = 0;
        let (success, collision, steps) = loop {
            bare.action(&obs, &mut action).unwrap();
            let t = env.step(&[f64::from(action[0])], &mut obs).unwrap();
            interventions += t.info.interventions;
            if t.terminated || t.truncated {
                break (t.info.success, t.info.collision, env.simulator().steps());
            }
        };
        let (outcome, _) = Simulator::new(scenario).unwrap().run(&mut deployed).unwrap();
        assert_eq!((outcome.success(), outcome.collided(), outcome.steps), (success, collision, steps), "seed {seed}");
        assert_eq!(deployed.filter_counts().interventions, interventions, "seed {seed}");
        acted += interventions;
    }
    assert!(acted > 0, "the filter acted in some episode");
    // As a group of training runs on moving episodes, the benchmark reports its success rate (there
    // is no ceiling to share), the same as the policy's own row.
    let config = spacebot_bench::BenchmarkConfig {
        distribution: Distribution::Moving,
        sets: 1,
        episodes_per_set: 6,
        latency_episodes: 1,
        delta: TUBE,
        ..spacebot_bench::BenchmarkConfig::default()
    };
    let group = vec![("relaxed".to_string(), vec![dir.display().to_string()])];
    let report = spacebot_bench::benchmark(&description, &config, std::slice::from_ref(&name), &group, |_| {}).unwrap();
    let row = report.policies.iter().find(|p| p.policy == name).unwrap();
    let run = &report.runs[0].runs[0];
    assert_eq!(run.successes, row.successes);
    assert!((run.share_of_ceiling - row.successes as f64 / 6.0).abs() < 1e-12, "{}", run.share_of_ceiling);
    let _ = std::fs::remove_dir_all(&dir);
}
