//! LSPB profiles: continuity, rest at both ends, exact endpoints, typed errors.

use spacebot_planner::{Error, LspbProfile, ObstacleMotion};

#[test]
fn position_and_velocity_are_continuous_and_start_and_end_at_rest() {
    for (tf, tb) in [(10.0, 2.0), (37.55, 0.21 * 37.55), (1.0, 0.5), (3.0, 1e-3)] {
        let p = LspbProfile::new(tf, tb).unwrap();
        assert_eq!(p.position(0.0), 0.0);
        assert_eq!(p.position(tf), 1.0);
        assert_eq!(p.position(-1.0), 0.0);
        assert_eq!(p.position(tf + 1.0), 1.0);
        assert_eq!(p.velocity(0.0), 0.0);
        assert_eq!(p.velocity(tf), 0.0);
        // Continuity: no jump across a fine grid, in particular at the blend boundaries.
        let v_max = 1.0 / (tf - tb);
        let a_max = v_max / tb;
        let h = tf * 1e-6;
        let mut t = 0.0;
        while t < tf {
            let dp = (p.position(t + h) - p.position(t)).abs();
            let dv = (p.velocity(t + h) - p.velocity(t)).abs();
            assert!(dp <= v_max * h * (1.0 + 1e-9), "position jump at {t}");
            assert!(dv <= a_max * h * (1.0 + 1e-9), "velocity jump at {t}");
            t += tf / 997.0;
        }
        for boundary in [tb, tf - tb] {
            let (a, b) = (boundary - 1e-9, boundary + 1e-9);
            // Across 2e-9 s the position moves at most v_max * 2e-9 and the velocity a_max * 2e-9.
            assert!((p.position(a) - p.position(b)).abs() <= v_max * 2.1e-9);
            assert!((p.velocity(a) - p.velocity(b)).abs() <= a_max * 2.1e-9);
        }
        // Velocity is the derivative of position (central differences away from the kinks).
        for t in [0.3 * tb, 0.5 * tf, tf - 0.3 * tb] {
            let fd = (p.position(t + 1e-7) - p.position(t - 1e-7)) / 2e-7;
            assert!((fd - p.velocity(t)).abs() < 1e-6 * v_max.max(1.0));
        }
        // The cruise speed is 1 / (tf - tb), reached between the blends.
        assert!((p.velocity(tf / 2.0) - v_max).abs() < 1e-15);
        // Symmetry: s(t) + s(tf - t) = 1.
        assert!((p.position(0.3 * tf) + p.position(0.7 * tf) - 1.0).abs() < 1e-12);
    }
}

#[test]
fn bad_durations_and_blends_are_typed_errors() {
    for (tf, tb) in
        [(0.0, 0.0), (-1.0, 0.1), (f64::NAN, 0.1), (1.0, 0.0), (1.0, 0.6), (1.0, f64::INFINITY), (f64::INFINITY, 1.0)]
    {
        assert!(matches!(LspbProfile::new(tf, tb), Err(Error::InvalidProfile { .. })), "{tf} {tb}");
    }
    let bad = ObstacleMotion::Linear { start: [0.0, 0.0], end: [1.0, 0.0], duration: 0.0 };
    assert!(matches!(bad.validate(), Err(Error::InvalidProfile { field: "duration", .. })));
}

#[test]
fn obstacle_motions_hit_their_endpoints() {
    let linear = ObstacleMotion::Linear { start: [-0.094, 0.1], end: [-0.023, -0.01], duration: 30.0 };
    assert_eq!(linear.position(0.0), nalgebra::Vector2::new(-0.094, 0.1));
    assert!((linear.position(30.0) - nalgebra::Vector2::new(-0.023, -0.01)).norm() < 1e-15);
    assert!((linear.position(45.0) - nalgebra::Vector2::new(-0.023, -0.01)).norm() < 1e-15);
    // Constant speed: half the time, half the way.
    assert!((linear.position(15.0) - nalgebra::Vector2::new(-0.0585, 0.045)).norm() < 1e-15);
    let lspb = ObstacleMotion::Lspb { start: [0.0, 0.0], end: [1.0, 2.0], duration: 4.0, blend: 1.0 };
    assert!((lspb.position(4.0) - nalgebra::Vector2::new(1.0, 2.0)).norm() < 1e-15);
    assert!((lspb.position(2.0) - nalgebra::Vector2::new(0.5, 1.0)).norm() < 1e-15);
}
