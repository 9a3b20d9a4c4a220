//! Issue 37's criterion for "learning earns its place", from benchmark reports (`benchmark.json`,
//! one per distribution, every policy on the same episodes, no `--baseline`): each seed of the
//! relaxed agent (`model:` rows) against the best method that neither learns nor knows the future
//! (the most successes among `cbf` and `mpc`), the exact McNemar p-values Holm-adjusted over every
//! seed and distribution together; a seed earns its place on a distribution when it solves more (the
//! paired 95% lower bound above 0, Holm below 0.05) or matches (lower bound above -2 points) with at
//! least 30% less mean largest deviation over the episodes both solve. Also each seed's success as a
//! share of `relaxed-clairvoyant`'s.
//! Run: `cargo run -p spacebot-lab --example earns_its_place -- LABEL=DIR/benchmark.json ...`
use serde_json::Value;
use spacebot_bench::stats::holm;

struct Pair {
    label: String,
    seed: String,
    best: String,
    diff: (f64, f64, f64),
    p: f64,
    shared: Option<(u64, f64, f64)>,
    of_clairvoyant: Option<f64>,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut pairs = Vec::new();
    for arg in std::env::args().skip(1) {
        let (label, path) = arg.split_once('=').ok_or("arguments are LABEL=PATH")?;
        let report: Value = serde_json::from_str(&std::fs::read_to_string(path)?)?;
        let report = &report["report"];
        let policies = report["policies"].as_array().ok_or("no policies")?;
        let successes =
            |name: &str| policies.iter().find(|p| p["policy"] == name).and_then(|p| p["successes"].as_u64());
        let best = ["cbf", "mpc"]
            .into_iter()
            .filter_map(|n| successes(n).map(|s| (s, n)))
            .max()
            .ok_or("neither cbf nor mpc in the report")?
            .1;
        let clairvoyant = successes("relaxed-clairvoyant");
        for seed in policies.iter().filter_map(|p| p["policy"].as_str()).filter(|n| n.starts_with("model:")) {
            let c = report["comparisons"]
                .as_array()
                .ok_or("no comparisons")?
                .iter()
                .find(|c| (c["a"] == seed && c["b"] == best) || (c["a"] == best && c["b"] == seed))
                .ok_or("no comparison of the seed with the best method (run without --baseline)")?;
            let sign = if c["a"] == seed { 1.0 } else { -1.0 };
            let d = &c["difference"];
            let (e, lo, hi) = (d["estimate"].as_f64().unwrap(), d["lo"].as_f64().unwrap(), d["hi"].as_f64().unwrap());
            let diff = if sign > 0.0 { (e, lo, hi) } else { (-e, -hi, -lo) };
            let shared = c["shared_deviation"].as_object().map(|s| {
                let (a, b) = (s["a"].as_f64().unwrap(), s["b"].as_f64().unwrap());
                let (mine, theirs) = if sign > 0.0 { (a, b) } else { (b, a) };
                (s["episodes"].as_u64().unwrap(), mine, theirs)
            });
            let of_clairvoyant = clairvoyant.filter(|&c| c > 0).map(|c| successes(seed).unwrap() as f64 / c as f64);
            pairs.push(Pair {
                label: label.to_string(),
                seed: seed.trim_start_matches("model:models/relaxed/").to_string(),
                best: best.to_string(),
                diff,
                p: c["p"].as_f64().unwrap(),
                shared,
                of_clairvoyant,
            });
        }
    }
    let adjusted = holm(&pairs.iter().map(|p| p.p).collect::<Vec<_>>());
    println!(
        "| distribution | seed | against | seed - it (95%) | p | p (Holm, {} tests) | both solve | max deviation, seed / it | share of relaxed-clairvoyant | earns its place |",
        pairs.len()
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (p, holm_p) in pairs.iter().zip(adjusted) {
        let more = p.diff.1 > 0.0 && holm_p < 0.05;
        let less_deviation = p.shared.is_some_and(|(_, mine, theirs)| mine <= 0.7 * theirs);
        let matches = p.diff.1 > -0.02 && less_deviation;
        println!(
            "| {} | {} | `{}` | {:+.1} ({:+.1} to {:+.1}) points | {:.2e} | {:.2e} | {} | {} | {} | {} |",
            p.label,
            p.seed,
            p.best,
            100.0 * p.diff.0,
            100.0 * p.diff.1,
            100.0 * p.diff.2,
            p.p,
            holm_p,
            p.shared.map_or("-".to_string(), |s| s.0.to_string()),
            p.shared.map_or("-".to_string(), |(_, m, t)| format!(
                "{:.2} / {:.2} mm{}",
                m * 1e3,
                t * 1e3,
                if t >= 1e-6 { format!(" ({:+.0}%)", 100.0 * (m / t - 1.0)) } else { String::new() }
            )),
            p.of_clairvoyant.map_or("-".to_string(), |s| format!("{:.0}%", 100.0 * s)),
            if more {
                "yes, solves more"
            } else if matches {
                "yes, matches with less deviation"
            } else {
                "no"
            },
        );
    }
    Ok(())
}
