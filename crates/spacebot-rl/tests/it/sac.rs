//! SAC, the hand-written learner: Polyak arithmetic, the tanh log-density against its integral,
//! learning tiny tasks, guidance. Its agreement with candle's autograd is in tests/candle.rs.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use spacebot_rl::sac::{polyak, tanh_gaussian_log_density};
use spacebot_rl::{GuideBuffer, GuideTerm, Learner, ReplayBuffer, Sac, SacConfig, exploration_duration};

use crate::common;
use common::filled_buffer;

#[test]
fn hand_written_polyak_is_exactly_tau_src_plus_one_minus_tau_dst() {
    let src: Vec<f32> = (0..64).map(|i| (i as f32 * 0.37).sin()).collect();
    let mut dst: Vec<f32> = (0..64).map(|i| (i as f32 * 0.11).cos()).collect();
    let before = dst.clone();
    polyak(&mut dst, &src, 0.005);
    for i in 0..64 {
        assert_eq!(dst[i], src[i] * 0.005f32 + before[i] * (1.0 - 0.005f64) as f32, "element {i}");
    }
}

#[test]
fn hand_written_log_density_integrates_to_one() {
    // The tanh-Gaussian density over a in (-1, 1): integral of exp(log pi(a)) da = 1 (midpoint rule).
    let (mean, log_std) = (0.4f32, -0.3f32);
    let n = 20_000;
    let mut total = 0.0f64;
    for k in 0..n {
        let a = -1.0 + (k as f64 + 0.5) * 2.0 / n as f64;
        let u = a.atanh() as f32;
        let eps = (u - mean) / log_std.exp();
        total += f64::from(tanh_gaussian_log_density(eps, u, log_std)).exp() * 2.0 / n as f64;
    }
    assert!((total - 1.0).abs() < 2e-3, "integral {total}");
}

#[test]
fn sac_learns_a_one_step_continuous_task() {
    // Bandit: s uniform in [-1, 1], reward -(a - s/2)^2, every episode one step (terminated).
    let config = SacConfig {
        hidden: 32,
        batch_size: 64,
        buffer_size: 10_000,
        target_entropy: -1.0,
        learning_rate: 3e-3,
        ..SacConfig::default()
    };
    let mut sac = Sac::new(1, 1, config, 0).unwrap();
    let mut buffer = ReplayBuffer::new(1, 1, 10_000);
    let mut rng = StdRng::seed_from_u64(1);
    let mut a = [0.0f32];
    for step in 0..3000 {
        let s = [rng.random_range(-1.0f32..1.0)];
        sac.act(&s, false, &mut a).unwrap();
        let r = -(a[0] - s[0] / 2.0).powi(2);
        buffer.push(&s, &a, r, &s, true).unwrap();
        if step >= 200 {
            sac.update(&buffer).unwrap();
        }
    }
    let mut worst: f32 = 0.0;
    for k in 0..=10 {
        let s = [-1.0 + 0.2 * k as f32];
        sac.act(&s, true, &mut a).unwrap();
        worst = worst.max((a[0] - s[0] / 2.0).abs());
    }
    assert!(worst < 0.1, "deterministic policy misses a = s/2 by up to {worst}");
}

#[test]
fn the_same_seed_gives_the_same_learner() {
    let config = SacConfig { hidden: 16, batch_size: 8, buffer_size: 100, ..SacConfig::default() };
    let run = || {
        let mut sac = Sac::new(2, 1, config.clone(), 42).unwrap();
        let mut buffer = ReplayBuffer::new(2, 1, 100);
        for i in 0..20 {
            let x = i as f32 * 0.1;
            buffer.push(&[x, -x], &[0.5 - x], -x, &[x + 0.1, -x], i % 5 == 4).unwrap();
        }
        for _ in 0..10 {
            sac.update(&buffer).unwrap();
        }
        (sac.actor().params().to_vec(), sac.state().rng.clone())
    };
    assert_eq!(run(), run());
}

#[test]
fn a_set_learning_rate_is_the_configured_one_and_a_schedule_is_a_straight_line() {
    let buffer = filled_buffer(6, 2, 500);
    let learner = |configured: f64, set: Option<f64>| {
        let mut sac =
            Sac::new(6, 2, SacConfig { hidden: 32, learning_rate: configured, ..SacConfig::default() }, 9).unwrap();
        if let Some(lr) = set {
            sac.set_learning_rate(lr).unwrap();
        }
        for _ in 0..4 {
            sac.update(&buffer).unwrap();
        }
        sac.state().clone()
    };
    // The rate only enters the Adam steps: set later or configured, the updates are the same.
    assert_eq!(learner(1e-3, Some(3e-3)), learner(3e-3, None));
    assert_ne!(learner(1e-3, None), learner(3e-3, None));
    // At 0 nothing moves (the optimiser's moments do).
    let frozen = learner(1e-3, Some(0.0));
    let start = Sac::new(6, 2, SacConfig { hidden: 32, ..SacConfig::default() }, 9).unwrap();
    assert_eq!(frozen.actor, start.state().actor);
    assert_eq!(frozen.critics, start.state().critics);
    assert_eq!(frozen.log_alpha, start.state().log_alpha);
    let mut sac = Sac::new(6, 2, SacConfig::default(), 9).unwrap();
    for bad in [-1e-3, f64::NAN, f64::INFINITY] {
        assert!(sac.set_learning_rate(bad).is_err(), "{bad} accepted");
    }

    let constant = SacConfig { learning_rate: 1e-3, ..SacConfig::default() };
    assert_eq!(constant.learning_rate_at(1, 600), 1e-3);
    assert_eq!(constant.learning_rate_at(600, 600), 1e-3);
    let falling = SacConfig { final_learning_rate: Some(1e-4), ..constant };
    assert_eq!(falling.learning_rate_at(1, 11), 1e-3);
    assert!((falling.learning_rate_at(6, 11) - 5.5e-4).abs() < 1e-15, "halfway, the mean of both ends");
    assert!((falling.learning_rate_at(11, 11) - 1e-4).abs() < 1e-15);
    assert!((falling.learning_rate_at(20, 11) - 1e-4).abs() < 1e-15, "past the end, the final rate");
    assert_eq!(falling.learning_rate_at(1, 1), 1e-3, "one epoch keeps the first rate");
    for bad in [-1.0, f64::NAN] {
        assert!(SacConfig { final_learning_rate: Some(bad), ..SacConfig::default() }.validate().is_err());
    }
}

#[test]
fn exploration_durations_follow_the_cut_zeta_distribution() {
    // P(k) = k^-2 / sum_{j<=max} j^-2: over an even grid of u the share of each duration is its
    // probability to within the grid's resolution.
    for max in [1usize, 4, 20] {
        let z: f64 = (1..=max).map(|k| 1.0 / (k * k) as f64).sum();
        let points = 200_000;
        let mut counts = vec![0usize; max + 1];
        for i in 0..points {
            let k = exploration_duration((i as f64 + 0.5) / points as f64, max);
            assert!((1..=max).contains(&k), "duration {k} outside 1..={max}");
            counts[k] += 1;
        }
        for (k, &c) in counts.iter().enumerate().skip(1) {
            let expected = 1.0 / ((k * k) as f64 * z);
            let share = c as f64 / points as f64;
            assert!((share - expected).abs() < 3.0 / points as f64, "max {max}, k {k}: {share} against {expected}");
        }
    }
    // The ends and out-of-range draws stay valid durations.
    assert_eq!(exploration_duration(0.0, 20), 1);
    assert_eq!(exploration_duration(0.999_999_999, 20), 20);
    assert_eq!(exploration_duration(2.0, 20), 20);
    assert!((1..=20).contains(&exploration_duration(f64::NAN, 20)));
    assert_eq!(exploration_duration(-3.0, 20), 1);
    assert_eq!(exploration_duration(0.7, 0), 1);
    let mut config = spacebot_rl::TrainConfig::default();
    config.explore.hold = 0;
    let message = config.validate().unwrap_err().to_string();
    assert!(message.contains("explore.hold"), "{message}");
}

/// A one-step bandit (every transition terminates) whose reward is flat about `a = 0` with a small peak
/// at `a = -0.45` and a higher one at `a = 0.65`: where the critic is flat the actor's gradient has
/// nothing to climb, as at the trained agents' stalls.
fn two_peaks(a: f32) -> f32 {
    0.6 * (-((a + 0.45) / 0.12).powi(2)).exp() + (-((a - 0.65) / 0.12).powi(2)).exp()
}

/// The learner of the two-peaks bandit.
fn bandit_config() -> SacConfig {
    SacConfig {
        hidden: 64,
        batch_size: 64,
        buffer_size: 4000,
        target_entropy: -3.0,
        initial_alpha: 0.01,
        // A nearly deterministic actor (standard deviation at most 0.05 before the tanh): it sees the
        // critic's slope at its mean only, as the trained agents do at their stalls.
        log_std_max: -3.0,
        learning_rate: 3e-3,
        ..SacConfig::default()
    }
}

/// A guide of `states` states in `[-1, 1]`, every one labelled `label`.
fn guide_of(states: usize, label: f32) -> GuideBuffer {
    let mut guide = GuideBuffer::new(1, 1, states);
    for k in 0..states {
        guide.push(&[-1.0 + 2.0 * k as f32 / (states - 1).max(1) as f32], &[label]).unwrap();
    }
    guide
}

#[test]
fn guidance_moves_the_actor_off_a_local_optimum_to_the_guides_action() {
    // The bandit of the action search: the plain actor stays on the small peak (the test above). With
    // guided states labelled with the higher peak's action, the actor goes there at every state.
    let mut sac = Sac::new(1, 1, bandit_config(), 3).unwrap();
    Learner::set_guide_term(&mut sac, GuideTerm { weight: 10.0, batch: 32 });
    let guide = guide_of(21, 0.65);
    let mut rng = StdRng::seed_from_u64(4);
    let mut buffer = ReplayBuffer::new(1, 1, 4000);
    for _ in 0..4000 {
        let (s, a) = ([rng.random_range(-1.0f32..1.0)], [rng.random_range(-1.0f32..0.2)]);
        buffer.push(&s, &a, two_peaks(a[0]), &s, true).unwrap();
    }
    for _ in 0..1500 {
        sac.update(&buffer).unwrap();
    }
    let mut out = [0.0f32];
    sac.act(&[0.0], true, &mut out).unwrap();
    assert!(out[0] < 0.0, "before guidance the actor sits on the small peak: {}", out[0]);
    for _ in 0..1500 {
        sac.update_guided(&buffer, &guide).unwrap();
    }
    for k in 0..5 {
        sac.act(&[-0.8 + 0.4 * k as f32], true, &mut out).unwrap();
        assert!((out[0] - 0.65).abs() < 0.1, "state {k}: the guided actor should take 0.65, takes {}", out[0]);
    }
}

#[test]
fn the_guidance_term_is_its_weight_times_the_imitation_loss_and_nothing_without_states() {
    let config = SacConfig { hidden: 32, batch_size: 50, ..SacConfig::default() };
    let term = GuideTerm { weight: 3.5, batch: 8 };
    let buffer = filled_buffer(1, 1, 500);
    // An empty guide changes nothing: bit for bit the plain update, no random number drawn.
    let mut plain = Sac::new(1, 1, config.clone(), 5).unwrap();
    let mut empty = Sac::new(1, 1, config.clone(), 5).unwrap();
    for _ in 0..5 {
        assert_eq!(plain.update(&buffer).unwrap(), empty.update_guided(&buffer, &GuideBuffer::new(1, 1, 10)).unwrap());
    }
    assert_eq!(plain.state(), empty.state());
    // One guided state: every guide row is it, so the term is `weight (tanh(mean(s)) - label)^2` of the
    // actor before the step, added to the plain actor loss (the guide is drawn after everything else).
    let mut guided = Sac::new(1, 1, config.clone(), 5).unwrap();
    let mut plain = Sac::new(1, 1, config.clone(), 5).unwrap();
    let mut guide = GuideBuffer::new(1, 1, 4);
    guide.push(&[0.3], &[-0.9]).unwrap();
    // A guided step needs the term.
    let e = guided.update_guided(&buffer, &guide).unwrap_err();
    assert!(e.to_string().contains("guide term"), "{e}");
    Learner::set_guide_term(&mut guided, term);
    for step in 0..3 {
        let (loss, _) = spacebot_rl::mlp::imitation_loss(guided.actor(), &[0.3], &[-0.9]);
        let mut mean = [0.0f32];
        guided.act(&[0.3], true, &mut mean).unwrap();
        assert!((loss - (mean[0] + 0.9).powi(2)).abs() < 1e-6, "the imitation loss is the squared gap");
        let a = guided.update_guided(&buffer, &guide).unwrap();
        let b = plain.update(&buffer).unwrap();
        if step == 0 {
            // Same weights before the first step: the losses differ by the term alone.
            assert_eq!(a.critic_loss, b.critic_loss);
            let term = a.actor_loss - b.actor_loss;
            assert!((term - 3.5 * loss).abs() < 1e-4 * (1.0 + term.abs()), "term {term} vs 3.5 x {loss}");
        }
    }
    assert_ne!(guided.actor().params(), plain.actor().params(), "the term moved the actor");
    // Widths are checked, and bad settings are named.
    assert!(guided.update_guided(&buffer, &GuideBuffer::new(2, 1, 4)).is_err());
    let mut bad = spacebot_rl::TrainConfig::default();
    bad.guide.weight = -1.0;
    let message = bad.validate().unwrap_err().to_string();
    assert!(message.contains("guide.weight"), "{message}");
    bad.guide = spacebot_rl::GuideConfig { fraction: 0.1, batch: 0, ..Default::default() };
    assert!(bad.validate().unwrap_err().to_string().contains("guide.batch"));
    let mut guide = GuideBuffer::new(1, 1, 2);
    assert!(guide.push(&[0.0], &[f32::NAN]).is_err(), "a NaN label is refused");
    assert!(guide.push(&[0.0, 1.0], &[0.5]).is_err(), "a wrong width is refused");
}
