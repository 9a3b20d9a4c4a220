//! SAC: Polyak arithmetic, the tanh log-probability against a numerical density, learning a tiny task.

use candle_core::{Device, Tensor, Var};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use spacebot_rl::sac::{polyak_tensors, tanh_gaussian_log_prob};
use spacebot_rl::{ReplayBuffer, Sac, SacConfig};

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
        sac.actor_parameters().unwrap()
    };
    assert_eq!(run(), run());
}
