//! Which of `clairvoyant`'s successes on `moving` a reactive policy misses, and how they differ from
//! the episodes both solve. For each episode of the development family: the run without avoidance
//! (when some clearance first falls below `d_s`: the threat), the clairvoyant plan and the policy's run:
//! the first direction of each along the null vector, and the way each has gone on net along the
//! self-motion curve by the time of the threat (the sign of the integral of the null-space speed). A
//! miss whose net way at the threat differs from the plan's points at anticipation: the policy had
//! drifted to the side the obstacle comes through before it could see it coming.
//!
//! Run: `cargo run --release -p spacebot-lab --example moving_misses -- model:DIR [episodes] [obstacles]`.
use spacebot_bench::benchmark::{BenchmarkConfig, Family, family_episodes};
use spacebot_bench::clairvoyant::{ClairvoyantConfig, plan};
use spacebot_bench::{Distribution, policies};
use spacebot_dyn::ParameterSet;
use spacebot_dyn::math::JointVector;
use spacebot_planner::{NullSpacePolicy, Observation, Simulator, ZeroPolicy};

/// Delegates to a policy and records the time and sign of its first move along the null vector, and
/// how often the sign of its moves changes.
struct FirstMove {
    inner: Box<dyn NullSpacePolicy + Send>,
    first: Option<(f64, i8)>,
    threat: f64,
    net: f64,
}

impl NullSpacePolicy for FirstMove {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn act(&mut self, o: &Observation<'_>, phi: &mut JointVector) -> spacebot_planner::Result<()> {
        self.inner.act(o, phi)?;
        if self.first.is_none()
            && let Ok(n) = o.jacobian.null_vector()
        {
            let along = n.dot(phi) / n.norm();
            if along.abs() > 0.25 * o.phi_max {
                self.first = Some((o.time, along.signum() as i8));
            }
        }
        if o.time < self.threat
            && let Ok(n) = o.jacobian.null_vector()
        {
            self.net += n.dot(phi) / n.norm();
        }
        Ok(())
    }
    fn reset(&mut self) {
        self.inner.reset();
        self.first = None;
        self.net = 0.0;
    }
    fn decision_period(&self) -> usize {
        self.inner.decision_period()
    }
}

#[derive(Default)]
struct Class {
    episodes: usize,
    threat: f64,
    same_net: usize,
    same_way: usize,
    moved: usize,
    first_move: f64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("gpm-steepest", String::as_str);
    let count: usize = args.get(2).map_or(Ok(200), |s| s.parse())?;
    let obstacles: usize = args.get(3).map_or(Ok(1), |s| s.parse())?;
    let d = ParameterSet::Paper.description();
    let config = BenchmarkConfig {
        distribution: Distribution::Moving,
        family: Family::Development,
        sets: 1,
        episodes_per_set: count,
        obstacles,
        ..BenchmarkConfig::default()
    };
    let (set, _) = family_episodes(&d, &config)?;
    let mut policy = FirstMove { inner: policies::by_name(name, d.joints.len())?, first: None, threat: 0.0, net: 0.0 };
    let search = ClairvoyantConfig::default();
    let mut d_t = 0.1;
    // [clairvoyant succeeds][policy succeeds]
    let mut classes: [[Class; 2]; 2] = Default::default();
    for episode in &set.episodes {
        let scenario = spacebot_planner::moving::scenario(&d, episode);
        d_t = scenario.dt;
        let mut sim = Simulator::new(scenario.clone())?;
        let (still, _) = sim.run(&mut ZeroPolicy)?;
        let threat = still.first_breach.unwrap_or(0.0);
        let found = plan(&scenario, &search)?;
        let period = scenario.dt * search.interval as f64;
        let plan_first = found.decisions.iter().position(|&k| k != 0).map(|i| (i as f64 * period, found.decisions[i]));
        let plan_net: i64 = found.decisions.iter().take((threat / period).ceil() as usize).map(|&k| i64::from(k)).sum();
        policy.threat = threat;
        let (run, _) = sim.run(&mut policy)?;
        let ok = scenario.success(run.termination, run.collision.is_some());
        let class = &mut classes[usize::from(found.success)][usize::from(ok)];
        class.episodes += 1;
        class.threat += threat;
        if (plan_net.signum() as f64) == policy.net.signum() {
            class.same_net += 1;
        }
        if let Some((t, way)) = policy.first {
            class.moved += 1;
            class.first_move += t;
            if plan_first.is_some_and(|(_, w)| w == way) {
                class.same_way += 1;
            }
        }
    }
    println!(
        "{name} against clairvoyant (decisions every {period} s, beam {beam}) on {count} `moving` episodes with \
         {obstacles} obstacle(s), the development family (set 0):",
        period = d_t * search.interval as f64,
        beam = search.beam
    );
    println!(
        "clairvoyant  policy   episodes  mean threat [s]  same net way at the threat  policy moved  first move [s]  same first way"
    );
    for (c, cl) in ["fails", "succeeds"].iter().enumerate() {
        for (p, pl) in ["fails", "succeeds"].iter().enumerate() {
            let k = &classes[c][p];
            if k.episodes == 0 {
                continue;
            }
            println!(
                "{cl:<12} {pl:<8} {:>8}  {:>15.1}  {:>26}  {:>12}  {:>14}  {:>14}",
                k.episodes,
                k.threat / k.episodes as f64,
                format!("{} of {}", k.same_net, k.episodes),
                k.moved,
                if k.moved > 0 { format!("{:.1}", k.first_move / k.moved as f64) } else { "-".into() },
                if k.moved > 0 { format!("{} of {}", k.same_way, k.moved) } else { "-".into() },
            );
        }
    }
    Ok(())
}
