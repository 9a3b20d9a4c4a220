//! `cargo xtask train`: one training run of either strategy with a progress bar; Ctrl-C leaves a
//! resumable checkpoint.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};
use spacebot_planner::kind::{Planar, Spatial};
use spacebot_rl::{Checkpoint, Strategy, TrainConfig, TrainKind, Trainer};

/// Arguments of `cargo xtask train`.
#[derive(clap::Args)]
pub struct TrainArgs {
    /// `curriculum` (the paper's; the default unless --config names one) or `random-init`.
    #[arg(long)]
    strategy: Option<String>,
    /// Epochs (the paper: 600).
    #[arg(long)]
    epochs: Option<usize>,
    /// The state the policy sees: `paper` (Eq. (13), the default unless --config names one),
    /// `null-space-rates` (plus each clearance's rate along the null vector) or `null-space-margins`
    /// (the rates plus each clearance's margin to d_s).
    #[arg(long)]
    state: Option<String>,
    /// What an action means: `joint` (Eq. (7), the default unless --config names one) or `null-speed`
    /// (one speed along the null vector of J_f).
    #[arg(long)]
    action: Option<String>,
    /// Control periods each action is held for (the paper: 1, the default unless --config names one).
    #[arg(long)]
    action_repeat: Option<usize>,
    /// Seed of everything.
    #[arg(long)]
    seed: Option<u64>,
    /// Train on this spatial robot (a URDF file, its settings in the TOML file beside it) instead of
    /// the planar paper robot; the configuration's `robot` key says the same.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// A TrainConfig TOML file (missing keys take the paper's values).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder: checkpoint, actor, train.csv, config.toml.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run saved in this folder (its configuration wins; --epochs may extend it).
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Skip the oracle ceiling columns (faster; the columns stay empty).
    #[arg(long)]
    no_ceiling: bool,
    /// Replace the model or run that --out already holds (otherwise refused).
    #[arg(long)]
    force: bool,
}

impl TrainArgs {
    /// The options given beside --resume that disagree with the checkpoint's configuration.
    fn conflicts(&self, saved: &TrainConfig) -> Result<Vec<String>> {
        let mut out = Vec::new();
        let mut differs = |flag: &str, given: String, kept: String| {
            if given != kept {
                out.push(format!("{flag} {given} (the run has {kept})"));
            }
        };
        if let Some(name) = &self.strategy {
            differs("--strategy", Strategy::from_name(name)?.name().into(), saved.strategy.name().into());
        }
        if let Some(name) = &self.state {
            differs("--state", spacebot_rl::StateKind::from_name(name)?.name().into(), saved.state.name().into());
        }
        if let Some(name) = &self.action {
            differs("--action", spacebot_rl::ActionKind::from_name(name)?.name().into(), saved.action.name().into());
        }
        if let Some(k) = self.action_repeat {
            differs("--action-repeat", k.to_string(), saved.action_repeat.to_string());
        }
        if let Some(seed) = self.seed {
            differs("--seed", seed.to_string(), saved.seed.to_string());
        }
        if let Some(robot) = &self.robot {
            let kept = saved.robot.clone().unwrap_or_else(|| "the planar paper robot".into());
            differs("--robot", robot.display().to_string(), kept);
        }
        if let Some(path) = &self.config {
            let given = TrainConfig::load(path).with_context(|| format!("reading {}", path.display()))?;
            let given = TrainConfig { epochs: saved.epochs, ..given };
            if given != *saved {
                let (a, b) = (given.to_toml()?, saved.to_toml()?);
                let keys: Vec<&str> = a
                    .lines()
                    .filter(|l| !b.lines().any(|m| m == *l))
                    .filter_map(|l| l.split('=').next().map(str::trim))
                    .collect();
                out.push(format!("--config {} (differs in {})", path.display(), keys.join(", ")));
            }
        }
        Ok(out)
    }
}

/// The git revision of the working tree, `unknown` outside git.
pub fn git_revision() -> String {
    let out = std::process::Command::new("git").args(["describe", "--always", "--dirty", "--abbrev=12"]).output();
    match out {
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout).trim().to_string(),
        _ => "unknown".into(),
    }
}

pub fn train(args: &TrainArgs) -> Result<()> {
    match &args.resume {
        Some(dir) => {
            let spatial = Checkpoint::robot(dir).with_context(|| format!("resuming from {}", dir.display()))?.is_some();
            if spatial { resume::<Spatial>(args, dir) } else { resume::<Planar>(args, dir) }
        }
        None => {
            let mut config = match &args.config {
                Some(path) => TrainConfig::load(path).with_context(|| format!("reading {}", path.display()))?,
                None => TrainConfig::default(),
            };
            if let Some(name) = &args.strategy {
                config.strategy = Strategy::from_name(name)?;
            }
            if let Some(e) = args.epochs {
                config.epochs = e;
            }
            if let Some(name) = &args.state {
                config.state = spacebot_rl::StateKind::from_name(name)?;
            }
            if let Some(name) = &args.action {
                config.action = spacebot_rl::ActionKind::from_name(name)?;
            }
            if let Some(k) = args.action_repeat {
                config.action_repeat = k;
            }
            if let Some(s) = args.seed {
                config.seed = s;
            }
            if let Some(robot) = &args.robot {
                config.robot = Some(robot.display().to_string());
            }
            let out =
                args.out.clone().unwrap_or_else(|| PathBuf::from(format!("out/train/{}", config.strategy.name())));
            config.validate()?;
            if config.robot.is_some() {
                let trainer = Trainer::<Spatial>::new_for(config)?;
                crate::outdir::claim(&out, args.force, "train")?;
                run(args, trainer, out)
            } else {
                let trainer = Trainer::new(config)?;
                crate::outdir::claim(&out, args.force, "train")?;
                run(args, trainer, out)
            }
        }
    }
}

/// Continues the run in `dir` as a run of kind `K`.
fn resume<K: TrainKind>(args: &TrainArgs, dir: &std::path::Path) -> Result<()> {
    let mut t = Trainer::<K>::resume_for(dir).with_context(|| format!("resuming from {}", dir.display()))?;
    let conflicts = args.conflicts(t.config())?;
    if !conflicts.is_empty() {
        bail!(
            "--resume {} continues the run as it was configured; these options conflict with it: {}",
            dir.display(),
            conflicts.join("; ")
        );
    }
    if let Some(e) = args.epochs {
        let done = t.progress().epochs_done;
        if e < done.max(1) {
            bail!("--epochs {e} is below the {done} epochs the run has done (raise it to extend the run)");
        }
        t.set_epochs(e);
    }
    let out = args.out.clone().unwrap_or_else(|| dir.to_path_buf());
    let same = |a: &std::path::Path, b: &std::path::Path| {
        a.canonicalize().ok().zip(b.canonicalize().ok()).is_some_and(|(x, y)| x == y)
    };
    if same(&out, dir) {
        crate::outdir::writable(&out)?;
    } else {
        crate::outdir::claim(&out, args.force, "train")?;
    }
    run(args, t, out)
}

/// Drives `trainer` into `out` with the progress bar and the closing report.
fn run<K: TrainKind>(args: &TrainArgs, mut trainer: Trainer<K>, out: PathBuf) -> Result<()> {
    let revision = git_revision();
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = Arc::clone(&stop);
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed)).context("installing the Ctrl-C handler")?;
    }
    let config = trainer.config().clone();
    let bar = indicatif::ProgressBar::new(config.epochs as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] epoch {pos}/{len} {msg} (ETA {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_prefix(config.strategy.name());
    bar.set_position(trainer.progress().epochs_done as u64);
    println!(
        "training {} for {} epochs with the {} learner into {} (revision {revision})",
        config.describe(),
        config.epochs,
        trainer.learner().name(),
        out.display()
    );
    let driven =
        spacebot_bench::drive(&mut trainer, &out, &revision, !args.no_ceiling, &stop, |row, trainer, saved| {
            bar.set_position(row.epoch as u64);
            bar.set_message(format!(
                "test success {:.0}% (ceiling {}) return {:.1} alpha {:.3} steps {}",
                row.test_success * 100.0,
                row.test_ceiling.map(|c| format!("{:.0}%", c * 100.0)).unwrap_or_else(|| "-".into()),
                row.test_return_mean,
                row.alpha,
                row.env_steps
            ));
            if saved && bar.is_hidden() {
                // No terminal (a log file): one line per checkpoint instead of the bar.
                let p = trainer.progress();
                let guided = if config.guided() {
                    format!(" guide {} of {} corrected", p.guide_corrections, p.guide_queries)
                } else {
                    String::new()
                };
                println!(
                    "epoch {} test success {:.2} ceiling {} env steps {} wall {:.0} s{guided}",
                    row.epoch,
                    row.test_success,
                    row.test_ceiling.map(|c| format!("{c:.2}")).unwrap_or_else(|| "-".into()),
                    row.env_steps,
                    row.wall_s
                );
            }
        })?;
    if driven == spacebot_bench::Driven::Interrupted {
        bar.abandon();
        println!(
            "interrupted: checkpoint at epoch {} episode {} in {}; continue with `cargo xtask train --resume {}`",
            trainer.progress().epochs_done,
            trainer.progress().episode_in_epoch,
            out.display(),
            out.display()
        );
        return Ok(());
    }
    bar.finish();
    let rows = trainer.rows();
    let last: Vec<_> = rows.iter().rev().take(50).collect();
    let mean = |f: &dyn Fn(&spacebot_rl::EpochRow) -> Option<f64>| {
        let v: Vec<f64> = last.iter().filter_map(|r| f(r)).collect();
        if v.is_empty() { None } else { Some(v.iter().sum::<f64>() / v.len() as f64) }
    };
    let success = mean(&|r| Some(r.test_success));
    let ceiling = mean(&|r| r.test_ceiling);
    println!(
        "done: {} epochs, {} env steps, {} gradient steps, {:.0} s; last {} epochs: test success {:.3}, ceiling {}",
        trainer.progress().epochs_done,
        trainer.progress().env_steps,
        trainer.progress().gradient_steps,
        trainer.progress().wall_s,
        last.len(),
        success.unwrap_or(f64::NAN),
        ceiling.map(|c| format!("{c:.3} (ratio {:.3})", success.unwrap_or(0.0) / c)).unwrap_or_else(|| "-".into())
    );
    if let Some((best, _)) = trainer.best() {
        println!(
            "best on the fixed free set: {:.3} after epoch {} (actor in {})",
            best.success,
            best.epoch,
            out.join("best").display()
        );
    }
    let saved = spacebot_rl::io::resolve_saved(&out)?;
    println!(
        "model, checkpoint and train.csv in {} (the save {} that {}/CURRENT names; model:{} and --resume {} follow it)",
        saved.display(),
        saved.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        out.display(),
        out.display(),
        out.display()
    );
    Ok(())
}
