"""Kinematics as numpy, the evaluation against the CLI, and bad arguments raising clear exceptions."""

from __future__ import annotations

import json

import numpy as np
import pytest

import spacebot
from conftest import xtask


def test_kinematics_are_consistent_numpy():
    robot = spacebot.Robot.paper()
    assert robot.joints == 3
    k = robot.kinematics([-0.2, 0.0, 0.1], [0.3, -1.2, 1.0])
    for name, shape in [("J_bm", (3, 3)), ("J_f", (2, 3)), ("N_f", (3, 3)), ("null_vector", (3,)), ("joint_positions", (4, 2))]:
        assert k[name].shape == shape and k[name].dtype == np.float64, name
    np.testing.assert_allclose(k["N_f"] @ k["N_f"], k["N_f"], atol=1e-12)
    np.testing.assert_allclose(k["J_f"] @ k["N_f"], np.zeros((2, 3)), atol=1e-12)
    np.testing.assert_allclose(k["J_f"] @ k["null_vector"], np.zeros(2), atol=1e-12)
    assert np.linalg.norm(k["null_vector"]) == pytest.approx(1.0)
    np.testing.assert_array_equal(k["joint_positions"][-1], k["end_effector"])
    # N_f is the projector onto the null vector's line.
    n = k["null_vector"]
    np.testing.assert_allclose(k["N_f"], np.outer(n, n), atol=1e-12)


def test_kinematics_match_the_cli(root):
    out = xtask("kinematics", "--q-deg=20,-130,140")
    robot = spacebot.Robot.paper()
    k = robot.kinematics([-0.2, 0.0, 0.0], np.radians([20.0, -130.0, 140.0]))
    assert f"{k['end_effector'][0]:.6f}"[:6] in out


@pytest.mark.parametrize("policy", ["gpm", "sweep", "shield:gpm-steepest"])
def test_evaluate_from_python_equals_the_cli(tmp_path, policy):
    xtask("evaluate", "--policy", policy, "--episodes", "40", "--seed", "3", "--out", str(tmp_path))
    tag = "".join(c if c.isalnum() or c == "-" else "_" for c in policy)
    cli = json.loads((tmp_path / f"evaluation_{tag}.json").read_text())
    ours = spacebot.evaluate(policy, episodes=40, seed=3)
    for key in ["episodes", "successes", "collisions", "timeouts", "oracle_feasible", "successes_beyond_oracle"]:
        assert ours[key] == cli[key], key
    assert [o["success"] for o in ours["outcomes"]] == [o["success"] for o in cli["outcomes"]]
    printed = json.loads(xtask("evaluate", "--policy", policy, "--episodes", "40", "--seed", "3", "--json"))
    for key in ["success_rate", "oracle_ceiling", "fraction_of_ceiling", "successes", "collisions", "timeouts"]:
        assert ours[key] == printed[key], key


def test_a_moving_evaluation_claims_no_ceiling_as_the_cli_prints_it():
    ours = spacebot.evaluate("gpm-steepest", distribution="moving", episodes=6, seed=2)
    printed = json.loads(
        xtask("evaluate", "--policy", "gpm-steepest", "--distribution", "moving", "--episodes", "6", "--seed", "2", "--json")
    )
    assert ours["oracle_ceiling"] is None and ours["fraction_of_ceiling"] is None
    assert printed["oracle_ceiling"] is None and printed["fraction_of_ceiling"] is None
    assert ours["successes"] == printed["successes"] and ours["success_rate"] == printed["success_rate"]


def test_a_python_callable_evaluates_as_the_same_policy_in_rust(root):
    model = root / "models/beyond/success-random-init"
    policy = spacebot.ModelPolicy.load(str(model))
    by_name = spacebot.evaluate(f"model:{model}", episodes=30, seed=1)
    by_object = spacebot.evaluate(policy, episodes=30, seed=1)
    interface = policy.interface
    called = spacebot.evaluate(
        lambda observation: policy(observation),
        episodes=30,
        seed=1,
        state=interface["state"],
        action=interface["action"],
        action_repeat=interface["action_repeat"],
    )
    for key in ["successes", "collisions", "timeouts"]:
        assert by_name[key] == by_object[key] == called[key], key


def test_bad_arguments_raise_clear_exceptions(tmp_path):
    with pytest.raises(spacebot.SpacebotError, match="unknown state kind `nope`"):
        spacebot.NullSpaceEnv(state="nope")
    with pytest.raises(spacebot.SpacebotError, match="unknown distribution"):
        spacebot.NullSpaceEnv(distribution="everywhere")
    with pytest.raises(OverflowError):
        spacebot.NullSpaceEnv(obstacles=-1)
    with pytest.raises(spacebot.SpacebotError, match="action_repeat"):
        spacebot.NullSpaceEnv(action_repeat=0)
    with pytest.raises(spacebot.SpacebotError, match="reward"):
        spacebot.NullSpaceEnv(reward={"no_such_term": 1.0})
    env = spacebot.NullSpaceEnv()
    with pytest.raises(spacebot.SpacebotError, match="reset"):
        env.step(np.zeros(3))
    env.reset(seed=0)
    with pytest.raises(spacebot.SpacebotError, match="length 2, expected 3"):
        env.step(np.zeros(2))
    with pytest.raises(spacebot.SpacebotError, match="not finite"):
        env.step(np.array([0.0, np.inf, 0.0]))
    with pytest.raises(ValueError, match="left"):
        env.step("left")
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"scene": "x"})
    with pytest.raises(spacebot.SpacebotError, match="missing.toml"):
        env.reset(options={"scenario": str(tmp_path / "missing.toml")})
    bad = tmp_path / "robot.toml"
    bad.write_text("name = 'half a robot'\n[base]\nmass = 'heavy'\n")
    with pytest.raises(spacebot.SpacebotError):
        spacebot.Robot.from_toml(str(bad))
    with pytest.raises(spacebot.SpacebotError, match="length 2, expected 3"):
        spacebot.Robot.paper().kinematics([0.0, 0.0, 0.0], [0.1, 0.2])
    with pytest.raises(spacebot.SpacebotError, match="not finite"):
        spacebot.Robot.paper().kinematics([0.0, float("nan"), 0.0], [0.1, 0.2, 0.3])
    with pytest.raises(spacebot.SpacebotError):
        spacebot.ModelPolicy.load(str(tmp_path / "no-model"))
    with pytest.raises(spacebot.SpacebotError, match="unknown policy|policy"):
        spacebot.evaluate("no-such-policy", episodes=2)
    with pytest.raises(spacebot.SpacebotError, match="name .* or a callable"):
        spacebot.evaluate(42, episodes=2)
    with pytest.raises(spacebot.SpacebotError, match="boom"):
        spacebot.evaluate(lambda observation: (_ for _ in ()).throw(RuntimeError("boom")), episodes=2)


def test_a_truncated_model_file_is_refused(tmp_path, root):
    import shutil

    model = tmp_path / "model"
    shutil.copytree(root / "models/curriculum", model)
    weights = model / "actor.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    with pytest.raises(spacebot.SpacebotError, match="actor"):
        spacebot.ModelPolicy.load(str(model))


def test_the_readme_example_runs(root, monkeypatch):
    text = (root / "README.md").read_text()
    section = text[text.index("## Python") :]
    start = section.index("```python\n") + len("```python\n")
    code = section[start : section.index("```", start)]
    monkeypatch.chdir(root)
    exec(compile(code, "README.md", "exec"), {})


def test_every_committed_model_loads_and_acts(root):
    dirs = sorted(p.parent for name in ("actor.json", "ensemble.json") for p in (root / "models").rglob(name))
    assert len(dirs) >= 10
    for model in dirs:
        if (model / "actor.json").exists() and (model.parent / "ensemble.json").exists():
            continue  # a member, loaded with its ensemble
        policy = spacebot.ModelPolicy.load(str(model))
        interface = policy.interface
        # A spatial model names its robot file (relative to the repository's root).
        robot = None if interface["robot"] is None else str(root / interface["robot"])
        kinds = {"state": interface["state"], "action": interface["action"], "action_repeat": interface["action_repeat"]}
        env = spacebot.NullSpaceEnv(robot=robot, **kinds)
        observation, _ = env.reset(seed=0)
        action = policy(observation)
        assert action.shape == (1 if interface["action"] != "joint" else interface["joints"],), model
        if interface["action"] == "relaxed-discrete":
            # The relaxed agent answers with its decision's index, Discrete(15)'s.
            assert action[0] == int(action[0]) and 0 <= action[0] < 15, model
        else:
            assert np.all(np.abs(action) <= 1.0), model


def test_hostile_counts_and_non_finite_observations_are_refused(root):
    # A vector of ten million environments would grow past 15 GB: refused at once, naming the maximum.
    with pytest.raises(spacebot.SpacebotError, match="at most 65536"):
        spacebot.NullSpaceVectorEnv(num_envs=10**7)
    # Without an obstacle no episode can be drawn: refused before any draw.
    with pytest.raises(spacebot.SpacebotError, match="at least one obstacle"):
        spacebot.evaluate("gpm", distribution="moving", obstacles=0, episodes=5)
    # A deployed model given a NaN must fail, not act.
    policy = spacebot.ModelPolicy.load(str(root / "models" / "curriculum"))
    observation = np.zeros(14)
    policy(observation)
    observation[3] = np.nan
    with pytest.raises(spacebot.SpacebotError, match=r"state\[3\] is not finite"):
        policy(observation)
