//! URDF reading: what the committed robots hold, fixed-joint merging by the parallel-axis theorem, and
//! every malformed case as an error that names the element and the field.

use crate::spatial_common;

use spacebot_dyn::Error;
use spacebot_dyn::math::{Mat3, Vec3};
use spacebot_dyn::spatial::{Shape, SpatialRobot, SpatialSettings, urdf};
use spatial_common as common;

const LINK: &str = r#"<inertial><origin xyz="0 0 0.1"/><mass value="2"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>"#;

/// A base and two revolute joints, with `extra` appended inside `<robot>`.
fn chain(extra: &str) -> String {
    format!(
        r#"<robot name="t">
<link name="base"><inertial><mass value="100"/><inertia ixx="10" ixy="0" ixz="0" iyy="10" iyz="0" izz="10"/></inertial></link>
<link name="a">{LINK}</link><link name="b">{LINK}</link>
<joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 0 0.5"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1"/></joint>
<joint name="j2" type="continuous"><parent link="a"/><child link="b"/><origin xyz="0 0 0.2"/><axis xyz="0 2 0"/></joint>
{extra}</robot>"#
    )
}

fn error_of(text: &str) -> String {
    match urdf::from_urdf_str(text, None, SpatialSettings::default()).and_then(SpatialRobot::new) {
        Ok(_) => panic!("accepted: {text}"),
        Err(e) => {
            assert!(matches!(e, Error::Urdf { .. } | Error::NoJoints), "{e:?}");
            e.to_string()
        }
    }
}

#[test]
fn the_committed_robots_load_with_their_settings() {
    let robots = common::robots();
    let spacebot7 = &robots[0];
    assert_eq!(spacebot7.joints(), 7);
    assert_eq!(spacebot7.description().end_effector_link, "ee");
    assert_eq!(spacebot7.description().settings.max_joint_rate_deg, 5.0);
    // 500 kg base and 10 + 8 + 6 + 5 + 4 + 3 + 2 kg of arm.
    assert!((spacebot7.total_mass() - 538.0).abs() < 1e-12);
    // Joint offsets 0.1 + 0.4 + 0.05 + 0.4 + 0.05 + 0.2, and the tool 0.1.
    assert!((spacebot7.reach() - 1.3).abs() < 1e-12);
    let station = &robots[1];
    assert!((station.total_mass() - (1579.2 + 80.0)).abs() < 1e-9);
    assert_eq!(station.description().settings.max_joint_rate_deg, 2.0);
    // A cylinder of length 0.4 at z = 0.2 is the capsule from z = 0 to z = 0.4.
    match spacebot7.shapes(2) {
        [Shape::Capsule { a, b, radius }] => {
            assert!((a - Vec3::zeros()).norm() < 1e-15 && (b - Vec3::new(0.0, 0.0, 0.4)).norm() < 1e-15);
            assert_eq!(*radius, 0.04);
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(spacebot7.shapes(0), [Shape::Cuboid { .. }]));
}

#[test]
fn fixed_joints_merge_by_the_parallel_axis_theorem_and_carry_later_origins() {
    // A 1 kg point-like block (tiny inertia) fixed 0.3 m along x of body a, and a tool frame beyond it.
    let extra = r#"<link name="block"><inertial><mass value="1"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial></link>
<joint name="f" type="fixed"><parent link="b"/><child link="block"/><origin xyz="0.3 0 0" rpy="0 0 1.5707963267948966"/></joint>
<link name="tool"/><joint name="t" type="fixed"><parent link="block"/><child link="tool"/><origin xyz="0.1 0 0"/></joint>"#;
    let d = urdf::from_urdf_str(&chain(extra), None, SpatialSettings::default()).unwrap();
    let body = &d.joints[1].body;
    assert_eq!(body.merged, ["block", "tool"]);
    let i = body.inertial;
    assert!((i.mass - 3.0).abs() < 1e-15);
    // Centroid: (2 [0, 0, 0.1] + 1 [0.3, 0, 0]) / 3.
    assert!((i.centroid - Vec3::new(0.1, 0.0, 0.2 / 3.0)).norm() < 1e-15);
    // Parallel axis about the common centroid: d_link = [-0.1, 0, 0.1/3], d_block = [0.2, 0, -0.2/3].
    let shift = |m: f64, d: Vec3| (Mat3::identity() * d.norm_squared() - d * d.transpose()) * m;
    let expected = Mat3::from_diagonal(&Vec3::new(0.02, 0.02, 0.01))
        + shift(2.0, Vec3::new(-0.1, 0.0, 0.1 / 3.0))
        + Mat3::from_diagonal(&Vec3::new(1e-6, 1e-6, 1e-6))
        + shift(1.0, Vec3::new(0.2, 0.0, -0.2 / 3.0));
    assert!((i.inertia - expected).norm() < 1e-14);
    // The tool frame: 0.3 along x, then (rotated a quarter turn about z) 0.1 along the block's x = world y.
    assert_eq!(d.end_effector_link, "tool");
    assert!((d.end_effector.translation.vector - Vec3::new(0.3, 0.1, 0.0)).norm() < 1e-15);
    // --ee-link picks another link of the chain.
    let d = urdf::from_urdf_str(&chain(extra), Some("a"), SpatialSettings::default()).unwrap();
    assert_eq!((d.end_effector_body, d.end_effector_link.as_str()), (1, "a"));
}

#[test]
fn every_malformed_robot_is_an_error_naming_the_element_and_the_field() {
    let cases: Vec<(String, &[&str])> = vec![
        ("<robot".to_owned(), &["robot file", "xml"]),
        (
            chain(r#"<link name="c">LINK</link><joint name="j3" type="revolute"><parent link="a"/><child link="c"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" velocity="1"/></joint>"#.replace("LINK", LINK).as_str()),
            &["link `a`", "branch"],
        ),
        (chain(r#"<link name="c">LINK</link><joint name="p" type="prismatic"><parent link="b"/><child link="c"/><limit lower="-1" upper="1" velocity="1"/></joint>"#.replace("LINK", LINK).as_str()), &["joint `p`", "type", "Prismatic"]),
        (chain(r#"<link name="c">LINK</link><joint name="fl" type="floating"><parent link="b"/><child link="c"/></joint>"#.replace("LINK", LINK).as_str()), &["joint `fl`", "Floating"]),
        (chain(r#"<link name="c"/><joint name="j3" type="revolute"><parent link="b"/><child link="c"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" velocity="1"/></joint>"#), &["link `c`", "inertial.mass", "without mass"]),
        (chain("").replace(r#"<mass value="2"/>"#, r#"<mass value="-2"/>"#), &["link `a`", "inertial.mass"]),
        (chain("").replacen(r#"izz="0.01""#, r#"izz="-0.01""#, 1), &["link `a`", "inertial.inertia", "positive definite"]),
        (chain("").replacen(r#"izz="0.01""#, r#"izz="0.05""#, 1), &["link `a`", "inertial.inertia", "triangle"]),
        (chain("").replace(r#"lower="-1" upper="1""#, r#"lower="1" upper="-1""#), &["joint `j1`", "limit"]),
        (chain("").replace(r#"<axis xyz="0 2 0"/>"#, r#"<axis xyz="0 0 0"/>"#), &["joint `j2`", "axis"]),
        (chain("").replace(r#"<parent link="a"/>"#, r#"<parent link="nowhere"/>"#), &["joint `j2`", "parent", "nowhere"]),
        (
            chain("").replace(LINK, &format!(r#"{LINK}<collision><geometry><mesh filename="arm.stl"/></geometry></collision>"#)),
            &["link `a` collision 0", "geometry", "mesh"],
        ),
        (
            chain("").replace(LINK, &format!(r#"{LINK}<collision><geometry><cylinder radius="-1" length="1"/></geometry></collision>"#)),
            &["link `a` collision 0", "geometry.radius"],
        ),
        (chain(r#"<link name="island"/>"#), &["robot", "root links"]),
        (
            r#"<robot name="t"><link name="base"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link></robot>"#.to_owned(),
            &["robot", "no revolute"],
        ),
    ];
    for (text, needles) in &cases {
        let message = error_of(text);
        for needle in *needles {
            assert!(message.contains(needle), "`{message}` should name `{needle}`");
        }
    }
    let err = urdf::from_urdf_str(&chain(""), Some("hand"), SpatialSettings::default()).unwrap_err();
    assert!(err.to_string().contains("link `hand`") && err.to_string().contains("ee-link"), "{err}");
}

#[test]
fn the_settings_file_is_validated() {
    let dir = std::env::temp_dir().join(format!("spacebot-urdf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let urdf_path = dir.join("r.urdf");
    std::fs::write(&urdf_path, chain("")).unwrap();
    // No settings file: the defaults.
    let robot = SpatialRobot::from_urdf(&urdf_path, None).unwrap();
    assert_eq!(robot.description().settings, SpatialSettings::default());
    for (text, needle) in [
        ("safe_distance = -1.0", "safe_distance"),
        ("max_joint_rate_deg = nan", "max_joint_rate_deg"),
        ("speed = 3.0", "unknown field"),
        ("safe_distance = \"far\"", "settings"),
    ] {
        std::fs::write(dir.join("r.toml"), text).unwrap();
        let err = SpatialRobot::from_urdf(&urdf_path, None).unwrap_err().to_string();
        assert!(err.contains(needle) && err.contains("r.toml"), "`{err}` should name `{needle}`");
    }
    let err = SpatialRobot::from_urdf(&dir.join("missing.urdf"), None).unwrap_err();
    assert!(matches!(err, Error::Io { .. }));
    std::fs::remove_dir_all(&dir).unwrap();
}
