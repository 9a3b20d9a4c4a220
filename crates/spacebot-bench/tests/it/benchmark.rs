//! The benchmark runner: its figures do not depend on the thread count, its families are disjoint and
//! named, bad requests are refused before any work, and a moving report claims no ceiling.

use spacebot_bench::benchmark::{BenchmarkConfig, Family, SharedDeviation, benchmark, family_episodes};
use spacebot_bench::{Distribution, Error, Evaluation};
use spacebot_dyn::ParameterSet;

fn small(threads: usize) -> BenchmarkConfig {
    BenchmarkConfig { sets: 2, episodes_per_set: 30, threads, latency_episodes: 3, ..BenchmarkConfig::default() }
}

/// The `|` count of each line of the markdown table whose header starts with `header`.
fn cells_per_row(markdown: &str, header: &str) -> Vec<usize> {
    markdown
        .lines()
        .skip_while(|l| !l.starts_with(header))
        .take_while(|l| l.starts_with('|'))
        .map(|l| l.matches('|').count())
        .collect()
}

#[test]
fn the_figures_do_not_depend_on_the_thread_count() {
    let description = ParameterSet::Paper.description();
    let policies: Vec<String> = ["gpm", "sweep", "shield:gpm-steepest", "oracle-planner"].map(String::from).to_vec();
    let one = benchmark(&description, &small(1), &policies, &[], |_| {}).unwrap();
    let three = benchmark(&description, &small(3), &policies, &[], |_| {}).unwrap();
    assert_eq!(one.episodes, 60);
    assert_eq!(one.seeds, vec![0, 1]);
    assert_eq!(one.oracle_feasible, three.oracle_feasible);
    for (a, b) in one.policies.iter().zip(&three.policies) {
        assert_eq!(a.success, b.success, "{}", a.policy);
        assert_eq!((a.successes, a.collisions, a.timeouts), (b.successes, b.collisions, b.timeouts));
        assert_eq!((a.success_rate, a.share_of_ceiling), (b.success_rate, b.share_of_ceiling));
        assert_eq!(a.set_successes.iter().sum::<usize>(), a.successes);
    }
    assert_eq!(one.comparisons, three.comparisons);
    // Every pair, Holm never below the raw p-value.
    assert_eq!(one.comparisons.len(), 6);
    assert!(one.comparisons.iter().all(|c| c.p_holm >= c.p));
    // The oracle planner solves what the oracle calls feasible here.
    let planner = &one.policies[3];
    assert_eq!(planner.feasible_missed, 0);
    assert_eq!(planner.uses_oracle, Some(true));
    assert!(planner.latency.first_median_us > planner.latency.median_us);
}

#[test]
fn the_families_are_disjoint_and_set_k_is_seed_base_plus_k() {
    assert_eq!(Family::Development.seed(0).unwrap(), 0);
    assert_eq!(Family::Development.seed(99).unwrap(), 99);
    assert!(Family::Development.seed(100).is_err());
    assert_eq!(Family::Test.seed(3).unwrap(), 1_000_003);
    assert_eq!(Family::from_name("test").unwrap(), Family::Test);
    assert_eq!(Family::from_name("dev").unwrap(), Family::Development);
    assert!(Family::from_name("train").is_err());
    // Set 0 of the development family is E4's episodes: the generator at seed 0.
    let description = ParameterSet::Paper.description();
    let config = BenchmarkConfig { sets: 1, episodes_per_set: 20, ..BenchmarkConfig::default() };
    let (set, seeds) = family_episodes(&description, &config).unwrap();
    let e4 = spacebot_bench::experiments::episodes(&description, Distribution::Free, 20, 1, 0).unwrap();
    assert_eq!((set.episodes, seeds), (e4.episodes, vec![0]));
}

#[test]
fn bad_requests_are_refused_before_any_work() {
    let description = ParameterSet::Paper.description();
    let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let refused = |policies: Vec<String>, config: BenchmarkConfig| {
        matches!(benchmark(&description, &config, &policies, &[], |_| {}), Err(Error::InvalidConfig { .. }))
    };
    assert!(refused(names(&[]), small(1)));
    assert!(refused(names(&["gpm", "gpm"]), small(1)));
    assert!(refused(names(&["gpm", "no-such-policy"]), small(1)));
    assert!(refused(names(&["shield:shield:gpm"]), small(1)));
    assert!(refused(names(&["model:/no/such/folder"]), small(1)));
    assert!(refused(names(&["gpm"]), BenchmarkConfig { baseline: Some("sweep".into()), ..small(1) }));
    assert!(refused(names(&["gpm"]), BenchmarkConfig { sets: 0, ..small(1) }));
    let runs = vec![("empty".to_string(), Vec::new())];
    assert!(matches!(benchmark(&description, &small(1), &[], &runs, |_| {}), Err(Error::InvalidConfig { .. })));
}

#[test]
fn a_moving_report_claims_no_ceiling_and_a_static_one_does() {
    let description = ParameterSet::Paper.description();
    let policies = vec!["gpm".to_string()];
    let config = BenchmarkConfig { sets: 1, episodes_per_set: 4, latency_episodes: 1, ..BenchmarkConfig::default() };
    let fixed = benchmark(&description, &config, &policies, &[], |_| {}).unwrap().to_markdown();
    assert!(
        fixed.contains("the oracle calls") && fixed.contains("share of ceiling") && fixed.contains("feasible missed")
    );
    let moving = BenchmarkConfig { distribution: Distribution::Moving, ..config };
    let moving = benchmark(&description, &moving, &policies, &[], |_| {}).unwrap().to_markdown();
    assert!(moving.contains("the oracle decides no moving episode"), "{moving}");
    assert!(!moving.contains("ceiling (") && !moving.contains("feasible missed") && !moving.contains("beyond oracle"));
    // The policy table's header, rule and rows have as many cells in both kinds of scene.
    for report in [&fixed, &moving] {
        let table = cells_per_row(report, "| policy |");
        assert_eq!(table.len(), 3, "{report}");
        assert!(table.iter().all(|&n| n == table[0]), "{report}");
    }
}

#[test]
fn an_evaluation_claims_a_ceiling_only_where_the_oracle_decides() {
    let evaluation = Evaluation {
        policy: "gpm".into(),
        episodes: 10,
        successes: 6,
        collisions: 1,
        timeouts: 3,
        oracle_feasible: 8,
        successes_beyond_oracle: 0,
        step_us_median: 1.0,
        step_us_p99: 2.0,
        delta: 0.0,
        cleared: 0,
        tube_exits: 0,
        filter_periods: 0,
        slackened_periods: 0,
        outcomes: Vec::new(),
    };
    assert_eq!(evaluation.claimed_ceiling(Distribution::Free), Some((0.8, 0.75)));
    assert_eq!(evaluation.claimed_ceiling(Distribution::NearStart), Some((0.8, 0.75)));
    assert_eq!(evaluation.claimed_ceiling(Distribution::Moving), None);
    assert_eq!(evaluation.claimed_ceiling(Distribution::E5Family), None);
}

#[test]
fn a_relaxed_comparison_gives_the_deviations_over_the_episodes_both_solve() {
    let description = ParameterSet::Paper.description();
    let policies: Vec<String> = ["cbf", "priority"].map(String::from).to_vec();
    let config = BenchmarkConfig {
        sets: 1,
        episodes_per_set: 12,
        latency_episodes: 1,
        delta: 0.01,
        ..BenchmarkConfig::default()
    };
    let report = benchmark(&description, &config, &policies, &[], |_| {}).unwrap();
    let [c] = &report.comparisons[..] else { panic!("one pair") };
    let (a, b) = (&report.policies[0], &report.policies[1]);
    let both: Vec<usize> = (0..12).filter(|&i| a.success[i] && b.success[i]).collect();
    assert!(!both.is_empty(), "the test needs a shared success");
    let shared = c.shared_deviation.expect("relaxed figures");
    assert_eq!(shared.episodes, both.len());
    // Each side's mean, from its own row, and each success's deviation is inside the tube.
    for (row, mean) in [(a, shared.a), (b, shared.b)] {
        let d = &row.relaxed.as_ref().unwrap().max_deviation;
        let own: f64 = both.iter().map(|&i| d[i]).sum::<f64>() / both.len() as f64;
        assert!((own - mean).abs() < 1e-15, "{}", row.policy);
        assert!(both.iter().all(|&i| d[i] <= 0.01 + 1e-12));
    }
    let ratio = SharedDeviation { episodes: 1, a: 0.7e-3, b: 1e-3 }.relative_change().unwrap();
    assert!((ratio + 0.3).abs() < 1e-12);
    // A method that keeps to its path (below 1 um) has no ratio.
    assert_eq!(SharedDeviation { episodes: 1, a: 1e-3, b: 1e-7 }.relative_change(), None);
    let md = report.to_markdown();
    assert_eq!(cells_per_row(&md, "| a | b |"), vec![10, 10, 10], "{md}");
    // The null-space regime has no deviation to compare.
    let fixed = benchmark(&description, &BenchmarkConfig { delta: 0.0, ..config }, &policies, &[], |_| {}).unwrap();
    assert!(fixed.comparisons.iter().all(|c| c.shared_deviation.is_none()));
}
