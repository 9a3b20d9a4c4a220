"""spacebot: null-space obstacle avoidance for free-floating space robots.

The kinematics as numpy (``Robot``), Gymnasium environments (``NullSpaceEnv``, registered as
``spacebot/NullSpace-v0``, and ``NullSpaceVectorEnv``, stepped in Rust), the deployed models
(``ModelPolicy``), the classical baselines (``Baseline``) and the evaluation (``evaluate``), all over
spacebot's Rust core.
"""

from __future__ import annotations

import json
from typing import Any, Callable, Union

from spacebot._native import (
    DISTRIBUTIONS,
    Baseline,
    ModelPolicy,
    Robot,
    SpacebotError,
    policy_names,
)
from spacebot._native import evaluate as _evaluate
from spacebot._native import train as _train

from spacebot.env import NullSpaceEnv, NullSpaceVectorEnv

__all__ = [
    "DISTRIBUTIONS",
    "Baseline",
    "ModelPolicy",
    "NullSpaceEnv",
    "NullSpaceVectorEnv",
    "Robot",
    "SpacebotError",
    "evaluate",
    "policy_names",
    "register_envs",
    "train",
]

ENV_ID = "spacebot/NullSpace-v0"


def register_envs() -> None:
    """Registers ``spacebot/NullSpace-v0`` (and its vector entry point) with Gymnasium."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="spacebot.env:NullSpaceEnv",
            vector_entry_point="spacebot.env:NullSpaceVectorEnv",
        )


def evaluate(
    policy: Union[str, Callable[[Any], Any], ModelPolicy],
    distribution: str = "free",
    episodes: int = 500,
    seed: int = 0,
    obstacles: int = 1,
    steps: int = 600,
    threads: int | None = None,
    state: str = "paper",
    action: str = "joint",
    action_repeat: int = 1,
    tube_mm: float = 0.0,
) -> dict:
    """Evaluates ``policy`` as ``cargo xtask evaluate`` does and returns its evaluation (the CLI's
    ``evaluation_*.json`` as a dict: successes, collisions, timeouts, oracle_feasible, outcomes, ...,
    with ``success_rate``, ``oracle_ceiling`` and ``fraction_of_ceiling`` as ``--json`` prints them;
    the last two are None for a moving distribution, which the oracle does not decide).

    ``policy`` is a policy name (``gpm``, ``gpm-steepest``, ``sweep``, ``model:DIR``, ``shield:NAME``,
    see ``policy_names()``), a loaded ``ModelPolicy`` (evaluated in Rust on every thread), or any
    callable ``policy(observation) -> action`` (evaluated on one thread): it sees the observation of
    ``state`` and acts in ``action``, held ``action_repeat`` control periods. ``tube_mm`` runs the
    episodes in the relaxed regime (SPEC section 11; the safety filters ``cbf``, ``cbf:NAME`` and
    ``priority`` act in it), with relaxed success.
    """
    if isinstance(policy, ModelPolicy):
        policy = f"model:{policy.path}"
    text = _evaluate(
        policy,
        distribution=distribution,
        episodes=episodes,
        seed=seed,
        obstacles=obstacles,
        steps=steps,
        threads=threads,
        state=state,
        action=action,
        action_repeat=action_repeat,
        tube_mm=tube_mm,
    )
    return json.loads(text)


def train(
    config: dict | None,
    out: str,
    callback: Callable[[dict], Any] | None = None,
    force: bool = False,
    resume: bool = False,
    ceiling: bool = True,
) -> str:
    """Trains one run as ``cargo xtask train --config FILE --out OUT`` does, in Rust with the GIL
    released; returns ``"finished"``.

    ``config`` is a dict of ``config.toml``'s keys (nested dicts for its tables: ``{"seed": 1, "sac":
    {"hidden": 64}}``; missing keys take the paper's values), or None with ``resume=True`` to continue
    the run saved in ``out``. ``callback(row)`` gets each epoch's row (the columns of ``train.csv``).
    Ctrl-C, or an exception raised by the callback, stops the run at its next episode, saves the
    resumable checkpoint into ``out`` and raises. ``out`` must not hold a model or run unless
    ``force`` (then it is replaced). ``ceiling=False`` skips the oracle ceiling columns (faster).
    """
    text = None if config is None else json.dumps(config)
    return _train(str(out), config=text, resume=resume, callback=callback, force=force, ceiling=ceiling)


register_envs()
