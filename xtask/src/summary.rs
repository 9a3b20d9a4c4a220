//! The summary of `cargo xtask reproduce`: one row per method on E4 (development episodes) and E5.

use std::fmt::Write as _;

use anyhow::Result;
use spacebot_bench::benchmark::Latency;
use spacebot_bench::stats::{self, Interval, Z95};
use spacebot_bench::{Evaluation, experiments};

/// What the summary shows of one method: its evaluations (one per seed for a formulation trained
/// several times), how it was trained, and its cost.
pub struct Method<'a> {
    /// The row's label.
    pub label: String,
    /// Whether it learns from the oracle (or is it): `yes`, `no`, `yes (members)`.
    pub oracle: &'static str,
    /// E4 `free`, one per seed.
    pub free: Vec<&'a Evaluation>,
    /// E4 `near-start`, one per seed.
    pub near: Vec<&'a Evaluation>,
    /// E5, one per seed.
    pub e5: Vec<&'a experiments::DynamicRun>,
    /// The decision latency of one of them, on one thread.
    pub latency: Latency,
    /// Gradient updates per trained policy (an ensemble's summed over its members).
    pub updates: Option<f64>,
}

/// The share of the ceiling: one run with its Wilson interval over the episodes, several seeds as
/// their mean with Student's t interval over seeds.
fn share(evaluations: &[&Evaluation]) -> String {
    let pct = |x: f64| format!("{:.1}%", 100.0 * x);
    // A t interval over seeds may reach past 0 or 1; a share cannot.
    let interval = |i: Interval| format!("{} ({}-{})", pct(i.estimate), pct(i.lo.max(0.0)), pct(i.hi.min(1.0)));
    match evaluations {
        [] => "-".into(),
        [one] => {
            let within = one.outcomes.iter().filter(|o| o.success && o.feasible == Some(true)).count();
            let mut w = stats::wilson(within, one.oracle_feasible, Z95);
            w.estimate = one.fraction_of_ceiling();
            interval(w)
        }
        many => {
            let shares: Vec<f64> = many.iter().map(|e| e.fraction_of_ceiling()).collect();
            stats::t_interval(&shares).map_or_else(|| "-".into(), |i| format!("{} t", interval(i)))
        }
    }
}

/// Writes the summary table.
pub fn write(md: &mut String, seed: u64, methods: &[Method<'_>]) -> Result<()> {
    writeln!(md, "## Summary\n")?;
    writeln!(
        md,
        "E4's 500 `free` and 500 `near-start` episodes (seed {seed}: **development** episodes, used to choose \
         formulations and constants; the headline figures are the test family's, `docs/results/`), as shares of \
         the oracle's ceiling: one run with its Wilson 95% interval over episodes, a formulation trained with \
         several seeds as the mean over seeds with Student's t 95% interval (`t`). Collisions over the 500 `free` \
         episodes (mean per seed); latency per control step on one thread (mean / 99th percentile / the \
         median first step of an episode, where a planner plans; a held action costs nearly nothing); training updates per policy (an ensemble's summed over its members); \
         E5's minimum clearance (`d_s` = 20 mm; for several seeds the mean, and the smallest). \
         `oracle-planner` plans with the oracle's exact model and the obstacles held static (in E5 they move); \
         `shield:` methods look one period ahead through the exact model.\n"
    )?;
    writeln!(
        md,
        "| method | learns from the oracle | E4 `free` | `near-start` | `free` collisions | latency mean / p99 / first | training updates | E5 min clearance |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|---|")?;
    for m in methods {
        let collisions: Vec<f64> = m.free.iter().map(|e| e.collisions as f64).collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let clearance: Vec<f64> = m.e5.iter().map(|r| r.summary.min_clearance * 1000.0).collect();
        let hits = m.e5.iter().filter(|r| r.summary.collision.is_some()).count();
        let e5 = match clearance.as_slice() {
            [] => "-".to_string(),
            [one] => format!("{one:.2} mm{}", if hits > 0 { ", collision" } else { "" }),
            many => format!(
                "{:.2} mm (min {:.2}){}",
                mean(many),
                many.iter().copied().fold(f64::INFINITY, f64::min),
                if hits > 0 { format!(", {hits} collide") } else { String::new() }
            ),
        };
        writeln!(
            md,
            "| {} | {} | {} | {} | {} | {:.1} / {:.1} / {:.1} us | {} | {e5} |",
            m.label,
            m.oracle,
            share(&m.free),
            share(&m.near),
            if collisions.len() == 1 { format!("{}", collisions[0]) } else { format!("{:.1}", mean(&collisions)) },
            m.latency.mean_us,
            m.latency.p99_us,
            m.latency.first_median_us,
            m.updates.map_or_else(|| "-".to_string(), |u| format!("{u:.0}")),
        )?;
    }
    writeln!(md)?;
    Ok(())
}
