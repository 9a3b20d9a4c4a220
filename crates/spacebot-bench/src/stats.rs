//! The statistics of the benchmark: intervals for a success share, paired tests between methods run on
//! the same episodes, and intervals over training runs.
//!
//! * [`wilson`]: the Wilson score interval of a binomial proportion;
//! * [`mcnemar_exact`]: the exact (binomial) McNemar test on paired successes, two-sided;
//! * [`holm`]: Holm's step-down adjustment of a family of p-values;
//! * [`paired_difference`]: the difference of two success rates on the same episodes with the
//!   Agresti-Min interval (Agresti and Min 2005: a half count added to every cell of the 2 x 2 table);
//! * [`t_interval`]: the mean over runs with Student's t interval;
//! * [`bootstrap_runs_episodes`]: a two-level percentile bootstrap, resampling runs and then episodes.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::Serialize;
use spacebot_dyn::math::Real;
use statrs::distribution::{Binomial, ContinuousCDF, DiscreteCDF, StudentsT};

/// The two-sided 95% normal quantile, `Phi^-1(0.975)`.
pub const Z95: Real = 1.959_963_984_540_054;

/// An estimate with a 95% interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Interval {
    /// The point estimate.
    pub estimate: Real,
    /// Lower end.
    pub lo: Real,
    /// Upper end.
    pub hi: Real,
}

/// The Wilson score interval of `successes` out of `trials` at the normal quantile `z` ([`Z95`] for
/// 95%): `(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`. For no trials, `[0, 1]` around 0.
pub fn wilson(successes: usize, trials: usize, z: Real) -> Interval {
    if trials == 0 {
        return Interval { estimate: 0.0, lo: 0.0, hi: 1.0 };
    }
    let n = trials as Real;
    let p = successes.min(trials) as Real / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    Interval { estimate: p, lo: (centre - half).max(0.0), hi: (centre + half).min(1.0) }
}

/// The exact McNemar test: with `b` episodes that only the first method solved and `c` that only the
/// second did, the two-sided p-value of `b` under `Binomial(b + c, 1/2)`, `min(1, 2 P(X <= min(b, c)))`;
/// 1 when `b + c = 0`.
pub fn mcnemar_exact(b: usize, c: usize) -> Real {
    let m = b + c;
    if m == 0 {
        return 1.0;
    }
    let k = b.min(c) as u64;
    // Binomial::new only fails for p outside [0, 1].
    let tail = Binomial::new(0.5, m as u64).map_or(1.0, |d| d.cdf(k));
    (2.0 * tail).min(1.0)
}

/// Holm's step-down adjustment: the i-th smallest of `m` p-values becomes
/// `max_{j <= i} min(1, (m - j) p_(j))` (j from 0), returned in the input's order. Rejecting where the
/// adjusted value is below alpha controls the family-wise error rate at alpha.
pub fn holm(p_values: &[Real]) -> Vec<Real> {
    let m = p_values.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p_values[a].total_cmp(&p_values[b]));
    let mut adjusted = vec![0.0; m];
    let mut running: Real = 0.0;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as Real * p_values[i]).min(1.0));
        adjusted[i] = running;
    }
    adjusted
}

/// The paired comparison of two methods on the same `n` episodes, `b` solved by the first only and `c`
/// by the second only: the difference of their success rates `(b - c) / n` with the Agresti-Min 95%
/// interval (every cell of the 2 x 2 table plus 1/2: `d = (b' - c') / n'`, `se = sqrt(b' + c' -
/// (b' - c')^2 / n') / n'`, `n' = n + 2`), clipped to `[-1, 1]`.
pub fn paired_difference(b: usize, c: usize, n: usize) -> Interval {
    let estimate = if n == 0 { 0.0 } else { (b as Real - c as Real) / n as Real };
    let (b, c, n) = (b as Real + 0.5, c as Real + 0.5, n as Real + 2.0);
    let d = (b - c) / n;
    let se = ((b + c) - (b - c) * (b - c) / n).max(0.0).sqrt() / n;
    Interval { estimate, lo: (d - Z95 * se).max(-1.0), hi: (d + Z95 * se).min(1.0) }
}

/// The mean of `values` with Student's t 95% interval on `len - 1` degrees of freedom; `None` for
/// fewer than two values.
pub fn t_interval(values: &[Real]) -> Option<Interval> {
    let k = values.len();
    if k < 2 {
        return None;
    }
    let n = k as Real;
    let mean = values.iter().sum::<Real>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<Real>() / (n - 1.0);
    let t = StudentsT::new(0.0, 1.0, n - 1.0).ok()?.inverse_cdf(0.975);
    let half = t * (var / n).sqrt();
    Some(Interval { estimate: mean, lo: mean - half, hi: mean + half })
}

/// A two-level percentile bootstrap of the mean share of the ceiling over training runs evaluated on
/// the same episodes: each of `resamples` replicates draws the runs with replacement, then the
/// episodes with replacement (one draw of episodes for every run of the replicate, since the runs
/// share them), and computes the mean over the drawn runs of (successes in the drawn feasible
/// episodes) / (drawn feasible episodes). `successes[r][e]` is run `r` on episode `e`. Returns the
/// statistic on the data and the 2.5% and 97.5% percentiles of the replicates; `None` without runs
/// or feasible episodes, or when the runs have different episode counts.
pub fn bootstrap_runs_episodes(
    successes: &[Vec<bool>],
    feasible: &[bool],
    resamples: usize,
    seed: u64,
) -> Option<Interval> {
    let runs = successes.len();
    let episodes = feasible.len();
    if runs == 0 || resamples == 0 || successes.iter().any(|s| s.len() != episodes) || !feasible.contains(&true) {
        return None;
    }
    let share = |run: &[bool], weights: &[u32]| -> Real {
        let (mut solved, mut total) = (0u64, 0u64);
        for e in 0..episodes {
            if feasible[e] {
                total += u64::from(weights[e]);
                solved += u64::from(weights[e]) * u64::from(run[e]);
            }
        }
        if total == 0 { 0.0 } else { solved as Real / total as Real }
    };
    let ones = vec![1u32; episodes];
    let estimate = successes.iter().map(|r| share(r, &ones)).sum::<Real>() / runs as Real;
    let mut rng = StdRng::seed_from_u64(seed);
    let mut weights = vec![0u32; episodes];
    let mut replicates = Vec::with_capacity(resamples);
    for _ in 0..resamples {
        let drawn: Vec<usize> = (0..runs).map(|_| rng.random_range(0..runs)).collect();
        weights.fill(0);
        for _ in 0..episodes {
            weights[rng.random_range(0..episodes)] += 1;
        }
        replicates.push(drawn.iter().map(|&r| share(&successes[r], &weights)).sum::<Real>() / runs as Real);
    }
    replicates.sort_by(|a, b| a.total_cmp(b));
    let at = |q: Real| replicates[((q * (resamples - 1) as Real).round() as usize).min(resamples - 1)];
    Some(Interval { estimate, lo: at(0.025), hi: at(0.975) })
}

/// The `q`-quantile (0..1) of `values` by the nearest rank on the sorted values; 0 for none.
pub fn quantile(values: &mut [Real], q: Real) -> Real {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(|a, b| a.total_cmp(b));
    let rank = (q.clamp(0.0, 1.0) * values.len() as Real).ceil() as usize;
    values[rank.clamp(1, values.len()) - 1]
}
