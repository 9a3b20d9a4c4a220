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
fn the_generic_generator_draws_the_planar_episodes_exactly() {
    let robot = spacebot_dyn::FreeFloatingRobot::new(spacebot_dyn::ParameterSet::Paper.description()).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    for distribution in [Distribution::Free, Distribution::NearStart] {
        for obstacles in [1, 3] {
            let planar = generate(&robot, &geometry, distribution, 40, obstacles, 11).unwrap();
            let generic = generate_for::<Planar>(&robot, &geometry, distribution, 40, obstacles, 11).unwrap();
            assert_eq!(serde_json::to_string(&planar).unwrap(), serde_json::to_string(&generic).unwrap());
        }
    }
}

#[test]
fn spatial_requests_that_cannot_be_drawn_are_named() {
    let robot = spacebot7();
    let geometry = SpatialGeometry::new(&robot).unwrap();
    let moving = generate_for::<Spatial>(&robot, &geometry, Distribution::Moving, 2, 1, 0).unwrap_err().to_string();
    assert!(moving.contains("moving") && moving.contains("planar"), "{moving}");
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
