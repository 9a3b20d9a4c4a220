//! `cargo xtask benchmark`: every policy on the same episodes of a family, with intervals and paired
//! tests; writes `benchmark.json` and `benchmark.md`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use spacebot_bench::{BenchmarkConfig, Distribution, Family};

use crate::outdir;
use crate::train::git_revision;

#[derive(clap::Args)]
pub struct BenchmarkArgs {
    /// Policies, comma separated (`none`, `gpm`, `gpm-fd`, `gpm-steepest`, `gpm-steepest-min`,
    /// `sweep`, `oracle-planner`, `clairvoyant`, `relaxed-clairvoyant`, `mpc`, `model:DIR`,
    /// `shield:NAME`, `cbf`, `cbf:NAME`, `priority`).
    #[arg(long, value_delimiter = ',')]
    policies: Vec<String>,
    /// `free`, `near-start`, `moving` or `e5-family`.
    #[arg(long, default_value = "free")]
    distribution: String,
    /// `dev` (base seed 0: for every choice) or `test` (base seed 1,000,000: final figures only).
    #[arg(long, default_value = "dev")]
    family: String,
    /// Sets `0..N` of the family (set k is the generator at seed base + k).
    #[arg(long, default_value_t = 4)]
    sets: usize,
    /// Episodes per set (the family's sets have 500; fewer only for a quick look).
    #[arg(long, default_value_t = 500)]
    episodes: usize,
    /// Obstacles per episode; several counts, comma separated (`1,2,3`), benchmark each into
    /// `OUT/obstacles-K/` and draw the success by obstacle count (`OUT/success-by-obstacles.png`,
    /// with `OUT/summary.md`).
    #[arg(long, value_delimiter = ',', default_value = "1")]
    obstacles: Vec<usize>,
    /// Compare every policy with this one only (default: every pair).
    #[arg(long)]
    baseline: Option<String>,
    /// A group of training runs of one formulation, `LABEL=DIR1,DIR2,...` (or just the folders);
    /// repeat for several groups.
    #[arg(long)]
    runs: Vec<String>,
    /// Evaluate every group of --runs also inside the safety shield.
    #[arg(long)]
    shield_runs: bool,
    /// Why the test family is evaluated (required with `--family test`; recorded in the outputs).
    #[arg(long)]
    purpose: Option<String>,
    /// Threads for the episodes (default: one per core; the figures do not depend on it).
    #[arg(long)]
    threads: Option<usize>,
    /// Episodes of the single-threaded latency pass.
    #[arg(long, default_value_t = 50)]
    latency_episodes: usize,
    /// Seed of the bootstrap over runs.
    #[arg(long, default_value_t = 0)]
    bootstrap_seed: u64,
    /// Noise on each measured obstacle coordinate, one standard deviation in mm (every policy, the
    /// same draw for each).
    #[arg(long, default_value_t = 0.0)]
    noise_position_mm: f64,
    /// Noise on each measured joint angle, one standard deviation in degrees.
    #[arg(long, default_value_t = 0.0)]
    noise_q_deg: f64,
    /// Control periods between an observation and its command.
    #[arg(long, default_value_t = 0)]
    latency_periods: usize,
    /// Seed of the measurement noise.
    #[arg(long, default_value_t = 0)]
    noise_seed: u64,
    /// Run the robustness set instead of one setting: clean, obstacle positions with sigma 1 mm, joint
    /// angles with sigma 0.1 deg, one and two periods of latency, 1 mm and one period together; each
    /// into `OUT/robustness-NAME/`, with `OUT/robustness.md` (each method's success under each, and its
    /// loss against clean).
    #[arg(long, conflicts_with_all = ["noise_position_mm", "noise_q_deg", "latency_periods"])]
    robustness: bool,
    /// The tube's radius `delta` in mm (SPEC section 11; 0: the null-space regime); several, comma
    /// separated (`0,2,5,10,20`), benchmark each into `OUT/tube-Dmm/` and draw relaxed success and the
    /// mean largest deviation against `delta` (`OUT/success-by-tube.png`, `OUT/deviation-by-tube.png`,
    /// with `OUT/summary.md`). At most 50.
    #[arg(long = "tube-mm", value_delimiter = ',', default_value = "0", allow_hyphen_values = true)]
    tube_mm: Vec<f64>,
    /// Output folder for `benchmark.json` and `benchmark.md`.
    #[arg(long, default_value = "out/benchmark")]
    out: PathBuf,
    /// A spatial robot's URDF file (its settings from the TOML file beside it): its `free`,
    /// `near-start` or `moving` episodes under the policies that run on it (`none`, `gpm`,
    /// `gpm-steepest`, `gpm-steepest-min`, `sweep`, `clairvoyant`, `model:DIR` of a spatial model,
    /// `shield:NAME`), with its own oracle's ceiling.
    #[arg(long)]
    robot: Option<PathBuf>,
}

/// Parses `LABEL=DIR1,DIR2` (or `DIR1,DIR2`, labelled by the first folder's name).
fn run_group(text: &str) -> Result<(String, Vec<String>)> {
    let (label, dirs) = match text.split_once('=') {
        Some((label, dirs)) => (label.trim().to_string(), dirs),
        None => (String::new(), text),
    };
    let dirs: Vec<String> = dirs.split(',').map(str::trim).filter(|d| !d.is_empty()).map(String::from).collect();
    let Some(first) = dirs.first() else { bail!("--runs `{text}` names no model folder") };
    let label = if label.is_empty() {
        std::path::Path::new(first).file_name().map_or_else(|| first.clone(), |n| n.to_string_lossy().into_owned())
    } else {
        label
    };
    Ok((label, dirs))
}

pub fn benchmark(args: &BenchmarkArgs) -> Result<()> {
    let family = Family::from_name(&args.family)?;
    let purpose = args.purpose.as_deref().map(str::trim).filter(|p| !p.is_empty());
    if family == Family::Test && purpose.is_none() {
        bail!(
            "the test family gives final figures only: say why it is evaluated with --purpose \"...\" (and log it in docs/journal)"
        );
    }
    if args.obstacles.is_empty() {
        bail!("--obstacles names no count");
    }
    let tubes = args
        .tube_mm
        .iter()
        .map(|&mm| spacebot_planner::relaxed::delta_from_mm(mm))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    if tubes.is_empty() {
        bail!("--tube-mm names no tube");
    }
    outdir::writable(&args.out)?;
    let given = spacebot_bench::perturb::PerturbConfig {
        position_sigma: args.noise_position_mm * 1e-3,
        q_sigma: args.noise_q_deg.to_radians(),
        latency: args.latency_periods,
        seed: args.noise_seed,
    };
    if tubes.len() > 1 {
        let [count] = args.obstacles[..] else { bail!("several --tube-mm take one --obstacles count") };
        if args.robustness {
            bail!("--robustness takes one --tube-mm");
        }
        let mut reports = Vec::new();
        for (&mm, &delta) in args.tube_mm.iter().zip(&tubes) {
            let out = args.out.join(format!("tube-{mm}mm"));
            outdir::writable(&out)?;
            reports.push((mm, benchmark_count(args, family, purpose, count, given, &out, delta)?));
        }
        return by_tube(&args.out, &reports);
    }
    let delta = tubes[0];
    if args.robustness {
        let [count] = args.obstacles[..] else { bail!("--robustness takes one --obstacles count") };
        let mut reports = Vec::new();
        for (name, position_mm, q_deg, latency) in ROBUSTNESS {
            let out = args.out.join(format!("robustness-{name}"));
            outdir::writable(&out)?;
            let perturb = spacebot_bench::perturb::PerturbConfig {
                position_sigma: position_mm * 1e-3,
                q_sigma: q_deg.to_radians(),
                latency,
                seed: args.noise_seed,
            };
            reports.push((name, benchmark_count(args, family, purpose, count, perturb, &out, delta)?));
        }
        return robustness_table(&args.out, &reports);
    }
    if let [count] = args.obstacles[..] {
        benchmark_count(args, family, purpose, count, given, &args.out, delta)?;
        return Ok(());
    }
    let mut reports = Vec::new();
    for &count in &args.obstacles {
        let out = args.out.join(format!("obstacles-{count}"));
        outdir::writable(&out)?;
        reports.push((count, benchmark_count(args, family, purpose, count, given, &out, delta)?));
    }
    by_obstacle_count(&args.out, &reports)
}

/// The robustness set: a name, obstacle-position noise (mm, one sigma), joint-angle noise (deg) and the
/// latency (control periods) between an observation and its command.
const ROBUSTNESS: [(&str, f64, f64, usize); 6] = [
    ("clean", 0.0, 0.0, 0),
    ("position-1mm", 1.0, 0.0, 0),
    ("q-0.1deg", 0.0, 0.1, 0),
    ("latency-1", 0.0, 0.0, 1),
    ("latency-2", 0.0, 0.0, 2),
    ("position-1mm-latency-1", 1.0, 0.0, 1),
];

/// Each method's success under each setting of the robustness set, and its loss against clean.
fn robustness_table(out: &std::path::Path, reports: &[(&str, spacebot_bench::BenchmarkReport)]) -> Result<()> {
    let rows = method_rows(reports);
    let first = &reports[0].1;
    let mut md = format!(
        "# Robustness\n\n`{}` ({} obstacle(s)), the {} family, {} episodes; revision `{}`. The share of the \
         ceiling (in a moving scene the success rate) with its 95% interval under each setting (the same noise \
         draw for every method), then the points lost against clean.\n\n| method |",
        first.distribution.name(),
        first.obstacles,
        if first.family == Family::Test { "test" } else { "development" },
        first.episodes,
        git_revision()
    );
    for (name, _) in reports {
        md.push_str(&format!(" {name} |"));
    }
    md.push_str(" worst loss |\n|---|");
    md.push_str(&"---|".repeat(reports.len() + 1));
    md.push('\n');
    for (name, values) in &rows {
        md.push_str(&format!("| {name} |"));
        for v in values {
            md.push_str(&format!(" {:.1}% ({:.1}-{:.1}) |", 100.0 * v.estimate, 100.0 * v.lo, 100.0 * v.hi));
        }
        let clean = values[0].estimate;
        let worst = values.iter().map(|v| clean - v.estimate).fold(0.0, f64::max);
        md.push_str(&format!(" {:.1} points |\n", 100.0 * worst));
    }
    let path = out.join("robustness.md");
    spacebot_dyn::write_atomic(&path, md.as_bytes()).with_context(|| format!("cannot write {}", path.display()))?;
    println!("{md}");
    println!("wrote {}", path.display());
    Ok(())
}

/// One method's share of the ceiling (with its 95% interval) in each report: a policy's Wilson interval
/// over the feasible episodes, a group of runs' t interval over its runs. In a moving scene every
/// episode counts as feasible, so the share is the success rate.
type MethodRow = (String, Vec<spacebot_bench::stats::Interval>);

fn method_rows<K>(reports: &[(K, spacebot_bench::BenchmarkReport)]) -> Vec<MethodRow> {
    let mut rows: Vec<MethodRow> = Vec::new();
    if !reports[0].1.distribution.is_moving() {
        rows.push(("ceiling (the oracle's feasible share)".into(), reports.iter().map(|(_, r)| r.ceiling).collect()));
    }
    for (_, report) in reports {
        let named = report
            .policies
            .iter()
            .map(|p| (format!("`{}`", p.policy), p.share_of_ceiling))
            .chain(report.runs.iter().map(|g| (format!("{} ({} runs)", g.label, g.runs.len()), g.mean)));
        for (name, interval) in named {
            match rows.iter_mut().find(|(n, _)| *n == name) {
                Some((_, v)) => v.push(interval),
                None => rows.push((name, vec![interval])),
            }
        }
    }
    rows
}

/// The summary of a benchmark at several tubes: relaxed success with its Wilson interval and the
/// mean largest deviation over the episodes that every method solves, per `delta`; a table and two
/// figures.
fn by_tube(out: &std::path::Path, reports: &[(f64, spacebot_bench::BenchmarkReport)]) -> Result<()> {
    let first = &reports[0].1;
    let names: Vec<String> = first.policies.iter().map(|p| p.policy.clone()).collect();
    let mut md = format!(
        "# Relaxed success by tube\n\n`{}` ({} obstacle(s)), the {} family, {} episodes per tube; revision `{}`. \
         Relaxed success with its 95% Wilson interval (at 0 mm, the null-space regime's success), then the mean \
         largest deviation from the path over the episodes that every method below solves at that tube (their \
         count in the header), in mm.\n\n| method |",
        first.distribution.name(),
        first.obstacles,
        if first.family == Family::Test { "test" } else { "development" },
        first.episodes,
        git_revision()
    );
    // The episodes every method solves, per tube.
    let shared: Vec<Vec<bool>> = reports
        .iter()
        .map(|(_, r)| (0..r.episodes).map(|i| r.policies.iter().all(|p| p.success[i])).collect())
        .collect();
    for (mm, _) in reports {
        md.push_str(&format!(" {mm} mm |"));
    }
    for ((mm, _), both) in reports.iter().zip(&shared) {
        md.push_str(&format!(" deviation at {mm} mm ({} shared) |", both.iter().filter(|b| **b).count()));
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(2 * reports.len()));
    md.push('\n');
    let mut success_series = Vec::new();
    let mut deviation_series = Vec::new();
    for name in &names {
        md.push_str(&format!("| `{name}` |"));
        let mut points = Vec::new();
        let mut band = Vec::new();
        for (mm, report) in reports {
            let row = report.policies.iter().find(|p| &p.policy == name).expect("the same policies");
            let v = row.success_rate;
            md.push_str(&format!(" {:.1}% ({:.1}-{:.1}) |", 100.0 * v.estimate, 100.0 * v.lo, 100.0 * v.hi));
            points.push((*mm, 100.0 * v.estimate));
            band.push((*mm, 100.0 * v.lo, 100.0 * v.hi));
        }
        let mut deviations = Vec::new();
        for ((mm, report), both) in reports.iter().zip(&shared) {
            let row = report.policies.iter().find(|p| &p.policy == name).expect("the same policies");
            let values: Vec<f64> = match &row.relaxed {
                Some(x) => x.max_deviation.iter().zip(both).filter(|(_, b)| **b).map(|(d, _)| *d).collect(),
                // The null-space regime: the path is tracked, the deviation is the servo's.
                None => Vec::new(),
            };
            let mean = if values.is_empty() { 0.0 } else { values.iter().sum::<f64>() / values.len() as f64 };
            md.push_str(&format!(" {:.2} |", mean * 1e3));
            deviations.push((*mm, mean * 1e3));
        }
        md.push('\n');
        success_series.push(crate::charts::Series { name: name.clone(), points, band: Some(band), markers: false });
        deviation_series.push(crate::charts::Series {
            name: name.clone(),
            points: deviations,
            band: None,
            markers: false,
        });
    }
    let path = out.join("summary.md");
    spacebot_dyn::write_atomic(&path, md.as_bytes()).with_context(|| format!("cannot write {}", path.display()))?;
    let family = if first.family == Family::Test { "test" } else { "development" };
    let title = format!("{} ({} obstacle(s), {family} family)", first.distribution.name(), first.obstacles);
    let success = out.join("success-by-tube.png");
    crate::charts::lines(
        &success,
        &format!("relaxed success by tube, {title}"),
        "tube delta [mm]",
        "relaxed success [%]",
        &success_series,
        Some((0.0, 100.0)),
    )?;
    let deviation = out.join("deviation-by-tube.png");
    crate::charts::lines(
        &deviation,
        &format!("mean largest deviation over shared successes, {title}"),
        "tube delta [mm]",
        "deviation [mm]",
        &deviation_series,
        None,
    )?;
    println!("{md}");
    println!("wrote {}, {} and {}", path.display(), success.display(), deviation.display());
    Ok(())
}

/// The summary of a benchmark at several obstacle counts: a markdown table and the bar figure.
fn by_obstacle_count(out: &std::path::Path, reports: &[(usize, spacebot_bench::BenchmarkReport)]) -> Result<()> {
    let rows = method_rows(reports);
    let counts: Vec<usize> = reports.iter().map(|(c, _)| *c).collect();
    let first = &reports[0].1;
    let mut md = format!(
        "# Success by obstacle count\n\n`{}`, the {} family, {} episodes per count; revision `{}`. The share \
         of the ceiling: a policy's with its 95% Wilson interval, a group of runs' mean over runs with \
         Student's t interval. In a static scene the first row is the ceiling itself, the share of episodes \
         the oracle calls feasible; in a moving scene the oracle decides nothing, every episode counts as \
         feasible and the share is the success rate.\n\n| method |",
        first.distribution.name(),
        if first.family == Family::Test { "test" } else { "development" },
        first.episodes,
        git_revision()
    );
    for c in &counts {
        md.push_str(&format!(" {c} obstacle(s) |"));
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(counts.len()));
    md.push('\n');
    for (name, values) in &rows {
        md.push_str(&format!("| {name} |"));
        for v in values {
            md.push_str(&format!(" {:.1}% ({:.1}-{:.1}) |", 100.0 * v.estimate, 100.0 * v.lo, 100.0 * v.hi));
        }
        md.push('\n');
    }
    let path = out.join("summary.md");
    spacebot_dyn::write_atomic(&path, md.as_bytes()).with_context(|| format!("cannot write {}", path.display()))?;
    let categories: Vec<String> = counts.iter().map(|c| format!("{c} obstacle(s)")).collect();
    let series: Vec<(String, Vec<f64>)> = rows
        .iter()
        .map(|(name, values)| (name.replace('`', ""), values.iter().map(|v| 100.0 * v.estimate).collect()))
        .collect();
    let png = out.join("success-by-obstacles.png");
    crate::charts::bars(
        &png,
        &format!(
            "success by obstacle count, {} ({} family)",
            first.distribution.name(),
            if first.family == Family::Test { "test" } else { "development" }
        ),
        if first.distribution.is_moving() { "success [%]" } else { "share of the ceiling [%] (ceiling: success)" },
        &categories,
        &series,
        (0.0, 100.0),
    )?;
    println!("{md}");
    println!("wrote {} and {}", path.display(), png.display());
    Ok(())
}

fn benchmark_count(
    args: &BenchmarkArgs,
    family: Family,
    purpose: Option<&str>,
    obstacles: usize,
    perturb: spacebot_bench::perturb::PerturbConfig,
    out: &std::path::Path,
    delta: f64,
) -> Result<spacebot_bench::BenchmarkReport> {
    let threads = match args.threads {
        Some(0) => bail!("--threads must be at least 1"),
        Some(n) => n,
        None => spacebot_bench::default_threads(),
    };
    let groups = args.runs.iter().map(|r| run_group(r)).collect::<Result<Vec<_>>>()?;
    let config = BenchmarkConfig {
        distribution: Distribution::from_name(&args.distribution)?,
        family,
        sets: args.sets,
        episodes_per_set: args.episodes,
        obstacles,
        threads,
        latency_episodes: args.latency_episodes,
        baseline: args.baseline.clone(),
        bootstrap_seed: args.bootstrap_seed,
        shield_runs: args.shield_runs,
        perturb: Some(perturb),
        delta,
        ..BenchmarkConfig::default()
    };
    let started = std::time::Instant::now();
    let progress = |what: &str| eprintln!("[{:>6.1} s] {what}", started.elapsed().as_secs_f64());
    let report = match &args.robot {
        Some(robot) => {
            let description = spacebot_dyn::spatial::urdf::load_urdf(robot, None)
                .with_context(|| format!("spatial robot {}", robot.display()))?;
            spacebot_bench::benchmark::benchmark_for::<spacebot_planner::kind::Spatial>(
                &description,
                &config,
                &args.policies,
                &groups,
                progress,
            )?
        }
        None => {
            let description = spacebot_dyn::ParameterSet::Paper.description();
            spacebot_bench::benchmark(&description, &config, &args.policies, &groups, progress)?
        }
    };
    let revision = git_revision();
    let command = std::env::args().skip(1).collect::<Vec<_>>().join(" ");
    let value = serde_json::json!({
        "revision": revision,
        "command": command,
        "purpose": purpose,
        "episodes_per_set": args.episodes,
        "wall_s": started.elapsed().as_secs_f64(),
        "report": report,
    });
    let json = out.join("benchmark.json");
    spacebot_dyn::write_atomic(&json, serde_json::to_string_pretty(&value)?.as_bytes())
        .with_context(|| format!("cannot write {}", json.display()))?;
    let mut markdown = format!(
        "# Benchmark\n\nRevision `{revision}`; `cargo xtask {command}`{}.\n\n",
        purpose.map(|p| format!("; purpose: {p}")).unwrap_or_default()
    );
    markdown.push_str(&report.to_markdown());
    let md = out.join("benchmark.md");
    spacebot_dyn::write_atomic(&md, markdown.as_bytes()).with_context(|| format!("cannot write {}", md.display()))?;
    println!("{}", report.to_markdown());
    println!("wrote {} and {} in {:.1} s", json.display(), md.display(), started.elapsed().as_secs_f64());
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_groups_parse_with_and_without_a_label() {
        let (label, dirs) = run_group("paper=a/x, b/y").unwrap();
        assert_eq!((label.as_str(), dirs), ("paper", vec!["a/x".to_string(), "b/y".to_string()]));
        let (label, dirs) = run_group("models/curriculum,models/random-init").unwrap();
        assert_eq!((label.as_str(), dirs.len()), ("curriculum", 2));
        assert!(run_group("label=").is_err());
    }
}
