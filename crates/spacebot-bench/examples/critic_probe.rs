//! What a training checkpoint's critic thinks of the two ways along the self-motion curve, on the
//! feasible `free` episodes: at each episode's first state it evaluates `min(Q1, Q2)` for full speed the
//! oracle's way and the other way, and reports how often the critic, the actor's deterministic action
//! and the greedy choice (the way that raises the smallest clearance, read from the clearance rates
//! along the null vector) agree with the oracle. A critic that ranks the ways right while the actor
//! goes wrong points at the actor's optimisation; a critic that ranks them wrong points at value
//! learning.
//!
//! Run: `cargo run --release -p spacebot-bench --example critic_probe -- CHECKPOINT_DIR [episodes]`.
use spacebot_bench::*;
use spacebot_dyn::math::{JointVector, Real};
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::{ActionKind, Scenario, Simulator, StateKind, StateWriter};
#[path = "common/critic.rs"]
mod common;
use common::min_q;

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let (dir, count, trainer) = common::open("critic_probe")?;
    let config = trainer.config().clone();
    let model = trainer.model("probe")?;
    let scale = model.info().observation_scale.clone();
    let state = trainer.sac().state();
    let h = config.sac.hidden;
    let d = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(d.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let set = generate(&robot, &geometry, Distribution::Free, count, 1, 0)?;
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig::default())?;
    let mut writer = StateWriter::new(config.state, 3);
    let mut rates_writer = StateWriter::new(StateKind::NullSpaceRates, 3);
    let (mut raw, mut rates) = (vec![0.0; writer.len()], vec![0.0; rates_writer.len()]);
    let mut x = vec![0.0f32; writer.len()];
    let (mut input, mut scratch) = (Vec::new(), vec![0.0f32; 2 * h + 2]);
    let mut head = vec![0.0f32; 2 * config.action.len(3)];
    // Counts over feasible episodes with a preferred way: critic right, actor right, greedy right, and
    // the actor following the critic.
    let (mut feasible, mut critic_ok, mut actor_ok, mut greedy_ok, mut actor_follows) = (0, 0, 0, 0, 0);
    let mut gaps = Vec::new();
    for t in oracle.episodes_to_clear(&robot, &set.episodes)? {
        let (e, direction) = (t.episode, t.direction);
        feasible += 1;
        let centres: Vec<_> = e.discs().iter().map(|o| o.center).collect();
        let mut sim = Simulator::new(Scenario::hold(d.clone(), e.state(), &centres, 600))?;
        sim.reset()?;
        let obs = sim.observation();
        writer.write(&obs, &mut raw)?;
        rates_writer.write(&obs, &mut rates)?;
        for ((x, r), k) in x.iter_mut().zip(&raw).zip(&scale) {
            *x = (*r as f32) * k;
        }
        let n = sim.jacobian().null_vector()?;
        let n_inf = n.amax();
        // Full speed along sigma * n in the action's own units.
        let action_for = |sigma: Real| -> Vec<f32> {
            match config.action {
                ActionKind::NullSpeed => vec![sigma as f32],
                ActionKind::Joint => n.iter().map(|v| (sigma * v / n_inf) as f32).collect(),
            }
        };
        let q_oracle = min_q(&state.critics, &x, &action_for(Real::from(direction)), &mut input, &mut scratch);
        let q_other = min_q(&state.critics, &x, &action_for(-Real::from(direction)), &mut input, &mut scratch);
        state.actor.forward_one(&x, &mut scratch[..2 * h], &mut head);
        let mut phi = JointVector::zeros(3);
        let mean: Vec<Real> = head[..config.action.len(3)].iter().map(|m| Real::from(m.tanh())).collect();
        config.action.phi_dot(sim.jacobian(), &mean, 1.0, &mut phi)?;
        let actor_way = n.dot(&phi).signum() as i8;
        // The greedy way: the sign of the rate of the component with the smallest clearance.
        let components = obs.clearances.components();
        let closest = (0..components.len())
            .min_by(|&a, &b| components[a].clearance.total_cmp(&components[b].clearance))
            .unwrap_or(0);
        let greedy_way = rates[StateKind::Paper.len(3) + closest].signum() as i8;
        let critic_way = if q_oracle >= q_other { direction } else { -direction };
        critic_ok += usize::from(critic_way == direction);
        actor_ok += usize::from(actor_way == direction);
        greedy_ok += usize::from(greedy_way == direction);
        actor_follows += usize::from(actor_way == critic_way);
        gaps.push(q_oracle - q_other);
    }
    gaps.sort_by(f32::total_cmp);
    let pct = |k: usize| 100.0 * k as f64 / feasible.max(1) as f64;
    println!(
        "{dir}: {} epochs, state {}, action {}",
        trainer.progress().epochs_done,
        config.state.name(),
        config.action.name()
    );
    println!("feasible episodes of {count} `free` (seed 0) with a preferred way: {feasible}");
    println!("critic ranks the oracle's way higher: {critic_ok} ({:.1}%)", pct(critic_ok));
    println!("actor starts the oracle's way:        {actor_ok} ({:.1}%)", pct(actor_ok));
    println!("greedy way is the oracle's:           {greedy_ok} ({:.1}%)", pct(greedy_ok));
    println!("actor starts the critic's way:        {actor_follows} ({:.1}%)", pct(actor_follows));
    if !gaps.is_empty() {
        let at = |p: f64| gaps[((gaps.len() - 1) as f64 * p) as usize];
        println!("Q(oracle way) - Q(other way): 10% {:.2}, median {:.2}, 90% {:.2}", at(0.1), at(0.5), at(0.9));
    }
    Ok(())
}
