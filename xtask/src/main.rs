//! `cargo xtask`: the spacebot command line. Thin: every computation lives in the library crates.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use nalgebra::Vector3;
use spacebot_dyn::{FreeFloatingRobot, GeneralizedJacobian, RobotDescription, RobotState};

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
}

#[derive(clap::Args)]
struct KinematicsArgs {
    /// A built-in parameter set (`paper`, `uniform-rod`) or a robot description TOML file.
    #[arg(long, default_value = "paper")]
    params: String,
    /// Base pose `x,y,theta_deg` (m, m, degrees).
    #[arg(long, default_value = "-0.2,0,0", allow_hyphen_values = true)]
    base: String,
    /// Joint angles in degrees, comma separated.
    #[arg(long = "q-deg", default_value = "20,-130,140", allow_hyphen_values = true)]
    q_deg: String,
    /// Print JSON (SPEC section 10) instead of text.
    #[arg(long)]
    json: bool,
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Kinematics(args) => kinematics(&args),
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
    let description =
        RobotDescription::builtin_or_file(&args.params).with_context(|| format!("loading `{}`", args.params))?;
    let robot = FreeFloatingRobot::new(description)?;
    let base = parse_list(&args.base, "--base")?;
    if base.len() != 3 {
        bail!("--base takes 3 numbers x,y,theta_deg, got {}", base.len());
    }
    let q_deg = parse_list(&args.q_deg, "--q-deg")?;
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
    let print = |name: &str, m: &[Vec<f64>]| {
        println!("{name}:");
        for row in m {
            println!("  [{}]", row.iter().map(|v| format!("{v:>12.6}")).collect::<Vec<_>>().join(", "));
        }
    };
    print("J_bm (rows x_b, y_b, theta_b)", &j_bm);
    print("J_f [m/rad]", &j_f);
    print("N_f", &n_f);
    let [s1, s2] = jac.singular_values();
    println!("singular values of J_f: {s1:.6}, {s2:.6} m/rad");
    match null_vector {
        Some(v) => println!("null vector: [{}]", v.iter().map(|x| format!("{x:.6}")).collect::<Vec<_>>().join(", ")),
        None => {
            println!("null vector: undefined ({})", jac.null_vector().err().map(|e| e.to_string()).unwrap_or_default())
        }
    }
    Ok(())
}
