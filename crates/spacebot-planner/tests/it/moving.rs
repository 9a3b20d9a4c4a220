//! The `moving` distribution: every accepted episode needs avoidance (the run without it collides) and
//! admits it in principle (no obstacle near the end-effector's line, none near the robot at the start,
//! a line the arm tracks without a joint limit or a singularity).

use spacebot_dyn::math::Vec2;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{Clearances, GeometryConfig, RobotGeometry};
use spacebot_planner::episodes::{Distribution, EpisodeSet, generate};
use spacebot_planner::moving::{DURATION, LINE_LENGTH, SPEED};
use spacebot_planner::{ObstacleMotion, Simulator, TaskSpec, Termination, ZeroPolicy};

/// Distance from `p` to segment `[a, b]`, written out again (an independent check of the generator's).
fn to_segment(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

#[test]
fn every_moving_episode_collides_without_avoidance_and_could_be_avoided() {
    let description = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(description.clone()).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let safe = geometry.config().safe_distance;
    for obstacles in 1..=3 {
        let set = generate(&robot, &geometry, Distribution::Moving, 12, obstacles, 40 + obstacles as u64).unwrap();
        assert_eq!(set.episodes.len(), 12);
        for e in &set.episodes {
            assert!(e.is_moving());
            assert_eq!((e.obstacles.len(), e.motions.len()), (obstacles, obstacles));
            let Some(TaskSpec::Line { end, duration, blend, .. }) = e.task else {
                panic!("a moving episode has a line")
            };
            assert!((DURATION.0..DURATION.1).contains(&duration) && (blend - 0.2 * duration).abs() < 1e-12);
            let frames = robot.frames(&e.state()).unwrap();
            let (x0, x1) = (frames.end_effector, Vec2::new(end[0], end[1]));
            assert!((LINE_LENGTH.0..LINE_LENGTH.1).contains(&(x1 - x0).norm()));
            let mut clearances = Clearances::new(&robot);
            for (m, start) in e.motions.iter().zip(&e.obstacles) {
                let ObstacleMotion::Linear { start: a, end: b, duration: d } = *m else { panic!("constant speed") };
                assert_eq!(a, *start);
                assert_eq!(d, duration);
                let (a, b) = (Vec2::new(a[0], a[1]), Vec2::new(b[0], b[1]));
                assert!((SPEED.0..SPEED.1).contains(&((b - a).norm() / duration)));
                // Far from the robot at the start, and from every point of the end-effector's line.
                geometry.compute(&frames, &[spacebot_geom::Obstacle::new(a, 0.005).unwrap()], &mut clearances).unwrap();
                assert!(clearances.min_clearance() > safe);
                for k in 0..=100 {
                    let p = a + (b - a) * (k as f64 / 100.0);
                    assert!(to_segment(p, x0, x1) - 0.005 > safe, "an obstacle's path nears the line");
                }
            }
            // Without avoidance it collides before the line ends.
            let mut sim = Simulator::new(e.scenario(&description, 600)).unwrap();
            let (outcome, _) = sim.run(&mut ZeroPolicy).unwrap();
            assert_eq!(outcome.termination, Termination::Collision);
            assert!(outcome.steps < (duration / 0.1).ceil() as usize);
            // Without the obstacles the arm tracks its line to the end, no joint stopped.
            let mut bare = e.clone();
            bare.obstacles.clear();
            bare.motions.clear();
            let mut sim = Simulator::new(bare.scenario(&description, 600)).unwrap();
            let (free, _) = sim.run(&mut ZeroPolicy).unwrap();
            assert_eq!(free.termination, Termination::Timeout);
            assert_eq!((free.limit_steps, free.singular_steps), (0, 0));
            assert!(free.max_ee_error < 1e-3);
            assert!((sim.jacobian().frames().end_effector - x1).norm() < 1e-3, "the line is reached");
        }
        // episodes.json keeps the task and the motions, bit for bit.
        let back = EpisodeSet::from_json_str(&serde_json::to_string(&set).unwrap()).unwrap();
        assert_eq!(back, set);
    }
}

#[test]
fn moving_episode_files_are_checked() {
    let description = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(description).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let set = generate(&robot, &geometry, Distribution::Moving, 1, 1, 3).unwrap();
    let text = serde_json::to_string(&set).unwrap();
    // One motion too many, a negative duration: refused with the episode named.
    let mut extra = set.clone();
    let first = extra.episodes[0].motions[0];
    extra.episodes[0].motions.push(first);
    assert!(EpisodeSet::from_json_str(&serde_json::to_string(&extra).unwrap()).is_err());
    let negative = text.replacen("\"duration\":", "\"duration\":-", 1);
    let err = EpisodeSet::from_json_str(&negative).unwrap_err().to_string();
    assert!(err.contains("episode 0"), "{err}");
    // A static file of before reads as static episodes.
    let old = r#"{"distribution": "free", "seed": 0, "units": "m, rad", "episodes": [{"base": [-0.2, 0, 0], "q": [0.1, 0.2, 0.3], "obstacles": [[0.1, 0.1]]}]}"#;
    let set = EpisodeSet::from_json_str(old).unwrap();
    assert!(!set.episodes[0].is_moving());
}

#[test]
fn the_e5_family_is_the_paper_scenario_and_its_neighbours_that_still_collide() {
    use spacebot_planner::moving::{E5_DURATION_SPREAD, E5_POINT_SPREAD};
    use spacebot_planner::{PAPER_DYNAMIC_DURATION, Scenario};
    let description = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(description.clone()).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let set = generate(&robot, &geometry, Distribution::E5Family, 20, 1, 0).unwrap();
    let e5 = Scenario::paper_dynamic();
    // The first member of set 0 is E5 itself.
    let first = &set.episodes[0];
    assert_eq!(Some(e5.task), first.task);
    assert_eq!(vec![e5.obstacles[0].motion], first.motions);
    let ObstacleMotion::Linear { start: a0, end: b0, .. } = e5.obstacles[0].motion else { unreachable!() };
    for e in &set.episodes {
        let Some(TaskSpec::Line { duration, .. }) = e.task else { unreachable!() };
        assert!((duration / PAPER_DYNAMIC_DURATION - 1.0).abs() <= E5_DURATION_SPREAD);
        let ObstacleMotion::Linear { start, end, duration: d } = e.motions[0] else { unreachable!() };
        assert!((d / PAPER_DYNAMIC_DURATION - 1.0).abs() <= E5_DURATION_SPREAD);
        for k in 0..2 {
            assert!((start[k] - a0[k]).abs() <= E5_POINT_SPREAD && (end[k] - b0[k]).abs() <= E5_POINT_SPREAD);
        }
        let mut sim = Simulator::new(e.scenario(&description, 600)).unwrap();
        assert!(sim.run(&mut ZeroPolicy).unwrap().0.collided(), "kept only if it collides without avoidance");
    }
    // Other sets draw other neighbours and hold no copy of E5.
    let other = generate(&robot, &geometry, Distribution::E5Family, 5, 1, 1).unwrap();
    assert!(other.episodes.iter().all(|e| e.motions[0] != e5.obstacles[0].motion));
}
