"""Stable-Baselines3's SAC on spacebot/NullSpace-v0 with the paper's Table 4 hyperparameters, next to
spacebot's Rust trainer on the same budget of environment steps; both evaluated on the same 200
development episodes (`free`, seed 0) with their deterministic actions.

    python python/examples/sb3_sac.py --steps 20000 --out out/sb3

Needs `pip install stable-baselines3` (and torch). Prints one table row per learner with the wall
time of its training.
"""

from __future__ import annotations

import argparse
import pathlib
import time

import gymnasium
import numpy as np

import spacebot

#: Table 4: learning rate 1e-3, gamma 0.99, target entropy -4 from alpha 0.2, buffer 1e5, batch 100,
#: two hidden layers of 256 ReLU units, episodes of at most 600 steps.
TABLE_4 = dict(learning_rate=1e-3, gamma=0.99, buffer_size=100_000, batch_size=100, tau=0.005)


def sb3(steps: int, seed: int, warmup: int):
    from stable_baselines3 import SAC

    env = gymnasium.make("spacebot/NullSpace-v0")
    model = SAC(
        "MlpPolicy",
        env,
        ent_coef="auto_0.2",
        target_entropy=-4.0,
        learning_starts=warmup,
        policy_kwargs=dict(net_arch=[256, 256]),
        seed=seed,
        verbose=0,
        **TABLE_4,
    )
    started = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - started
    policy = lambda observation: model.predict(observation, deterministic=True)[0]
    return policy, wall


def rust(steps: int, seed: int, warmup: int, out: pathlib.Path):
    # Random-init episodes (the `free` rule) of at most 600 steps, 20 per epoch, the paper's SAC;
    # enough epochs to pass `steps` environment steps (the trainer counts them per epoch).
    config = {"strategy": "random-init", "seed": seed, "epochs": 1000, "explore": {"warmup_steps": warmup}}
    done = {"steps": 0}

    class Enough(Exception):
        pass

    def callback(row):
        done["steps"] = row["env_steps"]
        if row["env_steps"] >= steps:
            raise Enough

    started = time.perf_counter()
    try:
        spacebot.train(config, str(out), callback=callback, force=True, ceiling=False)
    except Enough:
        pass
    wall = time.perf_counter() - started
    return spacebot.ModelPolicy.load(str(out)), wall, done["steps"]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--warmup", type=int, default=1_000)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out/sb3"))
    args = parser.parse_args()
    rows = []
    policy, wall = sb3(args.steps, args.seed, args.warmup)
    result = spacebot.evaluate(policy, episodes=args.episodes, seed=0, threads=1)
    rows.append(("SB3 SAC (torch, CPU)", args.steps, wall, result))
    model, wall, steps = rust(args.steps, args.seed, args.warmup, args.out / "rust")
    result = spacebot.evaluate(model, episodes=args.episodes, seed=0)
    rows.append(("spacebot hand-written SAC", steps, wall, result))
    print("| learner | env steps | training wall s | success | collisions | of the ceiling |")
    print("|---|---|---|---|---|---|")
    for name, n, wall, r in rows:
        share = r["successes"] / max(r["oracle_feasible"], 1)
        print(f"| {name} | {n} | {wall:.0f} | {r['successes']}/{r['episodes']} | {r['collisions']} | {share:.1%} |")


if __name__ == "__main__":
    main()
