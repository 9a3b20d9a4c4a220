//! Shared helpers of the spatial integration tests.
#![allow(dead_code, missing_docs)] // Each test binary uses a different subset of the helpers.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use spacebot_dyn::math::{Iso3, JointVector, Quat, Vec3};
use spacebot_dyn::spatial::{SpatialRobot, SpatialState};
use spacebot_dyn::{ParameterSet, RobotDescription};

pub fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

pub fn robot_path(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots").join(name)
}

/// The two committed spatial test robots: `spacebot7` and the station-size `station7`.
pub fn robots() -> Vec<SpatialRobot> {
    ["spacebot7.urdf", "station7.urdf"]
        .iter()
        .map(|f| SpatialRobot::from_urdf(&robot_path(f), None).expect("committed robots load"))
        .collect()
}

/// A random base pose (position within 1 m, any attitude) and joint angles uniform within the limits
/// less `margin` (continuous joints within +-pi).
pub fn random_state(robot: &SpatialRobot, margin: f64, rng: &mut StdRng) -> SpatialState {
    let q = JointVector::from_iterator(
        robot.joints(),
        (0..robot.joints()).map(|j| {
            let lo = robot.q_min()[j].max(-std::f64::consts::PI);
            let hi = robot.q_max()[j].min(std::f64::consts::PI);
            rng.random_range(lo + margin..hi - margin)
        }),
    );
    let position = Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
    let axis = Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
    let rotation = Quat::from_scaled_axis(axis * 2.0);
    SpatialState::new(Iso3::from_parts(position.into(), rotation), q)
}

pub fn random_vector(n: usize, scale: f64, rng: &mut StdRng) -> JointVector {
    JointVector::from_iterator(n, (0..n).map(|_| rng.random_range(-scale..scale)))
}

/// A planar robot description written as a URDF: every joint axis along z, the arm in the x-y plane
/// (modified D-H: joint i's origin `a_{i-1}` along the previous frame's x axis, its offset as a yaw).
/// Out-of-plane inertia is given as 0.6 I_zz about x and y (it never couples into the plane's rows).
pub fn planar_as_urdf(d: &RobotDescription) -> String {
    let inertial = |m: f64, c: [f64; 2], i: f64| {
        format!(
            r#"<inertial><origin xyz="{} {} 0"/><mass value="{m}"/><inertia ixx="{}" ixy="0" ixz="0" iyy="{}" iyz="0" izz="{i}"/></inertial>"#,
            c[0],
            c[1],
            0.6 * i,
            0.6 * i
        )
    };
    let mut s = String::from(r#"<?xml version="1.0"?><robot name="planar">"#);
    s += &format!(r#"<link name="base">{}</link>"#, inertial(d.base.mass, d.base.centroid, d.base.inertia));
    s += r#"<link name="frame0"/>"#;
    s += &format!(
        r#"<joint name="mount" type="fixed"><parent link="base"/><child link="frame0"/><origin xyz="{} 0 0" rpy="0 0 {}"/></joint>"#,
        d.mount.a,
        d.mount.theta_deg.to_radians()
    );
    let mut parent = "frame0".to_string();
    for (i, j) in d.joints.iter().enumerate() {
        let name = format!("link{}", i + 1);
        s += &format!(r#"<link name="{name}">{}</link>"#, inertial(j.link.mass, j.link.centroid, j.link.inertia));
        s += &format!(
            r#"<joint name="joint{}" type="revolute"><parent link="{parent}"/><child link="{name}"/><origin xyz="{} 0 0" rpy="0 0 {}"/><axis xyz="0 0 1"/><limit lower="{}" upper="{}" effort="1" velocity="1"/></joint>"#,
            i + 1,
            j.a,
            j.theta_offset_deg.to_radians(),
            j.min_deg.to_radians(),
            j.max_deg.to_radians()
        );
        parent = name;
    }
    let payload = d.payload.map(|p| inertial(p.mass, p.centroid, p.inertia)).unwrap_or_default();
    s += &format!(r#"<link name="ee">{payload}</link>"#);
    s += &format!(
        r#"<joint name="ee_fixed" type="fixed"><parent link="{parent}"/><child link="ee"/><origin xyz="{} 0 0"/></joint>"#,
        d.end_effector.a
    );
    s + "</robot>"
}

pub fn paper_description(set: ParameterSet) -> RobotDescription {
    set.description()
}
