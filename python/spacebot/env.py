"""Gymnasium environments over spacebot's Rust null-space environment.

``NullSpaceEnv`` is one environment (``gymnasium.Env``); ``NullSpaceVectorEnv`` is a
``gymnasium.vector.VectorEnv`` whose environments are stepped together in Rust on worker threads with
the GIL released, with Gymnasium 1.x's next-step autoreset.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector.utils import batch_space

from spacebot import _native

#: The decisions of the ``null-speed-discrete`` action, by index of its ``Discrete(3)`` space.
DISCRETE_SPEEDS = np.array([-1.0, 0.0, 1.0])


def _decision_values(native) -> np.ndarray | None:
    """The number the Rust environment takes for each index of a ``Discrete(K)`` action space: the
    null speed for ``null-speed-discrete``, the index itself for ``relaxed-discrete``."""
    if native.decisions == 0:
        return None
    if native.action_kind == "null-speed-discrete":
        return DISCRETE_SPEEDS
    return np.arange(native.decisions, dtype=np.float64)


def _is_urdf(robot) -> bool:
    """Whether ``robot`` names a spatial robot: a URDF file (its settings in the TOML file beside it)."""
    return robot is not None and str(robot).lower().endswith(".urdf")


def _dtype(dtype) -> np.dtype:
    """float32 (Gymnasium's and SB3's default) or float64, the two precisions the spaces take."""
    value = np.dtype(dtype)
    if value not in (np.dtype(np.float32), np.dtype(np.float64)):
        raise ValueError(f"dtype must be float32 or float64, not {dtype!r}")
    return value


def _spaces(native, dtype: np.dtype) -> tuple[spaces.Space, spaces.Space]:
    low, high = native.observation_bounds()
    # Rounding to float32 is monotonic, so an observation within the float64 bounds stays within these.
    observation = spaces.Box(low=low.astype(dtype), high=high.astype(dtype), dtype=dtype)
    if native.decisions > 0:
        action = spaces.Discrete(native.decisions)
    else:
        action = spaces.Box(low=-1.0, high=1.0, shape=(native.action_len,), dtype=dtype)
    return observation, action


class NullSpaceEnv(gymnasium.Env):
    """The null-space obstacle-avoidance environment of the paper (SPEC section 5).

    By default the paper's formulation: the state of Eq. (13), a joint-space action in [-1, 1]^n
    scaled by ``phi_max`` and projected into the null space of the generalized Jacobian, the reward of
    Eq. (14)-(17), 600 control periods of 0.1 s, episodes of the ``free`` distribution with one
    obstacle. Keyword arguments choose the other states (``null-space-rates``, ``null-space-margins``,
    ``null-space-motion``), actions (``null-speed``, ``null-speed-discrete``), the action repeat, the
    reward terms (a dict of ``RewardConfig`` fields), the distribution (``free``, ``near-start``,
    ``moving``, ``e5-family``), the obstacle count and the robot (a built-in name or a TOML file, or a
    spatial robot's URDF file, whose settings file beside it says ``d_s``, the rate bound and the
    ``near-start`` centre: its episodes are ``free``, ``near-start`` and ``moving``, its state has a 3-D
    ``p_i`` per component, its full state's base is ``[x, y, z, qw, qx, qy, qz]``).
    ``tube_mm`` (at most 50) runs the episodes in the relaxed regime (SPEC section 11): the end-effector
    may leave its path by that much, success is relaxed success (back within 1 mm once clear) and
    leaving the tube ends the episode. Only ``action="relaxed-discrete"`` (``Discrete(15)``: three null
    decisions times the return drive and four shift directions) moves the tube's shift; the other
    actions are null-space ones (``relaxed-discrete`` is the plane's). ``filter=True`` runs every
    command through the CBF safety filter (Dalal et al.'s safety layer; on either kind of robot); a
    step's info then counts its ``interventions``, and carries the
    end-effector's ``deviation`` from its path (m).

    Observations and the action space are float32 by default, as Gymnasium and Stable-Baselines3
    expect; ``dtype=np.float64`` gives the Rust core's float64 unrounded. Actions of either precision are
    accepted.

    ``reset(options={"scenario": path_or_name})`` runs a scenario file (or ``paper-dynamic``) instead
    of a drawn episode. With ``oracle=True`` the reset's info carries the feasibility oracle's verdict
    on a static episode. ``terminated`` and ``truncated`` are the Rust environment's: success or
    collision terminate; the step budget truncates a static episode, and ends (terminates) a moving one,
    whose goal is to come through.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        state: str = "paper",
        action: str = "joint",
        action_repeat: int = 1,
        max_steps: int = 600,
        distribution: str = "free",
        obstacles: int = 1,
        reward: dict | None = None,
        robot: str | None = None,
        tube_mm: float = 0.0,
        filter: bool = False,
        oracle: bool = False,
        record: bool = False,
        render_mode: str | None = None,
        dtype=np.float32,
    ):
        self._dtype = _dtype(dtype)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r} is not supported (supported: None, 'rgb_array')")
        self.render_mode = render_mode
        spatial = _is_urdf(robot)
        # The planar figure: the run and the clearances; the spatial one: three orthographic views of
        # five snapshots over time above the clearances (`cargo xtask simulate --robot`'s figure).
        self.render_size = (1500, 1000) if spatial else (1200, 560)
        native = _native.NativeSpatialEnv if spatial else _native.NativeEnv
        self._native = native(
            state=state,
            action=action,
            action_repeat=action_repeat,
            max_steps=max_steps,
            distribution=distribution,
            obstacles=obstacles,
            reward=reward,
            robot=robot,
            tube_mm=tube_mm,
            filter=filter,
        )
        self.observation_space, self.action_space = _spaces(self._native, self._dtype)
        self._discrete = isinstance(self.action_space, spaces.Discrete)
        self._values = _decision_values(self._native)
        self._oracle = oracle
        self._native.set_recording(record or render_mode == "rgb_array")

    @property
    def native(self):
        """The Rust environment (``spacebot._native.NativeEnv``): its full state, trace and oracle."""
        return self._native

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"scenario"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)} (known: scenario)")
        if "scenario" in options:
            observation = self._native.reset_scenario(str(options["scenario"]))
        else:
            observation = self._native.reset(int(self.np_random.integers(0, 2**63)))
        state = self._native.state()
        info = {
            "success": False,
            "collision": False,
            "min_clearance": float(state["clearances"].min()),
            "clearances": state["clearances"],
            "steps": 0,
        }
        if self._oracle:
            info["oracle_feasible"] = self._native.oracle_feasible()
        return observation.astype(self._dtype, copy=False), info

    def step(self, action):
        if self._discrete:
            index = int(action)
            count = len(self._values)
            if not 0 <= index < count:
                raise ValueError(f"action {action!r} is not a decision of Discrete({count})")
            action = self._values[index : index + 1]
        observation, reward, terminated, truncated, success, collision, min_clearance, steps, clearances = (
            self._native.step(np.asarray(action, dtype=np.float64))
        )
        info = {
            "success": success,
            "collision": collision,
            "min_clearance": min_clearance,
            "clearances": clearances,
            "steps": steps,
            "interventions": self._native.last_interventions,
            "deviation": self._native.last_deviation,
        }
        return observation.astype(self._dtype, copy=False), reward, terminated, truncated, info

    def render(self):
        """With ``render_mode="rgb_array"``: the figure of ``cargo xtask simulate`` of the episode so far
        (the robot at intervals, the paths, every clearance against time), ``render_size`` pixels, as a
        ``height x width x 3`` uint8 array. None without a render mode."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() without a render_mode: pass render_mode='rgb_array'")
            return None
        width, height = self.render_size
        return self._native.render_rgb(width, height)

    def full_state(self) -> dict:
        """The full state (base pose, joints, obstacles, clearances, ...), what the baselines read."""
        return self._native.state()

    def trace(self) -> dict[str, np.ndarray] | None:
        """The episode so far, column by column (the columns of ``cargo xtask simulate``'s CSV), when
        made with ``record=True``."""
        record = self._native.trace()
        if record is None:
            return None
        columns, rows = record
        return {name: rows[:, k] for k, name in enumerate(columns)}


class NullSpaceVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` null-space environments stepped in Rust on ``threads`` threads (default: every
    core), the GIL released, with Gymnasium 1.x's next-step autoreset: the step after an episode ends
    ignores that environment's action and returns its next episode's first observation, reward 0 and
    both flags false. ``reset(seed=s)`` reseeds environment i with ``s + i``. Keyword arguments are
    ``NullSpaceEnv``'s (no scenario option: the vector draws its episodes), ``dtype`` included."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 16, threads: int | None = None, **kwargs):
        render_mode = kwargs.pop("render_mode", None)
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r} is not supported (supported: None)")
        self.render_mode = None
        self._dtype = _dtype(kwargs.pop("dtype", np.float32))
        native = _native.NativeSpatialVectorEnv if _is_urdf(kwargs.get("robot")) else _native.NativeVectorEnv
        self._native = native(num_envs, threads=threads, **kwargs)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self._native, self._dtype)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._discrete = isinstance(self.single_action_space, spaces.Discrete)
        self._values = _decision_values(self._native)
        self._masks = None

    @property
    def threads(self) -> int:
        """The threads that step the environments."""
        return self._native.threads

    def _info(self, info: dict) -> dict:
        # Every environment reports every key: Gymnasium's `_key` masks are all true, made once (and
        # read-only, since they are shared from step to step).
        if self._masks is None:
            mask = np.ones(self.num_envs, dtype=bool)
            mask.flags.writeable = False
            self._masks = {f"_{key}": mask for key in info}
        info.update(self._masks)
        return info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if options:
            raise ValueError(f"unknown reset options {sorted(options)} (the vector environment takes none)")
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed must be an int or None (environment i gets seed + i), not {seed!r}")
        observations, _, _, _, info = self._native.reset(None if seed is None else int(seed))
        return observations.astype(self._dtype, copy=False), self._info(info)

    def step(self, actions):
        if self._discrete:
            index = np.asarray(actions)
            count = len(self._values)
            if index.shape != (self.num_envs,) or not np.issubdtype(index.dtype, np.integer):
                raise ValueError(f"actions must be {self.num_envs} integer decisions of Discrete({count})")
            if ((index < 0) | (index >= count)).any():
                raise ValueError(f"a decision of Discrete({count}) must lie in 0..{count - 1}")
            actions = self._values[index].reshape(self.num_envs, 1)
        actions = np.ascontiguousarray(actions, dtype=np.float64)
        if actions.ndim == 1 and self._native.action_len == 1:
            actions = actions.reshape(self.num_envs, 1)
        observations, rewards, terminated, truncated, info = self._native.step(actions)
        return observations.astype(self._dtype, copy=False), rewards, terminated, truncated, self._info(info)
