//! The episodes in which a checkpoint's policy times out (a stall): where it stops, and what its
//! critic thinks there. For each feasible `free` episode that ends in a timeout it prints the
//! clearances and the oracle's verdict at the start and at the stall, and the critic's
//! `min(Q1, Q2)` at the stall for null speeds -1, -0.5, 0, 0.5, 1 (the action's own units, along the
//! signed null vector), and the actor's mean there with the last command's null part set to -1, 0, +1
//! (how much the actor keys on its own last speed). A critic that prefers the oracle's way where the actor stands still points
//! at the actor; one that prefers standing still points at value learning. Last, it runs every
//! feasible episode again with the critic's own greedy choice (the best of 21 null speeds by
//! `min(Q1, Q2)`, held like the actor's) and counts how many each policy clears.
//!
//! Run: `cargo run --release -p spacebot-bench --example stall_trace -- CHECKPOINT_DIR [episodes]`
//! (a `null-speed` checkpoint).
use spacebot_bench::*;
use spacebot_dyn::math::JointVector;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{Clearances, GeometryConfig, RobotGeometry};
use spacebot_planner::{ActionKind, NullSpacePolicy, Observation, Scenario, Simulator, StateKind, StateWriter};
use spacebot_rl::mlp::Mlp;

#[path = "common/critic.rs"]
mod common;
use common::min_q;

/// The critic's greedy policy: every `repeat` periods the null speed of 21 with the highest `min(Q1, Q2)`.
struct CriticGreedy {
    critics: [Mlp; 2],
    writer: StateWriter,
    scale: Vec<f32>,
    raw: Vec<f64>,
    x: Vec<f32>,
    input: Vec<f32>,
    scratch: Vec<f32>,
    repeat: usize,
    held: usize,
    action: [f64; 1],
}

impl NullSpacePolicy for CriticGreedy {
    fn name(&self) -> &str {
        "critic-greedy"
    }

    fn act(&mut self, observation: &Observation<'_>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        if self.held == 0 {
            self.writer.write(observation, &mut self.raw)?;
            for ((x, r), s) in self.x.iter_mut().zip(&self.raw).zip(&self.scale) {
                *x = (*r as f32) * s;
            }
            let mut best = (f32::NEG_INFINITY, 0.0f32);
            for k in 0..21 {
                let a = -1.0 + 0.1 * k as f32;
                let q = min_q(&self.critics, &self.x, &[a], &mut self.input, &mut self.scratch);
                if q > best.0 {
                    best = (q, a);
                }
            }
            self.action[0] = f64::from(best.1);
        }
        self.held = (self.held + 1) % self.repeat;
        ActionKind::NullSpeed.phi_dot(observation.jacobian, &self.action, observation.phi_max, phi_dot)
    }

    fn reset(&mut self) {
        self.held = 0;
    }
}

/// Whether `policy` clears the episode within 600 periods; the simulator at the end.
fn clears(
    sim: &mut Simulator,
    policy: &mut dyn NullSpacePolicy,
) -> std::result::Result<bool, Box<dyn std::error::Error>> {
    sim.reset()?;
    policy.reset();
    let mut phi = JointVector::zeros(3);
    let safe = sim.scenario().geometry.safe_distance;
    for _ in 0..600 {
        policy.act(&sim.observation(), &mut phi)?;
        sim.advance(&phi)?;
        if sim.clearances().collision() {
            return Ok(false);
        }
        if sim.clearances().all_clear(safe) {
            return Ok(true);
        }
    }
    Ok(false)
}

fn clearances_mm(c: &Clearances) -> String {
    let v: Vec<String> = c
        .components()
        .iter()
        .map(|c| if c.clearance.is_finite() { format!("{:5.1}", c.clearance * 1e3) } else { "  inf".into() })
        .collect();
    v.join(" ")
}

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let (_, count, trainer) = common::open("stall_trace")?;
    let config = trainer.config().clone();
    if config.action != ActionKind::NullSpeed {
        return Err("stall_trace needs a `null-speed` checkpoint".into());
    }
    let model = trainer.model("probe")?;
    let scale = model.info().observation_scale.clone();
    let state = trainer.sac().state();
    let mut policy = spacebot_rl::ModelPolicy::new(&model, "probe");
    let h = config.sac.hidden;
    let d = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(d.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let set = generate(&robot, &geometry, Distribution::Free, count, 1, 0)?;
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig::default())?;
    let mut writer = StateWriter::new(config.state, 3);
    let mut raw = vec![0.0; writer.len()];
    let mut x = vec![0.0f32; writer.len()];
    let (mut input, mut scratch) = (Vec::new(), vec![0.0f32; 2 * h + 2]);
    let speeds = [-1.0f32, -0.5, 0.0, 0.5, 1.0];
    let (mut stalls, mut critic_moves) = (0, 0);
    let to_clear = oracle.episodes_to_clear(&robot, &set.episodes)?;
    for t in &to_clear {
        let (k, e, direction, steps) = (t.index, t.episode, t.direction, t.steps);
        let centres: Vec<_> = e.discs().iter().map(|o| o.center).collect();
        let mut sim = Simulator::new(Scenario::hold(d.clone(), e.state(), &centres, 600))?;
        sim.reset()?;
        let start = clearances_mm(sim.clearances());
        let done = clears(&mut sim, &mut policy)?;
        if done || sim.clearances().collision() {
            continue;
        }
        stalls += 1;
        let now = oracle.decide(&robot, sim.state(), &e.discs())?;
        writer.write(&sim.observation(), &mut raw)?;
        for ((x, r), s) in x.iter_mut().zip(&raw).zip(&scale) {
            *x = (*r as f32) * s;
        }
        let qs: Vec<f32> = speeds.iter().map(|&a| min_q(&state.critics, &x, &[a], &mut input, &mut scratch)).collect();
        let (argmax, _) =
            qs.iter().enumerate().fold((0, f32::NEG_INFINITY), |b, (i, &q)| if q > b.1 { (i, q) } else { b });
        if let Feasibility::Feasible { direction: way, .. } = now
            && speeds[argmax] * f32::from(way) > 0.0
        {
            critic_moves += 1;
        }
        let q: Vec<String> = qs.iter().map(|q| format!("{q:8.1}")).collect();
        println!("episode {k:3}: oracle {direction:+} in {steps:3} steps; start [{start}] mm");
        println!("             stall [{}] mm, oracle there {now:?}", clearances_mm(sim.clearances()));
        println!("             Q at null speed -1 -0.5 0 0.5 1: {}", q.join(" "));
        // The actor's Gaussian before the tanh: mean and standard deviation.
        let mut head = [0.0f32; 2];
        state.actor.forward_one(&x, &mut scratch[..2 * h], &mut head);
        println!(
            "             actor: mean {:+.3}, std {:.3} (before tanh)",
            head[0],
            head[1].clamp(config.sac.log_std_min as f32, config.sac.log_std_max as f32).exp()
        );
        // The same state, but with the last command's null part (the `q_m_dot` of Eq. (13)) replaced by
        // that of null speed -1, 0 or +1: how much the stall is the actor's memory of its own speed (not
        // for a state without that part, whose actor never saw it).
        if config.state == StateKind::NullSpaceMarginsTask {
            continue;
        }
        let observation = sim.observation();
        let v = observation.jacobian.null_vector()?;
        let held = observation.qdot.dot(&v);
        let means: Vec<String> = [-1.0, 0.0, 1.0]
            .iter()
            .map(|&speed| {
                let mut y = x.clone();
                for j in 0..3 {
                    let rate = observation.qdot[j] + (speed * observation.phi_max / v.amax() - held) * v[j];
                    y[3 + j] = (rate as f32) * scale[3 + j];
                }
                state.actor.forward_one(&y, &mut scratch[..2 * h], &mut head);
                format!("{:+.3}", head[0])
            })
            .collect();
        println!("             actor mean with the last command at null speed -1 0 +1: {}", means.join(" "));
    }
    println!("{stalls} stalls; the critic prefers moving the oracle's way at {critic_moves} of them");
    let mut greedy = CriticGreedy {
        critics: state.critics.clone(),
        writer: StateWriter::new(config.state, 3),
        scale: scale.clone(),
        raw: vec![0.0; writer.len()],
        x: vec![0.0; writer.len()],
        input: Vec::new(),
        scratch: vec![0.0; 2 * h + 2],
        repeat: config.action_repeat,
        held: 0,
        action: [0.0],
    };
    let (mut by_actor, mut by_critic) = (0, 0);
    for t in &to_clear {
        let e = t.episode;
        let centres: Vec<_> = e.discs().iter().map(|o| o.center).collect();
        let mut sim = Simulator::new(Scenario::hold(d.clone(), e.state(), &centres, 600))?;
        by_actor += usize::from(clears(&mut sim, &mut policy)?);
        by_critic += usize::from(clears(&mut sim, &mut greedy)?);
    }
    println!(
        "of {} feasible episodes the actor clears {by_actor}, the critic's greedy choice {by_critic}",
        to_clear.len()
    );
    Ok(())
}
