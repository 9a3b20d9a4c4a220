//! Shared helpers of the spacebot-dyn integration tests.
#![allow(dead_code, missing_docs)] // Each test binary uses a different subset of the helpers.

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use spacebot_dyn::math::JointVector;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet, RobotState};

pub fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

/// Every robot the tests sweep: both parameter sets with 2, 3 and 5 joints.
pub fn robots() -> Vec<FreeFloatingRobot> {
    let mut out = Vec::new();
    for set in ParameterSet::ALL {
        for n in [2, 3, 5] {
            out.push(FreeFloatingRobot::new(set.chain(n)).expect("built-in chains are valid"));
        }
    }
    out
}

/// A random base pose and joint angles uniform within the limits.
pub fn random_state(robot: &FreeFloatingRobot, rng: &mut StdRng) -> RobotState {
    random_state_inside(robot, 0.0, rng)
}

/// As [`random_state`], with every joint at least `margin` rad inside its limits (so that small motions
/// of finite-difference and propagation tests never meet a limit).
pub fn random_state_inside(robot: &FreeFloatingRobot, margin: f64, rng: &mut StdRng) -> RobotState {
    let q = JointVector::from_iterator(
        robot.joints(),
        (0..robot.joints()).map(|j| rng.random_range(robot.q_min()[j] + margin..robot.q_max()[j] - margin)),
    );
    let base = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-3.0..3.0));
    RobotState::new(base, q)
}

pub fn random_vector(n: usize, scale: f64, rng: &mut StdRng) -> JointVector {
    JointVector::from_iterator(n, (0..n).map(|_| rng.random_range(-scale..scale)))
}
