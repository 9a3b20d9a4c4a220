"""The Gymnasium environment: Gymnasium's checker, the CLI's runs bit for bit, info and seeding."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import spacebot
from conftest import read_csv, xtask

KINDS = [
    ("paper", "joint", 1),
    ("null-space-margins", "null-speed", 5),
    ("null-space-motion", "null-speed-discrete", 5),
    ("relaxed-motion", "relaxed-discrete", 5),
]


@pytest.mark.filterwarnings("ignore:.*infinity.*")
@pytest.mark.parametrize("state,action,repeat", KINDS)
def test_gymnasium_check_env_passes(state, action, repeat):
    env = spacebot.NullSpaceEnv(state=state, action=action, action_repeat=repeat)
    check_env(env, skip_render_check=True)


def test_registered_and_made_by_id():
    env = gymnasium.make("spacebot/NullSpace-v0", distribution="near-start")
    observation, info = env.reset(seed=3)
    assert env.observation_space.contains(observation)
    assert set(info) >= {"success", "collision", "min_clearance", "clearances"}
    _, _, _, _, info = env.step(env.action_space.sample())
    assert set(info) >= {"success", "collision", "min_clearance", "clearances", "steps"}
    assert info["clearances"].shape == (4,) and info["clearances"].min() == info["min_clearance"]
    vector = gymnasium.make_vec("spacebot/NullSpace-v0", num_envs=3, vectorization_mode="vector_entry_point")
    observations, _ = vector.reset(seed=0)
    assert observations.shape == (3, 14)


@pytest.mark.parametrize("state,action,repeat", KINDS)
def test_observations_stay_within_the_true_bounds(state, action, repeat):
    env = spacebot.NullSpaceEnv(state=state, action=action, action_repeat=repeat, distribution="moving")
    env.action_space.seed(0)
    for episode in range(3):
        observation, _ = env.reset(seed=episode)
        done = False
        while not done:
            assert env.observation_space.contains(observation), observation
            observation, _, terminated, truncated, _ = env.step(env.action_space.sample())
            done = terminated or truncated


def test_the_same_seed_gives_the_same_episode_and_another_seed_another():
    env = spacebot.NullSpaceEnv()
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=11)
    c, _ = env.reset(seed=12)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def run_scenario(env: spacebot.NullSpaceEnv, scenario: str, policy) -> dict[str, np.ndarray]:
    observation, _ = env.reset(options={"scenario": scenario})
    done = False
    while not done:
        observation, _, terminated, truncated, _ = env.step(policy(observation))
        done = terminated or truncated
    return env.trace()


def assert_same_run(trace: dict[str, np.ndarray], csv: dict[str, np.ndarray]):
    assert list(trace) == list(csv)
    for name in csv:
        # Bit for bit: the same floats, not merely close ones.
        np.testing.assert_array_equal(trace[name], csv[name], err_msg=name)


@pytest.mark.parametrize("scenario", ["paper-dynamic", "two-obstacles"])
def test_a_scenario_stepped_from_python_is_the_cli_simulate_csv_bit_for_bit(tmp_path, root, scenario):
    path = "paper-dynamic" if scenario == "paper-dynamic" else str(root / "fuzz/corpus/scenario_toml/two-obstacles.toml")
    xtask("simulate", "--scenario", path, "--policy", "none", "--out", str(tmp_path))
    csv = read_csv(tmp_path / f"{scenario}_none.csv")
    env = spacebot.NullSpaceEnv(record=True)
    trace = run_scenario(env, path, lambda observation: np.zeros(3))
    assert_same_run(trace, csv)


@pytest.mark.parametrize("model", ["models/curriculum", "models/beyond/success-random-init"])
def test_a_model_policy_from_python_acts_as_the_rust_policy(tmp_path, root, model):
    xtask("simulate", "--scenario", "paper-dynamic", "--policy", f"model:{root / model}", "--out", str(tmp_path))
    (csv_path,) = tmp_path.glob("paper-dynamic_model_*.csv")
    policy = spacebot.ModelPolicy.load(str(root / model))
    # float64 observations: the Rust policy reads the unrounded state, and so must this one, bit for bit.
    interface = {k: v for k, v in policy.interface.items() if k != "joints"}
    env = spacebot.NullSpaceEnv(**interface, record=True, dtype=np.float64)
    assert_same_run(run_scenario(env, "paper-dynamic", policy), read_csv(csv_path))


def test_spaces_are_float32_by_default_and_float64_on_request():
    env = spacebot.NullSpaceEnv()
    assert env.observation_space.dtype == np.float32 and env.action_space.dtype == np.float32
    observation, _ = env.reset(seed=1)
    assert observation.dtype == np.float32 and env.observation_space.contains(observation)
    observation, *_ = env.step(env.action_space.sample())
    assert observation.dtype == np.float32
    wide = spacebot.NullSpaceEnv(dtype=np.float64)
    assert wide.observation_space.dtype == np.float64 and wide.action_space.dtype == np.float64
    observation64, _ = wide.reset(seed=1)
    first, _ = spacebot.NullSpaceEnv().reset(seed=1)
    np.testing.assert_array_equal(observation64.astype(np.float32), first)
    vector = spacebot.NullSpaceVectorEnv(num_envs=2, threads=1)
    observations, _ = vector.reset(seed=0)
    assert observations.dtype == np.float32 and vector.single_observation_space.dtype == np.float32
    assert spacebot.NullSpaceVectorEnv(num_envs=2, threads=1, dtype="float64").reset(seed=0)[0].dtype == np.float64
    with pytest.raises(ValueError, match="float32 or float64"):
        spacebot.NullSpaceEnv(dtype=np.int32)


def test_info_and_the_oracle_verdict():
    env = spacebot.NullSpaceEnv(oracle=True)
    _, info = env.reset(seed=5)
    assert info["oracle_feasible"] in (True, False)
    state = env.full_state()
    assert state["clearances"].min() == pytest.approx(info["min_clearance"])
    assert state["obstacles"].shape == (1, 2)
    moving = spacebot.NullSpaceEnv(distribution="moving", oracle=True)
    _, info = moving.reset(seed=5)
    assert info["oracle_feasible"] is None


def test_a_moving_episode_ends_by_termination_when_it_comes_through():
    # Standing still lets the obstacles hit the arm in every accepted moving episode.
    env = spacebot.NullSpaceEnv(distribution="moving", obstacles=1)
    env.reset(seed=0)
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(3))
        if terminated or truncated:
            break
    assert terminated and not truncated and info["collision"] and not info["success"]


def test_the_baselines_act_on_the_full_state():
    env = spacebot.NullSpaceEnv()
    gpm = spacebot.Baseline("gpm-steepest")
    successes = 0
    for seed in range(5):
        env.reset(seed=seed)
        gpm.reset()
        while True:
            _, _, terminated, truncated, info = env.step(gpm(env.native))
            if terminated or truncated:
                break
        successes += info["success"]
    none = spacebot.Baseline("none")
    np.testing.assert_array_equal(none.phi_dot(env.native), np.zeros(3))
    assert successes >= 1


def decode_png(path) -> np.ndarray:
    """A minimal decoder of 8-bit RGB PNGs (the five row filters), enough for the CLI's figures."""
    import struct
    import zlib

    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, width, height = 8, b"", 0, 0
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, colour = struct.unpack(">IIBB", body[:10])
            assert (depth, colour) == (8, 2), "8-bit RGB only"
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw = zlib.decompress(idat)
    stride = width * 3
    out = np.zeros((height, stride), dtype=np.int64)
    prev = np.zeros(stride, dtype=np.int64)
    for y in range(height):
        f = raw[y * (stride + 1)]
        row = np.frombuffer(raw, dtype=np.uint8, count=stride, offset=y * (stride + 1) + 1).astype(np.int64)
        cur = np.zeros(stride, dtype=np.int64)
        for x in range(stride):
            a = cur[x - 3] if x >= 3 else 0
            b = prev[x]
            c = prev[x - 3] if x >= 3 else 0
            if f == 0:
                p = 0
            elif f == 1:
                p = a
            elif f == 2:
                p = b
            elif f == 3:
                p = (a + b) // 2
            else:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            cur[x] = (row[x] + p) & 0xFF
        out[y] = cur
        prev = cur
    return out.reshape(height, width, 3).astype(np.uint8)


def test_render_draws_the_simulate_figure(tmp_path):
    xtask("simulate", "--scenario", "paper-dynamic", "--policy", "none", "--out", str(tmp_path))
    env = spacebot.NullSpaceEnv(render_mode="rgb_array")
    run_scenario(env, "paper-dynamic", lambda observation: np.zeros(3))
    image = env.render()
    assert image.shape == (560, 1200, 3) and image.dtype == np.uint8
    np.testing.assert_array_equal(image, decode_png(tmp_path / "paper-dynamic_none.png"))
    with pytest.raises(ValueError, match="render_mode"):
        spacebot.NullSpaceEnv(render_mode="human")
    # Gymnasium's checker with its render check.
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(spacebot.NullSpaceEnv(render_mode="rgb_array"))


def test_the_tube_is_taken_checked_and_ends_episodes_by_the_relaxed_rule():
    # The relaxed regime (SPEC section 11): the checker passes, a bad tube names its value.
    env = spacebot.NullSpaceEnv(tube_mm=10)
    check_env(env, skip_render_check=True)
    for bad in (-1.0, float("nan"), 51.0):
        with pytest.raises(ValueError, match="tube_mm"):
            spacebot.NullSpaceEnv(tube_mm=bad)
    vector = spacebot.NullSpaceVectorEnv(num_envs=2, tube_mm=5)
    observations, _ = vector.reset(seed=0)
    assert observations.shape == (2, 14)
    # The same null-space actions in and out of the tube give the same episode (no deviation is
    # commanded), up to where the tube's rule could end it differently.
    plain, tube = spacebot.NullSpaceEnv(), spacebot.NullSpaceEnv(tube_mm=10)
    a, _ = plain.reset(seed=4)
    b, _ = tube.reset(seed=4)
    np.testing.assert_array_equal(a, b)
    for _ in range(5):
        a, _, done_a, _, _ = plain.step(np.full(3, 0.5, dtype=np.float32))
        b, _, done_b, _, _ = tube.step(np.full(3, 0.5, dtype=np.float32))
        np.testing.assert_array_equal(a, b)
        if done_a or done_b:
            break
    # evaluate() takes the tube too, and says so.
    result = spacebot.evaluate("cbf", episodes=5, threads=1, tube_mm=10)
    assert result["delta"] == 0.01 and result["collisions"] == 0


@pytest.mark.filterwarnings("ignore:.*infinity.*")
def test_the_relaxed_action_is_discrete_15_and_runs_inside_the_filter():
    env = spacebot.NullSpaceEnv(
        state="relaxed-motion",
        action="relaxed-discrete",
        action_repeat=5,
        distribution="moving",
        tube_mm=10,
        filter=True,
    )
    assert env.action_space == gymnasium.spaces.Discrete(15)
    assert env.observation_space.shape == (40,)
    check_env(env, skip_render_check=True)
    env.reset(seed=1)
    # Standing still with the return drive (index 1: null decision 0, rate 0) on a moving episode,
    # which collides without avoidance: the filter keeps it off the obstacle and says when it acts.
    interventions, collided = 0, False
    while True:
        _, _, terminated, truncated, info = env.step(1)
        interventions += info["interventions"]
        collided |= info["collision"]
        assert 0.0 <= info["deviation"] <= 0.02
        if terminated or truncated:
            break
    assert interventions > 0 and not collided
    with pytest.raises(ValueError, match="Discrete\\(15\\)"):
        env.step(15)
    vector = spacebot.NullSpaceVectorEnv(
        num_envs=2, state="relaxed-motion", action="relaxed-discrete", tube_mm=10, filter=True
    )
    assert vector.single_action_space == gymnasium.spaces.Discrete(15)
    vector.reset(seed=0)
    vector.step(np.array([0, 14]))
