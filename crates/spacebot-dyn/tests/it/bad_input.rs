//! Every kind of bad input gets its typed error; nothing panics.

use nalgebra::Vector3;
use spacebot_dyn::math::JointVector;
use spacebot_dyn::{Error, FreeFloatingRobot, ParameterSet, RobotDescription, RobotState};

fn paper_toml() -> String {
    ParameterSet::Paper.description().to_toml_string().unwrap()
}

#[test]
fn built_in_descriptions_round_trip_through_toml_and_files() {
    for set in ParameterSet::ALL {
        let description = set.description();
        let text = description.to_toml_string().unwrap();
        assert_eq!(RobotDescription::from_toml_str(&text).unwrap(), description);
        let dir = std::env::temp_dir().join(format!("spacebot-dyn-roundtrip-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{}.toml", set.name()));
        description.save(&path).unwrap();
        assert_eq!(RobotDescription::load(&path).unwrap(), description);
        assert_eq!(RobotDescription::builtin_or_file(path.to_str().unwrap()).unwrap(), description);
        std::fs::remove_dir_all(&dir).unwrap();
    }
    assert_eq!(RobotDescription::builtin_or_file("uniform-rod").unwrap(), ParameterSet::UniformRod.description());
}

#[test]
fn malformed_toml_is_a_parse_error() {
    let err = RobotDescription::from_toml_str("name = \"x\"\n[base\nmass = 1").unwrap_err();
    assert!(matches!(err, Error::Parse { .. }), "{err}");
    // An unknown key (a typo) is rejected, not ignored.
    let text = paper_toml().replace("[base]", "[base]\nmas = 3.0");
    let err = RobotDescription::from_toml_str(&text).unwrap_err();
    assert!(matches!(&err, Error::Parse { message } if message.contains("mas")), "{err}");
}

#[test]
fn wrong_vector_length_names_the_field() {
    let text = paper_toml().replacen("centroid = [\n    0.0,\n    0.0,\n]", "centroid = [0.0]", 1);
    let text =
        if text == paper_toml() { paper_toml().replacen("centroid = [0.0, 0.0]", "centroid = [0.0]", 1) } else { text };
    assert_ne!(text, paper_toml(), "the test must change the file");
    let err = RobotDescription::from_toml_str(&text).unwrap_err();
    assert!(matches!(&err, Error::Parse { message } if message.contains("centroid")), "{err}");
}

#[test]
fn an_over_long_vector_is_an_error_not_truncated() {
    // TOML's reader would fill [f64; 2] from the first two numbers and drop the third.
    let short = paper_toml().replacen("centroid = [\n    0.0,\n    0.0,\n]", "centroid = [0.0, 0.0]", 1);
    let short = if short == paper_toml() { paper_toml() } else { short };
    assert!(short.contains("centroid = [0.0, 0.0]"), "the test must find the base centroid");
    let text = short.replacen("centroid = [0.0, 0.0]", "centroid = [0.0, 0.0, 7.0]", 1);
    let err = RobotDescription::from_toml_str(&text).unwrap_err();
    assert!(matches!(&err, Error::Parse { message } if message.contains("exactly 2")), "{err}");
}

#[test]
fn nan_and_negative_masses_name_the_field() {
    let mut d = ParameterSet::Paper.description();
    d.joints[1].link.mass = f64::NAN;
    let err = FreeFloatingRobot::new(d).unwrap_err();
    assert!(matches!(&err, Error::InvalidParameter { field, .. } if field == "joints[1].link.mass"), "{err}");
    let mut d = ParameterSet::Paper.description();
    d.base.mass = -500.0;
    let err = FreeFloatingRobot::new(d).unwrap_err();
    assert!(
        matches!(&err, Error::InvalidParameter { field, value, .. } if field == "base.mass" && *value == -500.0),
        "{err}"
    );
    let mut d = ParameterSet::Paper.description();
    d.payload.as_mut().unwrap().inertia = 0.0;
    assert!(
        matches!(FreeFloatingRobot::new(d), Err(Error::InvalidParameter { field, .. }) if field == "payload.inertia")
    );
    // NaN through the file format too (TOML spells it `nan`).
    let text = paper_toml().replacen("mass = 500.0", "mass = nan", 1);
    assert!(
        matches!(RobotDescription::from_toml_str(&text), Err(Error::InvalidParameter { field, .. }) if field == "base.mass")
    );
}

#[test]
fn zero_joints_inverted_limits_and_degenerate_links_are_rejected() {
    let mut d = ParameterSet::Paper.description();
    d.joints.clear();
    assert!(matches!(FreeFloatingRobot::new(d), Err(Error::NoJoints)));
    let mut d = ParameterSet::Paper.description();
    d.joints[2].min_deg = 10.0;
    d.joints[2].max_deg = -10.0;
    assert!(matches!(FreeFloatingRobot::new(d), Err(Error::InvertedLimits { joint: 3, .. })));
    let mut d = ParameterSet::Paper.description();
    d.end_effector.a = 0.0;
    assert!(
        matches!(FreeFloatingRobot::new(d), Err(Error::InvalidParameter { field, .. }) if field == "end_effector.a")
    );
    let mut d = ParameterSet::Paper.description();
    d.joints[1].a = -0.1;
    assert!(matches!(FreeFloatingRobot::new(d), Err(Error::InvalidParameter { field, .. }) if field == "joints[1].a"));
    assert!(matches!(ParameterSet::from_name("papper"), Err(Error::UnknownParameterSet { .. })));
    assert!(matches!(RobotDescription::load("/nonexistent/robot.toml"), Err(Error::Io { .. })));
}

#[test]
fn states_of_the_wrong_length_or_with_nan_are_rejected() {
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description()).unwrap();
    let short = RobotState::new(Vector3::zeros(), JointVector::zeros(2));
    assert!(matches!(robot.frames(&short), Err(Error::DimensionMismatch { expected: 3, got: 2, .. })));
    let nan = RobotState::new(Vector3::new(0.0, f64::NAN, 0.0), JointVector::zeros(3));
    assert!(matches!(robot.frames(&nan), Err(Error::NonFinite { index: 1, .. })));
    let outside = JointVector::from_vec(vec![0.0, 3.0, 0.0]);
    assert!(
        matches!(robot.check_configuration(&outside), Err(Error::InvalidParameter { field, .. }) if field == "q[1]")
    );
    let frames = robot.frames(&RobotState::new(Vector3::zeros(), JointVector::zeros(3))).unwrap();
    assert!(matches!(
        robot.momentum(&frames, &Vector3::zeros(), &JointVector::zeros(4)),
        Err(Error::DimensionMismatch { .. })
    ));
}
