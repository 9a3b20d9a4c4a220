//! Robustness: the perturbation is seeded and the same for every method, its noise has the deviation
//! asked for, its latency delays commands by exactly that many periods, and none at all changes nothing.

use std::sync::{Arc, Mutex};

use spacebot_bench::perturb::{PerturbConfig, Perturbed};
use spacebot_bench::{Distribution, Gpm, GpmConfig, evaluate, generate};
use spacebot_dyn::math::JointVector;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::{NullSpacePolicy, Observation, Scenario, Simulator};

/// What a policy was shown at one step: the joint angles and the obstacle centres.
type Seen = (Vec<f64>, Vec<[f64; 2]>);

/// Records the joint angles and obstacle centres it is shown; commands the call count / 1000 on joint 1.
#[derive(Clone)]
struct Recorder {
    seen: Arc<Mutex<Vec<Seen>>>,
    calls: usize,
}

impl Recorder {
    fn new() -> Self {
        Self { seen: Arc::default(), calls: 0 }
    }
}

impl NullSpacePolicy for Recorder {
    fn name(&self) -> &str {
        "recorder"
    }
    fn act(&mut self, o: &Observation<'_>, phi: &mut JointVector) -> spacebot_planner::Result<()> {
        let obstacles = o.obstacles.iter().map(|d| [d.center.x, d.center.y]).collect();
        self.seen.lock().unwrap().push((o.state.q.iter().copied().collect(), obstacles));
        phi.fill(0.0);
        phi[0] = self.calls as f64 / 1000.0;
        self.calls += 1;
        Ok(())
    }
    fn reset(&mut self) {
        self.calls = 0;
    }
}

fn config(latency: usize) -> PerturbConfig {
    PerturbConfig { position_sigma: 0.001, q_sigma: 0.1f64.to_radians(), latency, seed: 9 }
}

#[test]
fn the_noise_has_its_deviation_and_every_method_sees_the_same_draw() {
    let description = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(description.clone()).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let set = generate(&robot, &geometry, Distribution::Free, 3, 1, 61).unwrap();
    let e = &set.episodes[0];
    let centres: Vec<_> = e.discs().iter().map(|d| d.center).collect();
    let sim = Simulator::new(Scenario::hold(description, e.state(), &centres, 600)).unwrap();
    let o = sim.observation();
    let (a, b) = (Recorder::new(), Recorder::new());
    let (seen_a, seen_b) = (a.seen.clone(), b.seen.clone());
    let mut pa = Perturbed::new(a, config(0)).unwrap();
    let mut pb = Perturbed::new(b, config(0)).unwrap();
    let mut phi = JointVector::zeros(3);
    for _ in 0..4000 {
        pa.act(&o, &mut phi).unwrap();
        pb.act(&o, &mut phi).unwrap();
    }
    let (sa, sb) = (seen_a.lock().unwrap(), seen_b.lock().unwrap());
    assert_eq!(*sa, *sb, "the same draw for two methods in the same episode");
    let dq: Vec<f64> =
        sa.iter().flat_map(|(q, _)| q.iter().zip(o.state.q.iter()).map(|(n, t)| n - t).collect::<Vec<_>>()).collect();
    let dp: Vec<f64> = sa
        .iter()
        .flat_map(|(_, p)| vec![p[0][0] - o.obstacles[0].center.x, p[0][1] - o.obstacles[0].center.y])
        .collect();
    let std = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!((std(&dq) / 0.1f64.to_radians() - 1.0).abs() < 0.05, "q noise {}", std(&dq));
    assert!((std(&dp) / 0.001 - 1.0).abs() < 0.05, "position noise {}", std(&dp));
    assert!(mean(&dq).abs() < 1e-4 && mean(&dp).abs() < 1e-4);
    // Another episode start draws other noise; a reset starts the episode's draw again.
    pa.reset();
    let before = sa.len();
    drop(sa);
    pa.act(&o, &mut phi).unwrap();
    let sa = seen_a.lock().unwrap();
    assert_eq!(sa[before], sa[0], "a reset repeats the episode's draw");
}

#[test]
fn latency_delays_each_command_by_that_many_periods() {
    let sim = Simulator::new(Scenario::paper_dynamic()).unwrap();
    let o = sim.observation();
    for latency in [0usize, 1, 2, 5] {
        let mut p = Perturbed::new(Recorder::new(), PerturbConfig { latency, ..config(0) }).unwrap();
        let mut phi = JointVector::zeros(3);
        for t in 0..20 {
            p.act(&o, &mut phi).unwrap();
            let want = if t >= latency { (t - latency) as f64 / 1000.0 } else { 0.0 };
            assert_eq!(phi[0], want, "latency {latency}, step {t}");
        }
    }
    assert!(Perturbed::new(Recorder::new(), PerturbConfig { q_sigma: -1.0, ..config(0) }).is_err());
    assert!(Perturbed::new(Recorder::new(), PerturbConfig { latency: 101, ..config(0) }).is_err());
}

#[test]
fn no_perturbation_changes_no_outcome_and_noise_changes_some() {
    let description = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(description.clone()).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let set = generate(&robot, &geometry, Distribution::Free, 80, 1, 62).unwrap();
    let gpm = || Gpm::new(GpmConfig::default(), 3);
    let bare = evaluate(&description, &set, &mut gpm(), 600, |_, _| {}).unwrap();
    let none = PerturbConfig { position_sigma: 0.0, q_sigma: 0.0, latency: 0, seed: 1 };
    let same = evaluate(&description, &set, &mut Perturbed::new(gpm(), none).unwrap(), 600, |_, _| {}).unwrap();
    assert_eq!(
        bare.outcomes.iter().map(|o| (o.success, o.steps)).collect::<Vec<_>>(),
        same.outcomes.iter().map(|o| (o.success, o.steps)).collect::<Vec<_>>()
    );
    let noisy = PerturbConfig { position_sigma: 0.002, q_sigma: 0.5f64.to_radians(), latency: 2, seed: 1 };
    let a = evaluate(&description, &set, &mut Perturbed::new(gpm(), noisy).unwrap(), 600, |_, _| {}).unwrap();
    let b = evaluate(&description, &set, &mut Perturbed::new(gpm(), noisy).unwrap(), 600, |_, _| {}).unwrap();
    let key = |e: &spacebot_bench::Evaluation| {
        e.outcomes.iter().map(|o| (o.success, o.collision, o.steps, o.min_clearance.to_bits())).collect::<Vec<_>>()
    };
    assert_eq!(key(&a), key(&b), "seeded: reproducible");
    assert_ne!(
        a.outcomes.iter().map(|o| o.steps).collect::<Vec<_>>(),
        bare.outcomes.iter().map(|o| o.steps).collect::<Vec<_>>()
    );
}
