//! The hand-written SAC learner against the candle autograd learner (a second formulation of the same
//! update), and candle's own pieces against closed forms (`--features candle`).

use candle_core::{Device, Tensor, Var};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use spacebot_rl::reference::{CandleSac, polyak_tensors, tanh_gaussian_log_prob};
use spacebot_rl::{ActorModel, Interface, ModelPolicy, ReplayBuffer, Sac, SacConfig};

mod common;
use common::filled_buffer;

#[test]
fn hand_written_updates_match_candle_autograd() {
    // The paper's networks, batch 100: 20 gradient steps of both learners from one seed draw the same
    // weights, minibatches and noise; their parameters, losses and temperature must agree.
    let config = SacConfig::default();
    let buffer = filled_buffer(14, 3, 2_000);
    let mut fast = Sac::new(14, 3, config.clone(), 3).unwrap();
    let mut reference = CandleSac::new(14, 3, config, 3).unwrap();
    assert_eq!(fast.actor().params(), &reference.actor_parameters().unwrap()[..], "initial weights");
    for step in 0..20 {
        let a = fast.update(&buffer).unwrap();
        let b = reference.update(&buffer).unwrap();
        let close = |x: f32, y: f32| (x - y).abs() <= 2e-4 * (1.0 + x.abs().max(y.abs()));
        assert!(close(a.critic_loss, b.critic_loss), "step {step}: critic loss {} vs {}", a.critic_loss, b.critic_loss);
        assert!(close(a.actor_loss, b.actor_loss), "step {step}: actor loss {} vs {}", a.actor_loss, b.actor_loss);
        assert!(close(a.alpha, b.alpha), "step {step}: alpha {} vs {}", a.alpha, b.alpha);
    }
    let fast_params = fast.actor().params();
    let reference_params = reference.actor_parameters().unwrap();
    let worst = fast_params.iter().zip(&reference_params).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    // 20 Adam steps of lr 1e-3 move a weight by up to 2e-2; the two agree to f32 rounding.
    assert!(worst < 1e-5, "actor parameters differ by up to {worst}");
    let initial = Sac::new(14, 3, SacConfig::default(), 3).unwrap();
    let moved = fast_params.iter().zip(initial.actor().params());
    assert!(moved.map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max) > 1e-3, "the actor did not learn");
    let mut act_fast = [0.0f32; 3];
    let mut act_reference = [0.0f32; 3];
    let obs = [0.1f32; 14];
    fast.act(&obs, true, &mut act_fast).unwrap();
    reference.act(&obs, true, &mut act_reference).unwrap();
    for j in 0..3 {
        assert!((act_fast[j] - act_reference[j]).abs() < 1e-5, "{act_fast:?} vs {act_reference:?}");
    }
}

#[test]
fn polyak_averaging_is_exactly_tau_src_plus_one_minus_tau_dst() {
    let dev = Device::Cpu;
    let src: Vec<f32> = (0..64).map(|i| (i as f32 * 0.37).sin()).collect();
    let dst: Vec<f32> = (0..64).map(|i| (i as f32 * 0.11).cos()).collect();
    let s = Var::from_tensor(&Tensor::from_slice(&src, 64, &dev).unwrap()).unwrap();
    let t = Var::from_tensor(&Tensor::from_slice(&dst, 64, &dev).unwrap()).unwrap();
    let tau = 0.005;
    polyak_tensors(&t, &s, tau).unwrap();
    let got = t.as_tensor().to_vec1::<f32>().unwrap();
    for i in 0..64 {
        // The same f32 arithmetic: tau * src + (1 - tau) * dst.
        let expected = src[i] * tau as f32 + dst[i] * (1.0 - tau) as f32;
        assert_eq!(got[i], expected, "element {i}");
    }
}

#[test]
fn tanh_log_prob_matches_a_numerical_density() {
    // One action dimension, mean 0.3, std 0.8: sample a = tanh(u), histogram, compare with exp(log pi).
    let dev = Device::Cpu;
    let (mean, log_std) = (0.3f32, 0.8f32.ln());
    let mut rng = StdRng::seed_from_u64(5);
    let samples = 400_000;
    let bins = 40;
    let mut counts = vec![0usize; bins];
    for _ in 0..samples {
        let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
        let u2: f64 = rng.random_range(0.0..1.0);
        let z = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos();
        let a = (f64::from(mean) + 0.8 * z).tanh();
        let k = (((a + 1.0) / 2.0) * bins as f64).floor() as usize;
        counts[k.min(bins - 1)] += 1;
    }
    let width = 2.0 / bins as f64;
    let mut checked = 0;
    for k in 2..bins - 2 {
        let a = -1.0 + (k as f64 + 0.5) * width;
        let u = (a as f32).atanh();
        let lp = tanh_gaussian_log_prob(
            &Tensor::new(&[[u]], &dev).unwrap(),
            &Tensor::new(&[[mean]], &dev).unwrap(),
            &Tensor::new(&[[log_std]], &dev).unwrap(),
        )
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap()[0];
        let empirical = counts[k] as f64 / (samples as f64 * width);
        let analytic = f64::from(lp).exp();
        // Bins with enough samples: within 5% (the bin-centre approximation and sampling noise).
        if counts[k] > 2000 {
            assert!((empirical - analytic).abs() < 0.05 * analytic, "a = {a}: {empirical} vs {analytic}");
            checked += 1;
        }
    }
    assert!(checked > 20);
}

#[test]
fn an_n_step_learner_bootstraps_by_gamma_to_the_n() {
    let buffer = filled_buffer(6, 2, 500);
    let learner = |gamma: f64, n_step: usize| {
        let config = SacConfig { hidden: 32, gamma, n_step, ..SacConfig::default() };
        let mut sac = Sac::new(6, 2, config, 5).unwrap();
        for _ in 0..5 {
            sac.update(&buffer).unwrap();
        }
        sac.state().clone()
    };
    // 0.5^3 = 0.125 exactly: the three-step learner with 0.5 is the one-step learner with 0.125.
    assert_eq!(learner(0.5, 3), learner(0.125, 1));
    assert_ne!(learner(0.5, 3), learner(0.5, 1));
    assert_eq!(SacConfig { gamma: 0.9, n_step: 2, ..SacConfig::default() }.bootstrap_discount(), 0.9f64.powi(2));
    // The autograd reference uses the same discount.
    let config = SacConfig { hidden: 32, gamma: 0.5, n_step: 3, ..SacConfig::default() };
    let mut fast = Sac::new(6, 2, config.clone(), 5).unwrap();
    let mut reference = CandleSac::new(6, 2, config, 5).unwrap();
    for _ in 0..3 {
        let (a, b) = (fast.update(&buffer).unwrap(), reference.update(&buffer).unwrap());
        assert!((a.critic_loss - b.critic_loss).abs() <= 2e-4 * (1.0 + a.critic_loss.abs()));
    }
}

#[test]
fn the_deployed_actor_matches_the_candle_actor_to_1e_5() {
    // Train both learners identically for 10 steps, deploy the hand-written one's actor, and compare the
    // deterministic actions with candle's forward pass on 200 states.
    let config = SacConfig::default();
    let mut buffer = ReplayBuffer::new(14, 3, 500);
    for i in 0..500 {
        let x = i as f32 * 0.01;
        let obs: Vec<f32> = (0..14).map(|k| (x + k as f32).sin()).collect();
        buffer.push(&obs, &[x.cos(), -x.sin(), 0.3], -x.sin(), &obs, i % 9 == 0).unwrap();
    }
    let mut fast = Sac::new(14, 3, config.clone(), 5).unwrap();
    let mut reference = CandleSac::new(14, 3, config, 5).unwrap();
    for _ in 0..10 {
        fast.update(&buffer).unwrap();
        reference.update(&buffer).unwrap();
    }
    let model =
        ActorModel::new(fast.actor().clone(), Interface::paper(3), vec![1.0; 14], 0.2, Default::default()).unwrap();
    let dir = std::env::temp_dir().join(format!("spacebot-model-{}", std::process::id()));
    model.save(&dir).unwrap();
    let mut policy = ModelPolicy::load(&dir).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let mut worst = 0.0f32;
    let (mut a, mut b) = ([0.0f32; 3], [0.0f32; 3]);
    for s in 0..200 {
        let state: Vec<f64> = (0..14).map(|k| ((s * 14 + k) as f64 * 0.37).sin() * 1.5).collect();
        let state32: Vec<f32> = state.iter().map(|v| *v as f32).collect();
        policy.action(&state, &mut a).unwrap();
        reference.act(&state32, true, &mut b).unwrap();
        for j in 0..3 {
            worst = worst.max((a[j] - b[j]).abs());
        }
    }
    assert!(worst < 1e-5, "deployed actor differs from candle by {worst}");
}

#[test]
fn the_candle_learner_trains_through_the_trainer_and_resumes_exactly() {
    use spacebot_rl::{EpochOutcome, ExploreConfig, LearnerKind, Strategy, TrainConfig, Trainer};
    use std::sync::atomic::AtomicBool;
    let config = TrainConfig {
        strategy: Strategy::RandomInit,
        seed: 3,
        epochs: 3,
        episodes_per_epoch: 2,
        test_episodes: 2,
        max_steps: 20,
        free_eval_every: 0,
        learner: LearnerKind::Candle,
        sac: SacConfig { hidden: 16, batch_size: 16, buffer_size: 300, ..SacConfig::default() },
        explore: ExploreConfig { warmup_steps: 20, ..ExploreConfig::default() },
        ..TrainConfig::default()
    };
    let stop = AtomicBool::new(false);
    let run = |t: &mut Trainer, epochs: usize| {
        for _ in 0..epochs {
            assert!(matches!(t.run_epoch(None, &stop).unwrap(), EpochOutcome::Finished(_)));
        }
    };
    let mut straight = Trainer::new(config.clone()).unwrap();
    assert_eq!(straight.learner().name(), "candle");
    let before = straight.learner().actor().unwrap();
    run(&mut straight, 3);
    assert!(straight.progress().gradient_steps > 0);
    assert_ne!(straight.learner().actor().unwrap(), before, "it learned");
    let dir = std::env::temp_dir().join(format!("spacebot-candle-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut first = Trainer::new(config).unwrap();
    run(&mut first, 2);
    first.save(&dir, "test").unwrap();
    drop(first);
    let mut resumed = Trainer::resume(&dir).unwrap();
    assert_eq!(resumed.learner().name(), "candle");
    run(&mut resumed, 1);
    assert_eq!(straight.learner().state().unwrap(), resumed.learner().state().unwrap(), "exact resume");
    // The saved actor deploys without candle.
    let model = ModelPolicy::load(&dir).unwrap();
    assert_eq!(model.info().obs_dim, 14);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_learner_setting_round_trips_through_config_toml() {
    let config = spacebot_rl::TrainConfig { learner: spacebot_rl::LearnerKind::Candle, ..Default::default() };
    let text = config.to_toml().unwrap();
    assert!(text.contains("learner = \"candle\""), "{text}");
    assert_eq!(spacebot_rl::TrainConfig::from_toml(&text, "t").unwrap(), config);
}
