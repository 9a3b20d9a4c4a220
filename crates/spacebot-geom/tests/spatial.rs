//! The spatial closed forms against parry3d-f64 on random capsules, spheres and boxes; the early-out
//! minimum against the full computation; saturation of `p_i`.

use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Capsule, Cuboid};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use spacebot_dyn::math::{Iso3, JointVector, Quat, Vec3};
use spacebot_dyn::spatial::{SpatialRobot, SpatialState};
use spacebot_geom::spatial::{
    SpatialClearances, SpatialGeometry, SphereObstacle, point_segment, segment_segment, to_parry_pose,
};

fn v(rng: &mut StdRng, s: f64) -> Vec3 {
    Vec3::new(rng.random_range(-s..s), rng.random_range(-s..s), rng.random_range(-s..s))
}

fn p(x: &Vec3) -> parry3d_f64::math::Vector {
    parry3d_f64::math::Vector::new(x.x, x.y, x.z)
}

#[test]
fn closed_forms_equal_parry3d_on_random_capsules_and_spheres() {
    let mut rng = StdRng::seed_from_u64(1);
    let id = parry3d_f64::math::Pose::identity();
    for i in 0..5000 {
        let (a, b) = (v(&mut rng, 1.0), v(&mut rng, 1.0));
        // Every tenth segment is degenerate, every tenth pair parallel.
        let b = if i % 10 == 0 { a } else { b };
        let (r1, r2) = (rng.random_range(0.0..0.1), rng.random_range(0.0..0.1));
        let c = v(&mut rng, 1.5);
        let (_, d) = point_segment(&c, &a, &b);
        let theirs =
            query::distance(&id, &Capsule::new(p(&a), p(&b), r1), &id.prepend_translation(p(&c)), &Ball::new(r2))
                .unwrap()
                .distance;
        let ours = (d - r1 - r2).max(0.0);
        assert!((ours - theirs).abs() < 1e-12, "capsule-sphere {ours} vs {theirs}");
        let (c0, c1) = (v(&mut rng, 1.0), v(&mut rng, 1.0));
        let c1 = if i % 10 == 5 { c0 + (b - a) * 0.7 } else { c1 };
        // The degenerate case against point_segment (checked against parry3d's ball above).
        let (x, y, d) = segment_segment(&a, &b, &c0, &c1);
        if i % 10 == 0 {
            let (_, d_point) = point_segment(&a, &c0, &c1);
            assert!((d - d_point).abs() < 1e-15);
            continue;
        }
        // The closest points lie on their segments and realise the distance.
        assert!(((x - y).norm() - d).abs() < 1e-15);
        assert!((point_segment(&x, &a, &b).1) < 1e-12 && (point_segment(&y, &c0, &c1).1) < 1e-12);
        // parry3d's closed form for segments (its capsule-capsule query goes through GJK, exact to about
        // 1e-8 only), less the radii.
        let segment = |x: &Vec3, y: &Vec3| parry3d_f64::shape::Segment::new(p(x), p(y));
        let theirs =
            (query::details::distance_segment_segment(&id, &segment(&a, &b), &segment(&c0, &c1)) - r1 - r2).max(0.0);
        let ours = (d - r1 - r2).max(0.0);
        assert!((ours - theirs).abs() < 1e-12, "capsule-capsule {ours} vs {theirs} at {i}");
    }
}

fn spacebot7() -> SpatialRobot {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/spacebot7.urdf");
    SpatialRobot::from_urdf(&path, None).unwrap()
}

fn random_state(robot: &SpatialRobot, rng: &mut StdRng) -> SpatialState {
    let q = JointVector::from_iterator(robot.joints(), (0..robot.joints()).map(|_| rng.random_range(-2.5..2.5)));
    SpatialState::new(Iso3::from_parts(v(rng, 0.5).into(), Quat::from_scaled_axis(v(rng, 1.5))), q)
}

#[test]
fn component_distances_equal_parry3d_and_the_early_out_equals_the_full_minimum() {
    let robot = spacebot7();
    let geometry = SpatialGeometry::new(&robot).unwrap();
    let mut out = SpatialClearances::new(&robot);
    let mut rng = StdRng::seed_from_u64(2);
    let mut inside_box = 0;
    for _ in 0..500 {
        let state = random_state(&robot, &mut rng);
        let frames = robot.frames(&state).unwrap();
        let count = rng.random_range(1..4);
        let obstacles: Vec<SphereObstacle> = (0..count)
            .map(|_| {
                SphereObstacle::new(frames.body[0].translation.vector + v(&mut rng, 1.2), rng.random_range(0.0..0.05))
                    .unwrap()
            })
            .collect();
        geometry.compute(&robot, &frames, &obstacles, &mut out).unwrap();
        // Each component against parry3d: the base box, the link capsules.
        for k in 0..robot.bodies() {
            let mut theirs = f64::INFINITY;
            for o in &obstacles {
                let ball_pose = parry3d_f64::math::Pose::from_translation(p(&o.center));
                let d = match robot.shapes(k)[0] {
                    spacebot_dyn::spatial::Shape::Cuboid { pose, half_extents } => {
                        let world = frames.body[k] * pose;
                        query::distance(
                            &to_parry_pose(&world),
                            &Cuboid::new(p(&half_extents)),
                            &ball_pose,
                            &Ball::new(o.radius),
                        )
                        .unwrap()
                    }
                    spacebot_dyn::spatial::Shape::Capsule { a, b, radius } => {
                        let (a, b) = (frames.point_on(k, &a), frames.point_on(k, &b));
                        let id = parry3d_f64::math::Pose::identity();
                        query::distance(&id, &Capsule::new(p(&a), p(&b), radius), &ball_pose, &Ball::new(o.radius))
                            .unwrap()
                    }
                    spacebot_dyn::spatial::Shape::Sphere { .. } => unreachable!("spacebot7 has no sphere"),
                };
                theirs = theirs.min(d.distance);
            }
            let c = out.component(k);
            assert!((c.clearance - theirs).abs() < 1e-12, "body {k}: {} vs {theirs}", c.clearance);
            inside_box += usize::from(k == 0 && c.signed_distance < 0.0);
            // p_i: the clearance's direction, saturated at the sensing range.
            assert!((c.p.norm() - c.clearance.min(0.1)).abs() < 1e-12);
        }
        let full = out.components().iter().map(|c| c.signed_distance).fold(f64::INFINITY, f64::min);
        let fast = geometry.min_signed_distance(&robot, &frames, &obstacles).unwrap();
        assert_eq!(fast.to_bits(), full.to_bits(), "{fast} vs {full}");
    }
    assert!(inside_box > 0, "no obstacle centre fell inside the base box: the signed branch went untested");
}

#[test]
fn no_obstacle_saturates_every_p_and_bad_obstacles_are_named() {
    let robot = spacebot7();
    let geometry = SpatialGeometry::new(&robot).unwrap();
    let frames = robot.frames(&random_state(&robot, &mut StdRng::seed_from_u64(3))).unwrap();
    let mut out = SpatialClearances::new(&robot);
    geometry.compute(&robot, &frames, &[], &mut out).unwrap();
    let mut p = vec![0.0; 3 * robot.bodies()];
    out.write_p(&mut p).unwrap();
    for k in 0..robot.bodies() {
        assert_eq!(&p[3 * k..3 * k + 3], &[0.1, 0.0, 0.0]);
    }
    assert!(out.write_p(&mut [0.0; 2]).is_err());
    assert!(SphereObstacle::new(Vec3::new(f64::NAN, 0.0, 0.0), 0.01).is_err());
    let bad = [SphereObstacle { center: Vec3::zeros(), radius: -1.0 }];
    let err = geometry.compute(&robot, &frames, &bad, &mut out).unwrap_err();
    assert!(err.to_string().contains("obstacle 0"), "{err}");
}
