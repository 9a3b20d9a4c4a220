//! Spatial robots from URDF files (read by the `urdf-rs` crate), converted once into a
//! [`SpatialDescription`].
//!
//! The rules (SPEC section 12, `docs/decisions.md`):
//!
//! * The root link (the one that is no joint's child) is the free-floating base. The tree must be a
//!   serial chain: a link with two child joints is an error naming it.
//! * Revolute and continuous joints drive the chain, with their `<origin>` (xyz, then rpy as
//!   `R = Rz(yaw) Ry(pitch) Rx(roll)`), `<axis>` (normalised) and `<limit>` (continuous: none). Prismatic,
//!   floating, planar and spherical joints are errors.
//! * Fixed joints are merged into their parent body: masses add and inertias add by the parallel-axis
//!   theorem; shapes and later joint origins are carried into the parent's frame. A massless link is
//!   allowed only where a fixed joint attaches it (a tool frame); a moving body without mass is an error.
//! * Each link's `<inertial>` origin, rpy included, poses its centroid and its inertia. Masses must be
//!   positive, inertias positive definite and within the triangle inequality (each principal moment at
//!   most the sum of the two others).
//! * `<collision>`: a cylinder (or a capsule) is a capsule along its local z axis, a sphere and a box are
//!   read as they are; a mesh is an error (its distances would be wrong). A body without one gets a
//!   capsule of [`SpatialSettings::default_link_radius`] around the segment between joint origins.
//! * The end-effector frame is the last link's, or that of the link named by `ee_link`.
//! * What URDF cannot say lives in a TOML file beside it ([`SpatialSettings`], same stem).

use std::collections::HashMap;
use std::path::Path;

use urdf_rs::{Geometry, JointType};

use super::description::{Shape, SpatialBody, SpatialDescription, SpatialInertial, SpatialJoint, SpatialSettings};
use crate::error::{Error, Result};
use crate::math::{Iso3, Mat3, Quat, Real, Vec3};

fn urdf_error(element: impl Into<String>, field: impl Into<String>, reason: impl Into<String>) -> Error {
    Error::Urdf { element: element.into(), field: field.into(), reason: reason.into() }
}

/// Reads a robot from a URDF file and its settings from the TOML file beside it (`robot.urdf` ->
/// `robot.toml`; the defaults of [`SpatialSettings`] when there is none).
///
/// # Errors
/// [`Error::Io`] if a file cannot be read, [`Error::Urdf`] naming the element and the field for
/// everything the module documentation rules out.
pub fn load_urdf(path: &Path, ee_link: Option<&str>) -> Result<SpatialDescription> {
    let text =
        std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
    let sidecar = path.with_extension("toml");
    let settings = if sidecar.exists() { read_settings(&sidecar)? } else { SpatialSettings::default() };
    from_urdf_str(&text, ee_link, settings)
}

/// Reads and validates the settings file beside a URDF.
///
/// # Errors
/// [`Error::Io`] if it cannot be read, [`Error::Urdf`] for malformed TOML, an unknown key or a value
/// out of its domain.
pub fn read_settings(path: &Path) -> Result<SpatialSettings> {
    let text =
        std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
    let settings: SpatialSettings =
        toml::from_str(&text).map_err(|e| urdf_error(path.display().to_string(), "settings", e.to_string()))?;
    validate_settings(&settings, &path.display().to_string())?;
    Ok(settings)
}

/// Checks every setting's domain.
///
/// # Errors
/// [`Error::Urdf`] naming the first setting out of its domain.
pub fn validate_settings(settings: &SpatialSettings, element: &str) -> Result<()> {
    let positive = [
        ("safe_distance", settings.safe_distance),
        ("obstacle_radius", settings.obstacle_radius),
        ("sensing_range", settings.sensing_range),
        ("control_period", settings.control_period),
        ("max_joint_rate_deg", settings.max_joint_rate_deg),
        ("default_link_radius", settings.default_link_radius),
    ];
    for (field, value) in positive {
        if !(value.is_finite() && value > 0.0) {
            return Err(urdf_error(element, field, format!("{value} must be finite and > 0")));
        }
    }
    if !(settings.reach.is_finite() && settings.reach >= 0.0) {
        return Err(urdf_error(element, "reach", format!("{} must be finite and >= 0 (0: computed)", settings.reach)));
    }
    Ok(())
}

/// Converts URDF text into a description (see the module documentation for the rules).
///
/// # Errors
/// [`Error::Urdf`] naming the element and the field.
pub fn from_urdf_str(text: &str, ee_link: Option<&str>, settings: SpatialSettings) -> Result<SpatialDescription> {
    validate_settings(&settings, "settings")?;
    let robot = urdf_rs::read_from_string(text).map_err(|e| urdf_error("robot file", "xml", e.to_string()))?;
    let mut link_index = HashMap::new();
    for (i, link) in robot.links.iter().enumerate() {
        if link_index.insert(link.name.as_str(), i).is_some() {
            return Err(urdf_error(format!("link `{}`", link.name), "name", "two links have this name"));
        }
    }
    if robot.links.is_empty() {
        return Err(urdf_error("robot", "link", "the file has no link"));
    }
    let mut child_joint: HashMap<&str, usize> = HashMap::new();
    let mut parent_of: HashMap<&str, &str> = HashMap::new();
    for (j, joint) in robot.joints.iter().enumerate() {
        let element = format!("joint `{}`", joint.name);
        for (field, link) in [("parent", &joint.parent.link), ("child", &joint.child.link)] {
            if !link_index.contains_key(link.as_str()) {
                return Err(urdf_error(&element, field, format!("no link is named `{link}`")));
            }
        }
        if let Some(previous) = parent_of.insert(joint.child.link.as_str(), joint.parent.link.as_str()) {
            return Err(urdf_error(
                &element,
                "child",
                format!("link `{}` already has the parent `{previous}`", joint.child.link),
            ));
        }
        if let Some(other) = child_joint.insert(joint.parent.link.as_str(), j) {
            return Err(urdf_error(
                format!("link `{}`", joint.parent.link),
                "joint",
                format!(
                    "a branch in the tree: joints `{}` and `{}` both start here; a spatial robot is a serial chain",
                    robot.joints[other].name, joint.name
                ),
            ));
        }
    }
    let roots: Vec<&str> =
        robot.links.iter().map(|l| l.name.as_str()).filter(|name| !parent_of.contains_key(name)).collect();
    let root = match roots.as_slice() {
        [root] => *root,
        [] => return Err(urdf_error("robot", "joint", "the joints form a cycle: no root link")),
        many => {
            return Err(urdf_error(
                "robot",
                "link",
                format!("{} root links ({}): the links are not one tree", many.len(), many.join(", ")),
            ));
        }
    };

    // Walk the chain from the root, merging fixed joints into the current moving body.
    let mut bodies: Vec<SpatialBody> = Vec::new();
    let mut joints: Vec<ChainJoint> = Vec::new();
    let mut located: Vec<(String, usize, Iso3)> = Vec::new();
    let mut current = SpatialBody {
        name: root.to_owned(),
        merged: Vec::new(),
        inertial: SpatialInertial::zero(),
        shapes: Vec::new(),
    };
    let mut to_body = Iso3::identity();
    let mut link_name = root;
    loop {
        let link = &robot.links[link_index[link_name]];
        let element = format!("link `{}`", link.name);
        let inertial = link_inertial(link, &element)?;
        current.inertial = current.inertial.merged(&inertial, &to_body);
        for (c, collision) in link.collision.iter().enumerate() {
            let shape = collision_shape(collision, &format!("{element} collision {c}"))?;
            current.shapes.push(shape.transformed(&to_body));
        }
        if link.name != current.name {
            current.merged.push(link.name.clone());
        }
        located.push((link.name.clone(), bodies.len(), to_body));
        let Some(&j) = child_joint.get(link_name) else { break };
        let joint = &robot.joints[j];
        let element = format!("joint `{}`", joint.name);
        let origin = to_body * pose(&joint.origin.xyz.0, &joint.origin.rpy.0, &element, "origin")?;
        match joint.joint_type {
            JointType::Fixed => to_body = origin,
            JointType::Revolute | JointType::Continuous => {
                let axis = Vec3::from(joint.axis.xyz.0);
                if !axis.iter().all(|v| v.is_finite()) || axis.norm() < 1e-12 {
                    return Err(urdf_error(
                        &element,
                        "axis",
                        format!("{:?} is not a finite non-zero vector", axis.as_slice()),
                    ));
                }
                let limits = if joint.joint_type == JointType::Continuous {
                    None
                } else {
                    let (lower, upper) = (joint.limit.lower, joint.limit.upper);
                    if lower.is_nan() || upper.is_nan() || lower >= upper {
                        return Err(urdf_error(
                            &element,
                            "limit",
                            format!(
                                "lower {lower} rad must be below upper {upper} rad (a revolute joint needs ordered limits)"
                            ),
                        ));
                    }
                    (lower.is_finite() || upper.is_finite()).then_some((lower, upper))
                };
                check_body_mass(&current)?;
                bodies.push(current);
                joints.push((joint.name.clone(), origin, axis.normalize(), limits));
                current = SpatialBody {
                    name: joint.child.link.clone(),
                    merged: Vec::new(),
                    inertial: SpatialInertial::zero(),
                    shapes: Vec::new(),
                };
                to_body = Iso3::identity();
            }
            ref other => {
                return Err(urdf_error(
                    &element,
                    "type",
                    format!(
                        "{other:?} joints are not supported: a spatial robot's chain has revolute, continuous and fixed joints"
                    ),
                ));
            }
        }
        link_name = joint.child.link.as_str();
    }
    check_body_mass(&current)?;
    bodies.push(current);
    if joints.is_empty() {
        return Err(urdf_error("robot", "joint", "the chain has no revolute or continuous joint"));
    }
    let ee_name = ee_link.map(str::to_owned).unwrap_or_else(|| located.last().map(|l| l.0.clone()).unwrap_or_default());
    let Some((_, end_effector_body, end_effector)) = located.iter().find(|l| l.0 == ee_name).cloned() else {
        let known: Vec<&str> = located.iter().map(|l| l.0.as_str()).collect();
        return Err(urdf_error(
            format!("link `{ee_name}`"),
            "ee-link",
            format!("no link of the chain has this name (the chain: {})", known.join(", ")),
        ));
    };
    let mut bodies = bodies.into_iter();
    let Some(base) = bodies.next() else {
        return Err(urdf_error("robot", "link", "no base body"));
    };
    let joints = joints
        .into_iter()
        .zip(bodies)
        .map(|((name, origin, axis, limits), body)| SpatialJoint { name, origin, axis, limits, body })
        .collect();
    Ok(SpatialDescription {
        name: robot.name.clone(),
        base,
        joints,
        end_effector_body,
        end_effector,
        end_effector_link: ee_name,
        settings,
    })
}

/// A moving joint found on the walk: its name, origin in the parent body, axis and limits.
type ChainJoint = (String, Iso3, Vec3, Option<(Real, Real)>);

fn check_body_mass(body: &SpatialBody) -> Result<()> {
    if body.inertial.mass > 0.0 {
        return Ok(());
    }
    Err(urdf_error(
        format!("link `{}`", body.name),
        "inertial.mass",
        "a moving body without mass (a massless link is allowed only where a fixed joint attaches it)",
    ))
}

fn pose(xyz: &[f64; 3], rpy: &[f64; 3], element: &str, field: &str) -> Result<Iso3> {
    if let Some(v) = xyz.iter().chain(rpy).find(|v| !v.is_finite()) {
        return Err(urdf_error(element, field, format!("{v} is not finite")));
    }
    Ok(Iso3::from_parts(Vec3::from(*xyz).into(), Quat::from_euler_angles(rpy[0], rpy[1], rpy[2])))
}

/// A link's mass properties in its own frame, validated.
fn link_inertial(link: &urdf_rs::Link, element: &str) -> Result<SpatialInertial> {
    let inertial = &link.inertial;
    let mass = inertial.mass.value;
    if !(mass.is_finite() && mass >= 0.0) {
        return Err(urdf_error(element, "inertial.mass", format!("{mass} kg: a mass must be positive")));
    }
    if mass == 0.0 {
        return Ok(SpatialInertial::zero());
    }
    let frame = pose(&inertial.origin.xyz.0, &inertial.origin.rpy.0, element, "inertial.origin")?;
    let i = &inertial.inertia;
    let values = [i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz];
    if let Some(v) = values.iter().find(|v| !v.is_finite()) {
        return Err(urdf_error(element, "inertial.inertia", format!("{v} is not finite")));
    }
    let local = Mat3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
    let eigen = local.symmetric_eigenvalues();
    let (min, max, sum) = (eigen.min(), eigen.max(), eigen.sum());
    if min.is_nan() || min <= 0.0 {
        return Err(urdf_error(
            element,
            "inertial.inertia",
            format!("not positive definite (principal moments {:?} kg m^2)", eigen.as_slice()),
        ));
    }
    // Each principal moment is at most the sum of the two others: max <= sum - max, with rounding room.
    if max > sum - max + 1e-9 * sum {
        return Err(urdf_error(
            element,
            "inertial.inertia",
            format!("breaks the triangle inequality (principal moments {:?} kg m^2)", eigen.as_slice()),
        ));
    }
    let rotation = frame.rotation.to_rotation_matrix();
    Ok(SpatialInertial {
        mass,
        centroid: frame.translation.vector,
        inertia: rotation.matrix() * local * rotation.matrix().transpose(),
    })
}

fn collision_shape(collision: &urdf_rs::Collision, element: &str) -> Result<Shape> {
    let frame = pose(&collision.origin.xyz.0, &collision.origin.rpy.0, element, "origin")?;
    let positive = |field: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(urdf_error(element, field, format!("{v} must be finite and > 0")))
        }
    };
    let shape = match &collision.geometry {
        Geometry::Cylinder { radius, length } | Geometry::Capsule { radius, length } => {
            let radius = positive("geometry.radius", *radius)?;
            if !(length.is_finite() && *length >= 0.0) {
                return Err(urdf_error(element, "geometry.length", format!("{length} must be finite and >= 0")));
            }
            let half = Vec3::new(0.0, 0.0, 0.5 * length);
            Shape::Capsule { a: -half, b: half, radius }
        }
        Geometry::Sphere { radius } => {
            Shape::Sphere { center: Vec3::zeros(), radius: positive("geometry.radius", *radius)? }
        }
        Geometry::Box { size } => {
            let mut half = Vec3::zeros();
            for k in 0..3 {
                half[k] = 0.5 * positive("geometry.size", size.0[k])?;
            }
            Shape::Cuboid { pose: Iso3::identity(), half_extents: half }
        }
        Geometry::Mesh { filename, .. } => {
            return Err(urdf_error(
                element,
                "geometry",
                format!(
                    "mesh `{filename}` is not supported: give a cylinder, capsule, sphere or box (or no <collision>)"
                ),
            ));
        }
    };
    Ok(shape.transformed(&frame))
}
