//! The classical baseline on the spatial robot, through the one simulator: GPM's analytic gradient
//! against finite differences of its objective (the base following the momentum map), and a GPM run
//! on the moving-sphere scenario that keeps the pose and the centre of mass.

use spacebot_bench::{Gpm, GpmConfig};
use spacebot_dyn::math::{Iso3, JointVector, Quat, Real, Vec3};
use spacebot_dyn::spatial::{SpatialDescription, SpatialRobot, SpatialState, urdf};
use spacebot_geom::spatial::{SpatialClearances, SpatialGeometry, SphereObstacle};
use spacebot_planner::kind::Spatial;
use spacebot_planner::{NullSpacePolicy, Scenario, Simulator, ZeroPolicy};

fn root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn spacebot7() -> SpatialDescription {
    urdf::load_urdf(&root().join("robots/spacebot7.urdf"), None).unwrap()
}

/// The barrier `H = sum_i h(d_i)` of GPM's module documentation over every component.
fn barrier(robot: &SpatialRobot, state: &SpatialState, obstacles: &[SphereObstacle], influence: Real) -> Real {
    let geometry = SpatialGeometry::new(robot).unwrap();
    let mut clearances = SpatialClearances::new(robot);
    geometry.compute(robot, &robot.frames(state).unwrap(), obstacles, &mut clearances).unwrap();
    clearances
        .components()
        .iter()
        .map(|c| {
            let d = c.clearance.min(influence);
            (d / influence).ln() - (d - influence) / influence
        })
        .sum()
}

#[test]
fn spatial_gpm_gradient_equals_finite_differences_with_the_base_following_momentum() {
    let description = spacebot7();
    let robot = SpatialRobot::new(description.clone()).unwrap();
    let state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[10.0, 40.0, -20.0, 60.0, 15.0, 30.0, 5.0]);
    let frames = robot.frames(&state).unwrap();
    let radius = description.settings.obstacle_radius;
    let mut checked = 0;
    for (body, side) in [(4, Vec3::z()), (4, -Vec3::z()), (3, Vec3::y()), (6, Vec3::z())] {
        // A sphere about 12 mm off the middle of the body's axis, on one side.
        let (a, b) = (frames.joint_origin[body - 1], frames.joint_origin[body.min(6)]);
        let axis = (b - a).normalize();
        let normal = (side - axis * side.dot(&axis)).normalize();
        let middle = (a + b) / 2.0;
        let geometry = SpatialGeometry::new(&robot).unwrap();
        let mut clearances = SpatialClearances::new(&robot);
        let at = |t: Real, clearances: &mut SpatialClearances| {
            let o = [SphereObstacle::new(middle + normal * t, radius).unwrap()];
            geometry.compute(&robot, &frames, &o, clearances).unwrap();
            clearances.min_clearance()
        };
        let t = 0.3;
        let t = t + 0.012 - at(t, &mut clearances);
        assert!((at(t, &mut clearances) - 0.012).abs() < 1e-9);
        // The observation at the start.
        let sim = Simulator::new(Scenario::<Spatial>::episode(
            description.clone(),
            state.clone(),
            &[middle + normal * t],
            10,
        ))
        .unwrap();
        let observation = sim.observation();
        let mut gpm = Gpm::<Spatial>::analytic(GpmConfig::default(), 7);
        let mut phi = JointVector::zeros(7);
        gpm.act(&observation, &mut phi).unwrap();
        let g = gpm.gradient().clone();
        assert!(g.norm() > 0.0);
        // Central differences: joint j by +-h, the base by +-h times column j of J_bm (its twist).
        let influence = observation.safe_distance + GpmConfig::default().margin;
        let obstacles = observation.obstacles.to_vec();
        let j_bm = observation.jacobian.j_bm().clone();
        let h = 1e-7;
        let mut fd = JointVector::zeros(7);
        for j in 0..7 {
            let value = |sign: Real| {
                let twist = j_bm.column(j) * (sign * h);
                let v = Vec3::new(twist[0], twist[1], twist[2]);
                let w = Vec3::new(twist[3], twist[4], twist[5]);
                let base = Iso3::from_parts(
                    (state.base.translation.vector + v).into(),
                    Quat::from_scaled_axis(w) * state.base.rotation,
                );
                let mut q = state.q.clone();
                q[j] += sign * h;
                barrier(&robot, &SpatialState::new(base, q), &obstacles, influence)
            };
            fd[j] = (value(1.0) - value(-1.0)) / (2.0 * h);
        }
        let err = (&g - &fd).norm() / g.norm();
        assert!(err < 1e-5, "body {body}: analytic {g:?} fd {fd:?}");
        checked += 1;
    }
    assert_eq!(checked, 4);
}

#[test]
fn spatial_gpm_on_the_moving_sphere_keeps_the_pose_and_the_centre_of_mass() {
    let text = std::fs::read_to_string(root().join("scenarios/spacebot7-moving.toml")).unwrap();
    let urdf = root().join("robots/spacebot7.urdf").display().to_string();
    let scenario = Scenario::<Spatial>::parse_toml(&text.replace("robots/spacebot7.urdf", &urdf)).unwrap();
    let robot = SpatialRobot::new(scenario.robot.clone()).unwrap();
    let mut sim = Simulator::new(scenario).unwrap();
    let (none, _) = sim.run(&mut ZeroPolicy).unwrap();
    let start = sim.scenario().initial.clone();
    let (gpm, trace) = sim.run(&mut Gpm::<Spatial>::analytic(GpmConfig::default(), 7)).unwrap();
    let com0 = robot.frames(&start).unwrap().center_of_mass;
    let columns = trace.columns();
    let at = |row: &[Real], name: &str| row[columns.iter().position(|c| c == name).unwrap()];
    let (mut drift, mut moved) = (0.0f64, 0.0f64);
    for i in 0..trace.rows() {
        let row = trace.row(i);
        let rotation = Quat::from_quaternion(nalgebra::Quaternion::new(
            at(row, "qw_b"),
            at(row, "qx_b"),
            at(row, "qy_b"),
            at(row, "qz_b"),
        ));
        let base = Iso3::from_parts(Vec3::new(at(row, "x_b"), at(row, "y_b"), at(row, "z_b")).into(), rotation);
        let q = JointVector::from_iterator(7, (1..=7).map(|j| at(row, &format!("q{j}"))));
        moved = moved.max((&q - &start.q).amax());
        let frames = robot.frames(&SpatialState::new(base, q)).unwrap();
        drift = drift.max((frames.center_of_mass - com0).norm());
    }
    assert!(moved > 0.1, "GPM moved the arm by {moved} rad");
    assert!(gpm.max_ee_error < 1e-6, "the end-effector left its point by {} m", gpm.max_ee_error);
    assert!(drift < 1e-9, "the centre of mass drifted {drift} m");
    // The sphere hits the upper arm held still; GPM, local and bounded to 5 deg/s, only puts it off.
    let (hit, gpm_hit) = (none.collision.unwrap(), gpm.collision.unwrap());
    assert_eq!(hit.component, 3);
    assert!(gpm_hit.time > hit.time + 1.0, "gpm hit at {} s, none at {} s", gpm_hit.time, hit.time);
}

/// The near-start centre of spacebot7 (its settings file's `q_m0_deg`).
fn near_start_centre(robot: &SpatialRobot) -> SpatialState {
    let q: Vec<Real> = robot.description().settings.q_m0_deg.clone().unwrap();
    SpatialState::from_degrees([0.0; 3], [0.0; 3], &q)
}

#[test]
fn the_spatial_oracle_cannot_clear_what_the_pose_task_fixes_and_clears_a_link_that_moves() {
    use spacebot_bench::{Feasibility, Oracle, OracleConfig, WayEnd};
    let description = spacebot7();
    let robot = SpatialRobot::new(description.clone()).unwrap();
    let geometry = SpatialGeometry::new(&robot).unwrap();
    let safe = description.settings.safe_distance;
    let radius = description.settings.obstacle_radius;
    let config = OracleConfig::for_robot::<Spatial>(&description, 300);
    assert_eq!(config.phi_max, 5f64.to_radians(), "the robot's rate bound");
    let mut oracle = Oracle::<Spatial>::for_robot(&robot, geometry, safe, config).unwrap();
    let state = near_start_centre(&robot);
    let frames = robot.frames(&state).unwrap();
    // Beside a capsule of body k, `gap` m from its surface, halfway along its core.
    let beside = |k: usize, gap: Real| {
        let spacebot_dyn::spatial::Shape::Capsule { a, b, radius: r } = robot.shapes(k)[0] else { panic!("capsule") };
        let mid = (a + b) * 0.5;
        let side = (b - a).cross(&Vec3::new(0.0, 1.0, 0.0)).try_normalize(1e-9).unwrap_or(Vec3::x());
        SphereObstacle::new(frames.point_on(k, &(mid + side * (r + radius + gap))), radius).unwrap()
    };
    // Nothing near: clear at the start.
    assert_eq!(oracle.decide(&robot, &state, &[]).unwrap(), Feasibility::Feasible { steps: 0, direction: 0 });
    // The 6-D task fixes the end-effector's body (link 7) in the world: no self-motion clears it.
    let fixed = beside(7, 0.5 * safe);
    assert_eq!(oracle.decide(&robot, &state, &[fixed]).unwrap(), Feasibility::Infeasible);
    // In contact at the start: infeasible, and either way along the curve reads a collision.
    let touching = beside(3, -0.01);
    assert_eq!(oracle.decide(&robot, &state, &[touching]).unwrap(), Feasibility::Infeasible);
    assert_eq!(oracle.walk_way(&robot, &state, &[touching], 1).unwrap(), WayEnd::Collision);
    // Beside the elbow (link 3), which the self-motion moves: one way clears it, and the verdict's
    // step count is that way's.
    let elbow = beside(3, 0.5 * safe);
    let Feasibility::Feasible { steps, direction } = oracle.decide(&robot, &state, &[elbow]).unwrap() else {
        panic!("the elbow's obstacle is not cleared");
    };
    assert!(steps > 0 && direction.abs() == 1);
    assert_eq!(oracle.walk_way(&robot, &state, &[elbow], direction).unwrap(), WayEnd::Clear(steps));
    assert!(oracle.walk_way(&robot, &state, &[elbow], 2).is_err(), "a way is +1 or -1");
    // One redundant joint only: the arm without its last joint has none for the 6-D task.
    let mut six = description.clone();
    six.joints.pop();
    six.end_effector_body = 6;
    six.settings.q_m0_deg = None;
    let six = SpatialRobot::new(six).unwrap();
    let refused = Oracle::<Spatial>::for_robot(&six, geometry, safe, config).err().unwrap().to_string();
    assert!(refused.contains('6'), "{refused}");
}

#[test]
fn the_spatial_benchmark_runs_the_classical_methods_by_pure_null_motion_on_its_own_ceiling() {
    use spacebot_bench::benchmark::{BenchmarkConfig, benchmark_for};
    use spacebot_bench::{Distribution, Family, feasibility_threads, generate_for};
    let description = spacebot7();
    let robot = SpatialRobot::new(description.clone()).unwrap();
    let geometry = SpatialGeometry::new(&robot).unwrap();
    let config = BenchmarkConfig {
        distribution: Distribution::NearStart,
        family: Family::Development,
        sets: 1,
        episodes_per_set: 10,
        threads: 2,
        latency_episodes: 1,
        ..BenchmarkConfig::default()
    };
    let names: Vec<String> = ["none", "gpm-steepest", "sweep", "shield:sweep"].map(String::from).to_vec();
    let report = benchmark_for::<Spatial>(&description, &config, &names, &[], |_| {}).unwrap();
    // The ceiling is the oracle's verdict on the same episodes, drawn by the spatial generator.
    let set = generate_for::<Spatial>(&robot, &geometry, Distribution::NearStart, 10, 1, 0).unwrap();
    let feasible = feasibility_threads(&description, &set, 600, 1).unwrap();
    assert_eq!(report.oracle_feasible, feasible.iter().filter(|f| **f).count());
    assert_eq!(report.episodes, 10);
    let none = &report.policies[0];
    assert_eq!((none.successes, none.collisions), (0, 0), "standing still clears nothing");
    assert!(report.policies[1].successes > 0, "gpm-steepest cleared nothing");
    // The shield's look-ahead is the spatial simulator's period: inside it nothing collides here.
    let (sweep, shielded) = (&report.policies[2], &report.policies[3]);
    assert_eq!(shielded.policy, "shield:sweep");
    assert_eq!(shielded.collisions, 0, "sweep had {} collisions", sweep.collisions);
    // Every method moves the arm in the null space only: the end-effector's pose held on each episode.
    let mut steepest = spacebot_bench::GpmSteepest::<Spatial>::for_kind(spacebot_bench::Potential::Barrier, 7);
    for e in &set.episodes {
        let centres: Vec<Vec3> = e.obstacles.iter().map(|o| Vec3::new(o[0], o[1], o[2])).collect();
        let scenario = Scenario::<Spatial>::episode(description.clone(), e.state(), &centres, 600);
        let mut sim = Simulator::new(scenario).unwrap();
        let (outcome, _) = sim.run(&mut steepest).unwrap();
        assert!(outcome.max_ee_error < 1e-6, "{}", outcome.max_ee_error);
    }
    // Bad requests are named.
    // A planar model cannot drive the spatial arm.
    let planar = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/curriculum");
    let model = benchmark_for::<Spatial>(&description, &config, &[format!("model:{}", planar.display())], &[], |_| {});
    let refused = model.unwrap_err().to_string();
    assert!(refused.contains("cannot drive a spatial robot"), "{refused}");
    let perturbed = BenchmarkConfig {
        perturb: Some(spacebot_bench::perturb::PerturbConfig {
            position_sigma: 0.0,
            q_sigma: 0.0,
            latency: 1,
            seed: 0,
        }),
        ..config
    };
    let refused = benchmark_for::<Spatial>(&description, &perturbed, &names, &[], |_| {}).unwrap_err();
    assert!(refused.to_string().contains("perturb"), "{refused}");
}

#[test]
fn the_spatial_clairvoyant_plans_moving_episodes_that_replay_exactly_by_pure_null_motion() {
    use spacebot_bench::clairvoyant::{self, Clairvoyant, ClairvoyantConfig};
    use spacebot_planner::episodes::{Distribution, generate_for};
    let description = spacebot7();
    let robot = SpatialRobot::new(description.clone()).unwrap();
    let geometry = SpatialGeometry::new(&robot).unwrap();
    let set = generate_for::<Spatial>(&robot, &geometry, Distribution::Moving, 6, 1, 2).unwrap();
    let config = ClairvoyantConfig::default();
    let mut solved = 0;
    for e in &set.episodes {
        let scenario = e.scenario(&description, 0);
        let plan = clairvoyant::plan(&scenario, &config).unwrap();
        // The policy replays the plan in the simulator: the same verdict.
        let mut policy = Clairvoyant::new(config);
        let mut sim = Simulator::new(scenario.clone()).unwrap();
        let (outcome, _) = sim.run(&mut policy).unwrap();
        assert_eq!(!outcome.collided(), plan.success, "{outcome:?}");
        // Pure null motion keeps the end-effector on its line wherever no joint stops at a limit (a
        // stop clips the command out of the null space: the search does not avoid it, as in the plane).
        if outcome.limit_steps == 0 {
            assert!(outcome.max_ee_error < 1e-6, "{}", outcome.max_ee_error);
        }
        // Without avoidance every episode collides; the search solves what it solves by null motion.
        let (bare, _) = Simulator::new(scenario).unwrap().run(&mut ZeroPolicy).unwrap();
        assert!(bare.collided());
        solved += usize::from(plan.success);
    }
    assert!(solved > 0, "the search solved none of {} episodes", set.episodes.len());
    // `mpc` replans the same search every period from the present: 30 periods of the first episode,
    // by null motion, the end-effector on its line.
    let mut scenario = set.episodes[0].scenario(&description, 0);
    scenario.steps = 30;
    let mut mpc = spacebot_bench::policies::by_name_spatial("mpc", 7).unwrap();
    let (outcome, _) = Simulator::new(scenario).unwrap().run(mpc.as_mut()).unwrap();
    assert_eq!(outcome.steps, 30);
    assert!(outcome.limit_steps > 0 || outcome.max_ee_error < 1e-6, "{outcome:?}");
    // In a 10 mm tube the relaxed search takes the six axis directions: its plans replay to the same
    // verdict, inside the tube, and a success returns to the line.
    let settings = clairvoyant::relaxed_yardstick_settings_for::<Spatial>();
    assert_eq!(settings.last().unwrap().directions, 6);
    let mut relaxed_solved = 0;
    for e in &set.episodes {
        let scenario = e.scenario(&description, 0).with_delta(0.01).unwrap();
        let plan = clairvoyant::plan_any(&scenario, &settings).unwrap();
        let mut policy = spacebot_bench::policies::by_name_spatial("relaxed-clairvoyant", 7).unwrap();
        let (outcome, _) = Simulator::new(scenario).unwrap().run(policy.as_mut()).unwrap();
        assert_eq!(outcome.success_time.is_some(), plan.success, "{outcome:?}");
        if plan.success {
            assert!(outcome.collision.is_none() && outcome.tube_exit.is_none(), "{outcome:?}");
        }
        relaxed_solved += usize::from(plan.success);
    }
    assert!(relaxed_solved >= solved, "the relaxed search solved {relaxed_solved}, the null-space one {solved}");
}

/// A nominal that asks to leave the path at `v` (m/s) with some null motion.
struct Away(Vec3);

impl NullSpacePolicy<Spatial> for Away {
    fn name(&self) -> &str {
        "away"
    }

    fn act(
        &mut self,
        o: &spacebot_planner::Observation<'_, Spatial>,
        phi_dot: &mut JointVector,
    ) -> spacebot_planner::Result<()> {
        phi_dot.fill(0.3 * o.phi_max);
        Ok(())
    }

    fn act_relaxed(
        &mut self,
        o: &spacebot_planner::Observation<'_, Spatial>,
        phi_dot: &mut JointVector,
        v_dev: &mut Vec3,
    ) -> spacebot_planner::Result<()> {
        self.act(o, phi_dot)?;
        *v_dev = self.0;
        Ok(())
    }
}

/// The moving-sphere example with its sphere far away (no barrier row) or as it is, in a tube of
/// `delta` m.
fn example_in_tube(delta: Real, far: bool) -> Scenario<Spatial> {
    let text = std::fs::read_to_string(root().join("scenarios/spacebot7-moving.toml")).unwrap();
    let urdf = root().join("robots/spacebot7.urdf").display().to_string();
    let mut scenario = Scenario::<Spatial>::parse_toml(&text.replace("robots/spacebot7.urdf", &urdf)).unwrap();
    if far {
        scenario.obstacles.truncate(0);
    }
    if delta > 0.0 { scenario.with_delta(delta).unwrap() } else { scenario }
}

#[test]
fn the_spatial_filters_keep_the_tube_and_pass_a_safe_nominal_unchanged() {
    use spacebot_bench::cbf::{CbfConfig, Filter, Method};
    use spacebot_bench::policies::by_name_spatial;
    // No obstacle: no barrier row. A null-space nominal passes whole, in and out of a tube.
    for delta in [0.0, 0.01] {
        let sim = Simulator::new(example_in_tube(delta, true)).unwrap();
        for nominal in ["gpm-steepest", "sweep", "none"] {
            let mut plain = by_name_spatial(nominal, 7).unwrap();
            let mut filtered = by_name_spatial(&format!("cbf:{nominal}"), 7).unwrap();
            let (mut a, mut b) = (JointVector::zeros(7), JointVector::zeros(7));
            let (mut va, mut vb) = (Vec3::zeros(), Vec3::zeros());
            plain.act_relaxed(&sim.observation(), &mut a, &mut va).unwrap();
            filtered.act_relaxed(&sim.observation(), &mut b, &mut vb).unwrap();
            assert_eq!((a, va), (b, vb), "{nominal} at delta {delta}");
            assert_eq!(filtered.filter_counts().interventions, 0);
        }
    }
    // A nominal that leaves at 20 mm/s along a slanted direction: the filter holds it at the tube's
    // polytope (inscribed in the ball of radius delta), for both methods.
    let out = Vec3::new(0.012, -0.01, 0.013);
    for method in [Method::Cbf, Method::Priority] {
        let mut scenario = example_in_tube(0.01, true);
        scenario.steps = 100;
        let mut filter = Filter::for_kind(Some(Away(out)), method, CbfConfig::default()).unwrap();
        let (outcome, _) = Simulator::new(scenario).unwrap().run(&mut filter).unwrap();
        assert_eq!(outcome.tube_exit, None, "{method:?}: {outcome:?}");
        let deviation = outcome.max_deviation;
        assert!(deviation > 0.8 * 0.01 && deviation <= 0.01, "{method:?}: {deviation}");
    }
}

#[test]
fn the_spatial_cbf_filter_comes_through_the_moving_sphere_inside_its_tube() {
    use spacebot_bench::policies::by_name_spatial;
    // The moving sphere collides with the arm held still; the filter alone (no nominal) comes through
    // without touching it, inside the tube, with the end-effector back on its path by the end.
    let mut none = ZeroPolicy;
    let (bare, _) = Simulator::new(example_in_tube(0.01, false)).unwrap().run(&mut none).unwrap();
    assert!(bare.collision.is_some(), "{bare:?}");
    for name in ["cbf", "priority"] {
        let mut filter = by_name_spatial(name, 7).unwrap();
        let (outcome, _) = Simulator::new(example_in_tube(0.01, false)).unwrap().run(&mut filter).unwrap();
        assert!(outcome.collision.is_none(), "{name}: {outcome:?}");
        assert_eq!(outcome.tube_exit, None, "{name}");
        assert!(outcome.min_clearance > 0.0, "{name}: {}", outcome.min_clearance);
        assert!(filter.filter_counts().interventions > 0, "{name}");
    }
    // In the null-space regime (no tube) the filter moves the arm in the null space only.
    let mut filter = by_name_spatial("cbf", 7).unwrap();
    let (outcome, _) = Simulator::new(example_in_tube(0.0, false)).unwrap().run(&mut filter).unwrap();
    assert!(outcome.max_ee_error < 1e-6, "{}", outcome.max_ee_error);
    assert!(by_name_spatial("cbf:cbf", 7).is_err() && by_name_spatial("cbf:priority", 7).is_err());
}
