//! Why a policy's failures fail: on the feasible episodes of seeded `free` episodes, the policy's first
//! way along the self-motion curve (with the oracle's or against it) and its outcome, against what a
//! full-speed walk the other way from the oracle's does there ([`spacebot_bench::Oracle::walk_way`]: clears
//! too, collides, ends at a joint limit, or times out). An `against` row whose other way clears is a start the oracle
//! would also have taken; one whose other way collides is a wrong choice of direction.
//!
//! Run: `cargo run --release -p spacebot-lab --example wrong_way -- MODEL_DIR [episodes]` (a model or
//! an ensemble directory).
#[path = "common/closed_loop.rs"]
mod common;
use spacebot_bench::WayEnd;
use spacebot_dyn::math::JointVector;
use spacebot_planner::{NullSpacePolicy, Scenario, Simulator};

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args.get(1).ok_or("usage: wrong_way MODEL_DIR [episodes]")?;
    let count: usize = args.get(2).map_or(Ok(300), |s| s.parse())?;
    let (d, robot, set, mut oracle) = common::free_episodes(count)?;
    let mut policy = spacebot_rl::ModelPolicy::load(std::path::Path::new(dir))?;
    // [policy started with oracle?][policy outcome 0 clear 1 coll 2 timeout][other way: 0 clear 1 coll 2 limit 3 timeout]
    let mut table = [[[0usize; 4]; 3]; 2];
    for t in oracle.episodes_to_clear(&robot, &set.episodes)? {
        let centres: Vec<_> = t.episode.discs().iter().map(|o| o.center).collect();
        let mut sim = Simulator::new(Scenario::hold(d.clone(), t.episode.state(), &centres, 600))?;
        // The other way, walked by the oracle.
        let other = match oracle.walk_way(&robot, &t.episode.state(), &t.episode.discs(), -t.direction)? {
            WayEnd::Clear(_) => 0,
            WayEnd::Collision => 1,
            WayEnd::JointLimit => 2,
            WayEnd::Timeout | WayEnd::Singular => 3,
        };
        let mut phi = JointVector::zeros(3);
        sim.reset()?;
        policy.reset();
        let mut first = 0i8;
        let mut k = 0;
        let outcome = loop {
            policy.act(&sim.observation(), &mut phi)?;
            let n = sim.jacobian().null_vector()?;
            if k == 0 {
                first = n.dot(&phi).signum() as i8;
            }
            k += 1;
            let p = sim.advance(&phi)?;
            if let Some(end) = common::end(&sim, &p) {
                break end;
            }
        };
        table[usize::from(first == t.direction)][outcome][other] += 1;
    }
    println!("{dir} on the feasible episodes of {count} `free` episodes (seed 0)");
    println!(
        "policy start / outcome: [the other way from the oracle's at full speed: clears, collides, joint limit, timeout]"
    );
    for (w, wl) in ["against", "with"].iter().enumerate() {
        for (o, ol) in ["clear", "collision", "timeout"].iter().enumerate() {
            println!("{wl:<8} {ol:<10} {:?}", table[w][o]);
        }
    }
    Ok(())
}
