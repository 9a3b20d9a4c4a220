"""Throughput of the Python faces, measured side by side in one run on this machine:

1. one environment step: the Rust step alone (timed inside Rust), the native binding's `step`, and
   Gymnasium's `NullSpaceEnv.step` (what a Python RL loop calls);
2. the vector environment of 16 environments stepped in Rust on 1 and on 2 threads;
3. Gymnasium's `AsyncVectorEnv` of the same 16 environments in subprocesses (EnvPool's yardstick).

    python python/bench/throughput.py [--steps 20000] [--json out.json]

Each figure is the best of `--repeats` timed runs (the least disturbed by other load).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import gymnasium
import numpy as np

import spacebot

ACTION = np.array([0.3, -0.2, 0.1])


def best(repeats: int, run) -> float:
    return min(run() for _ in range(repeats))


def per_step(env_step, reset, steps: int) -> float:
    reset()
    started = time.perf_counter()
    for _ in range(steps):
        out = env_step()
        if out:
            reset()
    return (time.perf_counter() - started) / steps


def single(steps: int, repeats: int) -> dict:
    env = spacebot.NullSpaceEnv()
    native = env.native
    rust = best(repeats, lambda: native._bench_time_steps(steps, list(ACTION)))
    seed = iter(range(10**9))

    def native_step():
        r = native.step(ACTION)
        return r[2] or r[3]


    def gym_step():
        _, _, terminated, truncated, _ = env.step(ACTION)
        return terminated or truncated

    binding = best(repeats, lambda: per_step(native_step, lambda: native.reset(next(seed)), steps))
    gym = best(repeats, lambda: per_step(gym_step, lambda: env.reset(seed=next(seed)), steps))
    return {
        "rust_step_us": rust * 1e6,
        "native_step_us": binding * 1e6,
        "gymnasium_step_us": gym * 1e6,
        "native_overhead_us": (binding - rust) * 1e6,
        "gymnasium_overhead_us": (gym - rust) * 1e6,
    }


def vector_rate(make, steps: int, repeats: int, num_envs: int) -> float:
    v = make()
    actions = np.tile(ACTION, (num_envs, 1))
    v.reset(seed=0)

    def run():
        started = time.perf_counter()
        for _ in range(steps):
            v.step(actions)
        return (time.perf_counter() - started) / steps

    seconds = best(repeats, run)
    v.close()
    return num_envs / seconds


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="single-environment steps per timed run")
    parser.add_argument("--vector-steps", type=int, default=2_000, help="vector steps per timed run")
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=str, default=None)
    args = parser.parse_args()
    n = args.envs
    result = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()},
        "single": single(args.steps, args.repeats),
    }
    one = vector_rate(lambda: spacebot.NullSpaceVectorEnv(num_envs=n, threads=1), args.vector_steps, args.repeats, n)
    two = vector_rate(lambda: spacebot.NullSpaceVectorEnv(num_envs=n, threads=2), args.vector_steps, args.repeats, n)
    subprocess_rate = vector_rate(
        lambda: gymnasium.vector.AsyncVectorEnv([lambda: spacebot.NullSpaceEnv() for _ in range(n)]),
        max(args.vector_steps // 10, 50),
        args.repeats,
        n,
    )
    result["vector"] = {
        "envs": n,
        "rust_1_thread_steps_per_s": one,
        "rust_2_threads_steps_per_s": two,
        "speedup_2_over_1": two / one,
        "async_vector_env_steps_per_s": subprocess_rate,
        "rust_2_threads_over_async": two / subprocess_rate,
    }
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
