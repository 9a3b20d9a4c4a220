//! The benchmark's statistics against hand-computed cases.

use approx::assert_abs_diff_eq;
use spacebot_bench::stats::{
    Z95, bootstrap_runs_episodes, holm, mcnemar_exact, paired_difference, quantile, t_interval, wilson,
};
use statrs::distribution::{ContinuousCDF, Normal};

#[test]
fn z95_is_the_normal_quantile() {
    assert_abs_diff_eq!(Z95, Normal::standard().inverse_cdf(0.975), epsilon = 1e-12);
}

#[test]
fn wilson_matches_hand_computed_intervals() {
    // (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n), computed by hand (Python) for these.
    let i = wilson(8, 10, Z95);
    assert_abs_diff_eq!(i.estimate, 0.8, epsilon = 1e-15);
    assert_abs_diff_eq!(i.lo, 0.490_162_471_536_641_8, epsilon = 1e-12);
    assert_abs_diff_eq!(i.hi, 0.943_317_848_545_624_7, epsilon = 1e-12);
    let zero = wilson(0, 20, Z95);
    assert_eq!(zero.lo, 0.0);
    assert_abs_diff_eq!(zero.hi, 0.161_125_158_052_819_4, epsilon = 1e-12);
    // The headline: 338 of 347 reads "about 95-99%".
    let headline = wilson(338, 347, Z95);
    assert_abs_diff_eq!(headline.lo, 0.951_449_660_440_257_7, epsilon = 1e-12);
    assert_abs_diff_eq!(headline.hi, 0.986_295_841_775_725_4, epsilon = 1e-12);
    assert_eq!((wilson(0, 0, Z95).lo, wilson(0, 0, Z95).hi), (0.0, 1.0));
}

#[test]
fn mcnemar_is_the_two_sided_binomial_tail() {
    // 1 against 9 discordant pairs: 2 (C(10,0) + C(10,1)) / 2^10.
    assert_abs_diff_eq!(mcnemar_exact(1, 9), 2.0 * 11.0 / 1024.0, epsilon = 1e-12);
    assert_abs_diff_eq!(mcnemar_exact(9, 1), 2.0 * 11.0 / 1024.0, epsilon = 1e-12);
    // 0 against 10: 2 / 2^10.
    assert_abs_diff_eq!(mcnemar_exact(0, 10), 2.0 / 1024.0, epsilon = 1e-14);
    assert_eq!(mcnemar_exact(5, 5), 1.0);
    assert_eq!(mcnemar_exact(0, 0), 1.0);
}

#[test]
fn holm_steps_down_and_keeps_the_order() {
    let adjusted = holm(&[0.01, 0.04, 0.03]);
    // Sorted 0.01, 0.03, 0.04 -> 3 x 0.01, 2 x 0.03, max(0.06, 1 x 0.04).
    for (a, b) in adjusted.iter().zip([0.03, 0.06, 0.06]) {
        assert_abs_diff_eq!(*a, b, epsilon = 1e-15);
    }
    assert_eq!(holm(&[0.6, 0.9]), vec![1.0, 1.0]);
    assert!(holm(&[]).is_empty());
}

#[test]
fn paired_difference_is_agresti_min() {
    // b = 10, c = 2 of 100: d' = 8 / 102, se = sqrt(13 - 64/102) / 102.
    let i = paired_difference(10, 2, 100);
    assert_abs_diff_eq!(i.estimate, 0.08, epsilon = 1e-15);
    assert_abs_diff_eq!(i.lo, 0.010_842_140_682_498_697, epsilon = 1e-12);
    assert_abs_diff_eq!(i.hi, 0.146_020_604_415_540_52, epsilon = 1e-12);
    // No discordant pair: a narrow interval around 0 (not a zero-width one).
    let same = paired_difference(0, 0, 500);
    assert!(same.lo < 0.0 && same.hi > 0.0 && same.hi < 0.01);
}

#[test]
fn t_interval_uses_students_quantile() {
    // Mean 2.5, s = 1.29099, t(3, 0.975) = 3.182446: half-width 2.054260.
    let i = t_interval(&[1.0, 2.0, 3.0, 4.0]).unwrap();
    assert_abs_diff_eq!(i.estimate, 2.5, epsilon = 1e-15);
    assert_abs_diff_eq!(i.hi - i.estimate, 2.054_260_256_760_879, epsilon = 1e-9);
    assert!(t_interval(&[0.5]).is_none());
}

#[test]
fn quantile_is_the_nearest_rank() {
    let mut v: Vec<f64> = (1..=100).map(f64::from).rev().collect();
    assert_eq!(quantile(&mut v, 0.99), 99.0);
    assert_eq!(quantile(&mut v, 0.5), 50.0);
    assert_eq!(quantile(&mut v, 1.0), 100.0);
    assert_eq!(quantile(&mut [], 0.5), 0.0);
}

#[test]
fn the_bootstrap_is_reproducible_from_its_seed_and_brackets_the_estimate() {
    // Ten runs on 200 episodes, 150 feasible; run r solves feasible episode e when (e * 7 + r * 13) % 10 < 8.
    let feasible: Vec<bool> = (0..200).map(|e| e % 4 != 0).collect();
    let runs: Vec<Vec<bool>> =
        (0..10).map(|r| (0..200).map(|e| feasible[e] && (e * 7 + r * 13) % 10 < 7 + r % 3).collect()).collect();
    let a = bootstrap_runs_episodes(&runs, &feasible, 2000, 7).unwrap();
    let b = bootstrap_runs_episodes(&runs, &feasible, 2000, 7).unwrap();
    let c = bootstrap_runs_episodes(&runs, &feasible, 2000, 8).unwrap();
    assert_eq!(a, b);
    assert_ne!((a.lo, a.hi), (c.lo, c.hi));
    assert!(a.lo < a.estimate && a.estimate < a.hi, "{a:?}");
    let direct = runs
        .iter()
        .map(|r| r.iter().filter(|s| **s).count() as f64 / feasible.iter().filter(|f| **f).count() as f64)
        .sum::<f64>()
        / 10.0;
    assert_abs_diff_eq!(a.estimate, direct, epsilon = 1e-12);
    assert!(bootstrap_runs_episodes(&[], &feasible, 10, 0).is_none());
    assert!(bootstrap_runs_episodes(&runs, &[false; 200], 10, 0).is_none());
}
