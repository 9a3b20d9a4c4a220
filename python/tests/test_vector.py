"""The vector environment: next-step autoreset, seeding, threads and the GIL."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import spacebot


def test_the_step_after_an_early_end_ignores_the_action_and_returns_the_reset_observation():
    # A 2-step budget ends every episode at its second step.
    make = lambda: spacebot.NullSpaceVectorEnv(num_envs=3, threads=2, max_steps=2)
    a, b = make(), make()
    for v in (a, b):
        v.reset(seed=4)
        v.step(np.full((3, 3), 0.5))
    end_a = a.step(np.full((3, 3), 0.5))
    end_b = b.step(np.full((3, 3), 0.5))
    assert end_a[3].all() and not end_a[2].any()
    # The autoreset step: the action is ignored, reward 0, both flags false, the next episode begins.
    ra = a.step(np.full((3, 3), 1.0))
    rb = b.step(np.full((3, 3), -1.0))
    for x, y in zip(ra[:4], rb[:4]):
        np.testing.assert_array_equal(x, y)
    observations, rewards, terminated, truncated, info = ra
    np.testing.assert_array_equal(rewards, np.zeros(3))
    assert not terminated.any() and not truncated.any() and info["reset"].all()
    assert not np.array_equal(observations, end_a[0])
    # And the episode goes on from there.
    observations, rewards, terminated, truncated, info = a.step(np.zeros((3, 3)))
    assert not info["reset"].any() and (rewards != 0).all()


def test_seeding_and_the_thread_count_change_nothing_but_the_seed_does():
    runs = []
    for threads, seed in [(1, 0), (2, 0), (2, 1)]:
        v = spacebot.NullSpaceVectorEnv(num_envs=5, threads=threads, max_steps=20)
        observations, _ = v.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [observations]
        for _ in range(30):
            out.append(v.step(rng.uniform(-1, 1, size=(5, 3)))[0])
        runs.append(np.stack(out))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


def test_the_gil_is_released_while_stepping():
    import sys

    # 128 environments: a step of about a millisecond, time enough for the waiting thread to wake.
    v = spacebot.NullSpaceVectorEnv(num_envs=128, threads=1, max_steps=600)
    v.reset(seed=0)
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(1)
            time.sleep(0)

    # With a 1 s switch interval a thread holding the GIL keeps it for a second at a time: the counter
    # could run only at the few switches. It runs throughout because each step releases the GIL.
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1.0)
    try:
        t = threading.Thread(target=count)
        t.start()
        actions = np.zeros((128, 3))
        for _ in range(200):
            v.step(actions)
        stop.set()
        t.join()
    finally:
        sys.setswitchinterval(interval)
    assert len(ticks) > 100, len(ticks)


def test_discrete_decisions_and_bad_actions():
    v = spacebot.NullSpaceVectorEnv(num_envs=2, state="null-space-margins", action="null-speed-discrete", action_repeat=5)
    v.reset(seed=0)
    v.step(np.array([0, 2]))
    with pytest.raises(ValueError, match=r"0\.\.2"):
        v.step(np.array([0, 3]))
    c = spacebot.NullSpaceVectorEnv(num_envs=2)
    with pytest.raises(spacebot.SpacebotError, match="reset"):
        c.step(np.zeros((2, 3)))
    c.reset(seed=0)
    with pytest.raises(spacebot.SpacebotError, match="shape"):
        c.step(np.zeros((2, 2)))
    with pytest.raises(spacebot.SpacebotError, match="not finite"):
        c.step(np.array([[0.0, np.nan, 0.0], [0.0, 0.0, 0.0]]))
