//! Scenario files, the simulator's trace, and E5 without avoidance.

use spacebot_planner::{
    Error, PAPER_DYNAMIC_BLEND_FRACTION, PAPER_DYNAMIC_DURATION, Scenario, Simulator, Termination, ZeroPolicy,
};

const FILE: &str = r#"
name = "two-obstacles"
robot = "uniform-rod"
steps = 50
stop_when_clear = false
[initial]
base = [-0.2, 0.0]
q_deg = [-45.0, -90.0, 45.0]
[task]
kind = "line"
end = [-0.12, -0.21]
duration = 4.0
blend = 1.0
[[obstacles]]
radius = 0.005
motion = { kind = "static", position = [0.3, 0.3] }
[[obstacles]]
radius = 0.005
motion = { kind = "lspb", start = [0.3, -0.3], end = [0.2, -0.3], duration = 3.0, blend = 1.0 }
"#;

#[test]
fn a_scenario_file_runs_and_its_trace_has_the_spec_columns() {
    let scenario = Scenario::from_toml_str(FILE).unwrap();
    let mut sim = Simulator::new(scenario).unwrap();
    let (summary, trace) = sim.run(&mut ZeroPolicy).unwrap();
    assert_eq!(summary.termination, Termination::Timeout);
    assert_eq!(summary.steps, 50);
    let expected = "t,x_b,y_b,theta_b,q1,q2,q3,x_e,y_e,x_e_des,y_e_des,ox1,oy1,ox2,oy2,clearance_base,clearance_link1,clearance_link2,clearance_link3";
    assert_eq!(trace.columns().join(","), expected);
    assert_eq!(trace.rows(), 51);
    let csv = trace.to_csv();
    assert_eq!(csv.lines().next().unwrap(), expected);
    // Numbers round-trip exactly through the CSV.
    let second: Vec<f64> = csv.lines().nth(2).unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    assert_eq!(second.as_slice(), trace.row(1));
    // The end-effector follows its line (held at the end after 4 s) to within 1e-4 m.
    assert!(summary.max_ee_error < 1e-4, "{}", summary.max_ee_error);
    let xd = trace.column("x_e_des").unwrap();
    assert!((xd[50] - -0.12).abs() < 1e-15);
}

#[test]
fn malformed_scenarios_are_typed_errors() {
    assert!(matches!(Scenario::from_toml_str("name = 3"), Err(Error::Parse { .. })));
    let typo = FILE.replace("stop_when_clear", "stop_when_clean");
    assert!(
        matches!(Scenario::from_toml_str(&typo), Err(Error::Parse { message }) if message.contains("stop_when_clean"))
    );
    let bad_blend = FILE.replace("blend = 1.0\n[[obstacles]]", "blend = 3.0\n[[obstacles]]");
    assert!(matches!(Scenario::from_toml_str(&bad_blend), Err(Error::InvalidProfile { field: "blend", .. })));
    let bad_q = FILE.replace("q_deg = [-45.0, -90.0, 45.0]", "q_deg = [-45.0, -90.0]");
    assert!(matches!(Scenario::from_toml_str(&bad_q), Err(Error::Dyn(spacebot_dyn::Error::DimensionMismatch { .. }))));
    let outside = FILE.replace("q_deg = [-45.0, -90.0, 45.0]", "q_deg = [-45.0, -170.0, 45.0]");
    assert!(matches!(Scenario::from_toml_str(&outside), Err(Error::Dyn(spacebot_dyn::Error::InvalidParameter { .. }))));
    assert!(matches!(Scenario::load("/nonexistent.toml"), Err(Error::Io { .. })));
}

#[test]
fn e5_without_avoidance_breaches_at_11_9_s_and_link_2_collides_at_27_5_s() {
    assert_eq!(
        Scenario::paper_dynamic().task,
        Scenario::paper_dynamic_with(PAPER_DYNAMIC_DURATION, PAPER_DYNAMIC_BLEND_FRACTION, 400).unwrap().task
    );
    let mut sim = Simulator::new(Scenario::paper_dynamic()).unwrap();
    let (summary, trace) = sim.run(&mut ZeroPolicy).unwrap();
    let breach = summary.first_breach.expect("a breach of d_s");
    assert!((breach - 11.9).abs() <= 0.2, "first breach at {breach} s");
    let t = trace.column("t").unwrap();
    let link2 = trace.column("clearance_link2").unwrap();
    let collision = t.iter().zip(&link2).find(|(_, c)| **c <= 0.0).map(|(t, _)| *t).expect("link 2 collides");
    assert!((collision - 27.5).abs() <= 0.2, "link 2 collides at {collision} s");
    // Link 1 breaches before link 2 ("successively" in the paper).
    let first_below = |name: &str| {
        let c = trace.column(name).unwrap();
        t.iter().zip(&c).find(|(_, c)| **c < 0.02).map(|(t, _)| *t)
    };
    assert!(first_below("clearance_link1").unwrap() <= first_below("clearance_link2").unwrap());
    // Without avoidance the end-effector still follows its line.
    assert!(summary.max_ee_error < 1e-4);
}

#[test]
fn a_new_simulator_observes_its_start() {
    use spacebot_dyn::{FreeFloatingRobot, ParameterSet, RobotState};
    use spacebot_geom::{Clearances, GeometryConfig, Obstacle, RobotGeometry};
    let state = RobotState::from_degrees(nalgebra::Vector3::new(-0.2, 0.0, 0.0), &[-45.0, -90.0, 45.0]);
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let (a, b) = robot.frames(&state).unwrap().link_segment(2);
    // An obstacle 10 mm beside the middle of link 2: within d_s of it, so not all clear.
    let centre = (a + b) / 2.0 + (b - a).normalize().yx().component_mul(&nalgebra::Vector2::new(-0.01, 0.01));
    let sim = Simulator::new(Scenario::hold(ParameterSet::Paper.description(), state.clone(), &[centre], 600)).unwrap();
    // The distances straight from the geometry layer, without the simulator.
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let mut truth = Clearances::new(&robot);
    let obstacles = [Obstacle::new(centre, Obstacle::PAPER_RADIUS).unwrap()];
    geometry.compute(&robot.frames(&state).unwrap(), &obstacles, &mut truth).unwrap();
    assert!(!sim.clearances().all_clear(0.02) && !truth.all_clear(0.02));
    assert_eq!(sim.clearances().min_clearance(), truth.min_clearance());
    assert!((sim.observation().clearances.min_clearance() - (0.01 - Obstacle::PAPER_RADIUS)).abs() < 1e-9);
}

#[test]
fn over_long_arrays_are_errors_not_truncated() {
    // Each fixed-length array of a scenario with one number too many.
    for (from, to) in [
        ("base = [-0.2, 0.0]", "base = [-0.2, 0.0, 30.0]"),
        ("end = [-0.12, -0.21]", "end = [-0.12, -0.21, 1.0]"),
        ("position = [0.3, 0.3]", "position = [0.3, 0.3, 0.3]"),
        ("start = [0.3, -0.3]", "start = [0.3, -0.3, 0.0]"),
        ("end = [0.2, -0.3]", "end = [0.2, -0.3, 0.0]"),
    ] {
        let text = FILE.replacen(from, to, 1);
        assert_ne!(text, FILE, "{from}");
        let err = Scenario::from_toml_str(&text).unwrap_err();
        assert!(matches!(&err, Error::Parse { message } if message.contains("exactly 2")), "{to}: {err}");
    }
}

#[test]
fn names_that_would_leave_the_output_folder_and_huge_counts_are_refused() {
    for name in ["../../x", "/etc/x", ".hidden", "", "a b", "x/y"] {
        let text = FILE.replacen("name = \"two-obstacles\"", &format!("name = {name:?}"), 1);
        let err = Scenario::from_toml_str(&text).unwrap_err();
        assert!(matches!(&err, Error::InvalidScenario { message } if message.contains("name")), "{name}: {err}");
    }
    let text = FILE.replacen("steps = 50", "steps = 100000000000", 1);
    let err = Scenario::from_toml_str(&text).unwrap_err();
    assert!(err.to_string().contains("maximum 10000000"), "{err}");
}
