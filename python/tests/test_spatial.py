"""Spatial robots from URDF: Pinocchio (`pin`) as an external truth for the free-flyer mass matrix and the
centroidal momentum matrix on both committed robots, the CLI's JSON, and bad arguments."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

import spacebot
from conftest import ROOT, xtask

ROBOTS = ["spacebot7.urdf", "station7.urdf"]


def skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def random_pose(rng):
    """A base pose [x, y, z, qw, qx, qy, qz] and the same as Pinocchio's [x, y, z, qx, qy, qz, qw]."""
    position = rng.uniform(-1.0, 1.0, 3)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    return np.concatenate([position, quat]), np.concatenate([position, quat[1:], quat[:1]])


@pytest.mark.parametrize("name", ROBOTS)
def test_mass_matrix_and_centroidal_momentum_match_pinocchio(name):
    path = str(ROOT / "robots" / name)
    robot = spacebot.Robot.from_urdf(path)
    assert robot.kind == "spatial" and robot.joints == 7
    model = pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer())
    data = model.createData()
    assert model.nv == 6 + robot.joints
    rng = np.random.default_rng(0)
    lo, hi = robot.joint_limits()
    for _ in range(20):
        ours, theirs = random_pose(rng)
        q = rng.uniform(lo, hi)
        k = robot.kinematics(list(ours), list(q))
        q_pin = np.concatenate([theirs, q])
        # Pinocchio's free-flyer velocity is [R^T v_b, R^T omega_b, q_dot] (base axes); ours is in world
        # axes: nu = T nu_pin with T = diag(R, R, I), so M_pin = T^T M T.
        rotation = pin.Quaternion(theirs[6], *theirs[3:6]).toRotationMatrix()
        t = np.eye(model.nv)
        t[:3, :3] = rotation
        t[3:6, 3:6] = rotation
        m_pin = pin.crba(model, data, q_pin)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        np.testing.assert_allclose(t.T @ k["mass_matrix"] @ t, m_pin, rtol=0, atol=1e-9 * np.abs(m_pin).max())
        # The centroidal momentum matrix: [P; L_G] = A_g nu_pin. Ours from the momentum map about the base
        # origin, shifted to the centre of mass.
        a_g = pin.computeCentroidalMap(model, data, q_pin)
        h = np.hstack([k["H_b"], k["H_bm"]])
        shift = np.eye(6)
        shift[3:, :3] = -skew(k["center_of_mass"] - ours[:3])
        np.testing.assert_allclose(shift @ h @ t, a_g, rtol=0, atol=1e-9 * np.abs(a_g).max())
        np.testing.assert_allclose(k["center_of_mass"], pin.centerOfMass(model, data, q_pin), atol=1e-12)
        # The end-effector frame against Pinocchio's forward kinematics.
        pin.framesForwardKinematics(model, data, q_pin)
        ee = data.oMf[model.getFrameId("ee" if name == "spacebot7.urdf" else "tool")]
        np.testing.assert_allclose(k["end_effector"], ee.translation, atol=1e-12)
        np.testing.assert_allclose(k["end_effector_rotation"], ee.rotation, atol=1e-12)


def test_zero_momentum_null_motion_and_shapes():
    robot = spacebot.Robot.from_urdf(str(ROOT / "robots" / "spacebot7.urdf"))
    k = robot.kinematics([0.1, 0.0, 0.0, 0.1, 0.2, 0.3], list(np.radians([10, 40, -20, 60, 15, 30, 5])))
    for key, shape in [("J_bm", (6, 7)), ("J_f", (6, 7)), ("N_f", (7, 7)), ("null_vector", (7,)), ("joint_positions", (8, 3)), ("mass_matrix", (13, 13))]:
        assert k[key].shape == shape and k[key].dtype == np.float64, key
    np.testing.assert_allclose(k["J_f"] @ k["null_vector"], np.zeros(6), atol=1e-12)
    # The base twist J_bm q_dot carries no momentum.
    qdot = np.arange(1.0, 8.0) / 10
    nu = np.concatenate([k["J_bm"] @ qdot, qdot])
    np.testing.assert_allclose(k["mass_matrix"][:6] @ nu, np.zeros(6), atol=1e-10)


def test_kinematics_match_the_cli():
    path = str(ROOT / "robots" / "spacebot7.urdf")
    out = json.loads(xtask("kinematics", "--robot", path, "--base=0.1,0,0,10,20,30", "--q-deg=10,40,-20,60,15,30,5", "--json"))
    k = spacebot.Robot.from_urdf(path).kinematics(
        [0.1, 0.0, 0.0, *np.radians([10.0, 20.0, 30.0])], list(np.radians([10, 40, -20, 60, 15, 30, 5]))
    )
    for key in ["J_bm", "J_f", "N_f", "null_vector", "end_effector", "end_effector_rotation"]:
        np.testing.assert_allclose(np.array(out[key]), k[key], atol=1e-12, err_msg=key)
    np.testing.assert_allclose(np.array(out["joints"]), k["joint_positions"][:-1], atol=1e-12)


def test_bad_arguments_name_the_problem(tmp_path):
    robot = spacebot.Robot.from_urdf(str(ROOT / "robots" / "spacebot7.urdf"))
    with pytest.raises(spacebot.SpacebotError, match="base has length 3"):
        robot.kinematics([0.0, 0.0, 0.0], [0.0] * 7)
    with pytest.raises(spacebot.SpacebotError, match="q\\[2\\] = NaN"):
        robot.kinematics([0.0] * 6, [0.0, 0.0, float("nan"), 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(spacebot.SpacebotError, match="norm"):
        robot.kinematics([0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0], [0.0] * 7)
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="b"><link name="base"/><link name="a"/><joint name="p" type="prismatic"><parent link="base"/><child link="a"/><limit lower="0" upper="1" velocity="1"/></joint></robot>')
    with pytest.raises(spacebot.SpacebotError, match="joint `p`"):
        spacebot.Robot.from_urdf(str(bad))
    with pytest.raises(spacebot.SpacebotError, match="ee-link"):
        spacebot.Robot.from_urdf(str(ROOT / "robots" / "spacebot7.urdf"), ee_link="hand")


SPACEBOT7 = str(ROOT / "robots" / "spacebot7.urdf")


@pytest.mark.parametrize(
    "state, action, distribution",
    [("paper", "joint", "free"), ("null-space-margins", "null-speed", "near-start"), ("paper", "null-speed-discrete", "free")],
)
def test_the_spatial_environment_passes_gymnasiums_checker(state, action, distribution):
    from gymnasium.utils.env_checker import check_env

    env = spacebot.NullSpaceEnv(robot=SPACEBOT7, state=state, action=action, distribution=distribution, max_steps=40)
    assert env.native.robot_kind == "spatial"
    check_env(env, skip_render_check=True)


def test_the_spatial_environment_passes_sb3s_checker():
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(spacebot.NullSpaceEnv(robot=SPACEBOT7, max_steps=40))
    assert sb3 is not None


def test_a_spatial_episode_holds_the_pose_and_matches_the_oracle():
    env = spacebot.NullSpaceEnv(robot=SPACEBOT7, distribution="near-start", oracle=True)
    # Eq. (13) in space: q and q_dot (7 each) and a 3-D p_i for the base and each of the 7 links.
    assert env.observation_space.shape == (7 + 7 + 3 * 8,)
    observation, info = env.reset(seed=3)
    assert env.observation_space.contains(observation)
    assert isinstance(info["oracle_feasible"], bool)
    state = env.full_state()
    assert state["base"].shape == (7,) and state["obstacles"].shape == (1, 3)
    assert state["clearances"].shape == (8,)
    start = state["end_effector"].copy()
    for _ in range(30):
        observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(reward)
        if terminated or truncated:
            break
    # Pure null motion: the end-effector stays where it started (the held pose of the 6-D task).
    assert np.linalg.norm(env.full_state()["end_effector"] - start) < 1e-6


def test_a_spatial_moving_episode_runs_its_line_with_the_sphere_crossing():
    env = spacebot.NullSpaceEnv(robot=SPACEBOT7, distribution="moving")
    observation, _ = env.reset(seed=3)
    first = env.full_state()["end_effector"].copy()
    for _ in range(40):
        observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(reward) and np.all(np.isfinite(observation))
        if terminated or truncated:
            break
    # The end-effector follows its line: it has moved from where it started.
    assert np.linalg.norm(env.full_state()["end_effector"] - first) > 1e-4


def test_a_spatial_run_renders_its_three_views_and_clearances_as_rgb():
    env = spacebot.NullSpaceEnv(robot=SPACEBOT7, render_mode="rgb_array")
    env.reset(seed=1)
    for _ in range(5):
        env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (1000, 1500, 3)
    # Drawn: not one colour (the white background, the arm, the obstacle and the curves).
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10


def test_spatial_requests_that_cannot_run_are_named():
    with pytest.raises(spacebot.SpacebotError, match="e5-family"):
        spacebot.NullSpaceEnv(robot=SPACEBOT7, distribution="e5-family").reset(seed=0)
    with pytest.raises(spacebot.SpacebotError, match="missing.urdf"):
        spacebot.NullSpaceEnv(robot="missing.urdf")


def test_the_spatial_vector_environment_autoresets_and_does_not_depend_on_threads():
    runs = []
    for threads, seed in [(1, 0), (2, 0), (2, 1)]:
        v = spacebot.NullSpaceVectorEnv(num_envs=3, threads=threads, robot=SPACEBOT7, max_steps=5)
        assert v.single_observation_space.shape == (38,) and v.single_action_space.shape == (7,)
        observations, _ = v.reset(seed=seed)
        assert v.observation_space.contains(observations)
        rng = np.random.default_rng(0)
        out = [observations]
        ended = False
        for _ in range(8):
            observations, rewards, terminated, truncated, info = v.step(rng.uniform(-1, 1, size=(3, 7)))
            out.append(observations)
            if ended:
                # The step after an end is the next episode's first: reward 0, both flags false.
                assert info["reset"].all() and (rewards == 0).all() and not (terminated | truncated).any()
                ended = False
            ended = bool((terminated | truncated).all())
        runs.append(np.stack(out))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


def test_the_spatial_environment_runs_inside_the_cbf_filter_in_a_tube():
    # The same CBF safety layer as the plane's: full-speed null decisions held each way from each
    # episode's start; where one drives a link into the sphere the filter changes it, and nothing
    # touches.
    env = spacebot.NullSpaceEnv(robot=SPACEBOT7, action="null-speed-discrete", tube_mm=10, filter=True)
    interventions, collisions = 0, 0
    for seed in range(4):
        for action in (0, 2):
            env.reset(seed=seed)
            for _ in range(200):
                _, _, terminated, truncated, info = env.step(action)
                interventions += info["interventions"]
                collisions += int(info["collision"])
                assert abs(info["deviation"]) <= 0.01 + 1e-9
                if terminated or truncated:
                    break
    assert interventions > 0
    assert collisions == 0
