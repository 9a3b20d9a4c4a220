//! `cargo xtask`: the spacebot command line. Thin: every computation lives in the library crates.

mod benchmark;
mod charts;
mod outdir;
mod reproduce;
mod spatial_section;
mod summary;
mod train;

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use nalgebra::Vector3;
use spacebot_dyn::{FreeFloatingRobot, GeneralizedJacobian, RobotDescription, RobotState};
use spacebot_planner::kind::RobotKind;

#[derive(Parser)]
#[command(name = "cargo xtask", about = "spacebot: RL null-space obstacle avoidance for free-floating space robots")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Joint positions, end-effector, J_bm, J_f, N_f and the null vector of one configuration.
    Kinematics(KinematicsArgs),
    /// Run one scenario in closed loop; write the per-step CSV and a figure.
    Simulate(SimulateArgs),
    /// Run a policy over seeded test episodes next to the feasibility oracle.
    Evaluate(EvaluateArgs),
    /// Every policy on the same episodes of a family, with intervals and paired tests.
    Benchmark(benchmark::BenchmarkArgs),
    /// Train the null-space agent (curriculum or random-init), with checkpoints.
    Train(train::TrainArgs),
    /// Run E1-E5 and write the report with figures, CSVs and episodes.
    Reproduce(reproduce::ReproduceArgs),
    /// Combine trained models into a median ensemble directory (deployed as `model:DIR`).
    Ensemble(EnsembleArgs),
    /// Distil a model or an ensemble into one actor by DAgger (a model directory deployed as `model:DIR`).
    Distil(DistilArgs),
}

#[derive(clap::Args)]
struct DistilArgs {
    /// Replace the model that --out already holds (otherwise refused).
    #[arg(long)]
    force: bool,
    /// The teacher: a model or an ensemble directory.
    #[arg(long)]
    teacher: PathBuf,
    /// The student's model directory to write (`actor.*`, `distil.toml`, `distil.csv`).
    #[arg(long)]
    out: PathBuf,
    /// A `DistilConfig` TOML (absent keys take the defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Overrides the configuration's seed.
    #[arg(long)]
    seed: Option<u64>,
}

#[derive(clap::Args)]
struct EnsembleArgs {
    /// Replace the model that --out already holds (otherwise refused).
    #[arg(long)]
    force: bool,
    /// The ensemble directory to write.
    #[arg(long)]
    out: PathBuf,
    /// How the members were chosen, recorded in `ensemble.json`.
    #[arg(long, default_value = "")]
    note: String,
    /// Model directories (at least one; all with the same state, action and action repeat).
    #[arg(required = true)]
    members: Vec<PathBuf>,
}

#[derive(clap::Args)]
struct SimulateArgs {
    /// `paper-dynamic` or a scenario TOML file.
    #[arg(long, default_value = "paper-dynamic")]
    scenario: String,
    /// `none`, `gpm`, `gpm-fd`, `gpm-steepest`, `gpm-steepest-min`, `sweep`, `oracle-planner`,
    /// `clairvoyant`, `relaxed-clairvoyant`, `mpc`, `model:DIR` (a trained actor or an ensemble of
    /// them), any of them as `shield:NAME`, or the safety filters `cbf`, `cbf:NAME` and `priority`.
    #[arg(long, default_value = "none")]
    policy: String,
    /// Output folder.
    #[arg(long, default_value = "out/simulate")]
    out: PathBuf,
    /// The tube's radius `delta` in mm (SPEC section 11): how far the end-effector may leave its path;
    /// 0, the default, is the null-space regime. At most 50.
    #[arg(long = "tube-mm", default_value_t = 0.0, allow_hyphen_values = true)]
    tube_mm: f64,
    /// A spatial robot's URDF file (its settings from the TOML file beside it): runs `--scenario`, a
    /// spatial scenario file, on it (its `robot` replaced), with a policy that runs in space; the CSV
    /// of SPEC section 12 and a figure of three views over time and the clearances.
    #[arg(long)]
    robot: Option<PathBuf>,
}

#[derive(clap::Args)]
struct EvaluateArgs {
    /// `none`, `gpm`, `gpm-fd`, `gpm-steepest`, `gpm-steepest-min`, `sweep`, `oracle-planner`,
    /// `clairvoyant`, `relaxed-clairvoyant`, `mpc`, `model:DIR` (a trained actor or an ensemble of
    /// them), any of them as `shield:NAME`, or the safety filters `cbf`, `cbf:NAME` and `priority`.
    #[arg(long, default_value = "gpm")]
    policy: String,
    /// `free`, `near-start`, `moving` or `e5-family`.
    #[arg(long, default_value = "free")]
    distribution: String,
    /// Number of episodes.
    #[arg(long, default_value_t = 500)]
    episodes: usize,
    /// Seed of the episode generator.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Obstacles per episode.
    #[arg(long, default_value_t = 1)]
    obstacles: usize,
    /// Read the episodes from this episodes.json instead of generating them.
    #[arg(long)]
    episodes_file: Option<PathBuf>,
    /// Write the episodes (episodes.json) and the per-episode outcomes here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
    /// Threads (episodes run side by side, outcomes as on one; default: one per core). The step
    /// times are those of whichever thread ran the episode: use 1 for single-threaded latencies.
    #[arg(long)]
    threads: Option<usize>,
    /// The tube's radius `delta` in mm (SPEC section 11): how far the end-effector may leave its path;
    /// 0, the default, is the null-space regime. At most 50.
    #[arg(long = "tube-mm", default_value_t = 0.0, allow_hyphen_values = true)]
    tube_mm: f64,
    /// A spatial robot's URDF file (its settings from the TOML file beside it): its `free`,
    /// `near-start` or `moving` episodes (docs/decisions.md, "Spatial episodes") under the policies
    /// that run on it.
    #[arg(long)]
    robot: Option<PathBuf>,
}

#[derive(clap::Args)]
struct KinematicsArgs {
    /// A built-in parameter set (`paper`, `uniform-rod`) or a robot description TOML file.
    #[arg(long, default_value = "paper")]
    params: String,
    /// A spatial robot's URDF file (its settings from the TOML file beside it); replaces `--params`.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// With `--robot`: the end-effector link (default: the chain's last link).
    #[arg(long = "ee-link")]
    ee_link: Option<String>,
    /// Base pose: `x,y,theta_deg` (m, m, degrees) in the plane (default -0.2,0,0); with `--robot`,
    /// `x,y,z,roll_deg,pitch_deg,yaw_deg` with URDF's R = Rz(yaw) Ry(pitch) Rx(roll) (default all 0).
    #[arg(long, allow_hyphen_values = true)]
    base: Option<String>,
    /// Joint angles in degrees, comma separated (default 20,-130,140 in the plane; all 0 with `--robot`).
    #[arg(long = "q-deg", allow_hyphen_values = true)]
    q_deg: Option<String>,
    /// With `--robot`: a sphere obstacle `x,y,z` (m, the settings' radius) to draw; repeatable.
    #[arg(long, allow_hyphen_values = true)]
    obstacle: Vec<String>,
    /// With `--robot`: write three orthographic views of the configuration here (PNG or SVG).
    #[arg(long)]
    figure: Option<PathBuf>,
    /// Print JSON (SPEC sections 10 and 12) instead of text, on stdout alone.
    #[arg(long)]
    json: bool,
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Kinematics(args) => kinematics(&args),
        Command::Simulate(args) => simulate(&args),
        Command::Evaluate(args) => evaluate(&args),
        Command::Benchmark(args) => benchmark::benchmark(&args),
        Command::Train(args) => train::train(&args),
        Command::Reproduce(args) => reproduce::reproduce(&args),
        Command::Ensemble(args) => ensemble(&args),
        Command::Distil(args) => distil(&args),
    }
}

fn parse_list(text: &str, what: &str) -> Result<Vec<f64>> {
    text.split(',')
        .map(|s| {
            let v: f64 = s.trim().parse().with_context(|| format!("{what}: `{s}` is not a number"))?;
            if !v.is_finite() {
                bail!("{what}: `{s}` is not finite");
            }
            Ok(v)
        })
        .collect()
}

fn kinematics(args: &KinematicsArgs) -> Result<()> {
    if let Some(path) = &args.robot {
        return spatial_kinematics(args, path);
    }
    if args.figure.is_some() || !args.obstacle.is_empty() || args.ee_link.is_some() {
        bail!("--figure, --obstacle and --ee-link need a spatial robot (--robot FILE.urdf)");
    }
    let description =
        RobotDescription::builtin_or_file(&args.params).with_context(|| format!("loading `{}`", args.params))?;
    let robot = FreeFloatingRobot::new(description)?;
    let base = parse_list(args.base.as_deref().unwrap_or("-0.2,0,0"), "--base")?;
    if base.len() != 3 {
        bail!("--base takes 3 numbers x,y,theta_deg, got {}", base.len());
    }
    let q_deg = parse_list(args.q_deg.as_deref().unwrap_or("20,-130,140"), "--q-deg")?;
    if q_deg.len() != robot.joints() {
        bail!("--q-deg takes {} angles for this robot, got {}", robot.joints(), q_deg.len());
    }
    let state = RobotState::from_degrees(Vector3::new(base[0], base[1], base[2].to_radians()), &q_deg);
    robot.check_configuration(&state.q).context("--q-deg")?;
    let mut jac = GeneralizedJacobian::new(&robot);
    jac.update(&robot, &state)?;
    let frames = jac.frames();
    let rows = |m: &dyn Fn(usize, usize) -> f64, r: usize, c: usize| -> Vec<Vec<f64>> {
        (0..r).map(|i| (0..c).map(|j| m(i, j)).collect()).collect()
    };
    let n = robot.joints();
    let joints: Vec<[f64; 2]> = frames.joint_origin.iter().map(|p| [p.x, p.y]).collect();
    let j_bm = rows(&|i, j| jac.j_bm()[(i, j)], 3, n);
    let j_f = rows(&|i, j| jac.j_f()[(i, j)], 2, n);
    let n_f = rows(&|i, j| jac.null_projector()[(i, j)], n, n);
    let null_vector = jac.null_vector().ok().map(|v| v.iter().copied().collect::<Vec<f64>>());
    let ee = frames.end_effector;
    if args.json {
        let value = serde_json::json!({
            "joints": joints,
            "end_effector": [ee.x, ee.y],
            "J_bm": j_bm,
            "J_f": j_f,
            "N_f": n_f,
            "null_vector": null_vector,
        });
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    println!("robot: {} ({} joints)", robot.description().name, n);
    println!("base [m, m, rad]: [{:.6}, {:.6}, {:.6}]", state.base.x, state.base.y, state.base.z);
    for (i, p) in joints.iter().enumerate() {
        println!("joint {}: [{:.6}, {:.6}] m", i + 1, p[0], p[1]);
    }
    println!("end-effector: [{:.6}, {:.6}] m", ee.x, ee.y);
    print_matrix("J_bm (rows x_b, y_b, theta_b)", &j_bm, 12);
    print_matrix("J_f [m/rad]", &j_f, 12);
    print_matrix("N_f", &n_f, 12);
    let [s1, s2] = jac.singular_values();
    println!("singular values of J_f: {s1:.6}, {s2:.6} m/rad");
    print_null_vector(null_vector.as_deref(), jac.null_vector().err());
    Ok(())
}

/// A matrix of `kinematics`'s text output, a row a line, each number `width` wide.
fn print_matrix(name: &str, rows: &[Vec<f64>], width: usize) {
    println!("{name}:");
    for row in rows {
        println!("  [{}]", row.iter().map(|v| format!("{v:>width$.6}")).collect::<Vec<_>>().join(", "));
    }
}

/// The null vector of `kinematics`'s text output, or why there is none.
fn print_null_vector(vector: Option<&[f64]>, why: Option<spacebot_dyn::Error>) {
    match vector {
        Some(v) => println!("null vector: [{}]", v.iter().map(|x| format!("{x:.6}")).collect::<Vec<_>>().join(", ")),
        None => println!("null vector: undefined ({})", why.map(|e| e.to_string()).unwrap_or_default()),
    }
}

/// `kinematics --robot FILE.urdf`: SPEC section 12's fields, and the figure of the configuration.
fn spatial_kinematics(args: &KinematicsArgs, path: &std::path::Path) -> Result<()> {
    use spacebot_dyn::spatial::{SpatialJacobian, SpatialRobot, SpatialState};
    let robot = SpatialRobot::from_urdf(path, args.ee_link.as_deref())
        .with_context(|| format!("loading `{}`", path.display()))?;
    let n = robot.joints();
    let base = parse_list(args.base.as_deref().unwrap_or("0,0,0,0,0,0"), "--base")?;
    if base.len() != 6 {
        bail!("--base takes 6 numbers x,y,z,roll_deg,pitch_deg,yaw_deg for a spatial robot, got {}", base.len());
    }
    let zeros = vec!["0"; n].join(",");
    let q_deg = parse_list(args.q_deg.as_deref().unwrap_or(&zeros), "--q-deg")?;
    if q_deg.len() != n {
        bail!("--q-deg takes {n} angles for this robot, got {}", q_deg.len());
    }
    let state = SpatialState::from_degrees([base[0], base[1], base[2]], [base[3], base[4], base[5]], &q_deg);
    for j in 0..n {
        let (q, lo, hi) = (state.q[j], robot.q_min()[j], robot.q_max()[j]);
        if !(lo..=hi).contains(&q) {
            bail!(
                "--q-deg: joint {} (`{}`) at {} deg is outside its limits [{}, {}] deg",
                j + 1,
                robot.description().joints[j].name,
                q_deg[j],
                lo.to_degrees(),
                hi.to_degrees()
            );
        }
    }
    let mut jac = SpatialJacobian::new(&robot);
    jac.update(&robot, &state)?;
    let frames = jac.frames();
    let matrix = |m: &dyn Fn(usize, usize) -> f64, r: usize, c: usize| -> Vec<Vec<f64>> {
        (0..r).map(|i| (0..c).map(|j| m(i, j)).collect()).collect()
    };
    let joints: Vec<[f64; 3]> = frames.joint_origin.iter().map(|p| [p.x, p.y, p.z]).collect();
    let ee = frames.end_effector_position();
    let rotation = frames.end_effector.rotation.to_rotation_matrix();
    let rotation = matrix(&|i, j| rotation[(i, j)], 3, 3);
    let j_bm = matrix(&|i, j| jac.j_bm()[(i, j)], 6, n);
    let j_f = matrix(&|i, j| jac.j_f()[(i, j)], 6, n);
    let n_f = matrix(&|i, j| jac.null_projector()[(i, j)], n, n);
    let null_vector = jac.null_vector().ok().map(|v| v.iter().copied().collect::<Vec<f64>>());
    if let Some(figure) = &args.figure {
        let radius = robot.description().settings.obstacle_radius;
        let mut obstacles = Vec::new();
        for text in &args.obstacle {
            let c = parse_list(text, "--obstacle")?;
            if c.len() != 3 {
                bail!("--obstacle takes 3 numbers x,y,z (m), got {}", c.len());
            }
            obstacles.push((spacebot_dyn::math::Vec3::new(c[0], c[1], c[2]), radius));
        }
        spacebot_plot::spatial_views(&robot, frames, &obstacles, figure)?;
        if !args.json {
            println!("wrote {}", figure.display());
        }
    } else if !args.obstacle.is_empty() {
        bail!("--obstacle is drawn in the figure: give --figure FILE");
    }
    if args.json {
        let value = serde_json::json!({
            "joints": joints,
            "end_effector": [ee.x, ee.y, ee.z],
            "end_effector_rotation": rotation,
            "J_bm": j_bm,
            "J_f": j_f,
            "N_f": n_f,
            "null_vector": null_vector,
        });
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    let d = robot.description();
    println!("robot: {} ({n} joints, end-effector `{}`, reach {:.3} m)", d.name, d.end_effector_link, robot.reach());
    for (i, p) in joints.iter().enumerate() {
        println!("joint {} (`{}`): [{:.6}, {:.6}, {:.6}] m", i + 1, d.joints[i].name, p[0], p[1], p[2]);
    }
    println!("end-effector: [{:.6}, {:.6}, {:.6}] m", ee.x, ee.y, ee.z);
    print_matrix("end-effector rotation", &rotation, 10);
    print_matrix("J_bm (rows v_b, omega_b; world axes)", &j_bm, 10);
    print_matrix("J_f = J* (rows v_e [m/rad], omega_e [rad/rad])", &j_f, 10);
    print_matrix("N_f", &n_f, 10);
    let factorisation = jac.factorisation();
    let sigma = jac.singular_values()?.to_vec();
    println!(
        "singular values of diag(I, L I) J* (L = {:.3} m): {} m/rad ({factorisation:?} path)",
        robot.reach(),
        sigma.iter().map(|s| format!("{s:.6}")).collect::<Vec<_>>().join(", ")
    );
    print_null_vector(null_vector.as_deref(), jac.null_vector().err());
    Ok(())
}

/// The policy named on the command line (it reports its own decision period).
fn policy_by_name(name: &str, joints: usize) -> Result<Box<dyn spacebot_planner::NullSpacePolicy + Send>> {
    Ok(spacebot_bench::policies::by_name(name, joints)?)
}

fn ensemble(args: &EnsembleArgs) -> Result<()> {
    outdir::claim(&args.out, args.force, "ensemble")?;
    let mut provenance = std::collections::BTreeMap::from([
        ("rule".to_string(), "componentwise median of the members' deterministic actions".to_string()),
        ("revision".to_string(), train::git_revision()),
        ("sources".to_string(), args.members.iter().map(|m| m.display().to_string()).collect::<Vec<_>>().join(", ")),
    ]);
    if !args.note.is_empty() {
        provenance.insert("note".into(), args.note.clone());
    }
    let sources: Vec<&std::path::Path> = args.members.iter().map(PathBuf::as_path).collect();
    let info = spacebot_rl::EnsembleInfo::assemble(&args.out, &sources, provenance)
        .with_context(|| format!("assembling the ensemble in {}", args.out.display()))?;
    println!(
        "wrote {} with {} members; deploy it as --policy model:{}",
        args.out.display(),
        info.members.len(),
        args.out.display()
    );
    Ok(())
}

/// Refuses to write a model into `out` when it already holds one (a model or an ensemble).
fn distil(args: &DistilArgs) -> Result<()> {
    let mut config = match &args.config {
        Some(path) => spacebot_rl::DistilConfig::load(path)?,
        None => spacebot_rl::DistilConfig::default(),
    };
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    config.validate()?;
    spacebot_rl::ModelPolicy::load(&args.teacher)
        .with_context(|| format!("loading the teacher {}", args.teacher.display()))?;
    outdir::claim(&args.out, args.force, "distil")?;
    let provenance = std::collections::BTreeMap::from([("revision".to_string(), train::git_revision())]);
    println!(
        "distilling {} by DAgger: {} rounds of {} episodes, {} Adam steps each, seed {}",
        args.teacher.display(),
        config.rounds,
        config.episodes_per_round,
        config.gradient_steps,
        config.seed
    );
    println!("{}", spacebot_rl::RoundRow::CSV_HEADER);
    let done = spacebot_rl::distil(&args.teacher, &config, provenance, |row| println!("{}", row.csv_line()))
        .with_context(|| format!("distilling {}", args.teacher.display()))?;
    // The model with its record, written as one unit.
    let (toml, csv) = (config.to_toml()?, done.csv());
    done.model.save_with(&args.out, &[("distil.toml", toml.as_bytes()), ("distil.csv", csv.as_bytes())], None)?;
    println!("wrote {}; deploy it as --policy model:{}", args.out.display(), args.out.display());
    Ok(())
}

fn simulate(args: &SimulateArgs) -> Result<()> {
    let delta = spacebot_planner::relaxed::delta_from_mm(args.tube_mm)?;
    if let Some(robot) = &args.robot {
        return simulate_spatial(args, robot, delta);
    }
    let scenario = spacebot_planner::Scenario::builtin_or_file(&args.scenario)
        .with_context(|| format!("scenario `{}`", args.scenario))?;
    let scenario = if delta > 0.0 { scenario.with_delta(delta)? } else { scenario };
    let safe = scenario.geometry.safe_distance;
    let obstacles = scenario.obstacles.len();
    let mut sim = spacebot_planner::Simulator::new(scenario)?;
    let mut policy = policy_by_name(&args.policy, sim.robot().joints())?;
    outdir::writable(&args.out)?;
    let (summary, trace) = sim.run(policy.as_mut())?;
    let stem = format!("{}_{}", sim.scenario().name, policy_tag(&args.policy));
    let csv = args.out.join(format!("{stem}.csv"));
    trace.write_csv(&csv)?;
    let svg = args.out.join(format!("{stem}.svg"));
    spacebot_plot::run_figure(&trace, sim.robot(), obstacles, safe, &svg)?;
    let png = args.out.join(format!("{stem}.png"));
    spacebot_plot::run_figure(&trace, sim.robot(), obstacles, safe, &png)?;
    report_run(&sim.scenario().name, &args.policy, &summary, safe, delta);
    println!("wrote {}, {} and {}", csv.display(), png.display(), svg.display());
    Ok(())
}

/// `simulate --robot FILE.urdf`: the spatial scenario `--scenario` on that robot, through the one
/// simulator.
fn simulate_spatial(args: &SimulateArgs, robot: &std::path::Path, delta: f64) -> Result<()> {
    use spacebot_planner::kind::Spatial;
    if args.scenario == "paper-dynamic" {
        bail!(
            "--robot runs a spatial scenario file: give --scenario FILE.toml (for example \
             scenarios/spacebot7-moving.toml); `paper-dynamic` is the planar robot's"
        );
    }
    let scenario =
        spacebot_planner::Scenario::<Spatial>::load_toml_with_robot(&args.scenario, &robot.display().to_string())
            .with_context(|| format!("spatial scenario `{}` on {}", args.scenario, robot.display()))?;
    let scenario = if delta > 0.0 { scenario.with_delta(delta)? } else { scenario };
    let safe = scenario.geometry.safe_distance;
    let radii: Vec<f64> = scenario.obstacles.iter().map(|o| o.radius).collect();
    let mut sim = spacebot_planner::Simulator::new(scenario)?;
    let mut policy = spacebot_bench::policies::by_name_spatial(&args.policy, sim.robot().joints())?;
    outdir::writable(&args.out)?;
    let (summary, trace) = sim.run(policy.as_mut())?;
    let stem = format!("{}_{}", sim.scenario().name, policy_tag(&args.policy));
    let csv = args.out.join(format!("{stem}.csv"));
    trace.write_csv(&csv)?;
    let png = args.out.join(format!("{stem}.png"));
    spacebot_plot::spatial_run_figure(&trace, sim.robot(), &radii, safe, &png)?;
    let svg = args.out.join(format!("{stem}.svg"));
    spacebot_plot::spatial_run_figure(&trace, sim.robot(), &radii, safe, &svg)?;
    report_run(&sim.scenario().name, &args.policy, &summary, safe, delta);
    println!("largest base rotation {:.3e} rad", summary.attitude_change);
    println!("wrote {}, {} and {}", csv.display(), png.display(), svg.display());
    Ok(())
}

/// What `simulate` prints about a run.
fn report_run(scenario: &str, policy: &str, summary: &spacebot_planner::Outcome, safe: f64, delta: f64) {
    println!("scenario {scenario} with policy {policy}: {:?} after {} steps", summary.termination, summary.steps);
    match summary.first_breach {
        Some(t) => println!("first breach of d_s = {safe} m at {t:.1} s"),
        None => println!("no breach of d_s = {safe} m"),
    }
    match summary.collision {
        Some(c) => println!("first collision: component {} at {:.2} s", c.component, c.time),
        None => println!("no collision"),
    }
    println!(
        "minimum clearance {:.5} m, largest end-effector error {:.3e} m, {} limit steps",
        summary.min_clearance, summary.max_ee_error, summary.limit_steps
    );
    println!("median policy time per step {:.2} us", summary.policy_time_median * 1e6);
    if delta > 0.0 {
        println!(
            "tube {:.1} mm: largest deviation {:.3} mm, RMS {:.3} mm, {:.1} s off the path, {}; {}",
            delta * 1e3,
            summary.max_deviation * 1e3,
            summary.rms_deviation * 1e3,
            summary.time_off_path,
            match summary.success_time {
                Some(t) => format!("relaxed success at {t:.2} s"),
                None => "no relaxed success".into(),
            },
            match summary.tube_exit {
                Some(t) => format!("left the tube at {t:.2} s"),
                None => "inside the tube throughout".into(),
            }
        );
        let f = summary.filter;
        if f.periods > 0 {
            println!(
                "filter: {} periods, {} changed, {} slackened, {} failed",
                f.periods, f.interventions, f.slackened, f.failed
            );
        }
    }
}

/// A policy name as a file-name part: `model:models/curriculum` -> `model_models_curriculum`.
fn policy_tag(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect()
}

fn evaluate(args: &EvaluateArgs) -> Result<()> {
    use spacebot_bench::{Distribution, EpisodeSet};
    let delta = spacebot_planner::relaxed::delta_from_mm(args.tube_mm)?;
    if let Some(robot) = &args.robot {
        return evaluate_spatial(args, robot, delta);
    }
    let description = spacebot_dyn::ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(description.clone())?;
    let threads = threads_of(args.threads)?;
    // One copy of the policy per thread; each episode runs on one of them after a reset.
    let policies = (0..threads).map(|_| policy_by_name(&args.policy, robot.joints())).collect::<Result<Vec<_>>>()?;
    if let Some(out) = &args.out {
        outdir::writable(out)?;
    }
    let set = match &args.episodes_file {
        Some(path) => EpisodeSet::load(path)?,
        None => {
            let geometry = spacebot_geom::RobotGeometry::new(spacebot_geom::GeometryConfig::default())?;
            let distribution = Distribution::from_name(&args.distribution)?;
            spacebot_bench::generate(&robot, &geometry, distribution, args.episodes, args.obstacles, args.seed)?
        }
    };
    let held = policies[0].decision_period();
    let result = run_evaluation(args, &description, &set, policies, threads, delta)?;
    finish_evaluation(args, &set, &result, held, delta)
}

/// `--threads`, or one per core.
fn threads_of(threads: Option<usize>) -> Result<usize> {
    Ok(match threads {
        Some(0) => bail!("--threads must be at least 1"),
        Some(n) => n,
        None => spacebot_bench::default_threads(),
    })
}

/// The oracle's pass and the policies' runs over `set`, with a progress bar.
fn run_evaluation<K: RobotKind, P: spacebot_planner::NullSpacePolicy<K> + Send>(
    args: &EvaluateArgs,
    description: &K::Description,
    set: &spacebot_bench::EpisodeSet<K>,
    policies: Vec<P>,
    threads: usize,
    delta: f64,
) -> Result<spacebot_bench::Evaluation> {
    let bar = indicatif::ProgressBar::new(set.episodes.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let (successes, finished) = (AtomicUsize::new(0), AtomicUsize::new(0));
    let feasible = spacebot_bench::feasibility_threads(description, set, 600, threads)?;
    let result =
        spacebot_bench::evaluate_parallel_in(description, set, &feasible, policies, 600, delta, |_, outcome| {
            let s = successes.fetch_add(usize::from(outcome.success), Ordering::Relaxed) + usize::from(outcome.success);
            let done = finished.fetch_add(1, Ordering::Relaxed) + 1;
            bar.set_message(format!("{} {:.1}%", args.policy, 100.0 * s as f64 / done as f64));
            bar.inc(1);
        })?;
    bar.finish_and_clear();
    Ok(result)
}

/// `evaluate --robot FILE.urdf`: the spatial robot's static episodes under a spatial policy.
fn evaluate_spatial(args: &EvaluateArgs, robot: &std::path::Path, delta: f64) -> Result<()> {
    use spacebot_planner::kind::Spatial;
    let description = spacebot_dyn::spatial::urdf::load_urdf(robot, None)
        .with_context(|| format!("spatial robot {}", robot.display()))?;
    let model = spacebot_dyn::spatial::SpatialRobot::new(description.clone())?;
    let threads = threads_of(args.threads)?;
    let policies = (0..threads)
        .map(|_| spacebot_bench::policies::by_name_spatial(&args.policy, model.joints()))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    if let Some(out) = &args.out {
        outdir::writable(out)?;
    }
    let set = match &args.episodes_file {
        Some(path) => spacebot_bench::EpisodeSet::<Spatial>::read(path)?,
        None => {
            let geometry = spacebot_geom::spatial::SpatialGeometry::new(&model)?;
            let distribution = spacebot_bench::Distribution::from_name(&args.distribution)?;
            spacebot_planner::episodes::generate_for::<Spatial>(
                &model,
                &geometry,
                distribution,
                args.episodes,
                args.obstacles,
                args.seed,
            )?
        }
    };
    let result = run_evaluation(args, &description, &set, policies, threads, delta)?;
    finish_evaluation(args, &set, &result, 1, delta)
}

/// What `evaluate` writes and prints about a finished evaluation.
fn finish_evaluation<K: RobotKind>(
    args: &EvaluateArgs,
    set: &spacebot_bench::EpisodeSet<K>,
    result: &spacebot_bench::Evaluation,
    held: usize,
    delta: f64,
) -> Result<()> {
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
        set.save(&out.join("episodes.json"))?;
        let text = serde_json::to_string_pretty(&result)?;
        let path = out.join(format!("evaluation_{}.json", policy_tag(&args.policy)));
        spacebot_dyn::write_atomic(&path, text.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
        // With --json, stdout carries the JSON alone.
        if args.json {
            eprintln!("wrote {}", path.display());
        } else {
            println!("wrote {}", path.display());
        }
    }
    // The oracle decides no moving episode: no ceiling to report there (null in JSON).
    let moving = set.distribution.is_moving();
    let claimed = result.claimed_ceiling(set.distribution);
    let (ceiling, of_ceiling) = (claimed.map(|c| c.0), claimed.map(|c| c.1));
    if args.json {
        let value = serde_json::json!({
            "policy": result.policy, "distribution": set.distribution.name(), "seed": set.seed,
            "episodes": result.episodes, "success_rate": result.success_rate(), "oracle_ceiling": ceiling,
            "fraction_of_ceiling": of_ceiling, "successes": result.successes,
            "collisions": result.collisions, "timeouts": result.timeouts,
            "successes_beyond_oracle": result.successes_beyond_oracle, "step_us_median": result.step_us_median,
            "step_us_p99": result.step_us_p99, "delta_m": delta, "cleared": result.cleared,
            "tube_exits": result.tube_exits, "filter_periods": result.filter_periods,
            "slackened_periods": result.slackened_periods, "rejections": set.rejections,
        });
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    println!(
        "policy {} on {} episodes of `{}` (seed {})",
        result.policy,
        result.episodes,
        set.distribution.name(),
        set.seed
    );
    println!("success rate      {:.1}%", 100.0 * result.success_rate());
    match claimed {
        Some((ceiling, of_ceiling)) => {
            println!("oracle ceiling    {:.1}%", 100.0 * ceiling);
            println!("of the ceiling    {:.1}%", 100.0 * of_ceiling);
        }
        None => {
            println!("oracle ceiling    none: the oracle decides no moving episode (`clairvoyant` is the yardstick)")
        }
    }
    println!(
        "outcomes          {} success, {} collision, {} timeout",
        result.successes, result.collisions, result.timeouts
    );
    if !moving {
        let feasible: Vec<_> = result.outcomes.iter().filter(|o| o.feasible == Some(true)).collect();
        println!(
            "  of which feasible {} success, {} collision, {} timeout (of {})",
            feasible.iter().filter(|o| o.success).count(),
            feasible.iter().filter(|o| o.collision).count(),
            feasible.iter().filter(|o| !o.success && !o.collision).count(),
            feasible.len()
        );
        println!("beyond the oracle {} successes in episodes it calls infeasible", result.successes_beyond_oracle);
    }
    // A model that holds each decision for several control periods runs its networks once per hold;
    // the median over control periods then times the held periods, so say so.
    if held > 1 {
        println!(
            "median step time  {:.2} us to produce phi_dot (per control period; the model decides once every {held} periods)",
            result.step_us_median
        );
    } else {
        println!("median step time  {:.2} us to produce phi_dot", result.step_us_median);
    }
    if delta > 0.0 {
        let solved: Vec<_> = result.outcomes.iter().filter(|o| o.success).collect();
        let mean = |f: &dyn Fn(&spacebot_bench::EpisodeOutcome) -> f64| {
            if solved.is_empty() { 0.0 } else { solved.iter().map(|o| f(o)).sum::<f64>() / solved.len() as f64 }
        };
        println!(
            "tube {:.1} mm      {} cleared, {} left the tube; over the successes: max deviation {:.3} mm, RMS {:.3} mm (means)",
            delta * 1e3,
            result.cleared,
            result.tube_exits,
            mean(&|o| o.max_deviation) * 1e3,
            mean(&|o| o.rms_deviation) * 1e3
        );
        if result.filter_periods > 0 {
            println!(
                "filter            {} periods, {} slackened; step time 99th percentile {:.2} us",
                result.filter_periods, result.slackened_periods, result.step_us_p99
            );
        }
    }
    let r = set.rejections;
    println!(
        "generator rejections: {} self-intersecting configurations, obstacles: {} near the end-effector, {} colliding, {} with no link within d_s",
        r.self_intersection, r.near_end_effector, r.collision, r.no_link_within_safe_distance
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::policy_tag;

    #[test]
    fn policy_tags_are_single_file_name_parts() {
        assert_eq!(policy_tag("gpm-fd"), "gpm-fd");
        assert_eq!(policy_tag("model:models/curriculum"), "model_models_curriculum");
        assert!(!policy_tag("model:../a/b\\c").contains(['/', '\\', '.', ':']));
    }
}
