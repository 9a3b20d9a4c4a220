//! The paper's check point (section 4.3.3) and closed-form forward kinematics.

use nalgebra::Vector3;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet, RobotState};

#[test]
fn paper_check_point_matches_printed_and_closed_form_values() {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let state = RobotState::from_degrees(Vector3::new(-0.2, 0.0, 0.0), &[20.0, -130.0, 140.0]);
    let frames = robot.frames(&state).unwrap();
    let pe = frames.end_effector;
    // The paper prints [-0.004, -0.010] m: three decimals.
    assert_eq!(format!("{:.3}", pe.x), "-0.004");
    assert_eq!(format!("{:.3}", pe.y), "-0.010");
    // Closed form: joint 1 at x_b + 0.05, absolute link angles 20, -110 and 30 degrees, links 0.1 m.
    let (t1, t2, t3) = (20f64.to_radians(), (-110f64).to_radians(), 30f64.to_radians());
    let x = -0.2 + 0.05 + 0.1 * (t1.cos() + t2.cos() + t3.cos());
    let y = 0.1 * (t1.sin() + t2.sin() + t3.sin());
    assert!((pe.x - x).abs() < 1e-12 && (pe.y - y).abs() < 1e-12, "{pe:?} vs [{x}, {y}]");
}

#[test]
fn forward_kinematics_matches_closed_form_for_rotated_base_and_both_sets() {
    for set in ParameterSet::ALL {
        let robot = FreeFloatingRobot::new(set.description()).unwrap();
        let (xb, yb, tb) = (0.3, -0.7, 0.9);
        let q = [0.4, -1.1, 2.0];
        let frames = robot.frames(&RobotState::new(Vector3::new(xb, yb, tb), q.to_vec().into())).unwrap();
        let mut x = xb + 0.05 * tb.cos();
        let mut y = yb + 0.05 * tb.sin();
        assert!((frames.joint(1) - nalgebra::Vector2::new(x, y)).norm() < 1e-15);
        let mut angle = tb;
        for (i, qi) in q.iter().enumerate() {
            angle += qi;
            x += 0.1 * angle.cos();
            y += 0.1 * angle.sin();
            let expected = if i < 2 { frames.joint(i + 2) } else { frames.end_effector };
            assert!((expected - nalgebra::Vector2::new(x, y)).norm() < 1e-14, "{set:?} frame {}", i + 2);
        }
        // Centre of mass by hand: base at its origin, link centroids at c along each link, payload on frame e.
        let c = match set {
            ParameterSet::Paper => 0.25,
            ParameterSet::UniformRod => 0.05,
        };
        let cp = match set {
            ParameterSet::Paper => 0.25,
            ParameterSet::UniformRod => 0.0,
        };
        let mut weighted = 500.0 * nalgebra::Vector2::new(xb, yb);
        let mut angle = tb;
        for i in 0..3 {
            angle += q[i];
            weighted += 10.0 * (frames.joint(i + 1) + c * nalgebra::Vector2::new(angle.cos(), angle.sin()));
        }
        weighted += 10.0 * (frames.end_effector + cp * nalgebra::Vector2::new(angle.cos(), angle.sin()));
        assert!((frames.center_of_mass - weighted / 540.0).norm() < 1e-14);
    }
}
