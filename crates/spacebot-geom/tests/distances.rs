//! Clearances against closed-form point-to-segment and point-to-box distances.

use nalgebra::{Vector2, Vector3};
use proptest::prelude::*;
use spacebot_dyn::math::{JointVector, Vec2};
use spacebot_dyn::{Frames, FreeFloatingRobot, ParameterSet, RobotState};
use spacebot_geom::{Clearances, GeometryConfig, Obstacle, RobotGeometry};

/// Distance from `p` to the segment `[a, b]`, by the textbook formula.
fn point_segment(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

/// Signed distance from `p` to a square of half-size `h` centred at `c` and rotated by `theta`:
/// positive outside, minus the depth inside.
fn point_box(p: Vec2, c: Vec2, theta: f64, h: f64) -> f64 {
    let d = p - c;
    let local = Vector2::new(theta.cos() * d.x + theta.sin() * d.y, -theta.sin() * d.x + theta.cos() * d.y);
    let q = Vector2::new(local.x.abs() - h, local.y.abs() - h);
    let outside = Vector2::new(q.x.max(0.0), q.y.max(0.0)).norm();
    outside + q.x.max(q.y).min(0.0)
}

fn setup(q_deg: [f64; 3], base: [f64; 3]) -> (FreeFloatingRobot, Frames) {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let state = RobotState::from_degrees(Vector3::new(base[0], base[1], base[2]), &q_deg);
    let frames = robot.frames(&state).unwrap();
    (robot, frames)
}

proptest! {
    // Failures print their minimal input; no regression file is written into the source tree.
    #![proptest_config(ProptestConfig { cases: 2000, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn clearances_equal_closed_form_distances_minus_radii(
        q1 in -120.0..120.0f64, q2 in -160.0..160.0f64, q3 in -160.0..160.0f64,
        theta in -3.1..3.1f64,
        ox in -0.5..0.5f64, oy in -0.5..0.5f64,
        radius in 0.0..0.02f64, link_radius in 0.0..0.01f64,
    ) {
        let (robot, frames) = setup([q1, q2, q3], [-0.2, 0.0, theta]);
        let geometry = RobotGeometry::new(GeometryConfig { link_radius, ..GeometryConfig::default() }).unwrap();
        let centre = Vector2::new(ox, oy);
        let obstacle = Obstacle::new(centre, radius).unwrap();
        let mut out = Clearances::new(&robot);
        geometry.compute(&frames, &[obstacle], &mut out).unwrap();
        let base = point_box(centre, frames.base_position(), theta, 0.05) - radius;
        prop_assert!((out.component(0).signed_distance - base).abs() < 1e-12);
        for i in 1..=3 {
            let (a, b) = frames.link_segment(i);
            let expected = point_segment(centre, a, b) - radius - link_radius;
            let c = out.component(i);
            prop_assert!((c.signed_distance - expected).abs() < 1e-12, "link {} {} vs {}", i, c.signed_distance, expected);
            prop_assert!((c.clearance - expected.max(0.0)).abs() < 1e-12);
            if expected.abs() > 1e-12 {
                prop_assert_eq!(c.collides(), expected < 0.0);
            }
            // p_i has the clearance as its length up to the sensing range, and joins the two closest points.
            prop_assert!((c.p.norm() - expected.clamp(0.0, 0.1)).abs() < 1e-12);
            if expected > 0.0 {
                prop_assert!(((c.obstacle_point - c.robot_point).norm() - expected).abs() < 1e-12);
                prop_assert!((c.obstacle_point - centre).norm() - radius < 1e-12);
            }
        }
    }

    #[test]
    fn the_bounded_minimum_is_the_exact_minimum_bit_for_bit(
        q1 in -120.0..120.0f64, q2 in -160.0..160.0f64, q3 in -160.0..160.0f64,
        theta in -3.1..3.1f64, link_radius in 0.0..0.01f64,
        centres in proptest::collection::vec((-0.4..0.4f64, -0.4..0.4f64, 0.0..0.02f64), 0..12),
    ) {
        let (robot, frames) = setup([q1, q2, q3], [-0.2, 0.0, theta]);
        let geometry = RobotGeometry::new(GeometryConfig { link_radius, ..GeometryConfig::default() }).unwrap();
        let obstacles: Vec<Obstacle> =
            centres.iter().map(|&(x, y, r)| Obstacle::new(Vector2::new(x, y), r).unwrap()).collect();
        let mut out = Clearances::new(&robot);
        geometry.compute(&frames, &obstacles, &mut out).unwrap();
        let exact = out.components().iter().map(|c| c.signed_distance).fold(f64::INFINITY, f64::min);
        let bounded = geometry.min_signed_distance(&frames, &obstacles).unwrap();
        prop_assert_eq!(exact.to_bits(), bounded.to_bits(), "{} vs {}", exact, bounded);
    }
}

#[test]
fn with_several_obstacles_the_nearest_wins() {
    let (robot, frames) = setup([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]);
    // Arm along +x: link 1 on [0.05, 0.15], link 2 on [0.15, 0.25], link 3 on [0.25, 0.35] (y = 0).
    let obstacles = [
        Obstacle::new(Vector2::new(0.10, 0.050), 0.005).unwrap(),
        Obstacle::new(Vector2::new(0.12, -0.020), 0.005).unwrap(),
        Obstacle::new(Vector2::new(0.30, 0.040), 0.005).unwrap(),
    ];
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let mut out = Clearances::new(&robot);
    geometry.compute(&frames, &obstacles, &mut out).unwrap();
    assert_eq!(out.component(1).nearest, Some(1));
    assert!((out.component(1).clearance - 0.015).abs() < 1e-12);
    assert!((out.component(1).p - Vector2::new(0.0, -0.015)).norm() < 1e-12);
    assert_eq!(out.component(3).nearest, Some(2));
    assert!((out.component(3).clearance - 0.035).abs() < 1e-12);
    assert!((out.min_clearance() - 0.015).abs() < 1e-12);
    assert!(!out.all_clear(0.02));
    assert!(out.all_clear(0.01));
    // The order of the obstacles does not matter.
    let reversed: Vec<Obstacle> = obstacles.iter().rev().copied().collect();
    let mut again = Clearances::new(&robot);
    geometry.compute(&frames, &reversed, &mut again).unwrap();
    for i in 0..=3 {
        assert_eq!(again.component(i).clearance, out.component(i).clearance);
    }
}

#[test]
fn distance_vectors_saturate_at_the_sensing_range_and_default_without_obstacles() {
    let (robot, frames) = setup([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]);
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let mut out = Clearances::new(&robot);
    geometry.compute(&frames, &[], &mut out).unwrap();
    let mut p = [0.0; 8];
    out.write_p(&mut p).unwrap();
    assert_eq!(p, [0.1, 0.0, 0.1, 0.0, 0.1, 0.0, 0.1, 0.0]);
    assert!(out.components().iter().all(|c| c.nearest.is_none() && c.clearance.is_infinite()));
    assert!(!out.collision());
    // An obstacle 0.3 m above link 2's midpoint: clearance 0.295 m, p saturated to 0.1 m pointing up.
    geometry.compute(&frames, &[Obstacle::new(Vector2::new(0.2, 0.3), 0.005).unwrap()], &mut out).unwrap();
    assert!((out.component(2).clearance - 0.295).abs() < 1e-12);
    assert!((out.component(2).p - Vector2::new(0.0, 0.1)).norm() < 1e-12);
    assert!(out.write_p(&mut [0.0; 6]).is_err());
}

#[test]
fn overlap_is_a_collision_with_zero_distance_vector() {
    let (robot, frames) = setup([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]);
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let mut out = Clearances::new(&robot);
    // Touching link 3 from above, and inside the base.
    let obstacles = [
        Obstacle::new(Vector2::new(0.3, 0.004), 0.005).unwrap(),
        Obstacle::new(Vector2::new(0.01, 0.0), 0.005).unwrap(),
    ];
    geometry.compute(&frames, &obstacles, &mut out).unwrap();
    assert!(out.collision());
    assert!(out.component(3).collides() && out.component(3).p == Vector2::zeros());
    assert!((out.component(3).signed_distance - -0.001).abs() < 1e-12);
    // Centre 0.04 m inside the base's edge: depth 0.04 m plus the radius.
    assert!((out.component(0).signed_distance - -0.045).abs() < 1e-12);
    assert!(geometry.any_collision(&frames, &obstacles));
    assert!(!geometry.any_collision(&frames, &[Obstacle::new(Vector2::new(0.3, 0.2), 0.005).unwrap()]));
}

#[test]
fn bad_obstacles_settings_and_buffers_are_typed_errors() {
    let (robot, frames) = setup([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]);
    assert!(matches!(
        Obstacle::new(Vector2::new(f64::NAN, 0.0), 0.005),
        Err(spacebot_geom::Error::InvalidObstacle { .. })
    ));
    assert!(matches!(Obstacle::new(Vector2::zeros(), -1.0), Err(spacebot_geom::Error::InvalidObstacle { .. })));
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let bad = [
        Obstacle::new(Vector2::zeros(), 0.005).unwrap(),
        Obstacle { center: Vector2::new(0.0, f64::INFINITY), radius: 0.005 },
    ];
    let mut out = Clearances::new(&robot);
    assert!(matches!(
        geometry.compute(&frames, &bad, &mut out),
        Err(spacebot_geom::Error::InvalidObstacle { index: 1, .. })
    ));
    let mut wrong = Clearances::with_components(3);
    assert!(matches!(
        geometry.compute(&frames, &[], &mut wrong),
        Err(spacebot_geom::Error::DimensionMismatch { expected: 4, got: 3 })
    ));
    for config in [
        GeometryConfig { sensing_range: 0.0, ..GeometryConfig::default() },
        GeometryConfig { link_radius: -0.1, ..GeometryConfig::default() },
        GeometryConfig { safe_distance: f64::NAN, ..GeometryConfig::default() },
    ] {
        assert!(matches!(RobotGeometry::new(config), Err(spacebot_geom::Error::InvalidConfig { .. })));
    }
    let _ = JointVector::zeros(1);
}
