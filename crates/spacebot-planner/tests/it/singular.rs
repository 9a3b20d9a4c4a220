//! Deployment through an exactly singular state: a null-speed action and the null-space states carry
//! on with no null-space motion, and the outcome counts the periods.

use spacebot_dyn::math::{JointVector, Real};
use spacebot_planner::{ActionKind, NullSpacePolicy, Observation, Scenario, Simulator, StateKind, StateWriter};

/// Full speed along the null vector, after writing the null-space-margins state (as a null-speed model
/// does).
struct FullNullSpeed {
    writer: StateWriter,
    state: Vec<Real>,
    phi_dots: Vec<Real>,
}

impl NullSpacePolicy for FullNullSpeed {
    fn name(&self) -> &str {
        "full-null-speed"
    }

    fn act(&mut self, observation: &Observation<'_>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        self.writer.write(observation, &mut self.state)?;
        assert!(self.state.iter().all(|v| v.is_finite()), "the state is finite at a singular configuration");
        ActionKind::NullSpeed.phi_dot(observation.jacobian, &[1.0], observation.phi_max, phi_dot)?;
        self.phi_dots.push(phi_dot.amax());
        Ok(())
    }
}

fn run(q_deg: &str) -> (spacebot_planner::Outcome, Vec<Real>) {
    let text = format!(
        "name = \"singular\"\nrobot = \"paper\"\nsteps = 5\nstop_when_clear = false\n[initial]\nbase = [-0.2, \
         0.0]\nq_deg = [{q_deg}]\n[task]\nkind = \"hold\"\n"
    );
    let mut sim = Simulator::new(Scenario::from_toml_str(&text).unwrap()).unwrap();
    let writer = StateWriter::new(StateKind::NullSpaceMargins, 3);
    let mut policy = FullNullSpeed { state: vec![0.0; writer.len()], writer, phi_dots: Vec::new() };
    let (outcome, _) = sim.run(&mut policy).unwrap();
    (outcome, policy.phi_dots)
}

#[test]
fn a_null_speed_policy_at_a_singular_state_commands_zero_and_the_outcome_counts_it() {
    // The stretched arm: J_f has rank 1 (its second singular value is exactly 0).
    let (outcome, phi_dots) = run("0.0, 0.0, 0.0");
    assert_eq!(outcome.steps, 5, "the run was not aborted");
    assert_eq!(outcome.singular_steps, 5, "every period began singular (phi_dot = 0 keeps it there)");
    assert!(phi_dots.iter().all(|v| *v == 0.0), "{phi_dots:?}");
    // A regular configuration: full speed, no singular period.
    let (outcome, phi_dots) = run("20.0, -130.0, 140.0");
    assert_eq!(outcome.singular_steps, 0);
    assert!(phi_dots.iter().all(|v| *v > 0.0), "{phi_dots:?}");
}
