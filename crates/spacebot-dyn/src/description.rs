//! Robot descriptions: the serialisable parameters of a free-floating planar robot.
//!
//! A description is a plain data structure (it round-trips through TOML); [`crate::FreeFloatingRobot::new`]
//! validates it. Values that are angles carry a `_deg` suffix and are in degrees, everything else is SI.
//!
//! The kinematics follow the modified Denavit-Hartenberg convention (Craig) restricted to the plane
//! (every `alpha` and `d` is zero): frame 0 sits at distance `mount.a` along the base x axis, frame `i`
//! (joint `i`, 1-based) sits at distance `joints[i-1].a` (the paper's `a_{i-1}`) along the x axis of frame
//! `i-1` and is rotated by `q_i + theta_offset`, and the end-effector frame `e` sits at `end_effector.a`
//! along the x axis of frame n.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The largest number of joints a robot may have (joint sets are kept in 64-bit masks and stack arrays).
pub const MAX_JOINTS: usize = 32;

/// Mass properties of one rigid body in the plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Inertial {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the body's own frame, m.
    #[serde(deserialize_with = "crate::math::exact_array")]
    pub centroid: [f64; 2],
    /// Moment of inertia about the z axis through the centre of mass, kg m^2.
    pub inertia: f64,
}

impl Inertial {
    /// The same body with its mass scaled to `mass` and its inertia scaled with it (same radius of gyration).
    pub fn with_mass(self, mass: f64) -> Self {
        Self { mass, centroid: self.centroid, inertia: self.inertia * mass / self.mass }
    }
}

/// Where frame 0 (the arm's mounting frame) sits on the base: modified D-H row `base -> 0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mount {
    /// `a_{-1}`: distance along the base x axis, m.
    pub a: f64,
    /// `theta_0`: fixed rotation of frame 0 relative to the base, degrees.
    #[serde(default)]
    pub theta_deg: f64,
}

/// One revolute joint and the link it drives.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// `a_{i-1}`: distance from the previous frame along its x axis, m.
    pub a: f64,
    /// Fixed offset added to the joint angle, degrees (`theta_i = q_i + offset`).
    #[serde(default)]
    pub theta_offset_deg: f64,
    /// Lower joint limit, degrees.
    pub min_deg: f64,
    /// Upper joint limit, degrees.
    pub max_deg: f64,
    /// Mass properties of the link, expressed in this joint's frame.
    pub link: Inertial,
}

/// The end-effector frame: modified D-H row `n -> e`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndEffector {
    /// `a_n`: distance from frame n along its x axis, m.
    pub a: f64,
}

/// The complete description of a free-floating base carrying a planar serial arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotDescription {
    /// A human-readable name.
    pub name: String,
    /// Mass properties of the base, expressed in the base frame.
    pub base: Inertial,
    /// The arm's mounting frame on the base.
    pub mount: Mount,
    /// The joints, from the base outwards.
    pub joints: Vec<JointSpec>,
    /// The end-effector frame.
    pub end_effector: EndEffector,
    /// An optional payload held rigidly by the last link, expressed in the end-effector frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload: Option<Inertial>,
}

/// The two built-in parameter sets of SPEC section 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ParameterSet {
    /// Table 2 of the paper taken literally: every link and the payload have 10 kg, a centroid at
    /// [0.25, 0] m in their frame and I_zz = 0.8333 kg m^2 (the inertia of a 1 m rod).
    Paper,
    /// A self-consistent variant: each 0.1 m, 10 kg link has its centroid at its midpoint and
    /// I = m L^2 / 12; the 10 kg payload sits at the end-effector point with the same inertia.
    UniformRod,
}

impl ParameterSet {
    /// Both sets, for tests and experiments that run over each.
    pub const ALL: [ParameterSet; 2] = [ParameterSet::Paper, ParameterSet::UniformRod];

    /// The set's name as used on the command line and in files: `paper` or `uniform-rod`.
    pub fn name(self) -> &'static str {
        match self {
            ParameterSet::Paper => "paper",
            ParameterSet::UniformRod => "uniform-rod",
        }
    }

    /// Parses `paper` or `uniform-rod`.
    ///
    /// # Errors
    /// [`Error::UnknownParameterSet`] for any other name.
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "paper" => Ok(ParameterSet::Paper),
            "uniform-rod" => Ok(ParameterSet::UniformRod),
            _ => Err(Error::UnknownParameterSet { name: name.to_owned() }),
        }
    }

    /// The paper's robot (3 joints) with this set's inertials.
    pub fn description(self) -> RobotDescription {
        self.chain(3)
    }

    /// A chain of `joints` equal 0.1 m links with this set's link inertials and the payload on the last
    /// link (SPEC section 2, "chains of other lengths"). Joint limits follow the paper: joint 1 in
    /// [-120, 120] deg, every other joint in [-160, 160] deg. `chain(3)` is the paper's robot.
    pub fn chain(self, joints: usize) -> RobotDescription {
        const LINK: f64 = 0.1;
        const LINK_MASS: f64 = 10.0;
        let (link, payload) = match self {
            ParameterSet::Paper => {
                let body = Inertial { mass: LINK_MASS, centroid: [0.25, 0.0], inertia: 0.8333 };
                (body, body)
            }
            ParameterSet::UniformRod => {
                let inertia = LINK_MASS * LINK * LINK / 12.0;
                (
                    Inertial { mass: LINK_MASS, centroid: [LINK / 2.0, 0.0], inertia },
                    Inertial { mass: LINK_MASS, centroid: [0.0, 0.0], inertia },
                )
            }
        };
        let joints = (0..joints)
            .map(|i| {
                let limit = if i == 0 { 120.0 } else { 160.0 };
                JointSpec {
                    a: if i == 0 { 0.0 } else { LINK },
                    theta_offset_deg: 0.0,
                    min_deg: -limit,
                    max_deg: limit,
                    link,
                }
            })
            .collect();
        RobotDescription {
            name: self.name().to_owned(),
            base: Inertial { mass: 500.0, centroid: [0.0, 0.0], inertia: 20.0 },
            mount: Mount { a: 0.05, theta_deg: 0.0 },
            joints,
            end_effector: EndEffector { a: LINK },
            payload: Some(payload),
        }
    }
}

impl RobotDescription {
    /// Parses a description from TOML and validates it.
    ///
    /// # Errors
    /// [`Error::Parse`] for malformed TOML, unknown keys, missing fields or wrong vector lengths (the
    /// message names the key); the errors of [`RobotDescription::validate`] for values out of range.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let description: Self = toml::from_str(text).map_err(|e| Error::Parse { message: e.to_string() })?;
        description.validate()?;
        Ok(description)
    }

    /// Serialises the description as TOML.
    ///
    /// # Errors
    /// [`Error::Parse`] if serialisation fails (it cannot for a description made of finite numbers).
    pub fn to_toml_string(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(|e| Error::Parse { message: e.to_string() })
    }

    /// Reads and validates a description file.
    ///
    /// # Errors
    /// [`Error::Io`] if the file cannot be read, then as [`RobotDescription::from_toml_str`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
        Self::from_toml_str(&text)
    }

    /// Writes the description atomically (a temporary file in the same folder, then a rename).
    ///
    /// # Errors
    /// [`Error::Io`] if the file cannot be written.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let text = self.to_toml_string()?;
        crate::files::write_atomic(path, text.as_bytes())
            .map_err(|source| Error::Io { path: path.display().to_string(), source })
    }

    /// A built-in description by name (`paper` or `uniform-rod`) or, failing that, a TOML file path.
    ///
    /// # Errors
    /// As [`RobotDescription::load`] when `name_or_path` is not a built-in name.
    pub fn builtin_or_file(name_or_path: &str) -> Result<Self> {
        match ParameterSet::from_name(name_or_path) {
            Ok(set) => Ok(set.description()),
            Err(_) => Self::load(name_or_path),
        }
    }

    /// The same robot with the base mass set to `mass` kg and the base inertia scaled with it
    /// (same radius of gyration), as in experiment E3.
    pub fn with_base_mass(mut self, mass: f64) -> Self {
        self.base = self.base.with_mass(mass);
        self
    }

    /// The same robot with the payload mass set to `mass` kg and its inertia scaled with it, as in E3.
    /// A robot without a payload gets one shaped like its last link, placed at the end-effector frame.
    pub fn with_payload_mass(mut self, mass: f64) -> Self {
        let template = self.payload.or_else(|| self.joints.last().map(|j| j.link));
        self.payload = template.map(|p| p.with_mass(mass));
        self
    }

    /// Checks every value: finite numbers, positive masses and inertias, non-negative distances, positive
    /// link lengths, ordered joint limits.
    ///
    /// # Errors
    /// [`Error::NoJoints`], [`Error::InvertedLimits`] or [`Error::InvalidParameter`] naming the field.
    pub fn validate(&self) -> Result<()> {
        if self.joints.is_empty() {
            return Err(Error::NoJoints);
        }
        if self.joints.len() > MAX_JOINTS {
            return Err(Error::TooManyJoints { max: MAX_JOINTS, got: self.joints.len() });
        }
        check_inertial("base", &self.base)?;
        check_distance("mount.a", self.mount.a)?;
        check_finite_field("mount.theta_deg", self.mount.theta_deg)?;
        for (i, joint) in self.joints.iter().enumerate() {
            let field = |name: &str| format!("joints[{i}].{name}");
            check_distance(&field("a"), joint.a)?;
            check_finite_field(&field("theta_offset_deg"), joint.theta_offset_deg)?;
            check_finite_field(&field("min_deg"), joint.min_deg)?;
            check_finite_field(&field("max_deg"), joint.max_deg)?;
            if joint.min_deg >= joint.max_deg {
                return Err(Error::InvertedLimits { joint: i + 1, min_deg: joint.min_deg, max_deg: joint.max_deg });
            }
            check_inertial(&field("link"), &joint.link)?;
            // Link i is the segment from frame i to frame i+1, so its length is the next joint's `a`
            // (or the end-effector's for the last link). A zero-length link has no direction.
            let (length_field, length) = match self.joints.get(i + 1) {
                Some(next) => (format!("joints[{}].a", i + 1), next.a),
                None => ("end_effector.a".to_owned(), self.end_effector.a),
            };
            if length.is_finite() && length <= 0.0 {
                return Err(Error::InvalidParameter {
                    field: length_field,
                    value: length,
                    reason: "is the length of a link and must be > 0",
                });
            }
        }
        check_distance("end_effector.a", self.end_effector.a)?;
        if let Some(payload) = &self.payload {
            check_inertial("payload", payload)?;
        }
        Ok(())
    }
}

fn check_finite_field(field: &str, value: f64) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(Error::InvalidParameter { field: field.to_owned(), value, reason: "must be finite" })
    }
}

fn check_distance(field: &str, value: f64) -> Result<()> {
    check_finite_field(field, value)?;
    if value < 0.0 {
        return Err(Error::InvalidParameter {
            field: field.to_owned(),
            value,
            reason: "is a distance and must be >= 0",
        });
    }
    Ok(())
}

fn check_inertial(prefix: &str, body: &Inertial) -> Result<()> {
    let positive = |name: &str, value: f64| -> Result<()> {
        let field = format!("{prefix}.{name}");
        check_finite_field(&field, value)?;
        if value <= 0.0 {
            return Err(Error::InvalidParameter { field, value, reason: "must be > 0" });
        }
        Ok(())
    };
    positive("mass", body.mass)?;
    positive("inertia", body.inertia)?;
    check_finite_field(&format!("{prefix}.centroid[0]"), body.centroid[0])?;
    check_finite_field(&format!("{prefix}.centroid[1]"), body.centroid[1])
}
