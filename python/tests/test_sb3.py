"""Stable-Baselines3 as a real client (skipped without it and torch): its own env checker, and a short
SAC run on the registered environment."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")

import spacebot  # noqa: E402


def test_sb3_check_env_and_a_short_sac_run():
    from stable_baselines3 import SAC
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(spacebot.NullSpaceEnv())
    env = gymnasium.make("spacebot/NullSpace-v0", max_steps=50)
    model = SAC("MlpPolicy", env, learning_starts=50, batch_size=32, buffer_size=1000, seed=0, verbose=0)
    model.learn(total_timesteps=200)
    observation, _ = env.reset(seed=0)
    action, _ = model.predict(observation, deterministic=True)
    assert env.action_space.contains(action)
    result = spacebot.evaluate(lambda o: model.predict(o, deterministic=True)[0], episodes=3, seed=0, threads=1)
    assert result["episodes"] == 3
