//! `reproduce`'s spatial section (issue 38): the spatial benchmark of spacebot7 on a few development
//! episodes of `free` and `near-start` (the oracle's ceiling, the classical methods, the shield and the
//! committed spatial agent where the models folder has it), the safety filters `cbf` and `priority` on
//! the same `free` episodes in a 10 mm tube, and one spatial run's figure: the moving-sphere scenario
//! under `gpm-steepest`, three orthographic views over time and the clearances.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde_json::json;
use spacebot_bench::{BenchmarkConfig, BenchmarkReport, Distribution};
use spacebot_planner::kind::Spatial;

/// The robot and the scenario of the section, relative to the working directory (the repository's
/// root for `cargo xtask reproduce`).
pub const ROBOT: &str = "robots/spacebot7.urdf";
/// The moving-sphere scenario of the figure.
pub const SCENARIO: &str = "scenarios/spacebot7-moving.toml";
/// The committed spatial agent under the models folder.
pub const AGENT: &str = "spatial/discrete-success";

/// `relative` (a path from the repository's root) from the working directory when it is there, else
/// from the root of the checkout this binary was built in (`cargo test` runs it from `xtask/`).
fn repository_file(relative: &str) -> PathBuf {
    let here = PathBuf::from(relative);
    if here.exists() { here } else { Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(relative) }
}

/// The tube of the filters' benchmark, m.
pub const TUBE: f64 = 0.01;

/// The filters of the tube's benchmark.
pub const FILTERS: [&str; 2] = ["cbf", "priority"];

/// What the section measured.
pub struct Section {
    /// One benchmark per distribution.
    pub reports: Vec<BenchmarkReport>,
    /// The filters on the `free` episodes in a tube of [`TUBE`].
    pub tube: BenchmarkReport,
    /// The policies, in the tables' order.
    pub policies: Vec<String>,
    /// The figure's file name and the run's outcome in words.
    pub figure: (String, String),
}

/// Runs the section: `episodes` development episodes per distribution, the figure into `out`.
///
/// # Errors
/// A missing robot or scenario file; the benchmark's and the simulator's errors.
pub fn run(out: &Path, models: &Path, episodes: usize) -> Result<Section> {
    let (robot, scenario) = (repository_file(ROBOT), repository_file(SCENARIO));
    let description = spacebot_dyn::spatial::urdf::load_urdf(&robot, None)
        .with_context(|| format!("the spatial section's robot {}", robot.display()))?;
    let mut policies: Vec<String> =
        ["none", "gpm", "gpm-steepest", "sweep", "shield:gpm-steepest", "shield:sweep"].map(String::from).to_vec();
    let agent: PathBuf = models.join(AGENT);
    if agent.join("actor.json").exists() {
        policies.push(format!("model:{}", agent.display()));
        policies.push(format!("shield:model:{}", agent.display()));
    }
    let mut reports = Vec::new();
    for distribution in [Distribution::Free, Distribution::NearStart] {
        let config = BenchmarkConfig {
            distribution,
            sets: 1,
            episodes_per_set: episodes,
            obstacles: 1,
            latency_episodes: 1,
            ..BenchmarkConfig::default()
        };
        reports.push(spacebot_bench::benchmark::benchmark_for::<Spatial>(
            &description,
            &config,
            &policies,
            &[],
            |_| {},
        )?);
    }
    let tube_config = BenchmarkConfig {
        distribution: Distribution::Free,
        sets: 1,
        episodes_per_set: episodes,
        obstacles: 1,
        latency_episodes: 1,
        delta: TUBE,
        ..BenchmarkConfig::default()
    };
    let filters = FILTERS.map(String::from);
    let tube = spacebot_bench::benchmark::benchmark_for::<Spatial>(&description, &tube_config, &filters, &[], |_| {})?;
    let scenario = spacebot_planner::Scenario::<Spatial>::load_toml_with_robot(&scenario, &robot.display().to_string())
        .with_context(|| format!("the spatial section's scenario {}", scenario.display()))?;
    let (safe, radii): (f64, Vec<f64>) =
        (scenario.geometry.safe_distance, scenario.obstacles.iter().map(|o| o.radius).collect());
    let mut sim = spacebot_planner::Simulator::new(scenario)?;
    let mut policy = spacebot_bench::policies::by_name_spatial("gpm-steepest", sim.robot().joints())?;
    let (outcome, trace) = sim.run(policy.as_mut())?;
    trace.write_csv(&out.join("spatial_moving_gpm_steepest.csv"))?;
    let figure = "spatial_moving_gpm_steepest.png".to_string();
    spacebot_plot::spatial_run_figure(&trace, sim.robot(), &radii, safe, &out.join(&figure))?;
    let words = format!(
        "{}, smallest clearance {:.1} mm, largest end-effector error {:.1e} m",
        match outcome.collision {
            Some(c) => format!("collision of component {} at {:.2} s", c.component, c.time),
            None => "no collision".into(),
        },
        outcome.min_clearance * 1e3,
        outcome.max_ee_error
    );
    Ok(Section { reports, tube, policies, figure: (figure, words) })
}

/// A report's cell for the policy `name`: success with its Wilson interval and the collisions in
/// brackets (`-` when the report has no such row).
pub fn success_cell(report: &BenchmarkReport, name: &str, pct: &impl Fn(f64) -> String) -> String {
    match report.policies.iter().find(|p| p.policy == name) {
        Some(p) => {
            let i = &p.success_rate;
            format!("{} ({}-{}) [{}]", pct(i.estimate), pct(i.lo), pct(i.hi), p.collisions)
        }
        None => "-".into(),
    }
}

impl Section {
    /// The section's Markdown.
    ///
    /// # Errors
    /// Formatting errors.
    pub fn markdown(&self, md: &mut String, pct: impl Fn(f64) -> String) -> Result<()> {
        let episodes = self.reports.first().map_or(0, |r| r.episodes);
        writeln!(md, "\n## The spatial arm (issue 38; spacebot7, development family, {episodes} episodes each)\n")?;
        writeln!(
            md,
            "Success with its 95% Wilson interval, collisions in brackets, for the 7-joint arm on a 6-DoF base \
             ({ROBOT}) holding its end-effector's pose. The test family's tables (2,000 episodes each) and the \
             trained seeds: docs/results/spatial.md.\n"
        )?;
        let header: Vec<&str> = self.reports.iter().map(|r| r.distribution.name()).collect();
        writeln!(md, "| method | {} |\n|---|{}", header.join(" | "), "---|".repeat(header.len()))?;
        let ceiling: Vec<String> = self
            .reports
            .iter()
            .map(|r| format!("{} ({}-{})", pct(r.ceiling.estimate), pct(r.ceiling.lo), pct(r.ceiling.hi)))
            .collect();
        writeln!(md, "| oracle ceiling | {} |", ceiling.join(" | "))?;
        for name in &self.policies {
            let cells: Vec<String> = self.reports.iter().map(|r| success_cell(r, name, &pct)).collect();
            writeln!(md, "| `{name}` | {} |", cells.join(" | "))?;
        }
        let cells: Vec<String> =
            FILTERS.iter().map(|name| format!("`{name}` {}", success_cell(&self.tube, name, &pct))).collect();
        writeln!(
            md,
            "\nIn a tube of {} mm (relaxed success on the same `free` episodes; the shift is 3-D): {}.",
            TUBE * 1e3,
            cells.join(", ")
        )?;
        if !self.policies.iter().any(|p| p.starts_with("model:")) {
            writeln!(md, "\nThe spatial agent (`{AGENT}`) is not in the models folder: not run.")?;
        }
        writeln!(
            md,
            "\nThe sphere of {SCENARIO} crossing the elbow under `gpm-steepest`: {} ({}).\n",
            self.figure.1, self.figure.0
        )?;
        Ok(())
    }

    /// The section's JSON.
    pub fn json(&self) -> serde_json::Value {
        // A report's episodes and each policy's success and collisions.
        let outcomes = |r: &BenchmarkReport| {
            json!({
                "episodes": r.episodes,
                "success_rate": r.policies.iter().map(|p| (p.policy.clone(), json!(p.success_rate))).collect::<serde_json::Map<_, _>>(),
                "collisions": r.policies.iter().map(|p| (p.policy.clone(), json!(p.collisions))).collect::<serde_json::Map<_, _>>(),
            })
        };
        let benchmarks: Vec<serde_json::Value> = self
            .reports
            .iter()
            .map(|r| {
                let mut b = outcomes(r);
                b["distribution"] = json!(r.distribution.name());
                b["ceiling"] = json!(r.ceiling);
                b
            })
            .collect();
        json!({
            "robot": ROBOT,
            "benchmarks": benchmarks,
            "tube_10mm": outcomes(&self.tube),
            "moving_gpm_steepest": self.figure.1,
        })
    }
}
