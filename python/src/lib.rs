//! `spacebot._native`: the Rust side of the `spacebot` Python package. The kinematics as numpy arrays,
//! the null-space environment and its vector environment (stepped with the GIL released), the deployed
//! models, the classical baselines and the evaluation. The Gymnasium classes are Python
//! (`python/spacebot/`), thin over these.

use std::path::PathBuf;

use nalgebra::Vector3;
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use spacebot_dyn::math::{JointVector, Real};
use spacebot_dyn::spatial::{SpatialDynamics, SpatialJacobian, SpatialRobot, SpatialState};
use spacebot_dyn::{FreeFloatingRobot, GeneralizedJacobian, RobotDescription, RobotState};
use spacebot_planner::episodes::Distribution;
use spacebot_planner::kind::Spatial;
use spacebot_planner::{ActionKind, NullSpacePolicy, Observation, Scenario, StateKind, StateWriter};
use spacebot_rl::{DistributionSource, EnvConfig, Environment, NullSpaceEnv, RewardConfig, VectorEnv};

create_exception!(
    _native,
    SpacebotError,
    PyValueError,
    "An error of spacebot's Rust core (bad input, a malformed file, a numerical failure); the message is Rust's."
);

fn err(e: impl std::fmt::Display) -> PyErr {
    SpacebotError::new_err(e.to_string())
}

fn matrix<'py>(py: Python<'py>, m: &nalgebra::DMatrix<Real>) -> PyResult<Bound<'py, PyArray2<Real>>> {
    let rows: Vec<Vec<Real>> = (0..m.nrows()).map(|i| m.row(i).iter().copied().collect()).collect();
    PyArray2::from_vec2(py, &rows).map_err(err)
}

fn finite(what: &str, values: &[Real], len: usize) -> PyResult<()> {
    if values.len() != len {
        return Err(err(format!("{what} has length {}, expected {len}", values.len())));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(err(format!("{what}[{i}] = {} is not finite", values[i])));
    }
    Ok(())
}

/// A free-floating robot, planar (a TOML description or a built-in set) or spatial (a URDF file): its
/// description and the kinematics of any state.
#[pyclass(name = "Robot", module = "spacebot._native", frozen)]
struct PyRobot {
    robot: Kind,
}

enum Kind {
    Planar(Box<FreeFloatingRobot>),
    Spatial(Box<SpatialRobot>),
}

fn array2<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    at: impl Fn(usize, usize) -> Real,
) -> PyResult<Bound<'py, PyArray2<Real>>> {
    matrix(py, &nalgebra::DMatrix::from_fn(rows, cols, at))
}

#[pymethods]
impl PyRobot {
    /// The paper's robot (Table 1).
    #[staticmethod]
    fn paper() -> PyResult<Self> {
        Self::named("paper")
    }

    /// A built-in parameter set by name (`paper`, `uniform-rod`).
    #[staticmethod]
    fn named(name: &str) -> PyResult<Self> {
        let description = RobotDescription::builtin_or_file(name).map_err(err)?;
        Ok(Self { robot: Kind::Planar(Box::new(FreeFloatingRobot::new(description).map_err(err)?)) })
    }

    /// A robot TOML file (validated; errors name the key).
    #[staticmethod]
    fn from_toml(path: PathBuf) -> PyResult<Self> {
        let description = RobotDescription::load(&path).map_err(err)?;
        Ok(Self { robot: Kind::Planar(Box::new(FreeFloatingRobot::new(description).map_err(err)?)) })
    }

    /// A spatial robot from a URDF file, with its settings from the TOML file beside it (same stem);
    /// `ee_link` names the end-effector link (default: the chain's last). Errors name the element and
    /// the field.
    #[staticmethod]
    #[pyo3(signature = (path, ee_link=None))]
    fn from_urdf(path: PathBuf, ee_link: Option<&str>) -> PyResult<Self> {
        Ok(Self { robot: Kind::Spatial(Box::new(SpatialRobot::from_urdf(&path, ee_link).map_err(err)?)) })
    }

    /// The robot's name.
    #[getter]
    fn name(&self) -> String {
        match &self.robot {
            Kind::Planar(r) => r.description().name.clone(),
            Kind::Spatial(r) => r.description().name.clone(),
        }
    }

    /// `planar` or `spatial`.
    #[getter]
    fn kind(&self) -> &'static str {
        match &self.robot {
            Kind::Planar(_) => "planar",
            Kind::Spatial(_) => "spatial",
        }
    }

    /// The number of joints.
    #[getter]
    fn joints(&self) -> usize {
        match &self.robot {
            Kind::Planar(r) => r.joints(),
            Kind::Spatial(r) => r.joints(),
        }
    }

    /// Joint limits `(q_min, q_max)`, rad (infinite for a continuous joint).
    fn joint_limits<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<Real>>, Bound<'py, PyArray1<Real>>) {
        let (lo, hi) = match &self.robot {
            Kind::Planar(r) => (r.q_min(), r.q_max()),
            Kind::Spatial(r) => (r.q_min(), r.q_max()),
        };
        (PyArray1::from_slice(py, lo.as_slice()), PyArray1::from_slice(py, hi.as_slice()))
    }

    /// The kinematics at a base pose and joint angles `q` (rad), with zero momentum, as a dict of float64
    /// arrays.
    ///
    /// Planar: `base = [x, y, theta]` (m, rad); `J_bm` (3 x n), `J_f` (2 x n), `N_f` (n x n),
    /// `null_vector` (n, for one redundant joint; None otherwise), `joint_positions` ((n + 1) x 2: every
    /// joint's origin, then the end-effector), `end_effector` (2) and `singular_values` (2).
    ///
    /// Spatial: `base = [x, y, z, roll, pitch, yaw]` (m, rad; URDF's R = Rz(yaw) Ry(pitch) Rx(roll)) or
    /// `[x, y, z, qw, qx, qy, qz]` (a unit quaternion); velocities in world axes. `J_bm` (6 x n: the base
    /// origin's velocity, then its angular velocity), `J_f` (6 x n, the end-effector's `J*`), `N_f`,
    /// `null_vector` (for seven joints away from singularities; None otherwise), `joint_positions`
    /// ((n + 1) x 3), `end_effector` (3), `end_effector_rotation` (3 x 3), `singular_values` (6, of
    /// `diag(I, L I) J*` with `L` the reach), the momentum map `H_b` (6 x 6) and `H_bm` (6 x n) about the
    /// base origin, the generalized inertia matrix `mass_matrix` ((6 + n) square, velocities
    /// `[v_b, omega_b, q_dot]`) and `center_of_mass` (3).
    fn kinematics<'py>(&self, py: Python<'py>, base: Vec<Real>, q: Vec<Real>) -> PyResult<Bound<'py, PyDict>> {
        match &self.robot {
            Kind::Planar(robot) => planar_kinematics(py, robot, base, q),
            Kind::Spatial(robot) => spatial_kinematics(py, robot, base, q),
        }
    }

    fn __repr__(&self) -> String {
        format!("Robot({:?}, joints={}, kind={:?})", self.name(), self.joints(), self.kind())
    }
}

fn planar_kinematics<'py>(
    py: Python<'py>,
    robot: &FreeFloatingRobot,
    base: Vec<Real>,
    q: Vec<Real>,
) -> PyResult<Bound<'py, PyDict>> {
    let n = robot.joints();
    finite("base", &base, 3)?;
    finite("q", &q, n)?;
    let state = RobotState::new(Vector3::new(base[0], base[1], base[2]), JointVector::from_vec(q));
    let mut jacobian = GeneralizedJacobian::new(robot);
    jacobian.update(robot, &state).map_err(err)?;
    let out = PyDict::new(py);
    out.set_item("J_bm", array2(py, 3, n, |i, j| jacobian.j_bm()[(i, j)])?)?;
    out.set_item("J_f", array2(py, 2, n, |i, j| jacobian.j_f()[(i, j)])?)?;
    out.set_item("N_f", array2(py, n, n, |i, j| jacobian.null_projector()[(i, j)])?)?;
    match jacobian.null_vector() {
        Ok(v) => out.set_item("null_vector", PyArray1::from_slice(py, v.as_slice()))?,
        Err(_) => out.set_item("null_vector", py.None())?,
    }
    let frames = jacobian.frames();
    let mut points: Vec<Vec<Real>> = frames.joint_origin.iter().map(|p| vec![p.x, p.y]).collect();
    points.push(vec![frames.end_effector.x, frames.end_effector.y]);
    out.set_item("joint_positions", PyArray2::from_vec2(py, &points).map_err(err)?)?;
    out.set_item("end_effector", PyArray1::from_slice(py, &[frames.end_effector.x, frames.end_effector.y]))?;
    out.set_item("singular_values", PyArray1::from_slice(py, &jacobian.singular_values()))?;
    Ok(out)
}

fn spatial_kinematics<'py>(
    py: Python<'py>,
    robot: &SpatialRobot,
    base: Vec<Real>,
    q: Vec<Real>,
) -> PyResult<Bound<'py, PyDict>> {
    use spacebot_dyn::math::{Iso3, Quat, Vec3};
    let n = robot.joints();
    let rotation = match base.len() {
        6 => {
            finite("base", &base, 6)?;
            Quat::from_euler_angles(base[3], base[4], base[5])
        }
        7 => {
            finite("base", &base, 7)?;
            let raw = nalgebra::Quaternion::new(base[3], base[4], base[5], base[6]);
            if (raw.norm() - 1.0).abs() > 1e-9 {
                return Err(err(format!("base quaternion [qw, qx, qy, qz] has norm {}, expected 1", raw.norm())));
            }
            Quat::new_normalize(raw)
        }
        len => {
            return Err(err(format!(
                "base has length {len}, expected 6 ([x, y, z, roll, pitch, yaw]) or 7 ([x, y, z, qw, qx, qy, qz])"
            )));
        }
    };
    finite("q", &q, n)?;
    let state = SpatialState::new(
        Iso3::from_parts(Vec3::new(base[0], base[1], base[2]).into(), rotation),
        JointVector::from_vec(q),
    );
    let mut jacobian = SpatialJacobian::new(robot);
    jacobian.update(robot, &state).map_err(err)?;
    let out = PyDict::new(py);
    out.set_item("J_bm", array2(py, 6, n, |i, j| jacobian.j_bm()[(i, j)])?)?;
    out.set_item("J_f", array2(py, 6, n, |i, j| jacobian.j_f()[(i, j)])?)?;
    out.set_item("N_f", array2(py, n, n, |i, j| jacobian.null_projector()[(i, j)])?)?;
    out.set_item("H_b", array2(py, 6, 6, |i, j| jacobian.h_b()[(i, j)])?)?;
    out.set_item("H_bm", array2(py, 6, n, |i, j| jacobian.h_bm()[(i, j)])?)?;
    match jacobian.null_vector() {
        Ok(v) => out.set_item("null_vector", PyArray1::from_slice(py, v.as_slice()))?,
        Err(_) => out.set_item("null_vector", py.None())?,
    }
    let frames = jacobian.frames();
    let mut points: Vec<Vec<Real>> = frames.joint_origin.iter().map(|p| p.as_slice().to_vec()).collect();
    let ee = frames.end_effector_position();
    points.push(ee.as_slice().to_vec());
    out.set_item("joint_positions", PyArray2::from_vec2(py, &points).map_err(err)?)?;
    out.set_item("end_effector", PyArray1::from_slice(py, ee.as_slice()))?;
    let r = frames.end_effector.rotation.to_rotation_matrix();
    out.set_item("end_effector_rotation", array2(py, 3, 3, |i, j| r[(i, j)])?)?;
    out.set_item("center_of_mass", PyArray1::from_slice(py, frames.center_of_mass.as_slice()))?;
    let sigma = jacobian.singular_values().map_err(err)?.to_vec();
    out.set_item("singular_values", PyArray1::from_slice(py, &sigma))?;
    let mut dynamics = SpatialDynamics::new(robot);
    let m = dynamics.mass_matrix(robot, &state).map_err(err)?;
    out.set_item("mass_matrix", matrix(py, m)?)?;
    Ok(out)
}

/// The settings every environment constructor takes, parsed once.
fn env_config<K: PyKind>(
    state: &str,
    action: &str,
    action_repeat: usize,
    max_steps: usize,
    distribution: &str,
    obstacles: usize,
    reward: Option<&Bound<'_, PyDict>>,
    robot: Option<&str>,
    tube_mm: Real,
    filter: bool,
) -> PyResult<(EnvConfig<K>, DistributionSource)>
where
    DistributionSource: spacebot_rl::EpisodeSource<K>,
{
    // The settings on the plane's configuration; the kind's robot then replaces its robot.
    let mut config: EnvConfig = EnvConfig {
        state: StateKind::from_name(state).map_err(err)?,
        action: ActionKind::from_name(action).map_err(err)?,
        action_repeat,
        max_steps,
        delta: spacebot_planner::relaxed::delta_from_mm(tube_mm).map_err(|_| {
            err(format!("tube_mm = {tube_mm} must be finite, >= 0 and at most 50 (the tube's radius in mm)"))
        })?,
        filter,
        ..EnvConfig::default()
    };
    if let Some(reward) = reward {
        let mut map = serde_json::Map::new();
        for (key, value) in reward.iter() {
            let key: String = key.extract().map_err(|_| err("reward keys must be strings"))?;
            let value: Real = value.extract().map_err(|_| err(format!("reward `{key}` must be a number")))?;
            let number = serde_json::Number::from_f64(value)
                .ok_or_else(|| err(format!("reward `{key}` = {value} is not finite")))?;
            map.insert(key, serde_json::Value::Number(number));
        }
        config.reward = serde_json::from_value::<RewardConfig>(serde_json::Value::Object(map))
            .map_err(|e| err(format!("reward: {e}")))?;
        config.reward.validate().map_err(err)?;
    }
    let source = DistributionSource { distribution: Distribution::from_name(distribution).map_err(err)?, obstacles };
    // Built once here so that a bad setting fails at construction, not at the first reset.
    spacebot_planner::check_count("obstacles", obstacles, spacebot_planner::MAX_OBSTACLES).map_err(err)?;
    Ok((K::config(robot, config)?, source))
}

/// The observation bounds of a configuration.
fn bounds(env: &NullSpaceEnv<DistributionSource>) -> (Vec<Real>, Vec<Real>) {
    let robot = env.simulator().robot();
    env.config().state.bounds(
        robot.q_min().as_slice(),
        robot.q_max().as_slice(),
        env.geometry().config().sensing_range,
        env.simulator().scenario().geometry.safe_distance,
    )
}

/// What the Python environment needs of a kind of robot beyond the environment's seam: its
/// configuration from the constructor's settings, its observation bounds, the kind's parts of the full
/// state, its scenario files, its oracle and its figure.
trait PyKind: spacebot_rl::EnvKind
where
    DistributionSource: spacebot_rl::EpisodeSource<Self>,
{
    /// The configuration of the settings `planar` parsed (its robot the plane's) for `robot`.
    fn config(robot: Option<&str>, planar: EnvConfig) -> PyResult<EnvConfig<Self>>;
    /// The true bounds of the observation.
    fn bounds(env: &NullSpaceEnv<DistributionSource, Self>) -> (Vec<Real>, Vec<Real>);
    /// The base pose, the end-effector and its target, and the obstacles' centres into `out`.
    fn state_into(env: &NullSpaceEnv<DistributionSource, Self>, out: &Bound<'_, PyDict>) -> PyResult<()>;
    /// A scenario file (or, in the plane, a built-in name).
    fn scenario(name: &str) -> PyResult<Scenario<Self>>;
    /// The oracle's verdict on the static scene as it stands (none for a moving one).
    fn oracle_feasible(env: &NullSpaceEnv<DistributionSource, Self>) -> PyResult<Option<bool>>;
    /// `simulate`'s figure of the recorded run, RGB bytes.
    fn render(env: &NullSpaceEnv<DistributionSource, Self>, width: u32, height: u32) -> PyResult<Vec<u8>>;
}

/// Rows of points as a `rows x dim` array (`0 x dim` for none).
fn points<'py>(py: Python<'py>, rows: Vec<Vec<Real>>, dim: usize) -> PyResult<Bound<'py, PyArray2<Real>>> {
    if rows.is_empty() { Ok(PyArray2::zeros(py, [0, dim], false)) } else { PyArray2::from_vec2(py, &rows).map_err(err) }
}

impl PyKind for spacebot_planner::kind::Planar {
    fn config(robot: Option<&str>, mut planar: EnvConfig) -> PyResult<EnvConfig> {
        if let Some(robot) = robot {
            planar.robot = RobotDescription::builtin_or_file(robot).map_err(err)?;
        }
        Ok(planar)
    }

    fn bounds(env: &NullSpaceEnv<DistributionSource>) -> (Vec<Real>, Vec<Real>) {
        bounds(env)
    }

    fn state_into(env: &NullSpaceEnv<DistributionSource>, out: &Bound<'_, PyDict>) -> PyResult<()> {
        let py = out.py();
        let sim = env.simulator();
        let o = sim.observation();
        out.set_item("base", PyArray1::from_slice(py, o.state.base.as_slice()))?;
        let ee = o.jacobian.frames().end_effector;
        out.set_item("end_effector", PyArray1::from_slice(py, &[ee.x, ee.y]))?;
        let target = sim.desired_position();
        out.set_item("end_effector_target", PyArray1::from_slice(py, &[target.x, target.y]))?;
        let centres = o.obstacles.iter().map(|d| vec![d.center.x, d.center.y]).collect();
        out.set_item("obstacles", points(py, centres, 2)?)?;
        Ok(())
    }

    fn scenario(name: &str) -> PyResult<Scenario> {
        Scenario::builtin_or_file(name).map_err(|e| err(format!("scenario `{name}`: {e}")))
    }

    fn oracle_feasible(env: &NullSpaceEnv<DistributionSource>) -> PyResult<Option<bool>> {
        let sim = env.simulator();
        if sim.scenario().succeeds_at_end() {
            return Ok(None);
        }
        let o = sim.observation();
        let config = spacebot_bench::OracleConfig { steps: env.config().max_steps, ..Default::default() };
        let mut oracle = spacebot_bench::Oracle::new(o.robot, *env.geometry(), config).map_err(err)?;
        let verdict = oracle.decide(o.robot, o.state, o.obstacles).map_err(err)?;
        Ok(Some(verdict.is_feasible()))
    }

    fn render(env: &NullSpaceEnv<DistributionSource>, width: u32, height: u32) -> PyResult<Vec<u8>> {
        let trace = env.trace().ok_or_else(|| err("rendering needs the recorded run (record=True)"))?;
        let sim = env.simulator();
        let scenario = sim.scenario();
        spacebot_plot::run_figure_rgb(
            trace,
            sim.robot(),
            scenario.obstacles.len(),
            scenario.geometry.safe_distance,
            width,
            height,
        )
        .map_err(err)
    }
}

impl PyKind for Spatial {
    fn config(robot: Option<&str>, planar: EnvConfig) -> PyResult<EnvConfig<Spatial>> {
        let path = robot.ok_or_else(|| err("a spatial environment needs robot=PATH.urdf"))?;
        let description = spacebot_dyn::spatial::urdf::load_urdf(std::path::Path::new(path), None)
            .map_err(|e| err(format!("robot `{path}`: {e}")))?;
        let EnvConfig { max_steps, reward, state, action, action_repeat, delta, filter, .. } = planar;
        Ok(EnvConfig { robot: description, max_steps, reward, state, action, action_repeat, delta, filter })
    }

    fn bounds(env: &NullSpaceEnv<DistributionSource, Spatial>) -> (Vec<Real>, Vec<Real>) {
        let robot = env.simulator().robot();
        let scenario = env.simulator().scenario();
        env.config().state.bounds_in(
            3,
            robot.q_min().as_slice(),
            robot.q_max().as_slice(),
            scenario.geometry.sensing_range,
            scenario.geometry.safe_distance,
        )
    }

    fn state_into(env: &NullSpaceEnv<DistributionSource, Spatial>, out: &Bound<'_, PyDict>) -> PyResult<()> {
        let py = out.py();
        let sim = env.simulator();
        let o = sim.observation();
        let (t, r) = (o.state.base.translation.vector, o.state.base.rotation);
        out.set_item("base", PyArray1::from_slice(py, &[t.x, t.y, t.z, r.w, r.i, r.j, r.k]))?;
        let ee = o.jacobian.frames().end_effector_position();
        out.set_item("end_effector", PyArray1::from_slice(py, ee.as_slice()))?;
        out.set_item("end_effector_target", PyArray1::from_slice(py, sim.desired_position().as_slice()))?;
        let centres = o.obstacles.iter().map(|d| d.center.as_slice().to_vec()).collect();
        out.set_item("obstacles", points(py, centres, 3)?)?;
        Ok(())
    }

    fn scenario(name: &str) -> PyResult<Scenario<Spatial>> {
        Scenario::<Spatial>::load_toml(name).map_err(|e| err(format!("scenario `{name}`: {e}")))
    }

    fn oracle_feasible(env: &NullSpaceEnv<DistributionSource, Spatial>) -> PyResult<Option<bool>> {
        let sim = env.simulator();
        if sim.scenario().succeeds_at_end() {
            return Ok(None);
        }
        let o = sim.observation();
        let config = spacebot_bench::OracleConfig::for_robot::<Spatial>(&sim.scenario().robot, env.config().max_steps);
        let mut oracle =
            spacebot_bench::Oracle::<Spatial>::for_robot(o.robot, *env.geometry(), o.safe_distance, config)
                .map_err(err)?;
        let verdict = oracle.decide(o.robot, o.state, o.obstacles).map_err(err)?;
        Ok(Some(verdict.is_feasible()))
    }

    fn render(env: &NullSpaceEnv<DistributionSource, Spatial>, width: u32, height: u32) -> PyResult<Vec<u8>> {
        let trace = env.trace().ok_or_else(|| err("rendering needs the recorded run (record=True)"))?;
        let sim = env.simulator();
        let scenario = sim.scenario();
        let radii: Vec<f64> = scenario.obstacles.iter().map(|o| o.radius).collect();
        spacebot_plot::spatial_run_figure_rgb(
            trace,
            sim.robot(),
            &radii,
            scenario.geometry.safe_distance,
            width,
            height,
        )
        .map_err(err)
    }
}

/// One null-space environment class over a kind of robot: `NativeEnv` (planar) and `NativeSpatialEnv`
/// share every method; the kind's own parts are [`PyKind`]'s.
macro_rules! env_class {
    ($class:ident, $name:literal, $kind:ty, $doc:literal) => {
        #[doc = $doc]
        #[pyclass(name = $name, module = "spacebot._native", unsendable)]
        struct $class {
            env: NullSpaceEnv<DistributionSource, $kind>,
            observation: Vec<Real>,
            action: Vec<Real>,
            /// The last step's filter interventions and end-effector deviation (m).
            last: (usize, Real),
        }

        #[pymethods]
        impl $class {
            #[new]
            #[pyo3(signature = (state="paper", action="joint", action_repeat=1, max_steps=600, distribution="free", obstacles=1, reward=None, robot=None, tube_mm=0.0, filter=false))]
            fn new(
                state: &str,
                action: &str,
                action_repeat: usize,
                max_steps: usize,
                distribution: &str,
                obstacles: usize,
                reward: Option<&Bound<'_, PyDict>>,
                robot: Option<&str>,
                tube_mm: Real,
                filter: bool,
            ) -> PyResult<Self> {
                let (config, source) = env_config::<$kind>(
                    state,
                    action,
                    action_repeat,
                    max_steps,
                    distribution,
                    obstacles,
                    reward,
                    robot,
                    tube_mm,
                    filter,
                )?;
                let env = NullSpaceEnv::new(config, source).map_err(err)?;
                Ok(Self {
                    observation: vec![0.0; env.observation_len()],
                    action: vec![0.0; env.action_len()],
                    last: (0, 0.0),
                    env,
                })
            }

            /// The number of decisions of a discrete action kind (0 for a continuous one).
            #[getter]
            fn decisions(&self) -> usize {
                self.env.config().action.decisions()
            }

            /// The last step's periods in which the safety filter changed the command (0 without `filter`).
            #[getter]
            fn last_interventions(&self) -> usize {
                self.last.0
            }

            /// The end-effector's deviation from its path after the last step, m.
            #[getter]
            fn last_deviation(&self) -> Real {
                self.last.1
            }

            /// The observation length.
            #[getter]
            fn observation_len(&self) -> usize {
                self.env.observation_len()
            }

            /// The action length.
            #[getter]
            fn action_len(&self) -> usize {
                self.env.action_len()
            }

            /// The state kind's name.
            #[getter]
            fn state_kind(&self) -> &'static str {
                self.env.config().state.name()
            }

            /// The action kind's name.
            #[getter]
            fn action_kind(&self) -> &'static str {
                self.env.config().action.name()
            }

            /// The kind of robot (`planar`, `spatial`).
            #[getter]
            fn robot_kind(&self) -> &'static str {
                <$kind as spacebot_planner::kind::RobotKind>::NAME
            }

            /// The true bounds of the observation, `(low, high)` (infinite where no finite bound exists).
            fn observation_bounds<'py>(
                &self,
                py: Python<'py>,
            ) -> (Bound<'py, PyArray1<Real>>, Bound<'py, PyArray1<Real>>) {
                let (low, high) = <$kind as PyKind>::bounds(&self.env);
                (PyArray1::from_vec(py, low), PyArray1::from_vec(py, high))
            }

            /// Starts the episode drawn from `seed` and returns its first observation.
            fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> PyResult<Bound<'py, PyArray1<Real>>> {
                self.env.reset(seed, &mut self.observation).map_err(err)?;
                Ok(PyArray1::from_slice(py, &self.observation))
            }

            /// Starts the scenario `scenario` (a scenario TOML file; in the plane also a built-in name
            /// such as `paper-dynamic`) and returns its first observation.
            fn reset_scenario<'py>(
                &mut self,
                py: Python<'py>,
                scenario: &str,
            ) -> PyResult<Bound<'py, PyArray1<Real>>> {
                let scenario = <$kind as PyKind>::scenario(scenario)?;
                self.env.reset_scenario(scenario, &mut self.observation).map_err(err)?;
                Ok(PyArray1::from_slice(py, &self.observation))
            }

            /// One step: `(observation, reward, terminated, truncated, success, collision, min_clearance,
            /// steps, clearances)`, the last every component's clearance (base, then each link).
            #[allow(clippy::type_complexity)]
            fn step<'py>(
                &mut self,
                py: Python<'py>,
                action: &Bound<'py, PyAny>,
            ) -> PyResult<(
                Bound<'py, PyArray1<Real>>,
                Real,
                bool,
                bool,
                bool,
                bool,
                Real,
                usize,
                Bound<'py, PyArray1<Real>>,
            )> {
                read_action(action, &mut self.action)?;
                let t = self.env.step(&self.action, &mut self.observation).map_err(err)?;
                self.last = (t.info.interventions, t.info.deviation);
                let clearances = <$kind as spacebot_planner::kind::RobotKind>::component_clearances(
                    self.env.simulator().clearances(),
                );
                Ok((
                    PyArray1::from_slice(py, &self.observation),
                    t.reward,
                    t.terminated,
                    t.truncated,
                    t.info.success,
                    t.info.collision,
                    t.info.min_clearance,
                    t.info.steps,
                    PyArray1::from_iter(py, clearances),
                ))
            }

            /// Benchmark helper: steps the environment `steps` times in Rust with the fixed `action` (a
            /// new episode, from seeds 0, 1, ..., whenever one ends; resets not timed) and returns the
            /// mean seconds of one step, the Rust step that `step` wraps.
            fn _bench_time_steps(&mut self, py: Python<'_>, steps: usize, action: Vec<Real>) -> PyResult<Real> {
                finite("action", &action, self.action.len())?;
                let (env, observation) = (&mut self.env, &mut self.observation);
                py.detach(|| -> spacebot_rl::Result<Real> {
                    let mut seed = 0;
                    env.reset(seed, observation)?;
                    let mut stepping = std::time::Duration::ZERO;
                    for _ in 0..steps {
                        let started = std::time::Instant::now();
                        let t = env.step(&action, observation)?;
                        stepping += started.elapsed();
                        if t.terminated || t.truncated {
                            seed += 1;
                            env.reset(seed, observation)?;
                        }
                    }
                    Ok(stepping.as_secs_f64() / steps.max(1) as Real)
                })
                .map_err(err)
            }

            /// Records the run from the next reset on (`False`: stops and drops the record).
            fn set_recording(&mut self, on: bool) {
                self.env.set_recording(on);
            }

            /// The episode so far while recording: `(columns, rows x columns array)`, the columns of
            /// `cargo xtask simulate`'s CSV. None when not recording.
            #[allow(clippy::type_complexity)]
            fn trace<'py>(&self, py: Python<'py>) -> PyResult<Option<(Vec<String>, Bound<'py, PyArray2<Real>>)>> {
                let Some(trace) = self.env.trace() else { return Ok(None) };
                let rows: Vec<Vec<Real>> = (0..trace.rows()).map(|i| trace.row(i).to_vec()).collect();
                let array = if rows.is_empty() {
                    PyArray2::zeros(py, [0, trace.columns().len()], false)
                } else {
                    PyArray2::from_vec2(py, &rows).map_err(err)?
                };
                Ok(Some((trace.columns().to_vec(), array)))
            }

            /// The figure of `cargo xtask simulate` of the episode so far (recording must be on),
            /// `height x width x 3` uint8 RGB (planar robots).
            fn render_rgb<'py>(&self, py: Python<'py>, width: u32, height: u32) -> PyResult<Bound<'py, PyArray3<u8>>> {
                let buffer = <$kind as PyKind>::render(&self.env, width, height)?;
                PyArray1::from_vec(py, buffer).reshape([height as usize, width as usize, 3])
            }

            /// The full state: time, base pose (`[x, y, theta]`, or `[x, y, z, qw, qx, qy, qz]` in
            /// space), joint angles and rates, end-effector and its target, obstacle centres and radii,
            /// every component's clearance, `d_s`, `phi_max` and the step count.
            fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                let sim = self.env.simulator();
                let o = sim.observation();
                let out = PyDict::new(py);
                out.set_item("time", o.time)?;
                out.set_item("steps", sim.steps())?;
                out.set_item("q", PyArray1::from_slice(py, o.state.q.as_slice()))?;
                out.set_item("qdot", PyArray1::from_slice(py, o.qdot.as_slice()))?;
                <$kind as PyKind>::state_into(&self.env, &out)?;
                out.set_item("obstacle_radii", PyArray1::from_vec(py, o.obstacles.iter().map(|d| d.radius).collect()))?;
                let clearances: Vec<Real> =
                    <$kind as spacebot_planner::kind::RobotKind>::component_clearances(o.clearances).collect();
                out.set_item("clearances", PyArray1::from_vec(py, clearances))?;
                out.set_item("safe_distance", o.safe_distance)?;
                out.set_item("phi_max", o.phi_max)?;
                out.set_item("scenario", &sim.scenario().name)?;
                Ok(out)
            }

            /// The feasibility oracle's verdict on the episode as it stands now (a static scene: whether
            /// a walk along the null-space curve clears every obstacle), or None for a moving scene.
            fn oracle_feasible(&self) -> PyResult<Option<bool>> {
                <$kind as PyKind>::oracle_feasible(&self.env)
            }
        }
    };
}

env_class!(
    PyEnv,
    "NativeEnv",
    spacebot_planner::kind::Planar,
    "One null-space environment of a planar robot (the Rust `NullSpaceEnv`), stepped from Python."
);
env_class!(
    PySpatialEnv,
    "NativeSpatialEnv",
    Spatial,
    "One null-space environment of a spatial robot (`NullSpaceEnv<_, Spatial>`; `robot` a URDF file), stepped from Python."
);

/// Copies an action (a float64 array or a sequence of numbers) of `buffer`'s length into it.
fn read_action(action: &Bound<'_, PyAny>, buffer: &mut [Real]) -> PyResult<()> {
    let expected = buffer.len();
    let wrong = |got: usize| err(format!("action has length {got}, expected {expected}"));
    if let Ok(array) = action.extract::<PyReadonlyArray1<'_, Real>>() {
        let slice = array.as_slice().map_err(err)?;
        if slice.len() != expected {
            return Err(wrong(slice.len()));
        }
        buffer.copy_from_slice(slice);
    } else {
        let values: Vec<Real> =
            action.extract().map_err(|_| err(format!("action must be a sequence of {expected} numbers")))?;
        if values.len() != expected {
            return Err(wrong(values.len()));
        }
        buffer.copy_from_slice(&values);
    }
    Ok(())
}

type VectorStep<'py> = (
    Bound<'py, PyArray2<Real>>,
    Bound<'py, PyArray1<Real>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyDict>,
);

/// One vector environment class over a kind of robot: `NativeVectorEnv` (planar) and
/// `NativeSpatialVectorEnv` share every method.
macro_rules! vector_class {
    ($class:ident, $name:literal, $kind:ty, $doc:literal) => {
#[doc = $doc]
#[pyclass(name = $name, module = "spacebot._native")]
struct $class {
    vector: VectorEnv<$kind>,
    low: Vec<Real>,
    high: Vec<Real>,
    action_kind: ActionKind,
}

impl $class {
    fn outputs<'py>(&self, py: Python<'py>) -> PyResult<VectorStep<'py>> {
        let o = self.vector.outputs();
        let n = self.vector.len();
        let obs = PyArray1::from_slice(py, &o.observations).reshape([n, self.vector.observation_len()])?;
        let info = PyDict::new(py);
        info.set_item("success", PyArray1::from_slice(py, &o.success))?;
        info.set_item("collision", PyArray1::from_slice(py, &o.collision))?;
        info.set_item("min_clearance", PyArray1::from_slice(py, &o.min_clearance))?;
        info.set_item("reset", PyArray1::from_slice(py, &o.reset))?;
        Ok((
            obs,
            PyArray1::from_slice(py, &o.rewards),
            PyArray1::from_slice(py, &o.terminated),
            PyArray1::from_slice(py, &o.truncated),
            info,
        ))
    }
}

#[pymethods]
impl $class {
    #[new]
    #[pyo3(signature = (num_envs, threads=None, state="paper", action="joint", action_repeat=1, max_steps=600, distribution="free", obstacles=1, reward=None, robot=None, tube_mm=0.0, filter=false))]
    fn new(
        num_envs: usize,
        threads: Option<usize>,
        state: &str,
        action: &str,
        action_repeat: usize,
        max_steps: usize,
        distribution: &str,
        obstacles: usize,
        reward: Option<&Bound<'_, PyDict>>,
        robot: Option<&str>,
        tube_mm: Real,
        filter: bool,
    ) -> PyResult<Self> {
        let (config, source) = env_config::<$kind>(
            state,
            action,
            action_repeat,
            max_steps,
            distribution,
            obstacles,
            reward,
            robot,
            tube_mm,
            filter,
        )?;
        let probe = NullSpaceEnv::new(config.clone(), source).map_err(err)?;
        let (low, high) = <$kind as PyKind>::bounds(&probe);
        let threads = threads.unwrap_or_else(spacebot_bench::default_threads);
        let vector = VectorEnv::new(&config, source, num_envs, threads).map_err(err)?;
        Ok(Self { vector, low, high, action_kind: config.action })
    }

    /// The number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.vector.len()
    }

    /// The number of decisions of a discrete action kind (0 for a continuous one).
    #[getter]
    fn decisions(&self) -> usize {
        self.action_kind.decisions()
    }

    /// The threads that step them.
    #[getter]
    fn threads(&self) -> usize {
        self.vector.threads()
    }

    /// One environment's observation length.
    #[getter]
    fn observation_len(&self) -> usize {
        self.vector.observation_len()
    }

    /// One environment's action length.
    #[getter]
    fn action_len(&self) -> usize {
        self.vector.action_len()
    }

    /// The action kind's name.
    #[getter]
    fn action_kind(&self) -> &'static str {
        self.action_kind.name()
    }

    /// One environment's observation bounds, `(low, high)`.
    fn observation_bounds<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<Real>>, Bound<'py, PyArray1<Real>>) {
        (PyArray1::from_slice(py, &self.low), PyArray1::from_slice(py, &self.high))
    }

    /// Resets every environment (environment i reseeded with `seed + i` when a seed is given):
    /// `(observations, rewards, terminated, truncated, info)`.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<VectorStep<'py>> {
        let vector = &mut self.vector;
        py.detach(|| vector.reset(seed).map(|_| ())).map_err(err)?;
        self.outputs(py)
    }

    /// Steps every environment with its row of `actions` (`num_envs x action_len` float64), the GIL
    /// released: `(observations, rewards, terminated, truncated, info)`.
    fn step<'py>(&mut self, py: Python<'py>, actions: PyReadonlyArray2<'py, Real>) -> PyResult<VectorStep<'py>> {
        let shape = actions.shape();
        let (n, width) = (self.vector.len(), self.vector.action_len());
        if shape != [n, width] {
            return Err(err(format!("actions have shape {shape:?}, expected [{n}, {width}]")));
        }
        let slice = actions.as_slice().map_err(|_| err("actions must be a C-contiguous float64 array"))?;
        let vector = &mut self.vector;
        py.detach(|| vector.step(slice).map(|_| ())).map_err(err)?;
        self.outputs(py)
    }
}

    };
}

vector_class!(
    PyVectorEnv,
    "NativeVectorEnv",
    spacebot_planner::kind::Planar,
    "`num_envs` planar environments stepped in Rust on `threads` threads with next-step autoreset."
);
vector_class!(
    PySpatialVectorEnv,
    "NativeSpatialVectorEnv",
    Spatial,
    "`num_envs` spatial environments (`robot` a URDF file) stepped in Rust on `threads` threads with next-step autoreset."
);

/// A deployed model (a single actor or an ensemble's median), as the CLI's `model:DIR`: a planar
/// model or one trained on a spatial robot (its provenance names the robot file).
#[pyclass(name = "ModelPolicy", module = "spacebot._native", unsendable)]
struct PyModelPolicy {
    policy: LoadedPolicy,
    dir: PathBuf,
    out: Vec<f32>,
}

/// A model of either kind.
enum LoadedPolicy {
    Planar(spacebot_rl::ModelPolicy),
    Spatial(spacebot_rl::ModelPolicy<Spatial>),
}

impl LoadedPolicy {
    fn info(&self) -> &spacebot_rl::ModelInfo {
        match self {
            Self::Planar(p) => p.info(),
            Self::Spatial(p) => p.info(),
        }
    }

    fn action(&mut self, state: &[Real], out: &mut [f32]) -> spacebot_rl::Result<()> {
        match self {
            Self::Planar(p) => p.action(state, out),
            Self::Spatial(p) => p.action(state, out),
        }
    }
}

#[pymethods]
impl PyModelPolicy {
    /// Loads the model or ensemble in `dir` (hashes checked; a training run's folder follows CURRENT),
    /// planar or spatial as its provenance says.
    #[staticmethod]
    fn load(dir: PathBuf) -> PyResult<Self> {
        let at = |e: spacebot_rl::Error| err(format!("{}: {e}", dir.display()));
        let policy = if spacebot_rl::trained_robot(&dir).map_err(at)?.is_some() {
            LoadedPolicy::Spatial(spacebot_rl::ModelPolicy::<Spatial>::load_for(&dir).map_err(at)?)
        } else {
            LoadedPolicy::Planar(spacebot_rl::ModelPolicy::load(&dir).map_err(at)?)
        };
        let out = vec![0.0; policy.info().interface().action.len(policy.info().interface().joints)];
        Ok(Self { policy, dir, out })
    }

    /// What the model reads and writes: `state`, `action`, `action_repeat` and `joints`, the keyword
    /// arguments of an environment it drives, and `robot`, the URDF file of a spatial model (None for
    /// the planar paper robot).
    #[getter]
    fn interface<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let info = self.policy.info();
        let i = info.interface();
        let out = PyDict::new(py);
        out.set_item("state", i.state.name())?;
        out.set_item("action", i.action.name())?;
        out.set_item("action_repeat", i.action_repeat)?;
        out.set_item("joints", i.joints)?;
        out.set_item("robot", info.robot())?;
        Ok(out)
    }

    /// The folder it was loaded from.
    #[getter]
    fn path(&self) -> PathBuf {
        self.dir.clone()
    }

    /// The deterministic action (float64) for a raw observation of the model's state kind.
    fn __call__<'py>(&mut self, py: Python<'py>, observation: Vec<Real>) -> PyResult<Bound<'py, PyArray1<Real>>> {
        self.policy.action(&observation, &mut self.out).map_err(err)?;
        Ok(PyArray1::from_vec(py, self.out.iter().map(|a| Real::from(*a)).collect()))
    }
}

/// A Python callable `policy(observation) -> action` in the seam of the Rust policies: it sees the
/// observation of `state` and its action means `action`, held for `repeat` periods.
struct CallablePolicy {
    callable: Py<PyAny>,
    state: StateWriter,
    action: ActionKind,
    repeat: usize,
    held: usize,
    observation: Vec<Real>,
    decided: Vec<Real>,
}

impl NullSpacePolicy for CallablePolicy {
    fn name(&self) -> &str {
        "python"
    }

    fn act(&mut self, observation: &Observation<'_>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        let fail = |message: String| spacebot_planner::Error::Policy { policy: "python".into(), message };
        if self.held == 0 {
            self.state.write(observation, &mut self.observation)?;
            let discrete = self.action.is_discrete();
            let decided: Vec<Real> = Python::attach(|py| -> PyResult<Vec<Real>> {
                let obs = PyArray1::from_slice(py, &self.observation);
                let out = self.callable.bind(py).call1((obs,))?;
                // A discrete policy may answer with the decision's index, as Gymnasium's Discrete(K)
                // space has it: 0, 1, 2 for -1, 0, +1 (null-speed-discrete), or the relaxed index.
                if let (true, Ok(k)) = (discrete, out.extract::<i64>()) {
                    let decisions = self.action.decisions();
                    return match usize::try_from(k).ok().filter(|k| *k < decisions) {
                        Some(k) => Ok(vec![self.action.decision_value(k)]),
                        None => Err(SpacebotError::new_err(format!("decision index {k} is not one of 0..{decisions}"))),
                    };
                }
                out.extract::<Vec<Real>>()
            })
            .map_err(|e| fail(e.to_string()))?;
            if decided.len() != self.decided.len() {
                return Err(fail(format!("the action has length {}, expected {}", decided.len(), self.decided.len())));
            }
            self.decided.copy_from_slice(&decided);
        }
        self.held = (self.held + 1) % self.repeat;
        self.action.phi_dot(observation.jacobian, &self.decided, observation.phi_max, phi_dot)
    }

    fn reset(&mut self) {
        self.held = 0;
    }

    fn decision_period(&self) -> usize {
        self.repeat
    }
}

/// Evaluates a policy as `cargo xtask evaluate` does: `policy` is a name (`gpm`, `sweep`,
/// `model:DIR`, `shield:NAME`, ...) evaluated on `threads` threads, or a Python callable evaluated on
/// one (it sees the observation of `state` and acts in `action`, held `action_repeat` periods).
/// Returns the evaluation as JSON text (the CLI's `evaluation_*.json`).
#[pyfunction]
#[pyo3(signature = (policy, distribution="free", episodes=500, seed=0, obstacles=1, steps=600, threads=None, state="paper", action="joint", action_repeat=1, tube_mm=0.0))]
fn evaluate(
    py: Python<'_>,
    policy: &Bound<'_, PyAny>,
    distribution: &str,
    episodes: usize,
    seed: u64,
    obstacles: usize,
    steps: usize,
    threads: Option<usize>,
    state: &str,
    action: &str,
    action_repeat: usize,
    tube_mm: Real,
) -> PyResult<String> {
    let delta = spacebot_planner::relaxed::delta_from_mm(tube_mm).map_err(|_| {
        err(format!("tube_mm = {tube_mm} must be finite, >= 0 and at most 50 (the tube's radius in mm)"))
    })?;
    let description = spacebot_dyn::ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(description.clone()).map_err(err)?;
    let geometry = spacebot_geom::RobotGeometry::new(spacebot_geom::GeometryConfig::default()).map_err(err)?;
    let distribution = Distribution::from_name(distribution).map_err(err)?;
    let threads = threads.unwrap_or_else(spacebot_bench::default_threads);
    if threads == 0 || action_repeat == 0 {
        return Err(err("threads and action_repeat must be at least 1"));
    }
    let set = py
        .detach(|| spacebot_bench::generate(&robot, &geometry, distribution, episodes, obstacles, seed))
        .map_err(err)?;
    let feasible =
        py.detach(|| spacebot_bench::feasibility_threads(&description, &set, steps, threads)).map_err(err)?;
    let result = if let Ok(name) = policy.extract::<String>() {
        let policies = (0..threads)
            .map(|_| spacebot_bench::policies::by_name(&name, robot.joints()))
            .collect::<Result<Vec<_>, _>>()
            .map_err(err)?;
        py.detach(|| {
            spacebot_bench::evaluate_parallel_in(&description, &set, &feasible, policies, steps, delta, |_, _| {})
        })
        .map_err(err)?
    } else if policy.is_callable() {
        let state = StateKind::from_name(state).map_err(err)?;
        let action = ActionKind::from_name(action).map_err(err)?;
        let n = robot.joints();
        let callable = CallablePolicy {
            callable: policy.clone().unbind(),
            state: StateWriter::new(state, n),
            action,
            repeat: action_repeat,
            held: 0,
            observation: vec![0.0; state.len(n)],
            decided: vec![0.0; action.len(n)],
        };
        py.detach(|| {
            spacebot_bench::evaluate_parallel_in(&description, &set, &feasible, vec![callable], steps, delta, |_, _| {})
        })
        .map_err(err)?
    } else {
        return Err(err("policy must be a policy name (for example `gpm` or `model:DIR`) or a callable"));
    };
    let mut value = serde_json::to_value(&result).map_err(err)?;
    if let Some(map) = value.as_object_mut() {
        // What `cargo xtask evaluate --json` prints beside the counts.
        map.insert("success_rate".into(), serde_json::json!(result.success_rate()));
        // The oracle decides no moving episode: no ceiling there (None).
        let claimed = result.claimed_ceiling(set.distribution);
        map.insert("oracle_ceiling".into(), serde_json::json!(claimed.map(|c| c.0)));
        map.insert("fraction_of_ceiling".into(), serde_json::json!(claimed.map(|c| c.1)));
    }
    serde_json::to_string(&value).map_err(err)
}

/// The classical and learned policies by name, as `--policy` takes them.
#[pyfunction]
fn policy_names() -> Vec<&'static str> {
    vec![
        "none",
        "gpm",
        "gpm-fd",
        "gpm-steepest",
        "gpm-steepest-min",
        "sweep",
        "oracle-planner",
        "clairvoyant",
        "model:DIR",
        "shield:NAME",
        "cbf",
        "cbf:NAME",
        "priority",
    ]
}

/// A policy by name (the CLI's `--policy`) acting on a native environment's full state: it reads the
/// base pose, the obstacles and the Jacobian, and returns the environment's action.
#[pyclass(name = "Baseline", module = "spacebot._native", unsendable)]
struct PyBaseline {
    policy: Box<dyn NullSpacePolicy + Send>,
    name: String,
    phi: JointVector,
}

impl PyBaseline {
    /// The policy's `phi_dot` in `env`'s current state, into `self.phi`.
    fn act(&mut self, env: &PyEnv) -> PyResult<()> {
        let o = env.env.simulator().observation();
        if self.phi.len() != o.robot.joints() {
            self.phi = JointVector::zeros(o.robot.joints());
        }
        self.policy.act(&o, &mut self.phi).map_err(err)
    }
}

#[pymethods]
impl PyBaseline {
    #[new]
    fn new(name: &str) -> PyResult<Self> {
        let joints = spacebot_dyn::ParameterSet::Paper.description().joints.len();
        let policy = spacebot_bench::policies::by_name(name, joints).map_err(err)?;
        Ok(Self { policy, name: name.into(), phi: JointVector::zeros(joints) })
    }

    /// The policy's name.
    #[getter]
    fn name(&self) -> String {
        self.name.clone()
    }

    /// Forgets what the policy remembers of the last episode (call it after each reset).
    fn reset(&mut self) {
        self.policy.reset();
    }

    /// The joint-space `phi_dot` (rad/s) the policy chooses in `env`'s current state.
    fn phi_dot<'py>(&mut self, py: Python<'py>, env: &PyEnv) -> PyResult<Bound<'py, PyArray1<Real>>> {
        self.act(env)?;
        Ok(PyArray1::from_slice(py, self.phi.as_slice()))
    }

    /// The environment's action for the policy's choice in `env`'s current state: `phi_dot / phi_max`
    /// (clipped to [-1, 1]) for the joint action; its speed along the null vector for `null-speed`; the
    /// nearest decision for `null-speed-discrete`.
    fn __call__<'py>(&mut self, py: Python<'py>, env: &PyEnv) -> PyResult<Bound<'py, PyArray1<Real>>> {
        self.act(env)?;
        let o = env.env.simulator().observation();
        let phi_max = o.phi_max;
        let action: Vec<Real> = match env.env.config().action {
            ActionKind::Joint => self.phi.iter().map(|p| (p / phi_max).clamp(-1.0, 1.0)).collect(),
            kind => {
                let speed = match o.jacobian.null_vector() {
                    Ok(v) if v.len() == self.phi.len() => {
                        let along: Real = (0..v.len()).map(|j| v[j] * self.phi[j]).sum::<Real>() / v.norm_squared();
                        (along * v.amax() / phi_max).clamp(-1.0, 1.0)
                    }
                    _ => 0.0,
                };
                match kind {
                    // The classical method's null decision with the return drive.
                    ActionKind::RelaxedDiscrete => vec![ActionKind::relaxed_index(speed.round() as i8, 0) as Real],
                    _ if kind.is_discrete() => vec![speed.round()],
                    _ => vec![speed],
                }
            }
        };
        Ok(PyArray1::from_vec(py, action))
    }
}

fn json_to_toml(value: serde_json::Value, key: &str) -> PyResult<toml::Value> {
    Ok(match value {
        serde_json::Value::Null => {
            return Err(err(format!("config `{key}` is None: leave the key out for its default")));
        }
        serde_json::Value::Bool(b) => toml::Value::Boolean(b),
        serde_json::Value::Number(n) => match n.as_i64() {
            Some(i) => toml::Value::Integer(i),
            None => toml::Value::Float(n.as_f64().ok_or_else(|| err(format!("config `{key}` = {n} is not a number")))?),
        },
        serde_json::Value::String(s) => toml::Value::String(s),
        serde_json::Value::Array(items) => {
            toml::Value::Array(items.into_iter().map(|v| json_to_toml(v, key)).collect::<PyResult<_>>()?)
        }
        serde_json::Value::Object(map) => toml::Value::Table(
            map.into_iter()
                .map(|(k, v)| {
                    let value = json_to_toml(v, &k)?;
                    Ok((k, value))
                })
                .collect::<PyResult<_>>()?,
        ),
    })
}

/// Drives `trainer` into `out`, sending each epoch's row to `tx` (the GIL-holding thread reads them).
fn drive_rows<K: spacebot_rl::TrainKind>(
    mut trainer: spacebot_rl::Trainer<K>,
    out: &std::path::Path,
    ceiling: bool,
    stop: &std::sync::atomic::AtomicBool,
    tx: &std::sync::mpsc::Sender<spacebot_rl::EpochRow>,
) -> Result<spacebot_bench::Driven, String> {
    let revision = format!("spacebot-py {}", env!("CARGO_PKG_VERSION"));
    spacebot_bench::drive(&mut trainer, out, &revision, ceiling, stop, |row, _, _| {
        // The receiver outlives the run unless Python is gone; then no one reads the rows.
        let _ = tx.send(row.clone());
    })
    .map_err(|e| e.to_string())
}

/// Trains one run as `cargo xtask train` does, on a thread of its own with the GIL released:
/// `config` is the JSON text of a `config.toml` table (missing keys take the paper's values), or
/// None with `resume` to continue the run saved in `out`. `callback(row)` gets each epoch's row (the
/// columns of `train.csv`) on the calling thread. Ctrl-C (or an exception in the callback) stops the
/// run at its next episode, saves the resumable checkpoint and raises. Refuses an `out` that holds a
/// model or run unless `force`. Returns `finished` or, when `stop_after` epochs ran, `stopped`.
#[pyfunction]
#[pyo3(signature = (out, config=None, resume=false, callback=None, force=false, ceiling=true))]
fn train(
    py: Python<'_>,
    out: PathBuf,
    config: Option<String>,
    resume: bool,
    callback: Option<Py<PyAny>>,
    force: bool,
    ceiling: bool,
) -> PyResult<String> {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let start = match (config, resume) {
        (Some(_), true) => return Err(err("give either a config or resume=True (a resumed run keeps its own config)")),
        (None, false) => return Err(err("give a config (a dict of config.toml's keys) or resume=True")),
        (Some(text), false) => {
            let value: serde_json::Value = serde_json::from_str(&text).map_err(err)?;
            let toml = json_to_toml(value, "config")?;
            let text = toml::to_string(&toml).map_err(err)?;
            let config = spacebot_rl::TrainConfig::from_toml(&text, "config").map_err(err)?;
            spacebot_rl::outdir::claim(&out, force, "train").map_err(err)?;
            Some(config)
        }
        (None, true) => {
            spacebot_rl::outdir::writable(&out).map_err(err)?;
            None
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    let (tx, rx) = std::sync::mpsc::channel::<spacebot_rl::EpochRow>();
    let worker = {
        let (stop, out) = (Arc::clone(&stop), out.clone());
        std::thread::Builder::new()
            .name("spacebot-train".into())
            .spawn(move || -> Result<spacebot_bench::Driven, String> {
                let at = |e: spacebot_rl::Error| format!("{}: {e}", out.display());
                // A configuration (or a checkpoint) that names a robot file trains the spatial robot.
                let spatial = match &start {
                    Some(config) => config.robot.is_some(),
                    None => spacebot_rl::Checkpoint::robot(&out).map_err(at)?.is_some(),
                };
                if spatial {
                    let trainer = match start {
                        Some(config) => spacebot_rl::Trainer::<Spatial>::new_for(config),
                        None => spacebot_rl::Trainer::<Spatial>::resume_for(&out),
                    };
                    drive_rows(trainer.map_err(at)?, &out, ceiling, &stop, &tx)
                } else {
                    let trainer = match start {
                        Some(config) => spacebot_rl::Trainer::new(config),
                        None => spacebot_rl::Trainer::resume(&out),
                    };
                    drive_rows(trainer.map_err(at)?, &out, ceiling, &stop, &tx)
                }
            })
            .map_err(|e| err(format!("cannot start the training thread: {e}")))?
    };
    let json = py.import("json")?;
    let mut raised: Option<PyErr> = None;
    let mut rx = Some(rx);
    loop {
        // The receiver goes into the GIL-free closure and comes back (a Receiver is Send, not Sync).
        let receiver = rx.take().ok_or_else(|| err("the training channel is gone"))?;
        let (received, receiver) = py.detach(move || {
            let received = receiver.recv_timeout(std::time::Duration::from_millis(50));
            (received, receiver)
        });
        rx = Some(receiver);
        match received {
            Ok(row) => {
                if let (None, Some(callback)) = (&raised, &callback) {
                    let text = serde_json::to_string(&row).map_err(err)?;
                    let result = json.call_method1("loads", (text,)).and_then(|d| callback.bind(py).call1((d,)));
                    if let Err(e) = result {
                        stop.store(true, Ordering::Relaxed);
                        raised = Some(e);
                    }
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if raised.is_none()
            && let Err(e) = py.check_signals()
        {
            stop.store(true, Ordering::Relaxed);
            raised = Some(e);
        }
    }
    let ended = py.detach(|| worker.join()).map_err(|_| err("the training thread panicked"))?;
    let driven = ended.map_err(err)?;
    if let Some(e) = raised {
        // The checkpoint of where the run stood is saved: `train(out=..., resume=True)` continues it.
        return Err(e);
    }
    Ok(match driven {
        spacebot_bench::Driven::Finished => "finished".into(),
        spacebot_bench::Driven::Interrupted => "interrupted".into(),
    })
}

/// The Rust core of the `spacebot` package.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("SpacebotError", m.py().get_type::<SpacebotError>())?;
    m.add_class::<PyRobot>()?;
    m.add_class::<PyEnv>()?;
    m.add_class::<PySpatialEnv>()?;
    m.add_class::<PyVectorEnv>()?;
    m.add_class::<PySpatialVectorEnv>()?;
    m.add_class::<PyModelPolicy>()?;
    m.add_class::<PyBaseline>()?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(policy_names, m)?)?;
    m.add_function(wrap_pyfunction!(train, m)?)?;
    m.add("DISTRIBUTIONS", PyList::new(m.py(), ["free", "near-start", "moving", "e5-family"])?)?;
    Ok(())
}
