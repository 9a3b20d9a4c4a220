//! The spatial episode distributions (docs/decisions.md, "Spatial episodes"): every episode obeys the
//! rules it was drawn by, checked here with parry3d-f64's distances as the independent truth; the
//! generic generator draws the planar robot's episodes exactly as the planar one does; bad requests are
//! named.

use parry3d_f64::math::{Pose, Vector as PVec};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Shape as PShape};
use spacebot_dyn::math::{Iso3, Real, Vec3};
use spacebot_dyn::spatial::{Shape, SpatialFrames, SpatialRobot};
use spacebot_geom::spatial::{SpatialGeometry, to_parry_pose};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::episodes::{Distribution, EpisodeSet, generate, generate_for};
use spacebot_planner::kind::{Planar, RobotKind, Spatial};

fn spacebot7() -> SpatialRobot {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    SpatialRobot::from_urdf(&root.join("robots/spacebot7.urdf"), None).unwrap()
}

fn p(v: &Vec3) -> PVec {
    PVec::new(v.x, v.y, v.z)
}

/// Body `k`'s shapes in the world as parry3d poses and shapes.
fn parry_shapes(robot: &SpatialRobot, frames: &SpatialFrames, k: usize) -> Vec<(Pose, Box<dyn PShape>)> {
    robot
        .shapes(k)
        .iter()
        .map(|shape| -> (Pose, Box<dyn PShape>) {
            match *shape {
                Shape::Capsule { a, b, radius } => (
                    Pose::identity(),
                    Box::new(Capsule::new(p(&frames.point_on(k, &a)), p(&frames.point_on(k, &b)), radius)),
                ),
                Shape::Sphere { center, radius } => {
                    (Pose::from_translation(p(&frames.point_on(k, &center))), Box::new(Ball::new(radius)))
                }
                Shape::Cuboid { pose, half_extents } => {
                    (to_parry_pose(&(frames.body[k] * pose)), Box::new(Cuboid::new(p(&half_extents))))
                }
            }
        })
        .collect()
}

/// parry3d's distance from a sphere to body `k`, m (0 on contact).
fn sphere_to_body(robot: &SpatialRobot, frames: &SpatialFrames, k: usize, centre: &Vec3, radius: Real) -> Real {
    let ball = Ball::new(radius);
    let at = Pose::from_translation(p(centre));
    parry_shapes(robot, frames, k)
        .iter()
        .map(|(pose, shape)| query::distance(pose, shape.as_ref(), &at, &ball).unwrap().distance)
        .fold(Real::INFINITY, Real::min)
}

/// parry3d's distance between bodies `k` and `l`, m.
fn body_to_body(robot: &SpatialRobot, frames: &SpatialFrames, k: usize, l: usize) -> Real {
    let (a, b) = (parry_shapes(robot, frames, k), parry_shapes(robot, frames, l));
    let mut best = Real::INFINITY;
    for (pa, sa) in &a {
        for (pb, sb) in &b {
            best = best.min(query::distance(pa, sa.as_ref(), pb, sb.as_ref()).unwrap().distance);
        }
    }
    best
}

#[test]
fn spatial_episodes_obey_their_rules_by_an_independent_distance() {
    let robot = spacebot7();
    let geometry = SpatialGeometry::new(&robot).unwrap();
    let settings = &robot.description().settings;
    let (safe, radius) = (settings.safe_distance, settings.obstacle_radius);
    let home = robot
        .frames(&spacebot_dyn::spatial::SpatialState::new(Iso3::identity(), spacebot_dyn::math::JointVector::zeros(7)))
        .unwrap();
    let n = robot.bodies();
    let checked: Vec<(usize, usize)> = (0..n)
        .flat_map(|k| (k + 2..n).map(move |l| (k, l)))
        .filter(|&(k, l)| body_to_body(&robot, &home, k, l) >= 0.01)
        .collect();
    // The rule checks most pairs; on spacebot7 the capsules two bodies apart across a 5 cm body overlap
    // at home and are skipped (links 2 and 4, 4 and 6).
    assert_eq!(checked.len(), 19, "{checked:?}");
    assert!(!checked.contains(&(2, 4)) && !checked.contains(&(4, 6)), "{checked:?}");
    let centre: Vec<Real> = settings.q_m0_deg.clone().unwrap().iter().map(|v| v.to_radians()).collect();
    for (distribution, obstacles) in [(Distribution::Free, 1), (Distribution::NearStart, 2)] {
        let set = generate_for::<Spatial>(&robot, &geometry, distribution, 12, obstacles, 3).unwrap();
        assert_eq!(set.episodes.len(), 12);
        assert!(set.rejections.self_intersection + set.rejections.no_link_within_safe_distance > 0);
        for e in &set.episodes {
            assert_eq!(e.base, [0.0; 6]);
            let q = spacebot_dyn::math::JointVector::from_column_slice(&e.q);
            assert!(robot.within_limits(&q));
            if distribution == Distribution::NearStart {
                assert!(e.q.iter().zip(&centre).all(|(v, c)| (v - c).abs() <= 45f64.to_radians() + 1e-12));
            }
            let frames = robot.frames(&e.state()).unwrap();
            for &(k, l) in &checked {
                assert!(body_to_body(&robot, &frames, k, l) >= 0.01, "bodies {k} and {l} touch: {:?}", e.q);
            }
            assert_eq!(e.obstacles.len(), obstacles);
            for o in &e.obstacles {
                let c = Vec3::new(o[0], o[1], o[2]);
                let d: Vec<Real> = (0..n).map(|k| sphere_to_body(&robot, &frames, k, &c, radius)).collect();
                assert!(d.iter().all(|v| *v > 0.0), "an obstacle touches the robot: {d:?}");
                assert!(d[1..].iter().any(|v| *v < safe), "no link within d_s: {d:?}");
                let ee = robot.description().end_effector_body;
                assert!(d[ee] > safe, "within d_s of the end-effector's body: {d:?}");
            }
        }
        // The file's form round-trips, with the spatial base pose and 3-D centres.
        let text = serde_json::to_string(&set).unwrap();
        assert_eq!(EpisodeSet::<Spatial>::parse(&text).unwrap(), set);
        assert!(EpisodeSet::<Planar>::parse(&text).is_err(), "a spatial set read as planar");
    }
}

#[test]
fn spatial_moving_episodes_obey_the_moving_rule_by_an_independent_distance() {
    use spacebot_planner::lspb::ObstacleMotion;
    use spacebot_planner::moving::{CROSSING, DURATION, LINE_LENGTH, SPEED};
    use spacebot_planner::{Simulator, TaskSpec, ZeroPolicy};
    let robot = spacebot7();
    let geometry = SpatialGeometry::new(&robot).unwrap();
    let settings = &robot.description().settings;
    let (safe, radius) = (settings.safe_distance, settings.obstacle_radius);
    let ee = robot.description().end_effector_body;
    let n = robot.bodies();
    let set = generate_for::<Spatial>(&robot, &geometry, Distribution::Moving, 8, 2, 5).unwrap();
    assert_eq!(set.episodes.len(), 8);
    assert!(set.rejections.task_not_trackable + set.rejections.near_robot_at_start > 0);
    for e in &set.episodes {
        let start = robot.frames(&e.state()).unwrap();
        let x0 = start.end_effector.translation.vector;
        // The line: from the start point, of the rule's length and duration, the orientation held.
        let Some(TaskSpec::Line { end, duration, blend, end_rpy_deg }) = e.task else { panic!("{:?}", e.task) };
        let length = (Vec3::new(end[0], end[1], end[2]) - x0).norm();
        assert!((LINE_LENGTH.0..LINE_LENGTH.1).contains(&length), "{length}");
        assert!((DURATION.0..DURATION.1).contains(&duration) && (blend - 0.2 * duration).abs() < 1e-12);
        assert!(end_rpy_deg.is_none());
        // The run without avoidance and without obstacles stays on its line with the pose held.
        let scenario = e.scenario(robot.description(), 0);
        let steps = scenario.steps;
        assert_eq!(steps, (duration / 0.1).ceil() as usize);
        let mut bare = scenario.clone();
        bare.obstacles.clear();
        let (outcome, trace) = Simulator::new(bare).unwrap().run(&mut ZeroPolicy).unwrap();
        assert!(outcome.max_ee_error < 1e-3 && outcome.limit_steps == 0, "{outcome:?}");
        let error = trace.column("orientation_error").unwrap();
        assert!(error.iter().all(|v| *v < 1e-3), "the orientation drifts");
        // Each sphere: at constant speed within the rule's, starting clear of d_s of every body, never
        // within d_s of the end-effector's body along the run (parry3d on the CSV's poses).
        let states: Vec<_> = (0..trace.rows())
            .map(|i| {
                let row = trace.row(i);
                let at = |name: &str| row[trace.columns().iter().position(|c| c == name).unwrap()];
                let rotation = spacebot_dyn::math::Quat::from_quaternion(nalgebra::Quaternion::new(
                    at("qw_b"),
                    at("qx_b"),
                    at("qy_b"),
                    at("qz_b"),
                ));
                let base = Iso3::from_parts(Vec3::new(at("x_b"), at("y_b"), at("z_b")).into(), rotation);
                let q = (1..=7).map(|j| at(&format!("q{j}"))).collect::<Vec<_>>();
                robot.frames(&spacebot_dyn::spatial::SpatialState::new(base, q.into())).unwrap()
            })
            .collect();
        assert_eq!(e.motions.len(), 2);
        for m in &e.motions {
            let ObstacleMotion::Linear { start: a, end: b, duration: d } = *m else { panic!("{m:?}") };
            assert_eq!(d, duration);
            let (a, b) = (Vec3::new(a[0], a[1], a[2]), Vec3::new(b[0], b[1], b[2]));
            let speed = (b - a).norm() / d;
            assert!((SPEED.0 - 1e-12..SPEED.1 + 1e-12).contains(&speed), "{speed}");
            assert!((0..n).all(|k| sphere_to_body(&robot, &start, k, &a, radius) > safe), "starts within d_s");
            for (k, frames) in states.iter().enumerate() {
                let centre = a + (b - a) * (k as Real * 0.1 / d);
                assert!(sphere_to_body(&robot, frames, ee, &centre, radius) > safe, "near the end-effector at {k}");
            }
            // It crosses a link of the run without avoidance inside the crossing window.
            let touching = states.iter().enumerate().find(|(k, frames)| {
                let centre = a + (b - a) * (*k as Real * 0.1 / d);
                (1..n).any(|l| sphere_to_body(&robot, frames, l, &centre, radius) == 0.0)
            });
            let (k, _) = touching.expect("the sphere never reaches the arm held still");
            assert!(k as Real <= CROSSING.1 * steps as Real + 1.0, "{k} of {steps}");
        }
        // The definition: without avoidance it collides.
        let (outcome, _) = Simulator::new(scenario).unwrap().run(&mut ZeroPolicy).unwrap();
        assert!(outcome.collided());
    }
    // The same seed draws the same set; the file's form round-trips.
    let again = generate_for::<Spatial>(&robot, &geometry, Distribution::Moving, 8, 2, 5).unwrap();
    assert_eq!(again, set);
    assert_eq!(EpisodeSet::<Spatial>::parse(&serde_json::to_string(&set).unwrap()).unwrap(), set);
}

#[test]
fn the_generic_generator_draws_the_planar_episodes_exactly() {
    let robot = spacebot_dyn::FreeFloatingRobot::new(spacebot_dyn::ParameterSet::Paper.description()).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    for distribution in [Distribution::Free, Distribution::NearStart, Distribution::Moving] {
        for obstacles in [1, 3] {
            let count = if distribution == Distribution::Moving { 10 } else { 40 };
            let planar = generate(&robot, &geometry, distribution, count, obstacles, 11).unwrap();
            let generic = generate_for::<Planar>(&robot, &geometry, distribution, count, obstacles, 11).unwrap();
            assert_eq!(serde_json::to_string(&planar).unwrap(), serde_json::to_string(&generic).unwrap());
        }
    }
}

#[test]
fn spatial_requests_that_cannot_be_drawn_are_named() {
    let robot = spacebot7();
    let geometry = SpatialGeometry::new(&robot).unwrap();
    let e5 = generate_for::<Spatial>(&robot, &geometry, Distribution::E5Family, 2, 1, 0).unwrap_err().to_string();
    assert!(e5.contains("e5-family") && e5.contains("planar"), "{e5}");
    let mut description = robot.description().clone();
    description.settings.q_m0_deg = None;
    let bare = SpatialRobot::new(description.clone()).unwrap();
    let near = generate_for::<Spatial>(&bare, &geometry, Distribution::NearStart, 2, 1, 0).unwrap_err().to_string();
    assert!(near.contains("q_m0_deg"), "{near}");
    description.settings.q_m0_deg = Some(vec![0.0; 6]);
    let short = SpatialRobot::new(description.clone()).unwrap_err().to_string();
    assert!(short.contains("q_m0_deg"), "{short}");
    description.settings.q_m0_deg = Some(vec![0.0, 0.0, 0.0, 200.0, 0.0, 0.0, 0.0]);
    let beyond = SpatialRobot::new(description).unwrap_err().to_string();
    assert!(beyond.contains("q_m0_deg") && beyond.contains("limits"), "{beyond}");
    assert_eq!(Spatial::near_start_centre(robot.description(), 7).unwrap().len(), 7);
}
