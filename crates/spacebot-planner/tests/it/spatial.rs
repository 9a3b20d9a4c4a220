//! The spatial robot through the one simulator (SPEC section 12): a scenario file with a moving sphere,
//! the run's CSV, and the physics checked against independent truths: the end-effector's pose held
//! under pure null motion, the centre of mass fixed (zero linear momentum) recomputed from the CSV's
//! poses, and zero angular momentum by the joint-by-joint formulation.

use spacebot_dyn::math::{Iso3, JointVector, Quat, Real, Vec3};
use spacebot_dyn::spatial::{SpatialRobot, SpatialState};
use spacebot_planner::kind::Spatial;
use spacebot_planner::{
    NullSpacePolicy, Observation, Result, Scenario, ScenarioFile, Simulator, TaskSpec, Termination, ZeroPolicy,
};

fn root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The committed example with the robot's path made absolute (the file's is relative to the root).
fn example() -> Scenario<Spatial> {
    let text = std::fs::read_to_string(root().join("scenarios/spacebot7-moving.toml")).unwrap();
    let mut file: ScenarioFile<Spatial> = toml::from_str(&text).unwrap();
    file.robot = root().join(&file.robot).display().to_string();
    Scenario::from_file_form(file).unwrap()
}

/// A constant `phi_dot`: the null-space module's output projected by `N_f`, so pure null motion.
struct ConstantRate(JointVector);

impl NullSpacePolicy<Spatial> for ConstantRate {
    fn name(&self) -> &str {
        "constant"
    }
    fn act(&mut self, _observation: &Observation<'_, Spatial>, phi_dot: &mut JointVector) -> Result<()> {
        phi_dot.copy_from(&self.0);
        Ok(())
    }
}

/// The state of CSV row `row`: the base pose `x_b .. qz_b` and the joints.
fn state_of(columns: &[String], row: &[Real], joints: usize) -> SpatialState {
    let at = |name: &str| row[columns.iter().position(|c| c == name).unwrap()];
    let rotation = Quat::from_quaternion(nalgebra::Quaternion::new(at("qw_b"), at("qx_b"), at("qy_b"), at("qz_b")));
    let base = Iso3::from_parts(Vec3::new(at("x_b"), at("y_b"), at("z_b")).into(), rotation);
    SpatialState::new(base, JointVector::from_iterator(joints, (1..=joints).map(|j| at(&format!("q{j}")))))
}

#[test]
fn a_spatial_scenario_file_runs_with_the_spec_columns() {
    let scenario = example();
    assert_eq!(scenario.obstacles.len(), 1);
    assert_eq!(scenario.task, TaskSpec::Hold);
    // The robot file's period and rate bound: 0.1 s and 5 deg/s.
    assert_eq!(scenario.dt, 0.1);
    assert!((scenario.phi_max - 5f64.to_radians()).abs() < 1e-15);
    let mut sim = Simulator::new(scenario).unwrap();
    let (outcome, trace) = sim.run(&mut ZeroPolicy).unwrap();
    assert_eq!(outcome.termination, Termination::Timeout);
    assert_eq!(outcome.steps, 450);
    let expected = "t,x_b,y_b,z_b,qw_b,qx_b,qy_b,qz_b,q1,q2,q3,q4,q5,q6,q7,x_e,y_e,z_e,x_e_des,y_e_des,z_e_des,\
                    orientation_error,ox1,oy1,oz1,clearance_base,clearance_link1,clearance_link2,clearance_link3,\
                    clearance_link4,clearance_link5,clearance_link6,clearance_link7";
    assert_eq!(trace.columns().join(","), expected);
    assert_eq!(trace.rows(), 451);
    // The sphere crosses at 10 mm/s: y from 0.3 m, 0 at 30 s, -0.15 m at the end (45 s).
    let oy = trace.column("oy1").unwrap();
    assert!((oy[0] - 0.3).abs() < 1e-12 && oy[300].abs() < 1e-12 && (oy[450] + 0.15).abs() < 1e-12);
    // With no null motion and a held pose nothing moves.
    let q4 = trace.column("q4").unwrap();
    assert!(q4.iter().all(|q| (q - 60f64.to_radians()).abs() < 1e-12));
    // The sphere runs through the upper arm held still: its clearance falls to zero.
    let c = trace.column("clearance_link3").unwrap();
    let (lo, hi) = c.iter().fold((Real::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(*v), hi.max(*v)));
    assert!(lo == 0.0 && hi > 0.05, "clearance of link 3 from {lo} to {hi} m");
    assert_eq!(outcome.collision.map(|c| c.component), Some(3));
}

#[test]
fn pure_null_motion_holds_the_pose_and_conserves_momentum_from_the_csv() {
    let scenario = example();
    let robot = SpatialRobot::new(scenario.robot.clone()).unwrap();
    let n = robot.joints();
    let mut sim = Simulator::new(scenario).unwrap();
    let start = sim.state().clone();
    let mut policy = ConstantRate(JointVector::from_element(n, 0.06));
    let (outcome, trace) = sim.run(&mut policy).unwrap();
    assert_eq!(outcome.steps, 450);
    let columns = trace.columns().to_vec();
    let com0 = robot.frames(&start).unwrap().center_of_mass;
    let pose0 = robot.frames(&start).unwrap().end_effector;
    let (mut drift, mut ee, mut angle, mut moved) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for i in 0..trace.rows() {
        let state = state_of(&columns, trace.row(i), n);
        // Forward kinematics of the CSV's pose, by the model alone: the centre of mass stays put.
        let frames = robot.frames(&state).unwrap();
        drift = drift.max((frames.center_of_mass - com0).norm());
        ee = ee.max((frames.end_effector.translation.vector - pose0.translation.vector).norm());
        angle = angle.max(frames.end_effector.rotation.angle_to(&pose0.rotation));
        moved = moved.max((&state.q - &start.q).amax());
    }
    assert!(moved > 0.1, "the arm moved {moved} rad in null space");
    assert!(ee < 1e-6, "the end-effector left its point by {ee} m");
    assert!(angle < 1e-6, "the end-effector turned by {angle} rad");
    assert!(drift < 1e-9, "the centre of mass drifted {drift} m");
    // The CSV's own columns say the same.
    let max_col = |name: &str| trace.column(name).unwrap().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(max_col("orientation_error") < 1e-6);
    let dx = trace
        .column("x_e")
        .unwrap()
        .iter()
        .zip(trace.column("x_e_des").unwrap())
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(dx < 1e-6);
    assert!(outcome.max_ee_error < 1e-6);
}

#[test]
fn the_commanded_rates_carry_zero_momentum_by_the_joint_by_joint_formulation() {
    let mut sim = Simulator::new(example()).unwrap();
    let n = sim.robot().joints();
    let phi = JointVector::from_fn(n, |j, _| if j % 2 == 0 { 0.08 } else { -0.05 });
    let mut worst = (0.0f64, 0.0f64);
    for _ in 0..60 {
        sim.advance(&phi).unwrap();
        let qdot = sim.observation().qdot.clone();
        let jac = sim.jacobian();
        let twist = jac.j_bm() * &qdot;
        let (v_b, omega_b) = (twist.fixed_rows::<3>(0).into_owned(), twist.fixed_rows::<3>(3).into_owned());
        let (p, l) = sim.robot().momentum(jac.frames(), &v_b, &omega_b, &qdot).unwrap();
        worst = (worst.0.max(p.norm()), worst.1.max(l.norm()));
    }
    // 500 kg and rates of 0.1 rad/s carry momenta of order 10 kg m/s: zero to 1e-9 of that.
    assert!(worst.0 < 1e-9 && worst.1 < 1e-9, "linear {} and angular {} momentum", worst.0, worst.1);
}

#[test]
fn spatial_scenario_files_name_their_problems() {
    let text = std::fs::read_to_string(root().join("scenarios/spacebot7-moving.toml")).unwrap();
    let urdf = root().join("robots/spacebot7.urdf").display().to_string();
    let text = text.replace("robots/spacebot7.urdf", &urdf);
    // A planar point where space needs three coordinates.
    let bad = text.replace("start = [0.77, 0.3, 0.96]", "start = [0.77, 0.3]");
    let err = Scenario::<Spatial>::parse_toml(&bad).unwrap_err().to_string();
    assert!(err.contains("exactly 3 numbers"), "{err}");
    // Six joint angles for a 7-joint arm.
    let bad = text
        .replace("q_deg = [10.0, 40.0, -20.0, 60.0, 15.0, 30.0, 5.0]", "q_deg = [10.0, 40.0, -20.0, 60.0, 15.0, 30.0]");
    let err = Scenario::<Spatial>::parse_toml(&bad).unwrap_err().to_string();
    assert!(err.contains("joint angles"), "{err}");
    // A missing robot file.
    let bad = text.replace(&urdf, "no/such/robot.urdf");
    let err = Scenario::<Spatial>::parse_toml(&bad).unwrap_err().to_string();
    assert!(err.contains("no/such/robot.urdf"), "{err}");
    // The planar file's base where space has its own.
    let bad = text.replace("base_rpy_deg", "base_theta_deg");
    assert!(Scenario::<Spatial>::parse_toml(&bad).is_err());
}

#[test]
fn the_spatial_state_writer_gives_eq_13_and_null_space_rates_equal_to_finite_differences() {
    use spacebot_geom::spatial::{SpatialClearances, SpatialGeometry, SphereObstacle};
    use spacebot_planner::{StateKind, StateWriter};
    let description = example().robot;
    let robot = SpatialRobot::new(description.clone()).unwrap();
    let state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[10.0, 40.0, -20.0, 60.0, 15.0, 30.0, 5.0]);
    // Two spheres: one 30 mm above the upper arm's middle, one beside the forearm.
    let frames = robot.frames(&state).unwrap();
    let upper = (frames.joint_origin[2] + frames.joint_origin[3]) / 2.0 + Vec3::new(0.0, 0.0, 0.11);
    let fore = (frames.joint_origin[3] + frames.joint_origin[4]) / 2.0 + Vec3::new(0.0, 0.09, 0.0);
    let scenario = Scenario::<Spatial>::episode(description, state.clone(), &[upper, fore], 10);
    let sim = Simulator::new(scenario).unwrap();
    let observation = sim.observation();
    let n = 7;
    let mut writer = StateWriter::<Spatial>::for_robot(StateKind::NullSpaceMargins, n);
    // Eq. (13) in space: q, q_dot, a 3-D p_i for the base and each of the 7 bodies; then 8 rates, 8 margins.
    assert_eq!(writer.len(), 2 * n + 3 * (n + 1) + 2 * (n + 1));
    let mut out = vec![0.0; writer.len()];
    writer.write(&observation, &mut out).unwrap();
    assert_eq!(&out[..n], state.q.as_slice());
    assert!(out[n..2 * n].iter().all(|v| *v == 0.0));
    let clearances = sim.clearances();
    let paper = 2 * n + 3 * (n + 1);
    let d_s = observation.safe_distance;
    for (i, c) in clearances.components().iter().enumerate() {
        assert_eq!(&out[2 * n + 3 * i..2 * n + 3 * i + 3], c.p.as_slice());
        assert!((out[paper + (n + 1) + i] - (c.p.norm() - d_s) / d_s).abs() < 1e-15);
    }
    // The rates: d_i along the unit null vector, the base following the momentum map, by central
    // differences of the distances alone.
    let jac = sim.jacobian();
    let null = jac.null_vector().unwrap().clone();
    let twist = jac.j_bm() * &null;
    let geometry = SpatialGeometry::new(&robot).unwrap();
    let obstacles: Vec<SphereObstacle> = observation.obstacles.to_vec();
    let h = 1e-6;
    let distances = |sign: Real| {
        let v = Vec3::new(twist[0], twist[1], twist[2]) * (sign * h);
        let w = Vec3::new(twist[3], twist[4], twist[5]) * (sign * h);
        let base = Iso3::from_parts(
            (state.base.translation.vector + v).into(),
            Quat::from_scaled_axis(w) * state.base.rotation,
        );
        let q = &state.q + &null * (sign * h);
        let mut c = SpatialClearances::new(&robot);
        geometry.compute(&robot, &robot.frames(&SpatialState::new(base, q)).unwrap(), &obstacles, &mut c).unwrap();
        c.components().iter().map(|c| c.signed_distance).collect::<Vec<_>>()
    };
    let (plus, minus) = (distances(1.0), distances(-1.0));
    let mut checked = 0;
    for (i, c) in clearances.components().iter().enumerate() {
        let rate = out[paper + i];
        if c.clearance > 0.1 || c.nearest.is_none() {
            continue;
        }
        let fd = (plus[i] - minus[i]) / (2.0 * h);
        assert!((rate - fd).abs() < 1e-6 * (1.0 + fd.abs()), "component {i}: rate {rate}, finite differences {fd}");
        checked += 1;
    }
    assert!(checked >= 2, "{checked} components within range");
    assert!(out[paper..paper + n + 1].iter().any(|r| r.abs() > 1e-3), "some clearance moves along the null vector");
}

#[test]
fn a_spatial_line_with_an_end_orientation_follows_the_slerp_on_the_profile() {
    let mut scenario = example();
    scenario.obstacles.clear();
    let robot = SpatialRobot::new(scenario.robot.clone()).unwrap();
    let pose0 = robot.frames(&scenario.initial).unwrap().end_effector;
    // 40 mm along -z, and a turn of 15 degrees about the world's z axis, over 6 s with 1.5 s blends.
    let end_rotation = Quat::from_axis_angle(&Vec3::z_axis(), 15f64.to_radians()) * pose0.rotation;
    let (r, p, y) = end_rotation.euler_angles();
    let end = pose0.translation.vector + Vec3::new(0.0, 0.0, -0.04);
    scenario.task = TaskSpec::Line {
        end: [end.x, end.y, end.z],
        duration: 6.0,
        blend: 1.5,
        end_rpy_deg: Some([r.to_degrees(), p.to_degrees(), y.to_degrees()]),
    };
    scenario.steps = 70;
    let mut sim = Simulator::new(scenario).unwrap();
    let (outcome, trace) = sim.run(&mut ZeroPolicy).unwrap();
    assert_eq!(outcome.steps, 70);
    let profile = spacebot_planner::LspbProfile::new(6.0, 1.5).unwrap();
    let columns = trace.columns().to_vec();
    let mut worst = (0.0f64, 0.0f64);
    for i in 0..trace.rows() {
        let row = trace.row(i);
        let t = row[0];
        let frames = robot.frames(&state_of(&columns, row, 7)).unwrap();
        // The closed form: the slerp of the start and end orientations at the profile's fraction.
        let desired = pose0.rotation.slerp(&end_rotation, profile.position(t));
        let position = pose0.translation.vector + (end - pose0.translation.vector) * profile.position(t);
        worst.0 = worst.0.max(frames.end_effector.rotation.angle_to(&desired));
        worst.1 = worst.1.max((frames.end_effector.translation.vector - position).norm());
    }
    assert!(worst.0 < 1e-6 && worst.1 < 1e-6, "orientation {} rad, position {} m off", worst.0, worst.1);
    let last = robot.frames(&state_of(&columns, trace.row(trace.rows() - 1), 7)).unwrap().end_effector;
    assert!(last.rotation.angle_to(&end_rotation) < 1e-6, "it ends turned 15 degrees");
    let max_col = trace.column("orientation_error").unwrap().iter().fold(0.0f64, |m, v| m.max(*v));
    assert!(max_col < 1e-6);
    // A planar task has no orientation.
    let planar = r#"
name = "p"
robot = "paper"
steps = 5
[initial]
base = [-0.2, 0.0]
q_deg = [20.0, -130.0, 140.0]
[task]
kind = "line"
end = [0.07, 0.07]
duration = 1.0
blend = 0.2
end_rpy_deg = [0.0, 0.0, 10.0]
"#;
    let err = Scenario::from_toml_str(planar).unwrap_err().to_string();
    assert!(err.contains("end_rpy_deg"), "{err}");
}

/// The example's robot and its start state.
fn example_robot() -> (SpatialRobot, SpatialState, Scenario<Spatial>) {
    use spacebot_planner::kind::RobotKind;
    let scenario = example();
    let robot = Spatial::robot(&scenario.robot).unwrap();
    let state = scenario.initial.clone();
    (robot, state, scenario)
}

#[test]
fn the_filters_task_term_is_the_propagations_first_command_and_linear_in_the_rate() {
    use spacebot_planner::kind::{RobotKind, Target};
    let (robot, state, scenario) = example_robot();
    let n = robot.joints();
    let config = scenario.propagation;
    let mut propagator = Spatial::propagator(&robot, config);
    let frames = Spatial::frames(Spatial::evaluate(&mut propagator, &robot, &state).unwrap()).clone();
    // A target off the end-effector's pose, moving and turning: every term of u counts.
    let ee = &frames.end_effector;
    let target = Target::<Spatial> {
        position: ee.translation.vector + Vec3::new(0.01, -0.02, 0.005),
        velocity: Vec3::new(0.01, 0.0, 0.02),
        orientation: Quat::from_euler_angles(0.02, -0.01, 0.03) * ee.rotation,
        angular_velocity: Vec3::new(0.01, 0.02, -0.01),
    };
    let (mut rates, mut columns) = (vec![0.0; n], vec![[0.0; 3]; n]);
    Spatial::task_term(Spatial::jacobian(&propagator), &target, config.k_e, &mut rates, &mut columns);
    // The propagation's command at the period's start with no null motion.
    let first = |target: &Target<Spatial>| {
        let mut p = Spatial::propagator(&robot, config);
        let mut s = state.clone();
        Spatial::step(&mut p, &robot, &mut s, target, &JointVector::zeros(n), 0.1, |_, _| {
            std::ops::ControlFlow::Continue(())
        })
        .unwrap();
        Spatial::command_at_start(&p).clone()
    };
    let command = first(&target);
    assert!(command.norm() > 1e-3);
    for j in 0..n {
        assert!(
            (command[j] - rates[j]).abs() < 1e-12 * (1.0 + command[j].abs()),
            "joint {j}: {} vs {}",
            command[j],
            rates[j]
        );
    }
    // A column of A_p is the command's change per unit of the position's rate along its axis.
    for axis in 0..3 {
        let mut pushed = target;
        pushed.velocity[axis] += 1e-3;
        let change = (first(&pushed) - &command) / 1e-3;
        for j in 0..n {
            assert!((change[j] - columns[j][axis]).abs() < 1e-9 * (1.0 + change[j].abs()), "axis {axis}, joint {j}");
        }
    }
}

#[test]
fn a_spatial_barrier_row_is_the_clearances_derivative() {
    // -p_hat^T J_c q_dot (the filter's row, through `pair_distance` and `point_gradient`) against a
    // central difference of the pair's signed distance along the free-floating motion (zero momentum).
    use spacebot_planner::kind::RobotKind;
    let (robot, state, scenario) = example_robot();
    let n = robot.joints();
    let geometry = Spatial::geometry(&robot, &scenario.geometry).unwrap();
    let mut propagator = Spatial::propagator(&robot, scenario.propagation);
    let jacobian = Spatial::evaluate(&mut propagator, &robot, &state).unwrap();
    let frames = Spatial::frames(jacobian).clone();
    let qdot =
        JointVector::from_iterator(n, (0..n).map(|j| 0.1 * (j as Real + 1.0) * if j % 2 == 0 { 1.0 } else { -1.0 }));
    let mut scratch = Spatial::point_jacobian_buffer(n);
    let mut gradient = JointVector::zeros(n);
    for component in 0..=n {
        // A sphere 3 cm off the component's origin, off its axis.
        let centre = frames.body[component].translation.vector + Vec3::new(0.02, 0.03, -0.01);
        let obstacle = spacebot_geom::spatial::SphereObstacle::new(centre, 0.005).unwrap();
        let c = Spatial::pair_distance(&geometry, &robot, &frames, component, &obstacle, 0).unwrap();
        Spatial::point_gradient(jacobian, component, c.point, c.direction, -1.0, false, &mut scratch, &mut gradient)
            .unwrap();
        let rate = gradient.dot(&qdot);
        let distance_at = |h: Real| {
            let mut p = spacebot_dyn::spatial::SpatialPropagator::new(
                &robot,
                spacebot_dyn::PropagationConfig { substeps: 8, k_e: 0.0 },
            );
            let mut s = state.clone();
            let signed = &qdot * h.signum();
            p.step(&robot, &mut s, spacebot_dyn::spatial::SpatialCommand::JointVelocity(&signed), h.abs(), |_| {
                std::ops::ControlFlow::Continue(())
            })
            .unwrap();
            let f = robot.frames(&s).unwrap();
            Spatial::pair_distance(&geometry, &robot, &f, component, &obstacle, 0).unwrap().signed_distance
        };
        let h = 1e-4;
        let numeric = (distance_at(h) - distance_at(-h)) / (2.0 * h);
        assert!(rate.abs() > 1e-4, "component {component}: a row that moves nothing tests nothing");
        assert!((numeric - rate).abs() < 1e-6 * (1.0 + rate.abs()), "component {component}: {numeric} vs {rate}");
    }
    // A component the robot does not have is an error, not a panic.
    let obstacle = spacebot_geom::spatial::SphereObstacle::new(Vec3::zeros(), 0.005).unwrap();
    assert!(Spatial::pair_distance(&geometry, &robot, &frames, n + 1, &obstacle, 0).is_err());
}
