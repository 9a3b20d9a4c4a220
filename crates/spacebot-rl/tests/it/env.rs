//! The null-space environment: reward closed forms, termination versus truncation, bad actions.

use nalgebra::{Vector2, Vector3};
use spacebot_dyn::math::Vec2;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet, RobotState};
use spacebot_rl::{EnvConfig, Environment, Error, FixedEpisode, NullSpaceEnv, RewardConfig};

fn point_segment(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

/// The paper's start configuration with one obstacle `gap` m (surface to segment) off the middle of link 2.
fn episode(gap: f64, side: f64) -> (FixedEpisode, f64) {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let frames = robot.frames(&state).unwrap();
    let (a, b) = frames.link_segment(2);
    let normal = spacebot_dyn::math::perp((b - a).normalize());
    let centre = (a + b) / 2.0 + normal * side * (gap + 0.005);
    let d2 = point_segment(centre, a, b) - 0.005;
    (FixedEpisode::hold(state, vec![centre]), d2)
}

#[test]
fn obstacle_term_has_its_closed_form_values() {
    let r = RewardConfig::default();
    let ds = 0.02;
    // a - b = -1 at contact; ln((1 - e^-1)/2 + e^-1) = ln((1 + e^-1) / 2) at d_s / 2; 0 from d_s on.
    assert!((r.obstacle_term(0.0, ds) - -1.0).abs() < 1e-15);
    let half = ((1.0 + (-1f64).exp()) / 2.0).ln();
    assert!((r.obstacle_term(ds / 2.0, ds) - half).abs() < 1e-15);
    assert!((half - -0.379_885_493_041_722_4).abs() < 1e-12);
    assert!(r.obstacle_term(ds, ds).abs() < 1e-15);
    assert_eq!(r.obstacle_term(0.05, ds), 0.0);
}

#[test]
fn the_reward_of_a_still_step_is_lambda_1_r_o_of_the_closed_form_clearance() {
    let (source, d2) = episode(0.01, 1.0);
    let mut env = NullSpaceEnv::new(EnvConfig::default(), source).unwrap();
    let mut obs = vec![0.0; env.observation_len()];
    assert_eq!(obs.len(), 14);
    env.reset(0, &mut obs).unwrap();
    // The observation is [q, q_dot, p_0..p_3]; q is the start configuration, q_dot zero, |p_2| = d2.
    assert!((obs[0] - (-45f64).to_radians()).abs() < 1e-15 && obs[3..6].iter().all(|v| *v == 0.0));
    assert!((Vector2::new(obs[10], obs[11]).norm() - d2).abs() < 1e-12);
    let t = env.step(&[0.0, 0.0, 0.0], &mut obs).unwrap();
    // phi_dot = 0: the arm holds still (up to K_e's correction of rounding), so only link 2 (and any other
    // component within d_s) pays r_o; r_a = 0.
    let r = RewardConfig::default();
    let expected: f64 =
        env.simulator().clearances().components().iter().map(|c| r.obstacle_term(c.clearance, 0.02)).sum();
    assert!((env.simulator().clearances().component(2).clearance - d2).abs() < 1e-9);
    assert!(t.info.motion_reward == 0.0);
    assert!((t.reward - 10.0 * expected).abs() < 1e-12);
    assert!(t.reward < 0.0 && !t.terminated && !t.truncated);
}

#[test]
fn motion_reward_is_the_norm_of_the_null_space_velocity() {
    let (source, _) = episode(0.01, 1.0);
    let mut env = NullSpaceEnv::new(EnvConfig::default(), source).unwrap();
    let mut obs = vec![0.0; 14];
    env.reset(0, &mut obs).unwrap();
    let n = env.simulator().jacobian().null_vector().unwrap();
    let action = [0.5, -0.25, 1.0];
    // With one redundant degree of freedom N_f = n n^T, so ||N_f phi|| = |n . phi|, phi = 10 deg/s * a.
    let phi_max = 10f64.to_radians();
    let expected = -(n[0] * action[0] + n[1] * action[1] + n[2] * action[2]).abs() * phi_max;
    let t = env.step(&action, &mut obs).unwrap();
    assert!((t.info.motion_reward - expected).abs() < 1e-12, "{} vs {expected}", t.info.motion_reward);
    assert!((t.reward - (10.0 * t.info.obstacle_reward + 0.3 * expected)).abs() < 1e-12);
}

/// Runs full speed along `sign * n` until the episode ends; returns the last transition.
fn walk(env: &mut NullSpaceEnv<FixedEpisode>, sign: f64) -> spacebot_rl::Transition {
    let mut obs = vec![0.0; 14];
    env.reset(0, &mut obs).unwrap();
    loop {
        let n = env.simulator().jacobian().null_vector().unwrap();
        let action = [sign * n[0].signum(), sign * n[1].signum(), sign * n[2].signum()];
        let t = env.step(&action, &mut obs).unwrap();
        if t.terminated || t.truncated {
            return t;
        }
    }
}

#[test]
fn success_and_collision_terminate_and_running_out_of_steps_truncates() {
    let (source, _) = episode(0.01, 1.0);
    let mut env = NullSpaceEnv::new(EnvConfig::default(), source).unwrap();
    let a = walk(&mut env, 1.0);
    let b = walk(&mut env, -1.0);
    // One direction along the self-motion curve moves link 2 away from the obstacle, the other into it.
    let (success, collision) = if a.info.success { (a, b) } else { (b, a) };
    assert!(success.terminated && !success.truncated && success.info.success && !success.info.collision);
    assert!(success.info.min_clearance > 0.02);
    assert!(collision.terminated && !collision.truncated && collision.info.collision && !collision.info.success);
    // The collision step pays r_c = -100 on top of lambda_1 r_o (r_o = -1 for the touching link).
    assert!(collision.reward <= -100.0 - 10.0 + 1e-9, "{}", collision.reward);
    // Stepping a finished episode is an error until the next reset.
    assert!(matches!(env.step(&[0.0; 3], &mut [0.0; 14]), Err(Error::EpisodeOver)));

    let (source, _) = episode(0.01, 1.0);
    let mut short = NullSpaceEnv::new(EnvConfig { max_steps: 5, ..EnvConfig::default() }, source).unwrap();
    let mut obs = vec![0.0; 14];
    short.reset(1, &mut obs).unwrap();
    for step in 1..=5 {
        let t = short.step(&[0.0; 3], &mut obs).unwrap();
        assert!(!t.terminated);
        assert_eq!(t.truncated, step == 5);
    }
}

#[test]
fn bad_actions_are_typed_errors() {
    let (source, _) = episode(0.01, 1.0);
    let mut env = NullSpaceEnv::new(EnvConfig::default(), source).unwrap();
    let mut obs = vec![0.0; 14];
    env.reset(0, &mut obs).unwrap();
    assert!(matches!(env.step(&[0.0; 2], &mut obs), Err(Error::DimensionMismatch { expected: 3, got: 2, .. })));
    assert!(matches!(env.step(&[0.0, f64::NAN, 0.0], &mut obs), Err(Error::NonFinite { index: 1, .. })));
    assert!(env.reset(0, &mut [0.0; 13]).is_err());
}

#[test]
fn a_repeated_action_is_that_many_single_steps_summed() {
    // Second formulation: an environment holding each action for k periods against one taking a step per
    // period with the same action k times: same observations, summed rewards, same ends.
    for (k, action) in [(4, [0.7, -0.4, 0.2]), (3, [-0.9, 0.5, 0.8])] {
        let (source, _) = episode(0.01, 1.0);
        let mut single = NullSpaceEnv::new(EnvConfig::default(), source.clone()).unwrap();
        let mut held = NullSpaceEnv::new(EnvConfig { action_repeat: k, ..EnvConfig::default() }, source).unwrap();
        let (mut a, mut b) = (vec![0.0; 14], vec![0.0; 14]);
        single.reset(0, &mut a).unwrap();
        held.reset(0, &mut b).unwrap();
        let mut decisions = 0;
        let periods = loop {
            let t = held.step(&action, &mut b).unwrap();
            decisions += 1;
            let (mut reward, mut last) = (0.0, None);
            for _ in 0..k {
                let s = single.step(&action, &mut a).unwrap();
                reward += s.reward;
                last = Some(s);
                if s.terminated || s.truncated {
                    break;
                }
            }
            let s = last.unwrap();
            assert_eq!(a, b, "observation after decision {decisions}");
            assert!((reward - t.reward).abs() <= 1e-9 * reward.abs().max(1.0), "{reward} vs {}", t.reward);
            assert_eq!((s.terminated, s.truncated, s.info.steps), (t.terminated, t.truncated, t.info.steps));
            if t.terminated || t.truncated {
                break t.info.steps;
            }
        };
        // The episode ended inside a decision or at its end, and took ceil(periods / k) decisions.
        assert!(decisions > 1);
        assert_eq!(decisions, periods.div_ceil(k), "k = {k}");
    }
    assert!(NullSpaceEnv::new(EnvConfig { action_repeat: 0, ..EnvConfig::default() }, episode(0.01, 1.0).0).is_err());
}

#[test]
fn the_success_reward_is_paid_in_the_step_that_ends_in_success() {
    let reward = RewardConfig { success_reward: 50.0, ..RewardConfig::default() };
    let mut outcomes = Vec::new();
    for sign in [1.0, -1.0] {
        let (source, _) = episode(0.01, 1.0);
        let mut paper = NullSpaceEnv::new(EnvConfig::default(), source.clone()).unwrap();
        let mut bonus = NullSpaceEnv::new(EnvConfig { reward, ..EnvConfig::default() }, source).unwrap();
        let (ta, tb) = (walk(&mut paper, sign), walk(&mut bonus, sign));
        let paid = if ta.info.success { 50.0 } else { 0.0 };
        assert!((tb.reward - ta.reward - paid).abs() < 1e-9, "{sign}: {} vs {}", tb.reward, ta.reward);
        outcomes.push(ta.info.success);
    }
    // One way succeeds, the other collides (and is paid nothing extra).
    assert_eq!(outcomes.iter().filter(|s| **s).count(), 1);
}
