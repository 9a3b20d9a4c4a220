//! `cargo xtask reproduce`: E1-E5 of SPEC section 10, a report (markdown and JSON) with figures, the CSV
//! behind every curve and the episodes.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde_json::{Value, json};
use spacebot_bench::benchmark::Latency;
use spacebot_bench::experiments::{self, MassKind};
use spacebot_bench::{Distribution, Gpm, GpmConfig, OracleCeiling, OracleRelabel, Shield, shield};
use spacebot_planner::{Scenario, Simulator, ZeroPolicy};
use spacebot_rl::{EnsembleInfo, ModelPolicy, SacConfig, Strategy, TrainConfig, Trainer};

use crate::charts::{Series, bars, lines};
use crate::train::git_revision;

/// Arguments of `cargo xtask reproduce`.
#[derive(clap::Args)]
pub struct ReproduceArgs {
    /// Output folder.
    #[arg(long, default_value = "out/reproduce")]
    out: PathBuf,
    /// Seed of the test episodes (and of the training with --retrain).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Folder holding the trained strategies (`curriculum/`, `random-init/`: actor and train.csv) and,
    /// under `beyond/`, agents trained with options beyond the paper (each evaluated in E4 and E5 too).
    #[arg(long, default_value = "models")]
    models: PathBuf,
    /// The agent of E2-E5 (default: MODELS/curriculum).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Train both strategies first (into OUT/train) instead of using the committed models.
    #[arg(long)]
    retrain: bool,
    /// With --retrain: replace the agents an earlier --retrain left in OUT/train (otherwise refused).
    #[arg(long)]
    force: bool,
    /// Small counts and, with --retrain, a few small training epochs: a smoke run of every experiment.
    #[arg(long)]
    quick: bool,
}

/// Episode counts of a run.
struct Counts {
    e2: usize,
    /// `moving` episodes per obstacle count (issue 24's comparison, small here; the test family's
    /// table is committed under docs/results/).
    moving: usize,
    e3: usize,
    e4: usize,
    base_masses: Vec<f64>,
    payload_masses: Vec<f64>,
}

fn step(name: &str) -> Instant {
    println!("[reproduce] {name} ...");
    Instant::now()
}

fn done(started: Instant) {
    println!("[reproduce]   done in {:.1} s", started.elapsed().as_secs_f64());
}

/// Rows of a numeric CSV; empty or non-numeric fields are `None`.
type CsvRows = Vec<Vec<Option<f64>>>;

/// The header and rows of a CSV.
fn read_csv(path: &Path) -> Result<(Vec<String>, CsvRows)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap_or_default().split(',').map(str::to_string).collect();
    let rows =
        lines.filter(|l| !l.trim().is_empty()).map(|l| l.split(',').map(|v| v.parse::<f64>().ok()).collect()).collect();
    Ok((header, rows))
}

fn csv_column(header: &[String], rows: &CsvRows, name: &str) -> Result<Vec<Option<f64>>> {
    let k = header.iter().position(|h| h == name).with_context(|| format!("training CSV has no column {name}"))?;
    Ok(rows.iter().map(|r| r.get(k).copied().flatten()).collect())
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 }
}

/// One strategy's training curves.
struct Curves {
    epoch: Vec<f64>,
    success: Vec<f64>,
    ceiling: Vec<Option<f64>>,
    ret_mean: Vec<f64>,
    ret_min: Vec<f64>,
    ret_max: Vec<f64>,
    free: Vec<(f64, f64, Option<f64>)>,
    env_steps: f64,
    wall_s: f64,
}

fn curves(csv: &Path) -> Result<Curves> {
    let (h, rows) = read_csv(csv)?;
    let col = |n: &str| csv_column(&h, &rows, n);
    let req = |n: &str| -> Result<Vec<f64>> { Ok(col(n)?.into_iter().map(|v| v.unwrap_or(f64::NAN)).collect()) };
    let epoch = req("epoch")?;
    let free_s = col("free_success")?;
    let free_c = col("free_ceiling")?;
    let free = epoch.iter().zip(free_s.iter().zip(&free_c)).filter_map(|(e, (s, c))| s.map(|s| (*e, s, *c))).collect();
    Ok(Curves {
        success: req("test_success")?,
        ceiling: col("test_ceiling")?,
        ret_mean: req("test_return_mean")?,
        ret_min: req("test_return_min")?,
        ret_max: req("test_return_max")?,
        env_steps: req("env_steps")?.last().copied().unwrap_or(0.0),
        wall_s: req("wall_s")?.last().copied().unwrap_or(0.0),
        epoch,
        free,
    })
}

impl Curves {
    /// Mean test success and mean ceiling over the last `n` epochs.
    /// Mean test success over the last 50 epochs divided by their mean ceiling, when there is one.
    fn tail_ratio(&self) -> Option<f64> {
        match self.tail(50) {
            (s, Some(c)) if c > 0.0 => Some(s / c),
            _ => None,
        }
    }

    fn tail(&self, n: usize) -> (f64, Option<f64>) {
        let k = self.success.len().saturating_sub(n);
        let c: Vec<f64> = self.ceiling[k..].iter().filter_map(|c| *c).collect();
        (mean(&self.success[k..]), if c.is_empty() { None } else { Some(mean(&c)) })
    }

    /// The first epoch at which the 20-epoch moving mean of test success reaches 95% of its final value.
    fn convergence_epoch(&self) -> Option<f64> {
        let w = 20.min(self.success.len());
        if w == 0 {
            return None;
        }
        let moving: Vec<f64> = (w - 1..self.success.len()).map(|i| mean(&self.success[i + 1 - w..=i])).collect();
        let last = *moving.last()?;
        moving.iter().position(|m| *m >= 0.95 * last).map(|i| self.epoch[i + w - 1])
    }
}

/// `file` of the run or model `dir/name`: in its current save when it is a training run's folder.
fn run_file(dir: &Path, name: &str, file: &str) -> PathBuf {
    let run = if name == "." { dir.to_path_buf() } else { dir.join(name) };
    spacebot_rl::io::resolve_saved(&run).unwrap_or(run).join(file)
}

/// Trains both strategies side by side, one thread each (each learner is single-threaded).
fn retrain(out: &Path, seed: u64, quick: bool) -> Result<()> {
    let train_one = |strategy: Strategy| -> Result<()> {
        let mut config = TrainConfig { strategy, seed, ..TrainConfig::default() };
        if quick {
            config = TrainConfig {
                epochs: 3,
                episodes_per_epoch: 3,
                test_episodes: 3,
                max_steps: 60,
                free_eval_every: 3,
                free_eval_episodes: 4,
                sac: SacConfig { hidden: 32, batch_size: 32, ..SacConfig::default() },
                explore: spacebot_rl::ExploreConfig { warmup_steps: 100, ..Default::default() },
                ..config
            };
        }
        let started = step(&format!("training {} ({} epochs)", strategy.name(), config.epochs));
        let mut trainer = Trainer::new(config.clone())?;
        OracleRelabel::attach(&mut trainer);
        let mut oracle = OracleCeiling::new(config.max_steps);
        let stop = AtomicBool::new(false);
        while !trainer.finished() {
            trainer.run_epoch(Some(&mut oracle), &stop)?;
            let epoch = trainer.progress().epochs_done;
            if epoch.is_multiple_of(config.checkpoint_every.max(1)) || trainer.finished() {
                trainer.save(&out.join(strategy.name()), &git_revision())?;
                println!("[reproduce]   {} epoch {epoch}/{}", strategy.name(), config.epochs);
            }
        }
        println!("[reproduce]   {} done in {:.1} s", strategy.name(), started.elapsed().as_secs_f64());
        Ok(())
    };
    std::thread::scope(|scope| {
        let handles = [Strategy::Curriculum, Strategy::RandomInit].map(|s| scope.spawn(move || train_one(s)));
        handles.into_iter().try_for_each(|h| h.join().map_err(|_| anyhow::anyhow!("a training thread panicked"))?)
    })
}

/// An agent trained with options beyond the paper (`MODELS/beyond/<name>`).
struct BeyondAgent {
    name: String,
    dir: PathBuf,
    policy: ModelPolicy,
    /// What it was trained with, from its `config.toml` (or the model's provenance).
    options: String,
    /// Its training curves, when `train.csv` is there.
    curves: Option<Curves>,
    /// Whether it (or a member) learned from the feasibility oracle (`guide.fraction > 0`).
    guided: bool,
}

/// Whether the run in `dir` learned from the oracle (its `config.toml` has guidance on).
fn guided_run(dir: &Path) -> Result<bool> {
    let config = dir.join("config.toml");
    Ok(config.exists() && TrainConfig::load(&config).with_context(|| format!("reading {}", config.display()))?.guided())
}

/// The family of an agent: its name without a trailing `-seedN` (the seeds of one formulation).
fn family(name: &str) -> &str {
    match name.rsplit_once("-seed") {
        Some((base, n)) if !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => base,
        _ => name,
    }
}

/// Every agent under `dir`, single models and median ensembles (sorted by name; none when `dir` does
/// not exist).
fn beyond_agents(dir: &Path) -> Result<Vec<BeyondAgent>> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(Vec::new()) };
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("actor.json").exists() || EnsembleInfo::is_ensemble(p))
        .collect();
    dirs.sort();
    dirs.into_iter().map(load_agent).collect()
}

/// The agent in `d` (a model or an ensemble), named by its folder.
fn load_agent(d: PathBuf) -> Result<BeyondAgent> {
    let name = d.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let policy = ModelPolicy::load(&d).with_context(|| format!("loading {}", d.display()))?;
    let options = match policy.ensemble_info() {
        Some(ensemble) => {
            let members = ensemble
                .members
                .iter()
                .map(|m| {
                    let name = m.file_name().map_or_else(|| m.display().to_string(), |n| n.to_string_lossy().into());
                    Ok(format!("`{name}` ({})", training_options(&d.join(m), &policy)?))
                })
                .collect::<Result<Vec<_>>>()?;
            format!("the componentwise median of {} actors: {}", members.len(), members.join("; "))
        }
        None => training_options(&d, &policy)?,
    };
    let guided = match policy.ensemble_info() {
        Some(ensemble) => {
            ensemble.members.iter().map(|m| guided_run(&d.join(m))).collect::<Result<Vec<_>>>()?.contains(&true)
        }
        None => guided_run(&d)?,
    };
    let csv = d.join("train.csv");
    let curves = if csv.exists() { Some(curves(&csv)?) } else { None };
    Ok(BeyondAgent { name, dir: d, policy, options, curves, guided })
}

/// What the model in `dir` was trained with, from its `config.toml`, or for a distilled model its
/// `distil.toml` and teacher (else the model's interface).
fn training_options(dir: &Path, policy: &ModelPolicy) -> Result<String> {
    let distil = dir.join("distil.toml");
    if distil.exists() {
        let c = spacebot_rl::DistilConfig::load(&distil).with_context(|| format!("reading {}", distil.display()))?;
        let teacher = policy.info().provenance.get("distilled_from").map_or("?", String::as_str);
        return Ok(format!(
            "one actor distilled by DAgger from `{teacher}`: {} rounds of {} `free` episodes after the teacher's, \
             {} Adam steps each, seed {}, starting from {}",
            c.rounds,
            c.episodes_per_round,
            c.gradient_steps,
            c.seed,
            match c.init {
                spacebot_rl::StudentInit::FirstMember => "the first member's weights",
                spacebot_rl::StudentInit::Random => "fresh weights",
            },
        ));
    }
    let config = dir.join("config.toml");
    if !config.exists() {
        let info = policy.info();
        return Ok(format!("state `{}`, action `{}`", info.state.name(), info.action.name()));
    }
    let c = TrainConfig::load(&config).with_context(|| format!("reading {}", config.display()))?;
    Ok(format!(
        "{}, gamma {}, reward lambda_1 {} lambda_2 {} r_c {}",
        c.describe(),
        c.sac.gamma,
        c.reward.lambda_1,
        c.reward.lambda_2,
        c.reward.collision_penalty
    ) + &options_beyond_the_paper(&c))
}

/// The settings beyond `r_c` that differ from the paper's, each as `, what value` (empty when none does).
fn options_beyond_the_paper(c: &TrainConfig) -> String {
    let paper = TrainConfig::default();
    let (r, s, e) = (&c.reward, &c.sac, &c.explore);
    let named = [
        (r.success_reward != paper.reward.success_reward, format!("success reward {}", r.success_reward)),
        (r.links_only, "links only (the literal Eq. (15))".to_string()),
        (
            c.guided(),
            format!(
                "the oracle's guidance on {} of the decisions (weight {}, {} states per actor step)",
                c.guide.fraction, c.guide.weight, c.guide.batch
            ),
        ),
        (s.learning_rate != paper.sac.learning_rate, format!("learning rate {}", s.learning_rate)),
        (
            s.final_learning_rate.is_some(),
            format!("learning rate falling linearly to {} by the last epoch", s.final_learning_rate.unwrap_or(0.0)),
        ),
        (s.target_entropy != paper.sac.target_entropy, format!("target entropy {}", s.target_entropy)),
        (s.gradient_steps != paper.sac.gradient_steps, format!("{} gradient steps per step", s.gradient_steps)),
        (s.n_step != paper.sac.n_step, format!("{}-step targets", s.n_step)),
        (e.warmup_steps != paper.explore.warmup_steps, format!("{} warm-up steps", e.warmup_steps)),
        (e.epsilon != paper.explore.epsilon, format!("exploration epsilon {}", e.epsilon)),
        (e.hold != paper.explore.hold, format!("exploration actions held up to {} decisions", e.hold)),
        (
            c.learner != paper.learner,
            match c.learner {
                spacebot_rl::LearnerKind::DiscreteSac => "discrete SAC over the decisions -1, 0, +1".to_string(),
                _ => "the candle learner".to_string(),
            },
        ),
    ];
    named.into_iter().filter(|(on, _)| *on).map(|(_, text)| format!(", {text}")).collect()
}

/// The three quality rows of the goals table for one agent, labelled `labels`: the last-50 ratio of
/// test success to ceiling (>= 0.95), the fraction of the E4 `free` ceiling (>= 97%), and E5 (no
/// collision, minimum clearance >= `d_s` - 2 mm).
fn quality_goals(
    md: &mut String,
    labels: [String; 3],
    ratio: Option<f64>,
    fraction_of_ceiling: f64,
    e5: &spacebot_planner::Outcome,
    safe: f64,
) -> std::fmt::Result {
    let yes = |ok: bool| if ok { "yes" } else { "no" };
    let [ratio_label, fraction_label, e5_label] = labels;
    writeln!(
        md,
        "| {ratio_label} | {} | {} |",
        ratio.map(|r| format!("{r:.3}")).unwrap_or_else(|| "-".into()),
        yes(ratio.is_some_and(|r| r >= 0.95))
    )?;
    writeln!(md, "| {fraction_label} | {} | {} |", pct(fraction_of_ceiling), yes(fraction_of_ceiling >= 0.97))?;
    let ok = e5.collision.is_none() && e5.min_clearance >= safe - 0.002;
    writeln!(
        md,
        "| {e5_label} | {:.2} mm, {} | {} |",
        e5.min_clearance * 1000.0,
        if e5.collision.is_some() { "collision" } else { "no collision" },
        yes(ok)
    )
}

/// The relaxed agent of issue 37 under the models folder.
const RELAXED_AGENT: &str = "relaxed/filter-mix";

/// The classical baselines of the summary beyond GPM, by the names `--policy` takes.
const BASELINES: [&str; 7] = [
    "gpm-steepest",
    "gpm-steepest-min",
    "sweep",
    "oracle-planner",
    "shield:gpm",
    "shield:gpm-steepest",
    "shield:sweep",
];

/// What E4 evaluated for one distribution beyond the paper's comparison and the agents beyond the paper.
struct E4Extra {
    /// The paper formulation's agents, one per seed and strategy (as `paper`).
    seeds: Vec<spacebot_bench::Evaluation>,
    /// [`BASELINES`], in order.
    classical: Vec<spacebot_bench::Evaluation>,
    /// Every agent beyond the paper inside the safety shield (as `beyond`).
    shielded: Vec<spacebot_bench::Evaluation>,
}

/// The policy called `name` on `set`, one copy per core.
fn evaluate_named(
    description: &spacebot_dyn::RobotDescription,
    set: &spacebot_bench::EpisodeSet,
    feasible: &[bool],
    name: &str,
) -> Result<spacebot_bench::Evaluation> {
    let copies = (0..spacebot_bench::default_threads())
        .map(|_| spacebot_bench::policies::by_name(name, 3))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    Ok(spacebot_bench::evaluate_parallel(description, set, feasible, copies, experiments::EPISODE_STEPS, |_, _| {})?)
}

/// One group of methods as the summary reads it: their E4 evaluations (`free`, `near-start`), their
/// E5 runs and their latencies, one of each per method in the same order.
#[derive(Clone, Copy)]
struct Measured<'a> {
    e4: (&'a [spacebot_bench::Evaluation], &'a [spacebot_bench::Evaluation]),
    e5: &'a [experiments::DynamicRun],
    latency: &'a [Latency],
}

/// Everything the summary rows are made of.
struct SummaryInputs<'a> {
    free: &'a experiments::MethodComparison,
    near: &'a experiments::MethodComparison,
    gpm_e5: &'a experiments::DynamicRun,
    gpm_latency: Latency,
    paper: &'a [BeyondAgent],
    paper_measured: Measured<'a>,
    classical: Measured<'a>,
    beyond: &'a [BeyondAgent],
    beyond_measured: Measured<'a>,
    shielded: Measured<'a>,
}

/// The gradient updates that trained an agent (summed over an ensemble's members).
fn agent_updates(b: &BeyondAgent) -> Option<f64> {
    spacebot_bench::policies::training_updates(&format!("model:{}", b.dir.display())).map(|u| u as f64)
}

/// The summary's rows: the paper formulation per strategy (its seeds together), GPM and the classical
/// baselines, the agents beyond the paper (the seeds of a formulation together, single actors apart
/// from ensembles), then each of those inside the shield.
fn summary_methods<'a>(x: SummaryInputs<'a>) -> Vec<crate::summary::Method<'a>> {
    use crate::summary::Method;
    // Groups of agents by formulation (a name without its `-seedN`), in order of first appearance.
    let groups = |agents: &[BeyondAgent]| -> Vec<(String, Vec<usize>)> {
        let mut groups: Vec<(String, Vec<usize>)> = Vec::new();
        for (i, b) in agents.iter().enumerate() {
            let key = if b.policy.members() > 1 { b.name.clone() } else { family(&b.name).to_string() };
            match groups.iter_mut().find(|(k, _)| *k == key) {
                Some((_, v)) => v.push(i),
                None => groups.push((key, vec![i])),
            }
        }
        groups
    };
    let pick = |v: &'a [spacebot_bench::Evaluation], k: &[usize]| k.iter().map(|&i| &v[i]).collect::<Vec<_>>();
    let pick_e5 = |v: &'a [experiments::DynamicRun], k: &[usize]| k.iter().map(|&i| &v[i]).collect::<Vec<_>>();
    let seeds = |k: &[usize]| if k.len() == 1 { "1 seed".to_string() } else { format!("{} seeds", k.len()) };
    let mut rows = Vec::new();
    for (name, k) in groups(x.paper) {
        rows.push(Method {
            label: format!("paper formulation, {name} ({})", seeds(&k)),
            oracle: "no",
            free: pick(x.paper_measured.e4.0, &k),
            near: pick(x.paper_measured.e4.1, &k),
            e5: pick_e5(x.paper_measured.e5, &k),
            latency: x.paper_measured.latency[k[0]],
            updates: agent_updates(&x.paper[k[0]]),
        });
    }
    rows.push(Method {
        label: "GPM (log-barrier)".into(),
        oracle: "no",
        free: vec![&x.free.gpm],
        near: vec![&x.near.gpm],
        e5: vec![x.gpm_e5],
        latency: x.gpm_latency,
        updates: None,
    });
    let agent_rows = |m: Measured<'a>, prefix: &str| -> Vec<Method<'a>> {
        groups(x.beyond)
            .into_iter()
            .map(|(name, k)| {
                let first = &x.beyond[k[0]];
                let ensemble = first.policy.members() > 1;
                let what = if ensemble {
                    format!("median of {} actors", first.policy.members())
                } else {
                    format!("{}, single actors", seeds(&k))
                };
                Method {
                    label: format!("`{prefix}{name}` ({what})"),
                    oracle: match (first.guided, ensemble) {
                        (true, true) => "yes (members)",
                        (true, false) => "yes",
                        (false, _) => "no",
                    },
                    free: pick(m.e4.0, &k),
                    near: pick(m.e4.1, &k),
                    e5: pick_e5(m.e5, &k),
                    latency: m.latency[k[0]],
                    updates: agent_updates(first),
                }
            })
            .collect()
    };
    let classical_row = |i: usize| Method {
        label: format!("`{}`", BASELINES[i]),
        oracle: if BASELINES[i].ends_with("oracle-planner") { "is the oracle" } else { "no" },
        free: vec![&x.classical.e4.0[i]],
        near: vec![&x.classical.e4.1[i]],
        e5: vec![&x.classical.e5[i]],
        latency: x.classical.latency[i],
        updates: None,
    };
    let (plain, shielded): (Vec<usize>, Vec<usize>) =
        (0..BASELINES.len()).partition(|&i| !BASELINES[i].starts_with("shield:"));
    rows.extend(plain.into_iter().map(classical_row));
    rows.extend(agent_rows(x.beyond_measured, ""));
    rows.extend(shielded.into_iter().map(classical_row));
    rows.extend(agent_rows(x.shielded, "shield:"));
    rows
}

fn pct(x: f64) -> String {
    if x.is_finite() { format!("{:.1}%", 100.0 * x) } else { "-".into() }
}

pub fn reproduce(args: &ReproduceArgs) -> Result<()> {
    let total = Instant::now();
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let revision = git_revision();
    let models = if args.retrain {
        let dir = out.join("train");
        for strategy in [Strategy::Curriculum, Strategy::RandomInit] {
            crate::outdir::claim(&dir.join(strategy.name()), args.force, "reproduce --retrain")?;
        }
        retrain(&dir, args.seed, args.quick)?;
        dir
    } else {
        args.models.clone()
    };
    let model_dir = args.model.clone().unwrap_or_else(|| models.join("curriculum"));
    for need in [
        run_file(&model_dir, ".", "actor.json"),
        run_file(&models, "curriculum", "train.csv"),
        run_file(&models, "random-init", "train.csv"),
    ] {
        if !need.exists() {
            bail!("{} is missing: train the agents (`cargo xtask train`) or pass --retrain", need.display());
        }
    }
    let model_label = if args.retrain { "trained in this run".to_string() } else { model_dir.display().to_string() };
    let counts = if args.quick {
        Counts { e2: 4, moving: 3, e3: 4, e4: 12, base_masses: vec![100.0, 1000.0], payload_masses: vec![50.0, 500.0] }
    } else {
        Counts {
            e2: 100,
            moving: 40,
            e3: 100,
            e4: 500,
            base_masses: (1..=10).map(|k| 100.0 * k as f64).collect(),
            payload_masses: (1..=10).map(|k| 50.0 * k as f64).collect(),
        }
    };
    let model =
        spacebot_rl::ActorModel::load(&model_dir).with_context(|| format!("loading {}", model_dir.display()))?;
    let provenance: Vec<String> = model.info().provenance.iter().map(|(k, v)| format!("{k} {v}")).collect();
    let mut agent = ModelPolicy::new(&model, format!("model:{}", model_dir.display()));
    let mut beyond = if args.retrain { Vec::new() } else { beyond_agents(&models.join("beyond"))? };
    // The paper's formulation: both strategies' agents and, under MODELS/paper-seeds, more seeds of
    // each (`curriculum-seedN`, `random-init-seedN`).
    let mut paper = vec![load_agent(models.join("curriculum"))?, load_agent(models.join("random-init"))?];
    if !args.retrain {
        paper.extend(beyond_agents(&models.join("paper-seeds"))?);
    }
    let mut figures: Vec<(String, String)> = Vec::new();

    // E1: training curves.
    let started = step("E1 training curves");
    let cur = curves(&run_file(&models, "curriculum", "train.csv"))?;
    let rnd = curves(&run_file(&models, "random-init", "train.csv"))?;
    let band =
        |c: &Curves| c.epoch.iter().zip(c.ret_min.iter().zip(&c.ret_max)).map(|(e, (a, b))| (*e, *a, *b)).collect();
    let line = |c: &Curves, v: &[f64]| c.epoch.iter().copied().zip(v.iter().copied()).collect::<Vec<_>>();
    lines(
        &out.join("e1_returns.png"),
        "E1 (Fig. 10): test return per epoch, mean with min-max band",
        "epoch",
        "return",
        &[
            Series {
                name: "curriculum".into(),
                points: line(&cur, &cur.ret_mean),
                band: Some(band(&cur)),
                markers: false,
            },
            Series {
                name: "random-init".into(),
                points: line(&rnd, &rnd.ret_mean),
                band: Some(band(&rnd)),
                markers: false,
            },
        ],
        None,
    )?;
    // Success and ceiling as 10-epoch moving means (the raw rows are in the CSVs).
    let smooth = |epochs: &[f64], v: &[Option<f64>]| -> Vec<(f64, f64)> {
        (0..v.len())
            .filter_map(|i| {
                let window: Vec<f64> = v[i.saturating_sub(9)..=i].iter().filter_map(|x| *x).collect();
                (!window.is_empty()).then(|| (epochs[i], mean(&window)))
            })
            .collect()
    };
    let some = |v: &[f64]| v.iter().map(|x| Some(*x)).collect::<Vec<_>>();
    lines(
        &out.join("e1_success.png"),
        "E1: test success and its oracle ceiling (10-epoch means); dots: the fixed free set",
        "epoch",
        "rate",
        &[
            Series {
                name: "curriculum success".into(),
                points: smooth(&cur.epoch, &some(&cur.success)),
                band: None,
                markers: false,
            },
            Series {
                name: "random-init success".into(),
                points: smooth(&rnd.epoch, &some(&rnd.success)),
                band: None,
                markers: false,
            },
            Series {
                name: "curriculum ceiling".into(),
                points: smooth(&cur.epoch, &cur.ceiling),
                band: None,
                markers: false,
            },
            Series {
                name: "random-init ceiling".into(),
                points: smooth(&rnd.epoch, &rnd.ceiling),
                band: None,
                markers: false,
            },
            Series {
                name: "curriculum on free".into(),
                points: cur.free.iter().map(|f| (f.0, f.1)).collect(),
                band: None,
                markers: true,
            },
            Series {
                name: "random-init on free".into(),
                points: rnd.free.iter().map(|f| (f.0, f.1)).collect(),
                band: None,
                markers: true,
            },
        ],
        Some((0.0, 1.05)),
    )?;
    std::fs::copy(run_file(&models, "curriculum", "train.csv"), out.join("e1_curriculum.csv"))?;
    std::fs::copy(run_file(&models, "random-init", "train.csv"), out.join("e1_random_init.csv"))?;
    figures.push(("E1 returns".into(), "e1_returns.png".into()));
    figures.push(("E1 success".into(), "e1_success.png".into()));
    done(started);

    // E2: obstacle counts.
    let started = step("E2 obstacle counts 1, 2, 3, 5");
    let e2 = experiments::e2(&mut agent, &[1, 2, 3, 5], counts.e2, args.seed)?;
    let mut e2_csv = String::from("obstacles,episodes,success_rate,ceiling,fraction_of_ceiling\n");
    for (r, set) in &e2 {
        writeln!(e2_csv, "{},{},{},{},{}", r.obstacles, r.episodes, r.success_rate, r.ceiling, r.fraction_of_ceiling)?;
        set.save(&out.join(format!("episodes_e2_{}obstacles.json", r.obstacles)))?;
        // One episode per count with the robot fading in time.
        let e = &set.episodes[0];
        let centres: Vec<_> = e.discs().iter().map(|d| d.center).collect();
        let mut sim = Simulator::new(Scenario::hold(
            experiments::paper_robot(),
            e.state(),
            &centres,
            experiments::EPISODE_STEPS,
        ))?;
        let (_, trace) = sim.run(&mut agent)?;
        let name = format!("e2_episode_{}obstacles.png", r.obstacles);
        spacebot_plot::run_figure(
            &trace,
            sim.robot(),
            r.obstacles,
            sim.scenario().geometry.safe_distance,
            &out.join(&name),
        )?;
        figures.push((format!("E2 one episode with {} obstacles", r.obstacles), name));
    }
    spacebot_rl::io::write_atomic(&out.join("e2.csv"), e2_csv.as_bytes())?;
    let cats: Vec<String> = e2.iter().map(|(r, _)| format!("{} obstacles", r.obstacles)).collect();
    bars(
        &out.join("e2_success.png"),
        "E2 (Fig. 11): agent trained with 1 obstacle, tested with 1-5",
        "rate",
        &cats,
        &[
            ("agent success".into(), e2.iter().map(|(r, _)| r.success_rate).collect()),
            ("oracle ceiling".into(), e2.iter().map(|(r, _)| r.ceiling).collect()),
        ],
        (0.0, 1.05),
    )?;
    figures.push(("E2 success per obstacle count".into(), "e2_success.png".into()));
    done(started);

    // E3: mass groups.
    let started = step("E3 base and payload masses");
    let base = experiments::e3(&mut agent, MassKind::Base, &counts.base_masses, counts.e3, args.seed)?;
    let payload = experiments::e3(&mut agent, MassKind::Payload, &counts.payload_masses, counts.e3, args.seed)?;
    let mut e3_csv = String::from("kind,mass_kg,episodes,success_rate,return_mean,ceiling\n");
    for (kind, rows) in [("base", &base), ("payload", &payload)] {
        for r in rows.iter() {
            writeln!(e3_csv, "{kind},{},{},{},{},{}", r.mass_kg, r.episodes, r.success_rate, r.return_mean, r.ceiling)?;
        }
        let cats: Vec<String> = rows.iter().map(|r| format!("{:.0}", r.mass_kg)).collect();
        bars(
            &out.join(format!("e3_{kind}_success.png")),
            &format!("E3 (Fig. 12): success per {kind} mass [kg]"),
            "rate",
            &cats,
            &[
                ("agent success".into(), rows.iter().map(|r| r.success_rate).collect()),
                ("oracle ceiling".into(), rows.iter().map(|r| r.ceiling).collect()),
            ],
            (0.0, 1.05),
        )?;
        let lo = rows.iter().map(|r| r.return_mean).fold(0.0f64, f64::min) * 1.1 - 1.0;
        bars(
            &out.join(format!("e3_{kind}_return.png")),
            &format!("E3 (Fig. 12): mean return per {kind} mass [kg]"),
            "return",
            &cats,
            &[("mean return".into(), rows.iter().map(|r| r.return_mean).collect())],
            (lo, 0.0),
        )?;
        figures.push((format!("E3 success per {kind} mass"), format!("e3_{kind}_success.png")));
        figures.push((format!("E3 mean return per {kind} mass"), format!("e3_{kind}_return.png")));
    }
    spacebot_rl::io::write_atomic(&out.join("e3.csv"), e3_csv.as_bytes())?;
    done(started);

    // E4: RL vs GPM vs GPM-FD.
    let started = step("E4 RL vs GPM vs GPM-FD");
    let mut e4 = Vec::new();
    for d in [Distribution::Free, Distribution::NearStart] {
        let c = experiments::e4(&mut agent, d, counts.e4, args.seed)?;
        if d == Distribution::Free {
            c.set.save(&out.join("episodes.json"))?;
        } else {
            c.set.save(&out.join("episodes_near-start.json"))?;
        }
        let description = experiments::paper_robot();
        let extra = beyond
            .iter_mut()
            .map(|b| experiments::evaluate_copies(&description, &c.set, &c.feasible, &b.policy))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let seeds = paper
            .iter()
            .map(|b| experiments::evaluate_copies(&description, &c.set, &c.feasible, &b.policy))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let classical = BASELINES
            .iter()
            .map(|name| evaluate_named(&description, &c.set, &c.feasible, name))
            .collect::<Result<Vec<_>>>()?;
        let shielded = beyond
            .iter()
            .map(|b| {
                let shield = Shield::new(b.policy.clone(), shield::DEFAULT_FLOOR)?;
                experiments::evaluate_copies(&description, &c.set, &c.feasible, &shield)
            })
            .collect::<std::result::Result<Vec<_>, _>>()?;
        e4.push((d, c, extra, E4Extra { seeds, classical, shielded }));
    }
    let mut e4_csv =
        String::from("distribution,method,episodes,success_rate,oracle_ceiling,fraction_of_ceiling,step_us_median\n");
    for (d, c, extra, _) in &e4 {
        let named = beyond.iter().zip(extra).map(|(b, ev)| (format!("beyond:{}", b.name), ev));
        let methods = [("rl".to_string(), &c.rl), ("gpm".into(), &c.gpm), ("gpm_fd".into(), &c.gpm_fd)];
        for (m, ev) in methods.into_iter().chain(named) {
            writeln!(
                e4_csv,
                "{},{m},{},{},{},{},{}",
                d.name(),
                ev.episodes,
                ev.success_rate(),
                ev.ceiling(),
                ev.fraction_of_ceiling(),
                ev.step_us_median
            )?;
        }
    }
    spacebot_rl::io::write_atomic(&out.join("e4.csv"), e4_csv.as_bytes())?;
    done(started);

    // E5: the dynamic scenario.
    let started = step("E5 dynamic scenario: none, RL, GPM");
    let none = experiments::e5(&mut ZeroPolicy)?;
    let rl = experiments::e5(&mut agent)?;
    let gpm = experiments::e5(&mut Gpm::new(GpmConfig::default(), 3))?;
    let beyond_e5 =
        beyond.iter_mut().map(|b| experiments::e5(&mut b.policy)).collect::<std::result::Result<Vec<_>, _>>()?;
    let paper_e5 =
        paper.iter_mut().map(|b| experiments::e5(&mut b.policy)).collect::<std::result::Result<Vec<_>, _>>()?;
    let classical_e5 = BASELINES
        .iter()
        .map(|name| Ok(experiments::e5(spacebot_bench::policies::by_name(name, 3)?.as_mut())?))
        .collect::<Result<Vec<_>>>()?;
    let shielded_e5 = beyond
        .iter()
        .map(|b| Ok(experiments::e5(&mut Shield::new(b.policy.clone(), shield::DEFAULT_FLOOR)?)?))
        .collect::<Result<Vec<_>>>()?;
    let scenario = Scenario::paper_dynamic();
    let robot = spacebot_dyn::FreeFloatingRobot::new(scenario.robot.clone())?;
    let safe = scenario.geometry.safe_distance;
    for (tag, run) in [("none", &none), ("rl", &rl), ("gpm", &gpm)] {
        run.trace.write_csv(&out.join(format!("e5_trajectory_{tag}.csv")))?;
        let name = format!("e5_{tag}.png");
        spacebot_plot::run_figure(&run.trace, &robot, scenario.obstacles.len(), safe, &out.join(&name))?;
        figures.push((format!("E5 (Figs. 14-20) with policy {tag}"), name));
    }
    for (b, run) in beyond.iter().zip(&beyond_e5) {
        run.trace.write_csv(&out.join(format!("e5_trajectory_beyond_{}.csv", b.name)))?;
        let name = format!("e5_beyond_{}.png", b.name);
        spacebot_plot::run_figure(&run.trace, &robot, scenario.obstacles.len(), safe, &out.join(&name))?;
        figures.push((format!("E5 with the agent beyond the paper `{}`", b.name), name));
    }
    done(started);

    // Issue 24: moving obstacles, every method side by side on a few development episodes.
    let started = step("moving obstacles 1, 2, 3: classical, clairvoyant, RL");
    let description = experiments::paper_robot();
    let mut moving_policies: Vec<String> =
        ["none", "gpm", "gpm-steepest", "sweep", "clairvoyant"].map(String::from).to_vec();
    moving_policies.push(format!("model:{}", model_dir.display()));
    // One agent per formulation beyond the paper (its first seed).
    moving_policies
        .extend(beyond.iter().filter(|b| !b.name.contains("-seed")).map(|b| format!("model:{}", b.dir.display())));
    let moving = (1..=3)
        .map(|obstacles| {
            let config = spacebot_bench::BenchmarkConfig {
                distribution: Distribution::Moving,
                sets: 1,
                episodes_per_set: counts.moving,
                obstacles,
                latency_episodes: 1,
                ..spacebot_bench::BenchmarkConfig::default()
            };
            spacebot_bench::benchmark(&description, &config, &moving_policies, &[], |_| {})
        })
        .collect::<std::result::Result<Vec<_>, _>>()?;
    done(started);

    // Issues 35 and 37: the relaxed regime, the safety filters and the relaxed planners on a few
    // development episodes at 0 and 10 mm, and E5 under `cbf`.
    let started = step("relaxed regime: filters, planners and the relaxed agent at 0 and 10 mm; E5 under cbf");
    // The relaxed agent (issue 37), trained in a 10 mm tube inside the CBF filter, where the models
    // folder has it (a retrained folder does not).
    let relaxed_agent = models.join(RELAXED_AGENT);
    let relaxed_agent = relaxed_agent.join("actor.json").exists().then(|| format!("model:{}", relaxed_agent.display()));
    let mut tube_only: Vec<String> = ["mpc", "relaxed-clairvoyant"].map(String::from).to_vec();
    tube_only.extend(relaxed_agent.clone());
    let mut relaxed_policies: Vec<String> =
        ["cbf", "cbf:gpm-steepest", "priority", "gpm-steepest"].map(String::from).to_vec();
    relaxed_policies.extend(tube_only.iter().cloned());
    let mut relaxed = Vec::new();
    for (distribution, obstacles) in [(Distribution::Free, 1), (Distribution::NearStart, 1), (Distribution::Moving, 1)]
    {
        for tube_mm in [0.0, 10.0] {
            let config = spacebot_bench::BenchmarkConfig {
                distribution,
                sets: 1,
                episodes_per_set: counts.moving,
                obstacles,
                latency_episodes: 1,
                delta: tube_mm * 1e-3,
                ..spacebot_bench::BenchmarkConfig::default()
            };
            // The planners run in the tube only (at 0 mm they are the null-space search, in E4's tables),
            // and so does the agent trained in it.
            let run: Vec<String> = if tube_mm > 0.0 {
                relaxed_policies.clone()
            } else {
                relaxed_policies.iter().filter(|p| !tube_only.contains(p)).cloned().collect()
            };
            let report = spacebot_bench::benchmark(&description, &config, &run, &[], |_| {})?;
            relaxed.push((distribution, tube_mm, report));
        }
    }
    // E5 in a 10 mm tube under the policy `name`: its CSV and figure under `stem`.
    let mut e5_in_tube = |name: &str, stem: &str, title: String| -> Result<experiments::DynamicRun> {
        let run = experiments::e5_in(spacebot_bench::policies::by_name(name, 3)?.as_mut(), 0.01)?;
        run.trace.write_csv(&out.join(format!("e5_trajectory_{stem}_10mm.csv")))?;
        let figure = format!("e5_{stem}_10mm.png");
        spacebot_plot::run_figure(&run.trace, &robot, scenario.obstacles.len(), safe, &out.join(&figure))?;
        figures.push((title, figure));
        Ok(run)
    };
    let cbf_e5 = e5_in_tube("cbf", "cbf", "E5 under the CBF filter `cbf` in a 10 mm tube".into())?;
    let agent_e5 = match &relaxed_agent {
        Some(name) => Some((
            name,
            e5_in_tube(name, "relaxed_agent", format!("E5 under the relaxed agent `{name}` in a 10 mm tube"))?,
        )),
        None => None,
    };
    done(started);

    // Issue 38: the spatial arm through the same benchmark, and one spatial run's figure.
    let started = step("spatial arm: benchmark of spacebot7 and the moving-sphere run");
    let spatial = crate::spatial_section::run(out, &models, counts.moving)?;
    figures
        .push(("The spatial arm: the sphere crossing the elbow under `gpm-steepest`".into(), spatial.figure.0.clone()));
    done(started);

    let free = &e4[0].1;
    let near = &e4[1].1;
    let (free_beyond, near_beyond) = (&e4[0].2, &e4[1].2);
    let (free_extra, near_extra) = (&e4[0].3, &e4[1].3);

    // Decision latency of every method of the summary, on this thread.
    let started = step("latency of each method (one thread)");
    let timing = |policy: &mut dyn spacebot_planner::NullSpacePolicy| {
        spacebot_bench::benchmark::latency(
            &description,
            &free.set,
            policy,
            experiments::EPISODE_STEPS,
            experiments::TIMING_EPISODES,
            0.0,
        )
    };
    let paper_latency =
        paper.iter().map(|b| timing(&mut b.policy.clone())).collect::<std::result::Result<Vec<_>, _>>()?;
    let gpm_latency = timing(&mut Gpm::new(GpmConfig::default(), 3))?;
    let classical_latency = BASELINES
        .iter()
        .map(|name| Ok(timing(spacebot_bench::policies::by_name(name, 3)?.as_mut())?))
        .collect::<Result<Vec<_>>>()?;
    let beyond_latency =
        beyond.iter().map(|b| timing(&mut b.policy.clone())).collect::<std::result::Result<Vec<_>, _>>()?;
    let shielded_latency = beyond
        .iter()
        .map(|b| Ok(timing(&mut Shield::new(b.policy.clone(), shield::DEFAULT_FLOOR)?)?))
        .collect::<Result<Vec<_>>>()?;
    done(started);

    // Performance, measured in this run.
    let started = step("performance: SAC update rate, environment step");
    let sac_rate = {
        let mut sac = spacebot_rl::Sac::new(14, 3, SacConfig::default(), 0)?;
        let mut buffer = spacebot_rl::ReplayBuffer::new(14, 3, 2000);
        for i in 0..2000 {
            let x = i as f32 * 0.003;
            let o: Vec<f32> = (0..14).map(|k| (x + k as f32).sin()).collect();
            buffer.push(&o, &[x.sin(), x.cos(), 0.1], -x.sin(), &o, i % 40 == 0)?;
        }
        // The best of 5 batches: a shared machine's other load only ever slows a batch down.
        let n = if args.quick { 4 } else { 100 };
        let mut best = 0.0f64;
        for _ in 0..5 {
            let t = Instant::now();
            for _ in 0..n {
                sac.update(&buffer)?;
            }
            best = best.max(n as f64 / t.elapsed().as_secs_f64());
        }
        best
    };
    let env_step_us = {
        use spacebot_rl::Environment;
        let e = &free.set.episodes[0];
        let source = spacebot_rl::FixedEpisode::hold(e.state(), e.discs().iter().map(|d| d.center).collect());
        let mut env = spacebot_rl::NullSpaceEnv::new(spacebot_rl::EnvConfig::default(), source)?;
        let mut obs = vec![0.0; env.observation_len()];
        env.reset(0, &mut obs)?;
        let n = if args.quick { 200 } else { 5000 };
        let t = Instant::now();
        for _ in 0..n {
            let tr = env.step(&[0.3, -0.2, 0.1], &mut obs)?;
            if tr.terminated || tr.truncated {
                env.reset(0, &mut obs)?;
            }
        }
        t.elapsed().as_secs_f64() / n as f64 * 1e6
    };
    done(started);

    // The report.
    let (cur_s, cur_c) = cur.tail(50);
    let (rnd_s, rnd_c) = rnd.tail(50);
    let base_mean = mean(&base.iter().map(|r| r.success_rate).collect::<Vec<_>>());
    let payload_mean = mean(&payload.iter().map(|r| r.success_rate).collect::<Vec<_>>());
    let e3_return = mean(&base.iter().chain(payload.iter()).map(|r| r.return_mean).collect::<Vec<_>>());
    let ms = |us: f64| format!("{us:.2} us ({:.5} ms)", us / 1000.0);
    let opt = |c: Option<f64>| c.map(pct).unwrap_or_else(|| "-".into());
    let mut md = String::new();
    writeln!(md, "# spacebot reproduction report\n")?;
    writeln!(
        md,
        "Seed {}, revision `{revision}`, agent `{model_label}` ({}; training CSVs: `{}`, `{}`){}. Total time {{TOTAL}}.\n",
        args.seed,
        provenance.join(", "),
        run_file(&models, "curriculum", "train.csv").display(),
        run_file(&models, "random-init", "train.csv").display(),
        if args.quick { ", **quick run: small counts, numbers are not meaningful**" } else { "" }
    )?;
    let methods = summary_methods(SummaryInputs {
        free,
        near,
        gpm_e5: &gpm,
        gpm_latency,
        paper: &paper,
        paper_measured: Measured { e4: (&free_extra.seeds, &near_extra.seeds), e5: &paper_e5, latency: &paper_latency },
        classical: Measured {
            e4: (&free_extra.classical, &near_extra.classical),
            e5: &classical_e5,
            latency: &classical_latency,
        },
        beyond: &beyond,
        beyond_measured: Measured { e4: (free_beyond, near_beyond), e5: &beyond_e5, latency: &beyond_latency },
        shielded: Measured {
            e4: (&free_extra.shielded, &near_extra.shielded),
            e5: &shielded_e5,
            latency: &shielded_latency,
        },
    });
    crate::summary::write(&mut md, args.seed, &methods)?;
    writeln!(md, "## The paper's numbers and ours\n")?;
    writeln!(md, "| experiment | quantity | paper | ours | why they differ |")?;
    writeln!(md, "|---|---|---|---|---|")?;
    writeln!(
        md,
        "| E1 | curriculum test success, last 50 epochs | about 90% | {} (ceiling {}) | our episodes admit only obstacles some null motion can clear; the ceiling is the yardstick |",
        pct(cur_s),
        opt(cur_c)
    )?;
    writeln!(
        md,
        "| E1 | random-init test success, last 50 epochs | about 83% | {} (ceiling {}) | as above |",
        pct(rnd_s),
        opt(rnd_c)
    )?;
    writeln!(
        md,
        "| E1 | curriculum converges | after about 300 epochs | epoch {} (95% of the final 20-epoch mean) | definition of convergence ours |",
        cur.convergence_epoch().map(|e| format!("{e:.0}")).unwrap_or_else(|| "-".into())
    )?;
    for (r, _) in &e2 {
        writeln!(
            md,
            "| E2 | success with {} obstacles ({} episodes) | works | {} (ceiling {}, {} of it) | paper gives no number |",
            r.obstacles,
            r.episodes,
            pct(r.success_rate),
            pct(r.ceiling),
            pct(r.fraction_of_ceiling)
        )?;
    }
    writeln!(
        md,
        "| E3 | mean success over base-mass groups | 91.2% | {} | `free` episodes, our ceiling |",
        pct(base_mean)
    )?;
    writeln!(md, "| E3 | mean success over payload groups | 89.3% | {} | as above |", pct(payload_mean))?;
    writeln!(
        md,
        "| E3 | mean return | about -130 | {e3_return:.1} | episodes end at first clearance, reward as SPEC 5 |"
    )?;
    for (name, c) in [("free", free), ("near-start", near)] {
        writeln!(
            md,
            "| E4 | RL success, {name} ({} episodes) | 91.4% | {} (ceiling {}, {} of it) | the paper's distribution is unknown; SPEC 8 |",
            c.rl.episodes,
            pct(c.rl.success_rate()),
            pct(c.rl.ceiling()),
            pct(c.rl.fraction_of_ceiling())
        )?;
        writeln!(
            md,
            "| E4 | GPM / GPM-FD success, {name} | 91.4% | {} / {} | our GPM is the analytic log-barrier of decisions.md |",
            pct(c.gpm.success_rate()),
            pct(c.gpm_fd.success_rate())
        )?;
    }
    writeln!(
        md,
        "| E4 | time to produce phi_dot, RL vs GPM | 0.753 ms vs 2.367 ms | {} vs {} (GPM-FD {}) | Rust on one core vs the paper's Python; our GPM is analytic |",
        ms(free.rl.step_us_median),
        ms(free.gpm.step_us_median),
        ms(free.gpm_fd.step_us_median)
    )?;
    let t = |v: Option<f64>| v.map(|x| format!("{x:.1} s")).unwrap_or_else(|| "none".into());
    writeln!(
        md,
        "| E5 | no avoidance: first breach of d_s | 11.9 s | {} | durations calibrated (decisions.md) |",
        t(none.summary.first_breach)
    )?;
    writeln!(md, "| E5 | no avoidance: link 2 collides | 27.5 s | {} | as above |", t(none.link2_collision_s))?;
    writeln!(
        md,
        "| E5 | RL: minimum clearance (goal >= d_s - 2 mm = 18 mm), collision | kept at about d_s | {:.2} mm, {} | |",
        rl.summary.min_clearance * 1000.0,
        if rl.summary.collision.is_some() { "collision" } else { "no collision" }
    )?;
    writeln!(
        md,
        "| E5 | GPM: minimum clearance, collision | - | {:.2} mm, {} | |",
        gpm.summary.min_clearance * 1000.0,
        if gpm.summary.collision.is_some() { "collision" } else { "no collision" }
    )?;
    writeln!(
        md,
        "| E5 | end-effector error, RL / GPM | on its line | {:.2e} m / {:.2e} m | |\n",
        rl.summary.max_ee_error, gpm.summary.max_ee_error
    )?;
    writeln!(md, "## Goals of the project's issues\n")?;
    writeln!(md, "| goal | measured | met |")?;
    writeln!(md, "|---|---|---|")?;
    let yes = |ok: bool| if ok { "yes" } else { "no" };
    quality_goals(
        &mut md,
        [
            "curriculum: last-50 test success / last-50 ceiling >= 0.95".into(),
            "agent >= 97% of the oracle ceiling on the `free` episodes of E4".into(),
            "E5 with RL: no collision, minimum clearance >= d_s - 2 mm".into(),
        ],
        cur_c.map(|c| cur_s / c),
        free.rl.fraction_of_ceiling(),
        &rl.summary,
        safe,
    )?;
    // The same quality goals for every agent trained beyond the paper's formulation.
    for ((b, f), run) in beyond.iter().zip(free_beyond).zip(&beyond_e5) {
        quality_goals(
            &mut md,
            [
                format!("`{}`: last-50 test success / last-50 ceiling >= 0.95", b.name),
                format!("`{}`: >= 97% of the oracle ceiling on the `free` episodes of E4", b.name),
                format!("`{}`: E5 no collision, minimum clearance >= d_s - 2 mm", b.name),
            ],
            b.curves.as_ref().and_then(Curves::tail_ratio),
            f.fraction_of_ceiling(),
            &run.summary,
            safe,
        )?;
    }
    writeln!(md, "| SAC >= 280 updates/s on one thread | {sac_rate:.0} | {} |", yes(sac_rate >= 280.0))?;
    writeln!(
        md,
        "| RL policy step <= 5 us (median, E4 free) | {:.2} us | {} |",
        free.rl.step_us_median,
        yes(free.rl.step_us_median <= 5.0)
    )?;
    writeln!(md, "| default run <= 10 minutes | {{TOTAL}} | {{TOTAL_OK}} |\n")?;
    writeln!(md, "## E4 in full\n")?;
    writeln!(
        md,
        "| distribution | episodes | oracle ceiling | RL | GPM | GPM-FD | RL / ceiling | GPM / ceiling | both solve | RL step | GPM step | RL/GPM time |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|")?;
    for (name, c) in [("free", free), ("near-start", near)] {
        writeln!(
            md,
            "| {name} | {} | {} | {} | {} | {} | {} | {} | {} | {:.2} us | {:.2} us | {:.1} |",
            c.rl.episodes,
            pct(c.rl.ceiling()),
            pct(c.rl.success_rate()),
            pct(c.gpm.success_rate()),
            pct(c.gpm_fd.success_rate()),
            pct(c.rl.fraction_of_ceiling()),
            pct(c.gpm.fraction_of_ceiling()),
            c.both_succeeded,
            c.rl.step_us_median,
            c.gpm.step_us_median,
            c.rl.step_us_median / c.gpm.step_us_median.max(1e-12)
        )?;
    }
    if !beyond.is_empty() {
        writeln!(md, "\n## Beyond the paper\n")?;
        writeln!(
            md,
            "Agents trained with options the paper does not have (docs/decisions.md), on the same E4 episodes \
             and oracle verdicts and the same E5 scenario as the paper's agents.\n"
        )?;
        writeln!(
            md,
            "| agent | trained with | E4 free: success (of ceiling) | E4 near-start: success (of ceiling) | E5: min clearance, collision | last-50 test success / ceiling |"
        )?;
        writeln!(md, "|---|---|---|---|---|---|")?;
        for (((b, f), n), run) in beyond.iter().zip(free_beyond).zip(near_beyond).zip(&beyond_e5) {
            let tail = b.curves.as_ref().map(|c| c.tail(50));
            writeln!(
                md,
                "| `{}` | {} | {} ({}) | {} ({}) | {:.2} mm, {} | {} |",
                b.dir.display(),
                b.options,
                pct(f.success_rate()),
                pct(f.fraction_of_ceiling()),
                pct(n.success_rate()),
                pct(n.fraction_of_ceiling()),
                run.summary.min_clearance * 1000.0,
                if run.summary.collision.is_some() { "collision" } else { "no collision" },
                match tail {
                    Some((s, Some(c))) => format!("{} / {} = {:.3}", pct(s), pct(c), s / c),
                    _ => "-".into(),
                }
            )?;
        }
    }
    writeln!(
        md,
        "\n## Moving obstacles (issue 24; development family, {} `moving` episodes per count)\n",
        counts.moving
    )?;
    writeln!(
        md,
        "The end-effector on a line, 1-3 obstacles crossing the arm at constant speed (docs/decisions.md, \
         \"The moving distribution\"); success when nothing collides until the line ends, with its 95% Wilson \
         interval. The oracle decides no moving episode; `clairvoyant` (it knows the obstacles' future) is the \
         yardstick. Few episodes here: the test family's table, 1,000 episodes per count with seeds and \
         intervals, is docs/results/moving.md.\n"
    )?;
    writeln!(md, "| method | 1 obstacle | 2 obstacles | 3 obstacles |\n|---|---|---|---|")?;
    for (k, name) in moving_policies.iter().enumerate() {
        let cells: Vec<String> = moving
            .iter()
            .map(|r| {
                let i = &r.policies[k].success_rate;
                format!("{} ({}-{})", pct(i.estimate), pct(i.lo), pct(i.hi))
            })
            .collect();
        writeln!(md, "| `{name}` | {} |", cells.join(" | "))?;
    }
    writeln!(
        md,
        "\n## The relaxed regime (issues 35 and 37; development family, {} episodes per distribution)\n",
        counts.moving
    )?;
    writeln!(
        md,
        "The end-effector may leave its path within a tube of radius delta (SPEC section 11). Relaxed success: \
         nothing collides, the deviation stays within the tube, and the end-effector comes back within 1 mm \
         (a held one once every clearance exceeds d_s; a moving one within 5 s of the line's end), with its 95% \
         Wilson interval; collisions in brackets. At 0 mm it is the null-space regime's success. `mpc` replans \
         every period from the present; `relaxed-clairvoyant` knows the future (docs/decisions.md, \"The relaxed \
         planners\"). The filters' test \
         family's tables, 2,000 static and 1,000 moving episodes per tube at 0, 2, 5, 10 and 20 mm: \
         docs/results/relaxed.md.\n"
    )?;
    let header: Vec<String> = relaxed.iter().map(|(d, mm, _)| format!("{} {mm} mm", d.name())).collect();
    writeln!(md, "| method | {} |\n|---|{}", header.join(" | "), "---|".repeat(header.len()))?;
    for name in &relaxed_policies {
        let cells: Vec<String> =
            relaxed.iter().map(|(_, _, r)| crate::spatial_section::success_cell(r, name, &pct)).collect();
        writeln!(md, "| `{name}` | {} |", cells.join(" | "))?;
    }
    writeln!(
        md,
        "\nE5 under `cbf` in a 10 mm tube: {}, smallest clearance {:.2} mm (the filter's floor d_min = 2 mm), \
         largest deviation from the line {:.3} mm.\n",
        if cbf_e5.summary.collision.is_some() { "collides" } else { "no collision" },
        cbf_e5.summary.min_clearance * 1e3,
        cbf_e5.summary.max_deviation * 1e3
    )?;
    match &agent_e5 {
        Some((name, run)) => writeln!(
            md,
            "E5 under the relaxed agent `{name}` (inside the filter it trained in) in a 10 mm tube: {}, \
             smallest clearance {:.2} mm, largest deviation from the line {:.3} mm, {}.\n",
            if run.summary.collision.is_some() { "collides" } else { "no collision" },
            run.summary.min_clearance * 1e3,
            run.summary.max_deviation * 1e3,
            match run.summary.success_time {
                Some(t) => format!("relaxed success at {t:.2} s"),
                None => "no relaxed success".into(),
            }
        )?,
        None => writeln!(md, "The relaxed agent (`{RELAXED_AGENT}`) is not in the models folder: not run.\n")?,
    }
    spatial.markdown(&mut md, pct)?;
    writeln!(md, "\n## Training (E1)\n")?;
    writeln!(md, "| strategy | epochs | env steps | wall time | last-50 success | last-50 ceiling | ratio |")?;
    writeln!(md, "|---|---|---|---|---|---|---|")?;
    for (name, c, s, ceil) in [("curriculum", &cur, cur_s, cur_c), ("random-init", &rnd, rnd_s, rnd_c)] {
        writeln!(
            md,
            "| {name} | {} | {:.0} | {:.0} s | {} | {} | {} |",
            c.epoch.len(),
            c.env_steps,
            c.wall_s,
            pct(s),
            opt(ceil),
            ceil.map(|x| format!("{:.3}", s / x)).unwrap_or_else(|| "-".into())
        )?;
    }
    writeln!(md, "\n## Performance (this machine, one thread)\n")?;
    writeln!(md, "| what | measured |")?;
    writeln!(md, "|---|---|")?;
    writeln!(
        md,
        "| SAC gradient steps per second (paper networks, batch 100), in this run (best of 5 batches of 100) | {sac_rate:.0} |"
    )?;
    writeln!(md, "| RL environment step (physics, collision checks, p_i, reward), mean | {env_step_us:.1} us |")?;
    writeln!(md, "| RL policy step (median, E4 free) | {:.2} us |", free.rl.step_us_median)?;
    writeln!(
        md,
        "| GPM / GPM-FD step (median, E4 free) | {:.2} us / {:.2} us |",
        free.gpm.step_us_median, free.gpm_fd.step_us_median
    )?;
    writeln!(md, "| criterion benchmarks | see README.md's performance table (`cargo bench`) |\n")?;
    writeln!(md, "## Figures\n")?;
    for (caption, file) in &figures {
        writeln!(md, "### {caption}\n\n![{caption}]({file})\n")?;
    }

    let eval_json = |ev: &spacebot_bench::Evaluation| json!({"success_rate": ev.success_rate(), "step_us_median": ev.step_us_median});
    let e4_json = |c: &experiments::MethodComparison| {
        json!({
            "episodes": c.rl.episodes,
            "oracle_feasible": c.rl.ceiling(),
            "rl": eval_json(&c.rl),
            "gpm": eval_json(&c.gpm),
            "gpm_fd": eval_json(&c.gpm_fd),
            "both_succeeded": c.both_succeeded,
        })
    };
    let e1_json = |c: &Curves| {
        json!({
            "epochs": c.epoch.len(),
            "success": c.success,
            "return_mean": c.ret_mean,
            "return_min": c.ret_min,
            "return_max": c.ret_max,
            "ceiling": c.ceiling,
        })
    };
    let mass_json = |rows: &[experiments::MassGroupResult]| -> Vec<Value> {
        rows.iter()
            .map(|r| json!({"mass_kg": r.mass_kg, "episodes": r.episodes, "success_rate": r.success_rate, "return_mean": r.return_mean, "ceiling": r.ceiling}))
            .collect()
    };
    let e5_json = |r: &experiments::DynamicRun| {
        json!({
            "first_breach_s": r.summary.first_breach,
            "collision_s": r.summary.collision.as_ref().map(|c| c.time),
            "min_clearance_m": r.summary.min_clearance,
            "max_ee_error_m": r.summary.max_ee_error,
        })
    };
    let report = json!({
        "schema": 1,
        "git_rev": revision,
        "seed": args.seed,
        "quick": args.quick,
        "model": model_label,
        "e1": {"curriculum": e1_json(&cur), "random_init": e1_json(&rnd)},
        "e2": e2.iter().map(|(r, _)| json!({"obstacles": r.obstacles, "episodes": r.episodes, "success_rate": r.success_rate, "ceiling": r.ceiling})).collect::<Vec<_>>(),
        "e3": {"base_mass": mass_json(&base), "payload_mass": mass_json(&payload)},
        "e4": {"free": e4_json(free), "near-start": e4_json(near)},
        "e5": {"no_avoidance": e5_json(&none), "rl": e5_json(&rl), "gpm": e5_json(&gpm)},
        "moving": moving.iter().map(|r| json!({
            "obstacles": r.obstacles,
            "episodes": r.episodes,
            "success_rate": r.policies.iter().map(|p| (p.policy.clone(), json!(p.success_rate))).collect::<serde_json::Map<_, _>>(),
        })).collect::<Vec<_>>(),
        "relaxed": relaxed.iter().map(|(d, mm, r)| json!({
            "distribution": d.name(),
            "tube_mm": mm,
            "episodes": r.episodes,
            "success_rate": r.policies.iter().map(|p| (p.policy.clone(), json!(p.success_rate))).collect::<serde_json::Map<_, _>>(),
            "collisions": r.policies.iter().map(|p| (p.policy.clone(), json!(p.collisions))).collect::<serde_json::Map<_, _>>(),
        })).collect::<Vec<_>>(),
        "spatial": spatial.json(),
        "e5_cbf_10mm": {"collision": cbf_e5.summary.collision.is_some(), "min_clearance_m": cbf_e5.summary.min_clearance, "max_deviation_m": cbf_e5.summary.max_deviation},
        "beyond": beyond.iter().zip(free_beyond).zip(near_beyond).zip(&beyond_e5).map(|(((b, f), n), run)| json!({
            "name": b.name,
            "dir": b.dir.display().to_string(),
            "options": b.options,
            "e4": {"free": eval_json(f), "near-start": eval_json(n)},
            "e5": e5_json(run),
        })).collect::<Vec<_>>(),
        "performance": {"sac_updates_per_s": sac_rate, "env_step_us": env_step_us},
        "total_s": total.elapsed().as_secs_f64(),
    });
    let seconds = total.elapsed().as_secs_f64();
    let md = md.replace("{TOTAL}", &format!("{seconds:.0} s")).replace(
        "{TOTAL_OK}",
        if args.quick {
            "(quick run)"
        } else if seconds <= 600.0 {
            "yes"
        } else {
            "no"
        },
    );
    spacebot_rl::io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    spacebot_rl::io::write_atomic(&out.join("report.json"), serde_json::to_string_pretty(&report)?.as_bytes())?;
    println!("[reproduce] report: {} ({:.0} s)", out.join("report.md").display(), total.elapsed().as_secs_f64());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_beyond_section_lists_single_agents_distilled_actors_and_ensembles() {
        let root = std::env::temp_dir().join(format!("spacebot-beyond-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let interface = spacebot_rl::Interface {
            joints: 3,
            state: spacebot_rl::StateKind::NullSpaceMargins,
            action: spacebot_rl::ActionKind::NullSpeed,
            action_repeat: 5,
        };
        let sources: Vec<PathBuf> = (0..2).map(|k| root.join(format!("src/run{k}"))).collect();
        for (seed, dir) in sources.iter().enumerate() {
            let sac = spacebot_rl::Sac::new(interface.obs_dim(), 1, SacConfig::default(), seed as u64).unwrap();
            let scale = spacebot_rl::observation_scale(3, 0.1745, 0.1, interface.state);
            let model = spacebot_rl::ActorModel::new(sac.actor().clone(), interface, scale, 0.1745, Default::default())
                .unwrap();
            model.save(dir).unwrap();
            std::fs::write(
                dir.join("config.toml"),
                format!(
                    "version = 2\nstrategy = \"random-init\"\nseed = {}\n[guide]\nfraction = {}\n[reward]\nsuccess_reward = {}.0\n",
                    seed + 4,
                    0.05 * seed as f64,
                    100 * seed
                ),
            )
            .unwrap();
        }
        let beyond = root.join("beyond");
        spacebot_rl::ActorModel::load(&sources[0]).unwrap().save(&beyond.join("single")).unwrap();
        let refs: Vec<&Path> = sources.iter().map(PathBuf::as_path).collect();
        EnsembleInfo::assemble(&beyond.join("vote"), &refs, Default::default()).unwrap();
        std::fs::create_dir_all(beyond.join("empty")).unwrap();
        let distilled = beyond.join("student");
        let mut provenance = std::collections::BTreeMap::new();
        provenance.insert("distilled_from".to_string(), "models/beyond/vote".to_string());
        let student = spacebot_rl::ActorModel::load(&sources[1]).unwrap();
        let info = student.info();
        spacebot_rl::ActorModel::new(
            student.mlp().clone(),
            info.interface(),
            info.observation_scale.clone(),
            info.phi_max,
            provenance,
        )
        .unwrap()
        .save(&distilled)
        .unwrap();
        let config = spacebot_rl::DistilConfig { rounds: 3, ..Default::default() };
        std::fs::write(distilled.join("distil.toml"), config.to_toml().unwrap()).unwrap();
        let agents = beyond_agents(&beyond).unwrap();
        let names: Vec<_> = agents.iter().map(|a| a.name.as_str()).collect();
        assert_eq!(names, ["single", "student", "vote"], "a folder with neither file is not an agent");
        let options = &agents[1].options;
        assert!(options.starts_with("one actor distilled by DAgger from `models/beyond/vote`: 3 rounds"), "{options}");
        let agents = [&agents[0], &agents[2]];
        assert_eq!((agents[0].policy.members(), agents[1].policy.members()), (1, 2));
        let options = &agents[1].options;
        assert!(options.starts_with("the componentwise median of 2 actors"), "{options}");
        assert!(
            options.contains("`run0` (random-init, seed 4") && options.contains("`run1` (random-init, seed 5"),
            "{options}"
        );
        // A setting beyond the paper's reward is named for the member that has it, and only there.
        assert_eq!(options.matches("success reward 100").count(), 1, "{options}");
        assert_eq!(options.matches("the oracle's guidance on 0.05 of the decisions").count(), 1, "{options}");
        assert!(agents[1].curves.is_none());
        let _ = std::fs::remove_dir_all(&root);
    }
}
